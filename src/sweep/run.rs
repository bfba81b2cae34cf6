//! Executing runs: one independent, deterministic lockstep run per (variant × scenario),
//! in parallel on a rayon pool; a failed load/build, a block fault or a panic becomes a row
//! with that status and never stops the sweep.

use super::spec::{Metric, RunSpec, Scenario, Sweep, fmt_g};
use gaitflow_framework::golden::Recording;
use gaitflow_framework::{RunOptions, build, load_file};
use rayon::prelude::*;
use std::path::Path;

/// The result of one run (one CSV row).
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub index: usize,
    pub variant: String,
    pub labels: Vec<(String, String)>,
    /// The graph seed the run used.
    pub seed: Option<u64>,
    /// `ok`, `load_error`, `build_error`, `fault` (a block reported an error), `panic`,
    /// `nonfinite` (a metric came out NaN/∞).
    pub status: String,
    pub error: String,
    /// Metric columns (see [`metric_columns`]); empty text = not available.
    pub values: Vec<String>,
    /// `Some(true)` when the monitor saw a fall.
    pub fell: Option<bool>,
    /// FNV-1a 64 of the recorded metric wires (topics, times, values).
    pub hash: String,
    /// The `gaitflow run` command line that reproduces the run.
    pub command: String,
    /// Wall seconds (not in the CSV: it differs between runs).
    pub wall_s: f64,
    /// In-memory trace `(t, components)` of the plot wire, for the runs chosen in `plots`.
    pub trace: Option<Vec<(f64, Vec<f64>)>>,
    /// Top view `(x, y)` of the feet for the runs chosen in `plots.footstep_runs`: ideal
    /// right, ideal left, modified right, modified left (empty where a wire is missing).
    pub feet: Option<[Vec<(f64, f64)>; 4]>,
}

/// Metric columns of a sweep, in CSV order.
pub fn metric_columns(sw: &Sweep) -> Vec<String> {
    let mut c = Vec::new();
    for m in &sw.spec.metrics {
        match m {
            Metric::Fell => c.push("fell".into()),
            Metric::TimeToFall => c.extend(["fell_at_s".into(), "time_to_fall_s".into()]),
            Metric::MaxInclination => c.extend(["max_phi_x_rad".into(), "max_phi_y_rad".into()]),
            Metric::Distance => c.extend(["distance_x_m".into(), "distance_y_m".into()]),
            Metric::TouchDowns { .. } => c.push("touch_downs".into()),
            Metric::FootstepModifications { .. } => c.push("footstep_modifications".into()),
            Metric::Rmse { name, components, .. } => {
                for i in 0..*components {
                    c.push(format!("{name}_rmse_{}", component(i)));
                }
            }
            Metric::Final { column, .. } => c.push(column.clone()),
            Metric::BlockTiming { blocks } => {
                for b in blocks {
                    c.extend([format!("time_{b}_mean_us"), format!("time_{b}_max_us")]);
                }
            }
        }
    }
    c
}

fn component(i: usize) -> String {
    ["x", "y", "z", "3", "4", "5"][i].to_string()
}

/// The wires a sweep records in memory (`block.port`).
pub fn recorded_wires(sw: &Sweep, trace: bool) -> Vec<String> {
    let m = &sw.spec.monitor;
    let mut w = vec![format!("{m}.fell_at_s"), format!("{m}.max_inclination_rad"), format!("{m}.distance_m")];
    for x in &sw.spec.metrics {
        match x {
            Metric::TouchDowns { wire } | Metric::FootstepModifications { wire } | Metric::Final { wire, .. } => w.push(wire.clone()),
            Metric::Rmse { truth, estimate, .. } => w.extend([truth.clone(), estimate.clone()]),
            _ => {}
        }
    }
    if trace {
        w.push(trace_wire(sw));
        if !sw.spec.plots.footstep_runs.is_empty() {
            w.extend([sw.spec.plots.ideal(), sw.spec.plots.modified()]);
        }
    }
    let mut seen = Vec::new();
    w.retain(|x| {
        let new = !seen.contains(x);
        seen.push(x.clone());
        new
    });
    w
}

