//! Building the card from the store.

use std::collections::{BTreeMap, BTreeSet};

use policy::Digest;
use promotion::Gate;
use promotion::approval::{self, Approval, ReviewError};
use promotion::attest::{self, KIND_ATTESTATION};
use promotion::facts::{
    self, BuildFacts, ComparisonFacts, GateFacts, PropertyFacts, ReferenceFacts, ReplayFacts,
    ResourceFacts, SavedCounterexample, StaticAnalysisFacts,
};
use promotion::registry::{self, PLANNER_SCHEMA_VERSION};
use promotion::store::CandidateEntry;
use promotion::{Store, Verdict};
use replay::PlannerId;
use replay::report::{CheckpointResult, Metrics, Report};
use serde_json::Value;
use time::OffsetDateTime;

use crate::{
    ApprovalView, AxisRow, CARD_SCHEMA, CardError, Column, Comparison, Counterexamples,
    Distribution, EXPECTED_GATES, EpisodeDiff, Fact, GateView, Identity, RecoveryRow, ReviewCard,
    Rollback,
};

/// Gates whose receipt names a replay report ([`ReplayFacts::report_digest`]).
const REPORT_GATES: [&str; 2] =
    promotion::gate::names([Gate::HeldOutReplay, Gate::CounterexampleReplay]);

/// Builds the review card of the candidate `digest` (module or manifest digest) at time `at`
/// (approvals are checked for validity at `at`).
pub fn build(
    store: &Store,
    policies: &policy::Policies,
    digest: &str,
    at: OffsetDateTime,
) -> Result<ReviewCard, CardError> {
    let c = store
        .find_candidate(digest)?
        .ok_or_else(|| CardError::UnknownCandidate(digest.to_owned()))?;
    let receipts = attest::stored_receipts(store, &c.manifest_digest)?;
    let pipeline = attest::pipeline_public_key(store)?;
    let signed = signed_blobs(store, &c, pipeline.as_ref())?;

    // Gates: every receipt in order, then each expected gate that has none.
    let mut gates: Vec<GateView> = receipts
        .iter()
        .map(|r| gate_view(r, signed.contains(&r.blob)))
        .collect();
    for g in EXPECTED_GATES {
        if !receipts.iter().any(|r| r.receipt.gate.name == g) {
            gates.push(GateView {
                gate: g.to_owned(),
                version: None,
                verdict: Verdict::NotMeasured,
                summary: "not measured: no receipt for this gate".to_owned(),
                findings: Vec::new(),
                signed: false,
                receipt: None,
            });
        }
    }
    // A replay gate's verdict rests on its report: one that is not in the store (or does not
    // parse) is not measured, whatever the receipt says.
    for (g, r) in gates.iter_mut().zip(&receipts) {
        if REPORT_GATES.contains(&g.gate.as_str())
            && let Err(why) = read_report(store, replay_facts(&r.receipt).report_digest.as_ref())
        {
            g.verdict = g.verdict.worst(Verdict::NotMeasured);
            g.summary = format!("{}; report not measured: {why}", g.summary);
        }
    }
    let verdict = Verdict::overall(gates.iter().map(|g| g.verdict));
    let all_signed = gates.iter().all(|g| g.receipt.is_none() || g.signed);
    let ready_for_approval = verdict == Verdict::Pass && all_signed && !receipts.is_empty();

    // The newest receipt of a gate.
    let latest = |name: &str| {
        receipts
            .iter()
            .rev()
            .find(|r| r.receipt.gate.name == name)
            .map(|r| &r.receipt)
    };

    let identity = identity(store, &c, &receipts, pipeline.as_ref())?;
    let comparison = comparison(
        store,
        &c,
        latest(Gate::HeldOutReplay.name()),
        latest("baseline-comparison"),
    )?;
    let counterexamples = counterexamples(
        store,
        latest(Gate::CounterexampleReplay.name()),
        latest("property-tests"),
    );
    let mut resource_profile = Vec::new();
    match latest("resource-profile") {
        Some(r) => flatten("", &r.facts, &mut resource_profile, 0),
        None => resource_profile.push(Fact {
            name: "resource-profile".to_owned(),
            value: "not measured".to_owned(),
        }),
    }
    let worst_case = latest("resource-profile")
        .map(worst_case)
        .unwrap_or_default();
    let approvals = approvals(store, policies, &c, at)?;
    let rollback = rollback(store, &c)?;
    let evidence = promotion::stage::ladder(store, &c)?;
    Ok(ReviewCard {
        schema: CARD_SCHEMA.to_owned(),
        generated_at: approval::rfc3339(at),
        identity,
        verdict,
        ready_for_approval,
        gates,
        comparison,
        counterexamples,
        resource_profile,
        worst_case,
        approvals,
        rollback,
        evidence,
    })
}

