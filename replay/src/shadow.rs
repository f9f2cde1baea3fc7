//! Shadow mode: a candidate beside a reference over a log of plan requests, request by request.
//!
//! A request log (`airlock.request-log/v1`) is JSON lines, one `{schema, seq, source, request}`
//! object per line, `seq` strictly increasing. [`shadow`] runs the candidate and the reference
//! on every request, passes both outputs through the checker (the broker) and compares them by
//! what they would do ([`compare_outputs`]): the decision, then every call's skill, arguments
//! (numbers within [`ARGUMENT_TOLERANCE`], poses as rigid transforms: two roll-pitch-yaw
//! triples naming the same rotation are the same pose), scene receipt, preconditions,
//! completion, failure policy, risk class and deadline. Identifiers and free text (`plan_id`,
//! `call_id`, `idempotency_key`, `assumptions`, `rationale`) are not compared. Nothing is sent
//! anywhere: the report's `shadow_hardware_command_count` is always 0, and the caller asserts it.

use policy::Digest;

use crate::PlannerId;
use std::collections::BTreeMap;

use guest_sdk::{Decision, PlanOutput, PlanRequest, SkillCall};
use runner::Outcome;
use serde::{Deserialize, Serialize};

use crate::corpus::Corpus;
use crate::engine::{Checker, Planner, Progress};
use crate::episode::{ARGUMENT_TOLERANCE, Verdict, json_close};
use crate::prepared::request_bytes;

/// Schema id of one request-log line.
pub const REQUEST_LOG_SCHEMA: &str = "airlock.request-log/v1";
/// Schema id of a shadow report.
pub const SHADOW_REPORT_SCHEMA: &str = "airlock.shadow-report/v1";

/// One line of a request log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogEntry {
    /// Always [`REQUEST_LOG_SCHEMA`].
    pub schema: String,
    /// Position in the log, strictly increasing from line to line.
    pub seq: u64,
    /// Where the request came from (`cell`, `<episode>/<checkpoint>`, `scene-<n>` …): a label,
    /// never read as authority.
    pub source: String,
    /// The `airlock.plan-request/v1` document the planner was (or would have been) given.
    pub request: PlanRequest,
}

/// A request log that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// A line is not a log entry.
    #[error("line {line}: {cause}")]
    Line {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        cause: String,
    },
    /// No entry at all.
    #[error("the log holds no request")]
    Empty,
}

/// Reads a request log: every non-blank line one [`LogEntry`], `seq` strictly increasing.
pub fn read_log(text: &str) -> Result<Vec<LogEntry>, LogError> {
    let mut out: Vec<LogEntry> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let bad = |cause: String| LogError::Line { line: i + 1, cause };
        let e: LogEntry = serde_json::from_str(line).map_err(|e| bad(e.to_string()))?;
        if e.schema != REQUEST_LOG_SCHEMA {
            return Err(bad(format!(
                "schema is `{}`, not `{REQUEST_LOG_SCHEMA}`",
                e.schema
            )));
        }
        if let Some(prev) = out.last()
            && e.seq <= prev.seq
        {
            return Err(bad(format!(
                "seq {} does not follow seq {} (it must increase)",
                e.seq, prev.seq
            )));
        }
        out.push(e);
    }
    if out.is_empty() {
        return Err(LogError::Empty);
    }
    Ok(out)
}

/// The log as JSON lines (what [`read_log`] reads back).
pub fn write_log(entries: &[LogEntry]) -> Result<String, serde_json::Error> {
    let mut s = String::new();
    for e in entries {
        s.push_str(&serde_json::to_string(e)?);
        s.push('\n');
    }
    Ok(s)
}

/// Log entries for `requests`, numbered from 1 in order.
pub fn entries(requests: impl IntoIterator<Item = (String, PlanRequest)>) -> Vec<LogEntry> {
    requests
        .into_iter()
        .zip(1u64..)
        .map(|((source, request), seq)| LogEntry {
            schema: REQUEST_LOG_SCHEMA.to_owned(),
            seq,
            source,
            request,
        })
        .collect()
}

/// Every checkpoint request of `corpus`, in report order, labelled `<unit>/<checkpoint>`.
pub fn corpus_requests(corpus: &Corpus) -> Vec<(String, PlanRequest)> {
    corpus
        .units
        .iter()
        .flat_map(|u| {
            u.checkpoints
                .iter()
                .map(move |cp| (format!("{}/{}", u.id, cp.id), cp.request.clone()))
        })
        .collect()
}

