//! Generic blocks take their signal type from the wires: vectors through the arithmetic
//! blocks, Mux/Demux/Selector, and the located errors when the type cannot be inferred, is
//! inferred twice differently, or is one the kind does not work on.

mod common;
use gaitflow_framework::{Registry, RunOptions, build, load_str};
use std::path::Path;

/// Builds and runs `graph` in a temp dir for `ticks` ticks; the rows of its `log.csv`.
fn run(graph: &str, ticks: u64) -> Vec<Vec<f64>> {
    let tmp = tempfile::tempdir().unwrap();
    let spec = load_str(graph, "g.ron", tmp.path(), &[]).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &Registry::with_generic_blocks()).unwrap_or_else(|e| panic!("{e}"));
    p.run_lockstep::<std::io::Cursor<Vec<u8>>>(ticks, None, &RunOptions::default()).unwrap();
    let text = std::fs::read_to_string(tmp.path().join("log.csv")).unwrap();
    text.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect()
}

fn build_error(graph: &str) -> String {
    let spec = load_str(graph, "g.ron", Path::new("."), &[]).unwrap_or_else(|e| panic!("{e}"));
    match build(spec, &Registry::with_generic_blocks()) {
        Ok(_) => panic!("built, but should not have"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn a_vector_flows_through_gain_delay_saturation_and_back_to_scalars() {
    // Two scalars packed (Mux: two inputs wired), scaled per element, delayed one tick,
    // clamped per element, unpacked.
    let rows = run(
        r#"(
            rates: { "fast": 1000 },
            blocks: [
                (name: "a", kind: "Step", params: (time_s: 0.002, initial: 1.0, final_value: 3.0)),
                (name: "b", kind: "Constant", params: (value: 0.5)),
                (name: "mux", kind: "Mux"),
                (name: "gain", kind: "Gain", params: (k: [2.0, -1.0])),
                (name: "z", kind: "UnitDelay", params: (initial: (9.0, 9.0))),
                (name: "sat", kind: "Saturation", params: (lower: [-10.0, -0.25], upper: [5.0, 10.0])),
                (name: "demux", kind: "Demux"),
                (name: "log", kind: "CsvSink", params: (file: "log.csv", columns: ["x", "y"])),
            ],
            wires: [
                "a.y -> mux.u0", "b.y -> mux.u1", "mux.y -> gain.u", "gain.y -> z.u", "z.y -> sat.u",
                "sat.y -> demux.u", "demux.y0 -> log.x", "demux.y1 -> log.y",
            ],
        )"#,
        5,
    );
    let xy: Vec<(f64, f64)> = rows.iter().map(|r| (r[1], r[2])).collect();
    // tick 0: the delay's initial (9, 9) clamped to (5, 9); then (2·1, −0.5) clamped to
    // (2, −0.25); from tick 3 the step (3 → 6) clamped to 5.
    assert_eq!(xy, [(5.0, 9.0), (2.0, -0.25), (2.0, -0.25), (5.0, -0.25), (5.0, -0.25)]);
}

#[test]
fn sum_low_pass_selector_and_switch_on_vectors() {
    let rows = run(
        r#"(
            rates: { "fast": 1000 },
            blocks: [
                (name: "a", kind: "Constant", params: (value: 1.0)),
                (name: "b", kind: "Constant", params: (value: 2.0)),
                (name: "c", kind: "Constant", params: (value: 4.0)),
                (name: "mux", kind: "Mux"),
                (name: "sum", kind: "Sum", params: (signs: [1.0, -0.5])),
                (name: "lp", kind: "LowPass", params: (time_constant_s: 0.001)),
                (name: "sel", kind: "Switch", params: (inputs: 2)),
                (name: "which", kind: "Step", params: (time_s: 0.003)),
                (name: "pick", kind: "Selector", params: (index: 2)),
                (name: "log", kind: "CsvSink", params: (file: "log.csv", columns: ["e2"])),
            ],
            wires: [
                "a.y -> mux.u0", "b.y -> mux.u1", "c.y -> mux.u2",
                "mux.y -> sum.u0", "mux.y -> sum.u1", "sum.y -> lp.u",
                "mux.y -> sel.u0", "lp.y -> sel.u1", "which.y -> sel.select",
                "sel.y -> pick.u", "pick.y -> log.e2",
            ],
        )"#,
        5,
    );
    // Until 3 ms the switch passes the raw vector (element 2 = 4); then the low-passed
    // 0.5·u (element 2 → 2) after 4 steps of a = e^-1.
    let a = (-1.0f64).exp();
    let lp2 = |k: i32| 2.0 * (1.0 - a.powi(k + 1));
    let e2: Vec<f64> = rows.iter().map(|r| r[1]).collect();
    assert_eq!(e2[..3], [4.0, 4.0, 4.0]);
    assert!((e2[3] - lp2(3)).abs() < 1e-12 && (e2[4] - lp2(4)).abs() < 1e-12, "{e2:?}");
}

#[test]
fn a_block_typed_twice_differently_names_both_types_and_wires() {
    let e = build_error(
        r#"(
            rates: { "fast": 1000 },
            blocks: [
                (name: "a", kind: "Sine"),
                (name: "mux", kind: "Mux"),
                (name: "g", kind: "Gain"),
                (name: "log", kind: "CsvSink", params: (file: "log.csv", columns: ["x"])),
            ],
            wires: ["a.y -> mux.u0", "a.y -> mux.u1", "mux.y -> g.u", "g.y -> log.x"],
        )"#,
    );
    // Gain is declared at line 6, column 17 of g.ron.
    for part in ["g.ron:6:17:", "block \"g\" (Gain)", "inferred twice", "Vector2<f64> from mux.y", "f64 from log.x", "\"g.y -> log.x\""] {
        assert!(e.contains(part), "missing {part:?} in {e}");
    }
}

