//! The EthercatBus block in the framework's Harness against the virtual segment: ports,
//! conversion, a scheduled frame loss that latches the watchdog, the fault event, reset,
//! bit-identical repeated runs, parameter errors, and the paced 4 kHz block against the 1 kHz
//! burst (the same frames).

use gaitflow_framework::port::EventCell;
use gaitflow_framework::testing::{Harness, HarnessOptions};
use gaitflow_hw::ethercat::EthercatBus;
use nalgebra::SVector;
use std::f64::consts::TAU;
use std::path::PathBuf;

type V24 = SVector<f64, 24>;

const PARAMS: &str = "(drives: 4, gear_ratio: [50, 72, 70, 100],
    link: Virtual((drives: 4, faults: (drop_frames: [(from_cycle: 2000, count: 6)]))))";

fn harness(params: &str) -> Result<Harness, String> {
    Harness::with::<EthercatBus>(params, HarnessOptions { base_rate_hz: 1000, period_ticks: Some(1), dir: PathBuf::from("."), seed: 0 })
}

fn target(t: f64) -> V24 {
    let mut v = V24::zeros();
    for i in 0..4 {
        v[i] = 3.0 * (TAU * 0.5 * t + i as f64).sin();
    }
    v
}

struct Run {
    theta: Vec<V24>,
    fault: Vec<bool>,
    events: Vec<(u64, u32)>,
    states: Vec<[u8; 24]>,
}

fn run(ticks: usize, reset_at: Option<usize>) -> Run {
    let mut h = harness(PARAMS).unwrap();
    let th_d = h.input::<V24>("theta_d");
    let reset = h.input::<EventCell<()>>("reset");
    let theta = h.output::<V24>("theta");
    let q = h.output::<V24>("q");
    let fault = h.output::<bool>("fault");
    let ev = h.output::<EventCell<u32>>("fault_event");
    let st = h.output::<[u8; 24]>("drive_state");
    let mut r = Run { theta: vec![], fault: vec![], events: vec![], states: vec![] };
    let mut seen = 0;
    for k in 0..ticks {
        if Some(k) == reset_at {
            h.fire(&reset, ());
        }
        h.set(&th_d, target(k as f64 * 0.001));
        h.step();
        let e = h.get(&ev);
        if e.seq != seen {
            seen = e.seq;
            r.events.push((k as u64, e.payload));
        }
        let th = h.get(&theta);
        let qq = h.get(&q);
        for (i, g) in [50.0, 72.0, 70.0, 100.0].iter().enumerate() {
            assert!((qq[i] - th[i] / g).abs() < 1e-12, "q = θ / gear ratio");
        }
        r.theta.push(th);
        r.fault.push(h.get(&fault));
        r.states.push(h.get(&st));
    }
    h.finish().unwrap();
    r
}

#[test]
fn block_follows_faults_on_the_scheduled_loss_and_recovers_after_reset() {
    let r = run(1500, Some(900));
    // Before the loss (bus cycle 2000 = tick 500): following within the servo lag
    // (thesis 3.3.3: e ≈ k_e θ̇_d = 0.005 s · 3 rad · π s⁻¹ ≈ 0.047 rad, plus ~1 ms of bus delay).
    let mut e: f64 = 0.0;
    for k in 200..499 {
        let d = target(k as f64 * 0.001);
        e = e.max((d[0] - r.theta[k][0]).abs());
    }
    println!("max following error before the loss: {e:.4} rad; events {:?}", r.events);
    assert!(e < 0.047 + 0.01 && e > 0.03, "{e}");
    assert_eq!(r.states[400][..4], [4, 4, 4, 4], "operation enabled");
    assert_eq!(r.states[400][4], 255, "unused slot");
    // 6 lost frames in a row ≥ watchdog 4: one fault event (reason 1), latched until reset.
    assert_eq!(r.events.len(), 1);
    assert_eq!(r.events[0].1, 1);
    assert!((500..=502).contains(&r.events[0].0), "{:?}", r.events);
    assert!(r.fault[600] && r.fault[899]);
    assert_eq!(r.states[800][..4], [5, 5, 5, 5], "quick stop active");
    assert!(!r.fault[1400]);
    assert_eq!(r.states[1400][..4], [4, 4, 4, 4]);
}

#[test]
fn two_runs_are_bit_identical() {
    let a = run(700, None);
    let b = run(700, None);
    let same = a.theta.iter().zip(&b.theta).all(|(x, y)| x.iter().zip(y.iter()).all(|(p, q)| p.to_bits() == q.to_bits()));
    println!("700 ticks, {} faults/events: {:?} vs {:?}", a.events.len(), a.events, b.events);
    assert!(same && a.events == b.events && a.states == b.states);
}

#[test]
fn parameter_errors_say_what_is_wrong() {
    for (p, want) in [
        ("(drives: 4, gear_ratio: [1, 2], link: Virtual((drives: 4)))", "gear_ratio: expected 1 value or one per drive (4), found 2"),
        ("(drives: 4, link: Virtual((drives: 3)))", "the virtual segment has 3 drives but the bus expects 4"),
        (
            "(drives: 4, distributed_clocks: true, sync0_shift_us: 300, link: Virtual((drives: 4)))",
            "sync0_shift_us must be >= 0 and below the bus cycle (250 µs)",
        ),
        ("(drives: 4, link: RawSocket(interface: \"\"))", "needs an interface name"),
        ("(drives: 4, direction: [2], link: Virtual((drives: 4)))", "direction of drive 0 must be 1 or -1"),
        ("(drives: 4, bus_cycles: 4)", "bus_cycles"),
        ("(drives: 4, link: RawSocket(interface: \"a-very-long-interface\"))", "not a Linux interface name"),
    ] {
        let e = harness(p).err().unwrap_or_default();
        println!("{p} -> {e}");
        assert!(e.contains(want), "{e}");
    }
}

