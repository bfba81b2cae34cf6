//! UnitDelay: `y(k) = u(k − 1)`, `y(0) = initial` — one tick of delay.
//!
//! The block declares no direct feedthrough, so it breaks algebraic loops: the runtime hands
//! it the previous tick's value of a same-rate input (a latch), and the block passes that on.
//! On a wire from another rate group the input already arrives with the logical-execution-time
//! delay, and no further delay is added.
//!
//! Ports: input `u` (f64, required); output `y` (f64).
//! Params: `initial` — output at the first tick (default 0.0; finite).

use super::finite;
use crate::prelude::*;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UnitDelayParams {
    /// Output at the first tick.
    pub initial: f64,
}

impl Default for UnitDelayParams {
    fn default() -> Self {
        UnitDelayParams { initial: 0.0 }
    }
}

pub struct UnitDelay {
    initial: f64,
    started: bool,
    u: In<f64>,
    y: Out<f64>,
}

impl BlockKind for UnitDelay {
    const KIND: &'static str = "UnitDelay";
    const SOURCE: &'static str = include_str!("unit_delay.rs");
    type Params = UnitDelayParams;

    fn build(p: UnitDelayParams, b: &mut Build<'_>) -> Result<Self, String> {
        let initial = finite("initial", p.initial)?;
        b.no_direct_feedthrough();
        Ok(UnitDelay { initial, started: false, u: b.input("u", "input (read one tick late)"), y: b.output("y", "u of the previous tick") })
    }
}

impl Block for UnitDelay {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        // The input is latched by the runtime: it holds u(k − 1) (see the module doc).
        let y = if self.started { *cx.get(&self.u) } else { self.initial };
        self.started = true;
        cx.set(&self.y, y);
        Ok(())
    }

    fn reset(&mut self) {
        self.started = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    #[test]
    fn has_no_direct_feedthrough() {
        let h = Harness::new::<UnitDelay>("", 1000);
        assert!(!h.direct_feedthrough());
    }

    /// The harness does not latch: the value set before step k plays the latch, i.e. u(k − 1).
    #[test]
    fn outputs_initial_then_the_latched_input() {
        let mut h = Harness::new::<UnitDelay>("(initial: 1.5)", 1000);
        let (u, y) = (h.input::<f64>("u"), h.output::<f64>("y"));
        h.set(&u, 9.0); // latch content at tick 0 is meaningless: the output is `initial`
        h.step();
        assert_eq!(h.get(&y), 1.5);
        h.set(&u, 4.0);
        h.step();
        assert_eq!(h.get(&y), 4.0);
        h.reset();
        h.step();
        assert_eq!(h.get(&y), 1.5, "reset restarts at initial");
    }

    #[test]
    fn rejects_non_finite_initial() {
        let e = Harness::try_new::<UnitDelay>("(initial: inf)", 1000).err().expect("must fail");
        assert!(e.contains("initial") && e.contains("inf"), "{e}");
    }
}
