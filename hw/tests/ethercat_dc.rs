//! Distributed clocks through ethercrab against the virtual segment's emulated DC registers:
//! the configuration sequence a MainDevice runs (receive-time latch, system time offsets and
//! transmission delays, static drift compensation, SYNC0 cycle / start time / activation),
//! the reference clock's time distributed in every cycle, and the SYNC0 pulses the
//! configured drives then generate; the sync-manager parameters 0x1C32/0x1C33 each drive
//! received over CoE; DC requested of drives without DC support is refused with the reason.

use gaitflow_hw::ethercat::cia402::{DriveState, next_controlword, sync_type};
use gaitflow_hw::ethercat::{
    BusMaster, BusOptions, CycleOutcome, DcOptions, DriveInputs, DriveOutputs, Link, SegmentParams, VirtualSegment,
};
use std::time::Duration;

const N: usize = 6;
const CYCLE_NS: u64 = 250_000;
const ITER: u32 = 200;

fn dc_options() -> DcOptions {
    DcOptions {
        sync0_period: Duration::from_nanos(CYCLE_NS),
        sync0_shift: Duration::from_nanos(50_000),
        start_delay: Duration::from_millis(100),
        static_sync_iterations: ITER,
    }
}

#[test]
fn sync0_is_configured_on_every_drive_and_pulses_with_the_bus_cycle() {
    let seg = VirtualSegment::new(&SegmentParams { drives: N, distributed_clocks: true, ..SegmentParams::default() }).shared();
    let mut bus =
        BusMaster::open(Link::Virtual(seg.clone()), &BusOptions { drives: N, dc: Some(dc_options()), ..BusOptions::default() }).unwrap();
    assert!(bus.has_dc());
    let configured: Vec<_> = {
        let s = seg.lock();
        (0..N).map(|i| s.dc(i).expect("DC emulated")).collect()
    };
    for (i, d) in configured.iter().enumerate() {
        println!("drive {i}: {d:?}");
        assert_eq!(d.activation, 0x03, "drive {i}: cyclic operation + SYNC0 activated");
        assert_eq!(u64::from(d.sync0_cycle_ns), CYCLE_NS, "drive {i}: SYNC0 cycle");
        assert_eq!(d.start_time_ns % CYCLE_NS, 0, "drive {i}: the first pulse on a whole cycle");
        assert!(d.start_time_ns > d.system_time_ns, "drive {i}: the first pulse lies ahead");
        assert!(d.latches >= 1, "drive {i}: receive times latched");
        assert_eq!(d.sync0_pulses, 0);
    }
    // The reference clock (the first drive) is read by the drift compensation; every other
    // drive gets its time written ITER times.
    assert!(configured[0].system_time_reads >= u64::from(ITER), "{:?}", configured[0]);
    for d in &configured[1..] {
        assert!(d.system_time_writes >= u64::from(ITER), "{d:?}");
    }
    // One system time: the offsets make the drives' clocks (1 ms apart locally) agree, and
    // the delays grow along the line.
    let t0 = configured[0].system_time_ns as i128;
    for (i, d) in configured.iter().enumerate() {
        let skew = d.system_time_ns as i128 - t0;
        assert!(skew.abs() < 10_000, "drive {i}: system time {skew} ns off the reference");
    }
    for w in configured.windows(2) {
        assert!(w[1].transmission_delay_ns > w[0].transmission_delay_ns, "delays along the line: {w:?}");
    }
    // Cycles: the segment's clock advances one bus cycle per process-data frame, so SYNC0
    // pulses start after the 100 ms start delay (400 cycles) and then come once per cycle.
    let mut out = vec![DriveOutputs::default(); N];
    let mut inp = vec![DriveInputs::default(); N];
    let mut op = vec![false; N];
    let cycles = 1000u64;
    let mut last_time = None;
    for _ in 0..cycles {
        for i in 0..N {
            let st = DriveState::from_statusword(inp[i].statusword);
            out[i].controlword = next_controlword(st, true, false, false, out[i].controlword);
            out[i].target_position = inp[i].position_actual;
        }
        assert_eq!(bus.cycle(&out, &mut inp, &mut op), CycleOutcome::Ok);
        let t = bus.dc_system_time_ns().expect("the reference time comes back every cycle");
        if let Some(l) = last_time {
            assert_eq!(t - l, CYCLE_NS, "reference clock advances one cycle per cycle");
        }
        last_time = Some(t);
    }
    assert!(op.iter().all(|&o| o));
    assert!(inp.iter().all(|d| DriveState::from_statusword(d.statusword) == DriveState::OperationEnabled));
    let s = seg.lock();
    for (i, before) in configured.iter().enumerate() {
        let d = s.dc(i).unwrap();
        let elapsed = d.system_time_ns - before.system_time_ns;
        let expect = (d.system_time_ns - d.start_time_ns) / CYCLE_NS + 1;
        println!("drive {i}: {} SYNC0 pulses after {cycles} cycles ({elapsed} ns)", d.sync0_pulses);
        assert_eq!(d.sync0_pulses, expect);
        assert!((595..=605).contains(&d.sync0_pulses), "drive {i}: {} pulses, expected ≈ 1000 − 400", d.sync0_pulses);
        assert!(d.system_time_writes >= before.system_time_writes + cycles || i == 0);
    }
}

