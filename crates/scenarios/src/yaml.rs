//! The one module that touches the YAML crate. navfuse reads YAML through [`from_str`] and
//! writes it through [`to_string`]; swapping the YAML implementation (today `yaml_serde`, the
//! YAML organisation's maintained serde_yaml) means editing this file only.

/// A YAML parse or schema error with its location.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct YamlError {
    /// 1-based line, when the parser knows it.
    pub line: Option<usize>,
    /// 1-based column, when the parser knows it.
    pub column: Option<usize>,
    /// The message without the " at line L column C" suffix.
    pub message: String,
}

impl std::fmt::Display for YamlError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.line, self.column) {
            (Some(l), Some(c)) => write!(f, "{} (line {l}, column {c})", self.message),
            _ => write!(f, "{}", self.message),
        }
    }
}

/// A parsed YAML document of unknown shape.
pub type Value = yaml_serde::Value;

fn convert(e: yaml_serde::Error) -> YamlError {
    let mut message = e.to_string();
    if let Some(i) = message.rfind(" at line ") {
        message.truncate(i);
    }
    YamlError { line: e.location().map(|l| l.line()), column: e.location().map(|l| l.column()), message }
}

/// Parses YAML text into `T` (unknown keys are rejected by the types that deny them).
pub fn from_str<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, YamlError> {
    yaml_serde::from_str(text).map_err(convert)
}

/// Serialises `T` to YAML text.
pub fn to_string<T: serde::Serialize>(value: &T) -> Result<String, YamlError> {
    yaml_serde::to_string(value).map_err(convert)
}
