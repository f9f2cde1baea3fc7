//! `recovery.toml`: the design text's recovery state machine (§8) as versioned data.
//!
//! States, the events that move between them (the planner's answer, the broker's check, the
//! cell's own results and a named human's acts), the rules that derive the cell's state at a
//! checkpoint from the request's evidence, the transitions with their guards, and the failure
//! families with their retry rules and budget ceilings. The broker's `no-automatic-retry`,
//! `safe-stop-active` and retry-budget rules read the families and stop kinds from here, and
//! replay judges every planner answer against the transitions (`broker::recovery`).
//!
//! Loading refuses what would let the data undo the design text: a design-text no-retry family
//! made retryable, a missing stop kind, a planner transition out of a `hold` state into a
//! state that is not `hold` (the planner cannot clear SAFE_STOP), a planner transition that
//! admits physical calls without the four guards, a derive list that does not start with the
//! uncleared stop.

use std::collections::BTreeSet;

use guest_sdk::{Decision, SafetyEventKind};
use serde::Deserialize;
use toml::Spanned;

use crate::error::PolicyError;
use crate::toml_util::{line_of, read_toml};

/// Failure families after which the design text forbids automatic retry (§6.1, §8): each must
/// be declared with `automatic_retry = false`.
pub const REQUIRED_NO_RETRY: [&str; 4] = [
    "force_exceeded",
    "identity_conflict",
    "calibration_incompatible",
    "protective_stop",
];

/// The validated state machine.
#[derive(Clone, Debug, PartialEq)]
pub struct RecoveryPolicy {
    /// The machine's version (`MAJOR.MINOR.PATCH`), recorded in every recovery trace.
    pub version: String,
    /// The state a task starts in.
    pub initial: String,
    /// Every state, in file order.
    pub states: Vec<StateSpec>,
    /// Failure families and their retry rules.
    pub families: Vec<FamilySpec>,
    /// Safety-event kinds that put the cell in a stop until a named human clears them.
    pub stop_kinds: Vec<SafetyEventKind>,
    /// Safety-event kinds that, uncleared on any result, forbid automatic retry.
    pub no_retry_safety_events: Vec<SafetyEventKind>,
    /// Every event, in file order (planner events are classified in this order).
    pub events: Vec<EventSpec>,
    /// How the cell's state at a checkpoint is derived (first rule that holds).
    pub derive: Vec<DeriveRule>,
    /// Legal transitions.
    pub transitions: Vec<TransitionSpec>,
}

/// One state.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StateSpec {
    /// `UPPER_SNAKE` name.
    pub name: String,
    /// What the state means.
    pub description: String,
    /// Only a named human moves the cell out of it: every planner transition from it stays in
    /// a hold state.
    pub hold: bool,
}

/// One failure family.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FamilySpec {
    /// The family id (`failure_family_id`, or the class when a result names no family).
    pub name: String,
    /// What it means.
    pub description: String,
    /// Whether a planner may retry after it without a human.
    pub automatic_retry: bool,
    /// The most retries any task may grant the family (a task may ask for fewer).
    pub max_attempts: Option<u32>,
}

/// Who causes an event.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventSource {
    /// The planner's decision and calls at a checkpoint.
    Planner,
    /// The broker's check of the plan.
    Broker,
    /// The cell's own results and safety functions.
    Cell,
    /// A named person.
    Human,
}

impl EventSource {
    /// The snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            EventSource::Planner => "planner",
            EventSource::Broker => "broker",
            EventSource::Cell => "cell",
            EventSource::Human => "human",
        }
    }
}

/// Which calls a planner event matches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CallsClass {
    /// At least one call moves the robot (or names a skill the registry does not know).
    Physical,
    /// No call moves the robot (pure reads, or no calls).
    NoPhysical,
}

