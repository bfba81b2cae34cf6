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
//! The sums over the masses are taken first: `M_s` and `h_s` are closed-form expressions in the
//! sines and cosines of the inclinations, the rates and the mass moments `Σ m p`, `Σ m p pᵀ`,
//! `Σ m p ṗᵀ`, … of the planned motion in `T`, which do not depend on the state
//! ([`SpatialRow`], formulas at the private `mass_and_bias_row`). As the thesis does for the
//! planned trajectories (6.4.1), they can be evaluated for the whole horizon in advance
//! ([`SpatialGrid`]): a step then costs the trigonometry, a few dozen products, the contacts
//! and a 3×3 solve.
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
//! thesis uses for this model (4.5: `Δt = 3 ms`); on a [`SpatialGrid`] with the Euler step as
//! its grid step `integrate_euler` reads the precomputed rows by index.

use super::integrate::InputGrid;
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

    /// All entries finite (branch-free: `0 · v` is ±0 for a finite `v`, NaN otherwise; summed
    /// as `q + q̇` entry by entry, three packable sums, then across).
    #[inline]
    pub fn is_finite(&self) -> bool {
        let (a, b, c) = (0.0 * self.q.x + 0.0 * self.qd.x, 0.0 * self.q.y + 0.0 * self.qd.y, 0.0 * self.q.z + 0.0 * self.qd.z);
        (a + b) + c == 0.0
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

    /// The motion's inputs as precomputed [`SpatialRow`]s on a grid, when it has them
    /// ([`SpatialGrid`]): [`integrate_euler`] then reads the rows by index when its step is
    /// the grid step and it starts on the grid. `None` (the default): the row is computed
    /// from the input at every step.
    #[inline]
    fn rows(&self) -> Option<RowGrid<'_>> {
        None
    }
}

/// Precomputed rows on a grid ([`SpatialMotion::rows`]): `rows[i]` at `t0_s + i·dt_s`, held
/// before the first and after the last; computed for a model with masses
/// `[body_mass_kg, foot_mass_kg]` (rows of other masses are ignored).
#[derive(Clone, Copy, Debug)]
pub struct RowGrid<'a> {
    pub grid: InputGrid,
    pub rows: &'a [SpatialRow],
    pub masses_kg: [f64; 2],
}

/// The state-independent terms of the spatial model at one instant (thesis 6.4.1: what does
/// not depend on the state is evaluated for the horizon in advance): the mass moments of the
/// three point masses `j` in `T` that `M_s` and `h_s` of (4.66) consist of
/// ([`SpatialModel::row`]; the closed form is in the doc of the private `mass_and_bias_row`), the feet for (4.65),
/// the inputs of (4.20) and the hand for (4.56).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SpatialRow {
    /// `Σ m_j p_j`, `Σ m_j ṗ_j`, `Σ m_j p̈_j` (`p_j = T r_j`).
    pub p: [f64; 3],
    pub v: [f64; 3],
    pub a: [f64; 3],
    /// `Σ m_j p_j p_jᵀ` as `[xx, yy, zz, xy, xz, yz]`.
    pub s: [f64; 6],
    /// `c[i][k] = Σ m_j p_j,i ṗ_j,k`.
    pub c: [[f64; 3]; 3],
    /// `Σ m_j (z_j ẍ_j − x_j z̈_j)`.
    pub d_zx_xz: f64,
    /// `Σ m_j (y_j z̈_j − z_j ÿ_j)`.
    pub d_yz_zy: f64,
    /// `Σ m_j x_j ÿ_j`, `Σ m_j y_j ẍ_j`, `Σ m_j z_j z̈_j`.
    pub d_xy: f64,
    pub d_yx: f64,
    pub d_zz: f64,
    /// Feet `[x, y, z, ẋ, ẏ, ż]` in `T`.
    pub feet: [[f64; 6]; 2],
    /// As [`SpatialInput`].
    pub t_id_nm: [f64; 2],
    pub inclination_d_rad: [f64; 2],
    pub torque_limits_nm: [[f64; 2]; 2],
    pub hand: Option<Kin3>,
}

