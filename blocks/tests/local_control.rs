//! Local control (thesis 3.2.3, 3.3.3): IK tracking, null space, singularities and NaN
//! safety (3.5); stabilisation signs (3.1); force control direction (3.2)–(3.4); the
//! feedforward learning policy (3.11)–(3.14).

#![allow(clippy::needless_range_loop)] // index-based numerics mirror the equations

use gaitflow_blocks::local::ik::{IkParams, InverseKinematics, body_angles, body_rotation};
use gaitflow_blocks::local::stabilization::{StabilizationInput, inclinations_from_rotation};
use gaitflow_blocks::local::{
    FeedforwardLearner, FootWrenches, ForceControlParams, HybridForceController, InertialStabilizer, StabilizationGains,
    VelocityFeedforward,
};
use gaitflow_blocks::model::{BodyId, Configuration, Kinematics, Model};
use gaitflow_blocks::signals::{ContactWrench, ForceDistribution, TaskSpace, TaskSpaceSample};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector2, Vector3};

const DT: f64 = 0.001;

fn model() -> Model {
    Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf")).unwrap_or_else(|e| panic!("{e}"))
}

/// Small deterministic generator (xorshift64*).
struct Gen(u64);
impl Gen {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A random smooth joint-space motion around the comfort pose (reachable by construction).
struct Motion {
    base: Vector3<f64>,
    comfort: Vec<f64>,
    amp: Vec<f64>,
    freq: Vec<f64>,
    phase: Vec<f64>,
}

impl Motion {
    fn new(ik: &InverseKinematics, seed: u64, scale: f64) -> Motion {
        let m = ik.model();
        let mut g = Gen(seed);
        let n = m.n_joints() + 6;
        let mut comfort = vec![0.0; m.n_joints()];
        for (k, j) in m.joints().iter().enumerate() {
            comfort[k] = gaitflow_blocks::local::ik::default_comfort(&j.name).clamp(j.limits.lower + 0.2, j.limits.upper - 0.2);
        }
        let amp = (0..n)
            .map(|i| {
                scale
                    * if i < 3 {
                        0.03
                    } else if i < 6 {
                        0.02
                    } else {
                        0.05 + 0.1 * g.next()
                    }
            })
            .collect();
        let freq = (0..n).map(|_| 0.3 + 1.2 * g.next()).collect();
        let phase = (0..n).map(|_| std::f64::consts::TAU * g.next()).collect();
        Motion { base: Vector3::new(0.0, 0.0, 1.0), comfort, amp, freq, phase }
    }

