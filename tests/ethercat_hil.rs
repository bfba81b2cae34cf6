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
    let sets = vec![
        format!("duration_s={SECONDS}"),
        "record=Only([\"robot.true_cog_m\", \"robot.true_inclination_rad\", \"monitor.*\"])".to_string(),
    ];
    let spec = load_file(&graph(name), &sets).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.default_ticks(SECONDS);
    let (report, bytes) = p.run_to_mcap(ticks, None, &RunOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
    let rec = Recording::from_mcap(&bytes).unwrap();
    let series = |t: &str| rec.series(t).unwrap_or_else(|| panic!("no {t}"));
    let f = |v: &serde_json::Value, i: usize| v[i].as_f64().unwrap();
    Run {
        cog: series("/robot/true_cog_m").iter().map(|(t, v)| (*t, [f(v, 0), f(v, 1), f(v, 2)])).collect(),
        incl: series("/robot/true_inclination_rad").iter().map(|(t, v)| (*t, [f(v, 0), f(v, 1)])).collect(),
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
    // Differences over the whole run and after the release transient (the robot is set down
    // at release_s = 0.1 s into the commanded pose the drives hold at that moment).
    let settle_s = 1.0;
    let (mut d_cog, mut d_cog_late, mut t_cog) = (0.0f64, 0.0f64, 0.0);
    let (mut d_incl, mut d_incl_late) = (0.0f64, 0.0f64);
    let mut max_incl: [f64; 2] = [0.0; 2];
    for (a, b) in direct.cog.iter().zip(&hil.cog) {
        let d = (0..3).map(|i| (a.1[i] - b.1[i]).abs()).fold(0.0, f64::max);
        if d > d_cog {
            d_cog = d;
            t_cog = a.0;
        }
        if a.0 > settle_s {
            d_cog_late = d_cog_late.max(d);
        }
    }
    for (a, b) in direct.incl.iter().zip(&hil.incl) {
        let d = (a.1[0] - b.1[0]).abs().max((a.1[1] - b.1[1]).abs());
        d_incl = d_incl.max(d);
        if a.0 > settle_s {
            d_incl_late = d_incl_late.max(d);
            max_incl[0] = max_incl[0].max(a.1[0].abs().max(a.1[1].abs()));
            max_incl[1] = max_incl[1].max(b.1[0].abs().max(b.1[1].abs()));
        }
    }
    println!(
        "{SECONDS} s walking in place: max |CoG_hil − CoG_direct| = {:.2} mm (at {t_cog:.3} s), after 1 s {:.2} mm; \
         max |φ_hil − φ_direct| = {d_incl:.4} rad, after 1 s {d_incl_late:.4} rad; max |φ| after 1 s: direct {:.4}, hil {:.4} rad",
        d_cog * 1e3,
        d_cog_late * 1e3,
        max_incl[0],
        max_incl[1]
    );
    // Tolerance (after the release transient): 2 cm of CoG and 0.01 rad of inclination — the
    // bus adds a tick of transport each way, which the controller sees as a slower servo.
    assert!(d_cog_late < 0.02, "CoG differs by {d_cog_late} m");
    assert!(d_incl_late < 0.01, "inclination differs by {d_incl_late} rad");
    assert!(hil.summary.contains("0 lost"), "{}", hil.summary);
}
