use serde::Deserialize;
use toml::Spanned;

use crate::{PolicyError, line_of, read_toml};

/// The authority table: every actor and what it may and may not do.
#[derive(Clone, Debug, PartialEq)]
pub struct Authority {
    /// Actors, in file order.
    pub actors: Vec<Actor>,
    /// Named human reviewers who may sign approvals, in file order.
    pub reviewers: Vec<Reviewer>,
}

/// A named human reviewer: the ed25519 key their approvals are signed with and the risk classes
/// they may approve.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Reviewer {
    /// Reviewer name, e.g. `demo-reviewer`.
    pub name: String,
    /// The ed25519 public key, 64 lowercase hex digits.
    pub public_key: String,
    /// Risk classes they may approve (non-empty).
    pub risk_classes: Vec<String>,
}

impl Reviewer {
    /// True when this reviewer may approve `risk_class`.
    pub fn may_approve(&self, risk_class: &str) -> bool {
        self.risk_classes.iter().any(|c| c == risk_class)
    }
}

/// One actor's authority.
#[derive(Clone, Debug, PartialEq)]
pub struct Actor {
    /// Actor name, e.g. `planner`.
    pub name: String,
    /// What it may do.
    pub may: Vec<String>,
    /// What it may never do.
    pub may_not: Vec<String>,
}

impl Authority {
    /// The actors every authority table must define.
    pub const REQUIRED: [&'static str; 6] = [
        "planner",
        "code_runner",
        "broker",
        "evaluator",
        "reviewer",
        "promoter",
    ];

    /// The named actor.
    pub fn actor(&self, name: &str) -> Option<&Actor> {
        self.actors.iter().find(|a| a.name == name)
    }

    /// The named reviewer.
    pub fn reviewer(&self, name: &str) -> Option<&Reviewer> {
        self.reviewers.iter().find(|r| r.name == name)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAuthority {
    actor: Vec<Spanned<RawActor>>,
    #[serde(default)]
    reviewer: Vec<Spanned<RawReviewer>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawReviewer {
    name: String,
    public_key: String,
    risk_classes: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawActor {
    name: String,
    may: Vec<String>,
    may_not: Vec<String>,
}

/// Parses `authority.toml`; `risk_classes` are those the registry's skills name (a reviewer for a
/// class no skill has is a contradiction between the two files, refused here).
pub(crate) fn parse(
    file: &str,
    text: &str,
    risk_classes: &[&str],
) -> Result<Authority, PolicyError> {
    let raw: RawAuthority = read_toml(file, text)?;
    let mut actors: Vec<Actor> = Vec::new();
    for (i, a) in raw.actor.iter().enumerate() {
        let line = line_of(text, a.span().start);
        let a = a.get_ref();
        if actors.iter().any(|x| x.name == a.name) {
            return Err(PolicyError::field(
                file,
                line,
                &format!("actor[{i}].name"),
                format!("`{}` defined twice", a.name),
            ));
        }
        if let Some(both) = a.may.iter().find(|m| a.may_not.contains(*m)) {
            return Err(PolicyError::field(
                file,
                line,
                &format!("actor[{i}].may_not"),
                format!(
                    "`{}` may and may not `{both}`: the table contradicts itself",
                    a.name
                ),
            ));
        }
        actors.push(Actor {
            name: a.name.clone(),
            may: a.may.clone(),
            may_not: a.may_not.clone(),
        });
    }
    for required in Authority::REQUIRED {
        if !actors.iter().any(|a| a.name == required) {
            return Err(PolicyError::syntax(
                file,
                None,
                &format!("`actor`: no entry for `{required}`"),
            ));
        }
    }
    let mut reviewers: Vec<Reviewer> = Vec::new();
    for (i, r) in raw.reviewer.iter().enumerate() {
        let line = line_of(text, r.span().start);
        let r = r.get_ref();
        let field = |f: &str| format!("reviewer[{i}].{f}");
        if r.name.trim().is_empty() {
            return Err(PolicyError::field(file, line, &field("name"), "empty"));
        }
        if reviewers.iter().any(|x| x.name == r.name) {
            return Err(PolicyError::field(
                file,
                line,
                &field("name"),
                format!("`{}` defined twice", r.name),
            ));
        }
        let key_ok = r.public_key.len() == 64
            && r.public_key
                .bytes()
                .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b));
        if !key_ok {
            return Err(PolicyError::field(
                file,
                line,
                &field("public_key"),
                format!(
                    "`{}` is not an ed25519 public key (64 lowercase hex digits)",
                    r.public_key
                ),
            ));
        }
        if let Some(other) = reviewers.iter().find(|x| x.public_key == r.public_key) {
            return Err(PolicyError::field(
                file,
                line,
                &field("public_key"),
                format!("the same key as reviewer `{}`", other.name),
            ));
        }
        if r.risk_classes.is_empty() {
            return Err(PolicyError::field(
                file,
                line,
                &field("risk_classes"),
                "empty: a reviewer must be able to approve at least one risk class",
            ));
        }
        if let Some(c) = r.risk_classes.iter().find(|c| c.trim().is_empty()) {
            return Err(PolicyError::field(
                file,
                line,
                &field("risk_classes"),
                format!("`{c}` is not a risk class"),
            ));
        }
        if let Some(c) = r
            .risk_classes
            .iter()
            .find(|c| !risk_classes.contains(&c.as_str()))
        {
            let mut known: Vec<&str> = risk_classes.to_vec();
            known.sort_unstable();
            known.dedup();
            return Err(PolicyError::field(
                file,
                line,
                &field("risk_classes"),
                format!(
                    "`{c}` is not the risk class of any skill in registry.toml (known: {})",
                    known.join(", ")
                ),
            ));
        }
        reviewers.push(Reviewer {
            name: r.name.clone(),
            public_key: r.public_key.clone(),
            risk_classes: r.risk_classes.clone(),
        });
    }
    Ok(Authority { actors, reviewers })
}
