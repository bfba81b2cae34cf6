//! FootstepOptimizer: Problem A in both planes, decoupled (thesis 6.4.1, Fig. 6.9), plus the
//! predictive inclination compensation (6.4.3), at the trajectory-adaptation rate (50 Hz).
//!
//! Per call: the windows of the current step (`StepWindows::find`: touch-down `t1` of the
//! current swing, end `t2` of the next step); for the sagittal and the lateral plane the
//! initial integration to `t1` and the Newton solve of `J_A` over `ΔL` ([`PlanarFootstep`]),
//! bounded to the box `P`; then `Δc_φ` and the geometric part of `Δz_sw` (6.27)–(6.31) from
//! the predicted `φ(t1)` of both planes and the ideal step `L_id` (the swing foot's landing
//! point relative to the stance foot in `T`). The result is a [`FootModification`] for the
//! 1 kHz `FootTrajectoryModifier`. A plane whose solve fails (non-finite cost, no decrease
//! with a cost above the guess) keeps the previous value of the same step and raises `fault`.
//!
//! Ports: inputs `motion` (`gaitflow::PlannedMotion`, required), `inclination_rad`,
//! `inclination_rate_rad_per_s` (`Vector2` `[φx, φy]`, stabilisation convention; from an
//! estimator or the IMU; default upright). Outputs `modification`
//! (`gaitflow::FootModification`), `fall` (bool: the prediction with the optimised footstep
//! still exceeds the fall inclination before `t2`), `evaluations` (u64: cost evaluations of
//! this call, both planes), `modifications` (u64: running count of steps whose `|ΔL|` exceeded
//! `count_threshold_m`, for `WalkingMonitor.footstep_modifications`), `fault` (bool).
//!
//! Params: `sagittal`, `lateral` (`ProblemAParams`, Table 6.1 defaults for both),
//! `optimize_sagittal`, `optimize_lateral` (true), `bounds_x_m` (`[-0.2, 0.3]`: back/forward
//! relative to the ideal foothold), `bounds_y_outward_m` (0.2), `bounds_y_inward_m` (0.05:
//! towards the stance foot; the feet must not collide) — a box standing in for the set `P` of
//! 6.6 (estimates), `inclination_compensation` (true), `count_threshold_m` (0.01).
//!
//! - `mode`: `Decoupled` (default; the two planar problems of 6.4.1), `Coupled` (both
//!   components in one problem on the spatial model, Newton with the Hessian (6.24), thesis
//!   6.4.2, [`super::coupled`]) or `CoupledBfgs` (the same with BFGS updates after the first
//!   iteration). Params of the coupled problem: `coupled` ([`CoupledParams`], Table 6.2). In
//!   the coupled modes `iterations`, `evaluations`, `cost0`, `cost` of the modification carry
//!   the coupled solve in the sagittal slot (`[n, 0]`), and `predicted_inclination_t1_rad` is
//!   the spatial model's `φ(t1)`.
//! - The prediction model of the planar problems is `sagittal.model` / `lateral.model`
//!   (`Reduced`, `Lipm`, `PdLipm`; graphs/ablation/lipm_predictor.ron).
//! - `obstacles` (optional, the params of `SafeFootholds` — `obstacles`, `scene`,
//!   `grid_step_m` — so that one graph gives both blocks the same scene): per step the scene
//!   and the safe regions of the step's swing foot (the same construction as `SafeFootholds`:
//!   stance foot and ideal foothold `L_id` at the touch-down `t1`, planning frame). In the
//!   coupled modes the penalty `h(ΔL) = β |L_m − L_p|²` of (6.92) is added to the cost (6.91)
//!   (`penalty_beta`, default 1000 1/m², "higher than all other weighting matrix entries");
//!   in every mode the result is then validated and, if invalid, projected onto the closest
//!   valid foothold (6.6.3; the only obstacle handling of the decoupled mode, "restrict
//!   optimization result").
//!
//! ## Step timing
//!
//! Thesis 8.2 ("Adapt step time"): with `step_timing: true` the remaining duration of the
//! current step is a variable too. The touch-down `t1' = t1 − τ`, `τ ∈ [0, τ_max]`
//! (`timing.max_advance_s`, 0.15 s), is searched on a grid `τ_j = j τ_max / n`, `j = 1..n`
//! (`timing.candidates`, 3; rounded to the 3 ms integration grid), with the Newton solve of
//! `ΔL` (6.11)–(6.15) for each `τ_j` (both planes, decoupled):
//!
//! - **Prediction** for `τ_j` ([`MotionGrid::land_early`]): the ideal plan is integrated from
//!   `t0` to `t1'` (step 1 of `footstep`, (6.3) with `t_a = t1'`); from `t1'` on the swing
//!   foot stands on `L_id + ΔL` (on the ground, at rest, in contact); every other part of the
//!   plan — the stance foot's ZMP and force until `t1`, the next lift-off and `t2` — stays as
//!   planned. That is what the global control does after an early contact: the state machine
//!   starts the DS at once and lengthens it by `t1 − t1'` (`early_by_s`), and the pattern
//!   generator keeps the ZMP on the old stance foot until `t1` and then moves on as planned,
//!   from the feet where they are (checked in `WalkingStateMachine` and
//!   `IdealPatternGenerator::timeline`). What the prediction does not carry: the pattern
//!   generator's new CoG plan from the state at `t1'` (it replans the CoG; the prediction keeps
//!   the ideal one).
//! - **Cost**: the shooting cost (6.1) starts at `t1`; to compare different `t1'` the total is
//!   the integral from `t0`: `J(ΔL, τ) = ∫_{t0}^{t1'} ½ zᵀQz dt + J_A(ΔL; t1') + ½ S_τ τ²`
//!   summed over the planes (the first term is the initial integration's, `SetupReport::
//!   head_cost`; it does not depend on `ΔL`, so for a fixed `τ` the minimiser over `ΔL` is that
//!   of (6.1)). `S_τ` (`timing.s_tau`, 0.5 1/s²) makes an advance cost: it is taken only
//!   when the prediction gains more than `½ S_τ τ²` (0.0025 for 0.1 s; an undisturbed step
//!   costs ≈ 0.0002). The lowest total wins; `τ = 0` is the ordinary solve.
//! - **Bounds**: (a) the state machine counts a contact as a touch-down only after
//!   `early_contact_min_ss_fraction` of the SS (`timing.min_ss_fraction`, 0.5, must match the
//!   state machine's) plus `timing.arm_margin_s` (0.01 s); (b) the modifier acts one 50 Hz
//!   period later (`timing.latency_s`, 0.02 s), so `t1'` must lie after `t0 + 0.02 s`; (c) the
//!   swing leg's speed: the foot must go from where the plan has it then to `L_id + ΔL` on the
//!   ground by `t1'`; the modifier adds a rest-to-rest quintic blend (peak speed `1.875 d/T`) to
//!   the plan's own swing, so `1.875 d / (t1' − t0 − 0.02) + max |v_plan| ≤ v_max`.
//!   `v_max` (`timing.foot_speed_max_m_per_s`, 3.4 m/s) is from the joint speed limits of
//!   graphs/robots/lola.urdf: the slowest leg joints (hip rotation and adduction) reach
//!   8.16 rad/s; with the shortest lever a foot translation needs, the shank (knee to ankle,
//!   0.42 m), 8.16 · 0.42 ≈ 3.4 m/s of foot speed need no joint beyond its limit (an estimate
//!   on the safe side: at the hip the lever is ≈ 1 m; the simulator does not enforce joint
//!   speed limits, so this bound is the only one). An advance already being executed is
//!   not re-checked against (c) (the foot is closer than the plan says).
//! - **Commitment**: once an advance is taken for a step it only grows (the costs of
//!   neighbouring advances are close and the choice chattered in closed loop); when the
//!   committed `t1'` is too near to be re-planned it stays announced.
//!
//! Output: `touch_down_advance_s` = `τ` of the winner, its `ΔL`, costs, fall flag and
//! `φ(t1')` (as `predicted_inclination_t1_rad`); `evaluations` include the candidates'.
//! Needs `mode: Decoupled`, the reduced model in both planes and one integrator step (a
//! located error otherwise). Cost: `1 + n` Problem A solves per call.

