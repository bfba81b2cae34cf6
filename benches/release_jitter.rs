//! Release jitter of the real-time runner against cyclictest, on the same machine, at the
//! same SCHED_FIFO priority and interval, in one run.
//!
//! cyclictest (Debian package rt-tests: `apt-get update && apt-get install -y rt-tests`)
//! sleeps with `clock_nanosleep(TIMER_ABSTIME)` to every interval and histograms how late it
//! wakes; the runner does the same for each release of each rate group (actual − planned
//! start, an HDR histogram). This bench runs, one after the other so they do not compete
//! for the CPUs:
//!
//! 1. `cyclictest -m -q -p PRIO -i INTERVAL -l LOOPS -t 1 -h 20000` (the baseline),
//! 2. `graphs/demo_pid.ron` (a 1 kHz loop and a 50 Hz group) at `--time-scale 1`, FIFO PRIO,
//! 3. `graphs/push_in_place_full.ron` (the full walking stack) likewise,
//! 4. cyclictest again (to see how much the machine drifted during the run),
//!
//! and prints p50 / p99 / p99.9 / max of each, the ratio of the 1 kHz group's p99 to the
//! mean of the two cyclictest p99s, and the full stack's deadline misses. Nothing is
//! asserted: the numbers depend on the machine (a PREEMPT_RT kernel with isolated CPUs is
//! what the target of p99 ≤ 1.5× cyclictest is about; see docs/realtime.md).
//!
//!   cargo bench --bench release_jitter                       # 5 s each, priority 80
//!   JITTER_SECONDS=30 JITTER_PRIO=90 JITTER_CPU=1 cargo bench --bench release_jitter
//!
//! SCHED_FIFO needs root or CAP_SYS_NICE; without it the gaitflow runs fail with a clear
//! message and the bench says so. Built as a test (`cargo test --all-targets`), it runs a
//! 0.2 s unprivileged smoke run of the runner only.

use gaitflow_framework::rt::WakeLatency;
use gaitflow_framework::{RealTimeOptions, RunOptions, RunReport, build, load_file};
use std::path::Path;
use std::process::Command;

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// Runs a graph paced at real time; `None` if the run failed (printed).
fn run_graph(name: &str, seconds: f64, prio: Option<i32>, cpus: &[usize]) -> Option<RunReport> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs").join(name);
    let spec = load_file(&path, &[]).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.ticks_for(seconds);
    let rt = RealTimeOptions { time_scale: Some(1.0), fifo_priority: prio, cpus: cpus.to_vec(), ..Default::default() };
    match p.run_realtime::<std::io::Sink>(ticks, None, &RunOptions::default(), &rt) {
        Ok((r, _)) => Some(r),
        Err(e) => {
            println!("{name}: {e}");
            None
        }
    }
}

/// cyclictest's latency histogram (µs buckets) as quantiles; `None` if it is not installed
/// or failed (printed).
fn cyclictest(prio: i32, interval_us: u64, loops: u64, cpu: Option<usize>) -> Option<WakeLatency> {
    let mut c = Command::new("cyclictest");
    c.args(["-m", "-q", "-p", &prio.to_string(), "-i", &interval_us.to_string(), "-l", &loops.to_string(), "-t", "1", "-h", "20000"]);
    if let Some(cpu) = cpu {
        c.args(["-a", &cpu.to_string()]);
    }
    let out = match c.output() {
        Ok(o) if o.status.success() => o,
        Ok(o) => {
            println!("cyclictest failed ({}): {}", o.status, String::from_utf8_lossy(&o.stderr).trim());
            return None;
        }
        Err(e) => {
            println!("cyclictest not found ({e}): apt-get update && apt-get install -y rt-tests");
            return None;
        }
    };
    let text = String::from_utf8_lossy(&out.stdout);
    let mut buckets: Vec<(u64, u64)> = Vec::new();
    let mut max = None;
    let mut overflows = 0;
    for line in text.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        if let [us, n] = f[..]
            && let (Ok(us), Ok(n)) = (us.parse::<u64>(), n.parse::<u64>())
        {
            buckets.push((us, n));
        } else if line.starts_with("# Max Latencies:") {
            max = f.get(3).and_then(|v| v.parse::<f64>().ok());
        } else if line.starts_with("# Histogram Overflows:") {
            overflows = f.get(3).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
        }
    }
    let total: u64 = buckets.iter().map(|b| b.1).sum::<u64>() + overflows;
    if total == 0 {
        println!("cyclictest printed no histogram:\n{text}");
        return None;
    }
    let q = |p: f64| -> f64 {
        let want = (p * total as f64).ceil() as u64;
        let mut acc = 0;
        for &(us, n) in &buckets {
            acc += n;
            if acc >= want {
                return us as f64;
            }
        }
        max.unwrap_or(f64::NAN)
    };
    Some(WakeLatency { samples: total, p50_us: q(0.5), p99_us: q(0.99), p999_us: q(0.999), max_us: max.unwrap_or(f64::NAN) })
}

