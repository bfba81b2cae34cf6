//! CogOptimizerMpc: Problem B (thesis 6.5, Fig. 6.19) as model-predictive control at the
//! trajectory-adaptation rate (50 Hz), both directions independently.
//!
//! Per call at `t_a` and per plane: the planned motion sampled onto the grid
//! `t_a + k Δt` over the moving horizon `T_h` (section 6.5.4; default the step time 0.8 s of
//! the 6.5.1 example, `Δt` = 4 ms) and projected onto the plane; the reduced-model state from the
//! estimated inclination and rate by Algorithm 1; the CoG modification `Δx_b`, `Δẋ_b` now
//! applied (input `cog_state`, fed back from the 1 kHz [`CogTrajectoryModifier`]) as the initial
//! value of (6.35); the warm start (6.81) `u⁰(τ) = u_prev(τ + Δt_mpc)` with the new end of the
//! horizon filled with zeros (the previous costates and search direction are discarded, as in
//! the thesis); `max_iterations` (3) iterations of [`CogOptimizer::solve_from`] — the conjugate
//! gradient on `u` ∈ `[−3, 3]` m/s² with, by default, the footstep parameter `p` of Algorithm 3
//! updated by Newton's method (6.80) from the heuristic (6.47) (`cog.parameter: Fixed` is the
//! p-free variant of 6.5.1 / the thesis's final implementation).
//!
//! A plane whose solve fails (non-finite state or cost, a non-finite or out-of-range result)
//! keeps its warm start — the previous solution shifted to `t_a` — and previous `p`, and
//! raises `fault`; nothing non-finite leaves the block.
//!
//! Outputs: `cog` ([`CogModification`]: the first [`COG_U_LEN`](super::COG_U_LEN) samples of
//! `u` per direction, crossing to the 1 kHz group one 50 Hz period later by logical execution
//! time), `modification` (a [`FootModification`] with `ΔL = [p_x, p_y]` (section 6.5.4: "the
//! values for the parameter ... are directly used as footstep modification values") bounded to
//! the box `P` of `FootstepOptimizer`, and the predictive inclination compensation
//! (6.27)–(6.31) from the predicted `φ(t1)` when `t1` lies within the horizon — for the
//! unchanged `FootTrajectoryModifier`), `fault`, `evaluations` (u64, both planes),
//! `modifications` (u64, running count of steps with `|p| > count_threshold_m`).
//!
//! Inputs: `motion` (`gaitflow::PlannedMotion`, required), `inclination_rad`,
//! `inclination_rate_rad_per_s` (`Vector2` `[φx, φy]`, stabilisation convention, as
//! `FootstepOptimizer`), `cog_state` (`Vector4` `[Δx_b, Δy_b, Δẋ_b, Δẏ_b]`, planning frame;
//! default zero).
//!
//! Params: `cog` (`CogParams`, Table 6.3; here `max_iterations: 3`, `parameter: Newton`),
//! `horizon_s` (0.8), `dt_s` (0.004), `optimize_sagittal`, `optimize_lateral` (true),
//! `bounds_x_m` (`[-0.2, 0.3]`), `bounds_y_outward_m` (0.2), `bounds_y_inward_m` (0.05),
//! `footstep` (true: publish `p` as `ΔL`), `inclination_compensation` (true),
//! `smooth_saturation_kappa_per_nm` (0.05: the smooth saturation (4.45), so the costate
//! gradient is exact), `count_threshold_m` (0.01). No allocation in `step` after the first
//! call.

use super::ModifiedStepCounter;
use super::cog::{CogOptimizer, CogParams, ExtState, ParamUpdate};
use super::footstep::StepWindows;
use super::{CogModification, FootModification};
use crate::prediction::init::init_reduced;
use crate::prediction::input::{Plane, PredictionInput};
use crate::prediction::params::Saturation;
use crate::prediction::{ModelParams, ReducedModel};
use crate::signals::{Foot, PlannedMotion};
use gaitflow_framework::prelude::*;
use nalgebra::{Vector2, Vector4};

/// Parameters (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CogMpcParams {
    pub cog: CogParams,
    pub horizon_s: f64,
    pub dt_s: f64,
    pub optimize_sagittal: bool,
    pub optimize_lateral: bool,
    pub bounds_x_m: [f64; 2],
    pub bounds_y_outward_m: f64,
    pub bounds_y_inward_m: f64,
    pub footstep: bool,
    pub inclination_compensation: bool,
    pub smooth_saturation_kappa_per_nm: f64,
    pub count_threshold_m: f64,
}

