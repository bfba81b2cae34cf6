//! Problem B, CoG trajectory optimisation by the conjugate-gradient method (thesis section
//! 6.5.1, (6.35)–(6.47), Table 6.3).
//!
//! The reduced model (4.24) is extended by the CoG modification with acceleration input,
//! (6.35): `z_e = [z, φ, ż, φ̇, Δx_b, Δẋ_b]`, `d/dt [Δx_b, Δẋ_b] = [Δẋ_b, u]`, where the body
//! trajectory of the planned motion becomes `x_b + Δx_b`, `ẋ_b + Δẋ_b`, `ẍ_b + u` (in the
//! model's frame, rotated by φ). The cost (6.36) with the state error (6.37)
//! `Δz_e = z_e − [0, 0, 0, 0, p, 0]` penalises the CoG modification only relative to the
//! footstep modification `p`, which comes from the heuristic (6.47).
//!
//! Discretisation: explicit Euler with step `Δt` on the planned motion's grid, `u` piecewise
//! constant, the running cost summed with the rectangle rule. The costate recursion is the
//! exact adjoint of that discrete system — the discrete form of (6.38)–(6.40):
//! `ψ_N = S_z Δz_N`, `ψ_k = ψ_{k+1} + Δt (Q Δz_k + A_kᵀ ψ_{k+1})`, and the gradient (6.43)
//! `g_k = R u_k + B_kᵀ ψ_{k+1}` is then exactly `(1/Δt) ∂J/∂u_k` of the discrete cost (tested
//! against finite differences), so the line search sees the function whose gradient it uses.
//! `A_k`, `B_k` are the analytic Jacobians of [`prediction::gradient`](crate::prediction::gradient)
//! (state gradient (4.42), CoG gradients (4.49)–(4.51)); the model's saturation should be
//! the smooth one (4.45) for the gradient to be exact.
//!
//! Iteration (6.44)–(6.46): search direction `s^k = −g^k + β^k s^{k−1}` with the
//! Fletcher–Reeves factor `β^k = (g^k, g^k)/(g^{k−1}, g^{k−1})` (`(a, b) = Σ a_k b_k Δt`), or
//! plain steepest descent (`β = 0`) for comparison; step length by backtracking with the
//! sufficient-decrease condition of Algorithm 2 (each search from `alpha0`; starting from twice
//! the previous step saved a third of the evaluations but slowed the convergence on the
//! section 6.5.1 example from 1 % in 6 iterations to 1.2 % after 8); the input is projected onto
//! `U = [u_min, u_max]` (the experiments clip to `[−3, 3]`). A direction that is not a descent
//! direction restarts with steepest descent.
//!
//! Everything works on buffers sized at construction; [`CogOptimizer::solve`] does not
//! allocate.

use crate::prediction::gradient::{Differentiable, input_col};
use crate::prediction::input::{PlanarSample, PredictionInput};
use crate::prediction::reduced::ReducedModel;
use nalgebra::{SMatrix, SVector, Vector4};
use serde::{Deserialize, Serialize};

/// Extended state `[z, φ, ż, φ̇, Δx_b, Δẋ_b]` of (6.35).
pub type ExtState = SVector<f64, 6>;

/// Weights and settings of Problem B (defaults: Table 6.3 and section 6.5.1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CogParams {
    /// Diagonal of `Q` (Table 6.3).
    pub q: [f64; 6],
    /// Diagonal of `S_z` (Table 6.3).
    pub s_z: [f64; 6],
    /// `R` (Table 6.3).
    pub r: f64,
    /// Heuristic factor `k_step,b` of (6.47) (Table 6.3).
    pub k_step_b: f64,
    /// Input bounds `U`, m/s² (the experiments clip `u` to `[−3, 3]`).
    pub u_min: f64,
    pub u_max: f64,
    /// Conjugate gradient (Fletcher–Reeves) or steepest descent.
    pub conjugate: bool,
    /// Iterations per solve.
    pub max_iterations: usize,
    /// Backtracking: initial step, shrink factor, sufficient-decrease constant, max trials.
    /// The thesis gives no initial step for Problem B; 0.02 (our choice) needs 23 cost
    /// evaluations for three iterations on the section 6.5.1 example and reaches a lower cost
    /// after them than 1.0 (30 evaluations; J_B 2945 vs 3091).
    pub alpha0: f64,
    pub shrink: f64,
    pub armijo_c: f64,
    pub max_backtracks: usize,
}

