//! The hostile-input and fault campaign (issue 9) against the real `airlock` binary: SIGKILL at
//! many points of `submit` and `promote`, write failures (read-only store, full disk), two
//! processes at once on one store, tampering and forgery named by `verify`, and bad input at
//! every door. Every case is listed in RELIABILITY.md with what it observed.
//!
//! Declared as the `reliability` test of the `airlock` package (it needs
//! `CARGO_BIN_EXE_airlock`): `cargo test -p airlock --test reliability`. The bundled guests
//! must be built first (`cargo xtask build-guests`).
#![allow(
    clippy::type_complexity,
    clippy::new_without_default,
    reason = "test tables of closures and a scratch-dir fixture"
)]

mod bad_input;
mod crash;
mod doors;
mod fuzz_seeded;
mod load;
#[path = "../../fuzz/src/props.rs"]
mod props;
#[path = "../../fuzz/src/props_episode.rs"]
mod props_episode;
mod tamper;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

pub fn guest(name: &str) -> PathBuf {
    let p = root().join("guests/wasm").join(format!("{name}.wasm"));
    assert!(
        p.is_file(),
        "{} is missing: run `cargo xtask build-guests` first",
        p.display()
    );
    p
}

pub fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// `approve DIGEST --reviewer NAME --key KEY --expires WHEN` as owned arguments.
pub fn approve_args(digest: &str, reviewer: &str, key: &str, expires: &str) -> Vec<String> {
    [
        "approve",
        digest,
        "--reviewer",
        reviewer,
        "--key",
        key,
        "--expires",
        expires,
    ]
    .map(str::to_owned)
    .to_vec()
}

/// Borrowed views of owned arguments, for [`Env::run`].
pub fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

pub fn status(o: &Output) -> i32 {
    o.status.code().expect("exit status (not killed)")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn json(o: &Output) -> Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not one JSON document ({e}): {}\nstderr: {}",
            String::from_utf8_lossy(&o.stdout),
            stderr(o)
        )
    })
}

/// A usage or host error: exit 2 and exactly one line `airlock: …` on stderr, no panic.
#[track_caller]
pub fn assert_one_line_error(o: &Output, what: &str) -> String {
    let err = stderr(o);
    assert_eq!(status(o), 2, "{what}: want exit 2, stderr: {err}");
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "{what}: not one line: {err}"
    );
    assert!(err.starts_with("airlock: "), "{what}: {err}");
    assert!(!err.contains("panicked"), "{what}: {err}");
    err
}

/// A scratch directory with a policy set (the repository's plus the test-only demo reviewer
/// and submitters), the demo reviewer's key, the submitters' keys (mode 0600) and a store
/// path. Submissions are signed with `agent-7`'s key, so the demo reviewer is never the
/// submitter.
#[derive(Debug)]
pub struct Env {
    pub dir: tempfile::TempDir,
    pub policies: PathBuf,
    pub key: PathBuf,
    pub store: PathBuf,
}

pub const DEMO: &str = "promotion/tests/fixtures/reviewers";
/// The test submitters (`agent-7`, `agent-8`; `demo-reviewer` is one too, with its reviewer key).
pub const SUBMITTERS: &str = "promotion/tests/fixtures/submitters";

/// Copies a committed test key to `to` with mode 0600 (a checkout has them 0644, and `--key`
/// refuses a key others can read).
pub fn private_key_copy(from: &Path, to: &Path) {
    std::fs::copy(from, to).unwrap();
    std::fs::set_permissions(to, std::os::unix::fs::PermissionsExt::from_mode(0o600)).unwrap();
}

/// Held-out episodes in an [`Env::quick`] corpus.
pub const QUICK_EPISODES: usize = 4;

impl Env {
    pub fn new() -> Self {
        let dir = tempfile::tempdir().expect("tempdir");
        let policies = dir.path().join("policies");
        copy_policies(&policies, "");
        let key = dir.path().join("demo-reviewer.key");
        private_key_copy(&root().join(DEMO).join("demo-reviewer.key"), &key);
        for who in ["agent-7", "agent-8"] {
            private_key_copy(
                &root().join(SUBMITTERS).join(format!("{who}.key")),
                &dir.path().join(format!("{who}.key")),
            );
        }
        let store = dir.path().join("store");
        Self {
            dir,
            policies,
            key,
            store,
        }
    }

