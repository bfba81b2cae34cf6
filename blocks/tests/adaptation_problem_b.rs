//! Problem B (thesis section 6.5.1): CoG trajectory optimisation with costates and the
//! conjugate gradient, on the reduced model (4.24) with the smooth saturation (4.45), the
//! walking-in-place planned motion, Table 6.3's weights.

mod prediction_support;

use gaitflow_blocks::adaptation::{CogOptimizer, CogParams};
use gaitflow_blocks::prediction::params::Saturation;
use gaitflow_blocks::prediction::{ModelParams, Plane, PredictionInput, ReducedModel, init_reduced};
use nalgebra::Vector4;

const DT: f64 = 0.004;
const HORIZON: f64 = 0.8;

fn setup(phi0: f64, phid0: f64) -> (ReducedModel, PredictionInput, Vector4<f64>) {
    let motion = prediction_support::walking_in_place();
    let mut p = ModelParams::for_plane(Plane::Sagittal);
    p.saturation = Saturation::Smooth { kappa_per_nm: 0.05 };
    let model = ReducedModel::new(p.clone()).unwrap();
    let mut input = PredictionInput::default();
    input.fill_from(&motion, Plane::Sagittal, motion.t0_s, HORIZON, DT, p.foot_length_m);
    let (x0, _) = init_reduced(&model, &input.samples[0], phi0, phid0);
    (model, input, x0)
}

/// The costate gradient is the exact gradient of the discretised cost (central differences
/// on a non-zero input, relative 1e-6).
#[test]
fn costate_gradient_equals_finite_differences() {
    let (model, input, x0) = setup(0.05, 0.1);
    let n = PredictionInput::grid_len(HORIZON, DT) - 1;
    let mut opt = CogOptimizer::new(CogParams::default(), DT, n);
    for (k, u) in opt.u.iter_mut().enumerate() {
        *u = 0.8 * (k as f64 * 0.05).sin();
    }
    let p = 0.1;
    opt.evaluate(&model, &input, &x0, p);
    let g = opt.gradient().to_vec();
    let u = opt.u.clone();
    let mut worst: f64 = 0.0;
    for k in [0, 1, 17, 60, 99, 150, 198, 199] {
        let h = 1e-6;
        let (mut up, mut um) = (u.clone(), u.clone());
        up[k] += h;
        um[k] -= h;
        let fd = (opt.cost(&model, &input, &x0, &up, p) - opt.cost(&model, &input, &x0, &um, p)) / (2.0 * h) / DT;
        let rel = (fd - g[k]).abs() / g[k].abs().max(1e-3);
        worst = worst.max(rel);
        assert!(rel < 1e-6, "k {k}: costate gradient {} vs central difference {fd}", g[k]);
    }
    println!("costate gradient vs central differences: worst relative error {worst:.2e}");
}

/// Section 6.5.1's example (Δφ = 0.15 rad, Δφ̇ = 0.35 rad/s, 0.8 s, Δt = 4 ms, Table 6.3),
/// Fig. 6.11: the conjugate gradient "reaches the optimum in about 6 iterations" and is
/// better than steepest descent except for the first iteration. Checked: within 1 % of its
/// converged cost in at most 8 iterations, below steepest descent from iteration 2 on. With
/// the input at its bound (|u| = 3 m/s² is active here) the iteration ends when the line
/// search finds no further decrease (measured: after 22 iterations, J_B = 2765.9); that is the
/// converged cost.
#[test]
fn conjugate_gradient_beats_steepest_descent_on_the_thesis_example() {
    let (model, input, x0) = setup(0.15, 0.35);
    let n = PredictionInput::grid_len(HORIZON, DT) - 1;
    let run = |conjugate: bool, iterations: usize| {
        let mut opt = CogOptimizer::new(CogParams { conjugate, max_iterations: iterations, ..CogParams::default() }, DT, n);
        let rep = opt.solve(&model, &input, &x0, None);
        (opt.costs.clone(), rep, opt.u.clone())
    };
    let (cg, rep_cg, u_cg) = run(true, 15);
    let (sd, rep_sd, _) = run(false, 15);
    let (converged, _, _) = run(true, 60);
    let j_inf = *converged.last().unwrap();
    println!(
        "p (6.47) = {:.4} m (thesis example: 0.255 m); converged cost {j_inf:.5} after {} iterations",
        rep_cg.p_m,
        converged.len() - 1
    );
    println!("iter  J_B conjugate gradient  J_B steepest descent");
    for k in 0..cg.len().max(sd.len()) {
        println!("{k:4}  {:22.6}  {:20.6}", cg.get(k).copied().unwrap_or(f64::NAN), sd.get(k).copied().unwrap_or(f64::NAN));
    }
    println!(
        "evaluations: CG {} SD {}; max |u| {:.3} m/s²",
        rep_cg.evaluations,
        rep_sd.evaluations,
        u_cg.iter().fold(0.0f64, |a, b| a.max(b.abs()))
    );
    let within = cg.iter().position(|j| (j - j_inf) <= 0.01 * j_inf.abs()).expect("CG converges");
    assert!(within <= 8, "CG needs {within} iterations to get within 1 % of {j_inf}");
    for k in 2..cg.len().min(sd.len()) {
        assert!(cg[k] < sd[k], "iteration {k}: CG {} not below SD {}", cg[k], sd[k]);
    }
    assert!(u_cg.iter().all(|u| u.abs() <= 3.0), "input bounds U");
    assert!(cg.windows(2).all(|w| w[1] <= w[0]), "monotone decrease (sufficient decrease line search)");
}
