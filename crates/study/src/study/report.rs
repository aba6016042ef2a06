//! The Markdown report of a study.

use super::config::LoadedStudy;
use super::StudyRow;
use scenarios::evaluation::Metrics;
use scenarios::outages::{OutageSchedule, Spread};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A number with `d` decimals, or `-` when missing or not finite.
fn num(v: Option<f64>, d: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.d$}"),
        _ => "-".to_string(),
    }
}

/// Escapes the characters that would break a Markdown table cell.
fn cell(text: &str) -> String {
    text.replace('|', "\\|").replace('\n', " ")
}

/// The outage schedule in words.
pub fn describe_schedule(s: &OutageSchedule) -> String {
    match (&s.list, s.start_s, s.period_s, s.duration_s) {
        (Some(list), ..) => {
            let items: Vec<String> = list.iter().map(|[a, d]| format!("{d} s at +{a} s")).collect();
            format!("GNSS removed {} (times after the first IMU epoch)", items.join(", "))
        }
        (None, Some(a), Some(p), Some(d)) => {
            format!("GNSS removed for {d} s every {p} s, the first outage {a} s after the first IMU epoch")
        }
        _ => "no outage".to_string(),
    }
}

/// The `navfuse run --gnss-outages` argument of a periodic schedule.
fn cli_schedule(s: &OutageSchedule) -> Option<String> {
    match (&s.list, s.start_s, s.period_s, s.duration_s) {
        (None, Some(a), Some(p), Some(d)) => Some(format!("{a},{p},{d}")),
        _ => None,
    }
}

fn metrics_row(label: &str, m: &Metrics) -> String {
    let att = m
        .att_rmse_deg
        .map(|a| format!("{} / {} / {}", num(Some(a.roll), 3), num(Some(a.pitch), 3), num(Some(a.yaw), 3)))
        .unwrap_or_else(|| "-".to_string());
    let w = m.within_3sigma_pct.as_ref();
    let within = format!(
        "{} / {} / {}",
        num(w.and_then(|w| w.pos).map(|p| p.mean()), 1),
        num(w.and_then(|w| w.vel).map(|p| p.mean()), 1),
        num(w.and_then(|w| w.att).map(|p| p.mean()), 1)
    );
    format!(
        "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
        cell(label),
        m.epochs,
        num(Some(m.pos_rmse_m.n), 3),
        num(Some(m.pos_rmse_m.e), 3),
        num(Some(m.pos_rmse_m.d), 3),
        num(Some(m.horizontal_rmse_m), 3),
        num(Some(m.vertical_rmse_m), 3),
        num(Some(m.rmse_3d_m), 3),
        num(Some(m.horizontal_max_m), 3),
        num(m.vel_rmse_3d_mps, 3),
        att,
        within
    )
}

fn spread_cells(s: Option<Spread>) -> String {
    match s {
        Some(s) => format!("{} | {} | {}", num(Some(s.mean), 3), num(Some(s.rms), 3), num(Some(s.max), 3)),
        None => "- | - | -".to_string(),
    }
}

/// A path relative to `base` when it is inside it, for links and commands.
fn rel(path: &Path, base: &Path) -> String {
    path.strip_prefix(base).unwrap_or(path).display().to_string()
}

/// `[a, b, …]` of a JSON array of numbers with 3 significant digits, `-` when absent.
fn scales_cell(v: &serde_json::Value) -> String {
    match v.as_array() {
        Some(a) => {
            let items: Vec<String> = a.iter().map(|x| num(x.as_f64(), 3)).collect();
            items.join(" / ")
        }
        None => num(v.as_f64(), 3),
    }
}

