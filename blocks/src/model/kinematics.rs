//! Floating-base configuration, forward kinematics, frame Jacobians and the centre of gravity.
//!
//! # Coordinates
//!
//! A configuration ([`Configuration`]) is the base (root link) pose in the world — position
//! `p` and orientation `R` as a unit quaternion — plus the `n` joint positions. It has `6 + n`
//! degrees of freedom (for LOLA `q ∈ R^30`, thesis section 3.2.3).
//!
//! A generalized velocity `ν ∈ R^(6+n)` (a `DVector`) is laid out as
//! `[ω_b; v_b; q̇]`, where `ω_b` is the base angular velocity and `v_b` the velocity of the
//! base origin, **both in base (body) coordinates** — Featherstone's choice for a floating base
//! (*Rigid Body Dynamics Algorithms*, 2008, section 9.4), so `ṗ = R v_b` and `Ṙ = R ω_b×`.
//! Generalized accelerations and forces use the same layout; the base part of a force is the
//! wrench `[moment about the base origin; force]` in base coordinates.
//!
//! # Jacobians
//!
//! [`Kinematics::frame_jacobian`] returns the 6 × (6+n) matrix `J` with
//! `[ω_f; ṗ_f] = J ν`, where `ω_f` is the angular velocity of the frame and `ṗ_f` the velocity
//! of the frame origin, **both in world coordinates** ("world-aligned": what a task-space
//! inverse kinematics on positions and orientations needs, thesis eq. (3.5)). Angular rows
//! first, as everywhere in [`crate::model`].
//!
//! The CoG Jacobian `J_G` (3 × (6+n)) gives the world velocity of the total centre of mass,
//! `ṙ_G = J_G ν`.

use super::error::ModelError;
use super::tree::{BodyId, FrameId, JointKind, Model};
use nalgebra::{DVector, Isometry3, Matrix3, Matrix3xX, Matrix6xX, Translation3, UnitQuaternion, Vector3};

/// A floating-base configuration: base pose in the world and joint positions.
#[derive(Clone, Debug, PartialEq)]
pub struct Configuration {
    /// Position of the base (root link) frame origin in the world \[m\].
    pub base_position: Vector3<f64>,
    /// Orientation of the base frame in the world (`p_world = R p_base + p`).
    pub base_orientation: UnitQuaternion<f64>,
    /// Joint positions in joint index order \[rad or m\].
    pub joints: DVector<f64>,
}

impl Configuration {
    /// Base at the world origin, upright, all joints at zero (for LOLA: standing straight).
    pub fn zero(model: &Model) -> Self {
        Self { base_position: Vector3::zeros(), base_orientation: UnitQuaternion::identity(), joints: DVector::zeros(model.n_joints()) }
    }

    /// The base pose as an isometry (world ← base).
    pub fn base_pose(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.base_position), self.base_orientation)
    }

    /// Checks that the configuration fits `model`.
    pub fn check(&self, model: &Model) -> Result<(), ModelError> {
        if self.joints.len() != model.n_joints() {
            return Err(ModelError::Dimension {
                what: "Configuration::joints",
                expected: model.n_joints().to_string(),
                found: self.joints.len().to_string(),
            });
        }
        Ok(())
    }

    /// Moves the configuration along the generalized velocity `v` (layout in the module doc)
    /// for `dt` seconds, first order: `p += R v_b dt`, `R ← R exp(ω_b dt)`, `q += q̇ dt`.
    pub fn integrate(&mut self, v: &DVector<f64>, dt: f64) -> Result<(), ModelError> {
        let n = self.joints.len();
        check_len("generalized velocity", v, 6 + n)?;
        let w = Vector3::new(v[0], v[1], v[2]);
        let vb = Vector3::new(v[3], v[4], v[5]);
        self.base_position += self.base_orientation * vb * dt;
        self.base_orientation *= UnitQuaternion::from_scaled_axis(w * dt);
        self.base_orientation.renormalize_fast();
        for k in 0..n {
            self.joints[k] += v[6 + k] * dt;
        }
        Ok(())
    }
}

