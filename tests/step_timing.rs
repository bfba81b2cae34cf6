//! Closed loop with the step-timing adaptation of Problem A (FootstepOptimizer `step_timing`):
//! the lateral push in place of docs/robustness.md, class 1 (20 N s towards −y, 140 N half-sine
//! at 1.2 m from 5.8 s, graphs/push_in_place_full.ron), with and without it. Summaries are
//! printed (`--nocapture`).

mod common;

use common::{Verdict, run_recording};

const LATERAL_PUSH: &str = "blocks.robot.params.pushes=[(start_s: 5.8, duration_s: 0.2244, peak_force_n: 140.0, direction_rad: -1.5708, height_m: 1.2, profile: HalfSine)]";

fn run(step_timing: bool) -> Verdict {
    let sets = [LATERAL_PUSH.to_string(), format!("blocks.adapt.params.step_timing={step_timing}")];
    run_recording("push_in_place_full.ron", &sets, 9.0, &["adapt.modification", "fsm.touch_down"])
}

/// `(time, advance, step, dl_y)` of every solve.
fn advances(v: &Verdict) -> Vec<(f64, f64, u64, f64)> {
    v.series("/adapt/modification")
        .into_iter()
        .map(|(t, m)| {
            (
                t,
                m["touch_down_advance_s"].as_f64().unwrap_or(f64::NAN),
                m["step_index"].as_u64().unwrap_or(0),
                m["dl_m"][1].as_f64().unwrap_or(0.0),
            )
        })
        .collect()
}

#[test]
fn a_lateral_push_in_place_makes_problem_a_advance_the_touch_down() {
    let off = run(false);
    let on = run(true);
    for (n, v) in [("planned timing", &off), ("step timing", &on)] {
        eprintln!(
            "=== {n}: fell at {:.2} s, max |φx| {:.4}, |φy| {:.4} rad",
            v.fell_at_s, v.max_inclination_rad[0], v.max_inclination_rad[1]
        );
    }
    let adv = advances(&on);
    assert!(adv.iter().all(|a| a.1.is_finite() && a.1 >= 0.0), "a NaN or negative advance");
    // Walking undisturbed the planned timing is kept (τ costs and gains nothing).
    let before = adv.iter().filter(|a| a.0 < 5.8).map(|a| a.1).fold(0.0, f64::max);
    assert_eq!(before, 0.0, "an advance before the push");
    assert!(advances(&off).iter().all(|a| a.1 == 0.0), "an advance with step_timing off");
    // After the push Problem A advances a touch-down …
    let after: Vec<_> = adv.iter().filter(|a| a.0 >= 5.8 && a.0 < 7.5 && a.1 > 0.0).collect();
    for a in &after {
        eprintln!("t = {:.2} s: step {} advance {:.3} s, ΔL_y {:+.3} m", a.0, a.2, a.1, a.3);
    }
    assert!(!after.is_empty(), "no advance after the lateral push");
    // Whether the step it was chosen for is started by an early contact (the modifier lands
    // the foot at t1') is reported, not asserted: on this push it is not — the inclination
    // compensation (6.31) raises the swing foot by up to its 0.05 m limit while the body
    // rolls, and the foot makes contact after the planned touch-down (docs/robustness.md,
    // "Step timing").
    let early: Vec<(f64, u64)> = on
        .series("/fsm/touch_down")
        .into_iter()
        .filter(|(_, e)| e["early_contact"].as_bool() == Some(true))
        .map(|(t, e)| (t, e["index"].as_u64().unwrap_or(0)))
        .collect();
    eprintln!("early touch-downs after the push: {:?}", early.iter().filter(|e| e.0 >= 5.8).collect::<Vec<_>>());
    let landed_early = after.iter().any(|a| early.iter().any(|e| e.1 == a.2 && e.0 >= 5.8));
    eprintln!("an advanced step landed early: {landed_early}");
    // The advance of a step never shrinks once taken (commitment, FootstepOptimizer doc).
    for pair in adv.windows(2) {
        if pair[0].2 == pair[1].2 && pair[0].1 > 0.0 {
            assert!(pair[1].1 >= pair[0].1 - 1e-9, "the advance of step {} shrank: {pair:?}", pair[0].2);
        }
    }
    eprintln!(
        "verdict: step timing {} (fell at {:.2} s), planned timing {} (fell at {:.2} s)",
        if on.fell_at_s < 0.0 { "survives" } else { "falls" },
        on.fell_at_s,
        if off.fell_at_s < 0.0 { "survives" } else { "falls" },
        off.fell_at_s
    );
}
