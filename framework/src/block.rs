//! The block trait, its build context and its step context.

use crate::port::{AnySlot, AnyValue, ErasedOut, EventIn, EventOut, In, Out, Ports, PulseSource};
use crate::signal::Signal;
use serde::{Serialize, de::DeserializeOwned};
use std::borrow::Cow;
use std::path::Path;
use std::sync::Arc;

/// The signal types known by name (what a block may ask of the registry while it is built;
/// implemented by [`crate::registry::Registry`], a higher layer).
pub trait SignalTypes {
    /// A default-valued slot of the signal type `type_name`.
    fn signal(&self, type_name: &str) -> Option<&Arc<dyn AnySlot>>;
    /// Every registered type name.
    fn signal_names(&self) -> Box<dyn Iterator<Item = &str> + '_>;
}

/// Nanoseconds of logical time at base tick `tick`.
#[inline]
pub fn tick_ns(tick: u64, base_rate_hz: u32) -> u64 {
    ((u128::from(tick) * 1_000_000_000u128) / u128::from(base_rate_hz)) as u64
}

/// Per-block deterministic random number generator (seeded from the graph seed and the block
/// name; see [`block_rng`]).
pub type Rng = rand_chacha::ChaCha8Rng;

/// Derives a block's generator from the graph seed and the block name (FNV-1a, so it never
/// changes between builds or platforms).
pub fn block_rng(seed: u64, name: &str) -> Rng {
    use rand::SeedableRng;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in seed.to_le_bytes().iter().chain(name.as_bytes()) {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    Rng::seed_from_u64(h)
}

/// A block failed at run time; the runner stops and reports block, tick and message.
#[derive(Debug, Clone, PartialEq)]
pub struct Fault(pub Cow<'static, str>);

impl Fault {
    pub fn new(msg: impl Into<Cow<'static, str>>) -> Self {
        Fault(msg.into())
    }
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// A block instance: what the runtime steps.
pub trait Block: Send + 'static {
    /// Computes outputs from inputs and state. Called at the block's rate, or when its trigger
    /// fires. Must not allocate, lock, do I/O or read the wall clock on a 1 kHz path.
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault>;

    /// Returns the block to its initial state (the runtime resets the port values itself).
    fn reset(&mut self) {}

    /// Called at the start of every run before the block's first release, on the thread
    /// that will step it (a real-time run: the rate group's thread, after its priority and
    /// CPU are set and before the release clock starts, so no release is delayed by it).
    /// May block, allocate and do I/O: open a bus, a socket, wait for devices. A run that
    /// continues an earlier one calls it again, so it must do nothing when already prepared.
    /// An error stops the run before any block steps and is reported with the block's name.
    fn prepare(&mut self) -> Result<(), Fault> {
        Ok(())
    }

    /// Called once after the last tick (flush a sink, report). May do I/O.
    fn finish(&mut self) -> Result<(), Fault> {
        Ok(())
    }

    /// A human-readable result of the run (a monitor's verdict, counters), printed under the
    /// run summary with the block's name. Called after [`Block::finish`].
    fn summary(&self) -> Option<String> {
        None
    }
}

/// A block kind that the [`Registry`] can build from RON params.
pub trait BlockKind: Block + Sized {
    /// The `kind` name used in graph files.
    const KIND: &'static str;
    /// The block's own source file (`include_str!("this_file.rs")`): `gaitflow blocks KIND`
    /// prints its module doc (`//!` lines), so the doc lives in exactly one place.
    const SOURCE: &'static str;
    /// Parameters, deserialised with `deny_unknown_fields`; `Default` holds the documented
    /// defaults.
    type Params: Serialize + DeserializeOwned + Default;

    /// Declares ports on `b` and builds the block. Errors name what was expected.
    fn build(params: Self::Params, b: &mut Build<'_>) -> Result<Self, String>;
}

/// What a block constructor sees: its name and timing, and the port builder.
pub struct Build<'a> {
    /// Block name in the graph.
    pub name: &'a str,
    /// Period of the block's rate group in seconds; `None` for event-triggered blocks.
    pub period_s: Option<f64>,
    /// Base (fastest) rate of the graph in Hz.
    pub base_rate_hz: u32,
    /// Folder of the graph file that declared the block (relative file params resolve here).
    pub dir: &'a Path,
    /// The signal types of the registry building the graph (a replay source makes ports of a
    /// type it learns from a recording).
    pub registry: &'a dyn SignalTypes,
    pub(crate) ports: Ports,
}

impl std::ops::Deref for Build<'_> {
    type Target = Ports;
    fn deref(&self) -> &Ports {
        &self.ports
    }
}
impl std::ops::DerefMut for Build<'_> {
    fn deref_mut(&mut self) -> &mut Ports {
        &mut self.ports
    }
}

impl Build<'_> {
    /// The block's period, or an error naming the block if it is event-triggered.
    pub fn require_period(&self) -> Result<f64, String> {
        self.period_s.ok_or_else(|| {
            format!("block {:?} needs a fixed rate (it integrates over time); give it `rate:` instead of `trigger:`", self.name)
        })
    }

    /// Resolves a file parameter relative to the graph file's folder.
    pub fn path(&self, p: &str) -> std::path::PathBuf {
        let p = Path::new(p);
        if p.is_absolute() { p.to_path_buf() } else { self.dir.join(p) }
    }
}

