//! Problem A, coupled 2-D (thesis 6.4.2, (6.19)–(6.26)): both horizontal components of the
//! next footstep, `p = [ΔL_x, ΔL_y]`, in one problem on the spatial three-DoF model (section
//! 4.5, (4.59)–(4.67), [`crate::prediction::spatial`]), for "situations where the interaction
//! between the two directions is not negligible".
//!
//! Procedure of one solve ([`SpatialFootstep::setup_on_grid`] then
//! [`SpatialFootstep::solve`]), as the planar [`super::footstep::PlanarFootstep`]:
//!
//! 1. **Initial integration** from `t0` to the touch-down `t1` with the ideal plan
//!    ([`SpatialInput::from_sample`] on the shared [`MotionGrid`]), the state
//!    `z_s = [φx, φy, z, φ̇x, φ̇y, ż]` initialised with the estimated inclinations and rates
//!    (converted to (4.60): `φx = −φx,stab`, `φy = φy,stab`) and the static contact height
//!    ([`SpatialModel::equilibrium_height`], the spatial counterpart of Algorithm 1), `ż = 0`;
//!    `z_s(t1)` is `z_s,a` of (6.21).
//! 2. **Direct shooting** (6.20), (6.23): on `[t1, t2]` the landed foot is moved by `p` in `x`
//!    and `y` ("the values of `p` are used as final values of the swing leg"; the foot has
//!    landed at `t1`, so on the horizon the modification is its final value), forward Euler
//!    (4.5: 3 ms). `J(p) = ½ pᵀ S_p p + ∫ ½ z̃ᵀ Q z̃ dt + ½ z̃(t_e)ᵀ S_z z̃(t_e)` (6.19) with
//!    `z̃ = [z, φx − φx,d, φy − φy,d, ż, φ̇x, φ̇y]` — the order of Table 6.2's
//!    `Q = diag(0.001, 3, 3, 0.001, 0.01, 0.01)` — rectangle rule on the grid, as the planar
//!    cost. An optional extra term (the obstacle penalty `h(ΔL)` of (6.91)–(6.92), added by
//!    the caller) enters the same cost.
//! 3. **Newton** (6.25) with the central-difference gradient and the Hessian (6.24) — nine
//!    integrations per iteration with `J(p)` known — the positive-definiteness safeguard
//!    (steepest descent) and Algorithm 2, or the **BFGS** variant the thesis suggests
//!    ([`super::newton::minimize`], `NewtonParams::bfgs`): after the first iteration only the
//!    gradient (4 integrations).
//! 4. **Initial guess** (6.26) "by the heuristic of the planar case (6.16) in both
//!    directions": `Δr_c(t1) = [A_IT(φx(t1), φy(t1)) − E] (1/m) Σ m_j r_j(t1)` with (4.61),
//!    its time derivative (`Ȧ_IT` by a central difference along `φ̇`), `ω = √(g / z_c)`,
//!    `p⁰ = k_step,a (Δr_c + Δṙ_c / ω)` (horizontal part).
//!
//! Defaults: Table 6.2 (`S_z = 0`, `S_p = diag(1.5, 1.5)`, `Q` above), `k_step,a`, `δ`, `α_init`,
//! `c`, `ρ` as Table 6.1; the spatial model's parameters are `SpatialParams::default()`.
//! Signs: `ΔL` in the frame `T` (x forward, y left); a push from behind (`φx,stab < 0`) gives
//! `ΔL_x > 0`.

