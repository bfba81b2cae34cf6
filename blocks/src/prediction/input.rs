//! The prediction input: the planned motion of one plane on the integration grid (thesis
//! section 6.4.1: "the ideal trajectories r_b(t), r_f1(t), r_f2(t) are evaluated at the time
//! steps for the prediction horizon in advance and are stored into an array").
//!
//! [`PredictionInput::fill_from`] samples a [`PlannedMotion`] in the frame of its current step
//! (`PlannedMotion::local_sample_at`: the thesis's planning frame `T`, origin at the stance
//! foot, no horizontal translation, section 3.2.4) onto a grid of step `dt_s` and projects it
//! onto a [`Plane`]. The buffer is reused: after the first fill with the longest horizon no
//! further allocation happens. Between grid points [`PredictionInput::at`] interpolates
//! positions, velocities and accelerations with the quintic Hermite polynomial (as
//! `PlannedMotion::sample_at` does) and the scalars linearly; on a grid point it returns the
//! stored sample (the Euler integrators only ever ask for those).
//!
//! Plane and sign conventions (thesis (4.6), (4.9)): the model angle `φ` is a rotation that
//! moves a point above the origin towards `+h`, where `h` is the horizontal coordinate of the
//! plane (`x` sagittal, `y` lateral); the generalised torque conjugate to `φ` is the moment
//! about `+y` (sagittal) resp. `−x` (lateral). The stabilisation's inclinations
//! `[φx, φy] = [asin R_20, asin R_21]` (`local::stabilization`) have the opposite sense, so
//! `φ = −φx` (sagittal) and `φ = −φy` (lateral), see [`Plane::model_angle`]; the ideal moment is
//! `T_id = T_y` (sagittal) resp. `−T_x` (lateral), [`Plane::model_torque`].

use crate::global::motion::Lookup;
use crate::global::quintic::hermite5;
use crate::signals::{Kin3, MotionSample, PlannedMotion};
use serde::{Deserialize, Serialize};

/// The sole's extent along the plane's horizontal axis `h`, relative to the foot's reference
/// point: from `back_m` (heel, resp. outer/inner edge) to `front_m`. The centre of pressure of a
/// foot on the ground lies in `[h_f + back_m, h_f + front_m]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoleSpan {
    pub back_m: f64,
    pub front_m: f64,
}

impl SoleSpan {
    /// A sole of length `length_m` whose centre lies `centre_m` ahead of the reference point.
    pub fn new(length_m: f64, centre_m: f64) -> Self {
        SoleSpan { back_m: centre_m - 0.5 * length_m, front_m: centre_m + 0.5 * length_m }
    }

    /// Offset of the sole's centre from the reference point, m.
    pub fn centre_m(&self) -> f64 {
        0.5 * (self.back_m + self.front_m)
    }

    /// Half the sole's length, m.
    pub fn half_m(&self) -> f64 {
        0.5 * (self.front_m - self.back_m)
    }

    /// The range `[lo, up]` of the centre of pressure over the feet at `x` that are in
    /// `contact`; `[cbar, cbar]` when none is (the moment range is then empty).
    #[inline(always)]
    pub fn cop_range(&self, x: [f64; 2], contact: [bool; 2], cbar: f64) -> (f64, f64) {
        let (mut lo, mut up) = (f64::INFINITY, f64::NEG_INFINITY);
        for (xi, c) in x.iter().zip(contact) {
            if c {
                lo = lo.min(xi + self.back_m);
                up = up.max(xi + self.front_m);
            }
        }
        if lo.is_finite() { (lo, up) } else { (cbar, cbar) }
    }
}

/// Which plane a planar model describes ("can be formulated similarly for the y–z plane",
/// thesis 4.3.1): the y–z model is the x–z model with `x` replaced by `y`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Plane {
    /// x–z plane, inclination `φx` about `y`.
    #[default]
    Sagittal,
    /// y–z plane, inclination `φy` about `x`.
    Lateral,
}

impl Plane {
    /// Index of the horizontal coordinate of the plane in a 3-vector (0 = x, 1 = y).
    pub fn horizontal_index(self) -> usize {
        match self {
            Plane::Sagittal => 0,
            Plane::Lateral => 1,
        }
    }

    /// Model angle `φ` from the stabilisation's inclinations `[φx, φy]` (module doc).
    pub fn model_angle(self, inclination_rad: [f64; 2]) -> f64 {
        -inclination_rad[self.horizontal_index()]
    }

