//! Signal types shared by the walking stack (thesis section 3.2.3, Figure 3.4 and 3.8).
//!
//! Everything here is a plain value type that travels on wires, is recorded to MCAP and can be
//! replayed. Fixed-size wherever possible (arrays, nalgebra fixed vectors) so that copying a
//! value allocates nothing; the one exception is [`PlannedMotion`], whose samples live in an
//! owned `Vec` (see its doc for why).
//!
//! Conventions used by every type:
//!
//! - **Foot index**: `0` = right foot (`f1`, "FR"), `1` = left foot (`f2`, "FL"), as in thesis
//!   Table 4.1. [`Foot::index`] converts.
//! - **Planning frame** `P`: a world-fixed, horizontal frame in which the global control plans
//!   (origin on the ground midway between the feet at start-up, `x` forward, `z` up). It is the
//!   planning frame `T` of section 3.2.4 without the re-anchoring at every step; the pose of the
//!   current stance foot is given where a consumer needs `T` itself
//!   ([`PlannedMotion::origin`]).
//! - **Foot reference point**: the centre of the sole at contact level (`z = 0` standing on
//!   flat ground).
//! - **A step** is a double-support (DS) phase followed by a single-support (SS) phase: the
//!   step starts when the previous swing foot touches down and ends when its own swing foot
//!   touches down (the lift-off is at `t_ds`, the touch-down at `t_c`, cf. eq. (4.37) and
//!   section 6.4.4).
//! - Units are in the field names (`_m`, `_s`, `_rad`, `_n`, `_nm`). Fields that hold time
//!   derivatives say so in their doc.
//!
//! # Frames of the directional signals
//!
//! Four frames (thesis 3.2.4; a heading is a yaw about the vertical):
//!
//! - `P`, the planning frame above; a simulated scenario turned by the robot's
//!   `start_yaw_rad` is turned with it, so the controller never sees the world's yaw.
//! - `H`, the heading frame: `P` turned by the planned upper-body heading
//!   `ψ = w_d.pos.body_orient_rad.z` (x forward along the heading, y to the left).
//! - `T`, the step frame: `P` moved to the stance foot and turned by its heading
//!   ([`PlannedMotion::origin`]); the prediction models and the adaptation work in its planes.
//! - body: the upper body's (IMU's) own axes.
//!
//! | signal | frame |
//! |---|---|
//! | [`WalkingCommand`] | velocities, step lengths and rotations relative to the robot (`H`) |
//! | [`Step`] (in [`StepPlan`], [`WalkingState`]) | relative to the stance foot (`Lx` along its heading, `Ly` to its left) |
//! | [`TaskSpace`], [`TaskSpaceSample`] (`w_d`, `w_mod`) | `P`: CoG, foot offsets from the CoG, upper-body heading; foot orientations relative to the upper body; inclinations body-frame |
//! | [`ContactWrench`] (`λ_d`, `λ_mod`) | `P` (moments about `point_m`) |
//! | `FootWrenches` (`Λ_mod`, the measured `feet`) | `P`-aligned, at the sole reference points |
//! | [`Pose2`], [`MotionSample`], [`PlannedMotion`] | `P`; `feet_roll`/`feet_pitch` about the foot's own axes |
//! | inclinations `[φx, φy]` and their rates (IMU, estimators, monitor) | body: leans in the sagittal and lateral plane of the upper body's heading, unchanged by a yaw |
//! | IMU angular velocity and specific force | body (IMU axes) |
//! | `InertialStabilization.stab` (`[T_x, T_y, F_z]`) | `H` (turned into `P` before it is added to `λ_d`) |
//! | `HybridForceControl` offsets (foot z, roll, pitch) | the foot's heading frame |
//! | footstep modifications `ΔL`, `CogModification` (adaptation) | `T` of their `origin_yaw_rad` |
//! | `FootholdOffset` | `P` |
//! | estimated external force (`Ekf`) | `P` |
//!
//! Every block that takes or produces directional quantities has a test that turns its whole
//! input by a yaw and checks that its output turns with it or stays (`blocks/tests/local_yaw.rs`,
//! the `yaw_invariance` modules of `estimation`, `prediction`, `adaptation`, `global`,
//! `obstacles`).

