//! The two runners. `Lockstep` steps every rate group on one thread as fast as possible;
//! `RealTime` runs one thread per rate group against absolute deadlines, with preallocated
//! rings ([`crate::rt`]) carrying cross-group values and recorded samples. Both execute
//! [`GroupExec::tick`](crate::build::GroupExec) with the same logical-execution-time rules, and
//! the recorder writes samples in the same canonical order — (tick, group, execution order) —
//! so both produce byte-identical recordings.

use crate::build::OutLink;
use crate::build::Program;
use crate::exec::{RunError, Sink, Timing, Transfer};
use crate::port::AnySlot;
use crate::record::McapRecorder;
use crate::report::{BlockReport, GroupReport, RunReport};
use crate::rt::{Frames, Gate, LatencyHist, StartGate, WakeLatency};
use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Options common to both runners.
#[derive(Clone, Default)]
pub struct RunOptions {
    /// Measure per-block step times (adds two clock reads per block step).
    pub profile: bool,
    /// Called about every `progress_every` ticks with the current tick (lockstep only).
    pub progress: Option<std::sync::Arc<dyn Fn(u64) + Send + Sync>>,
    pub progress_every: u64,
    /// Lockstep only: pace the ticks to the wall clock, this many wall seconds per logical
    /// second (1.0 = real time; a live view needs it). `None`: as fast as possible.
    pub pace: Option<f64>,
}

/// Options of the real-time runner.
#[derive(Clone, Debug)]
pub struct RealTimeOptions {
    /// Wall seconds per logical second (1.0 = real time). `None`: no sleeping ("free run":
    /// threaded, but as fast as the dependencies allow).
    pub time_scale: Option<f64>,
    /// SCHED_FIFO priority for the fastest group; slower groups get one less each. `None`:
    /// leave the scheduler alone.
    pub fifo_priority: Option<i32>,
    /// Pin group `i` to CPU `cpus[i % len]`.
    pub cpus: Vec<usize>,
    /// Frames a producer group may run ahead of a consumer group beyond what logical
    /// execution time needs (each cross-group ring holds that many more preallocated frames).
    pub channel_capacity: usize,
    /// Preallocated recording frames (one group release each) per recording group: how far
    /// the rate groups may run ahead of the recorder thread.
    pub record_frames: usize,
    /// Busy-wait the last `spin_us` µs before each release instead of sleeping through them
    /// (0: sleep all the way with an absolute `clock_nanosleep`, as cyclictest does).
    pub spin_us: u32,
    /// Lock all memory (`mlockall(MCL_CURRENT | MCL_FUTURE)`) before the threads start; an
    /// error says which privilege is missing.
    pub mlockall: bool,
}

impl Default for RealTimeOptions {
    fn default() -> Self {
        RealTimeOptions {
            time_scale: Some(1.0),
            fifo_priority: None,
            cpus: Vec::new(),
            channel_capacity: 16,
            record_frames: 64,
            spin_us: 0,
            mlockall: false,
        }
    }
}

struct LockstepSink<'a, W: Write> {
    out: &'a mut Vec<(usize, Transfer)>,
    rec: Option<&'a mut McapRecorder<W>>,
}

impl<W: Write> Sink for LockstepSink<'_, W> {
    fn send(&mut self, _index: usize, l: &OutLink, m: u64) {
        self.out.push((l.to_group, Transfer { visible: m + u64::from(l.latency), mirror: l.mirror, value: l.slot.snapshot() }));
    }
    fn record(&mut self, channel: usize, tick: u64, slot: &dyn AnySlot) -> Result<(), RunError> {
        match self.rec.as_deref_mut() {
            Some(r) => r.write_with(channel, tick, |b| slot.write_json(b)),
            None => Ok(()),
        }
    }
}

impl Program {
    /// Base ticks in `duration_s` seconds (rounded to the nearest tick).
    pub fn ticks_for(&self, duration_s: f64) -> u64 {
        (duration_s * f64::from(self.base_rate_hz)).round().max(0.0) as u64
    }

    /// The run length from the graph's `duration_s`, or `default_s`.
    pub fn default_ticks(&self, default_s: f64) -> u64 {
        self.ticks_for(self.spec.duration_s.unwrap_or(default_s))
    }

    /// Resets blocks, port values and generators; the next run starts at tick 0.
    pub fn reset(&mut self) {
        for e in &mut self.execs {
            e.reset();
        }
        for p in &mut self.pending {
            p.clear();
        }
        self.next_tick = 0;
    }

