//! Peer method of the footstep adaptation (issue 7, "Closed loop"): the classic capture-point
//! footstep heuristic (thesis (2.19)), graphs/ablation/capture_point.ron, against the
//! model-predictive Problem A (graphs/push_in_place_adapt.ron) and no adaptation
//! (graphs/ablation/adaptation_off.ron) on the same 20 N s push from behind (140 N peak,
//! half-sine 0.2244 s at 5.8 s, push_in_place_adapt.ron's header), seeds 1–8, 14 s.
//! Fall counts, times to fall and max |φ| are printed (`--nocapture`); asserted is only what
//! holds: the capture-point graph runs, modifies steps after the push, is deterministic, and
//! without a push walks in place as the plain stack does.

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
    let mut cp_modified = 0;
    for seed in 1..=8u64 {
        for (label, file) in variants {
            let v = run(file, &[PUSH_20NS.to_string(), format!("seed={seed}")], 14.0);
            eprintln!(
                "seed {seed} {label:15} fell at {:6.2} s, max |φx| {:.4}, |φy| {:.4} rad, modified steps {}",
                v.fell_at_s, v.max_inclination_rad[0], v.max_inclination_rad[1], v.modifications
            );
            if label == "capture_point" {
                // It must run through (no block error) and respond to the push with a step.
                cp_modified += usize::from(v.modifications > 0);
                assert!(v.summary.contains("adapt"), "{}", v.summary);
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
    assert_eq!(cp_modified, 8, "the capture-point stepper must modify steps after a 20 N s push with every seed");
}

#[test]
fn capture_point_peer_is_deterministic_and_quiet_without_a_push() {
    // Same graph, seed and push: byte-identical recordings (determinism contract).
    let sets = [PUSH_20NS.to_string(), "seed=3".to_string()];
    let a = run("ablation/capture_point.ron", &sets, 8.0);
    let b = run("ablation/capture_point.ron", &sets, 8.0);
    assert!(a.bytes == b.bytes, "two runs of the same graph and seed differ");
    // Undisturbed walking in place: the capture point of the small walking sway stays inside
    // the 1 cm count threshold most of the time; the robot must stay upright and the lean stay
    // as small as the plain stack's (walk_in_place: max |φx| 0.0020, |φy| 0.0069 rad,
    // tests/closed_loop.rs); asserted with the same 0.03 rad margin as tests/adaptation.rs.
    let calm = run("ablation/capture_point.ron", &["blocks.robot.params.pushes=[]".to_string()], 10.0);
    eprintln!(
        "capture_point, no push: fell at {:.2}, max |φ| [{:.4}, {:.4}] rad, modified steps {}\n{}",
        calm.fell_at_s, calm.max_inclination_rad[0], calm.max_inclination_rad[1], calm.modifications, calm.summary
    );
    assert!(calm.fell_at_s < 0.0, "{}", calm.summary);
    assert!(calm.max_inclination_rad.iter().all(|x| *x < 0.03), "{}", calm.summary);
}
