//! The demo as a table of steps: the whole promotion path on the bundled guests, the built-in
//! policies and the corpus, in a store that is kept (`./airlock-demo/` by default, an earlier
//! demo there replaced, or a new or empty `--keep DIR`).
//!
//! [`steps::STEPS`] is the table: each [`Entry`] names a step, says what it should do and
//! holds the action that does it (keys, policies, the submissions, shadow mode, the review card,
//! approve, promote, verify, roll back). [`run`] runs the table in order over one [`Demo`] (what
//! the steps share: the directory, the policies, the store, the digests so far), hands each
//! [`Step`] to the caller as it completes and writes `summary.json`. `airlock demo`
//! (`cmd/demo/mod.rs`) prints the lines and the summary.
//!
//! Every step calls the library function its verb calls (no subprocess), the reviewer's and the
//! submitter's keys read from their key files as `approve --key` and `submit --key` read them.
//! An action's `Err` is a host error (exit 2); a step that did not do what it should is a line
//! with `ok: false` (exit 1), never hidden.

mod steps;

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use serde::Serialize;

use crate::verb::Global;

pub use steps::STEPS;

/// The skill every demo version is a version of.
pub const DEMO_SKILL: &str = "tabletop-planner";
/// The demo reviewer's name in the generated `authority.toml`.
pub const DEMO_REVIEWER: &str = "demo-reviewer";
/// The registered submitter whose generated key signs every submission (never the reviewer).
pub const DEMO_SUBMITTER: &str = "demo-submitter";
/// The actor that promotes and rolls back.
pub const DEMO_PROMOTER: &str = "demo-promoter";
/// The bundled request log the demo shadows the candidate on.
pub const DEMO_REQUEST_LOG: &str = "request-logs/cell.jsonl";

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

/// A finished demo: its summary, and the summary as the JSON document written to
/// `summary.json` (and printed by `--json`).
#[derive(Debug)]
pub struct Finished {
    /// The summary.
    pub summary: Summary,
    /// [`Finished::summary`] as a JSON value.
    pub document: serde_json::Value,
}

/// One row of the table: a step's name, what it should do, and the action that does it.
#[derive(Debug)]
pub struct Entry {
    /// The step's name (an entry run once per flawed guest names each line after its guest).
    pub step: &'static str,
    /// What it should do (`written`, `awaiting-review`, `refused gate-not-passed` …).
    pub expected: &'static str,
    /// Does it and says what came of it on [`Lines`] (one line, or one per guest). `Err` is a
    /// host error: the demo stops there.
    pub action: fn(&mut Demo<'_>, &mut Lines<'_>) -> anyhow::Result<()>,
}

/// Where an action says what came of its entry: each call is one [`Step`], handed to the
/// caller of [`run`] as it is made.
pub struct Lines<'a> {
    entry: &'a Entry,
    steps: &'a mut Vec<Step>,
    on_step: &'a mut dyn FnMut(&Step),
}

impl Lines<'_> {
    /// The entry's line: what it did, whether that is what it should do, one line of detail.
    pub fn done(&mut self, result: &str, ok: bool, detail: String) {
        let step = self.entry.step;
        self.named(step, result, ok, detail);
    }

    /// A line named `step` with the entry's expectation (an entry run once per guest).
    pub fn named(&mut self, step: &str, result: &str, ok: bool, detail: String) {
        let s = Step {
            step: step.to_owned(),
            expected: self.entry.expected.to_owned(),
            result: result.to_owned(),
            ok,
            detail,
        };
        (self.on_step)(&s);
        self.steps.push(s);
    }
}

/// The files the demo writes, all in its directory.
#[derive(Debug)]
pub struct Paths {
    /// The directory (absolute).
    pub dir: PathBuf,
    /// The store.
    pub store: PathBuf,
    /// The policies directory.
    pub policies: PathBuf,
    /// The demo reviewer's key file.
    pub reviewer_key: PathBuf,
    /// The demo submitter's key file.
    pub submitter_key: PathBuf,
    /// The candidate's review card.
    pub card: PathBuf,
}

