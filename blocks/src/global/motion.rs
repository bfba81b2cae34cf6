//! Evaluating a [`PlannedMotion`] between its grid points, and the three-mass ZMP.
//!
//! Positions, velocities and accelerations are interpolated with the quintic Hermite
//! polynomial through both neighbouring samples ([`hermite5`]): the result is C² in time and
//! exact wherever the planned trajectory is itself a quintic between the grid points (all foot
//! and vertical trajectories when their breakpoints lie on the grid). ZMP, load factors,
//! moments and force are interpolated linearly; contact flags come from the phase table.
//!
//! Frames: a [`PlannedMotion`] and [`PlannedMotion::sample_at`] are in the planning frame `P`
//! (positions, velocities, accelerations, ZMP, `F_0`, `T_id`; headings `feet_yaw`, `body_yaw`
//! relative to `P`'s `x`); `inclination_d_rad` is body-frame. [`PlannedMotion::local_sample_at`],
//! [`PlannedMotion::local_samples`] and [`to_local`] express a sample in the step frame `T`
//! (origin and heading `PlannedMotion::origin`); the body-frame inclination stays as it is.
//! [`three_mass_zmp`]: any horizontal frame (the ZMP is in the frame of its inputs).

use super::quintic::{eval_coefficients, hermite5, quintic_coefficients};
use crate::signals::{Kin1, Kin3, MotionSample, PhaseInterval, PlannedMotion, Pose2};
use nalgebra::{Vector2, Vector3};

fn lerp(a: f64, b: f64, s: f64) -> f64 {
    a + (b - a) * s
}

fn kin1(a: &Kin1, b: &Kin1, h: f64, tau: f64) -> Kin1 {
    let (p, v, acc) = hermite5(a.p, a.v, a.a, b.p, b.v, b.a, h, tau);
    Kin1 { p, v, a: acc }
}

fn kin3(a: &Kin3, b: &Kin3, h: f64, tau: f64) -> Kin3 {
    let mut k = Kin3::default();
    for i in 0..3 {
        let (p, v, acc) = hermite5(a.p[i], a.v[i], a.a[i], b.p[i], b.v[i], b.a[i], h, tau);
        k.p[i] = p;
        k.v[i] = v;
        k.a[i] = acc;
    }
    k
}

fn at_rest(mut s: MotionSample) -> MotionSample {
    for k in [&mut s.cog, &mut s.body].into_iter().chain(s.feet.iter_mut()) {
        k.v = Vector3::zeros();
        k.a = Vector3::zeros();
    }
    for k in s.feet_yaw.iter_mut().chain(s.feet_roll.iter_mut()).chain(s.feet_pitch.iter_mut()).chain([&mut s.body_yaw]) {
        k.v = 0.0;
        k.a = 0.0;
    }
    s
}

/// Interpolates between two samples `h` apart at `tau ∈ [0, h]`; contact flags from `a`.
pub fn interpolate(a: &MotionSample, b: &MotionSample, h: f64, tau: f64) -> MotionSample {
    let s = if h > 0.0 { (tau / h).clamp(0.0, 1.0) } else { 0.0 };
    let l2 = |x: &Vector2<f64>, y: &Vector2<f64>| Vector2::new(lerp(x[0], y[0], s), lerp(x[1], y[1], s));
    MotionSample {
        cog: kin3(&a.cog, &b.cog, h, tau),
        body: kin3(&a.body, &b.body, h, tau),
        feet: [kin3(&a.feet[0], &b.feet[0], h, tau), kin3(&a.feet[1], &b.feet[1], h, tau)],
        feet_yaw: [kin1(&a.feet_yaw[0], &b.feet_yaw[0], h, tau), kin1(&a.feet_yaw[1], &b.feet_yaw[1], h, tau)],
        feet_roll: [lerp1(&a.feet_roll[0], &b.feet_roll[0], s), lerp1(&a.feet_roll[1], &b.feet_roll[1], s)],
        feet_pitch: [lerp1(&a.feet_pitch[0], &b.feet_pitch[0], s), lerp1(&a.feet_pitch[1], &b.feet_pitch[1], s)],
        body_yaw: kin1(&a.body_yaw, &b.body_yaw, h, tau),
        zmp_m: l2(&a.zmp_m, &b.zmp_m),
        rho: [lerp(a.rho[0], b.rho[0], s), lerp(a.rho[1], b.rho[1], s)],
        force_n: a.force_n + (b.force_n - a.force_n) * s,
        t_id_nm: l2(&a.t_id_nm, &b.t_id_nm),
        inclination_d_rad: l2(&a.inclination_d_rad, &b.inclination_d_rad),
        contact: a.contact,
    }
}

