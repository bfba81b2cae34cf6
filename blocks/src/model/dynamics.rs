//! Floating-base rigid-body dynamics: recursive Newton–Euler inverse dynamics (RNEA), the
//! composite-rigid-body mass matrix (CRBA) and the bias forces, after Featherstone, *Rigid Body
//! Dynamics Algorithms* (2008), Table 5.1 (RNEA), Table 6.2 (CRBA) and section 9.3–9.4
//! (floating base treated as a 6-DoF joint whose velocity is the base twist in body
//! coordinates).
//!
//! Equation of motion, with `ν` and `τ` laid out as in [`crate::model::kinematics`]:
//!
//! `M(q) ν̇ + h(q, ν) = τ`,  `h = C(q, ν) ν + g(q)`,
//!
//! where the first six entries of `τ` are the wrench acting on the base (moment about the base
//! origin; force), in base coordinates, and the remaining `n` are joint torques. Gravity enters
//! as a fictitious upward acceleration of the base (RBDA section 5.3). For a free-floating robot
//! the base wrench is produced by contact forces; mapping a world wrench `F` on a frame into `τ`
//! is `Jᵀ F` with the world-aligned frame Jacobian.
//!
//! [`Dynamics`] owns all work buffers: after [`Dynamics::new`] no call allocates.

use super::error::ModelError;
use super::kinematics::{Configuration, check_len, joint_relative};
use super::spatial::{ForceVector, MotionVector, SpatialInertia, SpatialTransform};
use super::tree::{JointKind, Model};
use nalgebra::{DMatrix, DVector, Vector3};

/// Standard gravity used by [`Dynamics::new`] \[m/s²\], along −z of the world.
pub const GRAVITY: f64 = 9.81;

/// Reusable buffers for RNEA, CRBA and friends (one per model; cheap to keep per thread).
#[derive(Clone, Debug)]
pub struct Dynamics {
    /// Gravity in world coordinates \[m/s²\] (default `[0, 0, −9.81]`).
    pub gravity: Vector3<f64>,
    /// `i_X_λ(i)`: parent body → body `i` (entry 0 unused).
    x_up: Vec<SpatialTransform>,
    /// Motion subspace `S_i` of each joint, in body coordinates (entry 0 unused).
    s: Vec<MotionVector>,
    v: Vec<MotionVector>,
    a: Vec<MotionVector>,
    f: Vec<ForceVector>,
    ic: Vec<SpatialInertia>,
    n_joints: usize,
}

impl Dynamics {
    /// Buffers for `model`, gravity `[0, 0, −GRAVITY]`.
    pub fn new(model: &Model) -> Self {
        let nb = model.bodies.len();
        let s = (0..nb)
            .map(|i| {
                if i == 0 {
                    return MotionVector::zero();
                }
                let j = &model.joints[i - 1];
                let a = j.axis.into_inner();
                match j.kind {
                    JointKind::Revolute | JointKind::Continuous => MotionVector::new(a, Vector3::zeros()),
                    JointKind::Prismatic => MotionVector::new(Vector3::zeros(), a),
                }
            })
            .collect();
        Self {
            gravity: Vector3::new(0.0, 0.0, -GRAVITY),
            x_up: vec![SpatialTransform::identity(); nb],
            s,
            v: vec![MotionVector::zero(); nb],
            a: vec![MotionVector::zero(); nb],
            f: vec![ForceVector::zero(); nb],
            ic: vec![SpatialInertia::zero(); nb],
            n_joints: model.n_joints(),
        }
    }

    fn check(&self, model: &Model, q: &Configuration) -> Result<(), ModelError> {
        q.check(model)?;
        if self.n_joints != model.n_joints() || self.x_up.len() != model.bodies.len() {
            return Err(ModelError::Dimension {
                what: "Dynamics buffers (made for another model)",
                expected: format!("{} joints", model.n_joints()),
                found: format!("{} joints", self.n_joints),
            });
        }
        Ok(())
    }

