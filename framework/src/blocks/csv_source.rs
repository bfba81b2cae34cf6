//! CsvSource: plays back columns of a CSV file as signals, one f64 output per column.
//!
//! The file is read and checked once, when the graph is built; stepping only looks up the
//! row for the current logical time `t` (binary search, no allocation). `y = value at t`:
//! with `interpolation: Linear` (default) linear between the two rows around `t`, with
//! `Hold` the value of the latest row with time ≤ t. Before the first row the first row's
//! values are output; after the last row, `extrapolation: Hold` (default) keeps the last
//! row's values and `Repeat` plays the table again with period `t_last − t_first` (make the
//! last row equal the first for a seamless loop).
//!
//! File format (a deliberately simple subset of CSV): one header row of column names, then
//! one row per sample, fields separated by commas, whitespace around fields ignored; blank
//! lines and lines starting with `#` are skipped. No quoting: fields cannot contain commas.
//! Every row has as many fields as the header. The time column holds finite numbers in s,
//! strictly increasing; the played columns hold finite numbers (columns not played may hold
//! anything). Errors name the file, the line and the column, e.g.
//! `data.csv:14: column 3 ("force"): expected a number, found "abc"`.
//!
//! Ports: one output per played column (f64), named after the column with every run of
//! characters outside `[A-Za-z0-9_]` replaced by `_` (`force [N]` → `force_N`; a leading
//! digit gets a `_` prefix). Two columns that map to the same name are an error.
//! Params: `file` — path, relative to the graph file (required); `time_column` — name of the
//! time column (default `"t"`); `columns` — header names of the columns to play (default `[]`:
//! all except the time column); `interpolation` — `Linear` (default) or `Hold`;
//! `extrapolation` — `Hold` (default) or `Repeat`.

use crate::prelude::*;
use std::path::Path;

/// How values between two rows are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Interpolation {
    /// Value of the latest row at or before t.
    Hold,
    /// Linear between the rows around t.
    Linear,
}

/// What happens after the last row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Extrapolation {
    /// Keep the last row's values.
    Hold,
    /// Play the table again, with period `t_last − t_first`.
    Repeat,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CsvSourceParams {
    /// CSV file, relative to the graph file's folder.
    pub file: String,
    /// Header name of the time column (seconds).
    pub time_column: String,
    /// Header names of the columns to play; empty = all but the time column.
    pub columns: Vec<String>,
    pub interpolation: Interpolation,
    pub extrapolation: Extrapolation,
}

impl Default for CsvSourceParams {
    fn default() -> Self {
        CsvSourceParams {
            file: String::new(),
            time_column: "t".into(),
            columns: Vec::new(),
            interpolation: Interpolation::Linear,
            extrapolation: Extrapolation::Hold,
        }
    }
}

/// A parsed table: the played columns only.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Header names of the played columns.
    pub columns: Vec<String>,
    /// Sample times, strictly increasing, at least one.
    pub times: Vec<f64>,
    /// Row-major values, `times.len() × columns.len()`.
    pub values: Vec<f64>,
}

/// The port name for a column header: runs of characters outside `[A-Za-z0-9_]` become one
/// `_`, leading and trailing runs are dropped, a leading digit gets a `_` prefix. `None` if
/// nothing is left.
pub fn port_name(column: &str) -> Option<String> {
    let parts: Vec<&str> = column.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).filter(|s| !s.is_empty()).collect();
    let mut name = parts.join("_");
    if name.is_empty() {
        return None;
    }
    if name.starts_with(|c: char| c.is_ascii_digit()) {
        name.insert(0, '_');
    }
    crate::text::valid_ident(&name).then_some(name)
}

