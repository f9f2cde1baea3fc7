//! The `echo` guest: stdin plan-request → stdout plan-output carrying the request back.
//!
//! Not `airlock_main!`: the glue parses the whole request into a `PlanRequest`, which the echo
//! does not need (see the library docs). The same ABI and exit statuses as the glue's
//! (`guest_sdk/ABI.md` §4): one compact document and a newline on stdout in one write, exit 0;
//! otherwise one line on stderr and exit 1 (planner error), 2 (bad request) or 3 (write failed).
#![forbid(unsafe_code)]

use std::io::Write;

const EXIT_PLAN_ERROR: i32 = 1;
const EXIT_BAD_REQUEST: i32 = 2;
const EXIT_WRITE_FAILED: i32 = 3;

fn main() {
    std::process::exit(run())
}

fn run() -> i32 {
    let input = match guest_sdk::read_request() {
        Ok(bytes) => bytes,
        Err(e) => {
            eprintln!("planner: cannot read request: {e}");
            return EXIT_BAD_REQUEST;
        }
    };
    let mut bytes = match echo::respond(&input) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("planner: {e}");
            return if e.code == echo::INVALID_REQUEST {
                EXIT_BAD_REQUEST
            } else {
                EXIT_PLAN_ERROR
            };
        }
    };
    bytes.push(b'\n');
    let mut stdout = std::io::stdout().lock();
    match stdout.write_all(&bytes).and_then(|()| stdout.flush()) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("planner: cannot write output: {e}");
            EXIT_WRITE_FAILED
        }
    }
}
