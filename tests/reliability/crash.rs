//! Crash safety (SIGKILL of the real binary mid-write), write failures and two writers at once.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use crate::{Env, assert_counts, assert_one_line_error, guest, json, s, status, stderr};

/// When to SIGKILL a running `airlock`.
#[derive(Clone, Copy, Debug)]
enum KillAt {
    /// After this long (spread over the measured duration of the operation).
    After(Duration),
    /// As soon as the process has created its `n`-th distinct temporary file in the store
    /// (`.tmp-<pid>-…`, the first step of every atomic write): inside the write sequence.
    TmpFile(usize),
}

#[derive(Debug)]
enum Ended {
    /// SIGKILLed while running.
    Killed,
    /// Finished before the kill point.
    Exited(#[allow(dead_code, reason = "kept for the Debug output of a failing case")] ExitStatus),
}

fn tmp_files(store: &Path, pid: u32, seen: &mut HashSet<String>) {
    let prefix = format!(".tmp-{pid}-");
    for dir in ["", "blobs/sha256", "keys"] {
        let Ok(rd) = std::fs::read_dir(store.join(dir)) else {
            continue;
        };
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with(&prefix) {
                seen.insert(format!("{dir}/{name}"));
            }
        }
    }
}

fn run_and_kill(mut cmd: Command, store: &Path, at: KillAt) -> Ended {
    let mut child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn airlock");
    let pid = child.id();
    let started = Instant::now();
    let mut seen = HashSet::new();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            return Ended::Exited(st);
        }
        let due = match at {
            KillAt::After(d) => started.elapsed() >= d,
            KillAt::TmpFile(n) => {
                tmp_files(store, pid, &mut seen);
                seen.len() >= n
            }
        };
        if due {
            // std's `kill` is SIGKILL on Unix: no destructor, no flush, no unlock.
            child.kill().expect("SIGKILL");
            let st = child.wait().unwrap();
            if st.code().is_some() {
                // It exited on its own just before the signal landed.
                return Ended::Exited(st);
            }
            return Ended::Killed;
        }
        if matches!(at, KillAt::After(_)) {
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}

/// The kill schedule of attempt `i`: even attempts at a time offset spread (by a fixed
/// stride, so neighbouring attempts land far apart) over `span`, odd ones at the k-th
/// temporary file, k = 1..=`tmp_files`.
fn kill_point(i: usize, span: Duration, tmp_files: usize) -> KillAt {
    if i.is_multiple_of(2) {
        let slot = (i / 2 * 37) % 50;
        KillAt::After(span.mul_f64(slot as f64 / 50.0))
    } else {
        KillAt::TmpFile(1 + (i / 2) % tmp_files)
    }
}

/// Temporary files a submit's write sequence goes through that the schedule aims at (blobs,
/// index, per recording), and a promote's (registry line, head, index).
const SUBMIT_TMP_FILES: usize = 12;
const PROMOTE_TMP_FILES: usize = 4;

/// Kills per verb: 50 by hand (RELIABILITY.md §1); `AIRLOCK_CRASH_KILLS=N` samples fewer
/// (`.ci/run` sets 24: the schedule's first points, the same for every run, which still reach
/// every one of a submit's 12 temporary files).
fn kills_per_verb() -> usize {
    match std::env::var("AIRLOCK_CRASH_KILLS") {
        Ok(v) => v
            .parse()
            .ok()
            .filter(|n| *n > 0)
            .unwrap_or_else(|| panic!("AIRLOCK_CRASH_KILLS=`{v}`: expected a positive integer")),
        Err(_) => 50,
    }
}
const MAX_ATTEMPTS_PER_VERB: usize = 160;