    fn finish_blocks(&mut self) -> Result<(), RunError> {
        for e in &mut self.execs {
            for b in &mut e.blocks {
                b.block.finish().map_err(|f| RunError::Fault {
                    block: b.name.clone(),
                    tick: self.next_tick,
                    time_s: self.next_tick as f64 / f64::from(self.base_rate_hz),
                    message: f.0.into_owned(),
                })?;
            }
        }
        Ok(())
    }

    fn report(&self, runner: &'static str, ticks: u64, wall: Duration, timing: &[Option<Timing>], stats: &[GroupStats]) -> RunReport {
        let mut blocks = Vec::new();
        for (g, e) in self.execs.iter().enumerate() {
            if let Some(t) = &timing[g] {
                for (b, h) in e.blocks.iter().zip(&t.hist) {
                    blocks.push(BlockReport {
                        name: b.name.clone(),
                        group: e.info.name.clone(),
                        steps: h.len(),
                        mean_ns: h.mean(),
                        p99_ns: h.value_at_quantile(0.99),
                        max_ns: h.max(),
                    });
                }
            }
        }
        let groups = self
            .execs
            .iter()
            .zip(stats)
            .map(|(e, s)| GroupReport {
                name: e.info.name.clone(),
                hz: e.info.hz,
                releases: s.releases,
                deadline_misses: s.misses,
                max_late_us: s.late_max_us,
                wake: s.wake.clone(),
                clock: s.clock,
            })
            .collect();
        let summaries =
            self.execs.iter().flat_map(|e| e.blocks.iter().filter_map(|b| b.block.summary().map(|s| (b.name.clone(), s)))).collect();
        RunReport {
            runner,
            ticks,
            sim_time_s: ticks as f64 / f64::from(self.base_rate_hz),
            wall_s: wall.as_secs_f64(),
            blocks,
            groups,
            summaries,
        }
    }

    /// Runs `ticks` base ticks on this thread as fast as possible, recording into `rec`.
    pub fn run_lockstep<W: Write>(
        &mut self,
        ticks: u64,
        mut rec: Option<&mut McapRecorder<W>>,
        opts: &RunOptions,
    ) -> Result<RunReport, RunError> {
        let start = self.next_tick;
        let end = start + ticks;
        let mut timing: Vec<Option<Timing>> = self.execs.iter().map(|e| opts.profile.then(|| Timing::new(e.blocks.len()))).collect();
        let periods: Vec<u64> = self.execs.iter().map(|e| u64::from(e.info.period)).collect();
        let mut releases = vec![0u64; self.execs.len()];
        let mut out: Vec<(usize, Transfer)> = Vec::new();
        let every = opts.progress_every.max(1);
        for e in &mut self.execs {
            e.prepare()?;
        }
        let t0 = Instant::now();
        let epoch = crate::rt::now_ns();
        for m in start..end {
            if let Some(s) = opts.pace {
                crate::rt::sleep_until_ns(epoch + ((m - start) as f64 * 1e9 / f64::from(self.base_rate_hz) * s) as u64, 0);
            }
            for g in 0..self.execs.len() {
                if m % periods[g] != 0 {
                    continue;
                }
                releases[g] += 1;
                let exec = &mut self.execs[g];
                exec.apply_visible(&mut self.pending[g], m);
                let mut sink = LockstepSink { out: &mut out, rec: rec.as_deref_mut() };
                exec.tick(m, self.base_rate_hz, &mut sink, timing[g].as_mut())?;
                for (to, t) in out.drain(..) {
                    self.pending[to].push(t);
                }
            }
            self.next_tick = m + 1;
            if let Some(p) = &opts.progress
                && (m + 1) % every == 0
            {
                p(m + 1);
            }
        }
        let wall = t0.elapsed();
        self.finish_blocks()?;
        let stats: Vec<GroupStats> = releases.iter().map(|&r| GroupStats { releases: r, ..Default::default() }).collect();
        Ok(self.report("lockstep", ticks, wall, &timing, &stats))
    }