/// A planned motion sampled on a grid (thesis 6.4.1) with its [`SpatialRow`]s precomputed for
/// one model: `inputs()[i]` at `t0_s + i·dt_s`. Between grid points
/// [`input_at`](SpatialMotion::input_at) interpolates positions, velocities and accelerations
/// with the quintic Hermite polynomial and the scalars linearly (as `PredictionInput::at`); before the
/// first and after the last grid point it holds the first resp. last input. A reused buffer:
/// no allocation once the capacity covers the horizon.
#[derive(Clone, Debug, Default)]
pub struct SpatialGrid {
    t0_s: f64,
    dt_s: f64,
    inputs: Vec<SpatialInput>,
    rows: Vec<SpatialRow>,
    masses_kg: [f64; 2],
    /// Some grid point lay beyond the end of a planned motion that does not end at rest (see
    /// [`fill_from`](Self::fill_from)).
    pub beyond_motion: bool,
}

impl SpatialGrid {
    /// An empty grid with room for `capacity` points.
    pub fn with_capacity(capacity: usize) -> Self {
        SpatialGrid { inputs: Vec::with_capacity(capacity), rows: Vec::with_capacity(capacity), ..Default::default() }
    }

    /// A constant input as a one-point grid (held at all times).
    pub fn constant(model: &SpatialModel, u: &SpatialInput) -> Self {
        let mut g = SpatialGrid::with_capacity(1);
        g.fill_with(model, 0.0, 1.0, 1, |_| *u);
        g
    }

    /// Fills `n` points from `t0_s` at `dt_s` with `f(t)` and their rows for `model`.
    pub fn fill_with(&mut self, model: &SpatialModel, t0_s: f64, dt_s: f64, n: usize, mut f: impl FnMut(f64) -> SpatialInput) {
        self.t0_s = t0_s;
        self.dt_s = dt_s;
        self.beyond_motion = false;
        self.inputs.clear();
        self.inputs.extend((0..n).map(|i| f(t0_s + i as f64 * dt_s)));
        self.refresh_rows(model);
    }

    /// Samples a planned motion in the frame of its current step (`PlannedMotion::
    /// local_samples`, bitwise what `local_sample_at` gives at the same times) on `[t0_s, t0_s + horizon_s]` at `dt_s`, maps each sample with
    /// [`SpatialInput::from_sample`] and computes the rows for `model`.
    pub fn fill_from(&mut self, model: &SpatialModel, motion: &crate::signals::PlannedMotion, t0_s: f64, horizon_s: f64, dt_s: f64) {
        let n = super::input::PredictionInput::grid_len(horizon_s, dt_s);
        self.t0_s = t0_s;
        self.dt_s = dt_s;
        self.beyond_motion = false;
        self.inputs.clear();
        let mut beyond = false;
        motion.local_samples(t0_s, dt_s, n, |_, s, lookup| {
            beyond |= matches!(lookup, crate::global::motion::Lookup::AfterMoving | crate::global::motion::Lookup::Empty);
            self.inputs.push(SpatialInput::from_sample(s, &model.params));
        });
        self.beyond_motion = beyond;
        self.refresh_rows(model);
    }

    /// Recomputes the rows of the inputs for `model` (after [`inputs_mut`](Self::inputs_mut)).
    pub fn refresh_rows(&mut self, model: &SpatialModel) {
        self.rows.clear();
        self.rows.extend(self.inputs.iter().map(|u| model.row(u)));
        self.masses_kg = [model.params.body_mass_kg, model.params.foot_mass_kg];
    }

    /// The inputs on the grid.
    pub fn inputs(&self) -> &[SpatialInput] {
        &self.inputs
    }

    /// The inputs, to modify (then call [`refresh_rows`](Self::refresh_rows)); the rows are
    /// dropped until then.
    pub fn inputs_mut(&mut self) -> &mut [SpatialInput] {
        self.rows.clear();
        &mut self.inputs
    }

    /// The grid (`None` when empty).
    pub fn grid(&self) -> Option<InputGrid> {
        (!self.inputs.is_empty()).then_some(InputGrid { t0_s: self.t0_s, dt_s: self.dt_s, len: self.inputs.len() })
    }

