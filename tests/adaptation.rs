//! Closed loop with the model-predictive footstep adaptation (thesis chapter 6, Problem A):
//! graphs/push_in_place_adapt.ron against its ablation graphs/ablation/adaptation_off.ron
//! (= push_in_place.ron) on the same push and seed. The monitor summaries of both variants are
//! printed (`--nocapture`).

mod common;

use common::{Verdict, push, run, run_recording};

/// A run recording the adaptation's footstep modification and its running count.
fn run_adapt(name: &str, sets: &[String], seconds: f64) -> Verdict {
    run_recording(name, sets, seconds, &["adapt.modification", "adapt.modifications"])
}

/// The adaptation answers the push with a step change: at least one modified step from the
/// push to two steps after it (5.8-7.4 s), and a largest |ΔL_x| there of at least 2 mm and
/// ten times the largest before the push (1-5.8 s, walking undisturbed; measured, release:
/// ≈ 0.1 mm before; after 0.024 m for push_in_place_adapt at 20 N s, 0.004 m for the full
/// stack at 18.75 N s).
fn assert_step_response(what: &str, v: &Verdict) {
    let (before, after) = (v.max_step_change_between(1.0, 5.8)[0], v.max_step_change_between(5.8, 7.4)[0]);
    let n = v.modifications_between(5.8, 7.4);
    eprintln!("{what}: {n} modified steps in 5.8-7.4 s, max |ΔL_x| before the push {before:.4} m, after {after:.4} m");
    assert!(n >= 1, "{what}: no modified step after the push");
    assert!(after >= 0.002 && after >= 10.0 * before, "{what}: |ΔL_x| {after:.4} m after the push, {before:.4} m before");
}

fn print(name: &str, v: &Verdict) {
    eprintln!(
        "=== {name}: fell at {:.2} s, max |φx| {:.4}, |φy| {:.4} rad, CoG travel [{:+.3}, {:+.3}] m, {:.1}x real time (this build)\n{}",
        v.fell_at_s, v.max_inclination_rad[0], v.max_inclination_rad[1], v.distance_m[0], v.distance_m[1], v.real_time_factor, v.summary
    );
}

#[test]
fn footstep_adaptation_against_adaptation_off_on_a_20_ns_push() {
    // Thesis ch. 6 / 7.2 claim: the adaptation stabilises pushes the local control alone
    // cannot. Measured before this issue: 10 N s is survived without adaptation, 20 and 30 N s
    // topple it (tests/closed_loop.rs). Same push (20 N s from behind at 5.8 s), same seeds.
    //
    // What holds (release CLI, 14 s, seeds 1-8, pushes of 140.0 N and of push(20.0) =
    // 139.99967 N peak): see the scenario table of docs/results.md, which states the counts. Which seeds
    // stay upright flips with round-off-sized changes (a push 3e-6 N smaller keeps seed 3 up;
    // this test profile and the release build differ too), so what is asserted is the robust
    // part: adaptation_off falls with every seed, and the adapted stack stands or falls at
    // least 0.6 s later, after answering the push with a step change.
    let mut upright = 0;
    for seed in [1, 2, 3] {
        let sets = [push(20.0), format!("seed={seed}")];
        let off = run("ablation/adaptation_off.ron", &sets, 14.0);
        print(&format!("adaptation_off, 20 N s, seed {seed}"), &off);
        let on = run_adapt("push_in_place_adapt.ron", &sets, 14.0);
        print(&format!("push_in_place_adapt, 20 N s, seed {seed}"), &on);
        assert!(off.fell_at_s > 5.8, "adaptation_off survived 20 N s:\n{}", off.summary);
        assert!(
            on.fell_at_s < 0.0 || on.fell_at_s >= off.fell_at_s + 0.6,
            "seed {seed}: the adaptation did not delay the fall (adapted {:.3} s, adaptation_off {:.3} s)",
            on.fell_at_s,
            off.fell_at_s
        );
        // The adapted stack's response is a footstep modification.
        assert_step_response(&format!("push_in_place_adapt, seed {seed}"), &on);
        upright += usize::from(on.fell_at_s < 0.0);
    }
    eprintln!("20 N s: the adapted stack stayed upright for 14 s with {upright} of 3 seeds, adaptation_off with 0 of 3");
}

