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
//! sufficient-decrease condition of Algorithm 2 on the grid `alpha0 · shrink^i`, each search
//! starting two halvings above the previous accepted step, the skipped larger steps tried last
//! ([`CogParams::restart_above_previous`]; a plain start at twice the previous step, off that
//! order, saved a third of the evaluations but slowed the convergence on the section 6.5.1
//! example from 1 % in 6 iterations to 1.2 % after 8); the input is projected onto
//! `U = [u_min, u_max]` (the experiments clip to `[−3, 3]`). A direction that is not a descent
//! direction restarts with steepest descent.
//!
//! Everything works on buffers sized at construction; [`CogOptimizer::solve`] does not
//! allocate.
//!
//! Work saved without changing a bit of the result (checked against a plain implementation of
//! the same iteration in `blocks/tests/adaptation_problem_b.rs`, bitwise; section 6.5.4 /
//! Table 6.5 give the thesis's budget for this solve):
//! - the line search keeps the states and partial costs of its last trial: the next trial
//!   starts integrating at the first step whose input differs (early in a search most inputs
//!   sit at the bound `U` for both step lengths, so long prefixes are shared);
//! - a trial stops as soon as its partial running cost exceeds the sufficient-decrease
//!   threshold (every term of (6.36) is non-negative for non-negative weights, and
//!   floating-point addition of non-negative terms never decreases a sum, so such a trial
//!   would be rejected anyway);
//! - the accepted trial's states are the next iterate's states (the Jacobian's right-hand side
//!   is the model's, bit for bit), so only the Jacobians `A_k`, `B_k` are evaluated at them —
//!   without the step-to-step dependency of a forward integration, inside the costate pass;
//! - from a cold start (`u = 0`) the uncontrolled prediction of the heuristic (6.47) is the
//!   first forward pass;
//! - the state-independent terms of each sample ([`BodyShiftRow`]: the feet's mass sums, the
//!   body's vertical terms) are computed once per solve; each step only completes the terms the
//!   CoG modification `Δx_b`, `Δẋ_b`, `u` enters (bitwise the row of the modified sample);
//! - the Jacobian carries only the 7 directions (6.35) needs (state, `x_b`, `ẋ_b`, `ẍ_b`)
//!   instead of the 13 of [`ReducedModel::jacobian`], and `A_kᵀψ`, `B_kᵀψ` skip the structural
//!   zeros of the 6×6 `A_k` (the same sums in the same order);
//! - the last iteration does not evaluate the gradient at its result (no direction needs it;
//!   [`CogOptimizer::result_gradient`] computes it on demand).
//!
//! Changed from a search from `alpha0` in every iteration (results differ, convergence tests
//! in `blocks/tests/adaptation_problem_b.rs`): each search starts two halvings above the
//! previous iteration's accepted step ([`CogParams::restart_above_previous`]).
//!
//! `evaluations` counts cost evaluations as the plain iteration does (one per trial step
//! length, however much of it was reused or cut short).

use crate::prediction::input::PredictionInput;
use crate::prediction::reduced::{BodyShiftRow, ReducedModel};
use nalgebra::{SVector, Vector4};
use serde::{Deserialize, Serialize};

/// Extended state `[z, φ, ż, φ̇, Δx_b, Δẋ_b]` of (6.35).
pub type ExtState = SVector<f64, 6>;

