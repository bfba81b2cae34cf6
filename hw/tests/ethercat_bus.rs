//! The ethercrab MainDevice against the virtual segment: discovery, CoE PDO configuration,
//! OP, and cyclic exchange with CiA 402 drives (through the real ethercrab stack).

use gaitflow_hw::ethercat::cia402::{DriveState, next_controlword};
use gaitflow_hw::ethercat::{BusMaster, BusOptions, CycleOutcome, DriveInputs, DriveOutputs, Link, SegmentParams, VirtualSegment};

fn open(n: usize) -> (BusMaster, gaitflow_hw::ethercat::SharedSegment) {
    let seg = VirtualSegment::new(&SegmentParams { drives: n, ..SegmentParams::default() }).shared();
    let bus = BusMaster::open(Link::Virtual(seg.clone()), &BusOptions { drives: n, ..BusOptions::default() }).unwrap();
    (bus, seg)
}

#[test]
fn drives_reach_op_with_the_csp_mapping_and_enable() {
    let n = 4;
    let (mut bus, seg) = open(n);
    {
        let s = seg.lock();
        for i in 0..n {
            let st = s.esc_stats(i).unwrap();
            println!("drive {i}: AL {:#04x}, {:?}, name {:?}", s.al_state(i).unwrap(), st, bus.names[i]);
            assert_eq!(s.al_state(i), Some(0x08), "drive {i} in OP");
            assert!(st.sdo_requests >= 20, "PDO mapping written and read over CoE");
            assert_eq!(st.sdo_aborts, 0);
        }
    }
    let mut out = vec![DriveOutputs::default(); n];
    let mut inp = vec![DriveInputs::default(); n];
    let mut op = vec![false; n];
    for _ in 0..10 {
        for i in 0..n {
            let st = DriveState::from_statusword(inp[i].statusword);
            out[i].controlword = next_controlword(st, true, false, false, out[i].controlword);
            out[i].target_position = inp[i].position_actual;
        }
        let r = bus.cycle(&out, &mut inp, &mut op);
        assert_eq!(r, CycleOutcome::Ok);
    }
    for i in 0..n {
        println!("drive {i}: statusword {:#06x} mode {}", inp[i].statusword, inp[i].mode_display);
        assert_eq!(DriveState::from_statusword(inp[i].statusword), DriveState::OperationEnabled);
        assert_eq!(inp[i].mode_display, 8, "CSP");
        assert!(op[i]);
    }
}

// ---------------------------------------------------------------------------------------
// The bus logic (BusCore) against the virtual segment: 1 kHz ticks, 4 bus cycles per tick.

use gaitflow_hw::ethercat::bus_block::reason;
use gaitflow_hw::ethercat::{BusCore, EthercatBusParams, LinkParams, TickInputs};
use nalgebra::SVector;
use std::f64::consts::TAU;

type V24 = SVector<f64, 24>;
const N: usize = 4;
const DT: f64 = 0.001;

fn core(n: usize) -> BusCore {
    let p = EthercatBusParams {
        link: LinkParams::Virtual(SegmentParams { drives: n, ..SegmentParams::default() }),
        drives: n,
        ..EthercatBusParams::default()
    };
    BusCore::new(&p, DT).unwrap()
}

struct Sine {
    amp: f64,
    f_hz: f64,
    ff: bool,
}

impl Sine {
    fn at(&self, t: f64) -> (V24, V24) {
        let w = TAU * self.f_hz;
        let mut th = V24::zeros();
        let mut v = V24::zeros();
        for i in 0..N {
            let phase = i as f64 * 0.3;
            th[i] = self.amp * (w * t + phase).sin();
            if self.ff {
                v[i] = self.amp * w * (w * t + phase).cos();
            }
        }
        (th, v)
    }
}

fn tick(c: &mut BusCore, th: &V24, v: &V24, reset: bool) -> gaitflow_hw::ethercat::bus_block::TickResult {
    let z = V24::zeros();
    c.tick(&TickInputs { theta_d: th, theta_dot_ff: v, torque_ff: &z, sim_theta: None, reset })
}

/// Max |θ_d(t) − θ(t)| over ticks `from..to` (motor rad), for drive 0.
fn run_sine(c: &mut BusCore, s: &Sine, from: usize, to: usize, t0: usize) -> f64 {
    let mut e: f64 = 0.0;
    for k in t0..t0 + to {
        let t = k as f64 * DT;
        let (th, v) = s.at(t);
        tick(c, &th, &v, false);
        if k - t0 >= from {
            let theta = c.conversion().theta(0, f64::from(c.inputs()[0].position_actual));
            e = e.max((th[0] - theta).abs());
        }
    }
    e
}

