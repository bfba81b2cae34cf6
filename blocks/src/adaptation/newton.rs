//! Newton's method with central-difference derivatives, a positive-definiteness safeguard and
//! the backtracking line search of Algorithm 2 (thesis 6.4.1, (6.11)–(6.15); 6.4.2, (6.24),
//! (6.25)), for costs of one or two parameters evaluated by a shooting integration.
//!
//! Plain Rust: the cost is any `FnMut(&[f64; N]) -> f64` (one call = one integration of the
//! prediction model, "evaluation"), the feasible set `P` a box. Every trial point is clamped
//! into the box ("the variables are bounded to kinematically feasible values", (6.4)); the
//! sufficient-decrease test (6.14) uses the clamped step.
//!
//! - Gradient (6.12) and Hessian (6.13) / (6.24) by central differences with step `δ`: 2 extra
//!   evaluations per iteration for one parameter ("three integrations ... for each iteration"
//!   with `J(p)` known), 8 for two (the thesis's "nine solutions" with `J(p)` known).
//! - Safeguard: if the Hessian is not positive definite (1-D: `H ≤ h_min`; 2-D: a Cholesky
//!   test), the steepest-descent direction is used instead (6.4.2: "In current implementation
//!   the steepest descent is used for such cases"), scaled by the regularisation weight
//!   `S_p` (the Hessian of `½ pᵀ S_p p`) so that its length has the unit of `p`.
//! - Backtracking (Algorithm 2): `α = α_init`, accept when
//!   `J(p + αΔp) < J(p) + c α ∇Jᵀ Δp`, else `α ← ρ α`, at most `max_backtracking` trials.
//!   No acceptable step ends the solve (the best point so far is kept).
//! - Budget: `max_iterations` Newton iterations and `max_evaluations` cost evaluations
//!   (the solve stops before an iteration that could exceed it).
//! - A BFGS variant (6.4.2: "The computation time can be reduced by using quasi-Newton methods
//!   like the BFGS formula") keeps an inverse-Hessian approximation, initialised from the
//!   first finite-difference Hessian, and needs only the gradient afterwards
//!   (`2N` evaluations per iteration instead of `2N + 2N(N−1)`).

use serde::{Deserialize, Serialize};

/// Settings of the Newton solver (defaults: thesis Table 6.1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NewtonParams {
    /// Finite-difference step `δ` of (6.12), (6.13), m (Table 6.1: 0.01).
    pub delta_m: f64,
    /// Initial step factor `α_init` (Table 6.1: 1.0).
    pub alpha_init: f64,
    /// Sufficient-decrease constant `c` of (6.14) (Table 6.1: 0.01).
    pub c_armijo: f64,
    /// Contraction factor `ρ` of Algorithm 2 (Table 6.1: 0.2).
    pub rho: f64,
    /// Newton iterations per solve (Fig. 6.3 shows four).
    pub max_iterations: u32,
    /// Trials of the line search per iteration ("a maximum of six evaluations ... for each
    /// iteration": 3 for the derivatives, 3 for the line search).
    pub max_backtracking: u32,
    /// Cost evaluations per solve, all iterations together.
    pub max_evaluations: u32,
    /// Stop when an accepted step is shorter than this, m (our choice: 1 mm, the accuracy of
    /// the Fig. 6.3 check; Newton's next step would be far shorter — 1e-4 m cost one more
    /// iteration, 3 evaluations per plane, for < 0.2 mm on the 6.4.1 example).
    pub tolerance_m: f64,
    /// Quasi-Newton (BFGS) updates after the first iteration instead of finite-difference
    /// Hessians.
    pub bfgs: bool,
}

impl Default for NewtonParams {
    fn default() -> Self {
        NewtonParams {
            delta_m: 0.01,
            alpha_init: 1.0,
            c_armijo: 0.01,
            rho: 0.2,
            max_iterations: 4,
            max_backtracking: 3,
            max_evaluations: 40,
            tolerance_m: 1e-3,
            bfgs: false,
        }
    }
}