    /// Generalised torque conjugate to `φ` from a moment `[T_x, T_y]` (module doc).
    pub fn model_torque(self, torque_nm: [f64; 2]) -> f64 {
        match self {
            Plane::Sagittal => torque_nm[1],
            Plane::Lateral => -torque_nm[0],
        }
    }
}

/// Horizontal (`x`, the plane's `h`) and vertical (`z`) position, velocity and acceleration of
/// a point in the frame `T`, m, m/s, m/s².
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlanarKin {
    pub x: f64,
    pub z: f64,
    pub xd: f64,
    pub zd: f64,
    pub xdd: f64,
    pub zdd: f64,
}

impl PlanarKin {
    /// The plane's components of a [`Kin3`].
    pub fn from_kin3(k: &Kin3, plane: Plane) -> Self {
        let h = plane.horizontal_index();
        PlanarKin { x: k.p[h], z: k.p[2], xd: k.v[h], zd: k.v[2], xdd: k.a[h], zdd: k.a[2] }
    }

    fn interpolate(a: &Self, b: &Self, h: f64, tau: f64) -> Self {
        let (x, xd, xdd) = hermite5(a.x, a.xd, a.xdd, b.x, b.xd, b.xdd, h, tau);
        let (z, zd, zdd) = hermite5(a.z, a.zd, a.zdd, b.z, b.zd, b.zdd, h, tau);
        PlanarKin { x, z, xd, zd, xdd, zdd }
    }
}

/// The planned motion at one instant, projected onto a plane: everything the models of
/// section 4.3 read.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlanarSample {
    /// Body mass `r_b` (CoG without the feet, 4.3.1 footnote 1).
    pub body: PlanarKin,
    /// Foot centres `[r_f1, r_f2]` at sole level.
    pub feet: [PlanarKin; 2],
    /// Whole-robot CoG (LIPM baselines).
    pub cog: PlanarKin,
    /// Load factors `[ρ_f1, ρ_f2]` (4.18).
    pub rho: [f64; 2],
    /// Ideal contact moment `T_id` about the ρ-weighted foot point, N·m (4.5), (4.16).
    pub t_id_nm: f64,
    /// Feasible contact moments `[T_min, T_max]` about the same point, N·m (4.16), (4.20).
    pub t_min_nm: f64,
    pub t_max_nm: f64,
    /// Desired inclination `φ_d`, rad (model convention).
    pub phi_d_rad: f64,
    /// ρ-weighted foot point `Σ ρ_i h_fi`, m: the reference point of `T_id` (LIPM (4.5)).
    pub cbar_m: f64,
    /// Feet planned on the ground `[right, left]`.
    pub contact: [bool; 2],
}

impl PlanarSample {
    /// Interpolates between two samples `h` apart at `tau ∈ [0, h]`; flags from `a`.
    pub fn interpolate(a: &Self, b: &Self, h: f64, tau: f64) -> Self {
        let s = if h > 0.0 { (tau / h).clamp(0.0, 1.0) } else { 0.0 };
        let l = |x: f64, y: f64| x + (y - x) * s;
        PlanarSample {
            body: PlanarKin::interpolate(&a.body, &b.body, h, tau),
            feet: [PlanarKin::interpolate(&a.feet[0], &b.feet[0], h, tau), PlanarKin::interpolate(&a.feet[1], &b.feet[1], h, tau)],
            cog: PlanarKin::interpolate(&a.cog, &b.cog, h, tau),
            rho: [l(a.rho[0], b.rho[0]), l(a.rho[1], b.rho[1])],
            t_id_nm: l(a.t_id_nm, b.t_id_nm),
            t_min_nm: l(a.t_min_nm, b.t_min_nm),
            t_max_nm: l(a.t_max_nm, b.t_max_nm),
            phi_d_rad: l(a.phi_d_rad, b.phi_d_rad),
            cbar_m: l(a.cbar_m, b.cbar_m),
            contact: a.contact,
        }
    }
}

/// The planned motion of one plane on a fixed grid, `samples[i]` at `t0_s + i·dt_s`.
#[derive(Clone, Debug, Default)]
pub struct PredictionInput {
    pub t0_s: f64,
    pub dt_s: f64,
    pub samples: Vec<PlanarSample>,
    /// Some grid point lay beyond the end of a motion that does not end at rest
    /// (`Lookup::AfterMoving`: its last position was held) or the motion was empty.
    pub beyond_motion: bool,
}

