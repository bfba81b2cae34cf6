//! JointVelocityFeedforward: improved joint velocity feedforward, thesis eqs. (3.11)–(3.13),
//! and its learning policy (3.14) (section 3.3.3, Figures 3.10–3.12, Table A.1).
//!
//! The tracking error of a joint servo is proportional to its desired velocity,
//! `Δθ(s) = G_e(s) θ̇_d(s)` (3.11) with `G_e = k_e` (3.12) (identified `k_e ≈ 0.005 s` for the
//! hip). Adding `G_e θ̇_d` to the position target of a P position loop `G_p` is the same as
//! scaling the velocity feedforward by `Ĝ_e = 1 + G_e G_p` (3.13). The learnt filter is
//! `Ĝ_e = 1 + k_rl`, i.e. the commanded feedforward per joint is
//!
//! ```text
//! θ̇_ff,i = (1 + k_rl,i) θ̇_d,i
//! ```
//!
//! Learning (3.14): starting from `k_rl = 0` while the robot steps in place, the cost
//! `J_θ,i = sqrt(1/N Σ Δθ_i²)` (RMSE of the tracking error over a trial of two steps) is
//! measured per joint; after every trial each joint whose cost still fell raises its `k_rl` by
//! 0.1 for the next trial, a joint whose cost rose goes back to its best gain and stops. All
//! joints learn at once (same trials). `settle_s` of every trial is skipped so the
//! transient after a gain change does not enter the cost. (Thesis result for the hip: best
//! `k_rl = 1.3`, error reduced by about 90 %, `Ĝ_e = 2.25` with `G_p = 250`.)
//!
//! Default gains: the learnt values of thesis Table A.1 per joint ([`table_a1_gain`]: pelvis,
//! hip rotation/adduction and knee 1.0, hip flexion 1.3, ankle 0.8, toe 0.6, arms 0.8; the
//! camera pan/tilt joints are not listed there and get 0). Learning starts from `k_rl = 0`
//! as in the thesis.
//!
//! Ports: inputs `theta_d`, `theta_dot_d` (motor targets, 24-vector in the URDF joint order
//! [`LOLA_JOINTS`]), optional `theta` (measured motor angles, used for learning; default
//! zeros). Outputs `theta_dot_ff` (24-vector), `k_rl` (24-vector), `learning` (bool: the
//! policy is still running).
//! Params: `k_rl_initial` (none = Table A.1; a number sets all joints), `learn` (false; starts
//! at `k_rl_initial` or 0), `trial_s` (1.6 = two steps of 0.8 s), `settle_s` (0.2),
//! `increment` (0.1), `max_k_rl` (5.0), `start_s` (0: time the first trial begins — start it
//! once stepping in place is steady, or the first trial, which includes standing, is the
//! cheapest and learning stops at once), `error_delay_s` (0: the tracking error is taken as
//! the drive sees it, `Δθ(t) = θ_d(t − τ) − θ(t)`: with LOLA's EtherCAT the target reaches the
//! drive one 1 ms cycle after it leaves the local control and the encoder reading comes back
//! one cycle later, `τ = 0.002 s`; at most 16 ticks).
//! Output `cost` (24-vector): the cost (3.14) of every joint in the last completed trial.

use super::JointVector;
use gaitflow_framework::prelude::*;

/// LOLA's joints in the order of `graphs/robots/lola.urdf` (the order of every joint vector).
pub const LOLA_JOINTS: [&str; 24] = [
    "pelvis_rot",
    "pelvis_add",
    "l_hip_rot",
    "l_hip_add",
    "l_hip_flex",
    "l_knee",
    "l_ankle_flex",
    "l_ankle_add",
    "l_toe",
    "r_hip_rot",
    "r_hip_add",
    "r_hip_flex",
    "r_knee",
    "r_ankle_flex",
    "r_ankle_add",
    "r_toe",
    "l_shoulder_flex",
    "l_shoulder_add",
    "l_elbow",
    "r_shoulder_flex",
    "r_shoulder_add",
    "r_elbow",
    "head_pan",
    "head_tilt",
];

