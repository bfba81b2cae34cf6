//! The full walking stack (`graphs/push_in_place_full.ron`: 1 kHz local control, simulator
//! and EKF, the 50 Hz footstep optimiser and viz group) in the real-time runner, free-running
//! and recording every selected wire: after their first release, the rate-group threads
//! make no allocation — neither in the runner (cross-group values and recorded samples go
//! through preallocated rings) nor in any block's step. A counting allocator counts the
//! allocations of the threads that `gaitflow_framework::rt::control_thread_releases` marks
//! (framework/tests/rt_alloc.rs shows that it counts an allocating block).

use gaitflow_framework::rt::control_thread_releases;
use gaitflow_framework::{RealTimeOptions, RunOptions, build, load_file};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

mod common;

struct Counting;
static FIRST: AtomicU64 = AtomicU64::new(0);
static AFTER: AtomicU64 = AtomicU64::new(0);
/// Release count and size of the latest allocation after the first release.
static LAST: AtomicU64 = AtomicU64::new(0);

fn count(size: usize) {
    match control_thread_releases() {
        None => {}
        Some(0) => {
            FIRST.fetch_add(1, Ordering::Relaxed);
        }
        Some(r) => {
            AFTER.fetch_add(1, Ordering::Relaxed);
            LAST.store((r << 32) | size as u64, Ordering::Relaxed);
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

#[test]
fn the_full_stack_allocates_nothing_on_its_rate_group_threads_after_the_first_release() {
    let spec = load_file(&common::graph("push_in_place_full.ron"), &["duration_s=1.5".to_string()]).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.default_ticks(1.5);
    let rt = RealTimeOptions { time_scale: None, ..Default::default() };
    let (report, bytes) =
        p.run_to_mcap(ticks, Some(&rt), &RunOptions { profile: true, ..Default::default() }).unwrap_or_else(|e| panic!("{e}"));
    let (first, after) = (FIRST.load(Ordering::Relaxed), AFTER.load(Ordering::Relaxed));
    let last = LAST.load(Ordering::Relaxed);
    println!(
        "{} ticks, {} groups, {} recorded channels ({} kB): {first} allocations on rate-group threads up to their first release, {after} after it",
        ticks,
        report.groups.len(),
        p.channels.len(),
        bytes.len() / 1000
    );
    assert!(report.groups.iter().all(|g| g.releases > 0), "{report}");
    assert_eq!(after, 0, "allocations after the first release (the latest at release {}, {} bytes)", last >> 32, last & 0xFFFF_FFFF);
}
