//! Lockstep and real-time runs give byte-identical recordings, including with a block that
//! takes longer than one base tick.

mod common;
use common::*;
use gaitflow_framework::{RealTimeOptions, RunOptions};

const GRAPH: &str = r#"(
    rates: { "fast": 1000, "mid": 250, "slow": 50 },
    seed: 11,
    blocks: [
        (name: "src", kind: "TickOut", rate: "fast", params: (offset: 1.0)),
        (name: "em", kind: "Emit", rate: "fast", params: (at: [3, 17, 18, 45, 81, 140])),
        (name: "cnt", kind: "Count", rate: "slow"),
        (name: "trig", kind: "Count", trigger: "em.ev"),
        (name: "slowwork", kind: "Busy", rate: "slow", params: (micros: 2500)),
        (name: "midgain", kind: "Gain", rate: "mid", params: (k: 0.5)),
        (name: "back", kind: "Gain", rate: "fast", params: (k: 2.0)),
    ],
    wires: [
        "em.ev -> cnt.ev",
        "em.ev -> trig.ev",
        "src.y -> slowwork.u",
        "slowwork.y -> midgain.u",
        "midgain.y -> back.u",
    ],
    record: All,
)"#;

fn run(rt: Option<RealTimeOptions>, ticks: u64) -> Vec<u8> {
    let mut p = program(GRAPH);
    p.run_to_mcap(ticks, rt.as_ref(), &RunOptions::default()).unwrap_or_else(|e| panic!("{e}")).1
}

#[test]
fn same_graph_and_seed_give_identical_bytes() {
    assert_same_mcap(&run(None, 400), &run(None, 400));
}

#[test]
fn free_running_threads_match_lockstep() {
    let rt = RealTimeOptions { time_scale: None, ..Default::default() };
    let lock = run(None, 400);
    for _ in 0..3 {
        assert_same_mcap(&lock, &run(Some(rt.clone()), 400));
    }
}

#[test]
fn real_time_with_a_slow_block_matches_lockstep() {
    // The 50 Hz block spins 2.5 ms, longer than the 1 ms base tick: the fast thread must wait
    // for its logically-delayed outputs, and results must not change.
    let rt = RealTimeOptions { time_scale: Some(1.0), ..Default::default() };
    let lock = run(None, 300);
    let mut p = program(GRAPH);
    let (report, bytes) = p.run_to_mcap(300, Some(&rt), &RunOptions { profile: true, ..Default::default() }).unwrap();
    assert_same_mcap(&lock, &bytes);
    let slow = report.blocks.iter().find(|b| b.name == "slowwork").unwrap();
    assert!(slow.mean_ns > 2_000_000.0, "the busy block really took longer than a tick: {slow:?}");
    assert_eq!(report.groups.iter().map(|g| g.releases).collect::<Vec<_>>(), vec![300, 75, 15]);
}

#[test]
fn runs_continue_across_calls() {
    let whole = run(None, 200);
    let mut p = program(GRAPH);
    let graph = p.spec.to_ron();
    let mut rec = gaitflow_framework::McapRecorder::new(std::io::Cursor::new(Vec::new()), &p.channels, p.base_rate_hz, &graph).unwrap();
    p.run_lockstep(120, Some(&mut rec), &RunOptions::default()).unwrap();
    let rt = RealTimeOptions { time_scale: None, ..Default::default() };
    let (_, rec) = p.run_realtime(80, Some(rec), &RunOptions::default(), &rt).unwrap();
    let bytes = rec.unwrap().finish().unwrap().into_inner();
    assert_same_mcap(&whole, &bytes);
}

#[test]
fn cpu_affinity_to_a_missing_cpu_fails_clearly() {
    let rt = RealTimeOptions { time_scale: None, cpus: vec![100_000], ..Default::default() };
    let mut p = program(GRAPH);
    let e = p.run_to_mcap(10, Some(&rt), &RunOptions::default()).unwrap_err().to_string();
    assert!(e.contains("cannot pin rate group") && e.contains("CPU 100000"), "{e}");
}

#[test]
fn block_generators_are_seeded_by_graph_seed_and_name() {
    use rand::RngExt;
    let a: u64 = gaitflow_framework::block::block_rng(7, "noise").random();
    let b: u64 = gaitflow_framework::block::block_rng(7, "noise").random();
    let c: u64 = gaitflow_framework::block::block_rng(7, "noise2").random();
    let d: u64 = gaitflow_framework::block::block_rng(8, "noise").random();
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert_ne!(a, d);
}
