//! The `flawed_timeout_success` guest (a deliberately flawed planner for the broker and the gates to catch).
#![forbid(unsafe_code)]

guest_sdk::airlock_main!(flawed_timeout_success::plan);
