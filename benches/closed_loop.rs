//! Real-time factors of the closed loop, lockstep, no recording (release):
//!
//! - **full stack** (target: simulator + 1 kHz control + EKF + 50 Hz adaptation ≥ 20× real
//!   time): `graphs/push_in_place_full.ron`, i.e. `push_in_place_adapt.ron` (the main job with the footstep adaptation of
//!   thesis ch. 6, pushed at 5.8 s) with the EKF of (5.8)–(5.19) as the adaptation's state
//!   source `est`, wired with its own inputs as in `graphs/ablation/estimator_ekf.ron` (the
//!   previous tick's `w_mod` through a `UnitDelay`, the IMU specific force); without
//!   them the EKF would run in its Butterworth fallback. 14 s from reset per iteration, the
//!   duration of the push sweeps. Target ≥ 20×.
//! - `graphs/walk_in_place.ron` (1 kHz walking controller + simulated robot with sensors,
//!   50 Hz global control, 50 Hz FrameTransforms), 2 s from reset (release, start, two steps).
//! - Baseline, same run: the same controller without the robot
//!   (`graphs/walking_controller_open_loop.ron`), 2 s.
//!
//! Prints the real-time factors, the ratios to the baseline and whether the ≥ 20× target is met.

mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_framework::RunOptions;
use std::io::Cursor;
use std::path::{Path, PathBuf};

const TICKS: u64 = 2000;
const FULL_TICKS: u64 = 14000;
/// Target: the full closed loop runs at least this many times faster than real time.
const TARGET_RT: f64 = 20.0;

fn graphs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs")
}

fn program(graph: &str) -> gaitflow_framework::Program {
    let spec = gaitflow_framework::load_file(&graphs().join(graph), &["record=Off".to_string()]).unwrap_or_else(|e| panic!("{e}"));
    gaitflow_framework::build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"))
}

fn bench(c: &mut Criterion) {
    let mut full = program("push_in_place_full.ron");
    let mut closed = program("walk_in_place.ron");
    let mut open = program("walking_controller_open_loop.ron");
    let opts = RunOptions { profile: false, ..RunOptions::default() };
    let mut g = c.benchmark_group("closed_loop");
    g.sample_size(10);
    g.bench_function("full_stack_ekf_adapt_14s", |b| {
        b.iter_custom(|iters| {
            util::timed("full", iters, || {
                full.reset();
                full.run_lockstep::<Cursor<Vec<u8>>>(FULL_TICKS, None, &opts).expect("run");
            })
        })
    });
    g.bench_function("walk_in_place_2s", |b| {
        b.iter_custom(|iters| {
            util::timed("closed", iters, || {
                closed.reset();
                closed.run_lockstep::<Cursor<Vec<u8>>>(TICKS, None, &opts).expect("run");
            })
        })
    });
    g.bench_function("controller_open_loop_2s", |b| {
        b.iter_custom(|iters| {
            util::timed("open", iters, || {
                open.reset();
                open.run_lockstep::<Cursor<Vec<u8>>>(TICKS, None, &opts).expect("run");
            })
        })
    });
    g.finish();
    let (fl, cl, ol) = (util::mean_ns("full"), util::mean_ns("closed"), util::mean_ns("open"));
    let rt = |ticks: u64, ns: f64| ticks as f64 * 1e6 / ns;
    let full_rt = rt(FULL_TICKS, fl);
    println!(
        "closed_loop: full stack (sim + 1 kHz control + EKF + 50 Hz adaptation, 14 s) runs at {:.1}x real time \
         (target >= {TARGET_RT:.0}x: {}); walk_in_place at {:.1}x; the controller alone (baseline) at {:.1}x \
         (per tick: full stack {:.2}x, walk_in_place {:.2}x the baseline)",
        full_rt,
        if full_rt >= TARGET_RT { "met" } else { "MISSED" },
        rt(TICKS, cl),
        rt(TICKS, ol),
        (fl / FULL_TICKS as f64) / (ol / TICKS as f64),
        cl / ol
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
