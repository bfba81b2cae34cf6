//! Shared by the prediction tests: realistic planned motions from the global control in plain
//! Rust (state machine 1 kHz, step planner 50 Hz with the graph's logical-execution-time
//! delays, ideal pattern generator at every step start), as `global_pattern.rs` builds them.
#![allow(dead_code)]

use gaitflow_blocks::global::state_machine::{ContactSense, StateMachineParams};
use gaitflow_blocks::global::step_planner::StepPlannerParams;
use gaitflow_blocks::global::{PatternGenerator, PatternParams, StepSequencePlanner, WalkingStateMachine};
use gaitflow_blocks::signals::{CommandMode, PlannedMotion, StepKind, StepPlan, WalkingCommand, WalkingState};

const DT: f64 = 1e-3;
const GLOBAL_PERIOD: u64 = 20;

/// The motions planned at every step start while walking with step length `lx` (0 = in place,
/// 0.8 s steps) from t = 0.1 s for `seconds`, with the kind of the step each one starts.
pub fn walking_motions(lx: f64, seconds: f64) -> Vec<(StepKind, PlannedMotion)> {
    let mut fsm = WalkingStateMachine::new(StateMachineParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut planner = StepSequencePlanner::new(StepPlannerParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut generator = PatternGenerator::bvp(PatternParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut motion = PlannedMotion::default();
    motion.samples.reserve(generator.max_samples());
    let mut plan_visible = StepPlan::default();
    let mut pending: Vec<(u64, StepPlan)> = Vec::new();
    let mut seen = WalkingState::default();
    let cmd = WalkingCommand { walk: true, mode: CommandMode::StepParameters, step_length_x_m: lx, step_time_s: 0.8, ..Default::default() };
    let mut out = Vec::new();
    let n = (seconds / DT) as u64;
    for k in 0..n {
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
            generator.plan(t, &e, &state, &plan_visible, &mut motion);
            assert!(!motion.fault, "pattern fault at t = {t}");
            out.push((e.kind, motion.clone()));
        }
        seen = *fsm.state();
    }
    out
}

/// A motion of steady walking in place: the one planned at the start of the fourth walking
/// step (DS, then SS of the right foot... whichever swings; two steps of 0.8 s).
pub fn walking_in_place() -> PlannedMotion {
    let ms = walking_motions(0.0, 5.0);
    let walks: Vec<&PlannedMotion> = ms.iter().filter(|(k, _)| *k == StepKind::Walk).map(|(_, m)| m).collect();
    assert!(walks.len() >= 4, "{} walking steps", walks.len());
    walks[3].clone()
}
