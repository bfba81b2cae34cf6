//! Analytic gradients of the planar prediction models (thesis 4.4.3, (4.42)–(4.55), Appendix
//! B; `prediction::gradient`) against central finite differences — the issue's check "every
//! analytic gradient equals central finite differences to a relative 1e-6 at random states away
//! from contact switches".
//!
//! - Property tests (proptest, deterministic seed) for the reduced (4.24) and the full (4.19)
//!   model in both planes (sagittal and lateral parameters, hard and smooth (4.45)
//!   saturation): the state gradient (4.42)–(4.48), the CoG gradients (4.49)–(4.51) and the foot
//!   columns behind the footstep gradient (4.52), at random input samples and states with
//!   contacts pressed 0–8 mm.
//! - Whole predictions: the Euler sensitivity (4.53)–(4.55) of `euler_sensitivity` against
//!   central differences of whole `predict` runs (Euler 3 ms, 1.2 s, walking in place) with
//!   respect to the initial state, the swing-foot set points `ΔL` (through the quintic
//!   modification polynomials, Figure 4.19) and CoG jerk inputs (4.40).
//!
//! Error measure (stated by the issue as "relative 1e-6"): per Jacobian column `i`,
//! `‖J_analytic[:, i] − J_fd[:, i]‖₂ / max(‖J_fd[:, i]‖₂, floor)` with `floor = 1e-2` (units of
//! the column) for the model Jacobians and `1e-3` for the sensitivities; `J_fd` is the
//! fourth-order central difference `(8 (f(+h) − f(−h)) − (f(+2h) − f(−2h))) / (12 h)`.
//! A sample is rejected (and counted) when a contact opens or closes within `±2h` of any
//! direction (contact mask differs), or when the stencils at `h` and `h/2` disagree (another
//! non-smooth point inside the step: the hard saturation's corner, a force sign in the full
//! model's moment measurement).
//!
//! `cargo test -p gaitflow-blocks --test prediction_gradients -- --nocapture` prints the
//! worst errors and the rejection counts.

mod common;
mod prediction_support;

use gaitflow_blocks::prediction::gradient::{
    Differentiable, INPUT_DIRS, SwingTangent, apply_swing_planar, cog_input_tangent, euler_sensitivity, euler_transition, input_col,
};
use gaitflow_blocks::prediction::modification::{CogInput, CogInputKind, CogTrajectory, SwingSchedule};
use gaitflow_blocks::prediction::{
    FallCriteria, FullModel, Integrator, ModelParams, PlanarKin, PlanarSample, Plane, PredictionInput, ReducedModel, Saturation,
    Trajectory, init_full, init_reduced, predict,
};
use gaitflow_blocks::signals::Kin1;
use nalgebra::{DMatrix, SMatrix, SVector};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestCaseError, TestRng, TestRunner};
use std::cell::Cell;

#[global_allocator]
static A: common::Counting = common::Counting;

const TOL: f64 = 1e-6;

fn runner(cases: u32) -> TestRunner {
    TestRunner::new_with_rng(
        Config { cases, failure_persistence: None, max_global_rejects: 100_000, ..Config::default() },
        TestRng::deterministic_rng(RngAlgorithm::ChaCha),
    )
}

/// A random input sample from 30 numbers in [-1, 1]: body around 0.92 m, feet within ±0.15 m
/// and 0–2 cm above the ground, velocities and accelerations of walking, asymmetric moment
/// limits.
fn sample_from(u: &[f64]) -> PlanarSample {
    let kin = |u: &[f64], x: f64, z: f64, zs: f64| PlanarKin {
        x: x * u[0],
        z: z + zs * u[1],
        xd: 0.4 * u[2],
        zd: 0.1 * u[3],
        xdd: 2.0 * u[4],
        zdd: 1.0 * u[5],
    };
    let r = 0.5 + 0.5 * u[19];
    PlanarSample {
        body: kin(&u[0..6], 0.08, 0.92, 0.05),
        feet: [kin(&u[6..12], 0.15, 0.01, 0.01), kin(&u[12..18], 0.15, 0.01, 0.01)],
        rho: [r, 1.0 - r],
        t_id_nm: 30.0 * u[20],
        t_min_nm: -60.0 - 40.0 * u[21].abs(),
        t_max_nm: 60.0 + 40.0 * u[22].abs(),
        phi_d_rad: 0.02 * u[23],
        contact: [true, true],
        ..Default::default()
    }
}