/// The plotted trace wire (default `robot.inclination_rad`).
pub fn trace_wire(sw: &Sweep) -> String {
    sw.spec.plots.trace_wire.clone().unwrap_or_else(|| "robot.inclination_rad".into())
}

/// `a` quoted for a POSIX shell when needed.
pub fn shell_quote(a: &str) -> String {
    if !a.is_empty() && a.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=:+,".contains(c)) {
        a.to_string()
    } else {
        format!("'{}'", a.replace('\'', "'\\''"))
    }
}

/// Splits a command line produced by [`command_line`] (single quotes, `'\''`).
pub fn shell_split(s: &str) -> Vec<String> {
    let (mut out, mut cur, mut any, mut q) = (Vec::new(), String::new(), false, false);
    let mut it = s.chars().peekable();
    while let Some(c) = it.next() {
        match c {
            '\'' => {
                q = !q;
                any = true;
            }
            '\\' if !q => {
                if let Some(n) = it.next() {
                    cur.push(n);
                }
            }
            c if c.is_whitespace() && !q => {
                if any || !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
                any = false;
            }
            c => cur.push(c),
        }
    }
    if any || !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// The overrides of a run: the variant's, then the scenario's.
pub fn run_sets(sw: &Sweep, variant: usize, sc: &Scenario) -> Vec<String> {
    let mut s = sw.spec.variants[variant].set.clone();
    s.extend(sc.set.iter().cloned());
    s
}

/// `gaitflow run GRAPH --set ... --set seed=N --duration D`.
pub fn command_line(graph: &Path, sets: &[String], seed: Option<u64>, duration_s: f64) -> String {
    let mut parts = vec!["gaitflow".to_string(), "run".into(), shell_quote(&graph.display().to_string())];
    for s in sets {
        parts.push("--set".into());
        parts.push(shell_quote(s));
    }
    if let Some(seed) = seed
        && !sets.iter().any(|s| s.trim_start().starts_with("seed="))
    {
        parts.push("--set".into());
        parts.push(format!("seed={seed}"));
    }
    parts.push("--duration".into());
    parts.push(fmt_g(duration_s));
    parts.join(" ")
}

/// A parsed `gaitflow run` command line: graph, overrides, duration.
pub fn parse_command(cmd: &str) -> Result<(String, Vec<String>, f64), String> {
    let a = shell_split(cmd);
    if a.len() < 3 || a[0] != "gaitflow" || a[1] != "run" {
        return Err(format!("expected `gaitflow run GRAPH ...`, found {cmd:?}"));
    }
    let (mut sets, mut dur) = (Vec::new(), None);
    let mut i = 3;
    while i < a.len() {
        match (a[i].as_str(), a.get(i + 1)) {
            ("--set", Some(v)) => sets.push(v.clone()),
            ("--duration", Some(v)) => dur = Some(v.parse::<f64>().map_err(|e| format!("--duration {v:?}: {e}"))?),
            (x, _) => return Err(format!("unexpected argument {x:?} in {cmd:?}")),
        }
        i += 2;
    }
    Ok((a[2].clone(), sets, dur.ok_or("the command has no --duration")?))
}

/// One closed-loop run: load `graph` with `sets`, run `duration_s` in lockstep recording the
/// sweep's metric wires in memory, and evaluate the metrics. Never panics.
pub fn run_one(sw: &Sweep, graph: &Path, sets: &[String], duration_s: f64, push_start_s: Option<f64>, trace: bool) -> Outcome {
    let mut o = Outcome {
        index: 0,
        variant: String::new(),
        labels: Vec::new(),
        seed: None,
        status: "ok".into(),
        error: String::new(),
        values: vec![String::new(); metric_columns(sw).len()],
        fell: None,
        hash: String::new(),
        command: command_line(graph, sets, None, duration_s),
        wall_s: 0.0,
        trace: None,
        feet: None,
    };
    let res = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| execute(sw, graph, sets, duration_s, push_start_s, trace, &mut o)));
    match res {
        Ok(Ok(())) => {}
        Ok(Err((status, e))) => {
            o.status = status.into();
            o.error = e;
            o.hash.clear();
        }
        Err(p) => {
            o.status = "panic".into();
            o.error = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "panic".into());
        }
    }
    o.command = command_line(graph, sets, o.seed, duration_s);
    o
}

