//! Step: `y = initial` for `t < time_s`, `y = final_value` for `t ≥ time_s`.
//!
//! `t` is the logical time of the step (`tick / base_rate`), so a step time that is a whole
//! number of ticks switches exactly at that tick.
//!
//! Ports: output `y` (f64).
//! Params: `time_s` — switching time in s (default 1.0); `initial` — value before (default
//! 0.0); `final_value` — value from `time_s` on (default 1.0). All must be finite.

use super::finite;
use crate::prelude::*;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StepParams {
    /// Switching time in seconds.
    pub time_s: f64,
    /// Output before `time_s`.
    pub initial: f64,
    /// Output from `time_s` on.
    pub final_value: f64,
}

impl Default for StepParams {
    fn default() -> Self {
        StepParams { time_s: 1.0, initial: 0.0, final_value: 1.0 }
    }
}

pub struct Step {
    p: StepParams,
    y: Out<f64>,
}

impl BlockKind for Step {
    const KIND: &'static str = "Step";
    const SOURCE: &'static str = include_str!("step.rs");
    type Params = StepParams;

    fn build(p: StepParams, b: &mut Build<'_>) -> Result<Self, String> {
        finite("time_s", p.time_s)?;
        finite("initial", p.initial)?;
        finite("final_value", p.final_value)?;
        Ok(Step { p, y: b.output("y", "initial before time_s, final_value from time_s on") })
    }
}

impl Block for Step {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let y = if cx.time_s() < self.p.time_s { self.p.initial } else { self.p.final_value };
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
