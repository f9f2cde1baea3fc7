//! The `echo` guest: stdin plan-request → stdout plan-output carrying the request back.
#![forbid(unsafe_code)]

guest_sdk::airlock_main!(echo::plan);