use gaitflow_framework::Signal;
use nalgebra::{SVector, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// Most steps a [`StepPlan`] holds (thesis 3.2.3: "four to ten future steps").
pub const MAX_PLAN_STEPS: usize = 10;
/// Fewest steps a walking [`StepPlan`] should hold (thesis 3.2.3).
pub const MIN_PLAN_STEPS: usize = 4;
/// Most phase intervals a [`PlannedMotion`] lists.
pub const MAX_PHASES: usize = 8;

// ---------------------------------------------------------------------------------------------
// Feet, commands, steps
// ---------------------------------------------------------------------------------------------

/// One of the two feet.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Foot {
    /// Right foot, index 0 (`f1`).
    #[default]
    Right,
    /// Left foot, index 1 (`f2`).
    Left,
}

impl Foot {
    /// Array index: right 0, left 1.
    pub fn index(self) -> usize {
        match self {
            Foot::Right => 0,
            Foot::Left => 1,
        }
    }

    /// The other foot.
    pub fn other(self) -> Foot {
        match self {
            Foot::Right => Foot::Left,
            Foot::Left => Foot::Right,
        }
    }

    /// `+1` for the left foot, `-1` for the right one (the side of the foot in `y`).
    pub fn side(self) -> f64 {
        match self {
            Foot::Right => -1.0,
            Foot::Left => 1.0,
        }
    }

    /// The foot with array index `i` (0 right, anything else left).
    pub fn from_index(i: usize) -> Foot {
        if i == 0 { Foot::Right } else { Foot::Left }
    }
}

/// How a [`WalkingCommand`] describes the motion (thesis 3.2.3: "a 2D-velocity vector with a
/// desired curvature or desired step lengths and step time").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum CommandMode {
    /// `velocity_x/y_m_per_s` and `curvature_per_m` (+ optional `step_time_s`).
    #[default]
    Velocity,
    /// `step_length_x/y_m`, `step_rotation_rad` and `step_time_s`.
    StepParameters,
}

/// High-level walking command from the operator / monitoring computer (Figure 3.4, input of
/// the global control). The default is "stand".
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct WalkingCommand {
    /// Walk (true) or come to a stop and stand (false).
    pub walk: bool,
    pub mode: CommandMode,
    /// Forward walking speed in the heading direction, m/s (velocity mode).
    pub velocity_x_m_per_s: f64,
    /// Sideways walking speed, positive to the left, m/s (velocity mode).
    pub velocity_y_m_per_s: f64,
    /// Path curvature κ, 1/m: heading change per metre walked forward (velocity mode).
    pub curvature_per_m: f64,
    /// Step length in `x`: distance between consecutive footholds along the heading, m
    /// (step-parameter mode). 0 = walking in place.
    pub step_length_x_m: f64,
    /// Sideways displacement of the robot per step, positive to the left, m (step-parameter
    /// mode).
    pub step_length_y_m: f64,
    /// Heading change per step, positive to the left, rad (step-parameter mode).
    pub step_rotation_rad: f64,
    /// Step time (DS + SS), s; `<= 0` selects the planner's default (both modes).
    pub step_time_s: f64,
}

impl Default for WalkingCommand {
    fn default() -> Self {
        WalkingCommand {
            walk: false,
            mode: CommandMode::Velocity,
            velocity_x_m_per_s: 0.0,
            velocity_y_m_per_s: 0.0,
            curvature_per_m: 0.0,
            step_length_x_m: 0.0,
            step_length_y_m: 0.0,
            step_rotation_rad: 0.0,
            step_time_s: 0.0,
        }
    }
}
gaitflow_framework::impl_signal!(WalkingCommand, "gaitflow::WalkingCommand");

/// What a step does.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum StepKind {
    /// Standing still (no swing; the initial state and after a stop).
    #[default]
    Stand,
    /// First step out of standing: its DS is the start-walking weight shift.
    Start,
    /// A normal walking step.
    Walk,
    /// Stop walking: a DS only (`ss_duration_s = 0`) that shifts the ZMP to the middle of the
    /// feet, after which the robot stands.
    Stop,
}

