//! Joint servo model: the cascaded position/velocity loop of LOLA's joint controllers
//! (thesis section 3.3.3, Figure 3.5) reduced to joint level, with reflected motor inertia,
//! folded implicitly into the ABA, saturated at the URDF effort limit, with the commanded
//! velocity limited to the URDF velocity limit (Table 3.1 top speeds).
//!
//! # Servo law and its tracking error (section 3.3.3)
//!
//! The position loop is a P controller `G_p` producing a velocity command with velocity
//! feedforward, `v_cmd = q̇_ff + G_p (q_d − q)`; the velocity loop acts on it with the gain
//! `D_v`; a viscous drag `b` (gear friction, back-EMF) is *not* removed by the velocity loop:
//!
//! `τ = D_v (v_cmd − q̇) − b q̇ + τ_ff = K (q_d − q) + D_ff q̇_ff − D q̇ + τ_ff`,
//!
//! with `K = D_v G_p`, `D = D_v + b`, `D_ff = D_v` ([`ServoParams`] keeps `K`, `D`, `D_ff`
//! separately). On a steady ramp `q̇ = q̇_d`, `q̈ = 0`, no load, the error `e = q_d − q`
//! solves `0 = K e + D_ff q̇_ff − D q̇_d`, so with `q̇_ff = (1 + k) q̇_d`
//!
//! `e = q̇_d (D − (1 + k) D_v)/K = q̇_d (b/D_v − k)/G_p`.
//!
//! Plain velocity feedforward (`k = 0`) gives `e = k_e q̇_d` with `k_e = b/(D_v G_p)`: the
//! error grows with the commanded velocity, as measured on LOLA (Figure 3.10, (3.11)-(3.12),
//! `k_e ≈ 0.005 s`). It vanishes for `k = b/D_v = k_e G_p`, i.e. the feedforward filter
//! `Ĝ_e = 1 + k_e G_p` of (3.13): with the thesis's `G_p = 250 1/s`, `Ĝ_e = 2.25`, and the
//! learned `k_rl ≈ 1.25–1.3` (Figure 3.12). LOLA defaults: `G_p = 250 1/s`,
//! `D_v = 400 N m s/rad` (so `K = D_v G_p = 10⁵ N m/rad`), `b = k_e G_p D_v = 500 N m s/rad`,
//! `D = 900 N m s/rad`. `D_v` is an estimate: the thesis finds LOLA's tracking error "directly
//! related to the joint velocity" (Figure 3.10), i.e. the load error `τ/K` is small (LOLA's
//! velocity loop is a PI whose integrator removes it). This model has no integrator, so `K`
//! must be stiff: with `K = 3·10⁴ N m/rad` the stance-leg load error kept the learned hip
//! feedforward from reducing the tracking error by more than 65–75 %; with `10⁵` it reaches
//! the thesis's ≈ 90 % (`graphs/ablation/feedforward_learning.ron`). The rotor of each drive adds
//! the reflected inertia `I_m = J_rotor N²` (gear ratio `N`) to the joint:
//! `(M + diag(I_m)) ν̇ + h = τ` (the gyroscopic coupling of the rotors is neglected).
//!
//! Velocity limit: the URDF's `limits.velocity` is the joint's top speed `v_max` (Table 3.1).
//! The velocity command is clamped so that the joint itself is limited to it: a clamped
//! command `v_c` gives `τ = D_ff v_c − D q̇ + τ_ff`, which settles (unloaded) at
//! `q̇ = D_ff v_c / D`, so `v_cmd` is clamped to `±v_max D / D_ff` (only for servos with a
//! velocity loop, `D_ff > 0`; `G_p = K/D_ff`; `D/D_ff = 2.25` for LOLA's defaults, the same
//! factor as the feedforward filter `Ĝ_e` of (3.13)). Clamping the command itself at `v_max`
//! held the joint to `v_max D_ff / D` — 4.7 rad/s for the knee's 10.68 rad/s — and the swing
//! knee of 0.6 m steps in 0.8 s (planned peak 7.7 rad/s, commanded 2.25 times that) lagged
//! 0.12 rad at touch-down. When clamped the position term is constant:
//! `τ = D_ff (±v_max D / D_ff) − D q̇ + τ_ff`.
//!
//! # Implicit form (derivation)
//!
//! The step is semi-implicit Euler: `q̇⁺ = q̇ + h q̈`, `q⁺ = q + h q̇⁺`. Evaluating the law at
//! the *end* of the step (backward Euler for the spring–damper) gives
//!
//! `τ = K (q_d − q − h q̇ − h² q̈) + D_ff q̇_ff − D (q̇ + h q̈) + τ_ff = τ_0 − (h D + h² K) q̈`,
//!
//! `τ_0 = K (q_d − q − h q̇) + D_ff q̇_ff − D q̇ + τ_ff`,
//!
//! i.e. the known part `τ_0` is the joint torque input of the ABA, and the term proportional
//! to `q̈` moves to the left-hand side as a joint-space inertia: the ABA's
//! `D_i ← S_iᵀ I^A_i S_i + I_m + h D + h² K`. For a single joint of inertia `I` this is
//! the backward-Euler discretisation of `I q̈ = −K q − D q̇`, stable for every `h, K, D ≥ 0`.
//! The velocity clamp is decided on `v_cmd` at `q + h q̇`; clamped, the implicit term is `h D`.
//!
//! Saturation: a joint with `|τ_0| > τ_max` gets the constant torque `±τ_max` and no implicit
//! terms; after the solve the applied torque `τ_0 − (hD + h²K) q̈` of every other joint is
//! checked and, if it exceeds `τ_max`, that joint is saturated too and the ABA is re-solved
//! (a few rounds at most; see [`crate::sim::Simulator::step`]).
//!
//! # Joint limits (hard stops)
//!
//! Beyond a URDF position limit a stiff one-sided spring–damper acts, independent of the
//! servo (it is the mechanical end stop): `τ_l = K_l (q_lim − q) − D_l q̇`, implicit exactly
//! like the servo (`τ_l0 = K_l (q_lim − q − h q̇) − D_l q̇`, diagonal `h D_l + h² K_l`),
//! active when the predicted `q + h q̇` is beyond the limit and released (re-solve) if it
//! would pull the joint outwards. [`LIMIT_STIFFNESS_NM_PER_RAD`] `= 10⁶ N m/rad`: the largest
//! LOLA peak load (378 N m, knee) then deflects the stop by 0.4 mrad, and implicitness keeps
//! it stable on the lightest link; [`LIMIT_DAMPING_NMS_PER_RAD`] `= 2·10³ N m s/rad` is about
//! critical (`2 sqrt(K_l I)`) for a 1 kg m² leg and over-damped (no bounce) for lighter links.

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