/// Number of coordinates [`interpolate`] evaluates with [`hermite5`]: `cog`, `body` and both
/// feet (three each) and the three headings.
const HERMITE_COORDS: usize = 15;

/// The quintic coefficients ([`quintic_coefficients`], as [`hermite5`] computes them) of every
/// Hermite-interpolated coordinate of the segment from `a` to `b`, `h` apart, in the order of
/// [`eval_segment`].
fn segment_coefficients(a: &MotionSample, b: &MotionSample, h: f64, out: &mut [[f64; 6]; HERMITE_COORDS]) {
    let mut k = 0;
    for (x, y) in [(&a.cog, &b.cog), (&a.body, &b.body), (&a.feet[0], &b.feet[0]), (&a.feet[1], &b.feet[1])] {
        for i in 0..3 {
            out[k] = quintic_coefficients(h, x.p[i], x.v[i], x.a[i], y.p[i], y.v[i], y.a[i]);
            k += 1;
        }
    }
    for (x, y) in [(&a.feet_yaw[0], &b.feet_yaw[0]), (&a.feet_yaw[1], &b.feet_yaw[1]), (&a.body_yaw, &b.body_yaw)] {
        out[k] = quintic_coefficients(h, x.p, x.v, x.a, y.p, y.v, y.a);
        k += 1;
    }
}

/// [`interpolate`]`(a, b, h, tau)` into `out` from the segment's coefficients `c`
/// ([`segment_coefficients`]): the same operations ([`eval_coefficients`] of the same
/// coefficients, the same linear interpolations), so bitwise the same sample.
#[inline]
fn eval_segment(c: &[[f64; 6]; HERMITE_COORDS], a: &MotionSample, b: &MotionSample, h: f64, tau: f64, out: &mut MotionSample) {
    let mut k = 0;
    let [f1, f2] = &mut out.feet;
    for kin in [&mut out.cog, &mut out.body, f1, f2] {
        for i in 0..3 {
            (kin.p[i], kin.v[i], kin.a[i]) = eval_coefficients(&c[k], tau);
            k += 1;
        }
    }
    let [y1, y2] = &mut out.feet_yaw;
    for kin in [y1, y2, &mut out.body_yaw] {
        (kin.p, kin.v, kin.a) = eval_coefficients(&c[k], tau);
        k += 1;
    }
    let s = if h > 0.0 { (tau / h).clamp(0.0, 1.0) } else { 0.0 };
    let l2 = |x: &Vector2<f64>, y: &Vector2<f64>| Vector2::new(lerp(x[0], y[0], s), lerp(x[1], y[1], s));
    out.zmp_m = l2(&a.zmp_m, &b.zmp_m);
    out.rho = [lerp(a.rho[0], b.rho[0], s), lerp(a.rho[1], b.rho[1], s)];
    out.force_n = a.force_n + (b.force_n - a.force_n) * s;
    out.t_id_nm = l2(&a.t_id_nm, &b.t_id_nm);
    out.inclination_d_rad = l2(&a.inclination_d_rad, &b.inclination_d_rad);
    out.feet_roll = [lerp1(&a.feet_roll[0], &b.feet_roll[0], s), lerp1(&a.feet_roll[1], &b.feet_roll[1], s)];
    out.feet_pitch = [lerp1(&a.feet_pitch[0], &b.feet_pitch[0], s), lerp1(&a.feet_pitch[1], &b.feet_pitch[1], s)];
    out.contact = a.contact;
}

/// Linear interpolation of a value with its derivatives (the foot tilt: it changes slowly, a
/// quintic over a whole swing, so its 5 ms grid needs no Hermite interpolation).
fn lerp1(a: &Kin1, b: &Kin1, s: f64) -> Kin1 {
    Kin1 { p: lerp(a.p, b.p, s), v: lerp(a.v, b.v, s), a: lerp(a.a, b.a, s) }
}

