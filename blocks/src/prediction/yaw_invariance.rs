//! Yaw invariance of the prediction (chapter 4): the planned motion rotated by `ψ` about the
//! planning frame's origin (`global::yaw_support`), the body-frame inclinations unchanged,
//! must give the same planar input in the step frame `T` (6.4.1) and the same prediction.

use super::input::{Plane, PredictionInput};
use super::params::ModelParams;
use super::predictor::{PredictionSummary, Predictor};
use crate::global::yaw_support::{YAWS, assert_close_n, rotate_motion, walking_motion};
use crate::signals::PlannedMotion;
use gaitflow_framework::testing::Harness;
use nalgebra::Vector2;

/// The motion's times moved so that it starts at `t0_s` (the harness clock starts at 0).
fn starting_at(m: &PlannedMotion, t0_s: f64) -> PlannedMotion {
    let d = m.t0_s - t0_s;
    let mut r = m.clone();
    r.t0_s -= d;
    for p in r.phases.iter_mut() {
        p.start_s -= d;
        p.end_s -= d;
    }
    r
}

/// `PredictionInput::fill_from` (the model input of (4.6)–(4.24) in `T`): every projected
/// sample of both planes equal.
#[test]
fn prediction_input_is_invariant_under_a_yaw_of_the_scene() {
    let m = walking_motion(0.2, 0.1);
    for plane in [Plane::Sagittal, Plane::Lateral] {
        let mut base = PredictionInput::with_capacity(1000);
        base.fill_from(&m, plane, m.t0_s + 0.31, 0.8, 1e-3, ModelParams::for_plane(plane).sole());
        for psi in YAWS {
            let mut r = PredictionInput::with_capacity(1000);
            r.fill_from(&rotate_motion(psi, &m), plane, m.t0_s + 0.31, 0.8, 1e-3, ModelParams::for_plane(plane).sole());
            assert_eq!(base.samples.len(), r.samples.len());
            for (i, (a, b)) in base.samples.iter().zip(&r.samples).enumerate() {
                let v = |s: &super::input::PlanarSample| {
                    let mut v = vec![s.t_id_nm, s.t_min_nm, s.t_max_nm, s.phi_d_rad, s.cbar_m, s.rho[0], s.rho[1]];
                    for k in [&s.body, &s.feet[0], &s.feet[1], &s.cog] {
                        v.extend([k.x, k.z, k.xd, k.zd, k.xdd, k.zdd]);
                    }
                    v
                };
                assert_close_n(&v(a), &v(b), 1e-9, &format!("{plane:?}, ψ = {psi}, sample {i}"));
                assert_eq!(a.contact, b.contact);
            }
        }
    }
}

fn summary_values(s: &PredictionSummary) -> Vec<f64> {
    vec![s.predicted_s, s.phi0_rad, s.phid0_rad_per_s, s.final_phi_rad, s.final_phid_rad_per_s, s.max_abs_phi_rad, s.time_to_fall_s]
}

/// The `Predictor` block (4.3.6) with the reduced, full and LIPM models in both planes, at
/// 50 Hz over the SS of a turning walk with a lean. Tolerance 1e-9 relative.
#[test]
fn predictor_is_invariant_under_a_yaw_of_the_scene() {
    let m = starting_at(&walking_motion(0.2, 0.1), 0.2);
    for params in ["(plane: Sagittal)", "(plane: Lateral)", "(plane: Sagittal, model: Full)", "(plane: Lateral, model: Lipm)"] {
        let run = |psi: f64| {
            let mut h = Harness::new::<Predictor>(params, 50);
            let motion = h.input::<PlannedMotion>("motion");
            let incl = h.input::<Vector2<f64>>("inclination_rad");
            let rate = h.input::<Vector2<f64>>("inclination_rate_rad_per_s");
            let out = h.output::<PredictionSummary>("prediction");
            h.set(&motion, rotate_motion(psi, &m));
            h.set(&incl, Vector2::new(-0.01, 0.006));
            h.set(&rate, Vector2::new(-0.1, 0.05));
            (0..45)
                .map(|_| {
                    h.step();
                    h.get(&out)
                })
                .collect::<Vec<_>>()
        };
        let base = run(0.0);
        assert!(base.iter().filter(|s| s.valid).count() > 30, "{params}: predictions ran");
        for psi in YAWS {
            for (k, (a, b)) in base.iter().zip(run(psi)).enumerate() {
                let what = format!("{params}, ψ = {psi}, call {k}");
                assert_eq!(
                    (a.valid, a.fell, a.cause, a.init_iterations, a.steps),
                    (b.valid, b.fell, b.cause, b.init_iterations, b.steps),
                    "{what}"
                );
                assert_close_n(&summary_values(a), &summary_values(&b), 1e-9, &what);
            }
        }
    }
}
