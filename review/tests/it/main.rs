//! The review card built from stores made here: every gate and its verdict, `not_measured` for
//! whatever is missing, candidate vs baseline vs promoted from the replay reports, the plot,
//! counterexamples, approvals, the rollback tuple, and HTML escaping.

mod facts;

use policy::Digest;
use promotion::approval::{self, ApproveRequest};
use promotion::attest;
use promotion::receipt::{GateFinding, GateRun, ReceiptSubject};
use promotion::registry;
use promotion::{Receipt, Store, Verdict};
use replay::report::{CheckpointResult, Report};
use review::{EXPECTED_GATES, REPLAY_REPORT_MEDIA_TYPE, ReviewCard};
use serde_json::json;
use time::OffsetDateTime;

const SUBMITTER: &str = "agent-7";
const CORPUS: Digest = Digest::from_bytes([0xc0; 32]);

/// The digest of `bytes`.
fn sha256(bytes: &[u8]) -> Digest {
    Digest::of(bytes)
}

fn now() -> OffsetDateTime {
    OffsetDateTime::now_utc()
}

struct Fx {
    _dir: tempfile::TempDir,
    store: Store,
    policies: policy::Policies,
    key: ed25519_dalek::SigningKey,
    submitter: promotion::Submitter,
}

/// A fresh store and the built-in policies plus a reviewer whose key is generated here.
fn fx() -> Fx {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open_or_init(&dir.path().join("store")).unwrap();
    let key = attest::generate_key().unwrap();
    let submitter_key = attest::generate_key().unwrap();
    let sources: Vec<(&str, String)> = policy::Policies::builtin_sources()
        .iter()
        .map(|(n, t)| {
            let t = if *n == "authority.toml" {
                format!(
                    "{t}\n[[reviewer]]\nname = \"rev\"\npublic_key = \"{}\"\nrisk_classes = [\"observe\", \"free_motion\", \"contact_bounded\"]\n\n[[submitter]]\nname = \"{SUBMITTER}\"\npublic_key = \"{}\"\n",
                    attest::key_hex(&key.verifying_key()),
                    attest::key_hex(&submitter_key.verifying_key())
                )
            } else {
                (*t).to_owned()
            };
            (*n, t)
        })
        .collect();
    let policies = policy::Policies::from_sources("test", &sources).unwrap();
    let submitter = promotion::Submitter::authenticate(&policies, submitter_key).unwrap();
    Fx {
        _dir: dir,
        store,
        policies,
        key,
        submitter,
    }
}

fn result(
    ep: &str,
    cp: &str,
    index: usize,
    decision: &str,
    passed: bool,
    fuel: u64,
) -> CheckpointResult {
    serde_json::from_value(json!({
        "episode": ep, "checkpoint": cp, "index": index, "file": format!("{ep}.json"),
        "cases": [], "request_digest": sha256(format!("{ep}/{cp}").as_bytes()),
        "outcome": "completed", "fuel_used": fuel, "wall_us": fuel / 100,
        "decision": decision, "calls": [], "verdict": "pass", "codes": [], "passing_codes": [],
        "missing_preconditions": 0, "output_digest": sha256(decision.as_bytes()),
        "deterministic": true, "decision_agreed": passed, "passed": passed,
        "reasons": if passed { vec![] } else { vec!["decision differs".to_owned()] },
    }))
    .unwrap()
}

/// A report of `module` over three checkpoints with the given decisions and results.
fn report(module: Digest, rows: &[(&str, bool, u64)]) -> Report {
    let results = rows
        .iter()
        .enumerate()
        .map(|(i, (d, p, fuel))| result(&format!("ho-{:03}", i + 1), "cp-1", 0, d, *p, *fuel))
        .collect();
    Report::from_results(module.into(), CORPUS, None, results)
}

fn gate(
    module: &[u8],
    skill: &str,
    name: &str,
    facts: serde_json::Value,
    finding: Option<GateFinding>,
) -> Receipt {
    let subject = ReceiptSubject {
        skill: skill.to_owned(),
        digest: Some(sha256(module)),
    };
    let mut g = GateRun::start(name, "1");
    g.input("module", sha256(module));
    if let Some(obj) = facts.as_object() {
        for (k, v) in obj {
            g.fact(k, v);
        }
    }
    if let Some(f) = finding {
        g.finding(f);
    }
    g.finish(&subject, SUBMITTER)
}

/// The counterexample-corpus report of `module`: one bundle, passed.
fn cx_report(module: &[u8]) -> Report {
    Report::from_results(
        sha256(module).into(),
        CORPUS,
        None,
        vec![result("cx-ho-016", "cp-1", 0, "reobserve", true, 500)],
    )
}

