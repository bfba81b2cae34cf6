//! LowPass: first-order low-pass `T ẏ + y = u`, discretised exactly for a held input.
//!
//! With `h` the block period and `a = e^(−h/T)`: `y_k = a · y_{k−1} + (1 − a) · u_k`, the
//! exact solution at the end of a period over which the input is held at `u_k`; `y_{−1} =
//! initial`. A unit step applied from step 0 on gives `y = 1 − e^(−(k+1)·h/T)` after step k.
//! Give the time constant either directly (`time_constant_s`) or as a −3 dB cutoff
//! (`cutoff_hz`, `T = 1 / (2π f_c)`) — exactly one of the two. A non-finite input is not
//! filtered in: `y` holds its last value and `fault` is true for that step.
//!
//! Needs a fixed rate (`rate:`, not `trigger:`).
//!
//! Generic: `u` and `y` carry f64 or a fixed-size vector, inferred from the wires, filtered
//! element by element with one time constant; an input with any non-finite element is not
//! filtered in at all (`y` holds, `fault` is true).
//!
//! Ports: input `u` (T, required); outputs `y` (T), `fault` (bool).
//! Params: `time_constant_s` — T in s, > 0; or `cutoff_hz` — in Hz, > 0 (no default: give one,
//! e.g. `(cutoff_hz: 20.0)`); `initial` — state before the first step (default 0.0; one
//! number, or one per element).

use super::elementwise::{Elementwise, Scalars};
use super::positive;
use crate::prelude::*;
use crate::registry::GenericKind;

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LowPassParams {
    /// Time constant T in seconds (give this or `cutoff_hz`).
    #[serde(with = "plain_option", skip_serializing_if = "Option::is_none")]
    pub time_constant_s: Option<f64>,
    /// −3 dB cutoff frequency in Hz (give this or `time_constant_s`).
    #[serde(with = "plain_option", skip_serializing_if = "Option::is_none")]
    pub cutoff_hz: Option<f64>,
    /// State before the first step (one, or one per element).
    pub initial: Scalars,
}

/// An optional number written as a plain number (`cutoff_hz: 20.0`, not `Some(20.0)`); a
/// missing field is `None`.
mod plain_option {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(x) => s.serialize_f64(*x),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        f64::deserialize(d).map(Some)
    }
}

pub struct LowPass<T: Elementwise = f64> {
    a: f64,
    b: f64,
    initial: T,
    state: T,
    u: In<T>,
    y: Out<T>,
    fault: Out<bool>,
}

impl<T: Elementwise> GenericKind for LowPass<T> {
    type Of = T;
    fn type_port(name: &str) -> bool {
        matches!(name, "u" | "y")
    }
}

impl<T: Elementwise> BlockKind for LowPass<T> {
    const KIND: &'static str = "LowPass";
    const SOURCE: &'static str = include_str!("low_pass.rs");
    type Params = LowPassParams;

    fn build(p: LowPassParams, b: &mut Build<'_>) -> Result<Self, String> {
        let t = match (p.time_constant_s, p.cutoff_hz) {
            (Some(t), None) => positive("time_constant_s", t)?,
            (None, Some(f)) => 1.0 / (std::f64::consts::TAU * positive("cutoff_hz", f)?),
            (Some(t), Some(f)) => {
                return Err(format!("give either time_constant_s or cutoff_hz, not both (found time_constant_s = {t}, cutoff_hz = {f})"));
            }
            (None, None) => {
                return Err("give time_constant_s or cutoff_hz (found neither), e.g. `(cutoff_hz: 20.0)`".into());
            }
        };
        let initial: T = p.initial.finite("initial")?;
        let h = b.require_period()?;
        // b = 1 − e^(−h/T), computed without cancellation for h ≪ T.
        let gain = -(-h / t).exp_m1();
        Ok(LowPass {
            a: 1.0 - gain,
            b: gain,
            initial,
            state: initial,
            u: b.input("u", "input"),
            y: b.output("y", "filtered input"),
            fault: b.output("fault", "true in steps whose input was not finite (y held)"),
        })
    }
}

