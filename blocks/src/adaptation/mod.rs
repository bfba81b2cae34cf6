//! Model-predictive trajectory adaptation (thesis chapter 6): Problem A — the next footstep
//! position by direct shooting on the reduced prediction model (6.4.1), the predictive
//! inclination compensation of the swing foot (6.4.3) and the continuous replanning of the leg
//! modifications (6.4.4) — run at 50 Hz and applied to the ideal task-space target `w_d` at
//! 1 kHz.
//!
//! | file | what | equations | block kind | rate |
//! |---|---|---|---|---|
//! | [`newton`] | Newton with central differences, PD safeguard, Algorithm 2; BFGS variant | (6.11)–(6.15), (6.24), (6.25) | — | — |
//! | [`footstep`] | Problem A for one plane: initial integration, shooting cost `J_A`, heuristic | (6.1)–(6.4), (6.10), (6.16)–(6.18) | — | — |
//! | [`coupled`] | Problem A coupled 2-D on the spatial model, Newton or BFGS, heuristic (6.26) | (6.19)–(6.26) | — | — |
//! | [`inclination`] | predictive inclination compensation, stance-height rule | (6.27)–(6.31) | — | — |
//! | [`replanning`] | C² quintic replanning of one modified coordinate | (6.32)–(6.33) | — | — |
//! | [`optimizer`] | estimated state + planned motion → Γ, fall flag, evaluations | Fig. 6.9 | `FootstepOptimizer` | 50 Hz |
//! | [`modifier`] | Γ → `Δw_legs(t)`, `w_d + Δw` (6.34), early-contact stop, foothold hand-over | (6.33), (6.34) | `FootTrajectoryModifier` | 1 kHz |
//! | [`capture_point`] | peer method: capture-point footstep heuristic → the same Γ | (2.19) | `CapturePointStepper` | 50 Hz |
//! | [`dcm_stepper`] | peer method: DCM step adjustment with step timing (Khadiv et al. 2020), clarabel QP → the same Γ | — | `DcmStepper` | 50 Hz |
//! | [`cog`] | Problem B: CoG trajectory optimisation, costates + conjugate gradient; Algorithm 3 with the parameter `p` (gradient or Newton update) | (6.35)–(6.47), (6.48)–(6.68), (6.77)–(6.80) | — | — |
//! | [`cog_param`] | Algorithm 3 on the scalar example, closed form, Table 6.4 | (6.64)–(6.76) | — | — |
//! | [`cog_mpc`] | Problem B as MPC in both planes: warm start, 3 iterations, `u` and `p` out | (6.81), Fig. 6.19 | `CogOptimizerMpc` | 50 Hz |
//! | [`cog_modifier`] | integrates `u` to `Δx_b`, `Δẋ_b`, adds them to the CoG target | (6.82)–(6.84) | `CogTrajectoryModifier` | 1 kHz |
//!
//! Data flow (graphs/push_in_place_adapt.ron): `pattern.motion` and the estimated inclination
//! (`robot.inclination_*` or an estimator's `estimated_*`) → `FootstepOptimizer` (50 Hz) →
//! `modification` (a [`FootModification`], crossing to the 1 kHz group one 50 Hz period later
//! by logical execution time) → `FootTrajectoryModifier` between `sampler.w_d` and the local
//! control (`stab.w_d`, `force.w_d`).
//!
//! Frames: `motion` in the planning frame `P` (sampled in the step frame `T` of its origin);
//! `inclination_rad`, `inclination_rate_rad_per_s` body-frame; Γ ([`FootModification`]): `ΔL`,
//! `Δc_φ`, `Δz_sw` in `T`, `origin_yaw_rad` its heading in `P`; [`CogModification`]: `u`, `p`
//! in `T`; the modifiers' outputs (`w_adapted`, [`FootholdOffset`], `delta_*`, `cog_state`) in
//! `P`. `yaw_invariance.rs` checks every core against a yaw of the scene.
//!
//! **The modified footstep persists** as the new stance position: when the next step starts,
//! the ideal pattern generator plans the new step from the feet where they actually are
//! (thesis 3.2.3: trajectories "continue from the current state"; Fig. 2.9, 7.8: after a
//! modified step the robot keeps walking from the modified foothold). The modifier publishes
//! the horizontal part of its current modification as a [`FootholdOffset`]; the pattern
//! generator (input `foot_offset`, read one tick late through a `UnitDelay` to break
//! the loop pattern → sampler → modifier → pattern) adds it to the feet of its initial state,
//! and the modifier subtracts the same amount from its own trajectories when the new motion
//! arrives, so `w_d + Δw` is continuous (in position, velocity and acceleration) across the
//! hand-over. Height and orientation modifications stay with the modifier (the stance foot's
//! height follows the rule (6.30), its orientation is kept).

