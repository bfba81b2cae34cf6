//! SimulatedRobot: the simulated LOLA-class biped as a block — the multibody simulation "which
//! considers compliant unilateral contacts and the motor dynamics combined with the joint
//! control loop" that the thesis validates its controllers with (section 5.5.2).
//!
//! Each tick the block applies the joint servo targets it read (one tick late: the block has
//! no direct feedthrough, which is the 1 ms transport delay of the real robot's bus and
//! breaks the controller → robot → controller loop), advances [`crate::sim::Simulator`] by
//! one period, and publishes what the sensors see and, on separate ports for evaluation
//! only, the ground truth.
//!
//! # Start-up
//!
//! The robot hangs in its hoist until `release_s`: the state is frozen in the zero pose
//! and no contact is made, while the controller computes its standing pose. At `release_s`
//! the joints are set to the commanded pose (`θ_d / i`, clamped to the URDF limits), the
//! body upright at rest, and the robot is set down so that its lowest contact point touches
//! the terrain. From then on it is simulated.
//!
//! # Servo targets (motor side, like the real drives)
//!
//! `theta_d` and `theta_dot_ff` are motor angles and rates (gear ratios of Table 3.1, the
//! same as `InverseKinematics` uses); the servo model is described in
//! [`crate::sim::servo`]. A non-finite target is not applied: the last good targets are held
//! and `fault` is raised for that tick — a NaN never reaches a joint.
//!
//! # Sensors
//!
//! - IMU on the upper body: inclinations `[φx, φy]` of (3.9)–(3.10), their rates (exact time
//!   derivative `φ̇ = Ṙ_2j / √(1 − R_2j²)` with `Ṙ = R [ω]×`), body angular velocity and
//!   specific force at the IMU (body coordinates).
//! - Foot wrenches: force and moment of the sole contact points of each foot about its sole
//!   reference point (`r_sole`, `l_sole`), aligned with the scenario frame (the world turned by
//!   `start_yaw_rad`; the controller's planning frame P) — the FTS reading after the
//!   transformation to the sole that the local control performs (the sole plate below the
//!   sensor is massless in the model, so the sensor wrench equals the contact wrench).
//! - Vertical foot forces and per-foot contact switches (any sole element loaded), motor
//!   encoders `θ = i q`, `θ̇ = i q̇`.
//!
//! # Ground truth (for evaluation only)
//!
//! `true_inclination_rad`, `true_inclination_rate_rad_per_s`, `true_cog_m`,
//! `true_cog_velocity_m_per_s`, `true_feet`, `base_position_m`, `base_orientation_xyzw`
//! (world ← upper body), `q` (joint angles), `push_force_n`, and `fallen`: latched once a
//! body contact point (knee, hand, elbow, trunk, head, pelvis) touches the ground, the CoG is
//! lower than `fall.min_cog_height_m` or an inclination exceeds `fall.max_inclination_rad`.
//!
//! Ports: inputs `theta_d` (required), `theta_dot_ff` (optional, default 0), both
//! `Vector24<f64>` in URDF joint order. Outputs as listed above.
//! Params: `urdf` (relative to the graph folder, default `robots/lola.urdf`), `release_s`
//! (0.1), `start_yaw_rad` (0: the yaw of the whole scenario — robot, terrain, pushes — in the
//! world; the controller's inputs do not change with it, the simulation does), `fall` (`min_cog_height_m` 0.5, `max_inclination_rad` 0.7), `terrain` (list of
//! `Board(..)`, `Incline(..)`, `HeightField(..)`, `Rough(seed, extent, cell_m, amplitude_m)`,
//! see [`crate::sim::terrain`]), `pushes` (list of `(start_s, duration_s, peak_force_n,
//! direction_rad, height_m: 1.2, profile: Rectangle | HalfSine)`), `mass_scale` (1.0),
//! `servo` (`position_gain_per_s` 250, `velocity_gain_nms_per_rad` 400,
//! `tracking_error_gain_s` 0.005), `ideal_sensors` (false), `imu`, `fts`, `contact_switch`,
//! `encoder` (sensor models, [`crate::sim::sensors`]).

use super::Simulator;
use super::sensors::{
    ContactSwitchParams, ContactSwitches, Encoder, EncoderParams, ForceTorqueSensor, FtsParams, Imu, ImuParams, ImuTruth, Wrench,
};
use crate::local::JointVector;
use crate::local::ik::gear_ratio;
use crate::local::stabilization::inclinations_from_rotation;
use crate::model::{Configuration, FrameId, Model};
use gaitflow_framework::prelude::*;
use nalgebra::{DVector, Isometry3, Matrix3, Rotation3, UnitQuaternion, Vector2, Vector3, Vector4};

