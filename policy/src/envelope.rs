use serde::Deserialize;
use toml::Spanned;

use crate::error::PolicyError;
use crate::toml_util::{line_of, read_toml};

/// The code of a request refused because it lies outside the cell's envelope.
pub const OUTSIDE_ENVELOPE: &str = "request-outside-envelope";

/// What one plan request to this cell may hold (`envelope.toml`). The host refuses a request
/// beyond it before any run; the gates generate requests across all of it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Envelope {
    /// Largest request document, bytes (at most the runner's `request_bytes`).
    pub max_bytes: u64,
    /// Objects in `scene.objects`.
    pub max_objects: usize,
    /// Frames in `scene.frames`.
    pub max_frames: usize,
    /// Results in `history`.
    pub max_history: usize,
    /// Entries of `notes`.
    pub max_notes: usize,
    /// Bytes of one note's text.
    pub max_note_bytes: usize,
    /// Entries of `approvals`.
    pub max_approvals: usize,
    /// Entries of `task.prohibitions`.
    pub max_prohibitions: usize,
    /// Objects named by one prohibition.
    pub max_prohibition_args: usize,
    /// Entries of `skills`.
    pub max_skills: usize,
    /// When set, the `name@version` ids an offered skill must be one of (the registry's).
    pub offered_skills: Option<Vec<String>>,
}

/// The sizes of one request, as the envelope measures them (the caller counts them from the
/// parsed document, so this crate needs no document types).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RequestShape {
    /// Document bytes.
    pub bytes: u64,
    /// `scene.objects`.
    pub objects: usize,
    /// `scene.frames`.
    pub frames: usize,
    /// `history`.
    pub history: usize,
    /// `notes`.
    pub notes: usize,
    /// The longest note text, bytes.
    pub longest_note_bytes: usize,
    /// `approvals`.
    pub approvals: usize,
    /// `task.prohibitions`.
    pub prohibitions: usize,
    /// The most objects one prohibition names.
    pub widest_prohibition: usize,
    /// The offered skills as `name@version`.
    pub skills: Vec<String>,
}

/// A request outside the envelope: the field and a one-line cause.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{OUTSIDE_ENVELOPE}: {message}")]
pub struct EnvelopeViolation {
    field: &'static str,
    message: String,
}

impl EnvelopeViolation {
    /// The request field beyond the envelope, e.g. `scene.objects`.
    pub fn field(&self) -> &'static str {
        self.field
    }

    /// The cause on one line, e.g. ``scene.objects holds 40 entries, the envelope allows 16``.
    pub fn message(&self) -> &str {
        &self.message
    }

    /// Always [`OUTSIDE_ENVELOPE`].
    pub fn code(&self) -> &'static str {
        OUTSIDE_ENVELOPE
    }
}