//!
//! Measured (December 2026, shared 2-core machine under load):
//!
//! - Problem A example (`blocks/tests/adaptation_problem_a.rs`, walking in place, φ = 0.02 rad,
//!   φ̇ = 0.3 rad/s 0.2 s before touch-down): Newton + Algorithm 2 reaches the 1 mm-sampled
//!   minimum (ΔL_x = 27.0 mm) within 0.2 mm in 2 iterations, 7 evaluations (Fig. 6.3: "almost
//!   to the minimum" in 4; 1 mm stop tolerance). Over 12 post-push states it gets within 1 mm in 7; the landscape is
//!   not smooth (contacts) and the line search then stops early (status `NoDecrease`).
//! - Coupled 2-D problem (6.4.2, same test file, 4 pushed states): Newton with the Hessian
//!   (6.24) needs 28.5 evaluations per solve (9.5 per iteration, the thesis's "nine solutions"
//!   plus the line search), BFGS 21.0 (7.0 per iteration); both end within 0.1 % of the 5 mm-sampled
//!   minimum cost, 0-5 mm from its location (the landscape is "very flat" there, Fig. 6.6).
//! - Predictors (same file, the 6.4.1 example): reduced model ΔL_x = 27.1 mm; LIPM (4.5)
//!   281 mm (without the stabilisation's moment the pendulum diverges: J_A(0) = 0.66 vs 0.005);
//!   PD-LIPM (4.35) 11.4 mm.
//! - Obstacle penalty (6.91)-(6.92): with a stone on the unconstrained optimum ΔL = [25.0,
//!   1.4] mm the penalised optimum is [20.5, −83.5] mm, 0.07 mm inside the enlarged obstacle's
//!   boundary; the validated (projected) result is valid and the sole misses the stone.
//! - Closed loop (`tests/adaptation.rs`; release CLI, 14 s, seeds 1–8): a 20 N s push from
//!   behind topples `ablation/adaptation_off.ron` in 8 of 8 runs at 8.2 s;
//!   `push_in_place_adapt.ron` stays upright in 2 of 8 and otherwise falls 0.9–3.5 s later:
//!   after the push is caught (max |φx| ≈ 0.09 rad, ΔL up to 0.2 m) the robot settles into a
//!   backward lean of ≈ 0.1 rad which the footstep optimisation does not remove (the reduced
//!   model predicts the local stabilisation to bring it back). 25 and 30 N s topple both.
//!   Undisturbed and after 10 N s the adapted stack walks as the plain one (max |φx| 0.0026 /
//!   0.015 rad, no modified step). Does not reproduce: the thesis's reliable recovery (Fig. 6.5,
//!   ch. 7).
//! - `cargo bench --bench adaptation` (2026-12-13, idle machine, before the vector pass): one
//!   shooting evaluation 13.3 µs; Problem A both directions 262 µs = 19.7× one evaluation with
//!   15 evaluations (thesis "Adapt total" avg 1000 µs); the first call of a step, which samples
//!   the new motion onto the grid, 475 µs. The shooting runs a fused Euler loop on per-setup
//!   terms (`footstep::Shot`) and evaluates independent points of the central differences
//!   together (`newton::minimize_batched`), bitwise equal to the plain path.
//! - With the AVX vector pass (`footstep`: four points per pass, bitwise the scalar lane) and
//!   the line search's pass carrying the next central differences (`newton`: 3 passes per
//!   plane for the 7 evaluations of two iterations), same day, load average 8.7 (the
//!   machine shared with three builds): both directions 263.7 µs = 7.9× one evaluation
//!   (33.5 µs in that run), i.e. ≈ 105 µs on the idle machine's 13.3 µs evaluation;
//!   callgrind (`ADAPTATION_INSTR=adapt:20` minus `:0`): 0.70 M instructions per update
//!   (1.27 M before; 0.60 M in the 6 shooting passes, 0.10 M in the initial integration to
//!   `t1` and the projection of its samples). Closed loop in release lockstep, same day: 14.2–14.8× real time for
//!   `push_in_place_full.ron` (IK 28 µs, robot 20 µs per tick, adapt 215–227 µs per call),
//!   17.9–18.4× for `push_in_place_adapt.ron`: the 20× target is not met on this machine.

