//! Dispatch overhead: a 1 kHz graph of 100 trivial blocks (a constant and a chain of 99
//! gains) against the same 100 operations in a hand-written loop. Target: ≤ 10 ns overhead
//! per block-step.

mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_framework::RunOptions;
use std::hint::black_box;
use std::io::Cursor;

const N: usize = 100;
const TICKS: u64 = 1000;

fn graph() -> String {
    let mut blocks = vec![r#"(name: "b0", kind: "Constant", params: (value: 1.0))"#.to_string()];
    let mut wires = Vec::new();
    for i in 1..N {
        blocks.push(format!(r#"(name: "b{i}", kind: "Gain", params: (k: 1.0000001))"#));
        wires.push(format!(r#""b{}.y -> b{i}.u""#, i - 1));
    }
    format!(r#"(rates: {{ "local": 1000 }}, blocks: [{}], wires: [{}], record: Off)"#, blocks.join(",\n"), wires.join(", "))
}

fn bench(c: &mut Criterion) {
    let mut p = util::program(&graph());
    let opts = RunOptions::default();
    let mut g = c.benchmark_group("dispatch");
    g.bench_function("graph_100_blocks_1000_ticks", |b| {
        b.iter_custom(|iters| {
            util::timed("graph", iters, || {
                p.run_lockstep::<Cursor<Vec<u8>>>(TICKS, None, &opts).expect("run");
            })
        })
    });
    let gains = vec![1.0000001f64; N - 1];
    g.bench_function("hand_loop_100_ops_1000_ticks", |b| {
        b.iter_custom(|iters| {
            util::timed("loop", iters, || {
                for _ in 0..TICKS {
                    let mut x = black_box(1.0f64);
                    for k in black_box(&gains) {
                        x = black_box(k * x);
                    }
                    black_box(x);
                }
            })
        })
    });
    g.finish();
    let per_block = util::mean_ns("graph") / (TICKS as f64 * N as f64);
    let per_op = util::mean_ns("loop") / (TICKS as f64 * N as f64);
    println!(
        "dispatch: {per_block:.2} ns per block-step in the graph vs {per_op:.2} ns per operation in the hand-written loop: overhead {:.2} ns per block-step, ratio {:.2}x (target: overhead <= 10 ns)",
        per_block - per_op,
        per_block / per_op
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
