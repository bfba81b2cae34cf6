//! `SafeFootholds`: keeps the footstep adaptation's footholds valid (thesis section 6.6,
//! Figure 6.21). Once per physical step — when a new planned motion arrives (6.6.4: "`A_S` is
//! computed only once before a new physical step") — it builds the invalid area of the step
//! ([`Scene`]: kinematic limits around the stance foot, the obstacles enlarged by the swing
//! foot's outline at its planned heading) and the safe convex regions (Algorithm 4, seeded
//! with the ideal foothold `L_id`). Every step it maps the proposed modification `ΔL` of the
//! swing foot's final position to a feasible one, `ΔL* = L_m* − L_id` (6.85), where `L_m*` is
//! the closest valid point to `L_m = L_id + ΔL` ("restrict optimization result", 6.6.3,
//! closest-distance criterion; a penalty-method optimiser (6.91)–(6.92) uses
//! [`super::penalty`] and is validated the same way).
//!
//! Ports: inputs `motion` (`gaitflow::PlannedMotion`, required), `modification_m`
//! (`Vector2` ΔL `[x, y]` in the planning frame, m; default zero), `modification`
//! (`gaitflow::FootModification` Γ of a footstep adaptation — `FootstepOptimizer` or
//! `CapturePointStepper`; default none). Outputs `valid_modification_m` (`Vector2`, m),
//! `valid_modification` (`gaitflow::FootModification`), `projected` (bool: ΔL had to be
//! changed), `projected_steps` (u64: running count of physical steps whose foothold was
//! projected at least once), `region_count` (u32), `fault` (bool: no motion, no single-support
//! phase in the motion, a non-finite ΔL — then the ideal foothold, ΔL* = 0, is sent — or the
//! scene could not be built). Params: `obstacles` (list of [`Ssv`] in the planning frame),
//! `scene` ([`SceneParams`]), `grid_step_m` (seed grid, 0.05 m).
//!
//! Which proposal: while a *valid* Γ arrives on `modification` (strategy 1 of 6.6.3, "project
//! the unconstrained optimum", in the closed loop: adaptation → `SafeFootholds` →
//! `FootTrajectoryModifier`), its `ΔL` (in the step frame `T`, rotated by `origin_yaw_rad`
//! into the planning frame) is the proposal: `valid_modification` is Γ with `ΔL` replaced by
//! `ΔL*` (rotated back into `T`) and, if Γ carries an inclination compensation (non-zero
//! `dc_phi` or `dz_sw_geometric_m`), (6.28)–(6.31) recomputed for `ΔL*` from its predicted
//! `φ(t1)`; `valid_modification_m` is `ΔL*` in the planning frame, `modification_m` is
//! ignored. Otherwise (unwired, or no swing planned: Γ invalid) `modification_m` is the
//! proposal, as before, and Γ passes through unchanged.
//!
//! The step being planned is the single-support phase of Γ's `step_index` (the first
//! single-support phase of the motion for `modification_m`): its swing foot's position at the
//! end of the phase is `L_id`, the other foot is the stance foot.

use super::foothold::{closest_valid, closest_valid_exact};
use super::regions::{SafeRegions, find_convex_regions};
use super::scene::{Scene, SceneParams, SwingSide};
use super::ssv::Ssv;
use crate::adaptation::FootModification;
use crate::adaptation::inclination::compensation;
use crate::signals::{Foot, PlannedMotion, WalkingPhase};
use gaitflow_framework::prelude::*;
use nalgebra::{Rotation2, Vector2};

/// Parameters (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafeFootholdsParams {
    pub obstacles: Vec<Ssv>,
    pub scene: SceneParams,
    pub grid_step_m: f64,
}

impl Default for SafeFootholdsParams {
    fn default() -> Self {
        SafeFootholdsParams { obstacles: Vec::new(), scene: SceneParams::default(), grid_step_m: 0.05 }
    }
}

