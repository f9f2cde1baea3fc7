//! The `baseline_fsm` guest: stdin plan-request → stdout plan-output.
#![forbid(unsafe_code)]

guest_sdk::airlock_main!(baseline_fsm::plan);
