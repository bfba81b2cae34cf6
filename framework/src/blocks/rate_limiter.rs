//! RateLimiter: the output follows the input but slews at most `rising_per_s` up and
//! `falling_per_s` down per second.
//!
//! With `h` the block period: `y_k = y_{k−1} + clamp(u_k − y_{k−1}, −falling_per_s·h,
//! rising_per_s·h)`, starting from `y_{−1} = initial`, or from the first input if
//! `start_at_input` (the first step then passes `u` unlimited). `active` is true in steps that
//! limit. A non-finite input is not tracked: `y` holds its last value and `fault` is true for
//! that step.
//!
//! Needs a fixed rate (`rate:`, not `trigger:`).
//!
//! Ports: input `u` (f64, required); outputs `y` (f64), `active` (bool), `fault` (bool).
//! Params: `rising_per_s` — largest rise in units/s, > 0, `inf` = unlimited (default 1.0);
//! `falling_per_s` — largest fall in units/s, > 0, `inf` = unlimited (default 1.0); `initial`
//! (default 0.0); `start_at_input` (default false).

use super::finite;
use crate::prelude::*;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RateLimiterParams {
    /// Largest rate of rise in units per second (> 0, may be inf).
    pub rising_per_s: f64,
    /// Largest rate of fall in units per second (> 0, may be inf).
    pub falling_per_s: f64,
    /// Output before the first step.
    pub initial: f64,
    /// Start at the first input instead of at `initial`.
    pub start_at_input: bool,
}

impl Default for RateLimiterParams {
    fn default() -> Self {
        RateLimiterParams { rising_per_s: 1.0, falling_per_s: 1.0, initial: 0.0, start_at_input: false }
    }
}

pub struct RateLimiter {
    up: f64,
    down: f64,
    initial: f64,
    start_at_input: bool,
    y_prev: f64,
    started: bool,
    u: In<f64>,
    y: Out<f64>,
    active: Out<bool>,
    fault: Out<bool>,
}

impl BlockKind for RateLimiter {
    const KIND: &'static str = "RateLimiter";
    const SOURCE: &'static str = include_str!("rate_limiter.rs");
    type Params = RateLimiterParams;

    fn build(p: RateLimiterParams, b: &mut Build<'_>) -> Result<Self, String> {
        for (name, r) in [("rising_per_s", p.rising_per_s), ("falling_per_s", p.falling_per_s)] {
            if r.is_nan() || r <= 0.0 {
                return Err(format!("{name} must be > 0 (inf for no limit), found {r}"));
            }
        }
        finite("initial", p.initial)?;
        let h = b.require_period()?;
        Ok(RateLimiter {
            up: p.rising_per_s * h,
            down: p.falling_per_s * h,
            initial: p.initial,
            start_at_input: p.start_at_input,
            y_prev: p.initial,
            started: false,
            u: b.input("u", "input to follow"),
            y: b.output("y", "rate-limited input"),
            active: b.output("active", "true in steps where the rate limit acts"),
            fault: b.output("fault", "true in steps whose input was not finite (y held)"),
        })
    }
}

