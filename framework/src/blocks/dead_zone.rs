//! DeadZone: zero inside `[start, end]`, shifted linear outside (Simulink semantics).
//!
//! `y = u − end` for `u > end`, `y = u − start` for `u < start`, `y = 0` otherwise, so the
//! output is continuous. A NaN input passes through as NaN.
//!
//! Ports: input `u` (f64, required); output `y` (f64).
//! Params: `start` — lower edge of the dead band (default −0.5); `end` — upper edge (default
//! 0.5); both finite, `start ≤ end`.

use super::finite;
use crate::prelude::*;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DeadZoneParams {
    /// Lower edge of the dead band.
    pub start: f64,
    /// Upper edge of the dead band.
    pub end: f64,
}

impl Default for DeadZoneParams {
    fn default() -> Self {
        DeadZoneParams { start: -0.5, end: 0.5 }
    }
}

pub struct DeadZone {
    start: f64,
    end: f64,
    u: In<f64>,
    y: Out<f64>,
}

impl BlockKind for DeadZone {
    const KIND: &'static str = "DeadZone";
    const SOURCE: &'static str = include_str!("dead_zone.rs");
    type Params = DeadZoneParams;

    fn build(p: DeadZoneParams, b: &mut Build<'_>) -> Result<Self, String> {
        finite("start", p.start)?;
        finite("end", p.end)?;
        if p.start > p.end {
            return Err(format!("start must be ≤ end, found start = {} > end = {}", p.start, p.end));
        }
        Ok(DeadZone { start: p.start, end: p.end, u: b.input("u", "input"), y: b.output("y", "0 inside [start, end], u − edge outside") })
    }
}

impl Block for DeadZone {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let u = *cx.get(&self.u);
        let y = if u > self.end {
            u - self.end
        } else if u < self.start {
            u - self.start
        } else if u.is_nan() {
            u
        } else {
            0.0
        };
        cx.set(&self.y, y);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    #[test]
    fn zero_inside_shifted_outside() {
        let mut h = Harness::new::<DeadZone>("(start: -1.0, end: 2.0)", 1000);
        let (u, y) = (h.input::<f64>("u"), h.output::<f64>("y"));
        for (x, want) in [(0.0, 0.0), (2.0, 0.0), (-1.0, 0.0), (3.5, 1.5), (-4.0, -3.0)] {
            h.set(&u, x);
            h.step();
            assert_eq!(h.get(&y), want, "u = {x}");
        }
        h.set(&u, f64::NAN);
        h.step();
        assert!(h.get(&y).is_nan());
    }

    #[test]
    fn rejects_inverted_band() {
        let e = Harness::try_new::<DeadZone>("(start: 1.0, end: -1.0)", 1000).err().expect("must fail");
        assert!(e.contains("start") && e.contains("end = -1"), "{e}");
    }
}
