//! Step timing in Problem A (thesis 8.2, "Adapt step time"): the touch-down advance `τ` of
//! `FootstepOptimizer` (`step_timing`) on a planned motion of walking in place from the real
//! global control, and the early landing of `FootTrajectoryModifier` (its plain-Rust
//! `LegModifier`).
//!
//! Run: `cargo test -p gaitflow-blocks --test adaptation_step_timing -- --nocapture`.

#[path = "prediction_support/mod.rs"]
mod prediction_support;

use gaitflow_blocks::adaptation::FootModification;
use gaitflow_blocks::adaptation::footstep::StepWindows;
use gaitflow_blocks::adaptation::modifier::{LegModifier, ModifierParams, X, Y, Z};
use gaitflow_blocks::adaptation::optimizer::{FootstepOptimizerCore, OptimizerParams, StepTimingParams};
use gaitflow_blocks::signals::{PlannedMotion, TaskSpaceSample};

fn core(step_timing: bool, timing: StepTimingParams) -> FootstepOptimizerCore {
    FootstepOptimizerCore::new(OptimizerParams { step_timing, timing, ..Default::default() }).unwrap()
}

/// The motion and the windows of its first swing, and a solve time `before_s` ahead of `t1`.
fn setup(before_s: f64) -> (PlannedMotion, StepWindows, f64) {
    let m = prediction_support::walking_in_place();
    let w0 = StepWindows::find(&m, m.t0_s).unwrap();
    let t0 = w0.t1_s - before_s;
    (m.clone(), StepWindows::find(&m, t0).unwrap(), t0)
}

/// Lateral pushes towards the swing foot's side, `[φx, φy]`, `[φ̇x, φ̇y]` (stabilisation
/// convention: `φy < 0` leans towards +y).
fn lateral(side: f64, phi: f64, rate: f64) -> ([f64; 2], [f64; 2]) {
    ([0.0, -side * phi], [0.0, -side * rate])
}

#[test]
fn an_advance_is_taken_only_where_the_prediction_gains_and_within_its_bounds() {
    let tp = StepTimingParams::default();
    let mut rescued = 0;
    let mut advanced = 0;
    for before in [0.22, 0.3] {
        let (motion, w, t0) = setup(before);
        let side = if w.swing_foot == 1 { 1.0 } else { -1.0 };
        let t_armed = w.lift_off_s + tp.min_ss_fraction * (w.t1_s - w.lift_off_s) + tp.arm_margin_s;
        // Undisturbed: the planned timing (τ costs, nothing gains).
        let calm = core(true, tp.clone()).update(&motion, t0, [0.0; 2], [0.0; 2]);
        assert!(calm.valid && calm.touch_down_advance_s == 0.0, "{calm:?}");
        for (phi, rate) in (0..16).map(|i| (0.03 + 0.0015 * i as f64, 0.3 + 0.015 * i as f64)) {
            let (incl, r) = lateral(side, phi, rate);
            let off = core(false, tp.clone()).update(&motion, t0, incl, r);
            let on = core(true, tp.clone()).update(&motion, t0, incl, r);
            eprintln!(
                "{before:.2} s before t1, φy {phi:.3} φ̇y {rate:.2}: planned timing ΔL {:+.3?} J {:.4?} fall {} | step timing τ {:.3} s ΔL {:+.3?} J {:.4?} fall {}",
                off.dl_m, off.cost, off.fall_predicted, on.touch_down_advance_s, on.dl_m, on.cost, on.fall_predicted
            );
            assert!(on.touch_down_advance_s.is_finite() && on.touch_down_advance_s >= 0.0);
            assert!(on.touch_down_advance_s <= tp.max_advance_s + 0.002, "{on:?}");
            if on.touch_down_advance_s > 0.0 {
                advanced += 1;
                // Never before the state machine accepts a contact, never before the modifier acts.
                let t1p = w.t1_s - on.touch_down_advance_s;
                assert!(t1p >= t_armed - 1e-9 && t1p > t0 + tp.latency_s, "t1' = {t1p}, armed {t_armed}");
            }
            if off.fall_predicted && !on.fall_predicted {
                assert!(on.touch_down_advance_s > 0.0, "{on:?}");
                rescued += 1;
            }
        }
    }
    assert!(advanced > 0, "no push made Problem A advance the touch-down");
    assert!(rescued > 0, "no push whose prediction falls with the planned timing and not with an advance");
}