use super::FootModification;
use super::ModifiedStepCounter;
use super::coupled::{CoupledParams, SpatialFootstep, to_local, to_planning};
use super::footstep::{MotionGrid, PlanarFootstep, PredictorModel, ProblemAParams, StepWindows};
use super::newton::SolveStatus;
use crate::obstacles::{
    SafeFootholdsParams, SafeRegions, Scene, SwingSide, closest_valid, closest_valid_exact, find_convex_regions, penalty,
};
use crate::prediction::input::{Plane, PredictionInput};
use crate::signals::{Foot, PlannedMotion};
use gaitflow_framework::prelude::*;
use nalgebra::Vector2;

/// Parameters (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimizerParams {
    pub sagittal: ProblemAParams,
    pub lateral: ProblemAParams,
    pub optimize_sagittal: bool,
    pub optimize_lateral: bool,
    /// `[min, max]` of `ΔL_x`, m.
    pub bounds_x_m: [f64; 2],
    /// Largest `ΔL_y` away from / towards the stance foot, m.
    pub bounds_y_outward_m: f64,
    pub bounds_y_inward_m: f64,
    pub inclination_compensation: bool,
    /// `|ΔL|` beyond which a step counts as modified (output `modifications`), m.
    pub count_threshold_m: f64,
    /// Decoupled planar problems or the coupled spatial one (module doc).
    pub mode: ProblemAMode,
    /// The coupled problem (Table 6.2).
    pub coupled: CoupledParams,
    /// Obstacles as `SafeFootholds` takes them (module doc); `None`: no obstacles.
    pub obstacles: Option<SafeFootholdsParams>,
    /// Penalty weight `β` of (6.92), 1/m².
    pub penalty_beta: f64,
    /// Step-timing adaptation (module doc, "Step timing"): the touch-down time is a variable
    /// of Problem A too. Off by default (docs/robustness.md, "Step timing", has the numbers).
    pub step_timing: bool,
    /// Its settings.
    pub timing: StepTimingParams,
}

