//! Validation of the simulator core `gaitflow_blocks::sim` on the LOLA model
//! (`graphs/robots/lola.urdf`): passive energy and momentum conservation, standing on the
//! floor with the servos holding the zero pose, and falling with the servos off. The ABA vs
//! CRBA/RNEA identity is a unit test in `blocks/src/sim/aba.rs`.

use gaitflow_blocks::model::{Configuration, Kinematics, Model};
use gaitflow_blocks::sim::{ContactKind, ServoParams, SimParams, Simulator};
use nalgebra::{DVector, UnitQuaternion, Vector3};

fn lola() -> Model {
    Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf")).unwrap()
}

/// A bent, moving robot in the air: deterministic joint angles inside the limits and rates.
fn flying_state(model: &Model) -> (Configuration, DVector<f64>) {
    let mut q = Configuration::zero(model);
    for (k, j) in model.joints().iter().enumerate() {
        let mid = 0.5 * (j.limits.lower + j.limits.upper);
        q.joints[k] = mid + 0.2 * (j.limits.upper - mid) * ((k as f64) * 1.7).sin();
    }
    q.base_position = Vector3::new(0.1, -0.2, 1.5);
    q.base_orientation = UnitQuaternion::from_scaled_axis(Vector3::new(0.1, -0.2, 0.3));
    let nu = DVector::from_fn(model.nv(), |i, _| 0.5 * ((i as f64) * 0.9 + 0.3).cos());
    (q, nu)
}

fn passive(model: Model, gravity: Vector3<f64>, h: f64) -> Simulator {
    let servo = ServoParams::lola(&model);
    // End stops off: the flying joints reach their limits within 1 s, and the stops dissipate.
    let params = SimParams { step_s: h, gravity, end_stops: false, ..SimParams::default() };
    let mut sim = Simulator::new(model, params, servo, &[]).unwrap();
    sim.set_servo_enabled(false);
    sim
}

/// Max relative energy drift over 1 s of a passive flying robot (no contacts, no damping).
fn energy_drift(gravity: Vector3<f64>, h: f64) -> f64 {
    let model = lola();
    let (q, nu) = flying_state(&model);
    let mut sim = passive(model, gravity, h);
    sim.set_state(&q, &nu).unwrap();
    let e0 = sim.mechanical_energy().unwrap();
    // Scale: the largest kinetic energy during the run (the potential energy depends on the
    // datum; with gravity the robot falls and converts potential into kinetic energy).
    let mut kin = passive(lola(), Vector3::zeros(), h);
    let steps = (1.0 / h).round() as usize;
    let mut worst: f64 = 0.0;
    let mut scale: f64 = 0.0;
    for _ in 0..steps {
        sim.step().unwrap();
        let e = sim.mechanical_energy().unwrap();
        kin.set_state(sim.configuration(), sim.velocity()).unwrap();
        scale = scale.max(kin.mechanical_energy().unwrap());
        worst = worst.max((e - e0).abs());
    }
    worst / scale
}

#[test]
fn passive_energy_is_conserved_without_gravity() {
    let drift = energy_drift(Vector3::zeros(), 1e-3);
    println!("relative energy drift over 1 s, h = 1 ms, no gravity: {drift:.3e}");
    assert!(drift < 1e-3, "relative energy drift {drift:e}");
}

#[test]
fn passive_energy_is_conserved_with_gravity() {
    let drift = energy_drift(Vector3::new(0.0, 0.0, -9.81), 1e-3);
    println!("relative energy drift over 1 s, h = 1 ms, gravity (scale: largest kinetic energy): {drift:.3e}");
    assert!(drift < 1e-3, "relative energy drift {drift:e}");
}

#[test]
fn momentum_is_conserved_in_free_flight_without_gravity() {
    let model = lola();
    let (q, nu) = flying_state(&model);
    let mut sim = passive(model, Vector3::zeros(), 1e-3);
    sim.set_state(&q, &nu).unwrap();
    let (l0, p0) = sim.world_momentum().unwrap();
    let (mut dl, mut dp): (f64, f64) = (0.0, 0.0);
    for _ in 0..1000 {
        sim.step().unwrap();
        let (l, p) = sim.world_momentum().unwrap();
        dl = dl.max((l - l0).norm() / l0.norm());
        dp = dp.max((p - p0).norm() / p0.norm());
    }
    println!("free flight 1 s, h = 1 ms: relative drift of P {dp:.3e}, of L {dl:.3e} (|P0| = {:.3}, |L0| = {:.3})", p0.norm(), l0.norm());
    // Semi-implicit Euler conserves momentum only to O(h) (first-order on the configuration).
    assert!(dp < 1e-3, "linear momentum drift {dp:e}");
    assert!(dl < 1e-3, "angular momentum drift {dl:e}");
}

