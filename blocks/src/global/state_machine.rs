//! WalkingStateMachine: coordinates the global control (thesis section 3.2.3: "a finite state
//! machine that can change its state between standing, start walking, walking and stop
//! walking. The walking-state is further partitioned in a Single Support (SS) phase, a Double
//! Support (DS) phase and a contact event when the current swing leg touches the ground").
//!
//! Ports: input `plan` (`gaitflow::StepPlan`, required), optional inputs `foot_force_z_n`
//! (`[f64; 2]`, measured vertical foot forces `[right, left]`, N) and `contact_switch`
//! (`[bool; 2]`, contact switches of the soles), `foot_wrenches` (`gaitflow::FootWrenches`,
//! measured, for the contact plausibility check), `fault` (bool) and pulse `reset` (see
//! Faults below); outputs `state` (`gaitflow::WalkingState`), `halted` (bool, fault latched);
//! event outputs `step_start` and `touch_down` (payload `gaitflow::StepEvent`) and
//! `phase_change` (payload `gaitflow::WalkingPhase`, the new phase). Runs at the local rate
//! (1 kHz) so that a contact is seen in the millisecond it happens.
//!
//! Transitions (a step is DS then SS, see `gaitflow::Step`):
//!
//! ```text
//! Standing ──plan holds a start step k──▶ StartWalking (DS of k)            step_start(k)
//! StartWalking / DoubleSupport ──DS time over──▶ SingleSupport (lift-off)
//! SingleSupport ──SS time over, or early contact──▶ touch_down(k), then step k+1:
//!     walk step ──▶ DoubleSupport                                            step_start(k+1)
//!     stop step ──▶ StopWalking                                              step_start(k+1)
//!     missing   ──▶ StopWalking with `fallback_stop_ds_s`, state.fault = true
//! StopWalking ──DS time over──▶ Standing
//! ```
//!
//! Early contact (event-based control, Buschmann et al. 2012, cited in 3.2.3): in SS, once
//! `early_contact_min_ss_fraction` of the swing has passed, a vertical force on the swing foot
//! above `contact_force_threshold_n` or a closed contact switch ends the SS phase before the
//! planned transition: the touch-down event carries `early_contact = true` and the next DS
//! starts at once (section 6.4.4: "If the detected contact state of the current swing leg
//! switches to closed before the planned step time is passed, the next double support phase is
//! initiated"). That DS is longer by the time the contact came early (`state.early_by_s`), so
//! it ends — and the rest of the plan runs — at the planned times; the pattern generator holds
//! the ZMP on the old stance foot for that time, which keeps the CoG plan nearly unchanged.
//!
//! Contact plausibility (not in the thesis; added after a stubbed toe was taken for a
//! touch-down, see `graphs/sweeps/obstacles.ron`): with the optional input `foot_wrenches`
//! wired, a closed contact switch counts only if the swing foot's measured force lies in a
//! cone around the sole normal, `‖F_xy‖ ≤ contact_max_tangential_ratio · F_z`. A foot set down
//! on ground with friction coefficient μ < 1 has `‖F_xy‖ ≤ μ F_z`; a toe pressed against a
//! vertical wall (the front face of an obstacle) has `F_z ≤ μ ‖F_xy‖`, i.e. `‖F_xy‖ ≥ F_z / μ`.
//! The default ratio 1 (a 45° cone) separates the two for any μ < 1. By default the check
//! guards only the switch: a vertical force above `contact_force_threshold_n` counts without
//! it, because at a ground impact the first millisecond's tangential force can exceed F_z
//! (measured in simulation: F = (62, 202, 185) N at a touch-down on the floor); checking it
//! delays such touch-downs by a tick (it changed 16 of 48 sampled push-recovery runs of
//! graphs/sweeps/push_recovery_more.ron, the switch-only check 1 of 48). Near obstacles a toe
//! can rub a wall hard enough for friction alone to carry more than that threshold;
//! `check_force_contacts: true` applies the check to the force path too (as
//! graphs/obstacle_push.ron does). The force is taken in the frame the wrench is given in (world-aligned in simulation, the sole frame on
//! the robot); for a foot near flat on the ground the two agree. While the input is unwired
//! (it then reads NaN) or non-finite, the check is skipped.
//!
//! Early-contact confirmation (not in the thesis; off by default, `early_contact_confirm_s:
//! 0`): an early contact ends the SS phase only once the swing foot's contact has lasted
//! `early_contact_confirm_s` without a break (counted from the first tick it is seen after
//! the arming fraction); a foot that lands on a bump and tips off it again within that time
//! does not start the DS. The planned SS end is never delayed by it. See docs/robustness.md,
//! class 4, for what it was measured to do.
//!
//! A late contact does not end the SS phase later: the SS phase ends at its planned time, and
//! `state.late_contact` reports that the swing foot had no sensed contact then (only once any
//! contact was ever sensed, i.e. when sensors are wired).
//!
//! Late-contact hold (not in the thesis; off by default, `late_contact_hold_max_s: 0`): when a
//! DS is due to end while the foot that is to carry the robot through the next SS (the stance
//! foot, the other one than the step's swing foot) has no load (`F_z` not above
//! `contact_force_threshold_n`), the machine does not lift the only loaded foot: it restarts
//! the step's DS for `late_contact_hold_step_s` (`step_start` fires again for the same step,
//! so the pattern generator replans from the current state with the swing foot kept down and
//! every later step shifted), and repeats while the stance foot stays unloaded, up to
//! `late_contact_hold_max_s` in all; then the SS starts as planned. Only with sensors wired (a
//! contact was ever sensed), and never while halted. Why it exists: after a lateral push the
//! roll lifts the foot that just landed, and the machine lifts the other, loaded one, so the
//! robot drops onto a foot that is still in the air (docs/robustness.md, class 1). Why it is
//! off: measured on the full stack it does not pay (docs/robustness.md, "Late-contact hold") —
//! it delays the fall of that push but postpones recovery steps elsewhere, and over 32 pushes
//! it loses runs (12 N s: 2 falls without, 4 with a 0.1 s and 5 with a 0.2 s hold) and saves
//! none.
//!
//! Faults (optional input `fault`, bool, level; optional pulse input `reset`). The hardware
//! blocks raise fault outputs (EtherCAT bus watchdog / drive fault / SubDevice left OP; a
//! stale, flagged or gapped CAN IMU or foot board); wired here (through an `Any` block when
//! there are several), they stop walking. The thesis leaves the reaction open ("a state
//! machine that triggers an appropriate recovery or if necessary safe shutdown behavior",
//! chapter 7); the choice made here is the conservative one for a biped:
//! - a fault while walking (any phase but `Standing`) LATCHES (`halted` output,
//!   `state.fault = true`); the machine then takes no further step of the plan: a swing in
//!   progress is finished (a biped cannot stop in single support; the foot lands where it was
//!   planned, early contact still counts), and at that touch-down — or at the touch-down of
//!   the step whose double support was running, whose CoG motion the pattern generator has
//!   already committed to — the machine starts the fallback stop (`fallback_stop_ds_s` of
//!   double support into the standing pose, the same as for a plan that runs out) and ends in
//!   `Standing`. It never starts walking again while latched, whatever the plan says; only a
//!   pulse on `reset` clears the latch (a reset while the fault input is still raised and the
//!   robot not yet standing latches again in the next tick).
//! - a fault while `Standing` (and not latched) only blocks the start while it is raised:
//!   the robot does not start walking on a stale or faulty sensor, and a sensor that was not
//!   yet fresh at power-up does not need a reset once it is.
//!
//! With `fault` unwired the machine behaves exactly as without this feature.
//!
//! At its first step the machine fires `step_start` for the standing pose (kind `Stand`, index
//! 0) so that the pattern generator produces the initial standing pattern.
//!
//! Params: `contact_force_threshold_n` (100 N ≈ 1/6 of LOLA's weight, estimate),
//! `use_contact_switches` (true), `early_contact` (true: enable the event-based transition),
//! `early_contact_min_ss_fraction` (0.5, estimate), `fallback_stop_ds_s` (0.8 s),
//! `contact_max_tangential_ratio` (1) and `check_force_contacts` (false), see Contact
//! plausibility; `late_contact_hold_max_s` (0: off) and `late_contact_hold_step_s` (0.02 s),
//! see Late-contact hold; `early_contact_confirm_s` (0: off), see Early-contact confirmation.