impl Default for CogParams {
    fn default() -> Self {
        CogParams {
            q: [1.0, 1000.0, 1.0, 1.0, 2500.0, 3000.0],
            s_z: [1.0, 1500.0, 1.0, 1000.0, 2500.0, 5000.0],
            r: 1.0,
            k_step_b: 0.75,
            u_min: -3.0,
            u_max: 3.0,
            conjugate: true,
            max_iterations: 15,
            alpha0: 0.02,
            shrink: 0.5,
            armijo_c: 1e-4,
            max_backtracks: 30,
        }
    }
}

/// Result of one solve.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CogReport {
    /// Iterations done (the cost series is [`CogOptimizer::costs`], `iterations + 1` long).
    pub iterations: usize,
    /// Forward integrations (cost evaluations), including those of the line search.
    pub evaluations: usize,
    /// Footstep parameter `p` used, m.
    pub p_m: f64,
    /// The last line search found no decrease (converged or stuck).
    pub stalled: bool,
}

/// The optimiser with its buffers (module doc).
pub struct CogOptimizer {
    pub params: CogParams,
    dt: f64,
    n: usize,
    /// Input trajectory `u_k`, `k = 0..n`.
    pub u: Vec<f64>,
    trial: Vec<f64>,
    g: Vec<f64>,
    g_prev: Vec<f64>,
    dir: Vec<f64>,
    /// States `z_e,k`, `k = 0..=n`, of the current input.
    pub states: Vec<ExtState>,
    a: Vec<SMatrix<f64, 6, 6>>,
    b: Vec<ExtState>,
    /// Cost after each iteration (index 0: the initial input).
    pub costs: Vec<f64>,
}

fn modified(s: &PlanarSample, z: &ExtState, u: f64) -> PlanarSample {
    let mut m = *s;
    m.body.x += z[4];
    m.body.xd += z[5];
    m.body.xdd += u;
    m
}

impl CogOptimizer {
    /// An optimiser for `n` steps of `dt_s` (the input grid must have at least `n + 1`
    /// samples).
    pub fn new(params: CogParams, dt_s: f64, n: usize) -> Self {
        let cap = params.max_iterations + 1;
        CogOptimizer {
            params,
            dt: dt_s,
            n,
            u: vec![0.0; n],
            trial: vec![0.0; n],
            g: vec![0.0; n],
            g_prev: vec![0.0; n],
            dir: vec![0.0; n],
            states: vec![ExtState::zeros(); n + 1],
            a: vec![SMatrix::zeros(); n],
            b: vec![ExtState::zeros(); n],
            costs: Vec::with_capacity(cap),
        }
    }

    /// The state error (6.37).
    fn error(z: &ExtState, p: f64) -> ExtState {
        let mut e = *z;
        e[4] -= p;
        e
    }

    fn running(&self, z: &ExtState, u: f64, p: f64) -> f64 {
        let e = Self::error(z, p);
        0.5 * (0..6).map(|i| self.params.q[i] * e[i] * e[i]).sum::<f64>() + 0.5 * self.params.r * u * u
    }

    fn terminal(&self, z: &ExtState, p: f64) -> f64 {
        let e = Self::error(z, p);
        0.5 * (0..6).map(|i| self.params.s_z[i] * e[i] * e[i]).sum::<f64>()
    }

