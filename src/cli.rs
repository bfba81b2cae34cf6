//! The `gaitflow` command line: run, check, dot, blocks, test, replay, sweep, robot, echo, plot.
//!
//! A downstream crate gets the whole CLI with its own block kinds added by calling
//! [`main`] from its binary with a registry it extended (see `examples/custom_block/`):
//!
//! ```no_run
//! fn main() -> std::process::ExitCode {
//!     let mut registry = gaitflow::registry();
//!     // registry.add::<my_crate::MyBlock>();
//!     gaitflow::cli::main(registry)
//! }
//! ```

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Parser, Subcommand};
use gaitflow_framework::golden::{Recording, compare};
use gaitflow_framework::{GraphSpec, McapRecorder, Program, RealTimeOptions, RunOptions, RunReport, build, load_file};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::{Arc, OnceLock};

use crate::robot;
use gaitflow_framework::Registry;

#[derive(Parser)]
#[command(name = "gaitflow", version, about = "Deterministic multirate dataflow runtime for robot control")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Args, Clone)]
struct GraphArgs {
    /// The graph file (RON).
    graph: PathBuf,
    /// Override a setting: `blocks.NAME.params.FIELD=VALUE`, `blocks.NAME.kind=Kind`, `seed=7`, ...
    #[arg(long = "set", value_name = "PATH=VALUE")]
    set: Vec<String>,
}

#[derive(Args, Clone)]
struct RunArgs {
    #[command(flatten)]
    g: GraphArgs,
    /// Simulated seconds (default: the graph's `duration_s`, else 10 s).
    #[arg(long)]
    duration: Option<f64>,
    /// Record the selected wires to this MCAP file.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Run one thread per rate group against wall-clock deadlines instead of lockstep.
    #[arg(long)]
    realtime: bool,
    /// With --realtime or --live: wall seconds per simulated second (default 1.0).
    #[arg(long)]
    time_scale: Option<f64>,
    /// With --realtime: no sleeping, threads run as fast as their dependencies allow.
    #[arg(long, requires = "realtime", conflicts_with = "time_scale")]
    free_run: bool,
    /// With --realtime: SCHED_FIFO priority of the fastest group (slower groups get less).
    #[arg(long, requires = "realtime")]
    fifo: Option<i32>,
    /// With --realtime: CPUs to pin the rate-group threads to, e.g. `2,3`.
    #[arg(long, requires = "realtime", value_delimiter = ',')]
    cpus: Vec<usize>,
    /// With --realtime: lock all memory in RAM (mlockall) before the threads start; needs
    /// root, CAP_IPC_LOCK or a large enough memlock limit.
    #[arg(long, requires = "realtime")]
    mlockall: bool,
    /// Serve the recorded channels live over the Foxglove WebSocket protocol: open
    /// `ws://ADDR:PORT` in Foxglove (default 127.0.0.1:8765, this machine only; 0.0.0.0:PORT
    /// lets other machines watch). Read-only: clients cannot publish, set parameters or call
    /// services. A lockstep run is paced to real time (or --time-scale). Write the graph
    /// before --live, or use --live=ADDR:PORT.
    #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1, default_missing_value = crate::live::DEFAULT_ADDR)]
    live: Option<String>,
    /// With --live: forward at most HZ messages per second and channel (in simulated time),
    /// for a viewer that cannot keep up with every tick; the recording keeps every message.
    #[arg(long, requires = "live", value_name = "HZ")]
    live_rate: Option<f64>,
    /// Do not time the blocks (saves two clock reads per block step).
    #[arg(long)]
    no_profile: bool,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct SweepArgs {
    #[command(subcommand)]
    sub: Option<SweepCmd>,
    /// The sweep file (RON; see graphs/sweeps/).
    #[arg(required = true)]
    file: Option<PathBuf>,
    /// The run CSV (default: `<sweep file stem>.csv`); --bisect also writes `<stem>-bisect.csv`.
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Run only shard K of N (run i belongs to shard i mod N + 1), e.g. `--shard 2/8`.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Worker threads (default: all cores).
    #[arg(short = 'j', long)]
    threads: Option<usize>,
    /// Bisect the largest survivable push impulse (the file's `bisect` section).
    #[arg(long)]
    bisect: bool,
    /// Write plots (SVG and PNG) into this folder.
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
    /// Simulated seconds per run (default: the sweep file's `duration_s`).
    #[arg(long)]
    duration: Option<f64>,
    /// List the runs (index and reproducing command) without running them.
    #[arg(long)]
    list: bool,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Subcommand)]
