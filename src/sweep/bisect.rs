//! Bisection mode: per variant and bisection group (push direction × the other non-seed
//! axes), the largest push impulse the robot survives, to within `tolerance_ns`.
//!
//! Definition used: an impulse is *survived* when the fraction of the group's runs (every
//! seed × push timing × push height) that did not fall — among the runs that completed — is
//! at least `min_survival` (default 1.0: all of them). A run that fails (load/build error,
//! fault, panic) counts as not survived and is reported. Bisection assumes survival falls
//! monotonically with the impulse; the result is the bracket `[survived, failed]` with
//! `failed − survived <= tolerance_ns`, and the survival fractions at both ends.

use super::run::{Outcome, pool, progress_bar, run_one, run_sets};
use super::shard::Shard;
use super::spec::{BisectSpec, Sweep, group_key};
use rayon::prelude::*;

/// The bracket found by [`bisect`].
#[derive(Debug, Clone, PartialEq)]
pub struct Bracket {
    /// Largest impulse known survived (`None`: even `lo` is not).
    pub survived_ns: Option<f64>,
    /// Smallest impulse known not survived (`None`: even `hi` is survived).
    pub failed_ns: Option<f64>,
    pub survival_at_survived: f64,
    pub survival_at_failed: f64,
    /// Impulses evaluated, in order.
    pub evaluated: Vec<f64>,
}

/// Bisects a monotone survival criterion `survival(impulse) -> fraction` on `[lo, hi]`.
pub fn bisect(b: &BisectSpec, mut survival: impl FnMut(f64) -> f64) -> Bracket {
    let mut ev = Vec::new();
    let mut f = |x: f64| {
        ev.push(x);
        survival(x)
    };
    let ok = |s: f64| s >= b.min_survival - 1e-12;
    let s_hi = f(b.hi_ns);
    if ok(s_hi) {
        return Bracket {
            survived_ns: Some(b.hi_ns),
            failed_ns: None,
            survival_at_survived: s_hi,
            survival_at_failed: f64::NAN,
            evaluated: ev,
        };
    }
    let s_lo = f(b.lo_ns);
    if !ok(s_lo) {
        return Bracket {
            survived_ns: None,
            failed_ns: Some(b.lo_ns),
            survival_at_survived: f64::NAN,
            survival_at_failed: s_lo,
            evaluated: ev,
        };
    }
    let (mut lo, mut hi, mut slo, mut shi) = (b.lo_ns, b.hi_ns, s_lo, s_hi);
    while hi - lo > b.tolerance_ns {
        let mid = 0.5 * (lo + hi);
        let s = f(mid);
        if ok(s) {
            (lo, slo) = (mid, s);
        } else {
            (hi, shi) = (mid, s);
        }
    }
    Bracket { survived_ns: Some(lo), failed_ns: Some(hi), survival_at_survived: slo, survival_at_failed: shi, evaluated: ev }
}

/// One bisection result row.
#[derive(Debug, Clone)]
pub struct BisectResult {
    pub task: usize,
    pub variant: String,
    pub key: Vec<(String, String)>,
    pub bracket: Bracket,
    /// Runs per evaluated impulse (seeds × timings × heights).
    pub group_size: usize,
    /// Failed (non-ok) runs.
    pub failed_runs: usize,
    pub runs: Vec<Outcome>,
}

/// Runs the bisection for every (variant × group) task in `shard` (all when `None`).
/// The labels of a bisection group (push direction and the non-seed axes).
type GroupKey = Vec<(String, String)>;

