//! Ramp: `y = offset + slope · max(0, t − start_s)`.
//!
//! Ports: output `y` (f64).
//! Params: `slope` — rate of rise in units per s (default 1.0); `start_s` — time in s at which
//! the ramp starts (default 0.0); `offset` — value before the start (default 0.0). All must be
//! finite.

use super::finite;
use crate::prelude::*;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RampParams {
    /// Slope in output units per second.
    pub slope: f64,
    /// Start time in seconds.
    pub start_s: f64,
    /// Output before the start.
    pub offset: f64,
}

impl Default for RampParams {
    fn default() -> Self {
        RampParams { slope: 1.0, start_s: 0.0, offset: 0.0 }
    }
}

pub struct Ramp {
    p: RampParams,
    y: Out<f64>,
}

impl BlockKind for Ramp {
    const KIND: &'static str = "Ramp";
    const SOURCE: &'static str = include_str!("ramp.rs");
    type Params = RampParams;

    fn build(p: RampParams, b: &mut Build<'_>) -> Result<Self, String> {
        finite("slope", p.slope)?;
        finite("start_s", p.start_s)?;
        finite("offset", p.offset)?;
        Ok(Ramp { p, y: b.output("y", "offset + slope · max(0, t − start_s)") })
    }
}

impl Block for Ramp {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let y = self.p.offset + self.p.slope * (cx.time_s() - self.p.start_s).max(0.0);
        cx.set(&self.y, y);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    #[test]
    fn ramps_after_start() {
        let mut h = Harness::new::<Ramp>("(slope: -2.0, start_s: 0.5, offset: 1.0)", 4);
        let y = h.output::<f64>("y");
        let mut seen = Vec::new();
        for _ in 0..5 {
            h.step();
            seen.push(h.get(&y));
        }
        // t = 0, 0.25, 0.5, 0.75, 1.0
        assert_eq!(seen, [1.0, 1.0, 1.0, 0.5, 0.0]);
    }

    #[test]
    fn rejects_non_finite_slope() {
        let e = Harness::try_new::<Ramp>("(slope: inf)", 1000).err().expect("must fail");
        assert!(e.contains("slope") && e.contains("inf"), "{e}");
    }
}