enum SweepCmd {
    /// Merge shard CSVs into one (rows in run order; the same run twice must agree).
    Merge {
        csvs: Vec<PathBuf>,
        #[arg(short, long, required = true)]
        output: PathBuf,
    },
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a sweep: variants × scenarios in parallel, to CSV (or `gaitflow sweep merge`).
    Sweep(SweepArgs),
    Tune(crate::tune::TuneArgs),
    /// Run a graph and print a summary.
    Run(RunArgs),
    /// Load and check graphs without running them.
    Check {
        graphs: Vec<PathBuf>,
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
        /// Print the resolved graph (includes and overrides applied) as RON.
        #[arg(long)]
        print: bool,
    },
    /// Print the graph as Graphviz (rate groups as clusters).
    Dot {
        #[command(flatten)]
        g: GraphArgs,
        /// Write to a file instead of stdout.
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// List block kinds, or describe one (ports, params, doc).
    Blocks {
        kind: Option<String>,
        /// Print the reference of every kind as Markdown (what `docs/blocks.md` holds).
        #[arg(long, conflicts_with = "kind")]
        markdown: bool,
    },
    /// Re-run a graph and compare it against a golden recording.
    Test {
        #[command(flatten)]
        g: GraphArgs,
        /// The golden recording.
        #[arg(long)]
        golden: PathBuf,
        /// Relative-or-absolute tolerance on numbers (0 = exact).
        #[arg(long, default_value_t = 0.0)]
        tolerance: f64,
        /// Write the golden recording from this run instead of comparing.
        #[arg(long)]
        update: bool,
        #[arg(long)]
        duration: Option<f64>,
    },
    /// Inspect a robot model: `info`, `fk`, `dynamics` (see `gaitflow robot --help`).
    #[command(subcommand)]
    Robot(robot::RobotCmd),
    /// Print recorded channels as CSV (time, then every number of the message, flattened).
    Echo {
        /// The recording (MCAP).
        recording: PathBuf,
        /// Topics (`/block/port`); none lists the channels.
        topics: Vec<String>,
        /// Print every N-th message only.
        #[arg(long, default_value_t = 1)]
        every: usize,
        /// Start time [s].
        #[arg(long)]
        from: Option<f64>,
        /// End time [s].
        #[arg(long)]
        to: Option<f64>,
    },
    /// Plot recorded channels against time, to SVG or PNG.
    ///
    /// Each series is `TOPIC` or `TOPIC:FIELD`, as in `gaitflow echo`: FIELD is a
    /// dot-separated path into the message, struct fields by name and vector elements by index
    /// (`/robot/true_cog_m:2`, `/fsm/state:step.length_x_m`). A vector or struct plots every number
    /// in it, one line each, named by its full path. Booleans plot as 0/1. Time is on x in seconds;
    /// --t0/--t1 cut a window. For example, record three seconds of the main job, then plot
    /// the CoG's x and y from t = 1 s:
    ///
    /// gaitflow run graphs/push_in_place.ron --duration 3 --record rec.mcap
    ///
    /// gaitflow plot rec.mcap /robot/true_cog_m:0 /robot/true_cog_m:1 -o cog.svg --t0 1
    Plot(crate::plot::PlotArgs),
    /// Replay a recorded block's outputs into a graph in place of that block.
    Replay {
        /// The recording (MCAP).
        recording: PathBuf,
        /// The graph to feed.
        #[arg(long)]
        graph: PathBuf,
        /// Block(s) replaced by the recording of their outputs.
        #[arg(long, required = true)]
        replace: Vec<String>,
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
        #[arg(long)]
        duration: Option<f64>,
        #[arg(long)]
        record: Option<PathBuf>,
        #[arg(long, short)]
        quiet: bool,
    },
}

fn load(path: &Path, set: &[String]) -> Result<GraphSpec> {
    load_file(path, set).map_err(|e| anyhow!("{e}"))
}

/// The registry the CLI was started with (see [`main`]).
static REGISTRY: OnceLock<Registry> = OnceLock::new();

/// The registry of this process's CLI: the one given to [`main`], or, before (or without)
/// it, every kind this crate knows ([`crate::registry`]). Subcommands that build graphs on
/// worker threads (`sweep`) use it, so a downstream binary's own blocks work there too.
pub fn registry() -> &'static Registry {
    REGISTRY.get_or_init(crate::registry)
}