/// Parameters of one step (thesis 3.2.3: "step lengths in x and y direction, maximal swing foot
/// height, step timing for SS and DS, reference CoG height and others").
///
/// The new foothold of `swing_foot` is placed relative to the stance foot `s` (the other foot)
/// as `s ⊕ (0, σw/2, 0) ⊕ (0, 0, θ) ⊕ (Lx, σw/2 + Ly, 0)` in SE(2), with `σ = +1` for a left
/// swing foot and `-1` for a right one, `w = width_m`, `θ = rotation_rad`: the robot turns
/// about the point midway between the feet, then steps `Lx` forward and `Ly` sideways.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Step {
    /// Absolute step number (counts up over the whole run; the standing pose is step 0).
    pub index: u64,
    pub kind: StepKind,
    /// The foot that swings in this step's SS phase (lands at the end of the step).
    pub swing_foot: Foot,
    /// Step length `Lx`: foothold advance along the heading relative to the stance foot, m.
    pub length_x_m: f64,
    /// Step length `Ly`: sideways foothold offset beyond the nominal width, positive left, m.
    pub length_y_m: f64,
    /// Heading change of the new foothold relative to the stance foot, rad.
    pub rotation_rad: f64,
    /// Nominal lateral distance of the foot centres, m.
    pub width_m: f64,
    /// Height of the new foothold relative to the stance foot, m (stairs, 0 on flat ground).
    pub height_z_m: f64,
    /// Maximal swing-foot height above the higher of lift-off and landing point, m.
    pub swing_height_m: f64,
    /// Duration of the DS phase that starts the step, s.
    pub ds_duration_s: f64,
    /// Duration of the SS (swing) phase that ends the step, s (0 for a stop step).
    pub ss_duration_s: f64,
    /// Reference CoG height above the ground reached during this step, m.
    pub cog_height_m: f64,
}

impl Default for Step {
    fn default() -> Self {
        Step {
            index: 0,
            kind: StepKind::Stand,
            swing_foot: Foot::Right,
            length_x_m: 0.0,
            length_y_m: 0.0,
            rotation_rad: 0.0,
            width_m: 0.2,
            height_z_m: 0.0,
            swing_height_m: 0.05,
            ds_duration_s: 0.16,
            ss_duration_s: 0.64,
            cog_height_m: 0.9,
        }
    }
}

impl Step {
    /// Step time: DS + SS, s.
    pub fn duration_s(&self) -> f64 {
        self.ds_duration_s + self.ss_duration_s
    }

    /// The stance foot of the SS phase.
    pub fn stance_foot(&self) -> Foot {
        self.swing_foot.other()
    }

    /// True if all numbers are finite and the durations non-negative.
    pub fn is_valid(&self) -> bool {
        let f = [
            self.length_x_m,
            self.length_y_m,
            self.rotation_rad,
            self.width_m,
            self.height_z_m,
            self.swing_height_m,
            self.ds_duration_s,
            self.ss_duration_s,
            self.cog_height_m,
        ];
        f.iter().all(|v| v.is_finite())
            && self.ds_duration_s >= 0.0
            && self.ss_duration_s >= 0.0
            && self.cog_height_m > 0.0
            && (self.kind == StepKind::Stop || self.kind == StepKind::Stand || self.ss_duration_s > 0.0)
    }
}

/// The step sequence: the current step and 3–9 future steps (thesis 3.2.3: "four to ten future
/// steps ... determined once after every completed step"). `steps[..count]` are valid and
/// their indices are consecutive, starting at `first_index`. An empty plan (count 0) means
/// "stand".
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepPlan {
    /// Index of `steps[0]`.
    pub first_index: u64,
    /// Number of valid steps.
    pub count: u32,
    pub steps: [Step; MAX_PLAN_STEPS],
}
gaitflow_framework::impl_signal!(StepPlan, "gaitflow::StepPlan");

impl StepPlan {
    /// The valid steps.
    pub fn steps(&self) -> &[Step] {
        &self.steps[..(self.count as usize).min(MAX_PLAN_STEPS)]
    }

    /// The step with absolute index `index`, if the plan holds it.
    pub fn get(&self, index: u64) -> Option<&Step> {
        let i = index.checked_sub(self.first_index)?;
        self.steps().get(usize::try_from(i).ok()?)
    }

