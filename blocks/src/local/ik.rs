//! InverseKinematicsBlock: velocity-level inverse kinematics of the 22 task-space coordinates
//! onto the 30 coordinates of the floating-base robot, thesis eq. (3.5) (section 3.2.3), and
//! the joint → motor conversion with the gear ratios of Table 3.1.
//!
//! ```text
//! q̇_d = J#_w,W ẇ_mod + (E − J#_w,W J_w) W⁻¹ (−α ∂H/∂q)ᵀ                  (3.5)
//! J#_w,W = W⁻¹ J_wᵀ (J_w W⁻¹ J_wᵀ + λ² E)⁻¹
//! ```
//!
//! Task space (`TaskSpace`, planning frame = model world frame): rows 0–5 the sole reference
//! frames (`r_sole`, `l_sole`) relative to the CoG, `J = J_sole,lin − J_G`; rows 6–11 the foot
//! orientations relative to the upper body, given as roll–pitch–yaw of `R_Tᵀ R_foot`
//! (`R = Rz(yaw) Ry(pitch) Rx(roll)`), rows `R_Tᵀ (J_foot,ang − J_T,ang)`; rows 12–14 the CoG,
//! `J_G`; rows 15–17 the upper-body orientation `(φx, φy, yaw)` in the inclination convention
//! of (3.6)–(3.10): `R_T = Rz(yaw) Ry(−φx) Rx(asin(sin φy / cos φx))`, so that
//! `φx = asin(R_20)`, `φy = asin(R_21)` and the heading of the projected x axis is the yaw
//! (3.8); rows 18–21 the toe and pan/tilt joints. Orientation errors are rotation vectors
//! `log(R_d Rᵀ)`; Euler-angle rates are turned into angular velocities by a central
//! difference of the rotation. The robot is eight times redundant (arms, pelvis).
//!
//! Discretisation: the integration `q_d ← q_d + q̇_d t_c` is closed on the task error, i.e.
//! each tick takes the Newton step `Δν = J#(w_mod − w(q_d)) + null` (the CLIK form of (3.5)
//! with feedback gain `1/t_c`), and repeats the task part (without null space) up to
//! `max_iterations` times while `‖w_mod − w(q_d)‖ > tolerance`. The reported `q̇_d` is
//! (3.5) evaluated with `ẇ_mod`. The first valid target (and the first after a reset) is
//! solved with up to `init_iterations` iterations from the comfort pose.
//!
//! Cost `H(q) = Σ_i ½ k_c ((q_i − q_c,i)/h_i)² + k_l ((q_i − m_i)/h_i)⁸` (comfort pose `q_c`,
//! joint-limit avoidance; `m_i`, `h_i` the middle and half range of joint `i`); the null-space
//! step is `−α t_c W⁻¹ ∂H/∂qᵀ` projected by `E − J# J`, which lowers `H` without changing the
//! task to first order.
//!
//! Singularity robustness: `σ_min` of `J W^(−1/2)` is estimated every iteration by inverse
//! iteration on the Cholesky factor of `J W⁻¹ Jᵀ` (warm-started); below `sigma_min` the
//! damping `λ² = λ_max² (1 − (σ_min/ε)²)` is added (damped least squares). Joint targets are
//! clamped to the URDF limits. A non-finite input or result holds the last good `q_d`
//! (velocities zero) and raises `fault`. All buffers are allocated at construction.
//!
//! Cost (one 1 kHz tick; about three of four stop after one iteration): one forward kinematics
//! without the frame poses per iteration (`Kinematics::update_bodies`; the first is the previous
//! tick's last), one Jacobian and one or two Cholesky factorisations per iteration. Rows 15–21
//! of (3.5)'s 22 × 22 system `J W⁻¹ Jᵀ + λ² E` are eliminated by their Schur complement
//! (`TaskRows`: they fix `ω_b` and four joint rates), so only a 15 × 15 system is factored, its
//! Gram matrix built from the feet's absolute rows, which only have their leg's columns. The
//! result equals the dense formulation up to round-off (≤ 4e-12 over the scenarios of
//! `blocks/tests/local_ik_reference.rs`, which keeps the dense first implementation).
//! Callgrind, push_in_place_full.ron over 14 s: 99.2k → 60.9k instructions per tick.
//!
//! Joint → motor: `θ = i q`, `θ̇ = i q̇` with Table 3.1 gear ratios (URDF comments): hip
//! flexion 50, knee 72 and ankle 70 (the maxima of their nonlinear kinematics, used as
//! constants here), all other joints 100.
//!
//! Ports: input `w_mod` (`gaitflow::TaskSpaceSample`). Outputs `q_d`, `q_dot_d` (joint
//! angles/rates, 24-vector in URDF joint order), `theta_d`, `theta_dot_d` (motor side),
//! `cog_m`, `cog_velocity_m_per_s` (Vector3, CoG of `q_d`, for the CoG height feedback of
//! (3.1)), `task_error` (f64, `‖w_mod − w(q_d)‖`), `damped` (bool), `fault` (bool).
//! Params: `urdf` (relative to the graph folder, default `robots/lola.urdf`), `foot_frames`,
//! `comfort_pose_rad` (overrides by joint name), `joint_weights` (diagonal of `W` by joint
//! name, default 1), `base_weight` (1), `null_gain_per_s` α (2), `comfort_weight` k_c (1),
//! `limit_weight` k_l (1), `sigma_min` ε (0.01), `max_damping` λ_max (0.05),
//! `max_iterations` (2), `init_iterations` (200), `tolerance` (1e-7), `max_step_rad` (0.2).
//!
//! Tolerance: 1e-7 (m, rad) is far below what the robot can resolve (one encoder count of
//! Table 3.1's 11520 counts/rev behind a gear of 100 is 5.5e-6 rad at the joint), and with it
//! about three of four ticks stop after the first iteration, i.e. evaluate (3.5) once per tick as
//! the thesis does. Measured on graphs/push_in_place_full.ron and push_in_place.ron over 14 s:
//! max task error 1.0e-7 with this default, 1.3e-7 with `max_iterations: 1`, 1e-10 with the former
//! `tolerance: 1e-10` (which ran the second iteration every tick).

use super::JointVector;
use crate::model::spatial::skew;
use crate::model::{BodyId, Configuration, FrameId, JointId, Kinematics, Model};
use crate::signals::{TaskSpace, TaskSpaceSample};
use gaitflow_framework::prelude::*;
use nalgebra::{DVector, Isometry3, Matrix3, Rotation3, SVector, Vector3};
use std::collections::BTreeMap;

/// Task-space dimension (thesis 3.2.3).
pub const NT: usize = 22;
/// Generalized coordinates (6 base + 24 joints).
pub const NV: usize = 30;
/// Joints.
pub const NJ: usize = 24;

type VT = SVector<f64, NT>;
type VV = SVector<f64, NV>;

/// Parameters of the inverse kinematics (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IkParams {
    pub urdf: String,
    /// Foot reference frames `[right, left]`.
    pub foot_frames: [String; 2],
    /// Comfort-pose overrides by joint name, rad.
    pub comfort_pose_rad: BTreeMap<String, f64>,
    /// Diagonal of `W` by joint name (default 1).
    pub joint_weights: BTreeMap<String, f64>,
    /// Diagonal of `W` for the six base coordinates.
    pub base_weight: f64,
    /// α, 1/s (0 switches the null-space term off).
    pub null_gain_per_s: f64,
    /// k_c.
    pub comfort_weight: f64,
    /// k_l.
    pub limit_weight: f64,
    /// ε: σ_min below which damping starts.
    pub sigma_min: f64,
    /// λ_max.
    pub max_damping: f64,
    pub max_iterations: u32,
    pub init_iterations: u32,
    pub tolerance: f64,
    /// Largest change of one coordinate per iteration, rad (or m).
    pub max_step_rad: f64,
}

