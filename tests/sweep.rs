//! `gaitflow sweep`: small sweeps on the closed-loop walking graphs (0.8 s runs, 2 variants ×
//! 2 scenarios) checking the CSV content, determinism (twice, 1 vs 2 threads), shard + merge =
//! the full sweep, failure rows, re-running one row's command bit for bit, the bisection on
//! monotone synthetic criteria, plots, and errors of bad sweep files.

use gaitflow::sweep::bisect::bisect;
use gaitflow::sweep::csv::{Table, merge};
use gaitflow::sweep::run::{parse_command, run_one};
use gaitflow::sweep::spec::BisectSpec;
use gaitflow::sweep::{ExecOptions, Shard, Sweep, csv, run_all};
use std::path::{Path, PathBuf};

fn graphs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs")
}

/// A sweep file with graph paths absolute, parsed as if it lived at `dir/NAME.ron`.
fn sweep(text: &str) -> Sweep {
    let t = text.replace("GRAPHS", &graphs().display().to_string());
    Sweep::parse(&t, Path::new("/tmp/test_sweep.ron")).unwrap_or_else(|e| panic!("{e:#}"))
}

const SMALL: &str = r#"(
    duration_s: 0.8,
    variants: [
        (name: "off", graph: "GRAPHS/ablation/adaptation_off.ron"),
        (name: "adapt", graph: "GRAPHS/push_in_place_adapt.ron", set: ["seed=3"]),
    ],
    axes: [
        Template(name: "mass", template: "blocks.robot.params.mass_scale={}", values: ["1.0", "1.05"]),
    ],
    metrics: [Fell, TimeToFall, MaxInclination, TouchDowns(), FootstepModifications(),
              Rmse(name: "rate", truth: "robot.true_inclination_rate_rad_per_s", estimate: "robot.inclination_rate_rad_per_s", from_s: 0.5)],
)"#;

fn run_table(sw: &Sweep, threads: usize, shard: Option<Shard>) -> Table {
    let runs: Vec<_> = sw.runs().into_iter().filter(|r| shard.is_none_or(|s| s.contains(r.index))).collect();
    let out = run_all(sw, &runs, &ExecOptions { threads, progress: false, duration_s: None });
    csv::table(sw, &out)
}

#[test]
fn csv_rows_are_complete_deterministic_and_independent_of_threads() {
    let sw = sweep(SMALL);
    let a = run_table(&sw, 1, None);
    let b = run_table(&sw, 2, None);
    assert_eq!(a.to_csv(), b.to_csv(), "1 thread vs 2 threads");
    assert_eq!(
        a.header,
        [
            "run",
            "variant",
            "mass",
            "seed",
            "status",
            "fell",
            "fell_at_s",
            "time_to_fall_s",
            "max_phi_x_rad",
            "max_phi_y_rad",
            "touch_downs",
            "footstep_modifications",
            "rate_rmse_x",
            "rate_rmse_y",
            "hash",
            "command",
            "error"
        ]
    );
    assert_eq!(a.rows.len(), 4);
    let csv_text = a.to_csv();
    // Round trip through the CSV text.
    assert_eq!(Table::parse(&csv_text, "sweep.csv").unwrap(), a);
    for (i, r) in a.rows.iter().enumerate() {
        assert_eq!(a.get(r, "run"), i.to_string());
        assert_eq!(a.get(r, "variant"), if i < 2 { "off" } else { "adapt" });
        assert_eq!(a.get(r, "mass"), if i % 2 == 0 { "1.0" } else { "1.05" });
        assert_eq!(a.get(r, "status"), "ok", "{r:?}");
        // 0.8 s of standing/first step: nobody falls, small tilt.
        assert_eq!(a.get(r, "fell"), "0");
        assert_eq!(a.get(r, "fell_at_s"), "");
        let phi: f64 = a.get(r, "max_phi_x_rad").parse().unwrap();
        assert!(phi.is_finite() && phi < 0.05, "{phi}");
        // The IMU model is noisy: raw-vs-true rate RMSE is small but not zero.
        let rmse: f64 = a.get(r, "rate_rmse_x").parse().unwrap();
        assert!(rmse > 0.0 && rmse < 0.05, "{rmse}");
        assert_eq!(a.get(r, "hash").len(), 16);
        let cmd = a.get(r, "command");
        assert!(cmd.starts_with("gaitflow run "), "{cmd}");
        assert!(cmd.contains(&format!("--set blocks.robot.params.mass_scale={}", a.get(r, "mass"))), "{cmd}");
        assert!(cmd.contains(&format!("seed={}", a.get(r, "seed"))) && cmd.ends_with("--duration 0.8"), "{cmd}");
    }
    // The adaptation variant's override reaches the run; off has no adaptation wire.
    assert_eq!(a.get(&a.rows[2], "seed"), "3");
    assert_eq!(a.get(&a.rows[0], "footstep_modifications"), "");
    assert_eq!(a.get(&a.rows[2], "footstep_modifications"), "0");
    // Different mass → different run.
    assert_ne!(a.get(&a.rows[0], "hash"), a.get(&a.rows[1], "hash"));
    let s = csv::summary(&a);
    assert!(s.contains("off") && s.contains("adapt"), "{s}");
}

