//! Problem B (thesis section 6.5.1): CoG trajectory optimisation with costates and the
//! conjugate gradient, on the reduced model (4.24) with the smooth saturation (4.45), the
//! walking-in-place planned motion, Table 6.3's weights.

mod prediction_support;

use gaitflow_blocks::adaptation::cog::ExtState;
use gaitflow_blocks::adaptation::{CogOptimizer, CogParams, CogReport, ParamUpdate};
use gaitflow_blocks::prediction::gradient::{Differentiable, input_col};
use gaitflow_blocks::prediction::params::Saturation;
use gaitflow_blocks::prediction::{ModelParams, PlanarSample, Plane, PredictionInput, ReducedModel, init_reduced};
use nalgebra::{SMatrix, Vector4};

const DT: f64 = 0.004;
const HORIZON: f64 = 0.8;

fn setup(phi0: f64, phid0: f64) -> (ReducedModel, PredictionInput, Vector4<f64>) {
    let motion = prediction_support::walking_in_place();
    let mut p = ModelParams::for_plane(Plane::Sagittal);
    p.saturation = Saturation::Smooth { kappa_per_nm: 0.05 };
    let model = ReducedModel::new(p.clone()).unwrap();
    let mut input = PredictionInput::default();
    input.fill_from(&motion, Plane::Sagittal, motion.t0_s, HORIZON, DT, p.sole());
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
/// search finds no further decrease; that is the converged cost (measured: with the default
/// restarted line search after 11 iterations, J_B = 2775.26; with every search from `alpha0`
/// after 22 iterations, J_B = 2765.9, the same series up to iteration 8).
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

// ---------------------------------------------------------------------------------------------
// The plain reference: Problem B as `CogOptimizer` computed it before its rows, restricted
// Jacobians and sparse costate products (the sample modified per step and evaluated by the
// model's generic `rhs` / `rhs_jacobian` with all 13 directions, the 6×6 `A_k` and `B_k` of
// (6.35) formed and applied by nalgebra's dense products), the iteration without any reuse.
// ---------------------------------------------------------------------------------------------

type M6 = SMatrix<f64, 6, 6>;

fn modified(s: &PlanarSample, z: &ExtState, u: f64) -> PlanarSample {
    let mut m = *s;
    m.body.x += z[4];
    m.body.xd += z[5];
    m.body.xdd += u;
    m
}

/// One Euler step of (6.35); with `jac`, also `A = ∂f_e/∂z_e` and `B = ∂f_e/∂u`.
fn plain_step(model: &ReducedModel, s: &PlanarSample, z: &ExtState, u: f64, dt: f64, jac: Option<(&mut M6, &mut ExtState)>) -> ExtState {
    let ms = modified(s, z, u);
    let x = Vector4::new(z[0], z[1], z[2], z[3]);
    let f = match jac {
        None => model.rhs(&ms, &x).0,
        Some((a, b)) => {
            let (f, _, j) = model.rhs_jacobian(&ms, &x);
            a.fill(0.0);
            a.fixed_view_mut::<4, 4>(0, 0).copy_from(&j.state);
            for r in 0..4 {
                a[(r, 4)] = j.input[(r, input_col(0, 0))];
                a[(r, 5)] = j.input[(r, input_col(0, 1))];
            }
            a[(4, 5)] = 1.0;
            b.fill(0.0);
            for r in 0..4 {
                b[r] = j.input[(r, input_col(0, 2))];
            }
            b[5] = 1.0;
            f
        }
    };
    let mut d = ExtState::zeros();
    d.fixed_rows_mut::<4>(0).copy_from(&f);
    d[4] = z[5];
    d[5] = u;
    z + d * dt
}

fn error(z: &ExtState, p: f64) -> ExtState {
    let mut e = *z;
    e[4] -= p;
    e
}

fn running(w: &CogParams, z: &ExtState, u: f64, p: f64) -> f64 {
    let e = error(z, p);
    0.5 * (0..6).map(|i| w.q[i] * e[i] * e[i]).sum::<f64>() + 0.5 * w.r * u * u
}

fn terminal(w: &CogParams, z: &ExtState, p: f64) -> f64 {
    let e = error(z, p);
    0.5 * (0..6).map(|i| w.s_z[i] * e[i] * e[i]).sum::<f64>()
}

/// Cost (6.36) of `u` from `z0`.
fn plain_cost(w: &CogParams, model: &ReducedModel, input: &PredictionInput, z0: &ExtState, u: &[f64], p: f64) -> f64 {
    let mut z = *z0;
    let mut j = 0.0;
    for (k, uk) in u.iter().enumerate() {
        j += DT * running(w, &z, *uk, p);
        z = plain_step(model, &input.samples[k], &z, *uk, DT, None);
        if !z.iter().all(|v| v.is_finite()) {
            return f64::INFINITY;
        }
    }
    j + terminal(w, &z, p)
}

/// Forward pass with Jacobians, cost, costates (6.38)–(6.40) and gradient (6.43): cost,
/// gradient, states.
fn plain_evaluate(
    w: &CogParams,
    model: &ReducedModel,
    input: &PredictionInput,
    z0: &ExtState,
    u: &[f64],
    p: f64,
) -> (f64, Vec<f64>, Vec<ExtState>) {
    let n = u.len();
    let (mut a, mut b) = (vec![M6::zeros(); n], vec![ExtState::zeros(); n]);
    let mut states = vec![*z0; n + 1];
    for k in 0..n {
        let z = states[k];
        states[k + 1] = plain_step(model, &input.samples[k], &z, u[k], DT, Some((&mut a[k], &mut b[k])));
    }
    let en = error(&states[n], p);
    let mut psi = ExtState::from_fn(|i, _| w.s_z[i] * en[i]);
    let mut g = vec![0.0; n];
    for k in (0..n).rev() {
        g[k] = w.r * u[k] + b[k].dot(&psi);
        let e = error(&states[k], p);
        let qe = ExtState::from_fn(|i, _| w.q[i] * e[i]);
        psi += (qe + a[k].transpose() * psi) * DT;
    }
    let mut j = 0.0;
    for k in 0..n {
        j += DT * running(w, &states[k], u[k], p);
    }
    let j = j + terminal(w, &states[n], p);
    (if j.is_finite() { j } else { f64::INFINITY }, g, states)
}

/// ψ_p(t_a) (6.63) on `states`.
fn plain_psi_p(w: &CogParams, states: &[ExtState], p: f64) -> f64 {
    let n = states.len() - 1;
    let mut r = 0.0;
    for z in &states[..n] {
        r -= DT * w.q[4] * (z[4] - p);
    }
    r - w.s_z[4] * (states[n][4] - p)
}

/// The heuristic (6.47) from its own uncontrolled prediction.
fn plain_heuristic(w: &CogParams, model: &ReducedModel, input: &PredictionInput, z0: &ExtState, n: usize) -> f64 {
    let mut z = *z0;
    for k in 0..n {
        z = plain_step(model, &input.samples[k], &z, 0.0, DT, None);
    }
    let c = &input.samples[n.min(input.samples.len() - 1)].cog;
    let (s, co) = z[1].sin_cos();
    let dx = c.x * co + c.z * s - c.x;
    let dxd = c.xd * co + c.zd * s + z[3] * (-c.x * s + c.z * co) - c.xd;
    let omega = (model.params().gravity_m_per_s2 / c.z.max(0.1)).sqrt();
    let p = w.k_step_b * (dx + dxd / omega);
    if p.is_finite() { p } else { 0.0 }
}

/// The restarted line search (`restart_above_previous: Some(2)`, the default) takes the steps of
/// Algorithm 2 from `alpha0` on the section 6.5.1 example for the first 8 iterations (the
/// cost series of Fig. 6.11 bitwise, conjugate gradient and steepest descent) with fewer cost
/// evaluations, and reaches the same cost after the iterations of the convergence test.
#[test]
fn restarted_line_search_takes_algorithm_2_s_steps_on_the_thesis_example() {
    let (model, input, x0) = setup(0.15, 0.35);
    let n = PredictionInput::grid_len(HORIZON, DT) - 1;
    let run = |conjugate: bool, iterations: usize, restart: Option<usize>| {
        let prm = CogParams { conjugate, max_iterations: iterations, restart_above_previous: restart, ..CogParams::default() };
        let mut opt = CogOptimizer::new(prm, DT, n);
        let rep = opt.solve(&model, &input, &x0, None);
        (opt.costs.clone(), rep.evaluations)
    };
    for conjugate in [true, false] {
        let (c_from0, e_from0) = run(conjugate, 8, None);
        let (c_restart, e_restart) = run(conjugate, 8, Some(2));
        let (_, e3_from0) = run(conjugate, 3, None);
        let (_, e3_restart) = run(conjugate, 3, Some(2));
        println!(
            "conjugate {conjugate}: evaluations for 3 / 8 iterations: from alpha0 {e3_from0} / {e_from0}, restarted {e3_restart} / {e_restart}; J_B after 8: {:.4}",
            c_restart[8]
        );
        assert_eq!(bits(&c_restart), bits(&c_from0), "conjugate {conjugate}: cost series");
        assert!(e_restart < e_from0 && e3_restart < e3_from0);
    }
}

/// The iteration (6.44)–(6.46) / Algorithm 3 written plainly, as `CogOptimizer::solve_from`
/// was before its line search reused trial prefixes, cut trials short and took the accepted
/// trial's states, and before its rows, restricted Jacobians and sparse costate products
/// (module doc of `cog`): every trial integrated in full by `plain_cost`, every iterate by
/// `plain_evaluate`, the heuristic (6.47) by its own integration; nothing of `CogOptimizer`
/// but its parameters. `u0` is the initial input. Returns the report, input, cost and `p`
/// series, the last states and gradient.
#[allow(clippy::type_complexity)]
fn reference_solve(
    prm: &CogParams,
    model: &ReducedModel,
    input: &PredictionInput,
    z0: &ExtState,
    u0: &[f64],
    p_in: Option<f64>,
) -> (CogReport, Vec<f64>, Vec<f64>, Vec<f64>, Vec<ExtState>, Vec<f64>) {
    let n = u0.len();
    let mut rep = CogReport::default();
    let (plo, phi) = (prm.p_bounds_m[0].min(prm.p_bounds_m[1]), prm.p_bounds_m[1].max(prm.p_bounds_m[0]));
    let mut p = p_in.unwrap_or_else(|| plain_heuristic(prm, model, input, z0, n));
    if prm.parameter != ParamUpdate::Fixed {
        p = p.clamp(plo, phi);
    }
    rep.p0_m = p;
    let (lo, hi) = (prm.u_min, prm.u_max);
    let mut u: Vec<f64> = u0.iter().map(|v| v.clamp(lo, hi)).collect();
    let (mut cost, mut g, mut states) = plain_evaluate(prm, model, input, z0, &u, p);
    rep.evaluations += 1;
    let (mut costs, mut ps) = (vec![cost], vec![p]);
    let joint = prm.parameter == ParamUpdate::Gradient;
    let (mut gg_prev, mut gp_prev, mut dir_p) = (0.0, 0.0, 0.0);
    let mut dir = vec![0.0; n];
    let mut trial = vec![0.0; n];
    let mut prev_index: Option<usize> = None;
    for it in 0..prm.max_iterations {
        let gg: f64 = g.iter().map(|g| g * g).sum::<f64>() * DT;
        let beta = if prm.conjugate && it > 0 && gg_prev > 0.0 { gg / gg_prev } else { 0.0 };
        for k in 0..n {
            dir[k] = -g[k] + beta * dir[k];
        }
        let mut slope: f64 = g.iter().zip(&dir).map(|(g, d)| g * d).sum::<f64>() * DT;
        let gp = if joint { plain_psi_p(prm, &states, p) } else { 0.0 };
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
        // Algorithm 2 on the grid alpha0 · shrink^i, started `restart_above_previous` steps
        // above the last accepted index, the skipped larger steps last.
        let alphas: Vec<f64> = (0..prm.max_backtracks)
            .scan(prm.alpha0, |a, _| {
                let v = *a;
                *a *= prm.shrink;
                Some(v)
            })
            .collect();
        let start = match (prm.restart_above_previous, prev_index) {
            (Some(m), Some(i)) => i - m.min(i),
            _ => 0,
        };
        let order: Vec<usize> = (start..alphas.len()).chain(0..start).collect();
        let mut accepted = None;
        for i in order {
            let alpha = alphas[i];
            for k in 0..n {
                trial[k] = (u[k] + alpha * dir[k]).clamp(lo, hi);
            }
            let pt = if joint { (p + alpha * dir_p).clamp(plo, phi) } else { p };
            let c = plain_cost(prm, model, input, z0, &trial, pt);
            rep.evaluations += 1;
            if c <= cost + prm.armijo_c * alpha * slope {
                accepted = Some(pt);
                prev_index = Some(i);
                break;
            }
        }
        let Some(pt) = accepted else {
            rep.stalled = true;
            break;
        };
        u.copy_from_slice(&trial);
        p = pt;
        (cost, g, states) = plain_evaluate(prm, model, input, z0, &u, p);
        rep.evaluations += 1;
        if prm.parameter == ParamUpdate::Newton {
            let h = prm.p_fd_step_m.max(1e-9);
            let d = (plain_psi_p(prm, &states, p + h) - plain_psi_p(prm, &states, p - h)) / (2.0 * h);
            let r = plain_psi_p(prm, &states, p);
            if d > 0.0 && r.is_finite() {
                p = (p - r / d).clamp(plo, phi);
            }
            (cost, g, states) = plain_evaluate(prm, model, input, z0, &u, p);
        }
        costs.push(cost);
        ps.push(p);
        rep.iterations = it + 1;
    }
    rep.p_m = p;
    rep.psi_p = plain_psi_p(prm, &states, p);
    (rep, u, costs, ps, states, g)
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// The optimised solve (trial prefixes reused, trials cut at the sufficient-decrease
/// threshold, the accepted trial's states taken, the cold start's forward pass shared with the
/// heuristic; the rows of the samples computed once per solve, the restricted Jacobian
/// evaluated inside the costate pass, the sparse `A_kᵀψ`, `B_kᵀψ`) returns bit for bit what the
/// plain iteration returns: input, cost and `p` series, states, gradient, report. Sagittal (large terminal cost: long shared prefixes at the bound)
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
        input.fill_from(&motion, plane, motion.t0_s, HORIZON, DT, mp.sole());
        let warm: Vec<f64> = (0..n).map(|k| 2.0 * (k as f64 * 0.04).sin() + 0.5).collect();
        for (phi0, phid0, dx, dxd) in [(0.15, 0.35, 0.0, 0.0), (0.02, -0.05, 0.01, -0.03)] {
            let (x0, _) = init_reduced(&model, &input.samples[0], phi0, phid0);
            let z0 = ExtState::new(x0[0], x0[1], x0[2], x0[3], dx, dxd);
            for (parameter, iterations, restart) in [
                (ParamUpdate::Fixed, 3, Some(2)),
                (ParamUpdate::Newton, 3, Some(2)),
                (ParamUpdate::Gradient, 8, Some(2)),
                (ParamUpdate::Fixed, 30, Some(2)),
                (ParamUpdate::Fixed, 30, None),
            ] {
                for (u0, p_in) in [(vec![0.0; n], None), (warm.clone(), None), (warm.clone(), Some(0.05))] {
                    let params =
                        CogParams { parameter, max_iterations: iterations, restart_above_previous: restart, ..CogParams::default() };
                    opt.params = params.clone();
                    opt.u.copy_from_slice(&u0);
                    let rep = opt.solve_from(&model, &input, &z0, p_in);
                    let (r_rep, r_u, r_costs, r_ps, r_states, r_g) = reference_solve(&params, &model, &input, &z0, &u0, p_in);
                    let what = format!(
                        "{plane:?} φ0 {phi0} {parameter:?} {iterations} it, restart {restart:?}, p {p_in:?}, warm {}",
                        u0[0] != 0.0
                    );
                    assert_eq!(rep.iterations, r_rep.iterations, "{what}: iterations");
                    assert_eq!(rep.evaluations, r_rep.evaluations, "{what}: evaluations");
                    assert_eq!(rep.stalled, r_rep.stalled, "{what}: stalled");
                    assert_eq!(bits(&[rep.p_m, rep.p0_m, rep.psi_p]), bits(&[r_rep.p_m, r_rep.p0_m, r_rep.psi_p]), "{what}: p, p0, psi_p");
                    assert_eq!(bits(&opt.u), bits(&r_u), "{what}: u");
                    assert_eq!(bits(&opt.costs), bits(&r_costs), "{what}: costs {:?} vs {r_costs:?}", opt.costs);
                    assert_eq!(bits(&opt.ps), bits(&r_ps), "{what}: p series");
                    let flat = |s: &[ExtState]| s.iter().flat_map(|z| z.iter().map(|v| v.to_bits())).collect::<Vec<_>>();
                    assert_eq!(flat(&opt.states), flat(&r_states), "{what}: states");
                    assert_eq!(bits(opt.result_gradient(&model)), bits(&r_g), "{what}: gradient");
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
    assert_eq!(cases, 60);
}

/// The samples' [`BodyShiftRow`]s completed by `shifted_row` are bitwise the rows of the
/// modified samples (body moved by `Δx_b`, `Δẋ_b`, `Δẍ_b`), and `shifted_jacobian` returns the
/// right-hand side bitwise and, for the directions (z, φ, ż, φ̇, x_b, ẋ_b, ẍ_b), the entries of
/// the full `jacobian` of the modified sample (`==`: equal values, a zero's sign may differ).
/// Both planes, every sample of the horizon, states with no, one and two contacts closed.
#[test]
fn shifted_rows_and_jacobian_equal_the_modified_sample_s() {
    use gaitflow_blocks::prediction::gradient::SHIFT_DIRS;
    let motion = prediction_support::walking_in_place();
    let mut checked = [0usize; 3];
    for plane in [Plane::Sagittal, Plane::Lateral] {
        let mut mp = ModelParams::for_plane(plane);
        mp.saturation = Saturation::Smooth { kappa_per_nm: 0.05 };
        for model in
            [ReducedModel::new(mp.clone()).unwrap(), ReducedModel::new(ModelParams { saturation: Saturation::Hard, ..mp.clone() }).unwrap()]
        {
            let mut input = PredictionInput::default();
            input.fill_from(&motion, plane, motion.t0_s, HORIZON, DT, mp.sole());
            for (k, s) in input.samples.iter().enumerate() {
                let r = model.body_shift_row(s);
                for (i, (dz, phi, dzd, phid)) in
                    [(0.0, 0.0, 0.0, 0.0), (-0.002, 0.15, -0.05, 0.35), (0.01, -0.08, 0.2, -0.6), (-0.01, 0.02, 0.1, 0.0)]
                        .into_iter()
                        .enumerate()
                {
                    let t = k as f64 * 0.37 + i as f64;
                    let (dx, dxd, u) = (0.05 * t.sin(), 0.3 * (1.3 * t).cos(), 3.0 * (0.7 * t).sin());
                    let z = ExtState::new(0.0, 0.0, 0.0, 0.0, dx, dxd);
                    let ms = modified(s, &z, u);
                    assert_eq!(model.shifted_row(&r, dx, dxd, u), model.row(&ms), "sample {k}: row");
                    let (x0, _) = init_reduced(&model, &ms, phi, phid);
                    let x = Vector4::new(x0[0] + dz, x0[1], x0[2] + dzd, x0[3]);
                    let (f, mask, j) = model.jacobian(&ms, &x);
                    let (fs, masks, js) = model.shifted_jacobian(&r, dx, dxd, u, &x);
                    let fb = model.derivative(&ms, &x);
                    assert_eq!(bits(fs.as_slice()), bits(f.as_slice()), "sample {k}: f");
                    assert_eq!((bits(fs.as_slice()), masks), (bits(fb.0.as_slice()), fb.1), "sample {k}: f vs derivative");
                    assert_eq!(mask, masks);
                    for d in 0..SHIFT_DIRS {
                        let (e2, e3) = if d < 4 {
                            (j.state[(2, d)], j.state[(3, d)])
                        } else {
                            (j.input[(2, input_col(0, d - 4))], j.input[(3, input_col(0, d - 4))])
                        };
                        assert!(
                            js.zdd[d] == e2 && js.phidd[d] == e3,
                            "sample {k}, direction {d}: {} {} vs {e2} {e3}",
                            js.zdd[d],
                            js.phidd[d]
                        );
                    }
                    checked[mask.count_ones() as usize] += 1;
                }
            }
        }
    }
    println!("checked states with 0/1/2 contacts closed: {checked:?}");
    assert!(checked.iter().all(|c| *c > 20), "{checked:?}");
}
