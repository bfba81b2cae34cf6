//! Spatial (6-D) vector algebra after Featherstone, *Rigid Body Dynamics Algorithms* (2008),
//! chapter 2 ("RBDA" below).
//!
//! Ordering convention, used everywhere in [`crate::model`]: **angular part first, linear part
//! second**, as in RBDA.
//!
//! - A motion vector (velocity, acceleration) in frame `A` is `[ω; v_O]`: the angular velocity
//!   and the velocity of the body-fixed point that coincides with `A`'s origin `O`, both in
//!   `A` coordinates.
//! - A force vector (wrench) in frame `A` is `[n_O; f]`: the moment about `O` and the force,
//!   both in `A` coordinates.
//! - [`SpatialTransform`] `B_X_A` maps motion vectors from `A` to `B` coordinates (RBDA eq. 2.24);
//!   its dual `B_X_A^*` maps force vectors; `A_X_B^*` = `B_X_A^T` maps forces back from `B` to `A`.
//!
//! All types are `Copy` and stack-allocated so the dynamics hot paths never allocate.

use nalgebra::{Isometry3, Matrix3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};
use std::ops::{Add, AddAssign, Mul, Neg, Sub};

/// Skew-symmetric cross-product matrix: `skew(a) * b == a × b`.
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// A spatial motion vector `[angular; linear]` (RBDA section 2.2).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MotionVector {
    /// Angular velocity (or acceleration) ω.
    pub ang: Vector3<f64>,
    /// Linear velocity of the body point at the frame origin.
    pub lin: Vector3<f64>,
}

/// A spatial force vector (wrench) `[moment about origin; force]` (RBDA section 2.7).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ForceVector {
    /// Moment about the frame origin.
    pub ang: Vector3<f64>,
    /// Force.
    pub lin: Vector3<f64>,
}

impl MotionVector {
    /// The zero motion.
    pub fn zero() -> Self {
        Self::default()
    }

    /// From angular and linear parts.
    pub fn new(ang: Vector3<f64>, lin: Vector3<f64>) -> Self {
        Self { ang, lin }
    }

    /// From a 6-vector `[ang; lin]`.
    pub fn from_vector6(v: &Vector6<f64>) -> Self {
        Self { ang: Vector3::new(v[0], v[1], v[2]), lin: Vector3::new(v[3], v[4], v[5]) }
    }

    /// As a 6-vector `[ang; lin]`.
    pub fn to_vector6(&self) -> Vector6<f64> {
        Vector6::new(self.ang.x, self.ang.y, self.ang.z, self.lin.x, self.lin.y, self.lin.z)
    }

    /// Spatial cross product for motions, `self × m` (RBDA eq. 2.31, `crm`).
    pub fn cross_motion(&self, m: &MotionVector) -> MotionVector {
        MotionVector { ang: self.ang.cross(&m.ang), lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang) }
    }

    /// Spatial cross product for forces, `self ×* f` (RBDA eq. 2.32, `crf`).
    pub fn cross_force(&self, f: &ForceVector) -> ForceVector {
        ForceVector { ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin), lin: self.ang.cross(&f.lin) }
    }

    /// Scalar product with a force (power), `m · f`.
    pub fn dot(&self, f: &ForceVector) -> f64 {
        self.ang.dot(&f.ang) + self.lin.dot(&f.lin)
    }
}

impl ForceVector {
    /// The zero force.
    pub fn zero() -> Self {
        Self::default()
    }

    /// From moment and force.
    pub fn new(ang: Vector3<f64>, lin: Vector3<f64>) -> Self {
        Self { ang, lin }
    }

    /// From a 6-vector `[moment; force]`.
    pub fn from_vector6(v: &Vector6<f64>) -> Self {
        Self { ang: Vector3::new(v[0], v[1], v[2]), lin: Vector3::new(v[3], v[4], v[5]) }
    }

    /// As a 6-vector `[moment; force]`.
    pub fn to_vector6(&self) -> Vector6<f64> {
        Vector6::new(self.ang.x, self.ang.y, self.ang.z, self.lin.x, self.lin.y, self.lin.z)
    }
}

macro_rules! impl_linear_ops {
    ($t:ty) => {
        impl Add for $t {
            type Output = $t;
            fn add(self, o: $t) -> $t {
                Self { ang: self.ang + o.ang, lin: self.lin + o.lin }
            }
        }
        impl Sub for $t {
            type Output = $t;
            fn sub(self, o: $t) -> $t {
                Self { ang: self.ang - o.ang, lin: self.lin - o.lin }
            }
        }
        impl Neg for $t {
            type Output = $t;
            fn neg(self) -> $t {
                Self { ang: -self.ang, lin: -self.lin }
            }
        }
        impl Mul<f64> for $t {
            type Output = $t;
            fn mul(self, s: f64) -> $t {
                Self { ang: self.ang * s, lin: self.lin * s }
            }
        }
        impl AddAssign for $t {
            fn add_assign(&mut self, o: $t) {
                self.ang += o.ang;
                self.lin += o.lin;
            }
        }
    };
}
impl_linear_ops!(MotionVector);
impl_linear_ops!(ForceVector);

