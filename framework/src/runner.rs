//! The two runners. `Lockstep` steps every rate group on one thread as fast as possible;
//! `RealTime` runs one thread per rate group against absolute deadlines, with crossbeam
//! channels carrying cross-group values and recorded samples. Both execute
//! [`GroupExec::tick`](crate::build::GroupExec) with the same logical-execution-time rules, and
//! the recorder writes samples in the same canonical order — (tick, group, execution order) —
//! so both produce byte-identical recordings.

use crate::build::Program;
use crate::exec::{RunError, Sink, Timing, Transfer};
use crate::port::{AnySlot, AnyValue};
use crate::record::McapRecorder;
use crate::report::{BlockReport, GroupReport, RunReport};
use crossbeam::channel::{Receiver, Sender, bounded};
use std::io::Write;
use std::time::{Duration, Instant};

/// Options common to both runners.
#[derive(Clone, Default)]
pub struct RunOptions {
    /// Measure per-block step times (adds two clock reads per block step).
    pub profile: bool,
    /// Called about every `progress_every` ticks with the current tick (lockstep only).
    pub progress: Option<std::sync::Arc<dyn Fn(u64) + Send + Sync>>,
    pub progress_every: u64,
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
    /// Capacity of the channels between threads.
    pub channel_capacity: usize,
}

impl Default for RealTimeOptions {
    fn default() -> Self {
        RealTimeOptions { time_scale: Some(1.0), fifo_priority: None, cpus: Vec::new(), channel_capacity: 4096 }
    }
}

struct LockstepSink<'a, W: Write> {
    out: &'a mut Vec<(usize, Transfer)>,
    rec: Option<&'a mut McapRecorder<W>>,
}

