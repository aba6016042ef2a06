//! Loading scenario files: the one place that calls the YAML crate, validation with messages
//! that name the file, the line and the key, and conversion of the units of the key names to SI.

use crate::error::ScenarioError;
use crate::schema::Scenario;
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// Parses the YAML text of `file` into `T` (through [`crate::yaml`]), with the file and the
/// line in errors.
pub fn from_yaml_str<T: DeserializeOwned>(file: &Path, text: &str) -> Result<T, ScenarioError> {
    crate::yaml::from_str(text).map_err(|e| ScenarioError::Yaml {
        file: file.to_path_buf(),
        line: e.line,
        message: e.to_string(),
    })
}

/// Serialises `T` to YAML text (for `navfuse import-kfgins`).
pub fn to_yaml_string<T: serde::Serialize>(value: &T) -> Result<String, ScenarioError> {
    crate::yaml::to_string(value).map_err(|e| ScenarioError::Other(format!("YAML serialisation failed: {e}")))
}

/// A scenario read from a file, with its path (relative paths inside are relative to it).
#[derive(Debug)]
pub struct LoadedScenario {
    /// The scenario.
    pub scenario: Scenario,
    /// The file it was read from.
    pub path: PathBuf,
    /// The file's text (for locating keys in error messages).
    pub text: String,
}

impl LoadedScenario {
    /// The directory relative paths are resolved against.
    pub fn base_dir(&self) -> PathBuf {
        self.path.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."))
    }

    /// Resolves a path of the scenario (relative to its file), with `.` and `..` folded
    /// lexically so that messages show short paths.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            normalize(&self.base_dir().join(p))
        }
    }

    /// An "invalid value" error at `key` (dotted path), with the key's line when found.
    pub fn invalid(&self, key: &str, message: impl Into<String>) -> ScenarioError {
        ScenarioError::Invalid {
            file: self.path.clone(),
            line: locate_key(&self.text, key),
            key: key.to_string(),
            message: message.into(),
        }
    }
}

/// Folds `.` and `..` components of a path lexically (without touching the file system).
pub fn normalize(p: &Path) -> PathBuf {
    use std::path::Component;
    let mut out: Vec<Component> = Vec::new();
    for c in p.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => match out.last() {
                Some(Component::Normal(_)) => {
                    out.pop();
                }
                Some(Component::RootDir) | Some(Component::Prefix(_)) => {}
                _ => out.push(c),
            },
            _ => out.push(c),
        }
    }
    if out.is_empty() {
        PathBuf::from(".")
    } else {
        out.iter().collect()
    }
}

/// Reads and parses a scenario file (schema errors carry the line), then validates its values.
pub fn load_scenario(path: &Path) -> Result<LoadedScenario, ScenarioError> {
    let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
        file: path.to_path_buf(),
        message: format!("cannot read scenario: {e}"),
    })?;
    let scenario: Scenario = from_yaml_str(path, &text)?;
    let mut loaded = LoadedScenario { scenario, path: path.to_path_buf(), text };
    validate(&loaded)?;
    expand_data_paths(&mut loaded)?;
    share_gps_week(&mut loaded.scenario);
    Ok(loaded)
}

/// Parses scenario text that is not in a file (tests, generated scenarios); `path` names it in
/// messages and anchors relative paths.
pub fn parse_scenario(path: &Path, text: &str) -> Result<LoadedScenario, ScenarioError> {
    let scenario: Scenario = from_yaml_str(path, text)?;
    let mut loaded = LoadedScenario { scenario, path: path.to_path_buf(), text: text.to_string() };
    validate(&loaded)?;
    expand_data_paths(&mut loaded)?;
    share_gps_week(&mut loaded.scenario);
    Ok(loaded)
}

/// Gives every data source the scenario's `gps_week` (0: unknown), the week whose seconds
/// the absolute time bases are converted to ([`crate::readers::time_base`]).
pub fn share_gps_week(s: &mut crate::schema::Scenario) {
    let w = (s.gps_week > 0).then_some(s.gps_week);
    let d = &mut s.data;
    d.imu.gps_week = w;
    if let Some(g) = &mut d.gnss {
        g.gps_week = w;
    }
    if let Some(r) = &mut d.reference {
        r.gps_week = w;
    }
    if let Some(sp) = &mut d.speed {
        sp.gps_week = w;
    }
}

