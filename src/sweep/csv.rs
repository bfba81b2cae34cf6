//! CSV of a sweep: one row per run, in run-index order; with the resolved overrides (in the
//! reproducing command), the seed, a status and the metrics. Plain RFC 4180 quoting.

use super::run::{Outcome, metric_columns};
use super::spec::Sweep;
use anyhow::{Result, bail};

/// A CSV table: header and rows of text cells.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// Column index of `name`.
    pub fn col(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    /// Cell `name` of row `r` ("" when the column is missing).
    pub fn get<'a>(&'a self, r: &'a [String], name: &str) -> &'a str {
        self.col(name).and_then(|i| r.get(i)).map(String::as_str).unwrap_or("")
    }

    pub fn to_csv(&self) -> String {
        let mut s = String::new();
        for row in std::iter::once(&self.header).chain(&self.rows) {
            s.push_str(&row.iter().map(|c| quote(c)).collect::<Vec<_>>().join(","));
            s.push('\n');
        }
        s
    }

    /// Parses CSV text (`what` names the source in errors).
    pub fn parse(text: &str, what: &str) -> Result<Table> {
        let mut recs = parse_records(text).map_err(|(line, m)| anyhow::anyhow!("{what}:{line}: {m}"))?;
        if recs.is_empty() {
            bail!("{what}: empty CSV (expected a header line)");
        }
        let header = recs.remove(0);
        for (i, r) in recs.iter().enumerate() {
            if r.len() != header.len() {
                bail!("{what}: row {} has {} cells, the header has {}", i + 2, r.len(), header.len());
            }
        }
        Ok(Table { header, rows: recs })
    }
}

fn quote(c: &str) -> String {
    if c.contains([',', '"', '\n', '\r']) { format!("\"{}\"", c.replace('"', "\"\"")) } else { c.to_string() }
}

fn parse_records(text: &str) -> Result<Vec<Vec<String>>, (usize, String)> {
    let (mut out, mut row, mut cell) = (Vec::new(), Vec::new(), String::new());
    let (mut q, mut line, mut started) = (false, 1usize, false);
    let mut it = text.chars().peekable();
    while let Some(c) = it.next() {
        started = true;
        match c {
            '"' if q => {
                if it.peek() == Some(&'"') {
                    it.next();
                    cell.push('"');
                } else {
                    q = false;
                }
            }
            '"' if cell.is_empty() => q = true,
            ',' if !q => row.push(std::mem::take(&mut cell)),
            '\r' if !q => {}
            '\n' if !q => {
                row.push(std::mem::take(&mut cell));
                out.push(std::mem::take(&mut row));
                line += 1;
                started = false;
            }
            c => {
                if c == '\n' {
                    line += 1;
                }
                cell.push(c);
            }
        }
    }
    if q {
        return Err((line, "unterminated quoted cell".into()));
    }
    if started {
        row.push(cell);
        out.push(row);
    }
    Ok(out)
}

/// The run table of a sweep's outcomes (sorted by run index).
pub fn table(sw: &Sweep, outcomes: &[Outcome]) -> Table {
    let labels: Vec<String> = sw.label_columns().into_iter().filter(|c| c != "seed").collect();
    let metrics = metric_columns(sw);
    let mut header = vec!["run".to_string(), "variant".into()];
    header.extend(labels.iter().cloned());
    header.extend(["seed".into(), "status".into()]);
    header.extend(metrics.iter().cloned());
    header.extend(["hash".into(), "command".into(), "error".into()]);
    let mut os: Vec<&Outcome> = outcomes.iter().collect();
    os.sort_by_key(|o| o.index);
    let rows = os
        .iter()
        .map(|o| {
            let mut r = vec![o.index.to_string(), o.variant.clone()];
            for l in &labels {
                r.push(o.labels.iter().find(|(k, _)| k == l).map(|(_, v)| v.clone()).unwrap_or_default());
            }
            r.push(o.seed.map(|s| s.to_string()).unwrap_or_default());
            r.push(o.status.clone());
            r.extend(o.values.iter().cloned());
            r.extend([o.hash.clone(), o.command.clone(), o.error.replace('\n', " | ")]);
            r
        })
        .collect();
    Table { header, rows }
}

