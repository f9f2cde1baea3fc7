//! The `candidate_planner` guest: stdin plan-request → stdout plan-output.
#![forbid(unsafe_code)]

guest_sdk::airlock_main!(candidate_planner::plan);
