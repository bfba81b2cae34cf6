//! Problem B (thesis section 6.5.1): CoG trajectory optimisation with costates and the
//! conjugate gradient, on the reduced model (4.24) with the smooth saturation (4.45), the
//! walking-in-place planned motion, Table 6.3's weights.

mod prediction_support;

use gaitflow_blocks::adaptation::cog::ExtState;
use gaitflow_blocks::adaptation::{CogOptimizer, CogParams, CogReport, ParamUpdate};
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

/// The iteration (6.44)–(6.46) / Algorithm 3 written plainly, as `CogOptimizer::solve_from`
/// was before its line search reused trial prefixes, cut trials short and took the accepted
/// trial's states (module doc of `cog`): every trial integrated in full by `cost_from`, every
/// iterate by `evaluate_from` (forward pass with Jacobians, costates), the heuristic (6.47) by
/// its own integration. `ev` supplies the evaluations; `u0` is the initial input.
fn reference_solve(
    ev: &mut CogOptimizer,
    model: &ReducedModel,
    input: &PredictionInput,
    z0: &ExtState,
    u0: &[f64],
    p_in: Option<f64>,
) -> (CogReport, Vec<f64>, Vec<f64>, Vec<f64>) {
    let prm = ev.params.clone();
    let n = ev.steps();
    let mut rep = CogReport::default();
    let (plo, phi) = (prm.p_bounds_m[0].min(prm.p_bounds_m[1]), prm.p_bounds_m[1].max(prm.p_bounds_m[0]));
    let mut p = p_in.unwrap_or_else(|| ev.heuristic_p(model, input, z0));
    if prm.parameter != ParamUpdate::Fixed {
        p = p.clamp(plo, phi);
    }
    rep.p0_m = p;
    let (lo, hi) = (prm.u_min, prm.u_max);
    let mut u: Vec<f64> = u0.iter().map(|v| v.clamp(lo, hi)).collect();
    ev.u.copy_from_slice(&u);
    let mut cost = ev.evaluate_from(model, input, z0, p);
    rep.evaluations += 1;
    let (mut costs, mut ps) = (vec![cost], vec![p]);
    let joint = prm.parameter == ParamUpdate::Gradient;
    let (mut gg_prev, mut gp_prev, mut dir_p) = (0.0, 0.0, 0.0);
    let mut dir = vec![0.0; n];
    let mut trial = vec![0.0; n];
    for it in 0..prm.max_iterations {
        let g = ev.gradient().to_vec();
        let gg: f64 = g.iter().map(|g| g * g).sum::<f64>() * DT;
        let beta = if prm.conjugate && it > 0 && gg_prev > 0.0 { gg / gg_prev } else { 0.0 };
        for k in 0..n {
            dir[k] = -g[k] + beta * dir[k];
        }
        let mut slope: f64 = g.iter().zip(&dir).map(|(g, d)| g * d).sum::<f64>() * DT;
        let gp = if joint { ev.psi_p(p) } else { 0.0 };
        if joint {
            let beta_p = if prm.conjugate && it > 0 && gp_prev > 0.0 { gp * gp / gp_prev } else { 0.0 };
            dir_p = -gp + beta_p * dir_p;
            slope += gp * dir_p;
        }
        if slope >= 0.0 {
            for k in 0..n {
                dir[k] = -g[k];
            }
            dir_p = -gp;
            slope = -gg - gp * gp;
        }
        gg_prev = gg;
        gp_prev = gp * gp;
        let mut alpha = prm.alpha0;
        let mut accepted = None;
        for _ in 0..prm.max_backtracks {
            for k in 0..n {
                trial[k] = (u[k] + alpha * dir[k]).clamp(lo, hi);
            }
            let pt = if joint { (p + alpha * dir_p).clamp(plo, phi) } else { p };
            let c = ev.cost_from(model, input, z0, &trial, pt);
            rep.evaluations += 1;
            if c <= cost + prm.armijo_c * alpha * slope {
                accepted = Some(pt);
                break;
            }
            alpha *= prm.shrink;
        }
        let Some(pt) = accepted else {
            rep.stalled = true;
            break;
        };
        u.copy_from_slice(&trial);
        ev.u.copy_from_slice(&u);
        p = pt;
        cost = ev.evaluate_from(model, input, z0, p);
        rep.evaluations += 1;
        if prm.parameter == ParamUpdate::Newton {
            let h = prm.p_fd_step_m.max(1e-9);
            let d = (ev.psi_p(p + h) - ev.psi_p(p - h)) / (2.0 * h);
            let r = ev.psi_p(p);
            if d > 0.0 && r.is_finite() {
                p = (p - r / d).clamp(plo, phi);
            }
            cost = ev.evaluate_from(model, input, z0, p);
        }
        costs.push(cost);
        ps.push(p);
        rep.iterations = it + 1;
    }
    rep.p_m = p;
    rep.psi_p = ev.psi_p(p);
    (rep, u, costs, ps)
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// The optimised solve (trial prefixes reused, trials cut at the sufficient-decrease
/// threshold, the accepted trial's states taken, the cold start's forward pass shared with the
/// heuristic) returns bit for bit what the plain iteration returns: input, cost and `p`
/// series, states, report. Sagittal (large terminal cost: long shared prefixes at the bound)
/// and lateral (small cost: trials cut early), cold and warm starts, an initial CoG
/// modification, p fixed / Newton / gradient, up to the stalled line search, and one
/// optimiser reused across different problems.
#[test]
fn optimised_solve_equals_the_plain_iteration_bitwise() {
    let motion = prediction_support::walking_in_place();
    let n = PredictionInput::grid_len(HORIZON, DT) - 1;
    let mut opt = CogOptimizer::new(CogParams::default(), DT, n);
    let mut cases = 0;
    for plane in [Plane::Sagittal, Plane::Lateral] {
        let mut mp = ModelParams::for_plane(plane);
        mp.saturation = Saturation::Smooth { kappa_per_nm: 0.05 };
        let model = ReducedModel::new(mp.clone()).unwrap();
        let mut input = PredictionInput::default();
        input.fill_from(&motion, plane, motion.t0_s, HORIZON, DT, mp.foot_length_m);
        let warm: Vec<f64> = (0..n).map(|k| 2.0 * (k as f64 * 0.04).sin() + 0.5).collect();
        for (phi0, phid0, dx, dxd) in [(0.15, 0.35, 0.0, 0.0), (0.02, -0.05, 0.01, -0.03)] {
            let (x0, _) = init_reduced(&model, &input.samples[0], phi0, phid0);
            let z0 = ExtState::new(x0[0], x0[1], x0[2], x0[3], dx, dxd);
            for (parameter, iterations) in
                [(ParamUpdate::Fixed, 3), (ParamUpdate::Newton, 3), (ParamUpdate::Gradient, 8), (ParamUpdate::Fixed, 30)]
            {
                for (u0, p_in) in [(vec![0.0; n], None), (warm.clone(), None), (warm.clone(), Some(0.05))] {
                    let params = CogParams { parameter, max_iterations: iterations, ..CogParams::default() };
                    opt.params = params.clone();
                    opt.u.copy_from_slice(&u0);
                    let rep = opt.solve_from(&model, &input, &z0, p_in);
                    let mut ev = CogOptimizer::new(params, DT, n);
                    let (r_rep, r_u, r_costs, r_ps) = reference_solve(&mut ev, &model, &input, &z0, &u0, p_in);
                    let what = format!("{plane:?} φ0 {phi0} {parameter:?} {iterations} it, p {p_in:?}, warm {}", u0[0] != 0.0);
                    assert_eq!(rep.iterations, r_rep.iterations, "{what}: iterations");
                    assert_eq!(rep.evaluations, r_rep.evaluations, "{what}: evaluations");
                    assert_eq!(rep.stalled, r_rep.stalled, "{what}: stalled");
                    assert_eq!(bits(&[rep.p_m, rep.p0_m, rep.psi_p]), bits(&[r_rep.p_m, r_rep.p0_m, r_rep.psi_p]), "{what}: p, p0, psi_p");
                    assert_eq!(bits(&opt.u), bits(&r_u), "{what}: u");
                    assert_eq!(bits(&opt.costs), bits(&r_costs), "{what}: costs {:?} vs {r_costs:?}", opt.costs);
                    assert_eq!(bits(&opt.ps), bits(&r_ps), "{what}: p series");
                    let flat = |s: &[ExtState]| s.iter().flat_map(|z| z.iter().map(|v| v.to_bits())).collect::<Vec<_>>();
                    assert_eq!(flat(&opt.states), flat(&ev.states), "{what}: states");
                    assert_eq!(bits(opt.gradient()), bits(ev.gradient()), "{what}: gradient");
                    println!(
                        "{what}: {} iterations, {} evaluations, J_B {:.6}",
                        rep.iterations,
                        rep.evaluations,
                        opt.costs.last().unwrap()
                    );
                    cases += 1;
                }
            }
        }
    }
    assert_eq!(cases, 48);
}
