//! Prediction models of thesis chapter 4 over a 0.8 s horizon (4.3.5: "the computation time
//! for solving the reduced model with a time horizon of 0.8 s is approx. 80 µs"): the reduced
//! planar model (4.24) with explicit Euler at 3 ms and 1 ms, the full model (4.19) at 3 ms and
//! the reduced model with ode23-c for comparison, against the LIPM (4.5) at 3 ms as the
//! baseline, all on the same walking-in-place planned motion, fall detection on; the spatial
//! model (4.67) at 3 ms standing and walking in place, with its rows computed per step or
//! precomputed on the grid. Also times sampling the planned motion onto the 3 ms grid (6.4.1),
//! the one-pass sampler against the per-point reference. Prints µs per prediction, ns per
//! integrator step and the ratio to the LIPM.

#[path = "../blocks/tests/prediction_support/mod.rs"]
mod prediction_support;
mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_blocks::prediction::reduced::ReducedRows;
use gaitflow_blocks::prediction::spatial::{SpatialGrid, SpatialInput, SpatialModel, SpatialState, integrate_euler};
use gaitflow_blocks::prediction::{
    FallCriteria, FullModel, Integrator, IntegratorSetup, Lipm, LipmVariant, ModelParams, OdeSystem, Plane, PredictionInput, ReducedModel,
    Trajectory, init_full, init_reduced, predict,
};
use gaitflow_blocks::signals::Kin3;
use nalgebra::Vector3;
use std::hint::black_box;

const HORIZON: f64 = 0.8;

/// A system without its input grid: `predict` takes the general Euler path.
struct TimeLookup<'a, S>(&'a S);

impl<const N: usize, S: OdeSystem<N>> OdeSystem<N> for TimeLookup<'_, S> {
    #[inline]
    fn eval(&self, t_s: f64, x: &nalgebra::SVector<f64, N>) -> (nalgebra::SVector<f64, N>, u32) {
        self.0.eval(t_s, x)
    }
    #[inline]
    fn inclination(&self, t_s: f64, x: &nalgebra::SVector<f64, N>) -> f64 {
        self.0.inclination(t_s, x)
    }
}

