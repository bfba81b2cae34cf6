//! Yaw invariance of the global control's algorithms: the whole scene rotated by `ψ` about the
//! planning frame's origin (`yaw_support`) rotates their planning-frame outputs by `ψ` and
//! leaves step parameters, body-frame and step-frame (`T`) quantities unchanged.

use super::motion::{three_mass_zmp, to_local};
use super::sampler::{ideal_forces, task_space};
use super::step_planner::foothold;
use super::support::{Sole, zmp_margin};
use super::yaw_support::{
    YAWS, assert_close, assert_close_n, rot_v2, rot_v3, rotate_motion, rotate_pose, rotate_sample, rotate_task_space_sample, walk,
    walking_motion,
};
use crate::signals::{Foot, MotionSample, PlannedMotion, Pose2, Step, StepKind, TaskSpace, TaskSpaceSample};
use nalgebra::Vector2;

fn sample_values(s: &MotionSample) -> Vec<f64> {
    let mut v = Vec::new();
    for k in [&s.cog, &s.body, &s.feet[0], &s.feet[1]] {
        v.extend(k.p.iter().chain(k.v.iter()).chain(k.a.iter()));
    }
    for y in s.feet_yaw.iter().chain([&s.body_yaw]) {
        v.extend([y.p, y.v, y.a]);
    }
    v.extend(s.zmp_m.iter().chain(s.force_n.iter()).chain(s.t_id_nm.iter()).chain(s.inclination_d_rad.iter()));
    v.extend(s.rho);
    v
}

/// `to_local` / `PlannedMotion::local_samples` (the step frame `T` of the prediction models,
/// 3.2.4, 6.4.1): a rotated motion seen from its rotated origin is the same motion, including
/// the body-frame desired inclination.
#[test]
fn the_step_frame_of_a_rotated_motion_is_the_same() {
    let mut m = walking_motion(0.2, 0.1);
    for (i, s) in m.samples.iter_mut().enumerate() {
        s.inclination_d_rad = Vector2::new(0.01 + 1e-4 * i as f64, -0.02);
    }
    let (t0, dt, n) = (m.t0_s + 0.013, 2e-3, 300);
    let mut base = Vec::new();
    m.local_samples(t0, dt, n, |_, s, _| base.push(sample_values(s)));
    for psi in YAWS {
        let r = rotate_motion(psi, &m);
        let mut k = 0;
        r.local_samples(t0, dt, n, |i, s, _| {
            assert_close_n(&base[i], &sample_values(s), 1e-9, &format!("ψ = {psi}, local sample {i}"));
            k += 1;
        });
        assert_eq!(k, n);
        // The single-sample path too.
        let (a, _) = m.local_sample_at(t0 + 0.1);
        let (b, _) = r.local_sample_at(t0 + 0.1);
        assert_close_n(&sample_values(&a), &sample_values(&b), 1e-9, &format!("ψ = {psi}, local_sample_at"));
        assert_eq!(b.inclination_d_rad, a.inclination_d_rad, "ψ = {psi}: φ_d is body-frame");
    }
    // And to_local of the origin itself puts everything at the origin's heading.
    let mut s = m.samples[0];
    to_local(&mut s, &Pose2 { yaw_rad: std::f64::consts::FRAC_PI_2, ..Default::default() });
    assert_eq!(s.inclination_d_rad, m.samples[0].inclination_d_rad);
}

/// Footholds (`Step` doc, SE(2)) of a rotated stance foot are the rotated footholds.
#[test]
fn footholds_rotate_with_the_stance_foot() {
    let stance = Pose2 { x_m: 0.3, y_m: -0.12, yaw_rad: 0.25 };
    let step =
        Step { kind: StepKind::Walk, swing_foot: Foot::Left, length_x_m: 0.3, length_y_m: 0.04, rotation_rad: 0.1, ..Default::default() };
    let base = foothold(stance, &step);
    for psi in YAWS {
        let f = foothold(rotate_pose(psi, &stance), &step);
        let e = rotate_pose(psi, &base);
        assert_close_n(&[f.x_m, f.y_m, f.yaw_rad], &[e.x_m, e.y_m, e.yaw_rad], 1e-12, &format!("ψ = {psi}: foothold"));
    }
}

fn task_values(t: &TaskSpace) -> Vec<f64> {
    t.to_vector().iter().copied().collect()
}

