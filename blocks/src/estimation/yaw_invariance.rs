//! Yaw invariance of the estimators: the whole input rotated by a yaw `ψ` about the planning
//! frame's origin (P-frame positions and vectors rotated, headings `+ψ`, body-frame IMU signals
//! unchanged) must give the same body-frame and heading-frame outputs and P-frame outputs
//! rotated by `ψ` (`global::yaw_support`).

use super::ekf::{EkfFilter, EkfMeasurement, EkfParams};
use crate::global::yaw_support::{YAWS, assert_close, assert_close_n, rot_v2, rotate_task_space_sample};
use crate::signals::TaskSpaceSample;
use nalgebra::{Vector2, Vector3};

const DT: f64 = 1e-3;

/// A walking-like `w_mod` at heading `heading` (P frame): the CoG sways over asymmetric feet,
/// the left foot ahead.
fn w_mod(t: f64, heading: f64) -> TaskSpaceSample {
    let mut w = TaskSpaceSample { valid: true, time_s: t, ..Default::default() };
    let (sx, cx) = (4.0 * t).sin_cos();
    w.pos.cog_m = Vector3::new(0.02 + 0.01 * sx, 0.03 * sx, 0.9);
    w.vel.cog_m = Vector3::new(0.04 * cx, 0.12 * cx, 0.0);
    w.acc.cog_m = Vector3::new(-0.16 * sx, -0.48 * sx, 0.0);
    w.pos.foot_rel_cog_m = [Vector3::new(-0.05, -0.1, -0.9) - Vector3::new(0.01 * sx, 0.03 * sx, 0.0), Vector3::new(0.08, 0.11, -0.9)];
    w.vel.foot_rel_cog_m = [-w.vel.cog_m, -w.vel.cog_m];
    w.acc.foot_rel_cog_m = [-w.acc.cog_m, -w.acc.cog_m];
    w.pos.foot_orient_rad = [Vector3::new(0.002, -0.003, 0.01), Vector3::new(-0.001, 0.004, -0.02)];
    w.pos.body_orient_rad = Vector3::new(0.001, -0.002, heading);
    w
}

/// `EkfFilter` (5.8)–(5.19) with the model-error input (5.26): `w_mod` and `ΔT` in P,
/// inclinations body-frame. Outputs: inclination, rate, `z`, `ż` invariant; `f̂_ext` in P.
#[test]
fn ekf_is_invariant_under_a_yaw_of_the_scene() {
    let params = EkfParams { model_error_compensation: true, settle_steps: 20, ..Default::default() };
    let run = |psi: f64| {
        let mut kf = EkfFilter::new(params.clone(), DT).unwrap_or_else(|e| panic!("{e}"));
        let mut out = Vec::new();
        for k in 0..600 {
            let t = k as f64 * DT;
            let w = rotate_task_space_sample(psi, &w_mod(t, 0.4));
            let incl = Vector2::new(0.01 * (3.0 * t).sin(), -0.006 * (5.0 * t).cos());
            let rate = Vector2::new(0.03 * (3.0 * t).cos(), 0.03 * (5.0 * t).sin());
            let acc = Vector3::new(0.1, -0.05, 9.81 + 0.2 * (4.0 * t).sin());
            let dt_nm = rot_v2(psi, &Vector2::new(1.5 * (2.0 * t).sin(), -2.0));
            let e = kf.step(&EkfMeasurement {
                inclination_rad: &incl,
                inclination_rate_rad_per_s: &rate,
                acceleration_m_per_s2: &acc,
                w_mod: &w,
                model_error_nm: &dt_nm,
            });
            out.push(e);
        }
        out
    };
    let base = run(0.0);
    assert!(base.last().is_some_and(|e| e.active && !e.fault), "the EKF runs: {:?}", base.last());
    for psi in YAWS {
        for (k, (a, b)) in base.iter().zip(run(psi)).enumerate() {
            let what = format!("ψ = {psi}, tick {k}");
            assert_eq!((a.active, a.fault), (b.active, b.fault), "{what}");
            assert_close_n(a.inclination_rad.as_slice(), b.inclination_rad.as_slice(), 1e-9, &format!("{what}: φ"));
            assert_close_n(a.inclination_rate_rad_per_s.as_slice(), b.inclination_rate_rad_per_s.as_slice(), 1e-9, &format!("{what}: φ̇"));
            assert_close_n(a.z_m.as_slice(), b.z_m.as_slice(), 1e-9, &format!("{what}: z"));
            assert_close_n(a.z_rate_m_per_s.as_slice(), b.z_rate_m_per_s.as_slice(), 1e-9, &format!("{what}: ż"));
            let f = rot_v2(psi, &a.external_force_n);
            assert_close_n(f.as_slice(), b.external_force_n.as_slice(), 1e-9, &format!("{what}: f_ext (P)"));
            assert_close(a.trace_p, b.trace_p, 1e-9, &format!("{what}: tr P"));
        }
    }
}
