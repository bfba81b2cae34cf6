//! Continuous trajectory replanning (thesis 6.4.4, (6.32)–(6.34)): the task-space modification
//! of the legs `Δw_legs(t) = f(t, Γ)` as fifth-order polynomials that are replanned every time
//! a new parameter set `Γ = [ΔL_x, ΔL_y, Δc_φx, Δc_φy, Δz_sw, Δz_st]` arrives.
//!
//! Each modified coordinate (per foot: `x`, `y`, `z`, roll, pitch) is a [`Replanned`]
//! trajectory: at a replan its current position, velocity and acceleration become the initial
//! values of a quintic that reaches the new target with zero velocity and acceleration at the
//! end time (C² by construction: "values from last time step for position, velocity and
//! acceleration are used as initial values"). If the replan happens while the coordinate is at
//! rest before the allowed start (the DS phase, "where the feet should not move"), a constant
//! is held until the start ("a constant polynomial is added until the end of the DS phase").
//! The horizontal coordinates end `t_lead,h` before touch-down, the others `t_lead` before
//! (chosen by the caller, `modifier`). Past the end the target is held.
//!
//! [`Replanned::stop`] brings a moving coordinate to rest within a given time (the
//! early-contact event: "the motion of the current swing leg is stopped in a few timesteps"):
//! a quintic from the current state to rest at `p + v T/2 + a T²/12` (the end point of the
//! quintic whose jerk integral is smallest for free end position is not needed; this one keeps
//! the peak deceleration near `v/T`).
//!
//! [`Replanned::shift`] subtracts a constant offset (the rebase when the ideal pattern has
//! absorbed a landed foot's modification, `modifier`).

use crate::global::quintic::Quintic;
use crate::signals::Kin1;

/// One replanned coordinate (module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Replanned {
    poly: Quintic,
    /// Constant held before `poly` starts (the DS hold).
    hold: f64,
    target: f64,
}

impl Replanned {
    /// A coordinate at rest at `p`.
    pub fn at_rest(p: f64) -> Self {
        Replanned { poly: Quintic::new(0.0, 0.0, p, 0.0, 0.0, p, 0.0, 0.0), hold: p, target: p }
    }

    /// Position, velocity and acceleration at `t`.
    pub fn eval(&self, t: f64) -> Kin1 {
        if t < self.poly.t0 {
            return Kin1 { p: self.hold, v: 0.0, a: 0.0 };
        }
        if t >= self.poly.t0 + self.poly.duration {
            return Kin1 { p: self.target, v: 0.0, a: 0.0 };
        }
        let (p, v, a) = self.poly.eval(t);
        Kin1 { p, v, a }
    }

    /// The target of the last replan.
    pub fn target(&self) -> f64 {
        self.target
    }

    /// Replans at `now` to `target`, reached at rest at `end_s`; the motion starts no earlier
    /// than `start_s` if the coordinate is at rest now. Returns false (and keeps the old plan)
    /// when less than `min_duration_s` remains or a value is not finite.
    pub fn replan(&mut self, now: f64, start_s: f64, end_s: f64, target: f64, min_duration_s: f64) -> bool {
        if !(target.is_finite() && now.is_finite() && start_s.is_finite() && end_s.is_finite()) {
            return false;
        }
        let cur = self.eval(now);
        let at_rest = cur.v == 0.0 && cur.a == 0.0;
        let t0 = if at_rest { start_s.max(now) } else { now };
        let dur = end_s - t0;
        if dur < min_duration_s.max(1e-6) {
            return false;
        }
        self.hold = cur.p;
        self.poly = Quintic::new(t0, dur, cur.p, cur.v, cur.a, target, 0.0, 0.0);
        self.target = target;
        true
    }

    /// Brings the coordinate to rest within `duration_s` from `now` (module doc).
    pub fn stop(&mut self, now: f64, duration_s: f64) {
        let cur = self.eval(now);
        if cur.v == 0.0 && cur.a == 0.0 {
            *self = Replanned::at_rest(cur.p);
            return;
        }
        let t = duration_s.max(1e-3);
        let end = cur.p + cur.v * t / 2.0 + cur.a * t * t / 12.0;
        self.hold = cur.p;
        self.poly = Quintic::new(now, t, cur.p, cur.v, cur.a, end, 0.0, 0.0);
        self.target = end;
    }

    /// Subtracts `d` from the whole trajectory (value and target).
    pub fn shift(&mut self, d: f64) {
        self.hold -= d;
        self.target -= d;
        self.poly.c[0] -= d;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_during_ds_then_reaches_the_target_at_rest() {
        let mut r = Replanned::at_rest(0.0);
        assert!(r.replan(0.0, 0.16, 0.76, 0.1, 0.02));
        assert_eq!(r.eval(0.1), Kin1 { p: 0.0, v: 0.0, a: 0.0 });
        let e = r.eval(0.76);
        assert!((e.p - 0.1).abs() < 1e-12 && e.v == 0.0 && e.a == 0.0);
        assert!(r.eval(0.46).p > 0.04 && r.eval(0.46).p < 0.06);
    }

    #[test]
    fn too_late_replans_are_refused() {
        let mut r = Replanned::at_rest(0.0);
        assert!(!r.replan(0.75, 0.16, 0.76, 0.1, 0.02));
        assert_eq!(r.target(), 0.0);
    }

    #[test]
    fn stop_ends_at_rest_within_the_time() {
        let mut r = Replanned::at_rest(0.0);
        assert!(r.replan(0.0, 0.0, 0.5, 0.2, 0.02));
        r.stop(0.25, 0.005);
        let e = r.eval(0.255);
        assert_eq!((e.v, e.a), (0.0, 0.0));
        let before = r.eval(0.25);
        assert!((e.p - before.p).abs() < 0.005 * before.v.abs() + 1e-9);
    }
}
