//! The EKF state estimator (thesis section 5.2, (5.8)–(5.23)): the dual-number Jacobian of the
//! process model against central finite differences, the model against the chapter-4 full
//! model (4.14) it is built from, the observability rank test (5.23), force estimation on a
//! synthetic robot (the model itself as truth, Fig. 5.10's claim that f̂_ext rises during a
//! push and returns after), the divergence guard (NaN, spikes, stale samples, trace bound:
//! fault, fallback, re-initialisation, recovery; never a NaN), and the block (ports, no
//! allocation per step).

use gaitflow_blocks::estimation::Ekf;
use gaitflow_blocks::estimation::ekf::{EkfFilter, EkfMeasurement, EkfParams};
use gaitflow_blocks::estimation::ekf_model::{AxisInput, EkfModel};
use gaitflow_blocks::estimation::observability::{INCLINATION_ONLY, MEASUREMENT_5_16, observability_matrix};
use gaitflow_blocks::prediction::{FullModel, ModelParams, PlanarKin, PlanarSample, Plane};
use gaitflow_blocks::signals::TaskSpaceSample;
use gaitflow_framework::blocks::UnitDelay;
use gaitflow_framework::testing::Harness;
use nalgebra::{Vector2, Vector3, Vector5, Vector6};
mod common;

#[global_allocator]
static A: common::Counting = common::Counting;

const DT: f64 = 1e-3;

/// Standing with both feet flat on the ground, CoG 0.9 m above the soles, feet ±0.1 m.
fn standing() -> TaskSpaceSample {
    let mut w = TaskSpaceSample { valid: true, ..Default::default() };
    w.pos.cog_m = Vector3::new(0.0, 0.0, 0.9);
    w.pos.foot_rel_cog_m = [Vector3::new(0.0, -0.1, -0.9), Vector3::new(0.0, 0.1, -0.9)];
    w
}

fn model(plane: Plane) -> EkfModel {
    let p = EkfParams::default();
    let (mp, offset) = match plane {
        Plane::Sagittal => (p.sagittal, p.sole_offset_m[0]),
        Plane::Lateral => (p.lateral, p.sole_offset_m[1]),
    };
    // The filter's own model: the same sole (contacts, centre) as EkfFilter builds.
    EkfModel::new(mp, p.contact_smoothing_m, p.force_smoothing_n).unwrap().with_sole_offset(offset).unwrap()
}

/// A deterministic normal-ish generator (sum of 12 uniforms − 6).
struct Noise(u64);
impl Noise {
    fn next(&mut self) -> f64 {
        (0..12)
            .map(|_| {
                self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (self.0 >> 11) as f64 / (1u64 << 53) as f64
            })
            .sum::<f64>()
            - 6.0
    }
}

/// Input cases: standing; single support with the left foot lifting and tilting; a foot
/// near touch-down (a contact within a few ε_z of the ground); walking-like motion.
fn cases() -> Vec<(&'static str, Plane, AxisInput, Vector5<f64>)> {
    let sag = model(Plane::Sagittal);
    let lat = model(Plane::Lateral);
    let st = standing();
    let u0 = AxisInput::from_task_space(&st, Plane::Sagittal, &sag.p).unwrap();
    let z0 = sag.equilibrium_z(&u0, 0.0).unwrap();
    let mut ss = st;
    ss.pos.foot_rel_cog_m[1] = Vector3::new(0.05, 0.1, -0.88);
    ss.vel.foot_rel_cog_m[1] = Vector3::new(0.3, 0.0, 0.1);
    ss.acc.foot_rel_cog_m[1] = Vector3::new(1.0, 0.0, -2.0);
    ss.pos.foot_orient_rad[0] = Vector3::new(0.01, 0.03, 0.0);
    ss.vel.foot_orient_rad[0] = Vector3::new(0.1, 0.2, 0.0);
    ss.pos.cog_m = Vector3::new(0.02, -0.06, 0.9);
    ss.vel.cog_m = Vector3::new(0.1, -0.05, 0.02);
    ss.acc.cog_m = Vector3::new(0.5, -0.3, 0.2);
    let u_ss = AxisInput::from_task_space(&ss, Plane::Sagittal, &sag.p).unwrap();
    let u_ss_lat = AxisInput::from_task_space(&ss, Plane::Lateral, &lat.p).unwrap();
    let z_ss = sag.equilibrium_z(&u_ss, 0.01).unwrap();
    let z_ss_lat = lat.equilibrium_z(&u_ss_lat, -0.01).unwrap();
    let mut td = st;
    td.pos.foot_rel_cog_m[1] = Vector3::new(0.0, 0.1, -0.9 + 1.2e-3);
    let u_td = AxisInput::from_task_space(&td, Plane::Sagittal, &sag.p).unwrap();
    let z_td = sag.equilibrium_z(&u_td, 0.0).unwrap();
    vec![
        ("standing", Plane::Sagittal, u0, Vector5::new(z0, 0.0, 0.0, 0.0, 0.0)),
        ("standing tilted, moving, pushed", Plane::Sagittal, u0, Vector5::new(z0 + 2e-4, 0.004, -0.01, 0.05, 30.0)),
        ("single support sagittal", Plane::Sagittal, u_ss, Vector5::new(z_ss, 0.01, 0.003, -0.1, -20.0)),
        ("single support lateral", Plane::Lateral, u_ss_lat, Vector5::new(z_ss_lat, -0.01, 0.0, 0.08, 10.0)),
        ("foot near touch-down", Plane::Sagittal, u_td, Vector5::new(z_td, 0.0, -0.002, 0.0, 0.0)),
    ]
}

