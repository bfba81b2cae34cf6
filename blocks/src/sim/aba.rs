//! Floating-base articulated-body algorithm (ABA), Featherstone, *Rigid Body Dynamics
//! Algorithms* (2008, "RBDA"), Table 7.1, with the floating base of section 9.4: the base is a
//! 6-DoF "joint" whose velocity is the base twist in body coordinates, so its acceleration is
//! `a_0 = (I^A_0)^{-1} (τ_b − p^A_0)`.
//!
//! Equation solved: `(M(q) + H) ν̇ + h(q, ν) = τ + Σ J_iᵀ f_i`, where `H` collects the
//! *implicit* terms that the caller adds (see [`Aba::add_point_implicit`] and the `joint_extra`
//! diagonal of [`Aba::solve`]). Gravity `g` (world) is applied as a body force
//! `I_i [0; R_iᵀ g]` on every body (equivalent to RNEA's fictitious base acceleration).
//!
//! Usage per step: [`Aba::prepare`] (pass 1: transforms, world poses, velocities, rigid
//! inertias and bias forces), then any number of rounds of [`Aba::reset_local`] +
//! `add_*` + [`Aba::solve`] (passes 2 and 3). No call allocates.
//!
//! # Structured spatial transforms (RBDA section 2.8)
//!
//! The parent → child transform `X = [E 0; −E r× E]` (RBDA eq. 2.24) is kept as its rotation
//! `E` and translation `r` and applied directly, never as a dense 6 × 6 matrix:
//!
//! - pass 1 and 3, motion vectors: `X [ω; v] = [E ω; E (v − r × ω)]` (RBDA eq. 2.25);
//! - pass 2, force vectors back to the parent: `Xᵀ [n; f] = [Eᵀ n + r × Eᵀ f; Eᵀ f]`;
//! - pass 2, the articulated inertia `Xᵀ I^a X` by [`add_congruence`] (rotate the three
//!   3 × 3 blocks, then shift), symmetric by construction;
//! - the joint motion subspace `S_i = [a; 0]` (revolute) or `[0; a]` (prismatic) enters as
//!   the 3-vector `a`: `U_i = I^A_i S_i` reads three columns, `c_i = v_i × S_i q̇_i` is two
//!   cross products; the contact "added point mass" `Pᵀ Λ P` of [`Aba::add_point_implicit`]
//!   is written block by block.
//!
//! This is algebraically identical to the dense products (RBDA Table 7.1 as written) and
//! differs only by round-off: the dense implementation is kept in this module's tests as the
//! reference (≤ 1e-12 relative, tests `structured_passes_match_the_dense_reference` and
//! `crate::sim::simulator`'s one-second closed-loop comparison).

use super::SimError;
use crate::model::kinematics::joint_relative;
use crate::model::spatial::MotionVector;
use crate::model::{Configuration, FrameId, JointKind, Model};
use nalgebra::{DVector, Isometry3, Matrix3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};

/// The motion subspace of a 1-DoF joint in its body's coordinates: `S = [a; 0]` (revolute,
/// continuous) or `[0; a]` (prismatic) with the unit axis `a`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct JointAxis {
    revolute: bool,
    a: Vector3<f64>,
    /// A revolute joint about the coordinate axis `e_k` of a body whose tree rotation is the
    /// identity (all LOLA joints): `(k, a, b)` with `(a, b)` the rotated plane. Then
    /// `E = R_k(q)ᵀ` (exact zeros and one from `Rotation3::from_axis_angle`) is applied as a
    /// plane rotation: [`Planar`].
    planar: Option<Planar>,
}

/// The transform rotation `E = R_k(q)ᵀ` of a revolute joint about the coordinate axis `e_k`
/// (tree rotation identity): only the plane `(a, b) = (k + 1, k + 2) mod 3` turns, with
/// `c = E_aa = cos q`, `s = E_ab = sin q` read from the stored `E`. Algebraically identical to
/// the 3 × 3 products (≈ ½ the multiplications); tested against the dense reference.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Planar {
    k: usize,
    a: usize,
    b: usize,
}

impl Planar {
    #[inline(always)]
    fn cs(&self, e: &Matrix3<f64>) -> (f64, f64) {
        (e[(self.a, self.a)], e[(self.a, self.b)])
    }

    /// `E v`.
    #[inline(always)]
    fn mul(&self, c: f64, s: f64, v: &Vector3<f64>) -> Vector3<f64> {
        let mut o = *v;
        o[self.a] = c * v[self.a] + s * v[self.b];
        o[self.b] = c * v[self.b] - s * v[self.a];
        o
    }

    /// `Eᵀ v`.
    #[inline(always)]
    fn tr_mul(&self, c: f64, s: f64, v: &Vector3<f64>) -> Vector3<f64> {
        let mut o = *v;
        o[self.a] = c * v[self.a] - s * v[self.b];
        o[self.b] = s * v[self.a] + c * v[self.b];
        o
    }

    /// `Eᵀ M E` (rows, then columns of the plane).
    #[inline(always)]
    fn congruence(&self, c: f64, s: f64, m: &Matrix3<f64>) -> Matrix3<f64> {
        let (a, b) = (self.a, self.b);
        let mut t = *m;
        for j in 0..3 {
            let (x, y) = (m[(a, j)], m[(b, j)]);
            t[(a, j)] = c * x - s * y;
            t[(b, j)] = s * x + c * y;
        }
        let mut o = t;
        for i in 0..3 {
            let (x, y) = (t[(i, a)], t[(i, b)]);
            o[(i, a)] = c * x - s * y;
            o[(i, b)] = s * x + c * y;
        }
        o
    }
}

/// Work buffers of the ABA for one model.
#[derive(Clone, Debug)]
pub struct Aba {
    /// Gravity in world coordinates \[m/s²\].
    pub gravity: Vector3<f64>,
    /// Factor on every body's mass and inertia (model error of the simulated robot, e.g.
    /// 1.05 for `Δm = 5 %`); 1 by default.
    pub mass_scale: f64,
    axis: Vec<JointAxis>,
    /// `E` and `r` of the parent → body transform `[E 0; −E r× E]`.
    x_rot: Vec<Matrix3<f64>>,
    x_trans: Vec<Vector3<f64>>,
    rot: Vec<Matrix3<f64>>,
    pos: Vec<Vector3<f64>>,
    vel: Vec<Vector6<f64>>,
    c: Vec<Vector6<f64>>,
    /// Rigid-body inertias scaled by `i_rigid_scale` (constant in body coordinates; rebuilt
    /// by `prepare` only when [`Aba::mass_scale`] changes).
    i_rigid: Vec<Matrix6<f64>>,
    i_rigid_scale: f64,
    p_rigid: Vec<Vector6<f64>>,
    i_local: Vec<Matrix6<f64>>,
    p_local: Vec<Vector6<f64>>,
    ia: Vec<Matrix6<f64>>,
    pa: Vec<Vector6<f64>>,
    uu: Vec<Vector6<f64>>,
    d: Vec<f64>,
    u: Vec<f64>,
    acc: Vec<Vector6<f64>>,
    zero_extra: Vec<f64>,
    /// Subtree masses and first mass moments (world) for [`Aba::com_and_velocity`].
    subtree_mass: Vec<f64>,
    subtree_moment: Vec<Vector3<f64>>,
    n_joints: usize,
    /// Test reference: run the dense 6 × 6 implementation instead.
    #[cfg(test)]
    pub(crate) dense_reference: bool,
}

/// `Eᵀ S E` for a symmetric 3 × 3 `S` (6 distinct entries, mirrored: exactly symmetric).
#[inline(always)]
fn rotate_symmetric(e: &Matrix3<f64>, s: &Matrix3<f64>) -> Matrix3<f64> {
    let n = mul3(s, e);
    let mut out = Matrix3::zeros();
    for i in 0..3 {
        for j in i..3 {
            let x = e[(0, i)] * n[(0, j)] + e[(1, i)] * n[(1, j)] + e[(2, i)] * n[(2, j)];
            out[(i, j)] = x;
            out[(j, i)] = x;
        }
    }
    out
}

/// `a b` (3 × 3).
#[inline(always)]
fn mul3(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| a[(i, 0)] * b[(0, j)] + a[(i, 1)] * b[(1, j)] + a[(i, 2)] * b[(2, j)])
}

