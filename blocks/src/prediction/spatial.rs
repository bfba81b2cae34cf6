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
//! 0.11 m), copied, not imported, so that this file does not depend on the planar models — except
//! the sole's centre ahead of the ankle, `params::SOLE_CENTRE_X_M`, a fact of the robot kept in one
//! place. The
//! gains are the running stabilisation's, `local::StabilizationGains` (`K_p` = 2000 / 1500
//! N·m/rad for φx / φy, `K_d` = 300 N·m·s/rad), as the planar models' are.
//!
//! Everything is plain Rust with fixed-size nalgebra types: [`SpatialModel::rhs`] does not
//! allocate. [`euler_step`] / [`integrate_euler`] are the fixed-step forward Euler scheme the
//! thesis uses for this model (4.5: `Δt = 3 ms`); on a [`SpatialGrid`] with the Euler step as
//! its grid step `integrate_euler` reads the precomputed rows by index.

use super::integrate::InputGrid;
use super::lanes::{Fast, Lane2};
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
    /// Offset of the sole's centre ahead of the foot's reference point, m: the centre of
    /// pressure lies in `[c − l/2, c + l/2]` ahead of the ankle, so the sagittal limits are
    /// `[−(c + l/2) F_z, (l/2 − c) F_z]` (`ModelParams::sole_centre_m`; the robot's 0.04 m).
    pub sole_centre_x_m: f64,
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
            sole_centre_x_m: super::params::SOLE_CENTRE_X_M,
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
    /// `[−(c + l/2) F_z, (l/2 − c) F_z]` for φx and `±F_z w/2` for φy with the planned vertical
    /// force `F_z`, the foot length `l` / width `w` and the sole's centre `c` ahead of the
    /// ankle of `params` (the feasible range of the CoP's shift from the foot's reference
    /// point; the moment about `y` is `−p_x F_z`).
    pub fn from_sample(s: &MotionSample, params: &SpatialParams) -> SpatialInput {
        let fz = s.force_n[2].max(0.0);
        let half = 0.5 * params.foot_length_m;
        let c = params.sole_centre_x_m;
        let ly = 0.5 * fz * params.foot_width_m;
        SpatialInput {
            body: s.body,
            feet: s.feet,
            t_id_nm: [s.t_id_nm[1], s.t_id_nm[0]],
            inclination_d_rad: [-s.inclination_d_rad[0], s.inclination_d_rad[1]],
            torque_limits_nm: [[-(c + half) * fz, (half - c) * fz], [-ly, ly]],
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

/// The mass moments of the three point masses `j` in `T` that `M_s` and `h_s` of (4.66)
/// consist of (the closed form is in the doc of `mass_and_bias_row`), the feet for (4.65), the
/// inputs of (4.20) and the hand for (4.56): what [`SpatialRow`] is made of, in the layout of
/// the previous implementation, which is kept as the reference of the lane-wise evaluation
/// ([`SpatialModel::derivative_reference`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct MomentRow {
    /// `Σ m_j p_j`, `Σ m_j ṗ_j`, `Σ m_j p̈_j` (`p_j = T r_j`).
    p: [f64; 3],
    v: [f64; 3],
    a: [f64; 3],
    /// `Σ m_j p_j p_jᵀ` as `[xx, yy, zz, xy, xz, yz]`.
    s: [f64; 6],
    /// `c[i][k] = Σ m_j p_j,i ṗ_j,k`.
    c: [[f64; 3]; 3],
    /// `Σ m_j (z_j ẍ_j − x_j z̈_j)`.
    d_zx_xz: f64,
    /// `Σ m_j (y_j z̈_j − z_j ÿ_j)`.
    d_yz_zy: f64,
    /// `Σ m_j x_j ÿ_j`, `Σ m_j y_j ẍ_j`, `Σ m_j z_j z̈_j`.
    d_xy: f64,
    d_yx: f64,
    d_zz: f64,
    /// Feet `[x, y, z, ẋ, ẏ, ż]` in `T`.
    feet: [[f64; 6]; 2],
    /// As [`SpatialInput`].
    t_id_nm: [f64; 2],
    inclination_d_rad: [f64; 2],
    torque_limits_nm: [[f64; 2]; 2],
    hand: Option<Kin3>,
}

/// The state-independent terms of the spatial model at one instant (thesis 6.4.1: what does
/// not depend on the state is evaluated for the horizon in advance), laid out for the
/// lane-wise evaluation of (4.66)–(4.67) ([`SpatialModel::row`]): pairs `[a, b]` are loaded
/// into the two lanes of one register ([`lanes`](super::lanes)), some entries negated or
/// doubled (exact operations) so that the evaluation needs neither the negation nor the
/// factor 2. With the mass moments `P = Σ m p`, `V = Σ m ṗ`, `A = Σ m p̈`, `S = Σ m p pᵀ`,
/// `C = Σ m p ṗᵀ` and the `D` terms of `mass_and_bias_row` (sums over the body and the feet,
/// `p = T r_j`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(16))]
pub struct SpatialRow {
    /// `[Sxx, Syy]`.
    pub s_diag: [f64; 2],
    /// `[Sxz, −Syz]`.
    pub s_xz_nyz: [f64; 2],
    /// `[−Px, Py]`.
    pub np: [f64; 2],
    /// `[Px, −Py]`.
    pub pn: [f64; 2],
    /// `[−Ax, Ay]`.
    pub na: [f64; 2],
    /// `[2 Vx, −2 Vy]`.
    pub v2: [f64; 2],
    /// `[Dzx − Dxz, Dyz − Dzy]`.
    pub d1: [f64; 2],
    /// `[Dxy, Dyx]`.
    pub d2: [f64; 2],
    /// `2 [Cxx, Cyy]`, `2 [Cxz, Czx]`, `2 [Czy, Cyz]`, `2 [Cxy, Cyx]`.
    pub c_diag2: [f64; 2],
    pub c_a2: [f64; 2],
    pub c_b2: [f64; 2],
    pub c_c2: [f64; 2],
    /// The feet (lanes: foot 1, foot 2) in `T`: `−x`, `y`, `z`, `−ẋ`, `ẏ`, `ż`.
    pub feet_nx: [f64; 2],
    pub feet_y: [f64; 2],
    pub feet_z: [f64; 2],
    pub feet_nvx: [f64; 2],
    pub feet_vy: [f64; 2],
    pub feet_vz: [f64; 2],
    /// As [`SpatialInput`], lanes `[φx, φy]`: `T_id`, `φ_d`, `T_min`, `T_max` (4.20).
    pub t_id_nm: [f64; 2],
    pub inclination_d_rad: [f64; 2],
    pub torque_min_nm: [f64; 2],
    pub torque_max_nm: [f64; 2],
    /// `Szz`, `Sxy`, `Pz`, `Az`, `2 Vz`, `Dzz`, `2 Czz`.
    pub szz: f64,
    pub sxy: f64,
    pub pz: f64,
    pub az: f64,
    pub vz2: f64,
    pub dzz: f64,
    pub czz2: f64,
    /// Hand `T r_a` for the wall contact (4.56).
    pub hand: Option<Kin3>,
}

impl SpatialRow {
    /// The lane layout of the moments `m` (negations and doublings only: exact).
    fn from_moments(m: &MomentRow) -> SpatialRow {
        let [sxx, syy, szz, sxy, sxz, syz] = m.s;
        let (c, f) = (&m.c, &m.feet);
        let lim = &m.torque_limits_nm;
        SpatialRow {
            s_diag: [sxx, syy],
            s_xz_nyz: [sxz, -syz],
            np: [-m.p[0], m.p[1]],
            pn: [m.p[0], -m.p[1]],
            na: [-m.a[0], m.a[1]],
            v2: [2.0 * m.v[0], -2.0 * m.v[1]],
            d1: [m.d_zx_xz, m.d_yz_zy],
            d2: [m.d_xy, m.d_yx],
            c_diag2: [2.0 * c[0][0], 2.0 * c[1][1]],
            c_a2: [2.0 * c[0][2], 2.0 * c[2][0]],
            c_b2: [2.0 * c[2][1], 2.0 * c[1][2]],
            c_c2: [2.0 * c[0][1], 2.0 * c[1][0]],
            feet_nx: [-f[0][0], -f[1][0]],
            feet_y: [f[0][1], f[1][1]],
            feet_z: [f[0][2], f[1][2]],
            feet_nvx: [-f[0][3], -f[1][3]],
            feet_vy: [f[0][4], f[1][4]],
            feet_vz: [f[0][5], f[1][5]],
            t_id_nm: m.t_id_nm,
            inclination_d_rad: m.inclination_d_rad,
            torque_min_nm: [lim[0][0], lim[1][0]],
            torque_max_nm: [lim[0][1], lim[1][1]],
            szz,
            sxy,
            pz: m.p[2],
            az: m.a[2],
            vz2: 2.0 * m.v[2],
            dzz: m.d_zz,
            czz2: 2.0 * c[2][2],
            hand: m.hand,
        }
    }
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
        Self::from_sin_cos(sx, cx, sy, cy)
    }

    #[inline(always)]
    fn from_sin_cos(sx: f64, cx: f64, sy: f64, cy: f64) -> Rot {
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

/// [`sin_cos`](super::eom::sin_cos) of both lanes: the same polynomial lane-wise when both
/// `|φ| ≤ 0.5`, otherwise `sin_cos` per lane (bitwise `sin_cos` of each lane either way).
#[inline(always)]
fn sin_cos2<V: Lane2>(phi: V) -> (V, V) {
    if phi.both_le_half() {
        let x = phi;
        let y = x * x;
        let y2 = y * y;
        let y4 = y2 * y2;
        let c = V::splat;
        let (pc, qc) = (&super::eom::SIN_P, &super::eom::COS_Q);
        let p = (c(pc[0]) + y * c(pc[1])) + y2 * (c(pc[2]) + y * c(pc[3])) + y4 * ((c(pc[4]) + y * c(pc[5])) + y2 * c(pc[6]));
        let q =
            (c(qc[0]) + y * c(qc[1])) + y2 * (c(qc[2]) + y * c(qc[3])) + y4 * ((c(qc[4]) + y * c(qc[5])) + y2 * (c(qc[6]) + y * c(qc[7])));
        (x + x * y * p, c(1.0) + y * q)
    } else {
        let (sx, cx) = super::eom::sin_cos(phi.lo());
        let (sy, cy) = super::eom::sin_cos(phi.hi());
        (V::new(sx, sy), V::new(cx, cy))
    }
}

/// The parameters as the lane-wise kernel reads them (once per integration).
#[derive(Clone, Copy)]
struct Consts<V> {
    /// `[Θyy, Θxx]`, `[Θxx, Θyy]`.
    th_rev: V,
    th: V,
    g: V,
    /// `M22 = m` and `m g`.
    m22: f64,
    m22g: f64,
    /// `−k`, `d`, `z0` of the contacts; `K_p`, `K_d` of (4.20).
    nk: V,
    d: V,
    z0: V,
    kp: V,
    kd: V,
}

impl<V: Lane2> Consts<V> {
    #[inline(always)]
    fn new(p: &SpatialParams) -> Self {
        let m22 = p.body_mass_kg + 2.0 * p.foot_mass_kg;
        Consts {
            th_rev: V::new(p.theta_yy_kg_m2, p.theta_xx_kg_m2),
            th: V::new(p.theta_xx_kg_m2, p.theta_yy_kg_m2),
            g: V::splat(p.gravity_m_per_s2),
            m22,
            m22g: m22 * p.gravity_m_per_s2,
            nk: V::splat(-p.contact_stiffness_n_per_m),
            d: V::splat(p.contact_damping_n_s_per_m),
            z0: V::splat(p.z0_m),
            kp: V::new(p.kp_nm_per_rad[0], p.kp_nm_per_rad[1]),
            kd: V::new(p.kd_nm_s_per_rad[0], p.kd_nm_s_per_rad[1]),
        }
    }
}

/// What the lane-wise kernel computes: `[φ̈x, φ̈y]`, `z̈`, singular `M_s`, and the by-products
/// of [`SpatialEval`] (lanes: feet resp. inclinations).
struct KernelOut<V> {
    qdd: V,
    zdd: f64,
    singular: bool,
    dz: V,
    force: V,
    t_stab: V,
    wall_force: Vector3<f64>,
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
        SpatialRow::from_moments(&self.moments(u))
    }

    /// The mass moments of [`row`](Self::row) in the layout of the reference evaluation.
    #[inline]
    fn moments(&self, u: &SpatialInput) -> MomentRow {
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
        MomentRow {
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
    fn mass_and_bias_row(&self, rot: &Rot, z: &SpatialState, r: &MomentRow) -> ([f64; 6], Vector3<f64>) {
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

    /// The previous implementation of [`eval_row`](Self::eval_row) (scalar, on the mass
    /// moments): the reference the lane-wise evaluation is tested against, bitwise
    /// (`blocks/tests/prediction_spatial.rs`).
    fn eval_reference_into(&self, r: &MomentRow, z: &SpatialState, out: &mut SpatialEval) {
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

    /// `ż_s` (4.67) for state `z` from a precomputed row by the reference implementation
    /// (`eval_reference_into`, the scalar evaluation on the mass moments this model used before
    /// the lane-wise one) and whether `M_s` was singular: the test reference of
    /// [`derivative`](Self::derivative), which must equal it bitwise.
    #[doc(hidden)]
    pub fn derivative_reference(&self, z: &SpatialState, u: &SpatialInput) -> (SpatialState, bool) {
        let mut out = SpatialEval::default();
        self.eval_reference_into(&self.moments(u), z, &mut out);
        (out.derivative, out.singular)
    }

    /// `ż_s` from a row with the lanes `V` (the general path of the Euler loop).
    #[inline(always)]
    fn derivative_lanes<V: Lane2>(&self, r: &SpatialRow, z: &SpatialState) -> SpatialState {
        let mut out = SpatialEval::default();
        self.eval_lanes_into::<V>(r, z, &mut out);
        out.derivative
    }

    #[inline(always)]
    fn eval_into(&self, r: &SpatialRow, z: &SpatialState, out: &mut SpatialEval) {
        self.eval_lanes_into::<Fast>(r, z, out)
    }

    /// [`eval_row`](Self::eval_row) with the lanes `V` (the same result for every `V`).
    #[inline(always)]
    fn eval_lanes_into<V: Lane2>(&self, r: &SpatialRow, z: &SpatialState, out: &mut SpatialEval) {
        let k = Consts::<V>::new(&self.params);
        let (phi, w) = (V::new(z.q[0], z.q[1]), V::new(z.qd[0], z.qd[1]));
        let e = self.kernel(&k, r, phi, z.q[2], w, z.qd[2]);
        out.contact_distance_m = [e.dz.lo(), e.dz.hi()];
        out.contact_force_n = [e.force.lo(), e.force.hi()];
        out.t_stab_nm = [e.t_stab.lo(), e.t_stab.hi()];
        out.wall_force_n = e.wall_force;
        out.singular = e.singular;
        out.derivative = SpatialState { q: z.qd, qd: Vector3::new(e.qdd.lo(), e.qdd.hi(), e.zdd) };
    }

    /// The right-hand side (4.66)–(4.67) lane-wise: `M_s`, `h_s` in the closed form of
    /// `mass_and_bias_row`, the contacts (4.65), the stabilisation (4.20), the wall (4.56)–
    /// (4.58) and the adjugate solve of `solve_symmetric3`, with the same IEEE operations in
    /// the same order as that reference, pairs of them packed into the lanes of `V`: the
    /// inclinations `[φx, φy]` and rates `W = [φ̇x, φ̇y]` (and their sines and cosines, the
    /// diagonal `[M00, M11]`, the column `[M02, M12]`, `[h0, h1]`, the torques), the two feet
    /// (distances, rates, forces) and the cofactors. Products that are the same in both lanes
    /// come for free: `c ⊙ swap(c) = [cx cy, cy cx]` is `cx cy` in both. Bitwise
    /// [`derivative_reference`](Self::derivative_reference)
    /// (`blocks/tests/prediction_spatial.rs`; the only possible difference, the sign of an
    /// exact zero, e.g. `−(a + b)` against `(−a) − b`, does not change a non-zero result).
    #[inline(always)]
    fn kernel<V: Lane2>(&self, k: &Consts<V>, r: &SpatialRow, phi: V, z: f64, w: V, zd: f64) -> KernelOut<V> {
        let (s, c) = sin_cos2(phi);
        let cc = c * c;
        let sc = s * c.swap(); // [sx cy, sy cx]
        let scs = sc.swap(); // [cx sy, sx cy]
        let cxcy = c * c.swap(); // cx cy in both lanes
        let sxsy = s * s.swap(); // sx sy in both lanes
        let cxcy2 = cxcy * cxcy;
        let kk = s * s + cxcy2; // [k00, k11]
        let k01 = -(cxcy * sxsy);
        let szz = V::splat(r.szz);
        let sxy = V::splat(r.sxy);
        // M_s (4.66): [M00, M11], M01, [M02, M12]; M22 = m.
        let md = (V::load(&r.s_diag) + szz * kk) + k.th_rev * cc.swap();
        let s2 = V::load(&r.s_xz_nyz);
        let m01 = (s2 * s.swap()).hsum() + (szz * k01 - sxy * cxcy).lo();
        let mo = V::load(&r.np) * c - V::splat(r.pz) * sc;
        // h_s (4.66): [h0, h1] as the sum of four pairs, h2.
        let ww = w * w;
        let wws = ww.swap();
        let wxy = w * w.swap();
        let w2 = ww + wws;
        let e = szz * (sxsy * w2 - (cxcy + cxcy) * wxy) - sxsy * V::splat(r.dzz);
        let gg = (k.th * c) * s; // [Θxx cx sx, Θyy cy sy]
        let t1 = ((c.swap() * V::load(&r.d1) - scs * V::load(&r.d2)) + k.g * mo) + scs * e;
        let t2 = wws * (s2 * c.swap() + sxy * scs);
        let (sx, sy) = (s.dup_lo(), s.dup_hi());
        let t3 = (w * V::load(&r.c_diag2) + V::splat(r.czz2) * (w * kk + w.swap() * k01))
            + w.swap() * ((V::load(&r.c_a2) * sy - V::load(&r.c_b2) * sx) - V::load(&r.c_c2) * cxcy);
        let t4 = gg * wws - gg.swap() * (wxy + wxy);
        let h = ((t1 + t2) + t3) + t4;
        let h2 = ((k.m22g + (V::load(&r.na) * s).hsum()) + r.az * cxcy.lo())
            + ((V::load(&r.pn) * s * ww).hsum() - r.pz * (cxcy * w2 - (sxsy + sxsy) * wxy).lo())
            - ((V::load(&r.v2) * c * w).hsum() + r.vz2 * (sc * w).hsum());
        let mut r01 = -h;
        let mut r2 = -h2;
        // Point-foot contacts (4.65), lanes = feet: distance, gradient rows `∂Δz/∂[φx, φy]`,
        // rate, force (zero where open: `Δz ≥ 0` or pulling).
        let (fnx, fy, fz) = (V::load(&r.feet_nx), V::load(&r.feet_y), V::load(&r.feet_z));
        let dz = (V::splat(z) + ((sy * fy + sx * fnx) + cxcy * fz)) - k.z0;
        let g0 = c.dup_lo() * fnx - sc.dup_lo() * fz;
        let g1 = c.dup_hi() * fy - sc.dup_hi() * fz;
        let rate = ((g0 * w.dup_lo() + g1 * w.dup_hi()) + V::splat(zd))
            + ((sy * V::load(&r.feet_vy) + sx * V::load(&r.feet_nvx)) + cxcy * V::load(&r.feet_vz));
        let force = (k.nk * dz - k.d * rate).pos_where_neg(dz);
        let (p0, p1) = (g0 * force, g1 * force);
        r01 = (r01 + p0.unpack_lo(p1)) + p0.unpack_hi(p1);
        r2 = (r2 + force.lo()) + force.hi();
        // Stabilisation torque (4.20) per inclination.
        let raw = (V::load(&r.t_id_nm) + k.kp * (V::load(&r.inclination_d_rad) - phi)) - k.kd * w;
        let t_stab = raw.clamp_lh(V::load(&r.torque_min_nm), V::load(&r.torque_max_nm));
        r01 = r01 + t_stab;
        // Arm/wall contact (4.56)–(4.58).
        let mut wall_force = Vector3::zeros();
        if let (Some(wl), Some(hand)) = (self.params.wall, r.hand) {
            let nn = wl.normal.norm_squared();
            if nn > 0.0 {
                let rot = Rot::from_sin_cos(s.lo(), c.lo(), s.hi(), c.hi());
                let j = rot.jacobian(&hand.p);
                let qd = Vector3::new(w.lo(), w.hi(), zd);
                let pos = Vector3::new(0.0, 0.0, z) + rot.a(&hand.p);
                let v = j * qd + rot.a(&hand.v);
                let d = wl.normal.dot(&(pos - wl.neutral_point_m));
                if d < 0.0 {
                    let mag = -(wl.stiffness_n_per_m * d + wl.damping_n_s_per_m * wl.normal.dot(&v));
                    if mag > 0.0 {
                        let f = wl.normal * (mag / nn);
                        wall_force = f;
                        let jf = j.transpose() * f; // (4.57)
                        r01 = r01 + V::new(jf.x, jf.y);
                        r2 += jf.z;
                    }
                }
            }
        }
        // The adjugate solve of `solve_symmetric3` with M = [[a, b, c], [b, d, e], [c, e, f]].
        let (a, d) = (md.lo(), md.hi());
        let b = m01;
        let (cm, em) = (mo.lo(), mo.hi());
        let fm = k.m22;
        let x1 = md * V::splat(fm) - mo * mo; // [c11, c00]
        let x2 = V::splat(b) * mo - mo.swap() * md; // [c12, c02]
        let c01 = cm * em - b * fm;
        let c22 = a * d - b * b;
        let (c00, c02, c12) = (x1.hi(), x2.hi(), x2.lo());
        let det = (a * c00 + b * c01) + cm * c02;
        let scale = a.abs() * d.abs() * fm.abs();
        // `det.is_finite() && |det| > 1e-12 scale && scale > 0` of `solve_symmetric3`
        // (`|det| < ∞` is `is_finite`: false for ±∞ and NaN).
        let adet = det.abs();
        let (qdd, zdd, singular) = if adet < f64::INFINITY && adet > 1e-12 * scale && scale > 0.0 {
            let inv = 1.0 / det;
            let cc01 = V::splat(c01);
            let (x1s, x2s) = (x1.swap(), x2.swap()); // [c00, c11], [c02, c12]
            let xy = ((x1s.unpack_lo(cc01) * r01.dup_lo() + cc01.unpack_hi(x1s) * r01.dup_hi()) + x2s * V::splat(r2)) * V::splat(inv);
            let zz = ((c02 * r01.lo() + c12 * r01.hi()) + c22 * r2) * inv;
            (xy, zz, false)
        } else {
            (V::splat(0.0), 0.0, true)
        };
        KernelOut { qdd, zdd, singular, dz, force, t_stab, wall_force }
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
        let [a, b, c, d, e, f] = self.mass_and_bias_row(&Rot::new(z.q[0], z.q[1]), z, &self.moments(u)).0;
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
/// On x86-64 the loop (with the right-hand side inlined) is compiled three times and chosen
/// at run time: with AVX-512 (F, VL, DQ: 32 vector registers, fewer spills of the lane-wise
/// kernel's ~40 live pairs), with AVX (three-operand VEX forms), or for the baseline target.
/// All three perform the same IEEE operations in the same order (no fused multiply-add: Rust
/// never contracts), so bitwise the states of [`integrate_euler_without_avx`] and of the
/// portable lanes, [`integrate_euler_portable`] (`blocks/tests/prediction_spatial.rs`).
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
    {
        if super::lanes::has_avx512() {
            // SAFETY: the processor has AVX-512 F, VL and DQ (checked just above).
            return unsafe { integrate_euler_avx512(model, t0, z0, motion, dt, n, observe) };
        }
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the processor has AVX (checked just above).
            return unsafe { integrate_euler_avx(model, t0, z0, motion, dt, n, observe) };
        }
    }
    integrate_euler_body::<Fast, M>(model, t0, z0, motion, dt, n, observe)
}

/// [`integrate_euler`] compiled for the baseline target only (no AVX): the reference its
/// AVX and AVX-512 paths are tested against.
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
    integrate_euler_body::<Fast, M>(model, t0, z0, motion, dt, n, observe)
}

/// [`integrate_euler`] with the portable scalar lanes ([`Scalar2`](super::lanes::Scalar2), what
/// targets without SSE2 run): the reference the SIMD lanes are tested against.
#[doc(hidden)]
pub fn integrate_euler_portable<M: SpatialMotion + ?Sized>(
    model: &SpatialModel,
    t0: f64,
    z0: SpatialState,
    motion: &M,
    dt: f64,
    n: usize,
    observe: impl FnMut(usize, f64, &SpatialState),
) -> SpatialState {
    integrate_euler_body::<super::lanes::Scalar2, M>(model, t0, z0, motion, dt, n, observe)
}

/// The Euler loop of [`integrate_euler`] with the input looked up by time at every step and
/// the previous, scalar implementation of the right-hand side
/// ([`SpatialModel::derivative_reference`]): the reference of the lane-wise kernel.
#[doc(hidden)]
pub fn integrate_euler_reference<M: SpatialMotion + ?Sized>(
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
        let d = match motion.input_ref(t) {
            Some(u) => model.derivative_reference(&z, u).0,
            None => model.derivative_reference(&z, &motion.input_at(t)).0,
        };
        let next = z.add_scaled(&d, dt);
        if !next.is_finite() {
            break;
        }
        z = next;
        observe(k + 1, t0 + dt * (k + 1) as f64, &z);
    }
    z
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
    integrate_euler_body::<Fast, M>(model, t0, z0, motion, dt, n, observe)
}

/// [`integrate_euler_body`] compiled with AVX-512 F, VL and DQ.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,avx2,avx512f,avx512vl,avx512dq")]
fn integrate_euler_avx512<M: SpatialMotion + ?Sized>(
    model: &SpatialModel,
    t0: f64,
    z0: SpatialState,
    motion: &M,
    dt: f64,
    n: usize,
    observe: impl FnMut(usize, f64, &SpatialState),
) -> SpatialState {
    integrate_euler_body::<Fast, M>(model, t0, z0, motion, dt, n, observe)
}

#[inline(always)]
fn integrate_euler_body<V: Lane2, M: SpatialMotion + ?Sized>(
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
        let k = Consts::<V>::new(&model.params);
        return match usize::try_from(j0).ok().and_then(|j| g.rows.get(j..j.checked_add(n)?)) {
            // Every step inside the grid (the usual case): the rows in order, no clamping.
            Some(rows) => euler_on_rows(model, &k, rows.iter(), t0, z, dt, &mut observe),
            None => {
                let last = (g.rows.len() - 1) as i64;
                let rows = (0..n).map(|k1| &g.rows[(j0 + k1 as i64).clamp(0, last) as usize]);
                euler_on_rows(model, &k, rows, t0, z, dt, &mut observe)
            }
        };
    }
    for k in 0..n {
        let t = t0 + dt * k as f64;
        let d = match motion.input_ref(t) {
            Some(u) => model.derivative_lanes::<V>(&model.row(u), &z),
            None => model.derivative_lanes::<V>(&model.row(&motion.input_at(t)), &z),
        };
        let next = z.add_scaled(&d, dt);
        if !next.is_finite() {
            break;
        }
        z = next;
        observe(k + 1, t0 + dt * (k + 1) as f64, &z);
    }
    z
}

/// The index-based Euler loop of [`integrate_euler`]: one step per row of `rows`, the state as
/// lanes `[φx, φy]`, `[φ̇x, φ̇y]`, `[z, ż]`, the kernel of `derivative_row` and the update of
/// `add_scaled`, operation for operation.
#[inline(always)]
fn euler_on_rows<'a, V: Lane2>(
    model: &SpatialModel,
    k: &Consts<V>,
    rows: impl Iterator<Item = &'a SpatialRow>,
    t0: f64,
    z0: SpatialState,
    dt: f64,
    observe: &mut impl FnMut(usize, f64, &SpatialState),
) -> SpatialState {
    let mut z = z0;
    let (mut phi, mut w, mut zz) = (V::new(z.q[0], z.q[1]), V::new(z.qd[0], z.qd[1]), V::new(z.q[2], z.qd[2]));
    let (h, zero) = (V::splat(dt), V::splat(0.0));
    for (k1, r) in rows.enumerate() {
        let e = model.kernel(k, r, phi, zz.lo(), w, zz.hi());
        let (phi1, w1) = (phi + w * h, w + e.qdd * h);
        // `[z + ż h, ż + z̈ h]`.
        let zz1 = zz + zz.unpack_hi(V::splat(e.zdd)) * h;
        // `SpatialState::is_finite`: `0 · v` is ±0 for every finite entry, NaN otherwise.
        if ((zero * phi1 + zero * w1) + zero * zz1).hsum() != 0.0 {
            break;
        }
        (phi, w, zz) = (phi1, w1, zz1);
        z = SpatialState { q: Vector3::new(phi.lo(), phi.hi(), zz.lo()), qd: Vector3::new(w.lo(), w.hi(), zz.hi()) };
        observe(k1 + 1, t0 + dt * (k1 + 1) as f64, &z);
    }
    z
}