fn make(spec: GraphSpec) -> Result<Program> {
    build(spec, registry()).map_err(|e| anyhow!("{e}"))
}

/// Starts the live view if `--live` asks for it, after checking the flags that go with it.
fn start_live(p: &Program, a: &RunArgs) -> Result<Option<crate::live::LiveServer>> {
    if let Some(s) = a.time_scale {
        if !(a.realtime || a.live.is_some()) {
            bail!("--time-scale paces a --realtime or a --live run; give one of them");
        }
        if !(s.is_finite() && s > 0.0) {
            bail!("--time-scale must be a positive number of wall seconds per simulated second, found {s}");
        }
    }
    let Some(addr) = &a.live else { return Ok(None) };
    let addr: std::net::SocketAddr = addr.parse().map_err(|_| {
        anyhow!(
            "--live {addr}: expected ADDR:PORT, e.g. {} (write the graph before --live, or --live=ADDR:PORT)",
            crate::live::DEFAULT_ADDR
        )
    })?;
    let opts = crate::live::LiveOptions { addr, max_rate_hz: a.live_rate, ..Default::default() };
    let server = crate::live::LiveServer::start(&p.channels, &opts)?;
    if p.channels.is_empty() {
        eprintln!("live view: the graph records no wire, so there is nothing to show (add `record: [...]` to the graph)");
    }
    eprintln!(
        "live view: {} ({} channels; in Foxglove: Open connection → Foxglove WebSocket){}",
        server.url(),
        p.channels.len(),
        if addr.ip().is_loopback() { "" } else { "; reachable from other machines (read-only)" }
    );
    Ok(Some(server))
}

