//! LipmKalman: the LIPM-based state estimator of thesis section 5.4 — a linear Kalman filter
//! per direction on the LIPM with an external-force state (5.28)–(5.30), the ZMP from the
//! foot force/torque sensors (5.31)–(5.32) as input, the CoG position and velocity from the
//! leg kinematics and the IMU (5.33)–(5.34) as measurement; the estimated CoG state is turned
//! back into inclination and inclination rate.
//!
//! ```text
//! ẍ_c = ω² (x_c − x_zmp) + f_x / m    (+ ΔT_y/(m h): model-error input, not used here, 0)   (5.28)
//! z_l = [x_c, ẋ_c, f_x],  ż_l = A_l z_l + B_l x_zmp,  y_l = [x_c, ẋ_c] = C_l z_l       (5.29)–(5.30)
//! ```
//!
//! Discretisation: exact zero-order hold of (5.29) over the block period `Δt` (ZMP and force
//! constant over the step), with `ω² = g / z_T` from the current CoG height above the stance
//! sole, `c = cosh ωΔt`, `s = sinh ωΔt`:
//!
//! ```text
//! F = [[c, s/ω, (c−1)/(mω²)], [ω s, c, s/(mω)], [0, 0, 1]],   G = [1 − c, −ω s, 0]
//! predict:  z⁻ = F z + G x_zmp,   P⁻ = F P Fᵀ + Q_f                               (5.8)–(5.9)
//! correct:  S = C P⁻ Cᵀ + R_f,  K = P⁻ Cᵀ S⁻¹,  z = z⁻ + K (y − C z⁻),
//!           P = (E − K C) P⁻ (E − K C)ᵀ + K R_f Kᵀ  (Joseph form of (5.12))          (5.10)–(5.12)
//! ```
//!
//! `Q_f = diag(1e−5, 2e−5, 40)`, `R_f = diag(3e−3, 3e−2)` (thesis, after (5.34); taken as
//! the per-step discrete covariances at 1 kHz, SI units m², m²/s², N²), the same in x and y.
//! `m` is the total mass of the URDF model.
//!
//! Measurement (5.33)–(5.34) and ZMP: [`super::kinematics::LegOdometry`] and
//! [`super::zmp::zmp_from_wrenches`]. The CoG and ZMP live in the odometry's world frame (the
//! stance sole is the anchor); only `x_c − x_zmp` enters the dynamics.
//!
//! Frames: `feet` (wrenches) are planning-frame-aligned; the odometry turns the body-frame
//! kinematics into the same axes with the planned heading `ψ` (input `w_d`,
//! `w_d.pos.body_orient_rad.z`, default 0), so both filters run along the planning frame's `x`
//! and `y` (the LIPM is isotropic: `Q`, `R` are the same in x and y). `cog_m`, `zmp_m`,
//! `external_force_n` are in those axes (origin: the first stance sole). The inclinations
//! `[φx, φy]` (in and out) are body-frame: the CoG-state difference below is rotated by `−ψ`
//! into the heading frame, where `∂x_c/∂φx`, `∂y_c/∂φy` act. (The innovation gate is per axis,
//! so it is the one part that depends on the heading.)
//!
//! Back to inclinations (the thesis "transforms the CoG state back to a CoG state error"):
//! to first order the CoG moves by `∂x_c/∂φx ≈ −z_T` per rad of φx (and `∂y_c/∂φy` per rad
//! of φy), so the difference between the estimated and the measured CoG state is an
//! inclination correction:
//!
//! ```text
//! φ̂x = φx,m + (x̂_c − x_c,m) / (∂x_c/∂φx),     φ̂̇x = φ̇x,m + (ẋ̂_c − ẋ_c,m) / (∂x_c/∂φx)
//! ```
//!
//! (same for y with `∂y_c/∂φy`). Because `ẋ_c,m = ∂x_c/∂φx φ̇x,m + …` (5.34), the raw rate
//! cancels: `φ̂̇x ≈ (ẋ̂_c − (A_IT ṙ_T)_x) / (∂x_c/∂φx)`, the filtered CoG velocity minus the
//! joint-motion part.
//!
//! Divergence guard (fault → fall back to a 10 Hz Butterworth of the IMU rates and the raw
//! inclination, then re-initialise): a non-finite state, `tr(P)` above `max_trace`, or a
//! normalised innovation `νᵀ S⁻¹ ν` above `innovation_gate` in either direction; a non-finite
//! input also raises `fault`. The filter re-initialises at the next sane measurement
//! (`z = [x_c,m, ẋ_c,m, 0]`, `P = diag(R_f, initial_force_variance)`) and its estimate is used
//! again after `settle_steps` sane steps; until then, and while the feet are unloaded (ZMP
//! not valid, e.g. in the hoist), the output is the fallback.
//!
//! Ports: the shared estimator ports (module `estimation`): inputs `inclination_rad`,
//! `inclination_rate_rad_per_s` (IMU), `feet` (FTS at the sole points, world-aligned),
//! `theta`, `theta_dot` (motor encoders); outputs `estimated_inclination_rad`,
//! `estimated_inclination_rate_rad_per_s`, `fault`; plus `zmp_m` (Vector2, measured ZMP), `cog_m`
//! (Vector2, estimated `[x̂_c, ŷ_c]`), `external_force_n` (Vector2, `[f̂_x, f̂_y]`), `active`
//! (bool, the Kalman estimate is the output), `trace_p` (f64, `tr P` of x plus y).
//! Params: `urdf` (`robots/lola.urdf`), `q_f` ([1e-5, 2e-5, 40], thesis), `r_f`
//! ([3e-3, 3e-2], thesis), `initial_force_variance_n2` (100, estimate), `max_trace` (1e4,
//! estimate), `innovation_gate` (100, estimate: the 2-DoF χ² quantile is 18 at 1 − 1e-4),
//! `settle_steps` (50, estimate), `fallback_cutoff_hz` (10, thesis section 5.5.2),
//! `min_force_n` (50 N, estimate), `gravity_m_per_s2` (9.81).
//! In RON the fixed-size arrays are tuples: `params: (q_f: (1e-5, 2e-5, 40.0), r_f: (3e-3, 3e-2))`.
//!
//! Tuning (informational, `graphs/ablation/estimator_lipm_kf.ron`, RMSE of φ̇x / φ̇y against
//! the truth over 1–12 s, lag x / y): thesis defaults 5.3e-3 / 3.1e-3 rad/s, 8 / 3 ms;
//! `r_f: (3e-3, 3e-3)` 4.5e-3 / 3.0e-3, 5 / 4 ms; `r_f: (3e-3, 0.3)` 7.8e-3 / 3.8e-3, 12 / 0 ms;
//! `q_f: (1e-5, 2e-5, 4.0)` 6.4e-3 / 3.4e-3, 7 / 0 ms. The defaults stay the thesis values.

