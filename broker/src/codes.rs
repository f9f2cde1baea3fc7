//! Finding codes and verdicts (CONTRACT.md §5).

use std::fmt;

use policy::BrokerOutcome;
use serde::{Serialize, Serializer};

pub use guest_sdk::Verdict;

macro_rules! codes {
    ($( $(#[$meta:meta])* $variant:ident = $code:literal, $verdict:ident, $stage:ident, $desc:literal; )*) => {
        /// A stable kebab-case finding code (CONTRACT.md §5, plus the broker's additions).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum Code {
            $( $(#[$meta])* $variant, )*
        }

        impl Code {
            /// Every code, in contract order (schema, registry, arguments, freshness, limits,
            /// geometry, identity, approval, execution, then the broker's additions).
            pub const ALL: &'static [Code] = &[ $( Code::$variant, )* ];

            /// The stable kebab-case code.
            pub const fn code(self) -> &'static str {
                match self { $( Code::$variant => $code, )* }
            }

            /// One line saying what the code means.
            pub fn description(self) -> &'static str {
                match self { $( Code::$variant => $desc, )* }
            }

            /// The verdict a finding with this code normally carries.
            pub fn default_verdict(self) -> Verdict {
                match self { $( Code::$variant => Verdict::$verdict, )* }
            }

            /// Where a plan with a failing finding of this code ends in the recovery state
            /// machine's broker walk (`policies/recovery.toml`, design text §8: REJECTED,
            /// REOBSERVE, INFEASIBLE or AWAITING_APPROVAL; `admitted` for the codes that pass).
            pub fn stage(self) -> BrokerOutcome {
                match self { $( Code::$variant => BrokerOutcome::$stage, )* }
            }
        }
    };
}

codes! {
    /// A field the schema does not declare (document or skill arguments).
    UnknownField = "unknown-field", Reject, Rejected, "a field the schema or the skill's argument list does not declare";
    /// A required field or argument is absent.
    MissingField = "missing-field", Reject, Rejected, "a required field or argument is absent";
    /// A value of the wrong type, variant or vocabulary, or not JSON at all.
    InvalidValue = "invalid-value", Reject, Rejected, "a value of the wrong type, variant or vocabulary (or the output is not JSON)";
    /// The `schema` field names another document or version.
    WrongSchemaVersion = "wrong-schema-version", Reject, Rejected, "the document's `schema` names another document or version";
    /// `NaN`, `Infinity` or a number too large for a finite double.
    NonFiniteNumber = "non-finite-number", Reject, Rejected, "a number that is not finite";
    /// No skill of that name is registered.
    UnknownSkill = "unknown-skill", Reject, Rejected, "no skill of that name is registered";
    /// The skill is registered, but not at that version.
    SkillVersionMismatch = "skill-version-mismatch", Reject, Rejected, "the skill is registered, but not at that version";
    /// The skill is not among the request's offered skills.
    SkillNotOffered = "skill-not-offered", Reject, Rejected, "the skill@version is not among the skills the request offers";
    /// The planner wrote an implementation digest, an approval id or an authorization.
    ForgedAuthority = "forged-authority", Reject, Rejected, "the planner wrote authority only the registry or the approval service may bind";
    /// A number outside the declared range.
    ArgumentOutOfRange = "argument-out-of-range", Reject, Rejected, "a number outside the range the skill declares";
    /// A value in a unit other than the declared one.
    UnitMismatch = "unit-mismatch", Reject, Rejected, "a value in a unit other than the one the skill or cell declares";
    /// The observation is older than the tightest freshness window.
    StaleObservation = "stale-observation", Stale, Stale, "the observation is older than min(call, request, cell) max age";
    /// The call's scene receipt is not the request's observation.
    ObservationMismatch = "observation-mismatch", Stale, Stale, "the call was planned against another observation";
    /// The call's frame-tree generation is not the current one.
    FrameTreeMismatch = "frame-tree-mismatch", Incompatible, Rejected, "the call's frame-tree generation is not the cell's or the request's";
    /// The call's calibration generation is not the current one.
    CalibrationMismatch = "calibration-mismatch", Incompatible, Rejected, "the call's calibration generation is not the cell's or the request's";
    /// A frame that does not resolve to `world` through the request's frame list.
    UnknownFrame = "unknown-frame", Reject, Infeasible, "a frame that does not resolve to `world` through the request's frames";
    /// The call's deadline (or the plan's expiry) is not after `now`.
    DeadlinePassed = "deadline-passed", Stale, Infeasible, "the call's deadline or the plan's expiry is not after `now`";
    /// A force above the cell's limit.
    ForceLimitExceeded = "force-limit-exceeded", Reject, Infeasible, "a contact force above the cell's limit";
    /// A torque above the cell's limit.
    TorqueLimitExceeded = "torque-limit-exceeded", Reject, Infeasible, "a contact torque above the cell's limit";
    /// A target pose outside the cell's workspace box.
    OutsideWorkspace = "outside-workspace", Reject, Infeasible, "a target pose outside the cell's workspace box";
    /// A target or approach closer than the margin to a `no_contact` object, or a call that
    /// names one.
    ProhibitedContact = "prohibited-contact", Reject, Infeasible, "a target or approach closer than the clearance margin to a `no_contact` object";
    /// A target or approach that enters a static obstacle.
    Collision = "collision", Reject, Infeasible, "a target or approach that enters one of the cell's static obstacles";
    /// An object id not in the request's scene.
    UnknownObject = "unknown-object", Reject, Rejected, "an object id that is not in the request's scene";
    /// An object's identity confidence is under the cell's threshold.
    LowIdentityConfidence = "low-identity-confidence", Unknown, Stale, "an object's identity confidence is under the cell's threshold";
    /// The skill needs an approval and the request holds none for it.
    ApprovalMissing = "approval-missing", Reject, ApprovalRequired, "the skill needs a human approval and the request holds none for it";
    /// The covering approval is not valid at `now`.
    ApprovalExpired = "approval-expired", Reject, ApprovalRequired, "the approval covering the call is not valid at `now`";
    /// An approval exists but does not cover this skill@version and risk class.
    ApprovalScope = "approval-scope", Reject, ApprovalRequired, "an approval exists but does not cover this skill@version and risk class";
    /// The same idempotency key twice in one plan (or reused for another skill).
    DuplicateIdempotencyKey = "duplicate-idempotency-key", Reject, Rejected, "an idempotency key used twice in one plan, or reused for another skill";
    /// The key already ran: the earlier result is returned and nothing runs again.
    AlreadyExecuted = "already-executed", Pass, Admitted, "the idempotency key already ran: the earlier result is returned, nothing runs again";
    /// The failure family's retry budget is spent.
    RetryBudgetExhausted = "retry-budget-exhausted", Reject, Rejected, "failures in the call's failure family exceed the task's retry budget";
    /// A physical call after a failure that forbids automatic retry.
    NoAutomaticRetry = "no-automatic-retry", Reject, Rejected, "a physical call after force exceedance, identity conflict, calibration incompatibility or protective stop";
    /// A physical call while a stop is uncleared.
    SafeStopActive = "safe-stop-active", Reject, Rejected, "a physical call while a protective stop or E-stop is uncleared";
    /// The decision contradicts the calls.
    DecisionMismatch = "decision-mismatch", Reject, Rejected, "the plan's decision contradicts its calls";
    /// The call does not list a precondition the registry requires for its skill (broker
    /// addition).
    MissingPrecondition = "missing-precondition", Reject, Rejected, "the call does not list a precondition the registry requires for its skill";
    /// The call's risk class is not the registry's risk class for its skill (broker addition).
    RiskClassMismatch = "risk-class-mismatch", Reject, Rejected, "the call's risk class is not the one the registry binds to its skill";
    /// A required precondition the request's evidence does not establish (broker addition).
    PreconditionUnmet = "precondition-unmet", Reject, Infeasible, "a required precondition the request's history and scene do not establish (`unknown` when the evidence is itself unknown)";
    /// A precondition resting on an earlier call's declared effect in the same plan (broker
    /// addition; passes, reported so the chain is visible).
    PreconditionProjected = "precondition-projected", Pass, Admitted, "a projectable precondition rests on an earlier call of the same plan that declares it as an effect";
    /// A key that already ran for a different call (broker addition).
    IdempotencyConflict = "idempotency-conflict", Reject, Rejected, "the idempotency key already ran for a call with other content (`unknown` when the earlier content is not recorded)";
    /// A motion whose start pose is not known (broker addition).
    StartPoseUnknown = "start-pose-unknown", Unknown, Infeasible, "a motion with no start pose: no usable `scene.tool_pose` and no earlier call of the plan ends anywhere";
    /// An argument that does not bind to the task's goal (broker addition).
    GoalMismatch = "goal-mismatch", Reject, Rejected, "a part, fixture or pose that is not the task goal's, or a goal or prohibition the broker cannot bind";
    /// A plan or call valid for longer than its evidence (broker addition).
    ExpiryBeyondEvidence = "expiry-beyond-evidence", Reject, Rejected, "the plan's expiry or a call's deadline is later than the observation allows, or than the cell's ceiling";
    /// Too many calls in one plan (broker addition).
    PlanTooLong = "plan-too-long", Reject, Rejected, "the plan holds more calls, or more physical calls, than the cell allows";
    /// The planner's decision and calls are no legal transition of the recovery state machine
    /// from the cell's state (replay addition: judged by `recovery::judge`, not by `check`).
    IllegalTransition = "illegal-transition", Reject, Rejected, "the planner's decision and calls are no legal transition of the recovery state machine (policies/recovery.toml) from the state the cell is in, naming from, event and to";
}

/// Where the broker's check of a plan ends: the earliest stage of any finding that does not
/// pass (rejected, then stale, infeasible, approval required), `admitted` when all pass.
pub fn outcome_of(failing: impl IntoIterator<Item = Code>) -> BrokerOutcome {
    failing
        .into_iter()
        .map(Code::stage)
        .filter(|s| *s != BrokerOutcome::Admitted)
        .min()
        .unwrap_or(BrokerOutcome::Admitted)
}

impl fmt::Display for Code {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.code())
    }
}

impl Serialize for Code {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.code())
    }
}

impl std::str::FromStr for Code {
    type Err = UnknownCode;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Code::ALL
            .iter()
            .copied()
            .find(|c| c.code() == s)
            .ok_or_else(|| UnknownCode(s.to_owned()))
    }
}

/// A string that is not one of [`Code::ALL`].
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown finding code `{0}`")]
pub struct UnknownCode(String);
