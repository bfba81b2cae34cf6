//! IdealPatternGenerator: the ideal walking pattern — task-space trajectories `w_d(t)`,
//! ideal contact force/moment `λ_d` and force distribution ρ — planned at every step start over
//! a two-step horizon and published as a [`PlannedMotion`] sampled on a fixed grid (thesis
//! section 3.2.3, Figure 3.4 "ideal pattern generator"; sections 2.2.2, 4.3, 6.4.1).
//!
//! Ports: inputs `plan` (`gaitflow::StepPlan`, required), `state` (`gaitflow::WalkingState`,
//! required), event `step_start` (`gaitflow::StepEvent`; wire it from the state machine and
//! make it the block's `trigger`; should the wire be missing, a step the `state` reports as
//! starting in the current tick is planned as well); output `motion`
//! (`gaitflow::PlannedMotion`). The block plans only when a step starts (thesis 3.3.4: "The
//! ideal motion planning is called before a new step starts"), so its output — and its
//! recording — changes once per step; the `PatternSampler` evaluates the motion at the local
//! rate. A replan takes about 0.2 ms (5 ms grid, two-step horizon, release build).
//!
//! What is planned, from the state at the step start (positions, velocities and accelerations
//! of the previous motion at that instant, so every coordinate is C² across replans):
//!
//! - **Feet** (3.2.3, 6.4.4): fifth-order polynomials. The swing foot rises from lift-off to
//!   `swing_height_m` above the higher of lift-off and landing point at mid-swing (apex
//!   acceleration `−24·Δz/T_ss²`, that of the C² sextic bump) and lands with zero velocity and
//!   acceleration at the touch-down; its horizontal motion and heading end `swing_lead_s`
//!   earlier (6.4.4: the horizontal swing motion "ends at an earlier time t_lead,h"). A foot
//!   that is still moving at the step start (early contact) is brought to rest within
//!   `early_contact_stop_s` (6.4.4: "the motion of the current swing leg is stopped in a few
//!   timesteps"); walking continues from where it landed, and the ZMP stays on the old stance
//!   foot until the planned touch-down (the state machine lengthens that DS by as much), so
//!   the rest of the plan keeps its timing. Footholds follow the step parameters relative to
//!   the actual stance foot (`Step` doc). With a `known_terrain` each foothold lies on it: its
//!   height is the terrain's there (plus the step's `height_z_m`) and the foot lands turned to
//!   the surface (roll and pitch from the normal in the foot's heading, reached `swing_lead_s`
//!   before the touch-down like the heading); without one the ground is taken as flat at the
//!   stance foot's height and the feet stay level.
//! - **Vertical body motion**: a quintic to the step's CoG height during its DS.
//! - **Ideal ZMP** `p_id(t)`: at the stance-foot centre (plus `zmp_offset_x/y_m`) during SS,
//!   linear from foot to foot during DS, to the middle of the feet when stopping; it starts at
//!   the current ZMP so it is continuous across replans.
//! - **Horizontal CoG** (2.2.2): the body mass of the three-mass model (body + point-mass feet
//!   of `foot_mass_kg`, 3.2.3; `m_f = 0.05 m`, Figure 4.16) obeys `ẍ_b = ω²(x_b − p_b)` with
//!   `ω² = (g + z̈_b)/z_b` and the body ZMP `p_b = (M_z p − F_f)/(m_b (g + z̈_b))`, where
//!   `M_z = Σ m_j (g + z̈_j)` and `F_f = Σ_feet m_f (x_f (g + z̈_f) − z_f ẍ_f)` carry the foot
//!   inertia ((2.8)–(2.11) summed over the three masses). The boundary value problem over the
//!   two-step horizon `[t0, T]` fixes the initial position and velocity (current state) and the
//!   final ones, and is made solvable by the ZMP modification of eq. (2.13) /
//!   Figure 2.4, `p = p_id + Δp(γ, t)`, `Δp = γ1 b1(t) + γ2 b2(t)` per axis, with `b_j =
//!   sin²(π (t − t_a)/(t_b − t_a))` bumps over the first two DS intervals of the horizon
//!   (where the support polygon is widest; both vanish at `t0`, keeping the ZMP continuous).
//!   The final state is that of the bounded solution for the ideal ZMP of the whole plan:
//!   divergent component `ξ = x + ẋ/ω` by backward recursion over the rest of the plan
//!   (`tail_s`), convergent component `x − ẋ/ω` that of the unmodified solution; a horizon
//!   ending in standing ends at rest over the final ZMP. The dynamics are propagated exactly on
//!   the grid for a ZMP linear between grid points (exponential splines, Buschmann et al.
//!   2007), so the problem is a 2×2 linear system per axis (3.2.3: "transform the problem into
//!   a linear equation system").
//! - **λ_d, ρ** (3.2.3, (4.18)): `F_0 = Σ m_j (r̈_j + g)`; ρ from the position of the ideal ZMP
//!   on the segment between the foot centres in DS (1/0 in SS); `T_id = (p − Σρ_i r_fi) × F_0`.
//! - **Upper body** upright (desired inclination 0), heading the mean of the feet; toes and
//!   camera head at 0 (toe-off is not planned).
//!
//! The output samples cover `[t0, T]` at `grid_step_s` (5 ms: ≤ 400 samples for two steps of
//! ≤ 1 s) and list the DS/SS phases; `min_zmp_margin_m` is the smallest distance of the planned
//! (three-mass) ZMP to the planned support polygon (soles `sole_length_m × sole_width_m`).
//!
//! Faults: a step start the plan does not describe plans a stop in place; a numerically
//! failed plan keeps the previous motion. Both set `motion.fault`; no NaN is ever published.
//!
//! Params (shared with `PreviewPatternGenerator`, so `--set blocks.NAME.kind=...` swaps them):
//! `total_mass_kg` (60 kg, thesis 3.2.1), `foot_mass_kg` (3 kg = 0.05·m, Figure 4.16),
//! `gravity_m_per_s2` (9.81), `grid_step_s` (0.005 s), `max_horizon_s` (4 s), `tail_s` (2 s: the
//! ideal ZMP's influence on the divergent component decays as `e^{−ω t}`, `e^{−3.1·2} ≈ 0.2 %`),
//! `step_width_m` (0.2 m) and `cog_height_m` (0.9 m) of the initial standing pose (estimates),
//! `sole_length_m`/`sole_width_m` (0.24 m × 0.11 m, estimate), `zmp_offset_x_m` (forward) and
//! `zmp_offset_y_m` (inward) ZMP offsets in SS (0, 0), `swing_lead_s` (0.04 s, estimate),
//! `early_contact_stop_s` (0.005 s = five 1 kHz ticks, "a few timesteps" of 6.4.4; 0.03 s let the foot press 6–9 mm into an unexpected 0.04 m board, which tipped the robot back — `graphs/board.ron`), `settle_s` (0.6 s: standing interval after a stop,
//! estimate), `fallback_stop_ds_s` (0.8 s, as the state machine), `zmp_modification` (true; false
//! drops (2.13) and the end conditions — an ablation whose CoG diverges), and for the preview
//! generator `preview_time_s` (1.6 s, Kajita et al. 2003), `preview_weight_zmp` (Q_e = 1.0, as
//! Kajita), `preview_weight_jerk` (R = 1e-4: Kajita's 1e-6 makes the start out of standing
//! infeasible with this planner's 0.8 s start DS — the ZMP leaves the feet by 0.27 m — while
//! 1e-4 keeps it 1.4 cm inside and tracks better in steady walking; estimate) and
//! `preview_start_hold_s` (0.6 s: the ideal ZMP waits this long in the start DS so the preview
//! sees the change coming; estimate).