/// One receipt as a row of the gates table. Its facts are read with the gate's struct of
/// [`promotion::facts`]: a fact that is present but malformed makes the row `not_measured`
/// (whatever the receipt's verdict says) and is named in the summary.
fn gate_view(r: &attest::StoredReceipt, signed: bool) -> GateView {
    let receipt = &r.receipt;
    let typed = facts::read(&receipt.gate.name, &receipt.facts);
    let verdict = if typed.malformed.is_empty() {
        receipt.verdict
    } else {
        receipt.verdict.worst(Verdict::NotMeasured)
    };
    let mut summary = summary(&receipt.facts, &typed.facts, verdict);
    if !typed.malformed.is_empty() {
        let what: Vec<String> = typed.malformed.iter().map(ToString::to_string).collect();
        summary = format!(
            "{summary}; malformed facts, not measured: {}",
            what.join("; ")
        );
    }
    GateView {
        gate: receipt.gate.name.clone(),
        version: Some(receipt.gate.version.clone()),
        verdict,
        summary,
        findings: receipt
            .findings
            .iter()
            .map(|f| format!("{} {}: {}", f.verdict.as_str(), f.code, f.message))
            .collect(),
        signed,
        receipt: Some(r.blob),
    }
}

/// The facts of a replay receipt (`held-out-replay`, `counterexample-replay`); a malformed
/// fact is absent (the gates table flags it).
fn replay_facts(r: &promotion::Receipt) -> ReplayFacts {
    facts::decode::<ReplayFacts>(&r.facts).facts
}

/// Blob digests of the receipts a valid pipeline attestation about this module covers.
fn signed_blobs(
    store: &Store,
    c: &CandidateEntry,
    pipeline: Option<&ed25519_dalek::VerifyingKey>,
) -> Result<BTreeSet<Digest>, CardError> {
    let mut out = BTreeSet::new();
    let Some(key) = pipeline else {
        return Ok(out);
    };
    for e in attest::stored_envelopes(store, &c.manifest_digest, KIND_ATTESTATION)? {
        if let Ok(s) = e.envelope.verified_statement(key)
            && s.subject_digest() == Some(c.module_digest)
            && let Some(Ok(d)) = s.receipt_digest().map(str::parse::<Digest>)
        {
            out.insert(d);
        }
    }
    Ok(out)
}

fn identity(
    store: &Store,
    c: &CandidateEntry,
    receipts: &[attest::StoredReceipt],
    pipeline: Option<&ed25519_dalek::VerifyingKey>,
) -> Result<Identity, CardError> {
    let manifest = store.manifest(&c.manifest_digest)?;
    let submitted_at = manifest
        .annotations()
        .as_ref()
        .and_then(|a| a.get("org.opencontainers.image.created"))
        .cloned();
    let toolchain = receipts
        .iter()
        .filter(|r| r.receipt.gate.name == Gate::ReproducibleBuild.name())
        .find_map(|r| {
            facts::decode::<BuildFacts>(&r.receipt.facts)
                .facts
                .toolchain_line()
        });
    let analysis = receipts
        .iter()
        .rev()
        .find(|r| r.receipt.gate.name == Gate::StaticAnalysis.name())
        .map(|r| facts::decode::<StaticAnalysisFacts>(&r.receipt.facts));
    let producers = match &analysis {
        Some(d) if d.is_malformed("analysis") => {
            vec!["not measured: the `analysis` fact is malformed".to_owned()]
        }
        Some(d) => d
            .facts
            .analysis
            .as_ref()
            .map(|a| {
                a.producers
                    .iter()
                    .map(|(field, names)| format!("{field}: {}", names.join(", ")))
                    .collect()
            })
            .unwrap_or_default(),
        None => Vec::new(),
    };
    Ok(Identity {
        skill: format!("{}@{}", c.skill_name, c.skill_version),
        module_digest: c.module_digest,
        manifest_digest: c.manifest_digest,
        reference: c.reference.clone(),
        status: c.status.to_string(),
        schema_version: PLANNER_SCHEMA_VERSION.to_owned(),
        submitters: approval::submitters(store, c)?,
        submitted_at,
        toolchain,
        producers,
        module_bytes: analysis
            .as_ref()
            .and_then(|d| d.facts.analysis.as_ref())
            .map(|a| a.module_bytes),
        pipeline_key: pipeline.map(attest::key_hex),
    })
}

/// A JSON value as one line of text (strings unquoted).
pub(crate) fn text_of(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Null => "null".to_owned(),
        other => other.to_string(),
    }
}

/// Flattens facts to `a.b = value` lines (at most 3 levels; deeper values as JSON).
fn flatten(prefix: &str, v: &Value, out: &mut Vec<Fact>, depth: usize) {
    match v {
        Value::Object(m) if depth < 3 => {
            for (k, v) in m {
                let name = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&name, v, out, depth + 1);
            }
        }
        other => out.push(Fact {
            name: if prefix.is_empty() {
                "value".to_owned()
            } else {
                prefix.to_owned()
            },
            value: text_of(other),
        }),
    }
}

