//! The policy set: the files read in order, the built-in copies, and [`Policies`], every file
//! validated and the set's digest.

use sha2::{Digest as _, Sha256};

use crate::authority::{self, Authority};
use crate::cell::{self, Cell};
use crate::digest::Digest;
use crate::envelope::{self, Envelope};
use crate::error::PolicyError;
use crate::promotion::{self, PromotionPolicy};
use crate::recovery::{self, RecoveryPolicy};
use crate::registry::{self, Registry};
use crate::runner::{self, RunnerPolicy};

/// The policy file names, in the order they are read.
pub const FILES: [&str; 7] = [
    "registry.toml",
    "cell.toml",
    "runner.toml",
    "authority.toml",
    "promotion.toml",
    "envelope.toml",
    "recovery.toml",
];

const BUILTIN: [(&str, &str); 7] = [
    (
        "registry.toml",
        include_str!("../../policies/registry.toml"),
    ),
    ("cell.toml", include_str!("../../policies/cell.toml")),
    ("runner.toml", include_str!("../../policies/runner.toml")),
    (
        "authority.toml",
        include_str!("../../policies/authority.toml"),
    ),
    (
        "promotion.toml",
        include_str!("../../policies/promotion.toml"),
    ),
    (
        "envelope.toml",
        include_str!("../../policies/envelope.toml"),
    ),
    (
        "recovery.toml",
        include_str!("../../policies/recovery.toml"),
    ),
];

/// A validated policy set.
#[derive(Clone, Debug)]
pub struct Policies {
    /// Skills a planner may call.
    pub registry: Registry,
    /// The cell's physical limits and current generations.
    pub cell: Cell,
    /// Sandbox limits and import allowlist.
    pub runner: RunnerPolicy,
    /// Who may do what.
    pub authority: Authority,
    /// Settings of the promotion gates after intake.
    pub promotion: PromotionPolicy,
    /// What one plan request to the cell may hold (refused beyond it before any run).
    pub envelope: Envelope,
    /// The recovery state machine (design text §8): states, events, transitions, guards and
    /// failure families.
    pub recovery: RecoveryPolicy,
    /// Where the policies came from (`builtin` or the directory given).
    pub origin: String,
    /// `sha256:` over the file names and contents, in [`FILES`] order.
    pub digest: Digest,
}

impl Policies {
    /// The policies compiled into the binary (the repository's `policies/`).
    pub fn builtin() -> Result<Self, PolicyError> {
        Self::from_sources("builtin", &BUILTIN.map(|(n, t)| (n, t.to_owned())))
    }