/// What the steps share: where the demo reads and writes, and what the steps so far made.
pub struct Demo<'g> {
    g: &'g Global,
    /// The bundled guest modules.
    guests: PathBuf,
    /// `corpus/` here, or the copy built into the binary (kept alive for the whole demo).
    corpus: crate::corpus::Located,
    /// Where everything is written.
    pub paths: Paths,
    /// The reviewer's public key (hex), once generated.
    reviewer_hex: String,
    /// The submitter's public key (hex), once generated.
    submitter_hex: String,
    /// The demo policies and guest policy, once written.
    policies: Option<(policy::Policies, promotion::SourcePolicy)>,
    /// When every demo approval expires (RFC 3339: two hours after the policies were written).
    expires: String,
    /// The submitter, authenticated at the first submission.
    submitter: Option<promotion::Submitter>,
    /// The store, opened after the first submission made it.
    store: Option<promotion::Store>,
    /// The baseline's module digest, once submitted.
    baseline_digest: String,
    /// The candidate's module digest, once submitted.
    candidate_digest: String,
    /// The last approve step wrote its approval (so its promote step runs).
    approved: bool,
    /// The last promote step promoted (after the candidate's: whether there is a rollback).
    promoted: bool,
    /// The first flawed guest recorded in the store (its approval must be refused).
    first_flawed: Option<String>,
}

impl std::fmt::Debug for Demo<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Demo")
            .field("guests", &self.guests)
            .field("paths", &self.paths)
            .finish_non_exhaustive()
    }
}

impl<'g> Demo<'g> {
    /// The demo's inputs found and its directory made: the guests (`--guests`, else
    /// `guests/wasm` here or in the source tree), the corpus (`corpus/` here, else the
    /// built-in copy), the directory ([`workdir`]). Nothing else is written yet.
    pub fn prepare(
        g: &'g Global,
        keep: Option<&Path>,
        guests: Option<&Path>,
    ) -> anyhow::Result<Demo<'g>> {
        let guests = guests_dir(guests)?;
        let corpus = crate::corpus::default_dir("corpus", "a `corpus/` directory")?;
        let dir = workdir(keep)?;
        Ok(Demo {
            g,
            guests,
            corpus,
            paths: Paths {
                store: dir.join("store"),
                policies: dir.join("policies"),
                reviewer_key: dir.join("demo-reviewer.key"),
                submitter_key: dir.join("demo-submitter.key"),
                card: dir.join(CARD_FILE),
                dir,
            },
            reviewer_hex: String::new(),
            submitter_hex: String::new(),
            policies: None,
            expires: String::new(),
            submitter: None,
            store: None,
            baseline_digest: String::new(),
            candidate_digest: String::new(),
            approved: false,
            promoted: false,
            first_flawed: None,
        })
    }

    /// The corpus directory (held-out episodes, counterexamples, request logs).
    fn corpus(&self) -> &Path {
        self.corpus.path()
    }

    /// The demo policies (written by the `policies` step).
    fn policies(&self) -> anyhow::Result<&policy::Policies> {
        self.policies
            .as_ref()
            .map(|(p, _)| p)
            .context("the demo policies were not written")
    }

    /// The store (opened once the first submission made it).
    fn store(&self) -> anyhow::Result<&promotion::Store> {
        self.store.as_ref().context("the store is not open")
    }
}

/// Runs every entry of [`STEPS`] in order over `demo`, handing each step to `on_step` as it
/// completes, then writes `summary.json` in the demo directory.
pub fn run(demo: &mut Demo<'_>, on_step: &mut dyn FnMut(&Step)) -> anyhow::Result<Finished> {
    let mut steps = Vec::new();
    for entry in &STEPS {
        let mut lines = Lines {
            entry,
            steps: &mut steps,
            on_step: &mut *on_step,
        };
        (entry.action)(demo, &mut lines)?;
    }
    let p = &demo.paths;
    let summary = Summary {
        ok: steps.iter().all(|s| s.ok),
        dir: p.dir.clone(),
        kept: true,
        store: p.store.clone(),
        policies: p.policies.clone(),
        reviewer_key: p.reviewer_key.clone(),
        submitter_key: p.submitter_key.clone(),
        review_card: Some(p.card.clone()),
        candidate_digest: demo.candidate_digest.clone(),
        baseline_digest: demo.baseline_digest.clone(),
        steps,
    };
    let document = serde_json::to_value(&summary).context("cannot encode the summary")?;
    let summary_path = p.dir.join("summary.json");
    std::fs::write(
        &summary_path,
        serde_json::to_vec_pretty(&document).context("cannot encode the summary")?,
    )
    .with_context(|| format!("cannot write `{}`", summary_path.display()))?;
    Ok(Finished { summary, document })
}

/// `explicit` when given and a directory, else [`crate::cmd::checkout_dir`] of `rel` when that
/// is one.
fn locate(explicit: Option<&Path>, rel: &str) -> Option<PathBuf> {
    let p = explicit.map_or_else(|| crate::cmd::checkout_dir(rel), Path::to_owned);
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
