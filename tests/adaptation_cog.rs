//! Closed loop with the model-predictive CoG and footstep adaptation (thesis 6.5, Problem B):
//! graphs/push_in_place_cog.ron (Algorithm 3 with the Newton parameter update, and its p-free
//! variant `cog.parameter: Fixed`) against graphs/ablation/adaptation_off.ron on the same
//! 20 N s push and seeds. The table (fell, time of the fall, max |φ|) is printed
//! (`--nocapture`).

use gaitflow_framework::golden::Recording;
use gaitflow_framework::{RunOptions, build, load_file};
use std::path::Path;
use std::time::Instant;

struct Verdict {
    fell_at_s: f64,
    max_inclination_rad: [f64; 2],
    summary: String,
    real_time_factor: f64,
}

fn graph(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs").join(name)
}

/// A push from behind at t = 5.8 s at 1.2 m height, half-sine of 0.2244 s (as in
/// push_in_place.ron), with the given impulse (20 N s: 140 N peak).
fn push(impulse_ns: f64) -> String {
    let peak = impulse_ns * std::f64::consts::PI / (2.0 * 0.2244);
    format!(
        "blocks.robot.params.pushes=[(start_s: 5.8, duration_s: 0.2244, peak_force_n: {peak}, direction_rad: 0.0, height_m: 1.2, profile: HalfSine)]"
    )
}

fn run(name: &str, sets: &[String], seconds: f64) -> Verdict {
    let mut sets: Vec<String> = sets.to_vec();
    sets.push("record=Only([\"monitor.*\"])".into());
    sets.push(format!("duration_s={seconds}"));
    let spec = load_file(&graph(name), &sets).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.default_ticks(seconds);
    let t = Instant::now();
    let (report, bytes) = p.run_to_mcap(ticks, None, &RunOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
    let wall = t.elapsed().as_secs_f64();
    let rec = Recording::from_mcap(&bytes).unwrap();
    let last = |topic: &str| rec.series(topic).and_then(|s| s.last().map(|(_, v)| (*v).clone())).unwrap_or_else(|| panic!("no {topic}"));
    let pair = |v: serde_json::Value| [v[0].as_f64().unwrap(), v[1].as_f64().unwrap()];
    Verdict {
        fell_at_s: last("/monitor/fell_at_s").as_f64().unwrap(),
        max_inclination_rad: pair(last("/monitor/max_inclination_rad")),
        summary: report.summaries.iter().map(|(b, s)| format!("{b}:\n{s}")).collect::<Vec<_>>().join("\n"),
        real_time_factor: seconds / wall,
    }
}

fn row(variant: &str, seed: u64, v: &Verdict) -> String {
    let fell = if v.fell_at_s >= 0.0 { format!("yes  {:6.2}", v.fell_at_s) } else { "no        ".to_string() };
    format!(
        "{variant:<28} {seed:4}  {fell}  {:8.4}  {:8.4}  {:5.1}x",
        v.max_inclination_rad[0], v.max_inclination_rad[1], v.real_time_factor
    )
}

#[test]
fn cog_adaptation_against_adaptation_off_on_a_20_ns_push() {
    let seconds = 14.0;
    let mut table = vec!["variant                      seed  fell  at s   max|φx|   max|φy|   speed (this build)".to_string()];
    let mut results = Vec::new();
    for seed in [1u64, 2, 3, 4] {
        let sets = [push(20.0), format!("seed={seed}")];
        let off = run("ablation/adaptation_off.ron", &sets, seconds);
        let newton = run("push_in_place_cog.ron", &sets, seconds);
        let mut fixed_sets = sets.to_vec();
        fixed_sets.push("blocks.cog_mpc.params.cog.parameter=Fixed".into());
        let fixed = run("push_in_place_cog.ron", &fixed_sets, seconds);
        table.push(row("adaptation_off", seed, &off));
        table.push(row("cog, Algorithm 3 (Newton p)", seed, &newton));
        table.push(row("cog, p fixed (6.47)", seed, &fixed));
        if seed == 1 {
            eprintln!("=== push_in_place_cog (Newton p), seed 1:\n{}", newton.summary);
            eprintln!("=== push_in_place_cog (p fixed), seed 1:\n{}", fixed.summary);
        }
        results.push((seed, off, newton, fixed));
    }
    eprintln!("20 N s push from behind at 5.8 s, {seconds} s runs:\n{}", table.join("\n"));
    for (seed, off, newton, fixed) in &results {
        // The ablation falls on this push (tests/adaptation.rs: 8 of 8 seeds at 8.2 s).
        assert!(off.fell_at_s > 5.8, "seed {seed}: adaptation_off survived 20 N s:\n{}", off.summary);
        for (name, v) in [("Newton", newton), ("fixed", fixed)] {
            // The adaptation ran and produced finite modifications without faults.
            assert!(v.summary.contains("CogOptimizerMpc") || v.summary.contains("solves"), "{name}: {}", v.summary);
            assert!(v.max_inclination_rad.iter().all(|x| x.is_finite()), "{name}: {}", v.summary);
            assert!(
                !v.summary.contains("non-finite modification") || v.summary.contains(" 0 ticks with a non-finite"),
                "{name}: {}",
                v.summary
            );
        }
    }
}
