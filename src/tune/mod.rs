//! `gaitflow tune`: deterministic parameter optimisation of a graph over a campaign.
//!
//! A tune file ([`spec`]) names a graph (or a sweep file), parameters as `--set` paths with
//! bounds, an objective over sweep metrics, constraints, a budget, a seed, and training and
//! validation scenario sets. Each generation of CMA-ES ([`cmaes`]) candidates is one sweep
//! (a variant per candidate × the training scenarios), run in parallel by the sweep's workers
//! ([`crate::sweep::run_all`], or its bisection); the sweep's CSV tables are reduced to one
//! objective per candidate ([`evaluate`]) and told to the optimiser in candidate order.
//!
//! The log CSV (one row per evaluation: parameters, objective, constraint violation, the
//! mean of every metric, a hash of the runs and the reproducing command) is the whole state:
//! the optimiser is rebuilt by replaying its tells, so an interrupted run resumes to the same
//! result, and `--ask` / `--tell` let a cluster evaluate a generation as a sharded sweep.
//! Results do not depend on the thread count: every run is deterministic and the tables are
//! in run order.

pub mod cmaes;
pub mod plot;
pub mod spec;

use crate::sweep::csv::Table;
use crate::sweep::run::{ExecOptions, metric_columns, num_text, run_all, shell_quote};
use crate::sweep::spec::{Axis, fmt_g};
use anyhow::{Context, Result, anyhow, bail};
use cmaes::Cmaes;
use spec::{Aggregate, Tune};
use std::path::{Path, PathBuf};

/// The result of evaluating one candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// Parameter values.
    pub values: Vec<f64>,
    /// The objective's aggregate (as reported, before the sign of Maximize); None when a run
    /// failed or the aggregate has no data.
    pub objective: Option<f64>,
    /// Sum of constraint violations (0 = feasible; ∞ when a constrained value is missing).
    pub violation: f64,
    pub runs: usize,
    pub failed_runs: usize,
    /// `(column, value)`: the mean of every metric column over the ok runs (and the mean
    /// survived impulse when bisecting).
    pub summary: Vec<(String, String)>,
    /// FNV-1a over the run hashes in run order.
    pub hash: String,
}

/// The ranking key of an evaluation (smaller is better): failed last, then infeasible by
/// violation, then by the signed objective.
fn rank_key(tune: &Tune, e: &Evaluation) -> (u8, f64, f64) {
    match e.objective {
        None => (1, 0.0, 0.0),
        Some(v) => (0, e.violation, tune.spec.objective.sign() * v),
    }
}

fn better(tune: &Tune, a: &Evaluation, b: &Evaluation) -> bool {
    let (ka, kb) = (rank_key(tune, a), rank_key(tune, b));
    ka.0.cmp(&kb.0).then(ka.1.total_cmp(&kb.1)).then(ka.2.total_cmp(&kb.2)) == std::cmp::Ordering::Less
}

/// The values told to CMA-ES: the rank of each candidate within its generation (ties by
/// index), which is all the strategy uses.
fn ranks(tune: &Tune, evals: &[Evaluation]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..evals.len()).collect();
    order.sort_by(|&a, &b| {
        let (ka, kb) = (rank_key(tune, &evals[a]), rank_key(tune, &evals[b]));
        ka.0.cmp(&kb.0).then(ka.1.total_cmp(&kb.1)).then(ka.2.total_cmp(&kb.2)).then(a.cmp(&b))
    });
    let mut r = vec![0.0; evals.len()];
    for (pos, &i) in order.iter().enumerate() {
        r[i] = pos as f64;
    }
    r
}