#[test]
fn sine_in_csp_is_followed_with_the_servo_lag_of_section_3_3_3() {
    // Thesis 3.3.3: the joint servo tracks with e ≈ k_e θ̇_d, k_e = 0.005 s (the drives' τ).
    // Here: θ_d = A sin(ωt), A = 2 rad motor side, f = 1 Hz: without feedforward the lag of
    // a first-order loop is |e| = A ωτ / √(1 + (ωτ)²) plus the bus delays (interpolation
    // reaches the tick's target at its end, feedback is one bus cycle old).
    let s = Sine { amp: 2.0, f_hz: 1.0, ff: false };
    let mut c = core(N);
    let e_lag = run_sine(&mut c, &s, 200, 2000, 0);
    let w = TAU * s.f_hz;
    let tau = 0.005;
    let predicted = s.amp * w * tau / (1.0 + (w * tau).powi(2)).sqrt();
    // Bus delays on top: the interpolated target reaches θ_d(t_k) only at the end of tick k,
    // and the feedback read in a cycle is one bus cycle old — together ≈ 1 ms, i.e. A ω · 1 ms.
    let delays = s.amp * w * 0.001;
    println!("no feedforward: max error {e_lag:.5} rad; first-order lag {predicted:.5} rad, + delays ≈ {delays:.5} rad");
    assert!(e_lag > 0.8 * predicted && e_lag < 1.2 * (predicted + delays), "lag {e_lag} vs {predicted} + {delays}");
    for i in 0..N {
        assert_eq!(c.state(i), DriveState::OperationEnabled);
    }
    assert!(c.latched().is_none());

    // With the velocity offset 0x60B1 = θ̇_d the lag term is cancelled: only the bus delays
    // remain.
    let s2 = Sine { ff: true, ..s };
    let mut c2 = core(N);
    let e_ff = run_sine(&mut c2, &s2, 200, 2000, 0);
    println!("with velocity feedforward: max error {e_ff:.5} rad ({:.1} % of the lag without)", 100.0 * e_ff / e_lag);
    assert!(e_ff < 0.5 * e_lag, "feedforward must remove most of the lag: {e_ff} vs {e_lag}");
    let cn = c2.counters;
    println!("counters {cn:?}");
    assert_eq!(cn.cycles, 4 * 2000);
    assert_eq!(cn.lost + cn.bad_wkc + cn.errors, 0);
}

#[test]
fn targets_are_interpolated_linearly_between_ticks() {
    // Section 3.3.4: 1 kHz targets, 4 kHz bus, linear interpolation in between.
    let mut c = core(N);
    let z = V24::zeros();
    for _ in 0..20 {
        tick(&mut c, &z, &z, false); // enable
    }
    let mut th = V24::zeros();
    let step_rad = 0.1; // per tick: 0.1 rad = 183.3 counts
    let mut last = 0.0;
    for k in 1..=10 {
        last = step_rad * k as f64;
        th[0] = last;
        tick(&mut c, &th, &z, false);
    }
    let seg = c.segment.clone().unwrap();
    let hist = seg.lock().drive_mut(0).unwrap().target_history();
    let cpr = 11520.0 / TAU;
    let expect: Vec<i32> = (0..8).map(|j| ((last - step_rad + step_rad * (j as f64 - 3.0) / 4.0) * cpr).round() as i32).collect();
    println!("targets of the last 8 bus cycles {hist:?}, expected {expect:?}");
    for j in 0..8 {
        assert!((hist[j] - expect[j]).abs() <= 1, "cycle {j}: {} vs {}", hist[j], expect[j]);
    }
}

