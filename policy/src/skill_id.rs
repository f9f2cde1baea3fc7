//! The one `name@version` rule: a skill id as `--skill` takes it and the promotion registry
//! records it, and the one version rule every versioned policy uses (the cell registry's skill
//! versions, `recovery.toml`'s `version`).
//!
//! A version is a [semantic version](https://semver.org) as the `semver` crate parses it:
//! `MAJOR.MINOR.PATCH`, each a number without a leading zero, with an optional `-PRERELEASE`
//! and `+BUILD`. So `1.0` and `01.2.3` are refused, each with one line saying why. A name is
//! lowercase words joined by single `_` or `-`. Both are at most 64 characters and made of
//! ASCII letters, digits, `.`, `_`, `-` and `+` only, so neither can ever name a path.
//!
//! ```
//! use policy::SkillId;
//! let id: SkillId = "tabletop-planner@1.2.0-rc.1".parse().unwrap();
//! assert_eq!((id.name.as_str(), id.version.as_str()), ("tabletop-planner", "1.2.0-rc.1"));
//! assert_eq!(id.to_string(), "tabletop-planner@1.2.0-rc.1");
//! let e = SkillId::parse("planner@1.0").unwrap_err().to_string();
//! assert!(e.starts_with("invalid skill `planner@1.0`: the version must be"), "{e}");
//! assert!(policy::skill_id::check_version("01.2.3").is_err());
//! ```

use std::fmt;
use std::str::FromStr;

use serde::Serialize;

/// The longest name, and the longest version, accepted.
pub const MAX_LEN: usize = 64;

/// A skill id `NAME@VERSION`, validated so it can never name a path.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub struct SkillId {
    /// `[a-z][a-z0-9]*` words joined by single `_` or `-`, at most 64 characters.
    pub name: String,
    /// A semantic version ([`check_version`]), at most 64 characters.
    pub version: String,
}

/// Why a text is not a skill id (one line, naming the text).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("invalid skill `{input}`: {problem}")]
pub struct SkillIdError {
    /// The text refused.
    pub input: String,
    /// What is wrong with it.
    pub problem: SkillIdProblem,
}

/// What is wrong with a skill id.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SkillIdProblem {
    /// There is no `@`.
    #[error("expected NAME@VERSION")]
    NoVersion,
    /// The name breaks the name rule.
    #[error("the name must be lowercase letters and digits joined by single `_` or `-`")]
    Name,
    /// The version is not a semantic version.
    #[error("the version must be {VERSION_FORM}: {0}")]
    Version(VersionError),
}

/// What a version is, for messages.
pub const VERSION_FORM: &str =
    "a semantic version `MAJOR.MINOR.PATCH` (optionally `-PRERELEASE` and `+BUILD`)";

/// Why a text is not a version: one line.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum VersionError {
    /// Longer than [`MAX_LEN`].
    #[error("longer than {MAX_LEN} characters")]
    TooLong,
    /// What the semver parser found (`unexpected end of input while parsing minor version
    /// number`, `invalid leading zero in major version number`, …).
    #[error("{0}")]
    NotSemver(String),
}

/// Checks that `version` is a semantic version of at most [`MAX_LEN`] characters and returns
/// it parsed.
pub fn check_version(version: &str) -> Result<semver::Version, VersionError> {
    if version.len() > MAX_LEN {
        return Err(VersionError::TooLong);
    }
    semver::Version::parse(version).map_err(|e| VersionError::NotSemver(e.to_string()))
}

/// Whether `name` is a skill name: lowercase words of letters and digits, the first starting
/// with a letter, joined by single `_` or `-`, at most [`MAX_LEN`] characters.
pub fn is_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= MAX_LEN
        && name.starts_with(|c: char| c.is_ascii_lowercase())
        && name.split(['_', '-']).all(|w| {
            !w.is_empty()
                && w.bytes()
                    .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit())
        })
}