fn fnv(parts: impl Iterator<Item = String>) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in parts {
        for b in p.as_bytes().iter().chain(b"\n") {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}

fn aggregate(a: &Aggregate, runs: &Table, rows: &[&Vec<String>], bisect: Option<(&Table, Vec<&Vec<String>>)>, lo_ns: f64) -> Option<f64> {
    let col = |c: &str| -> Vec<f64> { rows.iter().filter_map(|r| runs.get(r, c).parse::<f64>().ok()).collect() };
    match a {
        Aggregate::Mean(c) => {
            let v = col(c);
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        }
        Aggregate::Sum(c) => {
            let v = col(c);
            (!v.is_empty()).then(|| v.iter().sum::<f64>())
        }
        Aggregate::Max(c) => col(c).into_iter().reduce(f64::max),
        Aggregate::Min(c) => col(c).into_iter().reduce(f64::min),
        Aggregate::FallFraction => {
            (!rows.is_empty()).then(|| rows.iter().filter(|r| runs.get(r, "fell") == "1").count() as f64 / rows.len() as f64)
        }
        Aggregate::SurvivedImpulse | Aggregate::MinSurvivedImpulse => {
            let (t, brows) = bisect?;
            let v: Vec<f64> = brows.iter().map(|r| t.get(r, "survived_ns").parse::<f64>().unwrap_or(lo_ns)).collect();
            if v.is_empty() {
                return None;
            }
            Some(if matches!(a, Aggregate::SurvivedImpulse) {
                v.iter().sum::<f64>() / v.len() as f64
            } else {
                v.iter().copied().fold(f64::INFINITY, f64::min)
            })
        }
    }
}

/// Reduces a generation's sweep tables (the run table and, when bisecting, the bisection
/// table) to one evaluation per candidate `(name, values)`. Used alike for in-process
/// generations and for `--tell` of merged shard CSVs.
pub fn evaluate(tune: &Tune, cands: &[(String, Vec<f64>)], runs: &Table, bisect: Option<&Table>) -> Result<Vec<Evaluation>> {
    let metric_cols = metric_columns(&tune.sweep(cands, &tune.training));
    let lo_ns = tune.bisect.as_ref().map(|b| b.lo_ns).unwrap_or(0.0);
    let mut out = Vec::new();
    for (name, values) in cands {
        let rows: Vec<&Vec<String>> = runs.rows.iter().filter(|r| runs.get(r, "variant") == name).collect();
        let brows = bisect.map(|t| (t, t.rows.iter().filter(|r| t.get(r, "variant") == name).collect::<Vec<_>>()));
        if rows.is_empty() && brows.as_ref().is_none_or(|b| b.1.is_empty()) {
            bail!("the results have no runs of candidate {name:?}");
        }
        // The results must be of this candidate's parameters.
        for s in tune.candidate_sets(values) {
            if let Some(r) = rows.iter().find(|r| !runs.get(r, "command").contains(&shell_quote(&s))) {
                bail!(
                    "run {} of candidate {name:?} was not run with `--set {s}` (its command: {}); the results are of other candidates",
                    runs.get(r, "run"),
                    runs.get(r, "command")
                );
            }
        }
        let failed = rows.iter().filter(|r| runs.get(r, "status") != "ok").count()
            + brows.as_ref().map(|(t, b)| b.iter().map(|r| t.get(r, "failed_runs").parse::<usize>().unwrap_or(1)).sum()).unwrap_or(0);
        let ok: Vec<&Vec<String>> = rows.iter().copied().filter(|r| runs.get(r, "status") == "ok").collect();
        let agg = |a: &Aggregate, filt: &[(String, String)]| {
            let sel: Vec<&Vec<String>> = ok.iter().copied().filter(|r| filt.iter().all(|(k, v)| runs.get(r, k) == v)).collect();
            aggregate(a, runs, &sel, brows.clone(), lo_ns)
        };
        let objective = if failed > 0 { None } else { agg(tune.spec.objective.aggregate(), &[]) };
        let mut violation = 0.0;
        for c in &tune.spec.constraints {
            match agg(&c.value, &c.when) {
                Some(v) => {
                    violation += c.at_most.map(|m| (v - m).max(0.0)).unwrap_or(0.0) + c.at_least.map(|m| (m - v).max(0.0)).unwrap_or(0.0)
                }
                None => violation = f64::INFINITY,
            }
        }
        let mut summary = Vec::new();
        for c in &metric_cols {
            summary.push((format!("mean_{c}"), agg(&Aggregate::Mean(c.clone()), &[]).map(num_text).unwrap_or_default()));
        }
        if brows.is_some() {
            summary.push(("mean_survived_ns".into(), agg(&Aggregate::SurvivedImpulse, &[]).map(num_text).unwrap_or_default()));
        }
        let hash = fnv(rows
            .iter()
            .map(|r| runs.get(r, "hash").to_string())
            .chain(brows.iter().flat_map(|(t, b)| b.iter().map(|r| format!("{}:{}", t.get(r, "survived_ns"), t.get(r, "failed_ns"))))));
        out.push(Evaluation { values: values.clone(), objective, violation, runs: rows.len(), failed_runs: failed, summary, hash });
    }
    Ok(out)
}

/// Runs the sweep of `cands` over `axes` in process; returns its run table and, when the
/// tune file bisects, the bisection table (exactly what `gaitflow sweep` would write).
pub fn run_sweep(tune: &Tune, cands: &[(String, Vec<f64>)], axes: &[Axis], threads: usize, progress: bool) -> (Table, Option<Table>) {
    let sw = tune.sweep(cands, axes);
    if tune.bisects() {
        let mut res = crate::sweep::bisect::run_bisection(&sw, threads, progress, None, None);
        let outcomes = crate::sweep::bisect::number_runs(&mut res);
        (crate::sweep::csv::table(&sw, &outcomes), Some(crate::sweep::bisect::table(&sw, &res)))
    } else {
        let runs = sw.runs();
        let outcomes = run_all(&sw, &runs, &ExecOptions { threads, progress, duration_s: None });
        (crate::sweep::csv::table(&sw, &outcomes), None)
    }
}

/// The optimiser and everything evaluated so far.
pub struct State {
    pub es: Cmaes,
    /// `(generation, evaluation)` in order.
    pub evals: Vec<(usize, Evaluation)>,
    /// The log's header (fixed by the tune file).
    pub header: Vec<String>,
}

/// Names of a generation's candidates: `g<G>c<K>`.
pub fn candidate_name(generation: usize, k: usize) -> String {
    format!("g{generation}c{k}")
}

impl State {
    pub fn new(tune: &Tune) -> State {
        let o = &tune.spec.optimizer;
        let es = Cmaes::new(&tune.initial_unit(), o.sigma0, o.population, tune.spec.seed).with_box(0.0, 1.0);
        State { es, evals: Vec::new(), header: log_header(tune) }
    }

    pub fn generation(&self) -> usize {
        self.es.generation
    }

    /// The candidates of the next generation `(name, values)`.
    pub fn ask(&mut self, tune: &Tune) -> Vec<(String, Vec<f64>)> {
        let g = self.es.generation;
        self.es.ask().iter().enumerate().map(|(k, u)| (candidate_name(g, k), tune.values(u))).collect()
    }

    /// Tells one generation's evaluations (in candidate order).
    pub fn tell(&mut self, tune: &Tune, evals: Vec<Evaluation>) {
        let g = self.es.generation;
        self.es.tell(&ranks(tune, &evals));
        self.evals.extend(evals.into_iter().map(|e| (g, e)));
    }

    /// Rebuilds the state from a log: asks every logged generation again, checks that the
    /// logged parameters are the ones asked, and tells the logged results. A generation with
    /// fewer rows than λ (an interrupted write) is dropped.
    pub fn replay(tune: &Tune, log: &Table, what: &str) -> Result<State> {
        let mut st = State::new(tune);
        if log.header != st.header {
            bail!(
                "{what}: its columns are not those of this tune file (another tune file, or parameters/metrics changed):\n  {}\n  {}",
                log.header.join(","),
                st.header.join(",")
            );
        }
        let lambda = st.es.lambda;
        let n = tune.spec.params.len();
        let mut i = 0;
        while i + lambda <= log.rows.len() {
            let g = st.es.generation;
            let cands = st.ask(tune);
            let mut evals = Vec::new();
            for (k, (name, values)) in cands.iter().enumerate() {
                let r = &log.rows[i + k];
                let line = i + k + 2;
                if log.get(r, "generation") != g.to_string() || log.get(r, "candidate") != *name {
                    bail!(
                        "{what}:{line}: expected generation {g} candidate {name}, found {} {}",
                        log.get(r, "generation"),
                        log.get(r, "candidate")
                    );
                }
                for (j, p) in tune.spec.params.iter().enumerate() {
                    let want = tune.value_text(j, values[j]);
                    if log.get(r, &p.path) != want {
                        bail!(
                            "{what}:{line}: {} is {} in the log but the optimiser (seed {}) asks {want}: the log was written by another tune file or seed",
                            p.path,
                            log.get(r, &p.path),
                            tune.spec.seed
                        );
                    }
                }
                let num = |c: &str| -> Result<Option<f64>> {
                    let s = log.get(r, c);
                    if s.is_empty() {
                        Ok(None)
                    } else {
                        s.parse().map(Some).map_err(|_| anyhow!("{what}:{line}: {c} {s:?} is not a number"))
                    }
                };
                let summary = log.header[7 + n..log.header.len() - 2].iter().map(|c| (c.clone(), log.get(r, c).to_string())).collect();
                evals.push(Evaluation {
                    values: values.clone(),
                    objective: num("objective")?,
                    violation: num("violation")?.unwrap_or(f64::INFINITY),
                    runs: log.get(r, "runs").parse().unwrap_or(0),
                    failed_runs: log.get(r, "failed_runs").parse().unwrap_or(0),
                    summary,
                    hash: log.get(r, "hash").to_string(),
                });
            }
            st.tell(tune, evals);
            i += lambda;
        }
        Ok(st)
    }

    /// The best evaluation so far (earliest among equals).
    pub fn best(&self, tune: &Tune) -> Option<&(usize, Evaluation)> {
        self.evals.iter().fold(None, |b: Option<&(usize, Evaluation)>, e| match b {
            Some(x) if !better(tune, &e.1, &x.1) => Some(x),
            _ => Some(e),
        })
    }

    /// The log as a table.
    pub fn table(&self, tune: &Tune) -> Table {
        let rows = self
            .evals
            .iter()
            .enumerate()
            .map(|(i, (g, e))| {
                let lambda = self.es.lambda;
                let mut r = vec![i.to_string(), g.to_string(), candidate_name(*g, i % lambda)];
                r.extend(e.values.iter().enumerate().map(|(j, x)| tune.value_text(j, *x)));
                r.extend([
                    e.objective.map(num_text).unwrap_or_default(),
                    num_text(e.violation),
                    e.runs.to_string(),
                    e.failed_runs.to_string(),
                ]);
                r.extend(e.summary.iter().map(|(_, v)| v.clone()));
                r.push(e.hash.clone());
                r.push(command(tune, &e.values));
                r
            })
            .collect();
        Table { header: self.header.clone(), rows }
    }
}

/// The log columns.
pub fn log_header(tune: &Tune) -> Vec<String> {
    let mut h: Vec<String> = ["eval", "generation", "candidate"].map(String::from).to_vec();
    h.extend(tune.spec.params.iter().map(|p| p.path.clone()));
    h.extend(["objective", "violation", "runs", "failed_runs"].map(String::from));
    h.extend(metric_columns(&tune.sweep(&[], &tune.training)).iter().map(|c| format!("mean_{c}")));
    if tune.bisects() {
        h.push("mean_survived_ns".into());
    }
    h.extend(["hash".into(), "command".into()]);
    h
}

/// `gaitflow run GRAPH --set ... --duration D` with a candidate's parameters (the training
/// scenarios add their own overrides: `gaitflow sweep FILE --ask` lists them).
pub fn command(tune: &Tune, values: &[f64]) -> String {
    crate::sweep::run::command_line(&tune.graph, &tune.candidate_sets(values), None, tune.duration_s)
}

/// What `gaitflow tune` was asked to do.
#[derive(Clone, Debug, Default)]
pub struct Options {
    pub file: PathBuf,
    /// The log CSV (default `<tune file stem>-tune.csv`); outputs go beside it.
    pub log: Option<PathBuf>,
    pub threads: usize,
    /// A progress bar per generation (terminal).
    pub progress: bool,
    /// One progress line per generation on stderr (on a terminal and in a log alike).
    pub progress_lines: bool,
    /// Stop after this many new generations in this invocation (e.g. a batch time slot).
    pub stop_after: Option<usize>,
    /// Write the next generation as a sweep file here and stop.
    pub ask: Option<PathBuf>,
    /// Ingest one generation's merged sweep CSVs (the run CSV and, when bisecting, the
    /// bisection CSV).
    pub tell: Vec<PathBuf>,
    /// Skip the validation at the end.
    pub no_validate: bool,
}

fn stem(p: &Path) -> String {
    p.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "tune".into())
}

