//! The demo's table ([`STEPS`]) and its actions, one small function each.
//!
//! 1. a demo reviewer key and a demo submitter key (`keygen`) and a policies directory: the
//!    policies in force plus that reviewer and that submitter in `authority.toml` (every
//!    submission below is signed with the submitter key);
//! 2. `baseline_fsm` submitted as `tabletop-planner@1.0.0`, approved by the demo reviewer and
//!    promoted;
//! 3. `candidate_planner` submitted as `tabletop-planner@1.1.0` with the FSM as its baseline,
//!    then run in shadow mode beside the promoted 1.0.0 over the bundled request log;
//! 4. every `flawed_*` guest submitted and refused, naming the gate that refused it, and an
//!    approval of one of them refused (`gate-not-passed`);
//! 5. the candidate's review card written as HTML;
//! 6. the candidate approved (the reviewer is not the submitter) at stage `shadow`, promoted,
//!    `verify`, rolled back to 1.0.0, `registry`, `verify` again.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use promotion::approval::ReviewError;
use promotion::stage::Stage;

use super::{
    DEMO_PROMOTER, DEMO_REQUEST_LOG, DEMO_REVIEWER, DEMO_SKILL, DEMO_SUBMITTER, Demo, Entry, Lines,
};

/// The demo, step by step.
pub const STEPS: [Entry; 17] = [
    Entry {
        step: "keygen",
        expected: "written",
        action: reviewer_keygen,
    },
    Entry {
        step: "submitter keygen",
        expected: "written",
        action: submitter_keygen,
    },
    Entry {
        step: "policies",
        expected: "valid",
        action: write_policies,
    },
    Entry {
        step: "submit baseline_fsm",
        expected: "awaiting-review",
        action: submit_baseline,
    },
    Entry {
        step: "approve baseline",
        expected: "approved",
        action: approve_baseline,
    },
    Entry {
        step: "promote baseline",
        expected: "promoted",
        action: promote_baseline,
    },
    Entry {
        step: "submit candidate_planner",
        expected: "awaiting-review",
        action: submit_candidate,
    },
    Entry {
        step: "shadow candidate_planner",
        expected: "pass",
        action: shadow_candidate,
    },
    Entry {
        step: "submit flawed_*",
        expected: "rejected",
        action: submit_flawed,
    },
    Entry {
        step: "approve a flawed guest",
        expected: "refused gate-not-passed",
        action: approve_flawed,
    },
    Entry {
        step: "review card",
        expected: "written",
        action: review_card,
    },
    Entry {
        step: "approve candidate",
        expected: "approved",
        action: approve_candidate,
    },
    Entry {
        step: "promote candidate",
        expected: "promoted",
        action: promote,
    },
    Entry {
        step: "verify",
        expected: "verified",
        action: verify,
    },
    Entry {
        step: "rollback tabletop-planner",
        expected: "current 1.0.0",
        action: rollback,
    },
    Entry {
        step: "registry",
        expected: "current 1.0.0",
        action: registry,
    },
    Entry {
        step: "verify again",
        expected: "verified",
        action: verify,
    },
];

/// The gates that must catch each flawed guest (one of them at least must refuse it): the
/// replays of the held-out and counterexample corpora and the property tests.
const CATCHING_GATES: [&str; 3] = ["held-out-replay", "counterexample-replay", "property-tests"];

/// A fresh key written to `path`; its public key in hex.
fn keygen(path: &Path) -> anyhow::Result<String> {
    let key = promotion::attest::generate_key()?;
    promotion::attest::write_key_file(path, &key)?;
    Ok(promotion::attest::key_hex(&key.verifying_key()))
}

fn reviewer_keygen(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    d.reviewer_hex = keygen(&d.paths.reviewer_key)?;
    l.done(
        "written",
        true,
        format!("{} ({})", d.paths.reviewer_key.display(), d.reviewer_hex),
    );
    Ok(())
}

fn submitter_keygen(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    d.submitter_hex = keygen(&d.paths.submitter_key)?;
    l.done(
        "written",
        true,
        format!(
            "{} ({}, submitter `{DEMO_SUBMITTER}`)",
            d.paths.submitter_key.display(),
            d.submitter_hex
        ),
    );
    Ok(())
}

