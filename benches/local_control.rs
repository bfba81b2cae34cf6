//! One 1 kHz local-control tick on the 30-DoF LOLA model (thesis section 3.2.3): inertial
//! stabilisation (3.1) + hybrid position/force control (3.2)–(3.4) + inverse kinematics (3.5)
//! for 24 joints with motor conversion, against the inverse kinematics alone (the baseline,
//! same run and same targets). Target: a full tick ≤ 30 µs.

mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_blocks::local::ik::{IkParams, InverseKinematics, body_angles};
use gaitflow_blocks::local::stabilization::StabilizationInput;
use gaitflow_blocks::local::{
    FootWrenches, ForceControlParams, HybridForceController, InertialStabilizer, JointVector, StabilizationGains,
};
use gaitflow_blocks::model::{BodyId, Kinematics, Model};
use gaitflow_blocks::signals::{ContactWrench, ForceDistribution, TaskSpaceSample};
use nalgebra::{Rotation3, Vector2, Vector3};

fn targets(m: &Model, ik: &InverseKinematics) -> Vec<TaskSpaceSample> {
    let mut kin = Kinematics::new(m);
    kin.update(m, ik.configuration()).expect("fk");
    let mut w0 = TaskSpaceSample { valid: true, ..Default::default() };
    let c = kin.com();
    let rb = *kin.body_rotation(BodyId::BASE);
    for (i, n) in ["r_sole", "l_sole"].iter().enumerate() {
        let pose = kin.frame_pose(m.frame_id(n).expect("sole"));
        w0.pos.foot_rel_cog_m[i] = pose.translation.vector - c;
        let (r, p, y) = Rotation3::from_matrix_unchecked(rb.transpose() * pose.rotation.to_rotation_matrix().into_inner()).euler_angles();
        w0.pos.foot_orient_rad[i] = Vector3::new(r, p, y);
    }
    w0.pos.cog_m = c;
    w0.pos.body_orient_rad = body_angles(&rb);
    // Weight shift: CoG sways ±3 cm sideways and bobs 1 cm, 1 Hz; the feet stay put.
    (0..1000)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let om = std::f64::consts::TAU;
            let d = Vector3::new(0.0, 0.03 * (om * t).sin(), 0.01 * (2.0 * om * t).sin());
            let dv = Vector3::new(0.0, 0.03 * om * (om * t).cos(), 0.02 * om * (2.0 * om * t).cos());
            let mut w = w0;
            w.time_s = t;
            w.pos.cog_m += d;
            w.vel.cog_m += dv;
            for i in 0..2 {
                w.pos.foot_rel_cog_m[i] -= d;
                w.vel.foot_rel_cog_m[i] -= dv;
            }
            w
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let m = Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/graphs/robots/lola.urdf")).expect("lola.urdf");
    let p = IkParams::default();
    let mut ik_alone = InverseKinematics::new(m.clone(), &p).expect("ik");
    let mut ik = InverseKinematics::new(m.clone(), &p).expect("ik");
    let ws = targets(&m, &ik);
    ik_alone.solve(&ws[0], 1e-3);
    ik.solve(&ws[0], 1e-3);
    let stab = InertialStabilizer::new(StabilizationGains::default());
    let mut fc = HybridForceController::new(ForceControlParams::default());
    let ld = ContactWrench { force_n: Vector3::new(0.0, 0.0, 588.6), ..Default::default() };
    let rho = ForceDistribution { rho: [0.5, 0.5], planned_contact: [true, true] };
    let meas = FootWrenches {
        force_n: [Vector3::new(0.0, 0.0, 290.0), Vector3::new(0.0, 0.0, 300.0)],
        torque_nm: [Vector3::new(1.0, -2.0, 0.0); 2],
    };
    let (mut th, mut thd) = (JointVector::zeros(), JointVector::zeros());
    let mut w_mod = TaskSpaceSample::default();

    let mut g = c.benchmark_group("local_control");
    let mut k = 0usize;
    g.bench_function("ik_alone", |b| {
        b.iter_custom(|n| {
            util::timed("ik", n, || {
                k = (k + 1) % ws.len();
                ik_alone.solve(&ws[k], 1e-3);
                ik_alone.motor(&mut th, &mut thd);
            })
        })
    });
    let mut k = 0usize;
    g.bench_function("tick_stab_force_ik", |b| {
        b.iter_custom(|n| {
            util::timed("tick", n, || {
                k = (k + 1) % ws.len();
                let w = &ws[k];
                let (cog, cog_v) = ik.cog();
                let inp = StabilizationInput {
                    inclination: Vector2::new(0.01, -0.005),
                    inclination_rate: Vector2::new(0.02, 0.0),
                    dz_cog: w.pos.cog_m.z - cog.z,
                    dz_cog_rate: w.vel.cog_m.z - cog_v.z,
                    ..Default::default()
                };
                let out = stab.step(&ld, &rho, &inp);
                fc.step(1e-3, w, &out.feet, &meas, &rho, &mut w_mod);
                ik.solve(&w_mod, 1e-3);
                ik.motor(&mut th, &mut thd);
            })
        })
    });
    g.finish();
    std::hint::black_box((&th, &thd, ik.status(), ik_alone.status()));
    let (base, tick) = (util::mean_ns("ik"), util::mean_ns("tick"));
    println!(
        "local control (LOLA, 24 joints, {} IK iterations max): IK alone {:.2} us (baseline), full tick stabilisation + force control + IK {:.2} us ({:.2}x); target <= 30 us: {}",
        p.max_iterations,
        base / 1e3,
        tick / 1e3,
        tick / base,
        if tick <= 30e3 { "met" } else { "MISSED" }
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
