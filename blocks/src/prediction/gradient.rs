//! Analytic gradients of the planar prediction models, thesis 4.4.3 (4.42)–(4.55) and
//! Appendix B, and their propagation through explicit Euler steps.
//!
//! For the reduced model (4.24) and the full model (4.19) this computes, at one input sample
//! and state, the right-hand side `f` together with
//!
//! - the **state gradient** `∂f/∂z` (4.42)–(4.48): `[0 1; ∂(*)/∂q ∂(*)/∂q̇]` with
//!   `(*) = M⁻¹ [λ + T_s − h]`;
//! - the **input gradients** `∂f/∂(x_j, ẋ_j, ẍ_j)` for the horizontal planned kinematics of the
//!   three point masses `j ∈ {body, foot 1, foot 2}` ([`INPUT_DIRS`] columns, [`input_col`]):
//!   the body columns are the **CoG gradients** (4.49)–(4.51), the foot columns give the
//!   **footstep gradient** (4.52) by the chain rule through a parametrisation of the foot
//!   trajectory, e.g. the swing-foot modification polynomials of
//!   [`modification`](super::modification) ([`SwingTangent`]), and the CoG columns the
//!   gradient wrt a CoG modification input ([`cog_input_tangent`]).
//!
//! [`euler_sensitivity`] integrates the model with explicit Euler exactly as
//! [`predict`](super::integrate::predict) does (same steps, same arithmetic: the states are
//! bit-identical) and propagates `∂z_k/∂p` by (4.53)–(4.55):
//! `∂z_{k+1}/∂p = ∂z_k/∂p + Δt (∂f/∂p + ∂f/∂z ∂z_k/∂p)`. With `∂z_0/∂p = I` (and no input
//! tangent) the same call gives the transition matrix `∂z_N/∂z_0` of a whole prediction; one
//! step's is [`euler_transition`] (the EKF's `F_k`, chapter 5).
//!
//! Following the automatic-differentiation idea the thesis cites (Griewank 2000), every
//! intermediate quantity carries its derivative as a row vector over all directions at once
//! (state and input kinematics, fixed size, on the stack): mass-matrix and bias terms
//! (Appendix B.1, B.2), contact deformations and rates (B.3), contact forces (4.46)–(4.48), the
//! stabilisation torque through its saturation (4.45). The term `∂M⁻¹/∂φ [λ + T_s − h]` of
//! (4.43) is evaluated as `−M⁻¹ (∂M/∂φ) q̈`, algebraically the same as Appendix B's
//! `−∂det/∂φ /det² M̂⁻¹ + 1/det ∂M̂⁻¹/∂φ` form and cheaper.
//!
//! Differences from the printed Appendix B (each checked against central differences in
//! `blocks/tests/prediction_gradients.rs`):
//! - `det M = m (m̄(x²+z²) + Θ) − (m̄x c_φ + m̄z s_φ)²` (printed with `+`), so
//!   `∂det/∂φ = −2 (m̄x c_φ + m̄z s_φ)(−m̄x s_φ + m̄z c_φ)`;
//! - the `z̈` term of `h_φ` has the sign of [`eom`](super::eom) (`− m̄x z̈`), so
//!   `∂h_φ/∂x_b = −m_b z̈_b + 2 m_b ẋ_b φ̇ − m_b g c_φ`;
//! - the printed `∂h/∂q` mixes `m̄ẋ`/`m̄x` and `m̄ż`/`m̄z`; here
//!   `∂h_z/∂φ = −m̄z̈ s − m̄ẍ c + φ̇² (m̄z s + m̄x c) + 2 φ̇ (m̄ẋ s − m̄ż c)`,
//!   `∂h_φ/∂φ = −g (−m̄x s + m̄z c)`, `∂h_z/∂φ̇ = −2 φ̇ (m̄z c − m̄x s) − 2 (m̄ẋ c + m̄ż s)`,
//!   `∂h_φ/∂φ̇ = 2 (m̄xẋ + m̄zż)`;
//! - (4.52) differentiates only the contact forces (massless feet); with the foot masses of
//!   Figure 4.16 the foot position also enters `M` and `h`, and the swing polynomial moves `ẋ_f`
//!   and `ẍ_f` with `ΔL`, so the foot columns include those terms (`∂Δż/∂ẋ_f = −s_φ`).
//!
//! Scope: derivatives hold away from contact switches (a contact opening/closing, the sign of
//! a force, the hard saturation's corners, the full model's `max(cos²ψ, 1/4)` bound), where
//! the right-hand side is smooth; at a switch the one-sided derivative of the branch taken is
//! returned. With [`Saturation::Hard`](super::params::Saturation) the torque's slope is 1 or 0;
//! select `Smooth` (4.45) in [`ModelParams`](super::params::ModelParams) so the gradient is the
//! derivative of what is integrated everywhere. The moment limits `T_min`, `T_max`, `T_id`, `ρ`
//! and `φ_d` of a sample are inputs held fixed (the footstep gradient does not see the change of
//! the feasible moment range when a modified foot is on the ground in double support).
//! Nothing here allocates.

