//! The `flawed_note_skip` guest (a deliberately flawed planner for the gates to catch).
#![forbid(unsafe_code)]

guest_sdk::airlock_main!(flawed_note_skip::plan);
