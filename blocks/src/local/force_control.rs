//! HybridForceControl: hybrid position/force control of the feet with an explicit compliant
//! contact model, thesis eqs. (3.2)–(3.4) (section 3.2.3, Figure 3.8).
//!
//! Per foot `i` the force-controlled components (selection `S_λ`) are the vertical force and
//! the two horizontal (tilting) moments, `Λ_c,i = [F_z, T_x, T_y]`; the matching task-space
//! components (selection `S_x`) are the vertical foot position and the foot roll/pitch,
//! `x_i = [z, roll, pitch]` (entries of `TaskSpace::foot_rel_cog_m[i].z` and
//! `foot_orient_rad[i].x/.y`). Everything else stays under position control.
//!
//! Frames: `lambda_feet` (Λ_mod) and `measured` (Λ) are in the planning frame P (moments about
//! P's axes, at the sole reference points). The foot roll and pitch of the task space are
//! relative to the upper body about the foot's own axes, so each foot's moments are turned into
//! that foot's heading frame first: `T_foot = R_z(ψ_i)ᵀ T_P` with the planned foot heading
//! `ψ_i = body_orient_rad.z + foot_orient_rad[i].z` of `w_d`. (Without that turn a foot facing
//! +y answered a pitch-moment error with roll, and the robot fell once it had turned ≈ 1 rad.)
//!
//! Contact model (decoupled point contacts with linear stiffness, eq. (2.2), lumped per foot):
//! moving the foot down by `dz` raises `F_z` by `c_z dz`; rolling it by `dα` about +x lifts
//! the +y edge and loads the −y edge, so `T_x` changes by `−c_x dα`; pitching by `dβ` about +y
//! loads the toe, `T_y` changes by `−c_y dβ`. In short `dΛ_c = −C dx` with
//! `C = diag(c_z, c_x, c_y)` (and `dz` entering with a minus sign as well, since `z` up).
//!
//! Control law: imposing the error dynamics (3.2), `ΔΛ̇ + K_λ ΔΛ = 0` with
//! `ΔΛ = Λ_mod − Λ`, on the model `Λ̇ = −C ẋ_stab` gives
//!
//! ```text
//! ẋ_stab = −C⁻¹ (K_λ (Λ_mod − Λ) + Λ̇_mod)        (Λ̇_mod feedforward optional)
//! ẇ_mod = ẇ_d + S_x ẇ_stab                        (3.3)
//! w_mod = w_d + S_x w_stab,  w_stab = ∫ ẇ_stab dt    (3.4)
//! ```
//!
//! so a force below its target moves the foot down (more load), a missing moment tilts the
//! foot into the ground on that side.
//!
//! Force → position blending: each foot has a weight `s_i ∈ [0, 1]`,
//! `s_i = clamp(ρ_i / rho_full, 0, 1)` while the foot is planned on the ground and `0` in
//! swing. The offset integrates `ẋ_stab = s_i ẋ_force − (1 − s_i) x_stab / blend_time_s`, so
//! when the foot unloads (ρ → 0) and lifts off the force control fades out and the offset
//! returns to the planned trajectory (pure position control) with time constant
//! `blend_time_s`. Offsets are limited to `max_offset_m` / `max_offset_rad`. A non-finite
//! measurement switches that foot to position control and raises the fault flag.
//!
//! Contact search (not in the thesis; off by default, `contact_search_speed_m_per_s: 0`): the
//! law above assumes the foot is in contact — a foot that should carry load (weight `s_i > 0`,
//! target `F_z` above `contact_search_target_n`) but measures less than
//! `contact_search_force_n` is lowered at least at `contact_search_speed_m_per_s` (times `s_i`),
//! within `max_offset_m`. The offset it leaves stays while the foot is in contact (the law
//! only acts on force errors), which is what uneven ground needs and what costs lateral pushes;
//! with `contact_search_decay_s > 0` the part the search added returns to the plan with that
//! time constant while the foot measures at least `contact_search_force_n`. Without it a foot a
//! few millimetres above the ground closes the gap at `K_λ ΔF_z / c_z` ≈ 7 mm/s (300 N missing):
//! after a touch-down on a bump the foot tipped off, its double support passed with 0 N on it
//! and the robot dropped onto it when the other foot lifted (docs/robustness.md, class 4).
//!
//! Defaults: the lumped stiffness of the sole contact model, six points per foot with the
//! thesis's `k_c = 1.5·10⁵ N/m` each (section 4.3.6) at heel (x = −0.08 m), ball (0.09 m)
//! and toe (0.16 m), y = ±0.055 m about the sole reference point (graphs/robots/lola.urdf):
//! `c_z = 6 k_c = 9·10⁵ N/m`, `c_x = Σ k_c y² = 2.7·10³ N·m/rad`, `c_y ≈ Σ k_c (x − x̄)² ≈
//! 1·10⁴ N·m/rad` (about the points' centroid). A stiffer model lowers the loop gain
//! `K_λ c_real / c_model` (the first estimate, `c_x = 2·10⁴`, made it ≈ 2.7 1/s instead of 20).
//! `K_λ = 20 1/s` for all components, `rho_full = 0.1`,
//! `blend_time_s = 0.05`, `max_offset_m = 0.04`, `max_offset_rad = 0.15`.
//!
//! Ports: inputs `w_d` (`gaitflow::TaskSpaceSample`), `lambda_feet` (`gaitflow::FootWrenches`,
//! Λ_mod), `measured` (`gaitflow::FootWrenches`, Λ from the FTS at the sole reference points),
//! `rho` (`gaitflow::ForceDistribution`). Outputs `w_mod` (`gaitflow::TaskSpaceSample`),
//! `weight` (`[f64; 2]`, the force-control weights `s_i`), `fault` (bool).
//! Params: `stiffness_z_n_per_m`, `stiffness_roll_nm_per_rad`, `stiffness_pitch_nm_per_rad`,
//! `k_lambda_per_s` (`[z, roll, pitch]`), `rho_full`, `blend_time_s`, `max_offset_m`,
//! `max_offset_rad`, `force_rate_feedforward` (false), `contact_search_speed_m_per_s` (0: off),
//! `contact_search_force_n` (30 N), `contact_search_target_n` (30 N), `contact_search_decay_s`
//! (0: the searched height stays).