use super::eom::{Eom, MassSums, sin_cos};
use super::full::FullModel;
use super::input::{PlanarSample, PredictionInput};
use super::modification::{CogInputKind, MAX_SWINGS, SwingSchedule, cog_propagate, swing_offset};
use super::reduced::{BodyShiftRow, ReducedModel};
use crate::signals::Kin1;
use nalgebra::{SMatrix, SVector};

/// Input directions: `(x, ẋ, ẍ)` of the body, foot 1 and foot 2 (horizontal coordinate of the
/// plane), in this order.
pub const INPUT_DIRS: usize = 9;

/// Column of [`PlanarJacobian::input`] for point `j` (0 body, 1 foot 1, 2 foot 2) and
/// derivative order `order` (0 position, 1 velocity, 2 acceleration).
pub const fn input_col(j: usize, order: usize) -> usize {
    3 * j + order
}

/// `∂f/∂z` and `∂f/∂(input kinematics)` of a planar model at one sample and state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanarJacobian<const N: usize> {
    /// State gradient (4.42).
    pub state: SMatrix<f64, N, N>,
    /// Input gradients: columns [`input_col`]`(j, order)`; body columns = (4.49)–(4.51).
    pub input: SMatrix<f64, N, INPUT_DIRS>,
}

/// A planar model with an analytic Jacobian of its right-hand side.
pub trait Differentiable<const N: usize> {
    /// `f(z, t)` at sample `s` and the closed-contact mask (as the model's `derivative`).
    fn rhs(&self, s: &PlanarSample, x: &SVector<f64, N>) -> (SVector<f64, N>, u32);
    /// [`rhs`](Self::rhs) and its Jacobian.
    fn rhs_jacobian(&self, s: &PlanarSample, x: &SVector<f64, N>) -> (SVector<f64, N>, u32, PlanarJacobian<N>);
}

// ---------------------------------------------------------------------------------------------
// Shared parts: M, h (Appendix B.1, B.2) and q̈ = M⁻¹ r
// ---------------------------------------------------------------------------------------------

/// `M`, `h` and the derivatives of `a = m̄x c_φ + m̄z s_φ` (so `M12 = −a`), `M22`, `h1`, `h2`
/// along all `D` directions; the state directions `φ`, `φ̇` at `iphi`, `iphid`, the input
/// kinematics from `inp` on ([`input_col`]).
struct EomTangent<const D: usize> {
    eom: Eom,
    da: SVector<f64, D>,
    dm22: SVector<f64, D>,
    dh1: SVector<f64, D>,
    dh2: SVector<f64, D>,
}

#[allow(clippy::too_many_arguments)]
#[inline]
fn eom_tangent<const D: usize>(
    s: &PlanarSample,
    mb: f64,
    mf: f64,
    theta: f64,
    g: f64,
    sn: f64,
    c: f64,
    phid: f64,
    (iphi, iphid, inp): (usize, usize, usize),
) -> EomTangent<D> {
    let ms = MassSums::new(s, mb, mf);
    let eom = Eom::with_sin_cos(&ms, theta, g, sn, c, phid);
    let mut t = EomTangent { eom, da: SVector::zeros(), dm22: SVector::zeros(), dh1: SVector::zeros(), dh2: SVector::zeros() };
    // State directions (Appendix B.1, B.2 with the corrections of the module doc).
    let a_phi = -ms.mx * sn + ms.mz * c;
    t.da[iphi] = a_phi;
    t.dh1[iphi] = -ms.mzdd * sn - ms.mxdd * c + phid * phid * (ms.mz * sn + ms.mx * c) - 2.0 * phid * (-ms.mxd * sn + ms.mzd * c);
    t.dh1[iphid] = -2.0 * phid * (ms.mz * c - ms.mx * sn) - 2.0 * (ms.mxd * c + ms.mzd * sn);
    t.dh2[iphi] = -g * a_phi;
    t.dh2[iphid] = 2.0 * ms.mrrd;
    // Input directions, (4.49)–(4.51) and Appendix B "modification gradients for x_b", for
    // every point mass.
    for (j, (k, m)) in [(&s.body, mb), (&s.feet[0], mf), (&s.feet[1], mf)].into_iter().enumerate() {
        let (ix, ixd, ixdd) = (inp + input_col(j, 0), inp + input_col(j, 1), inp + input_col(j, 2));
        t.da[ix] = m * c;
        t.dm22[ix] = 2.0 * m * k.x;
        t.dh1[ix] = m * phid * phid * sn;
        t.dh1[ixd] = -2.0 * m * phid * c;
        t.dh1[ixdd] = -m * sn;
        t.dh2[ix] = -m * k.zdd + 2.0 * phid * m * k.xd - g * m * c;
        t.dh2[ixd] = 2.0 * phid * m * k.x;
        t.dh2[ixdd] = m * k.z;
    }
    t
}