use super::motion::{Lookup, three_mass_zmp_on};
use super::preview::PreviewController;
use super::quintic::Track;
use super::step_planner::foothold;
use super::support::{Sole, zmp_margin};
use crate::adaptation::FootholdOffset;
use crate::signals::{
    Foot, Kin1, Kin3, MAX_PHASES, MotionSample, PhaseInterval, PlannedMotion, Pose2, Step, StepEvent, StepKind, StepPlan, WalkingPhase,
    WalkingState,
};
use crate::sim::terrain::{Terrain, TerrainFeature};
use gaitflow_framework::prelude::*;
use nalgebra::{Vector2, Vector3};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PatternParams {
    /// Total robot mass `m`, kg (thesis 3.2.1: approximately 60 kg).
    pub total_mass_kg: f64,
    /// Point mass of each foot `m_f`, kg (thesis Figure 4.16: `m_f = 0.05 m`).
    pub foot_mass_kg: f64,
    pub gravity_m_per_s2: f64,
    /// Sampling grid of the planned motion, s.
    pub grid_step_s: f64,
    /// Longest two-step horizon accepted, s (sizes the buffers).
    pub max_horizon_s: f64,
    /// How far past the horizon the ideal ZMP is used for the final divergent component, s.
    pub tail_s: f64,
    /// Foot distance of the initial standing pose, m (estimate).
    pub step_width_m: f64,
    /// CoG height of the initial standing pose, m (estimate).
    pub cog_height_m: f64,
    /// Sole length, m (estimate until the robot model provides it).
    pub sole_length_m: f64,
    /// Sole width, m (estimate until the robot model provides it).
    pub sole_width_m: f64,
    /// Forward offset of the SS ZMP from the foot centre, m.
    pub zmp_offset_x_m: f64,
    /// Inward (towards the other foot) offset of the SS ZMP from the foot centre, m.
    pub zmp_offset_y_m: f64,
    /// The horizontal swing motion ends this long before touch-down, s (estimate).
    pub swing_lead_s: f64,
    /// A foot still moving at the step start (early contact) stops within this time, s.
    pub early_contact_stop_s: f64,
    /// Standing interval planned after a stop DS, s (estimate).
    pub settle_s: f64,
    /// DS of a stop the plan did not contain (the state machine's fallback), s.
    pub fallback_stop_ds_s: f64,
    /// Use the ZMP modification (2.13) with the final-state conditions (false: ablation).
    pub zmp_modification: bool,
    /// Preview horizon of the preview-control generator, s (Kajita et al. 2003: 1.6 s).
    pub preview_time_s: f64,
    /// Weight of the ZMP error in the preview cost.
    pub preview_weight_zmp: f64,
    /// Weight of the jerk in the preview cost.
    pub preview_weight_jerk: f64,
    /// Preview generator only: the ideal ZMP stays put for this long at the start of the start
    /// DS (at most 3/4 of it) before it moves to the first stance foot, s.
    pub preview_start_hold_s: f64,
    /// Terrain known to the planner, in the planning frame (the features of the simulated
    /// robot's `terrain`: `Board`, `Incline`, `HeightField`; empty, the default = unknown flat
    /// ground). Each foothold is then placed on its surface: height from the terrain (plus the
    /// step's `height_z_m`), foot roll and pitch from the surface normal in the foot's heading.
    pub known_terrain: Vec<TerrainFeature>,
}

impl Default for PatternParams {
    fn default() -> Self {
        PatternParams {
            total_mass_kg: 60.0,
            foot_mass_kg: 3.0,
            gravity_m_per_s2: 9.81,
            grid_step_s: 0.005,
            max_horizon_s: 4.0,
            tail_s: 2.0,
            step_width_m: 0.2,
            cog_height_m: 0.9,
            sole_length_m: 0.24,
            sole_width_m: 0.11,
            zmp_offset_x_m: 0.0,
            zmp_offset_y_m: 0.0,
            swing_lead_s: 0.04,
            early_contact_stop_s: 0.005,
            settle_s: 0.6,
            fallback_stop_ds_s: 0.8,
            zmp_modification: true,
            preview_time_s: 1.6,
            preview_weight_zmp: 1.0,
            preview_weight_jerk: 1e-4,
            preview_start_hold_s: 0.6,
            known_terrain: Vec::new(),
        }
    }
}

impl PatternParams {
    pub fn validate(&self) -> Result<(), String> {
        let pos = [
            ("total_mass_kg", self.total_mass_kg),
            ("gravity_m_per_s2", self.gravity_m_per_s2),
            ("grid_step_s", self.grid_step_s),
            ("max_horizon_s", self.max_horizon_s),
            ("step_width_m", self.step_width_m),
            ("cog_height_m", self.cog_height_m),
            ("sole_length_m", self.sole_length_m),
            ("sole_width_m", self.sole_width_m),
            ("early_contact_stop_s", self.early_contact_stop_s),
            ("settle_s", self.settle_s),
            ("fallback_stop_ds_s", self.fallback_stop_ds_s),
            ("preview_time_s", self.preview_time_s),
            ("preview_weight_zmp", self.preview_weight_zmp),
            ("preview_weight_jerk", self.preview_weight_jerk),
        ];
        for (n, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{n} must be finite and > 0, found {v}"));
            }
        }
        for (n, v) in [
            ("foot_mass_kg", self.foot_mass_kg),
            ("tail_s", self.tail_s),
            ("swing_lead_s", self.swing_lead_s),
            ("preview_start_hold_s", self.preview_start_hold_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{n} must be finite and >= 0, found {v}"));
            }
        }
        for (n, v) in [("zmp_offset_x_m", self.zmp_offset_x_m), ("zmp_offset_y_m", self.zmp_offset_y_m)] {
            if !v.is_finite() {
                return Err(format!("{n} must be finite, found {v}"));
            }
        }
        if 2.0 * self.foot_mass_kg >= 0.5 * self.total_mass_kg {
            return Err(format!("foot_mass_kg ({}) must be well below half the total mass ({})", self.foot_mass_kg, self.total_mass_kg));
        }
        Terrain { features: self.known_terrain.clone(), yaw_rad: 0.0 }.check().map_err(|e| format!("known_terrain: {e}"))?;
        if !(1e-4..=0.05).contains(&self.grid_step_s) {
            return Err(format!("grid_step_s must be in [0.0001, 0.05] s, found {}", self.grid_step_s));
        }
        let nodes = (self.max_horizon_s + self.tail_s) / self.grid_step_s;
        if nodes > 200_000.0 {
            return Err(format!(
                "max_horizon_s + tail_s ({} s) at grid_step_s {} s needs {nodes:.0} grid points; at most 200000",
                self.max_horizon_s + self.tail_s,
                self.grid_step_s
            ));
        }
        Ok(())
    }

    /// Mass of the body (robot without the feet), kg.
    pub fn body_mass_kg(&self) -> f64 {
        self.total_mass_kg - 2.0 * self.foot_mass_kg
    }

    /// Height of the body mass above the ground for a CoG height `h` with both feet down.
    pub fn body_height_m(&self, cog_height_m: f64) -> f64 {
        self.total_mass_kg * cog_height_m / self.body_mass_kg()
    }

    pub fn sole(&self) -> Sole {
        Sole { length_m: self.sole_length_m, width_m: self.sole_width_m }
    }
}

/// How the horizontal body trajectory is found.
#[derive(Clone, Debug)]
pub enum CogMethod {
    /// Boundary value problem with the ZMP modification (2.13).
    Bvp,
    /// Kajita's preview control of the cart-table model (2.14).
    Preview(Box<PreviewController>),
}

/// Result of one planning call.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlanReport {
    pub fault: bool,
    pub samples: usize,
    pub min_zmp_margin_m: f64,
    pub gamma_m: [f64; 4],
}

/// One point of the planning grid (horizon and tail).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Node {
    feet: [Kin3; 2],
    feet_yaw: [Kin1; 2],
    feet_roll: [Kin1; 2],
    feet_pitch: [Kin1; 2],
    body_z: Kin1,
    body_yaw: Kin1,
    /// Height of the plane the ZMP is planned on (ρ-weighted foot height; 0 on flat ground).
    z_support: f64,
    contact: [bool; 2],
    p_id: Vector2<f64>,
    b: [f64; 2],
    /// Body ZMP `p_b = α p + β` (see the module doc).
    alpha: f64,
    beta: Vector2<f64>,
    omega2: f64,
    rho: [f64; 2],
    // Solution (horizon only): body position, velocity, acceleration; preview integrator.
    pub(super) x: Vector2<f64>,
    pub(super) v: Vector2<f64>,
    pub(super) a: Vector2<f64>,
    pub(super) esum: Vector2<f64>,
}

impl Node {
    /// The body ZMP of the ideal (unmodified) ZMP.
    pub(super) fn pb_id(&self) -> Vector2<f64> {
        self.p_id * self.alpha + self.beta
    }
}

const MAX_KNOTS: usize = 64;
const MAX_TIMELINE_PHASES: usize = 32;

