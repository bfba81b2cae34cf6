//! CAN transports: cannelloni/UDP between two sockets on 127.0.0.1, SocketCAN's open error,
//! transport params in RON, and timeout/gap detection on the in-memory bus.

use gaitflow_hw::can::{
    CanDatabase, CanError, CanFrame, CanId, CanTransport, ImuDecoder, InMemoryBus, SocketCanTransport, TransportParams, UdpTransport,
};
use std::net::UdpSocket;
use std::path::PathBuf;
use std::time::{Duration, Instant};

fn frames(n: usize) -> Vec<CanFrame> {
    (0..n)
        .map(|i| {
            let id = if i % 3 == 0 { CanId::Extended(0x1000_0000 + i as u32) } else { CanId::Standard(0x100 + i as u16) };
            let data: Vec<u8> = (0..(i % 9) as u8).map(|b| b.wrapping_mul(17).wrapping_add(i as u8)).collect();
            CanFrame::new(id, &data).unwrap()
        })
        .collect()
}

/// Receives `n` frames, polling for up to 2 s (loopback UDP is fast but not synchronous).
fn recv_n(t: &mut dyn CanTransport, n: usize) -> Result<Vec<CanFrame>, CanError> {
    let mut got = Vec::new();
    let t0 = Instant::now();
    while got.len() < n && t0.elapsed() < Duration::from_secs(2) {
        match t.try_recv()? {
            Some(f) => got.push(f),
            None => std::thread::sleep(Duration::from_micros(200)),
        }
    }
    Ok(got)
}

fn udp_pair() -> (UdpTransport, UdpTransport) {
    let any = "127.0.0.1:0".parse().unwrap();
    let mut a = UdpTransport::open(any, any).unwrap();
    let b = UdpTransport::open(any, a.local_addr()).unwrap();
    a.set_peer(b.local_addr());
    (a, b)
}

#[test]
fn udp_transport_between_two_sockets() {
    let (mut a, mut b) = udp_pair();
    let sent = frames(200);
    // 200 frames do not fit one 1200-byte datagram: send_all splits them.
    a.send_all(&sent).unwrap();
    let got = recv_n(&mut b, sent.len()).unwrap();
    assert_eq!(got, sent, "all frames arrive in order");
    assert!(a.stats().packets_sent >= 2, "{:?}", a.stats());
    assert_eq!(b.stats().lost_packets, 0);
    assert_eq!(b.stats().frames_received, 200);
    // And back, one datagram per frame.
    for f in &sent[..5] {
        b.send(f).unwrap();
    }
    assert_eq!(recv_n(&mut a, 5).unwrap(), sent[..5].to_vec());
    assert_eq!(b.try_recv().unwrap(), None, "nothing echoes");
}

#[test]
fn udp_transport_rejects_garbage_and_strangers_and_counts_lost_packets() {
    let (mut a, mut b) = udp_pair();
    // A malformed packet from the peer's address is reported once, then traffic flows.
    let raw = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut c = UdpTransport::open("127.0.0.1:0".parse().unwrap(), b.local_addr()).unwrap();
    // The stranger `c` sends a valid packet: ignored.
    c.send(&frames(1)[0]).unwrap();
    // Sequence numbers: a's packets 0, 1 arrive, then a skips two (sent to nobody).
    a.send(&frames(2)[1]).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    let mut got = recv_n(&mut b, 1).unwrap();
    assert_eq!(got.len(), 1);
    assert_eq!(b.stats().foreign_packets, 1, "{:?}", b.stats());
    let peer = a.peer();
    a.set_peer(raw.local_addr().unwrap());
    a.send(&frames(1)[0]).unwrap();
    a.send(&frames(1)[0]).unwrap();
    a.set_peer(peer);
    a.send(&frames(3)[2]).unwrap();
    got = recv_n(&mut b, 1).unwrap();
    assert_eq!(got, vec![frames(3)[2]]);
    assert_eq!(b.stats().lost_packets, 2, "{:?}", b.stats());
    // A truncated packet from the peer: one error, the next packet is fine.
    let a_addr = a.local_addr();
    drop(a);
    let evil = UdpSocket::bind(a_addr).unwrap();
    evil.send_to(&[2, 0, 9, 0, 1, 0, 0], b.local_addr()).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    let mut errors = 0;
    let t0 = Instant::now();
    while errors == 0 && t0.elapsed() < Duration::from_secs(2) {
        match b.try_recv() {
            Err(CanError::Packet(_)) => errors += 1,
            Ok(None) => std::thread::sleep(Duration::from_micros(200)),
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(errors, 1);
    assert_eq!(b.stats().malformed_packets, 1);
    assert_eq!(b.try_recv().unwrap(), None);
}

#[test]
fn socketcan_open_fails_with_a_clear_error_or_works() {
    match SocketCanTransport::open("gaitflow-no-such-can") {
        Ok(_) => panic!("an interface with this name cannot exist"),
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains("\"gaitflow-no-such-can\""), "names the interface: {msg}");
            assert!(msg.contains("cannot open SocketCAN interface") || msg.contains("only on Linux"), "{msg}");
        }
    }
    // vcan0 does not exist on this machine (no vcan module); where it does, it must open.
    match (TransportParams::SocketCan { interface: "vcan0".into() }).open() {
        Ok(t) => assert!(t.describe().contains("vcan0")),
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains("vcan0") && (msg.contains("ENODEV") || msg.contains("EAFNOSUPPORT") || msg.contains("Linux")), "{msg}");
        }
    }
}

