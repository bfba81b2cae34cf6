//! Integrity of cyclic CAN messages: per-message timeouts and sample-counter gaps.
//!
//! [`MessageMonitor`] works in integer base ticks (logical time), so a run is deterministic:
//! a message received at tick `t` is fresh up to and including tick `t + timeout_ticks` and
//! stale afterwards, and stale before it was ever received. Sample counters are `u16` and
//! wrap: the next counter must be `previous + 1 (mod 2^16)`; any other value is a gap (a
//! repeat counts as a duplicate).
//!
//! [`TrackedMessage`] combines a compiled DBC message, its (offset) identifier, its counter
//! signal and a monitor, and decodes accepted frames into a preallocated buffer.

use super::dbc::{CanDatabase, DbcError, DecodeError, MessageSpec};
use super::frame::{CanFrame, CanId};

/// Whether a message is fresh.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Freshness {
    /// Not received yet.
    Never,
    Fresh,
    /// Last received longer than the timeout ago.
    Stale,
}

/// Result of checking a received counter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CounterCheck {
    /// The first counter seen (or no counter signal).
    First,
    /// `previous + 1`.
    InSequence,
    /// The same counter again.
    Duplicate,
    /// `missed` samples were skipped (a backwards jump counts as `2^16 − …` — a resync).
    Gap { missed: u16 },
}

/// Timeout and counter bookkeeping of one cyclic message.
#[derive(Clone, Debug, PartialEq)]
pub struct MessageMonitor {
    timeout_ticks: u64,
    last_rx_tick: Option<u64>,
    last_counter: Option<u16>,
    /// Frames accepted.
    pub received: u64,
    /// Gap events.
    pub gaps: u64,
    /// Samples missed over all gaps.
    pub missed: u64,
    pub duplicates: u64,
}

impl MessageMonitor {
    pub fn new(timeout_ticks: u64) -> Self {
        MessageMonitor { timeout_ticks, last_rx_tick: None, last_counter: None, received: 0, gaps: 0, missed: 0, duplicates: 0 }
    }

    pub fn timeout_ticks(&self) -> u64 {
        self.timeout_ticks
    }

    /// Records a reception at `tick` with an optional sample counter.
    pub fn on_receive(&mut self, tick: u64, counter: Option<u16>) -> CounterCheck {
        self.received += 1;
        self.last_rx_tick = Some(tick);
        let Some(c) = counter else { return CounterCheck::First };
        let check = match self.last_counter {
            None => CounterCheck::First,
            Some(p) => match c.wrapping_sub(p) {
                1 => CounterCheck::InSequence,
                0 => {
                    self.duplicates += 1;
                    CounterCheck::Duplicate
                }
                d => {
                    self.gaps += 1;
                    self.missed += u64::from(d - 1);
                    CounterCheck::Gap { missed: d - 1 }
                }
            },
        };
        self.last_counter = Some(c);
        check
    }

    pub fn freshness(&self, tick: u64) -> Freshness {
        match self.last_rx_tick {
            None => Freshness::Never,
            Some(t) if tick.saturating_sub(t) > self.timeout_ticks => Freshness::Stale,
            Some(_) => Freshness::Fresh,
        }
    }

    /// Not fresh (never received or timed out).
    pub fn is_stale(&self, tick: u64) -> bool {
        self.freshness(tick) != Freshness::Fresh
    }

    pub fn last_counter(&self) -> Option<u16> {
        self.last_counter
    }

    pub fn reset(&mut self) {
        *self = MessageMonitor::new(self.timeout_ticks);
    }
}

/// Converts a timeout in seconds to base ticks (rounded to the nearest tick, at least 1).
pub fn timeout_ticks(timeout_s: f64, base_rate_hz: u32) -> Result<u64, String> {
    if !(timeout_s.is_finite() && timeout_s > 0.0) {
        return Err(format!("timeout_s must be finite and > 0, found {timeout_s}"));
    }
    Ok(((timeout_s * f64::from(base_rate_hz)).round() as u64).max(1))
}

/// What happened to a frame offered to a [`TrackedMessage`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Accepted {
    /// Decoded; values updated.
    Ok(CounterCheck),
    /// Not decodable (too short): values held, message not marked as received.
    Invalid(DecodeError),
    /// A value lay outside the DBC range or was not finite: values held, not marked as received.
    OutOfRange,
}

/// A cyclic message the decoders track: spec, identifier, counter signal and monitor.
#[derive(Clone, Debug)]
pub struct TrackedMessage {
    pub spec: MessageSpec,
    /// The identifier on the bus (DBC id + offset).
    pub id: CanId,
    counter: Option<usize>,
    pub monitor: MessageMonitor,
    values: Vec<f64>,
    scratch: Vec<f64>,
}

impl TrackedMessage {
    /// Looks up message `name` (and its `Counter` signal if `counter`), shifted by `id_offset`.
    pub fn new(db: &CanDatabase, name: &str, id_offset: u32, timeout_ticks: u64, counter: bool) -> Result<Self, DbcError> {
        let spec = db.message(name)?.clone();
        let counter = if counter { Some(spec.require_signal("Counter")?) } else { None };
        let id = spec
            .id
            .offset(id_offset)
            .ok_or_else(|| DbcError(format!("message {name:?}: id {} + offset {id_offset} is out of range", spec.id)))?;
        let n = spec.signals.len();
        Ok(TrackedMessage { spec, id, counter, monitor: MessageMonitor::new(timeout_ticks), values: vec![0.0; n], scratch: vec![0.0; n] })
    }

    /// Index of signal `name` (error names the message and lists its signals).
    pub fn signal(&self, name: &str) -> Result<usize, DbcError> {
        self.spec.require_signal(name)
    }

    /// Decodes a frame with this message's id (the caller matched it) received at `tick`.
    pub fn accept(&mut self, frame: &CanFrame, tick: u64) -> Accepted {
        let st = match self.spec.decode_into(frame.data(), &mut self.scratch) {
            Ok(st) => st,
            Err(e) => return Accepted::Invalid(e),
        };
        // NaN marks inactive multiplexed signals; anything else non-finite is corrupt.
        if st.out_of_range > 0 || self.scratch.iter().any(|v| v.is_infinite()) {
            return Accepted::OutOfRange;
        }
        self.values.copy_from_slice(&self.scratch);
        let counter = self.counter.map(|i| self.values[i] as u16);
        Accepted::Ok(self.monitor.on_receive(tick, counter))
    }

    /// The last accepted values, indexed like the message's signals.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    pub fn reset(&mut self) {
        self.monitor.reset();
        self.values.fill(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timeout_is_inclusive_and_counters_wrap() {
        let mut m = MessageMonitor::new(11);
        assert_eq!(m.freshness(0), Freshness::Never);
        assert_eq!(m.on_receive(5, Some(u16::MAX)), CounterCheck::First);
        assert_eq!(m.on_receive(6, Some(0)), CounterCheck::InSequence);
        assert_eq!(m.freshness(17), Freshness::Fresh);
        assert_eq!(m.freshness(18), Freshness::Stale);
        assert_eq!(m.on_receive(20, Some(0)), CounterCheck::Duplicate);
        assert_eq!(m.on_receive(21, Some(3)), CounterCheck::Gap { missed: 2 });
        assert_eq!((m.gaps, m.missed, m.duplicates, m.received), (1, 2, 1, 4));
        assert_eq!(timeout_ticks(0.011, 1000), Ok(11));
        assert!(timeout_ticks(0.0, 1000).is_err());
    }
}