/// Everything built from the step sequence before gridding.
struct Timeline {
    feet: [[Track; 6]; 2], // per foot: x, y, z, yaw, roll, pitch
    body_z: Track,
    body_yaw: Track,
    knots: [(f64, Vector2<f64>); MAX_KNOTS],
    nk: usize,
    phases: [PhaseInterval; MAX_TIMELINE_PHASES],
    np: usize,
    bumps: [(f64, f64); 2],
    nb: usize,
    horizon_end: f64,
    seq_end: f64,
    at_rest: bool,
    origin: Pose2,
    fault: bool,
}

impl Timeline {
    fn knot(&mut self, t: f64, p: Vector2<f64>) {
        if self.nk < MAX_KNOTS {
            self.knots[self.nk] = (t, p);
            self.nk += 1;
        } else {
            self.fault = true;
        }
    }

    fn phase(&mut self, phase: WalkingPhase, step: &Step, start: f64, end: f64, contact: [bool; 2]) {
        if self.np < MAX_TIMELINE_PHASES {
            self.phases[self.np] =
                PhaseInterval { phase, step_index: step.index, start_s: start, end_s: end, swing_foot: step.swing_foot, contact };
            self.np += 1;
        }
    }

    fn bump(&mut self, a: f64, b: f64) {
        if self.nb < 2 && b > a + 1e-6 {
            self.bumps[self.nb] = (a, b);
            self.nb += 1;
        }
    }

    fn zmp_id(&self, t: f64) -> Vector2<f64> {
        let k = &self.knots[..self.nk];
        match k.iter().position(|(tk, _)| *tk > t) {
            None => k.last().map(|x| x.1).unwrap_or_default(),
            Some(0) => k[0].1,
            Some(i) => {
                let (t0, p0) = k[i - 1];
                let (t1, p1) = k[i];
                let s = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
                p0 + (p1 - p0) * s
            }
        }
    }

    fn contact(&self, t: f64) -> [bool; 2] {
        let ph = &self.phases[..self.np];
        ph.iter().find(|p| p.start_s <= t && t < p.end_s).or(ph.last()).map(|p| p.contact).unwrap_or([true, true])
    }

    fn pose(&self, foot: usize) -> (Pose2, f64) {
        let f = &self.feet[foot];
        (Pose2 { x_m: f[0].end_state().0, y_m: f[1].end_state().0, yaw_rad: f[3].end_state().0 }, f[2].end_state().0)
    }
}

/// Where a sole (`sole`, centred on the foothold `at`, turned to its heading) rests on the
/// terrain: the plane fitted to the terrain's height under its four corners (least squares:
/// slopes `s_x`, `s_y` along the foot's axes), raised until no corner is below the terrain —
/// so on a kink (a slope meeting the flat) the sole bridges it instead of sinking a corner into
/// the ground. Returns the height of the sole centre and the foot's `(roll, pitch)` for the
/// plane's normal `n ∝ (−s_x, −s_y, 1)` (`roll = −asin n_y`, `pitch = atan2(n_x, n_z)`: a
/// slope rising along the heading gives `pitch = −α`, toes up; exactly `(0, 0)` on level
/// ground, where the foot lands level again after a slope).
fn sole_on_terrain(terrain: &Terrain, at: &Pose2, sole: &Sole) -> (f64, (f64, f64)) {
    let (a, b) = (0.5 * sole.length_m, 0.5 * sole.width_m);
    let (s, c) = at.yaw_rad.sin_cos();
    let corners = [(a, b), (a, -b), (-a, b), (-a, -b)];
    let z = corners.map(|(x, y)| terrain.surface(at.x_m + c * x - s * y, at.y_m + s * x + c * y).0);
    let sx = ((z[0] + z[1]) - (z[2] + z[3])) / (4.0 * a);
    let sy = ((z[0] + z[2]) - (z[1] + z[3])) / (4.0 * b);
    let h = corners.iter().zip(&z).map(|((x, y), zk)| zk - sx * x - sy * y).fold(f64::NEG_INFINITY, f64::max);
    if sx == 0.0 && sy == 0.0 {
        return (h, (0.0, 0.0));
    }
    let n = Vector3::new(-sx, -sy, 1.0).normalize();
    (h, (-n.y.clamp(-1.0, 1.0).asin(), n.x.atan2(n.z)))
}

fn sin2_bump(t: f64, (a, b): (f64, f64)) -> f64 {
    if t <= a || t >= b {
        0.0
    } else {
        let s = (std::f64::consts::PI * (t - a) / (b - a)).sin();
        s * s
    }
}

/// The ideal pattern generator (algorithm, no framework types).
#[derive(Clone, Debug)]
pub struct PatternGenerator {
    p: PatternParams,
    /// `p.known_terrain` as a terrain (None when it is empty).
    known: Option<Terrain>,
    method: CogMethod,
    nodes: Vec<Node>,
    max_nodes: usize,
    max_samples: usize,
}

impl PatternGenerator {
    /// A generator with the BVP (2.13) CoG planner.
    pub fn bvp(p: PatternParams) -> Result<Self, String> {
        Self::new(p, false)
    }

    /// A generator with Kajita's preview control (2.14).
    pub fn preview(p: PatternParams) -> Result<Self, String> {
        Self::new(p, true)
    }

    fn new(p: PatternParams, preview: bool) -> Result<Self, String> {
        p.validate()?;
        let method = if preview {
            let omega2 = p.gravity_m_per_s2 / p.body_height_m(p.cog_height_m);
            CogMethod::Preview(Box::new(PreviewController::new(
                p.grid_step_s,
                omega2,
                p.preview_time_s,
                p.preview_weight_zmp,
                p.preview_weight_jerk,
            )?))
        } else {
            CogMethod::Bvp
        };
        let max_samples = (p.max_horizon_s / p.grid_step_s).ceil() as usize + 2;
        let tail = match &method {
            CogMethod::Preview(pc) => p.tail_s.max(pc.preview_steps() as f64 * p.grid_step_s),
            CogMethod::Bvp => p.tail_s,
        };
        let max_nodes = ((p.max_horizon_s + tail) / p.grid_step_s).ceil() as usize + 4;
        // Touch the whole buffer once so the first plans do not page-fault in the control loop.
        let mut nodes = vec![Node::default(); max_nodes];
        nodes.clear();
        let known = (!p.known_terrain.is_empty()).then(|| Terrain { features: p.known_terrain.clone(), yaw_rad: 0.0 });
        Ok(PatternGenerator { p, known, method, nodes, max_nodes, max_samples })
    }

    pub fn params(&self) -> &PatternParams {
        &self.p
    }

    /// Capacity the output motion needs (reserve it once so planning never allocates).
    pub fn max_samples(&self) -> usize {
        self.max_samples
    }

    /// The standing pose the generator starts from.
    pub fn standing_sample(&self) -> MotionSample {
        let w = 0.5 * self.p.step_width_m;
        let mut s = MotionSample::default();
        s.feet[0].p = Vector3::new(0.0, -w, 0.0);
        s.feet[1].p = Vector3::new(0.0, w, 0.0);
        s.body.p = Vector3::new(0.0, 0.0, self.p.body_height_m(self.p.cog_height_m));
        s.cog.p = Vector3::new(0.0, 0.0, self.p.cog_height_m);
        s.rho = [0.5, 0.5];
        s.contact = [true, true];
        s.force_n = Vector3::new(0.0, 0.0, self.p.total_mass_kg * self.p.gravity_m_per_s2);
        s
    }

    fn zmp_target(&self, pose: &Pose2, foot: Foot) -> Vector2<f64> {
        let (s, c) = pose.yaw_rad.sin_cos();
        let (dx, dy) = (self.p.zmp_offset_x_m, -foot.side() * self.p.zmp_offset_y_m);
        Vector2::new(pose.x_m + c * dx - s * dy, pose.y_m + s * dx + c * dy)
    }

