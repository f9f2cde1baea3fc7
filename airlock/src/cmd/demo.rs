//! `airlock demo [--keep DIR]`: the whole promotion path on the bundled guests, the built-in
//! policies and the corpus, in a store that is kept: `./airlock-demo/` by default (an earlier
//! demo there is replaced), or `--keep DIR` (new or empty). Every path it prints exists after
//! it exits, so the review card can be opened and the store inspected.
//!
//! 1. a demo reviewer key and a demo submitter key (`keygen`) and a policies directory: the
//!    policies in force plus that reviewer and that submitter in `authority.toml` (every submission
//!    below is signed with the submitter key);
//! 2. `baseline_fsm` submitted as `tabletop-planner@1.0.0`, approved by the demo reviewer and
//!    promoted;
//! 3. `candidate_planner` submitted as `tabletop-planner@1.1.0` with the FSM as its baseline;
//! 4. every `flawed_*` guest submitted and refused, naming the gate that refused it, and an
//!    approval of one of them refused (`gate-not-passed`);
//! 5. the candidate's review card written as HTML;
//! 6. the candidate approved (the reviewer is not the submitter), promoted, `verify`, rolled
//!    back to 1.0.0, `registry`, `verify` again.
//!
//! Every step calls the library function its verb calls (no subprocess). Each step has an
//! expected result; the demo exits 0 only when every step did what it should, 1 when one did
//! not (said on its line, never hidden: a candidate that does not beat the baseline is refused
//! and the demo says so), 2 when the guests or corpus are missing or the store cannot be
//! written.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use serde::Serialize;

use crate::{Global, Verdict};

/// The skill every demo version is a version of.
pub const DEMO_SKILL: &str = "tabletop-planner";
/// The demo reviewer's name in the generated `authority.toml`.
pub const DEMO_REVIEWER: &str = "demo-reviewer";
/// The registered submitter whose generated key signs every submission (never the reviewer).
pub const DEMO_SUBMITTER: &str = "demo-submitter";
/// The actor that promotes and rolls back.
pub const DEMO_PROMOTER: &str = "demo-promoter";

/// Arguments of `airlock demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Write the store, policies, keys and review card to DIR (created; must be new or empty)
    /// instead of `./airlock-demo/`, which is created or, when it holds an earlier demo,
    /// replaced. Both are kept after the demo exits.
    #[arg(long, value_name = "DIR")]
    pub keep: Option<PathBuf>,
    /// Where the bundled guest modules are (default: `guests/wasm` here, else the source tree's).
    #[arg(long, value_name = "DIR")]
    pub guests: Option<PathBuf>,
}

/// One step and what came of it.
#[derive(Clone, Debug, Serialize)]
pub struct Step {
    /// Step name (`submit-baseline`, `approve-candidate` …).
    pub step: String,
    /// What it should do (`accepted`, `refused` …).
    pub expected: String,
    /// What it did.
    pub result: String,
    /// True when `result` is what was expected.
    pub ok: bool,
    /// One line of detail (digest, gate, refusal code …).
    pub detail: String,
}

/// The demo's summary document (`--json`).
#[derive(Debug, Serialize)]
pub struct Summary {
    /// True when every step did what it should.
    pub ok: bool,
    /// The working directory (absolute; `./airlock-demo/` unless `--keep DIR`).
    pub dir: PathBuf,
    /// True: `dir` is kept after the demo exits (always, since `./airlock-demo/` became the
    /// default; the field stays for readers of the summary).
    pub kept: bool,
    /// The store.
    pub store: PathBuf,
    /// The policies directory written.
    pub policies: PathBuf,
    /// The demo reviewer's key file.
    pub reviewer_key: PathBuf,
    /// The demo submitter's key file (`airlock submit --key`).
    pub submitter_key: PathBuf,
    /// The candidate's review card (HTML), when written.
    pub review_card: Option<PathBuf>,
    /// The candidate's module digest (`airlock review` it with `--store` and `--policies`).
    pub candidate_digest: String,
    /// The baseline's module digest.
    pub baseline_digest: String,
    /// Every step in order.
    pub steps: Vec<Step>,
}

