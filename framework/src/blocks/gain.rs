//! Gain: `y = k · u`, element by element.
//!
//! Generic: `u` and `y` carry f64 or a fixed-size vector (`Vector2<f64>` …), inferred from
//! the wires; `k` is one number for every element or one per element.
//!
//! Ports: input `u` (T, required), output `y` (T).
//! Params: `k` — gain (default 1.0), a number or one number per element; finite.

use super::elementwise::{Elementwise, Scalars};
use crate::prelude::*;
use crate::registry::GenericKind;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GainParams {
    /// Gain factor (one, or one per element).
    pub k: Scalars,
}

impl Default for GainParams {
    fn default() -> Self {
        GainParams { k: Scalars::All(1.0) }
    }
}

pub struct Gain<T: Elementwise = f64> {
    k: T,
    u: In<T>,
    y: Out<T>,
}

impl<T: Elementwise> BlockKind for Gain<T> {
    const KIND: &'static str = "Gain";
    const SOURCE: &'static str = include_str!("gain.rs");
    type Params = GainParams;

    fn build(p: GainParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(Gain { k: p.k.finite("k")?, u: b.input("u", "input"), y: b.output("y", "k · u") })
    }
}

impl<T: Elementwise> GenericKind for Gain<T> {
    type Of = T;
    fn type_port(name: &str) -> bool {
        matches!(name, "u" | "y")
    }
}

impl<T: Elementwise> Block for Gain<T> {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let y = self.k.zip(*cx.get(&self.u), |k, u| k * u);
        cx.set(&self.y, y);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    #[test]
    fn scales_its_input() {
        let mut h = Harness::new::<Gain>("(k: -2.5)", 1000);
        let u = h.input::<f64>("u");
        let y = h.output::<f64>("y");
        h.set(&u, 4.0);
        h.step();
        assert_eq!(h.get(&y), -10.0);
    }

    #[test]
    fn rejects_non_finite_gain() {
        assert!(Harness::try_new::<Gain>("(k: inf)", 1000).is_err());
    }
}