    /// Where `t` lies: `Ok(i)` on grid point `i` (or held outside the grid), `Err((i, s))`
    /// between `i` and `i + 1` at the fraction `s`. The grid must not be empty.
    #[inline]
    fn locate(&self, t: f64) -> Result<usize, (usize, f64)> {
        let n = self.inputs.len();
        let x = if self.dt_s > 0.0 { (t - self.t0_s) / self.dt_s } else { 0.0 };
        if x.is_nan() || x <= 0.0 {
            return Ok(0);
        }
        let i = x as usize;
        if i >= n - 1 {
            return Ok(n - 1);
        }
        let frac = x - i as f64;
        if frac < 1e-9 {
            Ok(i)
        } else if frac > 1.0 - 1e-9 {
            Ok(i + 1)
        } else {
            Err((i, frac))
        }
    }
}

fn hermite_kin3(a: &Kin3, b: &Kin3, h: f64, tau: f64) -> Kin3 {
    let mut k = Kin3::default();
    for i in 0..3 {
        (k.p[i], k.v[i], k.a[i]) = crate::global::quintic::hermite5(a.p[i], a.v[i], a.a[i], b.p[i], b.v[i], b.a[i], h, tau);
    }
    k
}

impl SpatialMotion for SpatialGrid {
    fn input_at(&self, t: f64) -> SpatialInput {
        if self.inputs.is_empty() {
            return SpatialInput::default();
        }
        match self.locate(t) {
            Ok(i) => self.inputs[i],
            Err((i, s)) => {
                let (a, b) = (&self.inputs[i], &self.inputs[i + 1]);
                let (h, tau) = (self.dt_s, s * self.dt_s);
                let l = |x: f64, y: f64| x + (y - x) * s;
                let l2 = |x: [f64; 2], y: [f64; 2]| [l(x[0], y[0]), l(x[1], y[1])];
                SpatialInput {
                    body: hermite_kin3(&a.body, &b.body, h, tau),
                    feet: [hermite_kin3(&a.feet[0], &b.feet[0], h, tau), hermite_kin3(&a.feet[1], &b.feet[1], h, tau)],
                    t_id_nm: l2(a.t_id_nm, b.t_id_nm),
                    inclination_d_rad: l2(a.inclination_d_rad, b.inclination_d_rad),
                    torque_limits_nm: [l2(a.torque_limits_nm[0], b.torque_limits_nm[0]), l2(a.torque_limits_nm[1], b.torque_limits_nm[1])],
                    hand: match (a.hand, b.hand) {
                        (Some(x), Some(y)) => Some(hermite_kin3(&x, &y, h, tau)),
                        (x, _) => x,
                    },
                }
            }
        }
    }

    #[inline]
    fn input_ref(&self, t: f64) -> Option<&SpatialInput> {
        if self.inputs.is_empty() {
            return None;
        }
        self.locate(t).ok().map(|i| &self.inputs[i])
    }

    #[inline]
    fn rows(&self) -> Option<RowGrid<'_>> {
        let grid = self.grid()?;
        (self.rows.len() == self.inputs.len()).then_some(RowGrid { grid, rows: &self.rows, masses_kg: self.masses_kg })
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

