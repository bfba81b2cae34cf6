//! Integrators for the prediction models (thesis 4.3.5) and fall detection on a prediction.
//!
//! - Explicit Euler with a fixed step (`euler-f`: 1 ms, `euler-c`: 3 ms).
//! - Explicit Runge–Kutta 2(3) of Bogacki and Shampine (1989) with an adaptive step
//!   (`ode23-f`: abs 1e-7 / rel 1e-3, `ode23-c`: abs 2e-4 / rel 2e-2), error control as
//!   MATLAB's `ode23` (the thesis's reference): the local error estimate `e` is accepted when
//!   `max_i |e_i| / max(|y_i|, |y_new,i|, abs/rel) ≤ rel`; FSAL; dense output by the cubic
//!   Hermite polynomial through both step ends (third order, as the method).
//!
//! [`predict`] writes the state on an output grid `t0 + k·dt_out` into a reused
//! [`Trajectory`] (no allocation once its capacity covers the horizon) and checks every
//! accepted step for a fall ([`FallCriteria`]): `|φ|` beyond a limit, or no closed contact for
//! longer than a flight time. Contact states are resolved inside every evaluation of the
//! model (4.3.1), so an adaptive step straddling a contact change is rejected and refined by
//! the error control.

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

/// A first-order ODE `ẋ = f(t, x)` with unilateral contacts.
pub trait OdeSystem<const N: usize> {
    /// `f(t, x)` and the bit mask of the contacts closed at `(t, x)`.
    fn eval(&self, t_s: f64, x: &SVector<f64, N>) -> (SVector<f64, N>, u32);
    /// The inclination `φ` of state `x` at `t` (fall detection), rad.
    fn inclination(&self, t_s: f64, x: &SVector<f64, N>) -> f64;

    /// The grid the system's input was sampled on in advance (6.4.1), if any: then
    /// [`eval_on_grid`](Self::eval_on_grid) must equal `eval` at the grid times, and
    /// [`predict`] takes an index-based explicit-Euler path when the Euler step equals the grid
    /// step (the input lookup becomes indexing). `None` (the default): `eval` only.
    #[inline]
    fn input_grid(&self) -> Option<InputGrid> {
        None
    }

    /// `eval(t_s, x)` where `t_s` is the time of grid point `i` of
    /// [`input_grid`](Self::input_grid) (`i` already clamped to the grid: `eval` holds the
    /// first/last sample outside it). Must return exactly what `eval(t_s, x)` returns.
    #[inline]
    fn eval_on_grid(&self, _i: usize, t_s: f64, x: &SVector<f64, N>) -> (SVector<f64, N>, u32) {
        self.eval(t_s, x)
    }

    /// `inclination(t_s, x)` at grid point `i`, as [`eval_on_grid`](Self::eval_on_grid).
    #[inline]
    fn inclination_on_grid(&self, _i: usize, t_s: f64, x: &SVector<f64, N>) -> f64 {
        self.inclination(t_s, x)
    }
}

/// A fixed sampling grid of an input: `len` samples at `t0_s + i·dt_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputGrid {
    pub t0_s: f64,
    pub dt_s: f64,
    pub len: usize,
}

impl InputGrid {
    /// The grid index of `t0_s` when an Euler integration from `t0_s` with step `h` visits only
    /// grid points: `h` equals the grid step exactly and `t0_s` lies on the grid to 1e-10 of a
    /// step (the general lookup treats anything within 1e-9 of a step as the grid point, which
    /// leaves 9·10⁻¹⁰ steps for the rounding of `t0_s + k h`). `None` otherwise.
    pub fn euler_offset(&self, t0_s: f64, h: f64) -> Option<i64> {
        if self.len == 0 || self.dt_s.is_nan() || self.dt_s <= 0.0 || h != self.dt_s {
            return None;
        }
        let x = (t0_s - self.t0_s) / self.dt_s;
        let j = x.round();
        if !(x - j).abs().le(&1e-10) || j.abs() > 1e15 {
            return None;
        }
        Some(j as i64)
    }
}