use crate::local::FootWrenches;

/// When the robot counts as fallen.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FallCriteria {
    /// Minimal CoG height above the floor \[m\] (LOLA walks at ≈ 0.9 m).
    pub min_cog_height_m: f64,
    /// Maximal `|φx|`, `|φy|` \[rad\].
    pub max_inclination_rad: f64,
}

impl Default for FallCriteria {
    fn default() -> Self {
        Self { min_cog_height_m: 0.5, max_inclination_rad: 0.7 }
    }
}

/// Time course of a push force.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PushProfile {
    /// `F(t) = F_peak sin(π t / T)`: impulse `2 F_peak T / π`.
    HalfSine,
    /// `F(t) = F_peak` for `T`: impulse `F_peak T`.
    Rectangle,
}

/// A push on the upper body (section 6.7 experiments: e.g. 70 N for 0.14 s ≈ 10 N s).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    /// Start \[s\].
    pub start_s: f64,
    /// Duration `T` \[s\].
    pub duration_s: f64,
    /// Peak force \[N\].
    pub peak_force_n: f64,
    /// Direction in the floor plane, from +x towards +y \[rad\] (0: forward, π/2: to the left).
    pub direction_rad: f64,
    /// Height of the point of application above the floor when the push starts \[m\] (on the
    /// upper body, above its origin; it moves with the body during the push).
    #[serde(default = "default_push_height")]
    pub height_m: f64,
    /// Time course.
    #[serde(default = "default_push_profile")]
    pub profile: PushProfile,
}

fn default_push_height() -> f64 {
    1.2
}

fn default_push_profile() -> PushProfile {
    PushProfile::Rectangle
}

impl Push {
    /// Force magnitude at time `t` \[N\].
    pub fn force_at(&self, t: f64) -> f64 {
        let tau = t - self.start_s;
        if !(0.0..self.duration_s).contains(&tau) {
            return 0.0;
        }
        match self.profile {
            PushProfile::Rectangle => self.peak_force_n,
            PushProfile::HalfSine => self.peak_force_n * (std::f64::consts::PI * tau / self.duration_s).sin(),
        }
    }

    /// Impulse `∫ F dt` \[N s\].
    pub fn impulse_ns(&self) -> f64 {
        match self.profile {
            PushProfile::Rectangle => self.peak_force_n * self.duration_s,
            PushProfile::HalfSine => 2.0 * self.peak_force_n * self.duration_s / std::f64::consts::PI,
        }
    }
}

/// A terrain feature as written in a graph file (see [`crate::sim::terrain`]).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub enum TerrainSpec {
    /// A box on the floor.
    Board(super::terrain::Board),
    /// An inclined plane.
    Incline(super::terrain::Incline),
    /// An explicit height field.
    HeightField(super::terrain::HeightField),
    /// A seeded random height field ([`super::terrain::HeightField::rough`]).
    Rough {
        /// Seed of the heights.
        seed: u64,
        /// `[x_min, x_max, y_min, y_max]` \[m\].
        extent: [f64; 4],
        /// Grid spacing \[m\].
        cell_m: f64,
        /// Heights uniform in `[−a, a]` \[m\].
        amplitude_m: f64,
    },
}

/// The joint servo of thesis section 3.3.3 reduced to position P + velocity P with drag
/// ([`crate::sim::servo`]): `K = D_v G_p`, `D = D_v + b`, `b = k_e G_p D_v`, feedforward `D_v`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServoModel {
    /// Position controller `G_p` \[1/s\] (thesis: 250).
    pub position_gain_per_s: f64,
    /// Velocity-loop gain `D_v` \[N m s/rad\], joint side (sets the stiffness `K = D_v G_p`).
    pub velocity_gain_nms_per_rad: f64,
    /// Tracking-error gain `k_e` \[s\] under plain velocity feedforward (thesis: 0.005).
    pub tracking_error_gain_s: f64,
}

impl Default for ServoModel {
    fn default() -> Self {
        Self {
            position_gain_per_s: super::servo::LOLA_POSITION_GAIN_PER_S,
            velocity_gain_nms_per_rad: super::servo::LOLA_VELOCITY_GAIN_NMS_PER_RAD,
            tracking_error_gain_s: super::servo::LOLA_TRACKING_ERROR_GAIN_S,
        }
    }
}

