use thiserror::Error;

/// An invalid or unreadable policy, naming the file, the line (when known) and the field.
#[derive(Debug, Error)]
#[error("{file}{}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct PolicyError {
    file: String,
    line: Option<usize>,
    message: String,
}

impl PolicyError {
    pub(crate) fn io(path: &str, e: &std::io::Error) -> Self {
        Self {
            file: path.to_owned(),
            line: None,
            message: format!("cannot read policy: {e}"),
        }
    }

    pub(crate) fn missing_file(origin: &str, name: &str) -> Self {
        Self {
            file: format!("{origin}/{name}"),
            line: None,
            message: "policy file missing".to_owned(),
        }
    }

    pub(crate) fn syntax(file: &str, line: Option<usize>, message: &str) -> Self {
        Self {
            file: file.to_owned(),
            line,
            message: message.trim().to_owned(),
        }
    }

    /// A validation failure of `field` at `line`.
    pub(crate) fn field(file: &str, line: usize, field: &str, why: impl std::fmt::Display) -> Self {
        Self {
            file: file.to_owned(),
            line: Some(line),
            message: format!("`{field}`: {why}"),
        }
    }

    /// The file named.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// The 1-based line, when known.
    pub fn line(&self) -> Option<usize> {
        self.line
    }
}