use crate::local::FootWrenches;
use crate::signals::{Foot, Step, StepEvent, StepKind, StepPlan, WalkingPhase, WalkingState};
use gaitflow_framework::prelude::*;
use nalgebra::Vector3;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StateMachineParams {
    /// Vertical swing-foot force that counts as contact, N (estimate).
    pub contact_force_threshold_n: f64,
    /// A closed contact switch of the swing foot counts as contact.
    pub use_contact_switches: bool,
    /// Enables the early-contact transition (and the late-contact flag).
    pub early_contact: bool,
    /// Share of the SS phase during which contacts are ignored (the foot is lifting off).
    pub early_contact_min_ss_fraction: f64,
    /// DS of the stop the machine makes when the plan lacks the next step, s.
    pub fallback_stop_ds_s: f64,
    /// Largest `‖F_xy‖ / F_z` of the swing foot's measured force for which a closed contact
    /// switch counts (contact plausibility, module doc).
    pub contact_max_tangential_ratio: f64,
    /// Apply the plausibility check to the force path (`F_z` above the threshold) too.
    pub check_force_contacts: bool,
    /// Late-contact hold (module doc): the longest time the lift-off of a step's swing foot
    /// is postponed while its stance foot carries no load, s; 0 (the default) turns it off.
    pub late_contact_hold_max_s: f64,
    /// The DS is extended in pieces of this length while the hold lasts, s.
    pub late_contact_hold_step_s: f64,
    /// Early-contact confirmation (module doc): an early contact ends the SS phase only once
    /// the swing foot's contact has lasted this long without a break, s; 0 (the default): at
    /// the first tick with contact.
    pub early_contact_confirm_s: f64,
}

impl Default for StateMachineParams {
    fn default() -> Self {
        StateMachineParams {
            contact_force_threshold_n: 100.0,
            use_contact_switches: true,
            early_contact: true,
            early_contact_min_ss_fraction: 0.5,
            fallback_stop_ds_s: 0.8,
            contact_max_tangential_ratio: 1.0,
            check_force_contacts: false,
            late_contact_hold_max_s: 0.0,
            late_contact_hold_step_s: 0.02,
            early_contact_confirm_s: 0.0,
        }
    }
}

impl StateMachineParams {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.contact_force_threshold_n.is_finite() && self.contact_force_threshold_n > 0.0) {
            return Err(format!("contact_force_threshold_n must be finite and > 0, found {}", self.contact_force_threshold_n));
        }
        if !(0.0..=1.0).contains(&self.early_contact_min_ss_fraction) {
            return Err(format!("early_contact_min_ss_fraction must be in [0, 1], found {}", self.early_contact_min_ss_fraction));
        }
        if !(self.fallback_stop_ds_s.is_finite() && self.fallback_stop_ds_s > 0.0) {
            return Err(format!("fallback_stop_ds_s must be finite and > 0, found {}", self.fallback_stop_ds_s));
        }
        if !(self.contact_max_tangential_ratio.is_finite() && self.contact_max_tangential_ratio > 0.0) {
            return Err(format!("contact_max_tangential_ratio must be finite and > 0, found {}", self.contact_max_tangential_ratio));
        }
        if !(self.late_contact_hold_max_s.is_finite() && self.late_contact_hold_max_s >= 0.0) {
            return Err(format!("late_contact_hold_max_s must be finite and >= 0, found {}", self.late_contact_hold_max_s));
        }
        if !(self.late_contact_hold_step_s.is_finite() && self.late_contact_hold_step_s > 0.0) {
            return Err(format!("late_contact_hold_step_s must be finite and > 0, found {}", self.late_contact_hold_step_s));
        }
        if !(self.early_contact_confirm_s.is_finite() && self.early_contact_confirm_s >= 0.0) {
            return Err(format!("early_contact_confirm_s must be finite and >= 0, found {}", self.early_contact_confirm_s));
        }
        Ok(())
    }
}

