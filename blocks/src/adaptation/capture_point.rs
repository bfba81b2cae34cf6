//! CapturePointStepper: the classic capture-point footstep heuristic (thesis (2.19), section
//! 2.3: "used to calculate a footstep modification depending on the measured CoG position and
//! velocity error") as a peer method of the model-predictive footstep optimisation
//! (`FootstepOptimizer`, Problem A). It outputs the same [`FootModification`] Γ, so the same
//! `FootTrajectoryModifier` replans the swing foot; only the way `ΔL` is found differs.
//!
//! Per call, for the current step (`StepWindows::find`: the swing that lands next at `t1`; in
//! DS before lift-off the upcoming swing — the modifier keeps Γ constant in DS, as for the
//! optimiser), per plane (sagittal `x`, lateral `y`):
//!
//! - the model angle `φ`, `φ̇` from the estimated inclination and rate with the convention of
//!   the prediction models (`Plane::model_angle`: `φ = −φx` sagittal, `φ = −φy` lateral, as
//!   `footstep.rs`'s heuristic (6.16)–(6.18) maps them; `φ > 0` moves the upper body towards
//!   `+x` resp. `+y`);
//! - the CoG error of an inverted pendulum of height `h_c` rotated by `φ` about the ground,
//!   `Δx_c = h_c sin φ` (≈ `h_c φ`), `Δẋ_c = h_c cos φ · φ̇`, and `ω = √(g / h_c)`;
//! - the capture-point offset (2.19) `Δp = Δx_c + Δẋ_c / ω`; optionally extrapolated to the
//!   touch-down with the LIPM's divergent component, `Δp(t1) = Δp(t0) e^{ω (t1 − t0)}`
//!   (section 2.3, (2.20): the capture point diverges while the foot has not landed; off by
//!   default — the classic use takes the measured capture point);
//! - `ΔL = gain · Δp + offset`, bounded to the same box `P` as the optimiser (`bounds_x_m`,
//!   `bounds_y_outward_m`, `bounds_y_inward_m`, the same defaults).
//!
//! `h_c`: `com_height_m`, or (default `None`) the planned CoG height above the stance foot at
//! the call (the motion's `cog.p.z − feet[stance].p.z`, at least 0.1 m as in footstep.rs).
//! No prediction, no optimisation: the Γ fields `cost*`, `iterations`, `evaluations` are 0 and
//! `fall_predicted` is false. With `inclination_compensation` the swing foot's orientation
//! and height are compensated (6.27)–(6.31) for the *current* inclination (the optimiser uses
//! the predicted `φ(t1)`, which this peer method does not have); off by default, so the peer
//! method is the pure capture-point stepping.
//!
//! A non-finite input keeps the previous `ΔL` of the same step (0 for a new step) and raises
//! `fault`; no NaN leaves the block; nothing allocates.
//!
//! Ports: inputs `motion` (`gaitflow::PlannedMotion`, required), `inclination_rad`,
//! `inclination_rate_rad_per_s` (`Vector2` `[φx, φy]`, stabilisation convention; default
//! upright). Outputs `modification` (`gaitflow::FootModification`), `capture_point_m`
//! (`Vector2`: the unbounded `gain · Δp + offset` in `T`, m, for plots), `modifications` (u64:
//! running count of steps whose `|ΔL|` exceeded `count_threshold_m`, for
//! `WalkingMonitor.footstep_modifications`), `fault` (bool).
//!
//! Params: `gain` (`[1, 1]`: the classic capture point; the optimiser's heuristic (6.16) uses
//! `k_step,a` = 0.5), `offset_m` (`[0, 0]`, added in `T`), `com_height_m` (`None`: from the
//! motion), `gravity_m_per_s2` (9.81), `extrapolate_to_touch_down` (false), `bounds_x_m`
//! (`[-0.2, 0.3]`), `bounds_y_outward_m` (0.2), `bounds_y_inward_m` (0.05),
//! `inclination_compensation` (false), `count_threshold_m` (0.01).
//!
//! Measured (tests/adaptation_peers.rs, 20 N s push from behind, seeds 1–8, 14 s, test
//! profile): graphs/ablation/capture_point.ron stays upright with 8 of 8 seeds (median max
//! |φx| 0.043 rad), push_in_place_adapt.ron (Problem A) with 3 of 8 (falls sideways at
//! 10.5 s on average), adaptation_off falls in 8 of 8 at 8.2 s. Undisturbed walking in place
//! (10 s) it moves every foothold by at most 0.8 cm in x and 1.5 cm in y (10 steps exceed the
//! 1 cm count threshold; max |φx|, |φy| 0.0017, 0.0070 rad).

