//! DBC-driven decoding and encoding of CAN frames (parsing by `can-dbc` 10, bit packing ours).
//!
//! [`CanDatabase::parse`] compiles every message of a DBC file into a [`MessageSpec`] whose
//! [`SignalSpec`]s carry precomputed shifts and masks, so decoding a frame is one 64-bit load
//! and, per signal, a shift, a mask, a sign extension and `raw · factor + offset` — no
//! allocation, no look-ups ([`MessageSpec::decode_into`]).
//!
//! Bit numbering follows the DBC convention:
//!
//! - Intel (`@1`, little-endian): `start_bit` is the least significant bit; bit `i` is bit
//!   `i % 8` of byte `i / 8`; the signal occupies bits `start .. start + size` of the payload
//!   read as a little-endian `u64`.
//! - Motorola (`@0`, big-endian): `start_bit` is the *most* significant bit, in the same
//!   "sawtooth" numbering; the signal continues towards bit 0 of that byte and then into the
//!   following bytes from their bit 7. In the payload read as a big-endian `u64` it occupies
//!   the `size` bits starting at position `8·(start/8) + 7 − start%8` from the top.
//!
//! Value types: unsigned and signed (two's complement, `-` in the DBC) integers, and IEEE
//! float32/float64 signals declared with `SIG_VALTYPE_`. Physical value = `raw · factor +
//! offset`. `[min|max]` is checked when `min < max` (`[0|0]` means "no range", as usual):
//! decoding counts out-of-range signals in [`DecodeStatus`], encoding refuses them.
//!
//! Multiplexing: a message may have one multiplexor signal (`M`); a multiplexed signal
//! (`m<k>`) is active only when the multiplexor's raw value is `k`. Decoding writes NaN for
//! inactive signals; encoding skips them. Extended multiplexing (`SG_MUL_VAL_`, `m<k>M`) and
//! messages longer than 8 bytes (CAN FD) are not supported: such messages are listed in
//! [`CanDatabase::unsupported`] with the reason, and asking for them by name returns it.

use super::frame::{CanFrame, CanId};
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

/// A DBC file could not be loaded, or a message/signal the caller needs is not in it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct DbcError(pub String);

/// Why a frame could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The frame is shorter than the message's DBC length.
    #[error("frame has {found} data bytes, the DBC message has {expected}")]
    Length { expected: u8, found: u8 },
    /// The output slice is shorter than the number of signals.
    #[error("output buffer holds {found} values, the message has {expected} signals")]
    Output { expected: usize, found: usize },
}

/// Why values could not be encoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncodeError {
    #[error("signal {signal:?}: {value} is outside {reason}")]
    Range { signal: String, value: f64, reason: String },
    #[error("signal {signal:?}: value {value} is not finite")]
    NotFinite { signal: String, value: f64 },
    #[error("message {message:?} has no signal {signal:?}")]
    UnknownSignal { message: String, signal: String },
    #[error("{expected} values expected, found {found}")]
    Count { expected: usize, found: usize },
}

/// Byte order of a signal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ByteOrder {
    /// `@1`, little-endian.
    Intel,
    /// `@0`, big-endian.
    Motorola,
}

/// How the raw bits are interpreted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ValueKind {
    Unsigned,
    /// Two's complement.
    Signed,
    /// IEEE 754 single precision (32 bits).
    Float32,
    /// IEEE 754 double precision (64 bits).
    Float64,
}

/// Multiplexing role of a signal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mux {
    Plain,
    /// The message's multiplexor (`M`).
    Multiplexor,
    /// Active when the multiplexor's raw value equals this (`m<k>`).
    Multiplexed(u64),
}

/// One compiled signal.
#[derive(Clone, Debug, PartialEq)]
pub struct SignalSpec {
    pub name: String,
    /// DBC start bit (LSB for Intel, MSB for Motorola, sawtooth numbering).
    pub start_bit: u16,
    pub size: u8,
    pub byte_order: ByteOrder,
    pub kind: ValueKind,
    pub factor: f64,
    pub offset: f64,
    pub min: f64,
    pub max: f64,
    pub unit: String,
    pub mux: Mux,
    /// `VAL_` descriptions (raw value → text).
    pub value_names: Vec<(i64, String)>,
    shift: u8,
    mask: u64,
}

