//! The `FrameTransforms` block: its message is Foxglove's `foxglove.FrameTransforms` JSON field
//! for field (and matches the hand-written schema), composing its transforms from the world
//! frame to a link reproduces the model's forward kinematics, a step after the first allocates
//! nothing, and a graph records it as a channel with schema name `foxglove.FrameTransforms`.

use gaitflow_blocks::local::JointVector;
use gaitflow_blocks::model::{Configuration, Kinematics, Model};
use gaitflow_blocks::viz::foxglove::{FrameTransforms, Time};
use gaitflow_blocks::viz::{FrameTransformsBlock, TransformTree};
use gaitflow_framework::golden::Recording;
use gaitflow_framework::prelude::*;
use gaitflow_framework::testing::{Harness, HarnessOptions};
use gaitflow_framework::{Registry, RunOptions, build, load_str};
use nalgebra::{Isometry3, UnitQuaternion, Vector3, Vector4};
use serde_json::Value as Json;
use std::path::PathBuf;
mod common;
use common::allocations;

#[global_allocator]
static A: common::Counting = common::Counting;

fn graphs_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../graphs")
}

fn model() -> Model {
    Model::from_urdf_file(graphs_dir().join("robots/lola.urdf")).unwrap_or_else(|e| panic!("{e}"))
}

fn harness(params: &str, rate_hz: u32) -> Harness {
    let o = HarnessOptions { base_rate_hz: rate_hz, period_ticks: Some(1), dir: graphs_dir(), seed: 0 };
    Harness::with::<FrameTransformsBlock>(params, o).unwrap_or_else(|e| panic!("{e}"))
}