/// Settings of the step-timing adaptation (module doc, "Step timing").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StepTimingParams {
    /// Largest advance `τ_max` of the touch-down, s.
    pub max_advance_s: f64,
    /// Advances tried besides 0: `τ_j = j τ_max / candidates` (rounded to the grid), j = 1..
    pub candidates: usize,
    /// Weight `S_τ` of `½ S_τ τ²`, 1/s².
    pub s_tau: f64,
    /// Swing-foot speed the leg can reach, m/s (from the joint speed limits, module doc).
    pub foot_speed_max_m_per_s: f64,
    /// The state machine's `early_contact_min_ss_fraction`: no touch-down before this part of
    /// the SS has passed (an earlier contact would not start the DS).
    pub min_ss_fraction: f64,
    /// Margin after that instant, s (the contact must be sensed once it is armed).
    pub arm_margin_s: f64,
    /// Time from the solve until the modifier starts to act on it, s (one 50 Hz period of
    /// logical execution time).
    pub latency_s: f64,
}

impl Default for StepTimingParams {
    fn default() -> Self {
        StepTimingParams {
            max_advance_s: 0.15,
            candidates: 3,
            s_tau: 0.5,
            foot_speed_max_m_per_s: 3.4,
            min_ss_fraction: 0.5,
            arm_margin_s: 0.01,
            latency_s: 0.02,
        }
    }
}

impl StepTimingParams {
    pub fn validate(&self) -> Result<(), String> {
        for (n, v) in [
            ("timing.max_advance_s", self.max_advance_s),
            ("timing.s_tau", self.s_tau),
            ("timing.arm_margin_s", self.arm_margin_s),
            ("timing.latency_s", self.latency_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{n}: expected a finite value >= 0, found {v}"));
            }
        }
        if !(self.foot_speed_max_m_per_s.is_finite() && self.foot_speed_max_m_per_s > 0.0) {
            return Err(format!("timing.foot_speed_max_m_per_s: expected > 0, found {}", self.foot_speed_max_m_per_s));
        }
        if !(0.0..=1.0).contains(&self.min_ss_fraction) {
            return Err(format!("timing.min_ss_fraction: expected a value in [0, 1], found {}", self.min_ss_fraction));
        }
        if !(1..=8).contains(&self.candidates) {
            return Err(format!("timing.candidates: expected 1..=8, found {}", self.candidates));
        }
        Ok(())
    }
}

/// Peak speed of a rest-to-rest quintic over distance `d` in time `T` is `1.875 d / T`.
const QUINTIC_PEAK: f64 = 1.875;

/// How Problem A is solved (module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ProblemAMode {
    /// Two planar problems, reduced model (6.4.1).
    #[default]
    Decoupled,
    /// One 2-D problem on the spatial model, Newton (6.4.2).
    Coupled,
    /// One 2-D problem on the spatial model, BFGS after the first iteration (6.4.2).
    CoupledBfgs,
}

impl Default for OptimizerParams {
    fn default() -> Self {
        OptimizerParams {
            sagittal: ProblemAParams::default(),
            lateral: ProblemAParams::default(),
            optimize_sagittal: true,
            optimize_lateral: true,
            bounds_x_m: [-0.2, 0.3],
            bounds_y_outward_m: 0.2,
            bounds_y_inward_m: 0.05,
            inclination_compensation: true,
            count_threshold_m: 0.01,
            mode: ProblemAMode::Decoupled,
            coupled: CoupledParams::default(),
            obstacles: None,
            penalty_beta: 1000.0,
            step_timing: false,
            timing: StepTimingParams::default(),
        }
    }
}

/// Problem A in both planes (plain Rust; the block below feeds it).
pub struct FootstepOptimizerCore {
    pub params: OptimizerParams,
    planes: [PlanarFootstep; 2],
    last: FootModification,
    sequence: u64,
    modified_steps: ModifiedStepCounter,
    grid: MotionGrid,
    grid_key: Option<(u64, u64, usize)>,
    spatial: SpatialFootstep,
    /// Scene of the current step (obstacles given): built for `(motion key, step index)`.
    step_scene: Option<StepScene>,
    scene_key: Option<((u64, u64, usize), u64)>,
    regions: SafeRegions,
    projections: u64,
    /// Step timing: per advance candidate the grid with the swing foot landed early and the
    /// two plane solvers on it (their horizons are cached per step), and the key the grids
    /// were built for.
    timing_grids: Vec<MotionGrid>,
    timing_planes: Vec<[PlanarFootstep; 2]>,
    timing_key: Option<((u64, u64, usize), u64, usize)>,
}