impl SignalSpec {
    /// Compiles a signal layout; `msg_bytes` is the message length.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        name: &str,
        start_bit: u16,
        size: u8,
        byte_order: ByteOrder,
        kind: ValueKind,
        factor: f64,
        offset: f64,
        msg_bytes: u8,
    ) -> Result<Self, String> {
        if size == 0 || size > 64 {
            return Err(format!("signal {name:?}: size {size} is not 1..=64 bits"));
        }
        match kind {
            ValueKind::Float32 if size != 32 => return Err(format!("signal {name:?}: a float32 signal needs 32 bits, has {size}")),
            ValueKind::Float64 if size != 64 => return Err(format!("signal {name:?}: a float64 signal needs 64 bits, has {size}")),
            _ => {}
        }
        if !(factor.is_finite() && offset.is_finite()) || factor == 0.0 {
            return Err(format!("signal {name:?}: factor {factor} / offset {offset} must be finite and the factor non-zero"));
        }
        let bits = u32::from(msg_bytes) * 8;
        let (first, end) = match byte_order {
            ByteOrder::Intel => (u32::from(start_bit), u32::from(start_bit) + u32::from(size)),
            ByteOrder::Motorola => {
                let pos = u32::from(start_bit / 8) * 8 + 7 - u32::from(start_bit % 8);
                (pos, pos + u32::from(size))
            }
        };
        if end > bits || start_bit >= 64 {
            return Err(format!(
                "signal {name:?}: {size} bits from start bit {start_bit} ({byte_order:?}) do not fit in the {msg_bytes}-byte message"
            ));
        }
        let shift = match byte_order {
            ByteOrder::Intel => first,
            ByteOrder::Motorola => 64 - end,
        } as u8;
        let mask = if size == 64 { u64::MAX } else { (1u64 << size) - 1 };
        Ok(SignalSpec {
            name: name.to_string(),
            start_bit,
            size,
            byte_order,
            kind,
            factor,
            offset,
            min: 0.0,
            max: 0.0,
            unit: String::new(),
            mux: Mux::Plain,
            value_names: Vec::new(),
            shift,
            mask,
        })
    }

    /// The raw bits of this signal in an 8-byte payload.
    #[inline]
    pub fn raw(&self, data: &[u8; 8]) -> u64 {
        let word = match self.byte_order {
            ByteOrder::Intel => u64::from_le_bytes(*data),
            ByteOrder::Motorola => u64::from_be_bytes(*data),
        };
        (word >> self.shift) & self.mask
    }

    /// Writes raw bits into an 8-byte payload (other bits unchanged).
    #[inline]
    pub fn put_raw(&self, data: &mut [u8; 8], raw: u64) {
        let m = self.mask << self.shift;
        match self.byte_order {
            ByteOrder::Intel => {
                let w = (u64::from_le_bytes(*data) & !m) | ((raw & self.mask) << self.shift);
                *data = w.to_le_bytes();
            }
            ByteOrder::Motorola => {
                let w = (u64::from_be_bytes(*data) & !m) | ((raw & self.mask) << self.shift);
                *data = w.to_be_bytes();
            }
        }
    }

    /// Raw bits → number before scaling (sign-extended or reinterpreted as float).
    #[inline]
    pub fn raw_to_number(&self, raw: u64) -> f64 {
        match self.kind {
            ValueKind::Unsigned => raw as f64,
            ValueKind::Signed => {
                let s = 64 - u32::from(self.size);
                (((raw << s) as i64) >> s) as f64
            }
            ValueKind::Float32 => f64::from(f32::from_bits(raw as u32)),
            ValueKind::Float64 => f64::from_bits(raw),
        }
    }

    /// The physical value of this signal in a payload.
    #[inline]
    pub fn decode(&self, data: &[u8; 8]) -> f64 {
        self.raw_to_number(self.raw(data)) * self.factor + self.offset
    }

    /// Whether the DBC declares a range (`min < max`).
    pub fn has_range(&self) -> bool {
        self.min < self.max
    }

    /// Whether `v` lies in `[min, max]`, with half a raw step of tolerance (always true without a range).
    #[inline]
    pub fn in_range(&self, v: f64) -> bool {
        if !self.has_range() {
            return true;
        }
        let tol = 0.5 * self.factor.abs();
        v >= self.min - tol && v <= self.max + tol
    }

    /// The raw bits that encode physical value `v` (rounded to the nearest raw step).
    pub fn encode_raw(&self, v: f64) -> Result<u64, EncodeError> {
        if !v.is_finite() {
            return Err(EncodeError::NotFinite { signal: self.name.clone(), value: v });
        }
        if !self.in_range(v) {
            return Err(EncodeError::Range {
                signal: self.name.clone(),
                value: v,
                reason: format!("[{}|{}] {}", self.min, self.max, self.unit),
            });
        }
        let x = (v - self.offset) / self.factor;
        let range_err = |lo: f64, hi: f64| EncodeError::Range {
            signal: self.name.clone(),
            value: v,
            reason: format!(
                "the {} {}-bit raw range {lo}..={hi} (factor {}, offset {})",
                kind_name(self.kind),
                self.size,
                self.factor,
                self.offset
            ),
        };
        Ok(match self.kind {
            ValueKind::Unsigned => {
                let r = x.round();
                let hi = if self.size == 64 { u64::MAX as f64 } else { self.mask as f64 };
                if r < 0.0 || r > hi {
                    return Err(range_err(0.0, hi));
                }
                r as u64
            }
            ValueKind::Signed => {
                let r = x.round();
                let hi = 2f64.powi(i32::from(self.size) - 1) - 1.0;
                let lo = -(hi + 1.0);
                if r < lo || r > hi {
                    return Err(range_err(lo, hi));
                }
                (r as i64 as u64) & self.mask
            }
            ValueKind::Float32 => u64::from((x as f32).to_bits()),
            ValueKind::Float64 => x.to_bits(),
        })
    }

    /// The `VAL_` text of a raw value.
    pub fn value_name(&self, raw: i64) -> Option<&str> {
        self.value_names.iter().find(|(r, _)| *r == raw).map(|(_, s)| s.as_str())
    }
}