#[test]
fn one_rows_command_reproduces_the_run_bit_for_bit() {
    let sw = sweep(SMALL);
    let t = run_table(&sw, 2, None);
    let row = &t.rows[3];
    let (graph, sets, dur) = parse_command(t.get(row, "command")).unwrap();
    let o = run_one(&sw, Path::new(&graph), &sets, dur, None, false);
    assert_eq!(o.status, "ok");
    assert_eq!(o.hash, t.get(row, "hash"), "result hash of the re-run");
    assert_eq!(o.seed.map(|s| s.to_string()).as_deref(), Some(t.get(row, "seed")));
    let cols: Vec<&String> = t.header.iter().skip(5).take(o.values.len()).collect();
    for (c, v) in cols.iter().zip(&o.values) {
        assert_eq!(v, t.get(row, c), "column {c}");
    }
}

#[test]
fn shards_merged_equal_the_full_sweep() {
    let sw = sweep(SMALL);
    let full = run_table(&sw, 2, None);
    let s1 = run_table(&sw, 1, Some(Shard::parse("1/3").unwrap()));
    let s2 = run_table(&sw, 1, Some(Shard::parse("2/3").unwrap()));
    let s3 = run_table(&sw, 1, Some(Shard::parse("3/3").unwrap()));
    assert_eq!(s1.rows.len() + s2.rows.len() + s3.rows.len(), 4);
    // Through the CSV text, as `gaitflow sweep merge` does, in any order.
    let parse = |t: &Table, n: &str| (n.to_string(), Table::parse(&t.to_csv(), n).unwrap());
    let merged = merge(&[parse(&s3, "c.csv"), parse(&s1, "a.csv"), parse(&s2, "b.csv")]).unwrap();
    assert_eq!(merged.to_csv(), full.to_csv());
    // The same shard twice is harmless; a contradicting row is an error.
    let twice = merge(&[parse(&s1, "a.csv"), parse(&s1, "a2.csv")]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(twice.to_csv(), s1.to_csv(), "the same shard twice merges to that shard, each run once");
    let again = merge(&[parse(&s2, "b.csv"), parse(&s1, "a.csv"), parse(&s3, "c.csv"), parse(&s2, "b2.csv")]).unwrap();
    assert_eq!(again.to_csv(), full.to_csv(), "a repeated shard among all three changes nothing");
    let mut bad = s1.clone();
    bad.rows[0][4] = "fault".into();
    let e = merge(&[parse(&s1, "a.csv"), parse(&bad, "bad.csv")]).unwrap_err().to_string();
    assert!(e.contains("run 0") && e.contains("bad.csv"), "{e}");
    for bad in ["0/3", "4/3", "2", "a/b"] {
        assert!(Shard::parse(bad).unwrap_err().to_string().contains("K/N"), "{bad}");
    }
}

#[test]
fn failed_runs_are_rows_with_a_status_and_the_sweep_goes_on() {
    let sw = sweep(
        r#"(
        duration_s: 0.6,
        variants: [
            (name: "typo", graph: "GRAPHS/push_in_place.ron", set: ["blocks.robot.params.no_such_param=1.0"]),
            (name: "nomonitor", graph: "GRAPHS/demo_pid.ron"),
            (name: "good", graph: "GRAPHS/push_in_place.ron"),
        ],
        axes: [Seeds([1, 2])],
    )"#,
    );
    let t = run_table(&sw, 2, None);
    assert_eq!(t.rows.len(), 6);
    let st: Vec<&str> = t.rows.iter().map(|r| t.get(r, "status")).collect();
    assert_eq!(st, ["build_error", "build_error", "build_error", "build_error", "ok", "ok"]);
    assert!(t.get(&t.rows[0], "error").contains("no_such_param"), "{}", t.get(&t.rows[0], "error"));
    assert!(t.get(&t.rows[2], "error").contains("WalkingMonitor"), "{}", t.get(&t.rows[2], "error"));
    assert_eq!(t.get(&t.rows[2], "hash"), "", "no result hash for a failed run");
    assert_eq!(t.get(&t.rows[4], "seed"), "1");
    assert_eq!(t.get(&t.rows[5], "seed"), "2");
    // A seed changes the sensor noise, so the runs differ.
    assert_ne!(t.get(&t.rows[4], "hash"), t.get(&t.rows[5], "hash"));
    let s = csv::summary(&t);
    assert!(s.lines().any(|l| l.starts_with("typo") && l.contains(" 2 ")), "{s}");
}

