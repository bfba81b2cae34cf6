//! TaskSpaceDelay: `y(k) = u(k − 1)` for a `gaitflow::TaskSpaceSample` — one tick of delay
//! (the framework's `UnitDelay` carries `f64` only).
//!
//! The EKF (thesis (5.8): `x̂_k,pred = f(x̂_{k−1}, u_{k−1})`) is driven by the task space
//! `w_mod` of the local control, which is computed after the estimator within a tick
//! (estimator → stabilisation → force control → `w_mod`); this block closes that loop with
//! the previous tick's `w_mod`, which is exactly `u_{k−1}`. It declares no direct
//! feedthrough, so the runtime hands it the previous tick's input.
//!
//! Ports: input `u` (`gaitflow::TaskSpaceSample`, required); output `y` (the previous tick's
//! `u`; at the first tick a default sample with `valid: false`). No params.

use crate::signals::TaskSpaceSample;
use gaitflow_framework::prelude::*;

/// Params of [`TaskSpaceDelay`] (none).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpaceDelayParams {}

/// Block: one tick of delay of a task-space sample (module doc).
pub struct TaskSpaceDelay {
    started: bool,
    u: In<TaskSpaceSample>,
    y: Out<TaskSpaceSample>,
}

impl BlockKind for TaskSpaceDelay {
    const KIND: &'static str = "TaskSpaceDelay";
    const SOURCE: &'static str = include_str!("task_space_delay.rs");
    type Params = TaskSpaceDelayParams;

    fn build(_: TaskSpaceDelayParams, b: &mut Build<'_>) -> Result<Self, String> {
        b.no_direct_feedthrough();
        Ok(TaskSpaceDelay {
            started: false,
            u: b.input("u", "task-space sample (read one tick late)"),
            y: b.output("y", "u of the previous tick (invalid at the first tick)"),
        })
    }
}

impl Block for TaskSpaceDelay {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        // The runtime latches the input: it holds u(k − 1).
        let y = if self.started { *cx.get(&self.u) } else { TaskSpaceSample::default() };
        self.started = true;
        cx.set(&self.y, y);
        Ok(())
    }

    fn reset(&mut self) {
        self.started = false;
    }
}