    /// The steps from absolute index `index` on (empty if the plan does not hold it).
    pub fn from_index(&self, index: u64) -> &[Step] {
        match index.checked_sub(self.first_index).and_then(|i| usize::try_from(i).ok()) {
            Some(i) if i < self.steps().len() => &self.steps()[i..],
            _ => &[],
        }
    }

    /// Appends a step (its index is set to follow the last one); false if full.
    pub fn push(&mut self, mut s: Step) -> bool {
        let n = self.count as usize;
        if n >= MAX_PLAN_STEPS {
            return false;
        }
        s.index = self.first_index + n as u64;
        self.steps[n] = s;
        self.count += 1;
        true
    }

    /// Empties the plan; the next pushed step gets index `first_index`.
    pub fn clear(&mut self, first_index: u64) {
        self.first_index = first_index;
        self.count = 0;
        self.steps = [Step::default(); MAX_PLAN_STEPS];
    }
}

// ---------------------------------------------------------------------------------------------
// Walking state and events
// ---------------------------------------------------------------------------------------------

/// State of the walking state machine (thesis 3.2.3: "standing, start walking, walking and
/// stop walking"; walking is split into SS and DS).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum WalkingPhase {
    #[default]
    Standing,
    /// The DS phase of the first step: the weight shift out of standing.
    StartWalking,
    /// Walking, both feet on the ground.
    DoubleSupport,
    /// Walking, one foot swinging.
    SingleSupport,
    /// The final DS after the last touch-down, until the robot stands.
    StopWalking,
}
gaitflow_framework::impl_signal!(WalkingPhase, "gaitflow::WalkingPhase");

impl WalkingPhase {
    /// Both feet are planned on the ground.
    pub fn is_double_support(self) -> bool {
        !matches!(self, WalkingPhase::SingleSupport)
    }
}

/// Output of the walking state machine.
///
/// Times are absolute logical times in s. No field is ever NaN or infinite (recordings must
/// replay); a phase without a planned end (standing) has `phase_end_s = phase_start_s`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WalkingState {
    pub phase: WalkingPhase,
    /// Index of the current step (the last one while standing).
    pub step_index: u64,
    /// The current step as the machine executes it (parameters latched at its start; a stop
    /// the machine made on its own is described here too).
    pub step: Step,
    /// Feet planned on the ground now: `[right, left]`.
    pub planned_contact: [bool; 2],
    /// Start of the current step, s.
    pub step_start_s: f64,
    /// Start of the current phase, s.
    pub phase_start_s: f64,
    /// Planned end of the current phase, s.
    pub phase_end_s: f64,
    /// Time since the phase started, s.
    pub time_in_phase_s: f64,
    /// The last touch-down was an early contact (sensed before the planned time).
    pub early_contact: bool,
    /// How much earlier than planned the last touch-down was, s (0 unless early). The DS it
    /// started is longer by this much, so the rest of the plan keeps its timing.
    pub early_by_s: f64,
    /// The last planned touch-down passed without sensed contact (sensors wired only).
    pub late_contact: bool,
    /// Number of touch-downs so far.
    pub touch_downs: u64,
    /// The machine stopped on a fault: the plan lacked the next step, or the `fault` input
    /// was raised while walking (latched until `reset`; see the state machine's doc).
    pub fault: bool,
}
gaitflow_framework::impl_signal!(WalkingState, "gaitflow::WalkingState");

/// Payload of the state machine's `step_start` and `touch_down` events.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepEvent {
    /// The step that starts (`step_start`) or whose swing foot touched down (`touch_down`).
    pub index: u64,
    pub kind: StepKind,
    pub swing_foot: Foot,
    /// Logical time of the event, s.
    pub time_s: f64,
    /// Touch-down sensed before the planned time (early-contact event); on `step_start` it
    /// says whether the step was started by an early contact.
    pub early_contact: bool,
}
gaitflow_framework::impl_signal!(StepEvent, "gaitflow::StepEvent");

// ---------------------------------------------------------------------------------------------
// Task space, forces
// ---------------------------------------------------------------------------------------------

/// Position, velocity and acceleration of a point (m, m/s, m/s²).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Kin3 {
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub a: Vector3<f64>,
}

/// Value, first and second time derivative of a scalar coordinate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Kin1 {
    pub p: f64,
    pub v: f64,
    pub a: f64,
}