impl Default for IkParams {
    fn default() -> Self {
        IkParams {
            urdf: "robots/lola.urdf".into(),
            foot_frames: ["r_sole".into(), "l_sole".into()],
            comfort_pose_rad: BTreeMap::new(),
            joint_weights: BTreeMap::new(),
            base_weight: 1.0,
            null_gain_per_s: 2.0,
            comfort_weight: 1.0,
            limit_weight: 1.0,
            sigma_min: 0.01,
            max_damping: 0.05,
            max_iterations: 2,
            init_iterations: 200,
            tolerance: 1e-7,
            max_step_rad: 0.2,
        }
    }
}

/// Default comfort pose of LOLA (knees bent, feet flat, arms slightly out), rad.
pub fn default_comfort(name: &str) -> f64 {
    let side = if name.starts_with("r_") { -1.0 } else { 1.0 };
    match name.get(2..).unwrap_or("") {
        "hip_flex" => -0.35,
        "knee" => 0.7,
        "ankle_flex" => -0.35,
        "shoulder_add" => 0.1 * side,
        "elbow" => -0.3,
        _ => 0.0,
    }
}

/// Gear ratio of a joint (Table 3.1 via the URDF comments).
pub fn gear_ratio(name: &str) -> f64 {
    if name.contains("hip_flex") {
        50.0
    } else if name.contains("knee") {
        72.0
    } else if name.contains("ankle") {
        70.0
    } else {
        100.0
    }
}

/// Upper-body rotation from the inclinations `(φx, φy)` of (3.9)–(3.10) and the yaw (module
/// doc).
pub fn body_rotation(phi_x: f64, phi_y: f64, yaw: f64) -> Rotation3<f64> {
    let c = phi_x.cos();
    let roll = (phi_y.sin() / if c.abs() > 1e-9 { c } else { 1e-9 }).clamp(-1.0, 1.0).asin();
    Rotation3::from_euler_angles(0.0, 0.0, yaw)
        * Rotation3::from_euler_angles(0.0, -phi_x, 0.0)
        * Rotation3::from_euler_angles(roll, 0.0, 0.0)
}

/// `(φx, φy, yaw)` of an upper-body rotation (inverse of [`body_rotation`]).
pub fn body_angles(r: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(r[(2, 0)].clamp(-1.0, 1.0).asin(), r[(2, 1)].clamp(-1.0, 1.0).asin(), r[(1, 0)].atan2(r[(0, 0)]))
}

fn foot_rotation(a: &Vector3<f64>) -> Rotation3<f64> {
    Rotation3::from_euler_angles(a.x, a.y, a.z)
}

/// Angular velocity (left/spatial) of `f(x + ẋ t)` at `t = 0`, by a central difference.
fn spatial_rate(f: impl Fn(&Vector3<f64>) -> Rotation3<f64>, x: &Vector3<f64>, xd: &Vector3<f64>) -> Vector3<f64> {
    const H: f64 = 1e-5;
    let a = f(&(x + xd * H));
    let b = f(&(x - xd * H));
    (a * b.inverse()).scaled_axis() / (2.0 * H)
}

/// Rotation vector of `R_d Rᵀ` (robust to slightly non-orthonormal `R`).
fn log_err(rd: &Rotation3<f64>, r: &Matrix3<f64>) -> Vector3<f64> {
    let m = rd.matrix() * r.transpose();
    let v = Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]) * 0.5;
    let s = v.norm();
    let c = 0.5 * (m.trace() - 1.0);
    if c < 0.0 && s < 1e-6 {
        // Close to a half turn: go through the quaternion.
        let q = nalgebra::UnitQuaternion::from_matrix(&m);
        return q.scaled_axis();
    }
    let th = s.atan2(c);
    if s > 1e-300 { v * (th / s) } else { v }
}

/// Status of the last solve.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct IkStatus {
    /// Non-finite input or result: the last good `q_d` was held.
    pub fault: bool,
    /// Damped least squares was active.
    pub damped: bool,
    /// Estimated smallest singular value of `J W^(−1/2)`.
    pub sigma_min: f64,
    /// `‖w_mod − w(q_d)‖` after the solve.
    pub task_error: f64,
    /// Iterations taken.
    pub iterations: u32,
    /// A joint was clamped to its limit.
    pub limited: bool,
    /// Why the last solve failed (with `fault`).
    pub reason: Option<&'static str>,
}

/// Rows of the reduced system: task rows 0–14 (module doc of [`TaskRows`]).
const NR: usize = 15;
/// Core columns: the joints other than the four of task rows 18–21.
const NC: usize = NJ - 4;
/// Eliminated columns: the base rotation `ω_b` (3) and the joints of task rows 18–21 (4).
const NE: usize = 7;

/// The task Jacobian `J` (22 × 30) in the form the solver uses, and the Cholesky factor of
/// the reduced system that gives `(J W⁻¹ Jᵀ + λ² E)⁻¹` of (3.5).
///
/// Structure of `J` (fixed by the model): rows 15–17 (upper-body orientation) are `R_T` on
/// the three base rotation columns and zero elsewhere; rows 18–21 (toe, pan/tilt) a single 1
/// in the column of their joint; rows 6–11 (foot orientation relative to the upper body) only
/// have the columns of the joints between the base and the foot; rows 0–5 (feet relative to
/// the CoG) are `J_foot,lin − J_G`, whose base translation columns cancel (`R − R`).
///
/// Block elimination of rows 15–21. With `y = (J W⁻¹ Jᵀ + λ² E)⁻¹ b` split into `y_r` (rows
/// 0–14), `y_b` (15–17), `y_u` (18–21), and the columns into the core `C` (base translation
/// and the 20 other joints), `ω` (base rotation, `W_ω = w_ω E` since the base weight is one
/// scalar) and `U` (the joints of rows 18–21), the blocks of `A = J W⁻¹ Jᵀ + λ² E` are
/// `A_bb = (w_ω⁻¹ + λ²) E` (`R_T R_Tᵀ = E`), `A_uu = W_U⁻¹ + λ² E` (diagonal), `A_bu = 0`,
/// `A_rb = w_ω⁻¹ J_rω R_Tᵀ`, `A_ru = J_rU W_U⁻¹`. The Schur complement of the diagonal blocks
/// is
///
/// ```text
/// S = J_rC W_C⁻¹ J_rCᵀ + Σ_{c ∈ ω, U} J_rc w̃_c J_rcᵀ + λ² E,   w̃_c = w_c⁻¹ λ² / (w_c⁻¹ + λ²)
/// ```
///
/// (15 × 15; without damping only the core columns remain: rows 15–21 fix `ω_b` and the four
/// joint rates exactly), and
///
/// ```text
/// S y_r = b_r − J_rω f_ω R_Tᵀ b_b − J_rU F_U b_u,        f_c = w_c⁻¹ / (w_c⁻¹ + λ²)
/// y_b = (b_b − w_ω⁻¹ R_T J_rωᵀ y_r) / (w_ω⁻¹ + λ²),   y_u = (b_u − W_U⁻¹ J_rUᵀ y_r) ⊘ (w_U⁻¹ + λ²).
/// ```
///
/// This is the same `y` as the 22 × 22 system in exact arithmetic (round-off differs:
/// `blocks/tests/local_ik_reference.rs` keeps the dense first implementation and compares
/// every tick). `J_rC` is stored with the foot rows absolute (`J_foot,lin` instead of
/// `J_foot,lin − J_G`): there they only have the columns of their leg, and the core columns
/// are ordered (foot-0-only joints, joints shared by both legs, foot-1-only joints, the rest)
/// so that each row's non-zero columns lie in one range `range[row]`. `S` follows from the
/// Gram matrix of these rows by `T⁻¹ (·) T⁻ᵀ` (`T`: foot rows plus the CoG rows), plus the
/// base translation columns, which only the CoG rows have. Products with `J` and `Jᵀ` use the
/// same storage.
#[derive(Debug, Clone)]
struct TaskRows {
    /// Joint index of each core column.
    core: [usize; NC],
    /// Joint index of the joints of rows 18–21.
    unit: [usize; 4],
    /// `[lo, hi)`: the core columns where row `r` of `ja` can be non-zero.
    range: [(usize, usize); NR],
    /// The core columns of each leg (`chain[f][..chain_len[f]]`).
    chain: [[usize; NC]; 2],
    chain_len: [usize; 2],
    /// A joint of rows 18–21 moves foot `f` (then it appears in the foot rows).
    unit_in_chain: [[bool; 4]; 2],
    /// Rows 0–14 over the core joint columns, rows 0–5 as `J_foot,lin` (absolute).
    ja: [[f64; NC]; NR],
    /// `ja W_C⁻¹`.
    jwa: [[f64; NC]; NR],
    /// Rows 0–14 (as in the task, rows 0–5 relative to the CoG) over the eliminated columns
    /// `[ω_b; joints of rows 18–21]`.
    je: [[f64; NE]; NR],
    /// `R_T`: rows 15–17 over `ω_b`, and the CoG rows over the base translation columns.
    rb: Matrix3<f64>,
    /// `W⁻¹` of the core joint columns, of the eliminated columns and of the base translation.
    w_core: [f64; NC],
    w_elim: [f64; NE],
    w_v: [f64; 3],
    /// Lower triangle of the undamped `S₀ = J_rC W_C⁻¹ J_rCᵀ`.
    s0: [[f64; NR]; NR],
    /// Lower triangle of the damped `S` (when `l2 > 0`).
    a: [[f64; NR]; NR],
    /// Lower triangle of the Cholesky factor `L` of `S` (`L Lᵀ`).
    l: [[f64; NR]; NR],
    /// `λ²` of the factor in `l`.
    l2: f64,
}