#[test]
fn footstep_adaptation_keeps_walking_in_place_and_survives_10_ns() {
    // Undisturbed walking in place with the adaptation running must stay as good as without
    // (walk_in_place: max |φx| 0.0020, |φy| 0.0069 rad, drift 0.03 m, tests/closed_loop.rs);
    // the 10 N s push of the main job is survived with and without adaptation.
    let calm = run("push_in_place_adapt.ron", &["blocks.robot.params.pushes=[]".to_string()], 14.0);
    print("push_in_place_adapt, no push", &calm);
    assert!(calm.fell_at_s < 0.0, "{}", calm.summary);
    assert!(calm.max_inclination_rad.iter().all(|x| *x < 0.03), "{}", calm.summary);
    assert!(calm.distance_m[0].hypot(calm.distance_m[1]) < 0.3, "{}", calm.summary);
    let ten = run("push_in_place_adapt.ron", &[push(10.0)], 14.0);
    print("push_in_place_adapt, 10 N s", &ten);
    assert!(ten.fell_at_s < 0.0, "{}", ten.summary);
    // 25 and 30 N s: printed, not asserted — measured (14 s runs): both topple the stack with
    // and without adaptation (30 N s: adaptation_off at 7.4 s, adapted at 10.1 s).
    for ns in [25.0, 30.0] {
        let v = run("push_in_place_adapt.ron", &[push(ns)], 14.0);
        print(&format!("push_in_place_adapt, {ns} N s"), &v);
    }
}

#[test]
fn the_full_stack_recovers_from_a_push_that_topples_adaptation_off() {
    // The closed-loop claim of the full stack (Problem A fed by the EKF,
    // graphs/push_in_place_full.ron): a push that makes adaptation_off fall, same push, same
    // seed. Measured (release CLI, 14 s, from behind at 5.8 s, seeds 1-8, main of 2026-12-25
    // with the heading-frame fixes, the servo's joint-speed limit and the support-plane ZMP):
    //   18.75 N s: adaptation_off falls 6 of 8 (seeds 3 and 4 stand), the full stack 0 of 8;
    //   18.9 and 19.0 N s: adaptation_off falls 8 of 8, the full stack 0 of 8;
    //   19.1 N s: the full stack falls 1 of 8 (seed 2), 19.15: 1 of 8 (seed 1), 19.25: 8 of 8.
    // The window is now about 0.2 N s wide (it was 1 N s on 2026-12-13, then at 18.5-19.5) and
    // this test sits in its middle. A change that moves either edge past 18.95 N s fails here on
    // purpose: the stack now takes a different push.
    for seed in [1, 2, 3, 4] {
        let sets = [push(18.95), format!("seed={seed}")];
        let off = run("ablation/adaptation_off.ron", &sets, 14.0);
        print(&format!("adaptation_off, 18.95 N s, seed {seed}"), &off);
        let full = run_adapt("push_in_place_full.ron", &sets, 14.0);
        print(&format!("push_in_place_full, 18.95 N s, seed {seed}"), &full);
        assert!(off.fell_at_s > 5.8, "seed {seed}: adaptation_off survived 18.95 N s:\n{}", off.summary);
        assert!(full.fell_at_s < 0.0, "seed {seed}: the full stack fell:\n{}", full.summary);
        assert_step_response(&format!("push_in_place_full, 18.95 N s, seed {seed}"), &full);
    }
}

/// RMSE of the predicted φ(t + horizon) against the simulated robot's measured φ then, over the
/// predictions of `topic` made in [5.8, 9.8) s whose horizon ends before the fall (if any) — in
/// the model convention φ = −φx (`plane` 0) resp. −φy (1). Returns (RMSE, count).
fn prediction_rmse(v: &Verdict, topic: &str, plane: usize) -> (f64, usize) {
    let phi = v.series("/robot/inclination_rad");
    let at = |t: f64| {
        let k = phi.partition_point(|(ts, _)| *ts < t - 1e-9);
        -phi[k.min(phi.len() - 1)].1[plane].as_f64().unwrap()
    };
    let end = if v.fell_at_s > 0.0 { v.fell_at_s - 0.05 } else { f64::INFINITY };
    let (mut n, mut se) = (0usize, 0.0f64);
    for (t, p) in v.series(topic) {
        if !(5.8..9.8).contains(&t) || p["valid"].as_bool() != Some(true) {
            continue;
        }
        let (horizon, fin) = (p["predicted_s"].as_f64().unwrap(), p["final_phi_rad"].as_f64().unwrap());
        if t + horizon > end {
            continue;
        }
        se += (fin - at(t + horizon)).powi(2);
        n += 1;
    }
    ((se / n.max(1) as f64).sqrt(), n)
}