/// How the footstep parameter `p` is treated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ParamUpdate {
    /// `p` fixed (given, or the heuristic (6.47)): section 6.5.1, the thesis's final
    /// implementation.
    #[default]
    Fixed,
    /// Algorithm 3 (section 6.5.2): `p` joins `u` in the search, direction from the residual
    /// `g_p = ψ_p(t_a)` (6.63), (6.65), Fletcher–Reeves (6.68) when `conjugate`, one step length
    /// for both (6.66).
    Gradient,
    /// Algorithm 3 with the Newton parameter update (6.80) of section 6.5.3 after each input
    /// update, `∂ψ_p/∂p` by central finite differences.
    Newton,
}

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
    /// evaluations for three iterations on the section 6.5.1 example with every search from
    /// `alpha0` (17 with the default `restart_above_previous`) and reaches a lower cost after
    /// them than 1.0 (30 evaluations; J_B 2945 vs 3091).
    pub alpha0: f64,
    pub shrink: f64,
    pub armijo_c: f64,
    pub max_backtracks: usize,
    /// Where a search starts (our choice; the thesis names Algorithm 2 without an initial
    /// step for Problem B). `Some(m)`: `m` shrink steps above the previous iteration's accepted
    /// step on Algorithm 2's grid `alpha0 · shrink^i`, `i < max_backtracks` (at most at
    /// `alpha0`; the first iteration from `alpha0`); when no step from there down is accepted,
    /// the skipped larger ones are tried from `alpha0` down. The candidates are those of the
    /// search from `alpha0`, so a search fails exactly when that one would, and the step taken
    /// differs from it only when the accepted step grows by more than `shrink^−m` from one
    /// iteration to the next. `None`: every search from `alpha0`. Default `Some(2)`: on the
    /// section 6.5.1 example the first 8 iterations take the steps of the search from `alpha0`
    /// (the same cost series, bitwise) with 17 instead of 23 evaluations for three iterations
    /// (`blocks/tests/adaptation_problem_b.rs`).
    pub restart_above_previous: Option<usize>,
    /// Footstep parameter treatment (Algorithm 3 or fixed).
    pub parameter: ParamUpdate,
    /// The set `P` for `p`, m (`[min, max]`; the block narrows it to its kinematic box).
    pub p_bounds_m: [f64; 2],
    /// Central-difference step for `∂ψ_p/∂p` of (6.80), m.
    pub p_fd_step_m: f64,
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
            restart_above_previous: Some(2),
            parameter: ParamUpdate::Fixed,
            p_bounds_m: [-0.3, 0.3],
            p_fd_step_m: 1e-4,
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
    /// Residual `ψ_p(t_a) = ∂J_B/∂p` (6.63) at the result (0 at the optimum over `p`).
    pub psi_p: f64,
    /// Initial `p⁰` (heuristic (6.47) or given), m.
    pub p0_m: f64,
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
    dir: Vec<f64>,
    /// The line search's last trial (module doc): its inputs, states `0..trial_valid`, partial
    /// running costs (`trial_cost[k]` = sum over steps `< k`) and parameter.
    trial_u: Vec<f64>,
    trial_states: Vec<ExtState>,
    trial_cost: Vec<f64>,
    trial_valid: usize,
    trial_p: f64,
    /// States `z_e,k`, `k = 0..=n`, of the current input.
    pub states: Vec<ExtState>,
    /// The state-independent terms of the input samples `0..n` of the current solve or
    /// evaluation ([`BodyShiftRow`]; module doc).
    rows: Vec<BodyShiftRow>,
    /// `g` is not the gradient at the current `u` (a solve's last iteration skipped it) and
    /// the `p` to compute it with.
    grad_stale: bool,
    result_p: f64,
    /// Cost after each iteration (index 0: the initial input).
    pub costs: Vec<f64>,
    /// `p` after each iteration (index 0: `p⁰`).
    pub ps: Vec<f64>,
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
            dir: vec![0.0; n],
            trial_u: vec![0.0; n],
            trial_states: vec![ExtState::zeros(); n + 1],
            trial_cost: vec![0.0; n + 1],
            trial_valid: 0,
            trial_p: 0.0,
            states: vec![ExtState::zeros(); n + 1],
            rows: Vec::with_capacity(n),
            grad_stale: false,
            result_p: 0.0,
            costs: Vec::with_capacity(cap),
            ps: Vec::with_capacity(cap),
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

    /// One Euler step of (6.35) for input `u` from the sample's [`BodyShiftRow`] `r`:
    /// `z_e + Δt f_e(z_e, u)` with `f_e = [f_r(z_r; x_b + Δx_b, ẋ_b + Δẋ_b, ẍ_b + u), Δẋ_b, u]`.
    #[inline(always)]
    fn step(model: &ReducedModel, r: &BodyShiftRow, z: &ExtState, u: f64, dt: f64) -> ExtState {
        let row = model.shifted_row(r, z[4], z[5], u);
        let f = model.derivative_row(&row, &Vector4::new(z[0], z[1], z[2], z[3])).0;
        let mut d = ExtState::zeros();
        d.fixed_rows_mut::<4>(0).copy_from(&f);
        d[4] = z[5];
        d[5] = u;
        z + d * dt
    }

    /// The rows of `input`'s samples `0..n` (no allocation: the capacity is `n`).
    fn fill_rows(&mut self, model: &ReducedModel, input: &PredictionInput) {
        self.rows.clear();
        self.rows.extend(input.samples[..self.n].iter().map(|s| model.body_shift_row(s)));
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
        self.evaluate_from(model, input, &ExtState::new(x0[0], x0[1], x0[2], x0[3], 0.0, 0.0), p)
    }

    /// The gradient of the last [`evaluate`](Self::evaluate), or after a solve the one its
    /// last iteration started from (a solve does not evaluate the gradient at its result: no
    /// iteration would use it; [`result_gradient`](Self::result_gradient) does).
    pub fn gradient(&self) -> &[f64] {
        &self.g
    }

    /// The gradient `g_k` (6.43) at the current `u` and states: after a solve at its result
    /// (one costate pass on demand, with the solve's input rows and `p`), after an
    /// [`evaluate`](Self::evaluate) its gradient.
    pub fn result_gradient(&mut self, model: &ReducedModel) -> &[f64] {
        if self.grad_stale {
            self.backward(model, self.result_p);
            self.grad_stale = false;
        }
        &self.g
    }

    /// Number of input steps `n`.
    pub fn steps(&self) -> usize {
        self.n
    }

    /// [`cost`](Self::cost) from an extended initial state `z0` (a CoG modification already
    /// applied).
    pub fn cost_from(&self, model: &ReducedModel, input: &PredictionInput, z0: &ExtState, u: &[f64], p: f64) -> f64 {
        if u.len() < self.n || input.samples.len() <= self.n {
            return f64::INFINITY;
        }
        self.cost_of(model, input, z0, u, p)
    }

    /// [`evaluate`](Self::evaluate) from an extended initial state `z0`; the states of the
    /// current `u` are then [`states`](Self::states).
    pub fn evaluate_from(&mut self, model: &ReducedModel, input: &PredictionInput, z0: &ExtState, p: f64) -> f64 {
        if input.samples.len() <= self.n {
            return f64::INFINITY;
        }
        self.fill_rows(model, input);
        self.grad_stale = false;
        self.cost_and_gradient(model, z0, p)
    }

    /// Cost (6.36) of input `u` from `z0` (no Jacobians, states not stored).
    fn cost_of(&self, model: &ReducedModel, input: &PredictionInput, z0: &ExtState, u: &[f64], p: f64) -> f64 {
        let mut z = *z0;
        let mut j = 0.0;
        for (k, uk) in u.iter().enumerate().take(self.n) {
            j += self.dt * self.running(&z, *uk, p);
            z = Self::step(model, &model.body_shift_row(&input.samples[k]), &z, *uk, self.dt);
            if !z.iter().all(|v| v.is_finite()) {
                return f64::INFINITY;
            }
        }
        j + self.terminal(&z, p)
    }

    /// The line search's cost of `self.trial` for parameter `p` from `z0` (module doc): the
    /// value of [`cost_of`](Self::cost_of) bit for bit, except that with non-negative weights a
    /// trial whose partial cost exceeds `threshold` returns that partial cost (a lower bound,
    /// also above `threshold`). Records the trial for the next call; `trial_valid == 0` means
    /// nothing is recorded for this `z0` and input.
    fn trial_cost_of(&mut self, model: &ReducedModel, z0: &ExtState, p: f64, threshold: f64) -> f64 {
        let n = self.n;
        let dt = self.dt;
        let mut m = 0;
        if self.trial_valid == 0 {
            self.trial_states[0] = *z0;
            self.trial_cost[0] = 0.0;
            self.trial_p = p;
        } else {
            // State k depends on the inputs before k only.
            let lim = (self.trial_valid - 1).min(n);
            while m < lim && self.trial[m].to_bits() == self.trial_u[m].to_bits() {
                m += 1;
            }
            if p.to_bits() != self.trial_p.to_bits() {
                // Another p (Algorithm 3's joint step): the same states, the prefix's cost anew.
                for k in 0..m {
                    self.trial_cost[k + 1] = self.trial_cost[k] + dt * self.running(&self.trial_states[k], self.trial[k], p);
                }
                self.trial_p = p;
            }
        }
        let w = &self.params;
        let early = w.q.iter().chain(&w.s_z).all(|v| *v >= 0.0) && w.r >= 0.0 && dt > 0.0;
        let mut z = self.trial_states[m];
        let mut j = self.trial_cost[m];
        self.trial_valid = m + 1;
        for k in m..n {
            let uk = self.trial[k];
            j += dt * self.running(&z, uk, p);
            z = Self::step(model, &self.rows[k], &z, uk, dt);
            self.trial_u[k] = uk;
            if !z.iter().all(|v| v.is_finite()) {
                return f64::INFINITY;
            }
            self.trial_states[k + 1] = z;
            self.trial_cost[k + 1] = j;
            self.trial_valid = k + 2;
            if early && j > threshold {
                return j;
            }
        }
        j + self.terminal(&z, p)
    }

    /// Forward pass and cost, then the backward costate pass and the gradient `g_k` (module
    /// doc), on the rows of the current input. Returns the cost.
    fn cost_and_gradient(&mut self, model: &ReducedModel, z0: &ExtState, p: f64) -> f64 {
        self.forward(model, z0);
        self.backward(model, p);
        self.cost_of_states(p)
    }

    /// Forward integration of the current `u` from `z0`, storing the states.
    fn forward(&mut self, model: &ReducedModel, z0: &ExtState) {
        let dt = self.dt;
        self.states[0] = *z0;
        for k in 0..self.n {
            self.states[k + 1] = Self::step(model, &self.rows[k], &self.states[k], self.u[k], dt);
        }
    }

    /// Cost (6.36) of the stored states and the current `u` for parameter `p` (the dynamics
    /// do not depend on `p`, so no integration is needed).
    fn cost_of_states(&self, p: f64) -> f64 {
        let mut j = 0.0;
        for k in 0..self.n {
            j += self.dt * self.running(&self.states[k], self.u[k], p);
        }
        let j = j + self.terminal(&self.states[self.n], p);
        if j.is_finite() { j } else { f64::INFINITY }
    }

    /// Backward costate pass (6.38)–(6.40) on the stored trajectory and the gradient (6.43).
    ///
    /// `A_k = ∂f_e/∂z_e`, `B_k = ∂f_e/∂u` are evaluated here, at the stored states, step by
    /// step ([`ReducedModel::shifted_jacobian`]: the steps do not depend on each other, and no
    /// Jacobian is stored). Of the 6×6 `A_k` only the rows of `z̈`, `φ̈` are not structural
    /// (`∂ż/∂ż = ∂φ̇/∂φ̇ = ∂Δx_b/∂Δẋ_b = 1`, else 0), and `B_k = [0, 0, ∂z̈/∂u, ∂φ̈/∂u, 0, 1]`, so
    /// `A_kᵀψ` and `B_kᵀψ` are written out: the terms of the dense products `Σ_i A_ij ψ_i`
    /// (ascending `i`) that are not multiplied by a structural zero, in the same order.
    fn backward(&mut self, model: &ReducedModel, p: f64) {
        let dt = self.dt;
        let (q, r) = (self.params.q, self.params.r);
        let en = Self::error(&self.states[self.n], p);
        let mut psi = ExtState::from_fn(|i, _| self.params.s_z[i] * en[i]);
        for k in (0..self.n).rev() {
            let z = &self.states[k];
            let uk = self.u[k];
            let (_, _, j) = model.shifted_jacobian(&self.rows[k], z[4], z[5], uk, &Vector4::new(z[0], z[1], z[2], z[3]));
            let (a2, a3) = (&j.zdd, &j.phidd);
            // g_k = R u_k + B_kᵀ ψ_{k+1} (6.43).
            self.g[k] = r * uk + ((a2[6] * psi[2] + a3[6] * psi[3]) + psi[5]);
            let e = Self::error(z, p);
            let at = [
                a2[0] * psi[2] + a3[0] * psi[3],
                a2[1] * psi[2] + a3[1] * psi[3],
                (psi[0] + a2[2] * psi[2]) + a3[2] * psi[3],
                (psi[1] + a2[3] * psi[2]) + a3[3] * psi[3],
                a2[4] * psi[2] + a3[4] * psi[3],
                (a2[5] * psi[2] + a3[5] * psi[3]) + psi[4],
            ];
            for i in 0..6 {
                psi[i] += (q[i] * e[i] + at[i]) * dt;
            }
        }
    }

    /// The parameter costate at `t_a`, `ψ_p(t_a) = ∂s/∂p|_{t_e} + ∫ ∂H/∂p dt` (6.62), (6.63), on
    /// the stored trajectory: with the augmented weights (6.78), (6.79) only the entries
    /// coupling `Δx_b` and `p` contribute, `∂h/∂p = −Q₅₅ (Δx_b − p)`, `∂s/∂p = −S₅₅ (Δx_b(t_e) − p)`
    /// (the reduced model does not move its feet with `p` within the horizon, so `∂f/∂p = 0`).
    /// Exactly `∂J_B/∂p` of the discrete cost.
    pub fn psi_p(&self, p: f64) -> f64 {
        let mut r = 0.0;
        for k in 0..self.n {
            r -= self.dt * self.params.q[4] * (self.states[k][4] - p);
        }
        r - self.params.s_z[4] * (self.states[self.n][4] - p)
    }

    /// The heuristic footstep parameter (6.47) from the uncontrolled prediction: the absolute
    /// (inertial) CoG position and velocity errors at the end of the horizon,
    /// `Δ_I x_c = x_c cos φ + z_c sin φ − x_c`, `ω = √(g / z_c)`.
    pub fn heuristic_p(&self, model: &ReducedModel, input: &PredictionInput, z0: &ExtState) -> f64 {
        let mut z = *z0;
        for k in 0..self.n {
            z = Self::step(model, &model.body_shift_row(&input.samples[k]), &z, 0.0, self.dt);
        }
        self.heuristic_at_end(model, input, &z)
    }

    /// (6.47) from the end state `z` of the uncontrolled prediction.
    fn heuristic_at_end(&self, model: &ReducedModel, input: &PredictionInput, z: &ExtState) -> f64 {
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
    /// the cost series. With `params.parameter` other than `Fixed`, `p` is the initial value
    /// `p⁰` of Algorithm 3.
    pub fn solve(&mut self, model: &ReducedModel, input: &PredictionInput, x0: &Vector4<f64>, p: Option<f64>) -> CogReport {
        self.solve_from(model, input, &ExtState::new(x0[0], x0[1], x0[2], x0[3], 0.0, 0.0), p)
    }

    /// [`solve`](Self::solve) from an extended initial state `z0` (a CoG modification
    /// `Δx_b`, `Δẋ_b` already applied, MPC operation (6.81)).
    ///
    /// Algorithm 3 (`params.parameter`): `Gradient` searches along `(s_u, s_p)` with
    /// `s_p = −g_p + β_p s_p⁻` (6.65), (6.67), (6.68) and one backtracked step length for both
    /// (6.66); `Newton` updates `u` as in 6.5.1 and then `p` by (6.80),
    /// `Δp = −ψ_p(t_a) / (∂ψ_p/∂p)`, the derivative by central differences of (6.63). `p` stays
    /// in `p_bounds_m`.
    pub fn solve_from(&mut self, model: &ReducedModel, input: &PredictionInput, z0: &ExtState, p: Option<f64>) -> CogReport {
        let z0 = *z0;
        let mut rep = CogReport::default();
        self.costs.clear();
        self.ps.clear();
        self.grad_stale = false;
        if input.samples.len() <= self.n || !z0.iter().all(|v| v.is_finite()) {
            rep.stalled = true;
            return rep;
        }
        let (plo, phi) =
            (self.params.p_bounds_m[0].min(self.params.p_bounds_m[1]), self.params.p_bounds_m[1].max(self.params.p_bounds_m[0]));
        self.trial_valid = 0;
        self.fill_rows(model, input);
        let (lo, hi) = (self.params.u_min, self.params.u_max);
        for v in self.u.iter_mut() {
            *v = v.clamp(lo, hi);
        }
        // From a cold start the first forward pass is the heuristic's uncontrolled prediction.
        let cold = p.is_none() && self.u.iter().all(|v| v.to_bits() == 0);
        let mut p = match p {
            _ if cold => {
                self.forward(model, &z0);
                self.heuristic_at_end(model, input, &self.states[self.n])
            }
            Some(p) => p,
            None => self.heuristic_p(model, input, &z0),
        };
        if self.params.parameter != ParamUpdate::Fixed {
            p = p.clamp(plo, phi);
        }
        rep.p0_m = p;
        let mut cost = if cold {
            self.backward(model, p);
            self.cost_of_states(p)
        } else {
            self.cost_and_gradient(model, &z0, p)
        };
        rep.evaluations += 1;
        self.costs.push(cost);
        self.ps.push(p);
        let joint = self.params.parameter == ParamUpdate::Gradient;
        let (mut gg_prev, mut gp_prev, mut dir_p) = (0.0, 0.0, 0.0);
        let mut prev_index = None;
        for it in 0..self.params.max_iterations {
            let gg: f64 = self.g.iter().map(|g| g * g).sum::<f64>() * self.dt;
            let beta = if self.params.conjugate && it > 0 && gg_prev > 0.0 { gg / gg_prev } else { 0.0 };
            for k in 0..self.n {
                self.dir[k] = -self.g[k] + beta * self.dir[k];
            }
            let mut slope: f64 = self.g.iter().zip(&self.dir).map(|(g, d)| g * d).sum::<f64>() * self.dt;
            let gp = if joint { self.psi_p(p) } else { 0.0 };
            if joint {
                // (6.68): Fletcher–Reeves for the parameter.
                let beta_p = if self.params.conjugate && it > 0 && gp_prev > 0.0 { gp * gp / gp_prev } else { 0.0 };
                dir_p = -gp + beta_p * dir_p;
                slope += gp * dir_p;
            }
            if slope >= 0.0 {
                // Not a descent direction: restart with steepest descent.
                for k in 0..self.n {
                    self.dir[k] = -self.g[k];
                }
                dir_p = -gp;
                slope = -gg - gp * gp;
            }
            gg_prev = gg;
            gp_prev = gp * gp;
            // Backtracking (6.46) / (6.66), Algorithm 2's sufficient decrease.
            // Candidates α_i = alpha0 · shrink^i (by repeated multiplication, as Algorithm 2),
            // in the order `start..max_backtracks`, then `0..start` (`restart_above_previous`).
            let nb = self.params.max_backtracks;
            let start = match self.params.restart_above_previous {
                Some(m) => prev_index.map_or(0, |i: usize| i.saturating_sub(m)).min(nb),
                None => 0,
            };
            let mut accepted = None;
            for j in 0..nb {
                let i = if j < nb - start { start + j } else { j - (nb - start) };
                let mut alpha = self.params.alpha0;
                for _ in 0..i {
                    alpha *= self.params.shrink;
                }
                for k in 0..self.n {
                    self.trial[k] = (self.u[k] + alpha * self.dir[k]).clamp(lo, hi);
                }
                let pt = if joint { (p + alpha * dir_p).clamp(plo, phi) } else { p };
                let threshold = cost + self.params.armijo_c * alpha * slope;
                let c = self.trial_cost_of(model, &z0, pt, threshold);
                rep.evaluations += 1;
                if c <= threshold {
                    accepted = Some(pt);
                    prev_index = Some(i);
                    break;
                }
            }
            let Some(pt) = accepted else {
                rep.stalled = true;
                break;
            };
            self.u.copy_from_slice(&self.trial);
            p = pt;
            if self.trial_valid == self.n + 1 {
                // The accepted trial ran to the end (no cut below the threshold): its states.
                self.states.copy_from_slice(&self.trial_states);
            } else {
                self.forward(model, &z0);
            }
            rep.evaluations += 1;
            if self.params.parameter == ParamUpdate::Newton {
                // (6.80): Newton step on the residual ψ_p(t_a), derivative by central
                // differences (no integration: the states do not depend on p).
                let h = self.params.p_fd_step_m.max(1e-9);
                let d = (self.psi_p(p + h) - self.psi_p(p - h)) / (2.0 * h);
                let r = self.psi_p(p);
                if d > 0.0 && r.is_finite() {
                    p = (p - r / d).clamp(plo, phi);
                }
            }
            if it + 1 < self.params.max_iterations {
                self.backward(model, p);
            } else {
                // The last iteration: the gradient at the result is not needed for a direction
                // (result_gradient computes it on demand).
                self.grad_stale = true;
            }
            cost = self.cost_of_states(p);
            self.costs.push(cost);
            self.ps.push(p);
            rep.iterations = it + 1;
        }
        rep.p_m = p;
        rep.psi_p = self.psi_p(p);
        self.result_p = p;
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