fn log_path(o: &Options) -> PathBuf {
    o.log.clone().unwrap_or_else(|| PathBuf::from(format!("{}-tune.csv", stem(&o.file))))
}

fn sibling(log: &Path, suffix: &str) -> PathBuf {
    let s = stem(log);
    let s = s.strip_suffix("-tune").unwrap_or(&s).to_string();
    log.with_file_name(format!("{s}{suffix}"))
}

/// Writes `text` to `path` atomically (a temporary file renamed over it), so an interrupted
/// run never leaves half a log.
fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("csv.tmp");
    std::fs::write(&tmp, text).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))
}

/// Loads the state from the log at `path` (a fresh state when it does not exist).
pub fn load_state(tune: &Tune, path: &Path) -> Result<State> {
    if !path.exists() {
        return Ok(State::new(tune));
    }
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let t = Table::parse(&text, &path.display().to_string())?;
    State::replay(tune, &t, &path.display().to_string())
}

fn budget_left(tune: &Tune, st: &State, t0: std::time::Instant) -> bool {
    let b = &tune.spec.budget;
    !(b.evaluations.is_some_and(|e| st.es.evaluations >= e)
        || b.generations.is_some_and(|g| st.es.generation >= g)
        || b.wall_s.is_some_and(|w| t0.elapsed().as_secs_f64() >= w))
}