pub mod capture_point;
pub mod cog;
pub mod cog_modifier;
pub mod cog_mpc;
pub mod cog_param;
pub mod coupled;
pub mod dcm_stepper;
pub mod footstep;
pub mod inclination;
pub mod modifier;
pub mod newton;
pub mod optimizer;
pub mod replanning;

pub use capture_point::{CapturePointCore, CapturePointParams, CapturePointStepper, capture_point_offset};
pub use cog::{CogOptimizer, CogParams, CogReport, ParamUpdate};
pub use cog_modifier::{CogModifierParams, CogTrajectoryModifier};
pub use cog_mpc::{CogMpcCore, CogMpcParams, CogOptimizerMpc};
pub use cog_param::{ScalarExample, ScalarIterate, ScalarOptimum};
pub use dcm_stepper::{DcmProblem, DcmSolution, DcmStepper, DcmStepperCore, DcmStepperParams, solve_dcm_step};
pub use footstep::{PlanarFootstep, ProblemAParams, StepWindows};
pub use modifier::{FootTrajectoryModifier, ModifierParams};
pub use newton::{NewtonParams, Solution, SolveStatus, minimize};
pub use optimizer::{FootstepOptimizer, FootstepOptimizerCore, OptimizerParams};

use crate::signals::Foot;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// The 50 Hz result Γ (6.32) with what the 1 kHz modifier needs to apply it and the
/// optimiser's diagnostics. Directions `[x, y]` are in the frame `T` of the step
/// (`origin_yaw_rad` is its heading in the planning frame). No field is ever NaN.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FootModification {
    /// False: no modification (no swing planned, or the solve failed and nothing was held).
    pub valid: bool,
    /// Counts solves (a new value means "replan").
    pub sequence: u64,
    /// Logical time of the solve, s.
    pub time_s: f64,
    /// Step whose swing is modified, its swing foot, lift-off and touch-down, s.
    pub step_index: u64,
    pub swing_foot: Foot,
    pub lift_off_s: f64,
    pub touch_down_s: f64,
    /// Heading of `T` in the planning frame, rad.
    pub origin_yaw_rad: f64,
    /// `[ΔL_x, ΔL_y]` in `T`, m.
    pub dl_m: [f64; 2],
    /// How much earlier than `touch_down_s` the swing foot is to land, s (≥ 0; 0: the planned
    /// timing). The step-timing adaptation of Problem A (`FootstepOptimizer`, `step_timing`)
    /// and the DCM peer set it; `FootTrajectoryModifier` lands the foot at
    /// `touch_down_s − touch_down_advance_s` on `L_id + ΔL`.
    pub touch_down_advance_s: f64,
    /// `[Δc_φx, Δc_φy]` (6.28), (6.29).
    pub dc_phi: [f64; 2],
    /// First term of (6.31), m (the modifier adds `Δz_st` of (6.30)).
    pub dz_sw_geometric_m: f64,
    /// Predicted inclination at `t1`, `[φx, φy]` (stabilisation convention), rad.
    pub predicted_inclination_t1_rad: [f64; 2],
    /// Cost at the heuristic guess and at the result, `[sagittal, lateral]`.
    pub cost0: [f64; 2],
    pub cost: [f64; 2],
    /// Newton iterations and cost evaluations, `[sagittal, lateral]`.
    pub iterations: [u32; 2],
    pub evaluations: [u32; 2],
    /// The prediction with the result still falls (`|φ|` beyond the limit before `t2`).
    pub fall_predicted: bool,
    /// A plane's solve failed; the previous value of that plane was kept.
    pub fault: bool,
}
gaitflow_framework::impl_signal!(FootModification, "gaitflow::FootModification");

