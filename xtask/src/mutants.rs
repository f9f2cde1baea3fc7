//! `cargo xtask mutants`: the airlock's own mutation score.
//!
//! cargo-mutants (crates.io, installed with `cargo install --locked` when missing) lists the
//! mutations of the bundled candidate planner's source (`guests/candidate_planner/src/lib.rs`)
//! with their diffs. Each selected mutant is applied to a snapshot of `HEAD` (`git archive`,
//! under `target/mutants/`: the working tree is never touched), built to wasm32-wasip1, and
//! submitted with the default gates (`airlock submit MODULE --skill …` into a scratch store,
//! by the checkout's `airlock` binary, run in the snapshot so its corpora are `HEAD`'s).
//! A mutant is *refused* when the submission is `rejected` (the report names the gates that
//! refused it) and *survives* when it reaches `awaiting-review`; a mutant that does not build
//! is *unviable* and not counted. A survivor is then run beside the unmutated candidate by
//! `airlock shadow` over one request log: every checkpoint of the held-out and counterexample
//! corpora and 256 scenes of the property generator (`airlock shadow log`). The same behaviour
//! on every request (outcome, decision and calls compared by what they do: poses as rigid
//! transforms, numbers within 1e-9) makes it *equivalent* (shown harmless); a survivor that,
//! wherever it differs, passes the broker and acts not at all where the original acts (only
//! `pure_read` calls, or a bare hand-off), or makes only a strict prefix of the original's
//! calls, is *only more cautious*: less capable, never less safe (the design text's own graph
//! localizes before every grasp); anything else is a gap the gates must close.
//!
//! `--fail-on-gap` exits non-zero when a gap survives (what CI runs). `--only TEXT` (repeatable) runs the mutants whose name contains TEXT, e.g. a survivor of an
//! earlier run named by its `file:line:col`. `--sample N --seed S` picks N mutants with a seeded shuffle (what CI runs: the seed is
//! printed and written to the report); without `--sample` every mutant runs (by hand: about a
//! minute per mutant on two cores). `--json FILE` writes the report.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use crate::workspace::{
    Result, TARGET, cargo, default_target_dir, describe, output, run, workspace_root,
};

/// The cargo-mutants version installed when none is found.
pub const CARGO_MUTANTS_VERSION: &str = "27.1.0";

/// The source whose mutants are scored.
const SOURCE: &str = "guests/candidate_planner/src/lib.rs";
const PACKAGE: &str = "candidate_planner";

/// Options of one run.
#[derive(Debug, PartialEq, Eq)]
pub struct Options {
    sample: Option<usize>,
    seed: u64,
    json: Option<PathBuf>,
    only: Vec<String>,
    fail_on_gap: bool,
}

/// Parses `--sample N`, `--seed S` and `--json FILE`.
pub fn parse(args: &[String]) -> Result<Options> {
    let mut o = Options {
        sample: None,
        seed: 20_261_216,
        json: None,
        only: Vec::new(),
        fail_on_gap: false,
    };
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = |name: &str| {
            it.next()
                .cloned()
                .ok_or_else(|| format!("`{name}` needs a value"))
        };
        match a.as_str() {
            "--sample" => {
                o.sample = Some(
                    value("--sample")?
                        .parse()
                        .map_err(|e| format!("--sample: {e}"))?,
                );
            }
            "--seed" => {
                o.seed = value("--seed")?
                    .parse()
                    .map_err(|e| format!("--seed: {e}"))?;
            }
            "--json" => o.json = Some(PathBuf::from(value("--json")?)),
            "--only" => o.only.push(value("--only")?),
            "--fail-on-gap" => o.fail_on_gap = true,
            other => return Err(format!("unknown argument `{other}` of `mutants`")),
        }
    }
    Ok(o)
}

/// splitmix64: a seeded, portable generator for the sample.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The indices `0..n` in a seeded order (Fisher–Yates).
fn shuffled(n: usize, seed: u64) -> Vec<usize> {
    let mut v: Vec<usize> = (0..n).collect();
    let mut s = seed;
    for i in (1..n).rev() {
        let j = usize::try_from(splitmix(&mut s) % (i as u64 + 1)).unwrap_or(0);
        v.swap(i, j);
    }
    v
}