    fn update_transforms(&mut self, model: &Model, q: &Configuration) {
        for i in 1..model.bodies.len() {
            let (r, t) = joint_relative(model, i, q.joints[i - 1]);
            // Child pose in the parent: rotation r, translation t ⇒ i_X_λ = (E = rᵀ, r = t).
            self.x_up[i] = SpatialTransform::new(r.transpose(), t);
        }
    }

    /// Gravity as a spatial acceleration in base coordinates, `[0; Rᵀ g]`.
    fn base_gravity(&self, q: &Configuration) -> MotionVector {
        MotionVector::new(Vector3::zeros(), q.base_orientation.inverse_transform_vector(&self.gravity))
    }

    /// Core RNEA; `vel`/`acc` of `None` mean zero, `gravity` toggles the gravity term.
    fn rnea_impl(
        &mut self,
        model: &Model,
        q: &Configuration,
        vel: Option<&DVector<f64>>,
        acc: Option<&DVector<f64>>,
        gravity: bool,
        tau: &mut DVector<f64>,
    ) -> Result<(), ModelError> {
        self.check(model, q)?;
        let nv = model.nv();
        if let Some(v) = vel {
            check_len("generalized velocity", v, nv)?;
        }
        if let Some(a) = acc {
            check_len("generalized acceleration", a, nv)?;
        }
        check_len("generalized force (output)", tau, nv)?;
        self.update_transforms(model, q);
        let qd = |k: usize| vel.map_or(0.0, |v| v[6 + k]);
        let qdd = |k: usize| acc.map_or(0.0, |a| a[6 + k]);
        let six = |x: Option<&DVector<f64>>| {
            x.map_or(MotionVector::zero(), |x| MotionVector::new(Vector3::new(x[0], x[1], x[2]), Vector3::new(x[3], x[4], x[5])))
        };
        // Base (RBDA Table 5.1 with the base as a 6-DoF joint; gravity as −a_g at the root).
        self.v[0] = six(vel);
        self.a[0] = six(acc);
        if gravity {
            self.a[0] = self.a[0] - self.base_gravity(q);
        }
        let i0 = &model.bodies[0].inertia;
        self.f[0] = i0.mul_motion(&self.a[0]) + self.v[0].cross_force(&i0.mul_motion(&self.v[0]));
        // Forward pass: velocities, accelerations, net body forces.
        for i in 1..model.bodies.len() {
            let p = model.parent_index(i);
            let k = i - 1;
            let x = &self.x_up[i];
            let vj = self.s[i] * qd(k);
            let v = x.apply_motion(&self.v[p]) + vj;
            let a = x.apply_motion(&self.a[p]) + self.s[i] * qdd(k) + v.cross_motion(&vj);
            let inertia = &model.bodies[i].inertia;
            self.f[i] = inertia.mul_motion(&a) + v.cross_force(&inertia.mul_motion(&v));
            self.v[i] = v;
            self.a[i] = a;
        }
        // Backward pass: joint forces.
        for i in (1..model.bodies.len()).rev() {
            let p = model.parent_index(i);
            tau[6 + i - 1] = self.s[i].dot(&self.f[i]);
            let fp = self.x_up[i].inv_apply_force(&self.f[i]);
            self.f[p] += fp;
        }
        let fb = self.f[0];
        tau[0] = fb.ang.x;
        tau[1] = fb.ang.y;
        tau[2] = fb.ang.z;
        tau[3] = fb.lin.x;
        tau[4] = fb.lin.y;
        tau[5] = fb.lin.z;
        Ok(())
    }

    /// Inverse dynamics `τ = M(q) ν̇ + h(q, ν)` by the recursive Newton–Euler algorithm (RBDA
    /// Table 5.1, floating base as in section 9.3), including gravity. `tau` must have length
    /// `6 + n`; its first six entries are the base wrench (module doc).
    pub fn rnea(
        &mut self,
        model: &Model,
        q: &Configuration,
        v: &DVector<f64>,
        a: &DVector<f64>,
        tau: &mut DVector<f64>,
    ) -> Result<(), ModelError> {
        self.rnea_impl(model, q, Some(v), Some(a), true, tau)
    }