fn kind_name(k: ValueKind) -> &'static str {
    match k {
        ValueKind::Unsigned => "unsigned",
        ValueKind::Signed => "signed",
        ValueKind::Float32 => "float32",
        ValueKind::Float64 => "float64",
    }
}

/// Result of a successful decode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DecodeStatus {
    /// Active signals whose value lies outside the DBC `[min|max]`.
    pub out_of_range: u32,
}

/// One compiled message.
#[derive(Clone, Debug, PartialEq)]
pub struct MessageSpec {
    pub name: String,
    pub id: CanId,
    /// DBC length in bytes (0..=8).
    pub size: u8,
    pub signals: Vec<SignalSpec>,
    /// Index of the multiplexor signal.
    pub multiplexor: Option<usize>,
}

impl MessageSpec {
    /// Index of signal `name`.
    pub fn signal(&self, name: &str) -> Option<usize> {
        self.signals.iter().position(|s| s.name == name)
    }

    /// Index of signal `name`, or an error listing the message's signals.
    pub fn require_signal(&self, name: &str) -> Result<usize, DbcError> {
        self.signal(name).ok_or_else(|| {
            let names: Vec<&str> = self.signals.iter().map(|s| s.name.as_str()).collect();
            DbcError(format!("message {:?} ({}) has no signal {name:?}; it has {names:?}", self.name, self.id))
        })
    }

    /// Whether signal `i` is active given the multiplexor value in `data`.
    #[inline]
    fn active(&self, i: usize, data: &[u8; 8]) -> bool {
        match (self.signals[i].mux, self.multiplexor) {
            (Mux::Multiplexed(k), Some(m)) => self.signals[m].raw(data) == k,
            _ => true,
        }
    }