/// Per-joint servo parameters (joint index order); law in the module doc.
#[derive(Clone, Debug, PartialEq)]
pub struct ServoParams {
    /// Position gain `K = D_v G_p` \[N m/rad\].
    pub stiffness_nm_per_rad: Vec<f64>,
    /// Total velocity damping `D = D_v + b` \[N m s/rad\].
    pub damping_nms_per_rad: Vec<f64>,
    /// Velocity feedforward gain `D_ff = D_v` on `q̇_ff` \[N m s/rad\] (0: no velocity loop,
    /// no velocity limit).
    pub feedforward_nms_per_rad: Vec<f64>,
    /// Reflected motor inertia `I_m = J_rotor N²` \[kg m²\] (also present with the servo off).
    pub motor_inertia_kgm2: Vec<f64>,
    /// Torque limit `τ_max` \[N m\] (URDF effort limit = Table 3.1 peak load).
    pub effort_limit_nm: Vec<f64>,
    /// Top speed of the joint \[rad/s\] (URDF velocity limit = Table 3.1 top speed;
    /// `f64::INFINITY` for none); the command is clamped at `v_max D / D_ff` (module doc).
    pub velocity_limit_rad_per_s: Vec<f64>,
}

/// Position-loop gain `G_p` of LOLA's joint controllers \[1/s\] (section 3.3.3).
pub const LOLA_POSITION_GAIN_PER_S: f64 = 250.0;
/// Tracking-error gain `k_e` of (3.12) under plain velocity feedforward \[s\].
pub const LOLA_TRACKING_ERROR_GAIN_S: f64 = 0.005;
/// Velocity-loop gain `D_v` \[N m s/rad\] (an estimate, `K = D_v G_p = 10⁵ N m/rad`; see the
/// module doc).
pub const LOLA_VELOCITY_GAIN_NMS_PER_RAD: f64 = 400.0;
/// Default position gain for LOLA `K = D_v G_p` \[N m/rad\]: stiff position control (1 mrad
/// costs 30 N m).
pub const LOLA_STIFFNESS_NM_PER_RAD: f64 = LOLA_VELOCITY_GAIN_NMS_PER_RAD * LOLA_POSITION_GAIN_PER_S;
/// Viscous drag not removed by the velocity loop, `b = k_e G_p D_v` \[N m s/rad\].
pub const LOLA_DRAG_NMS_PER_RAD: f64 = LOLA_TRACKING_ERROR_GAIN_S * LOLA_POSITION_GAIN_PER_S * LOLA_VELOCITY_GAIN_NMS_PER_RAD;
/// Default total damping for LOLA `D = D_v + b` \[N m s/rad\].
pub const LOLA_DAMPING_NMS_PER_RAD: f64 = LOLA_VELOCITY_GAIN_NMS_PER_RAD + LOLA_DRAG_NMS_PER_RAD;
/// Joint end-stop stiffness `K_l` \[N m/rad\] (module doc).
pub const LIMIT_STIFFNESS_NM_PER_RAD: f64 = 1.0e6;
/// Joint end-stop damping `D_l` \[N m s/rad\] (module doc).
pub const LIMIT_DAMPING_NMS_PER_RAD: f64 = 2.0e3;

