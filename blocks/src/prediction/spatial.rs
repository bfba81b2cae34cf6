//! The spatial three-DoF prediction model (thesis section 4.5, eqs. (4.59)–(4.67)), with the
//! optional arm/wall contact of section 4.4.4, eqs. (4.56)–(4.58).
//!
//! Generalised coordinates `q_s = [φx, φy, z]` (4.59): the two inclinations (φx positive about
//! the `y` axis, φy positive about the `x` axis) and the vertical translation between the
//! robot frame `T` and the inertial frame `I`. Three point masses — body `r_b` and feet
//! `r_f1`, `r_f2` — follow the planned motion in `T` perfectly and are mapped into `I` with
//! (4.62): `I r_j = [0, 0, z] + A_IT(φx, φy) T r_j(t)`, with `A_IT` of (4.61) ([`a_it`]). The
//! feet are point contacts as in the reduced planar model (4.21)–(4.24): unilateral
//! spring/dampers in `I z` on the contact distance (4.65). A saturated stabilisation torque
//! (4.20) acts on each inclination.
//!
//! The equations of motion (4.66) follow from Lagrange's equations (4.7) exactly as the thesis
//! describes; we evaluate them in the equivalent point-mass form: with `J_j = ∂ I r_j / ∂q_s`
//! and `I r̈_j = J_j q̈_s + b_j(q_s, q̇_s, t)`,
//!
//! `M_s = Σ m_j J_jᵀ J_j + N(φ)`,  `h_s = Σ m_j J_jᵀ (b_j + g e_z) + Ṅ φ̇ − ½ ∂(φ̇ᵀ N φ̇)/∂φ`,
//!
//! where `½ φ̇ᵀ N φ̇ = ½ Tωᵀ TΘ Tω` is the rotational energy of (4.63)–(4.64). The contact
//! forces are `λ_s = Σ_active (∂Δz_i/∂q_s)ᵀ F_zi`, `F_zi = −k Δz_i − d Δż_i` (clamped at zero:
//! a pulling contact opens, 4.3.1).
//!
//! Ambiguities of the thesis text and how they are resolved here:
//!
//! - (4.61) is not a rotation matrix: its first two columns are unit vectors but
//!   `e_xT · e_yT = −sin φx sin φy`. We use it as printed (it is the inclination definition of
//!   Buschmann 2010 the thesis cites); for `φy = 0` it reduces to `A_y(−φx)` of (4.6), and the
//!   contact distance (4.65) follows from it exactly.
//! - (4.63) lacks the factor ½ of (4.8); we use `E_kin = ½ (Σ m_j ṙ_j² + Tωᵀ TΘ Tω)`.
//! - (4.64) writes `Tω = A_ITᵀ [φ̇x, φ̇y, 0]ᵀ`; since φx turns about `y` and φy about `x`
//!   (4.60), the inertial angular velocity is `[φ̇y, φ̇x, 0]ᵀ`. We use that, so that for
//!   `φy = 0` the rotational energy is `½ Θyy φ̇x²` as in the planar model (4.8).
//! - (4.66) writes `T_s = [0, T_stab,x, T_stab,y]ᵀ`, i.e. in the order `[z, φx, φy]` of the
//!   planar models; with the order (4.59) used here it is `[T_stab,x, T_stab,y, 0]ᵀ`.
//! - The stabilisation torque uses `Δφ̇ = −φ̇` (the planned inclination rate is zero) and
//!   limits given by the input (see [`SpatialInput::from_sample`] for the default: planned
//!   vertical force times half the foot length resp. width).
//!
//! Parameter defaults: masses and contact stiffness are the thesis's (60 kg total, 3 kg per
//! foot, Figure 4.16; `k_rc = 2 k_c = 3·10⁵ N/m` per point foot, 4.3.3 and 4.3.6). The thesis
//! gives no numbers for the inertias, the contact damping, the stabilisation gains or the foot
//! size; ours (marked "(our choice)") are the planar models' estimates of
//! `prediction::params::ModelParams` (Θ = 4 kg·m², `d_rc = 2 · 1000 N·s/m`, sole 0.24 m ×
//! 0.11 m), copied, not imported, so that this file does not depend on the planar models. The
//! gains are the running stabilisation's, `local::StabilizationGains` (`K_p` = 2000 / 1500
//! N·m/rad for φx / φy, `K_d` = 300 N·m·s/rad), as the planar models' are.
//!
//! Everything is plain Rust with fixed-size nalgebra types: [`SpatialModel::rhs`] does not
//! allocate. [`euler_step`] / [`integrate_euler`] are the fixed-step forward Euler scheme the
//! thesis uses for this model (4.5: `Δt = 3 ms`).