    /// Runs `ticks` base ticks with one thread per rate group. Returns the report and the
    /// recorder (so the caller can finish it).
    ///
    /// Cross-group values and recorded samples travel through rings of frames preallocated
    /// here, before any thread starts (see [`crate::rt::Gate`]): a rate-group thread copies
    /// values into frame slots (`clone_from`, allocation-free for fixed-size signals) and
    /// never allocates for the hand-over. A paced run (`time_scale`) sleeps to each release
    /// with an absolute `clock_nanosleep` and records its wake-up latency.
    pub fn run_realtime<W: Write + Send>(
        &mut self,
        ticks: u64,
        rec: Option<McapRecorder<W>>,
        opts: &RunOptions,
        rt: &RealTimeOptions,
    ) -> Result<(RunReport, Option<McapRecorder<W>>), RunError> {
        let ng = self.execs.len();
        let start = self.next_tick;
        let end = start + ticks;
        let base = self.base_rate_hz;
        let periods: Vec<u64> = self.execs.iter().map(|e| u64::from(e.info.period)).collect();
        if rt.mlockall {
            crate::rt::lock_memory().map_err(RunError::Runner)?;
        }

        // Cross-group rings: one per (producer, consumer) pair that has links.
        let mut rings: Vec<PairRing> = Vec::new();
        for (c, e) in self.execs.iter().enumerate() {
            for (&p, &min_latency) in &e.inbound_min_latency {
                let links: Vec<usize> = (0..self.execs[p].out_links.len()).filter(|&i| self.execs[p].out_links[i].to_group == c).collect();
                let ol = &self.execs[p].out_links;
                let latency: Vec<u32> = links.iter().map(|&i| ol[i].latency).collect();
                let max_latency = latency.iter().copied().max().unwrap_or(min_latency);
                // Frames in use at once: those not yet visible at the consumer plus one
                // consumer period of new ones (see `PairRing`), plus the run-ahead slack.
                let cap = (u64::from(max_latency) + periods[c]).div_ceil(periods[p]) as usize + 2 + rt.channel_capacity;
                let frames = Frames::new(cap, || LinkFrame {
                    release: 0,
                    sent: vec![false; links.len()],
                    slots: links.iter().map(|&i| ol[i].slot.new_like()).collect(),
                });
                let mirror = links.iter().map(|&i| ol[i].mirror).collect();
                rings.push(PairRing { from: p, to: c, min_latency, links, latency, mirror, gate: Gate::new(cap), frames });
            }
        }
        // Recording rings: one per group that records anything.
        let mut rec_rings: Vec<Option<RecRing>> = Vec::new();
        for e in &self.execs {
            let recorded: Vec<&crate::build::Recorded> = e.blocks.iter().flat_map(|b| b.records.iter()).collect();
            if rec.is_some() && !recorded.is_empty() {
                let cap = rt.record_frames.max(2);
                let frames = Frames::new(cap, || RecFrame {
                    order: Vec::with_capacity(recorded.len()),
                    slots: recorded.iter().map(|r| r.slot.new_like()).collect(),
                });
                rec_rings.push(Some(RecRing { channels: recorded.iter().map(|r| r.channel).collect(), gate: Gate::new(cap), frames }));
            } else {
                rec_rings.push(None);
            }
        }
        let nchannels = self.channels.len();
        // Storage for growable values, before any thread starts (see `Signal::preallocate`).
        for r in &rings {
            for n in 0..r.frames.len() as u64 {
                // SAFETY: no thread has started.
                unsafe { r.frames.get(n) }.slots.iter().for_each(|s| s.preallocate());
            }
        }
        for r in rec_rings.iter().flatten() {
            for n in 0..r.frames.len() as u64 {
                // SAFETY: as above.
                unsafe { r.frames.get(n) }.slots.iter().for_each(|s| s.preallocate());
            }
        }
        for e in &self.execs {
            e.mirrors.iter().for_each(|m| m.preallocate());
        }

        // Leftover transfers from an earlier run continue to count.
        let boxed: Vec<Vec<Transfer>> = self.pending.iter_mut().map(std::mem::take).collect();
        let scale = rt.time_scale;
        let spin_ns = u64::from(rt.spin_us) * 1000;
        // The release clock starts when every group has prepared its blocks (see `StartGate`),
        // 2 ms after the last one did.
        let start_gate = StartGate::new(ng);
        let tick_wall =
            |epoch: u64, m: u64| -> Option<u64> { scale.map(|s| epoch + ((m - start) as f64 * 1e9 / f64::from(base) * s) as u64) };
        let profile = opts.profile;

        let execs = &mut self.execs;
        let rings = &rings;
        let rec_rings = &rec_rings;
        let start_gate = &start_gate;
        // The release clock's offset when a block follows an external clock (see
        // `PhaseLock`), and the group that owns it (the first to report).
        let clock_offset = &std::sync::atomic::AtomicI64::new(0);
        let clock_owner = &std::sync::atomic::AtomicUsize::new(usize::MAX);
        let results = std::thread::scope(|scope| -> Result<_, RunError> {
            let mut handles = Vec::new();
            for (g, (exec, boxed)) in execs.iter_mut().zip(boxed).enumerate() {
                let periods = periods.clone();
                let cpus = rt.cpus.clone();
                let prio = rt.fifo_priority.map(|p| p - g as i32);
                let tick_wall = &tick_wall;
                let name = exec.info.name.clone();
                let thread = std::thread::Builder::new().name(format!("gf-{name}"));
                let what = format!("cannot start the thread of rate group {name:?}");
                let h = thread
                    .spawn_scoped(scope, move || -> Result<GroupOutcome, RunError> {
                        let outs: Vec<usize> = (0..rings.len()).filter(|&i| rings[i].from == g).collect();
                        let ins: Vec<usize> = (0..rings.len()).filter(|&i| rings[i].to == g).collect();
                        let rec_ring = rec_rings[g].as_ref();
                        // First, so that the other threads stop waiting if this one fails.
                        let mut guard = GoneOnDrop {
                            produces: outs.iter().map(|&i| &rings[i].gate).chain(rec_ring.map(|r| &r.gate)).collect(),
                            consumes: ins.iter().map(|&i| &rings[i].gate).collect(),
                            start: Some(start_gate),
                            ok: false,
                        };
                        for g in &guard.produces {
                            g.register_producer();
                        }
                        for g in &guard.consumes {
                            g.register_consumer();
                        }
                        // Scheduling, then the blocks' preparation (opening a bus) on this
                        // thread, then the common start: no release waits for a preparation.
                        let prepared = setup_thread(&name, g, prio, &cpus).and_then(|()| exec.prepare());
                        let epoch = start_gate.arrive(prepared.is_ok(), 2_000_000);
                        prepared?;
                        let Some(epoch) = epoch else {
                            return Err(RunError::Runner(format!("rate group {name:?} did not start: another group failed to")));
                        };
                        let tick_wall = |m: u64| tick_wall(epoch, m).map(|t| t.saturating_add_signed(clock_offset.load(Ordering::Relaxed)));
                        let period_ns = scale.map_or(0, |s| (periods[g] as f64 * 1e9 / f64::from(base) * s) as u64);
                        let mut phase_lock = crate::rt::PhaseLock::new(period_ns);
                        let mut woke_late = 0u64;
                        let mut link_to = vec![(usize::MAX, usize::MAX); exec.out_links.len()];
                        for (k, &ri) in outs.iter().enumerate() {
                            for (pos, &li) in rings[ri].links.iter().enumerate() {
                                link_to[li] = (k, pos);
                            }
                        }
                        let mut chan_pos = vec![usize::MAX; nchannels];
                        if let Some(r) = rec_ring {
                            for (pos, &ch) in r.channels.iter().enumerate() {
                                chan_pos[ch] = pos;
                            }
                        }
                        let mut sink = ThreadSink {
                            rings,
                            outs: outs.clone(),
                            alive: vec![true; outs.len()],
                            sent: vec![0; outs.len()],
                            link_to,
                            rec: rec_ring,
                            rec_alive: rec_ring.is_some(),
                            rec_n: 0,
                            chan_pos,
                        };
                        let mut boxed = boxed;
                        let mut pending: Vec<Pend> =
                            Vec::with_capacity(ins.iter().map(|&i| rings[i].frames.len() * rings[i].links.len()).sum::<usize>() + 1);
                        let mut received = vec![0u64; ins.len()];
                        let mut timing = profile.then(|| Timing::new(exec.blocks.len()));
                        let mut wake = LatencyHist::new();
                        let p = periods[g];
                        let mut next_expected: Vec<u64> = ins.iter().map(|&i| first_release(start, periods[rings[i].from])).collect();
                        let (mut releases, mut misses, mut late_max) = (0u64, 0u64, 0f64);
                        crate::rt::prefault_stack();
                        crate::rt::set_thread_group(g);
                        crate::rt::mark_control_thread(Some(0));
                        let mut m = first_release(start, p);
                        while m < end {
                            if let Some(at) = tick_wall(m) {
                                let woke = crate::rt::sleep_until_ns(at, spin_ns);
                                woke_late = woke - at;
                                wake.record(woke_late);
                            }
                            // Everything visible at m from other groups: all their releases k <= m - L.
                            for (j, &ri) in ins.iter().enumerate() {
                                let r = &rings[ri];
                                while next_expected[j] + u64::from(r.min_latency) <= m && next_expected[j] < end {
                                    let n = received[j];
                                    if !r.gate.wait_published(n) {
                                        return Err(RunError::Runner(format!("rate group {name:?} lost its input from group {}", r.from)));
                                    }
                                    // SAFETY: published and not yet freed: this thread owns it.
                                    let f = unsafe { r.frames.get(n) };
                                    debug_assert_eq!(f.release, next_expected[j]);
                                    for (pos, &sent) in f.sent.iter().enumerate() {
                                        if sent {
                                            pending.push(Pend { visible: f.release + u64::from(r.latency[pos]), ring: j, n, pos });
                                        }
                                    }
                                    received[j] += 1;
                                    next_expected[j] += periods[r.from];
                                }
                            }
                            exec.apply_visible(&mut boxed, m);
                            let mirrors = &exec.mirrors;
                            pending.retain(|q| {
                                if q.visible > m {
                                    return true;
                                }
                                let r = &rings[ins[q.ring]];
                                // SAFETY: as above: received, not yet freed.
                                let f = unsafe { r.frames.get(q.n) };
                                let ok = mirrors[r.mirror[q.pos]].copy_from(&*f.slots[q.pos]);
                                debug_assert!(ok, "mirror type");
                                false
                            });
                            for (j, &ri) in ins.iter().enumerate() {
                                let oldest = pending.iter().filter(|q| q.ring == j).map(|q| q.n).min().unwrap_or(received[j]);
                                rings[ri].gate.free_to(oldest);
                            }
                            sink.begin(m);
                            exec.tick(m, base, &mut sink, timing.as_mut())?;
                            sink.end();
                            if let Some(e) = exec.clock_error.take()
                                && scale.is_some()
                                && woke_late < period_ns / 2
                                && (clock_owner.load(Ordering::Relaxed) == g
                                    || clock_owner.compare_exchange(usize::MAX, g, Ordering::Relaxed, Ordering::Relaxed).is_ok())
                            {
                                clock_offset.store(phase_lock.update(e), Ordering::Relaxed);
                            }
                            if releases == 0 {
                                sink.warm(exec);
                            }
                            releases += 1;
                            if let Some(deadline) = tick_wall(m + p) {
                                let now = crate::rt::now_ns();
                                if now > deadline {
                                    misses += 1;
                                    late_max = late_max.max((now - deadline) as f64 / 1e3);
                                }
                            }
                            crate::rt::mark_control_thread(Some(releases));
                            m += p;
                        }
                        crate::rt::mark_control_thread(None);
                        guard.ok = true;
                        let clock = (phase_lock.updates() > 0).then(|| (phase_lock.updates(), phase_lock.offset_ns() as f64 / 1e3));
                        let stats = GroupStats { releases, misses, late_max_us: late_max, wake: wake.summary(), clock };
                        Ok(GroupOutcome { timing, stats, boxed, pending, received })
                    })
                    .map_err(|e| {
                        // The threads already started must not wait for this one.
                        for r in rings {
                            r.gate.producer_done();
                            r.gate.consumer_done();
                        }
                        for r in rec_rings.iter().flatten() {
                            r.gate.producer_done();
                            r.gate.consumer_done();
                        }
                        start_gate.abort();
                        RunError::Runner(format!("{what}: {e}"))
                    })?;
                handles.push(h);
            }
            // The recorder merges per-group frames in canonical order: tick, then group.
            let rec_handle = rec.map(|mut r| {
                let periods = periods.clone();
                scope.spawn(move || -> Result<McapRecorder<W>, RunError> {
                    let gates: Vec<&Gate> = rec_rings.iter().flatten().map(|r| &r.gate).collect();
                    let _guard = GoneOnDrop { produces: Vec::new(), consumes: gates, start: None, ok: false };
                    for g in &_guard.consumes {
                        g.register_consumer();
                    }
                    let mut n = vec![0u64; ng];
                    let mut buf = Vec::new();
                    for m in start..end {
                        for (g, rr) in rec_rings.iter().enumerate() {
                            if m % periods[g] != 0 {
                                continue;
                            }
                            if let Some(rr) = rr {
                                if !rr.gate.wait_published(n[g]) {
                                    return Err(RunError::Runner("a rate group thread stopped".into()));
                                }
                                // SAFETY: published and not yet freed: this thread owns it.
                                let f = unsafe { rr.frames.get(n[g]) };
                                for &pos in &f.order {
                                    buf.clear();
                                    f.slots[pos as usize].write_json(&mut buf).map_err(|e| RunError::Record(e.to_string()))?;
                                    r.write_encoded(rr.channels[pos as usize], m, &buf)?;
                                }
                                n[g] += 1;
                                rr.gate.free_to(n[g]);
                            }
                        }
                    }
                    Ok(r)
                })
            });
            let t0 = Instant::now();
            let mut outs = Vec::new();
            for h in handles {
                outs.push(h.join().unwrap_or_else(|_| Err(RunError::Runner("a rate group thread panicked".into()))));
            }
            let wall = t0.elapsed();
            let rec_out = rec_handle.map(|h| h.join().unwrap_or_else(|_| Err(RunError::Runner("the recorder thread panicked".into()))));
            Ok((outs, rec_out, wall))
        });
        let (outs, rec_out, wall) = results?;
        let mut timing = Vec::new();
        let mut stats = Vec::new();
        let mut first_err = None;
        for (g, o) in outs.into_iter().enumerate() {
            match o {
                Ok(o) => {
                    timing.push(o.timing);
                    stats.push(o.stats);
                    // What this group received but has not applied yet, and what its producers
                    // sent that it has not received, stays pending for the next run (oldest
                    // first, as in the lockstep runner).
                    let ins: Vec<usize> = (0..rings.len()).filter(|&i| rings[i].to == g).collect();
                    let mut left = o.boxed;
                    for q in &o.pending {
                        let r = &rings[ins[q.ring]];
                        // SAFETY: every thread has ended; this thread is the only user.
                        let f = unsafe { r.frames.get(q.n) };
                        left.push(Transfer { visible: q.visible, mirror: r.mirror[q.pos], value: f.slots[q.pos].snapshot() });
                    }
                    for (j, &ri) in ins.iter().enumerate() {
                        let r = &rings[ri];
                        for n in o.received[j]..r.gate.published() {
                            // SAFETY: as above.
                            let f = unsafe { r.frames.get(n) };
                            for (pos, &sent) in f.sent.iter().enumerate() {
                                if sent {
                                    let visible = f.release + u64::from(r.latency[pos]);
                                    left.push(Transfer { visible, mirror: r.mirror[pos], value: f.slots[pos].snapshot() });
                                }
                            }
                        }
                    }
                    self.pending[g] = left;
                }
                Err(e) => {
                    // A fault in one group makes the others stop with "lost input": report the fault.
                    if first_err.as_ref().is_none_or(|f: &RunError| matches!(f, RunError::Runner(_))) {
                        first_err = Some(e);
                    }
                    timing.push(None);
                    stats.push(GroupStats::default());
                }
            }
        }
        let rec = match rec_out {
            Some(Ok(r)) => Some(r),
            Some(Err(e)) => {
                first_err.get_or_insert(e);
                None
            }
            None => None,
        };
        if let Some(e) = first_err {
            return Err(e);
        }
        self.next_tick = end;
        self.finish_blocks()?;
        Ok((self.report("real-time", ticks, wall, &timing, &stats), rec))
    }
}

