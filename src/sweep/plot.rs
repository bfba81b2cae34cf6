//! Plots of a sweep with plotters, each as SVG and PNG, both with their titles, axis labels and
//! legends (drawn with the font bundled in the binary, `crate::font`).
//!
//! - `survival.{svg,png}`: survival fraction vs push impulse per variant (grid or bisection rows).
//! - `traces.{svg,png}`: the trace wire (default the true inclination φx, φy) of the runs chosen
//!   in `plots.trace_runs`.
//! - `feet_run<N>.{svg,png}`: top view of the ideal and modified foot paths of the runs in
//!   `plots.footstep_runs` (Fig. 7.8/7.20).
//! - `rmse_<metric>.{svg,png}`: RMSE bars per scenario (first axis) and variant (Fig. 5.12).
//! - `verdicts.{svg,png}`: a map of the first axis (x) against the second (y): per cell a
//!   disc coloured by the fraction of its runs (over every other axis, variant and seed) that
//!   did not fall — green all walked, red all fell, orange some of each — with `k/n` beside it.
//!   Drawn when the sweep has two axes and the `Fell` metric (e.g. the walking envelope,
//!   `graphs/sweeps/envelope.ron`); with a third axis also `verdicts_<level>.{svg,png}`, the
//!   map of the runs at each of its levels.

use super::csv::Table;
use super::run::Outcome;
use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// A named series of points.
pub type Series = (String, Vec<(f64, f64)>);

fn bounds(series: &[Series]) -> (f64, f64, f64, f64) {
    let pts = series.iter().flat_map(|s| s.1.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        return (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |a: f64, b: f64| if b - a < 1e-12 { (a - 0.5, b + 0.5) } else { (a - 0.05 * (b - a), b + 0.05 * (b - a)) };
    let (x0, x1) = pad(x0, x1);
    let (y0, y1) = pad(y0, y1);
    (x0, x1, y0, y1)
}

/// Line (and marker) chart of `series` on any backend; `text` = draw the title, axis and tick
/// labels and the legend (without it: a frame and a light grid only, which tests compare
/// against to see that the text is there). Also the chart of `gaitflow plot`.
pub(crate) fn lines<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    xl: &str,
    yl: &str,
    series: &[Series],
    markers: bool,
    text: bool,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let (x0, x1, y0, y1) = bounds(series);
    let mut b = ChartBuilder::on(root);
    b.margin(20);
    if text {
        b.caption(title, ("sans-serif", 20)).x_label_area_size(40).y_label_area_size(60);
    }
    let mut chart = b.build_cartesian_2d(x0..x1, y0..y1).map_err(|e| anyhow!("{e}"))?;
    if text {
        chart.configure_mesh().x_desc(xl).y_desc(yl).draw().map_err(|e| anyhow!("{e}"))?;
    } else {
        // Axes and a light grid without labels.
        let grid = RGBColor(220, 220, 220);
        for i in 0..=10 {
            let x = x0 + (x1 - x0) * f64::from(i) / 10.0;
            let y = y0 + (y1 - y0) * f64::from(i) / 10.0;
            chart.draw_series(LineSeries::new([(x, y0), (x, y1)], grid)).map_err(|e| anyhow!("{e}"))?;
            chart.draw_series(LineSeries::new([(x0, y), (x1, y)], grid)).map_err(|e| anyhow!("{e}"))?;
        }
        chart.draw_series(LineSeries::new([(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)], BLACK)).map_err(|e| anyhow!("{e}"))?;
    }
    for (i, (name, pts)) in series.iter().enumerate() {
        let c = COLORS[i % COLORS.len()];
        let s = chart.draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2))).map_err(|e| anyhow!("{e}"))?;
        if text {
            s.label(name.as_str()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        }
        if markers {
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled()))).map_err(|e| anyhow!("{e}"))?;
        }
    }
    if text && !series.is_empty() {
        chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|e| anyhow!("{e}"))?;
    }
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// Grouped bars: `groups` (x categories) × `series` (one bar each).
fn bars<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    yl: &str,
    groups: &[String],
    series: &[(String, Vec<Option<f64>>)],
    text: bool,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let ymax = series.iter().flat_map(|s| s.1.iter().flatten()).copied().fold(0.0f64, f64::max).max(1e-12) * 1.1;
    let n = groups.len().max(1) as f64;
    let mut b = ChartBuilder::on(root);
    b.margin(20);
    if text {
        b.caption(title, ("sans-serif", 20)).x_label_area_size(40).y_label_area_size(70);
    }
    let mut chart = b.build_cartesian_2d(0.0..n, 0.0..ymax).map_err(|e| anyhow!("{e}"))?;
    if text {
        let g = groups.to_vec();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(groups.len() * 2 + 1)
            .x_label_formatter(&move |x: &f64| {
                let i = (*x - 0.5).round();
                if ((*x - 0.5) - i).abs() < 1e-6 && i >= 0.0 { g.get(i as usize).cloned().unwrap_or_default() } else { String::new() }
            })
            .y_desc(yl)
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
    } else {
        chart.draw_series(LineSeries::new([(0.0, 0.0), (n, 0.0)], BLACK)).map_err(|e| anyhow!("{e}"))?;
        chart.draw_series(LineSeries::new([(0.0, 0.0), (0.0, ymax)], BLACK)).map_err(|e| anyhow!("{e}"))?;
    }
    let k = series.len().max(1) as f64;
    let w = 0.8 / k;
    for (j, (name, vals)) in series.iter().enumerate() {
        let c = COLORS[j % COLORS.len()];
        let rects = vals.iter().enumerate().filter_map(|(i, v)| {
            v.map(|v| {
                let x = i as f64 + 0.1 + w * j as f64;
                Rectangle::new([(x, 0.0), (x + w * 0.9, v)], c.filled())
            })
        });
        let s = chart.draw_series(rects).map_err(|e| anyhow!("{e}"))?;
        if text {
            s.label(name.as_str()).legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], c.filled()));
        }
    }
    if text {
        chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|e| anyhow!("{e}"))?;
    }
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