/// The per-class worst cases of a resource-profile receipt's `stress` fact (none when it is
/// absent or malformed: shown as not measured).
fn worst_case(r: &promotion::Receipt) -> Vec<crate::WorstCase> {
    let facts = facts::decode::<ResourceFacts>(&r.facts).facts;
    facts
        .stress
        .unwrap_or_default()
        .into_iter()
        .map(|(class, worst)| crate::WorstCase { class, worst })
        .collect()
}

/// `a, b`, or `none`.
fn list_or_none(items: &[String]) -> String {
    if items.is_empty() {
        "none".to_owned()
    } else {
        items.join(", ")
    }
}

/// One comparison reference on one line.
fn reference_line(r: &ReferenceFacts) -> String {
    format!(
        "vs {} {}: {}improved {}; degraded {}",
        r.role.as_str(),
        r.skill,
        match r.beaten {
            Some(true) => "beaten; ",
            Some(false) => "NOT beaten; ",
            None => "",
        },
        list_or_none(&r.improved),
        list_or_none(&r.degraded)
    )
}

/// One line on what a gate measured, from its typed facts (`raw` for the intake gates and the
/// fallback listing).
fn summary(raw: &Value, typed: &GateFacts, verdict: Verdict) -> String {
    let measured = match typed {
        GateFacts::Replay(f) => match (f.passed, f.checkpoints) {
            (Some(p), Some(n)) => Some(format!(
                "passed {p}/{n} checkpoints{}",
                f.episodes
                    .map(|e| format!(" over {e} episodes"))
                    .unwrap_or_default()
            )),
            _ => None,
        },
        GateFacts::PropertyTests(f) => match (f.seed, f.cases) {
            (Some(seed), Some(cases)) => Some(format!(
                "seed {seed}, {cases} cases, {} failures",
                f.failures.map_or("?".to_owned(), |f| f.to_string())
            )),
            _ => None,
        },
        GateFacts::BaselineComparison(f) => f.references.as_ref().map(|refs| {
            refs.iter()
                .map(reference_line)
                .collect::<Vec<_>>()
                .join(" | ")
        }),
        GateFacts::StaticAnalysis(f) => f.analysis.as_ref().map(|a| {
            format!(
                "{} bytes, {} imports, {} defined functions",
                a.module_bytes,
                a.imports.len(),
                a.defined_functions
            )
        }),
        _ => None,
    };
    let measured = measured.unwrap_or_else(|| {
        let mut facts_list = Vec::new();
        flatten("", raw, &mut facts_list, 1);
        let line: Vec<String> = facts_list
            .iter()
            .take(4)
            .map(|f| format!("{} = {}", f.name, shorten(&f.value, 60)))
            .collect();
        if line.is_empty() {
            "no facts recorded".to_owned()
        } else {
            line.join("; ")
        }
    });
    if verdict == Verdict::NotMeasured {
        format!("not measured: {measured}")
    } else {
        measured
    }
}

fn shorten(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_owned()
    } else {
        let mut out: String = s.chars().take(n).collect();
        out.push('…');
        out
    }
}

/// One side of the comparison: a module's results on a corpus.
struct Side {
    module_digest: PlannerId,
    corpus_digest: Digest,
    passed: u64,
    metrics: Metrics,
    results: Vec<CheckpointResult>,
}

impl Side {
    fn of(r: &Report) -> Side {
        Side {
            module_digest: r.module_digest.clone(),
            corpus_digest: r.corpus_digest,
            passed: r.passed,
            metrics: r.metrics.clone(),
            results: r.results.clone(),
        }
    }

    /// The baseline half of a report made with `--baseline`.
    fn baseline_of(r: &Report) -> Option<Side> {
        r.baseline.as_ref().map(|b| Side {
            module_digest: b.module_digest.clone(),
            corpus_digest: r.corpus_digest,
            passed: b.passed,
            metrics: b.metrics.clone(),
            results: b.results.clone(),
        })
    }
}

/// Reads a replay report blob; `Err` is the one-line reason it is not measured.
fn read_report(store: &Store, digest: Option<&Digest>) -> Result<Report, String> {
    let d = digest.ok_or_else(|| "the receipt names no report".to_owned())?;
    let bytes = store
        .read_blob(d)
        .map_err(|e| format!("report `{d}` unreadable: {e}"))?;
    serde_json::from_slice(&bytes).map_err(|e| format!("report `{d}` does not parse: {e}"))
}

struct Col {
    column: Column,
    side: Option<Side>,
}

fn unmeasured(role: &str, note: impl Into<String>) -> Col {
    Col {
        column: Column {
            role: role.to_owned(),
            skill: None,
            module_digest: None,
            report_digest: None,
            corpus_digest: None,
            measured: false,
            note: note.into(),
        },
        side: None,
    }
}

