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

use super::eom::{Eom, MassSums, mechanical_energy, saturate, sin_cos};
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
        saturate(self.p.saturation, t, s.t_min_nm, s.t_max_nm)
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
    /// Evaluated as [`derivative_row`](Self::derivative_row) of [`row`](Self::row)`(s)`: the
    /// same operations in the same order as with a precomputed row.
    #[inline]
    pub fn derivative(&self, s: &PlanarSample, x: &Vector4<f64>) -> (Vector4<f64>, u32) {
        self.derivative_row(&self.row(s), x)
    }

    /// The state-independent terms of (4.23)/(4.24) at one input sample: the mass sums of
    /// (4.14) ([`MassSums`], in the same order of operations), `m g`, `m̄(x² + z²) + Θ`, the
    /// feet's positions and velocities that enter (4.21)/(4.22) and the inputs of (4.20).
    #[inline]
    pub fn row(&self, s: &PlanarSample) -> ReducedRow {
        self.row_from(&MassSums::new(s, self.mb, self.p.foot_mass_kg), s)
    }

    /// [`row`](Self::row) with the mass sums of `s` given (e.g. by
    /// [`MassSums::with_body`] with the body's terms computed once).
    #[inline]
    pub fn row_from(&self, ms: &MassSums, s: &PlanarSample) -> ReducedRow {
        let foot = |k: &super::input::PlanarKin| [k.x, k.z, k.xd, k.zd];
        ReducedRow {
            feet: [foot(&s.feet[0]), foot(&s.feet[1])],
            m: ms.m,
            mg: ms.m * self.p.gravity_m_per_s2,
            mx: ms.mx,
            mz: ms.mz,
            mxd: ms.mxd,
            mzd: ms.mzd,
            mxdd: ms.mxdd,
            mzdd: ms.mzdd,
            m22: ms.mr2 + self.p.inertia_kg_m2,
            mrrd: ms.mrrd,
            mzx_xz: ms.mzx_xz,
            t_id_nm: s.t_id_nm,
            phi_d_rad: s.phi_d_rad,
            t_min_nm: s.t_min_nm,
            t_max_nm: s.t_max_nm,
        }
    }

    /// Updates `r`, the [`row`](Self::row) of a sample, to the row of `s`, a copy of that
    /// sample with only the feet's horizontal positions `x` and the moment range
    /// `[T_min, T_max]` changed (Problem A's footstep modification): rewrites the feet's `x`,
    /// the range and the four mass sums `x` enters (`m̄x`, `m̄(x² + z²)` and `M₂₂`, `m̄(xẋ + zż)`,
    /// `m̄(zẍ − xz̈)`) with the operations of [`MassSums::with_body`] from the body's terms `b`;
    /// the result is bitwise [`row`](Self::row)`(s)` (`blocks/tests/adaptation_problem_a.rs`).
    #[inline]
    pub fn update_row_feet_x(&self, r: &mut ReducedRow, b: &super::eom::MassSums, s: &PlanarSample) {
        let mf = self.p.foot_mass_kg;
        let (f1, f2) = (&s.feet[0], &s.feet[1]);
        let q = |k: &super::input::PlanarKin| (k.x * k.x + k.z * k.z, k.x * k.xd + k.z * k.zd, k.z * k.xdd - k.x * k.zdd);
        let (f12, f1d, f1x) = q(f1);
        let (f22, f2d, f2x) = q(f2);
        r.feet[0][0] = f1.x;
        r.feet[1][0] = f2.x;
        r.mx = b.mx + mf * (f1.x + f2.x);
        r.m22 = (b.mr2 + mf * (f12 + f22)) + self.p.inertia_kg_m2;
        r.mrrd = b.mrrd + mf * (f1d + f2d);
        r.mzx_xz = b.mzx_xz + mf * (f1x + f2x);
        r.t_min_nm = s.t_min_nm;
        r.t_max_nm = s.t_max_nm;
    }

    /// `ż_r = f_r(z_r, t)` of (4.24) from a precomputed [`row`](Self::row) and the
    /// closed-contact mask. The operations are those of (4.21)–(4.23) with `M`, `h` of (4.14)
    /// written out as in [`Eom::with_sin_cos`](super::eom::Eom::with_sin_cos) and
    /// [`Eom::accelerations`](super::eom::Eom::accelerations), in the same order (bitwise the
    /// same results; `blocks/tests/prediction_euler_grid.rs`).
    #[inline(always)]
    pub fn derivative_row(&self, r: &ReducedRow, x: &Vector4<f64>) -> (Vector4<f64>, u32) {
        let (z, phi, zd, phid) = (x[0], x[1], x[2], x[3]);
        let (sn, c) = sin_cos(phi);
        let (mut lz, mut lphi) = (0.0, 0.0);
        let mut mask = 0;
        let z0 = self.p.ground_height_m;
        for (i, &[fx, fz, fxd, fzd]) in r.feet.iter().enumerate() {
            // (4.21), (4.22) and the lever of `deformation`.
            let lever = -fx * c - fz * sn;
            let dz = z + (fz * c - fx * sn - z0);
            if dz < 0.0 {
                let dzd = zd + (phid * lever + (fzd * c - fxd * sn));
                let fi = -self.k * dz - self.d * dzd;
                if fi > 0.0 {
                    lz += fi;
                    lphi += fi * lever;
                    mask |= 1 << i;
                }
            }
        }
        if mask != 0 {
            // (4.20), as `stabilization_torque`.
            let t = r.t_id_nm + self.p.kp_nm_per_rad * (r.phi_d_rad - phi) - self.p.kd_nms_per_rad * phid;
            lphi += saturate(self.p.saturation, t, r.t_min_nm, r.t_max_nm);
        }
        // (4.14) as `Eom::with_sin_cos`, then `Eom::accelerations`.
        let g = self.p.gravity_m_per_s2;
        let a = r.mx * c + r.mz * sn;
        let inv_det = 1.0 / (r.m * r.m22 - a * a);
        let h1 = r.mg + r.mzdd * c - r.mxdd * sn - phid * phid * (r.mz * c - r.mx * sn) - 2.0 * phid * (r.mxd * c + r.mzd * sn);
        let h2 = r.mzx_xz + 2.0 * phid * r.mrrd - g * a;
        let m12 = -a;
        let (r1, r2) = (lz - h1, lphi - h2);
        let (zdd, phidd) = ((r.m22 * r1 - m12 * r2) * inv_det, (r.m * r2 - m12 * r1) * inv_det);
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
        ReducedSystem { model: self, input, rows: &[] }
    }

    /// [`system`](Self::system) with the rows of `input` precomputed in `rows`
    /// ([`ReducedRows::fill`]): the Euler loop on the input grid then reads them instead of
    /// recomputing the mass sums at every step. Rows that do not match the input (another
    /// length) are ignored.
    pub fn system_with_rows<'a>(&'a self, input: &'a PredictionInput, rows: &'a ReducedRows) -> ReducedSystem<'a> {
        let rows = if rows.rows.len() == input.samples.len() { &rows.rows[..] } else { &[] };
        ReducedSystem { model: self, input, rows }
    }
}

