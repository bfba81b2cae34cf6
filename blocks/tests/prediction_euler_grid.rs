//! The index-based explicit-Euler path of `predict` (for speed): when the Euler
//! step equals the step of the grid the input was sampled on in advance (thesis 6.4.1) and the
//! prediction starts on that grid, `predict` looks the input up by index instead of by time.
//! With precomputed [`ReducedRows`] for the reduced model the grid path reads the rows instead
//! of evaluating the mass sums per step; compared as well. Compared here with the general path (the same system behind a wrapper that hides its grid,
//! so `predict` evaluates `eval(t, x)` with the interpolating time lookup): the full (4.19),
//! reduced (4.24), LIPM (4.5) and PD-LIPM (4.35) models on walking in place, both planes,
//! Euler 3 ms and 1 ms, output on and off the integration grid, starts on, after and before
//! the input grid, recovering and falling predictions with and without stop at the fall.
//! Thesis value compared with: none — the two paths must give the same trajectories (to 1e-12
//! relative, in fact bitwise) and the same reports.
//!
//! Also compared, bitwise: `predict` (compiled with AVX-512, or AVX, where the processor has
//! it) against `predict_avx_only` (the AVX build, the path of processors without AVX-512) and
//! `predict_without_avx` (the baseline target), and against [`reference_euler`], the
//! explicit-Euler loop and fall monitor of `predict` as they were before the loop was
//! streamlined (report counters in locals, `f64::min`/`max` replaced by comparisons, the
//! monitor's common case first, the output time carried): the streamlined loop must take
//! the same steps, push the same states and report the same.
//!
//! `cargo test -p gaitflow-blocks --test prediction_euler_grid -- --nocapture` prints counts.

mod prediction_support;

use gaitflow_blocks::prediction::integrate::{predict_avx_only, predict_without_avx};
use gaitflow_blocks::prediction::{FallCause, IntegratorSetup};
use gaitflow_blocks::prediction::{
    FallCriteria, FullModel, Integrator, Lipm, LipmVariant, ModelParams, OdeSystem, Plane, PredictionInput, PredictionReport, ReducedModel,
    ReducedRows, Trajectory, init_full, init_reduced, predict,
};
use nalgebra::SVector;

/// The fall monitor of `predict` before the streamlining (kept as the reference).
struct RefMonitor {
    crit: FallCriteria,
    flight_since: Option<f64>,
}

impl RefMonitor {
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

    fn fall(&mut self, cause: FallCause, t: f64, r: &mut PredictionReport) -> bool {
        r.fell = true;
        r.cause = cause;
        r.fall_time_s = t;
        self.crit.stop_on_fall || cause == FallCause::Numerical
    }
}

fn ref_finite<const N: usize>(y: &SVector<f64, N>) -> bool {
    let mut s = 0.0;
    for v in y.iter() {
        s += 0.0 * *v;
    }
    s == 0.0
}

