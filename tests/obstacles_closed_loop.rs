//! Experiment 4a (thesis section 7.4.1, Fig. 7.15–7.18) in simulation, graphs/obstacle_push.ron:
//! walking in place in front of a 0.10 m box (physical in the simulator and modelled for the
//! planner as a line SSV), pushed towards it with 20 N s; the footstep optimisation's result
//! is projected onto the safe footholds (strategy 1 of 6.6.3) before the foot trajectory
//! modifier replans the swing foot.
//!
//! The executed footholds are the simulated robot's true sole positions (forward kinematics of
//! the recorded base pose and joint angles, `l_sole`/`r_sole` of the URDF) 40 ms after each
//! contact-switch rising edge. Each is checked against the invalid area of its step (the
//! obstacle enlarged by the rotated foot outline and, being too high to over-step, shadowed
//! away from the stance foot — `Scene` with the graph's parameters, built around the stance
//! sole's true position). The same graph without the constraint (`safe.params.obstacles=[]`,
//! the kinematic limits still apply) is the comparison.
//!
//! Measured (test profile, default seed, December 2026): Problem A (the graph's `adapt`)
//! recovers but proposes |ΔL_x| <= 0.03 m after the push, so nothing is projected; with the
//! capture-point stepper the projection fires (21 ticks in 1 step), the constrained touch-downs
//! stay >= 0.017 m outside the invalid area and the robot recovers (max |φx| 0.067 rad); the
//! unconstrained capture point without the box lands 0.002 m inside it — a marginal margin,
//! the executed footholds are much shorter than the largest proposals (0.086 m), so the test
//! asserts the difference the constraint makes (>= 1 cm), not the sign of that margin; with the box
//! in the simulator but no constraint the swing toe runs into the box and the robot steps back
//! (touch-downs at x = −0.165 m), which the touch-down check does not see as "inside".

use gaitflow_blocks::model::{Configuration, Kinematics, Model};
use gaitflow_blocks::obstacles::{Scene, SceneParams, Ssv, SsvShape, SwingSide};
use gaitflow_framework::golden::Recording;
use gaitflow_framework::{RunOptions, build, load_file};
use nalgebra::{UnitQuaternion, Vector2, Vector3};
use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The planner's obstacle of graphs/obstacle_push.ron.
fn obstacle() -> Ssv {
    Ssv { shape: SsvShape::Line([0.28, -0.35, 0.05], [0.28, 0.35, 0.05]), radius_m: 0.10 }
}

/// One touch-down: time, foot (0 right, 1 left), sole xy and yaw, the other sole's xy and yaw.
#[derive(Debug, Clone, Copy)]
struct TouchDown {
    t_s: f64,
    foot: usize,
    xy: Vector2<f64>,
    yaw: f64,
    stance_xy: Vector2<f64>,
    stance_yaw: f64,
}

struct Run {
    fell_at_s: f64,
    max_inclination_rad: [f64; 2],
    projected_ticks: usize,
    /// Ticks with a projection while the robot was upright: before, or more than 1 s before,
    /// its fall (a falling robot's steps say nothing about the obstacle constraint).
    projected_ticks_upright: usize,
    projected_steps: u64,
    touch_downs: Vec<TouchDown>,
    /// The largest time by which a touch-down came before its planned time, s.
    max_early_by_s: f64,
    /// The most SafeFootholds shortened a step's largest proposed |ΔL_x| after 5.5 s, m.
    max_cut_m: f64,
    summary: String,
}

