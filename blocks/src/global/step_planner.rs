//! StepSequencePlanner: walking command → the current step and 3–9 future steps (thesis
//! section 3.2.3, Figure 3.4: "The step sequence planning uses the determined state together
//! with the walking command to calculate a step sequence ... The sequence consists of four to
//! ten future steps and is determined once after every completed step").
//!
//! Ports: inputs `command` (`gaitflow::WalkingCommand`, required), `state`
//! (`gaitflow::WalkingState`, required; from the walking state machine), event `step_start`
//! (`gaitflow::StepEvent`, optional: replans at once when it fires); output `plan`
//! (`gaitflow::StepPlan`). Runs at the global rate (50 Hz); it replans when the state machine
//! reports a new step (a completed step, sensed through `state.step_index` or the event),
//! and, while standing, when the command changes.
//!
//! Commands (section 3.2.3): velocity mode — per-step advance `Δx = v_x·T`, `Δy = v_y·T`,
//! heading change `Δθ = κ·Δx` (curvature κ); step-parameter mode — `Δx, Δy, Δθ` given. `T` is
//! the command's step time or `step_time_s`. The advance is limited to the kinematic limits
//! and changes by at most `max_length_change_m` / `max_rotation_change_rad` from step to step
//! (so starting from and stopping to standing ramps the step length, e.g. 0.2 → 0.4 m and
//! 0.4 → 0.2 → 0 → stop). Sideways, only the foot on the side of motion steps out (by `2Δy`),
//! the other one closes to the nominal width, so the feet never cross. A stop command ramps
//! the steps down to length 0 (feet side by side) and ends the plan with a stop step (a DS that
//! moves the ZMP to the middle of the feet). Walking in place is walking with zero length.
//!
//! The running step and the next one are never changed once the running step has started:
//! the pattern generator planned its two-step horizon (CoG, ZMP) with them at the step start.
//! A command therefore takes effect from the second step after the one running when it
//! arrives, and a stop always appears in the pattern generator's horizon one step before it
//! starts.
//!
//! Params (thesis values where it gives them, else documented estimates):
//! - `n_steps` — steps in a walking plan, 4..=10 (default 6).
//! - `step_time_s` — default step time DS + SS (0.8 s, the thesis's experiments: 7.1, 7.2).
//! - `ds_fraction` — DS share of the step time (0.2; estimate, the thesis gives none).
//! - `start_ds_s`, `stop_ds_s` — DS of the start and of the stop step (0.8 s each; estimates).
//! - `step_width_m` — nominal lateral foot distance (0.2 m; estimate for LOLA's hip width).
//! - `swing_height_m` — maximal swing-foot height (0.05 m; estimate).
//! - `cog_height_m` — reference CoG height (0.9 m; estimate for a 1.8 m tall robot, 3.2.1).
//! - `max_step_length_x_m` (0.6 m, the thesis's largest step, 3.3.3), `max_step_length_y_m`
//!   (0.15 m, estimate), `max_step_rotation_rad` (0.35 rad, estimate).
//! - `max_length_change_m` (0.2 m), `max_rotation_change_rad` (0.2 rad): ramp limits (estimates).
//! - `min_step_time_s` / `max_step_time_s` (0.5 / 1.5 s): accepted command step times.
//! - `first_swing_foot` — used when the command does not prefer a side (`Right`).

use crate::signals::{CommandMode, Foot, Pose2, Step, StepEvent, StepKind, StepPlan, WalkingCommand, WalkingPhase, WalkingState};
use gaitflow_framework::prelude::*;

