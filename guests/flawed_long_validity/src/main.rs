//! The `flawed_long_validity` guest (a deliberately flawed planner for the broker and the gates to catch).
#![forbid(unsafe_code)]

guest_sdk::airlock_main!(flawed_long_validity::plan);
