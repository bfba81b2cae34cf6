//! Switch: `y = u[i]` with `i = clamp(round(select), 0, n − 1)` — a multi-way selector.
//!
//! `select` is an f64 so that any generic source (`Constant`, `Step`, `Sequence`) can drive it:
//! it is rounded to the nearest integer (halves away from zero) and clamped to the valid
//! range. A NaN `select` keeps the previous choice (initially `u0`).
//!
//! Generic: the inputs `u0` … and `y` carry one signal type, inferred from the wires (any
//! registered type); `select` is always f64.
//!
//! Ports: inputs `u0` … `u{n−1}` (T, required), `select` (f64, required); outputs `y` (T)
//! and `index` (u64, the input chosen this step).
//! Params: `inputs` — number of selectable inputs n, 1 to 64 (default 2).

use super::MAX_INPUTS;
use super::elementwise::is_counted;
use crate::prelude::*;
use crate::registry::GenericKind;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SwitchParams {
    /// Number of selectable inputs.
    pub inputs: usize,
}

impl Default for SwitchParams {
    fn default() -> Self {
        SwitchParams { inputs: 2 }
    }
}

pub struct Switch<T: Signal = f64> {
    u: Vec<In<T>>,
    select: In<f64>,
    y: Out<T>,
    index: Out<u64>,
    chosen: usize,
}

impl<T: Signal> BlockKind for Switch<T> {
    const KIND: &'static str = "Switch";
    const SOURCE: &'static str = include_str!("switch.rs");
    type Params = SwitchParams;

    fn build(p: SwitchParams, b: &mut Build<'_>) -> Result<Self, String> {
        if p.inputs == 0 || p.inputs > MAX_INPUTS {
            return Err(format!("inputs must be 1 to {MAX_INPUTS}, found {}", p.inputs));
        }
        let u = (0..p.inputs).map(|i| b.input(&format!("u{i}"), &format!("selected when select rounds to {i}"))).collect();
        Ok(Switch {
            u,
            select: b.input("select", "index of the input to pass (rounded, clamped to 0..n-1)"),
            y: b.output("y", "the selected input"),
            index: b.output("index", "index of the selected input"),
            chosen: 0,
        })
    }
}

impl<T: Signal> GenericKind for Switch<T> {
    type Of = T;
    fn type_port(name: &str) -> bool {
        name == "y" || is_counted(name, "u")
    }
}

impl<T: Signal> Block for Switch<T> {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let s = *cx.get(&self.select);
        if !s.is_nan() {
            let last = (self.u.len() - 1) as f64;
            // In range after the clamp, so the cast is exact.
            self.chosen = s.round().clamp(0.0, last) as usize;
        }
        let Some(u) = self.u.get(self.chosen) else {
            return Err(Fault::new("Switch: selected index out of range (internal error)"));
        };
        cx.copy(u, &self.y);
        cx.set(&self.index, self.chosen as u64);
        Ok(())
    }

    fn reset(&mut self) {
        self.chosen = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    #[test]
    fn selects_rounds_and_clamps() {
        let mut h = Harness::new::<Switch>("(inputs: 3)", 1000);
        let u: Vec<_> = (0..3).map(|i| h.input::<f64>(&format!("u{i}"))).collect();
        let (sel, y, idx) = (h.input::<f64>("select"), h.output::<f64>("y"), h.output::<u64>("index"));
        for (i, u) in u.iter().enumerate() {
            h.set(u, 10.0 * (i as f64 + 1.0));
        }
        for (s, want, want_i) in
            [(0.0, 10.0, 0), (1.0, 20.0, 1), (1.49, 20.0, 1), (1.5, 30.0, 2), (7.0, 30.0, 2), (-3.0, 10.0, 0), (f64::INFINITY, 30.0, 2)]
        {
            h.set(&sel, s);
            h.step();
            assert_eq!((h.get(&y), h.get(&idx)), (want, want_i), "select {s}");
        }
    }

    #[test]
    fn nan_select_keeps_previous_choice() {
        let mut h = Harness::new::<Switch>("", 1000);
        let (u0, u1, sel, y) = (h.input::<f64>("u0"), h.input::<f64>("u1"), h.input::<f64>("select"), h.output::<f64>("y"));
        h.set(&u0, 1.0);
        h.set(&u1, 2.0);
        h.set(&sel, f64::NAN);
        h.step();
        assert_eq!(h.get(&y), 1.0);
        h.set(&sel, 1.0);
        h.step();
        h.set(&sel, f64::NAN);
        h.set(&u1, 5.0);
        h.step();
        assert_eq!(h.get(&y), 5.0);
        h.reset();
        h.step();
        assert_eq!(h.get(&y), 1.0, "reset goes back to u0");
    }

    #[test]
    fn rejects_too_many_inputs() {
        let e = Harness::try_new::<Switch>("(inputs: 1000)", 1000).err().expect("must fail");
        assert!(e.contains("inputs") && e.contains("1000"), "{e}");
    }
}
