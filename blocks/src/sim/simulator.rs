//! The simulated robot: state `(q, ν)`, servo targets, contact points, and the step.
//!
//! One step of length `h` (semi-implicit Euler, thesis-rate 1 kHz by default):
//!
//! 1. ABA pass 1 at `(q, ν)` ([`Aba::prepare`]).
//! 2. Contacts: `F = F0 − Λ a_p` per active point ([`crate::sim::contact`]).
//! 3. Servos: `τ_0`, implicit diagonal `I_m + h D + h² K` ([`crate::sim::servo`]).
//! 4. ABA passes 2–3; re-solve (at most [`MAX_ROUNDS`] rounds) if a servo exceeds its
//!    torque limit or a contact would pull.
//! 5. `ν ← ν + h ν̇`, `q ← q ⊕ h ν` (base: `p += R v_b h`, `R ← R exp(h ω_b)`, quaternion
//!    re-normalised; [`Configuration::integrate`]).
//!
//! All buffers are allocated in [`Simulator::new`]; [`Simulator::step`] does not allocate.
//! A non-finite acceleration or velocity is rejected with [`SimError::NonFinite`] before the
//! state is touched; a non-finite configuration after integration is reported the same way.

use super::SimError;
use super::aba::Aba;
use super::contact::{ContactParams, ContactPoint};
use super::servo::ServoParams;
use crate::model::{Configuration, Model};
use nalgebra::{DVector, Vector3};

/// Maximal number of ABA solves per step (saturation / unilateral release rounds).
pub const MAX_ROUNDS: usize = 6;

/// The default LOLA contact points: the six sole corners of each foot (heel, ball at the toe
/// joint line, toe tip; lateral and medial) — frames of `graphs/robots/lola.urdf`.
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

/// Simulation parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct SimParams {
    /// Step `h` \[s\].
    pub step_s: f64,
    /// Gravity (world) \[m/s²\].
    pub gravity: Vector3<f64>,
    /// Contact law.
    pub contact: ContactParams,
}

impl Default for SimParams {
    fn default() -> Self {
        Self { step_s: 1e-3, gravity: Vector3::new(0.0, 0.0, -crate::model::GRAVITY), contact: ContactParams::default() }
    }
}

/// Servo state of a joint during one step.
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
    tau_applied: DVector<f64>,
    q_d: DVector<f64>,
    qd_d: DVector<f64>,
    tau_ff: DVector<f64>,
    servo_enabled: bool,
    time_s: f64,
}

