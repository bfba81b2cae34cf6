//! Global control (thesis section 3.2.3, Figure 3.4): the walking state machine, the step
//! sequence planner and the ideal pattern generator, which turn walking commands into the
//! ideal motion `w_d` and forces `λ_d`, ρ for the local control and into the planned motion the
//! prediction models of chapter 4 need.
//!
//! | file | block kind | rate |
//! |---|---|---|
//! | [`command`] | `WalkingCommandSchedule` (scripted operator) | global (50 Hz) |
//! | [`state_machine`] | `WalkingStateMachine` | local (1 kHz) |
//! | [`step_planner`] | `StepSequencePlanner` | global (50 Hz) |
//! | [`pattern`] | `IdealPatternGenerator` (CoG BVP with ZMP modification (2.13)) | triggered by `step_start` |
//! | [`preview`] | `PreviewPatternGenerator` (Kajita preview control (2.14), ablation) | triggered by `step_start` |
//! | [`sampler`] | `PatternSampler` (`w_d`, `λ_d`, ρ at the local rate) | local (1 kHz) |
//!
//! Helpers without blocks: [`quintic`] (fifth-order polynomials), [`motion`] (evaluating a
//! `PlannedMotion`, three-mass ZMP), [`support`] (support polygon, ZMP margin).
//!
//! Frames (signals module doc): the `WalkingCommand` and the `Step` parameters are relative to
//! the robot (heading frame: `Lx` along the heading, `Ly` to the left, rotations); the state
//! machine's inputs are scalars (vertical forces, contact switches); footholds, the
//! `PlannedMotion`, `w_d`, `λ_d` and the ZMP are in the planning frame `P`; the desired
//! inclination is body-frame. `yaw_invariance.rs` checks the planning-frame algorithms
//! (`to_local`, `foothold`, the sampler, the BVP pattern generator) against a yaw of the scene.
//!
//! Data flow: `command → StepSequencePlanner → plan → WalkingStateMachine (+ contact sensors)
//! → state, step_start → pattern generator → motion → PatternSampler → w_d, λ_d, ρ`. The planner
//! sees the state one 50 Hz period late and its plan reaches the 1 kHz blocks one period later
//! (logical execution time); the plan always holds at least the next three steps, so the state
//! machine and the pattern generator never wait for it.

pub mod command;
pub mod motion;
pub mod pattern;
pub mod preview;
pub mod quintic;
pub mod sampler;
pub mod state_machine;
pub mod step_planner;
pub mod support;
#[cfg(test)]
mod yaw_invariance;
#[cfg(test)]
pub(crate) mod yaw_support;

pub use command::WalkingCommandSchedule;
pub use pattern::{IdealPatternGenerator, PatternGenerator, PatternParams};
pub use preview::{PreviewController, PreviewPatternGenerator};
pub use sampler::PatternSampler;
pub use state_machine::{WalkingStateMachine, WalkingStateMachineBlock};
pub use step_planner::{StepSequencePlanner, StepSequencePlannerBlock};

/// Registers the global-control block kinds.
pub fn register(r: &mut gaitflow_framework::Registry) {
    r.add::<WalkingCommandSchedule>()
        .add::<WalkingStateMachineBlock>()
        .add::<StepSequencePlannerBlock>()
        .add::<IdealPatternGenerator>()
        .add::<PreviewPatternGenerator>()
        .add::<PatternSampler>();
}
