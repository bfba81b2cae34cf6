//! DcmStepper: DCM-based step adjustment with step-timing adaptation after Khadiv, Herzog,
//! Moosavian and Righetti, "Walking control based on step timing adaptation" (IEEE T-RO 2020),
//! as a peer method of the model-predictive footstep optimisation (`FootstepOptimizer`,
//! Problem A) and of the capture-point stepper (`CapturePointStepper`). It outputs the same
//! [`FootModification`] Γ, so the same `FootTrajectoryModifier` replans the swing foot; only
//! the way `ΔL` (and a touch-down advance) is found differs.
//!
//! Per call (50 Hz), for the current step (`StepWindows::find`: the swing that lands next at
//! `t1`; in DS before lift-off the upcoming swing), in the step frame `T` with the stance
//! foot's position as origin:
//!
//! - `ω = √(g / h_c)` with `h_c` as the capture-point stepper takes it (`com_height_m`, or the
//!   planned CoG height above the stance foot, at least 0.1 m);
//! - the DCM dynamics below hold while the CoP is on the stance foot, i.e. in the swing. The
//!   problem is therefore posed at `t_s = max(t0, lift-off)`: before lift-off (in DS, or
//!   standing before the first step) the planned quantities are those at lift-off, the
//!   measured error is taken as it is now (the DS's CoP shift is the stabilisation's), and
//!   the remaining duration is the swing's (without this, a swing planned 2 s ahead would
//!   blow any error up by `e^{2ω}`);
//! - the planned DCM relative to the stance foot at `t_s`, `ξ_p = c − f_st + ċ / ω` (planned
//!   CoG `c`, `ċ` and stance foot `f_st` of the motion, `T`), and the measured DCM error from
//!   the estimated inclination and rate as the capture-point stepper computes it
//!   (`capture_point_offset`, horizon 0: `Δξ = h_c sin φ + h_c cos φ φ̇ / ω` per plane, the
//!   model angle `φ` of `Plane::model_angle`), so it is fed by the same state source (in the
//!   full stack the EKF); `ξ = ξ_p + Δξ`;
//! - the nominal values of the step: the ideal foothold `u_p` (swing foot at `t1` relative to
//!   the stance foot, `T`), the planned remaining duration `T_p = t1 − t_s` and
//!   `τ_p = e^{ω T_p}`, and the nominal DCM offset `b_p = ξ_p τ_p − u_p` — the offset the
//!   planned motion itself reaches at `t1` under the LIPM with the CoP on the stance foot
//!   (Khadiv's `b_nom` is the offset of a periodic LIPM gait; this stack's plan is not exactly
//!   one, and the plan-consistent offset makes a robot on its plan get no modification);
//! - the QP over `x = [Δu_x, Δu_y, Δb_x, Δb_y, τ, c_x, c_y]`, `u = u_p + Δu` (next foothold), `b = b_p +
//!   Δb` (DCM offset at touch-down), `τ = e^{ω T}` (`T` the remaining step duration):
//!
//!   `min  α_u,x Δu_x² + α_u,y Δu_y² + α_τ (τ − τ_p)² + α_b,x Δb_x² + α_b,y Δb_y²`
//!
//!   `+ α_c,x c_x² + α_c,y c_y²`
//!
//!   subject to the DCM dynamics `u + b = ξ τ − c (τ_p − 1)` (the LIPM's `ξ(t0 + T) − f_st =
//!   c + (ξ − c) e^{ω T}` with the CoP held at `f_st + c`, Khadiv's equality for `c = 0`; the
//!   CoP term linearised at `τ_p`), written `Δu + Δb − ξ τ + c (τ_p − 1) = −ξ_p τ_p`;
//!   `|c| ≤ cop_margin_m` (default 0: the CoP stays at the ankle, the passive-ankle robot
//!   Khadiv et al. designed for; a margin lets the QP count on the stance foot's CoP — the
//!   inertial stabilisation's ankle strategy — before it steps, the combination of DCM
//!   tracking and step adjustment of Khadiv et al., Humanoids 2016); the step box of the
//!   FootstepOptimizer on `Δu` (`bounds_x_m`, `bounds_y_outward_m`, `bounds_y_inward_m` with
//!   the same defaults: the inward limit keeps the feet from colliding); and
//!   `e^{ω T_lo} ≤ τ ≤ e^{ω T_hi}` with `T_lo = max(min_swing_s − (t_s − lift-off), 0)` and
//!   `T_hi = min(max_swing_s − (t_s − lift-off), T_p)`: the swing lasts between `min_swing_s` and
//!   `max_swing_s`, and it can only land *earlier* than planned — Γ expresses the timing as
//!   an advance ≥ 0. Without `adapt_timing`, or when `T_lo ≥ T_hi` (the planned swing is already
//!   shorter than `min_swing_s`), `τ = τ_p` (an equality).
//!
//!   Solved by clarabel (interior point, deterministic, no time limit) per call; the problem
//!   is built anew each call (a few small vectors: this block allocates at 50 Hz).
//! - Γ: `dl_m = Δu` (the step change relative to the ideal foothold in `T`, the capture-point
//!   stepper's and Problem A's convention), `touch_down_advance_s = T_p − ln(τ) / ω ≥ 0`.
//!   How the modifier realises the advance is not part of this block; until it does, the
//!   advance shows only in the recording while `dl_m` is the one chosen for the earlier
//!   landing (set `adapt_timing: false` for the pure DCM step adjustment at planned timing).
//!
//! No prediction: in Γ, `cost0` and `evaluations` are 0, `cost` and `iterations` carry the
//! QP's optimum and its interior-point iterations in the sagittal slot (`[c, 0]`), and
//! `fall_predicted` is false.
//! With `inclination_compensation` the swing foot's orientation and height are compensated
//! (6.27)–(6.31) for the current inclination (as the capture-point stepper does; off by
//! default).
//!
//! A non-finite input or a solve that does not end `Solved`/`AlmostSolved` keeps the previous
//! `ΔL` and advance of the same step (0 for a new step) and raises `fault`; no NaN leaves the
//! block.
//!
//! Ports: inputs `motion` (`gaitflow::PlannedMotion`, required), `inclination_rad`,
//! `inclination_rate_rad_per_s` (`Vector2` `[φx, φy]`, stabilisation convention; default
//! upright). Outputs `modification` (`gaitflow::FootModification`), `dcm_offset_m` (`Vector2`:
//! the chosen `b` in `T`, m), `dcm_error_m` (`Vector2`: `Δξ` in `T`, m), `modifications` (u64:
//! running count of steps whose `|ΔL|` exceeded `count_threshold_m`), `fault` (bool).
//!
//! Params: `weight_step` (`α_u`, `[1, 1]` 1/m²), `weight_tau` (`α_τ`, 0.01), `weight_offset`
//! (`α_b`, `[100, 100]` 1/m²): stepping is cheap, the DCM offset nearly fixed, and a change of
//! `τ` by 1 (≈ 0.1 s at `T_p` = 0.4 s) weighs as a 0.1 m step change; `cop_margin_m`
//! (`[0, 0]`), `weight_cop` (`α_c`, `[0.1, 0.1]` 1/m²: the CoP is used before the step). Landing earlier shrinks
//! the step needed by `ξ Δτ`: it pays where the DCM is far from the stance foot (walking, a
//! large push), hardly for a small error walking in place; `adapt_timing` (true),
//! `min_swing_s` (0.45), `max_swing_s` (2.0), `com_height_m` (`None`), `gravity_m_per_s2`
//! (9.81), `bounds_x_m` (`[-0.2, 0.3]`), `bounds_y_outward_m` (0.2), `bounds_y_inward_m`
//! (0.05), `inclination_compensation` (false), `count_threshold_m` (0.01).

