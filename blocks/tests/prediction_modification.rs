//! Motion modifications of thesis section 4.4 (`prediction::modification`): swing-foot
//! modification (4.36) with the three-polynomial structure of Figure 4.19, swing-height
//! feedback (4.37), CoG modification with jerk (4.39)–(4.41) and acceleration input (6.35), and
//! their application to a planned motion.
//!
//! The horizon used throughout is the one of Figure 4.19: two steps, DS 0.16 s + SS 0.64 s
//! each, the right leg swinging in the first SS and the left leg in the second.
//!
//! Run: `cargo test -p gaitflow-blocks --test prediction_modification -- --nocapture`.

use gaitflow_blocks::prediction::modification::{
    CogInput, CogInputKind, CogTrajectory, ModificationParams, MotionModifier, SwingHeightFeedback, SwingSchedule, cog_rhs_acceleration,
    cog_rhs_jerk, quintic_blend, swing_height_planar, swing_height_spatial, swing_offset,
};
use gaitflow_blocks::signals::{Foot, Kin1, Kin3, MAX_PHASES, MotionSample, PhaseInterval, PlannedMotion, Pose2, WalkingPhase};
use nalgebra::Vector3;
mod common;
use common::allocations;

#[global_allocator]
static A: common::Counting = common::Counting;

const DT: f64 = 0.005;
/// Phase boundaries of the horizon: DS, SS right, DS, SS left.
const BOUNDS: [f64; 5] = [0.0, 0.16, 0.8, 0.96, 1.6];

fn kin(f: impl Fn(f64) -> (f64, f64, f64), t: f64) -> (f64, f64, f64) {
    f(t)
}

/// A smooth synthetic "ideal" motion (any smooth trajectory will do: the modifications are
/// additive) on the 5 ms grid with the phase table of Figure 4.19.
fn motion(yaw: f64) -> PlannedMotion {
    let sinus = |a: f64, w: f64, o: f64| move |t: f64| (o + a * (w * t).sin(), a * w * (w * t).cos(), -a * w * w * (w * t).sin());
    let n = (1.6 / DT).round() as usize + 1;
    let mut samples = Vec::with_capacity(n);
    for i in 0..n {
        let t = i as f64 * DT;
        let mut s = MotionSample::default();
        let set = |k: &mut Kin3, fs: [(f64, f64, f64); 3]| {
            for (c, (p, v, a)) in fs.into_iter().enumerate() {
                k.p[c] = p;
                k.v[c] = v;
                k.a[c] = a;
            }
        };
        set(&mut s.body, [kin(sinus(0.05, 3.0, 0.1), t), kin(sinus(0.04, 3.9, 0.0), t), kin(sinus(0.01, 7.8, 0.9), t)]);
        set(&mut s.feet[0], [kin(sinus(0.1, 2.0, 0.0), t), kin(sinus(0.0, 1.0, -0.1), t), kin(sinus(0.02, 5.0, 0.03), t)]);
        set(&mut s.feet[1], [kin(sinus(0.1, 2.5, 0.1), t), kin(sinus(0.0, 1.0, 0.1), t), kin(sinus(0.02, 4.0, 0.03), t)]);
        let m = 60.0;
        s.cog.p = (s.body.p * 54.0 + (s.feet[0].p + s.feet[1].p) * 3.0) / m;
        s.cog.v = (s.body.v * 54.0 + (s.feet[0].v + s.feet[1].v) * 3.0) / m;
        s.cog.a = (s.body.a * 54.0 + (s.feet[0].a + s.feet[1].a) * 3.0) / m;
        s.force_n = (s.cog.a + Vector3::new(0.0, 0.0, 9.81)) * m;
        s.rho = [0.5, 0.5];
        s.contact = [true, true];
        samples.push(s);
    }
    let mut phases = [PhaseInterval::default(); MAX_PHASES];
    let kinds = [
        (WalkingPhase::DoubleSupport, Foot::Right, [true, true]),
        (WalkingPhase::SingleSupport, Foot::Right, [false, true]),
        (WalkingPhase::DoubleSupport, Foot::Left, [true, true]),
        (WalkingPhase::SingleSupport, Foot::Left, [true, false]),
    ];
    for (i, (phase, swing_foot, contact)) in kinds.into_iter().enumerate() {
        phases[i] = PhaseInterval { phase, step_index: 1 + i as u64 / 2, start_s: BOUNDS[i], end_s: BOUNDS[i + 1], swing_foot, contact };
    }
    PlannedMotion {
        t0_s: 0.0,
        dt_s: DT,
        step_index: 1,
        origin: Pose2 { x_m: 0.0, y_m: 0.0, yaw_rad: yaw },
        samples,
        phase_count: 4,
        phases,
        at_rest_after_end: false,
        ..Default::default()
    }
}

