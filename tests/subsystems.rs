//! The walking stack built from parts (graphs/parts/, graphs/push_in_place_parts.ron) against
//! the flat graph it restructures (graphs/push_in_place_full.ron): the same messages, byte for
//! byte, on every channel; only the channel names differ (they carry the instance path, e.g.
//! /estimator/est/... for /est/...). The MCAP files as a whole differ in those names, in the
//! resolved graph stored as metadata (block names with paths, params of the parts written out)
//! and in the channel ids and the order of messages within a tick (blocks are scheduled in an
//! order consistent with the same dependencies, but declared in another order).

use gaitflow_framework::{RunOptions, build, load_file};
use std::collections::BTreeMap;
use std::path::Path;

fn graph(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs").join(name)
}

/// The block of the parts graph that is the flat graph's block `flat` (a hand-written table,
/// so that a block moved to another part or renamed fails here).
fn part_of(flat: &str) -> String {
    let inst = match flat {
        "operator" => return "operator/schedule".into(),
        "planner" | "fsm" | "pattern" | "sampler" => "global_control",
        "stab" | "force" | "ik" | "ff" => "local_control",
        "est" | "wdelay" => "estimator",
        "adapt" | "modifier" | "offset_delay" => "adaptation",
        "robot" | "monitor" | "tf" => return flat.into(),
        other => panic!("block {other} is in no part"),
    };
    format!("{inst}/{flat}")
}

/// Topic -> (schema name, messages as (log time ns, bytes)).
type Channels = BTreeMap<String, (String, Vec<(u64, Vec<u8>)>)>;

/// Every channel's messages (log time, bytes) by topic, and the channel's schema name.
fn record(name: &str, sets: &[&str], seconds: f64) -> Channels {
    let mut sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    sets.push(format!("duration_s={seconds}"));
    sets.push("record=All".into());
    let spec = load_file(&graph(name), &sets).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.default_ticks(seconds);
    let (_, bytes) = p.run_to_mcap(ticks, None, &RunOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
    let mut out: Channels = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
        out.entry(m.channel.topic.clone()).or_insert_with(|| (schema, Vec::new())).1.push((m.log_time, m.data.into_owned()));
    }
    out
}

/// Asserts that `parts` has exactly the channels of `flat` renamed by [`part_of`], with the same
/// schema and byte-identical messages at the same times. Returns the number of messages.
fn assert_same_messages(flat: &Channels, parts: &Channels) -> usize {
    let renamed: BTreeMap<String, &str> = flat
        .keys()
        .map(|t| {
            let (block, port) = t.trim_start_matches('/').split_once('/').unwrap();
            (format!("/{}/{port}", part_of(block)), t.as_str())
        })
        .collect();
    let theirs: Vec<&String> = parts.keys().collect();
    let ours: Vec<&String> = renamed.keys().collect();
    assert_eq!(ours, theirs, "the parts graph records other channels");
    let mut n = 0;
    for (topic, flat_topic) in &renamed {
        let (fs, fm) = &flat[*flat_topic];
        let (ps, pm) = &parts[topic];
        assert_eq!(fs, ps, "{topic}: schema differs from {flat_topic}");
        assert_eq!(fm.len(), pm.len(), "{topic}: message count differs from {flat_topic}");
        if let Some(i) = fm.iter().zip(pm).position(|(a, b)| a != b) {
            panic!(
                "{topic} differs from {flat_topic} at message {i} (t = {} ns): {} vs {}",
                fm[i].0,
                String::from_utf8_lossy(&fm[i].1),
                String::from_utf8_lossy(&pm[i].1)
            );
        }
        n += fm.len();
    }
    n
}

#[test]
fn the_parts_based_full_stack_records_the_flat_ones_messages_byte_for_byte() {
    // 7 s: the release, walking in place, the push at 5.8-6.02 s and the first recovery step
    // (measured: 84 channels, 493 192 messages).
    let flat = record("push_in_place_full.ron", &[], 7.0);
    let parts = record("push_in_place_parts.ron", &[], 7.0);
    let n = assert_same_messages(&flat, &parts);
    assert!(flat.len() >= 80 && n > 400_000, "too little recorded to compare: {} channels, {n} messages", flat.len());
    assert!(parts.contains_key("/estimator/est/estimated_inclination_rad") && parts.contains_key("/adaptation/adapt/modification"));
    let push = &parts["/robot/push_force_n"].1;
    assert!(push.iter().any(|(t, _)| *t > 5_900_000_000), "the run does not reach the push");
}

#[test]
fn swapping_the_estimator_part_is_one_line_and_equals_the_flat_swap() {
    // graphs/ablation/parts_estimator_butterworth.ron replaces the EKF part by the Butterworth
    // one; the flat equivalent is the adaptation graph with its estimator `est` set to
    // Butterworth (no one-tick w_mod delay, no specific force wired).
    let flat = record("push_in_place_adapt.ron", &["blocks.est.kind=Butterworth"], 3.0);
    let parts = record("ablation/parts_estimator_butterworth.ron", &[], 3.0);
    assert_same_messages(&flat, &parts);
    assert!(!parts.contains_key("/estimator/wdelay/y"), "the EKF's delay is still there");
    // and a block of a part is reached from the command line by its path
    let spec = load_file(&graph("push_in_place_parts.ron"), &["blocks.estimator/est.kind=Butterworth".into()]).unwrap();
    assert_eq!(spec.block("estimator/est").unwrap().kind, "Butterworth");
}

#[test]
fn dot_draws_the_parts_as_clusters() {
    let spec = load_file(&graph("push_in_place_parts.ron"), &[]).unwrap();
    let p = build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"));
    let dot = gaitflow_framework::dot::to_dot(&p);
    for part in ["operator", "global_control", "local_control", "estimator", "adaptation"] {
        assert!(dot.contains(&format!("label=\"{part} ({part}.ron)\"")), "no cluster for {part}:\n{dot}");
    }
    assert_eq!(dot.matches("subgraph cluster_").count(), 5, "{dot}");
}

#[test]
fn the_parts_graph_is_byte_identical_lockstep_and_threaded() {
    // The whole MCAP file this time: flattening leaves determinism to the unchanged runners.
    let sets = vec!["duration_s=2.0".to_string(), "record=All".to_string()];
    let reg = gaitflow::registry();
    let run = |rt: Option<gaitflow_framework::RealTimeOptions>| {
        let spec = load_file(&graph("push_in_place_parts.ron"), &sets).unwrap_or_else(|e| panic!("{e}"));
        let mut p = build(spec, &reg).unwrap_or_else(|e| panic!("{e}"));
        let ticks = p.default_ticks(2.0);
        p.run_to_mcap(ticks, rt.as_ref(), &RunOptions::default()).unwrap().1
    };
    let lockstep = run(None);
    let threaded = run(Some(gaitflow_framework::RealTimeOptions { time_scale: None, ..Default::default() }));
    assert!(lockstep.len() > 1_000_000, "{} bytes recorded", lockstep.len());
    assert!(lockstep == threaded, "the threaded run of the parts graph differs from the lockstep run");
}
