//! Test support for the yaw-invariance tests of every layer (compiled for tests only): rotate
//! the common signals of the planning frame `P` about its origin by a yaw `ψ`, build a realistic
//! planned motion, and compare with a relative tolerance.
//!
//! The rule a yaw of the whole scene follows (signals module doc): positions in `P` rotate about
//! the origin, vectors (velocities, accelerations, forces, moments) rotate, headings get `+ψ`;
//! body-frame quantities (inclinations `φx`, `φy`, foot orientation relative to the upper body,
//! rates of headings) and heading-frame quantities (step offsets in `T`, plane states) do not
//! change.

use crate::signals::{
    CommandMode, Kin3, MotionSample, PlannedMotion, Pose2, StepEvent, StepKind, StepPlan, TaskSpace, TaskSpaceSample, WalkingCommand,
    WalkingState,
};
use nalgebra::{Vector2, Vector3};

/// The yaws every invariance test uses.
pub const YAWS: [f64; 5] = [0.0, std::f64::consts::FRAC_PI_2, std::f64::consts::PI, -std::f64::consts::FRAC_PI_2, 3.0];

/// `v` rotated by `ψ` about `z`.
pub fn rot2(psi: f64, v: [f64; 2]) -> [f64; 2] {
    let (s, c) = psi.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

/// [`rot2`] on a `Vector2`.
pub fn rot_v2(psi: f64, v: &Vector2<f64>) -> Vector2<f64> {
    let r = rot2(psi, [v.x, v.y]);
    Vector2::new(r[0], r[1])
}

/// [`rot2`] on the horizontal part of a `Vector3` (`z` kept).
pub fn rot_v3(psi: f64, v: &Vector3<f64>) -> Vector3<f64> {
    let r = rot2(psi, [v.x, v.y]);
    Vector3::new(r[0], r[1], v.z)
}

fn rot_kin3(psi: f64, k: &mut Kin3) {
    k.p = rot_v3(psi, &k.p);
    k.v = rot_v3(psi, &k.v);
    k.a = rot_v3(psi, &k.a);
}

/// A motion sample of the scene rotated by `ψ` (module doc): `inclination_d_rad` is body-frame
/// and stays.
pub fn rotate_sample(psi: f64, s: &MotionSample) -> MotionSample {
    let mut r = *s;
    rot_kin3(psi, &mut r.cog);
    rot_kin3(psi, &mut r.body);
    for f in r.feet.iter_mut() {
        rot_kin3(psi, f);
    }
    for y in r.feet_yaw.iter_mut().chain([&mut r.body_yaw]) {
        y.p += psi;
    }
    r.zmp_m = rot_v2(psi, &r.zmp_m);
    r.force_n = rot_v3(psi, &r.force_n);
    r.t_id_nm = rot_v2(psi, &r.t_id_nm);
    r
}

/// A pose rotated by `ψ` about the origin of `P`.
pub fn rotate_pose(psi: f64, p: &Pose2) -> Pose2 {
    let r = rot2(psi, [p.x_m, p.y_m]);
    Pose2 { x_m: r[0], y_m: r[1], yaw_rad: p.yaw_rad + psi }
}

/// A planned motion of the scene rotated by `ψ`.
pub fn rotate_motion(psi: f64, m: &PlannedMotion) -> PlannedMotion {
    let mut r = m.clone();
    r.origin = rotate_pose(psi, &m.origin);
    for s in r.samples.iter_mut() {
        *s = rotate_sample(psi, s);
    }
    r
}

fn rotate_task_space(psi: f64, t: &TaskSpace, heading: bool) -> TaskSpace {
    let mut r = *t;
    r.cog_m = rot_v3(psi, &t.cog_m);
    for f in r.foot_rel_cog_m.iter_mut() {
        *f = rot_v3(psi, f);
    }
    if heading {
        r.body_orient_rad.z += psi;
    }
    r
}

/// A task-space sample of the scene rotated by `ψ`: CoG and feet rotate, the heading gets `+ψ`
/// (its rates do not), inclinations and foot orientations relative to the body stay.
pub fn rotate_task_space_sample(psi: f64, w: &TaskSpaceSample) -> TaskSpaceSample {
    TaskSpaceSample {
        pos: rotate_task_space(psi, &w.pos, true),
        vel: rotate_task_space(psi, &w.vel, false),
        acc: rotate_task_space(psi, &w.acc, false),
        ..*w
    }
}

/// `|a − b| ≤ tol · max(1, |a|, |b|)`, with a message naming `what`.
#[track_caller]
pub fn assert_close(a: f64, b: f64, tol: f64, what: &str) {
    let scale = 1f64.max(a.abs()).max(b.abs());
    assert!((a - b).abs() <= tol * scale, "{what}: {a} vs {b} (diff {:e}, tol {tol:e})", (a - b).abs());
}

/// [`assert_close`] per component.
#[track_caller]
pub fn assert_close_n(a: &[f64], b: &[f64], tol: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert_close(*x, *y, tol, &format!("{what}[{i}]"));
    }
}