fn row(what: &str, w: &WakeLatency) {
    println!("{what:<34} {:>8} {:>8.1} {:>8.1} {:>9.1} {:>8.1}", w.samples, w.p50_us, w.p99_us, w.p999_us, w.max_us);
}

fn main() {
    let bench = std::env::args().any(|a| a == "--bench");
    if !bench {
        // cargo test: a short unprivileged run of the runner, to keep this target working.
        let r = run_graph("demo_pid.ron", 0.2, None, &[]).expect("demo_pid runs");
        assert!(r.groups.iter().all(|g| g.wake.as_ref().is_some_and(|w| w.samples == g.releases)), "{r}");
        return;
    }
    let seconds: f64 = env_or("JITTER_SECONDS", 5.0);
    let prio: i32 = env_or("JITTER_PRIO", 80);
    let cpu: Option<usize> = std::env::var("JITTER_CPU").ok().and_then(|v| v.parse().ok());
    let cpus: Vec<usize> = cpu.into_iter().collect();
    let interval_us = 1000;
    let loops = (seconds * 1e6 / interval_us as f64) as u64;
    println!("release jitter: {seconds} s each, SCHED_FIFO {prio}, interval {interval_us} us, CPU {cpu:?}");
    let c1 = cyclictest(prio, interval_us, loops, cpu);
    let pid = run_graph("demo_pid.ron", seconds, Some(prio), &cpus);
    let full = run_graph("push_in_place_full.ron", seconds, Some(prio), &cpus);
    let c2 = cyclictest(prio, interval_us, loops, cpu);

    println!("\n{:<34} {:>8} {:>8} {:>8} {:>9} {:>8}", "wake-up latency", "samples", "p50 us", "p99 us", "p99.9 us", "max us");
    for (what, c) in [("cyclictest (before)", &c1), ("cyclictest (after)", &c2)] {
        if let Some(c) = c {
            row(what, c);
        }
    }
    for (what, r) in [("demo_pid.ron", &pid), ("push_in_place_full.ron", &full)] {
        if let Some(r) = r {
            for g in &r.groups {
                if let Some(w) = &g.wake {
                    row(&format!("{what} {} ({} Hz)", g.name, g.hz), w);
                }
            }
        }
    }
    let base: Vec<f64> = [&c1, &c2].iter().filter_map(|c| c.as_ref().map(|c| c.p99_us)).collect();
    if base.is_empty() {
        println!("\nno cyclictest baseline: no ratio");
    } else {
        let base = base.iter().sum::<f64>() / base.len() as f64;
        for (what, r) in [("demo_pid.ron", &pid), ("push_in_place_full.ron", &full)] {
            if let Some(r) = r
                && let Some(w) = r.groups.iter().filter(|g| g.hz == 1000).find_map(|g| g.wake.as_ref())
            {
                println!("{what}: 1 kHz p99 / cyclictest p99 = {:.1} / {:.1} us = {:.2} (target <= 1.5)", w.p99_us, base, w.p99_us / base);
            }
        }
    }
    if let Some(r) = &full {
        println!("push_in_place_full.ron at --time-scale 1: {} deadline misses over {} ticks", r.deadline_misses(), r.ticks);
        for g in &r.groups {
            println!(
                "  {:<10} {:>6} Hz  {:>6} releases  {:>4} misses  max late {:.1} us",
                g.name, g.hz, g.releases, g.deadline_misses, g.max_late_us
            );
        }
    }
}
