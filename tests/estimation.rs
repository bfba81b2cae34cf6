//! State estimators in closed loop (thesis section 5.5.2, Figures 5.8 and 5.12): the main job
//! `push_in_place.ron` (walking in place, 10 N s push from behind at 5.8 s) with the estimator
//! block `est` between the robot's sensors and the inertial stabilisation
//! (`graphs/ablation/estimator_lipm_kf.ron`, the kind swapped with `--set blocks.est.kind=...`).
//! Prints, for raw (`PassThrough`), `Butterworth` (10 Hz, 2nd order) and `LipmKalman`, the
//! RMSE of φ̇x and φ̇y against the simulator's `true_inclination_rate_rad_per_s` and the lag
//! (peak of the cross-correlation of truth and estimate, 0–100 ms), over 1–12 s and over the
//! push window 5.8–7.3 s.
//!
//! The second test compares the EKF (`Ekf`, `graphs/ablation/estimator_ekf.ron`) and the EKF
//! with model-error compensation (`EkfMec`, `estimator_ekf_mec.ron`) with the Butterworth run:
//! RMSE and lag of φ̇x, φ̇y (Fig. 5.8) and the estimated external force before, during and
//! after the push (Fig. 5.10); it also prints `tr P` and the model error ΔT. The runs are
//! cached per test binary, so the Butterworth run is shared.
//!
//! Run: `cargo test --release --test estimation -- --nocapture`.
//!
//! Each run is closed loop, so every estimator sees (slightly) different motion. Asserted is
//! only what holds and matters: the robot walks and stands the push with every estimator;
//! the Butterworth lag is the 2nd-order group delay `√2 / (2π f_c) = 22.5 ms` plus the IMU's
//! own delay; the LIPM Kalman filter has less lag and a lower RMSE than the Butterworth
//! filter (the thesis's claims, Figures 5.8, 5.12 x direction), and it runs (not in fallback)
//! after the set-down. Not asserted: that filtering beats the raw IMU — in this simulator the
//! IMU noise is small (raw RMSE ≈ 2.5e-3 rad/s against ≈ 2.1e-2 rad/s RMS of the true rate),
//! so the raw signal has the lowest RMSE and the lag of a filter costs more than it removes.

use gaitflow_framework::golden::Recording;
use gaitflow_framework::{RunOptions, build, load_file};
use std::path::Path;
use std::sync::OnceLock;

struct Run {
    t: Vec<f64>,
    truth: [Vec<f64>; 2],
    est: [Vec<f64>; 2],
    raw: [Vec<f64>; 2],
    active: Vec<bool>,
    faults: usize,
    fell_at_s: f64,
    touch_downs: f64,
    /// Measured ZMP (LipmKalman only) and the contact switches.
    zmp: Option<[Vec<f64>; 2]>,
    switch: Vec<[bool; 2]>,
    /// EKF only: estimated external force, the simulator's push force (x, y), tr P.
    force: Option<[Vec<f64>; 2]>,
    push: [Vec<f64>; 2],
    trace: Option<Vec<f64>>,
    /// EkfMec only: ΔT (x, y) of the model-error compensation and L̇_G (x, y).
    model_error: Option<[Vec<f64>; 2]>,
    momentum_rate: Option<[Vec<f64>; 2]>,
}

/// The estimator kinds of the closed-loop comparison; `EkfMec` is `Ekf` with model-error
/// compensation (estimator_ekf_mec.ron).
const KINDS: [&str; 5] = ["PassThrough", "Butterworth", "LipmKalman", "Ekf", "EkfMec"];

/// Each closed-loop run once per test binary (both tests share the Butterworth run).
fn cached(kind: &str) -> &'static Run {
    static CACHE: [OnceLock<Run>; 5] = [const { OnceLock::new() }; 5];
    let i = KINDS.iter().position(|k| *k == kind).expect("known kind");
    CACHE[i].get_or_init(|| run(kind))
}

fn pairs(rec: &Recording, topic: &str) -> [Vec<f64>; 2] {
    let s = rec.series(topic).unwrap_or_else(|| panic!("no {topic}"));
    [0, 1].map(|i| s.iter().map(|(_, v)| v[i].as_f64().unwrap()).collect())
}