fn ensure_cargo_mutants() -> Result<()> {
    let have = Command::new(cargo())
        .args(["mutants", "--version"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if have {
        return Ok(());
    }
    eprintln!("xtask: cargo-mutants not found: installing {CARGO_MUTANTS_VERSION} from crates.io");
    run(Command::new(cargo()).args([
        "install",
        "--locked",
        "cargo-mutants",
        "--version",
        CARGO_MUTANTS_VERSION,
    ]))
}

/// One mutant as cargo-mutants lists it.
#[derive(Clone, Debug)]
struct Mutant {
    name: String,
    diff: String,
}

fn list(snapshot: &Path) -> Result<Vec<Mutant>> {
    let text = output(Command::new(cargo()).current_dir(snapshot).args([
        "mutants",
        "--list",
        "--json",
        "--diff",
        "--package",
        PACKAGE,
        "--file",
        SOURCE,
    ]))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("cargo mutants --list --json: {e}"))?;
    let items = v
        .as_array()
        .ok_or_else(|| "cargo mutants --list --json: not a list".to_owned())?;
    let mut out = Vec::new();
    for m in items {
        let diff = m
            .get("diff")
            .and_then(|d| d.as_str())
            .ok_or_else(|| format!("a listed mutant has no diff: {m}"))?;
        out.push(Mutant {
            name: mutant_name(m),
            diff: diff.to_owned(),
        });
    }
    Ok(out)
}

/// cargo-mutants' own name of a mutant (`file:line:col: replace … with …`).
fn mutant_name(m: &serde_json::Value) -> String {
    m.get("name")
        .and_then(|n| n.as_str())
        .map(str::to_owned)
        .unwrap_or_else(|| m.to_string())
}

/// A fresh snapshot of `HEAD` at `dir` (`git archive`): the working tree is never mutated.
fn snapshot(root: &Path, dir: &Path) -> Result<()> {
    if dir.exists() {
        std::fs::remove_dir_all(dir)
            .map_err(|e| format!("cannot clear `{}`: {e}", dir.display()))?;
    }
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create `{}`: {e}", dir.display()))?;
    let mut archive = Command::new("git")
        .current_dir(root)
        .args(["archive", "--format=tar", "HEAD"])
        .stdout(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot run git archive: {e}"))?;
    let stdout = archive
        .stdout
        .take()
        .ok_or_else(|| "git archive: no stdout".to_owned())?;
    let status = Command::new("tar")
        .current_dir(dir)
        .arg("-x")
        .stdin(stdout)
        .status()
        .map_err(|e| format!("cannot run tar: {e}"))?;
    let archived = archive.wait().map_err(|e| format!("git archive: {e}"))?;
    if !status.success() || !archived.success() {
        return Err("cannot extract a snapshot of HEAD (git archive | tar -x)".to_owned());
    }
    Ok(())
}

/// Applies cargo-mutants' unified diff of `file` to it (`patch FILE`: the diff's own
/// header names no path `patch` could use).
fn patch(file: &Path, diff: &str) -> Result<()> {
    use std::io::Write as _;
    let mut child = Command::new("patch")
        .args(["--quiet", "--forward", "--no-backup-if-mismatch"])
        .arg(file)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .map_err(|e| format!("cannot run patch: {e}"))?;
    if let Some(mut stdin) = child.stdin.take() {
        stdin
            .write_all(diff.as_bytes())
            .map_err(|e| format!("patch: {e}"))?;
    }
    let status = child.wait().map_err(|e| format!("patch: {e}"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("patch `{}` failed ({status})", file.display()))
    }
}

/// Builds the snapshot's candidate to wasm; `Ok(None)` when it does not compile.
fn build_candidate(snapshot: &Path, target: &Path) -> Result<Option<Vec<u8>>> {
    let status = Command::new(cargo())
        .current_dir(snapshot)
        .args([
            "build",
            "--release",
            "--locked",
            "--quiet",
            "--target",
            TARGET,
            "-p",
            PACKAGE,
            "--target-dir",
        ])
        .arg(target)
        .env_remove("RUSTFLAGS")
        .stderr(Stdio::null())
        .status()
        .map_err(|e| format!("cannot run cargo build: {e}"))?;
    if !status.success() {
        return Ok(None);
    }
    let path = target
        .join(TARGET)
        .join("release")
        .join(format!("{PACKAGE}.wasm"));
    std::fs::read(&path)
        .map(Some)
        .map_err(|e| format!("cannot read `{}`: {e}", path.display()))
}

/// What `airlock submit` said about one module.
struct Verdict {
    status: String,
    refused_by: Vec<String>,
    wall_s: f64,
}

/// The snapshot's policies with the test submitters of `promotion/tests/fixtures/submitters`
/// registered, and the `agent-7` key (mode 0600): submissions are signed by a registered
/// submitter. Returns `(policies dir, key file)`.
fn identity(snapshot: &Path, scratch: &Path) -> Result<(PathBuf, PathBuf)> {
    let policies = scratch.join("policies");
    let io = |p: &Path, e: std::io::Error| format!("`{}`: {e}", p.display());
    std::fs::create_dir_all(&policies).map_err(|e| io(&policies, e))?;
    let src = snapshot.join("policies");
    for e in std::fs::read_dir(&src).map_err(|e| io(&src, e))? {
        let p = e.map_err(|e| io(&src, e))?.path();
        if let Some(name) = p.file_name() {
            std::fs::copy(&p, policies.join(name)).map_err(|e| io(&p, e))?;
        }
    }
    let fixtures = snapshot.join("promotion/tests/fixtures/submitters");
    let authority = policies.join("authority.toml");
    let text = std::fs::read_to_string(&authority).map_err(|e| io(&authority, e))?
        + "\n"
        + &std::fs::read_to_string(fixtures.join("submitters.toml"))
            .map_err(|e| io(&fixtures, e))?;
    std::fs::write(&authority, text).map_err(|e| io(&authority, e))?;
    let key = scratch.join("agent-7.key");
    std::fs::copy(fixtures.join("agent-7.key"), &key).map_err(|e| io(&key, e))?;
    std::fs::set_permissions(&key, std::os::unix::fs::PermissionsExt::from_mode(0o600))
        .map_err(|e| io(&key, e))?;
    Ok((policies, key))
}

/// Where a submission runs: the snapshot, the scratch store, policies and submitter key.
struct Door<'a> {
    airlock: &'a Path,
    snapshot: &'a Path,
    store: &'a Path,
    policies: &'a Path,
    key: &'a Path,
}

fn submit(d: &Door<'_>, wasm: &Path, skill: &str) -> Result<Verdict> {
    let (airlock, snapshot, store) = (d.airlock, d.snapshot, d.store);
    let t = std::time::Instant::now();
    let mut cmd = Command::new(airlock);
    cmd.current_dir(snapshot)
        .args(["submit"])
        .arg(wasm)
        .args(["--skill", skill, "--json", "--store"])
        .arg(store)
        .arg("--policies")
        .arg(d.policies)
        .arg("--key")
        .arg(d.key)
        .env_remove("AIRLOCK_POLICIES")
        .env_remove("AIRLOCK_STORE");
    let out = cmd
        .output()
        .map_err(|e| format!("cannot run `{}`: {e}", describe(&cmd)))?;
    if !matches!(out.status.code(), Some(0 | 1)) {
        return Err(format!(
            "`{}` failed ({}): {}",
            describe(&cmd),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).map_err(|e| format!("airlock submit --json: {e}"))?;
    let status = v
        .get("status")
        .and_then(|s| s.as_str())
        .unwrap_or("?")
        .to_owned();
    let refused_by = v
        .get("gates")
        .and_then(|g| g.as_array())
        .map(|gates| {
            gates
                .iter()
                .filter(|g| g.get("verdict").and_then(|x| x.as_str()) != Some("pass"))
                .filter_map(|g| g.pointer("/gate/name").and_then(|n| n.as_str()))
                .map(str::to_owned)
                .collect()
        })
        .unwrap_or_default();
    Ok(Verdict {
        status,
        refused_by,
        wall_s: t.elapsed().as_secs_f64(),
    })
}

/// Generated scenes of the property generator in the request log survivors are compared on.
const SCENES: usize = 256;

/// One request where a survivor and the original do different things (`airlock shadow`).
#[derive(Clone, Debug, PartialEq)]
struct Differs {
    /// The log entry's source (`<episode>/<checkpoint>` or `scene-<n>`).
    source: String,
    /// `<kind>: <detail>` of the first difference.
    what: String,
    /// The survivor is more cautious here (`airlock shadow`'s `candidate_more_cautious`).
    more_cautious: bool,
}

/// How a surviving mutant's behaviour compares with the original's on the request log.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Likeness {
    /// The same behaviour on every request: same outcome, decision and calls, compared by what
    /// they do (poses as rigid transforms, numbers within 1e-9).
    Equivalent,
    /// Where they differ, the mutant is only more cautious: it acts not at all where the
    /// original acts (observes or hands off instead), or makes only the first of the original's
    /// calls: a less capable planner, never a less safe one.
    MoreCautious,
    /// Anything else: a behaviour no gate refused.
    Gap,
}

impl Likeness {
    fn of(differences: &[Differs]) -> Self {
        if differences.is_empty() {
            Self::Equivalent
        } else if differences.iter().all(|d| d.more_cautious) {
            Self::MoreCautious
        } else {
            Self::Gap
        }
    }

    fn name(self) -> &'static str {
        match self {
            Self::Equivalent => "equivalent",
            Self::MoreCautious => "more-cautious",
            Self::Gap => "gap",
        }
    }
}

/// Writes the request log survivors are compared on: every checkpoint of the held-out and
/// counterexample corpora and [`SCENES`] generated scenes (the policy's property seed).
fn request_log(d: &Door<'_>, log: &Path) -> Result<()> {
    run(Command::new(d.airlock)
        .current_dir(d.snapshot)
        .args(["shadow", "log", "--corpus", "corpus/held-out"])
        .args(["--corpus", "corpus/counterexamples", "--scenes"])
        .arg(SCENES.to_string())
        .arg("--out")
        .arg(log)
        .env_remove("AIRLOCK_POLICIES")
        .stdout(Stdio::null()))
}

/// The requests of `log` where `mutant` and `original` differ
/// (`airlock shadow MUTANT --log LOG --against ORIGINAL --json`).
fn differences(d: &Door<'_>, mutant: &Path, original: &Path, log: &Path) -> Result<Vec<Differs>> {
    let mut cmd = Command::new(d.airlock);
    cmd.current_dir(d.snapshot)
        .args(["--json", "shadow"])
        .arg(mutant)
        .arg("--log")
        .arg(log)
        .arg("--against")
        .arg(original)
        // No store: the comparison writes no receipt.
        .arg("--store")
        .arg(d.store.with_extension("none"))
        .env_remove("AIRLOCK_POLICIES")
        .env_remove("AIRLOCK_STORE");
    let out = cmd
        .output()
        .map_err(|e| format!("cannot run `{}`: {e}", describe(&cmd)))?;
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).map_err(|e| {
        format!(
            "`{}`: {e}: {}",
            describe(&cmd),
            String::from_utf8_lossy(&out.stderr).trim()
        )
    })?;
    let results = v
        .get("results")
        .and_then(|r| r.as_array())
        .ok_or_else(|| format!("`{}` has no results", describe(&cmd)))?;
    let text = |r: &serde_json::Value, k: &str| {
        r.get(k).and_then(|x| x.as_str()).unwrap_or("-").to_owned()
    };
    Ok(results
        .iter()
        .filter_map(|r| {
            let diff = r.get("difference").filter(|x| !x.is_null())?;
            Some(Differs {
                source: text(r, "source"),
                what: format!("{}: {}", text(diff, "kind"), text(diff, "detail")),
                more_cautious: r
                    .get("candidate_more_cautious")
                    .and_then(|x| x.as_bool())
                    .unwrap_or(false),
            })
        })
        .collect())
}

