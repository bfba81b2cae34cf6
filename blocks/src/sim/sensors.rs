//! Sensor models of the simulated LOLA-class biped: IMU, 6-axis force/torque sensors, contact
//! switches and motor-side incremental encoders. Plain Rust (no framework types), f64,
//! deterministic, allocation-free per update after construction (no `Vec`, `Box` or `String`
//! is created in any `update`; the only heap buffers are the [`DelayLine`]s, allocated in
//! `new`). Every random number comes from the generator the caller passes in
//! (`&mut impl rand::Rng`), and every model draws the same number of values per sample whatever
//! its noise levels are, so turning one noise source off does not shift the others.
//!
//! Each model is constructed with the simulation step `dt_s` (1 ms at 1 kHz) and then called
//! once per step with the *true* quantity; it returns the measured one. Delays are whole steps,
//! `round(delay_s / dt_s)`, realised by a [`DelayLine`]; before the first measurement has come
//! through the delay a reading is the `Default` one (`valid: false`).
//!
//! Sources (R. Wittmann 2017, section 3.2.2 "Sensor and Communication System", Fig. 3.2), and
//! what is an estimate:
//!
//! - **IMU** (iMAR iVRU-FC-C167, rigidly fixed to the upper body; fibre-optic gyroscopes and
//!   MEMS accelerometers): "runs with a frequency of 200 Hz including internal sensor fusion ...
//!   which provide accurate and drift-free measurements for the absolute inclination and
//!   inclination rate", read via CAN (1000 kBd). The 200 Hz rate is the thesis value; the
//!   transport delay (fusion + CAN + bus cycle, 2 ms), the white-noise levels and the bias
//!   levels are estimates. The bias is a first-order Gauss–Markov process (a random walk with a
//!   long time constant), i.e. bounded, in keeping with "drift-free". The structural vibration
//!   ("high frequent oscillations, e.g. from excitation of the robot's mechanical structure",
//!   section 5.1, Fig. 5.2; "structural vibrations", section 3.3.1) is a lightly damped
//!   second-order resonance (30 Hz, ζ = 0.05, estimates) of the IMU mount about the body x and
//!   y axes, excited by the change of the total vertical foot force (foot impacts) and by
//!   explicit [`Imu::impact`] calls.
//! - **Inclinations** follow eqs. (3.6)–(3.10) as implemented by
//!   [`inclinations_from_rotation`]: `φx = asin(R_20)`, `φy = asin(R_21)` for `R` = world ←
//!   upper body (forward pitch gives `φx < 0`, a lean to the right `φy > 0`). Their rates are
//!   derived exactly, not by finite differences: with `Ṙ = R [ω]×` (ω in body coordinates),
//!   `Ṙ_20 = R_21 ω_z − R_22 ω_y` and `Ṙ_21 = R_22 ω_x − R_20 ω_z`, so
//!   `φ̇x = Ṙ_20 / √(1 − R_20²)`, `φ̇y = Ṙ_21 / √(1 − R_21²)` ([`inclination_rate_jacobian`]).
//! - **Force/torque sensors** (one per foot, between ankle and foot): "read with the frequency of
//!   the high level control [1 kHz] and has an accuracy of approx. 0.6 %". The 0.6 % is modelled
//!   as per-axis white Gaussian noise with `σ_i = √((0.006·|w_i|)² + floor_i²)`, i.e. 0.6 % of
//!   the reading as one standard deviation plus a small noise floor (0.5 N, 0.05 N·m,
//!   estimates) so that an unloaded sensor is noisy too; an optional constant offset (default
//!   zero: tared), a first-order low-pass for the sensor electronics (250 Hz, estimate) and a
//!   transport delay (Cortex-M4 board + CAN, 1 ms, estimate).
//! - **Contact switches** "directly located at the contact elements of each foot": one per
//!   element, closed above a force threshold and open below a lower one (hysteresis; 20 N and
//!   10 N, estimates), debounced (2 ms, estimate) and delayed (1 ms, estimate). The number of
//!   elements is a const generic.
//! - **Encoders**: "an incremental encoder on the motor side ... resolution ... 11520
//!   counts/rev" (thesis value). The encoder measures the motor angle `θ = N q` (gear ratio `N`,
//!   Table 3.1; default 100, set it per joint with [`super::servo::lola_gear_ratio`]),
//!   quantised as `floor(θ / Δ)·Δ` with `Δ = 2π / counts` (edge counting, so the error is in
//!   `[0, Δ)`; the count is assumed referenced to the joint zero by the absolute encoder). The
//!   velocity is the difference of two consecutive quantised angles over the step, optionally
//!   low-passed (off by default). Delay 1 ms (EtherCAT cycle, estimate).
//!
//! Gaussian noise uses the Box–Muller transform ([`standard_normal`]) on two 53-bit uniforms from
//! `Rng::next_u64`, so the stream depends only on the generator, not on `rand_distr`.

use crate::local::stabilization::inclinations_from_rotation;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector2, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use thiserror::Error;

/// A sensor parameter is out of its valid range.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SensorError {
    /// The parameter `what` has the value `found`, which is not `expected`.
    #[error("invalid sensor parameter {what}: expected {expected}, found {found}")]
    InvalidParameter {
        /// The parameter.
        what: &'static str,
        /// What a valid value is.
        expected: &'static str,
        /// The value found.
        found: f64,
    },
}

fn invalid(what: &'static str, expected: &'static str, found: f64) -> SensorError {
    SensorError::InvalidParameter { what, expected, found }
}

/// `v` if it is finite and ≥ 0.
fn non_negative(what: &'static str, v: f64) -> Result<f64, SensorError> {
    if v.is_finite() && v >= 0.0 { Ok(v) } else { Err(invalid(what, "a finite value >= 0", v)) }
}

/// `v` if it is finite and > 0.
fn positive(what: &'static str, v: f64) -> Result<f64, SensorError> {
    if v.is_finite() && v > 0.0 { Ok(v) } else { Err(invalid(what, "a finite value > 0", v)) }
}

fn finite(what: &'static str, v: f64) -> Result<f64, SensorError> {
    if v.is_finite() { Ok(v) } else { Err(invalid(what, "a finite value", v)) }
}

/// A duration in whole simulation steps, `round(duration_s / dt_s)`.
pub fn steps_for(what: &'static str, duration_s: f64, dt_s: f64) -> Result<usize, SensorError> {
    let dt_s = positive("dt_s", dt_s)?;
    let d = non_negative(what, duration_s)?;
    let steps = (d / dt_s).round();
    if steps > 1.0e9 {
        return Err(invalid(what, "at most 1e9 simulation steps", duration_s));
    }
    Ok(steps as usize)
}

/// The sample period of a sensor running at `rate_hz`, in whole simulation steps
/// (`round(1 / (rate_hz dt_s))`; a rate at or above `1 / dt_s` samples every step).
fn period_steps(what: &'static str, rate_hz: f64, dt_s: f64) -> Result<usize, SensorError> {
    let rate_hz = positive(what, rate_hz)?;
    let dt_s = positive("dt_s", dt_s)?;
    let steps = (1.0 / (rate_hz * dt_s)).round().max(1.0);
    if steps > 1.0e9 {
        return Err(invalid(what, "a rate of at least 1e-9 / dt_s", rate_hz));
    }
    Ok(steps as usize)
}

/// A standard normal sample by the Box–Muller transform: `√(−2 ln u₁) cos(2π u₂)` with
/// `u₁ ∈ (0, 1]`, `u₂ ∈ [0, 1)` built from the top 53 bits of two `next_u64` draws. Always
/// consumes exactly two `u64`.
pub fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    const SCALE: f64 = 1.0 / (1u64 << 53) as f64;
    let u1 = ((rng.next_u64() >> 11) as f64 + 1.0) * SCALE;
    let u2 = (rng.next_u64() >> 11) as f64 * SCALE;
    (-2.0 * u1.ln()).sqrt() * (TAU * u2).cos()
}

fn normal2<R: Rng + ?Sized>(rng: &mut R) -> Vector2<f64> {
    let x = standard_normal(rng);
    Vector2::new(x, standard_normal(rng))
}

fn normal3<R: Rng + ?Sized>(rng: &mut R) -> Vector3<f64> {
    let x = standard_normal(rng);
    let y = standard_normal(rng);
    Vector3::new(x, y, standard_normal(rng))
}