fn both(
    dir: &Path,
    stem: &str,
    draw_svg: impl Fn(&DrawingArea<SVGBackend, Shift>) -> Result<()>,
    draw_png: impl Fn(&DrawingArea<BitMapBackend, Shift>) -> Result<()>,
) -> Result<Vec<PathBuf>> {
    crate::font::register()?;
    let svg = dir.join(format!("{stem}.svg"));
    let png = dir.join(format!("{stem}.png"));
    {
        let root = SVGBackend::new(&svg, (900, 560)).into_drawing_area();
        draw_svg(&root)?;
    }
    {
        let root = BitMapBackend::new(&png, (900, 560)).into_drawing_area();
        draw_png(&root)?;
    }
    Ok(vec![svg, png])
}

/// Survival fraction per (variant, impulse) from run rows with a `push_impulse_ns` column.
pub fn survival_series(t: &Table) -> Vec<Series> {
    let mut out: Vec<Series> = Vec::new();
    let mut acc: Vec<(String, f64, usize, usize)> = Vec::new();
    for r in &t.rows {
        let (Ok(imp), v) = (t.get(r, "push_impulse_ns").parse::<f64>(), t.get(r, "variant")) else { continue };
        let survived = t.get(r, "status") == "ok" && t.get(r, "fell") == "0";
        match acc.iter_mut().find(|a| a.0 == v && a.1 == imp) {
            Some(a) => {
                a.2 += usize::from(survived);
                a.3 += 1;
            }
            None => acc.push((v.to_string(), imp, usize::from(survived), 1)),
        }
    }
    for (v, imp, s, n) in acc {
        let p = (imp, s as f64 / n as f64);
        match out.iter_mut().find(|x| x.0 == v) {
            Some(x) => x.1.push(p),
            None => out.push((v, vec![p])),
        }
    }
    for s in &mut out {
        s.1.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    out
}

/// Names and levels of the two axes and the `(walked, runs)` counts per cell (see
/// [`verdict_grid`]).
pub type VerdictGrid = (String, String, Vec<String>, Vec<String>, Vec<Vec<(usize, usize)>>);

/// The verdict map's data: the first two label columns' names and levels (in first-seen order)
/// and, per cell `[x][y]`, `(runs that did not fall, runs)`; `None` without two label axes or
/// a `fell` column.
pub fn verdict_grid(t: &Table, only: Option<(&str, &str)>) -> Option<VerdictGrid> {
    let seed = t.col("seed")?;
    t.col("fell")?;
    if seed < 4 {
        return None;
    }
    let (xn, yn) = (t.header[2].clone(), t.header[3].clone());
    let (mut xs, mut ys): (Vec<String>, Vec<String>) = (Vec::new(), Vec::new());
    for r in &t.rows {
        let (x, y) = (t.get(r, &xn).to_string(), t.get(r, &yn).to_string());
        if !xs.contains(&x) {
            xs.push(x);
        }
        if !ys.contains(&y) {
            ys.push(y);
        }
    }
    let mut cells = vec![vec![(0, 0); ys.len()]; xs.len()];
    for r in t.rows.iter().filter(|r| only.is_none_or(|(c, v)| t.get(r, c) == v)) {
        let i = xs.iter().position(|x| x == t.get(r, &xn))?;
        let j = ys.iter().position(|y| y == t.get(r, &yn))?;
        let walked = t.get(r, "status") == "ok" && t.get(r, "fell") == "0";
        cells[i][j].0 += usize::from(walked);
        cells[i][j].1 += 1;
    }
    Some((xn, yn, xs, ys, cells))
}

/// The verdict map (module doc).
fn verdict_map<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    (xn, yn, xs, ys, cells): &VerdictGrid,
    title: &str,
    text: bool,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let (nx, ny) = (xs.len().max(1) as f64, ys.len().max(1) as f64);
    let mut b = ChartBuilder::on(root);
    b.margin(20);
    if text {
        b.caption(title, ("sans-serif", 20)).x_label_area_size(60).y_label_area_size(110);
    }
    let mut chart = b.build_cartesian_2d(0.0..nx, 0.0..ny).map_err(|e| anyhow!("{e}"))?;
    if text {
        let (gx, gy) = (xs.clone(), ys.clone());
        let label = |g: &[String], v: f64| {
            let i = (v - 0.5).round();
            if ((v - 0.5) - i).abs() < 1e-6 && i >= 0.0 { g.get(i as usize).cloned().unwrap_or_default() } else { String::new() }
        };
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(xs.len() * 2 + 1)
            .y_labels(ys.len() * 2 + 1)
            .x_label_formatter(&move |v: &f64| label(&gx, *v))
            .y_label_formatter(&move |v: &f64| label(&gy, *v))
            .x_desc(xn.as_str())
            .y_desc(yn.as_str())
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
    }
    for (i, col) in cells.iter().enumerate() {
        for (j, &(k, n)) in col.iter().enumerate() {
            if n == 0 {
                continue;
            }
            let c = if k == n {
                RGBColor(44, 160, 44)
            } else if k == 0 {
                RGBColor(214, 39, 40)
            } else {
                RGBColor(255, 127, 14)
            };
            let at = (i as f64 + 0.5, j as f64 + 0.5);
            chart.draw_series(std::iter::once(Circle::new(at, 12, c.filled()))).map_err(|e| anyhow!("{e}"))?;
            if text {
                let t = Text::new(format!("{k}/{n}"), (at.0 + 0.12, at.1 + 0.12), ("sans-serif", 14));
                chart.draw_series(std::iter::once(t)).map_err(|e| anyhow!("{e}"))?;
            }
        }
    }
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// Writes every plot that the data allow into `dir`; returns the files written.
pub fn write_plots(dir: &Path, t: &Table, outcomes: &[Outcome], trace_wire: &str) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| anyhow!("cannot create plot folder {}: {e}", dir.display()))?;
    let mut files = Vec::new();
    let surv = survival_series(t);
    if !surv.is_empty() {
        let title = "survival vs push impulse";
        files.extend(both(
            dir,
            "survival",
            |r| lines(r, title, "impulse [N s]", "fraction survived", &surv, true, true),
            |r| lines(r, title, "impulse [N s]", "fraction survived", &surv, true, true),
        )?);
    }
    let traces: Vec<Series> = outcomes
        .iter()
        .filter_map(|o| o.trace.as_ref().map(|tr| (o, tr)))
        .flat_map(|(o, tr)| {
            let n = tr.first().map(|x| x.1.len()).unwrap_or(0);
            (0..n).map(move |c| {
                (format!("run {} {} [{c}]", o.index, o.variant), tr.iter().filter_map(|(t, v)| v.get(c).map(|y| (*t, *y))).collect())
            })
        })
        .collect();
    if !traces.is_empty() {
        let title = format!("{trace_wire} of chosen runs");
        files.extend(both(
            dir,
            "traces",
            |r| lines(r, &title, "t [s]", trace_wire, &traces, false, true),
            |r| lines(r, &title, "t [s]", trace_wire, &traces, false, true),
        )?);
    }
    for o in outcomes {
        let Some(f) = &o.feet else { continue };
        let names = ["ideal right", "ideal left", "modified right", "modified left"];
        let series: Vec<Series> = names.iter().zip(f).filter(|(_, p)| !p.is_empty()).map(|(n, p)| (n.to_string(), p.clone())).collect();
        if series.is_empty() {
            continue;
        }
        let title = format!("feet, top view: run {} {}", o.index, o.variant);
        files.extend(both(
            dir,
            &format!("feet_run{}", o.index),
            |r| lines(r, &title, "x [m]", "y [m]", &series, false, true),
            |r| lines(r, &title, "x [m]", "y [m]", &series, false, true),
        )?);
    }
    if let Some(grid) = verdict_grid(t, None) {
        let title = format!("walked (green) / fell (red): {} × {}", grid.0, grid.1);
        files.extend(both(dir, "verdicts", |r| verdict_map(r, &grid, &title, true), |r| verdict_map(r, &grid, &title, true))?);
        // One map per level of a third axis.
        if let (Some(seed), Some(third)) = (t.col("seed"), t.header.get(4)) {
            let mut levels: Vec<String> = Vec::new();
            for r in t.rows.iter().filter(|_| seed > 4) {
                let l = t.get(r, third).to_string();
                if !levels.contains(&l) {
                    levels.push(l);
                }
            }
            for l in &levels {
                let Some(g) = verdict_grid(t, Some((third, l))) else { continue };
                let title = format!("walked (green) / fell (red) at {third} = {l}");
                let stem = format!("verdicts_{}", l.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).collect::<String>());
                files.extend(both(dir, &stem, |r| verdict_map(r, &g, &title, true), |r| verdict_map(r, &g, &title, true))?);
            }
        }
    }
    // RMSE bars: x = first scenario label column, one bar per variant.
    let first_label = t.header.get(2).filter(|h| *h != "seed").cloned();
    for col in t.header.iter().filter(|h| h.contains("_rmse_")) {
        let Some(lc) = &first_label else { break };
        let mut groups: Vec<String> = Vec::new();
        let mut variants: Vec<String> = Vec::new();
        for r in &t.rows {
            let (g, v) = (t.get(r, lc).to_string(), t.get(r, "variant").to_string());
            if !groups.contains(&g) {
                groups.push(g);
            }
            if !variants.contains(&v) {
                variants.push(v);
            }
        }
        let series: Vec<(String, Vec<Option<f64>>)> = variants
            .iter()
            .map(|v| {
                let vals = groups
                    .iter()
                    .map(|g| {
                        let x: Vec<f64> = t
                            .rows
                            .iter()
                            .filter(|r| t.get(r, "variant") == v && t.get(r, lc) == g)
                            .filter_map(|r| t.get(r, col).parse().ok())
                            .collect();
                        (!x.is_empty()).then(|| x.iter().sum::<f64>() / x.len() as f64)
                    })
                    .collect();
                (v.clone(), vals)
            })
            .collect();
        if series.iter().all(|s| s.1.iter().all(Option::is_none)) {
            continue;
        }
        let title = format!("{col} per {lc}");
        files.extend(both(
            dir,
            &format!("rmse_{col}"),
            |r| bars(r, &title, col, &groups, &series, true),
            |r| bars(r, &title, col, &groups, &series, true),
        )?);
    }
    Ok(files)
}
