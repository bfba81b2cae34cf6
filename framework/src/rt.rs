//! Real-time plumbing of the threaded runner: the monotonic clock and absolute sleeping
//! (`clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`, the call cyclictest measures), the
//! preallocated single-producer/single-consumer hand-over rings that carry cross-group values
//! and recorded samples without allocating, release (wake-up) latency histograms, memory
//! locking and stack prefaulting, and a per-thread marker that tells instrumentation (a
//! counting allocator in the tests) which threads are rate-group threads and how many
//! releases they have run.

use std::cell::{Cell, UnsafeCell};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::Thread;
use std::time::Duration;

// ---- clock -------------------------------------------------------------------------------

/// Nanoseconds of the monotonic clock (`CLOCK_MONOTONIC` on Linux, the clock
/// `std::time::Instant` uses there).
pub fn now_ns() -> u64 {
    #[cfg(target_os = "linux")]
    {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: valid pointer to a timespec owned by this frame.
        unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    }
    #[cfg(not(target_os = "linux"))]
    {
        static START: OnceLock<std::time::Instant> = OnceLock::new();
        START.get_or_init(std::time::Instant::now).elapsed().as_nanos() as u64 + 1
    }
}

/// Sleeps until the monotonic time `at_ns`: an absolute sleep to `at_ns - spin_ns`, then a busy
/// wait for the rest (`spin_ns = 0`: no busy wait, like cyclictest). Returns the time of
/// waking (≥ `at_ns`), so `returned - at_ns` is the release's wake-up latency.
pub fn sleep_until_ns(at_ns: u64, spin_ns: u64) -> u64 {
    let target = at_ns.saturating_sub(spin_ns);
    let mut now = now_ns();
    if now < target {
        #[cfg(target_os = "linux")]
        {
            let ts = libc::timespec { tv_sec: (target / 1_000_000_000) as libc::time_t, tv_nsec: (target % 1_000_000_000) as _ };
            // SAFETY: plain libc call with a valid timespec; EINTR is retried.
            while unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) } == libc::EINTR {}
        }
        #[cfg(not(target_os = "linux"))]
        std::thread::sleep(Duration::from_nanos(target - now));
        now = now_ns();
    }
    while now < at_ns {
        std::hint::spin_loop();
        now = now_ns();
    }
    now
}

// ---- release latency ---------------------------------------------------------------------

/// Wake-up latency (actual − planned release time) of one rate group's releases.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WakeLatency {
    /// Releases measured (every release of a paced run; none in a free run).
    pub samples: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

/// An HDR histogram of wake-up latencies in nanoseconds, 1 ns to 10 s, 3 significant digits;
/// recording never allocates (values past 10 s saturate).
pub(crate) struct LatencyHist(hdrhistogram::Histogram<u64>);

impl LatencyHist {
    pub fn new() -> Self {
        LatencyHist(hdrhistogram::Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("valid bounds"))
    }
    #[inline]
    pub fn record(&mut self, ns: u64) {
        self.0.saturating_record(ns.max(1));
    }
    pub fn summary(&self) -> Option<WakeLatency> {
        let h = &self.0;
        (!h.is_empty()).then(|| WakeLatency {
            samples: h.len(),
            p50_us: h.value_at_quantile(0.5) as f64 / 1e3,
            p99_us: h.value_at_quantile(0.99) as f64 / 1e3,
            p999_us: h.value_at_quantile(0.999) as f64 / 1e3,
            max_us: h.max() as f64 / 1e3,
        })
    }
}

// ---- control-thread marker ----------------------------------------------------------------

thread_local! {
    /// 0 on other threads; on a rate-group thread 1 + the releases it has completed.
    static CONTROL: Cell<u64> = const { Cell::new(0) };
}

/// On a rate-group thread of the real-time runner: the number of releases this thread has
/// completed so far (`Some(0)` before the first); `None` on any other thread. Cheap and
/// allocation-free, so a global allocator may call it (the allocation tests do).
pub fn control_thread_releases() -> Option<u64> {
    CONTROL.try_with(|c| c.get().checked_sub(1)).ok().flatten()
}

