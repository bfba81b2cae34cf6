//! Step: `y = initial` for `t < time_s`, `y = final_value` for `t ≥ time_s`.
//!
//! `t` is the logical time of the step (`tick / base_rate`), so a step time that is a whole
//! number of ticks switches exactly at that tick.
//!
//! Generic: `y` carries f64 or a fixed-size vector, inferred from the wire it drives; the
//! values are one number for every element or one per element.
//!
//! Ports: output `y` (T).
//! Params: `time_s` — switching time in s (default 1.0); `initial` — value before (default
//! 0.0); `final_value` — value from `time_s` on (default 1.0). All must be finite.

use super::elementwise::{Elementwise, Scalars};
use super::finite;
use crate::prelude::*;
use crate::registry::GenericKind;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StepParams {
    /// Switching time in seconds.
    pub time_s: f64,
    /// Output before `time_s` (one, or one per element).
    pub initial: Scalars,
    /// Output from `time_s` on (one, or one per element).
    pub final_value: Scalars,
}

impl Default for StepParams {
    fn default() -> Self {
        StepParams { time_s: 1.0, initial: Scalars::All(0.0), final_value: Scalars::All(1.0) }
    }
}

pub struct Step<T: Elementwise = f64> {
    time_s: f64,
    initial: T,
    final_value: T,
    y: Out<T>,
}

impl<T: Elementwise> BlockKind for Step<T> {
    const KIND: &'static str = "Step";
    const SOURCE: &'static str = include_str!("step.rs");
    type Params = StepParams;

    fn build(p: StepParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(Step {
            time_s: finite("time_s", p.time_s)?,
            initial: p.initial.finite("initial")?,
            final_value: p.final_value.finite("final_value")?,
            y: b.output("y", "initial before time_s, final_value from time_s on"),
        })
    }
}

impl<T: Elementwise> GenericKind for Step<T> {
    type Of = T;
    fn type_port(name: &str) -> bool {
        name == "y"
    }
}

impl<T: Elementwise> Block for Step<T> {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let y = if cx.time_s() < self.time_s { self.initial } else { self.final_value };
        cx.set(&self.y, y);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    #[test]
    fn switches_exactly_at_time_s() {
        let mut h = Harness::new::<Step>("(time_s: 0.003, initial: 2.0, final_value: -1.0)", 1000);
        let y = h.output::<f64>("y");
        let mut seen = Vec::new();
        for _ in 0..5 {
            h.step();
            seen.push(h.get(&y));
        }
        assert_eq!(seen, [2.0, 2.0, 2.0, -1.0, -1.0]);
    }

    #[test]
    fn step_at_zero_is_final_from_the_start() {
        let mut h = Harness::new::<Step>("(time_s: 0.0)", 100);
        let y = h.output::<f64>("y");
        h.step();
        assert_eq!(h.get(&y), 1.0);
    }

    #[test]
    fn rejects_non_finite_params() {
        for (p, name) in [("(time_s: inf)", "time_s"), ("(initial: NaN)", "initial"), ("(final_value: -inf)", "final_value")] {
            let e = Harness::try_new::<Step>(p, 1000).err().expect("must fail");
            assert!(e.starts_with(name), "{e}");
        }
    }
}
