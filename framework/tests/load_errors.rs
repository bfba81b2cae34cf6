//! Every load-time check, each on a bad graph file, with the location it must report.

mod common;
use gaitflow_framework::{build, load_file, load_str};
use std::path::Path;

fn error_of(file: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad").join(file);
    let spec = match load_file(&path, &[]) {
        Ok(s) => s,
        Err(e) => return e.to_string(),
    };
    match build(spec, &common::registry()) {
        Ok(_) => panic!("{file} unexpectedly built"),
        Err(e) => e.to_string(),
    }
}

fn assert_has(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "message lacks {p:?}:\n{msg}");
    }
}

#[test]
fn ron_syntax_error() {
    let e = error_of("syntax.ron");
    assert_has(&e, &["syntax.ron:4:34:", "error"]);
}

#[test]
fn unknown_block_kind_with_suggestion() {
    assert_has(&error_of("unknown_kind.ron"), &["unknown_kind.ron:4:27:", "unknown block kind \"Gian\"", "did you mean \"Gain\""]);
}

#[test]
fn unknown_port_with_suggestion() {
    assert_has(&error_of("unknown_port.ron"), &["unknown_port.ron:8:9:", "has no input port \"uu\"", "did you mean \"u\""]);
}

#[test]
fn wire_type_mismatch_names_both_types() {
    assert_has(&error_of("type_mismatch.ron"), &["type_mismatch.ron:8:9:", "type mismatch", "event Event<f64>", "expects f64"]);
}

#[test]
fn required_input_unconnected() {
    assert_has(&error_of("unconnected.ron"), &["unconnected.ron:4:9:", "input g.u (f64) is required but not wired"]);
}

#[test]
fn input_driven_twice() {
    assert_has(
        &error_of("driven_twice.ron"),
        &["driven_twice.ron:10:9:", "input g.u is driven twice", "\"a.y -> g.u\"", "driven_twice.ron:9:9"],
    );
}

#[test]
fn undeclared_rate() {
    assert_has(
        &error_of("undeclared_rate.ron"),
        &["undeclared_rate.ron:4:9:", "rate group \"globl\", which is not declared", "did you mean \"global\""],
    );
}

#[test]
fn rate_that_does_not_divide_the_base_rate() {
    assert_has(&error_of("rate_not_divisor.ron"), &["rate_not_divisor.ron:2:36:", "300 Hz", "does not divide the base rate 1000 Hz"]);
}

#[test]
fn trigger_naming_a_non_event_port() {
    assert_has(&error_of("trigger_not_event.ron"), &["trigger_not_event.ron:5:9:", "trigger a.y is not an event output", "output y (f64)"]);
}

#[test]
fn include_cycle() {
    assert_has(&error_of("include_a.ron"), &["include_b.ron:2:14:", "include cycle", "include_a.ron -> ", "include_b.ron -> "]);
}

#[test]
fn algebraic_loop_lists_the_blocks() {
    assert_has(
        &error_of("algebraic_loop.ron"),
        &["algebraic_loop.ron:4:9:", "algebraic loop", "a (Gain) -> b (Gain) -> c (Gain)", "UnitDelay"],
    );
}

#[test]
fn a_delay_on_the_cycle_breaks_the_loop() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad/loop_with_delay.ron");
    let spec = load_file(&path, &[]).unwrap();
    let p = build(spec, &common::registry()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(p.schedule[0], vec!["d", "a", "b"]);
}

#[test]
fn params_with_an_unknown_field_name_block_and_field() {
    assert_has(&error_of("bad_params.ron"), &["bad_params.ron:6:27:", "block \"g\" (Gain): invalid params", "gian", "`k`"]);
}

#[test]
fn params_of_the_wrong_type() {
    // Column 48 is inside the value `"two"` (Gain's `k` takes a number or a list of numbers,
    // so the parser reads the value before it can tell it is neither).
    assert_has(
        &error_of("params_wrong_type.ron"),
        &["params_wrong_type.ron:5:48:", "block \"g\" (Gain): invalid params", "a number or a list"],
    );
}

