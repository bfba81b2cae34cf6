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

use super::SimError;
use crate::model::kinematics::joint_relative;
use crate::model::spatial::{MotionVector, SpatialTransform, skew};
use crate::model::{Configuration, JointKind, Model};
use nalgebra::{DVector, Matrix3, Matrix3x6, Matrix6, Vector3, Vector6};

/// Work buffers of the ABA for one model.
#[derive(Clone, Debug)]
pub struct Aba {
    /// Gravity in world coordinates \[m/s²\].
    pub gravity: Vector3<f64>,
    /// Factor on every body's mass and inertia (model error of the simulated robot, e.g.
    /// 1.05 for `Δm = 5 %`); 1 by default.
    pub mass_scale: f64,
    s: Vec<Vector6<f64>>,
    x_up: Vec<Matrix6<f64>>,
    /// `E` and `r` of `x_up` (`[E 0; −E r× E]`), for [`congruence`].
    x_rot: Vec<Matrix3<f64>>,
    x_trans: Vec<Vector3<f64>>,
    rot: Vec<Matrix3<f64>>,
    pos: Vec<Vector3<f64>>,
    vel: Vec<Vector6<f64>>,
    c: Vec<Vector6<f64>>,
    i_rigid: Vec<Matrix6<f64>>,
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
    n_joints: usize,
}