/// Writes the policies in force plus the demo reviewer (every risk class of the registry) and
/// submitter to the policies directory, and loads them from there.
fn write_policies(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    let g = d.g;
    let dir = &d.paths.policies;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create `{}`", dir.display()))?;
    let base = crate::cmd::load_policies(g)?;
    let mut classes: Vec<String> = Vec::new();
    for s in &base.registry.skills {
        if !classes.contains(&s.risk_class) {
            classes.push(s.risk_class.clone());
        }
    }
    let source_policy = match &g.policies {
        Some(d) => promotion::SourcePolicy::load(d).context("invalid guest policy")?,
        None => promotion::SourcePolicy::builtin(),
    };
    for name in policy::FILES {
        let mut text = match &g.policies {
            Some(d) => std::fs::read_to_string(d.join(name))
                .with_context(|| format!("cannot read `{}`", d.join(name).display()))?,
            None => policy::Policies::builtin_sources()
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, t)| (*t).to_owned())
                .with_context(|| format!("no built-in `{name}`"))?,
        };
        if name == "authority.toml" {
            let quoted: Vec<String> = classes.iter().map(|c| format!("\"{c}\"")).collect();
            text.push_str(&format!(
                "\n# Added by `airlock demo`: a reviewer whose key was generated for this run only.\n\
                 [[reviewer]]\nname = \"{DEMO_REVIEWER}\"\npublic_key = \"{}\"\nrisk_classes = [{}]\n\
                 \n# Added by `airlock demo`: the submitter (the generating agent), its key generated for this run only.\n\
                 [[submitter]]\nname = \"{DEMO_SUBMITTER}\"\npublic_key = \"{}\"\n",
                d.reviewer_hex,
                quoted.join(", "),
                d.submitter_hex
            ));
        }
        std::fs::write(dir.join(name), text)
            .with_context(|| format!("cannot write `{}`", dir.join(name).display()))?;
    }
    std::fs::write(dir.join("guest-deny.toml"), &source_policy.deny_toml)
        .context("cannot write guest-deny.toml")?;
    let policies = policy::Policies::load(dir).context("the demo policies do not validate")?;
    d.policies = Some((policies, source_policy));
    l.done(
        "valid",
        true,
        format!(
            "{} ({} + reviewer `{DEMO_REVIEWER}` + submitter `{DEMO_SUBMITTER}`)",
            dir.display(),
            if g.policies.is_some() {
                "--policies"
            } else {
                "built-in"
            }
        ),
    );
    // Every approval of the demo expires two hours after this.
    let now = promotion::approval::now_utc();
    let expires_at = promotion::approval::parse_expiry("2h", now)?;
    d.expires = promotion::approval::rfc3339(expires_at);
    Ok(())
}

/// Submits `module` as `skill` exactly as `airlock submit --key` does ([`gates::submit`]:
/// intake, then every post-intake gate) with the demo submitter's key file, against
/// `baseline` when given.
fn submit(
    d: &mut Demo<'_>,
    module: &Path,
    skill: &str,
    baseline: Option<&Path>,
) -> anyhow::Result<gates::Submission> {
    let Some((policies, source_policy)) = &d.policies else {
        bail!("the demo policies were not written");
    };
    if d.submitter.is_none() {
        let key = promotion::attest::read_key_file(&d.paths.submitter_key)?;
        let submitter = promotion::Submitter::authenticate(policies, key)
            .map_err(|r| anyhow::anyhow!("the demo submitter is not registered: {r}"))?;
        d.submitter = Some(submitter);
    }
    let submitter = d.submitter.as_ref().context("no demo submitter")?;
    let ctx = promotion::SubmitContext::new(policies, source_policy, submitter);
    let skill = promotion::SkillId::parse(skill)?;
    let corpus = d.corpus.path();
    let inputs = gates::Inputs {
        corpus: corpus.join("held-out"),
        counterexamples: corpus.join("counterexamples"),
        baseline: baseline.map(Path::to_path_buf),
        seed: None,
        save_counterexamples: None,
    };
    Ok(gates::submit(
        &d.paths.store,
        module,
        &skill,
        &ctx,
        &inputs,
    )?)
}

/// `gate: code: message` of the first gate that is not `pass`.
fn first_refusal(s: &gates::Submission) -> Option<String> {
    s.gates
        .iter()
        .find(|g| g.verdict != promotion::Verdict::Pass)
        .map(|g| match g.findings.first() {
            Some(f) => format!(
                "{} {}: {}: {}",
                g.gate.name,
                g.verdict.as_str(),
                f.code,
                f.message
            ),
            None => format!("{} {}", g.gate.name, g.verdict.as_str()),
        })
}

