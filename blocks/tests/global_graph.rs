//! Graph-level checks of `graphs/global_control_demo.ron`: it loads, runs in lockstep and in
//! the threaded real-time runner with identical recordings, the planned ZMP stays inside the
//! support polygon, the state machine walks through start, steps and stop, and the preview
//! ablation is a one-field swap.

use gaitflow_framework::golden::Recording;
use gaitflow_framework::{Program, RealTimeOptions, Registry, RunOptions, build, load_file};
use std::path::PathBuf;

fn graph_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../graphs/global_control_demo.ron")
}

fn registry() -> Registry {
    let mut r = Registry::with_generic_blocks();
    gaitflow_blocks::register(&mut r);
    r
}

fn program(sets: &[String]) -> Program {
    let spec = load_file(&graph_path(), sets).unwrap_or_else(|e| panic!("{e}"));
    build(spec, &registry()).unwrap_or_else(|e| panic!("{e}"))
}

fn record(p: &mut Program, ticks: u64, rt: Option<&RealTimeOptions>) -> (Vec<u8>, Recording) {
    let (_, bytes) = p.run_to_mcap(ticks, rt, &RunOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let rec = Recording::from_mcap(&bytes).unwrap_or_else(|e| panic!("{e}"));
    (bytes, rec)
}

fn min_margin(rec: &Recording) -> (f64, f64) {
    let m = rec.scalars("/sampler/zmp_margin_m").unwrap_or_else(|| panic!("no margin channel; channels: {:?}", rec.channels.keys()));
    m.into_iter().fold((f64::INFINITY, 0.0), |a, (t, v)| if v < a.0 { (v, t) } else { a })
}

#[test]
fn demo_walks_starts_and_stops_with_feasible_zmp() {
    let mut p = program(&[]);
    let (_, rec) = record(&mut p, 8000, None);
    let (m, at) = min_margin(&rec);
    println!("global_control_demo: min planned ZMP margin {m:.4} m at t = {at:.3} s");
    assert!(m > 0.02, "{m} at {at}");
    // The sampler never ran out of motion, w_d is valid from the first tick.
    let faults = rec.series("/sampler/fault").unwrap_or_default();
    assert!(faults.iter().all(|(_, v)| v.as_bool() == Some(false)));
    let wd = rec.series("/sampler/w_d").unwrap_or_default();
    assert_eq!(wd.len(), 8000);
    assert!(wd.iter().all(|(_, v)| v["valid"].as_bool() == Some(true)));
    // Phases: standing, start, walking, stop, standing again.
    let phases: Vec<String> =
        rec.series("/fsm/state").unwrap_or_default().iter().map(|(_, v)| v["phase"].as_str().unwrap_or("").to_string()).collect();
    let mut seq: Vec<&str> = Vec::new();
    for ph in &phases {
        if seq.last() != Some(&ph.as_str()) {
            seq.push(ph);
        }
    }
    assert_eq!(seq[..3], ["Standing", "StartWalking", "SingleSupport"]);
    assert_eq!(seq[seq.len() - 2..], ["StopWalking", "Standing"]);
    assert!(seq.iter().filter(|s| **s == "SingleSupport").count() >= 4, "{seq:?}");
    // The pattern generator ran once per step start (recorded only then).
    let starts = rec.series("/fsm/step_start").unwrap_or_default();
    let n_starts = starts.last().and_then(|(_, v)| v["seq"].as_u64()).unwrap_or(0);
    let motions = rec.series("/pattern/motion").unwrap_or_default();
    assert_eq!(motions.len() as u64, n_starts);
    assert!(motions.iter().all(|(_, v)| v["fault"].as_bool() == Some(false)));
    // The robot walked forward and stands over its feet at the end.
    let last = &wd[wd.len() - 1].1;
    let x = last["pos"]["cog_m"][0].as_f64().unwrap_or(0.0);
    assert!(x > 1.0, "walked {x} m");
}

#[test]
fn lockstep_and_threaded_runs_record_the_same_bytes() {
    let mut a = program(&[]);
    let (bytes_a, _) = record(&mut a, 3000, None);
    let mut b = program(&[]);
    let rt = RealTimeOptions { time_scale: None, ..Default::default() };
    let (bytes_b, _) = record(&mut b, 3000, Some(&rt));
    assert!(bytes_a == bytes_b, "recordings differ");
}

#[test]
fn preview_ablation_is_a_kind_swap() {
    let mut p = program(&["blocks.pattern.kind=PreviewPatternGenerator".to_string()]);
    let (_, rec) = record(&mut p, 8000, None);
    let (m, at) = min_margin(&rec);
    println!("global_control_demo with PreviewPatternGenerator: min planned ZMP margin {m:.4} m at t = {at:.3} s");
    assert!(m > 0.0, "{m} at {at}");
}
