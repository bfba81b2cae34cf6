//! EventCounter: counts the pulses on event input `event` into `count`; event `reset` zeroes it.
//!
//! Every pulse is counted, also when several arrive between two steps of the block (a block
//! at a slow rate counting a fast event) and when the block is itself triggered by `event`.
//! A `reset` pulse since the last step zeroes the count before the pulses of `event` since the
//! last step are added, so events arriving with a reset count after it.
//!
//! To count the firings of a block's trigger, wire the trigger event to `event` too.
//!
//! Ports: pulse inputs `event` and `reset` (events of any payload type; the payload is
//! ignored), both optional (an unwired event never fires); output `count` (u64).
//! Params: none.

use crate::prelude::*;

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EventCounterParams {}

pub struct EventCounter {
    count: u64,
    event: PulseIn,
    reset: PulseIn,
    out: Out<u64>,
}

impl BlockKind for EventCounter {
    const KIND: &'static str = "EventCounter";
    const SOURCE: &'static str = include_str!("event_counter.rs");
    type Params = EventCounterParams;

    fn build(p: EventCounterParams, b: &mut Build<'_>) -> Result<Self, String> {
        let _ = p;
        Ok(EventCounter {
            count: 0,
            event: b.pulse_in("event", "pulses to count (any payload)"),
            reset: b.pulse_in("reset", "zeroes the count"),
            out: b.output("count", "pulses of `event` since the start or the last `reset`"),
        })
    }
}

impl Block for EventCounter {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        if cx.pulses(&self.reset) > 0 {
            self.count = 0;
        }
        let n = cx.pulses(&self.event);
        self.count = self.count.wrapping_add(n);
        cx.set(&self.out, self.count);
        Ok(())
    }

    fn reset(&mut self) {
        self.count = 0;
        self.event.rearm();
        self.reset.rearm();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;
    use crate::port::EventCell;

    #[test]
    fn counts_every_pulse_and_resets() {
        let mut h = Harness::new::<EventCounter>("()", 1000);
        let (ev, rst, n) = (h.input::<EventCell<()>>("event"), h.input::<EventCell<()>>("reset"), h.output::<u64>("count"));
        h.step();
        assert_eq!(h.get(&n), 0);
        h.fire(&ev, ());
        h.step();
        assert_eq!(h.get(&n), 1);
        h.step();
        assert_eq!(h.get(&n), 1, "no new pulse, no new count");
        h.fire(&ev, ());
        h.fire(&ev, ());
        h.fire(&ev, ());
        h.step();
        assert_eq!(h.get(&n), 4, "several pulses between steps all count");
        h.fire(&rst, ());
        h.fire(&ev, ());
        h.step();
        assert_eq!(h.get(&n), 1, "reset first, then this step's pulses");
    }

    #[test]
    fn block_reset_rearms_the_inputs() {
        let mut h = Harness::new::<EventCounter>("", 1000);
        let (ev, n) = (h.input::<EventCell<()>>("event"), h.output::<u64>("count"));
        h.fire(&ev, ());
        h.fire(&ev, ());
        h.step();
        assert_eq!(h.get(&n), 2);
        // A graph reset zeroes every event cell; the harness leaves its inputs alone, so do it.
        h.reset();
        h.set(&ev, EventCell::default());
        h.step();
        assert_eq!(h.get(&n), 0);
        h.fire(&ev, ());
        h.step();
        assert_eq!(h.get(&n), 1);
    }

    #[test]
    fn counts_f64_events() {
        let mut h = Harness::new::<EventCounter>("()", 50);
        let (ev, n) = (h.input::<EventCell<f64>>("event"), h.output::<u64>("count"));
        h.fire(&ev, 2.5);
        h.fire(&ev, 3.5);
        h.step();
        assert_eq!(h.get(&n), 2);
    }

    #[test]
    fn rejects_unknown_params() {
        assert!(Harness::try_new::<EventCounter>("(reset_on: true)", 1000).is_err());
    }
}
