//! Constant: `y = value`, every step.
//!
//! Ports: output `y` (f64).
//! Params: `value` — the output value (default 0.0; must be finite).

use super::finite;
use crate::prelude::*;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConstantParams {
    /// Output value.
    pub value: f64,
}

impl Default for ConstantParams {
    fn default() -> Self {
        ConstantParams { value: 0.0 }
    }
}

pub struct Constant {
    value: f64,
    y: Out<f64>,
}

impl BlockKind for Constant {
    const KIND: &'static str = "Constant";
    const SOURCE: &'static str = include_str!("constant.rs");
    type Params = ConstantParams;

    fn build(p: ConstantParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(Constant { value: finite("value", p.value)?, y: b.output("y", "the constant value") })
    }
}

impl Block for Constant {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        cx.set(&self.y, self.value);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    #[test]
    fn outputs_its_value_every_step() {
        let mut h = Harness::new::<Constant>("(value: -3.25)", 1000);
        let y = h.output::<f64>("y");
        for _ in 0..3 {
            h.step();
            assert_eq!(h.get(&y), -3.25);
        }
    }

    #[test]
    fn defaults_to_zero() {
        let mut h = Harness::new::<Constant>("", 1000);
        let y = h.output::<f64>("y");
        h.step();
        assert_eq!(h.get(&y), 0.0);
    }

    #[test]
    fn rejects_non_finite_value() {
        let e = Harness::try_new::<Constant>("(value: NaN)", 1000).err().expect("must fail");
        assert!(e.contains("value") && e.contains("NaN"), "{e}");
    }
}