/// Merges shard tables: same header required; rows sorted by `run` (first column); the same
/// run twice is an error unless both rows are identical.
pub fn merge(tables: &[(String, Table)]) -> Result<Table> {
    let Some((first_name, first)) = tables.first() else { bail!("give at least one CSV to merge") };
    let mut rows: Vec<(usize, Vec<String>, &str)> = Vec::new();
    for (name, t) in tables {
        if t.header != first.header {
            bail!(
                "{name}: its header differs from {first_name}'s (shards of different sweeps?)\n  {}\n  {}",
                t.header.join(","),
                first.header.join(",")
            );
        }
        let key = t.header.first().map(String::as_str).unwrap_or("");
        for (i, r) in t.rows.iter().enumerate() {
            let idx: usize =
                r[0].parse().map_err(|_| anyhow::anyhow!("{name}: row {}: column {key:?} is not a run index: {:?}", i + 2, r[0]))?;
            rows.push((idx, r.clone(), name));
        }
    }
    rows.sort_by_key(|r| r.0);
    let mut out: Vec<Vec<String>> = Vec::new();
    for w in 0..rows.len() {
        if w > 0 && rows[w].0 == rows[w - 1].0 {
            if rows[w].1 != rows[w - 1].1 {
                bail!("run {} is in {} and in {} with different results", rows[w].0, rows[w - 1].2, rows[w].2);
            }
            continue;
        }
        out.push(rows[w].1.clone());
    }
    Ok(Table { header: first.header.clone(), rows: out })
}

/// Summary per variant (and per push impulse, when the sweep has a push axis): runs, failed
/// runs, falls, survival, mean and max of max |φ|, mean of every RMSE column.
pub fn summary(t: &Table) -> String {
    use std::fmt::Write;
    let mut keys: Vec<(String, String)> = Vec::new();
    let has_imp = t.col("push_impulse_ns").is_some();
    for r in &t.rows {
        let k = (t.get(r, "variant").to_string(), if has_imp { t.get(r, "push_impulse_ns").to_string() } else { String::new() });
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    if has_imp {
        keys.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.parse::<f64>().unwrap_or(0.0).total_cmp(&b.1.parse::<f64>().unwrap_or(0.0))));
        // Variants in first-appearance order.
        let order: Vec<String> = t.rows.iter().map(|r| t.get(r, "variant").to_string()).fold(Vec::new(), |mut v, x| {
            if !v.contains(&x) {
                v.push(x);
            }
            v
        });
        keys.sort_by_key(|k| order.iter().position(|v| *v == k.0));
    }
    let rmse: Vec<&String> = t.header.iter().filter(|h| h.contains("_rmse_")).collect();
    let mut s = String::new();
    let _ = write!(
        s,
        "{:<24} {}{:>5} {:>6} {:>5} {:>9} {:>10} {:>10}",
        "variant",
        if has_imp { format!("{:>9} ", "imp N s") } else { String::new() },
        "runs",
        "failed",
        "fell",
        "survived",
        "mean|φ|max",
        "max |φ|"
    );
    for h in &rmse {
        let _ = write!(s, " {:>14}", h);
    }
    s.push('\n');
    for (v, imp) in &keys {
        let rows: Vec<&Vec<String>> =
            t.rows.iter().filter(|r| t.get(r, "variant") == v && (!has_imp || t.get(r, "push_impulse_ns") == imp)).collect();
        let ok: Vec<&&Vec<String>> = rows.iter().filter(|r| t.get(r, "status") == "ok").collect();
        let fell = ok.iter().filter(|r| t.get(r, "fell") == "1").count();
        let phi: Vec<f64> = ok
            .iter()
            .filter_map(|r| {
                let x: f64 = t.get(r, "max_phi_x_rad").parse().ok()?;
                let y: f64 = t.get(r, "max_phi_y_rad").parse().ok()?;
                Some(x.max(y))
            })
            .collect();
        let mean = |x: &[f64]| if x.is_empty() { f64::NAN } else { x.iter().sum::<f64>() / x.len() as f64 };
        let _ = write!(
            s,
            "{:<24} {}{:>5} {:>6} {:>5} {:>9} {:>10.4} {:>10.4}",
            v,
            if has_imp { format!("{imp:>9} ") } else { String::new() },
            rows.len(),
            rows.len() - ok.len(),
            fell,
            if ok.is_empty() { "-".to_string() } else { format!("{:.0}%", 100.0 * (ok.len() - fell) as f64 / ok.len() as f64) },
            mean(&phi),
            phi.iter().copied().fold(f64::NAN, f64::max)
        );
        for h in &rmse {
            let x: Vec<f64> = ok.iter().filter_map(|r| t.get(r, h).parse().ok()).collect();
            let _ = write!(s, " {:>14.4e}", mean(&x));
        }
        s.push('\n');
    }
    s
}
