//! Terrain of `gaitflow_blocks::sim` (`terrain.rs`): LOLA standing on a board, a box on a
//! real incline (contact normal and friction in the inclined tangent plane), the rough height
//! field (deterministic, bounded), the board's wall, and the serde form of the types.

use gaitflow_blocks::model::Model;
use gaitflow_blocks::sim::{Board, ContactKind, HeightField, Incline, ServoParams, SimParams, Simulator, Terrain, TerrainFeature};
use nalgebra::{DVector, UnitQuaternion, Vector3};

fn lola() -> Model {
    Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf")).unwrap()
}

const BOX: &str = r#"<robot name="box">
  <link name="box"><inertial><origin xyz="0 0 0"/><mass value="1"/>
    <inertia ixx="0.0142" ixy="0" ixz="0" iyy="0.0142" iyz="0" izz="0.0267"/></inertial></link>
  <link name="c1"/><link name="c2"/><link name="c3"/><link name="c4"/>
  <joint name="j1" type="fixed"><parent link="box"/><child link="c1"/><origin xyz="0.2 0.2 -0.05"/></joint>
  <joint name="j2" type="fixed"><parent link="box"/><child link="c2"/><origin xyz="0.2 -0.2 -0.05"/></joint>
  <joint name="j3" type="fixed"><parent link="box"/><child link="c3"/><origin xyz="-0.2 0.2 -0.05"/></joint>
  <joint name="j4" type="fixed"><parent link="box"/><child link="c4"/><origin xyz="-0.2 -0.2 -0.05"/></joint>
</robot>"#;

#[test]
fn lola_stands_on_a_board_with_its_soles_at_the_board_height() {
    let height = 0.08;
    let mut sim = Simulator::lola(lola()).unwrap();
    let board = Board { x_min: -0.3, x_max: 0.4, y_min: -0.4, y_max: 0.4, height_m: height };
    sim.set_terrain(Terrain::flat().with(TerrainFeature::Board(board))).unwrap();
    sim.place_on_floor().unwrap();
    for _ in 0..1000 {
        sim.step().unwrap();
    }
    let soles: Vec<_> = sim.contacts().iter().filter(|c| c.kind == ContactKind::Sole).collect();
    let (lo, hi) = soles.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| (a.min(c.position.z), b.max(c.position.z)));
    let mg = sim.model().total_mass() * 9.81;
    let fz = sim.total_contact_force().z;
    println!(
        "on a {height} m board after 1 s: sole heights {lo:.5} .. {hi:.5} m, F_z / m g = {:.5}, base z {:.4} m",
        fz / mg,
        sim.configuration().base_position.z
    );
    assert!(soles.iter().all(|c| c.active));
    assert!(lo > height - 3e-3 && hi < height + 1e-4, "soles at {lo} .. {hi}");
    assert!((fz - mg).abs() < 0.01 * mg);
}

fn box_on_incline(angle: f64) -> Simulator {
    let model = Model::from_urdf_str(BOX, "box.urdf").unwrap();
    let servo = ServoParams::lola(&model);
    let mut sim = Simulator::new(model, SimParams::default(), servo, &["c1", "c2", "c3", "c4"]).unwrap();
    let incline = Incline { angle_rad: angle, direction: [1.0, 0.0], start: [-1.0, 0.0] };
    sim.set_terrain(Terrain::flat().with(TerrainFeature::Incline(incline))).unwrap();
    let mut q = sim.configuration().clone();
    q.base_orientation = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -angle);
    sim.set_state(&q, &DVector::zeros(6)).unwrap();
    sim.place_on_floor().unwrap();
    sim
}

