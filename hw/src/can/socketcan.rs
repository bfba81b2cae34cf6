//! Linux SocketCAN transport (the `socketcan` crate, raw CAN socket, non-blocking).
//!
//! Opening an interface that does not exist, or on a kernel without CAN support, fails with a
//! [`CanError::Open`] naming the interface, what the OS error means and how to create a
//! virtual interface for tests. Remote and error frames are skipped. On other platforms
//! [`SocketCanTransport::open`] returns [`CanError::Unsupported`].

use super::frame::CanFrame;
use super::transport::{CanError, CanTransport};

/// A raw SocketCAN socket on one interface.
pub struct SocketCanTransport {
    interface: String,
    #[cfg(target_os = "linux")]
    socket: socketcan::CanSocket,
}

/// What an OS error on opening a CAN socket usually means.
#[cfg(any(target_os = "linux", test))]
fn open_reason(e: &std::io::Error) -> &'static str {
    match e.raw_os_error() {
        Some(19) => "no such CAN interface (ENODEV); create one, e.g. `ip link add dev vcan0 type vcan && ip link set vcan0 up`",
        Some(97) => "the kernel has no CAN address family (EAFNOSUPPORT); load the `can` and `can_raw` modules",
        Some(93) => "the kernel has no raw CAN protocol (EPROTONOSUPPORT); load the `can_raw` module",
        Some(100) => "the interface is down (ENETDOWN); `ip link set <interface> up`",
        Some(1) | Some(13) => "permission denied",
        _ => "the OS refused",
    }
}

impl SocketCanTransport {
    /// Opens `interface` (e.g. `can0`, `vcan0`) non-blocking.
    #[cfg(target_os = "linux")]
    pub fn open(interface: &str) -> Result<Self, CanError> {
        use socketcan::Socket;
        let err = |source: std::io::Error| CanError::Open { interface: interface.to_string(), reason: open_reason(&source), source };
        let socket = socketcan::CanSocket::open(interface).map_err(err)?;
        socket.set_nonblocking(true).map_err(err)?;
        Ok(SocketCanTransport { interface: interface.to_string(), socket })
    }

    /// SocketCAN exists only on Linux.
    #[cfg(not(target_os = "linux"))]
    pub fn open(interface: &str) -> Result<Self, CanError> {
        Err(CanError::Unsupported { interface: interface.to_string() })
    }

    pub fn interface(&self) -> &str {
        &self.interface
    }
}

#[cfg(target_os = "linux")]
impl CanTransport for SocketCanTransport {
    fn send(&mut self, frame: &CanFrame) -> Result<(), CanError> {
        use socketcan::{EmbeddedFrame, Socket};
        let f = socketcan::CanFrame::new(embedded_can::Id::from(frame.id()), frame.data())
            .ok_or(CanError::Send("frame rejected by socketcan"))?;
        self.socket.write_frame(&f).map_err(|source| CanError::Io { what: "writing a SocketCAN frame", source })
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, CanError> {
        use socketcan::{EmbeddedFrame, Socket};
        loop {
            match self.socket.read_frame() {
                Ok(socketcan::CanFrame::Data(d)) => return Ok(CanFrame::new(d.id().into(), d.data())),
                Ok(_) => continue, // remote / error frame
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(None),
                Err(source) => return Err(CanError::Io { what: "reading a SocketCAN frame", source }),
            }
        }
    }

    fn describe(&self) -> String {
        format!("SocketCAN {}", self.interface)
    }
}

#[cfg(not(target_os = "linux"))]
impl CanTransport for SocketCanTransport {
    fn send(&mut self, _frame: &CanFrame) -> Result<(), CanError> {
        Err(CanError::Unsupported { interface: self.interface.clone() })
    }
    fn try_recv(&mut self) -> Result<Option<CanFrame>, CanError> {
        Err(CanError::Unsupported { interface: self.interface.clone() })
    }
    fn describe(&self) -> String {
        format!("SocketCAN {} (unsupported)", self.interface)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reasons_name_the_fix() {
        assert!(open_reason(&std::io::Error::from_raw_os_error(19)).contains("vcan0"));
        assert!(open_reason(&std::io::Error::from_raw_os_error(97)).contains("can_raw"));
    }
}