    /// The state-independent terms of (4.66) at input `u` ([`SpatialRow`]): the mass
    /// moments of the three point masses in `T` and what the contacts (4.65) and the
    /// stabilisation (4.20) read.
    #[inline]
    pub fn row(&self, u: &SpatialInput) -> SpatialRow {
        let (mb, mf) = (self.params.body_mass_kg, self.params.foot_mass_kg);
        // Body, then the two feet summed before their common mass (as `MassSums`).
        let (b, f1, f2) = (&u.body, &u.feet[0], &u.feet[1]);
        macro_rules! w {
            (|$k:ident| $e:expr) => {{
                let g = |$k: &Kin3| $e;
                mb * g(b) + mf * (g(f1) + g(f2))
            }};
        }
        let foot = |k: &Kin3| [k.p.x, k.p.y, k.p.z, k.v.x, k.v.y, k.v.z];
        SpatialRow {
            p: [w!(|k| k.p.x), w!(|k| k.p.y), w!(|k| k.p.z)],
            v: [w!(|k| k.v.x), w!(|k| k.v.y), w!(|k| k.v.z)],
            a: [w!(|k| k.a.x), w!(|k| k.a.y), w!(|k| k.a.z)],
            s: [
                w!(|k| k.p.x * k.p.x),
                w!(|k| k.p.y * k.p.y),
                w!(|k| k.p.z * k.p.z),
                w!(|k| k.p.x * k.p.y),
                w!(|k| k.p.x * k.p.z),
                w!(|k| k.p.y * k.p.z),
            ],
            c: [
                [w!(|k| k.p.x * k.v.x), w!(|k| k.p.x * k.v.y), w!(|k| k.p.x * k.v.z)],
                [w!(|k| k.p.y * k.v.x), w!(|k| k.p.y * k.v.y), w!(|k| k.p.y * k.v.z)],
                [w!(|k| k.p.z * k.v.x), w!(|k| k.p.z * k.v.y), w!(|k| k.p.z * k.v.z)],
            ],
            d_zx_xz: w!(|k| k.p.z * k.a.x - k.p.x * k.a.z),
            d_yz_zy: w!(|k| k.p.y * k.a.z - k.p.z * k.a.y),
            d_xy: w!(|k| k.p.x * k.a.y),
            d_yx: w!(|k| k.p.y * k.a.x),
            d_zz: w!(|k| k.p.z * k.a.z),
            feet: [foot(f1), foot(f2)],
            t_id_nm: u.t_id_nm,
            inclination_d_rad: u.inclination_d_rad,
            torque_limits_nm: u.torque_limits_nm,
            hand: u.hand,
        }
    }

