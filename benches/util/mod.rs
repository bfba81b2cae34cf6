//! Shared by the benchmarks: accumulate exactly the samples criterion measured, so the
//! baseline and the ratio printed come from the same run.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

static SAMPLES: Mutex<BTreeMap<String, (Duration, u64)>> = Mutex::new(BTreeMap::new());

/// Times `iters` calls of `f`, adds them to `name`'s tally and returns the elapsed time (for
/// criterion's `iter_custom`).
pub fn timed(name: &str, iters: u64, mut f: impl FnMut()) -> Duration {
    let t0 = Instant::now();
    for _ in 0..iters {
        f();
    }
    let d = t0.elapsed();
    let mut s = SAMPLES.lock().unwrap_or_else(|e| e.into_inner());
    let e = s.entry(name.to_string()).or_default();
    e.0 += d;
    e.1 += iters;
    d
}

/// Like [`timed`], for iterations that time themselves (`f` returns the part to count).
pub fn timed_each(name: &str, iters: u64, mut f: impl FnMut() -> Duration) -> Duration {
    let mut d = Duration::ZERO;
    for _ in 0..iters {
        d += f();
    }
    let mut s = SAMPLES.lock().unwrap_or_else(|e| e.into_inner());
    let e = s.entry(name.to_string()).or_default();
    e.0 += d;
    e.1 += iters;
    d
}

/// Mean nanoseconds per iteration of everything criterion ran for `name`.
pub fn mean_ns(name: &str) -> f64 {
    let s = SAMPLES.lock().unwrap_or_else(|e| e.into_inner());
    s.get(name).map(|(d, n)| d.as_nanos() as f64 / (*n).max(1) as f64).unwrap_or(f64::NAN)
}

/// Builds a program from RON text with every registered block kind.
pub fn program(ron: &str) -> gaitflow_framework::Program {
    let spec = gaitflow_framework::load_str(ron, "bench.ron", std::path::Path::new("."), &[]).unwrap_or_else(|e| panic!("{e}"));
    gaitflow_framework::build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"))
}
