//! Ekf: the extended-Kalman-filter state estimator of thesis section 5.2 — per direction (x and
//! y decoupled) the state `x_f = [z, φ, ż, φ̇, f_ext]` of the two-DoF model (4.19) without its
//! feedback control, driven by the real stabilisation's task space `w_mod` (5.13), with an
//! external horizontal force on the body (5.13)–(5.15) and optionally the model-error moment
//! `ΔT` of section 5.3 (5.26). Process model: [`super::ekf_model`].
//!
//! ```text
//! predict:  x⁻ = x + Δt f_c(x, u_{k−1}),  A = E + Δt ∂f_c/∂x,  P⁻ = A P Aᵀ + Q_f        (5.8), (5.9), (5.15)
//! correct:  y = [z_m, φ_m, ż_m, φ̇_m],  Y = [E₄ 0],  S = Y P⁻ Yᵀ + R_f,  K = P⁻ Yᵀ S⁻¹   (5.10), (5.16)
//!           x = x⁻ + K (y − Y x⁻),  P = (E − K Y) P⁻ (E − K Y)ᵀ + K R_f Kᵀ              (5.11), (5.12) (Joseph form)
//! ```
//!
//! Measurement (5.16)–(5.18): `φ_m`, `φ̇_m` are the IMU inclination and rate (model sign:
//! `φ = −φx` sagittal, `φ = −φy` lateral). The vertical acceleration of the frame `T` is the
//! IMU's world-vertical acceleration `z̈_I = R_20 a_x + R_21 a_y + R_22 a_z − g` (specific
//! force `a` in IMU coordinates, `R_20 = sin φx`, `R_21 = sin φy`, `R_22 = √(1 − R_20² −
//! R_21²)`) minus the part the planned body motion produces in the rotated frame (the second
//! time derivative of `−x_b s_φ + z_b c_φ` at the estimated `φ`, `φ̇` and the model's last `φ̈`;
//! the IMU is taken at the body mass point). It is integrated by the trapezoidal rule anchored
//! at the filter output:
//!
//! ```text
//! ż_m,k+1 = ẑ̇_k + Δt/2 (z̈_m,k + z̈_m,k−1),   z_m,k+1 = ẑ_k + Δt/2 (ż_m,k+1 + ẑ̇_k)        (5.17), (5.18)
//! ```
//!
//! Covariances (5.19), the same in x and y, taken as per-step discrete covariances at 1 kHz in
//! SI units: `Q_f = diag(1e−3, 1e−4, 2e−2, 5e−4, 10)` (m², rad², m²/s², rad²/s², N²),
//! `R_f = diag(1e−2, 5e−4, 5e−2, 0.25)` (m², rad², m²/s², rad²/s²).
//!
//! Foot model: the two contacts per foot and plane (heel/toe, resp. outer/inner edge) stand
//! for the whole sole of the robot. The simulated robot's sole (graphs/robots/lola.urdf) has
//! three rows of two points of `k_c = 1.5e5 N/m` at `x = −0.08, 0.09, 0.16 m` (heel, ball,
//! toe) and `y = ±0.055 m` from the foot reference point; the equivalent pair of contacts has
//! the same vertical stiffness (`k = 3 k_c = 4.5e5 N/m`, `d = 3 d_c = 3000 N s/m` each), the
//! same centre (`sole_offset_m = [0.17/3, 0] m`) and the same rotational stiffness (`2 k
//! (l/2)² = 2 k_c Σ (x_i − x̄)²`: `l = 0.2016 m` sagittal, `l = 0.11 m` lateral). Why it
//! matters: carrying the robot over its ankles, the real sole tilts toe-up by ≈ 2.5 mrad (its
//! centre is 0.057 m ahead of the ankle); the chapter-4 foot (`l = 0.24 m` centred on the
//! reference point, `k_c` per contact) read that tilt as a centre of pressure ≈ 4 cm behind
//! the CoG, a ≈ 20 N·m moment, and `f̂_x` sat at ≈ −20 N while walking undisturbed
//! (push_in_place, estimator_ekf.ron: −20.3 N before a 70 N push, −0.0 N at its peak,
//! −20.7 N after it).
//!
//! The tilt itself must be the real one. `w_mod` carries the *commanded* foot orientation;
//! the joint servos (stiffness `D_v G_p = 1e5 N·m/rad` per joint in the simulator) deflect
//! under the legs' load, the knee by ≈ 0.6 mrad standing, so the real sole is tilted ≈ 0.5
//! mrad less than commanded — which the sole's rotational stiffness (≈ 9e3 N·m/rad per foot)
//! reads as a ≈ 9 N·m moment, and after a push, when the stabilisation loads the ankles, as a
//! spurious force that outlasts the push. With the param `urdf` (the robot model), the block
//! takes the feet's roll and pitch relative to the upper body from the joint encoders instead
//! (forward kinematics of `θ / i`, gear ratios of Table 3.1, the input `theta`); the foot
//! angle rates stay those of `w_mod`. Measured, push_in_place with estimator_ekf.ron, f̂_x
//! before the 70 N push (4.8–5.8 s): −20.3 N with the chapter-4 foot and commanded angles;
//! −9.0 N with the sole model and commanded angles (−4.4 N and −2.1 N with 2× and 4× the
//! servo stiffness: the rest is the servos' compliance); +0.6 N with the sole model and
//! encoder angles (estimator_ekf.ron sets `urdf`), and ∫(f̂_x − f̂_x,before) dt over
//! 5.8–6.6 s = 10.8 N s for the 10 N s push (seeds 1, 2, 5, 7: 10.8–12.0 N s). What remains
//! undisturbed is the IMU's inclination bias, which no model separates from a constant force
//! (seeds 2, 5: −2.8 N, −4.2 N; seed 5 without the bias −0.6 N). tests/estimation.rs asserts
//! it. push_in_place_full.ron keeps the commanded angles (no `urdf`).
//!
//! Input timing: `u_{k−1}` of (5.8) is the `w_mod` of the previous tick. The local control
//! computes `w_mod` after the estimator within a tick, so the graphs feed it through a
//! `UnitDelay` (one tick), which is exactly `u_{k−1}`.
//!
//! Model-error compensation (5.26), param `model_error_compensation`: the input
//! `model_error_nm` (`[ΔT_x, ΔT_y]`, planning-frame moments, from `ModelErrorCompensation`, one
//! control cycle late as in the thesis) is rotated into `H` and enters each plane as the
//! generalised torque `Plane::model_torque` (`ΔT_y` sagittal, `−ΔT_x` lateral, in `H`).
//!
//! Frames: the x and the y filter are the sagittal and the lateral plane of the heading frame
//! `H` (the planning frame `P` rotated by the planned heading `ψ = w_mod.pos.body_orient_rad.z`,
//! thesis 3.2.4, 4.5), in which the IMU inclinations `[φx, φy]` (body-frame, (3.6)–(3.10)) are
//! the plane angles. Inputs: `inclination_rad`, `inclination_rate_rad_per_s`: body frame;
//! `acceleration_m_per_s2`: IMU frame; `w_mod`: `P` (rotated into `H` by
//! [`AxisInput::from_task_space`]); `model_error_nm`: `P` (rotated into `H` by `−ψ`). Outputs:
//! `estimated_inclination*`: body frame; `z_m`, `z_rate_m_per_s`, `trace_p`: per plane of `H`;
//! `external_force_n`: `P` (the `H` estimates rotated back by `ψ`). All rotations are exact
//! at `ψ = 0`.
//!
//! Divergence guard (→ `fault`, fallback output = 10 Hz Butterworth of the IMU rates and the raw
//! inclination): a non-finite input, a stale IMU sample (inclination and rate bit-identical
//! for more than `stale_steps` ticks; the 200 Hz IMU repeats each sample 5 ticks), a
//! non-finite state, `tr P` above `max_trace` → re-initialise at the next sane measurement; a
//! normalised innovation `νᵀ S⁻¹ ν` above `innovation_gate` in either direction (a spike) →
//! the measurement is rejected (prediction only) and after `max_rejected_steps` consecutive
//! rejections the filter re-initialises. Initialisation: `z` at the static contact
//! equilibrium ([`EkfModel::equilibrium_z`]), `φ`, `φ̇` measured, `ż = f_ext = 0`,
//! `P = diag(R_f, initial_force_variance_n2)`; the estimate is output again after
//! `settle_steps` sane steps. Without a valid `w_mod` (before the first pattern) the block
//! outputs the fallback without `fault`. No output is ever NaN.
//!
//! Ports: the shared estimator ports (module `estimation`): inputs `inclination_rad`,
//! `inclination_rate_rad_per_s`, `feet`, `theta`, `theta_dot`, `w_d` (the last four ignored: the heading comes from `w_mod`);
//! outputs `estimated_inclination_rad`, `estimated_inclination_rate_rad_per_s`, `fault`. Extra
//! optional inputs: `acceleration_m_per_s2` (Vector3, IMU specific force in IMU coordinates,
//! default `[0, 0, g]`), `w_mod` (`gaitflow::TaskSpaceSample`, the previous tick's `w_mod`;
//! default invalid → fallback), `model_error_nm` (Vector2, `[ΔT_x, ΔT_y]`, default 0). Extra
//! outputs: `z_m` (Vector2, `[ẑ]` of the x and the y filter), `z_rate_m_per_s` (Vector2),
//! `external_force_n` (Vector2 `[f̂_x, f̂_y]`, world), `trace_p` (f64, `tr P` of x plus y,
//! the cost (5.6)), `active` (bool, the EKF estimate is the output).
//! Params: `q_f` ((1e-3, 1e-4, 2e-2, 5e-4, 10), thesis (5.19)), `r_f` ((1e-2, 5e-4, 5e-2,
//! 0.25), thesis (5.19)), `sagittal`, `lateral` (`ModelParams`, default
//! `ModelParams::for_plane` with the foot model above; the control gains in them are unused:
//! no feedback control), `sole_offset_m` ([0.0567, 0.0], foot model above),
//! `urdf` (None: the foot angles of `w_mod`; `Some(file)`, relative to the graph's folder:
//! measured foot angles, see "Foot model"), `contact_smoothing_m` (5e-5),
//! `force_smoothing_n` (2.0), `model_error_compensation`
//! (false), `initial_force_variance_n2` (100), `max_trace` (1e5), `innovation_gate` (100),
//! `max_rejected_steps` (10), `stale_steps` (50), `settle_steps` (50), `fallback_cutoff_hz`
//! (10, thesis 5.5.2) — estimates unless marked thesis.