/// A small deterministic generator (no RNG crate in this package's dependencies).
struct Lcg(u64);
impl Lcg {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// A random configuration within the joint limits with a random base pose.
fn random_configuration(m: &Model, seed: u64) -> (Vector3<f64>, Vector4<f64>, JointVector) {
    let mut r = Lcg(seed);
    let p = Vector3::new(r.uniform(-1.0, 1.0), r.uniform(-1.0, 1.0), r.uniform(0.5, 1.5));
    let rot = UnitQuaternion::from_euler_angles(r.uniform(-0.5, 0.5), r.uniform(-0.5, 0.5), r.uniform(-3.0, 3.0));
    let mut q = JointVector::zeros();
    for (k, j) in m.joints().iter().enumerate() {
        q[k] = r.uniform(j.limits.lower, j.limits.upper);
    }
    // Scale the quaternion: the block must normalise it.
    let c = rot.coords * 1.7;
    (p, Vector4::new(c.x, c.y, c.z, c.w), q)
}

/// Composes the message's transforms from `world` down to `link`.
fn compose(msg: &FrameTransforms, world: &str, link: &str) -> Isometry3<f64> {
    let mut pose = Isometry3::identity();
    let mut child = link.to_string();
    for _ in 0..=msg.transforms.len() {
        if child == world {
            return pose;
        }
        let t = msg.find(&child).unwrap_or_else(|| panic!("no transform with child {child:?}"));
        pose = t.isometry() * pose;
        child.clone_from(&t.parent_frame_id);
    }
    panic!("transforms from {link:?} never reach {world:?}");
}

fn sorted(o: &Json) -> Vec<&str> {
    let mut k: Vec<&str> = o.as_object().expect("object").keys().map(String::as_str).collect();
    k.sort_unstable();
    k
}

fn assert_pose_eq(a: &Isometry3<f64>, b: &Isometry3<f64>, what: &str) {
    let dp = (a.translation.vector - b.translation.vector).norm();
    let dr = (a.rotation.inverse() * b.rotation).angle();
    assert!(dp < 1e-12 && dr < 1e-12, "{what}: position differs by {dp:e} m, rotation by {dr:e} rad");
}

/// Checks `v` against the subset of JSON Schema the hand-written schema uses (type,
/// properties, required, items, minimum, maximum), and that objects have exactly the schema's
/// property names.
fn check(schema: &Json, v: &Json, path: &str) {
    match schema["type"].as_str() {
        Some("object") => {
            let o = v.as_object().unwrap_or_else(|| panic!("{path}: expected an object, found {v}"));
            let props = schema["properties"].as_object().unwrap_or_else(|| panic!("{path}: schema without properties"));
            let mut found: Vec<&String> = o.keys().collect();
            let mut want: Vec<&String> = props.keys().collect();
            found.sort();
            want.sort();
            assert_eq!(found, want, "{path}: field names");
            for r in schema["required"].as_array().into_iter().flatten() {
                assert!(o.contains_key(r.as_str().unwrap_or("")), "{path}: missing required {r}");
            }
            for (k, s) in props {
                check(s, &o[k], &format!("{path}.{k}"));
            }
        }
        Some("array") => {
            let a = v.as_array().unwrap_or_else(|| panic!("{path}: expected an array, found {v}"));
            for (i, x) in a.iter().enumerate() {
                check(&schema["items"], x, &format!("{path}[{i}]"));
            }
        }
        Some("integer") => {
            let n = v.as_u64().unwrap_or_else(|| panic!("{path}: expected a non-negative integer, found {v}"));
            if let Some(max) = schema["maximum"].as_u64() {
                assert!(n <= max, "{path}: {n} > {max}");
            }
        }
        Some("number") => assert!(v.as_f64().is_some(), "{path}: expected a number, found {v}"),
        Some("string") => assert!(v.is_string(), "{path}: expected a string, found {v}"),
        other => panic!("{path}: unexpected schema type {other:?}"),
    }
}

#[test]
fn zero_configuration_message_is_foxglove_json() {
    let m = model();
    let mut h = harness("()", 1000);
    let (p, o, q) =
        (h.input::<Vector3<f64>>("base_position_m"), h.input::<Vector4<f64>>("base_orientation_xyzw"), h.input::<JointVector>("q"));
    let out = h.output::<FrameTransforms>("transforms");
    let fault = h.output::<bool>("fault");
    h.set(&p, Vector3::zeros());
    h.set(&o, Vector4::new(0.0, 0.0, 0.0, 1.0));
    h.set(&q, JointVector::zeros());
    h.step_n(1235); // the last step at tick 1234: t = 1.234 s
    assert!(!h.get(&fault));
    let msg = h.get(&out);
    assert_eq!(FrameTransforms::type_name(), "foxglove.FrameTransforms");

    let text = serde_json::to_string(&msg).unwrap_or_else(|e| panic!("{e}"));
    let v: Json = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    let top: Vec<&String> = v.as_object().expect("object").keys().collect();
    assert_eq!(top, ["transforms"]);
    let ts = v["transforms"].as_array().expect("array");
    assert_eq!(ts.len(), m.frames().len(), "one transform per link (world → base included)");
    for t in ts {
        let mut keys: Vec<&str> = t.as_object().expect("object").keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(keys, ["child_frame_id", "parent_frame_id", "rotation", "timestamp", "translation"]);
        assert_eq!(sorted(&t["timestamp"]), ["nsec", "sec"]);
        assert_eq!(sorted(&t["translation"]), ["x", "y", "z"]);
        assert_eq!(sorted(&t["rotation"]), ["w", "x", "y", "z"]);
        assert_eq!(t["timestamp"]["sec"], 1);
        assert_eq!(t["timestamp"]["nsec"], 234_000_000);
    }
    assert_eq!(ts[0]["parent_frame_id"], "world");
    assert_eq!(ts[0]["child_frame_id"], m.frames()[0].name.as_str());
    // Every URDF link is a child exactly once; every parent is the world or a link.
    for f in m.frames() {
        assert_eq!(ts.iter().filter(|t| t["child_frame_id"] == f.name.as_str()).count(), 1, "{}", f.name);
    }
    for t in ts {
        let parent = t["parent_frame_id"].as_str().expect("string");
        assert!(parent == "world" || m.frame_id(parent).is_ok(), "parent {parent}");
    }
    // The JSON matches the hand-written schema, and the schema has Foxglove's shape.
    let schema = FrameTransforms::schema();
    check(&schema, &v, "msg");
    assert_eq!(schema["title"], "foxglove.FrameTransforms");
    assert_eq!(schema["properties"]["transforms"]["items"]["title"], "foxglove.FrameTransform");
    // And it round-trips.
    let back: FrameTransforms = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back, msg);
}

