//! Motion modifications of the prediction models (thesis section 4.4): the swing-foot
//! modification (4.36)–(4.37), Figure 4.19, and the CoG modification with jerk input
//! (4.39)–(4.41) or acceleration input (6.35).
//!
//! Everything here is plain Rust without framework types. The modifications are additive
//! offsets to the ideal planned motion, written in the robot planning frame `T` (thesis 4.4:
//! "all quantities are written in the robot fixed planning system"):
//!
//! - **Swing foot** (4.36): `T r_fi = T r_fi,id + ΔT r_fi`. The horizontal offset of each leg
//!   is piecewise: it holds its value outside the leg's own single-support (SS) swing windows
//!   and follows, inside each window `[t_ds, t_c]` (lift-off, touch-down), the rest-to-rest
//!   quintic from the value it had to the set point `ΔL_i` of that swing. For the horizon of
//!   two steps of Figure 4.19 this is exactly "three polynomials per leg" (hold, quintic, hold),
//!   so a leg moves only during its own SS phase and is C² everywhere; the set point is reached
//!   at touch-down with zero velocity and acceleration. The parameter vector is
//!   `p = [ΔL_1, ΔL_2, …]` (4.38), one `[ΔL_x, ΔL_y]` per swing of the horizon in time order
//!   (`ΔL_y` is used by the spatial model, 6.4.2; the planar models use `ΔL_x` only).
//! - **Swing height** (4.37): a feedback law on the model state (it cannot be pre-applied to
//!   a sampled motion): [`swing_height_planar`], [`swing_height_spatial`] and the low-pass /
//!   hold helper [`SwingHeightFeedback`] for use inside a model's integration loop.
//! - **CoG** (4.39): `T r_b = T r_b,id + [Δx_b, Δy_b, 0]`; the vertical CoG is never modified.
//!   `Δx_b` is the solution of the input model (4.40) with piecewise-constant jerk (C²) or of
//!   the double integrator in (6.35) with piecewise-constant acceleration (C¹), integrated
//!   exactly (a cubic resp. quadratic per input interval). The same is offered for `Δy_b`.
//!
//! [`MotionModifier::apply`] applies a parameter set to a [`PlannedMotion`] and writes the
//! modified motion into a caller-owned buffer (positions, velocities and accelerations
//! consistently; the whole-robot CoG `cog` and the ideal force `force_n = Σ m_j (r̈_j + g)` are
//! updated with the model masses). It does not allocate once the buffers have the capacity
//! (see the allocation test in `blocks/tests/prediction_modification.rs`).
//! [`MotionModifier::offsets_at`] evaluates the offsets at any time, for models that integrate
//! on a grid other than the motion's.

use crate::signals::{Kin1, Kin3, MAX_PHASES, MotionSample, PhaseInterval, PlannedMotion, WalkingPhase};
use nalgebra::Vector3;

/// Most swing windows a [`SwingSchedule`] holds (one per SS phase of the horizon).
pub const MAX_SWINGS: usize = MAX_PHASES;

/// Errors of preparing or applying a modification.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModificationError {
    #[error("CoG modification input {axis}: expected a finite grid step > 0 and finite values, found dt_s = {dt_s}")]
    InvalidCogInput { axis: &'static str, dt_s: f64 },
    #[error("swing window {index}: expected finite times with lift-off <= touch-down, found [{lift_off_s}, {touch_down_s}]")]
    InvalidSwingWindow { index: usize, lift_off_s: f64, touch_down_s: f64 },
    #[error("swing set point {index}: expected finite values, found {value:?}")]
    InvalidSetPoint { index: usize, value: [f64; 2] },
}

// ---------------------------------------------------------------------------------------------
// Swing foot (4.36), Figure 4.19
// ---------------------------------------------------------------------------------------------

/// One SS swing of the horizon: the swing foot (0 right `f1`, 1 left `f2`), lift-off `t_ds` and
/// touch-down `t_c` (absolute times, s).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SwingWindow {
    pub foot: usize,
    pub lift_off_s: f64,
    pub touch_down_s: f64,
}

/// The swing windows of a horizon in time order; swing `i` uses set point `ΔL_i`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SwingSchedule {
    count: usize,
    windows: [SwingWindow; MAX_SWINGS],
}