/// `Σ a_k b_k` (equal lengths), four partial sums.
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut s = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for r in 0..4 {
            s[r] += x[r] * y[r];
        }
    }
    let mut t = (s[0] + s[1]) + (s[2] + s[3]);
    for (x, y) in ra.iter().zip(rb) {
        t += x * y;
    }
    t
}

/// The CoG row of the same component for a foot row (rows 0–5) of the task.
#[inline]
fn cog_row(r: usize) -> Option<usize> {
    if r < 6 { Some(12 + r % 3) } else { None }
}

#[allow(clippy::needless_range_loop)] // row/column indices mirror J, S and L
impl TaskRows {
    /// `core`: the core joints in the order of the type doc; `n`: how many of them are
    /// foot-0-only, shared, foot-1-only; `unit`: the joints of rows 18–21; `chain`: the joints
    /// moving each foot; `winv`: the diagonal of `W⁻¹`.
    fn new(core: [usize; NC], n: [usize; 3], unit: [usize; 4], chain: &[Vec<usize>; 2], winv: &VV) -> TaskRows {
        let (a, b) = ((0, n[0] + n[1]), (n[0], n[0] + n[1] + n[2]));
        let mut range = [(0, NC); NR];
        for r in 0..3 {
            range[r] = a;
            range[6 + r] = a;
            range[3 + r] = b;
            range[9 + r] = b;
        }
        let mut rows = TaskRows {
            core,
            unit,
            range,
            chain: [[0; NC]; 2],
            chain_len: [0; 2],
            unit_in_chain: [[false; 4]; 2],
            ja: [[0.0; NC]; NR],
            jwa: [[0.0; NC]; NR],
            je: [[0.0; NE]; NR],
            rb: Matrix3::identity(),
            w_core: std::array::from_fn(|c| winv[6 + core[c]]),
            w_elim: std::array::from_fn(|e| if e < 3 { winv[e] } else { winv[6 + unit[e - 3]] }),
            w_v: [winv[3], winv[4], winv[5]],
            s0: [[0.0; NR]; NR],
            a: [[0.0; NR]; NR],
            l: [[0.0; NR]; NR],
            l2: 0.0,
        };
        for f in 0..2 {
            for &k in &chain[f] {
                if let Some(u) = unit.iter().position(|&x| x == k) {
                    rows.unit_in_chain[f][u] = true;
                } else {
                    let c = core.iter().position(|&x| x == k).expect("chain joint is a core joint");
                    debug_assert!((range[3 * f].0..range[3 * f].1).contains(&c));
                    rows.chain[f][rows.chain_len[f]] = c;
                    rows.chain_len[f] += 1;
                }
            }
        }
        rows
    }

    /// `jwa = ja W_C⁻¹`.
    fn weight(&mut self) {
        for r in 0..NR {
            let (lo, hi) = self.range[r];
            for c in lo..hi {
                self.jwa[r][c] = self.ja[r][c] * self.w_core[c];
            }
        }
    }

    /// The 3 × 3 block `Σ_c jwa[3 i + a][c] ja[3 k + b][c]` of the Gram matrix of the
    /// stored rows for the row groups `i`, `k` (three rows each, one range), over their common
    /// range.
    #[inline]
    fn block(&self, i: usize, k: usize) -> [[f64; 3]; 3] {
        let ((li, hi), (lk, hk)) = (self.range[3 * i], self.range[3 * k]);
        let (lo, up) = (li.max(lk), hi.min(hk));
        let mut m = [[0.0; 3]; 3];
        if lo >= up {
            return m;
        }
        let w = [&self.jwa[3 * i][lo..up], &self.jwa[3 * i + 1][lo..up], &self.jwa[3 * i + 2][lo..up]];
        let j = [&self.ja[3 * k][lo..up], &self.ja[3 * k + 1][lo..up], &self.ja[3 * k + 2][lo..up]];
        for c in 0..up - lo {
            let (wc, jc) = ([w[0][c], w[1][c], w[2][c]], [j[0][c], j[1][c], j[2][c]]);
            for a in 0..3 {
                for b in 0..3 {
                    m[a][b] += wc[a] * jc[b];
                }
            }
        }
        m
    }

    /// `S₀` (lower triangle): the Gram matrix of the stored rows by 3 × 3 blocks of the row
    /// groups (feet absolute, foot orientations, CoG), turned to the task's relative foot rows
    /// (`T⁻¹ (·) T⁻ᵀ`), plus the base translation columns (CoG rows only).
    fn gram(&mut self) {
        const G: usize = NR / 3;
        let mut b = [[[[0.0; 3]; 3]; G]; G];
        for i in 0..G {
            for k in 0..=i {
                b[i][k] = self.block(i, k);
            }
        }
        // Block (i, k) for any order, entry (a, b).
        let blk = |i: usize, k: usize, x: usize, y: usize| if k <= i { b[i][k][x][y] } else { b[k][i][y][x] };
        let lin = |g: usize| g < 2;
        for i in 0..G {
            for k in 0..=i {
                for x in 0..3 {
                    for y in 0..if i == k { x + 1 } else { 3 } {
                        let mut v = blk(i, k, x, y);
                        if lin(k) {
                            v -= blk(i, 4, x, y);
                        }
                        if lin(i) {
                            v -= blk(4, k, x, y);
                            if lin(k) {
                                v += blk(4, 4, x, y);
                            }
                        }
                        self.s0[3 * i + x][3 * k + y] = v;
                    }
                }
            }
        }
        let rb = &self.rb;
        for i in 0..3 {
            for k in 0..=i {
                self.s0[12 + i][12 + k] +=
                    rb[(i, 0)] * self.w_v[0] * rb[(k, 0)] + rb[(i, 1)] * self.w_v[1] * rb[(k, 1)] + rb[(i, 2)] * self.w_v[2] * rb[(k, 2)];
            }
        }
    }

