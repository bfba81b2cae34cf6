//! `gaitflow plot REC.mcap TOPIC[:FIELD]... -o FIG.svg|FIG.png`: a quick time plot of recorded
//! channels — time on x in seconds, one line per series, a legend, axis labels and a title.
//!
//! A series is named as in `gaitflow echo`: `TOPIC` (`/block/port`) or `TOPIC:FIELD`, where
//! FIELD is a dot-separated path into the message: struct fields by name, vector and array
//! elements by index (`/robot/true_cog_m:2`, `/fsm/state:step.length_x_m`). A selection that is a
//! vector or a struct plots every number in it (a struct's texts are left out), each as its own series named by its full path
//! (`/robot/true_cog_m:0`, `:1`, `:2`), so the legend shows what to type to plot one alone.
//! Booleans plot as 0/1; a `null` (a NaN or infinity in the recording) leaves a gap.
//!
//! Messages are decoded by [`Recording::from_mcap`], the reader of `echo`, `test` and replay.
//! The chart itself is [`crate::sweep::plot::lines`], the line chart of `sweep --plots`.

use crate::sweep::plot::{Series, lines};
use anyhow::{Context, Result, anyhow, bail};
use gaitflow_framework::golden::Recording;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// More series than this in one figure is an error (the legend and colours stop being
/// readable); the message lists the fields to choose from.
pub const MAX_SERIES: usize = 24;

#[derive(clap::Args, Clone, Debug)]
pub struct PlotArgs {
    /// The recording (MCAP), e.g. from `gaitflow run GRAPH --record REC.mcap`.
    pub recording: PathBuf,
    /// What to plot: `TOPIC` or `TOPIC:FIELD` (FIELD dot-separated: names into structs,
    /// indices into vectors, e.g. `/robot/true_cog_m:2`, `/fsm/state:step.length_x_m`). A vector or
    /// struct plots each of its numbers. `gaitflow echo REC.mcap` lists the topics.
    #[arg(required = true, value_name = "TOPIC[:FIELD]")]
    pub series: Vec<String>,
    /// The figure; its format follows the extension: `.svg` or `.png`.
    #[arg(short, long, value_name = "FIG.svg|FIG.png")]
    pub output: PathBuf,
    /// Start of the time window [s].
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    pub t0: Option<f64>,
    /// End of the time window [s].
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    pub t1: Option<f64>,
    /// The title (default: the recording's file name and the window).
    #[arg(long)]
    pub title: Option<String>,
    /// The y-axis label (default: the series' common topic, or `value`).
    #[arg(long)]
    pub ylabel: Option<String>,
    /// Figure size in pixels, `WIDTHxHEIGHT`.
    #[arg(long, default_value = "1000x600", value_parser = parse_size)]
    pub size: (u32, u32),
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("expected WIDTHxHEIGHT in pixels, e.g. 1000x600, found `{s}`");
    let (w, h) = s.split_once('x').ok_or_else(bad)?;
    let (w, h): (u32, u32) = (w.trim().parse().map_err(|_| bad())?, h.trim().parse().map_err(|_| bad())?);
    if !(200..=8000).contains(&w) || !(150..=8000).contains(&h) {
        return Err(format!("figure size {w}x{h} out of range (200..8000 x 150..8000 pixels)"));
    }
    Ok((w, h))
}

/// The figure format, from the output's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Svg,
    Png,
}

impl Format {
    pub fn of(path: &Path) -> Result<Format> {
        match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
            Some("svg") => Ok(Format::Svg),
            Some("png") => Ok(Format::Png),
            Some(e) => bail!("-o {}: cannot write a `.{e}` figure; the format follows the extension: .svg or .png", path.display()),
            None => bail!("-o {}: no extension; the format follows it: .svg or .png", path.display()),
        }
    }
}

/// What a plot shows: its series and the labels around them.
pub struct Figure {
    pub title: String,
    pub ylabel: String,
    pub series: Vec<Series>,
}

