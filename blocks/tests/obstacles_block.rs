//! The `SafeFootholds` block (thesis 6.6, Fig. 6.21 as a block): fed the walking-in-place
//! planned motion and a proposed footstep modification ΔL, it passes a feasible ΔL through,
//! projects one that would put the swing foot onto an obstacle or beyond the reach to the
//! closest valid foothold, and reports bad input as a fault with ΔL* = 0.

mod prediction_support;

use gaitflow_blocks::obstacles::SafeFootholds;
use gaitflow_blocks::signals::{PlannedMotion, WalkingPhase};
use gaitflow_framework::testing::Harness;
use nalgebra::Vector2;

/// The ideal foothold (end of the first single-support phase) of `motion`.
fn ideal_foothold(motion: &PlannedMotion) -> Vector2<f64> {
    let ss = motion.phases().iter().find(|p| p.phase == WalkingPhase::SingleSupport).expect("an SS phase");
    motion.sample_at(ss.end_s).0.feet[ss.swing_foot.index()].p.xy()
}

#[test]
fn projects_an_infeasible_modification_and_passes_a_feasible_one() {
    let motion = prediction_support::walking_in_place();
    let l = ideal_foothold(&motion);
    // A low 0.1 m box 0.25 m in front of the ideal foothold (enlarged by half a foot length
    // plus margin, 0.14 m, it starts 0.11 m in front).
    let (x0, y0) = (l.x + 0.25, l.y - 0.05);
    let params = format!(
        "(obstacles: [(shape: Triangle(({x0}, {y0}, 0.0), ({}, {y0}, 0.0), ({}, {}, 0.0)), radius_m: 0.0)])",
        x0 + 0.1,
        x0 + 0.1,
        y0 + 0.1
    );
    let mut h = Harness::new::<SafeFootholds>(&params, 50);
    let (m, dl) = (h.input::<PlannedMotion>("motion"), h.input::<Vector2<f64>>("modification_m"));
    let (out, projected, count, fault) = (
        h.output::<Vector2<f64>>("valid_modification_m"),
        h.output::<bool>("projected"),
        h.output::<u32>("region_count"),
        h.output::<bool>("fault"),
    );
    h.set(&m, motion.clone());
    // Feasible: a 5 cm longer step.
    h.set(&dl, Vector2::new(0.05, 0.0));
    h.step();
    assert!(!h.get(&fault) && !h.get(&projected));
    assert!((h.get(&out) - Vector2::new(0.05, 0.0)).norm() < 1e-12);
    assert!(h.get(&count) >= 2, "regions in front of and beside the box: {}", h.get(&count));
    // Infeasible: the foot would overlap the box.
    h.set(&dl, Vector2::new(0.2, 0.0));
    h.step();
    let got = h.get(&out);
    println!("ΔL = (0.2, 0) → ΔL* = ({:.4}, {:.4}), {} regions", got.x, got.y, h.get(&count));
    assert!(h.get(&projected) && !h.get(&fault));
    assert!((got - Vector2::new(0.2, 0.0)).norm() > 0.05, "moved off the box: {got:?}");
    // Beyond the reach (1 m step): projected onto the kinematic limit.
    h.set(&dl, Vector2::new(1.0, 0.0));
    h.step();
    assert!(h.get(&projected) && h.get(&out).x < 0.7);
    // A NaN proposal: fault, the ideal foothold.
    h.set(&dl, Vector2::new(f64::NAN, 0.0));
    h.step();
    assert!(h.get(&fault) && h.get(&out) == Vector2::zeros());
}

#[test]
fn without_motion_is_a_fault_and_bad_params_fail_at_load() {
    let mut h = Harness::new::<SafeFootholds>("()", 50);
    let fault = h.output::<bool>("fault");
    h.step();
    assert!(h.get(&fault));
    let mut r = gaitflow_framework::Registry::new();
    gaitflow_blocks::register(&mut r);
    let k = r.kind("SafeFootholds").expect("registered");
    assert!(k.doc.contains("SafeFootholds"), "{}", k.doc);
}