#[test]
fn every_drive_gets_dc_sync0_and_the_bus_cycle_in_its_sync_manager_parameters() {
    let seg = VirtualSegment::new(&SegmentParams { drives: N, distributed_clocks: true, ..SegmentParams::default() }).shared();
    let before: Vec<_> = (0..N).map(|i| seg.lock().drive(i).unwrap()).collect();
    assert!(before.iter().all(|d| d.sync_outputs.sync_type == sync_type::SM && d.sync_inputs.sync_type == sync_type::SM2_EVENT));
    let _bus =
        BusMaster::open(Link::Virtual(seg.clone()), &BusOptions { drives: N, dc: Some(dc_options()), ..BusOptions::default() }).unwrap();
    for i in 0..N {
        let d = seg.lock().drive(i).unwrap();
        println!("drive {i}: 0x1C32 {:?}, 0x1C33 {:?}", d.sync_outputs, d.sync_inputs);
        for sp in [d.sync_outputs, d.sync_inputs] {
            assert_eq!(sp.sync_type, sync_type::DC_SYNC0, "drive {i}");
            assert_eq!(u64::from(sp.cycle_ns), CYCLE_NS, "drive {i}");
            assert_eq!(sp.writes, 2, "drive {i}: type and cycle time written once each");
        }
    }
    // Without distributed clocks nothing is written: the drives stay SM-synchronous.
    let seg = VirtualSegment::new(&SegmentParams { drives: 2, distributed_clocks: true, ..SegmentParams::default() }).shared();
    let _bus = BusMaster::open(Link::Virtual(seg.clone()), &BusOptions { drives: 2, ..BusOptions::default() }).unwrap();
    let d = seg.lock().drive(1).unwrap();
    assert_eq!((d.sync_outputs.sync_type, d.sync_outputs.writes, d.sync_inputs.writes), (sync_type::SM, 0, 0));
}

#[test]
fn a_drive_that_refuses_the_sync_mode_stops_the_opening_with_a_clear_error() {
    let seg = VirtualSegment::new(&SegmentParams { drives: 4, distributed_clocks: true, no_dc_sync: vec![2], ..SegmentParams::default() })
        .shared();
    let err = BusMaster::open(Link::Virtual(seg), &BusOptions { drives: 4, dc: Some(dc_options()), ..BusOptions::default() })
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    println!("{err}");
    assert!(
        err.starts_with("EtherCAT SubDevice 2 (gaitflow virtual CiA402 drive): refused synchronization type DC SYNC0 (2) in 0x1C32:01"),
        "{err}"
    );
    assert!(err.contains("0x06090030") || err.to_lowercase().contains("range"), "the SDO abort is named: {err}");
    // A cycle time below the drive's minimum (125 µs) is refused too.
    let seg = VirtualSegment::new(&SegmentParams { drives: 2, distributed_clocks: true, ..SegmentParams::default() }).shared();
    let fast = DcOptions { sync0_period: Duration::from_micros(100), sync0_shift: Duration::ZERO, ..dc_options() };
    let err = BusMaster::open(Link::Virtual(seg), &BusOptions { drives: 2, cycle_s: 0.0001, dc: Some(fast), ..BusOptions::default() })
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    println!("{err}");
    assert!(err.contains("refused the cycle time 100000 ns in 0x1C32:02"), "{err}");
}

