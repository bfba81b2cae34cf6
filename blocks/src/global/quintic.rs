//! Fifth-order polynomials and piecewise-quintic tracks (thesis 3.2.3: "The foot trajectories
//! as well as the vertical CoG trajectory are planned using fifth order polynomials that
//! connect several target points ... Using fifth order polynomials satisfies C²-continuity").
//!
//! A quintic is fixed by position, velocity and acceleration at both ends; a [`Track`] chains
//! quintics so that each one starts with the end state of the previous one, hence C² by
//! construction. [`hermite5`] is the same interpolant used to evaluate sampled motions between
//! grid points.

/// `p(τ) = Σ c_i τ^i` for `τ = t − t0 ∈ [0, T]`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Quintic {
    pub t0: f64,
    pub duration: f64,
    pub c: [f64; 6],
}

/// Coefficients of the quintic from `(p0, v0, a0)` at `τ = 0` to `(p1, v1, a1)` at `τ = T`.
/// `T <= 0` gives the constant `p1` (callers never ask for a jump).
pub fn quintic_coefficients(t: f64, p0: f64, v0: f64, a0: f64, p1: f64, v1: f64, a1: f64) -> [f64; 6] {
    if t.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return [p1, 0.0, 0.0, 0.0, 0.0, 0.0];
    }
    let h = p1 - p0;
    let t2 = t * t;
    let t3 = t2 * t;
    let c3 = (20.0 * h - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t2) / (2.0 * t3);
    let c4 = (-30.0 * h + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t2) / (2.0 * t3 * t);
    let c5 = (12.0 * h - 6.0 * (v1 + v0) * t + (a1 - a0) * t2) / (2.0 * t3 * t2);
    [p0, v0, 0.5 * a0, c3, c4, c5]
}

/// Evaluates `(p, v, a)` of coefficients `c` at `τ`.
#[inline]
pub fn eval_coefficients(c: &[f64; 6], tau: f64) -> (f64, f64, f64) {
    let p = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))));
    let v = c[1] + tau * (2.0 * c[2] + tau * (3.0 * c[3] + tau * (4.0 * c[4] + tau * 5.0 * c[5])));
    let a = 2.0 * c[2] + tau * (6.0 * c[3] + tau * (12.0 * c[4] + tau * 20.0 * c[5]));
    (p, v, a)
}

/// Quintic Hermite interpolation between `(p0, v0, a0)` at 0 and `(p1, v1, a1)` at `h`,
/// evaluated at `τ ∈ [0, h]`: C² across grid points, exact for polynomials up to degree 5.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn hermite5(p0: f64, v0: f64, a0: f64, p1: f64, v1: f64, a1: f64, h: f64, tau: f64) -> (f64, f64, f64) {
    eval_coefficients(&quintic_coefficients(h, p0, v0, a0, p1, v1, a1), tau)
}

impl Quintic {
    /// From `(p0, v0, a0)` at `t0` to `(p1, v1, a1)` at `t0 + duration`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(t0: f64, duration: f64, p0: f64, v0: f64, a0: f64, p1: f64, v1: f64, a1: f64) -> Self {
        Quintic { t0, duration: duration.max(0.0), c: quintic_coefficients(duration, p0, v0, a0, p1, v1, a1) }
    }

    /// `(p, v, a)` at absolute time `t`, with `t` clamped to the polynomial's interval.
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        let tau = (t - self.t0).clamp(0.0, self.duration);
        eval_coefficients(&self.c, tau)
    }

    pub fn end(&self) -> f64 {
        self.t0 + self.duration
    }
}

/// Most segments one [`Track`] holds (a two-step horizon needs about 8 per coordinate; the
/// whole plan of 10 steps about 30).
pub const TRACK_SEGMENTS: usize = 48;

/// A C² piecewise-quintic trajectory of one scalar coordinate, fixed capacity (no allocation).
///
/// Starts at a given state; [`move_to`](Self::move_to) appends a quintic from the current end
/// state to a target state; before the first segment the start state is held (extrapolated
/// with its velocity and acceleration is never needed: the first segment starts at the start
/// time), after the last the end position is held.
#[derive(Clone, Copy, Debug)]
pub struct Track {
    segs: [Quintic; TRACK_SEGMENTS],
    n: usize,
    t_end: f64,
    end: (f64, f64, f64),
    overflow: bool,
}

impl Default for Track {
    fn default() -> Self {
        Track::start(0.0, 0.0, 0.0, 0.0)
    }
}

impl Track {
    /// A track whose state at `t0` is `(p, v, a)`.
    pub fn start(t0: f64, p: f64, v: f64, a: f64) -> Self {
        Track { segs: [Quintic::default(); TRACK_SEGMENTS], n: 0, t_end: t0, end: (p, v, a), overflow: false }
    }

