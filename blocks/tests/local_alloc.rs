//! The local control allocates nothing per 1 kHz tick once running: stabilisation (3.1),
//! force control (3.2)–(3.4), inverse kinematics (3.5) including its hold-on-NaN path, and
//! the feedforward with its learning policy (3.13)–(3.14).

use gaitflow_blocks::local::ik::{IkParams, InverseKinematics, body_angles};
use gaitflow_blocks::local::stabilization::StabilizationInput;
use gaitflow_blocks::local::{
    FeedforwardLearner, FootWrenches, ForceControlParams, HybridForceController, InertialStabilizer, JointVector, StabilizationGains,
    VelocityFeedforward,
};
use gaitflow_blocks::model::{BodyId, Kinematics, Model};
use gaitflow_blocks::signals::{ContactWrench, ForceDistribution, TaskSpaceSample};
use nalgebra::{Rotation3, Vector2, Vector3};
mod common;
use common::allocations;

#[global_allocator]
static A: common::Counting = common::Counting;

#[test]
fn local_control_allocates_nothing_per_tick() {
    let m = Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf")).unwrap_or_else(|e| panic!("{e}"));
    let mut ik = InverseKinematics::new(m.clone(), &IkParams::default()).unwrap_or_else(|e| panic!("{e}"));
    // Target: the comfort pose's task, with the CoG swaying 2 cm sideways.
    let mut kin = Kinematics::new(&m);
    kin.update(&m, ik.configuration()).unwrap_or_else(|e| panic!("{e}"));
    let mut w0 = TaskSpaceSample { valid: true, ..Default::default() };
    let c = kin.com();
    let rb = *kin.body_rotation(BodyId::BASE);
    for (i, n) in ["r_sole", "l_sole"].iter().enumerate() {
        let pose = kin.frame_pose(m.frame_id(n).unwrap_or_else(|e| panic!("{e}")));
        w0.pos.foot_rel_cog_m[i] = pose.translation.vector - c;
        let (r, p, y) = Rotation3::from_matrix_unchecked(rb.transpose() * pose.rotation.to_rotation_matrix().into_inner()).euler_angles();
        w0.pos.foot_orient_rad[i] = Vector3::new(r, p, y);
    }
    w0.pos.cog_m = c;
    w0.pos.body_orient_rad = body_angles(&rb);
    let samples: Vec<TaskSpaceSample> = (0..1000)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let mut w = w0;
            let (s, v) = (0.02 * (3.0 * t).sin(), 0.06 * (3.0 * t).cos());
            w.pos.cog_m.y += s;
            w.vel.cog_m.y += v;
            for i in 0..2 {
                w.pos.foot_rel_cog_m[i].y -= s;
                w.vel.foot_rel_cog_m[i].y -= v;
            }
            w
        })
        .collect();
    let stab = InertialStabilizer::new(StabilizationGains::default());
    let mut fc = HybridForceController::new(ForceControlParams::default());
    let mut learner = FeedforwardLearner::<24>::new(0.0, 100, 10, 0.1, 5.0).unwrap_or_else(|e| panic!("{e}"));
    let mut ff = VelocityFeedforward::<24>::new([0.0; 24]);
    let ld = ContactWrench { force_n: Vector3::new(0.0, 0.0, 588.0), ..Default::default() };
    let rho = ForceDistribution { rho: [0.5, 0.5], planned_contact: [true, true] };
    let meas = FootWrenches { force_n: [Vector3::new(0.0, 0.0, 290.0); 2], ..Default::default() };
    let (mut th, mut thd) = (JointVector::zeros(), JointVector::zeros());
    let mut w_mod = TaskSpaceSample::default();
    let mut acc = 0.0;
    let mut before = usize::MAX;
    for (k, w) in samples.iter().enumerate() {
        if k == 5 {
            before = allocations();
        }
        let (cog, cog_v) = ik.cog();
        let inp = StabilizationInput {
            inclination: Vector2::new(0.01, -0.01),
            dz_cog: w.pos.cog_m.z - cog.z,
            dz_cog_rate: -cog_v.z,
            ..Default::default()
        };
        let out = stab.step(&ld, &rho, &inp);
        fc.step(1e-3, w, &out.feet, &meas, &rho, &mut w_mod);
        if k == 500 {
            w_mod.pos.cog_m.x = f64::NAN;
        }
        let st = *ik.solve(&w_mod, 1e-3);
        assert_eq!(st.fault, k == 500, "tick {k}: {:?}", st.reason);
        ik.motor(&mut th, &mut thd);
        let v: [f64; 24] = thd.into();
        let mut o = [0.0; 24];
        ff.apply(&v, &mut o);
        let mut e = [0.0; 24];
        for i in 0..24 {
            e[i] = 1e-3 * o[i];
        }
        if learner.observe(&e) {
            ff.k_rl = *learner.gains();
        }
        acc += th[0] + o[3];
    }
    let n = allocations().saturating_sub(before);
    assert_ne!(before, usize::MAX, "the counted part ran");
    assert!(acc.is_finite());
    assert_eq!(n, 0, "allocations in the local-control ticks");
}