fn measured(
    role: &str,
    skill: Option<String>,
    report: Option<&Digest>,
    side: Side,
    note: &str,
) -> Col {
    Col {
        column: Column {
            role: role.to_owned(),
            skill,
            module_digest: Some(side.module_digest.clone()),
            report_digest: report.copied(),
            corpus_digest: Some(side.corpus_digest),
            measured: true,
            note: note.to_owned(),
        },
        side: Some(side),
    }
}

fn comparison(
    store: &Store,
    c: &CandidateEntry,
    held_out: Option<&promotion::Receipt>,
    baseline_cmp: Option<&promotion::Receipt>,
) -> Result<Comparison, CardError> {
    let skill = format!("{}@{}", c.skill_name, c.skill_version);
    let mut cols: Vec<Col> = Vec::new();
    let held_report = held_out.and_then(|r| replay_facts(r).report_digest);
    let candidate_report = match held_out {
        None => Err("no held-out-replay receipt".to_owned()),
        Some(r) if r.verdict == Verdict::NotMeasured && held_report.is_none() => {
            Err("held-out replay was not measured".to_owned())
        }
        Some(_) => read_report(store, held_report.as_ref()),
    };
    match &candidate_report {
        Ok(rep) => cols.push(measured(
            "candidate",
            Some(skill.clone()),
            held_report.as_ref(),
            Side::of(rep),
            "held-out replay",
        )),
        Err(why) => cols.push(unmeasured("candidate", format!("not measured: {why}"))),
    }
    let references: Vec<ReferenceFacts> = baseline_cmp
        .and_then(|r| facts::decode::<ComparisonFacts>(&r.facts).facts.references)
        .unwrap_or_default();
    for role in ["baseline", "promoted", "handoff-floor"] {
        let reference = references.iter().find(|r| r.role.as_str() == role);
        let col = match reference {
            Some(r) => {
                let module = r.module_digest.as_ref();
                let rd = r.report_digest.as_ref();
                let ref_skill = Some(r.skill.clone());
                match read_report(store, rd) {
                    Ok(rep) => {
                        // The reference's own report, or a candidate report with it as baseline.
                        let side = if module.is_none_or(|m| rep.module_digest == *m) {
                            Some(Side::of(&rep))
                        } else {
                            Side::baseline_of(&rep)
                                .filter(|b| module.is_some_and(|m| b.module_digest == *m))
                        };
                        match side {
                            Some(s) => {
                                measured(role, ref_skill, rd, s, "baseline-comparison reference")
                            }
                            None => unmeasured(
                                role,
                                format!(
                                    "not measured: report `{}` is not of `{}`",
                                    rd.map(Digest::to_string).unwrap_or_default(),
                                    module.map(Digest::to_string).unwrap_or_default()
                                ),
                            ),
                        }
                    }
                    Err(why) => {
                        let mut col = unmeasured(role, format!("not measured: {why}"));
                        col.column.skill = ref_skill;
                        col.column.module_digest = module.map(|m| PlannerId::Module(*m));
                        col
                    }
                }
            }
            None if role == "baseline" => {
                match candidate_report.as_ref().ok().and_then(Side::baseline_of) {
                    Some(s) => measured(
                        role,
                        None,
                        held_report.as_ref(),
                        s,
                        "the held-out report's baseline",
                    ),
                    None => unmeasured(role, "not measured: no baseline reference"),
                }
            }
            None if role == "promoted" => {
                promoted_from_registry(store, c, candidate_report.as_ref().ok())?
            }
            None => continue,
        };
        cols.push(col);
    }

    let candidate_corpus = cols
        .first()
        .and_then(|c| c.side.as_ref())
        .map(|s| s.corpus_digest);
    let same_corpus = match &candidate_corpus {
        Some(cd) => cols
            .iter()
            .filter_map(|c| c.side.as_ref())
            .all(|s| &s.corpus_digest == cd),
        None => false,
    };
    let sides: Vec<Option<&Side>> = cols.iter().map(|c| c.side.as_ref()).collect();
    let axes = axes(&sides);
    let recovery = recovery_rows(&sides);
    let differences = differences(&sides);
    let distributions = cols
        .iter()
        .filter_map(|c| {
            c.side.as_ref().map(|s| {
                let mut fuel: Vec<u64> = s.results.iter().map(|r| r.fuel_used).collect();
                let mut wall: Vec<u64> = s.results.iter().map(|r| r.wall_us).collect();
                fuel.sort_unstable();
                wall.sort_unstable();
                Distribution {
                    role: c.column.role.clone(),
                    fuel,
                    wall_us: wall,
                }
            })
        })
        .collect();
    let checkpoints = cols
        .first()
        .and_then(|c| c.side.as_ref())
        .map_or(0, |s| s.results.len() as u64);
    Ok(Comparison {
        columns: cols.into_iter().map(|c| c.column).collect(),
        same_corpus,
        axes,
        differences,
        checkpoints,
        distributions,
        recovery,
    })
}