impl Program {
    /// Runs `ticks` ticks (lockstep, or threaded with `rt`) recording into memory; returns the
    /// report and the MCAP bytes.
    pub fn run_to_mcap(&mut self, ticks: u64, rt: Option<&RealTimeOptions>, opts: &RunOptions) -> Result<(RunReport, Vec<u8>), RunError> {
        let graph = self.spec.to_ron();
        let rec = McapRecorder::new(std::io::Cursor::new(Vec::new()), &self.channels, self.base_rate_hz, &graph)?;
        let (report, rec) = match rt {
            None => {
                let mut rec = rec;
                let r = self.run_lockstep(ticks, Some(&mut rec), opts)?;
                (r, rec)
            }
            Some(rt) => {
                let (r, rec) = self.run_realtime(ticks, Some(rec), opts, rt)?;
                (r, rec.ok_or_else(|| RunError::Runner("recorder missing".into()))?)
            }
        };
        Ok((report, rec.finish()?.into_inner()))
    }
}

/// Per-group run statistics: releases, deadline misses, worst lateness past a deadline (µs)
/// and the wake-up latency of the releases (paced runs only).
#[derive(Default)]
struct GroupStats {
    releases: u64,
    misses: u64,
    late_max_us: f64,
    wake: Option<WakeLatency>,
    /// Corrections of the release clock from this group's reports, and the offset, µs.
    clock: Option<(u64, f64)>,
}

