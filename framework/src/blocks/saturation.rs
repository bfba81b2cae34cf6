//! Saturation: `y = clamp(u, lower, upper)` element by element, with a flag telling when it
//! clamps.
//!
//! `active` is true exactly when some element has `u < lower` or `u > upper`. Either bound may
//! be infinite for a one-sided limit. A NaN input passes through as NaN (and does not make
//! `active` true): put the guard that handles NaN where it can hold a last good value.
//!
//! Generic: `u` and `y` carry f64 or a fixed-size vector, inferred from the wires; the bounds
//! are one number for every element or one per element.
//!
//! Ports: input `u` (T, required); outputs `y` (T), `active` (bool).
//! Params: `lower` (default −1.0), `upper` (default 1.0); `lower ≤ upper` per element, neither
//! NaN (±inf allowed).

use super::elementwise::{Elementwise, Scalars};
use crate::prelude::*;
use crate::registry::GenericKind;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SaturationParams {
    /// Lower limit (may be -inf); one, or one per element.
    pub lower: Scalars,
    /// Upper limit (may be inf); one, or one per element.
    pub upper: Scalars,
}

impl Default for SaturationParams {
    fn default() -> Self {
        SaturationParams { lower: Scalars::All(-1.0), upper: Scalars::All(1.0) }
    }
}

pub struct Saturation<T: Elementwise = f64> {
    lower: T,
    upper: T,
    u: In<T>,
    y: Out<T>,
    active: Out<bool>,
}

impl<T: Elementwise> BlockKind for Saturation<T> {
    const KIND: &'static str = "Saturation";
    const SOURCE: &'static str = include_str!("saturation.rs");
    type Params = SaturationParams;

    fn build(p: SaturationParams, b: &mut Build<'_>) -> Result<Self, String> {
        let (lower, upper): (T, T) = (p.lower.to("lower")?, p.upper.to("upper")?);
        for i in 0..T::LEN {
            let (l, u) = (lower.at(i), upper.at(i));
            let at = if T::LEN == 1 { String::new() } else { format!(" (element {i})") };
            if l.is_nan() || u.is_nan() {
                return Err(format!("lower and upper must not be NaN, found lower = {l}, upper = {u}{at}"));
            }
            if l > u {
                return Err(format!("lower must be ≤ upper, found lower = {l} > upper = {u}{at}"));
            }
        }
        Ok(Saturation {
            lower,
            upper,
            u: b.input("u", "input"),
            y: b.output("y", "u clamped to [lower, upper]"),
            active: b.output("active", "true while u is outside [lower, upper]"),
        })
    }
}

impl<T: Elementwise> GenericKind for Saturation<T> {
    type Of = T;
    fn type_port(name: &str) -> bool {
        matches!(name, "u" | "y")
    }
}

impl<T: Elementwise> Block for Saturation<T> {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let u = *cx.get(&self.u);
        let lo = u.zip(self.lower, |u, l| if u < l { l } else { u });
        let y = lo.zip(self.upper, |u, h| if u > h { h } else { u });
        let active = (0..T::LEN).any(|i| {
            let x = u.at(i);
            x > self.upper.at(i) || x < self.lower.at(i)
        });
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