impl ServoParams {
    /// LOLA defaults: `K` = [`LOLA_STIFFNESS_NM_PER_RAD`], `D` = [`LOLA_DAMPING_NMS_PER_RAD`],
    /// `D_ff` = [`LOLA_VELOCITY_GAIN_NMS_PER_RAD`], `I_m = ROTOR_INERTIA_KGM2 · N²` with
    /// [`lola_gear_ratio`], `τ_max` and the velocity limit from the URDF.
    pub fn lola(model: &Model) -> Self {
        let mut s = Self::uniform(model, LOLA_STIFFNESS_NM_PER_RAD, LOLA_DAMPING_NMS_PER_RAD, |name| {
            ROTOR_INERTIA_KGM2 * lola_gear_ratio(name).powi(2)
        });
        s.feedforward_nms_per_rad.iter_mut().for_each(|d| *d = LOLA_VELOCITY_GAIN_NMS_PER_RAD);
        s
    }

    /// The same gains for every joint (`D_ff = D`: a plain PD with velocity feedforward whose
    /// steady ramp error is zero), motor inertia from `motor_inertia(joint name)`, effort and
    /// velocity limits from the URDF.
    pub fn uniform(model: &Model, k: f64, d: f64, motor_inertia: impl Fn(&str) -> f64) -> Self {
        let n = model.n_joints();
        Self {
            stiffness_nm_per_rad: vec![k; n],
            damping_nms_per_rad: vec![d; n],
            feedforward_nms_per_rad: vec![d; n],
            motor_inertia_kgm2: model.joints().iter().map(|j| motor_inertia(&j.name)).collect(),
            effort_limit_nm: model.joints().iter().map(|j| j.limits.effort).collect(),
            velocity_limit_rad_per_s: model
                .joints()
                .iter()
                .map(|j| if j.limits.velocity > 0.0 { j.limits.velocity } else { f64::INFINITY })
                .collect(),
        }
    }

    /// Checks lengths and signs.
    pub fn check(&self, model: &Model) -> Result<(), SimError> {
        let n = model.n_joints();
        for (what, v) in [
            ("servo stiffness", &self.stiffness_nm_per_rad),
            ("servo damping", &self.damping_nms_per_rad),
            ("servo velocity feedforward gain", &self.feedforward_nms_per_rad),
            ("motor inertia", &self.motor_inertia_kgm2),
            ("effort limit", &self.effort_limit_nm),
            ("velocity limit", &self.velocity_limit_rad_per_s),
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