/// Events of one state-machine step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FsmEvents {
    pub step_start: Option<StepEvent>,
    pub touch_down: Option<StepEvent>,
    pub phase_change: Option<WalkingPhase>,
}

/// Sensor input of one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactSense {
    /// Vertical foot forces `[right, left]`, N.
    pub force_z_n: [f64; 2],
    /// Contact switches `[right, left]`.
    pub switch_closed: [bool; 2],
    /// Measured foot forces `[right, left]` (N) for the plausibility check, if known.
    pub force_n: Option<[Vector3<f64>; 2]>,
}

/// The walking state machine (algorithm, no framework types).
#[derive(Clone, Debug)]
pub struct WalkingStateMachine {
    p: StateMachineParams,
    state: WalkingState,
    current: Step,
    started: bool,
    /// Some contact was ever sensed (the sensors are wired).
    sensed_any: bool,
    /// A fault arrived while walking: no further planned step, no restart until reset.
    halted: bool,
    /// The fault input of the current control period.
    fault_now: bool,
    /// Time the lift-off of the current step has been postponed (late-contact hold), s.
    held_s: f64,
    /// Steps whose lift-off was postponed, and the longest hold, s.
    holds: u64,
    max_hold_s: f64,
    /// Start of the swing foot's current unbroken contact in SS (early-contact confirmation).
    contact_since_s: Option<f64>,
}

impl WalkingStateMachine {
    pub fn new(p: StateMachineParams) -> Result<Self, String> {
        p.validate()?;
        Ok(WalkingStateMachine {
            p,
            state: Self::initial_state(),
            current: Step::default(),
            started: false,
            sensed_any: false,
            halted: false,
            fault_now: false,
            held_s: 0.0,
            holds: 0,
            max_hold_s: 0.0,
            contact_since_s: None,
        })
    }

    fn initial_state() -> WalkingState {
        WalkingState { phase: WalkingPhase::Standing, planned_contact: [true, true], ..Default::default() }
    }

    pub fn state(&self) -> &WalkingState {
        &self.state
    }

    /// The step the machine is executing (its parameters latched at its start).
    pub fn current_step(&self) -> &Step {
        &self.current
    }

    pub fn reset(&mut self) {
        self.state = Self::initial_state();
        self.current = Step::default();
        self.started = false;
        self.sensed_any = false;
        self.halted = false;
        self.fault_now = false;
        self.held_s = 0.0;
        self.holds = 0;
        self.max_hold_s = 0.0;
        self.contact_since_s = None;
    }

    /// The fault input for the next [`step`](Self::step) (level; see the module doc). A fault
    /// while not standing latches.
    pub fn set_fault(&mut self, fault: bool) {
        self.fault_now = fault;
        if fault && self.state.phase != WalkingPhase::Standing {
            self.halted = true;
            self.state.fault = true;
        }
    }

    /// Clears a latched fault (explicit operator reset) and the `state.fault` flag.
    pub fn clear_fault(&mut self) {
        self.halted = false;
        self.state.fault = false;
    }

    /// True while a fault is latched (no step of the plan is taken).
    pub fn halted(&self) -> bool {
        self.halted
    }

    fn contact(&self, foot: Foot, s: &ContactSense) -> bool {
        let i = foot.index();
        let f = s.force_z_n[i];
        let loaded = f.is_finite() && f > self.p.contact_force_threshold_n;
        let switched = self.p.use_contact_switches && s.switch_closed[i];
        let plausible = || self.plausible(s.force_n.map(|w| w[i]));
        if self.p.check_force_contacts { (loaded || switched) && plausible() } else { loaded || (switched && plausible()) }
    }

    /// The foot carries load: its vertical force exceeds `contact_force_threshold_n` (a closed
    /// switch alone does not count; without a finite force, the contact of [`Self::contact`]).
    fn loaded(&self, foot: Foot, s: &ContactSense) -> bool {
        let f = s.force_z_n[foot.index()];
        if f.is_finite() { f > self.p.contact_force_threshold_n } else { self.contact(foot, s) }
    }

    /// Steps whose lift-off the late-contact hold postponed, and the longest hold, s.
    pub fn late_contact_holds(&self) -> (u64, f64) {
        (self.holds, self.max_hold_s)
    }

    /// The contact plausibility check of the module doc: true without a finite force.
    fn plausible(&self, force: Option<Vector3<f64>>) -> bool {
        match force {
            Some(f) if f.iter().all(|x| x.is_finite()) => f.x.hypot(f.y) <= self.p.contact_max_tangential_ratio * f.z,
            _ => true,
        }
    }

    fn set_phase(&mut self, phase: WalkingPhase, t: f64, duration: f64, ev: &mut FsmEvents) {
        self.state.phase = phase;
        self.state.phase_start_s = t;
        self.state.phase_end_s = t + duration.max(0.0);
        self.state.time_in_phase_s = 0.0;
        self.contact_since_s = None;
        self.state.planned_contact = match phase {
            WalkingPhase::SingleSupport => {
                let mut c = [true, true];
                c[self.current.swing_foot.index()] = false;
                c
            }
            _ => [true, true],
        };
        ev.phase_change = Some(phase);
    }

