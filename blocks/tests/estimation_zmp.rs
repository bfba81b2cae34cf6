//! `FootZmp` / `zmp_from_wrenches` (thesis (5.31)–(5.32)): synthetic wrenches, the simulator's
//! true contact forces while standing (the ZMP equals the centre of pressure of the contact
//! points and lies in the support polygon), and the block on the simulated robot's sensors
//! against the truth (no allocation per step).

use gaitflow_blocks::estimation::{FootZmp, zmp_from_wrenches};
use gaitflow_blocks::local::ik::{IkParams, InverseKinematics};
use gaitflow_blocks::local::{FootWrenches, JointVector};
use gaitflow_blocks::model::{Configuration, Kinematics, Model};
use gaitflow_blocks::sim::robot::SimulatedRobot;
use gaitflow_blocks::sim::{ContactKind, Simulator};
use gaitflow_framework::testing::{Harness, HarnessOptions};
use nalgebra::{UnitQuaternion, Vector2, Vector3, Vector4};
mod common;

#[global_allocator]
static A: common::Counting = common::Counting;

const URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf");

fn lola() -> Model {
    Model::from_urdf_file(URDF).unwrap_or_else(|e| panic!("{e}"))
}

/// Wrench about `sole` of point forces `(point, force)`.
fn wrench_about(sole: &Vector3<f64>, pts: &[(Vector3<f64>, Vector3<f64>)]) -> (Vector3<f64>, Vector3<f64>) {
    pts.iter().fold((Vector3::zeros(), Vector3::zeros()), |(f, t), (p, fc)| (f + fc, t + (p - sole).cross(fc)))
}

#[test]
fn synthetic_wrenches_give_the_centre_of_pressure() {
    let soles = [Vector3::new(0.02, -0.1, 0.0), Vector3::new(-0.01, 0.1, 0.0)];
    let right =
        [(Vector3::new(0.1, -0.12, 0.0), Vector3::new(5.0, 1.0, 200.0)), (Vector3::new(-0.05, -0.08, 0.0), Vector3::new(0.0, 0.0, 100.0))];
    let left = [(Vector3::new(0.0, 0.1, 0.0), Vector3::new(-3.0, 2.0, 300.0))];
    let (fr, tr) = wrench_about(&soles[0], &right);
    let (fl, tl) = wrench_about(&soles[1], &left);
    let feet = FootWrenches { force_n: [fr, fl], torque_nm: [tr, tl] };
    let z = zmp_from_wrenches(&feet, &soles, 0.0, 50.0).unwrap();
    let all: Vec<_> = right.iter().chain(&left).collect();
    let fz: f64 = all.iter().map(|(_, f)| f.z).sum();
    let cop = all.iter().fold(Vector2::zeros(), |a, (p, f)| a + Vector2::new(p.x, p.y) * f.z) / fz;
    println!("synthetic: ZMP {z:?}, CoP {cop:?}");
    assert!((z - cop).norm() < 1e-12, "{z} vs {cop}");
    // Single support: only the left foot loaded, its ZMP moves with its own moment.
    let mut ss = FootWrenches::default();
    ss.force_n[1] = Vector3::new(0.0, 0.0, 600.0);
    ss.torque_nm[1] = Vector3::new(6.0, -12.0, 0.0); // CoP 0.02 m forward, 0.01 m to the left of the sole
    let z = zmp_from_wrenches(&ss, &soles, 0.0, 50.0).unwrap();
    assert!((z - Vector2::new(-0.01 + 0.02, 0.1 + 0.01)).norm() < 1e-12, "{z}");
    // Below the force threshold or with a NaN: no ZMP.
    assert!(zmp_from_wrenches(&FootWrenches::default(), &soles, 0.0, 50.0).is_none());
    ss.torque_nm[0].x = f64::NAN;
    assert!(zmp_from_wrenches(&ss, &soles, 0.0, 50.0).is_none());
}

/// Convex hull (monotone chain), counter-clockwise.
fn hull(mut p: Vec<Vector2<f64>>) -> Vec<Vector2<f64>> {
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    let cross = |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| (a - o).perp(&(b - o));
    let mut h: Vec<Vector2<f64>> = Vec::new();
    for pass in 0..2 {
        let start = h.len();
        let it: Vec<_> = if pass == 0 { p.clone() } else { p.iter().rev().cloned().collect() };
        for q in it {
            while h.len() >= start + 2 && cross(&h[h.len() - 2], &h[h.len() - 1], &q) <= 0.0 {
                h.pop();
            }
            h.push(q);
        }
        h.pop();
    }
    h
}

/// Smallest signed distance of `z` to the hull edges (> 0 inside).
fn margin(h: &[Vector2<f64>], z: &Vector2<f64>) -> f64 {
    (0..h.len()).map(|i| (h[(i + 1) % h.len()] - h[i]).normalize().perp(&(z - h[i]))).fold(f64::INFINITY, f64::min)
}