#[test]
fn dual_number_jacobian_matches_central_finite_differences() {
    // Claim (5.2.2): the regularised contact gives a continuous Jacobian A_k; ours is exact
    // (forward-mode duals). Reference: central differences with steps well below the
    // regularisation scale ε_z = 5e-5 m.
    let steps = [1e-9, 1e-9, 1e-7, 1e-7, 1e-4];
    for (name, plane, u, x) in cases() {
        let m = model(plane);
        let (_, j) = m.derivative_and_jacobian(&u, &x);
        let mut worst: f64 = 0.0;
        for k in 0..5 {
            let mut xp = x;
            let mut xm = x;
            xp[k] += steps[k];
            xm[k] -= steps[k];
            let fd = (m.derivative(&u, &xp) - m.derivative(&u, &xm)) / (2.0 * steps[k]);
            for i in 0..5 {
                let scale = j.row(i).abs().max().max(1.0);
                worst = worst.max((fd[i] - j[(i, k)]).abs() / scale);
            }
        }
        println!("{name:<34} max |J_dual − J_fd| / row scale = {worst:.2e}   ∂φ̈/∂[z, φ, ż, φ̇, f] = {:.4e}", j.row(3));
        assert!(worst < 1e-5, "{name}: Jacobian mismatch {worst:e}");
    }
}

#[test]
fn model_equals_the_chapter_4_full_model_with_closed_contacts() {
    // The process model is (4.14) of prediction::full with the control removed; with every
    // contact well closed the regularised force equals the unilateral one up to
    // k_c ε_z e^{−p/ε_z} (≈ 1e-8 N at p = 1.5 mm), so z̈ and φ̈ agree to rounding.
    // The chapter-4 foot, centred on its reference point, as the EKF model's without its sole offset.
    let p = ModelParams { k_force_per_s: 0.0, k_position_per_s: 0.0, sole_centre_m: 0.0, ..ModelParams::for_plane(Plane::Sagittal) };
    let full = FullModel::new(p.clone()).unwrap();
    let ekf = EkfModel::new(p, 5e-5, 2.0).unwrap();
    let body = PlanarKin { x: 0.01, z: 0.93, xd: 0.05, zd: 0.01, xdd: 0.3, zdd: -0.2 };
    let feet = [PlanarKin { x: -0.02, ..Default::default() }, PlanarKin { x: 0.03, z: 0.0002, ..Default::default() }];
    let s = PlanarSample { body, feet, rho: [0.5, 0.5], t_min_nm: -100.0, t_max_nm: 100.0, contact: [true, true], ..Default::default() };
    let u = AxisInput { body, feet, alpha_rad: [0.001, -0.002], alpha_rate_rad_per_s: [0.0; 2], delta_t_nm: 0.0 };
    let mut worst: f64 = 0.0;
    for (z, phi, zd, phid) in [(-1.8e-3, 0.0, 0.0, 0.0), (-2.0e-3, 0.002, 0.01, 0.02), (-1.6e-3, -0.001, -0.01, -0.05)] {
        let (fd, mask) = full.derivative(&s, &Vector6::new(z, phi, zd, phid, u.alpha_rad[0], u.alpha_rad[1]));
        let e = ekf.derivative(&u, &Vector5::new(z, phi, zd, phid, 0.0));
        println!(
            "z {z:+.4} φ {phi:+.4}: full z̈ {:+.6e} φ̈ {:+.6e} (contacts {mask:04b}), EKF z̈ {:+.6e} φ̈ {:+.6e}",
            fd[2], fd[3], e[2], e[3]
        );
        assert_eq!(mask, 0b1111, "all four contacts should be closed");
        worst = worst.max((fd[2] - e[2]).abs()).max((fd[3] - e[3]).abs());
    }
    assert!(worst < 1e-6, "EKF model deviates from (4.14): {worst:e}");
}

