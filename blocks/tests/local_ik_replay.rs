//! Replays a recorded closed-loop run's IK targets into [`InverseKinematics`] (open loop: the
//! IK's input `w_mod` does not depend on its own output within a tick, so the replay sees the
//! recorded targets exactly) and compares `q_d` with the recording. A measurement tool, not
//! part of the normal suite (it needs a recording; `#[ignore]`):
//!
//! ```text
//! gaitflow run graphs/push_in_place_full.ron --duration 14 -q --no-profile --record /tmp/r/full.mcap
//! gaitflow echo /tmp/r/full.mcap /force/w_mod > /tmp/r/w_mod.csv
//! gaitflow echo /tmp/r/full.mcap /ik/q_d > /tmp/r/q_d.csv
//! gaitflow echo /tmp/r/full.mcap /ik/fault > /tmp/r/fault.csv
//! GAITFLOW_IK_REPLAY=/tmp/r cargo test --release -p gaitflow-blocks --test local_ik_replay -- --ignored --nocapture
//! ```

use gaitflow_blocks::local::JointVector;
use gaitflow_blocks::local::ik::{IkParams, InverseKinematics};
use gaitflow_blocks::model::Model;
use gaitflow_blocks::signals::{TaskSpace, TaskSpaceSample};
use nalgebra::SVector;
use std::path::{Path, PathBuf};

fn model() -> Model {
    Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf")).unwrap_or_else(|e| panic!("{e}"))
}

/// Rows of a `gaitflow echo` CSV: the header and the numeric columns by name.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines.next().expect("header").split(',').map(str::to_string).collect();
    let rows = lines.map(|l| l.split(',').map(str::to_string).collect()).collect();
    (header, rows)
}

/// The recorded `/force/w_mod` samples (position, velocity, validity).
fn targets(dir: &Path) -> Vec<TaskSpaceSample> {
    let (header, rows) = read_csv(&dir.join("w_mod.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
    let names = |part: &str| -> [usize; 22] {
        let mut idx = [0; 22];
        let mut k = 0;
        for f in ["foot_rel_cog_m.0", "foot_rel_cog_m.1", "foot_orient_rad.0", "foot_orient_rad.1"] {
            for r in 0..3 {
                idx[k] = col(&format!("/force/w_mod.{part}.{f}.{r}"));
                k += 1;
            }
        }
        for f in ["cog_m", "body_orient_rad"] {
            for r in 0..3 {
                idx[k] = col(&format!("/force/w_mod.{part}.{f}.{r}"));
                k += 1;
            }
        }
        for f in ["toe_rad", "pan_tilt_rad"] {
            for r in 0..2 {
                idx[k] = col(&format!("/force/w_mod.{part}.{f}.{r}"));
                k += 1;
            }
        }
        idx
    };
    let (pos, vel, valid, time) = (names("pos"), names("vel"), col("/force/w_mod.valid"), col("/force/w_mod.time_s"));
    let num = |s: &str| -> f64 { s.parse().unwrap_or_else(|e| panic!("{s}: {e}")) };
    rows.iter()
        .map(|r| {
            let v = |idx: &[usize; 22]| TaskSpace::from_vector(&SVector::<f64, 22>::from_fn(|i, _| num(&r[idx[i]])));
            TaskSpaceSample {
                time_s: num(&r[time]),
                pos: v(&pos),
                vel: v(&vel),
                valid: r[valid] == "1" || r[valid] == "true",
                ..Default::default()
            }
        })
        .collect()
}

fn recorded_q_d(dir: &Path) -> Option<Vec<JointVector>> {
    let p = dir.join("q_d.csv");
    if !p.exists() {
        return None;
    }
    let (_, rows) = read_csv(&p);
    Some(rows.iter().map(|r| JointVector::from_fn(|i, _| r[1 + i].parse().expect("number"))).collect())
}

/// The number of ticks with `/ik/fault` set in the recording, if `fault.csv` is there.
fn recorded_faults(dir: &Path) -> Option<usize> {
    let p = dir.join("fault.csv");
    if !p.exists() {
        return None;
    }
    let (_, rows) = read_csv(&p);
    Some(rows.iter().filter(|r| r[1] == "1" || r[1] == "true").count())
}

fn replay_dir() -> PathBuf {
    PathBuf::from(std::env::var("GAITFLOW_IK_REPLAY").expect("set GAITFLOW_IK_REPLAY to the folder with w_mod.csv (module doc)"))
}

/// Replays the recording through the IK with the block's period (1 ms) and reports the
/// iteration counts, damping, the task error and the largest difference from the recorded
/// `q_d` (0 when the IK computes bitwise what the recorded run did).
#[test]
#[ignore = "needs a recording (module doc)"]
fn replay_recorded_targets() {
    let dir = replay_dir();
    let ws = targets(&dir);
    let rec = recorded_q_d(&dir);
    let mut ik = InverseKinematics::new(model(), &IkParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let (mut iters, mut damped, mut faults, mut max_err, mut max_diff) = ([0usize; 8], 0, 0, 0.0f64, 0.0f64);
    let mut q = JointVector::zeros();
    let t0 = std::time::Instant::now();
    for (k, w) in ws.iter().enumerate() {
        if w.valid {
            let s = *ik.solve(w, 1e-3);
            iters[(s.iterations as usize).min(7)] += 1;
            damped += usize::from(s.damped);
            faults += usize::from(s.fault);
            if k > 0 {
                max_err = max_err.max(s.task_error);
            }
        }
        ik.joints(&mut q);
        if let Some(r) = &rec {
            max_diff = max_diff.max((q - r[k]).amax());
        }
    }
    let el = t0.elapsed();
    eprintln!(
        "{} ticks in {:.1} ms ({:.2} us/tick, unoptimised measurement incl. the first solve); iterations {iters:?}, damped {damped}, faults {faults}, max task error {max_err:e} (after the first tick), max |q_d - recorded| {}",
        ws.len(),
        el.as_secs_f64() * 1e3,
        el.as_secs_f64() * 1e6 / ws.len() as f64,
        if rec.is_some() { format!("{max_diff:e}") } else { "(no q_d.csv)".into() }
    );
    // The replay must reproduce the recorded run: the same faults (a singular target is not
    // a replay error) and the same joint targets up to round-off.
    if let Some(n) = recorded_faults(&dir) {
        assert_eq!(faults, n, "faults in the replay vs /ik/fault of the recording");
    }
    if rec.is_some() {
        assert!(max_diff <= 1e-9, "max |q_d - recorded| = {max_diff:e}");
    }
}
