//! The `flawed_retry_budget` guest (a deliberately flawed planner for the gates to catch).
#![forbid(unsafe_code)]

guest_sdk::airlock_main!(flawed_retry_budget::plan);