use crate::signals::{Kin3, MotionSample};
use nalgebra::{Matrix3, Vector3};

/// Parameters of the spatial model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialParams {
    /// Body mass `m_b` (robot without the feet), kg (60 kg − 2 × 3 kg, Figure 4.16).
    pub body_mass_kg: f64,
    /// Mass of each foot `m_f`, kg (Figure 4.16).
    pub foot_mass_kg: f64,
    /// Constant mean inertia about the `x` axis (lateral inclination φy), kg·m² (our choice).
    pub theta_xx_kg_m2: f64,
    /// Constant mean inertia about the `y` axis (sagittal inclination φx), kg·m² (our choice).
    pub theta_yy_kg_m2: f64,
    /// Stiffness of each point-foot contact `k_rc = 2 k_c`, N/m (4.3.3 with `k_c = 1.5·10⁵`).
    pub contact_stiffness_n_per_m: f64,
    /// Damping of each point-foot contact `d_rc`, N·s/m (our choice).
    pub contact_damping_n_s_per_m: f64,
    /// Unstressed spring length `z0`, m.
    pub z0_m: f64,
    /// Gravity, m/s².
    pub gravity_m_per_s2: f64,
    /// Stabilisation gains `K_p` for `[φx, φy]`, N·m/rad (4.20; our choice).
    pub kp_nm_per_rad: [f64; 2],
    /// Stabilisation gains `K_d` for `[φx, φy]`, N·m·s/rad (4.20; our choice).
    pub kd_nm_s_per_rad: [f64; 2],
    /// Foot length (sagittal torque limit), m (our choice).
    pub foot_length_m: f64,
    /// Foot width (lateral torque limit), m (our choice).
    pub foot_width_m: f64,
    /// Optional arm/wall contact (4.56)–(4.58).
    pub wall: Option<WallContact>,
}

impl Default for SpatialParams {
    /// The stabilisation gains are the running `InertialStabilization`'s
    /// ([`StabilizationGains::default`](crate::local::StabilizationGains)): φx (about `y`,
    /// sagittal) `K_p,y`, `K_d,y`; φy (about `x`, lateral) `K_p,x`, `K_d,x` — (3.1).
    fn default() -> Self {
        let g = crate::local::StabilizationGains::default();
        SpatialParams {
            body_mass_kg: 54.0,
            foot_mass_kg: 3.0,
            theta_xx_kg_m2: 4.0,
            theta_yy_kg_m2: 4.0,
            contact_stiffness_n_per_m: 3.0e5,
            contact_damping_n_s_per_m: 2.0e3,
            z0_m: 0.0,
            gravity_m_per_s2: 9.81,
            kp_nm_per_rad: [g.kp_y_nm_per_rad, g.kp_x_nm_per_rad],
            kd_nm_s_per_rad: [g.kd_y_nms_per_rad, g.kd_x_nms_per_rad],
            foot_length_m: 0.24,
            foot_width_m: 0.11,
            wall: None,
        }
    }
}

impl SpatialParams {
    /// Total mass `m`, kg.
    pub fn total_mass_kg(&self) -> f64 {
        self.body_mass_kg + 2.0 * self.foot_mass_kg
    }
}

/// A planar wall the hand can lean against (4.4.4): unit-less normal `n_s` (pointing out of
/// the wall, towards the robot), a neutral point `I r_a,0` (on the wall plane shifted by the
/// spring length along `n_s`), stiffness `k_a` and damping `d_a`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallContact {
    pub normal: Vector3<f64>,
    pub neutral_point_m: Vector3<f64>,
    pub stiffness_n_per_m: f64,
    pub damping_n_s_per_m: f64,
}