pub fn run_bisection(sw: &Sweep, threads: usize, progress: bool, shard: Option<Shard>, duration_s: Option<f64>) -> Vec<BisectResult> {
    let Some(b) = sw.spec.bisect.clone() else { return Vec::new() };
    let dur = duration_s.unwrap_or(sw.spec.duration_s);
    let keys = sw.bisect_keys();
    // (task index, variant, group key)
    let tasks: Vec<(usize, usize, GroupKey)> = (0..sw.spec.variants.len())
        .flat_map(|v| keys.iter().cloned().map(move |k| (v, k)))
        .enumerate()
        .filter(|(i, _)| shard.is_none_or(|s| s.contains(*i)))
        .map(|(i, (v, k))| (i, v, k))
        .collect();
    let steps = 2 + ((b.hi_ns - b.lo_ns) / b.tolerance_ns).log2().ceil().max(0.0) as u64;
    let bar = progress_bar(tasks.len() as u64 * steps, progress, "bisection steps");
    let out = pool(threads).install(|| {
        tasks
            .par_iter()
            .map(|(task, v, key)| {
                let mut runs: Vec<Outcome> = Vec::new();
                let mut size = 0;
                let bracket = bisect(&b, |imp| {
                    let members: Vec<_> = sw.scenarios_at(imp).into_iter().filter(|s| group_key(s) == *key).collect();
                    size = members.len();
                    let os: Vec<Outcome> = members
                        .par_iter()
                        .map(|sc| {
                            let mut o = run_one(sw, &sw.graphs[*v], &run_sets(sw, *v, sc), dur, sc.push_start_s, false);
                            o.variant = sw.spec.variants[*v].name.clone();
                            o.labels = sc.labels.clone();
                            o
                        })
                        .collect();
                    bar.inc(1);
                    let survived = os.iter().filter(|o| o.status == "ok" && o.fell == Some(false)).count();
                    runs.extend(os);
                    survived as f64 / size.max(1) as f64
                });
                let failed_runs = runs.iter().filter(|o| o.status != "ok").count();
                BisectResult {
                    task: *task,
                    variant: sw.spec.variants[*v].name.clone(),
                    key: key.clone(),
                    bracket,
                    group_size: size,
                    failed_runs,
                    runs,
                }
            })
            .collect::<Vec<_>>()
    });
    bar.finish();
    out
}

/// Gives the bisection runs consecutive indices (task order, then evaluation order), so
/// they can be written as a run CSV.
pub fn number_runs(results: &mut [BisectResult]) -> Vec<Outcome> {
    let mut all = Vec::new();
    for r in results.iter_mut() {
        for o in &mut r.runs {
            // Task-major numbering that does not depend on the shard: task · 10⁶ + k.
            o.index = r.task * 1_000_000 + all.iter().filter(|x: &&Outcome| x.index / 1_000_000 == r.task).count();
            all.push(o.clone());
        }
    }
    all
}

/// The bisection table: one row per task.
pub fn table(sw: &Sweep, results: &[BisectResult]) -> super::csv::Table {
    let b = sw.spec.bisect.as_ref();
    let key_cols: Vec<String> = sw.bisect_keys().first().map(|k| k.iter().map(|(c, _)| c.clone()).collect()).unwrap_or_default();
    let mut header = vec!["task".to_string(), "variant".into()];
    header.extend(key_cols.iter().cloned());
    header.extend(
        [
            "survived_ns",
            "failed_ns",
            "survival_at_survived",
            "survival_at_failed",
            "runs_per_impulse",
            "failed_runs",
            "tolerance_ns",
            "min_survival",
        ]
        .map(String::from),
    );
    let f = |x: Option<f64>| x.map(super::spec::fmt_g).unwrap_or_default();
    let g = |x: f64| if x.is_nan() { String::new() } else { super::spec::fmt_g(x) };
    let mut rows: Vec<Vec<String>> = results
        .iter()
        .map(|r| {
            let mut row = vec![r.task.to_string(), r.variant.clone()];
            row.extend(key_cols.iter().map(|c| r.key.iter().find(|(k, _)| k == c).map(|(_, v)| v.clone()).unwrap_or_default()));
            row.extend([
                f(r.bracket.survived_ns),
                f(r.bracket.failed_ns),
                g(r.bracket.survival_at_survived),
                g(r.bracket.survival_at_failed),
                r.group_size.to_string(),
                r.failed_runs.to_string(),
                b.map(|b| super::spec::fmt_g(b.tolerance_ns)).unwrap_or_default(),
                b.map(|b| super::spec::fmt_g(b.min_survival)).unwrap_or_default(),
            ]);
            row
        })
        .collect();
    rows.sort_by_key(|r| r[0].parse::<usize>().unwrap_or(0));
    super::csv::Table { header, rows }
}