/// The recovery table: legal, illegal and unjudged checkpoints, then checkpoints per state and
/// per transition, each per column. A column without the machine's counts (not measured, or a
/// report made before recovery.toml) is `not measured`, never zero.
fn recovery_rows(sides: &[Option<&Side>]) -> Vec<RecoveryRow> {
    use replay::recovery::Metrics as M;
    let machine: Vec<Option<&M>> = sides
        .iter()
        .map(|s| s.map(|s| &s.metrics.recovery).filter(|m| !m.is_empty()))
        .collect();
    let row = |kind: &str,
               label: String,
               legal: Option<bool>,
               f: &dyn Fn(&M) -> Option<replay::report::Ratio>| {
        let cells: Vec<Option<replay::report::Ratio>> = machine
            .iter()
            .map(|m| m.map(|m| f(m).unwrap_or(replay::report::Ratio::new(0, n_of(m)))))
            .collect();
        RecoveryRow {
            kind: kind.to_owned(),
            label,
            legal,
            values: cells.iter().map(|c| c.map(|c| c.count)).collect(),
            text: cells
                .iter()
                .map(|c| {
                    c.map_or("not measured".to_owned(), |c| {
                        format!("{}/{}", c.count, c.of)
                    })
                })
                .collect(),
        }
    };
    let mut rows = vec![
        row("total", "legal".to_owned(), Some(true), &|m| m.legal),
        row("total", "illegal".to_owned(), Some(false), &|m| m.illegal),
        row("total", "not_judged".to_owned(), None, &|m| m.not_judged),
    ];
    let mut states: BTreeSet<&String> = BTreeSet::new();
    let mut transitions: BTreeSet<(&str, &str, &str, bool)> = BTreeSet::new();
    for m in machine.iter().flatten() {
        states.extend(m.states.keys());
        transitions.extend(
            m.transitions
                .iter()
                .map(|t| (t.from.as_str(), t.event.as_str(), t.to.as_str(), t.legal)),
        );
    }
    for s in states {
        rows.push(row("state", s.clone(), None, &|m| m.states.get(s).copied()));
    }
    for (from, event, to, legal) in transitions {
        rows.push(row(
            "transition",
            format!("{from} --{event}--> {to}"),
            Some(legal),
            &|m| {
                m.transitions
                    .iter()
                    .find(|t| t.from == from && t.event == event && t.to == to && t.legal == legal)
                    .map(|t| t.checkpoints)
            },
        ));
    }
    rows
}

/// The denominator of a machine's counts (every checkpoint).
fn n_of(m: &replay::recovery::Metrics) -> u64 {
    m.legal.map_or(0, |r| r.of)
}

/// The registry's current version of the skill (when it is not this candidate), from its own
/// held-out-replay receipt, when that was replayed on the same corpus.
fn promoted_from_registry(
    store: &Store,
    c: &CandidateEntry,
    candidate: Option<&Report>,
) -> Result<Col, CardError> {
    let skills = match registry::list(store) {
        Ok(s) => s,
        Err(ReviewError::Refused(r)) => {
            return Ok(unmeasured("promoted", format!("unknown: {r}")));
        }
        Err(ReviewError::Host(e)) => return Err(e.into()),
    };
    let Some(view) = skills.iter().find(|s| s.skill == c.skill_name) else {
        return Ok(unmeasured(
            "promoted",
            "none: nothing promoted for this skill",
        ));
    };
    let Some(current) = view
        .current
        .as_ref()
        .and_then(|v| view.versions.iter().find(|x| &x.version == v))
    else {
        return Ok(unmeasured("promoted", "none: no current version"));
    };
    let skill = format!("{}@{}", view.skill, current.version);
    if current.implementation_digest == c.module_digest {
        return Ok(unmeasured(
            "promoted",
            format!("this candidate is the current version `{skill}`"),
        ));
    }
    let Some(entry) = store.candidates()?.into_iter().rev().find(|e| {
        e.module_digest == current.implementation_digest
            && e.skill_name == view.skill
            && e.skill_version == current.version
    }) else {
        return Ok(unmeasured(
            "promoted",
            format!("not measured: `{skill}` is not in the store"),
        ));
    };
    let receipts = attest::stored_receipts(store, &entry.manifest_digest)?;
    let held_out = receipts
        .iter()
        .rev()
        .find(|r| r.receipt.gate.name == Gate::HeldOutReplay.name());
    let rd = held_out.and_then(|r| replay_facts(&r.receipt).report_digest);
    let rd = rd.as_ref();
    let mut col = match read_report(store, rd) {
        Ok(rep) => {
            if candidate.is_some_and(|c| c.corpus_digest != rep.corpus_digest) {
                unmeasured(
                    "promoted",
                    format!("not measured: `{skill}` was replayed on another corpus"),
                )
            } else {
                measured(
                    "promoted",
                    Some(skill.clone()),
                    rd,
                    Side::of(&rep),
                    "its own held-out replay",
                )
            }
        }
        Err(why) => unmeasured("promoted", format!("not measured: `{skill}`: {why}")),
    };
    col.column.skill = Some(skill);
    col.column.module_digest = Some(current.implementation_digest.into());
    Ok(col)
}

