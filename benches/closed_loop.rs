//! The closed loop of the simulator issue: `graphs/walk_in_place.ron` (1 kHz walking
//! controller + simulated robot with sensors, 50 Hz global control, 50 Hz FrameTransforms),
//! lockstep, no recording, 2 s from reset per iteration (release, start, two steps). Baseline:
//! the same controller without the robot (`graphs/walking_controller_open_loop.ron`). Prints
//! the real-time factors (target: closed loop ≥ 30x) and the ratio.

mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_framework::RunOptions;
use std::io::Cursor;
use std::path::Path;

const TICKS: u64 = 2000;

fn program(graph: &str) -> gaitflow_framework::Program {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs").join(graph);
    let spec = gaitflow_framework::load_file(&path, &["record=Off".to_string()]).unwrap_or_else(|e| panic!("{e}"));
    gaitflow_framework::build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"))
}

fn bench(c: &mut Criterion) {
    let mut closed = program("walk_in_place.ron");
    let mut open = program("walking_controller_open_loop.ron");
    let opts = RunOptions { profile: false, ..RunOptions::default() };
    let mut g = c.benchmark_group("closed_loop");
    g.sample_size(10);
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
    let (cl, ol) = (util::mean_ns("closed"), util::mean_ns("open"));
    let sim_ns = TICKS as f64 * 1e6;
    println!(
        "closed_loop: walk_in_place runs at {:.1}x real time, the controller alone at {:.1}x (closed loop costs {:.2}x the controller)",
        sim_ns / cl,
        sim_ns / ol,
        cl / ol
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
