//! The LOLA robot model `graphs/robots/lola.urdf` against the thesis (R. Wittmann, 2017,
//! section 3.2.1 and Table 3.1), through the public API of `gaitflow_blocks::model`.

use gaitflow_blocks::model::{BodyId, Configuration, Dynamics, Kinematics, Model};
use nalgebra::{DMatrix, DVector, Matrix3xX, Matrix6xX, Vector3};

fn lola() -> Model {
    Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf")).unwrap()
}

/// Table 3.1: drive → (top speed rad/s, peak load N m, drive mass kg).
fn table_3_1(drive: &str) -> (f64, f64, f64) {
    match drive {
        "A" => (12.06, 243.0, 3.010),
        "B" => (8.16, 284.0, 1.438),
        "C" => (8.16, 284.0, 1.522),
        "D" => (8.16, 147.0, 0.933),
        "E" => (8.16, 147.0, 1.082),
        "F" => (9.17, 110.0, 0.973),
        "G" => (10.68, 48.0, 0.531),
        "Knee" => (10.68, 378.0, 1.931),
        "Ankle" => (10.68, 230.0, 0.516),
        "Pan" => (8.90, 7.50, 0.237),
        "Tilt" => (10.47, 1.40, 0.066),
        other => panic!("no drive {other} in Table 3.1"),
    }
}

/// Joint → drive type (Table 3.1 caption: A hip flexion, B hip adduction, C hip rotation,
/// D pelvis adduction/rotation, E shoulder flexion, F shoulder adduction/elbow flexion,
/// G toe flexion; knee, ankle, pan, tilt).
const JOINT_DRIVES: [(&str, &str); 24] = [
    ("pelvis_rot", "D"),
    ("pelvis_add", "D"),
    ("l_hip_rot", "C"),
    ("l_hip_add", "B"),
    ("l_hip_flex", "A"),
    ("l_knee", "Knee"),
    ("l_ankle_flex", "Ankle"),
    ("l_ankle_add", "Ankle"),
    ("l_toe", "G"),
    ("r_hip_rot", "C"),
    ("r_hip_add", "B"),
    ("r_hip_flex", "A"),
    ("r_knee", "Knee"),
    ("r_ankle_flex", "Ankle"),
    ("r_ankle_add", "Ankle"),
    ("r_toe", "G"),
    ("l_shoulder_flex", "E"),
    ("l_shoulder_add", "F"),
    ("l_elbow", "F"),
    ("r_shoulder_flex", "E"),
    ("r_shoulder_add", "F"),
    ("r_elbow", "F"),
    ("head_pan", "Pan"),
    ("head_tilt", "Tilt"),
];

#[test]
fn lola_has_the_24_joints_of_figure_3_1_and_q_in_r30() {
    let m = lola();
    assert_eq!(m.name(), "lola");
    assert_eq!(m.n_joints(), 24);
    assert_eq!(m.nv(), 30); // thesis section 3.2.3: q ∈ R^30
    let mut names: Vec<&str> = m.joints().iter().map(|j| j.name.as_str()).collect();
    names.sort_unstable();
    let mut expect: Vec<&str> = JOINT_DRIVES.iter().map(|(j, _)| *j).collect();
    expect.sort_unstable();
    assert_eq!(names, expect);
    assert_eq!(m.body(BodyId::BASE).name, "upper_body");
    // The pelvis joints connect the legs with the upper body (section 3.2.1).
    let pelvis_add = m.joint(m.joint_id("pelvis_add").unwrap());
    for leg in ["l_hip_rot", "r_hip_rot"] {
        let hip = m.joint(m.joint_id(leg).unwrap());
        assert!(m.joint_moves_body(m.joint_id("pelvis_rot").unwrap(), hip.body));
        assert_eq!(hip.parent_body, pelvis_add.body);
    }
}

#[test]
fn every_joint_has_the_top_speed_and_peak_load_of_table_3_1() {
    let m = lola();
    for (name, drive) in JOINT_DRIVES {
        let j = m.joint(m.joint_id(name).unwrap());
        let (speed, peak, _) = table_3_1(drive);
        assert_eq!(j.limits.velocity, speed, "{name}: velocity (drive {drive})");
        assert_eq!(j.limits.effort, peak, "{name}: effort (drive {drive})");
        assert!(j.limits.lower < 0.0 && j.limits.upper > 0.0, "{name}: 0 inside the range");
        assert!(j.limits.upper - j.limits.lower >= 0.6, "{name}: a usable range");
        assert!(j.limits.upper - j.limits.lower <= 2.0 * std::f64::consts::PI);
    }
}