/// `∂[φx, φy]/∂ω`: the map from the body angular velocity ω (body coordinates) to the
/// inclination rates of eqs. (3.9)–(3.10), `[φ̇x, φ̇y] = J ω`, for `R` = world ← body:
/// `J = [[0, −R_22, R_21] / √(1 − R_20²); [R_22, 0, −R_20] / √(1 − R_21²)]`.
/// `None` where it is singular (the body x or y axis within 1e-6 rad of vertical).
pub fn inclination_rate_jacobian(r: &Matrix3<f64>) -> Option<Matrix2x3<f64>> {
    let c0 = (1.0 - r[(2, 0)] * r[(2, 0)]).max(0.0).sqrt();
    let c1 = (1.0 - r[(2, 1)] * r[(2, 1)]).max(0.0).sqrt();
    if c0 <= 1.0e-6 || c1 <= 1.0e-6 {
        return None;
    }
    Some(Matrix2x3::new(0.0, -r[(2, 2)] / c0, r[(2, 1)] / c0, r[(2, 2)] / c1, 0.0, -r[(2, 0)] / c1))
}

/// The exact inclination rates `[φ̇x, φ̇y]` of a body with rotation `r` (world ← body) and
/// angular velocity `omega_body` (body coordinates); `None` at the singularity of
/// [`inclination_rate_jacobian`].
pub fn inclination_rates(r: &Matrix3<f64>, omega_body: &Vector3<f64>) -> Option<Vector2<f64>> {
    inclination_rate_jacobian(r).map(|j| j * omega_body)
}

// ---------------------------------------------------------------------------------------------
// Building blocks
// ---------------------------------------------------------------------------------------------

/// A fixed delay of `delay_steps` calls: [`DelayLine::push`] returns the value pushed
/// `delay_steps` calls earlier (the fill value before that). The ring buffer is allocated once in
/// the constructor; `push` never allocates. A delay of zero returns its input. `T: Default` is
/// needed only by [`DelayLine::new`] (so `[bool; N]` for any `N` works with
/// [`DelayLine::filled`]).
#[derive(Debug, Clone)]
pub struct DelayLine<T: Copy> {
    buf: Box<[T]>,
    head: usize,
}

impl<T: Copy + Default> DelayLine<T> {
    /// A delay of `delay_steps` calls, filled with `T::default()`.
    pub fn new(delay_steps: usize) -> Self {
        Self::filled(delay_steps, T::default())
    }
}

impl<T: Copy> DelayLine<T> {
    /// A delay of `delay_steps` calls, filled with `value`.
    pub fn filled(delay_steps: usize, value: T) -> Self {
        Self { buf: vec![value; delay_steps].into_boxed_slice(), head: 0 }
    }

    /// The delay in calls.
    pub fn delay_steps(&self) -> usize {
        self.buf.len()
    }

    /// Pushes `x` and returns the value pushed `delay_steps` calls ago.
    pub fn push(&mut self, x: T) -> T {
        if self.buf.is_empty() {
            return x;
        }
        let out = std::mem::replace(&mut self.buf[self.head], x);
        self.head += 1;
        if self.head == self.buf.len() {
            self.head = 0;
        }
        out
    }

    /// Refills the line with `value`.
    pub fn reset(&mut self, value: T) {
        self.buf.fill(value);
        self.head = 0;
    }
}

/// Sample-and-hold counter: `tick` is true on the first call and every `period` calls after.
#[derive(Debug, Clone, Copy)]
struct SampleHold {
    period: usize,
    counter: usize,
}

impl SampleHold {
    fn new(period: usize) -> Self {
        Self { period: period.max(1), counter: 0 }
    }

    fn tick(&mut self) -> bool {
        let sample = self.counter == 0;
        self.counter += 1;
        if self.counter >= self.period {
            self.counter = 0;
        }
        sample
    }
}

/// First-order Gauss–Markov coefficients for a sample period `ts`:
/// `b ← φ b + σ √(1 − φ²) n`, `φ = exp(−ts/τ)`, stationary standard deviation σ.
fn gauss_markov(sigma: f64, tau_s: f64, ts_s: f64) -> (f64, f64) {
    let phi = (-ts_s / tau_s).exp();
    (phi, sigma * (1.0 - phi * phi).max(0.0).sqrt())
}

/// First-order low-pass smoothing factor for a step `dt_s` (exact for a held input):
/// `y ← y + α (u − y)`, `α = 1 − exp(−2π f_c dt)`; `α = 1` (no filter) for `f_c = 0`.
fn low_pass_alpha(cutoff_hz: f64, dt_s: f64) -> f64 {
    if cutoff_hz > 0.0 { 1.0 - (-TAU * cutoff_hz * dt_s).exp() } else { 1.0 }
}

/// Two identical lightly damped oscillators (about body x and y), `ẍ + 2ζω ẋ + ω² x = 0`
/// between velocity kicks, propagated with the exact transition matrix of one step.
#[derive(Debug, Clone, Copy)]
struct Resonance {
    phi: Matrix2<f64>,
    angle: Vector2<f64>,
    rate: Vector2<f64>,
}

impl Resonance {
    fn new(frequency_hz: f64, damping_ratio: f64, dt_s: f64) -> Self {
        let w = TAU * frequency_hz;
        let wd = w * (1.0 - damping_ratio * damping_ratio).sqrt();
        let e = (-damping_ratio * w * dt_s).exp();
        let (s, c) = (wd * dt_s).sin_cos();
        let k = damping_ratio * w / wd;
        let phi = Matrix2::new(e * (c + k * s), e * s / wd, -e * w * w / wd * s, e * (c - k * s));
        Self { phi, angle: Vector2::zeros(), rate: Vector2::zeros() }
    }

    fn propagate(&mut self) {
        let (x, v) = (self.angle, self.rate);
        self.angle = x * self.phi[(0, 0)] + v * self.phi[(0, 1)];
        self.rate = x * self.phi[(1, 0)] + v * self.phi[(1, 1)];
    }

    fn reset(&mut self) {
        self.angle = Vector2::zeros();
        self.rate = Vector2::zeros();
    }
}

// ---------------------------------------------------------------------------------------------
// IMU
// ---------------------------------------------------------------------------------------------

/// Parameters of [`Imu`]. Defaults: thesis section 3.2.2 for the rate, estimates otherwise.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuParams {
    /// Output rate of the IMU's fusion, Hz (thesis 3.2.2: 200). Held between samples.
    pub sample_rate_hz: f64,
    /// Transport delay (fusion, CAN, bus cycle), s (estimate: 0.002).
    pub delay_s: f64,
    /// White noise on each inclination, standard deviation, rad (estimate: 2e-4 ≈ 0.01°).
    pub inclination_noise_sigma_rad: f64,
    /// White noise on each gyro axis (and hence on the inclination rates), rad/s
    /// (estimate: 2e-3).
    pub gyro_noise_sigma_rad_per_s: f64,
    /// White noise on each accelerometer axis, m/s² (estimate: 0.02).
    pub accel_noise_sigma_m_per_s2: f64,
    /// Stationary standard deviation of the inclination bias, rad (estimate: 5e-4).
    pub inclination_bias_sigma_rad: f64,
    /// Stationary standard deviation of the gyro bias, rad/s (estimate: 2e-4).
    pub gyro_bias_sigma_rad_per_s: f64,
    /// Stationary standard deviation of the accelerometer bias, m/s² (estimate: 0.02).
    pub accel_bias_sigma_m_per_s2: f64,
    /// Correlation time of all biases (Gauss–Markov), s (estimate: 100); `inf` freezes them at
    /// their initial value zero.
    pub bias_time_constant_s: f64,
    /// Natural frequency of the structural resonance of the IMU mount, Hz (estimate: 30).
    pub vibration_frequency_hz: f64,
    /// Damping ratio of that resonance, in [0, 1) (estimate: 0.05).
    pub vibration_damping_ratio: f64,
    /// Velocity kick of the resonance about body x and y per newton of change of the total
    /// vertical foot force in one step, rad/s/N (estimate: [2e-5, 8e-5]: a 600 N heel strike
    /// rings with ≈ 0.01 / 0.05 rad/s).
    pub vibration_kick_rad_per_s_per_n: [f64; 2],
}

impl Default for ImuParams {
    fn default() -> Self {
        Self {
            sample_rate_hz: 200.0,
            delay_s: 0.002,
            inclination_noise_sigma_rad: 2.0e-4,
            gyro_noise_sigma_rad_per_s: 2.0e-3,
            accel_noise_sigma_m_per_s2: 0.02,
            inclination_bias_sigma_rad: 5.0e-4,
            gyro_bias_sigma_rad_per_s: 2.0e-4,
            accel_bias_sigma_m_per_s2: 0.02,
            bias_time_constant_s: 100.0,
            vibration_frequency_hz: 30.0,
            vibration_damping_ratio: 0.05,
            vibration_kick_rad_per_s_per_n: [2.0e-5, 8.0e-5],
        }
    }
}

