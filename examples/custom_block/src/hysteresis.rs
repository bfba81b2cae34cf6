//! Hysteresis (Schmitt trigger): `on` turns true when `u` rises above `high` and false only
//! when it falls below `low`; between the two thresholds it keeps its last value.
//!
//! `y` is `on` as a number (`on_value` or `off_value`), ready to drive an f64 input; `switched`
//! fires (payload: the new state) whenever `on` changes. A NaN input keeps the last state.
//!
//! Ports: input `u` (f64, required); outputs `on` (bool), `y` (f64), event `switched` (bool).
//! Params: `low` (default −0.5), `high` (default 0.5), `low < high`, both finite; `on_value`
//! (default 1.0), `off_value` (default 0.0).

use gaitflow::framework::prelude::*;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HysteresisParams {
    /// Falling threshold: below it the output turns off.
    pub low: f64,
    /// Rising threshold: above it the output turns on.
    pub high: f64,
    /// `y` while on.
    pub on_value: f64,
    /// `y` while off.
    pub off_value: f64,
}

impl Default for HysteresisParams {
    fn default() -> Self {
        HysteresisParams { low: -0.5, high: 0.5, on_value: 1.0, off_value: 0.0 }
    }
}

pub struct Hysteresis {
    p: HysteresisParams,
    state: bool,
    u: In<f64>,
    on: Out<bool>,
    y: Out<f64>,
    switched: EventOut<bool>,
}

impl BlockKind for Hysteresis {
    const KIND: &'static str = "Hysteresis";
    const SOURCE: &'static str = include_str!("hysteresis.rs");
    type Params = HysteresisParams;

    fn build(p: HysteresisParams, b: &mut Build<'_>) -> Result<Self, String> {
        if !(p.low.is_finite() && p.high.is_finite() && p.on_value.is_finite() && p.off_value.is_finite()) {
            return Err(format!("low, high, on_value and off_value must be finite, found {p:?}"));
        }
        if p.low >= p.high {
            return Err(format!("low must be < high, found low = {} ≥ high = {}", p.low, p.high));
        }
        Ok(Hysteresis {
            p,
            state: false,
            u: b.input("u", "input"),
            on: b.output("on", "true from a rise above high until a fall below low"),
            y: b.output("y", "on_value while on, off_value while off"),
            switched: b.event_out("switched", "fires with the new state when `on` changes"),
        })
    }
}

impl Block for Hysteresis {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let u = *cx.get(&self.u);
        let next = if u > self.p.high {
            true
        } else if u < self.p.low {
            false
        } else {
            self.state // also for NaN: both comparisons are false
        };
        if next != self.state {
            self.state = next;
            cx.emit(&self.switched, next);
        }
        cx.set(&self.on, self.state);
        cx.set(&self.y, if self.state { self.p.on_value } else { self.p.off_value });
        Ok(())
    }

    fn reset(&mut self) {
        self.state = false;
    }
}
