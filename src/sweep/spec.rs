//! The sweep file (RON): variants × scenario axes × metrics, and its expansion into runs.
//!
//! ```ron
//! (
//!     duration_s: 12.0,
//!     variants: [
//!         (name: "off", graph: "../ablation/adaptation_off.ron"),
//!         (name: "A", graph: "../push_in_place_adapt.ron", set: ["blocks.adapt.params.coupled=false"]),
//!     ],
//!     axes: [
//!         Set(name: "gait", values: [(label: "in_place", set: []), (label: "forward", set: ["..."])]),
//!         Template(name: "mass", template: "blocks.robot.params.mass_scale={}", values: ["1.0", "1.05"]),
//!         Push((impulse_ns: [10.0, 20.0], direction_deg: [0.0, 90.0], timing: Phases(reference_s: 5.3, period_s: 0.8, phases: [0.0, 0.5]))),
//!         Seeds([1, 2, 3]),
//!     ],
//!     metrics: [Fell, TimeToFall, MaxInclination, TouchDowns, FootstepModifications(wire: "adapt.modifications"),
//!               Rmse(name: "rate", truth: "robot.true_inclination_rate_rad_per_s",
//!                    estimate: "est.estimated_inclination_rate_rad_per_s", from_s: 1.0)],
//! )
//! ```
//!
//! Paths of graphs are relative to the sweep file. Scenarios are the cartesian product of the
//! axes, the first axis varying slowest; runs are variants × scenarios, the variant varying
//! slowest. Run `i` of that list always has index `i` (shards, CSV order, merge).

use anyhow::{Result, anyhow, bail};
use serde::{Deserialize, Serialize};
use std::path::{Component, Path, PathBuf};

/// A parsed sweep file.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// Simulated seconds per run.
    pub duration_s: f64,
    /// The graph of variants that name none (relative to the sweep file).
    #[serde(default)]
    pub base: Option<String>,
    pub variants: Vec<VariantSpec>,
    #[serde(default)]
    pub axes: Vec<Axis>,
    #[serde(default = "default_metrics")]
    pub metrics: Vec<Metric>,
    /// The WalkingMonitor block whose outputs give fell / time to fall / max |φ|.
    #[serde(default = "default_monitor")]
    pub monitor: String,
    /// Bisection mode (`gaitflow sweep --bisect`): the largest survivable push impulse.
    #[serde(default)]
    pub bisect: Option<BisectSpec>,
    /// Plots written with `--plots DIR`.
    #[serde(default)]
    pub plots: PlotSpec,
}

fn default_monitor() -> String {
    "monitor".into()
}

fn default_metrics() -> Vec<Metric> {
    vec![Metric::Fell, Metric::TimeToFall, Metric::MaxInclination]
}

/// One variant: a graph and overrides on it.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct VariantSpec {
    pub name: String,
    #[serde(default)]
    pub graph: Option<String>,
    /// `--set` overrides, `PATH=VALUE`.
    #[serde(default)]
    pub set: Vec<String>,
}

/// One level of a [`Axis::Set`] axis.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Level {
    pub label: String,
    #[serde(default)]
    pub set: Vec<String>,
}

/// A scenario axis: every axis maps each of its values to `--set` overrides.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub enum Axis {
    /// Named levels, each a list of overrides (terrain, walking speed, ...).
    Set { name: String, values: Vec<Level> },
    /// One override with `{}` replaced by each value (mass error, push height, ...).
    Template { name: String, template: String, values: Vec<String> },
    /// Graph seeds (`seed=N`).
    Seeds(Vec<u64>),
    /// Pushes on the simulated robot: the product of impulse (or peak force), direction, timing
    /// and height, each one push written to `blocks.BLOCK.params.pushes`.
    Push(PushAxis),
}

/// When a push starts.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub enum Timing {
    /// Absolute start times \[s\].
    Times(Vec<f64>),
    /// `reference_s + phase · period_s` for each phase in \[0, 1): timing within the gait
    /// cycle (with 0.8 s steps, `period_s: 0.8` and a `reference_s` at a touch-down).
    Phases { reference_s: f64, period_s: f64, phases: Vec<f64> },
}