/// `explicit` when given and a directory, else [`super::checkout_dir`] of `rel` when that is one.
fn locate(explicit: Option<&Path>, rel: &str) -> Option<PathBuf> {
    let p = explicit.map_or_else(|| super::checkout_dir(rel), Path::to_owned);
    p.is_dir().then_some(p)
}

/// The bundled guests directory, or a usage error saying how to build them.
pub fn guests_dir(explicit: Option<&Path>) -> anyhow::Result<PathBuf> {
    let dir = locate(explicit, "guests/wasm");
    let dir = match dir {
        Some(d) if d.join("baseline_fsm.wasm").is_file() => d,
        _ => bail!(
            "the bundled guests are not built (no guests/wasm/baseline_fsm.wasm): run `cargo xtask build-guests` in the checkout, or give --guests DIR"
        ),
    };
    Ok(dir)
}

struct Demo<'a> {
    g: &'a Global,
    steps: Vec<Step>,
}

impl Demo<'_> {
    fn step(&mut self, step: &str, expected: &str, result: &str, ok: bool, detail: String) {
        if !self.g.json {
            outln!(
                "{:<4} {:<34} {:<22} {}",
                if ok { "ok" } else { "FAIL" },
                step,
                result,
                detail
            );
        }
        self.steps.push(Step {
            step: step.to_owned(),
            expected: expected.to_owned(),
            result: result.to_owned(),
            ok,
            detail,
        });
    }
}

/// Where the demo writes when `--keep` is not given (relative to the current directory).
pub const DEFAULT_DIR: &str = "airlock-demo";

/// The file that marks a directory as one `airlock demo` wrote (so a later demo may replace it).
const MARKER: &str = ".airlock-demo";

/// Everything a demo writes in its directory: a directory holding only these (and the marker)
/// is an earlier demo's, which the default directory may replace.
const WRITES: [&str; 6] = [
    "store",
    "policies",
    "demo-reviewer.key",
    "demo-submitter.key",
    CARD_FILE,
    "summary.json",
];

/// The candidate's review card, in the demo directory.
const CARD_FILE: &str = "review-tabletop-planner-1.1.0.html";

/// The names in `dir` (empty when it does not exist).
fn entries(dir: &Path) -> anyhow::Result<Vec<String>> {
    if !dir.exists() {
        return Ok(Vec::new());
    }
    let mut names = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("cannot read `{}`", dir.display()))? {
        let e = e.with_context(|| format!("cannot read `{}`", dir.display()))?;
        names.push(e.file_name().to_string_lossy().into_owned());
    }
    names.sort();
    Ok(names)
}

/// The working directory, created, absolute. `--keep DIR` must be new or empty; the default
/// `./airlock-demo/` may also hold an earlier demo (its marker and only what a demo writes),
/// which is removed first. Anything else there is left alone and refused.
fn workdir(keep: Option<&Path>) -> anyhow::Result<PathBuf> {
    workdir_or(keep, Path::new(DEFAULT_DIR))
}