use super::FootModification;
use super::ModifiedStepCounter;
use super::capture_point::capture_point_offset;
use super::footstep::StepWindows;
use crate::prediction::input::Plane;
use crate::signals::{Foot, PlannedMotion};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use gaitflow_framework::prelude::*;
use nalgebra::Vector2;

/// Parameters (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DcmStepperParams {
    /// `α_u` `[x, y]`: weight of the step change, 1/m².
    pub weight_step: [f64; 2],
    /// `α_τ`: weight of `(τ − τ_p)²`.
    pub weight_tau: f64,
    /// `α_b` `[x, y]`: weight of the DCM offset's change, 1/m².
    pub weight_offset: [f64; 2],
    /// Largest CoP offset `c` on the stance foot `[x, y]` the QP may count on, m (0: the CoP
    /// stays at the ankle, Khadiv's passive-ankle case).
    pub cop_margin_m: [f64; 2],
    /// `α_c` `[x, y]`: weight of the CoP offset, 1/m².
    pub weight_cop: [f64; 2],
    /// Optimise `τ` (false: planned timing).
    pub adapt_timing: bool,
    /// Shortest / longest swing (lift-off to touch-down), s.
    pub min_swing_s: f64,
    pub max_swing_s: f64,
    /// Pendulum height `h_c`, m; `None`: planned CoG height above the stance foot.
    pub com_height_m: Option<f64>,
    pub gravity_m_per_s2: f64,
    /// `[min, max]` of `ΔL_x`, m.
    pub bounds_x_m: [f64; 2],
    /// Largest `ΔL_y` away from / towards the stance foot, m.
    pub bounds_y_outward_m: f64,
    pub bounds_y_inward_m: f64,
    pub inclination_compensation: bool,
    /// `|ΔL|` beyond which a step counts as modified, m.
    pub count_threshold_m: f64,
}