impl NewtonParams {
    /// Checks ranges; the message names the field, the expected range and the value.
    pub fn validate(&self) -> Result<(), String> {
        let pos = [("delta_m", self.delta_m), ("alpha_init", self.alpha_init), ("tolerance_m", self.tolerance_m)];
        for (n, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("newton.{n}: expected a finite value > 0, found {v}"));
            }
        }
        for (n, v) in [("c_armijo", self.c_armijo), ("rho", self.rho)] {
            if !(v.is_finite() && v > 0.0 && v < 1.0) {
                return Err(format!("newton.{n}: expected a value in (0, 1), found {v}"));
            }
        }
        if self.max_evaluations < 3 {
            return Err(format!("newton.max_evaluations: expected at least 3, found {}", self.max_evaluations));
        }
        Ok(())
    }
}

/// Why a solve ended.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum SolveStatus {
    /// A step shorter than the tolerance (or a zero gradient).
    #[default]
    Converged,
    /// `max_iterations` reached.
    MaxIterations,
    /// The next iteration could exceed `max_evaluations`.
    MaxEvaluations,
    /// The line search found no sufficient decrease.
    NoDecrease,
    /// The cost at the initial guess was not finite.
    NonFinite,
}

/// Result of a solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solution<const N: usize> {
    pub p: [f64; N],
    /// Cost at the initial guess and at the result.
    pub cost0: f64,
    pub cost: f64,
    pub iterations: u32,
    pub evaluations: u32,
    /// Iterations that fell back to steepest descent (Hessian not positive definite).
    pub steepest_descent_steps: u32,
    pub status: SolveStatus,
}

/// The iterates `p^0, p^1, …` of a solve (for plots like Fig. 6.3), at most 16.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Iterates<const N: usize> {
    pub count: usize,
    pub p: [[f64; N]; 16],
    pub cost: [f64; 16],
}

impl<const N: usize> Default for Iterates<N> {
    fn default() -> Self {
        Iterates { count: 0, p: [[0.0; N]; 16], cost: [0.0; 16] }
    }
}

impl<const N: usize> Iterates<N> {
    fn push(&mut self, p: [f64; N], c: f64) {
        if self.count < 16 {
            self.p[self.count] = p;
            self.cost[self.count] = c;
            self.count += 1;
        }
    }
}

fn clamp<const N: usize>(p: [f64; N], lo: &[f64; N], hi: &[f64; N]) -> [f64; N] {
    std::array::from_fn(|i| p[i].max(lo[i]).min(hi[i]))
}

