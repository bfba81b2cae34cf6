//! No input makes loading, checking or a short run panic, overflow the stack or hang:
//! random bytes, random RON-like text, and mutations of a valid graph.

mod common;
use gaitflow_framework::{RunOptions, build, load_str};
use proptest::prelude::*;
use std::path::Path;

const VALID: &str = r#"(
    rates: { "fast": 1000, "slow": 50 },
    seed: 3,
    blocks: [
        (name: "src", kind: "TickOut", rate: "slow", params: (offset: 1.0)),
        (name: "em", kind: "Emit", rate: "fast", params: (at: [3, 5])),
        (name: "g", kind: "Gain", rate: "fast", params: (k: 2.0)),
        (name: "c", kind: "Count", trigger: "em.ev"),
    ],
    wires: ["src.y -> g.u", "em.ev -> c.ev"],
    record: All,
)"#;

fn exercise(text: &str) {
    let reg = common::registry();
    if let Ok(spec) = load_str(text, "fuzz.ron", Path::new("/nonexistent"), &[])
        && let Ok(mut p) = build(spec, &reg)
    {
        let _ = p.run_to_mcap(30, None, &RunOptions::default());
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn random_text_never_panics(s in "[(){}\\[\\]:,\"a-z0-9._ \n>-]{0,200}") {
        exercise(&s);
    }

    #[test]
    fn mutated_valid_graphs_never_panic(pos in 0usize..VALID.len(), len in 0usize..12, with in "[(){}\\[\\]:,\"a-z0-9._ \n>-]{0,8}") {
        let mut t = VALID.as_bytes().to_vec();
        let end = (pos + len).min(t.len());
        t.splice(pos..end, with.bytes());
        if let Ok(s) = String::from_utf8(t) {
            exercise(&s);
        }
    }

    #[test]
    fn random_set_overrides_never_panic(path in "[a-z_.]{0,30}", value in "[(){}\\[\\]:,\"a-z0-9._ -]{0,20}") {
        let _ = load_str(VALID, "fuzz.ron", Path::new("."), &[format!("{path}={value}")]);
        let _ = load_str(VALID, "fuzz.ron", Path::new("."), &[format!("blocks.g.params.{path}={value}")]);
    }
}
