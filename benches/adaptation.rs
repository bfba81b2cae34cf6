//! Trajectory adaptation of thesis chapter 6, Problem A "both directions" (Table 6.5 "Adapt
//! total": avg 1000 µs, max 2500 µs on the QNX computer; target here ≤ 200 µs): one call of
//! `FootstepOptimizerCore::update` — initial integration to t1 and the Newton solve in x and
//! y (decoupled, reduced model, Euler 3 ms), inclination compensation — on a walking-in-place
//! motion after a push from behind. Baseline in the same run: one shooting evaluation (one
//! integration of the reduced model over [t1, t2]), so the ratio is the cost in evaluations.
//! Also the coupled 2-D problem on the spatial model (6.4.2) with Newton (Hessian (6.24)) and
//! with BFGS, beside one spatial shooting evaluation.

#[path = "../blocks/tests/prediction_support/mod.rs"]
mod prediction_support;
mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_blocks::adaptation::footstep::{PlanarFootstep, ProblemAParams, StepWindows};
use gaitflow_blocks::adaptation::optimizer::{FootstepOptimizerCore, OptimizerParams, ProblemAMode};
use gaitflow_blocks::prediction::Plane;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let motion = prediction_support::walking_in_place();
    let t0 = motion.t0_s + 0.6;
    // Pushed from behind (stabilisation convention: forward = φx < 0), as the Problem A test.
    let (incl, rate) = ([-0.02, 0.0], [-0.3, 0.0]);
    let mut core = FootstepOptimizerCore::new(OptimizerParams::default()).expect("params");
    let w = StepWindows::find(&motion, t0).expect("swing");
    let mut one = PlanarFootstep::new(Plane::Sagittal, ProblemAParams::default()).expect("params");
    one.setup(&motion, &w, t0, 0.02, 0.3).expect("setup");
    let probe = core.update(&motion, t0, incl, rate);
    let evals = probe.evaluations[0] + probe.evaluations[1];
    let coupled = |mode| FootstepOptimizerCore::new(OptimizerParams { mode, ..Default::default() }).expect("params");
    let (mut newton, mut bfgs) = (coupled(ProblemAMode::Coupled), coupled(ProblemAMode::CoupledBfgs));
    let (pn, pb) = (newton.update(&motion, t0, incl, rate), bfgs.update(&motion, t0, incl, rate));
    let mut spatial_one = coupled(ProblemAMode::Coupled);
    let _ = spatial_one.update(&motion, t0, incl, rate);
    // The first call of a step samples the step's new planned motion onto the grid and builds
    // the shooting horizon, which the step's later calls reuse: alternating between the
    // motions of two consecutive steps makes every call a first one.
    let walks: Vec<_> = prediction_support::walking_motions(0.0, 5.0)
        .into_iter()
        .filter(|(k, _)| *k == gaitflow_blocks::signals::StepKind::Walk)
        .map(|(_, m)| m)
        .collect();
    let next = walks.get(4).cloned().unwrap_or_else(|| motion.clone());
    let t0_next = next.t0_s + 0.6;
    let mut alternating = FootstepOptimizerCore::new(OptimizerParams::default()).expect("params");
    let other_step = next.t0_s != motion.t0_s && {
        let m = alternating.update(&next, t0_next, incl, rate);
        m.valid && !m.fault
    };

    // Instruction counts (load-independent): `ADAPTATION_INSTR=KEY:N` runs case KEY N times
    // and exits; run the binary under `valgrind --tool=callgrind` with a benchmark filter that
    // matches nothing (`--bench none`), once with N and once with 0: the difference of the
    // totals over N is the count per call. Cases: `adapt` (one `update`, both directions, as
    // `problem_a_both_directions`), `eval` (one shooting evaluation), `first` (alternating
    // steps, as `problem_a_first_call_of_a_step`).
    if let Some((key, n)) = std::env::var("ADAPTATION_INSTR").ok().and_then(|v| {
        let (k, n) = v.split_once(':')?;
        Some((k.to_string(), n.parse::<u64>().ok()?))
    }) {
        let mut flip = false;
        for _ in 0..n {
            match key.as_str() {
                "adapt" => {
                    black_box(core.update(black_box(&motion), t0, incl, rate));
                }
                "eval" => {
                    black_box(one.cost(black_box(0.03)));
                }
                "first" => {
                    flip = !flip;
                    black_box(if flip {
                        alternating.update(&motion, t0, incl, rate)
                    } else {
                        alternating.update(&next, t0_next, incl, rate)
                    });
                }
                other => panic!("ADAPTATION_INSTR: unknown case {other}"),
            }
        }
        println!("ADAPTATION_INSTR: {key} x {n}");
        std::process::exit(0);
    }
    let mut g = c.benchmark_group("adaptation");
    g.bench_function("one_evaluation", |b| {
        b.iter_custom(|n| {
            util::timed("eval", n, || {
                black_box(one.cost(black_box(0.03)));
            })
        })
    });
    g.bench_function("problem_a_both_directions", |b| {
        b.iter_custom(|n| {
            util::timed("adapt", n, || {
                black_box(core.update(&motion, t0, incl, rate));
            })
        })
    });
    let mut flip = false;
    g.bench_function("problem_a_first_call_of_a_step", |b| {
        b.iter_custom(|n| {
            util::timed("adapt_first", n, || {
                flip = !flip;
                black_box(if flip { alternating.update(&motion, t0, incl, rate) } else { alternating.update(&next, t0_next, incl, rate) });
            })
        })
    });
    g.bench_function("one_spatial_evaluation", |b| {
        b.iter_custom(|n| {
            util::timed("eval_s", n, || {
                black_box(spatial_one.spatial().cost(black_box(&[0.03, 0.0])));
            })
        })
    });
    g.bench_function("problem_a_coupled_newton", |b| {
        b.iter_custom(|n| {
            util::timed("coupled_n", n, || {
                black_box(newton.update(&motion, t0, incl, rate));
            })
        })
    });
    g.bench_function("problem_a_coupled_bfgs", |b| {
        b.iter_custom(|n| {
            util::timed("coupled_b", n, || {
                black_box(bfgs.update(&motion, t0, incl, rate));
            })
        })
    });
    g.finish();
    let (e, a) = (util::mean_ns("eval"), util::mean_ns("adapt"));
    let (es, cn, cb) = (util::mean_ns("eval_s"), util::mean_ns("coupled_n"), util::mean_ns("coupled_b"));
    println!("Problem A (walking in place, pushed):");
    println!(
        "  one shooting evaluation (reduced model, [t1, t2] = 0.8 s, Euler 3 ms): {:.1} us (baseline; thesis: ~150 us per evaluation, 6.4.2)",
        e / 1e3
    );
    println!(
        "  both directions (Adapt total): {:.1} us = {:.1}x one evaluation, {evals} evaluations (x: {}, y: {}); thesis avg 1000 us, max 2500 us; target <= 200 us",
        a / 1e3,
        a / e,
        probe.evaluations[0],
        probe.evaluations[1]
    );
    if other_step {
        println!(
            "  first call of a step (new motion: grid sampling and shooting horizon, reused by the step's later calls): {:.1} us = {:.1}x one evaluation",
            util::mean_ns("adapt_first") / 1e3,
            util::mean_ns("adapt_first") / e
        );
    } else {
        println!("  first call of a step: not measured (no second walking motion)");
    }
    println!("  one spatial shooting evaluation (3-DoF model, 0.8 s, Euler 3 ms): {:.1} us = {:.1}x a reduced one", es / 1e3, es / e);
    println!(
        "  coupled 2-D, Newton (6.24): {:.1} us, {} evaluations, {} iterations; BFGS: {:.1} us, {} evaluations, {} iterations (ratio {:.2}); thesis: > 2 ms per Newton iteration",
        cn / 1e3,
        pn.evaluations[0],
        pn.iterations[0],
        cb / 1e3,
        pb.evaluations[0],
        pb.iterations[0],
        cb / cn
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