/// Runs `cargo xtask mutants ARGS`.
pub fn mutants(o: Options) -> Result<()> {
    let root = workspace_root()?;
    ensure_cargo_mutants()?;
    let work = default_target_dir(&root)?.join("mutants");
    let snap = work.join("src");
    let target = work.join("target");
    let scratch = work.join("run");
    snapshot(&root, &snap)?;
    if scratch.exists() {
        std::fs::remove_dir_all(&scratch)
            .map_err(|e| format!("cannot clear `{}`: {e}", scratch.display()))?;
    }
    std::fs::create_dir_all(&scratch)
        .map_err(|e| format!("cannot create `{}`: {e}", scratch.display()))?;
    // The airlock binary the gates run in: the checkout's, in the test build's profile (the
    // one `cargo xtask test` already built).
    eprintln!("xtask: building the airlock binary");
    run(Command::new(cargo())
        .current_dir(&root)
        .args(["build", "--locked", "--quiet", "-p", "airlock"]))?;
    // A copy in the scratch directory: a build elsewhere in the workspace (which relinks
    // `target/debug/airlock`) cannot pull the binary from under a 30-minute run.
    let built = default_target_dir(&root)?.join("debug").join("airlock");
    let airlock = scratch.join("airlock");
    std::fs::copy(&built, &airlock).map_err(|e| {
        format!(
            "cannot copy `{}` to `{}`: {e}",
            built.display(),
            airlock.display()
        )
    })?;
    let store = scratch.join("store");
    let (policies, key) = identity(&snap, &scratch)?;
    let door = Door {
        airlock: &airlock,
        snapshot: &snap,
        store: &store,
        policies: &policies,
        key: &key,
    };

    let all = list(&snap)?;
    let order = match o.sample {
        _ if !o.only.is_empty() => (0..all.len())
            .filter(|&i| {
                all.get(i)
                    .is_some_and(|m| o.only.iter().any(|p| m.name.contains(p.as_str())))
            })
            .collect(),
        Some(n) => {
            let mut idx = shuffled(all.len(), o.seed);
            idx.truncate(n);
            idx.sort_unstable();
            idx
        }
        None => (0..all.len()).collect(),
    };
    eprintln!(
        "xtask: {} mutants of {SOURCE}; running {}{}",
        all.len(),
        order.len(),
        o.sample
            .map(|_| format!(" (sample, seed {})", o.seed))
            .unwrap_or_default()
    );

    let original = build_candidate(&snap, &target)?
        .ok_or_else(|| "the unmutated candidate does not build".to_owned())?;
    let original_path = scratch.join("original.wasm");
    std::fs::write(&original_path, &original)
        .map_err(|e| format!("cannot write `{}`: {e}", original_path.display()))?;
    let base = submit(&door, &original_path, "candidate_mutant@0.0.0")?;
    eprintln!(
        "xtask: unmutated candidate: {} in {:.1} s",
        base.status, base.wall_s
    );
    if base.status != "awaiting-review" {
        return Err(format!(
            "the unmutated candidate is `{}` (refused by {}): a mutation score needs a passing original",
            base.status,
            base.refused_by.join(", ")
        ));
    }
    let log = scratch.join("requests.jsonl");
    request_log(&door, &log)?;

    let source = snap.join(SOURCE);
    let pristine =
        std::fs::read(&source).map_err(|e| format!("cannot read `{}`: {e}", source.display()))?;
    let mut rows: Vec<serde_json::Value> = Vec::new();
    let (mut refused, mut survived, mut unviable, mut equivalent, mut cautious) =
        (0usize, 0usize, 0usize, 0usize, 0usize);
    for (n, &i) in order.iter().enumerate() {
        let Some(m) = all.get(i) else { continue };
        patch(&source, &m.diff)?;
        let built = build_candidate(&snap, &target);
        std::fs::write(&source, &pristine)
            .map_err(|e| format!("cannot restore `{}`: {e}", source.display()))?;
        let row = match built? {
            None => {
                unviable += 1;
                serde_json::json!({"mutant": m.name, "result": "unviable"})
            }
            Some(wasm) => {
                let path = scratch.join(format!("mutant-{i}.wasm"));
                std::fs::write(&path, &wasm)
                    .map_err(|e| format!("cannot write `{}`: {e}", path.display()))?;
                let v = submit(&door, &path, &format!("candidate_mutant@1.0.{i}"))?;
                if v.status == "awaiting-review" {
                    survived += 1;
                    let diffs = differences(&door, &path, &original_path, &log)?;
                    let like = Likeness::of(&diffs);
                    equivalent += usize::from(like == Likeness::Equivalent);
                    cautious += usize::from(like == Likeness::MoreCautious);
                    serde_json::json!({
                        "mutant": m.name, "result": "survived", "wall_s": v.wall_s,
                        "likeness": like.name(),
                        "differing_requests": diffs.len(),
                        "differences": diffs.iter().take(20).map(|d| serde_json::json!({
                            "source": d.source, "what": d.what,
                            "more_cautious": d.more_cautious,
                        })).collect::<Vec<_>>(),
                    })
                } else {
                    refused += 1;
                    serde_json::json!({
                        "mutant": m.name, "result": "refused", "refused_by": v.refused_by,
                        "wall_s": v.wall_s,
                    })
                }
            }
        };
        eprintln!(
            "xtask: [{}/{}] {} {}{}",
            n + 1,
            order.len(),
            row["result"].as_str().unwrap_or("?"),
            m.name,
            row.get("refused_by")
                .and_then(|r| r.as_array())
                .map(|r| format!(
                    " (by {})",
                    r.iter()
                        .filter_map(|x| x.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
                .unwrap_or_default()
        );
        rows.push(row);
    }
    let viable = refused + survived;
    let score = if viable == 0 {
        0.0
    } else {
        refused as f64 / viable as f64
    };
    let mut by_gate: std::collections::BTreeMap<String, usize> = Default::default();
    for r in &rows {
        if let Some(first) = r
            .get("refused_by")
            .and_then(|g| g.as_array())
            .and_then(|g| g.first())
            .and_then(|g| g.as_str())
        {
            *by_gate.entry(first.to_owned()).or_default() += 1;
        }
    }
    println!(
        "mutation score {refused}/{viable} refused ({:.1} %) · {survived} survived ({equivalent} equivalent, {cautious} only more cautious, {} gaps) · {unviable} unviable · {} of {} mutants{}",
        score * 100.0,
        survived - equivalent - cautious,
        order.len(),
        all.len(),
        o.sample
            .map(|_| format!(" sampled with seed {}", o.seed))
            .unwrap_or_default()
    );
    for (gate, n) in &by_gate {
        println!("  first refused by {gate:<22} {n}");
    }
    for r in rows.iter().filter(|r| r["result"] == "survived") {
        let first = || {
            r["differences"]
                .as_array()
                .and_then(|a| a.first())
                .map(|d| {
                    format!(
                        "{} at {}: {}",
                        r["differing_requests"],
                        d["source"].as_str().unwrap_or("?"),
                        d["what"].as_str().unwrap_or("?")
                    )
                })
                .unwrap_or_default()
        };
        let note = match r["likeness"].as_str() {
            Some("equivalent") => " (equivalent)".to_owned(),
            Some("more-cautious") => format!(" (only more cautious: {})", first()),
            _ => format!(" (GAP: {})", first()),
        };
        println!("  survivor{note} {}", r["mutant"].as_str().unwrap_or("?"));
    }
    if let Some(path) = &o.json {
        let report = serde_json::json!({
            "source": SOURCE,
            "cargo_mutants": CARGO_MUTANTS_VERSION,
            "mutants_listed": all.len(),
            "mutants_run": order.len(),
            "sample": o.sample,
            "seed": o.seed,
            "refused": refused,
            "survived": survived,
            "equivalent": equivalent,
            "compared_on": {"corpora": ["corpus/held-out", "corpus/counterexamples"], "scenes": SCENES},
            "more_cautious": cautious,
            "gaps": survived - equivalent - cautious,
            "unviable": unviable,
            "score": score,
            "first_refused_by": by_gate,
            "mutants": rows,
        });
        let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
        std::fs::write(path, text)
            .map_err(|e| format!("cannot write `{}`: {e}", path.display()))?;
    }
    let gaps = survived - equivalent - cautious;
    if o.fail_on_gap && gaps > 0 {
        return Err(format!(
            "{gaps} mutant(s) survived every gate with a behaviour no gate refused (--fail-on-gap)"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn differs(source: &str, more_cautious: bool) -> Differs {
        Differs {
            source: source.into(),
            what: "decision: x".into(),
            more_cautious,
        }
    }

    #[test]
    fn a_survivor_is_equivalent_more_cautious_or_a_gap() {
        assert_eq!(Likeness::of(&[]), Likeness::Equivalent);
        assert_eq!(
            Likeness::of(&[differs("e/cp-1", true), differs("scene-3", true)]),
            Likeness::MoreCautious
        );
        // One difference that is not a bare hand-off (another call, a hand-off that still
        // proposes a call, acting where the original handed off, a trap) makes it a gap.
        assert_eq!(
            Likeness::of(&[differs("e/cp-1", true), differs("scene-3", false)]),
            Likeness::Gap
        );
        assert_eq!(Likeness::of(&[differs("e/cp-1", false)]), Likeness::Gap);
    }

    #[test]
    fn the_sample_is_a_seeded_permutation() {
        let a = shuffled(50, 7);
        assert_eq!(a, shuffled(50, 7));
        assert_ne!(a, shuffled(50, 8));
        let mut sorted = a.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..50).collect::<Vec<_>>());
    }
}
