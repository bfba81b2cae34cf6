//! Every shipped graph loads and passes the checks (what `gaitflow check` does).

use std::path::{Path, PathBuf};

fn ron_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else { return };
    let mut entries: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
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
        let r = gaitflow_framework::load_file(f, &[])
            .map_err(|e| e.to_string())
            .and_then(|s| gaitflow_framework::build(s, &reg).map_err(|e| e.to_string()));
        if let Err(e) = r {
            failures.push(format!("{}:\n{e}", f.display()));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}