    /// Mass matrix `M_s` (upper triangle `[M00, M01, M02, M11, M12, M22]`) and `h_s` of
    /// (4.66) in closed form from the mass moments of `r` ([`SpatialRow`]).
    ///
    /// With `A_IT = [e_x(φx), e_y(φy), n]` (4.60)–(4.61), `I r_j = z e_z + A_IT p_j` (4.62) and
    /// `J_j = [∂_x A p_j, ∂_y A p_j, e_z]` every entry of `M_s = Σ m_j J_jᵀ J_j + N(φ)` and of
    /// `h_s = Σ m_j J_jᵀ (b_j + g e_z) + Ṅ φ̇ − ½ ∂(φ̇ᵀNφ̇)/∂φ` (module doc) is a sum over the
    /// masses of products of two of `p_j, ṗ_j, p̈_j` components times dot products of the
    /// columns of `A_IT` and their partial derivatives, which depend on `φ` only. Summing the
    /// masses first (the moments `Σ m p`, `Σ m p pᵀ`, `Σ m p ṗᵀ`, …, state-independent:
    /// precomputed per grid point, thesis 6.4.1) and simplifying the dot products with
    /// `s² + c² = 1` gives, with `k00 = sx² + cx²cy²`, `k11 = sy² + cx²cy²`,
    /// `k01 = −cx cy sx sy`, `S = Σ m p pᵀ`, `C = Σ m p ṗᵀ`, `D = Σ m p p̈ᵀ`, `P = Σ m p`:
    ///
    /// ```text
    /// M00 = Sxx + k00 Szz + Θyy cy²        M11 = Syy + k11 Szz + Θxx cx²
    /// M01 = sy Sxz − sx Syz − cxcy Sxy + k01 Szz
    /// M02 = −(cx Px + sx cy Pz)             M12 = cy Py − cx sy Pz          M22 = m
    /// e   = Szz (sx sy ω² − 2 cx cy φ̇x φ̇y) − sx sy Dzz,   ω² = φ̇x² + φ̇y²
    /// h0  = cy (Dzx − Dxz) − cx sy Dxy + g M02 + cx sy e + φ̇y² (cy Sxz + cx sy Sxy)
    ///       + 2 (φ̇x Cxx + Czz (k00 φ̇x + k01 φ̇y) + φ̇y (sy Cxz − sx Czy − cxcy Cxy))
    ///       − 2 Θyy cy sy φ̇x φ̇y + Θxx cx sx φ̇y²
    /// h1  = cx (Dyz − Dzy) − sx cy Dyx + g M12 + sx cy e + φ̇x² (sx cy Sxy − cx Syz)
    ///       + 2 (φ̇y Cyy + Czz (k11 φ̇y + k01 φ̇x) + φ̇x (sy Czx − sx Cyz − cxcy Cyx))
    ///       − 2 Θxx cx sx φ̇x φ̇y + Θyy cy sy φ̇x²
    /// h2  = m g − sx Ax + sy Ay + cxcy Az + sx φ̇x² Px − sy φ̇y² Py
    ///       − (cxcy ω² − 2 sx sy φ̇x φ̇y) Pz − 2 (cx φ̇x Vx − cy φ̇y Vy + (cx sy φ̇y + sx cy φ̇x) Vz)
    /// ```
    ///
    /// (`V = Σ m ṗ`, `A = Σ m p̈`). For `φy = 0` and a planar motion this is (4.14). Checked
    /// against the point-mass matrix form with an LU solve to 1e-12 relative
    /// (`blocks/tests/prediction_spatial.rs`).
    #[inline(always)]
    fn mass_and_bias_row(&self, rot: &Rot, z: &SpatialState, r: &SpatialRow) -> ([f64; 6], Vector3<f64>) {
        let p = &self.params;
        let g = p.gravity_m_per_s2;
        let (wx, wy) = (z.qd[0], z.qd[1]);
        let Rot { sx, cx, sy, cy, cxcy, sxcy, cxsy, sxsy } = *rot;
        let cxcy2 = cxcy * cxcy;
        let (k00, k11, k01) = (sx * sx + cxcy2, sy * sy + cxcy2, -(cxcy * sxsy));
        let [sxx, syy, szz, sxy, sxz, syz] = r.s;
        let [px, py, pz] = r.p;
        let c = &r.c;
        let m00 = sxx + szz * k00 + p.theta_yy_kg_m2 * (cy * cy);
        let m11 = syy + szz * k11 + p.theta_xx_kg_m2 * (cx * cx);
        let m01 = (sxz * sy - syz * sx) + (szz * k01 - sxy * cxcy);
        let m02 = -(px * cx + pz * sxcy);
        let m12 = py * cy - pz * cxsy;
        let m22 = p.body_mass_kg + 2.0 * p.foot_mass_kg;
        let (wxx, wyy, wxy) = (wx * wx, wy * wy, wx * wy);
        let w2 = wxx + wyy;
        let e = szz * (sxsy * w2 - 2.0 * cxcy * wxy) - sxsy * r.d_zz;
        let gx = p.theta_xx_kg_m2 * cx * sx;
        let gy = p.theta_yy_kg_m2 * cy * sy;
        let h0 = (cy * r.d_zx_xz - cxsy * r.d_xy + g * m02 + cxsy * e)
            + wyy * (sxz * cy + sxy * cxsy)
            + 2.0 * (wx * c[0][0] + c[2][2] * (wx * k00 + wy * k01) + wy * (c[0][2] * sy - c[2][1] * sx - c[0][1] * cxcy))
            + (gx * wyy - 2.0 * gy * wxy);
        let h1 = (cx * r.d_yz_zy - sxcy * r.d_yx + g * m12 + sxcy * e)
            + wxx * (sxy * sxcy - syz * cx)
            + 2.0 * (wy * c[1][1] + c[2][2] * (wy * k11 + wx * k01) + wx * (c[2][0] * sy - c[1][2] * sx - c[1][0] * cxcy))
            + (gy * wxx - 2.0 * gx * wxy);
        let [ax, ay, az] = r.a;
        let [vx, vy, vz] = r.v;
        let h2 = (m22 * g + (ay * sy - ax * sx) + az * cxcy) + (px * sx * wxx - py * sy * wyy - pz * (cxcy * w2 - 2.0 * sxsy * wxy))
            - 2.0 * ((vx * cx * wx - vy * cy * wy) + vz * (cxsy * wy + sxcy * wx));
        ([m00, m01, m02, m11, m12, m22], Vector3::new(h0, h1, h2))
    }