pub(crate) fn check_len(what: &'static str, v: &DVector<f64>, n: usize) -> Result<(), ModelError> {
    if v.len() != n {
        return Err(ModelError::Dimension { what, expected: n.to_string(), found: v.len().to_string() });
    }
    Ok(())
}

/// The pose of body `i >= 1` relative to its parent body frame for joint position `q`
/// (`X_J X_tree` of RBDA section 4.2, as a rotation and translation).
#[inline]
pub(crate) fn joint_relative(model: &Model, i: usize, q: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let b = &model.bodies[i];
    let j = &model.joints[i - 1];
    match j.kind {
        JointKind::Revolute | JointKind::Continuous => {
            let rj = nalgebra::Rotation3::from_axis_angle(&j.axis, q);
            (b.tree_rot * rj.matrix(), b.tree_pos)
        }
        JointKind::Prismatic => (b.tree_rot, b.tree_pos + b.tree_rot * (j.axis.into_inner() * q)),
    }
}

/// `Some(a)` if body `i >= 1` hangs on a revolute (or continuous) joint about the unit
/// coordinate axis `e_a` with an identity origin rotation. Then `X_tree_rot Rot(e_a, q)` has
/// exact zeros and ones outside the plane of rotation (nalgebra's Rodrigues formula with
/// `u = e_a`, and `E · M = M` exactly), so column `a` of `R_p Rot(e_a, q)` is column `a` of
/// `R_p` and the others are `R_p,u cos q + R_p,v sin q` and `R_p,u (−sin q) + R_p,v cos q`
/// (`(u, v)` the cyclic successors of `a`), in the operation order of nalgebra's 3 × 3
/// product (`((A_0 b_0 + A_1 b_1) + A_2 b_2)`, the zero terms adding ±0) — bitwise the
/// general product up to the sign of exact zeros (`Kinematics::compute`'s test).
#[inline]
fn principal_axis(model: &Model, i: usize) -> Option<usize> {
    let j = &model.joints[i - 1];
    if !matches!(j.kind, JointKind::Revolute | JointKind::Continuous) || model.bodies[i].tree_rot != Matrix3::identity() {
        return None;
    }
    let a = j.axis.into_inner();
    (0..3).find(|&k| a == Vector3::ith(k, 1.0))
}

/// Forward-kinematics results for one configuration, with reusable buffers.
///
/// [`Kinematics::update`] computes the world pose of every body and frame, the world joint
/// axes, and the subtree masses/CoMs; the query methods then read these without allocating.
/// A new `Kinematics` holds the zero configuration.
#[derive(Clone, Debug)]
pub struct Kinematics {
    base_rot: Matrix3<f64>,
    base_pos: Vector3<f64>,
    body_rot: Vec<Matrix3<f64>>,
    body_pos: Vec<Vector3<f64>>,
    body_pose: Vec<Isometry3<f64>>,
    frame_pose: Vec<Isometry3<f64>>,
    /// World axis of joint `k` (body `k + 1`).
    axis_world: Vec<Vector3<f64>>,
    subtree_mass: Vec<f64>,
    /// First mass moment of each subtree about the world origin (Σ m c).
    subtree_moment: Vec<Vector3<f64>>,
    n_joints: usize,
    /// `body_pose` and `frame_pose` belong to the last update (false after
    /// [`Kinematics::update_bodies`]).
    poses_current: bool,
}

impl Kinematics {
    /// Buffers for `model`, filled for the zero configuration.
    pub fn new(model: &Model) -> Self {
        let nb = model.bodies.len();
        let mut k = Self {
            base_rot: Matrix3::identity(),
            base_pos: Vector3::zeros(),
            body_rot: vec![Matrix3::identity(); nb],
            body_pos: vec![Vector3::zeros(); nb],
            body_pose: vec![Isometry3::identity(); nb],
            frame_pose: vec![Isometry3::identity(); model.frames.len()],
            axis_world: vec![Vector3::zeros(); model.joints.len()],
            subtree_mass: vec![0.0; nb],
            subtree_moment: vec![Vector3::zeros(); nb],
            n_joints: model.joints.len(),
            poses_current: true,
        };
        k.compute(model, &Configuration::zero(model), true);
        k
    }