/// The four integrator setups compared in thesis 4.3.5 (Table 4.2), by their names there.
/// Serialised as those names, as strings (`integrator: "euler-c"` in RON: a RON identifier
/// cannot contain `-`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "&'static str")]
pub enum IntegratorSetup {
    /// RK23, abs 1e-7, rel 1e-3 (the reference).
    Ode23Fine,
    /// RK23, abs 2e-4, rel 2e-2.
    Ode23Coarse,
    /// Euler, 1 ms.
    EulerFine,
    /// Euler, 3 ms.
    EulerCoarse,
}

impl From<IntegratorSetup> for &'static str {
    fn from(s: IntegratorSetup) -> Self {
        s.name()
    }
}

impl TryFrom<String> for IntegratorSetup {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        IntegratorSetup::ALL
            .into_iter()
            .find(|v| v.name() == s)
            .ok_or_else(|| format!("unknown integrator setup \"{s}\", expected one of \"ode23-f\", \"ode23-c\", \"euler-f\", \"euler-c\""))
    }
}

impl IntegratorSetup {
    pub const ALL: [IntegratorSetup; 4] =
        [IntegratorSetup::Ode23Fine, IntegratorSetup::Ode23Coarse, IntegratorSetup::EulerFine, IntegratorSetup::EulerCoarse];

    /// The thesis's abbreviation.
    pub fn name(self) -> &'static str {
        match self {
            IntegratorSetup::Ode23Fine => "ode23-f",
            IntegratorSetup::Ode23Coarse => "ode23-c",
            IntegratorSetup::EulerFine => "euler-f",
            IntegratorSetup::EulerCoarse => "euler-c",
        }
    }

    /// The integrator with the thesis's settings.
    pub fn integrator(self) -> Integrator {
        match self {
            IntegratorSetup::Ode23Fine => Integrator::Rk23 { abs_tol: 1e-7, rel_tol: 1e-3, max_step_s: 0.0 },
            IntegratorSetup::Ode23Coarse => Integrator::Rk23 { abs_tol: 2e-4, rel_tol: 2e-2, max_step_s: 0.0 },
            IntegratorSetup::EulerFine => Integrator::Euler { dt_s: 1e-3 },
            IntegratorSetup::EulerCoarse => Integrator::Euler { dt_s: 3e-3 },
        }
    }
}

/// An integration scheme.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Integrator {
    /// Explicit Euler with a fixed step, s.
    Euler { dt_s: f64 },
    /// Bogacki–Shampine RK 2(3), adaptive; `max_step_s ≤ 0` selects a tenth of the horizon
    /// (MATLAB's default).
    Rk23 { abs_tol: f64, rel_tol: f64, max_step_s: f64 },
}

/// When a prediction counts as a fall (estimates; the thesis states no numbers).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FallCriteria {
    /// `|φ|` beyond this is a fall, rad.
    pub max_abs_inclination_rad: f64,
    /// No closed contact for longer than this is a fall, s.
    pub max_flight_s: f64,
    /// End the prediction at the fall.
    pub stop_on_fall: bool,
}

impl Default for FallCriteria {
    fn default() -> Self {
        FallCriteria { max_abs_inclination_rad: 0.3, max_flight_s: 0.1, stop_on_fall: true }
    }
}

/// Why a prediction counts as a fall.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum FallCause {
    #[default]
    None,
    /// `|φ|` exceeded the limit.
    Inclination,
    /// No closed contact for longer than the flight time.
    Flight,
    /// The state became non-finite or the adaptive step collapsed.
    Numerical,
}

/// Summary of one prediction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PredictionReport {
    pub fell: bool,
    pub cause: FallCause,
    /// Time of the fall (or the end of the horizon), s.
    pub fall_time_s: f64,
    /// Largest `|φ|` over the accepted steps, rad.
    pub max_abs_inclination_rad: f64,
    /// Time the integration reached, s.
    pub end_time_s: f64,
    pub steps: u32,
    pub rejected: u32,
    pub evaluations: u32,
    /// Smallest accepted step, s.
    pub min_step_s: f64,
}

