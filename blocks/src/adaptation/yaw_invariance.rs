//! Yaw invariance of the trajectory adaptation (chapter 6): the planned motion rotated by `ψ`
//! about the planning frame's origin (`global::yaw_support`), the body-frame inclinations
//! unchanged, must give the same Γ in the step frame `T` (`ΔL`, `Δc_φ`, `Δz_sw`, the CoG input
//! `u`, the parameter `p`) with `origin_yaw_rad + ψ`, and planning-frame outputs (the leg and
//! CoG modifications added to `w_d`, the foothold hand-over) rotated by `ψ`.

use super::capture_point::{CapturePointCore, CapturePointParams};
use super::cog_modifier::{CogIntegrator, CogModifierParams};
use super::cog_mpc::{CogMpcCore, CogMpcParams};
use super::modifier::{LegModifier, ModifierParams};
use super::optimizer::{FootstepOptimizerCore, OptimizerParams, ProblemAMode};
use super::{CogModification, FootModification};
use crate::global::yaw_support::{
    YAWS, assert_close, assert_close_n, rot_v3, rot2, rotate_motion, rotate_task_space_sample, walking_motion,
};
use crate::signals::{PlannedMotion, TaskSpaceSample};
use std::f64::consts::PI;

/// A turned walking motion (heading ≈ 0.3 rad, feet not axis-aligned) and a time in the SS of
/// its first step, 0.2 s before the touch-down; a forward-and-sideways lean after a push.
fn case() -> (PlannedMotion, f64, [f64; 2], [f64; 2]) {
    let m = walking_motion(0.2, 0.1);
    let t0 = m.t0_s + 0.6;
    (m, t0, [-0.02, 0.012], [-0.3, 0.12])
}

/// Γ's step-frame content, which must not depend on the heading.
fn gamma_values(g: &FootModification) -> Vec<f64> {
    let mut v = vec![g.lift_off_s, g.touch_down_s, g.dz_sw_geometric_m];
    v.extend(g.dl_m.iter().chain(&g.dc_phi).chain(&g.predicted_inclination_t1_rad).chain(&g.cost0).chain(&g.cost));
    v
}

#[track_caller]
fn assert_same_gamma(a: &FootModification, b: &FootModification, psi: f64, tol: f64, what: &str) {
    assert_eq!(
        (a.valid, a.fault, a.fall_predicted, a.step_index, a.swing_foot),
        (b.valid, b.fault, b.fall_predicted, b.step_index, b.swing_foot),
        "{what}"
    );
    assert_eq!((a.iterations, a.evaluations), (b.iterations, b.evaluations), "{what}: iterations, evaluations");
    assert_close_n(&gamma_values(a), &gamma_values(b), tol, &format!("{what}: Γ in T"));
    // The heading of T rotates with the scene (compared modulo 2π).
    let d = b.origin_yaw_rad - a.origin_yaw_rad - psi;
    assert_close(d - 2.0 * PI * (d / (2.0 * PI)).round(), 0.0, 1e-12, &format!("{what}: origin yaw"));
}

/// `CapturePointStepper` (2.19): inclination (body frame) → `ΔL` in `T`.
#[test]
fn capture_point_step_is_invariant_under_a_yaw_of_the_scene() {
    let (m, t0, incl, rate) = case();
    let p = CapturePointParams { inclination_compensation: true, ..Default::default() };
    let base = CapturePointCore::new(p.clone()).unwrap_or_else(|e| panic!("{e}")).update(&m, t0, incl, rate);
    assert!(base.valid && base.dl_m[0].abs() > 0.01 && base.dl_m[1].abs() > 1e-3, "{base:?}");
    for psi in YAWS {
        let g = CapturePointCore::new(p.clone()).unwrap_or_else(|e| panic!("{e}")).update(&rotate_motion(psi, &m), t0, incl, rate);
        assert_same_gamma(&base, &g, psi, 1e-9, &format!("ψ = {psi}"));
    }
}

/// `FootstepOptimizer` Problem A (6.10)–(6.18), decoupled, and coupled (6.19)–(6.26), with the
/// inclination compensation (6.27)–(6.31). Tolerance 1e-7 relative: Newton on central
/// differences of a shooting cost with contacts amplifies the rounding of the rotated input
/// (the iteration counts must still agree exactly).
#[test]
fn footstep_optimisation_is_invariant_under_a_yaw_of_the_scene() {
    let (m, t0, incl, rate) = case();
    for mode in [ProblemAMode::Decoupled, ProblemAMode::Coupled] {
        let p = OptimizerParams { mode, ..Default::default() };
        let base = FootstepOptimizerCore::new(p.clone()).unwrap_or_else(|e| panic!("{e}")).update(&m, t0, incl, rate);
        assert!(base.valid && !base.fault && base.dl_m[0].abs() > 1e-3, "{mode:?}: {base:?}");
        for psi in YAWS {
            let mut core = FootstepOptimizerCore::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
            let g = core.update(&rotate_motion(psi, &m), t0, incl, rate);
            assert_same_gamma(&base, &g, psi, 1e-9, &format!("{mode:?}, ψ = {psi}"));
        }
    }
}

