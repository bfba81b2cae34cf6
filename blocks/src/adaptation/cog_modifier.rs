//! CogTrajectoryModifier: applies Problem B's CoG acceleration input at the local control rate
//! (thesis 6.5.4, (6.82)–(6.84)).
//!
//! Each tick `t_k` (period `t_c`) the input of the latest [`CogModification`] at
//! `τ = t_k − t_a` is integrated separately per direction,
//! `Δẋ_b(t_k) = Δẋ_b(t_{k−1}) + t_c u(t_k − t_a)` (6.82), `Δx_b(t_k) = Δx_b(t_{k−1}) + t_c Δẋ_b(t_k)`
//! (6.83) — only the accelerations are used, so `Δx_b` stays C¹ across solutions (Fig. 6.18).
//! `τ` beyond the carried samples, or no valid solution: `u = 0`.
//!
//! Output (6.84): `w_adapted = w_d + [0; Δw_cog; 0]`: the CoG target `cog_m` moves by
//! `(Δx_b, Δy_b)` (rotated from the step frame `T` into the planning frame) in position,
//! velocity (`Δẋ_b`) and acceleration (`u`); the feet keep their place, so the same amount is
//! subtracted from `foot_rel_cog_m` of both feet (the task space holds the feet relative to
//! the CoG). The leg modification `Δw_legs` is `FootTrajectoryModifier`'s (upstream).
//! `Δx_b` is clamped to `max_offset_m`, `Δẋ_b` to `max_velocity_m_per_s` per direction of the
//! step frame `T` (the heading `origin_yaw_rad` of the last valid solution; a box along the
//! planning frame's axes made the limit depend on the walking direction) (kinematic limits,
//! estimates); a non-finite value holds the last good state and raises `fault`. No allocation.
//!
//! Frames: `w_d`, `w_adapted`, `cog_state`, `delta_cog_m`: planning frame `P`; `cog.u`: step
//! frame `T` (rotated into `P` by `cog.origin_yaw_rad`).
//!
//! Ports: inputs `w_d` (`gaitflow::TaskSpaceSample`, required), `cog`
//! (`gaitflow::CogModification`, default none). Outputs `w_adapted`, `cog_state` (`Vector4`
//! `[Δx_b, Δy_b, Δẋ_b, Δẏ_b]`, planning frame; for `CogOptimizerMpc.cog_state`),
//! `delta_cog_m` (`[f64; 2]`, planning frame, for plots), `fault` (bool).
//!
//! Params: `max_offset_m` (0.15), `max_velocity_m_per_s` (1.0), `apply` (true; false: only
//! integrate and publish, `w_d` passes unchanged).

use super::{COG_U_LEN, CogModification};
use crate::signals::TaskSpaceSample;
use gaitflow_framework::prelude::*;
use nalgebra::{Vector3, Vector4};

/// Parameters (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CogModifierParams {
    pub max_offset_m: f64,
    pub max_velocity_m_per_s: f64,
    pub apply: bool,
}

impl Default for CogModifierParams {
    fn default() -> Self {
        CogModifierParams { max_offset_m: 0.15, max_velocity_m_per_s: 1.0, apply: true }
    }
}

/// The integration (6.82), (6.83) in the planning frame (plain Rust).
#[derive(Clone, Debug, Default)]
pub struct CogIntegrator {
    pub params: CogModifierParams,
    /// `[Δx_b, Δy_b]`, `[Δẋ_b, Δẏ_b]`, planning frame.
    pub pos: [f64; 2],
    pub vel: [f64; 2],
}

impl CogIntegrator {
    /// The input `u(t − t_a)` of `m` in the planning frame.
    pub fn input_at(m: &CogModification, t: f64) -> [f64; 2] {
        if !m.valid || m.dt_s.is_nan() || m.dt_s <= 0.0 || !m.time_s.is_finite() {
            return [0.0; 2];
        }
        let i = ((t - m.time_s) / m.dt_s + 1e-9).floor();
        if !(0.0..COG_U_LEN as f64).contains(&i) {
            return [0.0; 2];
        }
        let (ux, uy) = (m.u[0][i as usize], m.u[1][i as usize]);
        let (s, c) = m.origin_yaw_rad.sin_cos();
        let u = [c * ux - s * uy, s * ux + c * uy];
        if u.iter().all(|v| v.is_finite()) { u } else { [0.0; 2] }
    }

    /// One tick of length `t_c` with the limits along the planning frame's axes
    /// ([`step_in_heading`](Self::step_in_heading) at heading 0).
    pub fn step(&mut self, u: [f64; 2], t_c: f64) -> ([f64; 2], bool) {
        self.step_in_heading(u, t_c, 0.0)
    }