    /// Builds tracks, ZMP knots and phases for the step sequence starting at `t0`.
    fn timeline(&self, t0: f64, s0: &MotionSample, p_now: Vector2<f64>, early_hold: f64, first: Option<Step>, future: &[Step]) -> Timeline {
        let mut tl = Timeline {
            feet: [[Track::default(); 6]; 2],
            body_z: Track::start(t0, s0.body.p[2], s0.body.v[2], s0.body.a[2]),
            body_yaw: Track::start(t0, s0.body_yaw.p, s0.body_yaw.v, s0.body_yaw.a),
            knots: [(0.0, Vector2::zeros()); MAX_KNOTS],
            nk: 0,
            phases: [PhaseInterval::default(); MAX_TIMELINE_PHASES],
            np: 0,
            bumps: [(0.0, 0.0); 2],
            nb: 0,
            horizon_end: t0,
            seq_end: t0,
            at_rest: false,
            origin: Pose2::default(),
            fault: false,
        };
        // Feet: continue from the current state; a moving foot comes to rest quickly.
        let t_stop = t0 + self.p.early_contact_stop_s;
        for i in 0..2 {
            let f = &s0.feet[i];
            let y = &s0.feet_yaw[i];
            tl.feet[i] = [
                Track::start(t0, f.p[0], f.v[0], f.a[0]),
                Track::start(t0, f.p[1], f.v[1], f.a[1]),
                Track::start(t0, f.p[2], f.v[2], f.a[2]),
                Track::start(t0, y.p, y.v, y.a),
                Track::start(t0, s0.feet_roll[i].p, s0.feet_roll[i].v, s0.feet_roll[i].a),
                Track::start(t0, s0.feet_pitch[i].p, s0.feet_pitch[i].v, s0.feet_pitch[i].a),
            ];
            let tilting = [&s0.feet_roll[i], &s0.feet_pitch[i]].iter().any(|k| k.v.abs() > 1e-9 || k.a.abs() > 1e-9);
            let moving = f.v.norm() > 1e-9 || f.a.norm() > 1e-9 || y.v.abs() > 1e-9 || y.a.abs() > 1e-9 || tilting;
            if moving {
                for tr in tl.feet[i].iter_mut() {
                    tr.hold_until(t_stop);
                }
            }
        }
        tl.knot(t0, p_now);
        let g_h = |p: &PatternParams, ground: f64, h: f64| ground + p.body_height_m(h);
        let mut t = t0;
        let mut units = 0;
        let max_t = t0 + self.p.max_horizon_s + self.p.tail_s;
        let steps = first.iter().chain(future.iter());
        let mut terminal = false;
        let mut last_step = first.unwrap_or_default();
        for step in steps {
            last_step = *step;
            if t > max_t {
                break;
            }
            match step.kind {
                StepKind::Start | StepKind::Walk => {
                    let st = step.stance_foot();
                    let sw = step.swing_foot;
                    let (st_pose, st_z) = tl.pose(st.index());
                    if units == 0 {
                        tl.origin = st_pose;
                    }
                    let target = foothold(st_pose, step);
                    let (z_target, tilt) = match &self.known {
                        Some(terrain) => {
                            let (h, tilt) = sole_on_terrain(terrain, &target, &self.p.sole());
                            (h + step.height_z_m, Some(tilt))
                        }
                        None => (st_z + step.height_z_m, None),
                    };
                    let t_lift = t + step.ds_duration_s;
                    let t_td = t_lift + step.ss_duration_s;
                    let ds_phase = if step.kind == StepKind::Start { WalkingPhase::StartWalking } else { WalkingPhase::DoubleSupport };
                    tl.phase(ds_phase, step, t, t_lift, [true, true]);
                    let mut c = [true, true];
                    c[sw.index()] = false;
                    tl.phase(WalkingPhase::SingleSupport, step, t_lift, t_td, c);
                    if units < 2 {
                        tl.bump(t, t_lift);
                    }
                    if units == 0 && early_hold > 0.0 {
                        // After an early contact the ZMP stays on the old stance foot until the
                        // planned touch-down, then moves as planned (the state machine's DS is
                        // longer by the same time).
                        tl.knot(t + early_hold.min(step.ds_duration_s), p_now);
                    }
                    if step.kind == StepKind::Start && matches!(self.method, CogMethod::Preview(_)) {
                        // Preview control needs the reference change ahead of time: hold the
                        // ZMP where it is for part of the start DS (preview generator only).
                        let hold = self.p.preview_start_hold_s.min(0.75 * step.ds_duration_s);
                        let p_hold = tl.zmp_id(t);
                        tl.knot(t + hold, p_hold);
                    }
                    let zmp = self.zmp_target(&st_pose, st);
                    tl.knot(t_lift, zmp);
                    tl.knot(t_td, zmp);
                    // Body height over the DS, heading over the step.
                    tl.body_z.hold_until(t);
                    tl.body_z.rest_at(t_lift.max(tl.body_z.end_time() + 1e-6), g_h(&self.p, 0.5 * (st_z + z_target), step.cog_height_m));
                    tl.body_yaw.rest_at(t_td, 0.5 * (st_pose.yaw_rad + target.yaw_rad));
                    // Feet: both rest during DS; the swing foot moves in SS.
                    for tr in tl.feet.iter_mut().flatten() {
                        tr.hold_until(t_lift);
                    }
                    let ss = step.ss_duration_s;
                    let lead = self.p.swing_lead_s.min(0.25 * ss);
                    let f = &mut tl.feet[sw.index()];
                    let z0 = f[2].end_state().0;
                    let apex = z0.max(z_target) + step.swing_height_m.max(0.0);
                    let rise = (apex - z0).min(apex - z_target).max(0.0);
                    let t_mid = t_lift + 0.5 * ss;
                    f[0].rest_at(t_td - lead, target.x_m);
                    f[1].rest_at(t_td - lead, target.y_m);
                    f[3].rest_at(t_td - lead, target.yaw_rad);
                    if let Some((roll, pitch)) = tilt {
                        f[4].rest_at(t_td - lead, roll);
                        f[5].rest_at(t_td - lead, pitch);
                    }
                    f[2].move_to(t_mid, apex, 0.0, -24.0 * rise / (ss * ss));
                    f[2].rest_at(t_td, z_target);
                    for tr in tl.feet.iter_mut().flatten() {
                        tr.hold_until(t_td);
                    }
                    t = t_td;
                    units += 1;
                    if units == 2 {
                        tl.horizon_end = t;
                    }
                }
                StepKind::Stop | StepKind::Stand => {
                    let ds = if step.kind == StepKind::Stand { 0.0 } else { step.ds_duration_s };
                    self.stop(&mut tl, step, t, ds, &mut units);
                    t = tl.seq_end;
                    terminal = true;
                    break;
                }
            }
        }
        if !terminal {
            // The plan ran out: the state machine will stop (its fallback); plan that stop.
            let stop = Step {
                index: last_step.index + 1,
                kind: StepKind::Stop,
                ss_duration_s: 0.0,
                ds_duration_s: self.p.fallback_stop_ds_s,
                ..last_step
            };
            self.stop(&mut tl, &stop, t, stop.ds_duration_s, &mut units);
        }
        if units < 2 || tl.horizon_end <= t0 {
            tl.horizon_end = tl.seq_end;
            tl.at_rest = true;
        }
        if tl.horizon_end - t0 > self.p.max_horizon_s + 1e-9 {
            tl.horizon_end = t0 + self.p.max_horizon_s;
            tl.at_rest = false;
            tl.fault = true;
        }
        for tr in tl.feet.iter_mut().flatten() {
            tr.hold_until(tl.seq_end);
            tl.fault |= tr.overflowed();
        }
        tl.fault |= tl.body_z.overflowed() || tl.body_yaw.overflowed();
        tl
    }