/// The step's ideal foothold, stance foot and scene (planning frame).
struct StepGeometry {
    ideal: Vector2<f64>,
    stance: Vector2<f64>,
    scene: Scene,
}

/// The block (module doc).
pub struct SafeFootholds {
    p: SafeFootholdsParams,
    motion: In<PlannedMotion>,
    modification: In<Vector2<f64>>,
    gamma: In<FootModification>,
    out: Out<Vector2<f64>>,
    out_gamma: Out<FootModification>,
    projected: Out<bool>,
    projected_steps: Out<u64>,
    count: Out<u32>,
    fault: Out<bool>,
    /// `(t0_s, motion step_index, planned step)` the geometry was built for (`None`: the
    /// motion's first single-support phase).
    built_for: Option<(f64, u64, Option<u64>)>,
    /// Step index (or motion key) of the last projected step, for `projected_steps`.
    last_projected: Option<(f64, u64, Option<u64>)>,
    projected_step_count: u64,
    step: Option<StepGeometry>,
    regions: SafeRegions,
    projections: u64,
    steps_built: u64,
    faults: u64,
}

impl BlockKind for SafeFootholds {
    const KIND: &'static str = "SafeFootholds";
    const SOURCE: &'static str = include_str!("safe_footholds.rs");
    type Params = SafeFootholdsParams;

    fn build(p: SafeFootholdsParams, b: &mut Build<'_>) -> Result<Self, String> {
        if !(p.grid_step_m.is_finite() && p.grid_step_m >= 0.005) {
            return Err(format!("grid_step_m must be finite and >= 0.005 m, found {}", p.grid_step_m));
        }
        for (i, o) in p.obstacles.iter().enumerate() {
            o.validate().map_err(|e| format!("obstacles[{i}]: {e}"))?;
        }
        // Check the scene parameters once with a neutral step so that bad params fail at load.
        Scene::build(&p.scene, Vector2::zeros(), 0.0, SwingSide::Left, 0.0, &[]).map_err(|e| e.to_string())?;
        Ok(SafeFootholds {
            motion: b.input("motion", "planned motion (pattern generator)"),
            modification: b.input_or("modification_m", Vector2::zeros(), "proposed swing-foot modification ΔL [x, y], m"),
            gamma: b.input_or(
                "modification",
                FootModification::default(),
                "footstep modification Γ of an adaptation (takes precedence over modification_m while valid)",
            ),
            out: b.output("valid_modification_m", "closest feasible modification ΔL*, planning frame, m"),
            out_gamma: b.output("valid_modification", "Γ with ΔL replaced by the closest feasible ΔL* (module doc)"),
            projected: b.output("projected", "ΔL was infeasible and has been projected"),
            projected_steps: b.output("projected_steps", "running count of steps whose foothold was projected"),
            count: b.output("region_count", "safe convex regions of the current step"),
            fault: b.output("fault", "no usable motion, non-finite ΔL or scene error (ΔL* = 0 then)"),
            built_for: None,
            last_projected: None,
            projected_step_count: 0,
            step: None,
            regions: SafeRegions::default(),
            projections: 0,
            steps_built: 0,
            faults: 0,
            p,
        })
    }
}

/// Builds the scene and the regions (into `regions`) for the single-support phase of step
/// `step` (`None`: the motion's first single-support phase).
fn build_step(p: &SafeFootholdsParams, motion: &PlannedMotion, step: Option<u64>, regions: &mut SafeRegions) -> Option<StepGeometry> {
    {
        let ss = motion
            .phases()
            .iter()
            .find(|ph| ph.phase == WalkingPhase::SingleSupport && step.is_none_or(|k| ph.step_index == k) && ph.end_s > ph.start_s)?;
        let (s, _) = motion.sample_at(ss.end_s);
        let swing = ss.swing_foot;
        let stance = swing.other();
        let side = if swing == Foot::Left { SwingSide::Left } else { SwingSide::Right };
        let ideal = s.feet[swing.index()].p.xy();
        let stance_xy = s.feet[stance.index()].p.xy();
        let scene = Scene::build(
            &p.scene,
            s.feet[stance.index()].p.xy(),
            s.feet_yaw[stance.index()].p,
            side,
            s.feet_yaw[swing.index()].p,
            &p.obstacles,
        )
        .ok()?;
        find_convex_regions(&scene, &ideal, p.grid_step_m, regions);
        Some(StepGeometry { ideal, stance: stance_xy, scene })
    }
}