    /// Decodes a payload into `out[i]` = physical value of signal `i` (NaN if the signal is
    /// multiplexed and inactive). Bytes beyond the DBC length are ignored.
    #[inline]
    pub fn decode_into(&self, data: &[u8], out: &mut [f64]) -> Result<DecodeStatus, DecodeError> {
        if data.len() < usize::from(self.size) {
            return Err(DecodeError::Length { expected: self.size, found: data.len() as u8 });
        }
        if out.len() < self.signals.len() {
            return Err(DecodeError::Output { expected: self.signals.len(), found: out.len() });
        }
        let mut d = [0u8; 8];
        let n = data.len().min(8);
        d[..n].copy_from_slice(&data[..n]);
        let mut st = DecodeStatus::default();
        for (i, (s, o)) in self.signals.iter().zip(out.iter_mut()).enumerate() {
            if !self.active(i, &d) {
                *o = f64::NAN;
                continue;
            }
            let v = s.decode(&d);
            if !s.in_range(v) {
                st.out_of_range += 1;
            }
            *o = v;
        }
        Ok(st)
    }

    /// Decodes a frame into `name → value` for the active signals (allocates; for tools and tests).
    pub fn decode(&self, data: &[u8]) -> Result<BTreeMap<String, f64>, DecodeError> {
        let mut v = vec![0.0; self.signals.len()];
        self.decode_into(data, &mut v)?;
        Ok(self.signals.iter().zip(v).filter(|(_, x)| !x.is_nan()).map(|(s, x)| (s.name.clone(), x)).collect())
    }

    /// Encodes `values[i]` for signal `i` into a frame payload of the DBC length. Inactive
    /// multiplexed signals are skipped (their value may be anything, e.g. NaN).
    pub fn encode_into(&self, values: &[f64], out: &mut [u8; 8]) -> Result<(), EncodeError> {
        if values.len() != self.signals.len() {
            return Err(EncodeError::Count { expected: self.signals.len(), found: values.len() });
        }
        *out = [0; 8];
        if let Some(m) = self.multiplexor {
            let raw = self.signals[m].encode_raw(values[m])?;
            self.signals[m].put_raw(out, raw);
        }
        for (i, s) in self.signals.iter().enumerate() {
            if Some(i) == self.multiplexor || !self.active(i, out) {
                continue;
            }
            let raw = s.encode_raw(values[i])?;
            s.put_raw(out, raw);
        }
        Ok(())
    }

    /// Encodes named values into a frame. Signals not named are sent as raw 0.
    pub fn encode(&self, values: &[(&str, f64)]) -> Result<CanFrame, EncodeError> {
        let raw_of = |s: &SignalSpec| -> Result<u64, EncodeError> {
            match values.iter().find(|(n, _)| *n == s.name) {
                Some((_, x)) => s.encode_raw(*x),
                None => Ok(0),
            }
        };
        if let Some((n, _)) = values.iter().find(|(n, _)| self.signal(n).is_none()) {
            return Err(EncodeError::UnknownSignal { message: self.name.clone(), signal: n.to_string() });
        }
        let mut out = [0u8; 8];
        if let Some(m) = self.multiplexor {
            self.signals[m].put_raw(&mut out, raw_of(&self.signals[m])?);
        }
        for (i, s) in self.signals.iter().enumerate() {
            if Some(i) == self.multiplexor || !self.active(i, &out) {
                continue;
            }
            s.put_raw(&mut out, raw_of(s)?);
        }
        Ok(CanFrame::from_array(self.id, out, self.size))
    }
}

/// A compiled DBC file.
#[derive(Clone, Debug, Default)]
pub struct CanDatabase {
    messages: Vec<MessageSpec>,
    by_id: BTreeMap<CanId, usize>,
    unsupported: Vec<(String, String)>,
    origin: String,
}