/// Parameters of [`SimulatedRobot`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulatedRobotParams {
    /// URDF file, relative to the graph's folder.
    pub urdf: String,
    /// Time at which the robot is set down from the hoist \[s\].
    pub release_s: f64,
    /// Yaw of the whole scenario about the world z axis through the origin \[rad\]: the robot
    /// hangs and is set down facing this heading, and `terrain` and `pushes` are given in the
    /// scenario frame (the world turned by this yaw), so one value turns robot, terrain and
    /// pushes together. The `feet` output is in the scenario frame too — the frame the
    /// controller plans in — while the TRUTH outputs (CoG, base pose, push force) are in the
    /// world. 0 (the default) is the world itself.
    pub start_yaw_rad: f64,
    /// Fall detection.
    pub fall: FallCriteria,
    /// Terrain features on the floor `z = 0`.
    pub terrain: Vec<TerrainSpec>,
    /// Pushes on the upper body (must not overlap in time).
    pub pushes: Vec<Push>,
    /// Mass and inertia factor of the simulated robot only (model error Δm: 1.05 = +5 %).
    pub mass_scale: f64,
    /// Joint servos (all joints alike).
    pub servo: ServoModel,
    /// Noise-free, undelayed sensors (every sensor reads the truth); overrides the sensor
    /// params below.
    pub ideal_sensors: bool,
    /// Upper-body IMU ([`ImuParams`]).
    pub imu: ImuParams,
    /// Foot force/torque sensors ([`FtsParams`]).
    pub fts: FtsParams,
    /// Sole contact switches, one per sole contact element ([`ContactSwitchParams`]).
    pub contact_switch: ContactSwitchParams,
    /// Motor encoders ([`EncoderParams`]; `gear_ratio` is set per joint from Table 3.1).
    pub encoder: EncoderParams,
}

impl Default for SimulatedRobotParams {
    fn default() -> Self {
        Self {
            urdf: "robots/lola.urdf".into(),
            release_s: 0.1,
            start_yaw_rad: 0.0,
            fall: FallCriteria::default(),
            terrain: Vec::new(),
            pushes: Vec::new(),
            mass_scale: 1.0,
            servo: ServoModel::default(),
            ideal_sensors: false,
            imu: ImuParams::default(),
            fts: FtsParams::default(),
            contact_switch: ContactSwitchParams::default(),
            encoder: EncoderParams::default(),
        }
    }
}

/// Number of sole contact elements (six per foot) read by the contact switches.
pub const SOLE_ELEMENTS: usize = 12;

/// The sensor models of the robot (see [`crate::sim::sensors`]).
#[derive(Clone, Debug)]
struct Sensors {
    imu: Imu,
    fts: [ForceTorqueSensor; 2],
    switches: ContactSwitches<SOLE_ELEMENTS>,
    encoders: Vec<Encoder>,
}

impl Sensors {
    fn new(p: &SimulatedRobotParams, gear: &JointVector, dt: f64) -> Result<Self, String> {
        let err = |e: super::sensors::SensorError| e.to_string();
        let (imu, fts, sw, enc) = if p.ideal_sensors {
            (
                ImuParams::ideal(),
                FtsParams::ideal(),
                ContactSwitchParams { debounce_s: 0.0, delay_s: 0.0, ..p.contact_switch.clone() },
                EncoderParams { counts_per_rev: 0, delay_s: 0.0, velocity_cutoff_hz: 0.0, ..p.encoder.clone() },
            )
        } else {
            (p.imu.clone(), p.fts.clone(), p.contact_switch.clone(), p.encoder.clone())
        };
        Ok(Sensors {
            imu: Imu::new(imu, dt).map_err(|e| format!("imu: {}", err(e)))?,
            fts: [
                ForceTorqueSensor::new(fts.clone(), dt).map_err(|e| format!("fts: {}", err(e)))?,
                ForceTorqueSensor::new(fts, dt).map_err(|e| format!("fts: {}", err(e)))?,
            ],
            switches: ContactSwitches::new(sw, dt).map_err(|e| format!("contact_switch: {}", err(e)))?,
            encoders: gear
                .iter()
                .map(|g| Encoder::new(EncoderParams { gear_ratio: *g, ..enc.clone() }, dt).map_err(|e| format!("encoder: {}", err(e))))
                .collect::<Result<_, _>>()?,
        })
    }

    fn reset(&mut self) {
        self.imu.reset();
        self.fts.iter_mut().for_each(|f| f.reset());
        self.switches.reset();
        self.encoders.iter_mut().for_each(|e| e.reset());
    }
}

