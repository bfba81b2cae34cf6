//! Closed loop with the model-predictive CoG and footstep adaptation (thesis 6.5, Problem B):
//! graphs/push_in_place_cog.ron (Algorithm 3 with the Newton parameter update, and its p-free
//! variant `cog.parameter: Fixed`) against graphs/ablation/adaptation_off.ron on the same
//! 20 N s push and seeds. The table (fell, time of the fall, max |φ| after the push, how it
//! fell) is printed (`--nocapture`).
//!
//! Asserted through the recorded signals (docs/results.md, scenario table, push_in_place_cog.ron):
//! adaptation_off falls sagittally; Problem B with the Newton update (the graph's default)
//! holds the sagittal tilt after the push (|φx| <= 0.06 rad until a fall), falls — if at all —
//! at least 0.6 s later than adaptation_off, and then sideways; its optimiser ran at every
//! 50 Hz release after the push (cost evaluations > 0) and neither block reported a fault or
//! a non-finite value before the fall. The p-free variant is printed and checked only for
//! running cleanly: with it the robot falls 0.53-1.03 s after adaptation_off (release CLI,
//! seeds 1-8, 140.0 N and 139.99967 N), sagittally in 5 of 16 runs (max |φx| up to 0.7 rad):
//! the Newton update of p is what holds the sagittal tilt.

mod common;

use common::{Verdict, push, run_recording};

const RECORD: [&str; 4] = ["robot.true_inclination_rad", "cog_mpc.evaluations", "cog_mpc.fault", "cogmod.fault"];

/// What a run shows after the push (from 5.8 s) up to its fall (or its end).
struct Response {
    /// max |φx|, |φy| (true inclination) from 5.8 s until the fall, rad.
    max_after_push: [f64; 2],
    /// |φx|, |φy| at the fall (zeros if upright).
    at_fall: [f64; 2],
    /// Every true inclination sample until the fall is finite.
    finite: bool,
    /// 50 Hz releases after 5.8 s before the fall, and those with cost evaluations > 0.
    calls: usize,
    calls_evaluating: usize,
    /// Ticks with a fault flag up before the fall: `[cog_mpc, cogmod]`.
    faults: [usize; 2],
}

fn response(v: &Verdict) -> Response {
    let end = if v.fell_at_s >= 0.0 { v.fell_at_s } else { f64::INFINITY };
    let mut r = Response { max_after_push: [0.0; 2], at_fall: [0.0; 2], finite: true, calls: 0, calls_evaluating: 0, faults: [0; 2] };
    for (t, x) in v.series("/robot/true_inclination_rad") {
        let p = [x[0].as_f64().unwrap_or(f64::NAN), x[1].as_f64().unwrap_or(f64::NAN)];
        if t > end {
            break;
        }
        r.finite &= p.iter().all(|x| x.is_finite());
        if t >= 5.8 {
            for (m, x) in r.max_after_push.iter_mut().zip(p) {
                *m = m.max(x.abs());
            }
        }
        r.at_fall = [p[0].abs(), p[1].abs()];
    }
    if v.fell_at_s < 0.0 {
        r.at_fall = [0.0; 2];
    }
    for (t, e) in v.series("/cog_mpc/evaluations") {
        if t >= 5.8 && t < end {
            r.calls += 1;
            r.calls_evaluating += usize::from(e.as_u64().unwrap_or(0) > 0);
        }
    }
    for (i, topic) in ["/cog_mpc/fault", "/cogmod/fault"].into_iter().enumerate() {
        r.faults[i] = v.series(topic).iter().filter(|(t, f)| *t < end && f.as_bool() != Some(false)).count();
    }
    r
}

