//! DBC decoding/encoding: the third-party motohawk.dbc with its documented frame, round trips
//! for both byte orders, signed values, factors/offsets, ranges, floats and multiplexing, and
//! our own DBC files in graphs/can/.

use gaitflow_hw::can::{ByteOrder, CanDatabase, CanId, EncodeError, Mux, ValueKind};
use std::path::PathBuf;

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data")
}

fn graphs_can() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../graphs/can")
}

/// Parses a `candump` line `  vcan0  1F0   [8]  80 4A 0F 00 00 00 00 00` into (id, data).
fn parse_candump(line: &str) -> (u32, Vec<u8>) {
    let mut it = line.split_whitespace();
    let _iface = it.next().unwrap();
    let id = u32::from_str_radix(it.next().unwrap(), 16).unwrap();
    let len: usize = it.next().unwrap().trim_matches(|c| c == '[' || c == ']').parse().unwrap();
    let data: Vec<u8> = it.map(|b| u8::from_str_radix(b, 16).unwrap()).collect();
    assert_eq!(data.len(), len);
    (id, data)
}

#[test]
fn motohawk_captured_frame_decodes_to_documented_values() {
    let db = CanDatabase::load(&data_dir().join("motohawk.dbc")).unwrap();
    assert!(db.unsupported().is_empty(), "{:?}", db.unsupported());
    let m = db.message("ExampleMessage").unwrap();
    assert_eq!(m.id, CanId::Standard(0x1F0));
    assert_eq!(m.size, 8);
    let t = &m.signals[m.signal("Temperature").unwrap()];
    assert_eq!((t.start_bit, t.size, t.byte_order, t.kind), (0, 12, ByteOrder::Motorola, ValueKind::Signed));
    assert_eq!((t.factor, t.offset, t.min, t.max, t.unit.as_str()), (0.01, 250.0, 229.52, 270.47, "degK"));

    // The cantools README: `1F0 [8] 80 4A 0F 00 00 00 00 00 :: ExampleMessage(Enable:
    // 'Enabled' -, AverageRadius: 0.0 m, Temperature: 255.92 degK)`.
    let text = std::fs::read_to_string(data_dir().join("motohawk_candump.txt")).unwrap();
    let (id, data) = parse_candump(text.lines().next().unwrap());
    let m = db.message_by_id(CanId::standard(id as u16).unwrap()).expect("0x1F0 is ExampleMessage");
    let v = m.decode(&data).unwrap();
    assert_eq!(v["Enable"], 1.0);
    let e = &m.signals[m.signal("Enable").unwrap()];
    assert_eq!(e.value_name(1), Some("Enabled"));
    assert_eq!(v["AverageRadius"], 0.0);
    assert!((v["Temperature"] - 255.92).abs() < 1e-9, "{}", v["Temperature"]);

    // The README's scripting example: encode {Temperature 250.1, AverageRadius 3.2, Enable 1}.
    let f = m.encode(&[("Temperature", 250.1), ("AverageRadius", 3.2), ("Enable", 1.0)]).unwrap();
    assert_eq!(f.data(), &[0xC0, 0x01, 0x40, 0, 0, 0, 0, 0], "Enable bit 7, radius 32 in bits 6..1, raw temperature 10");
    let back = m.decode(f.data()).unwrap();
    assert!((back["Temperature"] - 250.1).abs() < 1e-9 && (back["AverageRadius"] - 3.2).abs() < 1e-9 && back["Enable"] == 1.0);
}

const ROUND_TRIP_DBC: &str = r#"VERSION ""

NS_ :

BS_:

BU_: A B

BO_ 100 IntelMsg: 8 A
 SG_ U3 : 0|3@1+ (1,0) [0|7] "" B
 SG_ S13 : 3|13@1- (0.5,-10) [-2058|2037.5] "x" B
 SG_ S16 : 16|16@1- (0.001,0) [-32.768|32.767] "m" B
 SG_ U20 : 32|20@1+ (0.01,100) [100|10585.75] "" B
 SG_ S1 : 52|1@1- (1,0) [-1|0] "" B
 SG_ S11 : 53|11@1- (1,0) [0|0] "" B

BO_ 2147484672 MotorolaMsg: 8 A
 SG_ U3 : 7|3@0+ (1,0) [0|7] "" B
 SG_ S13 : 4|13@0- (0.5,-10) [-2058|2037.5] "x" B
 SG_ S16 : 23|16@0- (0.001,0) [-32.768|32.767] "m" B
 SG_ U20 : 39|20@0+ (0.01,100) [100|10585.75] "" B
 SG_ S12 : 51|12@0- (1,0) [0|0] "" B

BO_ 300 MuxMsg: 6 A
 SG_ Sel M : 0|8@1+ (1,0) [0|255] "" B
 SG_ Common : 8|8@1+ (1,0) [0|255] "" B
 SG_ A0 m0 : 16|16@1- (0.1,0) [0|0] "" B
 SG_ B0 m0 : 32|16@1+ (1,0) [0|0] "" B
 SG_ A1 m1 : 16|32@1+ (1,0) [0|0] "" B

