//! Pid: parallel PID controller `u = kp·e + ki·∫e dt + D + feedforward`, `e = setpoint −
//! measurement`, with output limits and anti-windup.
//!
//! The derivative acts on the measurement only (no kick on setpoint steps) and is low-pass
//! filtered: `T_f Ḋ + D = −kd · ẏ` with `T_f = derivative_filter_s` (0 = unfiltered).
//! Everything is discretised by backward Euler with the block period `h`:
//!
//! - `D_k = (T_f · D_{k−1} − kd · (y_k − y_{k−1})) / (T_f + h)` (no derivative at the first
//!   step),
//! - `I_k = I_{k−1} + ki · h · e_k` (the integral includes the current error),
//! - `v_k = kp · e_k + I_k + D_k + feedforward_k`, `u_k = clamp(v_k, u_min, u_max)`.
//!
//! Anti-windup (`anti_windup`):
//!
//! - `Clamping` (default; conditional integration): in a step where integrating would push
//!   the output beyond a limit, the integral moves at most up to that limit
//!   (`I_k = clamp(I*, …)` so that `v_k = limit`) and never further; it is left where it
//!   is if the output is already beyond the limit for other reasons (P, D, feedforward).
//! - `BackCalculation(kb)`: `İ = ki·e + kb·(u − v)`, solved implicitly per step
//!   (`I_k = (I* + h·kb·(limit − w)) / (1 + h·kb)` while saturated, `I* = I_{k−1} + ki·h·e_k`,
//!   `w = v_k − I_k`), which is stable for any `kb > 0`. In steady saturation the integral
//!   settles at `limit − w + ki·e/kb`; `kb` in 1/s, typically `1/T_i = ki/kp` to `10/T_i`.
//! - `Off`: integrate regardless (for comparisons; winds up).
//!
//! If `setpoint`, `measurement` or `feedforward` is not finite, the controller holds its last
//! output and state and sets `fault` for that step. Needs a fixed rate (`rate:`).
//!
//! Ports: inputs `setpoint` (f64, required), `measurement` (f64, required), `feedforward` (f64,
//! optional, default 0); outputs `u` (f64), `saturated` (bool: `v` with this step's full
//! integration, `w + I*`, is beyond a limit, i.e. the limits or anti-windup act), `integral`
//! (f64, the integral term `I`), `fault` (bool).
//! Params: `kp` (default 1.0), `ki` in 1/s (default 0.0), `kd` in s (default 0.0) — finite,
//! any sign; `derivative_filter_s` — T_f in s, ≥ 0 (default 0.01); `u_min`, `u_max` — output
//! limits, ±inf allowed (defaults −inf, inf); `anti_windup` — `Clamping` (default),
//! `BackCalculation(kb)` with kb > 0 in 1/s, or `Off`; `initial_integral` — I before the first
//! step (default 0.0).

use super::finite;
use crate::prelude::*;

/// How the integrator is kept from winding up while the output saturates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum AntiWindup {
    /// Integrate regardless of saturation.
    Off,
    /// Conditional integration: stop integrating into a saturated limit.
    Clamping,
    /// Back-calculation with tracking gain kb (1/s).
    BackCalculation(f64),
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PidParams {
    /// Proportional gain.
    pub kp: f64,
    /// Integral gain (1/s).
    pub ki: f64,
    /// Derivative gain (s).
    pub kd: f64,
    /// Time constant of the derivative filter in seconds (0 = no filter).
    pub derivative_filter_s: f64,
    /// Lower output limit (may be -inf).
    pub u_min: f64,
    /// Upper output limit (may be inf).
    pub u_max: f64,
    /// Anti-windup scheme.
    pub anti_windup: AntiWindup,
    /// Integral term before the first step.
    pub initial_integral: f64,
}

impl Default for PidParams {
    fn default() -> Self {
        PidParams {
            kp: 1.0,
            ki: 0.0,
            kd: 0.0,
            derivative_filter_s: 0.01,
            u_min: f64::NEG_INFINITY,
            u_max: f64::INFINITY,
            anti_windup: AntiWindup::Clamping,
            initial_integral: 0.0,
        }
    }
}

