//! CsvSink: records its inputs to a CSV file — one row `t,<columns>` per step.
//!
//! Rows are buffered in memory (`capacity_rows` rows are reserved when the graph is built, so
//! a run that fits never allocates in `step()`; a longer run grows the buffer, which
//! allocates now and then) and the file is written in `finish()`, after the last tick. A
//! write error is a fault naming the path. Numbers are written in Rust's shortest
//! round-trip form (`0.001`, `1e-7`, `NaN`, `inf`), so a [`CsvSource`](super::CsvSource)
//! reading the file back gets bit-identical values (it rejects NaN and inf).
//!
//! Ports: one input per entry of `columns` (f64, required), named like the column.
//! Params: `file` — path, relative to the graph file (required); `columns` — input/column
//! names, identifiers (required, at least one); `time_column` — header of the time column
//! (default `"t"`), logical time in s; `capacity_rows` — rows to reserve (default 100000).

use crate::prelude::*;
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CsvSinkParams {
    /// Output file, relative to the graph file's folder.
    pub file: String,
    /// Names of the inputs, which are also the column headers.
    pub columns: Vec<String>,
    /// Header of the time column.
    pub time_column: String,
    /// Rows to reserve up front.
    pub capacity_rows: usize,
}

impl Default for CsvSinkParams {
    fn default() -> Self {
        CsvSinkParams { file: String::new(), columns: Vec::new(), time_column: "t".into(), capacity_rows: 100_000 }
    }
}

pub struct CsvSink {
    path: PathBuf,
    header: String,
    inputs: Vec<In<f64>>,
    /// Row-major: time, then one value per input.
    rows: Vec<f64>,
}

impl BlockKind for CsvSink {
    const KIND: &'static str = "CsvSink";
    const SOURCE: &'static str = include_str!("csv_sink.rs");
    type Params = CsvSinkParams;

    fn build(p: CsvSinkParams, b: &mut Build<'_>) -> Result<Self, String> {
        if p.file.is_empty() {
            return Err("file must name the CSV file to write, found \"\"".into());
        }
        if p.columns.is_empty() {
            return Err("columns must name at least one input, found []".into());
        }
        if p.time_column.is_empty() || p.time_column.contains(',') {
            return Err(format!("time_column must be a non-empty name without commas, found {:?}", p.time_column));
        }
        for (i, c) in p.columns.iter().enumerate() {
            if !crate::text::valid_ident(c) {
                return Err(format!("columns[{i}] must be an identifier ([A-Za-z_][A-Za-z0-9_]*), found {c:?}"));
            }
            if *c == p.time_column || p.columns[..i].contains(c) {
                return Err(format!("columns[{i}]: {c:?} is used twice (as a column or as time_column)"));
            }
        }
        let width = p.columns.len() + 1;
        let mut rows = Vec::new();
        p.capacity_rows
            .checked_mul(width)
            .ok_or_else(|| "overflow".to_string())
            .and_then(|n| rows.try_reserve_exact(n).map_err(|e| e.to_string()))
            .map_err(|e| format!("capacity_rows = {} cannot be reserved ({e})", p.capacity_rows))?;
        let path = b.path(&p.file);
        let header = std::iter::once(p.time_column.as_str()).chain(p.columns.iter().map(String::as_str)).collect::<Vec<_>>().join(",");
        let inputs = p.columns.iter().map(|c| b.input(c, &format!("column {c:?} of {}", path.display()))).collect();
        Ok(CsvSink { path, header, inputs, rows })
    }
}