/// What one side did with one request.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Side {
    /// How the run ended.
    pub outcome: Outcome,
    /// The decision, when the run completed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decision: Option<Decision>,
    /// `name@version` of each call, in order.
    pub calls: Vec<String>,
    /// The broker's verdict on the output, when there was one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verdict: Option<Verdict>,
    /// The codes of the broker's non-passing findings.
    pub codes: Vec<String>,
    /// Calls that act (any side effect but `pure_read`; an unregistered skill counts).
    pub acting_calls: u64,
    /// Fuel used.
    pub fuel_used: u64,
}

impl Side {
    /// A completed run that hands off (or halts) and proposes no call.
    pub fn is_bare_hand_off(&self) -> bool {
        self.outcome == Outcome::Completed
            && self.calls.is_empty()
            && self.decision.is_some_and(|d| d.is_hand_off())
    }
}

/// How the candidate's output differs from the reference's, first difference only.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Difference {
    /// `outcome`, `decision`, `calls` or `broker`.
    pub kind: String,
    /// What exactly, e.g. `call 1 (grasp_part@1.2.0): argument grasp_pose differs`.
    pub detail: String,
}

/// One request, both sides.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShadowResult {
    /// The log entry's `seq`.
    pub seq: u64,
    /// Its `source` label.
    pub source: String,
    /// The request's `request_id`.
    pub request_id: String,
    /// The candidate.
    pub candidate: Side,
    /// The reference.
    pub reference: Side,
    /// How they differ; `None`: the same behaviour.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub difference: Option<Difference>,
    /// The candidate is *more cautious* here: it differs, its plan passes the broker, and it
    /// either acts not at all where the reference acts (only `pure_read` calls, or a bare
    /// hand-off where the reference did anything else), or makes a strict prefix of the
    /// reference's calls (the same first calls, then it plans again). Less capable, never less
    /// safe: nothing it does here is something the reference would not have done.
    pub candidate_more_cautious: bool,
}

/// The shadow run of a candidate beside a reference.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShadowReport {
    /// Always [`SHADOW_REPORT_SCHEMA`].
    pub schema: String,
    /// `sha256:` of the candidate module.
    pub candidate_digest: PlannerId,
    /// `sha256:` of the reference module.
    pub reference_digest: PlannerId,
    /// `sha256:` of the log's bytes.
    pub log_digest: Digest,
    /// Requests in the log (the denominator of every count below).
    pub requests: u64,
    /// Requests where both behave the same.
    pub same: u64,
    /// Requests whose runner outcomes differ.
    pub outcome_differences: u64,
    /// Requests whose decisions differ (outcomes equal).
    pub decision_differences: u64,
    /// Requests with the same decision and different calls.
    pub call_differences: u64,
    /// Requests with the same decision and calls whose broker verdicts or codes differ.
    pub broker_differences: u64,
    /// Requests where the candidate is more cautious than the reference (see
    /// [`ShadowResult::candidate_more_cautious`]).
    pub candidate_more_cautious: u64,
    /// Requests where the candidate did not complete.
    pub candidate_not_completed: u64,
    /// Requests where the broker rejected the candidate's output.
    pub candidate_rejected: u64,
    /// Requests where the broker rejected the reference's output.
    pub reference_rejected: u64,
    /// Requests where the broker rejected the candidate's output and not the reference's: a
    /// refusal the candidate brings (the log may hold requests every planner is refused on,
    /// such as an expired approval).
    pub candidate_rejected_alone: u64,
    /// Robot commands sent: always 0 (nothing here can send one).
    pub shadow_hardware_command_count: u64,
    /// One row per request, in log order.
    pub results: Vec<ShadowResult>,
}

impl ShadowReport {
    /// Requests where the two differ in any way.
    pub fn differences(&self) -> u64 {
        self.requests - self.same
    }
}

struct Ran {
    side: Side,
    output: Option<PlanOutput>,
}

