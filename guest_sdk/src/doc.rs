//! Strict parsing of documents that cross a trust boundary.
//!
//! Every failure names the JSON path of the offending value and one of a closed set of kinds,
//! which the broker maps to its finding codes and the runner to `invalid-output`.

use std::fmt;

use serde::de::DeserializeOwned;

pub(crate) const WRONG_SCHEMA_PREFIX: &str = "wrong schema version";

/// Why a document was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DocErrorKind {
    /// Not JSON at all (syntax, truncation, invalid UTF-8).
    NotJson,
    /// A field the schema does not declare.
    UnknownField,
    /// A required field is absent.
    MissingField,
    /// A value of the wrong type, range, length or variant (including a bad time).
    InvalidValue,
    /// The `schema` field names another document or version.
    WrongSchema,
    /// `NaN`, `Infinity` or a number too large for a finite double.
    NonFinite,
}

impl DocErrorKind {
    /// The stable kebab-case code (the broker's finding code for the schema family).
    pub fn code(self) -> &'static str {
        match self {
            DocErrorKind::NotJson => "not-json",
            DocErrorKind::UnknownField => "unknown-field",
            DocErrorKind::MissingField => "missing-field",
            DocErrorKind::InvalidValue => "invalid-value",
            DocErrorKind::WrongSchema => "wrong-schema-version",
            DocErrorKind::NonFinite => "non-finite-number",
        }
    }
}

/// A refused document: what kind of problem, where (JSON path), and a one-line reason.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DocError {
    kind: DocErrorKind,
    path: String,
    message: String,
}

impl DocError {
    /// The kind of problem.
    pub fn kind(&self) -> DocErrorKind {
        self.kind
    }

    /// JSON path of the offending value, e.g. `scene.objects[0].pose.value[2]` (`.` for the root).
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The reason, without the path.
    pub fn message(&self) -> &str {
        &self.message
    }
}

impl fmt::Display for DocError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}`: {}", self.path, self.message)
    }
}

impl std::error::Error for DocError {}

/// Parses one document strictly: the whole input must be exactly one JSON value of type `T`.
///
/// Fast path first: serde_json straight into `T` accepts exactly the documents the tracked pass
/// accepts (the same deserializer and the same `T`, without the path bookkeeping), so only a
/// refused document is parsed a second time, with path tracking, to name where and why. On the
/// planners' requests the tracked pass cost about as much as the planning itself.
pub fn from_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, DocError> {
    match serde_json::from_slice(bytes) {
        Ok(v) => Ok(v),
        Err(_) => from_json_tracked(bytes),
    }
}

/// The tracked pass: the value, or the JSON path and kind of the first problem.
fn from_json_tracked<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, DocError> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value: T = match serde_path_to_error::deserialize(&mut de) {
        Ok(v) => v,
        Err(e) => {
            let path = render_path(e.path());
            return Err(classify(bytes, path, e.into_inner()));
        }
    };
    de.end().map_err(|e| classify(bytes, ".".to_owned(), e))?;
    Ok(value)
}

/// Parses a document from a string; see [`from_json`].
pub fn from_json_str<T: DeserializeOwned>(text: &str) -> Result<T, DocError> {
    from_json(text.as_bytes())
}

fn render_path(path: &serde_path_to_error::Path) -> String {
    let mut out = String::new();
    for seg in path.iter() {
        match seg {
            serde_path_to_error::Segment::Seq { index } => {
                out.push_str(&format!("[{index}]"));
            }
            serde_path_to_error::Segment::Map { key }
            | serde_path_to_error::Segment::Enum { variant: key } => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(key);
            }
            serde_path_to_error::Segment::Unknown => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push('?');
            }
        }
    }
    if out.is_empty() { ".".to_owned() } else { out }
}

fn quoted_name(msg: &str) -> Option<&str> {
    let start = msg.find('`')? + 1;
    let len = msg.get(start..)?.find('`')?;
    msg.get(start..start + len)
}

fn join(path: &str, field: &str) -> String {
    if path == "." {
        field.to_owned()
    } else {
        format!("{path}.{field}")
    }
}

/// The path of an unknown `field`: serde_path_to_error already ends the path with the key it
/// was reading (a missing field, by contrast, is not on the path yet).
fn unknown_at(path: &str, field: &str) -> String {
    if path == field || path.ends_with(&format!(".{field}")) {
        path.to_owned()
    } else {
        join(path, field)
    }
}