/// The value at `path` (`a.b.0`; empty = all) — names into objects, indices into arrays.
fn select<'v>(v: &'v Value, path: &str) -> Option<&'v Value> {
    path.split('.').filter(|s| !s.is_empty()).try_fold(v, |v, k| match v {
        Value::Array(a) => k.parse::<usize>().ok().and_then(|i| a.get(i)),
        Value::Object(o) => o.get(k),
        _ => None,
    })
}

/// The leaf paths under `v` (relative, dot-separated; `""` for `v` itself) with their JSON.
fn leaves<'v>(v: &'v Value, path: &str, out: &mut Vec<(String, &'v Value)>) {
    let sub = |k: &str| if path.is_empty() { k.to_string() } else { format!("{path}.{k}") };
    match v {
        Value::Array(a) => a.iter().enumerate().for_each(|(i, x)| leaves(x, &sub(&i.to_string()), out)),
        Value::Object(o) => o.iter().for_each(|(k, x)| leaves(x, &sub(k), out)),
        leaf => out.push((path.to_string(), leaf)),
    }
}

/// A leaf as a number: numbers, booleans as 0/1; `None` for `null` (a gap).
fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::Bool(b) => Some(f64::from(u8::from(*b))),
        _ => None,
    }
}

/// `FIELD` joined to a leaf path.
fn join(field: &str, leaf: &str) -> String {
    match (field.is_empty(), leaf.is_empty()) {
        (_, true) => field.to_string(),
        (true, false) => leaf.to_string(),
        (false, false) => format!("{field}.{leaf}"),
    }
}

/// "a, b.0, b.1" — at most 40 names, then how many more.
fn list(names: &[String]) -> String {
    let mut s = names.iter().take(40).cloned().collect::<Vec<_>>().join(", ");
    if names.len() > 40 {
        s.push_str(&format!(", … and {} more", names.len() - 40));
    }
    s
}

/// The series `specs` select from `rec` within `[t0, t1]` (each bound optional). `source`
/// names the recording in errors.
pub fn extract(rec: &Recording, source: &Path, specs: &[String], t0: Option<f64>, t1: Option<f64>) -> Result<Vec<Series>> {
    let src = source.display();
    for (name, t) in [("--t0", t0), ("--t1", t1)] {
        if let Some(t) = t
            && !t.is_finite()
        {
            bail!("{name} must be a number of seconds, found {t}");
        }
    }
    if let (Some(a), Some(b)) = (t0, t1)
        && a >= b
    {
        bail!("the window is empty: --t0 {a} is not before --t1 {b}");
    }
    if specs.is_empty() {
        bail!("name at least one series to plot, `TOPIC` or `TOPIC:FIELD` (`gaitflow echo {src}` lists the topics)");
    }
    let in_window = |t: f64| t0.is_none_or(|a| t >= a - 1e-12) && t1.is_none_or(|b| t <= b + 1e-12);
    let mut out: Vec<Series> = Vec::new();
    for spec in specs {
        let (topic, field) = spec.split_once(':').unwrap_or((spec, ""));
        let Some(msgs) = rec.series(topic) else {
            let names: Vec<&str> = rec.channels.keys().map(String::as_str).collect();
            bail!(
                "{src}: no channel `{topic}`{}; the recording has {} channels: {}",
                gaitflow_framework::diag::suggest(topic, names.iter().copied()),
                names.len(),
                names.join(", ")
            );
        };
        let Some((_, first)) = msgs.first() else { bail!("{src}: channel `{topic}` has no messages") };
        let mut all = Vec::new();
        leaves(first, "", &mut all);
        let numeric: Vec<String> = all.iter().filter(|(_, v)| !v.is_string()).map(|(p, _)| p.clone()).collect();
        let Some(sel) = select(first, field) else {
            bail!(
                "{src}: channel `{topic}` has no field `{field}` (fields are dot-separated names and indices, e.g. `{topic}:{}`); its numeric fields: {}",
                numeric.first().map(String::as_str).unwrap_or("0"),
                list(&numeric)
            );
        };
        let mut picked = Vec::new();
        leaves(sel, "", &mut picked);
        // A struct plots its numbers and leaves out its texts; a text selected alone is an error.
        if picked.iter().all(|(_, v)| v.is_string())
            && let Some((leaf, v)) = picked.first()
        {
            let what = join(field, leaf);
            let shown = if what.is_empty() { topic.to_string() } else { format!("{topic}:{what}") };
            bail!(
                "{src}: `{shown}` is not a number (it is the text {v}); the numeric fields of `{topic}`: {}",
                if numeric.is_empty() { "none".to_string() } else { list(&numeric) }
            );
        }
        picked.retain(|(_, v)| !v.is_string());
        if picked.is_empty() {
            bail!("{src}: `{spec}` selects an empty vector or struct; nothing to plot");
        }
        if out.len() + picked.len() > MAX_SERIES {
            bail!(
                "{src}: `{spec}` selects {} numbers, more than the {MAX_SERIES} series one figure shows; pick fields: {}",
                picked.len(),
                list(&picked.iter().map(|(l, _)| format!("{topic}:{}", join(field, l))).collect::<Vec<_>>())
            );
        }
        for (leaf, _) in &picked {
            let path = join(field, leaf);
            let name = if path.is_empty() { topic.to_string() } else { format!("{topic}:{path}") };
            let pts: Vec<(f64, f64)> = msgs
                .iter()
                .filter(|(t, _)| in_window(*t))
                .filter_map(|(t, v)| select(v, &path).and_then(number).filter(|y| y.is_finite()).map(|y| (*t, y)))
                .collect();
            if pts.is_empty() {
                let (a, b) = (msgs[0].0, msgs[msgs.len() - 1].0);
                bail!(
                    "{src}: `{name}` has no numbers in the window {}..{} s (it was recorded from {a:.3} to {b:.3} s)",
                    t0.map_or("start".into(), |t| t.to_string()),
                    t1.map_or("end".into(), |t| t.to_string())
                );
            }
            out.push((name, pts));
        }
    }
    Ok(out)
}