/// The sample with input direction `col` ([`input_col`]) moved by `delta`.
fn perturbed(s: &PlanarSample, col: usize, delta: f64) -> PlanarSample {
    let mut o = *s;
    let k = match col / 3 {
        0 => &mut o.body,
        j => &mut o.feet[j - 1],
    };
    match col % 3 {
        0 => k.x += delta,
        1 => k.xd += delta,
        _ => k.xdd += delta,
    }
    o
}

/// Fourth-order central difference of `f` along one direction, `None` if the contact mask
/// changes within the stencil.
fn fd4<const N: usize>(f: &dyn Fn(f64) -> (SVector<f64, N>, u32), h: f64, mask: u32) -> Option<SVector<f64, N>> {
    let mut v = [SVector::<f64, N>::zeros(); 4];
    for (i, d) in [h, -h, 2.0 * h, -2.0 * h].into_iter().enumerate() {
        let (y, m) = f(d);
        if m != mask {
            return None;
        }
        v[i] = y;
    }
    Some(((v[0] - v[1]) * 8.0 - (v[2] - v[3])) / (12.0 * h))
}

#[derive(Default, Clone, Copy)]
struct Stats {
    cases: usize,
    rejected_switch: usize,
    rejected_kink: usize,
    worst_state: f64,
    worst_input: f64,
}

/// Compares the analytic Jacobian of `model` at `(s, x)` with central differences; returns the
/// worst column errors (state, input) or why the sample was rejected.
fn check<const N: usize, M: Differentiable<N>>(
    model: &M,
    s: &PlanarSample,
    x: &SVector<f64, N>,
    hs: &[f64; N],
) -> Result<(f64, f64), &'static str> {
    let (f, mask, j) = model.rhs_jacobian(s, x);
    let (f_ref, mask_ref) = model.rhs(s, x);
    assert!(f == f_ref && mask == mask_ref, "rhs_jacobian value {f:?}/{mask} differs from rhs {f_ref:?}/{mask_ref}");
    if mask == 0 {
        return Err("switch");
    }
    let col_err = |a: SVector<f64, N>, b: SVector<f64, N>| (a - b).norm() / b.norm().max(1e-2);
    let mut worst = (0.0f64, 0.0f64);
    for i in 0..N {
        let g = |d: f64| {
            let mut y = *x;
            y[i] += d;
            model.rhs(s, &y)
        };
        let (Some(a), Some(b)) = (fd4(&g, hs[i], mask), fd4(&g, 0.5 * hs[i], mask)) else { return Err("switch") };
        if col_err(b, a) > 0.1 * TOL {
            return Err("kink");
        }
        worst.0 = worst.0.max(col_err(j.state.column(i).into_owned(), a));
    }
    for col in 0..INPUT_DIRS {
        let h = if col % 3 == 2 { 1e-3 } else { 1e-4 };
        let g = |d: f64| model.rhs(&perturbed(s, col, d), x);
        let (Some(a), Some(b)) = (fd4(&g, h, mask), fd4(&g, 0.5 * h, mask)) else { return Err("switch") };
        if col_err(b, a) > 0.1 * TOL {
            return Err("kink");
        }
        worst.1 = worst.1.max(col_err(j.input.column(col).into_owned(), a));
    }
    Ok(worst)
}

fn params(plane: Plane, smooth: bool) -> ModelParams {
    let saturation = if smooth { Saturation::Smooth { kappa_per_nm: 0.03 } } else { Saturation::Hard };
    ModelParams { saturation, ..ModelParams::for_plane(plane) }
}

