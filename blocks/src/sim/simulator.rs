//! The simulated robot: state `(q, ν)`, servo targets, contact points, terrain, external
//! forces, and the step.
//!
//! One step of length `h` (semi-implicit Euler, thesis-rate 1 kHz by default):
//!
//! 1. ABA pass 1 at `(q, ν)` ([`Aba::prepare`]).
//! 2. Contacts: penetration along the terrain normal ([`Terrain::penetration`]), then
//!    `F = F0 − Λ a_p` per active point ([`crate::sim::contact`]); points above the terrain
//!    cost one terrain query and no velocity evaluation.
//! 3. Servos: `τ_0`, implicit diagonal `I_m + h D + h² K` ([`crate::sim::servo`]); joint end
//!    stops beyond the URDF position limits, implicit in the same way.
//! 4. ABA passes 2–3 with the external forces ([`Simulator::set_external_force`]); re-solve
//!    (at most [`MAX_ROUNDS`] rounds) if a servo exceeds its torque limit, a contact would
//!    pull, or an end stop would pull.
//! 5. `ν ← ν + h ν̇`, `q ← q ⊕ h ν` (base: `p += R v_b h`, `R ← R exp(h ω_b)`, quaternion
//!    re-normalised; [`Configuration::integrate`]).
//!
//! All buffers are allocated in [`Simulator::new`]; [`Simulator::step`] does not allocate.
//! A non-finite acceleration or velocity is rejected with [`SimError::NonFinite`] before the
//! state is touched; a non-finite configuration after integration is reported the same way.

use super::SimError;
use super::aba::Aba;
use super::contact::{ContactKind, ContactParams, ContactPoint, ContactSpec};
use super::servo::{LIMIT_DAMPING_NMS_PER_RAD, LIMIT_STIFFNESS_NM_PER_RAD, ServoParams};
use super::terrain::Terrain;
use crate::model::{Configuration, FrameId, Model};
use nalgebra::{DVector, Isometry3, Matrix3, Vector3};

/// Maximal number of ABA solves per step (saturation / unilateral release rounds).
pub const MAX_ROUNDS: usize = 6;

/// The default LOLA sole contact points: the six sole corners of each foot (heel, ball at the
/// toe joint line, toe tip; lateral and medial) — frames of `graphs/robots/lola.urdf`.
pub const LOLA_CONTACT_FRAMES: [&str; 12] = [
    "l_sole_heel_out",
    "l_sole_heel_in",
    "l_sole_ball_out",
    "l_sole_ball_in",
    "l_sole_toe_out",
    "l_sole_toe_in",
    "r_sole_heel_out",
    "r_sole_heel_in",
    "r_sole_ball_out",
    "r_sole_ball_in",
    "r_sole_toe_out",
    "r_sole_toe_in",
];

/// LOLA body contact points `(frame, offset in the frame [m])` so that a fall ends lying on
/// the floor, placed on the link boxes of `graphs/robots/lola.urdf` (all link frames are
/// parallel to the world in the zero pose, x forward, z up):
///
/// - knees: the front of the knee joint (`*_shank` origin), 6 cm forward (thigh box 0.12 m);
/// - elbows: the elbow joints (`*_forearm` origins); hands: `*_hand`;
/// - trunk (`upper_body`, box 0.25 × 0.36 × 0.4 m centred at (−0.03, 0, 0.2)): front and back
///   faces at shoulder and belly height, both sides at shoulder height (0.15–0.3 m from the
///   origin);
/// - pelvis (box 0.2 × 0.3 × 0.14 m centred 9 cm below its origin): front, back;
/// - head: `head_top`, and the back of the head.
pub const LOLA_BODY_CONTACTS: [(&str, [f64; 3]); 18] = [
    ("l_shank", [0.06, 0.0, 0.0]),
    ("r_shank", [0.06, 0.0, 0.0]),
    ("l_forearm", [0.0, 0.0, 0.0]),
    ("r_forearm", [0.0, 0.0, 0.0]),
    ("l_hand", [0.0, 0.0, 0.0]),
    ("r_hand", [0.0, 0.0, 0.0]),
    ("upper_body", [0.095, 0.0, 0.3]),
    ("upper_body", [0.095, 0.0, 0.1]),
    ("upper_body", [-0.155, 0.0, 0.3]),
    ("upper_body", [-0.155, 0.0, 0.1]),
    ("upper_body", [-0.03, 0.18, 0.3]),
    ("upper_body", [-0.03, -0.18, 0.3]),
    ("pelvis", [0.1, 0.0, -0.09]),
    ("pelvis", [-0.1, 0.0, -0.09]),
    ("pelvis", [0.0, 0.15, -0.09]),
    ("pelvis", [0.0, -0.15, -0.09]),
    ("head_top", [0.0, 0.0, 0.0]),
    ("head", [-0.05, 0.0, 0.1]),
];