/// The state `z_s = [q_s, q̇_s]` (4.67) with `q_s = [φx, φy, z]` (rad, rad, m). Also used for
/// its time derivative.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SpatialState {
    pub q: Vector3<f64>,
    pub qd: Vector3<f64>,
}

impl SpatialState {
    /// `self + h · d`.
    #[inline]
    pub fn add_scaled(&self, d: &SpatialState, h: f64) -> SpatialState {
        SpatialState { q: self.q + d.q * h, qd: self.qd + d.qd * h }
    }

    /// All entries finite (branch-free: `0 · v` is ±0 for a finite `v`, NaN otherwise).
    #[inline]
    pub fn is_finite(&self) -> bool {
        let s = 0.0 * self.q.x + 0.0 * self.q.y + 0.0 * self.q.z + 0.0 * self.qd.x + 0.0 * self.qd.y + 0.0 * self.qd.z;
        s == 0.0
    }
}

/// The planned motion at one instant as the model needs it, all in the frame `T`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SpatialInput {
    /// Body mass `T r_b` with velocity and acceleration.
    pub body: Kin3,
    /// Feet `[T r_f1, T r_f2]` (including any swing-foot modification, 4.36–4.37).
    pub feet: [Kin3; 2],
    /// Ideal contact moment acting on `[φx, φy]` (about `y` resp. `x`), N·m.
    pub t_id_nm: [f64; 2],
    /// Desired inclinations `[φx,d, φy,d]`, rad.
    pub inclination_d_rad: [f64; 2],
    /// Stabilisation torque limits `[[T_min, T_max] for φx, [T_min, T_max] for φy]`, N·m.
    pub torque_limits_nm: [[f64; 2]; 2],
    /// Hand position `T r_a` for the wall contact (`None`: no hand contact).
    pub hand: Option<Kin3>,
}

impl SpatialInput {
    /// From a sample already expressed in `T` (e.g. `PlannedMotion::local_sample_at`): body
    /// and feet as planned; `T_id` about `y` acts on φx and about `x` on φy; the desired
    /// inclinations are converted from the stabilisation's convention
    /// (`[asin R_20, asin R_21]`, see `prediction::input`) to (4.60): `φx = −φx,stab`,
    /// `φy = φy,stab`; torque limits
    /// `±F_z l/2` for φx and `±F_z w/2` for φy with the planned vertical force `F_z` and the
    /// foot length `l` / width `w` of `params` (the feasible range of a centred CoP shift).
    pub fn from_sample(s: &MotionSample, params: &SpatialParams) -> SpatialInput {
        let fz = s.force_n[2].max(0.0);
        let (lx, ly) = (0.5 * fz * params.foot_length_m, 0.5 * fz * params.foot_width_m);
        SpatialInput {
            body: s.body,
            feet: s.feet,
            t_id_nm: [s.t_id_nm[1], s.t_id_nm[0]],
            inclination_d_rad: [-s.inclination_d_rad[0], s.inclination_d_rad[1]],
            torque_limits_nm: [[-lx, lx], [-ly, ly]],
            hand: None,
        }
    }
}

/// A time-dependent planned motion for the model: anything that gives the [`SpatialInput`] at
/// a time (closures included).
pub trait SpatialMotion {
    fn input_at(&self, t: f64) -> SpatialInput;

    /// The input at `t` by reference, when the motion stores it (no copy of the ~0.4 kB
    /// input per Euler step); `None` (the default): [`input_at`](Self::input_at).
    #[inline]
    fn input_ref(&self, _t: f64) -> Option<&SpatialInput> {
        None
    }
}

/// A constant input (e.g. standing): the same [`SpatialInput`] at every time.
impl SpatialMotion for SpatialInput {
    #[inline]
    fn input_at(&self, _t: f64) -> SpatialInput {
        *self
    }
    #[inline]
    fn input_ref(&self, _t: f64) -> Option<&SpatialInput> {
        Some(self)
    }
}

impl<F: Fn(f64) -> SpatialInput> SpatialMotion for F {
    fn input_at(&self, t: f64) -> SpatialInput {
        self(t)
    }
}

