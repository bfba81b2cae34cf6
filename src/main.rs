//! The `gaitflow` command line: run, check, dot, blocks, test, replay.

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Parser, Subcommand};
use gaitflow_framework::golden::{Recording, compare};
use gaitflow_framework::{GraphSpec, McapRecorder, Program, RealTimeOptions, RunOptions, RunReport, build, load_file};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

mod robot;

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
    /// With --realtime: wall seconds per simulated second (default 1.0).
    #[arg(long, requires = "realtime")]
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
    /// Do not time the blocks (saves two clock reads per block step).
    #[arg(long)]
    no_profile: bool,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Subcommand)]
enum Cmd {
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
    Blocks { kind: Option<String> },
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

fn make(spec: GraphSpec) -> Result<Program> {
    build(spec, &gaitflow::registry()).map_err(|e| anyhow!("{e}"))
}

fn run_program(p: &mut Program, a: &RunArgs) -> Result<RunReport> {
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
    };
    let graph = p.spec.to_ron();
    let rec = match &a.record {
        Some(path) => {
            let f = std::fs::File::create(path).with_context(|| format!("cannot create recording {}", path.display()))?;
            Some(McapRecorder::new(std::io::BufWriter::new(f), &p.channels, p.base_rate_hz, &graph)?)
        }
        None => None,
    };
    let report = if a.realtime {
        let rt = RealTimeOptions {
            time_scale: if a.free_run { None } else { Some(a.time_scale.unwrap_or(1.0)) },
            fifo_priority: a.fifo,
            cpus: a.cpus.clone(),
            ..Default::default()
        };
        let (r, rec) = p.run_realtime(ticks, rec, &opts, &rt)?;
        if let Some(rec) = rec {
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
    Ok(report)
}

fn print_summary(p: &Program, report: &RunReport, record: Option<&Path>) {
    use std::io::Write;
    // A closed pipe (`gaitflow run ... | head`) is not an error worth a panic.
    let mut out = std::io::stdout().lock();
    let _ = write!(out, "{report}");
    if let Some(path) = record {
        let size = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        let _ = writeln!(out, "recorded {} channels to {} ({:.1} kB)", p.channels.len(), path.display(), size as f64 / 1e3);
    }
}

fn cmd_blocks(kind: Option<String>) -> Result<()> {
    let reg = gaitflow::registry();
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
            match gaitflow_framework::build::describe_ports(&reg, &name, dir) {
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

fn main() -> ExitCode {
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
            let report = run_program(&mut p, &a)?;
            print_summary(&p, &report, a.record.as_deref());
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
        Cmd::Blocks { kind } => cmd_blocks(kind)?,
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
                no_profile: false,
                quiet,
            };
            let report = run_program(&mut p, &a)?;
            print_summary(&p, &report, record.as_deref());
        }
    }
    Ok(ExitCode::SUCCESS)
}
