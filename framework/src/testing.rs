//! A harness that steps one block outside any graph, for unit tests of blocks.
//!
//! ```ignore
//! let mut h = Harness::new::<Gain>("(k: 2.0)", 1000);
//! let (u, y) = (h.input::<f64>("u"), h.output::<f64>("y"));
//! h.set(&u, 3.0);
//! h.step();
//! assert_eq!(h.get(&y), 6.0);
//! ```

use crate::block::{Block, BlockKind, Build, Cx, Fault, Rng, block_rng};
use crate::port::{AnySlot, Dir, EventCell, Ports, Slot, downcast_slot};
use crate::registry::{BuildError, ParamsText, Registry, parse_params};
use crate::signal::Signal;
use std::path::PathBuf;
use std::sync::Arc;

/// Drives one block: set its inputs, step it, read its outputs.
pub struct Harness {
    block: Box<dyn Block>,
    ports: Ports,
    tick: u64,
    base_rate_hz: u32,
    period_ticks: u32,
    rng: Rng,
    /// Whether [`Block::prepare`] ran (before the first step, as in a run).
    prepared: bool,
    clock_error: Option<i64>,
}

/// Handle on a harness-driven input.
pub struct TestIn<T> {
    slot: Arc<Slot<T>>,
}

/// Handle on a block output seen by the harness.
pub struct TestOut<T> {
    slot: Arc<Slot<T>>,
}

/// Options of [`Harness::with`].
pub struct HarnessOptions {
    /// Base rate of the (imaginary) graph in Hz.
    pub base_rate_hz: u32,
    /// Block period in base ticks; `None` builds it as event-triggered.
    pub period_ticks: Option<u32>,
    /// Folder for relative file params.
    pub dir: PathBuf,
    pub seed: u64,
}

impl Harness {
    /// Builds block kind `B` from RON params, running at `rate_hz`. Panics with the error.
    pub fn new<B: BlockKind>(params: &str, rate_hz: u32) -> Self {
        Self::try_new::<B>(params, rate_hz).unwrap_or_else(|e| panic!("building {}: {e}", B::KIND))
    }

    pub fn try_new<B: BlockKind>(params: &str, rate_hz: u32) -> Result<Self, String> {
        Self::with::<B>(params, HarnessOptions { base_rate_hz: rate_hz, period_ticks: Some(1), dir: PathBuf::from("."), seed: 0 })
    }

    pub fn with<B: BlockKind>(params: &str, o: HarnessOptions) -> Result<Self, String> {
        let registry = Registry::with_generic_blocks();
        let text = ParamsText { text: params.to_string(), origin: None, edited: false };
        let p: B::Params = parse_params(&text).map_err(|e| match e {
            BuildError::Params { message, .. } | BuildError::Block(message) => message,
        })?;
        let period_s = o.period_ticks.map(|t| f64::from(t) / f64::from(o.base_rate_hz));
        let mut b =
            Build { name: "dut", period_s, base_rate_hz: o.base_rate_hz, dir: &o.dir, registry: &registry, ports: Ports::default() };
        let block = B::build(p, &mut b)?;
        if let Some(e) = b.ports.errors.first() {
            return Err(e.clone());
        }
        // Prepared at once (a block opening a socket is ready to receive as soon as the test
        // has its harness, as in a run where every block is prepared before the first step).
        let mut block: Box<dyn Block> = Box::new(block);
        block.prepare().map_err(|f| format!("prepare: {f}"))?;
        Ok(Harness {
            block,
            ports: b.ports,
            tick: 0,
            base_rate_hz: o.base_rate_hz,
            period_ticks: o.period_ticks.unwrap_or(1),
            rng: block_rng(o.seed, "dut"),
            prepared: true,
            clock_error: None,
        })
    }

    fn decl(&self, name: &str, dir: Dir) -> &crate::port::PortDecl {
        self.ports.decls.iter().find(|d| d.name == name && d.dir == dir).unwrap_or_else(|| {
            panic!("block has no {dir:?} port {name:?}; ports: {:?}", self.ports.decls.iter().map(|d| &d.name).collect::<Vec<_>>())
        })
    }

    /// Drives input `name` from the harness (its value starts at `T::default()`).
    pub fn input<T: Signal>(&mut self, name: &str) -> TestIn<T> {
        let d = self.decl(name, Dir::In);
        let slot = Slot::new(T::default());
        let any: Arc<dyn AnySlot> = slot.clone();
        assert!(d.link.as_ref().expect("link").bind(&any), "input {name:?} is {}, not {}", d.info.name, T::type_name());
        TestIn { slot }
    }

    /// Observes output `name`.
    pub fn output<T: Signal>(&self, name: &str) -> TestOut<T> {
        let d = self.decl(name, Dir::Out);
        let slot = downcast_slot::<T>(d.slot.as_ref().expect("slot"))
            .unwrap_or_else(|| panic!("output {name:?} is {}, not {}", d.info.name, T::type_name()));
        TestOut { slot }
    }

    pub fn set<T: Signal>(&mut self, port: &TestIn<T>, v: T) {
        // SAFETY: the harness is single-threaded and no block is stepping.
        unsafe { *port.slot.get_mut() = v }
    }

    /// Fires an event input once with `payload`.
    pub fn fire<P: Signal>(&mut self, port: &TestIn<EventCell<P>>, payload: P) {
        // SAFETY: as above.
        let e = unsafe { port.slot.get_mut() };
        e.seq += 1;
        e.payload = payload;
    }

    pub fn get<T: Signal>(&self, port: &TestOut<T>) -> T {
        // SAFETY: as above.
        unsafe { port.slot.get() }.clone()
    }

    /// Steps once and advances logical time by one period; panics on a fault.
    pub fn step(&mut self) {
        if let Err(f) = self.try_step() {
            panic!("block faulted at tick {}: {f}", self.tick);
        }
    }

    pub fn try_step(&mut self) -> Result<(), Fault> {
        if !self.prepared {
            self.prepare()?;
        }
        self.clock_error = None;
        let mut cx = Cx {
            tick: self.tick,
            base_rate_hz: self.base_rate_hz,
            period_ticks: self.period_ticks,
            rng: &mut self.rng,
            clock_error: &mut self.clock_error,
        };
        let r = self.block.step(&mut cx);
        self.tick += u64::from(self.period_ticks);
        r
    }

    /// What the last step reported with [`Cx::follow_clock`].
    pub fn clock_error(&self) -> Option<i64> {
        self.clock_error
    }

    /// Runs [`Block::prepare`] (the first step does it too, as a run does before its first
    /// release); an error is returned as it would stop a run.
    pub fn prepare(&mut self) -> Result<(), Fault> {
        self.block.prepare()?;
        self.prepared = true;
        Ok(())
    }

    pub fn step_n(&mut self, n: usize) {
        for _ in 0..n {
            self.step();
        }
    }

    /// Logical time of the next step in seconds.
    pub fn time_s(&self) -> f64 {
        self.tick as f64 / f64::from(self.base_rate_hz)
    }

    pub fn reset(&mut self) {
        self.block.reset();
        for d in &self.ports.decls {
            if let Some(s) = &d.slot {
                s.reset();
            }
        }
        self.tick = 0;
    }

    pub fn finish(&mut self) -> Result<(), Fault> {
        self.block.finish()
    }

    /// Whether the block declared itself without direct feedthrough.
    pub fn direct_feedthrough(&self) -> bool {
        self.ports.feedthrough
    }
}

impl<T> Clone for TestIn<T> {
    fn clone(&self) -> Self {
        TestIn { slot: self.slot.clone() }
    }
}
