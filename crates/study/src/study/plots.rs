//! The study figures, as SVG (plotters, no font files: the text is laid out approximately and
//! rendered by the SVG viewer): RMSE bars (the paper's Figure 4), error panels with their ±3σ
//! envelope (Figures 5–7), the trajectory map and the per-outage drift.

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use scenarios::error::ScenarioError;
use std::ops::Range;
use std::path::Path;

/// Most points drawn per line (longer series are decimated).
pub const MAX_POINTS_PER_LINE: usize = 5000;

const FONT: &str = "sans-serif";

/// Series colours (colour-blind friendly, Okabe–Ito).
pub const COLOURS: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(230, 159, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(213, 94, 0),
    RGBColor(240, 228, 66),
    RGBColor(0, 0, 0),
];

fn colour(i: usize) -> RGBColor {
    COLOURS[i % COLOURS.len()]
}

fn draw_err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> ScenarioError + '_ {
    move |e| ScenarioError::Io { file: path.to_path_buf(), message: format!("cannot draw the figure: {e}") }
}

/// The legend box every figure uses: white, framed, at `pos`, labels in `font_size`.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    pos: SeriesLabelPosition,
    font_size: u32,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, font_size))
        .draw()
}

fn create_parent(path: &Path) -> Result<(), ScenarioError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| ScenarioError::Io {
            file: dir.to_path_buf(),
            message: format!("cannot create the figure directory: {e}"),
        })?;
    }
    Ok(())
}

/// Indices `0..n` decimated to at most [`MAX_POINTS_PER_LINE`].
fn plot_indices(n: usize) -> Vec<usize> {
    let all: Vec<usize> = (0..n).collect();
    super::series::decimate(&all, MAX_POINTS_PER_LINE)
}

/// Contiguous runs of finite points (a line is broken where a value is missing).
fn finite_runs(points: impl Iterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for (x, y) in points {
        if x.is_finite() && y.is_finite() {
            cur.push((x, y));
        } else if !cur.is_empty() {
            runs.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}

/// `[lo, hi]` of the finite values, widened when empty or flat.
fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !(lo.is_finite() && hi.is_finite()) {
        (0.0, 1.0)
    } else if hi - lo < 1e-9 {
        (lo - 0.5, hi + 0.5)
    } else {
        (lo, hi)
    }
}

/// The `q` quantile (0–1) of the finite values.
fn quantile(values: impl Iterator<Item = f64>, q: f64) -> Option<f64> {
    let mut v: Vec<f64> = values.filter(|v| v.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
    v.get(i).copied()
}

// ---------------------------------------------------------------------------------------------
// Figure 4: grouped RMSE bars.

/// One group of bars: the RMSE N, E, D and horizontal (m) of one solution.
#[derive(Debug, Clone, PartialEq)]
pub struct BarGroup {
    /// Solution label (under the group).
    pub label: String,
    /// RMSE north, east, down, horizontal (m); NaN: no bar.
    pub values: [f64; 4],
}

/// Names of the four bars of a group.
pub const BAR_NAMES: [&str; 4] = ["North", "East", "Down", "Horizontal"];

/// An x axis of `n` groups: group `i` spans `[i, i + 1)`, with key points at the centres.
struct GroupAxis {
    n: usize,
}

impl Ranged for GroupAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let w = f64::from(limit.1 - limit.0);
        limit.0 + (w * value / self.n.max(1) as f64).round() as i32
    }

    fn key_points<H: KeyPointHint>(&self, _hint: H) -> Vec<f64> {
        (0..self.n).map(|i| i as f64 + 0.5).collect()
    }

    fn range(&self) -> Range<f64> {
        0.0..self.n as f64
    }
}

