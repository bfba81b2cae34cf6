//! Subsystems: exported ports, instances (nested, with per-instance `set`s), flattening to
//! `instance/block` names, channel names, `--set` paths, located errors, instance cycles,
//! replacement by an including file, and the Graphviz clusters.

use gaitflow_framework::golden::Recording;
use gaitflow_framework::{Registry, RunOptions, build, load_file};
use std::path::{Path, PathBuf};

/// A gain stage (k = 2 unless set), a chain of two (the second with k = 3), and a top graph
/// feeding 1.0 into an instance `left` of the chain.
fn files(dir: &Path) {
    let w = |name: &str, text: &str| std::fs::write(dir.join(name), text).unwrap();
    w(
        "gain_stage.ron",
        r#"(
    blocks: [
        (name: "g", kind: "Gain", rate: "fast", params: (k: 2.0)),
    ],
    inputs: { "u": "g.u" },
    outputs: { "y": "g.y" },
)"#,
    );
    w(
        "chain.ron",
        r#"(
    instances: {
        "first": (file: "gain_stage.ron"),
        "second": (file: "gain_stage.ron", set: { "blocks.g.params.k": 3.0 }),
    },
    wires: [ "first.y -> second.u" ],
    inputs: { "u": "first.u" },
    outputs: { "y": "second.y", "half": "first.y" },
)"#,
    );
    w(
        "top.ron",
        r#"(
    rates: { "fast": 100 },
    duration_s: 0.03,
    instances: {
        "left": (file: "chain.ron"),
    },
    blocks: [
        (name: "src", kind: "Constant", rate: "fast", params: (value: 1.0)),
    ],
    wires: [ "src.y -> left.u" ],
    record: All,
)"#,
    );
}

fn setup(extra: &[(&str, &str)]) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    files(dir.path());
    for (name, text) in extra {
        std::fs::write(dir.path().join(name), text).unwrap();
    }
    let top = dir.path().join("top.ron");
    (dir, top)
}

fn record(path: &Path, sets: &[&str]) -> Recording {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let spec = load_file(path, &sets).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &Registry::with_generic_blocks()).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.default_ticks(1.0);
    let (_, bytes) = p.run_to_mcap(ticks, None, &RunOptions::default()).unwrap();
    Recording::from_mcap(&bytes).unwrap()
}

fn last(rec: &Recording, topic: &str) -> f64 {
    let s = rec.scalars(topic).unwrap_or_else(|| panic!("no channel {topic}; channels: {:?}", rec.channels.keys().collect::<Vec<_>>()));
    s.last().unwrap().1
}

fn error(path: &Path, sets: &[&str]) -> String {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    match load_file(path, &sets) {
        Err(e) => e.to_string(),
        Ok(spec) => match build(spec, &Registry::with_generic_blocks()) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("{} unexpectedly built", path.display()),
        },
    }
}

fn assert_has(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "message lacks {p:?}:\n{msg}");
    }
}

#[test]
fn nested_instances_flatten_to_instance_paths_with_their_own_sets() {
    let (_d, top) = setup(&[]);
    let spec = load_file(&top, &[]).unwrap();
    let names: Vec<&str> = spec.blocks.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names, ["left/first/g", "left/second/g", "src"]);
    let wires: Vec<String> = spec.wires.iter().map(|w| w.text()).collect();
    assert_eq!(wires, ["left/first/g.y -> left/second/g.u", "src.y -> left/first/g.u"]);
    let paths: Vec<&str> = spec.instances.iter().map(|i| i.path.as_str()).collect();
    assert_eq!(paths, ["left/first", "left/second", "left"]);
    let rec = record(&top, &[]);
    assert_eq!(last(&rec, "/left/first/g/y"), 2.0);
    assert_eq!(last(&rec, "/left/second/g/y"), 6.0);
}

#[test]
fn set_paths_reach_blocks_inside_instances() {
    let (_d, top) = setup(&[]);
    let rec = record(&top, &["blocks.left/first/g.params.k=5.0"]);
    assert_eq!(last(&rec, "/left/second/g/y"), 15.0);
    let e = error(&top, &["blocks.left/frist/g.params.k=5.0"]);
    assert_has(&e, &["--set", "no block named \"left/frist/g\"", "did you mean \"left/first/g\""]);
}

