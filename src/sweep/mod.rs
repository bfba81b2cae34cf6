//! `gaitflow sweep`: ablation and push-recovery campaigns. A sweep file (RON, [`spec`]) names
//! variants (a graph plus `--set` overrides), scenario axes (generic override templates and a
//! push axis) and metrics; every (variant × scenario) is an independent deterministic lockstep
//! run ([`run`]), executed in parallel; results go to CSV ([`csv`]), optionally as a
//! bisection of the survivable push impulse ([`bisect`]), plots ([`plot`]) and shards
//! ([`shard`]).

pub mod bisect;
pub mod csv;
pub mod plot;
pub mod run;
pub mod shard;
pub mod spec;

pub use run::{ExecOptions, Outcome, run_all};
pub use shard::Shard;
pub use spec::Sweep;

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// What `gaitflow sweep FILE` was asked to do.
#[derive(Clone, Debug, Default)]
pub struct CliOptions {
    pub file: PathBuf,
    /// Run CSV (default `<sweep stem>.csv`); bisection adds `<stem>-bisect.csv`.
    pub out: Option<PathBuf>,
    pub shard: Option<Shard>,
    pub threads: usize,
    pub bisect: bool,
    pub plots: Option<PathBuf>,
    pub duration_s: Option<f64>,
    /// Only list the runs (index and command), run nothing.
    pub list: bool,
    /// Show progress on stderr: a bar on a terminal, otherwise a line every 5 % (a batch
    /// job's log).
    pub progress: bool,
}

/// `<dir>/<stem><suffix>.csv` next to `out`.
fn sibling(out: &Path, suffix: &str) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "sweep".into());
    out.with_file_name(format!("{stem}{suffix}.csv"))
}

/// Runs a sweep as the CLI does; returns the text to print (summary, files written).
pub fn cli(o: &CliOptions) -> Result<String> {
    use std::fmt::Write;
    let sw = Sweep::load(&o.file)?;
    if let Some(d) = o.duration_s
        && !(d.is_finite() && d > 0.0)
    {
        anyhow::bail!("--duration must be a positive number of seconds, found {d}");
    }
    let out = o.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!("{}.csv", o.file.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "sweep".into())))
    });
    let dur = o.duration_s.unwrap_or(sw.spec.duration_s);
    let mut text = String::new();
    if o.list {
        if o.bisect {
            for (i, (v, k)) in (0..sw.spec.variants.len()).flat_map(|v| sw.bisect_keys().into_iter().map(move |k| (v, k))).enumerate() {
                if o.shard.is_none_or(|s| s.contains(i)) {
                    let _ = writeln!(text, "task {i}: {} {:?}", sw.spec.variants[v].name, k);
                }
            }
            return Ok(text);
        }
        for r in sw.runs().iter().filter(|r| o.shard.is_none_or(|s| s.contains(r.index))) {
            let sets = run::run_sets(&sw, r.variant, &r.scenario);
            let _ = writeln!(text, "{} {}", r.index, run::command_line(&sw.graphs[r.variant], &sets, None, dur));
        }
        return Ok(text);
    }
    let t0 = std::time::Instant::now();
    let (table, outcomes) = if o.bisect {
        anyhow::ensure!(
            sw.spec.bisect.is_some(),
            "{}: --bisect needs a `bisect: Some((lo_ns: .., hi_ns: .., tolerance_ns: ..))` section",
            o.file.display()
        );
        let mut res = bisect::run_bisection(&sw, o.threads, o.progress, o.shard, o.duration_s);
        let outcomes = bisect::number_runs(&mut res);
        let bt = bisect::table(&sw, &res);
        let bpath = sibling(&out, "-bisect");
        std::fs::write(&bpath, bt.to_csv()).with_context(|| format!("cannot write {}", bpath.display()))?;
        let _ = writeln!(text, "bisection ({} tasks):\n{}", res.len(), format_table(&bt));
        let _ = writeln!(text, "wrote {}", bpath.display());
        (csv::table(&sw, &outcomes), outcomes)
    } else {
        let runs: Vec<spec::RunSpec> = sw.runs().into_iter().filter(|r| o.shard.is_none_or(|s| s.contains(r.index))).collect();
        let outcomes = run_all(&sw, &runs, &ExecOptions { threads: o.threads, progress: o.progress, duration_s: o.duration_s });
        (csv::table(&sw, &outcomes), outcomes)
    };
    std::fs::write(&out, table.to_csv()).with_context(|| format!("cannot write {}", out.display()))?;
    let wall = t0.elapsed().as_secs_f64();
    let failed = outcomes.iter().filter(|x| x.status != "ok").count();
    let sim: f64 = outcomes.iter().filter(|x| x.status == "ok").count() as f64 * dur;
    let _ = writeln!(text, "{}", csv::summary(&table));
    let _ = writeln!(
        text,
        "{} runs ({} failed) of {:.1} s in {:.1} s wall ({:.1} simulated s per wall s); wrote {}",
        outcomes.len(),
        failed,
        dur,
        wall,
        sim / wall.max(1e-9),
        out.display()
    );
    if let Some(dir) = &o.plots {
        let files = plot::write_plots(dir, &table, &outcomes, &run::trace_wire(&sw))?;
        let _ = writeln!(text, "plots: {}", files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", "));
    }
    Ok(text)
}

/// A table as aligned text.
pub fn format_table(t: &csv::Table) -> String {
    let w: Vec<usize> =
        (0..t.header.len()).map(|i| t.rows.iter().map(|r| r[i].len()).chain([t.header[i].len()]).max().unwrap_or(0)).collect();
    let line = |r: &[String]| r.iter().zip(&w).map(|(c, w)| format!("{c:>w$}")).collect::<Vec<_>>().join("  ");
    let mut s = line(&t.header);
    for r in &t.rows {
        s.push('\n');
        s.push_str(&line(r));
    }
    s
}

/// `gaitflow sweep merge A.csv B.csv -o ALL.csv`.
pub fn merge_files(inputs: &[PathBuf], output: &Path) -> Result<usize> {
    let mut tables = Vec::new();
    for p in inputs {
        let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
        tables.push((p.display().to_string(), csv::Table::parse(&text, &p.display().to_string())?));
    }
    let m = csv::merge(&tables)?;
    std::fs::write(output, m.to_csv()).with_context(|| format!("cannot write {}", output.display()))?;
    Ok(m.rows.len())
}
