//! Algorithm 3 (thesis section 6.5.2): the scalar example (6.69)–(6.76) with Table 6.4's values
//! (Fig. 6.14), and Algorithm 3 applied to Problem B (section 6.5.3, Fig. 6.15/6.16) on the
//! section 6.5.1 example.

mod prediction_support;

use gaitflow_blocks::adaptation::cog_param::iterations_to;
use gaitflow_blocks::adaptation::{CogOptimizer, CogParams, ParamUpdate, ScalarExample};
use gaitflow_blocks::prediction::params::Saturation;
use gaitflow_blocks::prediction::{ModelParams, Plane, PredictionInput, ReducedModel, init_reduced};

/// (6.74)–(6.76) with Table 6.4 (`s_p = 1`, `s_x = 0.5`, `r = 0.5`, `T = 1`, `x₀ = −1`):
/// `p* = 0.2`, `u* = 0.4`, `x*(T) = −0.4`. Fig. 6.14: with the fixed step `α = 0.15` both the
/// gradient and the conjugate-gradient variant converge to it, the latter faster (30
/// iterations shown). Checked: both reach an error below 1e-4 (within 200 iterations), CG
/// needs fewer iterations for 1e-2, 1e-3 and 1e-4, and after the thesis's 30 iterations CG is
/// within 1e-3 while steepest descent is not yet.
#[test]
fn scalar_example_converges_to_the_closed_form_faster_with_conjugate_gradients() {
    let ex = ScalarExample::default();
    let opt = ex.optimum();
    println!("closed form (6.74)-(6.76): p* = {:.6}, u* = {:.6}, x*(T) = {:.6}", opt.p, opt.u, opt.x_t);
    assert!((opt.p - 0.2).abs() < 1e-12 && (opt.u - 0.4).abs() < 1e-12 && (opt.x_t + 0.4).abs() < 1e-12);
    let sd = ex.solve(false, 0.15, 200);
    let cg = ex.solve(true, 0.15, 200);
    println!("iter  p (SD)     u (SD)     err (SD)    | p (CG)     u (CG)     err (CG)");
    for k in (0..=30).step_by(3) {
        let (a, b) = (sd[k], cg[k]);
        println!("{k:4}  {:9.6}  {:9.6}  {:10.3e} | {:9.6}  {:9.6}  {:10.3e}", a.p, a.u_mean, a.error, b.p, b.u_mean, b.error);
    }
    let max_p_cg = cg.iter().fold(f64::MIN, |m, i| m.max(i.p));
    println!("max p over the CG iterations {max_p_cg:.4} (Fig. 6.14 shows an overshoot of p; p* = 0.2)");
    for tol in [1e-2, 1e-3, 1e-4] {
        let (s, c) = (iterations_to(&sd, tol), iterations_to(&cg, tol));
        println!("error < {tol:.0e}: steepest descent after {s:?} iterations, conjugate gradient after {c:?}");
        let (s, c) = (s.expect("SD converges"), c.expect("CG converges"));
        assert!(c < s, "tol {tol}: CG {c} iterations, SD {s}");
    }
    assert!(cg[30].error < 1e-3, "CG after 30 iterations: error {}", cg[30].error);
    assert!(sd[30].error > 1e-3, "SD after 30 iterations already at {}", sd[30].error);
    let last = cg.last().unwrap();
    assert!((last.p - opt.p).abs() < 1e-6 && (last.x_t - opt.x_t).abs() < 1e-6 && last.psi_p.abs() < 1e-6);
    // The cost at the closed form is below every iterate (it is the optimum).
    let j_opt = 0.5 * ex.s_p * opt.p * opt.p + 0.5 * ex.s_x * opt.x_t * opt.x_t + 0.5 * ex.r * opt.u * opt.u * ex.t_s;
    assert!(sd.iter().chain(&cg).all(|i| i.cost >= j_opt - 1e-12), "J* = {j_opt}");
}

const DT: f64 = 0.004;
const HORIZON: f64 = 0.8;

fn setup(phi0: f64, phid0: f64) -> (ReducedModel, PredictionInput, nalgebra::Vector4<f64>) {
    let motion = prediction_support::walking_in_place();
    let mut p = ModelParams::for_plane(Plane::Sagittal);
    p.saturation = Saturation::Smooth { kappa_per_nm: 0.05 };
    let model = ReducedModel::new(p.clone()).unwrap();
    let mut input = PredictionInput::default();
    input.fill_from(&motion, Plane::Sagittal, motion.t0_s, HORIZON, DT, p.sole());
    let (x0, _) = init_reduced(&model, &input.samples[0], phi0, phid0);
    (model, input, x0)
}