/// The result of a step-timing candidate.
#[derive(Clone, Copy, Debug, Default)]
struct TimingChoice {
    tau_s: f64,
    dl_m: [f64; 2],
    cost0: [f64; 2],
    cost: [f64; 2],
    phi_t1: [f64; 2],
    fall: bool,
}

/// The invalid area of the step being modified (module doc, `obstacles`).
#[derive(Clone, Copy, Debug)]
pub struct StepScene {
    pub scene: Scene,
    /// Ideal foothold `L_id`, planning frame, m.
    pub ideal: nalgebra::Vector2<f64>,
    /// Heading of `T` in the planning frame, rad.
    pub yaw_rad: f64,
}

impl FootstepOptimizerCore {
    pub fn new(params: OptimizerParams) -> Result<Self, String> {
        let b = params.bounds_x_m;
        if !(b[0].is_finite() && b[1].is_finite() && b[0] <= 0.0 && b[1] >= 0.0) {
            return Err(format!("bounds_x_m: expected finite [min <= 0, max >= 0], found {b:?}"));
        }
        for (n, v) in [("bounds_y_outward_m", params.bounds_y_outward_m), ("bounds_y_inward_m", params.bounds_y_inward_m)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{n}: expected finite >= 0, found {v}"));
            }
        }
        let planes = [
            PlanarFootstep::new(Plane::Sagittal, params.sagittal.clone()).map_err(|e| format!("sagittal: {e}"))?,
            PlanarFootstep::new(Plane::Lateral, params.lateral.clone()).map_err(|e| format!("lateral: {e}"))?,
        ];
        let grid = MotionGrid::with_capacity(PredictionInput::grid_len(2.5, params.sagittal.integrator_dt_s));
        if !(params.penalty_beta.is_finite() && params.penalty_beta >= 0.0) {
            return Err(format!("penalty_beta: expected finite >= 0, found {}", params.penalty_beta));
        }
        if let Some(o) = &params.obstacles {
            if !(o.grid_step_m.is_finite() && o.grid_step_m >= 0.005) {
                return Err(format!("obstacles.grid_step_m: expected finite >= 0.005 m, found {}", o.grid_step_m));
            }
            for (i, s) in o.obstacles.iter().enumerate() {
                s.validate().map_err(|e| format!("obstacles.obstacles[{i}]: {e}"))?;
            }
            Scene::build(&o.scene, nalgebra::Vector2::zeros(), 0.0, SwingSide::Left, 0.0, &[])
                .map_err(|e| format!("obstacles.scene: {e}"))?;
        }
        if params.mode != ProblemAMode::Decoupled && (params.coupled.integrator_dt_s - params.sagittal.integrator_dt_s).abs() > 1e-12 {
            return Err(format!(
                "coupled.integrator_dt_s: expected the grid step of sagittal.integrator_dt_s ({} s; the motion grid is shared), found {}",
                params.sagittal.integrator_dt_s, params.coupled.integrator_dt_s
            ));
        }
        let spatial = SpatialFootstep::new(params.coupled.clone())?;
        let (mut timing_grids, mut timing_planes) = (Vec::new(), Vec::new());
        if params.step_timing {
            params.timing.validate()?;
            if params.mode != ProblemAMode::Decoupled {
                return Err(format!("step_timing: needs mode Decoupled, found {:?}", params.mode));
            }
            if params.sagittal.model != PredictorModel::Reduced || params.lateral.model != PredictorModel::Reduced {
                return Err("step_timing: needs the reduced model in both planes (sagittal.model, lateral.model = Reduced)".into());
            }
            if (params.lateral.integrator_dt_s - params.sagittal.integrator_dt_s).abs() > 1e-12 {
                return Err("step_timing: needs the same integrator_dt_s in both planes (one motion grid)".into());
            }
            for _ in 0..params.timing.candidates {
                timing_grids.push(MotionGrid::with_capacity(grid.samples().len()));
                timing_planes.push([
                    PlanarFootstep::new(Plane::Sagittal, params.sagittal.clone()).map_err(|e| format!("sagittal: {e}"))?,
                    PlanarFootstep::new(Plane::Lateral, params.lateral.clone()).map_err(|e| format!("lateral: {e}"))?,
                ]);
            }
        }
        Ok(FootstepOptimizerCore {
            timing_grids,
            timing_planes,
            timing_key: None,
            spatial,
            step_scene: None,
            scene_key: None,
            regions: SafeRegions::default(),
            projections: 0,
            params,
            planes,
            last: FootModification::default(),
            sequence: 0,
            modified_steps: ModifiedStepCounter::default(),
            grid,
            grid_key: None,
        })
    }

    /// Running count of modified steps.
    pub fn modifications(&self) -> u64 {
        self.modified_steps.count()
    }

    /// The plane solver (for studies and tests).
    pub fn plane(&mut self, plane: Plane) -> &mut PlanarFootstep {
        &mut self.planes[plane.horizontal_index()]
    }

    /// The coupled solver (for studies and tests).
    pub fn spatial(&mut self) -> &mut SpatialFootstep {
        &mut self.spatial
    }

    /// The scene of the last call's step (`None` without obstacles).
    pub fn step_scene(&self) -> Option<(&StepScene, &SafeRegions)> {
        self.step_scene.as_ref().map(|s| (s, &self.regions))
    }

    /// Calls whose result had to be projected onto the valid area.
    pub fn projections(&self) -> u64 {
        self.projections
    }

    /// Builds the scene of the step (module doc) once per motion and step.
    fn update_scene(&mut self, motion: &PlannedMotion, w: &StepWindows, key: (u64, u64, usize)) {
        let Some(o) = &self.params.obstacles else {
            self.step_scene = None;
            return;
        };
        if self.scene_key == Some((key, w.step_index)) {
            return;
        }
        self.scene_key = Some((key, w.step_index));
        let (s, _) = motion.sample_at(w.t1_s);
        let sw = w.swing_foot.min(1);
        let side = if Foot::from_index(sw) == Foot::Left { SwingSide::Left } else { SwingSide::Right };
        let ideal = s.feet[sw].p.xy();
        self.step_scene =
            Scene::build(&o.scene, s.feet[1 - sw].p.xy(), s.feet_yaw[1 - sw].p, side, s.feet_yaw[sw].p, &o.obstacles).ok().map(|scene| {
                find_convex_regions(&scene, &ideal, o.grid_step_m, &mut self.regions);
                StepScene { scene, ideal, yaw_rad: motion.origin.yaw_rad }
            });
    }

    /// Step timing (module doc): Problem A on the grids with the swing foot landed `τ_j`
    /// early; the candidate whose whole-horizon cost plus `½ S_τ τ²` is lowest and below
    /// `base` (the planned timing's) and that the foot can reach in time. Also returns the cost
    /// evaluations spent, `[sagittal, lateral]`.
    #[allow(clippy::too_many_arguments)]
    fn step_timing(
        &mut self,
        w: &StepWindows,
        key: (u64, u64, usize),
        k0: usize,
        n1: usize,
        n2: usize,
        incl: [f64; 2],
        rate: [f64; 2],
        bounds: [(f64, f64); 2],
        enabled: [bool; 2],
        base: f64,
        committed_s: f64,
    ) -> (Option<TimingChoice>, [u32; 2]) {
        let tp = self.params.timing.clone();
        let dt = self.params.sagittal.integrator_dt_s;
        let sw = w.swing_foot.min(1);
        let mut evals = [0u32; 2];
        if n1 >= self.grid.len() || n2 >= self.grid.len() {
            return (None, evals);
        }
        let per = ((tp.max_advance_s / tp.candidates as f64 / dt).round() as usize).max(1);
        let tkey = (key, w.step_index, n1);
        let rebuild = self.timing_key != Some(tkey);
        // Earliest touch-down the state machine accepts, and the first instant the modifier acts.
        let t_armed = w.lift_off_s + tp.min_ss_fraction * (w.t1_s - w.lift_off_s).max(0.0) + tp.arm_margin_s;
        let t0 = self.grid.time(k0);
        let t_act = t0 + tp.latency_s;
        let k_act = (((t_act - self.grid.time(0)) / dt).round().max(0.0) as usize).min(n1);
        let landed = self.grid.samples()[n1].feet[sw].p;
        let now = self.grid.samples()[k_act].feet[sw].p;
        // An advance once taken for a step only grows: the foot is already on its way down, and
        // a retreat to a later touch-down would chatter between the candidates (the costs of
        // neighbouring advances are close).
        let mut best: Option<TimingChoice> = None;
        let mut best_total = if committed_s > 0.0 { f64::INFINITY } else { base };
        for j in 0..tp.candidates {
            let m = (j + 1) * per;
            let Some(n1p) = n1.checked_sub(m) else { break };
            let t1p = self.grid.time(n1p);
            let tau = w.t1_s - t1p;
            if rebuild {
                // Every candidate's grid, also one not feasible now (the key holds for the step).
                self.timing_grids[j].land_early(&self.grid, n1p, n1, sw);
            }
            if !(tau > 0.0 && tau <= tp.max_advance_s + 0.5 * dt) || t1p < t_armed || n1p <= k_act || tau < committed_s - 0.5 * dt {
                continue;
            }
            let wj = StepWindows { t1_s: t1p, ..*w };
            let mut c = TimingChoice { tau_s: tau, ..Default::default() };
            let mut total = 0.5 * tp.s_tau * tau * tau;
            let mut ok = true;
            for (k, pl) in self.timing_planes[j].iter_mut().enumerate() {
                let plane = pl.plane();
                let Ok(rep) = pl.setup_on_grid(&self.timing_grids[j], k0, n1p, n2, &wj, plane.model_angle(incl), plane.model_angle(rate))
                else {
                    ok = false;
                    break;
                };
                c.phi_t1[k] = -rep.z1[1];
                if enabled[k] {
                    let sol = pl.solve(bounds[k].0, bounds[k].1, None);
                    evals[k] += sol.evaluations;
                    if !(sol.cost.is_finite() && sol.p[0].is_finite() && sol.status != SolveStatus::NonFinite) {
                        ok = false;
                        break;
                    }
                    c.dl_m[k] = sol.p[0];
                    c.cost0[k] = sol.cost0;
                    c.cost[k] = sol.cost;
                    c.fall |= pl.last_fell() || rep.fell_before_t1;
                    total += rep.head_cost + sol.cost;
                } else {
                    evals[k] += 1;
                    total += rep.head_cost + pl.cost(0.0);
                }
            }
            if !ok || !total.is_finite() {
                continue;
            }
            // Reach: the foot goes from where the plan has it when the modifier acts to the
            // modified foothold on the ground by t1' — a rest-to-rest quintic on top of the
            // plan's own swing speed must stay within the leg's foot speed (module doc). An
            // advance already being executed (the last call's) is not re-checked: the foot is
            // then closer than the plan says.
            let target = landed + nalgebra::Vector3::new(c.dl_m[0], c.dl_m[1], 0.0);
            let d = (target - now).norm();
            let v_plan = self.grid.samples()[k_act..=n1p].iter().map(|s| s.feet[sw].v.norm()).fold(0.0, f64::max);
            let reach = QUINTIC_PEAK * d / (t1p - t_act) + v_plan <= tp.foot_speed_max_m_per_s;
            let is_committed = (tau - committed_s).abs() < 0.5 * dt;
            if !(reach || is_committed) {
                continue;
            }
            if total < best_total {
                best_total = total;
                best = Some(c);
            }
        }
        if rebuild {
            self.timing_key = Some(tkey);
        }
        if best.is_none() && committed_s > 0.0 {
            // The committed touch-down is too close to re-plan: keep it announced (the modifier
            // then leaves the landed foot where it is).
            best = Some(TimingChoice {
                tau_s: committed_s,
                dl_m: self.last.dl_m,
                cost0: self.last.cost0,
                cost: self.last.cost,
                phi_t1: self.last.predicted_inclination_t1_rad,
                fall: self.last.fall_predicted,
            });
        }
        (best, evals)
    }

    /// One adaptation call at `t0` with the estimated inclination and rate `[φx, φy]`.
    pub fn update(&mut self, motion: &PlannedMotion, t0: f64, incl: [f64; 2], rate: [f64; 2]) -> FootModification {
        let Some(w) = (if motion.samples.is_empty() { None } else { StepWindows::find(motion, t0) }) else {
            self.last = FootModification { valid: false, sequence: self.sequence, time_s: t0, ..Default::default() };
            return self.last;
        };
        self.sequence += 1;
        let same_step = self.last.valid && self.last.step_index == w.step_index;
        let mut out = FootModification {
            valid: true,
            sequence: self.sequence,
            time_s: t0,
            step_index: w.step_index,
            swing_foot: Foot::from_index(w.swing_foot),
            lift_off_s: w.lift_off_s,
            touch_down_s: w.t1_s,
            origin_yaw_rad: motion.origin.yaw_rad,
            ..Default::default()
        };
        let side = Foot::from_index(w.swing_foot).side();
        let bounds = [
            (self.params.bounds_x_m[0], self.params.bounds_x_m[1]),
            if side > 0.0 {
                (-self.params.bounds_y_inward_m, self.params.bounds_y_outward_m)
            } else {
                (-self.params.bounds_y_outward_m, self.params.bounds_y_inward_m)
            },
        ];
        let enabled = [self.params.optimize_sagittal, self.params.optimize_lateral];
        let mut phi_t1 = [0.0; 2];
        // Sample the motion once for both planes (same grid step) or per plane.
        let dt = self.params.sagittal.integrator_dt_s;
        let shared = (self.params.lateral.integrator_dt_s - dt).abs() < 1e-12;
        // The grid is anchored at the motion's start and sampled once per planned motion (a
        // step); a call starts at the grid point nearest to t0 (at most dt/2 = 1.5 ms off).
        let key = (motion.t0_s.to_bits(), motion.step_index, motion.samples.len());
        if shared && self.grid_key != Some(key) {
            let n = ((((motion.end_s() - motion.t0_s) / dt) + 1e-9).floor().max(0.0)) as usize + 1;
            self.grid.sample(motion, motion.t0_s, n, dt);
            self.grid_key = Some(key);
        }
        let idx = |t: f64| (t - motion.t0_s) / dt;
        let k0 = idx(t0).round().max(0.0) as usize;
        let n1 = (idx(w.t1_s) - 1e-9).ceil().max(0.0) as usize;
        let n2 = ((idx(w.t2_s) + 1e-9).floor().max(0.0) as usize).min(self.grid.len().saturating_sub(1));
        let coupled = self.params.mode != ProblemAMode::Decoupled;
        self.update_scene(motion, &w, key);
        // Step timing: the whole-horizon cost of the planned timing per plane (None: a plane
        // failed, the timing stays as planned).
        let mut base_total: Option<f64> = Some(0.0);
        for (k, pl) in self.planes.iter_mut().enumerate() {
            if coupled && shared {
                break;
            }
            let plane = pl.plane();
            let phi0 = plane.model_angle(incl);
            let phid0 = plane.model_angle(rate);
            let setup =
                if shared { pl.setup_on_grid(&self.grid, k0, n1, n2, &w, phi0, phid0) } else { pl.setup(motion, &w, t0, phi0, phid0) };
            match setup {
                Ok(rep) => {
                    phi_t1[k] = -rep.z1[1];
                    if !enabled[k] {
                        if self.params.step_timing {
                            base_total = base_total.map(|b| b + rep.head_cost + pl.cost(0.0));
                        }
                        continue;
                    }
                    let sol = pl.solve(bounds[k].0, bounds[k].1, None);
                    out.iterations[k] = sol.iterations;
                    out.evaluations[k] = sol.evaluations;
                    let ok = sol.cost.is_finite() && sol.p[0].is_finite() && sol.status != SolveStatus::NonFinite;
                    if ok {
                        out.dl_m[k] = sol.p[0];
                        out.cost0[k] = sol.cost0;
                        out.cost[k] = sol.cost;
                        out.fall_predicted |= pl.last_fell() || rep.fell_before_t1;
                        base_total = base_total.map(|b| b + rep.head_cost + sol.cost);
                    } else {
                        out.fault = true;
                        out.dl_m[k] = if same_step { self.last.dl_m[k] } else { 0.0 };
                        out.cost0[k] = 0.0;
                        out.cost[k] = 0.0;
                        base_total = None;
                    }
                }
                Err(_) => {
                    out.fault = true;
                    out.dl_m[k] = if same_step { self.last.dl_m[k] } else { 0.0 };
                    base_total = None;
                }
            }
        }
        if self.params.step_timing
            && shared
            && !coupled
            && let Some(base) = base_total.filter(|b| b.is_finite())
        {
            let committed = if same_step { self.last.touch_down_advance_s } else { 0.0 };
            let (choice, evals) = self.step_timing(&w, key, k0, n1, n2, incl, rate, bounds, enabled, base, committed);
            if let Some(c) = choice {
                out.dl_m = c.dl_m;
                out.cost0 = c.cost0;
                out.cost = c.cost;
                out.fall_predicted = c.fall;
                out.touch_down_advance_s = c.tau_s;
                phi_t1 = c.phi_t1;
            }
            out.evaluations[0] += evals[0];
            out.evaluations[1] += evals[1];
        }
        if coupled && !shared {
            // The coupled problem needs the shared grid (validated in `new` for the coupled
            // step; the lateral step may differ): report, keep the previous value.
            out.fault = true;
            out.dl_m = if same_step { self.last.dl_m } else { [0.0; 2] };
        } else if coupled {
            let sp = &mut self.spatial;
            match sp.setup_on_grid(&self.grid, k0, n1, n2, &w, incl, rate) {
                Ok(rep) => {
                    phi_t1 = [-rep.z1.q[0], rep.z1.q[1]];
                    // Disabled directions are fixed at 0 by a zero-width box.
                    let lo = [if enabled[0] { bounds[0].0 } else { 0.0 }, if enabled[1] { bounds[1].0 } else { 0.0 }];
                    let hi = [if enabled[0] { bounds[0].1 } else { 0.0 }, if enabled[1] { bounds[1].1 } else { 0.0 }];
                    let bfgs = self.params.mode == ProblemAMode::CoupledBfgs;
                    let beta = self.params.penalty_beta;
                    let (geo, regions) = (self.step_scene, &self.regions);
                    let h = |p: &[f64; 2]| match &geo {
                        Some(g) if beta > 0.0 => {
                            let lm = g.ideal + to_planning(g.yaw_rad, &nalgebra::Vector2::new(p[0], p[1]));
                            penalty(&g.scene, regions, &lm, beta)
                        }
                        _ => 0.0,
                    };
                    let sol = sp.solve(lo, hi, bfgs, h, None);
                    out.iterations = [sol.iterations, 0];
                    out.evaluations = [sol.evaluations, 0];
                    if sol.cost.is_finite() && sol.p.iter().all(|v| v.is_finite()) && sol.status != SolveStatus::NonFinite {
                        out.dl_m = sol.p;
                        out.cost0 = [sol.cost0, 0.0];
                        out.cost = [sol.cost, 0.0];
                        out.fall_predicted |= sp.last_fell() || rep.fell_before_t1;
                    } else {
                        out.fault = true;
                        out.dl_m = if same_step { self.last.dl_m } else { [0.0; 2] };
                    }
                }
                Err(_) => {
                    out.fault = true;
                    out.dl_m = if same_step { self.last.dl_m } else { [0.0; 2] };
                }
            }
        }
        // Validation against the obstacles (6.6.3): an invalid foothold is projected onto the
        // closest valid one.
        if let Some(g) = &self.step_scene {
            let lm = g.ideal + to_planning(g.yaw_rad, &nalgebra::Vector2::new(out.dl_m[0], out.dl_m[1]));
            if !g.scene.is_valid(&lm) {
                if let Some(v) = closest_valid(&g.scene, &self.regions, &lm).or_else(|| closest_valid_exact(&g.scene, &lm)) {
                    let d = to_local(g.yaw_rad, &(v - g.ideal));
                    if d.iter().all(|x| x.is_finite()) {
                        out.dl_m = [d.x, d.y];
                        self.projections += 1;
                    }
                } else {
                    out.fault = true;
                }
            }
        }
        out.predicted_inclination_t1_rad = if phi_t1.iter().all(|v| v.is_finite()) { phi_t1 } else { [0.0; 2] };
        if self.params.inclination_compensation {
            out.compensate_inclination(motion, &w);
        }
        self.modified_steps.observe(w.step_index, out.dl_m, self.params.count_threshold_m);
        self.last = out;
        out
    }
}