    /// The right-hand side (4.67) and its by-products for state `z` and input `u`
    /// ([`eval_row`](Self::eval_row) of [`row`](Self::row)`(u)`).
    pub fn eval(&self, z: &SpatialState, u: &SpatialInput) -> SpatialEval {
        self.eval_row(&self.row(u), z)
    }

    /// The right-hand side (4.67) and its by-products for state `z` from a precomputed
    /// [`row`](Self::row).
    pub fn eval_row(&self, r: &SpatialRow, z: &SpatialState) -> SpatialEval {
        let mut out = SpatialEval::default();
        self.eval_into(r, z, &mut out);
        out
    }

    /// `ż_s = f_s(z_s, t)` (4.67) for input `u` and whether `M_s` was singular (then `q̈ = 0`):
    /// [`derivative_row`](Self::derivative_row) of [`row`](Self::row)`(u)`.
    #[inline]
    pub fn derivative(&self, z: &SpatialState, u: &SpatialInput) -> (SpatialState, bool) {
        self.derivative_row(&self.row(u), z)
    }

    /// [`eval_row`](Self::eval_row) without its by-products (the same code, inlined, so the
    /// unused by-products are not computed or stored; bitwise the same derivative). The hot
    /// path of the Euler integrations.
    #[inline]
    pub fn derivative_row(&self, r: &SpatialRow, z: &SpatialState) -> (SpatialState, bool) {
        let mut out = SpatialEval::default();
        self.eval_into(r, z, &mut out);
        (out.derivative, out.singular)
    }