/// The standing model at rest: `(z, φ)` with `z̈ = φ̈ = 0`, `f_ext = 0`, by Newton's method.
/// The sole's centre lies ahead of the foot reference point (the filter's foot model), so
/// with the CoG above the reference points the model settles leaning onto its heels by a
/// fraction of a mrad, not at `φ = 0`.
fn standing_equilibrium(m: &EkfModel, u: &AxisInput) -> Vector5<f64> {
    let mut x = Vector5::new(m.equilibrium_z(u, 0.0).unwrap(), 0.0, 0.0, 0.0, 0.0);
    for _ in 0..50 {
        let (f, j) = m.derivative_and_jacobian(u, &x);
        let jj = nalgebra::Matrix2::new(j[(2, 0)], j[(2, 1)], j[(3, 0)], j[(3, 1)]);
        let d = jj.try_inverse().expect("regular contact Jacobian") * Vector2::new(f[2], f[3]);
        x[0] -= d[0];
        x[1] -= d[1];
        if d.norm() < 1e-15 {
            break;
        }
    }
    x
}

#[test]
fn observability_rank_condition_5_23() {
    // Thesis 5.2.3: for q = q̇ = 0 and a static w_mod, standing on both feet, (5.23) holds for
    // y = [z, φ, ż, φ̇] (rank 5); y = [φ, φ̇, φ̈] "would violate the criterion".
    for plane in [Plane::Sagittal, Plane::Lateral] {
        let m = model(plane);
        let u = AxisInput::from_task_space(&standing(), plane, &m.p).unwrap();
        let x = standing_equilibrium(&m, &u);
        let z = x[0];
        let full = observability_matrix(&m, &u, &x, &MEASUREMENT_5_16, 1e-9).unwrap();
        // The thesis's negative case is the chapter-4 foot, symmetric about its reference
        // point (equilibrium at φ = 0). With the filter's sole, centred ahead of the
        // reference point, z moves the centre of pressure's lever, so y = [φ, φ̇, φ̈] becomes
        // weakly observable (smallest singular value ≈ 4e-6 of the largest, sagittal).
        let sym = model(plane).with_sole_offset(0.0).unwrap();
        let x_sym = Vector5::new(sym.equilibrium_z(&u, 0.0).unwrap(), 0.0, 0.0, 0.0, 0.0);
        let incl = observability_matrix(&sym, &u, &x_sym, &INCLINATION_ONLY, 1e-9).unwrap();
        let tol = 1e-9;
        println!(
            "{plane:?}: z_eq = {z:.6e} m; y = [z, φ, ż, φ̇]: rank {} (σ = {:.3e}); y = [φ, φ̇, φ̈]: rank {} (σ = {:.3e})",
            full.rank(tol),
            nalgebra::DVector::from_vec(full.singular_values.clone()).transpose(),
            incl.rank(tol),
            nalgebra::DVector::from_vec(incl.singular_values.clone()).transpose()
        );
        assert_eq!(full.rank(tol), 5, "(5.23) must hold with the measurement (5.16)");
        assert!(incl.rank(tol) < 5, "y = [φ, φ̇, φ̈] should not be observable");
    }
    // Not an equilibrium → refused.
    let m = model(Plane::Sagittal);
    let u = AxisInput::from_task_space(&standing(), Plane::Sagittal, &m.p).unwrap();
    assert!(observability_matrix(&m, &u, &Vector5::new(0.0, 0.0, 0.0, 0.0, 0.0), &MEASUREMENT_5_16, 1e-9).is_err());
}