    /// [`Env::new`] with a small gate workload, for tests that run many submits (the crash
    /// campaign): the first [`QUICK_EPISODES`] held-out episodes and every counterexample are
    /// copied to `corpus/` in the scratch directory (the verbs' default corpus, since commands
    /// run there), and the property gate generates 8 cases. The gates and the store's write
    /// sequence are the same; only the replay and property workloads shrink.
    pub fn quick() -> Self {
        let env = Self::new();
        let held_out = env.dir.path().join("corpus/held-out");
        std::fs::create_dir_all(&held_out).unwrap();
        let mut episodes: Vec<PathBuf> = std::fs::read_dir(root().join("corpus/held-out"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect();
        episodes.sort();
        for p in episodes.iter().take(QUICK_EPISODES) {
            std::fs::copy(p, held_out.join(p.file_name().unwrap())).unwrap();
        }
        let cx = env.dir.path().join("corpus/counterexamples");
        std::fs::create_dir_all(&cx).unwrap();
        for e in std::fs::read_dir(root().join("corpus/counterexamples")).unwrap() {
            let p = e.unwrap().path();
            if p.is_file() {
                std::fs::copy(&p, cx.join(p.file_name().unwrap())).unwrap();
            }
        }
        let promotion = env.policies.join("promotion.toml");
        let text = std::fs::read_to_string(&promotion).unwrap();
        assert!(text.contains("cases = 256"), "promotion.toml changed");
        std::fs::write(&promotion, text.replace("cases = 256", "cases = 8")).unwrap();
        env
    }

    /// The key file of test submitter `who` (`agent-7`, `agent-8` or `demo-reviewer`).
    pub fn key_of(&self, who: &str) -> PathBuf {
        self.dir.path().join(format!("{who}.key"))
    }

    /// A command with this environment's policies, store and submitter key (`agent-7`).
    pub fn cmd(&self, args: &[&str]) -> Command {
        let mut c = Command::new(env!("CARGO_BIN_EXE_airlock"));
        c.args(args)
            .current_dir(self.dir.path())
            .env("AIRLOCK_POLICIES", &self.policies)
            .env("AIRLOCK_STORE", &self.store)
            .env("AIRLOCK_SUBMITTER_KEY", self.key_of("agent-7"))
            .env("AIRLOCK_ACTOR", "agent-7");
        c
    }

    pub fn run(&self, args: &[&str]) -> Output {
        self.cmd(args).output().expect("spawn airlock")
    }

    /// `airlock submit MODULE --skill ID --json`: the JSON report (exit 0 or 1).
    pub fn submit(&self, module: &Path, skill: &str) -> Value {
        self.submit_as(module, skill, "agent-7")
    }

    /// [`Env::submit`] signed with another submitter's key (and `AIRLOCK_ACTOR` set to that
    /// name, which grants nothing).
    pub fn submit_as(&self, module: &Path, skill: &str, actor: &str) -> Value {
        let o = self
            .cmd(&["submit", s(module), "--skill", skill, "--json"])
            .env("AIRLOCK_SUBMITTER_KEY", self.key_of(actor))
            .env("AIRLOCK_ACTOR", actor)
            .output()
            .expect("spawn airlock");
        assert!(
            matches!(status(&o), 0 | 1),
            "submit {skill}: {}",
            stderr(&o)
        );
        json(&o)
    }

    /// `airlock approve DIGEST` as the demo reviewer, valid for 8 hours.
    pub fn approve(&self, digest: &str) -> Output {
        self.run(&[
            "approve",
            digest,
            "--reviewer",
            "demo-reviewer",
            "--key",
            s(&self.key),
            "--expires",
            "8h",
            "--json",
        ])
    }

    /// Submits, approves and promotes `module` as `skill`; returns the module digest and
    /// whether it was promoted (a module the gates reject is recorded `rejected`, never
    /// promoted).
    pub fn promoted(&self, module: &Path, skill: &str) -> (String, bool) {
        let r = self.submit(module, skill);
        let digest = r["digest"].as_str().unwrap().to_owned();
        if r["status"] != "awaiting-review" {
            return (digest, false);
        }
        let a = self.approve(&digest);
        assert_eq!(status(&a), 0, "approve {skill}: {}", stderr(&a));
        let p = self.run(&["promote", &digest, "--json"]);
        assert_eq!(status(&p), 0, "promote {skill}: {}", stderr(&p));
        (digest, true)
    }

    /// `airlock verify --json`: must pass; returns the report.
    #[track_caller]
    pub fn verify_ok(&self, when: &str) -> Value {
        let o = self.run(&["verify", "--json"]);
        let r = json(&o);
        assert_eq!(
            status(&o),
            0,
            "{when}: verify failed: {:#}\nstderr: {}",
            r["problems"],
            stderr(&o)
        );
        assert_eq!(r["ok"], true, "{when}");
        r
    }

    /// `airlock verify --json` with exit 1; returns the report and its stderr line.
    #[track_caller]
    pub fn verify_bad(&self, when: &str) -> (Value, String) {
        let o = self.run(&["verify", "--json"]);
        assert_eq!(status(&o), 1, "{when}: verify passed: {}", stderr(&o));
        let r = json(&o);
        assert_eq!(r["ok"], false, "{when}");
        let err = stderr(&o);
        assert!(err.contains("first bad"), "{when}: {err}");
        (r, err)
    }

    pub fn snapshot(&self) -> Snapshot {
        Snapshot::of(&self.store)
    }
}

/// Copies the repository's policies to `to`, with the demo reviewer, the test submitters (and
/// `extra`) appended to `authority.toml`.
pub fn copy_policies(to: &Path, extra: &str) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(root().join("policies")).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, to.join(p.file_name().unwrap())).unwrap();
    }
    let demo = std::fs::read_to_string(root().join(DEMO).join("demo-reviewer.toml")).unwrap();
    let submitters =
        std::fs::read_to_string(root().join(SUBMITTERS).join("submitters.toml")).unwrap();
    let authority = to.join("authority.toml");
    let text = std::fs::read_to_string(&authority).unwrap();
    std::fs::write(&authority, format!("{text}\n{demo}\n{submitters}\n{extra}")).unwrap();
}