#[test]
fn the_foot_speed_bound_removes_advances_the_leg_cannot_reach() {
    let (motion, w, t0) = setup(0.22);
    let side = if w.swing_foot == 1 { 1.0 } else { -1.0 };
    let (incl, r) = lateral(side, 0.06, 0.6);
    let free = core(true, StepTimingParams::default()).update(&motion, t0, incl, r);
    assert!(free.touch_down_advance_s > 0.0, "{free:?}");
    // A leg that can only move its foot at 0.3 m/s: the plan's own swing is faster, no advance.
    let slow = core(true, StepTimingParams { foot_speed_max_m_per_s: 0.3, ..Default::default() }).update(&motion, t0, incl, r);
    eprintln!("τ free {:.3} s, slow leg {:.3} s", free.touch_down_advance_s, slow.touch_down_advance_s);
    assert_eq!(slow.touch_down_advance_s, 0.0, "{slow:?}");
    // Late in the swing no candidate is left after the armed instant and the latency.
    let (motion, _, t0) = setup(0.03);
    let late = core(true, StepTimingParams::default()).update(&motion, t0, incl, r);
    assert_eq!(late.touch_down_advance_s, 0.0, "{late:?}");
}

#[test]
fn step_timing_is_refused_where_it_is_not_implemented() {
    use gaitflow_blocks::adaptation::optimizer::ProblemAMode;
    let e =
        FootstepOptimizerCore::new(OptimizerParams { step_timing: true, mode: ProblemAMode::Coupled, ..Default::default() }).err().unwrap();
    assert!(e.contains("step_timing"), "{e}");
    let e = FootstepOptimizerCore::new(OptimizerParams {
        step_timing: true,
        timing: StepTimingParams { max_advance_s: f64::NAN, ..Default::default() },
        ..Default::default()
    })
    .err()
    .unwrap();
    assert!(e.contains("max_advance_s"), "{e}");
}

/// World position of foot `f` commanded at `t`: plan + the modifier's terms (the CoG is not
/// modified, so `foot_rel_cog + Δ` moves the foot by `Δ`), and its velocity.
fn commanded(m: &mut LegModifier, motion: &PlannedMotion, t: f64, f: usize) -> ([f64; 3], [f64; 3]) {
    let e = m.advance_term(t, motion);
    let (d, bad) = m.eval(t);
    assert!(!bad);
    let s = motion.sample_at(t).0.feet[f];
    let mut w = TaskSpaceSample::default();
    let _ = m.apply(&d, &mut w);
    let p = [s.p.x + d[f][X].p + e[0].p, s.p.y + d[f][Y].p + e[1].p, s.p.z + d[f][Z].p + e[2].p];
    let v = [s.v.x + d[f][X].v + e[0].v, s.v.y + d[f][Y].v + e[1].v, s.v.z + d[f][Z].v + e[2].v];
    (p, v)
}

