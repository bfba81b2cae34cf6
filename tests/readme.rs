//! The README, executed: every command and graph snippet in README.md — and in the docs it
//! moved its long parts to, [`DOCS`] — runs in the test suite, so a guide that drifts from the
//! code fails CI.
//!
//! - Concrete `gaitflow …` commands (fenced `sh` blocks, plain fenced blocks, inline code,
//!   `cargo run --release -- …`, the command inside `sbatch --wrap '…'`) run in README order
//!   through the test build of the CLI, in a scratch folder that links `graphs/`, `tests/`
//!   and `framework/` (so files a command writes, e.g. the main job's `push_in_place.mcap`,
//!   are there for the next one). Each must exit 0. Simulation runs are shortened to
//!   `--duration 0.3` (an existing `--duration` is replaced); `gaitflow sweep FILE …` gets
//!   `--list` (loads every run's graph, runs none); `gaitflow tune FILE` without `--ask` or
//!   `--tell` gets `--ask` (loads and builds the graph with the initial parameters, writes
//!   the first generation as a sweep file, runs none); `gaitflow sweep merge` needs shard CSVs
//!   and is covered by tests/sweep.rs through the library.
//! - Command templates (a placeholder such as `GRAPH`, `FILE.mcap`, `KIND`): every `--flag`
//!   they show must be in that subcommand's `--help`.
//! - `cargo test … --test X`: X exists, and the command carries `--workspace --locked` so it
//!   reuses the build of the README's test command (see the README); `cargo bench --bench
//!   X`: X is a bench of the workspace.
//! - Inline `--set …` fragments: `gaitflow check` accepts them on a graph named in the same
//!   paragraph.
//! - ```ron blocks: load, check and run 100 ticks (relative includes from `graphs/`).
//! - Inline repository paths (`graphs/…`, `tests/…`, …): they exist.
//!
//! Not executed (listed in [`NOT_RUN`]): the README test command itself, `cargo install`,
//! the ```rust block of "Writing a block" (the framework's own `Gain` is that block).

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// The files run, in this order, in one scratch folder (so the docs' commands may use what
/// the README's wrote, e.g. the main job's `push_in_place.mcap`).
const DOCS: [&str; 3] = ["README.md", "docs/results.md", "docs/walking-stack.md"];

/// Shortened simulation time of executed runs, s.
const SHORT_S: &str = "0.3";

/// Commands that are recognised but deliberately not executed, with the reason.
const NOT_RUN: [(&str, &str); 3] = [
    ("cargo test --workspace --all-targets --locked", "the test command itself"),
    ("cargo install --path .", "installs into the user's cargo bin"),
    ("gaitflow sweep merge", "needs shard CSVs; tests/sweep.rs merges shards through the library"),
];

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[derive(Debug, Clone)]
enum Item {
    /// A shell command (README line).
    Command(usize, String),
    /// An inline `--set ...` and the graphs named in its paragraph.
    SetFragment(usize, String, Vec<String>),
    /// A ```ron block.
    Ron(usize, String),
    /// An inline repository path.
    Path(usize, String),
}

fn strip_comment(line: &str) -> &str {
    // `  # comment` after a command (never inside the quoted arguments of this README).
    match line.find(" # ") {
        Some(i) => line[..i].trim_end(),
        None => line.trim_end(),
    }
}

/// Inline code spans of a paragraph (joined lines), with the README line each starts on.
fn spans(par: &[(usize, &str)]) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut text = String::new();
    let mut line_of = Vec::new();
    for (n, l) in par {
        for _ in 0..l.len() + 1 {
            line_of.push(*n);
        }
        text.push_str(l);
        text.push(' ');
    }
    let mut rest = 0;
    while let Some(a) = text[rest..].find('`') {
        let a = rest + a;
        let Some(b) = text[a + 1..].find('`') else { break };
        let b = a + 1 + b;
        out.push((line_of[a], text[a + 1..b].split_whitespace().collect::<Vec<_>>().join(" ")));
        rest = b + 1;
    }
    out
}

fn is_repo_path(s: &str) -> bool {
    let tops = ["graphs/", "tests/", "benches/", "blocks/", "framework/", "hw/", "docs/", "src/", ".ci/"];
    tops.iter().any(|t| s.starts_with(t)) && !s.contains(' ') && !s.contains("->")
}