    /// Bias forces `h(q, ν) = C(q, ν) ν + g(q)` (RNEA with `ν̇ = 0`).
    pub fn bias_forces(&mut self, model: &Model, q: &Configuration, v: &DVector<f64>, h: &mut DVector<f64>) -> Result<(), ModelError> {
        self.rnea_impl(model, q, Some(v), None, true, h)
    }

    /// Generalized gravity forces `g(q)` (RNEA with `ν = ν̇ = 0`).
    pub fn gravity_forces(&mut self, model: &Model, q: &Configuration, g: &mut DVector<f64>) -> Result<(), ModelError> {
        self.rnea_impl(model, q, None, None, true, g)
    }

    /// Coriolis and centrifugal forces `C(q, ν) ν` only (no gravity).
    pub fn coriolis_forces(&mut self, model: &Model, q: &Configuration, v: &DVector<f64>, c: &mut DVector<f64>) -> Result<(), ModelError> {
        self.rnea_impl(model, q, Some(v), None, false, c)
    }

    /// Joint-space mass matrix `M(q)`, (6+n) × (6+n), by the composite-rigid-body algorithm
    /// (RBDA Table 6.2, with the floating base block `M[0..6, 0..6]` = the composite inertia of
    /// the whole robot about the base origin, section 9.4). `m` must be (6+n) × (6+n); every
    /// entry is written.
    pub fn mass_matrix(&mut self, model: &Model, q: &Configuration, m: &mut DMatrix<f64>) -> Result<(), ModelError> {
        self.check(model, q)?;
        let nv = model.nv();
        if m.nrows() != nv || m.ncols() != nv {
            return Err(ModelError::Dimension {
                what: "mass matrix (output)",
                expected: format!("{nv}x{nv}"),
                found: format!("{}x{}", m.nrows(), m.ncols()),
            });
        }
        self.update_transforms(model, q);
        let nb = model.bodies.len();
        for i in 0..nb {
            self.ic[i] = model.bodies[i].inertia;
        }
        for i in (1..nb).rev() {
            let p = model.parent_index(i);
            let ip = self.ic[i].transform_to_parent(&self.x_up[i]);
            self.ic[p] += ip;
        }
        // Entries between joints on different branches stay zero.
        m.fill(0.0);
        // Base block.
        let ib = self.ic[0].to_matrix();
        m.view_mut((0, 0), (6, 6)).copy_from(&ib);
        for i in 1..nb {
            let vi = 6 + i - 1;
            let mut f = self.ic[i].mul_motion(&self.s[i]);
            m[(vi, vi)] = self.s[i].dot(&f);
            let mut j = i;
            loop {
                f = self.x_up[j].inv_apply_force(&f);
                j = model.parent_index(j);
                if j == 0 {
                    let col = [f.ang.x, f.ang.y, f.ang.z, f.lin.x, f.lin.y, f.lin.z];
                    for (r, val) in col.iter().enumerate() {
                        m[(r, vi)] = *val;
                        m[(vi, r)] = *val;
                    }
                    break;
                }
                let vj = 6 + j - 1;
                let val = self.s[j].dot(&f);
                m[(vi, vj)] = val;
                m[(vj, vi)] = val;
            }
        }
        Ok(())
    }