use super::FootModification;
use super::ModifiedStepCounter;
use super::footstep::StepWindows;
use crate::prediction::input::Plane;
use crate::signals::{Foot, PlannedMotion};
use gaitflow_framework::prelude::*;
use nalgebra::Vector2;

/// Parameters (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CapturePointParams {
    /// `[sagittal, lateral]` gain on the capture-point offset.
    pub gain: [f64; 2],
    /// Constant offset added to `ΔL` in `T`, m.
    pub offset_m: [f64; 2],
    /// Pendulum height `h_c`, m; `None`: planned CoG height above the stance foot.
    pub com_height_m: Option<f64>,
    pub gravity_m_per_s2: f64,
    /// Extrapolate the capture point to the touch-down `t1` (module doc).
    pub extrapolate_to_touch_down: bool,
    /// `[min, max]` of `ΔL_x`, m.
    pub bounds_x_m: [f64; 2],
    /// Largest `ΔL_y` away from / towards the stance foot, m.
    pub bounds_y_outward_m: f64,
    pub bounds_y_inward_m: f64,
    pub inclination_compensation: bool,
    /// `|ΔL|` beyond which a step counts as modified, m.
    pub count_threshold_m: f64,
}

impl Default for CapturePointParams {
    fn default() -> Self {
        CapturePointParams {
            gain: [1.0, 1.0],
            offset_m: [0.0, 0.0],
            com_height_m: None,
            gravity_m_per_s2: 9.81,
            extrapolate_to_touch_down: false,
            bounds_x_m: [-0.2, 0.3],
            bounds_y_outward_m: 0.2,
            bounds_y_inward_m: 0.05,
            inclination_compensation: false,
            count_threshold_m: 0.01,
        }
    }
}

impl CapturePointParams {
    pub fn validate(&self) -> Result<(), String> {
        let fin = |n: &str, v: &[f64]| {
            if v.iter().all(|x| x.is_finite()) { Ok(()) } else { Err(format!("{n}: expected finite values, found {v:?}")) }
        };
        fin("gain", &self.gain)?;
        fin("offset_m", &self.offset_m)?;
        if let Some(h) = self.com_height_m
            && !(h.is_finite() && h >= 0.1)
        {
            return Err(format!("com_height_m: expected a finite height >= 0.1 m, found {h}"));
        }
        if !(self.gravity_m_per_s2.is_finite() && self.gravity_m_per_s2 > 0.0) {
            return Err(format!("gravity_m_per_s2: expected > 0, found {}", self.gravity_m_per_s2));
        }
        let b = self.bounds_x_m;
        if !(b[0].is_finite() && b[1].is_finite() && b[0] <= 0.0 && b[1] >= 0.0) {
            return Err(format!("bounds_x_m: expected finite [min <= 0, max >= 0], found {b:?}"));
        }
        for (n, v) in [("bounds_y_outward_m", self.bounds_y_outward_m), ("bounds_y_inward_m", self.bounds_y_inward_m)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{n}: expected finite >= 0, found {v}"));
            }
        }
        if !(self.count_threshold_m.is_finite() && self.count_threshold_m >= 0.0) {
            return Err(format!("count_threshold_m: expected finite >= 0, found {}", self.count_threshold_m));
        }
        Ok(())
    }
}