const SET_POINTS: [[f64; 2]; 2] = [[0.1, 0.05], [-0.08, 0.02]];

fn schedule() -> SwingSchedule {
    SwingSchedule::from_phases(motion(0.0).phases())
}

#[test]
fn schedule_lists_the_two_swings() {
    let s = schedule();
    let w = s.windows();
    assert_eq!(w.len(), 2);
    assert_eq!((w[0].foot, w[0].lift_off_s, w[0].touch_down_s), (0, 0.16, 0.8));
    assert_eq!((w[1].foot, w[1].lift_off_s, w[1].touch_down_s), (1, 0.96, 1.6));
    assert!(s.is_swinging(0, 0.5) && !s.is_swinging(1, 0.5) && s.is_swinging(1, 1.2) && !s.is_swinging(0, 0.9));
}

#[test]
fn quintic_blend_is_rest_to_rest() {
    assert_eq!(quintic_blend(0.0), (0.0, 0.0, 0.0));
    assert_eq!(quintic_blend(1.0), (1.0, 0.0, 0.0));
    let h = 1e-6;
    let (p, v, a) = quintic_blend(0.3);
    let (pp, vp, _) = quintic_blend(0.3 + h);
    let (pm, vm, _) = quintic_blend(0.3 - h);
    assert!(((pp - pm) / (2.0 * h) - v).abs() < 1e-8, "{p}");
    assert!(((vp - vm) / (2.0 * h) - a).abs() < 1e-6);
}

/// Each leg moves only during its own SS phase (4.36, Figure 4.19): outside its window the
/// offset is constant (zero velocity and acceleration) — 0 before, the set point after.
#[test]
fn leg_moves_only_during_its_own_single_support() {
    let s = schedule();
    let init = [[0.0; 2]; 2];
    let mut moved = [0usize; 2];
    for k in 0..=3200 {
        let t = k as f64 * 0.0005;
        for foot in 0..2 {
            let d = swing_offset(&s, &SET_POINTS, &init, foot, t);
            let (lo, hi) = if foot == 0 { (0.16, 0.8) } else { (0.96, 1.6) };
            let inside = t > lo && t < hi;
            for (c, dk) in d.iter().enumerate() {
                if !inside {
                    assert_eq!((dk.v, dk.a), (0.0, 0.0), "foot {foot} moves at t = {t}");
                    let expect = if t <= lo { 0.0 } else { SET_POINTS[foot][c] };
                    assert_eq!(dk.p, expect, "foot {foot} axis {c} at t = {t}");
                } else if dk.v != 0.0 {
                    moved[foot] += 1;
                }
            }
        }
    }
    println!("samples with motion inside the own SS window: right {}, left {}", moved[0], moved[1]);
    assert!(moved[0] > 0 && moved[1] > 0);
}

/// The set point ΔL is reached at touch-down with zero velocity and acceleration, and the
/// offset is C² across every phase boundary (one-sided values 1e-7 s apart).
#[test]
fn set_point_reached_at_touch_down_and_c2_at_phase_boundaries() {
    let s = schedule();
    let init = [[0.0; 2]; 2];
    for (foot, tc) in [(0usize, 0.8), (1, 1.6)] {
        let d = swing_offset(&s, &SET_POINTS, &init, foot, tc);
        for c in 0..2 {
            assert_eq!((d[c].p, d[c].v, d[c].a), (SET_POINTS[foot][c], 0.0, 0.0));
        }
        let d = swing_offset(&s, &SET_POINTS, &init, foot, tc - 1e-9);
        for c in 0..2 {
            assert!((d[c].p - SET_POINTS[foot][c]).abs() < 1e-12 && d[c].v.abs() < 1e-9 && d[c].a.abs() < 1e-6, "{:?}", d[c]);
        }
    }
    let eps = 1e-7;
    let mut jump = [0.0f64; 3];
    for &tb in &BOUNDS {
        for foot in 0..2 {
            let a = swing_offset(&s, &SET_POINTS, &init, foot, tb - eps);
            let b = swing_offset(&s, &SET_POINTS, &init, foot, tb + eps);
            for c in 0..2 {
                jump[0] = jump[0].max((a[c].p - b[c].p).abs());
                jump[1] = jump[1].max((a[c].v - b[c].v).abs());
                jump[2] = jump[2].max((a[c].a - b[c].a).abs());
            }
        }
    }
    println!(
        "largest one-sided differences at the phase boundaries (±1e-7 s): p {:.3e} m, v {:.3e} m/s, a {:.3e} m/s²",
        jump[0], jump[1], jump[2]
    );
    // Over 2e-7 s a C² function with |jerk| ≤ 60·0.1/0.64³ m/s³ changes its acceleration by < 1e-5.
    assert!(jump[0] < 1e-12 && jump[1] < 1e-9 && jump[2] < 1e-5, "{jump:?}");
}

