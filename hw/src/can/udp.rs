//! CAN over UDP in the cannelloni v2 format, between two sockets.
//!
//! Packet layout (all multi-byte fields big-endian), as written by cannelloni
//! (<https://github.com/mguentner/cannelloni>):
//!
//! ```text
//! header:    version u8 (= 2) | opcode u8 (0 = DATA) | seq u8 | count u16
//! per frame: can_id u32 (Linux word: bit 31 EFF, bit 30 RTR, bit 29 ERR)
//!            | len u8 (bit 7 set = CAN FD frame) | [flags u8, CAN FD only] | data[len & 0x7F]
//! ```
//!
//! [`UdpTransport`] receives on `bind` and sends to `peer`; datagrams from any other source
//! are ignored. Remote, error and CAN FD frames in a received packet are skipped (counted in
//! [`UdpStats`]); a malformed packet is dropped as a whole and reported once as
//! [`CanError::Packet`]. Frames of one datagram are handed out in packet order from a
//! preallocated queue. The 8-bit sequence number is checked: a jump counts the missing
//! packets in [`UdpStats::lost_packets`].

use super::frame::{CAN_EFF_FLAG, CAN_ERR_FLAG, CAN_RTR_FLAG, CanFrame, CanId};
use super::transport::{CanError, CanTransport};
use std::collections::VecDeque;
use std::io;
use std::net::{SocketAddr, UdpSocket};

/// cannelloni protocol version written and accepted.
pub const CANNELLONI_VERSION: u8 = 2;
/// Opcode of a data packet.
pub const OPCODE_DATA: u8 = 0;
/// Header size in bytes.
pub const HEADER_LEN: usize = 5;
/// Largest datagram we send (fits an Ethernet MTU; cannelloni's default buffer is 1200).
pub const MAX_DATAGRAM: usize = 1200;
/// Bit 7 of the length byte: CAN FD frame.
pub const CANFD_FRAME: u8 = 0x80;

/// Appends one classic frame to a packet body.
pub fn encode_frame(frame: &CanFrame, out: &mut Vec<u8>) {
    out.extend_from_slice(&frame.id().to_raw().to_be_bytes());
    out.push(frame.len() as u8);
    out.extend_from_slice(frame.data());
}

/// Encoded size of a classic frame.
pub fn frame_wire_len(frame: &CanFrame) -> usize {
    5 + frame.len()
}

/// Writes a whole DATA packet (header + frames) into `out` (cleared first).
pub fn encode_packet(seq: u8, frames: &[CanFrame], out: &mut Vec<u8>) -> Result<(), CanError> {
    let count = u16::try_from(frames.len()).map_err(|_| CanError::Send("more than 65535 frames in one packet"))?;
    out.clear();
    out.extend_from_slice(&[CANNELLONI_VERSION, OPCODE_DATA, seq]);
    out.extend_from_slice(&count.to_be_bytes());
    for f in frames {
        encode_frame(f, out);
    }
    Ok(())
}

/// What [`decode_packet`] found besides the frames it passed on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PacketInfo {
    pub seq: u8,
    /// Frames in the packet (the header's count).
    pub count: u16,
    /// Remote, error or CAN FD frames that were skipped.
    pub skipped: u16,
}

/// Decodes a DATA packet, calling `sink` for every classic data frame in order. A malformed
/// packet (wrong version or opcode, truncated, classic length > 8, bytes after the last frame)
/// is an error; frames passed to `sink` before the error was found should then be discarded
/// by the caller (see [`UdpTransport`], which validates first).
pub fn decode_packet(buf: &[u8], mut sink: impl FnMut(CanFrame)) -> Result<PacketInfo, CanError> {
    if buf.len() < HEADER_LEN {
        return Err(CanError::Packet("shorter than the 5-byte header"));
    }
    if buf[0] != CANNELLONI_VERSION {
        return Err(CanError::Packet("version is not 2"));
    }
    if buf[1] != OPCODE_DATA {
        return Err(CanError::Packet("opcode is not DATA (0)"));
    }
    let seq = buf[2];
    let count = u16::from_be_bytes([buf[3], buf[4]]);
    let mut p = HEADER_LEN;
    let mut skipped = 0u16;
    for _ in 0..count {
        if buf.len() < p + 5 {
            return Err(CanError::Packet("truncated frame header"));
        }
        let raw = u32::from_be_bytes([buf[p], buf[p + 1], buf[p + 2], buf[p + 3]]);
        let len_byte = buf[p + 4];
        p += 5;
        let fd = len_byte & CANFD_FRAME != 0;
        let len = usize::from(len_byte & !CANFD_FRAME);
        if fd {
            p += 1; // flags
            if len > 64 {
                return Err(CanError::Packet("CAN FD length above 64"));
            }
        } else if len > 8 {
            return Err(CanError::Packet("classic CAN length above 8"));
        }
        // A remote frame carries its DLC but no data bytes.
        let rtr = raw & CAN_RTR_FLAG != 0;
        let data_len = if rtr { 0 } else { len };
        if buf.len() < p + data_len {
            return Err(CanError::Packet("truncated frame data"));
        }
        if fd || rtr || raw & CAN_ERR_FLAG != 0 {
            skipped += 1;
        } else {
            let id = CanId::from_raw(raw & (CAN_EFF_FLAG | 0x1FFF_FFFF));
            if let Some(f) = CanFrame::new(id, &buf[p..p + data_len]) {
                sink(f);
            }
        }
        p += data_len;
    }
    if p != buf.len() {
        return Err(CanError::Packet("bytes after the last frame"));
    }
    Ok(PacketInfo { seq, count, skipped })
}

