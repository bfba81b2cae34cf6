//! CAN decoding: one full 1 kHz sensor set — the IMU's four frames (`graphs/can/ivru_imu.dbc`)
//! and both foot boards' three frames each (`graphs/can/foot_sensors.dbc`), ten frames —
//! decoded by the DBC-driven `ImuDecoder` + `FootDecoder` (counter and range checks,
//! inclination conversion included) against a hand-written decoder of the same frames that
//! does the same work with the layout hard-coded.
//!
//! And the other direction, what `SimCanGateway` does every tick in a HIL run: one sensor set
//! ENCODED by the DBC-driven `ImuEncoder` + `FootEncoder` (range saturation, roll/pitch from
//! the inclinations, counters) against a hand-written encoder with the layout hard-coded.

mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_hw::can::sim_gateway::EncodeCounts;
use gaitflow_hw::can::{
    CanDatabase, CanFrame, CanId, FootDecoder, FootEncoder, ImuDecoder, ImuEncoder, ImuSample, inclination_rates, inclinations_from_rpy,
    roll_pitch_from_inclinations,
};
use nalgebra::{Vector2, Vector3};
use std::hint::black_box;
use std::path::PathBuf;

const SETS: usize = 1024;

fn sets() -> Vec<[CanFrame; 10]> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("graphs/can");
    let imu = CanDatabase::load(&dir.join("ivru_imu.dbc")).unwrap();
    let feet = CanDatabase::load(&dir.join("foot_sensors.dbc")).unwrap();
    (0..SETS)
        .map(|k| {
            let c = k as f64;
            let x = (k % 97) as f64 / 97.0;
            let i = |n: &str, v: &[(&str, f64)]| imu.message(n).unwrap().encode(v).unwrap();
            let f = |n: &str, v: &[(&str, f64)]| feet.message(n).unwrap().encode(v).unwrap();
            [
                i("IMU_Info", &[("Counter", c), ("Aligned", 1.0)]),
                i("IMU_Acc", &[("Counter", c), ("AccX", 0.1 * x), ("AccY", -0.2 * x), ("AccZ", 9.81 + x)]),
                i("IMU_Rate", &[("Counter", c), ("RateX", 0.1 * x), ("RateY", -0.3 * x), ("RateZ", 0.05)]),
                i("IMU_Rpy", &[("Counter", c), ("Roll", 0.02 * x), ("Pitch", -0.05 * x), ("Yaw", 1.0)]),
                f("FootR_Force", &[("Counter", c), ("Fx", 10.0 * x), ("Fy", -5.0), ("Fz", 300.0 + 100.0 * x)]),
                f("FootR_Torque", &[("Counter", c), ("Tx", x), ("Ty", -2.0 * x), ("Tz", 0.1)]),
                f("FootR_Status", &[("Counter", c), ("Contact1", 1.0), ("Contact3", 1.0)]),
                f("FootL_Force", &[("Counter", c), ("Fx", -10.0 * x), ("Fy", 5.0), ("Fz", 200.0 - 100.0 * x)]),
                f("FootL_Torque", &[("Counter", c), ("Tx", -x), ("Ty", 2.0 * x), ("Tz", -0.1)]),
                f("FootL_Status", &[("Counter", c), ("Contact2", 1.0)]),
            ]
        })
        .collect()
}

/// The same decoding with the layout of the two DBC files hard-coded.
#[derive(Default)]
struct HandDecoder {
    counters: [Option<u16>; 10],
    gaps: u64,
    acc: Vector3<f64>,
    rate: Vector3<f64>,
    rpy: Vector3<f64>,
    incl: Vector2<f64>,
    incl_rate: Vector2<f64>,
    imu_status: u32,
    status: u32,
    wrench: [f64; 12],
    contacts: [bool; 8],
    last_rx: [u64; 10],
}

impl HandDecoder {
    fn handle(&mut self, f: &CanFrame, tick: u64) {
        let CanId::Standard(id) = f.id() else { return };
        let slot = match id {
            0x100..=0x103 => usize::from(id - 0x100),
            0x180..=0x182 => 4 + usize::from(id - 0x180),
            0x190..=0x192 => 7 + usize::from(id - 0x190),
            _ => return,
        };
        let d = f.data();
        let need = if slot == 6 || slot == 9 { 4 } else { 8 };
        if d.len() < need {
            return;
        }
        let c = u16::from_le_bytes([d[0], d[1]]);
        if let Some(p) = self.counters[slot]
            && c.wrapping_sub(p) != 1
        {
            self.gaps += 1;
        }
        self.counters[slot] = Some(c);
        self.last_rx[slot] = tick;
        let i16s = |k: usize| f64::from(i16::from_le_bytes([d[2 + 2 * k], d[3 + 2 * k]]));
        let v3 = |s: f64| Vector3::new(i16s(0) * s, i16s(1) * s, i16s(2) * s);
        match slot {
            0 => self.imu_status = u32::from(d[2] & 0x0F),
            1 => self.acc = v3(0.002),
            2 | 3 => {
                if slot == 2 {
                    self.rate = v3(0.0002);
                } else {
                    self.rpy = v3(0.0001);
                }
                self.incl = inclinations_from_rpy(&self.rpy);
                self.incl_rate = inclination_rates(&self.rpy, &self.rate);
            }
            4 | 5 | 7 | 8 => {
                let base = if slot < 7 { 0 } else { 6 } + if slot == 4 || slot == 7 { 0 } else { 3 };
                let s = if slot == 4 || slot == 7 { 0.1 } else { 0.01 };
                for k in 0..3 {
                    self.wrench[base + k] = i16s(k) * s;
                }
            }
            _ => {
                let foot = usize::from(slot == 9);
                for k in 0..4 {
                    self.contacts[4 * foot + k] = d[2] & (1 << k) != 0;
                }
                let shift = 16 * foot as u32;
                self.status = (self.status & !(0xFFFF << shift)) | (u32::from(d[3] & 0x07) << shift);
            }
        }
    }
}

