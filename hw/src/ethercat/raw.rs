//! Linux raw-socket link: ethercrab's `tx_rx_task` (AF_PACKET, needs CAP_NET_RAW) on its
//! own thread.

use super::master::BusError;
use ethercrab::{PduRx, PduTx};

/// Opens `interface` and starts the frame I/O thread; a clear error if the socket cannot be
/// opened (no such interface, or no CAP_NET_RAW).
pub fn spawn_tx_rx(interface: &str, tx: PduTx<'static>, rx: PduRx<'static>) -> Result<(), BusError> {
    let task = ethercrab::std::tx_rx_task(interface, tx, rx).map_err(|e| {
        let hint = if e.kind() == std::io::ErrorKind::PermissionDenied {
            " (raw EtherCAT frames need CAP_NET_RAW: run as root or `setcap cap_net_raw+ep` the binary)"
        } else {
            ""
        };
        BusError::Link { link: format!("raw socket on {interface:?}"), reason: format!("{e}{hint}") }
    })?;
    std::thread::Builder::new()
        .name(format!("ethercat-{interface}"))
        .spawn(move || {
            let _ = futures_lite::future::block_on(task);
        })
        .map_err(|e| BusError::Link { link: interface.into(), reason: format!("cannot start the frame thread: {e}") })?;
    Ok(())
}
