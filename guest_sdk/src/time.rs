//! Instants as they cross the boundary: RFC 3339 with an explicit offset, nothing else.

use std::fmt;

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use time::OffsetDateTime;
use time::format_description::well_known::Rfc3339;

/// An RFC 3339 instant with an explicit UTC offset (`Z` or `±hh:mm`).
///
/// The text is kept exactly as written so a document round-trips byte for byte; comparisons
/// between instants go through [`Timestamp::unix_nanos`], never through the text.
#[derive(Clone, PartialEq, Eq, Hash)]
pub struct Timestamp {
    text: String,
    nanos: i128,
    offset_seconds: i32,
}

/// Why a string is not an acceptable instant.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TimestampError {
    text: String,
}

impl fmt::Display for TimestampError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "invalid time `{}`: expected RFC 3339 with an offset, e.g. `2026-07-16T10:22:31.450+09:00`",
            crate::doc::one_line(&self.text)
        )
    }
}

impl std::error::Error for TimestampError {}

impl Timestamp {
    /// Parses RFC 3339 text; a time without an offset is refused.
    pub fn parse(text: &str) -> Result<Self, TimestampError> {
        let at = OffsetDateTime::parse(text, &Rfc3339).map_err(|_| TimestampError {
            text: text.to_owned(),
        })?;
        Ok(Self {
            text: text.to_owned(),
            nanos: at.unix_timestamp_nanos(),
            offset_seconds: at.offset().whole_seconds(),
        })
    }

    /// The text as written.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// Nanoseconds since the Unix epoch.
    pub fn unix_nanos(&self) -> i128 {
        self.nanos
    }

    /// Whole milliseconds since the Unix epoch (rounded toward negative infinity).
    pub fn unix_ms(&self) -> i64 {
        let ms = self.nanos.div_euclid(1_000_000);
        i64::try_from(ms).unwrap_or(if ms < 0 { i64::MIN } else { i64::MAX })
    }

    /// Signed milliseconds from `earlier` to `self` (positive when `self` is later),
    /// rounded toward negative infinity.
    pub fn millis_since(&self, earlier: &Timestamp) -> i64 {
        let d = (self.nanos - earlier.nanos).div_euclid(1_000_000);
        i64::try_from(d).unwrap_or(if d < 0 { i64::MIN } else { i64::MAX })
    }

    /// The offset from UTC in seconds, as written.
    pub fn offset_seconds(&self) -> i32 {
        self.offset_seconds
    }

    /// This instant moved by `ms` milliseconds, written in the same offset.
    ///
    /// Returns `None` when the result leaves the representable range.
    pub fn plus_ms(&self, ms: i64) -> Option<Timestamp> {
        let nanos = self.nanos.checked_add(i128::from(ms) * 1_000_000)?;
        let offset = time::UtcOffset::from_whole_seconds(self.offset_seconds).ok()?;
        let at = OffsetDateTime::from_unix_timestamp_nanos(nanos)
            .ok()?
            .to_offset(offset);
        let text = at.format(&Rfc3339).ok()?;
        Some(Self {
            text,
            nanos,
            offset_seconds: self.offset_seconds,
        })
    }

    /// The same instant written in another offset (`0`: `Z`).
    ///
    /// Returns `None` for an offset `time` cannot represent (beyond ±25:59:59).
    pub fn in_offset(&self, offset_seconds: i32) -> Option<Timestamp> {
        let offset = time::UtcOffset::from_whole_seconds(offset_seconds).ok()?;
        let at = OffsetDateTime::from_unix_timestamp_nanos(self.nanos)
            .ok()?
            .to_offset(offset);
        Some(Self {
            text: at.format(&Rfc3339).ok()?,
            nanos: self.nanos,
            offset_seconds,
        })
    }

    /// True when both denote the same instant (whatever their offsets).
    pub fn same_instant(&self, other: &Timestamp) -> bool {
        self.nanos == other.nanos
    }
}

impl fmt::Debug for Timestamp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Timestamp({})", self.text)
    }
}

impl fmt::Display for Timestamp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text)
    }
}

impl std::str::FromStr for Timestamp {
    type Err = TimestampError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

impl Serialize for Timestamp {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(&self.text)
    }
}

impl<'de> Deserialize<'de> for Timestamp {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        Timestamp::parse(&text).map_err(serde::de::Error::custom)
    }
}

#[cfg(feature = "schema")]
impl schemars::JsonSchema for Timestamp {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "Timestamp".into()
    }

    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({
            "type": "string",
            "format": "date-time",
            "description": "RFC 3339 instant with an explicit offset (`Z` or `±hh:mm`)",
            "pattern": "^[0-9]{4}-[0-9]{2}-[0-9]{2}[Tt][0-9]{2}:[0-9]{2}:[0-9]{2}(\\.[0-9]+)?([Zz]|[+-][0-9]{2}:[0-9]{2})$"
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_with_offset_and_keeps_text() {
        let t = Timestamp::parse("2026-07-16T10:22:31.450+09:00").unwrap();
        assert_eq!(t.as_str(), "2026-07-16T10:22:31.450+09:00");
        let z = Timestamp::parse("2026-07-16T01:22:31.450Z").unwrap();
        assert!(t.same_instant(&z));
        assert_eq!(t.millis_since(&z), 0);
    }

    #[test]
    fn refuses_missing_offset() {
        assert!(Timestamp::parse("2026-07-16T10:22:31.450").is_err());
        assert!(Timestamp::parse("2026-07-16").is_err());
        assert!(Timestamp::parse("yesterday").is_err());
    }

    #[test]
    fn an_invalid_time_is_named_on_one_line() {
        let e = Timestamp::parse("2026\n\u{14}x").unwrap_err().to_string();
        assert!(e.starts_with("invalid time `2026\\n\\u{14}x`"), "{e}");
        assert!(!e.contains('\n'), "{e}");
        // Through a document: the path and reason are one line too.
        let doc = "{\"now\": \"a\\nb\"}";
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct T {
            now: Timestamp,
        }
        let e = crate::from_json::<T>(doc.as_bytes())
            .unwrap_err()
            .to_string();
        assert!(!e.contains('\n') && e.contains("a\\nb"), "{e}");
    }

    #[test]
    fn plus_ms_keeps_offset() {
        let t = Timestamp::parse("2026-07-16T10:22:31.450+09:00").unwrap();
        let later = t.plus_ms(550).unwrap();
        assert_eq!(later.millis_since(&t), 550);
        assert!(later.as_str().ends_with("+09:00"), "{later}");
        assert_eq!(later.as_str(), "2026-07-16T10:22:32+09:00");
    }
}