/// With two swings of the same leg the second quintic starts from the first set point
/// (hold, quintic, hold, quintic, hold), and an initial offset is the starting value.
#[test]
fn second_swing_of_a_leg_starts_at_its_previous_set_point() {
    let mut s = SwingSchedule::default();
    let w = |lo, hi| gaitflow_blocks::prediction::modification::SwingWindow { foot: 0, lift_off_s: lo, touch_down_s: hi };
    assert!(s.push(w(0.2, 0.8)) && s.push(w(1.0, 1.6)));
    let init = [[0.01, -0.02], [0.0, 0.0]];
    let sp = [[0.1, 0.0], [0.05, 0.03]];
    assert_eq!(swing_offset(&s, &sp, &init, 0, 0.1)[0].p, 0.01);
    assert_eq!(swing_offset(&s, &sp, &init, 0, 0.9)[0].p, 0.1);
    let mid = swing_offset(&s, &sp, &init, 0, 1.3);
    assert!((mid[0].p - 0.075).abs() < 1e-12 && (mid[1].p - 0.015).abs() < 1e-12, "{mid:?}");
    assert_eq!(swing_offset(&s, &sp, &init, 0, 2.0)[1].p, 0.03);
    // A window without a set point keeps the value.
    assert_eq!(swing_offset(&s, &sp[..1], &init, 0, 2.0)[0].p, 0.1);
}

/// (4.37): with the modification the contact distance (4.21) resp. (4.65) equals the ideal
/// planned height; the feedback holds its value outside the swing phase.
#[test]
fn swing_height_feedback_restores_the_planned_contact_distance() {
    let (z, phi, x, zid, z0) = (-0.003, 0.07, 0.25, 0.04, 0.0);
    let dz = swing_height_planar(z, phi, x, zid, z0);
    let dist = z - x * phi.sin() + (zid + dz) * phi.cos() - z0;
    println!("planar: Δz_f = {dz:.6} m, contact distance {dist:.15} m (planned {zid})");
    assert!((dist - zid).abs() < 1e-15);
    let (px, py, y) = (0.05, -0.04, -0.1);
    let dz = swing_height_spatial(z, px, py, x, y, zid, 0.002);
    let dist = z - x * px.sin() + y * py.sin() + (zid + dz) * px.cos() * py.cos() - 0.002;
    println!("spatial: Δz_f = {dz:.6} m, contact distance {dist:.15} m (planned {zid})");
    assert!((dist - zid).abs() < 1e-15);
    assert_eq!(swing_height_planar(0.0, 0.0, 0.3, 0.05, 0.0), 0.0);

    let s = schedule();
    let mut f = SwingHeightFeedback::default();
    let mut last = 0.0;
    for k in 0..1600 {
        let t = k as f64 * 0.001;
        let v = f.update(0, s.is_swinging(0, t), 0.02, 0.001);
        if !(0.16..=0.8 + 1e-9).contains(&t) {
            assert_eq!(v, last, "held outside the swing at t = {t}");
        }
        last = v;
    }
    println!("right-leg height offset after its swing (raw 0.02 m, τ = 10 ms): {last:.9} m");
    assert!((last - 0.02).abs() < 1e-9);
}

fn inputs() -> Vec<f64> {
    (0..40).map(|k| 0.3 * ((k as f64) * 0.7).sin() + 0.1).collect()
}

