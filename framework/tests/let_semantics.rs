//! Logical-execution-time semantics, tick by tick.

mod common;
use common::*;

const RATES: &str = r#"rates: { "fast": 1000, "slow": 50 },"#;

#[test]
fn slow_producer_seen_by_fast_consumer_one_period_later() {
    let g = format!(
        r#"({RATES}
        blocks: [
            (name: "src", kind: "TickOut", rate: "slow", params: (offset: 1000.0)),
            (name: "echo", kind: "Gain", rate: "fast"),
        ],
        wires: ["src.y -> echo.u"],
        record: Only(["echo.y", "src.y"]))"#
    );
    let rec = record(&g, 100);
    let echo = by_tick(&rec, "/echo/y", 1000.0);
    assert_eq!(echo.len(), 100);
    for (m, v) in echo {
        // The slow release at k is visible from k + 20 (its period) to k + 39.
        let expected = if m < 20 { 0.0 } else { 1000.0 + ((m - 20) / 20 * 20) as f64 };
        assert_eq!(v, expected, "tick {m}");
    }
    let src = by_tick(&rec, "/src/y", 1000.0);
    assert_eq!(src.iter().map(|x| x.0).collect::<Vec<_>>(), vec![0, 20, 40, 60, 80]);
}

#[test]
fn fast_producer_seen_by_slow_consumer_at_release() {
    let g = format!(
        r#"({RATES}
        blocks: [
            (name: "src", kind: "TickOut", rate: "fast", params: (offset: 1000.0)),
            (name: "echo", kind: "Gain", rate: "slow"),
        ],
        wires: ["src.y -> echo.u"],
        record: Only(["echo.y"]))"#
    );
    let echo = by_tick(&record(&g, 100), "/echo/y", 1000.0);
    // Released at r, the slow block reads the fast output of tick r - 1 (latency = 1 tick).
    assert_eq!(echo, vec![(0, 0.0), (20, 1019.0), (40, 1039.0), (60, 1059.0), (80, 1079.0)]);
}

#[test]
fn declared_latency_shifts_visibility() {
    let g = format!(
        r#"({RATES}
        blocks: [
            (name: "src", kind: "TickOut", rate: "slow", latency: 5, params: (offset: 1000.0)),
            (name: "echo", kind: "Gain", rate: "fast"),
        ],
        wires: ["src.y -> echo.u"],
        record: Only(["echo.y"]))"#
    );
    let echo = by_tick(&record(&g, 60), "/echo/y", 1000.0);
    for (m, v) in echo {
        let expected = if m < 5 { 0.0 } else { 1000.0 + ((m - 5) / 20 * 20) as f64 };
        assert_eq!(v, expected, "tick {m}");
    }
}

#[test]
fn event_inside_a_slow_period_is_seen_at_the_next_release() {
    let g = format!(
        r#"({RATES}
        blocks: [
            (name: "em", kind: "Emit", rate: "fast", params: (at: [7, 33, 34])),
            (name: "cnt", kind: "Count", rate: "slow"),
        ],
        wires: ["em.ev -> cnt.ev"],
        record: Only(["cnt.count"]))"#
    );
    let c = by_tick(&record(&g, 100), "/cnt/count", 1000.0);
    assert_eq!(c, vec![(0, 0.0), (20, 1.0), (40, 3.0), (60, 3.0), (80, 3.0)]);
}

#[test]
fn triggered_block_runs_in_the_tick_of_its_event_after_the_producer() {
    // Declared before its producer, the triggered block must still run after it.
    let g = format!(
        r#"({RATES}
        blocks: [
            (name: "cnt", kind: "Count", trigger: "em.ev"),
            (name: "em", kind: "Emit", rate: "fast", params: (at: [3, 10, 11])),
        ],
        wires: ["em.ev -> cnt.ev"],
        record: Only(["cnt.count", "cnt.ran_at"]))"#
    );
    let rec = record(&g, 20);
    assert_eq!(by_tick(&rec, "/cnt/ran_at", 1000.0), vec![(3, 3.0), (10, 10.0), (11, 11.0)]);
    assert_eq!(by_tick(&rec, "/cnt/count", 1000.0), vec![(3, 1.0), (10, 2.0), (11, 3.0)]);
}

#[test]
fn same_group_wires_are_direct_in_topological_order() {
    let g = r#"(rates: { "fast": 1000 },
        blocks: [
            (name: "b", kind: "Gain", params: (k: 2.0)),
            (name: "a", kind: "TickOut", params: (offset: 1.0)),
        ],
        wires: ["a.y -> b.u"],
        record: Only(["b.y"]))"#;
    let b = by_tick(&record(g, 5), "/b/y", 1000.0);
    assert_eq!(b, vec![(0, 2.0), (1, 4.0), (2, 6.0), (3, 8.0), (4, 10.0)]);
}

#[test]
fn reset_reproduces_the_run() {
    let g = format!(
        r#"({RATES}
        blocks: [
            (name: "em", kind: "Emit", rate: "fast", params: (at: [7, 33])),
            (name: "cnt", kind: "Count", rate: "slow"),
        ],
        wires: ["em.ev -> cnt.ev"],
        record: All)"#
    );
    let mut p = program(&g);
    let opts = gaitflow_framework::RunOptions::default();
    let (_, a) = p.run_to_mcap(60, None, &opts).unwrap();
    p.reset();
    let (_, b) = p.run_to_mcap(60, None, &opts).unwrap();
    assert_same_mcap(&a, &b);
}