use super::butterworth::RateLowPass;
use super::ekf_model::{AxisInput, EkfModel};
use super::{all_positive, aux_inputs, finite2, positive};
use crate::local::JointVector;
use crate::local::ik::gear_ratio;
use crate::model::{Configuration, FrameId, Kinematics, Model};
use crate::prediction::{ModelParams, Plane};
use crate::signals::TaskSpaceSample;
use gaitflow_framework::prelude::*;
use nalgebra::{Matrix4, Matrix5, Matrix5x4, Vector2, Vector3, Vector4, Vector5};

/// Params of [`Ekf`] (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EkfParams {
    /// Diagonal of `Q_f` `[z, φ, ż, φ̇, f_ext]`, per step (thesis (5.19)).
    pub q_f: [f64; 5],
    /// Diagonal of `R_f` `[z, φ, ż, φ̇]` (thesis (5.19)).
    pub r_f: [f64; 4],
    pub sagittal: ModelParams,
    pub lateral: ModelParams,
    /// Centre of a foot's two contacts ahead of its reference point, `[sagittal, lateral]`, m
    /// (module doc, "Foot model").
    pub sole_offset_m: [f64; 2],
    /// Robot model (URDF, relative to the graph's folder) for the measured foot angles; None:
    /// the commanded ones of `w_mod` (module doc, "Foot model").
    pub urdf: Option<String>,
    /// `ε_z` of the regularised contact, m.
    pub contact_smoothing_m: f64,
    /// `ε_F` of the regularised contact, N.
    pub force_smoothing_n: f64,
    /// Add the `model_error_nm` input to the model (5.26).
    pub model_error_compensation: bool,
    pub initial_force_variance_n2: f64,
    /// Divergence bound on `tr P` (x plus y).
    pub max_trace: f64,
    /// Bound on the normalised innovation squared per direction (4 DoF).
    pub innovation_gate: f64,
    /// Consecutive rejected measurements before a re-initialisation.
    pub max_rejected_steps: u32,
    /// Ticks an unchanged IMU sample is accepted before it counts as stale.
    pub stale_steps: u32,
    /// Sane steps after a (re-)initialisation before the estimate is output.
    pub settle_steps: u32,
    /// Cutoff of the fallback low-pass, Hz.
    pub fallback_cutoff_hz: f64,
}

