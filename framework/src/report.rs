//! The summary printed at the end of every run.

use std::fmt;

#[derive(Clone, Debug, Default)]
pub struct BlockReport {
    pub name: String,
    pub group: String,
    pub steps: u64,
    pub mean_ns: f64,
    pub p99_ns: u64,
    pub max_ns: u64,
}

#[derive(Clone, Debug, Default)]
pub struct GroupReport {
    pub name: String,
    pub hz: u32,
    pub releases: u64,
    /// Releases that finished after their period ended (real-time runner only).
    pub deadline_misses: u64,
    /// Worst lateness of a release past its deadline, in microseconds.
    pub max_late_us: f64,
    /// Wake-up latency of the releases (actual − planned start), paced real-time runs only.
    pub wake: Option<crate::rt::WakeLatency>,
    /// The group whose block the release clock followed ([`crate::Cx::follow_clock`]):
    /// corrections applied and the release clock's offset at the end, µs (paced runs only).
    pub clock: Option<(u64, f64)>,
}

#[derive(Clone, Debug, Default)]
pub struct RunReport {
    pub runner: &'static str,
    pub ticks: u64,
    pub sim_time_s: f64,
    pub wall_s: f64,
    pub blocks: Vec<BlockReport>,
    pub groups: Vec<GroupReport>,
    /// `(block, text)` of every block with a [`crate::Block::summary`], in schedule order.
    pub summaries: Vec<(String, String)>,
}

impl RunReport {
    /// Simulated seconds per wall-clock second.
    pub fn real_time_factor(&self) -> f64 {
        if self.wall_s > 0.0 { self.sim_time_s / self.wall_s } else { f64::INFINITY }
    }
    pub fn deadline_misses(&self) -> u64 {
        self.groups.iter().map(|g| g.deadline_misses).sum()
    }

    /// The run's timing as recording metadata (`gaitflow.realtime`): per rate group its
    /// releases, deadline misses, max lateness and wake-up latency quantiles (µs), as a JSON
    /// object under the group's name. Written by whoever records a paced real-time run
    /// ([`crate::McapRecorder::add_metadata`]); not part of [`crate::Program::run_to_mcap`],
    /// whose bytes stay identical to a lockstep run's.
    pub fn timing_metadata(&self) -> std::collections::BTreeMap<String, String> {
        let mut m = std::collections::BTreeMap::new();
        m.insert("runner".to_string(), self.runner.to_string());
        m.insert("wall_s".to_string(), format!("{:.6}", self.wall_s));
        for g in &self.groups {
            let mut o = serde_json::json!({
                "hz": g.hz, "releases": g.releases, "deadline_misses": g.deadline_misses, "max_late_us": g.max_late_us,
            });
            if let Some(w) = &g.wake {
                o["wake_samples"] = w.samples.into();
                o["wake_p50_us"] = w.p50_us.into();
                o["wake_p99_us"] = w.p99_us.into();
                o["wake_p999_us"] = w.p999_us.into();
                o["wake_max_us"] = w.max_us.into();
            }
            if let Some((n, off)) = g.clock {
                o["clock_corrections"] = n.into();
                o["clock_offset_us"] = off.into();
            }
            m.insert(format!("group.{}", g.name), o.to_string());
        }
        m
    }
}

impl fmt::Display for RunReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} run: {} ticks, simulated {:.3} s in {:.3} s wall (real-time factor {:.1}x), deadline misses: {}",
            self.runner,
            self.ticks,
            self.sim_time_s,
            self.wall_s,
            self.real_time_factor(),
            self.deadline_misses()
        )?;
        writeln!(f, "{:<10} {:>6} {:>10} {:>10} {:>12}", "group", "Hz", "releases", "misses", "max late us")?;
        for g in &self.groups {
            writeln!(f, "{:<10} {:>6} {:>10} {:>10} {:>12.1}", g.name, g.hz, g.releases, g.deadline_misses, g.max_late_us)?;
        }
        if self.groups.iter().any(|g| g.wake.is_some()) {
            writeln!(
                f,
                "{:<10} {:>6} {:>10} {:>10} {:>10} {:>10} {:>10}",
                "wake-up", "Hz", "releases", "p50 us", "p99 us", "p99.9 us", "max us"
            )?;
            for g in &self.groups {
                if let Some(w) = &g.wake {
                    writeln!(
                        f,
                        "{:<10} {:>6} {:>10} {:>10.1} {:>10.1} {:>10.1} {:>10.1}",
                        g.name, g.hz, w.samples, w.p50_us, w.p99_us, w.p999_us, w.max_us
                    )?;
                }
            }
        }
        for g in &self.groups {
            if let Some((n, off)) = g.clock {
                writeln!(f, "release clock followed group {}'s external clock: {n} corrections, offset {off:.1} us at the end", g.name)?;
            }
        }
        if !self.blocks.is_empty() {
            writeln!(f, "{:<20} {:<10} {:>10} {:>10} {:>10} {:>10}", "block", "group", "steps", "mean ns", "p99 ns", "max ns")?;
            for b in &self.blocks {
                writeln!(f, "{:<20} {:<10} {:>10} {:>10.0} {:>10} {:>10}", b.name, b.group, b.steps, b.mean_ns, b.p99_ns, b.max_ns)?;
            }
        }
        for (name, text) in &self.summaries {
            writeln!(f, "{name}:")?;
            for line in text.lines() {
                writeln!(f, "  {line}")?;
            }
        }
        Ok(())
    }
}
