//! FootWrenchesToArray: the inverse packing of [`super::wrench_array::FootWrenchesFromArray`]
//! with its default params — the measured foot wrenches `Λ` (force and moment of each foot
//! about its sole reference point, thesis section 3.2.3) laid out as the CAN foot boards send
//! them (`[right Fx Fy Fz Tx Ty Tz, left …]`, N and N·m). Used to feed a simulated robot's
//! sensor readings into a simulated CAN gateway (hw's `SimCanGateway`) in a
//! hardware-in-the-loop graph; `FootWrenchesFromArray` with zero `sensor_offset_m` and
//! `sensor_rpy_rad` turns the decoded array back into the same wrenches (up to the CAN
//! quantisation).
//!
//! The wrenches come in the planning frame (the simulated robot's `feet`); the foot boards
//! measure in their feet's axes, so with the optional input `w_d` wired each foot's wrench is
//! turned back by its planned heading (the inverse of `FootWrenchesFromArray` with `w_d`).
//!
//! Ports: input `feet` (`gaitflow::FootWrenches`, required), `w_d`
//! (`gaitflow::TaskSpaceSample`, optional, default heading 0); output `wrench` (`[f64; 12]`).
//! Params: none. Non-finite values are passed on unchanged (the gateway refuses to send them and
//! raises its fault).

use super::FootWrenches;
use gaitflow_framework::prelude::*;

/// `[right f, right m, left f, left m]` as 12 numbers.
pub fn wrenches_to_array(w: &FootWrenches) -> [f64; 12] {
    let mut a = [0.0; 12];
    for foot in 0..2 {
        for i in 0..3 {
            a[6 * foot + i] = w.force_n[foot][i];
            a[6 * foot + 3 + i] = w.torque_nm[foot][i];
        }
    }
    a
}

/// Params of [`FootWrenchesToArray`]: none.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WrenchToArrayParams {}

/// The block (module doc).
pub struct FootWrenchesToArray {
    feet: In<FootWrenches>,
    w_d: In<crate::signals::TaskSpaceSample>,
    o_wrench: Out<[f64; 12]>,
}

impl BlockKind for FootWrenchesToArray {
    const KIND: &'static str = "FootWrenchesToArray";
    const SOURCE: &'static str = include_str!("wrench_to_array.rs");
    type Params = WrenchToArrayParams;

    fn build(_: WrenchToArrayParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(FootWrenchesToArray {
            feet: b.input("feet", "foot wrenches about the sole reference points [right, left], planning frame"),
            w_d: b.input_or("w_d", Default::default(), "planned task space: the feet's headings (default heading 0)"),
            o_wrench: b.output("wrench", "[right Fx Fy Fz Tx Ty Tz, left …], N and N·m"),
        })
    }
}

impl Block for FootWrenchesToArray {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let h = FootWrenches::planned_headings(cx.get(&self.w_d));
        let a = wrenches_to_array(&cx.get(&self.feet).turned([-h[0], -h[1]]));
        cx.set(&self.o_wrench, a);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::local::wrench_array::{WrenchArrayParams, WrenchTransform};
    use nalgebra::Vector3;

    #[test]
    fn inverse_of_the_default_from_array_transform() {
        let w = FootWrenches {
            force_n: [Vector3::new(1.0, 2.0, 300.0), Vector3::new(-4.0, 5.0, 250.0)],
            torque_nm: [Vector3::new(0.1, -0.2, 0.3), Vector3::new(7.0, 8.0, -9.0)],
        };
        let a = wrenches_to_array(&w);
        assert_eq!(a[2], 300.0);
        assert_eq!(a[11], -9.0);
        let back = WrenchTransform::new(&WrenchArrayParams::default()).apply(&a).unwrap();
        assert_eq!(back, w);
        // Turned by the feet's headings and back: the planning-frame wrenches again, for every
        // heading (a foot facing +y measures a +x force as its −y force).
        for psi in [0.0, std::f64::consts::FRAC_PI_2, std::f64::consts::PI, -std::f64::consts::FRAC_PI_2, 3.0] {
            let foot_frame = w.turned([-psi, -(psi + 0.1)]);
            let planning = foot_frame.turned([psi, psi + 0.1]);
            for i in 0..2 {
                assert!((planning.force_n[i] - w.force_n[i]).norm() < 1e-12 && (planning.torque_nm[i] - w.torque_nm[i]).norm() < 1e-12);
            }
        }
        let fy =
            FootWrenches { force_n: [Vector3::new(10.0, 0.0, 0.0); 2], ..Default::default() }.turned([-std::f64::consts::FRAC_PI_2; 2]);
        assert!((fy.force_n[0].y + 10.0).abs() < 1e-12 && fy.force_n[0].x.abs() < 1e-12);
    }
}
