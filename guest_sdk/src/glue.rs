//! The guest side of the ABI: stdin → [`PlanRequest`] → plan → [`PlanOutput`] → stdout.

use std::io::{Read, Write};

use crate::{PlanError, PlanOutput, PlanRequest, from_json};

/// Exit status when the request on stdin could not be read or parsed.
pub const EXIT_BAD_REQUEST: i32 = 2;
/// Exit status when the planner returned a [`PlanError`].
pub const EXIT_PLAN_ERROR: i32 = 1;
/// Exit status when stdout could not be written.
pub const EXIT_WRITE_FAILED: i32 = 3;

/// Bytes reserved for the request before stdin is read: a request up to this size arrives in
/// one `fd_read` (then one more for end of file). `read_to_end` on an empty `Vec` starts with a
/// 32-byte probe and doubles from there, about eight host calls for a 2 KB request, each one a
/// trip through the WASI layer.
pub const REQUEST_READ_CAPACITY: usize = 64 * 1024;

/// Reads stdin (the request) to end of file, in as few host calls as the request's size allows.
pub fn read_request() -> std::io::Result<Vec<u8>> {
    let mut input = Vec::with_capacity(REQUEST_READ_CAPACITY);
    std::io::stdin().lock().read_to_end(&mut input)?;
    Ok(input)
}

/// Runs one planner invocation over stdin/stdout and returns the process exit status.
///
/// Reads stdin to EOF, parses one `airlock.plan-request/v1` strictly (see [`from_json`]),
/// calls `plan`, writes one compact `airlock.plan-output/v1` followed by a newline to stdout
/// and returns 0. A bad request (status 2), a planner error (status 1) or a failed write
/// (status 3) is reported as one line on stderr. The whole ABI is in `guest_sdk/ABI.md`.
pub fn run_planner(plan: fn(&PlanRequest) -> Result<PlanOutput, PlanError>) -> i32 {
    let input = match read_request() {
        Ok(bytes) => bytes,
        Err(e) => {
            eprintln!("planner: cannot read request: {e}");
            return EXIT_BAD_REQUEST;
        }
    };
    let request: PlanRequest = match from_json(&input) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("planner: invalid request: {e}");
            return EXIT_BAD_REQUEST;
        }
    };
    let output = match plan(&request) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("planner: {e}");
            return EXIT_PLAN_ERROR;
        }
    };
    // Serialise first, then one `write_all`: the document reaches stdout whole (normally in a
    // single `fd_write`), and a serialisation error never leaves half a document behind.
    let written = serde_json::to_vec(&output)
        .map_err(std::io::Error::other)
        .and_then(|mut bytes| {
            bytes.push(b'\n');
            let mut stdout = std::io::stdout().lock();
            stdout.write_all(&bytes)?;
            stdout.flush()
        });
    match written {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("planner: cannot write output: {e}");
            EXIT_WRITE_FAILED
        }
    }
}

/// Declares `main` for a planner guest: `guest_sdk::airlock_main!(plan);`
///
/// `plan` is a `fn(&PlanRequest) -> Result<PlanOutput, PlanError>`.
#[macro_export]
macro_rules! airlock_main {
    ($plan:path) => {
        fn main() {
            ::std::process::exit($crate::run_planner($plan))
        }
    };
}