fn fmt_obj(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.6e}")).unwrap_or_else(|| "-".into())
}

fn fmt_dur(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    if s >= 3600 { format!("{}h{:02}m", s / 3600, (s % 3600) / 60) } else { format!("{}m{:02}s", s / 60, s % 60) }
}

/// The progress line of a generation.
fn progress_line(tune: &Tune, st: &State, started: &std::time::Instant, new_gens: usize) -> String {
    let g = st.es.generation;
    let this_gen: Vec<f64> = st.evals.iter().filter(|(x, _)| *x + 1 == g).filter_map(|(_, e)| e.objective).collect();
    let med = median(&this_gen);
    let best = st.best(tune);
    let el = started.elapsed().as_secs_f64();
    let b = &tune.spec.budget;
    let per = el / new_gens.max(1) as f64;
    let lambda = st.es.lambda;
    let left_gens =
        [b.generations.map(|m| m.saturating_sub(g)), b.evaluations.map(|e| e.saturating_sub(st.es.evaluations).div_ceil(lambda))]
            .into_iter()
            .flatten()
            .min();
    let mut eta = left_gens.map(|l| per * l as f64);
    if let Some(w) = b.wall_s {
        eta = Some(eta.unwrap_or(f64::INFINITY).min((w - el).max(0.0)));
    }
    format!(
        "tune: generation {g}{}, {} evaluations, best {} (eval {}{}), median {}, sigma {:.3e}, {} elapsed, ETA {}",
        b.generations.map(|m| format!("/{m}")).unwrap_or_default(),
        st.es.evaluations,
        fmt_obj(best.and_then(|b| b.1.objective)),
        best.map(|b| st.evals.iter().position(|e| std::ptr::eq(e, b)).unwrap_or(0)).unwrap_or(0),
        best.filter(|b| b.1.violation > 0.0).map(|_| ", infeasible").unwrap_or(""),
        fmt_obj(med),
        st.es.sigma(),
        fmt_dur(el),
        eta.map(fmt_dur).unwrap_or_else(|| "?".into())
    )
}