#[test]
fn the_modifier_lands_the_foot_on_the_modified_foothold_at_the_advanced_time() {
    let (motion, w, _) = setup(0.3);
    let params = ModifierParams { apply_height: true, apply_orientation: false, ..Default::default() };
    let mut m = LegModifier::new(params).unwrap();
    let sw = w.swing_foot;
    let (tau, dl) = (0.1, [0.03, 0.08]);
    let gamma = |seq: u64, t: f64| FootModification {
        valid: true,
        sequence: seq,
        time_s: t,
        step_index: w.step_index,
        swing_foot: gaitflow_blocks::signals::Foot::from_index(sw),
        lift_off_s: w.lift_off_s,
        touch_down_s: w.t1_s,
        origin_yaw_rad: motion.origin.yaw_rad,
        dl_m: dl,
        touch_down_advance_s: tau,
        ..Default::default()
    };
    let landing = motion.sample_at(w.t1_s).0.feet[sw].p;
    let t1p = w.t1_s - tau;
    let dt = 0.001;
    let start = w.t1_s - 0.3;
    let n = ((w.t1_s - start) / dt).round() as usize;
    let (mut max_speed, mut prev_v) = (0.0f64, None::<[f64; 3]>);
    let mut max_dv = 0.0f64;
    for k in 0..=n {
        let t = start + k as f64 * dt;
        m.on_motion(t, &motion);
        if k % 20 == 0 {
            m.on_modification(t, &gamma(k as u64 + 1, t));
        }
        let (p, v) = commanded(&mut m, &motion, t, sw);
        max_speed = max_speed.max((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt());
        if let Some(pv) = prev_v {
            max_dv = max_dv.max((0..3).map(|i| (v[i] - pv[i]).abs()).fold(0.0, f64::max));
        }
        prev_v = Some(v);
        if t >= t1p - 1e-9 {
            // From t1' on: on the ground at the planned landing height, on L_id + ΔL, at rest
            // (the planning frame of this motion has no yaw).
            let dz = p[2] - landing.z;
            assert!(dz.abs() < 1e-6, "t = {t:.3}: foot {dz:+.6} m above its landing height");
            assert!((p[0] - landing.x - dl[0]).abs() < 1e-6 && (p[1] - landing.y - dl[1]).abs() < 1e-6, "t = {t:.3}: {p:?}");
            assert!(v.iter().all(|x| x.abs() < 1e-6), "t = {t:.3}: v = {v:?}");
        }
    }
    eprintln!("foot speed up to {max_speed:.2} m/s, largest velocity change in one tick {max_dv:.4} m/s");
    // C¹: no velocity jump beyond what 1 ms of the largest acceleration gives.
    assert!(max_dv < 0.05, "{max_dv}");
    assert!(m.advance().is_some());
}

#[test]
fn an_early_contact_hands_the_landed_foot_over_where_it_stands() {
    let (motion, w, _) = setup(0.3);
    let mut m = LegModifier::new(ModifierParams { apply_orientation: false, ..Default::default() }).unwrap();
    let sw = w.swing_foot;
    let gamma = FootModification {
        valid: true,
        sequence: 1,
        step_index: w.step_index,
        swing_foot: gaitflow_blocks::signals::Foot::from_index(sw),
        lift_off_s: w.lift_off_s,
        touch_down_s: w.t1_s,
        dl_m: [0.0, 0.05],
        touch_down_advance_s: 0.12,
        ..Default::default()
    };
    let t_a = w.t1_s - 0.3;
    m.on_motion(t_a, &motion);
    assert!(m.on_modification(t_a, &gamma));
    let t_c = w.t1_s - 0.12 + 0.004;
    let mut t = t_a;
    let mut last = ([0.0; 3], [0.0; 3]);
    while t < t_c {
        last = commanded(&mut m, &motion, t, sw);
        t += 0.001;
    }
    let (p_before, _) = last;
    // The contact: the coordinates take the early-landing term over; what the pattern
    // generator is handed (horizontal and, for this foot, vertical) plus its plan's foot at
    // the contact is where the foot stands.
    m.on_early_contact(t);
    let (d, _) = m.eval(t);
    let mut w_d = TaskSpaceSample::default();
    let off = m.apply(&d, &mut w_d);
    let s = motion.sample_at(t).0.feet[sw].p;
    let handed = s + off.feet_m[sw];
    for i in 0..3 {
        assert!((handed[i] - p_before[i]).abs() < 2e-3, "axis {i}: handed {handed:?}, foot {p_before:?}");
    }
    assert!(m.advance().is_none());
    // A foot that found no ground: without the contact the foot waits on the ground until t1.
}