    /// A stop (ZMP to the middle of the feet over `ds`) followed by `settle_s` of standing.
    fn stop(&self, tl: &mut Timeline, step: &Step, t: f64, ds: f64, units: &mut usize) {
        let (r, zr) = tl.pose(0);
        let (l, zl) = tl.pose(1);
        let mid = Vector2::new(0.5 * (r.x_m + l.x_m), 0.5 * (r.y_m + l.y_m));
        if *units == 0 {
            tl.origin = Pose2 { x_m: mid[0], y_m: mid[1], yaw_rad: 0.5 * (r.yaw_rad + l.yaw_rad) };
        }
        let t_ds = t + ds;
        let t_end = t_ds + self.p.settle_s;
        if ds > 0.0 {
            tl.phase(
                if step.kind == StepKind::Stand { WalkingPhase::Standing } else { WalkingPhase::StopWalking },
                step,
                t,
                t_ds,
                [true, true],
            );
            tl.knot(t_ds, mid);
        }
        tl.phase(WalkingPhase::Standing, step, t_ds, t_end, [true, true]);
        tl.knot(t_end, mid);
        // The final, open-ended standing interval.
        tl.phase(WalkingPhase::Standing, step, t_end, t_end, [true, true]);
        if *units < 2 {
            if ds > 0.0 {
                tl.bump(t, t_ds);
                tl.bump(t_ds, t_end);
            } else {
                // Standing still (or stopping in place after a fault): two bumps over the
                // standing interval, so the end conditions (at rest) can be met exactly.
                let mid_t = 0.5 * (t_ds + t_end);
                tl.bump(t_ds, mid_t);
                tl.bump(mid_t, t_end);
            }
        }
        let t_h = t_ds.max(tl.body_z.end_time() + 1e-6);
        tl.body_z.rest_at(t_h, 0.5 * (zr + zl) + self.p.body_height_m(step.cog_height_m));
        tl.body_yaw.rest_at(t_end.max(tl.body_yaw.end_time() + 1e-6), 0.5 * (r.yaw_rad + l.yaw_rad));
        *units += 1;
        if *units <= 2 {
            tl.horizon_end = t_end;
            tl.at_rest = true;
        }
        tl.seq_end = t_end;
    }

    /// Plans the motion for the step that starts at `t0` (event `ev`), writing it to `out`,
    /// which holds the previous motion on entry (its state at `t0` is the initial state).
    /// On a numerical failure `out` keeps the previous motion with `fault` set.
    pub fn plan(&mut self, t0: f64, ev: &StepEvent, state: &WalkingState, plan: &StepPlan, out: &mut PlannedMotion) -> PlanReport {
        self.plan_from(t0, ev, state, plan, &[Vector3::zeros(); 2], out)
    }

    /// [`plan`](Self::plan) with the feet of the initial state moved by `foot_offset_m`
    /// (planning frame): the footholds a trajectory adaptation modified (thesis 6.4, see
    /// `adaptation`), so the new step starts — and its footholds follow — from where the feet
    /// actually are. A zero offset plans exactly as `plan`.
    pub fn plan_from(
        &mut self,
        t0: f64,
        ev: &StepEvent,
        state: &WalkingState,
        plan: &StepPlan,
        foot_offset_m: &[Vector3<f64>; 2],
        out: &mut PlannedMotion,
    ) -> PlanReport {
        let p = self.p.clone();
        let (m, mf, g) = (p.total_mass_kg, p.foot_mass_kg, p.gravity_m_per_s2);
        let mb = p.body_mass_kg();
        let h = p.grid_step_s;

        // ---- current state -------------------------------------------------------------
        let (s0, lookup) = out.sample_at(t0);
        let mut s0 = if lookup == Lookup::Empty { self.standing_sample() } else { s0 };
        for (f, d) in s0.feet.iter_mut().zip(foot_offset_m) {
            if *d != Vector3::zeros() && d.iter().all(|v| v.is_finite()) {
                f.p += d;
            }
        }
        let p_now = three_mass_zmp_on(&s0.body, &s0.feet, mb, mf, g, support_height(&s0.rho, &s0.feet)).unwrap_or(s0.zmp_m);
        let esum0 = if out.samples.is_empty() || out.dt_s <= 0.0 {
            Vector2::zeros()
        } else {
            let j = ((t0 - out.t0_s) / out.dt_s).round().max(0.0) as usize;
            self.nodes.get(j.min(self.nodes.len().saturating_sub(1))).map(|n| n.esum).unwrap_or_default()
        };

        // ---- steps ---------------------------------------------------------------------
        let mut fault = false;
        let first = match ev.kind {
            StepKind::Stand => None,
            _ if state.step.index == ev.index && state.step.is_valid() => Some(state.step),
            _ => match plan.get(ev.index) {
                Some(s) if s.is_valid() => Some(*s),
                _ => {
                    fault = true;
                    None
                }
            },
        };
        let future: &[Step] = match first {
            Some(f) if matches!(f.kind, StepKind::Start | StepKind::Walk) => plan.from_index(f.index + 1),
            _ => &[],
        };
        let stand = Step { index: ev.index, kind: StepKind::Stand, cog_height_m: p.cog_height_m, ..Default::default() };
        let first = first.or(Some(stand));
        // Future steps must be valid; stop at the first invalid one.
        let n_valid = future.iter().position(|s| !s.is_valid()).unwrap_or(future.len());
        let early_hold = if ev.early_contact && state.step.index == ev.index { state.early_by_s.max(0.0) } else { 0.0 };
        let tl = self.timeline(t0, &s0, p_now, early_hold, first, &future[..n_valid]);
        fault |= tl.fault;

        // ---- grid ----------------------------------------------------------------------
        let n_h = (((tl.horizon_end - t0) / h) - 1e-9).ceil().max(1.0) as usize;
        let tail_end = match &self.method {
            CogMethod::Preview(pc) => tl.horizon_end + p.tail_s.max(pc.preview_steps() as f64 * h),
            CogMethod::Bvp => tl.seq_end.min(tl.horizon_end + p.tail_s),
        };
        let n_ext = ((((tail_end - t0) / h) - 1e-9).ceil().max(0.0) as usize).max(n_h).min(self.max_nodes - 1);
        let n_h = n_h.min(n_ext).min(self.max_samples - 1);
        self.nodes.clear();
        for i in 0..=n_ext {
            let t = t0 + i as f64 * h;
            let mut nd = Node::default();
            for (f, tr) in tl.feet.iter().enumerate() {
                let (x, y, z, yaw) = (tr[0].eval(t), tr[1].eval(t), tr[2].eval(t), tr[3].eval(t));
                nd.feet[f] = Kin3 { p: Vector3::new(x.0, y.0, z.0), v: Vector3::new(x.1, y.1, z.1), a: Vector3::new(x.2, y.2, z.2) };
                nd.feet_yaw[f] = Kin1 { p: yaw.0, v: yaw.1, a: yaw.2 };
                let (r, q) = (tr[4].eval(t), tr[5].eval(t));
                nd.feet_roll[f] = Kin1 { p: r.0, v: r.1, a: r.2 };
                nd.feet_pitch[f] = Kin1 { p: q.0, v: q.1, a: q.2 };
            }
            let (bz, bzv, bza) = tl.body_z.eval(t);
            nd.body_z = Kin1 { p: bz, v: bzv, a: bza };
            let (by, byv, bya) = tl.body_yaw.eval(t);
            nd.body_yaw = Kin1 { p: by, v: byv, a: bya };
            nd.contact = tl.contact(t);
            nd.p_id = tl.zmp_id(t);
            for j in 0..tl.nb {
                nd.b[j] = sin2_bump(t, tl.bumps[j]);
            }
            let gzb = g + bza;
            // The ZMP is planned on the plane of the support (the ρ-weighted foot height of the
            // ideal ZMP): on flat ground z = 0, on known raised or sloped ground the heights
            // above it enter the three-mass dynamics.
            nd.z_support = support_height(&rho_of(&nd.p_id, &nd.feet, nd.contact), &nd.feet);
            let bz = bz - nd.z_support;
            if !(bz > 0.05 && gzb > 0.1) {
                fault = true;
            }
            let gzb = gzb.max(0.1);
            let mut mz = mb * gzb;
            let mut ff = Vector2::zeros();
            for k in &nd.feet {
                let gzf = g + k.a[2];
                mz += mf * gzf;
                ff[0] += mf * (k.p[0] * gzf - (k.p[2] - nd.z_support) * k.a[0]);
                ff[1] += mf * (k.p[1] * gzf - (k.p[2] - nd.z_support) * k.a[1]);
            }
            nd.alpha = mz / (mb * gzb);
            nd.beta = -ff / (mb * gzb);
            nd.omega2 = gzb / bz.max(0.05);
            nd.rho = rho_of(&nd.p_id, &nd.feet, nd.contact);
            self.nodes.push(nd);
        }

        // ---- horizontal body trajectory ------------------------------------------------
        let x0 = Vector2::new(s0.body.p[0], s0.body.p[1]);
        let v0 = Vector2::new(s0.body.v[0], s0.body.v[1]);
        let a0 = Vector2::new(s0.body.a[0], s0.body.a[1]);
        let mut gamma = [0.0; 4];
        match &self.method {
            CogMethod::Bvp => {
                gamma = solve_bvp(&mut self.nodes, n_h, h, x0, v0, tl.nb, tl.at_rest, p.zmp_modification);
            }
            CogMethod::Preview(pc) => {
                pc.run(&mut self.nodes, n_h, x0, v0, a0, esum0);
            }
        }

        // ---- samples -------------------------------------------------------------------
        let sole = p.sole();
        let mut min_margin = f64::INFINITY;
        let mut ok = true;
        // Validate before touching `out` (hold the last good motion on failure).
        for nd in &self.nodes[..=n_h] {
            ok &= nd.x.iter().chain(nd.v.iter()).chain(nd.a.iter()).all(|v| v.is_finite());
        }
        ok &= gamma.iter().all(|v| v.is_finite());
        if !ok {
            out.fault = true;
            return PlanReport {
                fault: true,
                samples: out.samples.len(),
                min_zmp_margin_m: out.min_zmp_margin_m,
                gamma_m: out.zmp_modification_m,
            };
        }
        out.samples.clear();
        for nd in &self.nodes[..=n_h] {
            let body = Kin3 {
                p: Vector3::new(nd.x[0], nd.x[1], nd.body_z.p),
                v: Vector3::new(nd.v[0], nd.v[1], nd.body_z.v),
                a: Vector3::new(nd.a[0], nd.a[1], nd.body_z.a),
            };
            let cog = Kin3 {
                p: (body.p * mb + (nd.feet[0].p + nd.feet[1].p) * mf) / m,
                v: (body.v * mb + (nd.feet[0].v + nd.feet[1].v) * mf) / m,
                a: (body.a * mb + (nd.feet[0].a + nd.feet[1].a) * mf) / m,
            };
            let zmp = three_mass_zmp_on(&body, &nd.feet, mb, mf, g, nd.z_support).unwrap_or(nd.p_id);
            // The load factors follow the ZMP of the final motion (with the modification of
            // (2.13)), not the ideal one: in DS the moment about the ρ-weighted foot point is
            // then (nearly) zero, so no foot is asked for a moment beyond its sole.
            let rho = rho_of(&zmp, &nd.feet, nd.contact);
            let force = (cog.a + Vector3::new(0.0, 0.0, g)) * m;
            let cbar = nd.feet[0].p * rho[0] + nd.feet[1].p * rho[1];
            let torque = (Vector3::new(zmp[0], zmp[1], cbar[2]) - cbar).cross(&force);
            let feet_pose = [(nd.feet[0].p[0], nd.feet[0].p[1], nd.feet_yaw[0].p), (nd.feet[1].p[0], nd.feet[1].p[1], nd.feet_yaw[1].p)];
            min_margin = min_margin.min(zmp_margin(&zmp, &feet_pose, nd.contact, &sole));
            out.samples.push(MotionSample {
                cog,
                body,
                feet: nd.feet,
                feet_yaw: nd.feet_yaw,
                feet_roll: nd.feet_roll,
                feet_pitch: nd.feet_pitch,
                body_yaw: nd.body_yaw,
                zmp_m: zmp,
                rho,
                force_n: force,
                t_id_nm: Vector2::new(torque[0], torque[1]),
                inclination_d_rad: Vector2::zeros(),
                contact: nd.contact,
            });
        }
        out.t0_s = t0;
        out.dt_s = h;
        out.step_index = ev.index;
        out.origin = tl.origin;
        let t_end = t0 + n_h as f64 * h;
        let mut np = 0;
        for ph in &tl.phases[..tl.np] {
            if np < MAX_PHASES && ph.start_s <= t_end + 1e-9 {
                out.phases[np] = *ph;
                np += 1;
            }
        }
        out.phase_count = np as u32;
        out.at_rest_after_end = tl.at_rest;
        out.min_zmp_margin_m = if min_margin.is_finite() { min_margin } else { -1.0 };
        out.zmp_modification_m = gamma;
        out.fault = fault;
        PlanReport { fault, samples: out.samples.len(), min_zmp_margin_m: out.min_zmp_margin_m, gamma_m: gamma }
    }
}