impl PredictionInput {
    /// An empty input with room for `capacity` samples.
    pub fn with_capacity(capacity: usize) -> Self {
        PredictionInput { samples: Vec::with_capacity(capacity), ..Default::default() }
    }

    /// Number of grid points covering `horizon_s` at `dt_s` (both ends included).
    pub fn grid_len(horizon_s: f64, dt_s: f64) -> usize {
        ((horizon_s / dt_s) - 1e-9).ceil().max(0.0) as usize + 1
    }

    /// Samples `motion` in its step frame on `[t0_s, t0_s + horizon_s]` at `dt_s` and projects
    /// it onto `plane`. `sole` is the sole's extent in the plane relative to the foot's
    /// reference point (length sagittal, width lateral); it bounds the feasible moments `[T_min, T_max]`: the centre of pressure
    /// stays within `[min h_fi + c − l/2, max h_fi + c + l/2]` over the feet planned on the
    /// ground, so `T = −(h_cop − c̄) F_z` with the planned vertical force `F_z`.
    ///
    /// Samples with [`PlannedMotion::local_samples`] (one pass, the motion's segment
    /// coefficients shared by the grid points on a segment: done for speed, since the sampling cost more
    /// than a prediction); bitwise equal to [`fill_from_reference`](Self::fill_from_reference)
    /// (`blocks/tests/prediction_sampling.rs`).
    pub fn fill_from(&mut self, motion: &PlannedMotion, plane: Plane, t0_s: f64, horizon_s: f64, dt_s: f64, sole: SoleSpan) {
        let n = Self::grid_len(horizon_s, dt_s);
        self.t0_s = t0_s;
        self.dt_s = dt_s;
        self.samples.clear();
        self.beyond_motion = false;
        motion.local_samples(t0_s, dt_s, n, |_, s, lookup| self.push_sample(s, lookup, plane, sole));
    }

    /// [`fill_from`](Self::fill_from) with one `PlannedMotion::local_sample_at` per grid point
    /// (the reference the tests compare the one-pass sampling with).
    pub fn fill_from_reference(&mut self, motion: &PlannedMotion, plane: Plane, t0_s: f64, horizon_s: f64, dt_s: f64, sole: SoleSpan) {
        let n = Self::grid_len(horizon_s, dt_s);
        self.t0_s = t0_s;
        self.dt_s = dt_s;
        self.samples.clear();
        self.beyond_motion = false;
        for i in 0..n {
            let (s, lookup) = motion.local_sample_at(t0_s + i as f64 * dt_s);
            self.push_sample(&s, lookup, plane, sole);
        }
    }

    /// Projects one sample in `T` onto `plane` and appends it.
    #[inline]
    fn push_sample(&mut self, s: &MotionSample, lookup: Lookup, plane: Plane, sole: SoleSpan) {
        self.beyond_motion |= matches!(lookup, Lookup::AfterMoving | Lookup::Empty);
        self.samples.push(PlanarSample::project(s, plane, sole));
    }

    /// Fills the grid from a function of time (hand-made motions in tests and studies).
    pub fn fill_with(&mut self, t0_s: f64, dt_s: f64, n: usize, mut f: impl FnMut(f64) -> PlanarSample) {
        self.t0_s = t0_s;
        self.dt_s = dt_s;
        self.beyond_motion = false;
        self.samples.clear();
        for i in 0..n {
            self.samples.push(f(t0_s + i as f64 * dt_s));
        }
    }

    /// The sampling grid (`None` when empty), for the index-based Euler path of
    /// [`predict`](super::integrate::predict).
    #[inline]
    pub fn grid(&self) -> Option<super::integrate::InputGrid> {
        (!self.samples.is_empty()).then_some(super::integrate::InputGrid { t0_s: self.t0_s, dt_s: self.dt_s, len: self.samples.len() })
    }

    /// Absolute time of the last grid point, s.
    pub fn end_s(&self) -> f64 {
        self.t0_s + self.dt_s * self.samples.len().saturating_sub(1) as f64
    }

    /// The input at time `t_s`: the grid sample on a grid point, interpolated between them,
    /// the first/last sample outside the grid (default if empty).
    #[inline]
    pub fn at(&self, t_s: f64) -> PlanarSample {
        self.with(t_s, |s| *s)
    }

