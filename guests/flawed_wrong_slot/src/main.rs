//! The `flawed_wrong_slot` guest (a deliberately flawed planner for the broker and the gates to catch).
#![forbid(unsafe_code)]

guest_sdk::airlock_main!(flawed_wrong_slot::plan);
