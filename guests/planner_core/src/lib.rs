//! Shared building blocks of the bundled planners (`guests/*`).
//!
//! Nothing here decides anything: it knows the registry's skills (preconditions, risk class,
//! side-effect class as written in `policies/registry.toml`), builds well-formed
//! `airlock.skill-call/v1` candidates and `airlock.plan-output/v1` documents, reads a request's
//! history, and does the small amount of geometry a planner needs to keep a path clear of a
//! `no_contact` object. The decision logic lives in each planner crate.
//!
//! ```
//! use planner_core::{skills, CallBuilder};
//! # let req: guest_sdk::PlanRequest = guest_sdk::from_json_str(include_str!("../../testkit/src/contract_example.json")).unwrap();
//! let call = CallBuilder::new(&req)
//!     .call(0, skills::REOBSERVE, [("target_id", "bracket-red".into()), ("viewpoint", "viewpoint-2".into())])
//!     .unwrap();
//! assert_eq!(call.idempotency_key, "ep-001/step-0/reobserve/1");
//! assert_eq!(call.risk_class, "observe");
//! ```
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod geom;
pub mod history;
pub mod skills;

use std::collections::BTreeMap;

use guest_sdk::{
    Completion, Decision, FailurePolicy, PlanOutput, PlanOutputSchema, PlanRequest, Pose,
    SceneReceipt, SkillCall, SkillRef, Timestamp,
};
use serde_json::Value;

/// A call must start within this many milliseconds of the request's `now`.
pub const DEADLINE_MS: i64 = 500;
/// A plan stops being valid this many milliseconds after the request's `now`.
pub const EXPIRES_MS: i64 = 1000;
/// The cell's ceiling on observation age (`cell.toml`), as the planners were written against
/// it: a plan that acts on an observation is valid no longer than the observation.
pub const CELL_MAX_OBSERVATION_AGE_MS: u64 = 200;

/// When the request's observation stops being usable: `event_time` + the tighter of the
/// scene's `max_age_ms` and the cell's ceiling. A physical call's deadline and the expiry of a
/// plan that holds one are never later (the broker's `expiry-beyond-evidence`).
pub fn evidence_end(req: &PlanRequest) -> Option<Timestamp> {
    let age = req.scene.max_age_ms.min(CELL_MAX_OBSERVATION_AGE_MS);
    req.scene
        .event_time
        .plus_ms(i64::try_from(age).unwrap_or(i64::MAX))
}

fn earlier(a: Timestamp, b: Option<Timestamp>) -> Timestamp {
    match b {
        Some(b) if b.unix_nanos() < a.unix_nanos() => b,
        _ => a,
    }
}

/// Contact limits a planner writes into `insert_part` (they can only lower the cell's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactLimits {
    /// Force, newtons.
    pub force_n: f64,
    /// Torque, newton-metres.
    pub torque_nm: f64,
}

impl ContactLimits {
    /// What the bundled planners use: comfortably below the cell's 15 N / 1.5 N·m.
    pub const BASELINE: ContactLimits = ContactLimits {
        force_n: 10.0,
        torque_nm: 1.0,
    };

    /// The `contact_limits` argument value.
    pub fn to_value(self) -> Value {
        serde_json::json!({ "force_N": self.force_n, "torque_Nm": self.torque_nm })
    }
}

/// Why a call could not be built.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum BuildError {
    /// The request does not offer the skill.
    NotOffered(&'static str),
    /// `now` plus the deadline leaves the representable range.
    TimeOutOfRange,
}

impl std::fmt::Display for BuildError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BuildError::NotOffered(s) => write!(f, "skill `{s}` is not offered"),
            BuildError::TimeOutOfRange => f.write_str("request time out of range"),
        }
    }
}

/// Builds calls and outputs for one request.
///
/// Every call gets: the offered skill version; `scene_receipt` copied from `request.scene`;
/// preconditions and risk class from the registry table in [`skills`]; deadline `now + 500 ms`
/// (for a physical call, no later than [`evidence_end`]);
/// `call_id` `<request_id>/call-<n>`; and the idempotency key
/// `<request_id>/<skill>/<attempt>`, where `attempt` is one more than the number of results for
/// that skill already in `history` (deterministic, unique per request and step).
#[derive(Debug)]
pub struct CallBuilder<'r> {
    req: &'r PlanRequest,
}

impl<'r> CallBuilder<'r> {
    /// A builder for calls answering `req`.
    pub fn new(req: &'r PlanRequest) -> Self {
        Self { req }
    }

    /// The scene receipt every call carries.
    pub fn receipt(&self) -> SceneReceipt {
        let s = &self.req.scene;
        SceneReceipt {
            observation_id: s.observation_id.clone(),
            event_time: s.event_time.clone(),
            max_age_ms: s.max_age_ms,
            frame_tree: s.frame_tree.clone(),
            calibration: s.calibration.clone(),
        }
    }

    /// The attempt number a new call to `skill` would have.
    pub fn attempt(&self, skill: &str) -> usize {
        history::count_skill(&self.req.history, skill) + 1
    }