fn median(v: &[f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    Some(if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) })
}

/// `to` relative to the folder `from` (both made absolute), for paths in written files.
pub fn relative(to: &Path, from: &Path) -> PathBuf {
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| std::env::current_dir().map(|d| d.join(p)).unwrap_or(p.to_path_buf()));
    let (t, f) = (abs(to), abs(from));
    let tc: Vec<_> = t.components().collect();
    let fc: Vec<_> = f.components().collect();
    let common = tc.iter().zip(&fc).take_while(|(a, b)| a == b).count();
    // Nothing but the root in common: the absolute path reads better.
    if common <= 1 {
        return t;
    }
    let mut p = PathBuf::new();
    for _ in common..fc.len() {
        p.push("..");
    }
    for c in &tc[common..] {
        p.push(c);
    }
    p
}

/// `gaitflow tune`: returns the text to print on stdout.
pub fn cli(o: &Options) -> Result<String> {
    use std::fmt::Write;
    let tune = Tune::load(&o.file)?;
    // The parameter paths and values must fit the graph before anything runs.
    let g = gaitflow_framework::load_file(&tune.graph, &tune.candidate_sets(&tune.initial_values()))
        .map_err(|e| anyhow!("{}: the graph with the initial parameters: {e}", o.file.display()))?;
    gaitflow_framework::build(g, &crate::registry())
        .map_err(|e| anyhow!("{}: the graph with the initial parameters: {e}", o.file.display()))?;
    let log = log_path(o);
    let mut st = load_state(&tune, &log)?;
    let mut text = String::new();
    let resumed = st.es.generation;
    if let Some(out) = &o.ask {
        if !budget_left(&tune, &st, std::time::Instant::now()) {
            bail!(
                "{}: the budget is spent ({} evaluations); run `gaitflow tune {}` for the results",
                log.display(),
                st.es.evaluations,
                o.file.display()
            );
        }
        let cands = st.ask(&tune);
        let dir = out.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let mut sf = tune.sweep_file(cands.iter().map(|(n, x)| tune.variant(n, x)).collect(), tune.training.clone());
        let rel = relative(&tune.graph, dir).display().to_string();
        sf.variants.iter_mut().for_each(|v| v.graph = Some(rel.clone()));
        let body = ron::ser::to_string_pretty(&sf, ron::ser::PrettyConfig::default()).map_err(|e| anyhow!("{e}"))?;
        let g = st.es.generation;
        let n_runs = tune.sweep(&cands, &tune.training).runs().len();
        let bis = if tune.bisects() { " --bisect" } else { "" };
        let head = format!(
            "// Generation {g} of `gaitflow tune {}` (log {}): {} candidates × the training scenarios.\n// Run it in shards, merge, and tell:\n//   gaitflow sweep THIS.ron{bis} --shard K/N -o part-K.csv   (K = 1..N)\n//   gaitflow sweep merge part-*.csv -o merged.csv{}\n//   gaitflow tune {} --tell merged.csv{}\n",
            o.file.display(),
            log.display(),
            cands.len(),
            if tune.bisects() { "; gaitflow sweep merge part-*-bisect.csv -o merged-bisect.csv" } else { "" },
            o.file.display(),
            if tune.bisects() { " merged-bisect.csv" } else { "" },
        );
        std::fs::write(out, format!("{head}{body}\n")).with_context(|| format!("cannot write {}", out.display()))?;
        let _ = writeln!(
            text,
            "wrote generation {g} ({} candidates, {} {}) to {}",
            cands.len(),
            if tune.bisects() { tune.sweep(&cands, &tune.training).bisect_keys().len() * cands.len() } else { n_runs },
            if tune.bisects() { "bisection tasks" } else { "runs" },
            out.display()
        );
        return Ok(text);
    }
    if !o.tell.is_empty() {
        let cands = st.ask(&tune);
        let (mut runs, mut bis) = (None, None);
        for p in &o.tell {
            let t = Table::parse(
                &std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?,
                &p.display().to_string(),
            )?;
            match t.header.first().map(String::as_str) {
                Some("run") => runs = Some(t),
                Some("task") => bis = Some(t),
                _ => bail!("{}: neither a sweep run CSV (first column `run`) nor a bisection CSV (`task`)", p.display()),
            }
        }
        let runs = runs.ok_or_else(|| anyhow!("--tell needs the merged run CSV of the generation"))?;
        if tune.bisects() && bis.is_none() {
            bail!("the objective bisects: --tell needs the merged bisection CSV (`<stem>-bisect.csv`) too");
        }
        let want = tune.sweep(&cands, &tune.training);
        let n_want = if tune.bisects() { want.bisect_keys().len() * cands.len() } else { want.runs().len() };
        let n_have = if let Some(b) = &bis { b.rows.len() } else { runs.rows.len() };
        if n_have != n_want {
            bail!(
                "{}: {n_have} of the generation's {n_want} {} (missing shards?)",
                o.tell[0].display(),
                if tune.bisects() { "bisection tasks" } else { "runs" }
            );
        }
        let g = st.es.generation;
        let evals = evaluate(&tune, &cands, &runs, bis.as_ref())
            .with_context(|| format!("the CSV is not generation {g} of this log ({} evaluations so far)", st.es.evaluations))?;
        st.tell(&tune, evals);
        write_atomic(&log, &st.table(&tune).to_csv())?;
        let _ = writeln!(text, "told generation {g}; {}", progress_line(&tune, &st, &std::time::Instant::now(), 1));
        return Ok(text);
    }
    let t0 = std::time::Instant::now();
    if resumed > 0 {
        eprintln!("tune: resumed {} from generation {resumed} ({} evaluations)", log.display(), st.es.evaluations);
    }
    let mut new = 0;
    while budget_left(&tune, &st, t0) && o.stop_after.is_none_or(|s| new < s) {
        let cands = st.ask(&tune);
        let (runs, bis) = run_sweep(&tune, &cands, &tune.training, o.threads, o.progress);
        let evals = evaluate(&tune, &cands, &runs, bis.as_ref())?;
        st.tell(&tune, evals);
        new += 1;
        write_atomic(&log, &st.table(&tune).to_csv())?;
        if o.progress_lines {
            eprintln!("{}", progress_line(&tune, &st, &t0, new));
        }
    }
    let done = !budget_left(&tune, &st, t0);
    let _ = writeln!(text, "{} generations, {} evaluations; log {}", st.es.generation, st.es.evaluations, log.display());
    text.push_str(&outputs(&tune, &st, &log, o, done)?);
    Ok(text)
}