#[test]
fn a_box_on_an_incline_sticks_below_and_slides_above_the_friction_angle() {
    // 0.5 rad: tan θ = 0.55 < μ = 0.8, sticks without creep.
    let mut sim = box_on_incline(0.5);
    for _ in 0..300 {
        sim.step().unwrap();
    }
    let p0 = sim.configuration().base_position;
    for _ in 0..1700 {
        sim.step().unwrap();
    }
    let creep = (sim.configuration().base_position - p0).norm();
    let n = sim.contacts()[0].normal;
    let f = sim.total_contact_force();
    println!("box on a 0.5 rad incline: displacement 0.3 .. 2 s {creep:.3e} m, normal {n:?}, contact force {f:?} N (m g = 9.81 N)");
    assert!(creep < 1e-6, "creep {creep} m");
    assert!(sim.contacts().iter().all(|c| c.active && !c.sliding));
    assert!((f - Vector3::new(0.0, 0.0, 9.81)).norm() < 1e-3);
    // 0.8 rad: tan θ = 1.03 > μ, slides down the incline (−x, −z) with a = g (sin θ − μ cos θ).
    let theta: f64 = 0.8;
    let mut sim = box_on_incline(theta);
    for _ in 0..200 {
        sim.step().unwrap();
    }
    let v0 = sim.velocity().fixed_rows::<3>(3).into_owned();
    for _ in 0..300 {
        sim.step().unwrap();
    }
    let v1 = sim.velocity().fixed_rows::<3>(3).into_owned();
    let a = (v1 - v0).norm() / 0.3;
    let expect = 9.81 * (theta.sin() - 0.8 * theta.cos());
    println!("box on a 0.8 rad incline: sliding acceleration {a:.4} m/s² vs g (sin θ − μ cos θ) = {expect:.4} m/s²");
    assert!((a - expect).abs() < 5e-3 * expect, "{a} vs {expect}");
    assert!(sim.configuration().base_position.x < -0.05);
}

#[test]
fn rough_height_field_is_deterministic_and_bounded() {
    let amp = 0.015;
    let a = HeightField::rough(7, [-1.0, 1.0, -0.5, 0.5], 0.1, amp).unwrap();
    let b = HeightField::rough(7, [-1.0, 1.0, -0.5, 0.5], 0.1, amp).unwrap();
    let c = HeightField::rough(8, [-1.0, 1.0, -0.5, 0.5], 0.1, amp).unwrap();
    assert_eq!(a, b);
    assert_ne!(a.heights, c.heights);
    assert_eq!((a.nx, a.ny), (21, 11));
    let terrain = Terrain::flat().with(TerrainFeature::HeightField(a.clone()));
    terrain.check().unwrap();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..=400 {
        for j in 0..=100 {
            let (x, y) = (-1.0 + 2.0 * i as f64 / 400.0, -0.5 + j as f64 / 100.0);
            let (h, n) = terrain.surface(x, y);
            lo = lo.min(h);
            hi = hi.max(h);
            assert!((n.norm() - 1.0).abs() < 1e-12 && n.z > 0.0);
            let (d, n2) = terrain.penetration(&Vector3::new(x, y, h - 1e-3));
            assert!(d > 0.0 && (n2 - n).norm() < 1e-12);
        }
    }
    // Outside the field: the floor.
    assert_eq!(terrain.surface(2.0, 0.0).0, 0.0);
    println!("rough field seed 7, amplitude {amp} m: heights {lo:.5} .. {hi:.5} m, node heights equal for equal seeds");
    assert!(lo >= -amp && hi <= amp);
    assert!(hi - lo > amp, "not rough: {lo} .. {hi}");
    // Bilinear interpolation reproduces the nodes; the normal follows the gradient.
    let (h, _) = a.sample(-1.0 + 0.3, -0.5 + 0.2).unwrap();
    assert!((h - a.heights[2 * 21 + 3]).abs() < 1e-12);
    let flat = HeightField { origin: [0.0, 0.0], cell_m: 1.0, nx: 2, ny: 2, heights: vec![0.0, 0.1, 0.0, 0.1] };
    let (h, n) = flat.sample(0.5, 0.5).unwrap();
    assert!((h - 0.05).abs() < 1e-12);
    assert!((n - Vector3::new(-0.1, 0.0, 1.0).normalize()).norm() < 1e-12);
}