fn run_program(p: &mut Program, a: &RunArgs) -> Result<(RunReport, Option<crate::live::LiveStats>)> {
    let live = start_live(p, a)?;
    let ticks = match a.duration {
        Some(d) if !(d.is_finite() && d >= 0.0) => bail!("--duration must be a non-negative number of seconds, found {d}"),
        Some(d) => p.ticks_for(d),
        None => p.default_ticks(10.0),
    };
    let bar = (!a.quiet && !a.realtime && std::io::stderr().is_terminal() && ticks >= 20_000).then(|| {
        let b = indicatif::ProgressBar::new(ticks);
        b.set_style(
            indicatif::ProgressStyle::with_template("{spinner} simulating [{bar:40}] {percent}% ({eta} left)")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        b
    });
    let bar2 = bar.clone();
    let opts = RunOptions {
        profile: !a.no_profile,
        progress: bar2.map(|b| Arc::new(move |t: u64| b.set_position(t)) as Arc<dyn Fn(u64) + Send + Sync>),
        progress_every: (ticks / 200).max(1),
        pace: live.as_ref().map(|_| a.time_scale.unwrap_or(1.0)),
    };
    let graph = p.spec.to_ron();
    let mut rec = match &a.record {
        Some(path) => {
            let f = std::fs::File::create(path).with_context(|| format!("cannot create recording {}", path.display()))?;
            let w: Box<dyn std::io::Write + Send> = Box::new(std::io::BufWriter::new(f));
            Some(McapRecorder::new(w, &p.channels, p.base_rate_hz, &graph)?)
        }
        // The live view takes its messages from the recorder; without --record they go
        // nowhere else.
        None if live.is_some() => {
            Some(McapRecorder::new(Box::new(std::io::sink()) as Box<dyn std::io::Write + Send>, &p.channels, p.base_rate_hz, &graph)?)
        }
        None => None,
    };
    if let (Some(r), Some(l)) = (rec.as_mut(), live.as_ref()) {
        r.set_tap(Box::new(l.tap()));
    }
    let report = if a.realtime {
        let rt = RealTimeOptions {
            time_scale: if a.free_run { None } else { Some(a.time_scale.unwrap_or(1.0)) },
            fifo_priority: a.fifo,
            cpus: a.cpus.clone(),
            mlockall: a.mlockall,
            ..Default::default()
        };
        let (r, rec) = p.run_realtime(ticks, rec, &opts, &rt)?;
        if let Some(mut rec) = rec {
            // Paced runs only: a free run has no release times, and its recording stays
            // byte-identical to a lockstep run's.
            if !a.free_run {
                rec.add_metadata("gaitflow.realtime", &r.timing_metadata())?;
            }
            rec.finish()?;
        }
        r
    } else {
        let mut rec = rec;
        let r = p.run_lockstep(ticks, rec.as_mut(), &opts)?;
        if let Some(rec) = rec {
            rec.finish()?;
        }
        r
    };
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok((report, live.map(|l| l.finish())))
}

fn print_summary(p: &Program, report: &RunReport, record: Option<&Path>, live: Option<crate::live::LiveStats>) {
    use std::io::Write;
    // A closed pipe (`gaitflow run ... | head`) is not an error worth a panic.
    let mut out = std::io::stdout().lock();
    let _ = write!(out, "{report}");
    if let Some(l) = live {
        let _ = writeln!(
            out,
            "live view: {} messages for subscribed channels, {} forwarded, {} dropped (queue to the server full)",
            l.offered, l.forwarded, l.dropped
        );
    }
    if let Some(path) = record {
        let size = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        let _ = writeln!(out, "recorded {} channels to {} ({:.1} kB)", p.channels.len(), path.display(), size as f64 / 1e3);
    }
}

/// Appends the leaves of `v` (numbers, booleans as 0/1, strings) and their paths (`a.b.0`).
fn flatten(v: &serde_json::Value, path: &str, out: &mut Vec<String>, names: &mut Vec<String>) {
    let sub = |k: &str| if path.is_empty() { k.to_string() } else { format!("{path}.{k}") };
    match v {
        serde_json::Value::Array(a) => a.iter().enumerate().for_each(|(i, x)| flatten(x, &sub(&i.to_string()), out, names)),
        serde_json::Value::Object(o) => o.iter().for_each(|(k, x)| flatten(x, &sub(k), out, names)),
        leaf => {
            names.push(path.to_string());
            out.push(match leaf {
                serde_json::Value::Bool(b) => (if *b { "1" } else { "0" }).to_string(),
                serde_json::Value::Number(n) => n.to_string(),
                serde_json::Value::String(s) => s.clone(),
                _ => "null".to_string(),
            });
        }
    }
}

/// The part of `v` at `path` (`a.b.0`; empty = all).
fn select<'v>(v: &'v serde_json::Value, path: &str) -> Option<&'v serde_json::Value> {
    path.split('.').filter(|s| !s.is_empty()).try_fold(v, |v, k| match v {
        serde_json::Value::Array(a) => k.parse::<usize>().ok().and_then(|i| a.get(i)),
        serde_json::Value::Object(o) => o.get(k),
        _ => None,
    })
}