/// Counters of a [`UdpTransport`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct UdpStats {
    pub packets_received: u64,
    pub packets_sent: u64,
    pub frames_received: u64,
    /// Packets missing according to the sequence numbers.
    pub lost_packets: u64,
    pub malformed_packets: u64,
    /// Datagrams from an address other than the peer.
    pub foreign_packets: u64,
    /// Remote, error and CAN FD frames skipped.
    pub skipped_frames: u64,
    /// Frames dropped because the receive queue was full.
    pub dropped_frames: u64,
}

/// cannelloni v2 over UDP between `bind` (local) and `peer` (remote).
pub struct UdpTransport {
    socket: UdpSocket,
    bind: SocketAddr,
    peer: SocketAddr,
    tx_seq: u8,
    rx_seq: Option<u8>,
    rx_buf: Box<[u8; 65536]>,
    tx_buf: Vec<u8>,
    queue: VecDeque<CanFrame>,
    stats: UdpStats,
}

/// Receive-queue capacity in frames (a full 1200-byte datagram carries at most 92 frames).
pub const UDP_QUEUE_CAPACITY: usize = 1024;

impl UdpTransport {
    /// Binds a non-blocking socket on `bind`; frames go to `peer`. A bind port of 0 picks a
    /// free port (see [`UdpTransport::local_addr`]).
    pub fn open(bind: SocketAddr, peer: SocketAddr) -> Result<Self, CanError> {
        let socket = UdpSocket::bind(bind).map_err(|source| CanError::Io { what: "binding the UDP socket", source })?;
        socket.set_nonblocking(true).map_err(|source| CanError::Io { what: "making the UDP socket non-blocking", source })?;
        let bind = socket.local_addr().map_err(|source| CanError::Io { what: "reading the UDP socket address", source })?;
        Ok(UdpTransport {
            socket,
            bind,
            peer,
            tx_seq: 0,
            rx_seq: None,
            rx_buf: Box::new([0; 65536]),
            tx_buf: Vec::with_capacity(MAX_DATAGRAM),
            queue: VecDeque::with_capacity(UDP_QUEUE_CAPACITY),
            stats: UdpStats::default(),
        })
    }

    /// The bound address (with the port the OS picked for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.bind
    }

    pub fn peer(&self) -> SocketAddr {
        self.peer
    }

    /// Changes the peer (e.g. after both ends bound to port 0).
    pub fn set_peer(&mut self, peer: SocketAddr) {
        self.peer = peer;
    }

    pub fn stats(&self) -> UdpStats {
        self.stats
    }

    fn send_packet(&mut self, frames: &[CanFrame]) -> Result<(), CanError> {
        encode_packet(self.tx_seq, frames, &mut self.tx_buf)?;
        self.tx_seq = self.tx_seq.wrapping_add(1);
        match self.socket.send_to(&self.tx_buf, self.peer) {
            Ok(_) => {
                self.stats.packets_sent += 1;
                Ok(())
            }
            Err(source) => Err(CanError::Io { what: "sending a cannelloni packet", source }),
        }
    }

    /// Reads one datagram into the queue. `Ok(false)` if none was waiting.
    fn receive_datagram(&mut self) -> Result<bool, CanError> {
        let (n, from) = match self.socket.recv_from(&mut self.rx_buf[..]) {
            Ok(x) => x,
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(false),
            // A previous send to a closed port is reported on some systems on the next read.
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => return Ok(true),
            Err(source) => return Err(CanError::Io { what: "receiving a cannelloni packet", source }),
        };
        if from != self.peer {
            self.stats.foreign_packets += 1;
            return Ok(true);
        }
        let buf = &self.rx_buf[..n];
        // Validate the whole packet before queueing any frame of it.
        if let Err(e) = decode_packet(buf, |_| {}) {
            self.stats.malformed_packets += 1;
            return Err(e);
        }
        let cap = UDP_QUEUE_CAPACITY;
        let (queue, stats) = (&mut self.queue, &mut self.stats);
        let info = decode_packet(buf, |f| {
            if queue.len() < cap {
                queue.push_back(f);
                stats.frames_received += 1;
            } else {
                stats.dropped_frames += 1;
            }
        })?;
        stats.packets_received += 1;
        stats.skipped_frames += u64::from(info.skipped);
        if let Some(prev) = self.rx_seq {
            let gap = info.seq.wrapping_sub(prev).wrapping_sub(1);
            // Treat a backwards jump (reordering, peer restart) as a resync, not as 255 losses.
            if gap < 128 {
                stats.lost_packets += u64::from(gap);
            }
        }
        self.rx_seq = Some(info.seq);
        Ok(true)
    }
}

