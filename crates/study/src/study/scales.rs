//! The adapted noise scales of a run, read back from its `adaptive_noise.csv`
//! (`scenarios::adaptive_noise`), for the study's scale figure: the R scale of each component
//! of every decorated measurement and the Q scale of each block of `imu_model.adaptive_q`,
//! over time.

use scenarios::adaptive_noise::{FILE_NAME, Q_NAME};
use scenarios::error::ScenarioError;
use scenarios::run::RunSummary;
use std::path::Path;

/// The scale of one component (an R axis or a Q block) over time.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ScaleTrack {
    /// The component's name: the R component's index (`0`, `1`, …) or the Q block's name.
    pub component: String,
    /// (epoch (s), scale) at each tested update (R) or sample (Q).
    pub points: Vec<(f64, f64)>,
    /// Epochs (s) of the updates the gate rejected (R only).
    pub rejected_t_s: Vec<f64>,
}

/// The scales of one measurement (or of `imu_model.adaptive_q`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ScalePanel {
    /// The measurement's name, or [`Q_NAME`].
    pub measurement: String,
    /// One track per component, in the file's order.
    pub tracks: Vec<ScaleTrack>,
    /// The `bounds` of the adaptation (from the run summary's `plugin_reports`), if known.
    pub bounds: Option<[f64; 2]>,
}

impl ScalePanel {
    /// True for the process-noise panel (Q scales per block), false for an R panel.
    pub fn is_process_noise(&self) -> bool {
        self.measurement == Q_NAME
    }
}

/// Parses the text of an `adaptive_noise.csv` (`file` names it in errors): one panel per
/// measurement in the order of first appearance, one track per component.
///
/// ```
/// let text = "t_s,measurement,component,accepted,nis,r_scale,weight\n\
///             1.000,gnss_position,0,1,2.1,5.0e-1,1\n\
///             2.000,gnss_position,0,0,40.2,1.0e0,1\n\
///             2.000,imu_model.adaptive_q,gyro_bias,1,,2.0e0,1\n";
/// let panels = study::study::scales::parse_adaptive_noise(text, std::path::Path::new("a.csv")).unwrap();
/// assert_eq!(panels.len(), 2);
/// assert_eq!(panels[0].tracks[0].points, vec![(1.0, 0.5), (2.0, 1.0)]);
/// assert_eq!(panels[0].tracks[0].rejected_t_s, vec![2.0]);
/// assert!(panels[1].is_process_noise());
/// ```
pub fn parse_adaptive_noise(text: &str, file: &Path) -> Result<Vec<ScalePanel>, ScenarioError> {
    let err = |line: usize, message: String| ScenarioError::Io {
        file: file.to_path_buf(),
        message: format!("line {line}: {message}"),
    };
    let mut lines = text.lines().enumerate();
    const HEADER: &str = "t_s,measurement,component,accepted,nis,r_scale,weight";
    match lines.next() {
        Some((_, h)) if h.trim_start_matches('\u{feff}').trim() == HEADER => {}
        Some((_, h)) => return Err(err(1, format!("header {h:?}, expected {HEADER:?}"))),
        None => return Err(err(1, "empty file, expected the header".into())),
    }
    let mut panels: Vec<ScalePanel> = Vec::new();
    for (i, line) in lines {
        let n = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 7 {
            return Err(err(n, format!("{} fields, expected 7", f.len())));
        }
        let number = |k: usize, name: &str| -> Result<f64, ScenarioError> {
            f[k].trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(n, format!("field {name}: {:?} is not a finite number", f[k])))
        };
        let t_s = number(0, "t_s")?;
        let scale = number(5, "r_scale")?;
        let accepted = match f[3].trim() {
            "1" => true,
            "0" => false,
            other => return Err(err(n, format!("field accepted: {other:?}, expected 0 or 1"))),
        };
        let (measurement, component) = (f[1].trim(), f[2].trim());
        let p = match panels.iter().position(|p| p.measurement == measurement) {
            Some(p) => p,
            None => {
                panels.push(ScalePanel { measurement: measurement.to_string(), ..ScalePanel::default() });
                panels.len() - 1
            }
        };
        let tracks = &mut panels[p].tracks;
        let k = match tracks.iter().position(|t| t.component == component) {
            Some(k) => k,
            None => {
                tracks.push(ScaleTrack { component: component.to_string(), ..ScaleTrack::default() });
                tracks.len() - 1
            }
        };
        tracks[k].points.push((t_s, scale));
        if !accepted {
            tracks[k].rejected_t_s.push(t_s);
        }
    }
    Ok(panels)
}