#[test]
fn distributed_clocks_on_drives_without_dc_support_are_refused() {
    let seg = VirtualSegment::new(&SegmentParams { drives: 2, ..SegmentParams::default() }).shared();
    let err = BusMaster::open(Link::Virtual(seg), &BusOptions { drives: 2, dc: Some(dc_options()), ..BusOptions::default() })
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    println!("{err}");
    // The drives' sync-manager parameters refuse DC SYNC0 before ethercrab would find no DC
    // support in the ESCs.
    assert!(err.contains("refused synchronization type DC SYNC0 (2) in 0x1C32:01"), "{err}");
}

#[test]
fn the_bus_block_runs_on_sync0_when_distributed_clocks_are_on() {
    use gaitflow_framework::testing::{Harness, HarnessOptions};
    use gaitflow_hw::ethercat::EthercatBus;
    let params = "(drives: 3, bus_cycles_per_tick: 1, cycles_per_target: 4, distributed_clocks: true,
        sync0_shift_us: 50, dc_static_sync_iterations: 50, link: Virtual((drives: 3)))";
    let mut h = Harness::with::<EthercatBus>(
        params,
        HarnessOptions { base_rate_hz: 4000, period_ticks: Some(1), dir: std::path::PathBuf::from("."), seed: 0 },
    )
    .unwrap();
    let ok = h.output::<bool>("bus_ok");
    let st = h.output::<[u8; 24]>("drive_state");
    for _ in 0..200 {
        h.step();
    }
    assert!(h.get(&ok));
    assert_eq!(h.get(&st)[..3], [4, 4, 4], "operation enabled");
    let bad = Harness::with::<EthercatBus>(
        "(drives: 3, distributed_clocks: true, sync0_shift_us: 300, link: Virtual((drives: 3)))",
        HarnessOptions { base_rate_hz: 1000, period_ticks: Some(1), dir: std::path::PathBuf::from("."), seed: 0 },
    )
    .err()
    .unwrap_or_default();
    assert!(bad.contains("sync0_shift_us"), "{bad}");
}

/// Drives `cycles` bus cycles of a 2-drive segment whose DC clock runs `drift_ppm` fast
/// against a simulated host clock; each frame is sent at the host time the release clock
/// gives (k periods, plus the release clock's offset, plus a deterministic ±5 µs wake-up
/// jitter). With `follow`, every measured SYNC0 phase error goes through the runner's
/// `PhaseLock`, as in a paced real-time run. Returns the phase errors, ns, and the offset.
fn simulated_run(drift_ppm: f64, cycles: u64, follow: bool) -> (Vec<i64>, i64) {
    use gaitflow_framework::rt::PhaseLock;
    use gaitflow_hw::ethercat::SegmentClock;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicU64, Ordering};
    let host = Arc::new(AtomicU64::new(5_000_000_000));
    let mut seg = VirtualSegment::new(&SegmentParams {
        drives: 2,
        distributed_clocks: true,
        clock: SegmentClock::Host(drift_ppm),
        ..SegmentParams::default()
    });
    let h = host.clone();
    seg.set_host_time_source(move || h.load(Ordering::Relaxed));
    let seg = seg.shared();
    let dc = DcOptions { static_sync_iterations: 20, start_delay: Duration::from_millis(1), ..dc_options() };
    let mut bus = BusMaster::open(Link::Virtual(seg.clone()), &BusOptions { drives: 2, dc: Some(dc), ..BusOptions::default() }).unwrap();
    let mut lock = PhaseLock::new(CYCLE_NS);
    let (out, mut inp, mut op) = (vec![DriveOutputs::default(); 2], vec![DriveInputs::default(); 2], vec![false; 2]);
    let t0 = host.load(Ordering::Relaxed) + 10_000_000;
    let mut rng: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut errors = Vec::with_capacity(cycles as usize);
    for k in 0..cycles {
        rng = rng.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        let jitter = (rng >> 33) % 10_000;
        host.store((t0 + k * CYCLE_NS + jitter).saturating_add_signed(lock.offset_ns()), Ordering::Relaxed);
        assert_eq!(bus.cycle(&out, &mut inp, &mut op), CycleOutcome::Ok);
        let e = bus.sync0_phase_error_ns().expect("a host-clock segment reports the phase");
        errors.push(e);
        if follow {
            lock.update(e);
        }
    }
    (errors, lock.offset_ns())
}