thread_local! {
    /// Rate group of this rate-group thread.
    static GROUP: Cell<u32> = const { Cell::new(0) };
    /// 1 + index (in execution order) of the block stepping on this thread; 0 between steps.
    static STEPPING: Cell<u32> = const { Cell::new(0) };
}

/// On a rate-group thread of the real-time runner, the block stepping right now:
/// `(rate group index, index in the group's execution order)`; `None` between steps and
/// on other threads. Allocation-free (for counting allocators that attribute allocations
/// to blocks).
pub fn stepping_block() -> Option<(usize, usize)> {
    control_thread_releases()?;
    let b = STEPPING.try_with(|c| c.get()).ok()?;
    let g = GROUP.try_with(|c| c.get()).ok()?;
    (b > 0).then(|| (g as usize, b as usize - 1))
}

/// The rate group index of this rate-group thread (`None` on other threads).
pub fn thread_group() -> Option<usize> {
    control_thread_releases()?;
    GROUP.try_with(|c| c.get() as usize).ok()
}

#[inline]
pub(crate) fn set_stepping_block(b: Option<usize>) {
    let _ = STEPPING.try_with(|c| c.set(b.map_or(0, |b| b as u32 + 1)));
}

pub(crate) fn set_thread_group(g: usize) {
    GROUP.with(|c| c.set(g as u32));
}

pub(crate) fn mark_control_thread(releases: Option<u64>) {
    CONTROL.with(|c| c.set(releases.map_or(0, |r| r + 1)));
}

// ---- memory ------------------------------------------------------------------------------

/// Locks all current and future pages of the process in RAM (`mlockall`), so a control
/// thread never waits for a page fault into swap or a lazily mapped page.
pub fn lock_memory() -> Result<(), String> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: plain libc call.
        let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if r != 0 {
            let e = std::io::Error::last_os_error();
            let mut lim = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
            // SAFETY: valid pointer to an rlimit owned by this frame.
            let limit = if unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) } == 0 {
                if lim.rlim_cur == libc::RLIM_INFINITY { "unlimited".to_string() } else { format!("{} kB", lim.rlim_cur / 1024) }
            } else {
                "unknown".to_string()
            };
            return Err(format!(
                "--mlockall: cannot lock the process's memory ({e}); the locked-memory limit is {limit}: run as root, give the binary CAP_IPC_LOCK (setcap cap_ipc_lock+ep), or raise the memlock limit (limits.conf `memlock unlimited`, systemd LimitMEMLOCK=infinity)"
            ));
        }
        Ok(())
    }
    #[cfg(not(target_os = "linux"))]
    Err("--mlockall is supported on Linux only".into())
}

/// Bytes of stack each rate-group thread touches before its first release.
pub const PREFAULT_STACK_BYTES: usize = 256 * 1024;

/// Touches `PREFAULT_STACK_BYTES` of the calling thread's stack so that its pages are mapped
/// (and, after `mlockall(MCL_FUTURE)`, locked) before the first release.
#[inline(never)]
pub fn prefault_stack() {
    let mut buf = [0u8; PREFAULT_STACK_BYTES];
    for i in (0..buf.len()).step_by(4096) {
        // SAFETY: in-bounds volatile write to a local array.
        unsafe { std::ptr::write_volatile(buf.as_mut_ptr().add(i), 1) };
    }
    std::hint::black_box(&buf);
}

// ---- following an external clock ---------------------------------------------------------

/// How a paced real-time run follows an external clock ([`crate::Cx::follow_clock`]): every
/// reported error (positive: the release came late against that clock) moves the release
/// clock of the whole program by `−gain × error`, at most `max_step_ns` per release. The
/// offset integrates the errors, so a constant phase error goes to zero and a constant
/// frequency difference `d` (ns per release) leaves `d / gain`; the small gain averages the
/// releases' own wake-up jitter, which is in every measured error. Errors of releases that
/// woke more than half a period late are not used (their phase says nothing about the
/// clock). All groups keep one release clock, so their logical-time relations hold.
#[derive(Clone, Debug)]
pub struct PhaseLock {
    pub gain: f64,
    pub max_step_ns: i64,
    offset_ns: i64,
    updates: u64,
}

