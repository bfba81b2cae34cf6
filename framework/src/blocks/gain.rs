//! Gain: `y = k · u`.
//!
//! Ports: input `u` (f64, required), output `y` (f64).
//! Params: `k` — gain (default 1.0).

use crate::prelude::*;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GainParams {
    /// Gain factor.
    pub k: f64,
}

impl Default for GainParams {
    fn default() -> Self {
        GainParams { k: 1.0 }
    }
}

pub struct Gain {
    k: f64,
    u: In<f64>,
    y: Out<f64>,
}

impl BlockKind for Gain {
    const KIND: &'static str = "Gain";
    const SOURCE: &'static str = include_str!("gain.rs");
    type Params = GainParams;

    fn build(p: GainParams, b: &mut Build<'_>) -> Result<Self, String> {
        if !p.k.is_finite() {
            return Err(format!("k must be finite, found {}", p.k));
        }
        Ok(Gain { k: p.k, u: b.input("u", "input"), y: b.output("y", "k · u") })
    }
}

impl Block for Gain {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let y = self.k * *cx.get(&self.u);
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
