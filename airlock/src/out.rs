//! What the verbs print: the `outln!`, `out!` and `errln!` macros and the stdout writes they
//! end in, every line through the one sanitizer.

/// `println!` for the verbs' output: a reader that went away (`airlock … | head`) is not an
/// error and never a panic (std's `println!` panics on a broken pipe); the verb finishes and
/// exits with its verdict. Any other failure to write stdout is a host error: one line, exit 2.
///
/// Every line goes through the one sanitizer ([`promotion::sanitize::text`]): guest and store
/// text (call ids, skill names, producers, messages) can never reach the terminal as an escape
/// sequence; control characters are shown as `\u{1b}`.
macro_rules! outln {
    ($($arg:tt)*) => {
        crate::out::stdout_text(&format!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` counterpart of [`outln!`].
macro_rules! out {
    ($($arg:tt)*) => {
        crate::out::stdout_text(&format!($($arg)*))
    };
}

/// `eprintln!` through the same sanitizer, every message on one line.
macro_rules! errln {
    ($($arg:tt)*) => {
        ::std::eprintln!("{}", ::promotion::sanitize::line(&format!($($arg)*)))
    };
}

/// Writes `text` to stdout sanitized ([`promotion::sanitize::text`]).
pub(crate) fn stdout_text(text: &str) {
    stdout_raw(&promotion::sanitize::text(text));
}

/// Writes `text` to stdout as it is (JSON documents, already escaped).
pub(crate) fn stdout_raw(text: &str) {
    stdout_result(std::io::Write::write_all(
        &mut std::io::stdout().lock(),
        text.as_bytes(),
    ));
}

/// What [`outln!`] does with the result of a write to stdout.
fn stdout_result(r: std::io::Result<()>) {
    match r {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
        Err(e) => {
            eprintln!("airlock: cannot write to stdout: {e}");
            std::process::exit(2);
        }
    }
}
