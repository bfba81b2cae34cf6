//! The process model of the EKF state estimator (thesis section 5.2.2): the planar two-DoF
//! model of section 4.3.1 (4.6)–(4.15) **without** its feedback control (4.16)–(4.18), driven
//! by the task space of the real stabilisation `w_mod` (feet, body, foot angles `α`, `α̇`),
//! extended by an external horizontal force on the body (5.13)–(5.14) and the model-error
//! input `ΔT` (5.26). Plain Rust, generic over the scalar so that the Jacobian comes from
//! forward-mode dual numbers ([`Dual5`]) — exact to rounding, no finite differences.
//!
//! State `x_f = [z, φ, ż, φ̇, f_ext]` (model convention of `prediction::input`: `φ = −φx`
//! sagittal, `φ = −φy` lateral). With the mass sums `m̄a = Σ_j m_j a_j` over the body mass and
//! the two foot masses (as `prediction::eom`, including its sign of `m̄x z̈`, derived from
//! (4.7)):
//!
//! ```text
//! M = [[m, −(m̄x c_φ + m̄z s_φ)], [−(m̄x c_φ + m̄z s_φ), m̄(x² + z²) + Θ]]                  (4.14)
//! h1 = m g + m̄z̈ c_φ − m̄ẍ s_φ − φ̇² (m̄z c_φ − m̄x s_φ) − 2 φ̇ (m̄ẋ c_φ + m̄ż s_φ)
//! h2 = m̄zẍ − m̄xz̈ + 2 φ̇ (m̄xẋ + m̄zż) − g (m̄x c_φ + m̄z s_φ)
//! Δz_i = z − x_fk s_φ + z_fk c_φ + σ_i (l/2) sin(α_k + φ) − z_0                            (4.10)
//! Δż_i = (4.11),  ∂Δz_i/∂φ = −x_fk c_φ − z_fk s_φ + σ_i (l/2) cos(α_k + φ)
//! λ = Σ_i [1, ∂Δz_i/∂φ]ᵀ F_zi                                                            (4.13)
//! J_bᵀ f_ext = [0, (z_b c_φ − x_b s_φ) f_ext]ᵀ     (f_ext along x_I on the body mass)    (5.13)
//! M q̈ + h = λ + J_bᵀ f_ext + [0, 1]ᵀ ΔT                                                   (5.26)
//! ḟ_ext = 0                                                                                (5.14)
//! x_f,k+1 = x_f,k + Δt [q̇; q̈; 0]   (explicit Euler)                                       (5.15)
//! ```
//!
//! Regularised contact ("the contact forces λ are due to the unilateral spring only
//! C⁰-continuous. Therefore a regularization term has to be used", 5.2.2): with the
//! penetration `p = −Δz`, the softplus `sp_ε(x) = ε ln(1 + e^{x/ε})` and the logistic
//! `σ_ε(x) = 1 / (1 + e^{−x/ε})`,
//!
//! ```text
//! F_zi = sp_εF( k_c sp_εz(p) − d_c Δż_i σ_εz(p) )
//! ```
//!
//! which is C^∞, tends to the unilateral spring/damper `max(0, −k Δz − d Δż)` of (4.14) for
//! `ε → 0`, and is exactly zero far from the ground. Defaults `ε_z = 0.05 mm` (the static
//! compression is ≈ 1 mm), `ε_F = 2 N` (estimates).
//!
//! Foot geometry: the two contacts of a foot sit at `u = c ∓ l/2` along the foot's axis from
//! its reference point (`c` = [`EkfModel::sole_offset_m`]; the vertical offset of a point at
//! `u` is `−u sin(α + φ)`, so `Δz_i` of (4.10) gains `−c sin(α_k + φ)`, its rate
//! `−c cos(α_k + φ)(φ̇ + α̇_k)`, its lever `∂Δz_i/∂φ` gains `−c cos(α_k + φ)`). The two
//! contacts stand for the whole sole: with the sole's centre, vertical and rotational
//! stiffness right, a foot tilt `α + φ` gives the robot's centre of pressure; with them wrong,
//! the tilt that the real sole needs to carry the robot reads as a moment that only `f_ext`
//! can balance (see [`super::ekf`], "Foot model").
//!
//! The input of one plane, [`AxisInput`], is built from a `w_mod` sample by
//! [`AxisInput::from_task_space`]. Frames: `w_mod` is in the planning frame `P`; the two
//! planes are the sagittal and lateral planes of the heading frame `H` (`P` rotated about `z`
//! by the planned heading `ψ = w_mod.pos.body_orient_rad.z`, the frame `T` that "rotates
//! with the robot", thesis 3.2.4, 4.5), in which the measured inclinations `φx`, `φy`
//! (body-frame quantities, (3.6)–(3.10)) are the plane angles. So every horizontal position,
//! velocity and acceleration of `w_mod` is rotated by `−ψ` (the current `ψ`; the frame is
//! re-anchored every tick, its rotation rate neglected as its translation rate is); the foot
//! angles (relative to the upper body) and inclinations are not rotated. Feet
//! `r_fi = r_CoG + r_CoG,Fi`, body mass
//! `r_b = (m r_CoG − m_f (r_f1 + r_f2)) / m_b` (footnote 1 of 4.3.1), positions relative to
//! the midpoint between the feet of the current tick (the frame `T` "does not translate in the
//! horizontal plane": its horizontal origin is re-anchored every tick, velocities and
//! accelerations are the inertial ones, so no inertial force is missing), foot
//! angles relative to `T`: `α = pitch_foot − φx,d` (sagittal), `α = −(roll_foot + φy,d)`
//! (lateral) (foot orientation relative to the upper body plus the body's planned
//! inclination, small-angle sum, model sign convention).