/// Block: see the module doc.
pub struct FootstepOptimizer {
    core: FootstepOptimizerCore,
    motion: In<PlannedMotion>,
    incl: In<Vector2<f64>>,
    rate: In<Vector2<f64>>,
    o_mod: Out<FootModification>,
    o_fall: Out<bool>,
    o_evals: Out<u64>,
    o_count: Out<u64>,
    o_fault: Out<bool>,
    total_evals: u64,
    calls: u64,
    max_evals: u64,
}

impl BlockKind for FootstepOptimizer {
    const KIND: &'static str = "FootstepOptimizer";
    const SOURCE: &'static str = include_str!("optimizer.rs");
    type Params = OptimizerParams;

    fn build(p: OptimizerParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(FootstepOptimizer {
            core: FootstepOptimizerCore::new(p)?,
            motion: b.input("motion", "planned motion (pattern generator)"),
            incl: b.input_or("inclination_rad", Vector2::zeros(), "estimated inclination [φx, φy], rad (default upright)"),
            rate: b.input_or("inclination_rate_rad_per_s", Vector2::zeros(), "estimated inclination rate, rad/s (default 0)"),
            o_mod: b.output("modification", "footstep modification Γ and diagnostics"),
            o_fall: b.output("fall", "the optimised prediction still falls before the end of the next step"),
            o_evals: b.output("evaluations", "cost evaluations of this call (both planes)"),
            o_count: b.output("modifications", "running count of modified steps"),
            o_fault: b.output("fault", "a plane's solve failed (previous value kept)"),
            total_evals: 0,
            calls: 0,
            max_evals: 0,
        })
    }
}

