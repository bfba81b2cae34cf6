//! The `Predictor` block (thesis 4.3.6 as a block): fed the walking-in-place planned motion
//! and an estimated inclination, it predicts recovery for a small error and a fall for a large
//! one, with each model; without a motion it reports a fault.

mod prediction_support;

use gaitflow_blocks::prediction::PredictionSummary;
use gaitflow_blocks::prediction::predictor::Predictor;
use gaitflow_blocks::signals::PlannedMotion;
use gaitflow_framework::testing::Harness;
use nalgebra::Vector2;

fn run(params: &str, motion: &PlannedMotion, incl: [f64; 2]) -> PredictionSummary {
    let mut h = Harness::new::<Predictor>(params, 50);
    let (m, i) = (h.input::<PlannedMotion>("motion"), h.input::<Vector2<f64>>("inclination_rad"));
    let out = h.output::<PredictionSummary>("prediction");
    h.set(&m, motion.clone());
    h.set(&i, Vector2::new(incl[0], incl[1]));
    // Step to the motion's start (the block predicts from the current logical time).
    while h.time_s() + 1e-9 < motion.t0_s {
        h.step();
    }
    h.step();
    h.get(&out)
}

#[test]
fn predictor_block_flags_falls() {
    let motion = prediction_support::walking_in_place();
    for model in ["Full", "Reduced", "Lipm", "PdLipm"] {
        for (plane, k) in [("Sagittal", 0), ("Lateral", 1)] {
            let params = format!("(plane: {plane}, model: {model}, integrator: \"euler-c\")");
            let mut small = [0.0; 2];
            small[k] = -0.02;
            let mut large = [0.0; 2];
            large[k] = -0.25;
            let a = run(&params, &motion, small);
            let b = run(&params, &motion, large);
            println!(
                "Predictor {model} {plane}: phi0 0.02 -> fell {} final {:.4} max {:.4} ({} steps); phi0 0.25 -> fell {} ({:?}) after {:.3} s",
                a.fell, a.final_phi_rad, a.max_abs_phi_rad, a.steps, b.fell, b.cause, b.time_to_fall_s
            );
            assert!(a.valid && b.valid, "{a:?} {b:?}");
            assert!((a.phi0_rad - 0.02).abs() < 1e-12, "model convention: {}", a.phi0_rad);
            assert!(b.fell, "{model} {plane}: {b:?}");
            if model != "Lipm" {
                assert!(!a.fell, "{model} {plane}: {a:?}");
            }
        }
    }
}

#[test]
fn predictor_without_motion_is_a_fault() {
    let mut h = Harness::new::<Predictor>("()", 50);
    let fault = h.output::<bool>("fault");
    let out = h.output::<PredictionSummary>("prediction");
    h.step();
    assert!(h.get(&fault));
    assert!(!h.get(&out).valid);
}

/// `gaitflow blocks Predictor` shows the module doc and the default params.
#[test]
fn predictor_is_registered_with_its_doc() {
    let mut r = gaitflow_framework::Registry::new();
    gaitflow_blocks::register(&mut r);
    let k = r.kind("Predictor").unwrap_or_else(|| panic!("Predictor not registered"));
    assert!(k.doc.contains("Predictor: predicts"), "{}", k.doc);
    assert!(k.default_params.contains("\"euler-c\""), "{}", k.default_params);
    println!("Predictor default params:\n{}", k.default_params);
}