impl SwingSchedule {
    /// Appends a window; false if the schedule is full.
    pub fn push(&mut self, w: SwingWindow) -> bool {
        if self.count >= MAX_SWINGS {
            return false;
        }
        self.windows[self.count] = w;
        self.count += 1;
        true
    }

    /// Empties the schedule.
    pub fn clear(&mut self) {
        self.count = 0;
    }

    /// The windows.
    pub fn windows(&self) -> &[SwingWindow] {
        &self.windows[..self.count]
    }

    /// The SS phases of a phase table (in its order), one window each.
    pub fn from_phases(phases: &[PhaseInterval]) -> Self {
        let mut s = SwingSchedule::default();
        for p in phases.iter().filter(|p| p.phase == WalkingPhase::SingleSupport && p.end_s > p.start_s) {
            s.push(SwingWindow { foot: p.swing_foot.index(), lift_off_s: p.start_s, touch_down_s: p.end_s });
        }
        s
    }

    /// True if `foot` swings at `t` (`t_ds ≤ t ≤ t_c` of one of its windows): the interval in
    /// which the swing-height feedback (4.37) updates.
    pub fn is_swinging(&self, foot: usize, t: f64) -> bool {
        self.windows().iter().any(|w| w.foot == foot && w.lift_off_s <= t && t <= w.touch_down_s)
    }

    fn validate(&self) -> Result<(), ModificationError> {
        for (index, w) in self.windows().iter().enumerate() {
            if !(w.lift_off_s.is_finite() && w.touch_down_s.is_finite() && w.lift_off_s <= w.touch_down_s) {
                return Err(ModificationError::InvalidSwingWindow { index, lift_off_s: w.lift_off_s, touch_down_s: w.touch_down_s });
            }
        }
        Ok(())
    }
}

/// The rest-to-rest quintic blend `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵` on `τ ∈ [0, 1]` and its first
/// and second derivative with respect to `τ`: `s(0) = 0`, `s(1) = 1`, `s' = s'' = 0` at both
/// ends (the quintic with zero boundary velocity and acceleration, thesis 3.2.3).
#[inline]
pub fn quintic_blend(tau: f64) -> (f64, f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let t2 = t * t;
    let t3 = t2 * t;
    (t3 * (10.0 + t * (-15.0 + 6.0 * t)), 30.0 * t2 * (1.0 - t) * (1.0 - t), 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t))
}

/// Horizontal swing-foot offset `[Δx_fi, Δy_fi]` (4.36) of `foot` at `t`, each as value,
/// velocity and acceleration.
///
/// The offset starts at `initial[foot]` and, for every window of `schedule` that belongs to
/// `foot`, moves from its current value to `set_points[i]` (`i` = the window's index in the
/// schedule) along the quintic of [`quintic_blend`] between lift-off and touch-down; outside
/// the windows it holds its value. A window without a set point (`i ≥ set_points.len()`) keeps
/// the value. A zero-length window jumps at its time (never produced by the pattern
/// generator).
pub fn swing_offset(schedule: &SwingSchedule, set_points: &[[f64; 2]], initial: &[[f64; 2]; 2], foot: usize, t: f64) -> [Kin1; 2] {
    let mut cur = initial[foot.min(1)];
    for (i, w) in schedule.windows().iter().enumerate() {
        if w.foot != foot {
            continue;
        }
        let target = set_points.get(i).copied().unwrap_or(cur);
        if t < w.lift_off_s {
            break;
        }
        if t < w.touch_down_s {
            let h = w.touch_down_s - w.lift_off_s;
            let (s, ds, dds) = quintic_blend((t - w.lift_off_s) / h);
            let mut out = [Kin1::default(); 2];
            for k in 0..2 {
                let d = target[k] - cur[k];
                out[k] = Kin1 { p: cur[k] + d * s, v: d * ds / h, a: d * dds / (h * h) };
            }
            return out;
        }
        cur = target;
    }
    [Kin1 { p: cur[0], v: 0.0, a: 0.0 }, Kin1 { p: cur[1], v: 0.0, a: 0.0 }]
}

// ---------------------------------------------------------------------------------------------
// Swing height feedback (4.37)
// ---------------------------------------------------------------------------------------------