/// [`workdir`] with `default` for `./airlock-demo/`.
fn workdir_or(keep: Option<&Path>, default: &Path) -> anyhow::Result<PathBuf> {
    let dir = keep.unwrap_or(default);
    let names = entries(dir)?;
    if !names.is_empty() {
        let earlier = names.iter().any(|n| n == MARKER)
            && names
                .iter()
                .all(|n| n == MARKER || WRITES.contains(&n.as_str()));
        if keep.is_some() {
            bail!(
                "`{}` is not empty: --keep needs a new or empty directory",
                dir.display()
            );
        }
        if !earlier {
            bail!(
                "`{}` exists and is not an earlier demo's directory (it holds `{}`): remove it, \
                 or give --keep DIR for a new or empty directory",
                dir.display(),
                names.first().map(String::as_str).unwrap_or_default()
            );
        }
        for n in &names {
            let p = dir.join(n);
            let removed = if p.is_dir() && !p.is_symlink() {
                std::fs::remove_dir_all(&p)
            } else {
                std::fs::remove_file(&p)
            };
            removed
                .with_context(|| format!("cannot remove the earlier demo's `{}`", p.display()))?;
        }
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create `{}`", dir.display()))?;
    std::fs::write(
        dir.join(MARKER),
        "written by `airlock demo`; a later `airlock demo` replaces this directory\n",
    )
    .with_context(|| format!("cannot write `{}`", dir.join(MARKER).display()))?;
    std::fs::canonicalize(dir).with_context(|| format!("cannot resolve `{}`", dir.display()))
}

/// Writes the policies in force plus the demo reviewer (every risk class of the registry) to
/// `dir`, and returns them loaded from there.
fn write_policies(
    g: &Global,
    dir: &Path,
    reviewer_key_hex: &str,
    submitter_key_hex: &str,
) -> anyhow::Result<(policy::Policies, promotion::SourcePolicy)> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create `{}`", dir.display()))?;
    let base = super::load_policies(g)?;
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
                 [[reviewer]]\nname = \"{DEMO_REVIEWER}\"\npublic_key = \"{reviewer_key_hex}\"\nrisk_classes = [{}]\n\
                 \n# Added by `airlock demo`: the submitter (the generating agent), its key generated for this run only.\n\
                 [[submitter]]\nname = \"{DEMO_SUBMITTER}\"\npublic_key = \"{submitter_key_hex}\"\n",
                quoted.join(", ")
            ));
        }
        std::fs::write(dir.join(name), text)
            .with_context(|| format!("cannot write `{}`", dir.join(name).display()))?;
    }
    std::fs::write(dir.join("guest-deny.toml"), &source_policy.deny_toml)
        .context("cannot write guest-deny.toml")?;
    let policies = policy::Policies::load(dir).context("the demo policies do not validate")?;
    Ok((policies, source_policy))
}

