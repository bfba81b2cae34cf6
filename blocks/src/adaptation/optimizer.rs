//! FootstepOptimizer: Problem A in both planes, decoupled (thesis 6.4.1, Fig. 6.9), plus the
//! predictive inclination compensation (6.4.3), at the trajectory-adaptation rate (50 Hz).
//!
//! Per call: the windows of the current step (`StepWindows::find`: touch-down `t1` of the
//! current swing, end `t2` of the next step); for the sagittal and the lateral plane the
//! initial integration to `t1` and the Newton solve of `J_A` over `ΔL` ([`PlanarFootstep`]),
//! bounded to the box `P`; then `Δc_φ` and the geometric part of `Δz_sw` (6.27)–(6.31) from
//! the predicted `φ(t1)` of both planes and the ideal step `L_id` (the swing foot's landing
//! point relative to the stance foot in `T`). The result is a [`FootModification`] for the
//! 1 kHz `FootTrajectoryModifier`. A plane whose solve fails (non-finite cost, no decrease
//! with a cost above the guess) keeps the previous value of the same step and raises `fault`.
//!
//! Ports: inputs `motion` (`gaitflow::PlannedMotion`, required), `inclination_rad`,
//! `inclination_rate_rad_per_s` (`Vector2` `[φx, φy]`, stabilisation convention; from an
//! estimator or the IMU; default upright). Outputs `modification`
//! (`gaitflow::FootModification`), `fall` (bool: the prediction with the optimised footstep
//! still exceeds the fall inclination before `t2`), `evaluations` (u64: cost evaluations of
//! this call, both planes), `modifications` (u64: running count of steps whose `|ΔL|` exceeded
//! `count_threshold_m`, for `WalkingMonitor.footstep_modifications`), `fault` (bool).
//!
//! Params: `sagittal`, `lateral` (`ProblemAParams`, Table 6.1 defaults for both),
//! `optimize_sagittal`, `optimize_lateral` (true), `bounds_x_m` (`[-0.2, 0.3]`: back/forward
//! relative to the ideal foothold), `bounds_y_outward_m` (0.2), `bounds_y_inward_m` (0.05:
//! towards the stance foot; the feet must not collide) — a box standing in for the set `P` of
//! 6.6 (estimates), `inclination_compensation` (true), `count_threshold_m` (0.01).

use super::FootModification;
use super::footstep::{MotionGrid, PlanarFootstep, ProblemAParams, StepWindows};
use super::inclination::compensation;
use super::newton::SolveStatus;
use crate::prediction::input::{Plane, PredictionInput};
use crate::signals::{Foot, PlannedMotion};
use gaitflow_framework::prelude::*;
use nalgebra::Vector2;

/// Parameters (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimizerParams {
    pub sagittal: ProblemAParams,
    pub lateral: ProblemAParams,
    pub optimize_sagittal: bool,
    pub optimize_lateral: bool,
    /// `[min, max]` of `ΔL_x`, m.
    pub bounds_x_m: [f64; 2],
    /// Largest `ΔL_y` away from / towards the stance foot, m.
    pub bounds_y_outward_m: f64,
    pub bounds_y_inward_m: f64,
    pub inclination_compensation: bool,
    /// `|ΔL|` beyond which a step counts as modified (output `modifications`), m.
    pub count_threshold_m: f64,
}

impl Default for OptimizerParams {
    fn default() -> Self {
        OptimizerParams {
            sagittal: ProblemAParams::default(),
            lateral: ProblemAParams::default(),
            optimize_sagittal: true,
            optimize_lateral: true,
            bounds_x_m: [-0.2, 0.3],
            bounds_y_outward_m: 0.2,
            bounds_y_inward_m: 0.05,
            inclination_compensation: true,
            count_threshold_m: 0.01,
        }
    }
}

/// Problem A in both planes (plain Rust; the block below feeds it).
pub struct FootstepOptimizerCore {
    pub params: OptimizerParams,
    planes: [PlanarFootstep; 2],
    last: FootModification,
    sequence: u64,
    counted_step: Option<u64>,
    modifications: u64,
    grid: MotionGrid,
    grid_key: Option<(u64, u64, usize)>,
}

