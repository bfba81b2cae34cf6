//! An MCAP replay source stands in for a recorded block and reproduces its consumers' outputs.

mod common;
use common::*;
use gaitflow_framework::golden::{Recording, compare};
use gaitflow_framework::{RunOptions, build, load_str};

const BASE: &str = r#"(
    rates: { "fast": 1000, "slow": 50 },
    blocks: [
        (name: "src", kind: "TickOut", rate: "slow", params: (offset: 3.0)),
        (name: "em", kind: "Emit", rate: "fast", params: (at: [5, 6, 50])),
        (name: "g", kind: "Gain", rate: "fast", params: (k: 0.5)),
        (name: "cnt", kind: "Count", rate: "slow"),
    ],
    wires: ["src.y -> g.u", "em.ev -> cnt.ev"],
    record: All,
)"#;

#[test]
fn replayed_sources_reproduce_downstream_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rec.mcap");
    let mut p = program(BASE);
    let (_, bytes) = p.run_to_mcap(200, None, &RunOptions::default()).unwrap();
    std::fs::write(&path, &bytes).unwrap();
    let original = Recording::from_mcap(&bytes).unwrap();

    // Replace both sources by replays of their own recordings.
    let sets = [
        "blocks.src.kind=McapReplay".to_string(),
        format!("blocks.src.params=(file: {:?}, block: \"src\")", path.display().to_string()),
        "blocks.em.kind=McapReplay".to_string(),
        format!("blocks.em.params=(file: {:?}, block: \"em\")", path.display().to_string()),
    ];
    let spec = load_str(BASE, "replay.ron", dir.path(), &sets).unwrap_or_else(|e| panic!("{e}"));
    let mut q = build(spec, &registry()).unwrap_or_else(|e| panic!("{e}"));
    let (_, bytes2) = q.run_to_mcap(200, None, &RunOptions::default()).unwrap();
    let replayed = Recording::from_mcap(&bytes2).unwrap();
    for topic in ["/g/y", "/cnt/count", "/src/y", "/em/ev"] {
        let a = Recording { channels: [(topic.to_string(), original.channels[topic].clone())].into(), ..Default::default() };
        let b = Recording { channels: [(topic.to_string(), replayed.channels[topic].clone())].into(), ..Default::default() };
        assert_eq!(compare(&a, &b, 0.0), None, "{topic}");
    }
    // The resolved graph travels with the recording.
    assert!(original.metadata["gaitflow"]["graph.ron"].contains("TickOut"));
}

#[test]
fn replay_errors_name_the_missing_channel() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rec.mcap");
    let mut p = program(BASE);
    std::fs::write(&path, p.run_to_mcap(10, None, &RunOptions::default()).unwrap().1).unwrap();
    let sets = [
        "blocks.src.kind=McapReplay".to_string(),
        format!("blocks.src.params=(file: {:?}, topics: [(\"/src/yy\", \"y\")])", path.display().to_string()),
    ];
    let spec = load_str(BASE, "replay.ron", dir.path(), &sets).unwrap();
    let e = build(spec, &registry()).err().unwrap().to_string();
    assert!(e.contains("has no channel \"/src/yy\"") && e.contains("did you mean \"/src/y\""), "{e}");
}