type Failure = (&'static str, String);

fn execute(
    sw: &Sweep,
    graph: &Path,
    sets: &[String],
    duration_s: f64,
    push_start_s: Option<f64>,
    trace: bool,
    o: &mut Outcome,
) -> Result<(), Failure> {
    let wires = recorded_wires(sw, trace);
    let mut all = sets.to_vec();
    all.push(format!("record=Only([{}])", wires.iter().map(|w| format!("{w:?}")).collect::<Vec<_>>().join(", ")));
    let spec = load_file(graph, &all).map_err(|e| ("load_error", e.to_string()))?;
    o.seed = Some(spec.seed);
    let mut p = build(spec, crate::cli::registry()).map_err(|e| ("build_error", e.to_string()))?;
    let timing = sw.spec.metrics.iter().any(|m| matches!(m, Metric::BlockTiming { .. }));
    let ticks = p.ticks_for(duration_s);
    let t0 = std::time::Instant::now();
    let (report, bytes) =
        p.run_to_mcap(ticks, None, &RunOptions { profile: timing, ..Default::default() }).map_err(|e| ("fault", e.to_string()))?;
    o.wall_s = t0.elapsed().as_secs_f64();
    let rec = Recording::from_mcap(&bytes).map_err(|e| ("fault", format!("reading the in-memory recording: {e}")))?;
    o.hash = hash_recording(&rec);
    let mon = &sw.spec.monitor;
    let last = |wire: &str| -> Option<serde_json::Value> {
        let topic = format!("/{}", wire.replacen('.', "/", 1));
        rec.series(&topic).and_then(|s| s.last().map(|(_, v)| (*v).clone()))
    };
    let num = |v: &serde_json::Value| v.as_f64().or_else(|| v.as_bool().map(|b| f64::from(u8::from(b))));
    let fell_at = last(&format!("{mon}.fell_at_s")).and_then(|v| v.as_f64());
    let needs_monitor =
        sw.spec.metrics.iter().any(|m| matches!(m, Metric::Fell | Metric::TimeToFall | Metric::MaxInclination | Metric::Distance));
    if needs_monitor && fell_at.is_none() {
        return Err((
            "build_error",
            format!("no monitor output /{mon}/fell_at_s: the graph has no WalkingMonitor block {mon:?} (set `monitor:` in the sweep file)"),
        ));
    }
    o.fell = fell_at.map(|t| t >= 0.0);
    let pair = |wire: String| -> [String; 2] {
        match last(&wire) {
            Some(v) => [0, 1].map(|i| v[i].as_f64().map(num_text).unwrap_or_default()),
            None => [String::new(), String::new()],
        }
    };
    let mut vals: Vec<String> = Vec::new();
    for m in &sw.spec.metrics {
        match m {
            Metric::Fell => vals.push(match o.fell {
                Some(true) => "1".into(),
                Some(false) => "0".into(),
                None => String::new(),
            }),
            Metric::TimeToFall => match fell_at {
                Some(t) if t >= 0.0 => {
                    vals.push(num_text(t));
                    vals.push(num_text(t - push_start_s.filter(|s| *s <= t).unwrap_or(0.0)));
                }
                _ => vals.extend([String::new(), String::new()]),
            },
            Metric::MaxInclination => vals.extend(pair(format!("{mon}.max_inclination_rad"))),
            Metric::Distance => vals.extend(pair(format!("{mon}.distance_m"))),
            Metric::TouchDowns { wire } => {
                vals.push(last(wire).and_then(|v| v.get("touch_downs").and_then(num)).map(num_text).unwrap_or_default())
            }
            Metric::FootstepModifications { wire } => vals.push(last(wire).as_ref().and_then(num).map(num_text).unwrap_or_default()),
            Metric::Final { wire, field, .. } => {
                let v = last(wire).map(|v| {
                    field.split('.').filter(|s| !s.is_empty()).fold(v, |v, k| match k.parse::<usize>() {
                        Ok(i) if v.is_array() => v[i].clone(),
                        _ => v[k].clone(),
                    })
                });
                vals.push(v.as_ref().and_then(num).map(num_text).unwrap_or_default());
            }
            Metric::Rmse { truth, estimate, from_s, to_s, components, .. } => {
                let topic = |w: &str| format!("/{}", w.replacen('.', "/", 1));
                match (rec.series(&topic(truth)), rec.series(&topic(estimate))) {
                    (Some(a), Some(b)) => {
                        for c in 0..*components {
                            let (mut s, mut n) = (0.0, 0usize);
                            for ((t, x), (_, y)) in a.iter().zip(&b) {
                                // After a fall the rates are those of a toppling body: not counted.
                                if *t + 1e-9 < *from_s || to_s.is_some_and(|e| *t >= e) || fell_at.is_some_and(|f| f >= 0.0 && *t >= f) {
                                    continue;
                                }
                                // A scalar wire is its own only component.
                                let at = |v: &serde_json::Value| if c == 0 && v.is_number() { v.as_f64() } else { v[c].as_f64() };
                                if let (Some(x), Some(y)) = (at(x), at(y)) {
                                    s += (x - y).powi(2);
                                    n += 1;
                                }
                            }
                            vals.push(if n > 0 { num_text((s / n as f64).sqrt()) } else { String::new() });
                        }
                    }
                    _ => vals.extend((0..*components).map(|_| String::new())),
                }
            }
            Metric::BlockTiming { blocks } => {
                for b in blocks {
                    match report.blocks.iter().find(|r| &r.name == b) {
                        Some(r) => vals.extend([num_text(r.mean_ns / 1e3), num_text(r.max_ns as f64 / 1e3)]),
                        None => vals.extend([String::new(), String::new()]),
                    }
                }
            }
        }
    }
    if trace {
        let topic = format!("/{}", trace_wire(sw).replacen('.', "/", 1));
        o.trace = rec.series(&topic).map(|s| {
            s.iter()
                .map(|(t, v)| {
                    (
                        *t,
                        v.as_array()
                            .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
                            .unwrap_or_else(|| v.as_f64().into_iter().collect()),
                    )
                })
                .collect()
        });
    }
    if trace && !sw.spec.plots.footstep_runs.is_empty() {
        let feet = |wire: &str, i: usize| -> Vec<(f64, f64)> {
            let topic = format!("/{}", wire.replacen('.', "/", 1));
            rec.series(&topic)
                .map(|s| {
                    s.iter()
                        .step_by(10)
                        .filter_map(|(_, v)| {
                            let (c, f) = (&v["pos"]["cog_m"], &v["pos"]["foot_rel_cog_m"][i]);
                            Some((c[0].as_f64()? + f[0].as_f64()?, c[1].as_f64()? + f[1].as_f64()?))
                        })
                        .collect()
                })
                .unwrap_or_default()
        };
        let (a, b) = (sw.spec.plots.ideal(), sw.spec.plots.modified());
        o.feet = Some([feet(&a, 0), feet(&a, 1), feet(&b, 0), feet(&b, 1)]);
    }
    o.values = vals;
    if let Some(bad) = o.values.iter().find(|v| v.contains("NaN") || v.contains("inf")) {
        return Err(("nonfinite", format!("a metric is not finite ({bad})")));
    }
    Ok(())
}

/// Exact text of a number (reads back to the same f64).
pub fn num_text(x: f64) -> String {
    if x.is_finite() && x == x.trunc() && x.abs() < 1e15 { format!("{}", x as i64) } else { format!("{x:?}") }
}

/// FNV-1a 64 over the recording (topics in order, log times, JSON values), as 16 hex digits.
pub fn hash_recording(rec: &Recording) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |b: &[u8]| {
        for x in b {
            h ^= u64::from(*x);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for (topic, (_, msgs)) in &rec.channels {
        eat(topic.as_bytes());
        for m in msgs {
            eat(&m.log_time_ns.to_le_bytes());
            eat(m.data.to_string().as_bytes());
        }
    }
    format!("{h:016x}")
}

/// Options of [`run_all`].
#[derive(Clone, Default)]
pub struct ExecOptions {
    /// Worker threads (0 = all cores).
    pub threads: usize,
    /// Show progress on stderr: a bar on a terminal, else a log line every 5 %.
    pub progress: bool,
    /// Override of the sweep's duration.
    pub duration_s: Option<f64>,
}

/// A rayon pool with `threads` workers (0 = all cores).
pub fn pool(threads: usize) -> rayon::ThreadPool {
    let b = rayon::ThreadPoolBuilder::new().num_threads(threads);
    b.build().unwrap_or_else(|_| rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("a one-thread pool"))
}

/// Progress of a sweep over `n` units (runs, or bisection steps): a bar with an ETA on a
/// terminal; otherwise (a batch job's log) a line every 5 % of the units and at the end,
/// `sweep: 12/80 runs (15%), 1m20s elapsed, ETA 7m30s`, and a line per failed run.
pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
    log: Option<LogProgress>,
}

struct LogProgress {
    n: u64,
    unit: &'static str,
    done: std::sync::atomic::AtomicU64,
    t0: std::time::Instant,
    out: std::sync::Mutex<Box<dyn std::io::Write + Send>>,
}

/// The log line after `done` of `n` units in `elapsed_s` wall seconds.
pub fn progress_line(done: u64, n: u64, unit: &str, elapsed_s: f64) -> String {
    let d = |s: f64| {
        let s = s.max(0.0).round() as u64;
        if s >= 3600 { format!("{}h{:02}m", s / 3600, (s % 3600) / 60) } else { format!("{}m{:02}s", s / 60, s % 60) }
    };
    let eta = if done == 0 { "?".to_string() } else { d(elapsed_s * (n - done.min(n)) as f64 / done as f64) };
    format!("sweep: {done}/{n} {unit} ({}%), {} elapsed, ETA {eta}", 100 * done / n.max(1), d(elapsed_s))
}

impl Progress {
    /// No output.
    pub fn hidden() -> Progress {
        Progress { bar: None, log: None }
    }

    /// Log lines to `out` (see the type's doc).
    pub fn log_to(n: u64, unit: &'static str, out: Box<dyn std::io::Write + Send>) -> Progress {
        Progress {
            bar: None,
            log: Some(LogProgress {
                n,
                unit,
                done: std::sync::atomic::AtomicU64::new(0),
                t0: std::time::Instant::now(),
                out: std::sync::Mutex::new(out),
            }),
        }
    }

    pub fn inc(&self, k: u64) {
        if let Some(b) = &self.bar {
            b.inc(k);
        }
        if let Some(l) = &self.log {
            let before = l.done.fetch_add(k, std::sync::atomic::Ordering::SeqCst);
            let after = before + k;
            // Every 5 % (20 lines at most) and the last unit.
            let step = l.n.div_ceil(20).max(1);
            if after / step > before / step || after == l.n {
                let line = progress_line(after, l.n, l.unit, l.t0.elapsed().as_secs_f64());
                if let Ok(mut o) = l.out.lock() {
                    let _ = writeln!(o, "{line}");
                    let _ = o.flush();
                }
            }
        }
    }

    /// A note (a failed run): the bar's message, or a line of its own in the log.
    pub fn note(&self, m: String) {
        if let Some(b) = &self.bar {
            b.set_message(m.clone());
        }
        if let Some(l) = &self.log
            && let Ok(mut o) = l.out.lock()
        {
            let _ = writeln!(o, "sweep: {m}");
        }
    }

    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
        // A bisection may need fewer steps than its bound: say that it is done.
        if let Some(l) = &self.log {
            let d = l.done.load(std::sync::atomic::Ordering::SeqCst);
            if d != l.n
                && let Ok(mut o) = l.out.lock()
            {
                let _ = writeln!(o, "sweep: done after {d} {} ({:.1} s)", l.unit, l.t0.elapsed().as_secs_f64());
            }
        }
    }
}