/// A task-space vector `w ∈ R^22` (thesis 3.2.3), all in the planning frame:
/// feet relative to the CoG (`T r_CoG,FR`, `T r_CoG,FL`), feet orientation relative to the
/// upper body (`T s_TFR`, `T s_TFL`; roll, pitch, yaw), absolute CoG (`T r_CoG`), absolute
/// upper-body orientation (`T s_T`: inclinations φx, φy and yaw), toe angles (`q_TR`, `q_TL`)
/// and camera pan/tilt. In [`TaskSpaceSample::vel`]/[`acc`](TaskSpaceSample::acc) the same
/// fields hold first/second time derivatives (m/s, rad/s, ...).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TaskSpace {
    /// Foot reference points relative to the CoG, `[right, left]`, m.
    pub foot_rel_cog_m: [Vector3<f64>; 2],
    /// Foot orientation relative to the upper body (roll, pitch, yaw), `[right, left]`, rad.
    pub foot_orient_rad: [Vector3<f64>; 2],
    /// CoG position, m.
    pub cog_m: Vector3<f64>,
    /// Upper-body orientation (φx, φy, yaw), rad.
    pub body_orient_rad: Vector3<f64>,
    /// Toe joint angles `[right, left]`, rad.
    pub toe_rad: [f64; 2],
    /// Camera head `[pan, tilt]`, rad.
    pub pan_tilt_rad: [f64; 2],
}

impl TaskSpace {
    /// Dimension of the task space (thesis 3.2.3: `w ∈ R^22`).
    pub const DIM: usize = 22;

    /// The 22 coordinates in the order of the fields.
    pub fn to_vector(&self) -> SVector<f64, 22> {
        let mut w = SVector::<f64, 22>::zeros();
        let mut k = 0;
        let mut put = |v: &[f64]| {
            for x in v {
                w[k] = *x;
                k += 1;
            }
        };
        put(self.foot_rel_cog_m[0].as_slice());
        put(self.foot_rel_cog_m[1].as_slice());
        put(self.foot_orient_rad[0].as_slice());
        put(self.foot_orient_rad[1].as_slice());
        put(self.cog_m.as_slice());
        put(self.body_orient_rad.as_slice());
        put(&self.toe_rad);
        put(&self.pan_tilt_rad);
        w
    }

    /// Inverse of [`to_vector`](Self::to_vector).
    pub fn from_vector(w: &SVector<f64, 22>) -> Self {
        let v3 = |i: usize| Vector3::new(w[i], w[i + 1], w[i + 2]);
        TaskSpace {
            foot_rel_cog_m: [v3(0), v3(3)],
            foot_orient_rad: [v3(6), v3(9)],
            cog_m: v3(12),
            body_orient_rad: v3(15),
            toe_rad: [w[18], w[19]],
            pan_tilt_rad: [w[20], w[21]],
        }
    }
}

/// The ideal task-space target `w_d`, `ẇ_d`, `ẅ_d` at one instant (output of the pattern
/// sampler for the local control).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TaskSpaceSample {
    /// Logical time the sample belongs to, s.
    pub time_s: f64,
    pub pos: TaskSpace,
    /// Time derivative of `pos`.
    pub vel: TaskSpace,
    /// Second time derivative of `pos`.
    pub acc: TaskSpace,
    /// Planned walking phase at this instant.
    pub phase: WalkingPhase,
    /// Feet planned on the ground `[right, left]`.
    pub planned_contact: [bool; 2],
    /// False before the first pattern arrived, or when the sampler had to hold a motion that
    /// was not at rest past its end (fault).
    pub valid: bool,
}
gaitflow_framework::impl_signal!(TaskSpaceSample, "gaitflow::TaskSpaceSample");

/// The ideal total contact wrench `λ_d = [F_0, T_0]` (thesis 3.2.3).
///
/// `torque_nm` is the moment about `point_m`, the ρ-weighted mean of the foot reference points
/// (`Σ ρ_i r_fi`), so that foot `i` is to carry `ρ_i F_0` and `ρ_i T_0` about its own
/// reference point (`Λ = [ρ_f1 λ, ρ_f2 λ]`, section 3.2.3).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ContactWrench {
    /// Total contact force, N.
    pub force_n: Vector3<f64>,
    /// Total contact moment about `point_m`, N·m.
    pub torque_nm: Vector3<f64>,
    /// Reference point of `torque_nm`, m (planning frame).
    pub point_m: Vector3<f64>,
}
gaitflow_framework::impl_signal!(ContactWrench, "gaitflow::ContactWrench");

