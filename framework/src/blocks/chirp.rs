//! Chirp: linear frequency sweep `y = offset + amplitude · sin φ(t)` from `f0_hz` to `f1_hz`.
//!
//! The phase is the exact integral of the instantaneous frequency
//! `f(t) = f0 + (f1 − f0) · t / T` (`T = duration_s`):
//! `φ(t) = 2π (f0 t + (f1 − f0) t² / (2T))` for `t ≤ T`; after the sweep the frequency holds
//! at `f1`: `φ(t) = φ(T) + 2π f1 (t − T)`. The sweep starts at t = 0 with phase 0.
//!
//! Ports: output `y` (f64).
//! Params: `amplitude` (default 1.0); `f0_hz` — start frequency in Hz, ≥ 0 (default 0.1);
//! `f1_hz` — end frequency in Hz, ≥ 0 (default 10.0); `duration_s` — sweep time in s, > 0
//! (default 10.0); `offset` (default 0.0).

use super::{finite, positive};
use crate::prelude::*;
use std::f64::consts::TAU;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChirpParams {
    /// Peak amplitude.
    pub amplitude: f64,
    /// Frequency at t = 0 in Hz.
    pub f0_hz: f64,
    /// Frequency at t = duration_s (and after) in Hz.
    pub f1_hz: f64,
    /// Sweep duration in seconds.
    pub duration_s: f64,
    /// Constant added to the signal.
    pub offset: f64,
}

impl Default for ChirpParams {
    fn default() -> Self {
        ChirpParams { amplitude: 1.0, f0_hz: 0.1, f1_hz: 10.0, duration_s: 10.0, offset: 0.0 }
    }
}

pub struct Chirp {
    p: ChirpParams,
    y: Out<f64>,
}

impl Chirp {
    /// Phase in cycles (φ / 2π) at time `t`.
    fn cycles(p: &ChirpParams, t: f64) -> f64 {
        let big_t = p.duration_s;
        if t <= big_t {
            p.f0_hz * t + (p.f1_hz - p.f0_hz) * t * t / (2.0 * big_t)
        } else {
            0.5 * (p.f0_hz + p.f1_hz) * big_t + p.f1_hz * (t - big_t)
        }
    }
}

impl BlockKind for Chirp {
    const KIND: &'static str = "Chirp";
    const SOURCE: &'static str = include_str!("chirp.rs");
    type Params = ChirpParams;

    fn build(p: ChirpParams, b: &mut Build<'_>) -> Result<Self, String> {
        finite("amplitude", p.amplitude)?;
        for (name, f) in [("f0_hz", p.f0_hz), ("f1_hz", p.f1_hz)] {
            if !(f.is_finite() && f >= 0.0) {
                return Err(format!("{name} must be a finite number ≥ 0, found {f}"));
            }
        }
        positive("duration_s", p.duration_s)?;
        finite("offset", p.offset)?;
        Ok(Chirp { p, y: b.output("y", "offset + amplitude · sin φ(t), linear sweep f0 → f1") })
    }
}

impl Block for Chirp {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let c = Self::cycles(&self.p, cx.time_s()).fract();
        cx.set(&self.y, self.p.offset + self.p.amplitude * (TAU * c).sin());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::Harness;

    /// y at the given ticks for f0 = 1, f1 = 3, T = 2 at 1 kHz: φ/2π = t + t²/2 up to t = 2
    /// (4 cycles), then 4 + 3 (t − 2).
    #[test]
    fn phase_is_the_exact_integral() {
        let mut h = Harness::new::<Chirp>("(amplitude: 2.0, f0_hz: 1.0, f1_hz: 3.0, duration_s: 2.0, offset: 0.5)", 1000);
        let y = h.output::<f64>("y");
        let mut at = std::collections::BTreeMap::new();
        for k in 0..=2250 {
            h.step();
            at.insert(k, h.get(&y));
        }
        let close = |k: u64, want: f64| assert!((at[&k] - want).abs() < 1e-12, "tick {k}: {} vs {want}", at[&k]);
        close(0, 0.5);
        close(500, 0.5 - 2.0 * std::f64::consts::FRAC_1_SQRT_2); // 0.625 cycles
        close(1000, 0.5); // 1.5 cycles
        close(2000, 0.5); // 4 cycles
        close(2250, 0.5 - 2.0); // 4.75 cycles: frequency held at f1 after the sweep
        close(2083, 0.5 + 2.0 * (TAU * (4.0 + 3.0 * 0.083f64)).sin());
    }

    #[test]
    fn instantaneous_frequency_sweeps_linearly() {
        // Numerical derivative of the phase equals f0 + (f1 − f0) t / T.
        let p = ChirpParams { amplitude: 1.0, f0_hz: 2.0, f1_hz: 10.0, duration_s: 4.0, offset: 0.0 };
        for t in [0.5, 1.0, 2.0, 3.5] {
            let h = 1e-6;
            let f = (Chirp::cycles(&p, t + h) - Chirp::cycles(&p, t - h)) / (2.0 * h);
            assert!((f - (2.0 + 2.0 * t)).abs() < 1e-6, "t={t}: {f}");
        }
        let f_after = (Chirp::cycles(&p, 6.0) - Chirp::cycles(&p, 5.0)) / 1.0;
        assert!((f_after - 10.0).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_params() {
        let e = Harness::try_new::<Chirp>("(duration_s: 0.0)", 1000).err().expect("must fail");
        assert!(e.contains("duration_s") && e.contains('0'), "{e}");
        let e = Harness::try_new::<Chirp>("(f1_hz: -5.0)", 1000).err().expect("must fail");
        assert!(e.contains("f1_hz") && e.contains("-5"), "{e}");
    }
}