/// Swing-height modification (4.37) for the reduced planar model: the `Δz_fi` that makes the
/// contact distance (4.21) equal the ideal planned height, `Δz_r,i = z_fi,id`:
///
/// `Δz_fi = (z0 − z + x_fi sin φ + z_fi,id (1 − cos φ)) / cos φ`
///
/// with `x_fi` the (modified) horizontal foot position in `T`. `z0 = 0` gives the thesis's
/// formula literally; the thesis measures the distance against the unstressed spring length
/// `z0` in (4.21), so we keep it as an argument.
#[inline]
pub fn swing_height_planar(z: f64, phi: f64, x_f: f64, z_f_id: f64, z0: f64) -> f64 {
    let (s, c) = phi.sin_cos();
    (z0 - z + x_f * s + z_f_id * (1.0 - c)) / c
}

/// Swing-height modification for the spatial model: (4.37) with the contact distance (4.65)
/// instead of (4.21), i.e. `Δz_i = z_fi,id` with
/// `Δz_i = z − x sin φx + y sin φy + (z_id + Δz_f) cos φx cos φy − z0`:
///
/// `Δz_fi = (z0 − z + x_fi sin φx − y_fi sin φy + z_fi,id (1 − cos φx cos φy)) / (cos φx cos φy)`.
#[inline]
pub fn swing_height_spatial(z: f64, phi_x: f64, phi_y: f64, x_f: f64, y_f: f64, z_f_id: f64, z0: f64) -> f64 {
    let (sx, cx) = phi_x.sin_cos();
    let (sy, cy) = phi_y.sin_cos();
    let cc = cx * cy;
    (z0 - z + x_f * sx - y_f * sy + z_f_id * (1.0 - cc)) / cc
}

/// The hold-and-filter part of (4.37): each leg's height offset follows the raw feedback value
/// through a first-order low-pass only while the leg swings and holds its value otherwise
/// ("in combination with low-pass filtering the output of (4.37), this ensures that there are
/// no jumps in the swing foot height and each leg changes its desired height only during the
/// corresponding swing phase").
///
/// The thesis gives no filter constant; `time_constant_s` defaults to 10 ms (our choice). The
/// filter is discretised implicitly (`y += dt/(T + dt) · (u − y)`), stable for every step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SwingHeightFeedback {
    pub time_constant_s: f64,
    /// Current offsets `[Δz_f1, Δz_f2]`, m.
    pub value_m: [f64; 2],
}

impl Default for SwingHeightFeedback {
    fn default() -> Self {
        SwingHeightFeedback { time_constant_s: 0.01, value_m: [0.0; 2] }
    }
}

impl SwingHeightFeedback {
    /// Advances leg `foot` by `dt_s` towards `raw_m` if `swinging`, else holds; returns the
    /// offset. A non-finite `raw_m` is ignored (the value is held).
    pub fn update(&mut self, foot: usize, swinging: bool, raw_m: f64, dt_s: f64) -> f64 {
        let k = foot.min(1);
        if swinging && raw_m.is_finite() && dt_s > 0.0 {
            let a = dt_s / (self.time_constant_s.max(0.0) + dt_s);
            self.value_m[k] += a * (raw_m - self.value_m[k]);
        }
        self.value_m[k]
    }
}

// ---------------------------------------------------------------------------------------------
// CoG modification (4.39)–(4.41), (6.35)
// ---------------------------------------------------------------------------------------------

/// Which input drives the CoG modification.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CogInputKind {
    /// Piecewise-constant jerk `u = d/dt Δẍ_b`, triple integrator (4.40): C².
    #[default]
    Jerk,
    /// Piecewise-constant acceleration `u = d/dt Δẋ_b`, double integrator (6.35): C¹.
    Acceleration,
}

/// Right-hand side of the jerk input model (4.40): `d/dt [Δx, Δẋ, Δẍ] = [Δẋ, Δẍ, u]`.
#[inline]
pub fn cog_rhs_jerk(state: [f64; 3], u: f64) -> [f64; 3] {
    [state[1], state[2], u]
}

/// Right-hand side of the acceleration input part of (6.35): `d/dt [Δx, Δẋ] = [Δẋ, u]`.
#[inline]
pub fn cog_rhs_acceleration(state: [f64; 2], u: f64) -> [f64; 2] {
    [state[1], u]
}

