//! The walking envelope on the simulated robot: headings other than +x (the whole scenario
//! turned in the world, turning on the spot, curves, a figure eight) and fast walking (thesis
//! Appendix A / section 3.3.3: 0.6 m steps of 0.8 s). Every shipped scenario used to face +x,
//! which hid heading errors in the controller; these runs are the closed-loop half of the
//! per-block yaw tests beside the code.
//!
//! Numbers measured when the thresholds were set are quoted next to each assertion.

mod common;

use common::{Verdict, run_recording};
use gaitflow_framework::golden::Recording;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// The upper body's heading over a run, unwrapped (rad), from `/robot/base_orientation_xyzw`.
fn headings(v: &Verdict) -> Vec<f64> {
    let rec = Recording::from_mcap(&v.bytes).expect("recording");
    let series = rec.series("/robot/base_orientation_xyzw").expect("no /robot/base_orientation_xyzw in the recording");
    let mut out = Vec::with_capacity(series.len());
    let mut prev: Option<f64> = None;
    let mut acc = 0.0;
    for (_, q) in series {
        let c = |i: usize| q[i].as_f64().expect("quaternion component");
        let (x, y, z, w) = (c(0), c(1), c(2), c(3));
        let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
        if let Some(p) = prev {
            let mut d = yaw - p;
            while d > PI {
                d -= TAU;
            }
            while d < -PI {
                d += TAU;
            }
            acc += d;
        }
        prev = Some(yaw);
        out.push(acc);
    }
    out
}

fn upright(v: &Verdict, max_incl: f64) {
    assert!(v.fell_at_s < 0.0, "the robot fell:\n{}", v.summary);
    assert!(
        v.max_inclination_rad.iter().all(|x| *x < max_incl),
        "inclination {:?} beyond {max_incl} rad:\n{}",
        v.max_inclination_rad,
        v.summary
    );
}

