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
fn walks_over_5_mm_rough_ground_and_falls_on_10_mm() {
    // docs/results.md, scenario table: the ±5 mm height field of rough_terrain.ron is walked through,
    // the same field at ±1 cm topples the local control alone (the graph's header).
    let v = run("rough_terrain.ron", &[]);
    upright(&v, 0.05);
    assert!(v.distance_m[0] >= 4.0, "{}", v.summary);
    let rough = run(
        "rough_terrain.ron",
        &["blocks.robot.params.terrain=[Rough(seed: 7, extent: (1.0, 4.0, -0.6, 0.6), cell_m: 0.1, amplitude_m: 0.01)]"],
    );
    assert!(rough.fell_at_s > 0.0, "±1 cm rough ground did not topple the robot:\n{}", rough.summary);
}

#[test]
fn stands_through_a_10_ns_push_and_falls_from_a_20_ns_one() {
    // docs/results.md, scenario table: 10 N s from behind (70 N half-sine) stands, max |φx| 0.015 rad
    // (measured 0.0162, release CLI); 20 N s (140 N) falls (measured 8.16-8.20 s, seeds 1-8,
    // tests/adaptation.rs runs more seeds).
    let v = run("push_in_place.ron", &[]);
    upright(&v, 0.025);
    let big = run(
        "push_in_place.ron",
        &[
            "blocks.robot.params.pushes=[(start_s: 5.8, duration_s: 0.2244, peak_force_n: 140.0, direction_rad: 0.0, height_m: 1.2, profile: HalfSine)]",
        ],
    );
    assert!(big.fell_at_s > 5.8, "a 20 N s push did not topple the robot:\n{}", big.summary);
}

/// Records `name` for `seconds` (overrides `sets`) in lockstep and threaded (the real-time
/// runner free-running: one thread per rate group, no sleeping), returns both MCAP files.
fn lockstep_and_threaded(name: &str, sets: &[&str], seconds: f64) -> (Vec<u8>, Vec<u8>) {
    let mut sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    sets.push(format!("duration_s={seconds}"));
    let spec = || load_file(&graph(name), &sets).unwrap_or_else(|e| panic!("{e}"));
    let reg = gaitflow::registry();
    let lockstep = {
        let mut p = build(spec(), &reg).unwrap_or_else(|e| panic!("{e}"));
        let ticks = p.default_ticks(seconds);
        p.run_to_mcap(ticks, None, &RunOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}")).1
    };
    let threaded = {
        let mut p = build(spec(), &reg).unwrap_or_else(|e| panic!("{e}"));
        let ticks = p.default_ticks(seconds);
        let rt = RealTimeOptions { time_scale: None, ..Default::default() };
        p.run_to_mcap(ticks, Some(&rt), &RunOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}")).1
    };
    (lockstep, threaded)
}

/// The first channel whose messages differ between two recordings (for the failure message).
fn first_difference(a: &[u8], b: &[u8]) -> String {
    let (ra, rb) = (Recording::from_mcap(a).unwrap(), Recording::from_mcap(b).unwrap());
    gaitflow_framework::golden::compare(&ra, &rb, 0.0).map_or("no message differs (metadata or layout only)".into(), |m| m.to_string())
}

#[test]
fn the_full_stack_is_byte_identical_lockstep_and_threaded_across_the_push() {
    // push_in_place_full.ron: 1 kHz local control and simulator, the 50 Hz footstep
    // optimiser (Problem A) with the EKF as its state source, the 50 Hz viz group; 7 s cover
    // the release, walking, the push at 5.8-6.02 s and the first recovery step. Every wire
    // recorded.
    let (lockstep, threaded) = lockstep_and_threaded("push_in_place_full.ron", &["record=All"], 7.0);
    let rec = Recording::from_mcap(&lockstep).unwrap();
    let push = rec.series("/robot/push_force_n").expect("push force recorded");
    assert!(push.iter().any(|(t, f)| *t > 5.8 && f[0].as_f64().unwrap() > 60.0), "the run does not reach the push");
    assert!(rec.series("/adapt/modification").is_some_and(|s| s.len() >= 300), "the 50 Hz optimiser is not recorded");
    assert!(lockstep == threaded, "the threaded run differs from the lockstep run: {}", first_difference(&lockstep, &threaded));
}

#[test]
fn the_hil_graph_is_byte_identical_lockstep_and_threaded() {
    // graphs/hil_virtual.ron: EtherCAT drives through ethercrab and the virtual segment, the
    // CAN gateway and sensor decoders; 2 s with every wire recorded. A bus name of this test's
    // own (the in-memory CAN bus is process-wide); the two runs do not overlap.
    let bus = "transport=InMemory(name: \"closed_loop_hil_rt\")";
    let sets: Vec<String> = ["gateway", "imu", "feet"].iter().map(|b| format!("blocks.{b}.params.{bus}")).collect();
    let mut sets: Vec<&str> = sets.iter().map(|s| s.as_str()).collect();
    sets.push("record=All");
    let (lockstep, threaded) = lockstep_and_threaded("hil_virtual.ron", &sets, 2.0);
    let rec = Recording::from_mcap(&lockstep).unwrap();
    // The bus block runs in its own 4 kHz group: one recorded sample per bus cycle.
    assert!(rec.series("/drives/theta").is_some_and(|s| s.len() == 8000), "the drives are not recorded every bus cycle");
    assert!(lockstep == threaded, "the threaded HIL run differs from the lockstep run: {}", first_difference(&lockstep, &threaded));
}

#[test]
fn a_reset_program_reproduces_its_run_and_every_link_pose_is_recorded() {
    let spec = || load_file(&graph("push_in_place.ron"), &["duration_s=2.0".to_string()]).unwrap_or_else(|e| panic!("{e}"));
    let reg = gaitflow::registry();
    let mut a = build(spec(), &reg).unwrap();
    let ticks = a.default_ticks(2.0);
    let (_, first) = a.run_to_mcap(ticks, None, &RunOptions::default()).unwrap();
    let mut b = build(spec(), &reg).unwrap();
    let (_, second) = b.run_to_mcap(ticks, None, &RunOptions::default()).unwrap();
    assert!(first == second, "two lockstep runs differ");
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