    /// One tick of length `t_c` with the planning-frame input `u`; the per-direction limits
    /// `max_offset_m`, `max_velocity_m_per_s` act along the axes of the step frame `T` of
    /// heading `yaw_rad` (the directions of Problem B), not along the planning frame's axes.
    /// Returns the applied input (planning frame) and false if it had to hold. At `yaw_rad = 0`
    /// this is bitwise the planning-frame integration.
    pub fn step_in_heading(&mut self, u: [f64; 2], t_c: f64, yaw_rad: f64) -> ([f64; 2], bool) {
        let (sn, cs) = if yaw_rad.is_finite() { yaw_rad.sin_cos() } else { (0.0, 1.0) };
        let to_t = |v: [f64; 2]| [cs * v[0] + sn * v[1], cs * v[1] - sn * v[0]];
        let to_p = |v: [f64; 2]| [cs * v[0] - sn * v[1], sn * v[0] + cs * v[1]];
        let (lp, lv) = (self.params.max_offset_m, self.params.max_velocity_m_per_s);
        let mut vel = to_t(self.vel);
        let mut pos = to_t(self.pos);
        let mut applied = to_t(u);
        let u = applied;
        for d in 0..2 {
            vel[d] += t_c * u[d];
            if vel[d].abs() > lv {
                vel[d] = vel[d].clamp(-lv, lv);
            }
            pos[d] += t_c * vel[d];
            if pos[d].abs() > lp {
                pos[d] = pos[d].clamp(-lp, lp);
                vel[d] = 0.0;
                applied[d] = 0.0;
            }
        }
        let ok = pos.iter().chain(&vel).all(|v| v.is_finite());
        if ok {
            self.pos = to_p(pos);
            self.vel = to_p(vel);
            (to_p(applied), true)
        } else {
            ([0.0; 2], false)
        }
    }

    /// Adds the modification to `w` (6.84) with acceleration `a`.
    pub fn apply(&self, a: [f64; 2], w: &mut TaskSpaceSample) {
        if !w.valid {
            return;
        }
        for (s, v) in [(&mut w.pos, self.pos), (&mut w.vel, self.vel), (&mut w.acc, a)] {
            let d = Vector3::new(v[0], v[1], 0.0);
            s.cog_m += d;
            for f in s.foot_rel_cog_m.iter_mut() {
                *f -= d;
            }
        }
    }
}

/// Block: see the module doc.
pub struct CogTrajectoryModifier {
    core: CogIntegrator,
    w_d: In<TaskSpaceSample>,
    cog: In<CogModification>,
    o_w: Out<TaskSpaceSample>,
    o_state: Out<Vector4<f64>>,
    o_delta: Out<[f64; 2]>,
    o_fault: Out<bool>,
    faults: u64,
    max_offset: f64,
    /// Heading of the step frame of the last valid solution (the frame of the limits), rad.
    yaw: f64,
}

impl BlockKind for CogTrajectoryModifier {
    const KIND: &'static str = "CogTrajectoryModifier";
    const SOURCE: &'static str = include_str!("cog_modifier.rs");
    type Params = CogModifierParams;

    fn build(p: CogModifierParams, b: &mut Build<'_>) -> Result<Self, String> {
        for (n, v) in [("max_offset_m", p.max_offset_m), ("max_velocity_m_per_s", p.max_velocity_m_per_s)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{n}: expected a finite value >= 0, found {v}"));
            }
        }
        Ok(CogTrajectoryModifier {
            core: CogIntegrator { params: p, ..Default::default() },
            w_d: b.input("w_d", "task-space target (FootTrajectoryModifier.w_adapted or sampler.w_d)"),
            cog: b.input_or("cog", CogModification::default(), "CoG input u (CogOptimizerMpc)"),
            o_w: b.output("w_adapted", "w_d + Δw_cog (6.84)"),
            o_state: b.output("cog_state", "[Δx_b, Δy_b, Δẋ_b, Δẏ_b], planning frame"),
            o_delta: b.output("delta_cog_m", "[Δx_b, Δy_b], planning frame, m"),
            o_fault: b.output("fault", "a non-finite modification (last good one held)"),
            faults: 0,
            max_offset: 0.0,
            yaw: 0.0,
        })
    }
}

impl Block for CogTrajectoryModifier {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let now = cx.time_s();
        let t_c = cx.dt_s();
        let m = cx.get(&self.cog);
        if m.valid && m.origin_yaw_rad.is_finite() {
            self.yaw = m.origin_yaw_rad;
        }
        let u = CogIntegrator::input_at(m, now);
        let (a, ok) = self.core.step_in_heading(u, t_c, self.yaw);
        if !ok {
            self.faults += 1;
        }
        let mut w = *cx.get(&self.w_d);
        if self.core.params.apply {
            self.core.apply(a, &mut w);
        }
        let (p, v) = (self.core.pos, self.core.vel);
        self.max_offset = self.max_offset.max(p[0].hypot(p[1]));
        cx.set(&self.o_w, w);
        cx.set(&self.o_state, Vector4::new(p[0], p[1], v[0], v[1]));
        cx.set(&self.o_delta, p);
        cx.set(&self.o_fault, !ok);
        Ok(())
    }

    fn summary(&self) -> Option<String> {
        Some(format!("max |Δx_b| {:.3} m, {} ticks with a non-finite modification", self.max_offset, self.faults))
    }

    fn reset(&mut self) {
        self.core.pos = [0.0; 2];
        self.core.vel = [0.0; 2];
        self.faults = 0;
        self.max_offset = 0.0;
        self.yaw = 0.0;
    }
}