impl FootstepOptimizerCore {
    pub fn new(params: OptimizerParams) -> Result<Self, String> {
        let b = params.bounds_x_m;
        if !(b[0].is_finite() && b[1].is_finite() && b[0] <= 0.0 && b[1] >= 0.0) {
            return Err(format!("bounds_x_m: expected finite [min <= 0, max >= 0], found {b:?}"));
        }
        for (n, v) in [("bounds_y_outward_m", params.bounds_y_outward_m), ("bounds_y_inward_m", params.bounds_y_inward_m)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{n}: expected finite >= 0, found {v}"));
            }
        }
        let planes = [
            PlanarFootstep::new(Plane::Sagittal, params.sagittal.clone()).map_err(|e| format!("sagittal: {e}"))?,
            PlanarFootstep::new(Plane::Lateral, params.lateral.clone()).map_err(|e| format!("lateral: {e}"))?,
        ];
        let grid = MotionGrid::with_capacity(PredictionInput::grid_len(2.5, params.sagittal.integrator_dt_s));
        Ok(FootstepOptimizerCore {
            params,
            planes,
            last: FootModification::default(),
            sequence: 0,
            counted_step: None,
            modifications: 0,
            grid,
            grid_key: None,
        })
    }

    /// Running count of modified steps.
    pub fn modifications(&self) -> u64 {
        self.modifications
    }

    /// The plane solver (for studies and tests).
    pub fn plane(&mut self, plane: Plane) -> &mut PlanarFootstep {
        &mut self.planes[plane.horizontal_index()]
    }

    /// One adaptation call at `t0` with the estimated inclination and rate `[φx, φy]`.
    pub fn update(&mut self, motion: &PlannedMotion, t0: f64, incl: [f64; 2], rate: [f64; 2]) -> FootModification {
        let Some(w) = (if motion.samples.is_empty() { None } else { StepWindows::find(motion, t0) }) else {
            self.last = FootModification { valid: false, sequence: self.sequence, time_s: t0, ..Default::default() };
            return self.last;
        };
        self.sequence += 1;
        let same_step = self.last.valid && self.last.step_index == w.step_index;
        let mut out = FootModification {
            valid: true,
            sequence: self.sequence,
            time_s: t0,
            step_index: w.step_index,
            swing_foot: Foot::from_index(w.swing_foot),
            lift_off_s: w.lift_off_s,
            touch_down_s: w.t1_s,
            origin_yaw_rad: motion.origin.yaw_rad,
            ..Default::default()
        };
        let side = Foot::from_index(w.swing_foot).side();
        let bounds = [
            (self.params.bounds_x_m[0], self.params.bounds_x_m[1]),
            if side > 0.0 {
                (-self.params.bounds_y_inward_m, self.params.bounds_y_outward_m)
            } else {
                (-self.params.bounds_y_outward_m, self.params.bounds_y_inward_m)
            },
        ];
        let enabled = [self.params.optimize_sagittal, self.params.optimize_lateral];
        let mut phi_t1 = [0.0; 2];
        // Sample the motion once for both planes (same grid step) or per plane.
        let dt = self.params.sagittal.integrator_dt_s;
        let shared = (self.params.lateral.integrator_dt_s - dt).abs() < 1e-12;
        // The grid is anchored at the motion's start and sampled once per planned motion (a
        // step); a call starts at the grid point nearest to t0 (at most dt/2 = 1.5 ms off).
        let key = (motion.t0_s.to_bits(), motion.step_index, motion.samples.len());
        if shared && self.grid_key != Some(key) {
            let n = ((((motion.end_s() - motion.t0_s) / dt) + 1e-9).floor().max(0.0)) as usize + 1;
            self.grid.sample(motion, motion.t0_s, n, dt);
            self.grid_key = Some(key);
        }
        let idx = |t: f64| (t - motion.t0_s) / dt;
        let k0 = idx(t0).round().max(0.0) as usize;
        let n1 = (idx(w.t1_s) - 1e-9).ceil().max(0.0) as usize;
        let n2 = ((idx(w.t2_s) + 1e-9).floor().max(0.0) as usize).min(self.grid.len().saturating_sub(1));
        for (k, pl) in self.planes.iter_mut().enumerate() {
            let plane = pl.plane();
            let phi0 = plane.model_angle(incl);
            let phid0 = plane.model_angle(rate);
            let setup =
                if shared { pl.setup_on_grid(&self.grid, k0, n1, n2, &w, phi0, phid0) } else { pl.setup(motion, &w, t0, phi0, phid0) };
            match setup {
                Ok(rep) => {
                    phi_t1[k] = -rep.z1[1];
                    if !enabled[k] {
                        continue;
                    }
                    let sol = pl.solve(bounds[k].0, bounds[k].1, None);
                    out.iterations[k] = sol.iterations;
                    out.evaluations[k] = sol.evaluations;
                    let ok = sol.cost.is_finite() && sol.p[0].is_finite() && sol.status != SolveStatus::NonFinite;
                    if ok {
                        out.dl_m[k] = sol.p[0];
                        out.cost0[k] = sol.cost0;
                        out.cost[k] = sol.cost;
                        out.fall_predicted |= pl.last_report().fell || rep.fell_before_t1;
                    } else {
                        out.fault = true;
                        out.dl_m[k] = if same_step { self.last.dl_m[k] } else { 0.0 };
                        out.cost0[k] = 0.0;
                        out.cost[k] = 0.0;
                    }
                }
                Err(_) => {
                    out.fault = true;
                    out.dl_m[k] = if same_step { self.last.dl_m[k] } else { 0.0 };
                }
            }
        }
        out.predicted_inclination_t1_rad = if phi_t1.iter().all(|v| v.is_finite()) { phi_t1 } else { [0.0; 2] };
        if self.params.inclination_compensation {
            // Ideal step L_id: landing point of the swing foot relative to the stance foot in T.
            let (s1, _) = motion.local_sample_at(w.t1_s);
            let sw = w.swing_foot.min(1);
            let l = s1.feet[sw].p - s1.feet[1 - sw].p;
            let c = compensation(out.predicted_inclination_t1_rad, [0.0, 0.0], [l[0], l[1]], out.dl_m);
            if [c.dc_phi_x, c.dc_phi_y, c.dz_sw_geometric_m].iter().all(|v| v.is_finite()) {
                out.dc_phi = [c.dc_phi_x, c.dc_phi_y];
                out.dz_sw_geometric_m = c.dz_sw_geometric_m;
            } else {
                out.fault = true;
            }
        }
        let big = out.dl_m[0].hypot(out.dl_m[1]) > self.params.count_threshold_m;
        if big && self.counted_step != Some(w.step_index) {
            self.counted_step = Some(w.step_index);
            self.modifications += 1;
        }
        self.last = out;
        out
    }
}

