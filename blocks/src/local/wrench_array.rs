//! FootWrenchesFromArray: the two 6-axis foot force/torque readings as the CAN foot boards
//! deliver them (hw's `CanFootSensors.wrench`: `[right Fx Fy Fz Tx Ty Tz, left …]`, sensor
//! axes, N and N·m) turned into the measured foot wrenches `Λ` the local control takes: force
//! and moment of each foot about its sole reference point (thesis section 3.2.3; section
//! 5.5.1 uses the same transformation for the ZMP (5.31)–(5.32)).
//!
//! Transformation per foot: `f = R f_s`, `m = R m_s + r × (R f_s)` with `R` the sensor →
//! foot rotation (`sensor_rpy_rad`, roll-pitch-yaw) and `r` the position of the sensor origin
//! relative to the sole reference point in foot axes (`sensor_offset_m`). The foot is taken
//! as aligned with the planning frame (flat foot): the foot's own rotation is not applied,
//! which is what the simulated robot's wrench outputs are (aligned with the planning frame)
//! only while the foot is flat. The foot's heading is applied when the optional input `w_d` is
//! wired: the foot-frame wrenches are turned by each foot's planned heading in the planning
//! frame (`w_d`'s upper-body heading plus the foot's relative heading), so that `feet` is in the
//! planning frame whichever way the robot faces; unwired, the heading is 0 (a robot that only
//! walks straight ahead). A non-finite reading is not passed on: the last good wrenches are held
//! and `fault` is raised for that tick.
//!
//! Ports: input `wrench` (`[f64; 12]`, required), `w_d` (`gaitflow::TaskSpaceSample`,
//! optional: the planned foot headings); outputs `feet` (`gaitflow::FootWrenches`,
//! planning frame),
//! `fault` (bool). Params: `sensor_offset_m` (`[[x, y, z]; 2]` `[right, left]`, default 0),
//! `sensor_rpy_rad` (`[[r, p, y]; 2]`, default 0).

use super::FootWrenches;
use gaitflow_framework::prelude::*;
use nalgebra::{Rotation3, Vector3};

/// Params of [`FootWrenchesFromArray`] (module doc).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WrenchArrayParams {
    pub sensor_offset_m: [[f64; 3]; 2],
    pub sensor_rpy_rad: [[f64; 3]; 2],
}

/// The conversion without the framework.
#[derive(Debug, Clone)]
pub struct WrenchTransform {
    r: [Vector3<f64>; 2],
    rot: [Rotation3<f64>; 2],
}

impl WrenchTransform {
    pub fn new(p: &WrenchArrayParams) -> WrenchTransform {
        let v = |a: [f64; 3]| Vector3::new(a[0], a[1], a[2]);
        let rot = |a: [f64; 3]| Rotation3::from_euler_angles(a[0], a[1], a[2]);
        WrenchTransform { r: [v(p.sensor_offset_m[0]), v(p.sensor_offset_m[1])], rot: [rot(p.sensor_rpy_rad[0]), rot(p.sensor_rpy_rad[1])] }
    }

    /// Sensor readings → wrenches about the sole points; `None` if a value is not finite.
    pub fn apply(&self, w: &[f64; 12]) -> Option<FootWrenches> {
        if !w.iter().all(|x| x.is_finite()) {
            return None;
        }
        let mut out = FootWrenches::default();
        for foot in 0..2 {
            let b = 6 * foot;
            let f = self.rot[foot] * Vector3::new(w[b], w[b + 1], w[b + 2]);
            let m = self.rot[foot] * Vector3::new(w[b + 3], w[b + 4], w[b + 5]) + self.r[foot].cross(&f);
            out.force_n[foot] = f;
            out.torque_nm[foot] = m;
        }
        Some(out)
    }
}

/// The block (module doc).
pub struct FootWrenchesFromArray {
    t: WrenchTransform,
    last: FootWrenches,
    wrench: In<[f64; 12]>,
    w_d: In<crate::signals::TaskSpaceSample>,
    o_feet: Out<FootWrenches>,
    o_fault: Out<bool>,
}

impl BlockKind for FootWrenchesFromArray {
    const KIND: &'static str = "FootWrenchesFromArray";
    const SOURCE: &'static str = include_str!("wrench_array.rs");
    type Params = WrenchArrayParams;

    fn build(p: WrenchArrayParams, b: &mut Build<'_>) -> Result<Self, String> {
        if !p.sensor_offset_m.iter().chain(p.sensor_rpy_rad.iter()).flatten().all(|x| x.is_finite()) {
            return Err("sensor_offset_m and sensor_rpy_rad must be finite".into());
        }
        Ok(FootWrenchesFromArray {
            t: WrenchTransform::new(&p),
            last: FootWrenches::default(),
            wrench: b.input("wrench", "[right Fx Fy Fz Tx Ty Tz, left …], sensor axes, N and N·m"),
            w_d: b.input_or("w_d", Default::default(), "planned task space: the feet's headings (default heading 0)"),
            o_feet: b.output("feet", "foot wrenches about the sole reference points [right, left]"),
            o_fault: b.output("fault", "a reading was not finite: the last good wrenches are held"),
        })
    }
}

impl Block for FootWrenchesFromArray {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let w = *cx.get(&self.wrench);
        let ok = match self.t.apply(&w) {
            Some(f) => {
                self.last = f.turned(FootWrenches::planned_headings(cx.get(&self.w_d)));
                true
            }
            None => false,
        };
        cx.set(&self.o_feet, self.last);
        cx.set(&self.o_fault, !ok);
        Ok(())
    }

    fn reset(&mut self) {
        self.last = FootWrenches::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lever_arm_and_rotation() {
        // Sensor 0.1 m above the sole point: a lateral force Fy = 10 N gives m_x = −r_z F_y
        // = −1 N·m about the sole (r × f with r = (0, 0, 0.1)).
        let t = WrenchTransform::new(&WrenchArrayParams { sensor_offset_m: [[0.0, 0.0, 0.1]; 2], ..Default::default() });
        let mut w = [0.0; 12];
        w[1] = 10.0;
        w[2] = 500.0;
        w[9] = 2.0;
        let f = t.apply(&w).unwrap();
        println!("{f:?}");
        assert!((f.torque_nm[0].x + 1.0).abs() < 1e-12);
        assert!((f.force_n[0].z - 500.0).abs() < 1e-12);
        assert!((f.torque_nm[1].x - 2.0).abs() < 1e-12);
        // Sensor mounted rotated by π about z: forces and moments flip in x and y.
        let t = WrenchTransform::new(&WrenchArrayParams { sensor_rpy_rad: [[0.0, 0.0, std::f64::consts::PI]; 2], ..Default::default() });
        let f = t.apply(&w).unwrap();
        assert!((f.force_n[0].y + 10.0).abs() < 1e-9);
        w[3] = f64::NAN;
        assert!(t.apply(&w).is_none());
    }
}
