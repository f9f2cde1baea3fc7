//! The ladder of evidence a promotion climbs (the design text's "replay → offline
//! counterexamples → simulation → shadow mode → human-reviewed bounded trial"), one closed set.
//!
//! Here `replay` holds the held-out and counterexample replays and the other automated gates
//! (the receipts of [`crate::Gate::POST_INTAKE`]); `shadow` is a passing `shadow` receipt
//! (`airlock shadow`: the candidate beside the promoted version over the cell's request log).
//! `simulation` and `bounded-trial` are named but never measured by this airlock: they are
//! always `not_measured` and a promotion to them is refused. A promotion to a stage needs a
//! passing record of that stage and of every earlier stage this airlock measures, and an
//! approval that names the stage; the registry entry records what each stage showed, with its
//! denominators, and a stage that was not measured is recorded as such, never as passed.

use std::collections::BTreeMap;

use policy::Digest;
use serde::{Deserialize, Serialize};

use crate::attest::{self, StoredReceipt};
use crate::facts::{PropertyFacts, ReplayFacts, ShadowFacts};
use crate::receipt::Verdict;
use crate::refusal::Refusal;
use crate::store::{CandidateEntry, Store};
use crate::{Gate, PromotionError};

/// One stage of evidence.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Stage {
    /// Held-out and counterexample replay and the other automated gates. The default: an
    /// approval written before stages existed is an approval of `replay`.
    #[default]
    Replay,
    /// A simulator run (not measured by this airlock).
    Simulation,
    /// Shadow mode over the cell's request log.
    Shadow,
    /// A human-reviewed bounded trial on the cell (not measured by this airlock).
    BoundedTrial,
}

impl Stage {
    /// The ladder, in order.
    pub const ALL: [Stage; 4] = [
        Stage::Replay,
        Stage::Simulation,
        Stage::Shadow,
        Stage::BoundedTrial,
    ];

    /// The stable name.
    pub const fn name(self) -> &'static str {
        match self {
            Stage::Replay => "replay",
            Stage::Simulation => "simulation",
            Stage::Shadow => "shadow",
            Stage::BoundedTrial => "bounded-trial",
        }
    }

    /// What evidence the stage is.
    pub const fn description(self) -> &'static str {
        match self {
            Stage::Replay => {
                "held-out and counterexample replay, property tests, resources, determinism and the baseline comparison all pass"
            }
            Stage::Simulation => "a simulator run of the candidate (not measured by this airlock)",
            Stage::Shadow => {
                "a passing `shadow` receipt: beside the promoted version over the cell's request log, nothing sent"
            }
            Stage::BoundedTrial => {
                "a human-reviewed bounded trial on the cell (not measured by this airlock)"
            }
        }
    }

    /// Whether this airlock can measure the stage at all.
    pub const fn measured_here(self) -> bool {
        matches!(self, Stage::Replay | Stage::Shadow)
    }

    /// The stage named `name`.
    pub fn parse(name: &str) -> Option<Stage> {
        Stage::ALL.into_iter().find(|s| s.name() == name)
    }

    /// `replay, simulation, shadow, bounded-trial`.
    pub fn names() -> String {
        Stage::ALL.map(Stage::name).join(", ")
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What a stage showed, one closed set: the `status` of a [`StageRecord`] (written as
/// `passed`, `failed` or `not_measured`; any other value in a stored registry entry does not
/// deserialize).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StageStatus {
    /// Every receipt the stage rests on passed.
    Passed,
    /// A receipt the stage rests on did not pass.
    Failed,
    /// The stage has no evidence: a receipt is missing, or this airlock never measures it.
    NotMeasured,
}

impl StageStatus {
    /// Every status.
    pub const ALL: [StageStatus; 3] = [
        StageStatus::Passed,
        StageStatus::Failed,
        StageStatus::NotMeasured,
    ];

    /// The stable name (its serialized form).
    pub const fn as_str(self) -> &'static str {
        match self {
            StageStatus::Passed => "passed",
            StageStatus::Failed => "failed",
            StageStatus::NotMeasured => "not_measured",
        }
    }
}

