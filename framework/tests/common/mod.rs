//! Test-only blocks for the framework's integration tests.
#![allow(dead_code)]

use gaitflow_framework::golden::Recording;
use gaitflow_framework::prelude::*;
use gaitflow_framework::{Program, Registry, RunOptions, build, load_str};

/// Outputs `offset + tick` at every step (so 0 means "never written").
pub struct TickOut {
    offset: f64,
    y: Out<f64>,
}
#[derive(Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TickOutParams {
    pub offset: f64,
}
impl BlockKind for TickOut {
    const KIND: &'static str = "TickOut";
    const SOURCE: &'static str = "//! Outputs offset + tick.";
    type Params = TickOutParams;
    fn build(p: TickOutParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(TickOut { offset: p.offset, y: b.output("y", "offset + tick") })
    }
}
impl Block for TickOut {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let v = self.offset + cx.tick() as f64;
        cx.set(&self.y, v);
        Ok(())
    }
}

/// Fires event `ev` (payload = tick) at the listed ticks.
pub struct Emit {
    at: Vec<u64>,
    ev: EventOut<f64>,
}
#[derive(Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct EmitParams {
    pub at: Vec<u64>,
}
impl BlockKind for Emit {
    const KIND: &'static str = "Emit";
    const SOURCE: &'static str = "//! Fires at given ticks.";
    type Params = EmitParams;
    fn build(p: EmitParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(Emit { at: p.at, ev: b.event_out("ev", "pulse") })
    }
}
impl Block for Emit {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        if self.at.contains(&cx.tick()) {
            let t = cx.tick() as f64;
            cx.emit(&self.ev, t);
        }
        Ok(())
    }
}

/// Counts pulses on `ev`; outputs the count and the tick it last ran at.
pub struct Count {
    n: f64,
    ev: EventIn<f64>,
    count: Out<f64>,
    ran_at: Out<f64>,
}
impl BlockKind for Count {
    const KIND: &'static str = "Count";
    const SOURCE: &'static str = "//! Counts pulses.";
    type Params = TickOutParams;
    fn build(_: TickOutParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(Count { n: 0.0, ev: b.event_in("ev", "pulses"), count: b.output("count", "pulses so far"), ran_at: b.output("ran_at", "tick") })
    }
}
impl Block for Count {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        self.n += cx.pulses(&self.ev) as f64;
        let (n, t) = (self.n, cx.tick() as f64);
        cx.set(&self.count, n);
        cx.set(&self.ran_at, t);
        Ok(())
    }
    fn reset(&mut self) {
        self.n = 0.0;
    }
}

/// Burns wall time in `step()` (only to test the real-time runner with slow blocks).
pub struct Busy {
    micros: u64,
    u: In<f64>,
    y: Out<f64>,
}
#[derive(Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct BusyParams {
    pub micros: u64,
}
impl BlockKind for Busy {
    const KIND: &'static str = "Busy";
    const SOURCE: &'static str = "//! Spins.";
    type Params = BusyParams;
    fn build(p: BusyParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(Busy { micros: p.micros, u: b.input("u", "in"), y: b.output("y", "u + 1") })
    }
}
impl Block for Busy {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let t0 = std::time::Instant::now();
        while t0.elapsed().as_micros() < u128::from(self.micros) {
            std::hint::spin_loop();
        }
        let v = *cx.get(&self.u) + 1.0;
        cx.set(&self.y, v);
        Ok(())
    }
}

/// Allocates a vector in every step (the allocation tests' negative control).
pub struct Alloc {
    y: Out<f64>,
}
impl BlockKind for Alloc {
    const KIND: &'static str = "Alloc";
    const SOURCE: &'static str = "//! Allocates.";
    type Params = TickOutParams;
    fn build(_: TickOutParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(Alloc { y: b.output("y", "length of a fresh vector") })
    }
}
impl Block for Alloc {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let v = std::hint::black_box(vec![1.0f64; 3 + (cx.tick() % 5) as usize]);
        cx.set(&self.y, v.len() as f64);
        Ok(())
    }
}

