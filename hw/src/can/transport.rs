//! The CAN transport abstraction and its selection from block params.
//!
//! A [`CanTransport`] sends and polls classic CAN frames without blocking. Three
//! implementations: [`InMemoryBus`](super::InMemoryBus) endpoints (deterministic, for tests
//! and simulation), [`UdpTransport`](super::UdpTransport) (cannelloni v2 over UDP, e.g. to a
//! cannelloni gateway in front of the robot's CAN bus) and
//! [`SocketCanTransport`](super::SocketCanTransport) (Linux SocketCAN).

use super::frame::CanFrame;
use serde::{Deserialize, Serialize};
use std::io;

/// Why a transport could not be opened or failed.
#[derive(Debug, thiserror::Error)]
pub enum CanError {
    /// A SocketCAN interface could not be opened.
    #[error("cannot open SocketCAN interface {interface:?}: {reason} ({source})")]
    Open {
        interface: String,
        /// What the OS error means here (e.g. "no such CAN interface").
        reason: &'static str,
        #[source]
        source: io::Error,
    },
    /// SocketCAN was requested on a platform without it.
    #[error("SocketCAN interface {interface:?} requested, but SocketCAN exists only on Linux")]
    Unsupported { interface: String },
    /// A socket operation failed.
    #[error("{what}: {source}")]
    Io {
        what: &'static str,
        #[source]
        source: io::Error,
    },
    /// An address param did not parse.
    #[error("{what} address {text:?} is not a socket address (expected e.g. \"127.0.0.1:20000\")")]
    Address { what: &'static str, text: String },
    /// A received cannelloni packet was malformed (the packet is dropped).
    #[error("malformed cannelloni packet: {0}")]
    Packet(&'static str),
    /// The receive queue of an endpoint overflowed: `dropped` frames were lost since the last poll.
    #[error("receive queue overflow: {dropped} frames dropped")]
    Overrun { dropped: u64 },
    /// A frame cannot be sent on this transport (e.g. too many for one datagram).
    #[error("cannot send: {0}")]
    Send(&'static str),
}

/// A non-blocking CAN frame transport.
pub trait CanTransport: Send {
    /// Queues one frame for sending.
    fn send(&mut self, frame: &CanFrame) -> Result<(), CanError>;

    /// Sends several frames (a UDP transport packs them into one datagram).
    fn send_all(&mut self, frames: &[CanFrame]) -> Result<(), CanError> {
        frames.iter().try_for_each(|f| self.send(f))
    }

    /// The next received frame, `Ok(None)` if none is waiting. Never blocks.
    fn try_recv(&mut self) -> Result<Option<CanFrame>, CanError>;

    /// A short description for messages (`"udp 127.0.0.1:20000 -> 127.0.0.1:20001"`).
    fn describe(&self) -> String;
}

/// Which transport a block uses (block param `transport`).
///
/// RON: `InMemory(name: "sensors")`, `Udp(bind: "0.0.0.0:20000", peer: "192.168.0.20:20000")`,
/// `SocketCan(interface: "can0")`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum TransportParams {
    /// An endpoint on the process-wide in-memory bus `name` (see
    /// [`InMemoryBus::named`](super::InMemoryBus::named)).
    InMemory { name: String },
    /// cannelloni v2 over UDP: receive on `bind`, send to (and accept only from) `peer`.
    Udp { bind: String, peer: String },
    /// A Linux SocketCAN interface (`can0`, `vcan0`).
    SocketCan { interface: String },
}

impl Default for TransportParams {
    fn default() -> Self {
        TransportParams::InMemory { name: "can0".into() }
    }
}

impl TransportParams {
    /// Opens the transport. Errors name the interface or address and the reason.
    pub fn open(&self) -> Result<Box<dyn CanTransport>, CanError> {
        Ok(match self {
            TransportParams::InMemory { name } => Box::new(super::InMemoryBus::named(name).endpoint()),
            TransportParams::Udp { bind, peer } => {
                let b = bind.parse().map_err(|_| CanError::Address { what: "bind", text: bind.clone() })?;
                let p = peer.parse().map_err(|_| CanError::Address { what: "peer", text: peer.clone() })?;
                Box::new(super::UdpTransport::open(b, p)?)
            }
            TransportParams::SocketCan { interface } => Box::new(super::SocketCanTransport::open(interface)?),
        })
    }
}

impl TransportParams {
    /// Checks what can be checked without opening (addresses parse, a name is given), so
    /// that a graph with a bad transport fails to build while `gaitflow check` opens nothing.
    pub fn validate(&self) -> Result<(), CanError> {
        match self {
            TransportParams::InMemory { .. } => {}
            TransportParams::Udp { bind, peer } => {
                bind.parse::<std::net::SocketAddr>().map_err(|_| CanError::Address { what: "bind", text: bind.clone() })?;
                peer.parse::<std::net::SocketAddr>().map_err(|_| CanError::Address { what: "peer", text: peer.clone() })?;
            }
            TransportParams::SocketCan { .. } => {}
        }
        Ok(())
    }

    fn describe(&self) -> String {
        match self {
            TransportParams::InMemory { name } => format!("in-memory bus {name:?}"),
            TransportParams::Udp { bind, peer } => format!("udp {bind} -> {peer}"),
            TransportParams::SocketCan { interface } => format!("SocketCAN {interface}"),
        }
    }
}

/// A transport opened when the block is prepared (before the run's first release, see
/// `Block::prepare`), not when the graph is built: until then it receives nothing and
/// refuses to send.
pub struct DeferredTransport {
    params: TransportParams,
    open: Option<Box<dyn CanTransport>>,
}

impl DeferredTransport {
    /// Validates the params (see [`TransportParams::validate`]); opens nothing.
    pub fn new(params: TransportParams) -> Result<DeferredTransport, CanError> {
        params.validate()?;
        Ok(DeferredTransport { params, open: None })
    }

    /// Opens the transport unless it is open already.
    pub fn open(&mut self) -> Result<(), CanError> {
        if self.open.is_none() {
            self.open = Some(self.params.open()?);
        }
        Ok(())
    }

    pub fn is_open(&self) -> bool {
        self.open.is_some()
    }
}

impl CanTransport for DeferredTransport {
    fn send(&mut self, frame: &CanFrame) -> Result<(), CanError> {
        match &mut self.open {
            Some(t) => t.send(frame),
            None => Err(CanError::Send("the transport is not open yet (the block was not prepared)")),
        }
    }
    fn send_all(&mut self, frames: &[CanFrame]) -> Result<(), CanError> {
        match &mut self.open {
            Some(t) => t.send_all(frames),
            None => Err(CanError::Send("the transport is not open yet (the block was not prepared)")),
        }
    }
    fn try_recv(&mut self) -> Result<Option<CanFrame>, CanError> {
        match &mut self.open {
            Some(t) => t.try_recv(),
            None => Ok(None),
        }
    }
    fn describe(&self) -> String {
        match &self.open {
            Some(t) => t.describe(),
            None => format!("{} (not opened)", self.params.describe()),
        }
    }
}

/// Outcome of [`drain`].
#[derive(Debug, Default)]
pub struct Drained {
    /// Frames received.
    pub frames: usize,
    /// The transport error that ended the poll early, if any.
    pub error: Option<CanError>,
}

/// Receives up to `max` frames, handing each to `f`. Stops at the first error (the rest is
/// received on the next call). Allocation-free unless the transport's error allocates.
pub fn drain(t: &mut dyn CanTransport, max: usize, mut f: impl FnMut(&CanFrame)) -> Drained {
    let mut d = Drained::default();
    while d.frames < max {
        match t.try_recv() {
            Ok(Some(frame)) => {
                d.frames += 1;
                f(&frame);
            }
            Ok(None) => break,
            Err(e) => {
                d.error = Some(e);
                break;
            }
        }
    }
    d
}
