//! The real-time runner's timing report: the wake-up latency (actual − planned release time)
//! of every release per rate group, in the run summary and as recording metadata; runs that
//! continue across runner changes; blocks prepared (a bus opened) before the release clock
//! starts.

mod common;
use common::*;
use gaitflow_framework::{McapRecorder, RealTimeOptions, RunOptions};

const GRAPH: &str = r#"(
    rates: { "fast": 1000, "slow": 50 },
    seed: 3,
    blocks: [
        (name: "src", kind: "TickOut", rate: "fast", params: (offset: 1.0)),
        (name: "em", kind: "Emit", rate: "fast", params: (at: [3, 17, 18, 45, 81, 140])),
        (name: "cnt", kind: "Count", rate: "slow"),
        (name: "trig", kind: "Count", trigger: "em.ev"),
        (name: "g", kind: "Gain", rate: "slow", params: (k: 0.5)),
        (name: "back", kind: "Gain", rate: "fast", params: (k: 2.0)),
    ],
    wires: ["em.ev -> cnt.ev", "em.ev -> trig.ev", "src.y -> g.u", "g.y -> back.u"],
    record: All,
)"#;

#[test]
fn a_paced_run_measures_the_wake_up_latency_of_every_release() {
    let mut p = program(GRAPH);
    let rt = RealTimeOptions { time_scale: Some(1.0), ..Default::default() };
    let (report, _) = p.run_to_mcap(200, Some(&rt), &RunOptions::default()).unwrap();
    for g in &report.groups {
        let w = g.wake.as_ref().unwrap_or_else(|| panic!("group {} has no wake-up latency", g.name));
        assert_eq!(w.samples, g.releases, "{}: one latency per release", g.name);
        assert!(w.p50_us > 0.0 && w.p50_us <= w.p99_us && w.p99_us <= w.p999_us && w.p999_us <= w.max_us, "{}: {w:?}", g.name);
    }
    let text = report.to_string();
    assert!(text.contains("wake-up") && text.contains("p99.9 us"), "{text}");
    println!("{text}");
}

#[test]
fn free_runs_and_lockstep_runs_have_no_planned_releases_to_be_late_for() {
    let mut p = program(GRAPH);
    let rt = RealTimeOptions { time_scale: None, ..Default::default() };
    let (report, _) = p.run_to_mcap(200, Some(&rt), &RunOptions::default()).unwrap();
    assert!(report.groups.iter().all(|g| g.wake.is_none()));
    assert!(!report.to_string().contains("wake-up"));
    let (report, _) = program(GRAPH).run_to_mcap(200, None, &RunOptions::default()).unwrap();
    assert!(report.groups.iter().all(|g| g.wake.is_none()));
}

#[test]
fn the_timing_goes_into_the_recordings_metadata() {
    let mut p = program(GRAPH);
    let rec = McapRecorder::new(std::io::Cursor::new(Vec::new()), &p.channels, p.base_rate_hz, &p.spec.to_ron()).unwrap();
    let rt = RealTimeOptions { time_scale: Some(1.0), ..Default::default() };
    let (report, rec) = p.run_realtime(100, Some(rec), &RunOptions::default(), &rt).unwrap();
    let mut rec = rec.unwrap();
    rec.add_metadata("gaitflow.realtime", &report.timing_metadata()).unwrap();
    let bytes = rec.finish().unwrap().into_inner();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let idx = summary.metadata_indexes.iter().find(|i| i.name == "gaitflow.realtime").expect("metadata index");
    let md = mcap::read::metadata(&bytes, idx).unwrap();
    assert_eq!(md.metadata["runner"], "real-time");
    let fast: serde_json::Value = serde_json::from_str(&md.metadata["group.fast"]).unwrap();
    assert_eq!(fast["releases"], 100);
    assert_eq!(fast["wake_samples"], 100);
    let p99 = fast["wake_p99_us"].as_f64().unwrap();
    assert_eq!(p99, report.groups[0].wake.as_ref().unwrap().p99_us);
    // The graph's metadata is still there and the messages read back.
    assert!(summary.metadata_indexes.iter().any(|i| i.name == "gaitflow"));
    assert!(gaitflow_framework::golden::Recording::from_mcap(&bytes).unwrap().channels.len() > 3);
}

#[test]
fn a_threaded_run_continues_in_lockstep_with_what_it_left_in_flight() {
    // Values sent across groups near the end of the threaded part (visible only after it)
    // must reach the lockstep part, as if one runner had done it all.
    let whole = program(GRAPH).run_to_mcap(300, None, &RunOptions::default()).unwrap().1;
    let mut p = program(GRAPH);
    let mut rec = McapRecorder::new(std::io::Cursor::new(Vec::new()), &p.channels, p.base_rate_hz, &p.spec.to_ron()).unwrap();
    p.run_lockstep(70, Some(&mut rec), &RunOptions::default()).unwrap();
    let rt = RealTimeOptions { time_scale: None, ..Default::default() };
    let (_, rec) = p.run_realtime(115, Some(rec), &RunOptions::default(), &rt).unwrap();
    let mut rec = rec.unwrap();
    p.run_lockstep(115, Some(&mut rec), &RunOptions::default()).unwrap();
    assert_same_mcap(&whole, &rec.finish().unwrap().into_inner());
}