#[test]
fn standing_with_servos_holding_the_zero_pose() {
    // Starts in the zero configuration with the soles at z = 0, at rest. The robot first sinks
    // into the compliant soles and tilts back slightly (its CoG lies behind the middle of the
    // soles, so the heel points carry more load): a static deflection of the contact springs,
    // settled after 2 s. Then the base must stay within 1 mm for 10 s.
    let model = lola();
    let mg = model.total_mass() * 9.81;
    let mut sim = Simulator::lola(model).unwrap();
    let p_start = sim.configuration().base_position;
    let mut p_settled = p_start;
    let mut worst_force_err: f64 = 0.0;
    let mut worst_drift: f64 = 0.0;
    for i in 1..=12_000 {
        sim.step().unwrap();
        if i == 2000 {
            p_settled = sim.configuration().base_position;
        }
        if i > 2000 {
            let fz = sim.total_contact_force().z;
            worst_force_err = worst_force_err.max((fz - mg).abs() / mg);
            worst_drift = worst_drift.max((sim.configuration().base_position - p_settled).norm());
        }
    }
    let p_end = sim.configuration().base_position;
    let deflection = (p_settled - p_start).norm();
    let f = sim.total_contact_force();
    let max_tau = sim.joint_torques().iter().fold(0.0f64, |a, t| a.max(t.abs()));
    println!(
        "standing: sum F_z = {:.4} N vs m g = {mg:.4} N (worst rel. error over 2..12 s {worst_force_err:.3e}); \
         F_xy = ({:.3e}, {:.3e}) N; static deflection of the base after 2 s {deflection:.3e} m; \
         base drift over the following 10 s: max {worst_drift:.3e} m, end {:.3e} m; largest holding torque {max_tau:.3} N m",
        f.z,
        f.x,
        f.y,
        (p_end - p_settled).norm(),
    );
    assert!(sim.contacts().iter().filter(|c| c.kind == ContactKind::Sole).all(|c| c.active));
    assert!(sim.contacts().iter().filter(|c| c.kind == ContactKind::Body).all(|c| !c.active));
    assert!(worst_force_err < 0.01, "vertical force error {worst_force_err:e}");
    assert!(worst_drift < 1e-3, "base drift {worst_drift:e} m");
    assert!(deflection < 5e-3, "static deflection {deflection:e} m");
}

#[test]
fn passive_robot_falls() {
    let model = lola();
    let mut sim = Simulator::lola(model).unwrap();
    sim.set_servo_enabled(false);
    let z0 = sim.configuration().base_position.z;
    for _ in 0..2000 {
        sim.step().unwrap();
    }
    let z = sim.configuration().base_position.z;
    println!("servos off: base height {z0:.3} m -> {z:.3} m after 2 s");
    assert!(z0 - z > 0.5, "base dropped only {} m", z0 - z);
}

#[test]
fn a_light_foot_on_stiff_damped_contact_is_stable() {
    // The explicit pitfall of NOTES-crates.md: 1.7 kg foot, 6 points, d = 1e3 N s/m each
    // (c dt / m ≈ 3.5 > 2). Here the robot is dropped 2 cm with the servos on: must not blow up
    // and must come to rest on the floor.
    let model = lola();
    let mut sim = Simulator::lola(model).unwrap();
    let mut q = sim.configuration().clone();
    q.base_position.z += 0.02;
    let nu = DVector::zeros(sim.model().nv());
    sim.set_state(&q, &nu).unwrap();
    let mut v_max: f64 = 0.0;
    for _ in 0..3000 {
        sim.step().unwrap();
        v_max = v_max.max(sim.velocity().norm());
    }
    let v = sim.velocity().norm();
    let mg = sim.model().total_mass() * 9.81;
    let fz = sim.total_contact_force().z;
    println!("dropped 2 cm: max |ν| {v_max:.3e}, after 3 s |ν| = {v:.3e}, F_z / m g = {:.5}", fz / mg);
    assert!(v_max < 2.0, "max |ν| {v_max}");
    assert!(v < 1e-2, "|ν| = {v}");
    assert!((fz - mg).abs() < 0.01 * mg);
}