impl Envelope {
    /// Admits `shape` or names the first field beyond the envelope (in document order).
    pub fn admit(&self, shape: &RequestShape) -> Result<(), EnvelopeViolation> {
        let over = |field: &'static str, what: &str, n: u64, max: u64| {
            Err(EnvelopeViolation {
                field,
                message: format!(
                    "`{field}` holds {n} {what}, the envelope (envelope.toml) allows {max}"
                ),
            })
        };
        let u = |n: usize| u64::try_from(n).unwrap_or(u64::MAX);
        if shape.bytes > self.max_bytes {
            return over("request", "bytes", shape.bytes, self.max_bytes);
        }
        let counts: [(&'static str, &str, usize, usize); 9] = [
            (
                "task.prohibitions",
                "entries",
                shape.prohibitions,
                self.max_prohibitions,
            ),
            (
                "task.prohibitions[].args",
                "objects in one prohibition",
                shape.widest_prohibition,
                self.max_prohibition_args,
            ),
            ("scene.frames", "entries", shape.frames, self.max_frames),
            ("scene.objects", "entries", shape.objects, self.max_objects),
            ("skills", "entries", shape.skills.len(), self.max_skills),
            ("approvals", "entries", shape.approvals, self.max_approvals),
            ("history", "entries", shape.history, self.max_history),
            ("notes", "entries", shape.notes, self.max_notes),
            (
                "notes[].text",
                "bytes in one note",
                shape.longest_note_bytes,
                self.max_note_bytes,
            ),
        ];
        for (field, what, n, max) in counts {
            if n > max {
                return over(field, what, u(n), u(max));
            }
        }
        if let Some(allowed) = &self.offered_skills
            && let Some(s) = shape.skills.iter().find(|s| !allowed.contains(s))
        {
            return Err(EnvelopeViolation {
                field: "skills",
                message: format!(
                    "`skills` offers `{s}`, which is not a registry skill at a registry version"
                ),
            });
        }
        Ok(())
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEnvelope {
    request: RawRequest,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRequest {
    max_bytes: Spanned<i64>,
    max_objects: Spanned<i64>,
    max_frames: Spanned<i64>,
    max_history: Spanned<i64>,
    max_notes: Spanned<i64>,
    max_note_bytes: Spanned<i64>,
    max_approvals: Spanned<i64>,
    max_prohibitions: Spanned<i64>,
    max_prohibition_args: Spanned<i64>,
    max_skills: Spanned<i64>,
    offered_skills_in_registry: bool,
}

/// Reads `envelope.toml`: every count at least 1, `max_bytes` at most the runner's
/// `request_bytes`, `max_skills` at least the registry's distinct skill names (else the
/// registry view could not be offered whole).
pub(crate) fn parse(
    file: &str,
    text: &str,
    request_bytes: u64,
    registry: &[String],
) -> Result<Envelope, PolicyError> {
    let raw: RawEnvelope = read_toml(file, text)?;
    let r = &raw.request;
    let err = |v: &Spanned<i64>, field: &str, why: &str| {
        PolicyError::field(file, line_of(text, v.span().start), field, why)
    };
    let count = |v: &Spanned<i64>, field: &str, max: i64| -> Result<usize, PolicyError> {
        let x = *v.get_ref();
        if (1..=max).contains(&x) {
            Ok(usize::try_from(x).unwrap_or(0))
        } else {
            Err(err(v, field, &format!("must be an integer in [1, {max}]")))
        }
    };
    let max_bytes = *r.max_bytes.get_ref();
    let limit = i64::try_from(request_bytes).unwrap_or(i64::MAX);
    if !(1024..=limit).contains(&max_bytes) {
        return Err(err(
            &r.max_bytes,
            "request.max_bytes",
            &format!("must be an integer in [1024, {limit}] (runner.toml `limits.request_bytes`)"),
        ));
    }
    let mut names: Vec<&str> = registry
        .iter()
        .map(|id| id.split('@').next().unwrap_or(id))
        .collect();
    names.sort_unstable();
    names.dedup();
    let max_skills = count(&r.max_skills, "request.max_skills", 1024)?;
    if max_skills < names.len() {
        return Err(err(
            &r.max_skills,
            "request.max_skills",
            &format!(
                "is below the registry's {} skills: the registry view could not be offered",
                names.len()
            ),
        ));
    }
    Ok(Envelope {
        max_bytes: u64::try_from(max_bytes).unwrap_or(0),
        max_objects: count(&r.max_objects, "request.max_objects", 4096)?,
        max_frames: count(&r.max_frames, "request.max_frames", 4096)?,
        max_history: count(&r.max_history, "request.max_history", 65_536)?,
        max_notes: count(&r.max_notes, "request.max_notes", 4096)?,
        max_note_bytes: count(&r.max_note_bytes, "request.max_note_bytes", 1 << 20)?,
        max_approvals: count(&r.max_approvals, "request.max_approvals", 4096)?,
        max_prohibitions: count(&r.max_prohibitions, "request.max_prohibitions", 4096)?,
        max_prohibition_args: count(
            &r.max_prohibition_args,
            "request.max_prohibition_args",
            4096,
        )?,
        max_skills,
        offered_skills: r.offered_skills_in_registry.then(|| registry.to_vec()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn builtin() -> Envelope {
        crate::Policies::builtin().unwrap().envelope
    }

    fn shape() -> RequestShape {
        RequestShape {
            bytes: 3000,
            objects: 2,
            frames: 1,
            history: 0,
            notes: 1,
            longest_note_bytes: 40,
            approvals: 1,
            prohibitions: 1,
            widest_prohibition: 1,
            skills: vec!["insert_part@2.3.1".to_owned()],
        }
    }

    #[test]
    fn admits_inside_and_names_the_first_field_beyond() {
        let e = builtin();
        assert_eq!(e.admit(&shape()), Ok(()));
        let at_max = RequestShape {
            objects: e.max_objects,
            history: e.max_history,
            notes: e.max_notes,
            longest_note_bytes: e.max_note_bytes,
            bytes: e.max_bytes,
            ..shape()
        };
        assert_eq!(e.admit(&at_max), Ok(()));
        let v = e
            .admit(&RequestShape {
                objects: e.max_objects + 1,
                ..shape()
            })
            .unwrap_err();
        assert_eq!(v.field(), "scene.objects");
        assert_eq!(v.code(), OUTSIDE_ENVELOPE);
        let msg = v.to_string();
        assert!(
            msg.starts_with("request-outside-envelope: `scene.objects` holds 17"),
            "{msg}"
        );
        assert!(!msg.contains('\n'));
        for (s, field) in [
            (
                RequestShape {
                    bytes: e.max_bytes + 1,
                    ..shape()
                },
                "request",
            ),
            (
                RequestShape {
                    history: e.max_history + 1,
                    ..shape()
                },
                "history",
            ),
            (
                RequestShape {
                    longest_note_bytes: e.max_note_bytes + 1,
                    ..shape()
                },
                "notes[].text",
            ),
            (
                RequestShape {
                    widest_prohibition: e.max_prohibition_args + 1,
                    ..shape()
                },
                "task.prohibitions[].args",
            ),
            (
                RequestShape {
                    skills: vec!["insert_part@9.9.9".to_owned()],
                    ..shape()
                },
                "skills",
            ),
        ] {
            assert_eq!(e.admit(&s).unwrap_err().field(), field);
        }
    }
}