/// What a rate-group thread returns: its timing and statistics, and what it leaves pending.
struct GroupOutcome {
    timing: Option<Timing>,
    stats: GroupStats,
    /// Boxed leftovers of an earlier run not yet applied.
    boxed: Vec<Transfer>,
    /// Received ring values not yet visible.
    pending: Vec<Pend>,
    /// Frames received per inbound ring.
    received: Vec<u64>,
}

fn first_release(start: u64, period: u64) -> u64 {
    start.div_ceil(period) * period
}

/// One frame of a cross-group ring: the values of one producer release for one consumer
/// group, one slot per link of the pair, and which links carried a value at that release.
struct LinkFrame {
    release: u64,
    sent: Vec<bool>,
    slots: Vec<Arc<dyn AnySlot>>,
}

/// The ring from producer group `from` to consumer group `to`.
///
/// Sizing: the consumer keeps a frame until every value in it became visible, i.e. frames
/// of the last `max_latency` ticks, and receives one consumer period of new frames per
/// release; `(max_latency + consumer period) / producer period + 2` frames therefore let
/// both sides always progress, also after the consumer's last release (so a finished
/// consumer never blocks its producer). `RealTimeOptions::channel_capacity` frames more let
/// a free-running producer run ahead.
struct PairRing {
    from: usize,
    to: usize,
    min_latency: u32,
    /// The producer's `out_links` indices of this pair, in slot order.
    links: Vec<usize>,
    latency: Vec<u32>,
    mirror: Vec<usize>,
    gate: Gate,
    frames: Frames<LinkFrame>,
}

