//! Classic CAN data frames (CAN 2.0A/B: 11- or 29-bit identifier, at most 8 data bytes).
//!
//! Remote, error and CAN FD frames are not represented: the transports skip them.

use std::fmt;

/// Linux `CAN_EFF_FLAG`: bit 31 of a `can_id` marks an extended (29-bit) identifier.
pub const CAN_EFF_FLAG: u32 = 0x8000_0000;
/// Linux `CAN_RTR_FLAG`: remote transmission request.
pub const CAN_RTR_FLAG: u32 = 0x4000_0000;
/// Linux `CAN_ERR_FLAG`: error frame.
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// Largest standard identifier.
pub const STANDARD_ID_MAX: u16 = 0x7FF;
/// Largest extended identifier.
pub const EXTENDED_ID_MAX: u32 = 0x1FFF_FFFF;

/// A CAN identifier.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum CanId {
    /// 11-bit identifier (0..=0x7FF).
    Standard(u16),
    /// 29-bit identifier (0..=0x1FFF_FFFF).
    Extended(u32),
}

impl CanId {
    /// A standard identifier, `None` above 0x7FF.
    pub fn standard(id: u16) -> Option<Self> {
        (id <= STANDARD_ID_MAX).then_some(CanId::Standard(id))
    }

    /// An extended identifier, `None` above 0x1FFF_FFFF.
    pub fn extended(id: u32) -> Option<Self> {
        (id <= EXTENDED_ID_MAX).then_some(CanId::Extended(id))
    }

    /// The identifier without format flag.
    pub fn value(self) -> u32 {
        match self {
            CanId::Standard(id) => u32::from(id),
            CanId::Extended(id) => id,
        }
    }

    pub fn is_extended(self) -> bool {
        matches!(self, CanId::Extended(_))
    }

    /// The Linux / cannelloni `can_id` word: the identifier, with [`CAN_EFF_FLAG`] if extended.
    pub fn to_raw(self) -> u32 {
        match self {
            CanId::Standard(id) => u32::from(id),
            CanId::Extended(id) => id | CAN_EFF_FLAG,
        }
    }

    /// Parses a Linux `can_id` word (flags RTR/ERR must already be stripped or are ignored).
    pub fn from_raw(raw: u32) -> Self {
        if raw & CAN_EFF_FLAG != 0 { CanId::Extended(raw & EXTENDED_ID_MAX) } else { CanId::Standard((raw & 0x7FF) as u16) }
    }

    /// The same identifier shifted by `offset` (keeps the format); `None` if it leaves the range.
    pub fn offset(self, offset: u32) -> Option<Self> {
        match self {
            CanId::Standard(id) => u16::try_from(u32::from(id).checked_add(offset)?).ok().and_then(CanId::standard),
            CanId::Extended(id) => CanId::extended(id.checked_add(offset)?),
        }
    }
}

impl fmt::Display for CanId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CanId::Standard(id) => write!(f, "0x{id:03X}"),
            CanId::Extended(id) => write!(f, "0x{id:08X}x"),
        }
    }
}

/// A classic CAN data frame. `Copy` and fixed-size: moving frames never allocates.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    id: CanId,
    len: u8,
    data: [u8; 8],
}

impl CanFrame {
    /// A data frame; `None` if `data` is longer than 8 bytes.
    pub fn new(id: CanId, data: &[u8]) -> Option<Self> {
        if data.len() > 8 {
            return None;
        }
        let mut d = [0u8; 8];
        d[..data.len()].copy_from_slice(data);
        Some(CanFrame { id, len: data.len() as u8, data: d })
    }

    /// A data frame from a full 8-byte payload and a length (`len` is clamped to 8).
    pub fn from_array(id: CanId, data: [u8; 8], len: u8) -> Self {
        let len = len.min(8);
        let mut data = data;
        data[usize::from(len)..].fill(0);
        CanFrame { id, len, data }
    }

    pub fn id(&self) -> CanId {
        self.id
    }

    /// Data length in bytes (0..=8).
    pub fn len(&self) -> usize {
        usize::from(self.len)
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The payload (`len()` bytes).
    pub fn data(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }

    /// The payload padded with zeros to 8 bytes.
    pub fn padded(&self) -> &[u8; 8] {
        &self.data
    }
}

impl fmt::Debug for CanFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} [{}]", self.id, self.len)?;
        for b in self.data() {
            write!(f, " {b:02X}")?;
        }
        Ok(())
    }
}

impl From<CanId> for embedded_can::Id {
    fn from(id: CanId) -> Self {
        match id {
            // Both constructors only fail above the range that `CanId` already enforces.
            CanId::Standard(v) => {
                embedded_can::StandardId::new(v).map_or(embedded_can::Id::Standard(embedded_can::StandardId::ZERO), Into::into)
            }
            CanId::Extended(v) => {
                embedded_can::ExtendedId::new(v).map_or(embedded_can::Id::Extended(embedded_can::ExtendedId::ZERO), Into::into)
            }
        }
    }
}

impl From<embedded_can::Id> for CanId {
    fn from(id: embedded_can::Id) -> Self {
        match id {
            embedded_can::Id::Standard(s) => CanId::Standard(s.as_raw()),
            embedded_can::Id::Extended(e) => CanId::Extended(e.as_raw()),
        }
    }
}

/// Interoperability with the `embedded-can` frame trait (the one `socketcan` uses). Remote
/// frames are not representable: `new_remote` returns `None`.
impl embedded_can::Frame for CanFrame {
    fn new(id: impl Into<embedded_can::Id>, data: &[u8]) -> Option<Self> {
        CanFrame::new(id.into().into(), data)
    }

    fn new_remote(_id: impl Into<embedded_can::Id>, _dlc: usize) -> Option<Self> {
        None
    }

    fn is_extended(&self) -> bool {
        self.id.is_extended()
    }

    fn is_remote_frame(&self) -> bool {
        false
    }

    fn id(&self) -> embedded_can::Id {
        self.id.into()
    }

    fn dlc(&self) -> usize {
        self.len()
    }

    fn data(&self) -> &[u8] {
        CanFrame::data(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_round_trip_through_raw_words() {
        for id in [CanId::Standard(0), CanId::Standard(0x7FF), CanId::Extended(0), CanId::Extended(0x1FFF_FFFF), CanId::Extended(0x123)] {
            assert_eq!(CanId::from_raw(id.to_raw()), id);
            let e: embedded_can::Id = id.into();
            assert_eq!(CanId::from(e), id);
        }
        assert_eq!(CanId::standard(0x800), None);
        assert_eq!(CanId::extended(0x2000_0000), None);
        assert_eq!(CanId::Standard(0x7FE).offset(1), Some(CanId::Standard(0x7FF)));
        assert_eq!(CanId::Standard(0x7FF).offset(1), None);
    }

    #[test]
    fn frames_hold_at_most_eight_bytes() {
        assert!(CanFrame::new(CanId::Standard(1), &[0; 9]).is_none());
        let f = CanFrame::new(CanId::Standard(1), &[1, 2, 3]).unwrap();
        assert_eq!(f.data(), &[1, 2, 3]);
        assert_eq!(f.padded(), &[1, 2, 3, 0, 0, 0, 0, 0]);
        assert_eq!(format!("{f:?}"), "0x001 [3] 01 02 03");
    }
}