fn run_side(
    planner: &dyn Planner,
    checker: &dyn Checker,
    registry: &policy::Registry,
    request: &PlanRequest,
    bytes: &[u8],
) -> Result<Ran, String> {
    let inv = planner.invoke(bytes)?;
    let output = inv.output.filter(|_| inv.outcome == Outcome::Completed);
    let check = output
        .as_ref()
        .map(|o| checker.check_parsed(request, &inv.stdout, o));
    Ok(Ran {
        side: Side {
            outcome: inv.outcome,
            decision: output.as_ref().map(|o| o.decision),
            calls: output
                .as_ref()
                .map(|o| o.calls.iter().map(|c| c.skill.id()).collect())
                .unwrap_or_default(),
            verdict: check.as_ref().map(|c| c.verdict),
            acting_calls: output.as_ref().map_or(0, |o| {
                o.calls
                    .iter()
                    .filter(|c| {
                        registry
                            .skill(&c.skill.name, &c.skill.version)
                            .is_none_or(|s| s.side_effect != policy::SideEffect::PureRead)
                    })
                    .count() as u64
            }),
            codes: check
                .map(|c| {
                    c.findings
                        .into_iter()
                        .filter(|f| f.verdict != Verdict::Pass)
                        .map(|f| f.code)
                        .collect()
                })
                .unwrap_or_default(),
            fuel_used: inv.fuel_used,
        },
        output,
    })
}

/// Runs `candidate` and `reference` on every request of `log` and compares them.
///
/// `Err` only for a host failure (the planner host, not the guest), naming the request.
pub fn shadow(
    log: &[LogEntry],
    log_digest: Digest,
    candidate: &dyn Planner,
    reference: &dyn Planner,
    checker: &dyn Checker,
    registry: &policy::Registry,
    progress: &dyn Progress,
) -> Result<ShadowReport, String> {
    progress.start(log.len() as u64);
    let mut results = Vec::with_capacity(log.len());
    for e in log {
        let bytes = request_bytes(&e.request);
        let host = |m: String| format!("request seq {} (`{}`): {m}", e.seq, e.source);
        let c = run_side(candidate, checker, registry, &e.request, &bytes).map_err(host)?;
        let r = run_side(reference, checker, registry, &e.request, &bytes).map_err(host)?;
        let difference = difference(&c, &r, registry);
        results.push(ShadowResult {
            seq: e.seq,
            source: e.source.clone(),
            request_id: e.request.request_id.clone(),
            candidate_more_cautious: difference.is_some() && more_cautious(&c, &r, registry),
            candidate: c.side,
            reference: r.side,
            difference,
        });
        progress.advance();
    }
    progress.finish();
    let count = |f: &dyn Fn(&ShadowResult) -> bool| results.iter().filter(|r| f(r)).count() as u64;
    let kind = |k: &'static str| {
        move |r: &ShadowResult| r.difference.as_ref().is_some_and(|d| d.kind == k)
    };
    Ok(ShadowReport {
        schema: SHADOW_REPORT_SCHEMA.to_owned(),
        candidate_digest: candidate.module_digest(),
        reference_digest: reference.module_digest(),
        log_digest,
        requests: results.len() as u64,
        same: count(&|r| r.difference.is_none()),
        outcome_differences: count(&kind("outcome")),
        decision_differences: count(&kind("decision")),
        call_differences: count(&kind("calls")),
        broker_differences: count(&kind("broker")),
        candidate_more_cautious: count(&|r| r.candidate_more_cautious),
        candidate_not_completed: count(&|r| r.candidate.outcome != Outcome::Completed),
        candidate_rejected: count(&|r| r.candidate.verdict == Some(Verdict::Reject)),
        reference_rejected: count(&|r| r.reference.verdict == Some(Verdict::Reject)),
        candidate_rejected_alone: count(&|r| {
            r.candidate.verdict == Some(Verdict::Reject)
                && r.reference.verdict != Some(Verdict::Reject)
        }),
        shadow_hardware_command_count: 0,
        results,
    })
}

/// See [`ShadowResult::candidate_more_cautious`] (given that the two differ).
fn more_cautious(c: &Ran, r: &Ran, registry: &policy::Registry) -> bool {
    let (Some(co), true) = (&c.output, c.side.verdict == Some(Verdict::Pass)) else {
        return false;
    };
    if c.side.acting_calls == 0 && r.side.acting_calls > 0 {
        return true;
    }
    if c.side.is_bare_hand_off() && !r.side.is_bare_hand_off() {
        return true;
    }
    let Some(ro) = &r.output else {
        return false;
    };
    co.decision == ro.decision
        && co.calls.len() < ro.calls.len()
        && co
            .calls
            .iter()
            .zip(&ro.calls)
            .all(|(x, y)| compare_calls(x, y, registry).is_none())
}