impl Block for SafeFootholds {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let gamma = *cx.get(&self.gamma);
        let motion = cx.get(&self.motion);
        let target_step = if gamma.valid { Some(gamma.step_index) } else { None };
        let key = (motion.t0_s, motion.step_index, target_step);
        if !motion.samples.is_empty() && self.built_for != Some(key) {
            self.built_for = Some(key);
            self.regions = SafeRegions::default();
            self.step = build_step(&self.p, motion, target_step, &mut self.regions);
            self.steps_built += 1;
        }
        // The proposal in the planning frame.
        let rot = Rotation2::new(gamma.origin_yaw_rad);
        let dl = if gamma.valid { rot * Vector2::new(gamma.dl_m[0], gamma.dl_m[1]) } else { *cx.get(&self.modification) };
        let result = match &self.step {
            Some(g) if dl.x.is_finite() && dl.y.is_finite() && gamma.origin_yaw_rad.is_finite() => {
                let target = g.ideal + dl;
                closest_valid(&g.scene, &self.regions, &target)
                    .or_else(|| closest_valid_exact(&g.scene, &target))
                    .map(|v| (v - g.ideal, (v - target).norm() > 1e-12))
            }
            _ => None,
        };
        let (valid, projected, mut fault) = match result {
            Some((v, projected)) => (v, projected, false),
            None => (Vector2::zeros(), false, true),
        };
        let mut out_gamma = gamma;
        if gamma.valid {
            let dl_t = rot.inverse() * valid;
            out_gamma.dl_m = [dl_t.x, dl_t.y];
            let compensated = gamma.dc_phi != [0.0, 0.0] || gamma.dz_sw_geometric_m != 0.0;
            if projected
                && compensated
                && let Some(g) = &self.step
            {
                let l = rot.inverse() * (g.ideal - g.stance);
                let c = compensation(gamma.predicted_inclination_t1_rad, [0.0, 0.0], [l.x, l.y], out_gamma.dl_m);
                if [c.dc_phi_x, c.dc_phi_y, c.dz_sw_geometric_m].iter().all(|v| v.is_finite()) {
                    out_gamma.dc_phi = [c.dc_phi_x, c.dc_phi_y];
                    out_gamma.dz_sw_geometric_m = c.dz_sw_geometric_m;
                } else {
                    fault = true;
                }
            }
            out_gamma.fault |= fault;
        }
        if projected && self.last_projected != Some(key) {
            self.last_projected = Some(key);
            self.projected_step_count += 1;
        }
        self.projections += projected as u64;
        self.faults += fault as u64;
        cx.set(&self.out, valid);
        cx.set(&self.out_gamma, out_gamma);
        cx.set(&self.projected, projected);
        cx.set(&self.projected_steps, self.projected_step_count);
        cx.set(&self.count, self.regions.regions().len() as u32);
        cx.set(&self.fault, fault);
        Ok(())
    }

    fn reset(&mut self) {
        self.built_for = None;
        self.last_projected = None;
        self.projected_step_count = 0;
        self.step = None;
        self.regions = SafeRegions::default();
        self.projections = 0;
        self.steps_built = 0;
        self.faults = 0;
    }

    fn summary(&self) -> Option<String> {
        Some(format!(
            "  steps planned: {}, obstacles: {}, footholds projected: {} ticks in {} steps, faults: {} ticks",
            self.steps_built,
            self.p.obstacles.len(),
            self.projections,
            self.projected_step_count,
            self.faults
        ))
    }
}