    /// `L Lᵀ = S` for damping `λ² = l2` (Cholesky–Banachiewicz on the lower triangle). False
    /// if a pivot is not positive (or NaN): not positive definite.
    fn cholesky(&mut self, l2: f64) -> bool {
        self.l2 = l2;
        let a = if l2 == 0.0 {
            &self.s0
        } else {
            let wt: [f64; NE] = std::array::from_fn(|e| self.w_elim[e] * l2 / (self.w_elim[e] + l2));
            for i in 0..NR {
                for k in 0..=i {
                    let mut x = self.s0[i][k];
                    for e in 0..NE {
                        x += self.je[i][e] * wt[e] * self.je[k][e];
                    }
                    self.a[i][k] = x;
                }
                self.a[i][i] += l2;
            }
            &self.a
        };
        let l = &mut self.l;
        for i in 0..NR {
            for k in 0..i {
                let s = a[i][k] - dot(&l[i][..k], &l[k][..k]);
                l[i][k] = s / l[k][k];
            }
            let d = a[i][i] - dot(&l[i][..i], &l[i][..i]);
            if d.is_nan() || d <= 0.0 {
                return false;
            }
            l[i][i] = d.sqrt();
        }
        true
    }

    /// `t_e = Σ_r je[r][e] y_r` (`J_re ᵀ y_r`).
    #[inline]
    fn je_t(&self, y: &[f64; NT]) -> [f64; NE] {
        let mut t = [0.0; NE];
        for r in 0..NR {
            for e in 0..NE {
                t[e] += self.je[r][e] * y[r];
            }
        }
        t
    }

    /// `(J W⁻¹ Jᵀ + λ² E)⁻¹ b` for the factor in `l` (type doc).
    fn solve(&self, b: &VT) -> VT {
        let [y] = self.solve_many([b]);
        y
    }

    /// `(J W⁻¹ Jᵀ + λ² E)⁻¹ b_k` for `K` right-hand sides in one sweep over `L`: each column
    /// goes through the operations of [`Self::solve`] in the same order (bitwise equal); the
    /// `K` independent substitution chains overlap.
    fn solve_many<const K: usize>(&self, b: [&VT; K]) -> [VT; K] {
        let l2 = self.l2;
        let f: [f64; NE] = std::array::from_fn(|e| self.w_elim[e] / (self.w_elim[e] + l2));
        let rbt = self.rb.transpose();
        let mut y = [[0.0; NT]; K];
        for (yk, bk) in y.iter_mut().zip(&b) {
            let om = rbt * Vector3::new(bk[15], bk[16], bk[17]);
            let beta = [om.x * f[0], om.y * f[1], om.z * f[2], bk[18] * f[3], bk[19] * f[4], bk[20] * f[5], bk[21] * f[6]];
            for r in 0..NR {
                yk[r] = bk[r] - dot(&self.je[r], &beta);
            }
        }
        for i in 0..NR {
            let (li, d) = (&self.l[i][..i], self.l[i][i]);
            for yk in y.iter_mut() {
                yk[i] = (yk[i] - dot(li, &yk[..i])) / d;
            }
        }
        // Lᵀ x = y, row by row of L from the bottom (contiguous reads).
        for i in (0..NR).rev() {
            let (li, d) = (&self.l[i][..i], self.l[i][i]);
            for yk in y.iter_mut() {
                let x = yk[i] / d;
                yk[i] = x;
                for (ym, lm) in yk[..i].iter_mut().zip(li) {
                    *ym -= lm * x;
                }
            }
        }
        let (wo, ro) = (self.w_elim[0], self.w_elim[0] + l2);
        for (yk, bk) in y.iter_mut().zip(&b) {
            let t = self.je_t(yk);
            let tw = self.rb * Vector3::new(t[0], t[1], t[2]);
            for r in 0..3 {
                yk[15 + r] = (bk[15 + r] - wo * tw[r]) / ro;
            }
            for u in 0..4 {
                let w = self.w_elim[3 + u];
                yk[18 + u] = (bk[18 + u] - w * t[3 + u]) / (w + l2);
            }
        }
        y.map(VT::from)
    }

    /// `W⁻¹ Jᵀ y_k` for `K` vectors, each with the operations of [`Self::jw_t`] (bitwise
    /// equal).
    fn jw_t_many<const K: usize>(&self, y: [&VT; K]) -> [VV; K] {
        let rbt = self.rb.transpose();
        y.map(|yk| {
            let ya: [f64; NT] = (*yk).into();
            let t = self.je_t(&ya);
            let mut x = VV::zeros();
            let xo = rbt * Vector3::new(yk[15], yk[16], yk[17]);
            let xv = rbt * Vector3::new(yk[12], yk[13], yk[14]);
            for r in 0..3 {
                x[r] = self.w_elim[r] * (t[r] + xo[r]);
                x[3 + r] = self.w_v[r] * xv[r];
            }
            // The CoG rows' coefficient for the absolute foot rows of `ja` (`T⁻ᵀ y`).
            let mut yp = [0.0; NR];
            yp.copy_from_slice(&ya[..NR]);
            for r in 0..3 {
                yp[12 + r] = ya[12 + r] - ya[r] - ya[3 + r];
            }
            let mut xc = [0.0; NC];
            for r in 0..NR {
                let (lo, hi) = self.range[r];
                let c = yp[r];
                for (o, w) in xc[lo..hi].iter_mut().zip(&self.jwa[r][lo..hi]) {
                    *o += w * c;
                }
            }
            for (c, &k) in self.core.iter().enumerate() {
                x[6 + k] = xc[c];
            }
            for (u, &k) in self.unit.iter().enumerate() {
                x[6 + k] = self.w_elim[3 + u] * (t[3 + u] + yk[18 + u]);
            }
            x
        })
    }

    /// `W⁻¹ Jᵀ y`.
    fn jw_t(&self, y: &VT) -> VV {
        let [x] = self.jw_t_many([y]);
        x
    }

    /// Rows `from..15` of `J x` (`NR` entries; the rows before `from` are zero). `from` is 0
    /// or 12 (the CoG rows).
    fn rows_mul(&self, x: &VV, from: usize) -> [f64; NR] {
        let xc: [f64; NC] = std::array::from_fn(|c| x[6 + self.core[c]]);
        let xe = [x[0], x[1], x[2], x[6 + self.unit[0]], x[6 + self.unit[1]], x[6 + self.unit[2]], x[6 + self.unit[3]]];
        let mut abs = [0.0; NR];
        for r in from..NR {
            let (lo, hi) = self.range[r];
            abs[r] = dot(&self.ja[r][lo..hi], &xc[lo..hi]);
        }
        let xv = self.rb * Vector3::new(x[3], x[4], x[5]);
        let mut out = [0.0; NR];
        for r in from..NR {
            let mut v = abs[r] + dot(&self.je[r], &xe);
            if let Some(g) = cog_row(r) {
                v -= abs[g];
            }
            if r >= 12 {
                v += xv[r - 12];
            }
            out[r] = v;
        }
        out
    }

    /// `J x`.
    fn j_mul(&self, x: &VV) -> VT {
        let r = self.rows_mul(x, 0);
        let xo = self.rb * Vector3::new(x[0], x[1], x[2]);
        let mut out = VT::zeros();
        out.fixed_rows_mut::<NR>(0).copy_from_slice(&r);
        out.fixed_rows_mut::<3>(15).copy_from(&xo);
        for (u, &k) in self.unit.iter().enumerate() {
            out[18 + u] = x[6 + k];
        }
        out
    }

    /// Rows 12–14 of `J x` (the CoG velocity).
    fn cog_rows(&self, x: &VV) -> Vector3<f64> {
        let r = self.rows_mul(x, 12);
        Vector3::new(r[12], r[13], r[14])
    }
}