impl Default for DcmStepperParams {
    fn default() -> Self {
        DcmStepperParams {
            weight_step: [1.0, 1.0],
            weight_tau: 0.01,
            weight_offset: [100.0, 100.0],
            cop_margin_m: [0.0, 0.0],
            weight_cop: [0.1, 0.1],
            adapt_timing: true,
            min_swing_s: 0.45,
            max_swing_s: 2.0,
            com_height_m: None,
            gravity_m_per_s2: 9.81,
            bounds_x_m: [-0.2, 0.3],
            bounds_y_outward_m: 0.2,
            bounds_y_inward_m: 0.05,
            inclination_compensation: false,
            count_threshold_m: 0.01,
        }
    }
}

impl DcmStepperParams {
    pub fn validate(&self) -> Result<(), String> {
        if !self.cop_margin_m.iter().all(|x| x.is_finite() && *x >= 0.0 && *x <= 0.2) {
            return Err(format!("cop_margin_m: expected finite values in [0, 0.2] m, found {:?}", self.cop_margin_m));
        }
        for (n, v) in
            [("weight_step", &self.weight_step[..]), ("weight_offset", &self.weight_offset[..]), ("weight_cop", &self.weight_cop[..])]
        {
            if !v.iter().all(|x| x.is_finite() && *x > 0.0) {
                return Err(format!("{n}: expected finite weights > 0, found {v:?}"));
            }
        }
        if !(self.weight_tau.is_finite() && self.weight_tau > 0.0) {
            return Err(format!("weight_tau: expected a finite weight > 0, found {}", self.weight_tau));
        }
        if !(self.min_swing_s.is_finite() && self.min_swing_s >= 0.0) {
            return Err(format!("min_swing_s: expected finite >= 0 s, found {}", self.min_swing_s));
        }
        if !(self.max_swing_s.is_finite() && self.max_swing_s >= self.min_swing_s && self.max_swing_s <= 10.0) {
            return Err(format!(
                "max_swing_s: expected finite, >= min_swing_s ({}) and <= 10 s, found {}",
                self.min_swing_s, self.max_swing_s
            ));
        }
        if let Some(h) = self.com_height_m
            && !(h.is_finite() && h >= 0.1)
        {
            return Err(format!("com_height_m: expected a finite height >= 0.1 m, found {h}"));
        }
        if !(self.gravity_m_per_s2.is_finite() && self.gravity_m_per_s2 > 0.0) {
            return Err(format!("gravity_m_per_s2: expected > 0, found {}", self.gravity_m_per_s2));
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
        if !(self.count_threshold_m.is_finite() && self.count_threshold_m >= 0.0) {
            return Err(format!("count_threshold_m: expected finite >= 0, found {}", self.count_threshold_m));
        }
        Ok(())
    }
}

/// One step-adjustment problem in `T` relative to the stance foot (module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DcmProblem {
    /// `ω`, 1/s.
    pub omega: f64,
    /// Measured DCM relative to the stance foot, `ξ = ξ_p + Δξ`, m.
    pub dcm_m: [f64; 2],
    /// Planned DCM relative to the stance foot, `ξ_p`, m.
    pub planned_dcm_m: [f64; 2],
    /// Ideal foothold relative to the stance foot, `u_p`, m.
    pub nominal_step_m: [f64; 2],
    /// Planned remaining duration `T_p`, s.
    pub nominal_remaining_s: f64,
    /// Range `[T_lo, T_hi]` of the remaining duration, s (`T_lo ≥ T_hi`: timing fixed at `T_p`).
    pub remaining_range_s: [f64; 2],
    /// Box of `Δu`, `[(lo, hi)]` for `x`, `y`, m.
    pub bounds_m: [(f64, f64); 2],
}

/// The QP's result (module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DcmSolution {
    /// `Δu`, m.
    pub dl_m: [f64; 2],
    /// `b`, m.
    pub offset_m: [f64; 2],
    /// `τ`.
    pub tau: f64,
    /// Remaining step duration `ln(τ) / ω`, s.
    pub remaining_s: f64,
    /// `T_p − remaining_s`, ≥ 0, s.
    pub advance_s: f64,
    /// CoP offset `c` the QP counts on, m.
    pub cop_m: [f64; 2],
    /// Optimal cost.
    pub cost: f64,
    pub iterations: u32,
}

