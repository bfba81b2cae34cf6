//! Compliant unilateral point contacts against the terrain ([`crate::sim::terrain`]) with
//! anchored stick–slip Coulomb friction, integrated implicitly.
//!
//! Per point (world coordinates) the terrain gives the penetration `δ > 0` measured along the
//! local unit normal `n` and the tangent plane `P_t = I − n nᵀ`; `v_p` is the point velocity,
//! `v_n = nᵀ v_p`, `v_t = P_t v_p`.
//!
//! # Normal law
//!
//! Spring–damper `F_n = k_c δ − d_c v_n` along `n`, the contact law of the thesis's prediction
//! model ("linear spring/damper pairs with stiffness k_c and damping d_c ... identified from the
//! real robot's rubber sole", section 4.3.1), with the reference value `k_c = 1.5·10⁵ N/m` of
//! section 4.3.6 (Figure 4.17). The thesis does not state `d_c`; we use `d_c = 10³ N s/m` per
//! point (the value of the physics probe in NOTES-crates.md; about 2.4 × critical for the
//! ≈ 0.29 kg share of a 1.7 kg foot per point, `2 sqrt(k_c m) ≈ 420`).
//!
//! # Tangential law: anchored stiction, Coulomb sliding
//!
//! A viscous regularisation `F_t = −μ F_n v_t / max(|v_t|, v_ε)` lets a loaded point creep at
//! `v ≈ v_ε F_t / (μ F_n)` under any tangential load (a standing robot drifted 0.53 mm in 10 s).
//! Instead, each active point keeps a tangential *anchor* `a` (world), set where the point
//! first touches and reset when it leaves contact. With the tangential deflection
//! `e = P_t (p − a)`:
//!
//! - **stick**: `F_t = −k_t e − d_t v_t`, a stiff tangential spring–damper to the anchor
//!   (the shear compliance of the rubber sole). Steady state has `v_t = 0` exactly: no creep.
//! - **slip**: if the stick force exceeds the friction cone, `|F_t| > μ F_n`, the point slides
//!   with Coulomb friction `F_t = −μ F_n v_t/|v_t|` (for `|v_t| ≤ v_ε`, where the direction of
//!   slip is not yet defined, `F_t = μ F_n F_t,stick/|F_t,stick|`, i.e. the cone boundary in the
//!   direction the spring pulls), and the anchor is dragged along so that the spring sits on
//!   the cone boundary, `a = p + (μ F_n / k_t) F̂_t` (`|k_t (p − a)| = μ F_n`). When the slip
//!   stops the point sticks again at that anchor without a jump in force.
//!
//! `k_t = k_c = 1.5·10⁵ N/m` and `d_t = d_c = 10³ N s/m` by default: the sole rubber's shear
//! stiffness is of the same order as its compression stiffness (we have no separate
//! identification); a static shear load of the standing robot (a few N per point) then
//! deflects the anchor spring by a few µm, and the tangential mode of a foot point has the same
//! (already implicit-stable) frequency and damping ratio as the normal one.
//!
//! # Implicit form (derivation)
//!
//! Same reasoning as the servo (see [`crate::sim::servo`]): with `v⁺ = v + h a_p`,
//! `p⁺ = p + h v⁺ = p + h v + h² a_p`, evaluating the spring–dampers at the end of the step:
//!
//! - normal: `F_n = k δ⁺ − d v_n⁺ = F_n0 − (h d + h² k) nᵀ a_p`, `F_n0 = k δ − (k h + d) v_n`;
//! - stick: `F_t = −k_t (e + h v_t + h² P_t a_p) − d_t (v_t + h P_t a_p)
//!   = F_t0 − (h d_t + h² k_t) P_t a_p`, `F_t0 = −k_t (e + h v_t) − d_t v_t`;
//! - slip with `|v_t| > v_ε`: Coulomb linearised about the current slip velocity with the
//!   normal force `F_n0` held fixed, `F_t(v_t + h a_t) ≈ F_t(v_t) + h (∂F_t/∂v_t) a_t` with
//!   `∂F_t/∂v_t = −(μ F_n0/|v_t|)(P_t − t tᵀ)`, `t = v_t/|v_t|` (constant magnitude along the
//!   slip, it only turns across it); for `|v_t| ≤ v_ε` the slip force is explicit.
//!
//! So each active point is `F = F0 − Λ a_p` with `F0 = F_t0 + F_n0 n` and
//! `Λ = (h d + h² k) n nᵀ + Λ_t` (symmetric positive semi-definite), handed to
//! [`crate::sim::Aba::add_point_implicit`]. Stick or slip is decided on the explicit part:
//! stick when `|F_t0| ≤ μ F_n0`. The applied friction can exceed `μ F_n` by the implicit
//! part for one step (it is not projected on the cone). A point is active when `δ > 0` and
//! `F_n0 > 0`; if the solved normal force `nᵀ F` comes out negative the point is released
//! (anchor reset) and the step re-solved (unilateral).