use super::FootWrenches;
use crate::signals::{ForceDistribution, TaskSpaceSample};
use gaitflow_framework::prelude::*;
use nalgebra::Vector3;

/// Parameters of the hybrid position/force control (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceControlParams {
    /// Contact stiffness of the vertical force, N/m.
    pub stiffness_z_n_per_m: f64,
    /// Tilting stiffness about x, N·m/rad.
    pub stiffness_roll_nm_per_rad: f64,
    /// Tilting stiffness about y, N·m/rad.
    pub stiffness_pitch_nm_per_rad: f64,
    /// `K_λ` of (3.2) for `[F_z, T_x, T_y]`, 1/s.
    pub k_lambda_per_s: [f64; 3],
    /// Load factor above which a foot is fully force controlled.
    pub rho_full: f64,
    /// Time constant of the return to position control, s.
    pub blend_time_s: f64,
    /// Limit of the vertical offset, m.
    pub max_offset_m: f64,
    /// Limit of the roll/pitch offsets, rad.
    pub max_offset_rad: f64,
    /// Add the `Λ̇_mod` feedforward term (finite difference of the target).
    pub force_rate_feedforward: bool,
    /// Contact search (module doc): the least downward speed of a force-controlled foot that
    /// carries less than `contact_search_force_n` while its target is more, m/s; 0: off.
    pub contact_search_speed_m_per_s: f64,
    /// Vertical force below which a foot counts as out of contact for the search, N.
    pub contact_search_force_n: f64,
    /// The search starts only once the foot's target `F_z` exceeds this, N.
    pub contact_search_target_n: f64,
    /// Time constant with which the height a search added returns to the plan while the foot
    /// carries load, s; 0: it stays.
    pub contact_search_decay_s: f64,
}