#[test]
fn the_resolved_graph_reloads_as_a_flat_file() {
    let (d, top) = setup(&[]);
    let spec = load_file(&top, &[]).unwrap();
    let flat = d.path().join("flat.ron");
    std::fs::write(&flat, spec.to_ron()).unwrap();
    let a = record(&top, &[]);
    let b = record(&flat, &[]);
    assert_eq!(a.channels, b.channels);
}

#[test]
fn wiring_an_unexported_port_is_a_located_error_listing_the_exported_ones() {
    let top = r#"(
    rates: { "fast": 100 },
    instances: { "left": (file: "chain.ron") },
    blocks: [ (name: "src", kind: "Constant", rate: "fast", params: (value: 1.0)) ],
    wires: [
        "src.y -> left.v",
        "left.u -> src.y",
    ],
)"#;
    let (_d, top) = setup(&[("top.ron", top)]);
    let e = error(&top, &[]);
    assert_has(&e, &["top.ron:6:9:", "instance `left`", "chain.ron", "exports no input `v`; its exported inputs: u"]);
    assert_has(&e, &["top.ron:7:9:", "exports no output `u`; its exported outputs: y, half (`u` is one of its inputs)"]);
}

#[test]
fn errors_inside_a_subsystem_point_into_its_file_with_the_instance_path() {
    // A syntax error in the part: located in gain_stage.ron, named by the nested instance path.
    let bad = "(\n    blocks: [\n        (name: \"g\", kind: \"Gain\", rate: \"fast\", params: (k: 2.0)),\n    ],\n    wires: [ \"g.y - g.u\" ],\n    inputs: { \"u\": \"g.u\" },\n    outputs: { \"y\": \"g.y\" },\n)";
    let (_d, top) = setup(&[("gain_stage.ron", bad)]);
    let e = error(&top, &[]);
    assert_has(&e, &["gain_stage.ron:5:14:", "in instance `left/first` (instantiated at ", "chain.ron:3:18)", "expected a wire"]);

    // A block the builder rejects: located at its declaration in the part, named with its path.
    let bad_kind = r#"(
    blocks: [
        (name: "g", kind: "Gian", rate: "fast"),
    ],
    inputs: { "u": "g.u" },
    outputs: { "y": "g.y" },
)"#;
    let (_d, top) = setup(&[("gain_stage.ron", bad_kind)]);
    let e = error(&top, &[]);
    assert_has(&e, &["gain_stage.ron:3:27:", "unknown block kind \"Gian\""]);

    // A per-instance set naming no block of the part: located at the set in chain.ron.
    let chain = r#"(
    instances: {
        "first": (file: "gain_stage.ron", set: { "blocks.h.params.k": 3.0 }),
    },
    inputs: { "u": "first.u" },
    outputs: { "y": "first.y" },
)"#;
    let (_d, top) = setup(&[("chain.ron", chain)]);
    let e = error(&top, &[]);
    assert_has(&e, &["chain.ron:3:71:", "in instance `left/first` (", "gain_stage.ron): set \"blocks.h.params.k\": no block named \"h\""]);
}

#[test]
fn exports_must_name_blocks_of_the_part() {
    let part = r#"(
    blocks: [ (name: "g", kind: "Gain", rate: "fast") ],
    inputs: { "u": ["g.u", "gg.u"] },
    outputs: { "y": "g.y" },
)"#;
    let (_d, top) = setup(&[("gain_stage.ron", part)]);
    let e = error(&top, &[]);
    assert_has(
        &e,
        &[
            "gain_stage.ron:3:20:",
            "in instance `left/first`",
            "exported input \"u\": no block or instance named \"gg\"",
            "did you mean \"g\"",
        ],
    );
}

#[test]
fn a_file_instantiating_itself_is_an_instance_cycle() {
    let me = r#"(
    rates: { "fast": 100 },
    instances: { "again": (file: "me.ron") },
)"#;
    let (d, _) = setup(&[("me.ron", me)]);
    let e = error(&d.path().join("me.ron"), &[]);
    assert_has(&e, &["me.ron:3:34:", "in instance `again`", "instance cycle:", "me.ron -> "]);
}