/// The gateway's encoding with the layout of the two DBC files hard-coded.
#[derive(Default)]
struct HandEncoder {
    imu_counter: u16,
    foot_counter: [u16; 2],
}

fn q(v: f64, step: f64, lo: f64, hi: f64) -> [u8; 2] {
    ((v.clamp(lo, hi) / step).round() as i16).to_le_bytes()
}

impl HandEncoder {
    fn encode(&mut self, s: &ImuSample, w: &[f64; 12], sw: [bool; 2], out: &mut [CanFrame; 10]) -> bool {
        let Some([roll, pitch]) = roll_pitch_from_inclinations(&s.inclination_rad) else { return false };
        let c = self.imu_counter.to_le_bytes();
        self.imu_counter = self.imu_counter.wrapping_add(1);
        let three = |id: u16, c: [u8; 2], v: [f64; 3], step: f64, lim: f64| {
            let (a, b, d) = (q(v[0], step, -lim, lim), q(v[1], step, -lim, lim), q(v[2], step, -lim, lim));
            CanFrame::from_array(CanId::Standard(id), [c[0], c[1], a[0], a[1], b[0], b[1], d[0], d[1]], 8)
        };
        let (a, g) = (s.acceleration_m_per_s2, s.angular_velocity_rad_per_s);
        out[0] = CanFrame::from_array(CanId::Standard(0x100), [c[0], c[1], (s.status & 0x0F) as u8, 1, 0, 0, 0, 0], 8);
        out[1] = three(0x101, c, [a.x, a.y, a.z], 0.002, 65.534);
        out[2] = three(0x102, c, [g.x, g.y, g.z], 0.0002, 6.5534);
        out[3] = three(0x103, c, [roll, pitch, s.yaw_rad], 0.0001, 3.2767);
        for foot in 0..2 {
            let c = self.foot_counter[foot].to_le_bytes();
            self.foot_counter[foot] = self.foot_counter[foot].wrapping_add(1);
            let base = 0x180 + 0x10 * foot as u16;
            let b = 6 * foot;
            out[4 + 3 * foot] = three(base, c, [w[b], w[b + 1], w[b + 2]], 0.1, 3276.7);
            out[5 + 3 * foot] = three(base + 1, c, [w[b + 3], w[b + 4], w[b + 5]], 0.01, 327.67);
            out[6 + 3 * foot] = CanFrame::from_array(CanId::Standard(base + 2), [c[0], c[1], u8::from(sw[foot]), 0, 0, 0, 0, 0], 4);
        }
        true
    }
}