/// Rows of the robot's sole along the foot (heel, ball, toe), m from the reference point
/// (graphs/robots/lola.urdf; two points of `k_c` per row).
const SOLE_ROWS_M: [f64; 3] = [-0.08, 0.09, 0.16];
/// Centre of the sole rows, m (module doc, "Foot model").
const SOLE_OFFSET_M: f64 = (SOLE_ROWS_M[0] + SOLE_ROWS_M[1] + SOLE_ROWS_M[2]) / 3.0;
/// `l` of the contact pair with the sole's rotational stiffness: `3 k_c · 2 (l/2)² = 2 k_c Σ (x_i − x̄)²`.
const SOLE_LENGTH_M: f64 = 0.2016;

/// `ModelParams::for_plane` with each of the two contacts standing for three sole points.
fn sole_contacts(plane: Plane) -> ModelParams {
    let p = ModelParams::for_plane(plane);
    ModelParams {
        contact_stiffness_n_per_m: 3.0 * p.contact_stiffness_n_per_m,
        contact_damping_ns_per_m: 3.0 * p.contact_damping_ns_per_m,
        ..p
    }
}

impl Default for EkfParams {
    fn default() -> Self {
        EkfParams {
            q_f: [1e-3, 1e-4, 2e-2, 5e-4, 10.0],
            r_f: [1e-2, 5e-4, 5e-2, 0.25],
            sagittal: ModelParams { foot_length_m: SOLE_LENGTH_M, ..sole_contacts(Plane::Sagittal) },
            lateral: sole_contacts(Plane::Lateral),
            sole_offset_m: [SOLE_OFFSET_M, 0.0],
            urdf: None,
            contact_smoothing_m: 5e-5,
            force_smoothing_n: 2.0,
            model_error_compensation: false,
            initial_force_variance_n2: 100.0,
            max_trace: 1e5,
            innovation_gate: 100.0,
            max_rejected_steps: 10,
            stale_steps: 50,
            settle_steps: 50,
            fallback_cutoff_hz: 10.0,
        }
    }
}