/// Replaces a leading `${NAVFUSE_DATA}` in the paths of the data sources by the folder of the
/// recorded drives ([`data_location`]: `--data-dir`, `NAVFUSE_DATA`, or `shared/data` beside an
/// ancestor of the scenario), so that a scenario reads the drives from outside the repository.
/// A file that is not there is an error at the source's `path` key, naming the path looked for
/// and the variable.
pub fn expand_data_paths(l: &mut LoadedScenario) -> Result<(), ScenarioError> {
    let base = l.base_dir();
    let near = [base.as_path()];
    let d = &mut l.scenario.data;
    let paths: [(&str, Option<&mut PathBuf>); 4] = [
        ("data.imu.path", Some(&mut d.imu.path)),
        ("data.gnss.path", d.gnss.as_mut().map(|g| &mut g.path)),
        ("data.reference.path", d.reference.as_mut().map(|r| &mut r.path)),
        ("data.speed.path", d.speed.as_mut().map(|s| &mut s.path)),
    ];
    let mut failure = None;
    for (key, p) in paths {
        let Some(p) = p else { continue };
        match data_location::expand(p, &near) {
            Ok(full) => *p = full,
            Err(e) => {
                failure = Some((key, e));
                break;
            }
        }
    }
    match failure {
        Some((key, e)) => Err(l.invalid(key, e.to_string())),
        None => Ok(()),
    }
}

fn check_vec(l: &LoadedScenario, key: &str, v: &[f64; 3], positive: bool) -> Result<(), ScenarioError> {
    for x in v {
        if !x.is_finite() {
            return Err(l.invalid(key, format!("must be finite, got {v:?}")));
        }
        if positive && *x <= 0.0 {
            return Err(l.invalid(key, format!("standard deviations must be > 0, got {v:?}")));
        }
        if !positive && *x < 0.0 {
            return Err(l.invalid(key, format!("must be ≥ 0, got {v:?}")));
        }
    }
    Ok(())
}