#[test]
fn link_masses_contain_their_drive_masses() {
    // Each link comment in lola.urdf lists the drives it carries; the link masses must be at
    // least the sum of those Table 3.1 drive masses.
    let m = lola();
    let carried: [(&str, &[&str]); 12] = [
        ("upper_body", &["D", "E", "E", "Pan"]),
        ("pelvis_rot_link", &["D"]),
        ("pelvis", &["C", "C"]),
        ("l_hip_rot_link", &["B"]),
        ("l_hip_add_link", &["A"]),
        ("l_thigh", &["Knee", "Ankle", "Ankle"]),
        ("l_foot", &["G"]),
        ("r_thigh", &["Knee", "Ankle", "Ankle"]),
        ("l_shoulder_link", &["F"]),
        ("l_upper_arm", &["F"]),
        ("r_upper_arm", &["F"]),
        ("head_pan_link", &["Tilt"]),
    ];
    for (link, drives) in carried {
        let f = m.frame(m.frame_id(link).unwrap());
        let drive_mass: f64 = drives.iter().map(|d| table_3_1(d).2).sum();
        assert!(f.link_mass > drive_mass, "{link}: {} <= {drive_mass}", f.link_mass);
    }
}

#[test]
fn total_mass_and_height_match_section_3_2_1() {
    // "The robot weights approximately 60 kg and is 1.8 m tall."
    let m = lola();
    assert!((55.0..=65.0).contains(&m.total_mass()), "{}", m.total_mass());
    let kin = Kinematics::new(&m);
    let zs: Vec<f64> = kin.frame_poses().iter().map(|p| p.translation.vector.z).collect();
    let top = zs.iter().copied().fold(f64::MIN, f64::max);
    let bottom = zs.iter().copied().fold(f64::MAX, f64::min);
    let height = top - bottom;
    assert!((1.7..=1.9).contains(&height), "height {height}");
    // The lowest frames are the sole corners, the highest is the top of the head.
    let sole = kin.frame_position(m.frame_id("l_sole").unwrap()).z;
    assert!((sole - bottom).abs() < 1e-12);
    assert!((kin.frame_position(m.frame_id("head_top").unwrap()).z - top).abs() < 1e-12);
    // The CoG of the straight pose is roughly at hip height, centred over the feet.
    let c = kin.com() - Vector3::z() * sole;
    assert!((0.85..=1.15).contains(&c.z), "CoG height {}", c.z);
    assert!(c.x.abs() < 0.03 && c.y.abs() < 1e-9, "CoG {c:?}");
}

#[test]
fn segments_soles_and_contact_frames() {
    let m = lola();
    let kin = Kinematics::new(&m);
    let pos = |n: &str| kin.frame_position(m.frame_id(n).unwrap());
    for s in ["l", "r"] {
        let hip = pos(&format!("{s}_thigh"));
        let knee = pos(&format!("{s}_shank"));
        let ankle = pos(&format!("{s}_foot"));
        let thigh = (hip - knee).norm();
        let shank = (knee - ankle).norm();
        assert!((0.4..=0.45).contains(&thigh), "thigh {thigh}");
        assert!((0.4..=0.45).contains(&shank), "shank {shank}");
        // Four sole corners, heel corners on the foot, toe corners on the toe segment.
        let foot_body = m.frame(m.frame_id(&format!("{s}_foot")).unwrap()).body;
        let toe_body = m.frame(m.frame_id(&format!("{s}_toe")).unwrap()).body;
        assert_ne!(foot_body, toe_body);
        for (corner, body) in [
            ("heel_out", foot_body),
            ("heel_in", foot_body),
            ("ball_out", foot_body),
            ("ball_in", foot_body),
            ("toe_out", toe_body),
            ("toe_in", toe_body),
        ] {
            let f = m.frame_id(&format!("{s}_sole_{corner}")).unwrap();
            assert_eq!(m.frame(f).body, body, "{s}_sole_{corner}");
            assert!((kin.frame_position(f).z - pos(&format!("{s}_sole")).z).abs() < 1e-12);
        }
        let c = |n: &str| pos(&format!("{s}_sole_{n}"));
        let length = c("toe_out").x - c("heel_out").x;
        let width = (c("heel_out").y - c("heel_in").y).abs();
        assert!((0.22..=0.26).contains(&length), "sole length {length}");
        assert!((0.10..=0.12).contains(&width), "sole width {width}");
        // "out" is lateral.
        let sign = if s == "l" { 1.0 } else { -1.0 };
        assert!(sign * (c("heel_out").y - c("heel_in").y) > 0.0);
        // FTS between ankle and sole, on the foot.
        let fts = m.frame_id(&format!("{s}_fts")).unwrap();
        assert_eq!(m.frame(fts).body, foot_body);
        let z = kin.frame_position(fts).z;
        assert!(z < ankle.z && z > pos(&format!("{s}_sole")).z);
    }
    let imu = m.frame_id("imu").unwrap();
    assert_eq!(m.frame(imu).body, BodyId::BASE);
    assert_eq!(m.frame(imu).link_mass, 0.0);
}