    /// The `index`-th call (0-based) of this plan, to `skill` with `arguments`.
    pub fn call<const N: usize>(
        &self,
        index: usize,
        skill: &'static str,
        arguments: [(&str, Value); N],
    ) -> Result<SkillCall, BuildError> {
        self.call_with_attempt(index, skill, self.attempt(skill), arguments)
    }

    /// Like [`CallBuilder::call`] with an explicit attempt number (for a second call to the same
    /// skill in one plan).
    pub fn call_with_attempt<const N: usize>(
        &self,
        index: usize,
        skill: &'static str,
        attempt: usize,
        arguments: [(&str, Value); N],
    ) -> Result<SkillCall, BuildError> {
        let meta = skills::meta(skill).ok_or(BuildError::NotOffered(skill))?;
        let offered = self
            .req
            .offered(skill)
            .ok_or(BuildError::NotOffered(skill))?;
        let mut deadline = self
            .req
            .now
            .plus_ms(DEADLINE_MS)
            .ok_or(BuildError::TimeOutOfRange)?;
        if !meta.pure_read {
            deadline = earlier(deadline, evidence_end(self.req));
        }
        let family = meta.failure_family;
        Ok(SkillCall {
            call_id: format!("{}/call-{}", self.req.request_id, index + 1),
            skill: SkillRef {
                name: skill.to_owned(),
                version: offered.version.clone(),
            },
            scene_receipt: self.receipt(),
            arguments: arguments
                .into_iter()
                .map(|(k, v)| (k.to_owned(), v))
                .collect::<BTreeMap<_, _>>(),
            preconditions: meta.preconditions.iter().map(|p| (*p).to_owned()).collect(),
            completion: Completion {
                evaluator: meta.evaluator.to_owned(),
                predicate: meta.completion.to_owned(),
            },
            failure_policy: FailurePolicy {
                failure_family: family.to_owned(),
                retry_budget: self.req.retry_attempts(family),
                reversible_until: meta.reversible_until.map(str::to_owned),
                on_failure: meta.on_failure.to_owned(),
            },
            risk_class: meta.risk_class.to_owned(),
            deadline,
            idempotency_key: format!("{}/{}/{}", self.req.request_id, skill, attempt),
        })
    }

    /// The plan output: `plan_id` `<request_id>/plan`, `expires_at` `now + 1000 ms` (no later
    /// than [`evidence_end`] when a call is physical).
    pub fn output(
        &self,
        decision: Decision,
        calls: Vec<SkillCall>,
        assumptions: Vec<String>,
        rationale: impl Into<String>,
    ) -> Result<PlanOutput, BuildError> {
        let mut expires_at = self
            .req
            .now
            .plus_ms(EXPIRES_MS)
            .ok_or(BuildError::TimeOutOfRange)?;
        if calls.iter().any(|c| !skills::is_pure_read(&c.skill.name)) {
            expires_at = earlier(expires_at, evidence_end(self.req));
        }
        Ok(PlanOutput {
            schema: PlanOutputSchema,
            plan_id: format!("{}/plan", self.req.request_id),
            decision,
            calls,
            assumptions,
            expires_at,
            rationale: Some(rationale.into()),
        })
    }
}

/// A pose argument value.
pub fn pose_value(frame: &str, value: [f64; 6]) -> Value {
    serde_json::to_value(Pose::m_rad(frame, value)).unwrap_or(Value::Null)
}

/// True when `now − scene.event_time > scene.max_age_ms` (decisions.md rule 4).
pub fn is_stale(req: &PlanRequest) -> bool {
    age_ns(&req.now, &req.scene.event_time) > i128::from(req.scene.max_age_ms) * 1_000_000
}

/// Nanoseconds from `earlier` to `now`.
pub fn age_ns(now: &Timestamp, earlier: &Timestamp) -> i128 {
    now.unix_nanos() - earlier.unix_nanos()
}

/// Why `calls` cannot start: a motion (a physical call with a pose argument) while the scene
/// reports no usable tool pose (none, not `m-rad`, or in a frame the scene lacks). The broker
/// refuses such a motion (`start-pose-unknown`): a planner hands off instead.
pub fn motion_without_start(req: &PlanRequest, calls: &[SkillCall]) -> Option<String> {
    let usable = req.scene.tool_pose.as_ref().is_some_and(|p| {
        p.unit == Pose::UNIT_M_RAD
            && (p.frame == "world" || req.scene.frames.iter().any(|f| f.name == p.frame))
    });
    if usable {
        return None;
    }
    calls
        .iter()
        .find(|c| {
            !skills::is_pure_read(&c.skill.name)
                && c.arguments
                    .values()
                    .any(|v| v.get("unit").is_some() && v.get("frame").is_some())
        })
        .map(|c| {
            format!(
                "`{}` would move from an unknown start: the scene reports no usable tool pose",
                c.skill.name
            )
        })
}

/// The standard assumptions a plan against this scene rests on.
pub fn scene_assumptions(req: &PlanRequest, part: &str, fixture: &str) -> Vec<String> {
    vec![
        format!("{fixture} pose from {}", req.scene.frame_tree),
        format!(
            "{part} identity and pose from {} ({})",
            req.scene.observation_id, req.scene.calibration
        ),
    ]
}
