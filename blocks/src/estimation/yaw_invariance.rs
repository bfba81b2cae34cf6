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

fn lola() -> crate::model::Model {
    crate::model::Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf"))
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Motor angles and rates of a generic, moving leg configuration and alternating foot loads.
fn encoders(gear: &crate::local::JointVector, t: f64) -> (crate::local::JointVector, crate::local::JointVector, [f64; 2]) {
    let mut th = crate::local::JointVector::zeros();
    let mut thd = crate::local::JointVector::zeros();
    for k in 0..24 {
        let (s, c) = (2.0 * t + k as f64).sin_cos();
        th[k] = gear[k] * 0.08 * s;
        thd[k] = gear[k] * 0.16 * c;
    }
    let fz = if ((t * 5.0) as u64).is_multiple_of(2) { [400.0, 190.0] } else { [150.0, 440.0] };
    (th, thd, fz)
}

/// Leg odometry (5.33)–(5.34) at the planned heading: world-aligned results rotate with `ψ`
/// (about the odometry origin, the first stance sole), heading-frame ones do not.
#[test]
fn leg_odometry_rotates_with_the_planned_heading() {
    use super::kinematics::LegOdometry;
    let run = |psi: f64| {
        let mut odo = LegOdometry::new(lola()).unwrap_or_else(|e| panic!("{e}"));
        let gear = *odo.gear_ratios();
        (0..120)
            .map(|k| {
                let t = k as f64 * 5e-3;
                let (th, thd, fz) = encoders(&gear, t);
                let incl = Vector2::new(0.02 * (3.0 * t).sin(), -0.01);
                let rate = Vector2::new(0.06 * (3.0 * t).cos(), 0.02);
                odo.update_at_heading(&th, &thd, &incl, &rate, fz, psi + 0.1 * t, 0.1).unwrap_or_else(|| panic!("odometry at {t}"))
            })
            .collect::<Vec<_>>()
    };
    let base = run(0.0);
    assert!(base.iter().any(|o| o.stance == 0) && base.iter().any(|o| o.stance == 1), "stance switches");
    for psi in YAWS {
        for (k, (a, b)) in base.iter().zip(run(psi)).enumerate() {
            let what = format!("ψ = {psi}, update {k}");
            let r = |v: &Vector3<f64>| crate::global::yaw_support::rot_v3(psi, v);
            assert_eq!(a.stance, b.stance, "{what}");
            for i in 0..2 {
                assert_close_n(r(&a.soles_m[i]).as_slice(), b.soles_m[i].as_slice(), 1e-9, &format!("{what}: sole {i}"));
            }
            assert_close_n(r(&a.cog_m).as_slice(), b.cog_m.as_slice(), 1e-9, &format!("{what}: cog"));
            assert_close_n(r(&a.cog_velocity_m_per_s).as_slice(), b.cog_velocity_m_per_s.as_slice(), 1e-9, &format!("{what}: cog vel"));
            assert_close_n(r(&a.cog_upright_m).as_slice(), b.cog_upright_m.as_slice(), 1e-9, &format!("{what}: cog upright"));
            assert_close_n(a.cog_t_m.as_slice(), b.cog_t_m.as_slice(), 1e-12, &format!("{what}: r_T"));
            assert_close_n(a.dcog_dphi_m.as_slice(), b.dcog_dphi_m.as_slice(), 1e-12, &format!("{what}: ∂c/∂φ"));
        }
    }
}

/// The heading rate's part of (5.34): the world CoG velocity is the derivative of the world CoG
/// when the heading turns (central difference of two odometry updates).
#[test]
fn leg_odometry_velocity_includes_the_heading_rate() {
    use super::kinematics::LegOdometry;
    let mut odo = LegOdometry::new(lola()).unwrap_or_else(|e| panic!("{e}"));
    let gear = *odo.gear_ratios();
    let (th, _, fz) = encoders(&gear, 0.3);
    let incl = Vector2::new(0.02, -0.01);
    let zero = crate::local::JointVector::zeros();
    let at = |odo: &mut LegOdometry, psi: f64| odo.update_at_heading(&th, &zero, &incl, &Vector2::zeros(), fz, psi, 0.5).map(|o| o.cog_m);
    let h = 1e-6;
    let (a, b) = (at(&mut odo, 1.0 - h), at(&mut odo, 1.0 + h));
    let v = odo.update_at_heading(&th, &zero, &incl, &Vector2::zeros(), fz, 1.0, 0.5).map(|o| o.cog_velocity_m_per_s);
    let (Some(a), Some(b), Some(v)) = (a, b, v) else { panic!("odometry failed") };
    let fd = (b - a) / (2.0 * h) * 0.5;
    assert_close_n(v.as_slice(), fd.as_slice(), 1e-6, "ψ̇ e_z × r");
    assert!(v.norm() > 1e-3, "a turning robot's CoG moves: {v:?}");
}

/// (5.31)–(5.32) in any horizontal axes: rotated wrenches and sole points give the rotated ZMP.
#[test]
fn zmp_from_wrenches_rotates_with_the_scene() {
    use super::zmp::zmp_from_wrenches;
    use crate::global::yaw_support::rot_v3;
    use crate::local::FootWrenches;
    let feet = FootWrenches {
        force_n: [Vector3::new(12.0, -5.0, 310.0), Vector3::new(-3.0, 8.0, 240.0)],
        torque_nm: [Vector3::new(4.0, -9.0, 0.5), Vector3::new(-2.5, 6.0, -0.3)],
    };
    let soles = [Vector3::new(0.05, -0.1, 0.0), Vector3::new(-0.12, 0.11, 0.01)];
    let base = zmp_from_wrenches(&feet, &soles, 0.0, 50.0).unwrap_or_else(|| panic!("zmp"));
    for psi in YAWS {
        let rf = FootWrenches { force_n: feet.force_n.map(|v| rot_v3(psi, &v)), torque_nm: feet.torque_nm.map(|v| rot_v3(psi, &v)) };
        let z = zmp_from_wrenches(&rf, &soles.map(|v| rot_v3(psi, &v)), 0.0, 50.0).unwrap_or_else(|| panic!("zmp"));
        assert_close_n(rot_v2(psi, &base).as_slice(), z.as_slice(), 1e-12, &format!("ψ = {psi}: ZMP"));
    }
}

/// The LIPM Kalman filter (5.28)–(5.34) at the planned heading: world-axis CoG and ZMP rotated
/// by `ψ`, body-frame inclinations unchanged → the same inclination estimate, the rotated CoG
/// and force.
#[test]
fn lipm_kalman_is_invariant_under_a_yaw_of_the_scene() {
    use super::kinematics::OdometrySample;
    use super::lipm_kf::{LipmKalmanFilter, LipmKalmanParams};
    use crate::global::yaw_support::rot_v3;
    let run = |psi: f64| {
        let p = LipmKalmanParams { settle_steps: 10, ..Default::default() };
        let mut kf = LipmKalmanFilter::new(p, DT, 60.0).unwrap_or_else(|e| panic!("{e}"));
        (0..400)
            .map(|k| {
                let t = k as f64 * DT;
                let (s, c) = (3.0 * t).sin_cos();
                let cog = Vector3::new(0.02 + 0.01 * s, 0.04 * s, 0.9);
                let o = OdometrySample {
                    soles_m: [Vector3::new(0.0, -0.1, 0.0), Vector3::new(0.05, 0.1, 0.0)].map(|v| rot_v3(psi, &v)),
                    cog_m: rot_v3(psi, &cog),
                    cog_velocity_m_per_s: rot_v3(psi, &Vector3::new(0.03 * c + 0.01, 0.12 * c, 0.0)),
                    cog_t_m: Vector3::new(0.01, 0.1, 0.9),
                    cog_t_velocity_m_per_s: Vector3::zeros(),
                    cog_upright_m: rot_v3(psi, &(cog + Vector3::new(0.015, 0.0, 0.0))),
                    dcog_dphi_m: Vector2::new(-0.9, -0.85),
                    stance: 0,
                };
                let zmp = rot_v2(psi, &Vector2::new(0.01 + 0.012 * s, 0.05 * s));
                let incl = Vector2::new(0.01 * s, -0.004 * c);
                let rate = Vector2::new(0.03 * c, 0.012 * s);
                kf.step_at_heading(&incl, &rate, Some(&o), Some(zmp), true, psi + 0.3)
            })
            .collect::<Vec<_>>()
    };
    let base = run(0.0);
    assert!(base.last().is_some_and(|e| e.active && !e.fault), "the filter runs: {:?}", base.last());
    for psi in YAWS {
        for (k, (a, b)) in base.iter().zip(run(psi)).enumerate() {
            let what = format!("ψ = {psi}, tick {k}");
            assert_eq!((a.active, a.fault), (b.active, b.fault), "{what}");
            assert_close_n(a.inclination_rad.as_slice(), b.inclination_rad.as_slice(), 1e-9, &format!("{what}: φ"));
            assert_close_n(a.inclination_rate_rad_per_s.as_slice(), b.inclination_rate_rad_per_s.as_slice(), 1e-9, &format!("{what}: φ̇"));
            assert_close_n(rot_v2(psi, &a.cog_m).as_slice(), b.cog_m.as_slice(), 1e-9, &format!("{what}: cog"));
            assert_close_n(rot_v2(psi, &a.external_force_n).as_slice(), b.external_force_n.as_slice(), 1e-9, &format!("{what}: f_ext"));
        }
    }
}

/// `ModelErrorCompensation` (5.24)–(5.27): the planned momentum of `w_mod` (P) and the moment
/// error against `λ_d` (P) rotate with the scene (the joint targets are body-relative).
/// Tolerance of `L_G` and `ΔT` 1e-4 relative: `PlannedMomentum` takes the base angular
/// velocity from a central difference of rotations 2·10⁻⁵ s apart (`scaled_axis` of a
/// near-identity rotation), whose rounding depends on the heading (measured 7e-6).
#[test]
fn model_error_rotates_with_the_scene() {
    use super::model_error::{PlannedMomentum, model_error};
    use crate::global::yaw_support::rot_v3;
    use crate::signals::ContactWrench;
    let mut mom = PlannedMomentum::new(lola());
    let mut q = crate::local::JointVector::zeros();
    let mut qd = crate::local::JointVector::zeros();
    for k in 0..24 {
        q[k] = 0.1 * (k as f64).sin();
        qd[k] = 0.3 * (2.0 * k as f64).cos();
    }
    let mut w = w_mod(0.1, 0.4);
    w.vel.body_orient_rad = Vector3::new(0.02, -0.01, 0.1);
    let ideal = ContactWrench {
        force_n: Vector3::new(3.0, -2.0, 590.0),
        torque_nm: Vector3::new(1.5, -4.0, 0.2),
        point_m: Vector3::new(0.03, 0.02, 0.0),
    };
    let base = mom.compute(&q, &qd, &w).unwrap_or_else(|| panic!("momentum"));
    let acc = Vector3::new(0.2, -0.1, 0.05);
    let e0 = model_error(60.0, 9.81, &base.cog_m, &acc, &base.angular_momentum_nms, &ideal);
    assert!(base.angular_momentum_nms.norm() > 1e-3, "{base:?}");
    for psi in YAWS {
        let r = |v: &Vector3<f64>| rot_v3(psi, v);
        let m = mom.compute(&q, &qd, &rotate_task_space_sample(psi, &w)).unwrap_or_else(|| panic!("momentum"));
        let what = format!("ψ = {psi}");
        assert_close_n(r(&base.cog_m).as_slice(), m.cog_m.as_slice(), 1e-9, &format!("{what}: CoG"));
        assert_close_n(r(&base.angular_momentum_nms).as_slice(), m.angular_momentum_nms.as_slice(), 1e-4, &format!("{what}: L_G"));
        let ri = ContactWrench { force_n: r(&ideal.force_n), torque_nm: r(&ideal.torque_nm), point_m: r(&ideal.point_m) };
        let e = model_error(60.0, 9.81, &m.cog_m, &r(&acc), &m.angular_momentum_nms, &ri);
        assert_close_n(rot_v2(psi, &e0.model_error_nm).as_slice(), e.model_error_nm.as_slice(), 1e-4, &format!("{what}: ΔT"));
    }
}