/// Parses CSV `text` (see the module doc); `file` names the file in error messages.
pub fn parse_table(text: &str, file: &str, time_column: &str, columns: &[String]) -> Result<Table, String> {
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let Some((header_line, header)) = lines.next() else {
        return Err(format!("{file}: no header row (the file is empty or only comments)"));
    };
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    for (i, n) in names.iter().enumerate() {
        if n.is_empty() {
            return Err(format!("{file}:{header_line}: column {} has an empty name", i + 1));
        }
        if let Some(j) = names[..i].iter().position(|m| m == n) {
            return Err(format!("{file}:{header_line}: columns {} and {} are both named {n:?}", j + 1, i + 1));
        }
    }
    let list = || names.join(", ");
    let Some(tcol) = names.iter().position(|n| *n == time_column) else {
        return Err(format!("{file}:{header_line}: no time column {time_column:?} in the header (columns: {}); set time_column", list()));
    };
    let picked: Vec<usize> = if columns.is_empty() {
        (0..names.len()).filter(|&i| i != tcol).collect()
    } else {
        let mut v = Vec::with_capacity(columns.len());
        for c in columns {
            match names.iter().position(|n| n == c) {
                Some(i) if i == tcol => {
                    return Err(format!("columns: {c:?} is the time column of {file}"));
                }
                Some(i) if v.contains(&i) => return Err(format!("columns: {c:?} is listed twice")),
                Some(i) => v.push(i),
                None => {
                    return Err(format!("columns: {file} has no column {c:?} (columns: {})", list()));
                }
            }
        }
        v
    };
    if picked.is_empty() {
        return Err(format!("{file}:{header_line}: no columns to play besides the time column {time_column:?}"));
    }
    let mut times = Vec::new();
    let mut values = Vec::new();
    let mut prev: Option<(f64, usize)> = None;
    for (line, row) in lines {
        let fields: Vec<&str> = row.split(',').map(str::trim).collect();
        if fields.len() != names.len() {
            return Err(format!("{file}:{line}: expected {} fields like the header, found {}", names.len(), fields.len()));
        }
        let number = |i: usize| -> Result<f64, String> {
            let s = fields[i];
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                Ok(_) => Err(format!("{file}:{line}: column {} ({:?}): expected a finite number, found {s:?}", i + 1, names[i])),
                Err(_) => Err(format!("{file}:{line}: column {} ({:?}): expected a number, found {s:?}", i + 1, names[i])),
            }
        };
        let t = number(tcol)?;
        if let Some((t0, l0)) = prev
            && t <= t0
        {
            return Err(format!("{file}:{line}: time {t} is not after {t0} (line {l0}); times must increase strictly"));
        }
        prev = Some((t, line));
        times.push(t);
        for &i in &picked {
            values.push(number(i)?);
        }
    }
    if times.is_empty() {
        return Err(format!("{file}: no data rows after the header"));
    }
    Ok(Table { columns: picked.iter().map(|&i| names[i].to_string()).collect(), times, values })
}

pub struct CsvSource {
    table: Table,
    interpolation: Interpolation,
    repeat_period: Option<f64>,
    outs: Vec<Out<f64>>,
}

impl BlockKind for CsvSource {
    const KIND: &'static str = "CsvSource";
    const SOURCE: &'static str = include_str!("csv_source.rs");
    type Params = CsvSourceParams;

    fn build(p: CsvSourceParams, b: &mut Build<'_>) -> Result<Self, String> {
        if p.file.is_empty() {
            return Err("file must name a CSV file, found \"\"".into());
        }
        let path = b.path(&p.file);
        let shown = path.display().to_string();
        let text = read(&path).map_err(|e| format!("cannot read {shown}: {e}"))?;
        let table = parse_table(&text, &shown, &p.time_column, &p.columns)?;
        let repeat_period = match p.extrapolation {
            Extrapolation::Hold => None,
            Extrapolation::Repeat => {
                let (first, last) = (table.times[0], table.times[table.times.len() - 1]);
                if last <= first {
                    return Err(format!("extrapolation: Repeat needs at least two rows, {shown} has one"));
                }
                Some(last - first)
            }
        };
        let mut outs = Vec::with_capacity(table.columns.len());
        let mut ports: Vec<(String, &str)> = Vec::with_capacity(table.columns.len());
        for c in &table.columns {
            let Some(name) = port_name(c) else {
                return Err(format!("{shown}: column {c:?} cannot be made a port name (it has no letters, digits or _)"));
            };
            if let Some((_, other)) = ports.iter().find(|(n, _)| *n == name) {
                return Err(format!("{shown}: columns {other:?} and {c:?} both become port {name:?}; rename one or pick columns"));
            }
            outs.push(b.output(&name, &format!("column {c:?} of {shown}")));
            ports.push((name, c));
        }
        Ok(CsvSource { table, interpolation: p.interpolation, repeat_period, outs })
    }
}

/// Reads a text file of at most 256 MiB.
fn read(path: &Path) -> Result<String, String> {
    const MAX: u64 = 256 << 20;
    let len = std::fs::metadata(path).map_err(|e| e.to_string())?.len();
    if len > MAX {
        return Err(format!("file is {len} bytes, more than the {MAX} this block reads"));
    }
    std::fs::read_to_string(path).map_err(|e| e.to_string())
}