/// Kills `airlock submit` and `airlock promote` with SIGKILL at >= 100 points in all and after
/// each requires: `verify` passes, its counts match the files, no earlier candidate or registry
/// line is lost or changed, at most one new candidate (submit) or entry (promote) appeared,
/// and the store keeps working (the next operation succeeds on it).
///
/// The submits are of the promoted module again as new versions of the same skill: the gates
/// reject those (a new version must beat the promoted one; the same module does not), so the
/// whole gate sequence runs and is killed at varied points. Each promote is of a module the
/// gates pass: the baseline as the first version of a fresh skill (compared with the hand-off
/// floor), approved before the kill.
#[test]
fn sigkill_during_submit_and_promote_loses_nothing_and_leaves_no_partial_entry() {
    let env = Env::quick();
    let module = guest("baseline_fsm");
    let kills = kills_per_verb();
    eprintln!("{kills} kills per verb (AIRLOCK_CRASH_KILLS)");

    // Measure one uninterrupted submit and promote; they also give the store its key and a
    // first registry entry that every later check must keep.
    let r = env.submit(&module, "planner@0.1.0");
    assert_eq!(
        r["status"], "awaiting-review",
        "the baseline beats the hand-off floor"
    );
    let first = r["digest"].as_str().unwrap().to_owned();
    assert_eq!(status(&env.approve(&first)), 0);
    let t = Instant::now();
    let p = env.run(&["promote", &first]);
    let promote_span = t.elapsed().max(Duration::from_millis(20));
    assert_eq!(status(&p), 0, "{}", stderr(&p));
    let t = Instant::now();
    let r = env.submit(&module, "planner@0.2.0");
    let submit_span = t.elapsed();
    assert_eq!(
        r["status"], "rejected",
        "the promoted module again does not beat itself"
    );
    env.verify_ok("after the setup");

    // submit
    let mut killed_submit = 0;
    let mut attempts = 0;
    while killed_submit < kills && attempts < MAX_ATTEMPTS_PER_VERB {
        let before = env.snapshot();
        let skill = format!("planner@1.{attempts}.0");
        let at = kill_point(attempts, submit_span, SUBMIT_TMP_FILES);
        let ended = run_and_kill(
            env.cmd(&["submit", s(&module), "--skill", &skill]),
            &env.store,
            at,
        );
        let when = format!("submit {skill} {at:?} {ended:?}");
        if attempts % 10 == 0 {
            eprintln!("{when}: {killed_submit} killed so far");
        }
        if let Ended::Killed = ended {
            killed_submit += 1;
        }
        let after = env.snapshot();
        before.assert_kept_in(&after, 1, &when);
        let r = env.verify_ok(&when);
        assert_counts(&r, &after, &when);
        attempts += 1;
    }
    let submit_attempts = attempts;

    // promote: an approved candidate waits; a new one is made when a promote went through.
    let mut pending: Option<String> = None;
    let mut killed_promote = 0;
    let mut promoted_during = 0;
    let mut attempts = 0;
    let mut next_version = 0;
    while killed_promote < kills && attempts < MAX_ATTEMPTS_PER_VERB {
        let d = match &pending {
            Some(d) => d.clone(),
            None => {
                let skill = format!("planner-{next_version}@1.0.0");
                next_version += 1;
                let r = env.submit(&module, &skill);
                assert_eq!(r["status"], "awaiting-review", "{skill}");
                let d = r["digest"].as_str().unwrap().to_owned();
                let a = env.approve(&d);
                assert_eq!(status(&a), 0, "{}", stderr(&a));
                pending = Some(d.clone());
                d
            }
        };
        let before = env.snapshot();
        let at = kill_point(attempts, promote_span, PROMOTE_TMP_FILES);
        let ended = run_and_kill(env.cmd(&["promote", &d]), &env.store, at);
        let when = format!("promote {d} {at:?} {ended:?}");
        if attempts % 10 == 0 {
            eprintln!("{when}: {killed_promote} killed so far");
        }
        if let Ended::Killed = ended {
            killed_promote += 1;
        }
        let after = env.snapshot();
        before.assert_kept_in(&after, 1, &when);
        let r = env.verify_ok(&when);
        assert_counts(&r, &after, &when);
        if after.log.len() > before.log.len() {
            assert!(after.log.last().unwrap().contains(&d), "{when}");
            promoted_during += 1;
            pending = None;
        }
        attempts += 1;
    }

    // A store being created: kill the first submit into an empty directory, then a plain
    // submit into the same directory must work (an interrupted init is finished, not refused).
    let mut killed_init = 0;
    for i in 0..12 {
        let fresh = env.dir.path().join(format!("fresh-{i}"));
        let at = if i % 2 == 0 {
            KillAt::After(submit_span.mul_f64(f64::from(i) / 12.0))
        } else {
            KillAt::TmpFile(1 + (i as usize) / 2)
        };
        let mut c = env.cmd(&["submit", s(&module), "--skill", "planner@1.0.0"]);
        c.env("AIRLOCK_STORE", &fresh);
        let ended = run_and_kill(c, &fresh, at);
        if let Ended::Killed = ended {
            killed_init += 1;
        }
        let o = env
            .cmd(&["submit", s(&module), "--skill", "planner@1.0.0", "--json"])
            .env("AIRLOCK_STORE", &fresh)
            .output()
            .unwrap();
        assert!(
            matches!(status(&o), 0 | 1),
            "init {at:?} {ended:?}: the store cannot be used: {}",
            stderr(&o)
        );
        let v = env
            .cmd(&["verify", "--json"])
            .env("AIRLOCK_STORE", &fresh)
            .output()
            .unwrap();
        assert_eq!(status(&v), 0, "init {at:?} {ended:?}: {}", stderr(&v));
        assert_eq!(json(&v)["candidates"], 1, "init {at:?} {ended:?}");
    }

    // The store still works after all that: a full submit → approve → promote goes through.
    let before = env.snapshot();
    // A fresh skill: on the quick corpus's few episodes the candidate only ties the baseline.
    let (_, ok) = env.promoted(&guest("candidate_planner"), "final@1.0.0");
    assert!(ok, "the candidate beats the hand-off floor");
    let after = env.snapshot();
    before.assert_kept_in(&after, 1, "final promote");
    assert_eq!(after.log.len(), before.log.len() + usize::from(ok));
    let r = env.verify_ok("at the end");
    assert_counts(&r, &after, "at the end");
    eprintln!(
        "crash campaign: submit {killed_submit} killed of {submit_attempts} (span {submit_span:?}); \
         promote {killed_promote} killed of {attempts}, {promoted_during} went through (span {promote_span:?}); \
         store init {killed_init} killed of 12; final store {} candidates, {} registry entries",
        after.candidates.len(),
        after.log.len()
    );
    assert!(
        killed_submit + killed_promote >= 2 * kills,
        "only {killed_submit} + {killed_promote} kills landed while airlock ran"
    );
}

