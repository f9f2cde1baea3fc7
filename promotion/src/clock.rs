//! Time as the store writes it: RFC 3339 UTC (a leaf: depends on nothing else in the crate).

use time::OffsetDateTime;
use time::format_description::well_known::Rfc3339;

/// Now (UTC), for callers that do not inject a time.
pub fn now_utc() -> OffsetDateTime {
    OffsetDateTime::now_utc()
}

/// Now, RFC 3339 UTC.
pub fn now() -> String {
    rfc3339(now_utc())
}

/// Formats a time as RFC 3339 UTC.
pub fn rfc3339(t: OffsetDateTime) -> String {
    t.to_offset(time::UtcOffset::UTC)
        .format(&Rfc3339)
        .unwrap_or_else(|_| "1970-01-01T00:00:00Z".to_owned())
}

/// Parses an RFC 3339 time.
pub fn parse_time(text: &str) -> Option<OffsetDateTime> {
    OffsetDateTime::parse(text, &Rfc3339).ok()
}