impl SkillId {
    /// Parses `NAME@VERSION`.
    pub fn parse(text: &str) -> Result<SkillId, SkillIdError> {
        let refuse = |problem| SkillIdError {
            input: text.to_owned(),
            problem,
        };
        let (name, version) = text
            .split_once('@')
            .ok_or_else(|| refuse(SkillIdProblem::NoVersion))?;
        if !is_name(name) {
            return Err(refuse(SkillIdProblem::Name));
        }
        check_version(version).map_err(|e| refuse(SkillIdProblem::Version(e)))?;
        Ok(SkillId {
            name: name.to_owned(),
            version: version.to_owned(),
        })
    }

    /// `name@version`.
    pub fn id(&self) -> String {
        self.to_string()
    }
}

impl FromStr for SkillId {
    type Err = SkillIdError;

    fn from_str(s: &str) -> Result<SkillId, SkillIdError> {
        SkillId::parse(s)
    }
}

impl fmt::Display for SkillId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}@{}", self.name, self.version)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn semantic_versions_are_accepted() {
        for v in [
            "0.0.0",
            "1.0.0",
            "10.20.30",
            "1.1.0-flawed",
            "1.0.0-rc.1",
            "1.0.0-alpha-1",
            "1.0.0+build.7",
            "1.0.0-rc.1+sha.5114f85",
            "18446744073709551615.0.0",
        ] {
            let parsed = check_version(v).unwrap();
            assert_eq!(parsed.to_string(), v);
            let id = SkillId::parse(&format!("planner@{v}")).unwrap();
            assert_eq!(id.version, v);
        }
    }

    #[test]
    fn other_versions_are_refused_with_one_line_saying_why() {
        for (v, why) in [
            (
                "1.0",
                "unexpected end of input while parsing minor version number",
            ),
            (
                "1",
                "unexpected end of input while parsing major version number",
            ),
            ("01.2.3", "invalid leading zero in major version number"),
            ("1.02.3", "invalid leading zero in minor version number"),
            (
                "1.2.3.4",
                "unexpected character '.' after patch version number",
            ),
            (
                "v1.2.3",
                "unexpected character 'v' while parsing major version number",
            ),
            (
                "1.2.3-",
                "empty identifier segment in pre-release identifier",
            ),
            ("1.2.3-01", "invalid leading zero in pre-release identifier"),
            ("", "empty string, expected a semver version"),
            (
                " 1.2.3",
                "unexpected character ' ' while parsing major version number",
            ),
            (
                "1.0.0/../x",
                "unexpected character '/' after patch version number",
            ),
            (
                "..",
                "unexpected character '.' while parsing major version number",
            ),
        ] {
            let e = check_version(v).unwrap_err();
            assert_eq!(e.to_string(), why, "{v}");
            let text = SkillId::parse(&format!("planner@{v}"))
                .unwrap_err()
                .to_string();
            assert_eq!(
                text,
                format!("invalid skill `planner@{v}`: the version must be {VERSION_FORM}: {why}")
            );
            assert!(!text.contains('\n'), "{text}");
        }
        let long = format!("1.0.0-{}", "a".repeat(MAX_LEN));
        assert_eq!(check_version(&long), Err(VersionError::TooLong));
    }

    #[test]
    fn names_follow_one_rule() {
        for ok in ["a", "echo", "tabletop-planner", "insert_part", "a1-b2_c3"] {
            assert!(is_name(ok), "{ok}");
        }
        for bad in [
            "", "A", "1a", "-a", "a-", "a__b", "a-_b", "a/b", "..", "plan%2e", "ünï",
        ] {
            assert!(!is_name(bad), "{bad}");
            let e = SkillId::parse(&format!("{bad}@1.0.0")).unwrap_err();
            assert_eq!(e.problem, SkillIdProblem::Name, "{bad}");
        }
        assert!(is_name(&"a".repeat(MAX_LEN)));
        assert!(!is_name(&"a".repeat(MAX_LEN + 1)));
        let e = SkillId::parse("planner").unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid skill `planner`: expected NAME@VERSION"
        );
        let id: SkillId = "echo@1.0.0".parse().unwrap();
        assert_eq!(id.id(), "echo@1.0.0");
        assert_eq!(
            serde_json::to_value(&id).unwrap(),
            serde_json::json!({"name": "echo", "version": "1.0.0"})
        );
    }
}
