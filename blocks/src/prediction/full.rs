//! The full controlled model, eqs. (4.10)–(4.19): feet of length `l` with toe and heel
//! contacts, foot angles `α` driven by the stabilisation and force control.
//!
//! State `z = [z, φ, ż, φ̇, α1, α2]` (4.19). Contacts (Table 4.1): `i = 1/2` right toe/heel,
//! `3/4` left toe/heel, deformation (4.10) `Δz_i = z − x_fk s_φ + z_fk c_φ + e_i
//! sin(α_k + φ) − z_0` with `e_i = σ_i (l/2) − c`, `σ = −1` at the toe and `+1` at the heel, and
//! `c` the sole's centre ahead of the foot's reference point ([`ModelParams::sole_centre_m`];
//! the thesis's foot is centred, `c = 0`), rate (4.11); closed when
//! `Δz_i < 0` and `F_zi = −k_c Δz_i − d_c Δż_i > 0`, else open. Generalised forces (4.13),
//! (4.14): `Σ (∂Δz_i/∂q)ᵀ F_zi`, `∂Δz_i/∂φ = −x_fk c_φ − z_fk s_φ + e_i cos(α_k + φ)`.
//!
//! Control (4.16)–(4.18): `T_d = sat_[T_min, T_max](T_id + K_p Δφ + K_d Δφ̇)`; foot `k`'s
//! contact moment about its reference point `T_k = cos(α_k + φ) Σ e_i F_zi` (`= −(l/2) cos(α_k +
//! φ) (F_toe − F_heel)` for the centred foot; moment about the plane's rotation axis, the sense
//! of `T_id`) tracks `ρ_k T_d` by
//! `α̇_k = (∂T_k/∂α_k)⁻¹ K_λ (ρ_k T_d − T_k)` while the foot has a closed contact (`α_λ = 1`),
//! and `α̇_k = K_x (α_d − α_k)` otherwise (`α_x = 1`, swing foot).
//!
//! Resolved ambiguities:
//! - The "model for the interaction between foot and ground" is the flat foot on two springs:
//!   `∂T_k/∂α_k = −k_c (e_toe² + e_heel²) cos²(α_k + φ)` (`−k_c (l²/2) cos²` for the centred
//!   foot; cos² bounded below by 1/4).
//! - (4.11) contains `α̇`, which the control law computes from the contact moment: the moment
//!   the controller "measures" is taken without the `α̇` part of the damping force (no
//!   algebraic loop); the forces acting on the body include it.
//! - `α_λ`/`α_x` follow the model's current contact state ("according to their current
//!   state").

use super::eom::{Eom, MassSums, mechanical_energy};
use super::input::{PlanarSample, PredictionInput};
use super::integrate::{InputGrid, OdeSystem};
use super::params::ModelParams;
use nalgebra::Vector6;

/// The full model (4.19) with its parameters.
#[derive(Clone, Debug)]
pub struct FullModel {
    pub(super) p: ModelParams,
    pub(super) mb: f64,
}

/// `(σ_i, foot k)` of contact `i − 1` (Table 4.1): right toe, right heel, left toe, left heel.
pub const CONTACTS: [(f64, usize); 4] = [(-1.0, 0), (1.0, 0), (-1.0, 1), (1.0, 1)];

impl FullModel {
    /// Validates `p`.
    pub fn new(p: ModelParams) -> Result<Self, String> {
        p.validate()?;
        Ok(FullModel { mb: p.body_mass_kg(), p })
    }

    pub fn params(&self) -> &ModelParams {
        &self.p
    }

    /// `Δz_i` of (4.10) without the `z` term, m.
    pub fn contact_offset(&self, s: &PlanarSample, i: usize, phi: f64, alpha: [f64; 2]) -> f64 {
        let (sigma, k) = CONTACTS[i];
        let (sn, c) = phi.sin_cos();
        -s.feet[k].x * sn + s.feet[k].z * c + (sigma * 0.5 * self.p.foot_length_m - self.p.sole_centre_m) * (alpha[k] + phi).sin()
            - self.p.ground_height_m
    }

    /// `T_d` of (4.16), saturated to `[T_min, T_max]` by [`ModelParams::saturation`], N·m.
    #[inline]
    pub fn desired_torque(&self, s: &PlanarSample, phi: f64, phid: f64) -> f64 {
        let t = s.t_id_nm + self.p.kp_nm_per_rad * (s.phi_d_rad - phi) - self.p.kd_nms_per_rad * phid;
        self.p.saturation.apply(t, s.t_min_nm, s.t_max_nm)
    }

    /// `M` and `h` of (4.14) at state `x`.
    pub fn eom(&self, s: &PlanarSample, x: &Vector6<f64>) -> Eom {
        let ms = MassSums::new(s, self.mb, self.p.foot_mass_kg);
        Eom::new(&ms, self.p.inertia_kg_m2, self.p.gravity_m_per_s2, x[1], x[3])
    }

