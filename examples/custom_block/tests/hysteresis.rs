//! The example crate's block in its graph, built with the crate's registry, and the crate's
//! binary giving the gaitflow CLI with the block added.

use gaitflow::framework::golden::Recording;
use gaitflow::framework::{RunOptions, build, load_file};
use std::path::Path;
use std::process::Command;

fn graph() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/hysteresis.ron")
}

#[test]
fn the_trigger_switches_once_per_half_period_of_the_slow_sine() {
    let spec = load_file(&graph(), &[]).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &gaitflow_example_custom_block::registry()).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.default_ticks(2.0);
    let (_, bytes) = p.run_to_mcap(ticks, None, &RunOptions::default()).unwrap();
    let rec = Recording::from_mcap(&bytes).unwrap();
    let on: Vec<(f64, bool)> = rec.series("/trigger/on").expect("recorded").iter().map(|(t, v)| (*t, v.as_bool().expect("bool"))).collect();
    let changes: Vec<f64> = on.windows(2).filter(|w| w[0].1 != w[1].1).map(|w| w[1].0).collect();
    // Two periods of the 1 Hz sine: on near t ≈ 0.08 s (sin crosses 0.5 at 1/12 s, the ripple
    // shifts it), off near 0.5 + 1/12, on again near 1 + 1/12, off near 1.5 + 1/12.
    assert_eq!(changes.len(), 4, "switch times {changes:?}");
    for (t, want) in changes.iter().zip([1.0 / 12.0, 0.5 + 1.0 / 12.0, 1.0 + 1.0 / 12.0, 1.5 + 1.0 / 12.0]) {
        assert!((t - want).abs() < 0.04, "switched at {t} s, expected near {want} s ({changes:?})");
    }
    // Without the hysteresis (thresholds at 0), the ripple makes the raw sign chatter: the
    // block is what removes it.
    let sum = rec.series("/sum/y").expect("recorded");
    let raw_changes = sum.windows(2).filter(|w| (w[0].1.as_f64().unwrap() > 0.0) != (w[1].1.as_f64().unwrap() > 0.0)).count();
    assert!(raw_changes > 4, "the ripple should make the raw sign change more often than 4 times, found {raw_changes}");
    // The event counted every switch.
    let count = rec.series("/count/count").expect("recorded");
    assert_eq!(count.last().and_then(|(_, v)| v.as_u64()), Some(4));
}

#[test]
fn the_crates_binary_is_the_gaitflow_cli_with_the_block_added() {
    let bin = env!("CARGO_BIN_EXE_custom-gaitflow");
    let out = Command::new(bin).args(["blocks", "Hysteresis"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && text.contains("Schmitt trigger") && text.contains("switched"), "{text}");
    let out = Command::new(bin).arg("check").arg(graph()).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && text.contains("ok (5 blocks"), "{text}{}", String::from_utf8_lossy(&out.stderr));
    // A bad param is a located error from the same CLI.
    let out = Command::new(bin).arg("check").arg(graph()).args(["--set", "blocks.trigger.params.low=0.9"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("block \"trigger\" (Hysteresis): low must be < high"), "{err}");
    // A run with a recording, read back by the same binary.
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("h.mcap");
    let out = Command::new(bin).arg("run").arg(graph()).arg("--record").arg(&rec).arg("-q").output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = Command::new(bin).arg("echo").arg(&rec).arg("/count/count").output().unwrap();
    let csv = String::from_utf8_lossy(&out.stdout);
    assert!(csv.lines().last().is_some_and(|l| l.ends_with(",4")), "{csv}");
}
