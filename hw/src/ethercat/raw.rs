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

/// Serves a virtual segment on a network interface: a thread with an AF_PACKET socket
/// (EtherType 0x88A4) answers every EtherCAT frame arriving on `interface` with the
/// segment's reply, until `stop` is set. Used for the veth integration test and to put
/// simulated drives behind a real NIC (e.g. a second port cabled back to the first).
#[cfg(target_os = "linux")]
pub fn serve_segment(
    interface: &str,
    seg: super::SharedSegment,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> std::io::Result<std::thread::JoinHandle<u64>> {
    serve_segment_timed(interface, seg, stop, None)
}

/// Receive times of the process-data frames a served segment got: the kernel's receive
/// timestamp of each frame (`SIOCGSTAMPNS`, CLOCK_REALTIME, ns) — when the MainDevice's
/// frame arrived, not when the serving thread got to it.
pub type FrameTimes = std::sync::Arc<std::sync::Mutex<Vec<u64>>>;

/// [`serve_segment`], and with `times` the receive time of every process-data frame
/// (frames that advance the segment's cycle counter) is appended to it.
#[cfg(target_os = "linux")]
pub fn serve_segment_timed(
    interface: &str,
    seg: super::SharedSegment,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    times: Option<FrameTimes>,
) -> std::io::Result<std::thread::JoinHandle<u64>> {
    use std::io::Error;
    use std::sync::atomic::Ordering;
    const ETH_P_ECAT: u16 = 0x88A4;
    let name = std::ffi::CString::new(interface).map_err(|_| Error::other("interface name contains NUL"))?;
    // SAFETY: plain libc calls with valid arguments; the fd is closed when the thread ends.
    let (fd, ifindex) = unsafe {
        let ifindex = libc::if_nametoindex(name.as_ptr());
        if ifindex == 0 {
            return Err(Error::last_os_error());
        }
        let fd = libc::socket(libc::AF_PACKET, libc::SOCK_RAW, i32::from(ETH_P_ECAT.to_be()));
        if fd < 0 {
            return Err(Error::last_os_error());
        }
        let mut sll: libc::sockaddr_ll = std::mem::zeroed();
        sll.sll_family = libc::AF_PACKET as u16;
        sll.sll_protocol = ETH_P_ECAT.to_be();
        sll.sll_ifindex = ifindex as i32;
        if libc::bind(fd, &sll as *const libc::sockaddr_ll as *const libc::sockaddr, std::mem::size_of::<libc::sockaddr_ll>() as u32) != 0 {
            let e = Error::last_os_error();
            libc::close(fd);
            return Err(e);
        }
        let tv = libc::timeval { tv_sec: 0, tv_usec: 20_000 };
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_RCVTIMEO,
            &tv as *const libc::timeval as *const libc::c_void,
            std::mem::size_of::<libc::timeval>() as u32,
        );
        (fd, ifindex)
    };
    std::thread::Builder::new().name(format!("ecat-seg-{interface}")).spawn(move || {
        let mut buf = [0u8; 2048];
        let mut reply = [0u8; 2048];
        let mut served = 0u64;
        while !stop.load(Ordering::Relaxed) {
            // SAFETY: buffers are valid for their lengths.
            let mut from: libc::sockaddr_ll = unsafe { std::mem::zeroed() };
            let mut flen = std::mem::size_of::<libc::sockaddr_ll>() as u32;
            let n = unsafe {
                libc::recvfrom(
                    fd,
                    buf.as_mut_ptr() as *mut libc::c_void,
                    buf.len(),
                    0,
                    &mut from as *mut libc::sockaddr_ll as *mut libc::sockaddr,
                    &mut flen,
                )
            };
            if n <= 0 {
                continue;
            }
            if from.sll_pkttype == libc::PACKET_OUTGOING {
                continue; // our own replies
            }
            let stamp = times.as_ref().map(|_| {
                let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
                // SIOCGSTAMPNS (linux/sockios.h, 0x8907; not in the libc crate): the receive
                // time of the last packet read from the socket.
                const SIOCGSTAMPNS: libc::c_ulong = 0x8907;
                // SAFETY: the ioctl writes one timespec.
                let r = unsafe { libc::ioctl(fd, SIOCGSTAMPNS as _, &mut ts as *mut libc::timespec) };
                if r == 0 { ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64 } else { 0 }
            });
            let mut s = seg.lock();
            let before = s.stats.cycles;
            let answer = s.process_frame(&buf[..n as usize], &mut reply);
            let pd = s.stats.cycles != before;
            drop(s);
            if let (Some(t), Some(st), true) = (&times, stamp, pd)
                && let Ok(mut v) = t.lock()
            {
                v.push(st);
            }
            let Some(len) = answer else { continue };
            let mut to: libc::sockaddr_ll = unsafe { std::mem::zeroed() };
            to.sll_family = libc::AF_PACKET as u16;
            to.sll_protocol = ETH_P_ECAT.to_be();
            to.sll_ifindex = ifindex as i32;
            to.sll_halen = 6;
            to.sll_addr[..6].copy_from_slice(&reply[0..6]);
            // SAFETY: as above.
            let sent = unsafe {
                libc::sendto(
                    fd,
                    reply.as_ptr() as *const libc::c_void,
                    len,
                    0,
                    &to as *const libc::sockaddr_ll as *const libc::sockaddr,
                    std::mem::size_of::<libc::sockaddr_ll>() as u32,
                )
            };
            if sent == len as isize {
                served += 1;
            }
        }
        // SAFETY: fd is ours.
        unsafe { libc::close(fd) };
        served
    })
}