impl Simulator {
    /// A simulator for `model` in the zero configuration at rest, placed on the floor
    /// ([`Simulator::place_on_floor`]), servos on holding zero, contact points at the named
    /// frames.
    pub fn new(model: Model, params: SimParams, servo: ServoParams, contact_frames: &[&str]) -> Result<Self, SimError> {
        servo.check(&model)?;
        if !(params.step_s > 0.0 && params.step_s.is_finite()) {
            return Err(SimError::InvalidParameter { what: "step_s".into(), problem: format!("must be > 0, found {}", params.step_s) });
        }
        let c = &params.contact;
        for (what, v) in [
            ("contact stiffness_n_per_m", c.stiffness_n_per_m),
            ("contact damping_ns_per_m", c.damping_ns_per_m),
            ("contact friction", c.friction),
            ("contact slip_velocity_m_per_s", c.slip_velocity_m_per_s),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(SimError::InvalidParameter { what: what.into(), problem: format!("must be finite and >= 0, found {v}") });
            }
        }
        if c.slip_velocity_m_per_s <= 0.0 {
            return Err(SimError::InvalidParameter { what: "contact slip_velocity_m_per_s".into(), problem: "must be > 0".into() });
        }
        let mut contacts = Vec::with_capacity(contact_frames.len());
        for name in contact_frames {
            let id = model.frame_id(name)?;
            let f = model.frame(id);
            contacts.push(ContactPoint::new(id, name, f.body.index(), f.placement.translation.vector));
        }
        let n = model.n_joints();
        let nv = model.nv();
        let mut aba = Aba::new(&model);
        aba.gravity = params.gravity;
        let mut sim = Self {
            q: Configuration::zero(&model),
            aba,
            contacts,
            nu: DVector::zeros(nv),
            nudot: DVector::zeros(nv),
            tau: DVector::zeros(nv),
            tau0: vec![0.0; n],
            implicit: vec![0.0; n],
            extra: vec![0.0; n],
            sat: vec![Sat::Free; n],
            tau_applied: DVector::zeros(n),
            q_d: DVector::zeros(n),
            qd_d: DVector::zeros(n),
            tau_ff: DVector::zeros(n),
            servo_enabled: true,
            time_s: 0.0,
            model,
            params,
            servo,
        };
        sim.place_on_floor()?;
        Ok(sim)
    }

    /// Shifts the base vertically so that the lowest contact point touches the floor `z = 0`
    /// (no-op without contact points). [`Simulator::new`] does this for the zero configuration
    /// (for LOLA: standing straight, base 1.1 m above the soles).
    pub fn place_on_floor(&mut self) -> Result<(), SimError> {
        self.aba.prepare(&self.model, &self.q, &self.nu)?;
        let mut lowest = f64::INFINITY;
        for c in &self.contacts {
            lowest = lowest.min(self.aba.point_position(c.body, &c.r_body)?.z);
        }
        if lowest.is_finite() {
            self.q.base_position.z -= lowest;
        }
        Ok(())
    }

    /// The LOLA defaults: [`SimParams::default`], [`ServoParams::lola`], [`LOLA_CONTACT_FRAMES`].
    pub fn lola(model: Model) -> Result<Self, SimError> {
        let servo = ServoParams::lola(&model);
        Self::new(model, SimParams::default(), servo, &LOLA_CONTACT_FRAMES)
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The parameters.
    pub fn params(&self) -> &SimParams {
        &self.params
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

    /// Servo torques applied in the last step \[N m\].
    pub fn joint_torques(&self) -> &DVector<f64> {
        &self.tau_applied
    }

    /// Contact points with their forces of the last step.
    pub fn contacts(&self) -> &[ContactPoint] {
        &self.contacts
    }

    /// Sets the state (checked, no allocation).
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
        Ok(())
    }

    /// Servo targets `(q_d, q̇_d)` and torque feedforward `τ_ff` (joint order).
    pub fn set_servo_targets(&mut self, q_d: &DVector<f64>, qd_d: &DVector<f64>, tau_ff: &DVector<f64>) -> Result<(), SimError> {
        let n = self.model.n_joints();
        for (what, v) in [("servo target q_d", q_d), ("servo target q̇_d", qd_d), ("servo torque feedforward", tau_ff)] {
            if v.len() != n {
                return Err(SimError::Dimension { what, expected: n, found: v.len() });
            }
            if !v.iter().all(|x| x.is_finite()) {
                return Err(SimError::NonFinite { what, time_s: self.time_s });
            }
        }
        self.q_d.copy_from(q_d);
        self.qd_d.copy_from(qd_d);
        self.tau_ff.copy_from(tau_ff);
        Ok(())
    }

    /// Switches all servos on or off (off: zero torque; the motor inertia stays).
    pub fn set_servo_enabled(&mut self, on: bool) {
        self.servo_enabled = on;
    }

    /// Mechanical energy: rigid-body kinetic energy + rotor kinetic energy `½ Σ I_m q̇²` +
    /// gravitational potential (at the state after the last step's integration; computed by an
    /// extra ABA pass 1). Contact springs and servo springs are not included.
    pub fn mechanical_energy(&mut self) -> Result<f64, SimError> {
        self.aba.prepare(&self.model, &self.q, &self.nu)?;
        let rotor: f64 = (0..self.model.n_joints()).map(|k| 0.5 * self.servo.motor_inertia_kgm2[k] * self.nu[6 + k].powi(2)).sum();
        Ok(self.aba.kinetic_energy() + rotor + self.aba.potential_energy(&self.model))
    }

    /// World spatial momentum `(L about the origin, P)` of the rigid bodies at the current state.
    pub fn world_momentum(&mut self) -> Result<(Vector3<f64>, Vector3<f64>), SimError> {
        self.aba.prepare(&self.model, &self.q, &self.nu)?;
        Ok(self.aba.world_momentum())
    }

    /// Sum of the contact forces of the last step (world) \[N\].
    pub fn total_contact_force(&self) -> Vector3<f64> {
        self.contacts.iter().fold(Vector3::zeros(), |a, c| a + c.force)
    }

    /// Advances the state by one step `h` (module doc).
    pub fn step(&mut self) -> Result<(), SimError> {
        let h = self.params.step_s;
        let n = self.model.n_joints();
        self.aba.prepare(&self.model, &self.q, &self.nu)?;
        // Contacts.
        for c in self.contacts.iter_mut() {
            let p = self.aba.point_position(c.body, &c.r_body)?;
            let v = self.aba.point_velocity(c.body, &c.r_body)?;
            c.evaluate(&self.params.contact, &p, &v, h);
        }
        // Servos.
        for k in 0..n {
            if self.servo_enabled {
                let (kp, kd) = (self.servo.stiffness_nm_per_rad[k], self.servo.damping_nms_per_rad[k]);
                let (q, qd) = (self.q.joints[k], self.nu[6 + k]);
                self.tau0[k] = kp * (self.q_d[k] - q - h * qd) + kd * (self.qd_d[k] - qd) + self.tau_ff[k];
                self.implicit[k] = h * kd + h * h * kp;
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
                self.tau[6 + k] = t;
                self.extra[k] = self.servo.motor_inertia_kgm2[k] + c;
            }
            self.aba.reset_local();
            for c in self.contacts.iter().filter(|c| c.active) {
                self.aba.add_point_implicit(c.body, &c.r_body, &c.f0, &c.lambda)?;
            }
            self.aba.solve(&self.model, &self.tau, &self.extra, &mut self.nudot)?;
            let mut changed = false;
            for k in 0..n {
                if self.sat[k] == Sat::Free && self.implicit[k] > 0.0 {
                    let t = self.tau0[k] - self.implicit[k] * self.nudot[6 + k];
                    let lim = self.servo.effort_limit_nm[k];
                    if t > lim {
                        self.sat[k] = Sat::Upper;
                        changed = true;
                    } else if t < -lim {
                        self.sat[k] = Sat::Lower;
                        changed = true;
                    }
                }
            }
            for c in self.contacts.iter_mut().filter(|c| c.active) {
                let a = self.aba.point_acceleration(c.body, &c.r_body)?;
                let f = c.f0 - c.lambda * a;
                if f.z < 0.0 {
                    c.active = false;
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
            self.tau_applied[k] = match self.sat[k] {
                Sat::Free => self.tau0[k] - self.implicit[k] * self.nudot[6 + k],
                _ => self.tau[6 + k],
            };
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