/// Desired force distribution ρ between the feet (load factors, thesis 3.2.3 and eq. (4.18)).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ForceDistribution {
    /// Load factors `[ρ_f1 (right), ρ_f2 (left)]`, each in [0, 1], sum 1.
    pub rho: [f64; 2],
    /// Feet planned on the ground `[right, left]`.
    pub planned_contact: [bool; 2],
}
gaitflow_framework::impl_signal!(ForceDistribution, "gaitflow::ForceDistribution");

// ---------------------------------------------------------------------------------------------
// Planned motion (input of the prediction models)
// ---------------------------------------------------------------------------------------------

/// A planar pose on the ground: position (m) and heading (rad).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
}

/// One sample of the planned motion on the integration grid (planning frame).
///
/// `body` is the body mass `r_b` of the three-mass model: the CoG of the robot without the two
/// foot masses (thesis 4.3.1, footnote 1); `feet` are `r_f1` (right) and `r_f2` (left).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MotionSample {
    /// Whole-robot CoG.
    pub cog: Kin3,
    /// Body mass `r_b`.
    pub body: Kin3,
    /// Foot reference points `[r_f1, r_f2]`.
    pub feet: [Kin3; 2],
    /// Foot headings `[right, left]`, rad (rad/s, rad/s²).
    pub feet_yaw: [Kin1; 2],
    /// Foot roll `[right, left]` about the foot's own x axis, rad (`R_foot = R_z(yaw) R_y(pitch)
    /// R_x(roll)`; zero on level ground). Interpolated linearly between grid samples.
    pub feet_roll: [Kin1; 2],
    /// Foot pitch `[right, left]` about the foot's y axis, rad (positive: toes down).
    /// Interpolated linearly between grid samples.
    pub feet_pitch: [Kin1; 2],
    /// Upper-body heading, rad.
    pub body_yaw: Kin1,
    /// Planned ZMP (including the modification of eq. (2.13)), m.
    pub zmp_m: Vector2<f64>,
    /// Load factors `[ρ_f1, ρ_f2]`.
    pub rho: [f64; 2],
    /// Ideal total contact force `F_0 = Σ m_j (r̈_j + g)`, N.
    pub force_n: Vector3<f64>,
    /// Ideal contact moment `T_id` about the ρ-weighted foot point, `[T_x, T_y]`, N·m.
    pub t_id_nm: Vector2<f64>,
    /// Desired upper-body inclination `[φx, φy]`, rad (upright: 0).
    pub inclination_d_rad: Vector2<f64>,
    /// Feet planned on the ground `[right, left]`.
    pub contact: [bool; 2],
}

/// One DS/SS/standing interval of a [`PlannedMotion`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseInterval {
    pub phase: WalkingPhase,
    pub step_index: u64,
    /// Absolute start and end, s (`end_s = start_s` for the final, open-ended standing).
    pub start_s: f64,
    pub end_s: f64,
    /// Swing foot (meaningful for SS).
    pub swing_foot: Foot,
    /// Feet on the ground `[right, left]`.
    pub contact: [bool; 2],
}