fn spec(lo: f64, hi: f64, tol: f64, min: f64) -> BisectSpec {
    BisectSpec { lo_ns: lo, hi_ns: hi, tolerance_ns: tol, min_survival: min }
}

#[test]
fn bisection_brackets_the_threshold_of_monotone_criteria() {
    // A step at 23.3 N s: the bracket holds it and is within the tolerance.
    let b = bisect(&spec(0.0, 60.0, 1.0, 1.0), |x| if x <= 23.3 { 1.0 } else { 0.0 });
    let (s, f) = (b.survived_ns.unwrap(), b.failed_ns.unwrap());
    assert!(s <= 23.3 && 23.3 < f && f - s <= 1.0, "{b:?}");
    // hi, lo, then ceil(log2(60 / 1)) = 6 halvings.
    assert_eq!(b.evaluated.len(), 8, "{:?}", b.evaluated);
    // A fraction criterion: survival falls linearly 1 → 0 over [10, 30]; 50 % at 20.
    let b = bisect(&spec(0.0, 40.0, 0.5, 0.5), |x| ((30.0 - x) / 20.0).clamp(0.0, 1.0));
    let (s, f) = (b.survived_ns.unwrap(), b.failed_ns.unwrap());
    assert!(s <= 20.0 && 20.0 < f && f - s <= 0.5 && b.survival_at_survived >= 0.5 && b.survival_at_failed < 0.5, "{b:?}");
    // Edges: survives everything; survives nothing.
    let all = bisect(&spec(0.0, 40.0, 1.0, 1.0), |_| 1.0);
    assert_eq!((all.survived_ns, all.failed_ns, all.evaluated.len()), (Some(40.0), None, 1));
    let none = bisect(&spec(5.0, 40.0, 1.0, 1.0), |_| 0.0);
    assert_eq!((none.survived_ns, none.failed_ns), (None, Some(5.0)));
}