fn parse(readme: &str) -> Vec<Item> {
    let mut items = Vec::new();
    let mut fence: Option<(String, usize, String)> = None;
    let mut par: Vec<(usize, &str)> = Vec::new();
    let flush = |par: &mut Vec<(usize, &str)>, items: &mut Vec<Item>| {
        let sp = spans(par);
        let graphs: Vec<String> =
            sp.iter().filter(|(_, s)| s.starts_with("graphs/") && s.ends_with(".ron")).map(|(_, s)| s.clone()).collect();
        for (n, s) in sp {
            if s.starts_with("gaitflow ") || s.starts_with("cargo ") {
                items.push(Item::Command(n, s));
            } else if s.starts_with("--set ") {
                items.push(Item::SetFragment(n, s, graphs.clone()));
            } else if is_repo_path(&s) {
                items.push(Item::Path(n, s));
            }
        }
        par.clear();
    };
    for (i, line) in readme.lines().enumerate() {
        let n = i + 1;
        if let Some(lang) = line.trim_start().strip_prefix("```") {
            match fence.take() {
                None => {
                    flush(&mut par, &mut items);
                    fence = Some((lang.trim().to_string(), n, String::new()));
                }
                Some((lang, start, text)) => {
                    if lang == "ron" {
                        items.push(Item::Ron(start, text));
                    }
                }
            }
            continue;
        }
        if let Some((lang, _, text)) = &mut fence {
            match lang.as_str() {
                "ron" | "rust" => {
                    text.push_str(line);
                    text.push('\n');
                }
                _ => {
                    let l = strip_comment(line.trim());
                    if l.starts_with("gaitflow ") || l.starts_with("cargo ") || l.starts_with("sbatch ") || l.starts_with('[') {
                        items.push(Item::Command(n, l.to_string()));
                    }
                }
            }
            continue;
        }
        // Paragraphs end at blank lines; each table row is a paragraph of its own.
        if line.trim().is_empty() || line.starts_with('|') || line.starts_with('#') {
            flush(&mut par, &mut items);
            if line.starts_with('|') {
                par.push((n, line));
                flush(&mut par, &mut items);
            }
            continue;
        }
        par.push((n, line));
    }
    flush(&mut par, &mut items);
    items
}

/// A placeholder of a command template: `GRAPH`, `FILE.mcap`, `REC.mcap`, `A.csv`, `KIND`, …
fn is_template(cmd: &str) -> bool {
    cmd.split(|c: char| c.is_whitespace() || c == '[' || c == ']' || c == '=' || c == ',').any(|w| {
        let stem = w.split('.').next().unwrap_or("");
        !stem.is_empty() && stem.chars().all(|c| c.is_ascii_uppercase() || c == '_') && !w.starts_with('-')
    }) || cmd.contains("...")
        || cmd.starts_with('[')
}

/// Runs `gaitflow` with `args` (a shell line, quoting as in sh) in `dir`.
fn sh(dir: &Path, line: &str) -> (bool, String) {
    let bin = Path::new(env!("CARGO_BIN_EXE_gaitflow"));
    let path = format!("{}:{}", bin.parent().unwrap().display(), std::env::var("PATH").unwrap_or_default());
    let out = Command::new("sh").arg("-c").arg(line).current_dir(dir).env("PATH", path).output().expect("run sh");
    (out.status.success(), format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr)))
}

/// The command as the test runs it (module doc), or None if it is not run.
fn runnable(cmd: &str) -> Option<String> {
    let mut c = cmd.trim().to_string();
    if let Some(rest) = c.strip_prefix("cargo run --release -- ") {
        c = format!("gaitflow {rest}");
    }
    if c.starts_with("sbatch ") {
        let inner = c.split("--wrap '").nth(1)?.trim_end_matches('\'').to_string();
        c = inner.replace("${SLURM_ARRAY_TASK_ID}", "1");
    }
    let sub = c.split_whitespace().nth(1)?.to_string();
    match sub.as_str() {
        "run" | "replay" => {
            // Edited as text, so the README's own quoting is what the shell sees.
            match c.find(" --duration ") {
                Some(i) => {
                    let after = &c[i + " --duration ".len()..];
                    let end = after.find(' ').unwrap_or(after.len());
                    Some(format!("{} --duration {SHORT_S}{}", &c[..i], &after[end..]))
                }
                None => Some(format!("{c} --duration {SHORT_S}")),
            }
        }
        "sweep" => Some(format!("{c} --list")),
        "tune" if !c.contains("--ask") && !c.contains("--tell") => Some(format!("{c} --ask readme-tune-generation.ron")),
        _ => Some(c),
    }
}