#[test]
fn non_utf8_file() {
    assert_has(&error_of("non_utf8.ron"), &["non_utf8.ron:3:22:", "not valid UTF-8"]);
}

#[test]
fn binary_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bin.ron");
    std::fs::write(&p, (0u8..=255).cycle().take(4096).collect::<Vec<u8>>()).unwrap();
    let e = load_file(&p, &[]).unwrap_err().to_string();
    assert!(e.contains("bin.ron:1:1") || e.contains("bin.ron:"), "{e}");
}

#[test]
fn deeply_nested_input_fails_cleanly() {
    let deep = format!(
        "(rates: {{ \"f\": 1000 }}, blocks: [(name: \"g\", kind: \"Gain\", params: {}{})])",
        "[".repeat(100_000),
        "]".repeat(100_000)
    );
    let e = load_str(&deep, "deep.ron", Path::new("."), &[]).err().map(|e| e.to_string()).unwrap_or_default();
    let e = if e.is_empty() { common::build_error(&deep) } else { e };
    assert!(e.contains("recursion") || e.contains("invalid params"), "{e}");
}

#[test]
fn huge_file_is_refused_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("huge.ron");
    let f = std::fs::File::create(&p).unwrap();
    f.set_len(gaitflow_framework::graph::MAX_FILE_BYTES as u64 + 1).unwrap();
    let e = load_file(&p, &[]).unwrap_err().to_string();
    assert!(e.contains("limited to"), "{e}");
}

#[test]
fn missing_file() {
    let e = load_file(Path::new("/nonexistent/graph.ron"), &[]).unwrap_err().to_string();
    assert!(e.contains("cannot read graph file /nonexistent/graph.ron"), "{e}");
}

#[test]
fn set_override_errors_name_the_path() {
    let g = r#"(rates: { "fast": 1000 }, blocks: [(name: "g", kind: "Gain")])"#;
    let e = load_str(g, "x.ron", Path::new("."), &["blocks.h.params.k=2".into()]).unwrap_err().to_string();
    assert!(e.contains("--set") && e.contains("no block named \"h\"") && e.contains("did you mean \"g\""), "{e}");
    let e = load_str(g, "x.ron", Path::new("."), &["blocks.g.params.k=(((".into()]).unwrap_err().to_string();
    assert!(e.contains("not valid RON"), "{e}");
}

#[test]
fn several_errors_are_reported_together() {
    let g = r#"(rates: { "fast": 1000 }, blocks: [(name: "a", kind: "Nope"), (name: "b", kind: "Gian")])"#;
    let e = common::build_error(g);
    assert_eq!(e.lines().count(), 2, "{e}");
}

#[test]
fn a_run_length_that_is_not_positive_is_located() {
    assert_has(&error_of("negative_duration.ron"), &["negative_duration.ron:3:17:", "duration_s", "positive", "-3"]);
    for bad in ["0.0", "NaN", "inf", "-inf", "-0.0"] {
        let g = format!("(rates: {{ \"fast\": 1000 }},\n duration_s: {bad}, blocks: [(name: \"c\", kind: \"Constant\")])");
        let e = load_str(&g, "d.ron", Path::new("."), &[]).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("d.ron:2:14:") && e.contains("duration_s"), "{bad}: {e}");
    }
    let g = r#"(rates: { "fast": 1000 }, duration_s: 2.5, blocks: [(name: "c", kind: "Constant")])"#;
    assert_eq!(load_str(g, "d.ron", Path::new("."), &[]).unwrap().duration_s, Some(2.5));
    let e = load_str(g, "d.ron", Path::new("."), &["duration_s=-1".into()]).unwrap_err().to_string();
    assert!(e.contains("--set") && e.contains("positive"), "{e}");
}