#[test]
fn push_axis_expands_directions_timings_and_bisection_groups() {
    let sw = sweep(
        r#"(
        duration_s: 1.0,
        variants: [(name: "a", graph: "GRAPHS/push_in_place.ron")],
        axes: [
            Set(name: "gait", values: [(label: "in_place"), (label: "fwd", set: ["blocks.planner.params.swing_height_m=0.07"])]),
            Push((impulse_ns: [10.0, 0.0], direction_deg: [0.0, 90.0], timing: Phases(reference_s: 5.8, period_s: 0.8, phases: [0.0, 0.5]))),
            Seeds([1, 2]),
        ],
        bisect: Some((lo_ns: 0.0, hi_ns: 40.0, tolerance_ns: 2.0)),
    )"#,
    );
    let sc = sw.scenarios();
    assert_eq!(sc.len(), 2 * 2 * 2 * 2 * 2);
    // First: in place, 10 N s (70.0 N peak of a 0.2244 s half-sine), 0°, phase 0, seed 1.
    let s0 = &sc[0];
    assert_eq!(s0.labels.iter().find(|l| l.0 == "push_peak_n").unwrap().1, "69.999836");
    assert!(s0.set.iter().any(|s| s.contains("start_s: 5.8,") && s.contains("direction_rad: 0.0")), "{:?}", s0.set);
    assert_eq!(s0.set.last().unwrap(), "seed=1");
    assert_eq!(sc[2].labels.iter().find(|l| l.0 == "push_start_s").unwrap().1, "6.2");
    // Zero impulse: no push at all, no push start for the time to fall.
    let z = sc.iter().find(|s| s.impulse_ns == Some(0.0)).unwrap();
    assert!(z.set.contains(&"blocks.robot.params.pushes=[]".to_string()) && z.push_start_s.is_none());
    // Bisection groups: gait × direction (seeds and timings are the members).
    let keys = sw.bisect_keys();
    assert_eq!(keys.len(), 4);
    let members = sw.scenarios_at(12.0).into_iter().filter(|s| gaitflow::sweep::spec::group_key(s) == keys[1]).count();
    assert_eq!(members, 4);
}

#[test]
fn bad_sweep_files_give_located_errors() {
    let err = |text: &str| match Sweep::parse(&text.replace("GRAPHS", &graphs().display().to_string()), Path::new("bad.ron")) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => format!("{e:#}"),
    };
    let e = err("(\n  duration_s: 1.0,\n  variants: [],\n  metrix: [],\n)");
    assert!(e.starts_with("bad.ron:4:") && e.contains("metrix") && e.contains("metrics"), "{e}");
    let e = err("(duration_s: 1.0, variants: [])");
    assert!(e.contains("at least one variant"), "{e}");
    let e = err(r#"(duration_s: 1.0, variants: [(name: "x", graph: "nope.ron")])"#);
    assert!(e.contains("nope.ron") && e.contains("does not exist"), "{e}");
    let e = err(r#"(duration_s: -1.0, variants: [(name: "x", graph: "GRAPHS/push_in_place.ron")])"#);
    assert!(e.contains("duration_s") && e.contains("-1"), "{e}");
    let e = err(r#"(duration_s: 1.0, variants: [(name: "x", graph: "GRAPHS/push_in_place.ron", set: ["seed"])])"#);
    assert!(e.contains("PATH=VALUE") && e.contains("\"seed\""), "{e}");
    let e = err(r#"(duration_s: 1.0, variants: [(name: "x", graph: "GRAPHS/push_in_place.ron")],
        axes: [Push((impulse_ns: [10.0], peak_force_n: [70.0], direction_deg: [0.0], timing: Times([5.8])))])"#);
    assert!(e.contains("axes[0]") && e.contains("both"), "{e}");
    let e = err(r#"(duration_s: 1.0, variants: [(name: "x", graph: "GRAPHS/push_in_place.ron")],
        bisect: Some((lo_ns: 0.0, hi_ns: 10.0, tolerance_ns: 1.0)))"#);
    assert!(e.contains("bisect") && e.contains("Push axis"), "{e}");
    let e = err(
        r#"(duration_s: 1.0, variants: [(name: "x", graph: "GRAPHS/push_in_place.ron"), (name: "x", graph: "GRAPHS/push_in_place.ron")])"#,
    );
    assert!(e.contains("duplicate variant name"), "{e}");
}

#[test]
fn plots_are_written_as_svg_and_png() {
    let t = Table {
        header: ["run", "variant", "push_impulse_ns", "status", "fell", "rate_rmse_x"].map(String::from).to_vec(),
        rows: [
            ["0", "off", "10", "ok", "0", "0.01"],
            ["1", "off", "20", "ok", "1", "0.02"],
            ["2", "on", "10", "ok", "0", "0.015"],
            ["3", "on", "20", "ok", "0", "0.01"],
        ]
        .iter()
        .map(|r| r.map(String::from).to_vec())
        .collect(),
    };
    assert_eq!(
        gaitflow::sweep::plot::survival_series(&t),
        vec![("off".to_string(), vec![(10.0, 1.0), (20.0, 0.0)]), ("on".to_string(), vec![(10.0, 1.0), (20.0, 1.0)])]
    );
    let dir = tempfile::tempdir().unwrap();
    let files = gaitflow::sweep::plot::write_plots(dir.path(), &t, &[], "robot.inclination_rad").unwrap();
    let names: Vec<String> = files.iter().map(|f| f.file_name().unwrap().to_string_lossy().to_string()).collect();
    assert_eq!(names, ["survival.svg", "survival.png", "rmse_rate_rmse_x.svg", "rmse_rate_rmse_x.png"]);
    let svg = std::fs::read_to_string(&files[0]).unwrap();
    assert!(svg.contains("<svg") && svg.contains("survival vs push impulse"), "{svg}");
    // The PNGs carry their text (the bundled font): the title's glyphs in rows 22..46, where a
    // chart without text has only its frame's two sides.
    for png in [&files[1], &files[3]] {
        let mut reader = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(png).unwrap())).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        let px = if info.color_type == png::ColorType::Rgba { 4 } else { 3 };
        let row = info.width as usize * px;
        let dark = buf[22 * row..46 * row].chunks(px).filter(|p| p[..3].iter().all(|c| *c < 128)).count();
        assert!(dark > 200, "{}: only {dark} dark pixels where the title is", png.display());
    }
}