    fn q(&self, t: f64) -> Configuration {
        let s = |i: usize| self.amp[i] * (std::f64::consts::TAU * self.freq[i] * t + self.phase[i]).sin();
        let nj = self.comfort.len();
        Configuration {
            base_position: self.base + Vector3::new(s(3), s(4), s(5)),
            base_orientation: UnitQuaternion::from_euler_angles(s(0), s(1), s(2)),
            joints: nalgebra::DVector::from_fn(nj, |k, _| self.comfort[k] + s(6 + k)),
        }
    }
}

/// The task-space coordinates of `q`, computed directly from the forward kinematics.
fn task_of(m: &Model, kin: &mut Kinematics, q: &Configuration) -> TaskSpace {
    kin.update(m, q).unwrap_or_else(|e| panic!("{e}"));
    let c = kin.com();
    let rb = *kin.body_rotation(BodyId::BASE);
    let mut t = TaskSpace::default();
    for (i, name) in ["r_sole", "l_sole"].iter().enumerate() {
        let f = m.frame_id(name).unwrap_or_else(|e| panic!("{e}"));
        let pose = kin.frame_pose(f);
        t.foot_rel_cog_m[i] = pose.translation.vector - c;
        let rrel = Rotation3::from_matrix_unchecked(rb.transpose() * pose.rotation.to_rotation_matrix().into_inner());
        let (r, p, y) = rrel.euler_angles();
        t.foot_orient_rad[i] = Vector3::new(r, p, y);
    }
    t.cog_m = c;
    t.body_orient_rad = body_angles(&rb);
    let j = |n: &str| q.joints[m.joint_id(n).unwrap_or_else(|e| panic!("{e}")).index()];
    t.toe_rad = [j("r_toe"), j("l_toe")];
    t.pan_tilt_rad = [j("head_pan"), j("head_tilt")];
    t
}

fn sample(m: &Model, kin: &mut Kinematics, motion: &Motion, t: f64) -> TaskSpaceSample {
    let h = 1e-5;
    let pos = task_of(m, kin, &motion.q(t));
    let a = task_of(m, kin, &motion.q(t + h)).to_vector();
    let b = task_of(m, kin, &motion.q(t - h)).to_vector();
    let vel = TaskSpace::from_vector(&((a - b) / (2.0 * h)));
    TaskSpaceSample { time_s: t, pos, vel, valid: true, ..Default::default() }
}

/// Largest difference of two task vectors (angles wrapped).
fn task_diff(a: &TaskSpace, b: &TaskSpace) -> f64 {
    let d = a.to_vector() - b.to_vector();
    d.iter()
        .map(|x| (x + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI)
        .map(f64::abs)
        .fold(0.0, f64::max)
}

fn within_limits(ik: &InverseKinematics) -> bool {
    let (lo, hi) = ik.limits();
    let q = &ik.configuration().joints;
    (0..q.len()).all(|k| q[k] >= lo[k] && q[k] <= hi[k])
}

#[test]
fn ik_tracks_random_reachable_trajectories_within_limits() {
    let m = model();
    let mut kin = Kinematics::new(&m);
    for seed in [1u64, 7, 42] {
        let mut ik = InverseKinematics::new(m.clone(), &IkParams::default()).unwrap_or_else(|e| panic!("{e}"));
        let motion = Motion::new(&ik, seed, 1.0);
        let mut worst: f64 = 0.0;
        for k in 0..1500 {
            let t = k as f64 * DT;
            let w = sample(&m, &mut kin, &motion, t);
            let st = *ik.solve(&w, DT);
            assert!(!st.fault, "seed {seed} tick {k}: fault {:?}", st.reason);
            assert!(!st.damped, "seed {seed} tick {k}: damped (σ_min {})", st.sigma_min);
            assert!(within_limits(&ik), "seed {seed} tick {k}: joint outside its limits");
            let reached = task_of(&m, &mut kin, ik.configuration());
            let d = task_diff(&reached, &w.pos);
            worst = worst.max(d);
            assert!(d < 1e-6, "seed {seed} tick {k}: task error {d:e} (status {:e})", st.task_error);
        }
        assert!(worst > 0.0);
    }
}

#[test]
fn ik_velocity_matches_task_velocity() {
    // q̇_d of (3.5) maps back onto ẇ through the Jacobian: compare a finite difference of the
    // reached task with the commanded task velocity.
    let m = model();
    let mut kin = Kinematics::new(&m);
    let mut ik =
        InverseKinematics::new(m.clone(), &IkParams { null_gain_per_s: 0.0, ..Default::default() }).unwrap_or_else(|e| panic!("{e}"));
    let motion = Motion::new(&ik, 3, 1.0);
    for k in 0..200 {
        let w = sample(&m, &mut kin, &motion, k as f64 * DT);
        ik.solve(&w, DT);
    }
    let w = sample(&m, &mut kin, &motion, 0.2);
    ik.solve(&w, DT);
    let mut qd = gaitflow_blocks::local::JointVector::zeros();
    ik.joint_rates(&mut qd);
    let w1 = sample(&m, &mut kin, &motion, 0.201);
    let q0 = ik.configuration().joints.clone();
    ik.solve(&w1, DT);
    let q1 = ik.configuration().joints.clone();
    for k in 0..24 {
        let fd = (q1[k] - q0[k]) / DT;
        assert!((fd - qd[k]).abs() < 0.02 * (1.0 + qd[k].abs()), "joint {k}: q̇_d {} vs finite difference {fd}", qd[k]);
    }
}

#[test]
fn null_space_lowers_h_without_changing_the_task() {
    let m = model();
    let mut kin = Kinematics::new(&m);
    let base = IkParams { tolerance: 1e-12, max_iterations: 4, ..Default::default() };
    let mut with = InverseKinematics::new(m.clone(), &IkParams { null_gain_per_s: 5.0, ..base.clone() }).unwrap_or_else(|e| panic!("{e}"));
    let mut without = InverseKinematics::new(m.clone(), &IkParams { null_gain_per_s: 0.0, ..base }).unwrap_or_else(|e| panic!("{e}"));
    // Start away from the comfort pose: arms and pelvis moved (they are the redundant ones).
    let motion = Motion::new(&with, 11, 0.5);
    let mut q0 = motion.q(0.0);
    for (n, v) in [("l_shoulder_flex", 0.6), ("r_shoulder_flex", -0.6), ("l_elbow", -1.2), ("pelvis_rot", 0.25)] {
        q0.joints[m.joint_id(n).unwrap_or_else(|e| panic!("{e}")).index()] = v;
    }
    let target0 = task_of(&m, &mut kin, &q0);
    with.set_configuration(&q0).unwrap_or_else(|e| panic!("{e}"));
    without.set_configuration(&q0).unwrap_or_else(|e| panic!("{e}"));
    let h0 = with.cost_h(&q0.joints);
    for k in 0..1000 {
        let mut w = sample(&m, &mut kin, &motion, k as f64 * DT);
        // Hold the start pose's task for the arms' CoG offset: track the trajectory of q0's
        // task shifted by the motion (still reachable: the offset is what q0 itself adds).
        let shift = target0.to_vector() - task_of(&m, &mut kin, &motion.q(0.0)).to_vector();
        w.pos = TaskSpace::from_vector(&(w.pos.to_vector() + shift));
        let a = *with.solve(&w, DT);
        let b = *without.solve(&w, DT);
        assert!(!a.fault && !b.fault, "{:?} {:?}", a.reason, b.reason);
        let ea = task_diff(&task_of(&m, &mut kin, with.configuration()), &w.pos);
        let eb = task_diff(&task_of(&m, &mut kin, without.configuration()), &w.pos);
        assert!((ea - eb).abs() < 1e-9, "tick {k}: task error with null space {ea:e}, without {eb:e}");
        assert!(ea < 1e-9 && a.task_error < 1e-9, "tick {k}: task not tracked ({ea:e})");
    }
    let hw = with.cost_h(&with.configuration().joints);
    let hn = without.cost_h(&without.configuration().joints);
    eprintln!("H: start {h0:.4}, after 1 s without null space {hn:.4}, with {hw:.4}");
    assert!(hw < 0.8 * hn && hw < h0, "H with null space {hw}, without {hn}, start {h0}");
}

#[test]
fn ik_is_singularity_robust_and_never_outputs_nan() {
    let m = model();
    let mut kin = Kinematics::new(&m);
    let mut ik = InverseKinematics::new(m.clone(), &IkParams::default()).unwrap_or_else(|e| panic!("{e}"));
    // Straight legs (knee at 0: singular for vertical foot motion) and a target that asks the
    // feet to go 5 cm further down than the legs reach.
    let mut q = Configuration::zero(&m);
    q.base_position = Vector3::new(0.0, 0.0, 0.0);
    ik.set_configuration(&q).unwrap_or_else(|e| panic!("{e}"));
    let mut w = TaskSpaceSample { pos: task_of(&m, &mut kin, &q), valid: true, ..Default::default() };
    w.pos.foot_rel_cog_m[0].z -= 0.05;
    w.pos.foot_rel_cog_m[1].z -= 0.05;
    let mut damped = false;
    for _ in 0..200 {
        let st = *ik.solve(&w, DT);
        damped |= st.damped;
        assert!(!st.fault);
        assert!(ik.configuration().joints.iter().all(|x| x.is_finite()));
        assert!(within_limits(&ik));
    }
    assert!(damped, "damped least squares never switched on at the straight-knee singularity");

    // NaN in: the last good q_d is held and the fault flag raised; then it recovers.
    let mut ik = InverseKinematics::new(m.clone(), &IkParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let motion = Motion::new(&ik, 5, 1.0);
    for k in 0..10 {
        ik.solve(&sample(&m, &mut kin, &motion, k as f64 * DT), DT);
    }
    let held = ik.configuration().clone();
    for bad in [f64::NAN, f64::INFINITY] {
        let mut w = sample(&m, &mut kin, &motion, 0.01);
        w.pos.cog_m.x = bad;
        w.vel.foot_orient_rad[1].y = bad;
        let st = *ik.solve(&w, DT);
        assert!(st.fault);
        assert_eq!(ik.configuration(), &held);
        let (mut th, mut thd) = (gaitflow_blocks::local::JointVector::zeros(), gaitflow_blocks::local::JointVector::zeros());
        ik.motor(&mut th, &mut thd);
        assert!(th.iter().chain(thd.iter()).all(|x| x.is_finite()));
        assert!(thd.iter().all(|x| *x == 0.0));
    }
    let st = *ik.solve(&sample(&m, &mut kin, &motion, 0.011), DT);
    assert!(!st.fault && st.task_error < 1e-6);
}

#[test]
fn motor_conversion_uses_table_3_1_gear_ratios() {
    let m = model();
    let ik = InverseKinematics::new(m.clone(), &IkParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let g = ik.gear_ratios();
    let r = |n: &str| g[m.joint_id(n).unwrap_or_else(|e| panic!("{e}")).index()];
    assert_eq!((r("l_hip_flex"), r("r_knee"), r("l_ankle_flex"), r("r_ankle_add")), (50.0, 72.0, 70.0, 70.0));
    assert_eq!(
        (r("pelvis_rot"), r("l_hip_rot"), r("r_hip_add"), r("l_toe"), r("head_pan"), r("r_elbow")),
        (100.0, 100.0, 100.0, 100.0, 100.0, 100.0)
    );
    let (mut th, mut thd) = (gaitflow_blocks::local::JointVector::zeros(), gaitflow_blocks::local::JointVector::zeros());
    ik.motor(&mut th, &mut thd);
    let k = m.joint_id("l_knee").unwrap_or_else(|e| panic!("{e}")).index();
    assert!((th[k] - 72.0 * ik.configuration().joints[k]).abs() < 1e-12);
}

#[test]
fn body_orientation_parametrisation_round_trips() {
    for (px, py, yaw) in [(0.1, -0.05, 0.3), (-0.2, 0.15, -1.0), (0.0, 0.0, 2.0)] {
        let r = body_rotation(px, py, yaw);
        let a = body_angles(r.matrix());
        assert!((a - Vector3::new(px, py, yaw)).norm() < 1e-12, "{a}");
        let phi = inclinations_from_rotation(r.matrix());
        assert!((phi - Vector2::new(px, py)).norm() < 1e-12);
    }
}

// ------------------------------------------------------------------------------------------
// Stabilisation (3.1)
// ------------------------------------------------------------------------------------------

fn stab_input(r: &Matrix3<f64>) -> StabilizationInput {
    StabilizationInput { inclination: inclinations_from_rotation(r), ..Default::default() }
}

#[test]
fn forward_lean_yields_a_restoring_moment() {
    let s = InertialStabilizer::new(StabilizationGains::default());
    // Forward lean: pitch +0.05 rad about +y (top of the body moves to +x).
    let (w, ok) = s.stabilizing_wrench(&stab_input(Rotation3::from_euler_angles(0.0, 0.05, 0.0).matrix()));
    assert!(ok && w.y < 0.0 && w.x.abs() < 1e-9, "{w}");
    // Lean to the right: roll +0.05 about +x (top moves to −y).
    let (w, _) = s.stabilizing_wrench(&stab_input(Rotation3::from_euler_angles(0.05, 0.0, 0.0).matrix()));
    assert!(w.x < 0.0 && w.y.abs() < 1e-9, "{w}");
    // CoG too low (planned above the IK result): more vertical force.
    let (w, _) = s.stabilizing_wrench(&StabilizationInput { dz_cog: 0.01, ..Default::default() });
    assert!(w.z > 0.0);

    // Closed loop on an inverted pendulum (60 kg, 0.9 m): I θ̈ = m g h sin θ + T_y. The
    // ground moment about +y rotates the body about +y, so the lean must die out.
    for axis in 0..2 {
        let (m, h) = (60.0, 0.9);
        let inertia = m * h * h;
        let (mut th, mut thd) = (0.05_f64, 0.0_f64);
        for _ in 0..3000 {
            let r = if axis == 0 { Rotation3::from_euler_angles(0.0, th, 0.0) } else { Rotation3::from_euler_angles(th, 0.0, 0.0) };
            let rate = if axis == 0 { Vector2::new(-thd, 0.0) } else { Vector2::new(0.0, thd) };
            let inp =
                StabilizationInput { inclination: inclinations_from_rotation(r.matrix()), inclination_rate: rate, ..Default::default() };
            let (w, _) = s.stabilizing_wrench(&inp);
            let t = if axis == 0 { w.y } else { w.x };
            let thdd = (m * 9.81 * h * th.sin() + t) / inertia;
            thd += thdd * DT;
            th += thd * DT;
        }
        assert!(th.abs() < 0.005, "axis {axis}: lean {th} after 3 s");
    }
}

#[test]
fn stabilised_wrench_is_distributed_by_rho() {
    let s = InertialStabilizer::new(StabilizationGains::default());
    let ld = ContactWrench { force_n: Vector3::new(5.0, 0.0, 588.6), torque_nm: Vector3::new(1.0, -2.0, 0.0), point_m: Vector3::zeros() };
    let rho = ForceDistribution { rho: [0.3, 0.7], planned_contact: [true, true] };
    let out = s.step(&ld, &rho, &stab_input(Rotation3::from_euler_angles(0.02, -0.03, 0.0).matrix()));
    assert!(!out.fault);
    let sum_f = out.feet.force_n[0] + out.feet.force_n[1];
    let sum_t = out.feet.torque_nm[0] + out.feet.torque_nm[1];
    assert!((sum_f - out.lambda_mod.force_n).norm() < 1e-9 && (sum_t - out.lambda_mod.torque_nm).norm() < 1e-9);
    assert!((out.feet.force_n[1] - out.lambda_mod.force_n * 0.7).norm() < 1e-9);
    assert!((out.lambda_mod.torque_nm - ld.torque_nm - Vector3::new(out.stab.x, out.stab.y, 0.0)).norm() < 1e-9);
    // NaN measurement: no stabilisation, fault raised, still finite.
    let bad = StabilizationInput { inclination: Vector2::new(f64::NAN, 0.0), ..Default::default() };
    let out = s.step(&ld, &rho, &bad);
    assert!(out.fault && out.feet.is_finite() && out.stab == Vector3::zeros());
}

// ------------------------------------------------------------------------------------------
// Hybrid position/force control (3.2)–(3.4)
// ------------------------------------------------------------------------------------------

/// Compliant ground under both feet: `F_z = k max(0, −z)`, `T_x = −k_r roll`, `T_y = −k_r pitch`
/// (foot offsets relative to the planned contact), with stiffnesses that differ from the
/// controller's model.
fn contact(offsets: &[Vector3<f64>; 2], k: f64, kr: f64) -> FootWrenches {
    let mut m = FootWrenches::default();
    for i in 0..2 {
        let z = offsets[i][0];
        let pen = (-z).max(0.0);
        m.force_n[i].z = k * pen;
        if pen > 0.0 {
            m.torque_nm[i].x = -kr * offsets[i][1];
            m.torque_nm[i].y = -kr * offsets[i][2];
        }
    }
    m
}

#[test]
fn force_error_moves_the_foot_to_reduce_it() {
    let p = ForceControlParams::default();
    let mut fc = HybridForceController::new(p.clone());
    let w_d = TaskSpaceSample { valid: true, ..Default::default() };
    let target = FootWrenches {
        force_n: [Vector3::new(0.0, 0.0, 300.0), Vector3::new(0.0, 0.0, 200.0)],
        torque_nm: [Vector3::new(5.0, -8.0, 0.0), Vector3::zeros()],
    };
    let rho = ForceDistribution { rho: [0.6, 0.4], planned_contact: [true, true] };
    let (k_true, kr_true) = (0.7 * p.stiffness_z_n_per_m, 1.5 * p.stiffness_roll_nm_per_rad);
    let mut w_mod = TaskSpaceSample::default();
    // The planned foot just touches: measured force 0 < target → the first step moves down.
    fc.step(DT, &w_d, &target, &FootWrenches::default(), &rho, &mut w_mod);
    assert!(w_mod.vel.foot_rel_cog_m[0].z < 0.0 && w_mod.pos.foot_rel_cog_m[0].z < 0.0);
    let mut err0 = f64::NAN;
    for k in 0..1500 {
        let meas = contact(fc.offsets(), k_true, kr_true);
        if k == 1 {
            err0 = (target.force_n[0].z - meas.force_n[0].z).abs();
        }
        fc.step(DT, &w_d, &target, &meas, &rho, &mut w_mod);
        assert!((w_mod.pos.foot_rel_cog_m[0].z - fc.offsets()[0][0]).abs() < 1e-15);
    }
    let meas = contact(fc.offsets(), k_true, kr_true);
    for i in 0..2 {
        assert!(
            (meas.force_n[i].z - target.force_n[i].z).abs() < 0.01 * target.force_n[i].z,
            "foot {i}: F_z {} vs {}",
            meas.force_n[i].z,
            target.force_n[i].z
        );
    }
    assert!((target.force_n[0].z - meas.force_n[0].z).abs() < 0.01 * err0);
    assert!((meas.torque_nm[0].x - 5.0).abs() < 0.1 && (meas.torque_nm[0].y + 8.0).abs() < 0.1, "{:?}", meas.torque_nm[0]);
    // Too much force: the foot moves up.
    let over = FootWrenches { force_n: [Vector3::new(0.0, 0.0, 400.0), Vector3::new(0.0, 0.0, 200.0)], ..meas };
    let z0 = fc.offsets()[0][0];
    fc.step(DT, &w_d, &target, &over, &rho, &mut w_mod);
    assert!(fc.offsets()[0][0] > z0);
}

#[test]
fn swing_foot_blends_back_to_position_control() {
    let p = ForceControlParams::default();
    let mut fc = HybridForceController::new(p.clone());
    let w_d = TaskSpaceSample { valid: true, ..Default::default() };
    let target = FootWrenches { force_n: [Vector3::new(0.0, 0.0, 300.0); 2], torque_nm: [Vector3::new(3.0, 3.0, 0.0); 2] };
    let mut w_mod = TaskSpaceSample::default();
    let both = ForceDistribution { rho: [0.5, 0.5], planned_contact: [true, true] };
    for _ in 0..300 {
        let meas = contact(fc.offsets(), 0.5 * p.stiffness_z_n_per_m, p.stiffness_roll_nm_per_rad);
        fc.step(DT, &w_d, &target, &meas, &both, &mut w_mod);
    }
    let z_loaded = fc.offsets()[1][0];
    assert!(z_loaded < -1e-4 && fc.weights() == [1.0, 1.0]);
    // Unload the left foot over 100 ms (ρ → 0), then lift it off (swing).
    for k in 0..600 {
        let r = (0.5 * (1.0 - k as f64 / 100.0)).max(0.0);
        let rho = ForceDistribution { rho: [1.0 - r, r], planned_contact: [true, k < 100] };
        let meas = contact(fc.offsets(), 0.5 * p.stiffness_z_n_per_m, p.stiffness_roll_nm_per_rad);
        fc.step(DT, &w_d, &target, &meas, &rho, &mut w_mod);
        if k >= 100 {
            assert_eq!(fc.weights()[1], 0.0);
        }
    }
    assert!(fc.offsets()[1].norm() < 1e-3 * z_loaded.abs(), "swing offset {} left", fc.offsets()[1]);
    assert!((w_mod.pos.foot_rel_cog_m[1].z - w_d.pos.foot_rel_cog_m[1].z).abs() < 1e-3 * z_loaded.abs());
    // NaN measurement: that foot falls back to position control, outputs stay finite.
    let mut meas = contact(fc.offsets(), 0.5 * p.stiffness_z_n_per_m, p.stiffness_roll_nm_per_rad);
    meas.force_n[0].z = f64::NAN;
    fc.step(DT, &w_d, &target, &meas, &both, &mut w_mod);
    assert!(fc.fault() && fc.weights()[0] == 0.0);
    assert!(w_mod.pos.to_vector().iter().chain(w_mod.vel.to_vector().iter()).all(|x| x.is_finite()));
}

// ------------------------------------------------------------------------------------------
// Joint velocity feedforward and learning (3.11)–(3.14)
// ------------------------------------------------------------------------------------------

const NJ: usize = 24;

/// Joint servo with a P position loop `G_p` and velocity feedforward `(1 + k_rl) θ̇_d`; the
/// velocity loop reaches only the fraction `g` of its command, which makes the position error
/// `Δθ ≈ (k_e − k_rl / G_p) θ̇_d` with `k_e = (1/g − 1)/G_p` ((3.11)–(3.12)), so the optimum is
/// `k_rl = k_e G_p`. Integrated with 10 substeps per 1 ms sample.
struct Servo {
    g: [f64; NJ],
    g_p: f64,
    theta: [f64; NJ],
}

impl Servo {
    fn new(k_e: &[f64; NJ], g_p: f64) -> Servo {
        let mut g = [0.0; NJ];
        for i in 0..NJ {
            g[i] = 1.0 / (1.0 + k_e[i] * g_p);
        }
        Servo { g, g_p, theta: [0.0; NJ] }
    }

    /// Stepping in place: two steps of 0.8 s per period, amplitude per joint.
    fn target(i: usize, t: f64) -> (f64, f64) {
        let a = 0.2 + 0.02 * i as f64;
        let w = std::f64::consts::TAU / 1.6;
        (a * (w * t).sin(), a * w * (w * t).cos())
    }

    fn step(&mut self, t: f64, ff: &VelocityFeedforward<NJ>) -> [f64; NJ] {
        let sub = 10;
        let h = DT / sub as f64;
        for s in 0..sub {
            let ts = t + s as f64 * h;
            let mut vd = [0.0; NJ];
            for i in 0..NJ {
                vd[i] = Self::target(i, ts).1;
            }
            let mut vff = [0.0; NJ];
            ff.apply(&vd, &mut vff);
            for i in 0..NJ {
                let u = self.g_p * (Self::target(i, ts).0 - self.theta[i]) + vff[i];
                self.theta[i] += self.g[i] * u * h;
            }
        }
        let mut e = [0.0; NJ];
        for i in 0..NJ {
            e[i] = Self::target(i, t + DT).0 - self.theta[i];
        }
        e
    }
}

/// RMSE (3.14) over one trial of 1.6 s with a fixed gain (after 0.4 s settling).
fn trial_cost(k_e: &[f64; NJ], k: f64) -> [f64; NJ] {
    let mut s = Servo::new(k_e, 250.0);
    let ff = VelocityFeedforward::new([k; NJ]);
    let mut sum = [0.0; NJ];
    let mut n = 0;
    for j in 0..2000 {
        let e = s.step(j as f64 * DT, &ff);
        if j >= 400 {
            for i in 0..NJ {
                sum[i] += e[i] * e[i];
            }
            n += 1;
        }
    }
    sum.map(|x| (x / n as f64).sqrt())
}

#[test]
fn learning_policy_finds_the_optimal_feedforward_gain() {
    // k_e between 0.002 and 0.0058 s with G_p = 250 (optima k_e G_p kept 0.025 away from the
    // midpoints of the 0.1 grid, so the grid optimum is unique); joint 20 is the hip with
    // k_e = 0.0051 s ≈ the identified 0.005 s of thesis 3.3.3.
    let mut k_e = [0.0; NJ];
    for i in 0..NJ {
        let opt = 0.5 + 0.1 * (i % 10) as f64 + if i % 2 == 0 { 0.03 } else { -0.03 };
        k_e[i] = opt / 250.0;
    }
    k_e[20] = 0.0051;
    let mut learner = FeedforwardLearner::<NJ>::new(0.0, 1600, 200, 0.1, 5.0).unwrap_or_else(|e| panic!("{e}"));
    let mut servo = Servo::new(&k_e, 250.0);
    let mut ff = VelocityFeedforward::new(*learner.gains());
    let mut t = 0.0;
    let mut cost0 = None;
    while !learner.finished() && learner.trials() < 100 {
        let e = servo.step(t, &ff);
        t += DT;
        if learner.observe(&e) {
            cost0.get_or_insert(*learner.last_cost());
            ff.k_rl = *learner.gains();
        }
    }
    assert!(learner.finished(), "policy did not stop within 100 trials");
    let cost0 = cost0.unwrap_or([f64::NAN; NJ]);
    // Brute force over the same grid of gains.
    let grid: Vec<f64> = (0..=30).map(|j| j as f64 * 0.1).collect();
    let costs: Vec<[f64; NJ]> = grid.iter().map(|k| trial_cost(&k_e, *k)).collect();
    for i in 0..NJ {
        let (best, _) = costs.iter().enumerate().fold((0, f64::INFINITY), |(b, c), (j, v)| if v[i] < c { (j, v[i]) } else { (b, c) });
        let learned = learner.gains()[i];
        assert!((learned - grid[best]).abs() < 1e-9, "joint {i}: learned k_rl {learned}, best on the grid {}", grid[best]);
        assert!(
            (learned - VelocityFeedforward::<NJ>::gain_from_identification(k_e[i], 250.0)).abs() < 0.1 + 1e-9,
            "joint {i}: k_rl {learned} vs k_e G_p {}",
            k_e[i] * 250.0
        );
        assert!(learner.best_cost()[i] < 0.1 * cost0[i], "joint {i}: error reduced only from {} to {}", cost0[i], learner.best_cost()[i]);
    }
    // The hip (k_e ≈ 0.005 s): thesis Fig. 3.12 finds k_rl = 1.3 (Ĝ_e = 1 + k_e G_p = 2.25).
    assert!((learner.gains()[20] - 1.3).abs() < 1e-9, "{}", learner.gains()[20]);
}