/// Exact solution of the input model over `tau` with constant input `u`, from `s` (value,
/// velocity, acceleration). For [`CogInputKind::Acceleration`] the returned acceleration is
/// `u` (the incoming `s.a` is ignored).
#[inline]
pub fn cog_propagate(kind: CogInputKind, s: Kin1, u: f64, tau: f64) -> Kin1 {
    match kind {
        CogInputKind::Jerk => {
            Kin1 { p: s.p + tau * (s.v + tau * (0.5 * s.a + tau * u / 6.0)), v: s.v + tau * (s.a + 0.5 * tau * u), a: s.a + tau * u }
        }
        CogInputKind::Acceleration => Kin1 { p: s.p + tau * (s.v + 0.5 * tau * u), v: s.v + tau * u, a: u },
    }
}

/// A piecewise-constant input trajectory for one horizontal CoG axis: `u[k]` acts on
/// `[t0_s + k dt_s, t0_s + (k+1) dt_s)`; before `t0_s` the modification is `initial` (held
/// with its velocity and acceleration as given — callers start the input at the horizon
/// start), after the last interval the input is zero (the ODE continues with `u = 0`).
#[derive(Clone, Copy, Debug)]
pub struct CogInput<'a> {
    pub kind: CogInputKind,
    pub t0_s: f64,
    pub dt_s: f64,
    pub u: &'a [f64],
    /// State at `t0_s` (for the acceleration input only `p` and `v` are used).
    pub initial: Kin1,
}

/// The CoG modification of one axis, evaluated exactly at any time: the states at the input
/// knots are precomputed into a reused buffer by [`set`](Self::set).
#[derive(Clone, Debug, Default)]
pub struct CogTrajectory {
    kind: CogInputKind,
    t0_s: f64,
    dt_s: f64,
    /// `knots[k]` is the state at `t0 + k dt` (len = inputs + 1), `u` the inputs.
    knots: Vec<Kin1>,
    u: Vec<f64>,
    active: bool,
}

impl CogTrajectory {
    /// Buffers for up to `inputs` input intervals (more make [`set`](Self::set) allocate).
    pub fn with_capacity(inputs: usize) -> Self {
        CogTrajectory { knots: Vec::with_capacity(inputs + 1), u: Vec::with_capacity(inputs), ..Default::default() }
    }

    /// No modification (evaluates to zero).
    pub fn clear(&mut self) {
        self.active = false;
        self.knots.clear();
        self.u.clear();
    }

    /// Precomputes the knot states of `input`.
    pub fn set(&mut self, input: &CogInput<'_>, axis: &'static str) -> Result<(), ModificationError> {
        let ok = input.dt_s.is_finite()
            && input.dt_s > 0.0
            && input.t0_s.is_finite()
            && input.u.iter().all(|u| u.is_finite())
            && [input.initial.p, input.initial.v, input.initial.a].iter().all(|v| v.is_finite());
        if !ok {
            self.clear();
            return Err(ModificationError::InvalidCogInput { axis, dt_s: input.dt_s });
        }
        self.kind = input.kind;
        self.t0_s = input.t0_s;
        self.dt_s = input.dt_s;
        self.u.clear();
        self.u.extend_from_slice(input.u);
        self.knots.clear();
        let mut s = input.initial;
        if self.kind == CogInputKind::Acceleration {
            s.a = 0.0;
        }
        self.knots.push(s);
        for &u in input.u {
            s = cog_propagate(self.kind, s, u, self.dt_s);
            self.knots.push(s);
        }
        self.active = true;
        Ok(())
    }

    /// `Δx_b(t)`, `Δẋ_b(t)`, `Δẍ_b(t)`.
    pub fn eval(&self, t: f64) -> Kin1 {
        if !self.active {
            return Kin1::default();
        }
        let Some(first) = self.knots.first() else { return Kin1::default() };
        if t.is_nan() || t <= self.t0_s {
            // Before or at the start (or NaN): the initial state (acceleration input: `u[0]` from t0 on).
            let mut s = *first;
            if self.kind == CogInputKind::Acceleration && t == self.t0_s {
                s.a = self.u.first().copied().unwrap_or(0.0);
            }
            return s;
        }
        let n = self.u.len();
        let x = (t - self.t0_s) / self.dt_s;
        let k = (x.floor() as usize).min(n);
        let tau = t - (self.t0_s + k as f64 * self.dt_s);
        let u = self.u.get(k).copied().unwrap_or(0.0);
        cog_propagate(self.kind, self.knots[k], u, tau)
    }
}