/// Outcome of evaluating a motion at a time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Lookup {
    /// Inside the horizon.
    Inside,
    /// Before `t0_s` (the first sample is returned).
    Before,
    /// After the end of a motion that ends at rest (the last sample, velocities zeroed).
    AfterAtRest,
    /// After the end of a motion that does not end at rest: the last position is held with
    /// zero velocity — a fault the caller should report.
    AfterMoving,
    /// The motion has no samples.
    Empty,
}

impl PlannedMotion {
    /// The motion at absolute time `t_s` (see [`Lookup`] for the cases outside the horizon).
    pub fn sample_at(&self, t_s: f64) -> (MotionSample, Lookup) {
        let n = self.samples.len();
        let Some(last) = self.samples.last() else {
            return (MotionSample::default(), Lookup::Empty);
        };
        let h = self.dt_s;
        let x = if h > 0.0 { (t_s - self.t0_s) / h } else { 0.0 };
        if !(x.is_finite()) || x < 0.0 {
            return (self.samples[0], Lookup::Before);
        }
        let i = x.floor() as usize;
        if i + 1 >= n {
            // At the last grid point exactly (within rounding) the sample itself is exact.
            if i + 1 == n && x - (i as f64) < 1e-9 {
                return (*last, Lookup::Inside);
            }
            let held = at_rest(*last);
            return (held, if self.at_rest_after_end { Lookup::AfterAtRest } else { Lookup::AfterMoving });
        }
        let tau = (x - i as f64) * h;
        let mut s = interpolate(&self.samples[i], &self.samples[i + 1], h, tau);
        if let Some(ph) = self.phase_at(t_s) {
            s.contact = ph.contact;
        }
        (s, Lookup::Inside)
    }

    /// [`local_sample_at`](Self::local_sample_at)`(t0_s + i·dt_s)` for `i` in `0..n`, passed to
    /// `f(i, sample, lookup)`: the sampling of a motion onto a prediction grid (thesis 6.4.1).
    /// Bitwise the same samples and cases as `local_sample_at` (the same operations,
    /// `blocks/tests/prediction_sampling.rs`), cheaper: the rotation into the planning frame is
    /// computed once, the quintic coefficients of a segment of the motion's grid (three
    /// divisions per coordinate) once for all grid points on it (the prediction grid of 1–3 ms
    /// puts one to five points on a 5 ms segment), and the sample is built in place.
    pub fn local_samples(&self, t0_s: f64, dt_s: f64, n: usize, mut f: impl FnMut(usize, &MotionSample, Lookup)) {
        let h = self.dt_s;
        let (Some(last), true) = (self.samples.last(), h > 0.0) else {
            for i in 0..n {
                let (s, l) = self.local_sample_at(t0_s + i as f64 * dt_s);
                f(i, &s, l);
            }
            return;
        };
        let ns = self.samples.len();
        let (sn, cs) = self.origin.yaw_rad.sin_cos();
        let mut s = MotionSample::default();
        // The coefficients of the segment `seg` (grid points on one segment share them).
        let (mut seg, mut coef) = (usize::MAX, [[0.0; 6]; HERMITE_COORDS]);
        for i in 0..n {
            let t = t0_s + i as f64 * dt_s;
            // The cases of `sample_at`, in its order and with its arithmetic.
            let x = (t - self.t0_s) / h;
            let lookup = if !(x.is_finite()) || x < 0.0 {
                s = self.samples[0];
                Lookup::Before
            } else {
                let j = x as usize; // `floor` for a finite `x ≥ 0` (saturating)
                if j >= ns - 1 {
                    if j == ns - 1 && x - (j as f64) < 1e-9 {
                        s = *last;
                        Lookup::Inside
                    } else {
                        s = at_rest(*last);
                        if self.at_rest_after_end { Lookup::AfterAtRest } else { Lookup::AfterMoving }
                    }
                } else {
                    let tau = (x - j as f64) * h;
                    if seg != j {
                        segment_coefficients(&self.samples[j], &self.samples[j + 1], h, &mut coef);
                        seg = j;
                    }
                    eval_segment(&coef, &self.samples[j], &self.samples[j + 1], h, tau, &mut s);
                    if let Some(ph) = self.phase_at(t) {
                        s.contact = ph.contact;
                    }
                    Lookup::Inside
                }
            };
            to_local_sc(&mut s, &self.origin, sn, cs);
            f(i, &s, lookup);
        }
    }

