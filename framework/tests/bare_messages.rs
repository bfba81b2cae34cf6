//! Signals with a well-known schema (`Signal::bare_message`, e.g. `foxglove.FrameTransforms`)
//! are recorded as the message itself, not wrapped in `{"value": ...}`, and still replay and
//! compare like every other channel; block summaries reach the run report.

use gaitflow_framework::golden::{Recording, compare};
use gaitflow_framework::prelude::*;
use gaitflow_framework::{Registry, RunOptions, build, load_str};
use std::borrow::Cow;

/// A toy "well-known" message.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Pose {
    frame_id: String,
    x: f64,
}

impl Signal for Pose {
    fn type_name() -> Cow<'static, str> {
        Cow::Borrowed("test.Pose")
    }
    fn schema() -> serde_json::Value {
        serde_json::json!({"type": "object", "properties": {"frame_id": {"type": "string"}, "x": {"type": "number"}}})
    }
    fn bare_message() -> bool {
        true
    }
}

struct PoseOut {
    y: Out<Pose>,
    steps: u64,
}

#[derive(Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct NoParams {}

impl BlockKind for PoseOut {
    const KIND: &'static str = "PoseOut";
    const SOURCE: &'static str = "//! Outputs a pose moving along x.";
    type Params = NoParams;
    fn build(_: NoParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(PoseOut { y: b.output("pose", "a pose"), steps: 0 })
    }
}

impl Block for PoseOut {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        self.steps += 1;
        let x = cx.tick() as f64 * 0.5;
        let p = cx.out(&self.y);
        p.frame_id.clear();
        p.frame_id.push_str("base");
        p.x = x;
        Ok(())
    }
    fn summary(&self) -> Option<String> {
        Some(format!("stepped {} times\nsecond line", self.steps))
    }
}

const GRAPH: &str = r#"(
    rates: { "r": 100 },
    blocks: [ (name: "src", kind: "PoseOut", rate: "r"), (name: "g", kind: "Gain", rate: "r", params: (k: 2.0)), (name: "c", kind: "Constant", rate: "r", params: (value: 1.0)) ],
    wires: ["c.y -> g.u"],
    record: All,
)"#;

fn registry() -> Registry {
    let mut r = Registry::with_generic_blocks();
    r.add::<PoseOut>().add_signal::<Pose>();
    r
}

#[test]
fn bare_signals_are_recorded_unwrapped_and_read_back_like_others() {
    let spec = load_str(GRAPH, "bare.ron", std::path::Path::new("."), &[]).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &registry()).unwrap_or_else(|e| panic!("{e}"));
    let (report, bytes) = p.run_to_mcap(5, None, &RunOptions::default()).unwrap();

    // Raw MCAP: the pose channel carries the object itself and its own schema.
    let mut seen = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let json: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        let schema_json: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        match m.channel.topic.as_str() {
            "/src/pose" => {
                assert_eq!(schema.name, "test.Pose");
                assert_eq!(schema_json, Pose::schema());
                assert_eq!(json["frame_id"], "base");
                assert!(json.get("value").is_none(), "{json}");
                assert_eq!(m.channel.metadata.get("message").map(String::as_str), Some("bare"));
                seen += 1;
            }
            "/g/y" => {
                assert_eq!(json["value"], 2.0);
                assert_eq!(schema_json["properties"]["value"]["type"], "number");
                assert!(!m.channel.metadata.contains_key("message"));
            }
            _ => {}
        }
    }
    assert_eq!(seen, 5);

    // Read back: series() gives the value for both kinds of channel.
    let rec = Recording::from_mcap(&bytes).unwrap();
    let poses = rec.series("/src/pose").unwrap();
    assert_eq!(poses.len(), 5);
    assert_eq!(poses[4].1["x"], 2.0);
    assert_eq!(rec.scalars("/g/y").unwrap()[0].1, 2.0);
    // compare() on a bare channel: an identical recording passes, a changed field is found
    // (topic, time, JSON path), and the relative tolerance (scale max(1, |x|)) decides
    // on either side of it: x = 2.0 moved by 1.5e-3 is within tol 1e-3 (2e-3) but not
    // within 5e-4 (1e-3), nor at tol 0.
    let identical = Recording::from_mcap(&bytes).unwrap();
    assert_eq!(compare(&rec, &identical, 0.0), None);
    let moved = |dx: f64| {
        let mut r = rec.clone();
        let msgs = &mut r.channels.get_mut("/src/pose").unwrap().1;
        // Read back, a bare message sits under "value" like every other (series()).
        let x = msgs[4].data["value"]["x"].as_f64().unwrap();
        msgs[4].data["value"]["x"] = serde_json::json!(x + dx);
        r
    };
    let m = compare(&rec, &moved(1.5e-3), 0.0).expect("a changed value is a mismatch at tolerance 0");
    assert_eq!((m.topic.as_str(), m.path.as_str(), m.expected.as_str(), m.found.as_str()), ("/src/pose", "value.x", "2", "2.0015"));
    assert_eq!(m.time_s, Some(rec.channels["/src/pose"].1[4].log_time_ns as f64 * 1e-9));
    assert_eq!(compare(&rec, &moved(1.5e-3), 1e-3), None, "within tolerance");
    assert!(compare(&rec, &moved(1.5e-3), 5e-4).is_some(), "beyond tolerance");
    assert!(compare(&rec, &moved(-1.5e-3), 5e-4).is_some(), "beyond tolerance, below the golden value");

    // The block's summary reaches the report, indented under its name.
    assert_eq!(report.summaries, vec![("src".to_string(), "stepped 5 times\nsecond line".to_string())]);
    let text = report.to_string();
    assert!(text.contains("src:\n  stepped 5 times\n  second line\n"), "{text}");
}

#[test]
fn bare_signals_replay() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bare.mcap");
    let spec = load_str(GRAPH, "bare.ron", dir.path(), &[]).unwrap();
    let mut p = build(spec, &registry()).unwrap();
    let (_, bytes) = p.run_to_mcap(5, None, &RunOptions::default()).unwrap();
    std::fs::write(&path, &bytes).unwrap();
    let sets =
        ["blocks.src.kind=McapReplay".to_string(), format!("blocks.src.params=(file: {:?}, block: \"src\")", path.display().to_string())];
    let spec = load_str(GRAPH, "bare.ron", dir.path(), &sets).unwrap_or_else(|e| panic!("{e}"));
    let mut q = build(spec, &registry()).unwrap_or_else(|e| panic!("{e}"));
    let (_, bytes2) = q.run_to_mcap(5, None, &RunOptions::default()).unwrap();
    let (a, b) = (Recording::from_mcap(&bytes).unwrap(), Recording::from_mcap(&bytes2).unwrap());
    assert_eq!(a.channels["/src/pose"], b.channels["/src/pose"]);
}