// ---------------------------------------------------------------------------------------------
// Applying a parameter set to a planned motion
// ---------------------------------------------------------------------------------------------

/// Masses used to update the whole-robot CoG and the ideal force of a modified motion (thesis
/// Figure 4.16: total 60 kg, 3 kg per foot).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModificationMasses {
    pub body_kg: f64,
    pub foot_kg: f64,
}

impl Default for ModificationMasses {
    fn default() -> Self {
        ModificationMasses { body_kg: 54.0, foot_kg: 3.0 }
    }
}

/// One parameter set of the modifications (4.36), (4.39), all in the planning frame `T` of the
/// motion ([`PlannedMotion::origin`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct ModificationParams<'a> {
    /// `p = [ΔL_1, ΔL_2, …]`: `[ΔL_x, ΔL_y]` per swing of the horizon in time order, m.
    pub swing_set_points_m: &'a [[f64; 2]],
    /// Offsets `[Δx, Δy]` the legs `[f1, f2]` already have at the horizon start, m.
    pub initial_feet_offset_m: [[f64; 2]; 2],
    /// CoG modification in `x` (`None`: zero).
    pub cog_x: Option<CogInput<'a>>,
    /// CoG modification in `y` (`None`: zero).
    pub cog_y: Option<CogInput<'a>>,
}

/// Offsets of the three point masses at one time (T frame): `body` = `[Δx_b, Δy_b, 0]`,
/// `feet` = `[Δx_fi, Δy_fi, 0]`, each with velocity and acceleration.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Offsets {
    pub body: Kin3,
    pub feet: [Kin3; 2],
}

/// Applies modification parameters to planned motions; holds the prepared schedule and the CoG
/// trajectories (buffers reused across calls).
#[derive(Clone, Debug, Default)]
pub struct MotionModifier {
    pub masses: ModificationMasses,
    schedule: SwingSchedule,
    set_points: [[f64; 2]; MAX_SWINGS],
    n_set_points: usize,
    initial: [[f64; 2]; 2],
    cog: [CogTrajectory; 2],
}

impl MotionModifier {
    /// A modifier whose CoG buffers hold `cog_inputs` input intervals per axis without
    /// allocating.
    pub fn with_capacity(cog_inputs: usize) -> Self {
        MotionModifier { cog: [CogTrajectory::with_capacity(cog_inputs), CogTrajectory::with_capacity(cog_inputs)], ..Default::default() }
    }

    /// The swing schedule of the last prepared motion.
    pub fn schedule(&self) -> &SwingSchedule {
        &self.schedule
    }

    /// Prepares `params` for the swing windows of `schedule` (set points beyond
    /// [`MAX_SWINGS`] are ignored).
    pub fn prepare_with_schedule(&mut self, schedule: SwingSchedule, params: &ModificationParams<'_>) -> Result<(), ModificationError> {
        schedule.validate()?;
        for (index, v) in params.swing_set_points_m.iter().enumerate() {
            if !(v[0].is_finite() && v[1].is_finite()) {
                return Err(ModificationError::InvalidSetPoint { index, value: *v });
            }
        }
        self.schedule = schedule;
        self.n_set_points = params.swing_set_points_m.len().min(MAX_SWINGS);
        self.set_points[..self.n_set_points].copy_from_slice(&params.swing_set_points_m[..self.n_set_points]);
        self.initial = params.initial_feet_offset_m;
        for (axis, (traj, input)) in self.cog.iter_mut().zip([params.cog_x, params.cog_y]).enumerate() {
            match input {
                Some(i) => traj.set(&i, if axis == 0 { "x" } else { "y" })?,
                None => traj.clear(),
            }
        }
        Ok(())
    }

    /// Prepares `params` for the SS phases of `motion`.
    pub fn prepare(&mut self, motion: &PlannedMotion, params: &ModificationParams<'_>) -> Result<(), ModificationError> {
        self.prepare_with_schedule(SwingSchedule::from_phases(motion.phases()), params)
    }