/// The bus cycles follow SYNC0 through a long run with a drifting clock: 60 simulated
/// seconds (240 000 cycles) with the drives' clock 100 ppm fast — 6 ms, 24 whole cycles of
/// slip — the phase error stays within the wake-up jitter once locked, and the release
/// clock's offset took up the drift. Without following, the same run slips through every
/// phase.
#[test]
fn the_release_clock_follows_sync0_over_a_long_run_with_a_drifting_clock() {
    let cycles = 240_000;
    let (errors, offset) = simulated_run(100.0, cycles, true);
    let locked = &errors[4000..];
    let max = locked.iter().map(|e| e.unsigned_abs()).max().unwrap();
    let mean = locked.iter().sum::<i64>() as f64 / locked.len() as f64;
    let drift_ns = (cycles * CYCLE_NS) as f64 * 100e-6;
    println!(
        "following: first error {} µs, after 1 s max |e| {:.2} µs, mean {:.2} µs; offset {:.1} µs (drift {:.1} µs)",
        errors[0] as f64 / 1e3,
        max as f64 / 1e3,
        mean / 1e3,
        offset as f64 / 1e3,
        drift_ns / 1e3
    );
    // The ±5 µs jitter around its mean, plus the drift's steady error (25 ns/cycle / gain).
    assert!(max < 8_000, "phase error up to {max} ns after locking");
    // The release clock took up the initial phase (which depends on how many frames the
    // opening took) and the drift (earlier: the drives' clock runs fast), to within the
    // jitter of the first frame and the steady error.
    let expected = -(errors[0] as f64 + drift_ns);
    assert!((offset as f64 - expected).abs() < 15_000.0, "offset {offset} ns, expected {expected} (initial phase and drift)");
    let (free, _) = simulated_run(100.0, cycles, false);
    let spread = free.iter().max().unwrap() - free.iter().min().unwrap();
    println!("not following: the phase error spans {:.1} µs of the 250 µs cycle", spread as f64 / 1e3);
    assert!(spread > 200_000, "without following, the frames slip through the SYNC0 cycle ({spread} ns)");
}

/// The same through the real-time runner: the bus in its 4 kHz group against a virtual
/// segment whose DC clock follows the host's monotonic clock 500 ppm fast, 3 s at
/// `--time-scale 1`. The release clock's offset and the phase errors are printed; asserted
/// only that the runner applied the block's reports and moved its clock earlier (the drives'
/// clock runs fast), which no machine load reverses.
#[test]
fn a_real_time_run_follows_a_drifting_sync0() {
    use gaitflow_framework::{RealTimeOptions, Registry, RunOptions, build, load_str};
    let mut reg = Registry::with_generic_blocks();
    gaitflow_hw::register(&mut reg);
    let seconds = 3.0;
    let graph = format!(
        "(rates: {{ \"bus\": 4000, \"local\": 1000 }}, duration_s: {seconds}, record: Off, blocks: [
            (name: \"target\", kind: \"Constant\", rate: \"local\"),
            (name: \"drives\", kind: \"EthercatBus\", rate: \"bus\", params: (
                drives: 2, bus_cycles_per_tick: 1, cycles_per_target: 4, distributed_clocks: true,
                sync0_shift_us: 50, dc_static_sync_iterations: 50, watchdog_cycles: 1000,
                link: Virtual((drives: 2, clock: Host(500.0))))),
        ], wires: [\"target.y -> drives.theta_d\"])"
    );
    let spec = load_str(&graph, "drift.ron", std::path::Path::new("."), &[]).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &reg).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.default_ticks(seconds);
    let (report, _) = p.run_realtime::<std::io::Sink>(ticks, None, &RunOptions::default(), &RealTimeOptions::default()).unwrap();
    println!("{report}");
    let bus = report.groups.iter().find(|g| g.name == "bus").unwrap();
    let (corrections, offset_us) = bus.clock.expect("the bus group's reports moved the release clock");
    assert!(corrections > 1000, "{corrections} corrections");
    assert!(offset_us < 0.0, "the drives' clock runs fast: releases come earlier ({offset_us} µs)");
    assert!(report.groups.iter().filter(|g| g.clock.is_some()).count() == 1, "one group owns the clock");
}
