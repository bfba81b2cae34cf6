//! Sampling the planned motion onto the prediction grid (thesis 6.4.1; for speed:
//! the sampling cost more than a prediction). `PlannedMotion::local_samples` (one pass: the
//! planning-frame rotation once, the quintic coefficients once per segment of the motion's
//! grid) and `PredictionInput::fill_from` built on it are compared with the per-sample
//! reference `PlannedMotion::local_sample_at` / `PredictionInput::fill_from_reference`.
//!
//! What each test compares with:
//! - `local_samples_equal_local_sample_at`: every field of every sample and the `Lookup` case,
//!   on walking motions (in place and forward, yaw and origin shifted), grids of 1, 3 and 5 ms
//!   starting before, on, between and after the motion's grid points and running past its end:
//!   bitwise equal (the same operations), flags equal.
//! - `fill_from_equals_the_reference`: the same for the projected `PlanarSample`s of both
//!   planes and `beyond_motion`: bitwise equal.
//! - `fill_from_allocates_nothing`: after the first fill.
//!
//! `cargo test -p gaitflow-blocks --test prediction_sampling -- --nocapture` prints counts.

mod common;
mod prediction_support;

use common::allocations;
use gaitflow_blocks::prediction::{ModelParams, PlanarSample, Plane, PredictionInput};
use gaitflow_blocks::signals::{MotionSample, PlannedMotion, StepKind};

#[global_allocator]
static A: common::Counting = common::Counting;

/// All numbers of a sample, in a fixed order.
fn motion_fields(s: &MotionSample) -> Vec<f64> {
    let mut v = Vec::new();
    for k in [&s.cog, &s.body, &s.feet[0], &s.feet[1]] {
        v.extend(k.p.iter().chain(k.v.iter()).chain(k.a.iter()));
    }
    for k in [&s.feet_yaw[0], &s.feet_yaw[1], &s.body_yaw] {
        v.extend([k.p, k.v, k.a]);
    }
    v.extend(s.zmp_m.iter().chain(s.force_n.iter()).chain(s.t_id_nm.iter()).chain(s.inclination_d_rad.iter()));
    v.extend(s.rho);
    v
}

fn planar_fields(s: &PlanarSample) -> Vec<f64> {
    let mut v = Vec::new();
    for k in [&s.body, &s.feet[0], &s.feet[1], &s.cog] {
        v.extend([k.x, k.z, k.xd, k.zd, k.xdd, k.zdd]);
    }
    v.extend([s.rho[0], s.rho[1], s.t_id_nm, s.t_min_nm, s.t_max_nm, s.phi_d_rad, s.cbar_m]);
    v
}

/// Asserts every field bitwise equal; `(values compared, values bitwise equal)` (equal).
fn compare(a: &[Vec<f64>], b: &[Vec<f64>], label: &str) -> (usize, usize) {
    assert_eq!(a.len(), b.len(), "{label}: lengths");
    let (mut count, mut bitwise) = (0, 0);
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(x.len(), y.len());
        for (f, (p, q)) in x.iter().zip(y).enumerate() {
            assert!(p.to_bits() == q.to_bits(), "{label}: sample {k} field {f}: {p} vs {q}");
            count += 1;
            bitwise += usize::from(p.to_bits() == q.to_bits());
        }
    }
    (count, bitwise)
}

/// Walking in place, walking forward, and walking forward with the planning frame's origin
/// moved and turned (so that the rotation into `T` is not the identity).
fn motions() -> Vec<(String, PlannedMotion)> {
    let mut out = vec![("in place".to_string(), prediction_support::walking_in_place())];
    let fwd: Vec<PlannedMotion> =
        prediction_support::walking_motions(0.2, 4.0).into_iter().filter(|(k, _)| *k == StepKind::Walk).map(|(_, m)| m).collect();
    assert!(fwd.len() >= 3, "{} forward steps", fwd.len());
    out.push(("forward".to_string(), fwd[2].clone()));
    let mut turned = fwd[2].clone();
    turned.origin.x_m += 0.37;
    turned.origin.y_m -= 0.21;
    turned.origin.yaw_rad += 0.6;
    out.push(("forward, turned origin".to_string(), turned));
    out
}