impl std::fmt::Display for StageStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}

/// What one stage showed for a candidate.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageRecord {
    /// The stage.
    pub stage: Stage,
    /// `passed`, `failed` or `not_measured`.
    pub status: StageStatus,
    /// Its denominators and counts (checkpoints, episodes, requests, …).
    pub denominators: BTreeMap<String, u64>,
    /// Digests of the receipt blobs it rests on.
    pub receipts: Vec<Digest>,
    /// Why it is not `passed`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// The evidence a promotion rests on: the stage reached and what every stage showed.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Evidence {
    /// The stage the promotion is to (the approval's).
    pub stage: Stage,
    /// Every stage of the ladder, in order.
    pub stages: Vec<StageRecord>,
}

/// The typed facts of a receipt (a malformed fact is absent: no denominator).
fn facts_of<T: serde::de::DeserializeOwned + Default>(r: &StoredReceipt) -> T {
    crate::facts::decode::<T>(&r.receipt.facts).facts
}

fn record(stage: Stage, status: StageStatus, reason: Option<String>) -> StageRecord {
    StageRecord {
        stage,
        status,
        denominators: BTreeMap::new(),
        receipts: Vec::new(),
        reason,
    }
}

/// What every stage shows for candidate `c` now.
pub fn ladder(store: &Store, c: &CandidateEntry) -> Result<Vec<StageRecord>, PromotionError> {
    let receipts = attest::stored_receipts(store, &c.manifest_digest)?;
    let latest = |g: Gate| {
        receipts
            .iter()
            .rev()
            .find(|r| r.receipt.gate.name == g.name())
    };
    Ok(Stage::ALL
        .into_iter()
        .map(|stage| match stage {
            Stage::Replay => {
                let mut rec = record(stage, StageStatus::Passed, None);
                for g in Gate::POST_INTAKE {
                    match latest(g) {
                        None => {
                            rec.status = StageStatus::NotMeasured;
                            rec.reason.get_or_insert(format!("no `{g}` receipt"));
                        }
                        Some(r) => {
                            rec.receipts.push(r.blob);
                            if r.receipt.verdict != Verdict::Pass
                                && rec.status == StageStatus::Passed
                            {
                                rec.status = StageStatus::Failed;
                                rec.reason =
                                    Some(format!("`{g}` is `{}`", r.receipt.verdict.as_str()));
                            }
                        }
                    }
                }
                for (g, prefix) in [
                    (Gate::HeldOutReplay, "held_out"),
                    (Gate::CounterexampleReplay, "counterexample"),
                ] {
                    let Some(f) = latest(g).map(facts_of::<ReplayFacts>) else {
                        continue;
                    };
                    for (key, n) in [
                        ("episodes", f.episodes),
                        ("checkpoints", f.checkpoints),
                        ("passed", f.passed),
                    ] {
                        if let Some(n) = n {
                            rec.denominators.insert(format!("{prefix}_{key}"), n);
                        }
                    }
                }
                if let Some(n) = latest(Gate::PropertyTests)
                    .map(facts_of::<PropertyFacts>)
                    .and_then(|f| f.runs)
                {
                    rec.denominators.insert("property_runs".to_owned(), n);
                }
                rec
            }
            Stage::Shadow => match latest(Gate::Shadow) {
                None => record(
                    stage,
                    StageStatus::NotMeasured,
                    Some("no `shadow` receipt: run `airlock shadow` on the candidate".to_owned()),
                ),
                Some(r) => {
                    let mut rec = if r.receipt.verdict == Verdict::Pass {
                        record(stage, StageStatus::Passed, None)
                    } else {
                        record(
                            stage,
                            StageStatus::Failed,
                            Some(format!(
                                "the `shadow` receipt is `{}`{}",
                                r.receipt.verdict.as_str(),
                                r.receipt
                                    .findings
                                    .first()
                                    .map(|f| format!(" ({}: {})", f.code, f.message))
                                    .unwrap_or_default()
                            )),
                        )
                    };
                    rec.receipts.push(r.blob);
                    let f = facts_of::<ShadowFacts>(r);
                    for (key, n) in [
                        ("requests", f.requests),
                        ("same", f.same),
                        ("decision_differences", f.decision_differences),
                        ("call_differences", f.call_differences),
                        ("candidate_more_cautious", f.candidate_more_cautious),
                        ("candidate_rejected_alone", f.candidate_rejected_alone),
                        (
                            "shadow_hardware_command_count",
                            f.shadow_hardware_command_count,
                        ),
                    ] {
                        if let Some(n) = n {
                            rec.denominators.insert(key.to_owned(), n);
                        }
                    }
                    rec
                }
            },
            Stage::Simulation | Stage::BoundedTrial => record(
                stage,
                StageStatus::NotMeasured,
                Some("this airlock does not measure this stage".to_owned()),
            ),
        })
        .collect())
}