/// Solves one [`DcmProblem`] with the weights of `p`. `Err`: non-finite data or the solver
/// did not end `Solved`/`AlmostSolved` (its status named).
pub fn solve_dcm_step(p: &DcmStepperParams, pr: &DcmProblem) -> Result<DcmSolution, String> {
    let data = [
        pr.omega,
        pr.dcm_m[0],
        pr.dcm_m[1],
        pr.planned_dcm_m[0],
        pr.planned_dcm_m[1],
        pr.nominal_step_m[0],
        pr.nominal_step_m[1],
        pr.nominal_remaining_s,
        pr.remaining_range_s[0],
        pr.remaining_range_s[1],
        pr.bounds_m[0].0,
        pr.bounds_m[0].1,
        pr.bounds_m[1].0,
        pr.bounds_m[1].1,
    ];
    if !data.iter().all(|v| v.is_finite()) || pr.omega <= 0.0 {
        return Err(format!("non-finite or invalid problem data {pr:?}"));
    }
    let w = pr.omega;
    let tp = pr.nominal_remaining_s.max(0.0);
    let tau_p = (w * tp).exp();
    let [lo, hi] = pr.remaining_range_s;
    let fixed = !p.adapt_timing || lo >= hi - 1e-9;
    // x = [Δu_x, Δu_y, Δb_x, Δb_y, τ, c_x, c_y]; ½ xᵀ P x + qᵀ x = Σ α (x − x_p)² − const.
    let diag = [p.weight_step[0], p.weight_step[1], p.weight_offset[0], p.weight_offset[1], p.weight_tau, p.weight_cop[0], p.weight_cop[1]];
    let pm = CscMatrix::new(7, 7, (0..=7).collect(), (0..7).collect(), diag.iter().map(|a| 2.0 * a).collect());
    let q = vec![0.0, 0.0, 0.0, 0.0, -2.0 * p.weight_tau * tau_p, 0.0, 0.0];
    // Rows: 2 DCM equalities (+ 1 for a fixed τ), then the inequalities A x ≤ b.
    let (mut ri, mut ci, mut v, mut b) = (Vec::with_capacity(12), Vec::with_capacity(12), Vec::with_capacity(12), Vec::with_capacity(9));
    let mut row = 0;
    for k in 0..2 {
        // Δu_k + Δb_k − ξ_k τ + c_k (τ_p − 1) = −ξ_p,k τ_p
        ri.extend([row, row, row, row]);
        ci.extend([k, 2 + k, 4, 5 + k]);
        v.extend([1.0, 1.0, -pr.dcm_m[k], tau_p - 1.0]);
        b.push(-pr.planned_dcm_m[k] * tau_p);
        row += 1;
    }
    for k in 0..2 {
        if p.cop_margin_m[k] <= 0.0 {
            // c_k = 0
            ri.push(row);
            ci.push(5 + k);
            v.push(1.0);
            b.push(0.0);
            row += 1;
        }
    }
    let tau_range = [(w * lo.max(0.0)).exp(), (w * hi.max(0.0)).exp()];
    if fixed {
        ri.push(row);
        ci.push(4);
        v.push(1.0);
        b.push(tau_p);
        row += 1;
    }
    let n_eq = row;
    for k in 0..2 {
        // Δu_k ≤ hi, −Δu_k ≤ −lo
        ri.extend([row, row + 1]);
        ci.extend([k, k]);
        v.extend([1.0, -1.0]);
        b.extend([pr.bounds_m[k].1, -pr.bounds_m[k].0]);
        row += 2;
    }
    if !fixed {
        ri.extend([row, row + 1]);
        ci.extend([4, 4]);
        v.extend([1.0, -1.0]);
        b.extend([tau_range[1], -tau_range[0]]);
        row += 2;
    }
    for k in 0..2 {
        let m = p.cop_margin_m[k];
        if m > 0.0 {
            ri.extend([row, row + 1]);
            ci.extend([5 + k, 5 + k]);
            v.extend([1.0, -1.0]);
            b.extend([m, m]);
            row += 2;
        }
    }
    let am = CscMatrix::new_from_triplets(row, 7, ri, ci, v);
    let cones = [SupportedConeT::ZeroConeT(n_eq), SupportedConeT::NonnegativeConeT(row - n_eq)];
    let settings = DefaultSettings { verbose: false, ..DefaultSettings::default() };
    let mut solver = DefaultSolver::new(&pm, &q, &am, &b, &cones, settings).map_err(|e| format!("clarabel setup: {e:?}"))?;
    solver.solve();
    let s = &solver.solution;
    if !matches!(s.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        return Err(format!("clarabel: {:?}", s.status));
    }
    let x = &s.x;
    if !x.iter().all(|v| v.is_finite()) {
        return Err("clarabel: non-finite solution".to_string());
    }
    let tau = if fixed { tau_p } else { x[4].clamp(tau_range[0], tau_range[1]) };
    let remaining_s = tau.ln() / w;
    let advance_s = if fixed { 0.0 } else { (tp - remaining_s).max(0.0) };
    let dl_m = [x[0].clamp(pr.bounds_m[0].0, pr.bounds_m[0].1), x[1].clamp(pr.bounds_m[1].0, pr.bounds_m[1].1)];
    let offset_m = [pr.planned_dcm_m[0] * tau_p - pr.nominal_step_m[0] + x[2], pr.planned_dcm_m[1] * tau_p - pr.nominal_step_m[1] + x[3]];
    let cop_m = [x[5].clamp(-p.cop_margin_m[0], p.cop_margin_m[0]), x[6].clamp(-p.cop_margin_m[1], p.cop_margin_m[1])];
    let cost = [0, 1, 2, 3, 5, 6].iter().map(|&i| diag[i] * x[i] * x[i]).sum::<f64>() + p.weight_tau * (tau - tau_p).powi(2);
    let out = DcmSolution { dl_m, offset_m, tau, remaining_s, advance_s, cop_m, cost, iterations: s.iterations };
    if [out.remaining_s, out.advance_s, out.cost, out.offset_m[0], out.offset_m[1]].iter().all(|v| v.is_finite()) {
        Ok(out)
    } else {
        Err("non-finite result".to_string())
    }
}