/// `aᵀ b` (3 × 3).
#[inline(always)]
fn tr_mul3(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| a[(0, i)] * b[(0, j)] + a[(1, i)] * b[(1, j)] + a[(2, i)] * b[(2, j)])
}

/// `a × b` written out (same operation order as nalgebra's `cross`).
#[inline(always)]
fn cross(a: &Vector3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x)
}

/// `out += Xᵀ I X` for the motion transform `X = [E 0; −E r× E]` (RBDA eq. 2.24) and a
/// symmetric 6 × 6 (articulated) inertia `I = [A B; Bᵀ C]` (RBDA Table 7.1, pass 2:
/// `I^A_λ += Xᵀ I^a X`). With `X = rot(E) xlt(r)`, `rot(E) = diag(E, E)`,
/// `xlt(r) = [1 0; −r× 1]`: first rotate, `A' = Eᵀ A E`, `B' = Eᵀ B E`, `C' = Eᵀ C E`, then
/// shift,
///
/// ```text
/// Xᵀ I X = [A' + r× B'ᵀ − T r×   T ;  Tᵀ   C'],   T = B' + r× C'.
/// ```
///
/// Row `i` of `T r×` is `−(r × T_i)ᵀ` and column `j` of `r× B'ᵀ` is `r × B'_j` (`T_i`, `B'_j`
/// rows), so the upper-left block is `A'_ij + (r × B'_j)_i + (r × T_i)_j`; only its upper
/// triangle is computed and mirrored (the result is exactly symmetric). About 170
/// multiplications instead of the 432 of two dense 6 × 6 products.
#[inline(always)]
fn add_congruence(e: &Matrix3<f64>, r: &Vector3<f64>, i: &Matrix6<f64>, out: &mut Matrix6<f64>) {
    let a = Matrix3::from_fn(|p, q| i[(p, q)]);
    let b = Matrix3::from_fn(|p, q| i[(p, 3 + q)]);
    let c = Matrix3::from_fn(|p, q| i[(3 + p, 3 + q)]);
    add_shifted(&rotate_symmetric(e, &a), &tr_mul3(e, &mul3(&b, e)), &rotate_symmetric(e, &c), r, out);
}

/// [`add_congruence`] for a plane rotation `E` ([`Planar`]).
#[inline(always)]
fn add_congruence_planar(pl: &Planar, e: &Matrix3<f64>, r: &Vector3<f64>, i: &Matrix6<f64>, out: &mut Matrix6<f64>) {
    let (cs, sn) = pl.cs(e);
    let a = Matrix3::from_fn(|p, q| i[(p, q)]);
    let b = Matrix3::from_fn(|p, q| i[(p, 3 + q)]);
    let c = Matrix3::from_fn(|p, q| i[(3 + p, 3 + q)]);
    let sym = |m: Matrix3<f64>| Matrix3::from_fn(|p, q| if p <= q { m[(p, q)] } else { m[(q, p)] });
    add_shifted(&sym(pl.congruence(cs, sn, &a)), &pl.congruence(cs, sn, &b), &sym(pl.congruence(cs, sn, &c)), r, out);
}

/// The shift part of [`add_congruence`]: `out += [A' + r× B'ᵀ − T r×  T; Tᵀ  C']` for the
/// rotated blocks (`A'`, `C'` symmetric).
#[inline(always)]
fn add_shifted(a1: &Matrix3<f64>, b1: &Matrix3<f64>, c1: &Matrix3<f64>, r: &Vector3<f64>, out: &mut Matrix6<f64>) {
    // T = B' + r× C' (row p of r× C' is a combination of the rows of C').
    let t = Matrix3::from_fn(|p, q| {
        let rxc = match p {
            0 => r.y * c1[(2, q)] - r.z * c1[(1, q)],
            1 => r.z * c1[(0, q)] - r.x * c1[(2, q)],
            _ => r.x * c1[(1, q)] - r.y * c1[(0, q)],
        };
        b1[(p, q)] + rxc
    });
    let rb = [
        cross(r, &Vector3::new(b1[(0, 0)], b1[(0, 1)], b1[(0, 2)])),
        cross(r, &Vector3::new(b1[(1, 0)], b1[(1, 1)], b1[(1, 2)])),
        cross(r, &Vector3::new(b1[(2, 0)], b1[(2, 1)], b1[(2, 2)])),
    ];
    let rt = [
        cross(r, &Vector3::new(t[(0, 0)], t[(0, 1)], t[(0, 2)])),
        cross(r, &Vector3::new(t[(1, 0)], t[(1, 1)], t[(1, 2)])),
        cross(r, &Vector3::new(t[(2, 0)], t[(2, 1)], t[(2, 2)])),
    ];
    for p in 0..3 {
        for q in p..3 {
            let x = a1[(p, q)] + rb[q][p] + rt[p][q];
            out[(p, q)] += x;
            if q != p {
                out[(q, p)] += x;
            }
        }
    }
    for p in 0..3 {
        for q in 0..3 {
            out[(p, 3 + q)] += t[(p, q)];
            out[(3 + q, p)] += t[(p, q)];
        }
    }
    for p in 0..3 {
        for q in p..3 {
            out[(3 + p, 3 + q)] += c1[(p, q)];
            if q != p {
                out[(3 + q, 3 + p)] += c1[(p, q)];
            }
        }
    }
}

/// `X m = [E ω; E (v − r × ω)]` (RBDA eq. 2.25) for `m = [ω; v]`.
#[inline(always)]
fn apply_motion(e: &Matrix3<f64>, r: &Vector3<f64>, m: &Vector6<f64>) -> Vector6<f64> {
    let w = Vector3::new(m[0], m[1], m[2]);
    let v = Vector3::new(m[3], m[4], m[5]) - cross(r, &w);
    let ew = e * w;
    let ev = e * v;
    Vector6::new(ew.x, ew.y, ew.z, ev.x, ev.y, ev.z)
}

/// [`apply_motion`] for a plane rotation `E` ([`Planar`]).
#[inline(always)]
fn apply_motion_planar(pl: &Planar, e: &Matrix3<f64>, r: &Vector3<f64>, m: &Vector6<f64>) -> Vector6<f64> {
    let (c, s) = pl.cs(e);
    let w = Vector3::new(m[0], m[1], m[2]);
    let v = Vector3::new(m[3], m[4], m[5]) - cross(r, &w);
    let ew = pl.mul(c, s, &w);
    let ev = pl.mul(c, s, &v);
    Vector6::new(ew.x, ew.y, ew.z, ev.x, ev.y, ev.z)
}

/// [`apply_transpose_force`] for a plane rotation `E` ([`Planar`]).
#[inline(always)]
fn apply_transpose_force_planar(pl: &Planar, e: &Matrix3<f64>, r: &Vector3<f64>, f: &Vector6<f64>) -> Vector6<f64> {
    let (c, s) = pl.cs(e);
    let lin = pl.tr_mul(c, s, &Vector3::new(f[3], f[4], f[5]));
    let ang = pl.tr_mul(c, s, &Vector3::new(f[0], f[1], f[2])) + cross(r, &lin);
    Vector6::new(ang.x, ang.y, ang.z, lin.x, lin.y, lin.z)
}

/// `Xᵀ f = [Eᵀ n + r × Eᵀ f; Eᵀ f]` for `f = [n; f]` (the force back to the parent).
#[inline(always)]
fn apply_transpose_force(e: &Matrix3<f64>, r: &Vector3<f64>, f: &Vector6<f64>) -> Vector6<f64> {
    let lin = e.tr_mul(&Vector3::new(f[3], f[4], f[5]));
    let ang = e.tr_mul(&Vector3::new(f[0], f[1], f[2])) + cross(r, &lin);
    Vector6::new(ang.x, ang.y, ang.z, lin.x, lin.y, lin.z)
}

impl JointAxis {
    /// `Sᵀ x`.
    #[inline(always)]
    fn dot(&self, x: &Vector6<f64>) -> f64 {
        let o = if self.revolute { 0 } else { 3 };
        self.a.x * x[o] + self.a.y * x[o + 1] + self.a.z * x[o + 2]
    }