#[test]
fn zmp_of_the_true_contact_forces_is_the_centre_of_pressure_when_standing() {
    let model = lola();
    let soles = [model.frame_id("r_sole").unwrap(), model.frame_id("l_sole").unwrap()];
    let mut sim = Simulator::lola(model.clone()).unwrap();
    let mut kin = Kinematics::new(&model);
    let mut worst: f64 = 0.0;
    let mut min_margin = f64::INFINITY;
    for i in 1..=3000 {
        sim.step().unwrap();
        if i < 2000 || i % 100 != 0 {
            continue;
        }
        kin.update(&model, sim.configuration()).unwrap();
        let s = [kin.frame_position(soles[0]), kin.frame_position(soles[1])];
        let mut feet = FootWrenches::default();
        let (mut fz, mut cop, mut zc, mut pts) = (0.0, Vector2::zeros(), 0.0, Vec::new());
        for c in sim.contacts().iter().filter(|c| c.kind == ContactKind::Sole && c.active) {
            let k = if c.name.starts_with("r_sole") { 0 } else { 1 };
            feet.force_n[k] += c.force;
            feet.torque_nm[k] += (c.position - s[k]).cross(&c.force);
            fz += c.force.z;
            cop += Vector2::new(c.position.x, c.position.y) * c.force.z;
            zc += c.position.z * c.force.z;
            pts.push(Vector2::new(c.position.x, c.position.y));
        }
        let (cop, zc) = (cop / fz, zc / fz);
        // The ZMP on the plane through the (force-weighted) contact height.
        let z = zmp_from_wrenches(&feet, &s, zc, 50.0).unwrap();
        let h = hull(pts);
        worst = worst.max((z - cop).norm());
        min_margin = min_margin.min(margin(&h, &z));
        if i == 3000 {
            println!(
                "standing t = 3 s: ZMP {z:?}, CoP of the contact points {cop:?}, support polygon {} corners, margin {:.4} m",
                h.len(),
                margin(&h, &z)
            );
        }
    }
    println!("standing 2..3 s: max |ZMP − CoP| = {worst:.3e} m, min margin to the support polygon {min_margin:.4} m");
    assert!(worst < 1e-4, "{worst:e}");
    assert!(min_margin > 0.01, "ZMP outside or at the edge of the support polygon: {min_margin}");
}

/// Motor targets of the IK's initial (comfort) pose: knees bent, standing.
fn standing_theta() -> JointVector {
    let ik = InverseKinematics::new(lola(), &IkParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let q = &ik.configuration().joints;
    JointVector::from_fn(|i, _| q[i] * ik.gear_ratios()[i])
}

#[test]
fn block_on_the_robot_sensors_matches_the_truth_relative_to_the_stance_sole() {
    let opts = || HarnessOptions { base_rate_hz: 1000, period_ticks: Some(1), dir: ".".into(), seed: 3 };
    let mut robot = Harness::with::<SimulatedRobot>(&format!("(urdf: {URDF:?}, release_s: 0.05)"), opts()).unwrap();
    let mut zmp = Harness::with::<FootZmp>(&format!("(urdf: {URDF:?})"), opts()).unwrap();
    let th = robot.input::<JointVector>("theta_d");
    let (feet, tfeet, incl, theta) = (
        robot.output::<FootWrenches>("feet"),
        robot.output::<FootWrenches>("true_feet"),
        robot.output::<Vector2<f64>>("inclination_rad"),
        robot.output::<JointVector>("theta"),
    );
    let (q, bp, bq) = (
        robot.output::<JointVector>("q"),
        robot.output::<Vector3<f64>>("base_position_m"),
        robot.output::<Vector4<f64>>("base_orientation_xyzw"),
    );
    let (zi_feet, zi_theta, zi_incl) =
        (zmp.input::<FootWrenches>("feet"), zmp.input::<JointVector>("theta"), zmp.input::<Vector2<f64>>("inclination_rad"));
    let (zo, zv, zs, zf) = (
        zmp.output::<Vector2<f64>>("zmp_m"),
        zmp.output::<bool>("valid"),
        zmp.output::<Vector3<f64>>("stance_sole_m"),
        zmp.output::<bool>("fault"),
    );
    let model = lola();
    let soles = [model.frame_id("r_sole").unwrap(), model.frame_id("l_sole").unwrap()];
    let mut kin = Kinematics::new(&model);
    let mut cfg = Configuration::zero(&model);
    robot.set(&th, standing_theta());
    let mut worst: f64 = 0.0;
    let mut allocs = 0;
    for k in 0..2000 {
        robot.step();
        zmp.set(&zi_feet, robot.get(&feet));
        zmp.set(&zi_theta, robot.get(&theta));
        zmp.set(&zi_incl, robot.get(&incl));
        let before = common::allocations();
        zmp.step();
        allocs += common::allocations() - before;
        assert!(!zmp.get(&zf));
        if k < 40 {
            assert!(!zmp.get(&zv), "hanging in the hoist: no ZMP");
        }
        if k < 1000 {
            continue;
        }
        assert!(zmp.get(&zv));
        // Truth: ZMP of the true wrenches at the true sole points, relative to the stance sole.
        let qq = robot.get(&bq);
        cfg.base_position = robot.get(&bp);
        cfg.base_orientation = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qq[3], qq[0], qq[1], qq[2]));
        cfg.joints.copy_from_slice(robot.get(&q).as_slice());
        kin.update(&model, &cfg).unwrap();
        let s = [kin.frame_position(soles[0]), kin.frame_position(soles[1])];
        let tf = robot.get(&tfeet);
        let st = if robot.get(&feet).force_n[1].z > robot.get(&feet).force_n[0].z { 1 } else { 0 };
        let truth = zmp_from_wrenches(&tf, &s, s[st].z, 50.0).unwrap() - Vector2::new(s[st].x, s[st].y);
        let est = zmp.get(&zo) - zmp.get(&zs).xy();
        worst = worst.max((est - truth).norm());
    }
    println!("FootZmp on the robot's sensors (standing 1..2 s): max |(ZMP − stance sole) − truth| = {worst:.3e} m");
    assert!(worst < 5e-3, "{worst:e}");
    assert_eq!(allocs, 0, "allocations in FootZmp::step");
}