use super::footstep::{MotionGrid, ProblemAError, StepWindows};
use super::newton::{Iterates, NewtonParams, Solution, minimize};
use crate::prediction::Plane;
use crate::prediction::spatial::{SpatialInput, SpatialModel, SpatialParams, SpatialState, a_it};
use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Weights and solver settings of the coupled problem (module doc; Table 6.2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoupledParams {
    /// Diagonal of `S_z` on `[z, φx, φy, ż, φ̇x, φ̇y]` (Table 6.2: 0).
    pub s_z: [f64; 6],
    /// Diagonal of `S_p`, 1/m² (Table 6.2: diag(1.5, 1.5)).
    pub s_p: [f64; 2],
    /// Diagonal of `Q` on `[z, φx, φy, ż, φ̇x, φ̇y]` (Table 6.2: diag(0.001, 3, 3, 0.001, 0.01, 0.01)).
    pub q: [f64; 6],
    /// Heuristic factor `k_step,a` of (6.16) (Table 6.1: 0.5).
    pub k_step_a: f64,
    /// Newton / line-search settings (Table 6.1); `bfgs` is set by the optimiser's mode.
    pub newton: NewtonParams,
    /// Euler step, s (4.5: 3 ms).
    pub integrator_dt_s: f64,
    /// `|φx|` or `|φy|` beyond this counts as a predicted fall, rad.
    pub fall_inclination_rad: f64,
}

impl Default for CoupledParams {
    fn default() -> Self {
        CoupledParams {
            s_z: [0.0; 6],
            s_p: [1.5, 1.5],
            q: [0.001, 3.0, 3.0, 0.001, 0.01, 0.01],
            k_step_a: 0.5,
            newton: NewtonParams { max_evaluations: 60, ..NewtonParams::default() },
            integrator_dt_s: 0.003,
            fall_inclination_rad: 0.3,
        }
    }
}

impl CoupledParams {
    /// Checks ranges; the message names the field, the expected range and the value.
    pub fn validate(&self) -> Result<(), String> {
        self.newton.validate().map_err(|e| format!("coupled.{e}"))?;
        for (n, v) in self.s_z.iter().map(|v| ("s_z", *v)).chain(self.q.iter().map(|v| ("q", *v))) {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("coupled.{n}: expected finite values >= 0, found {v}"));
            }
        }
        if self.s_p.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(format!("coupled.s_p: expected finite values > 0 (they keep the Hessian positive definite), found {:?}", self.s_p));
        }
        if !(self.k_step_a.is_finite() && (0.0..=1.0).contains(&self.k_step_a)) {
            return Err(format!("coupled.k_step_a: expected a value in [0, 1], found {}", self.k_step_a));
        }
        if !(self.integrator_dt_s.is_finite() && self.integrator_dt_s > 1e-5 && self.integrator_dt_s <= 0.02) {
            return Err(format!("coupled.integrator_dt_s: expected (1e-5, 0.02] s, found {}", self.integrator_dt_s));
        }
        if !(self.fall_inclination_rad.is_finite() && self.fall_inclination_rad > 0.0) {
            return Err(format!("coupled.fall_inclination_rad: expected > 0, found {}", self.fall_inclination_rad));
        }
        Ok(())
    }
}

/// Result of [`SpatialFootstep::setup_on_grid`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CoupledSetup {
    pub windows: StepWindows,
    /// `z_s(t1)` of the initial integration.
    pub z1: SpatialState,
    /// Heuristic initial guess `p⁰` (6.26), m (before bounding).
    pub p0_m: [f64; 2],
    /// The initial integration exceeded the fall inclination before `t1`.
    pub fell_before_t1: bool,
}

/// The coupled Problem A (module doc). Buffers are reused across solves.
pub struct SpatialFootstep {
    pub params: CoupledParams,
    model: SpatialModel,
    shoot: Vec<SpatialInput>,
    /// Ideal horizontal position of the landed foot per shooting sample.
    base: Vec<[f64; 2]>,
    t1_s: f64,
    setup: Option<CoupledSetup>,
    /// `p` of the last integration, its largest `|φ|` and its final state.
    last_p: Option<[f64; 2]>,
    last_max_phi: f64,
    last_state: SpatialState,
}

impl SpatialFootstep {
    pub fn new(params: CoupledParams) -> Result<Self, String> {
        params.validate()?;
        let n = (2.5 / params.integrator_dt_s).ceil() as usize + 2;
        Ok(SpatialFootstep {
            model: SpatialModel::new(SpatialParams::default()),
            shoot: Vec::with_capacity(n),
            base: Vec::with_capacity(n),
            t1_s: 0.0,
            setup: None,
            last_p: None,
            last_max_phi: 0.0,
            last_state: SpatialState::default(),
            params,
        })
    }

    /// The spatial model.
    pub fn model(&self) -> &SpatialModel {
        &self.model
    }