/// Upper-body sensor quantities derived from the state (truth).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BodyTruth {
    /// `[φx, φy]` (3.9)–(3.10) \[rad\].
    pub inclination_rad: Vector2<f64>,
    /// Their time derivative \[rad/s\].
    pub inclination_rate_rad_per_s: Vector2<f64>,
    /// Upper-body angular velocity, body coordinates \[rad/s\].
    pub angular_velocity_rad_per_s: Vector3<f64>,
    /// Specific force `R^T (a − g)` at the IMU, body coordinates \[m/s²\].
    pub specific_force_m_per_s2: Vector3<f64>,
    /// IMU orientation, world ← IMU.
    pub rotation: Matrix3<f64>,
}

/// The simulated robot block (module doc).
pub struct SimulatedRobot {
    sim: Simulator,
    /// The simulator as built (restored by `reset`).
    sim0: Simulator,
    params: SimulatedRobotParams,
    gear: JointVector,
    soles: [FrameId; 2],
    /// World poses of the sole frames, from the simulator's body poses
    /// ([`Simulator::bodies`]: the pass 1 of the next step, no forward kinematics of its own).
    sole_pose: [Isometry3<f64>; 2],
    imu: FrameId,
    /// Foot of each contact point (0 right, 1 left), `None` for body points.
    contact_foot: Vec<Option<usize>>,
    /// Contact-point index of each sole element (contact switch), right foot first.
    sole_elements: [usize; SOLE_ELEMENTS],
    sensors: Sensors,
    initial: Configuration,
    /// Buffers of `release` (the configuration and zero velocity set at the release).
    release_q: Configuration,
    release_nu: DVector<f64>,
    /// Pushes sorted by start time, the next one to look at, and the active point (body coordinates).
    pushes: Vec<Push>,
    next_push: usize,
    push_point: Option<Vector3<f64>>,
    /// `R_z(−start_yaw_rad)` (world → scenario frame); `None` at yaw 0.
    world_to_scenario: Option<Matrix3<f64>>,
    released: bool,
    fallen: bool,
    q_d: DVector<f64>,
    qd_ff: DVector<f64>,
    tau_ff: DVector<f64>,
    theta_d: In<JointVector>,
    theta_dot_ff: In<JointVector>,
    o_incl: Out<Vector2<f64>>,
    o_incl_rate: Out<Vector2<f64>>,
    o_gyro: Out<Vector3<f64>>,
    o_acc: Out<Vector3<f64>>,
    o_feet: Out<FootWrenches>,
    o_fz: Out<[f64; 2]>,
    o_switch: Out<[bool; 2]>,
    o_elements: Out<[bool; SOLE_ELEMENTS]>,
    o_theta: Out<JointVector>,
    o_theta_dot: Out<JointVector>,
    t_incl: Out<Vector2<f64>>,
    t_incl_rate: Out<Vector2<f64>>,
    t_cog: Out<Vector3<f64>>,
    t_cog_vel: Out<Vector3<f64>>,
    t_feet: Out<FootWrenches>,
    t_base_p: Out<Vector3<f64>>,
    t_base_q: Out<Vector4<f64>>,
    t_q: Out<JointVector>,
    t_fallen: Out<bool>,
    t_push: Out<Vector3<f64>>,
    o_fault: Out<bool>,
}

impl SimulatedRobot {
    /// The simulator (read access, e.g. for tests).
    pub fn simulator(&self) -> &Simulator {
        &self.sim
    }

    fn release(&mut self, theta_d: &JointVector) -> Result<(), Fault> {
        let model = self.sim.model();
        // Into buffers made at build: the release happens in a control tick, which allocates
        // nothing (tests/realtime.rs counts).
        let q = &mut self.release_q;
        q.base_position = self.initial.base_position;
        q.base_orientation = self.initial.base_orientation;
        q.joints.copy_from(&self.initial.joints);
        for (k, j) in model.joints().iter().enumerate() {
            let v = theta_d[k] / self.gear[k];
            q.joints[k] = if v.is_finite() { v.clamp(j.limits.lower, j.limits.upper) } else { 0.0 };
        }
        self.release_nu.fill(0.0);
        self.sim.set_state(&self.release_q, &self.release_nu).map_err(|e| Fault::new(format!("release: {e}")))?;
        let q = &self.release_q;
        self.sim.place_on_floor().map_err(|e| Fault::new(format!("release: {e}")))?;
        self.q_d.copy_from(&q.joints);
        self.released = true;
        Ok(())
    }

