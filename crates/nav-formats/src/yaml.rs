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
    let (message, inner) = tidy(&e.to_string());
    let outer = e.location().map(|l| (l.line(), l.column()));
    let at = inner.or(outer);
    YamlError { line: at.map(|l| l.0), column: at.map(|l| l.1), message }
}

/// An error raised inside a value that a custom deserialiser reads (a measurement entry,
/// its plug-in, a decorator) comes back wrapped once per level, each wrapper adding the path
/// it knows and its own " at line L column C": `a[0]: a[0].b: a[0].b.c: unknown field … at
/// line 72 column 27 at line 72 column 25 at line 72 column 7`. This keeps the longest path
/// (the innermost, which contains the others) and the first location (the innermost, the
/// offending key itself): `a[0].b.c: unknown field …`, line 72, column 27.
fn tidy(raw: &str) -> (String, Option<(usize, usize)>) {
    // The " at line L column C" suffixes, innermost first.
    let mut body = raw;
    let mut locations = Vec::new();
    while let Some(i) = body.rfind(" at line ") {
        let tail = &body[i + " at line ".len()..];
        let mut parts = tail.split(" column ");
        let line = parts.next().and_then(|l| l.trim().parse::<usize>().ok());
        let column = parts.next().and_then(|c| c.trim().parse::<usize>().ok());
        match (line, column, parts.next()) {
            (Some(l), Some(c), None) => {
                locations.push((l, c));
                body = &body[..i];
            }
            _ => break,
        }
    }
    let first = locations.last().copied();
    // Leading "path: " prefixes: keep the last (the longest) of those that nest.
    let is_path = |p: &str| {
        !p.is_empty() && !p.contains(' ') && p.chars().all(|c| c.is_alphanumeric() || "_.[]-".contains(c))
    };
    let mut rest = body;
    let mut path: Option<&str> = None;
    while let Some(i) = rest.find(": ") {
        let head = &rest[..i];
        if !is_path(head) || path.is_some_and(|p| !head.starts_with(p)) {
            break;
        }
        path = Some(head);
        rest = &rest[i + 2..];
    }
    let message = match path {
        Some(p) => format!("{p}: {rest}"),
        None => rest.to_string(),
    };
    (message, first)
}

/// Parses YAML text into `T` (unknown keys are rejected by the types that deny them).
///
/// A leading UTF-8 byte-order mark is skipped. Text nested deeper than [`MAX_DEPTH`] is
/// rejected before parsing ([`check_depth`]: the parser takes quadratic time on deep
/// nesting, 118 s for 100,000 `[`). A duplicate key is reported at its second occurrence.
pub fn from_str<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, YamlError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    check_depth(text)?;
    yaml_serde::from_str(text).map_err(|e| duplicate_at_its_line(text, convert(e)))
}

/// The deepest nesting accepted: the YAML deserialiser's own recursion limit, so that no
/// document it would accept is refused.
pub const MAX_DEPTH: usize = 128;