    /// `ż = f_full(z, t)` of (4.19) for the input sample `s`, and the closed-contact mask
    /// (bit `i − 1` for contact `i` of Table 4.1).
    #[inline]
    pub fn derivative(&self, s: &PlanarSample, x: &Vector6<f64>) -> (Vector6<f64>, u32) {
        let p = &self.p;
        let (z, phi, zd, phid) = (x[0], x[1], x[2], x[3]);
        let (sn, c) = phi.sin_cos();
        let half = 0.5 * p.foot_length_m;
        let centre = p.sole_centre_m;
        // ∂T_k/∂α_k / (−k_c cos²): Σ over toe and heel of their lever² about the reference point.
        let lever2 = 2.0 * (half * half + centre * centre);
        let (k, d) = (p.contact_stiffness_n_per_m, p.contact_damping_ns_per_m);
        let td = self.desired_torque(s, phi, phid);
        let (mut lz, mut lphi) = (0.0, 0.0);
        let mut mask = 0;
        let mut alphad = [0.0; 2];
        for (f, ft) in s.feet.iter().enumerate() {
            let alpha = x[4 + f];
            let (spsi, cpsi) = (alpha + phi).sin_cos();
            let base = z - ft.x * sn + ft.z * c - p.ground_height_m;
            let based = zd - ft.xd * sn - ft.x * phid * c + ft.zd * c - ft.z * phid * sn;
            let dbase = -ft.x * c - ft.z * sn;
            // Pass 1: springs and damping without the α̇ part (the moment the control sees).
            let mut f0 = [0.0; 2];
            let mut closed = [false; 2];
            for (j, sigma) in [-1.0, 1.0].into_iter().enumerate() {
                let off = sigma * half - centre;
                let dz = base + off * spsi;
                if dz < 0.0 {
                    closed[j] = true;
                    f0[j] = -k * dz - d * (based + off * phid * cpsi);
                }
            }
            let ad = if closed[0] || closed[1] {
                let tk = cpsi * ((-half - centre) * f0[0].max(0.0) + (half - centre) * f0[1].max(0.0));
                let dtda = -k * lever2 * (cpsi * cpsi).max(0.25);
                if dtda < 0.0 { p.k_force_per_s * (s.rho[f] * td - tk) / dtda } else { 0.0 }
            } else {
                p.k_position_per_s * (p.alpha_d_rad - alpha)
            };
            alphad[f] = ad;
            // Pass 2: the forces on the body, with the α̇ part of (4.11).
            for (j, sigma) in [-1.0, 1.0].into_iter().enumerate() {
                if closed[j] {
                    let off = sigma * half - centre;
                    let fj = f0[j] - d * off * ad * cpsi;
                    if fj > 0.0 {
                        lz += fj;
                        lphi += fj * (dbase + off * cpsi);
                        mask |= 1 << (2 * f + j);
                    }
                }
            }
        }
        let ms = MassSums::new(s, self.mb, p.foot_mass_kg);
        let (zdd, phidd) = Eom::with_sin_cos(&ms, p.inertia_kg_m2, p.gravity_m_per_s2, sn, c, phid).accelerations(lz, lphi);
        (Vector6::new(zd, phid, zdd, phidd, alphad[0], alphad[1]), mask)
    }

    /// Energy: kinetic (4.8) + gravity + springs of the closed contacts (4.12), J. Conserved
    /// for a constant input with zero damping and control gains.
    pub fn energy(&self, s: &PlanarSample, x: &Vector6<f64>) -> f64 {
        let p = &self.p;
        let mut e = mechanical_energy(s, self.mb, p.foot_mass_kg, p.inertia_kg_m2, p.gravity_m_per_s2, [x[0], x[1], x[2], x[3]]);
        for i in 0..4 {
            let dz = x[0] + self.contact_offset(s, i, x[1], [x[4], x[5]]);
            if dz < 0.0 {
                e += 0.5 * p.contact_stiffness_n_per_m * dz * dz;
            }
        }
        e
    }

    /// The model driven by `input`, for [`predict`](super::integrate::predict).
    pub fn system<'a>(&'a self, input: &'a PredictionInput) -> FullSystem<'a> {
        FullSystem { model: self, input }
    }
}

/// [`FullModel`] + [`PredictionInput`] as an ODE.
pub struct FullSystem<'a> {
    pub model: &'a FullModel,
    pub input: &'a PredictionInput,
}

impl OdeSystem<6> for FullSystem<'_> {
    #[inline]
    fn eval(&self, t_s: f64, x: &Vector6<f64>) -> (Vector6<f64>, u32) {
        self.input.with(t_s, |s| self.model.derivative(s, x))
    }
    #[inline]
    fn inclination(&self, _t_s: f64, x: &Vector6<f64>) -> f64 {
        x[1]
    }
    #[inline]
    fn input_grid(&self) -> Option<InputGrid> {
        self.input.grid()
    }
    #[inline]
    fn eval_on_grid(&self, i: usize, _t_s: f64, x: &Vector6<f64>) -> (Vector6<f64>, u32) {
        self.model.derivative(&self.input.samples[i], x)
    }
}