/// The sampler's `w_d` (3.2.3) and `λ_d`: P-frame in, P-frame out; foot orientation relative to
/// the body and the inclinations unchanged; the ZMP margin invariant.
#[test]
fn sampler_outputs_rotate_with_the_motion() {
    let m = walking_motion(0.2, 0.1);
    let sole = Sole::default();
    for s in m.samples.iter().step_by(37) {
        let mut s = *s;
        s.inclination_d_rad = Vector2::new(0.01, -0.02);
        let (p, v, a) = task_space(&s);
        let (l, rho) = ideal_forces(&s);
        let feet = |s: &MotionSample| [0, 1].map(|i| (s.feet[i].p.x, s.feet[i].p.y, s.feet_yaw[i].p));
        let margin = zmp_margin(&s.zmp_m, &feet(&s), s.contact, &sole);
        let zmp = three_mass_zmp(&s.body, &s.feet, 54.0, 3.0, 9.81).unwrap_or_else(|| panic!("zmp"));
        for psi in YAWS {
            let r = rotate_sample(psi, &s);
            let (rp, rv, ra) = task_space(&r);
            let want = rotate_task_space_sample(psi, &TaskSpaceSample { pos: p, vel: v, acc: a, ..Default::default() });
            for (what, x, y) in [("pos", &want.pos, &rp), ("vel", &want.vel, &rv), ("acc", &want.acc, &ra)] {
                assert_close_n(&task_values(x), &task_values(y), 1e-12, &format!("ψ = {psi}: w_d {what}"));
            }
            let (rl, rrho) = ideal_forces(&r);
            assert_close_n(rot_v3(psi, &l.force_n).as_slice(), rl.force_n.as_slice(), 1e-9, &format!("ψ = {psi}: F_0"));
            assert_close_n(rot_v3(psi, &l.torque_nm).as_slice(), rl.torque_nm.as_slice(), 1e-9, &format!("ψ = {psi}: T_0"));
            assert_close_n(rot_v3(psi, &l.point_m).as_slice(), rl.point_m.as_slice(), 1e-12, &format!("ψ = {psi}: point"));
            assert_eq!(rho, rrho);
            assert_close(margin, zmp_margin(&r.zmp_m, &feet(&r), r.contact, &sole), 1e-12, &format!("ψ = {psi}: margin"));
            let rz = three_mass_zmp(&r.body, &r.feet, 54.0, 3.0, 9.81).unwrap_or_else(|| panic!("zmp"));
            assert_close_n(rot_v2(psi, &zmp).as_slice(), rz.as_slice(), 1e-12, &format!("ψ = {psi}: three-mass ZMP"));
        }
    }
}

/// The ideal pattern generator (3.2.3; (2.13) BVP) planning a step from a rotated previous
/// motion with the same (relative) step plan plans the rotated motion. Tolerance 1e-9
/// relative: the BVP is a small linear solve per axis, well conditioned.
#[test]
fn pattern_generator_plans_the_rotated_motion_from_a_rotated_state() {
    let mut cases: Vec<(
        super::PatternGenerator,
        f64,
        crate::signals::StepEvent,
        crate::signals::WalkingState,
        crate::signals::StepPlan,
        PlannedMotion,
    )> = Vec::new();
    walk(0.2, 0.1, 4.5, |g, t, e, s, p, m| {
        if e.kind == StepKind::Walk && !m.samples.is_empty() {
            cases.push((g.clone(), t, *e, *s, *p, m.clone()));
        }
    });
    assert!(cases.len() >= 3, "{} walking steps", cases.len());
    for (g, t, e, s, p, prev) in cases.iter().skip(2).take(2) {
        let mut base = prev.clone();
        let rep = g.clone().plan(*t, e, s, p, &mut base);
        assert!(!base.fault, "{rep:?}");
        assert!(base.origin.yaw_rad.abs() > 0.05, "a turning motion: {:?}", base.origin);
        for psi in YAWS {
            let mut out = rotate_motion(psi, prev);
            g.clone().plan(*t, e, s, p, &mut out);
            let want = rotate_motion(psi, &base);
            assert_eq!(out.samples.len(), want.samples.len(), "ψ = {psi}");
            assert_close_n(
                &[out.origin.x_m, out.origin.y_m, out.origin.yaw_rad],
                &[want.origin.x_m, want.origin.y_m, want.origin.yaw_rad],
                1e-9,
                &format!("ψ = {psi}: origin"),
            );
            for (i, (a, b)) in want.samples.iter().zip(&out.samples).enumerate() {
                assert_close_n(&sample_values(a), &sample_values(b), 1e-9, &format!("ψ = {psi}, t = {t}, sample {i}"));
            }
            assert_close(base.min_zmp_margin_m, out.min_zmp_margin_m, 1e-9, &format!("ψ = {psi}: margin"));
        }
    }
}