pub struct Pid {
    p: PidParams,
    h: f64,
    integral: f64,
    d: f64,
    y_prev: Option<f64>,
    u_last: f64,
    setpoint: In<f64>,
    measurement: In<f64>,
    feedforward: In<f64>,
    u: Out<f64>,
    saturated: Out<bool>,
    integral_out: Out<f64>,
    fault: Out<bool>,
}

impl BlockKind for Pid {
    const KIND: &'static str = "Pid";
    const SOURCE: &'static str = include_str!("pid.rs");
    type Params = PidParams;

    fn build(p: PidParams, b: &mut Build<'_>) -> Result<Self, String> {
        finite("kp", p.kp)?;
        finite("ki", p.ki)?;
        finite("kd", p.kd)?;
        finite("initial_integral", p.initial_integral)?;
        if !(p.derivative_filter_s.is_finite() && p.derivative_filter_s >= 0.0) {
            return Err(format!("derivative_filter_s must be a finite number ≥ 0, found {}", p.derivative_filter_s));
        }
        if p.u_min.is_nan() || p.u_max.is_nan() || p.u_min > p.u_max {
            return Err(format!("u_min must be ≤ u_max (neither NaN), found u_min = {}, u_max = {}", p.u_min, p.u_max));
        }
        if let AntiWindup::BackCalculation(kb) = p.anti_windup
            && !(kb.is_finite() && kb > 0.0)
        {
            return Err(format!("anti_windup: BackCalculation(kb) needs a finite kb > 0, found {kb}"));
        }
        let h = b.require_period()?;
        Ok(Pid {
            h,
            integral: p.initial_integral,
            d: 0.0,
            y_prev: None,
            u_last: 0.0,
            setpoint: b.input("setpoint", "reference"),
            measurement: b.input("measurement", "measured value"),
            feedforward: b.input_or("feedforward", 0.0, "added to the output before the limits"),
            u: b.output("u", "controller output, within [u_min, u_max]"),
            saturated: b.output("saturated", "true while the unlimited output is beyond a limit"),
            integral_out: b.output("integral", "integral term ki ∫e dt"),
            fault: b.output("fault", "true in steps with a non-finite input (output and state held)"),
            p,
        })
    }
}

