//! Studies: several solutions (scenarios) compared as the paper's evaluation does (SPEC §6,
//! Figures 4–7), each run with full GNSS and with GNSS outages, into a Markdown report and SVG
//! figures.
//!
//! - [`config`]: the study file ([`StudyConfig`]);
//! - [`series`]: the error series of a solution against its reference;
//! - [`plots`]: the figures (RMSE bars, error panels with ±3σ, trajectory, outage drift,
//!   adapted noise scales);
//! - [`scales`]: the adapted noise scales of a run (its `adaptive_noise.csv`);
//! - [`report`]: the Markdown report;
//! - [`run_study`]: all of it.
//!
//! Outputs in the output directory: `<slug>/full/` and `<slug>/outages/` (the runs' own
//! outputs, `summary.json` included), `study.md`, `rmse_bars.svg`, `errors_position.svg`,
//! `errors_velocity.svg`, `errors_attitude.svg`, `trajectory.svg`, `outage_drift.svg` and, for
//! each solution that adapts its noise (`adaptive:` on a measurement, `imu_model.adaptive_q`),
//! `adaptive_scales_<slug>.svg` (the figures whose data exist).

pub mod config;
pub mod plots;
pub mod report;
pub mod scales;
pub mod series;

#[cfg(test)]
mod tests;

pub use config::{load_study, parse_study, LoadedStudy, StudyConfig, StudySolution};
pub use series::{error_series, ErrorSeries};

use plots::{BarGroup, ErrorFigure, TrajectoryFigure};
use scenarios::error::ScenarioError;
use scenarios::evaluation::{read_nav_solution, read_nav_std, Metrics, NavEpoch};
use scenarios::load::LoadedScenario;
use scenarios::output::{NAV_FILE_NAME, STD_FILE_NAME};
use scenarios::readers::{load_gnss, load_reference};
use scenarios::run::{RunOptions, RunSummary};
use std::path::{Path, PathBuf};

/// The results of one solution.
#[derive(Debug, Clone)]
pub struct StudyRow {
    /// Label from the study file.
    pub label: String,
    /// Output sub-directory name.
    pub slug: String,
    /// The run with full GNSS.
    pub full: RunSummary,
    /// The run with the study's GNSS outages.
    pub outages: RunSummary,
}

/// The names of a study row's two runs, as the table and the exit cause give them.
pub const RUN_VARIANTS: [&str; 2] = ["full GNSS", "GNSS outages"];

impl StudyRow {
    /// The runs of this solution that the integrity monitor cannot trust: (variant, one-line
    /// cause), the variant one of [`RUN_VARIANTS`].
    pub fn untrusted(&self) -> Vec<(&'static str, &str)> {
        [&self.full, &self.outages]
            .into_iter()
            .zip(RUN_VARIANTS)
            .filter_map(|(s, v)| s.integrity.cause.as_deref().map(|c| (v, c)))
            .collect()
    }

    /// `trusted`, or `NOT TRUSTED (<variants>)` naming the untrusted runs.
    pub fn integrity_label(&self) -> String {
        let bad = self.untrusted();
        if bad.is_empty() {
            "trusted".to_string()
        } else {
            format!("NOT TRUSTED ({})", bad.iter().map(|b| b.0).collect::<Vec<_>>().join(", "))
        }
    }
}

/// What a study produced.
#[derive(Debug, Clone)]
pub struct StudyReport {
    /// Study name.
    pub name: String,
    /// One row per solution, in the study's order.
    pub rows: Vec<StudyRow>,
    /// GNSS alone against the reference (from the first solution's full-GNSS run).
    pub gnss_alone: Option<Metrics>,
    /// The Markdown report (`study.md`).
    pub markdown_path: PathBuf,
    /// The figures written.
    pub figures: Vec<PathBuf>,
    /// What was skipped and why.
    pub notes: Vec<String>,
}

impl StudyReport {
    /// One line when some run of the study cannot be trusted (the `navfuse run` exit policy,
    /// applied to the study): how many, and the first one's solution, variant and cause.
    pub fn untrusted_cause(&self) -> Option<String> {
        let bad: Vec<(&str, &str, &str)> = self
            .rows
            .iter()
            .flat_map(|r| r.untrusted().into_iter().map(move |(v, c)| (r.label.as_str(), v, c)))
            .collect();
        let (label, variant, cause) = bad.first()?;
        Some(format!(
            "study: {} of {} runs not trusted; first {label} ({variant}): {cause}",
            bad.len(),
            2 * self.rows.len()
        ))
    }
}