    /// Time the last segment ends.
    pub fn end_time(&self) -> f64 {
        self.t_end
    }

    /// State at the end of the last segment.
    pub fn end_state(&self) -> (f64, f64, f64) {
        self.end
    }

    /// True if a segment was dropped for lack of capacity.
    pub fn overflowed(&self) -> bool {
        self.overflow
    }

    /// Appends a quintic from the current end state to `(p, v, a)` at `t1`. A `t1` not after
    /// the current end is ignored unless it is equal and the target equals the end state.
    pub fn move_to(&mut self, t1: f64, p: f64, v: f64, a: f64) {
        let dt = t1 - self.t_end;
        if dt.partial_cmp(&1e-12) != Some(std::cmp::Ordering::Greater) {
            return;
        }
        if self.n >= TRACK_SEGMENTS {
            self.overflow = true;
            return;
        }
        let (p0, v0, a0) = self.end;
        self.segs[self.n] = Quintic::new(self.t_end, dt, p0, v0, a0, p, v, a);
        self.n += 1;
        self.t_end = t1;
        self.end = (p, v, a);
    }

    /// Brings the coordinate to rest at `p` by `t1` (zero end velocity and acceleration).
    pub fn rest_at(&mut self, t1: f64, p: f64) {
        self.move_to(t1, p, 0.0, 0.0);
    }

    /// Holds the current end position until `t1`; the end state must be at rest (it is, after
    /// [`rest_at`](Self::rest_at)); otherwise the coordinate is brought to rest where it is
    /// heading (`p + v·T/2 + a·T²/12`, the natural stopping point of a quintic).
    pub fn hold_until(&mut self, t1: f64) {
        let (p, v, a) = self.end;
        let dt = t1 - self.t_end;
        self.move_to(t1, p + v * dt / 2.0 + a * dt * dt / 12.0, 0.0, 0.0);
    }

    /// `(p, v, a)` at `t`.
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        if t > self.t_end {
            // Past the end: hold the position (every planned track ends at rest).
            return (self.end.0, 0.0, 0.0);
        }
        if self.n == 0 || t == self.t_end {
            return self.end;
        }
        if t <= self.segs[0].t0 {
            return self.segs[0].eval(self.segs[0].t0);
        }
        // Segments are few (< 50): binary search over their start times.
        let segs = &self.segs[..self.n];
        let i = segs.partition_point(|s| s.t0 <= t).saturating_sub(1);
        segs[i].eval(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quintic_meets_its_boundary_values() {
        let q = Quintic::new(1.0, 0.6, 0.1, -0.2, 0.3, 0.5, 0.4, -1.0);
        let (p, v, a) = q.eval(1.0);
        assert!((p - 0.1).abs() < 1e-12 && (v + 0.2).abs() < 1e-12 && (a - 0.3).abs() < 1e-12);
        let (p, v, a) = q.eval(1.6);
        assert!((p - 0.5).abs() < 1e-12 && (v - 0.4).abs() < 1e-12 && (a + 1.0).abs() < 1e-10);
    }

    #[test]
    fn hermite_is_exact_for_quintics() {
        let c = [0.3, -1.0, 2.0, 0.5, -3.0, 1.5];
        let h = 0.005;
        let (t0, t1) = (0.2, 0.2 + h);
        let (p0, v0, a0) = eval_coefficients(&c, t0);
        let (p1, v1, a1) = eval_coefficients(&c, t1);
        for k in 0..=10 {
            let tau = h * f64::from(k) / 10.0;
            let (p, v, a) = hermite5(p0, v0, a0, p1, v1, a1, h, tau);
            let (pe, ve, ae) = eval_coefficients(&c, t0 + tau);
            assert!((p - pe).abs() < 1e-12 && (v - ve).abs() < 1e-9 && (a - ae).abs() < 1e-6, "{k}");
        }
    }

    #[test]
    fn track_is_c2_at_junctions() {
        let mut tr = Track::start(0.0, 0.0, 0.2, -0.5);
        tr.move_to(0.3, 0.1, 0.0, -2.0);
        tr.rest_at(0.7, 0.0);
        tr.hold_until(1.0);
        for &tj in &[0.3, 0.7] {
            let l = tr.eval(tj - 1e-9);
            let r = tr.eval(tj + 1e-9);
            assert!((l.0 - r.0).abs() < 1e-8 && (l.1 - r.1).abs() < 1e-6 && (l.2 - r.2).abs() < 1e-4, "{tj}: {l:?} {r:?}");
        }
        assert_eq!(tr.eval(2.0), (0.0, 0.0, 0.0));
        assert_eq!(tr.eval(0.0), (0.0, 0.2, -0.5));
    }
}