fn report_bytes(r: &Report) -> Vec<u8> {
    serde_json::to_vec(r).unwrap()
}

/// Records `module` as `id` with `receipts`, signs them, attaches `reports` as replay-report
/// artifacts; returns the manifest digest.
fn record(f: &Fx, module: &[u8], id: &str, receipts: &[Receipt], reports: &[&Report]) -> Digest {
    let (name, version) = id.split_once('@').unwrap();
    let status = if receipts.iter().all(|r| r.verdict == Verdict::Pass) {
        promotion::CandidateStatus::AwaitingReview
    } else {
        promotion::CandidateStatus::Rejected
    };
    let rec = f
        .store
        .record_candidate(module, name, version, status, SUBMITTER, receipts)
        .unwrap();
    promotion::submitter::attach_submission(
        &f.store,
        &rec.candidate,
        &f.submitter,
        "module",
        &sha256(module),
    )
    .unwrap();
    attest::attest_candidate(&f.store, &rec.candidate.manifest_digest).unwrap();
    for r in reports {
        f.store
            .attach(
                &rec.candidate.manifest_digest,
                "replay-report",
                REPLAY_REPORT_MEDIA_TYPE,
                &report_bytes(r),
            )
            .unwrap();
    }
    rec.candidate.manifest_digest
}

/// Every expected gate passing, with held-out and baseline reports.
fn full_receipts(
    module: &[u8],
    id: &str,
    held_out: &Report,
    baseline: Option<(&[u8], &Report)>,
) -> Vec<Receipt> {
    let mut rs = Vec::new();
    for g in EXPECTED_GATES {
        let facts = match g {
            "held-out-replay" => json!({
                "report_digest": sha256(&report_bytes(held_out)),
                "passed": held_out.passed, "failed": held_out.failed,
                "episodes": held_out.episodes, "checkpoints": held_out.checkpoints,
                "corpus_digest": CORPUS,
            }),
            "counterexample-replay" => json!({
                "report_digest": sha256(&report_bytes(&cx_report(module))),
                "passed": 1, "failed": 0, "checkpoints": 1, "episodes": 1,
            }),
            "property-tests" => {
                json!({"seed": 20260716, "cases": 64, "failures": 0, "counterexamples": []})
            }
            "resource-profile" => json!({
                "fuel": {"p95": 1000, "limit": 500000000}, "fuel_headroom": 0.99,
                "stress": {"most-objects": {
                    "runs": 8, "incomplete": 0, "fuel_max": 4321, "peak_memory_max": 1310720,
                    "wall_us_max": 950, "bytes_max": 20480,
                }},
            }),
            "baseline-comparison" => match baseline {
                Some((m, b)) => json!({"references": [{
                    "role": "baseline", "skill": "tabletop-planner@1.0.0",
                    "module_digest": sha256(m), "report_digest": sha256(&report_bytes(b)),
                    "axes": [], "improved": ["human_handoffs"], "degraded": [],
                }]}),
                None => json!({"references": []}),
            },
            _ => json!({}),
        };
        rs.push(gate(module, id, g, facts, None));
    }
    rs
}

fn card(f: &Fx, digest: &Digest) -> ReviewCard {
    review::build(&f.store, &f.policies, &digest.to_string(), now()).unwrap()
}

fn gate_view<'a>(c: &'a ReviewCard, name: &str) -> &'a review::GateView {
    c.gates.iter().find(|g| g.gate == name).unwrap()
}