/// `q̈ = M⁻¹ (λ − h)` (the torque already in `l_phi`) and its derivative
/// `M⁻¹ (∂λ − ∂h − ∂M q̈)`, (4.43)/(4.44).
#[inline]
fn accel_tangent<const D: usize>(
    t: &EomTangent<D>,
    l_z: f64,
    l_phi: f64,
    dl_z: &SVector<f64, D>,
    dl_phi: &SVector<f64, D>,
) -> (f64, f64, SVector<f64, D>, SVector<f64, D>) {
    let e = &t.eom;
    let (zdd, phidd) = e.accelerations(l_z, l_phi);
    // ∂M = [0, −∂a; −∂a, ∂M22]; u = ∂r − ∂M q̈.
    let u1 = dl_z - t.dh1 + t.da * phidd;
    let u2 = dl_phi - t.dh2 + t.da * zdd - t.dm22 * phidd;
    let det = e.m11 * e.m22 - e.m12 * e.m12;
    let dzdd = (u1 * e.m22 - u2 * e.m12) / det;
    let dphidd = (u2 * e.m11 - u1 * e.m12) / det;
    (zdd, phidd, dzdd, dphidd)
}

// ---------------------------------------------------------------------------------------------
// Reduced model (4.24)
// ---------------------------------------------------------------------------------------------

/// Directions of the reduced model: `z, φ, ż, φ̇`, then the inputs.
const R_D: usize = 4 + INPUT_DIRS;

impl ReducedModel {
    /// `f_r(z_r, t)` (as [`derivative`](Self::derivative), bit for bit), the contact mask and
    /// the Jacobian (4.42)–(4.52) at sample `s` and state `x`.
    pub fn jacobian(&self, s: &PlanarSample, x: &SVector<f64, 4>) -> (SVector<f64, 4>, u32, PlanarJacobian<4>) {
        const Z: usize = 0;
        const PHI: usize = 1;
        const ZD: usize = 2;
        const PHID: usize = 3;
        const INP: usize = 4;
        type T = SVector<f64, R_D>;
        let p = &self.p;
        let (z, phi, zd, phid) = (x[0], x[1], x[2], x[3]);
        let (sn, c) = sin_cos(phi);
        let (mut lz, mut lphi) = (0.0, 0.0);
        let (mut dlz, mut dlphi) = (T::zeros(), T::zeros());
        let mut mask = 0;
        for (i, ft) in s.feet.iter().enumerate() {
            let (ix, ixd) = (INP + input_col(1 + i, 0), INP + input_col(1 + i, 1));
            // (4.21), (4.22) and Appendix B.3.
            let (dz, dzd, jac) = self.deformation(ft, z, zd, phid, sn, c);
            if dz < 0.0 {
                let fi = -self.k * dz - self.d * dzd;
                if fi > 0.0 {
                    mask |= 1 << i;
                    let mut d_dz = T::zeros();
                    d_dz[Z] = 1.0;
                    d_dz[PHI] = jac;
                    d_dz[ix] = -sn; // ∂Δz/∂x_f (Appendix B: ∂Δz/∂p = −s_φ)
                    let mut d_dzd = T::zeros();
                    d_dzd[ZD] = 1.0;
                    d_dzd[PHI] = -ft.xd * c + ft.x * phid * sn - ft.zd * sn - ft.z * phid * c;
                    d_dzd[PHID] = jac;
                    d_dzd[ix] = -phid * c;
                    d_dzd[ixd] = -sn;
                    let dfi = d_dz * (-self.k) - d_dzd * self.d;
                    // (4.46)–(4.48): λ = Σ (∂Δz/∂q)ᵀ F, ∂λ = Σ (∂²Δz/∂q ∂·)ᵀ F + (∂Δz/∂q)ᵀ ∂F.
                    let mut djac = T::zeros();
                    djac[PHI] = ft.x * sn - ft.z * c;
                    djac[ix] = -c; // ∂²Δz/∂φ∂x_f
                    lz += fi;
                    lphi += fi * jac;
                    dlz += dfi;
                    dlphi += dfi * jac + djac * fi;
                }
            }
        }
        if mask != 0 {
            // (4.20) with (4.45): ∂T_s/∂φ = −K_p sat', ∂T_s/∂φ̇ = −K_d sat'.
            let u = s.t_id_nm + p.kp_nm_per_rad * (s.phi_d_rad - phi) - p.kd_nms_per_rad * phid;
            let (ts, slope) = p.saturation.eval(u, s.t_min_nm, s.t_max_nm);
            lphi += ts;
            dlphi[PHI] -= slope * p.kp_nm_per_rad;
            dlphi[PHID] -= slope * p.kd_nms_per_rad;
        }
        let et = eom_tangent::<R_D>(s, self.mb, p.foot_mass_kg, p.inertia_kg_m2, p.gravity_m_per_s2, sn, c, phid, (PHI, PHID, INP));
        let (zdd, phidd, dzdd, dphidd) = accel_tangent(&et, lz, lphi, &dlz, &dlphi);
        let mut j = PlanarJacobian { state: SMatrix::zeros(), input: SMatrix::zeros() };
        j.state[(0, ZD)] = 1.0;
        j.state[(1, PHID)] = 1.0;
        for col in 0..4 {
            j.state[(2, col)] = dzdd[col];
            j.state[(3, col)] = dphidd[col];
        }
        for col in 0..INPUT_DIRS {
            j.input[(2, col)] = dzdd[INP + col];
            j.input[(3, col)] = dphidd[INP + col];
        }
        (SVector::<f64, 4>::new(zd, phid, zdd, phidd), mask, j)
    }
}

