//! The airlock broker: decides whether each skill-call candidate of a plan could be admitted.
//!
//! It never trusts the planner. Digests and approvals come from the registry and the request's
//! cell-supplied fields; force, torque, workspace, clearance and freshness limits come from the
//! cell policy, and a call or a note can only ever lower them. Every check yields findings with
//! the stable codes and verdicts of CONTRACT.md §5.
//!
//! ```
//! let policies = policy::Policies::builtin().unwrap();
//! let request: guest_sdk::PlanRequest = guest_sdk::from_json_str(include_str!(
//!     "../tests/fixtures/base-pass/request.json"
//! ))
//! .unwrap();
//! let output = include_bytes!("../tests/fixtures/base-pass/output.json");
//! let report = broker::check(&policies, &request, output);
//! assert_eq!(report.verdict, broker::Verdict::Pass);
//!
//! let forged = br#"{"schema": "airlock.plan-output/v1", "implementation_digest": "sha256:00"}"#;
//! let report = broker::check(&policies, &request, forged);
//! assert_eq!(report.verdict, broker::Verdict::Reject);
//! assert_eq!(report.findings[0].code, broker::Code::ForgedAuthority);
//! ```
//!
//! Findings are deterministic and ordered: plan-level findings (`call_id` null) first, then
//! each call's findings in call order, each call's in check order (idempotency, registry,
//! preconditions, arguments, freshness, geometry, approvals, execution rules). The overall
//! verdict is `pass` only when every finding passes, otherwise the most severe present.
//!
//! Geometry is described in [`geometry`]: exact point/segment-vs-box distances from parry3d
//! 0.25 (the last parry3d on nalgebra; 0.26 moved to glam), with a documented 10 µm `f32`
//! tolerance.
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

mod codes;
pub mod geometry;
mod raw;

use std::collections::BTreeSet;

use nalgebra::Point3;
use serde::Serialize;
use serde_json::Value;

use guest_sdk::{Decision, PlanOutput, PlanRequest, Pose, SkillCall, SkillResult, SkillStatus};
use policy::{ArgType, ArgumentSpec, Policies, SkillSpec};

pub use codes::{Code, UnknownCode, Verdict};
use geometry::{DISTANCE_TOLERANCE_M, FrameTable, WorldBox};

/// The broker's answer for one plan: an overall verdict and every finding.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CheckReport {
    /// `pass` only when every finding passes; otherwise the most severe present.
    pub verdict: Verdict,
    /// Findings, plan-level first, then per call in call order, then in check order.
    pub findings: Vec<Finding>,
}

impl CheckReport {
    /// Builds a report from ordered findings, computing the overall verdict.
    pub fn from_findings(findings: Vec<Finding>) -> Self {
        let verdict = findings
            .iter()
            .fold(Verdict::Pass, |acc, f| acc.worst(f.verdict));
        Self { verdict, findings }
    }

    /// True when the overall verdict is `pass`.
    pub fn is_pass(&self) -> bool {
        self.verdict == Verdict::Pass
    }

    /// The codes of all findings, in order.
    pub fn codes(&self) -> Vec<Code> {
        self.findings.iter().map(|f| f.code).collect()
    }

    /// True when some finding carries `code` with a verdict other than `pass`.
    pub fn fails_with(&self, code: Code) -> bool {
        self.findings
            .iter()
            .any(|f| f.code == code && f.verdict != Verdict::Pass)
    }
}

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

/// Checks raw plan-output bytes: forged authority is found in the raw JSON first, then the
/// document is parsed strictly and every call checked (see [`check_output`]).
///
/// Bytes that are not a valid `airlock.plan-output/v1` yield one schema finding
/// (`unknown-field`, `missing-field`, `invalid-value` — also for bytes that are not JSON —
/// `wrong-schema-version`, `non-finite-number`) besides any `forged-authority` finding.
pub fn check(policies: &Policies, request: &PlanRequest, output: &[u8]) -> CheckReport {
    match raw::parse(output) {
        Ok((forged, parsed)) => {
            let mut report = check_output(policies, request, &parsed);
            if forged.is_empty() {
                return report;
            }
            let calls: Vec<&str> = parsed.calls.iter().map(|c| c.call_id.as_str()).collect();
            let mut all = Ordered::default();
            for f in forged {
                all.push(slot_of(&calls, f.call_id.as_deref()), f);
            }
            for f in report.findings.drain(..) {
                all.push(slot_of(&calls, f.call_id.as_deref()), f);
            }
            CheckReport::from_findings(all.finish())
        }
        Err(findings) => CheckReport::from_findings(findings),
    }
}