/// Problem A with an obstacle (6.6: scene and regions of the step in the planning frame, the
/// penalty (6.91)–(6.92) in the coupled mode, the projection of the result): a triangle of
/// radius 0 on the unconstrained optimum, rotated with the scene.
#[test]
fn footstep_optimisation_with_an_obstacle_is_invariant_under_a_yaw_of_the_scene() {
    use crate::obstacles::{SafeFootholdsParams, Ssv, SsvShape};
    let (m, t0, incl, rate) = case();
    let free = FootstepOptimizerCore::new(OptimizerParams::default()).unwrap_or_else(|e| panic!("{e}")).update(&m, t0, incl, rate);
    let w = super::footstep::StepWindows::find(&m, t0).unwrap_or_else(|| panic!("a swing"));
    let (s1, _) = m.sample_at(w.t1_s);
    let dl = rot2(free.origin_yaw_rad, free.dl_m);
    let c = [s1.feet[w.swing_foot].p.x + dl[0], s1.feet[w.swing_foot].p.y + dl[1]];
    let tri = |psi: f64| {
        let r = |x: f64, y: f64| {
            let q = rot2(psi, [c[0] + x, c[1] + y]);
            [q[0], q[1], 0.02]
        };
        Ssv { shape: SsvShape::Triangle(r(-0.03, -0.04), r(0.05, -0.02), r(0.0, 0.05)), radius_m: 0.0 }
    };
    for mode in [ProblemAMode::Decoupled, ProblemAMode::Coupled] {
        let params = |psi: f64| OptimizerParams {
            mode,
            obstacles: Some(SafeFootholdsParams { obstacles: vec![tri(psi)], ..Default::default() }),
            ..Default::default()
        };
        let base = FootstepOptimizerCore::new(params(0.0)).unwrap_or_else(|e| panic!("{e}")).update(&m, t0, incl, rate);
        assert!(
            base.valid && (base.dl_m[0] - free.dl_m[0]).hypot(base.dl_m[1] - free.dl_m[1]) > 0.01,
            "{mode:?}: the obstacle moves the step: {base:?} vs {free:?}"
        );
        for psi in YAWS {
            let g =
                FootstepOptimizerCore::new(params(psi)).unwrap_or_else(|e| panic!("{e}")).update(&rotate_motion(psi, &m), t0, incl, rate);
            assert_same_gamma(&base, &g, psi, 1e-9, &format!("{mode:?} with an obstacle, ψ = {psi}"));
        }
    }
}

/// `CogOptimizerMpc` Problem B (6.35)–(6.47), (6.81): the applied CoG modification `cog_state`
/// is in the planning frame (rotated with the scene); `u`, `p` are in `T`.
#[test]
fn cog_mpc_is_invariant_under_a_yaw_of_the_scene() {
    let (m, t0, incl, rate) = case();
    let cs = [0.01, -0.004, 0.03, 0.02];
    let rot4 = |psi: f64| {
        let (p, v) = (rot2(psi, [cs[0], cs[1]]), rot2(psi, [cs[2], cs[3]]));
        [p[0], p[1], v[0], v[1]]
    };
    let p = CogMpcParams::default();
    let (bc, bf) = CogMpcCore::new(p.clone()).unwrap_or_else(|e| panic!("{e}")).update(&m, t0, incl, rate, cs);
    assert!(bc.valid && !bc.fault && bc.u[0].iter().any(|u| u.abs() > 1e-3), "{bc:?}");
    for psi in YAWS {
        let (c, f) =
            CogMpcCore::new(p.clone()).unwrap_or_else(|e| panic!("{e}")).update(&rotate_motion(psi, &m), t0, incl, rate, rot4(psi));
        let what = format!("ψ = {psi}");
        assert_eq!((c.valid, c.fault, c.iterations, c.evaluations), (bc.valid, bc.fault, bc.iterations, bc.evaluations), "{what}");
        for d in 0..2 {
            assert_close_n(&bc.u[d], &c.u[d], 1e-7, &format!("{what}: u[{d}] in T"));
        }
        assert_close_n(&bc.p_m, &c.p_m, 1e-7, &format!("{what}: p"));
        assert_close_n(&bc.cost, &c.cost, 1e-7, &format!("{what}: J_B"));
        assert_close(c.origin_yaw_rad, bc.origin_yaw_rad + psi, 1e-12, &format!("{what}: origin yaw"));
        assert_same_gamma(&bf, &f, psi, 1e-7, &format!("{what}: Γ"));
    }
}