    /// The phase interval containing `t_s` (`start ≤ t < end`; the last one is open-ended).
    pub fn phase_at(&self, t_s: f64) -> Option<&PhaseInterval> {
        let ph = self.phases();
        ph.iter().find(|p| p.start_s <= t_s && t_s < p.end_s).or_else(|| ph.last().filter(|p| t_s >= p.start_s))
    }

    /// The motion at `t_s` with positions expressed in the frame [`origin`](Self::origin)
    /// (the thesis's planning frame `T` of the current step: no horizontal translation during
    /// the step, section 3.2.4), as the prediction models of chapter 4 use it.
    pub fn local_sample_at(&self, t_s: f64) -> (MotionSample, Lookup) {
        let (mut s, l) = self.sample_at(t_s);
        to_local(&mut s, &self.origin);
        (s, l)
    }
}

/// Rewrites the positions, velocities, accelerations, ZMP, force and moments of `s` from the
/// planning frame into the frame `o` (rotation about z by `o.yaw_rad`, origin at
/// `(o.x_m, o.y_m, 0)`; headings minus `o.yaw_rad`). The body-frame `inclination_d_rad` and
/// the scalars (ρ, contact) are unchanged.
pub fn to_local(s: &mut MotionSample, o: &Pose2) {
    let (sn, cs) = o.yaw_rad.sin_cos();
    to_local_sc(s, o, sn, cs);
}

/// [`to_local`] with `(sin, cos)` of `o.yaw_rad` given (computed once per motion).
#[inline]
fn to_local_sc(s: &mut MotionSample, o: &Pose2, sn: f64, cs: f64) {
    let rot = |v: &Vector3<f64>| Vector3::new(cs * v[0] + sn * v[1], -sn * v[0] + cs * v[1], v[2]);
    let rot2 = |v: &Vector2<f64>| Vector2::new(cs * v[0] + sn * v[1], -sn * v[0] + cs * v[1]);
    let shift = Vector3::new(o.x_m, o.y_m, 0.0);
    for k in [&mut s.cog, &mut s.body].into_iter().chain(s.feet.iter_mut()) {
        k.p = rot(&(k.p - shift));
        k.v = rot(&k.v);
        k.a = rot(&k.a);
    }
    for k in s.feet_yaw.iter_mut().chain(s.feet_roll.iter_mut()).chain(s.feet_pitch.iter_mut()).chain([&mut s.body_yaw]) {
        k.p -= o.yaw_rad;
    }
    s.zmp_m = rot2(&(s.zmp_m - Vector2::new(o.x_m, o.y_m)));
    s.force_n = rot(&s.force_n);
    s.t_id_nm = rot2(&s.t_id_nm);
    // `inclination_d_rad` `[φx, φy]` is a body-frame quantity (inclinations (3.6)–(3.10) are
    // leans in the sagittal/lateral plane of the heading): a change of the horizontal frame
    // leaves it unchanged. (Rotating it as a vector swapped φx and φy at a heading of 90°.)
}

/// The ZMP of the three-mass model (body + two point-mass feet) on the plane `z = 0`:
/// `p = Σ m_j (r_j,xy (g + z̈_j) − z_j r̈_j,xy) / Σ m_j (g + z̈_j)` (thesis (2.8)–(2.10) with the
/// rotational inertia neglected, summed over the masses as in the three-mass model of 3.2.3).
/// `None` if the vertical force vanishes (flight).
pub fn three_mass_zmp(body: &Kin3, feet: &[Kin3; 2], body_mass_kg: f64, foot_mass_kg: f64, g: f64) -> Option<Vector2<f64>> {
    three_mass_zmp_on(body, feet, body_mass_kg, foot_mass_kg, g, 0.0)
}

