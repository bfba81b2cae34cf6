//! Global control end to end, as plain Rust (no graph): state machine (1 kHz), step planner
//! (50 Hz, with the logical-execution-time delays of the graph runtime) and pattern generator
//! (at every step start), with the motion evaluated at 1 kHz as the `PatternSampler` does.
//!
//! Checks: C² continuity of every planned coordinate across step boundaries and replans; the
//! ZMP of the planned three-mass motion (recomputed from the sampled body and feet) stays inside
//! the planned support polygon with margin — walking in place and 0.4 m / 0.8 s forward steps,
//! start and stop included; an early contact stops the landing foot and walking goes on.
//!
//! `cargo test -p gaitflow-blocks --test global_pattern -- --nocapture` prints the measured
//! margins.

use gaitflow_blocks::global::motion::{Lookup, three_mass_zmp};
use gaitflow_blocks::global::state_machine::{ContactSense, StateMachineParams};
use gaitflow_blocks::global::step_planner::StepPlannerParams;
use gaitflow_blocks::global::support::{Sole, zmp_margin};
use gaitflow_blocks::global::{PatternGenerator, PatternParams, StepSequencePlanner, WalkingStateMachine};
use gaitflow_blocks::signals::{
    CommandMode, Kin1, Kin3, MotionSample, PlannedMotion, StepKind, StepPlan, WalkingCommand, WalkingPhase, WalkingState,
};

const DT: f64 = 1e-3;
const GLOBAL_PERIOD: u64 = 20;

struct Loop {
    fsm: WalkingStateMachine,
    planner: StepSequencePlanner,
    generator: PatternGenerator,
    motion: PlannedMotion,
    plan_visible: StepPlan,
    pending: Vec<(u64, StepPlan)>,
    state_seen_by_planner: WalkingState,
}

/// What one tick produced.
#[derive(Clone, Copy)]
struct Tick {
    t: f64,
    s: MotionSample,
    lookup: Lookup,
    /// At a replan: the previous motion evaluated at this instant.
    before_replan: Option<MotionSample>,
    state: WalkingState,
    early: bool,
}

impl Loop {
    fn new(generator: PatternGenerator) -> Self {
        let mut motion = PlannedMotion::default();
        motion.samples.reserve(generator.max_samples());
        Loop {
            fsm: WalkingStateMachine::new(StateMachineParams::default()).unwrap_or_else(|e| panic!("{e}")),
            planner: StepSequencePlanner::new(StepPlannerParams::default()).unwrap_or_else(|e| panic!("{e}")),
            generator,
            motion,
            plan_visible: StepPlan::default(),
            pending: Vec::new(),
            state_seen_by_planner: WalkingState::default(),
        }
    }

    fn bvp() -> Self {
        Self::new(PatternGenerator::bvp(PatternParams::default()).unwrap_or_else(|e| panic!("{e}")))
    }

    /// One 1 kHz tick `k`; `cmd` is the command the 50 Hz planner sees, `sense` the contacts.
    fn tick(&mut self, k: u64, cmd: &WalkingCommand, sense: &ContactSense) -> Tick {
        let t = k as f64 * DT;
        // Plans become visible one global period after the release that computed them.
        while let Some(i) = self.pending.iter().position(|(v, _)| *v <= k) {
            self.plan_visible = self.pending.remove(i).1;
        }
        if k.is_multiple_of(GLOBAL_PERIOD) {
            // The 50 Hz planner reads the 1 kHz state of the previous tick.
            if self.planner.update(cmd, &self.state_seen_by_planner, false) {
                self.pending.push((k + GLOBAL_PERIOD, *self.planner.plan()));
            }
        }
        let ev = self.fsm.step(t, DT, &self.plan_visible, sense);
        let mut before_replan = None;
        if let Some(e) = ev.step_start {
            before_replan = Some(self.motion.sample_at(t).0).filter(|_| !self.motion.samples.is_empty());
            let state = *self.fsm.state();
            self.generator.plan(t, &e, &state, &self.plan_visible, &mut self.motion);
            assert!(!self.motion.fault, "pattern fault at t = {t}");
        }
        self.state_seen_by_planner = *self.fsm.state();
        let (s, lookup) = self.motion.sample_at(t);
        Tick { t, s, lookup, before_replan, state: *self.fsm.state(), early: ev.touch_down.is_some_and(|e| e.early_contact) }
    }
}