/// Draws `fig` on `root`; `text` = with title, axis labels, tick labels and legend.
pub fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure, text: bool) -> Result<()>
where
    DB::ErrorType: 'static,
{
    crate::font::register()?;
    lines(root, &fig.title, "t [s]", &fig.ylabel, &fig.series, false, text)
}

/// Writes `fig` to `path` in `format`.
pub fn write(path: &Path, format: Format, size: (u32, u32), fig: &Figure) -> Result<()> {
    match format {
        Format::Svg => draw(&SVGBackend::new(path, size).into_drawing_area(), fig, true),
        Format::Png => draw(&BitMapBackend::new(path, size).into_drawing_area(), fig, true),
    }
    .with_context(|| format!("cannot write the figure {}", path.display()))
}

/// Renders `fig` into an RGB buffer (`width × height × 3` bytes), for tests and embedding.
pub fn rgb(size: (u32, u32), fig: &Figure, text: bool) -> Result<Vec<u8>> {
    let mut buf = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        draw(&root, fig, text)?;
    }
    Ok(buf)
}

/// `gaitflow plot`: reads the recording, writes the figure, prints what it drew.
pub fn run(a: &PlotArgs) -> Result<()> {
    let format = Format::of(&a.output)?;
    let bytes = std::fs::read(&a.recording).with_context(|| format!("cannot read recording {}", a.recording.display()))?;
    let rec = Recording::from_mcap(&bytes).map_err(|e| anyhow!("{}: {e}", a.recording.display()))?;
    let series = extract(&rec, &a.recording, &a.series, a.t0, a.t1)?;
    let (t_lo, t_hi) =
        series.iter().flat_map(|s| s.1.iter().map(|p| p.0)).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| (lo.min(t), hi.max(t)));
    let file = a.recording.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
    let title = a.title.clone().unwrap_or_else(|| format!("{file}, t = {t_lo:.3} .. {t_hi:.3} s"));
    let ylabel = a.ylabel.clone().unwrap_or_else(|| {
        let topics: Vec<&str> = series.iter().map(|s| s.0.split_once(':').map_or(s.0.as_str(), |(t, _)| t)).collect();
        match (series.len(), topics.iter().all(|t| *t == topics[0])) {
            (1, _) => series[0].0.clone(),
            (_, true) => topics[0].to_string(),
            _ => "value".to_string(),
        }
    });
    let points: usize = series.iter().map(|s| s.1.len()).sum();
    let n = series.len();
    write(&a.output, format, a.size, &Figure { title, ylabel, series })?;
    println!("wrote {}: {n} series, {points} points, t = {t_lo:.3} .. {t_hi:.3} s", a.output.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn fields_select_names_and_indices_and_expand_to_leaves() {
        let v = json!({"pos": [1.0, 2.0, 3.0], "ok": true, "phase": "Double", "nan": null});
        assert_eq!(select(&v, "pos.2"), Some(&json!(3.0)));
        assert_eq!(select(&v, "pos.3"), None);
        assert_eq!(select(&v, "pos.x"), None);
        let mut l = Vec::new();
        leaves(select(&v, "pos").unwrap(), "", &mut l);
        assert_eq!(l.iter().map(|x| x.0.as_str()).collect::<Vec<_>>(), ["0", "1", "2"]);
        assert_eq!(number(&json!(true)), Some(1.0));
        assert_eq!(number(&Value::Null), None);
        assert_eq!(join("pos", "1"), "pos.1");
        assert_eq!(join("", "1"), "1");
        assert_eq!(join("pos", ""), "pos");
    }

    #[test]
    fn the_format_follows_the_extension() {
        assert_eq!(Format::of(Path::new("a/fig.svg")).unwrap(), Format::Svg);
        assert_eq!(Format::of(Path::new("fig.PNG")).unwrap(), Format::Png);
        let e = Format::of(Path::new("fig.pdf")).unwrap_err().to_string();
        assert!(e.contains("`.pdf`") && e.contains(".svg or .png"), "{e}");
        assert!(Format::of(Path::new("fig")).unwrap_err().to_string().contains("no extension"));
        assert!(parse_size("800x500").is_ok() && parse_size("800").is_err() && parse_size("10x10").is_err());
    }

    /// Dark pixels (every channel below 128) in rows `y0..y1` of an RGB buffer `w` wide.
    fn dark(buf: &[u8], w: u32, y0: u32, y1: u32) -> usize {
        buf[(y0 * w * 3) as usize..(y1 * w * 3) as usize].chunks(3).filter(|p| p.iter().all(|c| *c < 128)).count()
    }

    #[test]
    fn a_png_carries_its_title_labels_and_legend() {
        let fig = Figure {
            title: "rec.mcap, t = 0 .. 1 s".into(),
            ylabel: "/plant/position_m".into(),
            series: vec![
                ("/a:0".into(), (0..100).map(|i| (f64::from(i) * 0.01, f64::from(i).sin())).collect()),
                ("/a:1".into(), (0..100).map(|i| (f64::from(i) * 0.01, f64::from(i).cos())).collect()),
            ],
        };
        let (w, h) = (800, 500);
        let with = rgb((w, h), &fig, true).unwrap();
        let without = rgb((w, h), &fig, false).unwrap();
        // The title band (above the plot area, which starts below the caption) is white
        // without text and has the caption's glyphs with it.
        // Rows 22..46 hold the title's glyphs; without text only the frame's two sides cross them.
        let (t_with, t_without) = (dark(&with, w, 22, 46), dark(&without, w, 22, 46));
        assert!(t_without <= 2 * 24, "no text, yet {t_without} dark pixels in the title band");
        assert!(t_with > t_without + 150, "{t_with} dark pixels in the title band with text, {t_without} without");
        // Over the whole image, tick labels, axis labels and the legend outweigh the frame
        // that the text-less chart draws further out (measured: 2926 dark pixels with text,
        // 2445 without).
        let (all_with, all_without) = (dark(&with, w, 0, h), dark(&without, w, 0, h));
        assert!(all_with > all_without + 250, "{all_with} dark pixels with text, {all_without} without");
    }
}