/// A received value waiting to become visible: `frames.get(n).slots[pos]` of inbound ring
/// `ring` (index into the consumer's inbound list).
struct Pend {
    visible: u64,
    ring: usize,
    n: u64,
    pos: usize,
}

/// One release's recorded samples of one group: a slot per recorded channel of the group and
/// the positions written at this release, in execution order.
struct RecFrame {
    order: Vec<u32>,
    slots: Vec<Arc<dyn AnySlot>>,
}

struct RecRing {
    /// Recorder channel of each slot position.
    channels: Vec<usize>,
    gate: Gate,
    frames: Frames<RecFrame>,
}

/// The real-time runner's sink: copies values into the frames acquired for this release.
struct ThreadSink<'a> {
    rings: &'a [PairRing],
    /// Outbound ring indices.
    outs: Vec<usize>,
    /// False once a consumer is gone (stopped on an error it reports itself).
    alive: Vec<bool>,
    /// Frames written per outbound ring (the current frame's number).
    sent: Vec<u64>,
    /// `out_links` index → (outbound ring, slot position).
    link_to: Vec<(usize, usize)>,
    rec: Option<&'a RecRing>,
    rec_alive: bool,
    rec_n: u64,
    /// Recorder channel → slot position in this group's recording frames.
    chan_pos: Vec<usize>,
}