/// Runs the property test for one model kind over both planes and both saturations.
#[allow(clippy::type_complexity)]
fn property<const N: usize, M: Differentiable<N>>(
    name: &str,
    make: &dyn Fn(ModelParams) -> M,
    state: &dyn Fn(&M, &PlanarSample, &[f64]) -> SVector<f64, N>,
    hs: [f64; N],
) {
    for plane in [Plane::Sagittal, Plane::Lateral] {
        for smooth in [false, true] {
            let model = make(params(plane, smooth));
            let stats = Cell::new(Stats::default());
            runner(120)
                .run(&proptest::collection::vec(-1.0f64..1.0, 36), |u| {
                    let s = sample_from(&u);
                    let x = state(&model, &s, &u[24..]);
                    let mut st = stats.get();
                    let r = check(&model, &s, &x, &hs);
                    match r {
                        Err("switch") => st.rejected_switch += 1,
                        Err(_) => st.rejected_kink += 1,
                        Ok((es, ei)) => {
                            st.cases += 1;
                            st.worst_state = st.worst_state.max(es);
                            st.worst_input = st.worst_input.max(ei);
                        }
                    }
                    stats.set(st);
                    let (es, ei) = r.unwrap_or((0.0, 0.0));
                    prop_assert!(
                        es <= TOL && ei <= TOL,
                        "{name} {plane:?} smooth {smooth}: state err {es:.3e}, input err {ei:.3e} at {s:?}, {x:?}"
                    );
                    if r.is_err() {
                        return Err(TestCaseError::reject("contact switch or kink within the FD step"));
                    }
                    Ok(())
                })
                .unwrap_or_else(|e| panic!("{e}"));
            let st = stats.get();
            println!(
                "{name} {plane:?} {}: {} samples, worst column error state {:.2e}, input (CoG/foot) {:.2e}; rejected {} (contact switch within ±2h), {} (other kink)",
                if smooth { "smooth (4.45)" } else { "hard sat." },
                st.cases,
                st.worst_state,
                st.worst_input,
                st.rejected_switch,
                st.rejected_kink
            );
            assert!(st.cases >= 100, "{} accepted samples", st.cases);
        }
    }
}

/// Reduced model (4.24): state gradient (4.42)–(4.48), CoG (4.49)–(4.51) and foot columns
/// (4.52) vs central differences, relative 1e-6.
#[test]
fn reduced_model_gradients_match_finite_differences() {
    property::<4, ReducedModel>(
        "reduced",
        &|p| ReducedModel::new(p).unwrap_or_else(|e| panic!("{e}")),
        &|m, s, u| {
            let phi = 0.15 * u[0];
            let c = (0..2).map(|i| m.contact_offset(s, i, phi)).fold(f64::INFINITY, f64::min);
            SVector::<f64, 4>::new(-c - 0.004 * (1.0 + u[1]), phi, 0.05 * u[2], 0.6 * u[3])
        },
        [1e-5, 1e-4, 1e-4, 1e-4],
    );
}

/// Full model (4.19) with toe/heel contacts and the foot-angle control: the same check over
/// the six states and the nine input directions.
#[test]
fn full_model_gradients_match_finite_differences() {
    property::<6, FullModel>(
        "full",
        &|p| FullModel::new(p).unwrap_or_else(|e| panic!("{e}")),
        &|m, s, u| {
            let phi = 0.15 * u[0];
            let alpha = [0.08 * u[4], 0.08 * u[5]];
            let c = (0..4).map(|i| m.contact_offset(s, i, phi, alpha)).fold(f64::INFINITY, f64::min);
            SVector::<f64, 6>::from([-c - 0.004 * (1.0 + u[1]), phi, 0.05 * u[2], 0.6 * u[3], alpha[0], alpha[1]])
        },
        [1e-5, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4],
    );
}

