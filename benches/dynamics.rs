//! The robot model's hot paths on the 30-DoF LOLA model: forward kinematics of all frames
//! (the baseline), a frame Jacobian, recursive Newton–Euler inverse dynamics and the
//! composite-rigid-body mass matrix. Prints each relative to forward kinematics.

mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_blocks::model::{Configuration, Dynamics, Kinematics, Model};
use nalgebra::{DMatrix, DVector, Matrix6xX, UnitQuaternion, Vector3};

fn bench(c: &mut Criterion) {
    let m = Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/graphs/robots/lola.urdf")).expect("lola.urdf");
    let nv = m.nv();
    let mut q = Configuration::zero(&m);
    q.base_position = Vector3::new(0.1, -0.2, 1.1);
    q.base_orientation = UnitQuaternion::from_euler_angles(0.1, -0.05, 0.3);
    for k in 0..m.n_joints() {
        q.joints[k] = 0.1 * ((k as f64) * 0.7).sin();
    }
    let v = DVector::from_fn(nv, |i, _| ((i as f64) * 1.3).cos());
    let a = DVector::from_fn(nv, |i, _| ((i as f64) * 0.4).sin() * 3.0);
    let mut kin = Kinematics::new(&m);
    let mut dynamics = Dynamics::new(&m);
    let mut tau = DVector::zeros(nv);
    let mut mm = DMatrix::zeros(nv, nv);
    let mut jf = Matrix6xX::zeros(nv);
    let sole = m.frame_id("l_sole").expect("l_sole");
    kin.update(&m, &q).expect("fk");

    let mut g = c.benchmark_group("dynamics");
    g.bench_function("forward_kinematics_all_frames", |b| b.iter_custom(|n| util::timed("fk", n, || kin.update(&m, &q).expect("fk"))));
    g.bench_function("frame_jacobian", |b| {
        b.iter_custom(|n| util::timed("jac", n, || kin.frame_jacobian(&m, sole, &mut jf).expect("jac")))
    });
    g.bench_function("rnea", |b| b.iter_custom(|n| util::timed("rnea", n, || dynamics.rnea(&m, &q, &v, &a, &mut tau).expect("rnea"))));
    g.bench_function("crba_mass_matrix", |b| {
        b.iter_custom(|n| util::timed("crba", n, || dynamics.mass_matrix(&m, &q, &mut mm).expect("crba")))
    });
    g.finish();
    std::hint::black_box((&tau, &mm, &jf));
    let fk = util::mean_ns("fk");
    println!(
        "dynamics (LOLA, {nv} DoF): forward kinematics {:.2} us (baseline), frame Jacobian {:.2} us ({:.2}x), RNEA {:.2} us ({:.2}x), CRBA {:.2} us ({:.2}x)",
        fk / 1e3,
        util::mean_ns("jac") / 1e3,
        util::mean_ns("jac") / fk,
        util::mean_ns("rnea") / 1e3,
        util::mean_ns("rnea") / fk,
        util::mean_ns("crba") / 1e3,
        util::mean_ns("crba") / fk
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