/// The ideal planned motion, sampled in advance on a fixed integration grid over the horizon
/// the prediction models need (thesis 6.4.1: "the ideal trajectories r_b(t), r_f1(t), r_f2(t)
/// are evaluated at the time steps for the prediction horizon in advance and are stored into an
/// array"; section 4.3: the models need r_b, r_f1, r_f2, ρ, T_id and the phase timing).
///
/// Grid: `samples[i]` holds the motion at `t0_s + i·dt_s`. The horizon is two steps from the
/// start of the current step (section 3.2.3: the CoG is planned "for a time horizon of two
/// steps"), i.e. it ends at the planned touch-down of the next step — exactly the interval
/// `[t0, t2]` the footstep optimisation integrates (6.4.1). The pattern generators use
/// `dt_s = 5 ms` by default (thesis 4.3.5: Euler steps of 1–3 ms are enough, so a 1 or 3 ms
/// predictor resamples with [`sample_at`](Self::sample_at)), which gives at most
/// `2 × 1 s / 5 ms = 400` samples for steps up to 1 s.
///
/// Storage: the samples are an owned `Vec`, not a fixed array: a motion is a few hundred
/// samples of ~50 numbers (≈ 160 kB), serde has no derive for arrays that long, and the motion
/// changes only at step starts (event-triggered producer), so a copy per change is
/// acceptable. The producing block reserves the capacity once and refills it in place;
/// consumers read it by reference.
///
/// Between grid points every position/velocity/acceleration triple is interpolated by the
/// quintic Hermite polynomial through both ends (C², exact for the quintic foot trajectories).
///
/// `clone_from` reuses the destination's sample storage and, when it has to grow, reserves
/// [`PlannedMotion::RESERVED_SAMPLES`] at once (the derived one would allocate a new `Vec`
/// at every copy): the real-time runner copies motions into preallocated ring frames and
/// mirrors with `clone_from`, and then allocates at most once per destination.
#[derive(Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PlannedMotion {
    /// Absolute time of `samples[0]`, s.
    pub t0_s: f64,
    /// Grid step, s.
    pub dt_s: f64,
    /// Index of the step that starts at `t0_s`.
    pub step_index: u64,
    /// Pose of the stance foot of that step (the origin of the thesis's planning frame `T`,
    /// section 3.2.3; here the sole centre instead of the toe), in the planning frame.
    pub origin: Pose2,
    pub samples: Vec<MotionSample>,
    /// Phase intervals covering the horizon, in time order.
    pub phase_count: u32,
    pub phases: [PhaseInterval; MAX_PHASES],
    /// The motion ends at rest (standing): holding the last sample after the end is exact.
    pub at_rest_after_end: bool,
    /// Smallest signed distance of the planned ZMP to the planned support polygon over the
    /// horizon, m (positive inside).
    pub min_zmp_margin_m: f64,
    /// Values of the ZMP modification parameters γ of eq. (2.13) `[x1, x2, y1, y2]`, m
    /// (zero for the preview-control generator).
    pub zmp_modification_m: [f64; 4],
    /// The generator could not plan as asked (invalid plan, numerical failure): the motion is
    /// the last good one or a safe fallback. See the generator's doc.
    pub fault: bool,
}

impl Clone for PlannedMotion {
    fn clone(&self) -> Self {
        let mut c = PlannedMotion::default();
        c.clone_from(self);
        c
    }
    fn clone_from(&mut self, o: &Self) {
        // Exhaustive, so that a new field is not forgotten here.
        let PlannedMotion {
            t0_s,
            dt_s,
            step_index,
            origin,
            samples,
            phase_count,
            phases,
            at_rest_after_end,
            min_zmp_margin_m,
            zmp_modification_m,
            fault,
        } = o;
        if self.samples.capacity() < samples.len() {
            self.samples.clear();
            self.samples.reserve(samples.len().max(Self::RESERVED_SAMPLES));
        }
        self.samples.clone_from(samples);
        self.t0_s = *t0_s;
        self.dt_s = *dt_s;
        self.step_index = *step_index;
        self.origin = *origin;
        self.phase_count = *phase_count;
        self.phases = *phases;
        self.at_rest_after_end = *at_rest_after_end;
        self.min_zmp_margin_m = *min_zmp_margin_m;
        self.zmp_modification_m = *zmp_modification_m;
        self.fault = *fault;
    }
}

impl Signal for PlannedMotion {
    fn type_name() -> Cow<'static, str> {
        Cow::Borrowed("gaitflow::PlannedMotion")
    }
    fn schema() -> serde_json::Value {
        // Infer from an example with one sample so the item schema is known; the length varies.
        let example = PlannedMotion { samples: vec![MotionSample::default()], ..Default::default() };
        let mut s = gaitflow_framework::signal::infer_schema(&serde_json::to_value(example).unwrap_or(serde_json::Value::Null));
        if let Some(samples) = s.get_mut("properties").and_then(|p| p.get_mut("samples")).and_then(|v| v.as_object_mut()) {
            samples.remove("minItems");
            samples.remove("maxItems");
        }
        s
    }
    fn preallocate(&mut self) {
        self.samples.reserve(Self::RESERVED_SAMPLES.saturating_sub(self.samples.len()));
    }
}