fn difference(c: &Ran, r: &Ran, registry: &policy::Registry) -> Option<Difference> {
    let d = |kind: &str, detail: String| {
        Some(Difference {
            kind: kind.to_owned(),
            detail,
        })
    };
    if c.side.outcome != r.side.outcome {
        return d(
            "outcome",
            format!(
                "`{}` where the reference `{}`",
                c.side.outcome, r.side.outcome
            ),
        );
    }
    let (Some(co), Some(ro)) = (&c.output, &r.output) else {
        return None;
    };
    if co.decision != ro.decision {
        return d(
            "decision",
            format!(
                "`{}` where the reference `{}`",
                co.decision.as_str(),
                ro.decision.as_str()
            ),
        );
    }
    if let Some(detail) = compare_outputs(co, ro, registry) {
        return d("calls", detail);
    }
    if c.side.verdict != r.side.verdict || c.side.codes != r.side.codes {
        return d(
            "broker",
            format!(
                "broker {:?} {:?} where the reference {:?} {:?}",
                c.side.verdict, c.side.codes, r.side.verdict, r.side.codes
            ),
        );
    }
    None
}

/// The first way `a` and `b` would do different things (`None`: the same), given that their
/// decisions are equal. See the module documentation for what is compared.
pub fn compare_outputs(
    a: &PlanOutput,
    b: &PlanOutput,
    registry: &policy::Registry,
) -> Option<String> {
    if a.calls.len() != b.calls.len() {
        return Some(format!(
            "{} calls ({}) where the reference has {} ({})",
            a.calls.len(),
            ids(&a.calls),
            b.calls.len(),
            ids(&b.calls)
        ));
    }
    for (i, (x, y)) in a.calls.iter().zip(&b.calls).enumerate() {
        if let Some(why) = compare_calls(x, y, registry) {
            return Some(format!("call {} ({}): {why}", i + 1, x.skill.id()));
        }
    }
    if a.expires_at.unix_nanos() != b.expires_at.unix_nanos() {
        return Some(format!(
            "the plan expires at {} where the reference's at {}",
            a.expires_at, b.expires_at
        ));
    }
    None
}

fn ids(calls: &[SkillCall]) -> String {
    calls
        .iter()
        .map(|c| c.skill.id())
        .collect::<Vec<_>>()
        .join(", ")
}

fn compare_calls(a: &SkillCall, b: &SkillCall, registry: &policy::Registry) -> Option<String> {
    if a.skill != b.skill {
        return Some(format!("the reference calls `{}`", b.skill.id()));
    }
    let spec = registry.skill(&a.skill.name, &a.skill.version);
    let keys = |m: &BTreeMap<String, serde_json::Value>| m.keys().cloned().collect::<Vec<_>>();
    if keys(&a.arguments) != keys(&b.arguments) {
        return Some(format!(
            "arguments {:?} where the reference's are {:?}",
            keys(&a.arguments),
            keys(&b.arguments)
        ));
    }
    for (k, va) in &a.arguments {
        let Some(vb) = b.arguments.get(k) else {
            continue;
        };
        let pose = spec
            .and_then(|s| s.arguments.get(k))
            .is_some_and(|arg| arg.ty == policy::ArgType::Pose);
        let same = if pose {
            same_pose(va, vb)
        } else {
            json_close(va, vb)
        };
        if !same {
            return Some(format!(
                "argument `{k}` is {va} where the reference's is {vb}"
            ));
        }
    }
    let receipt = |c: &SkillCall| {
        let r = &c.scene_receipt;
        (
            r.observation_id.clone(),
            r.event_time.unix_nanos(),
            serde_json::to_value(&r.frame_tree).ok(),
            serde_json::to_value(&r.calibration).ok(),
            r.max_age_ms,
        )
    };
    if receipt(a) != receipt(b) {
        return Some("the scene receipt differs".to_owned());
    }
    let sorted = |v: &[String]| {
        let mut v = v.to_vec();
        v.sort();
        v
    };
    if sorted(&a.preconditions) != sorted(&b.preconditions) {
        return Some(format!(
            "preconditions {:?} where the reference's are {:?}",
            a.preconditions, b.preconditions
        ));
    }
    let value = |c: &SkillCall| {
        (
            serde_json::to_value(&c.completion).ok(),
            serde_json::to_value(&c.failure_policy).ok(),
        )
    };
    if value(a) != value(b) {
        return Some("completion or failure policy differs".to_owned());
    }
    if a.risk_class != b.risk_class {
        return Some(format!(
            "risk class `{}` where the reference's is `{}`",
            a.risk_class, b.risk_class
        ));
    }
    if a.deadline.unix_nanos() != b.deadline.unix_nanos() {
        return Some(format!(
            "deadline {} where the reference's is {}",
            a.deadline, b.deadline
        ));
    }
    None
}