/// The subcommand's `--help` text (cached).
fn help<'a>(cache: &'a mut BTreeMap<String, String>, dir: &Path, sub: &str) -> &'a str {
    cache.entry(sub.to_string()).or_insert_with(|| {
        let (ok, out) = sh(dir, &format!("gaitflow {sub} --help"));
        assert!(ok, "gaitflow {sub} --help failed:\n{out}");
        out
    })
}

fn target_exists(kind: &str, name: &str) -> bool {
    let dirs: &[&str] = if kind == "test" { &["tests", "framework/tests", "blocks/tests", "hw/tests"] } else { &["benches"] };
    dirs.iter().any(|d| root().join(d).join(format!("{name}.rs")).exists())
}

fn glob_exists(p: &str) -> bool {
    let p = p.trim_end_matches('/');
    if !p.contains('*') {
        return root().join(p).exists();
    }
    let (dir, pat) = p.rsplit_once('/').unwrap_or((".", p));
    let (pre, post) = pat.split_once('*').unwrap_or((pat, ""));
    std::fs::read_dir(root().join(dir))
        .map(|rd| rd.filter_map(|e| e.ok()).any(|e| e.file_name().to_str().is_some_and(|n| n.starts_with(pre) && n.ends_with(post))))
        .unwrap_or(false)
}