/// The inverse kinematics of eq. (3.5) on a floating-base model with 24 joints.
#[derive(Debug, Clone)]
pub struct InverseKinematics {
    model: Model,
    kin: Kinematics,
    feet: [FrameId; 2],
    /// World poses of the two foot frames for the current forward kinematics.
    foot_pose: [Isometry3<f64>; 2],
    toe: [usize; 2],
    pan_tilt: [usize; 2],
    rows: Box<TaskRows>,
    q: Configuration,
    good: Configuration,
    dnu: DVector<f64>,
    qdot: VV,
    winv: VV,
    comfort: JointVector,
    lower: JointVector,
    upper: JointVector,
    gear: JointVector,
    eig: VT,
    alpha: f64,
    k_c: f64,
    k_l: f64,
    eps: f64,
    lambda_max: f64,
    max_iter: u32,
    init_iter: u32,
    tol: f64,
    max_step: f64,
    initialized: bool,
    /// `kin` and `foot_pose` hold the forward kinematics of `self.q` (the last one of the
    /// previous tick, which the next tick starts from; cleared whenever `q` changes).
    fk_current: bool,
    status: IkStatus,
    cog: Vector3<f64>,
    cog_vel: Vector3<f64>,
}

/// Copies a configuration of the same model without allocating.
fn copy_config(dst: &mut Configuration, src: &Configuration) {
    dst.base_position = src.base_position;
    dst.base_orientation = src.base_orientation;
    dst.joints.copy_from(&src.joints);
}

fn finite_task(t: &TaskSpace) -> bool {
    t.to_vector().iter().all(|x| x.is_finite())
}