use std::io::Write as _;

/// The progress of `n` units when `show`: a bar on a terminal, log lines on stderr otherwise.
pub fn progress_bar(n: u64, show: bool, unit: &'static str) -> Progress {
    use std::io::IsTerminal;
    if !show {
        return Progress::hidden();
    }
    if !std::io::stderr().is_terminal() {
        return Progress::log_to(n, unit, Box::new(std::io::stderr()));
    }
    let b = indicatif::ProgressBar::new(n);
    b.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{spinner}} sweep [{{bar:40}}] {{pos}}/{{len}} {unit}, {{elapsed}} elapsed, ETA {{eta}} {{msg}}"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    Progress { bar: Some(b), log: None }
}

/// Runs `runs` in parallel; the outcomes come back in the order of `runs` (independent of
/// thread timing).
pub fn run_all(sw: &Sweep, runs: &[RunSpec], opts: &ExecOptions) -> Vec<Outcome> {
    let dur = opts.duration_s.unwrap_or(sw.spec.duration_s);
    let bar = progress_bar(runs.len() as u64, opts.progress, "runs");
    let out = pool(opts.threads).install(|| {
        runs.par_iter()
            .map(|r| {
                let trace = sw.spec.plots.trace_runs.contains(&r.index) || sw.spec.plots.footstep_runs.contains(&r.index);
                let mut o = run_one(sw, &sw.graphs[r.variant], &run_sets(sw, r.variant, &r.scenario), dur, r.scenario.push_start_s, trace);
                o.index = r.index;
                o.variant = sw.spec.variants[r.variant].name.clone();
                o.labels = r.scenario.labels.clone();
                if o.status != "ok" {
                    bar.note(format!("run {} failed: {}", r.index, o.status));
                }
                bar.inc(1);
                o
            })
            .collect()
    });
    bar.finish();
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    #[derive(Clone, Default)]
    struct Sink(Arc<Mutex<Vec<u8>>>);
    impl std::io::Write for Sink {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn log_progress_prints_a_line_every_5_percent_and_at_the_end() {
        let sink = Sink::default();
        let p = Progress::log_to(80, "runs", Box::new(sink.clone()));
        for i in 0..80 {
            if i == 10 {
                p.note("run 10 failed: panic".into());
            }
            p.inc(1);
        }
        p.finish();
        let text = String::from_utf8(sink.0.lock().unwrap().clone()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        // 80 runs, a line every 4: 20 progress lines plus the failure.
        assert_eq!(lines.len(), 21, "{text}");
        assert!(lines[0].starts_with("sweep: 4/80 runs (5%), "), "{}", lines[0]);
        assert!(lines.contains(&"sweep: run 10 failed: panic"));
        assert!(lines[20].starts_with("sweep: 80/80 runs (100%), "), "{}", lines[20]);
        assert!(lines[20].ends_with("ETA 0m00s"), "{}", lines[20]);
    }

    #[test]
    fn log_progress_of_few_units_prints_each_and_a_short_bisection_says_done() {
        let sink = Sink::default();
        let p = Progress::log_to(3, "bisection steps", Box::new(sink.clone()));
        p.inc(1);
        p.inc(1);
        p.finish();
        let text = String::from_utf8(sink.0.lock().unwrap().clone()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3, "{text}");
        assert!(lines[1].starts_with("sweep: 2/3 bisection steps (66%)"), "{}", lines[1]);
        assert!(lines[2].starts_with("sweep: done after 2 bisection steps"), "{}", lines[2]);
    }

    #[test]
    fn progress_line_eta_scales_with_the_remaining_units() {
        assert_eq!(progress_line(20, 80, "runs", 60.0), "sweep: 20/80 runs (25%), 1m00s elapsed, ETA 3m00s");
        assert_eq!(progress_line(0, 80, "runs", 1.0), "sweep: 0/80 runs (0%), 0m01s elapsed, ETA ?");
    }
}