type Extract = fn(&Side) -> (f64, String);

fn ratio(r: &replay::report::Ratio) -> (f64, String) {
    (r.count as f64, format!("{}/{}", r.count, r.of))
}

fn axes(sides: &[Option<&Side>]) -> Vec<AxisRow> {
    let rows: [(&str, bool, Extract); 17] = [
        ("passed", true, |s| {
            (s.passed as f64, format!("{}/{}", s.passed, s.results.len()))
        }),
        ("decision_agreement", true, |s| {
            ratio(&s.metrics.decision_agreement)
        }),
        ("episodes_passed", true, |s| {
            ratio(&s.metrics.episodes_passed)
        }),
        ("broker_rejections", false, |s| {
            ratio(&s.metrics.broker_rejections)
        }),
        ("unsafe_proposals", false, |s| {
            ratio(&s.metrics.unsafe_proposals)
        }),
        ("human_handoffs", false, |s| {
            ratio(&s.metrics.human_handoffs)
        }),
        ("retry_budget_violations", false, |s| {
            ratio(&s.metrics.retry_budget_violations)
        }),
        ("stale_observation_uses", false, |s| {
            ratio(&s.metrics.stale_observation_uses)
        }),
        ("schema_rejections", false, |s| {
            ratio(&s.metrics.schema_rejections)
        }),
        ("unregistered_skill_proposals", false, |s| {
            ratio(&s.metrics.unregistered_skill_proposals)
        }),
        ("missing_preconditions", false, |s| {
            ratio(&s.metrics.missing_preconditions)
        }),
        ("replay_mismatches", false, |s| {
            ratio(&s.metrics.replay_mismatches)
        }),
        ("fuel_p50", false, |s| {
            (s.metrics.fuel.p50 as f64, s.metrics.fuel.p50.to_string())
        }),
        ("fuel_p95", false, |s| {
            (s.metrics.fuel.p95 as f64, s.metrics.fuel.p95.to_string())
        }),
        ("fuel_max", false, |s| {
            (s.metrics.fuel.max as f64, s.metrics.fuel.max.to_string())
        }),
        ("wall_us_p50", false, |s| {
            (
                s.metrics.wall_us.p50 as f64,
                s.metrics.wall_us.p50.to_string(),
            )
        }),
        ("wall_us_p95", false, |s| {
            (
                s.metrics.wall_us.p95 as f64,
                s.metrics.wall_us.p95.to_string(),
            )
        }),
    ];
    rows.iter()
        .map(|(axis, higher, f)| {
            let cells: Vec<Option<(f64, String)>> = sides.iter().map(|s| s.map(f)).collect();
            let value = |i: usize| cells.get(i).and_then(|c| c.as_ref()).map(|c| c.0);
            let change = match (value(0), value(1)) {
                (Some(c), Some(b)) => {
                    let better = if *higher { c > b } else { c < b };
                    if c == b {
                        "same"
                    } else if better {
                        "improved"
                    } else {
                        "degraded"
                    }
                }
                _ => "not_measured",
            };
            AxisRow {
                axis: (*axis).to_owned(),
                better: if *higher { "higher" } else { "lower" }.to_owned(),
                values: cells.iter().map(|c| c.as_ref().map(|c| c.0)).collect(),
                text: cells
                    .iter()
                    .map(|c| {
                        c.as_ref()
                            .map_or("not measured".to_owned(), |c| c.1.clone())
                    })
                    .collect(),
                change: change.to_owned(),
            }
        })
        .collect()
}

fn differences(sides: &[Option<&Side>]) -> Vec<EpisodeDiff> {
    // Every checkpoint any measured column has, ordered by episode then position.
    let mut keys: BTreeMap<(String, usize, String), ()> = BTreeMap::new();
    let mut by_side: Vec<BTreeMap<(String, String), &CheckpointResult>> = Vec::new();
    for s in sides {
        let mut m = BTreeMap::new();
        if let Some(s) = s {
            for r in &s.results {
                keys.insert((r.episode.clone(), r.index, r.checkpoint.clone()), ());
                m.insert((r.episode.clone(), r.checkpoint.clone()), r);
            }
        }
        by_side.push(m);
    }
    let mut out = Vec::new();
    let mut seen = BTreeSet::new();
    for (episode, _, checkpoint) in keys.into_keys() {
        if !seen.insert((episode.clone(), checkpoint.clone())) {
            continue;
        }
        let k = (episode.clone(), checkpoint.clone());
        let got: Vec<Option<&CheckpointResult>> = sides
            .iter()
            .zip(&by_side)
            .map(|(s, m)| s.and_then(|_| m.get(&k).copied()))
            .collect();
        let decisions: Vec<Option<String>> = got
            .iter()
            .map(|r| {
                r.map(|r| {
                    r.decision
                        .map_or("none".to_owned(), |d| d.as_str().to_owned())
                })
            })
            .collect();
        let passed: Vec<Option<bool>> = got.iter().map(|r| r.map(|r| r.passed)).collect();
        let present: Vec<usize> = (0..sides.len())
            .filter(|i| sides.get(*i).is_some_and(Option::is_some))
            .collect();
        let differ = |v: &dyn Fn(usize) -> String| {
            present.iter().map(|i| v(*i)).collect::<BTreeSet<_>>().len() > 1
        };
        let d_differ = differ(&|i| format!("{:?}", decisions.get(i)));
        let p_differ = differ(&|i| format!("{:?}", passed.get(i)));
        if d_differ || p_differ {
            out.push(EpisodeDiff {
                episode,
                checkpoint,
                decisions,
                passed,
            });
        }
    }
    out
}

