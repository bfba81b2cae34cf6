//! The `SimulatedRobot` block: set-down from the hoist, standing on its servos, pushes, sensor
//! outputs against the truth, bad targets held, bad params rejected, no allocation per tick;
//! the sensor models allocate nothing either.

use gaitflow_blocks::local::ik::{IkParams, InverseKinematics};
use gaitflow_blocks::local::{FootWrenches, JointVector};
use gaitflow_blocks::model::Model;
use gaitflow_blocks::sim::robot::SimulatedRobot;
use gaitflow_blocks::sim::sensors::*;
use gaitflow_framework::testing::{Harness, HarnessOptions};
use nalgebra::{Vector2, Vector3};
mod common;

#[global_allocator]
static A: common::Counting = common::Counting;

const URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf");

/// Motor targets of the IK's initial (comfort) pose: knees bent, standing.
fn standing_theta() -> JointVector {
    let m = Model::from_urdf_file(URDF).unwrap_or_else(|e| panic!("{e}"));
    let ik = InverseKinematics::new(m, &IkParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let q = &ik.configuration().joints;
    JointVector::from_fn(|i, _| q[i] * ik.gear_ratios()[i])
}

fn robot(params: &str) -> Harness {
    let p = format!("(urdf: {URDF:?}, {params})");
    Harness::with::<SimulatedRobot>(&p, HarnessOptions { base_rate_hz: 1000, period_ticks: Some(1), dir: ".".into(), seed: 3 })
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn stands_after_release_and_sensors_read_the_truth() {
    let mut h = robot("release_s: 0.05, ideal_sensors: true");
    assert!(!h.direct_feedthrough(), "the robot must break the control loop");
    let th = h.input::<JointVector>("theta_d");
    let (feet, tfeet, incl, tincl) = (
        h.output::<FootWrenches>("feet"),
        h.output::<FootWrenches>("true_feet"),
        h.output::<Vector2<f64>>("inclination_rad"),
        h.output::<Vector2<f64>>("true_inclination_rad"),
    );
    let (fallen, q, theta, sw) = (
        h.output::<bool>("fallen"),
        h.output::<JointVector>("q"),
        h.output::<JointVector>("theta"),
        h.output::<[bool; 2]>("contact_switch"),
    );
    let cog = h.output::<Vector3<f64>>("true_cog_m");
    let target = standing_theta();
    h.set(&th, target);
    h.step_n(40);
    // Hanging: no load.
    assert_eq!(h.get(&tfeet).force_n[0].z, 0.0);
    h.step_n(2000);
    let f = h.get(&tfeet);
    let total = f.force_n[0].z + f.force_n[1].z;
    assert!((total - 60.0 * 9.81).abs() < 5.0, "ΣF_z = {total}");
    assert!(!h.get(&fallen));
    assert_eq!(h.get(&sw), [true, true]);
    assert!(h.get(&cog).z > 0.8);
    // Ideal sensors: measured = truth (up to the rotation into the sensor frame and back).
    let m = h.get(&feet);
    for i in 0..2 {
        assert!((m.force_n[i] - f.force_n[i]).norm() < 1e-9 && (m.torque_nm[i] - f.torque_nm[i]).norm() < 1e-9, "{m:?} vs {f:?}");
    }
    assert_eq!(h.get(&incl), h.get(&tincl));
    assert!(h.get(&tincl).norm() < 0.02, "{}", h.get(&tincl));
    // The joints hold the commanded pose (motor side within a few mrad · gear).
    let err = (h.get(&theta) - target).abs().max();
    assert!(err < 0.2, "motor tracking error {err} rad");
    assert!((h.get(&q)[5] - target[5] / 72.0).abs() < 5e-3);
}

#[test]
fn non_finite_targets_are_held_and_flagged() {
    let mut h = robot("release_s: 0.0");
    let th = h.input::<JointVector>("theta_d");
    let fault = h.output::<bool>("fault");
    let q = h.output::<JointVector>("q");
    h.set(&th, standing_theta());
    h.step_n(300);
    assert!(!h.get(&fault));
    let before = h.get(&q);
    let mut bad = standing_theta();
    bad[4] = f64::NAN;
    h.set(&th, bad);
    h.step_n(10);
    assert!(h.get(&fault));
    assert!(h.get(&q).iter().all(|x| x.is_finite()));
    assert!((h.get(&q) - before).abs().max() < 2e-3);
}

#[test]
fn a_push_moves_the_robot_and_is_reported() {
    let push = "pushes: [(start_s: 1.0, duration_s: 0.1, peak_force_n: 100.0, direction_rad: 0.0, height_m: 1.2)]";
    let mut h = robot(&format!("release_s: 0.0, {push}"));
    let th = h.input::<JointVector>("theta_d");
    let (pf, cogv) = (h.output::<Vector3<f64>>("push_force_n"), h.output::<Vector3<f64>>("true_cog_velocity_m_per_s"));
    h.set(&th, standing_theta());
    h.step_n(1000);
    assert_eq!(h.get(&pf), Vector3::zeros());
    let v0 = h.get(&cogv).x;
    h.step_n(50);
    assert!((h.get(&pf).x - 100.0).abs() < 1e-9 && h.get(&pf).y.abs() < 1e-9);
    h.step_n(60);
    assert_eq!(h.get(&pf), Vector3::zeros());
    // 10 N s on 60 kg is 0.17 m/s; the stiff robot on its feet passes part of it to the floor.
    let dv = h.get(&cogv).x - v0;
    assert!(dv > 0.02, "CoG velocity change {dv} m/s");
}

#[test]
fn bad_params_are_rejected_with_the_field() {
    let over = "pushes: [(start_s: 1.0, duration_s: 0.5, peak_force_n: 10.0, direction_rad: 0.0), (start_s: 1.2, duration_s: 0.1, peak_force_n: 10.0, direction_rad: 0.0)]";
    let e = Harness::try_new::<SimulatedRobot>(&format!("(urdf: {URDF:?}, {over})"), 1000).err().unwrap();
    assert!(e.contains("overlaps"), "{e}");
    let e = Harness::try_new::<SimulatedRobot>(&format!("(urdf: {URDF:?}, mass_scale: 0.0)"), 1000).err().unwrap();
    assert!(e.contains("mass_scale"), "{e}");
    let e = Harness::try_new::<SimulatedRobot>("(urdf: \"/nonexistent.urdf\")", 1000).err().unwrap();
    assert!(e.contains("/nonexistent.urdf"), "{e}");
}

#[test]
fn the_block_allocates_nothing_per_tick() {
    let mut h = robot("release_s: 0.01, pushes: [(start_s: 0.2, duration_s: 0.05, peak_force_n: 50.0, direction_rad: 1.0)]");
    let th = h.input::<JointVector>("theta_d");
    h.set(&th, standing_theta());
    h.step_n(100);
    let before = common::allocations();
    h.step_n(300);
    assert_eq!(common::allocations(), before, "allocations in SimulatedRobot::step");
}

#[test]
fn sensor_models_allocate_nothing() {
    let mut rng = gaitflow_framework::block::block_rng(1, "x");
    let mut imu = Imu::new(ImuParams::default(), 0.001).unwrap();
    let mut fts = ForceTorqueSensor::new(FtsParams::default(), 0.001).unwrap();
    let mut sw = ContactSwitches::<4>::new(ContactSwitchParams::default(), 0.001).unwrap();
    let mut enc = Encoder::new(EncoderParams::default(), 0.001).unwrap();
    let mut dl = DelayLine::<f64>::new(5);
    let before = common::allocations();
    let mut acc = 0.0;
    for k in 0..5000 {
        let t = ImuTruth { vertical_foot_force_n: (k % 300) as f64, ..ImuTruth::default() };
        if k % 700 == 0 {
            imu.impact(Vector2::new(0.01, 0.02));
        }
        acc += imu.update(&mut rng, &t).inclination_rad.x;
        acc += fts.update(&mut rng, &Wrench::new(Vector3::new(0.0, 0.0, k as f64), Vector3::zeros())).wrench.force_n.z;
        acc += f64::from(u8::from(sw.update(&[k as f64 % 40.0; 4])[0]));
        acc += enc.update(k as f64 * 1e-4).joint_velocity_rad_per_s;
        acc += dl.push(acc);
    }
    assert_eq!(common::allocations(), before, "{acc}");
}
