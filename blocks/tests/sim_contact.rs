//! The contact model of `gaitflow_blocks::sim` on a single 1 kg box with four corner contact
//! points: the pitfall of NOTES-crates.md (1 kg body, stiff damped contact, c·dt/m = 4 > 2 for
//! an explicit step) must be stable, and anchored stick–slip Coulomb friction (μ = 0.8) must
//! hold the box on a slope below the friction angle without creeping and let it slide with
//! `a = g (sin θ − μ cos θ)` above it. The slope is emulated by tilting gravity (the real
//! inclined terrain is tested in `sim_terrain.rs`).

use gaitflow_blocks::model::Model;
use gaitflow_blocks::sim::{ServoParams, SimParams, Simulator};
use nalgebra::{DVector, Vector3};

const BOX: &str = r#"<robot name="box">
  <link name="box"><inertial><origin xyz="0 0 0"/><mass value="1"/>
    <inertia ixx="0.0142" ixy="0" ixz="0" iyy="0.0142" iyz="0" izz="0.0267"/></inertial></link>
  <link name="c1"/><link name="c2"/><link name="c3"/><link name="c4"/>
  <joint name="j1" type="fixed"><parent link="box"/><child link="c1"/><origin xyz="0.2 0.2 -0.05"/></joint>
  <joint name="j2" type="fixed"><parent link="box"/><child link="c2"/><origin xyz="0.2 -0.2 -0.05"/></joint>
  <joint name="j3" type="fixed"><parent link="box"/><child link="c3"/><origin xyz="-0.2 0.2 -0.05"/></joint>
  <joint name="j4" type="fixed"><parent link="box"/><child link="c4"/><origin xyz="-0.2 -0.2 -0.05"/></joint>
</robot>"#;

fn box_sim(slope_rad: f64) -> Simulator {
    let model = Model::from_urdf_str(BOX, "box.urdf").unwrap();
    let servo = ServoParams::lola(&model);
    let g = 9.81;
    let params = SimParams { gravity: Vector3::new(g * slope_rad.sin(), 0.0, -g * slope_rad.cos()), ..SimParams::default() };
    Simulator::new(model, params, servo, &["c1", "c2", "c3", "c4"]).unwrap()
}

#[test]
fn a_1_kg_box_on_stiff_damped_contacts_rests_stably() {
    let mut sim = box_sim(0.0);
    let mut q = sim.configuration().clone();
    q.base_position.z += 0.01; // dropped from 1 cm
    sim.set_state(&q, &DVector::zeros(6)).unwrap();
    for _ in 0..1000 {
        sim.step().unwrap();
    }
    let fz = sim.total_contact_force().z;
    let sink = -sim.contacts()[0].position.z;
    println!(
        "1 kg box after 1 s: F_z = {fz:.6} N (m g = 9.81 N), sink {sink:.3e} m (m g / 4 k = {:.3e}), |ν| {:.3e}",
        9.81 / 6e5,
        sim.velocity().norm()
    );
    assert!((fz - 9.81).abs() < 1e-3 * 9.81);
    assert!((sink - 9.81 / 6e5).abs() < 1e-6);
    assert!(sim.velocity().norm() < 1e-6);
}

#[test]
fn friction_holds_below_and_slides_above_the_friction_angle() {
    // tan θ = 0.55 < μ = 0.8: sticks to its anchors, no creep.
    let mut sim = box_sim(0.5);
    for _ in 0..200 {
        sim.step().unwrap();
    }
    let x_settled = sim.configuration().base_position.x;
    for _ in 0..1800 {
        sim.step().unwrap();
    }
    let v_stick = sim.velocity()[3];
    let creep = sim.configuration().base_position.x - x_settled;
    println!(
        "θ = 0.5 rad: speed after 2 s {v_stick:.3e} m/s, displacement from 0.2 s to 2 s {creep:.3e} m (viscous regularisation: {:.3e} m)",
        1.8e-3 * 0.5f64.tan() / 0.8
    );
    assert!(v_stick.abs() < 1e-6);
    assert!(creep.abs() < 1e-6);
    assert!(sim.contacts().iter().all(|c| c.active && !c.sliding));
    // tan θ = 1.03 > μ: slides with a = g (sin θ − μ cos θ).
    let theta: f64 = 0.8;
    let mut sim = box_sim(theta);
    for _ in 0..200 {
        sim.step().unwrap();
    }
    let v0 = sim.velocity()[3];
    for _ in 0..500 {
        sim.step().unwrap();
    }
    let a = (sim.velocity()[3] - v0) / 0.5;
    let expect = 9.81 * (theta.sin() - 0.8 * theta.cos());
    assert!(sim.contacts().iter().all(|c| c.active && c.sliding));
    println!("θ = 0.8 rad: sliding acceleration {a:.4} m/s² vs g (sin θ − μ cos θ) = {expect:.4} m/s²");
    assert!((a - expect).abs() < 2e-3 * expect, "sliding acceleration {a} vs {expect}");
}

#[test]
fn a_box_pushed_just_below_and_above_the_friction_limit() {
    // On flat ground, a horizontal force 0.95 μ m g holds (stick), 1.05 μ m g slides with
    // a = F/m − μ g; after the push is removed the box stops and sticks again.
    for (factor, slides) in [(0.95, false), (1.05, true)] {
        let mut sim = box_sim(0.0);
        for _ in 0..200 {
            sim.step().unwrap();
        }
        let f = factor * 0.8 * 9.81;
        sim.set_external_force("box", &nalgebra::Vector3::new(0.0, 0.0, -0.05), &Vector3::new(f, 0.0, 0.0)).unwrap();
        let x0 = sim.configuration().base_position.x;
        for _ in 0..1000 {
            sim.step().unwrap();
        }
        let dx = sim.configuration().base_position.x - x0;
        let expect = 0.5 * (f - 0.8 * 9.81);
        println!("push {factor} μ m g for 1 s: moved {dx:.4e} m (sliding Coulomb: ½ (F/m − μ g) t² = {expect:.4e} m)");
        if slides {
            assert!((dx - expect).abs() < 0.05 * expect, "{dx} vs {expect}");
        } else {
            assert!(dx.abs() < 1e-5, "moved {dx} m");
        }
        sim.clear_external_forces();
        for _ in 0..500 {
            sim.step().unwrap();
        }
        assert!(sim.velocity().norm() < 1e-5, "still moving {}", sim.velocity().norm());
    }
}
