use std::collections::BTreeMap;

use serde::Deserialize;
use toml::Spanned;

use crate::error::PolicyError;
use crate::toml_util::{line_of, read_toml};
use crate::vocabulary::{
    self, Binding, GoalRole, GoalSpec, PreconditionDef, RawPrecondition, RawRecovery, Recovery,
};

/// The skill registry: the only skills a planner may call.
#[derive(Clone, Debug, PartialEq)]
pub struct Registry {
    /// The skill-call schema version the registry speaks.
    pub schema_version: String,
    /// Precondition names a call may use (the names of `definitions`).
    pub preconditions: Vec<String>,
    /// What evidence establishes each precondition.
    pub definitions: Vec<PreconditionDef>,
    /// Goal predicates and the roles of their arguments.
    pub goals: Vec<GoalSpec>,
    /// Prohibition predicates the broker enforces (any other in a task is `unknown`).
    pub prohibitions: Vec<String>,
    /// Recovery branches per failure family.
    pub recoveries: Vec<Recovery>,
    /// Registered skills (unique by name and version).
    pub skills: Vec<SkillSpec>,
}

impl Registry {
    /// The skill registered at exactly this version.
    pub fn skill(&self, name: &str, version: &str) -> Option<&SkillSpec> {
        self.skills
            .iter()
            .find(|s| s.name == name && s.version == version)
    }

    /// The definition of a precondition.
    pub fn definition(&self, name: &str) -> Option<&PreconditionDef> {
        self.definitions.iter().find(|d| d.name == name)
    }

    /// The goal predicate's argument roles.
    pub fn goal(&self, predicate: &str) -> Option<&GoalSpec> {
        self.goals.iter().find(|g| g.predicate == predicate)
    }

    /// Every registered version of a skill name.
    pub fn versions(&self, name: &str) -> impl Iterator<Item = &SkillSpec> {
        self.skills.iter().filter(move |s| s.name == name)
    }
}

/// Side-effect class of a skill (design text §7.3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SideEffect {
    /// Reads only.
    PureRead,
    /// Writes within a bound, no motion.
    BoundedWrite,
    /// Moves the robot reversibly.
    PhysicalReversible,
    /// Moves the robot or the part irreversibly.
    PhysicalIrreversible,
    /// Touches safety functions.
    SafetyCritical,
}

impl SideEffect {
    /// True for skills that move the robot or touch safety functions.
    pub fn is_physical(self) -> bool {
        matches!(
            self,
            SideEffect::PhysicalReversible
                | SideEffect::PhysicalIrreversible
                | SideEffect::SafetyCritical
        )
    }
}

/// One registered skill version.
#[derive(Clone, Debug, PartialEq)]
pub struct SkillSpec {
    /// Skill name.
    pub name: String,
    /// Exact version.
    pub version: String,
    /// The digest the registry binds (`sha256:` + 64 hex).
    pub implementation_digest: crate::Digest,
    /// Skill-call schema version.
    pub schema_version: String,
    /// Side-effect class.
    pub side_effect: SideEffect,
    /// Risk class.
    pub risk_class: String,
    /// Whether a call needs a human approval covering it.
    pub approval_required: bool,
    /// Preconditions every call of this skill must list (and that evidence must back).
    pub preconditions: Vec<String>,
    /// Preconditions a success of this skill establishes (for projected chains in one plan).
    pub effects: Vec<String>,
    /// Declared arguments (all required unless `required = false`).
    pub arguments: BTreeMap<String, ArgumentSpec>,
}

impl SkillSpec {
    /// `name@version`.
    pub fn id(&self) -> String {
        format!("{}@{}", self.name, self.version)
    }

    /// A contact, irreversible or safety-critical skill: every precondition must be observed
    /// (never projected), and it is its own step in a plan.
    pub fn needs_observed_preconditions(&self) -> bool {
        matches!(
            self.side_effect,
            SideEffect::PhysicalIrreversible | SideEffect::SafetyCritical
        ) || self.risk_class.starts_with("contact")
    }
}

/// The declared type of an argument.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ArgType {
    /// A string (optionally one of `values`).
    String,
    /// A finite number in `unit` within `[min, max]`.
    Number,
    /// An object id present in the scene.
    ObjectId,
    /// A frame name resolvable through the request's frames.
    FrameId,
    /// A 6-DoF pose in the declared unit.
    Pose,
    /// `{force_N, torque_Nm}` bounded by the cell limits.
    ContactLimits,
}