/// `A_IT(φx, φy)` of (4.61): columns are the axes of `T` in `I`, (4.60).
pub fn a_it(phi_x: f64, phi_y: f64) -> Matrix3<f64> {
    let (sx, cx) = phi_x.sin_cos();
    let (sy, cy) = phi_y.sin_cos();
    Matrix3::new(cx, 0.0, sx * cy, 0.0, cy, -cx * sy, -sx, sy, cx * cy)
}

/// Sines and cosines of the inclinations and their products; `A_IT` (4.61) and its partial
/// derivatives applied to a vector are written out component by component below (they are
/// sparse: every entry of `A_IT` is a product of at most two of the sines and cosines).
#[derive(Clone, Copy)]
struct Rot {
    sx: f64,
    cx: f64,
    sy: f64,
    cy: f64,
    cxcy: f64,
    sxcy: f64,
    cxsy: f64,
    sxsy: f64,
}

impl Rot {
    /// With the fast [`sin_cos`](super::eom::sin_cos) of the planar models (≤ 1 ulp from
    /// `f64::sin_cos`, a polynomial for `|φ| ≤ 0.5` instead of two libm calls per evaluation).
    #[inline(always)]
    fn new(phi_x: f64, phi_y: f64) -> Rot {
        let (sx, cx) = super::eom::sin_cos(phi_x);
        let (sy, cy) = super::eom::sin_cos(phi_y);
        Rot { sx, cx, sy, cy, cxcy: cx * cy, sxcy: sx * cy, cxsy: cx * sy, sxsy: sx * sy }
    }

    /// `A_IT p`.
    #[inline(always)]
    fn a(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let r = self;
        Vector3::new(r.cx * p.x + r.sxcy * p.z, r.cy * p.y - r.cxsy * p.z, -r.sx * p.x + r.sy * p.y + r.cxcy * p.z)
    }

    /// `(∂A_IT/∂φx) p`.
    #[inline(always)]
    fn ax(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let r = self;
        Vector3::new(-r.sx * p.x + r.cxcy * p.z, r.sxsy * p.z, -r.cx * p.x - r.sxcy * p.z)
    }

    /// `(∂A_IT/∂φy) p`.
    #[inline(always)]
    fn ay(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let r = self;
        Vector3::new(-r.sxsy * p.z, -r.sy * p.y - r.cxcy * p.z, r.cy * p.y - r.cxsy * p.z)
    }

    /// `(∂²A_IT/∂φx²) p wx² + 2 (∂²A_IT/∂φx∂φy) p wx wy + (∂²A_IT/∂φy²) p wy²`, given
    /// `ap = A_IT p`. Uses `∂²A_IT/∂φx² p = −A_IT p + [0, cy py, sy py]` and
    /// `∂²A_IT/∂φy² p = −A_IT p + [cx px, 0, −sx px]` (differentiate (4.61) twice).
    #[inline(always)]
    fn second(&self, p: &Vector3<f64>, ap: &Vector3<f64>, wx: f64, wy: f64) -> Vector3<f64> {
        let r = self;
        let (xx, xy, yy) = (wx * wx, 2.0 * wx * wy, wy * wy);
        let xy_z = xy * p.z;
        Vector3::new(r.cx * p.x * yy - r.cxsy * xy_z, r.cy * p.y * xx + r.sxcy * xy_z, r.sy * p.y * xx - r.sx * p.x * yy + r.sxsy * xy_z)
            - ap * (xx + yy)
    }

    /// `J = ∂(z e_z + A p)/∂[φx, φy, z]`.
    fn jacobian(&self, p: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::from_columns(&[self.ax(p), self.ay(p), Vector3::z()])
    }

    /// The rotational inertia `N(φ)` of `½ φ̇ᵀ N φ̇ = ½ Tωᵀ TΘ Tω` (4.63)–(4.64). With
    /// `Tω = A_ITᵀ [φ̇y, φ̇x, 0]ᵀ`, whose first two entries are `cx φ̇y` and `cy φ̇x`, and
    /// `TΘ = diag(Θxx, Θyy, 0)`, `N = diag(Θyy cy², Θxx cx²)`.
    #[inline(always)]
    fn rotational_inertia(&self, p: &SpatialParams) -> [f64; 2] {
        [p.theta_yy_kg_m2 * self.cy * self.cy, p.theta_xx_kg_m2 * self.cx * self.cx]
    }