#[test]
fn a_block_whose_type_nothing_tells_is_a_located_error() {
    // A vector block whose vector input is not wired: nothing tells its length.
    let e = build_error(
        r#"(
            rates: { "fast": 1000 },
            blocks: [
                (name: "d", kind: "Demux"),
                (name: "log", kind: "CsvSink", params: (file: "log.csv", columns: ["x"])),
            ],
            wires: ["d.y0 -> log.x"],
        )"#,
    );
    for part in ["g.ron:4:17:", "block \"d\" (Demux): cannot infer its signal type", "Demux works on Vector1<f64>"] {
        assert!(e.contains(part), "missing {part:?} in {e}");
    }
}

#[test]
fn generic_blocks_that_nothing_types_are_f64() {
    // A loop of gains through a delay, no typed port anywhere: f64, as before the blocks
    // were generic.
    let g = r#"(
        rates: { "fast": 1000 },
        blocks: [(name: "a", kind: "Gain"), (name: "d", kind: "UnitDelay"), (name: "c", kind: "Constant")],
        wires: ["a.y -> d.u", "d.y -> a.u"],
        record: All,
    )"#;
    let spec = load_str(g, "g.ron", Path::new("."), &[]).unwrap();
    let p = build(spec, &Registry::with_generic_blocks()).unwrap_or_else(|e| panic!("{e}"));
    assert!(p.channels.iter().filter(|c| c.port == "y").all(|c| c.type_name == "f64"), "{:?}", p.channels);
}

#[test]
fn a_type_the_kind_does_not_work_on_is_named() {
    let e = build_error(
        r#"(
            rates: { "fast": 1000 },
            blocks: [
                (name: "s", kind: "Sine"),
                (name: "sat", kind: "Saturation"),
                (name: "g", kind: "Gain"),
                (name: "log", kind: "CsvSink", params: (file: "log.csv", columns: ["x"])),
            ],
            wires: ["s.y -> sat.u", "sat.active -> g.u", "sat.y -> log.x"],
        )"#,
    );
    for part in ["g.ron:6:17:", "block \"g\" (Gain): its signal type is bool (from sat.active", "Gain works on f64, Vector1<f64>"] {
        assert!(e.contains(part), "missing {part:?} in {e}");
    }
}