impl EkfParams {
    pub fn validate(&self) -> Result<(), String> {
        all_positive("q_f", &self.q_f)?;
        all_positive("r_f", &self.r_f)?;
        positive("initial_force_variance_n2", self.initial_force_variance_n2)?;
        positive("max_trace", self.max_trace)?;
        positive("innovation_gate", self.innovation_gate)?;
        self.sagittal.validate().map_err(|e| format!("sagittal: {e}"))?;
        self.lateral.validate().map_err(|e| format!("lateral: {e}"))
    }
}

/// The filter of one direction: state, covariance and the integration memory of (5.17).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfAxis {
    pub x: Vector5<f64>,
    pub p: Matrix5<f64>,
    /// `z̈_m` of the previous step (5.17).
    pub zdd_prev: f64,
    /// `φ̈` of the last prediction (kinematic correction of `z̈_m`).
    pub phidd: f64,
}

/// Result of one correction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Correction {
    /// Applied; normalised innovation squared.
    Applied(f64),
    /// Rejected by the gate (or `S` not invertible); the prediction is kept.
    Rejected(f64),
}

impl EkfAxis {
    pub fn init(x: Vector5<f64>, r: &[f64; 4], p_f: f64, zdd: f64) -> Self {
        let p = Matrix5::from_diagonal(&Vector5::new(r[0], r[1], r[2], r[3], p_f));
        EkfAxis { x, p, zdd_prev: zdd, phidd: 0.0 }
    }

    /// The measurement `[z_m, φ_m, ż_m, φ̇_m]` (5.16)–(5.18) from the vertical acceleration
    /// of `T` (`zdd_m`) and the IMU, anchored at the current (previous step's) estimate.
    pub fn measurement(&mut self, zdd_m: f64, phi_m: f64, phid_m: f64, dt: f64) -> Vector4<f64> {
        let zd_m = self.x[2] + 0.5 * dt * (zdd_m + self.zdd_prev);
        let z_m = self.x[0] + 0.5 * dt * (zd_m + self.x[2]);
        self.zdd_prev = zdd_m;
        Vector4::new(z_m, phi_m, zd_m, phid_m)
    }

    /// Prediction (5.8), (5.9), (5.15).
    pub fn predict(&mut self, model: &EkfModel, u: &AxisInput, q: &Matrix5<f64>, dt: f64) {
        let (x, a, phidd) = model.discrete(u, &self.x, dt);
        self.x = x;
        self.p = a * self.p * a.transpose() + q;
        self.phidd = phidd;
    }

    /// Correction (5.10)–(5.12) with the measurement `y` (5.16); rejected if the normalised
    /// innovation squared exceeds `gate`.
    pub fn correct(&mut self, y: &Vector4<f64>, r: &Matrix4<f64>, gate: f64) -> Correction {
        let nu = y - self.x.fixed_rows::<4>(0);
        let s: Matrix4<f64> = self.p.fixed_view::<4, 4>(0, 0) + r;
        let Some(s_inv) = s.try_inverse() else {
            return Correction::Rejected(f64::INFINITY);
        };
        let nis = (nu.transpose() * s_inv * nu)[(0, 0)];
        if nis.is_nan() || nis > gate {
            return Correction::Rejected(nis);
        }
        let pyt: Matrix5x4<f64> = self.p.fixed_view::<5, 4>(0, 0).into_owned();
        let k: Matrix5x4<f64> = pyt * s_inv;
        self.x += k * nu;
        let mut ikc: Matrix5<f64> = Matrix5::identity();
        for i in 0..5 {
            for j in 0..4 {
                ikc[(i, j)] -= k[(i, j)];
            }
        }
        let p: Matrix5<f64> = ikc * self.p * ikc.transpose() + k * r * k.transpose();
        self.p = 0.5 * (p + p.transpose());
        Correction::Applied(nis)
    }

    pub fn is_finite(&self) -> bool {
        self.x.iter().chain(self.p.iter()).all(|v| v.is_finite())
    }
}

/// Vertical acceleration of the frame `T` from the IMU (module doc): world-vertical IMU
/// acceleration minus the planned body motion's part at `φ`, `φ̇`, `φ̈`.
pub fn frame_vertical_acceleration(az_world: f64, u: &AxisInput, phi: f64, phid: f64, phidd: f64) -> f64 {
    let (s, c) = phi.sin_cos();
    let b = &u.body;
    let kin = -b.xdd * s - 2.0 * b.xd * phid * c + b.x * phid * phid * s - b.x * phidd * c + b.zdd * c
        - 2.0 * b.zd * phid * s
        - b.z * phid * phid * c
        - b.z * phidd * s;
    az_world - kin
}