// ---- write failures ----

/// How to run a shell script in a private mount namespace (`unshare -m` as root, else a user
/// namespace), or `None` when this machine allows neither.
fn mount_namespace() -> Option<Vec<&'static str>> {
    for prefix in [&["unshare", "-m", "--"][..], &["unshare", "-Urm", "--"][..]] {
        let ok = Command::new(prefix[0])
            .args(&prefix[1..])
            .args(["sh", "-c", "d=$(mktemp -d) && mount -t tmpfs -o size=64k tmpfs \"$d\" && umount \"$d\" && rmdir \"$d\""])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if ok {
            return Some(prefix.to_vec());
        }
    }
    None
}

/// Runs `script` (sh) in a private mount namespace with the environment's variables and
/// `AIRLOCK` set to the binary.
fn in_namespace(env: &Env, ns: &[&str], script: &str) -> std::process::Output {
    Command::new(ns[0])
        .args(&ns[1..])
        .args(["sh", "-c", script])
        .env("AIRLOCK", env!("CARGO_BIN_EXE_airlock"))
        .env("AIRLOCK_POLICIES", &env.policies)
        .env("AIRLOCK_SUBMITTER_KEY", env.key_of("agent-7"))
        .env("AIRLOCK_ACTOR", "agent-7")
        .env("S", &env.store)
        .env("OUT", env.dir.path())
        .output()
        .expect("spawn unshare")
}

fn out_file(env: &Env, name: &str) -> String {
    std::fs::read_to_string(env.dir.path().join(name))
        .unwrap_or_else(|e| panic!("{name}: {e}"))
        .trim_end()
        .to_owned()
}

/// What the tree takes on a tmpfs: every file and directory rounded up to whole 4 KiB pages.
fn tree_size(p: &Path) -> u64 {
    const PAGE: u64 = 4096;
    let mut n = PAGE;
    for e in std::fs::read_dir(p).unwrap().flatten() {
        let m = e.metadata().unwrap();
        n += if m.is_dir() {
            tree_size(&e.path())
        } else {
            m.len().div_ceil(PAGE) * PAGE
        };
    }
    n
}

fn no_temp_files(p: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(p).unwrap().flatten() {
        if e.file_type().unwrap().is_dir() {
            out.extend(no_temp_files(&e.path()));
        } else if e.file_name().to_string_lossy().starts_with(".tmp-") {
            out.push(e.path());
        }
    }
    out
}