fn run(kind: &str) -> Run {
    let graph = match kind {
        "Ekf" => "graphs/ablation/estimator_ekf.ron",
        "EkfMec" => "graphs/ablation/estimator_ekf_mec.ron",
        _ => "graphs/ablation/estimator_lipm_kf.ron",
    };
    let g = Path::new(env!("CARGO_MANIFEST_DIR")).join(graph);
    let mut sets = vec![
        "record=Only([\"robot.true_inclination_rate_rad_per_s\", \"robot.inclination_rate_rad_per_s\", \"robot.push_force_n\", \"est.*\", \"mec.*\", \"monitor.*\", \"fsm.state\", \"robot.contact_switch\"])".to_string(),
    ];
    if !kind.starts_with("Ekf") {
        sets.push(format!("blocks.est.kind={kind}"));
    }
    if !matches!(kind, "LipmKalman" | "Ekf" | "EkfMec") {
        sets.push("blocks.est.params=()".into());
    }
    let spec = load_file(&g, &sets).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.default_ticks(12.0);
    let (_, bytes) = p.run_to_mcap(ticks, None, &RunOptions::default()).unwrap_or_else(|e| panic!("{kind}: {e}"));
    let rec = Recording::from_mcap(&bytes).unwrap();
    let t = rec.series("/robot/true_inclination_rate_rad_per_s").unwrap().iter().map(|(t, _)| *t).collect();
    let bools = |topic: &str| rec.series(topic).map(|s| s.iter().map(|(_, v)| v.as_bool().unwrap()).collect::<Vec<_>>());
    let last = |topic: &str| rec.series(topic).and_then(|s| s.last().map(|(_, v)| (*v).clone())).unwrap_or_else(|| panic!("no {topic}"));
    Run {
        t,
        truth: pairs(&rec, "/robot/true_inclination_rate_rad_per_s"),
        est: pairs(&rec, "/est/estimated_inclination_rate_rad_per_s"),
        raw: pairs(&rec, "/robot/inclination_rate_rad_per_s"),
        active: bools("/est/active").unwrap_or_default(),
        faults: bools("/est/fault").unwrap().iter().filter(|f| **f).count(),
        fell_at_s: last("/monitor/fell_at_s").as_f64().unwrap(),
        touch_downs: last("/fsm/state")["touch_downs"].as_f64().unwrap_or(-1.0),
        zmp: rec.series("/est/zmp_m").map(|_| pairs(&rec, "/est/zmp_m")),
        switch: rec
            .series("/robot/contact_switch")
            .unwrap()
            .iter()
            .map(|(_, v)| [v[0].as_bool().unwrap(), v[1].as_bool().unwrap()])
            .collect(),
        force: rec.series("/est/external_force_n").map(|_| pairs(&rec, "/est/external_force_n")),
        push: pairs(&rec, "/robot/push_force_n"),
        trace: rec.series("/est/trace_p").map(|s| s.iter().map(|(_, v)| v.as_f64().unwrap()).collect()),
        model_error: rec.series("/mec/model_error_nm").map(|_| pairs(&rec, "/mec/model_error_nm")),
        momentum_rate: rec.series("/mec/momentum_rate_nm").map(|_| pairs(&rec, "/mec/momentum_rate_nm")),
    }
}

/// RMSE and lag (ms, cross-correlation peak over 0..=100 samples of 1 ms) of `e` against `x`
/// on the samples with `t0 <= t < t1`.
fn metrics(t: &[f64], x: &[f64], e: &[f64], t0: f64, t1: f64) -> (f64, usize) {
    let idx: Vec<usize> = (0..t.len()).filter(|&k| t[k] >= t0 && t[k] < t1).collect();
    let rmse = (idx.iter().map(|&k| (x[k] - e[k]).powi(2)).sum::<f64>() / idx.len() as f64).sqrt();
    let xc = |lag: usize| idx.iter().filter(|&&k| k + lag < e.len()).map(|&k| x[k] * e[k + lag]).sum::<f64>();
    let lag = (0..=100).max_by(|a, b| xc(*a).total_cmp(&xc(*b))).unwrap();
    (rmse, lag)
}

