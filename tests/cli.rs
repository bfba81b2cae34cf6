//! The CLI end to end: check, blocks, dot, run with recording, golden test pass/fail, replay,
//! and the real-time runner giving the same bytes as lockstep.

use std::path::Path;
use std::process::Command;

fn gaitflow(args: &[&str]) -> (bool, String, String) {
    let out =
        Command::new(env!("CARGO_BIN_EXE_gaitflow")).args(args).current_dir(env!("CARGO_MANIFEST_DIR")).output().expect("run gaitflow");
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn check_reports_ok_and_errors_with_locations() {
    let (ok, out, _) = gaitflow(&["check", "graphs/demo_pid.ron", "graphs/ablation/demo_p_only.ron"]);
    assert!(ok && out.contains("graphs/demo_pid.ron: ok"), "{out}");
    // A --set that breaks a graph: failure, and the error points at the edited kind in the
    // file (line 18, column 29 of demo_pid.ron is the value of `kind` of block "pid").
    let (ok, _, err) = gaitflow(&["check", "graphs/demo_pid.ron", "--set", "blocks.pid.kind=Pdi"]);
    assert!(!ok, "check passed a graph with an unknown kind: {err}");
    assert!(err.contains("graphs/demo_pid.ron:18:29: error: block \"pid\": unknown block kind \"Pdi\"; did you mean \"Pid\"?"), "{err}");
    // Errors inside files: every one names file:line:column, and the check fails.
    let (ok, out, err) = gaitflow(&["check", "framework/tests/bad/bad_params.ron", "framework/tests/bad/syntax.ron"]);
    assert!(!ok, "{out}{err}");
    for located in [
        "framework/tests/bad/bad_params.ron:4:27: error: block \"a\": unknown block kind \"TickOut\"",
        "framework/tests/bad/bad_params.ron:6:27: error: block \"g\" (Gain): invalid params: Unexpected field named `gian`",
        "framework/tests/bad/syntax.ron:4:34: error: Expected comma",
    ] {
        assert!(err.contains(located), "missing {located:?} in:\n{err}");
    }
    assert!(err.contains("2 of 2 graphs failed"), "{err}");
}

#[test]
fn blocks_lists_and_describes() {
    let (ok, out, _) = gaitflow(&["blocks"]);
    assert!(ok && out.contains("Pid") && out.contains("McapReplay"), "{out}");
    let (ok, out, _) = gaitflow(&["blocks", "Gain"]);
    assert!(ok && out.contains("y = k · u") && out.contains("in     u") && out.contains("Default params"), "{out}");
    let (ok, _, err) = gaitflow(&["blocks", "Gian"]);
    assert!(!ok && err.contains("did you mean \"Gain\""), "{err}");
}

#[test]
fn dot_has_one_cluster_per_rate_group() {
    let (ok, out, _) = gaitflow(&["dot", "graphs/demo_pid.ron"]);
    assert!(ok && out.starts_with("digraph") && out.matches("subgraph cluster_").count() == 2, "{out}");
    assert!(out.contains("LET +20"), "{out}");
}

#[test]
fn run_records_and_summarises_and_realtime_matches_lockstep() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    let b = dir.path().join("b.mcap");
    let (ok, out, err) = gaitflow(&["run", "graphs/demo_pid.ron", "--duration", "2", "--record", a.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("real-time factor") && out.contains("p99 ns") && out.contains("deadline misses"), "{out}");
    let (ok, _, err) =
        gaitflow(&["run", "graphs/demo_pid.ron", "--duration", "2", "--realtime", "--free-run", "--record", b.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap(), "lockstep and real-time recordings differ");
}

#[test]
fn golden_test_passes_and_detects_a_change() {
    let golden = "tests/golden/demo_pid_short.mcap";
    assert!(
        Path::new(env!("CARGO_MANIFEST_DIR")).join(golden).exists(),
        "regenerate with: cargo run -- test tests/golden/demo_pid_short.ron --golden {golden} --update"
    );
    let (ok, out, err) = gaitflow(&["test", "tests/golden/demo_pid_short.ron", "--golden", golden, "--tolerance", "1e-9"]);
    assert!(ok && out.contains("PASS"), "{out}{err}");
    let (ok, out, _) = gaitflow(&["test", "tests/golden/demo_pid_short.ron", "--golden", golden, "--set", "blocks.pid.params.kp=401.0"]);
    assert!(!ok && out.contains("FAIL") && out.contains("first difference: channel /"), "{out}");
}

#[test]
fn replay_drives_a_graph_from_a_recording() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec.mcap");
    let out2 = dir.path().join("replayed.mcap");
    let (ok, _, err) = gaitflow(&["run", "graphs/demo_pid.ron", "--duration", "1", "--record", rec.to_str().unwrap()]);
    assert!(ok, "{err}");
    // Feed the recorded plant outputs into the graph: the sensor filter then sees the same input.
    let (ok, out, err) = gaitflow(&[
        "replay",
        rec.to_str().unwrap(),
        "--graph",
        "graphs/demo_pid.ron",
        "--replace",
        "plant",
        "--duration",
        "1",
        "--record",
        out2.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("real-time factor"), "{out}");
    let a = gaitflow_framework::golden::Recording::from_mcap(&std::fs::read(&rec).unwrap()).unwrap();
    let b = gaitflow_framework::golden::Recording::from_mcap(&std::fs::read(&out2).unwrap()).unwrap();
    let only = |r: &gaitflow_framework::golden::Recording| gaitflow_framework::golden::Recording {
        channels: [("/sensor/y".to_string(), r.channels["/sensor/y"].clone())].into(),
        ..Default::default()
    };
    assert_eq!(gaitflow_framework::golden::compare(&only(&a), &only(&b), 0.0).map(|m| m.to_string()), None);
}

#[test]
fn robot_info_fk_and_dynamics() {
    let (ok, out, err) = gaitflow(&["robot", "info", "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["n_joints"], 24);
    assert!((v["total_mass_kg"].as_f64().unwrap() - 60.0).abs() < 5.0);
    let q: Vec<String> = (0..24).map(|i| if i == 5 { "0.3".into() } else { "0".into() }).collect();
    let (ok, out, err) = gaitflow(&["robot", "fk", "--json", "--q", &q.join(",")]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["frames"]["l_sole"]["position_m"].as_array().is_some_and(|p| p.len() == 3), "{out}");
    let (ok, out, err) = gaitflow(&["robot", "dynamics", "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let m = v["mass_matrix"].as_array().unwrap();
    assert_eq!(m.len(), 30);
    // The base block of M holds the total mass on its linear diagonal.
    assert!((m[3][3].as_f64().unwrap() - 60.0).abs() < 5.0, "{}", m[3][3]);
    let (ok, _, err) = gaitflow(&["robot", "fk", "--q", "0,1"]);
    assert!(!ok && err.contains("--q has 2 values") && err.contains("24 joints"), "{err}");
}

#[test]
fn main_job_summarises_the_walking_run_and_echo_prints_channels() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("push.mcap");
    let (ok, out, err) = gaitflow(&["run", "graphs/push_in_place.ron", "--duration", "1.5", "--record", rec.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("monitor:\n  fell: no\n  max |phi_x| = "), "{out}");
    assert!(out.contains("footstep modifications: 0"), "{out}");
    // Listing and a selected field.
    let (ok, list, err) = gaitflow(&["echo", rec.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(list.contains("/tf/transforms  foxglove.FrameTransforms"), "{list}");
    let (ok, csv, err) = gaitflow(&["echo", rec.to_str().unwrap(), "/robot/true_cog_m:2", "/fsm/state:phase", "--every", "500"]);
    assert!(ok, "{err}");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "t_s,/robot/true_cog_m:2,/fsm/state:phase");
    assert_eq!(lines.len(), 1 + 3, "{csv}");
    let z: f64 = lines[3].split(',').nth(1).unwrap().parse().unwrap();
    assert!((0.8..1.0).contains(&z), "CoG height {z}");
    // Errors name what is missing.
    let (ok, _, err) = gaitflow(&["echo", rec.to_str().unwrap(), "/robot/true_cog"]);
    assert!(!ok && err.contains("no channel `/robot/true_cog`") && err.contains("did you mean"), "{err}");
    let (ok, _, err) = gaitflow(&["echo", rec.to_str().unwrap(), "/robot/true_cog_m:7"]);
    assert!(!ok && err.contains("has no field `7`"), "{err}");
}

#[test]
fn the_block_reference_in_docs_is_up_to_date() {
    let want = gaitflow::cli::blocks_markdown(&gaitflow::registry());
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/blocks.md");
    let have = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        have == want,
        "docs/blocks.md is stale; regenerate it with: cargo run -- blocks --markdown > docs/blocks.md (first differing line: {:?})",
        have.lines().zip(want.lines()).find(|(a, b)| a != b).map(|(a, _)| a.to_string()).unwrap_or_else(|| "the length".into())
    );
    // The CLI prints the same text.
    let (ok, out, err) = gaitflow(&["blocks", "--markdown"]);
    assert!(ok && out == want, "{err}");
    assert!(want.contains("## UnitDelay") && want.contains("`Vector3<f64>`") && !want.contains("## Hysteresis"));
}
