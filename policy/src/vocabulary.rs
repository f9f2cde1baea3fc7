//! The registry's vocabulary with meaning: what evidence establishes each precondition, what
//! each goal predicate's arguments are, which prohibitions the broker enforces, and which
//! skills are the recovery steps of a failure family.
//!
//! A precondition is never "met" because a call lists it. The broker evaluates its definition
//! over the request (history and scene, evidence the planner does not control) or, only for a
//! precondition marked `projectable`, over an earlier call of the same plan that declares it
//! as an effect.

use std::collections::BTreeMap;

use serde::Deserialize;
use toml::Spanned;

use crate::error::PolicyError;
use crate::toml_util::line_of;

/// What a precondition means: clauses over the request's evidence.
///
/// It holds when every clause of `all` holds and, if `any` is non-empty, at least one clause
/// of `any` holds.
#[derive(Clone, Debug, PartialEq)]
pub struct PreconditionDef {
    /// The precondition's name (`precontact_pose_reached`).
    pub name: String,
    /// One line saying what establishes it.
    pub description: String,
    /// An earlier call of the same plan that declares it as an effect may stand in for
    /// evidence (free-motion poses; never for a contact, irreversible or safety-critical call).
    pub projectable: bool,
    /// Clauses that must all hold.
    pub all: Vec<Evidence>,
    /// Clauses of which one must hold (none: no alternative is needed).
    pub any: Vec<Evidence>,
}

/// One clause of a precondition's definition.
#[derive(Clone, Debug, PartialEq)]
pub enum Evidence {
    /// A fact of the request's scene.
    Scene(SceneFact),
    /// A result in the request's history.
    Result(ResultClause),
    /// The broker's own measurement of the call.
    Check(BrokerCheck),
}

/// Facts the broker reads off the request's scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SceneFact {
    /// The call's part is in the scene and not occluded.
    PartVisible,
    /// `scene.held_object` is the call's part.
    HoldingPart,
    /// `scene.held_object` is absent and the latest physical result did not end `timeout` or
    /// `unknown` (then what the gripper holds is unknown).
    GripperEmpty,
    /// The call's fixture frame resolves and no scene object but the call's part lies within
    /// the cell's `fixture_zone_m` of its origin.
    FixtureUnoccupied,
}

impl SceneFact {
    /// The snake_case name used in `registry.toml`.
    pub fn name(self) -> &'static str {
        match self {
            SceneFact::PartVisible => "part_visible",
            SceneFact::HoldingPart => "holding_part",
            SceneFact::GripperEmpty => "gripper_empty",
            SceneFact::FixtureUnoccupied => "fixture_unoccupied",
        }
    }
}

/// Measurements the broker makes itself.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BrokerCheck {
    /// The broker swept the call's path (tool, carried part) and found it clear.
    ClearPath,
}

impl BrokerCheck {
    /// The snake_case name used in `registry.toml`.
    pub fn name(self) -> &'static str {
        match self {
            BrokerCheck::ClearPath => "clear_path",
        }
    }
}

/// Which earlier result a history clause looks at.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Since {
    /// The latest result of one of the clause's skills.
    Latest,
    /// The latest *physical* result of any skill: nothing may have moved since.
    NoMotion,
}

/// "The relevant earlier result is a success of one of `skills` with one of `outcomes`."
#[derive(Clone, Debug, PartialEq)]
pub struct ResultClause {
    /// Skills whose results count.
    pub skills: Vec<String>,
    /// Evaluator outcomes that establish the precondition; `*` = any result of the skills,
    /// whatever its status (the attempt itself is the fact).
    pub outcomes: Vec<String>,
    /// Which result is the relevant one.
    pub since: Since,
}

impl ResultClause {
    /// True when any result of the skills counts, whatever its status.
    pub fn any_attempt(&self) -> bool {
        self.outcomes.iter().any(|o| o == "*")
    }
}

/// The recovery steps of a failure family: once the family's budget is spent after a failure
/// of `after`, these steps (which would begin another attempt) are refused like the attempt.
#[derive(Clone, Debug, PartialEq)]
pub struct Recovery {
    /// The failure family.
    pub failure_family: String,
    /// The skill whose failure opens the recovery branch.
    pub after: String,
    /// The skills that make up the branch.
    pub steps: Vec<String>,
}

/// What each goal predicate's arguments are (`seated(part, fixture)`).
#[derive(Clone, Debug, PartialEq)]
pub struct GoalSpec {
    /// Predicate name.
    pub predicate: String,
    /// Role of each positional argument.
    pub args: Vec<GoalRole>,
}

/// The role of a goal argument; call arguments bind to roles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalRole {
    /// The part the task is about.
    Part,
    /// The fixture (a frame) the part goes to.
    Fixture,
}

impl GoalRole {
    /// The snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            GoalRole::Part => "part",
            GoalRole::Fixture => "fixture",
        }
    }
}