    fn start_step(&mut self, s: Step, t: f64, early: bool, ev: &mut FsmEvents) {
        self.current = s;
        self.state.step_index = s.index;
        self.state.step = s;
        self.state.step_start_s = t;
        let phase = match s.kind {
            StepKind::Start => WalkingPhase::StartWalking,
            StepKind::Stop | StepKind::Stand => WalkingPhase::StopWalking,
            StepKind::Walk => WalkingPhase::DoubleSupport,
        };
        self.set_phase(phase, t, s.ds_duration_s, ev);
        ev.step_start = Some(StepEvent { index: s.index, kind: s.kind, swing_foot: s.swing_foot, time_s: t, early_contact: early });
    }

    fn touch_down(&mut self, plan: &StepPlan, t: f64, early: bool, late: bool, ev: &mut FsmEvents) {
        let done = self.current;
        let early_by = if early { (self.state.phase_end_s - t).max(0.0) } else { 0.0 };
        self.state.early_contact = early;
        self.state.early_by_s = early_by;
        self.state.late_contact = late;
        self.state.touch_downs += 1;
        ev.touch_down =
            Some(StepEvent { index: done.index, kind: done.kind, swing_foot: done.swing_foot, time_s: t, early_contact: early });
        let next = if self.halted { None } else { plan.get(done.index + 1).copied() };
        match next {
            Some(mut next) if next.is_valid() && next.kind != StepKind::Stand => {
                if next.kind == StepKind::Start {
                    next.kind = StepKind::Walk;
                }
                // The DS starts now and ends where it was planned to end.
                next.ds_duration_s += early_by;
                self.start_step(next, t, early, ev);
            }
            _ => {
                self.state.fault = true;
                let stop = Step {
                    index: done.index + 1,
                    kind: StepKind::Stop,
                    swing_foot: done.swing_foot.other(),
                    ss_duration_s: 0.0,
                    ds_duration_s: self.p.fallback_stop_ds_s + early_by,
                    ..done
                };
                self.start_step(stop, t, early, ev);
            }
        }
    }

    /// Advances the machine to time `t` (one call per control period `dt`).
    pub fn step(&mut self, t: f64, dt: f64, plan: &StepPlan, sense: &ContactSense) -> FsmEvents {
        let mut ev = FsmEvents::default();
        self.sensed_any |= self.contact(Foot::Right, sense) || self.contact(Foot::Left, sense);
        if !self.started {
            self.started = true;
            self.state.phase_start_s = t;
            self.state.phase_end_s = t;
            ev.step_start = Some(StepEvent {
                index: self.state.step_index,
                kind: StepKind::Stand,
                swing_foot: Foot::Right,
                time_s: t,
                early_contact: false,
            });
            // The first call only announces the standing pose (one step_start per call).
            return ev;
        }
        let eps = 0.5 * dt.abs();
        let due = t >= self.state.phase_end_s - eps;
        match self.state.phase {
            WalkingPhase::Standing => {
                if !self.halted
                    && !self.fault_now
                    && let Some(s) = plan.get(self.state.step_index + 1).copied()
                    && s.kind == StepKind::Start
                    && s.is_valid()
                {
                    self.start_step(s, t, false, &mut ev);
                }
            }
            WalkingPhase::StartWalking | WalkingPhase::DoubleSupport => {
                if due {
                    let stance = self.current.swing_foot.other();
                    let room = self.p.late_contact_hold_max_s - self.held_s;
                    let kind_walks = matches!(self.current.kind, StepKind::Start | StepKind::Walk);
                    if kind_walks && self.sensed_any && !self.loaded(stance, sense) && room > eps && !self.halted {
                        // Late-contact hold: restart this step's DS for one more piece; the
                        // pattern generator replans from here, keeping the swing foot down.
                        let piece = self.p.late_contact_hold_step_s.min(room);
                        if self.held_s == 0.0 {
                            self.holds += 1;
                        }
                        self.held_s += piece;
                        self.max_hold_s = self.max_hold_s.max(self.held_s);
                        let mut s = self.current;
                        s.ds_duration_s = piece;
                        self.start_step(s, t, false, &mut ev);
                    } else {
                        self.held_s = 0.0;
                        let ss = self.current.ss_duration_s;
                        self.set_phase(WalkingPhase::SingleSupport, t, ss, &mut ev);
                    }
                }
            }
            WalkingPhase::SingleSupport => {
                let swing = self.current.swing_foot;
                let contact = self.contact(swing, sense);
                let armed = t >= self.state.phase_start_s + self.p.early_contact_min_ss_fraction * self.current.ss_duration_s - eps;
                // The unbroken contact counts from the first tick it is seen once armed.
                self.contact_since_s = if contact && armed { Some(self.contact_since_s.unwrap_or(t)) } else { None };
                let confirmed = self.contact_since_s.is_some_and(|t0| t - t0 >= self.p.early_contact_confirm_s - eps);
                if due {
                    let late = self.p.early_contact && self.sensed_any && !contact;
                    self.touch_down(plan, t, false, late, &mut ev);
                } else if self.p.early_contact && confirmed {
                    self.touch_down(plan, t, true, false, &mut ev);
                }
            }
            WalkingPhase::StopWalking => {
                if due {
                    self.set_phase(WalkingPhase::Standing, t, 0.0, &mut ev);
                }
            }
        }
        self.state.time_in_phase_s = (t - self.state.phase_start_s).max(0.0);
        ev
    }
}

/// Block adapter: see the module doc.
pub struct WalkingStateMachineBlock {
    fsm: WalkingStateMachine,
    plan: In<StepPlan>,
    force: In<[f64; 2]>,
    switch: In<[bool; 2]>,
    wrenches: In<FootWrenches>,
    fault: In<bool>,
    reset: PulseIn,
    state: Out<WalkingState>,
    o_halted: Out<bool>,
    step_start: EventOut<StepEvent>,
    touch_down: EventOut<StepEvent>,
    phase_change: EventOut<WalkingPhase>,
}

