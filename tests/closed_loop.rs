//! Closed-loop acceptance of the walking controller on the simulated robot (the simulator
//! issue): the shipped scenario graphs run to the end and the `WalkingMonitor` verdict (from
//! the simulator's ground truth) is checked. Numbers measured when these thresholds were set
//! are quoted next to each; the thresholds leave room for harmless numerical changes but fail
//! on a fall or a markedly worse gait.

use gaitflow_framework::golden::Recording;
use gaitflow_framework::{RealTimeOptions, RunOptions, build, load_file};
use std::path::Path;

struct Verdict {
    fell_at_s: f64,
    max_inclination_rad: [f64; 2],
    distance_m: [f64; 2],
    summary: String,
}

fn graph(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs").join(name)
}

/// Runs a shipped graph (with `--set` overrides) recording only the monitor, returns its last
/// outputs.
fn run(name: &str, sets: &[&str]) -> Verdict {
    let mut sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    sets.push("record=Only([\"monitor.*\"])".into());
    let spec = load_file(&graph(name), &sets).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.default_ticks(10.0);
    let (report, bytes) = p.run_to_mcap(ticks, None, &RunOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
    let rec = Recording::from_mcap(&bytes).unwrap();
    let last = |topic: &str| rec.series(topic).and_then(|s| s.last().map(|(_, v)| (*v).clone())).unwrap_or_else(|| panic!("no {topic}"));
    let pair = |v: serde_json::Value| [v[0].as_f64().unwrap(), v[1].as_f64().unwrap()];
    Verdict {
        fell_at_s: last("/monitor/fell_at_s").as_f64().unwrap(),
        max_inclination_rad: pair(last("/monitor/max_inclination_rad")),
        distance_m: pair(last("/monitor/distance_m")),
        summary: report.summaries.iter().map(|(b, s)| format!("{b}:\n{s}")).collect::<Vec<_>>().join("\n"),
    }
}

fn upright(v: &Verdict, max_incl: f64) {
    assert!(v.fell_at_s < 0.0, "the robot fell:\n{}", v.summary);
    assert!(v.max_inclination_rad.iter().all(|x| *x < max_incl), "inclination beyond {max_incl} rad:\n{}", v.summary);
}

#[test]
fn walks_in_place_for_60_s() {
    // Measured: max |φx| 0.0020, |φy| 0.0069 rad; CoG drift 0.03 m.
    let v = run("walk_in_place.ron", &["duration_s=62.0"]);
    upright(&v, 0.03);
    assert!(v.distance_m[0].hypot(v.distance_m[1]) < 0.3, "{}", v.summary);
}

#[test]
fn walks_forward_4_5_m() {
    // Measured: 4.80 m, max |φx| 0.0033, |φy| 0.0046 rad.
    let v = run("walk_forward.ron", &[]);
    upright(&v, 0.03);
    assert!(v.distance_m[0] >= 4.5, "{}", v.summary);
    assert!(v.distance_m[1].abs() < 0.2, "{}", v.summary);
}

#[test]
fn walks_forward_with_a_5_percent_mass_error() {
    let v = run("mass_error.ron", &[]);
    upright(&v, 0.03);
    assert!(v.distance_m[0] >= 4.5, "{}", v.summary);
}

#[test]
fn steps_onto_an_unknown_board() {
    // Measured: no fall, max |φx| 0.008 rad, 4.7 m walked (onto the 0.04 m board at 1.25 m).
    let v = run("board.ron", &[]);
    upright(&v, 0.05);
    assert!(v.distance_m[0] >= 4.0, "{}", v.summary);
}

#[test]
fn walks_over_mild_rough_ground() {
    let v = run("rough_terrain.ron", &[]);
    upright(&v, 0.05);
    assert!(v.distance_m[0] >= 4.0, "{}", v.summary);
}

#[test]
fn stands_through_a_10_ns_push_and_falls_from_a_30_ns_one() {
    // Measured: 10 N s from behind (70 N half-sine): max |φx| 0.015 rad.
    let v = run("push_in_place.ron", &[]);
    upright(&v, 0.05);
    let big = run(
        "push_in_place.ron",
        &[
            "blocks.robot.params.pushes=[(start_s: 5.8, duration_s: 0.2244, peak_force_n: 210.0, direction_rad: 0.0, height_m: 1.2, profile: HalfSine)]",
        ],
    );
    assert!(big.fell_at_s > 5.8, "a 30 N s push did not topple the robot:\n{}", big.summary);
}

#[test]
fn closed_loop_recordings_are_byte_identical_lockstep_and_threaded() {
    let spec = || load_file(&graph("push_in_place.ron"), &["duration_s=2.0".to_string()]).unwrap_or_else(|e| panic!("{e}"));
    let reg = gaitflow::registry();
    let mut a = build(spec(), &reg).unwrap();
    let ticks = a.default_ticks(2.0);
    let (_, first) = a.run_to_mcap(ticks, None, &RunOptions::default()).unwrap();
    let mut b = build(spec(), &reg).unwrap();
    let (_, second) = b.run_to_mcap(ticks, None, &RunOptions::default()).unwrap();
    assert!(first == second, "two lockstep runs differ");
    let mut c = build(spec(), &reg).unwrap();
    let rt = RealTimeOptions { time_scale: None, ..Default::default() };
    let (_, threaded) = c.run_to_mcap(ticks, Some(&rt), &RunOptions::default()).unwrap();
    assert!(first == threaded, "the threaded run differs from the lockstep run");
    // And a reset program reproduces its first run.
    a.reset();
    let (_, again) = a.run_to_mcap(ticks, None, &RunOptions::default()).unwrap();
    assert!(first == again, "a reset program does not reproduce its run");
    // Every link pose is there for Foxglove.
    let rec = Recording::from_mcap(&first).unwrap();
    assert_eq!(rec.channels["/tf/transforms"].0, "foxglove.FrameTransforms");
}

#[test]
fn feedforward_learning_reproduces_the_hip_flexion_gain() {
    // Thesis 3.3.3 / Figure 3.12: best k_rl = 1.3 for the hip flexion, tracking error −90 %.
    // Measured: k_rl 1.2 (both hips), RMS error −92 % (left), −91 % (right).
    let spec =
        load_file(&graph("ablation/feedforward_learning.ron"), &["record=Only([\"ff.*\"])".to_string()]).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &gaitflow::registry()).unwrap();
    let ticks = p.default_ticks(45.0);
    let (_, bytes) = p.run_to_mcap(ticks, None, &RunOptions::default()).unwrap();
    let rec = Recording::from_mcap(&bytes).unwrap();
    let vec24 = |v: &serde_json::Value| -> Vec<f64> { v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
    let k = vec24(rec.series("/ff/k_rl").unwrap().last().unwrap().1);
    let learning = rec.series("/ff/learning").unwrap().last().unwrap().1.as_bool().unwrap();
    assert!(!learning, "the policy did not finish in 45 s");
    // Trial costs: the cost output changes once per completed trial.
    let mut trials: Vec<Vec<f64>> = Vec::new();
    for (_, v) in rec.series("/ff/cost").unwrap() {
        let c = vec24(v);
        if c.iter().any(|x| *x > 0.0) && trials.last() != Some(&c) {
            trials.push(c);
        }
    }
    assert!(trials.len() >= 10, "only {} trials", trials.len());
    let names = gaitflow_blocks::local::LOLA_JOINTS;
    let mut table = String::from("joint             k_rl   cost(k=0)  best cost  reduction\n");
    for (i, n) in names.iter().enumerate() {
        let first = trials[0][i];
        let best = trials.iter().map(|t| t[i]).fold(f64::INFINITY, f64::min);
        table += &format!("{n:<16} {:>5.2} {first:>10.5} {best:>10.5} {:>9.1} %\n", k[i], 100.0 * (1.0 - best / first));
    }
    eprintln!("{table}");
    for hip in ["l_hip_flex", "r_hip_flex"] {
        let i = names.iter().position(|n| *n == hip).unwrap();
        let first = trials[0][i];
        let best = trials.iter().map(|t| t[i]).fold(f64::INFINITY, f64::min);
        assert!((1.0..=1.6).contains(&k[i]), "{hip}: k_rl = {}\n{table}", k[i]);
        assert!(best <= 0.2 * first, "{hip}: error reduced by only {:.0} %\n{table}", 100.0 * (1.0 - best / first));
    }
}