/// The foothold of `step.swing_foot` given the stance foot pose: `s ⊕ (0, σw/2, 0) ⊕ (0, 0, θ)
/// ⊕ (Lx, σw/2 + Ly, 0)` (see [`Step`]). `σ = +1` for a left swing foot.
pub fn foothold(stance: Pose2, step: &Step) -> Pose2 {
    let sigma = step.swing_foot.side();
    let half = 0.5 * sigma * step.width_m;
    let (s0, c0) = stance.yaw_rad.sin_cos();
    // Midpoint between the feet, in the stance foot's heading.
    let mx = stance.x_m - s0 * half;
    let my = stance.y_m + c0 * half;
    let yaw = stance.yaw_rad + step.rotation_rad;
    let (s1, c1) = yaw.sin_cos();
    let (lx, ly) = (step.length_x_m, half + step.length_y_m);
    Pose2 { x_m: mx + c1 * lx - s1 * ly, y_m: my + s1 * lx + c1 * ly, yaw_rad: yaw }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StepPlannerParams {
    /// Steps in a walking plan (current + future), 4..=10.
    pub n_steps: usize,
    /// Default step time (DS + SS), s. Thesis experiments: 0.8 s.
    pub step_time_s: f64,
    /// DS share of the step time (estimate).
    pub ds_fraction: f64,
    /// DS of the first step (start-walking weight shift), s (estimate).
    pub start_ds_s: f64,
    /// DS of the stop step, s (estimate).
    pub stop_ds_s: f64,
    /// Nominal lateral distance of the foot centres, m (estimate).
    pub step_width_m: f64,
    /// Maximal swing-foot height, m (estimate).
    pub swing_height_m: f64,
    /// Reference CoG height, m (estimate).
    pub cog_height_m: f64,
    /// Largest forward step, m (thesis 3.3.3: 0.6 m).
    pub max_step_length_x_m: f64,
    /// Largest sideways advance per step, m (estimate).
    pub max_step_length_y_m: f64,
    /// Largest heading change per step, rad (estimate).
    pub max_step_rotation_rad: f64,
    /// Largest change of the step length from one step to the next, m (estimate).
    pub max_length_change_m: f64,
    /// Largest change of the heading change from one step to the next, rad (estimate).
    pub max_rotation_change_rad: f64,
    /// Shortest accepted command step time, s.
    pub min_step_time_s: f64,
    /// Longest accepted command step time, s.
    pub max_step_time_s: f64,
    /// First swing foot when the command prefers no side.
    pub first_swing_foot: Foot,
}

impl Default for StepPlannerParams {
    fn default() -> Self {
        StepPlannerParams {
            n_steps: 6,
            step_time_s: 0.8,
            ds_fraction: 0.2,
            start_ds_s: 0.8,
            stop_ds_s: 0.8,
            step_width_m: 0.2,
            swing_height_m: 0.05,
            cog_height_m: 0.9,
            max_step_length_x_m: 0.6,
            max_step_length_y_m: 0.15,
            max_step_rotation_rad: 0.35,
            max_length_change_m: 0.2,
            max_rotation_change_rad: 0.2,
            min_step_time_s: 0.5,
            max_step_time_s: 1.5,
            first_swing_foot: Foot::Right,
        }
    }
}

impl StepPlannerParams {
    /// Checks ranges; the error names the field and the value found.
    pub fn validate(&self) -> Result<(), String> {
        if !(crate::signals::MIN_PLAN_STEPS..=crate::signals::MAX_PLAN_STEPS).contains(&self.n_steps) {
            return Err(format!("n_steps must be in 4..=10, found {}", self.n_steps));
        }
        let pos = [
            ("step_time_s", self.step_time_s),
            ("start_ds_s", self.start_ds_s),
            ("stop_ds_s", self.stop_ds_s),
            ("step_width_m", self.step_width_m),
            ("cog_height_m", self.cog_height_m),
            ("min_step_time_s", self.min_step_time_s),
            ("max_step_time_s", self.max_step_time_s),
        ];
        for (n, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{n} must be finite and > 0, found {v}"));
            }
        }
        let nonneg = [
            ("swing_height_m", self.swing_height_m),
            ("max_step_length_x_m", self.max_step_length_x_m),
            ("max_step_length_y_m", self.max_step_length_y_m),
            ("max_step_rotation_rad", self.max_step_rotation_rad),
            ("max_length_change_m", self.max_length_change_m),
            ("max_rotation_change_rad", self.max_rotation_change_rad),
        ];
        for (n, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{n} must be finite and >= 0, found {v}"));
            }
        }
        if !(self.ds_fraction.is_finite() && (0.05..=0.5).contains(&self.ds_fraction)) {
            return Err(format!("ds_fraction must be in [0.05, 0.5], found {}", self.ds_fraction));
        }
        if self.min_step_time_s > self.max_step_time_s {
            return Err(format!("min_step_time_s ({}) must not exceed max_step_time_s ({})", self.min_step_time_s, self.max_step_time_s));
        }
        if !(self.min_step_time_s..=self.max_step_time_s).contains(&self.step_time_s) {
            return Err(format!("step_time_s ({}) must lie in [min_step_time_s, max_step_time_s]", self.step_time_s));
        }
        Ok(())
    }
}