impl InverseKinematics {
    /// Builds the IK for `model` (must have 24 joints and the named frames).
    pub fn new(model: Model, p: &IkParams) -> Result<Self, String> {
        if model.n_joints() != NJ {
            return Err(format!("inverse kinematics needs a model with {NJ} joints, found {}", model.n_joints()));
        }
        let nums = [
            ("base_weight", p.base_weight, true),
            ("null_gain_per_s", p.null_gain_per_s, false),
            ("comfort_weight", p.comfort_weight, false),
            ("limit_weight", p.limit_weight, false),
            ("sigma_min", p.sigma_min, true),
            ("max_damping", p.max_damping, false),
            ("tolerance", p.tolerance, false),
            ("max_step_rad", p.max_step_rad, true),
        ];
        for (n, v, strict) in nums {
            if !v.is_finite() || v < 0.0 || (strict && v == 0.0) {
                return Err(format!("{n} must be finite and {}, found {v}", if strict { "> 0" } else { ">= 0" }));
            }
        }
        fn e<T>(r: Result<T, crate::model::ModelError>) -> Result<T, String> {
            r.map_err(|e| e.to_string())
        }
        let feet = [e(model.frame_id(&p.foot_frames[0]))?, e(model.frame_id(&p.foot_frames[1]))?];
        let toe = [e(model.joint_id("r_toe"))?.index(), e(model.joint_id("l_toe"))?.index()];
        let pan_tilt = [e(model.joint_id("head_pan"))?.index(), e(model.joint_id("head_tilt"))?.index()];
        for n in p.comfort_pose_rad.keys().chain(p.joint_weights.keys()) {
            e(model.joint_id(n))?;
        }
        let mut winv = VV::from_element(1.0 / p.base_weight);
        let (mut comfort, mut lower, mut upper, mut gear) =
            (JointVector::zeros(), JointVector::zeros(), JointVector::zeros(), JointVector::zeros());
        for (k, j) in model.joints().iter().enumerate() {
            let (lo, hi) = (j.limits.lower, j.limits.upper);
            if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                return Err(format!("joint {} needs finite position limits, found [{lo}, {hi}]", j.name));
            }
            lower[k] = lo;
            upper[k] = hi;
            let margin = 0.1 * (hi - lo);
            let c = p.comfort_pose_rad.get(&j.name).copied().unwrap_or_else(|| default_comfort(&j.name));
            if !c.is_finite() {
                return Err(format!("comfort pose of {} must be finite, found {c}", j.name));
            }
            comfort[k] = c.clamp(lo + margin, hi - margin);
            gear[k] = gear_ratio(&j.name);
            let w = p.joint_weights.get(&j.name).copied().unwrap_or(1.0);
            if !(w.is_finite() && w > 0.0) {
                return Err(format!("joint weight of {} must be finite and > 0, found {w}", j.name));
            }
            winv[6 + k] = 1.0 / w;
        }
        let mut q = Configuration::zero(&model);
        q.joints.copy_from_slice(comfort.as_slice());
        let nv = model.nv();
        let foot_body = [model.frame(feet[0]).body, model.frame(feet[1]).body];
        // The leg joints (the non-zero columns of the foot rows, see `TaskRows`), and the core
        // joints ordered foot-0-only, shared, foot-1-only, the rest.
        let chain = |b: BodyId| -> Vec<usize> { (0..NJ).filter(|&k| model.joint_moves_body(JointId(k), b)).collect() };
        let legs = [chain(foot_body[0]), chain(foot_body[1])];
        let unit = [toe[0], toe[1], pan_tilt[0], pan_tilt[1]];
        let class = |k: usize| match (legs[0].contains(&k), legs[1].contains(&k)) {
            (true, false) => 0,
            (true, true) => 1,
            (false, true) => 2,
            (false, false) => 3,
        };
        let mut core_v: Vec<usize> = (0..NJ).filter(|k| !unit.contains(k)).collect();
        if core_v.len() != NC {
            return Err("the toe and pan/tilt joints must be four different joints".into());
        }
        core_v.sort_by_key(|&k| class(k));
        let mut core = [0; NC];
        core.copy_from_slice(&core_v);
        let n = [0, 1, 2].map(|c| core.iter().filter(|&&k| class(k) == c).count());
        let rows = Box::new(TaskRows::new(core, n, unit, &legs, &winv));
        Ok(InverseKinematics {
            kin: Kinematics::new(&model),
            feet,
            foot_pose: [Isometry3::identity(); 2],
            toe,
            pan_tilt,
            rows,
            good: q.clone(),
            q,
            dnu: DVector::zeros(nv),
            qdot: VV::zeros(),
            winv,
            comfort,
            lower,
            upper,
            gear,
            eig: VT::from_element(1.0 / (NT as f64).sqrt()),
            alpha: p.null_gain_per_s,
            k_c: p.comfort_weight,
            k_l: p.limit_weight,
            eps: p.sigma_min,
            lambda_max: p.max_damping,
            max_iter: p.max_iterations.max(1),
            init_iter: p.init_iterations.max(1),
            tol: p.tolerance,
            max_step: p.max_step_rad,
            initialized: false,
            fk_current: false,
            status: IkStatus::default(),
            cog: Vector3::zeros(),
            cog_vel: Vector3::zeros(),
            model,
        })
    }

    /// Loads the URDF at `path` and builds the IK.
    pub fn from_urdf(path: &std::path::Path, p: &IkParams) -> Result<Self, String> {
        let model = Model::from_urdf_file(path).map_err(|e| e.to_string())?;
        Self::new(model, p)
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The current joint-space target (base pose + joints).
    pub fn configuration(&self) -> &Configuration {
        &self.q
    }

    /// Starts from `q` at the next solve (no initial convergence phase).
    pub fn set_configuration(&mut self, q: &Configuration) -> Result<(), String> {
        q.check(&self.model).map_err(|e| e.to_string())?;
        copy_config(&mut self.q, q);
        copy_config(&mut self.good, q);
        self.initialized = true;
        self.fk_current = false;
        Ok(())
    }

    /// Back to the comfort pose; the next valid target is solved to convergence.
    pub fn reset(&mut self) {
        self.q.base_position = Vector3::zeros();
        self.q.base_orientation = nalgebra::UnitQuaternion::identity();
        self.q.joints.copy_from_slice(self.comfort.as_slice());
        copy_config(&mut self.good, &self.q);
        self.qdot.fill(0.0);
        self.initialized = false;
        self.fk_current = false;
        self.status = IkStatus::default();
    }

    pub fn set_null_gain(&mut self, alpha: f64) {
        self.alpha = alpha;
    }

    /// A target has been solved since construction or the last reset.
    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    pub fn status(&self) -> &IkStatus {
        &self.status
    }

    /// Joint lower and upper limits.
    pub fn limits(&self) -> (&JointVector, &JointVector) {
        (&self.lower, &self.upper)
    }

    /// Gear ratios (Table 3.1).
    pub fn gear_ratios(&self) -> &JointVector {
        &self.gear
    }

    /// `q_d` (joints).
    pub fn joints(&self, out: &mut JointVector) {
        out.copy_from_slice(self.q.joints.as_slice());
    }

    /// `q̇_d` (joints).
    pub fn joint_rates(&self, out: &mut JointVector) {
        out.copy_from(&self.qdot.fixed_rows::<NJ>(6));
    }

    /// Motor angles and rates `θ_d = i q_d`, `θ̇_d = i q̇_d`.
    pub fn motor(&self, theta: &mut JointVector, theta_dot: &mut JointVector) {
        for k in 0..NJ {
            theta[k] = self.gear[k] * self.q.joints[k];
            theta_dot[k] = self.gear[k] * self.qdot[6 + k];
        }
    }

    /// CoG of `q_d` and its velocity.
    pub fn cog(&self) -> (Vector3<f64>, Vector3<f64>) {
        (self.cog, self.cog_vel)
    }

    /// `H(q)` of the module doc for joint angles `q`.
    pub fn cost_h(&self, q: &DVector<f64>) -> f64 {
        let mut h = 0.0;
        for k in 0..NJ {
            let half = 0.5 * (self.upper[k] - self.lower[k]);
            let mid = 0.5 * (self.upper[k] + self.lower[k]);
            let c = (q[k] - self.comfort[k]) / half;
            let s = (q[k] - mid) / half;
            h += 0.5 * self.k_c * c * c + self.k_l * s.powi(8);
        }
        h
    }

    fn grad_h(&self, k: usize, qk: f64) -> f64 {
        let half = 0.5 * (self.upper[k] - self.lower[k]);
        let mid = 0.5 * (self.upper[k] + self.lower[k]);
        let s = (qk - mid) / half;
        self.k_c * (qk - self.comfort[k]) / (half * half) + 8.0 * self.k_l * s.powi(7) / half
    }

    /// Forward kinematics of `self.q` (bodies, CoG, and the two foot frames).
    fn forward_kinematics(&mut self) -> Result<(), &'static str> {
        const E: &str = "forward kinematics failed";
        self.kin.update_bodies(&self.model, &self.q).map_err(|_| E)?;
        for i in 0..2 {
            self.foot_pose[i] = self.kin.compute_frame_pose(&self.model, self.feet[i]).map_err(|_| E)?;
        }
        Ok(())
    }

    /// Task error `w − w(q)` (orientation parts as rotation vectors) for the forward
    /// kinematics in `self.kin`.
    fn task_error(&self, t: &TaskSpace, rd: &[Rotation3<f64>; 3], e: &mut VT) {
        let c = self.kin.com();
        let rb = *self.kin.body_rotation(BodyId::BASE);
        for (i, (pose, rdi)) in self.foot_pose.iter().zip(rd).enumerate() {
            let p = pose.translation.vector - c;
            e.fixed_rows_mut::<3>(3 * i).copy_from(&(t.foot_rel_cog_m[i] - p));
            let rrel = rb.transpose() * pose.rotation.to_rotation_matrix().into_inner();
            e.fixed_rows_mut::<3>(6 + 3 * i).copy_from(&log_err(rdi, &rrel));
        }
        e.fixed_rows_mut::<3>(12).copy_from(&(t.cog_m - c));
        e.fixed_rows_mut::<3>(15).copy_from(&log_err(&rd[2], &rb));
        e[18] = t.toe_rad[0] - self.q.joints[self.toe[0]];
        e[19] = t.toe_rad[1] - self.q.joints[self.toe[1]];
        e[20] = t.pan_tilt_rad[0] - self.q.joints[self.pan_tilt[0]];
        e[21] = t.pan_tilt_rad[1] - self.q.joints[self.pan_tilt[1]];
    }

    /// Task velocity vector matching the rows of `J` (orientation rates as angular velocities).
    fn task_rate(w: &TaskSpaceSample) -> VT {
        let mut v = VT::zeros();
        let (p, d) = (&w.pos, &w.vel);
        for i in 0..2 {
            v.fixed_rows_mut::<3>(3 * i).copy_from(&d.foot_rel_cog_m[i]);
            v.fixed_rows_mut::<3>(6 + 3 * i).copy_from(&spatial_rate(foot_rotation, &p.foot_orient_rad[i], &d.foot_orient_rad[i]));
        }
        v.fixed_rows_mut::<3>(12).copy_from(&d.cog_m);
        v.fixed_rows_mut::<3>(15).copy_from(&spatial_rate(|a| body_rotation(a.x, a.y, a.z), &p.body_orient_rad, &d.body_orient_rad));
        v[18] = d.toe_rad[0];
        v[19] = d.toe_rad[1];
        v[20] = d.pan_tilt_rad[0];
        v[21] = d.pan_tilt_rad[1];
        v
    }

    /// Fills `J` at `self.kin` in the storage of [`TaskRows`] (rows 18–21 are constant).
    #[allow(clippy::needless_range_loop)] // row/column indices mirror J
    fn jacobian(&mut self) {
        let m = &self.model;
        let kin = &self.kin;
        let rows = &mut *self.rows;
        let rb = *kin.body_rotation(BodyId::BASE);
        let pb = *kin.body_position(BodyId::BASE);
        let rbt = rb.transpose();
        rows.rb = rb;
        // CoG rows: J_G (core and eliminated columns; the base translation columns are R_T).
        let gcross = -skew(&(kin.com() - pb)) * rb;
        for (c, &k) in rows.core.iter().enumerate() {
            let col = kin.com_jacobian_column(m, k);
            for r in 0..3 {
                rows.ja[12 + r][c] = col[r];
            }
        }
        let gu = rows.unit.map(|k| kin.com_jacobian_column(m, k));
        for r in 0..3 {
            for e in 0..3 {
                rows.je[12 + r][e] = gcross[(r, e)];
            }
            for u in 0..4 {
                rows.je[12 + r][3 + u] = gu[u][r];
            }
        }
        for i in 0..2 {
            let p = self.foot_pose[i].translation.vector;
            // Feet: J_sole,lin (absolute, core columns of the leg) and, relative to the CoG,
            // J_sole,lin − J_G on the eliminated columns. Foot orientation relative to the
            // upper body: R_Tᵀ (J_foot,ang − J_T,ang); the base columns of J_foot,ang and
            // J_T,ang are both R_T, so only the leg's joint columns are non-zero.
            let fcross = -skew(&(p - pb)) * rb;
            for r in 0..3 {
                for e in 0..3 {
                    rows.je[3 * i + r][e] = fcross[(r, e)] - gcross[(r, e)];
                }
            }
            for u in 0..4 {
                let (ang, lin) = if rows.unit_in_chain[i][u] {
                    kin.point_jacobian_column(m, rows.unit[u], &p)
                } else {
                    (Vector3::zeros(), Vector3::zeros())
                };
                let ang = rbt * ang;
                for r in 0..3 {
                    rows.je[3 * i + r][3 + u] = lin[r] - gu[u][r];
                    rows.je[6 + 3 * i + r][3 + u] = ang[r];
                }
            }
            for &c in &rows.chain[i][..rows.chain_len[i]] {
                let (ang, lin) = kin.point_jacobian_column(m, rows.core[c], &p);
                let ang = rbt * ang;
                for r in 0..3 {
                    rows.ja[3 * i + r][c] = lin[r];
                    rows.ja[6 + 3 * i + r][c] = ang[r];
                }
            }
        }
        rows.weight();
    }

    /// The W-weighted (damped) pseudo-inverse factor: with `J W⁻¹` filled by
    /// [`Self::jacobian`], factors `J W⁻¹ Jᵀ + λ² E` into `self.rows.l` and returns the σ_min
    /// estimate and whether damping is on (`None`: not positive definite even damped).
    fn factor(&mut self) -> Option<(f64, bool)> {
        let rows = &mut *self.rows;
        rows.gram();
        let sigma = if rows.cholesky(0.0) {
            // Inverse iteration on `J W⁻¹ Jᵀ` (warm-started): its smallest eigenvalue is σ_min².
            let mut v = self.eig;
            let mut lam = 0.0;
            for _ in 0..3 {
                let x = rows.solve(&v);
                let n = x.norm();
                if !(n.is_finite() && n > 0.0) {
                    lam = 0.0;
                    break;
                }
                v = x / n;
                lam = 1.0 / n;
            }
            if v.iter().all(|x| x.is_finite()) {
                self.eig = v;
            }
            if lam.is_finite() { lam.max(0.0).sqrt() } else { 0.0 }
        } else {
            0.0
        };
        if sigma >= self.eps {
            // No damping: the factor of `J W⁻¹ Jᵀ` just computed is the one to use.
            return Some((sigma, false));
        }
        let l2 = (self.lambda_max * self.lambda_max * (1.0 - (sigma / self.eps).powi(2))).max(1e-12);
        rows.cholesky(l2).then_some((sigma, true))
    }

    fn apply(&mut self, dnu: &VV) -> bool {
        self.fk_current = false;
        let m = dnu.amax();
        let s = if m > self.max_step { self.max_step / m } else { 1.0 };
        self.dnu.copy_from_slice(dnu.as_slice());
        self.dnu *= s;
        if self.q.integrate(&self.dnu, 1.0).is_err() {
            return false;
        }
        let mut limited = false;
        for k in 0..NJ {
            let v = self.q.joints[k];
            let c = v.clamp(self.lower[k], self.upper[k]);
            if c != v {
                limited = true;
                self.q.joints[k] = c;
            }
        }
        self.status.limited |= limited;
        true
    }

    fn hold(&mut self) {
        self.fk_current = false;
        copy_config(&mut self.q, &self.good);
        self.qdot.fill(0.0);
        self.cog_vel = Vector3::zeros();
        self.status.fault = true;
    }

    /// One tick of length `dt_s` towards the target `w` (module doc). Never leaves a
    /// non-finite `q_d`: on failure the last good one is held and `status().fault` is set.
    pub fn solve(&mut self, w: &TaskSpaceSample, dt_s: f64) -> &IkStatus {
        self.status = IkStatus { sigma_min: self.status.sigma_min, ..IkStatus::default() };
        if !(finite_task(&w.pos) && finite_task(&w.vel) && dt_s.is_finite() && dt_s > 0.0) {
            self.hold();
            return &self.status;
        }
        let r = self.solve_inner(w, dt_s);
        if let Err(e) = r {
            self.hold();
            self.status.reason = Some(e);
            return &self.status;
        }
        if !self.q.joints.iter().chain(self.qdot.iter()).all(|x| x.is_finite()) || !self.q.base_position.iter().all(|x| x.is_finite()) {
            self.hold();
            return &self.status;
        }
        copy_config(&mut self.good, &self.q);
        &self.status
    }

    fn solve_inner(&mut self, w: &TaskSpaceSample, dt_s: f64) -> Result<(), &'static str> {
        let t = &w.pos;
        let rd = [
            foot_rotation(&t.foot_orient_rad[0]),
            foot_rotation(&t.foot_orient_rad[1]),
            body_rotation(t.body_orient_rad.x, t.body_orient_rad.y, t.body_orient_rad.z),
        ];
        let first = !self.initialized;
        if first {
            // Place the base so that the CoG of the comfort pose is at the target.
            self.kin.update_bodies(&self.model, &self.q).map_err(|_| "forward kinematics failed")?;
            self.q.base_position += t.cog_m - self.kin.com();
            self.q.base_orientation = nalgebra::UnitQuaternion::from_rotation_matrix(&rd[2]);
            self.fk_current = false;
        }
        let iters = if first { self.init_iter } else { self.max_iter };
        let mut e = VT::zeros();
        let mut it = 0;
        loop {
            // The first forward kinematics of a tick is the last one of the previous tick
            // when `q` has not changed since (the same function of the same `q`: bitwise).
            if !self.fk_current {
                self.forward_kinematics()?;
                self.fk_current = true;
            }
            self.task_error(t, &rd, &mut e);
            let en = e.norm();
            if !en.is_finite() {
                return Err("task error not finite");
            }
            self.status.task_error = en;
            if it >= iters || (it >= 1 && en <= self.tol) {
                break;
            }
            self.jacobian();
            let (sigma, damped) = self.factor().ok_or("singular task Jacobian")?;
            self.status.sigma_min = sigma;
            self.status.damped |= damped;
            let rows = &*self.rows;
            let dnu = if it == 0 {
                // The three right-hand sides of this factorisation share one sweep
                // (`solve_many`, bitwise the same as three solves): the task step J# e, the
                // null-space term of (3.5) −α t_c W⁻¹ ∂H/∂qᵀ projected by (E − J# J), and
                // q̇_d = J# ẇ_mod + z / t_c.
                let wd = Self::task_rate(w);
                let (mut dnu, z, qdot) = if self.alpha > 0.0 && !first {
                    let mut z = VV::zeros();
                    for k in 0..NJ {
                        z[6 + k] = -self.alpha * dt_s * self.winv[6 + k] * self.grad_h(k, self.q.joints[k]);
                    }
                    let jz: VT = rows.j_mul(&z);
                    let [ye, yz, yw] = rows.solve_many([&e, &jz, &wd]);
                    let [de, dz, dw] = rows.jw_t_many([&ye, &yz, &yw]);
                    z -= dz;
                    (de, z, dw)
                } else {
                    let [ye, yw] = rows.solve_many([&e, &wd]);
                    let [de, dw] = rows.jw_t_many([&ye, &yw]);
                    (de, VV::zeros(), dw)
                };
                dnu += z;
                self.qdot = qdot + z / dt_s;
                self.cog_vel = rows.cog_rows(&self.qdot);
                dnu
            } else {
                rows.jw_t(&rows.solve(&e))
            };
            if !self.apply(&dnu) {
                return Err("integration failed");
            }
            it += 1;
        }
        self.status.iterations = it;
        self.cog = self.kin.com();
        self.initialized = true;
        Ok(())
    }
}

