//! Recording cost: a 1 kHz graph recording 50 channels to MCAP (zstd, in memory), against the
//! same graph without recording. Prints the achievable real-time factor of both. Target:
//! ≥ 50× real time while recording.

mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_framework::{McapRecorder, RunOptions};
use std::io::Cursor;

const TICKS: u64 = 1000; // one simulated second per iteration

fn graph(record: &str) -> String {
    let blocks: Vec<String> =
        (0..50).map(|i| format!(r#"(name: "s{i}", kind: "Sine", params: (amplitude: 1.0, frequency_hz: {}.0))"#, i + 1)).collect();
    format!(r#"(rates: {{ "local": 1000 }}, blocks: [{}], record: {record})"#, blocks.join(",\n"))
}

fn bench(c: &mut Criterion) {
    let mut rec_p = util::program(&graph("All"));
    assert_eq!(rec_p.channels.len(), 50, "50 recorded channels");
    let mut plain = util::program(&graph("Off"));
    let opts = RunOptions::default();
    let meta = rec_p.spec.to_ron();
    let mut g = c.benchmark_group("recording");
    g.bench_function("50_channels_recorded_1s", |b| {
        b.iter_custom(|iters| {
            // A fresh file per batch; finishing it (index, summary) is part of the cost.
            let mut rec = McapRecorder::new(Cursor::new(Vec::with_capacity(1 << 20)), &rec_p.channels, 1000, &meta).expect("recorder");
            let d = util::timed("recorded", iters, || {
                rec_p.run_lockstep(TICKS, Some(&mut rec), &opts).expect("run");
            });
            let t0 = std::time::Instant::now();
            rec.finish().expect("finish");
            d + t0.elapsed()
        })
    });
    g.bench_function("same_graph_not_recorded_1s", |b| {
        b.iter_custom(|iters| {
            util::timed("plain", iters, || {
                plain.run_lockstep::<Cursor<Vec<u8>>>(TICKS, None, &opts).expect("run");
            })
        })
    });
    g.finish();
    let (r, p) = (util::mean_ns("recorded"), util::mean_ns("plain"));
    println!(
        "recording: 50 channels at 1 kHz: real-time factor {:.0}x while recording vs {:.0}x without (recording costs {:.2}x; {:.0} ns per recorded message; target >= 50x)",
        1e9 / r,
        1e9 / p,
        r / p,
        (r - p) / 50_000.0
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
