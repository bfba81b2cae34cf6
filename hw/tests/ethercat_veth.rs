//! The raw-socket link end to end: ethercrab's AF_PACKET transport on one end of a veth pair
//! in a private network namespace, the virtual segment answering on the other end.
//!
//! Needs CAP_NET_ADMIN (namespace + veth; CI runs as root) and the `ip` tool; otherwise the
//! test prints why it is skipped and passes.

use gaitflow_hw::ethercat::cia402::DriveState;
use gaitflow_hw::ethercat::raw::serve_segment;
use gaitflow_hw::ethercat::{BusCore, EthercatBusParams, LinkParams, SegmentParams, TickInputs, VirtualSegment};
use nalgebra::SVector;
use std::f64::consts::TAU;
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

type V24 = SVector<f64, 24>;

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip").args(args).output().map_err(|e| format!("cannot run `ip`: {e}"))?;
    if out.status.success() { Ok(()) } else { Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim())) }
}

/// In the calling thread's own network namespace: a veth pair, both ends up.
fn private_veth() -> Result<(), String> {
    // SAFETY: unshare affects only this thread (and what it spawns from now on).
    if unsafe { libc::unshare(libc::CLONE_NEWNET) } != 0 {
        return Err(format!("unshare(CLONE_NEWNET) failed: {} (needs CAP_NET_ADMIN/CAP_SYS_ADMIN)", std::io::Error::last_os_error()));
    }
    ip(&["link", "add", "gfec0", "type", "veth", "peer", "name", "gfec1"])?;
    ip(&["link", "set", "gfec0", "up"])?;
    ip(&["link", "set", "gfec1", "up"])
}

#[test]
fn bus_over_a_veth_pair_reaches_op_and_follows_a_sine() {
    let handle = std::thread::spawn(|| {
        if let Err(why) = private_veth() {
            println!("SKIPPED: {why}");
            return;
        }
        let n = 4;
        let seg = VirtualSegment::new(&SegmentParams { drives: n, ..SegmentParams::default() }).shared();
        let stop = Arc::new(AtomicBool::new(false));
        let server = serve_segment("gfec1", seg.clone(), stop.clone()).unwrap();
        let p = EthercatBusParams {
            link: LinkParams::RawSocket { interface: "gfec0".into() },
            drives: n,
            // Two shared CPU cores under a parallel build: generous timeout and watchdog, the
            // test is about the link, not about real-time behaviour.
            pdu_timeout_us: 50_000,
            watchdog_cycles: 1000,
            ..EthercatBusParams::default()
        };
        let mut core = BusCore::new(&p, 0.001).unwrap();
        core.connect().unwrap();
        let z = V24::zeros();
        let mut e: f64 = 0.0;
        let ticks = 600;
        for k in 0..ticks {
            let t = k as f64 * 0.001;
            let mut th = V24::zeros();
            let mut v = V24::zeros();
            for i in 0..n {
                th[i] = 1.5 * (TAU * t).sin();
                v[i] = 1.5 * TAU * (TAU * t).cos();
            }
            core.tick(&TickInputs { theta_d: &th, theta_dot_ff: &v, torque_ff: &z, sim_theta: None, reset: false });
            if k > 200 {
                let theta = core.conversion().theta(0, f64::from(core.inputs()[0].position_actual));
                e = e.max((th[0] - theta).abs());
            }
        }
        stop.store(true, Ordering::Relaxed);
        let served = server.join().unwrap();
        let c = core.counters;
        println!("veth: {served} frames served, counters {c:?}, max error after 200 ms {e:.4} rad");
        assert!((0..n).all(|i| core.state(i) == DriveState::OperationEnabled));
        assert!(c.lost + c.bad_wkc + c.errors < c.cycles / 20, "{c:?}");
        assert!(e < 0.05, "{e}");
        assert!(served >= 4 * ticks as u64);
    });
    handle.join().unwrap();
}