use crate::model::FrameId;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Thesis contact stiffness per point `k_c` \[N/m\] (section 4.3.6).
pub const THESIS_CONTACT_STIFFNESS_N_PER_M: f64 = 1.5e5;

/// Contact law parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactParams {
    /// Normal stiffness per point `k_c` \[N/m\].
    pub stiffness_n_per_m: f64,
    /// Normal damping per point `d_c` \[N s/m\].
    pub damping_ns_per_m: f64,
    /// Coulomb friction coefficient μ.
    pub friction: f64,
    /// Slip velocity `v_ε` \[m/s\] below which the slip direction is taken from the anchor
    /// spring instead of the (undefined) velocity direction.
    pub slip_velocity_m_per_s: f64,
    /// Tangential (stiction anchor) stiffness per point `k_t` \[N/m\].
    pub tangential_stiffness_n_per_m: f64,
    /// Tangential (stiction anchor) damping per point `d_t` \[N s/m\].
    pub tangential_damping_ns_per_m: f64,
}

impl Default for ContactParams {
    fn default() -> Self {
        Self {
            stiffness_n_per_m: THESIS_CONTACT_STIFFNESS_N_PER_M,
            damping_ns_per_m: 1.0e3,
            friction: 0.8,
            slip_velocity_m_per_s: 1.0e-3,
            tangential_stiffness_n_per_m: THESIS_CONTACT_STIFFNESS_N_PER_M,
            tangential_damping_ns_per_m: 1.0e3,
        }
    }
}

/// What a contact point stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ContactKind {
    /// A sole corner: the feet's load path (FTS, contact switches).
    Sole,
    /// Any other body point (knee, hand, trunk, head, ...): only touches when falling.
    Body,
}

/// Where a contact point sits: the origin of URDF frame `frame` plus `offset_m` in that
/// frame's coordinates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// URDF frame (link) name.
    pub frame: String,
    /// Offset in the frame \[m\].
    #[serde(default)]
    pub offset_m: [f64; 3],
    /// Sole or body point.
    pub kind: ContactKind,
}

impl ContactSpec {
    /// A sole point at a frame origin.
    pub fn sole(frame: &str) -> Self {
        Self { frame: frame.to_string(), offset_m: [0.0; 3], kind: ContactKind::Sole }
    }

    /// A body point at `offset_m` in `frame`.
    pub fn body(frame: &str, offset_m: [f64; 3]) -> Self {
        Self { frame: frame.to_string(), offset_m, kind: ContactKind::Body }
    }
}