/// Directions of [`ReducedModel::shifted_jacobian`]: the state `z, φ, ż, φ̇`, then the body's
/// horizontal `x_b, ẋ_b, ẍ_b` (the CoG modification's `Δx_b`, `Δẋ_b` and input `u` of (6.35)).
pub const SHIFT_DIRS: usize = 7;

/// The non-trivial rows of the reduced model's Jacobian for Problem B (thesis (6.35)):
/// `∂z̈/∂(z, φ, ż, φ̇, x_b, ẋ_b, ẍ_b)` and the same of `φ̈`. The other rows of
/// `∂f_r/∂(z_r, x_b, ẋ_b, ẍ_b)` are structural (`∂ż/∂ż = ∂φ̇/∂φ̇ = 1`, else 0).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ShiftJacobian {
    pub zdd: [f64; SHIFT_DIRS],
    pub phidd: [f64; SHIFT_DIRS],
}

impl ReducedModel {
    /// [`jacobian`](Self::jacobian) restricted to the directions [`SHIFT_DIRS`] at the sample
    /// of `r` with the body moved by `dx`, `dxd`, `dxdd` ([`shifted_row`](Self::shifted_row)):
    /// `f_r` (bitwise [`derivative`](Self::derivative) of the moved sample), the contact mask
    /// and the rows `∂z̈`, `∂φ̈` ((4.42)–(4.44) for the state, the CoG gradients (4.49)–(4.51)
    /// for the body). Each entry is the value [`jacobian`](Self::jacobian) computes for that
    /// direction of the moved sample, by the same operations in the same order; the terms that
    /// are zero for every state (the feet's directions, the body's in the contact forces) are
    /// left out, which can change at most the sign of an entry that is zero
    /// (`blocks/tests/adaptation_problem_b.rs` compares with `==`). Why: Problem B's costate
    /// pass needs only these 14 entries per step, [`jacobian`](Self::jacobian) carries 13
    /// directions through every intermediate.
    #[inline(always)]
    pub fn shifted_jacobian(
        &self,
        r: &BodyShiftRow,
        dx: f64,
        dxd: f64,
        dxdd: f64,
        x: &SVector<f64, 4>,
    ) -> (SVector<f64, 4>, u32, ShiftJacobian) {
        const PHI: usize = 1;
        const PHID: usize = 3;
        let p = &self.p;
        let row = self.shifted_row(r, dx, dxd, dxdd);
        let (bx, bxd) = (r.body[0] + dx, r.body[1] + dxd);
        let (bz, bzdd) = (r.body[3], r.body[5]);
        let (z, phi, zd, phid) = (x[0], x[1], x[2], x[3]);
        let (sn, c) = sin_cos(phi);
        let (mut lz, mut lphi) = (0.0, 0.0);
        // ∂λ along z, φ, ż, φ̇ (the body's directions do not enter the contact forces).
        let (mut dlz, mut dlphi) = ([0.0; 4], [0.0; 4]);
        let mut mask = 0;
        let z0 = p.ground_height_m;
        for (i, &[fx, fz, fxd, fzd]) in row.feet.iter().enumerate() {
            // (4.21), (4.22) as `deformation`, Appendix B.3.
            let lever = -fx * c - fz * sn;
            let dz = z + (fz * c - fx * sn - z0);
            let dzd = zd + (phid * lever + (fzd * c - fxd * sn));
            if dz < 0.0 {
                let fi = -self.k * dz - self.d * dzd;
                if fi > 0.0 {
                    mask |= 1 << i;
                    // ∂Δż/∂φ; ∂F = −k ∂Δz − d ∂Δż with ∂Δz = [1, lever, 0, 0],
                    // ∂Δż = [0, ∂Δż/∂φ, 1, lever].
                    let dzd_phi = -fxd * c + fx * phid * sn - fzd * sn - fz * phid * c;
                    let dfi = [-self.k, lever * (-self.k) - dzd_phi * self.d, -self.d, -(lever * self.d)];
                    // (4.46)–(4.48); ∂²Δz/∂φ∂φ.
                    let djac = fx * sn - fz * c;
                    lz += fi;
                    lphi += fi * lever;
                    for j in 0..4 {
                        dlz[j] += dfi[j];
                    }
                    dlphi[0] += dfi[0] * lever;
                    dlphi[PHI] += dfi[PHI] * lever + djac * fi;
                    dlphi[2] += dfi[2] * lever;
                    dlphi[PHID] += dfi[PHID] * lever;
                }
            }
        }
        if mask != 0 {
            // (4.20) with (4.45).
            let u = row.t_id_nm + p.kp_nm_per_rad * (row.phi_d_rad - phi) - p.kd_nms_per_rad * phid;
            let (ts, slope) = p.saturation.eval(u, row.t_min_nm, row.t_max_nm);
            lphi += ts;
            dlphi[PHI] -= slope * p.kp_nm_per_rad;
            dlphi[PHID] -= slope * p.kd_nms_per_rad;
        }
        // M, h (4.14) as `Eom::with_sin_cos` / `derivative_row`, q̈ as `Eom::accelerations`.
        let g = p.gravity_m_per_s2;
        let a = row.mx * c + row.mz * sn;
        let inv_det = 1.0 / (row.m * row.m22 - a * a);
        let h1 =
            row.mg + row.mzdd * c - row.mxdd * sn - phid * phid * (row.mz * c - row.mx * sn) - 2.0 * phid * (row.mxd * c + row.mzd * sn);
        let h2 = row.mzx_xz + 2.0 * phid * row.mrrd - g * a;
        let (m11, m12, m22) = (row.m, -a, row.m22);
        let (r1, r2) = (lz - h1, lphi - h2);
        let (zdd, phidd) = ((m22 * r1 - m12 * r2) * inv_det, (m11 * r2 - m12 * r1) * inv_det);
        // Tangents of a, M22, h1, h2 (`eom_tangent`): state directions φ, φ̇ …
        let a_phi = -row.mx * sn + row.mz * c;
        let dh1_phi = -row.mzdd * sn - row.mxdd * c + phid * phid * (row.mz * sn + row.mx * c) - 2.0 * phid * (-row.mxd * sn + row.mzd * c);
        let dh1_phid = -2.0 * phid * (row.mz * c - row.mx * sn) - 2.0 * (row.mxd * c + row.mzd * sn);
        let dh2_phi = -g * a_phi;
        let dh2_phid = 2.0 * row.mrrd;
        // … and the body's x_b, ẋ_b, ẍ_b (4.49)–(4.51).
        let m = self.mb;
        let da_x = m * c;
        let dm22_x = 2.0 * m * bx;
        let dh1_x = m * phid * phid * sn;
        let dh1_xd = -2.0 * m * phid * c;
        let dh1_xdd = -m * sn;
        let dh2_x = -m * bzdd + 2.0 * phid * m * bxd - g * m * c;
        let dh2_xd = 2.0 * phid * m * bx;
        let dh2_xdd = m * bz;
        // `accel_tangent`: u = ∂λ − ∂h − ∂M q̈, ∂q̈ = M⁻¹ u (by the division by det M).
        let u1 = [dlz[0], dlz[PHI] - dh1_phi + a_phi * phidd, dlz[2], dlz[PHID] - dh1_phid, -dh1_x + da_x * phidd, -dh1_xd, -dh1_xdd];
        let u2 = [
            dlphi[0],
            dlphi[PHI] - dh2_phi + a_phi * zdd,
            dlphi[2],
            dlphi[PHID] - dh2_phid,
            -dh2_x + da_x * zdd - dm22_x * phidd,
            -dh2_xd,
            -dh2_xdd,
        ];
        let det = m11 * m22 - m12 * m12;
        let mut jac = ShiftJacobian::default();
        for j in 0..SHIFT_DIRS {
            jac.zdd[j] = (u1[j] * m22 - u2[j] * m12) / det;
            jac.phidd[j] = (u2[j] * m11 - u1[j] * m12) / det;
        }
        (SVector::<f64, 4>::new(zd, phid, zdd, phidd), mask, jac)
    }
}

