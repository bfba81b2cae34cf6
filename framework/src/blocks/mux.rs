//! Mux: packs n scalars into a vector, `y = [u0, u1, …, u{n−1}]` (a `Vector{n}<f64>`).
//!
//! Generic over n: the length is inferred from the wire on `y` (the input it drives expects
//! e.g. a `Vector2<f64>`), and the block then has the inputs `u0` … `u{n−1}`, all required.
//! When `y` drives only other generic blocks, the wired inputs tell it: `u0` … `u{n−1}`.
//! The inverse is `Demux`; one element is `Selector`.
//!
//! Ports: inputs `u0` … `u{n−1}` (f64, required); output `y` (`Vector{n}<f64>`).
//! Params: none.

use super::elementwise::Elementwise;
use crate::prelude::*;
use crate::registry::GenericKind;
use nalgebra::SVector;

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MuxParams {}

pub struct Mux<const N: usize> {
    u: Vec<In<f64>>,
    y: Out<SVector<f64, N>>,
}

impl<const N: usize> BlockKind for Mux<N>
where
    SVector<f64, N>: Elementwise,
{
    const KIND: &'static str = "Mux";
    const SOURCE: &'static str = include_str!("mux.rs");
    type Params = MuxParams;

    fn build(_: MuxParams, b: &mut Build<'_>) -> Result<Self, String> {
        let u = (0..N).map(|i| b.input(&format!("u{i}"), &format!("element {i} of y"))).collect();
        Ok(Mux { u, y: b.output("y", "[u0, u1, …]") })
    }
}

impl<const N: usize> GenericKind for Mux<N>
where
    SVector<f64, N>: Elementwise,
{
    type Of = SVector<f64, N>;
    fn type_port(name: &str) -> bool {
        name == "y"
    }
    fn fits(wired: &[&str]) -> bool {
        let inputs = wired.iter().filter(|p| super::elementwise::is_counted(p, "u")).count();
        inputs == N && (0..N).all(|i| wired.contains(&format!("u{i}").as_str()))
    }
}

impl<const N: usize> Block for Mux<N>
where
    SVector<f64, N>: Elementwise,
{
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let mut y = SVector::<f64, N>::zeros();
        for (yi, u) in y.iter_mut().zip(&self.u) {
            *yi = *cx.get(u);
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
    fn packs_the_inputs_in_order() {
        let mut h = Harness::new::<Mux<3>>("", 1000);
        let (a, b, c, y) = (h.input::<f64>("u0"), h.input::<f64>("u1"), h.input::<f64>("u2"), h.output::<nalgebra::Vector3<f64>>("y"));
        h.set(&a, 1.0);
        h.set(&b, -2.0);
        h.set(&c, 0.5);
        h.step();
        assert_eq!(h.get(&y), nalgebra::Vector3::new(1.0, -2.0, 0.5));
    }
}
