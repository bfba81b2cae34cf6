//! Compliant unilateral point contacts against the flat floor `z = 0` with regularised Coulomb
//! friction, integrated implicitly.
//!
//! Per point (world coordinates), penetration `δ = −z_p > 0`, point velocity `v_p`:
//!
//! - normal: spring–damper `F_n = k_c δ − d_c v_z`, the contact law of the thesis's
//!   prediction model ("linear spring/damper pairs with stiffness k_c and damping d_c ...
//!   identified from the real robot's rubber sole", section 4.3.1), with the reference value
//!   `k_c = 1.5·10⁵ N/m` of section 4.3.6 (Figure 4.17). The thesis does not state `d_c`; we
//!   use `d_c = 10³ N s/m` per point (the value of the physics probe in NOTES-crates.md; about
//!   2.4 × critical for the ≈ 0.29 kg share of a 1.7 kg foot per point, `2 sqrt(k_c m) ≈ 420`);
//! - tangential: regularised Coulomb `F_t = −μ F_n v_t / max(|v_t|, v_ε)`, `μ = 0.8`,
//!   `v_ε = 1 mm/s` (viscous below `v_ε`, Coulomb above).
//!
//! Implicit integration (same reasoning as the servo, see [`crate::sim::servo`]): with
//! `v⁺ = v + h a_p`, `δ⁺ = δ − h v_z⁺`, the normal law at the end of the step is
//! `F_n = k δ − (k h + d) v_z − (h d + h² k) a_z`. Friction is linearised about the current
//! tangential velocity with the normal force `F_n0 = k δ − (k h + d) v_z` held fixed,
//! `F_t(v_t + h a_t) ≈ F_t(v_t) + h (∂F_t/∂v_t) a_t`: in the viscous zone (`|v_t| ≤ v_ε`)
//! `∂F_t/∂v_t = −b I₂` with `b = μ F_n0 / v_ε`; when sliding, with `t = v_t/|v_t|`,
//! `∂F_t/∂v_t = −(μ F_n0/|v_t|)(I₂ − t tᵀ)` (the Coulomb force has constant magnitude along
//! the slip and only turns across it). So each active point is `F = F0 − Λ a_p` with
//! `F0 = [F_t(v_t); F_n0]` and `Λ = blockdiag(−h ∂F_t/∂v_t, h d + h² k)` (symmetric positive
//! semi-definite), handed to [`crate::sim::Aba::add_point_implicit`]. The applied friction can
//! exceed `μ F_n` by the implicit part for one step (it is not projected on the cone). A point is active when `δ > 0` and
//! `F_n0 = k δ − (k h + d) v_z > 0`; if the solved `F_n` comes out negative the point is
//! released and the step re-solved (unilateral).

use crate::model::FrameId;
use nalgebra::{Matrix3, Vector3};

/// Thesis contact stiffness per point `k_c` \[N/m\] (section 4.3.6).
pub const THESIS_CONTACT_STIFFNESS_N_PER_M: f64 = 1.5e5;

/// Contact law parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactParams {
    /// Normal stiffness per point \[N/m\].
    pub stiffness_n_per_m: f64,
    /// Normal damping per point \[N s/m\].
    pub damping_ns_per_m: f64,
    /// Coulomb friction coefficient μ.
    pub friction: f64,
    /// Regularisation velocity `v_ε` \[m/s\].
    pub slip_velocity_m_per_s: f64,
}

impl Default for ContactParams {
    fn default() -> Self {
        Self { stiffness_n_per_m: THESIS_CONTACT_STIFFNESS_N_PER_M, damping_ns_per_m: 1.0e3, friction: 0.8, slip_velocity_m_per_s: 1.0e-3 }
    }
}

/// One contact point fixed on a body, and its state of the last step.
#[derive(Clone, Debug, PartialEq)]
pub struct ContactPoint {
    /// The URDF frame it comes from.
    pub frame: FrameId,
    /// Frame name.
    pub name: String,
    /// Body index.
    pub body: usize,
    /// Position in body coordinates.
    pub r_body: Vector3<f64>,
    /// Whether it carried load in the last step.
    pub active: bool,
    /// Applied world force of the last step \[N\].
    pub force: Vector3<f64>,
    /// World position at the start of the last step.
    pub position: Vector3<f64>,
    pub(crate) f0: Vector3<f64>,
    pub(crate) lambda: Matrix3<f64>,
}

impl ContactPoint {
    pub(crate) fn new(frame: FrameId, name: &str, body: usize, r_body: Vector3<f64>) -> Self {
        Self {
            frame,
            name: name.to_string(),
            body,
            r_body,
            active: false,
            force: Vector3::zeros(),
            position: Vector3::zeros(),
            f0: Vector3::zeros(),
            lambda: Matrix3::zeros(),
        }
    }

    /// Evaluates the explicit part `F0` and the implicit matrix `Λ` for position `p` and
    /// velocity `v` (world) and step `h`; sets `active`.
    pub(crate) fn evaluate(&mut self, params: &ContactParams, p: &Vector3<f64>, v: &Vector3<f64>, h: f64) {
        self.position = *p;
        let delta = -p.z;
        let (k, d) = (params.stiffness_n_per_m, params.damping_ns_per_m);
        let fn0 = k * delta - (k * h + d) * v.z;
        if delta <= 0.0 || fn0 <= 0.0 {
            self.active = false;
            self.f0 = Vector3::zeros();
            self.lambda = Matrix3::zeros();
            return;
        }
        let vt = Vector3::new(v.x, v.y, 0.0);
        let speed = vt.norm();
        let mu_fn = params.friction * fn0;
        self.active = true;
        self.lambda = Matrix3::zeros();
        self.lambda[(2, 2)] = h * d + h * h * k;
        if speed <= params.slip_velocity_m_per_s {
            let b = mu_fn / params.slip_velocity_m_per_s;
            self.f0 = Vector3::new(-b * vt.x, -b * vt.y, fn0);
            self.lambda[(0, 0)] = h * b;
            self.lambda[(1, 1)] = h * b;
        } else {
            let t = vt / speed;
            self.f0 = Vector3::new(-mu_fn * t.x, -mu_fn * t.y, fn0);
            let c = h * mu_fn / speed;
            self.lambda[(0, 0)] = c * (1.0 - t.x * t.x);
            self.lambda[(1, 1)] = c * (1.0 - t.y * t.y);
            self.lambda[(0, 1)] = -c * t.x * t.y;
            self.lambda[(1, 0)] = -c * t.x * t.y;
        }
    }
}