    /// Setup on the motion grid (as `PlanarFootstep::setup_on_grid`): the solve starts at grid
    /// point `k0`, the initial integration covers `k0..=n1`, the shooting horizon `n1..=n2`.
    /// `incl`, `rate`: estimated `[φx, φy]` and rates in the stabilisation's convention.
    #[allow(clippy::too_many_arguments)]
    pub fn setup_on_grid(
        &mut self,
        grid: &MotionGrid,
        k0: usize,
        n1: usize,
        n2: usize,
        w: &StepWindows,
        incl: [f64; 2],
        rate: [f64; 2],
    ) -> Result<CoupledSetup, ProblemAError> {
        self.setup = None;
        self.last_p = None;
        let t0 = grid.time(k0);
        if !incl.iter().chain(rate.iter()).all(|v| v.is_finite()) {
            let (phi, phid) = if incl[0].is_finite() && rate[0].is_finite() { (incl[1], rate[1]) } else { (incl[0], rate[0]) };
            let plane = if incl[0].is_finite() && rate[0].is_finite() { Plane::Lateral } else { Plane::Sagittal };
            return Err(ProblemAError::NonFiniteState { plane, phi, phid });
        }
        let dt = self.params.integrator_dt_s;
        let n1 = n1.max(k0);
        if grid.beyond_motion() || n2 < n1 + 1 || n2 >= grid.len() || (grid.dt_s() - dt).abs() > 1e-12 {
            return Err(ProblemAError::MotionTooShort {
                plane: Plane::Sagittal,
                t0_s: t0,
                t2_s: w.t2_s,
                end_s: grid.time(grid.len().saturating_sub(1)),
            });
        }
        let prm = self.model.params;
        let samples = grid.samples();
        let u0 = SpatialInput::from_sample(&samples[k0], &prm);
        // (4.60): φx = −φx,stab, φy = φy,stab.
        let (phx, phy) = (-incl[0], incl[1]);
        let z0 = self.model.equilibrium_height(phx, phy, &u0).filter(|v| v.is_finite()).unwrap_or(0.0);
        let mut z = SpatialState { q: Vector3::new(phx, phy, z0), qd: Vector3::new(-rate[0], rate[1], 0.0) };
        let mut fell = false;
        for s in &samples[k0..n1] {
            let u = SpatialInput::from_sample(s, &prm);
            let e = self.model.eval(&z, &u);
            z = z.add_scaled(&e.derivative, dt);
            fell |= z.q[0].abs().max(z.q[1].abs()) > self.params.fall_inclination_rad;
            if !z.is_finite() || e.singular {
                return Err(ProblemAError::InitialIntegration { plane: Plane::Sagittal, t0_s: t0, t1_s: grid.time(n1) });
            }
        }
        self.t1_s = grid.time(n1);
        let landed = w.swing_foot.min(1);
        self.shoot.clear();
        self.base.clear();
        for s in &samples[n1..=n2] {
            let u = SpatialInput::from_sample(s, &prm);
            self.base.push([u.feet[landed].p.x, u.feet[landed].p.y]);
            self.shoot.push(u);
        }
        let p0 = self.heuristic(&z, &self.shoot[0]);
        let rep = CoupledSetup { windows: *w, z1: z, p0_m: p0, fell_before_t1: fell };
        self.setup = Some(rep);
        Ok(rep)
    }

    /// (6.26) and its time derivative, then (6.16) in both directions.
    fn heuristic(&self, z: &SpatialState, u: &SpatialInput) -> [f64; 2] {
        let p = &self.model.params;
        let (mb, mf) = (p.body_mass_kg, p.foot_mass_kg);
        let m = mb + 2.0 * mf;
        let rc = (u.body.p * mb + (u.feet[0].p + u.feet[1].p) * mf) / m;
        let vc = (u.body.v * mb + (u.feet[0].v + u.feet[1].v) * mf) / m;
        let (phx, phy) = (z.q[0], z.q[1]);
        let a = a_it(phx, phy);
        let e = 1e-6;
        let ad = (a_it(phx + e * z.qd[0], phy + e * z.qd[1]) - a_it(phx - e * z.qd[0], phy - e * z.qd[1])) / (2.0 * e);
        let dr = (a - nalgebra::Matrix3::identity()) * rc;
        let dv = ad * rc + (a - nalgebra::Matrix3::identity()) * vc;
        let omega = (p.gravity_m_per_s2 / rc.z.max(0.1)).sqrt();
        let k = self.params.k_step_a;
        let p0 = [k * (dr.x + dv.x / omega), k * (dr.y + dv.y / omega)];
        if p0.iter().all(|v| v.is_finite()) { p0 } else { [0.0; 2] }
    }

