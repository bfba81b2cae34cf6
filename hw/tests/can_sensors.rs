//! The CanImu and CanFootSensors blocks in the framework's Harness, fed by a sensor emulator
//! on the in-memory bus (and once over cannelloni/UDP).

use gaitflow_framework::Registry;
use gaitflow_framework::testing::{Harness, HarnessOptions, TestOut};
use gaitflow_hw::can::{
    CanDatabase, CanFootSensors, CanFrame, CanImu, CanTransport, InMemoryBus, InMemoryEndpoint, UdpTransport, inclination_rates,
    inclinations_from_rpy,
};
use nalgebra::{Vector2, Vector3};
use std::path::PathBuf;
use std::time::{Duration, Instant};

fn graphs() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../graphs")
}

fn harness<B: gaitflow_framework::BlockKind>(params: &str) -> Result<Harness, String> {
    Harness::with::<B>(params, HarnessOptions { base_rate_hz: 1000, period_ticks: Some(1), dir: graphs(), seed: 0 })
}

struct ImuSample {
    counter: u16,
    acc: [f64; 3],
    rate: [f64; 3],
    rpy: [f64; 3],
    err_fusion: bool,
}

fn imu_frames(db: &CanDatabase, s: &ImuSample) -> [CanFrame; 4] {
    let c = f64::from(s.counter);
    let m = |n: &str| db.message(n).unwrap();
    [
        m("IMU_Info").encode(&[("Counter", c), ("ErrFusion", f64::from(u8::from(s.err_fusion))), ("Aligned", 1.0)]).unwrap(),
        m("IMU_Acc").encode(&[("Counter", c), ("AccX", s.acc[0]), ("AccY", s.acc[1]), ("AccZ", s.acc[2])]).unwrap(),
        m("IMU_Rate").encode(&[("Counter", c), ("RateX", s.rate[0]), ("RateY", s.rate[1]), ("RateZ", s.rate[2])]).unwrap(),
        m("IMU_Rpy").encode(&[("Counter", c), ("Roll", s.rpy[0]), ("Pitch", s.rpy[1]), ("Yaw", s.rpy[2])]).unwrap(),
    ]
}

fn sample(counter: u16) -> ImuSample {
    ImuSample { counter, acc: [0.3, -0.2, 9.81], rate: [0.05, -0.12, 0.3], rpy: [0.02, 0.05, 1.2], err_fusion: false }
}

struct ImuPorts {
    incl: TestOut<Vector2<f64>>,
    incl_rate: TestOut<Vector2<f64>>,
    gyro: TestOut<Vector3<f64>>,
    acc: TestOut<Vector3<f64>>,
    status: TestOut<u32>,
    fault: TestOut<bool>,
    stale: TestOut<bool>,
    errors: TestOut<u64>,
}

fn imu_ports(h: &Harness) -> ImuPorts {
    ImuPorts {
        incl: h.output("inclination_rad"),
        incl_rate: h.output("inclination_rate_rad_per_s"),
        gyro: h.output("angular_velocity_rad_per_s"),
        acc: h.output("acceleration_m_per_s2"),
        status: h.output("status"),
        fault: h.output("fault"),
        stale: h.output("stale"),
        errors: h.output("errors"),
    }
}