    /// `I S` for a 6 × 6 `I`.
    #[inline(always)]
    fn column(&self, i: &Matrix6<f64>) -> Vector6<f64> {
        let o = if self.revolute { 0 } else { 3 };
        Vector6::from_fn(|r, _| i[(r, o)] * self.a.x + i[(r, o + 1)] * self.a.y + i[(r, o + 2)] * self.a.z)
    }

    /// `S` as a 6-vector.
    #[cfg(test)]
    fn to_vector6(self) -> Vector6<f64> {
        let a = self.a;
        if self.revolute { Vector6::new(a.x, a.y, a.z, 0.0, 0.0, 0.0) } else { Vector6::new(0.0, 0.0, 0.0, a.x, a.y, a.z) }
    }
}

impl Aba {
    /// Buffers for `model`, gravity `[0, 0, −9.81]`.
    pub fn new(model: &Model) -> Self {
        let nb = model.bodies().len();
        let axis = (0..nb)
            .map(|i| {
                if i == 0 {
                    return JointAxis { revolute: true, a: Vector3::zeros(), planar: None };
                }
                let j = &model.joints()[i - 1];
                let a = j.axis.into_inner();
                match j.kind {
                    JointKind::Revolute | JointKind::Continuous => {
                        let k = (0..3).find(|&k| a == Vector3::ith(k, 1.0));
                        let planar = k.filter(|_| model.bodies()[i].tree_rot == Matrix3::identity()).map(|k| Planar {
                            k,
                            a: (k + 1) % 3,
                            b: (k + 2) % 3,
                        });
                        JointAxis { revolute: true, a, planar }
                    }
                    JointKind::Prismatic => JointAxis { revolute: false, a, planar: None },
                }
            })
            .collect();
        Self {
            gravity: Vector3::new(0.0, 0.0, -crate::model::GRAVITY),
            mass_scale: 1.0,
            axis,
            x_rot: vec![Matrix3::identity(); nb],
            x_trans: vec![Vector3::zeros(); nb],
            rot: vec![Matrix3::identity(); nb],
            pos: vec![Vector3::zeros(); nb],
            vel: vec![Vector6::zeros(); nb],
            c: vec![Vector6::zeros(); nb],
            i_rigid: model.bodies().iter().map(|b| b.inertia.to_matrix() * 1.0).collect(),
            i_rigid_scale: 1.0,
            p_rigid: vec![Vector6::zeros(); nb],
            i_local: vec![Matrix6::zeros(); nb],
            p_local: vec![Vector6::zeros(); nb],
            ia: vec![Matrix6::zeros(); nb],
            pa: vec![Vector6::zeros(); nb],
            uu: vec![Vector6::zeros(); nb],
            d: vec![0.0; nb],
            u: vec![0.0; nb],
            acc: vec![Vector6::zeros(); nb],
            zero_extra: vec![0.0; model.n_joints()],
            subtree_mass: vec![0.0; nb],
            subtree_moment: vec![Vector3::zeros(); nb],
            n_joints: model.n_joints(),
            #[cfg(test)]
            dense_reference: false,
        }
    }

    fn check(&self, model: &Model, q: &Configuration, nu: &DVector<f64>) -> Result<(), SimError> {
        q.check(model)?;
        if self.n_joints != model.n_joints() || self.axis.len() != model.bodies().len() {
            return Err(SimError::Dimension {
                what: "Aba buffers (made for another model)",
                expected: model.n_joints(),
                found: self.n_joints,
            });
        }
        if nu.len() != model.nv() {
            return Err(SimError::Dimension { what: "generalized velocity", expected: model.nv(), found: nu.len() });
        }
        Ok(())
    }

    /// The rigid inertias `I_i` scaled by [`Aba::mass_scale`] (rebuilt only when it changed).
    fn scale_rigid_inertias(&mut self, model: &Model) {
        if self.i_rigid_scale != self.mass_scale {
            for (i, b) in self.i_rigid.iter_mut().zip(model.bodies()) {
                *i = b.inertia.to_matrix() * self.mass_scale;
            }
            self.i_rigid_scale = self.mass_scale;
        }
    }