fn row(variant: &str, seed: u64, v: &Verdict, r: Option<&Response>) -> String {
    let fell = if v.fell_at_s >= 0.0 { format!("yes  {:6.2}", v.fell_at_s) } else { "no        ".to_string() };
    let extra = r.map_or(String::new(), |r| {
        format!(
            "  after push max |φx| {:.4} |φy| {:.4}; at fall |φx| {:.3} |φy| {:.3}; calls {}/{} evaluating; faults {:?}",
            r.max_after_push[0], r.max_after_push[1], r.at_fall[0], r.at_fall[1], r.calls_evaluating, r.calls, r.faults
        )
    });
    format!("{variant:<28} {seed:4}  {fell}  {:5.1}x{extra}", v.real_time_factor)
}

#[test]
fn cog_adaptation_against_adaptation_off_on_a_20_ns_push() {
    let seconds = 14.0;
    let mut table = vec!["variant                      seed  fell  at s   speed (this build)".to_string()];
    for seed in [1u64, 2, 3, 4] {
        let sets = [push(20.0), format!("seed={seed}")];
        let off = run_recording("ablation/adaptation_off.ron", &sets, seconds, &["robot.true_inclination_rad"]);
        let newton = run_recording("push_in_place_cog.ron", &sets, seconds, &RECORD);
        let mut fixed_sets = sets.to_vec();
        fixed_sets.push("blocks.cog_mpc.params.cog.parameter=Fixed".into());
        let fixed = run_recording("push_in_place_cog.ron", &fixed_sets, seconds, &RECORD);
        let (rn, rf) = (response(&newton), response(&fixed));
        table.push(row("adaptation_off", seed, &off, None));
        table.push(row("cog, Algorithm 3 (Newton p)", seed, &newton, Some(&rn)));
        table.push(row("cog, p fixed (6.47)", seed, &fixed, Some(&rf)));
        eprintln!("{}", table[table.len() - 3..].join("\n"));

        // The ablation falls on this push, forwards (tests/adaptation.rs: 8 of 8 seeds at 8.2 s).
        assert!(off.fell_at_s > 5.8, "seed {seed}: adaptation_off survived 20 N s:\n{}", off.summary);
        let off_at = off
            .series("/robot/true_inclination_rad")
            .iter()
            .take_while(|(t, _)| *t <= off.fell_at_s)
            .last()
            .map(|(_, x)| [x[0].as_f64().unwrap().abs(), x[1].as_f64().unwrap().abs()]);
        assert!(off_at.is_some_and(|p| p[0] > p[1]), "seed {seed}: adaptation_off did not fall sagittally: {off_at:?}");

        for (name, r) in [("Newton", &rn), ("fixed", &rf)] {
            // Ran at every 50 Hz release after the push, no fault, nothing non-finite.
            assert!(
                r.calls >= 20 && r.calls_evaluating == r.calls,
                "seed {seed}, {name}: {}/{} calls evaluated",
                r.calls_evaluating,
                r.calls
            );
            assert_eq!(r.faults, [0, 0], "seed {seed}, {name}: fault ticks [cog_mpc, cogmod] before the fall");
            assert!(r.finite, "seed {seed}, {name}: a non-finite inclination before the fall");
        }
        // Problem B (Newton p): the sagittal tilt is held, the fall (if any) comes at least
        // 0.6 s later than without adaptation, and sideways (measured, release CLI, seeds 1-8,
        // 140.0 N and 139.99967 N: 1 of 16 upright, the others fall 0.82-1.25 s later, all
        // sideways, max |φx| until the fall 0.051 rad).
        assert!(rn.max_after_push[0] <= 0.06, "seed {seed}: Newton, max |φx| after the push {:.4} rad", rn.max_after_push[0]);
        assert!(
            newton.fell_at_s < 0.0 || newton.fell_at_s >= off.fell_at_s + 0.6,
            "seed {seed}: Problem B fell at {:.3} s, adaptation_off at {:.3} s",
            newton.fell_at_s,
            off.fell_at_s
        );
        if newton.fell_at_s >= 0.0 {
            assert!(rn.at_fall[1] > rn.at_fall[0], "seed {seed}: Problem B did not fall sideways: {:?}", rn.at_fall);
        }
    }
    eprintln!("20 N s push from behind at 5.8 s, {seconds} s runs:\n{}", table.join("\n"));
}
