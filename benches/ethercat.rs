//! EtherCAT: one 4 kHz bus cycle of LOLA's 24 joint drives (thesis 3.3.4: the bus cycles at
//! 4 kHz, i.e. a 250 µs budget per cycle) through ethercrab's MainDevice — output packing,
//! frame assembly, the in-process virtual segment (24 emulated ESCs with CiA 402 drives),
//! reply matching, working-counter and AL-state evaluation, input unpacking — against the
//! baseline of the virtual segment alone answering the very same frames (what the wire and
//! the devices cost), measured in the same run; and the same cycle with distributed clocks
//! configured (SYNC0 on every drive, the reference clock's time distributed by an FRMW in
//! every process-data frame) against the cycle without, in the same run.

mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_hw::ethercat::{
    BusMaster, BusOptions, CycleOutcome, DcOptions, DriveInputs, DriveOutputs, Link, SegmentParams, VirtualSegment,
};
use std::hint::black_box;
use std::time::Duration;

const N: usize = 24;

fn bench(c: &mut Criterion) {
    let seg = VirtualSegment::new(&SegmentParams { drives: N, ..SegmentParams::default() }).shared();
    let mut bus = BusMaster::open(Link::Virtual(seg.clone()), &BusOptions { drives: N, ..BusOptions::default() }).unwrap();
    let mut out = [DriveOutputs::default(); N];
    let mut inp = [DriveInputs::default(); N];
    let mut op = [false; N];
    for o in out.iter_mut() {
        o.controlword = 0x0006;
    }
    // One cycle's frames, for the baseline.
    seg.lock().set_capture(true);
    assert_eq!(bus.cycle(&out, &mut inp, &mut op), CycleOutcome::Ok);
    let frames = seg.lock().take_captured();
    seg.lock().set_capture(false);
    println!(
        "ethercat: one cycle of {N} drives = {} frame(s) of {:?} bytes",
        frames.len(),
        frames.iter().map(Vec::len).collect::<Vec<_>>()
    );
    let mut g = c.benchmark_group("ethercat");
    let mut k = 0i32;
    g.bench_function("ethercrab_cycle_24_drives", |b| {
        b.iter_custom(|iters| {
            util::timed("crab", iters, || {
                k = k.wrapping_add(1);
                for (i, o) in out.iter_mut().enumerate() {
                    o.target_position = k + i as i32;
                }
                let r = bus.cycle(black_box(&out), &mut inp, &mut op);
                assert_eq!(r, CycleOutcome::Ok);
                black_box(&inp);
            })
        })
    });
    let dc_seg = VirtualSegment::new(&SegmentParams { drives: N, distributed_clocks: true, ..SegmentParams::default() }).shared();
    let dc = DcOptions {
        sync0_period: Duration::from_micros(250),
        sync0_shift: Duration::ZERO,
        start_delay: Duration::from_millis(100),
        static_sync_iterations: 100,
    };
    let mut dc_bus = BusMaster::open(Link::Virtual(dc_seg), &BusOptions { drives: N, dc: Some(dc), ..BusOptions::default() }).unwrap();
    assert!(dc_bus.has_dc());
    g.bench_function("ethercrab_cycle_24_drives_dc", |b| {
        b.iter_custom(|iters| {
            util::timed("crab_dc", iters, || {
                k = k.wrapping_add(1);
                for (i, o) in out.iter_mut().enumerate() {
                    o.target_position = k + i as i32;
                }
                let r = dc_bus.cycle(black_box(&out), &mut inp, &mut op);
                assert_eq!(r, CycleOutcome::Ok);
                black_box(&inp);
            })
        })
    });
    let mut reply = vec![0u8; 2048];
    g.bench_function("segment_only_24_drives", |b| {
        b.iter_custom(|iters| {
            util::timed("seg", iters, || {
                let mut s = seg.lock();
                for f in &frames {
                    black_box(s.process_frame(black_box(f), &mut reply));
                }
            })
        })
    });
    g.finish();
    let (cy, sg) = (util::mean_ns("crab") / 1000.0, util::mean_ns("seg") / 1000.0);
    println!(
        "ethercat: one bus cycle of {N} CiA 402 drives through ethercrab {cy:.2} µs vs the virtual segment alone {sg:.2} µs: ratio {:.2}x; MainDevice share {:.2} µs = {:.1} % of the 250 µs cycle of a 4 kHz bus (thesis 3.3.4)",
        cy / sg,
        cy - sg,
        100.0 * (cy - sg) / 250.0
    );
    let dc = util::mean_ns("crab_dc") / 1000.0;
    println!(
        "ethercat: with distributed clocks (SYNC0, reference time in every frame) {dc:.2} µs vs without {cy:.2} µs: ratio {:.2}x",
        dc / cy
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