fn bench(c: &mut Criterion) {
    let motion = prediction_support::walking_in_place();
    let p = ModelParams::for_plane(Plane::Sagittal);
    let mut in3 = PredictionInput::default();
    in3.fill_from(&motion, Plane::Sagittal, motion.t0_s, HORIZON, 3e-3, p.sole());
    let mut in1 = PredictionInput::default();
    in1.fill_from(&motion, Plane::Sagittal, motion.t0_s, HORIZON, 1e-3, p.sole());
    let reduced = ReducedModel::new(p.clone()).expect("params");
    let full = FullModel::new(p.clone()).expect("params");
    let lipm = Lipm::new(p.clone(), LipmVariant::Plain).expect("params");
    let fall = FallCriteria::default();
    let (phi0, phid0) = (0.03, 0.1);
    let (xr, _) = init_reduced(&reduced, &in3.samples[0], phi0, phid0);
    let (xf, _) = init_full(&full, &in3.samples[0], phi0, phid0);
    let xl = lipm.initial_state(&in3.samples[0], phi0, phid0);
    let t0 = motion.t0_s;
    let e3 = Integrator::Euler { dt_s: 3e-3 };
    let e1 = Integrator::Euler { dt_s: 1e-3 };
    let (mut t4, mut t6, mut t2) = (Trajectory::<4>::new(3e-3, 400), Trajectory::<6>::new(3e-3, 400), Trajectory::<2>::new(3e-3, 400));
    let mut steps = std::collections::BTreeMap::new();

    let mut g = c.benchmark_group("prediction");
    g.bench_function("lipm_euler_3ms", |b| {
        b.iter_custom(|n| {
            util::timed("lipm3", n, || {
                black_box(predict(&lipm.system(&in3), xl, t0, HORIZON, &e3, &fall, &mut t2));
            })
        })
    });
    steps.insert("lipm3", t2.report.steps);
    g.bench_function("reduced_euler_3ms", |b| {
        b.iter_custom(|n| {
            util::timed("red3", n, || {
                black_box(predict(&reduced.system(&in3), xr, t0, HORIZON, &e3, &fall, &mut t4));
            })
        })
    });
    steps.insert("red3", t4.report.steps);
    // With the state-independent rows of the input precomputed (once per sampled input, as
    // Problem A and the predictor reuse them), and with the rows filled in every iteration.
    let mut rows = ReducedRows::with_capacity(400);
    rows.fill(&reduced, &in3);
    g.bench_function("reduced_euler_3ms_rows", |b| {
        b.iter_custom(|n| {
            util::timed("red3r", n, || {
                black_box(predict(&reduced.system_with_rows(&in3, &rows), xr, t0, HORIZON, &e3, &fall, &mut t4));
            })
        })
    });
    steps.insert("red3r", t4.report.steps);
    g.bench_function("reduced_euler_3ms_rows_filled", |b| {
        b.iter_custom(|n| {
            util::timed("red3rf", n, || {
                rows.fill(&reduced, black_box(&in3));
                black_box(predict(&reduced.system_with_rows(&in3, &rows), xr, t0, HORIZON, &e3, &fall, &mut t4));
            })
        })
    });
    steps.insert("red3rf", t4.report.steps);
    // The same prediction through the general Euler path (input looked up by time), as before
    // the index-based path: the speed-up of that path in the same run.
    g.bench_function("reduced_euler_3ms_time_lookup", |b| {
        b.iter_custom(|n| {
            util::timed("red3g", n, || {
                black_box(predict(&TimeLookup(&reduced.system(&in3)), xr, t0, HORIZON, &e3, &fall, &mut t4));
            })
        })
    });
    steps.insert("red3g", t4.report.steps);
    g.bench_function("reduced_euler_1ms", |b| {
        b.iter_custom(|n| {
            util::timed("red1", n, || {
                black_box(predict(&reduced.system(&in1), xr, t0, HORIZON, &e1, &fall, &mut t4));
            })
        })
    });
    steps.insert("red1", t4.report.steps);
    g.bench_function("full_euler_3ms", |b| {
        b.iter_custom(|n| {
            util::timed("full3", n, || {
                black_box(predict(&full.system(&in3), xf, t0, HORIZON, &e3, &fall, &mut t6));
            })
        })
    });
    steps.insert("full3", t6.report.steps);
    let c23 = IntegratorSetup::Ode23Coarse.integrator();
    g.bench_function("reduced_ode23c", |b| {
        b.iter_custom(|n| {
            util::timed("red23", n, || {
                black_box(predict(&reduced.system(&in1), xr, t0, HORIZON, &c23, &fall, &mut t4));
            })
        })
    });
    steps.insert("red23", t4.report.steps);
    let mut scratch = PredictionInput::with_capacity(400);
    g.bench_function("input_fill_3ms", |b| {
        b.iter_custom(|n| {
            util::timed("fill3", n, || {
                scratch.fill_from(&motion, Plane::Sagittal, t0, HORIZON, 3e-3, p.sole());
                black_box(scratch.samples.len());
            })
        })
    });
    // Spatial 3-DoF model (4.59)-(4.67), standing in double support, disturbed, 267 Euler
    // steps of 3 ms.
    let sp = SpatialModel::default();
    let f = sp.params.total_mass_kg() * sp.params.gravity_m_per_s2;
    let (lx, ly) = (0.5 * f * sp.params.foot_length_m, 0.5 * f * sp.params.foot_width_m);
    let kin = |x: f64, y: f64, z: f64| Kin3 { p: Vector3::new(x, y, z), ..Default::default() };
    let u = SpatialInput {
        body: kin(0.0, 0.0, 0.9),
        feet: [kin(0.0, -0.1, 0.0), kin(0.0, 0.1, 0.0)],
        torque_limits_nm: [[-lx, lx], [-ly, ly]],
        ..Default::default()
    };
    let z = sp.equilibrium_height(0.05, -0.03, &u).expect("equilibrium");
    let z0 = SpatialState { q: Vector3::new(0.05, -0.03, z), qd: Vector3::zeros() };
    // The constant input is read by reference (`SpatialMotion for SpatialInput`); a closure
    // returning it copies the input at every step.
    let smotion = move |_t: f64| u;
    steps.insert("spatial3", 267);
    steps.insert("spatial3c", 267);
    g.bench_function("spatial_euler_3ms", |b| {
        b.iter_custom(|n| {
            util::timed("spatial3", n, || {
                black_box(integrate_euler(&sp, 0.0, z0, black_box(&u), 3e-3, 267, |_, _, _| {}).q[0]);
            })
        })
    });
    // Rows precomputed (`SpatialGrid`: the mass moments of (4.66) per grid point, 6.4.1): the
    // standing input as a one-point grid, and the planned walking-in-place motion sampled on
    // the 3 ms grid (268 rows) with and without filling the grid in every iteration.
    let sgrid = SpatialGrid::constant(&sp, &u);
    steps.insert("spatial3r", 267);
    g.bench_function("spatial_euler_3ms_rows", |b| {
        b.iter_custom(|n| {
            util::timed("spatial3r", n, || {
                black_box(integrate_euler(&sp, 0.0, z0, black_box(&sgrid), 3e-3, 267, |_, _, _| {}).q[0]);
            })
        })
    });
    let mut walk = SpatialGrid::with_capacity(400);
    walk.fill_from(&sp, &motion, t0, HORIZON, 3e-3);
    let zw = sp.equilibrium_height(0.03, 0.02, &walk.inputs()[0]).expect("equilibrium");
    let zw0 = SpatialState { q: Vector3::new(0.03, 0.02, zw), qd: Vector3::new(0.1, -0.1, 0.0) };
    let mut walk_steps = 0;
    integrate_euler(&sp, t0, zw0, &walk, 3e-3, 267, |k, _, _| walk_steps = k);
    steps.insert("spatial3w", walk_steps as u32);
    steps.insert("spatial3wf", walk_steps as u32);
    g.bench_function("spatial_euler_3ms_walking_rows", |b| {
        b.iter_custom(|n| {
            util::timed("spatial3w", n, || {
                black_box(integrate_euler(&sp, t0, zw0, black_box(&walk), 3e-3, 267, |_, _, _| {}).q[0]);
            })
        })
    });
    g.bench_function("spatial_euler_3ms_walking_filled", |b| {
        b.iter_custom(|n| {
            util::timed("spatial3wf", n, || {
                walk.fill_from(&sp, black_box(&motion), t0, HORIZON, 3e-3);
                black_box(integrate_euler(&sp, t0, zw0, &walk, 3e-3, 267, |_, _, _| {}).q[0]);
            })
        })
    });
    g.bench_function("spatial_grid_fill_3ms", |b| {
        b.iter_custom(|n| {
            util::timed("sfill3", n, || {
                walk.fill_from(&sp, black_box(&motion), t0, HORIZON, 3e-3);
                black_box(walk.inputs().len());
            })
        })
    });
    let mut scratch_ref = PredictionInput::with_capacity(400);
    g.bench_function("input_fill_3ms_reference", |b| {
        b.iter_custom(|n| {
            util::timed("fill3ref", n, || {
                scratch_ref.fill_from_reference(&motion, Plane::Sagittal, t0, HORIZON, 3e-3, p.sole());
                black_box(scratch_ref.samples.len());
            })
        })
    });
    // Instruction counts (load-independent): `PREDICTION_INSTR=KEY:N` runs case KEY N times
    // and exits; run the binary under `valgrind --tool=callgrind` with a benchmark filter that
    // matches nothing (`--bench none`), once with N and once with 0: the difference of the
    // totals over N is the count per prediction.
    if let Some((key, n)) = std::env::var("PREDICTION_INSTR").ok().and_then(|v| {
        let (k, n) = v.split_once(':')?;
        Some((k.to_string(), n.parse::<u64>().ok()?))
    }) {
        let rows3 = &rows;
        for _ in 0..n {
            match key.as_str() {
                "lipm3" => black_box(predict(&lipm.system(black_box(&in3)), xl, t0, HORIZON, &e3, &fall, &mut t2).steps),
                "red3" => black_box(predict(&reduced.system(black_box(&in3)), xr, t0, HORIZON, &e3, &fall, &mut t4).steps),
                "red3r" => {
                    black_box(predict(&reduced.system_with_rows(black_box(&in3), rows3), xr, t0, HORIZON, &e3, &fall, &mut t4).steps)
                }
                "spatial3" => black_box(integrate_euler(&sp, 0.0, z0, black_box(&u), 3e-3, 267, |_, _, _| {}).q[0] as u32),
                "spatial3r" => black_box(integrate_euler(&sp, 0.0, z0, black_box(&sgrid), 3e-3, 267, |_, _, _| {}).q[0] as u32),
                "spatial3w" => black_box(integrate_euler(&sp, t0, zw0, black_box(&walk), 3e-3, 267, |_, _, _| {}).q[0] as u32),
                "fill3" => {
                    scratch.fill_from(black_box(&motion), Plane::Sagittal, t0, HORIZON, 3e-3, p.sole());
                    black_box(scratch.samples.len() as u32)
                }
                "fill3ref" => {
                    scratch_ref.fill_from_reference(black_box(&motion), Plane::Sagittal, t0, HORIZON, 3e-3, p.sole());
                    black_box(scratch_ref.samples.len() as u32)
                }
                "sfill3" => {
                    walk.fill_from(&sp, black_box(&motion), t0, HORIZON, 3e-3);
                    black_box(walk.inputs().len() as u32)
                }
                other => panic!("PREDICTION_INSTR: unknown case {other}"),
            };
        }
        println!("PREDICTION_INSTR: {key} x {n}");
        std::process::exit(0);
    }
    g.bench_function("spatial_euler_3ms_closure", |b| {
        b.iter_custom(|n| {
            util::timed("spatial3c", n, || {
                black_box(integrate_euler(&sp, 0.0, z0, &smotion, 3e-3, 267, |_, _, _| {}).q[0]);
            })
        })
    });
    g.finish();
    let base = util::mean_ns("lipm3");
    println!("prediction (0.8 s horizon, sagittal, walking in place, disturbed):");
    for (key, label) in [
        ("lipm3", "LIPM (4.5), Euler 3 ms (baseline)"),
        ("red3", "reduced (4.24), Euler 3 ms"),
        ("red3r", "reduced (4.24), Euler 3 ms, rows precomputed"),
        ("red3rf", "reduced (4.24), Euler 3 ms, rows filled + prediction"),
        ("red3g", "reduced (4.24), Euler 3 ms, general path (time lookup)"),
        ("red1", "reduced (4.24), Euler 1 ms"),
        ("full3", "full (4.19), Euler 3 ms"),
        ("red23", "reduced (4.24), ode23-c"),
        ("spatial3", "spatial (4.67), Euler 3 ms, standing, row computed per step"),
        ("spatial3c", "spatial (4.67), Euler 3 ms, standing, input copied by a closure"),
        ("spatial3r", "spatial (4.67), Euler 3 ms, standing, rows precomputed"),
        ("spatial3w", "spatial (4.67), Euler 3 ms, walking in place, rows precomputed"),
        ("spatial3wf", "spatial (4.67), Euler 3 ms, walking in place, grid filled + prediction"),
    ] {
        let ns = util::mean_ns(key);
        let n = steps.get(key).copied().unwrap_or(1).max(1);
        println!("  {label}: {:.2} us per prediction, {:.1} ns per step ({n} steps), {:.2}x the LIPM", ns / 1e3, ns / n as f64, ns / base);
    }
    for (key, label) in [
        ("fill3", "sampling the planned motion onto the 3 ms grid (PredictionInput::fill_from, 268 points)"),
        ("fill3ref", "the same, one local_sample_at per point (reference)"),
        ("sfill3", "sampling onto the 3 ms grid for the spatial model (SpatialGrid::fill_from, rows included)"),
    ] {
        let ns = util::mean_ns(key);
        println!("  {label}: {:.2} us, {:.1} ns per point, {:.2}x the LIPM prediction", ns / 1e3, ns / 268.0, ns / base);
    }
    #[cfg(target_arch = "x86_64")]
    let simd = if std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("avx512dq")
    {
        "AVX-512"
    } else if std::arch::is_x86_feature_detected!("avx") {
        "AVX"
    } else {
        "baseline SSE2"
    };
    #[cfg(not(target_arch = "x86_64"))]
    let simd = "portable";
    println!(
        "  spatial Euler loop compiled for {simd} on this processor (run-time choice; under valgrind, whose CPUID has no AVX-512, the AVX one); the grid/row fill is not in the \"rows precomputed\" times (see \"grid filled + prediction\" and the SpatialGrid::fill_from line)"
    );
    println!(
        "  speed targets (10x the thesis's i7-3770K): reduced Euler 3 ms <= 8 us: {:.2} us (rows precomputed; {:.2} us with the rows filled, {:.2} us computed per step); spatial Euler 3 ms <= 15 us: {:.2} us (rows precomputed, walking; {:.2} us with the grid filled, {:.2} us standing with the row computed per step)",
        util::mean_ns("red3r") / 1e3,
        util::mean_ns("red3rf") / 1e3,
        util::mean_ns("red3") / 1e3,
        util::mean_ns("spatial3w") / 1e3,
        util::mean_ns("spatial3wf") / 1e3,
        util::mean_ns("spatial3") / 1e3
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