/// A Plücker coordinate transform `B_X_A` from frame `A` to frame `B` (RBDA eq. 2.24):
/// `B_X_A = [E 0; -E r× E]`, where `E` (`rot`) rotates `A` coordinates into `B` coordinates
/// and `r` (`trans`) is the position of `B`'s origin relative to `A`'s origin in `A`
/// coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialTransform {
    /// `E = B_R_A`: maps `A` coordinates to `B` coordinates.
    pub rot: Matrix3<f64>,
    /// `r`: `B`'s origin in `A` coordinates.
    pub trans: Vector3<f64>,
}

impl Default for SpatialTransform {
    fn default() -> Self {
        Self::identity()
    }
}

impl SpatialTransform {
    /// The identity transform.
    pub fn identity() -> Self {
        Self { rot: Matrix3::identity(), trans: Vector3::zeros() }
    }

    /// From `E` and `r` as defined on the type.
    pub fn new(rot: Matrix3<f64>, trans: Vector3<f64>) -> Self {
        Self { rot, trans }
    }

    /// `B_X_A` from the pose of `B` in `A` (`a_T_b`: `p_A = R p_B + t`): `E = Rᵀ`, `r = t`.
    pub fn from_pose(a_t_b: &Isometry3<f64>) -> Self {
        Self { rot: a_t_b.rotation.to_rotation_matrix().into_inner().transpose(), trans: a_t_b.translation.vector }
    }

    /// The pose of `B` in `A` (inverse of [`Self::from_pose`]).
    pub fn to_pose(&self) -> Isometry3<f64> {
        let r = nalgebra::Rotation3::from_matrix_unchecked(self.rot.transpose());
        Isometry3::from_parts(Translation3::from(self.trans), UnitQuaternion::from_rotation_matrix(&r))
    }

    /// `B_X_A m`: a motion vector from `A` to `B` coordinates.
    pub fn apply_motion(&self, m: &MotionVector) -> MotionVector {
        MotionVector { ang: self.rot * m.ang, lin: self.rot * (m.lin - self.trans.cross(&m.ang)) }
    }

    /// `B_X_A^* f`: a force vector from `A` to `B` coordinates.
    pub fn apply_force(&self, f: &ForceVector) -> ForceVector {
        ForceVector { ang: self.rot * (f.ang - self.trans.cross(&f.lin)), lin: self.rot * f.lin }
    }

    /// `A_X_B m = (B_X_A)⁻¹ m`: a motion vector from `B` back to `A` coordinates.
    pub fn inv_apply_motion(&self, m: &MotionVector) -> MotionVector {
        let ang = self.rot.tr_mul(&m.ang);
        MotionVector { ang, lin: self.rot.tr_mul(&m.lin) + self.trans.cross(&ang) }
    }

    /// `A_X_B^* f = (B_X_A)ᵀ f`: a force vector from `B` back to `A` coordinates.
    pub fn inv_apply_force(&self, f: &ForceVector) -> ForceVector {
        let lin = self.rot.tr_mul(&f.lin);
        ForceVector { ang: self.rot.tr_mul(&f.ang) + self.trans.cross(&lin), lin }
    }

    /// Composition `C_X_A = self * a`, where `self = C_X_B` and `a = B_X_A`.
    pub fn compose(&self, b_x_a: &SpatialTransform) -> SpatialTransform {
        SpatialTransform { rot: self.rot * b_x_a.rot, trans: b_x_a.trans + b_x_a.rot.tr_mul(&self.trans) }
    }

    /// The inverse `A_X_B`.
    pub fn inverse(&self) -> SpatialTransform {
        SpatialTransform { rot: self.rot.transpose(), trans: -(self.rot * self.trans) }
    }

    /// The 6×6 motion-transform matrix `[E 0; -E r× E]` (for tests and debugging).
    pub fn to_matrix(&self) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        let erx = -self.rot * skew(&self.trans);
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rot);
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.rot);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&erx);
        m
    }
}

/// A rigid-body spatial inertia (RBDA eq. 2.63) about a frame origin `O`:
/// `I = [Ī  h×; -h×  m 1]` with mass `m`, first mass moment `h = m c` (`c` the CoM in the
/// frame) and rotational inertia `Ī = I_c - m c× c×` about `O`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialInertia {
    /// Mass `m` \[kg\].
    pub mass: f64,
    /// First mass moment `h = m c` \[kg m\].
    pub h: Vector3<f64>,
    /// Rotational inertia about the frame origin, `Ī` \[kg m²\].
    pub ibar: Matrix3<f64>,
}

