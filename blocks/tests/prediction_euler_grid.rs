//! The index-based explicit-Euler path of `predict` (issue 5, performance): when the Euler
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
//! `cargo test -p gaitflow-blocks --test prediction_euler_grid -- --nocapture` prints counts.

mod prediction_support;

use gaitflow_blocks::prediction::{
    FallCriteria, FullModel, Integrator, Lipm, LipmVariant, ModelParams, OdeSystem, Plane, PredictionInput, PredictionReport, ReducedModel,
    ReducedRows, Trajectory, init_full, init_reduced, predict,
};
use nalgebra::SVector;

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
            input.fill_from(&m, plane, m.t0_s, 1.2, dt, p.foot_length_m);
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
    input.fill_from(&m, Plane::Sagittal, m.t0_s, 1.0, 3e-3, p.foot_length_m);
    assert!(input.grid().unwrap().euler_offset(input.t0_s + 1e-3, 3e-3).is_none());
    assert!(input.grid().unwrap().euler_offset(input.t0_s + 7.0 * 3e-3, 3e-3) == Some(7));
    println!(
        "{} prediction pairs ({} on the index-based path), {} states: {} bitwise equal, worst relative difference {:.2e}",
        tally.runs, tally.fast, tally.states, tally.bitwise, tally.worst_rel
    );
    assert!(tally.fast >= tally.runs - 4, "the fast path must be taken on the grid: {} of {}", tally.fast, tally.runs);
}