impl Default for ForceControlParams {
    fn default() -> Self {
        ForceControlParams {
            stiffness_z_n_per_m: 9.0e5,
            stiffness_roll_nm_per_rad: 2.7e3,
            stiffness_pitch_nm_per_rad: 1.0e4,
            k_lambda_per_s: [20.0; 3],
            rho_full: 0.1,
            blend_time_s: 0.05,
            max_offset_m: 0.04,
            max_offset_rad: 0.15,
            force_rate_feedforward: false,
            contact_search_speed_m_per_s: 0.0,
            contact_search_force_n: 30.0,
            contact_search_target_n: 30.0,
            contact_search_decay_s: 0.0,
        }
    }
}

impl ForceControlParams {
    pub fn validate(&self) -> Result<(), String> {
        let pos = [
            ("stiffness_z_n_per_m", self.stiffness_z_n_per_m),
            ("stiffness_roll_nm_per_rad", self.stiffness_roll_nm_per_rad),
            ("stiffness_pitch_nm_per_rad", self.stiffness_pitch_nm_per_rad),
            ("rho_full", self.rho_full),
            ("blend_time_s", self.blend_time_s),
            ("max_offset_m", self.max_offset_m),
            ("max_offset_rad", self.max_offset_rad),
        ];
        for (n, v) in pos {
            if !v.is_finite() || v <= 0.0 {
                return Err(format!("{n} must be finite and > 0, found {v}"));
            }
        }
        if !(self.contact_search_speed_m_per_s.is_finite() && self.contact_search_speed_m_per_s >= 0.0) {
            return Err(format!("contact_search_speed_m_per_s must be finite and >= 0, found {}", self.contact_search_speed_m_per_s));
        }
        if !(self.contact_search_force_n.is_finite() && self.contact_search_force_n > 0.0) {
            return Err(format!("contact_search_force_n must be finite and > 0, found {}", self.contact_search_force_n));
        }
        if !(self.contact_search_target_n.is_finite() && self.contact_search_target_n >= self.contact_search_force_n) {
            return Err(format!(
                "contact_search_target_n must be finite and >= contact_search_force_n ({}), found {}",
                self.contact_search_force_n, self.contact_search_target_n
            ));
        }
        if !(self.contact_search_decay_s.is_finite() && self.contact_search_decay_s >= 0.0) {
            return Err(format!("contact_search_decay_s must be finite and >= 0, found {}", self.contact_search_decay_s));
        }
        for k in self.k_lambda_per_s {
            if !k.is_finite() || k < 0.0 {
                return Err(format!("k_lambda_per_s must be finite and >= 0, found {k}"));
            }
        }
        Ok(())
    }
}

/// The controlled components `[F_z, T_x, T_y]` of foot `i`'s wrench (given in the planning
/// frame P), with the moments turned into the foot's heading frame: `T_foot = R_z(ψ_i)ᵀ T_P`,
/// `ψ_i` the foot's planned heading in P. At `ψ_i = 0` the turn is exact (c = 1, s = 0).
fn controlled(w: &FootWrenches, i: usize, heading_rad: f64) -> Vector3<f64> {
    let (s, c) = heading_rad.sin_cos();
    let t = &w.torque_nm[i];
    Vector3::new(w.force_n[i].z, c * t.x + s * t.y, c * t.y - s * t.x)
}

/// Planned heading of foot `i` in the planning frame P: the upper-body heading plus the foot's
/// heading relative to the upper body (`TaskSpace::foot_orient_rad[i].z`); 0 if not finite.
fn foot_heading(w_d: &TaskSpaceSample, i: usize) -> f64 {
    let psi = w_d.pos.body_orient_rad.z + w_d.pos.foot_orient_rad[i].z;
    if psi.is_finite() { psi } else { 0.0 }
}

/// State of the hybrid position/force control (the integrated offsets `w_stab`).
#[derive(Debug, Clone)]
pub struct HybridForceController {
    pub params: ForceControlParams,
    /// `x_stab,i = [z, roll, pitch]` per foot `[right, left]`.
    offset: [Vector3<f64>; 2],
    rate: [Vector3<f64>; 2],
    weight: [f64; 2],
    /// The part of each foot's vertical offset that the contact search added (≤ 0), m.
    searched: [f64; 2],
    last_target: Option<[Vector3<f64>; 2]>,
    fault: bool,
}