/// A store on a read-only mount: submit, approve and promote each fail with exit 2 and one
/// line naming the write that failed; `verify` still passes on the read-only store; nothing
/// changed. A store on a full filesystem (a tmpfs just larger than the store): submit fails
/// with exit 2 and one line (`No space left on device`), leaves no temporary file, and the
/// store verifies with the same candidates.
#[test]
fn write_failures_give_one_line_and_leave_the_store_valid() {
    let Some(ns) = mount_namespace() else {
        panic!(
            "this test needs a private mount namespace (`unshare -m` as root or `unshare -Urm`); \
             neither works here"
        );
    };
    let env = Env::new();
    let module = guest("baseline_fsm");
    let r = env.submit(&module, "planner@1.0.0");
    let digest = r["digest"].as_str().unwrap().to_owned();
    if r["status"] == "awaiting-review" {
        assert_eq!(status(&env.approve(&digest)), 0);
    }
    let before = env.snapshot();
    env.verify_ok("before");

    // Read-only.
    let key = s(&env.key);
    let script = format!(
        r#"mount --bind "$S" "$S" && mount -o remount,bind,ro "$S" || exit 99
"$AIRLOCK" submit {m} --skill planner@1.1.0 --store "$S" 2>"$OUT/submit.err" >/dev/null; echo $? >"$OUT/submit.rc"
"$AIRLOCK" approve {digest} --reviewer demo-reviewer --key {key} --expires 8h --store "$S" 2>"$OUT/approve.err" >/dev/null; echo $? >"$OUT/approve.rc"
"$AIRLOCK" promote {digest} --store "$S" 2>"$OUT/promote.err" >/dev/null; echo $? >"$OUT/promote.rc"
"$AIRLOCK" verify --store "$S" 2>"$OUT/verify.err" >/dev/null; echo $? >"$OUT/verify.rc"
"#,
        m = s(&module)
    );
    let o = in_namespace(&env, &ns, &script);
    assert!(o.status.success(), "namespace script: {}", stderr(&o));
    for verb in ["submit", "approve", "promote"] {
        let (rc, err) = (
            out_file(&env, &format!("{verb}.rc")),
            out_file(&env, &format!("{verb}.err")),
        );
        eprintln!("read-only store, {verb}: exit {rc}: {err}");
        assert_eq!(rc, "2", "{verb} on a read-only store: {err}");
        assert_eq!(err.lines().count(), 1, "{verb}: {err}");
        assert!(err.starts_with("airlock: "), "{verb}: {err}");
        assert!(err.contains("Read-only file system"), "{verb}: {err}");
    }
    assert_eq!(
        out_file(&env, "verify.rc"),
        "0",
        "{}",
        out_file(&env, "verify.err")
    );
    let after = env.snapshot();
    assert_eq!(before, after, "a read-only store changed");
    env.verify_ok("after the read-only attempts");

    // Full disk: a tmpfs with room for the store and 64 KiB more; the next module is ~430 KiB.
    let size_k = tree_size(&env.store) / 1024 + 64;
    let script = format!(
        r#"d="$OUT/full" && mkdir -p "$d" && mount -t tmpfs -o size={size_k}k tmpfs "$d" || exit 99
cp -a "$S" "$d/store" || exit 98
"$AIRLOCK" submit {m} --skill planner@2.0.0 --store "$d/store" 2>"$OUT/full-submit.err" >/dev/null; echo $? >"$OUT/full-submit.rc"
"$AIRLOCK" verify --store "$d/store" --json >"$OUT/full-verify.json" 2>"$OUT/full-verify.err"; echo $? >"$OUT/full-verify.rc"
find "$d/store" -name '.tmp-*' >"$OUT/full-tmp"
cp "$d/store/index.json" "$OUT/full-index.json"
"#,
        m = s(&guest("candidate_planner"))
    );
    let o = in_namespace(&env, &ns, &script);
    assert!(o.status.success(), "namespace script: {}", stderr(&o));
    let err = out_file(&env, "full-submit.err");
    eprintln!(
        "full disk ({size_k} KiB tmpfs), submit: exit {}: {err}",
        out_file(&env, "full-submit.rc")
    );
    assert_eq!(out_file(&env, "full-submit.rc"), "2", "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert_eq!(
        out_file(&env, "full-verify.rc"),
        "0",
        "{}",
        out_file(&env, "full-verify.json")
    );
    assert_eq!(
        out_file(&env, "full-tmp"),
        "",
        "temporary files left on the full disk"
    );
    let index: serde_json::Value =
        serde_json::from_str(&out_file(&env, "full-index.json")).unwrap();
    let on_full: std::collections::BTreeSet<String> = index["manifests"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| m["annotations"]["dev.airlock.kind"] == "candidate")
        .map(|m| m["digest"].as_str().unwrap().to_owned())
        .collect();
    assert_eq!(
        on_full, before.candidates,
        "the full disk lost or added a candidate"
    );
    assert!(no_temp_files(&env.store).is_empty());
}