/// World-vertical acceleration (specific force minus gravity) from the IMU specific force `a`
/// (IMU coordinates) and the inclinations `[φx, φy] = [asin R_20, asin R_21]`.
pub fn world_vertical_acceleration(a: &Vector3<f64>, incl: &Vector2<f64>, g: f64) -> f64 {
    let (r20, r21) = (incl.x.sin(), incl.y.sin());
    let r22 = (1.0 - r20 * r20 - r21 * r21).max(0.0).sqrt();
    r20 * a.x + r21 * a.y + r22 * a.z - g
}

/// One estimator output.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EkfEstimate {
    pub inclination_rad: Vector2<f64>,
    pub inclination_rate_rad_per_s: Vector2<f64>,
    pub fault: bool,
    pub active: bool,
    /// `[ẑ]` of the x and the y filter, m.
    pub z_m: Vector2<f64>,
    pub z_rate_m_per_s: Vector2<f64>,
    /// `[f̂_x, f̂_y]`, world, N.
    pub external_force_n: Vector2<f64>,
    /// `tr P`, x plus y.
    pub trace_p: f64,
}

/// The measured inputs of one step.
#[derive(Debug, Clone, Copy)]
pub struct EkfMeasurement<'a> {
    pub inclination_rad: &'a Vector2<f64>,
    pub inclination_rate_rad_per_s: &'a Vector2<f64>,
    /// IMU specific force, IMU coordinates, m/s².
    pub acceleration_m_per_s2: &'a Vector3<f64>,
    /// `w_mod` of the previous tick.
    pub w_mod: &'a TaskSpaceSample,
    /// `[ΔT_x, ΔT_y]`, N·m (used with `model_error_compensation`).
    pub model_error_nm: &'a Vector2<f64>,
}

const PLANES: [Plane; 2] = [Plane::Sagittal, Plane::Lateral];

/// The EKF in x and y with its divergence guard and fallback (module doc).
#[derive(Debug, Clone)]
pub struct EkfFilter {
    p: EkfParams,
    dt: f64,
    models: [EkfModel; 2],
    q: Matrix5<f64>,
    r: Matrix4<f64>,
    axes: Option<[EkfAxis; 2]>,
    settle: u32,
    rejected: u32,
    fallback: RateLowPass,
    last_incl: Vector2<f64>,
    last_sample: (Vector2<f64>, Vector2<f64>),
    unchanged: u32,
    last: EkfEstimate,
}