/// `predict` with `Integrator::Euler { dt_s: h }` as it was before the streamlining, on the
/// general path (`eval(t, x)`; the index-based path equals it, tested above).
#[allow(clippy::too_many_arguments)]
fn reference_euler<const N: usize, S: OdeSystem<N>>(
    sys: &S,
    x0: SVector<f64, N>,
    t0_s: f64,
    horizon_s: f64,
    h: f64,
    fall: &FallCriteria,
    out: &mut Trajectory<N>,
) -> PredictionReport {
    out.states.clear();
    out.t0_s = t0_s;
    let dt_out = if out.dt_s > 0.0 { out.dt_s } else { horizon_s.max(1e-6) };
    out.dt_s = dt_out;
    let n_out = (horizon_s / dt_out + 1e-9).floor() as usize;
    let mut r = PredictionReport { min_step_s: f64::INFINITY, ..Default::default() };
    let mut mon = RefMonitor { crit: *fall, flight_since: None };
    let t_end = t0_s + horizon_s;
    out.states.push(x0);
    let (mut f0, mask) = sys.eval(t0_s, &x0);
    r.evaluations = 1;
    let mut stop = mon.check(t0_s, sys.inclination(t0_s, &x0), mask, ref_finite(&x0), &mut r);
    let (mut t, mut y) = (t0_s, x0);
    let n = (horizon_s / h - 1e-9).ceil().max(0.0) as usize;
    if !stop {
        let (out_t0, out_dt) = (out.t0_s, out.dt_s);
        let mut next = 1usize;
        let (mut k1f, mut next_f) = (1.0f64, 1.0f64);
        for k in 0..n {
            if k > 0 {
                let (f, mask) = sys.eval(t, &y);
                let phi = sys.inclination(t, &y);
                f0 = f;
                r.evaluations += 1;
                if mon.check(t, phi, mask, ref_finite(&y), &mut r) {
                    stop = true;
                    break;
                }
            }
            let t1 = (t0_s + k1f * h).min(t_end);
            k1f += 1.0;
            let hk = t1 - t;
            let y1 = y + f0 * hk;
            while next <= n_out && out_t0 + next_f * out_dt <= t1 + 1e-12 {
                let tn = out_t0 + next_f * out_dt;
                let yn = if (tn - t1).abs() < 1e-12 { y1 } else { y + (y1 - y) * ((tn - t) / hk).clamp(0.0, 1.0) };
                out.states.push(yn);
                next += 1;
                next_f += 1.0;
            }
            r.steps += 1;
            r.min_step_s = r.min_step_s.min(hk);
            t = t1;
            y = y1;
        }
        if !stop {
            mon.check(t, sys.inclination(t, &y), 1, ref_finite(&y), &mut r);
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

/// Bitwise equal trajectories and reports.
fn assert_bitwise<const N: usize>(
    label: &str,
    what: &str,
    a: &Trajectory<N>,
    ra: &PredictionReport,
    b: &Trajectory<N>,
    rb: &PredictionReport,
) {
    assert_eq!(ra, rb, "{label}: reports differ ({what})");
    assert_eq!(a.states.len(), b.states.len(), "{label}: lengths differ ({what})");
    for (k, (u, v)) in a.states.iter().zip(&b.states).enumerate() {
        assert!(u.iter().zip(v.iter()).all(|(p, q)| p.to_bits() == q.to_bits()), "{label}: state {k} differs ({what}): {u:?} vs {v:?}");
    }
}

/// `S` without its input grid: `predict` takes the general path.
struct General<'a, S>(&'a S);

impl<const N: usize, S: OdeSystem<N>> OdeSystem<N> for General<'_, S> {
    fn eval(&self, t_s: f64, x: &SVector<f64, N>) -> (SVector<f64, N>, u32) {
        self.0.eval(t_s, x)
    }
    fn inclination(&self, t_s: f64, x: &SVector<f64, N>) -> f64 {
        self.0.inclination(t_s, x)
    }
}

#[derive(Default)]
struct Tally {
    runs: usize,
    fast: usize,
    states: usize,
    bitwise: usize,
    worst_rel: f64,
}

impl Tally {
    /// Predicts with both paths and compares; `label` names the case in failures.
    #[allow(clippy::too_many_arguments)]
    fn compare<const N: usize, S: OdeSystem<N>>(
        &mut self,
        label: &str,
        sys: &S,
        x0: SVector<f64, N>,
        t0: f64,
        horizon: f64,
        h: f64,
        dt_out: f64,
        fall: &FallCriteria,
    ) {
        let integ = Integrator::Euler { dt_s: h };
        let (mut a, mut b) = (Trajectory::<N>::new(dt_out, 1300), Trajectory::<N>::new(dt_out, 1300));
        let ra: PredictionReport = predict(sys, x0, t0, horizon, &integ, fall, &mut a);
        let rb = predict(&General(sys), x0, t0, horizon, &integ, fall, &mut b);
        assert_eq!(ra, rb, "{label}: reports differ");
        assert_eq!(a.states.len(), b.states.len(), "{label}: lengths differ");
        assert!(a.states.len() > 1, "{label}: empty prediction");
        let mut c = Trajectory::<N>::new(dt_out, 1300);
        let rc = predict_without_avx(sys, x0, t0, horizon, &integ, fall, &mut c);
        assert_bitwise(label, "predict vs predict_without_avx", &a, &ra, &c, &rc);
        let mut e = Trajectory::<N>::new(dt_out, 1300);
        let re = predict_avx_only(sys, x0, t0, horizon, &integ, fall, &mut e);
        assert_bitwise(label, "predict vs predict_avx_only", &a, &ra, &e, &re);
        let mut d = Trajectory::<N>::new(dt_out, 1300);
        let rd = reference_euler(sys, x0, t0, horizon, h, fall, &mut d);
        assert_bitwise(label, "predict vs the reference Euler loop", &a, &ra, &d, &rd);
        let scale = b.states.iter().map(|x| x.amax()).fold(0.0, f64::max).max(1e-300);
        for (k, (u, v)) in a.states.iter().zip(&b.states).enumerate() {
            let rel = (u - v).amax() / scale;
            self.worst_rel = self.worst_rel.max(rel);
            assert!(rel <= 1e-12, "{label}: state {k} differs by {rel:.3e} relative: {u:?} vs {v:?}");
            self.bitwise += usize::from(u.iter().zip(v.iter()).all(|(p, q)| p.to_bits() == q.to_bits()));
        }
        self.runs += 1;
        self.states += a.states.len();
        self.fast += usize::from(sys.input_grid().and_then(|g| g.euler_offset(t0, h)).is_some());
    }
}

#[test]
fn grid_euler_equals_the_general_path() {
    let m = prediction_support::walking_in_place();
    let mut tally = Tally::default();
    let stop = FallCriteria::default();
    let no_stop = FallCriteria { stop_on_fall: false, ..Default::default() };
    for plane in [Plane::Sagittal, Plane::Lateral] {
        let p = ModelParams::for_plane(plane);
        let reduced = ReducedModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
        let full = FullModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
        let lipm = Lipm::new(p.clone(), LipmVariant::Plain).unwrap_or_else(|e| panic!("{e}"));
        let pd = Lipm::new(p.clone(), LipmVariant::PdSaturated).unwrap_or_else(|e| panic!("{e}"));
        for dt in [3e-3, 1e-3] {
            let mut input = PredictionInput::default();
            input.fill_from(&m, plane, m.t0_s, 1.2, dt, p.sole());
            let s0 = input.samples[0];
            let mut rows = ReducedRows::default();
            rows.fill(&reduced, &input);
            let t_in = input.t0_s;
            // (start, horizon, output step, label): on the grid's start, 10 points later, 5
            // points before it (held first sample), to the grid's end and beyond (held last
            // sample), output every step and every third step (interpolated for dt_out off
            // the integration grid).
            let starts = [
                (t_in, 0.8, dt, "start"),
                (t_in + 10.0 * dt, 0.8, dt, "later"),
                (t_in - 5.0 * dt, 0.8, dt, "before"),
                (t_in, 1.3, dt, "beyond"),
                (t_in, 0.8, 3.0 * dt, "coarse output"),
                (t_in, 0.8, 0.5 * dt, "fine output"),
            ];
            for (t0, horizon, dt_out, what) in starts {
                for (phi0, phid0) in [(0.03, 0.1), (0.0, 0.0), (0.2, 0.0), (-0.25, -0.5)] {
                    for (fall, fname) in [(&stop, "stop"), (&no_stop, "no stop")] {
                        let label = format!("{plane:?} dt {dt} {what} phi0 {phi0} phid0 {phid0} {fname}");
                        let (xr, _) = init_reduced(&reduced, &s0, phi0, phid0);
                        tally.compare(&format!("reduced {label}"), &reduced.system(&input), xr, t0, horizon, dt, dt_out, fall);
                        // Precomputed rows (`ReducedRows`) against the time lookup on the samples.
                        tally.compare(
                            &format!("reduced rows {label}"),
                            &reduced.system_with_rows(&input, &rows),
                            xr,
                            t0,
                            horizon,
                            dt,
                            dt_out,
                            fall,
                        );
                        let (xf, _) = init_full(&full, &s0, phi0, phid0);
                        tally.compare(&format!("full {label}"), &full.system(&input), xf, t0, horizon, dt, dt_out, fall);
                        for (name, l) in [("LIPM", &lipm), ("PD-LIPM", &pd)] {
                            let xl = l.initial_state(&s0, phi0, phid0);
                            tally.compare(&format!("{name} {label}"), &l.system(&input), xl, t0, horizon, dt, dt_out, fall);
                        }
                    }
                }
            }
            // Euler step off the input grid (3 ms on a 1 ms grid and vice versa): no fast path,
            // the same results trivially — checks that the fast path is not taken.
            let h_off = if dt == 3e-3 { 1e-3 } else { 3e-3 };
            let (xr, _) = init_reduced(&reduced, &s0, 0.03, 0.1);
            let before = tally.fast;
            tally.compare(&format!("reduced {plane:?} off-grid"), &reduced.system(&input), xr, t_in, 0.8, h_off, h_off, &stop);
            assert_eq!(tally.fast, before, "the fast path needs h equal to the input step");
        }
    }
    // Starts between grid points take the general path.
    let p = ModelParams::default();
    let mut input = PredictionInput::default();
    input.fill_from(&m, Plane::Sagittal, m.t0_s, 1.0, 3e-3, p.sole());
    assert!(input.grid().unwrap().euler_offset(input.t0_s + 1e-3, 3e-3).is_none());
    assert!(input.grid().unwrap().euler_offset(input.t0_s + 7.0 * 3e-3, 3e-3) == Some(7));
    println!(
        "{} prediction pairs ({} on the index-based path), {} states: {} bitwise equal, worst relative difference {:.2e}",
        tally.runs, tally.fast, tally.states, tally.bitwise, tally.worst_rel
    );
    assert!(tally.fast >= tally.runs - 4, "the fast path must be taken on the grid: {} of {}", tally.fast, tally.runs);
}

/// The monitor's less common branches against the reference loop and the baseline-target
/// build, bitwise: inclination limits of +∞ and NaN (the common-case test caps the limit at
/// `f64::MAX`), no flight time (a fall at the first open step), a non-finite initial state,
/// a state that becomes non-finite (an infinite initial rate), and large disturbances that
/// fall, with and without stop at the fall.
#[test]
fn streamlined_euler_equals_the_reference_at_the_monitor_edges() {
    let m = prediction_support::walking_in_place();
    let p = ModelParams::for_plane(Plane::Sagittal);
    let reduced = ReducedModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
    let full = FullModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
    let mut input = PredictionInput::default();
    input.fill_from(&m, Plane::Sagittal, m.t0_s, 1.0, 3e-3, p.sole());
    let mut rows = ReducedRows::default();
    rows.fill(&reduced, &input);
    let s0 = input.samples[0];
    let t0 = input.t0_s;
    let mut cases = 0;
    let mut causes = std::collections::BTreeSet::new();
    for stop_on_fall in [true, false] {
        let crits = [
            FallCriteria { stop_on_fall, ..Default::default() },
            FallCriteria { max_abs_inclination_rad: f64::INFINITY, stop_on_fall, ..Default::default() },
            FallCriteria { max_abs_inclination_rad: f64::NAN, stop_on_fall, ..Default::default() },
            FallCriteria { max_flight_s: 0.0, stop_on_fall, ..Default::default() },
            FallCriteria { max_abs_inclination_rad: 0.05, max_flight_s: 0.01, stop_on_fall },
        ];
        for fall in &crits {
            for (phi0, phid0) in [(0.03, 0.1), (0.28, 1.5), (-0.1, -3.0), (f64::NAN, 0.0), (0.0, f64::INFINITY)] {
                let (mut xr, _) = init_reduced(&reduced, &s0, if phi0.is_finite() { phi0 } else { 0.0 }, 0.0);
                (xr[1], xr[3]) = (phi0, phid0);
                let (mut xf, _) = init_full(&full, &s0, if phi0.is_finite() { phi0 } else { 0.0 }, 0.0);
                (xf[1], xf[3]) = (phi0, phid0);
                let label = format!("phi0 {phi0} phid0 {phid0} {fall:?}");
                for (dt_out, what) in [(3e-3, "on grid"), (2e-3, "interpolated")] {
                    let integ = Integrator::Euler { dt_s: 3e-3 };
                    let sys = reduced.system_with_rows(&input, &rows);
                    let (mut a, mut b, mut c) = (Trajectory::new(dt_out, 500), Trajectory::new(dt_out, 500), Trajectory::new(dt_out, 500));
                    let ra = predict(&sys, xr, t0, 0.8, &integ, fall, &mut a);
                    let rb = predict_without_avx(&sys, xr, t0, 0.8, &integ, fall, &mut b);
                    let mut e = Trajectory::new(dt_out, 500);
                    let re = predict_avx_only(&sys, xr, t0, 0.8, &integ, fall, &mut e);
                    let rc = reference_euler(&reduced.system(&input), xr, t0, 0.8, 3e-3, fall, &mut c);
                    let l = format!("reduced rows {what} {label}");
                    assert_bitwise(&l, "predict vs predict_without_avx", &a, &ra, &b, &rb);
                    assert_bitwise(&l, "predict vs predict_avx_only", &a, &ra, &e, &re);
                    assert_bitwise(&l, "predict vs the reference Euler loop", &a, &ra, &c, &rc);
                    causes.insert(format!("{:?}", ra.cause));
                    cases += 1;
                    let sys = full.system(&input);
                    let (mut a, mut b, mut c) = (Trajectory::new(dt_out, 500), Trajectory::new(dt_out, 500), Trajectory::new(dt_out, 500));
                    let ra = predict(&sys, xf, t0, 0.8, &integ, fall, &mut a);
                    let rb = predict_without_avx(&sys, xf, t0, 0.8, &integ, fall, &mut b);
                    let mut e = Trajectory::new(dt_out, 500);
                    let re = predict_avx_only(&sys, xf, t0, 0.8, &integ, fall, &mut e);
                    let rc = reference_euler(&sys, xf, t0, 0.8, 3e-3, fall, &mut c);
                    let l = format!("full {what} {label}");
                    assert_bitwise(&l, "predict vs predict_without_avx", &a, &ra, &b, &rb);
                    assert_bitwise(&l, "predict vs predict_avx_only", &a, &ra, &e, &re);
                    assert_bitwise(&l, "predict vs the reference Euler loop", &a, &ra, &c, &rc);
                    causes.insert(format!("{:?}", ra.cause));
                    cases += 1;
                }
            }
        }
    }
    println!("{cases} monitor edge cases bitwise equal; fall causes seen: {causes:?}");
    for c in ["None", "Inclination", "Flight", "Numerical"] {
        assert!(causes.contains(c), "cause {c} not exercised: {causes:?}");
    }
}

/// The adaptive RK23 setups of 4.3.5 through `predict` (AVX-512 or AVX where present),
/// `predict_avx_only` and `predict_without_avx`: bitwise the same trajectories and reports.
#[test]
fn rk23_with_and_without_avx_are_bitwise_equal() {
    let m = prediction_support::walking_in_place();
    let mut n = 0;
    for plane in [Plane::Sagittal, Plane::Lateral] {
        let p = ModelParams::for_plane(plane);
        let reduced = ReducedModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
        let full = FullModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
        let mut input = PredictionInput::default();
        input.fill_from(&m, plane, m.t0_s, 1.0, 1e-3, p.sole());
        let s0 = input.samples[0];
        for setup in [IntegratorSetup::Ode23Fine, IntegratorSetup::Ode23Coarse] {
            let integ = setup.integrator();
            for (phi0, phid0) in [(0.03, 0.1), (0.25, 1.0)] {
                let fall = FallCriteria::default();
                let label = format!("{plane:?} {} phi0 {phi0} phid0 {phid0}", setup.name());
                let (xr, _) = init_reduced(&reduced, &s0, phi0, phid0);
                let (mut a, mut b) = (Trajectory::new(3e-3, 400), Trajectory::new(3e-3, 400));
                let ra = predict(&reduced.system(&input), xr, input.t0_s, 0.8, &integ, &fall, &mut a);
                let rb = predict_without_avx(&reduced.system(&input), xr, input.t0_s, 0.8, &integ, &fall, &mut b);
                assert_bitwise(&format!("reduced {label}"), "predict vs predict_without_avx", &a, &ra, &b, &rb);
                let mut e = Trajectory::new(3e-3, 400);
                let re = predict_avx_only(&reduced.system(&input), xr, input.t0_s, 0.8, &integ, &fall, &mut e);
                assert_bitwise(&format!("reduced {label}"), "predict vs predict_avx_only", &a, &ra, &e, &re);
                let (xf, _) = init_full(&full, &s0, phi0, phid0);
                let (mut a, mut b) = (Trajectory::new(3e-3, 400), Trajectory::new(3e-3, 400));
                let ra = predict(&full.system(&input), xf, input.t0_s, 0.8, &integ, &fall, &mut a);
                let rb = predict_without_avx(&full.system(&input), xf, input.t0_s, 0.8, &integ, &fall, &mut b);
                assert_bitwise(&format!("full {label}"), "predict vs predict_without_avx", &a, &ra, &b, &rb);
                let mut e = Trajectory::new(3e-3, 400);
                let re = predict_avx_only(&full.system(&input), xf, input.t0_s, 0.8, &integ, &fall, &mut e);
                assert_bitwise(&format!("full {label}"), "predict vs predict_avx_only", &a, &ra, &e, &re);
                n += 2;
            }
        }
    }
    println!("{n} RK23 predictions bitwise equal with and without AVX");
}
