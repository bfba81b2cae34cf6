//! Peer method of the footstep adaptation (a peer in the closed loop): the classic capture-point
//! footstep heuristic (thesis (2.19)), graphs/ablation/capture_point.ron, against the
//! model-predictive Problem A (graphs/push_in_place_adapt.ron) and no adaptation
//! (graphs/ablation/adaptation_off.ron) on the same 20 N s push from behind (140 N peak,
//! half-sine 0.2244 s at 5.8 s, push_in_place_adapt.ron's header), seeds 1–8, 14 s.
//! Fall counts, times to fall and max |φ| are printed (`--nocapture`). Asserted, through the
//! recorded monitor and footstep-modification signals: adaptation_off falls with every seed
//! and the capture-point stepper stands with every seed (docs/results.md, scenario table); the
//! capture point answers the push with a step change several times larger than any it makes
//! while walking undisturbed (counted from the push on); it is deterministic; and without a
//! push it walks in place as the plain stack does, its step changes staying small.

mod common;

use common::{Verdict, run_recording};

/// 20 N s = 140 N peak of the 0.2244 s half-sine (push_in_place_adapt.ron header).
const PUSH_20NS: &str = "blocks.robot.params.pushes=[(start_s: 5.8, duration_s: 0.2244, peak_force_n: 140.0, direction_rad: 0.0, height_m: 1.2, profile: HalfSine)]";

fn run(name: &str, sets: &[String], seconds: f64) -> Verdict {
    run_recording(name, sets, seconds, &["adapt.modification", "adapt.modifications"])
}

#[test]
fn capture_point_peer_against_problem_a_and_adaptation_off_on_a_20_ns_push() {
    let variants = [
        ("adaptation_off", "ablation/adaptation_off.ron"),
        ("capture_point", "ablation/capture_point.ron"),
        ("problem_a", "push_in_place_adapt.ron"),
    ];
    let mut table = Vec::new();
    // Step changes of the capture point: largest |ΔL_x| published from the push to two steps
    // after it (5.8-7.4 s), and before the push (1-5.8 s, walking undisturbed).
    let mut cp_response = Vec::new();
    for seed in 1..=8u64 {
        for (label, file) in variants {
            let v = if label == "adaptation_off" {
                common::run(file, &[PUSH_20NS.to_string(), format!("seed={seed}")], 14.0)
            } else {
                run(file, &[PUSH_20NS.to_string(), format!("seed={seed}")], 14.0)
            };
            // adaptation_off has no adaptation: no step changes.
            let adapts = label != "adaptation_off";
            let (after, before) =
                if adapts { (v.max_step_change_between(5.8, 7.4), v.max_step_change_between(1.0, 5.8)) } else { ([0.0; 2], [0.0; 2]) };
            let n = if adapts { v.modifications_between(5.8, 7.4) } else { 0 };
            eprintln!(
                "seed {seed} {label:15} fell at {:6.2} s, max |φx| {:.4}, |φy| {:.4} rad, modified steps {} ({} in 5.8-7.4 s), max |ΔL_x| before the push {:.4} m, after {:.4} m",
                v.fell_at_s, v.max_inclination_rad[0], v.max_inclination_rad[1], v.modifications, n, before[0], after[0]
            );
            if label == "capture_point" {
                cp_response.push((seed, before[0], after[0], n));
            }
            table.push((label, seed, v.fell_at_s, v.max_inclination_rad));
        }
    }
    eprintln!("\nvariant          falls/8  mean time to fall (fallen runs)  max |φx| (median)  upright");
    for (label, _) in variants {
        let rows: Vec<_> = table.iter().filter(|r| r.0 == label).collect();
        let fell: Vec<f64> = rows.iter().filter(|r| r.2 >= 0.0).map(|r| r.2).collect();
        let mut phix: Vec<f64> = rows.iter().map(|r| r.3[0]).collect();
        phix.sort_by(f64::total_cmp);
        let mean = if fell.is_empty() { f64::NAN } else { fell.iter().sum::<f64>() / fell.len() as f64 };
        let upright: Vec<u64> = rows.iter().filter(|r| r.2 < 0.0).map(|r| r.1).collect();
        eprintln!("{label:15}  {:>3}/8    {mean:6.2} s                          {:.4} rad         seeds {upright:?}", fell.len(), phix[3]);
    }
    let falls = |label: &str| table.iter().filter(|r| r.0 == label && r.2 >= 0.0).count();
    assert_eq!(falls("adaptation_off"), 8, "adaptation_off must fall on 20 N s with every seed");
    assert_eq!(falls("capture_point"), 0, "the capture-point stepper must stand 20 N s with every seed");
    for (seed, before, after, count) in cp_response {
        // The push is answered by a step change, counted from the push on, well beyond the
        // walking sway's (measured, release: 0.085 m after, 0.0077 m before).
        assert!(count >= 1, "seed {seed}: no modified step in 5.8-7.4 s");
        assert!(after >= 0.05 && after >= 5.0 * before, "seed {seed}: |ΔL_x| {after:.4} m after the push, {before:.4} m before");
    }
}