/// One contact point fixed on a body, and its state of the last step.
#[derive(Clone, Debug, PartialEq)]
pub struct ContactPoint {
    /// The URDF frame it comes from.
    pub frame: FrameId,
    /// Frame name.
    pub name: String,
    /// Sole or body point.
    pub kind: ContactKind,
    /// Body index.
    pub body: usize,
    /// Position in body coordinates.
    pub r_body: Vector3<f64>,
    /// Whether it carried load in the last step.
    pub active: bool,
    /// Whether it was sliding (friction on the cone) in the last step.
    pub sliding: bool,
    /// Applied world force of the last step \[N\].
    pub force: Vector3<f64>,
    /// World position at the start of the last step.
    pub position: Vector3<f64>,
    /// Penetration along the terrain normal at the start of the last step \[m\] (negative:
    /// clearance).
    pub depth: f64,
    /// Terrain unit normal at the point in the last step.
    pub normal: Vector3<f64>,
    /// Stiction anchor (world), valid while `anchored`.
    pub anchor: Vector3<f64>,
    /// Whether the anchor is set (the point is in contact).
    pub anchored: bool,
    pub(crate) f0: Vector3<f64>,
    pub(crate) lambda: Matrix3<f64>,
}

impl ContactPoint {
    pub(crate) fn new(frame: FrameId, name: &str, kind: ContactKind, body: usize, r_body: Vector3<f64>) -> Self {
        Self {
            frame,
            name: name.to_string(),
            kind,
            body,
            r_body,
            active: false,
            sliding: false,
            force: Vector3::zeros(),
            position: Vector3::zeros(),
            depth: f64::NEG_INFINITY,
            normal: Vector3::z(),
            anchor: Vector3::zeros(),
            anchored: false,
            f0: Vector3::zeros(),
            lambda: Matrix3::zeros(),
        }
    }

    /// Marks the point as out of contact (anchor reset).
    pub(crate) fn release(&mut self) {
        self.active = false;
        self.sliding = false;
        self.anchored = false;
        self.f0 = Vector3::zeros();
        self.lambda = Matrix3::zeros();
    }

    /// Evaluates the explicit part `F0` and the implicit matrix `Λ` for position `p` and
    /// velocity `v` (world), step `h`, penetration `depth` along the terrain unit normal `n`;
    /// sets `active`, handles the anchor (module doc).
    pub(crate) fn evaluate(&mut self, params: &ContactParams, p: &Vector3<f64>, v: &Vector3<f64>, h: f64, depth: f64, n: &Vector3<f64>) {
        self.position = *p;
        self.depth = depth;
        self.normal = *n;
        let (k, d) = (params.stiffness_n_per_m, params.damping_ns_per_m);
        let v_n = n.dot(v);
        let fn0 = k * depth - (k * h + d) * v_n;
        if depth <= 0.0 || fn0 <= 0.0 {
            self.release();
            return;
        }
        if !self.anchored {
            self.anchor = *p;
            self.anchored = true;
        }
        let nnt = n * n.transpose();
        let pt = Matrix3::identity() - nnt;
        let vt = v - n * v_n;
        let e = pt * (p - self.anchor);
        let (kt, dt) = (params.tangential_stiffness_n_per_m, params.tangential_damping_ns_per_m);
        let ft_stick = -kt * (e + h * vt) - dt * vt;
        let cap = params.friction * fn0;
        self.active = true;
        self.lambda = nnt * (h * d + h * h * k);
        let stick_norm = ft_stick.norm();
        if stick_norm <= cap {
            self.sliding = false;
            self.f0 = ft_stick + n * fn0;
            self.lambda += pt * (h * dt + h * h * kt);
            return;
        }
        self.sliding = true;
        let speed = vt.norm();
        let ft = if speed > params.slip_velocity_m_per_s {
            let t = vt / speed;
            let c = h * cap / speed;
            self.lambda += (pt - t * t.transpose()) * c;
            -t * cap
        } else {
            ft_stick * (cap / stick_norm)
        };
        // Drag the anchor onto the cone boundary: |k_t (p − a)| = μ F_n, spring along F_t.
        let ft_norm = ft.norm();
        if ft_norm > 0.0 && kt > 0.0 {
            self.anchor = p + ft * (cap / (kt * ft_norm));
        } else {
            self.anchor = *p;
        }
        self.f0 = ft + n * fn0;
    }
}