#[test]
fn problem_a_prediction_against_the_simulated_robot_after_a_20_ns_push() {
    // graphs/diagnostics/prediction_vs_robot.ron: passive Predictor blocks (reduced model,
    // 0.8 s) on Problem A's state and plan, φ predicted at t + 0.8 s against the simulated
    // robot's measured φ then. They do not act, so all of them see the same run: `pred_x` with
    // the robot's sole (0.08 m heel, 0.16 m toe from the ankle), `pred_x_centred` with the
    // chapter-4 foot centred on the ankle, `pred_y` laterally.
    //
    // 1. The adapted run (20 N s from behind, seed 1): RMSE below 0.1 rad in each plane. Here
    //    the robot takes modified steps that the predictions (made with the ideal plan) do not
    //    know of, so this bounds the error but does not compare models. Measured (release):
    //    0.042 (robot's sole), 0.022 (centred), 0.024 rad (lateral). Before the sole was
    //    modelled the stack ran differently (it fell at 9.7 s): 0.054 / 0.068 rad on that run.
    // 2. The model against the robot on the plan the robot executes: the same graph with the
    //    adaptation's outputs switched off (no footstep change, no inclination compensation), so
    //    the ideal plan is what is walked; predictions up to the fall. Asserted: the robot's sole
    //    halves the sagittal RMSE at least. Measured: 20 N s from behind (falls 8.20 s) 0.050 vs
    //    0.147 rad; 15 N s from the front (falls 7.93 s) 0.040 vs 0.161 rad. Laterally the
    //    reduced model is poor once the robot falls sideways (15 N s to the left: 0.19 rad).
    let sets = [push(20.0), "seed=1".to_string()];
    let topics = ["pred_x.prediction", "pred_x_centred.prediction", "pred_y.prediction", "robot.inclination_rad"];
    let v = run_recording("diagnostics/prediction_vs_robot.ron", &sets, 10.6, &topics);
    for (topic, plane) in [("/pred_x/prediction", 0), ("/pred_x_centred/prediction", 0), ("/pred_y/prediction", 1)] {
        let (r, n) = prediction_rmse(&v, topic, plane);
        eprintln!("adapted, 20 N s from behind: {topic}: {n} predictions, RMSE of φ(t + 0.8 s) {r:.4} rad");
        assert!(n >= 190, "{topic}: only {n} valid predictions");
        assert!(r < 0.1, "{topic}: RMSE {r} rad");
    }
    let passive = [
        "blocks.adapt.params.optimize_sagittal=false".to_string(),
        "blocks.adapt.params.optimize_lateral=false".to_string(),
        "blocks.adapt.params.inclination_compensation=false".to_string(),
    ];
    let front = push(15.0).replace("direction_rad: 0.0", &format!("direction_rad: {}", std::f64::consts::PI));
    for (label, p) in [("20 N s from behind", push(20.0)), ("15 N s from the front", front)] {
        let sets: Vec<String> = [p, "seed=1".to_string()].into_iter().chain(passive.iter().cloned()).collect();
        let v = run_recording("diagnostics/prediction_vs_robot.ron", &sets, 10.6, &topics);
        let (sole, n) = prediction_rmse(&v, "/pred_x/prediction", 0);
        let (centred, _) = prediction_rmse(&v, "/pred_x_centred/prediction", 0);
        let (lateral, _) = prediction_rmse(&v, "/pred_y/prediction", 1);
        eprintln!(
            "ideal plan, {label} (fell at {:.3} s): {n} predictions, sagittal RMSE {sole:.4} rad (robot's sole) vs {centred:.4} rad (centred), lateral {lateral:.4} rad",
            v.fell_at_s
        );
        assert!(v.fell_at_s > 5.8, "{label}: the stack without adaptation should fall, so that the comparison covers a fall");
        assert!(n >= 20, "{label}: only {n} predictions before the fall");
        assert!(sole <= 0.5 * centred, "{label}: RMSE {sole} rad with the robot's sole vs {centred} rad centred");
    }
}

#[test]
fn the_prediction_score_block_agrees_with_the_offline_comparison() {
    // graphs/diagnostics/prediction_fit.ron turns the comparison above into wires
    // (`PredictionScore`), so that a sweep reports it and `gaitflow tune` can fit the models'
    // parameters. Its running RMSE must be the offline number of `prediction_rmse` on the same
    // recording: the same predictions, the same truth, the same fall margin.
    let window =
        ["blocks.score_x.params.to_s=Some(9.8)".to_string(), "blocks.score_y.params.to_s=Some(9.8)".to_string(), "seed=1".to_string()];
    let left = push(15.0).replace("direction_rad: 0.0", &format!("direction_rad: {}", std::f64::consts::FRAC_PI_2));
    let topics = ["pred_x.prediction", "pred_y.prediction", "robot.inclination_rad", "score_x.*", "score_y.*"];
    let v = run_recording("diagnostics/prediction_fit.ron", &[&window[..], &[left]].concat(), 10.6, &topics);
    for (plane, p, s) in [(0, "/pred_x/prediction", "score_x"), (1, "/pred_y/prediction", "score_y")] {
        let (offline, n) = prediction_rmse(&v, p, plane);
        let last = |port: &str| v.series(&format!("/{s}/{port}")).last().map(|(_, x)| (*x).clone()).unwrap();
        let (block, count) = (last("rmse_rad").as_f64().unwrap(), last("count").as_u64().unwrap());
        eprintln!(
            "15 N s to the left (fell at {:.3} s), {s}: block {block:.6} rad over {count}, offline {offline:.6} over {n}",
            v.fell_at_s
        );
        assert!(n >= 20, "{s}: only {n} predictions");
        assert_eq!(count as usize, n, "{s}: the block counted {count} predictions, the offline comparison {n}");
        assert!((block - offline).abs() < 1e-9, "{s}: block RMSE {block} vs offline {offline}");
    }
}