fn max(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

const HEADING: &[&str] = &["robot.base_orientation_xyzw"];

#[test]
fn turns_on_the_spot_a_full_turn_left_then_a_full_turn_right() {
    // Measured: heading up to 6.40 rad, back to 0.004 rad; max |φx| 0.0023, |φy| 0.0072 rad;
    // CoG travel 2 mm. Before the heading-frame fixes, 0.2 rad steps fell at a heading of ≈ 1.4 rad.
    let v = run_recording("turn_in_place.ron", &[], 56.0, HEADING);
    upright(&v, 0.02);
    let h = headings(&v);
    let top = max(&h);
    let last = *h.last().unwrap();
    assert!(top >= TAU, "turned left only {top:.3} rad:\n{}", v.summary);
    assert!(top - last >= TAU, "turned back right only {:.3} rad:\n{}", top - last, v.summary);
    assert!(v.distance_m[0].hypot(v.distance_m[1]) < 0.1, "drifted {:?} m turning on the spot:\n{}", v.distance_m, v.summary);
}

#[test]
fn walks_a_circle_of_curvature_0_5_per_m_for_20_s() {
    // Measured: heading 4.2 rad, max |φx| 0.0061, |φy| 0.0080 rad; CoG travel (-2.33, 2.76) m:
    // a chord of 3.61 m at 2.27 rad, where an arc of radius 1/κ = 2 m turning 4.2 rad from
    // heading 0 has a chord of 3.45 m at 2.1 rad (the command takes effect after two steps, and
    // the step length ramps up).
    let v = run_recording("curve.ron", &[], 24.0, HEADING);
    upright(&v, 0.02);
    let turned = *headings(&v).last().unwrap();
    assert!(turned > 3.5, "turned only {turned:.3} rad in 20 s at 0.4 m/s and 0.5 /m:\n{}", v.summary);
    let chord = v.distance_m[0].hypot(v.distance_m[1]);
    let expected = 2.0 * 2.0 * (0.5 * turned).sin();
    assert!((chord / expected - 1.0).abs() < 0.15, "chord {chord:.2} m, an arc of radius 2 m gives {expected:.2} m:\n{}", v.summary);
    let dir = v.distance_m[1].atan2(v.distance_m[0]);
    assert!((dir - 0.5 * turned).abs() < 0.3, "chord direction {dir:.2} rad, the arc's {:.2} rad:\n{}", 0.5 * turned, v.summary);
}

#[test]
fn walks_a_figure_eight_back_to_the_start() {
    // Measured: heading up to 6.43 rad, 0.32 rad at the end; CoG end (0.19, 0.11) m.
    let v = run_recording("figure_eight.ron", &[], 68.0, HEADING);
    upright(&v, 0.02);
    let h = headings(&v);
    assert!(max(&h) > TAU - 0.5, "the first circle turned only {:.3} rad:\n{}", max(&h), v.summary);
    let last = *h.last().unwrap();
    assert!(last.abs() < 1.0, "ends at heading {last:.3} rad, not near the start heading:\n{}", v.summary);
    assert!(v.distance_m[0].hypot(v.distance_m[1]) < 0.6, "ends {:?} m from the start:\n{}", v.distance_m, v.summary);
}

/// The last walking phase of the state machine (from `/fsm/state`).
fn last_phase(v: &Verdict) -> String {
    let rec = Recording::from_mcap(&v.bytes).expect("recording");
    let s = rec.series("/fsm/state").expect("no /fsm/state in the recording");
    s.last().map(|(_, v)| v["phase"].as_str().unwrap_or("?").to_string()).unwrap_or_default()
}

#[test]
fn walks_20_steps_of_0_6_m_in_0_8_s_and_stops() {
    // Thesis Appendix A: 0.6 m steps of 0.8 s, 0.75 m/s. Measured: 13.23 m, max |φx| 0.0068,
    // |φy| 0.0050 rad. Before the servo's velocity limit acted on the joint (not on the
    // command) this fell at 4.85 s.
    let v = run_recording("walk_fast.ron", &[], 22.0, &["fsm.state"]);
    upright(&v, 0.03);
    assert!(v.distance_m[0] > 12.0, "walked only {:.2} m:\n{}", v.distance_m[0], v.summary);
    assert_eq!(last_phase(&v), "Standing", "did not come to a stop:\n{}", v.summary);
}

#[test]
fn walks_at_1_m_per_s_with_0_6_m_steps_of_0_6_s() {
    // The fastest gait of the envelope sweep (graphs/sweeps/envelope.ron). Measured: 12.6 m in
    // 20 steps, max |φx| 0.0100, |φy| 0.0175 rad.
    let sets = [
        "blocks.operator.params.schedule=[(t_s: 0.5, command: (walk: true, mode: StepParameters, step_length_x_m: 0.6, step_time_s: 0.6)), (t_s: 12.5, command: (walk: false))]".to_string(),
    ];
    let v = run_recording("walk_in_place.ron", &sets, 19.0, &["fsm.state"]);
    upright(&v, 0.04);
    assert!(v.distance_m[0] > 11.5, "walked only {:.2} m:\n{}", v.distance_m[0], v.summary);
    assert_eq!(last_phase(&v), "Standing", "did not come to a stop:\n{}", v.summary);
}

/// A scenario turned as a whole (robot, terrain, pushes) by `yaw`.
fn turned(name: &str, seconds: f64, yaw: f64) -> Verdict {
    run_recording(name, &[format!("blocks.robot.params.start_yaw_rad={yaw:?}")], seconds, &[])
}

#[test]
fn scenarios_turned_in_the_world_give_the_same_results() {
    // The simulator, the contacts and the controller are symmetric under a yaw of the whole
    // scene, and the controller plans in the scenario frame, so only round-off may differ.
    // Measured |Δ max φ| over the three yaws: walk_in_place ≤ 5.7e-8 rad, walk_forward
    // ≤ 6.2e-8, board ≤ 2.3e-7; push_in_place ≤ 8.2e-8; push_in_place_full 3.2e-3 at π/2 (the
    // 50 Hz optimiser's discrete decisions amplify round-off after the push), ≤ 1.1e-7 else.
    // obstacle_push.ron is not among them: its verdict flips when the box moves by 10 µm at
    // yaw 0 (it stands, then falls at 10.7 s), so round-off of a turned scene flips it too.
    let cases: [(&str, f64, bool); 6] = [
        ("walk_in_place.ron", 10.0, false),
        ("walk_forward.ron", 16.0, false),
        ("board.ron", 16.0, false),
        ("push_in_place.ron", 12.0, true),
        ("push_in_place_adapt.ron", 12.0, true),
        ("push_in_place_full.ron", 12.0, true),
    ];
    let mut table = String::from("graph                     yaw       fell_at_s   max φx        max φy        |Δφ|max\n");
    let mut failures = Vec::new();
    for (name, seconds, pushed) in cases {
        let base = turned(name, seconds, 0.0);
        for yaw in [FRAC_PI_2, PI, -2.5] {
            let v = turned(name, seconds, yaw);
            let d = (v.max_inclination_rad[0] - base.max_inclination_rad[0])
                .abs()
                .max((v.max_inclination_rad[1] - base.max_inclination_rad[1]).abs());
            table += &format!(
                "{name:<25} {yaw:>6.3} {:>10.3} {:>12.9} {:>12.9} {d:>10.2e}\n",
                v.fell_at_s, v.max_inclination_rad[0], v.max_inclination_rad[1]
            );
            if (v.fell_at_s < 0.0) != (base.fell_at_s < 0.0) {
                failures.push(format!("{name} at yaw {yaw}: fell_at_s {} vs {} unturned", v.fell_at_s, base.fell_at_s));
            }
            if !pushed && d > 1e-6 {
                failures.push(format!("{name} at yaw {yaw}: max |φ| differs by {d:.2e} rad from the unturned run"));
            }
            // The CoG travel (world) is the unturned one turned by the yaw.
            let (s, c) = yaw.sin_cos();
            let (bx, by) = (base.distance_m[0], base.distance_m[1]);
            let e = (v.distance_m[0] - (c * bx - s * by)).hypot(v.distance_m[1] - (s * bx + c * by));
            if !pushed && e > 1e-4 {
                failures.push(format!("{name} at yaw {yaw}: CoG travel {:?} is {e:.2e} m from the turned unturned one", v.distance_m));
            }
        }
    }
    eprintln!("{table}");
    assert!(failures.is_empty(), "{}\n{table}", failures.join("\n"));
}

#[test]
fn walks_up_known_inclines_of_3_to_7_degrees() {
    // slope_up.ron (5°) and its incline at 0.05 and 0.13 rad, known to the pattern generator.
    // Measured max |φx|: 0.0037 (0.05 rad), 0.0062 (0.0873), 0.0174 (0.13); 7.60 m each. An
    // unknown 5° incline falls (graphs/sweeps/envelope.ron, ground "up5deg").
    for angle in [0.05, 0.0873, 0.13] {
        let t = format!("[Incline((angle_rad: {angle}, direction: (1.0, 0.0), start: (0.5, 0.0)))]");
        let sets = [format!("blocks.robot.params.terrain={t}"), format!("blocks.pattern.params.known_terrain={t}")];
        let v = run_recording("slope_up.ron", &sets, 20.0, &["fsm.state"]);
        upright(&v, 0.03);
        assert!(v.distance_m[0] > 7.0, "{angle} rad: walked only {:.2} m:\n{}", v.distance_m[0], v.summary);
        assert_eq!(last_phase(&v), "Standing", "{angle} rad: did not come to a stop on the slope:\n{}", v.summary);
    }
}

/// The terrain of slope_down.ron for a descent of `angle` rad: a plateau 4.5 m·tan(angle) high
/// up to x = 0.5 m, 4.5 m of slope, the flat floor; as the robot's terrain (`offset` 0) and as
/// the pattern generator's (`offset` = −plateau height: the planning frame starts on the plateau).
fn descent(angle: f64, offset: f64) -> String {
    let h = 4.5 * angle.tan();
    let row: Vec<String> = (0..31)
        .map(|i| {
            let x = -3.0 + 0.5 * i as f64;
            let z = if x <= 0.5 { h } else { (h - (x - 0.5) * angle.tan()).max(0.0) };
            format!("{}", z + offset)
        })
        .collect();
    let heights = vec![row.join(", "); 13].join(", ");
    format!("[HeightField((origin: (-3.0, -3.0), cell_m: 0.5, nx: 31, ny: 13, heights: [{heights}]))]")
}

#[test]
fn walks_down_known_descents_of_3_to_8_degrees() {
    // slope_down.ron's descent at 0.06, 0.0873 and 0.15 rad, known to the pattern generator.
    // Measured max |φ|: 0.0077 (0.06 rad), 0.0105 (0.0873), 0.0244 (0.15); 7.60 m each; 0.18
    // rad falls. Before each foothold's tilt was set on level ground as well, the feet kept the
    // slope's pitch on the flat after the descent and the robot fell there.
    for angle in [0.06, 0.0873, 0.15] {
        let h = 4.5 * f64::tan(angle);
        let sets = [
            format!("blocks.robot.params.terrain={}", descent(angle, 0.0)),
            format!("blocks.pattern.params.known_terrain={}", descent(angle, -h)),
        ];
        let v = run_recording("slope_down.ron", &sets, 20.0, &["fsm.state"]);
        upright(&v, 0.04);
        assert!(v.distance_m[0] > 7.0, "{angle} rad: walked only {:.2} m:\n{}", v.distance_m[0], v.summary);
        assert_eq!(last_phase(&v), "Standing", "{angle} rad: did not come to a stop after the descent:\n{}", v.summary);
    }
}