/// `(start, horizon, step, label)` of the grids sampled on `m`.
fn grids(m: &PlannedMotion) -> Vec<(f64, f64, f64, &'static str)> {
    let end = m.t0_s + m.dt_s * (m.samples.len() - 1) as f64;
    vec![
        (m.t0_s, 0.8, 3e-3, "3 ms from the start"),
        (m.t0_s, 0.8, 1e-3, "1 ms from the start"),
        (m.t0_s, 0.8, m.dt_s, "on the motion's grid"),
        (m.t0_s + 0.4 * m.dt_s, 0.8, 3e-3, "between grid points"),
        (m.t0_s + 0.1234, 0.8, 3e-3, "later"),
        (m.t0_s - 0.02, 0.8, 3e-3, "before the start"),
        (end - 0.3, 0.8, 3e-3, "past the end"),
        (end, 0.1, 1e-3, "at the end"),
    ]
}

#[test]
fn local_samples_equal_local_sample_at() {
    let (mut count, mut bitwise, mut runs) = (0, 0, 0);
    for (name, m) in motions() {
        for (t0, horizon, dt, what) in grids(&m) {
            let n = PredictionInput::grid_len(horizon, dt);
            let label = format!("{name}, {what}");
            let mut fast = Vec::new();
            let mut lookups = Vec::new();
            m.local_samples(t0, dt, n, |i, s, l| {
                assert_eq!(i, fast.len());
                fast.push(*s);
                lookups.push(l);
            });
            let reference: Vec<_> = (0..n).map(|i| m.local_sample_at(t0 + i as f64 * dt)).collect();
            for (k, ((a, la), (b, lb))) in fast.iter().zip(&lookups).zip(&reference).enumerate() {
                assert_eq!(la, lb, "{label}: lookup of sample {k}");
                assert_eq!(a.contact, b.contact, "{label}: contact of sample {k}");
            }
            let (c, b) = compare(
                &fast.iter().map(motion_fields).collect::<Vec<_>>(),
                &reference.iter().map(|(s, _)| motion_fields(s)).collect::<Vec<_>>(),
                &label,
            );
            count += c;
            bitwise += b;
            runs += 1;
        }
    }
    println!("local_samples vs local_sample_at: {runs} grids, {count} values, {bitwise} bitwise equal");
}

#[test]
fn fill_from_equals_the_reference() {
    let (mut count, mut bitwise, mut runs) = (0, 0, 0);
    let (mut fast, mut reference) = (PredictionInput::default(), PredictionInput::default());
    for (name, m) in motions() {
        for (t0, horizon, dt, what) in grids(&m) {
            for plane in [Plane::Sagittal, Plane::Lateral] {
                let label = format!("{name}, {what}, {plane:?}");
                let l = ModelParams::for_plane(plane).sole();
                fast.fill_from(&m, plane, t0, horizon, dt, l);
                reference.fill_from_reference(&m, plane, t0, horizon, dt, l);
                assert_eq!(fast.beyond_motion, reference.beyond_motion, "{label}: beyond_motion");
                assert_eq!((fast.t0_s, fast.dt_s), (reference.t0_s, reference.dt_s), "{label}: grid");
                for (k, (a, b)) in fast.samples.iter().zip(&reference.samples).enumerate() {
                    assert_eq!(a.contact, b.contact, "{label}: contact of sample {k}");
                }
                let (c, b) = compare(
                    &fast.samples.iter().map(planar_fields).collect::<Vec<_>>(),
                    &reference.samples.iter().map(planar_fields).collect::<Vec<_>>(),
                    &label,
                );
                count += c;
                bitwise += b;
                runs += 1;
            }
        }
    }
    println!("fill_from vs fill_from_reference: {runs} fills, {count} values, {bitwise} bitwise equal");
}

#[test]
fn fill_from_allocates_nothing() {
    let m = prediction_support::walking_in_place();
    let mut input = PredictionInput::with_capacity(PredictionInput::grid_len(0.8, 1e-3));
    input.fill_from(&m, Plane::Sagittal, m.t0_s, 0.8, 1e-3, ModelParams::default().sole());
    let before = allocations();
    let mut sum = 0.0;
    for plane in [Plane::Sagittal, Plane::Lateral] {
        for dt in [1e-3, 3e-3] {
            input.fill_from(&m, plane, m.t0_s + 0.05, 0.8, dt, ModelParams::default().sole());
            sum += input.samples.iter().map(|s| s.body.x).sum::<f64>();
        }
    }
    assert_eq!(allocations() - before, 0, "checksum {sum}");
}