    /// Forward kinematics of every body and frame for `q` (no allocation).
    pub fn update(&mut self, model: &Model, q: &Configuration) -> Result<(), ModelError> {
        self.check_update(model, q)?;
        self.compute(model, q, true);
        Ok(())
    }

    /// The part of [`Kinematics::update`] that the Jacobians and the CoG need: body rotations
    /// and positions, world joint axes, subtree masses and moments — without the world poses
    /// (unit quaternions) of all bodies and frames, which cost about half of a full update.
    /// Afterwards [`Kinematics::body_pose`], [`Kinematics::frame_pose`],
    /// [`Kinematics::frame_position`] and [`Kinematics::frame_poses`] are stale (they panic in
    /// debug builds); [`Kinematics::compute_frame_pose`] gives a frame's pose on demand, bit
    /// for bit what `update` would have stored. Everything else (including
    /// [`Kinematics::frame_jacobian`]) is as after `update`.
    pub fn update_bodies(&mut self, model: &Model, q: &Configuration) -> Result<(), ModelError> {
        self.check_update(model, q)?;
        self.compute(model, q, false);
        Ok(())
    }

    fn check_update(&self, model: &Model, q: &Configuration) -> Result<(), ModelError> {
        q.check(model)?;
        if self.n_joints != model.n_joints() || self.frame_pose.len() != model.frames.len() {
            return Err(ModelError::Dimension {
                what: "Kinematics buffers (made for another model)",
                expected: format!("{} joints", model.n_joints()),
                found: format!("{} joints", self.n_joints),
            });
        }
        Ok(())
    }

    /// World pose of body `i` from its rotation matrix and position (the one formula behind
    /// `body_pose`, `frame_pose` and `compute_frame_pose`, so that they agree bit for bit).
    #[inline]
    fn pose_of_body(&self, i: usize) -> Isometry3<f64> {
        let rot = nalgebra::Rotation3::from_matrix_unchecked(self.body_rot[i]);
        Isometry3::from_parts(Translation3::from(self.body_pos[i]), UnitQuaternion::from_rotation_matrix(&rot))
    }

    fn compute(&mut self, model: &Model, q: &Configuration, poses: bool) {
        self.base_rot = q.base_orientation.to_rotation_matrix().into_inner();
        self.base_pos = q.base_position;
        self.body_rot[0] = self.base_rot;
        self.body_pos[0] = self.base_pos;
        for i in 1..model.bodies.len() {
            let p = model.parent_index(i);
            if let Some(ax) = principal_axis(model, i) {
                // Revolute about a unit coordinate axis with no origin rotation (every joint
                // of LOLA): the two columns of `R_p Rot(axis, q)` that change, bit for bit the
                // general path below (`principal_axis` doc).
                let b = &model.bodies[i];
                let (s, c) = q.joints[i - 1].sin_cos();
                let rp = self.body_rot[p];
                self.body_pos[i] = self.body_pos[p] + rp * b.tree_pos;
                let (u, v) = ((ax + 1) % 3, (ax + 2) % 3);
                let (cu, cv) = (rp.column(u).into_owned(), rp.column(v).into_owned());
                let r = &mut self.body_rot[i];
                r.set_column(ax, &rp.column(ax));
                r.set_column(u, &(cu * c + cv * s));
                r.set_column(v, &(cu * -s + cv * c));
                self.axis_world[i - 1] = rp.column(ax).into_owned();
            } else {
                let (r, t) = joint_relative(model, i, q.joints[i - 1]);
                self.body_pos[i] = self.body_pos[p] + self.body_rot[p] * t;
                self.body_rot[i] = self.body_rot[p] * r;
                self.axis_world[i - 1] = self.body_rot[i] * model.joints[i - 1].axis.into_inner();
            }
        }
        if poses {
            for i in 0..model.bodies.len() {
                self.body_pose[i] = self.pose_of_body(i);
            }
            for (fp, fr) in self.frame_pose.iter_mut().zip(model.frames.iter()) {
                *fp = self.body_pose[fr.body.0] * fr.placement;
            }
        }
        self.poses_current = poses;
        for i in 0..model.bodies.len() {
            let inertia = &model.bodies[i].inertia;
            self.subtree_mass[i] = inertia.mass;
            self.subtree_moment[i] = self.body_pos[i] * inertia.mass + self.body_rot[i] * inertia.h;
        }
        for i in (1..model.bodies.len()).rev() {
            let p = model.parent_index(i);
            self.subtree_mass[p] += self.subtree_mass[i];
            let m = self.subtree_moment[i];
            self.subtree_moment[p] += m;
        }
    }

