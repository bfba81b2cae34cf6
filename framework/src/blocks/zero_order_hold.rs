//! ZeroOrderHold: samples `u` at every `sample_ticks`-th step of the block and holds it.
//!
//! `y(k) = u(n · floor(k / n))` with `k` counting the block's own steps (from 0) and
//! `n = sample_ticks`; the first step samples. Counting steps, not base ticks, makes it a
//! sample-and-hold when the block is triggered by an event. The output at a sampling step is
//! the current input (direct feedthrough).
//!
//! Generic: `u` and `y` carry one signal type, inferred from the wires (any registered type).
//!
//! Ports: input `u` (T, required); output `y` (T).
//! Params: `sample_ticks` — steps per sample, ≥ 1 (default 1 = pass-through).

use crate::prelude::*;
use crate::registry::GenericKind;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZeroOrderHoldParams {
    /// Sample every this many steps of the block.
    pub sample_ticks: u32,
}

impl Default for ZeroOrderHoldParams {
    fn default() -> Self {
        ZeroOrderHoldParams { sample_ticks: 1 }
    }
}

pub struct ZeroOrderHold<T: Signal = f64> {
    n: u32,
    phase: u32,
    u: In<T>,
    /// Holds the last sample between sampling steps (nothing else writes it).
    y: Out<T>,
}

impl<T: Signal> BlockKind for ZeroOrderHold<T> {
    const KIND: &'static str = "ZeroOrderHold";
    const SOURCE: &'static str = include_str!("zero_order_hold.rs");
    type Params = ZeroOrderHoldParams;

    fn build(p: ZeroOrderHoldParams, b: &mut Build<'_>) -> Result<Self, String> {
        if p.sample_ticks == 0 {
            return Err("sample_ticks must be ≥ 1, found 0".into());
        }
        Ok(ZeroOrderHold { n: p.sample_ticks, phase: 0, u: b.input("u", "input to sample"), y: b.output("y", "last sample of u") })
    }
}

impl<T: Signal> GenericKind for ZeroOrderHold<T> {
    type Of = T;
    fn type_port(name: &str) -> bool {
        matches!(name, "u" | "y")
    }
}

impl<T: Signal> Block for ZeroOrderHold<T> {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        if self.phase == 0 {
            cx.copy(&self.u, &self.y);
        }
        self.phase = if self.phase + 1 >= self.n { 0 } else { self.phase + 1 };
        Ok(())
    }

    fn reset(&mut self) {
        // The runtime resets `y` to the default value.
        self.phase = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    #[test]
    fn samples_every_n_steps_and_holds() {
        let mut h = Harness::new::<ZeroOrderHold>("(sample_ticks: 3)", 1000);
        let (u, y) = (h.input::<f64>("u"), h.output::<f64>("y"));
        let mut seen = Vec::new();
        for k in 0..8 {
            h.set(&u, k as f64);
            h.step();
            seen.push(h.get(&y));
        }
        assert_eq!(seen, [0.0, 0.0, 0.0, 3.0, 3.0, 3.0, 6.0, 6.0]);
        assert!(h.direct_feedthrough());
    }

    #[test]
    fn default_passes_through() {
        let mut h = Harness::new::<ZeroOrderHold>("", 1000);
        let (u, y) = (h.input::<f64>("u"), h.output::<f64>("y"));
        for x in [1.0, -2.0, 3.5] {
            h.set(&u, x);
            h.step();
            assert_eq!(h.get(&y), x);
        }
    }

    #[test]
    fn reset_resamples_at_once() {
        let mut h = Harness::new::<ZeroOrderHold>("(sample_ticks: 10)", 1000);
        let (u, y) = (h.input::<f64>("u"), h.output::<f64>("y"));
        h.set(&u, 1.0);
        h.step_n(2);
        h.reset();
        h.set(&u, 2.0);
        h.step();
        assert_eq!(h.get(&y), 2.0);
    }

    #[test]
    fn rejects_zero_sample_ticks() {
        let e = Harness::try_new::<ZeroOrderHold>("(sample_ticks: 0)", 1000).err().expect("must fail");
        assert!(e.contains("sample_ticks") && e.contains("found 0"), "{e}");
    }
}
