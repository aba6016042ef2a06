//! Scenario text for the Python API: a file read as the CLI reads it (a KF-GINS
//! configuration converted), overrides of dotted keys, and the parse.

use scenarios::error::ScenarioError;
use scenarios::LoadedScenario;
use serde_json::Value;
use std::path::Path;

/// The scenario text of `path` and the warnings of its loading: a scenario file as it is, a
/// KF-GINS configuration converted into a scenario (as `navfuse run` does).
pub fn load_text(path: &Path) -> Result<(String, Vec<String>), ScenarioError> {
    if scenarios::import::is_kfgins_file(path)? {
        let (loaded, mut warnings) = scenarios::import::load_kfgins(path)?;
        warnings.extend(scenarios::import::kfgins_path_notes(&loaded));
        Ok((scenarios::load::to_yaml_string(&loaded.scenario)?, warnings))
    } else {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
            file: path.to_path_buf(),
            message: format!("cannot read scenario: {e}"),
        })?;
        Ok((text, Vec::new()))
    }
}

/// Sets `dotted` (`time.end_s`, `measurements.0.gnss_position.gate_probability`) to `value` in a
/// scenario tree, creating missing mappings; a list index must exist.
fn set_dotted(root: &mut Value, dotted: &str, value: Value) -> Result<(), String> {
    let mut node = root;
    let keys: Vec<&str> = dotted.split('.').collect();
    for (i, key) in keys.iter().enumerate() {
        let last = i + 1 == keys.len();
        node = match node {
            Value::Array(items) => {
                let n = items.len();
                let k: usize =
                    key.parse().map_err(|_| format!("override {dotted}: {key:?} is not a list index"))?;
                items
                    .get_mut(k)
                    .ok_or_else(|| format!("override {dotted}: index {k} out of range (list of {n})"))?
            }
            Value::Object(map) => map.entry(key.to_string()).or_insert(if last {
                Value::Null
            } else {
                Value::Object(Default::default())
            }),
            Value::Null => {
                *node = Value::Object(Default::default());
                match node {
                    Value::Object(map) => map.entry(key.to_string()).or_insert(Value::Null),
                    _ => unreachable!("just set to a mapping"),
                }
            }
            _ => return Err(format!("override {dotted}: {key:?} is inside a value that is not a mapping")),
        };
    }
    *node = value;
    Ok(())
}

/// The scenario text with the overrides (a JSON object of dotted keys → values) applied; the
/// text unchanged without overrides (so that messages name the lines of the file).
pub fn with_overrides(
    anchor: &Path,
    text: &str,
    overrides_json: Option<&str>,
) -> Result<String, ScenarioError> {
    let Some(json) = overrides_json else { return Ok(text.to_string()) };
    let overrides: serde_json::Map<String, Value> =
        serde_json::from_str(json).map_err(|e| ScenarioError::Other(format!("overrides: {e}")))?;
    if overrides.is_empty() {
        return Ok(text.to_string());
    }
    let mut tree: Value = scenarios::load::from_yaml_str(anchor, text)?;
    for (k, v) in overrides {
        set_dotted(&mut tree, &k, v).map_err(ScenarioError::Other)?;
    }
    scenarios::load::to_yaml_string(&tree)
}

/// Parses and validates scenario text anchored at `anchor` (relative paths and messages).
pub fn parse(anchor: &Path, text: &str) -> Result<LoadedScenario, ScenarioError> {
    scenarios::parse_scenario(anchor, text)
}