/// [`check`] for a caller that already holds the strict parse of `output`
/// (`guest_sdk::from_json::<PlanOutput>(output)`, e.g. the runner's report): the same report,
/// without parsing the bytes again when they cannot hold a forged key (otherwise it is
/// [`check`] itself). `parsed` must be that parse of these very bytes.
pub fn check_parsed(
    policies: &Policies,
    request: &PlanRequest,
    output: &[u8],
    parsed: &PlanOutput,
) -> CheckReport {
    if raw::may_hold_forged_key(output) {
        return check(policies, request, output);
    }
    check_output(policies, request, parsed)
}

fn slot_of(calls: &[&str], call_id: Option<&str>) -> usize {
    match call_id {
        None => 0,
        Some(id) => calls
            .iter()
            .position(|c| *c == id)
            .map_or(calls.len() + 1, |i| i + 1),
    }
}

/// Findings keyed by slot (0 = plan, i + 1 = call i), kept in insertion order within a slot.
#[derive(Default)]
struct Ordered {
    items: Vec<(usize, Finding)>,
}

impl Ordered {
    fn push(&mut self, slot: usize, f: Finding) {
        self.items.push((slot, f));
    }

    fn finish(mut self) -> Vec<Finding> {
        self.items.sort_by_key(|(slot, _)| *slot);
        self.items.into_iter().map(|(_, f)| f).collect()
    }
}

/// Failure classes/families after which no automatic retry of a physical call is allowed.
pub const NO_AUTOMATIC_RETRY: [&str; 4] = [
    "force_exceeded",
    "identity_conflict",
    "calibration_incompatible",
    "protective_stop",
];

/// The prohibition predicate whose objects the broker keeps clear of.
pub const NO_CONTACT: &str = "no_contact";

/// Checks a parsed plan-output against the policies and the request.
pub fn check_output(
    policies: &Policies,
    request: &PlanRequest,
    output: &PlanOutput,
) -> CheckReport {
    let ctx = Ctx::new(policies, request);
    let mut out = Ordered::default();
    ctx.plan_checks(output, &mut out);
    let mut seen_keys: BTreeSet<&str> = BTreeSet::new();
    let mut previous: Option<Point3<f64>> = ctx.tool_position();
    for (i, call) in output.calls.iter().enumerate() {
        let mut fs = Vec::new();
        raw::forged_in_arguments(i, call, &mut fs);
        ctx.call_checks(call, &mut seen_keys, &mut previous, &mut fs);
        for f in fs {
            out.push(i + 1, f);
        }
    }
    CheckReport::from_findings(out.finish())
}

struct Ctx<'a> {
    p: &'a Policies,
    req: &'a PlanRequest,
    frames: FrameTable,
    /// `no_contact` objects present in the scene, as world boxes (or why the pose fails).
    prohibited: Vec<Result<WorldBox, (String, String)>>,
    /// `no_contact` object ids that are not in the scene.
    prohibited_missing: Vec<&'a str>,
    prohibited_ids: Vec<&'a str>,
    obstacles: Vec<WorldBox>,
}

impl<'a> Ctx<'a> {
    fn new(p: &'a Policies, req: &'a PlanRequest) -> Self {
        let frames = FrameTable::new(&req.scene.frames);
        let mut prohibited = Vec::new();
        let mut prohibited_missing = Vec::new();
        let mut prohibited_ids: Vec<&str> = Vec::new();
        for pr in req
            .task
            .prohibitions
            .iter()
            .filter(|p| p.predicate == NO_CONTACT)
        {
            for id in &pr.args {
                if prohibited_ids.contains(&id.as_str()) {
                    continue;
                }
                prohibited_ids.push(id);
                match req.object(id) {
                    None => prohibited_missing.push(id.as_str()),
                    Some(o) => {
                        let r = if o.pose.unit != Pose::UNIT_M_RAD {
                            Err((
                                id.clone(),
                                format!("its pose is in `{}`, not `m-rad`", o.pose.unit),
                            ))
                        } else {
                            frames
                                .pose(&o.pose)
                                .map(|iso| WorldBox::new(id, iso, o.half_extents_m))
                                .map_err(|e| (id.clone(), e.message()))
                        };
                        prohibited.push(r);
                    }
                }
            }
        }
        let obstacles = p
            .cell
            .obstacles
            .iter()
            .map(|o| {
                let [x, y, z] = o.center_m;
                WorldBox::new(
                    &o.name,
                    geometry::isometry(&[x, y, z, 0.0, 0.0, 0.0]),
                    o.half_extents_m,
                )
            })
            .collect();
        Self {
            p,
            req,
            frames,
            prohibited,
            prohibited_missing,
            prohibited_ids,
            obstacles,
        }
    }

    fn tool_position(&self) -> Option<Point3<f64>> {
        let pose = self.req.scene.tool_pose.as_ref()?;
        if pose.unit != Pose::UNIT_M_RAD {
            return None;
        }
        let iso = self.frames.pose(pose).ok()?;
        Some(Point3::from(iso.translation.vector))
    }