/// Checks every value that the schema cannot: positive std, ranges, consistency.
pub fn validate(l: &LoadedScenario) -> Result<(), ScenarioError> {
    let s = &l.scenario;
    let m = &s.imu_model;
    check_vec(l, "imu_model.arw_deg_per_sqrt_h", &m.arw_deg_per_sqrt_h, false)?;
    check_vec(l, "imu_model.vrw_m_per_s_per_sqrt_h", &m.vrw_m_per_s_per_sqrt_h, false)?;
    check_vec(l, "imu_model.gyro_bias_std_deg_per_h", &m.gyro_bias_std_deg_per_h, m.estimate_biases)?;
    check_vec(l, "imu_model.accel_bias_std_mgal", &m.accel_bias_std_mgal, m.estimate_biases)?;
    check_vec(l, "imu_model.gyro_scale_std_ppm", &m.gyro_scale_std_ppm, m.estimate_scale_factors)?;
    check_vec(l, "imu_model.accel_scale_std_ppm", &m.accel_scale_std_ppm, m.estimate_scale_factors)?;
    if !(m.corr_time_h.is_finite() && m.corr_time_h > 0.0) {
        return Err(l.invalid("imu_model.corr_time_h", format!("must be > 0, got {}", m.corr_time_h)));
    }
    let i = &s.initial;
    let st = &i.std;
    check_vec(l, "initial.std.position_ned_m", &st.position_ned_m, true)?;
    check_vec(l, "initial.std.velocity_ned_mps", &st.velocity_ned_mps, true)?;
    check_vec(l, "initial.std.attitude_rpy_deg", &st.attitude_rpy_deg, true)?;
    for (key, v) in [
        ("initial.std.gyro_bias_deg_per_h", st.gyro_bias_deg_per_h),
        ("initial.std.accel_bias_mgal", st.accel_bias_mgal),
        ("initial.std.gyro_scale_ppm", st.gyro_scale_ppm),
        ("initial.std.accel_scale_ppm", st.accel_scale_ppm),
    ] {
        if let Some(v) = v {
            check_vec(l, key, &v, true)?;
        }
    }
    match crate::schema::effective_mode(i) {
        crate::schema::InitialMode::Given => {
            let pos = i.position_lat_lon_deg_h_m.ok_or_else(|| {
                l.invalid("initial.position_lat_lon_deg_h_m", "required when initial.mode is 'given'")
            })?;
            if !(pos.iter().all(|v| v.is_finite()) && pos[0].abs() <= 90.0 && pos[1].abs() <= 360.0) {
                return Err(l.invalid(
                    "initial.position_lat_lon_deg_h_m",
                    format!("latitude must be in [−90, 90] deg and longitude in [−360, 360] deg, got {pos:?} (degrees, not radians?)"),
                ));
            }
            let vel = i.velocity_ned_mps.ok_or_else(|| {
                l.invalid("initial.velocity_ned_mps", "required when initial.mode is 'given'")
            })?;
            check_vec_finite(l, "initial.velocity_ned_mps", &vel)?;
            let att = i.attitude_rpy_deg.ok_or_else(|| {
                l.invalid("initial.attitude_rpy_deg", "required when initial.mode is 'given'")
            })?;
            check_vec_finite(l, "initial.attitude_rpy_deg", &att)?;
        }
        crate::schema::InitialMode::Reference => {
            if s.data.reference.is_none() {
                return Err(l.invalid("initial.mode", "'reference' needs a data.reference source"));
            }
        }
        _ => {
            if i.position_lat_lon_deg_h_m.is_none() && s.data.gnss.is_none() {
                return Err(l.invalid(
                    "initial.mode",
                    "alignment modes take the position from the GNSS: give data.gnss or initial.position_lat_lon_deg_h_m",
                ));
            }
            let a = &i.alignment;
            for (k, v) in [
                ("initial.alignment.static_window_s", a.static_window_s),
                ("initial.alignment.gnss_min_speed_mps", a.gnss_min_speed_mps),
                ("initial.alignment.max_wait_s", a.max_wait_s),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(l.invalid(k, format!("must be > 0, got {v}")));
                }
            }
            if a.wait_for_static && s.static_detector.is_none() {
                return Err(l.invalid("initial.alignment.wait_for_static", "needs a static_detector"));
            }
        }
    }
    if let Some(d) = &s.static_detector {
        d.resolve().map_err(|e| l.invalid("static_detector", e))?;
    }
    if !(s.time.tolerance_s > 0.0 && s.time.tolerance_s < 0.5) {
        return Err(
            l.invalid("time.tolerance_s", format!("must be in (0, 0.5) s, got {}", s.time.tolerance_s))
        );
    }
    if s.time.covariance_every_n_epochs == 0 {
        return Err(l.invalid("time.covariance_every_n_epochs", "must be ≥ 1"));
    }
    if let Some(g) = s.time.max_imu_gap_s {
        if !(g.is_finite() && g > 0.0) {
            return Err(l.invalid("time.max_imu_gap_s", format!("must be > 0 s, got {g}")));
        }
    }
    if let (Some(a), Some(b)) = (s.time.start_s, s.time.end_s) {
        if b <= a {
            return Err(l.invalid("time.end_s", format!("must be after time.start_s ({a}), got {b}")));
        }
    }
    if let Some(o) = &s.gnss_outages {
        o.validate().map_err(|e| l.invalid("gnss_outages", e))?;
    }
    if s.output.every_n_epochs == 0 {
        return Err(l.invalid("output.every_n_epochs", "must be ≥ 1"));
    }
    s.data.imu.validate().map_err(|e| l.invalid("data.imu", e))?;
    if let Some(g) = &s.data.gnss {
        g.validate().map_err(|e| l.invalid("data.gnss", e))?;
    }
    if let Some(r) = &s.data.reference {
        r.validate().map_err(|e| l.invalid("data.reference", e))?;
    }
    if let Some(sp) = &s.data.speed {
        sp.validate().map_err(|e| l.invalid("data.speed", e))?;
    }
    let bases = [
        ("data.imu.time_base", Some(s.data.imu.resolved_time_base())),
        ("data.gnss.time_base", s.data.gnss.as_ref().map(|g| g.resolved_time_base())),
        ("data.reference.time_base", s.data.reference.as_ref().map(|r| r.resolved_time_base())),
        ("data.speed.time_base", s.data.speed.as_ref().map(|sp| sp.resolved_time_base())),
    ];
    for (key, base) in bases {
        if let Some(b) = base.filter(|b| b.needs_gps_week() && s.gps_week == 0) {
            return Err(l.invalid(
                key,
                format!(
                    "'{}' needs the scenario's 'gps_week' (the GPS week of the drive's start, whose \
                     seconds of week the run counts)",
                    b.name()
                ),
            ));
        }
    }
    if let Some(q) = &s.imu_model.adaptive_q {
        q.validate().map_err(|e| l.invalid("imu_model.adaptive_q", format!("imu_model.{e}")))?;
        use ins_models::adaptive_q::QBlock;
        for b in q.blocks.iter().flatten() {
            let (missing, flag) = match b {
                QBlock::GyroBias | QBlock::AccelBias => (!s.imu_model.estimate_biases, "estimate_biases"),
                QBlock::GyroScale | QBlock::AccelScale => {
                    (!s.imu_model.estimate_scale_factors, "estimate_scale_factors")
                }
                QBlock::Velocity | QBlock::Attitude => (false, ""),
            };
            if missing {
                return Err(l.invalid(
                    "imu_model.adaptive_q",
                    format!("imu_model.adaptive_q.blocks names '{}' but imu_model.{flag} is false", b.name()),
                ));
            }
        }
        // The Q/R guard (ins_models::adaptive_q): never an adaptive Q beside an adaptive R.
        for (k, meas) in s.measurements.iter().enumerate().filter(|(_, m)| m.adapts_r()) {
            let key = format!("measurements[{k}].{}", meas.name());
            ins_models::adaptive_q::check_guard(q, &key).map_err(|e| l.invalid("imu_model.adaptive_q", e))?;
        }
    }
    for (k, meas) in s.measurements.iter().enumerate() {
        meas.validate().map_err(|e| {
            let key = format!("measurements[{k}].{}", meas.name());
            ScenarioError::Invalid {
                file: l.path.clone(),
                line: locate_list_item(&l.text, "measurements", k),
                key,
                message: e,
            }
        })?;
    }
    Ok(())
}

