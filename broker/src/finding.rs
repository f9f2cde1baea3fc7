//! One finding of a check, and the earlier result an `already-executed` finding returns.

use serde::Serialize;

use guest_sdk::SkillStatus;

use crate::codes::{Code, Verdict};

/// One finding: which call (or none for the plan), what code, what verdict, and why.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Finding {
    /// The call it concerns, or `null` for the plan as a whole.
    pub call_id: Option<String>,
    /// Stable code.
    pub code: Code,
    /// This finding's verdict.
    pub verdict: Verdict,
    /// One-line reason.
    pub message: String,
    /// For `already-executed`: the earlier result that is returned instead of a second run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub earlier_result: Option<EarlierResult>,
    /// For schema findings: the JSON path of the offending value.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
}

impl Finding {
    /// A finding with the code's default verdict.
    pub fn new(call_id: Option<&str>, code: Code, message: impl Into<String>) -> Self {
        Self::with_verdict(call_id, code, code.default_verdict(), message)
    }

    /// A finding with an explicit verdict.
    pub fn with_verdict(
        call_id: Option<&str>,
        code: Code,
        verdict: Verdict,
        message: impl Into<String>,
    ) -> Self {
        Self {
            call_id: call_id.map(str::to_owned),
            code,
            verdict,
            message: message.into(),
            earlier_result: None,
            path: None,
        }
    }
}

/// The earlier execution an `already-executed` finding returns.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EarlierResult {
    /// The call id of the earlier execution.
    pub call_id: String,
    /// Its execution id.
    pub execution_id: String,
    /// How it ended.
    pub status: SkillStatus,
}
