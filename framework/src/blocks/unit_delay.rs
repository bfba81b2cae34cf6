//! UnitDelay: `y(k) = u(k − 1)`, `y(0) = initial` — one tick of delay, for any signal type.
//!
//! The block declares no direct feedthrough, so it breaks algebraic loops: the runtime hands
//! it the previous tick's value of a same-rate input (a latch), and the block passes that on.
//! On a wire from another rate group the input already arrives with the logical-execution-time
//! delay, and no further delay is added.
//!
//! Generic: `u` and `y` carry one signal type, inferred from the wires (f64, a vector, a
//! walking-stack struct such as `gaitflow::TaskSpaceSample`: every registered signal type).
//!
//! When no wire tells the type, `initial` does if it can be only one (`initial: 0.5` is f64).
//!
//! Ports: input `u` (T, required); output `y` (T).
//! Params: `initial` — output at the first tick, a value of T in RON (default: T's default,
//! 0.0 for f64; a vector is a tuple, `initial: (1.0, 0.0)`); numbers in it must be finite.

use super::elementwise::non_finite_path;
use crate::prelude::*;
use crate::registry::GenericKind;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default, bound = "T: Signal")]
pub struct UnitDelayParams<T> {
    /// Output at the first tick.
    pub initial: T,
}

impl<T: Signal> Default for UnitDelayParams<T> {
    fn default() -> Self {
        UnitDelayParams { initial: T::default() }
    }
}

pub struct UnitDelay<T: Signal = f64> {
    initial: T,
    started: bool,
    u: In<T>,
    y: Out<T>,
}

impl<T: Signal> BlockKind for UnitDelay<T> {
    const KIND: &'static str = "UnitDelay";
    const SOURCE: &'static str = include_str!("unit_delay.rs");
    type Params = UnitDelayParams<T>;

    fn build(p: UnitDelayParams<T>, b: &mut Build<'_>) -> Result<Self, String> {
        if let Some(path) = non_finite_path(&p.initial) {
            return Err(format!(
                "initial{}{path} must be finite, found a non-finite number (inf or NaN)",
                if path.is_empty() { "" } else { "." }
            ));
        }
        b.no_direct_feedthrough();
        Ok(UnitDelay {
            initial: p.initial,
            started: false,
            u: b.input("u", "input (read one tick late)"),
            y: b.output("y", "u of the previous tick"),
        })
    }
}

impl<T: Signal> GenericKind for UnitDelay<T> {
    type Of = T;
    fn type_port(name: &str) -> bool {
        matches!(name, "u" | "y")
    }
    fn fits_params(params: &crate::registry::ParamsText) -> bool {
        crate::registry::params_value_is::<T>(params, "initial")
    }
}

impl<T: Signal> Block for UnitDelay<T> {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        // The input is latched by the runtime: it holds u(k − 1) (see the module doc).
        if self.started {
            cx.copy(&self.u, &self.y);
        } else {
            self.started = true;
            cx.out(&self.y).clone_from(&self.initial);
        }
        Ok(())
    }

    fn reset(&mut self) {
        self.started = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    #[test]
    fn has_no_direct_feedthrough() {
        let h = Harness::new::<UnitDelay>("", 1000);
        assert!(!h.direct_feedthrough());
    }

    /// The harness does not latch: the value set before step k plays the latch, i.e. u(k − 1).
    #[test]
    fn outputs_initial_then_the_latched_input() {
        let mut h = Harness::new::<UnitDelay>("(initial: 1.5)", 1000);
        let (u, y) = (h.input::<f64>("u"), h.output::<f64>("y"));
        h.set(&u, 9.0); // latch content at tick 0 is meaningless: the output is `initial`
        h.step();
        assert_eq!(h.get(&y), 1.5);
        h.set(&u, 4.0);
        h.step();
        assert_eq!(h.get(&y), 4.0);
        h.reset();
        h.step();
        assert_eq!(h.get(&y), 1.5, "reset restarts at initial");
    }

    #[test]
    fn rejects_non_finite_initial() {
        let e = Harness::try_new::<UnitDelay>("(initial: inf)", 1000).err().expect("must fail");
        assert!(e.contains("initial") && e.contains("inf"), "{e}");
    }
}
