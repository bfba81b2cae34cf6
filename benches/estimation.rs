//! State estimation per 1 kHz tick (thesis chapter 5; issue target: one EKF update of both
//! directions ≤ 5 µs): `EkfFilter::step` — prediction with the dual-number Jacobian of the
//! model (5.15), covariance update (5.9), measurement (5.16)–(5.18), correction (5.10)–(5.12)
//! and the divergence guard, x and y — on a single-support walking sample with noisy IMU
//! data, against the baseline measured in the same run: the 10 Hz Butterworth on both rates
//! ("Simple", section 5.5.2). Also the model evaluation with Jacobian alone (one direction)
//! and the LIPM Kalman filter's predict/correct (5.28)–(5.30). Prints µs per tick and the
//! ratios.

mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_blocks::estimation::butterworth::RateLowPass;
use gaitflow_blocks::estimation::ekf::{EkfFilter, EkfMeasurement, EkfParams};
use gaitflow_blocks::estimation::ekf_model::{AxisInput, EkfModel};
use gaitflow_blocks::estimation::lipm_kf::{LipmAxisKf, LipmKalmanParams};
use gaitflow_blocks::prediction::Plane;
use gaitflow_blocks::signals::TaskSpaceSample;
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3, Vector5};
use std::hint::black_box;

/// Single support on the right foot, left foot swinging, CoG moving.
fn walking() -> TaskSpaceSample {
    let mut w = TaskSpaceSample { valid: true, ..Default::default() };
    w.pos.cog_m = Vector3::new(0.01, -0.05, 0.9);
    w.vel.cog_m = Vector3::new(0.05, -0.1, 0.01);
    w.acc.cog_m = Vector3::new(0.2, 0.5, -0.1);
    w.pos.foot_rel_cog_m = [Vector3::new(-0.01, -0.05, -0.9), Vector3::new(0.03, 0.15, -0.85)];
    w.vel.foot_rel_cog_m = [Vector3::new(-0.05, 0.1, -0.01), Vector3::new(0.2, 0.1, 0.2)];
    w.pos.foot_orient_rad = [Vector3::new(0.002, 0.004, 0.0), Vector3::zeros()];
    w
}

fn bench(c: &mut Criterion) {
    let w = walking();
    let mut kf = EkfFilter::new(EkfParams::default(), 1e-3).expect("params");
    let mut lp = RateLowPass::new(10.0, 1000.0).expect("cutoff");
    // A fixed cycle of noisy IMU samples (deterministic LCG).
    let mut s = 1u64;
    let mut noise = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let samples: Vec<(Vector2<f64>, Vector2<f64>, Vector3<f64>)> = (0..1024)
        .map(|_| {
            (
                Vector2::new(1e-3 * noise(), 1e-3 * noise()),
                Vector2::new(0.02 * noise(), 0.02 * noise()),
                Vector3::new(0.05 * noise(), 0.05 * noise(), 9.81 + 0.05 * noise()),
            )
        })
        .collect();
    let zero = Vector2::zeros();
    // Warm up into the active state.
    for (i, r, a) in samples.iter().take(200) {
        kf.step(&EkfMeasurement {
            inclination_rad: i,
            inclination_rate_rad_per_s: r,
            acceleration_m_per_s2: a,
            w_mod: &w,
            model_error_nm: &zero,
        });
    }
    let m = EkfModel::new(EkfParams::default().sagittal, 5e-5, 2.0).expect("params");
    let u = AxisInput::from_task_space(&w, Plane::Sagittal, &m.p).expect("input");
    let x = Vector5::new(m.equilibrium_z(&u, 0.0).expect("equilibrium"), 0.001, 0.0, 0.01, 5.0);
    let lp_params = LipmKalmanParams::default();
    let (f, g) = LipmAxisKf::transition(1e-3, (9.81f64 / 0.9).sqrt(), 60.0);
    let q = Matrix3::from_diagonal(&Vector3::from(lp_params.q_f));
    let r = Matrix2::from_diagonal(&Vector2::from(lp_params.r_f));
    let mut lkf = [LipmAxisKf::init(&Vector2::zeros(), &lp_params.r_f, 100.0); 2];

    let mut grp = c.benchmark_group("estimation");
    let mut k = 0usize;
    grp.bench_function("butterworth_xy", |b| {
        b.iter_custom(|n| {
            util::timed("bw", n, || {
                let (_, rate, _) = &samples[k & 1023];
                k += 1;
                black_box(lp.step(black_box(rate)));
            })
        })
    });
    let mut k = 0usize;
    let mut active = 0u64;
    grp.bench_function("ekf_xy", |b| {
        b.iter_custom(|n| {
            util::timed("ekf", n, || {
                let (i, r, a) = &samples[k & 1023];
                k += 1;
                let e = kf.step(black_box(&EkfMeasurement {
                    inclination_rad: i,
                    inclination_rate_rad_per_s: r,
                    acceleration_m_per_s2: a,
                    w_mod: &w,
                    model_error_nm: &zero,
                }));
                active += e.active as u64;
                black_box(e);
            })
        })
    });
    grp.bench_function("ekf_model_jacobian_one_axis", |b| {
        b.iter_custom(|n| {
            util::timed("jac", n, || {
                black_box(m.derivative_and_jacobian(black_box(&u), black_box(&x)));
            })
        })
    });
    let mut k = 0usize;
    grp.bench_function("lipm_kf_xy", |b| {
        b.iter_custom(|n| {
            util::timed("lipm", n, || {
                let (i, rr, _) = &samples[k & 1023];
                k += 1;
                for (ax, (p, v)) in lkf.iter_mut().zip([(i.x, rr.x), (i.y, rr.y)]) {
                    ax.predict(&f, &g, 0.0, &q);
                    black_box(ax.correct(&Vector2::new(p, v), &r));
                }
            })
        })
    });
    grp.finish();
    let base = util::mean_ns("bw");
    let ekf = util::mean_ns("ekf");
    println!("state estimation per 1 kHz tick (both directions):");
    println!("  Butterworth 10 Hz on φ̇x, φ̇y (baseline): {:.3} us", base / 1e3);
    println!(
        "  EKF (5.8)-(5.19) x and y, with guard: {:.3} us = {:.1}x the Butterworth (target <= 5 us: {})",
        ekf / 1e3,
        ekf / base,
        if ekf <= 5e3 { "met" } else { "NOT met" }
    );
    println!("    of which model + dual-number Jacobian, one direction: {:.3} us", util::mean_ns("jac") / 1e3);
    println!(
        "  LIPM Kalman predict/correct x and y (5.28)-(5.30), without odometry: {:.3} us = {:.1}x",
        util::mean_ns("lipm") / 1e3,
        util::mean_ns("lipm") / base
    );
    println!("  (EKF active in {active} of the timed ticks)");
}

criterion_group!(benches, bench);
criterion_main!(benches);
