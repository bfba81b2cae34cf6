//! Any: logical OR of boolean inputs, `y = u0 ∨ u1 ∨ … ∨ u{n−1}` — e.g. several fault flags
//! combined into the one fault input of a supervisor.
//!
//! Ports: inputs `u0`, `u1`, … `u{n−1}` (bool, required; n = `inputs`), output `y` (bool).
//! Params: `inputs` — the number of inputs, 1 to 64 (default 2).

use super::MAX_INPUTS;
use crate::prelude::*;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AnyParams {
    /// Number of inputs.
    pub inputs: usize,
}

impl Default for AnyParams {
    fn default() -> Self {
        AnyParams { inputs: 2 }
    }
}

pub struct Any {
    u: Vec<In<bool>>,
    y: Out<bool>,
}

impl BlockKind for Any {
    const KIND: &'static str = "Any";
    const SOURCE: &'static str = include_str!("any.rs");
    type Params = AnyParams;

    fn build(p: AnyParams, b: &mut Build<'_>) -> Result<Self, String> {
        if p.inputs == 0 || p.inputs > MAX_INPUTS {
            return Err(format!("inputs must be 1 to {MAX_INPUTS}, found {}", p.inputs));
        }
        let u = (0..p.inputs).map(|i| b.input(&format!("u{i}"), &format!("input {i}"))).collect();
        Ok(Any { u, y: b.output("y", "true if any input is true") })
    }
}

impl Block for Any {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let y = self.u.iter().any(|u| *cx.get(u));
        cx.set(&self.y, y);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    #[test]
    fn or_of_three() {
        let mut h = Harness::new::<Any>("(inputs: 3)", 1000);
        let (u0, u1, u2, y) = (h.input::<bool>("u0"), h.input::<bool>("u1"), h.input::<bool>("u2"), h.output::<bool>("y"));
        h.step();
        assert!(!h.get(&y));
        h.set(&u2, true);
        h.step();
        assert!(h.get(&y));
        h.set(&u2, false);
        h.set(&u0, true);
        h.set(&u1, true);
        h.step();
        assert!(h.get(&y));
        assert!(Harness::try_new::<Any>("(inputs: 0)", 1000).is_err());
    }
}