#[test]
fn cli_lists_runs_and_merges_shards() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("s.ron");
    std::fs::write(&f, SMALL.replace("GRAPHS", &graphs().display().to_string())).unwrap();
    let bin = env!("CARGO_BIN_EXE_gaitflow");
    let out = std::process::Command::new(bin).args(["sweep", f.to_str().unwrap(), "--list", "--shard", "2/2"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    let idx: Vec<&str> = text.lines().map(|l| l.split(' ').next().unwrap()).collect();
    assert_eq!(idx, ["1", "3"], "{text}");
    let a = dir.path().join("a.csv");
    let b = dir.path().join("b.csv");
    std::fs::write(&a, "run,variant,status\n2,x,ok\n0,x,ok\n").unwrap();
    std::fs::write(&b, "run,variant,status\n1,y,fault\n").unwrap();
    let all = dir.path().join("all.csv");
    let out = std::process::Command::new(bin).args(["sweep", "merge"]).arg(&a).arg(&b).arg("-o").arg(&all).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(std::fs::read_to_string(&all).unwrap(), "run,variant,status\n0,x,ok\n1,y,fault\n2,x,ok\n");
}

#[test]
fn cli_prints_progress_lines_into_a_log_when_stderr_is_not_a_terminal() {
    // 40 short runs of the PID demo: stderr is a pipe here, as in a batch job's log.
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("p.ron");
    let seeds: Vec<String> = (1..=40).map(|s| s.to_string()).collect();
    std::fs::write(
        &f,
        format!(
            "(duration_s: 0.05, variants: [(name: \"pid\", graph: {:?})], axes: [Seeds([{}])], metrics: [Final(column: \"u\", wire: \"pid.u\")])",
            graphs().join("demo_pid.ron").display().to_string(),
            seeds.join(", ")
        ),
    )
    .unwrap();
    let bin = env!("CARGO_BIN_EXE_gaitflow");
    let out = std::process::Command::new(bin)
        .args(["sweep", f.to_str().unwrap(), "-j", "2", "-o"])
        .arg(dir.path().join("p.csv"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("sweep: ")).collect();
    // A line every 5 % of the 40 runs (every 2 runs).
    assert_eq!(lines.len(), 20, "{err}");
    assert!(lines[0].starts_with("sweep: 2/40 runs (5%), "), "{}", lines[0]);
    assert!(lines[19].starts_with("sweep: 40/40 runs (100%), ") && lines[19].contains("ETA"), "{}", lines[19]);
    // --quiet: none.
    let out =
        std::process::Command::new(bin).args(["sweep", f.to_str().unwrap(), "-q", "-o"]).arg(dir.path().join("q.csv")).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).lines().all(|l| !l.starts_with("sweep: ")), "{}", String::from_utf8_lossy(&out.stderr));
}