#[test]
fn composed_transforms_equal_forward_kinematics() {
    let m = model();
    let mut kin = Kinematics::new(&m);
    let mut h = harness("()", 1000);
    let (p, o, q) =
        (h.input::<Vector3<f64>>("base_position_m"), h.input::<Vector4<f64>>("base_orientation_xyzw"), h.input::<JointVector>("q"));
    let out = h.output::<FrameTransforms>("transforms");
    for seed in 1..=5 {
        let (pos, quat, joints) = random_configuration(&m, seed);
        h.set(&p, pos);
        h.set(&o, quat);
        h.set(&q, joints);
        h.step();
        let msg = h.get(&out);
        let mut c = Configuration::zero(&m);
        c.base_position = pos;
        c.base_orientation = UnitQuaternion::new_normalize(nalgebra::Quaternion::new(quat.w, quat.x, quat.y, quat.z));
        c.joints.copy_from_slice(joints.as_slice());
        kin.update(&m, &c).unwrap_or_else(|e| panic!("{e}"));
        let sole = m.frame_id("l_sole").unwrap_or_else(|e| panic!("{e}"));
        assert_pose_eq(&compose(&msg, "world", "l_sole"), kin.frame_pose(sole), &format!("l_sole, seed {seed}"));
        for (i, f) in m.frames().iter().enumerate() {
            assert_pose_eq(&compose(&msg, "world", &f.name), &kin.frame_poses()[i], &format!("{}, seed {seed}", f.name));
        }
    }
}

#[test]
fn a_subset_of_links_still_composes_to_forward_kinematics() {
    let m = model();
    let mut h = harness(r#"(world_frame: "odom", links: ["r_sole", "l_sole", "upper_body", "l_thigh", "head_camera"])"#, 1000);
    let (p, o, q) =
        (h.input::<Vector3<f64>>("base_position_m"), h.input::<Vector4<f64>>("base_orientation_xyzw"), h.input::<JointVector>("q"));
    let out = h.output::<FrameTransforms>("transforms");
    let (pos, quat, joints) = random_configuration(&m, 42);
    h.set(&p, pos);
    h.set(&o, quat);
    h.set(&q, joints);
    h.step();
    let msg = h.get(&out);
    assert_eq!(msg.transforms.len(), 5);
    // Model order (parents first), and each link hangs from its nearest listed ancestor.
    let ids: Vec<(&str, &str)> = msg.transforms.iter().map(|t| (t.parent_frame_id.as_str(), t.child_frame_id.as_str())).collect();
    assert!(ids.contains(&("odom", "upper_body")), "{ids:?}");
    assert!(ids.contains(&("upper_body", "l_thigh")), "{ids:?}");
    assert!(ids.contains(&("l_thigh", "l_sole")), "{ids:?}");
    assert!(ids.contains(&("upper_body", "r_sole")), "{ids:?}");
    assert!(ids.contains(&("upper_body", "head_camera")), "{ids:?}");
    let mut kin = Kinematics::new(&m);
    let mut c = Configuration::zero(&m);
    c.base_position = pos;
    c.base_orientation = UnitQuaternion::new_normalize(nalgebra::Quaternion::new(quat.w, quat.x, quat.y, quat.z));
    c.joints.copy_from_slice(joints.as_slice());
    kin.update(&m, &c).unwrap_or_else(|e| panic!("{e}"));
    for l in ["r_sole", "l_sole", "head_camera"] {
        let f = m.frame_id(l).unwrap_or_else(|e| panic!("{e}"));
        assert_pose_eq(&compose(&msg, "odom", l), kin.frame_pose(f), l);
    }
}

#[test]
fn steps_after_the_first_allocate_nothing() {
    let m = model();
    let mut h = harness("()", 1000);
    let (p, o, q) =
        (h.input::<Vector3<f64>>("base_position_m"), h.input::<Vector4<f64>>("base_orientation_xyzw"), h.input::<JointVector>("q"));
    let fault = h.output::<bool>("fault");
    let configs: Vec<_> = (0..50).map(|s| random_configuration(&m, s)).collect();
    h.step(); // fills the message (frame ids): allocates
    let before = allocations();
    for (k, (pos, quat, joints)) in configs.iter().enumerate() {
        h.set(&p, *pos);
        // Every 7th step an invalid quaternion: the hold path must not allocate either.
        h.set(&o, if k % 7 == 3 { Vector4::zeros() } else { *quat });
        h.set(&q, *joints);
        h.step();
    }
    let n = allocations() - before;
    assert_eq!(n, 0, "{n} allocations in 50 steps");
    assert!(!h.get(&fault));
}

#[test]
fn the_tree_api_matches_the_block() {
    let m = model();
    let mut t = TransformTree::new(&m, "world", &[]).unwrap_or_else(|e| panic!("{e}"));
    let (pos, quat, joints) = random_configuration(&m, 7);
    t.update(&pos, &quat, joints.as_slice()).unwrap_or_else(|e| panic!("{e}"));
    let a = t.message(Time { sec: 0, nsec: 0 });
    let mut h = harness("()", 1000);
    let (p, o, q) =
        (h.input::<Vector3<f64>>("base_position_m"), h.input::<Vector4<f64>>("base_orientation_xyzw"), h.input::<JointVector>("q"));
    let out = h.output::<FrameTransforms>("transforms");
    h.set(&p, pos);
    h.set(&o, quat);
    h.set(&q, joints);
    h.step();
    assert_eq!(h.get(&out), a);
}

/// Test-only source of a moving robot configuration (stands in for the simulator).
struct PoseSource {
    p: Out<Vector3<f64>>,
    o: Out<Vector4<f64>>,
    q: Out<JointVector>,
}

impl BlockKind for PoseSource {
    const KIND: &'static str = "TestPoseSource";
    const SOURCE: &'static str = "//! Test-only pose source.";
    type Params = ();

    fn build(_: (), b: &mut Build<'_>) -> Result<Self, String> {
        Ok(PoseSource {
            p: b.output("base_position_m", "base position"),
            o: b.output("base_orientation_xyzw", "base orientation"),
            q: b.output("q", "joints"),
        })
    }
}

impl Block for PoseSource {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let t = cx.time_s();
        let r = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5 * t);
        cx.set(&self.p, Vector3::new(0.1 * t, 0.0, 1.0));
        cx.set(&self.o, Vector4::new(r.i, r.j, r.k, r.w));
        cx.set(&self.q, JointVector::from_element(0.2 * t.sin()));
        Ok(())
    }
}