/// Block adapter of [`InverseKinematics`] (ports in the module doc).
pub struct InverseKinematicsBlock {
    alg: InverseKinematics,
    dt_s: f64,
    w_mod: In<TaskSpaceSample>,
    q_d: Out<JointVector>,
    q_dot_d: Out<JointVector>,
    theta_d: Out<JointVector>,
    theta_dot_d: Out<JointVector>,
    cog: Out<Vector3<f64>>,
    cog_vel: Out<Vector3<f64>>,
    task_error: Out<f64>,
    damped: Out<bool>,
    fault: Out<bool>,
    buf: [JointVector; 4],
}

impl BlockKind for InverseKinematicsBlock {
    const KIND: &'static str = "InverseKinematics";
    const SOURCE: &'static str = include_str!("ik.rs");
    type Params = IkParams;

    fn build(p: IkParams, b: &mut Build<'_>) -> Result<Self, String> {
        let dt_s = b.require_period()?;
        let path = b.path(&p.urdf);
        let alg = InverseKinematics::from_urdf(&path, &p)?;
        Ok(InverseKinematicsBlock {
            alg,
            dt_s,
            w_mod: b.input("w_mod", "modified task-space target w_mod, ẇ_mod"),
            q_d: b.output("q_d", "joint angle targets (URDF joint order), rad"),
            q_dot_d: b.output("q_dot_d", "joint rate targets (3.5), rad/s"),
            theta_d: b.output("theta_d", "motor angle targets (gear ratios of Table 3.1), rad"),
            theta_dot_d: b.output("theta_dot_d", "motor rate targets, rad/s"),
            cog: b.output("cog_m", "CoG of q_d, m"),
            cog_vel: b.output("cog_velocity_m_per_s", "CoG velocity of q_d, m/s"),
            task_error: b.output("task_error", "‖w_mod − w(q_d)‖ after the solve"),
            damped: b.output("damped", "damped least squares active (near a singularity)"),
            fault: b.output("fault", "non-finite input or result: last good q_d held"),
            buf: [JointVector::zeros(); 4],
        })
    }
}