impl Default for CogMpcParams {
    fn default() -> Self {
        CogMpcParams {
            cog: CogParams { max_iterations: 3, parameter: ParamUpdate::Newton, ..CogParams::default() },
            horizon_s: 0.8,
            dt_s: 0.004,
            optimize_sagittal: true,
            optimize_lateral: true,
            bounds_x_m: [-0.2, 0.3],
            bounds_y_outward_m: 0.2,
            bounds_y_inward_m: 0.05,
            footstep: true,
            inclination_compensation: true,
            smooth_saturation_kappa_per_nm: 0.05,
            count_threshold_m: 0.01,
        }
    }
}

impl CogMpcParams {
    pub fn validate(&self) -> Result<(), String> {
        let pos =
            [("horizon_s", self.horizon_s), ("dt_s", self.dt_s), ("smooth_saturation_kappa_per_nm", self.smooth_saturation_kappa_per_nm)];
        for (n, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{n}: expected a finite value > 0, found {v}"));
            }
        }
        if self.horizon_s < 2.0 * self.dt_s {
            return Err(format!("horizon_s: expected at least two steps of dt_s = {}, found {}", self.dt_s, self.horizon_s));
        }
        let b = self.bounds_x_m;
        if !(b[0].is_finite() && b[1].is_finite() && b[0] <= 0.0 && b[1] >= 0.0) {
            return Err(format!("bounds_x_m: expected finite [min <= 0, max >= 0], found {b:?}"));
        }
        for (n, v) in [("bounds_y_outward_m", self.bounds_y_outward_m), ("bounds_y_inward_m", self.bounds_y_inward_m)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{n}: expected finite >= 0, found {v}"));
            }
        }
        let c = &self.cog;
        if !(c.u_min.is_finite() && c.u_max.is_finite() && c.u_min <= 0.0 && c.u_max >= 0.0) {
            return Err(format!("cog.u_min/u_max: expected finite u_min <= 0 <= u_max, found [{}, {}]", c.u_min, c.u_max));
        }
        if !(c.alpha0 > 0.0 && c.shrink > 0.0 && c.shrink < 1.0) {
            return Err(format!("cog.alpha0 > 0 and 0 < cog.shrink < 1 expected, found {} and {}", c.alpha0, c.shrink));
        }
        Ok(())
    }
}

/// One direction's optimiser, model and grid.
struct PlaneMpc {
    plane: Plane,
    model: ReducedModel,
    opt: CogOptimizer,
    input: PredictionInput,
    warm: Vec<f64>,
    last_t: Option<f64>,
    p: f64,
}

/// Problem B MPC in both planes (plain Rust; the block below feeds it).
pub struct CogMpcCore {
    pub params: CogMpcParams,
    planes: [PlaneMpc; 2],
    sequence: u64,
    last_mod: FootModification,
    modified_steps: ModifiedStepCounter,
}

impl CogMpcCore {
    pub fn new(params: CogMpcParams) -> Result<Self, String> {
        params.validate()?;
        let n = PredictionInput::grid_len(params.horizon_s, params.dt_s) - 1;
        let mk = |plane: Plane| -> Result<PlaneMpc, String> {
            let mut mp = ModelParams::for_plane(plane);
            mp.saturation = Saturation::Smooth { kappa_per_nm: params.smooth_saturation_kappa_per_nm };
            // Problem B keeps the chapter-4 foot centred on the ankle: its weights (Table 6.4
            // and the choices in `CogParams`) were validated with it, and with the robot's sole
            // (`ModelParams::sole_centre_m`) it held the sagittal tilt after a 20 N s push from
            // behind to 0.13 rad instead of 0.05 rad (graphs/push_in_place_cog.ron, seed 1,
            // measured). Moving it to the robot's sole needs that retuning first.
            mp.sole_centre_m = 0.0;
            let model = ReducedModel::new(mp).map_err(|e| format!("{plane:?} model: {e}"))?;
            Ok(PlaneMpc {
                plane,
                model,
                opt: CogOptimizer::new(params.cog.clone(), params.dt_s, n),
                input: PredictionInput::with_capacity(n + 1),
                warm: vec![0.0; n],
                last_t: None,
                p: 0.0,
            })
        };
        Ok(CogMpcCore {
            planes: [mk(Plane::Sagittal)?, mk(Plane::Lateral)?],
            params,
            sequence: 0,
            last_mod: FootModification::default(),
            modified_steps: ModifiedStepCounter::default(),
        })
    }

    /// Running count of modified steps.
    pub fn modifications(&self) -> u64 {
        self.modified_steps.count()
    }

    /// The optimised input trajectory of a plane (for studies and tests).
    pub fn input_trajectory(&self, plane: Plane) -> &[f64] {
        &self.planes[plane.horizontal_index()].opt.u
    }