/// The peer method as plain Rust (the block below feeds it).
pub struct DcmStepperCore {
    pub params: DcmStepperParams,
    last: FootModification,
    sequence: u64,
    modified_steps: ModifiedStepCounter,
    /// `b` and `Δξ` of the last call, `T`, m (0 without a step or on a failed solve).
    pub offset_m: [f64; 2],
    pub dcm_error_m: [f64; 2],
    /// The problem of the last call (`None` without a step).
    pub last_problem: Option<DcmProblem>,
}

impl DcmStepperCore {
    pub fn new(params: DcmStepperParams) -> Result<Self, String> {
        params.validate()?;
        Ok(DcmStepperCore {
            params,
            last: FootModification::default(),
            sequence: 0,
            modified_steps: ModifiedStepCounter::default(),
            offset_m: [0.0; 2],
            dcm_error_m: [0.0; 2],
            last_problem: None,
        })
    }

    /// Running count of modified steps.
    pub fn modifications(&self) -> u64 {
        self.modified_steps.count()
    }

    /// The box `P` of `Δu` for a swing foot (`[(lo, hi)]` for `x`, `y`), the optimiser's.
    pub fn bounds(&self, swing: Foot) -> [(f64, f64); 2] {
        let p = &self.params;
        [
            (p.bounds_x_m[0], p.bounds_x_m[1]),
            if swing.side() > 0.0 { (-p.bounds_y_inward_m, p.bounds_y_outward_m) } else { (-p.bounds_y_outward_m, p.bounds_y_inward_m) },
        ]
    }

    /// The problem at `t0` for the step `w` with the estimated inclination and rate.
    pub fn problem(&self, motion: &PlannedMotion, w: &StepWindows, t0: f64, incl: [f64; 2], rate: [f64; 2]) -> DcmProblem {
        let swing = Foot::from_index(w.swing_foot);
        let st = swing.other().index();
        // Before lift-off (DS, or standing before the first step) the DCM is taken from the
        // lift-off on: the planned DCM there, the measured error as it is now (module doc).
        let ts = t0.max(w.lift_off_s);
        let (s0, _) = motion.local_sample_at(ts);
        let (s1, _) = motion.local_sample_at(w.t1_s);
        let h_c = match self.params.com_height_m {
            Some(h) => h,
            None => (s0.cog.p.z - s0.feet[st].p.z).max(0.1),
        };
        let g = self.params.gravity_m_per_s2;
        let omega = (g / h_c).sqrt();
        let mut dcm = [0.0; 2];
        let mut planned = [0.0; 2];
        let mut step = [0.0; 2];
        for plane in [Plane::Sagittal, Plane::Lateral] {
            let k = plane.horizontal_index();
            let (dxi, _) = capture_point_offset(plane.model_angle(incl), plane.model_angle(rate), h_c, g, 0.0);
            planned[k] = s0.cog.p[k] - s0.feet[st].p[k] + s0.cog.v[k] / omega;
            dcm[k] = planned[k] + dxi;
            step[k] = s1.feet[w.swing_foot.min(1)].p[k] - s1.feet[st].p[k];
        }
        let elapsed = ts - w.lift_off_s;
        let tp = (w.t1_s - ts).max(0.0);
        DcmProblem {
            omega,
            dcm_m: dcm,
            planned_dcm_m: planned,
            nominal_step_m: step,
            nominal_remaining_s: tp,
            remaining_range_s: [(self.params.min_swing_s - elapsed).max(0.0), (self.params.max_swing_s - elapsed).min(tp)],
            bounds_m: self.bounds(swing),
        }
    }