/// The smooth saturation (4.45): value and slope against central differences, limits
/// approached, and the hard one's slope 1 inside / 0 outside.
#[test]
fn smooth_saturation_slope() {
    let sat = Saturation::Smooth { kappa_per_nm: 0.03 };
    let (lo, hi) = (-120.0, 60.0);
    let mut worst = 0.0f64;
    for i in -40..=40 {
        let u = 10.0 * f64::from(i);
        let (v, d) = sat.eval(u, lo, hi);
        let h = 1e-3;
        let fd = (8.0 * (sat.apply(u + h, lo, hi) - sat.apply(u - h, lo, hi))
            - (sat.apply(u + 2.0 * h, lo, hi) - sat.apply(u - 2.0 * h, lo, hi)))
            / (12.0 * h);
        worst = worst.max((d - fd).abs() / d.abs().max(1e-6));
        assert!(v > lo && v < hi, "{u} -> {v}");
    }
    let (c, dc) = sat.eval(-30.0, lo, hi);
    println!(
        "smooth saturation (kappa 0.03 /Nm, [-120, 60] N m): value at the centre {c}, slope there {dc:.4} (= kappa (Tmax - Tmin)/pi = {:.4}); sat(400) = {:.2}; worst slope error {worst:.2e}",
        0.03 * 180.0 / std::f64::consts::PI,
        sat.apply(400.0, lo, hi)
    );
    assert!(worst < 1e-8, "{worst}");
    assert_eq!(c, -30.0);
    assert_eq!(Saturation::Hard.eval(10.0, lo, hi), (10.0, 1.0));
    assert_eq!(Saturation::Hard.eval(100.0, lo, hi), (60.0, 0.0));
    let p: ModelParams = serde_json::from_str(r#"{"saturation": {"Smooth": {"kappa_per_nm": 0.05}}}"#).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(p.saturation, Saturation::Smooth { kappa_per_nm: 0.05 });
    assert!(ModelParams { saturation: Saturation::Smooth { kappa_per_nm: -1.0 }, ..ModelParams::default() }.validate().is_err());
}

// ---------------------------------------------------------------------------------------------
// Whole predictions: Euler sensitivity (4.55)
// ---------------------------------------------------------------------------------------------

const DT: f64 = 3e-3;
/// Past the first touch-down (+0.8 s) into the second swing (+0.96 s on).
const HORIZON: f64 = 1.2;

fn no_stop() -> FallCriteria {
    FallCriteria { stop_on_fall: false, ..FallCriteria::default() }
}

/// The states of an Euler `predict` run on the 3 ms grid and the contact mask at each.
fn euler_run<const N: usize, M: Differentiable<N>, S: gaitflow_blocks::prediction::OdeSystem<N>>(
    model: &M,
    sys: &S,
    input: &PredictionInput,
    x0: SVector<f64, N>,
) -> (Vec<SVector<f64, N>>, Vec<u32>) {
    let mut tr = Trajectory::<N>::new(DT, 500);
    predict(sys, x0, input.t0_s, HORIZON, &Integrator::Euler { dt_s: DT }, &no_stop(), &mut tr);
    let masks = tr.states.iter().enumerate().map(|(k, y)| input.with(tr.time(k), |s| model.rhs(s, y).1)).collect();
    (tr.states, masks)
}

fn col_err_d(a: &DMatrix<f64>, b: &DMatrix<f64>, floor: f64) -> f64 {
    (0..a.ncols()).map(|i| (a.column(i) - b.column(i)).norm() / b.column(i).norm().max(floor)).fold(0.0, f64::max)
}

/// Sensitivity of the state at the last full grid step (index `k_end`) wrt `P` parameters by
/// `euler_sensitivity`, and by central differences of `predict` runs of `run(p)`.
struct SensCase {
    analytic: DMatrix<f64>,
    fd: DMatrix<f64>,
}

/// Drives one sensitivity check: `analytic()` returns the states and `∂z_k/∂p` along the run,
/// `run(i, d)` the states and masks of a `predict` run with parameter `i` moved by `d`.
#[allow(clippy::type_complexity)]
fn sens_case<const N: usize>(
    nominal: &(Vec<SVector<f64, N>>, Vec<u32>),
    analytic: &[DMatrix<f64>],
    analytic_states: &[SVector<f64, N>],
    p: usize,
    hs: &[f64],
    run: &dyn Fn(usize, f64) -> (Vec<SVector<f64, N>>, Vec<u32>),
) -> Option<SensCase> {
    // The sensitivity function integrates exactly as predict: bit-identical states.
    let k_end = nominal.0.len() - 1;
    assert_eq!(&analytic_states[..=k_end], &nominal.0[..], "states differ from predict");
    let mut fd = DMatrix::<f64>::zeros(N, p);
    for (i, &h) in hs.iter().enumerate().take(p) {
        let mut v = Vec::new();
        for d in [h, -h, 2.0 * h, -2.0 * h] {
            let (st, masks) = run(i, d);
            if masks != nominal.1 {
                return None;
            }
            v.push(st[k_end]);
        }
        let col = ((v[0] - v[1]) * 8.0 - (v[2] - v[3])) / (12.0 * h);
        fd.set_column(i, &col);
    }
    Some(SensCase { analytic: analytic[k_end].clone(), fd })
}

/// `euler_sensitivity` collecting states and sensitivities at every step.
#[allow(clippy::type_complexity)]
fn collect<const N: usize, const P: usize, M: Differentiable<N>>(
    model: &M,
    input: &PredictionInput,
    x0: SVector<f64, N>,
    s0: SMatrix<f64, N, P>,
    tangent: &dyn Fn(f64, &mut SMatrix<f64, INPUT_DIRS, P>),
) -> (Vec<SVector<f64, N>>, Vec<DMatrix<f64>>) {
    let mut states = Vec::new();
    let mut sens = Vec::new();
    let r = euler_sensitivity(
        model,
        input,
        x0,
        s0,
        input.t0_s,
        HORIZON,
        DT,
        |t, _, b| tangent(t, b),
        |_, y, s| {
            states.push(*y);
            sens.push(DMatrix::from_column_slice(N, P, s.as_slice()));
        },
    );
    assert!(!r.fault && r.steps == 400, "{r:?}");
    (states, sens)
}

fn walking_input(plane: Plane) -> (PredictionInput, SwingSchedule) {
    let m = prediction_support::walking_in_place();
    let mut input = PredictionInput::default();
    input.fill_from(&m, plane, m.t0_s, HORIZON, DT, ModelParams::for_plane(plane).sole());
    (input, SwingSchedule::from_phases(m.phases()))
}

/// (4.55) through whole 1.2 s Euler predictions (3 ms, walking in place, smooth saturation),
/// reduced and full model, both planes: `∂z/∂z_0` (the transition matrix, also checked as the
/// product of the per-step `euler_transition`s), `∂z/∂ΔL` for the two swings of the horizon
/// (Figure 4.19's polynomials, swing gradient (4.52) + (4.53)) and `∂z/∂u_k` for three CoG
/// jerk inputs (4.40) of 40 ms, all against central differences of `predict` runs.
#[test]
fn euler_sensitivity_matches_finite_differences_of_predictions() {
    let mut runs = 0;
    let cog_k = [2usize, 6, 10];
    let cog_dt = 0.04;
    for plane in [Plane::Sagittal, Plane::Lateral] {
        let p = params(plane, true);
        let comp = plane.horizontal_index();
        let (base, schedule) = walking_input(plane);
        assert!(schedule.windows().len() >= 2, "{:?}", schedule.windows());
        println!("{plane:?}: t0 {} windows {:?}", base.t0_s, schedule.windows());
        let set_points = [[0.03, -0.02], [-0.02, 0.03]];
        let swing = SwingTangent { schedule, set_points: 2, component: comp };
        let modified = |sp: [[f64; 2]; 2], u: [f64; 3]| {
            let mut input = base.clone();
            apply_swing_planar(&mut input, &schedule, &sp, &[[0.0; 2]; 2], comp);
            let mut jerk = [0.0; 12];
            for (k, v) in cog_k.iter().zip(u) {
                jerk[*k] = v;
            }
            let mut cog = CogTrajectory::default();
            cog.set(&CogInput { kind: CogInputKind::Jerk, t0_s: base.t0_s, dt_s: cog_dt, u: &jerk, initial: Kin1::default() }, "x")
                .unwrap_or_else(|e| panic!("{e}"));
            for (i, s) in input.samples.iter_mut().enumerate() {
                let o = cog.eval(base.t0_s + DT * i as f64);
                s.body.x += o.p;
                s.body.xd += o.v;
                s.body.xdd += o.a;
            }
            input
        };
        let u0 = [20.0, -30.0, 10.0];
        let nominal_input = modified(set_points, u0);
        let tangent_all = |t: f64, b: &mut SMatrix<f64, INPUT_DIRS, 5>| {
            let mut sw = SMatrix::<f64, INPUT_DIRS, 2>::zeros();
            swing.fill(t, &mut sw);
            for r in 0..INPUT_DIRS {
                b[(r, 0)] = sw[(r, 0)];
                b[(r, 1)] = sw[(r, 1)];
            }
            for (j, k) in cog_k.iter().enumerate() {
                let d = cog_input_tangent(CogInputKind::Jerk, base.t0_s, cog_dt, *k, t);
                b[(input_col(0, 0), 2 + j)] = d.p;
                b[(input_col(0, 1), 2 + j)] = d.v;
                b[(input_col(0, 2), 2 + j)] = d.a;
            }
        };
        let param_input = |i: usize, d: f64| {
            let mut sp = set_points;
            let mut u = u0;
            if i < 2 {
                sp[i][comp] += d;
            } else {
                u[i - 2] += d;
            }
            modified(sp, u)
        };
        let hs_param = [1e-6, 1e-6, 0.01, 0.01, 0.01];
        // Initial inclinations tried in turn until no contact switch of the nominal run moves
        // by a step within the FD stencil (a touch-down's force jumps by its damping part).
        let starts = [(0.03, 0.1), (0.02, -0.1), (-0.03, 0.05), (0.01, 0.2), (0.04, 0.0)];
        let (mut red_ok, mut full_ok) = ([false; 2], [false; 2]);
        for (attempt, &(phi0, phid0)) in starts.iter().enumerate() {
            if !(red_ok[0] && red_ok[1]) {
                // Reduced model.
                let model = ReducedModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
                let (x0, _) = init_reduced(&model, &nominal_input.samples[0], phi0, phid0);
                let nominal = euler_run(&model, &model.system(&nominal_input), &nominal_input, x0);
                let (st, s_x0) = collect::<4, 4, _>(&model, &nominal_input, x0, SMatrix::identity(), &|_, _| {});
                let hs_x = [1e-6, 1e-5, 1e-4, 1e-4];
                let c1 = sens_case(&nominal, &s_x0, &st, 4, &hs_x, &|i, d| {
                    let mut y = x0;
                    y[i] += d;
                    euler_run(&model, &model.system(&nominal_input), &nominal_input, y)
                });
                let (st2, s_p) = collect::<4, 5, _>(&model, &nominal_input, x0, SMatrix::zeros(), &tangent_all);
                let c2 = sens_case(&nominal, &s_p, &st2, 5, &hs_param, &|i, d| {
                    let inp = param_input(i, d);
                    euler_run(&model, &model.system(&inp), &inp, x0)
                });
                // The transition matrix as the product of the per-step matrices (4.54).
                let mut phi_prod = SMatrix::<f64, 4, 4>::identity();
                for (k, y) in st.iter().enumerate().take(st.len() - 1) {
                    let t = nominal_input.t0_s + DT * k as f64;
                    let (_, _, j) = nominal_input.with(t, |s| model.jacobian(s, y));
                    let hk = (nominal_input.t0_s + DT * (k + 1) as f64).min(nominal_input.t0_s + HORIZON) - t;
                    phi_prod = euler_transition(&j, hk) * phi_prod;
                }
                let name = format!("reduced {plane:?} (phi0 {phi0}, phid0 {phid0}, start {})", attempt + 1);
                report(&name, c1, c2, &mut red_ok, &mut runs);
                let last = DMatrix::from_column_slice(4, 4, phi_prod.as_slice());
                let s_last = s_x0.last().cloned().unwrap_or_else(|| DMatrix::zeros(4, 4));
                let e = col_err_d(&s_last, &last, 1e-3);
                println!("  reduced {plane:?}: product of the per-step transitions vs the propagated dz/dz0 at the end: {e:.2e}");
                assert!(e < 1e-12, "{e}");
            }
            if !(full_ok[0] && full_ok[1]) {
                // Full model.
                let model = FullModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
                let (x0, _) = init_full(&model, &nominal_input.samples[0], phi0, phid0);
                let nominal = euler_run(&model, &model.system(&nominal_input), &nominal_input, x0);
                let (st, s_x0) = collect::<6, 6, _>(&model, &nominal_input, x0, SMatrix::identity(), &|_, _| {});
                let hs_x = [1e-6, 1e-5, 1e-4, 1e-4, 1e-5, 1e-5];
                let c1 = sens_case(&nominal, &s_x0, &st, 6, &hs_x, &|i, d| {
                    let mut y = x0;
                    y[i] += d;
                    euler_run(&model, &model.system(&nominal_input), &nominal_input, y)
                });
                let (st2, s_p) = collect::<6, 5, _>(&model, &nominal_input, x0, SMatrix::zeros(), &tangent_all);
                let c2 = sens_case(&nominal, &s_p, &st2, 5, &hs_param, &|i, d| {
                    let inp = param_input(i, d);
                    euler_run(&model, &model.system(&inp), &inp, x0)
                });
                let name = format!("full {plane:?} (phi0 {phi0}, phid0 {phid0}, start {})", attempt + 1);
                report(&name, c1, c2, &mut full_ok, &mut runs);
            }
        }
        assert!(red_ok == [true; 2] && full_ok == [true; 2], "{plane:?}: every start was rejected: reduced {red_ok:?}, full {full_ok:?}");
    }
    assert_eq!(runs, 8);
}

fn report(name: &str, c1: Option<SensCase>, c2: Option<SensCase>, ok: &mut [bool; 2], runs: &mut usize) {
    for (i, (what, c)) in [("dz/dz0", c1), ("dz/d[dL1, dL2, u_2, u_6, u_10]", c2)].into_iter().enumerate() {
        if ok[i] {
            continue;
        }
        let Some(c) = c else {
            println!("  {name} {what}: rejected (contact sequence changed within the FD step)");
            continue;
        };
        ok[i] = true;
        *runs += 1;
        let e = col_err_d(&c.analytic, &c.fd, 1e-3);
        println!(
            "  {name} {what} at +1.2 s: worst column error {e:.2e}; analytic dphi/dp = {:.5?}",
            c.analytic.row(1).iter().collect::<Vec<_>>()
        );
        assert!(e < TOL, "{name} {what}: {e:.3e}\nanalytic {}\nfd {}", c.analytic, c.fd);
    }
}

/// Jacobians and the Euler sensitivity (with the swing-foot and CoG-input tangents) allocate
/// nothing (fixed-size matrices on the stack: no allocation per call).
#[test]
fn gradients_allocate_nothing() {
    let (input, schedule) = walking_input(Plane::Sagittal);
    let p = params(Plane::Sagittal, true);
    let reduced = ReducedModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
    let full = FullModel::new(p).unwrap_or_else(|e| panic!("{e}"));
    let (xr, _) = init_reduced(&reduced, &input.samples[0], 0.03, 0.1);
    let (xf, _) = init_full(&full, &input.samples[0], 0.03, 0.1);
    let swing = SwingTangent { schedule, set_points: 2, component: 0 };
    let tangent = |t: f64, _: &PlanarSample, b: &mut SMatrix<f64, INPUT_DIRS, 3>| {
        swing.fill(t, b);
        let d = cog_input_tangent(CogInputKind::Jerk, input.t0_s, 0.04, 3, t);
        b[(input_col(0, 0), 2)] = d.p;
        b[(input_col(0, 1), 2)] = d.v;
        b[(input_col(0, 2), 2)] = d.a;
    };
    let before = common::allocations();
    let mut checksum = 0.0;
    for s in &input.samples {
        checksum += reduced.jacobian(s, &xr).2.state[(3, 1)] + full.jacobian(s, &xf).2.state[(3, 1)];
    }
    let r = euler_sensitivity(&reduced, &input, xr, SMatrix::<f64, 4, 3>::zeros(), input.t0_s, HORIZON, DT, tangent, |_, _, s| {
        checksum += s[(1, 0)]
    });
    let f = euler_sensitivity(&full, &input, xf, SMatrix::<f64, 6, 3>::zeros(), input.t0_s, HORIZON, DT, tangent, |_, _, s| {
        checksum += s[(1, 0)]
    });
    let n = common::allocations() - before;
    println!(
        "gradients: {n} allocations for {} Jacobians of each model and two 1.2 s sensitivity runs (checksum {checksum:.6})",
        input.samples.len()
    );
    assert!(!r.fault && !f.fault && checksum.is_finite());
    assert_eq!(n, 0);
}