/// The CoG modification's position, velocity and acceleration are consistent: central finite
/// differences of p and v match v and a inside the input intervals, the state derivative equals
/// the right-hand side (4.40) resp. (6.35), and the trajectory is C² (jerk) / C¹ (acceleration)
/// across the knots.
#[test]
fn cog_modification_is_consistent() {
    let u = inputs();
    for kind in [CogInputKind::Jerk, CogInputKind::Acceleration] {
        let mut tr = CogTrajectory::with_capacity(64);
        let input = CogInput { kind, t0_s: 0.1, dt_s: 0.04, u: &u, initial: Kin1 { p: 0.01, v: -0.02, a: 0.05 } };
        tr.set(&input, "x").unwrap();
        let h = 1e-5;
        let (mut e_v, mut e_a, mut e_j) = (0.0f64, 0.0f64, 0.0f64);
        for (k, &uk) in u.iter().enumerate() {
            let t = 0.1 + 0.04 * k as f64 + 0.013;
            let (m, c, p) = (tr.eval(t - h), tr.eval(t), tr.eval(t + h));
            e_v = e_v.max(((p.p - m.p) / (2.0 * h) - c.v).abs());
            e_a = e_a.max(((p.v - m.v) / (2.0 * h) - c.a).abs());
            let jerk = (p.a - m.a) / (2.0 * h);
            match kind {
                CogInputKind::Jerk => {
                    let d = cog_rhs_jerk([c.p, c.v, c.a], uk);
                    assert_eq!(d, [c.v, c.a, uk]);
                    e_j = e_j.max((jerk - uk).abs());
                }
                CogInputKind::Acceleration => {
                    assert_eq!(cog_rhs_acceleration([c.p, c.v], uk), [c.v, uk]);
                    assert_eq!(c.a, uk);
                    e_j = e_j.max(jerk.abs());
                }
            }
        }
        // Continuity at the knots (one-sided values 2e-11 s apart).
        let (mut jp, mut jv, mut ja) = (0.0f64, 0.0f64, 0.0f64);
        for k in 1..40 {
            let t = 0.1 + 0.04 * k as f64;
            let (a, b) = (tr.eval(t - 1e-11), tr.eval(t + 1e-11));
            jp = jp.max((a.p - b.p).abs());
            jv = jv.max((a.v - b.v).abs());
            ja = ja.max((a.a - b.a).abs());
        }
        println!(
            "{kind:?}: finite differences vs v {e_v:.3e}, vs a {e_a:.3e}, vs input {e_j:.3e}; knot jumps p {jp:.3e}, v {jv:.3e}, a {ja:.3e}"
        );
        assert!(e_v < 1e-8 && e_a < 1e-7 && e_j < 1e-6, "{kind:?}");
        assert!(jp < 1e-10 && jv < 1e-9);
        match kind {
            CogInputKind::Jerk => assert!(ja < 1e-8, "jerk input must be C²"),
            CogInputKind::Acceleration => assert!(ja > 1e-3, "acceleration input is only C¹"),
        }
        // The initial state at t0, and the zero-input continuation after the last interval.
        let s0 = tr.eval(0.1);
        assert_eq!((s0.p, s0.v), (0.01, -0.02));
        let (end, later) = (tr.eval(1.7), tr.eval(1.8));
        match kind {
            CogInputKind::Jerk => assert!((later.a - end.a).abs() < 1e-12),
            CogInputKind::Acceleration => assert!(later.a == 0.0 && (later.v - end.v).abs() < 1e-12),
        }
    }
}

/// Zero parameters leave the motion unchanged exactly (bit for bit), whether omitted or given
/// as explicit zeros.
#[test]
fn zero_parameters_leave_the_motion_unchanged() {
    let m = motion(0.4);
    let zeros_u = vec![0.0; 30];
    let mut modifier = MotionModifier::with_capacity(64);
    let mut out = PlannedMotion::default();
    modifier.apply(&m, &ModificationParams::default(), &mut out).unwrap();
    assert_eq!(out, m);
    let zero_in = CogInput { kind: CogInputKind::Jerk, t0_s: 0.0, dt_s: 0.05, u: &zeros_u, initial: Kin1::default() };
    let params = ModificationParams {
        swing_set_points_m: &[[0.0, 0.0], [0.0, 0.0]],
        initial_feet_offset_m: [[0.0; 2]; 2],
        cog_x: Some(zero_in),
        cog_y: Some(CogInput { kind: CogInputKind::Acceleration, ..zero_in }),
    };
    modifier.apply(&m, &params, &mut out).unwrap();
    assert_eq!(out, m);
}