use super::butterworth::RateLowPass;
use super::kinematics::{LegOdometry, OdometrySample};
use super::zmp::zmp_from_wrenches;
use super::{all_positive, aux_inputs, finite2, positive};
use crate::model::Model;
use gaitflow_framework::prelude::*;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Matrix3x2, Vector2, Vector3};

/// Params of [`LipmKalman`] (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LipmKalmanParams {
    pub urdf: String,
    /// Diagonal of `Q_f` (position m², velocity m²/s², force N²), per step.
    pub q_f: [f64; 3],
    /// Diagonal of `R_f` (position m², velocity m²/s²).
    pub r_f: [f64; 2],
    /// Initial variance of the force state, N².
    pub initial_force_variance_n2: f64,
    /// Divergence bound on `tr P` (x plus y).
    pub max_trace: f64,
    /// Bound on the normalised innovation squared per direction.
    pub innovation_gate: f64,
    /// Sane steps after a (re-)initialisation before the estimate is used.
    pub settle_steps: u32,
    /// Cutoff of the fallback low-pass on the IMU rates, Hz.
    pub fallback_cutoff_hz: f64,
    /// Minimal total vertical foot force for a valid ZMP, N.
    pub min_force_n: f64,
    pub gravity_m_per_s2: f64,
}

impl Default for LipmKalmanParams {
    fn default() -> Self {
        LipmKalmanParams {
            urdf: "robots/lola.urdf".into(),
            q_f: [1e-5, 2e-5, 40.0],
            r_f: [3e-3, 3e-2],
            initial_force_variance_n2: 100.0,
            max_trace: 1e4,
            innovation_gate: 100.0,
            settle_steps: 50,
            fallback_cutoff_hz: 10.0,
            min_force_n: 50.0,
            gravity_m_per_s2: 9.81,
        }
    }
}

impl LipmKalmanParams {
    pub fn validate(&self) -> Result<(), String> {
        all_positive("q_f", &self.q_f)?;
        all_positive("r_f", &self.r_f)?;
        positive("initial_force_variance_n2", self.initial_force_variance_n2)?;
        positive("max_trace", self.max_trace)?;
        positive("innovation_gate", self.innovation_gate)?;
        positive("min_force_n", self.min_force_n)?;
        positive("gravity_m_per_s2", self.gravity_m_per_s2)
    }
}

