//! Dispatch overhead: a 1 kHz graph of 100 trivial blocks (a constant and a chain of 99
//! gains) against the same 100 operations in a hand-written loop. Target: ≤ 10 ns overhead
//! per block-step. The same chain on `Vector3<f64>` (the generic blocks with the type
//! inferred from the wires) against a hand-written loop of the same vector operations.

mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_framework::RunOptions;
use std::hint::black_box;
use std::io::Cursor;

const N: usize = 100;
const TICKS: u64 = 1000;

fn graph() -> String {
    chain(r#"(value: 1.0)"#)
}

/// A Constant with `params` and a chain of 99 gains (their type from the Constant's value).
fn chain(params: &str) -> String {
    let mut blocks = vec![format!(r#"(name: "b0", kind: "Constant", params: {params})"#)];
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
    let mut pv = util::program(&chain("(value: (1.0, 1.0, 1.0))"));
    g.bench_function("graph_100_vector3_blocks_1000_ticks", |b| {
        b.iter_custom(|iters| {
            util::timed("graph_v3", iters, || {
                pv.run_lockstep::<Cursor<Vec<u8>>>(TICKS, None, &opts).expect("run");
            })
        })
    });
    g.bench_function("hand_loop_100_vector3_ops_1000_ticks", |b| {
        b.iter_custom(|iters| {
            util::timed("loop_v3", iters, || {
                for _ in 0..TICKS {
                    let mut x = black_box(nalgebra::Vector3::new(1.0f64, 1.0, 1.0));
                    for k in black_box(&gains) {
                        x = black_box(x.map(|v| k * v));
                    }
                    black_box(x);
                }
            })
        })
    });
    g.finish();
    let per_block_v3 = util::mean_ns("graph_v3") / (TICKS as f64 * N as f64);
    let per_op_v3 = util::mean_ns("loop_v3") / (TICKS as f64 * N as f64);
    println!(
        "dispatch (Vector3<f64>): {per_block_v3:.2} ns per block-step in the graph vs {per_op_v3:.2} ns per operation in the hand-written loop: overhead {:.2} ns per block-step, ratio {:.2}x (target: overhead <= 10 ns)",
        per_block_v3 - per_op_v3,
        per_block_v3 / per_op_v3
    );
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