    /// The rotational part of `h_s`: `Ṅ φ̇ − ½ ∂(φ̇ᵀ N φ̇)/∂φ` for the diagonal `N` above.
    #[inline(always)]
    fn rotational_bias(&self, p: &SpatialParams, wx: f64, wy: f64) -> [f64; 2] {
        let gx = p.theta_xx_kg_m2 * self.cx * self.sx; // −½ ∂N₁₁/∂φx
        let gy = p.theta_yy_kg_m2 * self.cy * self.sy; // −½ ∂N₀₀/∂φy
        [-2.0 * gy * wx * wy + gx * wy * wy, -2.0 * gx * wx * wy + gy * wx * wx]
    }
}

/// Everything the right-hand side computes at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SpatialEval {
    /// `ż_s` (4.67).
    pub derivative: SpatialState,
    /// Vertical contact forces `[F_z1, F_z2]`, N (0 when open).
    pub contact_force_n: [f64; 2],
    /// Contact distances `[Δz_1, Δz_2]` (4.65), m.
    pub contact_distance_m: [f64; 2],
    /// Applied stabilisation torques `[T_stab,x, T_stab,y]`, N·m.
    pub t_stab_nm: [f64; 2],
    /// Wall contact force `F_a` (4.56) in `I`, N (zero without contact).
    pub wall_force_n: Vector3<f64>,
    /// The mass matrix could not be inverted (accelerations set to zero).
    pub singular: bool,
}

/// Energy terms of the model at one instant, J (see [`SpatialModel::energy`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SpatialEnergy {
    pub kinetic: f64,
    pub gravity: f64,
    pub contact: f64,
}

impl SpatialEnergy {
    pub fn total(&self) -> f64 {
        self.kinetic + self.gravity + self.contact
    }
}

/// The spatial model (4.66)–(4.67).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SpatialModel {
    pub params: SpatialParams,
}

impl SpatialModel {
    pub fn new(params: SpatialParams) -> Self {
        SpatialModel { params }
    }

