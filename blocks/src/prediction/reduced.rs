//! The reduced controlled model, eqs. (4.20)–(4.24): point feet, saturated stabilisation
//! torque applied directly, contact stiffness and damping doubled.
//!
//! State `z_r = [z, φ, ż, φ̇]`. Each foot `i ∈ {1, 2}` is one unilateral spring–damper contact
//! at its centre with deformation (4.21) `Δz_r,i = z − x_fi s_φ + z_fi c_φ − z_0` and rate
//! (4.22); it is closed when `Δz_r,i < 0` and its force `F = −k_rc Δz − d_rc Δż` is positive,
//! otherwise open (4.3.1: resolved at every evaluation). `k_rc = 2 k_c`, `d_rc = 2 d_c`
//! (4.3.3). The stabilisation torque (4.20) `T_stab = sat_[T_min, T_max](T_id + K_p Δφ + K_d
//! Δφ̇)` (hard, or smooth (4.45) by [`ModelParams::saturation`]), `Δφ = φ_d − φ`, `Δφ̇ = −φ̇` (the planned inclination rate is zero), is the generalised
//! force on `φ` (4.23).
//!
//! Resolved ambiguity: the thesis applies `T_stab` unconditionally; here it acts only while at
//! least one contact is closed (a moment can only be exerted through the ground; in flight the
//! fall detection ends the prediction anyway).

use super::eom::{Eom, MassSums, mechanical_energy, sin_cos};
use super::input::{PlanarSample, PredictionInput};
use super::integrate::{InputGrid, OdeSystem};
use super::params::ModelParams;
use nalgebra::Vector4;

/// The reduced model (4.24) with its parameters.
#[derive(Clone, Debug)]
pub struct ReducedModel {
    pub(super) p: ModelParams,
    pub(super) mb: f64,
    pub(super) k: f64,
    pub(super) d: f64,
}

impl ReducedModel {
    /// Validates `p`.
    pub fn new(p: ModelParams) -> Result<Self, String> {
        p.validate()?;
        Ok(ReducedModel { mb: p.body_mass_kg(), k: 2.0 * p.contact_stiffness_n_per_m, d: 2.0 * p.contact_damping_ns_per_m, p })
    }

    pub fn params(&self) -> &ModelParams {
        &self.p
    }

    /// `k_rc = 2 k_c`, N/m.
    pub fn contact_stiffness_n_per_m(&self) -> f64 {
        self.k
    }

    /// `Δz_r,i` of (4.21) without the `z` term (the offset Algorithm 1 needs), m.
    pub fn contact_offset(&self, s: &PlanarSample, i: usize, phi: f64) -> f64 {
        let (sn, c) = phi.sin_cos();
        -s.feet[i].x * sn + s.feet[i].z * c - self.p.ground_height_m
    }

    /// `T_stab` of (4.20), N·m.
    #[inline]
    pub fn stabilization_torque(&self, s: &PlanarSample, phi: f64, phid: f64) -> f64 {
        let t = s.t_id_nm + self.p.kp_nm_per_rad * (s.phi_d_rad - phi) - self.p.kd_nms_per_rad * phid;
        self.p.saturation.apply(t, s.t_min_nm, s.t_max_nm)
    }

    /// `M` and `h` of (4.23) at state `x`.
    pub fn eom(&self, s: &PlanarSample, x: &Vector4<f64>) -> Eom {
        let ms = MassSums::new(s, self.mb, self.p.foot_mass_kg);
        Eom::new(&ms, self.p.inertia_kg_m2, self.p.gravity_m_per_s2, x[1], x[3])
    }

    /// Contact forces `[F_zr,1, F_zr,2]` (0 when open) and the closed-contact mask.
    #[inline]
    pub fn contact_forces(&self, s: &PlanarSample, x: &Vector4<f64>) -> ([f64; 2], u32) {
        let (sn, c) = sin_cos(x[1]);
        self.contact_forces_sc(s, x, sn, c)
    }

