//! Learning curves as SVG (plotters' SVG backend: no fonts or system libraries needed).

use std::path::Path;

use plotters::prelude::*;

use crate::stats::Summary;
use crate::{ReportError, Result};

/// One named curve of `(env_steps, return)` points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points, in step order.
    pub points: Vec<(f64, f64)>,
    /// Optional ± band (same length as `points`).
    pub band: Option<Vec<f64>>,
}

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

/// Draws learning curves (`series` of `(env_steps, return)`) into an SVG at `path`.
pub fn curves(path: &Path, title: &str, series: &[Series]) -> Result<()> {
    chart(
        path,
        title,
        ("environment steps", "undiscounted return"),
        series,
    )
}

/// Draws `series` into an SVG at `path`, with axis labels `(x, y)`; the y
/// range covers every point and band, the x range starts at 0.
pub fn chart(path: &Path, title: &str, axes: (&str, &str), series: &[Series]) -> Result<()> {
    let err = |message: String| ReportError::Plot {
        path: path.to_path_buf(),
        message,
    };
    let all: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .collect();
    let x_max = all.iter().map(|p| p.0).fold(1.0, f64::max);
    let (mut y_min, mut y_max) = all
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
    if !y_min.is_finite() {
        (y_min, y_max) = (0.0, 1.0);
    }
    let pad = ((y_max - y_min) * 0.08).max(0.05);
    let root = SVGBackend::new(path, (800, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..x_max, (y_min - pad)..(y_max + pad))
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc(axes.0)
        .y_desc(axes.1)
        .draw()
        .map_err(|e| err(e.to_string()))?;
    for (k, s) in series.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        if let Some(band) = &s.band {
            let upper: Vec<(f64, f64)> = s
                .points
                .iter()
                .zip(band)
                .map(|((x, y), b)| (*x, y + b))
                .collect();
            let lower: Vec<(f64, f64)> = s
                .points
                .iter()
                .zip(band)
                .rev()
                .map(|((x, y), b)| (*x, y - b))
                .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(
                    [upper, lower].concat(),
                    color.mix(0.15),
                )))
                .map_err(|e| err(e.to_string()))?;
        }
        chart
            .draw_series(LineSeries::new(
                s.points.iter().copied(),
                color.stroke_width(2),
            ))
            .map_err(|e| err(e.to_string()))?
            .label(s.label.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(|e| err(e.to_string()))?;
    root.present().map_err(|e| err(e.to_string()))
}

/// The mean curve of several runs (truncated to the shortest) with a ± sd
/// band (the sample standard deviation, n − 1); every run must have its
/// points at the same steps.
pub fn mean_series(label: &str, runs: &[&[(f64, f64)]]) -> Series {
    let len = runs.iter().map(|r| r.len()).min().unwrap_or(0);
    let mut points = Vec::with_capacity(len);
    let mut band = Vec::with_capacity(len);
    for i in 0..len {
        let ys: Vec<f64> = runs.iter().map(|r| r[i].1).collect();
        let s = Summary::of(&ys);
        points.push((runs[0][i].0, s.mean));
        band.push(s.sd);
    }
    Series {
        label: label.to_owned(),
        points,
        band: Some(band),
    }
}

/// A labelled group of runs' learning curves (points `(env_steps, return)`).
pub type CurveGroup<'a> = (&'a str, Vec<&'a [(f64, f64)]>);

/// Writes [`curves`] of the mean (± sd) learning curve of each labelled
/// group of runs.
pub fn mean_curves(path: &Path, title: &str, groups: &[CurveGroup<'_>]) -> Result<()> {
    let series: Vec<Series> = groups
        .iter()
        .map(|(label, runs)| mean_series(label, runs))
        .collect();
    curves(path, title, &series)
}