impl ImuParams {
    /// No noise, no bias, no vibration, no delay, sampled every step: the reading is the truth.
    pub fn ideal() -> Self {
        Self {
            sample_rate_hz: 1.0e9,
            delay_s: 0.0,
            inclination_noise_sigma_rad: 0.0,
            gyro_noise_sigma_rad_per_s: 0.0,
            accel_noise_sigma_m_per_s2: 0.0,
            inclination_bias_sigma_rad: 0.0,
            gyro_bias_sigma_rad_per_s: 0.0,
            accel_bias_sigma_m_per_s2: 0.0,
            vibration_kick_rad_per_s_per_n: [0.0, 0.0],
            ..Self::default()
        }
    }
}

/// The true quantities at the IMU in one simulation step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuTruth {
    /// Upper-body rotation, world ← body.
    pub rotation: Matrix3<f64>,
    /// Upper-body angular velocity in body coordinates, rad/s.
    pub angular_velocity_rad_per_s: Vector3<f64>,
    /// Specific force at the IMU, `a − g`, in world coordinates, m/s² (standing still:
    /// `[0, 0, +9.81]`).
    pub specific_force_m_per_s2: Vector3<f64>,
    /// Sum of the vertical (normal) foot forces, N; its change per step excites the structural
    /// resonance. Pass 0 to excite it only by [`Imu::impact`].
    pub vertical_foot_force_n: f64,
}

impl Default for ImuTruth {
    fn default() -> Self {
        Self {
            rotation: Matrix3::identity(),
            angular_velocity_rad_per_s: Vector3::zeros(),
            specific_force_m_per_s2: Vector3::new(0.0, 0.0, 9.81),
            vertical_foot_force_n: 0.0,
        }
    }
}

/// One IMU measurement.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ImuReading {
    /// `[φx, φy]` of eqs. (3.9)–(3.10), rad.
    pub inclination_rad: Vector2<f64>,
    /// `[φ̇x, φ̇y]`, rad/s.
    pub inclination_rate_rad_per_s: Vector2<f64>,
    /// Angular velocity in body coordinates, rad/s.
    pub angular_velocity_rad_per_s: Vector3<f64>,
    /// Specific force `a − g` in body coordinates, m/s².
    pub acceleration_m_per_s2: Vector3<f64>,
    /// False before the first sample has passed the delay, and when the truth of the last
    /// sample was not finite or at the inclination singularity (the values are then the last
    /// good ones).
    pub valid: bool,
}

/// The upper-body IMU (see the module doc): 200 Hz sample-and-hold, white noise, Gauss–Markov
/// biases, a structural resonance excited at foot impacts, a transport delay.
#[derive(Debug, Clone)]
pub struct Imu {
    params: ImuParams,
    hold: SampleHold,
    delay: DelayLine<ImuReading>,
    held: ImuReading,
    bias_phi: f64,
    inclination_bias_drive: f64,
    gyro_bias_drive: f64,
    accel_bias_drive: f64,
    inclination_bias: Vector2<f64>,
    gyro_bias: Vector3<f64>,
    accel_bias: Vector3<f64>,
    resonance: Resonance,
    pending_kick: Vector2<f64>,
    last_vertical_force_n: Option<f64>,
}

