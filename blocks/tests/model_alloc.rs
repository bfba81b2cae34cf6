//! The model's hot paths (forward kinematics, Jacobians, RNEA, CRBA) do not allocate: they run
//! at 1 kHz in the local control (thesis section 3.2.3). Counted with a per-thread counting
//! global allocator. Their timing lives in `benches/dynamics.rs`.

use gaitflow_blocks::model::{Configuration, Dynamics, Kinematics, Model};
use nalgebra::{DMatrix, DVector, Matrix3xX, Matrix6xX, UnitQuaternion, Vector3};
mod common;
use common::allocations;

#[global_allocator]
static A: common::Counting = common::Counting;

fn lola() -> Model {
    Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf")).unwrap()
}

struct State {
    q: Configuration,
    v: DVector<f64>,
    a: DVector<f64>,
}

fn state(m: &Model) -> State {
    let mut q = Configuration::zero(m);
    q.base_position = Vector3::new(0.1, -0.2, 1.1);
    q.base_orientation = UnitQuaternion::from_euler_angles(0.1, -0.05, 0.3);
    let nv = m.nv();
    for k in 0..m.n_joints() {
        q.joints[k] = 0.1 * ((k as f64) * 0.7).sin();
    }
    State { q, v: DVector::from_fn(nv, |i, _| ((i as f64) * 1.3).cos()), a: DVector::from_fn(nv, |i, _| ((i as f64) * 0.4).sin() * 3.0) }
}

#[test]
fn hot_paths_do_not_allocate() {
    let m = lola();
    let s = state(&m);
    let nv = m.nv();
    let mut kin = Kinematics::new(&m);
    let mut dynamics = Dynamics::new(&m);
    let (mut tau, mut h) = (DVector::zeros(nv), DVector::zeros(nv));
    let mut mm = DMatrix::zeros(nv, nv);
    let mut jf = Matrix6xX::zeros(nv);
    let mut jg = Matrix3xX::zeros(nv);
    let sole = m.frame_id("l_sole_toe_out").unwrap();
    let before = allocations();
    for _ in 0..10 {
        kin.update(&m, &s.q).unwrap();
        kin.frame_jacobian(&m, sole, &mut jf).unwrap();
        kin.com_jacobian(&m, &mut jg).unwrap();
        dynamics.rnea(&m, &s.q, &s.v, &s.a, &mut tau).unwrap();
        dynamics.bias_forces(&m, &s.q, &s.v, &mut h).unwrap();
        dynamics.mass_matrix(&m, &s.q, &mut mm).unwrap();
        dynamics.kinetic_energy(&m, &s.q, &s.v).unwrap();
    }
    assert_eq!(allocations() - before, 0, "allocations on the hot path");
    // The counter does count: a Vec allocates.
    let v: Vec<u8> = Vec::with_capacity(16);
    assert!(allocations() > before, "{}", v.capacity());
}