#[test]
fn estimators_in_closed_loop_rmse_and_lag_table() {
    let kinds = ["PassThrough", "Butterworth", "LipmKalman"];
    let runs: Vec<&Run> = kinds.iter().map(|k| cached(k)).collect();
    let windows = [("1-12 s", 1.0, 12.0), ("push 5.8-7.3 s", 5.8, 7.3)];
    println!("estimator     window          RMSE φ̇x rad/s  lag x ms  RMSE φ̇y rad/s  lag y ms   (IMU raw of the same run: RMSE x, y)");
    let mut table = Vec::new();
    for (k, r) in kinds.iter().zip(&runs) {
        for (w, t0, t1) in windows {
            let mx = metrics(&r.t, &r.truth[0], &r.est[0], t0, t1);
            let my = metrics(&r.t, &r.truth[1], &r.est[1], t0, t1);
            let rx = metrics(&r.t, &r.truth[0], &r.raw[0], t0, t1);
            let ry = metrics(&r.t, &r.truth[1], &r.raw[1], t0, t1);
            println!("{k:<13} {w:<15} {:>13.3e} {:>9} {:>14.3e} {:>9}   ({:.3e}, {:.3e})", mx.0, mx.1, my.0, my.1, rx.0, ry.0);
            table.push((*k, w, mx, my));
        }
        let active = if r.active.is_empty() {
            "-".to_string()
        } else {
            let n: Vec<bool> = r.t.iter().zip(&r.active).filter(|(t, _)| **t >= 1.0).map(|(_, a)| *a).collect();
            format!("{:.4}", n.iter().filter(|a| **a).count() as f64 / n.len() as f64)
        };
        println!(
            "{k:<13} fell_at_s {} touch-downs {} fault ticks {} Kalman active (t >= 1 s) {active}",
            r.fell_at_s, r.touch_downs, r.faults
        );
    }
    let get = |k: &str| table.iter().find(|(kk, w, ..)| *kk == k && *w == "1-12 s").unwrap();
    for r in runs.iter() {
        assert!(r.fell_at_s < 0.0, "the robot fell");
        assert!(r.touch_downs >= 10.0, "the robot did not walk: {} touch-downs", r.touch_downs);
    }
    let (raw, bw, kf) = (get("PassThrough"), get("Butterworth"), get("LipmKalman"));
    for (m_raw, m_bw, m_kf) in [(raw.2, bw.2, kf.2), (raw.3, bw.3, kf.3)] {
        let extra = m_bw.1 as i64 - m_raw.1 as i64;
        assert!((15..=32).contains(&extra), "Butterworth lag {} ms (raw {} ms): expected ≈ 22.5 ms more", m_bw.1, m_raw.1);
        assert!(m_kf.1 < m_bw.1, "LIPM-KF lag {} ms vs Butterworth {} ms", m_kf.1, m_bw.1);
        assert!(m_kf.0 < m_bw.0, "LIPM-KF RMSE {} vs Butterworth {}", m_kf.0, m_bw.0);
    }
    let kf_run = runs[2];
    // The ZMP of (5.31)-(5.32) moves continuously in single support.
    let zmp = kf_run.zmp.as_ref().expect("LipmKalman records zmp_m");
    let (mut jump, mut ss_range, mut ss_n) = (0.0f64, 0.0f64, 0);
    let mut ss_start: Option<usize> = None;
    for k in 1..kf_run.t.len() {
        if kf_run.t[k] < 1.0 {
            continue;
        }
        jump = jump.max((zmp[0][k] - zmp[0][k - 1]).hypot(zmp[1][k] - zmp[1][k - 1]));
        let ss = kf_run.switch[k][0] != kf_run.switch[k][1];
        match (ss, ss_start) {
            (true, None) => ss_start = Some(k),
            (false, Some(s)) => {
                let r =
                    (s..k).map(|i| zmp[1][i]).fold(f64::NEG_INFINITY, f64::max) - (s..k).map(|i| zmp[1][i]).fold(f64::INFINITY, f64::min);
                ss_range = ss_range.max(r);
                ss_n += 1;
                ss_start = None;
            }
            _ => {}
        }
    }
    println!(
        "LipmKalman run: measured ZMP max step-to-step change {jump:.4} m; {ss_n} single-support phases, largest y travel within one {ss_range:.4} m"
    );
    assert!(jump < 0.05, "ZMP jumps by {jump} m in one tick");
    assert!(ss_n >= 5 && ss_range > 0.005, "the ZMP does not move in single support");
    let after: Vec<bool> = kf_run.t.iter().zip(&kf_run.active).filter(|(t, _)| **t >= 1.0).map(|(_, a)| *a).collect();
    assert!(after.iter().filter(|a| **a).count() as f64 > 0.95 * after.len() as f64, "the Kalman filter is mostly in fallback");
}