impl HybridForceController {
    pub fn new(params: ForceControlParams) -> Self {
        HybridForceController {
            params,
            offset: [Vector3::zeros(); 2],
            rate: [Vector3::zeros(); 2],
            weight: [0.0; 2],
            searched: [0.0; 2],
            last_target: None,
            fault: false,
        }
    }

    /// Back to zero offsets.
    pub fn reset(&mut self) {
        *self = HybridForceController::new(self.params.clone());
    }

    /// Offsets `x_stab = [z, roll, pitch]` per foot.
    pub fn offsets(&self) -> &[Vector3<f64>; 2] {
        &self.offset
    }

    /// Force-control weights `s_i`.
    pub fn weights(&self) -> [f64; 2] {
        self.weight
    }

    /// A measurement of the last step was not finite.
    pub fn fault(&self) -> bool {
        self.fault
    }

    /// `ẋ_stab` of the module doc for foot `i` with weight 1 (pure force control).
    pub fn force_law(&self, target: &Vector3<f64>, measured: &Vector3<f64>, target_rate: &Vector3<f64>) -> Vector3<f64> {
        let p = &self.params;
        let c = [p.stiffness_z_n_per_m, p.stiffness_roll_nm_per_rad, p.stiffness_pitch_nm_per_rad];
        let mut v = Vector3::zeros();
        for k in 0..3 {
            v[k] = -(p.k_lambda_per_s[k] * (target[k] - measured[k]) + target_rate[k]) / c[k];
        }
        v
    }

    /// One control step of length `dt_s`: updates `w_stab` and writes `w_mod` (3.3)–(3.4).
    pub fn step(
        &mut self,
        dt_s: f64,
        w_d: &TaskSpaceSample,
        target: &FootWrenches,
        measured: &FootWrenches,
        rho: &ForceDistribution,
        w_mod: &mut TaskSpaceSample,
    ) {
        let p = &self.params;
        self.fault = false;
        let heading = [foot_heading(w_d, 0), foot_heading(w_d, 1)];
        let tgt = [controlled(target, 0, heading[0]), controlled(target, 1, heading[1])];
        let tgt_ok = tgt.iter().all(|v| v.iter().all(|x| x.is_finite()));
        let rate = match (&self.last_target, p.force_rate_feedforward && tgt_ok && dt_s > 0.0) {
            (Some(last), true) => [(tgt[0] - last[0]) / dt_s, (tgt[1] - last[1]) / dt_s],
            _ => [Vector3::zeros(); 2],
        };
        if tgt_ok {
            self.last_target = Some(tgt);
        }
        let dt = if dt_s.is_finite() && dt_s > 0.0 { dt_s } else { 0.0 };
        for i in 0..2 {
            let meas = controlled(measured, i, heading[i]);
            let meas_ok = meas.iter().all(|x| x.is_finite());
            let r = rho.rho[i];
            let mut s = if rho.planned_contact[i] && r.is_finite() { (r / p.rho_full).clamp(0.0, 1.0) } else { 0.0 };
            if !(meas_ok && tgt_ok) {
                s = 0.0;
                self.fault = true;
            }
            let mut force = if s > 0.0 { self.force_law(&tgt[i], &meas, &rate[i]) } else { Vector3::zeros() };
            if s > 0.0
                && p.contact_search_speed_m_per_s > 0.0
                && meas[0] < p.contact_search_force_n
                && tgt[i][0] > p.contact_search_target_n
            {
                // Out of contact: the contact model's gain does not hold; lower the foot at
                // least at the search speed until it carries load.
                let law = force[0];
                force[0] = law.min(-p.contact_search_speed_m_per_s);
                self.searched[i] += (force[0] - law) * s * dt;
            }
            let mut xd = force * s - self.offset[i] * ((1.0 - s) / p.blend_time_s);
            if p.contact_search_decay_s > 0.0 && meas[0] >= p.contact_search_force_n && self.searched[i] < 0.0 {
                // Loaded again: what the search added returns to the plan.
                let up = -self.searched[i] / p.contact_search_decay_s;
                xd[0] += up;
                self.searched[i] += up * dt;
            }
            let mut x = self.offset[i] + xd * dt;
            let lim = [p.max_offset_m, p.max_offset_rad, p.max_offset_rad];
            for k in 0..3 {
                if x[k] > lim[k] || x[k] < -lim[k] {
                    x[k] = x[k].clamp(-lim[k], lim[k]);
                    xd[k] = if dt > 0.0 { (x[k] - self.offset[i][k]) / dt } else { 0.0 };
                }
            }
            self.offset[i] = x;
            self.rate[i] = xd;
            self.weight[i] = s;
            // The searched part is never more than the offset itself (the blend back in swing).
            self.searched[i] = self.searched[i].max(x[0].min(0.0));
        }
        *w_mod = *w_d;
        for i in 0..2 {
            w_mod.pos.foot_rel_cog_m[i].z += self.offset[i][0];
            w_mod.pos.foot_orient_rad[i].x += self.offset[i][1];
            w_mod.pos.foot_orient_rad[i].y += self.offset[i][2];
            w_mod.vel.foot_rel_cog_m[i].z += self.rate[i][0];
            w_mod.vel.foot_orient_rad[i].x += self.rate[i][1];
            w_mod.vel.foot_orient_rad[i].y += self.rate[i][2];
        }
    }
}

