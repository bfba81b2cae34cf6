//! Saturation: `y = clamp(u, lower, upper)`, with a flag telling when it clamps.
//!
//! `active` is true exactly when `u < lower` or `u > upper`. Either bound may be infinite for
//! a one-sided limit. A NaN input passes through as NaN (and `active` is false): put the guard
//! that handles NaN where it can hold a last good value.
//!
//! Ports: input `u` (f64, required); outputs `y` (f64), `active` (bool).
//! Params: `lower` (default −1.0), `upper` (default 1.0); `lower ≤ upper`, neither NaN
//! (±inf allowed).

use crate::prelude::*;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SaturationParams {
    /// Lower limit (may be -inf).
    pub lower: f64,
    /// Upper limit (may be inf).
    pub upper: f64,
}

impl Default for SaturationParams {
    fn default() -> Self {
        SaturationParams { lower: -1.0, upper: 1.0 }
    }
}

pub struct Saturation {
    lower: f64,
    upper: f64,
    u: In<f64>,
    y: Out<f64>,
    active: Out<bool>,
}

impl BlockKind for Saturation {
    const KIND: &'static str = "Saturation";
    const SOURCE: &'static str = include_str!("saturation.rs");
    type Params = SaturationParams;

    fn build(p: SaturationParams, b: &mut Build<'_>) -> Result<Self, String> {
        if p.lower.is_nan() || p.upper.is_nan() {
            return Err(format!("lower and upper must not be NaN, found lower = {}, upper = {}", p.lower, p.upper));
        }
        if p.lower > p.upper {
            return Err(format!("lower must be ≤ upper, found lower = {} > upper = {}", p.lower, p.upper));
        }
        Ok(Saturation {
            lower: p.lower,
            upper: p.upper,
            u: b.input("u", "input"),
            y: b.output("y", "u clamped to [lower, upper]"),
            active: b.output("active", "true while u is outside [lower, upper]"),
        })
    }
}

impl Block for Saturation {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let u = *cx.get(&self.u);
        let (y, active) = if u > self.upper {
            (self.upper, true)
        } else if u < self.lower {
            (self.lower, true)
        } else {
            (u, false)
        };
        cx.set(&self.y, y);
        cx.set(&self.active, active);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    #[test]
    fn clamps_and_flags() {
        let mut h = Harness::new::<Saturation>("(lower: -0.5, upper: 2.0)", 1000);
        let (u, y, a) = (h.input::<f64>("u"), h.output::<f64>("y"), h.output::<bool>("active"));
        for (x, want, act) in [(0.0, 0.0, false), (2.0, 2.0, false), (2.5, 2.0, true), (-0.5, -0.5, false), (-9.0, -0.5, true)] {
            h.set(&u, x);
            h.step();
            assert_eq!((h.get(&y), h.get(&a)), (want, act), "u = {x}");
        }
    }

    #[test]
    fn one_sided_and_nan() {
        let mut h = Harness::new::<Saturation>("(lower: 0.0, upper: inf)", 1000);
        let (u, y, a) = (h.input::<f64>("u"), h.output::<f64>("y"), h.output::<bool>("active"));
        h.set(&u, 1e300);
        h.step();
        assert_eq!((h.get(&y), h.get(&a)), (1e300, false));
        h.set(&u, f64::NAN);
        h.step();
        assert!(h.get(&y).is_nan() && !h.get(&a));
    }

    #[test]
    fn rejects_inverted_bounds() {
        let e = Harness::try_new::<Saturation>("(lower: 1.0, upper: 0.0)", 1000).err().expect("must fail");
        assert!(e.contains("lower") && e.contains("upper = 0"), "{e}");
        assert!(Harness::try_new::<Saturation>("(upper: NaN)", 1000).is_err());
    }
}