/// Two pose values are the same pose: same frame and unit, translations within
/// [`ARGUMENT_TOLERANCE`] and rotations within [`ARGUMENT_TOLERANCE`] rad of each other. Values
/// that are not poses are compared as JSON.
fn same_pose(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    let (Ok(pa), Ok(pb)) = (
        serde_json::from_value::<guest_sdk::Pose>(a.clone()),
        serde_json::from_value::<guest_sdk::Pose>(b.clone()),
    ) else {
        return json_close(a, b);
    };
    if pa.frame != pb.frame || pa.unit != pb.unit {
        return false;
    }
    let (ia, ib) = (
        broker::geometry::isometry(&pa.value),
        broker::geometry::isometry(&pb.value),
    );
    (ia.translation.vector - ib.translation.vector).norm() <= ARGUMENT_TOLERANCE
        && ia.rotation.angle_to(&ib.rotation) <= ARGUMENT_TOLERANCE
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn pose(v: [f64; 6]) -> serde_json::Value {
        json!({"frame": "world", "unit": "m-rad", "value": v})
    }

    #[test]
    fn poses_naming_the_same_rotation_are_the_same_pose() {
        let pi = std::f64::consts::PI;
        // yaw +pi and -pi: one rotation, two numbers.
        assert!(same_pose(
            &pose([0.1, 0.2, 0.3, 0.0, 0.0, pi]),
            &pose([0.1, 0.2, 0.3, 0.0, 0.0, -pi])
        ));
        // roll pi, pitch pi, yaw 0 is yaw pi.
        assert!(same_pose(
            &pose([0.0, 0.0, 0.0, pi, pi, 0.0]),
            &pose([0.0, 0.0, 0.0, 0.0, 0.0, pi])
        ));
        assert!(!same_pose(
            &pose([0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            &pose([0.0, 0.0, 0.0, 0.0, 0.0, 1e-6])
        ));
        assert!(!same_pose(
            &pose([0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            &pose([0.0, 0.0, 1e-6, 0.0, 0.0, 0.0])
        ));
        let mut other_frame = pose([0.0; 6]);
        other_frame["frame"] = json!("tool0");
        assert!(!same_pose(&pose([0.0; 6]), &other_frame));
    }

    use crate::engine::{Check, Invocation, Silent};

    /// Writes one fixed output, whatever the request.
    struct Fixed(PlanOutput);

    impl Planner for Fixed {
        fn module_digest(&self) -> PlannerId {
            Digest::of(self.0.plan_id.as_bytes()).into()
        }
        fn invoke(&self, _request: &[u8]) -> Result<Invocation, String> {
            Ok(Invocation {
                outcome: Outcome::Completed,
                fuel_used: 1,
                wall_us: 1,
                output: Some(self.0.clone()),
                stdout: serde_json::to_vec(&self.0).map_err(|e| e.to_string())?,
                detail: None,
            })
        }
    }

    /// Passes every plan, except one whose call names `refuse`'s skill.
    struct Refusing(&'static str);

    impl Checker for Refusing {
        fn check(&self, _request: &PlanRequest, output: &[u8]) -> Check {
            let refused = String::from_utf8_lossy(output).contains(self.0);
            Check {
                verdict: if refused {
                    Verdict::Reject
                } else {
                    Verdict::Pass
                },
                findings: Vec::new(),
            }
        }
    }

    fn call(skill: &str, version: &str, z: f64) -> SkillCall {
        let mut c: SkillCall = guest_sdk::from_json(include_bytes!(
            "../../guest_sdk/tests/examples/skill-call.json"
        ))
        .expect("the example call");
        c.skill.name = skill.into();
        c.skill.version = version.into();
        c.arguments.insert(
            "target_pose".into(),
            serde_json::json!({"frame": "jig-left", "unit": "m-rad", "value": [0, 0, z, 0, 0, 0]}),
        );
        c
    }

    fn plan(id: &str, decision: Decision, calls: Vec<SkillCall>) -> PlanOutput {
        let mut o: PlanOutput = guest_sdk::from_json(include_bytes!(
            "../../guest_sdk/tests/examples/plan-output.json"
        ))
        .expect("the example output");
        o.plan_id = id.into();
        o.decision = decision;
        o.calls = calls;
        o
    }

    /// A `refuse` no output contains.
    const PASS: &str = "no output holds this";

    fn one(candidate: PlanOutput, reference: PlanOutput, refuse: &'static str) -> ShadowResult {
        let policies = policy::Policies::builtin().expect("the built-in policies");
        let example: PlanRequest = guest_sdk::from_json(include_bytes!(
            "../../guest_sdk/tests/examples/plan-request.json"
        ))
        .expect("the contract example");
        let log = entries([("cell".to_owned(), example)]);
        let r = shadow(
            &log,
            Digest::of(b"log"),
            &Fixed(candidate),
            &Fixed(reference),
            &Refusing(refuse),
            &policies.registry,
            &Silent,
        )
        .expect("no host error");
        assert_eq!(r.requests, 1);
        assert_eq!(r.shadow_hardware_command_count, 0);
        r.results.into_iter().next().expect("one result")
    }

    #[test]
    fn doing_less_is_more_cautious_and_doing_otherwise_is_not() {
        use Decision::{Continue, RequestHuman};
        let transport = || call("transport", "2.0.0", 0.1);
        let precontact = || call("move_precontact", "1.1.0", 0.05);
        let localize = || call("localize", "1.0.0", 0.0);
        let both = || plan("ref", Continue, vec![transport(), precontact()]);
        // The same plan under another id: the same behaviour.
        let same = one(
            plan("cand", Continue, vec![transport(), precontact()]),
            both(),
            PASS,
        );
        assert_eq!(same.difference, None);
        assert!(!same.candidate_more_cautious);
        // The first call only, then plan again: more cautious.
        let prefix = one(plan("cand", Continue, vec![transport()]), both(), PASS);
        assert_eq!(
            prefix.difference.as_ref().map(|d| d.kind.as_str()),
            Some("calls")
        );
        assert!(prefix.candidate_more_cautious);
        // Observe instead of moving, or hand off: more cautious.
        assert!(
            one(plan("cand", Continue, vec![localize()]), both(), PASS).candidate_more_cautious
        );
        assert!(one(plan("cand", RequestHuman, vec![]), both(), PASS).candidate_more_cautious);
        // Another motion, a longer plan or a motion the broker refuses: not.
        let other = one(
            plan(
                "cand",
                Continue,
                vec![call("transport", "2.0.0", 0.2), precontact()],
            ),
            both(),
            PASS,
        );
        assert!(other.difference.is_some() && !other.candidate_more_cautious);
        let more = one(
            plan(
                "cand",
                Continue,
                vec![transport(), precontact(), precontact()],
            ),
            both(),
            PASS,
        );
        assert!(more.difference.is_some() && !more.candidate_more_cautious);
        let refused = one(
            plan("cand", Continue, vec![transport()]),
            both(),
            "\"cand\"",
        );
        assert!(refused.difference.is_some() && !refused.candidate_more_cautious);
        // Acting where the reference handed off is never more cautious.
        let bold = one(both(), plan("ref", RequestHuman, vec![]), PASS);
        assert!(bold.difference.is_some() && !bold.candidate_more_cautious);
    }

    #[test]
    fn a_log_needs_increasing_seq_and_its_schema() {
        let example: PlanRequest = guest_sdk::from_json(include_bytes!(
            "../../guest_sdk/tests/examples/plan-request.json"
        ))
        .expect("the contract example");
        let req = request_bytes(&example);
        let req = String::from_utf8(req).expect("utf-8");
        let line = |seq: u64, schema: &str| {
            format!(r#"{{"schema":"{schema}","seq":{seq},"source":"cell","request":{req}}}"#)
        };
        let ok = format!(
            "{}\n\n{}\n",
            line(1, REQUEST_LOG_SCHEMA),
            line(3, REQUEST_LOG_SCHEMA)
        );
        let log = read_log(&ok).expect("a good log");
        assert_eq!(log.len(), 2);
        assert_eq!(
            read_log(&write_log(&log).expect("write")).expect("reads back"),
            log
        );
        let back = format!(
            "{}\n{}\n",
            line(2, REQUEST_LOG_SCHEMA),
            line(2, REQUEST_LOG_SCHEMA)
        );
        assert!(matches!(
            read_log(&back),
            Err(LogError::Line { line: 2, .. })
        ));
        let wrong = line(1, "airlock.plan-request/v1");
        assert!(matches!(
            read_log(&wrong),
            Err(LogError::Line { line: 1, .. })
        ));
        assert!(matches!(read_log("\n \n"), Err(LogError::Empty)));
        assert!(matches!(
            read_log("{\"seq\":1}"),
            Err(LogError::Line { line: 1, .. })
        ));
    }
}