/// Grouped bars of the RMSE N, E, D and horizontal per solution (the paper's Figure 4).
pub fn plot_rmse_bars(path: &Path, title: &str, groups: &[BarGroup]) -> Result<(), ScenarioError> {
    create_parent(path)?;
    let e = draw_err(path);
    let width = (220 * groups.len() as u32).clamp(900, 2400);
    let root = SVGBackend::new(path, (width, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let y_top = groups.iter().flat_map(|g| g.values).filter(|v| v.is_finite()).fold(0.0, f64::max);
    let y_top = if y_top > 0.0 { y_top * 1.18 } else { 1.0 };
    let labels: Vec<String> = groups.iter().map(|g| g.label.clone()).collect();
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(GroupAxis { n: groups.len().max(1) }, 0.0..y_top)
        .map_err(&e)?;
    let fmt = |v: &f64| labels.get(v.floor().max(0.0) as usize).cloned().unwrap_or_default();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_label_formatter(&fmt)
        .x_label_style((FONT, 14))
        .y_desc("RMSE (m)")
        .y_label_formatter(&|v| format!("{v:.2}"))
        .draw()
        .map_err(&e)?;
    let bar_w = 0.8 / BAR_NAMES.len() as f64;
    for (k, name) in BAR_NAMES.iter().enumerate() {
        let c = colour(k);
        let bars = groups.iter().enumerate().filter(|(_, g)| g.values[k].is_finite()).map(move |(i, g)| {
            let x0 = i as f64 + 0.1 + k as f64 * bar_w;
            Rectangle::new([(x0, 0.0), (x0 + bar_w * 0.92, g.values[k].max(0.0))], c.filled())
        });
        chart
            .draw_series(bars)
            .map_err(&e)?
            .label(*name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], c.filled()));
        let value_style = TextStyle::from((FONT, 11).into_font()).pos(Pos::new(HPos::Center, VPos::Bottom));
        let texts = groups.iter().enumerate().filter(|(_, g)| g.values[k].is_finite()).map(|(i, g)| {
            let x = i as f64 + 0.1 + (k as f64 + 0.46) * bar_w;
            Text::new(format!("{:.2}", g.values[k]), (x, g.values[k].max(0.0)), value_style.clone())
        });
        chart.draw_series(texts).map_err(&e)?;
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 14).map_err(&e)?;
    root.present().map_err(&e)?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Figures 5–7: error panels with the ±3σ envelope.

/// Three stacked panels of error vs time with the ±3σ envelope.
#[derive(Debug, Clone, Copy)]
pub struct ErrorFigure<'a> {
    /// Figure title.
    pub title: &'a str,
    /// Unit of the errors, e.g. "m", "m/s", "deg".
    pub unit: &'a str,
    /// Component names, e.g. North, East, Down.
    pub components: [&'a str; 3],
    /// Label of the time axis, e.g. "time since 152143.1 s GPS (s)".
    pub time_label: &'a str,
    /// Time of each epoch (s).
    pub t_s: &'a [f64],
    /// Errors per component (NaN: missing).
    pub err: &'a [Vec<f64>; 3],
    /// 1σ per component (NaN: missing); the envelope is ±3σ.
    pub sigma: &'a [Vec<f64>; 3],
}

/// Draws an [`ErrorFigure`] (the paper's Figures 5–7).
pub fn plot_errors(path: &Path, fig: &ErrorFigure<'_>) -> Result<(), ScenarioError> {
    create_parent(path)?;
    let e = draw_err(path);
    let root = SVGBackend::new(path, (1100, 960)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let root = root.titled(fig.title, (FONT, 22)).map_err(&e)?;
    let panels = root.split_evenly((3, 1));
    let n = fig.t_s.len();
    let idx = plot_indices(n);
    let (x0, x1) = span(fig.t_s.iter().copied());
    for (k, area) in panels.iter().enumerate() {
        let err = fig.err[k].as_slice();
        let sig = fig.sigma[k].as_slice();
        let at = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(f64::NAN);
        // The y range: the errors, and the 3σ without its early transients (99th percentile).
        let e_max = err.iter().filter(|v| v.is_finite()).fold(0.0_f64, |m, v| m.max(v.abs()));
        let s_max = quantile(sig.iter().map(|s| 3.0 * s), 0.99).unwrap_or(0.0);
        let mut y = e_max.max(s_max) * 1.1;
        if !(y.is_finite() && y > 0.0) {
            y = 1.0;
        }
        let clamp = |v: f64| v.clamp(-y, y);
        let mut chart = ChartBuilder::on(area)
            .margin(10)
            .x_label_area_size(if k == 2 { 40 } else { 25 })
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, -y..y)
            .map_err(&e)?;
        let mut mesh = chart.configure_mesh();
        mesh.y_desc(format!("{} ({})", fig.components[k], fig.unit)).label_style((FONT, 13));
        if k == 2 {
            mesh.x_desc(fig.time_label);
        }
        mesh.draw().map_err(&e)?;
        let env = RGBColor(0, 114, 178);
        let point = |i: usize, s: f64| (at(fig.t_s, i), s * 3.0 * at(sig, i));
        for run in finite_runs(idx.iter().map(|&i| point(i, 1.0))) {
            let mut poly: Vec<(f64, f64)> = run.iter().map(|&(x, s)| (x, clamp(s))).collect();
            poly.extend(run.iter().rev().map(|&(x, s)| (x, clamp(-s))));
            chart.draw_series(std::iter::once(Polygon::new(poly, env.mix(0.15).filled()))).map_err(&e)?;
        }
        for (s, first) in [(1.0, true), (-1.0, false)] {
            for (r, run) in finite_runs(idx.iter().map(|&i| point(i, s))).into_iter().enumerate() {
                let line = run.into_iter().map(|(x, v)| (x, clamp(v)));
                let ann = chart.draw_series(LineSeries::new(line, env.stroke_width(1))).map_err(&e)?;
                if first && r == 0 {
                    ann.label("±3σ").legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], env.stroke_width(2))
                    });
                }
            }
        }
        let red = RGBColor(213, 94, 0);
        let runs = finite_runs(idx.iter().map(|&i| (at(fig.t_s, i), at(err, i))));
        for (r, run) in runs.into_iter().enumerate() {
            let line = run.into_iter().map(|(x, v)| (x, clamp(v)));
            let ann = chart.draw_series(LineSeries::new(line, red.stroke_width(1))).map_err(&e)?;
            if r == 0 {
                ann.label(format!("{} error", fig.components[k]))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], red.stroke_width(2)));
            }
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 13).map_err(&e)?;
    }
    root.present().map_err(&e)?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Trajectory map.

