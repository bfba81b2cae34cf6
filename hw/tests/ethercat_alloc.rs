//! Allocations of the EthercatBus block's step after start: 4 bus cycles per tick (and, paced with
//! distributed clocks, one cycle per 4 kHz step) through
//! ethercrab and the virtual segment. A good cycle allocates nothing (the virtual link answers
//! a frame while ethercrab wakes its sender, before the reply future arms a timer). A lost
//! frame makes ethercrab's reply future arm its PDU timer, which async-io's timer reactor
//! books with an allocation or two — so the fault path (lost frames, watchdog, reset) is
//! held to at most 2 allocations per lost frame. (The counting allocator is the blocks tests'
//! per-thread one.)

use gaitflow_framework::port::EventCell;
use gaitflow_framework::testing::{Harness, HarnessOptions};
use gaitflow_hw::ethercat::EthercatBus;
use nalgebra::SVector;
use std::path::PathBuf;

#[path = "../../blocks/tests/common/mod.rs"]
mod common;

#[global_allocator]
static A: common::Counting = common::Counting;

#[test]
fn stepping_the_bus_allocates_nothing() {
    let o = HarnessOptions { base_rate_hz: 1000, period_ticks: Some(1), dir: PathBuf::from("."), seed: 0 };
    let mut h = Harness::with::<EthercatBus>(
        "(drives: 24, link: Virtual((drives: 24, faults: (drop_frames: [(from_cycle: 2400, count: 1), (from_cycle: 3000, count: 8)]))))",
        o,
    )
    .unwrap();
    let th = h.input::<SVector<f64, 24>>("theta_d");
    let reset = h.input::<EventCell<()>>("reset");
    let fault = h.output::<bool>("fault");
    let mut v = SVector::<f64, 24>::zeros();
    // Warm-up: enabling, first timers, first frames.
    for k in 0..200 {
        v.fill((k as f64 * 0.01).sin());
        h.set(&th, v);
        h.step();
    }
    let before = common::allocations();
    for k in 200..590 {
        v.fill((k as f64 * 0.01).sin());
        h.set(&th, v);
        h.step();
    }
    let good = common::allocations() - before;
    println!("390 ticks (1560 good bus cycles, 24 drives): {good} allocations");
    assert_eq!(good, 0);
    let before = common::allocations();
    let mut faulted = false;
    for k in 590..1500 {
        if k == 1000 {
            h.fire(&reset, ());
        }
        v.fill((k as f64 * 0.01).sin());
        h.set(&th, v);
        h.step();
        faulted |= h.get(&fault);
    }
    let n = common::allocations() - before;
    println!("910 ticks (3640 bus cycles, 9 lost frames, a watchdog fault and a reset): {n} allocations");
    assert!(faulted, "the scheduled loss must fault the bus");
    assert!(n <= 2 * 9, "{n} allocations for 9 lost frames");
}

/// The paced timing (4 kHz, one cycle per step) with distributed clocks: the reference
/// clock's FRMW in every frame and the DC reply handling allocate nothing either.
#[test]
fn stepping_the_paced_bus_with_distributed_clocks_allocates_nothing() {
    let o = HarnessOptions { base_rate_hz: 4000, period_ticks: Some(1), dir: PathBuf::from("."), seed: 0 };
    let mut h = Harness::with::<EthercatBus>(
        "(drives: 24, bus_cycles_per_tick: 1, cycles_per_target: 4, distributed_clocks: true, dc_static_sync_iterations: 100,
          link: Virtual((drives: 24)))",
        o,
    )
    .unwrap();
    let th = h.input::<SVector<f64, 24>>("theta_d");
    let mut v = SVector::<f64, 24>::zeros();
    for k in 0..800 {
        v.fill((k as f64 * 0.0025).sin());
        h.set(&th, v);
        h.step();
    }
    let before = common::allocations();
    for k in 800..2400 {
        v.fill((k as f64 * 0.0025).sin());
        h.set(&th, v);
        h.step();
    }
    let n = common::allocations() - before;
    println!("1600 paced bus cycles with DC, 24 drives: {n} allocations");
    assert_eq!(n, 0);
}