    /// One call at `t0` with the estimated inclination and rate `[φx, φy]`.
    pub fn update(&mut self, motion: &PlannedMotion, t0: f64, incl: [f64; 2], rate: [f64; 2]) -> FootModification {
        let Some(w) = (if motion.samples.is_empty() { None } else { StepWindows::find(motion, t0) }) else {
            self.last = FootModification { valid: false, sequence: self.sequence, time_s: t0, ..Default::default() };
            self.offset_m = [0.0; 2];
            self.dcm_error_m = [0.0; 2];
            self.last_problem = None;
            return self.last;
        };
        self.sequence += 1;
        let same_step = self.last.valid && self.last.step_index == w.step_index;
        let swing = Foot::from_index(w.swing_foot);
        let mut out = FootModification {
            valid: true,
            sequence: self.sequence,
            time_s: t0,
            step_index: w.step_index,
            swing_foot: swing,
            lift_off_s: w.lift_off_s,
            touch_down_s: w.t1_s,
            origin_yaw_rad: motion.origin.yaw_rad,
            ..Default::default()
        };
        let pr = self.problem(motion, &w, t0, incl, rate);
        self.last_problem = Some(pr);
        match solve_dcm_step(&self.params, &pr) {
            Ok(sol) => {
                out.dl_m = sol.dl_m;
                out.touch_down_advance_s = sol.advance_s;
                out.cost = [sol.cost, 0.0];
                out.iterations = [sol.iterations, 0];
                self.offset_m = sol.offset_m;
                self.dcm_error_m = [pr.dcm_m[0] - pr.planned_dcm_m[0], pr.dcm_m[1] - pr.planned_dcm_m[1]];
            }
            Err(_) => {
                out.fault = true;
                if same_step {
                    out.dl_m = self.last.dl_m;
                    out.touch_down_advance_s = self.last.touch_down_advance_s;
                }
                self.offset_m = [0.0; 2];
                self.dcm_error_m = [0.0; 2];
            }
        }
        let incl_ok = incl.iter().all(|v| v.is_finite());
        out.predicted_inclination_t1_rad = if incl_ok { incl } else { [0.0; 2] };
        if self.params.inclination_compensation && incl_ok {
            out.compensate_inclination(motion, &w);
        }
        self.modified_steps.observe(w.step_index, out.dl_m, self.params.count_threshold_m);
        self.last = out;
        out
    }
}

/// Block: see the module doc.
pub struct DcmStepper {
    core: DcmStepperCore,
    motion: In<PlannedMotion>,
    incl: In<Vector2<f64>>,
    rate: In<Vector2<f64>>,
    o_mod: Out<FootModification>,
    o_offset: Out<Vector2<f64>>,
    o_error: Out<Vector2<f64>>,
    o_count: Out<u64>,
    o_fault: Out<bool>,
    calls: u64,
    faults: u64,
    max_dl: [f64; 2],
    max_advance_s: f64,
}

impl BlockKind for DcmStepper {
    const KIND: &'static str = "DcmStepper";
    const SOURCE: &'static str = include_str!("dcm_stepper.rs");
    type Params = DcmStepperParams;

    fn build(p: DcmStepperParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(DcmStepper {
            core: DcmStepperCore::new(p)?,
            motion: b.input("motion", "planned motion (pattern generator)"),
            incl: b.input_or("inclination_rad", Vector2::zeros(), "estimated inclination [φx, φy], rad (default upright)"),
            rate: b.input_or("inclination_rate_rad_per_s", Vector2::zeros(), "estimated inclination rate, rad/s (default 0)"),
            o_mod: b.output("modification", "footstep modification Γ and touch-down advance from the DCM QP"),
            o_offset: b.output("dcm_offset_m", "chosen DCM offset b at touch-down [x, y] in T, m"),
            o_error: b.output("dcm_error_m", "measured DCM error Δξ [x, y] in T, m"),
            o_count: b.output("modifications", "running count of modified steps"),
            o_fault: b.output("fault", "non-finite input or failed solve (previous value kept)"),
            calls: 0,
            faults: 0,
            max_dl: [0.0; 2],
            max_advance_s: 0.0,
        })
    }
}

