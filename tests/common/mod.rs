//! Shared by the closed-loop adaptation tests (tests/adaptation*.rs): load a graph from
//! graphs/ with `--set` overrides, run it in lockstep, and read the monitor's verdict from the
//! recording. Each test binary uses a part of it.
#![allow(dead_code)]

use gaitflow_framework::golden::Recording;
use gaitflow_framework::{RunOptions, build, load_file};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a run ended with (the `WalkingMonitor`'s last values and the blocks' summaries).
pub struct Verdict {
    /// Time of the fall, s, or a negative value if the robot stayed upright.
    pub fell_at_s: f64,
    pub max_inclination_rad: [f64; 2],
    /// CoG travel `[x, y]`, m.
    pub distance_m: [f64; 2],
    /// Last value of `/adapt/modifications` if `adapt.modifications` was recorded, else 0.
    pub modifications: u64,
    pub summary: String,
    /// The MCAP recording (for determinism checks).
    pub bytes: Vec<u8>,
    /// Simulated over wall-clock seconds of this run (this build; printed, never asserted).
    pub real_time_factor: f64,
    /// The recording read back (for assertions on recorded signals).
    pub rec: Recording,
}

impl Verdict {
    /// `(t, value)` of a recorded topic; panics if it was not recorded.
    pub fn series(&self, topic: &str) -> Vec<(f64, &serde_json::Value)> {
        self.rec.series(topic).unwrap_or_else(|| panic!("{topic} was not recorded"))
    }

    /// Modified steps counted by the adaptation's running counter `/adapt/modifications`
    /// (recorded) in `t0 <= t < t1`: its value at the last sample before `t1` minus its value
    /// at the last sample before `t0`.
    pub fn modifications_between(&self, t0: f64, t1: f64) -> u64 {
        let s = self.series("/adapt/modifications");
        let at = |t: f64| s.iter().take_while(|(ts, _)| *ts < t).last().and_then(|(_, v)| v.as_u64()).unwrap_or(0);
        at(t1) - at(t0)
    }

    /// Largest `|ΔL_x|`, `|ΔL_y|` of the valid footstep modifications `/adapt/modification`
    /// (recorded) published in `t0 <= t < t1`, m.
    pub fn max_step_change_between(&self, t0: f64, t1: f64) -> [f64; 2] {
        let mut m = [0.0f64; 2];
        for (t, v) in self.series("/adapt/modification") {
            if t >= t0 && t < t1 && v["valid"].as_bool() == Some(true) {
                for (i, mi) in m.iter_mut().enumerate() {
                    *mi = mi.max(v["dl_m"][i].as_f64().unwrap_or(f64::INFINITY).abs());
                }
            }
        }
        m
    }

    /// Ticks on which the recorded bool `topic` is true.
    pub fn true_ticks(&self, topic: &str) -> usize {
        self.series(topic).iter().filter(|(_, v)| v.as_bool() == Some(true)).count()
    }
}

/// `graphs/<name>` of the umbrella package.
pub fn graph(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs").join(name)
}

/// A push from behind at t = 5.8 s at 1.2 m height, half-sine of 0.2244 s (as in
/// push_in_place.ron), with the given impulse (20 N s ≈ 140 N peak), as a `--set` override.
pub fn push(impulse_ns: f64) -> String {
    let peak = impulse_ns * std::f64::consts::PI / (2.0 * 0.2244);
    format!(
        "blocks.robot.params.pushes=[(start_s: 5.8, duration_s: 0.2244, peak_force_n: {peak}, direction_rad: 0.0, height_m: 1.2, profile: HalfSine)]"
    )
}

/// Runs `graphs/<name>` for `seconds` with the overrides `sets`, recording `monitor.*` and the
/// extra `record` patterns.
pub fn run_recording(name: &str, sets: &[String], seconds: f64, record: &[&str]) -> Verdict {
    let mut sets: Vec<String> = sets.to_vec();
    let patterns: Vec<String> = std::iter::once("monitor.*").chain(record.iter().copied()).map(|p| format!("\"{p}\"")).collect();
    sets.push(format!("record=Only([{}])", patterns.join(", ")));
    sets.push(format!("duration_s={seconds}"));
    let spec = load_file(&graph(name), &sets).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.default_ticks(seconds);
    let t = Instant::now();
    let (report, bytes) = p.run_to_mcap(ticks, None, &RunOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
    let wall = t.elapsed().as_secs_f64();
    let rec = Recording::from_mcap(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
    let last = |topic: &str| rec.series(topic).and_then(|s| s.last().map(|(_, v)| (*v).clone()));
    let must = |topic: &str| last(topic).unwrap_or_else(|| panic!("{name}: no {topic} in the recording"));
    let pair = |v: serde_json::Value| [v[0].as_f64().unwrap_or(f64::NAN), v[1].as_f64().unwrap_or(f64::NAN)];
    let (fell_at_s, max_inclination_rad, distance_m) = (
        must("/monitor/fell_at_s").as_f64().unwrap_or(f64::NAN),
        pair(must("/monitor/max_inclination_rad")),
        pair(must("/monitor/distance_m")),
    );
    let modifications = last("/adapt/modifications").and_then(|v| v.as_u64()).unwrap_or(0);
    Verdict {
        fell_at_s,
        max_inclination_rad,
        distance_m,
        modifications,
        summary: report.summaries.iter().map(|(b, s)| format!("{b}:\n{s}")).collect::<Vec<_>>().join("\n"),
        bytes,
        real_time_factor: seconds / wall,
        rec,
    }
}

/// [`run_recording`] with the monitor only.
pub fn run(name: &str, sets: &[String], seconds: f64) -> Verdict {
    run_recording(name, sets, seconds, &[])
}