impl Block for CsvSource {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let times = &self.table.times;
        let nc = self.outs.len();
        let (first, last) = (times[0], times[times.len() - 1]);
        let mut t = cx.time_s();
        if let Some(period) = self.repeat_period
            && t > last
        {
            t = first + (t - first).rem_euclid(period);
        }
        // Rows with time ≤ t.
        let n = times.partition_point(|&ti| ti <= t);
        let row = |i: usize| &self.table.values[i * nc..(i + 1) * nc];
        match n {
            0 => {
                for (o, &v) in self.outs.iter().zip(row(0)) {
                    cx.set(o, v);
                }
            }
            n if n == times.len() || self.interpolation == Interpolation::Hold => {
                for (o, &v) in self.outs.iter().zip(row(n - 1)) {
                    cx.set(o, v);
                }
            }
            n => {
                let (t0, t1) = (times[n - 1], times[n]);
                let s = (t - t0) / (t1 - t0);
                for ((o, &a), &b) in self.outs.iter().zip(row(n - 1)).zip(row(n)) {
                    cx.set(o, a + (b - a) * s);
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::{Harness, HarnessOptions};

    fn source(dir: &Path, csv: &str, params: &str, rate: u32) -> Result<Harness, String> {
        std::fs::write(dir.join("data.csv"), csv).expect("write csv");
        let params = format!("(file: \"data.csv\", {params})");
        Harness::with::<CsvSource>(&params, HarnessOptions { base_rate_hz: rate, period_ticks: Some(1), dir: dir.to_path_buf(), seed: 0 })
    }

    const CSV: &str =
        "# recorded on the test bench\n t , force [N], label, v\n\n0.0, 1.0, a, 10\n# pause\n0.5, 3.0, b b, 20\n1.0, -1.0, c, 30\n";

    #[test]
    fn plays_columns_with_linear_interpolation_and_holds_after_the_end() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let mut h = source(tmp.path(), CSV, "columns: [\"force [N]\", \"v\"]", 4).expect("builds");
        let (f, v) = (h.output::<f64>("force_N"), h.output::<f64>("v"));
        let mut seen = Vec::new();
        for _ in 0..6 {
            h.step();
            seen.push((h.get(&f), h.get(&v)));
        }
        // t = 0, 0.25, 0.5, 0.75, 1.0, 1.25
        assert_eq!(seen, [(1.0, 10.0), (2.0, 15.0), (3.0, 20.0), (1.0, 25.0), (-1.0, 30.0), (-1.0, 30.0)]);
    }

    #[test]
    fn hold_interpolation_and_repeat() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let mut h = source(tmp.path(), "t,x\n0.25,1\n0.5,2\n0.75,3\n", "interpolation: Hold, extrapolation: Repeat", 8).expect("builds");
        let x = h.output::<f64>("x");
        let mut seen = Vec::new();
        for _ in 0..12 {
            h.step();
            seen.push(h.get(&x));
        }
        // t = 0 .. 1.375 in steps of 1/8. Before the first row: the first row. After the last
        // (0.75 s), t wraps with period 0.5 s: 0.875 → 0.375, 1.0 → 0.5, 1.25 → 0.25.
        assert_eq!(seen, [1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 3.0, 1.0, 2.0, 2.0, 1.0, 1.0]);
    }

    #[test]
    fn all_columns_by_default() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let e = source(tmp.path(), CSV, "", 4).err().expect("label column is not numeric");
        assert!(e.ends_with("data.csv:4: column 3 (\"label\"): expected a number, found \"a\""), "{e}");
        let mut h = source(tmp.path(), "time,a,b\n0,1,2\n", "time_column: \"time\"", 4).expect("builds");
        let (a, b) = (h.output::<f64>("a"), h.output::<f64>("b"));
        h.step();
        assert_eq!((h.get(&a), h.get(&b)), (1.0, 2.0));
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let cases = [
            ("t,x\n0,1\n0.5,abc\n", "", "data.csv:3: column 2 (\"x\"): expected a number, found \"abc\""),
            ("t,x\n0,1\n0.5,inf\n", "", "data.csv:3: column 2 (\"x\"): expected a finite number, found \"inf\""),
            ("t,x\n0,1\n1,2\n1,3\n", "", "data.csv:4: time 1 is not after 1 (line 3); times must increase strictly"),
            ("t,x\n0,1\n1\n", "", "data.csv:3: expected 2 fields like the header, found 1"),
            ("time,x\n0,1\n", "", "data.csv:1: no time column \"t\" in the header (columns: time, x); set time_column"),
            ("t,x\n", "", "data.csv: no data rows after the header"),
            ("t,x\n0,1\n", "columns: [\"y\"]", "columns: "),
            ("t,x,x\n0,1,2\n", "", "data.csv:1: columns 2 and 3 are both named \"x\""),
            ("t,a b,a-b\n0,1,2\n", "", "both become port \"a_b\""),
            ("t,[]\n0,1\n", "", "cannot be made a port name"),
            ("t,x\n0,1\n", "extrapolation: Repeat", "needs at least two rows"),
        ];
        for (csv, params, want) in cases {
            let e = source(tmp.path(), csv, params, 100).err().unwrap_or_else(|| panic!("{csv:?} must fail"));
            assert!(e.contains(want), "{csv:?}: {e}");
            assert!(e.contains("data.csv"), "names the file: {e}");
        }
        let e = Harness::try_new::<CsvSource>("(file: \"/nonexistent/x.csv\")", 100).err().expect("must fail");
        assert!(e.contains("cannot read /nonexistent/x.csv"), "{e}");
        let e = Harness::try_new::<CsvSource>("", 100).err().expect("must fail");
        assert!(e.contains("file"), "{e}");
    }

    #[test]
    fn port_names() {
        assert_eq!(port_name("force [N]").as_deref(), Some("force_N"));
        assert_eq!(port_name("_x").as_deref(), Some("_x"));
        assert_eq!(port_name("2nd").as_deref(), Some("_2nd"));
        assert_eq!(port_name("q.l_knee").as_deref(), Some("q_l_knee"));
        assert_eq!(port_name("°"), None);
    }
}
