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
//!
//! The inclination estimators (`PassThrough`, `Butterworth`, `LipmKalman`) share their port
//! names, so a graph swaps them with one `--set blocks.est.kind=...`: inputs
//! `inclination_rad`, `inclination_rate_rad_per_s` (Vector2, IMU) and the optional inputs
//! `feet` (`gaitflow::FootWrenches`, measured at the sole points, world-aligned), `theta`,
//! `theta_dot` (motor encoders, 24-vectors; joint = θ / gear ratio); outputs
//! `estimated_inclination_rad`, `estimated_inclination_rate_rad_per_s` (Vector2) and `fault`
//! (bool). (The framework keeps inputs and outputs in one port namespace, so the outputs
//! cannot reuse the input names.)
//! The blocks that do not need the optional inputs declare them anyway and ignore them;
//! `LipmKalman` without them sees unloaded feet and stays in its Butterworth fallback.
//! No estimator allocates in `step()`; none outputs a NaN (the last good value is held and
//! `fault` raised).

pub mod butterworth;
pub mod kinematics;
pub mod lipm_kf;
pub mod passthrough;
pub mod zmp;

pub use butterworth::{Butterworth, Butterworth2, ButterworthParams};
pub use kinematics::{LegOdometry, OdometrySample};
pub use lipm_kf::{LipmKalman, LipmKalmanFilter, LipmKalmanParams};
pub use passthrough::PassThrough;
pub use zmp::{FootZmp, zmp_from_wrenches};

use crate::local::{FootWrenches, JointVector};
use gaitflow_framework::prelude::*;

/// Registers the estimation block kinds.
pub fn register(r: &mut gaitflow_framework::Registry) {
    r.add::<PassThrough>().add::<Butterworth>().add::<FootZmp>().add::<LipmKalman>();
}

/// The optional inputs every inclination estimator declares (module doc), so that the kinds
/// can be swapped in one graph. Returns `(feet, theta, theta_dot)`.
pub(crate) fn aux_inputs(b: &mut Build<'_>) -> (In<FootWrenches>, In<JointVector>, In<JointVector>) {
    (
        b.input_or("feet", FootWrenches::default(), "measured foot wrenches at the sole points, world-aligned"),
        b.input_or("theta", JointVector::zeros(), "motor encoder angles θ, rad (joint = θ / gear ratio)"),
        b.input_or("theta_dot", JointVector::zeros(), "motor encoder rates θ̇, rad/s"),
    )
}

/// `true` if both components are finite.
pub(crate) fn finite2(v: &nalgebra::Vector2<f64>) -> bool {
    v.x.is_finite() && v.y.is_finite()
}