impl Default for SpatialInertia {
    fn default() -> Self {
        Self::zero()
    }
}

impl SpatialInertia {
    /// Zero inertia (a massless frame).
    pub fn zero() -> Self {
        Self { mass: 0.0, h: Vector3::zeros(), ibar: Matrix3::zeros() }
    }

    /// From mass, CoM `c` and rotational inertia `inertia_com` about the CoM, all in the frame
    /// (RBDA eq. 2.63).
    pub fn from_com(mass: f64, com: Vector3<f64>, inertia_com: Matrix3<f64>) -> Self {
        let cx = skew(&com);
        Self { mass, h: com * mass, ibar: inertia_com - cx * cx * mass }
    }

    /// The centre of mass in the frame (the origin for a massless inertia).
    pub fn com(&self) -> Vector3<f64> {
        if self.mass > 0.0 { self.h / self.mass } else { Vector3::zeros() }
    }

    /// The rotational inertia about the CoM, in the frame's axes.
    pub fn inertia_about_com(&self) -> Matrix3<f64> {
        if self.mass > 0.0 {
            let hx = skew(&self.h);
            self.ibar + hx * hx / self.mass
        } else {
            self.ibar
        }
    }

    /// `I m`: the momentum of a body moving with `m` (RBDA eq. 2.63 applied to a motion).
    pub fn mul_motion(&self, m: &MotionVector) -> ForceVector {
        ForceVector { ang: self.ibar * m.ang + self.h.cross(&m.lin), lin: m.lin * self.mass - self.h.cross(&m.ang) }
    }

    /// `½ vᵀ I v`: the kinetic energy of a body moving with `v`.
    pub fn kinetic_energy(&self, v: &MotionVector) -> f64 {
        0.5 * v.dot(&self.mul_motion(v))
    }

    /// Expresses an inertia given in frame `B` in frame `A`: `A_I = B_X_Aᵀ B_I B_X_A`, with
    /// `x = B_X_A` (RBDA eq. 2.66, used to accumulate composite inertias, Table 6.2).
    pub fn transform_to_parent(&self, x: &SpatialTransform) -> SpatialInertia {
        let e_t_h = x.rot.tr_mul(&self.h);
        let h_a = e_t_h + x.trans * self.mass;
        let rx = skew(&x.trans);
        let ibar = x.rot.tr_mul(&(self.ibar * x.rot)) - rx * skew(&e_t_h) - skew(&h_a) * rx;
        SpatialInertia { mass: self.mass, h: h_a, ibar }
    }

    /// The 6×6 matrix `[Ī h×; -h× m1]` (for tests and debugging).
    pub fn to_matrix(&self) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        let hx = skew(&self.h);
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.ibar);
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&hx);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-hx));
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&(Matrix3::identity() * self.mass));
        m
    }
}

impl Add for SpatialInertia {
    type Output = SpatialInertia;
    fn add(self, o: SpatialInertia) -> SpatialInertia {
        SpatialInertia { mass: self.mass + o.mass, h: self.h + o.h, ibar: self.ibar + o.ibar }
    }
}