    /// One Euler step of (6.35) for input `u`; with `jac`, also `A = ∂f_e/∂z_e` and
    /// `B = ∂f_e/∂u`.
    fn step(
        model: &ReducedModel,
        s: &PlanarSample,
        z: &ExtState,
        u: f64,
        dt: f64,
        jac: Option<(&mut SMatrix<f64, 6, 6>, &mut ExtState)>,
    ) -> ExtState {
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

    /// Cost (6.36) of the input `u` (length `n`) from the reduced state `x0` with no initial
    /// CoG modification, for footstep parameter `p`.
    pub fn cost(&self, model: &ReducedModel, input: &PredictionInput, x0: &Vector4<f64>, u: &[f64], p: f64) -> f64 {
        if u.len() < self.n || input.samples.len() <= self.n {
            return f64::INFINITY;
        }
        self.cost_of(model, input, &ExtState::new(x0[0], x0[1], x0[2], x0[3], 0.0, 0.0), u, p)
    }

    /// Cost of the current `u` and its gradient `g_k = (1/Δt) ∂J/∂u_k` (module doc), read
    /// with [`gradient`](Self::gradient).
    pub fn evaluate(&mut self, model: &ReducedModel, input: &PredictionInput, x0: &Vector4<f64>, p: f64) -> f64 {
        if input.samples.len() <= self.n {
            return f64::INFINITY;
        }
        self.cost_and_gradient(model, input, &ExtState::new(x0[0], x0[1], x0[2], x0[3], 0.0, 0.0), p)
    }

    /// The gradient of the last [`evaluate`](Self::evaluate) or iteration.
    pub fn gradient(&self) -> &[f64] {
        &self.g
    }

    /// Number of input steps `n`.
    pub fn steps(&self) -> usize {
        self.n
    }

    /// Cost (6.36) of input `u` from `z0` (no Jacobians, states not stored).
    fn cost_of(&self, model: &ReducedModel, input: &PredictionInput, z0: &ExtState, u: &[f64], p: f64) -> f64 {
        let mut z = *z0;
        let mut j = 0.0;
        for (k, uk) in u.iter().enumerate().take(self.n) {
            j += self.dt * self.running(&z, *uk, p);
            z = Self::step(model, &input.samples[k], &z, *uk, self.dt, None);
            if !z.iter().all(|v| v.is_finite()) {
                return f64::INFINITY;
            }
        }
        j + self.terminal(&z, p)
    }

    /// Forward pass with Jacobians and cost, then the backward costate pass and the
    /// gradient `g_k` (module doc). Returns the cost.
    fn cost_and_gradient(&mut self, model: &ReducedModel, input: &PredictionInput, z0: &ExtState, p: f64) -> f64 {
        let dt = self.dt;
        self.states[0] = *z0;
        let mut j = 0.0;
        for k in 0..self.n {
            let z = self.states[k];
            j += dt * self.running(&z, self.u[k], p);
            let (a, b) = (&mut self.a[k], &mut self.b[k]);
            self.states[k + 1] = Self::step(model, &input.samples[k], &z, self.u[k], dt, Some((a, b)));
        }
        let zn = self.states[self.n];
        j += self.terminal(&zn, p);
        // Costate (6.38)–(6.40), discrete adjoint.
        let en = Self::error(&zn, p);
        let mut psi = ExtState::from_fn(|i, _| self.params.s_z[i] * en[i]);
        for k in (0..self.n).rev() {
            // g_k = R u_k + B_kᵀ ψ_{k+1} (6.43).
            self.g[k] = self.params.r * self.u[k] + self.b[k].dot(&psi);
            let e = Self::error(&self.states[k], p);
            let qe = ExtState::from_fn(|i, _| self.params.q[i] * e[i]);
            psi += (qe + self.a[k].transpose() * psi) * dt;
        }
        j
    }

    /// The heuristic footstep parameter (6.47) from the uncontrolled prediction: the absolute
    /// (inertial) CoG position and velocity errors at the end of the horizon,
    /// `Δ_I x_c = x_c cos φ + z_c sin φ − x_c`, `ω = √(g / z_c)`.
    pub fn heuristic_p(&self, model: &ReducedModel, input: &PredictionInput, z0: &ExtState) -> f64 {
        let mut z = *z0;
        for k in 0..self.n {
            z = Self::step(model, &input.samples[k], &z, 0.0, self.dt, None);
        }
        let c = &input.samples[self.n.min(input.samples.len() - 1)].cog;
        let (s, co) = z[1].sin_cos();
        let dx = c.x * co + c.z * s - c.x;
        let dxd = c.xd * co + c.zd * s + z[3] * (-c.x * s + c.z * co) - c.xd;
        let omega = (model.params().gravity_m_per_s2 / c.z.max(0.1)).sqrt();
        let p = self.params.k_step_b * (dx + dxd / omega);
        if p.is_finite() { p } else { 0.0 }
    }

    /// Runs the iteration (6.44)–(6.46) from the current `u` (zero, or a warm start) for the
    /// initial reduced-model state `x0` (e.g. from Algorithm 1) with no initial CoG
    /// modification, footstep parameter `p` (`None`: the heuristic (6.47)). `costs` holds
    /// the cost series.
    pub fn solve(&mut self, model: &ReducedModel, input: &PredictionInput, x0: &Vector4<f64>, p: Option<f64>) -> CogReport {
        let z0 = ExtState::new(x0[0], x0[1], x0[2], x0[3], 0.0, 0.0);
        let mut rep = CogReport::default();
        if input.samples.len() <= self.n {
            rep.stalled = true;
            return rep;
        }
        let p = p.unwrap_or_else(|| self.heuristic_p(model, input, &z0));
        rep.p_m = p;
        self.costs.clear();
        let (lo, hi) = (self.params.u_min, self.params.u_max);
        for v in self.u.iter_mut() {
            *v = v.clamp(lo, hi);
        }
        let mut cost = self.cost_and_gradient(model, input, &z0, p);
        rep.evaluations += 1;
        self.costs.push(cost);
        let mut gg_prev = 0.0;
        for it in 0..self.params.max_iterations {
            let gg: f64 = self.g.iter().map(|g| g * g).sum::<f64>() * self.dt;
            let beta = if self.params.conjugate && it > 0 && gg_prev > 0.0 { gg / gg_prev } else { 0.0 };
            for k in 0..self.n {
                self.dir[k] = -self.g[k] + beta * self.dir[k];
            }
            let mut slope: f64 = self.g.iter().zip(&self.dir).map(|(g, d)| g * d).sum::<f64>() * self.dt;
            if slope >= 0.0 {
                // Not a descent direction: restart with steepest descent.
                for k in 0..self.n {
                    self.dir[k] = -self.g[k];
                }
                slope = -gg;
            }
            gg_prev = gg;
            self.g_prev.copy_from_slice(&self.g);
            // Backtracking (6.46), Algorithm 2's sufficient decrease.
            let mut alpha = self.params.alpha0;
            let mut accepted = None;
            for _ in 0..self.params.max_backtracks {
                for k in 0..self.n {
                    self.trial[k] = (self.u[k] + alpha * self.dir[k]).clamp(lo, hi);
                }
                let c = self.cost_of(model, input, &z0, &self.trial, p);
                rep.evaluations += 1;
                if c <= cost + self.params.armijo_c * alpha * slope {
                    accepted = Some(c);
                    break;
                }
                alpha *= self.params.shrink;
            }
            let Some(_) = accepted else {
                rep.stalled = true;
                break;
            };
            self.u.copy_from_slice(&self.trial);
            cost = self.cost_and_gradient(model, input, &z0, p);
            rep.evaluations += 1;
            self.costs.push(cost);
            rep.iterations = it + 1;
        }
        rep
    }

    /// Shifts the solution by `shift` steps for a warm start (MPC, (6.81)), filling with
    /// zeros.
    pub fn shift(&mut self, shift: usize) {
        let n = self.n;
        let s = shift.min(n);
        self.u.copy_within(s..n, 0);
        for v in self.u[n - s..].iter_mut() {
            *v = 0.0;
        }
        for v in self.dir.iter_mut() {
            *v = 0.0;
        }
    }
}