/// The section on the adapted noise (issue 17): per solution that adapts, the summary of each
/// adaptation from its full-GNSS run (`plugin_reports`) and its scale figure.
fn adaptive_section(s: &mut String, rows: &[StudyRow], has: &dyn Fn(&str) -> bool) {
    let mut lines: Vec<String> = Vec::new();
    for r in rows {
        for p in &r.full.plugin_reports {
            let (method, bounds, entries): (
                &serde_json::Value,
                &serde_json::Value,
                Vec<(String, &serde_json::Value)>,
            ) = if p.measurement == scenarios::adaptive_noise::Q_NAME {
                let blocks = p.report["blocks"].as_object();
                let entries =
                    blocks.map(|b| b.iter().map(|(k, v)| (k.clone(), v)).collect()).unwrap_or_default();
                (&p.report["method"], &p.report["bounds"], entries)
            } else {
                let a = &p.report["adaptive"];
                if a.is_null() {
                    continue;
                }
                (&a["method"], &a["bounds"], vec![("R".to_string(), a)])
            };
            for (what, v) in entries {
                lines.push(format!(
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    cell(&r.label),
                    cell(&p.measurement),
                    cell(&what),
                    method.as_str().unwrap_or("-"),
                    scales_cell(bounds),
                    scales_cell(&v["final_scale"]),
                    scales_cell(&v["mean_scale"]),
                    scales_cell(&v["min_scale"]),
                    scales_cell(&v["max_scale"]),
                ));
            }
        }
    }
    if lines.is_empty() {
        return;
    }
    let _ = writeln!(s, "## Adapted noise (full GNSS)\n");
    let _ =
        writeln!(s, "| solution | measurement | scaled | method | bounds | final scale | mean | min | max |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for l in lines {
        let _ = writeln!(s, "{l}");
    }
    let _ = writeln!(
        s,
        "\nThe scale multiplies the nominal variance: of R per component (`R`, components in the \
         measurement's order) or of Q per block; the mean is over the tested updates (Q: samples).\n"
    );
    for r in rows {
        let file = super::scales_figure_name(&r.slug);
        if has(&file) {
            let _ = writeln!(s, "![{}: adapted noise scales over time]({file})\n", cell(&r.label));
        }
    }
}

/// What the report is made of.
pub struct ReportInput<'a> {
    /// The study.
    pub study: &'a LoadedStudy,
    /// Output directory.
    pub out_dir: &'a Path,
    /// One row per solution.
    pub rows: &'a [StudyRow],
    /// GNSS alone against the reference (from the first solution's full run).
    pub gnss_alone: Option<&'a Metrics>,
    /// Label of the detail solution.
    pub detail_label: &'a str,
    /// Figures written (paths).
    pub figures: &'a [PathBuf],
    /// Notes (figures skipped and why, scenario outages overridden …).
    pub notes: &'a [String],
}