/// A path or reason is printed on one line: control characters in the input (a key or a value
/// quoted back) are written as escapes, never raw.
pub(crate) fn one_line(text: &str) -> String {
    if !text.chars().any(char::is_control) {
        return text.to_owned();
    }
    text.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_default().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

fn classify(bytes: &[u8], path: String, err: serde_json::Error) -> DocError {
    let mut e = classify_raw(bytes, path, err);
    e.path = one_line(&e.path);
    e.message = one_line(&e.message);
    e
}

fn classify_raw(bytes: &[u8], path: String, err: serde_json::Error) -> DocError {
    use serde_json::error::Category;
    let full = err.to_string();
    // serde_json appends " at line L column C"; keep the reason alone, the path says where.
    let msg = match full.rfind(" at line ") {
        Some(i) => full.get(..i).unwrap_or(&full).to_owned(),
        None => full.clone(),
    };
    let located = format!("{msg} (line {}, column {})", err.line(), err.column());
    match err.classify() {
        Category::Data => {
            if msg.starts_with("unknown field") {
                let field = quoted_name(&msg).unwrap_or("?").to_owned();
                DocError {
                    kind: DocErrorKind::UnknownField,
                    path: unknown_at(&path, &field),
                    message: format!("unknown field `{field}`"),
                }
            } else if msg.starts_with("missing field") {
                let field = quoted_name(&msg).unwrap_or("?").to_owned();
                DocError {
                    kind: DocErrorKind::MissingField,
                    path: join(&path, &field),
                    message: format!("missing field `{field}`"),
                }
            } else if msg.starts_with(WRONG_SCHEMA_PREFIX) {
                DocError {
                    kind: DocErrorKind::WrongSchema,
                    path,
                    message: msg,
                }
            } else {
                DocError {
                    kind: DocErrorKind::InvalidValue,
                    path,
                    message: msg,
                }
            }
        }
        Category::Syntax | Category::Eof | Category::Io => {
            if msg.contains("number out of range")
                || non_finite_token_at(bytes, err.line(), err.column())
            {
                DocError {
                    kind: DocErrorKind::NonFinite,
                    path,
                    message: format!("not a finite number ({located})"),
                }
            } else {
                DocError {
                    kind: DocErrorKind::NotJson,
                    path,
                    message: format!("not JSON: {located}"),
                }
            }
        }
    }
}

/// True when the input holds a `NaN`/`Infinity` token around the error position.
fn non_finite_token_at(bytes: &[u8], line: usize, column: usize) -> bool {
    let Some(text) = bytes.split(|b| *b == b'\n').nth(line.saturating_sub(1)) else {
        return false;
    };
    let from = column.saturating_sub(10);
    let to = (column + 10).min(text.len());
    let window = text.get(from..to).unwrap_or(&[]);
    let window = String::from_utf8_lossy(window);
    ["NaN", "Infinity", "inf", "nan"]
        .iter()
        .any(|t| window.contains(t))
}

#[cfg(test)]
mod tests {
    use super::{from_json, from_json_tracked};
    use crate::{PlanOutput, PlanRequest};

    /// Every one-byte change and every truncation of `doc`: the fast path and the tracked pass
    /// accept exactly the same documents, and on a refusal `from_json` gives the tracked error.
    fn same_acceptance<T: serde::de::DeserializeOwned + PartialEq + std::fmt::Debug>(doc: &[u8]) {
        let mut variants: Vec<Vec<u8>> = (0..doc.len()).map(|n| doc[..n].to_vec()).collect();
        for i in 0..doc.len() {
            for b in [b'"', b'}', b'0', b'x', b' ', b'\\', 0xFF] {
                let mut v = doc.to_vec();
                v[i] = b;
                variants.push(v);
            }
        }
        let mut accepted = 0;
        for v in &variants {
            let fast = serde_json::from_slice::<T>(v);
            let tracked = from_json_tracked::<T>(v);
            assert_eq!(
                fast.is_ok(),
                tracked.is_ok(),
                "fast and tracked passes disagree on {:?}",
                String::from_utf8_lossy(v)
            );
            match (from_json::<T>(v), tracked) {
                (Ok(a), Ok(b)) => {
                    assert_eq!(a, b);
                    accepted += 1;
                }
                (Err(a), Err(b)) => assert_eq!(a, b),
                (a, b) => panic!("from_json {a:?} but tracked {b:?}"),
            }
        }
        // The mutations must exercise both sides (whitespace and digit swaps are often valid).
        assert!(
            accepted > 0 && accepted < variants.len(),
            "{accepted} accepted"
        );
    }

    #[test]
    fn the_fast_path_accepts_exactly_what_the_tracked_pass_accepts() {
        same_acceptance::<PlanRequest>(include_bytes!("../tests/examples/plan-request.json"));
        same_acceptance::<PlanOutput>(include_bytes!("../tests/examples/plan-output.json"));
    }
}