/// Section 6.5.3 (Fig. 6.15, 6.16) on the section 6.5.1 example (Δφ = 0.15 rad,
/// Δφ̇ = 0.35 rad/s, 0.8 s, Δt = 4 ms, Table 6.3; p⁰ from the heuristic (6.47)): the thesis
/// reports that the additional step optimisation "shows little improvement of the overall cost"
/// and that the residual ψ_p(t_a) of (6.63) is not driven to zero. Checked here: with the
/// Newton update (6.80) and with the gradient update (6.65)/(6.68) the cost decreases
/// monotonically and ends at or below the p-fixed cost after the same 15 iterations; the
/// Newton variant's residual after each update is ~0 (p enters only the cost here, so ψ_p is
/// linear in p and one Newton step solves (6.63) for the current u).
#[test]
fn algorithm3_on_problem_b_improves_on_the_heuristic_parameter() {
    let (model, input, x0) = setup(0.15, 0.35);
    let n = PredictionInput::grid_len(HORIZON, DT) - 1;
    let run = |parameter: ParamUpdate| {
        let mut opt = CogOptimizer::new(CogParams { parameter, max_iterations: 15, ..CogParams::default() }, DT, n);
        let rep = opt.solve(&model, &input, &x0, None);
        (opt.costs.clone(), opt.ps.clone(), rep)
    };
    let (cf, _, rf) = run(ParamUpdate::Fixed);
    let (cn, pn, rn) = run(ParamUpdate::Newton);
    let (cgr, pg, rg) = run(ParamUpdate::Gradient);
    println!("p0 (6.47) = {:.4} m (thesis example 0.255 m)", rf.p0_m);
    println!("iter  J_B fixed p   J_B Newton (6.80)  p Newton   J_B gradient (6.65)  p gradient");
    for k in 0..cf.len().max(cn.len()).max(cgr.len()) {
        let g = |v: &Vec<f64>| v.get(k).copied().unwrap_or(f64::NAN);
        println!("{k:4}  {:11.4}  {:17.4}  {:9.4}  {:19.4}  {:9.4}", g(&cf), g(&cn), g(&pn), g(&cgr), g(&pg));
    }
    println!(
        "evaluations: fixed {}, Newton {}, gradient {}; residual psi_p(t_a): fixed {:.3e}, Newton {:.3e}, gradient {:.3e}",
        rf.evaluations, rn.evaluations, rg.evaluations, rf.psi_p, rn.psi_p, rg.psi_p
    );
    for (name, c) in [("Newton", &cn), ("gradient", &cgr)] {
        assert!(c.windows(2).all(|w| w[1] <= w[0] + 1e-9), "{name}: cost not monotone {c:?}");
        assert!(c.last().unwrap() <= &(cf.last().unwrap() + 1e-9), "{name}: {} above fixed-p {}", c.last().unwrap(), cf.last().unwrap());
    }
    assert!(rn.psi_p.abs() < 1e-6 * cn[0].abs().max(1.0), "Newton residual {}", rn.psi_p);
    assert!(rg.psi_p.abs() < rf.psi_p.abs(), "gradient residual {} not below fixed {}", rg.psi_p, rf.psi_p);
    assert!(pn.iter().chain(&pg).all(|p| p.is_finite() && p.abs() <= 0.3), "p within P");
}

/// The parameter costate ψ_p(t_a) is ∂J_B/∂p of the discrete cost (central differences).
#[test]
fn parameter_costate_equals_finite_differences() {
    let (model, input, x0) = setup(0.05, 0.1);
    let n = PredictionInput::grid_len(HORIZON, DT) - 1;
    let mut opt = CogOptimizer::new(CogParams::default(), DT, n);
    for (k, u) in opt.u.iter_mut().enumerate() {
        *u = 0.8 * (k as f64 * 0.05).sin();
    }
    let p = 0.07;
    opt.evaluate(&model, &input, &x0, p);
    let r = opt.psi_p(p);
    let h = 1e-6;
    let u = opt.u.clone();
    let fd = (opt.cost(&model, &input, &x0, &u, p + h) - opt.cost(&model, &input, &x0, &u, p - h)) / (2.0 * h);
    println!("psi_p(t_a) = {r:.6}, central difference {fd:.6}");
    assert!((r - fd).abs() < 1e-6 * fd.abs().max(1.0), "psi_p {r} vs {fd}");
}