    /// Deformation `Δz_r,i` (4.21), its rate `Δż_r,i` (4.22) and the lever `∂Δz_r,i/∂φ =
    /// −x_fi c_φ − z_fi s_φ` of foot `ft` (Appendix B.3). The state enters each sum last
    /// (`z + (…)`, `ż + (φ̇ ∂Δz/∂φ + …)`), which shortens the dependency chain from one Euler step
    /// to the next; the sums differ from the left-to-right order of the printed equations by
    /// rounding only.
    #[inline]
    pub(super) fn deformation(&self, ft: &super::input::PlanarKin, z: f64, zd: f64, phid: f64, sn: f64, c: f64) -> (f64, f64, f64) {
        let lever = -ft.x * c - ft.z * sn;
        let dz = z + (ft.z * c - ft.x * sn - self.p.ground_height_m);
        let dzd = zd + (phid * lever + (ft.zd * c - ft.xd * sn));
        (dz, dzd, lever)
    }

    #[inline]
    fn contact_forces_sc(&self, s: &PlanarSample, x: &Vector4<f64>, sn: f64, c: f64) -> ([f64; 2], u32) {
        let (z, zd, phid) = (x[0], x[2], x[3]);
        let mut f = [0.0; 2];
        let mut mask = 0;
        for (i, ft) in s.feet.iter().enumerate() {
            let (dz, dzd, _) = self.deformation(ft, z, zd, phid, sn, c);
            if dz < 0.0 {
                let fi = -self.k * dz - self.d * dzd;
                if fi > 0.0 {
                    f[i] = fi;
                    mask |= 1 << i;
                }
            }
        }
        (f, mask)
    }

    /// `ż_r = f_r(z_r, t)` of (4.24) for the input sample `s`, and the closed-contact mask.
    #[inline]
    pub fn derivative(&self, s: &PlanarSample, x: &Vector4<f64>) -> (Vector4<f64>, u32) {
        let (z, phi, zd, phid) = (x[0], x[1], x[2], x[3]);
        let (sn, c) = sin_cos(phi);
        let (mut lz, mut lphi) = (0.0, 0.0);
        let mut mask = 0;
        for (i, ft) in s.feet.iter().enumerate() {
            let (dz, dzd, lever) = self.deformation(ft, z, zd, phid, sn, c);
            if dz < 0.0 {
                let fi = -self.k * dz - self.d * dzd;
                if fi > 0.0 {
                    lz += fi;
                    lphi += fi * lever;
                    mask |= 1 << i;
                }
            }
        }
        if mask != 0 {
            lphi += self.stabilization_torque(s, phi, phid);
        }
        let ms = MassSums::new(s, self.mb, self.p.foot_mass_kg);
        let eom = Eom::with_sin_cos(&ms, self.p.inertia_kg_m2, self.p.gravity_m_per_s2, sn, c, phid);
        let (zdd, phidd) = eom.accelerations(lz, lphi);
        (Vector4::new(zd, phid, zdd, phidd), mask)
    }

    /// Energy: kinetic (4.8) + gravity + springs of the closed contacts (4.12), J. Conserved
    /// for a constant input with zero damping and control ([`ModelParams`]).
    pub fn energy(&self, s: &PlanarSample, x: &Vector4<f64>) -> f64 {
        let mut e =
            mechanical_energy(s, self.mb, self.p.foot_mass_kg, self.p.inertia_kg_m2, self.p.gravity_m_per_s2, [x[0], x[1], x[2], x[3]]);
        for i in 0..2 {
            let dz = x[0] + self.contact_offset(s, i, x[1]);
            if dz < 0.0 {
                e += 0.5 * self.k * dz * dz;
            }
        }
        e
    }

    /// The model driven by `input`, for [`predict`](super::integrate::predict).
    pub fn system<'a>(&'a self, input: &'a PredictionInput) -> ReducedSystem<'a> {
        ReducedSystem { model: self, input }
    }
}

/// [`ReducedModel`] + [`PredictionInput`] as an ODE.
pub struct ReducedSystem<'a> {
    pub model: &'a ReducedModel,
    pub input: &'a PredictionInput,
}

impl OdeSystem<4> for ReducedSystem<'_> {
    #[inline]
    fn eval(&self, t_s: f64, x: &Vector4<f64>) -> (Vector4<f64>, u32) {
        self.input.with(t_s, |s| self.model.derivative(s, x))
    }
    #[inline]
    fn inclination(&self, _t_s: f64, x: &Vector4<f64>) -> f64 {
        x[1]
    }
    #[inline]
    fn input_grid(&self) -> Option<InputGrid> {
        self.input.grid()
    }
    #[inline]
    fn eval_on_grid(&self, i: usize, _t_s: f64, x: &Vector4<f64>) -> (Vector4<f64>, u32) {
        self.model.derivative(&self.input.samples[i], x)
    }
}