/// Robot displacement per step in the heading frame (what the ramp limits act on).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Advance {
    pub dx_m: f64,
    pub dy_m: f64,
    pub dtheta_rad: f64,
    pub step_time_s: f64,
    /// Planned under a stop command (a closing step).
    pub closing: bool,
}

impl Advance {
    fn is_zero(&self) -> bool {
        self.dx_m.abs() < 1e-9 && self.dy_m.abs() < 1e-9 && self.dtheta_rad.abs() < 1e-9
    }
}

/// The step sequence planner (algorithm, no framework types).
#[derive(Clone, Debug)]
pub struct StepSequencePlanner {
    p: StepPlannerParams,
    plan: StepPlan,
    /// Advance of each plan slot (parallel to `plan.steps`).
    advances: [Advance; crate::signals::MAX_PLAN_STEPS],
    /// Step index and command the current plan was made for.
    planned_for: Option<(u64, bool, WalkingCommand)>,
}

fn clamp_abs(v: f64, lim: f64) -> f64 {
    if v.is_finite() { v.clamp(-lim, lim) } else { 0.0 }
}

fn ramp(from: f64, to: f64, max_change: f64) -> f64 {
    from + (to - from).clamp(-max_change, max_change)
}

impl StepSequencePlanner {
    pub fn new(p: StepPlannerParams) -> Result<Self, String> {
        p.validate()?;
        Ok(StepSequencePlanner {
            p,
            plan: StepPlan::default(),
            advances: [Advance::default(); crate::signals::MAX_PLAN_STEPS],
            planned_for: None,
        })
    }

    pub fn params(&self) -> &StepPlannerParams {
        &self.p
    }

    /// The current plan.
    pub fn plan(&self) -> &StepPlan {
        &self.plan
    }

    pub fn reset(&mut self) {
        self.plan = StepPlan::default();
        self.planned_for = None;
    }

    /// The per-step advance a command asks for, within the kinematic limits. A stop command
    /// asks for zero advance at the default step time.
    pub fn desired_advance(&self, c: &WalkingCommand) -> Advance {
        let t = if c.step_time_s.is_finite() && c.step_time_s > 0.0 {
            c.step_time_s.clamp(self.p.min_step_time_s, self.p.max_step_time_s)
        } else {
            self.p.step_time_s
        };
        if !c.walk {
            return Advance { step_time_s: t, ..Default::default() };
        }
        let (dx, dy, dth) = match c.mode {
            CommandMode::Velocity => {
                let dx = c.velocity_x_m_per_s * t;
                (dx, c.velocity_y_m_per_s * t, c.curvature_per_m * dx)
            }
            CommandMode::StepParameters => (c.step_length_x_m, c.step_length_y_m, c.step_rotation_rad),
        };
        Advance {
            dx_m: clamp_abs(dx, self.p.max_step_length_x_m),
            dy_m: clamp_abs(dy, self.p.max_step_length_y_m),
            dtheta_rad: clamp_abs(dth, self.p.max_step_rotation_rad),
            step_time_s: t,
            closing: false,
        }
    }

    fn make_step(&self, kind: StepKind, swing: Foot, a: &Advance) -> Step {
        let t = a.step_time_s;
        let ds = match kind {
            StepKind::Start => self.p.start_ds_s,
            StepKind::Stop => self.p.stop_ds_s,
            _ => t * self.p.ds_fraction,
        };
        let ss = if kind == StepKind::Stop { 0.0 } else { t * (1.0 - self.p.ds_fraction) };
        // Only the foot on the side of motion steps out sideways (by 2Δy), the other closes.
        let ly = if a.dy_m * swing.side() > 0.0 { 2.0 * a.dy_m } else { 0.0 };
        Step {
            index: 0,
            kind,
            swing_foot: swing,
            length_x_m: if kind == StepKind::Stop { 0.0 } else { a.dx_m },
            length_y_m: if kind == StepKind::Stop { 0.0 } else { ly },
            rotation_rad: if kind == StepKind::Stop { 0.0 } else { a.dtheta_rad },
            width_m: self.p.step_width_m,
            height_z_m: 0.0,
            swing_height_m: self.p.swing_height_m,
            ds_duration_s: ds,
            ss_duration_s: ss,
            cog_height_m: self.p.cog_height_m,
        }
    }

    fn first_swing(&self, a: &Advance) -> Foot {
        if a.dy_m > 1e-9 || (a.dy_m.abs() <= 1e-9 && a.dtheta_rad > 1e-9) {
            Foot::Left
        } else if a.dy_m < -1e-9 || a.dtheta_rad < -1e-9 {
            Foot::Right
        } else {
            self.p.first_swing_foot
        }
    }

