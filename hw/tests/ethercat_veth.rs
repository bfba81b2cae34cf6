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

/// Quantiles of the intervals between consecutive stamps, µs: (count, p50, p99, max).
fn intervals(stamps: &[u64]) -> (usize, f64, f64, f64) {
    let mut d: Vec<u64> = stamps.windows(2).map(|w| w[1].saturating_sub(w[0])).collect();
    d.sort_unstable();
    let q = |p: f64| d.get(((d.len() as f64 - 1.0) * p).round() as usize).map_or(f64::NAN, |&x| x as f64 / 1e3);
    (d.len(), q(0.5), q(0.99), d.last().map_or(f64::NAN, |&x| x as f64 / 1e3))
}

/// The bus block in a real-time run (one thread per rate group, `--time-scale 1`) against
/// the virtual segment on the far end of a veth pair: the interval between the process-data
/// frames the segment receives (kernel receive timestamps), once with the bus in its own
/// 4 kHz group (one cycle per 250 µs) and once with the 1 kHz block running its four cycles
/// back to back. Printed, not asserted (a shared VM is not a real-time host); asserted only
/// that frames flowed and the drives reached OP. The first second is printed on its own: the
/// raw-socket bus opens when the block is prepared, before the runner's release clock starts,
/// so the first second has no burst of releases caught up after the opening (intervals below
/// 100 µs count them: a paced 4 kHz bus has none unless a release came late).
#[test]
fn frame_intervals_on_a_veth_pair_in_real_time() {
    use gaitflow_framework::{RealTimeOptions, Registry, RunOptions, build, load_str};
    use gaitflow_hw::ethercat::raw::serve_segment_timed;
    use std::sync::Mutex;
    let handle = std::thread::spawn(|| {
        if let Err(why) = private_veth() {
            println!("SKIPPED: {why}");
            return;
        }
        // SCHED_FIFO where permitted: the serving thread (the drives' stand-in) at 70, spawned
        // from here and inheriting it; the runner's bus group at 80, the 1 kHz group at 79,
        // and ethercrab's frame thread, spawned when the bus group prepares the bus, inherits 80.
        let param = libc::sched_param { sched_priority: 70 };
        // SAFETY: sets this thread's own policy.
        let fifo = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0;
        if !fifo {
            println!("no SCHED_FIFO ({}): measuring with the default scheduler", std::io::Error::last_os_error());
        }
        let rt = RealTimeOptions { fifo_priority: fifo.then_some(80), ..RealTimeOptions::default() };
        let mut reg = Registry::with_generic_blocks();
        gaitflow_hw::register(&mut reg);
        let seconds = 3.0;
        let mut table = Vec::new();
        for (label, rates, rate, cycles) in [
            (
                "bus group at 4 kHz, 1 cycle per step",
                "{ \"bus\": 4000, \"local\": 1000 }",
                "bus",
                "bus_cycles_per_tick: 1, cycles_per_target: 4",
            ),
            ("1 kHz block, 4 cycles per step (burst)", "{ \"local\": 1000 }", "local", "bus_cycles_per_tick: 4"),
        ] {
            let n = 4;
            let seg = VirtualSegment::new(&SegmentParams { drives: n, ..SegmentParams::default() }).shared();
            let stop = Arc::new(AtomicBool::new(false));
            let times = Arc::new(Mutex::new(Vec::with_capacity(20_000)));
            let server = serve_segment_timed("gfec1", seg.clone(), stop.clone(), Some(times.clone())).unwrap();
            let graph = format!(
                "(rates: {rates}, duration_s: {seconds}, record: Off, blocks: [
                    (name: \"target\", kind: \"Constant\", rate: \"local\"),
                    (name: \"drives\", kind: \"EthercatBus\", rate: \"{rate}\", params: (
                        link: RawSocket(interface: \"gfec0\"), drives: {n}, {cycles},
                        pdu_timeout_us: 50000, watchdog_cycles: 1000)),
                ], wires: [\"target.y -> drives.theta_d\"])"
            );
            let spec = load_str(&graph, "veth.ron", std::path::Path::new("."), &[]).unwrap_or_else(|e| panic!("{e}"));
            let mut p = build(spec, &reg).unwrap_or_else(|e| panic!("{e}"));
            let ticks = p.default_ticks(seconds);
            let (report, _) = p.run_realtime::<std::io::Sink>(ticks, None, &RunOptions::default(), &rt).unwrap_or_else(|e| panic!("{e}"));
            stop.store(true, Ordering::Relaxed);
            server.join().unwrap();
            let stamps = times.lock().unwrap().clone();
            assert!(stamps.len() > 1000, "{label}: only {} process-data frames", stamps.len());
            // The stamps of the run's cycles: the frames after the opening (the last frame
            // of the opening, OP reached, is followed by the first release 2 ms later).
            let t0 = *stamps.first().unwrap();
            let t_end = *stamps.last().unwrap();
            let first_s = t0 + 1_000_000_000;
            let from = t_end.saturating_sub(((seconds - 1.0) * 1e9) as u64);
            let first: Vec<u64> = stamps.iter().copied().filter(|&t| t <= first_s).collect();
            let steady: Vec<u64> = stamps.iter().copied().filter(|&t| t >= from).collect();
            let summary = report.summaries.iter().map(|(b, s)| format!("{b}: {s}")).collect::<Vec<_>>().join("; ");
            println!("{label}: {} frames in total; {summary}", stamps.len());
            assert!(seg.lock().al_state(0) == Some(0x08), "{label}: drive 0 not in OP");
            for (window, st) in [("first 1 s", &first), (&*format!("last {:.0} s", seconds - 1.0), &steady)] {
                let (k, p50, p99, max) = intervals(st);
                let short = st.windows(2).filter(|w| w[1].saturating_sub(w[0]) < 100_000).count();
                table.push(format!("| {label} | {window} | {k} | {short} | {p50:.1} | {p99:.1} | {max:.1} |"));
            }
        }
        println!("\nframe interval on the veth link, {seconds} s at --time-scale 1{}, µs:", if fifo { ", SCHED_FIFO 80" } else { "" });
        println!("| timing | window | intervals | of them < 100 µs | p50 | p99 | max |\n|---|---|---|---|---|---|---|");
        for row in &table {
            println!("{row}");
        }
    });
    handle.join().unwrap();
}
