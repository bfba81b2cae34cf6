//! Butterworth: the "Simple" estimator of thesis section 5.5.2 — a second-order Butterworth
//! low-pass (10 Hz cutoff) on the inclination rates `φ̇x`, `φ̇y`; the inclinations are passed
//! through unfiltered.
//!
//! ```text
//! K = tan(π f_c / f_s)                     (bilinear transform, prewarped to f_c)
//! b = K² / (1 + √2 K + K²) · [1, 2, 1]
//! a = [1, 2 (K² − 1) / (1 + √2 K + K²), (1 − √2 K + K²) / (1 + √2 K + K²)]
//! y_k = b0 x_k + b1 x_{k−1} + b2 x_{k−2} − a1 y_{k−1} − a2 y_{k−2}
//! ```
//!
//! These are exactly the coefficients of SciPy's `butter(2, f_c, fs=f_s)` (e.g. 10 Hz at
//! 1 kHz: `b0 = 9.4469184384015083e-4`, `a1 = −1.9111970674260733`, `a2 = 0.9149758348014340`;
//! `blocks/tests/estimation_butterworth.rs` checks them against 40-digit reference values).
//! The filter runs in transposed direct form II. `f_s` is the block's own rate. The state is
//! initialised at the first finite sample as if that value had been constant forever (no
//! start-up transient). A non-finite input sample is not filtered: the last output is held
//! and `fault` raised for that step.
//!
//! Ports: inputs `inclination_rad`, `inclination_rate_rad_per_s` (Vector2, IMU), optional
//! `feet`, `theta`, `theta_dot` (ignored; declared so the estimator kinds are swappable, see
//! the `estimation` module). Outputs `estimated_inclination_rad` (the input),
//! `estimated_inclination_rate_rad_per_s` (filtered), `fault` (bool).
//! Params: `cutoff_hz` (10, thesis section 5.5.2), `order` (2, the only one supported; thesis).

use super::{aux_inputs, finite2};
use gaitflow_framework::prelude::*;
use nalgebra::Vector2;

/// Coefficients `(b, a)` (with `a[0] = 1`) of the 2nd-order Butterworth low-pass with cutoff
/// `fc_hz` at sample rate `fs_hz` (module doc). Errors unless `0 < fc < fs/2`.
pub fn butter2_coefficients(fc_hz: f64, fs_hz: f64) -> Result<([f64; 3], [f64; 3]), String> {
    if !(fc_hz.is_finite() && fs_hz.is_finite() && fc_hz > 0.0 && fc_hz < 0.5 * fs_hz) {
        return Err(format!("cutoff_hz: expected 0 < f_c < f_s/2 = {} Hz, found {fc_hz} Hz", 0.5 * fs_hz));
    }
    let k = (std::f64::consts::PI * fc_hz / fs_hz).tan();
    let s2 = std::f64::consts::SQRT_2;
    let den = 1.0 + s2 * k + k * k;
    let b0 = k * k / den;
    Ok(([b0, 2.0 * b0, b0], [1.0, 2.0 * (k * k - 1.0) / den, (1.0 - s2 * k + k * k) / den]))
}

/// One channel of a second-order IIR filter in transposed direct form II.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Butterworth2 {
    /// Numerator `b0, b1, b2`.
    pub b: [f64; 3],
    /// Denominator `1, a1, a2`.
    pub a: [f64; 3],
    z1: f64,
    z2: f64,
    started: bool,
    last: f64,
}

impl Butterworth2 {
    /// The low-pass of [`butter2_coefficients`].
    pub fn new(fc_hz: f64, fs_hz: f64) -> Result<Self, String> {
        let (b, a) = butter2_coefficients(fc_hz, fs_hz)?;
        Ok(Self::from_coefficients(b, a))
    }

    /// Any second-order section (`a[0]` must be 1).
    pub fn from_coefficients(b: [f64; 3], a: [f64; 3]) -> Self {
        Butterworth2 { b, a, z1: 0.0, z2: 0.0, started: false, last: 0.0 }
    }

    /// Sets the state to the steady state of a constant input `x` (output `x`, unit DC gain).
    pub fn reset_to(&mut self, x: f64) {
        let (b, a) = (self.b, self.a);
        self.z2 = (b[2] - a[2]) * x;
        self.z1 = (b[1] - a[1]) * x + self.z2;
        self.started = true;
        self.last = x;
    }

    /// Forgets the state (the next finite sample re-initialises it).
    pub fn reset(&mut self) {
        self.z1 = 0.0;
        self.z2 = 0.0;
        self.started = false;
        self.last = 0.0;
    }

