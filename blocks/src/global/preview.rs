//! PreviewPatternGenerator: the ideal pattern generator with the horizontal CoG planned by
//! ZMP preview control of the cart-table model (Kajita et al. 2003; thesis section 2.2.2,
//! eq. (2.14)) instead of the boundary value problem with ZMP modification (2.13) — the
//! ablation baseline for `IdealPatternGenerator`.
//!
//! Same ports and params as `IdealPatternGenerator` (swap it with
//! `--set blocks.NAME.kind=PreviewPatternGenerator`); only the horizontal body trajectory
//! differs. Per axis the body follows the cart-table model (2.14) discretised on the planning
//! grid `h` with the jerk `u` held over each interval:
//!
//! ```text
//! X_{k+1} = A X_k + B u_k,  X = [x, ẋ, ẍ],  A = [[1, h, h²/2], [0, 1, h], [0, 0, 1]],
//! B = [h³/6, h²/2, h],      p_k = C X_k,     C = [1, 0, −1/ω²],  ω² = g / z_b
//! ```
//!
//! and the jerk is the optimal preview control for the cost `Σ Q_e e_k² + R Δu_k²` of the
//! incremental (integral-action) system (Katayama et al. 1985, as in Kajita et al. 2003):
//!
//! ```text
//! u_k = −G_i Σ_{i≤k} e_i − G_x X_k − Σ_{j=1..N_L} G_p(j) p_ref,k+j,   e_i = p_i − p_ref,i
//! ```
//!
//! with the gains from the discrete Riccati equation of the augmented system (solved once when
//! the block is built), `N_L = preview_time_s / h` (1.6 s), `Q_e = preview_weight_zmp`,
//! `R = preview_weight_jerk`. The reference is the body ZMP of the ideal ZMP (three-mass model,
//! see `IdealPatternGenerator`); the design height is the `cog_height_m` param (a plan with
//! another CoG height is tracked with the design ω). At every step start the controller
//! continues from the current body state and integrator, so the CoG is C² across replans; it
//! has no end conditions and no ZMP modification, and its ZMP lags/leads the reference
//! (`motion.zmp_modification_m` is zero).

use super::pattern::{Node, PatternAdapter, PatternGenerator, PatternParams};
use gaitflow_framework::prelude::*;
use nalgebra::{Matrix3, Matrix4, RowVector3, Vector2, Vector3, Vector4};

/// Preview controller gains for one grid step and CoG height (algorithm, no framework types).
#[derive(Clone, Debug)]
pub struct PreviewController {
    a: Matrix3<f64>,
    b: Vector3<f64>,
    c: RowVector3<f64>,
    g_i: f64,
    g_x: RowVector3<f64>,
    g_p: Vec<f64>,
}

impl PreviewController {
    /// Designs the controller for grid step `h`, `ω² = omega2`, preview `preview_s`.
    pub fn new(h: f64, omega2: f64, preview_s: f64, q_e: f64, r: f64) -> Result<Self, String> {
        if !(h > 0.0
            && omega2 > 0.0
            && preview_s > 0.0
            && q_e > 0.0
            && r > 0.0
            && [h, omega2, preview_s, q_e, r].iter().all(|v| v.is_finite()))
        {
            return Err(format!(
                "preview control needs positive finite h, ω², preview time and weights; found {h}, {omega2}, {preview_s}, {q_e}, {r}"
            ));
        }
        let a = Matrix3::new(1.0, h, h * h / 2.0, 0.0, 1.0, h, 0.0, 0.0, 1.0);
        let b = Vector3::new(h * h * h / 6.0, h * h / 2.0, h);
        let c = RowVector3::new(1.0, 0.0, -1.0 / omega2);
        // Augmented incremental system: state [e, ΔX].
        let ca = c * a;
        let cb = (c * b)[0];
        let mut at = Matrix4::zeros();
        at[(0, 0)] = 1.0;
        for j in 0..3 {
            at[(0, j + 1)] = ca[j];
            for i in 0..3 {
                at[(i + 1, j + 1)] = a[(i, j)];
            }
        }
        let bt = Vector4::new(cb, b[0], b[1], b[2]);
        let it = Vector4::new(1.0, 0.0, 0.0, 0.0);
        let mut q = Matrix4::zeros();
        q[(0, 0)] = q_e;
        // Discrete algebraic Riccati equation by fixed-point iteration.
        let mut p = q;
        let mut converged = false;
        for _ in 0..500_000 {
            let s = r + (bt.transpose() * p * bt)[0];
            let pa = p * at;
            let next = q + at.transpose() * pa - (at.transpose() * p * bt) * (bt.transpose() * pa) / s;
            let diff = (next - p).abs().max();
            p = next;
            if !p.iter().all(|v| v.is_finite()) {
                return Err("preview control: the Riccati iteration diverged".into());
            }
            if diff <= 1e-11 * p.abs().max().max(1e-300) {
                converged = true;
                break;
            }
        }
        if !converged {
            return Err("preview control: the Riccati iteration did not converge".into());
        }
        let s = r + (bt.transpose() * p * bt)[0];
        let g_i = (bt.transpose() * p * it)[0] / s;
        // G_x = s⁻¹ B̃ᵀ P F̃ with F̃ = [C A; A].
        let mut f = nalgebra::Matrix4x3::zeros();
        for j in 0..3 {
            f[(0, j)] = ca[j];
            for i in 0..3 {
                f[(i + 1, j)] = a[(i, j)];
            }
        }
        let gx = (bt.transpose() * p * f) / s;
        let g_x = RowVector3::new(gx[0], gx[1], gx[2]);
        let ac = at - bt * (bt.transpose() * p * at) / s;
        let n = (preview_s / h).round().max(1.0) as usize;
        let mut g_p = Vec::with_capacity(n);
        g_p.push(-g_i);
        let mut x = -ac.transpose() * p * it;
        for _ in 1..n {
            g_p.push((bt.transpose() * x)[0] / s);
            x = ac.transpose() * x;
        }
        Ok(PreviewController { a, b, c, g_i, g_x, g_p })
    }