impl PhaseLock {
    /// Gain 1/8, steps up to an eighth of the reporting group's period.
    pub fn new(period_ns: u64) -> PhaseLock {
        PhaseLock { gain: 0.125, max_step_ns: (period_ns / 8).max(1) as i64, offset_ns: 0, updates: 0 }
    }

    /// Takes one measured error; returns the new offset of the release clock, ns.
    pub fn update(&mut self, error_ns: i64) -> i64 {
        let step = (error_ns as f64 * self.gain).round() as i64;
        self.offset_ns -= step.clamp(-self.max_step_ns, self.max_step_ns);
        self.updates += 1;
        self.offset_ns
    }

    /// The release clock's offset so far, ns (negative: releases come earlier).
    pub fn offset_ns(&self) -> i64 {
        self.offset_ns
    }

    pub fn updates(&self) -> u64 {
        self.updates
    }
}

// ---- start gate --------------------------------------------------------------------------

/// Where the rate-group threads meet after preparing their blocks and before the release
/// clock starts: the last thread to arrive takes the epoch, so a slow preparation (a bus
/// that takes seconds to reach OP) delays the first release instead of the releases being
/// caught up back to back afterwards. A thread that failed, or could not start, aborts the
/// gate and every waiting thread returns `None`.
pub(crate) struct StartGate {
    state: std::sync::Mutex<(usize, bool, Option<u64>)>,
    cv: std::sync::Condvar,
    parties: usize,
}

impl StartGate {
    pub fn new(parties: usize) -> Self {
        StartGate { state: std::sync::Mutex::new((0, false, None)), cv: std::sync::Condvar::new(), parties }
    }

    /// Arrives (`ok`: this thread's preparation succeeded) and waits for the others; the
    /// epoch is `now + lead_ns` when the last one arrives. `None` if any party aborted.
    pub fn arrive(&self, ok: bool, lead_ns: u64) -> Option<u64> {
        let mut g = self.state.lock().unwrap_or_else(|e| e.into_inner());
        if !ok {
            g.1 = true;
            self.cv.notify_all();
            return None;
        }
        g.0 += 1;
        if g.0 == self.parties && !g.1 {
            g.2 = Some(now_ns() + lead_ns);
            self.cv.notify_all();
        }
        while g.2.is_none() && !g.1 {
            g = self.cv.wait(g).unwrap_or_else(|e| e.into_inner());
        }
        g.2
    }

    /// Makes every waiting and later arriving thread return `None` (no effect once the
    /// epoch is taken).
    pub fn abort(&self) {
        let mut g = self.state.lock().unwrap_or_else(|e| e.into_inner());
        g.1 = true;
        self.cv.notify_all();
    }
}

// ---- hand-over rings -----------------------------------------------------------------------

/// The counters of a single-producer/single-consumer ring of `cap` preallocated frames.
///
/// The producer fills frame `n` (index `n % cap`) only after the consumer has freed frame
/// `n - cap`, then publishes it; the consumer reads published frames in order and frees them
/// when it no longer needs their contents. The counters are the only synchronisation: a frame
/// belongs to exactly one side at a time (Release on publish/free, Acquire on wait), which is
/// what makes the slot accesses through [`Frames::get`] sound. Waiting spins briefly, then
/// parks (the other side unparks after each publish/free; parking has a 1 ms backstop).
/// Nothing here allocates after construction.
pub(crate) struct Gate {
    cap: u64,
    published: AtomicU64,
    freed: AtomicU64,
    producer_gone: AtomicBool,
    consumer_gone: AtomicBool,
    producer: OnceLock<Thread>,
    consumer: OnceLock<Thread>,
}

