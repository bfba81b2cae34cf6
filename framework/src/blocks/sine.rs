//! Sine: `y = offset + amplitude · sin(2π · frequency_hz · t + phase_rad)`.
//!
//! The phase is reduced to one period before `sin` (`2π · frac(f·t)`), so long runs keep full
//! precision.
//!
//! Ports: output `y` (f64).
//! Params: `amplitude` (default 1.0); `frequency_hz` — in Hz, ≥ 0 (default 1.0); `phase_rad` —
//! phase at t = 0 in rad (default 0.0); `offset` (default 0.0). All must be finite.

use super::finite;
use crate::prelude::*;
use std::f64::consts::TAU;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SineParams {
    /// Peak amplitude.
    pub amplitude: f64,
    /// Frequency in Hz (≥ 0).
    pub frequency_hz: f64,
    /// Phase at t = 0 in radians.
    pub phase_rad: f64,
    /// Constant added to the sine.
    pub offset: f64,
}

impl Default for SineParams {
    fn default() -> Self {
        SineParams { amplitude: 1.0, frequency_hz: 1.0, phase_rad: 0.0, offset: 0.0 }
    }
}

pub struct Sine {
    p: SineParams,
    y: Out<f64>,
}

impl BlockKind for Sine {
    const KIND: &'static str = "Sine";
    const SOURCE: &'static str = include_str!("sine.rs");
    type Params = SineParams;

    fn build(p: SineParams, b: &mut Build<'_>) -> Result<Self, String> {
        finite("amplitude", p.amplitude)?;
        if !(p.frequency_hz.is_finite() && p.frequency_hz >= 0.0) {
            return Err(format!("frequency_hz must be a finite number ≥ 0, found {}", p.frequency_hz));
        }
        finite("phase_rad", p.phase_rad)?;
        finite("offset", p.offset)?;
        Ok(Sine { p, y: b.output("y", "offset + amplitude · sin(2π f t + phase_rad)") })
    }
}

impl Block for Sine {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let cycles = (self.p.frequency_hz * cx.time_s()).fract();
        let y = self.p.offset + self.p.amplitude * (TAU * cycles + self.p.phase_rad).sin();
        cx.set(&self.y, y);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    #[test]
    fn matches_the_formula() {
        let mut h = Harness::new::<Sine>("(amplitude: 2.0, frequency_hz: 5.0, phase_rad: 0.3, offset: -1.0)", 1000);
        let y = h.output::<f64>("y");
        for k in 0..1000 {
            h.step();
            let t = k as f64 / 1000.0;
            let want = -1.0 + 2.0 * (TAU * 5.0 * t + 0.3).sin();
            assert!((h.get(&y) - want).abs() < 1e-12, "t={t}: {} vs {want}", h.get(&y));
        }
    }

    #[test]
    fn quarter_period_is_the_peak() {
        let mut h = Harness::new::<Sine>("(frequency_hz: 2.5)", 10);
        let y = h.output::<f64>("y");
        h.step_n(2); // second step at t = 0.1 s = a quarter period
        assert!((h.get(&y) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn rejects_negative_frequency() {
        let e = Harness::try_new::<Sine>("(frequency_hz: -1.0)", 1000).err().expect("must fail");
        assert!(e.contains("frequency_hz") && e.contains("-1"), "{e}");
    }
}