#[test]
fn readme_commands_and_snippets_run() {
    let items: Vec<(&str, Item)> = DOCS
        .iter()
        .flat_map(|f| {
            let text = std::fs::read_to_string(root().join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
            parse(&text).into_iter().map(move |i| (*f, i))
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    for d in ["graphs", "tests", "framework"] {
        std::os::unix::fs::symlink(root().join(d), dir.path().join(d)).unwrap();
    }
    let mut helps = BTreeMap::new();
    let mut last_sub = String::new();
    let (mut failures, mut ran, mut checked) = (Vec::new(), 0, 0);
    for (file, item) in &items {
        match item {
            Item::Command(n, cmd) => {
                if NOT_RUN.iter().any(|(c, _)| cmd.starts_with(c)) && !is_template(cmd) {
                    continue;
                }
                if cmd.starts_with("cargo test") || cmd.starts_with("cargo bench") {
                    let w: Vec<&str> = cmd.split_whitespace().collect();
                    let kind = if cmd.starts_with("cargo test") { "test" } else { "bench" };
                    let Some(i) = w.iter().position(|x| *x == format!("--{kind}")) else {
                        failures.push(format!("{file}:{n}: `{cmd}`: no --{kind} NAME"));
                        continue;
                    };
                    if !is_template(cmd) && !target_exists(kind, w[i + 1]) {
                        failures.push(format!("{file}:{n}: `{cmd}`: no {kind} target {}", w[i + 1]));
                    }
                    if kind == "test" && !(cmd.contains("--workspace") && cmd.contains("--locked")) {
                        failures.push(format!("{file}:{n}: `{cmd}`: without --workspace --locked it rebuilds the workspace (README)"));
                    }
                    checked += 1;
                    continue;
                }
                if cmd.starts_with("cargo run --release -- ARGS") {
                    continue;
                }
                // A mention of a subcommand (`gaitflow replay`): it exists.
                let words: Vec<&str> = cmd.split_whitespace().collect();
                if words.len() <= 2 && words[0] == "gaitflow" {
                    help(&mut helps, dir.path(), words.get(1).unwrap_or(&"--version"));
                    checked += 1;
                    continue;
                }
                if is_template(cmd) {
                    // `gaitflow SUB ...` or a continuation line `[--flag ...]` of the last one.
                    let words: Vec<&str> = cmd.split_whitespace().collect();
                    if words.first() == Some(&"gaitflow") {
                        last_sub = words[1].to_string();
                        match words.get(2) {
                            Some(&"merge") => last_sub = "sweep merge".into(),
                            // `robot info|fk|dynamics`: the flags of any of them.
                            Some(alt) if alt.contains('|') => {
                                last_sub = alt.split('|').map(|a| format!("robot {a}")).collect::<Vec<_>>().join("|")
                            }
                            _ => {}
                        }
                    }
                    let h: String = last_sub.split('|').map(|sub| help(&mut helps, dir.path(), sub).to_string()).collect();
                    for flag in cmd.split(|c: char| c.is_whitespace() || "[]|".contains(c)).filter(|w| w.starts_with('-')) {
                        let flag = flag.split('=').next().unwrap();
                        if !h.contains(flag) {
                            failures.push(format!("{file}:{n}: `{cmd}`: `gaitflow {last_sub} --help` has no {flag}"));
                        }
                    }
                    checked += 1;
                    continue;
                }
                let Some(line) = runnable(cmd) else {
                    failures.push(format!("{file}:{n}: `{cmd}`: not understood by this runner"));
                    continue;
                };
                let (ok, out) = sh(dir.path(), &line);
                eprintln!("{file}:{n}: {} {line}", if ok { "ok    " } else { "FAILED" });
                ran += 1;
                if !ok {
                    failures.push(format!(
                        "{file}:{n}: `{line}` failed:\n{}",
                        out.lines().rev().take(12).collect::<Vec<_>>().into_iter().rev().collect::<Vec<_>>().join("\n")
                    ));
                }
            }
            Item::SetFragment(n, set, graphs) => {
                let results: Vec<(bool, String)> = graphs.iter().map(|g| sh(dir.path(), &format!("gaitflow check {g} {set}"))).collect();
                checked += 1;
                if !results.iter().any(|r| r.0) {
                    failures.push(format!(
                        "{file}:{n}: `{set}` is accepted by none of {graphs:?}: {:?}",
                        results.iter().map(|r| &r.1).collect::<Vec<_>>()
                    ));
                }
            }
            Item::Ron(n, text) => {
                let r = gaitflow_framework::load_str(text, &format!("{file}:{n}"), &root().join("graphs"), &[])
                    .map_err(|e| e.to_string())
                    .and_then(|spec| gaitflow_framework::build(spec, &gaitflow::registry()).map_err(|e| e.to_string()))
                    .and_then(|mut p| {
                        p.run_to_mcap(100, None, &gaitflow_framework::RunOptions::default()).map(|_| ()).map_err(|e| e.to_string())
                    });
                ran += 1;
                eprintln!("{file}:{n}: {} ron snippet", if r.is_ok() { "ok    " } else { "FAILED" });
                if let Err(e) = r {
                    failures.push(format!("{file}:{n}: the ron snippet does not run: {e}"));
                }
            }
            Item::Path(n, p) => {
                checked += 1;
                if !glob_exists(p) {
                    failures.push(format!("{file}:{n}: `{p}` does not exist"));
                }
            }
        }
    }
    eprintln!("README: {ran} commands and snippets run, {checked} templates, fragments, targets and paths checked");
    assert!(ran >= 15 && checked >= 40, "the README runner found too little: {ran} run, {checked} checked");
    assert!(failures.is_empty(), "{} README problems:\n\n{}", failures.len(), failures.join("\n\n"));
}

/// Code, graphs and docs say what they mean instead of citing a tracker number ("issue" and
/// a number, which means nothing to a reader of the code).
#[test]
fn no_tracker_numbers_in_code_graphs_or_docs() {
    fn walk(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap().filter_map(|e| e.ok()) {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if p.is_dir() {
                if !name.starts_with('.') && name != "target" {
                    walk(&p, out);
                }
            } else if ["rs", "ron", "md", "toml"].iter().any(|x| name.ends_with(&format!(".{x}"))) {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    walk(root(), &mut files);
    let word = ["iss", "ue"].concat();
    let mut hits = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap_or_default();
        for (n, line) in text.lines().enumerate() {
            let lower = line.to_lowercase();
            let mut rest = lower.as_str();
            while let Some(i) = rest.find(&word) {
                let after = rest[i + word.len()..].trim_start_matches([' ', '-', '_', '#']);
                if after.starts_with(|c: char| c.is_ascii_digit()) {
                    hits.push(format!("{}:{}: {}", f.strip_prefix(root()).unwrap_or(f).display(), n + 1, line.trim()));
                    break;
                }
                rest = &rest[i + word.len()..];
            }
        }
    }
    assert!(hits.is_empty(), "tracker numbers cited (say what is meant instead):\n{}", hits.join("\n"));
}
