//! The framework's modules form layers: each uses only modules of its own or lower layers, and
//! no two modules use each other (directly or around a cycle). This test reads every source
//! file under framework/src and checks each `crate::module` path outside comments and test
//! code against the order below (docs/design.md, "Layers", draws it). A new module must be
//! given a layer here.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Lowest first.
const LAYERS: &[(&str, &[&str])] = &[
    ("foundation: located errors, RON text rules, reading recordings", &["diag", "text", "golden"]),
    ("signals and ports", &["signal", "port"]),
    ("block: the traits, the build and step contexts", &["block"]),
    ("registry", &["registry", "prelude"]),
    ("block library, replay source, test harness", &["blocks", "replay", "testing"]),
    ("graph model: files, includes, subsystems, --set", &["graph"]),
    ("build: checks, types, schedule, the program", &["build"]),
    ("execution: the tick, the real-time rings", &["exec", "rt"]),
    ("recording: the MCAP writer, the run report", &["record", "report"]),
    ("runners and tools", &["runner", "dot"]),
];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|(_, ms)| ms.contains(&module))
}

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The code of a source file without comments and without test-only code (`#[cfg(test)]`
/// on a `mod` drops the rest of the file — test modules come last — and on any other item
/// drops that line).
fn code(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut skip_next = false;
    let lines: Vec<&str> = text.lines().collect();
    for (i, line) in lines.iter().enumerate() {
        let t = line.trim_start();
        if skip_next {
            skip_next = false;
            continue;
        }
        if t.starts_with("#[cfg(test)]") {
            let next = lines.get(i + 1).map(|l| l.trim_start()).unwrap_or("");
            if next.starts_with("mod ") || next.starts_with("pub mod ") || next.starts_with("pub(crate) mod ") {
                break;
            }
            skip_next = true;
            continue;
        }
        let code = match line.find("//") {
            Some(c) => &line[..c],
            None => line,
        };
        out.push((i + 1, code.to_string()));
    }
    out
}

/// Every module named by a `crate::` path on a code line (`crate::{a, b}` lists too).
fn uses(line: &str) -> Vec<String> {
    let mut found = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find("crate::") {
        let before = &rest[..i];
        let after = &rest[i + "crate::".len()..];
        rest = after;
        if before.ends_with('$') || before.ends_with(|c: char| c.is_alphanumeric() || c == '_') {
            continue; // `$crate::` in a macro, or part of another path
        }
        let names: Vec<&str> = match after.strip_prefix('{') {
            Some(list) => list.split('}').next().unwrap_or("").split(',').collect(),
            None => vec![after],
        };
        for n in names {
            let id: String = n.trim().chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            if !id.is_empty() {
                found.push(id);
            }
        }
    }
    found
}

#[test]
fn every_module_uses_only_its_own_or_lower_layers_and_there_is_no_cycle() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rs_files(&src, &mut files);
    files.sort();
    assert!(files.len() > 20, "found only {files:?}");
    let mut violations = Vec::new();
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        let first = rel.components().next().unwrap().as_os_str().to_string_lossy().into_owned();
        let module = first.trim_end_matches(".rs").to_string();
        if module == "lib" {
            continue; // the crate root re-exports every layer
        }
        let Some(mine) = layer_of(&module) else {
            violations.push(format!("{}: module `{module}` has no layer in tests/layers.rs", rel.display()));
            continue;
        };
        for (line_no, line) in code(&std::fs::read_to_string(f).unwrap()) {
            for used in uses(&line) {
                if used == module {
                    continue;
                }
                if used.starts_with(|c: char| c.is_ascii_uppercase()) {
                    violations.push(format!(
                        "{}:{line_no}: `crate::{used}` — name the module the item lives in, so its layer is checked",
                        rel.display()
                    ));
                    continue;
                }
                match layer_of(&used) {
                    None => violations.push(format!("{}:{line_no}: uses `crate::{used}`, which has no layer", rel.display())),
                    Some(theirs) if theirs > mine => violations.push(format!(
                        "{}:{line_no}: `{module}` ({}) uses `{used}` of a higher layer ({})",
                        rel.display(),
                        LAYERS[mine].0,
                        LAYERS[theirs].0
                    )),
                    Some(_) => {
                        edges.entry(module.clone()).or_default().insert(used);
                    }
                }
            }
        }
    }
    assert!(violations.is_empty(), "layering violated:\n{}", violations.join("\n"));

    // Within a layer modules may use each other, but not around a cycle.
    fn visit(
        m: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| p == m) {
            return Some(path[i..].iter().cloned().chain(std::iter::once(m.to_string())).collect());
        }
        if done.contains(m) {
            return None;
        }
        path.push(m.to_string());
        for n in edges.get(m).into_iter().flatten() {
            if let Some(c) = visit(n, edges, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(m.to_string());
        None
    }
    let mut done = BTreeSet::new();
    for m in edges.keys() {
        if let Some(cycle) = visit(m, &edges, &mut Vec::new(), &mut done) {
            panic!("modules use each other around a cycle: {}", cycle.join(" -> "));
        }
    }
}

#[test]
fn the_scanner_sees_what_it_must() {
    // Grouped and plain paths, macros and comments.
    assert_eq!(uses("use crate::{graph::GraphSpec, port};"), ["graph", "port"]);
    assert_eq!(uses("let x = crate::build::build(s, r);"), ["build"]);
    assert!(uses("impl $crate::Signal for T").is_empty());
    let c = code(
        "use crate::a;\n// use crate::b;\nlet y = 1; // crate::c\n#[cfg(test)]\nuse crate::d;\n#[cfg(test)]\nmod tests {\n use crate::e;\n}\n",
    );
    let all: Vec<String> = c.iter().flat_map(|(_, l)| uses(l)).collect();
    assert_eq!(all, ["a"]);
}