fn run(sets: &[&str]) -> Run {
    let mut sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    sets.push(
        "record=Only([\"monitor.*\", \"safe.projected\", \"safe.projected_steps\", \"adapt.modification\", \"safe.valid_modification\", \"robot.base_position_m\", \"robot.base_orientation_xyzw\", \"robot.q\", \"robot.contact_switch\", \"fsm.state\"])"
            .into(),
    );
    let spec = load_file(&root().join("graphs/obstacle_push.ron"), &sets).unwrap_or_else(|e| panic!("{e}"));
    let seconds = spec.duration_s.unwrap_or(14.0);
    let mut p = build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.default_ticks(seconds);
    let (report, bytes) = p.run_to_mcap(ticks, None, &RunOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let rec = Recording::from_mcap(&bytes).unwrap();
    let series = |t: &str| rec.series(t).unwrap_or_else(|| panic!("no {t}"));
    let last = |t: &str| series(t).last().map(|(_, v)| (*v).clone()).unwrap();
    let f = |v: &serde_json::Value, i: usize| v[i].as_f64().unwrap();

    let model = Model::from_urdf_file(root().join("graphs/robots/lola.urdf")).unwrap_or_else(|e| panic!("{e}"));
    let mut kin = Kinematics::new(&model);
    let soles = [model.frame_id("r_sole").unwrap(), model.frame_id("l_sole").unwrap()];
    let (pos, quat, q, sw) =
        (series("/robot/base_position_m"), series("/robot/base_orientation_xyzw"), series("/robot/q"), series("/robot/contact_switch"));
    let sole_at = |kin: &mut Kinematics, k: usize| -> [(Vector2<f64>, f64); 2] {
        let mut c = Configuration::zero(&model);
        c.base_position = Vector3::new(f(pos[k].1, 0), f(pos[k].1, 1), f(pos[k].1, 2));
        let o = quat[k].1;
        c.base_orientation = UnitQuaternion::new_normalize(nalgebra::Quaternion::new(f(o, 3), f(o, 0), f(o, 1), f(o, 2)));
        for (j, v) in c.joints.iter_mut().enumerate() {
            *v = f(q[k].1, j);
        }
        kin.update(&model, &c).unwrap_or_else(|e| panic!("{e}"));
        soles.map(|s| {
            let p = kin.frame_pose(s);
            let x = p.rotation * Vector3::x();
            (p.translation.vector.xy(), x.y.atan2(x.x))
        })
    };
    let mut touch_downs = Vec::new();
    let settle = 40;
    for k in 1..sw.len().saturating_sub(settle) {
        for foot in 0..2 {
            let (before, now) = (sw[k - 1].1[foot].as_bool().unwrap(), sw[k].1[foot].as_bool().unwrap());
            if !before && now && sw[k + settle].1[foot].as_bool().unwrap() && sw[k].0 > 1.0 {
                let s = sole_at(&mut kin, k + settle);
                touch_downs.push(TouchDown {
                    t_s: sw[k].0,
                    foot,
                    xy: s[foot].0,
                    yaw: s[foot].1,
                    stance_xy: s[1 - foot].0,
                    stance_yaw: s[1 - foot].1,
                });
            }
        }
    }
    // Largest proposed and executed ΔL_x per step (planner view), after the push.
    let mut per_step: Vec<(u64, f64, f64)> = Vec::new();
    for ((t, a), (_, b)) in series("/adapt/modification").iter().zip(series("/safe/valid_modification").iter()) {
        if *t < 5.5 || a["valid"].as_bool() != Some(true) {
            continue;
        }
        let (k, ax, bx) = (a["step_index"].as_u64().unwrap(), f(&a["dl_m"], 0), f(&b["dl_m"], 0));
        match per_step.last_mut() {
            Some(l) if l.0 == k => {
                if ax.abs() > l.1.abs() {
                    l.1 = ax;
                }
                if bx.abs() > l.2.abs() {
                    l.2 = bx;
                }
            }
            _ => per_step.push((k, ax, bx)),
        }
    }
    for (k, a, b) in &per_step {
        eprintln!("  step {k}: largest proposed ΔL_x {a:+.3} m, after SafeFootholds {b:+.3} m");
    }
    let pair = |v: serde_json::Value| [v[0].as_f64().unwrap(), v[1].as_f64().unwrap()];
    Run {
        fell_at_s: last("/monitor/fell_at_s").as_f64().unwrap(),
        max_inclination_rad: pair(last("/monitor/max_inclination_rad")),
        projected_ticks: series("/safe/projected").iter().filter(|(_, v)| v.as_bool() == Some(true)).count(),
        projected_ticks_upright: {
            let fell = last("/monitor/fell_at_s").as_f64().unwrap();
            let until = if fell < 0.0 { f64::INFINITY } else { fell - 1.0 };
            series("/safe/projected").iter().filter(|(t, v)| *t < until && v.as_bool() == Some(true)).count()
        },
        projected_steps: last("/safe/projected_steps").as_u64().unwrap(),
        touch_downs,
        max_early_by_s: series("/fsm/state").iter().map(|(_, v)| v["early_by_s"].as_f64().unwrap()).fold(0.0, f64::max),
        max_cut_m: per_step.iter().map(|(_, a, b)| a.abs() - b.abs()).fold(0.0, f64::max),
        summary: report.summaries.iter().map(|(b, s)| format!("{b}: {s}")).collect::<Vec<_>>().join("\n"),
    }
}

/// How deep a touch-down lies inside the obstacle part of its invalid area, m (`−excess`: the
/// distance to the nearest edge inside, > 0; ≤ 0 outside, a lower bound of the clearance),
/// with the foot outline margin of `params` (the planner's 0.02 m, or 0 for the bare foot).
fn depth_in_obstacle(td: &TouchDown, params: &SceneParams) -> f64 {
    let side = if td.foot == 1 { SwingSide::Left } else { SwingSide::Right };
    let scene = Scene::build(params, td.stance_xy, td.stance_yaw, side, td.yaw, &[obstacle()]).unwrap_or_else(|e| panic!("{e}"));
    scene.obstacles().iter().map(|o| -o.excess(&td.xy)).fold(f64::NEG_INFINITY, f64::max)
}

fn report(label: &str, r: &Run) -> (f64, f64) {
    let planner = SceneParams::default();
    let mut bare = SceneParams::default();
    bare.foot.margin_m = 0.0;
    eprintln!(
        "=== {label}: fell at {:.2} s, max |φx| {:.4}, |φy| {:.4} rad, projected {} ticks / {} steps, {} touch-downs after 1 s",
        r.fell_at_s,
        r.max_inclination_rad[0],
        r.max_inclination_rad[1],
        r.projected_ticks,
        r.projected_steps,
        r.touch_downs.len()
    );
    let (mut worst, mut worst_bare) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for td in &r.touch_downs {
        let (d, db) = (depth_in_obstacle(td, &planner), depth_in_obstacle(td, &bare));
        worst = worst.max(d);
        worst_bare = worst_bare.max(db);
        if td.t_s > 5.0 && (r.fell_at_s < 0.0 || td.t_s < r.fell_at_s + 0.5) {
            eprintln!(
                "  t {:6.3} s {} sole ({:+.3}, {:+.3}) m, depth in invalid area {:+.3} m (bare foot {:+.3} m)",
                td.t_s,
                if td.foot == 1 { "left " } else { "right" },
                td.xy.x,
                td.xy.y,
                d,
                db
            );
        }
    }
    eprintln!("  deepest touch-down in the invalid area: {worst:+.3} m (bare foot, no margin: {worst_bare:+.3} m)\n{}", r.summary);
    (worst, worst_bare)
}

/// The capture-point stepper as the adaptation (see the test).
const CAPTURE_POINT: &str = "blocks.adapt.kind=\"CapturePointStepper\"";

#[test]
fn obstacle_constrained_footholds_keep_the_feet_off_the_obstacle() {
    // The graph's own adaptation, Problem A: printed, the projection count reported.
    let problem_a = run(&[]);
    report("obstacle_push.ron, Problem A (projected onto A_S)", &problem_a);
    // Asserted with the capture-point stepper feeding the same SafeFootholds: measured, Problem A
    // in this stack answers the 20 N s push with |ΔL_x| <= 0.03 m (printed above), too little
    // to reach the obstacle, while the capture point steps forward.
    let constrained = run(&[CAPTURE_POINT]);
    let (worst, _) = report("obstacle_push.ron, capture point (projected onto A_S)", &constrained);
    let free_board = run(&[CAPTURE_POINT, "blocks.safe.params.obstacles=[]"]);
    report("obstacle_push.ron, capture point, without the obstacle constraint, box in the simulator", &free_board);
    // Without the box in the simulator either (the obstacle only virtual): where the
    // unconstrained feet go when nothing stops them.
    let free = run(&[CAPTURE_POINT, "blocks.safe.params.obstacles=[]", "blocks.robot.params.terrain=[]"]);
    let (free_worst, _) = report("obstacle_push.ron, capture point, without the obstacle constraint, no box in the simulator", &free);

    // docs/results.md (scenario table): the graph's Problem A steps stay short of the box while it is
    // upright (nothing projected); with the capture point the robot stands. Whether Problem A itself stands is
    // not asserted: measured at main of 2026-12-25 it falls sideways with 7 of seeds 1-8 (seed
    // 1 at 11.6 s, only seed 3 stands; at main of 2026-12-13, seeds 1, 7 and 8 stood), and
    // moving the box by 10 µm flips seed 1's verdict: the scenario sits on an edge.
    // Its footholds are projected only once it falls (measured: 61 ticks in 4 steps, all in
    // the last second before the fall at 11.6 s).
    assert_eq!(problem_a.projected_ticks_upright, 0, "Problem A's steps were projected while upright: {}", problem_a.summary);
    assert!(constrained.fell_at_s < 0.0, "the constrained capture point fell at {:.3} s", constrained.fell_at_s);
    // The projection fired, and it mattered: a proposed step was cut by at least 2 cm
    // (measured: the largest proposal 0.086 m).
    assert!(constrained.projected_ticks > 0 && constrained.projected_steps > 0, "{}", constrained.summary);
    assert!(constrained.max_cut_m >= 0.02, "SafeFootholds shortened no step by 2 cm (largest cut {:.3} m)", constrained.max_cut_m);
    assert_eq!(free.projected_steps, 0, "without obstacles only the kinematic limits could project: {}", free.summary);
    // Negative control: without the constraint the executed footholds come at least 1 cm
    // closer to (measured: 0.002 m into) the invalid area than with it (measured: 0.017 m
    // outside). Whether they end just inside or just outside is not asserted: it is a matter
    // of millimetres.
    assert!(free_worst - worst >= 0.01, "the constraint moved the footholds back by only {:.3} m", free_worst - worst);
    // The constrained touch-downs stay outside.
    assert!(worst <= 0.0, "a constrained touch-down lies {worst:+.3} m inside the invalid area");
}

/// The stubbed toe of graphs/sweeps/obstacles.ron (10 N s from behind). The toes stand
/// 0–0.02 m from the box; in some swings a toe rubs the box's front face with its contact
/// switch closed (recorded: foot force ≈ (−34, −4, 27) N, friction μ = 0.8 on a vertical face).
/// Taken for an early touch-down — 0.3 s before the planned one, mid-swing — the pattern
/// continues from a foot in the air and the robot falls (measured for both scenarios below with
/// the check off: falls at 13.1 s and 11.5 s). The state machine's contact plausibility check
/// (‖F_xy‖ ≤ F_z, on both paths in obstacle_push.ron) rejects such contacts. Which swings
/// stub depends on the exact course of a run: round-off-sized changes elsewhere (the IK
/// tolerance, the structured ABA) moved them twice. So the test takes four scenarios, of
/// which 4 stubbed at the time of writing (a scan of pushes at 5.8-6.6 s, seeds 1-4, found 9
/// of 20 that stub), and asserts the mechanism: without the check at least one mid-swing
/// "touch-down" (early by more than 0.2 s; a regular touch-down here is early by at most
/// 0.06 s); with it none, and no fall.
#[test]
fn a_stubbed_toe_is_not_taken_for_a_touch_down() {
    let scenarios = [("5.8", "1"), ("6.0", "4"), ("6.2", "3"), ("6.4", "3")];
    let (mut worst_unchecked, mut worst_checked) = (0.0f64, 0.0f64);
    for (start, seed) in scenarios {
        let push = format!(
            "blocks.robot.params.pushes=[(start_s: {start}, duration_s: 0.2244, peak_force_n: 69.999836309933, direction_rad: 0.0, height_m: 1.2, profile: HalfSine)]"
        );
        let seed = format!("seed={seed}");
        let checked = run(&[&push, &seed]);
        report(&format!("obstacle_push.ron, 10 N s at {start} s, {seed}, contact check on"), &checked);
        let unchecked = run(&[&push, &seed, "blocks.fsm.params.contact_max_tangential_ratio=1e9"]);
        report(&format!("obstacle_push.ron, 10 N s at {start} s, {seed}, contact check off"), &unchecked);
        eprintln!("  largest early_by: check on {:.3} s, off {:.3} s", checked.max_early_by_s, unchecked.max_early_by_s);
        assert!(checked.fell_at_s < 0.0, "fell at {:.3} s with the check on: {}", checked.fell_at_s, checked.summary);
        worst_checked = worst_checked.max(checked.max_early_by_s);
        worst_unchecked = worst_unchecked.max(unchecked.max_early_by_s);
    }
    assert!(worst_unchecked > 0.2, "no mid-swing contact without the check (largest early_by {worst_unchecked:.3} s)");
    assert!(worst_checked <= 0.2, "a mid-swing contact counted with the check on (early_by {worst_checked:.3} s)");
}