    /// Sets the push force for the step starting at `t`; returns it (world).
    fn apply_push(&mut self, t: f64) -> Result<Vector3<f64>, Fault> {
        while self.next_push < self.pushes.len() && t >= self.pushes[self.next_push].start_s + self.pushes[self.next_push].duration_s {
            self.next_push += 1;
            self.push_point = None;
            self.sim.clear_external_forces();
        }
        let Some(p) = self.pushes.get(self.next_push) else { return Ok(Vector3::zeros()) };
        let f = p.force_at(t);
        if f == 0.0 {
            return Ok(Vector3::zeros());
        }
        let q = self.sim.configuration();
        let point = *self.push_point.get_or_insert_with(|| {
            // The point above the upper-body origin at the given height, in body coordinates.
            let world = Vector3::new(q.base_position.x, q.base_position.y, p.height_m);
            q.base_orientation.inverse_transform_vector(&(world - q.base_position))
        });
        let dir = p.direction_rad + self.params.start_yaw_rad;
        let force = Vector3::new(dir.cos(), dir.sin(), 0.0) * f;
        self.sim.set_external_force_on_body(0, &point, &force).map_err(|e| Fault::new(e.to_string()))?;
        Ok(force)
    }

    fn body_truth(&self) -> BodyTruth {
        let nu = self.sim.velocity();
        let nud = self.sim.acceleration();
        let q = self.sim.configuration();
        let r_base = q.base_orientation.to_rotation_matrix().into_inner();
        let w = Vector3::new(nu[0], nu[1], nu[2]);
        let v = Vector3::new(nu[3], nu[4], nu[5]);
        let (wd, vd) = if self.released {
            (Vector3::new(nud[0], nud[1], nud[2]), Vector3::new(nud[3], nud[4], nud[5]))
        } else {
            (Vector3::zeros(), Vector3::zeros())
        };
        // IMU frame on the base body: offset r and rotation R_bi in base coordinates.
        let placement = &self.sim.model().frame(self.imu).placement;
        let r = placement.translation.vector;
        let r_bi = placement.rotation.to_rotation_matrix().into_inner();
        let a_body = vd + w.cross(&v) + wd.cross(&r) + w.cross(&w.cross(&r));
        let g = self.sim.params().gravity;
        let specific_base = a_body - r_base.transpose() * g;
        let r_imu = r_base * r_bi;
        let w_imu = r_bi.transpose() * w;
        BodyTruth {
            inclination_rad: inclinations_from_rotation(&r_imu),
            // Exact rate of (3.9)-(3.10); zero at the ±90° singularity (the robot lies then).
            inclination_rate_rad_per_s: super::sensors::inclination_rates(&r_imu, &w_imu).unwrap_or_default(),
            angular_velocity_rad_per_s: w_imu,
            specific_force_m_per_s2: r_bi.transpose() * specific_base,
            rotation: r_imu,
        }
    }

    fn foot_wrenches(&self) -> FootWrenches {
        let mut f = FootWrenches::default();
        let sole = [self.sole_pose[0].translation.vector, self.sole_pose[1].translation.vector];
        for (c, foot) in self.sim.contacts().iter().zip(&self.contact_foot) {
            if let (Some(i), true) = (foot, c.active) {
                f.force_n[*i] += c.force;
                f.torque_nm[*i] += (c.position - sole[*i]).cross(&c.force);
            }
        }
        f
    }
}

impl BlockKind for SimulatedRobot {
    const KIND: &'static str = "SimulatedRobot";
    const SOURCE: &'static str = include_str!("robot.rs");
    type Params = SimulatedRobotParams;

