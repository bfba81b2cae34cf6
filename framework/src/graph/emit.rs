//! Writes a resolved [`GraphSpec`] back as one self-contained RON file.

use super::{GraphSpec, RecordSpec};
use std::fmt::Write;

fn q(s: &str) -> String {
    format!("{s:?}")
}

pub(super) fn to_ron(g: &GraphSpec) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "// resolved from {}", g.file);
    o.push_str("(\n    rates: {");
    for (i, r) in g.rates.iter().enumerate() {
        let _ = write!(o, "{}{}: {}", if i > 0 { ", " } else { "" }, q(&r.name), r.hz);
    }
    o.push_str("},\n");
    let _ = writeln!(o, "    seed: {},", g.seed);
    if let Some(d) = g.duration_s {
        let _ = writeln!(o, "    duration_s: {d:?},");
    }
    o.push_str("    blocks: [\n");
    for b in &g.blocks {
        let _ = write!(o, "        (name: {}, kind: {}", q(&b.name), q(&b.kind));
        if let Some(r) = &b.rate {
            let _ = write!(o, ", rate: {}", q(r));
        }
        if let Some(t) = &b.trigger {
            let _ = write!(o, ", trigger: {}", q(&t.to_string()));
        }
        if let Some(l) = b.latency {
            let _ = write!(o, ", latency: {l}");
        }
        if !b.params.text.trim().is_empty() {
            let _ = write!(o, ", params: {}", b.params.text.trim());
        }
        o.push_str("),\n");
    }
    o.push_str("    ],\n    wires: [\n");
    for w in &g.wires {
        let _ = writeln!(o, "        {},", q(&w.text()));
    }
    o.push_str("    ],\n");
    let rec = match &g.record {
        RecordSpec::All => "All".to_string(),
        RecordSpec::Off => "Off".to_string(),
        RecordSpec::Only(p) => format!("Only([{}])", p.iter().map(|s| q(s)).collect::<Vec<_>>().join(", ")),
    };
    let _ = writeln!(o, "    record: {rec},\n)");
    o
}
