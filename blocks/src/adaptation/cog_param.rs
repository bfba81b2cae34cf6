//! Algorithm 3 (thesis section 6.5.2, "Gradient Method with Parameter") on the scalar example
//! (6.69)–(6.76) with Table 6.4's values — the check that the parameter update laws
//! (6.64)–(6.68) converge to the closed-form optimum, and that the conjugate-gradient
//! directions do so in fewer iterations than steepest descent (Fig. 6.14).
//!
//! Problem (6.69)–(6.71): `min_{p,u} ½ s_p p² + ½ s_x x(T)² + ½ ∫₀ᵀ r u² dt`, `ẋ = p + u`,
//! `x(0) = x₀`. The parameter is an extra state with `ṗ = 0` and free initial value; its costate
//! `ψ₂` obeys `ψ̇₂ = −ψ₁`, `ψ₂(T) = s_p p` (6.72), and the optimality condition for `p` is
//! `ψ₂(0) = 0` (6.73), i.e. the residual `g_p = ψ₂(0) = s_p p + ∫ ψ₁ dt` (6.63), (6.65).
//!
//! Discretisation as in [`super::cog`]: explicit Euler with `Δt`, `u` piecewise constant, the
//! discrete adjoint: `ψ₁,k = s_x x_N` for all k, `g_u,k = r u_k + ψ₁` (`= (1/Δt) ∂J/∂u_k`),
//! `g_p = s_p p + Σ Δt ψ₁` (`= ∂J/∂p`). The thesis uses a fixed step `α = 0.15` for both
//! directions ("determined manually such that the optimizations do not diverge"), no line
//! search; so does [`ScalarExample::solve`]. Euler is exact here (`u` constant at the optimum),
//! so the discrete optimum is the closed form (6.74)–(6.76).
//!
//! The same update laws are applied to Problem B in [`super::cog::CogOptimizer::solve_from`]
//! (`ParamUpdate::Gradient`, and the Newton update (6.80) as `ParamUpdate::Newton`).

/// Table 6.4.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScalarExample {
    pub s_p: f64,
    pub s_x: f64,
    pub r: f64,
    pub t_s: f64,
    pub x0: f64,
    pub p_init: f64,
    pub u_init: f64,
    pub dt_s: f64,
}

impl Default for ScalarExample {
    /// Table 6.4: `s_p = 1`, `s_x = 0.5`, `r = 0.5`, `T = 1`, `x₀ = −1`, `p_init = 0`,
    /// `u_init = 0`, `Δt = 0.005`.
    fn default() -> Self {
        ScalarExample { s_p: 1.0, s_x: 0.5, r: 0.5, t_s: 1.0, x0: -1.0, p_init: 0.0, u_init: 0.0, dt_s: 0.005 }
    }
}

/// The closed-form optimum (6.74)–(6.76).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScalarOptimum {
    /// `p*` (6.74).
    pub p: f64,
    /// `u*` (6.75), constant.
    pub u: f64,
    /// `x*(T)` from (6.76).
    pub x_t: f64,
}

/// One iterate of Algorithm 3.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ScalarIterate {
    pub p: f64,
    /// Mean and max deviation from `u*` of the input trajectory.
    pub u_mean: f64,
    pub x_t: f64,
    pub cost: f64,
    /// Residual `ψ₂(0)` (6.73).
    pub psi_p: f64,
    /// `max(|p − p*|, max_k |u_k − u*|, max_k |x_k − x*(t_k)|)`.
    pub error: f64,
}

impl ScalarExample {
    /// Number of Euler steps.
    pub fn steps(&self) -> usize {
        ((self.t_s / self.dt_s).round().max(1.0)) as usize
    }

    /// (6.74)–(6.76).
    pub fn optimum(&self) -> ScalarOptimum {
        let (sp, sx, r, t) = (self.s_p, self.s_x, self.r, self.t_s);
        let p = -sx * self.x0 / (sp / t + sx * sp / r + sx * t);
        let u = sp * p / (t * r);
        ScalarOptimum { p, u, x_t: (p + u) * t + self.x0 }
    }

    /// Algorithm 3 with fixed step `alpha` for `iterations` iterations, steepest descent
    /// (6.64), (6.65) or Fletcher–Reeves conjugate gradients (6.67), (6.68). Returns the
    /// iterates `0..=iterations` (index 0: the initial guess).
    pub fn solve(&self, conjugate: bool, alpha: f64, iterations: usize) -> Vec<ScalarIterate> {
        let n = self.steps();
        let dt = self.dt_s;
        let opt = self.optimum();
        let mut u = vec![self.u_init; n];
        let mut su = vec![0.0; n];
        let mut p = self.p_init;
        let (mut sp_dir, mut gu_prev, mut gp_prev) = (0.0, 0.0, 0.0);
        let mut out = Vec::with_capacity(iterations + 1);
        for it in 0..=iterations {
            // Line 6: forward state (6.70) by Euler, with the state error against (6.76).
            let mut x = self.x0;
            let mut xerr: f64 = 0.0;
            let mut ju = 0.0;
            for (k, uk) in u.iter().enumerate() {
                xerr = xerr.max((x - (opt.p + opt.u) * (k as f64 * dt) - self.x0).abs());
                ju += 0.5 * self.r * uk * uk * dt;
                x += dt * (p + uk);
            }
            xerr = xerr.max((x - opt.x_t).abs());
            // Line 7: costates (6.72), discrete adjoint: ψ₁ constant, ψ₂(0) = s_p p + Σ Δt ψ₁.
            let psi1 = self.s_x * x;
            let gp = self.s_p * p + n as f64 * dt * psi1;
            let uerr = u.iter().fold(0.0f64, |a, v| a.max((v - opt.u).abs()));
            out.push(ScalarIterate {
                p,
                u_mean: u.iter().sum::<f64>() / n as f64,
                x_t: x,
                cost: 0.5 * self.s_p * p * p + 0.5 * self.s_x * x * x + ju,
                psi_p: gp,
                error: (p - opt.p).abs().max(uerr).max(xerr),
            });
            if it == iterations {
                break;
            }
            // Line 8: directions (6.64)–(6.68).
            let gu_sq: f64 = u.iter().map(|uk| (self.r * uk + psi1).powi(2)).sum::<f64>() * dt;
            let gp_sq = gp * gp;
            let bu = if conjugate && it > 0 && gu_prev > 0.0 { gu_sq / gu_prev } else { 0.0 };
            let bp = if conjugate && it > 0 && gp_prev > 0.0 { gp_sq / gp_prev } else { 0.0 };
            for (s, uk) in su.iter_mut().zip(&u) {
                *s = -(self.r * uk + psi1) + bu * *s;
            }
            sp_dir = -gp + bp * sp_dir;
            (gu_prev, gp_prev) = (gu_sq, gp_sq);
            // Lines 9–10: the thesis's fixed step for both.
            for (uk, s) in u.iter_mut().zip(&su) {
                *uk += alpha * s;
            }
            p += alpha * sp_dir;
        }
        out
    }
}

/// First iterate index whose error is below `tol`.
pub fn iterations_to(iterates: &[ScalarIterate], tol: f64) -> Option<usize> {
    iterates.iter().position(|i| i.error < tol)
}
