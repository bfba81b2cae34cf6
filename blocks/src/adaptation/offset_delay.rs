//! FootholdOffsetDelay: `y(k) = u(k − 1)` for a [`FootholdOffset`] — the one-tick delay on the
//! foothold hand-over loop `pattern → sampler → FootTrajectoryModifier → pattern` (see the
//! `adaptation` module doc). Declares no direct feedthrough, so the runtime hands it the
//! previous tick's input and the loop is not algebraic.
//!
//! Ports: input `u` (`gaitflow::FootholdOffset`, default zero); output `y`. No params.

use super::FootholdOffset;
use gaitflow_framework::prelude::*;

/// No parameters.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OffsetDelayParams {}

/// Block: see the module doc.
pub struct FootholdOffsetDelay {
    u: In<FootholdOffset>,
    y: Out<FootholdOffset>,
}

impl BlockKind for FootholdOffsetDelay {
    const KIND: &'static str = "FootholdOffsetDelay";
    const SOURCE: &'static str = include_str!("offset_delay.rs");
    type Params = OffsetDelayParams;

    fn build(_: OffsetDelayParams, b: &mut Build<'_>) -> Result<Self, String> {
        b.no_direct_feedthrough();
        Ok(FootholdOffsetDelay {
            u: b.input_or("u", FootholdOffset::default(), "foothold offset (read one tick late)"),
            y: b.output("y", "the input of the previous tick"),
        })
    }
}

impl Block for FootholdOffsetDelay {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let v = *cx.get(&self.u);
        let finite = v.feet_m.iter().all(|f| f.iter().all(|x| x.is_finite()));
        cx.set(&self.y, if finite { v } else { FootholdOffset::default() });
        Ok(())
    }
}
