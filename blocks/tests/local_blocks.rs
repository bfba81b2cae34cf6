//! The local-control block adapters through the framework test harness: ports, params and
//! the wiring of each algorithm (thesis 3.2.3, 3.3.3).

use gaitflow_blocks::local::ik::gear_ratio;
use gaitflow_blocks::local::{
    FootWrenches, HybridForceControl, InertialStabilization, InverseKinematicsBlock, JointVector, JointVelocityFeedforward,
};
use gaitflow_blocks::model::{BodyId, Kinematics, Model};
use gaitflow_blocks::signals::{ContactWrench, ForceDistribution, TaskSpaceSample};
use gaitflow_framework::Registry;
use gaitflow_framework::testing::{Harness, HarnessOptions};
use nalgebra::{Rotation3, Vector2, Vector3};
use std::path::PathBuf;

fn graphs_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs"))
}

fn opts() -> HarnessOptions {
    HarnessOptions { base_rate_hz: 1000, period_ticks: Some(1), dir: graphs_dir(), seed: 0 }
}

#[test]
fn kinds_are_registered() {
    let mut r = Registry::with_generic_blocks();
    gaitflow_blocks::register(&mut r);
    for k in ["InertialStabilization", "HybridForceControl", "InverseKinematics", "JointVelocityFeedforward"] {
        assert!(r.kind(k).is_some(), "{k} not registered");
    }
}

#[test]
fn ik_block_outputs_joint_and_motor_targets() {
    let m = Model::from_urdf_file(graphs_dir().join("robots/lola.urdf")).unwrap_or_else(|e| panic!("{e}"));
    let mut h = Harness::with::<InverseKinematicsBlock>("()", opts()).unwrap_or_else(|e| panic!("{e}"));
    let w_in = h.input::<TaskSpaceSample>("w_mod");
    let (q_d, th_d, err, fault, cog) = (
        h.output::<JointVector>("q_d"),
        h.output::<JointVector>("theta_d"),
        h.output::<f64>("task_error"),
        h.output::<bool>("fault"),
        h.output::<Vector3<f64>>("cog_m"),
    );
    // Target: a standing pose 5 cm lower than the zero configuration, feet under the hips.
    let kin = Kinematics::new(&m);
    let rb = *kin.body_rotation(BodyId::BASE);
    let mut w = TaskSpaceSample { valid: true, ..Default::default() };
    let c = kin.com();
    for (i, n) in ["r_sole", "l_sole"].iter().enumerate() {
        let p = kin.frame_position(m.frame_id(n).unwrap_or_else(|e| panic!("{e}")));
        w.pos.foot_rel_cog_m[i] = p - c + Vector3::new(0.0, 0.0, 0.05);
    }
    w.pos.cog_m = c - Vector3::new(0.0, 0.0, 0.05);
    assert!(rb == nalgebra::Matrix3::identity());
    h.set(&w_in, w);
    h.step_n(3);
    assert!(!h.get(&fault) && h.get(&err) < 1e-6, "task error {}", h.get(&err));
    assert!((h.get(&cog) - w.pos.cog_m).norm() < 1e-6);
    let (q, th) = (h.get(&q_d), h.get(&th_d));
    for (k, j) in m.joints().iter().enumerate() {
        assert!((th[k] - gear_ratio(&j.name) * q[k]).abs() < 1e-12);
    }
    // Knees bent to lower the hips.
    let knee = m.joint_id("l_knee").unwrap_or_else(|e| panic!("{e}")).index();
    assert!(q[knee] > 0.1);
    // NaN target: q_d held, fault raised.
    let mut bad = w;
    bad.pos.foot_rel_cog_m[0].x = f64::NAN;
    h.set(&w_in, bad);
    h.step();
    assert!(h.get(&fault));
    assert_eq!(h.get(&q_d), q);
}