/// The convenience axis for pushes (module doc).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PushAxis {
    /// The SimulatedRobot block.
    #[serde(default = "default_robot")]
    pub block: String,
    /// Impulses \[N s\] (peak force from the profile and duration); 0 = no push.
    #[serde(default)]
    pub impulse_ns: Vec<f64>,
    /// Peak forces \[N\] (instead of impulses).
    #[serde(default)]
    pub peak_force_n: Vec<f64>,
    /// Directions in the floor plane \[deg\] (0: from behind, pushing forward; 90: to the left).
    pub direction_deg: Vec<f64>,
    pub timing: Timing,
    /// Heights of the point of application \[m\].
    #[serde(default = "default_heights")]
    pub height_m: Vec<f64>,
    /// Push duration T \[s\] (0.2244 s: 70 N half-sine = 10 N s, thesis section 5.5.2).
    #[serde(default = "default_push_duration")]
    pub duration_s: f64,
    /// `HalfSine` (impulse 2 F T / π) or `Rectangle` (impulse F T).
    #[serde(default = "default_profile")]
    pub profile: String,
}

fn default_robot() -> String {
    "robot".into()
}
fn default_heights() -> Vec<f64> {
    vec![1.2]
}
fn default_push_duration() -> f64 {
    0.2244
}
fn default_profile() -> String {
    "HalfSine".into()
}

impl PushAxis {
    /// Peak force of a push of `impulse` N s.
    pub fn peak_for_impulse(&self, impulse: f64) -> f64 {
        match self.profile.as_str() {
            "Rectangle" => impulse / self.duration_s,
            _ => impulse * std::f64::consts::PI / (2.0 * self.duration_s),
        }
    }
    /// Impulse of a push with peak force `peak`.
    pub fn impulse_for_peak(&self, peak: f64) -> f64 {
        match self.profile.as_str() {
            "Rectangle" => peak * self.duration_s,
            _ => 2.0 * peak * self.duration_s / std::f64::consts::PI,
        }
    }
    /// `(start_s, phase or NaN)` of every timing.
    pub fn starts(&self) -> Vec<(f64, Option<f64>)> {
        match &self.timing {
            Timing::Times(t) => t.iter().map(|&s| (s, None)).collect(),
            Timing::Phases { reference_s, period_s, phases } => phases.iter().map(|&p| (reference_s + p * period_s, Some(p))).collect(),
        }
    }
    /// The override for one push (`pushes=[]` for a zero impulse).
    pub fn set_arg(&self, peak: f64, direction_deg: f64, start_s: f64, height_m: f64) -> String {
        if peak == 0.0 {
            return format!("blocks.{}.params.pushes=[]", self.block);
        }
        format!(
            "blocks.{}.params.pushes=[(start_s: {}, duration_s: {}, peak_force_n: {}, direction_rad: {}, height_m: {}, profile: {})]",
            self.block,
            fmt_f(start_s),
            fmt_f(self.duration_s),
            fmt_f(peak),
            fmt_f(direction_deg.to_radians()),
            fmt_f(height_m),
            self.profile
        )
    }
}

/// A number as RON/CSV text that reads back to the same f64 (`1.0`, not `1`).
pub fn fmt_f(x: f64) -> String {
    let s = format!("{x:?}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") { s } else { format!("{s}.0") }
}

/// What a run reports (CSV columns).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub enum Metric {
    /// `fell` (0/1) from the monitor's `fell_at_s`.
    Fell,
    /// `fell_at_s` and `time_to_fall_s` (after the push start, or after 0 without a push).
    TimeToFall,
    /// `max_phi_x_rad`, `max_phi_y_rad`: the monitor's max |φ| before a fall.
    MaxInclination,
    /// `distance_x_m`, `distance_y_m`: the monitor's CoG travel.
    Distance,
    /// `touch_downs`: the final `touch_downs` of the walking state wire.
    TouchDowns {
        #[serde(default = "default_state_wire")]
        wire: String,
    },
    /// `footstep_modifications`: final value of the adaptation's count (empty where the
    /// variant has no such wire).
    FootstepModifications {
        #[serde(default = "default_mods_wire")]
        wire: String,
    },
    /// `NAME_rmse_x`, `NAME_rmse_y`, ...: RMSE per component between two vector wires over
    /// `from_s <= t < to_s`, and before the monitor's fall time if the robot fell (e.g. true
    /// vs estimated inclination rate, Fig. 5.12).
    Rmse {
        name: String,
        truth: String,
        estimate: String,
        #[serde(default)]
        from_s: f64,
        #[serde(default)]
        to_s: Option<f64>,
        /// Number of components (2 for an inclination [x, y]; 1 also for a scalar wire).
        #[serde(default = "default_components")]
        components: usize,
    },
    /// `COLUMN`: the final value of a wire (`block.port`), optionally a field (`a.b`).
    Final {
        column: String,
        wire: String,
        #[serde(default)]
        field: String,
    },
    /// `time_BLOCK_mean_us`, `time_BLOCK_max_us`: per-block step times. Wall-clock numbers:
    /// they differ between runs (everything else in a row is deterministic).
    BlockTiming { blocks: Vec<String> },
}