/// A prediction on the output grid: `states[k]` at `t0_s + k·dt_s`.
#[derive(Clone, Debug)]
pub struct Trajectory<const N: usize> {
    pub t0_s: f64,
    pub dt_s: f64,
    pub states: Vec<SVector<f64, N>>,
    pub report: PredictionReport,
}

impl<const N: usize> Trajectory<N> {
    /// An empty trajectory with output step `dt_s` and room for `capacity` states.
    pub fn new(dt_s: f64, capacity: usize) -> Self {
        Trajectory { t0_s: 0.0, dt_s, states: Vec::with_capacity(capacity), report: PredictionReport::default() }
    }

    /// Time of `states[k]`, s.
    pub fn time(&self, k: usize) -> f64 {
        self.t0_s + k as f64 * self.dt_s
    }

    /// The last state.
    pub fn last(&self) -> Option<&SVector<f64, N>> {
        self.states.last()
    }
}

struct Monitor {
    crit: FallCriteria,
    flight_since: Option<f64>,
}

impl Monitor {
    /// Checks one accepted point; true if the prediction should stop.
    fn check(&mut self, t: f64, phi: f64, mask: u32, finite: bool, r: &mut PredictionReport) -> bool {
        r.max_abs_inclination_rad = r.max_abs_inclination_rad.max(phi.abs());
        if r.fell {
            return self.crit.stop_on_fall;
        }
        let cause = if !finite || !phi.is_finite() {
            FallCause::Numerical
        } else if phi.abs() > self.crit.max_abs_inclination_rad {
            FallCause::Inclination
        } else {
            if mask != 0 {
                self.flight_since = None;
            } else if let Some(t1) = self.flight_since {
                if t - t1 > self.crit.max_flight_s {
                    return self.fall(FallCause::Flight, t, r);
                }
            } else {
                self.flight_since = Some(t);
            }
            FallCause::None
        };
        if cause == FallCause::None { false } else { self.fall(cause, t, r) }
    }

    /// [`check`](Self::check) with the common case of the Euler loop first: not fallen, the
    /// state finite, `|φ| ≤ lim` (`lim` = the inclination limit capped at `f64::MAX`, so that
    /// the test also rejects an infinite or NaN `φ`, as `check` does) and a contact closed;
    /// then `check` only resets the flight timer. Otherwise `check` itself. The largest `|φ|`
    /// is kept by a comparison: `f64::max` for a maximum that is never NaN (it starts at 0 and
    /// a NaN `|φ|` compares false), without the NaN handling `f64::max` compiles to.
    #[inline(always)]
    fn check_common(&mut self, lim: f64, t: f64, phi: f64, mask: u32, finite: bool, r: &mut PredictionReport) -> bool {
        let a = phi.abs();
        if a > r.max_abs_inclination_rad {
            r.max_abs_inclination_rad = a;
        }
        if !r.fell && finite && a <= lim && mask != 0 {
            self.flight_since = None;
            return false;
        }
        self.check(t, phi, mask, finite, r)
    }

    fn fall(&mut self, cause: FallCause, t: f64, r: &mut PredictionReport) -> bool {
        r.fell = true;
        r.cause = cause;
        r.fall_time_s = t;
        self.crit.stop_on_fall || cause == FallCause::Numerical
    }
}

/// All entries finite, without a branch per entry: `0 · v` is ±0 for a finite `v` and NaN for
/// ±∞ and NaN, so the sum is 0 exactly when every entry is finite. Summed in two interleaved
/// halves (even and odd entries, a packed pair on SSE2) from `−0`, the neutral element of
/// the addition (`−0 + v = v`, folded away).
#[inline]
fn finite<const N: usize>(y: &SVector<f64, N>) -> bool {
    let (mut a, mut b) = (-0.0f64, -0.0f64);
    for (i, v) in y.iter().enumerate() {
        if i % 2 == 0 {
            a += 0.0 * *v;
        } else {
            b += 0.0 * *v;
        }
    }
    a + b == 0.0
}

