//! After start, stepping the CAN sensor blocks allocates nothing: receiving from the
//! in-memory bus, DBC decoding into preallocated buffers, counter/timeout checks, the
//! inclination conversion and writing the outputs — with fresh, stale and faulty data.
//! (Counted per thread by the blocks tests' allocator, `blocks/tests/common`.)

use gaitflow_framework::testing::{Harness, HarnessOptions};
use gaitflow_hw::can::{CanDatabase, CanFootSensors, CanFrame, CanImu, CanTransport, InMemoryBus};
use std::path::PathBuf;

#[path = "../../blocks/tests/common/mod.rs"]
mod common;

#[global_allocator]
static A: common::Counting = common::Counting;

#[test]
fn stepping_the_can_blocks_allocates_nothing() {
    let graphs = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../graphs");
    let o = || HarnessOptions { base_rate_hz: 1000, period_ticks: Some(1), dir: graphs.clone(), seed: 0 };
    let mut imu = Harness::with::<CanImu>(r#"(transport: InMemory(name: "alloc"))"#, o()).unwrap();
    let mut feet = Harness::with::<CanFootSensors>(r#"(transport: InMemory(name: "alloc"))"#, o()).unwrap();
    let mut tx = InMemoryBus::named("alloc").endpoint();
    let idb = CanDatabase::load(&graphs.join("can/ivru_imu.dbc")).unwrap();
    let fdb = CanDatabase::load(&graphs.join("can/foot_sensors.dbc")).unwrap();
    // 1000 ms of traffic, encoded up front: IMU at 200 Hz, feet at 1 kHz, with a counter gap,
    // a fault flag, a short frame and a 20 ms silence of the IMU.
    let mut plan: Vec<Vec<CanFrame>> = Vec::new();
    for t in 0..1000u16 {
        let mut f = Vec::new();
        if t % 5 == 0 && !(500..520).contains(&t) {
            let c = f64::from(t / 5 + u16::from(t > 300));
            let err = if (600..610).contains(&t) { 1.0 } else { 0.0 };
            f.push(idb.message("IMU_Info").unwrap().encode(&[("Counter", c), ("ErrGyro", err)]).unwrap());
            f.push(idb.message("IMU_Acc").unwrap().encode(&[("Counter", c), ("AccZ", 9.81)]).unwrap());
            f.push(idb.message("IMU_Rate").unwrap().encode(&[("Counter", c), ("RateX", 0.01 * f64::from(t % 7))]).unwrap());
            f.push(idb.message("IMU_Rpy").unwrap().encode(&[("Counter", c), ("Roll", 0.001 * f64::from(t % 11))]).unwrap());
        }
        for p in ["FootR", "FootL"] {
            let c = f64::from(t);
            f.push(fdb.message(&format!("{p}_Force")).unwrap().encode(&[("Counter", c), ("Fz", 300.0 + f64::from(t % 13))]).unwrap());
            f.push(fdb.message(&format!("{p}_Torque")).unwrap().encode(&[("Counter", c), ("Tx", 1.0)]).unwrap());
            f.push(fdb.message(&format!("{p}_Status")).unwrap().encode(&[("Counter", c), ("Contact2", 1.0)]).unwrap());
        }
        if t == 700 {
            f.push(CanFrame::new(idb.message("IMU_Acc").unwrap().id, &[1, 2]).unwrap());
        }
        plan.push(f);
    }
    let stale = imu.output::<bool>("stale");
    let fault = feet.output::<bool>("fault");
    // Warm-up step (first use of everything), then count.
    tx.send_all(&plan[0]).unwrap();
    imu.step();
    feet.step();
    let before = common::allocations();
    let mut stale_steps = 0;
    for f in &plan[1..] {
        tx.send_all(f).unwrap();
        imu.step();
        feet.step();
        stale_steps += usize::from(imu.get(&stale));
        assert!(!feet.get(&fault));
    }
    let n = common::allocations() - before;
    assert_eq!(n, 0, "{n} allocations in 999 steps of two blocks");
    assert_eq!(stale_steps, 13, "last sample before the silence at tick 495: stale at ticks 507..=519");
}