/// The learnt feedforward gain `k_rl` of thesis Table A.1 for a joint name (0 for joints
/// the table does not list: camera pan/tilt).
pub fn table_a1_gain(name: &str) -> f64 {
    let n = name.trim_start_matches("l_").trim_start_matches("r_");
    match n {
        "pelvis_rot" | "pelvis_add" | "hip_rot" | "hip_add" | "knee" => 1.0,
        "hip_flex" => 1.3,
        "ankle_flex" | "ankle_add" | "shoulder_flex" | "shoulder_add" | "elbow" => 0.8,
        "toe" => 0.6,
        _ => 0.0,
    }
}

/// The feedforward `θ̇_ff = (1 + k_rl) θ̇_d` of (3.13) for `N` joints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityFeedforward<const N: usize> {
    pub k_rl: [f64; N],
}

impl<const N: usize> VelocityFeedforward<N> {
    pub fn new(k_rl: [f64; N]) -> Self {
        VelocityFeedforward { k_rl }
    }

    /// `θ̇_ff,i = (1 + k_rl,i) θ̇_d,i`; a non-finite `θ̇_d,i` gives 0.
    pub fn apply(&self, theta_dot_d: &[f64; N], out: &mut [f64; N]) {
        for i in 0..N {
            let v = (1.0 + self.k_rl[i]) * theta_dot_d[i];
            out[i] = if v.is_finite() { v } else { 0.0 };
        }
    }

    /// The `k_rl` equivalent to an identified `k_e` with position gain `G_p`:
    /// `Ĝ_e − 1 = k_e G_p` of (3.13).
    pub fn gain_from_identification(k_e_s: f64, g_p_per_s: f64) -> f64 {
        k_e_s * g_p_per_s
    }
}