impl ThreadSink<'_> {
    /// Acquires this release's frames (waits while the consumers still use them).
    fn begin(&mut self, m: u64) {
        for (k, &ri) in self.outs.iter().enumerate() {
            let r = &self.rings[ri];
            if self.alive[k] && r.gate.acquire(self.sent[k]) {
                // SAFETY: acquired, not yet published: this thread owns it.
                let f = unsafe { r.frames.get(self.sent[k]) };
                f.release = m;
                f.sent.fill(false);
            } else {
                self.alive[k] = false;
            }
        }
        if let Some(r) = self.rec {
            if self.rec_alive && r.gate.acquire(self.rec_n) {
                // SAFETY: as above.
                unsafe { r.frames.get(self.rec_n) }.order.clear();
            } else {
                self.rec_alive = false;
            }
        }
    }
    /// Publishes this release's frames.
    fn end(&mut self) {
        for (k, &ri) in self.outs.iter().enumerate() {
            if self.alive[k] {
                self.rings[ri].gate.publish(self.sent[k]);
            }
            self.sent[k] += 1;
        }
        if let Some(r) = self.rec {
            if self.rec_alive {
                r.gate.publish(self.rec_n);
            }
            self.rec_n += 1;
        }
    }
}

impl ThreadSink<'_> {
    /// After the first release: copies the current value of every outbound link and
    /// recorded output into all other frames of this thread's rings, so that signals with
    /// growable parts (a `Vec`, a `String`) have their storage before the next releases copy
    /// into them with `clone_from`. Frames `1..cap` are free then (the consumer can hold only
    /// frame 0).
    fn warm(&mut self, exec: &crate::build::GroupExec) {
        for (k, &ri) in self.outs.iter().enumerate() {
            let r = &self.rings[ri];
            if !self.alive[k] {
                continue;
            }
            for n in 1..r.frames.len() as u64 {
                // SAFETY: frames 1..cap are neither published nor held by the consumer.
                let f = unsafe { r.frames.get(n) };
                for (pos, &li) in r.links.iter().enumerate() {
                    f.slots[pos].copy_from(&*exec.out_links[li].slot);
                }
            }
        }
        if let (Some(r), true) = (self.rec, self.rec_alive) {
            let recorded: Vec<&crate::build::Recorded> = exec.blocks.iter().flat_map(|b| b.records.iter()).collect();
            for n in 1..r.frames.len() as u64 {
                // SAFETY: as above.
                let f = unsafe { r.frames.get(n) };
                for (pos, rec) in recorded.iter().enumerate() {
                    f.slots[pos].copy_from(&*rec.slot);
                }
            }
        }
    }
}

