//! PatternSampler: evaluates the planned motion at the local control rate — the ideal
//! task-space target `w_d, ẇ_d, ẅ_d`, the ideal total contact wrench `λ_d = [F_0, T_0]` and the
//! force distribution ρ for the current instant (thesis section 3.2.3: "The local control runs
//! with a cycle time of t_c = 1 ms and uses the planned motion (w_d, ẇ_d) and total forces and
//! moments (λ_d = [F_0, T_0]^T) for the current time instant").
//!
//! Ports: input `motion` (`gaitflow::PlannedMotion`, required; from a pattern generator);
//! outputs `w_d` (`gaitflow::TaskSpaceSample`), `lambda_d` (`gaitflow::ContactWrench`), `rho`
//! (`gaitflow::ForceDistribution`), `zmp_m` (`Vector2<f64>`, planned ZMP), `zmp_margin_m`
//! (`f64`, its signed distance to the planned support polygon, positive inside) and `fault`
//! (`bool`).
//!
//! Between grid points the motion is interpolated by quintic Hermite polynomials (C²; exact
//! for the quintic foot trajectories). The task space `w ∈ R^22` is formed as in 3.2.3: feet
//! relative to the CoG, feet orientation relative to the upper body (heading difference; the
//! feet are planned flat), absolute CoG, upper-body orientation (desired inclination and
//! heading), toes and camera head (0). `T_0` is the moment of `F_0` acting at the ZMP about the
//! ρ-weighted foot point, so foot `i` carries `ρ_i λ_d` about its own reference point.
//!
//! Before the first motion arrives the outputs are zero with `w_d.valid = false`. Past the end
//! of a motion that ends at rest the last sample is held (exact); past the end of a moving
//! motion the last position is held with zero velocity, `w_d.valid = false` and `fault = true`.
//! Allocation-free.
//!
//! Params: `sole_length_m`, `sole_width_m` (0.24 m × 0.11 m, estimate) for the ZMP margin.

use super::motion::Lookup;
use super::support::{Sole, zmp_margin};
use crate::signals::{ContactWrench, ForceDistribution, MotionSample, PlannedMotion, TaskSpace, TaskSpaceSample};
use gaitflow_framework::prelude::*;
use nalgebra::{Vector2, Vector3};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SamplerParams {
    /// Sole length, m (estimate).
    pub sole_length_m: f64,
    /// Sole width, m (estimate).
    pub sole_width_m: f64,
}

impl Default for SamplerParams {
    fn default() -> Self {
        let s = Sole::default();
        SamplerParams { sole_length_m: s.length_m, sole_width_m: s.width_m }
    }
}

/// `w_d, ẇ_d, ẅ_d` of a motion sample.
pub fn task_space(s: &MotionSample) -> (TaskSpace, TaskSpace, TaskSpace) {
    let mut w = [TaskSpace::default(); 3];
    for (k, t) in w.iter_mut().enumerate() {
        let pick = |v: &crate::signals::Kin3| match k {
            0 => v.p,
            1 => v.v,
            _ => v.a,
        };
        let pick1 = |v: &crate::signals::Kin1| match k {
            0 => v.p,
            1 => v.v,
            _ => v.a,
        };
        let cog = pick(&s.cog);
        for i in 0..2 {
            t.foot_rel_cog_m[i] = pick(&s.feet[i]) - cog;
            // The upper body is planned upright, so the foot's roll and pitch relative to it
            // are its own: R_Tᵀ R_foot = R_z(yaw_f − yaw_T) R_y(pitch) R_x(roll).
            t.foot_orient_rad[i] =
                Vector3::new(pick1(&s.feet_roll[i]), pick1(&s.feet_pitch[i]), pick1(&s.feet_yaw[i]) - pick1(&s.body_yaw));
        }
        t.cog_m = cog;
        let incl = if k == 0 { s.inclination_d_rad } else { Vector2::zeros() };
        t.body_orient_rad = Vector3::new(incl[0], incl[1], pick1(&s.body_yaw));
    }
    (w[0], w[1], w[2])
}

/// `λ_d` and ρ of a motion sample.
pub fn ideal_forces(s: &MotionSample) -> (ContactWrench, ForceDistribution) {
    let cbar = s.feet[0].p * s.rho[0] + s.feet[1].p * s.rho[1];
    let torque = (Vector3::new(s.zmp_m[0], s.zmp_m[1], cbar[2]) - cbar).cross(&s.force_n);
    (ContactWrench { force_n: s.force_n, torque_nm: torque, point_m: cbar }, ForceDistribution { rho: s.rho, planned_contact: s.contact })
}