    /// The model part of `J(p)` (6.19) for the prepared problem: `∞` before a setup or for a
    /// non-finite prediction. One call = one integration over `[t1, t2]`.
    pub fn cost(&mut self, p: &[f64; 2]) -> f64 {
        let Some(rep) = self.setup else { return f64::INFINITY };
        if !(p[0].is_finite() && p[1].is_finite()) {
            return f64::INFINITY;
        }
        let landed = rep.windows.swing_foot.min(1);
        for (u, b) in self.shoot.iter_mut().zip(&self.base) {
            u.feet[landed].p.x = b[0] + p[0];
            u.feet[landed].p.y = b[1] + p[1];
        }
        self.last_p = Some(*p);
        let dt = self.params.integrator_dt_s;
        let (q, sz) = (&self.params.q, &self.params.s_z);
        let quad = |z: &SpatialState, u: &SpatialInput, w: &[f64; 6]| {
            let e = [z.q[2], z.q[0] - u.inclination_d_rad[0], z.q[1] - u.inclination_d_rad[1], z.qd[2], z.qd[0], z.qd[1]];
            0.5 * (0..6).map(|i| w[i] * e[i] * e[i]).sum::<f64>()
        };
        let mut z = rep.z1;
        let mut j = 0.0;
        let mut max_phi = 0.0f64;
        let n = self.shoot.len();
        for u in &self.shoot[..n - 1] {
            j += quad(&z, u, q) * dt;
            max_phi = max_phi.max(z.q[0].abs()).max(z.q[1].abs());
            let (d, singular) = self.model.derivative(&z, u);
            z = z.add_scaled(&d, dt);
            if !z.is_finite() || singular {
                self.last_max_phi = f64::INFINITY;
                return f64::INFINITY;
            }
        }
        max_phi = max_phi.max(z.q[0].abs()).max(z.q[1].abs());
        j += quad(&z, &self.shoot[n - 1], sz);
        self.last_max_phi = max_phi;
        self.last_state = z;
        j += 0.5 * (self.params.s_p[0] * p[0] * p[0] + self.params.s_p[1] * p[1] * p[1]);
        if j.is_finite() { j } else { f64::INFINITY }
    }

    /// The last integration exceeded the fall inclination on `[t1, t2]`.
    pub fn last_fell(&self) -> bool {
        self.last_max_phi > self.params.fall_inclination_rad
    }

    /// The final state `z_s(t2)` of the last integration.
    pub fn last_state(&self) -> &SpatialState {
        &self.last_state
    }

    /// Touch-down time `t1` of the prepared problem, s.
    pub fn t1_s(&self) -> f64 {
        self.t1_s
    }

    /// Solves the prepared problem from the heuristic guess bounded to the box `[lo, hi]`,
    /// minimising `J(p) + extra(p)` (`extra`: e.g. the obstacle penalty (6.92); `|_| 0.0` for
    /// none); `bfgs` selects the quasi-Newton variant. Afterwards the last integration is the
    /// one of the result.
    pub fn solve(
        &mut self,
        lo: [f64; 2],
        hi: [f64; 2],
        bfgs: bool,
        extra: impl Fn(&[f64; 2]) -> f64,
        trace: Option<&mut Iterates<2>>,
    ) -> Solution<2> {
        let Some(rep) = self.setup else {
            return Solution::unsolved([0.0; 2]);
        };
        let prm = NewtonParams { bfgs, ..self.params.newton };
        let s_p = self.params.s_p;
        let sol = minimize(|p: &[f64; 2]| self.cost(p) + extra(p), rep.p0_m, lo, hi, s_p, &prm, trace);
        if self.last_p == Some(sol.p) {
            return sol;
        }
        let _ = self.cost(&sol.p);
        Solution { evaluations: sol.evaluations + 1, ..sol }
    }
}

/// `R(yaw) v`: a vector of `T` in the planning frame (`PlannedMotion::origin`).
pub fn to_planning(yaw: f64, v: &Vector2<f64>) -> Vector2<f64> {
    let (s, c) = yaw.sin_cos();
    Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// `R(−yaw) v`: a planning-frame vector in `T`.
pub fn to_local(yaw: f64, v: &Vector2<f64>) -> Vector2<f64> {
    to_planning(-yaw, v)
}
