//! WalkingCommandSchedule: a scripted operator — walking commands that switch at given times
//! (the "walking commands from the monitoring computer" of thesis section 3.2.3, Figure 3.4,
//! for simulations and demos).
//!
//! Ports: output `command` (`gaitflow::WalkingCommand`), event `changed` (payload: the new
//! command). Runs at any rate (typically the global rate, 50 Hz).
//!
//! Params: `schedule` — a list of `(t_s: ..., command: (...))` entries in time order; from
//! `t_s` on the entry's command holds (fields left out of a command take their defaults:
//! `walk: false`, velocity mode, all numbers 0). Before the first entry the robot stands. The
//! default schedule walks forward with the thesis's experiment parameters — step length 0.4 m,
//! step time 0.8 s (sections 7.2, 5.5) — from 0.5 s on.
//!
//! ```ron
//! (schedule: [
//!     (t_s: 0.5, command: (walk: true, mode: StepParameters, step_length_x_m: 0.4, step_time_s: 0.8)),
//!     (t_s: 6.0, command: (walk: false)),
//! ])
//! ```

use crate::signals::{CommandMode, WalkingCommand};
use gaitflow_framework::prelude::*;

/// One entry of the schedule.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleEntry {
    /// From this time on, s.
    pub t_s: f64,
    pub command: WalkingCommand,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommandScheduleParams {
    pub schedule: Vec<ScheduleEntry>,
}

impl Default for CommandScheduleParams {
    fn default() -> Self {
        CommandScheduleParams {
            schedule: vec![ScheduleEntry {
                t_s: 0.5,
                command: WalkingCommand {
                    walk: true,
                    mode: CommandMode::StepParameters,
                    step_length_x_m: 0.4,
                    step_time_s: 0.8,
                    ..Default::default()
                },
            }],
        }
    }
}

/// Block: see the module doc.
pub struct WalkingCommandSchedule {
    schedule: Vec<ScheduleEntry>,
    next: usize,
    command: Out<WalkingCommand>,
    changed: EventOut<WalkingCommand>,
}

impl BlockKind for WalkingCommandSchedule {
    const KIND: &'static str = "WalkingCommandSchedule";
    const SOURCE: &'static str = include_str!("command.rs");
    type Params = CommandScheduleParams;

    fn build(p: CommandScheduleParams, b: &mut Build<'_>) -> Result<Self, String> {
        let mut last = f64::NEG_INFINITY;
        for (i, e) in p.schedule.iter().enumerate() {
            if !e.t_s.is_finite() || e.t_s < last {
                return Err(format!("schedule[{i}].t_s must be finite and not before the previous entry ({last}), found {}", e.t_s));
            }
            last = e.t_s;
            let c = &e.command;
            let nums = [
                c.velocity_x_m_per_s,
                c.velocity_y_m_per_s,
                c.curvature_per_m,
                c.step_length_x_m,
                c.step_length_y_m,
                c.step_rotation_rad,
                c.step_time_s,
            ];
            if !nums.iter().all(|v| v.is_finite()) {
                return Err(format!("schedule[{i}].command has a non-finite number"));
            }
        }
        Ok(WalkingCommandSchedule {
            schedule: p.schedule,
            next: 0,
            command: b.output("command", "the walking command in force"),
            changed: b.event_out("changed", "the command changed (payload: the new command)"),
        })
    }
}

impl Block for WalkingCommandSchedule {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let t = cx.time_s() + 1e-9;
        let mut fired = None;
        while let Some(e) = self.schedule.get(self.next)
            && e.t_s <= t
        {
            fired = Some(e.command);
            self.next += 1;
        }
        if let Some(c) = fired {
            cx.set(&self.command, c);
            cx.emit(&self.changed, c);
        }
        Ok(())
    }

    fn reset(&mut self) {
        self.next = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitflow_framework::testing::Harness;

    #[test]
    fn switches_at_the_scheduled_times() {
        let mut h = Harness::new::<WalkingCommandSchedule>(
            "(schedule: [(t_s: 0.04, command: (walk: true, step_length_x_m: 0.4, mode: StepParameters)), (t_s: 0.1, command: (walk: false))])",
            50,
        );
        let c = h.output::<WalkingCommand>("command");
        h.step_n(2);
        assert!(!h.get(&c).walk);
        h.step(); // t = 0.04
        assert!(h.get(&c).walk && h.get(&c).step_length_x_m == 0.4);
        h.step_n(3); // t = 0.06, 0.08, 0.10
        assert!(!h.get(&c).walk);
    }

    #[test]
    fn rejects_unordered_schedules() {
        assert!(Harness::try_new::<WalkingCommandSchedule>("(schedule: [(t_s: 1.0, command: ()), (t_s: 0.5, command: ())])", 50).is_err());
    }
}
