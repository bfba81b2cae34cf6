//! Decoder of an iVRU-style IMU in continuous CAN mode (layout: `graphs/can/ivru_imu.dbc`),
//! and the conversion of its roll/pitch/yaw to the thesis's inclinations.
//!
//! Messages (names are the contract with the DBC file; ids and scaling come from it):
//! `IMU_Info` (`Counter`, fault flags `Err*`), `IMU_Acc` (`Counter`, `AccX/Y/Z`), `IMU_Rate`
//! (`Counter`, `RateX/Y/Z`), `IMU_Rpy` (`Counter`, `Roll`, `Pitch`, `Yaw`).
//!
//! Inclinations (thesis eqs. (3.6)–(3.10), section 3.2.4: "orientation measurements from the
//! IMU (represented as roll-pitch-yaw) are converted"): with `R = Rz(ψ) Ry(θ) Rx(φ)` (world ←
//! body), `φx = asin(R_20) = −θ` and `φy = asin(R_21) = asin(cos θ sin φ)`; their rates are
//! `φ̇_j = Ṙ_2j / √(1 − R_2j²)` with `Ṙ = R [ω]×` and ω the body angular rate — the same
//! convention as the simulated robot's IMU outputs.

use super::dbc::{CanDatabase, DbcError};
use super::frame::CanFrame;
use super::monitor::{Accepted, CounterCheck, TrackedMessage};
use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};

/// The inclinations `[φx, φy]` of roll φ, pitch θ, yaw ψ (Z-Y-X, world ← body).
pub fn inclinations_from_rpy(rpy: &Vector3<f64>) -> Vector2<f64> {
    let r = Rotation3::from_euler_angles(rpy.x, rpy.y, rpy.z);
    let m = r.matrix();
    Vector2::new(m[(2, 0)].clamp(-1.0, 1.0).asin(), m[(2, 1)].clamp(-1.0, 1.0).asin())
}

/// `[φ̇x, φ̇y]` from the orientation and the body angular rate ω (rad/s); 0 where an
/// inclination is ±π/2 (the rate is undefined there).
pub fn inclination_rates(rpy: &Vector3<f64>, omega_body: &Vector3<f64>) -> Vector2<f64> {
    let r = Rotation3::from_euler_angles(rpy.x, rpy.y, rpy.z);
    let m: &Matrix3<f64> = r.matrix();
    let rdot = m * omega_body.cross_matrix();
    let rate = |j: usize| {
        let d = (1.0 - m[(2, j)] * m[(2, j)]).sqrt();
        if d > 1e-9 { rdot[(2, j)] / d } else { 0.0 }
    };
    Vector2::new(rate(0), rate(1))
}

/// The latest IMU values (held while messages are missing).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImuReading {
    /// Specific force in IMU axes, m/s².
    pub acceleration_m_per_s2: Vector3<f64>,
    /// Angular rate in IMU axes, rad/s.
    pub angular_velocity_rad_per_s: Vector3<f64>,
    /// Roll, pitch, yaw, rad.
    pub rpy_rad: Vector3<f64>,
    /// `[φx, φy]`, rad.
    pub inclination_rad: Vector2<f64>,
    /// `[φ̇x, φ̇y]`, rad/s.
    pub inclination_rate_rad_per_s: Vector2<f64>,
    /// Bit `i` set: the `i`-th `Err*` flag of `IMU_Info` (DBC order) is set.
    pub status: u32,
}

/// Counters of everything that went wrong (cumulative since start or reset).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ErrorCounts {
    /// Counter gap events over all messages.
    pub gaps: u64,
    /// Repeated counters.
    pub duplicates: u64,
    /// Frames with a known id that did not decode (too short).
    pub invalid: u64,
    /// Frames with a value outside its DBC range.
    pub out_of_range: u64,
    /// Frames with an id this decoder does not know.
    pub foreign: u64,
    /// Transport errors (counted by the block).
    pub transport: u64,
}

impl ErrorCounts {
    /// Everything except foreign frames (other nodes on a shared bus are normal).
    pub fn total(&self) -> u64 {
        self.gaps + self.duplicates + self.invalid + self.out_of_range + self.transport
    }

    /// The run summary line of a sensor block: link, frames and every counter, plus the last
    /// transport error if any.
    pub fn summary(&self, link: &str, frames: u64, last_error: Option<&dyn std::fmt::Display>) -> String {
        let mut s = format!(
            "{link}: {frames} frames, {} counter gaps, {} repeats, {} bad frames, {} out of range, {} transport errors, {} foreign frames",
            self.gaps, self.duplicates, self.invalid, self.out_of_range, self.transport, self.foreign
        );
        if let Some(err) = last_error {
            s.push_str(&format!(" (last transport error: {err})"));
        }
        s
    }
}

const INFO: usize = 0;
const ACC: usize = 1;
const RATE: usize = 2;
const RPY: usize = 3;

/// Decodes the four IMU messages and tracks their freshness and counters.
#[derive(Clone, Debug)]
pub struct ImuDecoder {
    msgs: [TrackedMessage; 4],
    /// Signal indices of the three values of ACC, RATE, RPY.
    idx: [[usize; 3]; 4],
    err_flags: Vec<usize>,
    reading: ImuReading,
    pub errors: ErrorCounts,
}