#[test]
fn a_candidate_with_only_intake_receipts_shows_every_later_gate_not_measured() {
    let f = fx();
    let module = b"\0asm\x01\0\0\0 intake only".to_vec();
    let id = "tabletop-planner@1.0.0";
    let manifest = record(
        &f,
        &module,
        id,
        &[gate(&module, id, "static-analysis", json!({}), None)],
        &[],
    );
    let c = card(&f, &sha256(&module));
    assert_eq!(c.identity.manifest_digest, manifest);
    assert_eq!(c.identity.skill, id);
    assert_eq!(c.identity.submitters, vec![SUBMITTER.to_owned()]);
    assert_eq!(gate_view(&c, "static-analysis").verdict, Verdict::Pass);
    assert!(gate_view(&c, "static-analysis").signed);
    for g in EXPECTED_GATES.iter().filter(|g| **g != "static-analysis") {
        let v = gate_view(&c, g);
        assert_eq!(v.verdict, Verdict::NotMeasured, "{g}");
        assert!(v.receipt.is_none() && !v.signed);
    }
    // Never a pass by omission.
    assert_eq!(c.verdict, Verdict::NotMeasured);
    assert!(!c.ready_for_approval);
    assert!(c.comparison.columns.iter().all(|col| !col.measured));
    assert!(c.comparison.axes.iter().all(|a| a.change == "not_measured"));
    assert!(
        c.comparison
            .axes
            .iter()
            .all(|a| a.text.iter().all(|t| t == "not measured"))
    );
    assert_eq!(c.counterexamples.replay_verdict, Verdict::NotMeasured);
    assert_eq!(c.counterexamples.property_verdict, Verdict::NotMeasured);
    assert_eq!(c.rollback.tuple(), "none: first version");
    let text = c.text();
    assert!(text.contains("NOT ready for approval"), "{text}");
    assert!(text.contains("worst case not measured"), "{text}");
    assert!(
        text.contains("held-out-replay") && text.contains("not_measured"),
        "{text}"
    );
    let html = c.html();
    assert!(html.contains(r#"data-gate="held-out-replay" data-verdict="not_measured""#));
    assert!(
        html.contains("not measured (no measured column has results)"),
        "plot must say not measured"
    );
    // Self-contained: no script, no external reference.
    assert!(!html.contains("<script") && !html.contains("http://") && !html.contains("src="));
}

#[test]
fn full_card_compares_candidate_baseline_and_promoted_on_the_same_episodes() {
    let f = fx();
    let base = b"\0asm\x01\0\0\0 baseline".to_vec();
    let cand = b"\0asm\x01\0\0\0 candidate".to_vec();
    let base_id = "tabletop-planner@1.0.0";
    let cand_id = "tabletop-planner@1.1.0";
    let base_report = report(
        sha256(&base),
        &[
            ("continue", true, 1000),
            ("request_human", false, 1200),
            ("reobserve", true, 900),
        ],
    );
    let cand_report = report(
        sha256(&cand),
        &[
            ("continue", true, 1100),
            ("continue", true, 1300),
            ("reobserve", true, 950),
        ],
    );
    // The baseline is promoted first (its own held-out report), then the candidate compared.
    let base_receipts = full_receipts(&base, base_id, &base_report, None);
    record(
        &f,
        &base,
        base_id,
        &base_receipts,
        &[&base_report, &cx_report(&base)],
    );
    let base_digest = sha256(&base).to_string();
    let req = ApproveRequest {
        digest: &base_digest,
        reviewer: "rev",
        key: &f.key,
        expires_at: now() + time::Duration::hours(1),
        risk_classes: Vec::new(),
        now: now(),
        stage: promotion::stage::Stage::Replay,
    };
    approval::approve(&f.store, &f.policies, &req).unwrap();
    registry::promote(&f.store, &f.policies, &base_digest, "promoter", now()).unwrap();

    let cand_receipts = full_receipts(&cand, cand_id, &cand_report, Some((&base, &base_report)));
    record(
        &f,
        &cand,
        cand_id,
        &cand_receipts,
        &[&cand_report, &cx_report(&cand)],
    );
    let c = card(&f, &sha256(&cand));
    assert_eq!(c.verdict, Verdict::Pass);
    assert!(c.ready_for_approval, "{}", c.text());
    // The resource gate's worst case per stress class, on every view.
    assert_eq!(c.worst_case.len(), 1);
    assert_eq!(
        (
            c.worst_case[0].class.as_str(),
            c.worst_case[0].worst.fuel_max
        ),
        ("most-objects", 4321)
    );
    assert!(
        c.text()
            .contains("worst case most-objects     8 runs · fuel ≤ 4321 · memory ≤ 1310720 B"),
        "{}",
        c.text()
    );
    assert!(c.html().contains("<table id=\"worst-case\">"));
    let roles: Vec<&str> = c
        .comparison
        .columns
        .iter()
        .map(|c| c.role.as_str())
        .collect();
    assert_eq!(roles, ["candidate", "baseline", "promoted"]);
    assert!(
        c.comparison.columns.iter().all(|c| c.measured),
        "{:?}",
        c.comparison.columns
    );
    assert!(c.comparison.same_corpus);
    let axis = |n: &str| c.comparison.axes.iter().find(|a| a.axis == n).unwrap();
    assert_eq!(axis("passed").text, ["3/3", "2/3", "2/3"]);
    assert_eq!(axis("passed").change, "improved");
    assert_eq!(
        axis("human_handoffs").values,
        [Some(0.0), Some(1.0), Some(1.0)]
    );
    assert_eq!(axis("human_handoffs").change, "improved");
    assert_eq!(axis("fuel_max").change, "degraded");
    // Exactly one checkpoint differs: ho-002 continue (pass) vs request_human (fail).
    assert_eq!(
        c.comparison.differences.len(),
        1,
        "{:?}",
        c.comparison.differences
    );
    let d = &c.comparison.differences[0];
    assert_eq!(
        (d.episode.as_str(), d.checkpoint.as_str()),
        ("ho-002", "cp-1")
    );
    assert_eq!(d.decisions[0].as_deref(), Some("continue"));
    assert_eq!(d.decisions[1].as_deref(), Some("request_human"));
    assert_eq!(d.passed, [Some(true), Some(false), Some(false)]);
    assert_eq!(c.comparison.distributions.len(), 3);
    assert_eq!(c.comparison.distributions[0].fuel, [950, 1100, 1300]);
    // Rollback: promoting the candidate replaces 1.0.0, which a rollback would restore.
    assert_eq!(c.rollback.target.as_deref(), Some(base_id));
    assert_eq!(
        c.rollback.tuple(),
        format!("{base_id} + {base_digest} + airlock.plan-output/v1")
    );
    assert_eq!(c.counterexamples.seed.as_deref(), Some("20260716"));
    assert_eq!(c.counterexamples.cases, Some(64));
    let html = c.html();
    for g in EXPECTED_GATES {
        assert!(
            html.contains(&format!(r#"data-gate="{g}" data-verdict="pass""#)),
            "{g}"
        );
    }
    assert!(html.contains(r#"<figure id="plot-fuel"><svg"#));
    assert!(html.contains(r#"<figure id="plot-latency"><svg"#));
    assert!(html.contains("candidate (n=3)"));
    // JSON is the same card.
    let v = serde_json::to_value(&c).unwrap();
    assert_eq!(v["schema"], "airlock.review-card/v1");
    assert_eq!(v["verdict"], "pass");
    assert_eq!(v["rollback"]["target"], base_id);

    // The baseline's own card: it is current; rolling back has no earlier version.
    let b = card(&f, &base_digest.parse().unwrap());
    assert_eq!(b.rollback.tuple(), "none: no earlier good version");
    assert_eq!(b.approvals.len(), 1);
    assert!(b.approvals[0].valid);
    assert_eq!(b.approvals[0].reviewer.as_deref(), Some("rev"));
}

#[test]
fn a_missing_report_is_not_measured_and_a_refusal_is_shown_escaped() {
    let f = fx();
    let m = b"\0asm\x01\0\0\0 flawed".to_vec();
    let id = "tabletop-planner@1.1.0-flawed";
    let absent = report(sha256(&m), &[("continue", true, 10)]);
    let mut rs = full_receipts(&m, id, &absent, None);
    // The held-out receipt names a report that is not in the store; property tests refuse
    // with a message full of markup.
    for r in rs.iter_mut() {
        if r.gate.name == "property-tests" {
            *r = gate(
                &m,
                id,
                "property-tests",
                json!({"seed": 7, "cases": 10, "failures": 1,
                       "counterexamples": ["<script>alert('x')</script> force 40 N"]}),
                Some(GateFinding::reject(
                    "force-limit-exceeded",
                    "call <b>force_N</b> = 40 & more",
                )),
            );
        }
    }
    record(&f, &m, id, &rs, &[]);
    let c = card(&f, &sha256(&m));
    assert_eq!(c.verdict, Verdict::Reject);
    assert!(!c.ready_for_approval);
    assert!(!c.comparison.columns[0].measured);
    assert!(
        c.comparison.columns[0].note.contains("not measured"),
        "{}",
        c.comparison.columns[0].note
    );
    assert_eq!(
        gate_view(&c, "held-out-replay").verdict,
        Verdict::NotMeasured
    );
    assert_eq!(c.counterexamples.property_verdict, Verdict::Reject);
    assert_eq!(c.counterexamples.failures, Some(1));
    let html = c.html();
    assert!(!html.contains("<script>") && !html.contains("<b>force_N</b>"));
    assert!(html.contains("&lt;script&gt;alert(&#39;x&#39;)&lt;/script&gt; force 40 N"));
    assert!(html.contains("call &lt;b&gt;force_N&lt;/b&gt; = 40 &amp; more"));
    assert!(html.contains(r#"data-gate="property-tests" data-verdict="reject""#));
}

#[test]
fn an_unknown_digest_is_an_error_not_a_card() {
    let f = fx();
    let e = review::build(&f.store, &f.policies, "sha256:feed", now()).unwrap_err();
    assert!(matches!(e, review::CardError::UnknownCandidate(_)));
    assert!(e.to_string().contains("sha256:feed"));
}

#[test]
fn the_expected_gates_are_intake_then_every_gate_submit_runs() {
    assert_eq!(EXPECTED_GATES[0], "static-analysis");
    assert_eq!(EXPECTED_GATES[1..], gates::GATES);
}