/// Where the broker's check of a plan ends (`broker::Code::stage` maps each finding code).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BrokerOutcome {
    /// Schema, registry, authority, argument or execution-rule findings.
    Rejected,
    /// A stale or mismatched observation, or an uncertain identity.
    Stale,
    /// Force, torque, geometry, deadline or precondition findings.
    Infeasible,
    /// An approval is missing, expired or out of scope.
    ApprovalRequired,
    /// Every finding passes.
    Admitted,
}

impl BrokerOutcome {
    /// Every outcome.
    pub const ALL: [BrokerOutcome; 5] = [
        BrokerOutcome::Rejected,
        BrokerOutcome::Stale,
        BrokerOutcome::Infeasible,
        BrokerOutcome::ApprovalRequired,
        BrokerOutcome::Admitted,
    ];

    /// The snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            BrokerOutcome::Rejected => "rejected",
            BrokerOutcome::Stale => "stale",
            BrokerOutcome::Infeasible => "infeasible",
            BrokerOutcome::ApprovalRequired => "approval_required",
            BrokerOutcome::Admitted => "admitted",
        }
    }
}

/// One event.
#[derive(Clone, Debug, PartialEq)]
pub struct EventSpec {
    /// snake_case name.
    pub name: String,
    /// Who causes it.
    pub source: EventSource,
    /// What it means.
    pub description: String,
    /// Planner events: the decisions it matches.
    pub decisions: Vec<Decision>,
    /// Planner events: the calls it matches.
    pub calls: Option<CallsClass>,
    /// Planner events: when non-empty, every physical call must be one of these skills.
    pub skills: Vec<String>,
    /// Planner events: the state the planner asks for (named by an illegal transition).
    pub target: Option<String>,
    /// Broker events: the check outcomes that fire it.
    pub outcomes: Vec<BrokerOutcome>,
}

/// Evidence a derive rule reads off the request.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Condition {
    /// A stop of `[stop] kinds` on any result that no named human has cleared.
    UnclearedStop,
    /// The latest result carries a stop a named human cleared, and nothing ran since.
    ClearedStop,
    /// The latest failure's class or family is one with `automatic_retry = false`, or an
    /// uncleared `[no_automatic_retry] safety_events` event is on any result.
    NoAutomaticRetry,
    /// The latest result is of a physical skill and ended `unknown`/`timeout` or its evaluator
    /// said `unknown`.
    PhysicalUnknown,
    /// Some family has more failures of physical skills than its budget.
    BudgetSpent,
    /// The history holds no result.
    NothingExecuted,
    /// The latest result is a success (of `skills`, with an evaluator outcome in `outcomes`,
    /// when given).
    Succeeded,
    /// The latest result is not a success.
    Failed,
    /// Always holds (the last rule).
    Always,
}

impl Condition {
    /// The snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            Condition::UnclearedStop => "uncleared_stop",
            Condition::ClearedStop => "cleared_stop",
            Condition::NoAutomaticRetry => "no_automatic_retry",
            Condition::PhysicalUnknown => "physical_unknown",
            Condition::BudgetSpent => "budget_spent",
            Condition::NothingExecuted => "nothing_executed",
            Condition::Succeeded => "succeeded",
            Condition::Failed => "failed",
            Condition::Always => "always",
        }
    }
}

/// One derive rule.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DeriveRule {
    /// The state it derives.
    pub state: String,
    /// When.
    pub when: Condition,
    /// `succeeded` only: the latest result's skill must be one of these.
    pub skills: Vec<String>,
    /// `succeeded` only: its evaluator outcome must be one of these.
    pub outcomes: Vec<String>,
}

/// A condition a transition needs besides its from-state and event.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Guard {
    /// No uncleared stop: the planner cannot clear SAFE_STOP.
    NoStop,
    /// The no-automatic-retry condition does not hold.
    AutomaticRetry,
    /// No family has more failures of physical skills than its budget.
    BudgetRemains,
    /// No physical call is, by content, a call that already failed (the deterministic loop:
    /// the same state producing the same plan again hands off).
    NotRepeating,
}