#[test]
fn one_dropped_frame_is_ridden_through_and_k_lost_frames_quick_stop_until_reset() {
    let s = Sine { amp: 1.0, f_hz: 2.0, ff: true };
    let mut c = core(N);
    run_sine(&mut c, &s, 0, 300, 0);
    let seg = c.segment.clone().unwrap();

    // One lost frame (and one corrupted working counter): no fault, feedback held a cycle.
    seg.lock().drop_next_frames(1);
    let e = run_sine(&mut c, &s, 0, 50, 300);
    seg.lock().corrupt_next_frames(1);
    let e2 = run_sine(&mut c, &s, 0, 50, 350);
    println!("after 1 lost + 1 corrupted frame: counters {:?}, max error {e:.4} / {e2:.4} rad", c.counters);
    assert_eq!(c.counters.lost, 1);
    assert_eq!(c.counters.bad_wkc, 1);
    assert!(c.latched().is_none(), "a single bad cycle must not fault the bus");
    assert!((0..N).all(|i| c.state(i) == DriveState::OperationEnabled));

    // k = 4 lost frames in a row: watchdog fault, hold, then quick stop.
    seg.lock().drop_next_frames(4);
    let (th, v) = s.at(0.4);
    let r = tick(&mut c, &th, &v, false);
    assert_eq!(r.new_fault, Some(reason::WATCHDOG));
    let frozen: Vec<i32> = c.outputs().iter().map(|o| o.target_position).collect();
    for k in 401..460 {
        let (th, v) = s.at(k as f64 * DT);
        tick(&mut c, &th, &v, false);
    }
    let states: Vec<DriveState> = (0..N).map(|i| c.state(i)).collect();
    let held: Vec<i32> = c.outputs().iter().map(|o| o.target_position).collect();
    let pos: Vec<f64> = (0..N).map(|i| seg.lock().drive(i).unwrap().position_counts).collect();
    println!("after the watchdog: states {states:?}, targets frozen {frozen:?} -> {held:?}, positions {pos:.0?}");
    assert_eq!(c.latched(), Some(reason::WATCHDOG));
    assert!(states.iter().all(|s| *s == DriveState::QuickStopActive), "{states:?}");
    assert_eq!(frozen, held, "targets stay frozen while latched");
    assert_eq!(c.outputs()[0].controlword, 0x0002, "quick stop commanded");
    // Frames flow again, but the bus does not resume by itself.
    for k in 460..800 {
        let (th, v) = s.at(k as f64 * DT);
        tick(&mut c, &th, &v, false);
    }
    assert_eq!(c.latched(), Some(reason::WATCHDOG));
    assert!((0..N).all(|i| c.state(i) == DriveState::QuickStopActive));

    // Explicit reset: switched off, enabled again from the actual position, following.
    let (th, v) = s.at(0.8);
    tick(&mut c, &th, &v, true);
    let e_after = run_sine(&mut c, &s, 300, 600, 801);
    println!(
        "after reset: states {:?}, max error {e_after:.4} rad, counters {:?}",
        (0..N).map(|i| c.state(i)).collect::<Vec<_>>(),
        c.counters
    );
    assert!(c.latched().is_none());
    assert!((0..N).all(|i| c.state(i) == DriveState::OperationEnabled));
    assert!(e_after < 0.05, "following again: {e_after}");
    assert_eq!(c.counters.resets, 1);
    assert_eq!(c.counters.faults, 1);
}

#[test]
fn a_drive_fault_quick_stops_the_others_and_needs_a_fault_reset() {
    let s = Sine { amp: 1.0, f_hz: 1.0, ff: true };
    let mut c = core(N);
    run_sine(&mut c, &s, 0, 200, 0);
    let seg = c.segment.clone().unwrap();
    seg.lock().drive_mut(2).unwrap().inject_fault();
    let mut fault_at = None;
    for k in 200..300 {
        let (th, v) = s.at(k as f64 * DT);
        let r = tick(&mut c, &th, &v, false);
        if r.new_fault.is_some() {
            fault_at = Some((k, r.new_fault));
        }
    }
    let states: Vec<DriveState> = (0..N).map(|i| c.state(i)).collect();
    let code = seg.lock().drive(2).unwrap().error_code;
    println!("fault latched at {fault_at:?}; states {states:?}; drive 2 error code {code:#06x}");
    assert_eq!(fault_at.map(|f| f.1), Some(Some(reason::DRIVE_FAULT)));
    assert_eq!(states[2], DriveState::Fault);
    assert!(states.iter().enumerate().all(|(i, s)| i == 2 || *s == DriveState::QuickStopActive));
    assert_eq!(code, 0x2310);
    let (th, v) = s.at(0.3);
    tick(&mut c, &th, &v, true);
    run_sine(&mut c, &s, 0, 100, 301);
    let states: Vec<DriveState> = (0..N).map(|i| c.state(i)).collect();
    println!("after reset: {states:?}, error code {:#06x}", seg.lock().drive(2).unwrap().error_code);
    assert!(states.iter().all(|s| *s == DriveState::OperationEnabled));
    assert!(c.latched().is_none());
}

// ---------------------------------------------------------------------------------------
// The emulated ESC and drive on their own: what a real device refuses, the virtual one does.

use gaitflow_hw::ethercat::esc::{EscApplication, MBX_IN, MBX_LEN, MBX_OUT, PD_IN, PD_OUT, abort, al, al_code, sii_image};
use gaitflow_hw::ethercat::{DriveParams, Esc, Identity, SimDrive};