/// One declared argument.
#[derive(Clone, Debug, PartialEq)]
pub struct ArgumentSpec {
    /// Its type.
    pub ty: ArgType,
    /// Unit (numbers: e.g. `N`; poses: `m-rad`).
    pub unit: Option<String>,
    /// Inclusive lower bound (numbers).
    pub min: Option<f64>,
    /// Inclusive upper bound (numbers).
    pub max: Option<f64>,
    /// Allowed values (strings).
    pub values: Option<Vec<String>>,
    /// Whether the argument must be present.
    pub required: bool,
    /// Object and frame arguments: what of the task's goal they must name.
    pub binds: Option<Binding>,
    /// Pose arguments: the object or frame argument of the same call the pose must lie near
    /// (within the cell's `binding.reach_m`) and, for a frame, be aligned with.
    pub near: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRegistry {
    schema_version: String,
    #[serde(default)]
    precondition: BTreeMap<String, Spanned<RawPrecondition>>,
    #[serde(default)]
    goal: BTreeMap<String, Spanned<Vec<GoalRole>>>,
    #[serde(default)]
    prohibitions: Vec<String>,
    #[serde(default)]
    recovery: Vec<Spanned<RawRecovery>>,
    #[serde(default)]
    skill: Vec<Spanned<RawSkill>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSkill {
    name: String,
    version: String,
    implementation_digest: Spanned<String>,
    schema_version: String,
    side_effect: SideEffect,
    risk_class: String,
    approval_required: bool,
    #[serde(default)]
    preconditions: Vec<Spanned<String>>,
    #[serde(default)]
    effects: Vec<Spanned<String>>,
    #[serde(default)]
    arguments: BTreeMap<String, Spanned<RawArg>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawArg {
    #[serde(rename = "type")]
    ty: ArgType,
    unit: Option<String>,
    min: Option<f64>,
    max: Option<f64>,
    values: Option<Vec<String>>,
    #[serde(default = "yes")]
    required: bool,
    binds: Option<Binding>,
    near: Option<String>,
}

fn yes() -> bool {
    true
}

pub(crate) fn parse(file: &str, text: &str) -> Result<Registry, PolicyError> {
    let raw: RawRegistry = read_toml(file, text)?;
    let names: Vec<&str> = raw
        .skill
        .iter()
        .map(|s| s.get_ref().name.as_str())
        .collect();
    let definitions = vocabulary::preconditions(file, text, &raw.precondition, &names)?;
    let vocabulary: Vec<String> = definitions.iter().map(|d| d.name.clone()).collect();
    let goals = vocabulary::goals(file, text, &raw.goal)?;
    let recoveries = vocabulary::recoveries(file, text, &raw.recovery, &names)?;
    let mut skills: Vec<SkillSpec> = Vec::with_capacity(raw.skill.len());
    for (i, s) in raw.skill.iter().enumerate() {
        let line = line_of(text, s.span().start);
        let s = s.get_ref();
        let field = |f: &str| format!("skill[{i}].{f}");
        if s.name.is_empty()
            || !s
                .name
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_')
        {
            return Err(PolicyError::field(
                file,
                line,
                &field("name"),
                "must be lowercase letters, digits and `_`",
            ));
        }
        if let Err(why) = crate::skill_id::check_version(&s.version) {
            return Err(PolicyError::field(
                file,
                line,
                &field("version"),
                format!("must be `MAJOR.MINOR.PATCH` (a semantic version): {why}"),
            ));
        }
        let id = format!("{}@{}", s.name, s.version);
        if skills
            .iter()
            .any(|k| k.name == s.name && k.version == s.version)
        {
            return Err(PolicyError::field(
                file,
                line,
                &field("version"),
                format!("`{id}` registered twice"),
            ));
        }
        let Ok(digest) = s.implementation_digest.get_ref().parse::<crate::Digest>() else {
            return Err(PolicyError::field(
                file,
                line_of(text, s.implementation_digest.span().start),
                &field("implementation_digest"),
                "must be `sha256:` and 64 lowercase hex digits",
            ));
        };
        for (key, p) in s
            .preconditions
            .iter()
            .map(|p| ("preconditions", p))
            .chain(s.effects.iter().map(|p| ("effects", p)))
        {
            if !vocabulary.contains(p.get_ref()) {
                return Err(PolicyError::field(
                    file,
                    line_of(text, p.span().start),
                    &field(key),
                    format!(
                        "`{}` is not in the registry's precondition vocabulary",
                        p.get_ref()
                    ),
                ));
            }
        }
        let mut arguments = BTreeMap::new();
        for (name, a) in &s.arguments {
            let aline = line_of(text, a.span().start);
            let a = a.get_ref();
            let afield = field(&format!("arguments.{name}"));
            match a.ty {
                ArgType::Number => {
                    let (Some(lo), Some(hi)) = (a.min, a.max) else {
                        return Err(PolicyError::field(
                            file,
                            aline,
                            &afield,
                            "a number needs `min` and `max`",
                        ));
                    };
                    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                        return Err(PolicyError::field(
                            file,
                            aline,
                            &afield,
                            "`min` must not exceed `max`",
                        ));
                    }
                    if a.unit.is_none() {
                        return Err(PolicyError::field(
                            file,
                            aline,
                            &afield,
                            "a number needs a `unit`",
                        ));
                    }
                }
                ArgType::Pose => {
                    if a.unit.as_deref() != Some("m-rad") {
                        return Err(PolicyError::field(
                            file,
                            aline,
                            &afield,
                            "a pose must declare `unit = \"m-rad\"`",
                        ));
                    }
                }
                ArgType::String | ArgType::ObjectId | ArgType::FrameId | ArgType::ContactLimits => {
                    if a.min.is_some() || a.max.is_some() {
                        return Err(PolicyError::field(
                            file,
                            aline,
                            &afield,
                            "only numbers take `min`/`max`",
                        ));
                    }
                }
            }
            if a.binds.is_some() && !matches!(a.ty, ArgType::ObjectId | ArgType::FrameId) {
                return Err(PolicyError::field(
                    file,
                    aline,
                    &afield,
                    "only object and frame arguments take `binds`",
                ));
            }
            if let Some(n) = &a.near {
                let target = s.arguments.get(n).map(|t| t.get_ref().ty);
                if a.ty != ArgType::Pose
                    || !matches!(target, Some(ArgType::ObjectId | ArgType::FrameId))
                {
                    return Err(PolicyError::field(
                        file,
                        aline,
                        &afield,
                        "`near` is for a pose and names an object or frame argument of the same skill",
                    ));
                }
            }
            if a.values.is_some() && a.ty != ArgType::String {
                return Err(PolicyError::field(
                    file,
                    aline,
                    &afield,
                    "only strings take `values`",
                ));
            }
            arguments.insert(
                name.clone(),
                ArgumentSpec {
                    ty: a.ty,
                    unit: a.unit.clone(),
                    min: a.min,
                    max: a.max,
                    values: a.values.clone(),
                    required: a.required,
                    binds: a.binds,
                    near: a.near.clone(),
                },
            );
        }
        skills.push(SkillSpec {
            name: s.name.clone(),
            version: s.version.clone(),
            implementation_digest: digest,
            schema_version: s.schema_version.clone(),
            side_effect: s.side_effect,
            risk_class: s.risk_class.clone(),
            approval_required: s.approval_required,
            preconditions: s
                .preconditions
                .iter()
                .map(|p| p.get_ref().clone())
                .collect(),
            effects: s.effects.iter().map(|p| p.get_ref().clone()).collect(),
            arguments,
        });
    }
    Ok(Registry {
        schema_version: raw.schema_version,
        preconditions: vocabulary,
        definitions,
        goals,
        prohibitions: raw.prohibitions,
        recoveries,
        skills,
    })
}

#[cfg(test)]
mod tests {
    use crate::Policies;

    /// The built-in policies with `file`'s text edited by `edit`.
    fn with(file: &str, edit: impl Fn(&str) -> String) -> Result<Policies, crate::PolicyError> {
        Policies::builtin_edited(file, edit)
    }

    #[test]
    fn a_skill_version_is_a_semantic_version() {
        let at = |v: &str| {
            with("registry.toml", |t| {
                t.replace("version = \"3.0.1\"", &format!("version = \"{v}\""))
            })
        };
        for ok in ["3.0.1", "3.0.2-rc.1", "3.0.1+build.5"] {
            let p = at(ok).unwrap();
            assert!(p.registry.skill("grasp_part", ok).is_some(), "{ok}");
        }
        for (bad, why) in [
            (
                "3.0",
                "unexpected end of input while parsing minor version number",
            ),
            ("03.0.1", "invalid leading zero in major version number"),
            (
                "3.0.1.0",
                "unexpected character '.' after patch version number",
            ),
            (
                "v3.0.1",
                "unexpected character 'v' while parsing major version number",
            ),
        ] {
            let e = at(bad).unwrap_err().to_string();
            assert!(e.starts_with("test/registry.toml:"), "{e}");
            assert!(
                e.ends_with(&format!(
                    "`skill[2].version`: must be `MAJOR.MINOR.PATCH` (a semantic version): {why}"
                )),
                "{bad}: {e}"
            );
            assert!(!e.contains('\n'), "{e}");
        }
    }

    #[test]
    fn an_implementation_digest_is_the_one_digest_form() {
        let builtin = Policies::builtin().unwrap();
        let digest = builtin
            .registry
            .skill("grasp_part", "3.0.1")
            .unwrap()
            .implementation_digest
            .to_string();
        let at = |d: &str| with("registry.toml", |t| t.replace(&digest, d));
        assert!(at(&digest).is_ok());
        let hex = digest.trim_start_matches("sha256:");
        for bad in [
            hex.to_owned(),
            format!("sha512:{hex}"),
            format!("sha256:{}", hex.to_uppercase()),
            format!("sha256:{}", &hex[1..]),
            format!("sha256:{hex}0"),
            "sha256:".to_owned(),
        ] {
            let e = at(&bad).unwrap_err().to_string();
            assert!(
                e.ends_with("must be `sha256:` and 64 lowercase hex digits"),
                "{bad}: {e}"
            );
            assert!(e.contains("implementation_digest"), "{e}");
        }
    }
}