impl BlockKind for WalkingStateMachineBlock {
    const KIND: &'static str = "WalkingStateMachine";
    const SOURCE: &'static str = include_str!("state_machine.rs");
    type Params = StateMachineParams;

    fn build(p: StateMachineParams, b: &mut Build<'_>) -> Result<Self, String> {
        let fsm = WalkingStateMachine::new(p)?;
        Ok(WalkingStateMachineBlock {
            fsm,
            plan: b.input("plan", "step plan (current and future steps)"),
            force: b.input_or("foot_force_z_n", [0.0, 0.0], "measured vertical foot forces [right, left], N"),
            switch: b.input_or("contact_switch", [false, false], "sole contact switches [right, left]"),
            wrenches: b.input_or(
                "foot_wrenches",
                FootWrenches { force_n: [Vector3::repeat(f64::NAN); 2], torque_nm: [Vector3::repeat(f64::NAN); 2] },
                "measured foot wrenches [right, left] for the contact plausibility check (unwired: NaN, no check)",
            ),
            fault: b.input_or("fault", false, "hardware fault (bus, sensors): stop walking safely, latched while walking"),
            reset: b.pulse_in("reset", "clears a latched fault (explicit operator reset)"),
            state: b.output("state", "walking state: phase, step, timing, contact flags"),
            step_start: b.event_out("step_start", "a step (DS) starts; also once at start-up for the standing pose"),
            touch_down: b.event_out("touch_down", "the swing foot touched down (planned or early contact)"),
            phase_change: b.event_out("phase_change", "the walking phase changed (payload: new phase)"),
            o_halted: b.output("halted", "a fault latched: the plan is not followed, no restart until reset"),
        })
    }
}

