//! Sequence: a setpoint planner — `y` steps through a list of `(time_s, value)` points and an
//! event announces every change.
//!
//! `y(t)` is the value of the latest point with `time_s ≤ t`, or `initial` before the first
//! point. `changed` fires (payload: the new value) in each step where `y` differs from its
//! value in the previous step (from `initial` at the first step); when several points pass
//! between two steps, only the latest value counts. Meant for a slow rate group (e.g. 50 Hz);
//! point times that fall between the block's steps take effect at its next step.
//!
//! Ports: output `y` (f64), event output `changed` (Event<f64>).
//! Params: `points` — list of `(time_s, value)`, times strictly increasing, all finite
//! (default `[]`); `initial` — value before the first point (default 0.0).

use super::finite;
use crate::prelude::*;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SequenceParams {
    /// `(time_s, value)` pairs, sorted by strictly increasing time.
    pub points: Vec<(f64, f64)>,
    /// Value before the first point.
    pub initial: f64,
}

impl Default for SequenceParams {
    fn default() -> Self {
        SequenceParams { points: Vec::new(), initial: 0.0 }
    }
}

pub struct Sequence {
    points: Vec<(f64, f64)>,
    initial: f64,
    last: f64,
    y: Out<f64>,
    changed: EventOut<f64>,
}

impl BlockKind for Sequence {
    const KIND: &'static str = "Sequence";
    const SOURCE: &'static str = include_str!("sequence.rs");
    type Params = SequenceParams;

    fn build(p: SequenceParams, b: &mut Build<'_>) -> Result<Self, String> {
        let initial = finite("initial", p.initial)?;
        for (i, &(t, v)) in p.points.iter().enumerate() {
            if !t.is_finite() || !v.is_finite() {
                return Err(format!("points[{i}] must be finite, found ({t}, {v})"));
            }
            if i > 0 && t <= p.points[i - 1].0 {
                return Err(format!(
                    "points must be sorted by strictly increasing time, found points[{i}] at {t} s after points[{}] at {} s",
                    i - 1,
                    p.points[i - 1].0
                ));
            }
        }
        Ok(Sequence {
            points: p.points,
            initial,
            last: initial,
            y: b.output("y", "value of the latest point at or before t"),
            changed: b.event_out("changed", "fires with the new value when y changes"),
        })
    }
}

impl Block for Sequence {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let t = cx.time_s();
        let n = self.points.partition_point(|&(ti, _)| ti <= t);
        let y = match n.checked_sub(1).and_then(|i| self.points.get(i)) {
            Some(&(_, v)) => v,
            None => self.initial,
        };
        if y != self.last {
            cx.emit(&self.changed, y);
            self.last = y;
        }
        cx.set(&self.y, y);
        Ok(())
    }

    fn reset(&mut self) {
        self.last = self.initial;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::{Harness, HarnessOptions};
    use crate::port::EventCell;

    #[test]
    fn steps_through_points_and_announces_changes() {
        // 50 Hz block on a 1 kHz base: steps at 0, 0.02, 0.04, ...
        let opts = HarnessOptions { base_rate_hz: 1000, period_ticks: Some(20), dir: ".".into(), seed: 0 };
        let mut h = Harness::with::<Sequence>("(initial: -1.0, points: [(0.04, 2.0), (0.05, 3.0), (0.07, 3.0), (0.1, 5.0)])", opts)
            .expect("builds");
        let (y, ch) = (h.output::<f64>("y"), h.output::<EventCell<f64>>("changed"));
        let mut seen = Vec::new();
        for _ in 0..7 {
            h.step();
            let e = h.get(&ch);
            seen.push((h.get(&y), e.seq, e.payload));
        }
        assert_eq!(
            seen,
            [
                (-1.0, 0, 0.0), // t = 0
                (-1.0, 0, 0.0), // 0.02
                (2.0, 1, 2.0),  // 0.04: exactly at the point
                (3.0, 2, 3.0),  // 0.06: 0.05 passed between steps
                (3.0, 2, 3.0),  // 0.08: point at 0.07 keeps the value: no event
                (5.0, 3, 5.0),  // 0.10
                (5.0, 3, 5.0),  // 0.12: holds the last point
            ]
        );
    }

    #[test]
    fn point_at_zero_fires_at_the_first_step() {
        let mut h = Harness::new::<Sequence>("(points: [(0.0, 1.0)])", 50);
        let ch = h.output::<EventCell<f64>>("changed");
        h.step();
        assert_eq!(h.get(&ch), EventCell { seq: 1, payload: 1.0 });
        h.reset();
        h.step();
        assert_eq!(h.get(&ch), EventCell { seq: 1, payload: 1.0 }, "fires again after a reset");
    }

    #[test]
    fn rejects_unsorted_and_non_finite_points() {
        let e = Harness::try_new::<Sequence>("(points: [(1.0, 0.0), (1.0, 2.0)])", 50).err().expect("must fail");
        assert!(e.contains("points[1]") && e.contains("increasing"), "{e}");
        let e = Harness::try_new::<Sequence>("(points: [(0.0, NaN)])", 50).err().expect("must fail");
        assert!(e.contains("points[0]"), "{e}");
    }
}