/// A `w_d` at the heading of the motion (feet relative to the CoG, planning frame).
fn w_d(m: &PlannedMotion, t: f64) -> TaskSpaceSample {
    let (s, _) = m.sample_at(t);
    let (pos, vel, acc) = crate::global::sampler::task_space(&s);
    TaskSpaceSample { time_s: t, pos, vel, acc, valid: true, ..Default::default() }
}

fn task_values(w: &TaskSpaceSample) -> Vec<f64> {
    [w.pos, w.vel, w.acc].iter().flat_map(|t| t.to_vector().iter().copied().collect::<Vec<_>>()).collect()
}

/// `FootTrajectoryModifier` (6.32)–(6.34): Γ in `T` (rotated into the planning frame by its
/// `origin_yaw_rad`) → `Δw_legs` in the planning frame, `w_d + Δw` and the foothold offset
/// rotate with the scene.
#[test]
fn leg_modification_rotates_with_the_scene() {
    let (m, t0, incl, rate) = case();
    let g = FootstepOptimizerCore::new(OptimizerParams::default()).unwrap_or_else(|e| panic!("{e}")).update(&m, t0, incl, rate);
    assert!(g.valid && g.dl_m[1].abs() > 1e-4, "{g:?}");
    let run = |psi: f64| {
        let mm = rotate_motion(psi, &m);
        let gg = FootModification { origin_yaw_rad: g.origin_yaw_rad + psi, ..g };
        let mut lm = LegModifier::new(ModifierParams::default()).unwrap_or_else(|e| panic!("{e}"));
        let mut out = Vec::new();
        for k in 0..150 {
            let now = t0 - 0.05 + k as f64 * 1e-3;
            lm.on_motion(now, &mm);
            lm.on_modification(now, &gg);
            let (d, bad) = lm.eval(now);
            assert!(!bad);
            let mut w = w_d(&mm, now);
            let off = lm.apply(&d, &mut w);
            out.push((w, off));
        }
        out
    };
    let base = run(0.0);
    assert!(base.iter().any(|(_, o)| o.feet_m.iter().any(|v| v.x.abs() > 1e-3)), "the swing foot is moved");
    for psi in YAWS {
        for (k, ((bw, bo), (w, o))) in base.iter().zip(run(psi)).enumerate() {
            let what = format!("ψ = {psi}, tick {k}");
            assert_close_n(&task_values(&rotate_task_space_sample(psi, bw)), &task_values(&w), 1e-9, &format!("{what}: w_adapted"));
            for i in 0..2 {
                assert_close_n(rot_v3(psi, &bo.feet_m[i]).as_slice(), o.feet_m[i].as_slice(), 1e-9, &format!("{what}: offset {i}"));
            }
        }
    }
}

/// One run of [`CogIntegrator`] on `cm` turned by `psi` (a plain function: a closure
/// capturing a `CogModification` here hit a compiler ICE, rustc 1.95 "broken MIR").
fn cog_run(cm: &CogModification, m: &PlannedMotion, psi: f64) -> Vec<TaskSpaceSample> {
    let c = CogModification { origin_yaw_rad: cm.origin_yaw_rad + psi, ..*cm };
    let params = CogModifierParams { max_velocity_m_per_s: 0.05, ..Default::default() };
    let mut integ = CogIntegrator { params, ..Default::default() };
    let mut out = Vec::new();
    for k in 0..60 {
        let t = 1.0 + k as f64 * 1e-3;
        let (a, ok) = integ.step_in_heading(CogIntegrator::input_at(&c, t), 1e-3, c.origin_yaw_rad);
        assert!(ok);
        let mut w = rotate_task_space_sample(psi, &w_d(m, m.t0_s + 0.3));
        integ.apply(a, &mut w);
        out.push(w);
    }
    out
}

/// `CogTrajectoryModifier` (6.82)–(6.84): `u` in `T` → `Δx_b` in the planning frame; the
/// limits (`max_velocity_m_per_s` = 0.05 m/s is reached here) act along `T`'s axes.
#[test]
fn cog_modification_rotates_with_the_scene() {
    let mut cm = CogModification { valid: true, time_s: 1.0, dt_s: 4e-3, origin_yaw_rad: 0.3, ..Default::default() };
    for i in 0..super::COG_U_LEN {
        cm.u[0][i] = 0.5 + 0.1 * i as f64;
        cm.u[1][i] = -0.3 + 0.05 * i as f64;
    }
    let m = walking_motion(0.2, 0.1);
    let base = cog_run(&cm, &m, 0.0);
    assert!(base.last().is_some_and(|w| (w.pos.cog_m - w_d(&m, m.t0_s + 0.3).pos.cog_m).norm() > 1e-4), "the CoG is moved");
    for psi in YAWS {
        for (k, (b, w)) in base.iter().zip(cog_run(&cm, &m, psi)).enumerate() {
            assert_close_n(&task_values(&rotate_task_space_sample(psi, b)), &task_values(&w), 1e-9, &format!("ψ = {psi}, tick {k}"));
        }
    }
}