    fn masses<'a>(&self, u: &'a SpatialInput) -> [(f64, &'a Kin3); 3] {
        let p = &self.params;
        [(p.body_mass_kg, &u.body), (p.foot_mass_kg, &u.feet[0]), (p.foot_mass_kg, &u.feet[1])]
    }

    /// Contact distance (4.65) of a point `p` given in `T`, its gradient `∂Δz/∂q_s` and rate
    /// `Δż`.
    fn distance(&self, rot: &Rot, z: &SpatialState, k: &Kin3) -> (f64, Vector3<f64>, f64) {
        let r = rot;
        let (p, v) = (&k.p, &k.v);
        // Third rows of A_IT, ∂A_IT/∂φx, ∂A_IT/∂φy applied to p (and A_IT to v).
        let dz = z.q[2] + (-r.sx * p.x + r.sy * p.y + r.cxcy * p.z) - self.params.z0_m;
        let grad = Vector3::new(-r.cx * p.x - r.sxcy * p.z, r.cy * p.y - r.cxsy * p.z, 1.0);
        let rate = grad.dot(&z.qd) + (-r.sx * v.x + r.sy * v.y + r.cxcy * v.z);
        (dz, grad, rate)
    }

    /// Mass matrix `M_s` and vector `h_s` (4.66). With `J_j = [a_x, a_y, e_z]`
    /// (`a_x = ∂A_IT/∂φx p_j`, `a_y` likewise), `J_jᵀ J_j` and `J_jᵀ (b_j + g e_z)` are
    /// written out as dot products; `M_s` is symmetric (only its upper triangle is summed).
    ///
    /// Also returns, per foot, the third rows `[(A_IT p)_z, (∂A_IT/∂φx p)_z, (∂A_IT/∂φy p)_z]`
    /// that the contact distance (4.65) and its gradient consist of (the same products as in
    /// [`distance`](Self::distance), computed once).
    #[inline(always)]
    fn mass_and_bias(&self, rot: &Rot, z: &SpatialState, u: &SpatialInput) -> (Matrix3<f64>, Vector3<f64>, [[f64; 3]; 2]) {
        let p = &self.params;
        let (wx, wy) = (z.qd[0], z.qd[1]);
        let (mut m00, mut m01, mut m02, mut m11, mut m12, mut m22) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let mut h = Vector3::zeros();
        let mut feet = [[0.0; 3]; 2];
        for (j, (mass, k)) in self.masses(u).into_iter().enumerate() {
            let ap = rot.a(&k.p);
            // `(∂A/∂φx p)_z = −(A p)_x` and `(∂A/∂φy p)_z = (A p)_y` exactly (negation is exact
            // and the products and sums are the same), shared instead of recomputed.
            let jx = Vector3::new(-rot.sx * k.p.x + rot.cxcy * k.p.z, rot.sxsy * k.p.z, -ap.x);
            let jy = Vector3::new(-rot.sxsy * k.p.z, -rot.sy * k.p.y - rot.cxcy * k.p.z, ap.y);
            if j > 0 {
                feet[j - 1] = [ap.z, jx.z, jy.z];
            }
            // Acceleration of the point apart from J q̈, plus gravity.
            let mut b = rot.second(&k.p, &ap, wx, wy) + (rot.ax(&k.v) * wx + rot.ay(&k.v) * wy) * 2.0 + rot.a(&k.a);
            b.z += p.gravity_m_per_s2;
            m00 += mass * jx.norm_squared();
            m01 += mass * jx.dot(&jy);
            m02 += mass * jx.z;
            m11 += mass * jy.norm_squared();
            m12 += mass * jy.z;
            m22 += mass;
            h += Vector3::new(jx.dot(&b), jy.dot(&b), b.z) * mass;
        }
        let n = rot.rotational_inertia(p);
        let hr = rot.rotational_bias(p, wx, wy);
        let m = Matrix3::new(m00 + n[0], m01, m02, m01, m11 + n[1], m12, m02, m12, m22);
        h.x += hr[0];
        h.y += hr[1];
        (m, h, feet)
    }

    /// The right-hand side (4.67) and its by-products for state `z` and input `u`.
    pub fn eval(&self, z: &SpatialState, u: &SpatialInput) -> SpatialEval {
        let mut out = SpatialEval::default();
        self.eval_into(z, u, &mut out);
        out
    }

    /// `ż_s = f_s(z_s, t)` (4.67) for input `u` and whether `M_s` was singular (then `q̈ = 0`):
    /// [`eval`](Self::eval) without its by-products (the same code, inlined, so the unused
    /// by-products are not computed or stored; bitwise the same derivative). The hot path
    /// of the Euler integrations.
    #[inline]
    pub fn derivative(&self, z: &SpatialState, u: &SpatialInput) -> (SpatialState, bool) {
        let mut out = SpatialEval::default();
        self.eval_into(z, u, &mut out);
        (out.derivative, out.singular)
    }

    #[inline(always)]
    fn eval_into(&self, z: &SpatialState, u: &SpatialInput, out: &mut SpatialEval) {
        let p = &self.params;
        let rot = Rot::new(z.q[0], z.q[1]);
        let (m, h, feet) = self.mass_and_bias(&rot, z, u);
        let mut rhs = -h;
        // Point-foot contacts (4.65), forces as in (4.14) with the reduced-model parameters;
        // distance, gradient and rate as `distance` from the rows computed with the masses.
        for (i, f) in u.feet.iter().enumerate() {
            let [apz, gx, gy] = feet[i];
            let v = &f.v;
            let dz = z.q[2] + apz - p.z0_m;
            let grad = Vector3::new(gx, gy, 1.0);
            let rate = grad.dot(&z.qd) + (-rot.sx * v.x + rot.sy * v.y + rot.cxcy * v.z);
            out.contact_distance_m[i] = dz;
            if dz < 0.0 {
                let fz = (-p.contact_stiffness_n_per_m * dz - p.contact_damping_n_s_per_m * rate).max(0.0);
                out.contact_force_n[i] = fz;
                rhs += grad * fz;
            }
        }
        // Stabilisation torque (4.20) per inclination.
        for a in 0..2 {
            let raw = u.t_id_nm[a] + p.kp_nm_per_rad[a] * (u.inclination_d_rad[a] - z.q[a]) - p.kd_nm_s_per_rad[a] * z.qd[a];
            let [lo, hi] = u.torque_limits_nm[a];
            let t = if raw < lo {
                lo
            } else if raw > hi {
                hi
            } else {
                raw
            };
            out.t_stab_nm[a] = t;
            rhs[a] += t;
        }
        // Arm/wall contact (4.56)–(4.58).
        if let (Some(w), Some(hand)) = (p.wall, u.hand) {
            let nn = w.normal.norm_squared();
            if nn > 0.0 {
                let j = rot.jacobian(&hand.p);
                let r = Vector3::new(0.0, 0.0, z.q[2]) + rot.a(&hand.p);
                let v = j * z.qd + rot.a(&hand.v);
                let d = w.normal.dot(&(r - w.neutral_point_m));
                if d < 0.0 {
                    // (4.56) with the sign that pushes out of the wall: F_a = −n nᵀ (k Δr + d ṙ)/|n|².
                    let mag = -(w.stiffness_n_per_m * d + w.damping_n_s_per_m * w.normal.dot(&v));
                    if mag > 0.0 {
                        let f = w.normal * (mag / nn);
                        out.wall_force_n = f;
                        rhs += j.transpose() * f; // (4.57)
                    }
                }
            }
        }
        let qdd = match solve_symmetric3(&m, &rhs) {
            Some(x) => x,
            None => {
                out.singular = true;
                Vector3::zeros()
            }
        };
        out.derivative = SpatialState { q: z.qd, qd: qdd };
    }

    /// `ż_s = f_s(z_s, t)` (4.67) with the planned motion evaluated at `t`.
    #[inline]
    pub fn rhs<M: SpatialMotion + ?Sized>(&self, t: f64, z: &SpatialState, motion: &M) -> SpatialState {
        match motion.input_ref(t) {
            Some(u) => self.derivative(z, u).0,
            None => self.derivative(z, &motion.input_at(t)).0,
        }
    }

    /// Mass matrix `M_s(q_s, t)` of (4.66).
    pub fn mass_matrix(&self, z: &SpatialState, u: &SpatialInput) -> Matrix3<f64> {
        self.mass_and_bias(&Rot::new(z.q[0], z.q[1]), z, u).0
    }

    /// Kinetic energy (4.63) (with ½), gravity and contact-spring energy (4.12). With a
    /// motion at rest in `T`, zero contact damping and no stabilisation torque their sum is
    /// conserved; an unsaturated proportional stabiliser with `T_id = 0` adds
    /// `½ K_p (φ − φ_d)²` per axis.
    pub fn energy(&self, z: &SpatialState, u: &SpatialInput) -> SpatialEnergy {
        let p = &self.params;
        let rot = Rot::new(z.q[0], z.q[1]);
        let mut e = SpatialEnergy::default();
        for (mass, k) in self.masses(u) {
            let v = rot.jacobian(&k.p) * z.qd + rot.a(&k.v);
            e.kinetic += 0.5 * mass * v.norm_squared();
            e.gravity += mass * p.gravity_m_per_s2 * (z.q[2] + rot.a(&k.p).z);
        }
        let n = rot.rotational_inertia(p);
        e.kinetic += 0.5 * (n[0] * z.qd[0] * z.qd[0] + n[1] * z.qd[1] * z.qd[1]);
        for f in &u.feet {
            let (dz, _, _) = self.distance(&rot, z, f);
            if dz < 0.0 {
                e.contact += 0.5 * p.contact_stiffness_n_per_m * dz * dz;
            }
        }
        e
    }

    /// Static vertical equilibrium `z` for given inclinations (the spatial analogue of
    /// Algorithm 1, lines 3–9): `Σ_active k (−Δz_i) = m g`, iterated until the set of active
    /// contacts is stable (at most 8 iterations). Returns `None` if no foot can touch.
    pub fn equilibrium_height(&self, phi_x: f64, phi_y: f64, u: &SpatialInput) -> Option<f64> {
        let p = &self.params;
        let rot = Rot::new(phi_x, phi_y);
        let c: [f64; 2] = [0usize, 1].map(|i| rot.a(&u.feet[i].p).z - p.z0_m);
        let mg = p.total_mass_kg() * p.gravity_m_per_s2;
        // Start with the lower foot alone, then add contacts while they are compressed.
        let mut active = [c[0] <= c[1], c[1] < c[0]];
        let mut z = 0.0;
        for _ in 0..8 {
            let n = active.iter().filter(|a| **a).count();
            if n == 0 || p.contact_stiffness_n_per_m <= 0.0 {
                return None;
            }
            let sum: f64 = (0..2).filter(|i| active[*i]).map(|i| c[i]).sum();
            z = -(mg / p.contact_stiffness_n_per_m + sum) / n as f64;
            let next = [z + c[0] < 0.0, z + c[1] < 0.0];
            if next == active {
                break;
            }
            active = next;
        }
        Some(z)
    }
}