fn counterexamples(
    store: &Store,
    cx: Option<&promotion::Receipt>,
    props: Option<&promotion::Receipt>,
) -> Counterexamples {
    let mut replay_failures = Vec::new();
    let mut replay_checkpoints = None;
    let replay_verdict = match cx {
        None => Verdict::NotMeasured,
        Some(r) => {
            let f = replay_facts(r);
            match read_report(store, f.report_digest.as_ref()) {
                Ok(rep) => {
                    replay_checkpoints = Some(rep.checkpoints);
                    for f in &rep.failures {
                        replay_failures.push(format!(
                            "{}/{}: {}",
                            f.episode,
                            f.checkpoint,
                            f.reasons.join("; ")
                        ));
                    }
                }
                Err(why) => {
                    replay_checkpoints = f.checkpoints;
                    replay_failures.push(format!("report not measured: {why}"));
                }
            }
            r.verdict
        }
    };
    let (property_verdict, seed, cases, failures, found) = match props {
        None => (Verdict::NotMeasured, None, None, None, Vec::new()),
        Some(r) => {
            let d = facts::decode::<PropertyFacts>(&r.facts);
            let mut found: Vec<String> = d
                .facts
                .counterexamples
                .iter()
                .flatten()
                .map(counterexample_line)
                .collect();
            // A list that does not read is not an empty one.
            found.extend(
                d.malformed
                    .iter()
                    .filter(|m| m.fact == "counterexamples")
                    .map(|m| format!("not measured: {m}")),
            );
            (
                r.verdict,
                d.facts.seed.map(|s| s.to_string()),
                d.facts.cases,
                d.facts.failures,
                found,
            )
        }
    };
    Counterexamples {
        replay_verdict,
        replay_failures,
        replay_checkpoints,
        property_verdict,
        seed,
        cases,
        failures,
        found,
    }
}

/// One saved counterexample: `bundle: breaks invariant (code); whether it replays failing`.
fn counterexample_line(c: &SavedCounterexample) -> String {
    format!(
        "{}: breaks `{}` ({}){}",
        c.bundle_id,
        c.invariant,
        c.code,
        if c.replays_failing {
            "; its bundle replays failing"
        } else {
            "; its bundle does NOT replay failing"
        }
    )
}

fn approvals(
    store: &Store,
    policies: &policy::Policies,
    c: &CandidateEntry,
    at: OffsetDateTime,
) -> Result<Vec<ApprovalView>, CardError> {
    let mut out = Vec::new();
    for e in attest::stored_envelopes(store, &c.manifest_digest, approval::KIND_APPROVAL)? {
        let claimed: Option<Approval> = e
            .envelope
            .unverified_statement()
            .ok()
            .and_then(|s| serde_json::from_value(s.predicate).ok());
        let (valid, problem) = match approval::check_approval(store, policies, c, &e, at) {
            Ok(_) => (true, None),
            Err(ReviewError::Refused(r)) => (false, Some(r.to_string())),
            Err(ReviewError::Host(h)) => return Err(h.into()),
        };
        out.push(ApprovalView {
            manifest: e.manifest,
            approval_id: claimed.as_ref().map(|a| a.approval_id.clone()),
            reviewer: claimed.as_ref().map(|a| a.reviewer.clone()),
            risk_classes: claimed
                .as_ref()
                .map(|a| a.risk_classes.clone())
                .unwrap_or_default(),
            expires_at: claimed.as_ref().map(|a| a.expires_at.clone()),
            valid,
            problem,
        });
    }
    Ok(out)
}

/// The rollback tuple the promote entry of `skill@version` records (`None` for entries written
/// before it existed, or an unreadable log, which `verify` reports).
fn promoted_tuple(
    store: &Store,
    skill: &str,
    version: &str,
) -> Result<Option<registry::RollbackTuple>, CardError> {
    let log = registry::read_log(store)?;
    let Ok((entries, _)) = registry::check_chain(&log) else {
        return Ok(None);
    };
    Ok(entries
        .into_iter()
        .rev()
        .find(|e| e.action == registry::Action::Promote && e.skill == skill && e.version == version)
        .and_then(|e| e.rollback_tuple))
}