fn num(v: &can_dbc::NumericValue) -> f64 {
    match *v {
        can_dbc::NumericValue::Uint(u) => u as f64,
        can_dbc::NumericValue::Int(i) => i as f64,
        can_dbc::NumericValue::Double(d) => d,
    }
}

fn compile_message(dbc: &can_dbc::Dbc, m: &can_dbc::Message) -> Result<MessageSpec, String> {
    let id = match m.id {
        can_dbc::MessageId::Standard(s) => CanId::standard(s).ok_or_else(|| format!("standard id {s} is above 0x7FF"))?,
        can_dbc::MessageId::Extended(e) => CanId::extended(e).ok_or_else(|| format!("extended id {e} is above 0x1FFFFFFF"))?,
    };
    let size = u8::try_from(m.size).ok().filter(|s| *s <= 8).ok_or_else(|| format!("length {} bytes (CAN FD) is not supported", m.size))?;
    if dbc.extended_multiplex.iter().any(|x| x.message_id == m.id) {
        return Err("extended multiplexing (SG_MUL_VAL_) is not supported".into());
    }
    let mut signals = Vec::with_capacity(m.signals.len());
    let mut multiplexor = None;
    for s in &m.signals {
        let order = match s.byte_order {
            can_dbc::ByteOrder::LittleEndian => ByteOrder::Intel,
            can_dbc::ByteOrder::BigEndian => ByteOrder::Motorola,
        };
        let kind = match dbc.extended_value_type_for_signal(m.id, &s.name) {
            Some(can_dbc::SignalExtendedValueType::IEEEfloat32Bit) => ValueKind::Float32,
            Some(can_dbc::SignalExtendedValueType::IEEEdouble64bit) => ValueKind::Float64,
            _ => match s.value_type {
                can_dbc::ValueType::Signed => ValueKind::Signed,
                can_dbc::ValueType::Unsigned => ValueKind::Unsigned,
            },
        };
        let start = u16::try_from(s.start_bit).map_err(|_| format!("signal {:?}: start bit {} out of range", s.name, s.start_bit))?;
        let sz = u8::try_from(s.size).map_err(|_| format!("signal {:?}: size {} out of range", s.name, s.size))?;
        let mut spec = SignalSpec::new(&s.name, start, sz, order, kind, s.factor, s.offset, size)?;
        spec.min = num(&s.min);
        spec.max = num(&s.max);
        spec.unit = s.unit.clone();
        spec.mux = match s.multiplexer_indicator {
            can_dbc::MultiplexIndicator::Plain => Mux::Plain,
            can_dbc::MultiplexIndicator::Multiplexor => {
                if multiplexor.is_some() {
                    return Err("more than one multiplexor signal".into());
                }
                multiplexor = Some(signals.len());
                Mux::Multiplexor
            }
            can_dbc::MultiplexIndicator::MultiplexedSignal(k) => Mux::Multiplexed(k),
            can_dbc::MultiplexIndicator::MultiplexorAndMultiplexedSignal(_) => {
                return Err(format!("signal {:?} is multiplexor and multiplexed (extended multiplexing) — not supported", s.name));
            }
        };
        if let Some(vd) = dbc.value_descriptions_for_signal(m.id, &s.name) {
            spec.value_names = vd.iter().map(|d| (d.id, d.description.clone())).collect();
        }
        signals.push(spec);
    }
    if multiplexor.is_none() && signals.iter().any(|s| matches!(s.mux, Mux::Multiplexed(_))) {
        return Err("multiplexed signals without a multiplexor".into());
    }
    Ok(MessageSpec { name: m.name.clone(), id, size, signals, multiplexor })
}