fn refused_gates(s: &gates::Submission) -> Vec<String> {
    s.gates
        .iter()
        .filter(|g| g.verdict != promotion::Verdict::Pass)
        .map(|g| g.gate.name.clone())
        .collect()
}

/// 1.0.0: the baseline FSM. No baseline module: the gates compare it against the hand-off
/// floor.
fn submit_baseline(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    d.baseline_digest = submit_line(d, l, "1.0.0", "baseline_fsm.wasm", None, "")?;
    d.store = Some(promotion::Store::open(&d.paths.store)?);
    Ok(())
}

/// 1.1.0: the candidate, against the FSM.
fn submit_candidate(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    d.candidate_digest = submit_line(
        d,
        l,
        "1.1.0",
        "candidate_planner.wasm",
        Some("baseline_fsm.wasm"),
        "refused: ",
    )?;
    Ok(())
}

/// Submits bundled guest `wasm` as `version` of the demo skill (against guest `baseline` when
/// given), writes its line (the first refusal after `refusal_prefix`) and returns its digest.
fn submit_line(
    d: &mut Demo<'_>,
    l: &mut Lines<'_>,
    version: &str,
    wasm: &str,
    baseline: Option<&str>,
    refusal_prefix: &str,
) -> anyhow::Result<String> {
    let id = format!("{DEMO_SKILL}@{version}");
    let module = d.guests.join(wasm);
    let baseline = baseline.map(|b| d.guests.join(b));
    let s = submit(d, &module, &id, baseline.as_deref())?;
    l.done(
        s.status.as_str(),
        s.status == promotion::Status::AwaitingReview,
        format!(
            "{id} {} ({} gates){}",
            s.digest.map_or_else(|| "-".to_owned(), |d| d.to_string()),
            s.gates.len(),
            first_refusal(&s)
                .map(|r| format!("; {refusal_prefix}{r}"))
                .unwrap_or_default()
        ),
    );
    Ok(s.digest.map(|d| d.to_string()).unwrap_or_default())
}

/// The demo reviewer's approval of `digest` at `stage`, signed with the reviewer's key file as
/// `airlock approve --key` signs it.
fn approve(
    d: &Demo<'_>,
    digest: &str,
    stage: Stage,
) -> anyhow::Result<Result<promotion::approval::Approved, ReviewError>> {
    let key = promotion::attest::read_key_file(&d.paths.reviewer_key)?;
    let now = promotion::approval::now_utc();
    let expires_at = promotion::approval::parse_expiry(&d.expires, now)?;
    let req = promotion::approval::ApproveRequest {
        digest,
        reviewer: DEMO_REVIEWER,
        key: &key,
        expires_at,
        risk_classes: Vec::new(),
        now,
        stage,
    };
    Ok(promotion::approval::approve(
        d.store()?,
        d.policies()?,
        &req,
    ))
}

/// An approval that is expected to be written: its line, and whether it was.
fn approve_step(
    d: &mut Demo<'_>,
    l: &mut Lines<'_>,
    digest: &str,
    stage: Stage,
) -> anyhow::Result<()> {
    d.approved = false;
    match approve(d, digest, stage)? {
        Ok(done) => {
            let a = &done.approval;
            l.done(
                "approved",
                true,
                format!(
                    "{} by {} for [{}] at stage {} until {}",
                    a.approval_id,
                    a.reviewer,
                    a.risk_classes.join(", "),
                    a.stage,
                    a.expires_at
                ),
            );
            d.approved = true;
        }
        Err(ReviewError::Refused(r)) => l.done(&format!("refused {}", r.code), false, r.message),
        Err(ReviewError::Host(e)) => return Err(e.into()),
    }
    Ok(())
}

fn approve_baseline(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    let digest = d.baseline_digest.clone();
    approve_step(d, l, &digest, Stage::Replay)
}

fn approve_candidate(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    let digest = d.candidate_digest.clone();
    approve_step(d, l, &digest, Stage::Shadow)
}

fn promote_baseline(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    let digest = d.baseline_digest.clone();
    promote_digest(d, l, &digest)
}

fn promote(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    let digest = d.candidate_digest.clone();
    promote_digest(d, l, &digest)
}

