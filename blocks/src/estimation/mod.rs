//! State estimation (thesis chapter 5): estimators of the upper-body inclination `[φx, φy]`
//! and its rate `[φ̇x, φ̇y]` from the IMU and, for the model-based ones, the foot force/torque
//! sensors and the joint encoders.
//!
//! | file | algorithm | block kind |
//! |---|---|---|
//! | [`passthrough`] | the raw IMU signals (no filter) | `PassThrough` |
//! | [`butterworth`] | 2nd-order Butterworth low-pass on the rates ("Simple", section 5.5.2) | `Butterworth` |
//! | [`zmp`] | ZMP from both feet's wrenches in world coordinates (5.31)–(5.32) | `FootZmp` |
//! | [`lipm_kf`] | LIPM Kalman filter with external force state (5.28)–(5.30), CoG measurement (5.33)–(5.34) | `LipmKalman` |
//! | [`kinematics`] | leg odometry shared by `FootZmp` and `LipmKalman` (plain Rust, no block) | — |
//! | [`ekf`] | EKF on the two-DoF model (4.19) without feedback control, external-force state, divergence guard (5.8)–(5.19) | `Ekf` |
//! | [`ekf_model`] | its process model: regularised contacts, `J_b` force, `ΔT` input, dual-number Jacobian (5.13)–(5.15), (5.26) (plain Rust) | — |
//! | [`model_error`] | model-error compensation `ΔT` from the inverse dynamics of the planned motion, DT1 (5.24)–(5.27) | `ModelErrorCompensation` |
//! | [`observability`] | rank test of the nonlinear observability matrix (5.20)–(5.23) (plain Rust) | — |
//!
//! The inclination estimators (`PassThrough`, `Butterworth`, `LipmKalman`) share their port
//! names, so a graph swaps them with one `--set blocks.est.kind=...`: inputs
//! `inclination_rad`, `inclination_rate_rad_per_s` (Vector2, IMU) and the optional inputs
//! `feet` (`gaitflow::FootWrenches`, measured at the sole points, world-aligned), `theta`,
//! `theta_dot` (motor encoders, 24-vectors; joint = θ / gear ratio), `w_d`
//! (`gaitflow::TaskSpaceSample`, the planned task space, e.g. `sampler.w_d`: its heading turns
//! the leg odometry of the model-based estimators into the world axes; default heading 0);
//! outputs
//! `estimated_inclination_rad`, `estimated_inclination_rate_rad_per_s` (Vector2) and `fault`
//! (bool). (The framework keeps inputs and outputs in one port namespace, so the outputs
//! cannot reuse the input names.)
//! The blocks that do not need the optional inputs declare them anyway and ignore them;
//! `LipmKalman` without them sees unloaded feet and stays in its Butterworth fallback.
//! `Ekf` has the same ports plus the optional inputs `acceleration_m_per_s2` (IMU),
//! `w_mod` (the previous tick's task space of the local control) and `model_error_nm`; without
//! `w_mod` it stays in its Butterworth fallback. `graphs/ablation/estimator_ekf.ron` wires them.
//!
//! Frames (thesis 3.2.4, 4.5): the inclinations `[φx, φy]` and their rates, in and out, are
//! body-frame quantities (invariant under a yaw of the scene); `feet` and `w_d`/`w_mod` are in
//! the planning frame `P`; the planar filters (`Ekf`'s x/y models, the inclination corrections
//! of `LipmKalman`) work in the heading frame `H` = `P` rotated by the planned heading. Each
//! block's doc lists its outputs' frames; `yaw_invariance.rs` tests them.
//! No estimator allocates in `step()`; none outputs a NaN (the last good value is held and
//! `fault` raised).

pub mod butterworth;
pub mod ekf;
pub mod ekf_model;
pub mod kinematics;
pub mod lipm_kf;
pub mod model_error;
pub mod observability;
pub mod passthrough;
pub mod zmp;

pub use butterworth::{Butterworth, Butterworth2, ButterworthParams};
pub use ekf::{Ekf, EkfFilter, EkfParams};
pub use ekf_model::{AxisInput, Dual5, EkfModel};
pub use kinematics::{LegOdometry, OdometrySample};
pub use lipm_kf::{LipmKalman, LipmKalmanFilter, LipmKalmanParams};
pub use model_error::{ModelErrorCompensation, ModelErrorParams};
pub use passthrough::PassThrough;
pub use zmp::{FootZmp, zmp_from_wrenches};

use crate::local::{FootWrenches, JointVector};
use crate::signals::TaskSpaceSample;
use gaitflow_framework::prelude::*;

/// Registers the estimation block kinds.
pub fn register(r: &mut gaitflow_framework::Registry) {
    r.add::<PassThrough>().add::<Butterworth>().add::<FootZmp>().add::<LipmKalman>();
    r.add::<Ekf>().add::<ModelErrorCompensation>();
}

/// The optional inputs every inclination estimator declares (module doc), so that the kinds
/// can be swapped in one graph. Returns `(feet, theta, theta_dot, w_d)`.
pub(crate) fn aux_inputs(b: &mut Build<'_>) -> AuxInputs {
    (
        b.input_or("feet", FootWrenches::default(), "measured foot wrenches at the sole points, world-aligned"),
        b.input_or("theta", JointVector::zeros(), "motor encoder angles θ, rad (joint = θ / gear ratio)"),
        b.input_or("theta_dot", JointVector::zeros(), "motor encoder rates θ̇, rad/s"),
        b.input_or("w_d", TaskSpaceSample::default(), W_D_DOC),
    )
}

/// The optional inputs of [`aux_inputs`]: `(feet, theta, theta_dot, w_d)`.
pub(crate) type AuxInputs = (In<FootWrenches>, In<JointVector>, In<JointVector>, In<TaskSpaceSample>);

/// Doc of the optional `w_d` input (module doc).
pub(crate) const W_D_DOC: &str =
    "planned task space (sampler.w_d): its heading ψ = pos.body_orient_rad.z turns the leg odometry into the world axes (default 0)";

/// The planned heading `ψ` and its rate `ψ̇` of a task-space target (`body_orient_rad.z` of
/// its position and velocity), `(0, 0)` where not finite.
pub(crate) fn planned_heading(w: &TaskSpaceSample) -> (f64, f64) {
    let (psi, rate) = (w.pos.body_orient_rad.z, w.vel.body_orient_rad.z);
    if psi.is_finite() && rate.is_finite() { (psi, rate) } else { (0.0, 0.0) }
}

/// `Ok` if `v` is finite and positive, else an error naming the parameter (shared by the
/// filters' parameter checks).
pub(crate) fn positive(name: &str, v: f64) -> Result<(), String> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(format!("{name}: expected a finite value > 0, found {v}")) }
}

/// [`positive`] for every entry of `values`, named `name[i]`.
pub(crate) fn all_positive(name: &str, values: &[f64]) -> Result<(), String> {
    values.iter().enumerate().try_for_each(|(i, v)| positive(&format!("{name}[{i}]"), *v))
}

/// `true` if both components are finite.
pub(crate) fn finite2(v: &nalgebra::Vector2<f64>) -> bool {
    v.x.is_finite() && v.y.is_finite()
}

#[cfg(test)]
mod yaw_invariance;