/// Minimises `cost` over the box `[lo, hi]` from `p0` (module doc). `s_p` is the diagonal of
/// the regularisation weight (steepest-descent scaling). `trace` receives the iterates.
pub fn minimize<const N: usize>(
    mut cost: impl FnMut(&[f64; N]) -> f64,
    p0: [f64; N],
    lo: [f64; N],
    hi: [f64; N],
    s_p: [f64; N],
    prm: &NewtonParams,
    mut trace: Option<&mut Iterates<N>>,
) -> Solution<N> {
    let mut evals = 0u32;
    let mut eval = |p: &[f64; N], evals: &mut u32| {
        *evals += 1;
        let j = cost(p);
        if j.is_finite() { j } else { f64::INFINITY }
    };
    let mut p = clamp(p0, &lo, &hi);
    let mut j = eval(&p, &mut evals);
    let mut sol =
        Solution { p, cost0: j, cost: j, iterations: 0, evaluations: 0, steepest_descent_steps: 0, status: SolveStatus::Converged };
    if let Some(t) = trace.as_deref_mut() {
        t.push(p, j);
    }
    if !j.is_finite() {
        sol.status = SolveStatus::NonFinite;
        sol.evaluations = evals;
        return sol;
    }
    let d = prm.delta_m;
    let fd_evals = (2 * N + 2 * N * (N - 1)) as u32;
    let grad_evals = (2 * N) as u32;
    // BFGS: inverse Hessian approximation.
    let mut hinv: Option<[[f64; N]; N]> = None;
    let mut last_g = [0.0; N];
    let mut status = SolveStatus::MaxIterations;
    for _ in 0..prm.max_iterations {
        let need = if prm.bfgs && hinv.is_some() { grad_evals } else { fd_evals };
        if evals + need + 1 > prm.max_evaluations {
            status = SolveStatus::MaxEvaluations;
            break;
        }
        // Central differences (6.12), (6.13), (6.24). Points outside the box are evaluated
        // anyway: the model is defined there, only the result is bounded.
        let mut g = [0.0; N];
        let mut h = [[0.0; N]; N];
        for i in 0..N {
            let mut pp = p;
            pp[i] += d;
            let mut pm = p;
            pm[i] -= d;
            let (jp, jm) = (eval(&pp, &mut evals), eval(&pm, &mut evals));
            g[i] = (jp - jm) / (2.0 * d);
            h[i][i] = (jp - 2.0 * j + jm) / (d * d);
        }
        let use_fd_hessian = !(prm.bfgs && hinv.is_some());
        if use_fd_hessian {
            for i in 0..N {
                for k in (i + 1)..N {
                    let at = |si: f64, sk: f64| {
                        let mut q = p;
                        q[i] += si * d;
                        q[k] += sk * d;
                        q
                    };
                    let v = (eval(&at(1.0, 1.0), &mut evals) + eval(&at(-1.0, -1.0), &mut evals)
                        - eval(&at(1.0, -1.0), &mut evals)
                        - eval(&at(-1.0, 1.0), &mut evals))
                        / (4.0 * d * d);
                    h[i][k] = v;
                    h[k][i] = v;
                }
            }
        }
        if !g.iter().all(|v| v.is_finite()) {
            status = SolveStatus::NonFinite;
            break;
        }
        // BFGS update of the inverse Hessian with the last accepted step.
        if prm.bfgs {
            match hinv.as_mut() {
                None => hinv = invert_pd(&h),
                Some(hi_m) => {
                    let s: [f64; N] = std::array::from_fn(|i| p[i] - sol_prev(&sol, i));
                    let y: [f64; N] = std::array::from_fn(|i| g[i] - last_g[i]);
                    bfgs_update(hi_m, &s, &y);
                }
            }
        }
        last_g = g;
        // Search direction: Newton if positive definite, else steepest descent (scaled).
        let newton = if prm.bfgs { hinv } else { invert_pd(&h) };
        let dir: [f64; N] = match newton {
            Some(hi_m) => std::array::from_fn(|i| -(0..N).map(|k| hi_m[i][k] * g[k]).sum::<f64>()),
            None => {
                sol.steepest_descent_steps += 1;
                std::array::from_fn(|i| -g[i] / s_p[i].max(1e-9))
            }
        };
        sol.p = p; // previous iterate, for the BFGS step
        // Backtracking line search, Algorithm 2.
        let mut alpha = prm.alpha_init;
        let mut accepted = None;
        for _ in 0..=prm.max_backtracking {
            if evals >= prm.max_evaluations {
                break;
            }
            let trial = clamp(std::array::from_fn(|i| p[i] + alpha * dir[i]), &lo, &hi);
            let step: [f64; N] = std::array::from_fn(|i| trial[i] - p[i]);
            let slope: f64 = (0..N).map(|i| g[i] * step[i]).sum();
            let jt = eval(&trial, &mut evals);
            if jt < j + prm.c_armijo * slope {
                accepted = Some((trial, jt, step));
                break;
            }
            alpha *= prm.rho;
        }
        sol.iterations += 1;
        match accepted {
            Some((trial, jt, step)) => {
                p = trial;
                j = jt;
                if let Some(t) = trace.as_deref_mut() {
                    t.push(p, j);
                }
                let len = step.iter().map(|v| v * v).sum::<f64>().sqrt();
                if len < prm.tolerance_m {
                    status = SolveStatus::Converged;
                    break;
                }
            }
            None => {
                // A (numerically) zero gradient is convergence, not failure.
                let gn = g.iter().map(|v| v.abs()).fold(0.0, f64::max);
                status = if gn * prm.tolerance_m < 1e-12 { SolveStatus::Converged } else { SolveStatus::NoDecrease };
                break;
            }
        }
    }
    sol.p = p;
    sol.cost = j;
    sol.evaluations = evals;
    sol.status = status;
    sol
}

fn sol_prev<const N: usize>(s: &Solution<N>, i: usize) -> f64 {
    s.p[i]
}

