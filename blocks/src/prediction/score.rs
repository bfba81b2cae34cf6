//! PredictionScore: how well a [`Predictor`](super::Predictor) foresees the robot — the error
//! of every prediction's final inclination `φ(t0 + T)` against the inclination the robot has
//! at `t0 + T`, accumulated into a running RMSE. It turns the comparison of the diagnostic
//! graph (graphs/diagnostics/prediction_vs_robot.ron) into a wire, so that a sweep reports it
//! (`Final` metric) and `gaitflow tune` can fit the prediction models' free parameters to the
//! simulated robot by minimising it (thesis 8.2, "adaptive model parameters"; the fit is
//! graphs/tune/prediction_lateral.ron, the result in docs/robustness.md).
//!
//! Per tick: a new valid prediction (its `t0_s` differs from the last one seen) started at or
//! after `from_s` (and before `to_s`, if given) is queued with its target time
//! `t0_s + predicted_s` and its `final_phi_rad`. When the logical time reaches a target, the
//! truth `φ = plane.model_angle(inclination_rad)` (the prediction models' convention: `−φx`
//! sagittal, `−φy` lateral) is taken; the squared error is committed `fall_margin_s` later,
//! unless the robot has fallen by then (`fell_at_s ≥ 0`): a prediction whose target lies
//! within `fall_margin_s` of the fall, or after it, does not count (the robot's inclination
//! then describes a fall, which no model of chapter 4 is meant to follow). This is the rule of
//! the offline comparison in docs/robustness.md, so both give the same number.
//!
//! Run it at the local rate (1 kHz) so that the truth is read in the millisecond of the target;
//! it may run at any rate (the truth is then the first sample at or after the target).
//!
//! Ports: inputs `prediction` (`gaitflow::PredictionSummary`, required), `inclination_rad`
//! (`Vector2` `[φx, φy]`, stabilisation convention, required: the truth, e.g. the simulated
//! robot's `inclination_rad`), `fell_at_s` (f64, default −1: never falls; the monitor's
//! output). Outputs `rmse_rad` (f64, 0 until a prediction counted), `max_abs_error_rad` (f64),
//! `count` (u64, predictions that counted), `dropped` (u64, predictions dropped because the
//! queue was full — a queue of `QUEUE` entries holds 2.5 s of 50 Hz predictions).
//!
//! Params: `plane` (`Sagittal` | `Lateral`, as the predictor's), `from_s` (0), `to_s`
//! (`None`: no end), `fall_margin_s` (0.05 s). Nothing allocates.

use super::input::Plane;
use super::predictor::PredictionSummary;
use gaitflow_framework::prelude::*;
use nalgebra::Vector2;

/// Capacity of the queue of predictions waiting for their target time.
pub const QUEUE: usize = 128;

/// Parameters (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictionScoreParams {
    pub plane: Plane,
    /// Predictions started before this time do not count, s.
    pub from_s: f64,
    /// Predictions started at or after this time do not count, s (`None`: no end).
    pub to_s: Option<f64>,
    /// A prediction counts only if the robot has not fallen by its target plus this, s.
    pub fall_margin_s: f64,
}

impl Default for PredictionScoreParams {
    fn default() -> Self {
        PredictionScoreParams { plane: Plane::Sagittal, from_s: 0.0, to_s: None, fall_margin_s: 0.05 }
    }
}