/// `y + (y1 − y) · clamp(dt / h, 0, 1)`: an output point inside an Euler step. Out of line
/// (the output grid is usually the integration grid), so that `y1 − y` is not computed at
/// every step ahead of the test that skips it.
#[cold]
#[inline(never)]
fn interpolate<const N: usize>(y: &SVector<f64, N>, y1: &SVector<f64, N>, dt: f64, h: f64) -> SVector<f64, N> {
    y + (y1 - y) * (dt / h).clamp(0.0, 1.0)
}

/// The right-hand side at the start of Euler step `k ≥ 1` at time `t`: `f(t, y)`, the contact
/// mask and `φ` ([`Euler::run`]). A trait with `#[inline(always)]` methods rather than a
/// closure, so that it is inlined into the AVX-compiled integration ([`predict`]).
trait StepRhs<const N: usize> {
    fn at(&mut self, k: usize, t: f64, y: &SVector<f64, N>) -> (SVector<f64, N>, u32, f64);
}

/// The input looked up by time: `eval`, `inclination`.
struct ByTime<'a, S>(&'a S);

impl<const N: usize, S: OdeSystem<N>> StepRhs<N> for ByTime<'_, S> {
    #[inline(always)]
    fn at(&mut self, _k: usize, t: f64, y: &SVector<f64, N>) -> (SVector<f64, N>, u32, f64) {
        let (f, m) = self.0.eval(t, y);
        (f, m, self.0.inclination(t, y))
    }
}

/// Index-based: step `k` starts on grid point `j0 + k`, held at the grid's ends
/// (`0..=last`), as `eval` holds the first/last sample.
struct OnGrid<'a, S> {
    sys: &'a S,
    j0: i64,
    last: i64,
}

impl<const N: usize, S: OdeSystem<N>> StepRhs<N> for OnGrid<'_, S> {
    #[inline(always)]
    fn at(&mut self, k: usize, t: f64, y: &SVector<f64, N>) -> (SVector<f64, N>, u32, f64) {
        let i = (self.j0 + k as i64).clamp(0, self.last) as usize;
        let (f, m) = self.sys.eval_on_grid(i, t, y);
        (f, m, self.sys.inclination_on_grid(i, t, y))
    }
}

/// [`OnGrid`] when every step `k < n` starts inside the grid (`0 ≤ j0` and `j0 + n ≤ len`):
/// the clamp is the identity, grid point `j0 + k`.
struct InsideGrid<'a, S> {
    sys: &'a S,
    j0: usize,
}

impl<const N: usize, S: OdeSystem<N>> StepRhs<N> for InsideGrid<'_, S> {
    #[inline(always)]
    fn at(&mut self, k: usize, t: f64, y: &SVector<f64, N>) -> (SVector<f64, N>, u32, f64) {
        let i = self.j0 + k;
        let (f, m) = self.sys.eval_on_grid(i, t, y);
        (f, m, self.sys.inclination_on_grid(i, t, y))
    }
}

/// The state of the fixed-step explicit Euler loop of [`predict`].
struct Euler<const N: usize> {
    t0_s: f64,
    t_end: f64,
    h: f64,
    /// Number of steps (the last one may be shorter, ending at `t_end`).
    n: usize,
    n_out: usize,
    /// Next output index.
    next: usize,
    t: f64,
    y: SVector<f64, N>,
    /// `f(t, y)` of the current point.
    f0: SVector<f64, N>,
    stop: bool,
}

