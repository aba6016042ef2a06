//! Reading a scenario's named data sources (`data.sources`): each file is read once, before
//! the filter starts, by its registered format (`measurements::sources`), and handed to every
//! plug-in's `attach` in [`measurements::SensorData::sources`]. A bad file stops the run with
//! the format's `file:line: field` message under the source's key.

use crate::load::LoadedScenario;
use crate::ScenarioError;
use measurements::sources::{find_format, format_names, NamedSources};

/// Reads every `data.sources` entry of the scenario (paths relative to the scenario file,
/// `${NAVFUSE_DATA}` expanded).
pub fn read_named_sources(l: &LoadedScenario) -> Result<NamedSources, ScenarioError> {
    let mut out = NamedSources::default();
    let base = l.base_dir();
    for (name, src) in &l.scenario.data.sources {
        let key = format!("data.sources.{name}");
        let format = find_format(&src.format).ok_or_else(|| {
            l.invalid(
                &key,
                format!("unknown source format '{}' (registered: {})", src.format, format_names().join(", ")),
            )
        })?;
        let path = data_location::expand(&src.path, &[base.as_path()])
            .map_err(|e| l.invalid(&key, e.to_string()))?;
        let data = (format.read)(&l.resolve(&path)).map_err(|e| l.invalid(&key, e))?;
        out.insert(name, format.produces, data);
    }
    Ok(out)
}