impl<W: Write> Sink for LockstepSink<'_, W> {
    fn send(&mut self, to_group: usize, t: Transfer) {
        self.out.push((to_group, t));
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

    fn report(&self, runner: &'static str, ticks: u64, wall: Duration, timing: &[Option<Timing>], misses: &[(u64, u64, f64)]) -> RunReport {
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
            .zip(misses)
            .map(|(e, &(releases, m, late))| GroupReport {
                name: e.info.name.clone(),
                hz: e.info.hz,
                releases,
                deadline_misses: m,
                max_late_us: late,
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
        let t0 = Instant::now();
        for m in start..end {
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
        let misses: Vec<(u64, u64, f64)> = releases.iter().map(|&r| (r, 0, 0.0)).collect();
        Ok(self.report("lockstep", ticks, wall, &timing, &misses))
    }

    /// Runs `ticks` base ticks with one thread per rate group. Returns the report and the
    /// recorder (so the caller can finish it).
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
        let cap = rt.channel_capacity.max(1);
        let periods: Vec<u64> = self.execs.iter().map(|e| u64::from(e.info.period)).collect();

        // Cross-group channels: one per (producer, consumer) pair that has links.
        let mut tx: Vec<Vec<Option<Sender<Batch>>>> = (0..ng).map(|_| (0..ng).map(|_| None).collect()).collect();
        let mut rx: Vec<Vec<(usize, u32, Receiver<Batch>)>> = (0..ng).map(|_| Vec::new()).collect();
        for (c, e) in self.execs.iter().enumerate() {
            for (&p, &lat) in &e.inbound_min_latency {
                let (s, r) = bounded(cap);
                tx[p][c] = Some(s);
                rx[c].push((p, lat, r));
            }
        }
        // Recording channels: one per group that records anything.
        let recording = rec.is_some();
        let mut rec_tx: Vec<Option<Sender<RecBatch>>> = Vec::new();
        let mut rec_rx: Vec<Option<Receiver<RecBatch>>> = Vec::new();
        for e in &self.execs {
            if recording && e.blocks.iter().any(|b| !b.records.is_empty()) {
                let (s, r) = bounded(cap);
                rec_tx.push(Some(s));
                rec_rx.push(Some(r));
            } else {
                rec_tx.push(None);
                rec_rx.push(None);
            }
        }

        // Leftover transfers from an earlier run continue to count.
        let pendings: Vec<Vec<Transfer>> = self.pending.iter_mut().map(std::mem::take).collect();
        let epoch = Instant::now() + Duration::from_millis(2);
        let scale = rt.time_scale;
        let tick_wall =
            |m: u64| -> Option<Instant> { scale.map(|s| epoch + Duration::from_secs_f64((m - start) as f64 / f64::from(base) * s)) };
        let profile = opts.profile;

        let execs = &mut self.execs;
        let results = std::thread::scope(|scope| {
            let mut handles = Vec::new();
            for (g, ((exec, pending), (rx_g, (tx_g, rtx)))) in
                execs.iter_mut().zip(pendings).zip(rx.into_iter().zip(tx.into_iter().zip(rec_tx))).enumerate()
            {
                let periods = periods.clone();
                let cpus = rt.cpus.clone();
                let prio = rt.fifo_priority.map(|p| p - g as i32);
                let tick_wall = &tick_wall;
                handles.push(scope.spawn(move || -> Result<GroupOutcome, RunError> {
                    let name = exec.info.name.clone();
                    setup_thread(&name, g, prio, &cpus)?;
                    let mut pending = pending;
                    let mut timing = profile.then(|| Timing::new(exec.blocks.len()));
                    let p = periods[g];
                    let mut next_expected: Vec<u64> = rx_g.iter().map(|(pg, _, _)| first_release(start, periods[*pg])).collect();
                    let (mut releases, mut misses, mut late_max) = (0u64, 0u64, 0f64);
                    let mut sink =
                        ThreadSink { out: (0..tx_g.len()).map(|_| Vec::new()).collect(), rec: Vec::new(), snapshot: rtx.is_some() };
                    let mut m = first_release(start, p);
                    while m < end {
                        if let Some(at) = tick_wall(m) {
                            sleep_until(at);
                        }
                        // Everything visible at m from other groups: all their releases k <= m - L.
                        for (i, (pg, lat, r)) in rx_g.iter().enumerate() {
                            while next_expected[i] + u64::from(*lat) <= m && next_expected[i] < end {
                                let b = r
                                    .recv()
                                    .map_err(|_| RunError::Runner(format!("rate group {:?} lost its input from group {pg}", name)))?;
                                debug_assert_eq!(b.release, next_expected[i]);
                                pending.extend(b.items);
                                next_expected[i] += periods[*pg];
                            }
                        }
                        exec.apply_visible(&mut pending, m);
                        exec.tick(m, base, &mut sink, timing.as_mut())?;
                        for (c, s) in tx_g.iter().enumerate() {
                            if let Some(s) = s {
                                let items = std::mem::take(&mut sink.out[c]);
                                // A consumer that already reached the end (or stopped on an
                                // error it reports itself) no longer listens: that is fine.
                                let _ = s.send(Batch { release: m, items });
                            }
                        }
                        if let Some(s) = &rtx {
                            let _ = s.send(RecBatch { items: std::mem::take(&mut sink.rec) });
                        }
                        releases += 1;
                        if let Some(deadline) = tick_wall(m + p) {
                            let now = Instant::now();
                            if now > deadline {
                                misses += 1;
                                late_max = late_max.max((now - deadline).as_secs_f64() * 1e6);
                            }
                        }
                        m += p;
                    }
                    Ok((timing, (releases, misses, late_max)))
                }));
            }
            // The recorder merges per-group batches in canonical order: tick, then group.
            let rec_handle = rec.map(|mut r| {
                let periods = periods.clone();
                scope.spawn(move || -> Result<McapRecorder<W>, RunError> {
                    let mut buf = Vec::new();
                    for m in start..end {
                        for (g, rr) in rec_rx.iter().enumerate() {
                            if m % periods[g] != 0 {
                                continue;
                            }
                            if let Some(rr) = rr {
                                let b = rr.recv().map_err(|_| RunError::Runner("a rate group thread stopped".into()))?;
                                for (ch, v) in b.items {
                                    buf.clear();
                                    v.write_json(&mut buf).map_err(|e| RunError::Record(e.to_string()))?;
                                    r.write_encoded(ch, m, &buf)?;
                                }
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
            (outs, rec_out, wall)
        });
        let (outs, rec_out, wall) = results;
        let mut timing = Vec::new();
        let mut misses = Vec::new();
        let mut first_err = None;
        for o in outs {
            match o {
                Ok((t, m)) => {
                    timing.push(t);
                    misses.push(m);
                }
                Err(e) => {
                    // A fault in one group makes the others stop with "lost input": report the fault.
                    if first_err.as_ref().is_none_or(|f: &RunError| matches!(f, RunError::Runner(_))) {
                        first_err = Some(e);
                    }
                    timing.push(None);
                    misses.push((0, 0, 0.0));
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
        Ok((self.report("real-time", ticks, wall, &timing, &misses), rec))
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

/// What a rate-group thread returns: its timing and `(releases, deadline misses, max late µs)`.
type GroupOutcome = (Option<Timing>, (u64, u64, f64));

fn first_release(start: u64, period: u64) -> u64 {
    start.div_ceil(period) * period
}

struct Batch {
    release: u64,
    items: Vec<Transfer>,
}

struct RecBatch {
    items: Vec<(usize, Box<dyn AnyValue>)>,
}

struct ThreadSink {
    out: Vec<Vec<Transfer>>,
    rec: Vec<(usize, Box<dyn AnyValue>)>,
    snapshot: bool,
}

impl Sink for ThreadSink {
    fn send(&mut self, to_group: usize, t: Transfer) {
        self.out[to_group].push(t);
    }
    fn record(&mut self, channel: usize, _tick: u64, slot: &dyn AnySlot) -> Result<(), RunError> {
        if self.snapshot {
            self.rec.push((channel, slot.snapshot()));
        }
        Ok(())
    }
}

/// Sleeps until `at` (absolute deadline, so errors do not accumulate).
fn sleep_until(at: Instant) {
    loop {
        let now = Instant::now();
        if now >= at {
            return;
        }
        let left = at - now;
        if left > Duration::from_micros(200) {
            std::thread::sleep(left - Duration::from_micros(100));
        } else {
            std::hint::spin_loop();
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