/// The capture-point offset (2.19) of one plane for the model angle `phi`, its rate `phid`
/// and the pendulum height `h_c`: `Δx_c + Δẋ_c / ω` with `Δx_c = h_c sin φ`,
/// `Δẋ_c = h_c cos φ φ̇`, `ω = √(g / h_c)`; extrapolated by `e^{ω horizon_s}` (horizon 0: the
/// instantaneous capture point). Returns `(Δp, ω)`.
pub fn capture_point_offset(phi: f64, phid: f64, h_c: f64, g: f64, horizon_s: f64) -> (f64, f64) {
    let omega = (g / h_c).sqrt();
    let (s, c) = phi.sin_cos();
    let dx = h_c * s;
    let dxd = h_c * c * phid;
    ((dx + dxd / omega) * (omega * horizon_s.max(0.0)).exp(), omega)
}

/// The peer method as plain Rust (the block below feeds it).
pub struct CapturePointCore {
    pub params: CapturePointParams,
    last: FootModification,
    sequence: u64,
    modified_steps: ModifiedStepCounter,
    /// The unbounded `gain · Δp + offset` of the last call, `T`, m.
    pub unbounded_m: [f64; 2],
}

impl CapturePointCore {
    pub fn new(params: CapturePointParams) -> Result<Self, String> {
        params.validate()?;
        Ok(CapturePointCore {
            params,
            last: FootModification::default(),
            sequence: 0,
            modified_steps: ModifiedStepCounter::default(),
            unbounded_m: [0.0; 2],
        })
    }

    /// Running count of modified steps.
    pub fn modifications(&self) -> u64 {
        self.modified_steps.count()
    }

    /// The box `P` for a swing foot (`[(lo, hi)]` for `x`, `y`).
    pub fn bounds(&self, swing: Foot) -> [(f64, f64); 2] {
        let p = &self.params;
        [
            (p.bounds_x_m[0], p.bounds_x_m[1]),
            if swing.side() > 0.0 { (-p.bounds_y_inward_m, p.bounds_y_outward_m) } else { (-p.bounds_y_outward_m, p.bounds_y_inward_m) },
        ]
    }

    /// One call at `t0` with the estimated inclination and rate `[φx, φy]`.
    pub fn update(&mut self, motion: &PlannedMotion, t0: f64, incl: [f64; 2], rate: [f64; 2]) -> FootModification {
        let Some(w) = (if motion.samples.is_empty() { None } else { StepWindows::find(motion, t0) }) else {
            self.last = FootModification { valid: false, sequence: self.sequence, time_s: t0, ..Default::default() };
            self.unbounded_m = [0.0; 2];
            return self.last;
        };
        self.sequence += 1;
        let same_step = self.last.valid && self.last.step_index == w.step_index;
        let swing = Foot::from_index(w.swing_foot);
        let mut out = FootModification {
            valid: true,
            sequence: self.sequence,
            time_s: t0,
            step_index: w.step_index,
            swing_foot: swing,
            lift_off_s: w.lift_off_s,
            touch_down_s: w.t1_s,
            origin_yaw_rad: motion.origin.yaw_rad,
            ..Default::default()
        };
        let h_c = match self.params.com_height_m {
            Some(h) => h,
            None => {
                let (s, _) = motion.sample_at(t0);
                (s.cog.p.z - s.feet[swing.other().index()].p.z).max(0.1)
            }
        };
        let horizon = if self.params.extrapolate_to_touch_down { (w.t1_s - t0).max(0.0) } else { 0.0 };
        let bounds = self.bounds(swing);
        for plane in [Plane::Sagittal, Plane::Lateral] {
            let k = plane.horizontal_index();
            let (phi, phid) = (plane.model_angle(incl), plane.model_angle(rate));
            let (dp, _) = capture_point_offset(phi, phid, h_c, self.params.gravity_m_per_s2, horizon);
            let dl = self.params.gain[k] * dp + self.params.offset_m[k];
            if dl.is_finite() && h_c.is_finite() {
                self.unbounded_m[k] = dl;
                out.dl_m[k] = dl.clamp(bounds[k].0, bounds[k].1);
            } else {
                out.fault = true;
                self.unbounded_m[k] = 0.0;
                out.dl_m[k] = if same_step { self.last.dl_m[k] } else { 0.0 };
            }
        }
        let incl_ok = incl.iter().all(|v| v.is_finite());
        out.predicted_inclination_t1_rad = if incl_ok { incl } else { [0.0; 2] };
        if self.params.inclination_compensation && incl_ok {
            // The current inclination stands in for the predicted one (module doc).
            out.compensate_inclination(motion, &w);
        }
        self.modified_steps.observe(w.step_index, out.dl_m, self.params.count_threshold_m);
        self.last = out;
        out
    }
}

