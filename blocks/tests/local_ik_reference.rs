//! The inverse kinematics of thesis eq. (3.5) against a frozen copy of its first
//! implementation (`ReferenceIk` below: nalgebra `Cholesky` on the dense 22 × 30 Jacobian, the
//! full forward kinematics of all frames per iteration). The fast implementation in
//! `gaitflow_blocks::local::ik` computes the same solution in a different summation order
//! (sparse rows, its own LLᵀ), so the two agree to round-off, not bitwise: every tick of every
//! scenario is compared with an absolute tolerance of 1e-9 on `q_d` (base pose and joints),
//! `q̇_d`, the CoG and its velocity, and exactly on the status flags and iteration counts.
//!
//! The reference is the code of commit c504dfd (`blocks/src/local/ik.rs`), unchanged except
//! for its name and the items it shares with the crate (params, status, `body_rotation`).

#![allow(dead_code, clippy::needless_range_loop)]

use gaitflow_blocks::local::JointVector;
use gaitflow_blocks::local::ik::{IkParams, IkStatus, InverseKinematics, body_angles, body_rotation, default_comfort, gear_ratio};
use gaitflow_blocks::model::{BodyId, Configuration, FrameId, Kinematics, Model};
use gaitflow_blocks::signals::{TaskSpace, TaskSpaceSample};
use nalgebra::{Cholesky, DVector, Matrix3, Matrix3xX, Matrix6xX, Rotation3, SMatrix, SVector, Vector3};

const NT: usize = 22;
const NV: usize = 30;
const NJ: usize = 24;
type Jac = SMatrix<f64, NT, NV>;
type VT = SVector<f64, NT>;
type VV = SVector<f64, NV>;

fn foot_rotation(a: &Vector3<f64>) -> Rotation3<f64> {
    Rotation3::from_euler_angles(a.x, a.y, a.z)
}

/// Angular velocity (left/spatial) of `f(x + ẋ t)` at `t = 0`, by a central difference.
fn spatial_rate(f: impl Fn(&Vector3<f64>) -> Rotation3<f64>, x: &Vector3<f64>, xd: &Vector3<f64>) -> Vector3<f64> {
    const H: f64 = 1e-5;
    let a = f(&(x + xd * H));
    let b = f(&(x - xd * H));
    (a * b.inverse()).scaled_axis() / (2.0 * H)
}

/// Rotation vector of `R_d Rᵀ` (robust to slightly non-orthonormal `R`).
fn log_err(rd: &Rotation3<f64>, r: &Matrix3<f64>) -> Vector3<f64> {
    let m = rd.matrix() * r.transpose();
    let v = Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]) * 0.5;
    let s = v.norm();
    let c = 0.5 * (m.trace() - 1.0);
    if c < 0.0 && s < 1e-6 {
        // Close to a half turn: go through the quaternion.
        let q = nalgebra::UnitQuaternion::from_matrix(&m);
        return q.scaled_axis();
    }
    let th = s.atan2(c);
    if s > 1e-300 { v * (th / s) } else { v }
}

#[derive(Debug, Clone)]
pub struct ReferenceIk {
    model: Model,
    kin: Kinematics,
    feet: [FrameId; 2],
    toe: [usize; 2],
    pan_tilt: [usize; 2],
    jac6: Matrix6xX<f64>,
    jac_g: Matrix3xX<f64>,
    jac: Jac,
    jw: Jac,
    q: Configuration,
    good: Configuration,
    dnu: DVector<f64>,
    qdot: VV,
    winv: VV,
    comfort: JointVector,
    lower: JointVector,
    upper: JointVector,
    gear: JointVector,
    eig: VT,
    alpha: f64,
    k_c: f64,
    k_l: f64,
    eps: f64,
    lambda_max: f64,
    max_iter: u32,
    init_iter: u32,
    tol: f64,
    max_step: f64,
    initialized: bool,
    status: IkStatus,
    cog: Vector3<f64>,
    cog_vel: Vector3<f64>,
}

/// Copies a configuration of the same model without allocating.
fn copy_config(dst: &mut Configuration, src: &Configuration) {
    dst.base_position = src.base_position;
    dst.base_orientation = src.base_orientation;
    dst.joints.copy_from(&src.joints);
}

