//! CAN decoding: one full 1 kHz sensor set — the IMU's four frames (`graphs/can/ivru_imu.dbc`)
//! and both foot boards' three frames each (`graphs/can/foot_sensors.dbc`), ten frames —
//! decoded by the DBC-driven `ImuDecoder` + `FootDecoder` (counter and range checks,
//! inclination conversion included) against a hand-written decoder of the same frames that
//! does the same work with the layout hard-coded.

mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_hw::can::{CanDatabase, CanFrame, CanId, FootDecoder, ImuDecoder, inclination_rates, inclinations_from_rpy};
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

criterion_group!(benches, bench);
criterion_main!(benches);
