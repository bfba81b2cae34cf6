//! graphs/hil_virtual.ron (the walking controller → EtherCAT bus through ethercrab → virtual
//! drives coupled to the simulated robot) against graphs/walk_in_place.ron (controller →
//! simulated robot directly): both walk in place, and the ground-truth CoG and inclination
//! agree within the stated tolerance. The difference comes from the bus: one tick of
//! transport each way and the interpolated, rate-limited targets.

use gaitflow_framework::golden::Recording;
use gaitflow_framework::{RunOptions, build, load_file};
use std::path::Path;

const SECONDS: f64 = 6.0;

fn graph(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs").join(name)
}

struct Run {
    cog: Vec<(f64, [f64; 3])>,
    incl: Vec<(f64, [f64; 2])>,
    fell_at_s: f64,
    summary: String,
}

fn run(name: &str) -> Run {
    let sets = vec![format!("duration_s={SECONDS}"), "record=Only([\"robot.true_cog_m\", \"robot.true_inclination_rad\", \"monitor.*\"])".to_string()];
    let spec = load_file(&graph(name), &sets).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.default_ticks(SECONDS);
    let (report, bytes) = p.run_to_mcap(ticks, None, &RunOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
    let rec = Recording::from_mcap(&bytes).unwrap();
    let series = |t: &str| rec.series(t).unwrap_or_else(|| panic!("no {t}"));
    let f = |v: &serde_json::Value, i: usize| v[i].as_f64().unwrap();
    Run {
        cog: series("/robot/true_cog_m").iter().map(|(t, v)| (*t as f64, [f(v, 0), f(v, 1), f(v, 2)])).collect(),
        incl: series("/robot/true_inclination_rad").iter().map(|(t, v)| (*t as f64, [f(v, 0), f(v, 1)])).collect(),
        fell_at_s: series("/monitor/fell_at_s").last().map(|(_, v)| v.as_f64().unwrap()).unwrap(),
        summary: report.summaries.iter().map(|(b, s)| format!("{b}: {s}")).collect::<Vec<_>>().join("\n"),
    }
}

#[test]
fn hil_walks_in_place_like_the_direct_simulation() {
    let direct = run("walk_in_place.ron");
    let hil = run("hil_virtual.ron");
    println!("HIL summary:\n{}", hil.summary);
    assert!(direct.fell_at_s < 0.0 && hil.fell_at_s < 0.0, "a fall: direct {} / hil {}", direct.fell_at_s, hil.fell_at_s);
    assert_eq!(direct.cog.len(), hil.cog.len());
    let mut d_cog: f64 = 0.0;
    let mut d_incl: f64 = 0.0;
    let mut max_incl: [f64; 2] = [0.0; 2];
    for (a, b) in direct.cog.iter().zip(&hil.cog) {
        d_cog = d_cog.max((0..3).map(|i| (a.1[i] - b.1[i]).abs()).fold(0.0, f64::max));
    }
    for (a, b) in direct.incl.iter().zip(&hil.incl) {
        d_incl = d_incl.max((a.1[0] - b.1[0]).abs().max((a.1[1] - b.1[1]).abs()));
        max_incl[0] = max_incl[0].max(a.1[0].abs().max(a.1[1].abs()));
        max_incl[1] = max_incl[1].max(b.1[0].abs().max(b.1[1].abs()));
    }
    println!(
        "{SECONDS} s walking in place: max |CoG_hil − CoG_direct| = {:.2} mm, max |φ_hil − φ_direct| = {:.4} rad; max |φ| direct {:.4}, hil {:.4} rad",
        d_cog * 1e3,
        d_incl,
        max_incl[0],
        max_incl[1]
    );
    // Tolerance: 1 cm of CoG and 0.01 rad of inclination (the direct run's own max
    // inclination is ≈ 0.007 rad, tests/closed_loop.rs).
    assert!(d_cog < 0.01, "CoG differs by {d_cog} m");
    assert!(d_incl < 0.01, "inclination differs by {d_incl} rad");
    assert!(hil.summary.contains("0 lost"), "{}", hil.summary);
}