/// Tracks in local east/north metres.
#[derive(Debug, Clone, Copy)]
pub struct TrajectoryFigure<'a> {
    /// Figure title.
    pub title: &'a str,
    /// The reference track (east, north) (m).
    pub reference: &'a [(f64, f64)],
    /// The GNSS fixes (east, north) (m).
    pub gnss: &'a [(f64, f64)],
    /// The solution track (east, north) (m).
    pub solution: &'a [(f64, f64)],
    /// Legend of the solution track.
    pub solution_label: &'a str,
    /// Pieces of a solution inside the GNSS outages (east, north) (m), drawn over the rest.
    pub outage_tracks: &'a [Vec<(f64, f64)>],
    /// Legend of the outage pieces.
    pub outage_label: &'a str,
}

/// Draws the trajectory map with equal east and north scales.
pub fn plot_trajectory(path: &Path, fig: &TrajectoryFigure<'_>) -> Result<(), ScenarioError> {
    create_parent(path)?;
    let e = draw_err(path);
    let (w, h) = (1000_u32, 1000_u32);
    let root = SVGBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let all = || {
        fig.reference
            .iter()
            .chain(fig.gnss)
            .chain(fig.solution)
            .chain(fig.outage_tracks.iter().flatten())
            .copied()
    };
    let (mut xa, mut xb) = span(all().map(|p| p.0));
    let (mut ya, mut yb) = span(all().map(|p| p.1));
    // Equal scales: widen the narrower span to the plot area's aspect (approximate area).
    let (pw, ph) = (f64::from(w) - 120.0, f64::from(h) - 140.0);
    let scale = ((xb - xa) / pw).max((yb - ya) / ph) * 1.05;
    let (cx, cy) = ((xa + xb) / 2.0, (ya + yb) / 2.0);
    (xa, xb) = (cx - scale * pw / 2.0, cx + scale * pw / 2.0);
    (ya, yb) = (cy - scale * ph / 2.0, cy + scale * ph / 2.0);
    let mut chart = ChartBuilder::on(&root)
        .caption(fig.title, (FONT, 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(75)
        .build_cartesian_2d(xa..xb, ya..yb)
        .map_err(&e)?;
    chart
        .configure_mesh()
        .x_desc("east (m)")
        .y_desc("north (m)")
        .label_style((FONT, 13))
        .draw()
        .map_err(&e)?;
    let grey = RGBColor(90, 90, 90);
    let gnss_c = RGBColor(0, 114, 178);
    let sol_c = RGBColor(213, 94, 0);
    let out_c = RGBColor(0, 158, 115);
    chart
        .draw_series(LineSeries::new(
            super::series::decimate(fig.reference, MAX_POINTS_PER_LINE),
            grey.stroke_width(2),
        ))
        .map_err(&e)?
        .label("reference")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(2)));
    let g = super::series::decimate(fig.gnss, MAX_POINTS_PER_LINE);
    chart
        .draw_series(g.into_iter().map(|p| Circle::new(p, 2, gnss_c.mix(0.6).filled())))
        .map_err(&e)?
        .label("GNSS fixes")
        .legend(move |(x, y)| Circle::new((x + 10, y), 3, gnss_c.filled()));
    chart
        .draw_series(LineSeries::new(
            super::series::decimate(fig.solution, MAX_POINTS_PER_LINE),
            sol_c.stroke_width(1),
        ))
        .map_err(&e)?
        .label(fig.solution_label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], sol_c.stroke_width(2)));
    for (k, track) in fig.outage_tracks.iter().enumerate() {
        let ann = chart
            .draw_series(LineSeries::new(
                super::series::decimate(track, MAX_POINTS_PER_LINE),
                out_c.stroke_width(3),
            ))
            .map_err(&e)?;
        if k == 0 {
            ann.label(fig.outage_label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], out_c.stroke_width(3)));
        }
    }
    if let Some(&p) = fig.reference.first() {
        chart
            .draw_series(std::iter::once(Cross::new(p, 6, BLACK.stroke_width(2))))
            .map_err(&e)?
            .label("start")
            .legend(|(x, y)| Cross::new((x + 10, y), 5, BLACK.stroke_width(2)));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 14).map_err(&e)?;
    root.present().map_err(&e)?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Per-outage drift.