    #[inline(always)]
    fn eval_into(&self, r: &SpatialRow, z: &SpatialState, out: &mut SpatialEval) {
        let p = &self.params;
        let rot = Rot::new(z.q[0], z.q[1]);
        let (m, h) = self.mass_and_bias_row(&rot, z, r);
        let mut rhs = -h;
        // Point-foot contacts (4.65), forces as in (4.14) with the reduced-model parameters:
        // distance, gradient `∂Δz/∂q_s` (the third rows of A_IT, ∂A_IT/∂φx, ∂A_IT/∂φy applied
        // to the foot) and rate.
        for (i, &[fx, fy, fz, vx, vy, vz]) in r.feet.iter().enumerate() {
            let dz = z.q[2] + ((rot.sy * fy - rot.sx * fx) + rot.cxcy * fz) - p.z0_m;
            out.contact_distance_m[i] = dz;
            if dz < 0.0 {
                let grad = Vector3::new(-(rot.cx * fx + rot.sxcy * fz), rot.cy * fy - rot.cxsy * fz, 1.0);
                let rate = grad.dot(&z.qd) + ((rot.sy * vy - rot.sx * vx) + rot.cxcy * vz);
                let force = (-p.contact_stiffness_n_per_m * dz - p.contact_damping_n_s_per_m * rate).max(0.0);
                out.contact_force_n[i] = force;
                rhs += grad * force;
            }
        }
        // Stabilisation torque (4.20) per inclination.
        for a in 0..2 {
            let raw = r.t_id_nm[a] + p.kp_nm_per_rad[a] * (r.inclination_d_rad[a] - z.q[a]) - p.kd_nm_s_per_rad[a] * z.qd[a];
            let [lo, hi] = r.torque_limits_nm[a];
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
        if let (Some(w), Some(hand)) = (p.wall, r.hand) {
            let nn = w.normal.norm_squared();
            if nn > 0.0 {
                let j = rot.jacobian(&hand.p);
                let pos = Vector3::new(0.0, 0.0, z.q[2]) + rot.a(&hand.p);
                let v = j * z.qd + rot.a(&hand.v);
                let d = w.normal.dot(&(pos - w.neutral_point_m));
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

    /// Whether rows precomputed with `params` are this model's (the moments weight the
    /// masses: rows of other masses are not used).
    #[inline]
    fn same_masses(&self, masses: [f64; 2]) -> bool {
        masses[0].to_bits() == self.params.body_mass_kg.to_bits() && masses[1].to_bits() == self.params.foot_mass_kg.to_bits()
    }

    /// Mass matrix `M_s(q_s, t)` of (4.66).
    pub fn mass_matrix(&self, z: &SpatialState, u: &SpatialInput) -> Matrix3<f64> {
        let [a, b, c, d, e, f] = self.mass_and_bias_row(&Rot::new(z.q[0], z.q[1]), z, &self.row(u)).0;
        Matrix3::new(a, b, c, b, d, e, c, e, f)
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

/// Solves `m x = r` for a symmetric 3×3 `m` (upper triangle `[m00, m01, m02, m11, m12, m22]`) by its adjugate (one division instead of the
/// three square roots and six divisions of a Cholesky factorisation: this is the hot path of
/// every prediction step). `None` if `m` is singular relative to its scale or not finite.
/// `M_s` is a well-conditioned positive definite mass matrix (its eigenvalues are the total
/// mass and the inertias about the feet), for which the adjugate is as accurate as Cholesky.
#[inline(always)]
fn solve_symmetric3(m: &[f64; 6], r: &Vector3<f64>) -> Option<Vector3<f64>> {
    let [a, b, c, d, e, f] = *m;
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
///
/// When the motion has precomputed rows for this model ([`SpatialMotion::rows`], e.g. a
/// [`SpatialGrid`]), `dt` is their grid step and `t0` lies on their grid, step `k` reads row
/// `j0 + k` (held at the grid's ends) instead of computing the row from the input: the same
/// operations on the same row as [`SpatialModel::rhs`] at the grid times, so bitwise the same
/// states (`blocks/tests/prediction_spatial.rs`).
///
/// On x86-64 processors with AVX the loop (with the right-hand side inlined) is compiled with
/// AVX: the same IEEE operations in the same order (no fused multiply-add: Rust never
/// contracts), so bitwise the states of [`integrate_euler_without_avx`]
/// (`blocks/tests/prediction_spatial.rs`); the three-operand VEX forms save the register
/// copies of the two-operand SSE2 forms of the baseline target.
pub fn integrate_euler<M: SpatialMotion + ?Sized>(
    model: &SpatialModel,
    t0: f64,
    z0: SpatialState,
    motion: &M,
    dt: f64,
    n: usize,
    observe: impl FnMut(usize, f64, &SpatialState),
) -> SpatialState {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the processor has AVX (checked just above).
        return unsafe { integrate_euler_avx(model, t0, z0, motion, dt, n, observe) };
    }
    integrate_euler_body(model, t0, z0, motion, dt, n, observe)
}

/// [`integrate_euler`] compiled for the baseline target only (no AVX): the reference its AVX
/// path is tested against.
#[doc(hidden)]
pub fn integrate_euler_without_avx<M: SpatialMotion + ?Sized>(
    model: &SpatialModel,
    t0: f64,
    z0: SpatialState,
    motion: &M,
    dt: f64,
    n: usize,
    observe: impl FnMut(usize, f64, &SpatialState),
) -> SpatialState {
    integrate_euler_body(model, t0, z0, motion, dt, n, observe)
}

/// [`integrate_euler_body`] compiled with AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn integrate_euler_avx<M: SpatialMotion + ?Sized>(
    model: &SpatialModel,
    t0: f64,
    z0: SpatialState,
    motion: &M,
    dt: f64,
    n: usize,
    observe: impl FnMut(usize, f64, &SpatialState),
) -> SpatialState {
    integrate_euler_body(model, t0, z0, motion, dt, n, observe)
}

#[inline(always)]
fn integrate_euler_body<M: SpatialMotion + ?Sized>(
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
    // A one-point grid holds its row at every time, whatever the step.
    let on_grid = motion
        .rows()
        .filter(|g| model.same_masses(g.masses_kg))
        .and_then(|g| Some((g, if g.rows.len() == 1 { 0 } else { g.grid.euler_offset(t0, dt)? })));
    if let Some((g, j0)) = on_grid {
        let last = (g.rows.len() - 1) as i64;
        for k in 0..n {
            let r = &g.rows[(j0 + k as i64).clamp(0, last) as usize];
            let next = z.add_scaled(&model.derivative_row(r, &z).0, dt);
            if !next.is_finite() {
                break;
            }
            z = next;
            observe(k + 1, t0 + dt * (k + 1) as f64, &z);
        }
        return z;
    }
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