use crate::prediction::{ModelParams, PlanarKin, Plane};
use crate::signals::TaskSpaceSample;
use nalgebra::{Matrix5, Vector5};
use std::ops::{Add, Div, Mul, Neg, Sub};

/// The scalar operations the model needs; implemented by `f64` and [`Dual5`].
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    fn cst(v: f64) -> Self;
    fn val(self) -> f64;
    fn sin_cos(self) -> (Self, Self);
    /// `ε ln(1 + e^{x/ε})`.
    fn softplus(self, eps: f64) -> Self;
    /// `1 / (1 + e^{−x/ε})`.
    fn logistic(self, eps: f64) -> Self;
}

fn softplus_f64(x: f64, eps: f64) -> f64 {
    let u = x / eps;
    if u > 35.0 {
        x
    } else if u < -35.0 {
        eps * u.exp()
    } else {
        eps * u.exp().ln_1p()
    }
}

fn logistic_f64(x: f64, eps: f64) -> f64 {
    let u = x / eps;
    if u >= 0.0 {
        1.0 / (1.0 + (-u).exp())
    } else {
        let e = u.exp();
        e / (1.0 + e)
    }
}

impl Real for f64 {
    #[inline]
    fn cst(v: f64) -> Self {
        v
    }
    #[inline]
    fn val(self) -> f64 {
        self
    }
    #[inline]
    fn sin_cos(self) -> (Self, Self) {
        f64::sin_cos(self)
    }
    #[inline]
    fn softplus(self, eps: f64) -> Self {
        softplus_f64(self, eps)
    }
    #[inline]
    fn logistic(self, eps: f64) -> Self {
        logistic_f64(self, eps)
    }
}

/// A forward-mode dual number with five partial derivatives (one per EKF state).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Dual5 {
    pub v: f64,
    pub d: [f64; 5],
}

impl Dual5 {
    /// The `i`-th independent variable with value `v`.
    pub fn var(v: f64, i: usize) -> Self {
        let mut d = [0.0; 5];
        d[i] = 1.0;
        Dual5 { v, d }
    }
    #[inline]
    fn chain(self, v: f64, dv: f64) -> Self {
        Dual5 { v, d: self.d.map(|x| x * dv) }
    }
}

