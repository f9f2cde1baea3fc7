//! The one sanitizer for human-readable output that can carry guest or store text (call ids,
//! skill names, producers sections, finding messages, file names): every control character
//! (C0, DEL, C1) and every bidirectional-override or isolate character is written as a Rust
//! escape (`\u{1b}`), so no string reaches a terminal as an escape sequence (colours, OSC
//! titles, screen clears, cursor moves) or reorders what is shown. JSON output needs none of
//! this: serde_json escapes control characters itself.
//!
//! ```
//! assert_eq!(promotion::sanitize::line("a\u{1b}]0;owned\u{7}b"), "a\\u{1b}]0;owned\\u{7}b");
//! assert_eq!(promotion::sanitize::text("two\nlines"), "two\nlines");
//! ```

use std::borrow::Cow;

/// True for the characters [`line`] and [`text`] escape.
pub fn is_unsafe_char(c: char) -> bool {
    c.is_control()
        || matches!(c, '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}' | '\u{200e}' | '\u{200f}' | '\u{061c}')
}

fn escape(s: &str, keep_newline: bool) -> Cow<'_, str> {
    let bad = |c: char| is_unsafe_char(c) && !(keep_newline && c == '\n');
    if !s.chars().any(bad) {
        return Cow::Borrowed(s);
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        if bad(c) {
            out.extend(c.escape_unicode());
        } else {
            out.push(c);
        }
    }
    Cow::Owned(out)
}

/// `s` on one line: every control character escaped, newlines too.
pub fn line(s: &str) -> Cow<'_, str> {
    escape(s, false)
}

/// `s` as lines: every control character escaped except `\n`.
pub fn text(s: &str) -> Cow<'_, str> {
    escape(s, true)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_terminal_controls_and_bidi() {
        assert_eq!(line("plain ✓"), "plain ✓");
        assert_eq!(line("\u{1b}[2J\u{1b}c"), "\\u{1b}[2J\\u{1b}c");
        assert_eq!(line("a\r\nb\tc"), "a\\u{d}\\u{a}b\\u{9}c");
        assert_eq!(text("a\nb\u{9b}c"), "a\nb\\u{9b}c");
        assert_eq!(line("\u{202e}evil"), "\\u{202e}evil");
        assert_eq!(line("\u{7f}"), "\\u{7f}");
    }
}