fn default_state_wire() -> String {
    "fsm.state".into()
}
fn default_mods_wire() -> String {
    "adapt.modifications".into()
}
fn default_components() -> usize {
    2
}

/// Bisection mode: per variant, direction and combination of the other axes, the largest
/// impulse in `[lo_ns, hi_ns]` that is survived, to within `tolerance_ns`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BisectSpec {
    pub lo_ns: f64,
    pub hi_ns: f64,
    pub tolerance_ns: f64,
    /// Survived = the fraction of (seed × timing × ...) runs that do not fall is at least
    /// this (1.0: all of them survive).
    #[serde(default = "one")]
    pub min_survival: f64,
}

fn one() -> f64 {
    1.0
}

/// Plots (`--plots DIR`).
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PlotSpec {
    /// Runs (indices) whose traces of `trace_wire` are plotted.
    #[serde(default)]
    pub trace_runs: Vec<usize>,
    /// The wire of the traces (default `robot.inclination_rad`).
    #[serde(default)]
    pub trace_wire: Option<String>,
    /// Runs (indices) whose feet are drawn in a top view: ideal (`ideal_wire`, default
    /// `sampler.w_d`) against modified (`modified_wire`, default `modifier.w_adapted`) foot
    /// paths, world x/y = CoG + foot relative to the CoG (Fig. 7.8/7.20).
    #[serde(default)]
    pub footstep_runs: Vec<usize>,
    #[serde(default)]
    pub ideal_wire: Option<String>,
    #[serde(default)]
    pub modified_wire: Option<String>,
}

impl PlotSpec {
    pub fn ideal(&self) -> String {
        self.ideal_wire.clone().unwrap_or_else(|| "sampler.w_d".into())
    }
    pub fn modified(&self) -> String {
        self.modified_wire.clone().unwrap_or_else(|| "modifier.w_adapted".into())
    }
}

/// A sweep file resolved: paths made relative to the current directory.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub file: PathBuf,
    pub spec: SweepFile,
    /// Graph path of every variant.
    pub graphs: Vec<PathBuf>,
}

/// One scenario: its labels (CSV columns), overrides, and the push start (for the time to fall).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scenario {
    pub labels: Vec<(String, String)>,
    pub set: Vec<String>,
    pub push_start_s: Option<f64>,
    /// The push impulse of this scenario \[N s\], if a push axis is present.
    pub impulse_ns: Option<f64>,
}

/// One run of a sweep.
#[derive(Debug, Clone)]
pub struct RunSpec {
    pub index: usize,
    pub variant: usize,
    pub scenario: Scenario,
}

/// `a/b/../c` → `a/c` (lexically, for readable command lines).
pub fn normalize(p: &Path) -> PathBuf {
    let mut out: Vec<Component> = Vec::new();
    for c in p.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir if matches!(out.last(), Some(Component::Normal(_))) => {
                out.pop();
            }
            c => out.push(c),
        }
    }
    if out.is_empty() { PathBuf::from(".") } else { out.iter().collect() }
}

impl Sweep {
    /// Reads and checks a sweep file; errors name `file:line:col`.
    pub fn load(path: &Path) -> Result<Sweep> {
        let text = std::fs::read_to_string(path).map_err(|e| anyhow!("cannot read sweep file {}: {e}", path.display()))?;
        Self::parse(&text, path)
    }