/// Inverse of a symmetric matrix if it is positive definite (Cholesky test), else `None`.
fn invert_pd<const N: usize>(h: &[[f64; N]; N]) -> Option<[[f64; N]; N]> {
    let m = nalgebra::SMatrix::<f64, N, N>::from_fn(|i, k| h[i][k]);
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let ch = m.cholesky()?;
    // Reject nearly singular curvature (relative to the largest diagonal entry).
    let l = ch.l();
    let dmax = (0..N).map(|i| m[(i, i)].abs()).fold(0.0, f64::max);
    if (0..N).any(|i| l[(i, i)] * l[(i, i)] <= 1e-9 * dmax.max(1e-300)) {
        return None;
    }
    let inv = ch.inverse();
    Some(std::array::from_fn(|i| std::array::from_fn(|k| inv[(i, k)])))
}

/// BFGS update of an inverse Hessian `H` with step `s` and gradient change `y` (Nocedal and
/// Wright 2006, (6.17)); skipped when the curvature condition `sᵀy > 0` fails.
fn bfgs_update<const N: usize>(h: &mut [[f64; N]; N], s: &[f64; N], y: &[f64; N]) {
    let sy: f64 = (0..N).map(|i| s[i] * y[i]).sum();
    if sy.is_nan() || sy <= 1e-12 {
        return;
    }
    let r = 1.0 / sy;
    let hy: [f64; N] = std::array::from_fn(|i| (0..N).map(|k| h[i][k] * y[k]).sum());
    let yhy: f64 = (0..N).map(|i| y[i] * hy[i]).sum();
    let mut out = *h;
    for i in 0..N {
        for k in 0..N {
            out[i][k] += -r * (hy[i] * s[k] + s[i] * hy[k]) + (r * r * yhy + r) * s[i] * s[k];
        }
    }
    *h = out;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn newton_finds_the_minimum_of_a_quadratic_in_one_step() {
        let f = |p: &[f64; 1]| 2.0 * (p[0] - 0.13).powi(2) + 1.0;
        let s = minimize(f, [0.0], [-1.0], [1.0], [1.0], &NewtonParams::default(), None);
        assert!((s.p[0] - 0.13).abs() < 1e-9, "{s:?}");
        assert!(s.iterations <= 2);
    }

    #[test]
    fn the_box_bounds_the_result() {
        let f = |p: &[f64; 2]| (p[0] - 2.0).powi(2) + (p[1] + 0.05).powi(2) + p[0] * p[1];
        let s = minimize(f, [0.0, 0.0], [-0.3, -0.3], [0.3, 0.3], [1.0, 1.0], &NewtonParams::default(), None);
        assert!(s.p[0] <= 0.3 + 1e-12 && s.p[0] > 0.29, "{s:?}");
    }

    #[test]
    fn concave_regions_fall_back_to_steepest_descent() {
        // −cos has negative curvature at 3: Newton would climb, steepest descent goes down.
        let f = |p: &[f64; 1]| -(p[0]).cos();
        let prm = NewtonParams { max_iterations: 20, max_evaluations: 200, ..Default::default() };
        let s = minimize(f, [2.0], [-4.0], [4.0], [1.0], &prm, None);
        assert!(s.steepest_descent_steps >= 1);
        assert!(s.p[0].abs() < 1e-3, "{s:?}");
    }

    #[test]
    fn bfgs_needs_fewer_evaluations_in_2d() {
        let f = |p: &[f64; 2]| (p[0] - 0.1).powi(2) * 3.0 + (p[1] + 0.05).powi(2) + 0.5 * p[0] * p[1] + 0.2 * p[0].powi(4);
        let prm = NewtonParams { max_iterations: 6, max_evaluations: 200, ..Default::default() };
        let n = minimize(f, [0.0, 0.0], [-1.0; 2], [1.0; 2], [1.0; 2], &prm, None);
        let b = minimize(f, [0.0, 0.0], [-1.0; 2], [1.0; 2], [1.0; 2], &NewtonParams { bfgs: true, ..prm }, None);
        assert!((n.p[0] - b.p[0]).abs() < 1e-3 && (n.p[1] - b.p[1]).abs() < 1e-3, "{n:?} {b:?}");
        assert!(b.evaluations / b.iterations.max(1) < n.evaluations / n.iterations.max(1), "{n:?} {b:?}");
    }

    #[test]
    fn a_non_finite_cost_is_reported() {
        let s = minimize(|_: &[f64; 1]| f64::NAN, [0.0], [-1.0], [1.0], [1.0], &NewtonParams::default(), None);
        assert_eq!(s.status, SolveStatus::NonFinite);
        assert_eq!(s.p, [0.0]);
    }
}