/// The Markdown text of the report.
pub fn markdown(input: &ReportInput<'_>) -> String {
    let cfg = &input.study.config;
    let mut s = String::new();
    let has = |name: &str| input.figures.iter().any(|f| f.file_name().is_some_and(|n| n == name));
    let _ = writeln!(s, "# Study: {}\n", cfg.name);
    let _ = writeln!(
        s,
        "Study file `{}`; {} solution(s), each run with full GNSS and with GNSS outages ({}). \
         Errors are solution − reference, in NED metres at the reference point (SPEC §6).\n",
        input.study.path.display(),
        input.rows.len(),
        describe_schedule(&cfg.outages)
    );
    let _ = writeln!(s, "| solution | scenario | processed span (s) | IMU epochs | output | integrity |");
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for r in input.rows {
        let (a, b) = r.full.time_span_s;
        let _ = writeln!(
            s,
            "| {} | `{}` | {:.2} – {:.2} ({:.0} s) | {} | `{}` | {} |",
            cell(&r.label),
            r.full.scenario,
            a,
            b,
            b - a,
            r.full.imu_epochs,
            rel(&input.out_dir.join(&r.slug), input.out_dir),
            cell(&r.integrity_label())
        );
    }
    for r in input.rows {
        for (variant, cause) in r.untrusted() {
            let _ = writeln!(s, "\n**{} ({variant}) is not trusted**: {}", cell(&r.label), cell(cause));
        }
    }

    let _ = writeln!(s, "\n## Accuracy with full GNSS (Figure 4)\n");
    let _ = writeln!(
        s,
        "| solution | epochs | N (m) | E (m) | D (m) | horizontal (m) | vertical (m) | 3D (m) | max horizontal (m) | velocity 3D (m/s) | attitude R / P / Y (deg) | inside 3σ pos / vel / att (%) |"
    );
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|");
    if let Some(g) = input.gnss_alone {
        let _ = writeln!(s, "{}", metrics_row("GNSS alone", g));
    }
    for r in input.rows {
        match &r.full.navfuse {
            Some(m) => {
                let _ = writeln!(s, "{}", metrics_row(&r.label, m));
            }
            None => {
                let _ = writeln!(s, "| {} | no reference: not scored |||||||||||", cell(&r.label));
            }
        }
        if let Some(m) = r.full.smoothed.as_ref().and_then(|sm| sm.navfuse.as_ref()) {
            let _ = writeln!(s, "{}", metrics_row(&super::smoothed_label(&r.label), m));
        }
    }
    let _ = writeln!(
        s,
        "\nRMSE per axis over the reference epochs inside the processed span; the 3σ shares are the \
         mean over the three axes of the epochs whose error lies inside ±3σ of the filter covariance \
         (GNSS alone: of the fix's own std).\n"
    );
    if has("rmse_bars.svg") {
        let _ = writeln!(s, "![RMSE N, E, D and horizontal per solution](rmse_bars.svg)\n");
    }

    let _ = writeln!(s, "## GNSS outages\n");
    let _ = writeln!(s, "{}.\n", describe_schedule(&cfg.outages));
    let _ = writeln!(
        s,
        "| solution | outages | fixes removed | max horizontal drift: mean (m) | RMS (m) | max (m) | max vertical drift: mean (m) | RMS (m) | max (m) | horizontal RMSE, whole run (m) |"
    );
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in input.rows {
        let o = r.outages.outages.as_ref();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            cell(&r.label),
            o.map(|o| o.outages.len().to_string()).unwrap_or_else(|| "-".into()),
            r.outages.gnss_fixes_removed,
            spread_cells(o.and_then(|o| o.max_horizontal_m)),
            spread_cells(o.and_then(|o| o.max_vertical_m)),
            num(r.outages.navfuse.as_ref().map(|m| m.horizontal_rmse_m), 3)
        );
        if let Some(sm) = &r.outages.smoothed {
            let o = sm.outages.as_ref();
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} |",
                cell(&super::smoothed_label(&r.label)),
                o.map(|o| o.outages.len().to_string()).unwrap_or_else(|| "-".into()),
                r.outages.gnss_fixes_removed,
                spread_cells(o.and_then(|o| o.max_horizontal_m)),
                spread_cells(o.and_then(|o| o.max_vertical_m)),
                num(sm.navfuse.as_ref().map(|m| m.horizontal_rmse_m), 3)
            );
        }
    }
    let _ = writeln!(
        s,
        "\nPer outage, the largest horizontal (vertical) error of the solution inside the window; then \
         its mean, RMS and maximum over the outages.\n"
    );
    if has("outage_drift.svg") {
        let _ = writeln!(s, "![Largest horizontal drift in each outage](outage_drift.svg)\n");
    }

    let _ = writeln!(s, "## Errors of {} (Figures 5–7)\n", input.detail_label);
    let mut any = false;
    for (file, what) in [
        ("errors_position.svg", "Position errors and their ±3σ envelope"),
        ("errors_velocity.svg", "Velocity errors and their ±3σ envelope"),
        ("errors_attitude.svg", "Attitude errors and their ±3σ envelope"),
    ] {
        if has(file) {
            any = true;
            let _ = writeln!(s, "- [{what}]({file})\n\n  ![{what}]({file})\n");
        }
    }
    if !any {
        let _ = writeln!(s, "No error figure (see the notes).\n");
    }
    adaptive_section(&mut s, input.rows, &has);
    if has("trajectory.svg") {
        let _ = writeln!(s, "## Trajectory\n");
        let _ = writeln!(s, "![Reference, GNSS fixes and {}](trajectory.svg)\n", input.detail_label);
    }
    if !input.notes.is_empty() {
        let _ = writeln!(s, "## Notes\n");
        for n in input.notes {
            let _ = writeln!(s, "- {n}");
        }
        let _ = writeln!(s);
    }

    let _ = writeln!(s, "## Reproduce\n");
    let _ = writeln!(s, "```sh");
    let _ = writeln!(s, "navfuse study {} --out {}", input.study.path.display(), input.out_dir.display());
    let _ = writeln!(s, "# or each run on its own:");
    for r in input.rows {
        let out = input.out_dir.join(&r.slug);
        let _ = writeln!(s, "navfuse run {} --out {}", r.full.scenario, out.join("full").display());
        match cli_schedule(&cfg.outages) {
            Some(arg) => {
                let _ = writeln!(
                    s,
                    "navfuse run {} --out {} --gnss-outages {arg}",
                    r.outages.scenario,
                    out.join("outages").display()
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "# {}: the outage list of the study file as the scenario's gnss_outages, then navfuse run … --out {}",
                    r.label,
                    out.join("outages").display()
                );
            }
        }
    }
    let _ = writeln!(s, "```");
    s
}