    /// The texts of the built-in policy files, `(file name, contents)` in [`FILES`] order (for
    /// `airlock demo`, which writes them out with its demo reviewer added).
    pub fn builtin_sources() -> &'static [(&'static str, &'static str)] {
        &BUILTIN
    }

    /// The built-in policies with `file`'s text edited by `edit` (for the validation tests).
    #[cfg(test)]
    pub(crate) fn builtin_edited(
        file: &str,
        edit: impl Fn(&str) -> String,
    ) -> Result<Self, PolicyError> {
        let sources: Vec<(&str, String)> = BUILTIN
            .iter()
            .map(|(n, t)| (*n, if *n == file { edit(t) } else { (*t).to_owned() }))
            .collect();
        Self::from_sources("test", &sources)
    }

    /// Reads and validates every policy file in `dir`.
    pub fn load(dir: &std::path::Path) -> Result<Self, PolicyError> {
        let mut sources = Vec::with_capacity(FILES.len());
        for name in FILES {
            let path = dir.join(name);
            let text = std::fs::read_to_string(&path)
                .map_err(|e| PolicyError::io(&path.display().to_string(), &e))?;
            sources.push((name, text));
        }
        Self::from_sources(&dir.display().to_string(), &sources)
    }

    /// Validates policy texts given as `(file name, contents)` in [`FILES`] order.
    pub fn from_sources(origin: &str, sources: &[(&str, String)]) -> Result<Self, PolicyError> {
        let text = |name: &str| -> Result<&str, PolicyError> {
            sources
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, t)| t.as_str())
                .ok_or_else(|| PolicyError::missing_file(origin, name))
        };
        let file = |name: &str| format!("{origin}/{name}");
        let registry = registry::parse(&file("registry.toml"), text("registry.toml")?)?;
        let cell = cell::parse(&file("cell.toml"), text("cell.toml")?)?;
        let runner = runner::parse(&file("runner.toml"), text("runner.toml")?)?;
        let risk_classes: Vec<&str> = registry
            .skills
            .iter()
            .map(|s| s.risk_class.as_str())
            .collect();
        let authority = authority::parse(
            &file("authority.toml"),
            text("authority.toml")?,
            &risk_classes,
        )?;
        let promotion = promotion::parse(&file("promotion.toml"), text("promotion.toml")?)?;
        let skill_ids: Vec<String> = registry.skills.iter().map(|s| s.id()).collect();
        let envelope = envelope::parse(
            &file("envelope.toml"),
            text("envelope.toml")?,
            runner.limits.request_bytes,
            &skill_ids,
        )?;
        let skill_names: Vec<&str> = registry.skills.iter().map(|s| s.name.as_str()).collect();
        let branch_families: Vec<&str> = registry
            .recoveries
            .iter()
            .map(|r| r.failure_family.as_str())
            .collect();
        let recovery = recovery::parse(
            &file("recovery.toml"),
            text("recovery.toml")?,
            &skill_names,
            &branch_families,
        )?;
        let mut h = Sha256::new();
        for name in FILES {
            let t = text(name)?;
            h.update(name.as_bytes());
            h.update([0]);
            h.update((t.len() as u64).to_le_bytes());
            h.update(t.as_bytes());
        }
        Ok(Self {
            registry,
            cell,
            runner,
            authority,
            promotion,
            envelope,
            recovery,
            origin: origin.to_owned(),
            digest: Digest::finish(h),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn builtin_with(name: &str, text: &str) -> Result<Policies, PolicyError> {
        Policies::builtin_edited(name, |_| text.to_owned())
    }

    #[test]
    fn builtin_policies_validate() {
        let p = Policies::builtin().unwrap();
        assert_eq!(p.digest.to_string().len(), "sha256:".len() + 64);
        assert_eq!(p.cell.frame_tree, "cell-tf@11");
        assert!(p.runner.imports.allows("fd_write"));
        assert!(!p.runner.imports.allows("sock_accept"));
        assert!(!p.runner.imports.allows("path_open"));
        assert!(p.authority.actor("planner").is_some());
    }

    #[test]
    fn unknown_field_names_file_line_and_field() {
        let text = BUILTIN[1]
            .1
            .replace("[limits]\n", "[limits]\nforce_limit = 3\n");
        let e = builtin_with("cell.toml", &text).unwrap_err().to_string();
        assert!(e.contains("cell.toml:"), "{e}");
        assert!(e.contains("force_limit"), "{e}");
    }

    #[test]
    fn negative_force_is_refused_with_line() {
        let text = BUILTIN[1].1.replace("force_N = 15.0", "force_N = -1.0");
        let e = builtin_with("cell.toml", &text).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("limits.force_N"), "{msg}");
        let want = BUILTIN[1]
            .1
            .lines()
            .position(|l| l.starts_with("force_N"))
            .unwrap()
            + 1;
        assert!(msg.contains(&format!("cell.toml:{want}:")), "{msg}");
    }

    #[test]
    fn inverted_workspace_is_refused() {
        let text = BUILTIN[1]
            .1
            .replace("max_m = [0.9, 0.6, 0.7]", "max_m = [-0.9, 0.6, 0.7]");
        let e = builtin_with("cell.toml", &text).unwrap_err().to_string();
        // The file and line of the bad value, the field, and why.
        let line = text
            .lines()
            .position(|l| l.starts_with("max_m = [-0.9"))
            .unwrap()
            + 1;
        assert!(e.contains(&format!("cell.toml:{line}:")), "{e}");
        assert!(e.contains("workspace.max_m"), "{e}");
        assert!(e.contains("min_m"), "names what it must exceed: {e}");
    }

    #[test]
    fn a_reviewer_for_a_risk_class_no_skill_has_is_refused() {
        let reviewer = "\n[[reviewer]]\nname = \"r\"\npublic_key = \"5cd89d210611c8c28b700497d41bad735eb3f76f6df34df5704bb0fa32f23f77\"\nrisk_classes = [\"observe\", \"teleport\"]\n";
        let text = format!("{}{reviewer}", BUILTIN[3].1);
        let e = builtin_with("authority.toml", &text).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("authority.toml:"), "{msg}");
        assert!(msg.contains("risk_classes"), "{msg}");
        assert!(msg.contains("`teleport`"), "{msg}");
        assert!(!msg.contains('\n'), "{msg}");
        let ok = format!("{}{}", BUILTIN[3].1, reviewer.replace(", \"teleport\"", ""));
        assert!(builtin_with("authority.toml", &ok).is_ok());
    }

    #[test]
    fn duplicate_skill_version_is_refused() {
        let extra = "\n[[skill]]\nname = \"localize\"\nversion = \"1.0.0\"\nimplementation_digest = \"sha256:0000000000000000000000000000000000000000000000000000000000000000\"\nschema_version = \"airlock.skill-call/v1\"\nside_effect = \"pure_read\"\nrisk_class = \"observe\"\napproval_required = false\n";
        let text = format!("{}{extra}", BUILTIN[0].1);
        let e = builtin_with("registry.toml", &text)
            .unwrap_err()
            .to_string();
        assert!(e.contains("localize@1.0.0"), "{e}");
    }

    #[test]
    fn promotion_policy_is_read_and_validated_with_file_line_and_field() {
        let p = Policies::builtin().unwrap();
        assert_eq!(p.promotion.replay_workers, 2);
        assert!(p.promotion.property.cases > 0);
        let text = BUILTIN[4]
            .1
            .replace("min_fuel_headroom = 0.5", "min_fuel_headroom = 1.5");
        let msg = builtin_with("promotion.toml", &text)
            .unwrap_err()
            .to_string();
        let want = text
            .lines()
            .position(|l| l.starts_with("min_fuel_headroom"))
            .unwrap()
            + 1;
        assert!(msg.contains(&format!("promotion.toml:{want}:")), "{msg}");
        assert!(msg.contains("resources.min_fuel_headroom"), "{msg}");
        let text = BUILTIN[4].1.replace("cases = 256", "cases = 0");
        let msg = builtin_with("promotion.toml", &text)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("property.cases"), "{msg}");
        let text = BUILTIN[4].1.replace("[smoke]\n", "[smoke]\nrequests = 3\n");
        let msg = builtin_with("promotion.toml", &text)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("promotion.toml:") && msg.contains("requests"),
            "{msg}"
        );
        // The policy digest covers promotion.toml.
        let changed = builtin_with(
            "promotion.toml",
            &BUILTIN[4].1.replace("cases = 256", "cases = 257"),
        )
        .unwrap();
        assert_ne!(changed.digest, p.digest);
    }

    #[test]
    fn envelope_is_read_and_validated_with_file_line_and_field() {
        let p = Policies::builtin().unwrap();
        assert_eq!(p.envelope.max_objects, 16);
        assert!(p.envelope.max_bytes <= p.runner.limits.request_bytes);
        let offered = p.envelope.offered_skills.as_ref().unwrap();
        assert!(offered.contains(&"insert_part@2.3.1".to_owned()));
        let text = BUILTIN[5].1;
        let line = |key: &str| text.lines().position(|l| l.starts_with(key)).unwrap() + 1;
        let msg = builtin_with(
            "envelope.toml",
            &text.replace("max_objects = 16", "max_objects = 0"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            msg.contains(&format!("envelope.toml:{}:", line("max_objects")))
                && msg.contains("request.max_objects"),
            "{msg}"
        );
        // Beyond what the sandbox would even read.
        let msg = builtin_with(
            "envelope.toml",
            &text.replace("max_bytes = 262_144", "max_bytes = 8_388_608"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            msg.contains(&format!("envelope.toml:{}:", line("max_bytes")))
                && msg.contains("limits.request_bytes"),
            "{msg}"
        );
        // Fewer offered entries than the registry has skills.
        let msg = builtin_with(
            "envelope.toml",
            &text.replace("max_skills = 16", "max_skills = 3"),
        )
        .unwrap_err()
        .to_string();
        assert!(msg.contains("request.max_skills"), "{msg}");
        let msg = builtin_with(
            "envelope.toml",
            &text.replace("[request]\n", "[request]\nmax_calls = 3\n"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            msg.contains("envelope.toml:") && msg.contains("max_calls"),
            "{msg}"
        );
        let changed = builtin_with(
            "envelope.toml",
            &text.replace("max_notes = 8", "max_notes = 9"),
        )
        .unwrap();
        assert_ne!(changed.digest, p.digest);
    }

    #[test]
    fn forbidden_import_on_allowlist_is_refused() {
        let text = BUILTIN[2]
            .1
            .replace("\"sched_yield\",", "\"sched_yield\",\n  \"sock_accept\",");
        let e = builtin_with("runner.toml", &text).unwrap_err().to_string();
        assert!(e.contains("sock_accept"), "{e}");
    }
}

#[cfg(test)]
mod recovery_tests {
    use super::*;
    use crate::recovery::REQUIRED_NO_RETRY;

    const TEXT: &str = include_str!("../../policies/recovery.toml");

    fn with(text: &str) -> Result<Policies, PolicyError> {
        let mut sources: Vec<(&str, String)> = BUILTIN.map(|(n, t)| (n, t.to_owned())).to_vec();
        for s in &mut sources {
            if s.0 == "recovery.toml" {
                s.1 = text.to_owned();
            }
        }
        Policies::from_sources("test", &sources)
    }

    /// The error for `text`, which must name recovery.toml and the 1-based `line`.
    fn refused_at(text: &str, line: usize) -> String {
        let e = with(text).unwrap_err();
        let msg = e.to_string();
        assert_eq!(e.file(), "test/recovery.toml", "{msg}");
        assert_eq!(e.line(), Some(line), "{msg}");
        assert!(!msg.contains('\n'), "{msg}");
        msg
    }

    /// 1-based line of the first line of `text` containing `needle` at or after line `from`.
    fn line_of_text(text: &str, needle: &str, from: usize) -> usize {
        text.lines()
            .enumerate()
            .skip(from.saturating_sub(1))
            .find(|(_, l)| l.contains(needle))
            .map(|(i, _)| i + 1)
            .unwrap()
    }

    #[test]
    fn builtin_machine_is_read() {
        let p = Policies::builtin().unwrap();
        let r = &p.recovery;
        assert_eq!(r.version, "1.0.0");
        assert_eq!(r.initial, "RECEIVED");
        let names: Vec<&str> = r.states.iter().map(|s| s.name.as_str()).collect();
        for s in [
            "RECEIVED",
            "PLANNED",
            "PROJECTED",
            "EXECUTING",
            "EVALUATING",
            "NEEDS_CLARIFICATION",
            "REJECTED",
            "REOBSERVE",
            "INFEASIBLE",
            "AWAITING_APPROVAL",
            "SAFE_STOP",
            "RETREATING",
            "HOLD_SAFE",
            "HUMAN_REVIEW",
            "NEXT_SKILL",
            "COMPLETE",
        ] {
            assert!(names.contains(&s), "{s}");
        }
        let no_retry: Vec<&str> = r.no_automatic_retry().collect();
        for f in REQUIRED_NO_RETRY {
            assert!(no_retry.contains(&f), "{f}");
            assert!(r.forbids_automatic_retry(f));
        }
        assert!(!r.forbids_automatic_retry("recoverable_alignment"));
        // A task may ask for fewer attempts, never more.
        assert_eq!(r.budget("recoverable_alignment", 5), 2);
        assert_eq!(r.budget("recoverable_alignment", 1), 1);
        assert_eq!(r.budget("undeclared", 3), 3);
        use guest_sdk::Decision;
        assert_eq!(
            r.classify(Decision::Retreat, &["retreat_to_precontact"])
                .unwrap()
                .name,
            "retreat"
        );
        // A "retreat" that inserts is an act, whatever it is called.
        assert_eq!(
            r.classify(Decision::Retreat, &["retreat_to_precontact", "insert_part"])
                .unwrap()
                .name,
            "act"
        );
        assert_eq!(
            r.classify(Decision::Stop, &["transport"]).unwrap().name,
            "act"
        );
        assert_eq!(r.classify(Decision::Stop, &[]).unwrap().name, "stop");
        assert_eq!(r.classify(Decision::Continue, &[]).unwrap().name, "observe");
        // The digest covers recovery.toml.
        let changed = with(&TEXT.replace("max_attempts = 2", "max_attempts = 3")).unwrap();
        assert_ne!(changed.digest, p.digest);
    }

    #[test]
    fn unknown_state_in_a_transition_is_refused_with_line() {
        let text = TEXT.replacen(
            "from = \"EVALUATING\"\nevent = \"retreat\"",
            "from = \"EVALUATNG\"\nevent = \"retreat\"",
            1,
        );
        let line = line_of_text(&text, "EVALUATNG", 1);
        let msg = refused_at(&text, line);
        assert!(msg.contains("from") && msg.contains("`EVALUATNG`"), "{msg}");
    }

    #[test]
    fn unknown_event_in_a_transition_is_refused() {
        let text = TEXT.replacen("event = \"hand_off\"", "event = \"hand_of\"", 1);
        let line = line_of_text(&text, "hand_of\"", 1);
        let msg = refused_at(&text, line);
        assert!(msg.contains("`hand_of` is not a declared event"), "{msg}");
    }

    #[test]
    fn a_guard_naming_an_unknown_family_is_refused() {
        let text = TEXT.replacen(
            "families = [\"recoverable_alignment\"]",
            "families = [\"recoverable_alignmnet\"]",
            1,
        );
        let line = line_of_text(&text, "recoverable_alignmnet", 1);
        let msg = refused_at(&text, line);
        assert!(
            msg.contains("`recoverable_alignmnet` is not a declared family"),
            "{msg}"
        );
        // And an unknown guard is a parse error on its line.
        let text = TEXT.replacen("\"not_repeating\"]", "\"not_looping\"]", 1);
        let e = with(&text).unwrap_err();
        assert_eq!(e.line(), Some(line_of_text(&text, "not_looping", 1)), "{e}");
    }

    #[test]
    fn an_unreachable_state_is_refused() {
        // AWAITING_APPROVAL is reached only through the broker's approval event.
        let text = TEXT.replace(
            "[[transition]]\nfrom = \"PROJECTED\"\nevent = \"approval_required\"\nto = \"AWAITING_APPROVAL\"\n",
            "",
        );
        assert_ne!(text, TEXT);
        let line = line_of_text(&text, "name = \"AWAITING_APPROVAL\"", 1);
        let msg = refused_at(&text, line);
        assert!(msg.contains("`AWAITING_APPROVAL` is unreachable"), "{msg}");
    }

    #[test]
    fn the_planner_cannot_clear_safe_stop() {
        // A planner transition out of SAFE_STOP into a state that is not hold.
        let text = format!(
            "{TEXT}\n[[transition]]\nfrom = \"SAFE_STOP\"\nevent = \"observe\"\nto = \"PLANNED\"\n"
        );
        let line = text.lines().count();
        let msg = refused_at(&text, line);
        assert!(msg.contains("cannot leave hold state `SAFE_STOP`"), "{msg}");
        // Nor by making SAFE_STOP a state that is not hold.
        let text = TEXT.replacen(
            "only a named human on site clears it\"\nhold = true",
            "only a named human on site clears it\"",
            1,
        );
        assert_ne!(text, TEXT);
        assert!(with(&text).unwrap_err().to_string().contains("SAFE_STOP"));
        // Nor by a cell event that leaves it.
        let text = format!(
            "{TEXT}\n[[transition]]\nfrom = \"SAFE_STOP\"\nevent = \"skill_complete\"\nto = \"EVALUATING\"\n"
        );
        let msg = with(&text).unwrap_err().to_string();
        assert!(msg.contains("only a named human's event"), "{msg}");
    }

    #[test]
    fn a_physical_transition_without_every_guard_is_refused() {
        let text = TEXT.replacen(
            "guards = [\"no_stop\", \"automatic_retry\", \"budget_remains\", \"not_repeating\"]",
            "guards = [\"no_stop\", \"automatic_retry\", \"budget_remains\"]",
            1,
        );
        let msg = with(&text).unwrap_err().to_string();
        assert!(msg.contains("guard `not_repeating`"), "{msg}");
    }

    #[test]
    fn the_design_text_no_retry_families_stay_no_retry() {
        let text = TEXT.replacen(
            "name = \"identity_conflict\"\ndescription = \"the object handled is not the object the task names\"\nautomatic_retry = false",
            "name = \"identity_conflict\"\ndescription = \"the object handled is not the object the task names\"\nautomatic_retry = true",
            1,
        );
        assert_ne!(text, TEXT);
        let line = line_of_text(&text, "name = \"identity_conflict\"", 1) + 2;
        let msg = refused_at(&text, line);
        assert!(
            msg.contains("forbids automatic retry after `identity_conflict`"),
            "{msg}"
        );
        // Dropping the stop kind `e_stop` is refused too.
        let text = TEXT.replace(
            "kinds = [\"protective_stop\", \"e_stop\"]",
            "kinds = [\"protective_stop\"]",
        );
        let msg = with(&text).unwrap_err().to_string();
        assert!(
            msg.contains("stop.kinds") && msg.contains("e_stop"),
            "{msg}"
        );
    }

    #[test]
    fn an_unclassified_decision_and_a_late_stop_rule_are_refused() {
        let text = TEXT.replacen(
            "decisions = [\"continue\", \"replan\", \"retreat\"]",
            "decisions = [\"continue\", \"retreat\"]",
            1,
        );
        let msg = with(&text).unwrap_err().to_string();
        assert!(
            msg.contains("decision `replan` without physical calls"),
            "{msg}"
        );
        let text = TEXT.replacen(
            "[[derive]]\nstate = \"SAFE_STOP\"\nwhen = \"uncleared_stop\"\n",
            "",
            1,
        );
        let msg = with(&text).unwrap_err().to_string();
        assert!(msg.contains("uncleared_stop"), "{msg}");
    }

    #[test]
    fn registry_branch_families_must_be_declared() {
        let text = TEXT.replacen(
            "name = \"recoverable_alignment\"",
            "name = \"alignment\"",
            1,
        );
        let msg = with(&text).unwrap_err().to_string();
        // Either the branch in registry.toml or the transition's family names it.
        assert!(msg.contains("recoverable_alignment"), "{msg}");
    }
}