impl FootModification {
    /// Sets the geometric part of Γ, `Δc_φ` (6.28), (6.29) and the first term of (6.31), from
    /// `predicted_inclination_t1_rad` and the current `dl_m`, for the step of `w`: the ideal
    /// step `L_id` is the swing foot's landing point relative to the stance foot in `T` at
    /// `t1`. A non-finite result leaves both unchanged and sets `fault`.
    pub fn compensate_inclination(&mut self, motion: &crate::signals::PlannedMotion, w: &footstep::StepWindows) {
        let (s1, _) = motion.local_sample_at(w.t1_s);
        let sw = w.swing_foot.min(1);
        let l = s1.feet[sw].p - s1.feet[1 - sw].p;
        let c = inclination::compensation(self.predicted_inclination_t1_rad, [0.0, 0.0], [l[0], l[1]], self.dl_m);
        if [c.dc_phi_x, c.dc_phi_y, c.dz_sw_geometric_m].iter().all(|v| v.is_finite()) {
            self.dc_phi = [c.dc_phi_x, c.dc_phi_y];
            self.dz_sw_geometric_m = c.dz_sw_geometric_m;
        } else {
            self.fault = true;
        }
    }
}

/// Running count of modified steps (the adapters' `modifications` output, read by
/// `WalkingMonitor.footstep_modifications`): a step counts once, the first time its `|ΔL|`
/// exceeds the threshold.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ModifiedStepCounter {
    counted_step: Option<u64>,
    count: u64,
}

impl ModifiedStepCounter {
    /// Observes one result for `step_index`.
    pub fn observe(&mut self, step_index: u64, dl_m: [f64; 2], threshold_m: f64) {
        if dl_m[0].hypot(dl_m[1]) > threshold_m && self.counted_step != Some(step_index) {
            self.counted_step = Some(step_index);
            self.count += 1;
        }
    }

    /// Steps counted so far.
    pub fn count(&self) -> u64 {
        self.count
    }
}

/// Foot position offsets handed to the pattern generator (module doc), planning frame, m:
/// horizontal; `z` is 0 except for a foot landed early by the step timing
/// (`FootTrajectoryModifier`, "Early landing"), whose height the pattern generator then takes
/// over too.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FootholdOffset {
    pub feet_m: [Vector3<f64>; 2],
}
gaitflow_framework::impl_signal!(FootholdOffset, "gaitflow::FootholdOffset");

/// Samples of the input trajectory `u` carried by a [`CogModification`] (at the optimiser's
/// grid step; 16 × 4 ms = 64 ms, enough for the 20 ms the 1 kHz side applies one solution plus
/// the 20 ms logical delay and a missed call).
pub const COG_U_LEN: usize = 16;

/// The 50 Hz Problem B result for the 1 kHz [`CogTrajectoryModifier`]: the beginning of the
/// optimised CoG acceleration input `u(τ)`, `τ = t − t_a` (6.82), per direction in the step
/// frame `T`, and the footstep parameter. No field is ever NaN.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CogModification {
    /// False: nothing to apply (the 1 kHz side then integrates `u = 0`).
    pub valid: bool,
    /// Counts solves.
    pub sequence: u64,
    /// Start of the horizon `t_a` (logical time of the solve), s.
    pub time_s: f64,
    /// Grid step of `u`, s.
    pub dt_s: f64,
    /// Heading of `T` in the planning frame, rad.
    pub origin_yaw_rad: f64,
    /// `[u_x, u_y]` (in `T`), `u[d][i]` on `[t_a + i Δt, t_a + (i + 1) Δt)`, m/s².
    pub u: [[f64; COG_U_LEN]; 2],
    /// Footstep parameter `[p_x, p_y]` = `ΔL` (section 6.5.4), m.
    pub p_m: [f64; 2],
    /// `J_B` after the iterations, iterations and cost evaluations, `[x, y]`.
    pub cost: [f64; 2],
    pub iterations: [u32; 2],
    pub evaluations: [u32; 2],
    /// A direction's solve failed; its previous solution (shifted) was kept.
    pub fault: bool,
}
gaitflow_framework::impl_signal!(CogModification, "gaitflow::CogModification");

/// Registers the adaptation block kinds and signal types.
pub fn register(r: &mut gaitflow_framework::Registry) {
    r.add_signal::<FootModification>().add_signal::<FootholdOffset>().add_signal::<CogModification>();
    r.add::<FootstepOptimizer>().add::<FootTrajectoryModifier>().add::<CapturePointStepper>().add::<DcmStepper>();
    r.add::<CogOptimizerMpc>().add::<CogTrajectoryModifier>();
}

#[cfg(test)]
mod yaw_invariance;