/// Block: see the module doc.
pub struct FootstepOptimizer {
    core: FootstepOptimizerCore,
    motion: In<PlannedMotion>,
    incl: In<Vector2<f64>>,
    rate: In<Vector2<f64>>,
    o_mod: Out<FootModification>,
    o_fall: Out<bool>,
    o_evals: Out<u64>,
    o_count: Out<u64>,
    o_fault: Out<bool>,
    total_evals: u64,
    calls: u64,
    max_evals: u64,
}

impl BlockKind for FootstepOptimizer {
    const KIND: &'static str = "FootstepOptimizer";
    const SOURCE: &'static str = include_str!("optimizer.rs");
    type Params = OptimizerParams;

    fn build(p: OptimizerParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(FootstepOptimizer {
            core: FootstepOptimizerCore::new(p)?,
            motion: b.input("motion", "planned motion (pattern generator)"),
            incl: b.input_or("inclination_rad", Vector2::zeros(), "estimated inclination [φx, φy], rad (default upright)"),
            rate: b.input_or("inclination_rate_rad_per_s", Vector2::zeros(), "estimated inclination rate, rad/s (default 0)"),
            o_mod: b.output("modification", "footstep modification Γ and diagnostics"),
            o_fall: b.output("fall", "the optimised prediction still falls before the end of the next step"),
            o_evals: b.output("evaluations", "cost evaluations of this call (both planes)"),
            o_count: b.output("modifications", "running count of modified steps"),
            o_fault: b.output("fault", "a plane's solve failed (previous value kept)"),
            total_evals: 0,
            calls: 0,
            max_evals: 0,
        })
    }
}

impl Block for FootstepOptimizer {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let t = cx.time_s();
        let incl = *cx.get(&self.incl);
        let rate = *cx.get(&self.rate);
        let m = cx.get(&self.motion);
        let out = self.core.update(m, t, [incl.x, incl.y], [rate.x, rate.y]);
        let evals = u64::from(out.evaluations[0]) + u64::from(out.evaluations[1]);
        if out.valid {
            self.calls += 1;
            self.total_evals += evals;
            self.max_evals = self.max_evals.max(evals);
        }
        cx.set(&self.o_mod, out);
        cx.set(&self.o_fall, out.valid && out.fall_predicted);
        cx.set(&self.o_evals, evals);
        cx.set(&self.o_count, self.core.modifications());
        cx.set(&self.o_fault, out.fault);
        Ok(())
    }

    fn summary(&self) -> Option<String> {
        let avg = if self.calls > 0 { self.total_evals as f64 / self.calls as f64 } else { 0.0 };
        Some(format!(
            "{} solves, cost evaluations per solve (both planes): avg {avg:.1}, max {}; {} modified steps",
            self.calls,
            self.max_evals,
            self.core.modifications()
        ))
    }

    fn reset(&mut self) {
        if let Ok(c) = FootstepOptimizerCore::new(self.core.params.clone()) {
            self.core = c;
        }
        self.total_evals = 0;
        self.calls = 0;
        self.max_evals = 0;
    }
}