BO_ 400 FloatMsg: 8 A
 SG_ F : 0|32@1- (1,0) [0|0] "" B
 SG_ G : 39|32@0- (2,1) [0|0] "" B

BO_ 500 Extended: 8 A
 SG_ M1 M : 0|8@1+ (1,0) [0|0] "" B
 SG_ M2 m0M : 8|8@1+ (1,0) [0|0] "" B
 SG_ X m0 : 16|8@1+ (1,0) [0|0] "" B

SIG_VALTYPE_ 400 F : 1;
SIG_VALTYPE_ 400 G : 1;
SG_MUL_VAL_ 500 X M2 0-0;
SG_MUL_VAL_ 500 M2 M1 0-0;
"#;

/// Deterministic test values over a signal's range (ends, zero, and a spread of others).
fn samples(lo: f64, hi: f64) -> Vec<f64> {
    let mut v = vec![lo, hi, 0.5 * (lo + hi)];
    if lo < 0.0 && hi > 0.0 {
        v.push(0.0);
    }
    for k in 1..40 {
        let t = ((k * 7919) % 1000) as f64 / 1000.0;
        v.push(lo + t * (hi - lo));
    }
    v
}

fn round_trip(name: &str) {
    let db = CanDatabase::parse(ROUND_TRIP_DBC).unwrap();
    let m = db.message(name).unwrap();
    // Raw ranges of the integer signals (no DBC range declared on S11/S12: use the raw range).
    let ranges: Vec<(f64, f64)> = m
        .signals
        .iter()
        .map(|s| if s.has_range() { (s.min, s.max) } else { (-(2f64.powi(i32::from(s.size) - 1)), 2f64.powi(i32::from(s.size) - 1) - 1.0) })
        .collect();
    for k in 0..43 {
        let values: Vec<f64> = ranges
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let s = samples(r.0, r.1);
                s[(k + 5 * i) % s.len()]
            })
            .collect();
        let mut data = [0u8; 8];
        m.encode_into(&values, &mut data).unwrap_or_else(|e| panic!("{name} {values:?}: {e}"));
        let mut out = vec![0.0; m.signals.len()];
        let st = m.decode_into(&data, &mut out).unwrap();
        assert_eq!(st.out_of_range, 0);
        for (i, s) in m.signals.iter().enumerate() {
            assert!(
                (out[i] - values[i]).abs() <= 0.5 * s.factor + 1e-9,
                "{name}.{}: sent {} got {} (data {data:02X?})",
                s.name,
                values[i],
                out[i]
            );
        }
    }
}

#[test]
fn intel_round_trip_with_signed_values_factors_and_offsets() {
    round_trip("IntelMsg");
    let db = CanDatabase::parse(ROUND_TRIP_DBC).unwrap();
    let m = db.message("IntelMsg").unwrap();
    // A hand-checked frame: S16 = −1 raw (0xFFFF) at bytes 2..3, everything else raw 0.
    let f = m.encode(&[("S16", -0.001)]).unwrap();
    assert_eq!(f.data(), &[0, 0, 0xFF, 0xFF, 0, 0, 0, 0]);
    let v = m.decode(f.data()).unwrap();
    assert_eq!(v["S13"], -10.0, "raw 0 → offset");
    assert!((v["S16"] + 0.001).abs() < 1e-12);
}

#[test]
fn motorola_round_trip_with_signed_values_factors_and_offsets() {
    round_trip("MotorolaMsg");
    let db = CanDatabase::parse(ROUND_TRIP_DBC).unwrap();
    let m = db.message("MotorolaMsg").unwrap();
    assert_eq!(m.id, CanId::Extended(1024), "DBC id 0x80000400 is extended id 0x400");
    // S16 (MSB at bit 23 = byte 2 bit 7) = −2 raw = 0xFFFE big-endian in bytes 2..3.
    let f = m.encode(&[("S16", -0.002)]).unwrap();
    assert_eq!(&f.data()[2..4], &[0xFF, 0xFE]);
    // U3 at the top of byte 0: raw 5 → 0b101x_xxxx.
    let f = m.encode(&[("U3", 5.0)]).unwrap();
    assert_eq!(f.data()[0], 0xA0);
}