/// Promotes `digest` when the approve step before it wrote its approval ("not run" when it
/// did not).
fn promote_digest(d: &mut Demo<'_>, l: &mut Lines<'_>, digest: &str) -> anyhow::Result<()> {
    d.promoted = false;
    if !d.approved {
        l.done("not run", false, "no approval".to_owned());
        return Ok(());
    }
    let promoted = promotion::registry::promote(
        d.store()?,
        d.policies()?,
        digest,
        DEMO_PROMOTER,
        promotion::approval::now_utc(),
    );
    match promoted {
        Ok(done) => {
            let e = &done.entry;
            l.done(
                "promoted",
                true,
                format!(
                    "{} {} registry line {}; rollback target {}",
                    e.id(),
                    e.implementation_digest,
                    e.seq + 1,
                    e.rollback_target.as_deref().unwrap_or("none")
                ),
            );
            d.promoted = true;
        }
        Err(ReviewError::Refused(r)) => l.done(&format!("refused {}", r.code), false, r.message),
        Err(ReviewError::Host(e)) => return Err(e.into()),
    }
    Ok(())
}

/// Shadow mode: the candidate beside the promoted 1.0.0 over the bundled request log, the
/// signed `shadow` receipt attached to the candidate.
fn shadow_candidate(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    let log_path = d.corpus().join(DEMO_REQUEST_LOG);
    let log_bytes = crate::cmd::read_limited(
        &log_path,
        "request log",
        crate::cmd::shadow::LOG_LIMIT,
        "the shadow log",
    )?;
    let text = std::str::from_utf8(&log_bytes).context("the request log is not UTF-8")?;
    let entries = replay::shadow::read_log(text)
        .with_context(|| format!("invalid request log `{}`", log_path.display()))?;
    let store = d.store()?;
    let Some(candidate) = store.find_candidate(&d.candidate_digest)? else {
        l.done(
            "not run",
            false,
            "the candidate is not in the store".to_owned(),
        );
        return Ok(());
    };
    let promoted = gates::compare::promoted(store, DEMO_SKILL).map_err(anyhow::Error::msg)?;
    let Some(reference) = promoted else {
        l.done(
            "not run",
            false,
            format!("no promoted version of {DEMO_SKILL} to shadow against"),
        );
        return Ok(());
    };
    let module = d.guests.join("candidate_planner.wasm");
    let analysis::ModuleFile::Bytes(wasm) = crate::cmd::read_module(&module, d.policies()?)? else {
        l.done(
            "not run",
            false,
            format!("`{}` is over the module-size limit", module.display()),
        );
        return Ok(());
    };
    let name = reference.0.clone();
    let done = crate::cmd::shadow::shadow_run(
        d.policies()?,
        &entries,
        policy::Digest::of(&log_bytes),
        &wasm,
        (&name, reference.1),
        Some((store, &candidate)),
    )?;
    let r = &done.report;
    let ok = done.receipt.verdict == promotion::Verdict::Pass
        && r.shadow_hardware_command_count == 0
        && done.recorded.is_some();
    l.done(
        done.receipt.verdict.as_str(),
        ok,
        format!(
            "against {name} over {} requests of {DEMO_REQUEST_LOG}: {} the same, {} decision and {} call differences, {} more cautious, {} rejected by the broker where the reference was not, {} hardware commands",
            r.requests,
            r.same,
            r.decision_differences,
            r.call_differences,
            r.candidate_more_cautious,
            r.candidate_rejected_alone,
            r.shadow_hardware_command_count
        ),
    );
    Ok(())
}

/// Every flawed guest, in name order: refused, by a gate that replays or generates scenes.
fn submit_flawed(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    let guests = d.guests.clone();
    let mut flawed: Vec<PathBuf> = std::fs::read_dir(&guests)
        .with_context(|| format!("cannot list `{}`", guests.display()))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.extension().is_some_and(|x| x == "wasm")
                && p.file_stem()
                    .and_then(|s| s.to_str())
                    .is_some_and(|s| s.starts_with("flawed_"))
        })
        .collect();
    flawed.sort();
    if flawed.is_empty() {
        bail!(
            "no flawed_*.wasm in `{}`: run `cargo xtask build-guests`",
            guests.display()
        );
    }
    for path in &flawed {
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("flawed")
            .to_owned();
        let id = format!("{DEMO_SKILL}@1.1.0-{}", stem.replace('_', "-"));
        let s = submit(d, path, &id, None)?;
        let refused = refused_gates(&s);
        let caught = refused.iter().any(|g| CATCHING_GATES.contains(&g.as_str()));
        l.named(
            &format!("submit {stem}"),
            s.status.as_str(),
            s.status == promotion::Status::Rejected && caught,
            match first_refusal(&s) {
                Some(r) => format!("refused by [{}]; first: {r}", refused.join(", ")),
                None => format!("no gate refused it ({} gates ran)", s.gates.len()),
            },
        );
        if d.first_flawed.is_none() && s.recorded.is_some() {
            d.first_flawed = s.digest.map(|d| d.to_string());
        }
    }
    Ok(())
}