/// A synthetic robot: the sagittal model itself, integrated with 0.1 ms Euler substeps, pushed
/// with `force(t)`; measurements with noise. Returns (t, f_true, f̂, φ̇ true, φ̇ measured, φ̇ EKF).
fn synthetic_push(force: impl Fn(f64) -> f64, seconds: f64) -> Vec<[f64; 6]> {
    let m = model(Plane::Sagittal);
    let w = standing();
    let u = AxisInput::from_task_space(&w, Plane::Sagittal, &m.p).unwrap();
    let mut x = Vector5::new(m.equilibrium_z(&u, 0.0).unwrap(), 0.0, 0.0, 0.0, 0.0);
    let mut kf = EkfFilter::new(EkfParams::default(), DT).unwrap();
    let mut n = Noise(11);
    let mut out = Vec::new();
    let steps = (seconds / DT) as usize;
    for k in 0..steps {
        let t = k as f64 * DT;
        let mut zdd = 0.0;
        for _ in 0..10 {
            x[4] = force(t);
            let d = m.derivative(&u, &x);
            zdd = d[2];
            x += d * (DT / 10.0);
        }
        // IMU: φx = −φ (model convention), noise 1 mrad, 0.05 rad/s, 0.05 m/s².
        let incl = Vector2::new(-x[1] + 1e-3 * n.next(), 1e-3 * n.next());
        let rate = Vector2::new(-x[3] + 0.05 * n.next(), 0.05 * n.next());
        let acc = Vector3::new(0.0, 0.0, 9.81 + zdd + 0.05 * n.next());
        let e = kf.step(&EkfMeasurement {
            inclination_rad: &incl,
            inclination_rate_rad_per_s: &rate,
            acceleration_m_per_s2: &acc,
            w_mod: &w,
            model_error_nm: &Vector2::zeros(),
        });
        assert!(e.inclination_rad.iter().chain(e.inclination_rate_rad_per_s.iter()).all(|v| v.is_finite()));
        out.push([t, x[4], e.external_force_n.x, -x[3], rate.x, e.inclination_rate_rad_per_s.x]);
    }
    out
}

