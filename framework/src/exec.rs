//! One rate group's tick: apply visible cross-group values, step the blocks in order (a
//! triggered block only when its event fired), hand out snapshots and recorded values, copy
//! latches. Shared by the lockstep and the real-time runner, so both compute the same thing.

use crate::block::{Cx, block_rng};
use crate::build::{GroupExec, OutLink};
use crate::port::AnySlot;
use std::time::Instant;

pub(crate) use crate::build::Transfer;

/// Where a group's tick puts its cross-group values and recorded values. The lockstep sink
/// takes boxed snapshots; the real-time runner's copies into preallocated ring frames.
pub(crate) trait Sink {
    /// The value of `link` (index `index` in the group's `out_links`) produced at release
    /// `m` travels to `link.to_group`, visible there from `m + link.latency`.
    fn send(&mut self, index: usize, link: &OutLink, m: u64);
    fn record(&mut self, channel: usize, tick: u64, slot: &dyn AnySlot) -> Result<(), RunError>;
}

/// A run stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    #[error("block {block:?} faulted at tick {tick} (t = {time_s:.3} s): {message}")]
    Fault { block: String, tick: u64, time_s: f64, message: String },
    #[error("block {block:?} could not start: {message}")]
    Prepare { block: String, message: String },
    #[error("recording failed: {0}")]
    Record(String),
    #[error("{0}")]
    Runner(String),
}

/// Per-block step-time statistics.
pub(crate) struct Timing {
    pub hist: Vec<hdrhistogram::Histogram<u64>>,
}

impl Timing {
    pub fn new(n: usize) -> Self {
        let h = hdrhistogram::Histogram::new_with_bounds(1, 3_600_000_000_000, 2).expect("valid bounds");
        Timing { hist: vec![h; n] }
    }
}

impl GroupExec {
    /// Applies every pending transfer visible at tick `m`; keeps the rest.
    pub fn apply_visible(&mut self, pending: &mut Vec<Transfer>, m: u64) {
        let mirrors = &self.mirrors;
        pending.retain(|t| {
            if t.visible <= m {
                let ok = mirrors[t.mirror].restore(&*t.value);
                debug_assert!(ok, "mirror type");
                false
            } else {
                true
            }
        });
    }

    /// Runs one release of this group at base tick `m`.
    pub fn tick(&mut self, m: u64, base_rate_hz: u32, sink: &mut dyn Sink, timing: Option<&mut Timing>) -> Result<(), RunError> {
        let period = self.info.period;
        let mut timing = timing;
        self.clock_error = None;
        for (bi, b) in self.blocks.iter_mut().enumerate() {
            if let Some((slot, last)) = &mut b.trigger {
                let seq = slot.event_seq().unwrap_or(0);
                if seq == *last {
                    continue;
                }
                *last = seq;
            }
            let mut cx = Cx { tick: m, base_rate_hz, period_ticks: period, rng: &mut b.rng, clock_error: &mut self.clock_error };
            crate::rt::set_stepping_block(Some(bi));
            let r = match timing.as_deref_mut() {
                Some(t) => {
                    let t0 = Instant::now();
                    let r = b.block.step(&mut cx);
                    let ns = t0.elapsed().as_nanos() as u64;
                    let _ = t.hist[bi].record(ns.max(1));
                    r
                }
                None => b.block.step(&mut cx),
            };
            crate::rt::set_stepping_block(None);
            if let Err(f) = r {
                return Err(RunError::Fault {
                    block: b.name.clone(),
                    tick: m,
                    time_s: m as f64 / f64::from(base_rate_hz),
                    message: f.0.into_owned(),
                });
            }
            for &li in &b.sends {
                let l = &self.out_links[li];
                if l.needed(m) {
                    sink.send(li, l, m);
                }
            }
            for r in &mut b.records {
                // Data outputs are recorded at every step; event outputs when they fired.
                if let Some(last) = &mut r.last_seq {
                    let seq = r.slot.event_seq().unwrap_or(0);
                    if seq == *last {
                        continue;
                    }
                    *last = seq;
                }
                sink.record(r.channel, m, &*r.slot)?;
            }
        }
        for b in &self.blocks {
            for (src, latch) in &b.latches {
                latch.copy_from(&**src);
            }
        }
        Ok(())
    }

    /// Prepares every block of the group ([`crate::Block::prepare`]), in execution order.
    pub fn prepare(&mut self) -> Result<(), RunError> {
        for b in &mut self.blocks {
            b.block.prepare().map_err(|f| RunError::Prepare { block: b.name.clone(), message: f.0.into_owned() })?;
        }
        Ok(())
    }

    /// Back to the initial state: blocks, port values, generators, trigger counters.
    pub fn reset(&mut self) {
        for b in &mut self.blocks {
            b.block.reset();
            b.rng = block_rng(b.seed, &b.name);
            for s in &b.outputs {
                s.reset();
            }
            for (_, l) in &b.latches {
                l.reset();
            }
            if let Some((_, last)) = &mut b.trigger {
                *last = 0;
            }
            for r in &mut b.records {
                if let Some(last) = &mut r.last_seq {
                    *last = 0;
                }
            }
        }
        for m in &self.mirrors {
            m.reset();
        }
    }
}
