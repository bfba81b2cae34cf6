//! A multirate graph (1 kHz plant + PID, 50 Hz planner with an event, an event-triggered
//! counter): ticks per second, against the same blocks all at 1 kHz with no events.

mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_framework::RunOptions;
use std::io::Cursor;

const TICKS: u64 = 1000;

const MULTI: &str = r#"(
    rates: { "local": 1000, "global": 50 },
    blocks: [
        (name: "plan", kind: "Sequence", rate: "global", params: (points: [(0.1, 1.0), (0.3, -1.0), (0.5, 0.5), (0.7, 0.0), (0.9, 1.0)])),
        (name: "count", kind: "EventCounter", trigger: "plan.changed"),
        (name: "pid", kind: "Pid", rate: "local", params: (kp: 40.0, ki: 10.0, kd: 2.0)),
        (name: "plant", kind: "MassSpringDamper", rate: "local"),
    ],
    wires: ["plan.y -> pid.setpoint", "plant.position_m -> pid.measurement", "pid.u -> plant.force", "plan.changed -> count.event"],
    record: Off,
)"#;

fn bench(c: &mut Criterion) {
    let single = MULTI.replace("rate: \"global\"", "rate: \"local\"");
    let mut multi = util::program(MULTI);
    let mut flat = util::program(&single);
    let opts = RunOptions::default();
    let mut g = c.benchmark_group("multirate");
    g.bench_function("1kHz_50Hz_events_1000_ticks", |b| {
        b.iter_custom(|iters| {
            util::timed("multi", iters, || {
                multi.run_lockstep::<Cursor<Vec<u8>>>(TICKS, None, &opts).expect("run");
            })
        })
    });
    g.bench_function("all_at_1kHz_1000_ticks", |b| {
        b.iter_custom(|iters| {
            util::timed("flat", iters, || {
                flat.run_lockstep::<Cursor<Vec<u8>>>(TICKS, None, &opts).expect("run");
            })
        })
    });
    g.finish();
    let (m, f) = (util::mean_ns("multi"), util::mean_ns("flat"));
    println!(
        "multirate: {:.2} M ticks/s with 1 kHz + 50 Hz + events vs {:.2} M ticks/s with everything at 1 kHz (ratio {:.2}x)",
        TICKS as f64 * 1e3 / m,
        TICKS as f64 * 1e3 / f,
        f / m
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