/// Block: see the module doc.
pub struct PatternSampler {
    sole: Sole,
    motion: In<PlannedMotion>,
    w_d: Out<TaskSpaceSample>,
    lambda_d: Out<ContactWrench>,
    rho: Out<ForceDistribution>,
    zmp: Out<Vector2<f64>>,
    margin: Out<f64>,
    fault: Out<bool>,
}

impl BlockKind for PatternSampler {
    const KIND: &'static str = "PatternSampler";
    const SOURCE: &'static str = include_str!("sampler.rs");
    type Params = SamplerParams;

    fn build(p: SamplerParams, b: &mut Build<'_>) -> Result<Self, String> {
        for (n, v) in [("sole_length_m", p.sole_length_m), ("sole_width_m", p.sole_width_m)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{n} must be finite and > 0, found {v}"));
            }
        }
        Ok(PatternSampler {
            sole: Sole { length_m: p.sole_length_m, width_m: p.sole_width_m },
            motion: b.input("motion", "planned motion (from a pattern generator)"),
            w_d: b.output("w_d", "ideal task-space target w_d with velocity and acceleration"),
            lambda_d: b.output("lambda_d", "ideal total contact wrench [F_0, T_0]"),
            rho: b.output("rho", "force distribution (load factors) and planned contacts"),
            zmp: b.output("zmp_m", "planned ZMP, m"),
            margin: b.output("zmp_margin_m", "signed distance of the planned ZMP to the support polygon, m"),
            fault: b.output("fault", "the motion ran out while moving"),
        })
    }
}

impl Block for PatternSampler {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let t = cx.time_s();
        let (s, lookup) = cx.get(&self.motion).sample_at(t);
        let phase = cx.get(&self.motion).phase_at(t).map(|p| p.phase).unwrap_or_default();
        if lookup == Lookup::Empty {
            cx.set(&self.w_d, TaskSpaceSample { time_s: t, ..Default::default() });
            return Ok(());
        }
        let (pos, vel, acc) = task_space(&s);
        let fault = lookup == Lookup::AfterMoving;
        let (lambda, rho) = ideal_forces(&s);
        let feet = [(s.feet[0].p[0], s.feet[0].p[1], s.feet_yaw[0].p), (s.feet[1].p[0], s.feet[1].p[1], s.feet_yaw[1].p)];
        let m = zmp_margin(&s.zmp_m, &feet, s.contact, &self.sole);
        cx.set(&self.w_d, TaskSpaceSample { time_s: t, pos, vel, acc, phase, planned_contact: s.contact, valid: !fault });
        cx.set(&self.lambda_d, lambda);
        cx.set(&self.rho, rho);
        cx.set(&self.zmp, s.zmp_m);
        cx.set(&self.margin, if m.is_finite() { m } else { -1.0 });
        cx.set(&self.fault, fault);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::global::pattern::{PatternGenerator, PatternParams};
    use crate::signals::{StepEvent, StepPlan, WalkingState};
    use gaitflow_framework::testing::Harness;

    #[test]
    fn samples_the_standing_motion_and_reports_faults() {
        let mut h = Harness::new::<PatternSampler>("()", 1000);
        let motion = h.input::<PlannedMotion>("motion");
        let w = h.output::<TaskSpaceSample>("w_d");
        let lambda = h.output::<ContactWrench>("lambda_d");
        let rho = h.output::<ForceDistribution>("rho");
        let margin = h.output::<f64>("zmp_margin_m");
        let fault = h.output::<bool>("fault");
        h.step();
        assert!(!h.get(&w).valid, "no motion yet");
        let mut g = PatternGenerator::bvp(PatternParams::default()).unwrap_or_else(|e| panic!("{e}"));
        let mut m = PlannedMotion::default();
        g.plan(0.0, &StepEvent::default(), &WalkingState::default(), &StepPlan::default(), &mut m);
        h.set(&motion, m.clone());
        h.step();
        let wd = h.get(&w);
        assert!(wd.valid);
        assert!((wd.pos.cog_m[2] - 0.9).abs() < 1e-12);
        assert!((wd.pos.foot_rel_cog_m[0] - Vector3::new(0.0, -0.1, -0.9)).norm() < 1e-12);
        assert!((h.get(&lambda).force_n[2] - 60.0 * 9.81).abs() < 1e-9);
        assert!(h.get(&lambda).torque_nm.norm() < 1e-9);
        assert_eq!(h.get(&rho).rho, [0.5, 0.5]);
        assert!((h.get(&margin) - 0.12).abs() < 1e-12);
        // A motion that does not end at rest, sampled past its end: hold and flag.
        m.at_rest_after_end = false;
        h.set(&motion, m);
        h.step_n(1000);
        assert!(h.get(&fault) && !h.get(&w).valid);
        assert!(h.get(&w).pos.cog_m.iter().all(|v| v.is_finite()));
    }
}
