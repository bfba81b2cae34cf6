//! Newton's method with central-difference derivatives, a positive-definiteness safeguard and
//! the backtracking line search of Algorithm 2 (thesis 6.4.1, (6.11)–(6.15); 6.4.2, (6.24),
//! (6.25)), for costs of one or two parameters evaluated by a shooting integration.
//!
//! Plain Rust: the cost is any `FnMut(&[f64; N]) -> f64` (one call = one integration of the
//! prediction model, "evaluation"; [`minimize`]) or an [`Objective`] that can also evaluate
//! several points in one pass ([`minimize_batched`]: the central-difference points of an
//! iteration, and at the start the initial guess with the first iteration's points — they do
//! not depend on each other's costs; the iterates are those of one-by-one evaluation, tested),
//! the feasible set `P` a box. An objective whose one call evaluates several points for about
//! the price of one ([`Objective::lanes`]: a vector pass, four lanes) gets the line search's
//! trial together with the points the solve will probably ask for next — the next iteration's
//! central differences around the trial (used when the trial is accepted, the usual case) and
//! the next backtracking trials — and the solve takes those costs from the pass when it needs
//! them: the same iterates, costs and counts (`evaluations` counts the points the algorithm
//! uses, as one-by-one evaluation would), fewer passes. Every trial point is clamped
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

impl<const N: usize> Solution<N> {
    /// The result of a solve that could not start (no prepared problem): `p`, infinite costs,
    /// no evaluations, [`SolveStatus::NonFinite`].
    pub fn unsolved(p: [f64; N]) -> Self {
        Solution {
            p,
            cost0: f64::INFINITY,
            cost: f64::INFINITY,
            iterations: 0,
            evaluations: 0,
            steepest_descent_steps: 0,
            status: SolveStatus::NonFinite,
        }
    }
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

/// A cost function of `N` parameters for [`minimize_batched`]. `costs` evaluates several
/// points; its results must be those of `cost` at each point (the default calls it point by
/// point), so that the solve does not depend on how the points are grouped.
pub trait Objective<const N: usize> {
    fn cost(&mut self, p: &[f64; N]) -> f64;

    /// `out[i] = cost(&ps[i])` (`out.len() == ps.len()`).
    fn costs(&mut self, ps: &[[f64; N]], out: &mut [f64]) {
        for (o, p) in out.iter_mut().zip(ps) {
            *o = self.cost(p);
        }
    }

    /// Points one [`costs`](Self::costs) call evaluates for about the price of one (default
    /// 1: each point costs its own evaluation). With more, [`minimize_batched`] fills the
    /// line search's call with the points the solve will probably ask for next (module doc).
    fn lanes(&self) -> usize {
        1
    }
}

/// Costs a solve already has from the extra points of a line-search call, by the points' bits.
struct Known<const N: usize> {
    p: [[u64; N]; MAX_BATCH],
    j: [f64; MAX_BATCH],
    len: usize,
}

impl<const N: usize> Known<N> {
    fn new() -> Self {
        Known { p: [[0; N]; MAX_BATCH], j: [0.0; MAX_BATCH], len: 0 }
    }

    fn put(&mut self, p: &[f64; N], j: f64) {
        self.p[self.len % MAX_BATCH] = p.map(f64::to_bits);
        self.j[self.len % MAX_BATCH] = j;
        self.len += 1;
    }