/// The file name of the adapted-noise-scale figure of the solution `slug`.
pub fn scales_figure_name(slug: &str) -> String {
    format!("adaptive_scales_{slug}.svg")
}

/// The label of a solution's smoothed variant in the tables and figures.
pub fn smoothed_label(label: &str) -> String {
    format!("{label} (smoothed)")
}

fn nav_err(e: scenarios::evaluation::NavFileError) -> ScenarioError {
    ScenarioError::Other(e.to_string())
}

/// Runs a study: every solution with full GNSS (`out_dir/<slug>/full`) and with the study's
/// outages (`out_dir/<slug>/outages`), then writes `out_dir/study.md` and the figures.
/// `progress` is told what is being done.
pub fn run_study(
    study_path: &Path,
    out_dir: &Path,
    mut progress: Option<&mut dyn FnMut(&str)>,
) -> Result<StudyReport, ScenarioError> {
    let mut say = |m: &str| {
        if let Some(p) = progress.as_mut() {
            p(m);
        }
    };
    let study = load_study(study_path)?;
    let cfg = &study.config;
    std::fs::create_dir_all(out_dir).map_err(|e| ScenarioError::Io {
        file: out_dir.to_path_buf(),
        message: format!("cannot create output directory: {e}"),
    })?;
    let mut rows: Vec<StudyRow> = Vec::with_capacity(cfg.solutions.len());
    let mut loaded: Vec<LoadedScenario> = Vec::with_capacity(cfg.solutions.len());
    let mut notes: Vec<String> = Vec::new();
    for (i, sol) in cfg.solutions.iter().enumerate() {
        let path = study.scenario_path(i).unwrap_or_else(|| sol.scenario.clone());
        let slug = study.slugs.get(i).cloned().unwrap_or_else(|| format!("solution-{}", i + 1));
        let mut l = scenarios::load_scenario(&path)?;
        if l.scenario.smoother.is_none() {
            l.scenario.smoother = cfg.smoother;
        }
        if l.scenario.gnss_outages.take().is_some() {
            notes.push(format!(
                "{}: the scenario's own gnss_outages are ignored (full GNSS, then the study's outages)",
                sol.label
            ));
        }
        say(&format!("{}: full GNSS", sol.label));
        let full = scenarios::run(
            &l,
            RunOptions { out_dir: Some(out_dir.join(&slug).join("full")), ..Default::default() },
        )?;
        say(&format!("{}: GNSS outages", sol.label));
        let outages = scenarios::run(
            &l,
            RunOptions {
                out_dir: Some(out_dir.join(&slug).join("outages")),
                gnss_outages: Some(cfg.outages.clone()),
                ..Default::default()
            },
        )?;
        rows.push(StudyRow { label: sol.label.clone(), slug, full, outages });
        loaded.push(l);
    }
    let gnss_alone = rows.first().and_then(|r| r.full.gnss_alone.clone());
    say("figures");
    let detail = study.detail_index();
    let mut figures: Vec<PathBuf> = Vec::new();

    // Figure 4.
    let mut groups: Vec<BarGroup> = Vec::new();
    let bars = |m: &Metrics| [m.pos_rmse_m.n, m.pos_rmse_m.e, m.pos_rmse_m.d, m.horizontal_rmse_m];
    if let Some(g) = &gnss_alone {
        groups.push(BarGroup { label: "GNSS alone".into(), values: bars(g) });
    }
    for r in &rows {
        if let Some(m) = &r.full.navfuse {
            groups.push(BarGroup { label: r.label.clone(), values: bars(m) });
        }
        if let Some(m) = r.full.smoothed.as_ref().and_then(|s| s.navfuse.as_ref()) {
            groups.push(BarGroup { label: smoothed_label(&r.label), values: bars(m) });
        }
    }
    if groups.is_empty() {
        notes.push("no RMSE figure: no solution has a reference".into());
    } else {
        let p = out_dir.join("rmse_bars.svg");
        plots::plot_rmse_bars(&p, &format!("{}: position RMSE with full GNSS", cfg.name), &groups)?;
        figures.push(p);
    }

    // Figures 5–7 and the map, for the detail solution.
    if let (Some(row), Some(l)) = (rows.get(detail), loaded.get(detail)) {
        detail_figures(l, row, out_dir, &mut figures, &mut notes)?;
    }

    // Per-outage drift.
    let smoothed_labels: Vec<String> = rows.iter().map(|r| smoothed_label(&r.label)).collect();
    let runs: Vec<(&str, f64, &[scenarios::outages::OutageDrift])> = rows
        .iter()
        .zip(&smoothed_labels)
        .flat_map(|(r, sl)| {
            let t0 = r.outages.time_span_s.0;
            let forward = r.outages.outages.as_ref().map(|o| (r.label.as_str(), t0, &o.outages[..]));
            let smoothed = r
                .outages
                .smoothed
                .as_ref()
                .and_then(|s| s.outages.as_ref())
                .map(|o| (sl.as_str(), t0, &o.outages[..]));
            forward.into_iter().chain(smoothed)
        })
        .collect();
    let (drift_t0_s, drift) = plots::drift_series(&runs);
    if drift.is_empty() {
        notes.push("no outage-drift figure: no outage was scored against a reference".into());
    } else {
        let p = out_dir.join("outage_drift.svg");
        let title = format!("{}: largest horizontal drift in each GNSS outage", cfg.name);
        plots::plot_outage_drift(&p, &title, drift_t0_s, &drift)?;
        figures.push(p);
    }

    // The adapted noise scales of each solution that adapts (its full-GNSS run).
    for r in &rows {
        let run_dir = out_dir.join(&r.slug).join("full");
        let Some(panels) = scales::read_run_scales(&run_dir, &r.full)? else { continue };
        if panels.is_empty() {
            notes.push(format!("{}: adaptive_noise.csv has no row: no adaptive-scale figure", r.label));
            continue;
        }
        let t0 = r.full.time_span_s.0;
        let p = out_dir.join(scales_figure_name(&r.slug));
        let fig = plots::ScaleFigure {
            title: &format!("{}: adapted noise scales (full GNSS)", r.label),
            time_label: &format!("time since {t0:.1} s GPS (s)"),
            t0_s: t0,
            panels: &panels,
        };
        plots::plot_adaptive_scales(&p, &fig)?;
        figures.push(p);
    }

    let detail_label = rows.get(detail).map(|r| r.label.clone()).unwrap_or_default();
    let text = report::markdown(&report::ReportInput {
        study: &study,
        out_dir,
        rows: &rows,
        gnss_alone: gnss_alone.as_ref(),
        detail_label: &detail_label,
        figures: &figures,
        notes: &notes,
    });
    let markdown_path = out_dir.join("study.md");
    std::fs::write(&markdown_path, text).map_err(|e| ScenarioError::Io {
        file: markdown_path.clone(),
        message: format!("cannot write the report: {e}"),
    })?;
    say("done");
    Ok(StudyReport { name: cfg.name.clone(), rows, gnss_alone, markdown_path, figures, notes })
}

