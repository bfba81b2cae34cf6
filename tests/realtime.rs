//! Real-time deployment. The full walking stack (`graphs/push_in_place_full.ron`: 1 kHz local control, simulator
//! and EKF, the 50 Hz footstep optimiser and viz group) in the real-time runner, free-running
//! and recording every selected wire: after their first release, the rate-group threads
//! make no allocation — neither in the runner (cross-group values and recorded samples go
//! through preallocated rings) nor in any block's step. A counting allocator counts the
//! allocations of the threads that `gaitflow_framework::rt::control_thread_releases` marks
//! (framework/tests/rt_alloc.rs shows that it counts an allocating block). And `run
//! --mlockall` without the privilege stops with a message that says what is missing.

use gaitflow_framework::rt::{control_thread_releases, stepping_block, thread_group};
use gaitflow_framework::{RealTimeOptions, RunOptions, build, load_file};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

mod common;

struct Counting;
static FIRST: AtomicU64 = AtomicU64::new(0);
static AFTER: AtomicU64 = AtomicU64::new(0);
/// Release count and size of the latest allocation after the first release.
static LAST: AtomicU64 = AtomicU64::new(0);
/// Allocations after the first release by (group, block) (`[g][MAX_BLOCKS]`: outside steps).
const MAX_BLOCKS: usize = 64;
thread_local! {
    static IN_BT: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}
/// Allocations after the first release by group and log2 of the size.
static SIZES: [[AtomicU64; 65]; 4] = [const { [const { AtomicU64::new(0) }; 65] }; 4];
static BY_BLOCK: [[AtomicU64; MAX_BLOCKS + 1]; 4] = [const { [const { AtomicU64::new(0) }; MAX_BLOCKS + 1] }; 4];

fn count(size: usize) {
    match control_thread_releases() {
        None => {}
        Some(0) => {
            FIRST.fetch_add(1, Ordering::Relaxed);
        }
        Some(r) => {
            AFTER.fetch_add(1, Ordering::Relaxed);
            LAST.store((r << 32) | size as u64, Ordering::Relaxed);
            let (g, b) = stepping_block().map_or((thread_group().unwrap_or(0), MAX_BLOCKS), |(g, b)| (g, b.min(MAX_BLOCKS - 1)));
            BY_BLOCK[g.min(3)][b].fetch_add(1, Ordering::Relaxed);
            // GAITFLOW_ALLOC_BACKTRACE=1: print where (the guard keeps the printing's own
            // allocations out).
            if !IN_BT.with(|c| c.replace(true)) {
                if std::env::var_os("GAITFLOW_ALLOC_BACKTRACE").is_some() {
                    eprintln!("allocation of {size} bytes at release {r}:\n{}", std::backtrace::Backtrace::force_capture());
                }
                IN_BT.with(|c| c.set(false));
            }
            SIZES[g.min(3)][(usize::BITS - size.leading_zeros()) as usize].fetch_add(1, Ordering::Relaxed);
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
    for (g, names) in p.schedule.iter().enumerate() {
        for (b, row) in BY_BLOCK[g.min(3)].iter().enumerate() {
            let n = row.load(Ordering::Relaxed);
            if n > 0 {
                let who = names.get(b).map_or("(the runner, outside block steps)", String::as_str);
                println!("  group {} {who}: {n} allocations after the first release", p.groups[g].name);
            }
        }
    }
    for (g, row) in SIZES.iter().enumerate().take(p.groups.len()) {
        let sizes: Vec<String> = row
            .iter()
            .enumerate()
            .filter(|(_, n)| n.load(Ordering::Relaxed) > 0)
            .map(|(b, n)| format!("<{}: {}", 1u64 << b, n.load(Ordering::Relaxed)))
            .collect();
        if !sizes.is_empty() {
            println!("  group {} allocation sizes (bytes): {}", p.groups[g].name, sizes.join(", "));
        }
    }
    assert!(report.groups.iter().all(|g| g.releases > 0), "{report}");
    assert_eq!(after, 0, "allocations after the first release (the latest at release {}, {} bytes)", last >> 32, last & 0xFFFF_FFFF);
}

#[cfg(target_os = "linux")]
#[test]
fn mlockall_without_the_privilege_fails_clearly() {
    use std::os::unix::process::CommandExt;
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_gaitflow"));
    c.args(["run", "graphs/demo_pid.ron", "--duration", "0.05", "--realtime", "--mlockall"]).current_dir(env!("CARGO_MANIFEST_DIR"));
    // SAFETY: only async-signal-safe libc calls between fork and exec.
    unsafe {
        c.pre_exec(|| {
            // A 64 kB locked-memory limit, and no CAP_IPC_LOCK after exec (which would ignore
            // the limit) even when the tests run as root.
            let lim = libc::rlimit { rlim_cur: 65536, rlim_max: 65536 };
            if libc::setrlimit(libc::RLIMIT_MEMLOCK, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if libc::geteuid() == 0 && libc::prctl(libc::PR_CAPBSET_DROP, 14 /* CAP_IPC_LOCK */, 0, 0, 0) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let out = c.output().expect("run gaitflow");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert!(err.contains("--mlockall: cannot lock the process's memory"), "{err}");
    assert!(err.contains("the locked-memory limit is 64 kB") && err.contains("CAP_IPC_LOCK"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