impl Imu {
    /// An IMU called every `dt_s` seconds.
    pub fn new(params: ImuParams, dt_s: f64) -> Result<Self, SensorError> {
        let period = period_steps("sample_rate_hz", params.sample_rate_hz, dt_s)?;
        let delay = steps_for("delay_s", params.delay_s, dt_s)?;
        non_negative("inclination_noise_sigma_rad", params.inclination_noise_sigma_rad)?;
        non_negative("gyro_noise_sigma_rad_per_s", params.gyro_noise_sigma_rad_per_s)?;
        non_negative("accel_noise_sigma_m_per_s2", params.accel_noise_sigma_m_per_s2)?;
        non_negative("inclination_bias_sigma_rad", params.inclination_bias_sigma_rad)?;
        non_negative("gyro_bias_sigma_rad_per_s", params.gyro_bias_sigma_rad_per_s)?;
        non_negative("accel_bias_sigma_m_per_s2", params.accel_bias_sigma_m_per_s2)?;
        if params.bias_time_constant_s.is_nan() || params.bias_time_constant_s <= 0.0 {
            return Err(invalid("bias_time_constant_s", "a value > 0 (inf allowed)", params.bias_time_constant_s));
        }
        positive("vibration_frequency_hz", params.vibration_frequency_hz)?;
        let zeta = params.vibration_damping_ratio;
        if !(0.0..1.0).contains(&zeta) {
            return Err(invalid("vibration_damping_ratio", "a value in [0, 1)", zeta));
        }
        finite("vibration_kick_rad_per_s_per_n", params.vibration_kick_rad_per_s_per_n[0])?;
        finite("vibration_kick_rad_per_s_per_n", params.vibration_kick_rad_per_s_per_n[1])?;

        let ts = period as f64 * dt_s;
        let (bias_phi, inclination_bias_drive) = gauss_markov(params.inclination_bias_sigma_rad, params.bias_time_constant_s, ts);
        let (_, gyro_bias_drive) = gauss_markov(params.gyro_bias_sigma_rad_per_s, params.bias_time_constant_s, ts);
        let (_, accel_bias_drive) = gauss_markov(params.accel_bias_sigma_m_per_s2, params.bias_time_constant_s, ts);
        let resonance = Resonance::new(params.vibration_frequency_hz, zeta, dt_s);
        Ok(Self {
            params,
            hold: SampleHold::new(period),
            delay: DelayLine::new(delay),
            held: ImuReading::default(),
            bias_phi,
            inclination_bias_drive,
            gyro_bias_drive,
            accel_bias_drive,
            inclination_bias: Vector2::zeros(),
            gyro_bias: Vector3::zeros(),
            accel_bias: Vector3::zeros(),
            resonance,
            pending_kick: Vector2::zeros(),
            last_vertical_force_n: None,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &ImuParams {
        &self.params
    }

    /// Sample period in simulation steps.
    pub fn sample_period_steps(&self) -> usize {
        self.hold.period
    }

    /// Delay in simulation steps.
    pub fn delay_steps(&self) -> usize {
        self.delay.delay_steps()
    }

    /// Excites the structural resonance with an angular-velocity kick about body x and y, rad/s,
    /// applied at the next [`Imu::update`] (e.g. at a foot impact the contact model reports).
    pub fn impact(&mut self, kick_rad_per_s: Vector2<f64>) {
        if kick_rad_per_s.iter().all(|v| v.is_finite()) {
            self.pending_kick += kick_rad_per_s;
        }
    }

    /// Back to the state after construction (biases zero, resonance at rest, delay empty).
    pub fn reset(&mut self) {
        self.hold.counter = 0;
        self.delay.reset(ImuReading::default());
        self.held = ImuReading::default();
        self.inclination_bias = Vector2::zeros();
        self.gyro_bias = Vector3::zeros();
        self.accel_bias = Vector3::zeros();
        self.resonance.reset();
        self.pending_kick = Vector2::zeros();
        self.last_vertical_force_n = None;
    }

    /// One simulation step: the measurement seen by the controller now, given the truth now.
    /// Draws 16 standard normals (32 `u64`) at each sample (every `sample_period_steps` calls),
    /// none in between. Allocation-free.
    pub fn update(&mut self, rng: &mut impl Rng, truth: &ImuTruth) -> ImuReading {
        // Structural resonance: kicks from the change of the vertical foot force and impacts.
        let f = truth.vertical_foot_force_n;
        let mut kick = self.pending_kick;
        self.pending_kick = Vector2::zeros();
        if f.is_finite() {
            if let Some(last) = self.last_vertical_force_n {
                let k = self.params.vibration_kick_rad_per_s_per_n;
                kick += Vector2::new(k[0], k[1]) * (f - last);
            }
            self.last_vertical_force_n = Some(f);
        }
        self.resonance.rate += kick;
        let (vib_angle, vib_rate) = (self.resonance.angle, self.resonance.rate);
        self.resonance.propagate();

        if self.hold.tick() {
            self.sample(rng, truth, vib_angle, vib_rate);
        }
        self.delay.push(self.held)
    }

    fn sample<R: Rng + ?Sized>(&mut self, rng: &mut R, truth: &ImuTruth, vib_angle: Vector2<f64>, vib_rate: Vector2<f64>) {
        let p = &self.params;
        // Fixed draw order and count: biases (2 + 3 + 3), then white noise (2 + 3 + 3), twice
        // the total in `u64`s.
        let nb_incl = normal2(rng);
        let nb_gyro = normal3(rng);
        let nb_acc = normal3(rng);
        let n_incl = normal2(rng);
        let n_gyro = normal3(rng);
        let n_acc = normal3(rng);
        self.inclination_bias = self.inclination_bias * self.bias_phi + nb_incl * self.inclination_bias_drive;
        self.gyro_bias = self.gyro_bias * self.bias_phi + nb_gyro * self.gyro_bias_drive;
        self.accel_bias = self.accel_bias * self.bias_phi + nb_acc * self.accel_bias_drive;

        let r = &truth.rotation;
        let Some(j) = inclination_rate_jacobian(r) else {
            self.held.valid = false;
            return;
        };
        let vib_angle_body = Vector3::new(vib_angle.x, vib_angle.y, 0.0);
        let vib_rate_body = Vector3::new(vib_rate.x, vib_rate.y, 0.0);
        let omega = truth.angular_velocity_rad_per_s + vib_rate_body + self.gyro_bias + n_gyro * p.gyro_noise_sigma_rad_per_s;
        let reading = ImuReading {
            inclination_rad: inclinations_from_rotation(r)
                + j * vib_angle_body
                + self.inclination_bias
                + n_incl * p.inclination_noise_sigma_rad,
            inclination_rate_rad_per_s: j * omega,
            angular_velocity_rad_per_s: omega,
            acceleration_m_per_s2: r.transpose() * truth.specific_force_m_per_s2 + self.accel_bias + n_acc * p.accel_noise_sigma_m_per_s2,
            valid: true,
        };
        let finite = reading.inclination_rad.iter().all(|v| v.is_finite())
            && reading.inclination_rate_rad_per_s.iter().all(|v| v.is_finite())
            && reading.angular_velocity_rad_per_s.iter().all(|v| v.is_finite())
            && reading.acceleration_m_per_s2.iter().all(|v| v.is_finite());
        if finite {
            self.held = reading;
        } else {
            self.held.valid = false;
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Force/torque sensor
// ---------------------------------------------------------------------------------------------

/// A force and a torque in one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Force, N.
    pub force_n: Vector3<f64>,
    /// Torque, N·m.
    pub torque_nm: Vector3<f64>,
}

impl Wrench {
    /// A wrench from its parts.
    pub fn new(force_n: Vector3<f64>, torque_nm: Vector3<f64>) -> Self {
        Self { force_n, torque_nm }
    }

    fn is_finite(&self) -> bool {
        self.force_n.iter().chain(self.torque_nm.iter()).all(|v| v.is_finite())
    }
}

/// One force/torque measurement in the sensor frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct FtsReading {
    /// The measured wrench.
    pub wrench: Wrench,
    /// False before the first sample has passed the delay and when the true wrench was not
    /// finite (the wrench is then the last good one).
    pub valid: bool,
}

/// Parameters of [`ForceTorqueSensor`]. Defaults: thesis section 3.2.2 for the rate and the
/// 0.6 % accuracy, estimates otherwise.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FtsParams {
    /// Read rate, Hz (thesis 3.2.2: the rate of the high-level control, 1000).
    pub sample_rate_hz: f64,
    /// Transport delay (sensor board, CAN), s (estimate: 0.001).
    pub delay_s: f64,
    /// Cutoff of the first-order low-pass of the sensor electronics, Hz; 0 = none
    /// (estimate: 250).
    pub cutoff_hz: f64,
    /// Noise standard deviation relative to the reading, per axis (thesis 3.2.2: "accuracy of
    /// approx. 0.6 %", taken as one σ of the reading).
    pub accuracy_fraction: f64,
    /// Noise floor on each force axis, standard deviation, N (estimate: 0.5).
    pub noise_floor_force_n: f64,
    /// Noise floor on each torque axis, standard deviation, N·m (estimate: 0.05).
    pub noise_floor_torque_nm: f64,
    /// Constant force offset, N (estimate: zero, a tared sensor).
    pub offset_force_n: [f64; 3],
    /// Constant torque offset, N·m (estimate: zero).
    pub offset_torque_nm: [f64; 3],
}

impl Default for FtsParams {
    fn default() -> Self {
        Self {
            sample_rate_hz: 1000.0,
            delay_s: 0.001,
            cutoff_hz: 250.0,
            accuracy_fraction: 0.006,
            noise_floor_force_n: 0.5,
            noise_floor_torque_nm: 0.05,
            offset_force_n: [0.0; 3],
            offset_torque_nm: [0.0; 3],
        }
    }
}

impl FtsParams {
    /// No filter, noise, offset or delay, sampled every step: the reading is the truth.
    pub fn ideal() -> Self {
        Self {
            sample_rate_hz: 1.0e9,
            delay_s: 0.0,
            cutoff_hz: 0.0,
            accuracy_fraction: 0.0,
            noise_floor_force_n: 0.0,
            noise_floor_torque_nm: 0.0,
            ..Self::default()
        }
    }
}

/// A 6-axis force/torque sensor (one per foot, see the module doc): low-pass, white noise
/// `σ_i = √((a |w_i|)² + floor_i²)`, offset, sample-and-hold, delay.
#[derive(Debug, Clone)]
pub struct ForceTorqueSensor {
    params: FtsParams,
    alpha: f64,
    filtered: Option<Wrench>,
    hold: SampleHold,
    held: FtsReading,
    delay: DelayLine<FtsReading>,
}

impl ForceTorqueSensor {
    /// A sensor called every `dt_s` seconds.
    pub fn new(params: FtsParams, dt_s: f64) -> Result<Self, SensorError> {
        let period = period_steps("sample_rate_hz", params.sample_rate_hz, dt_s)?;
        let delay = steps_for("delay_s", params.delay_s, dt_s)?;
        non_negative("cutoff_hz", params.cutoff_hz)?;
        non_negative("accuracy_fraction", params.accuracy_fraction)?;
        non_negative("noise_floor_force_n", params.noise_floor_force_n)?;
        non_negative("noise_floor_torque_nm", params.noise_floor_torque_nm)?;
        for v in params.offset_force_n {
            finite("offset_force_n", v)?;
        }
        for v in params.offset_torque_nm {
            finite("offset_torque_nm", v)?;
        }
        Ok(Self {
            alpha: low_pass_alpha(params.cutoff_hz, dt_s),
            params,
            filtered: None,
            hold: SampleHold::new(period),
            held: FtsReading::default(),
            delay: DelayLine::new(delay),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &FtsParams {
        &self.params
    }

    /// Delay in simulation steps.
    pub fn delay_steps(&self) -> usize {
        self.delay.delay_steps()
    }

    /// Back to the state after construction.
    pub fn reset(&mut self) {
        self.filtered = None;
        self.hold.counter = 0;
        self.held = FtsReading::default();
        self.delay.reset(FtsReading::default());
    }

    /// One simulation step with the true wrench in the sensor frame. The low-pass runs every
    /// step (it starts at the first finite input); at each sample 6 standard normals
    /// (12 `u64`) are drawn. Allocation-free.
    pub fn update(&mut self, rng: &mut impl Rng, truth: &Wrench) -> FtsReading {
        if truth.is_finite() {
            let y = match self.filtered {
                Some(y) if self.alpha < 1.0 => Wrench::new(
                    y.force_n + (truth.force_n - y.force_n) * self.alpha,
                    y.torque_nm + (truth.torque_nm - y.torque_nm) * self.alpha,
                ),
                _ => *truth,
            };
            self.filtered = Some(y);
        }
        if self.hold.tick() {
            let n_force = normal3(rng);
            let n_torque = normal3(rng);
            match (truth.is_finite(), self.filtered) {
                (true, Some(y)) => {
                    let p = &self.params;
                    let a = p.accuracy_fraction;
                    let sigma = |v: f64, floor: f64| ((a * v).powi(2) + floor * floor).sqrt();
                    let offset_f = Vector3::from(p.offset_force_n);
                    let offset_t = Vector3::from(p.offset_torque_nm);
                    let force = y.force_n + offset_f + n_force.zip_map(&y.force_n, |n, v| n * sigma(v, p.noise_floor_force_n));
                    let torque = y.torque_nm + offset_t + n_torque.zip_map(&y.torque_nm, |n, v| n * sigma(v, p.noise_floor_torque_nm));
                    self.held = FtsReading { wrench: Wrench::new(force, torque), valid: true };
                }
                _ => self.held.valid = false,
            }
        }
        self.delay.push(self.held)
    }
}

// ---------------------------------------------------------------------------------------------
// Contact switches
// ---------------------------------------------------------------------------------------------

/// Parameters of [`ContactSwitches`] (all estimates; the thesis, section 3.2.2, only says the
/// switches sit at the contact elements of each foot).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactSwitchParams {
    /// A switch closes when its element's normal force rises above this, N (estimate: 20).
    pub close_threshold_n: f64,
    /// A closed switch opens when the force falls below this, N (≤ `close_threshold_n`;
    /// estimate: 10).
    pub open_threshold_n: f64,
    /// The raw switch state must differ from the output this long before the output follows,
    /// s (estimate: 0.002).
    pub debounce_s: f64,
    /// Transport delay (sensor board, CAN), s (estimate: 0.001).
    pub delay_s: f64,
}

impl Default for ContactSwitchParams {
    fn default() -> Self {
        Self { close_threshold_n: 20.0, open_threshold_n: 10.0, debounce_s: 0.002, delay_s: 0.001 }
    }
}

/// The contact switches of one foot, one per contact element (`N` elements): a hysteresis
/// comparator on the element's normal force, a debounce and a delay. No noise.
#[derive(Debug, Clone)]
pub struct ContactSwitches<const N: usize> {
    params: ContactSwitchParams,
    debounce_steps: usize,
    raw: [bool; N],
    output: [bool; N],
    disagree: [usize; N],
    delay: DelayLine<[bool; N]>,
}

impl<const N: usize> ContactSwitches<N> {
    /// Switches called every `dt_s` seconds, all open.
    pub fn new(params: ContactSwitchParams, dt_s: f64) -> Result<Self, SensorError> {
        let close = finite("close_threshold_n", params.close_threshold_n)?;
        let open = finite("open_threshold_n", params.open_threshold_n)?;
        if open > close {
            return Err(invalid("open_threshold_n", "a value <= close_threshold_n", open));
        }
        let debounce_steps = steps_for("debounce_s", params.debounce_s, dt_s)?;
        let delay = steps_for("delay_s", params.delay_s, dt_s)?;
        Ok(Self {
            params,
            debounce_steps,
            raw: [false; N],
            output: [false; N],
            disagree: [0; N],
            delay: DelayLine::filled(delay, [false; N]),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &ContactSwitchParams {
        &self.params
    }

    /// Debounce time in simulation steps.
    pub fn debounce_steps(&self) -> usize {
        self.debounce_steps
    }

    /// Delay in simulation steps.
    pub fn delay_steps(&self) -> usize {
        self.delay.delay_steps()
    }

    /// All switches open, delay empty.
    pub fn reset(&mut self) {
        self.raw = [false; N];
        self.output = [false; N];
        self.disagree = [0; N];
        self.delay.reset([false; N]);
    }

    /// One simulation step with the true normal force on each contact element, N (compressive
    /// positive). A non-finite force leaves its switch's raw state unchanged. A raw change at
    /// step `k` that persists reaches the (undelayed) output at step `k + debounce_steps`, the
    /// caller at `k + debounce_steps + delay_steps`. Allocation-free.
    pub fn update(&mut self, normal_force_n: &[f64; N]) -> [bool; N] {
        for (i, &f) in normal_force_n.iter().enumerate() {
            if f.is_finite() {
                if !self.raw[i] && f > self.params.close_threshold_n {
                    self.raw[i] = true;
                } else if self.raw[i] && f < self.params.open_threshold_n {
                    self.raw[i] = false;
                }
            }
            if self.raw[i] == self.output[i] {
                self.disagree[i] = 0;
            } else {
                self.disagree[i] += 1;
                if self.disagree[i] > self.debounce_steps {
                    self.output[i] = self.raw[i];
                    self.disagree[i] = 0;
                }
            }
        }
        self.delay.push(self.output)
    }
}

// ---------------------------------------------------------------------------------------------
// Encoder
// ---------------------------------------------------------------------------------------------

/// Parameters of [`Encoder`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EncoderParams {
    /// Counts per motor revolution; 0 = no quantisation (thesis 3.2.2: 11520 for the
    /// motor-side incremental encoders).
    pub counts_per_rev: u32,
    /// Gear ratio `N`, motor angle = `N` · joint angle (Table 3.1: 100 for most joints, 50 hip
    /// flexion, ≤ 72 knee, ≤ 70 ankle; see [`super::servo::lola_gear_ratio`]).
    pub gear_ratio: f64,
    /// Transport delay (EtherCAT, ec-driver), s (estimate: 0.001).
    pub delay_s: f64,
    /// Cutoff of a first-order low-pass on the differenced velocity, Hz; 0 = raw difference
    /// (estimate/choice: 0).
    pub velocity_cutoff_hz: f64,
}

impl Default for EncoderParams {
    fn default() -> Self {
        Self { counts_per_rev: 11520, gear_ratio: 100.0, delay_s: 0.001, velocity_cutoff_hz: 0.0 }
    }
}

/// One encoder measurement.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EncoderReading {
    /// Encoder count, `floor(θ / Δ)` (0 without quantisation).
    pub count: i64,
    /// Quantised motor angle, rad.
    pub motor_angle_rad: f64,
    /// Motor velocity by differencing (optionally filtered), rad/s.
    pub motor_velocity_rad_per_s: f64,
    /// Motor angle converted to the joint side (`/ N`), rad.
    pub joint_angle_rad: f64,
    /// Motor velocity converted to the joint side, rad/s.
    pub joint_velocity_rad_per_s: f64,
    /// False before the first sample has passed the delay and when the true angle was not
    /// finite or out of the count range (the values are then the last good ones).
    pub valid: bool,
}

/// A motor-side incremental encoder (see the module doc): quantisation, velocity by
/// differencing, optional velocity low-pass, delay. No noise.
#[derive(Debug, Clone)]
pub struct Encoder {
    params: EncoderParams,
    dt_s: f64,
    step_rad: f64,
    alpha: f64,
    last_angle_rad: Option<f64>,
    held: EncoderReading,
    delay: DelayLine<EncoderReading>,
}

impl Encoder {
    /// An encoder called every `dt_s` seconds.
    pub fn new(params: EncoderParams, dt_s: f64) -> Result<Self, SensorError> {
        let dt_s = positive("dt_s", dt_s)?;
        positive("gear_ratio", params.gear_ratio)?;
        let delay = steps_for("delay_s", params.delay_s, dt_s)?;
        non_negative("velocity_cutoff_hz", params.velocity_cutoff_hz)?;
        let step_rad = if params.counts_per_rev == 0 { 0.0 } else { TAU / f64::from(params.counts_per_rev) };
        Ok(Self {
            alpha: low_pass_alpha(params.velocity_cutoff_hz, dt_s),
            params,
            dt_s,
            step_rad,
            last_angle_rad: None,
            held: EncoderReading::default(),
            delay: DelayLine::new(delay),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &EncoderParams {
        &self.params
    }

    /// Quantisation step of the motor angle, `2π / counts_per_rev`, rad (0 without).
    pub fn step_rad(&self) -> f64 {
        self.step_rad
    }

    /// Delay in simulation steps.
    pub fn delay_steps(&self) -> usize {
        self.delay.delay_steps()
    }

    /// Back to the state after construction.
    pub fn reset(&mut self) {
        self.last_angle_rad = None;
        self.held = EncoderReading::default();
        self.delay.reset(EncoderReading::default());
    }

    /// One simulation step with the true joint angle, rad. The first valid step reports zero
    /// velocity. Allocation-free.
    pub fn update(&mut self, joint_angle_rad: f64) -> EncoderReading {
        let n = self.params.gear_ratio;
        let theta = joint_angle_rad * n;
        let quantised = if self.step_rad > 0.0 {
            let c = (theta / self.step_rad).floor();
            (c.is_finite() && c.abs() < 4.0e15).then_some((c as i64, c * self.step_rad))
        } else {
            theta.is_finite().then_some((0, theta))
        };
        match quantised {
            Some((count, angle)) => {
                let velocity = match self.last_angle_rad {
                    Some(last) => {
                        let raw = (angle - last) / self.dt_s;
                        let v = self.held.motor_velocity_rad_per_s;
                        if self.alpha < 1.0 { v + self.alpha * (raw - v) } else { raw }
                    }
                    None => 0.0,
                };
                self.last_angle_rad = Some(angle);
                self.held = EncoderReading {
                    count,
                    motor_angle_rad: angle,
                    motor_velocity_rad_per_s: velocity,
                    joint_angle_rad: angle / n,
                    joint_velocity_rad_per_s: velocity / n,
                    valid: true,
                };
            }
            None => self.held.valid = false,
        }
        self.delay.push(self.held)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitflow_framework::block::block_rng;
    use nalgebra::Rotation3;

    const DT: f64 = 0.001;

    fn rot(axis_angle: Vector3<f64>) -> Matrix3<f64> {
        Rotation3::new(axis_angle).into_inner()
    }

    fn mean_std(xs: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
        let n = xs.clone().count() as f64;
        let mean = xs.clone().sum::<f64>() / n;
        let var = xs.map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (mean, var.sqrt())
    }

    #[test]
    fn standard_normal_statistics() {
        let mut rng = block_rng(1, "normal");
        let xs: Vec<f64> = (0..200_000).map(|_| standard_normal(&mut rng)).collect();
        let (m, s) = mean_std(xs.iter().copied());
        assert!(m.abs() < 0.01, "mean {m}");
        assert!((s - 1.0).abs() < 0.01, "std {s}");
        let tail = xs.iter().filter(|x| x.abs() > 1.96).count() as f64 / xs.len() as f64;
        assert!((tail - 0.05).abs() < 0.003, "two-sided 5 % tail {tail}");
    }

    #[test]
    fn inclination_convention_forward_pitch_and_right_lean() {
        // Forward pitch θ > 0 about +y: φx = −θ < 0, φ̇x = −θ̇.
        let theta = 0.2;
        let r = rot(Vector3::new(0.0, theta, 0.0));
        let phi = inclinations_from_rotation(&r);
        assert!((phi.x + theta).abs() < 1e-12 && phi.y.abs() < 1e-12, "{phi}");
        let rate = inclination_rates(&r, &Vector3::new(0.0, 0.5, 0.0)).unwrap();
        assert!((rate.x + 0.5).abs() < 1e-12 && rate.y.abs() < 1e-12, "{rate}");
        // Lean to the right α > 0 about +x: φy = α, φ̇y = α̇.
        let alpha = 0.15;
        let r = rot(Vector3::new(alpha, 0.0, 0.0));
        let phi = inclinations_from_rotation(&r);
        assert!(phi.x.abs() < 1e-12 && (phi.y - alpha).abs() < 1e-12, "{phi}");
        let rate = inclination_rates(&r, &Vector3::new(-0.3, 0.0, 0.0)).unwrap();
        assert!(rate.x.abs() < 1e-12 && (rate.y + 0.3).abs() < 1e-12, "{rate}");
        // A yaw rate alone does not change the inclinations of an upright body.
        let rate = inclination_rates(&Matrix3::identity(), &Vector3::new(0.0, 0.0, 2.0)).unwrap();
        assert!(rate.norm() < 1e-15);
        // Singular when the body x axis is vertical.
        assert!(inclination_rate_jacobian(&rot(Vector3::new(0.0, std::f64::consts::FRAC_PI_2, 0.0))).is_none());
    }

    #[test]
    fn inclination_rate_matches_finite_difference_of_rotating_body() {
        // R(t) = R0 · exp([ω]× t) with a constant body rate ω, so Ṙ = R [ω]×.
        let r0 = rot(Vector3::new(0.1, -0.25, 0.7));
        for omega in [Vector3::new(0.3, -0.8, 1.1), Vector3::new(-1.5, 0.2, -0.4), Vector3::new(0.0, 0.0, 3.0)] {
            for t in [0.0, 0.13, 0.4] {
                let r_at = |t: f64| r0 * rot(omega * t);
                let h = 1e-6;
                let fd = (inclinations_from_rotation(&r_at(t + h)) - inclinations_from_rotation(&r_at(t - h))) / (2.0 * h);
                let exact = inclination_rates(&r_at(t), &omega).unwrap();
                assert!((fd - exact).norm() < 1e-7, "ω {omega}, t {t}: fd {fd} exact {exact}");
            }
        }
    }

    #[test]
    fn delay_line_delays_by_exact_steps() {
        for d in [0usize, 1, 3, 7] {
            let mut line = DelayLine::<i32>::filled(d, -1);
            assert_eq!(line.delay_steps(), d);
            for k in 0..30 {
                let out = line.push(k);
                assert_eq!(out, if k >= d as i32 { k - d as i32 } else { -1 }, "d {d} k {k}");
            }
            line.reset(-5);
            if d > 0 {
                assert_eq!(line.push(100), -5);
            }
        }
        assert_eq!(steps_for("delay_s", 0.0024, DT).unwrap(), 2);
        assert_eq!(steps_for("delay_s", 0.0026, DT).unwrap(), 3);
        assert!(steps_for("delay_s", -0.001, DT).is_err());
        assert!(steps_for("delay_s", f64::NAN, DT).is_err());
    }

    fn moving_truth(k: usize) -> ImuTruth {
        let t = k as f64 * DT;
        let omega = Vector3::new(0.2 * (3.0 * t).cos(), -0.3, 0.1);
        ImuTruth {
            rotation: rot(Vector3::new(0.05 * (2.0 * t).sin(), -0.3 * t + 0.02, 0.1 * t)),
            angular_velocity_rad_per_s: omega,
            specific_force_m_per_s2: Vector3::new(0.3 * t, -0.2, 9.81 + (5.0 * t).sin()),
            vertical_foot_force_n: 600.0,
        }
    }

    fn ideal_reading(truth: &ImuTruth) -> ImuReading {
        ImuReading {
            inclination_rad: inclinations_from_rotation(&truth.rotation),
            inclination_rate_rad_per_s: inclination_rates(&truth.rotation, &truth.angular_velocity_rad_per_s).unwrap(),
            angular_velocity_rad_per_s: truth.angular_velocity_rad_per_s,
            acceleration_m_per_s2: truth.rotation.transpose() * truth.specific_force_m_per_s2,
            valid: true,
        }
    }

    #[test]
    fn imu_zero_noise_gives_truth_after_exact_delay() {
        let mut rng = block_rng(3, "imu");
        let mut imu = Imu::new(ImuParams { delay_s: 0.003, ..ImuParams::ideal() }, DT).unwrap();
        assert_eq!(imu.delay_steps(), 3);
        assert_eq!(imu.sample_period_steps(), 1);
        for k in 0..200 {
            let out = imu.update(&mut rng, &moving_truth(k));
            if k < 3 {
                assert!(!out.valid);
                assert_eq!(out, ImuReading::default());
            } else {
                assert_eq!(out, ideal_reading(&moving_truth(k - 3)), "k {k}");
            }
        }
    }

    #[test]
    fn imu_holds_samples_at_200_hz() {
        let mut rng = block_rng(4, "imu");
        let mut imu = Imu::new(ImuParams { delay_s: 0.0, ..ImuParams::default() }, DT).unwrap();
        assert_eq!(imu.sample_period_steps(), 5);
        let mut last = imu.update(&mut rng, &moving_truth(0));
        assert!(last.valid);
        for k in 1..100 {
            let out = imu.update(&mut rng, &moving_truth(k));
            if k % 5 == 0 {
                assert_ne!(out.inclination_rad, last.inclination_rad, "k {k}");
                assert_ne!(out.acceleration_m_per_s2, last.acceleration_m_per_s2, "k {k}");
            } else {
                assert_eq!(out, last, "k {k}");
            }
            last = out;
        }
        // Zero noise and the default 2 ms delay: the reading at k is the truth at the last
        // sample instant 5·floor((k − 2)/5).
        let mut imu = Imu::new(ImuParams { sample_rate_hz: 200.0, delay_s: 0.002, ..ImuParams::ideal() }, DT).unwrap();
        for k in 0..60 {
            let out = imu.update(&mut rng, &moving_truth(k));
            if k >= 2 {
                assert_eq!(out, ideal_reading(&moving_truth(5 * ((k - 2) / 5))), "k {k}");
            }
        }
    }

    #[test]
    fn imu_noise_statistics() {
        let params = ImuParams {
            sample_rate_hz: 1000.0,
            delay_s: 0.0,
            inclination_bias_sigma_rad: 0.0,
            gyro_bias_sigma_rad_per_s: 0.0,
            accel_bias_sigma_m_per_s2: 0.0,
            vibration_kick_rad_per_s_per_n: [0.0, 0.0],
            ..ImuParams::default()
        };
        let (s_incl, s_gyro, s_acc) =
            (params.inclination_noise_sigma_rad, params.gyro_noise_sigma_rad_per_s, params.accel_noise_sigma_m_per_s2);
        let mut imu = Imu::new(params, DT).unwrap();
        let mut rng = block_rng(5, "imu");
        let truth = ImuTruth::default();
        let n = 20_000;
        let readings: Vec<ImuReading> = (0..n).map(|_| imu.update(&mut rng, &truth)).collect();
        let check = |name: &str, xs: Vec<f64>, truth: f64, sigma: f64| {
            let (m, s) = mean_std(xs.into_iter());
            assert!((m - truth).abs() < 4.0 * sigma / (n as f64).sqrt(), "{name}: mean {m}, truth {truth}");
            assert!((s / sigma - 1.0).abs() < 0.1, "{name}: std {s}, expected {sigma}");
        };
        for i in 0..2 {
            check("inclination", readings.iter().map(|r| r.inclination_rad[i]).collect(), 0.0, s_incl);
            check("inclination rate", readings.iter().map(|r| r.inclination_rate_rad_per_s[i]).collect(), 0.0, s_gyro);
        }
        for i in 0..3 {
            check("gyro", readings.iter().map(|r| r.angular_velocity_rad_per_s[i]).collect(), 0.0, s_gyro);
            check("accel", readings.iter().map(|r| r.acceleration_m_per_s2[i]).collect(), truth.specific_force_m_per_s2[i], s_acc);
        }
    }

    #[test]
    fn imu_bias_is_a_bounded_slow_random_walk() {
        // Stationary σ of the Gauss–Markov bias and its one-sample increment.
        let params = ImuParams {
            inclination_noise_sigma_rad: 0.0,
            bias_time_constant_s: 0.5,
            inclination_bias_sigma_rad: 1e-3,
            vibration_kick_rad_per_s_per_n: [0.0, 0.0],
            delay_s: 0.0,
            ..ImuParams::default()
        };
        let mut imu = Imu::new(params, DT).unwrap();
        let mut rng = block_rng(6, "imu");
        let xs: Vec<f64> = (0..400_000).map(|_| imu.update(&mut rng, &ImuTruth::default()).inclination_rad.x).collect();
        let samples: Vec<f64> = xs.iter().step_by(5).skip(2000).copied().collect();
        let (_, s) = mean_std(samples.iter().copied());
        assert!((s / 1e-3 - 1.0).abs() < 0.25, "stationary std {s}");
        let steps: Vec<f64> = samples.windows(2).map(|w| w[1] - w[0]).collect();
        let (_, ds) = mean_std(steps.into_iter());
        let (phi, drive) = gauss_markov(1e-3, 0.5, 0.005);
        let expected = ((1.0 - phi).powi(2) * 1e-6 + drive * drive).sqrt();
        assert!((ds / expected - 1.0).abs() < 0.1, "increment std {ds}, expected {expected}");
    }

    #[test]
    fn imu_vibration_rings_at_resonance_after_impact() {
        let params = ImuParams { vibration_kick_rad_per_s_per_n: [0.0, 0.0], ..ImuParams::ideal() };
        let mut imu = Imu::new(params, DT).unwrap();
        let mut rng = block_rng(7, "imu");
        let truth = ImuTruth::default();
        imu.impact(Vector2::new(0.0, 0.1));
        let rates: Vec<f64> = (0..1000).map(|_| imu.update(&mut rng, &truth).angular_velocity_rad_per_s.y).collect();
        assert!((rates[0] - 0.1).abs() < 1e-12, "kick visible at once: {}", rates[0]);
        // 30 Hz: 60 sign changes per second; ζ = 0.05 at 30 Hz decays by exp(−ζωt).
        let crossings = rates.windows(2).filter(|w| w[0].signum() != w[1].signum()).count();
        assert!((58..=61).contains(&crossings), "{crossings} zero crossings in 1 s");
        let peak_late = rates[900..].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let envelope = 0.1 * (-0.05 * TAU * 30.0 * 0.9).exp();
        assert!(peak_late < 1.1 * envelope && peak_late > 0.7 * envelope, "peak {peak_late}, envelope {envelope}");
        // The rate and the inclination see the same oscillation; the x channel is untouched.
        let mut imu = Imu::new(ImuParams { vibration_kick_rad_per_s_per_n: [0.0, 1e-4], ..ImuParams::ideal() }, DT).unwrap();
        imu.update(&mut rng, &ImuTruth { vertical_foot_force_n: 0.0, ..truth });
        let r = imu.update(&mut rng, &ImuTruth { vertical_foot_force_n: 500.0, ..truth });
        assert!((r.angular_velocity_rad_per_s.y - 0.05).abs() < 1e-12);
        assert!((r.inclination_rate_rad_per_s.x + 0.05).abs() < 1e-12, "pitch rate maps to −φ̇x");
        assert_eq!(r.angular_velocity_rad_per_s.x, 0.0);
        let r = imu.update(&mut rng, &ImuTruth { vertical_foot_force_n: 500.0, ..truth });
        assert!(r.inclination_rad.x < 0.0, "pitch deflection gives φx < 0");
    }

    #[test]
    fn imu_same_seed_same_sequence() {
        let run = |seed: u64| {
            let mut rng = block_rng(seed, "imu");
            let mut imu = Imu::new(ImuParams::default(), DT).unwrap();
            (0..1000).map(|k| imu.update(&mut rng, &moving_truth(k))).collect::<Vec<_>>()
        };
        let (a, b, c) = (run(11), run(11), run(12));
        assert!(a.iter().zip(&b).all(|(x, y)| x.inclination_rad.x.to_bits() == y.inclination_rad.x.to_bits() && x == y));
        assert_ne!(a, c);
    }

    #[test]
    fn imu_non_finite_truth_holds_last_good_and_flags() {
        let mut rng = block_rng(8, "imu");
        let mut imu = Imu::new(ImuParams::ideal(), DT).unwrap();
        let good = imu.update(&mut rng, &moving_truth(0));
        let mut bad = moving_truth(1);
        bad.angular_velocity_rad_per_s.x = f64::NAN;
        let out = imu.update(&mut rng, &bad);
        assert!(!out.valid);
        assert_eq!(ImuReading { valid: true, ..out }, good);
        let fallen = ImuTruth { rotation: rot(Vector3::new(0.0, std::f64::consts::FRAC_PI_2, 0.0)), ..ImuTruth::default() };
        assert!(!imu.update(&mut rng, &fallen).valid);
        assert!(imu.update(&mut rng, &moving_truth(3)).valid);
    }

    #[test]
    fn fts_zero_noise_gives_truth_after_delay_and_filter_converges() {
        let mut rng = block_rng(9, "fts");
        let mut fts = ForceTorqueSensor::new(FtsParams { delay_s: 0.002, ..FtsParams::ideal() }, DT).unwrap();
        let truth = |k: usize| Wrench::new(Vector3::new(k as f64, -2.0, 600.0 + k as f64), Vector3::new(1.0, 0.1 * k as f64, -3.0));
        for k in 0..50 {
            let out = fts.update(&mut rng, &truth(k));
            if k < 2 {
                assert!(!out.valid);
            } else {
                assert_eq!(out, FtsReading { wrench: truth(k - 2), valid: true });
            }
        }
        // First-order low-pass: a step reaches 1 − e^{−1} after 1/(2π f_c).
        let mut fts = ForceTorqueSensor::new(FtsParams { cutoff_hz: 250.0, ..FtsParams::ideal() }, DT).unwrap();
        fts.update(&mut rng, &Wrench::default());
        let step = Wrench::new(Vector3::new(0.0, 0.0, 100.0), Vector3::zeros());
        let y1 = fts.update(&mut rng, &step).wrench.force_n.z;
        assert!((y1 - 100.0 * (1.0 - (-TAU * 250.0 * DT).exp())).abs() < 1e-9, "{y1}");
        let y = (0..20).map(|_| fts.update(&mut rng, &step).wrench.force_n.z).last().unwrap();
        assert!((y - 100.0).abs() < 1e-6);
    }

    #[test]
    fn fts_noise_statistics_and_offset() {
        let params = FtsParams { delay_s: 0.0, cutoff_hz: 0.0, offset_force_n: [1.0, 0.0, -2.0], ..FtsParams::default() };
        let (a, ff, ft) = (params.accuracy_fraction, params.noise_floor_force_n, params.noise_floor_torque_nm);
        let mut fts = ForceTorqueSensor::new(params, DT).unwrap();
        let mut rng = block_rng(10, "fts");
        let truth = Wrench::new(Vector3::new(30.0, 0.0, 600.0), Vector3::new(-20.0, 5.0, 0.0));
        let n = 20_000;
        let readings: Vec<FtsReading> = (0..n).map(|_| fts.update(&mut rng, &truth)).collect();
        for (i, offset_i) in [1.0, 0.0, -2.0].into_iter().enumerate() {
            let sigma = ((a * truth.force_n[i]).powi(2) + ff * ff).sqrt();
            let (m, s) = mean_std(readings.iter().map(|r| r.wrench.force_n[i]));
            assert!((m - truth.force_n[i] - offset_i).abs() < 4.0 * sigma / (n as f64).sqrt(), "force {i}: mean {m}");
            assert!((s / sigma - 1.0).abs() < 0.1, "force {i}: std {s}, expected {sigma}");
            let sigma = ((a * truth.torque_nm[i]).powi(2) + ft * ft).sqrt();
            let (m, s) = mean_std(readings.iter().map(|r| r.wrench.torque_nm[i]));
            assert!((m - truth.torque_nm[i]).abs() < 4.0 * sigma / (n as f64).sqrt(), "torque {i}: mean {m}");
            assert!((s / sigma - 1.0).abs() < 0.1, "torque {i}: std {s}, expected {sigma}");
        }
        // The 0.6 % of the thesis at 600 N: σ ≈ 3.6 N.
        assert!((((a * 600.0).powi(2) + ff * ff).sqrt() - 3.63).abs() < 0.01);
    }

    #[test]
    fn fts_same_seed_same_sequence_and_non_finite_holds() {
        let run = |seed: u64| {
            let mut rng = block_rng(seed, "fts");
            let mut fts = ForceTorqueSensor::new(FtsParams::default(), DT).unwrap();
            (0..500).map(|k| fts.update(&mut rng, &Wrench::new(Vector3::new(0.0, 0.0, k as f64), Vector3::zeros()))).collect::<Vec<_>>()
        };
        assert_eq!(run(1), run(1));
        assert_ne!(run(1), run(2));
        let mut rng = block_rng(1, "fts");
        let mut fts = ForceTorqueSensor::new(FtsParams::ideal(), DT).unwrap();
        let good = fts.update(&mut rng, &Wrench::new(Vector3::new(1.0, 2.0, 3.0), Vector3::zeros()));
        let bad = fts.update(&mut rng, &Wrench::new(Vector3::new(f64::NAN, 2.0, 3.0), Vector3::zeros()));
        assert!(!bad.valid);
        assert_eq!(bad.wrench, good.wrench);
    }

    #[test]
    fn contact_switch_hysteresis() {
        let params = ContactSwitchParams { debounce_s: 0.0, delay_s: 0.0, ..ContactSwitchParams::default() };
        let mut sw = ContactSwitches::<2>::new(params, DT).unwrap();
        // Element 0 ramps 0 → 30 → 0 N; element 1 stays at 15 N (between the thresholds).
        let up: Vec<f64> = (0..=30).map(f64::from).collect();
        let mut closed_at = None;
        for &f in &up {
            let out = sw.update(&[f, 15.0]);
            assert!(!out[1], "15 N never closes an open switch");
            if out[0] && closed_at.is_none() {
                closed_at = Some(f);
            }
        }
        assert_eq!(closed_at, Some(21.0), "closes above 20 N");
        let mut opened_at = None;
        for &f in up.iter().rev() {
            let out = sw.update(&[f, 15.0]);
            if !out[0] && opened_at.is_none() {
                opened_at = Some(f);
            }
        }
        assert_eq!(opened_at, Some(9.0), "stays closed down to 10 N, opens below");
        // A closed switch stays closed at 15 N.
        sw.update(&[0.0, 25.0]);
        assert_eq!(sw.update(&[0.0, 15.0]), [false, true]);
        assert_eq!(sw.update(&[f64::NAN, f64::NAN]), [false, true], "non-finite force holds the state");
        assert!(ContactSwitches::<1>::new(ContactSwitchParams { open_threshold_n: 30.0, ..ContactSwitchParams::default() }, DT).is_err());
    }

    #[test]
    fn contact_switch_debounce_and_delay_are_exact() {
        let mut sw = ContactSwitches::<1>::new(ContactSwitchParams::default(), DT).unwrap();
        assert_eq!((sw.debounce_steps(), sw.delay_steps()), (2, 1));
        // Chatter of 2 steps (= debounce) is suppressed.
        for f in [0.0, 50.0, 50.0, 0.0, 0.0, 0.0, 0.0] {
            assert_eq!(sw.update(&[f]), [false]);
        }
        // A persistent contact at step k reaches the caller at k + 2 + 1.
        let outs: Vec<bool> = (0..8).map(|_| sw.update(&[50.0])[0]).collect();
        assert_eq!(outs, [false, false, false, true, true, true, true, true]);
    }

    #[test]
    fn encoder_quantisation_step_and_delay() {
        let params = EncoderParams { delay_s: 0.0, ..EncoderParams::default() };
        let mut enc = Encoder::new(params, DT).unwrap();
        let step = TAU / 11520.0;
        assert!((enc.step_rad() - step).abs() < 1e-18);
        let mut last: Option<EncoderReading> = None;
        for k in 0..5000 {
            let q = -0.01 + 2.0e-7 * k as f64; // motor side: 2e-5 rad per step ≈ 0.04 Δ
            let r = enc.update(q);
            let theta = 100.0 * q;
            assert!(r.valid);
            assert!(theta - r.motor_angle_rad >= -1e-12 && theta - r.motor_angle_rad < step + 1e-12, "error in [0, Δ)");
            assert!((r.motor_angle_rad - r.count as f64 * step).abs() < 1e-15);
            assert!((r.joint_angle_rad - r.motor_angle_rad / 100.0).abs() < 1e-18);
            if let Some(l) = last {
                let dc = r.count - l.count;
                assert!(dc == 0 || dc == 1, "one count at a time");
                assert!((r.motor_velocity_rad_per_s - dc as f64 * step / DT).abs() < 1e-9);
            }
            last = Some(r);
        }
        // Mean velocity over many steps is the true one.
        let mut enc = Encoder::new(EncoderParams { delay_s: 0.003, ..EncoderParams::default() }, DT).unwrap();
        let v_joint = 0.37;
        let outs: Vec<EncoderReading> = (0..4000).map(|k| enc.update(0.1 + v_joint * k as f64 * DT)).collect();
        assert!(!outs[2].valid && outs[3].valid && outs[3].joint_velocity_rad_per_s == 0.0);
        let mean_v = outs[4..].iter().map(|r| r.joint_velocity_rad_per_s).sum::<f64>() / (outs.len() - 4) as f64;
        assert!((mean_v - v_joint).abs() < 1e-3 * v_joint, "{mean_v}");
        // Delay: the angle at call k is the quantised truth of call k − 3.
        let theta = 100.0 * (0.1 + v_joint * 100.0 * DT);
        assert_eq!(outs[103].count, (theta / step).floor() as i64);
    }

    #[test]
    fn encoder_without_quantisation_is_exact_and_filter_smooths() {
        let mut enc =
            Encoder::new(EncoderParams { counts_per_rev: 0, gear_ratio: 50.0, delay_s: 0.0, velocity_cutoff_hz: 0.0 }, DT).unwrap();
        enc.update(0.2);
        let r = enc.update(0.2005);
        assert!((r.joint_angle_rad - 0.2005).abs() < 1e-15);
        assert!((r.joint_velocity_rad_per_s - 0.5).abs() < 1e-9);
        assert!(!enc.update(f64::NAN).valid);
        // Filtered velocity varies less than the raw differenced one.
        let spread = |cutoff: f64| {
            let mut enc = Encoder::new(EncoderParams { velocity_cutoff_hz: cutoff, ..EncoderParams::default() }, DT).unwrap();
            let v: Vec<f64> = (0..3000).map(|k| enc.update(0.01 * k as f64 * DT).joint_velocity_rad_per_s).skip(500).collect();
            mean_std(v.into_iter()).1
        };
        assert!(spread(20.0) < 0.5 * spread(0.0));
    }

    #[test]
    fn params_defaults_and_serde() {
        let imu: ImuParams = serde_json::from_str("{}").unwrap();
        assert_eq!(imu.sample_rate_hz, 200.0);
        assert!(serde_json::from_str::<ImuParams>(r#"{"sample_rate": 100}"#).is_err());
        let fts: FtsParams = serde_json::from_str(r#"{"cutoff_hz": 0}"#).unwrap();
        assert_eq!((fts.cutoff_hz, fts.accuracy_fraction), (0.0, 0.006));
        let enc: EncoderParams = serde_json::from_str("{}").unwrap();
        assert_eq!(enc.counts_per_rev, 11520);
        let sw: ContactSwitchParams = serde_json::from_str("{}").unwrap();
        assert!(sw.open_threshold_n < sw.close_threshold_n);
        assert!(Imu::new(ImuParams { vibration_damping_ratio: 1.0, ..ImuParams::default() }, DT).is_err());
        assert_eq!(Imu::new(ImuParams { sample_rate_hz: 5000.0, ..ImuParams::default() }, DT).unwrap().sample_period_steps(), 1);
        assert!(Imu::new(ImuParams { sample_rate_hz: -1.0, ..ImuParams::default() }, DT).is_err());
        assert!(Imu::new(ImuParams::default(), 0.0).is_err());
        assert!(ForceTorqueSensor::new(FtsParams { accuracy_fraction: -1.0, ..FtsParams::default() }, DT).is_err());
        assert!(Encoder::new(EncoderParams { gear_ratio: 0.0, ..EncoderParams::default() }, DT).is_err());
    }
}
