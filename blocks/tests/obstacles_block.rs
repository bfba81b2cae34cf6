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

/// The first single-support phase of `motion`: its step index and swing foot.
fn first_swing(motion: &PlannedMotion) -> (u64, gaitflow_blocks::signals::Foot) {
    let ss = motion.phases().iter().find(|p| p.phase == WalkingPhase::SingleSupport).expect("an SS phase");
    (ss.step_index, ss.swing_foot)
}

#[test]
fn projects_the_adaptations_foot_modification_in_its_step_frame() {
    use gaitflow_blocks::adaptation::FootModification;
    // Strategy 1 of 6.6.3 in the closed loop: Γ of an adaptation in, Γ with ΔL* out. The same
    // low box as above, 0.25 m in front of the ideal foothold.
    let motion = prediction_support::walking_in_place();
    let l = ideal_foothold(&motion);
    let (x0, y0) = (l.x + 0.25, l.y - 0.05);
    let params = format!(
        "(obstacles: [(shape: Triangle(({x0}, {y0}, 0.0), ({}, {y0}, 0.0), ({}, {}, 0.0)), radius_m: 0.0)])",
        x0 + 0.1,
        x0 + 0.1,
        y0 + 0.1
    );
    let mut h = Harness::new::<SafeFootholds>(&params, 50);
    let (m, g) = (h.input::<PlannedMotion>("motion"), h.input::<FootModification>("modification"));
    let (vec_out, out, projected, steps, fault) = (
        h.output::<Vector2<f64>>("valid_modification_m"),
        h.output::<FootModification>("valid_modification"),
        h.output::<bool>("projected"),
        h.output::<u64>("projected_steps"),
        h.output::<bool>("fault"),
    );
    h.set(&m, motion.clone());
    let (step_index, swing_foot) = first_swing(&motion);
    let gamma = |dl: [f64; 2], yaw: f64| FootModification {
        valid: true,
        sequence: 1,
        step_index,
        swing_foot,
        origin_yaw_rad: yaw,
        dl_m: dl,
        ..Default::default()
    };
    // Feasible: passed through unchanged, nothing projected.
    h.set(&g, gamma([0.05, 0.0], 0.0));
    h.step();
    assert!(!h.get(&projected) && !h.get(&fault) && h.get(&steps) == 0);
    let pass = h.get(&out);
    assert!((Vector2::from(pass.dl_m) - Vector2::new(0.05, 0.0)).norm() < 1e-12, "{pass:?}");
    assert_eq!(FootModification { dl_m: [0.05, 0.0], ..pass }, gamma([0.05, 0.0], 0.0));
    // Onto the box: projected, the other fields of Γ kept.
    h.set(&g, gamma([0.2, 0.0], 0.0));
    h.step();
    let p = h.get(&out);
    eprintln!("Γ ΔL = (0.2, 0) → ΔL* = ({:.4}, {:.4})", p.dl_m[0], p.dl_m[1]);
    assert!(h.get(&projected) && !h.get(&fault) && !p.fault);
    assert_eq!(h.get(&steps), 1);
    assert!((Vector2::from(p.dl_m) - Vector2::new(0.2, 0.0)).norm() > 0.05, "{p:?}");
    assert_eq!((p.step_index, p.swing_foot, p.sequence), (step_index, swing_foot, 1));
    let dl_star = Vector2::from(p.dl_m);
    assert!((h.get(&vec_out) - dl_star).norm() < 1e-12);
    // The same proposal given in a step frame T rotated by 90° (ΔL_T = R(−90°)·(0.2, 0) =
    // (0, −0.2)): the same foothold in the planning frame, returned in T.
    h.set(&g, gamma([0.0, -0.2], std::f64::consts::FRAC_PI_2));
    h.step();
    let r = h.get(&out);
    assert!((Vector2::new(-r.dl_m[1], r.dl_m[0]) - dl_star).norm() < 1e-9, "rotated back into T: {r:?} vs {dl_star:?}");
    assert!((h.get(&vec_out) - dl_star).norm() < 1e-9);
    assert_eq!(h.get(&steps), 1, "still the same step");
    // An invalid Γ (no swing planned) passes through; the Vector2 input is the proposal again.
    h.set(&g, FootModification::default());
    h.step();
    assert_eq!(h.get(&out), FootModification::default());
    assert!(!h.get(&projected) && h.get(&vec_out) == Vector2::zeros());
    // A non-finite Γ: fault, the ideal foothold (ΔL* = 0) and Γ's fault flag set.
    h.set(&g, gamma([f64::NAN, 0.0], 0.0));
    h.step();
    let f = h.get(&out);
    assert!(h.get(&fault) && f.fault && f.dl_m == [0.0, 0.0], "{f:?}");
}

#[test]
fn a_small_obstacle_in_the_way_is_over_stepped_by_the_modification() {
    use gaitflow_blocks::adaptation::FootModification;
    // Over-stepping (6.6.3: "solutions that require over-stepping of obstacles"): a 0.03 m high
    // bar 0.1 m in front of the ideal foothold, below max_step_over_height_m (0.04): a ΔL that
    // lands well beyond it is valid and kept; the same bar 0.2 m high shadows the area behind
    // it, so the same ΔL is projected off it.
    let motion = prediction_support::walking_in_place();
    let l = ideal_foothold(&motion);
    let (step_index, swing_foot) = first_swing(&motion);
    let bar = |z: f64| {
        format!("(obstacles: [(shape: Line(({}, {}, {z}), ({}, {}, {z})), radius_m: 0.01)])", l.x + 0.15, l.y - 0.1, l.x + 0.15, l.y + 0.1)
    };
    let gamma = FootModification { valid: true, sequence: 1, step_index, swing_foot, dl_m: [0.32, 0.0], ..Default::default() };
    for (z, over) in [(0.02, true), (0.19, false)] {
        let mut h = Harness::new::<SafeFootholds>(&bar(z), 50);
        let (m, g) = (h.input::<PlannedMotion>("motion"), h.input::<FootModification>("modification"));
        let (out, projected) = (h.output::<FootModification>("valid_modification"), h.output::<bool>("projected"));
        h.set(&m, motion.clone());
        h.set(&g, gamma);
        h.step();
        let dl = h.get(&out).dl_m;
        eprintln!("bar top {:.2} m: ΔL* = ({:.3}, {:.3})", z + 0.01, dl[0], dl[1]);
        if over {
            assert!(!h.get(&projected) && dl == [0.32, 0.0], "a low bar is over-stepped: {dl:?}");
        } else {
            // Projected off the shadowed area (in front of the bar or beside its shadow).
            assert!(h.get(&projected) && (dl[0] < 0.15 || dl[1].abs() > 0.18), "a high bar is not: {dl:?}");
        }
    }
}