/// Rejects text whose flow collections (`[`, `{`) or block sequences on one line (`- - -`)
/// nest deeper than [`MAX_DEPTH`], in one pass over the text (quoted scalars and comments
/// skipped), with the line where the limit is crossed.
pub fn check_depth(text: &str) -> Result<(), YamlError> {
    let too_deep = |line: usize, column: usize| YamlError {
        line: Some(line),
        column: Some(column),
        message: format!("nesting deeper than {MAX_DEPTH} levels"),
    };
    let mut flow = 0usize;
    // Inside a quoted scalar: its quote character (quoted scalars may span lines).
    let mut quote: Option<u8> = None;
    for (i, line) in text.lines().enumerate() {
        let b = line.as_bytes();
        let mut dashes = 0usize;
        let mut at_line_start = true;
        let mut prev = b' ';
        // The last byte that is not white space on this line, outside quotes (0: none yet).
        let mut last = 0u8;
        let mut k = 0;
        while k < b.len() {
            let c = b[k];
            if let Some(q) = quote {
                if q == b'"' && c == b'\\' {
                    k += 2;
                    continue;
                }
                if c == q {
                    quote = None;
                }
            } else {
                // A quote opens a scalar only where a scalar can start.
                let after_sep = matches!(prev, b' ' | b'\t' | b'[' | b'{' | b',' | b':')
                    && matches!(last, 0 | b':' | b'[' | b'{' | b',' | b'-' | b'?');
                match c {
                    b'#' if matches!(prev, b' ' | b'\t') => break,
                    b'"' | b'\'' if after_sep => quote = Some(c),
                    // A flow collection starts where a scalar could (in block context a
                    // `[` inside a plain scalar, `x[y`, is text), or anywhere inside one.
                    b'[' | b'{' if after_sep || flow > 0 => {
                        flow += 1;
                        if flow > MAX_DEPTH {
                            return Err(too_deep(i + 1, k + 1));
                        }
                    }
                    b']' | b'}' => flow = flow.saturating_sub(1),
                    b'-' if at_line_start && matches!(b.get(k + 1), None | Some(b' ' | b'\t')) => {
                        dashes += 1;
                        if dashes + flow > MAX_DEPTH {
                            return Err(too_deep(i + 1, k + 1));
                        }
                    }
                    b' ' | b'\t' => {}
                    _ => at_line_start = false,
                }
                if !matches!(c, b' ' | b'\t') {
                    last = c;
                }
            }
            prev = c;
            k += 1;
        }
    }
    Ok(())
}

/// For a "duplicate field `k`" (or "duplicate entry") error, which the parser reports at the
/// start of the mapping, the line of the duplicate itself: the second `k:` at one
/// indentation after the reported line with no line indented less in between.
fn duplicate_at_its_line(text: &str, mut e: YamlError) -> YamlError {
    let Some(key) = duplicate_key(&e.message) else { return e };
    let from = e.line.unwrap_or(1).saturating_sub(1);
    let mut seen: Vec<usize> = Vec::new();
    for (i, line) in text.lines().enumerate().skip(from) {
        let body = line.trim_start_matches([' ', '-']);
        if body.is_empty() || body.starts_with('#') {
            continue;
        }
        let indent = line.len() - body.len();
        seen.retain(|&d| d <= indent);
        let is_key = body.strip_prefix(key).is_some_and(|r| r.trim_start().starts_with(':'))
            || body.strip_prefix(&format!("\"{key}\"")).is_some_and(|r| r.trim_start().starts_with(':'));
        if is_key {
            if seen.contains(&indent) {
                e.line = Some(i + 1);
                e.column = Some(indent + 1);
                return e;
            }
            seen.push(indent);
        }
    }
    e
}

/// The key of a duplicate-key message (`duplicate field `k``, `duplicate entry with key "k"`).
fn duplicate_key(message: &str) -> Option<&str> {
    let i = message.find("duplicate field `").map(|i| i + "duplicate field `".len());
    if let Some(i) = i {
        return message[i..].split('`').next();
    }
    let i = message.find("duplicate entry with key \"")? + "duplicate entry with key \"".len();
    message[i..].split('"').next()
}

