//! The real-time runner's rate-group threads allocate nothing after their first release:
//! cross-group values and recorded samples travel through rings preallocated before the
//! threads start. A counting allocator counts, per release phase, every allocation made on a
//! thread that `gaitflow_framework::rt::control_thread_releases` marks as a rate-group
//! thread. (Alone in its binary: the counters are global, and other tests' threads would add
//! to them.)

mod common;
use common::*;
use gaitflow_framework::rt::control_thread_releases;
use gaitflow_framework::{RealTimeOptions, RunOptions};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;
/// Allocations on rate-group threads before the end of their first release, and after it.
static FIRST: AtomicU64 = AtomicU64::new(0);
static AFTER: AtomicU64 = AtomicU64::new(0);
/// Size of the latest allocation after the first release (for the failure message).
static LAST_SIZE: AtomicU64 = AtomicU64::new(0);

fn count(size: usize) {
    match control_thread_releases() {
        None => {}
        Some(0) => {
            FIRST.fetch_add(1, Ordering::Relaxed);
        }
        Some(_) => {
            AFTER.fetch_add(1, Ordering::Relaxed);
            LAST_SIZE.store(size as u64, Ordering::Relaxed);
        }
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static A: Counting = Counting;

/// Three rate groups, events into a slower group and into a triggered block, a block slower
/// than a base tick, links back from the slow groups: every path of the runner.
const GRAPH: &str = r#"(
    rates: { "fast": 1000, "mid": 250, "slow": 50 },
    seed: 11,
    blocks: [
        (name: "src", kind: "TickOut", rate: "fast", params: (offset: 1.0)),
        (name: "em", kind: "Emit", rate: "fast", params: (at: [3, 17, 18, 45, 81, 140, 900, 1500])),
        (name: "cnt", kind: "Count", rate: "slow"),
        (name: "trig", kind: "Count", trigger: "em.ev"),
        (name: "slowwork", kind: "Busy", rate: "slow", params: (micros: 300)),
        (name: "midgain", kind: "Gain", rate: "mid", params: (k: 0.5)),
        (name: "back", kind: "Gain", rate: "fast", params: (k: 2.0)),
    ],
    wires: [
        "em.ev -> cnt.ev",
        "em.ev -> trig.ev",
        "src.y -> slowwork.u",
        "slowwork.y -> midgain.u",
        "midgain.y -> back.u",
    ],
    record: All,
)"#;

#[test]
fn rate_group_threads_allocate_nothing_after_their_first_release() {
    let lock = {
        let mut p = program(GRAPH);
        p.run_to_mcap(2000, None, &RunOptions::default()).unwrap().1
    };
    for (what, rt) in [
        ("free run", RealTimeOptions { time_scale: None, ..Default::default() }),
        ("paced at 10x", RealTimeOptions { time_scale: Some(0.1), ..Default::default() }),
    ] {
        let mut p = program(GRAPH);
        let (f0, a0) = (FIRST.load(Ordering::Relaxed), AFTER.load(Ordering::Relaxed));
        let (report, bytes) = p.run_to_mcap(2000, Some(&rt), &RunOptions { profile: true, ..Default::default() }).unwrap();
        let (first, after) = (FIRST.load(Ordering::Relaxed) - f0, AFTER.load(Ordering::Relaxed) - a0);
        println!("{what}: {first} allocations on rate-group threads up to their first release, {after} after it");
        assert_eq!(report.groups.iter().map(|g| g.releases).collect::<Vec<_>>(), vec![2000, 500, 100]);
        assert_same_mcap(&lock, &bytes);
        assert_eq!(
            after,
            0,
            "{what}: {after} allocations after the first release (the latest of {} bytes)",
            LAST_SIZE.load(Ordering::Relaxed)
        );
    }
}

#[test]
fn the_counter_sees_allocations_on_rate_group_threads() {
    // Negative control: a block that allocates in every step is counted.
    let mut p = program(r#"(rates: { "fast": 1000 }, blocks: [(name: "a", kind: "Alloc", rate: "fast")], wires: [])"#);
    let a0 = AFTER.load(Ordering::Relaxed);
    p.run_realtime::<std::io::Cursor<Vec<u8>>>(
        100,
        None,
        &RunOptions::default(),
        &RealTimeOptions { time_scale: None, ..Default::default() },
    )
    .unwrap();
    let after = AFTER.load(Ordering::Relaxed) - a0;
    assert!(after >= 99, "the allocating block's 99 later steps were counted: {after}");
}