/// The evidence for promoting `c` to `stage`, or the refusal: the stage must be one this
/// airlock measures, and it and every earlier measured stage must have passed.
pub fn evidence_for(
    store: &Store,
    c: &CandidateEntry,
    stage: Stage,
) -> Result<Result<Evidence, Refusal>, PromotionError> {
    if !stage.measured_here() {
        return Ok(Err(Refusal::new(
            "stage-not-measured",
            format!(
                "stage `{stage}` is never measured by this airlock: a promotion to it cannot rest on evidence"
            ),
        )));
    }
    let stages = ladder(store, c)?;
    if let Some(missing) = stages
        .iter()
        .filter(|r| r.stage <= stage && r.stage.measured_here())
        .find(|r| r.status != StageStatus::Passed)
    {
        return Ok(Err(Refusal::new(
            "stage-evidence-missing",
            format!(
                "stage `{stage}` needs stage `{}` passed; it is `{}`{}",
                missing.stage,
                missing.status,
                missing
                    .reason
                    .as_deref()
                    .map(|r| format!(": {r}"))
                    .unwrap_or_default()
            ),
        )));
    }
    Ok(Ok(Evidence { stage, stages }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ladder_is_the_design_texts_order_and_two_stages_are_measured() {
        assert_eq!(Stage::names(), "replay, simulation, shadow, bounded-trial");
        for s in Stage::ALL {
            assert_eq!(Stage::parse(s.name()), Some(s));
            let json = serde_json::to_value(s).unwrap();
            assert_eq!(json, s.name());
        }
        assert!(Stage::Replay < Stage::Simulation && Stage::Simulation < Stage::Shadow);
        let measured: Vec<Stage> = Stage::ALL
            .into_iter()
            .filter(|s| s.measured_here())
            .collect();
        assert_eq!(measured, [Stage::Replay, Stage::Shadow]);
        assert_eq!(Stage::default(), Stage::Replay);
        assert_eq!(Stage::parse("trial"), None);
    }

    #[test]
    fn a_stage_status_is_written_by_its_name_and_an_unknown_one_does_not_read() {
        for s in StageStatus::ALL {
            assert_eq!(serde_json::to_value(s).unwrap(), s.as_str());
            assert_eq!(s.to_string(), s.as_str());
        }
        let rec = StageRecord {
            stage: Stage::Simulation,
            status: StageStatus::NotMeasured,
            denominators: BTreeMap::new(),
            receipts: Vec::new(),
            reason: None,
        };
        let json = serde_json::to_string(&rec).unwrap();
        assert_eq!(
            json,
            r#"{"stage":"simulation","status":"not_measured","denominators":{},"receipts":[]}"#
        );
        assert_eq!(serde_json::from_str::<StageRecord>(&json).unwrap(), rec);
        let err = serde_json::from_str::<StageRecord>(&json.replace("not_measured", "skipped"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown variant `skipped`"), "{err}");
        assert!(err.contains("not_measured"), "{err}");
        assert_eq!(format!("[{:<7}]", StageStatus::Failed), "[failed ]");
    }
}
