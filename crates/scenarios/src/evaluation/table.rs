//! A compact text table comparing several named [`Metrics`].

use super::metrics::Metrics;
use std::fmt::Write as _;

/// Formats a number, or `-` when it is missing or not finite.
fn cell(v: Option<f64>, decimals: usize, width: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:>width$.decimals$}"),
        _ => format!("{:>width$}", "-"),
    }
}

/// A text table, one row per named solution, with the position RMSE per axis N, E, D, the
/// horizontal, vertical and 3-D RMSE (m), the largest horizontal error (m), the 3-D velocity
/// RMSE (m/s) and the share inside 3σ (mean over the position axes, %).
///
/// ```text
/// solution    epochs   N (m)   E (m)   D (m)  hor (m) vert (m)   3D (m)  max hor  vel 3D  in 3σ %
/// GNSS alone    1801   3.000   4.000   0.000    5.000    0.000    5.000    5.000       -    100.0
/// ```
pub fn comparison_table(rows: &[(&str, &Metrics)]) -> String {
    let name_w = rows.iter().map(|(n, _)| n.chars().count()).max().unwrap_or(0).max("solution".len());
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<name_w$} {:>7} {:>7} {:>7} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "solution",
        "epochs",
        "N (m)",
        "E (m)",
        "D (m)",
        "hor (m)",
        "vert (m)",
        "3D (m)",
        "max hor",
        "vel 3D",
        "in 3σ %"
    );
    for (name, m) in rows {
        let pad = name_w.saturating_sub(name.chars().count());
        let _ = writeln!(
            s,
            "{name}{:pad$} {:>7} {} {} {} {} {} {} {} {} {}",
            "",
            m.epochs,
            cell(Some(m.pos_rmse_m.n), 3, 7),
            cell(Some(m.pos_rmse_m.e), 3, 7),
            cell(Some(m.pos_rmse_m.d), 3, 7),
            cell(Some(m.horizontal_rmse_m), 3, 8),
            cell(Some(m.vertical_rmse_m), 3, 8),
            cell(Some(m.rmse_3d_m), 3, 8),
            cell(Some(m.horizontal_max_m), 3, 8),
            cell(m.vel_rmse_3d_mps, 3, 8),
            cell(m.pos_within_3sigma_mean_pct(), 1, 8),
        );
    }
    s
}
