//! Sum: `y = Σᵢ signs[i] · uᵢ` (a weighted sum), element by element.
//!
//! The block has one input per entry of `signs`. Entries are usually +1.0 or −1.0 (a summing
//! junction, e.g. `signs: [1.0, -1.0]` for an error `u0 − u1`), but any finite weight is
//! accepted, so the block doubles as a weighted sum. NaN inputs propagate to `y`.
//!
//! Generic: the inputs and `y` carry f64 or a fixed-size vector, inferred from the wires.
//!
//! Ports: inputs `u0`, `u1`, … `u{n−1}` (T, required; n = number of signs), output `y` (T).
//! Params: `signs` — one finite weight per input, 1 to 64 entries (default `[1.0, 1.0]`).

use super::MAX_INPUTS;
use super::elementwise::{Elementwise, is_counted};
use crate::prelude::*;
use crate::registry::GenericKind;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SumParams {
    /// Weight of each input (usually ±1).
    pub signs: Vec<f64>,
}

impl Default for SumParams {
    fn default() -> Self {
        SumParams { signs: vec![1.0, 1.0] }
    }
}

pub struct Sum<T: Elementwise = f64> {
    terms: Vec<(f64, In<T>)>,
    y: Out<T>,
}

impl<T: Elementwise> BlockKind for Sum<T> {
    const KIND: &'static str = "Sum";
    const SOURCE: &'static str = include_str!("sum.rs");
    type Params = SumParams;

    fn build(p: SumParams, b: &mut Build<'_>) -> Result<Self, String> {
        if p.signs.is_empty() || p.signs.len() > MAX_INPUTS {
            return Err(format!("signs must have 1 to {MAX_INPUTS} entries (one per input), found {}", p.signs.len()));
        }
        if let Some((i, s)) = p.signs.iter().enumerate().find(|(_, s)| !s.is_finite()) {
            return Err(format!("signs[{i}] must be finite, found {s}"));
        }
        let mut terms = Vec::with_capacity(p.signs.len());
        for (i, &s) in p.signs.iter().enumerate() {
            terms.push((s, b.input(&format!("u{i}"), &format!("term {i}, weighted by {s}"))));
        }
        Ok(Sum { terms, y: b.output("y", "Σ signs[i] · u_i") })
    }
}

impl<T: Elementwise> GenericKind for Sum<T> {
    type Of = T;
    fn type_port(name: &str) -> bool {
        name == "y" || is_counted(name, "u")
    }
}

impl<T: Elementwise> Block for Sum<T> {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let mut y = T::splat(0.0);
        for (s, u) in &self.terms {
            y = y.zip(*cx.get(u), |y, u| y + s * u);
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
    fn default_adds_two_inputs() {
        let mut h = Harness::new::<Sum>("", 1000);
        let (u0, u1, y) = (h.input::<f64>("u0"), h.input::<f64>("u1"), h.output::<f64>("y"));
        h.set(&u0, 1.5);
        h.set(&u1, 2.25);
        h.step();
        assert_eq!(h.get(&y), 3.75);
    }

    #[test]
    fn signs_and_weights() {
        let mut h = Harness::new::<Sum>("(signs: [1.0, -1.0, 0.5])", 1000);
        let (u0, u1, u2, y) = (h.input::<f64>("u0"), h.input::<f64>("u1"), h.input::<f64>("u2"), h.output::<f64>("y"));
        h.set(&u0, 10.0);
        h.set(&u1, 4.0);
        h.set(&u2, 3.0);
        h.step();
        assert_eq!(h.get(&y), 7.5);
    }

    #[test]
    fn rejects_empty_and_non_finite_signs() {
        let e = Harness::try_new::<Sum>("(signs: [])", 1000).err().expect("must fail");
        assert!(e.contains("signs") && e.contains("found 0"), "{e}");
        let e = Harness::try_new::<Sum>("(signs: [1.0, NaN])", 1000).err().expect("must fail");
        assert!(e.contains("signs[1]") && e.contains("NaN"), "{e}");
    }
}