impl EkfFilter {
    pub fn new(p: EkfParams, dt: f64) -> Result<Self, String> {
        p.validate()?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(format!("expected a period > 0, found {dt} s"));
        }
        let models = [
            EkfModel::new(p.sagittal.clone(), p.contact_smoothing_m, p.force_smoothing_n)?.with_sole_offset(p.sole_offset_m[0])?,
            EkfModel::new(p.lateral.clone(), p.contact_smoothing_m, p.force_smoothing_n)?.with_sole_offset(p.sole_offset_m[1])?,
        ];
        Ok(EkfFilter {
            fallback: RateLowPass::new(p.fallback_cutoff_hz, 1.0 / dt)?,
            q: Matrix5::from_diagonal(&Vector5::from(p.q_f)),
            r: Matrix4::from_diagonal(&Vector4::from(p.r_f)),
            models,
            p,
            dt,
            axes: None,
            settle: 0,
            rejected: 0,
            last_incl: Vector2::zeros(),
            last_sample: (Vector2::repeat(f64::NAN), Vector2::repeat(f64::NAN)),
            unchanged: 0,
            last: EkfEstimate::default(),
        })
    }

    pub fn params(&self) -> &EkfParams {
        &self.p
    }

    pub fn models(&self) -> &[EkfModel; 2] {
        &self.models
    }

    /// The filter states (None while not initialised).
    pub fn axes(&self) -> Option<&[EkfAxis; 2]> {
        self.axes.as_ref()
    }

    pub fn reset(&mut self) {
        self.axes = None;
        self.settle = 0;
        self.rejected = 0;
        self.fallback.reset();
        self.last_incl = Vector2::zeros();
        self.last_sample = (Vector2::repeat(f64::NAN), Vector2::repeat(f64::NAN));
        self.unchanged = 0;
        self.last = EkfEstimate::default();
    }

    fn give_up(&mut self, out: EkfEstimate) -> EkfEstimate {
        self.axes = None;
        self.rejected = 0;
        self.last = out;
        out
    }

    /// One step (module doc).
    pub fn step(&mut self, m: &EkfMeasurement<'_>) -> EkfEstimate {
        let (incl, rate) = (m.inclination_rad, m.inclination_rate_rad_per_s);
        let (fb_rate, rate_ok) = self.fallback.step(rate);
        let incl_ok = finite2(incl);
        if incl_ok {
            self.last_incl = *incl;
        }
        // Stale IMU: the very same sample for too long.
        if (*incl, *rate) == self.last_sample {
            self.unchanged = self.unchanged.saturating_add(1);
        } else {
            self.unchanged = 0;
            self.last_sample = (*incl, *rate);
        }
        let stale = self.unchanged > self.p.stale_steps;
        let acc_ok = m.acceleration_m_per_s2.iter().all(|v| v.is_finite());
        let dt_ok = finite2(m.model_error_nm) || !self.p.model_error_compensation;
        let mut out = EkfEstimate {
            inclination_rad: self.last_incl,
            inclination_rate_rad_per_s: fb_rate,
            fault: !(rate_ok && incl_ok && acc_ok && dt_ok) || stale,
            active: false,
            ..self.last
        };
        if out.fault {
            return self.give_up(out);
        }
        let mut inputs = [AxisInput::default(); 2];
        // Heading of the planes (module doc): P → H for ΔT, H → P for f̂_ext.
        let (hs, hc) = m.w_mod.pos.body_orient_rad.z.sin_cos();
        let dt_h = [hc * m.model_error_nm.x + hs * m.model_error_nm.y, hc * m.model_error_nm.y - hs * m.model_error_nm.x];
        for (i, plane) in PLANES.into_iter().enumerate() {
            let Some(mut u) = AxisInput::from_task_space(m.w_mod, plane, &self.models[i].p) else {
                // No pattern yet (or a non-finite one, which is a fault).
                out.fault = m.w_mod.valid;
                return self.give_up(out);
            };
            if self.p.model_error_compensation {
                u.delta_t_nm = plane.model_torque(dt_h);
            }
            inputs[i] = u;
        }
        let phi_m = [-incl.x, -incl.y];
        let phid_m = [-rate.x, -rate.y];
        let az = world_vertical_acceleration(m.acceleration_m_per_s2, incl, self.models[0].p.gravity_m_per_s2);
        let Some(axes) = &mut self.axes else {
            let mut axes = [EkfAxis::init(Vector5::zeros(), &self.p.r_f, 1.0, 0.0); 2];
            for i in 0..2 {
                let Some(z) = self.models[i].equilibrium_z(&inputs[i], phi_m[i]) else {
                    out.fault = true;
                    return self.give_up(out);
                };
                let zdd = frame_vertical_acceleration(az, &inputs[i], phi_m[i], phid_m[i], 0.0);
                axes[i] = EkfAxis::init(Vector5::new(z, phi_m[i], 0.0, phid_m[i], 0.0), &self.p.r_f, self.p.initial_force_variance_n2, zdd);
            }
            self.axes = Some(axes);
            self.settle = self.p.settle_steps;
            self.rejected = 0;
            self.last = out;
            return out;
        };
        let mut rejected = false;
        for i in 0..2 {
            let a = &mut axes[i];
            let zdd = frame_vertical_acceleration(az, &inputs[i], a.x[1], a.x[3], a.phidd);
            let y = a.measurement(zdd, phi_m[i], phid_m[i], self.dt);
            a.predict(&self.models[i], &inputs[i], &self.q, self.dt);
            if let Correction::Rejected(_) = a.correct(&y, &self.r, self.p.innovation_gate) {
                rejected = true;
            }
        }
        let trace = axes[0].p.trace() + axes[1].p.trace();
        if !(axes.iter().all(EkfAxis::is_finite) && trace <= self.p.max_trace) {
            out.fault = true;
            return self.give_up(out);
        }
        out.z_m = Vector2::new(axes[0].x[0], axes[1].x[0]);
        out.z_rate_m_per_s = Vector2::new(axes[0].x[2], axes[1].x[2]);
        let (fx, fy) = (axes[0].x[4], axes[1].x[4]);
        out.external_force_n = Vector2::new(hc * fx - hs * fy, hs * fx + hc * fy);
        out.trace_p = trace;
        if rejected {
            out.fault = true;
            self.rejected += 1;
            if self.rejected > self.p.max_rejected_steps {
                return self.give_up(out);
            }
            self.last = out;
            return out;
        }
        self.rejected = 0;
        if self.settle > 0 {
            self.settle -= 1;
        } else {
            let est = (Vector2::new(-axes[0].x[1], -axes[1].x[1]), Vector2::new(-axes[0].x[3], -axes[1].x[3]));
            if finite2(&est.0) && finite2(&est.1) {
                out.inclination_rad = est.0;
                out.inclination_rate_rad_per_s = est.1;
                out.active = true;
            }
        }
        self.last = out;
        out
    }
}