    /// Number of preview samples `N_L`.
    pub fn preview_steps(&self) -> usize {
        self.g_p.len()
    }

    /// Integral gain `G_i`, state gain `G_x` and preview gains `G_p(1..N_L)`.
    pub fn gains(&self) -> (f64, RowVector3<f64>, &[f64]) {
        (self.g_i, self.g_x, &self.g_p)
    }

    /// Runs the controller over `reference.len()` samples from state `x0` and integrator
    /// `esum`; `out[k] = (X_k, Σ_{i<k} e_i)` for `k < out.len()` (`out.len() ≤ reference.len()`).
    /// Past the end of `reference` its last value is previewed.
    pub fn simulate(&self, reference: &[f64], x0: Vector3<f64>, mut esum: f64, out: &mut [(Vector3<f64>, f64)]) {
        let mut x = x0;
        let last = reference.len().saturating_sub(1);
        for k in 0..out.len() {
            out[k] = (x, esum);
            let r = reference.get(k).copied().unwrap_or(0.0);
            esum += (self.c * x)[0] - r;
            let mut pre = 0.0;
            for (j, g) in self.g_p.iter().enumerate() {
                pre += g * reference[(k + j + 1).min(last)];
            }
            let u = -self.g_i * esum - (self.g_x * x)[0] - pre;
            x = self.a * x + self.b * u;
        }
    }

    /// Runs both axes over the pattern generator's grid: nodes `0..=n` get the body state and
    /// the integrator; the reference is each node's ideal body ZMP (previewed up to the last
    /// node).
    pub(super) fn run(&self, nodes: &mut [Node], n: usize, x0: Vector2<f64>, v0: Vector2<f64>, a0: Vector2<f64>, esum0: Vector2<f64>) {
        let last = nodes.len().saturating_sub(1);
        let mut x = [Vector3::new(x0[0], v0[0], a0[0]), Vector3::new(x0[1], v0[1], a0[1])];
        let mut esum = esum0;
        for k in 0..=n.min(last) {
            nodes[k].x = Vector2::new(x[0][0], x[1][0]);
            nodes[k].v = Vector2::new(x[0][1], x[1][1]);
            nodes[k].a = Vector2::new(x[0][2], x[1][2]);
            nodes[k].esum = esum;
            let r = nodes[k].pb_id();
            for ax in 0..2 {
                esum[ax] += (self.c * x[ax])[0] - r[ax];
            }
            let mut pre = Vector2::zeros();
            for (j, g) in self.g_p.iter().enumerate() {
                pre += nodes[(k + j + 1).min(last)].pb_id() * *g;
            }
            for ax in 0..2 {
                let u = -self.g_i * esum[ax] - (self.g_x * x[ax])[0] - pre[ax];
                x[ax] = self.a * x[ax] + self.b * u;
            }
        }
    }
}

/// Block: see the module doc.
pub struct PreviewPatternGenerator(PatternAdapter);

impl BlockKind for PreviewPatternGenerator {
    const KIND: &'static str = "PreviewPatternGenerator";
    const SOURCE: &'static str = include_str!("preview.rs");
    type Params = PatternParams;

    fn build(p: PatternParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(PreviewPatternGenerator(PatternAdapter::build(PatternGenerator::preview(p)?, b)))
    }
}

impl Block for PreviewPatternGenerator {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        self.0.step(cx)
    }
    fn reset(&mut self) {
        self.0.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracks_a_zmp_step_with_preview() {
        // Kajita's example setting: 5 ms, z_c ≈ 0.8 m, 1.6 s preview.
        let h = 0.005;
        let pc = PreviewController::new(h, 9.81 / 0.8, 1.6, 1.0, 1e-6).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(pc.preview_steps(), 320);
        let (g_i, _, g_p) = pc.gains();
        assert!(g_i > 0.0 && g_p.iter().all(|g| g.is_finite()));
        // Preview gains peak early and decay: at 1.6 s they are below 1 % of their peak.
        let peak = g_p.iter().map(|g| g.abs()).fold(0.0, f64::max);
        assert!(g_p[319].abs() < 1e-2 * peak, "{} vs {peak}", g_p[319]);
        let n = 1200;
        let reference: Vec<f64> = (0..n + 400).map(|k| if k * 5 >= 3000 { 0.1 } else { 0.0 }).collect();
        let mut out = vec![(Vector3::zeros(), 0.0); n];
        pc.simulate(&reference, Vector3::zeros(), 0.0, &mut out);
        let c = RowVector3::new(1.0, 0.0, -0.8 / 9.81);
        let zmp: Vec<f64> = out.iter().map(|(x, _)| (c * x)[0]).collect();
        // Settled on the new value, and never far from the reference.
        assert!((zmp[n - 1] - 0.1).abs() < 2e-3, "{}", zmp[n - 1]);
        assert!((out[n - 1].0[0] - 0.1).abs() < 5e-3);
        let worst = zmp.iter().zip(&reference).map(|(z, r)| (z - r).abs()).fold(0.0, f64::max);
        assert!(worst < 0.06, "largest ZMP error {worst}");
    }

    #[test]
    fn rejects_bad_design() {
        assert!(PreviewController::new(0.0, 12.0, 1.6, 1.0, 1e-6).is_err());
        assert!(PreviewController::new(0.005, 12.0, 1.6, 1.0, f64::NAN).is_err());
    }
}
