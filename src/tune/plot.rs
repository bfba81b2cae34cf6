//! The convergence plot of a tune log: best-so-far and median objective per generation (SVG,
//! its text laid out with the bundled font, `crate::font`).

use anyhow::{Result, anyhow};
use plotters::prelude::*;
use std::path::Path;

/// Writes `path` (SVG): `best` and `median` are `(generation, objective)`; `log_y` plots
/// log10 of the objective.
pub fn convergence(path: &Path, title: &str, ylabel: &str, best: &[(f64, f64)], median: &[(f64, f64)]) -> Result<()> {
    let all: Vec<f64> = best.iter().chain(median).map(|p| p.1).filter(|v| v.is_finite()).collect();
    let log_y = !all.is_empty()
        && all.iter().all(|v| *v > 0.0)
        && all.iter().copied().fold(0.0, f64::max) / all.iter().copied().fold(f64::INFINITY, f64::min) > 100.0;
    let tr = |v: f64| if log_y { v.log10() } else { v };
    let b: Vec<(f64, f64)> = best.iter().filter(|p| p.1.is_finite()).map(|p| (p.0, tr(p.1))).collect();
    let m: Vec<(f64, f64)> = median.iter().filter(|p| p.1.is_finite()).map(|p| (p.0, tr(p.1))).collect();
    let ys: Vec<f64> = b.iter().chain(&m).map(|p| p.1).collect();
    let (mut y0, mut y1) = ys.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, c), &y| (a.min(y), c.max(y)));
    if !y0.is_finite() {
        (y0, y1) = (0.0, 1.0);
    }
    if y1 - y0 < 1e-12 {
        (y0, y1) = (y0 - 0.5, y1 + 0.5);
    }
    let pad = 0.05 * (y1 - y0);
    let x1 = best.iter().map(|p| p.0).fold(1.0, f64::max);
    crate::font::register()?;
    let root = SVGBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let mut chart = ChartBuilder::on(&root)
        .margin(20)
        .caption(title, ("sans-serif", 18))
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..x1 + 0.5, (y0 - pad)..(y1 + pad))
        .map_err(|e| anyhow!("{e}"))?;
    let yl = if log_y { format!("log10 {ylabel}") } else { ylabel.to_string() };
    chart.configure_mesh().x_desc("generation").y_desc(yl).draw().map_err(|e| anyhow!("{e}"))?;
    let blue = RGBColor(31, 119, 180);
    let orange = RGBColor(255, 127, 14);
    chart
        .draw_series(LineSeries::new(b.iter().copied(), blue.stroke_width(2)))
        .map_err(|e| anyhow!("{e}"))?
        .label("best so far")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], blue));
    chart.draw_series(b.iter().map(|&p| Circle::new(p, 3, blue.filled()))).map_err(|e| anyhow!("{e}"))?;
    chart
        .draw_series(LineSeries::new(m.iter().copied(), orange))
        .map_err(|e| anyhow!("{e}"))?
        .label("generation median")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], orange));
    chart.draw_series(m.iter().map(|&p| Circle::new(p, 3, orange.filled()))).map_err(|e| anyhow!("{e}"))?;
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|e| anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}
