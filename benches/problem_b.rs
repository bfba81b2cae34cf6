//! Problem B (thesis 6.5.1) against the thesis's QNX figure (section 6.5.4 / Table 6.5: CoG
//! optimisation with three CG iterations per direction, max 3.5 ms; our target ≤ 350 µs): three
//! conjugate-gradient iterations on the section 6.5.1 example (0.8 s horizon, Δt = 4 ms,
//! reduced model, Table 6.3), from a cold start each time. Baselines in the same run: one plain
//! forward prediction of the same model over the same grid (`predict`, Euler 4 ms), with the
//! rows computed per step (the generic path) and with the rows precomputed (`ReducedRows`, the
//! faster one, the yardstick of the ≤ 8× aim), so the ratios say how many predictions one solve
//! costs.
//!
//! Also Algorithm 3 (section 6.5.2/6.5.3): the same three iterations with the footstep
//! parameter updated by Newton's method (6.80), and one call of the 50 Hz MPC core
//! (`CogMpcCore::update`, 6.81): both directions, sampling the planned motion onto the
//! horizon, Algorithm 1, warm start shifted by 20 ms, three iterations each.

#[path = "../blocks/tests/prediction_support/mod.rs"]
mod prediction_support;
mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_blocks::adaptation::{CogMpcCore, CogMpcParams, CogOptimizer, CogParams, ParamUpdate};
use gaitflow_blocks::prediction::params::Saturation;
use gaitflow_blocks::prediction::{
    FallCriteria, Integrator, ModelParams, Plane, PredictionInput, ReducedModel, ReducedRows, Trajectory, init_reduced, predict,
};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let (dt, horizon) = (0.004, 0.8);
    let motion = prediction_support::walking_in_place();
    let mut p = ModelParams::for_plane(Plane::Sagittal);
    p.saturation = Saturation::Smooth { kappa_per_nm: 0.05 };
    let model = ReducedModel::new(p.clone()).expect("params");
    let mut input = PredictionInput::default();
    input.fill_from(&motion, Plane::Sagittal, motion.t0_s, horizon, dt, p.sole());
    let (x0, _) = init_reduced(&model, &input.samples[0], 0.15, 0.35);
    let n = input.samples.len() - 1;
    let mut opt = CogOptimizer::new(CogParams { max_iterations: 3, ..CogParams::default() }, dt, n);
    let mut tr = Trajectory::<4>::new(dt, n + 1);
    let fall = FallCriteria { stop_on_fall: false, ..FallCriteria::default() };
    let mut evals = 0;
    let mut g = c.benchmark_group("problem_b");
    g.bench_function("predict_reduced_4ms", |b| {
        b.iter_custom(|k| {
            util::timed("predict", k, || {
                black_box(predict(&model.system(&input), x0, motion.t0_s, horizon, &Integrator::Euler { dt_s: dt }, &fall, &mut tr));
            })
        })
    });
    let mut rows = ReducedRows::with_capacity(n + 1);
    rows.fill(&model, &input);
    g.bench_function("predict_reduced_rows_4ms", |b| {
        b.iter_custom(|k| {
            util::timed("predict_rows", k, || {
                black_box(predict(
                    &model.system_with_rows(&input, &rows),
                    x0,
                    motion.t0_s,
                    horizon,
                    &Integrator::Euler { dt_s: dt },
                    &fall,
                    &mut tr,
                ));
            })
        })
    });
    g.bench_function("cg_3_iterations", |b| {
        b.iter_custom(|k| {
            util::timed("cg3", k, || {
                opt.u.iter_mut().for_each(|u| *u = 0.0);
                evals = black_box(opt.solve(&model, &input, &x0, None)).evaluations;
            })
        })
    });
    let mut opt_n = CogOptimizer::new(CogParams { max_iterations: 3, parameter: ParamUpdate::Newton, ..CogParams::default() }, dt, n);
    let mut evals_n = 0;
    g.bench_function("alg3_newton_3_iterations", |b| {
        b.iter_custom(|k| {
            util::timed("alg3", k, || {
                opt_n.u.iter_mut().for_each(|u| *u = 0.0);
                evals_n = black_box(opt_n.solve(&model, &input, &x0, None)).evaluations;
            })
        })
    });
    let mut mpc = CogMpcCore::new(CogMpcParams::default()).expect("params");
    let mut call = 0u64;
    let t_start = motion.t0_s;
    let mut evals_mpc = 0;
    g.bench_function("mpc_call_both_directions", |b| {
        b.iter_custom(|k| {
            util::timed("mpc", k, || {
                // 10 consecutive 50 Hz calls (warm started), then from the start again (cold).
                let t0 = t_start + 0.02 * (call % 10) as f64;
                call += 1;
                let (c, _) = mpc.update(&motion, t0, [-0.15, 0.0], [-0.35, 0.0], [0.0; 4]);
                evals_mpc = black_box(c).evaluations[0] + c.evaluations[1];
            })
        })
    });
    g.finish();
    let (base, cg) = (util::mean_ns("predict"), util::mean_ns("cg3"));
    let base_rows = util::mean_ns("predict_rows");
    let (alg3, mpc_ns) = (util::mean_ns("alg3"), util::mean_ns("mpc"));
    println!("Problem B, 0.8 s horizon at 4 ms ({n} steps), one direction:");
    println!("  forward prediction (baseline): {:8.2} us", base / 1e3);
    println!("  forward prediction, rows precomputed (baseline of the <= 8x aim): {:8.2} us", base_rows / 1e3);
    println!(
        "  3 CG iterations ({evals} evaluations): {:8.2} us = {:.1}x the prediction = {:.1}x the rows-precomputed prediction; per direction, thesis max 3500 us, target <= 350 us",
        cg / 1e3,
        cg / base,
        cg / base_rows
    );
    println!(
        "  Algorithm 3, Newton p (6.80), 3 iterations ({evals_n} evaluations): {:8.2} us = {:.1}x the prediction, {:.2}x the p-fixed solve",
        alg3 / 1e3,
        alg3 / base,
        alg3 / cg
    );
    println!(
        "  MPC call, both directions (sampling + Alg. 1 + warm start + 3 iterations each, {evals_mpc} evaluations): {:8.2} us = {:.1}x the prediction; per direction {:.2} us (thesis max 3500 us, target <= 350 us)",
        mpc_ns / 1e3,
        mpc_ns / base,
        mpc_ns / 2e3
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