    /// Kinetic energy `½ Σ v_iᵀ I_i v_i` of all bodies (equals `½ νᵀ M ν`).
    pub fn kinetic_energy(&mut self, model: &Model, q: &Configuration, v: &DVector<f64>) -> Result<f64, ModelError> {
        self.check(model, q)?;
        check_len("generalized velocity", v, model.nv())?;
        self.update_transforms(model, q);
        self.v[0] = MotionVector::new(Vector3::new(v[0], v[1], v[2]), Vector3::new(v[3], v[4], v[5]));
        let mut e = model.bodies[0].inertia.kinetic_energy(&self.v[0]);
        for i in 1..model.bodies.len() {
            let p = model.parent_index(i);
            self.v[i] = self.x_up[i].apply_motion(&self.v[p]) + self.s[i] * v[6 + i - 1];
            e += model.bodies[i].inertia.kinetic_energy(&self.v[i]);
        }
        Ok(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::kinematics::Kinematics;
    use crate::model::test_util::{Rng, lola, random_configuration, testbot};
    use crate::model::tree::BodyId;
    use nalgebra::{Matrix3xX, Matrix6xX};

    fn models() -> Vec<Model> {
        vec![lola(), testbot()]
    }

    fn rel_err(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
        (a - b).norm() / b.norm().max(1.0)
    }

    #[test]
    fn mass_matrix_is_symmetric_positive_definite() {
        for model in models() {
            let mut rng = Rng::new(10);
            let mut dynamics = Dynamics::new(&model);
            let nv = model.nv();
            let mut m = DMatrix::zeros(nv, nv);
            for _ in 0..10 {
                let q = random_configuration(&model, &mut rng);
                dynamics.mass_matrix(&model, &q, &mut m).unwrap();
                let asym = (&m - m.transpose()).abs().max();
                assert!(asym < 1e-12 * m.abs().max(), "asymmetry {asym:e}");
                let eig = m.clone().symmetric_eigenvalues();
                assert!(eig.min() > 0.0, "{}: min eigenvalue {}", model.name(), eig.min());
                assert!(m.clone().cholesky().is_some());
                // The base block is the composite inertia: its mass entries are the total mass.
                for r in 3..6 {
                    assert!((m[(r, r)] - model.total_mass()).abs() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn rnea_equals_mass_matrix_times_acceleration_plus_bias() {
        for model in models() {
            let mut rng = Rng::new(11);
            let mut dynamics = Dynamics::new(&model);
            let nv = model.nv();
            let (mut m, mut h, mut tau) = (DMatrix::zeros(nv, nv), DVector::zeros(nv), DVector::zeros(nv));
            for _ in 0..20 {
                let q = random_configuration(&model, &mut rng);
                let v = rng.dvec(nv, 2.0);
                let a = rng.dvec(nv, 5.0);
                dynamics.mass_matrix(&model, &q, &mut m).unwrap();
                dynamics.bias_forces(&model, &q, &v, &mut h).unwrap();
                dynamics.rnea(&model, &q, &v, &a, &mut tau).unwrap();
                let lhs = &m * &a + &h;
                let e = rel_err(&lhs, &tau);
                assert!(e < 1e-9, "{}: relative error {e:e}", model.name());
                // Bias = Coriolis + gravity.
                let (mut c, mut g) = (DVector::zeros(nv), DVector::zeros(nv));
                dynamics.coriolis_forces(&model, &q, &v, &mut c).unwrap();
                dynamics.gravity_forces(&model, &q, &mut g).unwrap();
                assert!(rel_err(&(&c + &g), &h) < 1e-12);
                // C(q, ν) ν is quadratic in ν.
                let mut c2 = DVector::zeros(nv);
                dynamics.coriolis_forces(&model, &q, &(&v * 2.0), &mut c2).unwrap();
                assert!(rel_err(&c2, &(&c * 4.0)) < 1e-12);
            }
        }
    }

    #[test]
    fn gravity_terms_and_base_weight_at_rest() {
        for model in models() {
            let mut rng = Rng::new(12);
            let mut dynamics = Dynamics::new(&model);
            let mut kin = Kinematics::new(&model);
            let nv = model.nv();
            let zero = DVector::zeros(nv);
            let (mut h, mut g, mut tau) = (zero.clone(), zero.clone(), zero.clone());
            let mut jg = Matrix3xX::zeros(nv);
            let mg = model.total_mass() * GRAVITY;
            for _ in 0..10 {
                let q = random_configuration(&model, &mut rng);
                dynamics.bias_forces(&model, &q, &zero, &mut h).unwrap();
                dynamics.gravity_forces(&model, &q, &mut g).unwrap();
                dynamics.rnea(&model, &q, &zero, &zero, &mut tau).unwrap();
                assert!(rel_err(&h, &g) < 1e-14);
                assert!(rel_err(&tau, &g) < 1e-14);
                // Base row: the wrench holding the robot is its weight, m g along +z (world),
                // with the moment of that force about the base origin.
                let r = q.base_orientation;
                let f_world = r * Vector3::new(tau[3], tau[4], tau[5]);
                assert!((f_world - Vector3::new(0.0, 0.0, mg)).norm() < 1e-9 * mg);
                kin.update(&model, &q).unwrap();
                let lever = kin.com() - q.base_position;
                let n_world = r * Vector3::new(tau[0], tau[1], tau[2]);
                assert!((n_world - lever.cross(&f_world)).norm() < 1e-9 * mg);
                // Independent check through the potential energy V = m g z_G:
                // g(q) = ∂V/∂q = m g J_G,zᵀ.
                kin.com_jacobian(&model, &mut jg).unwrap();
                let expect = jg.row(2).transpose() * mg;
                assert!(rel_err(&g, &expect) < 1e-12, "{}", model.name());
            }
        }
    }

    /// Total spatial momentum about the world origin in world coordinates, `[L; P]`, from the
    /// base rows of `M ν` (which are the momentum about the base origin in base coordinates).
    fn world_momentum(dynamics: &mut Dynamics, model: &Model, q: &Configuration, v: &DVector<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let nv = model.nv();
        let mut m = DMatrix::zeros(nv, nv);
        dynamics.mass_matrix(model, q, &mut m).unwrap();
        let hb = &m * v;
        let r = q.base_orientation;
        let p = r * Vector3::new(hb[3], hb[4], hb[5]);
        let l = r * Vector3::new(hb[0], hb[1], hb[2]) + q.base_position.cross(&p);
        (l, p)
    }

    #[test]
    fn free_flight_obeys_newton_euler_for_the_whole_robot() {
        // With τ = 0 (no actuation, no contact), ν̇ = −M⁻¹ h. The only external force is
        // gravity at the CoG, so d/dt P = m g and d/dt L = r_G × m g (world, about the
        // origin). Checked by central differences along the motion: this exercises the
        // Coriolis/centrifugal terms of h independently of RNEA = M ν̇ + h.
        for model in models() {
            let mut rng = Rng::new(13);
            let mut dynamics = Dynamics::new(&model);
            let mut kin = Kinematics::new(&model);
            let nv = model.nv();
            let mut m = DMatrix::zeros(nv, nv);
            let mut h = DVector::zeros(nv);
            // The joints are driven too: give them zero torque, i.e. a passive mechanism.
            for _ in 0..5 {
                let q = random_configuration(&model, &mut rng);
                let v = rng.dvec(nv, 1.5);
                dynamics.mass_matrix(&model, &q, &mut m).unwrap();
                dynamics.bias_forces(&model, &q, &v, &mut h).unwrap();
                let acc = m.clone().cholesky().unwrap().solve(&(-&h));
                let eps = 1e-5;
                let (mut qp, mut qm) = (q.clone(), q.clone());
                qp.integrate(&v, eps).unwrap();
                qm.integrate(&v, -eps).unwrap();
                let vp = &v + &acc * eps;
                let vm = &v - &acc * eps;
                let (lp, pp) = world_momentum(&mut dynamics, &model, &qp, &vp);
                let (lm, pm) = world_momentum(&mut dynamics, &model, &qm, &vm);
                let dl = (lp - lm) / (2.0 * eps);
                let dp = (pp - pm) / (2.0 * eps);
                let weight = dynamics.gravity * model.total_mass();
                kin.update(&model, &q).unwrap();
                let scale = weight.norm();
                assert!((dp - weight).norm() < 1e-6 * scale, "{}: dP {dp:?}", model.name());
                let expect_l = kin.com().cross(&weight);
                assert!((dl - expect_l).norm() < 1e-6 * scale, "{}: dL {dl:?} vs {expect_l:?}", model.name());
            }
        }
    }

    #[test]
    fn kinetic_energy_equals_the_sum_over_bodies() {
        for model in models() {
            let mut rng = Rng::new(14);
            let mut dynamics = Dynamics::new(&model);
            let mut kin = Kinematics::new(&model);
            let nv = model.nv();
            let mut m = DMatrix::zeros(nv, nv);
            let mut jac = Matrix6xX::zeros(nv);
            for _ in 0..10 {
                let q = random_configuration(&model, &mut rng);
                let v = rng.dvec(nv, 2.0);
                dynamics.mass_matrix(&model, &q, &mut m).unwrap();
                let t_m = 0.5 * v.dot(&(&m * &v));
                // Directly: Σ ½ m |v_c|² + ½ ωᵀ I_c ω per body, with the body's CoM velocity
                // and angular velocity from the (finite-difference-tested) point Jacobian and
                // the inertia about the CoM rotated into the world.
                kin.update(&model, &q).unwrap();
                let mut t_direct = 0.0;
                for (i, b) in model.bodies().iter().enumerate() {
                    if b.inertia.mass == 0.0 {
                        continue;
                    }
                    let c = kin.body_com(&model, BodyId(i));
                    kin.point_jacobian(&model, BodyId(i), &c, &mut jac).unwrap();
                    let tw = &jac * &v;
                    let w = Vector3::new(tw[0], tw[1], tw[2]);
                    let vc = Vector3::new(tw[3], tw[4], tw[5]);
                    let r = kin.body_rotation(BodyId(i));
                    let ic = r * b.inertia.inertia_about_com() * r.transpose();
                    t_direct += 0.5 * b.inertia.mass * vc.norm_squared() + 0.5 * w.dot(&(ic * w));
                }
                let t_rec = dynamics.kinetic_energy(&model, &q, &v).unwrap();
                assert!((t_m - t_direct).abs() < 1e-10 * t_direct, "{t_m} vs {t_direct}");
                assert!((t_rec - t_direct).abs() < 1e-10 * t_direct);
            }
        }
    }

    #[test]
    fn single_free_body_has_its_spatial_inertia_as_mass_matrix() {
        let urdf = r#"<robot name="box"><link name="b"><inertial>
            <origin xyz="0.1 -0.2 0.3" rpy="0.4 0.5 0.6"/><mass value="2"/>
            <inertia ixx="0.3" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.25"/>
            </inertial></link></robot>"#;
        let model = Model::from_urdf_str(urdf, "box.urdf").unwrap();
        let mut dynamics = Dynamics::new(&model);
        let mut rng = Rng::new(15);
        let q = random_configuration(&model, &mut rng);
        let mut m = DMatrix::zeros(6, 6);
        dynamics.mass_matrix(&model, &q, &mut m).unwrap();
        let i6 = model.bodies()[0].inertia.to_matrix();
        assert!((m - DMatrix::from_iterator(6, 6, i6.iter().copied())).norm() < 1e-14);
        // h(ν) without gravity is ν ×* I ν (RBDA eq. 2.75, Euler's equation in body coords).
        let v = rng.dvec(6, 1.0);
        let mut c = DVector::zeros(6);
        dynamics.coriolis_forces(&model, &q, &v, &mut c).unwrap();
        let tw = MotionVector::from_vector6(&nalgebra::Vector6::from_iterator(v.iter().copied()));
        let expect = tw.cross_force(&model.bodies()[0].inertia.mul_motion(&tw));
        for r in 0..6 {
            assert!((c[r] - expect.to_vector6()[r]).abs() < 1e-14);
        }
    }

    #[test]
    fn dimension_errors() {
        let model = testbot();
        let mut dynamics = Dynamics::new(&model);
        let q = Configuration::zero(&model);
        let nv = model.nv();
        let mut tau = DVector::zeros(nv);
        let short = DVector::zeros(nv - 1);
        let err = dynamics.rnea(&model, &q, &short, &DVector::zeros(nv), &mut tau).unwrap_err();
        assert_eq!(err.to_string(), "generalized velocity: expected 10, found 9");
        let mut m = DMatrix::zeros(nv, nv - 1);
        assert!(dynamics.mass_matrix(&model, &q, &mut m).is_err());
        let other = lola();
        assert!(dynamics.gravity_forces(&other, &Configuration::zero(&other), &mut DVector::zeros(30)).is_err());
    }
}