/// The error figures and the trajectory map of one solution.
fn detail_figures(
    l: &LoadedScenario,
    row: &StudyRow,
    out_dir: &Path,
    figures: &mut Vec<PathBuf>,
    notes: &mut Vec<String>,
) -> Result<(), ScenarioError> {
    let Some(ref_src) = &l.scenario.data.reference else {
        notes.push(format!("{}: no reference in the scenario: no error figure, no map", row.label));
        return Ok(());
    };
    let (reference, _) = load_reference(ref_src, &l.resolve(&ref_src.path))?;
    let full_dir = out_dir.join(&row.slug).join("full");
    let solution = read_nav_solution(&full_dir.join(NAV_FILE_NAME)).map_err(nav_err)?;
    let std = read_nav_std(&full_dir.join(STD_FILE_NAME)).map_err(nav_err)?;
    let series = error_series(&solution, &std, &reference);
    let t0 = row.full.time_span_s.0;
    if series.is_empty() {
        notes.push(format!("{}: no reference epoch inside the solution span: no error figure", row.label));
    } else {
        let t: Vec<f64> = series.t_s.iter().map(|t| t - t0).collect();
        let time_label = format!("time since {t0:.1} s GPS (s)");
        const NED: [&str; 3] = ["North", "East", "Down"];
        let mut draw = |file: &str,
                        what: &str,
                        unit: &str,
                        components: [&str; 3],
                        err: &[Vec<f64>; 3],
                        sigma: &[Vec<f64>; 3]|
         -> Result<(), ScenarioError> {
            let p = out_dir.join(file);
            let title = format!("{}: {what} error (solution − reference) and ±3σ", row.label);
            let fig =
                ErrorFigure { title: &title, unit, components, time_label: &time_label, t_s: &t, err, sigma };
            plots::plot_errors(&p, &fig)?;
            figures.push(p);
            Ok(())
        };
        draw("errors_position.svg", "position", "m", NED, &series.pos_m, &series.pos_sigma_m)?;
        if series.has_velocity() {
            draw("errors_velocity.svg", "velocity", "m/s", NED, &series.vel_mps, &series.vel_sigma_mps)?;
        } else {
            notes.push(format!("{}: the reference has no velocity: no velocity-error figure", row.label));
        }
        if series.has_attitude() {
            let rpy = ["Roll", "Pitch", "Yaw"];
            draw("errors_attitude.svg", "attitude", "deg", rpy, &series.att_deg, &series.att_sigma_deg)?;
        } else {
            notes.push(format!("{}: the reference has no attitude: no attitude-error figure", row.label));
        }
    }

    // The map around the first reference point.
    let Some(origin) = reference.iter().find(|r| r.pos.is_finite()).map(|r| r.pos) else {
        return Ok(());
    };
    let (t_a, t_b) = row.full.time_span_s;
    let inside = |t: f64| t >= t_a - 1.0 && t <= t_b + 1.0;
    let en_ref: Vec<(f64, f64)> = reference
        .iter()
        .filter(|r| inside(r.t_s) && r.pos.is_finite())
        .map(|r| series::local_en(&origin, &r.pos))
        .collect();
    let en_gnss: Vec<(f64, f64)> = match &l.scenario.data.gnss {
        Some(src) => load_gnss(src, &l.resolve(&src.path))?
            .0
            .iter()
            .filter(|g| inside(g.t_s) && g.pos.is_finite())
            .map(|g| series::local_en(&origin, &g.pos))
            .collect(),
        None => Vec::new(),
    };
    let en_sol: Vec<(f64, f64)> = solution.iter().map(|e| series::local_en(&origin, &e.pos)).collect();
    let outage_tracks = outage_tracks(row, out_dir, &origin)?;
    let p = out_dir.join("trajectory.svg");
    plots::plot_trajectory(
        &p,
        &TrajectoryFigure {
            title: &format!("{}: trajectory (local east/north around the first reference point)", row.label),
            reference: &en_ref,
            gnss: &en_gnss,
            solution: &en_sol,
            solution_label: &format!("{} (full GNSS)", row.label),
            outage_tracks: &outage_tracks,
            outage_label: "outage run, inside the GNSS outages",
        },
    )?;
    figures.push(p);
    Ok(())
}

/// The outage run's solution inside each outage window, in local east/north.
fn outage_tracks(
    row: &StudyRow,
    out_dir: &Path,
    origin: &ins_models::Geodetic,
) -> Result<Vec<Vec<(f64, f64)>>, ScenarioError> {
    let windows: Vec<(f64, f64)> = match &row.outages.outages {
        Some(o) => o.outages.iter().map(|d| (d.start_s, d.end_s)).collect(),
        None => return Ok(Vec::new()),
    };
    let path = out_dir.join(&row.slug).join("outages").join(NAV_FILE_NAME);
    if windows.is_empty() || !path.exists() {
        return Ok(Vec::new());
    }
    let sol: Vec<NavEpoch> = read_nav_solution(&path).map_err(nav_err)?;
    Ok(windows
        .iter()
        .map(|&(a, b)| {
            sol.iter().filter(|e| e.t_s >= a && e.t_s < b).map(|e| series::local_en(origin, &e.pos)).collect()
        })
        .filter(|v: &Vec<(f64, f64)>| v.len() > 1)
        .collect())
}