fn wait_for(cond: impl Fn() -> bool) {
    for _ in 0..200 {
        if cond() {
            return;
        }
        std::hint::spin_loop();
    }
    while !cond() {
        std::thread::park_timeout(Duration::from_millis(1));
    }
}

impl Gate {
    pub fn new(cap: usize) -> Self {
        Gate {
            cap: cap.max(1) as u64,
            published: AtomicU64::new(0),
            freed: AtomicU64::new(0),
            producer_gone: AtomicBool::new(false),
            consumer_gone: AtomicBool::new(false),
            producer: OnceLock::new(),
            consumer: OnceLock::new(),
        }
    }
    pub fn register_producer(&self) {
        let _ = self.producer.set(std::thread::current());
    }
    pub fn register_consumer(&self) {
        let _ = self.consumer.set(std::thread::current());
    }
    /// Producer: waits until frame `n` is free. False if the consumer has gone (nothing it
    /// writes will be read).
    pub fn acquire(&self, n: u64) -> bool {
        wait_for(|| n < self.freed.load(Ordering::Acquire) + self.cap || self.consumer_gone.load(Ordering::Acquire));
        !self.consumer_gone.load(Ordering::Acquire)
    }
    /// Producer: frames `..= n` are written.
    pub fn publish(&self, n: u64) {
        self.published.store(n + 1, Ordering::Release);
        if let Some(t) = self.consumer.get() {
            t.unpark();
        }
    }
    /// Consumer: waits until frame `n` is published. False if the producer stopped first.
    pub fn wait_published(&self, n: u64) -> bool {
        wait_for(|| self.published.load(Ordering::Acquire) > n || self.producer_gone.load(Ordering::Acquire));
        self.published.load(Ordering::Acquire) > n
    }
    /// Consumer: frames `..n` may be reused.
    pub fn free_to(&self, n: u64) {
        self.freed.fetch_max(n, Ordering::Release);
        if let Some(t) = self.producer.get() {
            t.unpark();
        }
    }
    pub fn published(&self) -> u64 {
        self.published.load(Ordering::Acquire)
    }
    pub fn producer_done(&self) {
        self.producer_gone.store(true, Ordering::Release);
        if let Some(t) = self.consumer.get() {
            t.unpark();
        }
    }
    pub fn consumer_done(&self) {
        self.consumer_gone.store(true, Ordering::Release);
        if let Some(t) = self.producer.get() {
            t.unpark();
        }
    }
}

/// The preallocated frames of one ring.
pub(crate) struct Frames<F> {
    cells: Box<[UnsafeCell<F>]>,
}

// SAFETY: a frame is accessed by one thread at a time, handed over through its `Gate` with
// Release/Acquire ordering (see `Gate`).
unsafe impl<F: Send> Sync for Frames<F> {}