    /// World pose of a body frame (after [`Kinematics::update`]).
    pub fn body_pose(&self, b: BodyId) -> &Isometry3<f64> {
        self.debug_check_poses();
        &self.body_pose[b.0]
    }

    /// World rotation matrix of a body frame.
    pub fn body_rotation(&self, b: BodyId) -> &Matrix3<f64> {
        &self.body_rot[b.0]
    }

    /// World position of a body frame origin.
    pub fn body_position(&self, b: BodyId) -> &Vector3<f64> {
        &self.body_pos[b.0]
    }

    /// World pose of a frame (after [`Kinematics::update`]).
    pub fn frame_pose(&self, f: FrameId) -> &Isometry3<f64> {
        self.debug_check_poses();
        &self.frame_pose[f.0]
    }

    /// World position of a frame origin (after [`Kinematics::update`]).
    pub fn frame_position(&self, f: FrameId) -> Vector3<f64> {
        self.debug_check_poses();
        self.frame_pose[f.0].translation.vector
    }

    /// World poses of all frames, in [`Model::frames`] order (after [`Kinematics::update`]).
    pub fn frame_poses(&self) -> &[Isometry3<f64>] {
        self.debug_check_poses();
        &self.frame_pose
    }

    /// Whether the stored body and frame poses belong to the last update (false after
    /// [`Kinematics::update_bodies`]).
    pub fn poses_current(&self) -> bool {
        self.poses_current
    }

    #[inline]
    fn debug_check_poses(&self) {
        debug_assert!(self.poses_current, "Kinematics: body/frame poses read after update_bodies (use update or compute_frame_pose)");
    }

    /// World pose of frame `f` computed now from the body state of the last update (either
    /// kind); equal bit for bit to [`Kinematics::frame_pose`] after [`Kinematics::update`].
    pub fn compute_frame_pose(&self, model: &Model, f: FrameId) -> Result<Isometry3<f64>, ModelError> {
        let frame = self.frame_of(model, f)?;
        Ok(self.pose_of_body(frame.body.0) * frame.placement)
    }

