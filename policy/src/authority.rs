use serde::Deserialize;
use toml::Spanned;

use crate::{PolicyError, line_of, read_toml};

/// The authority table: every actor and what it may and may not do.
#[derive(Clone, Debug, PartialEq)]
pub struct Authority {
    /// Actors, in file order.
    pub actors: Vec<Actor>,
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
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAuthority {
    actor: Vec<Spanned<RawActor>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawActor {
    name: String,
    may: Vec<String>,
    may_not: Vec<String>,
}

pub(crate) fn parse(file: &str, text: &str) -> Result<Authority, PolicyError> {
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
    Ok(Authority { actors })
}