/// Takes `delay_ms` to prepare (like a bus that needs time to reach OP), or fails to
/// (`fail`); outputs how often it was prepared, and whether that happened on the thread that
/// steps it.
pub struct SlowStart {
    delay_ms: u64,
    fail: bool,
    prepared: u32,
    thread: Option<std::thread::ThreadId>,
    steps: u64,
    n: Out<f64>,
    same_thread: Out<f64>,
}
#[derive(Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SlowStartParams {
    pub delay_ms: u64,
    pub fail: bool,
}
impl BlockKind for SlowStart {
    const KIND: &'static str = "SlowStart";
    const SOURCE: &'static str = "//! Prepares slowly.";
    type Params = SlowStartParams;
    fn build(p: SlowStartParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(SlowStart {
            delay_ms: p.delay_ms,
            fail: p.fail,
            prepared: 0,
            thread: None,
            steps: 0,
            n: b.output("n", "times prepared before this step"),
            same_thread: b.output("same_thread", "1 if prepared on the stepping thread, else 0"),
        })
    }
}
impl Block for SlowStart {
    fn prepare(&mut self) -> Result<(), Fault> {
        std::thread::sleep(std::time::Duration::from_millis(self.delay_ms));
        if self.fail {
            return Err(Fault::new("no device answered on the test link"));
        }
        self.prepared += 1;
        self.thread = Some(std::thread::current().id());
        Ok(())
    }
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        if self.fail {
            return Err(Fault::new("stepped although its preparation failed"));
        }
        self.steps += 1;
        cx.set(&self.n, f64::from(self.prepared));
        cx.set(&self.same_thread, if self.thread == Some(std::thread::current().id()) { 1.0 } else { 0.0 });
        Ok(())
    }
}

/// Reports a constant error against an external clock every step (`Cx::follow_clock`).
pub struct Follower {
    error_ns: i64,
    y: Out<f64>,
}
#[derive(Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct FollowerParams {
    pub error_us: f64,
}
impl BlockKind for Follower {
    const KIND: &'static str = "Follower";
    const SOURCE: &'static str = "//! Follows a clock.";
    type Params = FollowerParams;
    fn build(p: FollowerParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(Follower { error_ns: (p.error_us * 1e3) as i64, y: b.output("y", "the tick") })
    }
}
impl Block for Follower {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        cx.follow_clock(self.error_ns);
        let t = cx.tick() as f64;
        cx.set(&self.y, t);
        Ok(())
    }
}

pub fn registry() -> Registry {
    let mut r = Registry::with_generic_blocks();
    r.add::<TickOut>().add::<Emit>().add::<Count>().add::<Busy>().add::<Alloc>().add::<SlowStart>().add::<Follower>();
    r
}

pub fn program(text: &str) -> Program {
    let spec = load_str(text, "test.ron", std::path::Path::new("."), &[]).unwrap_or_else(|e| panic!("{e}"));
    build(spec, &registry()).unwrap_or_else(|e| panic!("{e}"))
}

/// Builds a graph and returns the error text (panics if it builds).
pub fn build_error(text: &str) -> String {
    let spec = match load_str(text, "bad.ron", std::path::Path::new("."), &[]) {
        Ok(s) => s,
        Err(e) => return e.to_string(),
    };
    match build(spec, &registry()) {
        Ok(_) => panic!("graph unexpectedly built"),
        Err(e) => e.to_string(),
    }
}

pub fn record(text: &str, ticks: u64) -> Recording {
    let mut p = program(text);
    let (_, bytes) = p.run_to_mcap(ticks, None, &RunOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    Recording::from_mcap(&bytes).unwrap()
}

/// `(tick, value)` of a scalar channel at base rate `hz`.
pub fn by_tick(rec: &Recording, topic: &str, hz: f64) -> Vec<(u64, f64)> {
    rec.scalars(topic).unwrap_or_else(|| panic!("no channel {topic}")).into_iter().map(|(t, v)| ((t * hz).round() as u64, v)).collect()
}

/// Asserts two MCAP recordings are byte-identical; on failure reports the first difference.
pub fn assert_same_mcap(a: &[u8], b: &[u8]) {
    if a != b {
        let (ra, rb) = (Recording::from_mcap(a).unwrap(), Recording::from_mcap(b).unwrap());
        match gaitflow_framework::golden::compare(&ra, &rb, 0.0) {
            Some(m) => panic!("recordings differ: {m}"),
            None => panic!("recordings differ in bytes ({} vs {}) but not in content", a.len(), b.len()),
        }
    }
}