    /// The offsets at absolute time `t` (T frame) of the prepared parameters.
    pub fn offsets_at(&self, t: f64) -> Offsets {
        let mut o = Offsets::default();
        let sp = &self.set_points[..self.n_set_points];
        for foot in 0..2 {
            let d = swing_offset(&self.schedule, sp, &self.initial, foot, t);
            o.feet[foot] =
                Kin3 { p: Vector3::new(d[0].p, d[1].p, 0.0), v: Vector3::new(d[0].v, d[1].v, 0.0), a: Vector3::new(d[0].a, d[1].a, 0.0) };
        }
        let (bx, by) = (self.cog[0].eval(t), self.cog[1].eval(t));
        o.body = Kin3 { p: Vector3::new(bx.p, by.p, 0.0), v: Vector3::new(bx.v, by.v, 0.0), a: Vector3::new(bx.a, by.a, 0.0) };
        o
    }

    /// Adds the offsets at `t` to `s`, rotating them from `T` into the frame of `s` by
    /// `yaw_rad` (the heading of `T` in that frame; 0 if `s` is already in `T`). Updates `cog`
    /// and `force_n` with [`masses`](Self::masses); ZMP, `T_id`, ρ and contact flags stay the
    /// planned ones.
    pub fn apply_sample(&self, t: f64, yaw_rad: f64, s: &mut MotionSample) {
        let o = self.offsets_at(t);
        let (sn, cs) = yaw_rad.sin_cos();
        let rot = |v: &Vector3<f64>| Vector3::new(cs * v[0] - sn * v[1], sn * v[0] + cs * v[1], v[2]);
        let add = |k: &mut Kin3, d: &Kin3| {
            k.p += rot(&d.p);
            k.v += rot(&d.v);
            k.a += rot(&d.a);
        };
        add(&mut s.body, &o.body);
        add(&mut s.feet[0], &o.feet[0]);
        add(&mut s.feet[1], &o.feet[1]);
        let (mb, mf) = (self.masses.body_kg, self.masses.foot_kg);
        let m = mb + 2.0 * mf;
        if m > 0.0 {
            let w = |b: &Vector3<f64>, f1: &Vector3<f64>, f2: &Vector3<f64>| rot(&((b * mb + (f1 + f2) * mf) / m));
            s.cog.p += w(&o.body.p, &o.feet[0].p, &o.feet[1].p);
            s.cog.v += w(&o.body.v, &o.feet[0].v, &o.feet[1].v);
            let da = w(&o.body.a, &o.feet[0].a, &o.feet[1].a);
            s.cog.a += da;
            s.force_n += da * m;
        }
    }

    /// Applies `params` to `motion` and writes the modified motion into `out` (all fields
    /// copied, then every sample modified at its grid time). The offsets are interpreted in
    /// the planning frame `T` of `motion.origin` and rotated into the planning frame of the
    /// samples. Allocation-free when `out.samples` has the capacity and the CoG inputs fit the
    /// buffers of [`with_capacity`](Self::with_capacity).
    pub fn apply(
        &mut self,
        motion: &PlannedMotion,
        params: &ModificationParams<'_>,
        out: &mut PlannedMotion,
    ) -> Result<(), ModificationError> {
        self.prepare(motion, params)?;
        self.apply_prepared(motion, out);
        Ok(())
    }

    /// [`apply`](Self::apply) with the parameters of the last `prepare*` call.
    pub fn apply_prepared(&self, motion: &PlannedMotion, out: &mut PlannedMotion) {
        out.t0_s = motion.t0_s;
        out.dt_s = motion.dt_s;
        out.step_index = motion.step_index;
        out.origin = motion.origin;
        out.phase_count = motion.phase_count;
        out.phases = motion.phases;
        // The modified motion ends at rest only if the offsets do too.
        let end = self.offsets_at(motion.end_s());
        let still = |k: &Kin3| k.v == Vector3::zeros() && k.a == Vector3::zeros();
        out.at_rest_after_end = motion.at_rest_after_end && still(&end.body) && still(&end.feet[0]) && still(&end.feet[1]);
        out.min_zmp_margin_m = motion.min_zmp_margin_m;
        out.zmp_modification_m = motion.zmp_modification_m;
        out.fault = motion.fault;
        out.samples.clear();
        out.samples.extend_from_slice(&motion.samples);
        let yaw = motion.origin.yaw_rad;
        for (i, s) in out.samples.iter_mut().enumerate() {
            let t = motion.t0_s + motion.dt_s * i as f64;
            self.apply_sample(t, yaw, s);
        }
    }
}