    /// Appends future steps after the last plan step until the plan is full or ends in a stop.
    ///
    /// A stop comes only after a zero-length closing step (one planned under the stop
    /// command), so it is at least two steps after the running step and the pattern generators
    /// see it coming (the preview generator needs that lead time).
    fn extend(&mut self, cmd: &WalkingCommand) {
        let target = self.desired_advance(cmd);
        while (self.plan.count as usize) < self.p.n_steps {
            let n = self.plan.count as usize;
            let (prev, prev_adv) = match n.checked_sub(1) {
                Some(i) => (self.plan.steps[i], self.advances[i]),
                None => return,
            };
            if prev.kind == StepKind::Stop {
                return;
            }
            let swing = prev.swing_foot.other();
            let step = if !cmd.walk && prev_adv.is_zero() && prev_adv.closing && prev.kind != StepKind::Stand {
                (
                    self.make_step(StepKind::Stop, swing, &Advance { step_time_s: target.step_time_s, ..Default::default() }),
                    Advance::default(),
                )
            } else {
                let a = Advance {
                    dx_m: ramp(prev_adv.dx_m, target.dx_m, self.p.max_length_change_m),
                    dy_m: ramp(prev_adv.dy_m, target.dy_m, self.p.max_length_change_m),
                    dtheta_rad: ramp(prev_adv.dtheta_rad, target.dtheta_rad, self.p.max_rotation_change_rad),
                    step_time_s: target.step_time_s,
                    closing: !cmd.walk,
                };
                (self.make_step(StepKind::Walk, swing, &a), a)
            };
            if !self.plan.push(step.0) {
                return;
            }
            self.advances[n] = step.1;
        }
    }

    /// Recomputes the plan if needed; returns true if it changed.
    ///
    /// Standing: a walking command gives a plan that starts with a start step at index
    /// `state.step_index + 1`; a stop command an empty plan. Walking: after every completed
    /// step (new `state.step_index`) the current step is kept and the future steps are
    /// recomputed from `command`; the next step is kept as well. `force` replans the future
    /// steps now (an event fired).
    pub fn update(&mut self, cmd: &WalkingCommand, state: &WalkingState, force: bool) -> bool {
        let standing = state.phase == WalkingPhase::Standing;
        let key = (state.step_index, standing, *cmd);
        if standing {
            if self.planned_for == Some(key) && !force {
                return false;
            }
            self.planned_for = Some(key);
            self.plan.clear(state.step_index + 1);
            if cmd.walk {
                let target = self.desired_advance(cmd);
                let first = self.first_swing(&target);
                let a = Advance {
                    dx_m: ramp(0.0, target.dx_m, self.p.max_length_change_m),
                    dy_m: ramp(0.0, target.dy_m, self.p.max_length_change_m),
                    dtheta_rad: ramp(0.0, target.dtheta_rad, self.p.max_rotation_change_rad),
                    step_time_s: target.step_time_s,
                    closing: false,
                };
                let s = self.make_step(StepKind::Start, first, &a);
                self.plan.push(s);
                self.advances[0] = a;
                self.extend(cmd);
            }
            return true;
        }
        // Walking: replan once per step (or when forced).
        let same_step = matches!(self.planned_for, Some((i, false, _)) if i == state.step_index);
        if same_step && !force {
            return false;
        }
        self.planned_for = Some(key);
        // Keep the running step and the next one as they were planned (the pattern generator
        // planned its two-step horizon with them at the step start); recompute the rest.
        let mut keep = [(Step::default(), Advance::default()); 2];
        let mut n_keep = 0;
        for (j, slot) in keep.iter_mut().enumerate() {
            let idx = state.step_index + j as u64;
            match self.plan.get(idx).copied() {
                Some(s) => {
                    *slot = (s, self.advances[(idx - self.plan.first_index) as usize]);
                    n_keep += 1;
                    if s.kind == StepKind::Stop {
                        break;
                    }
                }
                None if j == 0 => {
                    // The state machine runs a step this planner never planned (it was
                    // restarted, or made a stop of its own): describe it from the state.
                    let mut s = state.step;
                    s.index = state.step_index;
                    let a = Advance {
                        dx_m: s.length_x_m,
                        dy_m: 0.0,
                        dtheta_rad: s.rotation_rad,
                        step_time_s: self.p.step_time_s,
                        closing: false,
                    };
                    *slot = (s, a);
                    n_keep = 1;
                    if s.kind == StepKind::Stop {
                        break;
                    }
                }
                None => break,
            }
        }
        self.plan.clear(state.step_index);
        for (j, (s, a)) in keep.iter().take(n_keep).enumerate() {
            self.plan.push(*s);
            self.advances[j] = *a;
        }
        self.extend(cmd);
        true
    }
}

