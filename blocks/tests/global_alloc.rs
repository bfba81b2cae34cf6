//! The global control allocates nothing per step once running: the 1 kHz state machine and
//! sampling, the 50 Hz planner, and the pattern generator's replans (into a motion whose
//! capacity was reserved once).

use gaitflow_blocks::global::state_machine::{ContactSense, StateMachineParams};
use gaitflow_blocks::global::step_planner::StepPlannerParams;
use gaitflow_blocks::global::{PatternGenerator, PatternParams, StepSequencePlanner, WalkingStateMachine};
use gaitflow_blocks::signals::{CommandMode, PlannedMotion, StepPlan, WalkingCommand};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

struct Counting;
static COUNT: AtomicUsize = AtomicUsize::new(0);
static ARMED: AtomicBool = AtomicBool::new(false);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if ARMED.load(Ordering::Relaxed) {
            COUNT.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if ARMED.load(Ordering::Relaxed) {
            COUNT.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Counting = Counting;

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
    for k in 0..6000u64 {
        if k == 10 {
            ARMED.store(true, Ordering::SeqCst);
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
    ARMED.store(false, Ordering::SeqCst);
    assert!(replans >= 7 && acc.is_finite());
    assert_eq!(COUNT.load(Ordering::SeqCst), 0, "allocations while walking");
}
