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
