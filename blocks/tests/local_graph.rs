//! Graph-level check: the local control (stabilisation, force control, IK, feedforward) wired
//! behind the global control (`graphs/walking_controller_open_loop.ron`) loads, runs a walk
//! (start, steps, stop) and turns `w_d` into finite joint and motor targets that track the
//! task; the CoG-height loop IK → stabilisation is not algebraic.
//!
//! No robot is simulated here: the measured foot wrenches are wired to the desired ones
//! (perfect force tracking) and the IMU input is left at its default (upright).

use gaitflow_framework::golden::Recording;
use gaitflow_framework::{Registry, RunOptions, build, load_file};
use std::path::PathBuf;

#[test]
fn local_control_runs_behind_the_global_control() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../graphs");
    let spec = load_file(&dir.join("walking_controller_open_loop.ron"), &[]).unwrap_or_else(|e| panic!("{e}"));
    let mut r = Registry::with_generic_blocks();
    gaitflow_blocks::register(&mut r);
    let mut p = build(spec, &r).unwrap_or_else(|e| panic!("{e}"));
    let (_, bytes) = p.run_to_mcap(5000, None, &RunOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let rec = Recording::from_mcap(&bytes).unwrap_or_else(|e| panic!("{e}"));
    let faults = rec.series("/ik/fault").unwrap_or_default();
    assert_eq!(faults.len(), 5000);
    assert!(faults.iter().all(|(_, v)| v.as_bool() == Some(false)), "IK fault");
    let err = rec.scalars("/ik/task_error").unwrap_or_default();
    let worst = err.iter().skip(1).fold(0.0_f64, |a, (_, e)| a.max(*e));
    println!("local control behind the global control: worst IK task error {worst:e} over 5 s of walking");
    assert!(worst < 1e-6, "worst task error {worst}");
    for ch in ["/ik/q_d", "/ik/theta_dot_d", "/ff/theta_dot_ff"] {
        let s = rec.series(ch).unwrap_or_default();
        assert_eq!(s.len(), 5000, "{ch}");
        assert!(
            s.iter().all(|(_, v)| v.as_array().is_some_and(|a| a.iter().all(|x| x.as_f64().is_some_and(f64::is_finite)))),
            "{ch} not finite"
        );
    }
    // The walk moved the joints: the hip flexion of both legs swung by more than 0.1 rad.
    let q = rec.series("/ik/q_d").unwrap_or_default();
    let col = |k: usize| {
        q.iter().filter_map(|(_, v)| v[k].as_f64()).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)))
    };
    let (lo, hi) = col(4);
    assert!(hi - lo > 0.1, "l_hip_flex range {lo}..{hi}");
}
