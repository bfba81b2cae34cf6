//! The tune file (RON, `graphs/tune/*.ron`): what to evaluate, the parameters, the objective,
//! the constraints, the budget, the seed and the training and validation scenario sets.
//!
//! ```ron
//! (
//!     graph: "../demo_pid.ron",            // or `sweep: "../sweeps/x.ron"` (its first variant,
//!     set: ["blocks.disturbance.params.amplitude=0.0"],   // duration, metrics, monitor, bisect
//!     duration_s: 3.0,                     // and axes as the default training set)
//!     metrics: [Rmse(name: "pos", truth: "golden.position_m", estimate: "plant.position_m", components: 1)],
//!     params: [
//!         (path: "blocks.pid.params.kp", lo: 100.0, hi: 1600.0, scale: Log, initial: Some(200.0)),
//!         (path: "blocks.pid.params.kd", lo: 1.0, hi: 10.0, integer: true),
//!     ],
//!     objective: Minimize(Mean("pos_rmse_x")),
//!     constraints: [(value: Max("fell"), at_most: Some(0.0), when: [("push_impulse_ns", "0")])],
//!     budget: (evaluations: Some(200), wall_s: Some(1200.0)),
//!     seed: 1,
//!     optimizer: (sigma0: 0.3, population: None),
//!     training: [Seeds([1, 2])],
//!     validation: [Seeds([3, 4])],
//! )
//! ```
//!
//! With `sweep: "../sweeps/training.ron"`, `variant: Some("name")` picks the variant to tune
//! (default the first) and `validation_sweep: Some("../sweeps/validation.ron")` takes the
//! validation set from another sweep file's axes.
//!
//! The scenario sets are sweep axes ([`crate::sweep::spec::Axis`]); every candidate is one
//! sweep variant (the graph with the file's `set` and the candidate's parameters), evaluated on
//! every training scenario; metrics are the sweep's. Parameters are searched in a unit cube:
//! `Linear` maps `u ∈ [0, 1]` to `lo + u (hi − lo)`, `Log` to `lo (hi/lo)^u`; `integer`
//! parameters are rounded (after the mapping) before they are set.

use crate::sweep::spec::{Axis, BisectSpec, Metric, SweepFile, VariantSpec, fmt_f};
use anyhow::{Result, anyhow, bail};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A parsed tune file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuneFile {
    /// The graph to tune (relative to the tune file).
    #[serde(default)]
    pub graph: Option<String>,
    /// A sweep file to take the graph (its first variant, with its `set`), duration, metrics,
    /// monitor, bisection and (as the default training set) axes from.
    #[serde(default)]
    pub sweep: Option<String>,
    /// With `sweep`: the variant to tune (default the first).
    #[serde(default)]
    pub variant: Option<String>,
    /// A sweep file whose axes are the validation set (instead of `validation`), e.g. a
    /// validation campaign declared beside the training one.
    #[serde(default)]
    pub validation_sweep: Option<String>,
    /// Fixed overrides on the graph, `PATH=VALUE`.
    #[serde(default)]
    pub set: Vec<String>,
    /// Simulated seconds per run.
    #[serde(default)]
    pub duration_s: Option<f64>,
    #[serde(default)]
    pub metrics: Option<Vec<Metric>>,
    #[serde(default)]
    pub monitor: Option<String>,
    /// Bisection of the survivable impulse (needed by `SurvivedImpulse`).
    #[serde(default)]
    pub bisect: Option<BisectSpec>,
    pub params: Vec<Param>,
    pub objective: Objective,
    #[serde(default)]
    pub constraints: Vec<Constraint>,
    pub budget: Budget,
    #[serde(default = "one")]
    pub seed: u64,
    #[serde(default)]
    pub optimizer: OptimizerSpec,
    /// Training scenarios (sweep axes); default: the sweep file's axes, or one run.
    #[serde(default)]
    pub training: Option<Vec<Axis>>,
    /// Validation scenarios (sweep axes), evaluated for the initial and the best parameters.
    #[serde(default)]
    pub validation: Option<Vec<Axis>>,
}

fn one() -> u64 {
    1
}

/// A tuned parameter.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Param {
    /// The `--set` path (`blocks.NAME.params.FIELD`).
    pub path: String,
    pub lo: f64,
    pub hi: f64,
    #[serde(default)]
    pub scale: Scale,
    #[serde(default)]
    pub integer: bool,
    /// Start value (default: the middle of the scaled range).
    #[serde(default)]
    pub initial: Option<f64>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize)]
pub enum Scale {
    #[default]
    Linear,
    Log,
}