#[test]
fn transport_params_parse_from_ron() {
    let p: TransportParams = ron::from_str(r#"InMemory(name: "bus")"#).unwrap();
    assert_eq!(p, TransportParams::InMemory { name: "bus".into() });
    let p: TransportParams = ron::from_str(r#"Udp(bind: "0.0.0.0:20000", peer: "10.0.0.2:20000")"#).unwrap();
    assert_eq!(p, TransportParams::Udp { bind: "0.0.0.0:20000".into(), peer: "10.0.0.2:20000".into() });
    let p: TransportParams = ron::from_str(r#"SocketCan(interface: "can0")"#).unwrap();
    assert_eq!(p, TransportParams::SocketCan { interface: "can0".into() });
    assert!(ron::from_str::<TransportParams>(r#"SocketCan(iface: "can0")"#).is_err());
    let e = TransportParams::Udp { bind: "nonsense".into(), peer: "127.0.0.1:1".into() }.open().err().unwrap().to_string();
    assert!(e.contains("nonsense"), "{e}");
}

/// Encodes one IMU sample (4 frames) with counter `c`.
fn imu_frames(db: &CanDatabase, c: u16) -> Vec<CanFrame> {
    let c = f64::from(c);
    vec![
        db.message("IMU_Info").unwrap().encode(&[("Counter", c)]).unwrap(),
        db.message("IMU_Acc").unwrap().encode(&[("Counter", c), ("AccZ", 9.81)]).unwrap(),
        db.message("IMU_Rate").unwrap().encode(&[("Counter", c), ("RateY", 0.1)]).unwrap(),
        db.message("IMU_Rpy").unwrap().encode(&[("Counter", c), ("Pitch", 0.02)]).unwrap(),
    ]
}

#[test]
fn in_memory_bus_timeout_and_counter_gap_detection() {
    let db = CanDatabase::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../graphs/can/ivru_imu.dbc")).unwrap();
    let bus = InMemoryBus::new();
    let (mut imu, mut rx) = (bus.endpoint(), bus.endpoint());
    let mut dec = ImuDecoder::new(&db, 0, 11).unwrap();
    let mut poll = |dec: &mut ImuDecoder, tick| {
        while let Some(f) = rx.try_recv().unwrap() {
            assert!(dec.handle(&f, tick));
        }
    };
    assert!(dec.stale(0), "stale before anything arrived");
    // 200 Hz samples every 5 ticks: fresh throughout.
    for (k, tick) in (0..50).step_by(5).enumerate() {
        imu.send_all(&imu_frames(&db, 65533u16.wrapping_add(k as u16))).unwrap();
        poll(&mut dec, tick);
        assert!(!dec.stale(tick) && !dec.stale(tick + 4));
    }
    assert_eq!(dec.errors.gaps, 0, "the counter wrapped 65535 → 0 without a gap");
    assert!((dec.reading().acceleration_m_per_s2.z - 9.81).abs() < 1e-3);
    assert!((dec.reading().inclination_rad.x + 0.02).abs() < 1e-12);
    // Last sample at tick 45: fresh up to tick 56 (11 ticks), stale at 57; values held.
    assert!(!dec.stale(56));
    assert!(dec.stale(57));
    assert_eq!(dec.stale_messages(57), ["IMU_Info", "IMU_Acc", "IMU_Rate", "IMU_Rpy"]);
    assert!((dec.reading().acceleration_m_per_s2.z - 9.81).abs() < 1e-3, "held while stale");
    // A sample with counter +3: one gap event per message.
    let last = 65533u16.wrapping_add(9);
    imu.send_all(&imu_frames(&db, last.wrapping_add(3))).unwrap();
    poll(&mut dec, 60);
    assert_eq!(dec.errors.gaps, 4);
    assert_eq!(dec.messages()[1].monitor.missed, 2);
    assert!(!dec.stale(60));
    // Only the Rpy message goes missing: stale 12 ticks later although the others arrive.
    for (k, tick) in (65..100).step_by(5).enumerate() {
        let mut f = imu_frames(&db, last.wrapping_add(4 + k as u16));
        f.pop();
        imu.send_all(&f).unwrap();
        poll(&mut dec, tick);
        assert_eq!(dec.stale(tick), tick > 60 + 11, "tick {tick}");
    }
    assert_eq!(dec.stale_messages(95), ["IMU_Rpy"]);
}
