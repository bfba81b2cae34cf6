//! Joint servo model: PD + velocity feedforward on `(q_d, q̇_d)` with reflected motor
//! inertia, folded implicitly into the ABA and saturated at the URDF effort limit
//! (thesis section 3.3.3 for the joint control loop, Table 3.1 for the gear ratios and peak
//! loads; the peak loads are the URDF effort limits).
//!
//! # Servo law
//!
//! `τ = K (q_d − q) + D (q̇_d − q̇) + τ_ff`, clamped to `[−τ_max, τ_max]`; the `D q̇_d` part is
//! the velocity feedforward. The rotor of each drive adds the reflected inertia
//! `I_m = J_rotor N²` (gear ratio `N`) to the joint: `(M + diag(I_m)) ν̇ + h = τ` (the
//! gyroscopic coupling of the rotors is neglected).
//!
//! # Implicit form (derivation)
//!
//! The step is semi-implicit Euler: `q̇⁺ = q̇ + h q̈`, `q⁺ = q + h q̇⁺`. Evaluating the PD law at
//! the *end* of the step (backward Euler for the spring–damper) gives
//!
//! `τ = K (q_d − q − h q̇ − h² q̈) + D (q̇_d − q̇ − h q̈) + τ_ff = τ_0 − (h D + h² K) q̈`,
//!
//! `τ_0 = K (q_d − q − h q̇) + D (q̇_d − q̇) + τ_ff`,
//!
//! i.e. the known part `τ_0` is the joint torque input of the ABA, and the term proportional
//! to `q̈` moves to the left-hand side as a joint-space inertia: the ABA's
//! `D_i ← S_iᵀ I^A_i S_i + I_m + h D + h² K`. For a single joint of inertia `I` this is
//! the backward-Euler discretisation of `I q̈ = −K q − D q̇`, stable for every `h, K, D ≥ 0`.
//!
//! Saturation: a joint with `|τ_0| > τ_max` gets the constant torque `±τ_max` and no implicit
//! terms; after the solve the applied torque `τ_0 − (hD + h²K) q̈` of every other joint is
//! checked and, if it exceeds `τ_max`, that joint is saturated too and the ABA is re-solved
//! (a few rounds at most; see [`crate::sim::Simulator::step`]).

use super::SimError;
use crate::model::Model;

/// Rotor inertia of the LOLA drives, motor side \[kg m²\]: an ESTIMATE (not in the thesis) for
/// the brushless motors of Table 3.1 (order 1e-5 kg m²).
pub const ROTOR_INERTIA_KGM2: f64 = 1.0e-5;

/// Gear ratio of a LOLA joint by name (Table 3.1: hip flexion 50, knee ≤ 72, ankle ≤ 70, all
/// others 100).
pub fn lola_gear_ratio(joint_name: &str) -> f64 {
    if joint_name.ends_with("hip_flex") {
        50.0
    } else if joint_name.ends_with("knee") {
        72.0
    } else if joint_name.contains("ankle") {
        70.0
    } else {
        100.0
    }
}

/// Per-joint servo parameters (joint index order).
#[derive(Clone, Debug, PartialEq)]
pub struct ServoParams {
    /// Position gain `K` \[N m/rad\].
    pub stiffness_nm_per_rad: Vec<f64>,
    /// Velocity gain `D` \[N m s/rad\].
    pub damping_nms_per_rad: Vec<f64>,
    /// Reflected motor inertia `I_m = J_rotor N²` \[kg m²\] (also present with the servo off).
    pub motor_inertia_kgm2: Vec<f64>,
    /// Torque limit `τ_max` \[N m\] (URDF effort limit = Table 3.1 peak load).
    pub effort_limit_nm: Vec<f64>,
}

/// Default position gain for LOLA \[N m/rad\]: stiff position control (1 mrad costs 30 N m).
pub const LOLA_STIFFNESS_NM_PER_RAD: f64 = 3.0e4;
/// Default velocity gain for LOLA \[N m s/rad\].
pub const LOLA_DAMPING_NMS_PER_RAD: f64 = 300.0;

impl ServoParams {
    /// LOLA defaults: `K` = [`LOLA_STIFFNESS_NM_PER_RAD`], `D` = [`LOLA_DAMPING_NMS_PER_RAD`],
    /// `I_m = ROTOR_INERTIA_KGM2 · N²` with [`lola_gear_ratio`], `τ_max` from the URDF.
    pub fn lola(model: &Model) -> Self {
        Self::uniform(model, LOLA_STIFFNESS_NM_PER_RAD, LOLA_DAMPING_NMS_PER_RAD, |name| ROTOR_INERTIA_KGM2 * lola_gear_ratio(name).powi(2))
    }

    /// The same gains for every joint, motor inertia from `motor_inertia(joint name)`.
    pub fn uniform(model: &Model, k: f64, d: f64, motor_inertia: impl Fn(&str) -> f64) -> Self {
        let n = model.n_joints();
        Self {
            stiffness_nm_per_rad: vec![k; n],
            damping_nms_per_rad: vec![d; n],
            motor_inertia_kgm2: model.joints().iter().map(|j| motor_inertia(&j.name)).collect(),
            effort_limit_nm: model.joints().iter().map(|j| j.limits.effort).collect(),
        }
    }

    /// Checks lengths and signs.
    pub fn check(&self, model: &Model) -> Result<(), SimError> {
        let n = model.n_joints();
        for (what, v) in [
            ("servo stiffness", &self.stiffness_nm_per_rad),
            ("servo damping", &self.damping_nms_per_rad),
            ("motor inertia", &self.motor_inertia_kgm2),
            ("effort limit", &self.effort_limit_nm),
        ] {
            if v.len() != n {
                return Err(SimError::Dimension { what, expected: n, found: v.len() });
            }
            if let Some(k) = v.iter().position(|x| x.is_nan() || *x < 0.0) {
                return Err(SimError::InvalidParameter {
                    what: format!("{what} of joint `{}`", model.joints()[k].name),
                    problem: format!("must be >= 0, found {}", v[k]),
                });
            }
        }
        Ok(())
    }
}