impl<F> Frames<F> {
    pub fn new(cap: usize, mut make: impl FnMut() -> F) -> Self {
        Frames { cells: (0..cap.max(1)).map(|_| UnsafeCell::new(make())).collect() }
    }
    pub fn len(&self) -> usize {
        self.cells.len()
    }
    /// Frame `n` (index `n % len`).
    ///
    /// SAFETY: the caller owns frame `n` under the gate protocol (producer: acquired and not
    /// yet published; consumer: published and not yet freed) and holds no other reference to
    /// it.
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn get(&self, n: u64) -> &mut F {
        unsafe { &mut *self.cells[(n % self.cells.len() as u64) as usize].get() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sleeping_until_a_time_wakes_at_or_after_it() {
        let t = now_ns() + 2_000_000;
        let woke = sleep_until_ns(t, 0);
        assert!(woke >= t);
        let t = now_ns() + 300_000;
        assert!(sleep_until_ns(t, 100_000) >= t);
        // A time in the past returns at once.
        let past = now_ns() - 1000;
        assert!(sleep_until_ns(past, 0) >= past);
    }

    #[test]
    fn the_latency_histogram_reports_quantiles_and_nothing_when_empty() {
        let mut h = LatencyHist::new();
        assert_eq!(h.summary(), None);
        for ns in 1..=1000u64 {
            h.record(ns * 1000);
        }
        let s = h.summary().unwrap();
        assert_eq!(s.samples, 1000);
        assert!((s.p50_us - 500.0).abs() < 1.0, "{s:?}");
        assert!((s.p99_us - 990.0).abs() < 1.0, "{s:?}");
        assert!((s.p999_us - 999.0).abs() < 1.0, "{s:?}");
        assert!((s.max_us - 1000.0).abs() < 1.0, "{s:?}");
    }

    #[test]
    fn a_ring_hands_over_every_frame_in_order_and_never_overruns_the_consumer() {
        let gate = Gate::new(3);
        let frames = Frames::new(3, || 0u64);
        const N: u64 = 10_000;
        std::thread::scope(|s| {
            s.spawn(|| {
                gate.register_producer();
                for n in 0..N {
                    assert!(gate.acquire(n));
                    // SAFETY: acquired, not yet published.
                    unsafe { *frames.get(n) = n * 7 };
                    gate.publish(n);
                }
                gate.producer_done();
            });
            s.spawn(|| {
                gate.register_consumer();
                for n in 0..N {
                    assert!(gate.wait_published(n));
                    // SAFETY: published, not yet freed.
                    assert_eq!(unsafe { *frames.get(n) }, n * 7);
                    gate.free_to(n + 1);
                }
                assert!(!gate.wait_published(N), "the producer stopped: nothing more comes");
            });
        });
    }

    #[test]
    fn a_producer_stops_waiting_when_its_consumer_is_gone() {
        let gate = Gate::new(1);
        assert!(gate.acquire(0));
        gate.publish(0);
        gate.consumer_done();
        assert!(!gate.acquire(1), "frame 1 would wait forever for a consumer that left");
    }

    #[test]
    fn the_control_thread_marker_is_per_thread() {
        assert_eq!(control_thread_releases(), None);
        std::thread::spawn(|| {
            mark_control_thread(Some(0));
            assert_eq!(control_thread_releases(), Some(0));
            mark_control_thread(Some(5));
            assert_eq!(control_thread_releases(), Some(5));
        })
        .join()
        .unwrap();
        assert_eq!(control_thread_releases(), None);
    }

    /// A phase 100 µs late against the external clock plus a frequency difference of 50 ns
    /// per release: the loop removes the phase, leaves the drift's d / gain, and never steps
    /// more than its limit.
    #[test]
    fn phase_lock_removes_a_phase_offset_and_tracks_a_drift() {
        let period = 250_000u64;
        let mut lock = PhaseLock::new(period);
        let mut last = 0i64;
        let mut e = 0i64;
        for k in 0..4000i64 {
            // Where the release lands against the external clock: initial phase, drift, and
            // the release clock's correction so far.
            e = 100_000 + 50 * k + lock.offset_ns();
            let off = lock.update(e);
            assert!((off - last).abs() <= period as i64 / 8, "step {} at release {k}", off - last);
            last = off;
        }
        // (The steps are whole ns: any error that rounds to a 50 ns step is steady.)
        assert!((e - 400).abs() <= 4, "steady error {e} ns, expected d / gain = 400 ns");
        assert_eq!(lock.updates(), 4000);
    }

    #[test]
    fn start_gate_gives_everyone_the_same_epoch_or_nobody_one() {
        let g = StartGate::new(3);
        let epochs: Vec<Option<u64>> = std::thread::scope(|s| {
            let hs: Vec<_> = (0..3).map(|_| s.spawn(|| g.arrive(true, 1000))).collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert!(epochs[0].is_some() && epochs.iter().all(|e| *e == epochs[0]), "{epochs:?}");
        let g = StartGate::new(3);
        let epochs: Vec<Option<u64>> = std::thread::scope(|s| {
            let hs: Vec<_> = (0..3)
                .map(|i| {
                    let g = &g;
                    s.spawn(move || g.arrive(i != 1, 1000))
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert_eq!(epochs, vec![None, None, None]);
    }
}