    /// Parses sweep-file text; `path` locates relative graph paths and error messages.
    pub fn parse(text: &str, path: &Path) -> Result<Sweep> {
        let spec: SweepFile = gaitflow_framework::graph::ron_options()
            .from_str(text)
            .map_err(|e: ron::error::SpannedError| anyhow!("{}:{}:{}: {}", path.display(), e.span.start.line, e.span.start.col, e.code))?;
        Self::from_spec(spec, path)
    }

    /// Checks a parsed sweep file as [`parse`](Self::parse) does (`path` locates relative
    /// graph paths and names the file in errors).
    pub fn from_spec(spec: SweepFile, path: &Path) -> Result<Sweep> {
        let dir = path.parent().unwrap_or(Path::new("."));
        let here = |what: &str, msg: String| anyhow!("{}: {what}: {msg}", path.display());
        if !(spec.duration_s.is_finite() && spec.duration_s > 0.0) {
            bail!(here("duration_s", format!("expected a positive number of seconds, found {}", spec.duration_s)));
        }
        if spec.variants.is_empty() {
            bail!(here("variants", "expected at least one variant, found none".into()));
        }
        let mut graphs = Vec::new();
        for (i, v) in spec.variants.iter().enumerate() {
            if v.name.is_empty() || v.name.contains([',', '"', '\n']) {
                bail!(here(
                    &format!("variants[{i}].name"),
                    format!("expected a non-empty name without commas or quotes, found {:?}", v.name)
                ));
            }
            if spec.variants[..i].iter().any(|w| w.name == v.name) {
                bail!(here(&format!("variants[{i}].name"), format!("duplicate variant name {:?}", v.name)));
            }
            let g =
                v.graph.as_ref().or(spec.base.as_ref()).ok_or_else(|| {
                    here(&format!("variants[{i}] ({})", v.name), "names no graph and the sweep has no `base` graph".into())
                })?;
            let gp = normalize(&dir.join(g));
            if !gp.is_file() {
                bail!(here(&format!("variants[{i}] ({})", v.name), format!("graph {} does not exist", gp.display())));
            }
            for s in &v.set {
                check_set(s).map_err(|m| here(&format!("variants[{i}].set"), m))?;
            }
            graphs.push(gp);
        }
        let mut names: Vec<&str> = Vec::new();
        for (i, a) in spec.axes.iter().enumerate() {
            let w = format!("axes[{i}]");
            let name = match a {
                Axis::Set { name, values } => {
                    if values.is_empty() {
                        bail!(here(&w, format!("axis {name:?} has no values")));
                    }
                    for l in values {
                        for s in &l.set {
                            check_set(s).map_err(|m| here(&w, m))?;
                        }
                    }
                    name.as_str()
                }
                Axis::Template { name, template, values } => {
                    if !template.contains("{}") {
                        bail!(here(&w, format!("template {template:?} has no `{{}}` to put the value in")));
                    }
                    check_set(template).map_err(|m| here(&w, m))?;
                    if values.is_empty() {
                        bail!(here(&w, format!("axis {name:?} has no values")));
                    }
                    name.as_str()
                }
                Axis::Seeds(s) => {
                    if s.is_empty() {
                        bail!(here(&w, "Seeds([]) has no seeds".into()));
                    }
                    "seed"
                }
                Axis::Push(p) => {
                    check_push(p, spec.bisect.is_some()).map_err(|m| here(&w, m))?;
                    "push"
                }
            };
            if names.contains(&name) {
                bail!(here(&w, format!("two axes named {name:?}")));
            }
            names.push(name);
        }
        if let Some(b) = &spec.bisect {
            if !(b.lo_ns.is_finite() && b.hi_ns.is_finite() && 0.0 <= b.lo_ns && b.lo_ns < b.hi_ns) {
                bail!(here("bisect", format!("expected 0 <= lo_ns < hi_ns, found lo_ns {} hi_ns {}", b.lo_ns, b.hi_ns)));
            }
            if !(b.tolerance_ns.is_finite() && b.tolerance_ns > 0.0) {
                bail!(here("bisect.tolerance_ns", format!("expected a positive impulse, found {}", b.tolerance_ns)));
            }
            if !(b.min_survival > 0.0 && b.min_survival <= 1.0) {
                bail!(here("bisect.min_survival", format!("expected a fraction in (0, 1], found {}", b.min_survival)));
            }
            if !spec.axes.iter().any(|a| matches!(a, Axis::Push(_))) {
                bail!(here("bisect", "needs a Push axis (its directions, timings and heights; the impulse is bisected)".into()));
            }
        }
        for m in &spec.metrics {
            if let Metric::Rmse { name, from_s, to_s, components, .. } = m
                && (name.is_empty()
                    || !(1..=6).contains(components)
                    || !from_s.is_finite()
                    || to_s.is_some_and(|t| t.partial_cmp(from_s) != Some(std::cmp::Ordering::Greater)))
            {
                bail!(here("metrics", format!("Rmse {name:?}: expected a name, 1-6 components and from_s < to_s")));
            }
        }
        Ok(Sweep { file: path.to_path_buf(), spec, graphs })
    }