/// The Kalman filter of one direction: state `[x_c, ẋ_c, f]`, covariance `P`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LipmAxisKf {
    pub z: Vector3<f64>,
    pub p: Matrix3<f64>,
}

impl LipmAxisKf {
    /// `z = [x, ẋ, 0]`, `P = diag(r_pos, r_vel, p_f)`.
    pub fn init(y: &Vector2<f64>, r: &[f64; 2], p_f: f64) -> Self {
        LipmAxisKf { z: Vector3::new(y.x, y.y, 0.0), p: Matrix3::from_diagonal(&Vector3::new(r[0], r[1], p_f)) }
    }

    /// Exact ZOH transition `(F, G)` of (5.29) (module doc).
    pub fn transition(dt: f64, omega: f64, mass: f64) -> (Matrix3<f64>, Vector3<f64>) {
        let (s, c) = ((omega * dt).sinh(), (omega * dt).cosh());
        let w2 = omega * omega;
        let f = Matrix3::new(c, s / omega, (c - 1.0) / (mass * w2), omega * s, c, s / (mass * omega), 0.0, 0.0, 1.0);
        (f, Vector3::new(1.0 - c, -omega * s, 0.0))
    }

    /// Prediction (5.8)–(5.9).
    pub fn predict(&mut self, f: &Matrix3<f64>, g: &Vector3<f64>, zmp: f64, q: &Matrix3<f64>) {
        self.z = f * self.z + g * zmp;
        self.p = f * self.p * f.transpose() + q;
    }

    /// Correction (5.10)–(5.12) with `y = [x, ẋ]`; returns the normalised innovation squared
    /// `νᵀ S⁻¹ ν`, or `None` if `S` is not invertible.
    pub fn correct(&mut self, y: &Vector2<f64>, r: &Matrix2<f64>) -> Option<f64> {
        let c = Matrix2x3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
        let nu = y - c * self.z;
        let s = c * self.p * c.transpose() + r;
        let s_inv = s.try_inverse()?;
        let k: Matrix3x2<f64> = self.p * c.transpose() * s_inv;
        self.z += k * nu;
        let ikc = Matrix3::identity() - k * c;
        let p = ikc * self.p * ikc.transpose() + k * r * k.transpose();
        self.p = 0.5 * (p + p.transpose());
        Some((nu.transpose() * s_inv * nu)[(0, 0)])
    }

    pub fn is_finite(&self) -> bool {
        self.z.iter().chain(self.p.iter()).all(|x| x.is_finite())
    }
}

/// One estimator output.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LipmEstimate {
    pub inclination_rad: Vector2<f64>,
    pub inclination_rate_rad_per_s: Vector2<f64>,
    /// A guard fired or an input was not finite in this step.
    pub fault: bool,
    /// The Kalman estimate (not the fallback) is the output.
    pub active: bool,
    /// `[x̂_c, ŷ_c]`, world (planning-frame axes, module doc).
    pub cog_m: Vector2<f64>,
    /// `[f̂_x, f̂_y]`, planning-frame axes.
    pub external_force_n: Vector2<f64>,
    /// `tr P` (x plus y).
    pub trace_p: f64,
}

/// The LIPM Kalman filter in x and y with its divergence guard and fallback (module doc).
#[derive(Debug, Clone)]
pub struct LipmKalmanFilter {
    p: LipmKalmanParams,
    dt: f64,
    mass: f64,
    q: Matrix3<f64>,
    r: Matrix2<f64>,
    axes: Option<[LipmAxisKf; 2]>,
    settle: u32,
    fallback: RateLowPass,
    last_incl: Vector2<f64>,
    last: LipmEstimate,
}

impl LipmKalmanFilter {
    pub fn new(p: LipmKalmanParams, dt: f64, mass_kg: f64) -> Result<Self, String> {
        p.validate()?;
        if !(dt.is_finite() && dt > 0.0 && mass_kg.is_finite() && mass_kg > 0.0) {
            return Err(format!("expected a period > 0 and a mass > 0, found {dt} s, {mass_kg} kg"));
        }
        let fallback = RateLowPass::new(p.fallback_cutoff_hz, 1.0 / dt)?;
        Ok(LipmKalmanFilter {
            q: Matrix3::from_diagonal(&Vector3::from(p.q_f)),
            r: Matrix2::from_diagonal(&Vector2::from(p.r_f)),
            p,
            dt,
            mass: mass_kg,
            axes: None,
            settle: 0,
            fallback,
            last_incl: Vector2::zeros(),
            last: LipmEstimate::default(),
        })
    }