impl Block for FootstepOptimizer {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let t = cx.time_s();
        let incl = *cx.get(&self.incl);
        let rate = *cx.get(&self.rate);
        let m = cx.get(&self.motion);
        let out = self.core.update(m, t, [incl.x, incl.y], [rate.x, rate.y]);
        let evals = u64::from(out.evaluations[0]) + u64::from(out.evaluations[1]);
        if out.valid {
            self.calls += 1;
            self.total_evals += evals;
            self.max_evals = self.max_evals.max(evals);
        }
        cx.set(&self.o_mod, out);
        cx.set(&self.o_fall, out.valid && out.fall_predicted);
        cx.set(&self.o_evals, evals);
        cx.set(&self.o_count, self.core.modifications());
        cx.set(&self.o_fault, out.fault);
        Ok(())
    }

    fn summary(&self) -> Option<String> {
        let avg = if self.calls > 0 { self.total_evals as f64 / self.calls as f64 } else { 0.0 };
        Some(format!(
            "{} solves ({:?}), cost evaluations per solve (both planes): avg {avg:.1}, max {}; {} modified steps, {} projected onto the valid area",
            self.calls,
            self.core.params.mode,
            self.max_evals,
            self.core.modifications(),
            self.core.projections()
        ))
    }

    fn reset(&mut self) {
        if let Ok(c) = FootstepOptimizerCore::new(self.core.params.clone()) {
            self.core = c;
        }
        self.total_evals = 0;
        self.calls = 0;
        self.max_evals = 0;
    }
}
