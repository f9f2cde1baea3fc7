//! The recovery state machine (`policies/recovery.toml`, design text §8) applied to one
//! request: the cell's state derived from the request's evidence, and the planner's decision
//! and calls judged as a transition.
//!
//! The evidence rules here are the ones the broker's execution checks use (`no-automatic-retry`,
//! `safe-stop-active`, the retry budgets), so the state machine and the broker read one policy
//! the same way. [`judge`] is what replay calls at every checkpoint; [`finding`] turns an
//! illegal transition into the finding `illegal-transition`.
//!
//! ```
//! let p = policy::Policies::builtin().unwrap();
//! let req: guest_sdk::PlanRequest = guest_sdk::from_json_str(include_str!(
//!     "../tests/fixtures/base-pass/request.json"
//! ))
//! .unwrap();
//! let out: guest_sdk::PlanOutput = guest_sdk::from_json(include_bytes!(
//!     "../tests/fixtures/base-pass/output.json"
//! ))
//! .unwrap();
//! let j = broker::recovery::judge(&p, &req, &out, policy::BrokerOutcome::Admitted);
//! assert_eq!(j.legal, Some(true));
//! assert!(broker::recovery::finding(&p, &j).is_none());
//! ```

use guest_sdk::{PlanOutput, PlanRequest, SafetyEvent, SafetyEventKind, SkillResult, SkillStatus};
use policy::{BrokerOutcome, Condition, DeriveRule, EventSource, Guard, Policies};
use serde::Serialize;

use crate::fmt::failure_family;
use crate::{Code, Finding, call_digest};

/// Why no automatic retry is allowed.
#[derive(Clone, Copy, Debug)]
pub enum NoRetry<'a> {
    /// The latest failure's class or family is one with `automatic_retry = false`.
    Failure {
        /// The latest failure.
        result: &'a SkillResult,
        /// Its class or family that forbids retry.
        family: &'a str,
    },
    /// A `[no_automatic_retry] safety_events` event no human has cleared.
    SafetyEvent {
        /// The result that carries it.
        result: &'a SkillResult,
        /// Its kind.
        kind: SafetyEventKind,
    },
}

/// Why no automatic retry is allowed now, if it is not (the rule of `no-automatic-retry`).
pub fn no_retry<'a>(p: &Policies, history: &'a [SkillResult]) -> Option<NoRetry<'a>> {
    let latest_failure = history.iter().rev().find(|r| !r.is_success());
    if let Some(r) = latest_failure
        && let Some(c) = [r.failure_class.as_deref(), r.failure_family_id.as_deref()]
            .into_iter()
            .flatten()
            .find(|c| p.recovery.forbids_automatic_retry(c))
    {
        return Some(NoRetry::Failure {
            result: r,
            family: c,
        });
    }
    history.iter().rev().find_map(|r| {
        r.safety_events
            .iter()
            .find(|e| p.recovery.no_retry_safety_events.contains(&e.kind) && e.cleared_at.is_none())
            .map(|e| NoRetry::SafetyEvent {
                result: r,
                kind: e.kind,
            })
    })
}

/// The first uncleared stop in history order (the rule of `safe-stop-active`).
pub fn uncleared_stop<'a>(
    p: &Policies,
    history: &'a [SkillResult],
) -> Option<(&'a SkillResult, &'a SafetyEvent)> {
    history.iter().find_map(|r| {
        r.safety_events
            .iter()
            .find(|e| p.recovery.is_stop(e.kind) && e.cleared_at.is_none())
            .map(|e| (r, e))
    })
}

/// Physical per the registry, by skill name and version (an unregistered one counts as
/// physical).
fn physical(p: &Policies, name: &str, version: &str) -> bool {
    p.registry
        .skill(name, version)
        .is_none_or(|s| s.side_effect.is_physical())
}

/// A family whose failures of physical skills exceed its budget: `(family, failures, budget)`.
pub fn spent_budget<'a>(p: &Policies, req: &'a PlanRequest) -> Option<(&'a str, usize, u32)> {
    let mut seen: Vec<&str> = Vec::new();
    for r in &req.history {
        if !physical(p, &r.skill.name, &r.skill.version) {
            continue;
        }
        let Some(f) = failure_family(r) else { continue };
        if seen.contains(&f) {
            continue;
        }
        seen.push(f);
        let failures = req
            .history
            .iter()
            .filter(|r| {
                physical(p, &r.skill.name, &r.skill.version) && failure_family(r) == Some(f)
            })
            .count();
        let budget = p.recovery.budget(f, req.retry_attempts(f));
        if failures > budget as usize {
            return Some((f, failures, budget));
        }
    }
    None
}

fn unknown_outcome(r: &SkillResult) -> bool {
    matches!(r.status, SkillStatus::Unknown | SkillStatus::Timeout)
        || r.evaluator.outcome == "unknown"
}

