//! `Simulator::step` does not allocate after construction (it runs at 1 kHz in lockstep with
//! the control graph). Counted with the per-thread counting global allocator of `common`.

use gaitflow_blocks::model::Model;
use gaitflow_blocks::sim::Simulator;
use nalgebra::DVector;
mod common;
use common::allocations;

#[global_allocator]
static A: common::Counting = common::Counting;

#[test]
fn step_does_not_allocate() {
    let model = Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf")).unwrap();
    let mut sim = Simulator::lola(model).unwrap();
    let n = sim.model().n_joints();
    // Targets that saturate some joints and make contacts slide and release (all code paths).
    let qd = DVector::from_fn(n, |k, _| 0.3 * ((k as f64) + 1.0).sin());
    let (zero_a, zero_b) = (DVector::zeros(n), DVector::zeros(n));
    sim.set_servo_targets(&qd, &zero_a, &zero_b).unwrap();
    sim.step().unwrap();
    let before = allocations();
    for _ in 0..200 {
        sim.step().unwrap();
        sim.set_servo_targets(&qd, &zero_a, &zero_b).unwrap();
    }
    let e = sim.mechanical_energy().unwrap();
    let m = sim.world_momentum().unwrap();
    assert_eq!(allocations() - before, 0, "allocations in Simulator::step");
    assert!(e.is_finite() && m.0.norm().is_finite());
}