/// The per-outage maximum drift of one solution.
#[derive(Debug, Clone, PartialEq)]
pub struct DriftSeries {
    /// Solution label.
    pub label: String,
    /// (outage start since the common time origin (s), largest horizontal drift (m)).
    pub points: Vec<(f64, f64)>,
}

/// The drift series of several solutions, `(label, start time (s), outages)` each, against one
/// time origin: the earliest start of them all, so that one outage sits at one x whatever
/// each solution's own start (a solution starting 300 s later is not shifted 300 s left).
/// Returns the origin (s) and the series with at least one outage.
pub fn drift_series(runs: &[(&str, f64, &[scenarios::outages::OutageDrift])]) -> (f64, Vec<DriftSeries>) {
    let t0 = runs.iter().map(|r| r.1).filter(|t| t.is_finite()).fold(f64::INFINITY, f64::min);
    let t0 = if t0.is_finite() { t0 } else { 0.0 };
    let series = runs
        .iter()
        .filter(|r| !r.2.is_empty())
        .map(|(label, _, o)| DriftSeries {
            label: label.to_string(),
            points: o.iter().map(|d| (d.start_s - t0, d.max_horizontal_m)).collect(),
        })
        .collect();
    (t0, series)
}

/// The largest horizontal drift inside each outage, per solution, the outages placed by their
/// start since `t0_s` (one origin for all the series, [`drift_series`]).
pub fn plot_outage_drift(
    path: &Path,
    title: &str,
    t0_s: f64,
    series: &[DriftSeries],
) -> Result<(), ScenarioError> {
    create_parent(path)?;
    let e = draw_err(path);
    let root = SVGBackend::new(path, (1000, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let pts = || series.iter().flat_map(|s| s.points.iter().copied());
    let (mut xa, mut xb) = span(pts().map(|p| p.0));
    let pad = (xb - xa) * 0.05;
    (xa, xb) = (xa - pad, xb + pad);
    let (_, yb) = span(pts().map(|p| p.1).chain(std::iter::once(0.0)));
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(xa..xb, 0.0..yb * 1.1)
        .map_err(&e)?;
    chart
        .configure_mesh()
        .x_desc(format!("outage start, since t = {t0_s:.1} s (the earliest solution start)"))
        .y_desc("largest horizontal drift (m)")
        .label_style((FONT, 13))
        .draw()
        .map_err(&e)?;
    for (k, s) in series.iter().enumerate() {
        let c = colour(k);
        chart
            .draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(2)))
            .map_err(&e)?
            .label(s.label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        chart.draw_series(s.points.iter().map(|&p| Circle::new(p, 4, c.filled()))).map_err(&e)?;
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 14).map_err(&e)?;
    root.present().map_err(&e)?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Adaptive noise scales.

/// The adapted noise scales of one run (issue 17): one panel per adapted measurement (its R
/// scale per component) and one for `imu_model.adaptive_q` (its Q scale per block), against
/// time on a log₁₀ axis, with the adaptation's bounds dashed and the gate's rejections marked.
#[derive(Debug, Clone, Copy)]
pub struct ScaleFigure<'a> {
    /// Figure title.
    pub title: &'a str,
    /// Label of the time axis, e.g. "time since 152143.1 s GPS (s)".
    pub time_label: &'a str,
    /// The time origin subtracted from every epoch (s).
    pub t0_s: f64,
    /// The panels, top to bottom.
    pub panels: &'a [super::scales::ScalePanel],
}

/// Draws a [`ScaleFigure`] (nothing to draw is an error: the caller skips runs without
/// adaptation).
pub fn plot_adaptive_scales(path: &Path, fig: &ScaleFigure<'_>) -> Result<(), ScenarioError> {
    if fig.panels.is_empty() {
        return Err(ScenarioError::Io {
            file: path.to_path_buf(),
            message: "no adapted scale to draw".into(),
        });
    }
    create_parent(path)?;
    let e = draw_err(path);
    let n = fig.panels.len();
    let height = (320 * n as u32 + 60).min(3000);
    let root = SVGBackend::new(path, (1100, height)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let root = root.titled(fig.title, (FONT, 22)).map_err(&e)?;
    let areas = root.split_evenly((n, 1));
    let points = |p: &super::scales::ScalePanel| {
        p.tracks.iter().flat_map(|t| t.points.iter().map(|&(t, s)| (t - fig.t0_s, s))).collect::<Vec<_>>()
    };
    let all: Vec<(f64, f64)> = fig.panels.iter().flat_map(points).collect();
    let (x0, x1) = span(all.iter().map(|p| p.0));
    for (k, (panel, area)) in fig.panels.iter().zip(&areas).enumerate() {
        // The y range (log): the scales and the bounds, one decade padded at each end.
        let ys = panel
            .tracks
            .iter()
            .flat_map(|t| t.points.iter().map(|p| p.1))
            .chain(panel.bounds.into_iter().flatten())
            .filter(|v| v.is_finite() && *v > 0.0);
        let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        let (lo, hi) = if lo.is_finite() { (lo / 2.0, hi * 2.0) } else { (0.1, 10.0) };
        let mut chart = ChartBuilder::on(area)
            .margin(10)
            .x_label_area_size(if k + 1 == n { 40 } else { 25 })
            .y_label_area_size(80)
            .caption(
                if panel.is_process_noise() {
                    format!("{}: Q scale per block", panel.measurement)
                } else {
                    format!("{}: R scale per component", panel.measurement)
                },
                (FONT, 15),
            )
            .build_cartesian_2d(x0..x1, (lo..hi).log_scale())
            .map_err(&e)?;
        let mut mesh = chart.configure_mesh();
        mesh.y_desc("scale (× nominal)").y_label_formatter(&|v| format!("{v:.3}")).label_style((FONT, 13));
        if k + 1 == n {
            mesh.x_desc(fig.time_label);
        }
        mesh.draw().map_err(&e)?;
        if let Some([b_lo, b_hi]) = panel.bounds {
            let grey = RGBColor(90, 90, 90);
            for (b, first) in [(b_lo, true), (b_hi, false)] {
                let ann = chart
                    .draw_series(DashedLineSeries::new([(x0, b), (x1, b)], 6, 4, grey.stroke_width(1)))
                    .map_err(&e)?;
                if first {
                    ann.label("bounds").legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(1))
                    });
                }
            }
        }
        for (c, track) in panel.tracks.iter().enumerate() {
            let col = colour(c);
            let pts: Vec<(f64, f64)> = track.points.iter().map(|&(t, s)| (t - fig.t0_s, s)).collect();
            let label = if panel.is_process_noise() {
                track.component.clone()
            } else {
                format!("component {}", track.component)
            };
            chart
                .draw_series(LineSeries::new(
                    super::series::decimate(&pts, MAX_POINTS_PER_LINE).into_iter().filter(|p| p.1 > 0.0),
                    col.stroke_width(1),
                ))
                .map_err(&e)?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        }
        // The gate's rejections, once per epoch, on the panel's floor.
        let mut rejected: Vec<f64> =
            panel.tracks.iter().flat_map(|t| t.rejected_t_s.iter().copied()).collect();
        rejected.sort_by(f64::total_cmp);
        rejected.dedup();
        if !rejected.is_empty() {
            let red = RGBColor(213, 94, 0);
            let y = lo * 1.25;
            let marks = super::series::decimate(&rejected, MAX_POINTS_PER_LINE);
            chart
                .draw_series(marks.into_iter().map(|t| Cross::new((t - fig.t0_s, y), 3, red.stroke_width(1))))
                .map_err(&e)?
                .label(format!("rejected by the gate ({})", rejected.len()))
                .legend(move |(x, y)| Cross::new((x + 10, y), 3, red.stroke_width(1)));
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 12).map_err(&e)?;
    }
    root.present().map_err(&e)?;
    Ok(())
}