    /// One MPC call at `t0` with the estimated inclination and rate `[φx, φy]` and the applied
    /// CoG modification `[Δx_b, Δy_b, Δẋ_b, Δẏ_b]` (planning frame).
    pub fn update(
        &mut self,
        motion: &PlannedMotion,
        t0: f64,
        incl: [f64; 2],
        rate: [f64; 2],
        cog_state: [f64; 4],
    ) -> (CogModification, FootModification) {
        self.sequence += 1;
        let yaw = motion.origin.yaw_rad;
        let mut out =
            CogModification { sequence: self.sequence, time_s: t0, dt_s: self.params.dt_s, origin_yaw_rad: yaw, ..Default::default() };
        if motion.samples.is_empty() {
            self.last_mod = FootModification { valid: false, sequence: self.sequence, time_s: t0, ..Default::default() };
            return (out, self.last_mod);
        }
        // Applied modification into the step frame T.
        let (sn, cs) = if yaw.is_finite() { yaw.sin_cos() } else { (0.0, 1.0) };
        let to_t = |x: f64, y: f64| [cs * x + sn * y, -sn * x + cs * y];
        let cs4 = if cog_state.iter().all(|v| v.is_finite()) { cog_state } else { [0.0; 4] };
        let pos_t = to_t(cs4[0], cs4[1]);
        let vel_t = to_t(cs4[2], cs4[3]);
        let w = StepWindows::find(motion, t0);
        let enabled = [self.params.optimize_sagittal, self.params.optimize_lateral];
        let side = w.map(|w| Foot::from_index(w.swing_foot).side()).unwrap_or(1.0);
        let p_box = [
            (self.params.bounds_x_m[0], self.params.bounds_x_m[1]),
            if side > 0.0 {
                (-self.params.bounds_y_inward_m, self.params.bounds_y_outward_m)
            } else {
                (-self.params.bounds_y_outward_m, self.params.bounds_y_inward_m)
            },
        ];
        let mut phi_t1 = [0.0; 2];
        out.valid = true;
        for (k, pl) in self.planes.iter_mut().enumerate() {
            if !enabled[k] {
                continue;
            }
            let dt = self.params.dt_s;
            let n = pl.opt.steps();
            let foot = pl.model.params().sole();
            pl.input.fill_from(motion, pl.plane, t0, self.params.horizon_s, dt, foot);
            // Warm start (6.81): shift by Δt_mpc (the time since the last call), zero fill.
            match pl.last_t {
                Some(tl) if t0 >= tl => pl.opt.shift((((t0 - tl) / dt) + 0.5).floor() as usize),
                _ => pl.opt.u.iter_mut().for_each(|u| *u = 0.0),
            }
            pl.warm.copy_from_slice(&pl.opt.u);
            pl.last_t = Some(t0);
            let phi0 = pl.plane.model_angle(incl);
            let phid0 = pl.plane.model_angle(rate);
            let mut ok = phi0.is_finite() && phid0.is_finite() && pl.input.samples.len() > n;
            let mut cost = f64::INFINITY;
            let mut p = pl.p;
            if ok {
                let (x0, _) = init_reduced(&pl.model, &pl.input.samples[0], phi0, phid0);
                let z0 = ExtState::new(x0[0], x0[1], x0[2], x0[3], pos_t[k], vel_t[k]);
                let (lo, hi) = p_box[k];
                pl.opt.params.p_bounds_m = [lo, hi];
                let rep = pl.opt.solve_from(&pl.model, &pl.input, &z0, None);
                cost = pl.opt.costs.last().copied().unwrap_or(f64::INFINITY);
                out.iterations[k] = rep.iterations as u32;
                out.evaluations[k] = rep.evaluations as u32;
                p = rep.p_m.clamp(lo, hi);
                ok = cost.is_finite() && p.is_finite() && pl.opt.u.iter().all(|u| u.is_finite());
                if ok {
                    // Predicted inclination at t1 (stabilisation convention) from the
                    // optimised prediction, when t1 is inside the horizon.
                    if let Some(w) = w {
                        let i = (((w.t1_s - t0) / dt) + 0.5).floor();
                        if i >= 0.0 && (i as usize) < pl.opt.states.len() {
                            phi_t1[k] = -pl.opt.states[i as usize][1];
                        }
                    }
                }
            }
            if !ok {
                pl.opt.u.copy_from_slice(&pl.warm);
                out.fault = true;
                p = pl.p;
                cost = 0.0;
            }
            pl.p = p;
            out.cost[k] = cost;
            out.p_m[k] = p;
            for (o, u) in out.u[k].iter_mut().zip(pl.opt.u.iter()) {
                *o = *u;
            }
        }
        // Footstep modification from p (section 6.5.4).
        let fm = match w {
            Some(w) if self.params.footstep => {
                let mut m = FootModification {
                    valid: true,
                    sequence: self.sequence,
                    time_s: t0,
                    step_index: w.step_index,
                    swing_foot: Foot::from_index(w.swing_foot),
                    lift_off_s: w.lift_off_s,
                    touch_down_s: w.t1_s,
                    origin_yaw_rad: yaw,
                    dl_m: out.p_m,
                    cost: out.cost,
                    iterations: out.iterations,
                    evaluations: out.evaluations,
                    fault: out.fault,
                    ..Default::default()
                };
                m.predicted_inclination_t1_rad = if phi_t1.iter().all(|v| v.is_finite()) { phi_t1 } else { [0.0; 2] };
                if self.params.inclination_compensation {
                    m.compensate_inclination(motion, &w);
                }
                self.modified_steps.observe(w.step_index, m.dl_m, self.params.count_threshold_m);
                m
            }
            _ => FootModification { valid: false, sequence: self.sequence, time_s: t0, ..Default::default() },
        };
        self.last_mod = fm;
        (out, fm)
    }
}

