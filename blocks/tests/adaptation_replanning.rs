//! Continuous trajectory replanning (thesis 6.4.4): C² continuity of the leg modifications
//! across the 50 Hz replans, the DS hold, the early-contact stop and the foothold hand-over to
//! the pattern generator, on the plain-Rust `LegModifier` of `FootTrajectoryModifier`.

use gaitflow_blocks::adaptation::FootModification;
use gaitflow_blocks::adaptation::modifier::{LegModifier, ModifierParams, PITCH, X, Y, Z};
use gaitflow_blocks::signals::{Foot, Kin1, MotionSample, PlannedMotion, TaskSpaceSample};

const DT: f64 = 1e-3;
const LIFT_OFF: f64 = 0.16;
const TOUCH_DOWN: f64 = 0.8;

fn motion(t0: f64, step: u64) -> PlannedMotion {
    PlannedMotion { t0_s: t0, dt_s: 0.005, step_index: step, samples: vec![MotionSample::default(); 2], ..Default::default() }
}

/// Γ of solve `seq` at `t`: targets that change from solve to solve by a few millimetres /
/// milliradians, as the closed loop's (graphs/push_in_place_adapt.ron) do after a push.
fn gamma(seq: u64, t: f64) -> FootModification {
    let s = seq as f64;
    FootModification {
        valid: true,
        sequence: seq,
        time_s: t,
        step_index: 3,
        swing_foot: Foot::Left,
        lift_off_s: LIFT_OFF,
        touch_down_s: TOUCH_DOWN,
        dl_m: [0.05 + 0.01 * (0.2 * s).sin(), 0.01 * (0.2 * s).cos()],
        dc_phi: [0.02 * (0.1 * s).sin(), -0.01],
        dz_sw_geometric_m: 0.004 * (0.1 * s).cos(),
        ..Default::default()
    }
}

#[test]
fn replans_every_20_ms_are_c2_continuous_and_end_at_rest() {
    // Thesis 6.4.4: "In order to ensure C²-continuity of the commanded motion, values from last
    // time step for position, velocity and acceleration are used as initial values"; the
    // horizontal motion ends t_lead,h before the others; constant during DS.
    let mut m = LegModifier::new(ModifierParams::default()).unwrap();
    let mot = motion(0.0, 3);
    let mut seq = 0;
    let mut prev: Option<[[Kin1; 5]; 2]> = None;
    let (mut max_jump, mut max_jerk, mut max_acc) = (0.0f64, 0.0f64, 0.0f64);
    let mut replans = 0;
    let n = (TOUCH_DOWN / DT).round() as usize + 50;
    for k in 0..n {
        let t = k as f64 * DT;
        m.on_motion(t, &mot);
        let (before, _) = m.eval(t);
        if k % 20 == 0 {
            seq += 1;
            replans += usize::from(m.on_modification(t, &gamma(seq, t)));
        }
        let (after, bad) = m.eval(t);
        assert!(!bad);
        for f in 0..2 {
            for c in 0..5 {
                let (b, a) = (before[f][c], after[f][c]);
                let jump = (b.p - a.p).abs().max((b.v - a.v).abs()).max((b.a - a.a).abs());
                max_jump = max_jump.max(jump);
                max_acc = max_acc.max(a.a.abs());
                if let Some(p) = prev {
                    max_jerk = max_jerk.max((a.a - p[f][c].a).abs() / DT);
                }
            }
        }
        if t < LIFT_OFF {
            assert!(after.iter().flatten().all(|k| k.p == 0.0 && k.v == 0.0 && k.a == 0.0), "the feet moved during DS at {t}");
        }
        prev = Some(after);
    }
    eprintln!(
        "{replans} replans: largest jump of (p, v, a) at a replan {max_jump:.2e}, largest |a| {max_acc:.2} (m or rad)/s², largest |Δa|/dt {max_jerk:.1} /s³"
    );
    assert!(replans >= 25, "{replans}");
    assert!(max_jump < 1e-12, "not C² at a replan: {max_jump}");
    // Late replans have little time left (≥ min_replan_s): the acceleration stays bounded.
    assert!(max_acc < 20.0, "{max_acc}");
    // The last replan that could still be taken set the final values; they are reached at rest.
    let end_h = TOUCH_DOWN - ModifierParams::default().lead_horizontal_s;
    let (d, _) = m.eval(end_h);
    assert_eq!((d[1][X].v, d[1][X].a, d[1][Y].v, d[1][Y].a), (0.0, 0.0, 0.0, 0.0));
    let (d, _) = m.eval(TOUCH_DOWN);
    assert_eq!((d[1][Z].v, d[1][PITCH].v), (0.0, 0.0));
    assert!(d[1][X].p > 0.01, "the swing foot was not moved: {:?}", d[1][X]);
    assert_eq!(d[0][X].p, 0.0, "the stance foot must not move horizontally");
}