fn check_vec_finite(l: &LoadedScenario, key: &str, v: &[f64; 3]) -> Result<(), ScenarioError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(l.invalid(key, format!("must be finite, got {v:?}")))
    }
}

fn indent_of(line: &str) -> usize {
    line.len() - line.trim_start().len()
}

fn is_key_line(line: &str, key: &str) -> bool {
    let t = line.trim_start().trim_start_matches("- ");
    t.strip_prefix(key).is_some_and(|rest| rest.trim_start().starts_with(':'))
}

/// Finds the 1-based line of a dotted key path (`imu_model.corr_time_h`) in block-style YAML
/// by walking the indentation; keys inside flow mappings (`{ a: 1 }`) are found on their line.
pub fn locate_key(text: &str, dotted: &str) -> Option<usize> {
    let parts: Vec<&str> = dotted.split('.').collect();
    let lines: Vec<&str> = text.lines().collect();
    let mut start = 0;
    let mut min_indent = 0;
    let mut found = None;
    for (depth, part) in parts.iter().enumerate() {
        let mut hit = None;
        for (i, line) in lines.iter().enumerate().skip(start) {
            if line.trim().is_empty() || line.trim_start().starts_with('#') {
                continue;
            }
            if i > start && depth > 0 && indent_of(line) < min_indent {
                break;
            }
            if is_key_line(line, part) {
                hit = Some(i);
                break;
            }
            // Flow mapping on the parent's line, e.g. `time: { start_s: 1 }`.
            if depth > 0 && i == start.saturating_sub(1) && line.contains(&format!("{part}:")) {
                hit = Some(i);
                break;
            }
            if let Some(pos) = line.find('{') {
                if line[pos..].contains(&format!("{part}:")) && depth > 0 && i + 1 == start {
                    hit = Some(i);
                    break;
                }
            }
        }
        match hit {
            Some(i) => {
                found = Some(i + 1);
                min_indent = indent_of(lines[i]) + 1;
                start = i + 1;
                // A flow mapping holding the child on the same line.
                if depth + 1 < parts.len()
                    && lines[i].contains(&format!("{}:", parts[depth + 1]))
                    && lines[i].contains('{')
                {
                    return Some(i + 1);
                }
            }
            None => return found,
        }
    }
    found
}

/// Finds the 1-based line of item `index` of the top-level list `key`.
pub fn locate_list_item(text: &str, key: &str, index: usize) -> Option<usize> {
    let start = locate_key(text, key)?;
    let mut count = 0;
    for (i, line) in text.lines().enumerate().skip(start) {
        let t = line.trim_start();
        if t.starts_with("- ") || t == "-" {
            if count == index {
                return Some(i + 1);
            }
            count += 1;
        } else if !t.is_empty() && !t.starts_with('#') && indent_of(line) == 0 {
            break;
        }
    }
    None
}