#[test]
fn capture_point_peer_is_deterministic_and_quiet_without_a_push() {
    // Same graph, seed and push: byte-identical recordings (determinism contract).
    let sets = [PUSH_20NS.to_string(), "seed=3".to_string()];
    let a = run("ablation/capture_point.ron", &sets, 8.0);
    let b = run("ablation/capture_point.ron", &sets, 8.0);
    assert!(a.bytes == b.bytes, "two runs of the same graph and seed differ");
    // Undisturbed walking in place: the robot stays upright, the lean as small as the plain
    // stack's (walk_in_place: max |φx| 0.0020, |φy| 0.0069 rad, tests/closed_loop.rs; the same
    // 0.03 rad margin as tests/adaptation.rs), and the step changes stay small: the capture
    // point of the walking sway crosses the 1 cm count threshold now and then (counted, not
    // zero), but no step moves by 2 cm (measured, release: |ΔL_x| 0.0077 m, |ΔL_y| 0.0154 m;
    // after a 20 N s push 0.085 m).
    let calm = run("ablation/capture_point.ron", &["blocks.robot.params.pushes=[]".to_string()], 10.0);
    let dl = calm.max_step_change_between(0.0, 10.0);
    eprintln!(
        "capture_point, no push: fell at {:.2}, max |φ| [{:.4}, {:.4}] rad, modified steps {}, max |ΔL| [{:.4}, {:.4}] m\n{}",
        calm.fell_at_s, calm.max_inclination_rad[0], calm.max_inclination_rad[1], calm.modifications, dl[0], dl[1], calm.summary
    );
    assert!(calm.fell_at_s < 0.0, "{}", calm.summary);
    assert!(calm.max_inclination_rad.iter().all(|x| *x < 0.03), "{}", calm.summary);
    assert!(dl.iter().all(|x| *x < 0.02), "step changes without a push: {dl:?} m");
}

/// The DCM step-adjustment peer (graphs/ablation/dcm_stepper.ron: the full stack, EKF-fed,
/// with `DcmStepper` in place of Problem A) on the same 20 N s push from behind, seeds 1-4:
/// adaptation_off falls with every seed; the peer, with its earlier touch-down realised by
/// `FootTrajectoryModifier`, stands with three of four (measured: seed 2 falls at 9.45 s),
/// answers the push with a step change at its 0.3 m bound — larger than the 0.10-0.17 m it
/// already makes to undisturbed steps without a CoP margin — and advances the touch-down.
#[test]
fn dcm_stepper_peer_stands_a_20_ns_push_that_topples_adaptation_off() {
    let mut table = Vec::new();
    for seed in 1..=4u64 {
        let sets = [PUSH_20NS.to_string(), format!("seed={seed}")];
        let off = common::run("ablation/adaptation_off.ron", &sets, 14.0);
        let dcm = run("ablation/dcm_stepper.ron", &sets, 14.0);
        let after = dcm.max_step_change_between(5.8, 7.4);
        let before = dcm.max_step_change_between(1.0, 5.8);
        let advance = dcm
            .series("/adapt/modification")
            .iter()
            .filter(|(t, v)| *t >= 5.8 && *t < 7.4 && v["valid"].as_bool() == Some(true))
            .map(|(_, v)| v["touch_down_advance_s"].as_f64().unwrap_or(f64::NAN))
            .fold(0.0f64, f64::max);
        eprintln!(
            "seed {seed}: adaptation_off fell at {:.2} s; dcm_stepper fell at {:.2} s, max |φ| [{:.4}, {:.4}] rad, max |ΔL_x| before {:.4} m, after {:.4} m, max advance after {:.3} s\n{}",
            off.fell_at_s, dcm.fell_at_s, dcm.max_inclination_rad[0], dcm.max_inclination_rad[1], before[0], after[0], advance, dcm.summary
        );
        table.push((seed, off.fell_at_s, dcm.fell_at_s, before[0], after[0], advance));
    }
    let stood = table.iter().filter(|r| r.2 < 0.0).count();
    assert!(stood >= 3, "the DCM stepper must stand 20 N s with at least 3 of 4 seeds: {table:?}");
    for (seed, off, _, before, after, advance) in table {
        assert!(off >= 0.0, "seed {seed}: adaptation_off must fall on 20 N s");
        assert!(after >= 0.2 && after > 1.5 * before, "seed {seed}: |ΔL_x| {after:.4} m after the push, {before:.4} m before");
        assert!(advance.is_finite() && advance > 0.0, "seed {seed}: no touch-down advance after the push ({advance})");
    }
}
