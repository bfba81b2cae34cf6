//! `gaitflow tune`: the PID gains of the demo come back from a golden recording made with
//! known gains (within 1 %); the log is byte-identical with 1 and 2 threads, after an
//! interruption and resume, and through the cluster round trip (`--ask` a generation as a
//! sweep, run it in two shards, merge, `--tell`); bad tune files get located errors.

use gaitflow::sweep::csv::Table;
use gaitflow::tune::{Options, cli};
use std::path::{Path, PathBuf};

fn tune_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/tune")
}

/// The shipped PID tune file with its graph path made absolute, `edit` applied, written into
/// `dir`.
fn pid_file(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(tune_dir().join("pid_golden.ron")).unwrap();
    let g = tune_dir().join("demo_pid_vs_golden.ron");
    let text = text.replace("graph: \"demo_pid_vs_golden.ron\"", &format!("graph: {:?}", g.display().to_string()));
    let p = dir.join("pid.ron");
    std::fs::write(&p, edit(text)).unwrap();
    p
}

fn budget(gens: usize) -> impl Fn(String) -> String {
    move |t: String| t.replace("budget: (generations: Some(40))", &format!("budget: (generations: Some({gens}))"))
}

fn opts(file: &Path, log: &Path) -> Options {
    Options { file: file.to_path_buf(), log: Some(log.to_path_buf()), threads: 1, no_validate: true, ..Default::default() }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn pid_gains_come_back_within_1_percent_from_a_golden_recording() {
    let dir = tempfile::tempdir().unwrap();
    let f = pid_file(dir.path(), |t| t);
    let log = dir.path().join("pid-tune.csv");
    let out =
        cli(&Options { file: f.clone(), log: Some(log.clone()), threads: 2, ..Default::default() }).unwrap_or_else(|e| panic!("{e:#}"));
    let t = Table::parse(&read(&log), "log").unwrap();
    assert_eq!(t.rows.len(), 40 * 7, "40 generations of λ = 7");
    let best = t
        .rows
        .iter()
        .min_by(|a, b| t.get(a, "objective").parse::<f64>().unwrap().total_cmp(&t.get(b, "objective").parse::<f64>().unwrap()))
        .unwrap();
    let g = |k: &str| t.get(best, &format!("blocks.pid.params.{k}")).parse::<f64>().unwrap();
    let (kp, ki, kd) = (g("kp"), g("ki"), g("kd"));
    for (name, got, want) in [("kp", kp, 400.0), ("ki", ki, 800.0), ("kd", kd, 40.0)] {
        let rel = (got / want - 1.0).abs();
        assert!(rel <= 0.01, "{name} = {got}, known {want}: relative error {rel:.4} > 1 %\n{out}");
    }
    // The start was far off: a third to a half of the known gains.
    let first = &t.rows[0];
    assert!(t.get(first, "objective").parse::<f64>().unwrap() > 100.0 * t.get(best, "objective").parse::<f64>().unwrap());
    // The ablation graph carries the best gains and loads.
    let best_graph = dir.path().join("pid-best.ron");
    let spec = gaitflow::framework::load_file(&best_graph, &[]).unwrap_or_else(|e| panic!("{e}"));
    let pid = spec.blocks.iter().find(|b| b.name == "pid").unwrap();
    let params = pid.params.text.replace(' ', "");
    assert!(params.contains(&format!("kp:{kp:?}")), "{params}");
    assert!(params.contains(&format!("kd:{kd:?}")), "{params}");
    // The convergence plot and the validation table: on the validation loop (no disturbance,
    // its own golden recording) the tuned gains are > 100x closer than the initial ones.
    assert!(read(&dir.path().join("pid-convergence.svg")).contains("best so far"));
    let v = Table::parse(&read(&dir.path().join("pid-validation.csv")), "validation").unwrap();
    let obj = |set: &str, p: &str| {
        let r = v.rows.iter().find(|r| v.get(r, "set") == set && v.get(r, "params") == p).unwrap_or_else(|| panic!("{set} {p}"));
        v.get(r, "objective").parse::<f64>().unwrap()
    };
    assert!(obj("validation", "best") * 100.0 < obj("validation", "initial"), "{v:?}");
    assert_eq!(obj("training", "best"), t.get(best, "objective").parse::<f64>().unwrap());
}

#[test]
fn the_log_is_byte_identical_with_1_and_2_threads() {
    let dir = tempfile::tempdir().unwrap();
    // Two runs per candidate (disturbance amplitudes), so the threads share candidates' runs.
    let f = pid_file(dir.path(), |t| {
        budget(5)(t).replace(
            "training: [],",
            "training: [Template(name: \"amp\", template: \"blocks.disturbance.params.amplitude={}\", values: [\"2.0\", \"1.0\"])],",
        )
    });
    let (a, b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
    cli(&opts(&f, &a)).unwrap();
    cli(&Options { threads: 2, ..opts(&f, &b) }).unwrap();
    assert_eq!(read(&a), read(&b));
    assert_eq!(Table::parse(&read(&a), "a").unwrap().rows.len(), 35);
}

#[test]
fn an_interrupted_run_resumes_to_the_uninterrupted_result() {
    let dir = tempfile::tempdir().unwrap();
    let f = pid_file(dir.path(), budget(8));
    let (full, part) = (dir.path().join("full-tune.csv"), dir.path().join("part-tune.csv"));
    cli(&opts(&f, &full)).unwrap();
    // Interrupted after 3 generations, then after 2 more, then run to the end.
    let o = cli(&Options { stop_after: Some(3), ..opts(&f, &part) }).unwrap();
    assert!(o.contains("the budget is not spent"), "{o}");
    assert_eq!(Table::parse(&read(&part), "part").unwrap().rows.len(), 3 * 7);
    cli(&Options { stop_after: Some(2), ..opts(&f, &part) }).unwrap();
    cli(&opts(&f, &part)).unwrap();
    assert_eq!(read(&full), read(&part), "resumed log differs from the uninterrupted one");
    assert_eq!(read(&dir.path().join("full-best.ron")).replace("full", ""), read(&dir.path().join("part-best.ron")).replace("part", ""));
    // A log of another seed is refused, not silently continued.
    let other = pid_file(dir.path(), |t| budget(9)(t).replace("seed: 1,", "seed: 2,"));
    let e = cli(&opts(&other, &part)).unwrap_err().to_string();
    assert!(e.contains("another tune file or seed"), "{e}");
}

#[test]
fn ask_shards_merge_tell_equals_the_in_process_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let f = pid_file(d, |t| {
        budget(3)(t).replace("training: [],", "training: [Template(name: \"amp\", template: \"blocks.disturbance.params.amplitude={}\", values: [\"2.0\", \"1.0\", \"0.5\"])],")
    });
    let inproc = d.join("inproc-tune.csv");
    cli(&opts(&f, &inproc)).unwrap();
    let cluster = d.join("cluster-tune.csv");
    for g in 0..3 {
        let gen_file = d.join(format!("gen{g}.ron"));
        let o = cli(&Options { ask: Some(gen_file.clone()), ..opts(&f, &cluster) }).unwrap();
        assert!(o.contains(&format!("wrote generation {g} (7 candidates, 21 runs)")), "{o}");
        let mut parts = Vec::new();
        for k in 1..=2 {
            let part = d.join(format!("gen{g}-part{k}.csv"));
            gaitflow::sweep::cli(&gaitflow::sweep::CliOptions {
                file: gen_file.clone(),
                out: Some(part.clone()),
                shard: Some(gaitflow::sweep::Shard { k, n: 2 }),
                threads: 1,
                ..Default::default()
            })
            .unwrap_or_else(|e| panic!("{e:#}"));
            parts.push(part);
        }
        let merged = d.join(format!("gen{g}.csv"));
        assert_eq!(gaitflow::sweep::merge_files(&parts, &merged).unwrap(), 21);
        // One shard alone is not a generation.
        let e = cli(&Options { tell: vec![parts[0].clone()], ..opts(&f, &cluster) }).unwrap_err().to_string();
        assert!(e.contains("missing shards"), "{e}");
        cli(&Options { tell: vec![merged.clone()], ..opts(&f, &cluster) }).unwrap_or_else(|e| panic!("{e:#}"));
        if g == 1 {
            // Telling the same generation twice: its candidates are not the next ones.
            let e = format!("{:#}", cli(&Options { tell: vec![merged], ..opts(&f, &cluster) }).unwrap_err());
            assert!(e.contains("not generation 2"), "{e}");
        }
    }
    assert_eq!(read(&inproc), read(&cluster));
    let e = cli(&Options { ask: Some(d.join("gen3.ron")), ..opts(&f, &cluster) }).unwrap_err().to_string();
    assert!(e.contains("budget is spent"), "{e}");
}

#[test]
fn bad_tune_files_get_located_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &str, &str); 6] = [
        ("(path: \"blocks.pid.params.kp\", lo: 50.0,", "(path: \"blocks.pid.params.kp\", low: 50.0,", "pid.ron:13:"),
        (
            "lo: 50.0, hi: 2000.0",
            "lo: 3000.0, hi: 2000.0",
            "pid.ron:13:17: params[0] (blocks.pid.params.kp): expected finite bounds lo < hi",
        ),
        (
            "lo: 2.0, hi: 200.0, scale: Log",
            "lo: 0.0, hi: 200.0, scale: Log",
            "pid.ron:15:17: params[2] (blocks.pid.params.kd): a Log parameter needs lo > 0",
        ),
        ("Mean(\"position_rmse_x\")", "Mean(\"position_rmse\")", "no metric column \"position_rmse\"; the metrics give position_rmse_x"),
        ("budget: (generations: Some(40))", "budget: ()", "pid.ron:19:5: budget: give at least one of"),
        ("initial: Some(150.0)", "initial: Some(15.0)", "initial 15 is outside [50, 2000]"),
    ];
    for (from, to, want) in cases {
        let f = pid_file(dir.path(), |t| {
            assert!(t.contains(from), "{from}");
            t.replacen(from, to, 1)
        });
        let e = format!("{:#}", gaitflow::tune::spec::Tune::load(&f).unwrap_err());
        assert!(e.contains(want), "{to}: expected {want:?} in\n{e}");
    }
    // A parameter path the graph does not have fails before any run, naming the path.
    let f = pid_file(dir.path(), |t| t.replace("blocks.pid.params.kd", "blocks.pid.params.kdd"));
    let e = format!("{:#}", cli(&opts(&f, &dir.path().join("x.csv"))).unwrap_err());
    assert!(e.contains("kdd"), "{e}");
}