fn encode_bench(c: &mut Criterion) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("graphs/can");
    let imu_db = CanDatabase::load(&dir.join("ivru_imu.dbc")).unwrap();
    let feet_db = CanDatabase::load(&dir.join("foot_sensors.dbc")).unwrap();
    let mut imu = ImuEncoder::new(&imu_db, 0).unwrap();
    let mut feet = FootEncoder::new(&feet_db, ["FootR", "FootL"], 0).unwrap();
    let mut hand = HandEncoder::default();
    let inputs: Vec<(ImuSample, [f64; 12], [bool; 2])> = (0..SETS)
        .map(|k| {
            let x = (k % 97) as f64 / 97.0;
            let s = ImuSample {
                inclination_rad: Vector2::new(-0.05 * x, 0.02 * x),
                angular_velocity_rad_per_s: Vector3::new(0.1 * x, -0.3 * x, 0.05),
                acceleration_m_per_s2: Vector3::new(0.1 * x, -0.2 * x, 9.81 + x),
                yaw_rad: 1.0,
                status: 0,
            };
            let w = [10.0 * x, -5.0, 300.0 + 100.0 * x, x, -2.0 * x, 0.1, -10.0 * x, 5.0, 200.0 - 100.0 * x, -x, 2.0 * x, -0.1];
            (s, w, [k % 2 == 0, true])
        })
        .collect();
    let blank = CanFrame::from_array(CanId::Standard(0), [0; 8], 0);
    let (mut a4, mut a6, mut h10) = ([blank; 4], [blank; 6], [blank; 10]);
    // Both encoders put the same bytes on the wire.
    for (s, w, sw) in inputs.iter().take(50) {
        let mut counts = EncodeCounts::default();
        assert_eq!(imu.encode(s, &mut a4, &mut counts), 4);
        assert_eq!(feet.encode(w, *sw, 0, &mut a6, &mut counts), 6);
        assert!(hand.encode(s, w, *sw, &mut h10));
        let dbc: Vec<&CanFrame> = a4.iter().chain(a6.iter()).collect();
        for (d, h) in dbc.iter().zip(&h10) {
            assert_eq!(**d, *h, "DBC and hand-written encoders disagree");
        }
    }
    let mut g = c.benchmark_group("can");
    let mut k = 0usize;
    g.bench_function("dbc_encode_1khz_sensor_set", |b| {
        b.iter_custom(|iters| {
            util::timed("dbc_enc", iters, || {
                let (s, w, sw) = &inputs[k % SETS];
                let mut counts = EncodeCounts::default();
                let n = imu.encode(black_box(s), &mut a4, &mut counts) + feet.encode(black_box(w), *sw, 0, &mut a6, &mut counts);
                black_box((n, &a4, &a6, counts));
                k += 1;
            })
        })
    });
    let mut k = 0usize;
    g.bench_function("hand_encode_1khz_sensor_set", |b| {
        b.iter_custom(|iters| {
            util::timed("hand_enc", iters, || {
                let (s, w, sw) = &inputs[k % SETS];
                black_box(hand.encode(black_box(s), black_box(w), *sw, &mut h10));
                black_box(&h10);
                k += 1;
            })
        })
    });
    g.finish();
    let (d, h) = (util::mean_ns("dbc_enc") / 1000.0, util::mean_ns("hand_enc") / 1000.0);
    println!(
        "can: DBC-driven encode (SimCanGateway) {d:.3} µs per 1 kHz sensor set (10 frames) vs hand-written {h:.3} µs: ratio {:.2}x",
        d / h
    );
}

fn bench(c: &mut Criterion) {
    let sets = sets();
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("graphs/can");
    let imu_db = CanDatabase::load(&dir.join("ivru_imu.dbc")).unwrap();
    let feet_db = CanDatabase::load(&dir.join("foot_sensors.dbc")).unwrap();
    let mut imu = ImuDecoder::new(&imu_db, 0, 11).unwrap();
    let mut feet = FootDecoder::new(&feet_db, ["FootR", "FootL"], 0, 3).unwrap();
    let mut hand = HandDecoder::default();
    // The two decoders agree on the values.
    for (k, s) in sets.iter().take(50).enumerate() {
        for f in s {
            if !imu.handle(f, k as u64) {
                feet.handle(f, k as u64);
            }
            hand.handle(f, k as u64);
        }
        assert!((imu.reading().inclination_rad - hand.incl).norm() < 1e-12);
        assert!((imu.reading().acceleration_m_per_s2 - hand.acc).norm() < 1e-12);
        assert!(feet.reading().wrench.iter().zip(hand.wrench).all(|(a, b)| (a - b).abs() < 1e-9));
        assert_eq!(feet.reading().contact_elements, hand.contacts);
        assert_eq!(feet.reading().status, hand.status);
        assert_eq!(imu.reading().status, hand.imu_status);
    }
    let mut g = c.benchmark_group("can");
    let mut k = 0usize;
    g.bench_function("dbc_decode_1khz_sensor_set", |b| {
        b.iter_custom(|iters| {
            util::timed("dbc", iters, || {
                let s = &sets[k % SETS];
                for f in black_box(s) {
                    if !imu.handle(f, k as u64) {
                        feet.handle(f, k as u64);
                    }
                }
                black_box((imu.reading(), feet.reading()));
                k += 1;
            })
        })
    });
    let mut k = 0usize;
    g.bench_function("hand_decode_1khz_sensor_set", |b| {
        b.iter_custom(|iters| {
            util::timed("hand", iters, || {
                let s = &sets[k % SETS];
                for f in black_box(s) {
                    hand.handle(f, k as u64);
                }
                black_box((&hand.incl, &hand.incl_rate, &hand.wrench, hand.gaps, hand.last_rx, hand.status, hand.imu_status));
                k += 1;
            })
        })
    });
    g.finish();
    let (d, h) = (util::mean_ns("dbc") / 1000.0, util::mean_ns("hand") / 1000.0);
    println!(
        "can: DBC-driven decode {d:.3} µs per 1 kHz sensor set (IMU 4 frames + 2 foot boards × 3 frames) vs hand-written {h:.3} µs: ratio {:.2}x ({:.1} ns vs {:.1} ns per frame)",
        d / h,
        d * 100.0,
        h * 100.0
    );
}

criterion_group!(benches, bench, encode_bench);
criterion_main!(benches);