    /// The scenarios: the cartesian product of the axes (first axis slowest).
    pub fn scenarios(&self) -> Vec<Scenario> {
        let mut out = vec![Scenario::default()];
        for a in &self.spec.axes {
            let levels = axis_levels(a, None);
            out = out.iter().flat_map(|s| levels.iter().map(move |l| merge(s, l))).collect();
        }
        out
    }

    /// The scenarios with every push of the push axis set to `impulse` N s (bisection).
    pub fn scenarios_at(&self, impulse: f64) -> Vec<Scenario> {
        let mut out = vec![Scenario::default()];
        for a in &self.spec.axes {
            let levels = axis_levels(a, Some(impulse));
            out = out.iter().flat_map(|s| levels.iter().map(move |l| merge(s, l))).collect();
        }
        out
    }

    /// The bisection groups: the distinct [`group_key`]s of the scenarios, in order.
    pub fn bisect_keys(&self) -> Vec<Vec<(String, String)>> {
        let mut keys: Vec<Vec<(String, String)>> = Vec::new();
        for s in self.scenarios_at(1.0) {
            let k = group_key(&s);
            if !keys.contains(&k) {
                keys.push(k);
            }
        }
        keys
    }

    /// Every run: variants × scenarios.
    pub fn runs(&self) -> Vec<RunSpec> {
        let sc = self.scenarios();
        let mut runs = Vec::new();
        for v in 0..self.spec.variants.len() {
            for s in &sc {
                runs.push(RunSpec { index: runs.len(), variant: v, scenario: s.clone() });
            }
        }
        runs
    }

    /// The push axis, if any.
    pub fn push_axis(&self) -> Option<&PushAxis> {
        self.spec.axes.iter().find_map(|a| if let Axis::Push(p) = a { Some(p) } else { None })
    }

    /// The CSV columns of the scenario labels, in order.
    pub fn label_columns(&self) -> Vec<String> {
        self.scenarios().first().map(|s| s.labels.iter().map(|(k, _)| k.clone()).collect()).unwrap_or_default()
    }
}

/// The bisection group of a scenario: its labels without the impulse, seed, timing and height
/// (the members of a group are the seeds × timings × heights over which survival is counted).
pub fn group_key(s: &Scenario) -> Vec<(String, String)> {
    s.labels
        .iter()
        .filter(|(k, _)| {
            !matches!(k.as_str(), "seed" | "push_start_s" | "push_phase" | "push_height_m" | "push_impulse_ns" | "push_peak_n")
        })
        .cloned()
        .collect()
}

fn merge(a: &Scenario, b: &Scenario) -> Scenario {
    let mut s = a.clone();
    s.labels.extend(b.labels.iter().cloned());
    s.set.extend(b.set.iter().cloned());
    s.push_start_s = b.push_start_s.or(a.push_start_s);
    s.impulse_ns = b.impulse_ns.or(a.impulse_ns);
    s
}