#[test]
fn a_missing_raw_interface_fails_when_the_run_prepares_the_bus_with_the_reason() {
    // The raw-socket link opens when the run prepares its blocks, not at build (so `gaitflow
    // check` works without the robot); a missing interface stops the run before its first
    // step, naming the block and the OS's reason, in either runner.
    use gaitflow_framework::{RealTimeOptions, Registry, RunOptions, build, load_str};
    let mut reg = Registry::with_generic_blocks();
    gaitflow_hw::register(&mut reg);
    let graph = r#"(rates: { "local": 1000 }, record: Off, blocks: [
        (name: "target", kind: "Constant", rate: "local"),
        (name: "drives", kind: "EthercatBus", rate: "local", params: (drives: 2, link: RawSocket(interface: "gfnoif0"))),
    ], wires: ["target.y -> drives.theta_d"])"#;
    let rt = RealTimeOptions { time_scale: None, ..RealTimeOptions::default() };
    for threaded in [false, true] {
        let spec = load_str(graph, "noif.ron", std::path::Path::new("."), &[]).unwrap();
        let mut p = build(spec, &reg).expect("builds without opening the link");
        let err = if threaded {
            p.run_realtime::<std::io::Sink>(10, None, &RunOptions::default(), &rt).err()
        } else {
            p.run_lockstep::<std::io::Sink>(10, None, &RunOptions::default()).err()
        }
        .map(|e| e.to_string())
        .unwrap_or_default();
        println!("threaded {threaded}: {err}");
        assert!(err.starts_with("block \"drives\" could not start: ") && err.contains("gfnoif0"), "{err}");
    }
    // The test harness prepares at construction: the error is there.
    let e = harness("(drives: 2, link: RawSocket(interface: \"gfnoif0\"))").err().unwrap_or_default();
    assert!(e.contains("gfnoif0"), "{e}");
}

/// The block stepped at 4 kHz with one bus cycle per step (`bus_cycles_per_tick: 1,
/// cycles_per_target: 4`), its targets changing every fourth step as a 1 kHz producer's do,
/// sends the drives the very frames of the 1 kHz block running its four cycles back to back:
/// after every fourth paced step the feedback, the HIL targets, the states and the counters
/// are bit-identical to the burst block's after its step, through a scheduled frame loss, the
/// watchdog fault, quick stop and a reset.
#[test]
fn paced_4khz_block_sends_the_same_frames_as_the_1khz_burst() {
    let paced_params = PARAMS.replacen("(drives: 4,", "(drives: 4, bus_cycles_per_tick: 1, cycles_per_target: 4,", 1);
    let mut burst = harness(PARAMS).unwrap();
    let mut paced = Harness::with::<EthercatBus>(
        &paced_params,
        HarnessOptions { base_rate_hz: 4000, period_ticks: Some(1), dir: PathBuf::from("."), seed: 0 },
    )
    .unwrap();
    let ports = |h: &mut Harness| {
        (
            h.input::<V24>("theta_d"),
            h.input::<V24>("theta_dot_ff"),
            h.input::<EventCell<()>>("reset"),
            h.output::<V24>("theta"),
            h.output::<V24>("sim_theta_d"),
            h.output::<[u8; 24]>("drive_state"),
            h.output::<u64>("bad_cycles"),
            h.output::<bool>("fault"),
        )
    };
    let b = ports(&mut burst);
    let p = ports(&mut paced);
    let bits = |v: &V24| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let (mut compared, mut faulted) = (0, 0);
    for k in 0..1500usize {
        let th = target(k as f64 * 0.001);
        let v = th * 0.1;
        if k == 900 {
            burst.fire(&b.2, ());
        }
        burst.set(&b.0, th);
        burst.set(&b.1, v);
        burst.step();
        for j in 0..4 {
            if k == 900 && j == 0 {
                paced.fire(&p.2, ());
            }
            // The 1 kHz target is visible to the 4 kHz block from the start of its period on.
            paced.set(&p.0, th);
            paced.set(&p.1, v);
            paced.step();
            if j < 3 {
                // Between targets the paced block moves on cycle by cycle.
                continue;
            }
            assert_eq!(bits(&paced.get(&p.3)), bits(&burst.get(&b.3)), "theta at tick {k}");
            assert_eq!(bits(&paced.get(&p.4)), bits(&burst.get(&b.4)), "sim_theta_d at tick {k}");
            assert_eq!(paced.get(&p.5), burst.get(&b.5), "drive states at tick {k}");
            assert_eq!(paced.get(&p.6), burst.get(&b.6), "bad cycles at tick {k}");
            assert_eq!(paced.get(&p.7), burst.get(&b.7), "fault at tick {k}");
            faulted += usize::from(burst.get(&b.7));
            compared += 1;
        }
    }
    println!("{compared} ticks compared, {faulted} of them with the bus fault latched");
    assert!(faulted > 100, "the scheduled loss did not latch the fault: {faulted}");
    burst.finish().unwrap();
    paced.finish().unwrap();
}