#[test]
fn params_that_do_not_fit_the_inferred_type_name_it() {
    let e = build_error(
        r#"(
            rates: { "fast": 1000 },
            blocks: [
                (name: "s", kind: "Sine"),
                (name: "mux", kind: "Mux"),
                (name: "g", kind: "Gain", params: (k: [1.0, 2.0, 3.0])),
                (name: "pick", kind: "Selector", params: (index: 5)),
                (name: "log", kind: "CsvSink", params: (file: "log.csv", columns: ["x"])),
            ],
            wires: ["s.y -> mux.u0", "s.y -> mux.u1", "mux.y -> g.u", "mux.y -> pick.u", "pick.y -> log.x"],
        )"#,
    );
    assert!(e.contains("block \"g\" (Gain): k has 3 values, but the block works on Vector2<f64>"), "{e}");
    assert!(e.contains("block \"pick\" (Selector): index 5 is out of range for u of type Vector2<f64>"), "{e}");
    // Each error once: none of them repeated as "cannot infer".
    assert!(!e.contains("cannot infer"), "{e}");
}

#[test]
fn the_delay_carries_any_registered_signal_type() {
    // A bool through UnitDelay, ZeroOrderHold and Switch; the test registry's f64 sources.
    let mut reg = Registry::with_generic_blocks();
    reg.add::<common::TickOut>();
    let g = r#"(
        rates: { "fast": 1000 },
        blocks: [
            (name: "t", kind: "TickOut"),
            (name: "sat", kind: "Saturation", params: (lower: -1.0, upper: 1.5)),
            (name: "z", kind: "UnitDelay", params: (initial: true)),
            (name: "h", kind: "ZeroOrderHold", params: (sample_ticks: 2)),
            (name: "sw", kind: "Switch", params: (inputs: 2)),
            (name: "flag", kind: "Constant", params: (value: false)),
            (name: "one", kind: "Constant", params: (value: 1.0)),
        ],
        wires: ["t.y -> sat.u", "sat.active -> z.u", "z.y -> h.u", "h.y -> sw.u1", "flag.y -> sw.u0", "one.y -> sw.select"],
        record: Only(["sw.y"]),
    )"#;
    let spec = load_str(g, "g.ron", Path::new("."), &[]).unwrap();
    let mut p = build(spec, &reg).unwrap_or_else(|e| panic!("{e}"));
    let (_, bytes) = p.run_to_mcap(6, None, &RunOptions::default()).unwrap();
    let rec = gaitflow_framework::golden::Recording::from_mcap(&bytes).unwrap();
    let y: Vec<bool> = rec.series("/sw/y").unwrap().iter().map(|(_, v)| v.as_bool().unwrap()).collect();
    // active: t > 1.5 from tick 2; delayed: true (initial), false, false, true, true, true;
    // held every 2 steps: true, true, false, false, true, true.
    assert_eq!(y, [true, true, false, false, true, true]);
}

#[test]
fn a_value_param_tells_the_type_when_no_wire_does() {
    let g = r#"(
        rates: { "fast": 1000 },
        blocks: [
            (name: "c", kind: "Constant", params: (value: 2.0)),
            (name: "g", kind: "Gain", params: (k: 3.0)),
            (name: "flag", kind: "Constant", params: (value: true)),
            (name: "z", kind: "UnitDelay"),
            (name: "v", kind: "UnitDelay", params: (initial: 0.5)),
        ],
        wires: ["c.y -> g.u", "flag.y -> z.u", "g.y -> v.u"],
        record: All,
    )"#;
    let spec = load_str(g, "g.ron", Path::new("."), &[]).unwrap();
    let p = build(spec, &Registry::with_generic_blocks()).unwrap_or_else(|e| panic!("{e}"));
    let ty = |topic: &str| p.channels.iter().find(|c| c.topic == topic).map(|c| c.type_name.clone()).unwrap();
    assert_eq!((ty("/g/y").as_str(), ty("/z/y").as_str(), ty("/v/y").as_str()), ("f64", "bool", "f64"));
}