impl PlannedMotion {
    /// Samples reserved by [`Signal::preallocate`] and by a copy that has to grow: what the
    /// pattern generator's defaults can produce (`max_horizon_s` 4 s on the 5 ms grid, + 2;
    /// `PatternGenerator::max_samples`), ≈ 440 kB.
    pub const RESERVED_SAMPLES: usize = 802;

    /// The valid phase intervals.
    pub fn phases(&self) -> &[PhaseInterval] {
        &self.phases[..(self.phase_count as usize).min(MAX_PHASES)]
    }

    /// Absolute time of the last sample, s.
    pub fn end_s(&self) -> f64 {
        self.t0_s + self.dt_s * (self.samples.len().saturating_sub(1)) as f64
    }
}

/// Registers the signal types of this module (and the event cells carrying them).
pub fn register(r: &mut gaitflow_framework::Registry) {
    use gaitflow_framework::port::EventCell;
    r.add_signal::<WalkingCommand>()
        .add_signal::<StepPlan>()
        .add_signal::<WalkingPhase>()
        .add_signal::<WalkingState>()
        .add_signal::<StepEvent>()
        .add_signal::<TaskSpaceSample>()
        .add_signal::<ContactWrench>()
        .add_signal::<ForceDistribution>()
        .add_signal::<PlannedMotion>()
        .add_signal::<EventCell<StepEvent>>()
        .add_signal::<EventCell<WalkingPhase>>()
        .add_signal::<EventCell<WalkingCommand>>()
        .add_signal::<[f64; 2]>()
        .add_signal::<[bool; 2]>()
        // SimulatedRobot.contact_elements (crate::sim::robot::SOLE_ELEMENTS): replayable too.
        .add_signal::<[bool; 12]>()
        .add_signal::<nalgebra::Vector2<f64>>();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_lookup_by_absolute_index() {
        let mut p = StepPlan::default();
        p.clear(5);
        for _ in 0..4 {
            assert!(p.push(Step { kind: StepKind::Walk, ..Default::default() }));
        }
        assert_eq!(p.get(5).map(|s| s.index), Some(5));
        assert_eq!(p.get(8).map(|s| s.index), Some(8));
        assert!(p.get(4).is_none() && p.get(9).is_none());
        assert_eq!(p.from_index(7).len(), 2);
        assert!(p.from_index(2).is_empty());
    }

    #[test]
    fn task_space_vector_round_trip() {
        let mut w = SVector::<f64, 22>::zeros();
        for i in 0..22 {
            w[i] = i as f64;
        }
        assert_eq!(TaskSpace::from_vector(&w).to_vector(), w);
    }

    #[test]
    fn planned_motion_schema_describes_samples() {
        let s = PlannedMotion::schema();
        assert_eq!(s["properties"]["samples"]["type"], "array");
        assert_eq!(s["properties"]["samples"]["items"]["type"], "object");
        assert!(s["properties"]["samples"].get("maxItems").is_none());
        assert_eq!(StepPlan::schema()["properties"]["steps"]["maxItems"], MAX_PLAN_STEPS);
    }

    #[test]
    fn signals_serialise_without_nan() {
        // serde_json writes a NaN or infinite f64 as `null`: no default field may be one, and
        // a serialisation error fails here rather than passing as an empty string.
        let v = serde_json::to_value(WalkingState::default()).expect("WalkingState serialises");
        fn leaves(v: &serde_json::Value, path: &str, nulls: &mut Vec<String>, n: &mut usize) {
            match v {
                serde_json::Value::Null => nulls.push(path.to_string()),
                serde_json::Value::Array(a) => a.iter().enumerate().for_each(|(i, x)| leaves(x, &format!("{path}[{i}]"), nulls, n)),
                serde_json::Value::Object(o) => o.iter().for_each(|(k, x)| leaves(x, &format!("{path}.{k}"), nulls, n)),
                _ => *n += 1,
            }
        }
        let (mut nulls, mut n) = (Vec::new(), 0);
        leaves(&v, "", &mut nulls, &mut n);
        assert!(nulls.is_empty(), "null (NaN) fields {nulls:?} in {v}");
        assert!(v.get("phase").is_some() && v.get("touch_downs").is_some() && n > 10, "{v}");
    }
}