/// The feet's orientation relative to the upper body from the joint encoders (module doc,
/// "Foot model"): forward kinematics of `q = θ / i` with the upper body at the origin.
#[derive(Debug, Clone)]
pub struct MeasuredFeet {
    model: Model,
    kin: Kinematics,
    q: Configuration,
    gear: JointVector,
    soles: [FrameId; 2],
}

impl MeasuredFeet {
    /// For a 24-joint LOLA model with `r_sole`/`l_sole` frames.
    pub fn new(model: Model) -> Result<Self, String> {
        if model.n_joints() != 24 {
            return Err(format!("measured foot angles need the 24-joint LOLA model, found {} joints", model.n_joints()));
        }
        let soles = [model.frame_id("r_sole").map_err(|e| e.to_string())?, model.frame_id("l_sole").map_err(|e| e.to_string())?];
        let mut gear = JointVector::zeros();
        for (k, j) in model.joints().iter().enumerate() {
            gear[k] = gear_ratio(&j.name);
        }
        Ok(MeasuredFeet { kin: Kinematics::new(&model), q: Configuration::zero(&model), gear, soles, model })
    }

    /// `w` with the roll and pitch of both feet relative to the upper body (the Euler angles
    /// of `foot_orient_rad`) from the motor angles `theta`; `w` itself if `theta` or the
    /// result is not finite.
    pub fn apply(&mut self, theta: &JointVector, w: &TaskSpaceSample) -> TaskSpaceSample {
        if !w.valid || !theta.iter().all(|x| x.is_finite()) {
            return *w;
        }
        for k in 0..24 {
            self.q.joints[k] = theta[k] / self.gear[k];
        }
        if self.kin.update_bodies(&self.model, &self.q).is_err() {
            return *w;
        }
        let mut out = *w;
        for (i, s) in self.soles.iter().enumerate() {
            let Ok(pose) = self.kin.compute_frame_pose(&self.model, *s) else { return *w };
            let (roll, pitch, _) = pose.rotation.euler_angles();
            if !(roll.is_finite() && pitch.is_finite()) {
                return *w;
            }
            out.pos.foot_orient_rad[i].x = roll;
            out.pos.foot_orient_rad[i].y = pitch;
        }
        out
    }
}

/// Block adapter of [`EkfFilter`].
pub struct Ekf {
    kf: EkfFilter,
    feet_from_encoders: Option<MeasuredFeet>,
    incl: In<Vector2<f64>>,
    rate: In<Vector2<f64>>,
    aux: super::AuxInputs,
    acc: In<Vector3<f64>>,
    w_mod: In<TaskSpaceSample>,
    model_error: In<Vector2<f64>>,
    o_incl: Out<Vector2<f64>>,
    o_rate: Out<Vector2<f64>>,
    o_fault: Out<bool>,
    o_z: Out<Vector2<f64>>,
    o_zd: Out<Vector2<f64>>,
    o_force: Out<Vector2<f64>>,
    o_trace: Out<f64>,
    o_active: Out<bool>,
}

impl BlockKind for Ekf {
    const KIND: &'static str = "Ekf";
    const SOURCE: &'static str = include_str!("ekf.rs");
    type Params = EkfParams;

    fn build(p: EkfParams, b: &mut Build<'_>) -> Result<Self, String> {
        let dt = b.require_period()?;
        let g = p.sagittal.gravity_m_per_s2;
        let feet_from_encoders = match &p.urdf {
            None => None,
            Some(f) => {
                let path = b.path(f);
                let model = Model::from_urdf_file(&path).map_err(|e| format!("urdf `{}`: {e}", path.display()))?;
                Some(MeasuredFeet::new(model)?)
            }
        };
        Ok(Ekf {
            kf: EkfFilter::new(p, dt)?,
            feet_from_encoders,
            incl: b.input("inclination_rad", "IMU inclination [φx, φy], rad"),
            rate: b.input("inclination_rate_rad_per_s", "IMU inclination rate [φ̇x, φ̇y], rad/s"),
            aux: aux_inputs(b),
            acc: b.input_or(
                "acceleration_m_per_s2",
                Vector3::new(0.0, 0.0, g),
                "IMU specific force (IMU frame), m/s² (default upright at rest)",
            ),
            w_mod: b.input_or(
                "w_mod",
                TaskSpaceSample::default(),
                "w_mod of the previous tick (a UnitDelay of force.w_mod); default invalid: fallback",
            ),
            model_error: b.input_or(
                "model_error_nm",
                Vector2::zeros(),
                "model error [ΔT_x, ΔT_y] (5.24)-(5.25), N·m (model_error_compensation)",
            ),
            o_incl: b.output("estimated_inclination_rad", "estimated inclination, rad"),
            o_rate: b.output("estimated_inclination_rate_rad_per_s", "estimated inclination rate, rad/s"),
            o_fault: b.output("fault", "bad input, divergence guard or rejected measurement (fallback output)"),
            o_z: b.output("z_m", "estimated vertical translation ẑ of the x and the y filter, m"),
            o_zd: b.output("z_rate_m_per_s", "estimated ż of the x and the y filter, m/s"),
            o_force: b.output("external_force_n", "estimated external force [f̂_x, f̂_y] on the body (world), N"),
            o_trace: b.output("trace_p", "filter cost tr P (5.6), x plus y"),
            o_active: b.output("active", "the EKF estimate is the output (else the Butterworth fallback)"),
        })
    }
}