#[test]
fn an_early_contact_stops_the_swing_leg_within_a_few_ticks() {
    // Thesis 6.4.4: "When this event occurs, the motion of the current swing leg is stopped in
    // a few timesteps."
    let p = ModifierParams::default();
    let mut m = LegModifier::new(p.clone()).unwrap();
    m.on_motion(0.0, &motion(0.0, 3));
    assert!(m.on_modification(0.2, &gamma(1, 0.2)));
    let t_ec = 0.5;
    let (d, _) = m.eval(t_ec);
    assert!(d[1][X].v.abs() > 1e-3, "moving before the contact: {:?}", d[1][X]);
    m.on_early_contact(t_ec);
    let ticks = (p.early_contact_stop_s / DT).round() as usize;
    let mut stopped_at = None;
    for k in 0..=20 {
        let t = t_ec + k as f64 * DT;
        let (d, _) = m.eval(t);
        if stopped_at.is_none() && d.iter().flatten().all(|c| c.v == 0.0 && c.a == 0.0) {
            stopped_at = Some(k);
        }
    }
    let before = d[1][X];
    let (after, _) = m.eval(t_ec + 0.05);
    eprintln!(
        "early contact at {t_ec} s: Δx moving at {:.3} m/s stopped after {stopped_at:?} ticks, {:.2} mm further",
        before.v,
        1e3 * (after[1][X].p - before.p)
    );
    assert!(stopped_at.is_some_and(|k| k <= ticks), "{stopped_at:?}");
    // A Γ for the finished step is no longer taken once the next step's motion has come.
    m.on_motion(0.5, &motion(0.5, 4));
    assert!(!m.on_modification(0.52, &gamma(2, 0.52)));
}

#[test]
fn the_foothold_hand_over_keeps_the_commanded_foot_continuous() {
    // The modified footstep persists as the new stance position: at the step start the pattern
    // generator adds the previous tick's published offset to the feet it starts from; the
    // modifier subtracts it. Ideal + modification must not jump.
    let mut m = LegModifier::new(ModifierParams::default()).unwrap();
    m.on_motion(0.0, &motion(0.0, 3));
    m.on_modification(0.1, &gamma(1, 0.1));
    let mut ideal = 0.0; // the ideal x of the left foot relative to the CoG (constant here)
    let mut published = 0.0;
    let mut last_cmd = None;
    for k in 0..1200 {
        let t = k as f64 * DT;
        if k == 800 {
            // Step start: the pattern generator absorbed the previous tick's offset.
            ideal += published;
            m.on_motion(t, &motion(t, 4));
        }
        let (d, _) = m.eval(t);
        let mut w = TaskSpaceSample { valid: true, ..Default::default() };
        w.pos.foot_rel_cog_m[1].x = ideal;
        let off = m.apply(&d, &mut w);
        published = off.feet_m[1].x;
        let cmd = w.pos.foot_rel_cog_m[1].x;
        if let Some(c) = last_cmd {
            let c: f64 = c;
            // The swing moves ≤ 1 m/s; at the hand-over the landed foot is at rest.
            let tol = if k == 800 { 1e-12 } else { 1e-3 };
            assert!((cmd - c).abs() < tol, "jump at {t}: {c} -> {cmd}");
        }
        last_cmd = Some(cmd);
        if k == 1199 {
            eprintln!("after the hand-over: ideal foothold moved by {ideal:.4} m, modification {:.2e} m, commanded {cmd:.4} m", d[1][X].p);
            assert!(ideal > 0.01 && d[1][X].p.abs() < 1e-12);
        }
    }
}