#[test]
fn multiplexed_signals_decode_only_when_selected() {
    let db = CanDatabase::parse(ROUND_TRIP_DBC).unwrap();
    let m = db.message("MuxMsg").unwrap();
    assert_eq!(m.multiplexor, Some(0));
    assert_eq!(m.signals[2].mux, Mux::Multiplexed(0));
    let f0 = m.encode(&[("Sel", 0.0), ("Common", 7.0), ("A0", -12.3), ("B0", 4242.0)]).unwrap();
    let v = m.decode(f0.data()).unwrap();
    assert_eq!((v["Sel"], v["Common"], v["B0"]), (0.0, 7.0, 4242.0));
    assert!((v["A0"] + 12.3).abs() < 1e-9);
    assert!(!v.contains_key("A1"), "A1 is inactive with Sel = 0: {v:?}");
    let f1 = m.encode(&[("Sel", 1.0), ("A1", 3_000_000_000.0), ("A0", 99.0)]).unwrap();
    let v = m.decode(f1.data()).unwrap();
    assert_eq!(v["A1"], 3_000_000_000.0);
    assert!(!v.contains_key("A0") && !v.contains_key("B0"), "{v:?}");
    let mut out = [0.0; 5];
    m.decode_into(f1.data(), &mut out).unwrap();
    assert!(out[2].is_nan() && out[3].is_nan() && out[4] == 3e9);
    // Extended multiplexing is reported, not mis-decoded.
    let err = db.message("Extended").unwrap_err().to_string();
    assert!(err.contains("not supported"), "{err}");
}

#[test]
fn ieee_float_signals() {
    let db = CanDatabase::parse(ROUND_TRIP_DBC).unwrap();
    let m = db.message("FloatMsg").unwrap();
    assert_eq!(m.signals[0].kind, ValueKind::Float32);
    let f = m.encode(&[("F", -1.5), ("G", 7.0)]).unwrap();
    assert_eq!(&f.data()[..4], &(-1.5f32).to_bits().to_le_bytes());
    assert_eq!(&f.data()[4..], &3.0f32.to_bits().to_be_bytes(), "G = 2·raw + 1 → raw 3.0, Motorola");
    let v = m.decode(f.data()).unwrap();
    assert_eq!((v["F"], v["G"]), (-1.5, 7.0));
}

#[test]
fn ranges_and_lengths_are_checked() {
    let db = CanDatabase::parse(ROUND_TRIP_DBC).unwrap();
    let m = db.message("IntelMsg").unwrap();
    assert!(matches!(m.encode(&[("U3", 8.0)]), Err(EncodeError::Range { .. })));
    assert!(matches!(m.encode(&[("S16", f64::NAN)]), Err(EncodeError::NotFinite { .. })));
    // No declared range on S11: the raw range −1024..=1023 limits it.
    let e = m.encode(&[("S11", 1024.0)]).unwrap_err().to_string();
    assert!(e.contains("S11") && e.contains("1023"), "{e}");
    assert!(matches!(m.encode(&[("Nope", 1.0)]), Err(EncodeError::UnknownSignal { .. })));
    let mut out = [0.0; 6];
    assert!(m.decode_into(&[0; 7], &mut out).is_err(), "7 bytes for an 8-byte message");
    // U20 raw 0xFFFFF = 10585.75 is in range; the DBC max is exactly that. Declared range of
    // U3 is its full raw range, so craft an out-of-range S13 instead: raw −4096 → −2058.
    let mut d = [0u8; 8];
    d[0] = 0x00;
    d[1] = 0x80; // S13 bits 3..15: raw 0x1000 (sign bit) = −4096 → −2058 (the min, in range)
    assert_eq!(m.decode_into(&d, &mut out).unwrap().out_of_range, 0);
    let err = db.message("Missing").unwrap_err().to_string();
    assert!(err.contains("IntelMsg"), "the error lists the messages: {err}");
}

#[test]
fn our_dbc_files_parse_with_the_documented_layout() {
    let imu = CanDatabase::load(&graphs_can().join("ivru_imu.dbc")).unwrap();
    assert!(imu.unsupported().is_empty());
    let ids: Vec<(String, CanId)> = imu.messages().iter().map(|m| (m.name.clone(), m.id)).collect();
    assert_eq!(
        ids,
        [("IMU_Info", 0x100), ("IMU_Acc", 0x101), ("IMU_Rate", 0x102), ("IMU_Rpy", 0x103)]
            .map(|(n, i)| (n.to_string(), CanId::Standard(i)))
            .to_vec()
    );
    for m in &imu.messages()[1..] {
        assert_eq!(m.size, 8);
        let c = &m.signals[m.signal("Counter").unwrap()];
        assert_eq!((c.start_bit, c.size, c.kind, c.byte_order), (0, 16, ValueKind::Unsigned, ByteOrder::Intel));
        for (k, s) in m.signals.iter().filter(|s| s.name != "Counter").enumerate() {
            assert_eq!((s.start_bit, s.size, s.kind), (16 + 16 * k as u16, 16, ValueKind::Signed), "{}.{}", m.name, s.name);
        }
    }
    let feet = CanDatabase::load(&graphs_can().join("foot_sensors.dbc")).unwrap();
    assert!(feet.unsupported().is_empty());
    let names: Vec<&str> = feet.messages().iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["FootR_Force", "FootR_Torque", "FootR_Status", "FootL_Force", "FootL_Torque", "FootL_Status"]);
    assert_eq!(feet.message("FootL_Status").unwrap().id, CanId::Standard(0x192));
}