fn sm(esc: &mut Esc, i: u16, start: u16, len: u16, control: u8) {
    let mut b = [0u8; 8];
    b[0..2].copy_from_slice(&start.to_le_bytes());
    b[2..4].copy_from_slice(&len.to_le_bytes());
    b[4] = control;
    b[6] = 1;
    assert!(esc.write(0x0800 + 8 * i, &b));
}

fn al_status(esc: &mut Esc) -> (u16, u16) {
    let mut s = [0u8; 2];
    let mut c = [0u8; 2];
    esc.read(0x0130, &mut s, false);
    esc.read(0x0134, &mut c, false);
    (u16::from_le_bytes(s), u16::from_le_bytes(c))
}

#[test]
fn the_esc_refuses_states_its_configuration_does_not_allow() {
    // ETG.1000.6: INIT → PRE-OP needs the mailbox SMs; PRE-OP → SAFE-OP needs SM2/SM3 sized
    // for the PDO mapping (else AL status error bit + code 0x001D/0x001E).
    let id = Identity { vendor_id: 1, product_code: 2, revision: 3, serial: 4 };
    let mut esc = Esc::new(sii_image(id, "t"), Box::new(SimDrive::new(DriveParams::default())));
    esc.write(0x0120, &[al::PREOP, 0]);
    let (st, code) = al_status(&mut esc);
    println!("PRE-OP without mailbox SMs: status {st:#06x}, code {code:#06x}");
    assert_eq!((st, code), (0x0011, al_code::INVALID_MAILBOX_CONFIG));
    sm(&mut esc, 0, MBX_OUT, MBX_LEN, 0x26);
    sm(&mut esc, 1, MBX_IN, MBX_LEN, 0x22);
    esc.write(0x0120, &[al::PREOP | 0x10, 0]); // with error acknowledge
    assert_eq!(al_status(&mut esc), (u16::from(al::PREOP), 0));
    // Default mapping: 6 output bytes (controlword + target), 6 input bytes.
    sm(&mut esc, 2, PD_OUT, 12, 0x64);
    sm(&mut esc, 3, PD_IN, 6, 0x20);
    esc.write(0x0120, &[al::SAFEOP, 0]);
    let (st, code) = al_status(&mut esc);
    println!("SAFE-OP with a 12-byte SM2 for a 6-byte mapping: status {st:#06x}, code {code:#06x}");
    assert_eq!((st, code), (0x0012, al_code::INVALID_OUTPUT_CONFIG));
    sm(&mut esc, 2, PD_OUT, 6, 0x64);
    esc.write(0x0120, &[al::SAFEOP | 0x10, 0]);
    assert_eq!(al_status(&mut esc), (u16::from(al::SAFEOP), 0));
    // The SII image identifies the device at word 8 (vendor, product, revision, serial).
    let mut req = [0u8; 6];
    req[1] = 0x01; // read
    req[2..4].copy_from_slice(&8u16.to_le_bytes());
    esc.write(0x0502, &req);
    let mut data = [0u8; 8];
    esc.read(0x0508, &mut data, false);
    assert_eq!(data, [1, 0, 0, 0, 2, 0, 0, 0]);
}

#[test]
fn the_drive_checks_pdo_mappings_like_a_real_one() {
    let mut d = SimDrive::new(DriveParams::default());
    // Entries can only change while sub 0 is 0, only in PRE-OP, only mappable objects of
    // the right direction and size.
    assert_eq!(d.sdo_download(0x1600, 1, &0x607A_0020u32.to_le_bytes(), al::PREOP), Err(abort::STATE));
    d.sdo_download(0x1600, 0, &[0], al::PREOP).unwrap();
    assert_eq!(d.sdo_download(0x1600, 1, &0x6064_0020u32.to_le_bytes(), al::PREOP), Err(abort::NOT_MAPPABLE), "input object in the RxPDO");
    assert_eq!(d.sdo_download(0x1600, 1, &0x607A_0010u32.to_le_bytes(), al::PREOP), Err(abort::NOT_MAPPABLE), "wrong size");
    d.sdo_download(0x1600, 1, &0x607A_0020u32.to_le_bytes(), al::PREOP).unwrap();
    d.sdo_download(0x1600, 0, &[1], al::PREOP).unwrap();
    assert_eq!(d.process_data_sizes().0, 4);
    assert_eq!(d.sdo_download(0x1600, 0, &[0], al::SAFEOP), Err(abort::STATE));
    assert_eq!(d.sdo_upload(0x1234, 0), Err(abort::NO_OBJECT));
    assert_eq!(d.sdo_upload(0x1018, 4).map(|(b, n)| (u32::from_le_bytes(b), n)), Ok((0, 4)));
    println!("mapping checks ok; process data sizes {:?}", d.process_data_sizes());
}