/// The panels of a run's `adaptive_noise.csv` in `run_dir`, with the bounds of each
/// adaptation from `summary` (`plugin_reports`: `adaptive.bounds` of a decorated measurement,
/// `bounds` of `imu_model.adaptive_q`). None when the run wrote no such file (no adaptation).
pub fn read_run_scales(
    run_dir: &Path,
    summary: &RunSummary,
) -> Result<Option<Vec<ScalePanel>>, ScenarioError> {
    let path = run_dir.join(FILE_NAME);
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path)
        .map_err(|e| ScenarioError::Io { file: path.clone(), message: format!("cannot read: {e}") })?;
    let mut panels = parse_adaptive_noise(&text, &path)?;
    for p in &mut panels {
        let report =
            summary.plugin_reports.iter().find(|r| r.measurement == p.measurement).map(|r| &r.report);
        let bounds =
            report.map(|r| if p.is_process_noise() { &r["bounds"] } else { &r["adaptive"]["bounds"] });
        p.bounds = bounds.and_then(|b| Some([b.get(0)?.as_f64()?, b.get(1)?.as_f64()?]));
    }
    Ok(Some(panels))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_line_names_the_file_line_and_field() {
        let p = Path::new("run/adaptive_noise.csv");
        let head = "t_s,measurement,component,accepted,nis,r_scale,weight\n";
        let e = parse_adaptive_noise(&format!("{head}1.0,gnss_position,0,1,2.0,abc,1\n"), p).unwrap_err();
        let m = e.to_string();
        assert!(m.contains("adaptive_noise.csv") && m.contains("line 2") && m.contains("r_scale"), "{m}");
        let e = parse_adaptive_noise(&format!("{head}1.0,gnss_position,0,1\n"), p).unwrap_err();
        assert!(e.to_string().contains("4 fields"), "{e}");
        let e = parse_adaptive_noise(&format!("{head}1.0,gnss_position,0,2,1,1,1\n"), p).unwrap_err();
        assert!(e.to_string().contains("field accepted"), "{e}");
        let e = parse_adaptive_noise("t,x\n", p).unwrap_err();
        assert!(e.to_string().contains("line 1: header"), "{e}");
    }

    #[test]
    fn components_and_measurements_keep_the_file_order() {
        let text = "t_s,measurement,component,accepted,nis,r_scale,weight\n\
                    1.0,gnss_position,0,1,1.0,1,1\n1.0,gnss_position,1,1,1.0,2,1\n\
                    1.5,odometer,0,1,0.5,3,1\n2.0,gnss_position,0,1,1.0,4,1\n2.0,gnss_position,1,1,1.0,5,1\n";
        let panels = parse_adaptive_noise(text, Path::new("a.csv")).unwrap();
        let names: Vec<&str> = panels.iter().map(|p| p.measurement.as_str()).collect();
        assert_eq!(names, ["gnss_position", "odometer"]);
        assert_eq!(panels[0].tracks[1].component, "1");
        assert_eq!(panels[0].tracks[1].points, vec![(1.0, 2.0), (2.0, 5.0)]);
        assert!(panels[0].tracks[0].rejected_t_s.is_empty());
    }
}