impl Block for RateLimiter {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let u = *cx.get(&self.u);
        if !u.is_finite() {
            cx.set(&self.y, self.y_prev);
            cx.set(&self.active, false);
            cx.set(&self.fault, true);
            return Ok(());
        }
        let (y, active) = if !self.started && self.start_at_input {
            (u, false)
        } else {
            let d = u - self.y_prev;
            if d > self.up {
                (self.y_prev + self.up, true)
            } else if d < -self.down {
                (self.y_prev - self.down, true)
            } else {
                (u, false)
            }
        };
        self.started = true;
        self.y_prev = y;
        cx.set(&self.y, y);
        cx.set(&self.active, active);
        cx.set(&self.fault, false);
        Ok(())
    }

    fn reset(&mut self) {
        self.y_prev = self.initial;
        self.started = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::{Harness, HarnessOptions};

    #[test]
    fn slews_up_and_down_at_the_given_rates() {
        let mut h = Harness::new::<RateLimiter>("(rising_per_s: 2.0, falling_per_s: 4.0, initial: 1.0)", 100);
        let (u, y, a) = (h.input::<f64>("u"), h.output::<f64>("y"), h.output::<bool>("active"));
        h.set(&u, 2.0);
        for k in 1..=49 {
            h.step();
            assert!((h.get(&y) - (1.0 + 0.02 * k as f64)).abs() < 1e-12, "k={k}: {}", h.get(&y));
            assert!(h.get(&a));
        }
        h.step_n(2);
        assert_eq!(h.get(&y), 2.0, "reaches the input exactly");
        assert!(!h.get(&a));
        h.set(&u, 0.0);
        h.step();
        assert!((h.get(&y) - 1.96).abs() < 1e-12);
        h.step_n(48);
        assert!((h.get(&y) - 0.04).abs() < 1e-12, "{}", h.get(&y));
        h.step_n(2);
        assert_eq!(h.get(&y), 0.0);
    }

    #[test]
    fn small_changes_pass_unlimited() {
        let mut h = Harness::new::<RateLimiter>("", 1000);
        let (u, y) = (h.input::<f64>("u"), h.output::<f64>("y"));
        h.set(&u, 0.0005);
        h.step();
        assert_eq!(h.get(&y), 0.0005);
    }

    #[test]
    fn start_at_input_skips_the_initial_slew() {
        let mut h = Harness::new::<RateLimiter>("(start_at_input: true, initial: 0.0)", 1000);
        let (u, y) = (h.input::<f64>("u"), h.output::<f64>("y"));
        h.set(&u, 5.0);
        h.step();
        assert_eq!(h.get(&y), 5.0);
        h.set(&u, 6.0);
        h.step();
        assert!((h.get(&y) - 5.001).abs() < 1e-12);
        h.reset();
        h.set(&u, -3.0);
        h.step();
        assert_eq!(h.get(&y), -3.0, "reset re-arms start_at_input");
    }

    #[test]
    fn infinite_rate_means_unlimited_in_that_direction() {
        let mut h = Harness::new::<RateLimiter>("(rising_per_s: inf, falling_per_s: 1.0)", 10);
        let (u, y) = (h.input::<f64>("u"), h.output::<f64>("y"));
        h.set(&u, 100.0);
        h.step();
        assert_eq!(h.get(&y), 100.0);
        h.set(&u, 0.0);
        h.step();
        assert!((h.get(&y) - 99.9).abs() < 1e-12);
    }

    #[test]
    fn non_finite_input_holds_and_flags() {
        let mut h = Harness::new::<RateLimiter>("(initial: 0.5)", 1000);
        let (u, y, f) = (h.input::<f64>("u"), h.output::<f64>("y"), h.output::<bool>("fault"));
        h.set(&u, f64::NAN);
        h.step();
        assert_eq!((h.get(&y), h.get(&f)), (0.5, true));
        h.set(&u, 0.5);
        h.step();
        assert_eq!((h.get(&y), h.get(&f)), (0.5, false));
    }

    #[test]
    fn rejects_bad_params() {
        let e = Harness::try_new::<RateLimiter>("(falling_per_s: 0.0)", 1000).err().expect("must fail");
        assert!(e.contains("falling_per_s") && e.contains("found 0"), "{e}");
        let e = Harness::try_new::<RateLimiter>("(rising_per_s: -1.0)", 1000).err().expect("must fail");
        assert!(e.contains("rising_per_s"), "{e}");
        let opts = HarnessOptions { base_rate_hz: 1000, period_ticks: None, dir: ".".into(), seed: 0 };
        let e = Harness::with::<RateLimiter>("", opts).err().expect("triggered must fail");
        assert!(e.contains("fixed rate"), "{e}");
    }
}