    fn build(p: SimulatedRobotParams, b: &mut Build<'_>) -> Result<Self, String> {
        let dt = b.require_period()?;
        let path = b.path(&p.urdf);
        let model = Model::from_urdf_file(&path).map_err(|e| format!("urdf `{}`: {e}", path.display()))?;
        if model.n_joints() != 24 {
            return Err(format!("urdf `{}`: expected a 24-joint LOLA model, found {} joints", path.display(), model.n_joints()));
        }
        if !(p.release_s >= 0.0 && p.release_s.is_finite()) {
            return Err(format!("release_s: expected a finite time >= 0, found {}", p.release_s));
        }
        if !p.start_yaw_rad.is_finite() {
            return Err(format!("start_yaw_rad: expected a finite angle, found {}", p.start_yaw_rad));
        }
        let mut gear = JointVector::zeros();
        for (k, j) in model.joints().iter().enumerate() {
            gear[k] = gear_ratio(&j.name);
        }
        let soles = [model.frame_id("r_sole").map_err(|e| e.to_string())?, model.frame_id("l_sole").map_err(|e| e.to_string())?];
        let imu = model.frame_id("imu").map_err(|e| e.to_string())?;
        if model.frame(imu).body.index() != 0 {
            return Err("frame `imu` must be fixed to the base body (upper body)".into());
        }
        let mut servo = super::ServoParams::lola(&model);
        let sm = &p.servo;
        if ![sm.position_gain_per_s, sm.velocity_gain_nms_per_rad, sm.tracking_error_gain_s].iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(format!("servo: expected finite gains >= 0, found {sm:?}"));
        }
        let (k, d_v, b_drag) = (
            sm.velocity_gain_nms_per_rad * sm.position_gain_per_s,
            sm.velocity_gain_nms_per_rad,
            sm.tracking_error_gain_s * sm.position_gain_per_s * sm.velocity_gain_nms_per_rad,
        );
        servo.stiffness_nm_per_rad.iter_mut().for_each(|x| *x = k);
        servo.damping_nms_per_rad.iter_mut().for_each(|x| *x = d_v + b_drag);
        servo.feedforward_nms_per_rad.iter_mut().for_each(|x| *x = d_v);
        if !(p.mass_scale > 0.0 && p.mass_scale.is_finite()) {
            return Err(format!("mass_scale: expected a factor > 0, found {}", p.mass_scale));
        }
        let sp = super::SimParams { step_s: dt, mass_scale: p.mass_scale, ..super::SimParams::default() };
        let mut sim = Simulator::with_contacts(model, sp, servo, &super::simulator::lola_contacts()).map_err(|e| e.to_string())?;
        let mut terrain = super::terrain::Terrain::flat();
        for (i, t) in p.terrain.iter().enumerate() {
            let f = match t {
                TerrainSpec::Board(b) => super::terrain::TerrainFeature::Board(b.clone()),
                TerrainSpec::Incline(x) => super::terrain::TerrainFeature::Incline(x.clone()),
                TerrainSpec::HeightField(h) => super::terrain::TerrainFeature::HeightField(h.clone()),
                TerrainSpec::Rough { seed, extent, cell_m, amplitude_m } => super::terrain::TerrainFeature::HeightField(
                    super::terrain::HeightField::rough(*seed, *extent, *cell_m, *amplitude_m).map_err(|e| format!("terrain[{i}]: {e}"))?,
                ),
            };
            terrain = terrain.with(f);
        }
        sim.set_terrain(terrain.turned(p.start_yaw_rad)).map_err(|e| format!("terrain: {e}"))?;
        let mut pushes = p.pushes.clone();
        pushes.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
        for (i, q) in pushes.iter().enumerate() {
            let ok = [q.start_s, q.duration_s, q.peak_force_n, q.direction_rad, q.height_m].iter().all(|v| v.is_finite());
            if !ok || q.duration_s <= 0.0 || q.start_s < 0.0 {
                return Err(format!("pushes[{i}]: expected finite values, start_s >= 0 and duration_s > 0, found {q:?}"));
            }
            if let Some(n) = pushes.get(i + 1)
                && n.start_s < q.start_s + q.duration_s
            {
                return Err(format!("pushes: the push at {} s overlaps the one at {} s", n.start_s, q.start_s));
            }
        }
        let contact_foot: Vec<Option<usize>> = sim
            .contacts()
            .iter()
            .map(|c| {
                if c.name.starts_with("r_sole") {
                    Some(0)
                } else if c.name.starts_with("l_sole") {
                    Some(1)
                } else {
                    None
                }
            })
            .collect();
        let mut sole_elements = [0; SOLE_ELEMENTS];
        let mut k = 0;
        for foot in [0, 1] {
            for (i, f) in contact_foot.iter().enumerate() {
                if *f == Some(foot) {
                    if k == SOLE_ELEMENTS {
                        return Err(format!("expected {SOLE_ELEMENTS} sole contact points, found more"));
                    }
                    sole_elements[k] = i;
                    k += 1;
                }
            }
        }
        if k != SOLE_ELEMENTS {
            return Err(format!("expected {SOLE_ELEMENTS} sole contact points, found {k}"));
        }
        let sensors = Sensors::new(&p, &gear, dt)?;
        let mut initial = sim.configuration().clone();
        if p.start_yaw_rad != 0.0 {
            let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), p.start_yaw_rad);
            initial.base_position = turn * initial.base_position;
            initial.base_orientation = turn * initial.base_orientation;
            sim.set_state(&initial, &DVector::zeros(sim.model().nv())).map_err(|e| e.to_string())?;
        }
        let n = sim.model().n_joints();
        let sole_pose = [sim.frame_pose(soles[0]).map_err(|e| e.to_string())?, sim.frame_pose(soles[1]).map_err(|e| e.to_string())?];
        let world_to_scenario =
            (p.start_yaw_rad != 0.0).then(|| *Rotation3::from_axis_angle(&Vector3::z_axis(), -p.start_yaw_rad).matrix());
        b.no_direct_feedthrough();
        Ok(SimulatedRobot {
            sim0: sim.clone(),
            params: p,
            gear,
            soles,
            sole_pose,
            imu,
            contact_foot,
            sole_elements,
            sensors,
            release_q: initial.clone(),
            release_nu: DVector::zeros(sim.model().nv()),
            initial,
            pushes,
            next_push: 0,
            push_point: None,
            world_to_scenario,
            released: false,
            fallen: false,
            q_d: DVector::zeros(n),
            qd_ff: DVector::zeros(n),
            tau_ff: DVector::zeros(n),
            theta_d: b.input("theta_d", "motor angle targets θ_d (URDF joint order), rad"),
            theta_dot_ff: b.input_or("theta_dot_ff", JointVector::zeros(), "motor velocity feedforward θ̇_ff, rad/s (default 0)"),
            o_incl: b.output("inclination_rad", "IMU inclination [φx, φy] (3.9)-(3.10), rad"),
            o_incl_rate: b.output("inclination_rate_rad_per_s", "IMU inclination rate, rad/s"),
            o_gyro: b.output("angular_velocity_rad_per_s", "IMU angular velocity (IMU frame), rad/s"),
            o_acc: b.output("acceleration_m_per_s2", "IMU specific force (IMU frame), m/s²"),
            o_feet: b.output("feet", "measured foot wrenches at the sole reference points [right, left], scenario-frame aligned"),
            o_fz: b.output("foot_force_z_n", "measured vertical foot forces [right, left], N"),
            o_switch: b.output("contact_switch", "sole contact switches [right, left] (any element of the foot closed)"),
            o_elements: b.output(
                "contact_elements",
                "contact switch of every sole element (right heel out, heel in, ball out, ball in, toe out, toe in, then left)",
            ),
            o_theta: b.output("theta", "motor encoder angles, rad"),
            o_theta_dot: b.output("theta_dot", "motor encoder rates, rad/s"),
            t_incl: b.output("true_inclination_rad", "TRUTH: upper-body inclination [φx, φy], rad"),
            t_incl_rate: b.output("true_inclination_rate_rad_per_s", "TRUTH: inclination rate, rad/s"),
            t_cog: b.output("true_cog_m", "TRUTH: centre of gravity (world), m"),
            t_cog_vel: b.output("true_cog_velocity_m_per_s", "TRUTH: CoG velocity (world), m/s"),
            t_feet: b.output("true_feet", "TRUTH: contact wrenches at the sole reference points"),
            t_base_p: b.output("base_position_m", "TRUTH: upper-body (base) position (world), m"),
            t_base_q: b.output("base_orientation_xyzw", "TRUTH: upper-body orientation world ← base, quaternion [x, y, z, w]"),
            t_q: b.output("q", "TRUTH: joint angles (URDF joint order), rad"),
            t_fallen: b.output("fallen", "TRUTH: the robot has fallen (latched)"),
            t_push: b.output("push_force_n", "TRUTH: push force on the upper body in this step (world), N"),
            o_fault: b.output("fault", "a servo target was not finite: the last good one is held"),
            sim,
        })
    }
}