impl<const N: usize> Euler<N> {
    /// Runs the steps; `eval(k, t, y)` returns `f(t, y)`, the contact mask and `φ` at the start
    /// of step `k ≥ 1` (step 0 uses the `f0` evaluated by the caller).
    #[inline(always)]
    fn run(&mut self, mon: &mut Monitor, r: &mut PredictionReport, out: &mut Trajectory<N>, mut eval: impl StepRhs<N>) {
        if self.stop {
            return;
        }
        let (h, t0_s, t_end) = (self.h, self.t0_s, self.t_end);
        let (mut t, mut y, mut f0) = (self.t, self.y, self.f0);
        let mut next = self.next;
        let (out_t0, out_dt) = (out.t0_s, out.dt_s);
        let lim = mon.crit.max_abs_inclination_rad.min(f64::MAX);
        // The smallest step in a local (the monitor does not read it), written back at the end
        // with the step and evaluation counts, which follow from the step the loop ended at.
        let mut min_step = r.min_step_s;
        let mut k_end = self.n;
        // `k + 1` and `next` as f64, counted in f64 (exact below 2⁵³): the same values as
        // `as f64` of the integers, without the multi-instruction u64 → f64 conversion.
        let mut k1f = 1.0f64;
        let mut next_f = next as f64;
        // `out.time(next)`, as there, carried: recomputed when `next` moves.
        let mut tn = out_t0 + next_f * out_dt;
        for k in 0..self.n {
            if k > 0 {
                let (f, mask, phi) = eval.at(k, t, &y);
                f0 = f;
                if mon.check_common(lim, t, phi, mask, finite(&y), r) {
                    self.stop = true;
                    k_end = k;
                    break;
                }
            }
            // `(t0 + (k + 1) h).min(t_end)` and `min_step.min(hk)` by comparisons that yield
            // the other operand when `ta` resp. `hk` is NaN, as `f64::min` does (`t_end` is NaN
            // only with `t0_s`, `min_step` starts at +∞ and stays a number), without the NaN
            // handling `f64::min` compiles to.
            let ta = t0_s + k1f * h;
            let t1 = if ta < t_end { ta } else { t_end };
            k1f += 1.0;
            let hk = t1 - t;
            let y1 = y + f0 * hk;
            while tn <= t1 + 1e-12 && next <= self.n_out {
                // Output grid = integration grid: no interpolation.
                let yn = if (tn - t1).abs() < 1e-12 { y1 } else { interpolate(&y, &y1, tn - t, hk) };
                out.states.push(yn);
                next += 1;
                next_f += 1.0;
                tn = out_t0 + next_f * out_dt;
            }
            if hk < min_step {
                min_step = hk;
            }
            t = t1;
            y = y1;
        }
        // Steps `0..k_end` were taken; evaluations at the starts of steps `1..=k_end` (a stop
        // at step `k_end` evaluated there) or `1..n` (all steps taken).
        let evaluations = if self.stop { k_end } else { k_end.saturating_sub(1) };
        r.steps += k_end as u32;
        r.evaluations += evaluations as u32;
        r.min_step_s = min_step;
        (self.t, self.y, self.f0, self.next) = (t, y, f0, next);
    }
}

/// Integrates `sys` from `x0` at `t0_s` over `horizon_s` with `integ`, writing the states on
/// `out`'s grid (`out.dt_s`, set by the caller; `out.states` is cleared first) and returning
/// the report (also stored in `out.report`).
///
/// On x86-64 processors with AVX-512 (F, VL, DQ) resp. AVX the integration (with the model's
/// right-hand side inlined into it) is compiled for them, chosen at run time: the same IEEE
/// operations in the same order (Rust never contracts a multiply and an add into a fused
/// multiply-add), so bitwise the results of [`predict_avx_only`] and [`predict_without_avx`]
/// (`blocks/tests/prediction_euler_grid.rs`); the three-operand VEX forms save the register
/// copies of the two-operand SSE2 forms of the baseline target, and EVEX addresses 32 vector
/// registers instead of 16.
pub fn predict<const N: usize, S: OdeSystem<N>>(
    sys: &S,
    x0: SVector<f64, N>,
    t0_s: f64,
    horizon_s: f64,
    integ: &Integrator,
    fall: &FallCriteria,
    out: &mut Trajectory<N>,
) -> PredictionReport {
    #[cfg(target_arch = "x86_64")]
    if super::lanes::has_avx512() {
        // SAFETY: the processor has AVX-512 F, VL and DQ (checked just above).
        return unsafe { predict_avx512(sys, x0, t0_s, horizon_s, integ, fall, out) };
    }
    predict_avx_only(sys, x0, t0_s, horizon_s, integ, fall, out)
}