    fn frame_of<'m>(&self, model: &'m Model, f: FrameId) -> Result<&'m super::tree::Frame, ModelError> {
        match model.frames.get(f.0) {
            Some(frame) if f.0 < self.frame_pose.len() && frame.body.0 < self.body_pos.len() => Ok(frame),
            _ => Err(ModelError::Dimension {
                what: "frame id (from another model?)",
                expected: format!("< {}", self.frame_pose.len()),
                found: f.0.to_string(),
            }),
        }
    }

    /// World unit axis of joint `k` (index into [`Model::joints`]).
    pub fn joint_axis(&self, k: usize) -> &Vector3<f64> {
        &self.axis_world[k]
    }

    /// Total centre of gravity in the world \[m\].
    pub fn com(&self) -> Vector3<f64> {
        self.subtree_moment[0] / self.subtree_mass[0]
    }

    /// World centre of mass of one body (with its merged fixed links).
    pub fn body_com(&self, model: &Model, b: BodyId) -> Vector3<f64> {
        self.body_pos[b.0] + self.body_rot[b.0] * model.bodies[b.0].inertia.com()
    }

    fn check_cols(&self, model: &Model, what: &'static str, rows: usize, cols: usize) -> Result<(), ModelError> {
        if model.bodies.len() != self.body_pos.len() || model.frames.len() != self.frame_pose.len() {
            return Err(ModelError::Dimension {
                what: "Kinematics buffers (made for another model)",
                expected: format!("{} bodies", model.bodies.len()),
                found: format!("{} bodies", self.body_pos.len()),
            });
        }
        let nv = 6 + self.n_joints;
        if cols != nv {
            return Err(ModelError::Dimension { what, expected: format!("{rows}x{nv}"), found: format!("{rows}x{cols}") });
        }
        Ok(())
    }

    /// World-aligned Jacobian (see the module doc) of the point with world position `point`
    /// rigidly attached to body `b`. Columns of joints that do not move `b` are zero.
    pub fn point_jacobian(&self, model: &Model, b: BodyId, point: &Vector3<f64>, jac: &mut Matrix6xX<f64>) -> Result<(), ModelError> {
        self.check_cols(model, "point Jacobian", 6, jac.ncols())?;
        if b.0 >= self.body_pos.len() {
            return Err(ModelError::Dimension {
                what: "body id (from another model?)",
                expected: format!("< {}", self.body_pos.len()),
                found: b.0.to_string(),
            });
        }
        jac.fill(0.0);
        // Base: ω = R ω_b, ṗ = R v_b + (R ω_b) × (p − p_b) = R v_b − (p − p_b)× R ω_b.
        let r = &self.base_rot;
        let lever = point - self.base_pos;
        let cross = -super::spatial::skew(&lever) * r;
        jac.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
        jac.fixed_view_mut::<3, 3>(3, 0).copy_from(&cross);
        jac.fixed_view_mut::<3, 3>(3, 3).copy_from(r);
        let mut i = b.0;
        while i != 0 {
            let k = i - 1;
            let (ang, lin) = self.point_jacobian_column(model, k, point);
            jac.fixed_view_mut::<3, 1>(0, 6 + k).copy_from(&ang);
            jac.fixed_view_mut::<3, 1>(3, 6 + k).copy_from(&lin);
            i = model.parent_index(i);
        }
        Ok(())
    }

    /// Column `6 + k` of [`Kinematics::point_jacobian`] (angular, linear) for a point with
    /// world position `point` on a body that joint `k` moves (`Model::joint_moves_body`; for
    /// other bodies the column is zero, which is not checked here). Bit for bit the column
    /// `point_jacobian` writes. Panics if `k >= n_joints`.
    #[inline]
    pub fn point_jacobian_column(&self, model: &Model, k: usize, point: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let a = self.axis_world[k];
        match model.joints[k].kind {
            JointKind::Revolute | JointKind::Continuous => (a, a.cross(&(point - self.body_pos[k + 1]))),
            JointKind::Prismatic => (Vector3::zeros(), a),
        }
    }

    /// World-aligned 6 × (6+n) Jacobian of frame `f` (module doc): `[ω_f; ṗ_f] = J ν`.
    pub fn frame_jacobian(&self, model: &Model, f: FrameId, jac: &mut Matrix6xX<f64>) -> Result<(), ModelError> {
        let frame = self.frame_of(model, f)?;
        let p = if self.poses_current {
            self.frame_pose[f.0].translation.vector
        } else {
            self.compute_frame_pose(model, f)?.translation.vector
        };
        self.point_jacobian(model, frame.body, &p, jac)
    }

    /// CoG Jacobian, 3 × (6+n): `ṙ_G = J_G ν` (world coordinates). Column of joint `k` is
    /// `(m_sub/m) a × (c_sub − o)` with the mass `m_sub` and CoM `c_sub` of the subtree it moves.
    pub fn com_jacobian(&self, model: &Model, jac: &mut Matrix3xX<f64>) -> Result<(), ModelError> {
        self.check_cols(model, "CoG Jacobian", 3, jac.ncols())?;
        jac.fill(0.0);
        let m = self.subtree_mass[0];
        let c = self.subtree_moment[0] / m;
        let r = &self.base_rot;
        let cross = -super::spatial::skew(&(c - self.base_pos)) * r;
        jac.fixed_view_mut::<3, 3>(0, 0).copy_from(&cross);
        jac.fixed_view_mut::<3, 3>(0, 3).copy_from(r);
        for k in 0..model.bodies.len() - 1 {
            let col = self.com_jacobian_column(model, k);
            jac.fixed_view_mut::<3, 1>(0, 6 + k).copy_from(&col);
        }
        Ok(())
    }

    /// Column `6 + k` of [`Kinematics::com_jacobian`], bit for bit. Panics if
    /// `k >= n_joints`.
    #[inline]
    pub fn com_jacobian_column(&self, model: &Model, k: usize) -> Vector3<f64> {
        let i = k + 1;
        let m = self.subtree_mass[0];
        let a = self.axis_world[k];
        let ms = self.subtree_mass[i];
        match model.joints[k].kind {
            JointKind::Revolute | JointKind::Continuous => {
                // (m_sub/m) a × (c_sub − o) = a × (Σmc − m_sub o) / m
                a.cross(&(self.subtree_moment[i] - self.body_pos[i] * ms)) / m
            }
            JointKind::Prismatic => a * (ms / m),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::test_util::{Rng, lola, random_configuration, testbot};
    use crate::model::tree::JointId;
    use nalgebra::{Matrix3xX, Matrix6xX};

    const EPS: f64 = 1e-6;

    /// Central finite differences of a frame's world pose along each generalized velocity
    /// direction: column `c` is `[ω; ṗ]` for `ν = e_c`.
    fn fd_frame_jacobian(model: &Model, q: &Configuration, f: FrameId) -> Matrix6xX<f64> {
        let mut kin = Kinematics::new(model);
        let nv = model.nv();
        let mut jac = Matrix6xX::zeros(nv);
        for c in 0..nv {
            let mut e = DVector::zeros(nv);
            e[c] = 1.0;
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp.integrate(&e, EPS).unwrap();
            qm.integrate(&e, -EPS).unwrap();
            kin.update(model, &qp).unwrap();
            let tp = *kin.frame_pose(f);
            kin.update(model, &qm).unwrap();
            let tm = *kin.frame_pose(f);
            let w = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * EPS);
            let v = (tp.translation.vector - tm.translation.vector) / (2.0 * EPS);
            jac.fixed_view_mut::<3, 1>(0, c).copy_from(&w);
            jac.fixed_view_mut::<3, 1>(3, c).copy_from(&v);
        }
        jac
    }

    fn check_frame_jacobians(model: &Model, frames: &[&str], seed: u64, n_states: usize) {
        let mut rng = Rng::new(seed);
        let mut kin = Kinematics::new(model);
        let mut jac = Matrix6xX::zeros(model.nv());
        for _ in 0..n_states {
            let q = random_configuration(model, &mut rng);
            kin.update(model, &q).unwrap();
            for name in frames {
                let f = model.frame_id(name).unwrap();
                kin.frame_jacobian(model, f, &mut jac).unwrap();
                let fd = fd_frame_jacobian(model, &q, f);
                let err = (&jac - &fd).abs().max();
                assert!(err < 1e-6, "frame {name}: |J - J_fd|max = {err:e}");
                // Columns of joints that do not move the frame are zero.
                for (k, _) in model.joints().iter().enumerate() {
                    if !model.joint_moves_body(JointId(k), model.frame(f).body) {
                        assert_eq!(jac.column(6 + k).norm(), 0.0, "{name}, joint {k}");
                    }
                }
            }
        }
    }

    #[test]
    fn lola_frame_jacobians_match_finite_differences() {
        check_frame_jacobians(
            &lola(),
            &["l_sole_toe_out", "r_sole_heel_in", "l_sole", "r_fts", "head_camera", "l_hand", "imu", "upper_body"],
            1,
            6,
        );
    }

    #[test]
    fn testbot_frame_jacobians_match_finite_differences() {
        // Covers prismatic and continuous joints, rotated origins and merged fixed links.
        check_frame_jacobians(&testbot(), &["tip", "l1b", "l2", "l3", "l4", "torso"], 2, 10);
    }

    fn check_com_jacobian(model: &Model, seed: u64) {
        let mut rng = Rng::new(seed);
        let mut kin = Kinematics::new(model);
        let nv = model.nv();
        let mut jac = Matrix3xX::zeros(nv);
        for _ in 0..6 {
            let q = random_configuration(model, &mut rng);
            kin.update(model, &q).unwrap();
            kin.com_jacobian(model, &mut jac).unwrap();
            let mut fd = Matrix3xX::zeros(nv);
            for c in 0..nv {
                let mut e = DVector::zeros(nv);
                e[c] = 1.0;
                let (mut qp, mut qm) = (q.clone(), q.clone());
                qp.integrate(&e, EPS).unwrap();
                qm.integrate(&e, -EPS).unwrap();
                let mut k2 = Kinematics::new(model);
                k2.update(model, &qp).unwrap();
                let cp = k2.com();
                k2.update(model, &qm).unwrap();
                fd.set_column(c, &((cp - k2.com()) / (2.0 * EPS)));
            }
            let err = (&jac - &fd).abs().max();
            assert!(err < 1e-7, "|J_G - J_G,fd|max = {err:e}");
        }
    }

    #[test]
    fn com_jacobian_matches_finite_differences() {
        check_com_jacobian(&lola(), 3);
        check_com_jacobian(&testbot(), 4);
    }

    #[test]
    fn com_is_the_mass_weighted_mean_of_body_coms() {
        let model = lola();
        let mut rng = Rng::new(5);
        let mut kin = Kinematics::new(&model);
        let q = random_configuration(&model, &mut rng);
        kin.update(&model, &q).unwrap();
        let mut sum = Vector3::zeros();
        for (i, b) in model.bodies().iter().enumerate() {
            sum += kin.body_com(&model, BodyId(i)) * b.inertia.mass;
        }
        assert!((sum / model.total_mass() - kin.com()).norm() < 1e-12);
    }

    #[test]
    fn base_pose_moves_all_frames_rigidly() {
        let model = lola();
        let mut rng = Rng::new(6);
        let mut q = random_configuration(&model, &mut rng);
        let mut kin = Kinematics::new(&model);
        kin.update(&model, &q).unwrap();
        let moved: Vec<_> = kin.frame_poses().to_vec();
        let base = q.base_pose();
        q.base_position = Vector3::zeros();
        q.base_orientation = UnitQuaternion::identity();
        kin.update(&model, &q).unwrap();
        for (a, b) in moved.iter().zip(kin.frame_poses()) {
            let expect = base * b;
            assert!((a.translation.vector - expect.translation.vector).norm() < 1e-12);
            assert!(a.rotation.angle_to(&expect.rotation) < 1e-9);
        }
    }

    #[test]
    fn zero_configuration_matches_the_documented_geometry() {
        // graphs/robots/lola.urdf header: pelvis joints at z = 1.10 (base origin), sole at 0,
        // ankle 0.10, knee 0.52, hip 0.96 at y = ±0.09, head top 1.80.
        let model = lola();
        let kin = Kinematics::new(&model);
        let base_z = 1.10;
        let pos = |n: &str| kin.frame_position(model.frame_id(n).unwrap()) + Vector3::z() * base_z;
        let close = |a: Vector3<f64>, b: [f64; 3]| (a - Vector3::from(b)).norm() < 1e-12;
        assert!(close(pos("l_sole"), [0.0, 0.09, 0.0]));
        assert!(close(pos("r_sole"), [0.0, -0.09, 0.0]));
        assert!(close(pos("l_foot"), [0.0, 0.09, 0.10]));
        assert!(close(pos("l_shank"), [0.0, 0.09, 0.52]));
        assert!(close(pos("r_thigh"), [0.0, -0.09, 0.96]));
        assert!(close(pos("head_top"), [0.0, 0.0, 1.80]));
        assert!(close(pos("l_sole_heel_out"), [-0.08, 0.145, 0.0]));
        assert!(close(pos("r_sole_toe_out"), [0.16, -0.145, 0.0]));
        // All link frames are parallel to the world in the zero configuration.
        for p in kin.frame_poses() {
            assert!(p.rotation.angle() < 1e-12);
        }
    }

    /// The principal-axis path of `compute` is bitwise the general `R_p (X_tree Rot(axis, q))`
    /// product (`principal_axis`), including exactly zero joint angles.
    #[test]
    fn principal_axis_fast_path_is_bitwise_the_general_product() {
        // LOLA: every joint takes the fast path; testbot (prismatic, continuous, rotated
        // origins): some do not.
        for (model, all_fast) in [(lola(), true), (testbot(), false)] {
            let n = model.bodies.len();
            let fast = (1..n).filter(|&i| principal_axis(&model, i).is_some()).count();
            assert_eq!(fast == n - 1, all_fast, "{fast} fast joints of {}", n - 1);
            let mut rng = Rng::new(8);
            let mut kin = Kinematics::new(&model);
            for case in 0..20 {
                let mut q = random_configuration(&model, &mut rng);
                if case % 4 == 0 {
                    for k in (0..q.joints.len()).step_by(3) {
                        q.joints[k] = 0.0;
                    }
                }
                kin.update_bodies(&model, &q).unwrap();
                let (mut rot, mut pos, mut axis) = (vec![Matrix3::identity(); n], vec![Vector3::zeros(); n], vec![Vector3::zeros(); n - 1]);
                rot[0] = q.base_orientation.to_rotation_matrix().into_inner();
                pos[0] = q.base_position;
                for i in 1..n {
                    let p = model.parent_index(i);
                    let (r, t) = joint_relative(&model, i, q.joints[i - 1]);
                    pos[i] = pos[p] + rot[p] * t;
                    rot[i] = rot[p] * r;
                    axis[i - 1] = rot[i] * model.joints[i - 1].axis.into_inner();
                }
                assert_eq!(kin.body_rot, rot, "case {case}");
                assert_eq!(kin.body_pos, pos, "case {case}");
                assert_eq!(kin.axis_world, axis, "case {case}");
            }
        }
    }

    #[test]
    fn update_bodies_matches_update_bit_for_bit() {
        let model = lola();
        let mut rng = Rng::new(7);
        let (mut full, mut light) = (Kinematics::new(&model), Kinematics::new(&model));
        let (mut jf, mut jl) = (Matrix6xX::zeros(model.nv()), Matrix6xX::zeros(model.nv()));
        let (mut gf, mut gl) = (Matrix3xX::zeros(model.nv()), Matrix3xX::zeros(model.nv()));
        for _ in 0..5 {
            let q = random_configuration(&model, &mut rng);
            full.update(&model, &q).unwrap();
            light.update_bodies(&model, &q).unwrap();
            assert!(full.poses_current() && !light.poses_current());
            assert_eq!(full.com(), light.com());
            full.com_jacobian(&model, &mut gf).unwrap();
            light.com_jacobian(&model, &mut gl).unwrap();
            assert_eq!(gf, gl);
            for (k, frame) in model.frames().iter().enumerate() {
                let f = FrameId(k);
                assert_eq!(light.compute_frame_pose(&model, f).unwrap(), *full.frame_pose(f), "{}", frame.name);
                assert_eq!(full.compute_frame_pose(&model, f).unwrap(), *full.frame_pose(f), "{}", frame.name);
                full.frame_jacobian(&model, f, &mut jf).unwrap();
                light.frame_jacobian(&model, f, &mut jl).unwrap();
                assert_eq!(jf, jl, "{}", frame.name);
            }
        }
        assert!(light.compute_frame_pose(&model, FrameId(model.frames().len())).is_err());
    }

    #[test]
    fn wrong_sizes_are_errors_not_panics() {
        let model = testbot();
        let mut kin = Kinematics::new(&model);
        let mut q = Configuration::zero(&model);
        q.joints = DVector::zeros(3);
        assert!(matches!(kin.update(&model, &q), Err(ModelError::Dimension { .. })));
        let mut jac = Matrix6xX::zeros(5);
        let f = model.frame_id("tip").unwrap();
        let e = kin.frame_jacobian(&model, f, &mut jac).unwrap_err();
        assert_eq!(e.to_string(), "point Jacobian: expected 6x10, found 6x5");
        let mut jg = Matrix3xX::zeros(11);
        assert!(kin.com_jacobian(&model, &mut jg).is_err());
        let mut q = Configuration::zero(&model);
        assert!(q.integrate(&DVector::zeros(4), 0.1).is_err());
        // Buffers or ids of another model are errors, not out-of-bounds panics.
        let big = lola();
        let far = big.frame_id("r_sole_toe_in").unwrap();
        let mut jac = Matrix6xX::zeros(model.nv());
        assert!(kin.frame_jacobian(&model, far, &mut jac).is_err());
        let mut jac30 = Matrix6xX::zeros(big.nv());
        assert!(kin.frame_jacobian(&big, far, &mut jac30).is_err());
        assert!(kin.point_jacobian(&model, BodyId(20), &Vector3::zeros(), &mut jac).is_err());
        assert!(kin.update(&big, &Configuration::zero(&big)).is_err());
    }
}