/// Writes the best-parameter graph, the convergence plot and (when the budget is spent) the
/// validation table; returns their summary.
pub fn outputs(tune: &Tune, st: &State, log: &Path, o: &Options, done: bool) -> Result<String> {
    use std::fmt::Write;
    let mut text = String::new();
    let Some((bg, best)) = st.best(tune).cloned() else { return Ok("nothing evaluated yet\n".into()) };
    let bi = st.evals.iter().position(|(g, e)| *g == bg && *e == best).unwrap_or(0);
    let dir = log.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let best_path = sibling(log, "-best.ron");
    let _ = writeln!(
        text,
        "best: evaluation {bi} (generation {bg}), {} = {}{}",
        tune.spec.objective.label(),
        fmt_obj(best.objective),
        if best.violation > 0.0 { format!(", INFEASIBLE (violation {})", num_text(best.violation)) } else { String::new() }
    );
    let initial = tune.initial_values();
    for (i, p) in tune.spec.params.iter().enumerate() {
        let _ = writeln!(text, "  {:<40} {:>14} (initial {})", p.path, tune.value_text(i, best.values[i]), tune.value_text(i, initial[i]));
    }
    std::fs::write(&best_path, best_graph(tune, &best, bi, &relative(&tune.graph, dir)))
        .with_context(|| format!("cannot write {}", best_path.display()))?;
    let _ = writeln!(text, "wrote {}", best_path.display());
    // Convergence: best so far and median per generation.
    let gens = st.es.generation;
    let (mut bs, mut md) = (Vec::new(), Vec::new());
    let mut best_so_far: Option<f64> = None;
    let sign = tune.spec.objective.sign();
    for g in 0..gens {
        let vals: Vec<f64> = st.evals.iter().filter(|(x, e)| *x == g && e.violation == 0.0).filter_map(|(_, e)| e.objective).collect();
        for v in &vals {
            if best_so_far.is_none_or(|b| sign * v < sign * b) {
                best_so_far = Some(*v);
            }
        }
        if let Some(b) = best_so_far {
            bs.push((g as f64, b));
        }
        if let Some(m) = median(&vals) {
            md.push((g as f64, m));
        }
    }
    let plot_path = sibling(log, "-convergence.svg");
    plot::convergence(
        &plot_path,
        &format!("gaitflow tune {}: {}", tune.file.display(), tune.spec.objective.label()),
        &tune.spec.objective.aggregate().label(),
        &bs,
        &md,
    )?;
    let _ = writeln!(text, "wrote {}", plot_path.display());
    if !done {
        let _ = writeln!(text, "the budget is not spent: run the same command again to continue");
        return Ok(text);
    }
    if o.no_validate {
        return Ok(text);
    }
    // Validation: the initial and the best parameters; the training objective of the initial
    // parameters too (the best one's is in the log).
    let cands = vec![("initial".to_string(), initial.clone()), ("best".to_string(), best.values.clone())];
    let (rt, bt) = run_sweep(tune, &cands[..1], &tune.training, o.threads, o.progress);
    let init_train = evaluate(tune, &cands[..1], &rt, bt.as_ref())?.remove(0);
    let mut header = vec!["set".to_string(), "params".into(), "objective".into(), "violation".into(), "runs".into(), "failed_runs".into()];
    header.extend(init_train.summary.iter().map(|(c, _)| c.clone()));
    let row = |set: &str, name: &str, e: &Evaluation| {
        let mut r = vec![
            set.to_string(),
            name.to_string(),
            e.objective.map(num_text).unwrap_or_default(),
            num_text(e.violation),
            e.runs.to_string(),
            e.failed_runs.to_string(),
        ];
        r.extend(e.summary.iter().map(|(_, v)| v.clone()));
        r
    };
    let mut rows = vec![row("training", "initial", &init_train), row("training", "best", &best)];
    let _ = writeln!(text, "{:<11} {:<8} {:>14} {:>14}", "set", "params", tune.spec.objective.aggregate().label(), "violation");
    let _ =
        writeln!(text, "{:<11} {:<8} {:>14} {:>14}", "training", "initial", fmt_obj(init_train.objective), num_text(init_train.violation));
    let _ = writeln!(text, "{:<11} {:<8} {:>14} {:>14}", "training", "best", fmt_obj(best.objective), num_text(best.violation));
    match &tune.validation {
        Some(axes) => {
            let (rv, bv) = run_sweep(tune, &cands, axes, o.threads, o.progress);
            let ev = evaluate(tune, &cands, &rv, bv.as_ref())?;
            for (c, e) in cands.iter().zip(&ev) {
                let _ = writeln!(text, "{:<11} {:<8} {:>14} {:>14}", "validation", c.0, fmt_obj(e.objective), num_text(e.violation));
                rows.push(row("validation", &c.0, e));
            }
        }
        None => {
            let _ = writeln!(text, "(the tune file declares no validation set)");
        }
    }
    let vpath = sibling(log, "-validation.csv");
    std::fs::write(&vpath, Table { header, rows }.to_csv()).with_context(|| format!("cannot write {}", vpath.display()))?;
    let _ = writeln!(text, "wrote {}", vpath.display());
    Ok(text)
}