/// The levels of one axis as partial scenarios. `impulse`: replace the push axis's impulse
/// list by this one value (bisection).
fn axis_levels(a: &Axis, impulse: Option<f64>) -> Vec<Scenario> {
    match a {
        Axis::Set { name, values } => values
            .iter()
            .map(|l| Scenario { labels: vec![(name.clone(), l.label.clone())], set: l.set.clone(), ..Default::default() })
            .collect(),
        Axis::Template { name, template, values } => values
            .iter()
            .map(|v| Scenario { labels: vec![(name.clone(), v.clone())], set: vec![template.replace("{}", v)], ..Default::default() })
            .collect(),
        Axis::Seeds(seeds) => seeds
            .iter()
            .map(|s| Scenario { labels: vec![("seed".into(), s.to_string())], set: vec![format!("seed={s}")], ..Default::default() })
            .collect(),
        Axis::Push(p) => {
            // (impulse, peak) pairs.
            let forces: Vec<(f64, f64)> = match impulse {
                Some(i) => vec![(i, p.peak_for_impulse(i))],
                None if !p.impulse_ns.is_empty() => p.impulse_ns.iter().map(|&i| (i, p.peak_for_impulse(i))).collect(),
                None => p.peak_force_n.iter().map(|&f| (p.impulse_for_peak(f), f)).collect(),
            };
            let mut out = Vec::new();
            for &(imp, peak) in &forces {
                for &d in &p.direction_deg {
                    for &(start, phase) in &p.starts() {
                        for &h in &p.height_m {
                            let mut labels = vec![
                                ("push_impulse_ns".to_string(), fmt_g(imp)),
                                ("push_peak_n".to_string(), fmt_g(peak)),
                                ("push_dir_deg".to_string(), fmt_g(d)),
                                ("push_start_s".to_string(), fmt_g(start)),
                            ];
                            if let Some(ph) = phase {
                                labels.push(("push_phase".into(), fmt_g(ph)));
                            }
                            if p.height_m.len() > 1 {
                                labels.push(("push_height_m".into(), fmt_g(h)));
                            }
                            out.push(Scenario {
                                labels,
                                set: vec![p.set_arg(peak, d, start, h)],
                                push_start_s: (peak != 0.0).then_some(start),
                                impulse_ns: Some(imp),
                            });
                        }
                    }
                }
            }
            out
        }
    }
}

/// A short exact-enough number for labels (6 significant digits).
pub fn fmt_g(x: f64) -> String {
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

fn check_set(s: &str) -> Result<(), String> {
    match s.split_once('=') {
        Some((p, _)) if !p.trim().is_empty() => Ok(()),
        _ => Err(format!("expected an override `PATH=VALUE` (e.g. blocks.robot.params.mass_scale=1.05), found {s:?}")),
    }
}

fn check_push(p: &PushAxis, bisect: bool) -> Result<(), String> {
    if !p.impulse_ns.is_empty() && !p.peak_force_n.is_empty() {
        return Err("a Push axis needs exactly one of impulse_ns and peak_force_n, found both".into());
    }
    if p.impulse_ns.is_empty() && p.peak_force_n.is_empty() && !bisect {
        return Err("a Push axis needs one of impulse_ns and peak_force_n (or a bisect section), found neither".into());
    }
    if let Some(x) = p.impulse_ns.iter().chain(&p.peak_force_n).find(|x| !(x.is_finite() && **x >= 0.0)) {
        return Err(format!("push impulses/forces must be non-negative numbers, found {x}"));
    }
    if p.direction_deg.is_empty() || p.direction_deg.iter().any(|d| !d.is_finite()) {
        return Err("direction_deg: expected at least one finite direction in degrees".into());
    }
    if p.height_m.is_empty() || p.height_m.iter().any(|h| !(h.is_finite() && *h > 0.0)) {
        return Err("height_m: expected at least one positive height".into());
    }
    if !(p.duration_s.is_finite() && p.duration_s > 0.0) {
        return Err(format!("duration_s: expected a positive push duration, found {}", p.duration_s));
    }
    if !matches!(p.profile.as_str(), "HalfSine" | "Rectangle") {
        return Err(format!("profile: expected HalfSine or Rectangle, found {:?}", p.profile));
    }
    let starts = p.starts();
    if starts.is_empty() || starts.iter().any(|(s, _)| !(s.is_finite() && *s >= 0.0)) {
        return Err("timing: expected at least one non-negative start time".into());
    }
    if let Timing::Phases { period_s, phases, .. } = &p.timing
        && (period_s.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) || phases.iter().any(|x| !(0.0..1.0).contains(x)))
    {
        return Err("timing: Phases needs period_s > 0 and phases in [0, 1)".into());
    }
    Ok(())
}