    fn get(&self, p: &[f64; N]) -> Option<f64> {
        let bits = p.map(f64::to_bits);
        (0..self.len.min(MAX_BATCH)).find(|&k| self.p[k] == bits).map(|k| self.j[k])
    }
}

/// A closure as an [`Objective`] evaluated point by point.
pub struct Sequential<F>(pub F);

impl<const N: usize, F: FnMut(&[f64; N]) -> f64> Objective<N> for Sequential<F> {
    fn cost(&mut self, p: &[f64; N]) -> f64 {
        (self.0)(p)
    }
}

/// Most central-difference points of one iteration (`2N + 2N(N−1)` for `N ≤ 2`, plus the
/// initial guess in the first batch).
const MAX_BATCH: usize = 9;

/// The central-difference points of (6.12), (6.13) / (6.24) around `p` in the order they were
/// evaluated one by one: `p ± δ e_i` for each `i`, then, with `mixed`, `p + δ(±e_i ± e_k)` in
/// the order `(+,+), (−,−), (+,−), (−,+)` for each pair `i < k`. Returns the count.
fn fd_points<const N: usize>(p: &[f64; N], d: f64, mixed: bool, out: &mut [[f64; N]; MAX_BATCH]) -> usize {
    let mut n = 0;
    for i in 0..N {
        let mut pp = *p;
        pp[i] += d;
        let mut pm = *p;
        pm[i] -= d;
        out[n] = pp;
        out[n + 1] = pm;
        n += 2;
    }
    if mixed {
        for i in 0..N {
            for k in (i + 1)..N {
                for (si, sk) in [(1.0, 1.0), (-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0)] {
                    let mut q = *p;
                    q[i] += si * d;
                    q[k] += sk * d;
                    out[n] = q;
                    n += 1;
                }
            }
        }
    }
    n
}

/// Minimises `cost` over the box `[lo, hi]` from `p0` (module doc), evaluating point by
/// point. `s_p` is the diagonal of the regularisation weight (steepest-descent scaling).
/// `trace` receives the iterates.
pub fn minimize<const N: usize>(
    cost: impl FnMut(&[f64; N]) -> f64,
    p0: [f64; N],
    lo: [f64; N],
    hi: [f64; N],
    s_p: [f64; N],
    prm: &NewtonParams,
    trace: Option<&mut Iterates<N>>,
) -> Solution<N> {
    minimize_batched(&mut Sequential(cost), p0, lo, hi, s_p, prm, trace)
}

/// [`minimize`] with the points that do not depend on each other's costs evaluated together
/// ([`Objective::costs`]): each iteration's central-difference points, and the initial guess
/// with the first iteration's points (computed only if the first iteration will run; when the
/// guess's cost turns out non-finite they are not used). The iterates, costs, counts and
/// status are those of [`minimize`] (`evaluations` counts what the algorithm uses).
pub fn minimize_batched<const N: usize>(
    obj: &mut impl Objective<N>,
    p0: [f64; N],
    lo: [f64; N],
    hi: [f64; N],
    s_p: [f64; N],
    prm: &NewtonParams,
    mut trace: Option<&mut Iterates<N>>,
) -> Solution<N> {
    assert!(2 * N + 2 * N * N.saturating_sub(1) < MAX_BATCH, "minimize: at most two parameters");
    let fin = |j: f64| if j.is_finite() { j } else { f64::INFINITY };
    let d = prm.delta_m;
    let fd_evals = (2 * N + 2 * N * (N - 1)) as u32;
    let grad_evals = (2 * N) as u32;
    let mut evals = 0u32;
    let mut p = clamp(p0, &lo, &hi);
    let lanes = obj.lanes().min(MAX_BATCH);
    let mut known = Known::<N>::new();
    // The first iteration's points, evaluated with the guess when that iteration will run
    // (the budget test at the top of the loop below passes with one evaluation done).
    let mut pts = [[0.0; N]; MAX_BATCH];
    let mut vals = [0.0; MAX_BATCH];
    let mut pending = false;
    let mut j = if prm.max_iterations > 0 && 1 + fd_evals < prm.max_evaluations {
        let mut all = [[0.0; N]; MAX_BATCH];
        all[0] = p;
        let mut fd = [[0.0; N]; MAX_BATCH];
        let n = fd_points(&p, d, true, &mut fd);
        all[1..=n].copy_from_slice(&fd[..n]);
        let mut out = [0.0; MAX_BATCH];
        obj.costs(&all[..=n], &mut out[..=n]);
        pts = fd;
        vals[..n].copy_from_slice(&out[1..=n]);
        pending = true;
        out[0]
    } else {
        obj.cost(&p)
    };
    j = fin(j);
    evals += 1;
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
    // BFGS: inverse Hessian approximation.
    let mut hinv: Option<[[f64; N]; N]> = None;
    let mut last_g = [0.0; N];
    let mut status = SolveStatus::MaxIterations;
    for _ in 0..prm.max_iterations {
        let use_fd_hessian = !(prm.bfgs && hinv.is_some());
        let need = if use_fd_hessian { fd_evals } else { grad_evals };
        if evals + need + 1 > prm.max_evaluations {
            status = SolveStatus::MaxEvaluations;
            break;
        }
        // Central differences (6.12), (6.13), (6.24). Points outside the box are evaluated
        // anyway: the model is defined there, only the result is bounded.
        if !std::mem::take(&mut pending) {
            let n = fd_points(&p, d, use_fd_hessian, &mut pts);
            let mut have = 0;
            while have < n {
                let Some(v) = known.get(&pts[have]) else { break };
                vals[have] = v;
                have += 1;
            }
            if have < n {
                obj.costs(&pts[..n], &mut vals[..n]);
            }
        }
        evals += need;
        let v = |k: usize| fin(vals[k]);
        let mut g = [0.0; N];
        let mut h = [[0.0; N]; N];
        for i in 0..N {
            let (jp, jm) = (v(2 * i), v(2 * i + 1));
            g[i] = (jp - jm) / (2.0 * d);
            h[i][i] = (jp - 2.0 * j + jm) / (d * d);
        }
        if use_fd_hessian {
            let mut m = 2 * N;
            // (i, k) index both the symmetric Hessian and the order of the points.
            #[allow(clippy::needless_range_loop)]
            for i in 0..N {
                for k in (i + 1)..N {
                    let val = (v(m) + v(m + 1) - v(m + 2) - v(m + 3)) / (4.0 * d * d);
                    h[i][k] = val;
                    h[k][i] = val;
                    m += 4;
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
            let jt = fin(match known.get(&trial) {
                Some(v) => v,
                None if lanes > 1 => {
                    // The trial, the next iteration's central-difference points around it
                    // (used if it is accepted), then the next trials of this search.
                    let mut batch = [[0.0; N]; MAX_BATCH];
                    batch[0] = trial;
                    let mut m = 1;
                    let mut fd = [[0.0; N]; MAX_BATCH];
                    let nf = fd_points(&trial, d, !(prm.bfgs && hinv.is_some()), &mut fd);
                    if m + nf <= lanes {
                        batch[m..m + nf].copy_from_slice(&fd[..nf]);
                        m += nf;
                    }
                    let mut a = alpha;
                    while m < lanes {
                        a *= prm.rho;
                        batch[m] = clamp(std::array::from_fn(|i| p[i] + a * dir[i]), &lo, &hi);
                        m += 1;
                    }
                    let mut out = [0.0; MAX_BATCH];
                    obj.costs(&batch[..m], &mut out[..m]);
                    for k in 1..m {
                        known.put(&batch[k], out[k]);
                    }
                    out[0]
                }
                None => obj.cost(&trial),
            });
            evals += 1;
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

    /// Batched evaluation (each iteration's central-difference points together, the guess
    /// with the first iteration's points) gives bitwise the solve of one-by-one evaluation:
    /// 1-D and 2-D, Newton and BFGS, small budgets, a non-finite guess, a concave start.
    #[test]
    fn batched_evaluation_gives_the_sequential_solve_bitwise() {
        struct Reversed<F> {
            f: F,
            batches: Vec<usize>,
            lanes: usize,
            calls: usize,
        }
        impl<const N: usize, F: FnMut(&[f64; N]) -> f64> Objective<N> for Reversed<F> {
            fn cost(&mut self, p: &[f64; N]) -> f64 {
                self.calls += 1;
                (self.f)(p)
            }
            fn costs(&mut self, ps: &[[f64; N]], out: &mut [f64]) {
                self.calls += 1;
                self.batches.push(ps.len());
                for i in (0..ps.len()).rev() {
                    out[i] = (self.f)(&ps[i]);
                }
            }
            fn lanes(&self) -> usize {
                self.lanes
            }
        }
        fn same<const N: usize>(a: &Solution<N>, b: &Solution<N>) -> bool {
            let bits = |s: &Solution<N>| (s.p.map(f64::to_bits), s.cost0.to_bits(), s.cost.to_bits());
            bits(a) == bits(b)
                && (a.iterations, a.evaluations, a.steepest_descent_steps, a.status)
                    == (b.iterations, b.evaluations, b.steepest_descent_steps, b.status)
        }
        let f1 = |p: &[f64; 1]| -(3.0 * p[0]).cos() + 0.3 * p[0] * p[0] + 0.05 * p[0].powi(3);
        let f2 =
            |p: &[f64; 2]| (p[0] - 0.1).powi(2) * 3.0 + (p[1] + 0.05).powi(2) + 0.5 * p[0] * p[1] + 0.2 * p[0].powi(4) - (2.0 * p[1]).cos();
        let mut cases = 0;
        let mut batched_points = 0;
        // Calls of the objective with one lane and with four (the line search's calls then
        // carry the next points; fewer calls, the same solve).
        let mut calls = [0usize; 2];
        for max_evaluations in [3, 4, 5, 7, 12, 40, 200] {
            for max_iterations in [0, 1, 4, 20] {
                for bfgs in [false, true] {
                    let prm = NewtonParams { max_evaluations, max_iterations, bfgs, ..Default::default() };
                    for p0 in [-1.3, 0.0, 0.4, 2.0] {
                        for (li, lanes) in [1, 4].into_iter().enumerate() {
                            let seq = minimize(f1, [p0], [-2.0], [2.5], [0.6], &prm, None);
                            let mut r = Reversed { f: f1, batches: Vec::new(), lanes, calls: 0 };
                            let bat = minimize_batched(&mut r, [p0], [-2.0], [2.5], [0.6], &prm, None);
                            assert!(same(&seq, &bat), "{prm:?} {p0} {lanes}: {seq:?} vs {bat:?}");
                            batched_points += r.batches.iter().sum::<usize>();
                            calls[li] += r.calls;
                            let seq = minimize(f2, [p0, -p0], [-2.0; 2], [2.5; 2], [0.6, 1.0], &prm, None);
                            let mut r = Reversed { f: f2, batches: Vec::new(), lanes, calls: 0 };
                            let bat = minimize_batched(&mut r, [p0, -p0], [-2.0; 2], [2.5; 2], [0.6, 1.0], &prm, None);
                            assert!(same(&seq, &bat), "{prm:?} {p0} {lanes}: {seq:?} vs {bat:?}");
                            calls[li] += r.calls;
                            cases += 2;
                        }
                    }
                }
            }
        }
        assert!(calls[1] * 10 < calls[0] * 9, "four lanes: {} calls, one: {}", calls[1], calls[0]);
        let nan = |_: &[f64; 1]| f64::NAN;
        let mut r = Reversed { f: nan, batches: Vec::new(), lanes: 1, calls: 0 };
        let bat = minimize_batched(&mut r, [0.0], [-1.0], [1.0], [1.0], &NewtonParams::default(), None);
        assert!(same(&minimize(nan, [0.0], [-1.0], [1.0], [1.0], &NewtonParams::default(), None), &bat));
        assert_eq!(r.batches, vec![3], "the guess goes with the first iteration's points");
        assert_eq!(cases, 7 * 4 * 2 * 4 * 2 * 2);
        assert!(batched_points >= 500, "{batched_points} points went through batches");
    }
}