/// What a store holds, read straight from its files: the candidate manifests listed in
/// `index.json` and the registry lines.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Snapshot {
    pub candidates: BTreeSet<String>,
    pub log: Vec<String>,
}

impl Snapshot {
    pub fn of(store: &Path) -> Self {
        let mut candidates = BTreeSet::new();
        if let Ok(text) = std::fs::read_to_string(store.join("index.json")) {
            let index: Value = serde_json::from_str(&text).expect("index.json is JSON");
            for m in index["manifests"].as_array().unwrap() {
                if m["annotations"]["dev.airlock.kind"] == "candidate" {
                    candidates.insert(m["digest"].as_str().unwrap().to_owned());
                }
            }
        }
        let log = std::fs::read_to_string(store.join("registry.jsonl"))
            .map(|t| t.lines().map(str::to_owned).collect())
            .unwrap_or_default();
        Self { candidates, log }
    }

    /// `later` keeps everything in `self` (no lost candidate, the registry is an extension)
    /// and adds at most `max_new` candidates and `max_new` registry lines.
    #[track_caller]
    pub fn assert_kept_in(&self, later: &Snapshot, max_new: usize, when: &str) {
        let lost: Vec<_> = self.candidates.difference(&later.candidates).collect();
        assert!(lost.is_empty(), "{when}: candidates lost: {lost:?}");
        assert!(
            later.candidates.len() <= self.candidates.len() + max_new,
            "{when}: {} new candidates",
            later.candidates.len() - self.candidates.len()
        );
        assert!(
            later.log.starts_with(&self.log),
            "{when}: registry lines changed or lost ({} before, {} after)",
            self.log.len(),
            later.log.len()
        );
        assert!(
            later.log.len() <= self.log.len() + max_new,
            "{when}: registry grew by {}",
            later.log.len() - self.log.len()
        );
    }
}

/// `verify`'s counts agree with the files: every candidate and registry line is counted.
#[track_caller]
pub fn assert_counts(r: &Value, snap: &Snapshot, when: &str) {
    assert_eq!(
        r["candidates"].as_u64().unwrap() as usize,
        snap.candidates.len(),
        "{when}: candidates"
    );
    assert_eq!(
        r["entries"].as_u64().unwrap() as usize,
        snap.log.len(),
        "{when}: registry entries"
    );
}

#[test]
fn the_binary_and_guests_are_there() {
    // A cheap guard so a missing guest fails with the instruction, not deep in a campaign.
    for g in ["baseline_fsm", "candidate_planner", "echo"] {
        guest(g);
    }
    let o = Command::new(env!("CARGO_BIN_EXE_airlock"))
        .arg("--version")
        .output()
        .unwrap();
    assert_eq!(status(&o), 0);
}