impl AddAssign for SpatialInertia {
    fn add_assign(&mut self, o: SpatialInertia) {
        self.mass += o.mass;
        self.h += o.h;
        self.ibar += o.ibar;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::test_util::Rng;

    fn rand_transform(rng: &mut Rng) -> SpatialTransform {
        let q = UnitQuaternion::from_scaled_axis(rng.vec3(2.0));
        SpatialTransform::from_pose(&Isometry3::from_parts(Translation3::from(rng.vec3(1.0)), q))
    }

    fn rand_inertia(rng: &mut Rng) -> SpatialInertia {
        let m = rng.uniform(0.5, 3.0);
        let d = Matrix3::from_diagonal(&Vector3::new(rng.uniform(0.1, 0.3), rng.uniform(0.1, 0.3), rng.uniform(0.1, 0.3)));
        let r = UnitQuaternion::from_scaled_axis(rng.vec3(2.0)).to_rotation_matrix().into_inner();
        SpatialInertia::from_com(m, rng.vec3(0.5), r * d * r.transpose())
    }

    fn m6(v: &MotionVector) -> Vector6<f64> {
        v.to_vector6()
    }

    #[test]
    fn transform_actions_match_the_6x6_matrices() {
        let mut rng = Rng::new(11);
        for _ in 0..20 {
            let x = rand_transform(&mut rng);
            let m = MotionVector::from_vector6(&rng.vec6(1.0));
            let f = ForceVector::from_vector6(&rng.vec6(1.0));
            let xm = x.to_matrix();
            let xf = xm.try_inverse().unwrap().transpose(); // X^* = X^{-T}
            assert!((m6(&x.apply_motion(&m)) - xm * m.to_vector6()).norm() < 1e-12);
            assert!((x.apply_force(&f).to_vector6() - xf * f.to_vector6()).norm() < 1e-12);
            assert!((x.inv_apply_motion(&m).to_vector6() - xm.try_inverse().unwrap() * m.to_vector6()).norm() < 1e-12);
            assert!((x.inv_apply_force(&f).to_vector6() - xm.transpose() * f.to_vector6()).norm() < 1e-12);
            assert!((x.inverse().to_matrix() - xm.try_inverse().unwrap()).norm() < 1e-12);
            let y = rand_transform(&mut rng);
            assert!((x.compose(&y).to_matrix() - xm * y.to_matrix()).norm() < 1e-12);
            let back = SpatialTransform::from_pose(&x.to_pose());
            assert!((back.to_matrix() - xm).norm() < 1e-12);
        }
    }

    #[test]
    fn from_pose_maps_points_like_the_pose() {
        // A point fixed in B with coordinates p_B has A-coordinates a_T_b * p_B. The velocity of
        // a body translating with v (A coords) seen at B's origin in B coordinates is Rᵀ v.
        let mut rng = Rng::new(3);
        let pose = Isometry3::from_parts(Translation3::from(rng.vec3(1.0)), UnitQuaternion::from_scaled_axis(rng.vec3(2.0)));
        let x = SpatialTransform::from_pose(&pose);
        let w = rng.vec3(1.0);
        // Pure rotation about A's origin: the velocity of B's origin is w × t, in B coords.
        let vb = x.apply_motion(&MotionVector::new(w, Vector3::zeros()));
        let expect = pose.rotation.inverse() * w.cross(&pose.translation.vector);
        assert!((vb.lin - expect).norm() < 1e-12);
        assert!((vb.ang - pose.rotation.inverse() * w).norm() < 1e-12);
    }

    #[test]
    fn cross_products_match_matrices_and_duality() {
        let mut rng = Rng::new(5);
        for _ in 0..20 {
            let v = MotionVector::from_vector6(&rng.vec6(1.0));
            let m = MotionVector::from_vector6(&rng.vec6(1.0));
            let f = ForceVector::from_vector6(&rng.vec6(1.0));
            let mut crm = Matrix6::zeros();
            crm.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&v.ang));
            crm.fixed_view_mut::<3, 3>(3, 3).copy_from(&skew(&v.ang));
            crm.fixed_view_mut::<3, 3>(3, 0).copy_from(&skew(&v.lin));
            let crf = -crm.transpose();
            assert!((v.cross_motion(&m).to_vector6() - crm * m.to_vector6()).norm() < 1e-12);
            assert!((v.cross_force(&f).to_vector6() - crf * f.to_vector6()).norm() < 1e-12);
            // (v × m)·f = -m·(v ×* f)
            assert!((v.cross_motion(&m).dot(&f) + m.dot(&v.cross_force(&f))).abs() < 1e-12);
        }
    }

    #[test]
    fn inertia_transform_equals_xt_i_x_and_round_trips_the_com() {
        let mut rng = Rng::new(7);
        for _ in 0..20 {
            let i_b = rand_inertia(&mut rng);
            let x = rand_transform(&mut rng);
            let i_a = i_b.transform_to_parent(&x);
            let expect = x.to_matrix().transpose() * i_b.to_matrix() * x.to_matrix();
            assert!((i_a.to_matrix() - expect).norm() < 1e-12);
            assert!((i_a.to_matrix() - i_a.to_matrix().transpose()).norm() < 1e-12);
            // The CoM is the same point: c_A = r + Eᵀ c_B.
            let c_a = x.trans + x.rot.tr_mul(&i_b.com());
            assert!((i_a.com() - c_a).norm() < 1e-12);
            // Inertia about the CoM is just rotated.
            let ic = x.rot.tr_mul(&(i_b.inertia_about_com() * x.rot));
            assert!((i_a.inertia_about_com() - ic).norm() < 1e-12);
            let v = MotionVector::from_vector6(&rng.vec6(1.0));
            assert!((i_b.mul_motion(&v).to_vector6() - i_b.to_matrix() * v.to_vector6()).norm() < 1e-12);
            // Kinetic energy is frame independent: T(A) = T(B) for the same motion.
            let v_b = x.apply_motion(&v);
            assert!((i_a.kinetic_energy(&v) - i_b.kinetic_energy(&v_b)).abs() < 1e-12);
        }
    }
}