impl Block for CsvSink {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        self.rows.push(cx.time_s());
        for u in &self.inputs {
            self.rows.push(*cx.get(u));
        }
        Ok(())
    }

    fn reset(&mut self) {
        self.rows.clear();
    }

    fn finish(&mut self) -> Result<(), Fault> {
        let fault = |e: std::io::Error| Fault::new(format!("CsvSink: cannot write {}: {e}", self.path.display()));
        let file = std::fs::File::create(&self.path).map_err(fault)?;
        let mut w = std::io::BufWriter::new(file);
        writeln!(w, "{}", self.header).map_err(fault)?;
        for row in self.rows.chunks_exact(self.inputs.len() + 1) {
            for (i, v) in row.iter().enumerate() {
                let sep = if i == 0 { "" } else { "," };
                write!(w, "{sep}{v:?}").map_err(fault)?;
            }
            writeln!(w).map_err(fault)?;
        }
        w.flush().map_err(fault)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::CsvSource;
    use crate::blocks::testing::{Harness, HarnessOptions};

    fn opts(dir: &std::path::Path, rate: u32) -> HarnessOptions {
        HarnessOptions { base_rate_hz: rate, period_ticks: Some(1), dir: dir.to_path_buf(), seed: 0 }
    }

    #[test]
    fn writes_header_and_rows() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let mut h = Harness::with::<CsvSink>("(file: \"out.csv\", columns: [\"a\", \"b\"])", opts(tmp.path(), 1000)).expect("builds");
        let (a, b) = (h.input::<f64>("a"), h.input::<f64>("b"));
        for k in 0..3 {
            h.set(&a, k as f64 * 0.5);
            h.set(&b, -1e-7);
            h.step();
        }
        h.finish().expect("writes");
        let text = std::fs::read_to_string(tmp.path().join("out.csv")).expect("file");
        assert_eq!(text, "t,a,b\n0.0,0.0,-1e-7\n0.001,0.5,-1e-7\n0.002,1.0,-1e-7\n");
    }

    #[test]
    fn round_trips_through_csv_source_bit_exactly() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let value = |k: usize| ((k as f64) * 0.37).sin() / 3.0 + 1e-9 * k as f64;
        let mut sink =
            Harness::with::<CsvSink>("(file: \"log.csv\", columns: [\"x\"], capacity_rows: 10)", opts(tmp.path(), 500)).expect("builds");
        let x = sink.input::<f64>("x");
        for k in 0..200 {
            sink.set(&x, value(k));
            sink.step();
        }
        sink.finish().expect("writes");
        for interp in ["Hold", "Linear"] {
            let mut src =
                Harness::with::<CsvSource>(&format!("(file: \"log.csv\", interpolation: {interp})"), opts(tmp.path(), 500)).expect("reads");
            let y = src.output::<f64>("x");
            for k in 0..200 {
                src.step();
                assert_eq!(src.get(&y).to_bits(), value(k).to_bits(), "{interp}, k={k}");
            }
        }
    }

    #[test]
    fn reset_discards_rows() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let mut h =
            Harness::with::<CsvSink>("(file: \"out.csv\", columns: [\"a\"], time_column: \"time\")", opts(tmp.path(), 10)).expect("builds");
        h.step_n(5);
        h.reset();
        h.step();
        h.finish().expect("writes");
        assert_eq!(std::fs::read_to_string(tmp.path().join("out.csv")).expect("file"), "time,a\n0.0,0.0\n");
    }

    #[test]
    fn write_error_is_a_fault_naming_the_path() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let mut h = Harness::with::<CsvSink>("(file: \"no/such/dir/out.csv\", columns: [\"a\"])", opts(tmp.path(), 10)).expect("builds");
        h.step();
        let e = h.finish().expect_err("must fail");
        assert!(e.0.contains("no/such/dir/out.csv"), "{e}");
    }

    #[test]
    fn rejects_bad_params() {
        let tmp = tempfile::tempdir().expect("tempdir");
        for (p, want) in [
            ("(columns: [\"a\"])", "file"),
            ("(file: \"x.csv\")", "columns"),
            ("(file: \"x.csv\", columns: [\"a b\"])", "columns[0]"),
            ("(file: \"x.csv\", columns: [\"a\", \"t\"])", "columns[1]"),
            ("(file: \"x.csv\", columns: [\"a\"], capacity_rows: 18446744073709551615)", "capacity_rows"),
        ] {
            let e = Harness::with::<CsvSink>(p, opts(tmp.path(), 10)).err().unwrap_or_else(|| panic!("{p} must fail"));
            assert!(e.contains(want), "{p}: {e}");
        }
    }
}