impl Block for WalkingStateMachineBlock {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let sense = ContactSense {
            force_z_n: *cx.get(&self.force),
            switch_closed: *cx.get(&self.switch),
            force_n: Some(cx.get(&self.wrenches).force_n),
        };
        let (t, dt) = (cx.time_s(), cx.dt_s());
        if cx.pulses(&self.reset) > 0 {
            self.fsm.clear_fault();
        }
        self.fsm.set_fault(*cx.get(&self.fault));
        let ev = self.fsm.step(t, dt, cx.get(&self.plan), &sense);
        // Order of the pulses within the tick: touch-down, then the new step.
        if let Some(e) = ev.touch_down {
            cx.emit(&self.touch_down, e);
        }
        if let Some(e) = ev.step_start {
            cx.emit(&self.step_start, e);
        }
        if let Some(ph) = ev.phase_change {
            cx.emit(&self.phase_change, ph);
        }
        let s = *self.fsm.state();
        cx.set(&self.state, s);
        cx.set(&self.o_halted, self.fsm.halted());
        Ok(())
    }

    fn reset(&mut self) {
        self.fsm.reset();
    }

    fn summary(&self) -> Option<String> {
        // Only where the hold is on, so that other graphs' summaries stay as they were.
        let (n, max) = self.fsm.late_contact_holds();
        (self.fsm.p.late_contact_hold_max_s > 0.0).then(|| format!("late-contact hold: {n} lift-offs postponed, longest {max:.3} s"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitflow_framework::port::EventCell;
    use gaitflow_framework::testing::Harness;

    fn plan_from(first: u64) -> StepPlan {
        let mut p = StepPlan::default();
        p.clear(first);
        p.push(Step { kind: StepKind::Start, swing_foot: Foot::Right, ds_duration_s: 0.8, ss_duration_s: 0.64, ..Default::default() });
        p.push(Step { kind: StepKind::Walk, swing_foot: Foot::Left, ds_duration_s: 0.16, ss_duration_s: 0.64, ..Default::default() });
        p.push(Step { kind: StepKind::Walk, swing_foot: Foot::Right, ds_duration_s: 0.16, ss_duration_s: 0.64, ..Default::default() });
        p.push(Step { kind: StepKind::Stop, swing_foot: Foot::Left, ds_duration_s: 0.8, ss_duration_s: 0.0, ..Default::default() });
        p
    }

    /// Runs the machine at 1 kHz from `t = 0` for `n` ticks with contacts from `sense(t)`;
    /// returns (tick, events) for every tick with an event, and the final state.
    fn run(plan: &StepPlan, n: u64, sense: impl Fn(f64) -> ContactSense) -> (Vec<(u64, FsmEvents)>, WalkingState) {
        run_with(StateMachineParams::default(), plan, n, sense)
    }

    /// `run` with the given params.
    fn run_with(
        params: StateMachineParams,
        plan: &StepPlan,
        n: u64,
        sense: impl Fn(f64) -> ContactSense,
    ) -> (Vec<(u64, FsmEvents)>, WalkingState) {
        let (out, m) = run_machine(params, plan, n, sense);
        (out, *m.state())
    }

    /// `run_with`, returning the machine itself (for its counters).
    fn run_machine(
        params: StateMachineParams,
        plan: &StepPlan,
        n: u64,
        sense: impl Fn(f64) -> ContactSense,
    ) -> (Vec<(u64, FsmEvents)>, WalkingStateMachine) {
        let mut m = WalkingStateMachine::new(params).unwrap_or_else(|e| panic!("{e}"));
        let mut out = Vec::new();
        for k in 0..n {
            let t = k as f64 * 1e-3;
            let ev = m.step(t, 1e-3, plan, &sense(t));
            if ev != FsmEvents::default() {
                out.push((k, ev));
            }
        }
        (out, m)
    }

    /// (tick, early contact) of the first touch-down among `ev`.
    fn first_touch_down(ev: &[(u64, FsmEvents)]) -> Option<(u64, bool)> {
        ev.iter().find_map(|(k, e)| e.touch_down.map(|t| (*k, t.early_contact)))
    }

    fn phases(ev: &[(u64, FsmEvents)]) -> Vec<(u64, WalkingPhase)> {
        ev.iter().filter_map(|(k, e)| e.phase_change.map(|p| (*k, p))).collect()
    }

    #[test]
    fn scripted_walk_without_sensors_follows_the_plan_timing() {
        let (ev, end) = run(&plan_from(1), 5000, |_| ContactSense::default());
        assert_eq!(ev[0].1.step_start.map(|e| e.kind), Some(StepKind::Stand), "initial standing pattern");
        use WalkingPhase::*;
        assert_eq!(
            phases(&ev),
            vec![
                (1, StartWalking),
                (801, SingleSupport),
                (1441, DoubleSupport),
                (1601, SingleSupport),
                (2241, DoubleSupport),
                (2401, SingleSupport),
                (3041, StopWalking),
                (3841, Standing)
            ]
        );
        let tds: Vec<(u64, u64, bool)> = ev.iter().filter_map(|(k, e)| e.touch_down.map(|t| (*k, t.index, t.early_contact))).collect();
        assert_eq!(tds, vec![(1441, 1, false), (2241, 2, false), (3041, 3, false)]);
        let starts: Vec<(u64, u64, StepKind)> = ev.iter().filter_map(|(k, e)| e.step_start.map(|s| (*k, s.index, s.kind))).collect();
        assert_eq!(
            starts,
            [
                (0, 0, StepKind::Stand),
                (1, 1, StepKind::Start),
                (1441, 2, StepKind::Walk),
                (2241, 3, StepKind::Walk),
                (3041, 4, StepKind::Stop)
            ]
        );
        assert_eq!(end.phase, Standing);
        assert_eq!(end.step_index, 4);
        assert!(!end.fault);
        // No sensors: no late-contact flag.
        assert!(!end.late_contact);
    }

    #[test]
    fn early_contact_ends_single_support_and_starts_the_next_step() {
        // Step 1 (started at t = 1 ms) swings the right foot in SS [0.801, 1.441); the right foot
        // reports 300 N from t = 1.30 s (early) and the left from t = 2.0 s (step 2: DS
        // [1.30, 1.601) — longer by the 0.141 s the contact came early — SS [1.601, 2.241)).
        let sense = |t: f64| {
            let mut s = ContactSense::default();
            if !(0.8..1.30).contains(&t) {
                s.force_z_n[0] = 300.0;
            }
            if !(1.60..2.0).contains(&t) {
                s.force_z_n[1] = 300.0;
            }
            s
        };
        let (ev, _) = run(&plan_from(1), 2500, sense);
        let tds: Vec<(u64, u64, bool)> = ev.iter().filter_map(|(k, e)| e.touch_down.map(|t| (*k, t.index, t.early_contact))).collect();
        assert_eq!(tds[..2], [(1300, 1, true), (2000, 2, true)]);
        let ph = phases(&ev);
        assert!(ph.contains(&(1300, WalkingPhase::DoubleSupport)), "{ph:?}");
        assert!(ph.contains(&(1601, WalkingPhase::SingleSupport)), "the DS after an early contact ends at its planned time: {ph:?}");
        let start2 = ev.iter().find_map(|(k, e)| e.step_start.filter(|s| s.index == 2).map(|s| (*k, s.early_contact)));
        assert_eq!(start2, Some((1300, true)));
    }

    #[test]
    fn early_contact_confirmation_waits_for_an_unbroken_contact() {
        // Step 1 swings the right foot in SS [0.801, 1.441). It touches a bump at 1.20 s for
        // 8 ms, loses contact, and lands for good at 1.30 s. The left foot stays loaded.
        let sense = |t: f64| {
            let mut s = ContactSense::default();
            s.force_z_n[1] = 300.0;
            if t < 0.8 || (1.2..1.208).contains(&t) || t >= 1.30 {
                s.force_z_n[0] = 300.0;
            }
            s
        };
        // Off (the default): the 8 ms touch on the bump ends the SS.
        let (ev, _) = run(&plan_from(1), 1600, sense);
        assert_eq!(first_touch_down(&ev), Some((1200, true)));
        // 10 ms confirmation: the bump is ignored; the landing counts 10 ms after it starts.
        let p = StateMachineParams { early_contact_confirm_s: 0.01, ..Default::default() };
        let (ev, _) = run_with(p.clone(), &plan_from(1), 1600, sense);
        assert_eq!(first_touch_down(&ev), Some((1310, true)));
        // A contact that only begins within the confirmation time of the planned end does not
        // delay the planned touch-down.
        let late = |t: f64| {
            let mut s = sense(t);
            s.force_z_n[0] = if !(0.8..1.436).contains(&t) { 300.0 } else { 0.0 };
            s
        };
        let (ev, _) = run_with(p, &plan_from(1), 1600, late);
        assert_eq!(first_touch_down(&ev), Some((1441, false)));
        // Bad values are refused with the reason.
        let e = WalkingStateMachine::new(StateMachineParams { early_contact_confirm_s: -1.0, ..Default::default() }).unwrap_err();
        assert!(e.contains("early_contact_confirm_s") && e.contains("-1"), "{e}");
    }

    #[test]
    fn late_contact_hold_keeps_the_only_loaded_foot_down() {
        // Step 2 (DS [1.441, 1.601), swing left) stands on the right foot in its SS; the right
        // foot (step 1's swing) carries no load until 1.65 s. The left foot is loaded throughout.
        let sense = |t: f64| {
            let mut s = ContactSense::default();
            s.force_z_n[1] = 300.0;
            if !(0.8..1.65).contains(&t) {
                s.force_z_n[0] = 300.0;
            }
            s
        };
        let ss_start =
            |ev: &[(u64, FsmEvents)]| phases(ev).into_iter().find(|(k, p)| *k > 1441 && *p == WalkingPhase::SingleSupport).map(|x| x.0);
        let starts =
            |ev: &[(u64, FsmEvents)]| ev.iter().filter_map(|(k, e)| e.step_start.filter(|s| s.index == 2).map(|_| *k)).collect::<Vec<_>>();
        // Off (the default): the left foot lifts at the planned 1.601 s although the right
        // carries nothing.
        let (ev, _) = run(&plan_from(1), 2500, sense);
        assert_eq!(ss_start(&ev), Some(1601));
        assert_eq!(starts(&ev), [1441]);
        // On: the DS is restarted in 20 ms pieces until the right foot is loaded (seen at 1.661).
        let on = StateMachineParams { late_contact_hold_max_s: 0.1, ..Default::default() };
        let (ev, m) = run_machine(on.clone(), &plan_from(1), 2500, sense);
        assert_eq!(ss_start(&ev), Some(1661));
        assert_eq!(starts(&ev), [1441, 1601, 1621, 1641]);
        assert_eq!(m.late_contact_holds().0, 1);
        assert!((m.late_contact_holds().1 - 0.06).abs() < 1e-9);
        // The held step keeps its index, swing foot and SS; its DS is the piece.
        let held = ev.iter().find(|(k, _)| *k == 1641).and_then(|(_, e)| e.step_start).unwrap();
        assert_eq!((held.index, held.swing_foot, held.early_contact), (2, Foot::Left, false));
        // The hold is bounded: at most 30 ms, then the SS starts although the foot is unloaded.
        let (ev, _) = run_with(StateMachineParams { late_contact_hold_max_s: 0.03, ..Default::default() }, &plan_from(1), 2500, sense);
        assert_eq!(ss_start(&ev), Some(1631));
        // Without sensors (no contact ever sensed) nothing is held.
        let (ev, _) = run_with(on, &plan_from(1), 2500, |_| ContactSense::default());
        assert_eq!(ss_start(&ev), Some(1601));
    }

    #[test]
    fn contacts_early_in_the_swing_are_ignored() {
        // The swing foot still reports load right after lift-off (first half of SS).
        let sense = |t: f64| ContactSense {
            force_z_n: if t < 1.0 { [300.0, 300.0] } else { [0.0, 300.0] },
            switch_closed: [false; 2],
            ..Default::default()
        };
        let (ev, end) = run(&plan_from(1), 1500, sense);
        let td = first_touch_down(&ev);
        assert_eq!(td, Some((1441, false)));
        assert!(end.late_contact, "sensors wired, no contact at the planned touch-down");
    }

    #[test]
    fn contact_switch_counts_as_contact() {
        let sense = |t: f64| ContactSense { force_z_n: [0.0; 2], switch_closed: [t >= 1.2, true], ..Default::default() };
        let (ev, _) = run(&plan_from(1), 1500, sense);
        let td = first_touch_down(&ev);
        assert_eq!(td, Some((1200, true)));
    }

    /// The swing foot's force from t = 1.2 s on: `wall` is the reading of a toe pressed
    /// against an obstacle's front face while the foot moves down (recorded in
    /// graphs/obstacle_push.ron, seed 1, 10 N s: F = (−34.1, −3.7, 26.8) N, the switch
    /// closed: friction μ = 0.8 on a vertical face), `ground` a foot set down on the floor
    /// with the same switch and tangential load, `impact` the first millisecond of a recorded
    /// touch-down on the floor (graphs/ablation/lipm_predictor.ron).
    fn sensed_from_1200(force: Vector3<f64>) -> impl Fn(f64) -> ContactSense {
        move |t: f64| {
            let on = t >= 1.2;
            let swing = if on { force } else { Vector3::zeros() };
            ContactSense { force_z_n: [swing.z, 600.0], switch_closed: [on, true], force_n: Some([swing, Vector3::new(0.0, 0.0, 600.0)]) }
        }
    }

    #[test]
    fn a_toe_against_a_wall_is_not_a_touch_down() {
        let wall = Vector3::new(-34.1, -3.7, 26.8);
        let (ev, end) = run(&plan_from(1), 1500, sensed_from_1200(wall));
        let td = first_touch_down(&ev);
        assert_eq!(td, Some((1441, false)), "the SS phase runs to its planned end");
        assert!(end.late_contact, "no plausible contact at the planned touch-down");
        // The same reading on the ground (force turned towards the sole normal) counts.
        let ground = Vector3::new(-26.8, -3.7, 34.1);
        let (ev, _) = run(&plan_from(1), 1500, sensed_from_1200(ground));
        let td = first_touch_down(&ev);
        assert_eq!(td, Some((1200, true)));
        // A vertical load above the threshold counts at once, whatever the tangential force:
        // the first millisecond of a ground impact (recorded: (62, 202, 185) N).
        let impact = Vector3::new(61.6, 202.2, 185.1);
        let (ev, _) = run(&plan_from(1), 1500, sensed_from_1200(impact));
        let td = first_touch_down(&ev);
        assert_eq!(td, Some((1200, true)));
        // Unless the force path is checked too (`check_force_contacts`): then the impact
        // counts a tick later, when the tangential force has fallen below F_z.
        let p = StateMachineParams { check_force_contacts: true, ..Default::default() };
        let settling = |t: f64| {
            let k = (t * 1e3).round() as u64;
            let f = if k == 1200 { impact } else { Vector3::new(21.7, 64.6, 258.7) };
            sensed_from_1200(f)(t)
        };
        let (ev, _) = run_with(p, &plan_from(1), 1500, settling);
        let first = first_touch_down(&ev);
        assert_eq!(first, Some((1201, true)));
        // Without a (finite) force the switch alone decides, as before.
        let unknown = Vector3::new(f64::NAN, 0.0, 0.0);
        let (ev, _) = run(&plan_from(1), 1500, sensed_from_1200(unknown));
        let td = first_touch_down(&ev);
        assert_eq!(td, Some((1200, true)));
    }

    #[test]
    fn missing_next_step_stops_with_a_fault() {
        let mut p = StepPlan::default();
        p.clear(1);
        p.push(Step { kind: StepKind::Start, ds_duration_s: 0.2, ss_duration_s: 0.3, ..Default::default() });
        let (ev, end) = run(&p, 2000, |_| ContactSense::default());
        assert!(end.fault);
        assert_eq!(end.phase, WalkingPhase::Standing);
        assert!(phases(&ev).contains(&(501, WalkingPhase::StopWalking)));
        assert!(phases(&ev).contains(&(1301, WalkingPhase::Standing)));
    }

    #[test]
    fn waits_for_a_start_step_of_the_right_index() {
        let (ev, end) = run(&plan_from(7), 500, |_| ContactSense::default());
        assert_eq!(end.phase, WalkingPhase::Standing);
        assert_eq!(ev.len(), 1, "only the initial standing event");
    }

    /// Like `run`, with the fault input `fault(t)` and a `clear_fault` at the ticks in `resets`;
    /// `plan(t)` may change over time.
    fn run_faulty(
        plan: impl Fn(f64) -> StepPlan,
        n: u64,
        fault: impl Fn(f64) -> bool,
        resets: &[u64],
    ) -> (Vec<(u64, FsmEvents)>, Vec<WalkingPhase>, WalkingStateMachine) {
        let mut m = WalkingStateMachine::new(StateMachineParams::default()).unwrap_or_else(|e| panic!("{e}"));
        let (mut out, mut trace) = (Vec::new(), Vec::new());
        for k in 0..n {
            let t = k as f64 * 1e-3;
            if resets.contains(&k) {
                m.clear_fault();
            }
            m.set_fault(fault(t));
            let ev = m.step(t, 1e-3, &plan(t), &ContactSense::default());
            if ev != FsmEvents::default() {
                out.push((k, ev));
            }
            trace.push(m.state().phase);
        }
        (out, trace, m)
    }

    #[test]
    fn a_fault_in_single_support_finishes_the_step_stops_and_stays_standing() {
        // Plan of `scripted_walk…`: step 1 SS [0.801, 1.441). A 5 ms fault pulse at 1.0 s
        // (a counter gap, say) latches: touch-down at 1.441 s as planned, then the fallback stop
        // (0.8 s DS) instead of step 2, Standing from 2.241 s — and no restart although the plan
        // still offers steps and the fault is long gone.
        let (ev, trace, m) = run_faulty(|_| plan_from(1), 6000, |t| (1.0..1.005).contains(&t), &[]);
        use WalkingPhase::*;
        assert_eq!(phases(&ev), vec![(1, StartWalking), (801, SingleSupport), (1441, StopWalking), (2241, Standing)]);
        let starts: Vec<(u64, u64, StepKind)> = ev.iter().filter_map(|(k, e)| e.step_start.map(|s| (*k, s.index, s.kind))).collect();
        assert_eq!(starts[2], (1441, 2, StepKind::Stop), "{starts:?}");
        assert!(trace[2241..].iter().all(|p| *p == Standing), "stays out of walking");
        assert!(m.halted() && m.state().fault);
    }

    #[test]
    fn only_an_explicit_reset_allows_walking_again() {
        // Fault in the start DS (0.5 s): the committed first step is finished (SS from 0.801 s,
        // touch-down 1.441 s), then stop and stand. From 3.0 s the planner offers a new start
        // step (index 3); the machine ignores it until the reset at 4.0 s, then starts at once.
        let plan = |t: f64| if t < 3.0 { plan_from(1) } else { plan_from(3) };
        let (ev, trace, m) = run_faulty(plan, 4500, |t| (0.5..0.6).contains(&t), &[4000]);
        use WalkingPhase::*;
        let ph = phases(&ev);
        assert_eq!(ph[..4], [(1, StartWalking), (801, SingleSupport), (1441, StopWalking), (2241, Standing)], "{ph:?}");
        assert!(trace[2241..4000].iter().all(|p| *p == Standing));
        assert_eq!(ph[4], (4000, StartWalking), "{ph:?}");
        assert!(!m.halted() && !m.state().fault);
    }

    #[test]
    fn a_fault_while_standing_only_blocks_the_start() {
        // Sensors stale until 0.3 s (power-up): the start waits, then happens without a reset.
        let (ev, _, m) = run_faulty(|_| plan_from(1), 1000, |t| t < 0.2995, &[]);
        assert_eq!(phases(&ev)[0], (300, WalkingPhase::StartWalking));
        assert!(!m.halted());
    }

    #[test]
    fn block_emits_events() {
        let mut h = Harness::new::<WalkingStateMachineBlock>("(early_contact_min_ss_fraction: 0.25)", 1000);
        let plan = h.input::<StepPlan>("plan");
        let force = h.input::<[f64; 2]>("foot_force_z_n");
        let starts = h.output::<EventCell<StepEvent>>("step_start");
        let tds = h.output::<EventCell<StepEvent>>("touch_down");
        let state = h.output::<WalkingState>("state");
        h.set(&plan, plan_from(1));
        h.step();
        assert_eq!(h.get(&starts).seq, 1, "the standing pattern first");
        assert_eq!(h.get(&starts).payload.kind, StepKind::Stand);
        h.step();
        assert_eq!(h.get(&starts).seq, 2, "then the start step");
        assert_eq!(h.get(&state).phase, WalkingPhase::StartWalking);
        h.step_n(1000); // next t = 1.002 s: SS of step 1 since 0.801 s, contacts armed from 0.961 s
        h.set(&force, [300.0, 300.0]);
        h.step();
        let td = h.get(&tds);
        assert_eq!(td.seq, 1);
        assert!(td.payload.early_contact && td.payload.index == 1);
        assert_eq!(h.get(&state).phase, WalkingPhase::DoubleSupport);
        assert_eq!(h.get(&starts).payload.index, 2);
    }
}