#[test]
fn stepping_is_deterministic() {
    let run = || {
        let mut sim = Simulator::lola(lola()).unwrap();
        let n = sim.model().n_joints();
        let qd = DVector::from_fn(n, |k, _| 0.05 * ((k as f64) + 1.0).sin());
        sim.set_servo_targets(&qd, &DVector::zeros(n), &DVector::zeros(n)).unwrap();
        for _ in 0..500 {
            sim.step().unwrap();
        }
        (sim.configuration().clone(), sim.velocity().clone())
    };
    let (a, b) = (run(), run());
    assert_eq!(a.0.joints, b.0.joints);
    assert_eq!(a.0.base_position, b.0.base_position);
    assert_eq!(a.1, b.1);
}

#[test]
fn bad_inputs_are_errors() {
    let model = lola();
    let mut sim = Simulator::lola(model).unwrap();
    let n = sim.model().n_joints();
    assert!(sim.set_servo_targets(&DVector::zeros(n - 1), &DVector::zeros(n), &DVector::zeros(n)).is_err());
    let mut nan = DVector::zeros(n);
    nan[0] = f64::NAN;
    assert!(sim.set_servo_targets(&nan, &DVector::zeros(n), &DVector::zeros(n)).is_err());
    assert!(Simulator::new(lola(), SimParams::default(), ServoParams::lola(&lola()), &["l_sole_heel_ot"]).is_err());
    let bad = SimParams { step_s: 0.0, ..SimParams::default() };
    assert!(Simulator::new(lola(), bad, ServoParams::lola(&lola()), &[]).is_err());
}

#[test]
fn very_stiff_servos_are_stable_and_track_at_1_ms() {
    // K = 1e6 N m/rad, D = 2e3 N m s/rad on a 1 kHz step: explicitly this would be unstable
    // for every light link (e.g. the head: K h² / I ≫ 4); implicitly it tracks a step target.
    let model = lola();
    let mut servo = ServoParams::lola(&model);
    servo.stiffness_nm_per_rad.iter_mut().for_each(|k| *k = 1e6);
    servo.damping_nms_per_rad.iter_mut().for_each(|d| *d = 2e3);
    servo.effort_limit_nm.iter_mut().for_each(|t| *t = 1e6); // no saturation in this test
    let mut sim = Simulator::new(model, SimParams { gravity: Vector3::zeros(), ..SimParams::default() }, servo, &[]).unwrap();
    let n = sim.model().n_joints();
    let qd = DVector::from_fn(n, |k, _| 0.05 * ((k as f64) + 1.0).sin());
    sim.set_servo_targets(&qd, &DVector::zeros(n), &DVector::zeros(n)).unwrap();
    for _ in 0..1000 {
        sim.step().unwrap();
    }
    let err = (&sim.configuration().joints - &qd).amax();
    println!("K = 1e6: max tracking error after 1 s {err:.3e} rad, |ν| = {:.3e}", sim.velocity().norm());
    assert!(err < 1e-4, "tracking error {err}");
}

#[test]
fn servo_torque_saturates_at_the_urdf_effort_limit() {
    let model = lola();
    let knee = model.joint_id("l_knee").unwrap().index();
    let limit = model.joints()[knee].limits.effort;
    let mut sim = Simulator::lola(model).unwrap();
    let n = sim.model().n_joints();
    let mut qd = DVector::zeros(n);
    qd[knee] = 1.0; // 1 rad error × 1e5 N m/rad ≫ 378 N m
    sim.set_servo_targets(&qd, &DVector::zeros(n), &DVector::zeros(n)).unwrap();
    let mut worst: f64 = 0.0;
    for _ in 0..300 {
        sim.step().unwrap();
        worst = worst.max(sim.joint_torques()[knee].abs());
        for (k, j) in sim.model().joints().iter().enumerate() {
            assert!(sim.joint_torques()[k].abs() <= j.limits.effort * (1.0 + 1e-9), "{} exceeds its limit", j.name);
        }
    }
    println!("knee torque peak {worst:.3} N m (limit {limit} N m), knee angle after 0.3 s {:.3} rad", sim.configuration().joints[knee]);
    assert!((worst - limit).abs() < 1e-9 * limit);
    assert!(sim.configuration().joints[knee] > 0.1);
}