impl Block for InverseKinematicsBlock {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let w = *cx.get(&self.w_mod);
        let status = if w.valid { *self.alg.solve(&w, self.dt_s) } else { IkStatus { task_error: f64::NAN, ..IkStatus::default() } };
        let [q, qd, th, thd] = &mut self.buf;
        self.alg.joints(q);
        if w.valid {
            self.alg.joint_rates(qd);
        } else {
            qd.fill(0.0);
        }
        self.alg.motor(th, thd);
        if !w.valid {
            thd.fill(0.0);
        }
        let (c, cv) = if self.alg.is_initialized() { self.alg.cog() } else { (w.pos.cog_m, Vector3::zeros()) };
        cx.set(&self.q_d, *q);
        cx.set(&self.q_dot_d, *qd);
        cx.set(&self.theta_d, *th);
        cx.set(&self.theta_dot_d, *thd);
        cx.set(&self.cog, c);
        cx.set(&self.cog_vel, if w.valid { cv } else { Vector3::zeros() });
        cx.set(&self.task_error, if status.task_error.is_finite() { status.task_error } else { 0.0 });
        cx.set(&self.damped, status.damped);
        cx.set(&self.fault, status.fault);
        Ok(())
    }

    fn reset(&mut self) {
        self.alg.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::test_util::{Rng, lola, random_configuration};

    /// `solve_many` and `jw_t_many` (the batched paths of a tick) are bitwise the single
    /// `solve` / `jw_t` they replace, on real factorisations of `J W⁻¹ Jᵀ` (plain and damped).
    #[test]
    fn batched_solves_are_bitwise_the_single_ones() {
        let mut weights = BTreeMap::new();
        weights.insert("pelvis_rot".to_string(), 4.0);
        weights.insert("l_knee".to_string(), 0.3);
        let p = IkParams { joint_weights: weights, base_weight: 2.0, ..IkParams::default() };
        let mut ik = InverseKinematics::new(lola(), &p).expect("ik");
        let mut rng = Rng::new(71);
        let mut checked = 0;
        for case in 0..12 {
            let q = random_configuration(ik.model(), &mut rng);
            copy_config(&mut ik.q, &q);
            ik.forward_kinematics().expect("fk");
            ik.jacobian();
            ik.rows.gram();
            if !ik.rows.cholesky(if case % 2 == 0 { 0.0 } else { 1e-3 }) {
                continue;
            }
            let b: [VT; 3] = std::array::from_fn(|_| VT::from_fn(|_, _| rng.uniform(-1.0, 1.0)));
            let rows = &*ik.rows;
            let many = rows.solve_many([&b[0], &b[1], &b[2]]);
            let two = rows.solve_many([&b[2], &b[0]]);
            for k in 0..3 {
                assert_eq!(many[k], rows.solve(&b[k]), "case {case}, column {k}");
            }
            assert_eq!(two, [many[2], many[0]]);
            let t = rows.jw_t_many([&many[0], &many[1], &many[2]]);
            for k in 0..3 {
                assert_eq!(t[k], rows.jw_t(&many[k]), "case {case}, column {k}");
            }
            checked += 1;
        }
        assert!(checked >= 10, "only {checked} positive definite cases");
    }

    /// The task of the current forward kinematics of `ik` (its own `q`).
    fn own_task(ik: &mut InverseKinematics) -> TaskSpaceSample {
        ik.forward_kinematics().expect("fk");
        let c = ik.kin.com();
        let rb = *ik.kin.body_rotation(BodyId::BASE);
        let mut w = TaskSpaceSample { valid: true, ..Default::default() };
        for i in 0..2 {
            w.pos.foot_rel_cog_m[i] = ik.foot_pose[i].translation.vector - c;
            let rel = rb.transpose() * ik.foot_pose[i].rotation.to_rotation_matrix().into_inner();
            let (r, p, y) = Rotation3::from_matrix_unchecked(rel).euler_angles();
            w.pos.foot_orient_rad[i] = Vector3::new(r, p, y);
        }
        w.pos.cog_m = c;
        w.pos.body_orient_rad = body_angles(&rb);
        w.pos.toe_rad = [ik.q.joints[ik.toe[0]], ik.q.joints[ik.toe[1]]];
        w.pos.pan_tilt_rad = [ik.q.joints[ik.pan_tilt[0]], ik.q.joints[ik.pan_tilt[1]]];
        w
    }

    /// Starting a tick from the previous tick's last forward kinematics (`fk_current`) gives
    /// bitwise the results of recomputing it, through a fault (held `q_d`) and a reset.
    #[test]
    fn reused_forward_kinematics_is_bitwise_a_fresh_one() {
        for iterations in [1, 2] {
            let p = IkParams { max_iterations: iterations, ..IkParams::default() };
            let mut reuse = InverseKinematics::new(lola(), &p).expect("ik");
            let mut fresh = reuse.clone();
            let w0 = own_task(&mut reuse);
            let mut reused = 0;
            for k in 0..600 {
                let t = k as f64 * 1e-3;
                let om = std::f64::consts::TAU * 1.5;
                let mut w = w0;
                w.time_s = t;
                let d = Vector3::new(0.01 * (om * t).sin(), 0.03 * (om * t).sin(), 0.01 * (2.0 * om * t).cos());
                let dv = Vector3::new(0.01 * om * (om * t).cos(), 0.03 * om * (om * t).cos(), -0.02 * om * (2.0 * om * t).sin());
                w.pos.cog_m += d;
                w.vel.cog_m += dv;
                for i in 0..2 {
                    w.pos.foot_rel_cog_m[i] -= d;
                    w.vel.foot_rel_cog_m[i] -= dv;
                }
                w.pos.body_orient_rad.z = 0.1 * (om * t).sin();
                w.vel.body_orient_rad.z = 0.1 * om * (om * t).cos();
                if k == 200 {
                    w.pos.cog_m.x = f64::NAN;
                }
                if k == 400 {
                    reuse.reset();
                    fresh.reset();
                }
                reused += usize::from(reuse.fk_current);
                fresh.fk_current = false;
                let (a, b) = (*reuse.solve(&w, 1e-3), *fresh.solve(&w, 1e-3));
                assert_eq!(a, b, "{iterations} iterations, tick {k}");
                assert_eq!(reuse.q, fresh.q, "{iterations} iterations, tick {k}");
                assert_eq!((reuse.qdot, reuse.cog, reuse.cog_vel), (fresh.qdot, fresh.cog, fresh.cog_vel), "tick {k}");
                assert_eq!(a.fault, k == 200, "tick {k}");
            }
            assert!(reused > 500, "{iterations} iterations: the forward kinematics was reused {reused} times");
        }
    }
}