    /// Pass 1 (RBDA Table 7.1, first loop): body transforms and world poses, body velocities
    /// `v_i = X_i v_λ(i) + S_i q̇_i` and velocity-product accelerations `c_i = v_i × S_i q̇_i`,
    /// rigid inertias `I_i` and bias forces `p_i = v_i ×* I_i v_i − I_i [0; R_iᵀ g]` (`I_i`
    /// scaled by [`Aba::mass_scale`]). Also resets the local terms.
    pub fn prepare(&mut self, model: &Model, q: &Configuration, nu: &DVector<f64>) -> Result<(), SimError> {
        self.check(model, q, nu)?;
        self.scale_rigid_inertias(model);
        #[cfg(test)]
        if self.dense_reference {
            reference::prepare(self, model, q, nu);
            return Ok(());
        }
        let bodies = model.bodies();
        self.rot[0] = q.base_orientation.to_rotation_matrix().into_inner();
        self.pos[0] = q.base_position;
        self.vel[0] = Vector6::new(nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]);
        self.c[0] = Vector6::zeros();
        let scale = self.mass_scale;
        for i in 0..bodies.len() {
            if i > 0 {
                let p = bodies[i].parent.map_or(0, |b| b.index());
                let (r, t) = joint_relative(model, i, q.joints[i - 1]);
                let e = r.transpose();
                self.pos[i] = self.pos[p] + self.rot[p] * t;
                self.rot[i] = self.rot[p] * r;
                // v = X v_λ + S q̇ (RBDA eq. 2.25 for X), c = v × S q̇ (RBDA eq. 2.31).
                let ax = self.axis[i];
                let mut v = match &ax.planar {
                    Some(pl) => apply_motion_planar(pl, &e, &t, &self.vel[p]),
                    None => apply_motion(&e, &t, &self.vel[p]),
                };
                let sq = ax.a * nu[6 + i - 1];
                let w = Vector3::new(v[0], v[1], v[2]);
                let lin = Vector3::new(v[3], v[4], v[5]);
                let c = if ax.revolute {
                    let w = w + sq;
                    v[0] = w.x;
                    v[1] = w.y;
                    v[2] = w.z;
                    let (ca, cl) = (cross(&w, &sq), cross(&lin, &sq));
                    Vector6::new(ca.x, ca.y, ca.z, cl.x, cl.y, cl.z)
                } else {
                    let lin = lin + sq;
                    v[3] = lin.x;
                    v[4] = lin.y;
                    v[5] = lin.z;
                    let cl = cross(&w, &sq);
                    Vector6::new(0.0, 0.0, 0.0, cl.x, cl.y, cl.z)
                };
                self.x_rot[i] = e;
                self.x_trans[i] = t;
                self.c[i] = c;
                self.vel[i] = v;
            }
            let inertia = &bodies[i].inertia;
            let v = MotionVector::from_vector6(&self.vel[i]);
            let gyro = v.cross_force(&inertia.mul_motion(&v)).to_vector6() * scale;
            // I [0; g_b] = [h× g_b; m g_b] (RBDA eq. 2.63), with h and m scaled.
            let gb = self.rot[i].tr_mul(&self.gravity);
            let hg = cross(&(inertia.h * scale), &gb);
            let mg = gb * (inertia.mass * scale);
            self.p_rigid[i] = gyro - Vector6::new(hg.x, hg.y, hg.z, mg.x, mg.y, mg.z);
        }
        self.reset_local();
        Ok(())
    }

    /// Drops all added forces and implicit terms (back to the state right after `prepare`).
    pub fn reset_local(&mut self) {
        self.i_local.copy_from_slice(&self.i_rigid);
        self.p_local.copy_from_slice(&self.p_rigid);
    }

    fn body(&self, b: usize) -> Result<usize, SimError> {
        if b < self.axis.len() {
            Ok(b)
        } else {
            Err(SimError::Dimension { what: "body index (bodies of the model)", expected: self.axis.len(), found: b })
        }
    }

    /// World rotation of body `b` (after `prepare`).
    pub fn body_rotation(&self, b: usize) -> Result<&Matrix3<f64>, SimError> {
        Ok(&self.rot[self.body(b)?])
    }

    /// World position of body `b`'s origin (after `prepare`).
    pub fn body_position(&self, b: usize) -> Result<&Vector3<f64>, SimError> {
        Ok(&self.pos[self.body(b)?])
    }

    /// Spatial velocity of body `b` in body coordinates `[ω; v_O]` (after `prepare`).
    pub fn body_velocity(&self, b: usize) -> Result<&Vector6<f64>, SimError> {
        Ok(&self.vel[self.body(b)?])
    }

    /// World pose of frame `f` (after `prepare`), the same formula as
    /// [`crate::model::Kinematics::frame_pose`] (body pose from its rotation matrix and
    /// position, times the frame's placement) on the same body rotations and positions: equal
    /// bit for bit (test `frame_pose_and_com_match_the_kinematics`).
    pub fn frame_pose(&self, model: &Model, f: FrameId) -> Result<Isometry3<f64>, SimError> {
        let Some(frame) = model.frames().get(f.index()) else {
            return Err(SimError::Dimension { what: "frame id (frames of the model)", expected: model.frames().len(), found: f.index() });
        };
        let b = self.body(frame.body.index())?;
        let rot = nalgebra::Rotation3::from_matrix_unchecked(self.rot[b]);
        let pose = Isometry3::from_parts(Translation3::from(self.pos[b]), UnitQuaternion::from_rotation_matrix(&rot));
        Ok(pose * frame.placement)
    }

    /// Centre of gravity `c = Σ m_i c_i / m` and its velocity `ċ = Σ R_i (m_i v_i + ω_i × h_i) / m`
    /// (world; `h_i = m_i c_i` the first mass moment in body coordinates, `[ω_i; v_i]` the body
    /// velocity) with the model's (unscaled) masses, after `prepare`. The CoG sums the subtrees
    /// in the order of [`crate::model::Kinematics::com`] (equal bit for bit); the velocity
    /// equals `J_G ν` of [`crate::model::Kinematics::com_jacobian`] up to round-off (≤ 1e-12
    /// relative, test `frame_pose_and_com_match_the_kinematics`) without forming `J_G`.
    pub fn com_and_velocity(&mut self, model: &Model) -> (Vector3<f64>, Vector3<f64>) {
        let bodies = model.bodies();
        let mut momentum = Vector3::zeros();
        for (i, body) in bodies.iter().enumerate() {
            let inertia = &body.inertia;
            self.subtree_mass[i] = inertia.mass;
            self.subtree_moment[i] = self.pos[i] * inertia.mass + self.rot[i] * inertia.h;
            let v = &self.vel[i];
            let w = Vector3::new(v[0], v[1], v[2]);
            let lin = Vector3::new(v[3], v[4], v[5]);
            momentum += self.rot[i] * (lin * inertia.mass + cross(&w, &inertia.h));
        }
        for i in (1..bodies.len()).rev() {
            let p = bodies[i].parent.map_or(0, |b| b.index());
            self.subtree_mass[p] += self.subtree_mass[i];
            let m = self.subtree_moment[i];
            self.subtree_moment[p] += m;
        }
        let m = self.subtree_mass[0];
        (self.subtree_moment[0] / m, momentum / m)
    }

    /// World position of the point with body coordinates `r` on body `b`.
    pub fn point_position(&self, b: usize, r: &Vector3<f64>) -> Result<Vector3<f64>, SimError> {
        let b = self.body(b)?;
        Ok(self.pos[b] + self.rot[b] * r)
    }

    /// World velocity of the point with body coordinates `r` on body `b`.
    pub fn point_velocity(&self, b: usize, r: &Vector3<f64>) -> Result<Vector3<f64>, SimError> {
        let v = &self.vel[self.body(b)?];
        let w = Vector3::new(v[0], v[1], v[2]);
        let vo = Vector3::new(v[3], v[4], v[5]);
        Ok(self.rot[b] * (vo + w.cross(r)))
    }

    /// World classical acceleration of the point `r` (body coordinates) of body `b`, from the
    /// last [`Aba::solve`]: `R (a_O + α × r + ω × v_p)`.
    pub fn point_acceleration(&self, b: usize, r: &Vector3<f64>) -> Result<Vector3<f64>, SimError> {
        let v = &self.vel[self.body(b)?];
        let a = &self.acc[b];
        let w = Vector3::new(v[0], v[1], v[2]);
        let vp = Vector3::new(v[3], v[4], v[5]) + w.cross(r);
        let alpha = Vector3::new(a[0], a[1], a[2]);
        Ok(self.rot[b] * (Vector3::new(a[3], a[4], a[5]) + alpha.cross(r) + w.cross(&vp)))
    }

    /// Adds a spatial force `f = [n_O; f]` on body `b`, in body coordinates about its origin.
    pub fn add_body_force(&mut self, b: usize, f: &Vector6<f64>) -> Result<(), SimError> {
        let b = self.body(b)?;
        self.p_local[b] -= f;
        Ok(())
    }

    /// Adds a force acting at the point `r` (body coordinates) of body `b` that depends
    /// linearly on the point's classical acceleration `a_p` (world): `F = F0 − Λ a_p`, with
    /// `F0` and the symmetric positive semi-definite `Λ` in world coordinates.
    ///
    /// In body coordinates `a_p = P a_b + ω × v_p` with `P = [−r×, 1]` (3 × 6), `a_b` the
    /// spatial acceleration of the body and `v_p = v_O + ω × r`. The body force `Pᵀ F` then
    /// contributes `Pᵀ Λ P` to the body's inertia (an anisotropic "added point mass") and
    /// `Pᵀ (Λ (ω × v_p) − F0)` to its bias force — exactly as a point-mass body would.
    /// Block by block (`Pᵀ = [r×; 1]`, `Λ_b = Rᵀ Λ R`, `M = r× Λ_b`):
    /// `Pᵀ Λ_b P = [−M r×  M; Mᵀ  Λ_b]` and `Pᵀ w = [r × w; w]`.
    pub fn add_point_implicit(
        &mut self,
        b: usize,
        r: &Vector3<f64>,
        f0_world: &Vector3<f64>,
        lambda_world: &Matrix3<f64>,
    ) -> Result<(), SimError> {
        let b = self.body(b)?;
        #[cfg(test)]
        if self.dense_reference {
            reference::add_point_implicit(self, b, r, f0_world, lambda_world);
            return Ok(());
        }
        let rot = &self.rot[b];
        let f0 = rot.tr_mul(f0_world);
        let lam = rotate_symmetric(rot, lambda_world);
        let v = &self.vel[b];
        let w = Vector3::new(v[0], v[1], v[2]);
        let vp = Vector3::new(v[3], v[4], v[5]) + cross(&w, r);
        // M = r× Λ_b: row p of r× combines the rows of Λ_b.
        let m = Matrix3::from_fn(|p, q| match p {
            0 => r.y * lam[(2, q)] - r.z * lam[(1, q)],
            1 => r.z * lam[(0, q)] - r.x * lam[(2, q)],
            _ => r.x * lam[(1, q)] - r.y * lam[(0, q)],
        });
        let il = &mut self.i_local[b];
        // −M r×: row p is (r × M_p)ᵀ (M_p the rows of M); symmetric, upper triangle mirrored.
        let rm = [
            cross(r, &Vector3::new(m[(0, 0)], m[(0, 1)], m[(0, 2)])),
            cross(r, &Vector3::new(m[(1, 0)], m[(1, 1)], m[(1, 2)])),
            cross(r, &Vector3::new(m[(2, 0)], m[(2, 1)], m[(2, 2)])),
        ];
        for p in 0..3 {
            for q in p..3 {
                il[(p, q)] += rm[p][q];
                if q != p {
                    il[(q, p)] += rm[p][q];
                }
                il[(3 + p, 3 + q)] += lam[(p, q)];
                if q != p {
                    il[(3 + q, 3 + p)] += lam[(p, q)];
                }
            }
            for q in 0..3 {
                il[(p, 3 + q)] += m[(p, q)];
                il[(3 + q, p)] += m[(p, q)];
            }
        }
        let wv = lam * cross(&w, &vp) - f0;
        let rw = cross(r, &wv);
        let pl = &mut self.p_local[b];
        pl[0] += rw.x;
        pl[1] += rw.y;
        pl[2] += rw.z;
        pl[3] += wv.x;
        pl[4] += wv.y;
        pl[5] += wv.z;
        Ok(())
    }

    /// Passes 2 and 3 (RBDA Table 7.1): articulated inertias `I^A_i`, `U_i = I^A_i S_i`,
    /// `D_i = S_iᵀ U_i + joint_extra_i`, `u_i = τ_i − S_iᵀ p^A_i`, then the accelerations.
    /// `tau` has length `6 + n`: the base wrench (body coordinates, about the base origin)
    /// followed by the joint torques. `joint_extra` (length `n`) is added to `D_i`: reflected
    /// motor inertia and the implicit servo terms. Writes `ν̇` into `nudot`.
    pub fn solve(&mut self, model: &Model, tau: &DVector<f64>, joint_extra: &[f64], nudot: &mut DVector<f64>) -> Result<(), SimError> {
        let nv = model.nv();
        let nb = model.bodies().len();
        if tau.len() != nv {
            return Err(SimError::Dimension { what: "generalized force", expected: nv, found: tau.len() });
        }
        if nudot.len() != nv {
            return Err(SimError::Dimension { what: "generalized acceleration (output)", expected: nv, found: nudot.len() });
        }
        if joint_extra.len() != self.n_joints || nb != self.axis.len() {
            return Err(SimError::Dimension { what: "joint-space extra inertia", expected: self.n_joints, found: joint_extra.len() });
        }
        #[cfg(test)]
        if self.dense_reference {
            return reference::solve(self, model, tau, joint_extra, nudot);
        }
        self.ia.copy_from_slice(&self.i_local);
        self.pa.copy_from_slice(&self.p_local);
        let bodies = model.bodies();
        for i in (1..nb).rev() {
            let ax = self.axis[i];
            // S = e_k: U is column k, D and u read entry k (the same values as the products).
            let (uu, d, u) = match &ax.planar {
                Some(pl) => {
                    let uu = Vector6::from_fn(|r, _| self.ia[i][(r, pl.k)]);
                    (uu, uu[pl.k] + joint_extra[i - 1], tau[6 + i - 1] - self.pa[i][pl.k])
                }
                None => {
                    let uu = ax.column(&self.ia[i]);
                    (uu, ax.dot(&uu) + joint_extra[i - 1], tau[6 + i - 1] - ax.dot(&self.pa[i]))
                }
            };
            if !(d > 0.0 && d.is_finite()) {
                return Err(SimError::Singular { what: model.joints()[i - 1].name.clone() });
            }
            // `I^A − U Uᵀ / D` with one division per body instead of 36: `(U Uᵀ) D⁻¹` is
            // exactly symmetric like `U Uᵀ / D` and equal to it up to one rounding per entry
            // (test `one_reciprocal_per_body_matches_the_division_per_entry`).
            let inv_d = 1.0 / d;
            let mut ia = self.ia[i];
            for col in 0..6 {
                for row in col..6 {
                    let x = ia[(row, col)] - uu[row] * uu[col] * inv_d;
                    ia[(row, col)] = x;
                    ia[(col, row)] = x;
                }
            }
            let pa = self.pa[i] + ia * self.c[i] + uu * (u / d);
            let p = bodies[i].parent.map_or(0, |b| b.index());
            match &ax.planar {
                Some(pl) => {
                    add_congruence_planar(pl, &self.x_rot[i], &self.x_trans[i], &ia, &mut self.ia[p]);
                    self.pa[p] += apply_transpose_force_planar(pl, &self.x_rot[i], &self.x_trans[i], &pa);
                }
                None => {
                    add_congruence(&self.x_rot[i], &self.x_trans[i], &ia, &mut self.ia[p]);
                    self.pa[p] += apply_transpose_force(&self.x_rot[i], &self.x_trans[i], &pa);
                }
            }
            self.uu[i] = uu;
            self.d[i] = d;
            self.u[i] = u;
        }
        let rhs = Vector6::new(tau[0], tau[1], tau[2], tau[3], tau[4], tau[5]) - self.pa[0];
        let chol = nalgebra::Cholesky::new(self.ia[0]).ok_or_else(|| SimError::Singular { what: bodies[0].name.clone() })?;
        self.acc[0] = chol.solve(&rhs);
        for r in 0..6 {
            nudot[r] = self.acc[0][r];
        }
        for i in 1..nb {
            let p = bodies[i].parent.map_or(0, |b| b.index());
            let ax = self.axis[i];
            let a = match &ax.planar {
                Some(pl) => apply_motion_planar(pl, &self.x_rot[i], &self.x_trans[i], &self.acc[p]),
                None => apply_motion(&self.x_rot[i], &self.x_trans[i], &self.acc[p]),
            } + self.c[i];
            let qdd = (self.u[i] - self.uu[i].dot(&a)) / self.d[i];
            let mut acc = a;
            let o = if ax.revolute { 0 } else { 3 };
            acc[o] += ax.a.x * qdd;
            acc[o + 1] += ax.a.y * qdd;
            acc[o + 2] += ax.a.z * qdd;
            self.acc[i] = acc;
            nudot[6 + i - 1] = qdd;
        }
        Ok(())
    }

    /// One-shot forward dynamics `ν̇ = FD(q, ν, τ, f_ext)` of the plain multibody (no implicit
    /// terms): `f_ext[b]` is a spatial force on body `b` (body coordinates, about the body
    /// origin); `f_ext` may be empty.
    pub fn forward_dynamics(
        &mut self,
        model: &Model,
        q: &Configuration,
        nu: &DVector<f64>,
        tau: &DVector<f64>,
        f_ext: &[Vector6<f64>],
        nudot: &mut DVector<f64>,
    ) -> Result<(), SimError> {
        self.prepare(model, q, nu)?;
        if !f_ext.is_empty() {
            if f_ext.len() != self.axis.len() {
                return Err(SimError::Dimension { what: "external body forces", expected: self.axis.len(), found: f_ext.len() });
            }
            for (b, f) in f_ext.iter().enumerate() {
                self.add_body_force(b, f)?;
            }
        }
        let zero = std::mem::take(&mut self.zero_extra);
        let result = self.solve(model, tau, &zero, nudot);
        self.zero_extra = zero;
        result
    }

    /// Total spatial momentum `(L, P)` about the world origin in world coordinates, from the
    /// velocities of the last `prepare` (rigid bodies only; motor rotors are not included).
    pub fn world_momentum(&self) -> (Vector3<f64>, Vector3<f64>) {
        let mut l = Vector3::zeros();
        let mut p = Vector3::zeros();
        for i in 0..self.axis.len() {
            let h = self.i_rigid[i] * self.vel[i];
            let pw = self.rot[i] * Vector3::new(h[3], h[4], h[5]);
            let lw = self.rot[i] * Vector3::new(h[0], h[1], h[2]) + self.pos[i].cross(&pw);
            l += lw;
            p += pw;
        }
        (l, p)
    }

    /// Kinetic energy `½ Σ v_iᵀ I_i v_i` of the rigid bodies (last `prepare`).
    pub fn kinetic_energy(&self) -> f64 {
        (0..self.axis.len()).map(|i| 0.5 * self.vel[i].dot(&(self.i_rigid[i] * self.vel[i]))).sum()
    }

    /// Potential energy `−Σ m_i gᵀ c_i` (world CoMs; last `prepare`).
    pub fn potential_energy(&self, model: &Model) -> f64 {
        let mut e = 0.0;
        for (i, b) in model.bodies().iter().enumerate() {
            let c = self.pos[i] + self.rot[i] * b.inertia.com();
            e -= self.mass_scale * b.inertia.mass * self.gravity.dot(&c);
        }
        e
    }
}