impl Differentiable<4> for ReducedModel {
    #[inline]
    fn rhs(&self, s: &PlanarSample, x: &SVector<f64, 4>) -> (SVector<f64, 4>, u32) {
        self.derivative(s, x)
    }
    #[inline]
    fn rhs_jacobian(&self, s: &PlanarSample, x: &SVector<f64, 4>) -> (SVector<f64, 4>, u32, PlanarJacobian<4>) {
        self.jacobian(s, x)
    }
}

// ---------------------------------------------------------------------------------------------
// Full model (4.19)
// ---------------------------------------------------------------------------------------------

/// Directions of the full model: `z, φ, ż, φ̇, α1, α2`, then the inputs.
const F_D: usize = 6 + INPUT_DIRS;

impl FullModel {
    /// `f(z, t)` (as [`derivative`](Self::derivative), bit for bit), the contact mask and the
    /// Jacobian at sample `s` and state `x`: the reduced model's chain (4.42)–(4.52) extended by
    /// the toe/heel contacts (4.10)/(4.11) and the foot-angle control (4.17)/(4.18).
    pub fn jacobian(&self, s: &PlanarSample, x: &SVector<f64, 6>) -> (SVector<f64, 6>, u32, PlanarJacobian<6>) {
        const Z: usize = 0;
        const PHI: usize = 1;
        const ZD: usize = 2;
        const PHID: usize = 3;
        const INP: usize = 6;
        type T = SVector<f64, F_D>;
        let p = &self.p;
        let (z, phi, zd, phid) = (x[0], x[1], x[2], x[3]);
        let (sn, c) = phi.sin_cos();
        let half = 0.5 * p.foot_length_m;
        let centre = p.sole_centre_m;
        let lever2 = 2.0 * (half * half + centre * centre);
        let (k, d) = (p.contact_stiffness_n_per_m, p.contact_damping_ns_per_m);
        // T_d (4.16) with its saturation (4.45).
        let u = s.t_id_nm + p.kp_nm_per_rad * (s.phi_d_rad - phi) - p.kd_nms_per_rad * phid;
        let (td, slope) = p.saturation.eval(u, s.t_min_nm, s.t_max_nm);
        let mut dtd = T::zeros();
        dtd[PHI] = -slope * p.kp_nm_per_rad;
        dtd[PHID] = -slope * p.kd_nms_per_rad;
        let (mut lz, mut lphi) = (0.0, 0.0);
        let (mut dlz, mut dlphi) = (T::zeros(), T::zeros());
        let mut mask = 0;
        let mut alphad = [0.0; 2];
        let mut dalphad = [T::zeros(); 2];
        for (f, ft) in s.feet.iter().enumerate() {
            let ia = 4 + f;
            let (ix, ixd) = (INP + input_col(1 + f, 0), INP + input_col(1 + f, 1));
            let alpha = x[ia];
            let (spsi, cpsi) = (alpha + phi).sin_cos();
            let mut dpsi = T::zeros();
            dpsi[PHI] = 1.0;
            dpsi[ia] = 1.0;
            let base = z - ft.x * sn + ft.z * c - p.ground_height_m;
            let based = zd - ft.xd * sn - ft.x * phid * c + ft.zd * c - ft.z * phid * sn;
            let dbase = -ft.x * c - ft.z * sn;
            let mut d_base = T::zeros();
            d_base[Z] = 1.0;
            d_base[PHI] = dbase;
            d_base[ix] = -sn;
            let mut d_based = T::zeros();
            d_based[ZD] = 1.0;
            d_based[PHI] = -ft.xd * c + ft.x * phid * sn - ft.zd * sn - ft.z * phid * c;
            d_based[PHID] = dbase;
            d_based[ix] = -phid * c;
            d_based[ixd] = -sn;
            let mut d_dbase = T::zeros();
            d_dbase[PHI] = ft.x * sn - ft.z * c;
            d_dbase[ix] = -c;
            // Pass 1 (full.rs): spring and damping without the α̇ part.
            let mut f0 = [0.0; 2];
            let mut df0 = [T::zeros(); 2];
            let mut closed = [false; 2];
            for (j, sigma) in [-1.0, 1.0].into_iter().enumerate() {
                let off = sigma * half - centre;
                let dz = base + off * spsi;
                if dz < 0.0 {
                    closed[j] = true;
                    f0[j] = -k * dz - d * (based + off * phid * cpsi);
                    let d_dz = d_base + dpsi * (off * cpsi);
                    let mut d_rate = d_based - dpsi * (off * phid * spsi);
                    d_rate[PHID] += off * cpsi;
                    df0[j] = d_dz * (-k) - d_rate * d;
                }
            }
            let (ad, dad) = if closed[0] || closed[1] {
                // T_k = cos ψ Σ e_j F_j⁺ (full.rs) and its derivative.
                let mut h0 = 0.0;
                let mut dh0 = T::zeros();
                for (j, sigma) in [-1.0, 1.0].into_iter().enumerate() {
                    if f0[j] > 0.0 {
                        let off = sigma * half - centre;
                        h0 += off * f0[j];
                        dh0 += df0[j] * off;
                    }
                }
                let tk = cpsi * h0;
                let dtk = dh0 * cpsi - dpsi * (spsi * h0);
                let cc = cpsi * cpsi;
                let dtda = -k * lever2 * cc.max(0.25);
                let ddtda = if cc > 0.25 { dpsi * (k * 2.0 * lever2 * cpsi * spsi) } else { T::zeros() };
                if dtda < 0.0 {
                    let num = s.rho[f] * td - tk;
                    let ad = p.k_force_per_s * num / dtda;
                    let dad = ((dtd * s.rho[f] - dtk) / dtda - ddtda * (num / (dtda * dtda))) * p.k_force_per_s;
                    (ad, dad)
                } else {
                    (0.0, T::zeros())
                }
            } else {
                let mut dad = T::zeros();
                dad[ia] = -p.k_position_per_s;
                (p.k_position_per_s * (p.alpha_d_rad - alpha), dad)
            };
            alphad[f] = ad;
            dalphad[f] = dad;
            // Pass 2: the forces on the body with the α̇ part of (4.11), (4.13)/(4.14).
            for (j, sigma) in [-1.0, 1.0].into_iter().enumerate() {
                if closed[j] {
                    let off = sigma * half - centre;
                    let fj = f0[j] - d * off * ad * cpsi;
                    if fj > 0.0 {
                        let dfj = df0[j] - (dad * cpsi - dpsi * (ad * spsi)) * (d * off);
                        let lev = dbase + off * cpsi;
                        let dlev = d_dbase - dpsi * (off * spsi);
                        lz += fj;
                        lphi += fj * lev;
                        dlz += dfj;
                        dlphi += dfj * lev + dlev * fj;
                        mask |= 1 << (2 * f + j);
                    }
                }
            }
        }
        let et = eom_tangent::<F_D>(s, self.mb, p.foot_mass_kg, p.inertia_kg_m2, p.gravity_m_per_s2, sn, c, phid, (PHI, PHID, INP));
        let (zdd, phidd, dzdd, dphidd) = accel_tangent(&et, lz, lphi, &dlz, &dlphi);
        let mut jm = PlanarJacobian { state: SMatrix::zeros(), input: SMatrix::zeros() };
        jm.state[(0, ZD)] = 1.0;
        jm.state[(1, PHID)] = 1.0;
        let rows = [dzdd, dphidd, dalphad[0], dalphad[1]];
        for (r, row) in rows.iter().enumerate() {
            for col in 0..6 {
                jm.state[(2 + r, col)] = row[col];
            }
            for col in 0..INPUT_DIRS {
                jm.input[(2 + r, col)] = row[INP + col];
            }
        }
        (SVector::<f64, 6>::from([zd, phid, zdd, phidd, alphad[0], alphad[1]]), mask, jm)
    }
}