/// Submits `module` as `skill` exactly as `airlock submit` does ([`gates::submit`]: intake,
/// then every post-intake gate), against `baseline` when given.
fn submit(
    store: &Path,
    module: &Path,
    skill: &str,
    ctx: &promotion::SubmitContext<'_>,
    corpus: &Path,
    baseline: Option<&Path>,
) -> anyhow::Result<gates::Submission> {
    let skill = promotion::SkillId::parse(skill)?;
    let inputs = gates::Inputs {
        corpus: corpus.join("held-out"),
        counterexamples: corpus.join("counterexamples"),
        baseline: baseline.map(Path::to_path_buf),
        seed: None,
        save_counterexamples: None,
    };
    Ok(gates::submit(store, module, &skill, ctx, &inputs)?)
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

/// The gates that must catch each flawed guest (one of them at least must refuse it): the
/// replays of the held-out and counterexample corpora and the property tests.
const CATCHING_GATES: [&str; 3] = ["held-out-replay", "counterexample-replay", "property-tests"];

/// Runs the demo.
pub fn run(g: &Global, a: &DemoArgs) -> anyhow::Result<Verdict> {
    let guests = guests_dir(a.guests.as_deref())?;
    // `corpus/` here (held-out and counterexamples), else the copy built into the binary.
    let corpus_source = crate::corpus::default_dir("corpus", "a `corpus/` directory")?;
    let corpus = corpus_source.path().to_path_buf();
    let dir = workdir(a.keep.as_deref())?;
    let store_path = dir.join("store");
    let policies_dir = dir.join("policies");
    let key_path = dir.join("demo-reviewer.key");
    let mut d = Demo {
        g,
        steps: Vec::new(),
    };
    if !g.json {
        outln!("demo in {}", dir.display());
    }

    // Reviewer key and policies.
    let key = promotion::attest::generate_key()?;
    promotion::attest::write_key_file(&key_path, &key)?;
    let key_hex = promotion::attest::key_hex(&key.verifying_key());
    d.step(
        "keygen",
        "written",
        "written",
        true,
        format!("{} ({})", key_path.display(), key_hex),
    );
    let submitter_key_path = dir.join("demo-submitter.key");
    let submitter_key = promotion::attest::generate_key()?;
    promotion::attest::write_key_file(&submitter_key_path, &submitter_key)?;
    let submitter_hex = promotion::attest::key_hex(&submitter_key.verifying_key());
    d.step(
        "submitter keygen",
        "written",
        "written",
        true,
        format!(
            "{} ({}, submitter `{DEMO_SUBMITTER}`)",
            submitter_key_path.display(),
            submitter_hex
        ),
    );
    let (policies, source_policy) = write_policies(g, &policies_dir, &key_hex, &submitter_hex)?;
    d.step(
        "policies",
        "valid",
        "valid",
        true,
        format!(
            "{} ({} + reviewer `{DEMO_REVIEWER}` + submitter `{DEMO_SUBMITTER}`)",
            policies_dir.display(),
            if g.policies.is_some() {
                "--policies"
            } else {
                "built-in"
            }
        ),
    );
    let submitter = promotion::Submitter::authenticate(&policies, submitter_key)
        .map_err(|r| anyhow::anyhow!("the demo submitter is not registered: {r}"))?;
    let ctx = promotion::SubmitContext::new(&policies, &source_policy, &submitter);
    let now = promotion::approval::now_utc();
    let expires_at = promotion::approval::parse_expiry("2h", now)?;
    let approve = |digest: &str, store: &promotion::Store, stage: promotion::stage::Stage| {
        let req = promotion::approval::ApproveRequest {
            digest,
            reviewer: DEMO_REVIEWER,
            key: &key,
            expires_at,
            risk_classes: Vec::new(),
            now: promotion::approval::now_utc(),
            stage,
        };
        promotion::approval::approve(store, &policies, &req)
    };

    // 1.0.0: the baseline FSM, approved and promoted.
    let baseline_id = format!("{DEMO_SKILL}@1.0.0");
    // No baseline module: the gates compare it against the hand-off floor.
    let base = submit(
        &store_path,
        &guests.join("baseline_fsm.wasm"),
        &baseline_id,
        &ctx,
        &corpus,
        None,
    )?;
    let base_ok = base.status == promotion::Status::AwaitingReview;
    d.step(
        "submit baseline_fsm",
        "awaiting-review",
        base.status.as_str(),
        base_ok,
        format!(
            "{baseline_id} {} ({} gates){}",
            base.digest.as_deref().unwrap_or("-"),
            base.gates.len(),
            first_refusal(&base)
                .map(|r| format!("; {r}"))
                .unwrap_or_default()
        ),
    );
    let store = promotion::Store::open(&store_path)?;
    let base_digest = base.digest.clone().unwrap_or_default();
    approve_and_promote(
        &mut d,
        &store,
        &policies,
        "baseline",
        &base_digest,
        promotion::stage::Stage::Replay,
        &approve,
    )?;

    // 1.1.0: the candidate, against the FSM.
    let cand_id = format!("{DEMO_SKILL}@1.1.0");
    let cand = submit(
        &store_path,
        &guests.join("candidate_planner.wasm"),
        &cand_id,
        &ctx,
        &corpus,
        Some(&guests.join("baseline_fsm.wasm")),
    )?;
    let cand_ok = cand.status == promotion::Status::AwaitingReview;
    d.step(
        "submit candidate_planner",
        "awaiting-review",
        cand.status.as_str(),
        cand_ok,
        format!(
            "{cand_id} {} ({} gates){}",
            cand.digest.as_deref().unwrap_or("-"),
            cand.gates.len(),
            first_refusal(&cand)
                .map(|r| format!("; refused: {r}"))
                .unwrap_or_default()
        ),
    );
    let cand_digest = cand.digest.clone().unwrap_or_default();

    // Shadow mode: the candidate beside the promoted 1.0.0 over the bundled request log.
    shadow_step(&mut d, &store, &policies, &corpus, &guests, &cand_digest)?;

    // Every flawed guest: refused at a gate; approving one is refused.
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
    let mut first_flawed: Option<String> = None;
    for path in &flawed {
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("flawed")
            .to_owned();
        let id = format!("{DEMO_SKILL}@1.1.0-{}", stem.replace('_', "-"));
        let s = submit(&store_path, path, &id, &ctx, &corpus, None)?;
        let refused = refused_gates(&s);
        let caught = refused.iter().any(|g| CATCHING_GATES.contains(&g.as_str()));
        let ok = s.status == promotion::Status::Rejected && caught;
        d.step(
            &format!("submit {stem}"),
            "rejected",
            s.status.as_str(),
            ok,
            match first_refusal(&s) {
                Some(r) => format!("refused by [{}]; first: {r}", refused.join(", ")),
                None => format!("no gate refused it ({} gates ran)", s.gates.len()),
            },
        );
        if first_flawed.is_none() && s.recorded.is_some() {
            first_flawed = s.digest.clone();
        }
    }
    match &first_flawed {
        Some(digest) => match approve(digest, &store, promotion::stage::Stage::Replay) {
            Err(promotion::approval::ReviewError::Refused(r)) => d.step(
                "approve a flawed guest",
                "refused gate-not-passed",
                &format!("refused {}", r.code),
                r.code == "gate-not-passed",
                r.message.clone(),
            ),
            Ok(done) => d.step(
                "approve a flawed guest",
                "refused gate-not-passed",
                "approved",
                false,
                format!(
                    "approval {} was written for a flawed guest",
                    done.approval.approval_id
                ),
            ),
            Err(promotion::approval::ReviewError::Host(e)) => return Err(e.into()),
        },
        None => d.step(
            "approve a flawed guest",
            "refused gate-not-passed",
            "not run",
            false,
            "no flawed guest was recorded in the store".to_owned(),
        ),
    }

    // The candidate's review card.
    let card_path = dir.join(CARD_FILE);
    let card = super::review::card(&policies, &store_path, &cand_digest, Some(&card_path))?;
    d.step(
        "review card",
        "written",
        "written",
        true,
        format!(
            "{} (verdict {}{})",
            card_path.display(),
            card.verdict.as_str(),
            if card.ready_for_approval {
                ", ready for approval"
            } else {
                ", NOT ready for approval"
            }
        ),
    );

    // Approve, promote, verify, roll back, list, verify.
    let promoted = approve_and_promote(
        &mut d,
        &store,
        &policies,
        "candidate",
        &cand_digest,
        promotion::stage::Stage::Shadow,
        &approve,
    )?;
    verify_step(&mut d, &store, &policies, "verify")?;
    if promoted {
        match promotion::registry::rollback(
            &store,
            DEMO_SKILL,
            None,
            DEMO_PROMOTER,
            promotion::approval::now_utc(),
        ) {
            Ok(done) => {
                let e = &done.entry;
                d.step(
                    "rollback tabletop-planner",
                    "current 1.0.0",
                    &format!("current {}", e.version),
                    e.version == "1.0.0" && e.implementation_digest == base_digest,
                    format!(
                        "{} {}; marked bad {}",
                        e.id(),
                        e.implementation_digest,
                        e.marked_bad.as_deref().unwrap_or("-")
                    ),
                );
            }
            Err(promotion::approval::ReviewError::Refused(r)) => d.step(
                "rollback tabletop-planner",
                "current 1.0.0",
                &format!("refused {}", r.code),
                false,
                r.message,
            ),
            Err(promotion::approval::ReviewError::Host(e)) => return Err(e.into()),
        }
    } else {
        d.step(
            "rollback tabletop-planner",
            "current 1.0.0",
            "not run",
            false,
            "the candidate was not promoted, so there is nothing to roll back".to_owned(),
        );
    }
    match promotion::registry::list(&store) {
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
            d.step(
                "registry",
                "current 1.0.0",
                &format!("current {}", current.as_deref().unwrap_or("none")),
                current.as_deref() == Some("1.0.0") && promoted,
                line,
            );
        }
        Err(promotion::approval::ReviewError::Refused(r)) => {
            d.step("registry", "current 1.0.0", "refused", false, r.to_string())
        }
        Err(promotion::approval::ReviewError::Host(e)) => return Err(e.into()),
    }
    verify_step(&mut d, &store, &policies, "verify again")?;

    let ok = d.steps.iter().all(|s| s.ok);
    let summary = Summary {
        ok,
        dir: dir.clone(),
        kept: true,
        store: store_path,
        policies: policies_dir,
        reviewer_key: key_path,
        submitter_key: submitter_key_path,
        review_card: Some(card_path.clone()),
        candidate_digest: cand_digest.clone(),
        baseline_digest: base_digest.clone(),
        steps: d.steps,
    };
    let doc = serde_json::to_value(&summary).context("cannot encode the summary")?;
    let summary_path = dir.join("summary.json");
    std::fs::write(
        &summary_path,
        serde_json::to_vec_pretty(&doc).context("cannot encode the summary")?,
    )
    .with_context(|| format!("cannot write `{}`", summary_path.display()))?;
    if g.json {
        super::print_json(&doc)?;
    } else {
        let failed: Vec<&str> = summary
            .steps
            .iter()
            .filter(|s| !s.ok)
            .map(|s| s.step.as_str())
            .collect();
        if ok {
            outln!("demo ok: every step did what it should");
        } else {
            outln!("demo FAILED at: {}", failed.join(", "));
        }
        outln!("review card {}", card_path.display());
        outln!(
            "kept in {} (e.g. `airlock verify --store {} --policies {}`; summary.json is the \
             --json summary)",
            dir.display(),
            summary.store.display(),
            summary.policies.display()
        );
    }
    Ok(if ok { Verdict::Pass } else { Verdict::Fail })
}