/// Block: see the module doc.
pub struct CogOptimizerMpc {
    core: CogMpcCore,
    motion: In<PlannedMotion>,
    incl: In<Vector2<f64>>,
    rate: In<Vector2<f64>>,
    cog_state: In<Vector4<f64>>,
    o_cog: Out<CogModification>,
    o_mod: Out<FootModification>,
    o_evals: Out<u64>,
    o_count: Out<u64>,
    o_fault: Out<bool>,
    calls: u64,
    faults: u64,
    total_evals: u64,
    max_evals: u64,
    max_p: f64,
}

impl BlockKind for CogOptimizerMpc {
    const KIND: &'static str = "CogOptimizerMpc";
    const SOURCE: &'static str = include_str!("cog_mpc.rs");
    type Params = CogMpcParams;

    fn build(p: CogMpcParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(CogOptimizerMpc {
            core: CogMpcCore::new(p)?,
            motion: b.input("motion", "planned motion (pattern generator)"),
            incl: b.input_or("inclination_rad", Vector2::zeros(), "estimated inclination [φx, φy], rad (default upright)"),
            rate: b.input_or("inclination_rate_rad_per_s", Vector2::zeros(), "estimated inclination rate, rad/s (default 0)"),
            cog_state: b.input_or(
                "cog_state",
                Vector4::zeros(),
                "applied CoG modification [Δx_b, Δy_b, Δẋ_b, Δẏ_b] (CogTrajectoryModifier)",
            ),
            o_cog: b.output("cog", "CoG acceleration input u (first samples) and p, per direction"),
            o_mod: b.output("modification", "footstep modification ΔL = p for FootTrajectoryModifier"),
            o_evals: b.output("evaluations", "cost evaluations of this call (both planes)"),
            o_count: b.output("modifications", "running count of modified steps"),
            o_fault: b.output("fault", "a direction's solve failed (previous solution kept)"),
            calls: 0,
            faults: 0,
            total_evals: 0,
            max_evals: 0,
            max_p: 0.0,
        })
    }
}

impl Block for CogOptimizerMpc {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let t = cx.time_s();
        let incl = *cx.get(&self.incl);
        let rate = *cx.get(&self.rate);
        let c = *cx.get(&self.cog_state);
        let m = cx.get(&self.motion);
        let (cog, fm) = self.core.update(m, t, [incl.x, incl.y], [rate.x, rate.y], [c[0], c[1], c[2], c[3]]);
        let evals = u64::from(cog.evaluations[0]) + u64::from(cog.evaluations[1]);
        if cog.valid {
            self.calls += 1;
            self.total_evals += evals;
            self.max_evals = self.max_evals.max(evals);
            self.max_p = self.max_p.max(cog.p_m[0].hypot(cog.p_m[1]));
        }
        self.faults += u64::from(cog.fault);
        cx.set(&self.o_cog, cog);
        cx.set(&self.o_mod, fm);
        cx.set(&self.o_evals, evals);
        cx.set(&self.o_count, self.core.modifications());
        cx.set(&self.o_fault, cog.fault);
        Ok(())
    }

    fn summary(&self) -> Option<String> {
        let avg = if self.calls > 0 { self.total_evals as f64 / self.calls as f64 } else { 0.0 };
        Some(format!(
            "{} solves ({:?} p), cost evaluations per solve (both planes): avg {avg:.1}, max {}; max |p| {:.3} m; {} faults; {} modified steps",
            self.calls,
            self.core.params.cog.parameter,
            self.max_evals,
            self.max_p,
            self.faults,
            self.core.modifications()
        ))
    }

    fn reset(&mut self) {
        if let Ok(c) = CogMpcCore::new(self.core.params.clone()) {
            self.core = c;
        }
        self.calls = 0;
        self.faults = 0;
        self.total_evals = 0;
        self.max_evals = 0;
        self.max_p = 0.0;
    }
}