/// `apply` adds exactly the offsets (rotated from `T` into the planning frame by the origin's
/// heading) to body and feet, moves the whole-robot CoG by the mass-weighted offsets and the
/// ideal force by `m Δr̈_CoG`; the rest of the motion is untouched.
#[test]
fn apply_adds_the_offsets_consistently() {
    let yaw = 0.4;
    let m = motion(yaw);
    let u = inputs();
    let params = ModificationParams {
        swing_set_points_m: &SET_POINTS,
        initial_feet_offset_m: [[0.0; 2]; 2],
        cog_x: Some(CogInput { kind: CogInputKind::Jerk, t0_s: 0.0, dt_s: 0.04, u: &u, initial: Kin1::default() }),
        cog_y: Some(CogInput { kind: CogInputKind::Acceleration, t0_s: 0.0, dt_s: 0.04, u: &u, initial: Kin1 { p: 0.0, v: 0.01, a: 0.0 } }),
    };
    let mut modifier = MotionModifier::with_capacity(64);
    let mut out = PlannedMotion::default();
    modifier.apply(&m, &params, &mut out).unwrap();
    assert_eq!(out.samples.len(), m.samples.len());
    assert!(!out.at_rest_after_end);
    let (sn, cs) = yaw.sin_cos();
    let rot = |v: Vector3<f64>| Vector3::new(cs * v[0] - sn * v[1], sn * v[0] + cs * v[1], v[2]);
    let mut err = 0.0f64;
    for (i, (a, b)) in m.samples.iter().zip(&out.samples).enumerate() {
        let t = i as f64 * DT;
        let o = modifier.offsets_at(t);
        let checks = [
            (b.body.p - a.body.p, rot(o.body.p)),
            (b.body.v - a.body.v, rot(o.body.v)),
            (b.body.a - a.body.a, rot(o.body.a)),
            (b.feet[0].p - a.feet[0].p, rot(o.feet[0].p)),
            (b.feet[1].v - a.feet[1].v, rot(o.feet[1].v)),
            (b.feet[0].a - a.feet[0].a, rot(o.feet[0].a)),
            (b.cog.p, (b.body.p * 54.0 + (b.feet[0].p + b.feet[1].p) * 3.0) / 60.0),
            (b.cog.a, (b.body.a * 54.0 + (b.feet[0].a + b.feet[1].a) * 3.0) / 60.0),
            (b.force_n, (b.cog.a + Vector3::new(0.0, 0.0, 9.81)) * 60.0),
        ];
        for (x, y) in checks {
            err = err.max((x - y).norm());
        }
        assert_eq!((a.rho, a.t_id_nm, a.zmp_m, a.contact), (b.rho, b.t_id_nm, b.zmp_m, b.contact));
        // Vertical components are never modified.
        assert_eq!((a.body.p[2], a.feet[0].p[2], a.feet[1].p[2]), (b.body.p[2], b.feet[0].p[2], b.feet[1].p[2]));
    }
    println!("apply: largest deviation from the expected offsets / CoG / force: {err:.3e}");
    assert!(err < 1e-9, "{err}");
    // The modified motion interpolates consistently (sample_at's quintic Hermite): at touch-down
    // of the right foot (t = 0.8 s) the offset is the rotated set point.
    let (s, _) = out.sample_at(0.8);
    let (s0, _) = m.sample_at(0.8);
    let d = s.feet[0].p - s0.feet[0].p;
    let e = rot(Vector3::new(SET_POINTS[0][0], SET_POINTS[0][1], 0.0));
    assert!((d - e).norm() < 1e-12, "{d:?} vs {e:?}");
}

/// Applying a modification to a motion does not allocate once the buffers have the capacity
/// (the allocation counter of `tests/common`).
#[test]
fn apply_does_not_allocate() {
    let m = motion(0.2);
    let u = inputs();
    let params = ModificationParams {
        swing_set_points_m: &SET_POINTS,
        initial_feet_offset_m: [[0.0; 2]; 2],
        cog_x: Some(CogInput { kind: CogInputKind::Jerk, t0_s: 0.0, dt_s: 0.04, u: &u, initial: Kin1::default() }),
        cog_y: None,
    };
    let mut modifier = MotionModifier::with_capacity(64);
    let mut out = PlannedMotion { samples: Vec::with_capacity(m.samples.len()), ..Default::default() };
    let before = allocations();
    for _ in 0..5 {
        modifier.apply(&m, &params, &mut out).unwrap();
    }
    assert_eq!(allocations() - before, 0, "allocations in apply");
    let v: Vec<u8> = Vec::with_capacity(8);
    assert!(allocations() > before, "{}", v.capacity());
}

#[test]
fn invalid_inputs_are_errors() {
    let m = motion(0.0);
    let mut modifier = MotionModifier::with_capacity(4);
    let mut out = PlannedMotion::default();
    let bad = CogInput { kind: CogInputKind::Jerk, t0_s: 0.0, dt_s: 0.0, u: &[1.0], initial: Kin1::default() };
    assert!(modifier.apply(&m, &ModificationParams { cog_x: Some(bad), ..Default::default() }, &mut out).is_err());
    let nan = [[f64::NAN, 0.0]];
    assert!(modifier.apply(&m, &ModificationParams { swing_set_points_m: &nan, ..Default::default() }, &mut out).is_err());
}