/// Block adapter: see the module doc.
pub struct StepSequencePlannerBlock {
    planner: StepSequencePlanner,
    command: In<WalkingCommand>,
    state: In<WalkingState>,
    step_start: EventIn<StepEvent>,
    plan: Out<StepPlan>,
}

impl BlockKind for StepSequencePlannerBlock {
    const KIND: &'static str = "StepSequencePlanner";
    const SOURCE: &'static str = include_str!("step_planner.rs");
    type Params = StepPlannerParams;

    fn build(p: StepPlannerParams, b: &mut Build<'_>) -> Result<Self, String> {
        let planner = StepSequencePlanner::new(p)?;
        Ok(StepSequencePlannerBlock {
            planner,
            command: b.input("command", "walking command (velocity + curvature, or step parameters)"),
            state: b.input("state", "walking state machine output (current step, phase)"),
            step_start: b.event_in("step_start", "optional: replan the future steps when a step starts"),
            plan: b.output("plan", "current step and 3–9 future steps"),
        })
    }
}

impl Block for StepSequencePlannerBlock {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let force = cx.pulses(&self.step_start) > 0;
        let cmd = *cx.get(&self.command);
        let state = *cx.get(&self.state);
        if self.planner.update(&cmd, &state, force) {
            let plan = *self.planner.plan();
            cx.set(&self.plan, plan);
        }
        Ok(())
    }

    fn reset(&mut self) {
        self.planner.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walk(lx: f64) -> WalkingCommand {
        WalkingCommand { walk: true, mode: CommandMode::StepParameters, step_length_x_m: lx, step_time_s: 0.8, ..Default::default() }
    }

    fn standing(idx: u64) -> WalkingState {
        WalkingState { phase: WalkingPhase::Standing, step_index: idx, ..Default::default() }
    }

    fn walking(idx: u64) -> WalkingState {
        WalkingState {
            phase: WalkingPhase::DoubleSupport,
            step_index: idx,
            step: Step { index: idx, kind: StepKind::Walk, ..Default::default() },
            ..Default::default()
        }
    }

    #[test]
    fn foothold_composition() {
        let stance = Pose2 { x_m: 0.0, y_m: -0.1, yaw_rad: 0.0 };
        let s = Step { swing_foot: Foot::Left, length_x_m: 0.4, width_m: 0.2, ..Default::default() };
        let f = foothold(stance, &s);
        assert!((f.x_m - 0.4).abs() < 1e-12 && (f.y_m - 0.1).abs() < 1e-12 && f.yaw_rad == 0.0);
        // Turning in place rotates about the midpoint of the feet.
        let turn = Step { swing_foot: Foot::Left, rotation_rad: 0.3, width_m: 0.2, ..Default::default() };
        let f = foothold(stance, &turn);
        assert!((f.x_m + 0.1 * 0.3f64.sin()).abs() < 1e-12 && (f.y_m - 0.1 * 0.3f64.cos()).abs() < 1e-12);
        let back = foothold(f, &Step { swing_foot: Foot::Right, rotation_rad: 0.3, width_m: 0.2, ..Default::default() });
        assert!((back.x_m.hypot(back.y_m) - 0.1).abs() < 1e-12, "stays on the circle about the midpoint: {back:?}");
    }

    #[test]
    fn forward_walking_defaults_and_ramp() {
        let mut pl = StepSequencePlanner::new(StepPlannerParams::default()).unwrap_or_else(|e| panic!("{e}"));
        assert!(pl.update(&walk(0.4), &standing(0), false));
        let p = *pl.plan();
        assert_eq!(p.first_index, 1);
        assert_eq!(p.count, 6);
        assert_eq!(p.steps[0].kind, StepKind::Start);
        assert!((p.steps[0].ds_duration_s - 0.8).abs() < 1e-12);
        let lens: Vec<f64> = p.steps().iter().map(|s| s.length_x_m).collect();
        assert_eq!(lens, vec![0.2, 0.4, 0.4, 0.4, 0.4, 0.4]);
        for s in &p.steps()[1..] {
            assert!((s.duration_s() - 0.8).abs() < 1e-12 && (s.ds_duration_s - 0.16).abs() < 1e-12);
        }
        let feet: Vec<Foot> = p.steps().iter().map(|s| s.swing_foot).collect();
        assert_eq!(feet[..3], [Foot::Right, Foot::Left, Foot::Right]);
        // Same state and command: nothing to do.
        assert!(!pl.update(&walk(0.4), &standing(0), false));
    }

    #[test]
    fn replans_after_every_step_and_keeps_the_current_one() {
        let mut pl = StepSequencePlanner::new(StepPlannerParams::default()).unwrap_or_else(|e| panic!("{e}"));
        pl.update(&walk(0.4), &standing(0), false);
        let before = *pl.plan();
        assert!(pl.update(&walk(0.4), &walking(2), false));
        assert_eq!(pl.plan().first_index, 2);
        assert_eq!(pl.plan().steps[..2], before.steps[1..3], "the running and the next step are kept");
        assert!(!pl.update(&walk(0.4), &walking(2), false), "once per step");
        // A stop command ramps down: 0.4, 0.4 (kept) -> 0.2 -> 0.0 -> stop.
        assert!(pl.update(&WalkingCommand::default(), &walking(3), false));
        let p = *pl.plan();
        let kinds: Vec<StepKind> = p.steps().iter().map(|s| s.kind).collect();
        assert_eq!(kinds, vec![StepKind::Walk, StepKind::Walk, StepKind::Walk, StepKind::Walk, StepKind::Stop]);
        let lens: Vec<f64> = p.steps().iter().map(|s| s.length_x_m).collect();
        assert_eq!(lens, vec![0.4, 0.4, 0.2, 0.0, 0.0]);
        assert_eq!(p.steps[4].ss_duration_s, 0.0);
        // Walking in place, a stop comes after a closing step planned under the stop command.
        let mut pl = StepSequencePlanner::new(StepPlannerParams::default()).unwrap_or_else(|e| panic!("{e}"));
        pl.update(&walk(0.0), &standing(0), false);
        pl.update(&WalkingCommand::default(), &walking(1), false);
        let kinds: Vec<StepKind> = pl.plan().steps().iter().map(|s| s.kind).collect();
        assert_eq!(kinds, vec![StepKind::Start, StepKind::Walk, StepKind::Walk, StepKind::Stop]);
    }

    #[test]
    fn walking_in_place_and_lateral_steps() {
        let mut pl = StepSequencePlanner::new(StepPlannerParams::default()).unwrap_or_else(|e| panic!("{e}"));
        pl.update(&walk(0.0), &standing(0), false);
        assert!(pl.plan().steps().iter().all(|s| s.length_x_m == 0.0 && s.length_y_m == 0.0));
        let side = WalkingCommand { walk: true, mode: CommandMode::Velocity, velocity_y_m_per_s: 0.1, ..Default::default() };
        pl.update(&side, &standing(5), false);
        let p = *pl.plan();
        assert_eq!(p.steps[0].swing_foot, Foot::Left, "steps out to the side of motion first");
        for s in p.steps() {
            match s.swing_foot {
                Foot::Left => assert!(s.length_y_m > 0.0),
                Foot::Right => assert_eq!(s.length_y_m, 0.0),
            }
        }
    }

    #[test]
    fn velocity_with_curvature() {
        let pl = StepSequencePlanner::new(StepPlannerParams::default()).unwrap_or_else(|e| panic!("{e}"));
        let c = WalkingCommand { walk: true, velocity_x_m_per_s: 0.5, curvature_per_m: 0.5, ..Default::default() };
        let a = pl.desired_advance(&c);
        assert!((a.dx_m - 0.4).abs() < 1e-12 && (a.dtheta_rad - 0.2).abs() < 1e-12 && (a.step_time_s - 0.8).abs() < 1e-12);
        let fast = WalkingCommand { walk: true, velocity_x_m_per_s: 5.0, ..Default::default() };
        assert!((pl.desired_advance(&fast).dx_m - 0.6).abs() < 1e-12, "clamped to the largest step");
    }

    #[test]
    fn rejects_bad_params() {
        assert!(StepSequencePlanner::new(StepPlannerParams { n_steps: 3, ..Default::default() }).is_err());
        assert!(StepSequencePlanner::new(StepPlannerParams { ds_fraction: 0.9, ..Default::default() }).is_err());
        assert!(StepSequencePlanner::new(StepPlannerParams { step_time_s: f64::NAN, ..Default::default() }).is_err());
    }
}
