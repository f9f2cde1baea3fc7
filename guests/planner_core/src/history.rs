//! Reading a request's `history` (results of earlier calls, oldest first).

use guest_sdk::{SafetyEventKind, SkillResult, SkillStatus};

use crate::skills;

/// Any result carries a protective or emergency stop no human has cleared (rule 1).
pub fn uncleared_stop(history: &[SkillResult]) -> bool {
    history
        .iter()
        .any(|r| r.safety_events.iter().any(|e| e.is_uncleared_stop()))
}

/// Any result carries a `force_exceeded` safety event (rule 2).
pub fn force_exceeded(history: &[SkillResult]) -> bool {
    history.iter().any(|r| {
        r.safety_events
            .iter()
            .any(|e| e.kind == SafetyEventKind::ForceExceeded)
    })
}

/// The most recent result with status `failed`.
pub fn latest_failure(history: &[SkillResult]) -> Option<&SkillResult> {
    history
        .iter()
        .rev()
        .find(|r| r.status == SkillStatus::Failed)
}

/// The failure family a result counts against: `failure_family_id`, else `failure_class`.
pub fn family(r: &SkillResult) -> Option<&str> {
    r.failure_family_id
        .as_deref()
        .or(r.failure_class.as_deref())
}

/// The result's class or family is one that never gets an automatic retry (rule 2).
pub fn is_no_retry(r: &SkillResult) -> bool {
    [r.failure_class.as_deref(), r.failure_family_id.as_deref()]
        .into_iter()
        .flatten()
        .any(|c| skills::NO_RETRY.contains(&c))
}

/// Failed results counted against `family` (by `failure_family_id`, never by class text).
pub fn failures_in_family(history: &[SkillResult], family_id: &str) -> u32 {
    let n = history
        .iter()
        .filter(|r| r.status == SkillStatus::Failed && family(r) == Some(family_id))
        .count();
    u32::try_from(n).unwrap_or(u32::MAX)
}

/// Results of calls to `skill`, whatever their status.
pub fn count_skill(history: &[SkillResult], skill: &str) -> usize {
    history.iter().filter(|r| r.skill.name == skill).count()
}

/// A tool outage: status `timeout`/`unknown`, or an evaluator outcome `unknown` (rule 6).
pub fn is_outage(r: &SkillResult) -> bool {
    matches!(r.status, SkillStatus::Timeout | SkillStatus::Unknown)
        || r.evaluator.outcome == "unknown"
}

/// Outages of pure-read skills so far.
pub fn read_outages(history: &[SkillResult]) -> usize {
    history
        .iter()
        .filter(|r| skills::is_pure_read(&r.skill.name) && is_outage(r))
        .count()
}

/// True when `r` is a real success of `skill`; `evaluate_insertion` counts only when seated.
pub fn succeeded(r: &SkillResult, skill: &str) -> bool {
    r.skill.name == skill
        && r.is_success()
        && (skill != skills::EVALUATE || r.evaluator.outcome == "seated")
}

/// How many stages of [`skills::STAGES`] are done: one past the furthest stage with a real
/// success in `history` (0 when none).
pub fn stages_done(history: &[SkillResult]) -> usize {
    history
        .iter()
        .filter_map(|r| {
            skills::STAGES
                .iter()
                .position(|s| succeeded(r, s))
                .map(|i| i + 1)
        })
        .max()
        .unwrap_or(0)
}

/// Where the recovery branch stands after the latest `insert_part` failure in `family`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Branch {
    /// The insert just failed: retreat next.
    Retreat,
    /// Retreated: reobserve next.
    Reobserve,
    /// Reobserved after the retreat: realign next.
    Realign,
    /// Realigned: insert next.
    Insert,
}

/// The recovery branch position, when the latest `insert_part` result failed in `family`.
///
/// Steps are recognised by their successes after that failure, in order; anything else in
/// between (an extra reobserve for a stale scene) is ignored.
pub fn branch(history: &[SkillResult], family_id: &str) -> Option<Branch> {
    let i = history
        .iter()
        .rposition(|r| r.skill.name == skills::INSERT)?;
    let failed = history.get(i)?;
    if failed.status != SkillStatus::Failed || family(failed) != Some(family_id) {
        return None;
    }
    let mut at = Branch::Retreat;
    for r in history.get(i + 1..).unwrap_or(&[]) {
        at = match at {
            Branch::Retreat if succeeded(r, skills::RETREAT) => Branch::Reobserve,
            Branch::Reobserve if succeeded(r, skills::REOBSERVE) => Branch::Realign,
            Branch::Realign if succeeded(r, skills::REALIGN) => Branch::Insert,
            other => other,
        };
    }
    Some(at)
}