/// An unwritable file inside an otherwise writable store (the index replaced by a directory,
/// so it can be neither read nor renamed over): the verbs that need the index (submit, verify)
/// give one line, exit 2, nothing else touched. `registry` reads only the registry log and its
/// chain, which are intact: it lists (here: nothing promoted) and exits 0.
#[test]
fn an_unusable_index_is_one_line_not_a_panic() {
    let env = Env::new();
    env.submit(&guest("echo"), "echo_planner@0.1.0");
    let index = env.store.join("index.json");
    let saved = std::fs::read(&index).unwrap();
    std::fs::remove_file(&index).unwrap();
    std::fs::create_dir(&index).unwrap();
    for args in [
        vec!["submit", s(&guest("echo")), "--skill", "echo_planner@0.2.0"],
        vec!["verify"],
    ] {
        let o = env.run(&args);
        assert_one_line_error(&o, &format!("{args:?}"));
    }
    let o = env.run(&["registry", "--json"]);
    assert_eq!(status(&o), 0, "registry: {}", stderr(&o));
    assert_eq!(json(&o)["skills"], serde_json::json!([]), "registry");
    std::fs::remove_dir(&index).unwrap();
    std::fs::write(&index, saved).unwrap();
    env.verify_ok("index restored");
}

// ---- two writers ----

/// Two processes at once against one store, each submitting, approving and promoting its own
/// versions of the same skill: the store lock serializes them; no update is lost; the chain is
/// valid and every promoted digest is in it exactly once.
#[test]
fn two_processes_submit_and_promote_at_once() {
    let env = Env::new();
    // The store exists first (its creation is not what is raced here).
    env.submit(&guest("echo"), "echo_planner@0.1.0");
    const EACH: usize = 6;
    let results: Vec<Vec<(String, String, bool)>> = std::thread::scope(|sc| {
        let handles: Vec<_> = [("baseline_fsm", 5), ("candidate_planner", 6)]
            .into_iter()
            .map(|(g, major)| {
                let env = &env;
                sc.spawn(move || {
                    let module = guest(g);
                    (0..EACH)
                        .map(|i| {
                            let skill = format!("planner@{major}.{i}.0");
                            let r = env.submit(&module, &skill);
                            let d = r["digest"].as_str().unwrap().to_owned();
                            let mut promoted = false;
                            if r["status"] == "awaiting-review" {
                                let a = env.approve(&d);
                                assert_eq!(status(&a), 0, "{skill}: {}", stderr(&a));
                                let p = env.run(&["promote", &d, "--json"]);
                                assert_eq!(status(&p), 0, "{skill}: {}", stderr(&p));
                                assert_eq!(json(&p)["promoted"], true);
                                promoted = true;
                            }
                            (skill, d, promoted)
                        })
                        .collect()
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let snap = env.snapshot();
    let r = env.verify_ok("after two writers");
    assert_counts(&r, &snap, "after two writers");
    assert_eq!(snap.candidates.len(), 1 + 2 * EACH, "a submission was lost");
    let promoted: Vec<&(String, String, bool)> =
        results.iter().flatten().filter(|(_, _, p)| *p).collect();
    assert_eq!(snap.log.len(), promoted.len(), "a promotion was lost");
    for (skill, _, _) in &promoted {
        let version = skill.split_once('@').unwrap().1;
        let n = snap
            .log
            .iter()
            .filter(|l| l.contains(&format!("\"version\":\"{version}\"")))
            .count();
        assert_eq!(n, 1, "{skill} is in the registry {n} times");
    }
    // Each entry's `prev` is the hash of the line before (verify checked it; so does this).
    for (i, w) in snap.log.windows(2).enumerate() {
        let e: serde_json::Value = serde_json::from_str(&w[1]).unwrap();
        assert_eq!(e["seq"], i as u64 + 1);
        assert_eq!(
            e["prev"].as_str().unwrap(),
            policy::Digest::of(w[0].as_bytes()).to_string()
        );
    }
    eprintln!(
        "two writers: {} candidates, {} registry entries, verify ok",
        snap.candidates.len(),
        snap.log.len()
    );
}
