//! The `Butterworth` ("Simple", thesis section 5.5.2) and `PassThrough` estimators:
//! coefficients against 40-digit reference values, the transposed direct form II against an
//! independent direct form I, the −3 dB point at the cutoff, NaN handling, and no allocation
//! per step.
//!
//! Formula (bilinear transform prewarped to f_c, = SciPy `butter(2, fc, fs=fs)`):
//!   K = tan(π f_c / f_s),  D = 1 + √2 K + K²
//!   b = K²/D · [1, 2, 1],  a = [1, 2 (K² − 1)/D, (1 − √2 K + K²)/D]
//!
//! Reference values: Python's `decimal` module at 50 significant digits, with π from Machin's
//! formula and tan from the sin/cos Taylor series (no SciPy, no floats):
//!
//! ```text
//! python3 - <<'PY'
//! from decimal import Decimal as D, getcontext
//! getcontext().prec = 50
//! def atan_inv(x):
//!     x = D(x); s = D(0); t = 1/x; n = 1; sign = 1
//!     while t/n > D(10)**-60: s += sign*t/n; t /= x*x; n += 2; sign = -sign
//!     return s
//! pi = 16*atan_inv(5) - 4*atan_inv(239)
//! def sincos(x):
//!     s = c = D(0); t = D(1); n = 0
//!     while n < 3 or abs(t) > D(10)**-60:
//!         if n % 2 == 0: c += t*(-1)**(n//2)
//!         else: s += t*(-1)**(n//2)
//!         n += 1; t = t*x/n
//!     return s, c
//! for fc in (10, 50):
//!     s, c = sincos(pi*fc/1000); K = s/c; r2 = D(2).sqrt(); den = 1 + r2*K + K*K
//!     print(fc, K*K/den, 2*(K*K-1)/den, (1 - r2*K + K*K)/den)
//! PY
//! ```

use gaitflow_blocks::estimation::butterworth::{Butterworth2, butter2_coefficients};
use gaitflow_blocks::estimation::{Butterworth, PassThrough};
use gaitflow_framework::testing::Harness;
use nalgebra::Vector2;
mod common;

#[global_allocator]
static A: common::Counting = common::Counting;

/// (f_c, b0, a1, a2) at f_s = 1000 Hz, 50 digits (module doc), rounded to 25 here (more
/// digits than an f64 holds, on purpose: the literal is the reference, rounded once).
#[allow(clippy::excessive_precision)]
const REFERENCE: [(f64, f64, f64, f64); 2] = [
    (10.0, 0.000_944_691_843_840_150_826_179_6, -1.911_197_067_426_073_348_075_838, 0.914_975_834_801_433_951_380_556_2),
    (50.0, 0.020_083_365_564_211_238_951_532_46, -1.561_018_075_800_718_035_881_004, 0.641_351_538_057_562_991_687_134_1),
];

#[test]
fn coefficients_match_the_40_digit_reference() {
    for (fc, b0, a1, a2) in REFERENCE {
        let (b, a) = butter2_coefficients(fc, 1000.0).unwrap();
        println!("f_c = {fc} Hz, f_s = 1000 Hz: b = {b:?}, a = {a:?}");
        println!(
            "  vs reference: |Δb0| = {:.1e}, |Δb1| = {:.1e}, |Δa1| = {:.1e}, |Δa2| = {:.1e}",
            (b[0] - b0).abs(),
            (b[1] - 2.0 * b0).abs(),
            (a[1] - a1).abs(),
            (a[2] - a2).abs()
        );
        assert_eq!(a[0], 1.0);
        assert!((b[0] - b0).abs() < 1e-15 && (b[2] - b0).abs() < 1e-15 && (b[1] - 2.0 * b0).abs() < 1e-15, "{b:?}");
        assert!((a[1] - a1).abs() < 1e-14 && (a[2] - a2).abs() < 1e-14, "{a:?}");
        // Unit DC gain: Σb = 1 + a1 + a2.
        assert!((b.iter().sum::<f64>() - a.iter().sum::<f64>()).abs() < 1e-15);
    }
    assert!(butter2_coefficients(500.0, 1000.0).is_err());
    assert!(butter2_coefficients(0.0, 1000.0).is_err());
    assert!(butter2_coefficients(f64::NAN, 1000.0).is_err());
}

#[test]
fn minus_3_db_at_the_cutoff_thanks_to_prewarping() {
    let (b, a) = butter2_coefficients(10.0, 1000.0).unwrap();
    let gain = |f: f64| {
        let w = 2.0 * std::f64::consts::PI * f / 1000.0;
        let z = |c: &[f64; 3]| {
            let re = c[0] + c[1] * w.cos() + c[2] * (2.0 * w).cos();
            let im = -c[1] * w.sin() - c[2] * (2.0 * w).sin();
            (re * re + im * im).sqrt()
        };
        z(&b) / z(&a)
    };
    println!("|H| at 0 Hz {:.15}, 10 Hz {:.15} (1/√2 = {:.15}), 100 Hz {:.3e}", gain(0.0), gain(10.0), 0.5f64.sqrt(), gain(100.0));
    assert!((gain(0.0) - 1.0).abs() < 1e-12);
    assert!((gain(10.0) - 0.5f64.sqrt()).abs() < 1e-12);
    // 2nd order: −40 dB/decade far above the cutoff (≈ 1/100 a decade above).
    assert!(gain(100.0) < 0.011 && gain(100.0) > 0.008);
}