impl CanDatabase {
    /// Parses and compiles DBC text. `origin` names it in messages (a file name).
    pub fn parse_named(text: &str, origin: &str) -> Result<Self, DbcError> {
        let dbc = can_dbc::Dbc::try_from(text).map_err(|e| DbcError(format!("{origin}: DBC does not parse: {e}")))?;
        let mut db = CanDatabase { origin: origin.to_string(), ..Default::default() };
        for m in &dbc.messages {
            match compile_message(&dbc, m) {
                Ok(spec) => {
                    if db.by_id.contains_key(&spec.id) {
                        return Err(DbcError(format!("{origin}: two messages with id {} ({:?})", spec.id, spec.name)));
                    }
                    db.by_id.insert(spec.id, db.messages.len());
                    db.messages.push(spec);
                }
                Err(reason) => db.unsupported.push((m.name.clone(), reason)),
            }
        }
        Ok(db)
    }

    pub fn parse(text: &str) -> Result<Self, DbcError> {
        Self::parse_named(text, "<dbc text>")
    }

    /// Reads and compiles a DBC file (UTF-8; `can-dbc` also accepts cp1252 via its own helper).
    pub fn load(path: &Path) -> Result<Self, DbcError> {
        let text = std::fs::read_to_string(path).map_err(|e| DbcError(format!("cannot read DBC file {}: {e}", path.display())))?;
        Self::parse_named(&text, &path.display().to_string())
    }

    pub fn messages(&self) -> &[MessageSpec] {
        &self.messages
    }

    /// Messages that could not be compiled, with the reason.
    pub fn unsupported(&self) -> &[(String, String)] {
        &self.unsupported
    }

    /// Message `name`, or an error that lists the messages (or why it is unsupported).
    pub fn message(&self, name: &str) -> Result<&MessageSpec, DbcError> {
        if let Some(m) = self.messages.iter().find(|m| m.name == name) {
            return Ok(m);
        }
        if let Some((_, r)) = self.unsupported.iter().find(|(n, _)| n == name) {
            return Err(DbcError(format!("{}: message {name:?} is not supported: {r}", self.origin)));
        }
        let names: Vec<&str> = self.messages.iter().map(|m| m.name.as_str()).collect();
        Err(DbcError(format!("{}: no message {name:?}; messages: {names:?}", self.origin)))
    }

    pub fn message_by_id(&self, id: CanId) -> Option<&MessageSpec> {
        self.by_id.get(&id).map(|&i| &self.messages[i])
    }

    /// Where the database came from (file name).
    pub fn origin(&self) -> &str {
        &self.origin
    }
}

impl fmt::Display for MessageSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({}, {} bytes, {} signals)", self.name, self.id, self.size, self.signals.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motorola_position_matches_hand_computation() {
        // A 12-bit Motorola signal with MSB at bit 0 spans byte0.bit0, byte1, byte2.bits7..5.
        let s = SignalSpec::new("t", 0, 12, ByteOrder::Motorola, ValueKind::Signed, 1.0, 0.0, 8).unwrap();
        assert_eq!(s.raw(&[0x80, 0x4A, 0x0F, 0, 0, 0, 0, 0]), 592);
        let mut d = [0u8; 8];
        s.put_raw(&mut d, 0xFFF);
        assert_eq!(d, [0x01, 0xFF, 0xE0, 0, 0, 0, 0, 0]);
        assert_eq!(s.decode(&d), -1.0);
    }

    #[test]
    fn layouts_that_leave_the_message_are_refused() {
        assert!(SignalSpec::new("a", 60, 8, ByteOrder::Intel, ValueKind::Unsigned, 1.0, 0.0, 8).is_err());
        assert!(SignalSpec::new("a", 0, 16, ByteOrder::Intel, ValueKind::Unsigned, 1.0, 0.0, 1).is_err());
        // Motorola MSB at bit 7 of byte 7 leaves room for 8 bits only.
        assert!(SignalSpec::new("a", 63, 9, ByteOrder::Motorola, ValueKind::Unsigned, 1.0, 0.0, 8).is_err());
        assert!(SignalSpec::new("a", 63, 8, ByteOrder::Motorola, ValueKind::Unsigned, 1.0, 0.0, 8).is_ok());
        assert!(SignalSpec::new("a", 0, 12, ByteOrder::Intel, ValueKind::Float32, 1.0, 0.0, 8).is_err());
    }
}
