//! Graphviz export: one cluster per rate group, blocks labelled with their kind, wires
//! labelled with their ports, cross-group wires dashed with their logical latency, triggers
//! dotted.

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
    for (g, names) in p.schedule.iter().enumerate() {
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