fn cmd_echo(path: &Path, topics: &[String], every: usize, from: Option<f64>, to: Option<f64>) -> Result<()> {
    use std::io::Write;
    let bytes = std::fs::read(path).with_context(|| format!("cannot read recording {}", path.display()))?;
    let rec = gaitflow_framework::golden::Recording::from_mcap(&bytes).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let mut out = std::io::stdout().lock();
    if topics.is_empty() {
        for (topic, (ty, msgs)) in &rec.channels {
            let _ = writeln!(out, "{topic}  {ty}  ({} messages)", msgs.len());
        }
        return Ok(());
    }
    let mut series = Vec::new();
    for t in topics {
        let (topic, field) = t.split_once(':').unwrap_or((t, ""));
        let Some(s) = rec.series(topic) else {
            let names: Vec<&str> = rec.channels.keys().map(|s| s.as_str()).collect();
            bail!("{}: no channel `{topic}`{}", path.display(), gaitflow_framework::diag::suggest(topic, names.iter().copied()));
        };
        if let Some((_, v)) = s.first()
            && select(v, field).is_none()
        {
            bail!("{}: channel `{topic}` has no field `{field}` (fields are dot-separated, e.g. `pos.cog_m.1`)", path.display());
        }
        series.push((t.as_str(), field, s));
    }
    // Rows on the time stamps of the first topic; the others contribute their latest value.
    let mut idx = vec![0usize; series.len()];
    let mut header = false;
    for (n, (t, _)) in series[0].2.iter().enumerate() {
        if n % every.max(1) != 0 || from.is_some_and(|f| *t < f - 1e-12) || to.is_some_and(|e| *t > e + 1e-12) {
            continue;
        }
        let mut row = vec![format!("{t:.6}")];
        let mut names = vec!["t_s".to_string()];
        for (k, (name, field, s)) in series.iter().enumerate() {
            while idx[k] + 1 < s.len() && s[idx[k] + 1].0 <= *t + 1e-12 {
                idx[k] += 1;
            }
            match s.get(idx[k]).filter(|(tk, _)| *tk <= *t + 1e-12).and_then(|(_, v)| select(v, field)) {
                Some(v) => flatten(v, name, &mut row, &mut names),
                None => {
                    row.push(String::new());
                    names.push(name.to_string());
                }
            }
        }
        if !header {
            header = true;
            let _ = writeln!(out, "{}", names.join(","));
        }
        if writeln!(out, "{}", row.join(",")).is_err() {
            return Ok(());
        }
    }
    Ok(())
}

/// The block reference of `registry` as Markdown: every kind with its doc, the types a
/// generic kind works on, its ports (built with default params) and its default params.
/// `docs/blocks.md` is this text for [`crate::registry`] (`gaitflow blocks --markdown`).
pub fn blocks_markdown(registry: &Registry) -> String {
    use std::fmt::Write;
    let mut o = String::new();
    let _ = writeln!(o, "# Block reference\n");
    let _ = writeln!(
        o,
        "Generated by `gaitflow blocks --markdown > docs/blocks.md` from the blocks' module docs; a test fails when it is stale.\n"
    );
    for k in registry.kinds() {
        let _ =
            writeln!(o, "- [{}](#{}) — {}", k.name, k.name.to_lowercase(), k.summary().trim_start_matches(&format!("{}:", k.name)).trim());
    }
    // Default file params are written relative to a graph in graphs/.
    let dir = if Path::new("graphs").is_dir() { Path::new("graphs") } else { Path::new(".") };
    for k in registry.kinds() {
        let _ = writeln!(o, "\n## {}\n\n{}\n", k.name, k.doc);
        if let Some(g) = &k.generic {
            let types: Vec<String> = g.instances.iter().map(|i| format!("`{}`", i.type_name)).collect();
            let _ = writeln!(o, "Generic over the signal type, inferred from the wires; instances: {}.\n", types.join(", "));
        }
        match gaitflow_framework::build::describe_ports(registry, k.name, dir) {
            Ok(ports) => {
                let _ = writeln!(o, "Ports (with default params{}):\n\n```text", if k.generic.is_some() { ", first instance" } else { "" });
                for p in ports {
                    let _ = writeln!(o, "{}", p.trim_end());
                }
                let _ = writeln!(o, "```\n");
            }
            Err(_) => {
                let _ = writeln!(o, "Ports: they depend on the params (the kind does not build with its default params).\n");
            }
        }
        let _ = writeln!(o, "Default params:\n\n```ron\n{}\n```", k.default_params);
    }
    o
}