impl Block for SimulatedRobot {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let theta_d = *cx.get(&self.theta_d);
        let theta_dot_ff = *cx.get(&self.theta_dot_ff);
        let mut fault = false;
        let mut push = Vector3::zeros();
        if !self.released && cx.time_s() + 1e-9 >= self.params.release_s {
            self.release(&theta_d)?;
        }
        if self.released {
            let finite = theta_d.iter().chain(theta_dot_ff.iter()).all(|x| x.is_finite());
            if finite {
                for k in 0..self.q_d.len() {
                    self.q_d[k] = theta_d[k] / self.gear[k];
                    self.qd_ff[k] = theta_dot_ff[k] / self.gear[k];
                }
            } else {
                fault = true;
            }
            self.sim.set_servo_targets(&self.q_d, &self.qd_ff, &self.tau_ff).map_err(|e| Fault::new(e.to_string()))?;
            push = self.apply_push(cx.time_s())?;
            self.sim.step().map_err(|e| Fault::new(format!("simulation: {e}")))?;
        }
        // Body poses at the new state: the simulator's pass 1 of the next step (computed once).
        for i in 0..2 {
            self.sole_pose[i] = self.sim.frame_pose(self.soles[i]).map_err(|e| Fault::new(e.to_string()))?;
        }
        let body = self.body_truth();
        let feet = self.foot_wrenches();
        let (cog, cog_vel) = self.sim.com_and_velocity().map_err(|e| Fault::new(e.to_string()))?;
        let q = self.sim.configuration();
        let mut joints = JointVector::zeros();
        let mut theta = JointVector::zeros();
        let mut theta_dot = JointVector::zeros();
        for k in 0..joints.len() {
            joints[k] = q.joints[k];
        }
        let body_on_ground = self.sim.contacts().iter().any(|c| c.active && c.kind == super::ContactKind::Body);
        if self.released
            && (body_on_ground
                || cog.z < self.params.fall.min_cog_height_m
                || body.inclination_rad.x.abs() > self.params.fall.max_inclination_rad
                || body.inclination_rad.y.abs() > self.params.fall.max_inclination_rad)
        {
            self.fallen = true;
        }
        // Sensors (they run before the release too: the robot hangs still, unloaded).
        let mut normal = [0.0; SOLE_ELEMENTS];
        for (k, &i) in self.sole_elements.iter().enumerate() {
            let c = &self.sim.contacts()[i];
            normal[k] = if c.active { c.force.z.max(0.0) } else { 0.0 };
        }
        let rng = cx.rng();
        let imu = self.sensors.imu.update(
            rng,
            &ImuTruth {
                rotation: body.rotation,
                angular_velocity_rad_per_s: body.angular_velocity_rad_per_s,
                specific_force_m_per_s2: body.rotation * body.specific_force_m_per_s2,
                vertical_foot_force_n: feet.force_n[0].z + feet.force_n[1].z,
            },
        );
        let mut measured = FootWrenches::default();
        for i in 0..2 {
            // The FTS measures in its own (sole) frame; its reading is rotated back with the
            // foot orientation into the scenario frame (`start_yaw_rad`).
            let r = self.sole_pose[i].rotation.to_rotation_matrix().into_inner();
            let m = self.sensors.fts[i].update(rng, &Wrench::new(r.transpose() * feet.force_n[i], r.transpose() * feet.torque_nm[i]));
            let r_s = match &self.world_to_scenario {
                Some(t) => t * r,
                None => r,
            };
            measured.force_n[i] = r_s * m.wrench.force_n;
            measured.torque_nm[i] = r_s * m.wrench.torque_nm;
        }
        let elements = self.sensors.switches.update(&normal);
        let half = SOLE_ELEMENTS / 2;
        let switch = [elements[..half].iter().any(|&c| c), elements[half..].iter().any(|&c| c)];
        for k in 0..theta.len() {
            let e = self.sensors.encoders[k].update(joints[k]);
            theta[k] = e.motor_angle_rad;
            theta_dot[k] = e.motor_velocity_rad_per_s;
        }
        let q = self.sim.configuration();
        let qq = q.base_orientation.quaternion().coords;
        cx.set(&self.o_incl, imu.inclination_rad);
        cx.set(&self.o_incl_rate, imu.inclination_rate_rad_per_s);
        cx.set(&self.o_gyro, imu.angular_velocity_rad_per_s);
        cx.set(&self.o_acc, imu.acceleration_m_per_s2);
        cx.set(&self.o_feet, measured);
        cx.set(&self.o_fz, [measured.force_n[0].z, measured.force_n[1].z]);
        cx.set(&self.o_switch, switch);
        cx.set(&self.o_elements, elements);
        cx.set(&self.o_theta, theta);
        cx.set(&self.o_theta_dot, theta_dot);
        cx.set(&self.t_incl, body.inclination_rad);
        cx.set(&self.t_incl_rate, body.inclination_rate_rad_per_s);
        cx.set(&self.t_cog, cog);
        cx.set(&self.t_cog_vel, cog_vel);
        cx.set(&self.t_feet, feet);
        cx.set(&self.t_base_p, q.base_position);
        cx.set(&self.t_base_q, Vector4::new(qq.x, qq.y, qq.z, qq.w));
        cx.set(&self.t_q, joints);
        cx.set(&self.t_fallen, self.fallen);
        cx.set(&self.t_push, push);
        cx.set(&self.o_fault, fault);
        Ok(())
    }

    fn reset(&mut self) {
        self.sim.clone_from(&self.sim0);
        self.next_push = 0;
        self.push_point = None;
        self.sensors.reset();
        self.released = false;
        self.fallen = false;
    }
}