/// A standing pose with the CoG above the centroid of the sole points: both legs lean forward
/// at the ankles by `s` with the hips compensating (`hip_flex = −ankle_flex`, knees straight,
/// trunk upright, soles flat). `s` is found by the secant method on the CoG offset.
fn cog_centred_pose(model: &Model) -> DVector<f64> {
    let mut kin = Kinematics::new(model);
    let soles: Vec<_> = gaitflow_blocks::sim::LOLA_CONTACT_FRAMES.iter().map(|f| model.frame_id(f).unwrap()).collect();
    let idx: Vec<usize> =
        ["l_hip_flex", "r_hip_flex", "l_ankle_flex", "r_ankle_flex"].iter().map(|j| model.joint_id(j).unwrap().index()).collect();
    let pose = |s: f64| {
        let mut q = Configuration::zero(model);
        q.joints[idx[0]] = -s;
        q.joints[idx[1]] = -s;
        q.joints[idx[2]] = s;
        q.joints[idx[3]] = s;
        q
    };
    let mut offset = |s: f64| {
        let q = pose(s);
        kin.update(model, &q).unwrap();
        let centroid = soles.iter().map(|f| kin.frame_position(*f).x).sum::<f64>() / soles.len() as f64;
        kin.com().x - centroid
    };
    let (mut s0, mut s1) = (0.0, 0.01);
    let (mut f0, mut f1) = (offset(s0), offset(s1));
    for _ in 0..8 {
        if f1.abs() < 1e-9 {
            break;
        }
        let s2 = s1 - f1 * (s1 - s0) / (f1 - f0);
        (s0, f0) = (s1, f1);
        s1 = s2;
        f1 = offset(s1);
    }
    pose(s1).joints
}

/// Max base displacement from step `from` to step `to` of LOLA standing with the servos
/// holding `pose` (zero pose when `None`), and the displacement at a few times.
fn standing_drift(pose: Option<DVector<f64>>, from: usize, to: usize) -> (f64, String) {
    let model = lola();
    let n = model.n_joints();
    let mut sim = Simulator::lola(model).unwrap();
    if let Some(qj) = pose {
        let mut q = sim.configuration().clone();
        q.joints.copy_from(&qj);
        sim.set_state(&q, &DVector::zeros(n + 6)).unwrap();
        sim.place_on_floor().unwrap();
        sim.set_servo_targets(&qj, &DVector::zeros(n), &DVector::zeros(n)).unwrap();
    }
    let mut p_ref = sim.configuration().base_position;
    let mut worst: f64 = 0.0;
    let mut at = Vec::new();
    for i in 1..=to {
        sim.step().unwrap();
        if i == from {
            p_ref = sim.configuration().base_position;
        }
        if i > from {
            let d = (sim.configuration().base_position - p_ref).norm();
            worst = worst.max(d);
            if i % 10_000 == 500 || i == from + 500 {
                at.push(format!("{:.1} s: {d:.2e} m", i as f64 * 1e-3));
            }
        }
    }
    assert!(sim.contacts().iter().filter(|c| c.kind == ContactKind::Sole).all(|c| c.active && !c.sliding));
    (worst, at.join(", "))
}

#[test]
fn standing_60_s_without_creep() {
    // Anchored stiction (contact.rs): the base must not move more than 1 mm from t = 0.5 s
    // (after the touch-down transient) to t = 60.5 s; the viscous regularisation it replaces
    // crept 0.53 mm in 10 s, without bound. In the zero pose the CoG lies behind the centroid
    // of the sole points: the robot touches down level and then rocks back to its tilted
    // equilibrium in a lightly damped (ζ ≈ 0.06, ≈ 2 Hz) mode of the whole body on the sole
    // springs that needs ≈ 5 s to decay (peak 3 mm), so the 0.5 s criterion uses the
    // CoG-centred pose (ankle lean + hip, the way the controller stands), and the zero pose is
    // checked from t = 10.5 s.
    let model = lola();
    let pose = cog_centred_pose(&model);
    let lean = pose[model.joint_id("l_ankle_flex").unwrap().index()];
    let (worst, at) = standing_drift(Some(pose), 500, 60_500);
    println!("standing 60 s, CoG-centred pose (ankle lean {lean:.4} rad): max base displacement from t = 0.5 s {worst:.3e} m ({at})");
    let (worst_zero, at_zero) = standing_drift(None, 10_500, 60_500);
    println!("standing 60 s, zero pose: max base displacement from t = 10.5 s {worst_zero:.3e} m ({at_zero})");
    assert!(worst < 1e-3, "base moved {worst:e} m");
    assert!(worst_zero < 1e-4, "base moved {worst_zero:e} m");
}