impl PredictionScoreParams {
    pub fn validate(&self) -> Result<(), String> {
        if !self.from_s.is_finite() {
            return Err(format!("from_s: expected a finite time, found {}", self.from_s));
        }
        if let Some(t) = self.to_s
            && !(t.is_finite() && t > self.from_s)
        {
            return Err(format!("to_s: expected a finite time after from_s ({} s), found {t}", self.from_s));
        }
        if !(self.fall_margin_s.is_finite() && self.fall_margin_s >= 0.0) {
            return Err(format!("fall_margin_s: expected finite >= 0, found {}", self.fall_margin_s));
        }
        Ok(())
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Pending {
    target_s: f64,
    predicted: f64,
    truth: Option<f64>,
}

/// The score as plain Rust (the block below feeds it).
#[derive(Clone, Debug)]
pub struct PredictionScoreCore {
    pub params: PredictionScoreParams,
    queue: [Pending; QUEUE],
    head: usize,
    len: usize,
    last_t0: Option<f64>,
    fallen: bool,
    sse: f64,
    max_abs: f64,
    count: u64,
    dropped: u64,
}

impl PredictionScoreCore {
    pub fn new(params: PredictionScoreParams) -> Result<Self, String> {
        params.validate()?;
        Ok(PredictionScoreCore {
            params,
            queue: [Pending::default(); QUEUE],
            head: 0,
            len: 0,
            last_t0: None,
            fallen: false,
            sse: 0.0,
            max_abs: 0.0,
            count: 0,
            dropped: 0,
        })
    }

    /// One tick at logical time `t` (`dt`: the block's period, for the target's tolerance).
    pub fn update(&mut self, t: f64, dt: f64, p: &PredictionSummary, inclination: [f64; 2], fell_at_s: f64) {
        let eps = 0.5 * dt.abs();
        if fell_at_s.is_finite() && fell_at_s >= 0.0 && fell_at_s <= t + eps {
            // Nothing pending counts any more: each target lies after `fell − margin`.
            self.fallen = true;
            self.len = 0;
        }
        if self.fallen {
            return;
        }
        let par = &self.params;
        let new = p.valid && self.last_t0 != Some(p.t0_s);
        if new {
            self.last_t0 = Some(p.t0_s);
            let in_window = p.t0_s >= par.from_s - eps && par.to_s.is_none_or(|e| p.t0_s < e - eps);
            if in_window && p.t0_s.is_finite() && p.predicted_s.is_finite() && p.final_phi_rad.is_finite() {
                if self.len == QUEUE {
                    self.head = (self.head + 1) % QUEUE;
                    self.len -= 1;
                    self.dropped += 1;
                }
                let i = (self.head + self.len) % QUEUE;
                self.queue[i] = Pending { target_s: p.t0_s + p.predicted_s, predicted: p.final_phi_rad, truth: None };
                self.len += 1;
            }
        }
        let truth = par.plane.model_angle(inclination);
        for k in 0..self.len {
            let e = &mut self.queue[(self.head + k) % QUEUE];
            if e.truth.is_none() && t >= e.target_s - eps && truth.is_finite() {
                e.truth = Some(truth);
            }
        }
        // Commit from the front while the margin has passed (targets are in queue order).
        while self.len > 0 {
            let e = self.queue[self.head];
            match e.truth {
                Some(y) if t >= e.target_s + par.fall_margin_s - eps => {
                    let err = e.predicted - y;
                    self.sse += err * err;
                    self.max_abs = self.max_abs.max(err.abs());
                    self.count += 1;
                    self.head = (self.head + 1) % QUEUE;
                    self.len -= 1;
                }
                _ => break,
            }
        }
    }

    /// RMSE over the predictions that counted, rad (0 before the first).
    pub fn rmse(&self) -> f64 {
        if self.count == 0 { 0.0 } else { (self.sse / self.count as f64).sqrt() }
    }

    pub fn max_abs_error(&self) -> f64 {
        self.max_abs
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// Block: see the module doc.
pub struct PredictionScore {
    core: PredictionScoreCore,
    prediction: In<PredictionSummary>,
    incl: In<Vector2<f64>>,
    fell: In<f64>,
    o_rmse: Out<f64>,
    o_max: Out<f64>,
    o_count: Out<u64>,
    o_dropped: Out<u64>,
}

impl BlockKind for PredictionScore {
    const KIND: &'static str = "PredictionScore";
    const SOURCE: &'static str = include_str!("score.rs");
    type Params = PredictionScoreParams;

    fn build(p: PredictionScoreParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(PredictionScore {
            core: PredictionScoreCore::new(p)?,
            prediction: b.input("prediction", "the predictor's summary"),
            incl: b.input("inclination_rad", "the robot's inclination [φx, φy], rad (the truth)"),
            fell: b.input_or("fell_at_s", -1.0, "time of the robot's fall, s (−1 while upright)"),
            o_rmse: b.output("rmse_rad", "RMSE of φ(t0 + T) over the predictions that counted, rad"),
            o_max: b.output("max_abs_error_rad", "largest |error| of a prediction that counted, rad"),
            o_count: b.output("count", "predictions that counted"),
            o_dropped: b.output("dropped", "predictions dropped because the queue was full"),
        })
    }
}

impl Block for PredictionScore {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let (t, dt) = (cx.time_s(), cx.dt_s());
        let p = *cx.get(&self.prediction);
        let incl = *cx.get(&self.incl);
        let fell = *cx.get(&self.fell);
        self.core.update(t, dt, &p, [incl.x, incl.y], fell);
        cx.set(&self.o_rmse, self.core.rmse());
        cx.set(&self.o_max, self.core.max_abs_error());
        cx.set(&self.o_count, self.core.count());
        cx.set(&self.o_dropped, self.core.dropped());
        Ok(())
    }

    fn summary(&self) -> Option<String> {
        Some(format!(
            "RMSE {:.4} rad over {} predictions (max |error| {:.4} rad, {} dropped)",
            self.core.rmse(),
            self.core.count(),
            self.core.max_abs_error(),
            self.core.dropped()
        ))
    }

    fn reset(&mut self) {
        if let Ok(c) = PredictionScoreCore::new(self.core.params.clone()) {
            self.core = c;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pred(t0: f64, phi: f64) -> PredictionSummary {
        PredictionSummary { valid: true, t0_s: t0, predicted_s: 0.8, final_phi_rad: phi, ..Default::default() }
    }

    /// Feeds predictions every 20 ms that predict `phi_pred(t0)` against a truth `truth(t)`
    /// sampled every millisecond, up to `t_end`; `fell` is the fall time (−1: none).
    fn run(
        params: PredictionScoreParams,
        t_end: f64,
        fell: f64,
        phi_pred: impl Fn(f64) -> f64,
        truth: impl Fn(f64) -> f64,
    ) -> PredictionScoreCore {
        let mut c = PredictionScoreCore::new(params).unwrap();
        let mut p = PredictionSummary::default();
        for k in 0..=(t_end * 1000.0).round() as u64 {
            let t = k as f64 * 1e-3;
            if k % 20 == 0 {
                p = pred(t, phi_pred(t));
            }
            let f = if fell >= 0.0 && t >= fell - 1e-9 { fell } else { -1.0 };
            // Lateral: the model angle is −φy.
            c.update(t, 1e-3, &p, [0.0, -truth(t)], f);
        }
        c
    }

    #[test]
    fn a_perfect_prediction_scores_zero_and_a_biased_one_its_bias() {
        let par = PredictionScoreParams { plane: Plane::Lateral, ..Default::default() };
        // The prediction at t0 is exactly the truth at t0 + 0.8.
        let c = run(par.clone(), 3.0, -1.0, |t0| (t0 + 0.8).sin(), |t| t.sin());
        // Targets up to 3.0 − margin commit: starts 0, 0.02, …, 2.14 → 108 predictions.
        assert_eq!(c.count(), 108);
        assert!(c.rmse() < 1e-12, "{}", c.rmse());
        let c = run(par, 3.0, -1.0, |t0| (t0 + 0.8).sin() + 0.1, |t| t.sin());
        assert!((c.rmse() - 0.1).abs() < 1e-12 && (c.max_abs_error() - 0.1).abs() < 1e-12, "{}", c.rmse());
    }

    #[test]
    fn the_plane_picks_the_component_and_the_sign() {
        // Sagittal reads −φx; the lateral truth above sits in φy only, so sagittally the truth
        // is 0 and the error is the prediction itself.
        let c = run(PredictionScoreParams::default(), 2.0, -1.0, |_| 0.2, |t| t.sin());
        assert!((c.rmse() - 0.2).abs() < 1e-12, "{}", c.rmse());
    }

    #[test]
    fn nothing_near_or_after_the_fall_counts_and_the_window_applies() {
        let par = PredictionScoreParams { plane: Plane::Lateral, from_s: 0.5, to_s: Some(1.5), ..Default::default() };
        // Wrong by 1 rad for targets after 1.95 s; the robot falls at 2.0 s: only targets up
        // to 2.0 − 0.05 count, so those errors never enter.
        let c = run(par, 4.0, 2.0, |t0| if t0 + 0.8 > 1.95 + 1e-9 { 1.0 } else { 0.0 }, |_| 0.0);
        // Starts 0.5, 0.52, …, 1.14 (targets ≤ 1.94 < 1.95) count: 33.
        assert_eq!(c.count(), 33);
        assert_eq!(c.rmse(), 0.0);
    }

    #[test]
    fn invalid_and_repeated_summaries_are_not_counted_twice() {
        let mut c = PredictionScoreCore::new(PredictionScoreParams { plane: Plane::Lateral, ..Default::default() }).unwrap();
        let p = pred(0.0, 0.5);
        let bad = PredictionSummary { valid: false, t0_s: 0.5, predicted_s: 0.8, final_phi_rad: 9.0, ..Default::default() };
        for k in 0..2000u64 {
            let t = k as f64 * 1e-3;
            c.update(t, 1e-3, if t < 0.5 { &p } else { &bad }, [0.0, 0.0], -1.0);
        }
        assert_eq!(c.count(), 1);
        assert!((c.rmse() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_params() {
        assert!(PredictionScoreParams { to_s: Some(-1.0), ..Default::default() }.validate().unwrap_err().contains("to_s"));
        assert!(PredictionScoreParams { fall_margin_s: f64::NAN, ..Default::default() }.validate().unwrap_err().contains("fall_margin_s"));
    }
}