#[test]
fn stabilization_block_restores_a_forward_lean() {
    let mut h = Harness::with::<InertialStabilization>("()", opts()).unwrap_or_else(|e| panic!("{e}"));
    assert!(!h.direct_feedthrough(), "CoG feedback from the IK needs a delayed input");
    let (ld, rho, incl) =
        (h.input::<ContactWrench>("lambda_d"), h.input::<ForceDistribution>("rho"), h.input::<Vector2<f64>>("inclination_rad"));
    let (w_d, cog) = (h.input::<TaskSpaceSample>("w_d"), h.input::<Vector3<f64>>("cog_ik_m"));
    let (feet, stab) = (h.output::<FootWrenches>("feet"), h.output::<Vector3<f64>>("stab"));
    h.set(&ld, ContactWrench { force_n: Vector3::new(0.0, 0.0, 600.0), ..Default::default() });
    h.set(&rho, ForceDistribution { rho: [1.0, 0.0], planned_contact: [true, false] });
    let r = Rotation3::from_euler_angles(0.0, 0.04, 0.0);
    h.set(&incl, gaitflow_blocks::local::stabilization::inclinations_from_rotation(r.matrix()));
    let mut w = TaskSpaceSample::default();
    w.pos.cog_m.z = 0.9;
    h.set(&w_d, w);
    h.set(&cog, Vector3::new(0.0, 0.0, 0.9));
    h.step_n(2);
    let s = h.get(&stab);
    assert!(s.y < 0.0 && s.z.abs() < 1e-9, "{s}");
    let f = h.get(&feet);
    assert!(f.torque_nm[0].y < 0.0 && f.torque_nm[1] == Vector3::zeros() && f.force_n[1] == Vector3::zeros());
}

#[test]
fn force_control_block_lowers_an_underloaded_foot() {
    let mut h = Harness::with::<HybridForceControl>("(k_lambda_per_s: (30.0, 30.0, 30.0))", opts()).unwrap_or_else(|e| panic!("{e}"));
    let (w_d, tgt, rho) = (h.input::<TaskSpaceSample>("w_d"), h.input::<FootWrenches>("lambda_feet"), h.input::<ForceDistribution>("rho"));
    let (w_mod, weight) = (h.output::<TaskSpaceSample>("w_mod"), h.output::<[f64; 2]>("weight"));
    h.set(&w_d, TaskSpaceSample { valid: true, ..Default::default() });
    h.set(&tgt, FootWrenches { force_n: [Vector3::new(0.0, 0.0, 300.0); 2], ..Default::default() });
    h.set(&rho, ForceDistribution { rho: [0.5, 0.5], planned_contact: [true, false] });
    h.step();
    let w = h.get(&w_mod);
    assert!(w.pos.foot_rel_cog_m[0].z < 0.0 && w.pos.foot_rel_cog_m[1].z == 0.0);
    assert_eq!(h.get(&weight), [1.0, 0.0]);
}

#[test]
fn feedforward_block_scales_the_velocity_and_learns() {
    let mut h = Harness::with::<JointVelocityFeedforward>("(k_rl_initial: 1.3)", opts()).unwrap_or_else(|e| panic!("{e}"));
    let v = h.input::<JointVector>("theta_dot_d");
    let out = h.output::<JointVector>("theta_dot_ff");
    h.set(&v, JointVector::from_element(2.0));
    h.step();
    assert!((h.get(&out) - JointVector::from_element(4.6)).norm() < 1e-12);
    // Default: the learnt gains of Table A.1 per joint.
    let m = Model::from_urdf_file(graphs_dir().join("robots/lola.urdf")).unwrap_or_else(|e| panic!("{e}"));
    let names: Vec<&str> = m.joints().iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, gaitflow_blocks::local::LOLA_JOINTS, "joint order of the URDF changed");
    let mut h = Harness::with::<JointVelocityFeedforward>("()", opts()).unwrap_or_else(|e| panic!("{e}"));
    let (v, k) = (h.input::<JointVector>("theta_dot_d"), h.output::<JointVector>("k_rl"));
    h.set(&v, JointVector::from_element(1.0));
    h.step();
    let k = h.get(&k);
    let at = |n: &str| k[names.iter().position(|x| *x == n).unwrap_or(usize::MAX).min(23)];
    assert_eq!(
        (at("r_hip_flex"), at("l_knee"), at("r_ankle_flex"), at("l_toe"), at("pelvis_rot"), at("r_elbow")),
        (1.3, 1.0, 0.8, 0.6, 1.0, 0.8)
    );
    // Learning with a constant tracking error: the cost never falls after the first raise,
    // so every gain goes back to its start value and the policy stops.
    let mut h =
        Harness::with::<JointVelocityFeedforward>("(learn: true, trial_s: 0.1, settle_s: 0.01)", opts()).unwrap_or_else(|e| panic!("{e}"));
    let td = h.input::<JointVector>("theta_d");
    let (k, learning) = (h.output::<JointVector>("k_rl"), h.output::<bool>("learning"));
    h.set(&td, JointVector::from_element(0.01));
    h.step_n(150);
    assert!(h.get(&learning));
    assert!((h.get(&k) - JointVector::from_element(0.1)).norm() < 1e-12);
    h.step_n(100);
    assert!(!h.get(&learning));
    assert_eq!(h.get(&k), JointVector::zeros());
    assert!(Harness::with::<JointVelocityFeedforward>("(learn: true, trial_s: 0.1, settle_s: 0.2)", opts()).is_err());
}