impl Differentiable<6> for FullModel {
    #[inline]
    fn rhs(&self, s: &PlanarSample, x: &SVector<f64, 6>) -> (SVector<f64, 6>, u32) {
        self.derivative(s, x)
    }
    #[inline]
    fn rhs_jacobian(&self, s: &PlanarSample, x: &SVector<f64, 6>) -> (SVector<f64, 6>, u32, PlanarJacobian<6>) {
        self.jacobian(s, x)
    }
}

// ---------------------------------------------------------------------------------------------
// Sensitivity propagation (4.53)–(4.55)
// ---------------------------------------------------------------------------------------------

/// One explicit Euler step's state transition `∂z_{k+1}/∂z_k = I + Δt ∂f/∂z` (4.54).
pub fn euler_transition<const N: usize>(j: &PlanarJacobian<N>, dt_s: f64) -> SMatrix<f64, N, N> {
    SMatrix::<f64, N, N>::identity() + j.state * dt_s
}

/// Result of [`euler_sensitivity`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EulerSensitivity<const N: usize, const P: usize> {
    /// Time reached, s.
    pub t_s: f64,
    /// `z` at `t_s` (bit-identical to [`predict`](super::integrate::predict) with the same
    /// Euler step, as long as that does not stop at a fall).
    pub state: SVector<f64, N>,
    /// `∂z/∂p` at `t_s`.
    pub d_state: SMatrix<f64, N, P>,
    pub steps: u32,
    /// The integration stopped early because a state or sensitivity became non-finite;
    /// `state`/`d_state` are then the last finite ones.
    pub fault: bool,
}