/// [`predict`] compiled for the baseline target only (no AVX): the reference its AVX path is
/// tested against.
#[doc(hidden)]
pub fn predict_without_avx<const N: usize, S: OdeSystem<N>>(
    sys: &S,
    x0: SVector<f64, N>,
    t0_s: f64,
    horizon_s: f64,
    integ: &Integrator,
    fall: &FallCriteria,
    out: &mut Trajectory<N>,
) -> PredictionReport {
    predict_body(sys, x0, t0_s, horizon_s, integ, fall, out)
}

/// [`predict_body`] compiled with AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn predict_avx<const N: usize, S: OdeSystem<N>>(
    sys: &S,
    x0: SVector<f64, N>,
    t0_s: f64,
    horizon_s: f64,
    integ: &Integrator,
    fall: &FallCriteria,
    out: &mut Trajectory<N>,
) -> PredictionReport {
    predict_body(sys, x0, t0_s, horizon_s, integ, fall, out)
}

/// [`predict_body`] compiled with AVX-512 F, VL and DQ: the EVEX encodings address 32 vector
/// registers instead of 16, fewer of the loop's carried values are spilled to the stack. Still
/// no fused multiply-add: bitwise the results of the other builds.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,avx2,avx512f,avx512vl,avx512dq")]
fn predict_avx512<const N: usize, S: OdeSystem<N>>(
    sys: &S,
    x0: SVector<f64, N>,
    t0_s: f64,
    horizon_s: f64,
    integ: &Integrator,
    fall: &FallCriteria,
    out: &mut Trajectory<N>,
) -> PredictionReport {
    predict_body(sys, x0, t0_s, horizon_s, integ, fall, out)
}

/// [`predict`] without its AVX-512 build: AVX where the processor has it, else the baseline
/// target ([`predict_without_avx`]). What [`predict`] runs on processors without AVX-512, and
/// the test reference of its AVX-512 path.
#[doc(hidden)]
#[inline]
pub fn predict_avx_only<const N: usize, S: OdeSystem<N>>(
    sys: &S,
    x0: SVector<f64, N>,
    t0_s: f64,
    horizon_s: f64,
    integ: &Integrator,
    fall: &FallCriteria,
    out: &mut Trajectory<N>,
) -> PredictionReport {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the processor has AVX (checked just above).
        return unsafe { predict_avx(sys, x0, t0_s, horizon_s, integ, fall, out) };
    }
    predict_body(sys, x0, t0_s, horizon_s, integ, fall, out)
}