impl ImuDecoder {
    /// Looks up the messages in `db` (ids shifted by `id_offset`); the IMU is stale when a
    /// message is older than `timeout_ticks`.
    pub fn new(db: &CanDatabase, id_offset: u32, timeout_ticks: u64) -> Result<Self, DbcError> {
        let m = |n| TrackedMessage::new(db, n, id_offset, timeout_ticks, true);
        let msgs = [m("IMU_Info")?, m("IMU_Acc")?, m("IMU_Rate")?, m("IMU_Rpy")?];
        let three = |k: usize, names: [&str; 3]| -> Result<[usize; 3], DbcError> {
            Ok([msgs[k].signal(names[0])?, msgs[k].signal(names[1])?, msgs[k].signal(names[2])?])
        };
        let idx = [
            [0; 3],
            three(ACC, ["AccX", "AccY", "AccZ"])?,
            three(RATE, ["RateX", "RateY", "RateZ"])?,
            three(RPY, ["Roll", "Pitch", "Yaw"])?,
        ];
        let err_flags: Vec<usize> =
            msgs[INFO].spec.signals.iter().enumerate().filter(|(_, s)| s.name.starts_with("Err")).map(|(i, _)| i).collect();
        if err_flags.len() > 32 {
            return Err(DbcError(format!("IMU_Info has {} Err* flags, at most 32 are supported", err_flags.len())));
        }
        Ok(ImuDecoder { msgs, idx, err_flags, reading: ImuReading::default(), errors: ErrorCounts::default() })
    }

    /// Offers a frame received at `tick`. Returns `false` if the id is not an IMU message.
    pub fn handle(&mut self, frame: &CanFrame, tick: u64) -> bool {
        let Some(k) = self.msgs.iter().position(|m| m.id == frame.id()) else {
            self.errors.foreign += 1;
            return false;
        };
        match self.msgs[k].accept(frame, tick) {
            Accepted::Ok(c) => {
                match c {
                    CounterCheck::Gap { .. } => self.errors.gaps += 1,
                    CounterCheck::Duplicate => self.errors.duplicates += 1,
                    _ => {}
                }
                self.update(k);
            }
            Accepted::Invalid(_) => self.errors.invalid += 1,
            Accepted::OutOfRange => self.errors.out_of_range += 1,
        }
        true
    }

    fn update(&mut self, k: usize) {
        let v = self.msgs[k].values();
        let [a, b, c] = self.idx[k];
        let r = &mut self.reading;
        match k {
            INFO => {
                r.status = 0;
                for (bit, &i) in self.err_flags.iter().enumerate() {
                    if v[i] != 0.0 {
                        r.status |= 1 << bit;
                    }
                }
                return;
            }
            ACC => r.acceleration_m_per_s2 = Vector3::new(v[a], v[b], v[c]),
            RATE => r.angular_velocity_rad_per_s = Vector3::new(v[a], v[b], v[c]),
            _ => r.rpy_rad = Vector3::new(v[a], v[b], v[c]),
        }
        if k == RATE || k == RPY {
            r.inclination_rad = inclinations_from_rpy(&r.rpy_rad);
            r.inclination_rate_rad_per_s = inclination_rates(&r.rpy_rad, &r.angular_velocity_rad_per_s);
        }
    }

    /// The latest accepted values.
    pub fn reading(&self) -> &ImuReading {
        &self.reading
    }

    /// True if any of the four messages was never received or timed out at `tick`.
    pub fn stale(&self, tick: u64) -> bool {
        self.msgs.iter().any(|m| m.monitor.is_stale(tick))
    }

    /// Names of the stale messages (for reports; allocates).
    pub fn stale_messages(&self, tick: u64) -> Vec<&str> {
        self.msgs.iter().filter(|m| m.monitor.is_stale(tick)).map(|m| m.spec.name.as_str()).collect()
    }

    /// The tracked messages (info, acc, rate, rpy), e.g. to encode test frames.
    pub fn messages(&self) -> &[TrackedMessage; 4] {
        &self.msgs
    }

    pub fn reset(&mut self) {
        for m in &mut self.msgs {
            m.reset();
        }
        self.reading = ImuReading::default();
        self.errors = ErrorCounts::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inclinations_match_the_thesis_convention() {
        // Forward lean: pitch θ > 0 gives φx = −θ (see InertialStabilization's doc).
        let phi = inclinations_from_rpy(&Vector3::new(0.0, 0.1, 0.7));
        assert!((phi.x + 0.1).abs() < 1e-12 && phi.y.abs() < 1e-12, "{phi}");
        let phi = inclinations_from_rpy(&Vector3::new(0.1, 0.0, -0.3));
        assert!((phi.y - 0.1).abs() < 1e-12 && phi.x.abs() < 1e-12, "{phi}");
        // Pitching at ω_y = 0.5 rad/s upright: φ̇x = −0.5; rolling at ω_x = 0.2: φ̇y = 0.2.
        let rate = inclination_rates(&Vector3::zeros(), &Vector3::new(0.2, 0.5, 0.0));
        assert!((rate.x + 0.5).abs() < 1e-12 && (rate.y - 0.2).abs() < 1e-12, "{rate}");
    }

    #[test]
    fn rates_agree_with_finite_differences() {
        let rpy = Vector3::new(0.05, -0.08, 0.4);
        let w = Vector3::new(0.3, -0.2, 0.1);
        let r0 = Rotation3::from_euler_angles(rpy.x, rpy.y, rpy.z);
        let h = 1e-6;
        let r1 = r0 * Rotation3::new(w * h);
        let (e1, e0) = (r1.euler_angles(), (rpy.x, rpy.y, rpy.z));
        let fd = (inclinations_from_rpy(&Vector3::new(e1.0, e1.1, e1.2)) - inclinations_from_rpy(&Vector3::new(e0.0, e0.1, e0.2))) / h;
        let an = inclination_rates(&rpy, &w);
        assert!((fd - an).norm() < 1e-5, "fd {fd} analytic {an}");
    }
}