    pub fn params(&self) -> &LipmKalmanParams {
        &self.p
    }

    pub fn reset(&mut self) {
        self.axes = None;
        self.settle = 0;
        self.fallback.reset();
        self.last_incl = Vector2::zeros();
        self.last = LipmEstimate::default();
    }

    /// One step. `odo`: the odometry sample (`None`: not finite); `zmp`: the measured ZMP
    /// (`None`: feet unloaded or not finite); `inputs_finite`: all raw inputs were finite.
    pub fn step(
        &mut self,
        incl: &Vector2<f64>,
        rate: &Vector2<f64>,
        odo: Option<&OdometrySample>,
        zmp: Option<Vector2<f64>>,
        inputs_finite: bool,
    ) -> LipmEstimate {
        self.step_at_heading(incl, rate, odo, zmp, inputs_finite, 0.0)
    }

    /// [`step`](Self::step) with the planned heading `ψ` of the upper body in the planning
    /// frame: the filters run along the world (planning-frame) axes of `odo` and `zmp`; the
    /// CoG-state difference is rotated by `−ψ` into the heading frame before it becomes the
    /// inclination correction (module doc). Bitwise `step` at `ψ = 0`.
    pub fn step_at_heading(
        &mut self,
        incl: &Vector2<f64>,
        rate: &Vector2<f64>,
        odo: Option<&OdometrySample>,
        zmp: Option<Vector2<f64>>,
        inputs_finite: bool,
        heading_rad: f64,
    ) -> LipmEstimate {
        let (hs, hc) = if heading_rad.is_finite() { heading_rad.sin_cos() } else { (0.0, 1.0) };
        let to_h = |x: f64, y: f64| Vector2::new(hc * x + hs * y, hc * y - hs * x);
        let (fb_rate, rate_ok) = self.fallback.step(rate);
        let incl_ok = finite2(incl);
        if incl_ok {
            self.last_incl = *incl;
        }
        let mut out = LipmEstimate {
            inclination_rad: self.last_incl,
            inclination_rate_rad_per_s: fb_rate,
            fault: !(rate_ok && incl_ok && inputs_finite && odo.is_some()),
            active: false,
            ..self.last
        };
        let (Some(o), Some(zmp), false) = (odo, zmp, out.fault) else {
            // Unloaded (hoist, flight) or bad input: fall back and start afresh later.
            self.axes = None;
            self.last = out;
            return out;
        };
        let d = o.dcog_dphi_m;
        let height = o.cog_t_m.z;
        if !(height > 0.2 && d.x.abs() > 0.1 && d.y.abs() > 0.1) {
            out.fault = true;
            self.axes = None;
            self.last = out;
            return out;
        }
        let y = [Vector2::new(o.cog_m.x, o.cog_velocity_m_per_s.x), Vector2::new(o.cog_m.y, o.cog_velocity_m_per_s.y)];
        let Some(axes) = &mut self.axes else {
            self.axes = Some([0, 1].map(|i| LipmAxisKf::init(&y[i], &self.p.r_f, self.p.initial_force_variance_n2)));
            self.settle = self.p.settle_steps;
            self.last = out;
            return out;
        };
        let omega = (self.p.gravity_m_per_s2 / height).sqrt();
        let (f, g) = LipmAxisKf::transition(self.dt, omega, self.mass);
        let mut sane = true;
        for i in 0..2 {
            axes[i].predict(&f, &g, zmp[i], &self.q);
            match axes[i].correct(&y[i], &self.r) {
                Some(nis) if nis <= self.p.innovation_gate => {}
                _ => sane = false,
            }
        }
        let trace = axes[0].p.trace() + axes[1].p.trace();
        if !(sane && axes.iter().all(LipmAxisKf::is_finite) && trace <= self.p.max_trace) {
            out.fault = true;
            self.axes = None;
            self.last = out;
            return out;
        }
        out.cog_m = Vector2::new(axes[0].z.x, axes[1].z.x);
        out.external_force_n = Vector2::new(axes[0].z.z, axes[1].z.z);
        out.trace_p = trace;
        if self.settle > 0 {
            self.settle -= 1;
        } else {
            let (ep, ev) = (to_h(axes[0].z.x - y[0].x, axes[1].z.x - y[1].x), to_h(axes[0].z.y - y[0].y, axes[1].z.y - y[1].y));
            let dphi = Vector2::new(ep.x / d.x, ep.y / d.y);
            let dphid = Vector2::new(ev.x / d.x, ev.y / d.y);
            let est = (incl + dphi, rate + dphid);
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

/// Block adapter of [`LipmKalmanFilter`] with [`LegOdometry`] and [`zmp_from_wrenches`].
pub struct LipmKalman {
    kf: LipmKalmanFilter,
    odo: LegOdometry,
    last_zmp: Vector2<f64>,
    incl: In<Vector2<f64>>,
    rate: In<Vector2<f64>>,
    aux: super::AuxInputs,
    o_incl: Out<Vector2<f64>>,
    o_rate: Out<Vector2<f64>>,
    o_fault: Out<bool>,
    o_zmp: Out<Vector2<f64>>,
    o_cog: Out<Vector2<f64>>,
    o_force: Out<Vector2<f64>>,
    o_active: Out<bool>,
    o_trace: Out<f64>,
}

impl BlockKind for LipmKalman {
    const KIND: &'static str = "LipmKalman";
    const SOURCE: &'static str = include_str!("lipm_kf.rs");
    type Params = LipmKalmanParams;

    fn build(p: LipmKalmanParams, b: &mut Build<'_>) -> Result<Self, String> {
        let dt = b.require_period()?;
        let path = b.path(&p.urdf);
        let model = Model::from_urdf_file(&path).map_err(|e| format!("urdf `{}`: {e}", path.display()))?;
        let mass = model.total_mass();
        Ok(LipmKalman {
            kf: LipmKalmanFilter::new(p, dt, mass)?,
            odo: LegOdometry::new(model)?,
            last_zmp: Vector2::zeros(),
            incl: b.input("inclination_rad", "IMU inclination [φx, φy], rad"),
            rate: b.input("inclination_rate_rad_per_s", "IMU inclination rate [φ̇x, φ̇y], rad/s"),
            aux: aux_inputs(b),
            o_incl: b.output("estimated_inclination_rad", "estimated inclination, rad"),
            o_rate: b.output("estimated_inclination_rate_rad_per_s", "estimated inclination rate, rad/s"),
            o_fault: b.output("fault", "an input was not finite or the divergence guard fired (fallback output)"),
            o_zmp: b.output("zmp_m", "measured ZMP (5.31)-(5.32), world [x, y], m (last valid held)"),
            o_cog: b.output("cog_m", "estimated CoG [x̂_c, ŷ_c], m"),
            o_force: b.output("external_force_n", "estimated external force [f̂_x, f̂_y], N"),
            o_active: b.output("active", "the Kalman estimate is the output (else the Butterworth fallback)"),
            o_trace: b.output("trace_p", "tr P (x plus y)"),
        })
    }
}

impl Block for LipmKalman {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let incl = *cx.get(&self.incl);
        let rate = *cx.get(&self.rate);
        let feet = *cx.get(&self.aux.0);
        let theta = cx.get(&self.aux.1);
        let theta_dot = cx.get(&self.aux.2);
        let feet_ok = feet.force_n.iter().chain(feet.torque_nm.iter()).all(|v| v.iter().all(|x| x.is_finite()));
        let (psi, psi_d) = super::planned_heading(cx.get(&self.aux.3));
        let odo = self.odo.update_at_heading(theta, theta_dot, &incl, &rate, [feet.force_n[0].z, feet.force_n[1].z], psi, psi_d);
        let zmp = odo.as_ref().and_then(|o| zmp_from_wrenches(&feet, &o.soles_m, 0.0, self.kf.params().min_force_n));
        if let Some(z) = zmp {
            self.last_zmp = z;
        }
        let e = self.kf.step_at_heading(&incl, &rate, odo.as_ref(), zmp, feet_ok, psi);
        cx.set(&self.o_incl, e.inclination_rad);
        cx.set(&self.o_rate, e.inclination_rate_rad_per_s);
        cx.set(&self.o_fault, e.fault);
        cx.set(&self.o_zmp, self.last_zmp);
        cx.set(&self.o_cog, e.cog_m);
        cx.set(&self.o_force, e.external_force_n);
        cx.set(&self.o_active, e.active);
        cx.set(&self.o_trace, e.trace_p);
        Ok(())
    }

    fn reset(&mut self) {
        self.kf.reset();
        self.odo.reset();
        self.last_zmp = Vector2::zeros();
    }
}