fn finite_task(t: &TaskSpace) -> bool {
    t.to_vector().iter().all(|x| x.is_finite())
}

impl ReferenceIk {
    /// Builds the IK for `model` (must have 24 joints and the named frames).
    pub fn new(model: Model, p: &IkParams) -> Result<Self, String> {
        if model.n_joints() != NJ {
            return Err(format!("inverse kinematics needs a model with {NJ} joints, found {}", model.n_joints()));
        }
        let nums = [
            ("base_weight", p.base_weight, true),
            ("null_gain_per_s", p.null_gain_per_s, false),
            ("comfort_weight", p.comfort_weight, false),
            ("limit_weight", p.limit_weight, false),
            ("sigma_min", p.sigma_min, true),
            ("max_damping", p.max_damping, false),
            ("tolerance", p.tolerance, false),
            ("max_step_rad", p.max_step_rad, true),
        ];
        for (n, v, strict) in nums {
            if !v.is_finite() || v < 0.0 || (strict && v == 0.0) {
                return Err(format!("{n} must be finite and {}, found {v}", if strict { "> 0" } else { ">= 0" }));
            }
        }
        fn e<T>(r: Result<T, gaitflow_blocks::model::ModelError>) -> Result<T, String> {
            r.map_err(|e| e.to_string())
        }
        let feet = [e(model.frame_id(&p.foot_frames[0]))?, e(model.frame_id(&p.foot_frames[1]))?];
        let toe = [e(model.joint_id("r_toe"))?.index(), e(model.joint_id("l_toe"))?.index()];
        let pan_tilt = [e(model.joint_id("head_pan"))?.index(), e(model.joint_id("head_tilt"))?.index()];
        for n in p.comfort_pose_rad.keys().chain(p.joint_weights.keys()) {
            e(model.joint_id(n))?;
        }
        let mut winv = VV::from_element(1.0 / p.base_weight);
        let (mut comfort, mut lower, mut upper, mut gear) =
            (JointVector::zeros(), JointVector::zeros(), JointVector::zeros(), JointVector::zeros());
        for (k, j) in model.joints().iter().enumerate() {
            let (lo, hi) = (j.limits.lower, j.limits.upper);
            if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                return Err(format!("joint {} needs finite position limits, found [{lo}, {hi}]", j.name));
            }
            lower[k] = lo;
            upper[k] = hi;
            let margin = 0.1 * (hi - lo);
            let c = p.comfort_pose_rad.get(&j.name).copied().unwrap_or_else(|| default_comfort(&j.name));
            if !c.is_finite() {
                return Err(format!("comfort pose of {} must be finite, found {c}", j.name));
            }
            comfort[k] = c.clamp(lo + margin, hi - margin);
            gear[k] = gear_ratio(&j.name);
            let w = p.joint_weights.get(&j.name).copied().unwrap_or(1.0);
            if !(w.is_finite() && w > 0.0) {
                return Err(format!("joint weight of {} must be finite and > 0, found {w}", j.name));
            }
            winv[6 + k] = 1.0 / w;
        }
        let mut q = Configuration::zero(&model);
        q.joints.copy_from_slice(comfort.as_slice());
        let nv = model.nv();
        Ok(ReferenceIk {
            kin: Kinematics::new(&model),
            feet,
            toe,
            pan_tilt,
            jac6: Matrix6xX::zeros(nv),
            jac_g: Matrix3xX::zeros(nv),
            jac: Jac::zeros(),
            jw: Jac::zeros(),
            good: q.clone(),
            q,
            dnu: DVector::zeros(nv),
            qdot: VV::zeros(),
            winv,
            comfort,
            lower,
            upper,
            gear,
            eig: VT::from_element(1.0 / (NT as f64).sqrt()),
            alpha: p.null_gain_per_s,
            k_c: p.comfort_weight,
            k_l: p.limit_weight,
            eps: p.sigma_min,
            lambda_max: p.max_damping,
            max_iter: p.max_iterations.max(1),
            init_iter: p.init_iterations.max(1),
            tol: p.tolerance,
            max_step: p.max_step_rad,
            initialized: false,
            status: IkStatus::default(),
            cog: Vector3::zeros(),
            cog_vel: Vector3::zeros(),
            model,
        })
    }

    /// Loads the URDF at `path` and builds the IK.
    pub fn from_urdf(path: &std::path::Path, p: &IkParams) -> Result<Self, String> {
        let model = Model::from_urdf_file(path).map_err(|e| e.to_string())?;
        Self::new(model, p)
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The current joint-space target (base pose + joints).
    pub fn configuration(&self) -> &Configuration {
        &self.q
    }

    /// Starts from `q` at the next solve (no initial convergence phase).
    pub fn set_configuration(&mut self, q: &Configuration) -> Result<(), String> {
        q.check(&self.model).map_err(|e| e.to_string())?;
        copy_config(&mut self.q, q);
        copy_config(&mut self.good, q);
        self.initialized = true;
        Ok(())
    }

    /// Back to the comfort pose; the next valid target is solved to convergence.
    pub fn reset(&mut self) {
        self.q.base_position = Vector3::zeros();
        self.q.base_orientation = nalgebra::UnitQuaternion::identity();
        self.q.joints.copy_from_slice(self.comfort.as_slice());
        copy_config(&mut self.good, &self.q);
        self.qdot.fill(0.0);
        self.initialized = false;
        self.status = IkStatus::default();
    }

    pub fn set_null_gain(&mut self, alpha: f64) {
        self.alpha = alpha;
    }

    /// A target has been solved since construction or the last reset.
    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    pub fn status(&self) -> &IkStatus {
        &self.status
    }

    /// Joint lower and upper limits.
    pub fn limits(&self) -> (&JointVector, &JointVector) {
        (&self.lower, &self.upper)
    }

    /// Gear ratios (Table 3.1).
    pub fn gear_ratios(&self) -> &JointVector {
        &self.gear
    }

    /// `q_d` (joints).
    pub fn joints(&self, out: &mut JointVector) {
        out.copy_from_slice(self.q.joints.as_slice());
    }

    /// `q̇_d` (joints).
    pub fn joint_rates(&self, out: &mut JointVector) {
        out.copy_from(&self.qdot.fixed_rows::<NJ>(6));
    }

    /// Motor angles and rates `θ_d = i q_d`, `θ̇_d = i q̇_d`.
    pub fn motor(&self, theta: &mut JointVector, theta_dot: &mut JointVector) {
        for k in 0..NJ {
            theta[k] = self.gear[k] * self.q.joints[k];
            theta_dot[k] = self.gear[k] * self.qdot[6 + k];
        }
    }

    /// CoG of `q_d` and its velocity.
    pub fn cog(&self) -> (Vector3<f64>, Vector3<f64>) {
        (self.cog, self.cog_vel)
    }

    /// `H(q)` of the module doc for joint angles `q`.
    pub fn cost_h(&self, q: &DVector<f64>) -> f64 {
        let mut h = 0.0;
        for k in 0..NJ {
            let half = 0.5 * (self.upper[k] - self.lower[k]);
            let mid = 0.5 * (self.upper[k] + self.lower[k]);
            let c = (q[k] - self.comfort[k]) / half;
            let s = (q[k] - mid) / half;
            h += 0.5 * self.k_c * c * c + self.k_l * s.powi(8);
        }
        h
    }

    fn grad_h(&self, k: usize, qk: f64) -> f64 {
        let half = 0.5 * (self.upper[k] - self.lower[k]);
        let mid = 0.5 * (self.upper[k] + self.lower[k]);
        let s = (qk - mid) / half;
        self.k_c * (qk - self.comfort[k]) / (half * half) + 8.0 * self.k_l * s.powi(7) / half
    }

    /// Task error `w − w(q)` (orientation parts as rotation vectors) for the forward
    /// kinematics in `self.kin`.
    fn task_error(&self, t: &TaskSpace, rd: &[Rotation3<f64>; 3], e: &mut VT) {
        let c = self.kin.com();
        let rb = *self.kin.body_rotation(BodyId::BASE);
        for (i, (foot, rdi)) in self.feet.iter().zip(rd).enumerate() {
            let pose = self.kin.frame_pose(*foot);
            let p = pose.translation.vector - c;
            e.fixed_rows_mut::<3>(3 * i).copy_from(&(t.foot_rel_cog_m[i] - p));
            let rrel = rb.transpose() * pose.rotation.to_rotation_matrix().into_inner();
            e.fixed_rows_mut::<3>(6 + 3 * i).copy_from(&log_err(rdi, &rrel));
        }
        e.fixed_rows_mut::<3>(12).copy_from(&(t.cog_m - c));
        e.fixed_rows_mut::<3>(15).copy_from(&log_err(&rd[2], &rb));
        e[18] = t.toe_rad[0] - self.q.joints[self.toe[0]];
        e[19] = t.toe_rad[1] - self.q.joints[self.toe[1]];
        e[20] = t.pan_tilt_rad[0] - self.q.joints[self.pan_tilt[0]];
        e[21] = t.pan_tilt_rad[1] - self.q.joints[self.pan_tilt[1]];
    }

    /// Task velocity vector matching the rows of `J` (orientation rates as angular velocities).
    fn task_rate(w: &TaskSpaceSample) -> VT {
        let mut v = VT::zeros();
        let (p, d) = (&w.pos, &w.vel);
        for i in 0..2 {
            v.fixed_rows_mut::<3>(3 * i).copy_from(&d.foot_rel_cog_m[i]);
            v.fixed_rows_mut::<3>(6 + 3 * i).copy_from(&spatial_rate(foot_rotation, &p.foot_orient_rad[i], &d.foot_orient_rad[i]));
        }
        v.fixed_rows_mut::<3>(12).copy_from(&d.cog_m);
        v.fixed_rows_mut::<3>(15).copy_from(&spatial_rate(|a| body_rotation(a.x, a.y, a.z), &p.body_orient_rad, &d.body_orient_rad));
        v[18] = d.toe_rad[0];
        v[19] = d.toe_rad[1];
        v[20] = d.pan_tilt_rad[0];
        v[21] = d.pan_tilt_rad[1];
        v
    }

    /// Fills `self.jac` (rows in the order of the task vector) at `self.kin`.
    fn jacobian(&mut self) -> Result<(), String> {
        let m = &self.model;
        self.kin.com_jacobian(m, &mut self.jac_g).map_err(|e| e.to_string())?;
        self.jac.fill(0.0);
        let rb = *self.kin.body_rotation(BodyId::BASE);
        let rbt = rb.transpose();
        for i in 0..2 {
            self.kin.frame_jacobian(m, self.feet[i], &mut self.jac6).map_err(|e| e.to_string())?;
            for c in 0..NV {
                let lin = Vector3::new(self.jac6[(3, c)], self.jac6[(4, c)], self.jac6[(5, c)])
                    - Vector3::new(self.jac_g[(0, c)], self.jac_g[(1, c)], self.jac_g[(2, c)]);
                let mut ang = Vector3::new(self.jac6[(0, c)], self.jac6[(1, c)], self.jac6[(2, c)]);
                if c < 3 {
                    ang -= rb.column(c);
                }
                let ang = rbt * ang;
                for r in 0..3 {
                    self.jac[(3 * i + r, c)] = lin[r];
                    self.jac[(6 + 3 * i + r, c)] = ang[r];
                }
            }
        }
        for c in 0..NV {
            for r in 0..3 {
                self.jac[(12 + r, c)] = self.jac_g[(r, c)];
            }
        }
        for c in 0..3 {
            for r in 0..3 {
                self.jac[(15 + r, c)] = rb[(r, c)];
            }
        }
        self.jac[(18, 6 + self.toe[0])] = 1.0;
        self.jac[(19, 6 + self.toe[1])] = 1.0;
        self.jac[(20, 6 + self.pan_tilt[0])] = 1.0;
        self.jac[(21, 6 + self.pan_tilt[1])] = 1.0;
        Ok(())
    }

    /// The W-weighted (damped) pseudo-inverse factor: fills `self.jw = J W⁻¹` and returns the
    /// Cholesky factor of `J W⁻¹ Jᵀ + λ² E`, the σ_min estimate and whether damping is on.
    fn factor(&mut self) -> Option<(Cholesky<f64, nalgebra::Const<NT>>, f64, bool)> {
        self.jw.copy_from(&self.jac);
        for c in 0..NV {
            let w = self.winv[c];
            self.jw.column_mut(c).scale_mut(w);
        }
        let a: SMatrix<f64, NT, NT> = self.jw * self.jac.transpose();
        let undamped = Cholesky::new(a);
        let sigma = match &undamped {
            Some(ch) => {
                let mut v = self.eig;
                let mut lam = 0.0;
                for _ in 0..3 {
                    let x = ch.solve(&v);
                    let n = x.norm();
                    if !(n.is_finite() && n > 0.0) {
                        lam = 0.0;
                        break;
                    }
                    v = x / n;
                    lam = 1.0 / n;
                }
                if v.iter().all(|x| x.is_finite()) {
                    self.eig = v;
                }
                if lam.is_finite() { lam.max(0.0).sqrt() } else { 0.0 }
            }
            None => 0.0,
        };
        let damped = sigma < self.eps;
        if !damped {
            // No damping: the factor of `J W⁻¹ Jᵀ` just computed is the one to use.
            return undamped.map(|ch| (ch, sigma, false));
        }
        let l2 = if damped { (self.lambda_max * self.lambda_max * (1.0 - (sigma / self.eps).powi(2))).max(1e-12) } else { 0.0 };
        let mut ad = a;
        for i in 0..NT {
            ad[(i, i)] += l2;
        }
        Cholesky::new(ad).map(|ch| (ch, sigma, damped))
    }

    fn apply(&mut self, dnu: &VV) -> bool {
        let m = dnu.amax();
        let s = if m > self.max_step { self.max_step / m } else { 1.0 };
        self.dnu.copy_from_slice(dnu.as_slice());
        self.dnu *= s;
        if self.q.integrate(&self.dnu, 1.0).is_err() {
            return false;
        }
        let mut limited = false;
        for k in 0..NJ {
            let v = self.q.joints[k];
            let c = v.clamp(self.lower[k], self.upper[k]);
            if c != v {
                limited = true;
                self.q.joints[k] = c;
            }
        }
        self.status.limited |= limited;
        true
    }

    fn hold(&mut self) {
        copy_config(&mut self.q, &self.good);
        self.qdot.fill(0.0);
        self.cog_vel = Vector3::zeros();
        self.status.fault = true;
    }

    /// One tick of length `dt_s` towards the target `w` (module doc). Never leaves a
    /// non-finite `q_d`: on failure the last good one is held and `status().fault` is set.
    pub fn solve(&mut self, w: &TaskSpaceSample, dt_s: f64) -> &IkStatus {
        self.status = IkStatus { sigma_min: self.status.sigma_min, ..IkStatus::default() };
        if !(finite_task(&w.pos) && finite_task(&w.vel) && dt_s.is_finite() && dt_s > 0.0) {
            self.hold();
            return &self.status;
        }
        let r = self.solve_inner(w, dt_s);
        if let Err(e) = r {
            self.hold();
            self.status.reason = Some(e);
            return &self.status;
        }
        if !self.q.joints.iter().chain(self.qdot.iter()).all(|x| x.is_finite()) || !self.q.base_position.iter().all(|x| x.is_finite()) {
            self.hold();
            return &self.status;
        }
        copy_config(&mut self.good, &self.q);
        &self.status
    }

    fn solve_inner(&mut self, w: &TaskSpaceSample, dt_s: f64) -> Result<(), &'static str> {
        let t = &w.pos;
        let rd = [
            foot_rotation(&t.foot_orient_rad[0]),
            foot_rotation(&t.foot_orient_rad[1]),
            body_rotation(t.body_orient_rad.x, t.body_orient_rad.y, t.body_orient_rad.z),
        ];
        let first = !self.initialized;
        if first {
            // Place the base so that the CoG of the comfort pose is at the target.
            self.kin.update(&self.model, &self.q).map_err(|_| "forward kinematics failed")?;
            self.q.base_position += t.cog_m - self.kin.com();
            self.q.base_orientation = nalgebra::UnitQuaternion::from_rotation_matrix(&rd[2]);
        }
        let iters = if first { self.init_iter } else { self.max_iter };
        let mut e = VT::zeros();
        let mut it = 0;
        loop {
            self.kin.update(&self.model, &self.q).map_err(|_| "forward kinematics failed")?;
            self.task_error(t, &rd, &mut e);
            let en = e.norm();
            if !en.is_finite() {
                return Err("task error not finite");
            }
            self.status.task_error = en;
            if it >= iters || (it >= 1 && en <= self.tol) {
                break;
            }
            self.jacobian().map_err(|_| "Jacobian failed")?;
            let (ch, sigma, damped) = self.factor().ok_or("singular task Jacobian")?;
            self.status.sigma_min = sigma;
            self.status.damped |= damped;
            let mut dnu: VV = self.jw.transpose() * ch.solve(&e);
            if it == 0 {
                // Null-space term of (3.5): −α t_c W⁻¹ ∂H/∂qᵀ, projected by (E − J# J).
                let mut z = VV::zeros();
                if self.alpha > 0.0 && !first {
                    for k in 0..NJ {
                        z[6 + k] = -self.alpha * dt_s * self.winv[6 + k] * self.grad_h(k, self.q.joints[k]);
                    }
                    let jz: VT = self.jac * z;
                    z -= self.jw.transpose() * ch.solve(&jz);
                }
                dnu += z;
                let wd = Self::task_rate(w);
                self.qdot = self.jw.transpose() * ch.solve(&wd) + z / dt_s;
                self.cog_vel = self.jac.fixed_rows::<3>(12) * self.qdot;
            }
            if !self.apply(&dnu) {
                return Err("integration failed");
            }
            it += 1;
        }
        self.status.iterations = it;
        self.cog = self.kin.com();
        self.initialized = true;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------
// The comparison.

const DT: f64 = 0.001;

fn model() -> Model {
    Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf")).unwrap_or_else(|e| panic!("{e}"))
}

/// The task-space coordinates of the comfort pose with the base upright at the origin.
fn comfort_task(m: &Model) -> TaskSpace {
    let ik = ReferenceIk::new(m.clone(), &IkParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut kin = Kinematics::new(m);
    kin.update(m, &ik.q).unwrap_or_else(|e| panic!("{e}"));
    let mut w = TaskSpace::default();
    let c = kin.com();
    let rb = *kin.body_rotation(BodyId::BASE);
    for (i, n) in ["r_sole", "l_sole"].iter().enumerate() {
        let pose = kin.frame_pose(m.frame_id(n).unwrap_or_else(|e| panic!("{e}")));
        w.foot_rel_cog_m[i] = pose.translation.vector - c;
        let (r, p, y) = Rotation3::from_matrix_unchecked(rb.transpose() * pose.rotation.to_rotation_matrix().into_inner()).euler_angles();
        w.foot_orient_rad[i] = Vector3::new(r, p, y);
    }
    w.cog_m = c;
    w.body_orient_rad = body_angles(&rb);
    w
}

/// A target trajectory `w(t)` with its rate by central differences (so `ẇ` matches `w`).
fn sample(t: f64, f: &dyn Fn(f64) -> TaskSpace) -> TaskSpaceSample {
    const H: f64 = 1e-6;
    let (p, a, b) = (f(t), f(t + H).to_vector(), f(t - H).to_vector());
    let d = (a - b) / (2.0 * H);
    let mut vel = TaskSpace::default();
    let v = |k: usize| Vector3::new(d[k], d[k + 1], d[k + 2]);
    vel.foot_rel_cog_m = [v(0), v(3)];
    vel.foot_orient_rad = [v(6), v(9)];
    vel.cog_m = v(12);
    vel.body_orient_rad = v(15);
    vel.toe_rad = [d[18], d[19]];
    vel.pan_tilt_rad = [d[20], d[21]];
    TaskSpaceSample { valid: true, time_s: t, pos: p, vel, ..Default::default() }
}

/// Walking in place, pattern-like: the CoG sways ±4 cm sideways and bobs, each foot in turn
/// lifts 5 cm and steps 8 cm forward and back, the upper body rocks, toes and head move.
fn walking(w0: TaskSpace) -> impl Fn(f64) -> TaskSpace {
    move |t: f64| {
        let om = std::f64::consts::TAU * 0.8;
        let mut w = w0;
        let d = Vector3::new(0.01 * (0.5 * om * t).sin(), 0.04 * (om * t).sin(), 0.01 * (2.0 * om * t).sin());
        w.cog_m += d;
        for i in 0..2 {
            let ph = (om * t + i as f64 * std::f64::consts::PI).sin().max(0.0);
            w.foot_rel_cog_m[i] += Vector3::new(0.08 * ph * (0.5 * om * t).cos(), 0.0, 0.05 * ph * ph) - d;
            w.foot_orient_rad[i] += Vector3::new(0.02 * ph, -0.05 * ph, 0.03 * ph);
            w.toe_rad[i] = 0.1 * ph;
        }
        w.body_orient_rad += Vector3::new(0.02 * (om * t).sin(), -0.015 * (om * t).cos(), 0.05 * (0.5 * om * t).sin());
        w.pan_tilt_rad = [0.2 * (0.3 * om * t).sin(), 0.1 * (0.7 * om * t).cos()];
        w
    }
}

/// The CoG rises until both knees are straight (σ_min below ε: damped least squares), holds,
/// and comes back.
fn stretch(w0: TaskSpace) -> impl Fn(f64) -> TaskSpace {
    move |t: f64| {
        let mut w = w0;
        let s = (std::f64::consts::PI * t / 2.0).sin().powi(2);
        let up = Vector3::new(0.0, 0.0, 0.12 * s);
        w.cog_m += up;
        for i in 0..2 {
            w.foot_rel_cog_m[i] -= up;
        }
        w
    }
}

/// The right foot is asked to go 45 cm forward, 40 cm sideways and 30 cm up, turned 1 rad
/// outwards: out of reach, joints at their limits.
fn reach(w0: TaskSpace) -> impl Fn(f64) -> TaskSpace {
    move |t: f64| {
        let mut w = w0;
        let s = (t / 1.5).min(1.0);
        w.foot_rel_cog_m[0] += Vector3::new(0.45 * s, -0.4 * s, 0.3 * s);
        w.foot_orient_rad[0] += Vector3::new(-0.6 * s, 0.0, -s);
        w
    }
}

#[derive(Default, Debug)]
struct Seen {
    damped: usize,
    limited: usize,
    fault: usize,
    max_diff: f64,
    ticks: usize,
}

/// `|a − b| / max(1, |b|)`.
fn rel(a: f64, b: f64) -> f64 {
    if a == b { 0.0 } else { (a - b).abs() / b.abs().max(1.0) }
}

fn compare(new: &mut InverseKinematics, old: &mut ReferenceIk, w: &TaskSpaceSample, dt: f64, what: &str, seen: &mut Seen) {
    let sn = *new.solve(w, dt);
    let so = *old.solve(w, dt);
    let tick = seen.ticks;
    let ctx = || format!("{what}, tick {tick}, t = {} s", w.time_s);
    assert_eq!(
        (sn.fault, sn.damped, sn.limited, sn.iterations, sn.reason),
        (so.fault, so.damped, so.limited, so.iterations, so.reason),
        "{}",
        ctx()
    );
    let mut d: f64 = 0.0;
    d = d.max(rel(sn.task_error, so.task_error)).max(rel(sn.sigma_min, so.sigma_min));
    let (qn, qo) = (new.configuration(), old.configuration());
    for k in 0..NJ {
        d = d.max(rel(qn.joints[k], qo.joints[k]));
    }
    for r in 0..3 {
        d = d.max(rel(qn.base_position[r], qo.base_position[r]));
    }
    d = d.max(qn.base_orientation.angle_to(&qo.base_orientation));
    let (mut rn, mut ro) = (JointVector::zeros(), JointVector::zeros());
    new.joint_rates(&mut rn);
    old.joint_rates(&mut ro);
    for k in 0..NJ {
        d = d.max(rel(rn[k], ro[k]));
    }
    let ((cn, vn), (co, vo)) = (new.cog(), old.cog());
    for r in 0..3 {
        d = d.max(rel(cn[r], co[r])).max(rel(vn[r], vo[r]));
    }
    assert!(d <= 1e-9, "{}: largest difference {d:e} > 1e-9", ctx());
    seen.max_diff = seen.max_diff.max(d);
    seen.damped += usize::from(so.damped);
    seen.limited += usize::from(so.limited);
    seen.fault += usize::from(so.fault);
    seen.ticks += 1;
}

fn run(p: &IkParams, what: &str, f: &dyn Fn(f64) -> TaskSpace, seconds: f64, seen: &mut Seen) -> (InverseKinematics, ReferenceIk) {
    let m = model();
    let mut new = InverseKinematics::new(m.clone(), p).unwrap_or_else(|e| panic!("{e}"));
    let mut old = ReferenceIk::new(m, p).unwrap_or_else(|e| panic!("{e}"));
    let n = (seconds / DT).round() as usize;
    for k in 0..n {
        compare(&mut new, &mut old, &sample(k as f64 * DT, f), DT, what, seen);
    }
    (new, old)
}

#[test]
fn matches_the_reference_while_walking() {
    let w0 = comfort_task(&model());
    let mut seen = Seen::default();
    run(&IkParams::default(), "walking", &walking(w0), 3.0, &mut seen);
    eprintln!("walking: {seen:?}");
    assert_eq!(seen.fault, 0);
}

#[test]
fn matches_the_reference_through_a_singularity_and_at_the_limits() {
    let w0 = comfort_task(&model());
    let mut seen = Seen::default();
    run(&IkParams::default(), "stretch", &stretch(w0), 2.0, &mut seen);
    eprintln!("stretch: {seen:?}");
    assert!(seen.damped > 50, "the stretch must reach the damped least squares: {seen:?}");
    let mut seen = Seen::default();
    run(&IkParams::default(), "reach", &reach(w0), 2.0, &mut seen);
    eprintln!("reach: {seen:?}");
    assert!(seen.limited > 50, "the reach must hit joint limits: {seen:?}");
}

#[test]
fn matches_the_reference_with_other_parameters_faults_and_resets() {
    let m = model();
    let w0 = comfort_task(&m);
    let f = walking(w0);
    let mut weights = std::collections::BTreeMap::new();
    weights.insert("pelvis_rot".to_string(), 4.0);
    weights.insert("l_shoulder_flex".to_string(), 0.25);
    weights.insert("r_knee".to_string(), 2.0);
    let variants = [
        ("no null space", IkParams { null_gain_per_s: 0.0, ..IkParams::default() }),
        ("weights", IkParams { joint_weights: weights, base_weight: 3.0, null_gain_per_s: 5.0, ..IkParams::default() }),
        ("3 iterations, loose tolerance", IkParams { max_iterations: 3, tolerance: 1e-6, ..IkParams::default() }),
        ("early damping", IkParams { sigma_min: 0.3, max_damping: 0.1, max_step_rad: 0.01, ..IkParams::default() }),
    ];
    for (what, p) in &variants {
        let mut seen = Seen::default();
        let (mut new, mut old) = run(p, what, &f, 1.0, &mut seen);
        // A NaN target and a bad period hold the last good q_d, then tracking resumes.
        let mut bad = sample(1.0, &f);
        bad.pos.cog_m.y = f64::NAN;
        compare(&mut new, &mut old, &bad, DT, what, &mut seen);
        compare(&mut new, &mut old, &sample(1.001, &f), 0.0, what, &mut seen);
        assert_eq!(seen.fault, 2, "{what}");
        for k in 1..200 {
            compare(&mut new, &mut old, &sample(1.0 + k as f64 * DT, &f), DT, what, &mut seen);
        }
        // Reset: the next target is solved from the comfort pose again.
        new.reset();
        old.reset();
        for k in 0..300 {
            compare(&mut new, &mut old, &sample(1.2 + k as f64 * DT, &f), DT, what, &mut seen);
        }
        eprintln!("{what}: {seen:?}");
    }
}