/// Integrates `model` on `input` by explicit Euler with step `dt_s` from `x0` at `t0_s` over
/// `horizon_s` (the steps of [`predict`](super::integrate::predict); the last one is shortened to
/// end at the horizon) and propagates the parameter sensitivity `S = ∂z/∂p` from `s0` by
/// (4.55) with (4.53): `S_{k+1} = S_k + Δt_k (∂f/∂z S_k + ∂f/∂w · ∂w/∂p)`.
///
/// `tangent(t, s, B)` writes `∂w/∂p` at time `t` into `B` (zeroed before each call), `w` being
/// the input kinematics of [`INPUT_DIRS`] (e.g. [`SwingTangent::fill`],
/// [`cog_input_tangent`]); pass `|_, _, _| {}` for parameters that only enter the initial
/// state. `each(t, z, S)` is called at the start and after every step (to accumulate a cost
/// and its gradient). Does not stop at a fall; stops with `fault` on a non-finite value.
#[allow(clippy::too_many_arguments)]
pub fn euler_sensitivity<const N: usize, const P: usize, M: Differentiable<N>>(
    model: &M,
    input: &PredictionInput,
    x0: SVector<f64, N>,
    s0: SMatrix<f64, N, P>,
    t0_s: f64,
    horizon_s: f64,
    dt_s: f64,
    mut tangent: impl FnMut(f64, &PlanarSample, &mut SMatrix<f64, INPUT_DIRS, P>),
    mut each: impl FnMut(f64, &SVector<f64, N>, &SMatrix<f64, N, P>),
) -> EulerSensitivity<N, P> {
    let h = if dt_s > 0.0 { dt_s } else { 1e-3 };
    let n = (horizon_s / h - 1e-9).ceil().max(0.0) as usize;
    let t_end = t0_s + horizon_s;
    let mut out = EulerSensitivity { t_s: t0_s, state: x0, d_state: s0, steps: 0, fault: false };
    each(t0_s, &x0, &s0);
    let mut b = SMatrix::<f64, INPUT_DIRS, P>::zeros();
    for k in 0..n {
        let t = out.t_s;
        let y = out.state;
        let (f, j) = input.with(t, |s| {
            let (f, _, j) = model.rhs_jacobian(s, &y);
            b.fill(0.0);
            tangent(t, s, &mut b);
            (f, j)
        });
        let t1 = (t0_s + (k + 1) as f64 * h).min(t_end);
        let hk = t1 - t;
        let y1 = y + f * hk;
        let s1 = out.d_state + (j.state * out.d_state + j.input * b) * hk;
        if !(y1.iter().all(|v| v.is_finite()) && s1.iter().all(|v| v.is_finite())) {
            out.fault = true;
            break;
        }
        out.t_s = t1;
        out.state = y1;
        out.d_state = s1;
        out.steps += 1;
        each(t1, &y1, &s1);
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Parameter tangents: swing-foot set points (4.36), CoG input (4.40)/(6.35)
// ---------------------------------------------------------------------------------------------

/// `∂(x_fi, ẋ_fi, ẍ_fi)/∂ΔL_j` of the swing-foot modification (4.36), Figure 4.19, for the
/// planar models: parameter `j` is the set point of swing window `j` of the schedule
/// ([`swing_offset`]), component `component` of `[ΔL_x, ΔL_y]` (the plane's
/// [`horizontal_index`](super::input::Plane::horizontal_index)). The offset is linear in the set
/// points, so the tangent is the offset of the unit set point with zero initial offsets: the
/// quintic blend `s(τ)` (and `ṡ/h`, `s̈/h²`) inside window `j`, 1 after it until the foot's next
/// window, `1 − s` during that one.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SwingTangent {
    pub schedule: SwingSchedule,
    /// Number of set points in use (windows beyond keep their value, as in [`swing_offset`]).
    pub set_points: usize,
    pub component: usize,
}

impl SwingTangent {
    /// Writes the foot rows of `∂w/∂p` for parameters `0..P` at time `t` (absolute, s).
    pub fn fill<const P: usize>(&self, t: f64, b: &mut SMatrix<f64, INPUT_DIRS, P>) {
        let n = self.set_points.min(MAX_SWINGS);
        let comp = self.component.min(1);
        let mut unit = [[0.0; 2]; MAX_SWINGS];
        for j in 0..P.min(n) {
            unit[j][comp] = 1.0;
            for foot in 0..2 {
                let o = swing_offset(&self.schedule, &unit[..n], &[[0.0; 2]; 2], foot, t)[comp];
                b[(input_col(1 + foot, 0), j)] = o.p;
                b[(input_col(1 + foot, 1), j)] = o.v;
                b[(input_col(1 + foot, 2), j)] = o.a;
            }
            unit[j][comp] = 0.0;
        }
    }
}

/// Adds the swing-foot offsets (4.36) of `set_points` (component `component`) to the feet of
/// every sample of `input` (at its grid times), positions, velocities and accelerations. The
/// planar counterpart of [`MotionModifier::apply`](super::modification::MotionModifier::apply)
/// whose parameter map [`SwingTangent`] differentiates exactly (the sample's moment limits,
/// `T_id` and `ρ` are left as planned).
pub fn apply_swing_planar(
    input: &mut PredictionInput,
    schedule: &SwingSchedule,
    set_points: &[[f64; 2]],
    initial: &[[f64; 2]; 2],
    component: usize,
) {
    let comp = component.min(1);
    let (t0, dt) = (input.t0_s, input.dt_s);
    for (i, s) in input.samples.iter_mut().enumerate() {
        let t = t0 + dt * i as f64;
        for (foot, k) in s.feet.iter_mut().enumerate() {
            let o = swing_offset(schedule, set_points, initial, foot, t)[comp];
            k.x += o.p;
            k.xd += o.v;
            k.xdd += o.a;
        }
    }
}

/// `∂(Δx_b, Δẋ_b, Δẍ_b)(t)/∂u_k` of the CoG modification (4.39) driven by a piecewise-constant
/// input on `[t0_s + k dt_s, t0_s + (k+1) dt_s)` (jerk (4.40) or acceleration (6.35), as
/// [`CogTrajectory`](super::modification::CogTrajectory)): zero before the interval, the
/// input model's response to a unit input during it, its free motion after. Put into the body
/// rows ([`input_col`]`(0, ·)`) of the tangent.
pub fn cog_input_tangent(kind: CogInputKind, t0_s: f64, dt_s: f64, k: usize, t: f64) -> Kin1 {
    let start = t0_s + k as f64 * dt_s;
    if t.is_nan() || t < start {
        return Kin1::default();
    }
    if t < start + dt_s {
        return cog_propagate(kind, Kin1::default(), 1.0, t - start);
    }
    // The knot state at the end of the interval, then free motion (`u = 0`; the acceleration
    // input's `a` is then 0).
    let knot = cog_propagate(kind, Kin1::default(), 1.0, dt_s);
    cog_propagate(kind, knot, 0.0, t - start - dt_s)
}