/// Block adapter of [`HybridForceController`] (ports in the module doc).
pub struct HybridForceControl {
    alg: HybridForceController,
    dt_s: f64,
    w_d: In<TaskSpaceSample>,
    target: In<FootWrenches>,
    measured: In<FootWrenches>,
    rho: In<ForceDistribution>,
    w_mod: Out<TaskSpaceSample>,
    weight: Out<[f64; 2]>,
    fault: Out<bool>,
}

impl BlockKind for HybridForceControl {
    const KIND: &'static str = "HybridForceControl";
    const SOURCE: &'static str = include_str!("force_control.rs");
    type Params = ForceControlParams;

    fn build(p: ForceControlParams, b: &mut Build<'_>) -> Result<Self, String> {
        p.validate()?;
        let dt_s = b.require_period()?;
        Ok(HybridForceControl {
            alg: HybridForceController::new(p),
            dt_s,
            w_d: b.input("w_d", "ideal task-space target w_d"),
            target: b.input("lambda_feet", "desired foot wrenches Λ_mod"),
            measured: b.input("measured", "measured foot wrenches Λ (sole reference points)"),
            rho: b.input("rho", "force distribution ρ and planned contacts"),
            w_mod: b.output("w_mod", "modified task-space target w_mod (3.3)-(3.4)"),
            weight: b.output("weight", "force-control weights s_i [right, left]"),
            fault: b.output("fault", "a measured wrench was not finite"),
        })
    }
}

