//! Decoder of the two foot sensor boards (layout: `graphs/can/foot_sensors.dbc`).
//!
//! Per foot `P` (default prefixes `FootR`, `FootL`): `P_Force` (`Counter`, `Fx`, `Fy`, `Fz`),
//! `P_Torque` (`Counter`, `Tx`, `Ty`, `Tz`), `P_Status` (`Counter`, up to four `Contact*`
//! switches, fault flags `Err*`). Values are in sensor axes, as measured; the transformation
//! to the sole is the local control's job (thesis section 3.2.3).

use super::dbc::{CanDatabase, DbcError};
use super::frame::CanFrame;
use super::imu::ErrorCounts;
use super::monitor::{Accepted, CounterCheck, TrackedMessage};

/// Contact switches per foot.
pub const CONTACTS_PER_FOOT: usize = 4;

/// The latest foot sensor values (held while messages are missing).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FootReading {
    /// `[right: Fx Fy Fz Tx Ty Tz, left: Fx Fy Fz Tx Ty Tz]`, N and N·m, sensor axes.
    pub wrench: [f64; 12],
    /// Contact elements `[right 1..4, left 1..4]` (true = closed).
    pub contact_elements: [bool; 8],
    /// Bits 0..15: the right board's `Err*` flags (DBC order), bits 16..31 the left board's.
    pub status: u32,
}

impl FootReading {
    /// Vertical forces `[right, left]`, N.
    pub fn force_z_n(&self) -> [f64; 2] {
        [self.wrench[2], self.wrench[8]]
    }

    /// Per-foot contact: any element of the foot closed.
    pub fn contact_switch(&self) -> [bool; 2] {
        [self.contact_elements[..4].iter().any(|c| *c), self.contact_elements[4..].iter().any(|c| *c)]
    }
}

/// Decodes both boards and tracks freshness and counters of all six messages.
#[derive(Clone, Debug)]
pub struct FootDecoder {
    /// `[R force, R torque, R status, L force, L torque, L status]`.
    msgs: [TrackedMessage; 6],
    idx: [[usize; 3]; 6],
    contacts: [Vec<usize>; 2],
    err_flags: [Vec<usize>; 2],
    reading: FootReading,
    pub errors: ErrorCounts,
}

impl FootDecoder {
    /// Looks up `{prefix}_Force/_Torque/_Status` for `prefixes = [right, left]`.
    pub fn new(db: &CanDatabase, prefixes: [&str; 2], id_offset: u32, timeout_ticks: u64) -> Result<Self, DbcError> {
        let m = |p: &str, s: &str| TrackedMessage::new(db, &format!("{p}_{s}"), id_offset, timeout_ticks, true);
        let [r, l] = prefixes;
        let msgs = [m(r, "Force")?, m(r, "Torque")?, m(r, "Status")?, m(l, "Force")?, m(l, "Torque")?, m(l, "Status")?];
        let three = |k: usize, names: [&str; 3]| -> Result<[usize; 3], DbcError> {
            Ok([msgs[k].signal(names[0])?, msgs[k].signal(names[1])?, msgs[k].signal(names[2])?])
        };
        let f = ["Fx", "Fy", "Fz"];
        let t = ["Tx", "Ty", "Tz"];
        let idx = [three(0, f)?, three(1, t)?, [0; 3], three(3, f)?, three(4, t)?, [0; 3]];
        let pick = |k: usize, prefix: &str| -> Vec<usize> {
            msgs[k].spec.signals.iter().enumerate().filter(|(_, s)| s.name.starts_with(prefix)).map(|(i, _)| i).collect()
        };
        let contacts = [pick(2, "Contact"), pick(5, "Contact")];
        let err_flags = [pick(2, "Err"), pick(5, "Err")];
        for (foot, c) in contacts.iter().enumerate() {
            if c.len() > CONTACTS_PER_FOOT {
                return Err(DbcError(format!(
                    "{}_Status has {} Contact* signals, at most {CONTACTS_PER_FOOT} are supported",
                    prefixes[foot],
                    c.len()
                )));
            }
        }
        for (foot, e) in err_flags.iter().enumerate() {
            if e.len() > 16 {
                return Err(DbcError(format!("{}_Status has {} Err* flags, at most 16 are supported", prefixes[foot], e.len())));
            }
        }
        Ok(FootDecoder { msgs, idx, contacts, err_flags, reading: FootReading::default(), errors: ErrorCounts::default() })
    }

    /// Offers a frame received at `tick`. Returns `false` if the id is not a foot message.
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
        let foot = k / 3;
        let v = self.msgs[k].values();
        let r = &mut self.reading;
        match k % 3 {
            2 => {
                for j in 0..CONTACTS_PER_FOOT {
                    r.contact_elements[4 * foot + j] = self.contacts[foot].get(j).is_some_and(|&i| v[i] != 0.0);
                }
                let mut bits = 0u32;
                for (bit, &i) in self.err_flags[foot].iter().enumerate() {
                    if v[i] != 0.0 {
                        bits |= 1 << bit;
                    }
                }
                let shift = 16 * foot as u32;
                r.status = (r.status & !(0xFFFF << shift)) | (bits << shift);
            }
            x => {
                let base = 6 * foot + 3 * x; // x = 0 force, 1 torque
                for (j, &i) in self.idx[k].iter().enumerate() {
                    r.wrench[base + j] = v[i];
                }
            }
        }
    }

    pub fn reading(&self) -> &FootReading {
        &self.reading
    }

    /// Per foot: a message of that board was never received or timed out at `tick`.
    pub fn stale_feet(&self, tick: u64) -> [bool; 2] {
        let s = |f: usize| self.msgs[3 * f..3 * f + 3].iter().any(|m| m.monitor.is_stale(tick));
        [s(0), s(1)]
    }

    /// The tracked messages `[R force, R torque, R status, L force, L torque, L status]`.
    pub fn messages(&self) -> &[TrackedMessage; 6] {
        &self.msgs
    }

    pub fn reset(&mut self) {
        for m in &mut self.msgs {
            m.reset();
        }
        self.reading = FootReading::default();
        self.errors = ErrorCounts::default();
    }
}