/// What a call argument must be bound to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Binding {
    /// The goal's part.
    GoalPart,
    /// The goal's fixture.
    GoalFixture,
    /// Any argument of the goal (part or fixture).
    Goal,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawPrecondition {
    description: String,
    #[serde(default)]
    projectable: bool,
    #[serde(default)]
    all: Vec<Spanned<RawEvidence>>,
    #[serde(default)]
    any: Vec<Spanned<RawEvidence>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawEvidence {
    scene: Option<SceneFact>,
    result: Option<Vec<String>>,
    outcomes: Option<Vec<String>>,
    since: Option<Since>,
    check: Option<BrokerCheck>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRecovery {
    failure_family: String,
    after: String,
    steps: Vec<String>,
}

pub(crate) fn preconditions(
    file: &str,
    text: &str,
    raw: &BTreeMap<String, Spanned<RawPrecondition>>,
    skill_names: &[&str],
) -> Result<Vec<PreconditionDef>, PolicyError> {
    let mut defs = Vec::with_capacity(raw.len());
    for (name, p) in raw {
        let line = line_of(text, p.span().start);
        let field = format!("precondition.{name}");
        if name.is_empty()
            || !name
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_')
        {
            return Err(PolicyError::field(
                file,
                line,
                &field,
                "a precondition name is lowercase letters, digits and `_`",
            ));
        }
        let p = p.get_ref();
        if p.description.trim().is_empty() {
            return Err(PolicyError::field(
                file,
                line,
                &format!("{field}.description"),
                "must say what establishes the precondition",
            ));
        }
        if p.all.is_empty() && p.any.is_empty() {
            return Err(PolicyError::field(
                file,
                line,
                &field,
                "needs at least one clause in `all` or `any`: a precondition without evidence would always hold",
            ));
        }
        let clauses = |list: &[Spanned<RawEvidence>], key: &str| {
            list.iter()
                .enumerate()
                .map(|(i, e)| {
                    evidence(
                        file,
                        line_of(text, e.span().start),
                        &format!("{field}.{key}[{i}]"),
                        e.get_ref(),
                        skill_names,
                    )
                })
                .collect::<Result<Vec<_>, _>>()
        };
        defs.push(PreconditionDef {
            name: name.clone(),
            description: p.description.clone(),
            projectable: p.projectable,
            all: clauses(&p.all, "all")?,
            any: clauses(&p.any, "any")?,
        });
    }
    Ok(defs)
}

fn evidence(
    file: &str,
    line: usize,
    field: &str,
    e: &RawEvidence,
    skill_names: &[&str],
) -> Result<Evidence, PolicyError> {
    let err = |why: &str| PolicyError::field(file, line, field, why);
    match (&e.scene, &e.result, &e.check) {
        (Some(s), None, None) => {
            if e.outcomes.is_some() || e.since.is_some() {
                return Err(err("`outcomes` and `since` belong to a `result` clause"));
            }
            Ok(Evidence::Scene(*s))
        }
        (None, None, Some(c)) => {
            if e.outcomes.is_some() || e.since.is_some() {
                return Err(err("`outcomes` and `since` belong to a `result` clause"));
            }
            Ok(Evidence::Check(*c))
        }
        (None, Some(skills), None) => {
            if skills.is_empty() {
                return Err(err("`result` must name at least one skill"));
            }
            if let Some(s) = skills.iter().find(|s| !skill_names.contains(&s.as_str())) {
                return Err(err(&format!("`{s}` is not a registered skill")));
            }
            let outcomes = e.outcomes.clone().unwrap_or_default();
            if outcomes.is_empty() {
                return Err(err(
                    "a `result` clause needs `outcomes` (evaluator outcomes, or `*` for any attempt)",
                ));
            }
            if outcomes.iter().any(|o| o == "unknown") {
                return Err(err(
                    "evaluator outcome `unknown` never establishes anything",
                ));
            }
            Ok(Evidence::Result(ResultClause {
                skills: skills.clone(),
                outcomes,
                since: e.since.unwrap_or(Since::Latest),
            }))
        }
        _ => Err(err(
            "a clause is exactly one of `scene`, `result` or `check`",
        )),
    }
}

pub(crate) fn recoveries(
    file: &str,
    text: &str,
    raw: &[Spanned<RawRecovery>],
    skill_names: &[&str],
) -> Result<Vec<Recovery>, PolicyError> {
    let mut out: Vec<Recovery> = Vec::with_capacity(raw.len());
    for (i, r) in raw.iter().enumerate() {
        let line = line_of(text, r.span().start);
        let field = format!("recovery[{i}]");
        let r = r.get_ref();
        if r.failure_family.is_empty() {
            return Err(PolicyError::field(
                file,
                line,
                &format!("{field}.failure_family"),
                "must not be empty",
            ));
        }
        if out.iter().any(|o| o.failure_family == r.failure_family) {
            return Err(PolicyError::field(
                file,
                line,
                &format!("{field}.failure_family"),
                format!("`{}` declared twice", r.failure_family),
            ));
        }
        for s in std::iter::once(&r.after).chain(&r.steps) {
            if !skill_names.contains(&s.as_str()) {
                return Err(PolicyError::field(
                    file,
                    line,
                    &field,
                    format!("`{s}` is not a registered skill"),
                ));
            }
        }
        if r.steps.is_empty() {
            return Err(PolicyError::field(
                file,
                line,
                &format!("{field}.steps"),
                "must name at least one skill",
            ));
        }
        out.push(Recovery {
            failure_family: r.failure_family.clone(),
            after: r.after.clone(),
            steps: r.steps.clone(),
        });
    }
    Ok(out)
}

pub(crate) fn goals(
    file: &str,
    text: &str,
    raw: &BTreeMap<String, Spanned<Vec<GoalRole>>>,
) -> Result<Vec<GoalSpec>, PolicyError> {
    let mut out = Vec::with_capacity(raw.len());
    for (name, roles) in raw {
        let line = line_of(text, roles.span().start);
        let roles = roles.get_ref();
        if roles.is_empty() {
            return Err(PolicyError::field(
                file,
                line,
                &format!("goal.{name}"),
                "must give the role of each argument",
            ));
        }
        for r in [GoalRole::Part, GoalRole::Fixture] {
            if roles.iter().filter(|x| **x == r).count() > 1 {
                return Err(PolicyError::field(
                    file,
                    line,
                    &format!("goal.{name}"),
                    format!("role `{}` given twice", r.name()),
                ));
            }
        }
        out.push(GoalSpec {
            predicate: name.clone(),
            args: roles.clone(),
        });
    }
    Ok(out)
}