fn cmd_blocks(kind: Option<String>) -> Result<()> {
    let reg = registry();
    match kind {
        None => {
            let w = reg.kind_names().map(str::len).max().unwrap_or(0);
            for k in reg.kinds() {
                println!("{:<w$}  {}", k.name, k.summary());
            }
        }
        Some(name) => {
            let Some(k) = reg.kind(&name) else {
                bail!("unknown block kind {name:?}{}", gaitflow_framework::diag::suggest(&name, reg.kind_names()));
            };
            println!("{}\n", k.name);
            println!("{}\n", k.doc);
            // Default file params are written relative to a graph in graphs/.
            let dir = if Path::new("graphs").is_dir() { Path::new("graphs") } else { Path::new(".") };
            match gaitflow_framework::build::describe_ports(reg, &name, dir) {
                Ok(ports) => {
                    println!("Ports (with default params):");
                    for p in ports {
                        println!("  {p}");
                    }
                }
                Err(e) => println!("Ports: cannot build with default params ({e}); they depend on the params."),
            }
            println!("\nDefault params:\n{}", k.default_params);
        }
    }
    Ok(())
}

/// Runs the `gaitflow` command line (arguments from the process) with the block kinds of
/// `registry`: start from [`crate::registry`] and add your own kinds and signal types to
/// give a binary of your crate `run`, `check`, `sweep`, `replay`, `test`, `dot`, `blocks`,
/// ... over graphs that use them. Call it once, from `main`.
pub fn main(registry: Registry) -> ExitCode {
    // A second call keeps the first registry (the CLI runs once per process).
    let _ = REGISTRY.set(registry);
    // Like other Unix tools, end quietly when stdout is closed (`gaitflow ... | head`).
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    match real_main() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("{e:#}");
            ExitCode::from(2)
        }
    }
}

