//! Graphviz export: one cluster per rate group, blocks labelled with their kind, wires
//! labelled with their ports, cross-group wires dashed with their logical latency, triggers
//! dotted. A graph with subsystem instances is drawn as one cluster per instance instead
//! (nested instances as nested clusters), each block labelled with its rate group.

use crate::build::Program;
use std::collections::BTreeMap;
use std::fmt::Write;

fn esc(s: &str) -> String {
    s.replace('\\', "\\\\").replace('"', "\\\"")
}

/// The program as a Graphviz `digraph`.
pub fn to_dot(p: &Program) -> String {
    let mut o = String::from(
        "digraph gaitflow {\n  rankdir=LR;\n  node [shape=box, style=rounded, fontname=\"Helvetica\"];\n  edge [fontname=\"Helvetica\", fontsize=10];\n",
    );
    let mut group_of: BTreeMap<&str, usize> = BTreeMap::new();
    if !p.spec.instances.is_empty() {
        instance_clusters(p, &mut o, &mut group_of);
    }
    for (g, names) in p.schedule.iter().enumerate() {
        if !p.spec.instances.is_empty() {
            break;
        }
        let gi = &p.groups[g];
        let _ = writeln!(
            o,
            "  subgraph cluster_{g} {{\n    label=\"{} — {} Hz (every {} base ticks)\";\n    style=dashed;",
            esc(&gi.name),
            gi.hz,
            gi.period
        );
        for (pos, n) in names.iter().enumerate() {
            group_of.insert(n, g);
            let b = p.spec.block(n);
            let kind = b.map(|b| b.kind.as_str()).unwrap_or("?");
            let trig = b.and_then(|b| b.trigger.as_ref()).map(|t| format!("\\non {}", esc(&t.to_string()))).unwrap_or_default();
            let _ = writeln!(o, "    \"{}\" [label=\"{}\\n{}{}\\n#{}\"];", esc(n), esc(n), esc(kind), trig, pos + 1);
        }
        o.push_str("  }\n");
    }
    for w in &p.spec.wires {
        let same = group_of.get(w.from.block.as_str()) == group_of.get(w.to.block.as_str());
        let style = if same {
            String::new()
        } else {
            let lat = p
                .spec
                .block(&w.from.block)
                .and_then(|b| b.latency)
                .or_else(|| group_of.get(w.from.block.as_str()).map(|&g| p.groups[g].period))
                .unwrap_or(0);
            format!(", style=dashed, color=\"#1f77b4\", xlabel=\"LET +{lat}\"")
        };
        let _ = writeln!(
            o,
            "  \"{}\" -> \"{}\" [label=\"{} → {}\"{}];",
            esc(&w.from.block),
            esc(&w.to.block),
            esc(&w.from.port),
            esc(&w.to.port),
            style
        );
    }
    for b in &p.spec.blocks {
        if let Some(t) = &b.trigger {
            let _ = writeln!(
                o,
                "  \"{}\" -> \"{}\" [style=dotted, arrowhead=empty, label=\"{} (trigger)\"];",
                esc(&t.block),
                esc(&b.name),
                esc(&t.port)
            );
        }
    }
    o.push_str("}\n");
    o
}

/// One node line for block `n` at position `pos` of rate group `g`.
fn node(p: &Program, n: &str, g: usize, pos: usize, with_group: bool) -> String {
    let b = p.spec.block(n);
    let kind = b.map(|b| b.kind.as_str()).unwrap_or("?");
    let trig = b.and_then(|b| b.trigger.as_ref()).map(|t| format!("\\non {}", esc(&t.to_string()))).unwrap_or_default();
    let short = n.rsplit('/').next().unwrap_or(n);
    let group = if with_group { format!(" @ {}", esc(&p.groups[g].name)) } else { String::new() };
    format!("\"{}\" [label=\"{}\\n{}{}\\n#{}{}\"];", esc(n), esc(short), esc(kind), trig, pos + 1, group)
}

/// Instances as (nested) clusters; blocks outside any instance at the top level.
fn instance_clusters<'p>(p: &'p Program, o: &mut String, group_of: &mut BTreeMap<&'p str, usize>) {
    let mut nodes: Vec<(&str, String)> = Vec::new();
    for (g, names) in p.schedule.iter().enumerate() {
        for (pos, n) in names.iter().enumerate() {
            group_of.insert(n, g);
            nodes.push((n.as_str(), node(p, n, g, pos, true)));
        }
    }
    fn emit(p: &Program, o: &mut String, prefix: &str, depth: usize, nodes: &[(&str, String)], next: &mut usize) {
        let pad = "  ".repeat(depth + 1);
        for (n, line) in nodes {
            let parent = n.rsplit_once('/').map_or("", |(a, _)| a);
            // A block named `a/b` without an instance `a` is drawn at the top.
            let parent = if p.spec.instances.iter().any(|i| i.path == parent) { parent } else { "" };
            if parent == prefix {
                let _ = writeln!(o, "{pad}{line}");
            }
        }
        for i in &p.spec.instances {
            let parent = i.path.rsplit_once('/').map_or("", |(a, _)| a);
            if parent != prefix {
                continue;
            }
            let file = i.file.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
            let _ = writeln!(
                o,
                "{pad}subgraph cluster_{} {{\n{pad}  label=\"{} ({})\";\n{pad}  style=rounded;",
                *next,
                esc(&i.path),
                esc(&file)
            );
            *next += 1;
            emit(p, o, &i.path, depth + 1, nodes, next);
            let _ = writeln!(o, "{pad}}}");
        }
    }
    let mut next = 0;
    emit(p, o, "", 0, &nodes, &mut next);
}
