//! PassThrough: the raw IMU inclination and inclination rate as the estimate (the "no
//! estimator" baseline of the ablation; thesis section 5.1: "use the inclination state
//! directly"). A non-finite sample is replaced by the last good one and `fault` is raised.
//!
//! Ports: inputs `inclination_rad`, `inclination_rate_rad_per_s` (Vector2, IMU), optional
//! `feet`, `theta`, `theta_dot` (ignored; declared so the estimator kinds are swappable, see
//! the `estimation` module). Outputs `estimated_inclination_rad`,
//! `estimated_inclination_rate_rad_per_s`, `fault` (bool). No params.

use super::{aux_inputs, finite2};
use gaitflow_framework::prelude::*;
use nalgebra::Vector2;

/// Params of [`PassThrough`] (none).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PassThroughParams {}

/// The raw-signal estimator (module doc).
pub struct PassThrough {
    last: [Vector2<f64>; 2],
    incl: In<Vector2<f64>>,
    rate: In<Vector2<f64>>,
    _aux: super::AuxInputs,
    o_incl: Out<Vector2<f64>>,
    o_rate: Out<Vector2<f64>>,
    fault: Out<bool>,
}

impl BlockKind for PassThrough {
    const KIND: &'static str = "PassThrough";
    const SOURCE: &'static str = include_str!("passthrough.rs");
    type Params = PassThroughParams;

    fn build(_: PassThroughParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(PassThrough {
            last: [Vector2::zeros(); 2],
            incl: b.input("inclination_rad", "IMU inclination [φx, φy], rad"),
            rate: b.input("inclination_rate_rad_per_s", "IMU inclination rate [φ̇x, φ̇y], rad/s"),
            _aux: aux_inputs(b),
            o_incl: b.output("estimated_inclination_rad", "inclination (raw), rad"),
            o_rate: b.output("estimated_inclination_rate_rad_per_s", "inclination rate (raw), rad/s"),
            fault: b.output("fault", "an input sample was not finite (last good value held)"),
        })
    }
}

impl Block for PassThrough {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let v = [*cx.get(&self.incl), *cx.get(&self.rate)];
        let mut fault = false;
        for (last, v) in self.last.iter_mut().zip(v) {
            if finite2(&v) {
                *last = v;
            } else {
                fault = true;
            }
        }
        cx.set(&self.o_incl, self.last[0]);
        cx.set(&self.o_rate, self.last[1]);
        cx.set(&self.fault, fault);
        Ok(())
    }

    fn reset(&mut self) {
        self.last = [Vector2::zeros(); 2];
    }
}