/// RMSE of (3.14).
pub fn rmse(errors: &[f64]) -> f64 {
    if errors.is_empty() {
        return 0.0;
    }
    (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt()
}

/// The learning policy of section 3.3.3 for `N` joints at once.
#[derive(Debug, Clone)]
pub struct FeedforwardLearner<const N: usize> {
    k: [f64; N],
    best_k: [f64; N],
    best_cost: [f64; N],
    done: [bool; N],
    sum_sq: [f64; N],
    count: usize,
    sample: usize,
    trial_samples: usize,
    settle_samples: usize,
    increment: f64,
    max_k: f64,
    trials: usize,
    last_cost: [f64; N],
}

impl<const N: usize> FeedforwardLearner<N> {
    /// A learner with trials of `trial_samples` samples of which the first `settle_samples`
    /// are skipped; gains start at `k0` and rise by `increment` up to `max_k`.
    pub fn new(k0: f64, trial_samples: usize, settle_samples: usize, increment: f64, max_k: f64) -> Result<Self, String> {
        if trial_samples <= settle_samples {
            return Err(format!("a trial needs more samples ({trial_samples}) than it skips ({settle_samples})"));
        }
        if !(k0.is_finite() && increment.is_finite() && increment > 0.0 && max_k.is_finite()) {
            return Err(format!("k0, increment > 0 and max_k must be finite, found {k0}, {increment}, {max_k}"));
        }
        Ok(FeedforwardLearner {
            k: [k0; N],
            best_k: [k0; N],
            best_cost: [f64::INFINITY; N],
            done: [false; N],
            sum_sq: [0.0; N],
            count: 0,
            sample: 0,
            trial_samples,
            settle_samples,
            increment,
            max_k,
            trials: 0,
            last_cost: [f64::NAN; N],
        })
    }

    /// Gains to use now.
    pub fn gains(&self) -> &[f64; N] {
        &self.k
    }

    /// Every joint has stopped.
    pub fn finished(&self) -> bool {
        self.done.iter().all(|d| *d)
    }

    /// Completed trials.
    pub fn trials(&self) -> usize {
        self.trials
    }

    /// Cost (3.14) of the last completed trial per joint.
    pub fn last_cost(&self) -> &[f64; N] {
        &self.last_cost
    }

    /// Best cost found per joint.
    pub fn best_cost(&self) -> &[f64; N] {
        &self.best_cost
    }

    /// Feeds one sample of the tracking errors `Δθ = θ_d − θ`; returns true when a trial
    /// ended (the gains may have changed). Non-finite errors are skipped.
    pub fn observe(&mut self, err: &[f64; N]) -> bool {
        if self.finished() {
            return false;
        }
        if self.sample >= self.settle_samples && err.iter().all(|e| e.is_finite()) {
            for (s, e) in self.sum_sq.iter_mut().zip(err) {
                *s += e * e;
            }
            self.count += 1;
        }
        self.sample += 1;
        if self.sample < self.trial_samples {
            return false;
        }
        let n = self.count.max(1) as f64;
        for i in 0..N {
            let cost = (self.sum_sq[i] / n).sqrt();
            self.last_cost[i] = cost;
            if self.done[i] {
                continue;
            }
            if self.count > 0 && cost < self.best_cost[i] {
                self.best_cost[i] = cost;
                self.best_k[i] = self.k[i];
                let next = self.k[i] + self.increment;
                if next > self.max_k + 1e-12 {
                    self.done[i] = true;
                } else {
                    self.k[i] = next;
                }
            } else {
                self.k[i] = self.best_k[i];
                self.done[i] = true;
            }
        }
        self.sum_sq = [0.0; N];
        self.count = 0;
        self.sample = 0;
        self.trials += 1;
        true
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FeedforwardParams {
    /// `None`: Table A.1 per joint; a number: that gain for all joints.
    pub k_rl_initial: Option<f64>,
    pub learn: bool,
    pub trial_s: f64,
    pub settle_s: f64,
    pub increment: f64,
    pub max_k_rl: f64,
    pub start_s: f64,
    pub error_delay_s: f64,
}

impl Default for FeedforwardParams {
    fn default() -> Self {
        FeedforwardParams {
            k_rl_initial: None,
            learn: false,
            trial_s: 1.6,
            settle_s: 0.2,
            increment: 0.1,
            max_k_rl: 5.0,
            start_s: 0.0,
            error_delay_s: 0.0,
        }
    }
}

/// Largest `error_delay_s` in ticks.
pub const MAX_ERROR_DELAY: usize = 16;

/// Block adapter of [`VelocityFeedforward`] and [`FeedforwardLearner`] (module doc).
pub struct JointVelocityFeedforward {
    ff: VelocityFeedforward<24>,
    learner: Option<FeedforwardLearner<24>>,
    k0: [f64; 24],
    learn_k0: f64,
    start_s: f64,
    /// Past targets for the delayed error (ring buffer of `delay + 1`).
    history: [JointVector; MAX_ERROR_DELAY + 1],
    delay: usize,
    head: usize,
    cost_out: Out<JointVector>,
    theta_d: In<JointVector>,
    theta_dot_d: In<JointVector>,
    theta: In<JointVector>,
    out: Out<JointVector>,
    k_rl: Out<JointVector>,
    learning: Out<bool>,
}

impl BlockKind for JointVelocityFeedforward {
    const KIND: &'static str = "JointVelocityFeedforward";
    const SOURCE: &'static str = include_str!("feedforward.rs");
    type Params = FeedforwardParams;

    fn build(p: FeedforwardParams, b: &mut Build<'_>) -> Result<Self, String> {
        let dt = b.require_period()?;
        if !(p.trial_s.is_finite() && p.settle_s.is_finite() && p.settle_s >= 0.0) {
            return Err(format!("trial_s and settle_s must be finite, found {} and {}", p.trial_s, p.settle_s));
        }
        if let Some(k) = p.k_rl_initial
            && !k.is_finite()
        {
            return Err(format!("k_rl_initial must be finite, found {k}"));
        }
        let learn_k0 = p.k_rl_initial.unwrap_or(0.0);
        if !(p.start_s.is_finite() && p.error_delay_s.is_finite() && p.error_delay_s >= 0.0) {
            return Err(format!("start_s and error_delay_s >= 0 must be finite, found {} and {}", p.start_s, p.error_delay_s));
        }
        let delay = (p.error_delay_s / dt).round() as usize;
        if delay > MAX_ERROR_DELAY {
            return Err(format!(
                "error_delay_s: at most {MAX_ERROR_DELAY} ticks ({} s), found {} s",
                MAX_ERROR_DELAY as f64 * dt,
                p.error_delay_s
            ));
        }
        let learner = if p.learn {
            let (trial, settle) = ((p.trial_s / dt).round() as usize, (p.settle_s / dt).round() as usize);
            Some(FeedforwardLearner::new(learn_k0, trial, settle, p.increment, p.max_k_rl)?)
        } else {
            None
        };
        let k0 = match (p.k_rl_initial, p.learn) {
            (Some(k), _) => [k; 24],
            (None, true) => [0.0; 24],
            (None, false) => LOLA_JOINTS.map(table_a1_gain),
        };
        Ok(JointVelocityFeedforward {
            ff: VelocityFeedforward::new(k0),
            learner,
            k0,
            learn_k0,
            start_s: p.start_s,
            history: [JointVector::zeros(); MAX_ERROR_DELAY + 1],
            delay,
            head: 0,
            cost_out: b.output("cost", "cost (3.14) per joint of the last completed trial, rad (0 before)"),
            theta_d: b.input("theta_d", "motor angle targets, rad"),
            theta_dot_d: b.input("theta_dot_d", "motor rate targets, rad/s"),
            theta: b.input_or("theta", JointVector::zeros(), "measured motor angles (for learning), rad"),
            out: b.output("theta_dot_ff", "velocity feedforward (1 + k_rl) θ̇_d, rad/s"),
            k_rl: b.output("k_rl", "feedforward gains k_rl"),
            learning: b.output("learning", "the learning policy is running"),
        })
    }
}

impl Block for JointVelocityFeedforward {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        if let Some(l) = &mut self.learner {
            // θ_d of `delay` ticks ago (the oldest entry of the ring once it is full).
            self.head = (self.head + 1) % (self.delay + 1);
            self.history[self.head] = *cx.get(&self.theta_d);
            let td = self.history[(self.head + 1) % (self.delay + 1)];
            let t = cx.get(&self.theta);
            if cx.time_s() + 1e-9 >= self.start_s + self.delay as f64 * cx.dt_s() {
                let mut e = [0.0; 24];
                for i in 0..24 {
                    e[i] = td[i] - t[i];
                }
                l.observe(&e);
            }
            self.ff.k_rl = *l.gains();
            let c = l.last_cost().map(|c| if c.is_finite() { c } else { 0.0 });
            cx.set(&self.cost_out, JointVector::from(c));
        }
        let v: [f64; 24] = (*cx.get(&self.theta_dot_d)).into();
        let mut o = [0.0; 24];
        self.ff.apply(&v, &mut o);
        cx.set(&self.out, JointVector::from(o));
        cx.set(&self.k_rl, JointVector::from(self.ff.k_rl));
        cx.set(&self.learning, self.learner.as_ref().is_some_and(|l| !l.finished()));
        Ok(())
    }

    fn reset(&mut self) {
        self.ff.k_rl = self.k0;
        self.history = [JointVector::zeros(); MAX_ERROR_DELAY + 1];
        self.head = 0;
        if let Some(l) = &mut self.learner
            && let Ok(n) = FeedforwardLearner::new(self.learn_k0, l.trial_samples, l.settle_samples, l.increment, l.max_k)
        {
            *l = n;
        }
    }
}