#[inline(always)]
fn predict_body<const N: usize, S: OdeSystem<N>>(
    sys: &S,
    x0: SVector<f64, N>,
    t0_s: f64,
    horizon_s: f64,
    integ: &Integrator,
    fall: &FallCriteria,
    out: &mut Trajectory<N>,
) -> PredictionReport {
    out.states.clear();
    out.t0_s = t0_s;
    let dt_out = if out.dt_s > 0.0 { out.dt_s } else { horizon_s.max(1e-6) };
    out.dt_s = dt_out;
    let n_out = (horizon_s / dt_out + 1e-9).floor() as usize;
    let mut r = PredictionReport { min_step_s: f64::INFINITY, ..Default::default() };
    let mut mon = Monitor { crit: *fall, flight_since: None };
    let t_end = t0_s + horizon_s;
    out.states.push(x0);
    let mut next = 1usize;
    let (mut f0, mut mask) = sys.eval(t0_s, &x0);
    r.evaluations = 1;
    let mut stop = mon.check(t0_s, sys.inclination(t0_s, &x0), mask, finite(&x0), &mut r);
    let mut t = t0_s;
    let mut y = x0;
    match *integ {
        Integrator::Euler { dt_s } => {
            let h = if dt_s > 0.0 { dt_s } else { 1e-3 };
            let n = (horizon_s / h - 1e-9).ceil().max(0.0) as usize;
            let mut e = Euler { t0_s, t_end, h, n, n_out, next, t, y, f0, stop };
            match sys.input_grid().and_then(|g| Some((g, g.euler_offset(t0_s, h)?))) {
                // Index-based fast path: the step `k` starts on grid point `j0 + k` (held at
                // the grid's ends, as `eval` holds the first/last sample), so the input lookup
                // is indexing; everything else is the general loop below, operation for
                // operation, so the results are bitwise the same.
                // All steps inside the grid (the usual case): no clamping.
                Some((g, j0)) if j0 >= 0 && (j0 as usize).checked_add(e.n).is_some_and(|end| end <= g.len) => {
                    e.run(&mut mon, &mut r, out, InsideGrid { sys, j0: j0 as usize })
                }
                Some((g, j0)) => e.run(&mut mon, &mut r, out, OnGrid { sys, j0, last: (g.len - 1) as i64 }),
                None => e.run(&mut mon, &mut r, out, ByTime(sys)),
            }
            (t, y) = (e.t, e.y);
            if !e.stop {
                stop = mon.check(t, sys.inclination(t, &y), 1, finite(&y), &mut r);
                let _ = stop;
            }
        }
        Integrator::Rk23 { abs_tol, rel_tol, max_step_s } => {
            let rtol = rel_tol.max(1e-14);
            let thr = abs_tol.max(1e-300) / rtol;
            let h_max = if max_step_s > 0.0 { max_step_s } else { 0.1 * horizon_s.max(1e-6) };
            // Initial step as MATLAB's ode23.
            let mut rh = 0.0f64;
            for i in 0..N {
                rh = rh.max((f0[i] / y[i].abs().max(thr)).abs());
            }
            rh /= 0.8 * rtol.cbrt();
            let mut h = if h_max * rh > 1.0 { 1.0 / rh } else { h_max };
            while !stop && t < t_end - 1e-12 * t_end.abs().max(1.0) {
                let h_min = 16.0 * f64::EPSILON * t.abs().max(1e-3);
                h = h.min(h_max).max(h_min);
                if 1.1 * h >= t_end - t {
                    h = t_end - t;
                }
                let (k2, _) = sys.eval(t + 0.5 * h, &(y + f0 * (0.5 * h)));
                let (k3, _) = sys.eval(t + 0.75 * h, &(y + k2 * (0.75 * h)));
                let y1 = y + (f0 * (2.0 / 9.0) + k2 * (1.0 / 3.0) + k3 * (4.0 / 9.0)) * h;
                let t1 = if h == t_end - t { t_end } else { t + h };
                let (f1, m1) = sys.eval(t1, &y1);
                r.evaluations += 3;
                let e = (f0 * (-5.0 / 72.0) + k2 * (1.0 / 12.0) + k3 * (1.0 / 9.0) + f1 * (-1.0 / 8.0)) * h;
                let mut err = 0.0f64;
                for i in 0..N {
                    err = err.max(e[i].abs() / y[i].abs().max(y1[i].abs()).max(thr));
                }
                if !err.is_finite() {
                    err = f64::INFINITY;
                }
                if err <= rtol {
                    while next <= n_out && out.time(next) <= t1 + 1e-12 {
                        let th = ((out.time(next) - t) / h).clamp(0.0, 1.0);
                        let (th2, th3) = (th * th, th * th * th);
                        let y_th = y * (2.0 * th3 - 3.0 * th2 + 1.0)
                            + f0 * ((th3 - 2.0 * th2 + th) * h)
                            + y1 * (-2.0 * th3 + 3.0 * th2)
                            + f1 * ((th3 - th2) * h);
                        out.states.push(y_th);
                        next += 1;
                    }
                    r.steps += 1;
                    r.min_step_s = r.min_step_s.min(h);
                    t = t1;
                    y = y1;
                    f0 = f1;
                    mask = m1;
                    stop = mon.check(t, sys.inclination(t, &y), mask, finite(&y), &mut r);
                    h *= if err > 0.0 { (0.8 * (rtol / err).cbrt()).min(5.0) } else { 5.0 };
                } else {
                    r.rejected += 1;
                    if h <= h_min {
                        mon.fall(FallCause::Numerical, t, &mut r);
                        break;
                    }
                    h *= (0.8 * (rtol / err).cbrt()).clamp(0.1, 0.5);
                }
            }
        }
    }
    r.end_time_s = t;
    if !r.fell {
        r.fall_time_s = t;
    }
    if !r.min_step_s.is_finite() {
        r.min_step_s = 0.0;
    }
    out.report = r;
    r
}