#[test]
fn falling_with_servos_off_ends_lying_on_the_floor() {
    // Body contact points (knees, elbows, hands, trunk, pelvis, head): the fall ends on the
    // floor, not through it.
    let mut sim = Simulator::lola(lola()).unwrap();
    sim.set_servo_enabled(false);
    let mut deepest: f64 = 0.0;
    let mut deepest_name = String::new();
    let mut finite = true;
    for _ in 0..3000 {
        sim.step().unwrap();
        for c in sim.contacts() {
            finite &= c.force.iter().all(|x| x.is_finite());
            if c.kind == ContactKind::Body && c.depth > deepest {
                deepest = c.depth;
                deepest_name = c.name.clone();
            }
        }
    }
    let z = sim.configuration().base_position.z;
    let touching: Vec<&str> = sim.contacts().iter().filter(|c| c.active && c.kind == ContactKind::Body).map(|c| c.name.as_str()).collect();
    let fz = sim.total_contact_force().z;
    let mg = sim.model().total_mass() * 9.81;
    println!(
        "fall, servos off, 3 s: base height {z:.3} m, |ν| {:.3e}, F_z / m g {:.3}, deepest body point {deepest:.4} m ({deepest_name}), body points touching: {touching:?}",
        sim.velocity().norm(),
        fz / mg
    );
    assert!(finite);
    assert!(z < 0.4, "base height {z} m");
    assert!(deepest < 0.02, "{deepest_name} {deepest} m below the floor");
}

#[test]
fn a_joint_commanded_past_its_limit_stops_at_the_limit() {
    let model = lola();
    let knee = model.joint_id("l_knee").unwrap().index();
    let (lower, vmax) = (model.joints()[knee].limits.lower, model.joints()[knee].limits.velocity);
    let hip = model.joint_id("r_hip_flex").unwrap().index();
    let hip_vmax = model.joints()[hip].limits.velocity;
    let params = SimParams { gravity: Vector3::zeros(), ..SimParams::default() };
    let servo = ServoParams::lola(&model);
    let mut sim = Simulator::new(model, params, servo, &[]).unwrap();
    let n = sim.model().n_joints();
    let mut qd = DVector::zeros(n);
    qd[knee] = lower - 0.5; // 0.5 rad past the stop: the servo saturates at 378 N m
    qd[hip] = -1.5; // a big step inside the range: the velocity command is clamped
    sim.set_servo_targets(&qd, &DVector::zeros(n), &DVector::zeros(n)).unwrap();
    let mut v_hip: f64 = 0.0;
    for _ in 0..1000 {
        sim.step().unwrap();
        v_hip = v_hip.max(sim.velocity()[6 + hip].abs());
    }
    let q = sim.configuration().joints[knee];
    println!(
        "knee commanded to {:.3} rad (limit {lower} rad): stops at {q:.5} rad ({:.3} mrad past), stop torque {:.1} N m, servo {:.1} N m; \
         hip step -1.5 rad: max |q̇| {v_hip:.3} rad/s (URDF limit {hip_vmax} rad/s), knee limit {vmax}",
        qd[knee],
        (lower - q) * 1e3,
        sim.limit_torques()[knee],
        sim.joint_torques()[knee]
    );
    assert!((q - lower).abs() < 3e-3, "knee at {q}, limit {lower}");
    // The top speed limits the joint (not the velocity command, which is Ĝ_e = 2.25 times the
    // joint's rate): the hip reaches its top speed and stays within 1 % of it — measured
    // 12.13 rad/s for 12.06, the transient of the floating base's reaction. Clamping the
    // command at the top speed held the joint to 12.06/2.25 = 5.4 rad/s.
    assert!(v_hip <= 1.01 * hip_vmax, "hip speed {v_hip} above {hip_vmax} by more than 1 %");
    assert!(v_hip >= 0.95 * hip_vmax, "hip speed {v_hip} does not reach its top speed {hip_vmax}");
    assert!((sim.configuration().joints[hip] + 1.5).abs() < 1e-2);
}