/// Finds the 1-based line of a dotted key path with list indices
/// (`trajectory.segments[2].duration_s`): [`locate_key`] up to the list, its item `index`
/// (block style, `- ` items), then the rest of the path inside that item (on the item's own
/// line for flow mappings). Falls back to the deepest part found.
pub fn locate_path(text: &str, dotted: &str) -> Option<usize> {
    let Some((list, rest)) = dotted.split_once('[') else { return locate_key(text, dotted) };
    let list_line = locate_key(text, list)?;
    let Some((index, field)) = rest.split_once(']').and_then(|(i, f)| Some((i.parse::<usize>().ok()?, f)))
    else {
        return Some(list_line);
    };
    let field = field.trim_start_matches('.').split(['.', '[']).next().unwrap_or("");
    let lines: Vec<&str> = text.lines().collect();
    let list_indent = indent_of(lines.get(list_line - 1)?);
    // Indentation of the list's items, items seen, and the line index of item `index`.
    let (mut item_indent, mut items, mut item) = (None, 0, None);
    for (i, line) in lines.iter().enumerate().skip(list_line) {
        let t = line.trim_start();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let ind = indent_of(line);
        let is_item = t.starts_with("- ") || t == "-";
        if ind < list_indent || (ind == list_indent && !is_item) {
            break;
        }
        if is_item && *item_indent.get_or_insert(ind) == ind {
            if item.is_some() {
                break;
            }
            if items == index {
                if field.is_empty() || line.contains(&format!("{field}:")) {
                    return Some(i + 1);
                }
                item = Some(i);
            }
            items += 1;
        } else if item.is_some() && !field.is_empty() && is_key_line(line, field) {
            return Some(i + 1);
        }
    }
    item.map(|at| at + 1).or(Some(list_line))
}

/// Fresh copies of the scenario's measurement plug-ins (a JSON round trip through their
/// typetag registration, so every run starts from the configuration, not from a used model).
pub fn measurements_of(
    l: &LoadedScenario,
) -> Result<Vec<Box<dyn measurements::InsMeasurement>>, ScenarioError> {
    l.scenario
        .measurements
        .iter()
        .map(|m| {
            let v = serde_json::to_value(m)
                .map_err(|e| ScenarioError::Other(format!("measurement '{}': {e}", m.name())))?;
            serde_json::from_value(v)
                .map_err(|e| ScenarioError::Other(format!("measurement '{}': {e}", m.name())))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_folded() {
        assert_eq!(normalize(Path::new("scenarios/kingston/../../data/x.txt")), PathBuf::from("data/x.txt"));
        assert_eq!(normalize(Path::new("../a/./b")), PathBuf::from("../a/b"));
        assert_eq!(normalize(Path::new("/x/../y")), PathBuf::from("/y"));
    }

    #[test]
    fn locates_nested_keys_and_list_items() {
        let text = "name: x\nimu_model:\n  arw: 1\n  corr_time_h: 0\ninitial:\n  std:\n    position_ned_m: [0, 1, 1]\nmeasurements:\n  - gnss_position: {}\n  - gnss_velocity:\n      std_scale: -1\ntime: { start_s: 5 }\n";
        assert_eq!(locate_key(text, "imu_model.corr_time_h"), Some(4));
        assert_eq!(locate_key(text, "initial.std.position_ned_m"), Some(7));
        assert_eq!(locate_list_item(text, "measurements", 1), Some(10));
        assert_eq!(locate_key(text, "time.start_s"), Some(12));
        assert_eq!(locate_path(text, "measurements[1].gnss_velocity"), Some(10));
        assert_eq!(locate_path(text, "measurements[1].std_scale"), Some(11));
        assert_eq!(locate_path(text, "measurements[0]"), Some(9));
        let sim = "trajectory:\n  ramp_s: 1\n  segments:\n    - static: { duration_s: 20 }\n    - accelerate:\n        duration_s: 10\n        accel_mps2: 1\n    - turn: { duration_s: 0, yaw_rate_deg_per_s: 3 }\nimu: { rate_hz: 100 }\n";
        assert_eq!(locate_path(sim, "trajectory.segments[2].duration_s"), Some(8));
        assert_eq!(locate_path(sim, "trajectory.segments[1].accel_mps2"), Some(7));
        assert_eq!(locate_path(sim, "trajectory.segments[0].static"), Some(4));
        assert_eq!(locate_path(sim, "imu.rate_hz"), Some(9));
        assert_eq!(locate_path(sim, "trajectory.ramp_s"), Some(2));
    }
}
