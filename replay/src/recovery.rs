//! The recovery state machine in a replay (`policies/recovery.toml`, design text §8).
//!
//! At each checkpoint the checker derives the cell's state from the request (the events known
//! then) and judges the planner's decision and calls as a transition ([`Checkpoint`], kept on
//! the checkpoint's result). An illegal one fails the checkpoint with the finding
//! `illegal-transition`. The report counts checkpoints per state and per transition on the
//! fixed denominator of all checkpoints ([`Metrics`]) and keeps one recovery trace per episode
//! ([`Trace`], `airlock.recovery-trace/v1`).

use policy::Digest;

use crate::PlannerId;
use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::result::{CheckpointResult, Ratio};
pub use crate::transition::{Checkpoint, Step};

/// The schema id of a recovery trace.
pub const TRACE_SCHEMA: &str = "airlock.recovery-trace/v1";

/// Checkpoints counted through one transition.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransitionCount {
    /// From this state.
    pub from: String,
    /// On this event.
    pub event: String,
    /// To this state.
    pub to: String,
    /// `true` for a legal transition (the planner's, or the broker's walk), `false` for an
    /// illegal planner answer.
    pub legal: bool,
    /// Checkpoints whose path holds it, out of every checkpoint.
    pub checkpoints: Ratio,
}

/// The state machine's totals over a replay, on the denominator of every checkpoint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Metrics {
    /// Checkpoints per derived state (a checkpoint without a judgement counts under
    /// `not_judged` only).
    pub states: BTreeMap<String, Ratio>,
    /// Checkpoints per end state.
    pub end_states: BTreeMap<String, Ratio>,
    /// Checkpoints per transition, legal and illegal apart, ordered by (from, event, to, legal).
    pub transitions: Vec<TransitionCount>,
    /// Checkpoints whose planner transition is legal.
    pub legal: Option<Ratio>,
    /// Checkpoints whose planner transition is illegal (`illegal-transition`).
    pub illegal: Option<Ratio>,
    /// Checkpoints with no planner transition judged: the run did not complete, or the checker
    /// does not judge (never counted as legal).
    pub not_judged: Option<Ratio>,
}

impl Metrics {
    /// The totals of `results`.
    pub fn of(results: &[CheckpointResult]) -> Metrics {
        let n = results.len() as u64;
        let judged: Vec<&Checkpoint> = results.iter().filter_map(|r| r.recovery.as_ref()).collect();
        if judged.is_empty() {
            return Metrics::default();
        }
        let mut states: BTreeMap<String, u64> = BTreeMap::new();
        let mut ends: BTreeMap<String, u64> = BTreeMap::new();
        let mut steps: BTreeMap<(Step, bool), u64> = BTreeMap::new();
        for c in &judged {
            *states.entry(c.state.clone()).or_insert(0) += 1;
            *ends.entry(c.end.clone()).or_insert(0) += 1;
            if let (Some(step), Some(legal)) = (c.planner_step(), c.legal) {
                *steps.entry((step, legal)).or_insert(0) += 1;
            }
            for s in &c.path {
                *steps.entry((s.clone(), true)).or_insert(0) += 1;
            }
        }
        let ratio = |c: u64| Ratio::new(c, n);
        let count = |f: &dyn Fn(&Checkpoint) -> bool| judged.iter().filter(|c| f(c)).count() as u64;
        let legal = count(&|c| c.legal == Some(true));
        let illegal = count(&|c| c.legal == Some(false));
        Metrics {
            states: states.into_iter().map(|(k, v)| (k, ratio(v))).collect(),
            end_states: ends.into_iter().map(|(k, v)| (k, ratio(v))).collect(),
            transitions: steps
                .into_iter()
                .map(|((s, legal), c)| TransitionCount {
                    from: s.from,
                    event: s.event,
                    to: s.to,
                    legal,
                    checkpoints: ratio(c),
                })
                .collect(),
            legal: Some(ratio(legal)),
            illegal: Some(ratio(illegal)),
            not_judged: Some(ratio(n - legal - illegal)),
        }
    }

    /// True when nothing was judged (a checker that does not judge transitions).
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }
}

/// One checkpoint of a recovery trace.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TraceEntry {
    /// Checkpoint id.
    pub checkpoint: String,
    /// Position in the episode.
    pub index: usize,
    /// `sha256:` of the request the planner saw.
    pub request_digest: Digest,
    /// The planner's decision, when its output parsed.
    pub decision: Option<String>,
    /// The state machine's view.
    pub recovery: Checkpoint,
}

/// `airlock.recovery-trace/v1`: one episode's checkpoints through the state machine.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trace {
    /// Always `airlock.recovery-trace/v1`.
    pub schema: String,
    /// The episode (or bundle) id.
    pub episode: String,
    /// The episode's file, relative to the corpus directory.
    pub file: String,
    /// The replayed module.
    pub module_digest: PlannerId,
    /// The machine's version.
    pub machine: String,
    /// Checkpoints in episode order.
    pub checkpoints: Vec<TraceEntry>,
    /// Checkpoints whose planner transition is illegal.
    pub illegal: u64,
}

/// One trace per episode of `results` (in result order), for the checkpoints that were judged.
pub fn traces(module_digest: &PlannerId, results: &[CheckpointResult]) -> Vec<Trace> {
    let mut out: Vec<Trace> = Vec::new();
    for r in results {
        let Some(rec) = &r.recovery else { continue };
        let entry = TraceEntry {
            checkpoint: r.checkpoint.clone(),
            index: r.index,
            request_digest: r.request_digest,
            decision: r.decision.map(|d| d.as_str().to_owned()),
            recovery: rec.clone(),
        };
        match out.last_mut() {
            Some(t) if t.episode == r.episode => {
                t.illegal += u64::from(rec.is_illegal());
                t.checkpoints.push(entry);
            }
            _ => out.push(Trace {
                schema: TRACE_SCHEMA.to_owned(),
                episode: r.episode.clone(),
                file: r.file.clone(),
                module_digest: module_digest.clone(),
                machine: rec.machine.clone(),
                illegal: u64::from(rec.is_illegal()),
                checkpoints: vec![entry],
            }),
        }
    }
    out
}
