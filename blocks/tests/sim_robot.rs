//! Validation of the simulator core `gaitflow_blocks::sim` on the LOLA model
//! (`graphs/robots/lola.urdf`): passive energy and momentum conservation, standing on the
//! floor with the servos holding the zero pose, and falling with the servos off. The ABA vs
//! CRBA/RNEA identity is a unit test in `blocks/src/sim/aba.rs`.

use gaitflow_blocks::model::{Configuration, Model};
use gaitflow_blocks::sim::{ServoParams, SimParams, Simulator};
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
    let params = SimParams { step_s: h, gravity, ..SimParams::default() };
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
    assert!(sim.contacts().iter().all(|c| c.active));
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
    qd[knee] = 1.0; // 1 rad error × 3e4 N m/rad ≫ 378 N m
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
