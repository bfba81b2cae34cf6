//! The graph author's story: two CSV columns → Mux → the walking stack's Butterworth
//! estimator (a `Vector2<f64>` block) → Demux → CSV, with no Rust — against a second-order
//! Butterworth computed here from the input file.

use gaitflow_framework::{RunOptions, build, load_file};
use std::path::Path;

fn read_csv(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines().filter(|l| !l.starts_with('#')).skip(1).map(|l| l.split(',').map(|v| v.trim().parse().unwrap()).collect()).collect()
}

/// Transposed direct form II, started as if the first sample had always been there.
fn butterworth(x: &[f64], fc: f64, fs: f64) -> Vec<f64> {
    let k = (std::f64::consts::PI * fc / fs).tan();
    let n = 1.0 + std::f64::consts::SQRT_2 * k + k * k;
    let b0 = k * k / n;
    let (b1, b2) = (2.0 * b0, b0);
    let a1 = 2.0 * (k * k - 1.0) / n;
    let a2 = (1.0 - std::f64::consts::SQRT_2 * k + k * k) / n;
    // Steady state for a constant input x0: y = x0, z1 = (b1 + b2 − a1 − a2)·x0 − … solved directly.
    let x0 = x[0];
    let z2 = (b2 - a2) * x0;
    let z1 = (b1 - a1) * x0 + z2;
    let (mut z1, mut z2) = (z1, z2);
    x.iter()
        .map(|&xi| {
            let y = b0 * xi + z1;
            z1 = b1 * xi - a1 * y + z2;
            z2 = b2 * xi - a2 * y;
            y
        })
        .collect()
}

#[test]
fn csv_columns_through_mux_butterworth_and_demux_back_to_csv() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let graph = root.join("graphs/csv_butterworth.ron");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("filtered.csv");
    let set = [format!("blocks.out.params.file={:?}", out.display().to_string())];
    let spec = load_file(&graph, &set).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.default_ticks(1.0);
    p.run_lockstep::<std::io::Cursor<Vec<u8>>>(ticks, None, &RunOptions::default()).unwrap();

    let input = read_csv(&root.join("graphs/data/imu_rates.csv"));
    let output = read_csv(&out);
    assert_eq!(output.len(), input.len());
    for col in 1..=2 {
        let x: Vec<f64> = input.iter().map(|r| r[col]).collect();
        let want = butterworth(&x, 10.0, 1000.0);
        for (k, (row, w)) in output.iter().zip(&want).enumerate() {
            assert!((row[col] - w).abs() < 1e-12, "column {col}, row {k}: {} vs {w}", row[col]);
        }
        // The vibration (95–120 Hz) is gone: after the start the output's largest
        // tick-to-tick step is near the slow motion's (≈ 2 mrad/s per tick), a tenth or less
        // of the input's, which the vibration dominates (≈ 38 mrad/s per tick).
        let steps = |v: &[f64]| v.windows(2).skip(100).map(|w| (w[1] - w[0]).abs()).fold(0.0, f64::max);
        let y: Vec<f64> = output.iter().map(|r| r[col]).collect();
        assert!(steps(&y) < 0.1 * steps(&x), "column {col}: largest step {} vs input {}", steps(&y), steps(&x));
    }
}