/// Approve then promote `digest`; both are expected to succeed. Returns whether it was
/// promoted.
fn approve_and_promote(
    d: &mut Demo<'_>,
    store: &promotion::Store,
    policies: &policy::Policies,
    what: &str,
    digest: &str,
    stage: promotion::stage::Stage,
    approve: &dyn Fn(
        &str,
        &promotion::Store,
        promotion::stage::Stage,
    )
        -> Result<promotion::approval::Approved, promotion::approval::ReviewError>,
) -> anyhow::Result<bool> {
    match approve(digest, store, stage) {
        Ok(done) => d.step(
            &format!("approve {what}"),
            "approved",
            "approved",
            true,
            format!(
                "{} by {} for [{}] at stage {} until {}",
                done.approval.approval_id,
                done.approval.reviewer,
                done.approval.risk_classes.join(", "),
                done.approval.stage,
                done.approval.expires_at
            ),
        ),
        Err(promotion::approval::ReviewError::Refused(r)) => {
            d.step(
                &format!("approve {what}"),
                "approved",
                &format!("refused {}", r.code),
                false,
                r.message,
            );
            d.step(
                &format!("promote {what}"),
                "promoted",
                "not run",
                false,
                "no approval".to_owned(),
            );
            return Ok(false);
        }
        Err(promotion::approval::ReviewError::Host(e)) => return Err(e.into()),
    }
    match promotion::registry::promote(
        store,
        policies,
        digest,
        DEMO_PROMOTER,
        promotion::approval::now_utc(),
    ) {
        Ok(done) => {
            let e = &done.entry;
            d.step(
                &format!("promote {what}"),
                "promoted",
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
            Ok(true)
        }
        Err(promotion::approval::ReviewError::Refused(r)) => {
            d.step(
                &format!("promote {what}"),
                "promoted",
                &format!("refused {}", r.code),
                false,
                r.message,
            );
            Ok(false)
        }
        Err(promotion::approval::ReviewError::Host(e)) => Err(e.into()),
    }
}

/// The bundled request log the demo shadows the candidate on.
pub const DEMO_REQUEST_LOG: &str = "request-logs/cell.jsonl";

fn shadow_step(
    d: &mut Demo<'_>,
    store: &promotion::Store,
    policies: &policy::Policies,
    corpus: &Path,
    guests: &Path,
    cand_digest: &str,
) -> anyhow::Result<()> {
    let log_path = corpus.join(DEMO_REQUEST_LOG);
    let log_bytes = std::fs::read(&log_path)
        .with_context(|| format!("cannot read the request log `{}`", log_path.display()))?;
    let text = std::str::from_utf8(&log_bytes).context("the request log is not UTF-8")?;
    let entries = replay::shadow::read_log(text)
        .with_context(|| format!("invalid request log `{}`", log_path.display()))?;
    let Some(candidate) = store.find_candidate(cand_digest)? else {
        d.step(
            "shadow candidate_planner",
            "pass",
            "not run",
            false,
            "the candidate is not in the store".to_owned(),
        );
        return Ok(());
    };
    let promoted = gates::compare::promoted(store, DEMO_SKILL).map_err(anyhow::Error::msg)?;
    let Some(reference) = promoted else {
        d.step(
            "shadow candidate_planner",
            "pass",
            "not run",
            false,
            format!("no promoted version of {DEMO_SKILL} to shadow against"),
        );
        return Ok(());
    };
    let wasm = std::fs::read(guests.join("candidate_planner.wasm"))
        .context("cannot read the candidate module")?;
    let name = reference.0.clone();
    let done = super::shadow::shadow_run(
        policies,
        &entries,
        &promotion::store::sha256(&log_bytes),
        &wasm,
        (&name, reference.1),
        Some((store, &candidate)),
    )?;
    let r = &done.report;
    let ok = done.receipt.verdict == promotion::Verdict::Pass
        && r.shadow_hardware_command_count == 0
        && done.recorded.is_some();
    d.step(
        "shadow candidate_planner",
        "pass",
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

fn verify_step(
    d: &mut Demo<'_>,
    store: &promotion::Store,
    policies: &policy::Policies,
    name: &str,
) -> anyhow::Result<()> {
    let r = promotion::verify::verify(store, policies)?;
    d.step(
        name,
        "verified",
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_directory_is_created_replaced_when_it_is_a_demos_and_refused_otherwise() {
        let tmp = tempfile::tempdir().unwrap();
        let default = tmp.path().join("airlock-demo");
        let dir = workdir_or(None, &default).unwrap();
        assert!(dir.is_absolute());
        assert!(dir.join(MARKER).is_file());
        // What an earlier demo left is replaced.
        std::fs::create_dir_all(dir.join("store/blobs")).unwrap();
        std::fs::write(dir.join(CARD_FILE), "old card").unwrap();
        let again = workdir_or(None, &default).unwrap();
        assert_eq!(again, dir);
        assert_eq!(entries(&dir).unwrap(), [MARKER]);
        // Anything a demo does not write is left alone and refused.
        std::fs::write(dir.join("notes.txt"), "mine").unwrap();
        let e = workdir_or(None, &default).unwrap_err().to_string();
        assert!(e.contains("is not an earlier demo's directory"), "{e}");
        assert!(e.contains("--keep DIR"), "{e}");
        assert_eq!(
            std::fs::read_to_string(dir.join("notes.txt")).unwrap(),
            "mine"
        );
        // A directory without the marker is not a demo's, whatever it holds.
        let other = tmp.path().join("other");
        std::fs::create_dir_all(other.join("store")).unwrap();
        assert!(workdir_or(None, &other).is_err());
        assert!(other.join("store").is_dir());
        // --keep DIR must be new or empty, even when it holds an earlier demo.
        let e = workdir_or(Some(&dir), &default).unwrap_err().to_string();
        assert!(e.contains("--keep needs a new or empty directory"), "{e}");
        let fresh = workdir_or(Some(&tmp.path().join("new/kept")), &default).unwrap();
        assert!(fresh.join(MARKER).is_file());
    }
}
