//! Constant: `y = value`, every step, for any signal type.
//!
//! Generic: `y` carries the signal type of the input it is wired to (f64, a vector, any
//! registered type); `value` is a value of that type in RON (`value: 2.0`; a `Vector3<f64>` is
//! a tuple, `value: (1.0, 0.0, 0.0)`; a struct signal its fields, `value: (valid: true, ...)`).
//!
//! When `y` drives only other generic blocks (or nothing), `value` tells the type if it can be
//! only one: `value: true` is a bool, `value: 1.5` an f64.
//!
//! Ports: output `y` (T).
//! Params: `value` — the output value (default: T's default, 0.0 for f64); numbers in it
//! must be finite.

use super::elementwise::non_finite_path;
use crate::prelude::*;
use crate::registry::GenericKind;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default, bound = "T: Signal")]
pub struct ConstantParams<T> {
    /// Output value.
    pub value: T,
}

impl<T: Signal> Default for ConstantParams<T> {
    fn default() -> Self {
        ConstantParams { value: T::default() }
    }
}

pub struct Constant<T: Signal = f64> {
    value: T,
    y: Out<T>,
}

impl<T: Signal> BlockKind for Constant<T> {
    const KIND: &'static str = "Constant";
    const SOURCE: &'static str = include_str!("constant.rs");
    type Params = ConstantParams<T>;

    fn build(p: ConstantParams<T>, b: &mut Build<'_>) -> Result<Self, String> {
        if let Some(path) = non_finite_path(&p.value) {
            let at = if path.is_empty() { String::new() } else { format!(".{path}") };
            return Err(format!("value{at} must be finite, found a non-finite number (inf or NaN)"));
        }
        Ok(Constant { value: p.value, y: b.output("y", "the constant value") })
    }
}

impl<T: Signal> GenericKind for Constant<T> {
    type Of = T;
    fn type_port(name: &str) -> bool {
        name == "y"
    }
    fn fits_params(params: &crate::registry::ParamsText) -> bool {
        crate::registry::params_value_is::<T>(params, "value")
    }
}

impl<T: Signal> Block for Constant<T> {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        cx.out(&self.y).clone_from(&self.value);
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