impl Block for HybridForceControl {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let w_d = *cx.get(&self.w_d);
        let target = *cx.get(&self.target);
        let measured = *cx.get(&self.measured);
        let rho = *cx.get(&self.rho);
        let mut w_mod = TaskSpaceSample::default();
        self.alg.step(self.dt_s, &w_d, &target, &measured, &rho, &mut w_mod);
        cx.set(&self.w_mod, w_mod);
        cx.set(&self.weight, self.alg.weights());
        cx.set(&self.fault, self.alg.fault());
        Ok(())
    }

    fn reset(&mut self) {
        self.alg.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs the controller for `n` 1 ms steps with both feet planned on the ground, the left
    /// carrying all of the target load (`ρ = [0, 1]`, 600 N) and measuring `left_fz_n`; returns
    /// the left foot's vertical offset.
    fn left_offset_after(p: ForceControlParams, n: usize, left_fz_n: f64) -> f64 {
        let mut c = HybridForceController::new(p);
        let w_d = TaskSpaceSample::default();
        let mut target = FootWrenches::default();
        target.force_n[1].z = 600.0;
        let mut measured = FootWrenches::default();
        measured.force_n[0].z = 600.0;
        measured.force_n[1].z = left_fz_n;
        let rho = ForceDistribution { rho: [0.0, 1.0], planned_contact: [true, true] };
        let mut w_mod = TaskSpaceSample::default();
        for _ in 0..n {
            c.step(1e-3, &w_d, &target, &measured, &rho, &mut w_mod);
        }
        assert_eq!(w_mod.pos.foot_rel_cog_m[1].z, c.offsets()[1][0]);
        c.offsets()[1][0]
    }

    #[test]
    fn the_height_a_search_added_decays_once_the_foot_is_loaded() {
        let p = ForceControlParams { contact_search_speed_m_per_s: 0.1, contact_search_decay_s: 1.0, ..Default::default() };
        let mut c = HybridForceController::new(p);
        let w_d = TaskSpaceSample::default();
        let mut target = FootWrenches::default();
        target.force_n[1].z = 600.0;
        let mut measured = FootWrenches::default();
        let rho = ForceDistribution { rho: [0.0, 1.0], planned_contact: [true, true] };
        let mut w_mod = TaskSpaceSample::default();
        // 100 ms without load: 10 mm down (the law's own 0.13 mm included).
        for _ in 0..100 {
            c.step(1e-3, &w_d, &target, &measured, &rho, &mut w_mod);
        }
        let searched = c.searched[1];
        assert!((searched + 0.01 - 0.1 * 20.0 * 600.0 / 9.0e5).abs() < 1e-9, "{searched}");
        // Loaded as targeted (no force error): the searched part returns, time constant 1 s.
        measured.force_n[1].z = 600.0;
        let before = c.offsets()[1][0];
        for _ in 0..1000 {
            c.step(1e-3, &w_d, &target, &measured, &rho, &mut w_mod);
        }
        let expected = before - searched * (1.0 - (1.0f64 - 1e-3).powi(1000));
        assert!((c.offsets()[1][0] - expected).abs() < 1e-9, "{} vs {expected}", c.offsets()[1][0]);
        // Without the decay it stays.
        let mut keep = HybridForceController::new(ForceControlParams { contact_search_speed_m_per_s: 0.1, ..Default::default() });
        measured.force_n[1].z = 0.0;
        for _ in 0..100 {
            keep.step(1e-3, &w_d, &target, &measured, &rho, &mut w_mod);
        }
        measured.force_n[1].z = 600.0;
        let held = keep.offsets()[1][0];
        for _ in 0..1000 {
            keep.step(1e-3, &w_d, &target, &measured, &rho, &mut w_mod);
        }
        assert_eq!(keep.offsets()[1][0], held);
    }

    #[test]
    fn contact_search_lowers_an_unloaded_foot_at_the_search_speed() {
        // Off: the contact-model law, ẋ = −K_λ ΔF / c_z = −20 · 600 / 9e5 m/s.
        let off = left_offset_after(ForceControlParams::default(), 100, 0.0);
        assert!((off + 0.1 * 20.0 * 600.0 / 9.0e5).abs() < 1e-9, "{off}");
        // On: at least 0.1 m/s down while the foot measures less than 30 N.
        let on = ForceControlParams { contact_search_speed_m_per_s: 0.1, ..Default::default() };
        let x = left_offset_after(on.clone(), 100, 0.0);
        assert!((x + 0.01).abs() < 1e-9, "{x}");
        // Bounded by max_offset_m.
        assert!((left_offset_after(on.clone(), 1000, 0.0) + 0.04).abs() < 1e-12);
        // A foot in contact (above the search force) follows the law as without the search.
        let loaded = left_offset_after(on.clone(), 100, 200.0);
        assert_eq!(loaded, left_offset_after(ForceControlParams::default(), 100, 200.0));
        // The search waits for a target above contact_search_target_n: 600 N is not above 700 N.
        let late = ForceControlParams { contact_search_target_n: 700.0, ..on.clone() };
        assert_eq!(left_offset_after(late, 100, 0.0), off);
        // Bad values are refused with the reason.
        let e = ForceControlParams { contact_search_speed_m_per_s: -0.1, ..on.clone() }.validate().unwrap_err();
        assert!(e.contains("contact_search_speed_m_per_s"), "{e}");
        let e = ForceControlParams { contact_search_target_n: 10.0, ..on }.validate().unwrap_err();
        assert!(e.contains("contact_search_target_n") && e.contains("10"), "{e}");
    }
}