fn walk(lx: f64) -> WalkingCommand {
    WalkingCommand { walk: true, mode: CommandMode::StepParameters, step_length_x_m: lx, step_time_s: 0.8, ..Default::default() }
}

/// Runs `n` ticks; the command is `walk_cmd` in `[t_walk, t_stop)` and "stand" otherwise.
fn run(
    l: &mut Loop,
    n: u64,
    walk_cmd: WalkingCommand,
    t_walk: f64,
    t_stop: f64,
    sense: impl Fn(f64, &MotionSample) -> ContactSense,
) -> Vec<Tick> {
    let mut out = Vec::with_capacity(n as usize);
    let mut last = MotionSample::default();
    for k in 0..n {
        let t = k as f64 * DT;
        let cmd = if (t_walk..t_stop).contains(&t) { walk_cmd } else { WalkingCommand::default() };
        let tk = l.tick(k, &cmd, &sense(t, &last));
        last = tk.s;
        out.push(tk);
    }
    out
}

fn no_sensors(_: f64, _: &MotionSample) -> ContactSense {
    ContactSense::default()
}

fn kin3s(s: &MotionSample) -> [(&'static str, Kin3); 4] {
    [("cog", s.cog), ("body", s.body), ("right foot", s.feet[0]), ("left foot", s.feet[1])]
}

fn kin1s(s: &MotionSample) -> [(&'static str, Kin1); 3] {
    [("right yaw", s.feet_yaw[0]), ("left yaw", s.feet_yaw[1]), ("body yaw", s.body_yaw)]
}

/// Largest difference of position, velocity and acceleration between two samples.
fn state_diff(a: &MotionSample, b: &MotionSample) -> (f64, f64, f64, &'static str) {
    let mut d = (0.0f64, 0.0f64, 0.0f64, "");
    for ((name, x), (_, y)) in kin3s(a).iter().zip(kin3s(b).iter()) {
        let (dp, dv, da) = ((x.p - y.p).amax(), (x.v - y.v).amax(), (x.a - y.a).amax());
        if da > d.2 {
            d.3 = name;
        }
        d = (d.0.max(dp), d.1.max(dv), d.2.max(da), d.3);
    }
    for ((name, x), (_, y)) in kin1s(a).iter().zip(kin1s(b).iter()) {
        let (dp, dv, da) = ((x.p - y.p).abs(), (x.v - y.v).abs(), (x.a - y.a).abs());
        if da > d.2 {
            d.3 = name;
        }
        d = (d.0.max(dp), d.1.max(dv), d.2.max(da), d.3);
    }
    d
}

struct Summary {
    min_margin: f64,
    min_margin_at: f64,
    min_ss_margin: f64,
    min_ds_margin: f64,
    replans: usize,
    worst_replan_jump: (f64, f64, f64),
    max_cog_jerk: f64,
    max_foot_jerk: f64,
    max_body_speed: f64,
}

fn summarize(ticks: &[Tick]) -> Summary {
    let p = PatternParams::default();
    let sole = Sole { length_m: p.sole_length_m, width_m: p.sole_width_m };
    let mut s = Summary {
        min_margin: f64::INFINITY,
        min_margin_at: 0.0,
        min_ss_margin: f64::INFINITY,
        min_ds_margin: f64::INFINITY,
        replans: 0,
        worst_replan_jump: (0.0, 0.0, 0.0),
        max_cog_jerk: 0.0,
        max_foot_jerk: 0.0,
        max_body_speed: 0.0,
    };
    for (i, tk) in ticks.iter().enumerate() {
        assert!(matches!(tk.lookup, Lookup::Inside | Lookup::AfterAtRest), "motion ran out while moving at t = {}", tk.t);
        let all = kin3s(&tk.s).iter().all(|(_, k)| k.p.iter().chain(k.v.iter()).chain(k.a.iter()).all(|v| v.is_finite()));
        assert!(all, "non-finite sample at t = {}", tk.t);
        // ZMP of the sampled three-mass motion (independent of the generator's own ZMP field).
        let zmp = three_mass_zmp(&tk.s.body, &tk.s.feet, p.body_mass_kg(), p.foot_mass_kg, p.gravity_m_per_s2)
            .unwrap_or_else(|| panic!("no ZMP at {}", tk.t));
        let feet = [(tk.s.feet[0].p[0], tk.s.feet[0].p[1], tk.s.feet_yaw[0].p), (tk.s.feet[1].p[0], tk.s.feet[1].p[1], tk.s.feet_yaw[1].p)];
        let m = zmp_margin(&zmp, &feet, tk.s.contact, &sole);
        if m < s.min_margin {
            s.min_margin = m;
            s.min_margin_at = tk.t;
        }
        if tk.s.contact == [true, true] {
            s.min_ds_margin = s.min_ds_margin.min(m);
        } else {
            s.min_ss_margin = s.min_ss_margin.min(m);
        }
        s.max_body_speed = s.max_body_speed.max(tk.s.body.v.xy().norm());
        if let Some(b) = tk.before_replan {
            s.replans += 1;
            let (dp, dv, da, what) = state_diff(&b, &tk.s);
            assert!(dp < 1e-9 && dv < 1e-8 && da < 1e-6, "replan at t = {} jumps: p {dp:e} v {dv:e} a {da:e} ({what})", tk.t);
            let w = &mut s.worst_replan_jump;
            *w = (w.0.max(dp), w.1.max(dv), w.2.max(da));
        }
        if i > 0 {
            let prev = &ticks[i - 1].s;
            s.max_cog_jerk = s.max_cog_jerk.max((tk.s.cog.a - prev.cog.a).amax() / DT);
            for f in 0..2 {
                s.max_foot_jerk = s.max_foot_jerk.max((tk.s.feet[f].a - prev.feet[f].a).amax() / DT);
            }
        }
    }
    s
}

fn report(name: &str, s: &Summary) {
    println!(
        "{name}: min ZMP margin {:.4} m (at t = {:.3} s; SS {:.4} m, DS {:.4} m), {} replans, largest replan jump p {:.1e} m v {:.1e} m/s a {:.1e} m/s², max CoG jerk {:.1} m/s³, max foot jerk {:.1} m/s³, max body speed {:.3} m/s",
        s.min_margin,
        s.min_margin_at,
        s.min_ss_margin,
        s.min_ds_margin,
        s.replans,
        s.worst_replan_jump.0,
        s.worst_replan_jump.1,
        s.worst_replan_jump.2,
        s.max_cog_jerk,
        s.max_foot_jerk,
        s.max_body_speed
    );
}

/// The phase boundaries inside every motion are C²: evaluate on both sides of each boundary.
fn check_boundaries(l: &Loop) {
    let m = &l.motion;
    for ph in m.phases() {
        for t in [ph.start_s, ph.end_s] {
            if t <= m.t0_s + 1e-6 || t >= m.end_s() - 1e-6 {
                continue;
            }
            let (a, _) = m.sample_at(t - 1e-7);
            let (b, _) = m.sample_at(t + 1e-7);
            let (dp, dv, da, what) = state_diff(&a, &b);
            assert!(dp < 1e-6 && dv < 1e-4 && da < 1e-2, "phase boundary {t}: p {dp:e} v {dv:e} a {da:e} ({what})");
        }
    }
}

#[test]
fn walking_in_place_is_feasible_and_c2() {
    let mut l = Loop::bvp();
    let ticks = run(&mut l, 10_000, walk(0.0), 0.1, 6.0, no_sensors);
    let s = summarize(&ticks);
    report("walking in place", &s);
    assert!(s.replans >= 7, "{} replans", s.replans);
    assert!(s.min_margin > 0.02, "ZMP margin {} m at t = {}", s.min_margin, s.min_margin_at);
    assert!(s.max_cog_jerk < 30.0, "{}", s.max_cog_jerk);
    let end = ticks.last().map(|t| t.state).unwrap_or_default();
    assert_eq!(end.phase, WalkingPhase::Standing, "stopped again");
    // In place: the feet never leave their spots horizontally.
    let max_dx = ticks.iter().map(|t| t.s.feet[0].p[0].abs().max(t.s.feet[1].p[0].abs())).fold(0.0, f64::max);
    assert!(max_dx < 1e-9, "{max_dx}");
    // Comes to rest over the middle of the feet.
    let last = ticks.last().map(|t| t.s).unwrap_or_default();
    assert!(last.cog.v.norm() < 1e-6 && last.cog.p.xy().norm() < 1e-6, "{:?}", last.cog);
}

#[test]
fn forward_walking_04m_08s_is_feasible_and_c2() {
    let mut l = Loop::bvp();
    let ticks = run(&mut l, 10_000, walk(0.4), 0.1, 5.0, no_sensors);
    let s = summarize(&ticks);
    report("forward 0.4 m / 0.8 s", &s);
    assert!(s.min_margin > 0.02, "ZMP margin {} m at t = {}", s.min_margin, s.min_margin_at);
    // Steady walking reaches the commanded mean speed 0.4 m / 0.8 s = 0.5 m/s.
    let v_mean = {
        let sel: Vec<&Tick> = ticks.iter().filter(|t| (3.0..4.6).contains(&t.t)).collect();
        (sel[sel.len() - 1].s.cog.p[0] - sel[0].s.cog.p[0]) / (sel[sel.len() - 1].t - sel[0].t)
    };
    assert!((v_mean - 0.5).abs() < 0.05, "mean speed {v_mean}");
    let end = ticks.last().map(|t| t.state).unwrap_or_default();
    assert_eq!(end.phase, WalkingPhase::Standing);
    let last = ticks.last().map(|t| t.s).unwrap_or_default();
    let mid = 0.5 * (last.feet[0].p + last.feet[1].p);
    assert!(last.cog.v.norm() < 1e-6 && (last.cog.p.xy() - mid.xy()).norm() < 1e-6, "rest over the feet");
    check_boundaries(&l);
}

#[test]
fn phase_boundaries_inside_a_motion_are_c2() {
    let mut l = Loop::bvp();
    // Stop in the middle of steady walking and inspect the motion planned at that step start.
    for (k, _) in (0..3000u64).enumerate() {
        l.tick(k as u64, &walk(0.4), &ContactSense::default());
        if l.motion.phase_count >= 4 {
            check_boundaries(&l);
        }
    }
}

#[test]
fn early_contact_stops_the_swing_foot_and_walking_goes_on() {
    // The ground under the landing point of step 4 (SS 3.32–3.96 s) is 2 cm higher than
    // planned: the swing foot reports contact as soon as its planned height drops below 2 cm
    // (at 3.803 s, 157 ms before the planned touch-down).
    let mut l = Loop::bvp();
    let sense = |t: f64, s: &MotionSample| {
        let mut c = ContactSense::default();
        if (3.6..3.96).contains(&t) {
            for f in 0..2 {
                if !s.contact[f] && s.feet[f].p[2] < 0.02 && s.feet[f].v[2] < 0.0 {
                    c.force_z_n[f] = 400.0;
                }
            }
        }
        c
    };
    let ticks = run(&mut l, 10_000, walk(0.4), 0.1, 5.0, sense);
    let early: Vec<&Tick> = ticks.iter().filter(|t| t.early).collect();
    assert_eq!(early.len(), 1, "one early contact");
    let te = early[0].t;
    let s = summarize(&ticks);
    report("forward with one early contact", &s);
    // The landing foot was stopped within a few ms and stayed above the planned ground.
    let landed = early[0].state.step.swing_foot.other(); // stance of the new step = the foot that landed
    let f = landed.index();
    let later: Vec<&Tick> = ticks.iter().filter(|t| t.t >= te + 0.03 && t.t < te + 0.15).collect();
    assert!(later.iter().all(|t| t.s.feet[f].v.norm() < 1e-9), "foot at rest 30 ms after the contact");
    let z = later[0].s.feet[f].p[2];
    assert!(z > 0.005 && z < 0.03, "foot rests near where it touched: z = {z}");
    assert!(s.min_margin > 0.0, "ZMP margin {} m at t = {}", s.min_margin, s.min_margin_at);
    let end = ticks.last().map(|t| t.state).unwrap_or_default();
    assert_eq!(end.phase, WalkingPhase::Standing, "walked on and stopped");
    assert!(end.step_index >= 8);
}

#[test]
fn turning_and_side_steps_stay_feasible() {
    let mut l = Loop::bvp();
    let cmd = WalkingCommand {
        walk: true,
        mode: CommandMode::Velocity,
        velocity_x_m_per_s: 0.3,
        velocity_y_m_per_s: 0.05,
        curvature_per_m: 0.5,
        ..Default::default()
    };
    let ticks = run(&mut l, 10_000, cmd, 0.1, 5.0, no_sensors);
    let s = summarize(&ticks);
    report("turning 0.3 m/s, κ = 0.5 1/m, 0.05 m/s sideways", &s);
    assert!(s.min_margin > 0.015, "ZMP margin {} m at t = {}", s.min_margin, s.min_margin_at);
    let yaw = ticks.last().map(|t| t.s.body_yaw.p).unwrap_or_default();
    assert!(yaw > 0.5, "turned left: {yaw} rad");
}

#[test]
fn preview_control_generator_for_ablation() {
    let mut l = Loop::new(PatternGenerator::preview(PatternParams::default()).unwrap_or_else(|e| panic!("{e}")));
    let ticks = run(&mut l, 10_000, walk(0.4), 0.1, 5.0, no_sensors);
    let s = summarize(&ticks);
    report("preview control, forward 0.4 m / 0.8 s", &s);
    assert!(s.min_margin > 0.0, "ZMP margin {} m at t = {}", s.min_margin, s.min_margin_at);
    let mut l = Loop::new(PatternGenerator::preview(PatternParams::default()).unwrap_or_else(|e| panic!("{e}")));
    let ticks = run(&mut l, 10_000, walk(0.0), 0.1, 6.0, no_sensors);
    let s = summarize(&ticks);
    report("preview control, walking in place", &s);
    assert!(s.min_margin > 0.0, "ZMP margin {} m at t = {}", s.min_margin, s.min_margin_at);
}

#[test]
fn without_zmp_modification_the_cog_diverges() {
    // Ablation of (2.13): the ideal ZMP alone, no end conditions.
    let p = PatternParams { zmp_modification: false, ..Default::default() };
    let mut l = Loop::new(PatternGenerator::bvp(p).unwrap_or_else(|e| panic!("{e}")));
    let ticks = run(&mut l, 3000, walk(0.0), 0.1, 6.0, no_sensors);
    let worst = ticks.iter().map(|t| t.s.body.p.y.abs()).fold(0.0, f64::max);
    println!("without ZMP modification: largest lateral body excursion {worst:.3} m within 3 s");
    assert!(worst > 0.3, "{worst}");
}

#[test]
fn stop_plan_ends_with_a_stop_step_and_standing() {
    let mut l = Loop::bvp();
    let ticks = run(&mut l, 9000, walk(0.4), 0.1, 3.0, no_sensors);
    let kinds: Vec<StepKind> =
        ticks.windows(2).filter(|w| w[1].state.step_index != w[0].state.step_index).map(|w| w[1].state.step.kind).collect();
    assert_eq!(kinds.first(), Some(&StepKind::Start));
    assert_eq!(kinds.last(), Some(&StepKind::Stop));
    assert!(kinds[1..kinds.len() - 1].iter().all(|k| *k == StepKind::Walk), "{kinds:?}");
}

#[test]
fn walk_stop_and_walk_again() {
    let mut l = Loop::bvp();
    let mut ticks = Vec::new();
    let mut last = MotionSample::default();
    for k in 0..14_000u64 {
        let t = k as f64 * DT;
        let cmd = if (0.1..2.5).contains(&t) || (6.5..9.0).contains(&t) { walk(0.4) } else { WalkingCommand::default() };
        let tk = l.tick(k, &cmd, &no_sensors(t, &last));
        last = tk.s;
        ticks.push(tk);
    }
    let s = summarize(&ticks);
    report("walk, stop, walk again", &s);
    assert!(s.min_margin > 0.02, "ZMP margin {} m at t = {}", s.min_margin, s.min_margin_at);
    let starts =
        ticks.windows(2).filter(|w| w[1].state.phase == WalkingPhase::StartWalking && w[0].state.phase == WalkingPhase::Standing).count();
    assert_eq!(starts, 2);
    assert_eq!(ticks.last().map(|t| t.state.phase), Some(WalkingPhase::Standing));
}
