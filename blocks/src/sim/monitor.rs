//! WalkingMonitor: the verdict of a closed-loop walking run, from the simulator's ground
//! truth — did the robot fall, how far did the upper body tilt (the inclinations φx, φy of
//! (3.9)–(3.10), the quantity the thesis's push experiments report, e.g. Figure 6.9), how
//! far did it walk, how many steps, how many footstep modifications the adaptation made.
//!
//! It is printed under the run summary (`gaitflow run`) and available on output ports for
//! graph tests.
//!
//! Ports: inputs `fallen` (bool), `inclination_rad` (Vector2, true `[φx, φy]`), `cog_m`
//! (Vector3, true CoG), optional `state` (`gaitflow::WalkingState`, for the step count) and
//! `footstep_modifications` (u64, a running count from a trajectory adaptation; default 0).
//! Outputs `max_inclination_rad` (Vector2, running maximum of `|φx|`, `|φy|`), `fell_at_s`
//! (f64, −1 while upright), `distance_m` (Vector2, CoG travel since `ignore_before_s`).
//! Params: `ignore_before_s` (0.5: the set-down after the hoist release is not counted).

use crate::signals::WalkingState;
use gaitflow_framework::prelude::*;
use nalgebra::{Vector2, Vector3};

/// Parameters of [`WalkingMonitor`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WalkingMonitorParams {
    /// Samples before this time are not counted \[s\].
    pub ignore_before_s: f64,
}

impl Default for WalkingMonitorParams {
    fn default() -> Self {
        Self { ignore_before_s: 0.5 }
    }
}

/// Running statistics of a walking run (plain Rust; the block below feeds it).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WalkingStats {
    /// Time of the first `fallen` sample \[s\].
    pub fell_at_s: Option<f64>,
    /// Maximal `|φx|`, `|φy|` before the fall \[rad\].
    pub max_inclination_rad: Vector2<f64>,
    /// CoG at the first counted sample.
    pub cog_start_m: Option<Vector3<f64>>,
    /// CoG at the last counted sample.
    pub cog_end_m: Vector3<f64>,
    /// Touch-downs counted by the state machine.
    pub touch_downs: u64,
    /// Footstep modifications reported by the adaptation.
    pub footstep_modifications: u64,
    /// Counted samples.
    pub samples: u64,
    /// Samples with a non-finite input (ignored).
    pub invalid: u64,
}

impl WalkingStats {
    /// Adds one sample at time `t`.
    pub fn add(&mut self, t: f64, fallen: bool, incl: &Vector2<f64>, cog: &Vector3<f64>, touch_downs: u64, mods: u64) {
        if !(incl.iter().all(|x| x.is_finite()) && cog.iter().all(|x| x.is_finite())) {
            self.invalid += 1;
            return;
        }
        self.samples += 1;
        self.touch_downs = touch_downs;
        self.footstep_modifications = mods;
        if self.cog_start_m.is_none() {
            self.cog_start_m = Some(*cog);
        }
        self.cog_end_m = *cog;
        if self.fell_at_s.is_some() {
            return;
        }
        if fallen {
            self.fell_at_s = Some(t);
            return;
        }
        self.max_inclination_rad = self.max_inclination_rad.zip_map(incl, |m, x| m.max(x.abs()));
    }

    /// CoG travel `[x, y]` \[m\].
    pub fn distance_m(&self) -> Vector2<f64> {
        match self.cog_start_m {
            Some(s) => Vector2::new(self.cog_end_m.x - s.x, self.cog_end_m.y - s.y),
            None => Vector2::zeros(),
        }
    }
}

impl std::fmt::Display for WalkingStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.fell_at_s {
            Some(t) => writeln!(f, "fell: YES, at t = {t:.3} s")?,
            None => writeln!(f, "fell: no")?,
        }
        let m = self.max_inclination_rad;
        writeln!(
            f,
            "max |phi_x| = {:.4} rad ({:.2} deg), max |phi_y| = {:.4} rad ({:.2} deg){}",
            m.x,
            m.x.to_degrees(),
            m.y,
            m.y.to_degrees(),
            if self.fell_at_s.is_some() { " (before the fall)" } else { "" }
        )?;
        let d = self.distance_m();
        writeln!(f, "CoG travel: x {:.3} m, y {:.3} m; touch-downs: {}", d.x, d.y, self.touch_downs)?;
        write!(f, "footstep modifications: {}", self.footstep_modifications)?;
        if self.invalid > 0 {
            write!(f, "\nnon-finite samples ignored: {}", self.invalid)?;
        }
        Ok(())
    }
}