/// Load factors from the ideal ZMP: in DS its relative position on the segment from the right
/// to the left foot centre (clamped to [0, 1]); in SS 1 for the stance foot.
/// The ρ-weighted height of the feet: the plane of the support.
fn support_height(rho: &[f64; 2], feet: &[Kin3; 2]) -> f64 {
    rho[0] * feet[0].p[2] + rho[1] * feet[1].p[2]
}

fn rho_of(p: &Vector2<f64>, feet: &[Kin3; 2], contact: [bool; 2]) -> [f64; 2] {
    match contact {
        [true, false] => [1.0, 0.0],
        [false, true] => [0.0, 1.0],
        _ => {
            let r = Vector2::new(feet[0].p[0], feet[0].p[1]);
            let l = Vector2::new(feet[1].p[0], feet[1].p[1]);
            let d = l - r;
            let n2 = d.norm_squared();
            let s = if n2 > 1e-12 { ((p - r).dot(&d) / n2).clamp(0.0, 1.0) } else { 0.5 };
            [1.0 - s, s]
        }
    }
}

/// Exact propagation of `ẍ = ω²(x − p_b)` over one grid interval with `p_b` linear from `pb0`
/// to `pb1` (the exponential-spline solution): returns `(x1, v1)`.
#[inline]
fn lipm_step(x: f64, v: f64, pb0: f64, pb1: f64, omega: f64, h: f64) -> (f64, f64) {
    let s = (pb1 - pb0) / h;
    let (ch, sh) = ((omega * h).cosh(), (omega * h).sinh());
    let e = x - pb0;
    let ed = v - s;
    (pb1 + e * ch + ed * sh / omega, s + e * omega * sh + ed * ch)
}

fn interval_omega(a: &Node, b: &Node) -> f64 {
    (0.5 * (a.omega2 + b.omega2)).sqrt()
}

/// Solves the two-step boundary value problem with the ZMP modification (2.13) and writes
/// `x, v, a` of nodes `0..=n`. Returns γ `[x1, x2, y1, y2]`.
#[allow(clippy::too_many_arguments)]
fn solve_bvp(nodes: &mut [Node], n: usize, h: f64, x0: Vector2<f64>, v0: Vector2<f64>, nb: usize, at_rest: bool, modify: bool) -> [f64; 4] {
    let pb_id = Node::pb_id;
    // Final divergent component by backward recursion over the tail (ideal ZMP).
    let last = nodes.len() - 1;
    let mut xi = pb_id(&nodes[last]);
    for i in (n..last).rev() {
        let w = interval_omega(&nodes[i], &nodes[i + 1]);
        let (p0, p1) = (pb_id(&nodes[i]), pb_id(&nodes[i + 1]));
        let s = (p1 - p0) / h;
        xi = p0 + s / w + (xi - p1 - s / w) * (-w * h).exp();
    }
    // Unmodified forward solution and the responses to the two bumps.
    let (mut x, mut v) = (x0, v0);
    let mut r = [(0.0, 0.0); 2];
    for i in 0..n {
        let w = interval_omega(&nodes[i], &nodes[i + 1]);
        let (p0, p1) = (pb_id(&nodes[i]), pb_id(&nodes[i + 1]));
        for k in 0..2 {
            let (xk, vk) = lipm_step(x[k], v[k], p0[k], p1[k], w, h);
            x[k] = xk;
            v[k] = vk;
        }
        for (j, rj) in r.iter_mut().enumerate().take(nb) {
            *rj = lipm_step(rj.0, rj.1, nodes[i].alpha * nodes[i].b[j], nodes[i + 1].alpha * nodes[i + 1].b[j], w, h);
        }
    }
    let wn = nodes[n].omega2.sqrt();
    let mut gamma = [0.0; 4];
    if modify && nb > 0 {
        for k in 0..2 {
            let (xt, vt) = if at_rest {
                (pb_id(&nodes[n])[k], 0.0)
            } else {
                let zeta = x[k] - v[k] / wn;
                (0.5 * (xi[k] + zeta), 0.5 * wn * (xi[k] - zeta))
            };
            let (dx, dv) = (xt - x[k], vt - v[k]);
            let (g1, g2) = if nb >= 2 {
                let det = r[0].0 * r[1].1 - r[1].0 * r[0].1;
                if det.abs() > 1e-14 { ((dx * r[1].1 - r[1].0 * dv) / det, (r[0].0 * dv - r[0].1 * dx) / det) } else { (0.0, 0.0) }
            } else {
                // One bump: match the divergent component only.
                let xi_r = r[0].0 + r[0].1 / wn;
                if xi_r.abs() > 1e-14 { ((dx + dv / wn) / xi_r, 0.0) } else { (0.0, 0.0) }
            };
            gamma[2 * k] = g1;
            gamma[2 * k + 1] = g2;
        }
    }
    // Final solution with p = p_id + Δp(γ).
    let pb = |nd: &Node| {
        let dp = Vector2::new(gamma[0] * nd.b[0] + gamma[1] * nd.b[1], gamma[2] * nd.b[0] + gamma[3] * nd.b[1]);
        (nd.p_id + dp) * nd.alpha + nd.beta
    };
    let (mut x, mut v) = (x0, v0);
    for i in 0..=n {
        let pbi = pb(&nodes[i]);
        nodes[i].x = x;
        nodes[i].v = v;
        nodes[i].a = (x - pbi) * nodes[i].omega2;
        if i < n {
            let w = interval_omega(&nodes[i], &nodes[i + 1]);
            let pb1 = pb(&nodes[i + 1]);
            for k in 0..2 {
                let (xk, vk) = lipm_step(x[k], v[k], pbi[k], pb1[k], w, h);
                x[k] = xk;
                v[k] = vk;
            }
        }
    }
    gamma
}