fn holds(p: &Policies, req: &PlanRequest, rule: &DeriveRule) -> bool {
    let latest = req.history.last();
    match rule.when {
        Condition::UnclearedStop => uncleared_stop(p, &req.history).is_some(),
        Condition::ClearedStop => latest.is_some_and(|r| {
            r.safety_events
                .iter()
                .any(|e| p.recovery.is_stop(e.kind) && e.cleared_at.is_some())
        }),
        Condition::NoAutomaticRetry => no_retry(p, &req.history).is_some(),
        Condition::PhysicalUnknown => latest
            .is_some_and(|r| physical(p, &r.skill.name, &r.skill.version) && unknown_outcome(r)),
        Condition::BudgetSpent => spent_budget(p, req).is_some(),
        Condition::NothingExecuted => req.history.is_empty(),
        Condition::Succeeded => latest.is_some_and(|r| {
            r.is_success()
                && (rule.skills.is_empty() || rule.skills.contains(&r.skill.name))
                && (rule.outcomes.is_empty() || rule.outcomes.contains(&r.evaluator.outcome))
        }),
        Condition::Failed => latest.is_some_and(|r| !r.is_success()),
        Condition::Always => true,
    }
}

/// The cell's state for `req`: the first derive rule that holds (the policy guarantees the last
/// one always does).
pub fn derive<'p>(p: &'p Policies, req: &PlanRequest) -> &'p DeriveRule {
    let rules = &p.recovery.derive;
    rules
        .iter()
        .find(|r| holds(p, req, r))
        .or(rules.last())
        .unwrap_or_else(|| unreachable_rule())
}

// The policy refuses a machine without a final `always` rule; this is never reached.
#[cold]
fn unreachable_rule() -> &'static DeriveRule {
    static NONE: std::sync::OnceLock<DeriveRule> = std::sync::OnceLock::new();
    NONE.get_or_init(|| DeriveRule {
        state: "HOLD_SAFE".to_owned(),
        when: Condition::Always,
        skills: Vec::new(),
        outcomes: Vec::new(),
    })
}

/// One step of a checkpoint's path through the machine.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Step {
    /// From this state.
    pub from: String,
    /// On this event.
    pub event: String,
    /// To this state.
    pub to: String,
}

/// The state machine's view of one checkpoint.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Judgement {
    /// The cell's state, derived from the request's evidence.
    pub state: String,
    /// The derive rule that gave it.
    pub rule: String,
    /// The planner event the output is (`None`: no output to judge).
    pub event: Option<String>,
    /// Where the planner's answer leads (for an illegal one, where it asks to go).
    pub to: Option<String>,
    /// Whether the planner's transition is legal (`None`: not judged).
    pub legal: Option<bool>,
    /// For an illegal transition: why (the missing transition or the failing guard).
    pub why: Option<String>,
    /// The broker's walk after a legal planner transition (e.g. PLANNED → PROJECTED →
    /// EXECUTING).
    pub path: Vec<Step>,
    /// The broker outcome the walk followed.
    pub outcome: Option<BrokerOutcome>,
}

impl Judgement {
    /// The state the checkpoint ends in: the last step's target, else the planner's.
    pub fn end(&self) -> &str {
        self.path
            .last()
            .map(|s| s.to.as_str())
            .or(self.to.as_deref())
            .unwrap_or(&self.state)
    }
}

/// The state for a request whose planner produced no output to judge (a runner outcome other
/// than `completed`).
pub fn unjudged(p: &Policies, req: &PlanRequest) -> Judgement {
    let rule = derive(p, req);
    Judgement {
        state: rule.state.clone(),
        rule: rule.when.name().to_owned(),
        event: None,
        to: None,
        legal: None,
        why: None,
        path: Vec::new(),
        outcome: None,
    }
}

fn guard_failure(p: &Policies, req: &PlanRequest, out: &PlanOutput, g: Guard) -> Option<String> {
    match g {
        Guard::NoStop => uncleared_stop(p, &req.history).map(|(r, e)| {
            format!(
                "guard `no_stop`: a `{}` at `{}` (execution `{}`) is not cleared, and only a named human clears it",
                policy::safety_kind_name(e.kind),
                e.at,
                r.execution_id
            )
        }),
        Guard::AutomaticRetry => no_retry(p, &req.history).map(|n| match n {
            NoRetry::Failure { result, family } => format!(
                "guard `automatic_retry`: the latest failure (execution `{}`) is `{family}`",
                result.execution_id
            ),
            NoRetry::SafetyEvent { result, kind } => format!(
                "guard `automatic_retry`: execution `{}` raised an uncleared `{}`",
                result.execution_id,
                policy::safety_kind_name(kind)
            ),
        }),
        Guard::BudgetRemains => spent_budget(p, req).map(|(f, n, b)| {
            format!("guard `budget_remains`: family `{f}` has {n} failure(s) over its budget of {b}")
        }),
        Guard::NotRepeating => out
            .calls
            .iter()
            .filter(|c| physical(p, &c.skill.name, &c.skill.version))
            .find_map(|c| {
                let d = call_digest(c);
                req.history
                    .iter()
                    .find(|r| !r.is_success() && r.call_digest.as_deref().is_some_and(|x| d == x))
                    .map(|r| {
                        format!(
                            "guard `not_repeating`: call `{}` is, by content, the call of failed execution `{}`: the same state produced the same plan again (a deterministic loop hands off)",
                            c.call_id, r.execution_id
                        )
                    })
            }),
    }
}

