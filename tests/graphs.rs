//! Every shipped graph loads and passes the checks (what `gaitflow check` does), and every
//! shipped sweep file (`graphs/sweeps/`) loads with every variant's graph and scenario.

use std::path::{Path, PathBuf};

fn ron_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else { return };
    let mut entries: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            // Sweep files are not graphs: `every_shipped_sweep_loads` checks them; nor are tune
            // files: tests/tune.rs checks graphs/tune (its tune files and its graphs).
            if p.file_name().is_some_and(|n| n == "sweeps" || n == "tune") {
                continue;
            }
            ron_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "ron") {
            out.push(p);
        }
    }
}

#[test]
fn every_shipped_graph_checks() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    ron_files(&root.join("graphs"), &mut files);
    ron_files(&root.join("tests/golden"), &mut files);
    assert!(files.len() >= 3, "found {files:?}");
    let reg = gaitflow::registry();
    let mut failures = Vec::new();
    for f in &files {
        // Parts (graphs/parts/) are subsystems: their exported inputs are wired only where
        // they are instantiated (graphs/push_in_place_parts.ron builds them all), so alone they
        // must load, not build.
        let part = f.parent().is_some_and(|d| d.ends_with("graphs/parts"));
        let r = gaitflow_framework::load_file(f, &[])
            .map_err(|e| e.to_string())
            .and_then(|s| if part { Ok(()) } else { gaitflow_framework::build(s, &reg).map(|_| ()).map_err(|e| e.to_string()) });
        if let Err(e) = r {
            failures.push(format!("{}:\n{e}", f.display()));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn every_shipped_sweep_loads() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files: Vec<PathBuf> = std::fs::read_dir(root.join("graphs/sweeps"))
        .expect("graphs/sweeps exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    files.sort();
    assert!(files.len() >= 3, "found {files:?}");
    let reg = gaitflow::registry();
    let mut failures = Vec::new();
    for f in &files {
        let sweep = match gaitflow::sweep::Sweep::load(f) {
            Ok(s) => s,
            Err(e) => {
                failures.push(format!("{}: {e:#}", f.display()));
                continue;
            }
        };
        // Every variant with the first scenario's overrides, and every scenario on the first
        // variant: each override path must exist in the graph it is applied to.
        let scenarios = sweep.scenarios();
        let first = scenarios.first().map(|s| s.set.clone()).unwrap_or_default();
        let mut cases: Vec<(usize, Vec<String>)> = (0..sweep.graphs.len()).map(|v| (v, first.clone())).collect();
        cases.extend(scenarios.iter().map(|s| (0, s.set.clone())));
        for (v, scen) in cases {
            let mut set = sweep.spec.variants[v].set.clone();
            set.extend(scen);
            let r = gaitflow_framework::load_file(&sweep.graphs[v], &set)
                .map_err(|e| e.to_string())
                .and_then(|s| gaitflow_framework::build(s, &reg).map_err(|e| e.to_string()));
            if let Err(e) = r {
                failures.push(format!("{} (variant {}): {e}", f.display(), sweep.spec.variants[v].name));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

/// Every type a registered block outputs can be recorded *and replayed*: `McapReplay` (what
/// `gaitflow replay --replace BLOCK` puts in a block's place) needs each recorded channel's
/// type in the registry. Kinds whose ports depend on their params (CSV, replay, LowPass
/// without a cutoff) are built with params that give them ports.
#[test]
fn every_block_output_type_is_a_registered_replayable_signal() {
    let reg = gaitflow::registry();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let signals: Vec<String> = reg.signal_names().map(str::to_string).collect();
    let (mut unregistered, mut unbuilt, mut checked) = (Vec::new(), Vec::new(), 0);
    let kinds: Vec<&str> = reg.kind_names().collect();
    for kind in kinds {
        let lines = match gaitflow_framework::build::describe_ports(&reg, kind, &root.join("graphs")) {
            Ok(l) => l,
            Err(e) => {
                unbuilt.push(format!("{kind}: {e}"));
                continue;
            }
        };
        for line in lines.iter().filter(|l| l.starts_with("out ")) {
            let rest = line["out".len()..].trim_start();
            let (port, rest) = rest.split_once(' ').unwrap_or((rest, ""));
            let ty = rest.trim_start();
            let ty = ty.strip_prefix("event ").unwrap_or(ty);
            let known = signals.iter().any(|s| ty.starts_with(s.as_str()) && ty[s.len()..].chars().next().is_none_or(|c| c == ' '));
            checked += 1;
            if !known {
                unregistered.push(format!("{kind}.{port}: {ty}"));
            }
        }
    }
    // Kinds that cannot be described without params of their own: their output types are the
    // generic f64 (CSV, LowPass) or a recording's own (McapReplay).
    let expected_unbuilt = ["CsvSink", "CsvSource", "LowPass", "McapReplay"];
    assert!(
        unbuilt.iter().all(|u| expected_unbuilt.iter().any(|k| u.starts_with(&format!("{k}:")))),
        "kinds that do not build with default params: {unbuilt:#?}"
    );
    assert!(checked > 150, "only {checked} outputs described");
    assert!(unregistered.is_empty(), "output types that McapReplay cannot replay (register them with add_signal): {unregistered:#?}");
}