/// What a candidate's runs are reduced to.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub enum Aggregate {
    /// Mean of a metric column over the runs.
    Mean(String),
    Max(String),
    Min(String),
    Sum(String),
    /// Fraction of the runs that fell.
    FallFraction,
    /// Mean over the bisection groups of the largest survived impulse \[N s\] (`lo_ns` when
    /// even `lo_ns` falls); needs `bisect`.
    SurvivedImpulse,
    /// Smallest survived impulse over the groups.
    MinSurvivedImpulse,
}

impl Aggregate {
    pub fn column(&self) -> Option<&str> {
        match self {
            Aggregate::Mean(c) | Aggregate::Max(c) | Aggregate::Min(c) | Aggregate::Sum(c) => Some(c),
            _ => None,
        }
    }
    pub fn uses_bisection(&self) -> bool {
        matches!(self, Aggregate::SurvivedImpulse | Aggregate::MinSurvivedImpulse)
    }
    /// A short label (`mean(pos_rmse_x)`).
    pub fn label(&self) -> String {
        match self {
            Aggregate::Mean(c) => format!("mean({c})"),
            Aggregate::Max(c) => format!("max({c})"),
            Aggregate::Min(c) => format!("min({c})"),
            Aggregate::Sum(c) => format!("sum({c})"),
            Aggregate::FallFraction => "fall_fraction".into(),
            Aggregate::SurvivedImpulse => "mean_survived_ns".into(),
            Aggregate::MinSurvivedImpulse => "min_survived_ns".into(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
pub enum Objective {
    Minimize(Aggregate),
    Maximize(Aggregate),
}

impl Objective {
    pub fn aggregate(&self) -> &Aggregate {
        match self {
            Objective::Minimize(a) | Objective::Maximize(a) => a,
        }
    }
    /// +1 to minimise, −1 to maximise (the optimiser minimises `sign · value`).
    pub fn sign(&self) -> f64 {
        match self {
            Objective::Minimize(_) => 1.0,
            Objective::Maximize(_) => -1.0,
        }
    }
    pub fn label(&self) -> String {
        match self {
            Objective::Minimize(a) => format!("minimize {}", a.label()),
            Objective::Maximize(a) => format!("maximize {}", a.label()),
        }
    }
}

/// A constraint on an aggregate of (some of) the training runs: a candidate that violates it
/// ranks after every candidate that does not (among themselves by the size of the violation).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Constraint {
    pub value: Aggregate,
    #[serde(default)]
    pub at_most: Option<f64>,
    #[serde(default)]
    pub at_least: Option<f64>,
    /// Only the runs whose labels have these values (e.g. `[("push_impulse_ns", "0")]`).
    #[serde(default)]
    pub when: Vec<(String, String)>,
}

/// When to stop (whichever comes first; a generation is always finished).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Budget {
    #[serde(default)]
    pub evaluations: Option<usize>,
    #[serde(default)]
    pub generations: Option<usize>,
    /// Wall seconds of one invocation (a resumed run counts its own time).
    #[serde(default)]
    pub wall_s: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizerSpec {
    /// Initial step size in the unit cube of the parameters.
    #[serde(default = "default_sigma")]
    pub sigma0: f64,
    /// Population λ (default 4 + ⌊3 ln n⌋).
    #[serde(default)]
    pub population: Option<usize>,
}

fn default_sigma() -> f64 {
    0.3
}

impl Default for OptimizerSpec {
    fn default() -> Self {
        OptimizerSpec { sigma0: default_sigma(), population: None }
    }
}

/// A loaded and checked tune file.
#[derive(Debug, Clone)]
pub struct Tune {
    pub file: PathBuf,
    pub spec: TuneFile,
    /// The graph (relative to the current directory) and the fixed overrides.
    pub graph: PathBuf,
    /// The graph as the tune file names it (relative to the tune file's folder), for the
    /// generated sweeps.
    pub graph_rel: String,
    pub set: Vec<String>,
    pub duration_s: f64,
    pub metrics: Vec<Metric>,
    pub monitor: String,
    pub bisect: Option<BisectSpec>,
    pub training: Vec<Axis>,
    pub validation: Option<Vec<Axis>>,
}

/// `line:col` of the first occurrence of `needle` in `text`.
pub fn locate(text: &str, needle: &str) -> Option<(usize, usize)> {
    let i = text.find(needle)?;
    let before = &text[..i];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map(|l| l.chars().count()).unwrap_or(0) + 1;
    Some((line, col))
}

impl Tune {
    pub fn load(path: &Path) -> Result<Tune> {
        let text = std::fs::read_to_string(path).map_err(|e| anyhow!("cannot read tune file {}: {e}", path.display()))?;
        Self::parse(&text, path)
    }

    /// Parses and checks tune-file text; errors name `file:line:col` (for checks after
    /// parsing: the first occurrence of the offending text, else the field).
    pub fn parse(text: &str, path: &Path) -> Result<Tune> {
        let spec: TuneFile = gaitflow_framework::graph::ron_options()
            .from_str(text)
            .map_err(|e: ron::error::SpannedError| anyhow!("{}:{}:{}: {}", path.display(), e.span.start.line, e.span.start.col, e.code))?;
        let at = |needle: &str, what: &str, msg: String| match locate(text, needle) {
            Some((l, c)) => anyhow!("{}:{l}:{c}: {what}: {msg}", path.display()),
            None => anyhow!("{}: {what}: {msg}", path.display()),
        };
        let dir = path.parent().unwrap_or(Path::new("."));
        let (mut set, mut duration, mut metrics, mut monitor, mut bisect, mut axes) = (Vec::new(), None, None, None, None, None);
        let graph_rel = match (&spec.graph, &spec.sweep) {
            (Some(_), Some(_)) => bail!(at("sweep", "sweep", "give either `graph` or `sweep`, not both".into())),
            (None, None) => bail!(at("params", "graph", "the tune file names neither a `graph` nor a `sweep` to evaluate".into())),
            (Some(g), None) => g.clone(),
            (None, Some(s)) => {
                let sp = crate::sweep::spec::normalize(&dir.join(s));
                let sw = crate::sweep::Sweep::load(&sp).map_err(|e| at(s, "sweep", format!("{e:#}")))?;
                let v = match &spec.variant {
                    None => &sw.spec.variants[0],
                    Some(name) => sw.spec.variants.iter().find(|v| &v.name == name).ok_or_else(|| {
                        let names: Vec<&str> = sw.spec.variants.iter().map(|v| v.name.as_str()).collect();
                        at(name, "variant", format!("{s} has no variant {name:?}; it has {}", names.join(", ")))
                    })?,
                };
                let g = v.graph.clone().or(sw.spec.base.clone()).unwrap_or_default();
                // The sweep's graph path is relative to the sweep file; make it relative to ours.
                let sdir = Path::new(s).parent().unwrap_or(Path::new(""));
                set = v.set.clone();
                duration = Some(sw.spec.duration_s);
                metrics = Some(sw.spec.metrics.clone());
                monitor = Some(sw.spec.monitor.clone());
                bisect = sw.spec.bisect.clone();
                axes = Some(sw.spec.axes.clone());
                sdir.join(g).display().to_string()
            }
        };
        let graph = crate::sweep::spec::normalize(&dir.join(&graph_rel));
        if !graph.is_file() {
            bail!(at(spec.graph.as_deref().unwrap_or("sweep"), "graph", format!("{} does not exist", graph.display())));
        }
        set.extend(spec.set.iter().cloned());
        for s in &spec.set {
            if s.split_once('=').is_none_or(|(p, _)| p.trim().is_empty()) {
                bail!(at(s, "set", format!("expected an override `PATH=VALUE`, found {s:?}")));
            }
        }
        let duration_s = spec.duration_s.or(duration).unwrap_or(10.0);
        if !(duration_s.is_finite() && duration_s > 0.0) {
            bail!(at("duration_s", "duration_s", format!("expected a positive number of seconds, found {duration_s}")));
        }
        let metrics = spec.metrics.clone().or(metrics).unwrap_or_else(|| vec![Metric::Fell, Metric::TimeToFall, Metric::MaxInclination]);
        let monitor = spec.monitor.clone().or(monitor).unwrap_or_else(|| "monitor".into());
        let bisect = spec.bisect.clone().or(bisect);
        let training = spec.training.clone().or(axes).unwrap_or_default();
        if spec.variant.is_some() && spec.sweep.is_none() {
            bail!(at("variant", "variant", "`variant` picks a variant of the `sweep` file; this tune file names a graph".into()));
        }
        let validation = match (&spec.validation, &spec.validation_sweep) {
            (Some(_), Some(_)) => {
                bail!(at("validation_sweep", "validation_sweep", "give either `validation` or `validation_sweep`, not both".into()))
            }
            (v, None) => v.clone(),
            (None, Some(vs)) => {
                let sp = crate::sweep::spec::normalize(&dir.join(vs));
                Some(crate::sweep::Sweep::load(&sp).map_err(|e| at(vs, "validation_sweep", format!("{e:#}")))?.spec.axes)
            }
        };
        if spec.params.is_empty() {
            bail!(at("params", "params", "expected at least one parameter, found none".into()));
        }
        for (i, p) in spec.params.iter().enumerate() {
            let w = format!("params[{i}] ({})", p.path);
            let here = |msg: String| at(&p.path, &w, msg);
            if p.path.trim().is_empty() || p.path.contains('=') {
                bail!(here("expected a `--set` path such as blocks.pid.params.kp".into()));
            }
            if spec.params[..i].iter().any(|q| q.path == p.path) {
                bail!(here("the same path twice".into()));
            }
            if !(p.lo.is_finite() && p.hi.is_finite() && p.lo < p.hi) {
                bail!(here(format!("expected finite bounds lo < hi, found lo {} hi {}", p.lo, p.hi)));
            }
            if p.scale == Scale::Log && p.lo <= 0.0 {
                bail!(here(format!("a Log parameter needs lo > 0, found {}", p.lo)));
            }
            if p.integer && (p.lo.fract() != 0.0 || p.hi.fract() != 0.0) {
                bail!(here(format!("an integer parameter needs integer bounds, found {} and {}", p.lo, p.hi)));
            }
            if let Some(x) = p.initial
                && !(x.is_finite() && p.lo <= x && x <= p.hi)
            {
                bail!(here(format!("initial {x} is outside [{}, {}]", p.lo, p.hi)));
            }
        }
        let o = &spec.optimizer;
        if !(o.sigma0.is_finite() && o.sigma0 > 0.0 && o.sigma0 <= 1.0) {
            bail!(at("sigma0", "optimizer.sigma0", format!("expected a step size in (0, 1] (the unit cube), found {}", o.sigma0)));
        }
        if o.population.is_some_and(|l| l < 2) {
            bail!(at("population", "optimizer.population", "expected at least 2 candidates per generation".into()));
        }
        let b = &spec.budget;
        if b.evaluations.is_none() && b.generations.is_none() && b.wall_s.is_none() {
            bail!(at("budget", "budget", "give at least one of evaluations, generations and wall_s".into()));
        }
        if b.evaluations == Some(0) || b.generations == Some(0) || b.wall_s.is_some_and(|w| !(w.is_finite() && w > 0.0)) {
            bail!(at("budget", "budget", "the budget must be positive".into()));
        }
        let tune = Tune {
            file: path.to_path_buf(),
            spec: spec.clone(),
            graph,
            graph_rel,
            set,
            duration_s,
            metrics,
            monitor,
            bisect,
            training,
            validation,
        };
        let cols = crate::sweep::run::metric_columns(&tune.sweep(&[], &tune.training));
        let mut aggs = vec![("objective", spec.objective.aggregate())];
        aggs.extend(spec.constraints.iter().map(|c| ("constraints", &c.value)));
        for (what, a) in aggs {
            if let Some(c) = a.column()
                && !cols.iter().any(|x| x == c)
            {
                bail!(at(c, what, format!("no metric column {c:?}; the metrics give {}", cols.join(", "))));
            }
            if a.uses_bisection() {
                if tune.bisect.is_none() {
                    bail!(at(&a.label(), what, "SurvivedImpulse needs a `bisect` section (and a Push axis)".into()));
                }
                if tune.validation.as_ref().is_some_and(|v| !v.iter().any(|x| matches!(x, Axis::Push(_)))) {
                    bail!(at(
                        "validation",
                        "validation",
                        "the objective bisects the push impulse: the validation set needs a Push axis".into()
                    ));
                }
            }
            if matches!(a, Aggregate::FallFraction) && !tune.metrics.iter().any(|m| matches!(m, Metric::Fell)) {
                bail!(at("FallFraction", what, "FallFraction needs the Fell metric".into()));
            }
        }
        for (i, c) in spec.constraints.iter().enumerate() {
            if c.at_most.is_none() && c.at_least.is_none() {
                bail!(at("constraints", &format!("constraints[{i}]"), "give at_most and/or at_least".into()));
            }
            if c.value.uses_bisection() && !c.when.is_empty() {
                bail!(at("when", &format!("constraints[{i}]"), "`when` filters runs; bisection results have no such labels".into()));
            }
        }
        // The sweeps this file generates must be valid sweeps (axes, metrics, bisection).
        for (name, axes) in [("training", Some(&tune.training)), ("validation", tune.validation.as_ref())] {
            if let Some(axes) = axes {
                crate::sweep::Sweep::from_spec(tune.sweep_file(vec![tune.variant("check", &tune.initial_values())], axes.clone()), path)
                    .map_err(|e| at(name, name, format!("{e:#}")))?;
            }
        }
        Ok(tune)
    }

    /// Parameter values at a point `u` of the unit cube (integers rounded).
    pub fn values(&self, u: &[f64]) -> Vec<f64> {
        self.spec
            .params
            .iter()
            .zip(u)
            .map(|(p, &u)| {
                let u = u.clamp(0.0, 1.0);
                let x = match p.scale {
                    Scale::Linear => p.lo + u * (p.hi - p.lo),
                    Scale::Log => p.lo * (p.hi / p.lo).powf(u),
                };
                let x = x.clamp(p.lo, p.hi);
                if p.integer { x.round() } else { x }
            })
            .collect()
    }

    /// The unit-cube point of parameter values.
    pub fn unit(&self, x: &[f64]) -> Vec<f64> {
        self.spec
            .params
            .iter()
            .zip(x)
            .map(|(p, &x)| match p.scale {
                Scale::Linear => (x - p.lo) / (p.hi - p.lo),
                Scale::Log => (x / p.lo).ln() / (p.hi / p.lo).ln(),
            })
            .collect()
    }

    /// The initial unit-cube point.
    pub fn initial_unit(&self) -> Vec<f64> {
        self.spec
            .params
            .iter()
            .map(|p| match p.initial {
                Some(x) => self.unit_of(p, x),
                None => 0.5,
            })
            .collect()
    }

    fn unit_of(&self, p: &Param, x: f64) -> f64 {
        match p.scale {
            Scale::Linear => (x - p.lo) / (p.hi - p.lo),
            Scale::Log => (x / p.lo).ln() / (p.hi / p.lo).ln(),
        }
    }

    /// The initial parameter values.
    pub fn initial_values(&self) -> Vec<f64> {
        self.spec.params.iter().zip(self.initial_unit()).map(|(p, u)| p.initial.unwrap_or_else(|| self.values_one(p, u))).collect()
    }

    fn values_one(&self, p: &Param, u: f64) -> f64 {
        let x = match p.scale {
            Scale::Linear => p.lo + u * (p.hi - p.lo),
            Scale::Log => p.lo * (p.hi / p.lo).powf(u),
        };
        if p.integer { x.round() } else { x }
    }

    /// A parameter value as RON text (`400.0`; integers `3`).
    pub fn value_text(&self, i: usize, x: f64) -> String {
        if self.spec.params[i].integer { format!("{}", x as i64) } else { fmt_f(x) }
    }

    /// The overrides of a candidate: the file's `set`, then `PATH=VALUE` per parameter.
    pub fn candidate_sets(&self, x: &[f64]) -> Vec<String> {
        let mut s = self.set.clone();
        s.extend(self.spec.params.iter().enumerate().map(|(i, p)| format!("{}={}", p.path, self.value_text(i, x[i]))));
        s
    }

    /// One sweep variant for a candidate.
    pub fn variant(&self, name: &str, x: &[f64]) -> VariantSpec {
        VariantSpec { name: name.into(), graph: Some(self.graph_rel.clone()), set: self.candidate_sets(x) }
    }

    /// The sweep file of variants `variants` over `axes`.
    pub fn sweep_file(&self, variants: Vec<VariantSpec>, axes: Vec<Axis>) -> SweepFile {
        SweepFile {
            duration_s: self.duration_s,
            base: None,
            variants,
            axes,
            metrics: self.metrics.clone(),
            monitor: self.monitor.clone(),
            bisect: self.bisect.clone(),
            plots: Default::default(),
        }
    }

    /// The in-memory sweep of candidates `(name, values)` over `axes` (graph paths relative
    /// to the tune file). With no candidates, a placeholder variant (for the column list).
    pub fn sweep(&self, cands: &[(String, Vec<f64>)], axes: &[Axis]) -> crate::sweep::Sweep {
        let vs: Vec<VariantSpec> = if cands.is_empty() {
            vec![self.variant("initial", &self.initial_values())]
        } else {
            cands.iter().map(|(n, x)| self.variant(n, x)).collect()
        };
        let graphs = vs.iter().map(|_| self.graph.clone()).collect();
        crate::sweep::Sweep { file: self.file.clone(), spec: self.sweep_file(vs, axes.to_vec()), graphs }
    }

    /// Whether the objective (or a constraint) needs the bisection.
    pub fn bisects(&self) -> bool {
        self.spec.objective.aggregate().uses_bisection() || self.spec.constraints.iter().any(|c| c.value.uses_bisection())
    }
}