/// The fixed test input: steps, a chirp and a deterministic pseudo-random part.
fn input(n: usize) -> Vec<f64> {
    let mut s: u64 = 12345;
    (0..n)
        .map(|k| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let r = ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5;
            let t = k as f64 * 1e-3;
            let step = if k >= 100 { 1.0 } else { 0.0 } - if k >= 2500 { 3.0 } else { 0.0 };
            step + 0.5 * (2.0 * std::f64::consts::PI * (1.0 + 20.0 * t) * t).sin() + 0.2 * r
        })
        .collect()
}

#[test]
fn transposed_direct_form_ii_equals_direct_form_i() {
    let (b, a) = butter2_coefficients(10.0, 1000.0).unwrap();
    let x = input(5000);
    let mut f = Butterworth2::from_coefficients(b, a);
    // Independent direct form I, zero initial conditions.
    let (mut x1, mut x2, mut y1, mut y2) = (0.0, 0.0, 0.0, 0.0);
    let mut worst: f64 = 0.0;
    for &xk in &x {
        let yk = b[0] * xk + b[1] * x1 + b[2] * x2 - a[1] * y1 - a[2] * y2;
        (x2, x1, y2, y1) = (x1, xk, y1, yk);
        worst = worst.max((f.step_raw(xk) - yk).abs());
    }
    println!("TDF-II vs DF-I over 5000 samples: max |Δy| = {worst:.3e}");
    assert!(worst < 1e-12, "{worst:e}");
}

#[test]
fn first_sample_initialises_the_steady_state_and_nan_is_held() {
    let mut f = Butterworth2::new(10.0, 1000.0).unwrap();
    assert_eq!(f.step(0.3), Some(0.3));
    for _ in 0..100 {
        let y = f.step(0.3).unwrap();
        assert!((y - 0.3).abs() < 1e-14, "{y}");
    }
    assert_eq!(f.step(f64::NAN), None);
    assert!((f.last() - 0.3).abs() < 1e-14);
    assert!((f.step(0.3).unwrap() - 0.3).abs() < 1e-14, "the state is untouched by the NaN");
}

#[test]
fn butterworth_block_filters_rates_passes_inclination_and_holds_on_nan() {
    let mut h = Harness::new::<Butterworth>("()", 1000);
    let (ii, ir) = (h.input::<Vector2<f64>>("inclination_rad"), h.input::<Vector2<f64>>("inclination_rate_rad_per_s"));
    let (oi, or, of) = (
        h.output::<Vector2<f64>>("estimated_inclination_rad"),
        h.output::<Vector2<f64>>("estimated_inclination_rate_rad_per_s"),
        h.output::<bool>("fault"),
    );
    let x = input(2000);
    let (b, a) = butter2_coefficients(10.0, 1000.0).unwrap();
    let mut reference = Butterworth2::from_coefficients(b, a);
    reference.reset_to(x[0]);
    for (k, &xk) in x.iter().enumerate() {
        h.set(&ii, Vector2::new(0.01 * xk, -0.02));
        h.set(&ir, Vector2::new(xk, -xk));
        h.step();
        let r = if k == 0 { xk } else { reference.step_raw(xk) };
        let y = h.get(&or);
        assert!((y.x - r).abs() < 1e-15 && (y.y + r).abs() < 1e-15, "tick {k}: {y} vs {r}");
        assert_eq!(h.get(&oi), Vector2::new(0.01 * xk, -0.02));
        assert!(!h.get(&of));
    }
    let held = h.get(&or);
    h.set(&ir, Vector2::new(f64::NAN, 1.0));
    h.set(&ii, Vector2::new(f64::INFINITY, 0.0));
    h.step();
    assert!(h.get(&of));
    assert_eq!(h.get(&or).x, held.x, "NaN channel held");
    assert!(h.get(&or).iter().all(|v| v.is_finite()) && h.get(&oi).iter().all(|v| v.is_finite()));
    let before = common::allocations();
    h.set(&ir, Vector2::new(0.1, 0.2));
    h.set(&ii, Vector2::new(0.0, 0.0));
    h.step_n(500);
    assert_eq!(common::allocations(), before, "allocations in Butterworth::step");
    assert!(!h.get(&of));
    assert!(Harness::try_new::<Butterworth>("(order: 4)", 1000).is_err());
    assert!(Harness::try_new::<Butterworth>("(cutoff_hz: 600.0)", 1000).is_err());
}

#[test]
fn passthrough_is_the_identity_and_holds_on_nan() {
    let mut h = Harness::new::<PassThrough>("()", 1000);
    let (ii, ir) = (h.input::<Vector2<f64>>("inclination_rad"), h.input::<Vector2<f64>>("inclination_rate_rad_per_s"));
    let (oi, or, of) = (
        h.output::<Vector2<f64>>("estimated_inclination_rad"),
        h.output::<Vector2<f64>>("estimated_inclination_rate_rad_per_s"),
        h.output::<bool>("fault"),
    );
    h.set(&ii, Vector2::new(0.1, -0.2));
    h.set(&ir, Vector2::new(1.5, 2.5));
    h.step();
    assert_eq!((h.get(&oi), h.get(&or), h.get(&of)), (Vector2::new(0.1, -0.2), Vector2::new(1.5, 2.5), false));
    h.set(&ir, Vector2::new(f64::NAN, 0.0));
    h.step();
    assert_eq!((h.get(&oi), h.get(&or), h.get(&of)), (Vector2::new(0.1, -0.2), Vector2::new(1.5, 2.5), true));
    let before = common::allocations();
    h.step_n(100);
    assert_eq!(common::allocations(), before);
}