#[test]
fn a_lola_robot_stands_on_rough_ground() {
    let mut sim = Simulator::lola(lola()).unwrap();
    let field = HeightField::rough(3, [-0.5, 0.5, -0.5, 0.5], 0.05, 0.005).unwrap();
    sim.set_terrain(Terrain::flat().with(TerrainFeature::HeightField(field))).unwrap();
    sim.place_on_floor().unwrap();
    for _ in 0..1000 {
        sim.step().unwrap();
    }
    let mg = sim.model().total_mass() * 9.81;
    let f = sim.total_contact_force();
    let active = sim.contacts().iter().filter(|c| c.active).count();
    println!(
        "LOLA on rough ground (±5 mm): after 1 s F = {f:?} N, {active} points in contact, |ν| {:.3e}, base z {:.4} m",
        sim.velocity().norm(),
        sim.configuration().base_position.z
    );
    // Rigid soles on ±5 mm bumps rest on a few points each and may still rock a little; the
    // robot must stay up and carry its weight.
    assert!((f.z - mg).abs() < 0.02 * mg);
    assert!(sim.configuration().base_position.z > 1.05);
    assert!(sim.velocity().norm() < 0.5);
}

#[test]
fn the_board_pushes_through_its_nearest_face() {
    let board = Board { x_min: 0.0, x_max: 1.0, y_min: -1.0, y_max: 1.0, height_m: 0.1 };
    let t = Terrain::flat().with(TerrainFeature::Board(board));
    // A loaded sole point 2 mm below the top, far from the edges: pushed up.
    let (d, n) = t.penetration(&Vector3::new(0.5, 0.0, 0.098));
    assert!((d - 0.002).abs() < 1e-12 && n == Vector3::z());
    // A toe 3 mm into the front wall, 5 cm below the top: pushed back horizontally.
    let (d, n) = t.penetration(&Vector3::new(0.003, 0.0, 0.05));
    assert!((d - 0.003).abs() < 1e-12 && n == -Vector3::x());
    // In front of the board: only the floor.
    let (d, n) = t.penetration(&Vector3::new(-0.01, 0.0, 0.05));
    assert!((d + 0.05).abs() < 1e-12 && n == Vector3::z());
    // Above the top: clearance.
    assert!((t.penetration(&Vector3::new(0.5, 0.0, 0.15)).0 + 0.05).abs() < 1e-12);
    assert_eq!(t.surface(0.5, 0.0).0, 0.1);
    assert_eq!(t.surface(-0.5, 0.0).0, 0.0);
}

#[test]
fn terrain_serde_round_trip_and_unknown_fields() {
    let t = Terrain::flat()
        .with(TerrainFeature::Board(Board { x_min: 0.5, x_max: 1.0, y_min: -1.0, y_max: 1.0, height_m: 0.05 }))
        .with(TerrainFeature::Incline(Incline { angle_rad: 0.1, direction: [0.0, 1.0], start: [0.0, 2.0] }))
        .with(TerrainFeature::HeightField(HeightField::rough(1, [-3.0, -2.0, -1.0, 1.0], 0.25, 0.01).unwrap()));
    let json = serde_json::to_string(&t).unwrap();
    let back: Terrain = serde_json::from_str(&json).unwrap();
    assert_eq!(back, t);
    let bad = r#"{"features":[{"Board":{"x_min":0,"x_max":1,"y_min":0,"y_max":1,"height_m":0.1,"heigth":2}}]}"#;
    let err = serde_json::from_str::<Terrain>(bad).unwrap_err().to_string();
    assert!(err.contains("heigth"), "{err}");
    let mut sim = Simulator::lola(lola()).unwrap();
    let wrong = Terrain::flat().with(TerrainFeature::Board(Board { x_min: 1.0, x_max: 0.0, y_min: 0.0, y_max: 1.0, height_m: 0.1 }));
    assert!(sim.set_terrain(wrong).is_err());
}