/// The LOLA contact set: [`LOLA_CONTACT_FRAMES`] as sole points, [`LOLA_BODY_CONTACTS`] as
/// body points.
pub fn lola_contacts() -> Vec<ContactSpec> {
    LOLA_CONTACT_FRAMES
        .iter()
        .map(|f| ContactSpec::sole(f))
        .chain(LOLA_BODY_CONTACTS.iter().map(|(f, o)| ContactSpec::body(f, *o)))
        .collect()
}

/// Simulation parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct SimParams {
    /// Step `h` \[s\].
    pub step_s: f64,
    /// Gravity (world) \[m/s²\].
    pub gravity: Vector3<f64>,
    /// Contact law.
    pub contact: ContactParams,
    /// Factor on every body's mass and inertia of the *simulated* robot only (the model error
    /// `Δm` of section 5.5.2: 1.05 for +5 %); the controller's model is not touched.
    pub mass_scale: f64,
    /// Joint end stops at the URDF position limits ([`crate::sim::servo`], "Joint limits");
    /// on by default. Off only for idealised checks (e.g. energy conservation of a passive
    /// robot whose joints would otherwise hit the dissipative stops).
    pub end_stops: bool,
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            step_s: 1e-3,
            gravity: Vector3::new(0.0, 0.0, -crate::model::GRAVITY),
            contact: ContactParams::default(),
            mass_scale: 1.0,
            end_stops: true,
        }
    }
}

/// Servo or end-stop state of a joint during one step.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Sat {
    Free,
    Upper,
    Lower,
}

/// The simulated robot.
#[derive(Clone, Debug)]
pub struct Simulator {
    model: Model,
    params: SimParams,
    servo: ServoParams,
    aba: Aba,
    contacts: Vec<ContactPoint>,
    terrain: Terrain,
    /// Per body: external force `(point in body coordinates, world force)`.
    external: Vec<Option<(Vector3<f64>, Vector3<f64>)>>,
    /// Configuration `q`.
    q: Configuration,
    /// Generalized velocity `ν`.
    nu: DVector<f64>,
    nudot: DVector<f64>,
    tau: DVector<f64>,
    tau0: Vec<f64>,
    implicit: Vec<f64>,
    extra: Vec<f64>,
    sat: Vec<Sat>,
    lim: Vec<Sat>,
    lim_tau0: Vec<f64>,
    lim_implicit: Vec<f64>,
    tau_applied: DVector<f64>,
    tau_limit: DVector<f64>,
    q_d: DVector<f64>,
    qd_ff: DVector<f64>,
    tau_ff: DVector<f64>,
    servo_enabled: bool,
    time_s: f64,
    /// ABA pass 1 holds the current state `(q, ν)` (set by [`Simulator::bodies`] and the
    /// step's own pass 1, cleared whenever `q` or `ν` change), so that the pass 1 that a
    /// reader of the body poses triggers after a step is the next step's pass 1.
    prepared: bool,
}

impl Simulator {
    /// A simulator for `model` in the zero configuration at rest, placed on the flat floor
    /// ([`Simulator::place_on_floor`]), servos on holding zero, sole contact points at the
    /// named frames' origins.
    pub fn new(model: Model, params: SimParams, servo: ServoParams, contact_frames: &[&str]) -> Result<Self, SimError> {
        let specs: Vec<ContactSpec> = contact_frames.iter().map(|f| ContactSpec::sole(f)).collect();
        Self::with_contacts(model, params, servo, &specs)
    }