impl CanTransport for UdpTransport {
    fn send(&mut self, frame: &CanFrame) -> Result<(), CanError> {
        self.send_packet(std::slice::from_ref(frame))
    }

    /// Packs as many frames per datagram as fit in [`MAX_DATAGRAM`] bytes.
    fn send_all(&mut self, frames: &[CanFrame]) -> Result<(), CanError> {
        let mut start = 0;
        while start < frames.len() {
            let mut size = HEADER_LEN;
            let mut end = start;
            while end < frames.len() && size + frame_wire_len(&frames[end]) <= MAX_DATAGRAM {
                size += frame_wire_len(&frames[end]);
                end += 1;
            }
            self.send_packet(&frames[start..end])?;
            start = end;
        }
        Ok(())
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, CanError> {
        loop {
            if let Some(f) = self.queue.pop_front() {
                return Ok(Some(f));
            }
            if !self.receive_datagram()? {
                return Ok(None);
            }
        }
    }

    fn describe(&self) -> String {
        format!("cannelloni/UDP {} -> {}", self.bind, self.peer)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packet_layout_is_cannelloni_v2() {
        let f1 = CanFrame::new(CanId::Standard(0x123), &[0xAA, 0xBB]).unwrap();
        let f2 = CanFrame::new(CanId::Extended(0x1ABC_DEF0), &[]).unwrap();
        let mut buf = Vec::new();
        encode_packet(7, &[f1, f2], &mut buf).unwrap();
        assert_eq!(
            buf,
            [2, 0, 7, 0, 2, 0x00, 0x00, 0x01, 0x23, 2, 0xAA, 0xBB, 0x9A, 0xBC, 0xDE, 0xF0, 0].to_vec(),
            "header 2|0|seq|count BE, can_id BE with EFF bit, len, data"
        );
        let mut got = Vec::new();
        let info = decode_packet(&buf, |f| got.push(f)).unwrap();
        assert_eq!(info, PacketInfo { seq: 7, count: 2, skipped: 0 });
        assert_eq!(got, vec![f1, f2]);
    }

    #[test]
    fn fd_and_remote_frames_are_skipped_and_garbage_rejected() {
        // One CAN FD frame (len 0x80 | 2, flags byte, 2 data bytes), one RTR frame (dlc 4, no
        // data), one classic frame.
        let buf = [2, 0, 1, 0, 3, 0, 0, 0, 5, 0x82, 0x01, 9, 9, 0x40, 0, 0, 6, 4, 0, 0, 0, 7, 1, 0x55];
        let mut got = Vec::new();
        let info = decode_packet(&buf, |f| got.push(f)).unwrap();
        assert_eq!(info.skipped, 2);
        assert_eq!(got, vec![CanFrame::new(CanId::Standard(7), &[0x55]).unwrap()]);
        assert!(matches!(decode_packet(&[2, 0, 0], |_| {}), Err(CanError::Packet(_))));
        assert!(matches!(decode_packet(&[1, 0, 0, 0, 0], |_| {}), Err(CanError::Packet(_))));
        assert!(matches!(decode_packet(&[2, 0, 0, 0, 1, 0, 0, 0, 1, 9], |_| {}), Err(CanError::Packet(_))));
        assert!(matches!(decode_packet(&[2, 0, 0, 0, 0, 0xFF], |_| {}), Err(CanError::Packet(_))));
    }
}