impl Add for Dual5 {
    type Output = Self;
    #[inline]
    fn add(self, o: Self) -> Self {
        Dual5 { v: self.v + o.v, d: std::array::from_fn(|i| self.d[i] + o.d[i]) }
    }
}
impl Sub for Dual5 {
    type Output = Self;
    #[inline]
    fn sub(self, o: Self) -> Self {
        Dual5 { v: self.v - o.v, d: std::array::from_fn(|i| self.d[i] - o.d[i]) }
    }
}
// The product and quotient rules need `+`/`−` inside `Mul`/`Div`.
#[allow(clippy::suspicious_arithmetic_impl)]
impl Mul for Dual5 {
    type Output = Self;
    #[inline]
    fn mul(self, o: Self) -> Self {
        Dual5 { v: self.v * o.v, d: std::array::from_fn(|i| self.d[i] * o.v + self.v * o.d[i]) }
    }
}
#[allow(clippy::suspicious_arithmetic_impl)]
impl Div for Dual5 {
    type Output = Self;
    #[inline]
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.v;
        let v = self.v * inv;
        Dual5 { v, d: std::array::from_fn(|i| (self.d[i] - v * o.d[i]) * inv) }
    }
}
impl Neg for Dual5 {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        Dual5 { v: -self.v, d: self.d.map(|x| -x) }
    }
}
impl Add<f64> for Dual5 {
    type Output = Self;
    #[inline]
    fn add(self, o: f64) -> Self {
        Dual5 { v: self.v + o, d: self.d }
    }
}
impl Sub<f64> for Dual5 {
    type Output = Self;
    #[inline]
    fn sub(self, o: f64) -> Self {
        Dual5 { v: self.v - o, d: self.d }
    }
}
impl Mul<f64> for Dual5 {
    type Output = Self;
    #[inline]
    fn mul(self, o: f64) -> Self {
        Dual5 { v: self.v * o, d: self.d.map(|x| x * o) }
    }
}
impl Div<f64> for Dual5 {
    type Output = Self;
    #[inline]
    fn div(self, o: f64) -> Self {
        self * (1.0 / o)
    }
}

impl Real for Dual5 {
    #[inline]
    fn cst(v: f64) -> Self {
        Dual5 { v, d: [0.0; 5] }
    }
    #[inline]
    fn val(self) -> f64 {
        self.v
    }
    #[inline]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.v.sin_cos();
        (self.chain(s, c), self.chain(c, -s))
    }
    #[inline]
    fn softplus(self, eps: f64) -> Self {
        self.chain(softplus_f64(self.v, eps), logistic_f64(self.v, eps))
    }
    #[inline]
    fn logistic(self, eps: f64) -> Self {
        let s = logistic_f64(self.v, eps);
        self.chain(s, s * (1.0 - s) / eps)
    }
}

/// The input `u_k` of one plane (5.13): planned-and-modified kinematics in the frame `T`,
/// foot angles and the model-error moment.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AxisInput {
    /// Body mass point `r_b` (CoG without the feet).
    pub body: PlanarKin,
    /// Foot centres at sole level `[right, left]`.
    pub feet: [PlanarKin; 2],
    /// Foot angles `α` relative to `T`, rad, and their rates, rad/s.
    pub alpha_rad: [f64; 2],
    pub alpha_rate_rad_per_s: [f64; 2],
    /// Model-error moment `ΔT` of (5.26) (generalised torque conjugate to `φ`), N·m.
    pub delta_t_nm: f64,
}