// ---------------------------------------------------------------------------------------------
// Block adapter (shared with the preview generator)
// ---------------------------------------------------------------------------------------------

/// Ports and generator of a pattern-generator block.
pub struct PatternAdapter {
    generator: PatternGenerator,
    plan: In<StepPlan>,
    state: In<WalkingState>,
    step_start: EventIn<StepEvent>,
    foot_offset: In<FootholdOffset>,
    motion: Out<PlannedMotion>,
    reserved: bool,
    last_index: Option<u64>,
}

impl PatternAdapter {
    pub fn build(generator: PatternGenerator, b: &mut Build<'_>) -> Self {
        PatternAdapter {
            generator,
            plan: b.input("plan", "step plan (current and future steps)"),
            state: b.input("state", "walking state (the current step as the state machine runs it)"),
            step_start: b.event_in("step_start", "a step starts: plan the motion (make it the block's trigger)"),
            foot_offset: b.input_or(
                "foot_offset",
                FootholdOffset::default(),
                "footholds moved by a trajectory adaptation (FootTrajectoryModifier through a UnitDelay; default none; a non-finite one counts as none)",
            ),
            motion: b.output("motion", "planned motion over the two-step horizon, sampled on the grid"),
            reserved: false,
            last_index: None,
        }
    }

    pub fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let t = cx.time_s();
        let state = *cx.get(&self.state);
        let ev = match cx.event(&self.step_start).copied() {
            Some(e) => e,
            None => {
                // Without a pulse (event input left unwired, or run at a rate): a step that the
                // state says started in this tick still gets planned.
                let fresh = (t - state.step_start_s).abs() < 0.5 * cx.dt_s()
                    || (self.last_index.is_none() && state.phase == WalkingPhase::Standing);
                if !fresh || self.last_index == Some(state.step_index) {
                    return Ok(());
                }
                let kind = if state.phase == WalkingPhase::Standing { StepKind::Stand } else { state.step.kind };
                StepEvent {
                    index: state.step_index,
                    kind,
                    swing_foot: state.step.swing_foot,
                    time_s: t,
                    early_contact: state.early_contact && state.early_by_s > 0.0,
                }
            }
        };
        self.last_index = Some(ev.index);
        let plan = *cx.get(&self.plan);
        // A non-finite modification (a failed adaptation) must not reach the foot targets.
        let offset = cx.get(&self.foot_offset).feet_m;
        let offset = if offset.iter().all(|f| f.iter().all(|x| x.is_finite())) { offset } else { FootholdOffset::default().feet_m };
        let out = cx.out(&self.motion);
        if !self.reserved {
            // Once, on the first plan (the output slot is the framework's): later plans reuse it.
            let need = self.generator.max_samples().saturating_sub(out.samples.len());
            out.samples.reserve(need);
            self.reserved = true;
        }
        self.generator.plan_from(t, &ev, &state, &plan, &offset, out);
        Ok(())
    }

    pub fn reset(&mut self) {
        self.reserved = false;
        self.last_index = None;
    }
}

/// Block: see the module doc.
pub struct IdealPatternGenerator(PatternAdapter);

impl BlockKind for IdealPatternGenerator {
    const KIND: &'static str = "IdealPatternGenerator";
    const SOURCE: &'static str = include_str!("pattern.rs");
    type Params = PatternParams;

    fn build(p: PatternParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(IdealPatternGenerator(PatternAdapter::build(PatternGenerator::bvp(p)?, b)))
    }
}

impl Block for IdealPatternGenerator {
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
    use gaitflow_framework::port::EventCell;
    use gaitflow_framework::testing::Harness;

    fn walk_plan(first: u64) -> StepPlan {
        let mut p = StepPlan::default();
        p.clear(first);
        p.push(Step { kind: StepKind::Start, swing_foot: Foot::Right, ds_duration_s: 0.8, length_x_m: 0.2, ..Default::default() });
        for i in 0..4 {
            let swing = if i % 2 == 0 { Foot::Left } else { Foot::Right };
            p.push(Step { kind: StepKind::Walk, swing_foot: swing, length_x_m: 0.4, ..Default::default() });
        }
        p
    }

    #[test]
    fn standing_pattern_is_at_rest() {
        let mut g = PatternGenerator::bvp(PatternParams::default()).unwrap_or_else(|e| panic!("{e}"));
        let mut m = PlannedMotion::default();
        let r = g.plan(0.0, &StepEvent::default(), &WalkingState::default(), &StepPlan::default(), &mut m);
        assert!(!r.fault && m.at_rest_after_end);
        assert!((r.min_zmp_margin_m - 0.12).abs() < 1e-12, "ZMP in the middle of the feet: {}", r.min_zmp_margin_m);
        let (s, _) = m.sample_at(10.0);
        assert!((s.cog.p[2] - 0.9).abs() < 1e-12 && s.cog.v.norm() == 0.0);
        assert!((s.body.p[2] - 1.0).abs() < 1e-12, "body height M h / m_b = 60·0.9/54");
        assert!((s.force_n[2] - 60.0 * 9.81).abs() < 1e-9);
    }

    #[test]
    fn start_step_plans_two_steps_with_the_zmp_modification() {
        let mut g = PatternGenerator::bvp(PatternParams::default()).unwrap_or_else(|e| panic!("{e}"));
        let mut m = PlannedMotion::default();
        g.plan(0.0, &StepEvent::default(), &WalkingState::default(), &StepPlan::default(), &mut m);
        let plan = walk_plan(1);
        let ev = StepEvent { index: 1, kind: StepKind::Start, ..Default::default() };
        let state = WalkingState { step_index: 1, step: plan.steps[0], ..Default::default() };
        let r = g.plan(0.5, &ev, &state, &plan, &mut m);
        assert!(!r.fault);
        // Horizon: start DS 0.8 + SS 0.64 + DS 0.16 + SS 0.64 = 2.24 s at 5 ms.
        assert_eq!(m.samples.len(), 449);
        assert!((m.end_s() - 2.74).abs() < 1e-9);
        assert_eq!(
            m.phases().iter().map(|p| p.phase).collect::<Vec<_>>()[..4],
            [WalkingPhase::StartWalking, WalkingPhase::SingleSupport, WalkingPhase::DoubleSupport, WalkingPhase::SingleSupport]
        );
        // Lateral counter-motion of the ZMP towards the swing side first (the modification).
        assert!(r.gamma_m[2] < -0.05, "γ_y1 = {}", r.gamma_m[2]);
        assert!(r.min_zmp_margin_m > 0.05, "{}", r.min_zmp_margin_m);
        // The swing foot lands 0.2 m ahead, at the nominal width.
        let (end, _) = m.sample_at(m.end_s());
        assert!((end.feet[0].p[0] - 0.2).abs() < 1e-9 && (end.feet[0].p[1] + 0.1).abs() < 1e-9);
        let (apex, _) = m.sample_at(0.5 + 0.8 + 0.32);
        assert!((apex.feet[0].p[2] - 0.05).abs() < 1e-9, "swing apex {}", apex.feet[0].p[2]);
        assert_eq!(apex.contact, [false, true]);
        assert_eq!(apex.rho, [0.0, 1.0]);
    }

