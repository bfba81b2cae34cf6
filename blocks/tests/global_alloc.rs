//! The global control allocates nothing per step once running: the 1 kHz state machine and
//! sampling, the 50 Hz planner, and the pattern generator's replans (into a motion whose
//! capacity was reserved once).

use gaitflow_blocks::global::state_machine::{ContactSense, StateMachineParams};
use gaitflow_blocks::global::step_planner::StepPlannerParams;
use gaitflow_blocks::global::{PatternGenerator, PatternParams, StepSequencePlanner, WalkingStateMachine};
use gaitflow_blocks::signals::{CommandMode, PlannedMotion, StepPlan, WalkingCommand};
mod common;
use common::allocations;

#[global_allocator]
static A: common::Counting = common::Counting;

#[test]
fn walking_allocates_nothing_per_step() {
    let mut fsm = WalkingStateMachine::new(StateMachineParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut planner = StepSequencePlanner::new(StepPlannerParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut bvp = PatternGenerator::bvp(PatternParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut preview = PatternGenerator::preview(PatternParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut m1 = PlannedMotion::default();
    m1.samples.reserve(bvp.max_samples());
    let mut m2 = PlannedMotion::default();
    m2.samples.reserve(preview.max_samples());
    let cmd =
        WalkingCommand { walk: true, mode: CommandMode::StepParameters, step_length_x_m: 0.4, step_time_s: 0.8, ..Default::default() };
    let mut plan = StepPlan::default();
    let mut replans = 0;
    let mut acc = 0.0;
    let mut before = usize::MAX;
    for k in 0..6000u64 {
        if k == 10 {
            before = allocations();
        }
        let t = k as f64 * 1e-3;
        if k.is_multiple_of(20) && planner.update(&cmd, fsm.state(), false) {
            plan = *planner.plan();
        }
        let ev = fsm.step(t, 1e-3, &plan, &ContactSense::default());
        if let Some(e) = ev.step_start {
            let st = *fsm.state();
            bvp.plan(t, &e, &st, &plan, &mut m1);
            preview.plan(t, &e, &st, &plan, &mut m2);
            replans += 1;
        }
        acc += m1.sample_at(t).0.cog.p[0] + m2.sample_at(t).0.cog.p[0];
    }
    let n = allocations().saturating_sub(before);
    assert_ne!(before, usize::MAX, "the counted part ran");
    assert!(replans >= 7 && acc.is_finite());
    assert_eq!(n, 0, "allocations while walking");
}