/// Hip flexion of the floating robot without gravity tracking `q_d(t)` with `q̇_ff = gain q̇_d`:
/// returns (RMS error, mean of e / q̇_d over the samples with |q̇_d| > 0.5 rad/s) after 0.5 s.
fn hip_tracking(gain: f64, ramp: bool) -> (f64, f64) {
    let model = lola();
    let hip = model.joint_id("r_hip_flex").unwrap().index();
    let params = SimParams { gravity: Vector3::zeros(), ..SimParams::default() };
    let servo = ServoParams::lola(&model);
    let mut sim = Simulator::new(model, params, servo, &[]).unwrap();
    let n = sim.model().n_joints();
    let (mut qd, mut qdd, zero) = (DVector::zeros(n), DVector::zeros(n), DVector::zeros(n));
    let w = 2.0 * std::f64::consts::PI;
    let (mut sum2, mut count, mut ratio, mut rcount) = (0.0, 0, 0.0, 0);
    for i in 0..1500 {
        let t = (i + 1) as f64 * 1e-3; // target at the end of the step
        let (q, v) = if ramp { (-t, -1.0) } else { (-0.4 * (1.0 - (w * t).cos()), -0.4 * w * (w * t).sin()) };
        qd[hip] = q;
        qdd[hip] = gain * v;
        sim.set_servo_targets(&qd, &qdd, &zero).unwrap();
        sim.step().unwrap();
        if t > 0.5 {
            let e = q - sim.configuration().joints[hip];
            sum2 += e * e;
            count += 1;
            if v.abs() > 0.5 {
                ratio += e / v;
                rcount += 1;
            }
        }
    }
    ((sum2 / count as f64).sqrt(), ratio / rcount as f64)
}

#[test]
fn servo_tracking_error_grows_with_velocity_and_feedforward_cancels_it() {
    // Thesis section 3.3.3: Δθ ≈ k_e θ̇_d, k_e = 0.005 s, with plain velocity feedforward;
    // Ĝ_e = 1 + k_e G_p = 2.25 (3.13) removes it.
    let (_, k_ramp) = hip_tracking(1.0, true);
    let (rms_plain, k_sine) = hip_tracking(1.0, false);
    let (rms_ff, _) = hip_tracking(2.25, false);
    let reduction = 1.0 - rms_ff / rms_plain;
    println!(
        "hip flexion tracking: e / q̇_d = {k_ramp:.5} s on a 1 rad/s ramp, {k_sine:.5} s on a 1 Hz sine (thesis k_e = 0.005 s); \
         RMS error q̇_ff = q̇_d: {rms_plain:.3e} rad, q̇_ff = 2.25 q̇_d: {rms_ff:.3e} rad (reduction {:.1} %, thesis ≈ 90 %)",
        100.0 * reduction
    );
    assert!((k_ramp - 0.005).abs() < 0.15 * 0.005, "ramp k_e {k_ramp}");
    assert!((k_sine - 0.005).abs() < 0.15 * 0.005, "sine k_e {k_sine}");
    assert!(reduction >= 0.8, "reduction {reduction}");
}

#[test]
fn a_constant_external_force_gives_the_expected_momentum_rate() {
    let model = lola();
    let params = SimParams { gravity: Vector3::zeros(), ..SimParams::default() };
    let servo = ServoParams::lola(&model);
    let mut sim = Simulator::new(model, params, servo, &[]).unwrap();
    let f = Vector3::new(30.0, -10.0, 0.0);
    let r = Vector3::new(0.1, 0.0, 0.3);
    sim.set_external_force("upper_body", &r, &f).unwrap();
    assert_eq!(sim.external_force(0), Some((r, f)));
    let (_, p0) = sim.world_momentum().unwrap();
    for _ in 0..1000 {
        sim.step().unwrap();
    }
    let (_, p1) = sim.world_momentum().unwrap();
    let rate = (p1 - p0) / 1.0;
    println!("push {f:?} N for 1 s: dP/dt = ({:.4}, {:.4}, {:.4}) N", rate.x, rate.y, rate.z);
    // Semi-implicit Euler conserves momentum only to O(h) (see the free-flight test).
    assert!((rate - f).norm() < 5e-3 * f.norm(), "momentum rate {rate:?}");
    sim.clear_external_forces();
    assert_eq!(sim.external_force(0), None);
}

#[test]
fn mass_scale_scales_the_standing_load() {
    let model = lola();
    let mg = model.total_mass() * 9.81;
    let mut sim = Simulator::lola_with(model, SimParams { mass_scale: 1.05, ..SimParams::default() }).unwrap();
    for _ in 0..2000 {
        sim.step().unwrap();
    }
    let fz = sim.total_contact_force().z;
    println!("mass_scale 1.05: sum F_z = {fz:.3} N = {:.5} m g", fz / mg);
    assert!((fz / mg - 1.05).abs() < 1e-3, "F_z / m g = {}", fz / mg);
}