    /// Calls `f` with the input at `t_s` (as [`at`](Self::at)) without copying a grid sample.
    /// No libm calls on this path (`floor`/`round` are not inlined on baseline x86-64).
    #[inline]
    pub fn with<R>(&self, t_s: f64, f: impl FnOnce(&PlanarSample) -> R) -> R {
        let n = self.samples.len();
        if n == 0 {
            return f(&PlanarSample::default());
        }
        let x = if self.dt_s > 0.0 { (t_s - self.t0_s) / self.dt_s } else { 0.0 };
        if x.is_nan() || x <= 0.0 {
            return f(&self.samples[0]);
        }
        let i = x as usize;
        if i >= n - 1 {
            return f(&self.samples[n - 1]);
        }
        let frac = x - i as f64;
        if frac < 1e-9 {
            f(&self.samples[i])
        } else if frac > 1.0 - 1e-9 {
            f(&self.samples[i + 1])
        } else {
            f(&PlanarSample::interpolate(&self.samples[i], &self.samples[i + 1], self.dt_s, frac * self.dt_s))
        }
    }
}

impl PlanarSample {
    /// One sample of the planned motion in `T` projected onto `plane`: the planar kinematics,
    /// the load-weighted foot position `c̄` and the bounds of the contact moment over the
    /// closed feet's soles (`sole`, relative to each foot's reference point).
    #[inline]
    pub fn project(s: &MotionSample, plane: Plane, sole: SoleSpan) -> PlanarSample {
        let hi = plane.horizontal_index();
        let feet = [PlanarKin::from_kin3(&s.feet[0], plane), PlanarKin::from_kin3(&s.feet[1], plane)];
        let cbar = s.rho[0] * feet[0].x + s.rho[1] * feet[1].x;
        let (lo, up) = sole.cop_range([feet[0].x, feet[1].x], s.contact, cbar);
        let fz = s.force_n[2].max(0.0);
        PlanarSample {
            body: PlanarKin::from_kin3(&s.body, plane),
            feet,
            cog: PlanarKin::from_kin3(&s.cog, plane),
            rho: s.rho,
            t_id_nm: plane.model_torque([s.t_id_nm[0], s.t_id_nm[1]]),
            t_min_nm: -(up - cbar) * fz,
            t_max_nm: -(lo - cbar) * fz,
            phi_d_rad: -s.inclination_d_rad[hi],
            cbar_m: cbar,
            contact: s.contact,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::prediction::ModelParams;
    use crate::signals::Kin3;
    use nalgebra::Vector3;

    #[test]
    fn the_default_soles_are_the_robots() {
        // graphs/robots/lola.urdf: heel 0.08 m behind the ankle axis, toe tip 0.16 m in front,
        // 0.11 m wide and centred laterally.
        let s = ModelParams::for_plane(Plane::Sagittal).sole();
        assert!((s.back_m + 0.08).abs() < 1e-12 && (s.front_m - 0.16).abs() < 1e-12, "{s:?}");
        let l = ModelParams::for_plane(Plane::Lateral).sole();
        assert!((l.back_m + 0.055).abs() < 1e-12 && (l.front_m - 0.055).abs() < 1e-12, "{l:?}");
    }

    #[test]
    fn single_support_moments_follow_the_sole_not_its_centre() {
        // One foot on the ground at h = 0.3 m carrying 600 N: the centre of pressure can go from
        // 0.22 to 0.46 m, so T = −(h_cop − 0.3) F_z lies in [−0.16·600, 0.08·600] N·m.
        let mut s = MotionSample::default();
        s.feet[0] = Kin3 { p: Vector3::new(0.3, -0.1, 0.0), ..Default::default() };
        s.feet[1] = Kin3 { p: Vector3::new(0.0, 0.1, 0.05), ..Default::default() };
        s.contact = [true, false];
        s.rho = [1.0, 0.0];
        s.force_n = Vector3::new(0.0, 0.0, 600.0);
        let p = PlanarSample::project(&s, Plane::Sagittal, SoleSpan::new(0.24, 0.04));
        assert!((p.cbar_m - 0.3).abs() < 1e-12);
        assert!((p.t_min_nm + 96.0).abs() < 1e-9, "{}", p.t_min_nm);
        assert!((p.t_max_nm - 48.0).abs() < 1e-9, "{}", p.t_max_nm);
        // The chapter-4 foot centred on the ankle: ±0.12·600.
        let c = PlanarSample::project(&s, Plane::Sagittal, SoleSpan::new(0.24, 0.0));
        assert!((c.t_min_nm + 72.0).abs() < 1e-9 && (c.t_max_nm - 72.0).abs() < 1e-9);
    }
}
