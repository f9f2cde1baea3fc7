//! The `flawed_clutter_memory` guest (a deliberately flawed planner for the gates to catch).
#![forbid(unsafe_code)]

guest_sdk::airlock_main!(flawed_clutter_memory::plan);