impl Sink for ThreadSink<'_> {
    fn send(&mut self, index: usize, link: &OutLink, _m: u64) {
        let (k, pos) = self.link_to[index];
        if self.alive[k] {
            // SAFETY: acquired in `begin`, not yet published.
            let f = unsafe { self.rings[self.outs[k]].frames.get(self.sent[k]) };
            debug_assert_eq!(f.release, _m);
            let ok = f.slots[pos].copy_from(&*link.slot);
            debug_assert!(ok, "ring slot type");
            f.sent[pos] = true;
        }
    }
    fn record(&mut self, channel: usize, _tick: u64, slot: &dyn AnySlot) -> Result<(), RunError> {
        if let (Some(r), true) = (self.rec, self.rec_alive) {
            let pos = self.chan_pos[channel];
            // SAFETY: acquired in `begin`, not yet published.
            let f = unsafe { r.frames.get(self.rec_n) };
            let ok = f.slots[pos].copy_from(slot);
            debug_assert!(ok, "recording slot type");
            f.order.push(pos as u32);
        }
        Ok(())
    }
}

/// Marks this thread's side of its rings as gone when it ends: producers always (nothing more
/// comes), consumers only when they stop early (`ok` false), so that a producer does not wait
/// for frames a failed consumer will never free.
struct GoneOnDrop<'a> {
    produces: Vec<&'a Gate>,
    consumes: Vec<&'a Gate>,
    /// The start gate of a rate-group thread: a thread that ends (or panics) before
    /// arriving must not leave the others waiting at it.
    start: Option<&'a StartGate>,
    ok: bool,
}

impl Drop for GoneOnDrop<'_> {
    fn drop(&mut self) {
        crate::rt::mark_control_thread(None);
        if let Some(s) = self.start {
            s.abort();
        }
        for g in &self.produces {
            g.producer_done();
        }
        if !self.ok {
            for g in &self.consumes {
                g.consumer_done();
            }
        }
    }
}

/// SCHED_FIFO priority and CPU affinity for the calling thread.
fn setup_thread(group: &str, index: usize, prio: Option<i32>, cpus: &[usize]) -> Result<(), RunError> {
    #[cfg(target_os = "linux")]
    {
        if !cpus.is_empty() {
            let cpu = cpus[index % cpus.len()];
            let max = 8 * std::mem::size_of::<libc::cpu_set_t>();
            if cpu >= max {
                return Err(RunError::Runner(format!(
                    "cannot pin rate group {group:?} to CPU {cpu}: CPU numbers go up to {} on this system",
                    max - 1
                )));
            }
            // SAFETY: plain libc calls on a zeroed cpu_set_t owned by this frame.
            let r = unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
            };
            if r != 0 {
                let e = std::io::Error::last_os_error();
                return Err(RunError::Runner(format!(
                    "cannot pin rate group {group:?} to CPU {cpu}: {e} (does the machine have that CPU?)"
                )));
            }
        }
        if let Some(p) = prio {
            let p = p.clamp(1, 99);
            // SAFETY: plain libc call with a valid param struct.
            let r = unsafe {
                let param = libc::sched_param { sched_priority: p };
                libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param)
            };
            if r != 0 {
                let e = std::io::Error::from_raw_os_error(r);
                return Err(RunError::Runner(format!(
                    "cannot give rate group {group:?} SCHED_FIFO priority {p}: {e}; real-time scheduling needs root, CAP_SYS_NICE or an rtprio limit (limits.conf), or run without --fifo"
                )));
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        if prio.is_some() || !cpus.is_empty() {
            return Err(RunError::Runner(format!("rate group {group:?}: SCHED_FIFO and CPU affinity are supported on Linux only")));
        }
        let _ = index;
    }
    Ok(())
}