fn imu_setup(bus: &str) -> (Harness, ImuPorts, InMemoryEndpoint, CanDatabase) {
    let h = harness::<CanImu>(&format!(r#"(transport: InMemory(name: "{bus}"), dbc: "can/ivru_imu.dbc")"#)).unwrap();
    let p = imu_ports(&h);
    let tx = InMemoryBus::named(bus).endpoint();
    let db = CanDatabase::load(&graphs().join("can/ivru_imu.dbc")).unwrap();
    (h, p, tx, db)
}

#[test]
fn can_imu_decodes_and_outputs_what_the_controller_consumes() {
    let (mut h, p, mut tx, db) = imu_setup("imu-decode");
    h.step();
    assert!(h.get(&p.stale) && h.get(&p.fault), "stale and faulty until the first sample");
    let s = sample(7);
    tx.send_all(&imu_frames(&db, &s)).unwrap();
    h.step();
    assert!(!h.get(&p.stale) && !h.get(&p.fault));
    let rpy = Vector3::from(s.rpy);
    let w = Vector3::from(s.rate);
    // Quantisation: 1e-4 rad, 2e-4 rad/s, 2e-3 m/s² per LSB.
    assert!((h.get(&p.incl) - inclinations_from_rpy(&rpy)).norm() < 2e-4, "{}", h.get(&p.incl));
    assert!((h.get(&p.incl).x + 0.05).abs() < 1e-4, "φx = −pitch");
    assert!((h.get(&p.incl_rate) - inclination_rates(&rpy, &w)).norm() < 1e-3);
    assert!((h.get(&p.gyro) - w).norm() < 2e-4);
    assert!((h.get(&p.acc) - Vector3::from(s.acc)).norm() < 2e-3);
    assert_eq!(h.get(&p.status), 0);
    assert_eq!(h.get(&p.errors), 0);
}

#[test]
fn can_imu_timeout_holds_values_and_flags_stale() {
    let (mut h, p, mut tx, db) = imu_setup("imu-timeout");
    // Samples at 200 Hz (every 5 ticks) for 100 ms, then the IMU falls silent.
    for tick in 0..100u16 {
        if tick % 5 == 0 {
            tx.send_all(&imu_frames(&db, &sample(tick / 5))).unwrap();
        }
        h.step();
        assert!(!h.get(&p.stale) && !h.get(&p.fault), "tick {tick}");
    }
    // Last sample at tick 95: fresh through tick 106 (11 ms), stale from tick 107.
    let held = h.get(&p.acc);
    for tick in 100..130u64 {
        h.step();
        assert_eq!(h.get(&p.stale), tick > 106, "tick {tick}");
        assert_eq!(h.get(&p.fault), tick > 106, "tick {tick}");
        assert_eq!(h.get(&p.acc), held, "values are held");
    }
    // It comes back: fresh again at once.
    tx.send_all(&imu_frames(&db, &sample(20))).unwrap();
    h.step();
    assert!(!h.get(&p.stale) && !h.get(&p.fault));
    assert_eq!(h.get(&p.errors), 0, "a silence is not a counter gap (the counter continued)");
}

#[test]
fn can_imu_counter_gaps_status_flags_and_bad_frames_raise_fault() {
    let (mut h, p, mut tx, db) = imu_setup("imu-faults");
    tx.send_all(&imu_frames(&db, &sample(1))).unwrap();
    h.step();
    assert!(!h.get(&p.fault));
    // Counter 1 → 3: one lost sample, a gap on all four messages; fault for this step only.
    tx.send_all(&imu_frames(&db, &sample(3))).unwrap();
    h.step();
    assert!(h.get(&p.fault) && !h.get(&p.stale));
    assert_eq!(h.get(&p.errors), 4);
    h.step();
    assert!(!h.get(&p.fault), "a gap is an event, not a state");
    // The IMU reports a fusion fault: fault while the flag is set.
    let mut s = sample(4);
    s.err_fusion = true;
    tx.send_all(&imu_frames(&db, &s)).unwrap();
    h.step_n(3);
    assert!(h.get(&p.fault));
    assert_eq!(h.get(&p.status), 0b100, "ErrFusion is the third Err* flag");
    tx.send_all(&imu_frames(&db, &sample(5))).unwrap();
    h.step();
    assert!(!h.get(&p.fault) && h.get(&p.status) == 0);
    // A truncated IMU_Acc frame is dropped (value held), counted and faults the step.
    let acc_before = h.get(&p.acc);
    let short = CanFrame::new(db.message("IMU_Acc").unwrap().id, &[6, 0, 0xFF]).unwrap();
    tx.send(&short).unwrap();
    h.step();
    assert!(h.get(&p.fault));
    assert_eq!(h.get(&p.acc), acc_before);
    assert_eq!(h.get(&p.errors), 5);
    // Foreign frames on the shared bus are ignored.
    tx.send(&CanFrame::new(gaitflow_hw::can::CanId::Standard(0x7FF), &[1, 2]).unwrap()).unwrap();
    h.step();
    assert!(!h.get(&p.fault));
}

#[test]
fn can_imu_over_udp() {
    let any = "127.0.0.1:0".parse().unwrap();
    // The emulator binds first so the block knows its peer; the block binds a fixed port.
    let probe = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let block_addr = probe.local_addr().unwrap();
    drop(probe);
    let mut emu = UdpTransport::open(any, block_addr).unwrap();
    let mut h = harness::<CanImu>(&format!(r#"(transport: Udp(bind: "{block_addr}", peer: "{}"))"#, emu.local_addr())).unwrap();
    let p = imu_ports(&h);
    let db = CanDatabase::load(&graphs().join("can/ivru_imu.dbc")).unwrap();
    h.step();
    assert!(h.get(&p.stale));
    emu.send_all(&imu_frames(&db, &sample(0))).unwrap();
    let t0 = Instant::now();
    while h.get(&p.stale) && t0.elapsed() < Duration::from_secs(2) {
        std::thread::sleep(Duration::from_millis(1));
        h.step();
    }
    assert!(!h.get(&p.stale), "frames arrived over UDP");
    assert!((h.get(&p.acc).z - 9.81).abs() < 2e-3, "{} errors {}", h.get(&p.acc), h.get(&p.errors));
    let _ = &mut emu;
}

#[test]
fn can_foot_sensors_decode_wrenches_contacts_and_per_foot_staleness() {
    let bus = "feet";
    let mut h = harness::<CanFootSensors>(&format!(r#"(transport: InMemory(name: "{bus}"))"#)).unwrap();
    let wrench: TestOut<[f64; 12]> = h.output("wrench");
    let fz: TestOut<[f64; 2]> = h.output("foot_force_z_n");
    let sw: TestOut<[bool; 2]> = h.output("contact_switch");
    let el: TestOut<[bool; 8]> = h.output("contact_elements");
    let status: TestOut<u32> = h.output("status");
    let fault: TestOut<bool> = h.output("fault");
    let stale: TestOut<bool> = h.output("stale");
    let foot_stale: TestOut<[bool; 2]> = h.output("foot_stale");
    let mut tx = InMemoryBus::named(bus).endpoint();
    let db = CanDatabase::load(&graphs().join("can/foot_sensors.dbc")).unwrap();
    let board = |p: &str, c: u16, f: [f64; 3], t: [f64; 3], contacts: [bool; 4], err_overload: bool| -> [CanFrame; 3] {
        let m = |n: &str| db.message(&format!("{p}_{n}")).unwrap();
        let c = f64::from(c);
        let b = |x: bool| f64::from(u8::from(x));
        [
            m("Force").encode(&[("Counter", c), ("Fx", f[0]), ("Fy", f[1]), ("Fz", f[2])]).unwrap(),
            m("Torque").encode(&[("Counter", c), ("Tx", t[0]), ("Ty", t[1]), ("Tz", t[2])]).unwrap(),
            m("Status")
                .encode(&[
                    ("Counter", c),
                    ("Contact1", b(contacts[0])),
                    ("Contact2", b(contacts[1])),
                    ("Contact3", b(contacts[2])),
                    ("Contact4", b(contacts[3])),
                    ("ErrOverload", b(err_overload)),
                ])
                .unwrap(),
        ]
    };
    let right = |c| board("FootR", c, [12.5, -3.1, 401.7], [1.25, -2.5, 0.33], [true, false, true, true], false);
    let left = |c| board("FootL", c, [-8.0, 2.2, 180.4], [-0.5, 4.01, -0.02], [false; 4], false);
    for c in 0..5u16 {
        tx.send_all(&right(c)).unwrap();
        tx.send_all(&left(c)).unwrap();
        h.step();
        assert!(!h.get(&stale) && !h.get(&fault));
    }
    let w = h.get(&wrench);
    let want = [12.5, -3.1, 401.7, 1.25, -2.5, 0.33, -8.0, 2.2, 180.4, -0.5, 4.01, -0.02];
    for (i, (a, b)) in w.iter().zip(want).enumerate() {
        assert!((a - b).abs() < 0.051, "wrench[{i}] = {a}, sent {b}");
    }
    assert!((h.get(&fz)[0] - 401.7).abs() < 0.051 && (h.get(&fz)[1] - 180.4).abs() < 0.051);
    assert_eq!(h.get(&sw), [true, false]);
    assert_eq!(h.get(&el), [true, false, true, true, false, false, false, false]);
    assert_eq!(h.get(&status), 0);
    // The left board falls silent: stale after 3 ms, right stays fresh, left values held.
    for k in 0..5u16 {
        tx.send_all(&right(5 + k)).unwrap();
        h.step();
        assert_eq!(h.get(&foot_stale), [false, k >= 3], "step {k}");
        assert_eq!(h.get(&stale), k >= 3);
        assert_eq!(h.get(&fault), k >= 3);
    }
    assert!((h.get(&wrench)[8] - 180.4).abs() < 0.051, "left Fz held");
    // An overload flag on the right board: status bit 1 (second Err* flag), fault.
    tx.send_all(&board("FootR", 10, [0.0; 3], [0.0; 3], [false; 4], true)).unwrap();
    tx.send_all(&left(5)).unwrap();
    h.step();
    assert_eq!(h.get(&status), 0b10);
    assert!(h.get(&fault) && !h.get(&stale));
}

#[test]
fn build_errors_name_the_problem() {
    let e = harness::<CanImu>(r#"(dbc: "can/missing.dbc")"#).err().unwrap();
    assert!(e.contains("missing.dbc"), "{e}");
    let e = harness::<CanImu>(r#"(dbc: "can/foot_sensors.dbc")"#).err().unwrap();
    assert!(e.contains("IMU_Info") && e.contains("FootR_Force"), "names the missing message and lists the others: {e}");
    let e = harness::<CanFootSensors>(r#"(left: "FootX")"#).err().unwrap();
    assert!(e.contains("FootX_Force"), "{e}");
    let e = harness::<CanImu>(r#"(transport: SocketCan(interface: "vcan0"))"#).err().unwrap();
    assert!(e.contains("transport") && e.contains("vcan0"), "{e}");
    let e = harness::<CanImu>(r#"(timeout_s: 0.0)"#).err().unwrap();
    assert!(e.contains("timeout_s"), "{e}");
    assert!(harness::<CanImu>(r#"(timeout: 0.01)"#).is_err(), "unknown fields are refused");
}

#[test]
fn kinds_are_registered_with_their_docs() {
    let mut r = Registry::new();
    gaitflow_hw::register(&mut r);
    for k in ["CanImu", "CanFootSensors"] {
        let e = r.kind(k).unwrap_or_else(|| panic!("{k} registered"));
        assert!(e.doc.contains("CAN gateway") && e.doc.contains("Params:"), "{k}: {}", e.doc);
        assert!(e.default_params.contains("InMemory"), "{}", e.default_params);
    }
}

/// SimCanGateway's send periods (`imu_period_ticks`, `foot_period_ticks`) count the block's
/// own steps: a 1 kHz gateway sends the same frames in the same steps whether the graph's
/// base tick is 1 ms or 250 µs (a 4 kHz EtherCAT group in the graph).
#[test]
fn gateway_send_periods_count_its_own_steps_under_a_faster_base_rate() {
    use gaitflow_hw::can::SimCanGateway;
    let mut runs = Vec::new();
    for (base, period) in [(1000u32, 1u32), (4000, 4)] {
        let params = format!("(transport: InMemory(name: \"gw_period_{base}\"), imu_period_ticks: 2, foot_period_ticks: 4)");
        let mut h = Harness::with::<SimCanGateway>(
            &params,
            HarnessOptions { base_rate_hz: base, period_ticks: Some(period), dir: graphs(), seed: 0 },
        )
        .unwrap();
        let sent = h.output::<u64>("sent");
        let (mut per_step, mut last) = (Vec::new(), 0);
        for _ in 0..20 {
            h.step();
            let s = h.get(&sent);
            per_step.push(s - last);
            last = s;
        }
        println!("base {base} Hz: frames per step {per_step:?}");
        runs.push(per_step);
    }
    assert_eq!(runs[0], runs[1]);
    let r = &runs[0];
    // (Counted in base ticks, a period of 2 or 4 would send in every step of the 4 kHz-based run.)
    assert!(r[0] > r[2] && r[2] > 0 && r[1] == 0 && r[3] == 0 && r[4] == r[0], "IMU every 2 steps, feet every 4: {r:?}");
}