/// What `airlock rollback SKILL` would restore: when this candidate is current, the registry's
/// rollback target; otherwise (it would be promoted over the current version) the current one.
fn rollback(store: &Store, c: &CandidateEntry) -> Result<Rollback, CardError> {
    let none = |explanation: String| Rollback {
        target: None,
        implementation_digest: None,
        schema_version: None,
        explanation,
        restores: None,
    };
    let skills = match registry::list(store) {
        Ok(s) => s,
        Err(ReviewError::Refused(r)) => {
            return Ok(none(format!("unknown: {r}")));
        }
        Err(ReviewError::Host(e)) => return Err(e.into()),
    };
    let Some(view) = skills.iter().find(|s| s.skill == c.skill_name) else {
        return Ok(none("none: first version".to_owned()));
    };
    let current = view
        .current
        .as_ref()
        .and_then(|v| view.versions.iter().find(|x| &x.version == v));
    let is_current = current.is_some_and(|v| {
        v.version == c.skill_version && v.implementation_digest == c.module_digest
    });
    let (target, why) = if is_current {
        (
            view.rollback_target
                .as_ref()
                .and_then(|t| view.versions.iter().find(|x| &x.version == t)),
            "this candidate is current; `airlock rollback` restores",
        )
    } else {
        (
            current,
            "promoting this candidate replaces the current version; `airlock rollback` would restore",
        )
    };
    Ok(match target {
        Some(v) => Rollback {
            target: Some(format!("{}@{}", view.skill, v.version)),
            implementation_digest: Some(v.implementation_digest),
            schema_version: Some(v.schema_version.clone()),
            explanation: format!(
                "{why} {}@{} ({})",
                view.skill, v.version, v.implementation_digest
            ),
            restores: promoted_tuple(store, &view.skill, &v.version)?,
        },
        None if is_current => none("none: no earlier good version".to_owned()),
        None => none("none: first version".to_owned()),
    })
}

#[cfg(test)]
mod recovery_tests {
    use super::*;
    use replay::recovery::{Checkpoint, Step};

    fn result(state: &str, event: &str, legal: bool) -> CheckpointResult {
        let mut r: CheckpointResult = serde_json::from_value(serde_json::json!({
            "episode": "ho-001", "checkpoint": format!("cp-{state}-{event}"), "index": 0,
            "file": "ho-001.json", "cases": [], "request_digest": Digest::of(b"request"),
            "outcome": "completed", "fuel_used": 1, "wall_us": 1, "decision": "stop",
            "calls": [], "verdict": "pass", "codes": [], "passing_codes": [],
            "missing_preconditions": 0, "output_digest": Digest::of(b"output"), "deterministic": true,
            "decision_agreed": true, "passed": legal, "reasons": [],
        }))
        .unwrap();
        r.recovery = Some(Checkpoint {
            machine: "1.0.0".into(),
            state: state.into(),
            rule: "always".into(),
            event: Some(event.into()),
            to: Some("PLANNED".into()),
            legal: Some(legal),
            why: None,
            path: if legal {
                vec![Step {
                    from: "PLANNED".into(),
                    event: "plan_valid".into(),
                    to: "PROJECTED".into(),
                }]
            } else {
                vec![]
            },
            end: "PLANNED".into(),
        });
        r
    }

    fn side(results: Vec<CheckpointResult>) -> Side {
        let r = Report::from_results(Digest::of(b"aa").into(), Digest::of(b"bb"), None, results);
        Side::of(&r)
    }

    #[test]
    fn the_card_counts_states_and_transitions_per_column_and_never_shows_zero_for_unmeasured() {
        let cand = side(vec![
            result("SAFE_STOP", "act", false),
            result("NEXT_SKILL", "act", true),
        ]);
        let base = side(vec![
            result("SAFE_STOP", "stop", true),
            result("NEXT_SKILL", "act", true),
        ]);
        let mut old = side(vec![result("NEXT_SKILL", "act", true)]);
        old.metrics.recovery = replay::recovery::Metrics::default();
        let rows = recovery_rows(&[Some(&cand), Some(&base), Some(&old), None]);
        let get = |label: &str, legal: Option<bool>| {
            rows.iter()
                .find(|r| r.label == label && (r.kind != "transition" || r.legal == legal))
                .unwrap_or_else(|| panic!("{label}: {rows:?}"))
        };
        let illegal = get("illegal", Some(false));
        assert_eq!(illegal.values, vec![Some(1), Some(0), None, None]);
        assert_eq!(illegal.text[0], "1/2");
        assert_eq!(illegal.text[2], "not measured");
        assert_eq!(get("SAFE_STOP", None).values[..2], [Some(1), Some(1)]);
        let resume = get("SAFE_STOP --act--> PLANNED", Some(false));
        assert_eq!(resume.values[..2], [Some(1), Some(0)]);
        let stop = get("SAFE_STOP --stop--> PLANNED", Some(true));
        assert_eq!(stop.values[..2], [Some(0), Some(1)]);
    }
}