impl AxisInput {
    /// The input of `plane` from a `w_mod` sample (module doc); `None` if the sample is not
    /// valid or not finite.
    pub fn from_task_space(w: &TaskSpaceSample, plane: Plane, p: &ModelParams) -> Option<Self> {
        if !w.valid {
            return None;
        }
        let (m, mf) = (p.total_mass_kg, p.foot_mass_kg);
        let mb = p.body_mass_kg();
        // `w` is in the planning frame P; the plane is one of the heading frame H (P rotated by
        // the planned heading ψ, module doc): the plane's horizontal coordinate of a P vector
        // `v` is `c v_x + s v_y` (sagittal) or `−s v_x + c v_y` (lateral). Exact at ψ = 0.
        let (s, c) = w.pos.body_orient_rad.z.sin_cos();
        let hor = |v: &nalgebra::Vector3<f64>| match plane {
            Plane::Sagittal => c * v.x + s * v.y,
            Plane::Lateral => c * v.y - s * v.x,
        };
        let kin = |pos: nalgebra::Vector3<f64>, vel: nalgebra::Vector3<f64>, acc: nalgebra::Vector3<f64>| PlanarKin {
            x: hor(&pos),
            z: pos.z,
            xd: hor(&vel),
            zd: vel.z,
            xdd: hor(&acc),
            zdd: acc.z,
        };
        let cog = kin(w.pos.cog_m, w.vel.cog_m, w.acc.cog_m);
        let mut feet = [0, 1].map(|i| {
            kin(w.pos.cog_m + w.pos.foot_rel_cog_m[i], w.vel.cog_m + w.vel.foot_rel_cog_m[i], w.acc.cog_m + w.acc.foot_rel_cog_m[i])
        });
        let lin = |c: f64, f0: f64, f1: f64| (m * c - mf * (f0 + f1)) / mb;
        let mut body = PlanarKin {
            x: lin(cog.x, feet[0].x, feet[1].x),
            z: lin(cog.z, feet[0].z, feet[1].z),
            xd: lin(cog.xd, feet[0].xd, feet[1].xd),
            zd: lin(cog.zd, feet[0].zd, feet[1].zd),
            xdd: lin(cog.xdd, feet[0].xdd, feet[1].xdd),
            zdd: lin(cog.zdd, feet[0].zdd, feet[1].zdd),
        };
        // Horizontal origin of T: the feet's midpoint of this tick (module doc). Only the
        // positions are shifted: T does not translate, so velocities and accelerations stay
        // the inertial ones. (Subtracting the midpoint's velocity and acceleration too made T
        // an accelerating frame without its inertial force — the swing foot drags the
        // midpoint: walking forward with 0.4 m steps, graphs/sweeps/estimators.ron `std`, the
        // EKF's φ̇x RMSE was 0.066 rad/s with it and is 0.0081 rad/s without it.)
        let ox = 0.5 * (feet[0].x + feet[1].x);
        for k in feet.iter_mut().chain(std::iter::once(&mut body)) {
            k.x -= ox;
        }
        let (alpha_rad, alpha_rate_rad_per_s) = match plane {
            Plane::Sagittal => (
                [0, 1].map(|i| w.pos.foot_orient_rad[i].y - w.pos.body_orient_rad.x),
                [0, 1].map(|i| w.vel.foot_orient_rad[i].y - w.vel.body_orient_rad.x),
            ),
            Plane::Lateral => (
                [0, 1].map(|i| -(w.pos.foot_orient_rad[i].x + w.pos.body_orient_rad.y)),
                [0, 1].map(|i| -(w.vel.foot_orient_rad[i].x + w.vel.body_orient_rad.y)),
            ),
        };
        let u = AxisInput { body, feet, alpha_rad, alpha_rate_rad_per_s, delta_t_nm: 0.0 };
        u.is_finite().then_some(u)
    }

    pub fn is_finite(&self) -> bool {
        let k = |k: &PlanarKin| [k.x, k.z, k.xd, k.zd, k.xdd, k.zdd].iter().all(|v| v.is_finite());
        k(&self.body)
            && self.feet.iter().all(k)
            && self.alpha_rad.iter().chain(&self.alpha_rate_rad_per_s).all(|v| v.is_finite())
            && self.delta_t_nm.is_finite()
    }
}

/// The EKF process model of one plane (module doc).
#[derive(Clone, Debug)]
pub struct EkfModel {
    pub p: ModelParams,
    /// Centre of the two contacts ahead of the foot reference point along the foot's axis,
    /// m (module doc, "Foot geometry"); 0 puts them at `±l/2` about it, as (4.10).
    pub sole_offset_m: f64,
    /// `ε_z` of the contact regularisation, m.
    pub contact_smoothing_m: f64,
    /// `ε_F` of the contact regularisation, N.
    pub force_smoothing_n: f64,
}

