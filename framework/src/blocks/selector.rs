//! Selector: one element of a vector, `y = u[index]` for `u` a `Vector{n}<f64>`.
//!
//! Generic over n: the length is inferred from the wire on `u`; an `index` outside `0..n` is
//! an error when the graph is built, naming the index and the length.
//!
//! Ports: input `u` (`Vector{n}<f64>`, required); output `y` (f64).
//! Params: `index` — the element, from 0 (default 0).

use super::elementwise::Elementwise;
use crate::prelude::*;
use crate::registry::GenericKind;
use nalgebra::SVector;

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SelectorParams {
    /// Element to pass on, from 0.
    pub index: usize,
}

pub struct Selector<const N: usize> {
    index: usize,
    u: In<SVector<f64, N>>,
    y: Out<f64>,
}

impl<const N: usize> BlockKind for Selector<N>
where
    SVector<f64, N>: Elementwise,
{
    const KIND: &'static str = "Selector";
    const SOURCE: &'static str = include_str!("selector.rs");
    type Params = SelectorParams;

    fn build(p: SelectorParams, b: &mut Build<'_>) -> Result<Self, String> {
        if p.index >= N {
            return Err(format!("index {} is out of range for u of type Vector{N}<f64> (elements 0 to {})", p.index, N - 1));
        }
        Ok(Selector { index: p.index, u: b.input("u", "the vector"), y: b.output("y", "u[index]") })
    }
}

impl<const N: usize> GenericKind for Selector<N>
where
    SVector<f64, N>: Elementwise,
{
    type Of = SVector<f64, N>;
    fn type_port(name: &str) -> bool {
        name == "u"
    }
}

impl<const N: usize> Block for Selector<N>
where
    SVector<f64, N>: Elementwise,
{
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let y = cx.get(&self.u)[self.index];
        cx.set(&self.y, y);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    #[test]
    fn picks_one_element_and_rejects_an_index_out_of_range() {
        let mut h = Harness::new::<Selector<3>>("(index: 2)", 1000);
        let (u, y) = (h.input::<nalgebra::Vector3<f64>>("u"), h.output::<f64>("y"));
        h.set(&u, nalgebra::Vector3::new(1.0, 2.0, 3.0));
        h.step();
        assert_eq!(h.get(&y), 3.0);
        let e = Harness::try_new::<Selector<3>>("(index: 3)", 1000).err().expect("must fail");
        assert!(e.contains("index 3") && e.contains("Vector3<f64>"), "{e}");
    }
}