/// Approving the first recorded flawed guest is refused: a gate did not pass.
fn approve_flawed(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    let Some(digest) = d.first_flawed.clone() else {
        l.done(
            "not run",
            false,
            "no flawed guest was recorded in the store".to_owned(),
        );
        return Ok(());
    };
    match approve(d, &digest, Stage::Replay)? {
        Err(ReviewError::Refused(r)) => l.done(
            &format!("refused {}", r.code),
            r.code == "gate-not-passed",
            r.message.clone(),
        ),
        Ok(done) => l.done(
            "approved",
            false,
            format!(
                "approval {} was written for a flawed guest",
                done.approval.approval_id
            ),
        ),
        Err(ReviewError::Host(e)) => return Err(e.into()),
    }
    Ok(())
}

/// The candidate's review card, written as HTML.
fn review_card(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    let card = crate::cmd::review::card(
        d.policies()?,
        &d.paths.store,
        &d.candidate_digest,
        Some(&d.paths.card),
    )?;
    l.done(
        "written",
        true,
        format!(
            "{} (verdict {}{})",
            d.paths.card.display(),
            card.verdict.as_str(),
            if card.ready_for_approval {
                ", ready for approval"
            } else {
                ", NOT ready for approval"
            }
        ),
    );
    Ok(())
}

/// `verify` over the whole store.
fn verify(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    let r = promotion::verify::verify(d.store()?, d.policies()?)?;
    l.done(
        if r.ok { "verified" } else { "NOT verified" },
        r.ok,
        match &r.first_bad {
            Some(p) => format!("first bad: {p}"),
            None => format!(
                "{} blobs, {} receipts, {} attestations, {} approvals, {} registry entries",
                r.blobs, r.receipts, r.attestations, r.approvals, r.entries
            ),
        },
    );
    Ok(())
}

/// Rolls the skill back to 1.0.0 (when the candidate was promoted).
fn rollback(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    if !d.promoted {
        l.done(
            "not run",
            false,
            "the candidate was not promoted, so there is nothing to roll back".to_owned(),
        );
        return Ok(());
    }
    match promotion::registry::rollback(
        d.store()?,
        DEMO_SKILL,
        None,
        DEMO_PROMOTER,
        promotion::approval::now_utc(),
    ) {
        Ok(done) => {
            let e = &done.entry;
            l.done(
                &format!("current {}", e.version),
                e.version == "1.0.0" && e.implementation_digest == d.baseline_digest,
                format!(
                    "{} {}; marked bad {}",
                    e.id(),
                    e.implementation_digest,
                    e.marked_bad.as_deref().unwrap_or("-")
                ),
            );
        }
        Err(ReviewError::Refused(r)) => l.done(&format!("refused {}", r.code), false, r.message),
        Err(ReviewError::Host(e)) => return Err(e.into()),
    }
    Ok(())
}

/// The registry's view of the skill: 1.0.0 current again, after a promotion.
fn registry(d: &mut Demo<'_>, l: &mut Lines<'_>) -> anyhow::Result<()> {
    let promoted = d.promoted;
    match promotion::registry::list(d.store()?) {
        Ok(skills) => {
            let view = skills.iter().find(|s| s.skill == DEMO_SKILL);
            let line = view
                .map(|s| {
                    let vs: Vec<String> = s
                        .versions
                        .iter()
                        .map(|v| format!("{} {}", v.version, v.status))
                        .collect();
                    format!(
                        "current {}; {}",
                        s.current.as_deref().unwrap_or("none"),
                        vs.join(", ")
                    )
                })
                .unwrap_or_else(|| "nothing promoted".to_owned());
            let current = view.and_then(|s| s.current.clone());
            l.done(
                &format!("current {}", current.as_deref().unwrap_or("none")),
                current.as_deref() == Some("1.0.0") && promoted,
                line,
            );
        }
        Err(ReviewError::Refused(r)) => l.done("refused", false, r.to_string()),
        Err(ReviewError::Host(e)) => return Err(e.into()),
    }
    Ok(())
}