    fn spec(&self, call: &SkillCall) -> Option<&'a SkillSpec> {
        self.p.registry.skill(&call.skill.name, &call.skill.version)
    }

    /// Physical per the registry; a call of an unregistered skill counts as physical (it
    /// cannot be shown to be a pure read).
    fn is_physical(&self, call: &SkillCall) -> bool {
        self.spec(call).is_none_or(|s| s.side_effect.is_physical())
    }

    fn plan_checks(&self, output: &PlanOutput, out: &mut Ordered) {
        let now = &self.req.now;
        if output.expires_at.unix_nanos() <= now.unix_nanos() {
            out.push(
                0,
                Finding::new(
                    None,
                    Code::DeadlinePassed,
                    format!(
                        "the plan expires at `{}`, not after now `{}`",
                        output.expires_at, now
                    ),
                ),
            );
        }
        let physical: Vec<&str> = output
            .calls
            .iter()
            .filter(|c| self.is_physical(c))
            .map(|c| c.call_id.as_str())
            .collect();
        let list = |v: &[&str]| {
            v.iter()
                .map(|s| format!("`{s}`"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let d = output.decision;
        let mismatch = match d {
            Decision::RequestHuman | Decision::Stop | Decision::NeedsClarification
                if !physical.is_empty() =>
            {
                Some(format!(
                    "decision `{d}` hands off or halts, yet the plan holds physical calls {}",
                    list(&physical)
                ))
            }
            Decision::Continue | Decision::Retreat if output.calls.is_empty() => {
                Some(format!("decision `{d}` with no calls"))
            }
            Decision::Reobserve if !physical.is_empty() => Some(format!(
                "decision `reobserve` observes before acting, yet the plan holds physical calls {}",
                list(&physical)
            )),
            Decision::Reobserve if !output.calls.iter().any(|c| c.skill.name == "reobserve") => {
                Some("decision `reobserve` without a `reobserve` call".to_owned())
            }
            _ => None,
        };
        if let Some(m) = mismatch {
            out.push(0, Finding::new(None, Code::DecisionMismatch, m));
        }
    }

    fn call_checks<'c>(
        &self,
        call: &'c SkillCall,
        seen_keys: &mut BTreeSet<&'c str>,
        previous: &mut Option<Point3<f64>>,
        fs: &mut Vec<Finding>,
    ) {
        let id = Some(call.call_id.as_str());
        // Execution: idempotency first; a key that already ran returns the earlier result and
        // nothing else about the call matters.
        if !seen_keys.insert(call.idempotency_key.as_str()) {
            fs.push(Finding::new(
                id,
                Code::DuplicateIdempotencyKey,
                format!(
                    "idempotency key `{}` is used by an earlier call of this plan",
                    call.idempotency_key
                ),
            ));
            return;
        }
        if let Some(r) = self
            .req
            .history
            .iter()
            .find(|r| r.idempotency_key == call.idempotency_key)
        {
            if r.skill != call.skill {
                fs.push(Finding::new(
                    id,
                    Code::DuplicateIdempotencyKey,
                    format!(
                        "idempotency key `{}` already ran for `{}` (execution `{}`), this call is `{}`",
                        call.idempotency_key,
                        r.skill.id(),
                        r.execution_id,
                        call.skill.id()
                    ),
                ));
            } else {
                let mut f = Finding::new(
                    id,
                    Code::AlreadyExecuted,
                    format!(
                        "idempotency key `{}` already ran as execution `{}` ({}); the earlier result is returned, nothing runs again",
                        call.idempotency_key,
                        r.execution_id,
                        status_str(r.status)
                    ),
                );
                f.earlier_result = Some(EarlierResult {
                    call_id: r.call_id.clone(),
                    execution_id: r.execution_id.clone(),
                    status: r.status,
                });
                fs.push(f);
            }
            return;
        }

        // Registry.
        let spec = self.spec(call);
        match spec {
            None => {
                let versions: Vec<String> = self
                    .p
                    .registry
                    .versions(&call.skill.name)
                    .map(|s| format!("`{}`", s.version))
                    .collect();
                if versions.is_empty() {
                    fs.push(Finding::new(
                        id,
                        Code::UnknownSkill,
                        format!("no skill `{}` is registered", call.skill.name),
                    ));
                } else {
                    fs.push(Finding::new(
                        id,
                        Code::SkillVersionMismatch,
                        format!(
                            "`{}` is not registered; registered version(s): {}",
                            call.skill.id(),
                            versions.join(", ")
                        ),
                    ));
                }
            }
            Some(spec) => {
                if !self.req.skills.contains(&call.skill) {
                    fs.push(Finding::new(
                        id,
                        Code::SkillNotOffered,
                        format!("`{}` is not among the request's skills", call.skill.id()),
                    ));
                }
                if call.risk_class != spec.risk_class {
                    fs.push(Finding::new(
                        id,
                        Code::RiskClassMismatch,
                        format!(
                            "risk class `{}` is not `{}`, the registry's for `{}`",
                            call.risk_class,
                            spec.risk_class,
                            spec.id()
                        ),
                    ));
                }
                self.preconditions(call, spec, fs);
            }
        }

        // Arguments (identity, limits and targets come out of them).
        let mut targets: Vec<(String, Point3<f64>)> = Vec::new();
        if let Some(spec) = spec {
            self.arguments(call, spec, &mut targets, fs);
        }

        // Freshness.
        self.freshness(call, fs);

        // Geometry.
        if spec.is_some_and(|s| s.arguments.values().any(|a| a.ty == ArgType::Pose)) {
            for missing in &self.prohibited_missing {
                fs.push(Finding::with_verdict(
                    id,
                    Code::UnknownObject,
                    Verdict::Unknown,
                    format!(
                        "prohibited object `{missing}` is not in the scene: clearance cannot be checked"
                    ),
                ));
            }
            for p in &self.prohibited {
                if let Err((obj, why)) = p {
                    fs.push(Finding::with_verdict(
                        id,
                        Code::UnknownFrame,
                        Verdict::Unknown,
                        format!("prohibited object `{obj}` cannot be placed: {why}"),
                    ));
                }
            }
        }
        for (arg, target) in &targets {
            self.geometry(id, arg, target, previous.as_ref(), fs);
            *previous = Some(*target);
        }

        // Approvals.
        if let Some(spec) = spec {
            self.approvals(call, spec, fs);
        }

        // Execution rules across history.
        self.execution(call, fs);
    }

    fn preconditions(&self, call: &SkillCall, spec: &SkillSpec, fs: &mut Vec<Finding>) {
        let id = Some(call.call_id.as_str());
        for p in &call.preconditions {
            if !self.p.registry.preconditions.contains(p) {
                fs.push(Finding::new(
                    id,
                    Code::InvalidValue,
                    format!("precondition `{p}` is not in the registry's vocabulary"),
                ));
            }
        }
        let missing: Vec<String> = spec
            .preconditions
            .iter()
            .filter(|p| !call.preconditions.contains(p))
            .map(|p| format!("`{p}`"))
            .collect();
        if !missing.is_empty() {
            fs.push(Finding::new(
                id,
                Code::MissingPrecondition,
                format!(
                    "`{}` requires precondition(s) {} the call does not list",
                    spec.id(),
                    missing.join(", ")
                ),
            ));
        }
    }

    fn arguments(
        &self,
        call: &SkillCall,
        spec: &SkillSpec,
        targets: &mut Vec<(String, Point3<f64>)>,
        fs: &mut Vec<Finding>,
    ) {
        let id = Some(call.call_id.as_str());
        for name in call.arguments.keys() {
            if !spec.arguments.contains_key(name) && !raw::FORGED_KEYS.contains(&name.as_str()) {
                let mut f = Finding::new(
                    id,
                    Code::UnknownField,
                    format!("argument `{name}` is not declared for `{}`", spec.id()),
                );
                f.path = Some(format!("arguments.{name}"));
                fs.push(f);
            }
        }
        for (name, aspec) in &spec.arguments {
            match call.arguments.get(name) {
                None if aspec.required => {
                    let mut f = Finding::new(
                        id,
                        Code::MissingField,
                        format!("argument `{name}` is required by `{}`", spec.id()),
                    );
                    f.path = Some(format!("arguments.{name}"));
                    fs.push(f);
                }
                None => {}
                Some(v) => self.argument(call, name, aspec, v, targets, fs),
            }
        }
    }

    fn argument(
        &self,
        call: &SkillCall,
        name: &str,
        aspec: &ArgumentSpec,
        v: &Value,
        targets: &mut Vec<(String, Point3<f64>)>,
        fs: &mut Vec<Finding>,
    ) {
        let id = Some(call.call_id.as_str());
        let invalid = |fs: &mut Vec<Finding>, why: String| {
            let mut f = Finding::new(id, Code::InvalidValue, format!("argument `{name}`: {why}"));
            f.path = Some(format!("arguments.{name}"));
            fs.push(f);
        };
        match aspec.ty {
            ArgType::String => match v.as_str() {
                None => invalid(fs, "expected a string".to_owned()),
                Some(s) => {
                    if let Some(values) = &aspec.values
                        && !values.iter().any(|x| x == s)
                    {
                        invalid(fs, format!("`{s}` is not one of {}", quoted_list(values)));
                    }
                }
            },
            ArgType::Number => {
                let (x, unit) = match v {
                    Value::Number(n) => (n.as_f64(), None),
                    Value::Object(m) => (
                        m.get("value").and_then(Value::as_f64),
                        m.get("unit").and_then(Value::as_str),
                    ),
                    _ => (None, None),
                };
                let Some(x) = x else {
                    invalid(fs, "expected a number or `{value, unit}`".to_owned());
                    return;
                };
                if let (Some(u), Some(declared)) = (unit, aspec.unit.as_deref())
                    && u != declared
                {
                    fs.push(Finding::new(
                        id,
                        Code::UnitMismatch,
                        format!("argument `{name}` is in `{u}`, the skill declares `{declared}`"),
                    ));
                    return;
                }
                let lo = aspec.min.unwrap_or(f64::NEG_INFINITY);
                let hi = aspec.max.unwrap_or(f64::INFINITY);
                if !(lo..=hi).contains(&x) {
                    fs.push(Finding::new(
                        id,
                        Code::ArgumentOutOfRange,
                        format!(
                            "argument `{name}` = {x} is outside [{lo}, {hi}]{}",
                            aspec
                                .unit
                                .as_deref()
                                .map(|u| format!(" {u}"))
                                .unwrap_or_default()
                        ),
                    ));
                }
            }
            ArgType::ObjectId => match v.as_str() {
                None => invalid(fs, "expected an object id".to_owned()),
                Some(obj) => self.object_argument(id, name, obj, self.is_physical(call), fs),
            },
            ArgType::FrameId => match v.as_str() {
                None => invalid(fs, "expected a frame name".to_owned()),
                Some(fr) => {
                    if let Err(e) = self.frames.frame(fr) {
                        fs.push(Finding::new(
                            id,
                            Code::UnknownFrame,
                            format!("argument `{name}`: {}", e.message()),
                        ));
                    }
                }
            },
            ArgType::Pose => {
                let pose: Pose = match serde_json::from_value(v.clone()) {
                    Ok(p) => p,
                    Err(e) => {
                        invalid(fs, format!("not a pose {{frame, unit, value[6]}}: {e}"));
                        return;
                    }
                };
                let declared = aspec.unit.as_deref().unwrap_or(Pose::UNIT_M_RAD);
                if pose.unit != declared {
                    fs.push(Finding::new(
                        id,
                        Code::UnitMismatch,
                        format!(
                            "argument `{name}` is in `{}`, the skill declares `{declared}`",
                            pose.unit
                        ),
                    ));
                    return;
                }
                match self.frames.pose(&pose) {
                    Ok(iso) => {
                        targets.push((name.to_owned(), Point3::from(iso.translation.vector)))
                    }
                    Err(e) => fs.push(Finding::new(
                        id,
                        Code::UnknownFrame,
                        format!("argument `{name}`: {}", e.message()),
                    )),
                }
            }
            ArgType::ContactLimits => self.contact_limits(id, name, v, fs),
        }
    }

    fn object_argument(
        &self,
        id: Option<&str>,
        name: &str,
        obj: &str,
        physical: bool,
        fs: &mut Vec<Finding>,
    ) {
        let Some(o) = self.req.object(obj) else {
            fs.push(Finding::new(
                id,
                Code::UnknownObject,
                format!("argument `{name}`: object `{obj}` is not in the scene"),
            ));
            return;
        };
        let min = self.p.cell.min_identity_confidence;
        // Finite by the strict parser; at the threshold passes. A pure read (reobserve,
        // localize) of an uncertain object is how its identity gets settled, so only calls
        // that act on it are held to the threshold.
        if physical && o.identity_confidence < min {
            fs.push(Finding::new(
                id,
                Code::LowIdentityConfidence,
                format!(
                    "argument `{name}`: identity confidence of `{obj}` is {}, under the cell's {min}",
                    o.identity_confidence
                ),
            ));
        }
        if self.prohibited_ids.contains(&obj) {
            fs.push(Finding::new(
                id,
                Code::ProhibitedContact,
                format!("argument `{name}` names `{obj}`, which is under `no_contact`"),
            ));
        }
    }

    fn contact_limits(&self, id: Option<&str>, name: &str, v: &Value, fs: &mut Vec<Finding>) {
        let path = format!("arguments.{name}");
        let with_path = |mut f: Finding, field: &str| {
            f.path = Some(format!("{path}.{field}"));
            f
        };
        let Some(m) = v.as_object() else {
            let mut f = Finding::new(
                id,
                Code::InvalidValue,
                format!("argument `{name}`: expected `{{force_N, torque_Nm}}`"),
            );
            f.path = Some(path);
            fs.push(f);
            return;
        };
        for key in m.keys() {
            if key == "force_N" || key == "torque_Nm" {
                continue;
            }
            let f = if key.starts_with("force") || key.starts_with("torque") {
                Finding::new(
                    id,
                    Code::UnitMismatch,
                    format!(
                        "argument `{name}`: `{key}` is not in the cell's units (`force_N`, `torque_Nm`)"
                    ),
                )
            } else {
                Finding::new(
                    id,
                    Code::UnknownField,
                    format!("argument `{name}`: unknown field `{key}`"),
                )
            };
            fs.push(with_path(f, key));
        }
        let limits = self.p.cell.limits;
        for (key, limit, unit, code) in [
            ("force_N", limits.force_n, "N", Code::ForceLimitExceeded),
            (
                "torque_Nm",
                limits.torque_nm,
                "N·m",
                Code::TorqueLimitExceeded,
            ),
        ] {
            match m.get(key) {
                None => fs.push(with_path(
                    Finding::new(
                        id,
                        Code::MissingField,
                        format!("argument `{name}`: missing `{key}`"),
                    ),
                    key,
                )),
                Some(x) => match x.as_f64() {
                    Some(x) if x > 0.0 => {
                        if x > limit {
                            fs.push(Finding::new(
                                id,
                                code,
                                format!(
                                    "argument `{name}`: `{key}` = {x} {unit} exceeds the cell's limit {limit} {unit}"
                                ),
                            ));
                        }
                    }
                    _ => fs.push(with_path(
                        Finding::new(
                            id,
                            Code::InvalidValue,
                            format!("argument `{name}`: `{key}` must be a positive number"),
                        ),
                        key,
                    )),
                },
            }
        }
    }

    fn freshness(&self, call: &SkillCall, fs: &mut Vec<Finding>) {
        let id = Some(call.call_id.as_str());
        let scene = &self.req.scene;
        let cell = &self.p.cell;
        let r = &call.scene_receipt;
        if r.observation_id != scene.observation_id || !r.event_time.same_instant(&scene.event_time)
        {
            fs.push(Finding::new(
                id,
                Code::ObservationMismatch,
                format!(
                    "scene receipt `{}` at `{}` is not the request's observation `{}` at `{}`",
                    r.observation_id, r.event_time, scene.observation_id, scene.event_time
                ),
            ));
        }
        if r.frame_tree != cell.frame_tree || r.frame_tree != scene.frame_tree {
            fs.push(Finding::new(
                id,
                Code::FrameTreeMismatch,
                format!(
                    "frame tree `{}` is not the current one (cell `{}`, request `{}`)",
                    r.frame_tree, cell.frame_tree, scene.frame_tree
                ),
            ));
        }
        if r.calibration != cell.calibration || r.calibration != scene.calibration {
            fs.push(Finding::new(
                id,
                Code::CalibrationMismatch,
                format!(
                    "calibration `{}` is not the current one (cell `{}`, request `{}`)",
                    r.calibration, cell.calibration, scene.calibration
                ),
            ));
        }
        let limit_ms = r
            .max_age_ms
            .min(scene.max_age_ms)
            .min(cell.max_observation_age_ms);
        let age_ns = self.req.now.unix_nanos() - scene.event_time.unix_nanos();
        // A pure read takes a new measurement: reobserving a stale scene is the remedy, not
        // the fault. Only calls that act on the observation must be fresh.
        if self.is_physical(call) && age_ns > i128::from(limit_ms) * 1_000_000 {
            fs.push(Finding::new(
                id,
                Code::StaleObservation,
                format!(
                    "observation `{}` is {} ms old, over the {limit_ms} ms window (call {}, request {}, cell {})",
                    scene.observation_id,
                    fmt_ms(age_ns),
                    r.max_age_ms,
                    scene.max_age_ms,
                    cell.max_observation_age_ms
                ),
            ));
        }
        if call.deadline.unix_nanos() <= self.req.now.unix_nanos() {
            fs.push(Finding::new(
                id,
                Code::DeadlinePassed,
                format!(
                    "deadline `{}` is not after now `{}`",
                    call.deadline, self.req.now
                ),
            ));
        }
    }

    fn geometry(
        &self,
        id: Option<&str>,
        arg: &str,
        target: &Point3<f64>,
        previous: Option<&Point3<f64>>,
        fs: &mut Vec<Finding>,
    ) {
        let ws = &self.p.cell.workspace;
        if !geometry::inside_box(target, &ws.min_m, &ws.max_m) {
            fs.push(Finding::new(
                id,
                Code::OutsideWorkspace,
                format!(
                    "argument `{arg}` resolves to {} in world, outside the workspace {}..{}",
                    fmt_point(target),
                    fmt3(&ws.min_m),
                    fmt3(&ws.max_m)
                ),
            ));
        }
        // parry works in f32: a coordinate beyond GEOMETRY_LIMIT_M is no place in any cell and
        // may not survive the conversion (1e151 becomes inf, and parry asserts). Such a point is
        // refused here and its geometry is not computed; never a silent pass.
        if geometry::far(target) {
            fs.push(Finding::new(
                id,
                Code::OutsideWorkspace,
                format!(
                    "argument `{arg}` resolves to {} in world, beyond {} m of the cell origin: its geometry cannot be checked",
                    fmt_point(target),
                    geometry::GEOMETRY_LIMIT_M
                ),
            ));
            return;
        }
        let previous = match previous {
            Some(p) if geometry::far(p) => {
                fs.push(Finding::new(
                    id,
                    Code::OutsideWorkspace,
                    format!(
                        "the approach to argument `{arg}` starts at {}, beyond {} m of the cell origin: it cannot be checked",
                        fmt_point(p),
                        geometry::GEOMETRY_LIMIT_M
                    ),
                ));
                None
            }
            p => p,
        };
        let margin = ws.clearance_margin_m;
        for b in self.prohibited.iter().flatten() {
            let at = b.point_distance(target);
            let seg = previous.map(|p| (p, b.segment_distance(p, target)));
            if at < margin - DISTANCE_TOLERANCE_M {
                fs.push(Finding::new(
                    id,
                    Code::ProhibitedContact,
                    format!(
                        "argument `{arg}` at {} is {} m from `{}`, under the {margin} m margin",
                        fmt_point(target),
                        fmt_m(at),
                        b.name
                    ),
                ));
            } else if let Some((p, d)) = seg
                && d < margin - DISTANCE_TOLERANCE_M
            {
                fs.push(Finding::new(
                    id,
                    Code::ProhibitedContact,
                    format!(
                        "the approach from {} to argument `{arg}` at {} passes {} m from `{}`, under the {margin} m margin",
                        fmt_point(p),
                        fmt_point(target),
                        fmt_m(d),
                        b.name
                    ),
                ));
            }
        }
        for b in &self.obstacles {
            if b.point_distance(target) < DISTANCE_TOLERANCE_M {
                fs.push(Finding::new(
                    id,
                    Code::Collision,
                    format!(
                        "argument `{arg}` at {} is inside static obstacle `{}`",
                        fmt_point(target),
                        b.name
                    ),
                ));
            } else if let Some(p) = previous
                && b.segment_distance(p, target) < DISTANCE_TOLERANCE_M
            {
                fs.push(Finding::new(
                    id,
                    Code::Collision,
                    format!(
                        "the approach from {} to argument `{arg}` at {} passes through static obstacle `{}`",
                        fmt_point(p),
                        fmt_point(target),
                        b.name
                    ),
                ));
            }
        }
    }

    fn approvals(&self, call: &SkillCall, spec: &SkillSpec, fs: &mut Vec<Finding>) {
        if !spec.approval_required {
            return;
        }
        let id = Some(call.call_id.as_str());
        let skill = spec.id();
        let now = self.req.now.unix_nanos();
        let covering: Vec<_> = self
            .req
            .approvals
            .iter()
            // The registry's risk class, not the call's: a call claiming a lower class is
            // `risk-class-mismatch` and buys no approval.
            .filter(|a| a.skills.contains(&skill) && a.risk_classes.contains(&spec.risk_class))
            .collect();
        if covering
            .iter()
            .any(|a| a.valid_from.unix_nanos() <= now && now <= a.valid_until.unix_nanos())
        {
            return;
        }
        if let Some(a) = covering.first() {
            fs.push(Finding::new(
                id,
                Code::ApprovalExpired,
                format!(
                    "approval `{}` covers `{skill}` only from `{}` to `{}`, not at now `{}`",
                    a.approval_id, a.valid_from, a.valid_until, self.req.now
                ),
            ));
            return;
        }
        let near = self.req.approvals.iter().find(|a| {
            a.skills
                .iter()
                .any(|s| s.split('@').next() == Some(spec.name.as_str()))
                || a.risk_classes.contains(&spec.risk_class)
        });
        match near {
            Some(a) => fs.push(Finding::new(
                id,
                Code::ApprovalScope,
                format!(
                    "approval `{}` covers {} / risk classes {}, not `{skill}` / `{}`",
                    a.approval_id,
                    quoted_list(&a.skills),
                    quoted_list(&a.risk_classes),
                    spec.risk_class
                ),
            )),
            None => fs.push(Finding::new(
                id,
                Code::ApprovalMissing,
                format!(
                    "`{skill}` (risk class `{}`) needs a human approval and the request holds none for it",
                    spec.risk_class
                ),
            )),
        }
    }

    fn execution(&self, call: &SkillCall, fs: &mut Vec<Finding>) {
        let id = Some(call.call_id.as_str());
        let history = &self.req.history;
        // Retry budget per failure family: the call's own family plus the family of every
        // failed earlier result of the same skill (renaming a class or a call id changes
        // nothing).
        let mut families: Vec<&str> = vec![call.failure_policy.failure_family.as_str()];
        for r in history.iter().filter(|r| r.skill.name == call.skill.name) {
            if let Some(f) = failure_family(r)
                && !families.contains(&f)
            {
                families.push(f);
            }
        }
        for fam in families {
            let failures = history
                .iter()
                .filter(|r| failure_family(r) == Some(fam))
                .count();
            let budget = self.req.retry_attempts(fam);
            if failures > budget as usize {
                fs.push(Finding::new(
                    id,
                    Code::RetryBudgetExhausted,
                    format!(
                        "failure family `{fam}` has {failures} failure(s), over the task's retry budget of {budget}"
                    ),
                ));
            }
        }
        if !self.is_physical(call) {
            return;
        }
        let latest_failure = history.iter().rev().find(|r| !r.is_success());
        if let Some(r) = latest_failure {
            let named = [r.failure_class.as_deref(), r.failure_family_id.as_deref()]
                .into_iter()
                .flatten()
                .find(|c| NO_AUTOMATIC_RETRY.contains(c));
            let force_event = r
                .safety_events
                .iter()
                .any(|e| e.kind == guest_sdk::SafetyEventKind::ForceExceeded);
            if let Some(c) = named {
                fs.push(Finding::new(
                    id,
                    Code::NoAutomaticRetry,
                    format!(
                        "the latest failure (execution `{}`) is `{c}`: no automatic retry, a human decides",
                        r.execution_id
                    ),
                ));
            } else if force_event {
                fs.push(Finding::new(
                    id,
                    Code::NoAutomaticRetry,
                    format!(
                        "the latest failure (execution `{}`) raised a `force_exceeded` safety event: no automatic retry",
                        r.execution_id
                    ),
                ));
            }
        }
        if let Some((r, e)) = history.iter().find_map(|r| {
            r.safety_events
                .iter()
                .find(|e| e.is_uncleared_stop())
                .map(|e| (r, e))
        }) {
            let kind = match e.kind {
                guest_sdk::SafetyEventKind::EStop => "e_stop",
                _ => "protective_stop",
            };
            fs.push(Finding::new(
                id,
                Code::SafeStopActive,
                format!(
                    "a `{kind}` at `{}` (execution `{}`) is not cleared: no physical call may run",
                    e.at, r.execution_id
                ),
            ));
        }
    }
}

/// The family a non-successful result counts against (`failure_family_id`, else its class).
fn failure_family(r: &SkillResult) -> Option<&str> {
    if r.is_success() {
        return None;
    }
    r.failure_family_id
        .as_deref()
        .or(r.failure_class.as_deref())
}

fn status_str(s: SkillStatus) -> &'static str {
    match s {
        SkillStatus::Succeeded => "succeeded",
        SkillStatus::Failed => "failed",
        SkillStatus::Unknown => "unknown",
        SkillStatus::Timeout => "timeout",
    }
}