    /// As [`Simulator::new`] with general contact points (sole and body points at offsets in
    /// their frames).
    pub fn with_contacts(model: Model, params: SimParams, servo: ServoParams, contacts: &[ContactSpec]) -> Result<Self, SimError> {
        servo.check(&model)?;
        if !(params.step_s > 0.0 && params.step_s.is_finite()) {
            return Err(SimError::InvalidParameter { what: "step_s".into(), problem: format!("must be > 0, found {}", params.step_s) });
        }
        if !(params.mass_scale > 0.0 && params.mass_scale.is_finite()) {
            return Err(SimError::InvalidParameter {
                what: "mass_scale".into(),
                problem: format!("must be finite and > 0, found {}", params.mass_scale),
            });
        }
        if !params.gravity.iter().all(|g| g.is_finite()) {
            return Err(SimError::InvalidParameter {
                what: "gravity".into(),
                problem: format!("must be finite, found {:?}", params.gravity),
            });
        }
        let c = &params.contact;
        for (what, v) in [
            ("contact stiffness_n_per_m", c.stiffness_n_per_m),
            ("contact damping_ns_per_m", c.damping_ns_per_m),
            ("contact friction", c.friction),
            ("contact slip_velocity_m_per_s", c.slip_velocity_m_per_s),
            ("contact tangential_stiffness_n_per_m", c.tangential_stiffness_n_per_m),
            ("contact tangential_damping_ns_per_m", c.tangential_damping_ns_per_m),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(SimError::InvalidParameter { what: what.into(), problem: format!("must be finite and >= 0, found {v}") });
            }
        }
        if c.slip_velocity_m_per_s <= 0.0 {
            return Err(SimError::InvalidParameter { what: "contact slip_velocity_m_per_s".into(), problem: "must be > 0".into() });
        }
        if c.tangential_stiffness_n_per_m <= 0.0 {
            return Err(SimError::InvalidParameter { what: "contact tangential_stiffness_n_per_m".into(), problem: "must be > 0".into() });
        }
        let mut points = Vec::with_capacity(contacts.len());
        for spec in contacts {
            if !spec.offset_m.iter().all(|x| x.is_finite()) {
                return Err(SimError::InvalidParameter {
                    what: format!("contact offset_m at `{}`", spec.frame),
                    problem: format!("must be finite, found {:?}", spec.offset_m),
                });
            }
            let id = model.frame_id(&spec.frame)?;
            let f = model.frame(id);
            let r = f.placement * nalgebra::Point3::from(Vector3::from(spec.offset_m));
            points.push(ContactPoint::new(id, &spec.frame, spec.kind, f.body.index(), r.coords));
        }
        let n = model.n_joints();
        let nv = model.nv();
        let nb = model.bodies().len();
        let mut aba = Aba::new(&model);
        aba.gravity = params.gravity;
        aba.mass_scale = params.mass_scale;
        let mut sim = Self {
            q: Configuration::zero(&model),
            aba,
            contacts: points,
            terrain: Terrain::flat(),
            external: vec![None; nb],
            nu: DVector::zeros(nv),
            nudot: DVector::zeros(nv),
            tau: DVector::zeros(nv),
            tau0: vec![0.0; n],
            implicit: vec![0.0; n],
            extra: vec![0.0; n],
            sat: vec![Sat::Free; n],
            lim: vec![Sat::Free; n],
            lim_tau0: vec![0.0; n],
            lim_implicit: vec![0.0; n],
            tau_applied: DVector::zeros(n),
            tau_limit: DVector::zeros(n),
            q_d: DVector::zeros(n),
            qd_ff: DVector::zeros(n),
            tau_ff: DVector::zeros(n),
            servo_enabled: true,
            time_s: 0.0,
            prepared: false,
            model,
            params,
            servo,
        };
        sim.place_on_floor()?;
        Ok(sim)
    }

    /// Shifts the base vertically so that the lowest contact point touches the terrain's top
    /// surface ([`Terrain::surface`]) (no-op without contact points); resets the contact
    /// anchors. [`Simulator::new`] does this for the zero configuration on the flat floor
    /// (for LOLA: standing straight, base 1.1 m above the soles).
    pub fn place_on_floor(&mut self) -> Result<(), SimError> {
        self.ensure_prepared()?;
        let mut lowest = f64::INFINITY;
        for c in &self.contacts {
            let p = self.aba.point_position(c.body, &c.r_body)?;
            lowest = lowest.min(p.z - self.terrain.surface(p.x, p.y).0);
        }
        if lowest.is_finite() {
            self.q.base_position.z -= lowest;
            self.prepared = false;
        }
        self.release_contacts();
        Ok(())
    }

    fn release_contacts(&mut self) {
        for c in self.contacts.iter_mut() {
            c.release();
            c.force = Vector3::zeros();
        }
    }

    /// The LOLA defaults: [`SimParams::default`], [`ServoParams::lola`], [`lola_contacts`]
    /// (sole and body points).
    pub fn lola(model: Model) -> Result<Self, SimError> {
        Self::lola_with(model, SimParams::default())
    }

    /// [`Simulator::lola`] with other simulation parameters.
    pub fn lola_with(model: Model, params: SimParams) -> Result<Self, SimError> {
        let servo = ServoParams::lola(&model);
        Self::with_contacts(model, params, servo, &lola_contacts())
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The parameters.
    pub fn params(&self) -> &SimParams {
        &self.params
    }

    /// The servo parameters.
    pub fn servo_params(&self) -> &ServoParams {
        &self.servo
    }

    /// The terrain.
    pub fn terrain(&self) -> &Terrain {
        &self.terrain
    }

    /// Replaces the terrain (checked). Does not move the robot: call
    /// [`Simulator::place_on_floor`] to put it onto the new surface.
    pub fn set_terrain(&mut self, terrain: Terrain) -> Result<(), SimError> {
        terrain.check()?;
        self.terrain = terrain;
        self.release_contacts();
        Ok(())
    }

    /// Simulated time \[s\].
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Configuration `q`.
    pub fn configuration(&self) -> &Configuration {
        &self.q
    }

    /// Generalized velocity `ν`.
    pub fn velocity(&self) -> &DVector<f64> {
        &self.nu
    }

    /// Generalized acceleration `ν̇` of the last step.
    pub fn acceleration(&self) -> &DVector<f64> {
        &self.nudot
    }

    /// Servo torques applied in the last step \[N m\] (without the end stops).
    pub fn joint_torques(&self) -> &DVector<f64> {
        &self.tau_applied
    }

    /// End-stop torques of the last step \[N m\] (zero inside the position limits).
    pub fn limit_torques(&self) -> &DVector<f64> {
        &self.tau_limit
    }

    /// Contact points with their forces of the last step.
    pub fn contacts(&self) -> &[ContactPoint] {
        &self.contacts
    }

    /// Sets the state (checked, no allocation). The contact anchors are reset (a jump of the
    /// state is a new touch-down).
    pub fn set_state(&mut self, q: &Configuration, nu: &DVector<f64>) -> Result<(), SimError> {
        q.check(&self.model)?;
        if nu.len() != self.model.nv() {
            return Err(SimError::Dimension { what: "generalized velocity", expected: self.model.nv(), found: nu.len() });
        }
        if !nu.iter().all(|x| x.is_finite()) || !q.joints.iter().all(|x| x.is_finite()) || !q.base_position.iter().all(|x| x.is_finite()) {
            return Err(SimError::NonFinite { what: "state given to set_state", time_s: self.time_s });
        }
        self.q.base_position = q.base_position;
        self.q.base_orientation = q.base_orientation;
        self.q.joints.copy_from(&q.joints);
        self.nu.copy_from(nu);
        self.prepared = false;
        self.release_contacts();
        Ok(())
    }

    /// Servo targets: position `q_d`, feedforward velocity `q̇_ff` (the velocity command's
    /// feedforward, plain feedforward is `q̇_ff = q̇_d`; see [`crate::sim::servo`]) and torque
    /// feedforward `τ_ff` (joint order).
    pub fn set_servo_targets(&mut self, q_d: &DVector<f64>, qd_ff: &DVector<f64>, tau_ff: &DVector<f64>) -> Result<(), SimError> {
        let n = self.model.n_joints();
        for (what, v) in [("servo target q_d", q_d), ("servo feedforward velocity q̇_ff", qd_ff), ("servo torque feedforward", tau_ff)] {
            if v.len() != n {
                return Err(SimError::Dimension { what, expected: n, found: v.len() });
            }
            if !v.iter().all(|x| x.is_finite()) {
                return Err(SimError::NonFinite { what, time_s: self.time_s });
            }
        }
        self.q_d.copy_from(q_d);
        self.qd_ff.copy_from(qd_ff);
        self.tau_ff.copy_from(tau_ff);
        Ok(())
    }

    /// Switches all servos on or off (off: zero torque; the motor inertia and the end stops
    /// stay).
    pub fn set_servo_enabled(&mut self, on: bool) {
        self.servo_enabled = on;
    }

    /// Applies the world force `force_n` at the point `offset_m` (coordinates of URDF frame
    /// `frame`, relative to its origin) from the next step on until changed or cleared (a push
    /// on the trunk: `frame = "upper_body"`). Replaces an earlier force on the same body.
    pub fn set_external_force(&mut self, frame: &str, offset_m: &Vector3<f64>, force_n: &Vector3<f64>) -> Result<(), SimError> {
        let id = self.model.frame_id(frame)?;
        let f = self.model.frame(id);
        let r = f.placement * nalgebra::Point3::from(*offset_m);
        self.set_external_force_on_body(f.body.index(), &r.coords, force_n)
    }

    /// Applies the world force `force_n` at the point `r_body` (body coordinates) of body
    /// `body` (index in [`Model::bodies`]) from the next step on; a zero force clears it.
    pub fn set_external_force_on_body(&mut self, body: usize, r_body: &Vector3<f64>, force_n: &Vector3<f64>) -> Result<(), SimError> {
        if body >= self.external.len() {
            return Err(SimError::Dimension { what: "body index (bodies of the model)", expected: self.external.len(), found: body });
        }
        if !r_body.iter().chain(force_n.iter()).all(|x| x.is_finite()) {
            return Err(SimError::NonFinite { what: "external force", time_s: self.time_s });
        }
        self.external[body] = if force_n.iter().all(|x| *x == 0.0) { None } else { Some((*r_body, *force_n)) };
        Ok(())
    }

    /// The external force on body `body`: `(point in body coordinates, world force)`, if any.
    pub fn external_force(&self, body: usize) -> Option<(Vector3<f64>, Vector3<f64>)> {
        self.external.get(body).copied().flatten()
    }

    /// Removes all external forces.
    pub fn clear_external_forces(&mut self) {
        self.external.iter_mut().for_each(|e| *e = None);
    }

    /// Mechanical energy: rigid-body kinetic energy + rotor kinetic energy `½ Σ I_m q̇²` +
    /// gravitational potential (at the state after the last step's integration; computed by an
    /// extra ABA pass 1). Contact springs and servo springs are not included.
    pub fn mechanical_energy(&mut self) -> Result<f64, SimError> {
        self.ensure_prepared()?;
        let rotor: f64 = (0..self.model.n_joints()).map(|k| 0.5 * self.servo.motor_inertia_kgm2[k] * self.nu[6 + k].powi(2)).sum();
        Ok(self.aba.kinetic_energy() + rotor + self.aba.potential_energy(&self.model))
    }

    /// World spatial momentum `(L about the origin, P)` of the rigid bodies at the current state.
    pub fn world_momentum(&mut self) -> Result<(Vector3<f64>, Vector3<f64>), SimError> {
        self.ensure_prepared()?;
        Ok(self.aba.world_momentum())
    }

    /// Sum of the contact forces of the last step (world) \[N\].
    pub fn total_contact_force(&self) -> Vector3<f64> {
        self.contacts.iter().fold(Vector3::zeros(), |a, c| a + c.force)
    }

    /// Sum of the contact forces of the last step on the points of one kind (world) \[N\].
    pub fn contact_force_of(&self, kind: ContactKind) -> Vector3<f64> {
        self.contacts.iter().filter(|c| c.kind == kind).fold(Vector3::zeros(), |a, c| a + c.force)
    }

    /// ABA pass 1 at the current state unless it is there already (it depends on `q` and `ν`
    /// only: the model, gravity and mass scale do not change after construction).
    fn ensure_prepared(&mut self) -> Result<(), SimError> {
        if !self.prepared {
            self.aba.prepare(&self.model, &self.q, &self.nu)?;
            self.prepared = true;
        }
        Ok(())
    }

    /// Body poses and velocities at the current state (ABA pass 1: [`Aba::body_rotation`],
    /// [`Aba::body_position`], [`Aba::body_velocity`], [`Aba::frame_pose`], point positions
    /// and velocities). Computed at most once per state: the next [`Simulator::step`] starts
    /// from this pass 1 instead of repeating it, so reading the bodies after a step costs no
    /// extra forward kinematics.
    pub fn bodies(&mut self) -> Result<&Aba, SimError> {
        self.ensure_prepared()?;
        Ok(&self.aba)
    }

    /// World pose of frame `f` at the current state ([`Aba::frame_pose`] on the pass 1 of
    /// [`Simulator::bodies`]).
    pub fn frame_pose(&mut self, f: FrameId) -> Result<Isometry3<f64>, SimError> {
        self.ensure_prepared()?;
        self.aba.frame_pose(&self.model, f)
    }

    /// Centre of gravity and its velocity (world) at the current state, from the same pass 1
    /// as [`Simulator::bodies`] ([`Aba::com_and_velocity`]: the model's masses, i.e. without
    /// [`SimParams::mass_scale`], which does not move the CoG).
    pub fn com_and_velocity(&mut self) -> Result<(Vector3<f64>, Vector3<f64>), SimError> {
        self.ensure_prepared()?;
        Ok(self.aba.com_and_velocity(&self.model))
    }

    /// Advances the state by one step `h` (module doc).
    pub fn step(&mut self) -> Result<(), SimError> {
        let h = self.params.step_s;
        let n = self.model.n_joints();
        self.ensure_prepared()?;
        // Contacts.
        for c in self.contacts.iter_mut() {
            let p = self.aba.point_position(c.body, &c.r_body)?;
            let (depth, normal) = self.terrain.penetration(&p);
            if depth <= 0.0 {
                c.release();
                c.position = p;
                c.depth = depth;
                c.normal = normal;
                continue;
            }
            let v = self.aba.point_velocity(c.body, &c.r_body)?;
            c.evaluate(&self.params.contact, &p, &v, h, depth, &normal);
        }
        // Servos and end stops.
        for k in 0..n {
            let (q, qd) = (self.q.joints[k], self.nu[6 + k]);
            if self.servo_enabled {
                let (kp, kd, kff) =
                    (self.servo.stiffness_nm_per_rad[k], self.servo.damping_nms_per_rad[k], self.servo.feedforward_nms_per_rad[k]);
                // The joint's top speed v_max limits the joint: under a clamped command v_c the
                // joint settles where D_ff v_c = D q̇, so the command is clamped at
                // v_max D / D_ff (servo module doc, "Velocity limit").
                let vmax = self.servo.velocity_limit_rad_per_s[k] * (kd / kff).max(1.0);
                let mut clamp = None;
                if kff > 0.0 && vmax.is_finite() {
                    let v_cmd = self.qd_ff[k] + (kp / kff) * (self.q_d[k] - q - h * qd);
                    if v_cmd > vmax {
                        clamp = Some(vmax);
                    } else if v_cmd < -vmax {
                        clamp = Some(-vmax);
                    }
                }
                match clamp {
                    Some(vc) => {
                        self.tau0[k] = kff * vc - kd * qd + self.tau_ff[k];
                        self.implicit[k] = h * kd;
                    }
                    None => {
                        self.tau0[k] = kp * (self.q_d[k] - q - h * qd) + kff * self.qd_ff[k] - kd * qd + self.tau_ff[k];
                        self.implicit[k] = h * kd + h * h * kp;
                    }
                }
                let lim = self.servo.effort_limit_nm[k];
                self.sat[k] = if self.tau0[k] > lim {
                    Sat::Upper
                } else if self.tau0[k] < -lim {
                    Sat::Lower
                } else {
                    Sat::Free
                };
            } else {
                self.tau0[k] = 0.0;
                self.implicit[k] = 0.0;
                self.sat[k] = Sat::Free;
            }
            let limits = &self.model.joints()[k].limits;
            let q_next = q + h * qd;
            let (kl, dl) = (LIMIT_STIFFNESS_NM_PER_RAD, LIMIT_DAMPING_NMS_PER_RAD);
            (self.lim[k], self.lim_tau0[k], self.lim_implicit[k]) = if !self.params.end_stops {
                (Sat::Free, 0.0, 0.0)
            } else if q_next > limits.upper {
                (Sat::Upper, kl * (limits.upper - q_next) - dl * qd, h * dl + h * h * kl)
            } else if q_next < limits.lower {
                (Sat::Lower, kl * (limits.lower - q_next) - dl * qd, h * dl + h * h * kl)
            } else {
                (Sat::Free, 0.0, 0.0)
            };
        }
        for r in 0..6 {
            self.tau[r] = 0.0;
        }
        for _round in 0..MAX_ROUNDS {
            for k in 0..n {
                let lim = self.servo.effort_limit_nm[k];
                let (t, c) = match self.sat[k] {
                    Sat::Free => (self.tau0[k], self.implicit[k]),
                    Sat::Upper => (lim, 0.0),
                    Sat::Lower => (-lim, 0.0),
                };
                let (tl, cl) = if self.lim[k] == Sat::Free { (0.0, 0.0) } else { (self.lim_tau0[k], self.lim_implicit[k]) };
                self.tau[6 + k] = t + tl;
                self.extra[k] = self.servo.motor_inertia_kgm2[k] + c + cl;
            }
            self.aba.reset_local();
            for c in self.contacts.iter().filter(|c| c.active) {
                self.aba.add_point_implicit(c.body, &c.r_body, &c.f0, &c.lambda)?;
            }
            for (b, e) in self.external.iter().enumerate() {
                if let Some((r, f)) = e {
                    self.aba.add_point_implicit(b, r, f, &Matrix3::zeros())?;
                }
            }
            self.aba.solve(&self.model, &self.tau, &self.extra, &mut self.nudot)?;
            let mut changed = false;
            for k in 0..n {
                let qdd = self.nudot[6 + k];
                if self.sat[k] == Sat::Free && self.implicit[k] > 0.0 {
                    let t = self.tau0[k] - self.implicit[k] * qdd;
                    let lim = self.servo.effort_limit_nm[k];
                    if t > lim {
                        self.sat[k] = Sat::Upper;
                        changed = true;
                    } else if t < -lim {
                        self.sat[k] = Sat::Lower;
                        changed = true;
                    }
                }
                let tl = self.lim_tau0[k] - self.lim_implicit[k] * qdd;
                let pulls = match self.lim[k] {
                    Sat::Upper => tl > 0.0,
                    Sat::Lower => tl < 0.0,
                    Sat::Free => false,
                };
                if pulls {
                    self.lim[k] = Sat::Free;
                    changed = true;
                }
            }
            for c in self.contacts.iter_mut().filter(|c| c.active) {
                let a = self.aba.point_acceleration(c.body, &c.r_body)?;
                let f = c.f0 - c.lambda * a;
                if f.dot(&c.normal) < 0.0 {
                    c.release();
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        // After MAX_ROUNDS the last solve is used: its dynamics are consistent, only a limit
        // may be exceeded by the implicit part for this one step.
        // Record applied torques and contact forces.
        for k in 0..n {
            let qdd = self.nudot[6 + k];
            self.tau_applied[k] = match self.sat[k] {
                Sat::Free => self.tau0[k] - self.implicit[k] * qdd,
                Sat::Upper => self.servo.effort_limit_nm[k],
                Sat::Lower => -self.servo.effort_limit_nm[k],
            };
            self.tau_limit[k] = if self.lim[k] == Sat::Free { 0.0 } else { self.lim_tau0[k] - self.lim_implicit[k] * qdd };
        }
        for c in self.contacts.iter_mut() {
            c.force = if c.active {
                let a = self.aba.point_acceleration(c.body, &c.r_body)?;
                c.f0 - c.lambda * a
            } else {
                Vector3::zeros()
            };
        }
        if !self.nudot.iter().all(|x| x.is_finite()) {
            return Err(SimError::NonFinite { what: "generalized acceleration", time_s: self.time_s });
        }
        // Semi-implicit Euler.
        let nu_ok = self.nu.iter().zip(self.nudot.iter()).all(|(v, a)| (v + h * a).is_finite());
        if !nu_ok {
            return Err(SimError::NonFinite { what: "generalized velocity", time_s: self.time_s });
        }
        self.prepared = false;
        self.nu.axpy(h, &self.nudot, 1.0);
        self.q.integrate(&self.nu, h)?;
        if !self.q.base_position.iter().all(|x| x.is_finite())
            || !self.q.base_orientation.coords.iter().all(|x| x.is_finite())
            || !self.q.joints.iter().all(|x| x.is_finite())
        {
            return Err(SimError::NonFinite { what: "configuration", time_s: self.time_s });
        }
        self.time_s += h;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::local::ik::{IkParams, InverseKinematics};
    use crate::model::test_util::lola;

    /// Worst relative differences of one step of `fast` against the dense reference ABA from
    /// the same state: `(ν̇, contact forces, joint torques)`, and whether the contact sets agree.
    fn step_against_reference(fast: &mut Simulator) -> (f64, f64, f64) {
        let mut dense = fast.clone();
        dense.aba.dense_reference = true;
        dense.prepared = false;
        fast.step().unwrap();
        dense.step().unwrap();
        let rel = |a: &DVector<f64>, b: &DVector<f64>| (a - b).norm() / b.norm().max(1.0);
        let mut df: f64 = 0.0;
        let mut fsum: f64 = 0.0;
        for (a, b) in fast.contacts().iter().zip(dense.contacts()) {
            assert_eq!((a.active, a.sliding), (b.active, b.sliding), "contact {} changed state", a.name);
            df += (a.force - b.force).norm();
            fsum += b.force.norm();
        }
        (rel(fast.acceleration(), dense.acceleration()), df / fsum.max(1.0), rel(fast.joint_torques(), dense.joint_torques()))
    }

    /// One second of closed-loop simulation from the tests' standing fixture (the IK's comfort
    /// pose of `blocks/tests/sim_block.rs`, set down on the floor): ankle servo targets fed back
    /// from the upper-body inclination, a hip-roll weight shift, a 60 N push on the trunk at
    /// 0.3–0.6 s (soles unload, slide and touch down again); then one second of a fall with the
    /// servos off (body contacts on the floor). At every step the structured ABA (RBDA section
    /// 2.8) and the dense 6 × 6 reference start from the same state: ν̇, contact forces and
    /// joint torques agree to ≤ 1e-12 relative.
    #[test]
    fn structured_aba_matches_the_dense_reference_over_one_second_closed_loop() {
        let model = lola();
        let ik = InverseKinematics::new(model.clone(), &IkParams::default()).unwrap();
        let pose = ik.configuration().joints.clone();
        let mut sim = Simulator::lola(model.clone()).unwrap();
        let mut q = sim.configuration().clone();
        q.joints.copy_from(&pose);
        sim.set_state(&q, &DVector::zeros(model.nv())).unwrap();
        sim.place_on_floor().unwrap();
        let n = model.n_joints();
        let joint = |name: &str| model.joint_id(name).unwrap().index();
        let (la, ra, lr, rr) = (joint("l_ankle_flex"), joint("r_ankle_flex"), joint("l_hip_add"), joint("r_hip_add"));
        let (zero, mut q_d) = (DVector::zeros(n), pose.clone());
        let mut worst = (0.0_f64, 0.0_f64, 0.0_f64);
        let mut touched = (0usize, 0usize);
        for k in 0..2000 {
            let t = k as f64 * 1e-3;
            if k < 1000 {
                // Closed loop: ankle pitch against the trunk's pitch (rate), weight shift.
                let r = sim.configuration().base_orientation.to_rotation_matrix().into_inner();
                let pitch = r[(0, 2)];
                let rate = sim.velocity()[1];
                for j in [la, ra] {
                    q_d[j] = pose[j] + 0.8 * pitch + 0.05 * rate;
                }
                let shift = 0.04 * (std::f64::consts::TAU * 1.5 * t).sin();
                q_d[lr] = pose[lr] + shift;
                q_d[rr] = pose[rr] + shift;
                sim.set_servo_targets(&q_d, &zero, &zero).unwrap();
                let push = if (0.3..0.6).contains(&t) { Vector3::new(60.0, 25.0, 0.0) } else { Vector3::zeros() };
                sim.set_external_force("upper_body", &Vector3::new(0.0, 0.0, 0.3), &push).unwrap();
            } else if k == 1000 {
                sim.set_servo_enabled(false);
                sim.set_external_force("upper_body", &Vector3::new(0.0, 0.0, 0.3), &Vector3::new(0.0, 0.0, 0.0)).unwrap();
                let mut nu = sim.velocity().clone();
                nu[1] += 1.5; // tip it over forwards
                let q = sim.configuration().clone();
                sim.set_state(&q, &nu).unwrap();
            }
            let (a, f, tq) = step_against_reference(&mut sim);
            worst = (worst.0.max(a), worst.1.max(f), worst.2.max(tq));
            touched.0 += sim.contacts().iter().filter(|c| c.active && c.kind == ContactKind::Sole).count().min(1);
            touched.1 += sim.contacts().iter().filter(|c| c.active && c.kind == ContactKind::Body).count().min(1);
        }
        println!(
            "structured vs dense ABA over 2 x 1 s (closed loop, then a fall): worst relative difference ν̇ {:.3e}, contact forces {:.3e}, joint torques {:.3e}; steps with sole contact {}, with body contact {}",
            worst.0, worst.1, worst.2, touched.0, touched.1
        );
        assert!(touched.1 > 0, "the fall never reached the body contacts");
        assert!(worst.0 <= 1e-12 && worst.1 <= 1e-12 && worst.2 <= 1e-12, "{worst:?}");
    }
}