impl Block for DcmStepper {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let t = cx.time_s();
        let incl = *cx.get(&self.incl);
        let rate = *cx.get(&self.rate);
        let m = cx.get(&self.motion);
        let out = self.core.update(m, t, [incl.x, incl.y], [rate.x, rate.y]);
        if out.valid {
            self.calls += 1;
            for (mx, d) in self.max_dl.iter_mut().zip(out.dl_m) {
                *mx = mx.max(d.abs());
            }
            self.max_advance_s = self.max_advance_s.max(out.touch_down_advance_s);
        }
        self.faults += out.fault as u64;
        let (b, e) = (self.core.offset_m, self.core.dcm_error_m);
        cx.set(&self.o_mod, out);
        cx.set(&self.o_offset, Vector2::new(b[0], b[1]));
        cx.set(&self.o_error, Vector2::new(e[0], e[1]));
        cx.set(&self.o_count, self.core.modifications());
        cx.set(&self.o_fault, out.fault);
        Ok(())
    }

    fn summary(&self) -> Option<String> {
        Some(format!(
            "{} solves, {} modified steps, max |ΔL| x {:.3} m, y {:.3} m, max touch-down advance {:.3} s, {} faults",
            self.calls,
            self.core.modifications(),
            self.max_dl[0],
            self.max_dl[1],
            self.max_advance_s,
            self.faults
        ))
    }

    fn reset(&mut self) {
        if let Ok(c) = DcmStepperCore::new(self.core.params.clone()) {
            self.core = c;
        }
        self.calls = 0;
        self.faults = 0;
        self.max_dl = [0.0; 2];
        self.max_advance_s = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A left swing with 0.35 s to go, ideal foothold 0.2 m to the left of the stance foot,
    /// planned DCM 0.06 m to the left, `h_c` = 0.9 m (ω ≈ 3.3 1/s), the remaining duration
    /// between 0.15 and 0.35 s; `dxi` is the measured DCM error.
    fn problem(dxi: [f64; 2]) -> DcmProblem {
        let omega = (9.81f64 / 0.9).sqrt();
        let planned = [0.0, 0.06];
        DcmProblem {
            omega,
            dcm_m: [planned[0] + dxi[0], planned[1] + dxi[1]],
            planned_dcm_m: planned,
            nominal_step_m: [0.0, 0.2],
            nominal_remaining_s: 0.35,
            remaining_range_s: [0.15, 0.35],
            bounds_m: [(-0.2, 0.3), (-0.05, 0.2)],
        }
    }

    #[test]
    fn zero_dcm_error_gives_the_nominal_step_and_timing() {
        let p = DcmStepperParams::default();
        let s = solve_dcm_step(&p, &problem([0.0, 0.0])).unwrap();
        // The planned timing is the upper end of the range: the interior point stops within
        // its tolerance of that boundary (measured: 8 µm, 13 µs).
        assert!(s.dl_m.iter().all(|d| d.abs() < 1e-4), "{s:?}");
        assert!(s.advance_s.abs() < 1e-4, "{s:?}");
        assert!((s.remaining_s - 0.35).abs() < 1e-4, "{s:?}");
        assert!(s.cost < 1e-8, "{s:?}");
    }

    #[test]
    fn a_dcm_error_moves_the_step_with_it_and_lands_earlier() {
        let p = DcmStepperParams::default();
        for (k, sign) in [(0, 1.0), (0, -1.0), (1, 1.0)] {
            let mut d = [0.0; 2];
            d[k] = 0.03 * sign;
            let s = solve_dcm_step(&p, &problem(d)).unwrap();
            assert!(s.dl_m[k] * sign > 0.03, "direction {k} sign {sign}: {s:?}");
            assert!(s.dl_m[1 - k].abs() < 0.03, "direction {k} sign {sign}: {s:?}");
            // The DCM diverges with e^{ωT}: these errors are answered by an earlier landing
            // as well (a shorter step needs a smaller step change), within the range.
            assert!(s.advance_s > 1e-3 && s.advance_s <= 0.2 + 1e-9, "direction {k} sign {sign}: {s:?}");
        }
        // −y (inward for the left swing foot, the DCM still 0.03 m left of the stance foot):
        // landing earlier would move the step further inward, landing later is not allowed;
        // the step goes inward to the collision limit and the timing stays.
        let s = solve_dcm_step(&p, &problem([0.0, -0.03])).unwrap();
        assert!((s.dl_m[1] + 0.05).abs() < 1e-6 && s.advance_s < 1e-4, "{s:?}");
        // +y (outward for the left swing foot) moves the step towards +y by about the error
        // grown to the touch-down (e^{ω 0.35} ≈ 3.2).
        let s = solve_dcm_step(&p, &problem([0.0, 0.03])).unwrap();
        assert!(s.dl_m[1] > 0.05 && s.dl_m[1] < 0.03 * (0.35 * problem([0.0; 2]).omega).exp() + 1e-9, "{s:?}");
    }

    #[test]
    fn fixed_timing_needs_a_larger_step_than_adapted_timing() {
        let p = DcmStepperParams::default();
        let fixed = DcmStepperParams { adapt_timing: false, ..DcmStepperParams::default() };
        let a = solve_dcm_step(&p, &problem([0.04, 0.0])).unwrap();
        let f = solve_dcm_step(&fixed, &problem([0.04, 0.0])).unwrap();
        assert_eq!(f.advance_s, 0.0);
        assert!((f.remaining_s - 0.35).abs() < 1e-9);
        assert!(a.dl_m[0] < f.dl_m[0] - 0.005, "adapted {a:?}, fixed {f:?}");
        // Fixed timing: the step change absorbs the grown error less what the offset takes.
        let grown = 0.04 * (0.35 * problem([0.0; 2]).omega).exp();
        assert!(f.dl_m[0] > 0.95 * grown && f.dl_m[0] < grown + 1e-6, "fixed {f:?}, grown error {grown}");
    }

    #[test]
    fn bounds_and_the_timing_range_hold_for_large_errors() {
        let p = DcmStepperParams::default();
        let pr0 = problem([0.0; 2]);
        for dx in [-0.4, -0.2, -0.05, 0.0, 0.05, 0.2, 0.4] {
            for dy in [-0.4, -0.2, -0.05, 0.0, 0.05, 0.2, 0.4] {
                let pr = problem([dx, dy]);
                let s = solve_dcm_step(&p, &pr).unwrap();
                for k in 0..2 {
                    assert!(s.dl_m[k] >= pr.bounds_m[k].0 - 1e-9 && s.dl_m[k] <= pr.bounds_m[k].1 + 1e-9, "[{dx}, {dy}]: {s:?}");
                }
                // The inward limit of the left swing foot: it never comes closer than 0.05 m.
                assert!(s.dl_m[1] >= -0.05 - 1e-9);
                let (lo, hi) = ((pr0.omega * 0.15).exp(), (pr0.omega * 0.35).exp());
                assert!(s.tau >= lo - 1e-9 && s.tau <= hi + 1e-9, "[{dx}, {dy}]: {s:?}");
                assert!(s.remaining_s >= 0.15 - 1e-9 && s.remaining_s <= 0.35 + 1e-9, "[{dx}, {dy}]: {s:?}");
                assert!(s.advance_s >= 0.0 && s.advance_s <= 0.2 + 1e-9);
            }
        }
        // Beyond the box: ΔL saturates at the bound, the timing takes its shortest value.
        let s = solve_dcm_step(&p, &problem([0.4, 0.0])).unwrap();
        assert!((s.dl_m[0] - 0.3).abs() < 1e-6, "{s:?}");
        assert!((s.remaining_s - 0.15).abs() < 1e-3, "{s:?}");
    }

    #[test]
    fn a_cop_margin_absorbs_a_small_error_before_the_step_moves() {
        let p = DcmStepperParams { cop_margin_m: [0.02, 0.02], ..DcmStepperParams::default() };
        let pr = problem([0.01, 0.0]);
        // The CoP held 0.02 m forward counters an error of up to 0.02 (τ_p − 1) / τ_p ≈ 0.0137 m.
        let s = solve_dcm_step(&p, &pr).unwrap();
        assert!(s.dl_m[0].abs() < 2e-3 && s.cop_m[0] > 0.005 && s.cop_m[0] <= 0.02 + 1e-9, "{s:?}");
        // Beyond the margin the step takes the rest, less than without the margin.
        let big = solve_dcm_step(&p, &problem([0.05, 0.0])).unwrap();
        let none = solve_dcm_step(&DcmStepperParams::default(), &problem([0.05, 0.0])).unwrap();
        assert!((big.cop_m[0] - 0.02).abs() < 1e-4 && big.dl_m[0] > 0.03 && big.dl_m[0] < none.dl_m[0] - 0.02, "{big:?} vs {none:?}");
        assert_eq!(none.cop_m, [0.0, 0.0]);
    }

    #[test]
    fn a_collapsed_timing_range_keeps_the_planned_timing() {
        let p = DcmStepperParams::default();
        let mut pr = problem([0.05, 0.0]);
        pr.remaining_range_s = [0.4, 0.35];
        let s = solve_dcm_step(&p, &pr).unwrap();
        assert_eq!(s.advance_s, 0.0);
        assert!(s.dl_m[0] > 0.05);
    }

    #[test]
    fn bad_data_and_params_are_errors_not_nans() {
        let p = DcmStepperParams::default();
        let mut pr = problem([0.0; 2]);
        pr.dcm_m[0] = f64::NAN;
        assert!(solve_dcm_step(&p, &pr).is_err());
        let e = DcmStepperParams { weight_tau: 0.0, ..DcmStepperParams::default() }.validate().unwrap_err();
        assert!(e.contains("weight_tau"), "{e}");
        let e = DcmStepperParams { max_swing_s: 0.1, ..DcmStepperParams::default() }.validate().unwrap_err();
        assert!(e.contains("max_swing_s"), "{e}");
        let e = DcmStepperParams { cop_margin_m: [f64::NAN, 0.0], ..DcmStepperParams::default() }.validate().unwrap_err();
        assert!(e.contains("cop_margin_m"), "{e}");
        let e = DcmStepperParams { bounds_x_m: [0.1, 0.3], ..DcmStepperParams::default() }.validate().unwrap_err();
        assert!(e.contains("bounds_x_m"), "{e}");
    }
}