/// A 1 kHz group and a 50 Hz group whose block takes 300 ms to prepare.
fn slow_start_graph(fail: bool) -> String {
    format!(
        r#"(
    rates: {{ "fast": 1000, "slow": 50 }},
    blocks: [
        (name: "src", kind: "TickOut", rate: "fast", params: (offset: 1.0)),
        (name: "bus", kind: "SlowStart", rate: "slow", params: (delay_ms: 300, fail: {fail})),
        (name: "g", kind: "Gain", rate: "fast", params: (k: 1.0)),
    ],
    wires: ["src.y -> g.u"],
    record: All,
)"#
    )
}

fn last(rec: &gaitflow_framework::golden::Recording, topic: &str) -> f64 {
    by_tick(rec, topic, 1000.0).last().unwrap_or_else(|| panic!("{topic} recorded")).1
}

#[test]
fn blocks_are_prepared_on_their_own_thread_before_the_release_clock_starts() {
    let mut p = program(&slow_start_graph(false));
    let rt = RealTimeOptions { time_scale: Some(1.0), ..Default::default() };
    let (report, bytes) = p.run_to_mcap(200, Some(&rt), &RunOptions::default()).unwrap();
    let rec = gaitflow_framework::golden::Recording::from_mcap(&bytes).unwrap();
    assert_eq!(last(&rec, "/bus/n"), 1.0, "prepared once");
    assert_eq!(last(&rec, "/bus/same_thread"), 1.0, "prepared on the thread of its rate group");
    // Had the clock started before the 300 ms preparation, the first ~300 releases of the
    // fast group would have woken ~300 ms late and been caught up back to back. Wall-clock
    // lateness is printed, not asserted (it depends on the machine).
    let fast = report.groups.iter().find(|g| g.name == "fast").unwrap();
    let w = fast.wake.as_ref().unwrap();
    println!("{report}\nfast group: latest wake-up {} µs (about 300 000 if the clock had not waited)", w.max_us);
    // A continued run prepares again (the block must do nothing if already prepared).
    let (_, bytes) = p.run_to_mcap(100, None, &RunOptions::default()).unwrap();
    let rec = gaitflow_framework::golden::Recording::from_mcap(&bytes).unwrap();
    assert_eq!(last(&rec, "/bus/n"), 2.0);
}

#[test]
fn a_failed_preparation_stops_either_runner_before_any_step_naming_the_block() {
    for rt in [
        None,
        Some(RealTimeOptions { time_scale: Some(1.0), ..Default::default() }),
        Some(RealTimeOptions { time_scale: None, ..Default::default() }),
    ] {
        let mut p = program(&slow_start_graph(true));
        let err = p.run_to_mcap(200, rt.as_ref(), &RunOptions::default()).unwrap_err();
        assert_eq!(
            err.to_string(),
            "block \"bus\" could not start: no device answered on the test link",
            "{}",
            if rt.is_some() { "threaded" } else { "lockstep" }
        );
    }
}

#[test]
fn a_block_following_an_external_clock_moves_the_release_clock_of_a_paced_run_only() {
    let graph = r#"(
    rates: { "fast": 1000, "slow": 50 },
    blocks: [
        (name: "f", kind: "Follower", rate: "fast", params: (error_us: 20.0)),
        (name: "src", kind: "TickOut", rate: "fast", params: (offset: 1.0)),
        (name: "g", kind: "Gain", rate: "slow", params: (k: 0.5)),
        (name: "back", kind: "Gain", rate: "fast", params: (k: 2.0)),
        (name: "f2", kind: "Follower", rate: "slow", params: (error_us: -500.0)),
    ],
    wires: ["src.y -> g.u", "g.y -> back.u"],
    record: All,
)"#;
    let rt = RealTimeOptions { time_scale: Some(1.0), ..Default::default() };
    let (report, paced) = program(graph).run_to_mcap(300, Some(&rt), &RunOptions::default()).unwrap();
    println!("{report}");
    // Every release 20 µs late against the clock: the release clock moves earlier by an
    // eighth of it per applied report. One group owns the clock (whichever reported first);
    // the other group's reports are ignored.
    let owners: Vec<_> = report.groups.iter().filter_map(|g| g.clock.map(|c| (g.name.clone(), c))).collect();
    assert_eq!(owners.len(), 1, "{owners:?}");
    let (owner, (n, offset_us)) = &owners[0];
    assert!(*n > 0);
    if owner == "fast" {
        assert!((offset_us + *n as f64 * 2.5).abs() < 0.01, "{offset_us} µs after {n} reports of +20 µs");
    } else {
        assert!((offset_us - *n as f64 * 62.5).abs() < 0.01, "{offset_us} µs after {n} reports of -500 µs");
    }
    assert!(report.to_string().contains("release clock followed group"));
    // Logical time is untouched: the recording is the lockstep run's, which ignores the reports.
    let (lockstep, bytes) = program(graph).run_to_mcap(300, None, &RunOptions::default()).unwrap();
    assert!(lockstep.groups.iter().all(|g| g.clock.is_none()));
    assert_same_mcap(&bytes, &paced);
    let free = RealTimeOptions { time_scale: None, ..Default::default() };
    let (report, _) = program(graph).run_to_mcap(300, Some(&free), &RunOptions::default()).unwrap();
    assert!(report.groups.iter().all(|g| g.clock.is_none()), "a free run has no release clock to move");
}