/// The continuous-time right-hand side, its generalised contact forces and accelerations.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ModelEval<T> {
    /// `[ż, φ̇, z̈, φ̈, 0]`.
    pub xdot: [T; 5],
    /// Sum of the four regularised contact forces, N.
    pub contact_force_n: T,
}

impl EkfModel {
    pub fn new(p: ModelParams, contact_smoothing_m: f64, force_smoothing_n: f64) -> Result<Self, String> {
        p.validate()?;
        for (n, v) in [("contact_smoothing_m", contact_smoothing_m), ("force_smoothing_n", force_smoothing_n)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{n}: expected a finite value > 0, found {v}"));
            }
        }
        Ok(EkfModel { p, sole_offset_m: 0.0, contact_smoothing_m, force_smoothing_n })
    }

    /// The same model with the contacts centred `offset_m` ahead of the foot reference point.
    pub fn with_sole_offset(self, offset_m: f64) -> Result<Self, String> {
        if !offset_m.is_finite() {
            return Err(format!("sole_offset_m: expected a finite value, found {offset_m}"));
        }
        Ok(EkfModel { sole_offset_m: offset_m, ..self })
    }

    /// `ẋ_f = f_c(x_f, u)` (module doc), generic over the scalar.
    #[inline]
    pub fn eval<T: Real>(&self, u: &AxisInput, x: &[T; 5]) -> ModelEval<T> {
        let p = &self.p;
        let [z, phi, zd, phid, f] = *x;
        let (s, c) = phi.sin_cos();
        let (mb, mf, g) = (p.body_mass_kg(), p.foot_mass_kg, p.gravity_m_per_s2);
        // Mass sums (input only: plain f64).
        let (mut m, mut mx, mut mz, mut mxd, mut mzd, mut mxdd, mut mzdd, mut mr2, mut mrrd, mut mzx) =
            (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for (k, mj) in [(&u.body, mb), (&u.feet[0], mf), (&u.feet[1], mf)] {
            m += mj;
            mx += mj * k.x;
            mz += mj * k.z;
            mxd += mj * k.xd;
            mzd += mj * k.zd;
            mxdd += mj * k.xdd;
            mzdd += mj * k.zdd;
            mr2 += mj * (k.x * k.x + k.z * k.z);
            mrrd += mj * (k.x * k.xd + k.z * k.zd);
            mzx += mj * (k.z * k.xdd - k.x * k.zdd);
        }
        let a = c * mx + s * mz;
        let (m11, m12, m22) = (m, -a, p.inertia_kg_m2 + mr2);
        let h1 = (c * mzdd - s * mxdd) + m * g - phid * phid * (c * mz - s * mx) - phid * (c * mxd + s * mzd) * 2.0;
        let h2 = phid * (2.0 * mrrd) + mzx - a * g;
        // Contacts (4.10), (4.11), (4.13) with the regularised force.
        let half = 0.5 * p.foot_length_m;
        let (kc, dc) = (p.contact_stiffness_n_per_m, p.contact_damping_ns_per_m);
        let (ez, ef) = (self.contact_smoothing_m, self.force_smoothing_n);
        let off = self.sole_offset_m;
        let mut lz = T::cst(0.0);
        let mut lphi = T::cst(0.0);
        for (k, ft) in u.feet.iter().enumerate() {
            let (spsi, cpsi) = (phi + u.alpha_rad[k]).sin_cos();
            let psid = phid + u.alpha_rate_rad_per_s[k];
            // The sole centre `off` ahead of the reference point along the foot (module doc).
            let base = z - s * ft.x + c * ft.z - p.ground_height_m - spsi * off;
            let based = zd - s * ft.xd - c * phid * ft.x + c * ft.zd - s * phid * ft.z - cpsi * psid * off;
            let dbase = -(c * ft.x) - s * ft.z - cpsi * off;
            for sigma in [-1.0, 1.0] {
                let dz = base + spsi * (sigma * half);
                let dzd = based + cpsi * psid * (sigma * half);
                let pen = -dz;
                let fz = (pen.softplus(ez) * kc - dzd * pen.logistic(ez) * dc).softplus(ef);
                lz = lz + fz;
                lphi = lphi + fz * (dbase + cpsi * (sigma * half));
            }
        }
        // External force through J_b (5.13) and the model error (5.26).
        let fphi = lphi + f * (c * u.body.z - s * u.body.x) + u.delta_t_nm;
        let (r1, r2) = (lz - h1, fphi - h2);
        let det = -(m12 * m12) + m22 * m11;
        let zdd = (r1 * m22 - m12 * r2) / det;
        let phidd = (r2 * m11 - m12 * r1) / det;
        ModelEval { xdot: [zd, phid, zdd, phidd, T::cst(0.0)], contact_force_n: lz }
    }

    /// `f_c(x, u)` in f64.
    pub fn derivative(&self, u: &AxisInput, x: &Vector5<f64>) -> Vector5<f64> {
        Vector5::from(self.eval::<f64>(u, &[x[0], x[1], x[2], x[3], x[4]]).xdot)
    }

    /// `f_c(x, u)` and its Jacobian `∂f_c/∂x` (forward-mode dual numbers).
    pub fn derivative_and_jacobian(&self, u: &AxisInput, x: &Vector5<f64>) -> (Vector5<f64>, Matrix5<f64>) {
        let xd: [Dual5; 5] = std::array::from_fn(|i| Dual5::var(x[i], i));
        let e = self.eval(u, &xd);
        let f = Vector5::from_fn(|i, _| e.xdot[i].v);
        let j = Matrix5::from_fn(|i, k| e.xdot[i].d[k]);
        (f, j)
    }

    /// The explicit Euler step (5.15) and its Jacobian `A = E + Δt ∂f_c/∂x`.
    pub fn discrete(&self, u: &AxisInput, x: &Vector5<f64>, dt: f64) -> (Vector5<f64>, Matrix5<f64>, f64) {
        let (f, j) = self.derivative_and_jacobian(u, x);
        (x + f * dt, Matrix5::identity() + j * dt, f[3])
    }

    /// Static contact equilibrium `z` (`z̈ = 0` for `ż = φ̇ = 0`, `f_ext = 0`) at inclination
    /// `phi`, by Newton's method on the regularised contact (a smooth counterpart of
    /// Algorithm 1, section 4.3.6). `None` if it does not converge (e.g. no foot near the
    /// ground).
    pub fn equilibrium_z(&self, u: &AxisInput, phi: f64) -> Option<f64> {
        let p = &self.p;
        let mg = p.total_mass_kg * p.gravity_m_per_s2;
        // Start: the lowest contact carries the weight with the four springs.
        let mut lowest = f64::INFINITY;
        let (s, c) = phi.sin_cos();
        for (k, ft) in u.feet.iter().enumerate() {
            for sigma in [-1.0, 1.0] {
                let psi = u.alpha_rad[k] + phi;
                let h = -ft.x * s + ft.z * c + (sigma * 0.5 * p.foot_length_m - self.sole_offset_m) * psi.sin() - p.ground_height_m;
                lowest = lowest.min(h);
            }
        }
        if !lowest.is_finite() {
            return None;
        }
        let mut z = -lowest - mg / (4.0 * p.contact_stiffness_n_per_m);
        for _ in 0..30 {
            let x = [Dual5::var(z, 0), Dual5::cst(phi), Dual5::cst(0.0), Dual5::cst(0.0), Dual5::cst(0.0)];
            let zdd = self.eval(u, &x).xdot[2];
            if zdd.d[0].abs() < 1e-12 || !zdd.v.is_finite() {
                return None;
            }
            let dz = zdd.v / zdd.d[0];
            // Damped Newton: never move more than 5 mm at once (softplus tails are flat).
            z -= dz.clamp(-5e-3, 5e-3);
            if dz.abs() < 1e-12 {
                return Some(z);
            }
        }
        z.is_finite().then_some(z)
    }
}