/// What a block sees while it steps: its ports, logical time and its generator.
pub struct Cx<'a> {
    pub(crate) tick: u64,
    pub(crate) base_rate_hz: u32,
    pub(crate) period_ticks: u32,
    pub(crate) rng: &'a mut Rng,
    /// What [`Cx::follow_clock`] reported in this release.
    pub(crate) clock_error: &'a mut Option<i64>,
}

impl<'a> Cx<'a> {
    /// Reads an input.
    #[inline(always)]
    pub fn get<'s, T: Signal>(&'s self, port: &'s In<T>) -> &'s T {
        // SAFETY: `&self` is held as long as the result lives, and every write needs
        // `&mut self`; slots are accessed by this thread only (see `port`).
        unsafe { port.read() }
    }

    /// Writes an output.
    #[inline(always)]
    pub fn set<T: Signal>(&mut self, port: &Out<T>, value: T) {
        // SAFETY: exclusive through `&mut self`.
        unsafe { *port.slot.get_mut() = value }
    }

    /// Mutable access to an output's value (for in-place updates of larger signals).
    #[inline(always)]
    pub fn out<'s, T: Signal>(&'s mut self, port: &'s Out<T>) -> &'s mut T {
        // SAFETY: exclusive through `&mut self`.
        unsafe { port.slot.get_mut() }
    }

    /// Copies an input's value into an output (`clone_from`: allocation-free for fixed-size
    /// signals, reusing the output's buffers for others).
    #[inline(always)]
    pub fn copy<T: Signal>(&mut self, from: &In<T>, to: &Out<T>) {
        // SAFETY: the output is exclusive through `&mut self`; the input is read through a
        // shared reference to a different slot (checked: an input bound to the very output
        // holds its value already).
        unsafe {
            let src: *const T = from.read();
            let dst: *mut T = to.slot.get_mut();
            if !std::ptr::eq(src, dst) {
                (*dst).clone_from(&*src);
            }
        }
    }

    /// The value an output currently holds (what this block wrote last).
    #[inline(always)]
    pub fn last<'s, T: Signal>(&'s self, port: &'s Out<T>) -> &'s T {
        // SAFETY: shared through `&self`.
        unsafe { port.slot.get() }
    }

    /// Fires an event with a payload.
    #[inline(always)]
    pub fn emit<P: Signal>(&mut self, port: &EventOut<P>, payload: P) {
        // SAFETY: exclusive through `&mut self`.
        let e = unsafe { port.slot.get_mut() };
        e.seq += 1;
        e.payload = payload;
    }

    /// Number of pulses on an event input since this block last looked (0 if none).
    #[inline(always)]
    pub fn pulses<E: PulseSource>(&self, port: &E) -> u64 {
        let seq = port.current_seq();
        let seen = port.seen_cell().get();
        // After a reset the counter restarts below what this input saw last.
        let n = if seq >= seen { seq - seen } else { seq };
        port.seen_cell().set(seq);
        n
    }

    /// The payload of the latest pulse if the event fired since this block last looked.
    #[inline(always)]
    pub fn event<'p, P: Signal>(&'p self, port: &'p EventIn<P>) -> Option<&'p P> {
        // SAFETY: shared through `&self`.
        let cell = unsafe { port.inner.read() };
        (self.pulses(port) > 0).then_some(&cell.payload)
    }

    /// Writes a run-time typed output; false if `value` has another type.
    pub fn set_erased(&mut self, port: &ErasedOut, value: &dyn AnyValue) -> bool {
        port.slot.restore(value)
    }

    /// Logical time in base ticks since the start of the run.
    #[inline(always)]
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Logical time in seconds.
    #[inline(always)]
    pub fn time_s(&self) -> f64 {
        self.tick as f64 / f64::from(self.base_rate_hz)
    }

    /// The block's period in seconds (for a triggered block: its group's period).
    #[inline(always)]
    pub fn dt_s(&self) -> f64 {
        f64::from(self.period_ticks) / f64::from(self.base_rate_hz)
    }

    /// Reports that this release came `error_ns` late (negative: early) against an external
    /// clock the block follows — a bus whose devices run on their own clock (EtherCAT
    /// distributed clocks), a camera trigger. In a paced real-time run the runner moves the
    /// release clock of the whole program to follow it (see [`crate::rt::PhaseLock`]); the
    /// first group to report owns the clock, reports of other groups are ignored. Lockstep
    /// and free runs ignore it, and it never changes logical time, so recordings do not
    /// depend on it.
    #[inline(always)]
    pub fn follow_clock(&mut self, error_ns: i64) {
        *self.clock_error = Some(error_ns);
    }

    /// The block's own seeded generator.
    #[inline(always)]
    pub fn rng(&mut self) -> &mut Rng {
        self.rng
    }
}

/// Extracts the module doc (`//!` lines) from a source file.
pub fn module_doc(source: &str) -> String {
    let mut out = String::new();
    for line in source.lines() {
        let t = line.trim_start();
        if let Some(rest) = t.strip_prefix("//!") {
            out.push_str(rest.strip_prefix(' ').unwrap_or(rest));
            out.push('\n');
        } else if !t.is_empty() && !out.is_empty() {
            break;
        }
    }
    out.trim_end().to_string()
}