#[test]
fn a_graph_records_a_foxglove_frame_transforms_channel() {
    let text = r#"(
        rates: { "sim": 1000, "viz": 50 },
        seed: 1,
        blocks: [
            (name: "robot", kind: "TestPoseSource", rate: "sim"),
            (name: "tf", kind: "FrameTransforms", rate: "viz"),
        ],
        wires: [
            "robot.base_position_m -> tf.base_position_m",
            "robot.base_orientation_xyzw -> tf.base_orientation_xyzw",
            "robot.q -> tf.q",
        ],
        record: Only(["tf.*"]),
    )"#;
    let dir = graphs_dir();
    let spec = load_str(text, "viz_test.ron", &dir, &[]).unwrap_or_else(|e| panic!("{e}"));
    let mut r = Registry::with_generic_blocks();
    gaitflow_blocks::register(&mut r);
    r.add::<PoseSource>();
    assert!(r.kind("FrameTransforms").is_some_and(|k| k.doc.contains("Ports:") && k.doc.contains("Params:")));
    assert!(r.signal("foxglove.FrameTransforms").is_some());
    let mut prog = build(spec, &r).unwrap_or_else(|e| panic!("{e}"));
    let (_, bytes) = prog.run_to_mcap(200, None, &RunOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let rec = Recording::from_mcap(&bytes).unwrap_or_else(|e| panic!("{e}"));
    let (schema, msgs) = rec.channels.get("/tf/transforms").unwrap_or_else(|| panic!("channels: {:?}", rec.channels.keys()));
    assert_eq!(schema, "foxglove.FrameTransforms");
    assert_eq!(msgs.len(), 10, "200 ticks at 1 kHz, block at 50 Hz");
    let n_links = model().frames().len();
    let item_schema = FrameTransforms::schema();
    for m in msgs {
        let v = &m.data["value"];
        check(&item_schema, v, "recorded");
        let ts = v["transforms"].as_array().expect("array");
        assert_eq!(ts.len(), n_links);
        // The message timestamp is the logical time of the step, the MCAP log time.
        let stamp = ts[0]["timestamp"]["sec"].as_u64().expect("sec") * 1_000_000_000 + ts[0]["timestamp"]["nsec"].as_u64().expect("nsec");
        assert_eq!(stamp, m.log_time_ns);
    }
    // The base moved (the source runs at 1 kHz, the block sees it at 50 Hz).
    let x = |m: &gaitflow_framework::golden::Message| m.data["value"]["transforms"][0]["translation"]["x"].as_f64().expect("x");
    assert!(x(&msgs[9]) > x(&msgs[1]));
    let faults = rec.series("/tf/fault").unwrap_or_default();
    // The first step may read the source's default (zero quaternion) across the rate groups.
    assert!(faults.iter().skip(1).all(|(_, v)| v.as_bool() == Some(false)), "{faults:?}");
}