/// `Xᵀ I X` for the motion transform `X = [E 0; −E r× E]` (RBDA eq. 2.24) and a symmetric
/// 6 × 6 (articulated) inertia `I = [A B; Bᵀ C]`: with `A' = Eᵀ A E`, `B' = Eᵀ B E`,
/// `C' = Eᵀ C E`,
///
/// ```text
/// Xᵀ I X = [A' + r× B'ᵀ − T r×   T ;  Tᵀ   C'],   T = B' + r× C'
/// ```
///
/// (expand `[Eᵀ −(r×)ᵀEᵀ; 0 Eᵀ] I X` with `(r×)ᵀ = −r×`). The ABA's pass 2 (RBDA Table 7.1,
/// `I^A_λ += Xᵀ I^a X`) needs it once per body; about 270 multiplications instead of the 432
/// of two dense 6 × 6 products, equal up to round-off (test below).
fn congruence(e: &Matrix3<f64>, r: &Vector3<f64>, i: &Matrix6<f64>) -> Matrix6<f64> {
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

fn mv(v: &Vector6<f64>) -> MotionVector {
    MotionVector::from_vector6(v)
}

impl Aba {
    /// Buffers for `model`, gravity `[0, 0, −9.81]`.
    pub fn new(model: &Model) -> Self {
        let nb = model.bodies().len();
        let s = (0..nb)
            .map(|i| {
                if i == 0 {
                    return Vector6::zeros();
                }
                let j = &model.joints()[i - 1];
                let a = j.axis.into_inner();
                match j.kind {
                    JointKind::Revolute | JointKind::Continuous => Vector6::new(a.x, a.y, a.z, 0.0, 0.0, 0.0),
                    JointKind::Prismatic => Vector6::new(0.0, 0.0, 0.0, a.x, a.y, a.z),
                }
            })
            .collect();
        Self {
            gravity: Vector3::new(0.0, 0.0, -crate::model::GRAVITY),
            mass_scale: 1.0,
            s,
            x_up: vec![Matrix6::identity(); nb],
            x_rot: vec![Matrix3::identity(); nb],
            x_trans: vec![Vector3::zeros(); nb],
            rot: vec![Matrix3::identity(); nb],
            pos: vec![Vector3::zeros(); nb],
            vel: vec![Vector6::zeros(); nb],
            c: vec![Vector6::zeros(); nb],
            i_rigid: vec![Matrix6::zeros(); nb],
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
            n_joints: model.n_joints(),
        }
    }

    fn check(&self, model: &Model, q: &Configuration, nu: &DVector<f64>) -> Result<(), SimError> {
        q.check(model)?;
        if self.n_joints != model.n_joints() || self.s.len() != model.bodies().len() {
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

    /// Pass 1 (RBDA Table 7.1, first loop): body transforms and world poses, body velocities
    /// `v_i` and velocity-product accelerations `c_i = v_i × S_i q̇_i`, rigid inertias `I_i` and
    /// bias forces `p_i = v_i ×* I_i v_i − I_i [0; R_iᵀ g]` (`I_i` scaled by
    /// [`Aba::mass_scale`]). Also resets the local terms.
    pub fn prepare(&mut self, model: &Model, q: &Configuration, nu: &DVector<f64>) -> Result<(), SimError> {
        self.check(model, q, nu)?;
        let bodies = model.bodies();
        self.rot[0] = q.base_orientation.to_rotation_matrix().into_inner();
        self.pos[0] = q.base_position;
        self.vel[0] = Vector6::new(nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]);
        self.c[0] = Vector6::zeros();
        for i in 0..bodies.len() {
            if i > 0 {
                let p = bodies[i].parent.map_or(0, |b| b.index());
                let (r, t) = joint_relative(model, i, q.joints[i - 1]);
                self.x_rot[i] = r.transpose();
                self.x_trans[i] = t;
                self.x_up[i] = SpatialTransform::new(self.x_rot[i], t).to_matrix();
                self.pos[i] = self.pos[p] + self.rot[p] * t;
                self.rot[i] = self.rot[p] * r;
                let vj = self.s[i] * nu[6 + i - 1];
                let v = self.x_up[i] * self.vel[p] + vj;
                self.c[i] = mv(&v).cross_motion(&mv(&vj)).to_vector6();
                self.vel[i] = v;
            }
            let inertia = &bodies[i].inertia;
            let im = inertia.to_matrix() * self.mass_scale;
            let v = mv(&self.vel[i]);
            let gyro = v.cross_force(&inertia.mul_motion(&v)).to_vector6() * self.mass_scale;
            let gb = self.rot[i].tr_mul(&self.gravity);
            let fg = im * Vector6::new(0.0, 0.0, 0.0, gb.x, gb.y, gb.z);
            self.i_rigid[i] = im;
            self.p_rigid[i] = gyro - fg;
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
        if b < self.s.len() {
            Ok(b)
        } else {
            Err(SimError::Dimension { what: "body index (bodies of the model)", expected: self.s.len(), found: b })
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
    pub fn add_point_implicit(
        &mut self,
        b: usize,
        r: &Vector3<f64>,
        f0_world: &Vector3<f64>,
        lambda_world: &Matrix3<f64>,
    ) -> Result<(), SimError> {
        let b = self.body(b)?;
        let rot = &self.rot[b];
        let f0 = rot.tr_mul(f0_world);
        let lam = rot.tr_mul(&(lambda_world * rot));
        let v = &self.vel[b];
        let w = Vector3::new(v[0], v[1], v[2]);
        let vp = Vector3::new(v[3], v[4], v[5]) + w.cross(r);
        let mut p = Matrix3x6::zeros();
        p.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-skew(r)));
        p.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
        self.i_local[b] += p.transpose() * lam * p;
        self.p_local[b] += p.transpose() * (lam * w.cross(&vp) - f0);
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
        if joint_extra.len() != self.n_joints || nb != self.s.len() {
            return Err(SimError::Dimension { what: "joint-space extra inertia", expected: self.n_joints, found: joint_extra.len() });
        }
        self.ia.copy_from_slice(&self.i_local);
        self.pa.copy_from_slice(&self.p_local);
        let bodies = model.bodies();
        for i in (1..nb).rev() {
            let s = self.s[i];
            let uu = self.ia[i] * s;
            let d = s.dot(&uu) + joint_extra[i - 1];
            if !(d > 0.0 && d.is_finite()) {
                return Err(SimError::Singular { what: model.joints()[i - 1].name.clone() });
            }
            let u = tau[6 + i - 1] - s.dot(&self.pa[i]);
            // `I^A − U Uᵀ / D` with one division per body instead of 36: `(U Uᵀ) D⁻¹` is
            // exactly symmetric like `U Uᵀ / D` and equal to it up to one rounding per entry
            // (test `one_reciprocal_per_body_matches_the_division_per_entry`).
            let inv_d = 1.0 / d;
            let ia = self.ia[i] - uu * uu.transpose() * inv_d;
            let pa = self.pa[i] + ia * self.c[i] + uu * (u / d);
            let x = &self.x_up[i];
            let p = bodies[i].parent.map_or(0, |b| b.index());
            self.ia[p] += congruence(&self.x_rot[i], &self.x_trans[i], &ia);
            self.pa[p] += x.transpose() * pa;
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
            let a = self.x_up[i] * self.acc[p] + self.c[i];
            let qdd = (self.u[i] - self.uu[i].dot(&a)) / self.d[i];
            self.acc[i] = a + self.s[i] * qdd;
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
            if f_ext.len() != self.s.len() {
                return Err(SimError::Dimension { what: "external body forces", expected: self.s.len(), found: f_ext.len() });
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
        for i in 0..self.s.len() {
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
        (0..self.s.len()).map(|i| 0.5 * self.vel[i].dot(&(self.i_rigid[i] * self.vel[i]))).sum()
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Dynamics;
    use crate::model::test_util::{Rng, lola, random_configuration, testbot};
    use nalgebra::DMatrix;

    fn rel_err(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
        (a - b).norm() / b.norm().max(1.0)
    }

    #[test]
    fn congruence_equals_the_dense_product() {
        let mut rng = Rng::new(20);
        let mut worst: f64 = 0.0;
        for _ in 0..200 {
            let e = nalgebra::Rotation3::from_scaled_axis(rng.vec3(3.0)).into_inner();
            let r = rng.vec3(0.5);
            let m = Matrix6::from_fn(|_, _| rng.uniform(-10.0, 10.0));
            let i = m * m.transpose();
            let x = SpatialTransform::new(e, r).to_matrix();
            let dense = x.transpose() * i * x;
            let fast = congruence(&e, &r, &i);
            worst = worst.max((fast - dense).amax() / dense.amax());
        }
        println!("congruence vs dense Xᵀ I X: worst relative difference {worst:.3e}");
        assert!(worst <= 1e-12, "{worst:e}");
    }

    /// Passes 2–3 exactly as before the reciprocal of `D_i` was shared (`U Uᵀ / D` entry by
    /// entry), on the state of `aba` after `prepare` and the local terms.
    fn solve_dividing(aba: &mut Aba, model: &Model, tau: &DVector<f64>, extra: &[f64], nudot: &mut DVector<f64>) {
        let nb = model.bodies().len();
        aba.ia.copy_from_slice(&aba.i_local);
        aba.pa.copy_from_slice(&aba.p_local);
        for i in (1..nb).rev() {
            let s = aba.s[i];
            let uu = aba.ia[i] * s;
            let d = s.dot(&uu) + extra[i - 1];
            let u = tau[6 + i - 1] - s.dot(&aba.pa[i]);
            let ia = aba.ia[i] - uu * uu.transpose() / d;
            let pa = aba.pa[i] + ia * aba.c[i] + uu * (u / d);
            let p = model.bodies()[i].parent.map_or(0, |b| b.index());
            aba.ia[p] += congruence(&aba.x_rot[i], &aba.x_trans[i], &ia);
            aba.pa[p] += aba.x_up[i].transpose() * pa;
            (aba.uu[i], aba.d[i], aba.u[i]) = (uu, d, u);
        }
        let rhs = Vector6::new(tau[0], tau[1], tau[2], tau[3], tau[4], tau[5]) - aba.pa[0];
        aba.acc[0] = nalgebra::Cholesky::new(aba.ia[0]).unwrap().solve(&rhs);
        for r in 0..6 {
            nudot[r] = aba.acc[0][r];
        }
        for i in 1..nb {
            let p = model.bodies()[i].parent.map_or(0, |b| b.index());
            let a = aba.x_up[i] * aba.acc[p] + aba.c[i];
            let qdd = (aba.u[i] - aba.uu[i].dot(&a)) / aba.d[i];
            aba.acc[i] = a + aba.s[i] * qdd;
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