/// Serialises `T` to YAML text.
pub fn to_string<T: serde::Serialize>(value: &T) -> Result<String, YamlError> {
    yaml_serde::to_string(value).map_err(convert)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaml_deep_nesting_is_rejected_at_its_line() {
        // 100,000 nested `[` in a scenario: `scenarios/tests/yaml_scenario_errors.rs`.
        let e = from_str::<Value>(&format!("name: x\ndata: {}\n", "[ ".repeat(100_000))).err();
        assert_eq!(e.as_ref().and_then(|e| e.line), Some(2), "{e:?}");
        // Block sequences on one line, flow mappings.
        let e = from_str::<Value>(&format!("a:\n  {}x\n", "- ".repeat(50_000))).err();
        assert_eq!(e.as_ref().and_then(|e| e.line), Some(2), "{e:?}");
        let e = from_str::<Value>(&"{a: ".repeat(50_000)).err();
        assert_eq!(e.as_ref().and_then(|e| e.line), Some(1), "{e:?}");
    }

    #[test]
    fn yaml_depth_check_accepts_what_the_parser_accepts() {
        // 100 levels, brackets inside quotes and comments, `[` inside plain scalars.
        let deep = format!("a: {}1{}\n", "[".repeat(100), "]".repeat(100));
        assert!(from_str::<Value>(&deep).is_ok());
        let quoted = format!(
            "a: \"{}\"\nb: '{}'  # {}\nc: x[y\nd: [\"]\", ']']\n",
            "[".repeat(500),
            "{".repeat(500),
            "[".repeat(500)
        );
        let v = from_str::<Value>(&quoted).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(v.get("c").and_then(Value::as_str), Some("x[y"));
        let plain: String = (0..300).map(|k| format!("k{k}: x[y{{z\n")).collect();
        assert!(check_depth(&plain).is_ok());
        // One level more than the deserialiser's limit is refused either way.
        let too_deep = format!("a: {}1{}\n", "[".repeat(MAX_DEPTH + 1), "]".repeat(MAX_DEPTH + 1));
        assert!(from_str::<Value>(&too_deep).is_err());
    }

    #[test]
    fn nested_errors_keep_the_innermost_path_and_location() {
        let raw = "measurements[0]: measurements[0].gnss_position: measurements[0].gnss_position.correlated_error: \
                   measurements[0].gnss_position.correlated_error: unknown field `horizontal_std`, expected one of \
                   `horizontal_std_m` at line 72 column 27 at line 72 column 25 at line 72 column 7";
        let (m, at) = tidy(raw);
        assert_eq!(
            m,
            "measurements[0].gnss_position.correlated_error: unknown field `horizontal_std`, expected one of \
             `horizontal_std_m`"
        );
        assert_eq!(at, Some((72, 27)));
        // One level: unchanged but for the location.
        assert_eq!(
            tidy("name: invalid type: map at line 3 column 1"),
            ("name: invalid type: map".into(), Some((3, 1)))
        );
        // A message with ": " that is not a path prefix is left alone.
        assert_eq!(tidy("invalid value: 3, expected a string").0, "invalid value: 3, expected a string");
        // Through the parser: a nested unknown key is reported at its own line.
        #[derive(Debug, serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        #[allow(dead_code)]
        struct Inner {
            a: f64,
        }
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct Outer {
            x: Vec<Inner>,
        }
        let e = from_str::<Outer>("x:\n  - a: 1\n  - b: 2\n").unwrap_err();
        assert_eq!(e.line, Some(3), "{e}");
        assert!(e.message.starts_with("x[1]: unknown field `b`"), "{e}");
    }

    #[test]
    fn yaml_leading_bom_is_skipped() {
        let v = from_str::<Value>("\u{feff}a: 300000.010000\n").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(v.get("a").and_then(Value::as_f64), Some(300000.01));
    }

    #[test]
    fn yaml_duplicate_keys_are_reported_at_the_duplicate() {
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct Inner {
            x: f64,
            y: f64,
        }
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct Outer {
            name: String,
            inner: Inner,
            other: f64,
        }
        let text = "name: a\ninner:\n  x: 1\n  y: 2\n  x: 3\nother: 4\n";
        let e = from_str::<Outer>(text).err();
        assert_eq!(e.as_ref().and_then(|e| e.line), Some(5), "{e:?}");
        let text = "name: a\ninner:\n  x: 1\n  y: 2\nother: 4\n\n# x\nname: b\n";
        let e = from_str::<Outer>(text).err();
        assert_eq!(e.as_ref().and_then(|e| e.line), Some(8), "{e:?}");
        // Same key in two different mappings is no duplicate; in a Value, the entry's key.
        let e = from_str::<Value>("a:\n  k: 1\nb:\n  k: 2\n  j: 0\n  k: 3\n").err();
        assert_eq!(e.as_ref().and_then(|e| e.line), Some(6), "{e:?}");
        // In a scenario: `scenarios/tests/yaml_scenario_errors.rs`.
    }
}