/// Block: see the module doc.
pub struct CapturePointStepper {
    core: CapturePointCore,
    motion: In<PlannedMotion>,
    incl: In<Vector2<f64>>,
    rate: In<Vector2<f64>>,
    o_mod: Out<FootModification>,
    o_cp: Out<Vector2<f64>>,
    o_count: Out<u64>,
    o_fault: Out<bool>,
    calls: u64,
    faults: u64,
    max_dl: [f64; 2],
}

impl BlockKind for CapturePointStepper {
    const KIND: &'static str = "CapturePointStepper";
    const SOURCE: &'static str = include_str!("capture_point.rs");
    type Params = CapturePointParams;

    fn build(p: CapturePointParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(CapturePointStepper {
            core: CapturePointCore::new(p)?,
            motion: b.input("motion", "planned motion (pattern generator)"),
            incl: b.input_or("inclination_rad", Vector2::zeros(), "estimated inclination [φx, φy], rad (default upright)"),
            rate: b.input_or("inclination_rate_rad_per_s", Vector2::zeros(), "estimated inclination rate, rad/s (default 0)"),
            o_mod: b.output("modification", "footstep modification Γ from the capture point (2.19)"),
            o_cp: b.output("capture_point_m", "unbounded gain·Δp + offset [x, y] in T, m"),
            o_count: b.output("modifications", "running count of modified steps"),
            o_fault: b.output("fault", "non-finite input (previous value kept)"),
            calls: 0,
            faults: 0,
            max_dl: [0.0; 2],
        })
    }
}

impl Block for CapturePointStepper {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let t = cx.time_s();
        let incl = *cx.get(&self.incl);
        let rate = *cx.get(&self.rate);
        let m = cx.get(&self.motion);
        let out = self.core.update(m, t, [incl.x, incl.y], [rate.x, rate.y]);
        if out.valid {
            self.calls += 1;
            for (mx, d) in self.max_dl.iter_mut().zip(out.dl_m) {
                *mx = mx.max(d.abs());
            }
        }
        self.faults += out.fault as u64;
        let u = self.core.unbounded_m;
        cx.set(&self.o_mod, out);
        cx.set(&self.o_cp, Vector2::new(u[0], u[1]));
        cx.set(&self.o_count, self.core.modifications());
        cx.set(&self.o_fault, out.fault);
        Ok(())
    }

    fn summary(&self) -> Option<String> {
        Some(format!(
            "{} calls, {} modified steps, max |ΔL| x {:.3} m, y {:.3} m, {} faults",
            self.calls,
            self.core.modifications(),
            self.max_dl[0],
            self.max_dl[1],
            self.faults
        ))
    }

    fn reset(&mut self) {
        if let Ok(c) = CapturePointCore::new(self.core.params.clone()) {
            self.core = c;
        }
        self.calls = 0;
        self.faults = 0;
        self.max_dl = [0.0; 2];
    }
}