/// The monitor block (module doc).
pub struct WalkingMonitor {
    params: WalkingMonitorParams,
    stats: WalkingStats,
    fallen: In<bool>,
    incl: In<Vector2<f64>>,
    cog: In<Vector3<f64>>,
    state: In<WalkingState>,
    mods: In<u64>,
    o_max: Out<Vector2<f64>>,
    o_fell: Out<f64>,
    o_dist: Out<Vector2<f64>>,
}

impl WalkingMonitor {
    /// The statistics so far.
    pub fn stats(&self) -> &WalkingStats {
        &self.stats
    }
}

impl BlockKind for WalkingMonitor {
    const KIND: &'static str = "WalkingMonitor";
    const SOURCE: &'static str = include_str!("monitor.rs");
    type Params = WalkingMonitorParams;

    fn build(p: WalkingMonitorParams, b: &mut Build<'_>) -> Result<Self, String> {
        if !p.ignore_before_s.is_finite() {
            return Err(format!("ignore_before_s: expected a finite time, found {}", p.ignore_before_s));
        }
        Ok(WalkingMonitor {
            params: p,
            stats: WalkingStats::default(),
            fallen: b.input("fallen", "the robot has fallen (truth)"),
            incl: b.input("inclination_rad", "true upper-body inclination [φx, φy], rad"),
            cog: b.input("cog_m", "true CoG, m"),
            state: b.input_or("state", WalkingState::default(), "walking state (touch-down count)"),
            mods: b.input_or("footstep_modifications", 0u64, "footstep modifications so far (from an adaptation)"),
            o_max: b.output("max_inclination_rad", "running max of |φx|, |φy| before a fall, rad"),
            o_fell: b.output("fell_at_s", "time of the fall, s (−1 while upright)"),
            o_dist: b.output("distance_m", "CoG travel [x, y] since ignore_before_s, m"),
        })
    }
}

impl Block for WalkingMonitor {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let t = cx.time_s();
        if t + 1e-9 >= self.params.ignore_before_s {
            let (fallen, incl, cog) = (*cx.get(&self.fallen), *cx.get(&self.incl), *cx.get(&self.cog));
            let (td, mods) = (cx.get(&self.state).touch_downs, *cx.get(&self.mods));
            self.stats.add(t, fallen, &incl, &cog, td, mods);
        }
        cx.set(&self.o_max, self.stats.max_inclination_rad);
        cx.set(&self.o_fell, self.stats.fell_at_s.unwrap_or(-1.0));
        cx.set(&self.o_dist, self.stats.distance_m());
        Ok(())
    }

    fn reset(&mut self) {
        self.stats = WalkingStats::default();
    }

    fn summary(&self) -> Option<String> {
        Some(self.stats.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_track_max_before_the_fall_and_distance() {
        let mut s = WalkingStats::default();
        s.add(0.5, false, &Vector2::new(0.01, -0.02), &Vector3::new(0.0, 0.0, 0.9), 0, 0);
        s.add(0.6, false, &Vector2::new(-0.03, 0.01), &Vector3::new(0.1, 0.01, 0.9), 1, 0);
        s.add(0.7, true, &Vector2::new(0.5, 0.5), &Vector3::new(0.2, 0.02, 0.5), 2, 1);
        s.add(0.8, true, &Vector2::new(1.5, 0.5), &Vector3::new(0.3, 0.02, 0.2), 2, 1);
        s.add(0.9, false, &Vector2::new(f64::NAN, 0.0), &Vector3::zeros(), 2, 1);
        assert_eq!(s.fell_at_s, Some(0.7));
        assert_eq!(s.max_inclination_rad, Vector2::new(0.03, 0.02));
        assert!((s.distance_m() - Vector2::new(0.3, 0.02)).norm() < 1e-12);
        assert_eq!((s.touch_downs, s.footstep_modifications, s.invalid), (2, 1, 1));
        let text = s.to_string();
        assert!(text.contains("fell: YES, at t = 0.700 s"), "{text}");
        assert!(text.contains("max |phi_x| = 0.0300"), "{text}");
    }
}
