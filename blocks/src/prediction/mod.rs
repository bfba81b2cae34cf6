//! Prediction models for real-time control (thesis chapter 4, section 4.3) as plain Rust.
//!
//! The models predict the slow, unactuated error dynamics of the position-controlled robot
//! under its planned motion: the inclination `φ` and the vertical translation `z` between the
//! robot's frame `T` and the ground (4.3.1), with the planned body and foot trajectories
//! assumed perfectly tracked in `T`, unilateral compliant foot contacts and the effect of the
//! inertial stabilisation and force control included.
//!
//! | file | what | equations |
//! |---|---|---|
//! | [`input`] | planned motion of one [`Plane`] on the integration grid, reused buffer | 6.4.1, (4.6), (4.9) |
//! | [`params`] | masses, contact stiffness/damping, gains (thesis values, estimates marked) | 4.3.1, 4.3.6, Fig. 4.16 |
//! | [`eom`] | mass matrix and bias forces of the three-mass two-DoF model | (4.7)–(4.9), (4.14), (4.15) |
//! | [`full`] | full controlled model: toe/heel contacts, foot angles `α` by PD + force control | (4.10)–(4.19) |
//! | [`reduced`] | reduced controlled model: point feet, saturated `T_stab`, `2 k_c`, `2 d_c` | (4.20)–(4.24) |
//! | [`lipm`] | LIPM and PD-controlled saturated LIPM baselines | (4.5), (4.35) |
//! | [`integrate`] | explicit Euler, RK 2(3) Bogacki–Shampine, the setups of Table 4.2, fall detection | 4.3.5, (4.32) |
//! | [`gradient`] | analytic Jacobians of the reduced and full models (state, CoG, footstep), Euler sensitivities | (4.42)–(4.55), App. B |
//! | [`init`] | initial `z(t0)` from the static contact equilibrium | Algorithm 1, (4.33), (4.34) |
//! | [`predictor`] | block `Predictor`: estimated state + planned motion → predicted φ summary, fall flag | 4.3.6 |
//!
//! Data flow of one prediction: a [`PlannedMotion`](crate::signals::PlannedMotion) →
//! [`PredictionInput::fill_from`] (grid of the integrator, plane projection, moment limits)
//! → [`init::init_reduced`] / [`init::init_full`] with the measured `φ(t0)`, `φ̇(t0)` →
//! [`integrate::predict`] with a model's `system(&input)` → a [`Trajectory`] on the output grid
//! and a [`PredictionReport`] (fall flag, cause and time, largest `|φ|`, step counts). Nothing
//! allocates once the input and trajectory buffers have the capacity of the longest horizon.
//!
//! The planar models are written for the x–z plane; the y–z plane is the same model with `x`
//! replaced by `y` ([`Plane::Lateral`]), which the input stage does (sign conventions in
//! [`input`]). Deviations from the printed equations and resolved ambiguities are listed in
//! each file's doc (notably the sign of `m̄x z̈` in (4.14), see [`eom`]).

//! Frames: the planned motion arrives in the planning frame `P` and is sampled in the step
//! frame `T` (origin and heading of the stance foot, `PlannedMotion::origin`); the sagittal and
//! lateral models are its x–z and y–z planes. The measured inclinations `[φx, φy]` are
//! body-frame (leans in the sagittal/lateral plane of the upper body's heading) and are used as
//! the planes' angles directly: the upper body's planned heading differs from `T`'s by at most
//! half a step's rotation (the thesis's `T` rotates with the robot, 3.2.4, 4.5), which is
//! neglected. Outputs (`PredictionSummary`, trajectories) are per plane of `T`.

pub mod eom;
pub mod full;
pub mod gradient;
pub mod init;
pub mod input;
pub mod integrate;
pub(crate) mod lanes;
pub mod lipm;
pub mod modification;
pub mod params;
pub mod predictor;
pub mod reduced;
pub mod score;
pub mod spatial;

pub use full::FullModel;
pub use init::{InitReport, algorithm1, init_full, init_reduced};
pub use input::{PlanarKin, PlanarSample, Plane, PredictionInput, SoleSpan};
pub use integrate::{FallCause, FallCriteria, InputGrid, Integrator, IntegratorSetup, OdeSystem, PredictionReport, Trajectory, predict};
pub use lipm::{Lipm, LipmVariant};
pub use params::{ModelParams, Saturation};
pub use predictor::{PredictionSummary, Predictor, PredictorModel, PredictorParams};
pub use reduced::{ReducedModel, ReducedRow, ReducedRows};
pub use score::{PredictionScore, PredictionScoreCore, PredictionScoreParams};

/// Registers the prediction block kinds and their signal types.
pub fn register(r: &mut gaitflow_framework::Registry) {
    r.add_signal::<PredictionSummary>();
    r.add::<Predictor>();
    r.add::<PredictionScore>();
}

#[cfg(test)]
mod yaw_invariance;