/// The best parameters as an ablation graph: `include:` the tuned graph, `set:` the tune
/// file's fixed overrides and the parameters.
pub fn best_graph(tune: &Tune, best: &Evaluation, eval: usize, graph_rel: &Path) -> String {
    let mut s = format!(
        "// Best parameters of `gaitflow tune {}` (seed {}): evaluation {eval}, {} = {} on the training set.\n(\n    include: {:?},\n    set: {{\n",
        tune.file.display(),
        tune.spec.seed,
        tune.spec.objective.label(),
        best.objective.map(num_text).unwrap_or_else(|| "(failed)".into()),
        graph_rel.display().to_string()
    );
    for set in tune.candidate_sets(&best.values) {
        if let Some((p, v)) = set.split_once('=') {
            let _ = std::fmt::Write::write_fmt(&mut s, format_args!("        {:?}: {},\n", p.trim(), v.trim()));
        }
    }
    s.push_str("    },\n)\n");
    s
}

/// The impulse label text of a number (as the sweep writes it).
pub fn label(x: f64) -> String {
    fmt_g(x)
}

/// `gaitflow tune` arguments (the CLI's subcommand).
#[derive(clap::Args, Debug, Clone)]
#[command(
    about = "Optimise parameters of a graph over a scenario campaign (CMA-ES; tune files in graphs/tune/)",
    long_about = "Optimise parameters of a graph over a scenario campaign with CMA-ES.\n\n\
The tune file (RON, see graphs/tune/) names the graph (or a sweep file), the parameters as --set paths \
with bounds (Linear/Log, integer or real), the objective over sweep metrics (Minimize/Maximize of Mean, \
Max, Min, Sum of a metric column, FallFraction, SurvivedImpulse), constraints, the budget, the seed, and \
the training and validation scenario sets (sweep axes). Each generation is a sweep of its candidates \
over the training scenarios, run in parallel; the result for a seed does not depend on the threads.\n\n\
The log CSV (default <stem>-tune.csv) has one row per evaluation and is the whole state: running the \
same command again resumes from it (an interrupted run continues to the same result). At the end: \
<stem>-best.ron (an ablation graph with the best parameters), <stem>-convergence.svg (best and median \
objective per generation) and <stem>-validation.csv (training and validation objective of the initial \
and the best parameters).\n\n\
Clusters: `--ask gen.ron` writes the next generation as a sweep file; run it with \
`gaitflow sweep gen.ron --shard K/N -o part-K.csv` (add --bisect when the objective bisects), merge \
with `gaitflow sweep merge`, and ingest it with `--tell merged.csv [merged-bisect.csv]`; repeat until \
the budget is spent, then run without --ask/--tell for the outputs."
)]
pub struct TuneArgs {
    /// The tune file (RON).
    pub file: PathBuf,
    /// The log CSV (default `<tune file stem>-tune.csv`); the outputs are written beside it.
    #[arg(short = 'o', long = "log")]
    pub log: Option<PathBuf>,
    /// Worker threads (default: all cores); the result does not depend on it.
    #[arg(short = 'j', long)]
    pub threads: Option<usize>,
    /// Stop after N new generations (e.g. the end of a batch time slot); run again to resume.
    #[arg(long, value_name = "N")]
    pub stop_after: Option<usize>,
    /// Write the next generation as a sweep file and stop.
    #[arg(long, value_name = "GEN.ron", conflicts_with = "tell")]
    pub ask: Option<PathBuf>,
    /// Ingest a generation's merged sweep CSVs (the run CSV; with a bisecting objective also the bisection CSV).
    #[arg(long, value_name = "CSV", num_args = 1..=2)]
    pub tell: Vec<PathBuf>,
    /// Do not run the validation at the end.
    #[arg(long)]
    pub no_validate: bool,
    /// No progress bar or progress lines.
    #[arg(long, short)]
    pub quiet: bool,
}

impl TuneArgs {
    /// The options; `terminal`: stderr is a terminal (a bar per generation as well).
    pub fn options(&self, terminal: bool) -> Options {
        Options {
            file: self.file.clone(),
            log: self.log.clone(),
            threads: self.threads.unwrap_or(0),
            progress: !self.quiet && terminal,
            progress_lines: !self.quiet,
            stop_after: self.stop_after,
            ask: self.ask.clone(),
            tell: self.tell.clone(),
            no_validate: self.no_validate,
        }
    }
}