impl Guard {
    /// Every guard; a planner transition that admits physical calls carries all of them.
    pub const ALL: [Guard; 4] = [
        Guard::NoStop,
        Guard::AutomaticRetry,
        Guard::BudgetRemains,
        Guard::NotRepeating,
    ];

    /// The snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            Guard::NoStop => "no_stop",
            Guard::AutomaticRetry => "automatic_retry",
            Guard::BudgetRemains => "budget_remains",
            Guard::NotRepeating => "not_repeating",
        }
    }
}

/// One legal transition.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TransitionSpec {
    /// From this state.
    pub from: String,
    /// On this event.
    pub event: String,
    /// To this state.
    pub to: String,
    /// When non-empty, the latest failure's family must be one of these.
    pub families: Vec<String>,
    /// Every one must hold.
    pub guards: Vec<Guard>,
}

impl RecoveryPolicy {
    /// The state named.
    pub fn state(&self, name: &str) -> Option<&StateSpec> {
        self.states.iter().find(|s| s.name == name)
    }

    /// The event named.
    pub fn event(&self, name: &str) -> Option<&EventSpec> {
        self.events.iter().find(|e| e.name == name)
    }

    /// The family named.
    pub fn family(&self, name: &str) -> Option<&FamilySpec> {
        self.families.iter().find(|f| f.name == name)
    }

    /// True when `class_or_family` is a family declared with `automatic_retry = false`.
    pub fn forbids_automatic_retry(&self, class_or_family: &str) -> bool {
        self.family(class_or_family)
            .is_some_and(|f| !f.automatic_retry)
    }

    /// The families after which no automatic retry is allowed, in file order.
    pub fn no_automatic_retry(&self) -> impl Iterator<Item = &str> {
        self.families
            .iter()
            .filter(|f| !f.automatic_retry)
            .map(|f| f.name.as_str())
    }

    /// The budget of `family` for a task that grants `task_attempts`: the task's, capped by
    /// the family's `max_attempts`.
    pub fn budget(&self, family: &str, task_attempts: u32) -> u32 {
        match self.family(family).and_then(|f| f.max_attempts) {
            Some(max) => task_attempts.min(max),
            None => task_attempts,
        }
    }

    /// True when `kind` is a stop kind.
    pub fn is_stop(&self, kind: SafetyEventKind) -> bool {
        self.stop_kinds.contains(&kind)
    }

    /// The planner event a decision and its calls are (`physical_skills`: the skill names of
    /// the physical calls, empty when there are none).
    pub fn classify(&self, decision: Decision, physical_skills: &[&str]) -> Option<&EventSpec> {
        let physical = !physical_skills.is_empty();
        self.events.iter().find(|e| {
            e.source == EventSource::Planner
                && e.decisions.contains(&decision)
                && match e.calls {
                    Some(CallsClass::Physical) => physical,
                    Some(CallsClass::NoPhysical) => !physical,
                    None => false,
                }
                && (e.skills.is_empty()
                    || physical_skills
                        .iter()
                        .all(|s| e.skills.iter().any(|k| k == s)))
        })
    }

    /// The transitions from `state` on `event`, in file order.
    pub fn transitions_from<'a>(
        &'a self,
        state: &'a str,
        event: &'a str,
    ) -> impl Iterator<Item = &'a TransitionSpec> {
        self.transitions
            .iter()
            .filter(move |t| t.from == state && t.event == event)
    }

    /// The broker events that `outcome` fires.
    pub fn broker_events(&self, outcome: BrokerOutcome) -> impl Iterator<Item = &EventSpec> {
        self.events
            .iter()
            .filter(move |e| e.source == EventSource::Broker && e.outcomes.contains(&outcome))
    }
}

