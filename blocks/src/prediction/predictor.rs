//! Predictor: predicts the evolution of the robot's inclination over a horizon from the
//! estimated state and the planned motion, with one of the models of thesis section 4.3 or a
//! LIPM baseline, and flags a predicted fall.
//!
//! At every step it samples the planned motion (from the current logical time, in the frame of
//! the current step) onto the integration grid (6.4.1), initialises the model with the
//! measured inclination and rate (section 4.3.6; `z(t0)` by Algorithm 1, (4.33)/(4.34)),
//! integrates it over `horizon_s` and publishes a summary. Thin adapter of
//! [`predict`](super::integrate::predict); nothing allocates after construction.
//!
//! Ports: inputs `motion` (`gaitflow::PlannedMotion`, required), `inclination_rad` and
//! `inclination_rate_rad_per_s` (`Vector2` `[φx, φy]` in the stabilisation's convention,
//! `local::stabilization`; optional, default upright and at rest). Outputs `prediction`
//! (`gaitflow::PredictionSummary`: final `φ`, `φ̇`, largest `|φ|`, fall flag, cause and time
//! to the fall, Algorithm 1 iterations, integrator steps; angles in the model convention
//! `φ = −φx` sagittal, `φ = −φy` lateral, see `prediction::input`), `fall` (bool) and `fault`
//! (bool: no motion yet, a non-finite measurement, or the horizon ran past the end of a motion
//! not at rest; the summary is then marked invalid and `fall` is false).
//!
//! Params: `plane` (`Sagittal` | `Lateral`), `model` (`Full` | `Reduced` | `Lipm` |
//! `PdLipm`; `Reduced`), `integrator` (`"ode23-f"`, `"ode23-c"`, `"euler-f"`, `"euler-c"`;
//! `"euler-c"`, thesis 4.3.5: Euler with 1–3 ms is accurate enough), `horizon_s` (0.8 s, as
//! the thesis's timing), `grid_step_s` (sampling grid of the planned motion; 0 = the Euler
//! step, 1 ms for RK23), `model_params` (`ModelParams`; default the plane's defaults,
//! `ModelParams::for_plane`), `fall` (`FallCriteria`: |φ| > 0.3 rad or 0.1 s without contact,
//! estimates).

use super::init::{init_full, init_reduced};
use super::input::{Plane, PredictionInput, SoleSpan};
use super::integrate::{FallCause, FallCriteria, Integrator, IntegratorSetup, Trajectory, predict};
use super::lipm::{Lipm, LipmVariant};
use super::params::ModelParams;
use super::{FullModel, ReducedModel};
use crate::signals::PlannedMotion;
use gaitflow_framework::prelude::*;
use nalgebra::Vector2;

/// Which model the predictor integrates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PredictorModel {
    /// Full controlled model (4.19).
    Full,
    /// Reduced controlled model (4.24).
    #[default]
    Reduced,
    /// LIPM (4.5).
    Lipm,
    /// PD-controlled, saturated LIPM (4.35).
    PdLipm,
}

/// Parameters (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictorParams {
    pub plane: Plane,
    pub model: PredictorModel,
    pub integrator: IntegratorSetup,
    pub horizon_s: f64,
    /// Grid of the sampled planned motion, s (0: the Euler step, or 1 ms for RK23).
    pub grid_step_s: f64,
    /// Model parameters; `None`: `ModelParams::for_plane(plane)`.
    pub model_params: Option<ModelParams>,
    pub fall: FallCriteria,
}

impl Default for PredictorParams {
    fn default() -> Self {
        PredictorParams {
            plane: Plane::Sagittal,
            model: PredictorModel::Reduced,
            integrator: IntegratorSetup::EulerCoarse,
            horizon_s: 0.8,
            grid_step_s: 0.0,
            model_params: None,
            fall: FallCriteria::default(),
        }
    }
}

/// Summary of one prediction (output `prediction`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PredictionSummary {
    /// False until a prediction ran, or when it could not (see `fault`).
    pub valid: bool,
    /// Start of the prediction (logical time), s.
    pub t0_s: f64,
    /// Horizon reached, s after `t0_s` (shorter than the horizon after a fall).
    pub predicted_s: f64,
    /// Initial inclination and rate in the model convention, rad, rad/s.
    pub phi0_rad: f64,
    pub phid0_rad_per_s: f64,
    /// Inclination and rate at the end of the prediction, rad, rad/s.
    pub final_phi_rad: f64,
    pub final_phid_rad_per_s: f64,
    /// Largest `|φ|` over the prediction, rad.
    pub max_abs_phi_rad: f64,
    pub fell: bool,
    pub cause: FallCause,
    /// Time from `t0_s` to the predicted fall, s (0 without a fall).
    pub time_to_fall_s: f64,
    /// Algorithm 1 passes (0 for the LIPM baselines).
    pub init_iterations: u32,
    /// Integrator steps and model evaluations.
    pub steps: u32,
    pub evaluations: u32,
}
gaitflow_framework::impl_signal!(PredictionSummary, "gaitflow::PredictionSummary");

enum Models {
    Full(FullModel, Trajectory<6>),
    Reduced(ReducedModel, Trajectory<4>),
    Lipm(Lipm, Trajectory<2>),
}

/// The predictor block (ports and params in the module doc).
pub struct Predictor {
    p: PredictorParams,
    grid_s: f64,
    sole: SoleSpan,
    integ: Integrator,
    models: Models,
    input: PredictionInput,
    motion: In<PlannedMotion>,
    incl: In<Vector2<f64>>,
    incl_rate: In<Vector2<f64>>,
    out: Out<PredictionSummary>,
    fall: Out<bool>,
    fault: Out<bool>,
}