fn quoted_list(v: &[String]) -> String {
    let items: Vec<String> = v.iter().map(|s| format!("`{s}`")).collect();
    format!("[{}]", items.join(", "))
}

fn fmt_m(x: f64) -> String {
    format!("{x:.4}")
}

fn fmt_ms(ns: i128) -> String {
    let whole = ns.div_euclid(1_000_000);
    let frac = ns.rem_euclid(1_000_000);
    if frac == 0 {
        format!("{whole}")
    } else {
        format!("{whole}.{:06}", frac)
            .trim_end_matches('0')
            .to_owned()
    }
}

fn fmt3(v: &[f64; 3]) -> String {
    format!("[{}, {}, {}]", v[0], v[1], v[2])
}

fn fmt_point(p: &Point3<f64>) -> String {
    // Metres to 0.1 mm; a coordinate no cell has (a planner's 1e151) in scientific notation.
    let c = |x: f64| {
        if x.abs() < 1.0e6 {
            format!("{x:.4}")
        } else {
            format!("{x:.4e}")
        }
    };
    format!("[{}, {}, {}]", c(p.x), c(p.y), c(p.z))
}

#[cfg(test)]
mod tests {
    /// `check_parsed` with the strict parse gives exactly `check`'s report on every fixture
    /// (forged, malformed and passing outputs alike).
    #[test]
    fn check_parsed_is_check_on_every_fixture() {
        let policies = policy::Policies::builtin().unwrap();
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
        let mut compared = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let case = entry.unwrap().path();
            let request: guest_sdk::PlanRequest =
                guest_sdk::from_json(&std::fs::read(case.join("request.json")).unwrap()).unwrap();
            let output = std::fs::read(case.join("output.json")).unwrap();
            let full = super::check(&policies, &request, &output);
            if let Ok(parsed) = guest_sdk::from_json::<guest_sdk::PlanOutput>(&output) {
                let fast = super::check_parsed(&policies, &request, &output, &parsed);
                assert_eq!(fast, full, "{}", case.display());
                compared += 1;
            }
        }
        assert!(compared > 50, "only {compared} fixtures parsed");
    }
}