/// The dense implementation (RBDA Table 7.1 with 6 × 6 matrices `X`, `Xᵀ I X`, `Pᵀ Λ P`),
/// exactly the code before the structured transforms: the tests' reference.
#[cfg(test)]
pub(crate) mod reference {
    use super::*;
    use crate::model::spatial::{SpatialTransform, skew};
    use nalgebra::Matrix3x6;

    fn mv(v: &Vector6<f64>) -> MotionVector {
        MotionVector::from_vector6(v)
    }

    fn x_up(aba: &Aba, i: usize) -> Matrix6<f64> {
        SpatialTransform::new(aba.x_rot[i], aba.x_trans[i]).to_matrix()
    }

    /// The previous `congruence`: dense 3 × 3 block products.
    pub(crate) fn congruence(e: &Matrix3<f64>, r: &Vector3<f64>, i: &Matrix6<f64>) -> Matrix6<f64> {
        let a = i.fixed_view::<3, 3>(0, 0).into_owned();
        let b = i.fixed_view::<3, 3>(0, 3).into_owned();
        let c = i.fixed_view::<3, 3>(3, 3).into_owned();
        let et = e.transpose();
        let a1 = et * a * e;
        let b1 = et * b * e;
        let c1 = et * c * e;
        let rx = skew(r);
        let t = b1 + rx * c1;
        let tl = a1 + rx * b1.transpose() - t * rx;
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&tl);
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&t);
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&t.transpose());
        out.fixed_view_mut::<3, 3>(3, 3).copy_from(&c1);
        out
    }

    pub(crate) fn prepare(aba: &mut Aba, model: &Model, q: &Configuration, nu: &DVector<f64>) {
        let bodies = model.bodies();
        aba.rot[0] = q.base_orientation.to_rotation_matrix().into_inner();
        aba.pos[0] = q.base_position;
        aba.vel[0] = Vector6::new(nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]);
        aba.c[0] = Vector6::zeros();
        for i in 0..bodies.len() {
            if i > 0 {
                let p = bodies[i].parent.map_or(0, |b| b.index());
                let (r, t) = joint_relative(model, i, q.joints[i - 1]);
                aba.x_rot[i] = r.transpose();
                aba.x_trans[i] = t;
                let x = x_up(aba, i);
                aba.pos[i] = aba.pos[p] + aba.rot[p] * t;
                aba.rot[i] = aba.rot[p] * r;
                let vj = aba.axis[i].to_vector6() * nu[6 + i - 1];
                let v = x * aba.vel[p] + vj;
                aba.c[i] = mv(&v).cross_motion(&mv(&vj)).to_vector6();
                aba.vel[i] = v;
            }
            let inertia = &bodies[i].inertia;
            let im = inertia.to_matrix() * aba.mass_scale;
            let v = mv(&aba.vel[i]);
            let gyro = v.cross_force(&inertia.mul_motion(&v)).to_vector6() * aba.mass_scale;
            let gb = aba.rot[i].tr_mul(&aba.gravity);
            let fg = im * Vector6::new(0.0, 0.0, 0.0, gb.x, gb.y, gb.z);
            aba.i_rigid[i] = im;
            aba.p_rigid[i] = gyro - fg;
        }
        aba.reset_local();
    }

    pub(crate) fn add_point_implicit(aba: &mut Aba, b: usize, r: &Vector3<f64>, f0_world: &Vector3<f64>, lambda_world: &Matrix3<f64>) {
        let rot = &aba.rot[b];
        let f0 = rot.tr_mul(f0_world);
        let lam = rot.tr_mul(&(lambda_world * rot));
        let v = &aba.vel[b];
        let w = Vector3::new(v[0], v[1], v[2]);
        let vp = Vector3::new(v[3], v[4], v[5]) + w.cross(r);
        let mut p = Matrix3x6::zeros();
        p.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-skew(r)));
        p.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
        aba.i_local[b] += p.transpose() * lam * p;
        aba.p_local[b] += p.transpose() * (lam * w.cross(&vp) - f0);
    }

    pub(crate) fn solve(
        aba: &mut Aba,
        model: &Model,
        tau: &DVector<f64>,
        joint_extra: &[f64],
        nudot: &mut DVector<f64>,
    ) -> Result<(), SimError> {
        let nb = model.bodies().len();
        aba.ia.copy_from_slice(&aba.i_local);
        aba.pa.copy_from_slice(&aba.p_local);
        let bodies = model.bodies();
        for i in (1..nb).rev() {
            let s = aba.axis[i].to_vector6();
            let uu = aba.ia[i] * s;
            let d = s.dot(&uu) + joint_extra[i - 1];
            if !(d > 0.0 && d.is_finite()) {
                return Err(SimError::Singular { what: model.joints()[i - 1].name.clone() });
            }
            let u = tau[6 + i - 1] - s.dot(&aba.pa[i]);
            let inv_d = 1.0 / d;
            let ia = aba.ia[i] - uu * uu.transpose() * inv_d;
            let pa = aba.pa[i] + ia * aba.c[i] + uu * (u / d);
            let x = x_up(aba, i);
            let p = bodies[i].parent.map_or(0, |b| b.index());
            aba.ia[p] += congruence(&aba.x_rot[i], &aba.x_trans[i], &ia);
            aba.pa[p] += x.transpose() * pa;
            aba.uu[i] = uu;
            aba.d[i] = d;
            aba.u[i] = u;
        }
        let rhs = Vector6::new(tau[0], tau[1], tau[2], tau[3], tau[4], tau[5]) - aba.pa[0];
        let chol = nalgebra::Cholesky::new(aba.ia[0]).ok_or_else(|| SimError::Singular { what: bodies[0].name.clone() })?;
        aba.acc[0] = chol.solve(&rhs);
        for r in 0..6 {
            nudot[r] = aba.acc[0][r];
        }
        for i in 1..nb {
            let p = bodies[i].parent.map_or(0, |b| b.index());
            let a = x_up(aba, i) * aba.acc[p] + aba.c[i];
            let qdd = (aba.u[i] - aba.uu[i].dot(&a)) / aba.d[i];
            aba.acc[i] = a + aba.axis[i].to_vector6() * qdd;
            nudot[6 + i - 1] = qdd;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Dynamics;
    use crate::model::spatial::SpatialTransform;
    use crate::model::test_util::{Rng, lola, random_configuration, testbot};
    use nalgebra::DMatrix;

    fn rel_err(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
        (a - b).norm() / b.norm().max(1.0)
    }

    fn rel_err6(a: &Vector6<f64>, b: &Vector6<f64>) -> f64 {
        (a - b).norm() / b.norm().max(1.0)
    }

    #[test]
    fn congruence_equals_the_dense_product() {
        let mut rng = Rng::new(20);
        let mut worst: f64 = 0.0;
        let mut worst_blocks: f64 = 0.0;
        for _ in 0..200 {
            let e = nalgebra::Rotation3::from_scaled_axis(rng.vec3(3.0)).into_inner();
            let r = rng.vec3(0.5);
            let m = Matrix6::from_fn(|_, _| rng.uniform(-10.0, 10.0));
            let i = m * m.transpose();
            // The articulated inertias are exactly symmetric (pass 2 mirrors them).
            let i = Matrix6::from_fn(|p, q| if p >= q { i[(p, q)] } else { i[(q, p)] });
            let x = SpatialTransform::new(e, r).to_matrix();
            let dense = x.transpose() * i * x;
            let base = Matrix6::from_fn(|_, _| rng.uniform(-1.0, 1.0));
            let mut fast = base;
            add_congruence(&e, &r, &i, &mut fast);
            worst = worst.max((fast - base - dense).amax() / dense.amax());
            let blocks = reference::congruence(&e, &r, &i);
            worst_blocks = worst_blocks.max((blocks - dense).amax() / dense.amax());
            let mut alone = Matrix6::zeros();
            add_congruence(&e, &r, &i, &mut alone);
            assert_eq!(alone, alone.transpose(), "not exactly symmetric");
        }
        println!("structured Xᵀ I X vs dense: worst relative difference {worst:.3e} (previous block version {worst_blocks:.3e})");
        assert!(worst <= 1e-12, "{worst:e}");
    }

    #[test]
    fn transforms_and_joint_subspaces_equal_the_dense_matrices() {
        let mut rng = Rng::new(25);
        for _ in 0..100 {
            let e = nalgebra::Rotation3::from_scaled_axis(rng.vec3(3.0)).into_inner();
            let r = rng.vec3(0.5);
            let x = SpatialTransform::new(e, r).to_matrix();
            let m = rng.vec6(3.0);
            assert!(rel_err6(&apply_motion(&e, &r, &m), &(x * m)) < 1e-14);
            assert!(rel_err6(&apply_transpose_force(&e, &r, &m), &(x.transpose() * m)) < 1e-14);
            let i = Matrix6::from_fn(|_, _| rng.uniform(-5.0, 5.0));
            for k in 0..3 {
                // The joint rotation about e_k as `joint_relative` makes it: exact zeros and one.
                let q = rng.uniform(-3.0, 3.0);
                let ek = nalgebra::Unit::new_unchecked(Vector3::ith(k, 1.0));
                let e = nalgebra::Rotation3::from_axis_angle(&ek, q).matrix().transpose();
                let pl = Planar { k, a: (k + 1) % 3, b: (k + 2) % 3 };
                assert_eq!(e[(k, k)], 1.0);
                for j in 0..3 {
                    if j != k {
                        assert_eq!((e[(k, j)], e[(j, k)]), (0.0, 0.0));
                    }
                }
                let (c, sn) = pl.cs(&e);
                assert_eq!((c, sn), (q.cos(), q.sin()));
                let x = SpatialTransform::new(e, r).to_matrix();
                assert!(rel_err6(&apply_motion_planar(&pl, &e, &r, &m), &(x * m)) < 1e-14);
                assert!(rel_err6(&apply_transpose_force_planar(&pl, &e, &r, &m), &(x.transpose() * m)) < 1e-14);
                let sym = i + i.transpose();
                let (mut fast, mut general) = (Matrix6::zeros(), Matrix6::zeros());
                add_congruence_planar(&pl, &e, &r, &sym, &mut fast);
                add_congruence(&e, &r, &sym, &mut general);
                let dense = x.transpose() * sym * x;
                assert!((fast - dense).amax() <= 1e-13 * dense.amax() && fast == fast.transpose(), "{}", (fast - general).amax());
            }
            for revolute in [true, false] {
                let ax = JointAxis { revolute, a: rng.vec3(1.0).normalize(), planar: None };
                let s = ax.to_vector6();
                assert!(rel_err6(&ax.column(&i), &(i * s)) < 1e-14);
                assert!((ax.dot(&m) - s.dot(&m)).abs() < 1e-14 * m.norm());
            }
        }
    }

    /// Passes 1–3 on random states with added point masses, against the dense reference.
    #[test]
    fn structured_passes_match_the_dense_reference() {
        for (model, seed) in [(lola(), 26), (testbot(), 27)] {
            let mut rng = Rng::new(seed);
            let nv = model.nv();
            let mut fast = Aba::new(&model);
            let mut dense = Aba::new(&model);
            dense.dense_reference = true;
            for aba in [&mut fast, &mut dense] {
                aba.mass_scale = 1.05;
            }
            let (mut a_fast, mut a_dense) = (DVector::zeros(nv), DVector::zeros(nv));
            let (mut worst_v, mut worst_acc, mut worst_point) = (0.0_f64, 0.0_f64, 0.0_f64);
            for _ in 0..100 {
                let q = random_configuration(&model, &mut rng);
                let nu = rng.dvec(nv, 2.0);
                let tau = rng.dvec(nv, 50.0);
                let extra: Vec<f64> = (0..model.n_joints()).map(|_| rng.uniform(0.0, 2.0)).collect();
                let mut points = Vec::new();
                for _ in 0..4 {
                    let b = rng.uniform(0.0, model.bodies().len() as f64 - 1e-9) as usize;
                    let l = Matrix3::from_fn(|_, _| rng.uniform(-1.0, 1.0));
                    let lam = l * l.transpose() * rng.uniform(0.0, 300.0);
                    points.push((b, rng.vec3(0.2), rng.vec3(100.0), lam));
                }
                for (aba, out) in [(&mut fast, &mut a_fast), (&mut dense, &mut a_dense)] {
                    aba.prepare(&model, &q, &nu).unwrap();
                    for (b, r, f0, lam) in &points {
                        aba.add_point_implicit(*b, r, f0, lam).unwrap();
                    }
                    aba.solve(&model, &tau, &extra, out).unwrap();
                }
                for i in 0..model.bodies().len() {
                    worst_v = worst_v.max(rel_err6(&fast.vel[i], &dense.vel[i])).max(rel_err6(&fast.c[i], &dense.c[i]));
                    worst_v = worst_v.max(rel_err6(&fast.p_rigid[i], &dense.p_rigid[i]));
                    assert_eq!(fast.rot[i], dense.rot[i]);
                    assert_eq!(fast.pos[i], dense.pos[i]);
                }
                worst_acc = worst_acc.max(rel_err(&a_fast, &a_dense));
                for (b, r, _, _) in &points {
                    let (pf, pd) = (fast.point_acceleration(*b, r).unwrap(), dense.point_acceleration(*b, r).unwrap());
                    worst_point = worst_point.max((pf - pd).norm() / pd.norm().max(1.0));
                }
            }
            println!(
                "{}: structured vs dense ABA, worst relative difference: pass 1 {worst_v:.3e}, ν̇ {worst_acc:.3e}, point accelerations {worst_point:.3e}",
                model.name()
            );
            assert!(worst_v <= 1e-12 && worst_acc <= 1e-12 && worst_point <= 1e-12, "{worst_v:e} {worst_acc:e} {worst_point:e}");
        }
    }

    /// Passes 2–3 as before the reciprocal of `D_i` was shared (`U Uᵀ / D` entry by entry), on
    /// the state of `aba` after `prepare` and the local terms (dense reference otherwise).
    fn solve_dividing(aba: &mut Aba, model: &Model, tau: &DVector<f64>, extra: &[f64], nudot: &mut DVector<f64>) {
        let nb = model.bodies().len();
        aba.ia.copy_from_slice(&aba.i_local);
        aba.pa.copy_from_slice(&aba.p_local);
        let x_up = |aba: &Aba, i: usize| SpatialTransform::new(aba.x_rot[i], aba.x_trans[i]).to_matrix();
        for i in (1..nb).rev() {
            let s = aba.axis[i].to_vector6();
            let uu = aba.ia[i] * s;
            let d = s.dot(&uu) + extra[i - 1];
            let u = tau[6 + i - 1] - s.dot(&aba.pa[i]);
            let ia = aba.ia[i] - uu * uu.transpose() / d;
            let pa = aba.pa[i] + ia * aba.c[i] + uu * (u / d);
            let p = model.bodies()[i].parent.map_or(0, |b| b.index());
            aba.ia[p] += reference::congruence(&aba.x_rot[i], &aba.x_trans[i], &ia);
            let xt = x_up(aba, i).transpose();
            aba.pa[p] += xt * pa;
            (aba.uu[i], aba.d[i], aba.u[i]) = (uu, d, u);
        }
        let rhs = Vector6::new(tau[0], tau[1], tau[2], tau[3], tau[4], tau[5]) - aba.pa[0];
        aba.acc[0] = nalgebra::Cholesky::new(aba.ia[0]).unwrap().solve(&rhs);
        for r in 0..6 {
            nudot[r] = aba.acc[0][r];
        }
        for i in 1..nb {
            let p = model.bodies()[i].parent.map_or(0, |b| b.index());
            let a = x_up(aba, i) * aba.acc[p] + aba.c[i];
            let qdd = (aba.u[i] - aba.uu[i].dot(&a)) / aba.d[i];
            aba.acc[i] = a + aba.axis[i].to_vector6() * qdd;
            nudot[6 + i - 1] = qdd;
        }
    }

    #[test]
    fn one_reciprocal_per_body_matches_the_division_per_entry() {
        // LOLA (the simulated robot) ≤ 1e-12 (4.4e-13 measured); the test robot (a light
        // prismatic link carrying an added point mass of up to 3e5 kg) amplifies the one
        // rounding per entry more (1.5e-12 measured), hence 1e-11 there.
        for (model, bound) in [(lola(), 1e-12), (testbot(), 1e-11)] {
            let mut rng = Rng::new(24);
            let nv = model.nv();
            let mut aba = Aba::new(&model);
            aba.dense_reference = true;
            let (mut fast, mut slow) = (DVector::zeros(nv), DVector::zeros(nv));
            let mut worst: f64 = 0.0;
            for _ in 0..50 {
                let q = random_configuration(&model, &mut rng);
                let nu = rng.dvec(nv, 2.0);
                let tau = rng.dvec(nv, 50.0);
                let extra: Vec<f64> = (0..model.n_joints()).map(|_| rng.uniform(0.0, 2.0)).collect();
                aba.prepare(&model, &q, &nu).unwrap();
                let b = rng.uniform(0.0, model.bodies().len() as f64 - 1e-9) as usize;
                let lam = Matrix3::from_diagonal(&Vector3::new(rng.uniform(0.0, 30.0), rng.uniform(0.0, 30.0), rng.uniform(0.0, 3e5)));
                aba.add_point_implicit(b, &rng.vec3(0.2), &rng.vec3(100.0), &lam).unwrap();
                aba.solve(&model, &tau, &extra, &mut fast).unwrap();
                solve_dividing(&mut aba.clone(), &model, &tau, &extra, &mut slow);
                worst = worst.max(rel_err(&fast, &slow));
            }
            println!("{}: reciprocal vs division per entry, worst relative difference {worst:.3e}", model.name());
            assert!(worst <= bound, "{}: {worst:e} > {bound:e}", model.name());
        }
    }

    #[test]
    fn frame_pose_and_com_match_the_kinematics() {
        for model in [lola(), testbot()] {
            let mut rng = Rng::new(28);
            let nv = model.nv();
            let mut aba = Aba::new(&model);
            aba.mass_scale = 1.05; // the CoG uses the model's masses regardless
            let mut kin = crate::model::Kinematics::new(&model);
            let mut jac = nalgebra::Matrix3xX::zeros(nv);
            let mut worst: f64 = 0.0;
            for _ in 0..50 {
                let q = random_configuration(&model, &mut rng);
                let nu = rng.dvec(nv, 2.0);
                aba.prepare(&model, &q, &nu).unwrap();
                kin.update(&model, &q).unwrap();
                for f in 0..model.frames().len() {
                    let id = model.frame_id(&model.frames()[f].name).unwrap();
                    assert_eq!(aba.frame_pose(&model, id).unwrap(), *kin.frame_pose(id), "frame {f}");
                }
                let (c, cd) = aba.com_and_velocity(&model);
                assert_eq!(c, kin.com());
                kin.com_jacobian(&model, &mut jac).unwrap();
                let expect = &jac * &nu;
                worst = worst.max((cd - expect.fixed_rows::<3>(0)).norm() / expect.norm().max(1.0));
            }
            println!("{}: CoG velocity Σ R (m v + ω × h) / m vs J_G ν: worst relative difference {worst:.3e}", model.name());
            assert!(worst <= 1e-12, "{worst:e}");
        }
    }

    #[test]
    fn aba_satisfies_the_crba_rnea_equation_of_motion() {
        for model in [lola(), testbot()] {
            let mut rng = Rng::new(21);
            let nv = model.nv();
            let mut aba = Aba::new(&model);
            let mut dynamics = Dynamics::new(&model);
            let (mut m, mut h, mut nudot, mut tau_rnea) =
                (DMatrix::zeros(nv, nv), DVector::zeros(nv), DVector::zeros(nv), DVector::zeros(nv));
            let mut worst: f64 = 0.0;
            for _ in 0..50 {
                let q = random_configuration(&model, &mut rng);
                let nu = rng.dvec(nv, 2.0);
                let tau = rng.dvec(nv, 50.0);
                aba.forward_dynamics(&model, &q, &nu, &tau, &[], &mut nudot).unwrap();
                dynamics.mass_matrix(&model, &q, &mut m).unwrap();
                dynamics.bias_forces(&model, &q, &nu, &mut h).unwrap();
                let lhs = &m * &nudot + &h;
                worst = worst.max(rel_err(&lhs, &tau));
                // RNEA at the ABA's accelerations reproduces τ.
                dynamics.rnea(&model, &q, &nu, &nudot, &mut tau_rnea).unwrap();
                worst = worst.max(rel_err(&tau_rnea, &tau));
            }
            println!("{}: ABA vs CRBA/RNEA worst relative error {worst:.3e}", model.name());
            assert!(worst < 1e-9, "{}: worst relative error {worst:e}", model.name());
        }
    }

    #[test]
    fn joint_extra_and_body_forces_enter_as_documented() {
        // (M + diag(0, extra)) ν̇ + h = τ + Σ J_bᵀ f_b.
        let model = lola();
        let mut rng = Rng::new(22);
        let nv = model.nv();
        let mut aba = Aba::new(&model);
        let mut dynamics = Dynamics::new(&model);
        let mut kin = crate::model::Kinematics::new(&model);
        let (mut m, mut h, mut nudot) = (DMatrix::zeros(nv, nv), DVector::zeros(nv), DVector::zeros(nv));
        let mut jac = nalgebra::Matrix6xX::zeros(nv);
        for _ in 0..10 {
            let q = random_configuration(&model, &mut rng);
            let nu = rng.dvec(nv, 1.0);
            let tau = rng.dvec(nv, 20.0);
            let extra: Vec<f64> = (0..model.n_joints()).map(|_| rng.uniform(0.0, 2.0)).collect();
            // A world force F at a point p on body b.
            let b = rng.uniform(0.0, model.bodies().len() as f64 - 1e-9) as usize;
            let f_world = rng.vec3(100.0);
            let r_body = rng.vec3(0.2);
            aba.prepare(&model, &q, &nu).unwrap();
            aba.add_point_implicit(b, &r_body, &f_world, &Matrix3::zeros()).unwrap();
            aba.solve(&model, &tau, &extra, &mut nudot).unwrap();
            let p_world = aba.point_position(b, &r_body).unwrap();
            dynamics.mass_matrix(&model, &q, &mut m).unwrap();
            dynamics.bias_forces(&model, &q, &nu, &mut h).unwrap();
            kin.update(&model, &q).unwrap();
            kin.point_jacobian(&model, crate::model::BodyId(b), &p_world, &mut jac).unwrap();
            let jt_f = jac.rows(3, 3).transpose() * f_world;
            for k in 0..model.n_joints() {
                m[(6 + k, 6 + k)] += extra[k];
            }
            let lhs = &m * &nudot + &h;
            let rhs = &tau + jt_f;
            assert!(rel_err(&lhs, &rhs) < 1e-9, "{:e}", rel_err(&lhs, &rhs));
        }
    }

    #[test]
    fn added_point_mass_equals_implicit_force_law() {
        // F = F0 − Λ a_p must hold for the resulting acceleration of the point.
        let model = lola();
        let mut rng = Rng::new(23);
        let nv = model.nv();
        let mut aba = Aba::new(&model);
        let mut dynamics = Dynamics::new(&model);
        let mut kin = crate::model::Kinematics::new(&model);
        let (mut m, mut h, mut nudot) = (DMatrix::zeros(nv, nv), DVector::zeros(nv), DVector::zeros(nv));
        let mut jac = nalgebra::Matrix6xX::zeros(nv);
        let extra = vec![0.0; model.n_joints()];
        for _ in 0..10 {
            let q = random_configuration(&model, &mut rng);
            let nu = rng.dvec(nv, 1.0);
            let tau = rng.dvec(nv, 20.0);
            let b = 1 + rng.uniform(0.0, model.bodies().len() as f64 - 1.0 - 1e-9) as usize;
            let r_body = rng.vec3(0.2);
            let f0 = rng.vec3(100.0);
            let lam = Matrix3::from_diagonal(&Vector3::new(rng.uniform(0.0, 30.0), rng.uniform(0.0, 30.0), rng.uniform(0.0, 300.0)));
            aba.prepare(&model, &q, &nu).unwrap();
            let p_world = aba.point_position(b, &r_body).unwrap();
            aba.add_point_implicit(b, &r_body, &f0, &lam).unwrap();
            aba.solve(&model, &tau, &extra, &mut nudot).unwrap();
            // Classical point acceleration by finite differences of the point velocity.
            let eps = 1e-5;
            let vel_at = |s: f64| {
                let mut q2 = q.clone();
                q2.integrate(&nu, s).unwrap();
                let nu2 = &nu + &nudot * s;
                let mut aba2 = Aba::new(&model);
                aba2.prepare(&model, &q2, &nu2).unwrap();
                aba2.point_velocity(b, &r_body).unwrap()
            };
            let ap = (vel_at(eps) - vel_at(-eps)) / (2.0 * eps);
            let f = f0 - lam * ap;
            dynamics.mass_matrix(&model, &q, &mut m).unwrap();
            dynamics.bias_forces(&model, &q, &nu, &mut h).unwrap();
            kin.update(&model, &q).unwrap();
            kin.point_jacobian(&model, crate::model::BodyId(b), &p_world, &mut jac).unwrap();
            let lhs = &m * &nudot + &h;
            let rhs = &tau + jac.rows(3, 3).transpose() * f;
            assert!(rel_err(&lhs, &rhs) < 1e-6, "{:e}", rel_err(&lhs, &rhs));
        }
    }
}