/// The snake_case name of a safety-event kind (as written in documents).
pub fn safety_kind_name(kind: SafetyEventKind) -> &'static str {
    match kind {
        SafetyEventKind::ProtectiveStop => "protective_stop",
        SafetyEventKind::EStop => "e_stop",
        SafetyEventKind::ForceExceeded => "force_exceeded",
        SafetyEventKind::Collision => "collision",
        SafetyEventKind::Watchdog => "watchdog",
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    version: Spanned<String>,
    initial: Spanned<String>,
    #[serde(default)]
    state: Vec<Spanned<RawState>>,
    #[serde(default)]
    family: Vec<Spanned<RawFamily>>,
    stop: Spanned<RawStop>,
    no_automatic_retry: Spanned<RawNoRetry>,
    #[serde(default)]
    event: Vec<Spanned<RawEvent>>,
    #[serde(default)]
    derive: Vec<Spanned<RawDerive>>,
    #[serde(default)]
    transition: Vec<Spanned<RawTransition>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawState {
    name: Spanned<String>,
    description: String,
    #[serde(default)]
    hold: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFamily {
    name: String,
    description: String,
    automatic_retry: Spanned<bool>,
    max_attempts: Option<Spanned<i64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStop {
    kinds: Vec<SafetyEventKind>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNoRetry {
    safety_events: Vec<SafetyEventKind>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEvent {
    name: String,
    source: EventSource,
    description: String,
    decisions: Option<Vec<Decision>>,
    calls: Option<CallsClass>,
    skills: Option<Vec<String>>,
    target: Option<String>,
    outcomes: Option<Vec<BrokerOutcome>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDerive {
    state: String,
    when: Condition,
    #[serde(default)]
    skills: Vec<String>,
    #[serde(default)]
    outcomes: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTransition {
    from: Spanned<String>,
    event: Spanned<String>,
    to: Spanned<String>,
    #[serde(default)]
    families: Option<Spanned<Vec<String>>>,
    #[serde(default)]
    guards: Option<Spanned<Vec<Guard>>>,
}

fn snake(name: &str) -> bool {
    !name.is_empty()
        && name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_')
}

fn upper_snake(name: &str) -> bool {
    !name.is_empty()
        && name
            .bytes()
            .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit() || b == b'_')
}

/// Parses and validates `recovery.toml`. `skill_names` are the registry's skill names,
/// `registry_families` the failure families of its `[[recovery]]` branches (each must be
/// declared here).
pub(crate) fn parse(
    file: &str,
    text: &str,
    skill_names: &[&str],
    registry_families: &[&str],
) -> Result<RecoveryPolicy, PolicyError> {
    let raw: Raw = read_toml(file, text)?;
    let at = |span: std::ops::Range<usize>| line_of(text, span.start);
    let err = |line: usize, field: &str, why: String| PolicyError::field(file, line, field, why);

    if let Err(why) = crate::skill_id::check_version(raw.version.get_ref()) {
        return Err(err(
            at(raw.version.span()),
            "version",
            format!("must be `MAJOR.MINOR.PATCH` (a semantic version): {why}"),
        ));
    }

    // States.
    let mut states: Vec<StateSpec> = Vec::with_capacity(raw.state.len());
    let mut state_lines = Vec::with_capacity(raw.state.len());
    for (i, s) in raw.state.iter().enumerate() {
        let s = s.get_ref();
        let line = at(s.name.span());
        let field = format!("state[{i}]");
        let name = s.name.get_ref();
        if !upper_snake(name) {
            return Err(err(
                line,
                &format!("{field}.name"),
                "a state name is uppercase letters, digits and `_`".into(),
            ));
        }
        if states.iter().any(|k| &k.name == name) {
            return Err(err(
                line,
                &format!("{field}.name"),
                format!("state `{name}` declared twice"),
            ));
        }
        if s.description.trim().is_empty() {
            return Err(err(
                line,
                &format!("{field}.description"),
                "must say what the state means".into(),
            ));
        }
        states.push(StateSpec {
            name: name.clone(),
            description: s.description.clone(),
            hold: s.hold,
        });
        state_lines.push(line);
    }
    let known_state = |name: &str| states.iter().any(|s| s.name == name);
    let is_hold = |name: &str| states.iter().any(|s| s.name == name && s.hold);
    let initial = raw.initial.get_ref();
    if !known_state(initial) {
        return Err(err(
            at(raw.initial.span()),
            "initial",
            format!("`{initial}` is not a declared state"),
        ));
    }
    if !is_hold("SAFE_STOP") {
        return Err(err(
            at(raw.initial.span()),
            "state",
            "`SAFE_STOP` must be declared with `hold = true`: only a named human clears a stop"
                .into(),
        ));
    }

    // Families.
    let mut families: Vec<FamilySpec> = Vec::with_capacity(raw.family.len());
    for (i, f) in raw.family.iter().enumerate() {
        let line = at(f.span());
        let f = f.get_ref();
        let field = format!("family[{i}]");
        if !snake(&f.name) {
            return Err(err(
                line,
                &format!("{field}.name"),
                "a family name is lowercase letters, digits and `_`".into(),
            ));
        }
        if families.iter().any(|k| k.name == f.name) {
            return Err(err(
                line,
                &format!("{field}.name"),
                format!("family `{}` declared twice", f.name),
            ));
        }
        if f.description.trim().is_empty() {
            return Err(err(
                line,
                &format!("{field}.description"),
                "must say what the family means".into(),
            ));
        }
        let automatic_retry = *f.automatic_retry.get_ref();
        if REQUIRED_NO_RETRY.contains(&f.name.as_str()) && automatic_retry {
            return Err(err(
                at(f.automatic_retry.span()),
                &format!("{field}.automatic_retry"),
                format!(
                    "the design text forbids automatic retry after `{}`: it must be `false`",
                    f.name
                ),
            ));
        }
        let max_line = f.max_attempts.as_ref().map_or(line, |m| at(m.span()));
        let max_attempts = match f.max_attempts.as_ref().map(|m| *m.get_ref()) {
            None => None,
            Some(n) if (0..=100).contains(&n) => Some(u32::try_from(n).unwrap_or(0)),
            Some(_) => {
                return Err(err(
                    max_line,
                    &format!("{field}.max_attempts"),
                    "must be an integer in [0, 100]".into(),
                ));
            }
        };
        if !automatic_retry && max_attempts.is_some_and(|m| m > 0) {
            return Err(err(
                max_line,
                &format!("{field}.max_attempts"),
                format!(
                    "`{}` allows no automatic retry: a retry budget above 0 contradicts it",
                    f.name
                ),
            ));
        }
        families.push(FamilySpec {
            name: f.name.clone(),
            description: f.description.clone(),
            automatic_retry,
            max_attempts,
        });
    }
    let families_line = raw.family.first().map_or(1, |f| at(f.span()));
    for name in REQUIRED_NO_RETRY {
        if !families.iter().any(|f| f.name == name) {
            return Err(err(
                families_line,
                "family",
                format!(
                    "the design text forbids automatic retry after `{name}`: declare it with `automatic_retry = false`"
                ),
            ));
        }
    }
    let known_family = |name: &str| families.iter().any(|f| f.name == name);
    for fam in registry_families {
        if !known_family(fam) {
            return Err(err(
                families_line,
                "family",
                format!(
                    "registry.toml's recovery branch names family `{fam}`, which is not declared here"
                ),
            ));
        }
    }

    // Stops.
    let stop = raw.stop.get_ref();
    for need in [SafetyEventKind::ProtectiveStop, SafetyEventKind::EStop] {
        if !stop.kinds.contains(&need) {
            return Err(err(
                at(raw.stop.span()),
                "stop.kinds",
                format!(
                    "must include `{}`: a stop the cell raises is a stop",
                    safety_kind_name(need)
                ),
            ));
        }
    }
    let no_retry = raw.no_automatic_retry.get_ref();
    if !no_retry
        .safety_events
        .contains(&SafetyEventKind::ForceExceeded)
    {
        return Err(err(
            at(raw.no_automatic_retry.span()),
            "no_automatic_retry.safety_events",
            "must include `force_exceeded`: the design text forbids automatic retry after a force exceedance".into(),
        ));
    }

    // Events.
    let mut events: Vec<EventSpec> = Vec::with_capacity(raw.event.len());
    for (i, e) in raw.event.iter().enumerate() {
        let line = at(e.span());
        let e = e.get_ref();
        let field = |f: &str| format!("event[{i}].{f}");
        if !snake(&e.name) {
            return Err(err(
                line,
                &field("name"),
                "an event name is lowercase letters, digits and `_`".into(),
            ));
        }
        if events.iter().any(|k| k.name == e.name) {
            return Err(err(
                line,
                &field("name"),
                format!("event `{}` declared twice", e.name),
            ));
        }
        if e.description.trim().is_empty() {
            return Err(err(
                line,
                &field("description"),
                "must say what the event means".into(),
            ));
        }
        let planner = e.source == EventSource::Planner;
        let broker = e.source == EventSource::Broker;
        for (present, key) in [
            (e.decisions.is_some(), "decisions"),
            (e.calls.is_some(), "calls"),
            (e.skills.is_some(), "skills"),
            (e.target.is_some(), "target"),
        ] {
            if present && !planner {
                return Err(err(
                    line,
                    &field(key),
                    format!(
                        "belongs to a planner event; `{}` is a {} event",
                        e.name,
                        e.source.name()
                    ),
                ));
            }
        }
        if e.outcomes.is_some() && !broker {
            return Err(err(
                line,
                &field("outcomes"),
                format!(
                    "belongs to a broker event; `{}` is a {} event",
                    e.name,
                    e.source.name()
                ),
            ));
        }
        let decisions = e.decisions.clone().unwrap_or_default();
        let skills = e.skills.clone().unwrap_or_default();
        let outcomes = e.outcomes.clone().unwrap_or_default();
        if planner {
            if decisions.is_empty() {
                return Err(err(
                    line,
                    &field("decisions"),
                    "a planner event matches at least one decision".into(),
                ));
            }
            if e.calls.is_none() {
                return Err(err(
                    line,
                    &field("calls"),
                    "a planner event says which calls it matches (`physical` or `no_physical`)"
                        .into(),
                ));
            }
            match &e.target {
                Some(t) if known_state(t) => {}
                Some(t) => {
                    return Err(err(
                        line,
                        &field("target"),
                        format!("`{t}` is not a declared state"),
                    ));
                }
                None => {
                    return Err(err(
                        line,
                        &field("target"),
                        "a planner event names the state it asks for".into(),
                    ));
                }
            }
            if !skills.is_empty() && e.calls != Some(CallsClass::Physical) {
                return Err(err(
                    line,
                    &field("skills"),
                    "restricts physical calls: only with `calls = \"physical\"`".into(),
                ));
            }
            if let Some(s) = skills.iter().find(|s| !skill_names.contains(&s.as_str())) {
                return Err(err(
                    line,
                    &field("skills"),
                    format!("`{s}` is not a registered skill"),
                ));
            }
        }
        if broker && outcomes.is_empty() {
            return Err(err(
                line,
                &field("outcomes"),
                "a broker event names the check outcomes that fire it".into(),
            ));
        }
        events.push(EventSpec {
            name: e.name.clone(),
            source: e.source,
            description: e.description.clone(),
            decisions,
            calls: e.calls,
            skills,
            target: e.target.clone(),
            outcomes,
        });
    }
    let events_line = raw.event.first().map_or(1, |e| at(e.span()));
    // Every decision, with and without physical calls, is some planner event (one without a
    // skill restriction, so that nothing falls through).
    for d in Decision::ALL {
        for (physical, class) in [
            (true, CallsClass::Physical),
            (false, CallsClass::NoPhysical),
        ] {
            let covered = events.iter().any(|e| {
                e.source == EventSource::Planner
                    && e.skills.is_empty()
                    && e.decisions.contains(&d)
                    && e.calls == Some(class)
            });
            if !covered {
                return Err(err(
                    events_line,
                    "event",
                    format!(
                        "decision `{}` {} physical calls is no planner event: every answer must be classified",
                        d.as_str(),
                        if physical { "with" } else { "without" }
                    ),
                ));
            }
        }
    }
    for o in BrokerOutcome::ALL {
        if !events
            .iter()
            .any(|e| e.source == EventSource::Broker && e.outcomes.contains(&o))
        {
            return Err(err(
                events_line,
                "event",
                format!("broker outcome `{}` fires no event", o.name()),
            ));
        }
    }
    let event_of = |name: &str| events.iter().find(|e| e.name == name);

    // Derive rules.
    let mut derive: Vec<DeriveRule> = Vec::with_capacity(raw.derive.len());
    for (i, d) in raw.derive.iter().enumerate() {
        let line = at(d.span());
        let d = d.get_ref();
        let field = |f: &str| format!("derive[{i}].{f}");
        if !known_state(&d.state) {
            return Err(err(
                line,
                &field("state"),
                format!("`{}` is not a declared state", d.state),
            ));
        }
        if (!d.skills.is_empty() || !d.outcomes.is_empty()) && d.when != Condition::Succeeded {
            return Err(err(
                line,
                &field("skills"),
                "`skills` and `outcomes` narrow a `succeeded` rule only".into(),
            ));
        }
        if let Some(s) = d.skills.iter().find(|s| !skill_names.contains(&s.as_str())) {
            return Err(err(
                line,
                &field("skills"),
                format!("`{s}` is not a registered skill"),
            ));
        }
        if d.outcomes.iter().any(|o| o == "unknown" || o.is_empty()) {
            return Err(err(
                line,
                &field("outcomes"),
                "evaluator outcome `unknown` (or an empty one) never establishes anything".into(),
            ));
        }
        if i == 0 && (d.when != Condition::UnclearedStop || !is_hold(&d.state)) {
            return Err(err(
                line,
                &field("when"),
                "the first rule is `uncleared_stop` into a hold state: a stop outranks every other evidence".into(),
            ));
        }
        derive.push(DeriveRule {
            state: d.state.clone(),
            when: d.when,
            skills: d.skills.clone(),
            outcomes: d.outcomes.clone(),
        });
    }
    match (derive.last(), raw.derive.last()) {
        (Some(last), _) if last.when == Condition::Always => {}
        (_, last) => {
            return Err(err(
                last.map_or(1, |d| at(d.span())),
                "derive",
                "the last rule is `when = \"always\"`: every checkpoint has a state".into(),
            ));
        }
    }

    // Transitions.
    let mut transitions: Vec<TransitionSpec> = Vec::with_capacity(raw.transition.len());
    for (i, t) in raw.transition.iter().enumerate() {
        let t = t.get_ref();
        let field = |f: &str| format!("transition[{i}].{f}");
        let (from, to, event) = (t.from.get_ref(), t.to.get_ref(), t.event.get_ref());
        for (name, key, span) in [(from, "from", t.from.span()), (to, "to", t.to.span())] {
            if !known_state(name) {
                return Err(err(
                    at(span),
                    &field(key),
                    format!("`{name}` is not a declared state"),
                ));
            }
        }
        let event_line = at(t.event.span());
        let Some(ev) = event_of(event) else {
            return Err(err(
                event_line,
                &field("event"),
                format!("`{event}` is not a declared event"),
            ));
        };
        let families = t
            .families
            .as_ref()
            .map(|f| f.get_ref().clone())
            .unwrap_or_default();
        let families_line = t.families.as_ref().map_or(event_line, |f| at(f.span()));
        let guards = t
            .guards
            .as_ref()
            .map(|g| g.get_ref().clone())
            .unwrap_or_default();
        let guards_line = t.guards.as_ref().map_or(event_line, |g| at(g.span()));
        if let Some(f) = families.iter().find(|f| !known_family(f)) {
            return Err(err(
                families_line,
                &field("families"),
                format!("`{f}` is not a declared family"),
            ));
        }
        let planner = ev.source == EventSource::Planner;
        if !planner && (!guards.is_empty() || !families.is_empty()) {
            return Err(err(
                guards_line.min(families_line),
                &field("guards"),
                format!(
                    "guards and families judge the planner; `{}` is a {} event",
                    ev.name,
                    ev.source.name()
                ),
            ));
        }
        if planner && is_hold(from) && !is_hold(to) {
            return Err(err(
                at(t.to.span()),
                &field("to"),
                format!(
                    "the planner cannot leave hold state `{from}` for `{to}`: only a named human clears it"
                ),
            ));
        }
        if !planner && ev.source != EventSource::Human && is_hold(from) && !is_hold(to) {
            return Err(err(
                event_line,
                &field("event"),
                format!(
                    "only a named human's event leaves hold state `{from}`; `{}` is a {} event",
                    ev.name,
                    ev.source.name()
                ),
            ));
        }
        if planner
            && ev.calls == Some(CallsClass::Physical)
            && let Some(g) = Guard::ALL.iter().find(|g| !guards.contains(g))
        {
            return Err(err(
                guards_line,
                &field("guards"),
                format!(
                    "a planner transition that admits physical calls carries guard `{}`",
                    g.name()
                ),
            ));
        }
        if transitions
            .iter()
            .any(|k| &k.from == from && &k.event == event && k.families == families)
        {
            return Err(err(
                event_line,
                &field("event"),
                format!("`{from}` on `{event}` declared twice"),
            ));
        }
        transitions.push(TransitionSpec {
            from: from.clone(),
            event: event.clone(),
            to: to.clone(),
            families,
            guards,
        });
    }

    // Reachability: from the initial state and every derived state, over every transition.
    let mut reached: BTreeSet<&str> = BTreeSet::new();
    let mut todo: Vec<&str> = std::iter::once(initial.as_str())
        .chain(derive.iter().map(|d| d.state.as_str()))
        .collect();
    while let Some(s) = todo.pop() {
        if !reached.insert(s) {
            continue;
        }
        for t in transitions.iter().filter(|t| t.from == s) {
            todo.push(t.to.as_str());
        }
    }
    for (s, line) in states.iter().zip(&state_lines) {
        if !reached.contains(s.name.as_str()) {
            return Err(err(
                *line,
                "state",
                format!(
                    "`{}` is unreachable: no derive rule names it and no transition leads to it",
                    s.name
                ),
            ));
        }
    }

    Ok(RecoveryPolicy {
        version: raw.version.get_ref().clone(),
        initial: initial.clone(),
        states,
        families,
        stop_kinds: stop.kinds.clone(),
        no_retry_safety_events: no_retry.safety_events.clone(),
        events,
        derive,
        transitions,
    })
}

#[cfg(test)]
mod version_tests {
    use crate::Policies;

    fn with_version(v: &str) -> Result<Policies, crate::PolicyError> {
        Policies::builtin_edited("recovery.toml", |t| {
            t.replacen("version = \"1.0.0\"", &format!("version = \"{v}\""), 1)
        })
    }

    #[test]
    fn the_machines_version_is_a_semantic_version() {
        for ok in ["1.0.0", "2.1.0-draft.1"] {
            assert_eq!(with_version(ok).unwrap().recovery.version, ok);
        }
        for (bad, why) in [
            (
                "1.0",
                "unexpected end of input while parsing minor version number",
            ),
            ("01.2.3", "invalid leading zero in major version number"),
            ("", "empty string, expected a semver version"),
        ] {
            let e = with_version(bad).unwrap_err().to_string();
            assert!(e.starts_with("test/recovery.toml:25:"), "{e}");
            assert!(
                e.ends_with(&format!(
                    "`version`: must be `MAJOR.MINOR.PATCH` (a semantic version): {why}"
                )),
                "{bad}: {e}"
            );
            assert!(!e.contains('\n'), "{e}");
        }
    }
}