#[test]
fn external_force_estimate_rises_during_a_push_and_returns_after() {
    // Fig. 5.10: "able to detect an unusual high error and react to it ... when the external
    // disturbance occurs (with some time delay)". Truth: 20 N from behind for 1 s (1–2 s); the
    // model has no stabilisation, so a much larger push tips it over its toes.
    let push = |t: f64| if (1.0..2.0).contains(&t) { 20.0 } else { 0.0 };
    let r = synthetic_push(push, 3.5);
    let mean = |a: f64, b: f64, col: usize| {
        let v: Vec<f64> = r.iter().filter(|s| s[0] >= a && s[0] < b).map(|s| s[col]).collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let rms = |a: f64, b: f64, c1: usize, c2: usize| {
        let v: Vec<f64> = r.iter().filter(|s| s[0] >= a && s[0] < b).map(|s| (s[c1] - s[c2]).powi(2)).collect();
        (v.iter().sum::<f64>() / v.len() as f64).sqrt()
    };
    let (before, during, after) = (mean(0.5, 1.0, 2), mean(1.5, 2.0, 2), mean(3.0, 3.5, 2));
    let rise = r.iter().find(|s| s[0] >= 1.0 && s[2] > 10.0).map(|s| s[0] - 1.0).unwrap_or(f64::NAN);
    println!(
        "synthetic push 20 N, 1-2 s: f̂ mean before {before:.2} N, during (1.5-2 s) {during:.2} N, after (3-3.5 s) {after:.2} N; 50 % rise after {:.0} ms",
        rise * 1e3
    );
    println!("φ̇ RMSE vs truth (0.5-3.5 s): IMU {:.4} rad/s, EKF {:.4} rad/s", rms(0.5, 3.5, 3, 4), rms(0.5, 3.5, 3, 5));
    assert!(before.abs() < 3.0, "f̂ before the push {before}");
    assert!(during > 0.7 * 20.0 && during < 1.3 * 20.0, "f̂ during the push {during}");
    assert!(after.abs() < 3.0, "f̂ after the push {after}");
    assert!(rms(0.5, 3.5, 3, 5) < rms(0.5, 3.5, 3, 4), "the EKF should smooth φ̇");
}

fn measure<'a>(incl: &'a Vector2<f64>, rate: &'a Vector2<f64>, acc: &'a Vector3<f64>, w: &'a TaskSpaceSample) -> EkfMeasurement<'a> {
    static ZERO: Vector2<f64> = Vector2::new(0.0, 0.0);
    EkfMeasurement { inclination_rad: incl, inclination_rate_rad_per_s: rate, acceleration_m_per_s2: acc, w_mod: w, model_error_nm: &ZERO }
}

#[test]
fn divergence_guard_nan_spike_stale_and_trace_bound_recover_and_never_output_nan() {
    let w = standing();
    let mut kf = EkfFilter::new(EkfParams::default(), DT).unwrap();
    let mut n = Noise(3);
    let mut log: Vec<(usize, bool, bool)> = Vec::new();
    let mut k_glob = 0usize;
    let mut run = |kf: &mut EkfFilter,
                   ticks: usize,
                   bad: &dyn Fn(usize) -> Option<(Vector2<f64>, Vector2<f64>)>,
                   log: &mut Vec<(usize, bool, bool)>| {
        for k in 0..ticks {
            let (incl, rate) =
                bad(k).unwrap_or((Vector2::new(1e-3 * n.next(), 1e-3 * n.next()), Vector2::new(0.02 * n.next(), 0.02 * n.next())));
            let acc = Vector3::new(0.0, 0.0, 9.81 + 0.02 * n.next());
            let e = kf.step(&measure(&incl, &rate, &acc, &w));
            for v in
                e.inclination_rad.iter().chain(e.inclination_rate_rad_per_s.iter()).chain(e.external_force_n.iter()).chain(e.z_m.iter())
            {
                assert!(v.is_finite(), "NaN output at tick {k_glob}");
            }
            assert!(e.trace_p.is_finite());
            log.push((k_glob, e.fault, e.active));
            k_glob += 1;
        }
    };
    let active_at_end = |log: &Vec<(usize, bool, bool)>| log.last().map(|l| l.2 && !l.1).unwrap_or(false);
    run(&mut kf, 300, &|_| None, &mut log);
    assert!(active_at_end(&log), "not active after 300 sane ticks");
    // NaN inclination for 20 ticks.
    let nan = Vector2::new(f64::NAN, 0.0);
    run(&mut kf, 20, &|_| Some((nan, Vector2::zeros())), &mut log);
    assert!(log[log.len() - 20..].iter().all(|l| l.1 && !l.2), "NaN: expected fault and fallback");
    run(&mut kf, 200, &|_| None, &mut log);
    assert!(active_at_end(&log), "no recovery after NaN");
    // A single spike of 30 rad/s: rejected (fault for that tick), the state survives.
    let before = kf.axes().copied();
    run(&mut kf, 1, &|_| Some((Vector2::zeros(), Vector2::new(30.0, 0.0))), &mut log);
    assert!(log.last().unwrap().1, "spike not flagged");
    assert!(kf.axes().is_some() && before.is_some(), "a single spike must not reset the filter");
    run(&mut kf, 5, &|_| None, &mut log);
    assert!(active_at_end(&log), "not active right after a single spike");
    // A persistent jump of the inclination (+0.5 rad): rejections, then re-initialisation.
    let mut n2 = Noise(9);
    let jump: Vec<_> = (0..100).map(|_| (Vector2::new(0.5 + 1e-3 * n2.next(), 0.0), Vector2::new(0.02 * n2.next(), 0.0))).collect();
    run(&mut kf, 100, &|k| Some(jump[k]), &mut log);
    let tail = &log[log.len() - 100..];
    let first_ok = tail.iter().position(|l| !l.1);
    println!("persistent jump: first unfaulted tick after {first_ok:?} ticks, active at end {}", tail.last().unwrap().2);
    assert!(first_ok.is_some_and(|i| i <= 12), "no re-initialisation after the jump");
    assert!(tail.last().unwrap().2, "not active again at the new inclination");
    // Stale samples: the same sample for 200 ticks → fault after stale_steps (50).
    run(&mut kf, 300, &|_| None, &mut log);
    assert!(active_at_end(&log), "no recovery after the jump back");
    let s = (Vector2::new(0.001, 0.0), Vector2::new(0.01, 0.0));
    run(&mut kf, 200, &|_| Some(s), &mut log);
    let tail = &log[log.len() - 200..];
    let first_fault = tail.iter().position(|l| l.1);
    println!("stale: first fault after {first_fault:?} ticks");
    assert!(first_fault.is_some_and(|i| (50..=52).contains(&i)), "stale sample not detected: {first_fault:?}");
    run(&mut kf, 200, &|_| None, &mut log);
    assert!(active_at_end(&log), "no recovery after a stale IMU");
    // Trace bound: a tiny max_trace keeps the filter in fallback with fault.
    let mut tight = EkfFilter::new(EkfParams { max_trace: 1e-3, ..EkfParams::default() }, DT).unwrap();
    let mut log2 = Vec::new();
    run(&mut tight, 50, &|_| None, &mut log2);
    // (every other tick re-initialises; the next prediction trips the bound again)
    let faults = log2.iter().filter(|l| l.1).count();
    println!("max_trace 1e-3: {faults} of 50 ticks faulted, active in none: {}", log2.iter().all(|l| !l.2));
    assert!(log2.iter().all(|l| !l.2) && faults >= 24, "trace bound not enforced");
    // No w_mod (invalid): fallback without fault; non-finite w_mod: fault.
    let mut kf3 = EkfFilter::new(EkfParams::default(), DT).unwrap();
    let (i0, r0, a0) = (Vector2::new(0.01, 0.0), Vector2::new(0.2, 0.0), Vector3::new(0.0, 0.0, 9.81));
    let e = kf3.step(&measure(&i0, &r0, &a0, &TaskSpaceSample::default()));
    assert!(!e.fault && !e.active && e.inclination_rad == i0);
    let mut wn = w;
    wn.pos.cog_m.x = f64::NAN;
    let e = kf3.step(&measure(&i0, &r0, &a0, &wn));
    assert!(e.fault && !e.active && e.inclination_rate_rad_per_s.iter().all(|v| v.is_finite()));
}

#[test]
fn block_ports_swap_with_the_other_estimators_and_step_does_not_allocate() {
    let mut h = Harness::new::<Ekf>("()", 1000);
    let incl = h.input::<Vector2<f64>>("inclination_rad");
    let rate = h.input::<Vector2<f64>>("inclination_rate_rad_per_s");
    let wmod = h.input::<TaskSpaceSample>("w_mod");
    let _acc = h.input::<Vector3<f64>>("acceleration_m_per_s2");
    let _feet = h.input::<gaitflow_blocks::local::FootWrenches>("feet");
    let o_rate = h.output::<Vector2<f64>>("estimated_inclination_rate_rad_per_s");
    let o_active = h.output::<bool>("active");
    let o_fault = h.output::<bool>("fault");
    let _ = h.output::<Vector2<f64>>("external_force_n");
    let _ = h.output::<Vector2<f64>>("z_m");
    let _ = h.output::<f64>("trace_p");
    h.set(&wmod, standing());
    let mut n = Noise(5);
    for _ in 0..100 {
        h.set(&incl, Vector2::new(1e-3 * n.next(), 0.0));
        h.set(&rate, Vector2::new(0.01 * n.next(), 0.0));
        h.step();
    }
    let before = common::allocations();
    for _ in 0..200 {
        h.set(&incl, Vector2::new(1e-3 * n.next(), 0.0));
        h.set(&rate, Vector2::new(0.01 * n.next(), 0.0));
        h.step();
    }
    assert_eq!(common::allocations(), before, "allocations in Ekf::step");
    assert!(h.get(&o_active) && !h.get(&o_fault));
    assert!(h.get(&o_rate).iter().all(|v| v.is_finite()));
    // The generic delay on task-space samples (what the graphs put before the EKF's w_mod)
    // has no direct feedthrough, starts invalid and then passes the latched sample, without
    // allocating.
    let mut d = Harness::new::<UnitDelay<TaskSpaceSample>>("()", 1000);
    assert!(!d.direct_feedthrough());
    let u = d.input::<TaskSpaceSample>("u");
    let y = d.output::<TaskSpaceSample>("y");
    d.set(&u, standing());
    d.step();
    assert!(!d.get(&y).valid);
    let before = common::allocations();
    d.step();
    assert_eq!(common::allocations(), before, "allocations in UnitDelay<TaskSpaceSample>::step");
    assert!(d.get(&y).valid);
}