fn window_mean(t: &[f64], x: &[f64], t0: f64, t1: f64) -> f64 {
    let v: Vec<f64> = t.iter().zip(x).filter(|(t, _)| **t >= t0 && **t < t1).map(|(_, x)| *x).collect();
    v.iter().sum::<f64>() / v.len() as f64
}

fn window_max(t: &[f64], x: &[f64], t0: f64, t1: f64) -> f64 {
    t.iter().zip(x).filter(|(t, _)| **t >= t0 && **t < t1).map(|(_, x)| *x).fold(f64::NEG_INFINITY, f64::max)
}

/// The EKF (thesis section 5.2, "Ext.") and the EKF with model-error compensation (5.3,
/// "Ext.Model") in the closed loop of `push_in_place.ron` (estimator_ekf*.ron), against the
/// Butterworth low-pass of the same scenario. Thesis claims: Fig. 5.8 — the EKF's φ̇x has a
/// lower RMSE against the truth and less lag than the 10 Hz Butterworth; section 5.2 / Fig.
/// 5.10 — the estimated f_ext,x is near zero undisturbed, follows the push (70 N peak, 10 N s,
/// from behind at 5.8 s; its impulse within 30 %) and returns to zero after it.
#[test]
fn ekf_in_closed_loop_rmse_lag_and_external_force() {
    let windows = [("1-12 s", 1.0, 12.0), ("push 5.8-7.3 s", 5.8, 7.3)];
    println!("estimator     window          RMSE φ̇x rad/s  lag x ms  RMSE φ̇y rad/s  lag y ms");
    let mut res = Vec::new();
    for kind in ["Butterworth", "Ekf", "EkfMec"] {
        let r = cached(kind);
        for (w, t0, t1) in windows {
            let mx = metrics(&r.t, &r.truth[0], &r.est[0], t0, t1);
            let my = metrics(&r.t, &r.truth[1], &r.est[1], t0, t1);
            println!("{kind:<13} {w:<15} {:>13.3e} {:>9} {:>14.3e} {:>9}", mx.0, mx.1, my.0, my.1);
            res.push((kind, w, mx, my));
        }
        let after: Vec<bool> = r.t.iter().zip(&r.active).filter(|(t, _)| **t >= 1.0).map(|(_, a)| *a).collect();
        let active = if after.is_empty() { f64::NAN } else { after.iter().filter(|a| **a).count() as f64 / after.len() as f64 };
        println!(
            "{kind:<13} fell_at_s {} touch-downs {} fault ticks {} EKF active (t >= 1 s) {active:.4}",
            r.fell_at_s, r.touch_downs, r.faults
        );
        assert!(r.fell_at_s < 0.0, "{kind}: the robot fell");
        assert!(r.touch_downs >= 10.0, "{kind}: the robot did not walk");
        if kind != "Butterworth" {
            assert!(active > 0.95, "{kind}: the EKF is mostly in fallback ({active})");
            let f = r.force.as_ref().expect("external_force_n recorded");
            let tr = r.trace.as_ref().expect("trace_p recorded");
            let before = window_mean(&r.t, &f[0], 4.8, 5.8);
            let peak = window_max(&r.t, &f[0], 5.8, 6.3);
            let after = window_mean(&r.t, &f[0], 7.5, 9.0);
            let sd = {
                let m = before;
                let v: Vec<f64> = r.t.iter().zip(&f[0]).filter(|(t, _)| **t >= 4.8 && **t < 5.8).map(|(_, x)| (x - m).powi(2)).collect();
                (v.iter().sum::<f64>() / v.len() as f64).sqrt()
            };
            let push_peak = window_max(&r.t, &r.push[0], 5.8, 6.3);
            let t_peak =
                r.t.iter().zip(&f[0]).filter(|(t, _)| **t >= 5.8 && **t < 6.3).max_by(|a, b| a.1.total_cmp(b.1)).map(|(t, _)| *t).unwrap();
            println!(
                "{kind:<13} f̂_x: mean 4.8-5.8 s {before:+.1} N (sd {sd:.1}), peak 5.8-6.3 s {peak:+.1} N at {t_peak:.3} s (push peak {push_peak:.1} N), mean 7.5-9 s {after:+.1} N; tr P mean 1-12 s {:.3e}, max {:.3e}",
                window_mean(&r.t, tr, 1.0, 12.0),
                window_max(&r.t, tr, 1.0, 12.0)
            );
            if let Some(dt) = &r.model_error {
                let rms = |x: &[f64]| (window_mean(&r.t, &x.iter().map(|v| v * v).collect::<Vec<_>>(), 1.0, 12.0)).sqrt();
                println!(
                    "{kind:<13} ΔT (5.24)-(5.25): mean x {:+.2} N·m, y {:+.2} N·m; RMS x {:.2}, y {:.2} N·m",
                    window_mean(&r.t, &dt[0], 1.0, 12.0),
                    window_mean(&r.t, &dt[1], 1.0, 12.0),
                    rms(&dt[0]),
                    rms(&dt[1])
                );
                if let Some(ld) = &r.momentum_rate {
                    println!("{kind:<13} L̇_G of the planned motion: RMS x {:.2}, y {:.2} N·m", rms(&ld[0]), rms(&ld[1]));
                }
            }
            // Section 5.2 / Fig. 5.10: f̂ is near zero while walking undisturbed, rises during
            // the push (well outside its pre-push spread), follows it with some delay and
            // returns. Measured (estimator_ekf.ron, sole model and encoder foot angles): before
            // +0.6 N, after −0.0 N; impulse of f̂ − before over 5.8-6.6 s (the 0.224 s push
            // and the filter's lag) 10.8 N s (Ekf; EkfMec 10.7) for the recorded 10.0 N s; with the
            // chapter-4 foot and commanded foot angles f̂ sat at −20 N before and after.
            let push_impulse: f64 = r.t.iter().zip(&r.push[0]).filter(|(t, _)| **t >= 5.8 && **t < 6.6).map(|(_, f)| f * 1e-3).sum();
            let est_impulse: f64 = r.t.iter().zip(&f[0]).filter(|(t, _)| **t >= 5.8 && **t < 6.6).map(|(_, f)| (f - before) * 1e-3).sum();
            println!(
                "{kind:<13} impulse 5.8-6.6 s: push {push_impulse:.2} N s, f̂_x − before {est_impulse:.2} N s ({:+.0} %)",
                100.0 * (est_impulse / push_impulse - 1.0)
            );
            assert!((push_impulse - 10.0).abs() < 0.1, "{kind}: the recorded push is {push_impulse} N s, not 10 N s");
            assert!(before.abs() < 3.0, "{kind}: f̂_x = {before:+.2} N while walking undisturbed (4.8-5.8 s)");
            assert!(after.abs() < 3.0, "{kind}: f̂_x = {after:+.2} N after the push (7.5-9 s)");
            assert!(peak - before > 3.0 * sd.max(1.0), "{kind}: f̂_x does not rise during the push");
            assert!(
                (est_impulse / push_impulse - 1.0).abs() < 0.3,
                "{kind}: estimated impulse {est_impulse:.2} N s for a {push_impulse:.2} N s push"
            );
        }
    }
    let get = |k: &str| res.iter().find(|(kk, w, ..)| *kk == k && *w == "1-12 s").unwrap();
    let (b, e) = (get("Butterworth"), get("Ekf"));
    println!("Fig. 5.8 claims, x, 1-12 s: RMSE EKF/Butterworth = {:.3}, lag EKF {} ms vs Butterworth {} ms", e.2.0 / b.2.0, e.2.1, b.2.1);
    assert!(e.2.1 < b.2.1, "EKF lag {} ms vs Butterworth {} ms", e.2.1, b.2.1);
    assert!(e.2.0 < b.2.0, "EKF RMSE {} vs Butterworth {}", e.2.0, b.2.0);
}