fn real_main() -> Result<ExitCode> {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Run(a) => {
            let mut p = make(load(&a.g.graph, &a.g.set)?)?;
            let (report, live) = run_program(&mut p, &a)?;
            print_summary(&p, &report, a.record.as_deref(), live);
        }
        Cmd::Check { graphs, set, print } => {
            if graphs.is_empty() {
                bail!("give at least one graph file");
            }
            let mut failed = 0;
            for g in &graphs {
                match load(g, &set).and_then(|s| make(s.clone()).map(|p| (s, p))) {
                    Ok((s, p)) => {
                        let blocks: usize = p.schedule.iter().map(Vec::len).sum();
                        println!(
                            "{}: ok ({} blocks in {} rate groups, {} wires, base rate {} Hz)",
                            g.display(),
                            blocks,
                            p.groups.len(),
                            s.wires.len(),
                            p.base_rate_hz
                        );
                        if print {
                            println!("{}", s.to_ron());
                        }
                    }
                    Err(e) => {
                        failed += 1;
                        eprintln!("{e:#}");
                    }
                }
            }
            if failed > 0 {
                eprintln!("{failed} of {} graphs failed", graphs.len());
                return Ok(ExitCode::from(1));
            }
        }
        Cmd::Dot { g, output } => {
            let p = make(load(&g.graph, &g.set)?)?;
            let dot = gaitflow_framework::dot::to_dot(&p);
            match output {
                Some(o) => std::fs::write(&o, dot).with_context(|| format!("cannot write {}", o.display()))?,
                None => print!("{dot}"),
            }
        }
        Cmd::Blocks { markdown: true, .. } => print!("{}", blocks_markdown(registry())),
        Cmd::Blocks { kind, .. } => cmd_blocks(kind)?,
        Cmd::Sweep(a) => match a.sub {
            Some(SweepCmd::Merge { csvs, output }) => {
                let n = crate::sweep::merge_files(&csvs, &output)?;
                println!("merged {} files: {n} runs to {}", csvs.len(), output.display());
            }
            None => {
                let opts = crate::sweep::CliOptions {
                    file: a.file.ok_or_else(|| anyhow!("give a sweep file"))?,
                    out: a.out,
                    shard: a.shard.as_deref().map(crate::sweep::Shard::parse).transpose()?,
                    threads: a.threads.unwrap_or(0),
                    bisect: a.bisect,
                    plots: a.plots,
                    duration_s: a.duration,
                    list: a.list,
                    progress: !a.quiet,
                };
                print!("{}", crate::sweep::cli(&opts)?);
            }
        },
        Cmd::Tune(a) => print!("{}", crate::tune::cli(&a.options(std::io::stderr().is_terminal()))?),
        Cmd::Robot(r) => robot::run(r)?,
        Cmd::Test { g, golden, tolerance, update, duration } => {
            if !(tolerance.is_finite() && tolerance >= 0.0) {
                bail!("--tolerance must be a non-negative number, found {tolerance}");
            }
            let mut p = make(load(&g.graph, &g.set)?)?;
            let ticks = match duration {
                Some(d) => p.ticks_for(d),
                None => p.default_ticks(10.0),
            };
            let (_, bytes) = p.run_to_mcap(ticks, None, &RunOptions::default())?;
            if update {
                std::fs::write(&golden, &bytes).with_context(|| format!("cannot write {}", golden.display()))?;
                println!("wrote golden recording {} ({} channels, {} ticks)", golden.display(), p.channels.len(), ticks);
                return Ok(ExitCode::SUCCESS);
            }
            let gold_bytes = std::fs::read(&golden).with_context(|| format!("cannot read golden recording {}", golden.display()))?;
            let gold = Recording::from_mcap(&gold_bytes).map_err(|e| anyhow!("{}: {e}", golden.display()))?;
            let new = Recording::from_mcap(&bytes).map_err(|e| anyhow!("{e}"))?;
            match compare(&gold, &new, tolerance) {
                None => {
                    let n: usize = gold.channels.values().map(|c| c.1.len()).sum();
                    println!(
                        "PASS {}: {} channels, {} messages match {} (tolerance {tolerance})",
                        g.graph.display(),
                        gold.channels.len(),
                        n,
                        golden.display()
                    );
                }
                Some(m) => {
                    println!("FAIL {}: first difference: {m}", g.graph.display());
                    return Ok(ExitCode::from(1));
                }
            }
        }
        Cmd::Echo { recording, topics, every, from, to } => cmd_echo(&recording, &topics, every, from, to)?,
        Cmd::Plot(a) => crate::plot::run(&a)?,
        Cmd::Replay { recording, graph, replace, set, duration, record, quiet } => {
            let mut spec = load(&graph, &set)?;
            let rec_path = std::fs::canonicalize(&recording).with_context(|| format!("cannot read recording {}", recording.display()))?;
            for name in &replace {
                let names: Vec<String> = spec.blocks.iter().map(|b| b.name.clone()).collect();
                let Some(b) = spec.blocks.iter_mut().find(|b| &b.name == name) else {
                    bail!(
                        "--replace {name}: the graph has no such block{}",
                        gaitflow_framework::diag::suggest(name, names.iter().map(String::as_str))
                    );
                };
                b.kind = "McapReplay".into();
                b.params.text = format!("(file: {:?}, block: {:?})", rec_path.display().to_string(), name);
                b.params.edited = true;
                spec.wires.retain(|w| &w.to.block != name);
            }
            let mut p = make(spec)?;
            let a = RunArgs {
                g: GraphArgs { graph, set },
                duration,
                record: record.clone(),
                realtime: false,
                time_scale: None,
                free_run: false,
                fifo: None,
                cpus: vec![],
                mlockall: false,
                live: None,
                live_rate: None,
                no_profile: false,
                quiet,
            };
            let (report, live) = run_program(&mut p, &a)?;
            print_summary(&p, &report, record.as_deref(), live);
        }
    }
    Ok(ExitCode::SUCCESS)
}