/// Solves `m x = r` for a symmetric 3×3 `m` by its adjugate (one division instead of the
/// three square roots and six divisions of a Cholesky factorisation: this is the hot path of
/// every prediction step). `None` if `m` is singular relative to its scale or not finite.
/// `M_s` is a well-conditioned positive definite mass matrix (its eigenvalues are the total
/// mass and the inertias about the feet), for which the adjugate is as accurate as Cholesky.
#[inline(always)]
fn solve_symmetric3(m: &Matrix3<f64>, r: &Vector3<f64>) -> Option<Vector3<f64>> {
    let (a, b, c, d, e, f) = (m[(0, 0)], m[(0, 1)], m[(0, 2)], m[(1, 1)], m[(1, 2)], m[(2, 2)]);
    // Cofactors of the symmetric matrix [[a, b, c], [b, d, e], [c, e, f]].
    let (c00, c01, c02) = (d * f - e * e, c * e - b * f, b * e - c * d);
    let (c11, c12, c22) = (a * f - c * c, b * c - a * e, a * d - b * b);
    let det = a * c00 + b * c01 + c * c02;
    let scale = a.abs() * d.abs() * f.abs();
    if !(det.is_finite() && det.abs() > 1e-12 * scale && scale > 0.0) {
        return None;
    }
    let inv = 1.0 / det;
    Some(Vector3::new(
        (c00 * r.x + c01 * r.y + c02 * r.z) * inv,
        (c01 * r.x + c11 * r.y + c12 * r.z) * inv,
        (c02 * r.x + c12 * r.y + c22 * r.z) * inv,
    ))
}

/// One forward Euler step of (4.67): `z(t + dt) = z(t) + dt f_s(z, t)`.
#[inline]
pub fn euler_step<M: SpatialMotion + ?Sized>(model: &SpatialModel, t: f64, z: &SpatialState, motion: &M, dt: f64) -> SpatialState {
    z.add_scaled(&model.rhs(t, z, motion), dt)
}

/// `n` forward Euler steps from `(t0, z0)` with step `dt`; `observe(k, t_k, z_k)` sees every
/// state including the initial (`k = 0`) and the final one. Stops early (returning the last
/// finite state) if the state becomes non-finite. Allocation-free.
pub fn integrate_euler<M: SpatialMotion + ?Sized>(
    model: &SpatialModel,
    t0: f64,
    z0: SpatialState,
    motion: &M,
    dt: f64,
    n: usize,
    mut observe: impl FnMut(usize, f64, &SpatialState),
) -> SpatialState {
    let mut z = z0;
    observe(0, t0, &z);
    for k in 0..n {
        let t = t0 + dt * k as f64;
        let next = euler_step(model, t, &z, motion, dt);
        if !next.is_finite() {
            break;
        }
        z = next;
        observe(k + 1, t0 + dt * (k + 1) as f64, &z);
    }
    z
}