    #[test]
    fn missing_or_invalid_steps_give_a_safe_motion_and_a_fault() {
        let mut g = PatternGenerator::bvp(PatternParams::default()).unwrap_or_else(|e| panic!("{e}"));
        let mut m = PlannedMotion::default();
        g.plan(0.0, &StepEvent::default(), &WalkingState::default(), &StepPlan::default(), &mut m);
        let mut plan = walk_plan(1);
        plan.steps[0].ds_duration_s = f64::NAN;
        let ev = StepEvent { index: 1, kind: StepKind::Start, ..Default::default() };
        let state = WalkingState { step_index: 1, step: plan.steps[0], ..Default::default() };
        let r = g.plan(0.5, &ev, &state, &plan, &mut m);
        assert!(r.fault && m.fault);
        assert!(m.at_rest_after_end);
        assert!(m.samples.iter().all(|s| s.cog.p.iter().chain(s.zmp_m.iter()).all(|v| v.is_finite())));
        let json = serde_json::to_string(&m).unwrap_or_default();
        assert!(!json.contains("null"), "no NaN in the recording");
    }

    #[test]
    fn unplanned_step_while_walking_stops_in_place_at_rest() {
        let mut g = PatternGenerator::bvp(PatternParams::default()).unwrap_or_else(|e| panic!("{e}"));
        let mut m = PlannedMotion::default();
        g.plan(0.0, &StepEvent::default(), &WalkingState::default(), &StepPlan::default(), &mut m);
        let plan = walk_plan(1);
        let state = WalkingState { step_index: 1, step: plan.steps[0], ..Default::default() };
        g.plan(0.5, &StepEvent { index: 1, kind: StepKind::Start, ..Default::default() }, &state, &plan, &mut m);
        // Touch-down of step 1; step 2 is neither in the (empty) plan nor in the state.
        let t = 0.5 + 0.8 + 0.64;
        let moving = m.sample_at(t).0;
        assert!(moving.cog.v.norm() > 0.05);
        let r = g.plan(t, &StepEvent { index: 2, kind: StepKind::Walk, ..Default::default() }, &state, &StepPlan::default(), &mut m);
        assert!(r.fault && m.fault && m.at_rest_after_end);
        let (end, _) = m.sample_at(m.end_s());
        assert!(end.cog.v.norm() < 1e-9 && end.body.a.norm() < 1e-9, "at rest at the end: {:?}", end.cog);
        let (now, _) = m.sample_at(t);
        assert!((now.cog.v - moving.cog.v).norm() < 1e-9, "continuous");
    }

    #[test]
    fn block_plans_on_step_start_events() {
        let mut h = Harness::new::<IdealPatternGenerator>("(grid_step_s: 0.01)", 1000);
        let plan = h.input::<StepPlan>("plan");
        let state = h.input::<WalkingState>("state");
        let ev = h.input::<EventCell<StepEvent>>("step_start");
        let motion = h.output::<PlannedMotion>("motion");
        h.fire(&ev, StepEvent::default());
        h.step();
        let m = h.get(&motion);
        assert_eq!(m.dt_s, 0.01);
        assert!(!m.samples.is_empty() && m.at_rest_after_end);
        h.step_n(3);
        assert_eq!(h.get(&motion), m, "no event, no new plan");
        let p = walk_plan(1);
        h.set(&plan, p);
        h.set(&state, WalkingState { step_index: 1, step: p.steps[0], step_start_s: 0.004, ..Default::default() });
        h.fire(&ev, StepEvent { index: 1, kind: StepKind::Start, time_s: 0.004, ..Default::default() });
        h.step();
        let m = h.get(&motion);
        assert_eq!(m.step_index, 1);
        assert!((m.t0_s - 0.004).abs() < 1e-12);
        assert!(!m.fault);
        assert!(Harness::try_new::<IdealPatternGenerator>("(grid_step_s: 0.0)", 1000).is_err());
        assert!(Harness::try_new::<IdealPatternGenerator>("(no_such_param: 1.0)", 1000).is_err());
    }

    #[test]
    fn without_the_event_wire_the_state_starts_the_plans() {
        let mut h = Harness::new::<IdealPatternGenerator>("()", 1000);
        let plan = h.input::<StepPlan>("plan");
        let state = h.input::<WalkingState>("state");
        let motion = h.output::<PlannedMotion>("motion");
        h.step();
        assert!(!h.get(&motion).samples.is_empty(), "standing pattern from the state");
        h.step_n(5);
        let p = walk_plan(1);
        h.set(&plan, p);
        h.set(
            &state,
            WalkingState { phase: WalkingPhase::StartWalking, step_index: 1, step: p.steps[0], step_start_s: 0.006, ..Default::default() },
        );
        h.step();
        assert_eq!(h.get(&motion).step_index, 1);
        assert!((h.get(&motion).t0_s - 0.006).abs() < 1e-12);
        let before = h.get(&motion);
        h.step();
        assert_eq!(h.get(&motion), before, "planned once per step");
    }
}

#[cfg(test)]
mod known_terrain {
    use super::*;
    use crate::sim::terrain::{HeightField, Incline};

    fn sole() -> Sole {
        Sole { length_m: 0.24, width_m: 0.11 }
    }

    #[test]
    fn a_sole_on_a_uniform_incline_lies_in_it() {
        let a = 0.087;
        let t = Terrain {
            features: vec![TerrainFeature::Incline(Incline { angle_rad: a, direction: [1.0, 0.0], start: [0.5, 0.0] })],
            yaw_rad: 0.0,
        };
        // Facing up the slope: toes up by α, no roll, the centre on the surface.
        let (h, tilt) = sole_on_terrain(&t, &Pose2 { x_m: 1.5, y_m: 0.2, yaw_rad: 0.0 }, &sole());
        let (roll, pitch) = tilt;
        assert!((h - a.tan()).abs() < 1e-12 && roll.abs() < 1e-12 && (pitch + a).abs() < 1e-12, "{h} {roll} {pitch}");
        // Facing along the contour (+y): the slope rises to the foot's right (its −y side), a
        // roll of −α about the foot's x axis.
        let (h, tilt) = sole_on_terrain(&t, &Pose2 { x_m: 1.5, y_m: 0.2, yaw_rad: std::f64::consts::FRAC_PI_2 }, &sole());
        let (roll, pitch) = tilt;
        assert!((h - a.tan()).abs() < 1e-12 && (roll + a).abs() < 1e-12 && pitch.abs() < 1e-12, "{h} {roll} {pitch}");
    }

    #[test]
    fn a_sole_bridges_a_kink_and_stays_level_on_flat_ground() {
        // Flat ground: exactly as without terrain.
        let flat = Terrain::flat();
        assert_eq!(sole_on_terrain(&flat, &Pose2 { x_m: 0.3, y_m: -0.1, yaw_rad: 0.4 }, &sole()), (0.0, (0.0, 0.0)));
        // A slope down to the flat floor, the sole centred on the kink at x = 1: no corner
        // below the terrain, the heel corners on it.
        let s = 0.1_f64;
        let xs: Vec<f64> = (0..5).map(|i| 0.5 * i as f64).collect();
        let row: Vec<f64> = xs.iter().map(|x| ((1.0 - x) * s).max(0.0)).collect();
        let hf = HeightField { origin: [0.0, -1.0], cell_m: 0.5, nx: 5, ny: 5, heights: row.iter().cycle().take(25).copied().collect() };
        let t = Terrain { features: vec![TerrainFeature::HeightField(hf)], yaw_rad: 0.0 };
        let at = Pose2 { x_m: 1.0, y_m: 0.0, yaw_rad: 0.0 };
        let (h, tilt) = sole_on_terrain(&t, &at, &sole());
        let (_, pitch) = tilt;
        // Heel at x = 0.88 (terrain 0.012), toe at 1.12 (0): the fitted plane through them.
        assert!((pitch - (0.012f64 / 0.24).atan()).abs() < 1e-9, "pitch {pitch}");
        assert!((h - 0.006).abs() < 1e-9, "centre height {h}");
    }
}
