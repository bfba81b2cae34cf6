//! FootZmp: the ZMP from the 6-axis wrenches of both feet in world coordinates, thesis
//! eqs. (5.31)–(5.32) (section 5.4) — it moves continuously in single support, unlike a
//! point-foot force distribution.
//!
//! ```text
//! ⁱF_O = Σ_i ⁱF_i,   ⁱT_O = Σ_i ⁱT_i + ⁱr_Oi × ⁱF_i                        (5.31)
//! 0 = ⁱT_O + ⁱr_O,ZMP × ⁱF_O  (x, y rows; ZMP on the ground plane z = z_g)   (5.32)
//! ⇒ x_zmp = (z_g F_x − T_O,y) / F_z,   y_zmp = (T_O,x + z_g F_y) / F_z
//! ```
//!
//! `F_i`, `T_i` are the force and the moment about the sole reference point `r_Oi` of foot
//! `i`, world-aligned — what the `SimulatedRobot` block's `feet` output (the FTS readings
//! transformed to the sole) provides. The sole points come from the leg odometry of
//! [`super::kinematics`] (joint angles `θ / i` and the IMU inclination, rotation about the
//! stance sole, which is the world point `(x_st, y_st, 0)`; the ground plane is `z_g = 0`).
//! The ZMP is not valid (`valid = false`, the last valid ZMP is held) when the total vertical
//! force is below `min_force_n`.
//!
//! [`zmp_from_wrenches`] itself takes any common horizontal axes (rotating the wrenches and sole
//! points rotates the ZMP). Frames of the block: `feet` planning-frame-aligned; the odometry's
//! soles are put into the same axes with the planned heading (input `w_d`, its
//! `pos.body_orient_rad.z`; default 0 = facing `x`), so `zmp_m` and `stance_sole_m` are
//! world points in the planning frame's axes (origin: the first stance sole).
//!
//! Ports: inputs `feet` (`gaitflow::FootWrenches`), `theta` (motor angles, 24-vector),
//! `inclination_rad` (Vector2, IMU), `w_d` (`gaitflow::TaskSpaceSample`, optional: the planned
//! heading). Outputs `zmp_m` (Vector2, world x, y), `valid` (bool),
//! `stance_sole_m` (Vector3, the stance sole point), `fault` (bool: an input
//! was not finite).
//! Params: `urdf` (relative to the graph folder, default `robots/lola.urdf`), `min_force_n`
//! (50 N, estimate: below that a foot is not reliably loaded).

use super::finite2;
use super::kinematics::LegOdometry;
use crate::local::{FootWrenches, JointVector};
use crate::model::Model;
use crate::signals::TaskSpaceSample;
use gaitflow_framework::prelude::*;
use nalgebra::{Vector2, Vector3};

/// (5.31)–(5.32): the ZMP `[x, y]` on the plane `z = ground_z` of the foot wrenches `feet`
/// (about the sole points `soles`, world-aligned), or `None` when `Σ F_z < min_force_n` or a
/// value is not finite.
pub fn zmp_from_wrenches(feet: &FootWrenches, soles: &[Vector3<f64>; 2], ground_z: f64, min_force_n: f64) -> Option<Vector2<f64>> {
    let mut f = Vector3::zeros();
    let mut t = Vector3::zeros();
    for ((fi, ti), si) in feet.force_n.iter().zip(&feet.torque_nm).zip(soles) {
        f += fi;
        t += ti + si.cross(fi);
    }
    if f.z.is_nan() || f.z < min_force_n {
        return None;
    }
    let z = Vector2::new((ground_z * f.x - t.y) / f.z, (t.x + ground_z * f.y) / f.z);
    finite2(&z).then_some(z)
}

/// Params of [`FootZmp`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FootZmpParams {
    /// Robot model, relative to the graph folder.
    pub urdf: String,
    /// Minimal total vertical force for a valid ZMP, N (estimate).
    pub min_force_n: f64,
}

impl Default for FootZmpParams {
    fn default() -> Self {
        FootZmpParams { urdf: "robots/lola.urdf".into(), min_force_n: 50.0 }
    }
}

/// Block adapter of [`zmp_from_wrenches`] with [`LegOdometry`] (module doc).
pub struct FootZmp {
    odo: LegOdometry,
    min_force_n: f64,
    last: Vector2<f64>,
    feet: In<FootWrenches>,
    theta: In<JointVector>,
    incl: In<Vector2<f64>>,
    w_d: In<TaskSpaceSample>,
    o_zmp: Out<Vector2<f64>>,
    o_valid: Out<bool>,
    o_stance: Out<Vector3<f64>>,
    o_fault: Out<bool>,
}

impl BlockKind for FootZmp {
    const KIND: &'static str = "FootZmp";
    const SOURCE: &'static str = include_str!("zmp.rs");
    type Params = FootZmpParams;

    fn build(p: FootZmpParams, b: &mut Build<'_>) -> Result<Self, String> {
        if !(p.min_force_n.is_finite() && p.min_force_n > 0.0) {
            return Err(format!("min_force_n: expected a finite force > 0, found {}", p.min_force_n));
        }
        let path = b.path(&p.urdf);
        let model = Model::from_urdf_file(&path).map_err(|e| format!("urdf `{}`: {e}", path.display()))?;
        Ok(FootZmp {
            odo: LegOdometry::new(model)?,
            min_force_n: p.min_force_n,
            last: Vector2::zeros(),
            feet: b.input("feet", "measured foot wrenches at the sole points [right, left], world-aligned"),
            theta: b.input("theta", "motor encoder angles θ, rad (joint = θ / gear ratio)"),
            incl: b.input("inclination_rad", "IMU inclination [φx, φy], rad"),
            w_d: b.input_or("w_d", TaskSpaceSample::default(), super::W_D_DOC),
            o_zmp: b.output("zmp_m", "ZMP [x, y] (world, stance-sole odometry), m; last valid one held"),
            o_valid: b.output("valid", "the total vertical force is above min_force_n"),
            o_stance: b.output("stance_sole_m", "stance sole point (world, z = 0), m"),
            o_fault: b.output("fault", "an input was not finite"),
        })
    }
}

impl Block for FootZmp {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let feet = *cx.get(&self.feet);
        let fz = [feet.force_n[0].z, feet.force_n[1].z];
        let (psi, _) = super::planned_heading(cx.get(&self.w_d));
        let odo =
            self.odo.update_at_heading(cx.get(&self.theta), &JointVector::zeros(), cx.get(&self.incl), &Vector2::zeros(), fz, psi, 0.0);
        let (mut valid, fault) = (false, odo.is_none());
        if let Some(o) = &odo {
            if let Some(z) = zmp_from_wrenches(&feet, &o.soles_m, 0.0, self.min_force_n) {
                self.last = z;
                valid = true;
            }
            cx.set(&self.o_stance, o.soles_m[o.stance]);
        }
        cx.set(&self.o_zmp, self.last);
        cx.set(&self.o_valid, valid);
        cx.set(&self.o_fault, fault);
        Ok(())
    }

    fn reset(&mut self) {
        self.odo.reset();
        self.last = Vector2::zeros();
    }
}