    /// Filters the zero-initialised sequence: the first sample does not re-initialise the state
    /// (for comparison with textbook implementations).
    pub fn step_raw(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.z1;
        self.z1 = self.b[1] * x - self.a[1] * y + self.z2;
        self.z2 = self.b[2] * x - self.a[2] * y;
        self.started = true;
        self.last = y;
        y
    }

    /// One sample; the first finite sample initialises the steady state. A non-finite sample
    /// (or a non-finite result) leaves the state unchanged and returns `None`.
    pub fn step(&mut self, x: f64) -> Option<f64> {
        if !x.is_finite() {
            return None;
        }
        if !self.started {
            self.reset_to(x);
            return Some(x);
        }
        let (z1, z2) = (self.z1, self.z2);
        let y = self.step_raw(x);
        if !(y.is_finite() && self.z1.is_finite() && self.z2.is_finite()) {
            self.z1 = z1;
            self.z2 = z2;
            return None;
        }
        Some(y)
    }

    /// The last output.
    pub fn last(&self) -> f64 {
        self.last
    }
}

/// The two-channel rate filter: `[φ̇x, φ̇y]` filtered, hold-last-good on a non-finite sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateLowPass {
    ch: [Butterworth2; 2],
}

impl RateLowPass {
    pub fn new(fc_hz: f64, fs_hz: f64) -> Result<Self, String> {
        let f = Butterworth2::new(fc_hz, fs_hz)?;
        Ok(RateLowPass { ch: [f, f] })
    }

    /// Filters one sample; returns the output (last good on a bad sample) and `true` if the
    /// sample was used.
    pub fn step(&mut self, x: &Vector2<f64>) -> (Vector2<f64>, bool) {
        let mut ok = true;
        let mut y = Vector2::zeros();
        for i in 0..2 {
            match self.ch[i].step(x[i]) {
                Some(v) => y[i] = v,
                None => {
                    ok = false;
                    y[i] = self.ch[i].last();
                }
            }
        }
        (y, ok)
    }

    pub fn reset(&mut self) {
        self.ch.iter_mut().for_each(Butterworth2::reset);
    }
}

/// Params of [`Butterworth`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ButterworthParams {
    /// Cutoff frequency, Hz (thesis section 5.5.2: 10 Hz).
    pub cutoff_hz: f64,
    /// Filter order (thesis: 2; only 2 is implemented).
    pub order: u32,
}

impl Default for ButterworthParams {
    fn default() -> Self {
        ButterworthParams { cutoff_hz: 10.0, order: 2 }
    }
}

/// Block adapter of [`RateLowPass`] (module doc).
pub struct Butterworth {
    filter: RateLowPass,
    last_incl: Vector2<f64>,
    incl: In<Vector2<f64>>,
    rate: In<Vector2<f64>>,
    _aux: super::AuxInputs,
    o_incl: Out<Vector2<f64>>,
    o_rate: Out<Vector2<f64>>,
    fault: Out<bool>,
}

impl BlockKind for Butterworth {
    const KIND: &'static str = "Butterworth";
    const SOURCE: &'static str = include_str!("butterworth.rs");
    type Params = ButterworthParams;

    fn build(p: ButterworthParams, b: &mut Build<'_>) -> Result<Self, String> {
        if p.order != 2 {
            return Err(format!("order: only 2 is implemented (thesis section 5.5.2), found {}", p.order));
        }
        let dt = b.require_period()?;
        let filter = RateLowPass::new(p.cutoff_hz, 1.0 / dt)?;
        Ok(Butterworth {
            filter,
            last_incl: Vector2::zeros(),
            incl: b.input("inclination_rad", "IMU inclination [φx, φy], rad"),
            rate: b.input("inclination_rate_rad_per_s", "IMU inclination rate [φ̇x, φ̇y], rad/s"),
            _aux: aux_inputs(b),
            o_incl: b.output("estimated_inclination_rad", "inclination (passed through), rad"),
            o_rate: b.output("estimated_inclination_rate_rad_per_s", "low-pass filtered inclination rate, rad/s"),
            fault: b.output("fault", "an input sample was not finite (last good value held)"),
        })
    }
}

impl Block for Butterworth {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let incl = *cx.get(&self.incl);
        let rate = *cx.get(&self.rate);
        let mut fault = false;
        if finite2(&incl) {
            self.last_incl = incl;
        } else {
            fault = true;
        }
        let (y, ok) = self.filter.step(&rate);
        cx.set(&self.o_incl, self.last_incl);
        cx.set(&self.o_rate, y);
        cx.set(&self.fault, fault || !ok);
        Ok(())
    }

    fn reset(&mut self) {
        self.filter.reset();
        self.last_incl = Vector2::zeros();
    }
}