#[test]
fn the_cli_prints_a_progress_line_per_generation_into_a_log() {
    let dir = tempfile::tempdir().unwrap();
    let f = pid_file(dir.path(), budget(3));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gaitflow"))
        .args(["tune", f.to_str().unwrap(), "--no-validate", "-o"])
        .arg(dir.path().join("cli-tune.csv"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("tune: generation ")).collect();
    assert_eq!(lines.len(), 3, "{err}");
    assert!(lines[2].starts_with("tune: generation 3/3, 21 evaluations, best "), "{}", lines[2]);
    assert!(lines[2].contains("ETA 0m00s"), "{}", lines[2]);
    let help = std::process::Command::new(env!("CARGO_BIN_EXE_gaitflow")).args(["tune", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    for w in ["--ask", "--tell", "--stop-after", "CMA-ES", "resumes"] {
        assert!(help.contains(w), "{w} not in --help:\n{help}");
    }
}

#[test]
fn every_shipped_tune_file_loads_and_every_graph_beside_them_builds() {
    let mut tunes = 0;
    let mut files: Vec<PathBuf> = std::fs::read_dir(tune_dir()).unwrap().filter_map(|e| e.ok().map(|e| e.path())).collect();
    files.sort();
    for p in files.iter().filter(|p| p.extension().is_some_and(|e| e == "ron")) {
        let text = read(p);
        // A tune file has an objective; anything else here is a graph the tune files use.
        if text.contains("objective:") {
            let t = gaitflow::tune::spec::Tune::load(p).unwrap_or_else(|e| panic!("{e:#}"));
            let g = gaitflow::framework::load_file(&t.graph, &t.candidate_sets(&t.initial_values()))
                .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            gaitflow::framework::build(g, &gaitflow::registry()).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            assert!(t.validation.is_some(), "{}: declare a validation set", p.display());
            tunes += 1;
        } else {
            let g = gaitflow::framework::load_file(p, &[]).unwrap_or_else(|e| panic!("{e}"));
            gaitflow::framework::build(g, &gaitflow::registry()).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        }
    }
    // PID to a golden log, feedforward learning, push recovery, and the lateral prediction fit
    // with its widened second round.
    assert_eq!(tunes, 5, "one tune file per demonstration");
}

/// A tune file on the push graph with a bisecting objective and a filtered constraint.
fn push_tune(dir: &Path, objective: &str) -> gaitflow::tune::spec::Tune {
    let g = Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/push_in_place_adapt.ron");
    let text = format!(
        r#"(
    graph: {:?},
    duration_s: 9.0,
    metrics: [Fell, MaxInclination],
    bisect: Some((lo_ns: 6.0, hi_ns: 30.0, tolerance_ns: 3.0)),
    params: [(path: "blocks.stab.params.kp_x_nm_per_rad", lo: 750.0, hi: 3000.0)],
    objective: {objective},
    constraints: [(value: Max("max_phi_x_rad"), at_most: Some(0.1), when: [("push_dir_deg", "0")])],
    budget: (generations: Some(2)),
    training: [Push((direction_deg: [0.0, 90.0], timing: Times([5.8]))), Seeds([1, 2])],
    validation: [Push((direction_deg: [45.0], timing: Times([5.8])))],
)"#,
        g.display().to_string()
    );
    let p = dir.join("push.ron");
    std::fs::write(&p, text).unwrap();
    gaitflow::tune::spec::Tune::load(&p).unwrap_or_else(|e| panic!("{e:#}"))
}

fn table(header: &[&str], rows: &[&[&str]]) -> Table {
    Table {
        header: header.iter().map(|s| s.to_string()).collect(),
        rows: rows.iter().map(|r| r.iter().map(|s| s.to_string()).collect()).collect(),
    }
}

#[test]
fn objectives_and_constraints_reduce_the_sweep_tables_as_documented() {
    let dir = tempfile::tempdir().unwrap();
    let t = push_tune(dir.path(), "Maximize(SurvivedImpulse)");
    let cands = vec![("g0c0".to_string(), vec![1000.0]), ("g0c1".to_string(), vec![2000.0])];
    let set = |x: f64| format!("--set blocks.stab.params.kp_x_nm_per_rad={x:?}");
    let (c0, c1) = (set(1000.0), set(2000.0));
    let h = ["run", "variant", "push_dir_deg", "seed", "status", "fell", "max_phi_x_rad", "max_phi_y_rad", "hash", "command", "error"];
    let runs = table(
        &h,
        &[
            &["0", "g0c0", "0", "1", "ok", "0", "0.05", "0.01", "a", &c0, ""],
            &["1", "g0c0", "90", "1", "ok", "1", "0.30", "0.01", "b", &c0, ""],
            &["2", "g0c1", "0", "1", "ok", "0", "0.20", "0.01", "c", &c1, ""],
            &["3", "g0c1", "90", "1", "ok", "0", "0.02", "0.01", "d", &c1, ""],
        ],
    );
    let bh = [
        "task",
        "variant",
        "push_dir_deg",
        "survived_ns",
        "failed_ns",
        "survival_at_survived",
        "survival_at_failed",
        "runs_per_impulse",
        "failed_runs",
        "tolerance_ns",
        "min_survival",
    ];
    let bis = table(
        &bh,
        &[
            &["0", "g0c0", "0", "12", "15", "1", "0", "2", "0", "3", "1"],
            &["1", "g0c0", "90", "", "6", "", "0", "2", "0", "3", "1"],
            &["2", "g0c1", "0", "21", "24", "1", "0", "2", "0", "3", "1"],
            &["3", "g0c1", "90", "18", "21", "1", "0", "2", "0", "3", "1"],
        ],
    );
    let e = gaitflow::tune::evaluate(&t, &cands, &runs, Some(&bis)).unwrap();
    // Mean survived impulse over the directions; "not even lo" counts as lo (6).
    assert_eq!(e[0].objective, Some((12.0 + 6.0) / 2.0));
    assert_eq!(e[1].objective, Some((21.0 + 18.0) / 2.0));
    // The constraint looks at the 0° runs only: 0.05 <= 0.1 (feasible), 0.20 (violated by 0.1).
    assert_eq!(e[0].violation, 0.0);
    assert!((e[1].violation - 0.1).abs() < 1e-12, "{}", e[1].violation);
    assert_eq!(e[0].summary.iter().find(|(c, _)| c == "mean_fell").unwrap().1, "0.5");
    assert_eq!(e[1].summary.iter().find(|(c, _)| c == "mean_survived_ns").unwrap().1, "19.5");
    // Results of other parameters are refused.
    let other = vec![("g0c0".to_string(), vec![1500.0]), cands[1].clone()];
    let err = gaitflow::tune::evaluate(&t, &other, &runs, Some(&bis)).unwrap_err().to_string();
    assert!(err.contains("was not run with `--set blocks.stab.params.kp_x_nm_per_rad=1500.0`"), "{err}");
    // A failed run: no objective (ranked last).
    let mut bad = runs.clone();
    bad.rows[3][4] = "fault".into();
    assert_eq!(gaitflow::tune::evaluate(&t, &cands, &bad, Some(&bis)).unwrap()[1].objective, None);
    // FallFraction and MinSurvivedImpulse.
    let t2 = push_tune(dir.path(), "Minimize(FallFraction)");
    assert_eq!(gaitflow::tune::evaluate(&t2, &cands, &runs, Some(&bis)).unwrap()[0].objective, Some(0.5));
    let t3 = push_tune(dir.path(), "Maximize(MinSurvivedImpulse)");
    assert_eq!(gaitflow::tune::evaluate(&t3, &cands, &runs, Some(&bis)).unwrap()[1].objective, Some(18.0));
    // A bisecting objective needs a Push axis in the validation set.
    let f = dir.path().join("push.ron");
    std::fs::write(&f, read(&f).replace("validation: [Push((direction_deg: [45.0], timing: Times([5.8])))]", "validation: [Seeds([3])]"))
        .unwrap();
    let e = format!("{:#}", gaitflow::tune::spec::Tune::load(&f).unwrap_err());
    assert!(e.contains("the validation set needs a Push axis"), "{e}");
}

#[test]
fn a_bisecting_generation_through_shards_equals_the_in_process_one() {
    // Two candidates, one push direction and timing, impulses 6 / 30 / 18 N s: 6 walking runs.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let g = Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/push_in_place_adapt.ron");
    let f = d.join("push.ron");
    std::fs::write(
        &f,
        format!(
            r#"(
    graph: {:?},
    duration_s: 8.0,
    metrics: [Fell, MaxInclination],
    bisect: Some((lo_ns: 6.0, hi_ns: 30.0, tolerance_ns: 12.0)),
    params: [(path: "blocks.stab.params.kp_x_nm_per_rad", lo: 750.0, hi: 3000.0, scale: Log, initial: Some(1500.0))],
    objective: Maximize(SurvivedImpulse),
    budget: (generations: Some(1)),
    optimizer: (population: Some(2)),
    training: [Push((direction_deg: [0.0], timing: Times([5.8]))), Seeds([1])],
    validation: [Push((direction_deg: [90.0], timing: Times([5.8])))],
)"#,
            g.display().to_string()
        ),
    )
    .unwrap();
    let inproc = d.join("inproc-tune.csv");
    cli(&Options { threads: 2, ..opts(&f, &inproc) }).unwrap_or_else(|e| panic!("{e:#}"));
    let cluster = d.join("cluster-tune.csv");
    let gen_file = d.join("gen0.ron");
    let o = cli(&Options { ask: Some(gen_file.clone()), ..opts(&f, &cluster) }).unwrap();
    assert!(o.contains("2 candidates, 2 bisection tasks"), "{o}");
    let (mut runs, mut bis) = (Vec::new(), Vec::new());
    for k in 1..=2 {
        let part = d.join(format!("part{k}.csv"));
        gaitflow::sweep::cli(&gaitflow::sweep::CliOptions {
            file: gen_file.clone(),
            out: Some(part.clone()),
            shard: Some(gaitflow::sweep::Shard { k, n: 2 }),
            threads: 1,
            bisect: true,
            ..Default::default()
        })
        .unwrap_or_else(|e| panic!("{e:#}"));
        runs.push(part);
        bis.push(d.join(format!("part{k}-bisect.csv")));
    }
    let (mr, mb) = (d.join("merged.csv"), d.join("merged-bisect.csv"));
    gaitflow::sweep::merge_files(&runs, &mr).unwrap();
    assert_eq!(gaitflow::sweep::merge_files(&bis, &mb).unwrap(), 2);
    let e = cli(&Options { tell: vec![mr.clone()], ..opts(&f, &cluster) }).unwrap_err().to_string();
    assert!(e.contains("needs the merged bisection CSV"), "{e}");
    cli(&Options { tell: vec![mr, mb], ..opts(&f, &cluster) }).unwrap_or_else(|e| panic!("{e:#}"));
    assert_eq!(read(&inproc), read(&cluster));
    let t = Table::parse(&read(&inproc), "log").unwrap();
    assert!(t.rows.iter().all(|r| ["6", "18", "30"].contains(&t.get(r, "objective"))), "{:?}", t.rows);
}

#[test]
fn a_tune_file_can_take_a_variant_of_a_training_sweep_and_a_validation_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let sweeps = Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/sweeps");
    let text = |variant: &str| {
        format!(
            r#"(
    sweep: {:?},
    variant: Some({variant:?}),
    validation_sweep: Some({:?}),
    params: [(path: "blocks.adapt.params.sagittal.s_p", lo: 0.2, hi: 8.0, scale: Log, initial: Some(1.3))],
    objective: Maximize(SurvivedImpulse),
    budget: (generations: Some(1)),
)"#,
            sweeps.join("push_recovery.ron").display().to_string(),
            sweeps.join("push_recovery_more.ron").display().to_string()
        )
    };
    let f = dir.path().join("t.ron");
    std::fs::write(&f, text("problem_a_decoupled")).unwrap();
    let t = gaitflow::tune::spec::Tune::load(&f).unwrap_or_else(|e| panic!("{e:#}"));
    assert!(t.graph.ends_with("graphs/push_in_place_adapt.ron"), "{}", t.graph.display());
    let train = gaitflow::sweep::Sweep::load(&sweeps.join("push_recovery.ron")).unwrap();
    let val = gaitflow::sweep::Sweep::load(&sweeps.join("push_recovery_more.ron")).unwrap();
    assert_eq!(format!("{:?}", t.training), format!("{:?}", train.spec.axes));
    assert_eq!(format!("{:?}", t.validation.as_ref().unwrap()), format!("{:?}", val.spec.axes));
    assert_eq!(t.duration_s, train.spec.duration_s);
    assert!(t.bisect.is_some());
    std::fs::write(&f, text("problem_b")).unwrap();
    let e = format!("{:#}", gaitflow::tune::spec::Tune::load(&f).unwrap_err());
    assert!(e.contains("t.ron:3:") && e.contains("has no variant \"problem_b\"; it has adaptation_off, problem_a_decoupled"), "{e}");
}
