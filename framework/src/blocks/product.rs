//! Product: `y = Π uᵢ = u0 · u1 · … · u{n−1}`.
//!
//! Multiplication only (no division input: divide by wiring a reciprocal explicitly, so a
//! division by zero can never slip in unnoticed). NaN inputs propagate to `y`.
//!
//! Ports: inputs `u0` … `u{n−1}` (f64, required), output `y` (f64).
//! Params: `inputs` — number of factors n, 1 to 64 (default 2).

use super::MAX_INPUTS;
use crate::prelude::*;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProductParams {
    /// Number of factors.
    pub inputs: usize,
}

impl Default for ProductParams {
    fn default() -> Self {
        ProductParams { inputs: 2 }
    }
}

pub struct Product {
    u: Vec<In<f64>>,
    y: Out<f64>,
}

impl BlockKind for Product {
    const KIND: &'static str = "Product";
    const SOURCE: &'static str = include_str!("product.rs");
    type Params = ProductParams;

    fn build(p: ProductParams, b: &mut Build<'_>) -> Result<Self, String> {
        if p.inputs == 0 || p.inputs > MAX_INPUTS {
            return Err(format!("inputs must be 1 to {MAX_INPUTS}, found {}", p.inputs));
        }
        let u = (0..p.inputs).map(|i| b.input(&format!("u{i}"), &format!("factor {i}"))).collect();
        Ok(Product { u, y: b.output("y", "Π u_i") })
    }
}

impl Block for Product {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let mut y = 1.0;
        for u in &self.u {
            y *= *cx.get(u);
        }
        cx.set(&self.y, y);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    #[test]
    fn multiplies_all_inputs() {
        let mut h = Harness::new::<Product>("(inputs: 3)", 1000);
        let (u0, u1, u2, y) = (h.input::<f64>("u0"), h.input::<f64>("u1"), h.input::<f64>("u2"), h.output::<f64>("y"));
        h.set(&u0, 2.0);
        h.set(&u1, -3.0);
        h.set(&u2, 0.5);
        h.step();
        assert_eq!(h.get(&y), -3.0);
    }

    #[test]
    fn single_input_passes_through() {
        let mut h = Harness::new::<Product>("(inputs: 1)", 1000);
        let (u0, y) = (h.input::<f64>("u0"), h.output::<f64>("y"));
        h.set(&u0, 7.0);
        h.step();
        assert_eq!(h.get(&y), 7.0);
    }

    #[test]
    fn rejects_zero_inputs() {
        let e = Harness::try_new::<Product>("(inputs: 0)", 1000).err().expect("must fail");
        assert!(e.contains("inputs") && e.contains("found 0"), "{e}");
    }
}