impl BlockKind for Predictor {
    const KIND: &'static str = "Predictor";
    const SOURCE: &'static str = include_str!("predictor.rs");
    type Params = PredictorParams;

    fn build(p: PredictorParams, b: &mut Build<'_>) -> Result<Self, String> {
        if !(p.horizon_s.is_finite() && p.horizon_s > 0.0 && p.horizon_s <= 10.0) {
            return Err(format!("horizon_s must be in (0, 10] s, found {}", p.horizon_s));
        }
        if !(p.grid_step_s.is_finite() && p.grid_step_s >= 0.0) {
            return Err(format!("grid_step_s must be finite and >= 0, found {}", p.grid_step_s));
        }
        let integ = p.integrator.integrator();
        let grid_s = match (p.grid_step_s, integ) {
            (g, _) if g > 0.0 => g,
            (_, Integrator::Euler { dt_s }) => dt_s,
            _ => 1e-3,
        };
        let mp = p.model_params.clone().unwrap_or_else(|| ModelParams::for_plane(p.plane));
        let n = PredictionInput::grid_len(p.horizon_s, grid_s);
        let models = match p.model {
            PredictorModel::Full => Models::Full(FullModel::new(mp.clone())?, Trajectory::new(grid_s, n + 1)),
            PredictorModel::Reduced => Models::Reduced(ReducedModel::new(mp.clone())?, Trajectory::new(grid_s, n + 1)),
            PredictorModel::Lipm => Models::Lipm(Lipm::new(mp.clone(), LipmVariant::Plain)?, Trajectory::new(grid_s, n + 1)),
            PredictorModel::PdLipm => Models::Lipm(Lipm::new(mp.clone(), LipmVariant::PdSaturated)?, Trajectory::new(grid_s, n + 1)),
        };
        Ok(Predictor {
            grid_s,
            sole: mp.sole(),
            integ,
            models,
            input: PredictionInput::with_capacity(n),
            motion: b.input("motion", "planned motion (pattern generator)"),
            incl: b.input_or("inclination_rad", Vector2::zeros(), "estimated inclination [φx, φy], rad (default upright)"),
            incl_rate: b.input_or("inclination_rate_rad_per_s", Vector2::zeros(), "estimated inclination rate, rad/s (default 0)"),
            out: b.output("prediction", "summary of the predicted inclination"),
            fall: b.output("fall", "a fall is predicted within the horizon"),
            fault: b.output("fault", "no prediction possible (see the block doc)"),
            p,
        })
    }
}

impl Block for Predictor {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let t0 = cx.time_s();
        let incl = *cx.get(&self.incl);
        let rate = *cx.get(&self.incl_rate);
        let plane = self.p.plane;
        let (phi0, phid0) = (plane.model_angle([incl.x, incl.y]), plane.model_angle([rate.x, rate.y]));
        let motion = cx.get(&self.motion);
        let ok_in = !motion.samples.is_empty() && phi0.is_finite() && phid0.is_finite();
        if ok_in {
            self.input.fill_from(motion, plane, t0, self.p.horizon_s, self.grid_s, self.sole);
        }
        if !ok_in || self.input.beyond_motion || self.input.samples.is_empty() {
            cx.set(&self.out, PredictionSummary { t0_s: t0, ..Default::default() });
            cx.set(&self.fall, false);
            cx.set(&self.fault, true);
            return Ok(());
        }
        let s0 = self.input.samples[0];
        let (h, integ, fall) = (self.p.horizon_s, &self.integ, &self.p.fall);
        let (r, iters, last) = match &mut self.models {
            Models::Full(m, tr) => {
                let (x0, ir) = init_full(m, &s0, phi0, phid0);
                let r = predict(&m.system(&self.input), x0, t0, h, integ, fall, tr);
                (r, ir.iterations, tr.last().map(|x| (x[1], x[3])))
            }
            Models::Reduced(m, tr) => {
                let (x0, ir) = init_reduced(m, &s0, phi0, phid0);
                let r = predict(&m.system(&self.input), x0, t0, h, integ, fall, tr);
                (r, ir.iterations, tr.last().map(|x| (x[1], x[3])))
            }
            Models::Lipm(m, tr) => {
                let x0 = m.initial_state(&s0, phi0, phid0);
                let r = predict(&m.system(&self.input), x0, t0, h, integ, fall, tr);
                let n = tr.states.len().saturating_sub(1);
                let s = self.input.at(tr.time(n));
                let zc = s.cog.z.max(0.05);
                (r, 0, tr.last().map(|x| (m.inclination(&s, x), (x[1] - s.cog.xd) / zc)))
            }
        };
        let (phi, phid) = last.unwrap_or((phi0, phid0));
        let valid = phi.is_finite() && phid.is_finite() && r.cause != FallCause::Numerical;
        let summary = PredictionSummary {
            valid,
            t0_s: t0,
            predicted_s: r.end_time_s - t0,
            phi0_rad: phi0,
            phid0_rad_per_s: phid0,
            final_phi_rad: if phi.is_finite() { phi } else { 0.0 },
            final_phid_rad_per_s: if phid.is_finite() { phid } else { 0.0 },
            max_abs_phi_rad: if r.max_abs_inclination_rad.is_finite() { r.max_abs_inclination_rad } else { 0.0 },
            fell: r.fell,
            cause: r.cause,
            time_to_fall_s: if r.fell { r.fall_time_s - t0 } else { 0.0 },
            init_iterations: iters,
            steps: r.steps,
            evaluations: r.evaluations,
        };
        cx.set(&self.out, summary);
        cx.set(&self.fall, r.fell);
        cx.set(&self.fault, !valid);
        Ok(())
    }
}