/// [`three_mass_zmp`] on the horizontal plane `z = z_plane` instead of `z = 0` (the heights
/// enter as `z − z_plane`): the ZMP on raised or sloped ground, where the support is not at
/// `z = 0`. `z_plane = 0` is bitwise [`three_mass_zmp`].
pub fn three_mass_zmp_on(
    body: &Kin3,
    feet: &[Kin3; 2],
    body_mass_kg: f64,
    foot_mass_kg: f64,
    g: f64,
    z_plane: f64,
) -> Option<Vector2<f64>> {
    let mut num = Vector2::zeros();
    let mut den = 0.0;
    for (k, m) in [(body, body_mass_kg), (&feet[0], foot_mass_kg), (&feet[1], foot_mass_kg)] {
        let fz = m * (g + k.a[2]);
        let h = k.p[2] - z_plane;
        num[0] += k.p[0] * fz - m * h * k.a[0];
        num[1] += k.p[1] * fz - m * h * k.a[1];
        den += fz;
    }
    (den > 1e-9 && num.iter().all(|v: &f64| v.is_finite())).then(|| num / den)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signals::{PhaseInterval, WalkingPhase};

    fn motion() -> PlannedMotion {
        let mut m = PlannedMotion { t0_s: 1.0, dt_s: 0.01, ..Default::default() };
        for i in 0..3 {
            let t = 0.01 * f64::from(i);
            let mut s = MotionSample::default();
            s.body.p[0] = t * t * t;
            s.body.v[0] = 3.0 * t * t;
            s.body.a[0] = 6.0 * t;
            s.rho = [1.0 - t * 50.0, t * 50.0];
            m.samples.push(s);
        }
        m.phase_count = 2;
        m.phases[0] =
            PhaseInterval { phase: WalkingPhase::DoubleSupport, start_s: 1.0, end_s: 1.015, contact: [true, true], ..Default::default() };
        m.phases[1] =
            PhaseInterval { phase: WalkingPhase::SingleSupport, start_s: 1.015, end_s: 1.02, contact: [true, false], ..Default::default() };
        m
    }

    #[test]
    fn interpolates_cubic_exactly_and_reports_outside() {
        let m = motion();
        let (s, l) = m.sample_at(1.013);
        assert_eq!(l, Lookup::Inside);
        let t: f64 = 0.013;
        assert!((s.body.p[0] - t.powi(3)).abs() < 1e-15 && (s.body.a[0] - 6.0 * t).abs() < 1e-9);
        assert!((s.rho[1] - 0.65).abs() < 1e-12);
        assert_eq!(s.contact, [true, true]);
        assert_eq!(m.sample_at(1.017).0.contact, [true, false]);
        assert_eq!(m.sample_at(0.5).1, Lookup::Before);
        let (end, l) = m.sample_at(2.0);
        assert_eq!(l, Lookup::AfterMoving);
        assert_eq!(end.body.v[0], 0.0);
        assert_eq!(m.sample_at(1.02).1, Lookup::Inside);
        assert_eq!(PlannedMotion::default().sample_at(0.0).1, Lookup::Empty);
    }

    #[test]
    fn three_mass_zmp_of_a_static_pose_is_the_mass_centre() {
        let body = Kin3 { p: Vector3::new(0.1, 0.0, 1.0), ..Default::default() };
        let feet =
            [Kin3 { p: Vector3::new(0.0, -0.1, 0.0), ..Default::default() }, Kin3 { p: Vector3::new(0.4, 0.1, 0.0), ..Default::default() }];
        let p = three_mass_zmp(&body, &feet, 54.0, 3.0, 9.81).unwrap_or_default();
        assert!((p[0] - (54.0 * 0.1 + 3.0 * 0.4) / 60.0).abs() < 1e-12 && p[1].abs() < 1e-12);
    }

    #[test]
    fn local_frame_puts_the_origin_at_zero() {
        let mut s = MotionSample::default();
        s.feet[0].p = Vector3::new(1.0, 2.0, 0.0);
        s.feet[0].v = Vector3::new(0.0, 1.0, 0.0);
        to_local(&mut s, &Pose2 { x_m: 1.0, y_m: 2.0, yaw_rad: std::f64::consts::FRAC_PI_2 });
        assert!(s.feet[0].p.norm() < 1e-12);
        assert!((s.feet[0].v - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
    }
}