impl Block for Pid {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let (r, y, ff) = (*cx.get(&self.setpoint), *cx.get(&self.measurement), *cx.get(&self.feedforward));
        if !(r.is_finite() && y.is_finite() && ff.is_finite()) {
            cx.set(&self.u, self.u_last);
            cx.set(&self.fault, true);
            return Ok(());
        }
        let (p, h) = (&self.p, self.h);
        let e = r - y;
        let dy = self.y_prev.map_or(0.0, |y0| y - y0);
        let d = (p.derivative_filter_s * self.d - p.kd * dy) / (p.derivative_filter_s + h);
        let w = p.kp * e + d + ff;
        let di = p.ki * h * e;
        let candidate = self.integral + di;
        let v_candidate = w + candidate;
        let integral = match p.anti_windup {
            AntiWindup::Off => candidate,
            // Integrate up to the limit, never beyond it (and never away from it because
            // of the clamp: the integral only stops).
            AntiWindup::Clamping if v_candidate > p.u_max && di > 0.0 => candidate.min(self.integral.max(p.u_max - w)),
            AntiWindup::Clamping if v_candidate < p.u_min && di < 0.0 => candidate.max(self.integral.min(p.u_min - w)),
            AntiWindup::Clamping => candidate,
            AntiWindup::BackCalculation(kb) => {
                let limit = if v_candidate > p.u_max {
                    Some(p.u_max)
                } else if v_candidate < p.u_min {
                    Some(p.u_min)
                } else {
                    None
                };
                match limit {
                    Some(l) => (candidate + h * kb * (l - w)) / (1.0 + h * kb),
                    None => candidate,
                }
            }
        };
        let v = w + integral;
        let u = if v > p.u_max {
            p.u_max
        } else if v < p.u_min {
            p.u_min
        } else {
            v
        };
        let saturated = v_candidate > p.u_max || v_candidate < p.u_min;
        if !(u.is_finite() && integral.is_finite() && d.is_finite()) {
            // Overflow of finite but huge inputs: hold rather than emit inf/NaN.
            cx.set(&self.u, self.u_last);
            cx.set(&self.fault, true);
            return Ok(());
        }
        self.integral = integral;
        self.d = d;
        self.y_prev = Some(y);
        self.u_last = u;
        cx.set(&self.u, u);
        cx.set(&self.saturated, saturated);
        cx.set(&self.integral_out, integral);
        cx.set(&self.fault, false);
        Ok(())
    }

    fn reset(&mut self) {
        self.integral = self.p.initial_integral;
        self.d = 0.0;
        self.y_prev = None;
        self.u_last = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::{Harness, HarnessOptions};
    use crate::blocks::testing::{TestIn, TestOut};

    struct Io {
        h: Harness,
        r: TestIn<f64>,
        y: TestIn<f64>,
        u: TestOut<f64>,
        sat: TestOut<bool>,
        i: TestOut<f64>,
    }

    fn pid(params: &str, rate: u32) -> Io {
        let mut h = Harness::new::<Pid>(params, rate);
        let (r, y) = (h.input::<f64>("setpoint"), h.input::<f64>("measurement"));
        let (u, sat, i) = (h.output::<f64>("u"), h.output::<bool>("saturated"), h.output::<f64>("integral"));
        Io { h, r, y, u, sat, i }
    }

    #[test]
    fn proportional_only() {
        let mut c = pid("(kp: 2.5)", 1000);
        c.h.set(&c.r, 1.0);
        c.h.set(&c.y, 0.2);
        c.h.step();
        assert!((c.h.get(&c.u) - 2.0).abs() < 1e-15);
        assert!(!c.h.get(&c.sat));
    }

    #[test]
    fn integral_is_backward_euler() {
        // ki = 4, h = 0.01, e = 0.5: I_k = 0.02 · k, u = I (kp = 0).
        let mut c = pid("(kp: 0.0, ki: 4.0)", 100);
        c.h.set(&c.r, 0.5);
        for k in 1..=10 {
            c.h.step();
            assert!((c.h.get(&c.u) - 0.02 * k as f64).abs() < 1e-14, "k={k}: {}", c.h.get(&c.u));
            assert_eq!(c.h.get(&c.u), c.h.get(&c.i));
        }
    }

    #[test]
    fn feedforward_is_added() {
        let mut c = pid("(kp: 1.0)", 1000);
        let ff = c.h.input::<f64>("feedforward");
        c.h.set(&c.r, 1.0);
        c.h.set(&ff, 0.25);
        c.h.step();
        assert_eq!(c.h.get(&c.u), 1.25);
    }

    #[test]
    fn derivative_acts_on_measurement_only_and_is_filtered() {
        let mut c = pid("(kp: 0.0, kd: 0.5, derivative_filter_s: 0.02)", 1000);
        // A setpoint step gives no kick.
        c.h.set(&c.r, 10.0);
        c.h.step_n(3);
        assert_eq!(c.h.get(&c.u), 0.0);
        // A measurement ramp of slope 2/s: D → −kd · 2 = −1 with time constant T_f.
        let mut d = Vec::new();
        for k in 1..=400 {
            c.h.set(&c.y, 2.0 * k as f64 / 1000.0);
            c.h.step();
            d.push(c.h.get(&c.u));
        }
        // First ramp step: D_1 = −kd · Δy / (T_f + h) = −0.5 · 0.002 / 0.021.
        assert!((d[0] + 0.5 * 0.002 / 0.021).abs() < 1e-15, "{}", d[0]);
        assert!((d[399] + 1.0).abs() < 1e-6, "{}", d[399]);
    }

    #[test]
    fn pi_on_a_first_order_plant_reaches_the_setpoint() {
        // Plant τ ẏ + y = K u (τ = 0.2 s, K = 2), exact ZOH discretisation at 1 kHz; the
        // plant output fed back is the one from before this controller step.
        let mut c = pid("(kp: 1.0, ki: 5.0, u_min: -10.0, u_max: 10.0)", 1000);
        let (tau, gain, h): (f64, f64, f64) = (0.2, 2.0, 0.001);
        let a = (-h / tau).exp();
        let mut y = 0.0;
        c.h.set(&c.r, 1.5);
        for _ in 0..5000 {
            c.h.set(&c.y, y);
            c.h.step();
            y = a * y + (1.0 - a) * gain * c.h.get(&c.u);
        }
        assert!((y - 1.5).abs() < 1e-6, "y = {y}");
        // The integral carries the steady-state output u = y / K.
        assert!((c.h.get(&c.i) - 0.75).abs() < 1e-5, "I = {}", c.h.get(&c.i));
    }

    /// Measurement stuck at 0, setpoint 1 for 10 s with u_max = 2, then setpoint −1.
    /// Returns (integral after the saturated phase, seconds until u leaves u_max after the
    /// setpoint change).
    fn windup(anti_windup: &str) -> (f64, f64) {
        let mut c = pid(&format!("(kp: 1.0, ki: 1.0, u_min: -2.0, u_max: 2.0, anti_windup: {anti_windup})"), 100);
        c.h.set(&c.r, 1.0);
        c.h.step_n(1000);
        assert_eq!(c.h.get(&c.u), 2.0);
        assert!(c.h.get(&c.sat));
        let wound = c.h.get(&c.i);
        c.h.set(&c.r, -1.0);
        let mut n = 0;
        loop {
            c.h.step();
            if c.h.get(&c.u) < 2.0 || n > 10_000 {
                break;
            }
            n += 1;
        }
        (wound, n as f64 / 100.0)
    }

    #[test]
    fn anti_windup_keeps_the_integrator_from_winding_up() {
        let (i_off, t_off) = windup("Off");
        let (i_clamp, t_clamp) = windup("Clamping");
        let (i_back, t_back) = windup("BackCalculation(10.0)");
        // Off: I = ki · e · t = 10; leaves the limit when −1 + I < 2, i.e. after ~7 s.
        assert!((i_off - 10.0).abs() < 1e-9, "{i_off}");
        assert!((t_off - 7.0).abs() < 0.02, "{t_off}");
        // Clamping: I stops where kp·e + I reaches u_max = 2, i.e. at I = 1.
        assert!((i_clamp - 1.0).abs() < 1e-12, "{i_clamp}");
        assert_eq!(t_clamp, 0.0);
        // Back-calculation: steady I = u_max − w + ki·e/kb = 2 − 1 + 0.1.
        assert!((i_back - 1.1).abs() < 1e-9, "{i_back}");
        assert_eq!(t_back, 0.0);
    }

    #[test]
    fn non_finite_input_holds_output_and_state() {
        let mut c = pid("(kp: 1.0, ki: 1.0)", 100);
        let fault = c.h.output::<bool>("fault");
        c.h.set(&c.r, 1.0);
        c.h.step();
        let (u0, i0) = (c.h.get(&c.u), c.h.get(&c.i));
        c.h.set(&c.y, f64::NAN);
        c.h.step_n(3);
        assert_eq!((c.h.get(&c.u), c.h.get(&c.i), c.h.get(&fault)), (u0, i0, true));
        c.h.set(&c.y, 0.0);
        c.h.step();
        assert!(!c.h.get(&fault));
        assert!((c.h.get(&c.i) - 0.02).abs() < 1e-15, "integration resumes where it stopped");
    }

    #[test]
    fn reset_clears_state() {
        let mut c = pid("(kp: 0.0, ki: 1.0, initial_integral: 0.5)", 100);
        c.h.set(&c.r, 1.0);
        c.h.step_n(10);
        c.h.reset();
        c.h.step();
        assert!((c.h.get(&c.u) - 0.51).abs() < 1e-15, "{}", c.h.get(&c.u));
    }

    #[test]
    fn rejects_bad_params() {
        for (p, what) in [
            ("(u_min: 1.0, u_max: 0.0)", "u_min"),
            ("(kp: NaN)", "kp"),
            ("(derivative_filter_s: -0.1)", "derivative_filter_s"),
            ("(anti_windup: BackCalculation(0.0))", "kb"),
        ] {
            let e = Harness::try_new::<Pid>(p, 1000).err().unwrap_or_else(|| panic!("{p} must fail"));
            assert!(e.contains(what), "{p}: {e}");
        }
        let opts = HarnessOptions { base_rate_hz: 1000, period_ticks: None, dir: ".".into(), seed: 0 };
        assert!(Harness::with::<Pid>("", opts).is_err(), "triggered must fail");
        assert!(Harness::try_new::<Pid>("(u_min: -inf, u_max: inf, anti_windup: Off)", 1000).is_ok());
    }
}