/// The state-independent terms of the reduced model at one input sample
/// ([`ReducedModel::row`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ReducedRow {
    /// `[x, z, ẋ, ż]` of each foot.
    pub feet: [[f64; 4]; 2],
    /// `m`, `m g` and the sums `m̄a` of (4.14) ([`MassSums`]).
    pub m: f64,
    pub mg: f64,
    pub mx: f64,
    pub mz: f64,
    pub mxd: f64,
    pub mzd: f64,
    pub mxdd: f64,
    pub mzdd: f64,
    /// `M₂₂ = m̄(x² + z²) + Θ`.
    pub m22: f64,
    pub mrrd: f64,
    pub mzx_xz: f64,
    /// Inputs of (4.20).
    pub t_id_nm: f64,
    pub phi_d_rad: f64,
    pub t_min_nm: f64,
    pub t_max_nm: f64,
}

/// [`ReducedRow`]s of every sample of a [`PredictionInput`], a reused buffer (thesis 6.4.1:
/// what does not depend on the state is evaluated for the horizon in advance).
#[derive(Clone, Debug, Default)]
pub struct ReducedRows {
    pub rows: Vec<ReducedRow>,
}

impl ReducedRows {
    pub fn with_capacity(n: usize) -> Self {
        ReducedRows { rows: Vec::with_capacity(n) }
    }

    /// The rows of `input`'s samples for `model` (no allocation once the capacity suffices).
    pub fn fill(&mut self, model: &ReducedModel, input: &PredictionInput) {
        self.rows.clear();
        self.rows.extend(input.samples.iter().map(|s| model.row(s)));
    }
}

/// [`ReducedModel`] + [`PredictionInput`] as an ODE.
pub struct ReducedSystem<'a> {
    pub model: &'a ReducedModel,
    pub input: &'a PredictionInput,
    /// Precomputed rows of `input` (empty: computed per step).
    pub rows: &'a [ReducedRow],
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
    #[inline(always)]
    fn eval_on_grid(&self, i: usize, _t_s: f64, x: &Vector4<f64>) -> (Vector4<f64>, u32) {
        match self.rows.get(i) {
            Some(r) => self.model.derivative_row(r, x),
            None => self.model.derivative_row(&self.model.row(&self.input.samples[i]), x),
        }
    }
}