impl<T: Elementwise> Block for LowPass<T> {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let u = *cx.get(&self.u);
        let ok = !u.any(|x| !x.is_finite());
        if ok {
            let (a, b) = (self.a, self.b);
            self.state = self.state.zip(u, |s, u| a * s + b * u);
        }
        cx.set(&self.y, self.state);
        cx.set(&self.fault, !ok);
        Ok(())
    }

    fn reset(&mut self) {
        self.state = self.initial;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::{Harness, HarnessOptions};

    #[test]
    fn step_response_is_exact() {
        let tau = 0.05;
        let mut h = Harness::new::<LowPass>("(time_constant_s: 0.05)", 1000);
        let (u, y) = (h.input::<f64>("u"), h.output::<f64>("y"));
        h.set(&u, 1.0);
        for n in 1..=1000 {
            h.step();
            // n periods of input applied
            let t = n as f64 / 1000.0;
            let want = 1.0 - (-t / tau).exp();
            assert!((h.get(&y) - want).abs() < 1e-12, "n={n}: {} vs {want}", h.get(&y));
        }
    }

    #[test]
    fn cutoff_and_initial() {
        // cutoff 1/(2π) Hz is T = 1 s; from initial 2 towards 0: y = 2 e^(−t).
        let opts = HarnessOptions { base_rate_hz: 1000, period_ticks: Some(10), dir: ".".into(), seed: 0 };
        let mut h = Harness::with::<LowPass>("(cutoff_hz: 0.15915494309189535, initial: 2.0)", opts).expect("builds");
        let (_u, y) = (h.input::<f64>("u"), h.output::<f64>("y"));
        h.step_n(100); // 100 periods of 10 ms
        assert!((h.get(&y) - 2.0 * (-1.0f64).exp()).abs() < 1e-12, "{}", h.get(&y));
        h.reset();
        h.step();
        assert!((h.get(&y) - 2.0 * (-0.01f64).exp()).abs() < 1e-12);
    }

    #[test]
    fn non_finite_input_holds_state() {
        let mut h = Harness::new::<LowPass>("(time_constant_s: 0.1, initial: 1.0)", 100);
        let (u, y, f) = (h.input::<f64>("u"), h.output::<f64>("y"), h.output::<bool>("fault"));
        h.set(&u, f64::INFINITY);
        h.step();
        assert_eq!((h.get(&y), h.get(&f)), (1.0, true));
        h.set(&u, 1.0);
        h.step();
        assert_eq!((h.get(&y), h.get(&f)), (1.0, false));
    }

    #[test]
    fn exactly_one_of_time_constant_and_cutoff() {
        let e = Harness::try_new::<LowPass>("", 1000).err().expect("none must fail");
        assert!(e.contains("time_constant_s") && e.contains("cutoff_hz"), "{e}");
        let e = Harness::try_new::<LowPass>("(time_constant_s: 0.1, cutoff_hz: 3.0)", 1000).err().expect("both must fail");
        assert!(e.contains("not both"), "{e}");
        let e = Harness::try_new::<LowPass>("(time_constant_s: -0.1)", 1000).err().expect("negative must fail");
        assert!(e.contains("time_constant_s") && e.contains("-0.1"), "{e}");
        let e = Harness::try_new::<LowPass>("(cutoff_hz: inf)", 1000).err().expect("inf must fail");
        assert!(e.contains("cutoff_hz") && e.contains("inf"), "{e}");
        let opts = HarnessOptions { base_rate_hz: 1000, period_ticks: None, dir: ".".into(), seed: 0 };
        assert!(Harness::with::<LowPass>("(cutoff_hz: 3.0)", opts).is_err(), "triggered must fail");
    }

    #[test]
    fn params_round_trip_as_plain_numbers() {
        let p: LowPassParams = ron::from_str("(cutoff_hz: 20.0)").expect("parses");
        assert_eq!((p.time_constant_s, p.cutoff_hz), (None, Some(20.0)));
        assert_eq!(ron::to_string(&p).expect("serialises"), "(cutoff_hz:20.0,initial:0.0)");
    }
}