/// Runs the plain-Rust global control (state machine 1 kHz, step planner 50 Hz with the
/// graphs' one-period delays, ideal pattern generator at every step start), walking with step
/// length `lx` and heading change `turn_rad` per step (0.8 s steps) from t = 0 for `seconds`.
/// At every step start `before_plan(generator, t, event, state, plan, previous motion)` is
/// called before the generator plans; returns the planned motions with the kind of the step
/// each starts.
pub fn walk(
    lx: f64,
    turn_rad: f64,
    seconds: f64,
    mut before_plan: impl FnMut(&super::PatternGenerator, f64, &StepEvent, &WalkingState, &StepPlan, &PlannedMotion),
) -> Vec<(StepKind, PlannedMotion)> {
    use super::state_machine::{ContactSense, StateMachineParams};
    use super::step_planner::StepPlannerParams;
    use super::{PatternGenerator, PatternParams, StepSequencePlanner, WalkingStateMachine};
    const DT: f64 = 1e-3;
    const GLOBAL_PERIOD: u64 = 20;
    let mut fsm = WalkingStateMachine::new(StateMachineParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut planner = StepSequencePlanner::new(StepPlannerParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut generator = PatternGenerator::bvp(PatternParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut motion = PlannedMotion::default();
    let mut plan_visible = StepPlan::default();
    let mut pending: Vec<(u64, StepPlan)> = Vec::new();
    let mut seen = WalkingState::default();
    let cmd = WalkingCommand {
        walk: true,
        mode: CommandMode::StepParameters,
        step_length_x_m: lx,
        step_rotation_rad: turn_rad,
        step_time_s: 0.8,
        ..Default::default()
    };
    let mut out = Vec::new();
    for k in 0..(seconds / DT) as u64 {
        let t = k as f64 * DT;
        while let Some(i) = pending.iter().position(|(v, _)| *v <= k) {
            plan_visible = pending.remove(i).1;
        }
        if k.is_multiple_of(GLOBAL_PERIOD) && planner.update(&cmd, &seen, false) {
            pending.push((k + GLOBAL_PERIOD, *planner.plan()));
        }
        let ev = fsm.step(t, DT, &plan_visible, &ContactSense::default());
        if let Some(e) = ev.step_start {
            let state = *fsm.state();
            before_plan(&generator, t, &e, &state, &plan_visible, &motion);
            generator.plan(t, &e, &state, &plan_visible, &mut motion);
            assert!(!motion.fault, "pattern fault at t = {t}");
            out.push((e.kind, motion.clone()));
        }
        seen = *fsm.state();
    }
    out
}

/// [`walk`] without a hook.
pub fn walking_motions(lx: f64, turn_rad: f64, seconds: f64) -> Vec<(StepKind, PlannedMotion)> {
    walk(lx, turn_rad, seconds, |_, _, _, _, _, _| {})
}

/// A motion of steady walking (the one planned at the start of the fourth walking step),
/// `lx` forward and `turn_rad` per step, so that its heading is generic (not a multiple of
/// 90°) and its feet are not axis-aligned.
pub fn walking_motion(lx: f64, turn_rad: f64) -> PlannedMotion {
    let ms = walking_motions(lx, turn_rad, 5.0);
    let walks: Vec<&PlannedMotion> = ms.iter().filter(|(k, _)| *k == StepKind::Walk).map(|(_, m)| m).collect();
    assert!(walks.len() >= 4, "{} walking steps", walks.len());
    walks[3].clone()
}

#[test]
fn rotating_a_motion_rotates_its_origin_and_samples() {
    let m = walking_motion(0.2, 0.1);
    assert!(m.origin.yaw_rad.abs() > 0.05, "a turned motion: {:?}", m.origin);
    let r = rotate_motion(std::f64::consts::FRAC_PI_2, &m);
    let (a, b) = (&m.samples[10], &r.samples[10]);
    assert_close_n(&[b.cog.p.x, b.cog.p.y], &[-a.cog.p.y, a.cog.p.x], 1e-15, "cog");
    assert_close(b.body_yaw.p, a.body_yaw.p + std::f64::consts::FRAC_PI_2, 1e-15, "body yaw");
    assert_eq!(b.inclination_d_rad, a.inclination_d_rad);
    // Seen from its own step frame, the rotated motion is the same motion.
    let (la, _) = m.local_sample_at(m.t0_s + 0.3);
    let (lb, _) = r.local_sample_at(r.t0_s + 0.3);
    assert_close_n(la.feet[0].p.as_slice(), lb.feet[0].p.as_slice(), 1e-12, "local foot");
}