impl Block for Ekf {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let w_mod = match &mut self.feet_from_encoders {
            Some(f) => f.apply(cx.get(&self.aux.1), cx.get(&self.w_mod)),
            None => *cx.get(&self.w_mod),
        };
        let e = self.kf.step(&EkfMeasurement {
            inclination_rad: cx.get(&self.incl),
            inclination_rate_rad_per_s: cx.get(&self.rate),
            acceleration_m_per_s2: cx.get(&self.acc),
            w_mod: &w_mod,
            model_error_nm: cx.get(&self.model_error),
        });
        cx.set(&self.o_incl, e.inclination_rad);
        cx.set(&self.o_rate, e.inclination_rate_rad_per_s);
        cx.set(&self.o_fault, e.fault);
        cx.set(&self.o_z, e.z_m);
        cx.set(&self.o_zd, e.z_rate_m_per_s);
        cx.set(&self.o_force, e.external_force_n);
        cx.set(&self.o_trace, e.trace_p);
        cx.set(&self.o_active, e.active);
        Ok(())
    }

    fn reset(&mut self) {
        self.kf.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lola() -> Model {
        Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf")).expect("the LOLA model")
    }

    #[test]
    fn measured_feet_take_roll_and_pitch_from_the_encoders() {
        let model = lola();
        let names: Vec<String> = model.joints().iter().map(|j| j.name.clone()).collect();
        let mut feet = MeasuredFeet::new(model).unwrap();
        let mut w = TaskSpaceSample { valid: true, ..Default::default() };
        w.pos.foot_orient_rad = [Vector3::new(0.01, 0.02, 0.3), Vector3::new(-0.01, -0.02, -0.3)];
        // Straight legs: both soles parallel to the upper body; the commanded yaw is kept.
        let out = feet.apply(&JointVector::zeros(), &w);
        for i in 0..2 {
            let o = out.pos.foot_orient_rad[i];
            assert!(o.x.abs() < 1e-12 && o.y.abs() < 1e-12, "foot {i}: {o:?}");
            assert_eq!(o.z, w.pos.foot_orient_rad[i].z);
        }
        // Left knee +0.4 rad, left ankle −0.3 rad (motor angles θ = i q): the pitch axes are
        // parallel, so the left sole pitches by the sum, 0.1 rad; the right one stays flat.
        let mut theta = JointVector::zeros();
        for (joint, q) in [("l_knee", 0.4), ("l_ankle_flex", -0.3)] {
            let k = names.iter().position(|n| n == joint).unwrap();
            theta[k] = q * gear_ratio(joint);
        }
        let out = feet.apply(&theta, &w);
        assert!((out.pos.foot_orient_rad[1].y - 0.1).abs() < 1e-9, "{:?}", out.pos.foot_orient_rad[1]);
        assert!(out.pos.foot_orient_rad[1].x.abs() < 1e-9 && out.pos.foot_orient_rad[0].y.abs() < 1e-12);
        // A non-finite encoder reading or an invalid w_mod: w_mod unchanged.
        theta[0] = f64::NAN;
        assert_eq!(feet.apply(&theta, &w), w);
        assert_eq!(feet.apply(&JointVector::zeros(), &TaskSpaceSample::default()), TaskSpaceSample::default());
    }

    #[test]
    fn the_sole_pair_has_the_robots_sole_centre_and_rotational_stiffness() {
        // Module doc, "Foot model": three rows of two points of k_c vs two contacts of 3 k_c.
        let p = EkfParams::default();
        let kc = ModelParams::for_plane(Plane::Sagittal).contact_stiffness_n_per_m;
        let centre = SOLE_ROWS_M.iter().sum::<f64>() / 3.0;
        let rot_sole: f64 = SOLE_ROWS_M.iter().map(|x| 2.0 * kc * (x - centre).powi(2)).sum();
        let rot_pair = 2.0 * p.sagittal.contact_stiffness_n_per_m * (0.5 * p.sagittal.foot_length_m).powi(2);
        assert!((p.sole_offset_m[0] - centre).abs() < 1e-15);
        assert!((rot_pair / rot_sole - 1.0).abs() < 1e-3, "rotational stiffness {rot_pair} vs the sole's {rot_sole}");
        assert_eq!(p.sagittal.contact_stiffness_n_per_m, 3.0 * kc);
        assert_eq!(p.lateral.contact_stiffness_n_per_m, 3.0 * kc);
    }
}