#[test]
fn standing_weight_is_carried_by_the_soles() {
    // Standing straight (all joints at zero, base upright): the gravity wrench on the base is
    // the total weight, and its moment about the base origin vanishes in x (the CoG lies in
    // the sagittal plane).
    let m = lola();
    let mut dynamics = Dynamics::new(&m);
    let q = Configuration::zero(&m);
    let mut g = DVector::zeros(m.nv());
    dynamics.gravity_forces(&m, &q, &mut g).unwrap();
    let weight = m.total_mass() * 9.81;
    assert!((g[5] - weight).abs() < 1e-9 * weight);
    assert!(g[3].abs() < 1e-9 && g[4].abs() < 1e-9 && g[0].abs() < 1e-9);
    // The legs hang straight below the hips: no hip adduction torque.
    let l = m.joint_id("l_hip_add").unwrap();
    let r = m.joint_id("r_hip_add").unwrap();
    assert!(g[l.v_index()].abs() < 1e-9 && g[r.v_index()].abs() < 1e-9);
    // Left/right mirror symmetry: spreading both legs by 0.2 rad needs opposite torques of
    // the size of the leg weight (~14 kg) times its CoG lever (~0.45 m · sin 0.2).
    let mut q = Configuration::zero(&m);
    q.joints[l.index()] = 0.2;
    q.joints[r.index()] = -0.2;
    dynamics.gravity_forces(&m, &q, &mut g).unwrap();
    let (tl, tr) = (g[l.v_index()], g[r.v_index()]);
    assert!((tl + tr).abs() < 1e-9, "{tl} vs {tr}");
    assert!((5.0..=25.0).contains(&tl.abs()), "{tl}");
}

#[test]
fn task_space_of_section_3_2_3_has_full_rank_at_a_bent_pose() {
    // w ∈ R^22: feet positions and orientations (12), CoG (3), upper-body orientation (3),
    // toes (2), pan and tilt (2). At a pose with bent knees its Jacobian has rank 22, so the
    // robot is eight times redundant (q ∈ R^30).
    let m = lola();
    let mut q = Configuration::zero(&m);
    for (name, val) in
        [("l_hip_flex", -0.3), ("r_hip_flex", -0.3), ("l_knee", 0.6), ("r_knee", 0.6), ("l_ankle_flex", -0.3), ("r_ankle_flex", -0.3)]
    {
        q.joints[m.joint_id(name).unwrap().index()] = val;
    }
    let mut kin = Kinematics::new(&m);
    kin.update(&m, &q).unwrap();
    let nv = m.nv();
    let mut jw = DMatrix::zeros(22, nv);
    let mut jf = Matrix6xX::zeros(nv);
    for (i, foot) in ["l_foot", "r_foot"].iter().enumerate() {
        kin.frame_jacobian(&m, m.frame_id(foot).unwrap(), &mut jf).unwrap();
        jw.view_mut((6 * i, 0), (6, nv)).copy_from(&jf);
    }
    let mut jg = Matrix3xX::zeros(nv);
    kin.com_jacobian(&m, &mut jg).unwrap();
    jw.view_mut((12, 0), (3, nv)).copy_from(&jg);
    kin.frame_jacobian(&m, m.frame_id("upper_body").unwrap(), &mut jf).unwrap();
    jw.view_mut((15, 0), (3, nv)).copy_from(&jf.rows(0, 3));
    for (row, j) in ["l_toe", "r_toe", "head_pan", "head_tilt"].iter().enumerate() {
        jw[(18 + row, m.joint_id(j).unwrap().v_index())] = 1.0;
    }
    let sv = jw.svd(false, false).singular_values;
    assert!(sv.min() > 1e-3, "singular values {sv}");
}