/// The state-independent terms of the reduced model at one input sample with the body's
/// horizontal motion left open: Problem B (thesis 6.5.1, (6.35)) moves the body by the CoG
/// modification, `x_b + Δx_b`, `ẋ_b + Δẋ_b`, `ẍ_b + u`, which are state and input there.
/// [`ReducedModel::shifted_row`] completes it to the [`ReducedRow`] of the modified sample,
/// bitwise (the feet's sums, the body's `z` terms and every unshifted entry are computed once
/// per sample instead of once per evaluation).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BodyShiftRow {
    /// The row of the unmodified sample (its `mx`, `mxd`, `mxdd`, `m22`, `mrrd`, `mzx_xz` are
    /// replaced by [`ReducedModel::shifted_row`]).
    pub base: ReducedRow,
    /// The body's planned `[x, ẋ, ẍ, z, ż, z̈]`.
    pub body: [f64; 6],
    /// `z_b²` and `z_b ż_b` (the body's `z` parts of [`MassSums`]' quadratic terms).
    pub zz: f64,
    pub zzd: f64,
    /// The feet's parts of the shifted sums: `m_f (x_f1 + x_f2)`, the same of `ẋ` and `ẍ`,
    /// `m_f Σ (x² + z²)`, `m_f Σ (x ẋ + z ż)`, `m_f Σ (z ẍ − x z̈)` (as [`MassSums::with_body`]).
    pub fx: f64,
    pub fxd: f64,
    pub fxdd: f64,
    pub fr2: f64,
    pub frrd: f64,
    pub fzx: f64,
}

impl ReducedModel {
    /// The [`BodyShiftRow`] of sample `s`.
    #[inline]
    pub fn body_shift_row(&self, s: &PlanarSample) -> BodyShiftRow {
        let mf = self.p.foot_mass_kg;
        let (f1, f2) = (&s.feet[0], &s.feet[1]);
        // `quadratic_terms` of `eom`, per foot, in the same order of operations.
        let q = |k: &super::input::PlanarKin| (k.x * k.x + k.z * k.z, k.x * k.xd + k.z * k.zd, k.z * k.xdd - k.x * k.zdd);
        let (f12, f1d, f1x) = q(f1);
        let (f22, f2d, f2x) = q(f2);
        let b = &s.body;
        BodyShiftRow {
            base: self.row(s),
            body: [b.x, b.xd, b.xdd, b.z, b.zd, b.zdd],
            zz: b.z * b.z,
            zzd: b.z * b.zd,
            fx: mf * (f1.x + f2.x),
            fxd: mf * (f1.xd + f2.xd),
            fxdd: mf * (f1.xdd + f2.xdd),
            fr2: mf * (f12 + f22),
            frrd: mf * (f1d + f2d),
            fzx: mf * (f1x + f2x),
        }
    }

    /// The [`ReducedRow`] of the sample of `r` with the body moved by `Δx_b`, `Δẋ_b`, `Δẍ_b`
    /// (Problem B (6.35): the state's `Δx_b`, `Δẋ_b` and the input `u`): bitwise
    /// [`row`](Self::row) of the sample with `body.x += dx`, `body.xd += dxd`,
    /// `body.xdd += dxdd` (the operations of [`MassSums::body`](super::eom::MassSums::body),
    /// [`MassSums::with_body`] and [`row_from`](Self::row_from) on the entries `x_b` enters;
    /// `blocks/tests/adaptation_problem_b.rs`).
    #[inline(always)]
    pub fn shifted_row(&self, r: &BodyShiftRow, dx: f64, dxd: f64, dxdd: f64) -> ReducedRow {
        let mb = self.mb;
        let [bx, bxd, bxdd, bz, _, bzdd] = r.body;
        let (x, xd, xdd) = (bx + dx, bxd + dxd, bxdd + dxdd);
        let mut o = r.base;
        o.mx = mb * x + r.fx;
        o.mxd = mb * xd + r.fxd;
        o.mxdd = mb * xdd + r.fxdd;
        o.m22 = (mb * (x * x + r.zz) + r.fr2) + self.p.inertia_kg_m2;
        o.mrrd = mb * (x * xd + r.zzd) + r.frrd;
        o.mzx_xz = mb * (bz * xdd - x * bzdd) + r.fzx;
        o
    }
}