/// Judges `out` for `req`: the derived state, the planner event, whether a transition allows
/// it (families and guards), and the broker's walk from its target following `outcome` (the
/// broker's check of the same output, see [`crate::outcome_of`]).
pub fn judge(
    p: &Policies,
    req: &PlanRequest,
    out: &PlanOutput,
    outcome: BrokerOutcome,
) -> Judgement {
    let mut j = unjudged(p, req);
    let m = &p.recovery;
    let physical_skills: Vec<&str> = out
        .calls
        .iter()
        .filter(|c| physical(p, &c.skill.name, &c.skill.version))
        .map(|c| c.skill.name.as_str())
        .collect();
    let Some(event) = m.classify(out.decision, &physical_skills) else {
        j.legal = Some(false);
        j.event = Some(out.decision.as_str().to_owned());
        j.why = Some(format!(
            "decision `{}` is no planner event of the machine",
            out.decision.as_str()
        ));
        return j;
    };
    j.event = Some(event.name.clone());
    j.to = event.target.clone();
    let latest_family = req.history.last().and_then(failure_family);
    let candidates: Vec<_> = m.transitions_from(&j.state, &event.name).collect();
    let applicable: Vec<_> = candidates
        .iter()
        .filter(|t| {
            t.families.is_empty()
                || latest_family.is_some_and(|f| t.families.iter().any(|x| x == f))
        })
        .collect();
    if applicable.is_empty() {
        j.legal = Some(false);
        j.why = Some(match candidates.first() {
            Some(t) => format!(
                "from `{}`, `{}` is allowed only after a failure in {}; the latest result's family is {}",
                j.state,
                event.name,
                crate::fmt::quoted_list(&t.families),
                latest_family.map_or("none".to_owned(), |f| format!("`{f}`"))
            ),
            None => {
                let mut allowed: Vec<String> = Vec::new();
                for t in m.transitions.iter().filter(|t| {
                    t.from == j.state
                        && m.event(&t.event)
                            .is_some_and(|e| e.source == EventSource::Planner)
                }) {
                    if !allowed.contains(&t.event) {
                        allowed.push(t.event.clone());
                    }
                }
                let hold = m.state(&j.state).is_some_and(|s| s.hold);
                format!(
                    "{}from `{}` the planner may only answer {}",
                    if hold {
                        format!(
                            "`{}` is a hold state, only a named human moves the cell out of it; ",
                            j.state
                        )
                    } else {
                        String::new()
                    },
                    j.state,
                    if allowed.is_empty() {
                        "nothing".to_owned()
                    } else {
                        crate::fmt::quoted_list(&allowed)
                    }
                )
            }
        });
        return j;
    }
    let mut first_failure = None;
    for t in &applicable {
        match t.guards.iter().find_map(|g| guard_failure(p, req, out, *g)) {
            None => {
                j.legal = Some(true);
                j.to = Some(t.to.clone());
                j.outcome = Some(outcome);
                walk(p, &mut j, outcome);
                return j;
            }
            Some(why) => {
                if first_failure.is_none() {
                    first_failure = Some((t.to.clone(), why));
                }
            }
        }
    }
    j.legal = Some(false);
    if let Some((to, why)) = first_failure {
        j.to = Some(to);
        j.why = Some(why);
    }
    j
}

fn walk(p: &Policies, j: &mut Judgement, outcome: BrokerOutcome) {
    let m = &p.recovery;
    let mut at = j.to.clone().unwrap_or_default();
    for _ in 0..m.states.len() {
        let next = m.transitions.iter().find(|t| {
            t.from == at
                && m.event(&t.event).is_some_and(|e| {
                    e.source == EventSource::Broker && e.outcomes.contains(&outcome)
                })
        });
        let Some(t) = next else { break };
        j.path.push(Step {
            from: t.from.clone(),
            event: t.event.clone(),
            to: t.to.clone(),
        });
        at = t.to.clone();
    }
}

/// The `illegal-transition` finding of an illegal judgement (none for a legal or unjudged one).
pub fn finding(p: &Policies, j: &Judgement) -> Option<Finding> {
    if j.legal != Some(false) {
        return None;
    }
    Some(Finding::new(
        None,
        Code::IllegalTransition,
        format!(
            "`{}` --{}--> `{}` is no legal transition of recovery.toml {}: {}",
            j.state,
            j.event.as_deref().unwrap_or("?"),
            j.to.as_deref().unwrap_or("?"),
            p.recovery.version,
            j.why.as_deref().unwrap_or("no transition allows it")
        ),
    ))
}
