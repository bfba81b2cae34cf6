//! Demux: unpacks a vector into n scalars, `yi = u[i]` for `u` a `Vector{n}<f64>`.
//!
//! Generic over n: the length is inferred from the wire on `u`, and the block then has the
//! outputs `y0` … `y{n−1}`. The inverse is `Mux`; one element alone is `Selector`.
//!
//! Ports: input `u` (`Vector{n}<f64>`, required); outputs `y0` … `y{n−1}` (f64).
//! Params: none.

use super::elementwise::Elementwise;
use crate::prelude::*;
use crate::registry::GenericKind;
use nalgebra::SVector;

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemuxParams {}

pub struct Demux<const N: usize> {
    u: In<SVector<f64, N>>,
    y: Vec<Out<f64>>,
}

impl<const N: usize> BlockKind for Demux<N>
where
    SVector<f64, N>: Elementwise,
{
    const KIND: &'static str = "Demux";
    const SOURCE: &'static str = include_str!("demux.rs");
    type Params = DemuxParams;

    fn build(_: DemuxParams, b: &mut Build<'_>) -> Result<Self, String> {
        let u = b.input("u", "the vector to unpack");
        let y = (0..N).map(|i| b.output(&format!("y{i}"), &format!("element {i} of u"))).collect();
        Ok(Demux { u, y })
    }
}

impl<const N: usize> GenericKind for Demux<N>
where
    SVector<f64, N>: Elementwise,
{
    type Of = SVector<f64, N>;
    fn type_port(name: &str) -> bool {
        name == "u"
    }
}

impl<const N: usize> Block for Demux<N>
where
    SVector<f64, N>: Elementwise,
{
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let u = *cx.get(&self.u);
        for (y, x) in self.y.iter().zip(u.iter()) {
            cx.set(y, *x);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    #[test]
    fn unpacks_in_order() {
        let mut h = Harness::new::<Demux<2>>("", 1000);
        let (u, a, b) = (h.input::<nalgebra::Vector2<f64>>("u"), h.output::<f64>("y0"), h.output::<f64>("y1"));
        h.set(&u, nalgebra::Vector2::new(3.0, -4.0));
        h.step();
        assert_eq!((h.get(&a), h.get(&b)), (3.0, -4.0));
    }
}