#[test]
fn a_subsystems_rate_groups_must_agree_with_the_parents() {
    let part = r#"(
    rates: { "fast": 50 },
    blocks: [ (name: "g", kind: "Gain", rate: "fast") ],
    inputs: { "u": "g.u" },
    outputs: { "y": "g.y" },
)"#;
    let (_d, top) = setup(&[("gain_stage.ron", part)]);
    let e = error(&top, &[]);
    assert_has(&e, &["top.ron:5:17:", "instance `left`: rate group \"fast\" is 50 Hz in ", "gain_stage.ron:2:22 but 100 Hz here"]);
}

#[test]
fn an_including_file_replaces_an_instance_keeping_its_wires() {
    // The replacement has the same exports; every wire to them is re-resolved.
    let doubled = r#"(
    blocks: [
        (name: "a", kind: "Gain", rate: "fast", params: (k: 10.0)),
    ],
    inputs: { "u": "a.u" },
    outputs: { "y": "a.y", "half": "a.y" },
)"#;
    let swap = r#"( include: "top.ron", instances: { "left": (file: "tenfold.ron") } )"#;
    let (d, _) = setup(&[("tenfold.ron", doubled), ("swap.ron", swap)]);
    let spec = load_file(&d.path().join("swap.ron"), &[]).unwrap();
    let names: Vec<&str> = spec.blocks.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names, ["src", "left/a"]);
    let rec = record(&d.path().join("swap.ron"), &[]);
    assert_eq!(last(&rec, "/left/a/y"), 10.0);

    // A replacement without an input the graph wires is an error at that wire.
    let narrow = r#"( blocks: [ (name: "a", kind: "Gain", rate: "fast") ], outputs: { "y": "a.y" } )"#;
    let swap = r#"( include: "top.ron", instances: { "left": (file: "narrow.ron") } )"#;
    let (d, _) = setup(&[("narrow.ron", narrow), ("swap.ron", swap)]);
    let e = error(&d.path().join("swap.ron"), &[]);
    assert_has(&e, &["top.ron:10:14:", "instance `left`", "exports no input `u`; its exported inputs: none"]);

    // `remove` takes an instance with all its blocks and wires.
    let rm = r#"( include: "top.ron", remove: ["left"] )"#;
    let (d, _) = setup(&[("rm.ron", rm)]);
    let spec = load_file(&d.path().join("rm.ron"), &[]).unwrap();
    assert_eq!(spec.blocks.len(), 1);
    assert!(spec.wires.is_empty() && spec.instances.is_empty());
}

#[test]
fn instance_and_block_names_may_not_clash() {
    let top = r#"(
    rates: { "fast": 100 },
    instances: { "left": (file: "chain.ron") },
    blocks: [ (name: "left", kind: "Constant", rate: "fast", params: (value: 1.0)) ],
)"#;
    let (_d, top) = setup(&[("top.ron", top)]);
    assert_has(&error(&top, &[]), &["top.ron:4:15:", "block \"left\" has the name of an instance"]);
}

#[test]
fn dot_draws_each_instance_as_a_nested_cluster() {
    let (_d, top) = setup(&[]);
    let p = build(load_file(&top, &[]).unwrap(), &Registry::with_generic_blocks()).unwrap();
    let dot = gaitflow_framework::dot::to_dot(&p);
    let left = dot.find("label=\"left (chain.ron)\"").expect(&dot);
    let first = dot.find("label=\"left/first (gain_stage.ron)\"").expect(&dot);
    let node = dot.find("\"left/first/g\" [label=\"g\\nGain").expect(&dot);
    assert!(left < first && first < node, "not nested:\n{dot}");
    // the inner cluster closes before the outer one: two closing braces after the second stage
    let second = dot.find("\"left/second/g\" [").expect(&dot);
    assert!(dot[second..].matches("  }\n").count() >= 2, "{dot}");
    assert!(dot.contains("\"src\" [label=\"src\\nConstant"), "{dot}");
    assert!(dot.contains("\"left/first/g\" -> \"left/second/g\""), "{dot}");
}
