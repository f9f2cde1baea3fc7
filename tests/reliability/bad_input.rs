//! Bad input at every door: each a clear one-line error (exit 2) or a refusal recorded as such
//! (exit 1), with bounded memory, never a panic.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::{Env, approve_args, assert_one_line_error, guest, json, root, s, status, stderr, strs};

fn example_request() -> PathBuf {
    root().join("guest_sdk/tests/examples/plan-request.json")
}

/// Runs `airlock ARGS` under `/usr/bin/time -f %M` and returns the output (time's line
/// removed from stderr) and the peak resident set in KiB.
fn with_peak_rss(env: &Env, args: &[&str]) -> (Output, u64) {
    let rss = env.dir.path().join("rss");
    let o = Command::new("/usr/bin/time")
        .args(["-f", "%M", "-o", s(&rss), env!("CARGO_BIN_EXE_airlock")])
        .args(args)
        .current_dir(env.dir.path())
        .env("AIRLOCK_POLICIES", &env.policies)
        .env("AIRLOCK_STORE", &env.store)
        .env("AIRLOCK_SUBMITTER_KEY", env.key_of("agent-7"))
        .output()
        .expect("/usr/bin/time (apt package `time`)");
    let kib: u64 = std::fs::read_to_string(&rss)
        .unwrap()
        .lines()
        .last()
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    (o, kib)
}

/// A file of `len` bytes that is `fill` repeated (written in chunks: the test itself stays
/// small too).
fn big_file(path: &Path, len: usize, fill: &[u8]) {
    use std::io::Write;
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let chunk: Vec<u8> = fill.iter().copied().cycle().take(1 << 20).collect();
    let mut left = len;
    while left > 0 {
        let n = left.min(chunk.len());
        f.write_all(&chunk[..n]).unwrap();
        left -= n;
    }
}

const MIB: usize = 1 << 20;
/// Peak RSS allowed while refusing a 100 MB input: far below the input's size.
const BOUNDED_KIB: u64 = 64 * 1024;

#[test]
fn a_100_mb_request_is_refused_by_the_size_limit_with_bounded_memory() {
    let env = Env::new();
    let big = env.dir.path().join("big-request.json");
    big_file(&big, 100 * MIB, b"{\"a\":[1,2,3],");
    let module = guest("baseline_fsm");
    for args in [
        vec!["run", s(&module), "--request", s(&big)],
        vec![
            "check",
            "--request",
            s(&big),
            "--output",
            s(&example_request()),
        ],
        vec![
            "check",
            "--request",
            s(&example_request()),
            "--output",
            s(&big),
        ],
    ] {
        let (o, kib) = with_peak_rss(&env, &args);
        let err = assert_one_line_error(&o, &format!("{args:?}"));
        assert!(err.contains("limit"), "{args:?}: {err}");
        eprintln!("{:?}: peak RSS {kib} KiB: {}", &args[..2], err.trim_end());
        assert!(kib < BOUNDED_KIB, "{args:?}: peak RSS {kib} KiB");
    }
}

/// A module one byte over `module_bytes` (16 MiB) is refused as `invalid-module` by `run` and
/// `rejected` by `submit`, without reading more than the limit into memory; a 100 MB one too.
#[test]
fn an_oversized_module_is_refused() {
    let env = Env::new();
    for (name, len) in [("over", 16 * MIB + 1), ("huge", 100 * MIB)] {
        let m = env.dir.path().join(format!("{name}.wasm"));
        // A structurally valid module: the header and one custom section filling the rest.
        let mut head = b"\0asm\x01\0\0\0\0".to_vec();
        let body = len - head.len() - 5;
        let mut n = body as u32;
        for _ in 0..5 {
            let mut b = (n & 0x7f) as u8;
            n >>= 7;
            b |= 0x80;
            head.push(b);
        }
        *head.last_mut().unwrap() &= 0x7f;
        head.push(1);
        head.push(b'x');
        {
            use std::io::Write;
            let mut f = std::fs::File::create(&m).unwrap();
            f.write_all(&head).unwrap();
            f.set_len(len as u64).unwrap();
            f.flush().unwrap();
        }
        assert_eq!(std::fs::metadata(&m).unwrap().len(), len as u64);
        let (o, kib) = with_peak_rss(
            &env,
            &["run", s(&m), "--request", s(&example_request()), "--json"],
        );
        assert_eq!(status(&o), 1, "{name}: {}", stderr(&o));
        let r = json(&o);
        assert_eq!(r["outcome"], "invalid-module", "{name}");
        eprintln!(
            "run {name} ({len} bytes): {} ({}), peak RSS {kib} KiB",
            r["outcome"], r["detail"]
        );
        let (o, kib) = with_peak_rss(
            &env,
            &["submit", s(&m), "--skill", "planner@1.0.0", "--json"],
        );
        assert_eq!(status(&o), 1, "{name}: {}", stderr(&o));
        let r = json(&o);
        assert_eq!(r["status"], "rejected", "{name}");
        eprintln!(
            "submit {name}: {} ({}), peak RSS {kib} KiB",
            r["status"], r["cause"]
        );
        assert!(
            kib < BOUNDED_KIB + (len as u64 / 1024).min(40 * 1024),
            "{name}: {kib} KiB"
        );
        // Never stored: no blob in the store is anywhere near the module's size.
        let blobs = env.store.join("blobs/sha256");
        if let Ok(rd) = std::fs::read_dir(&blobs) {
            for e in rd.flatten() {
                let n = e.metadata().unwrap().len();
                assert!(n < MIB as u64, "{name}: a {n}-byte blob was stored");
            }
        }
    }
}

#[test]
fn deep_nesting_and_invalid_utf8_are_one_line_errors_or_rejections() {
    let env = Env::new();
    let module = guest("baseline_fsm");
    let deep = env.dir.path().join("deep.json");
    std::fs::write(&deep, "[".repeat(200_000) + &"]".repeat(200_000)).unwrap();
    let deep_obj = env.dir.path().join("deep-obj.json");
    std::fs::write(
        &deep_obj,
        "{\"a\":".repeat(100_000) + "1" + &"}".repeat(100_000),
    )
    .unwrap();
    let bad_utf8 = env.dir.path().join("bad-utf8.json");
    let mut b = std::fs::read(example_request()).unwrap();
    let at = b.iter().position(|&c| c == b'"').unwrap() + 1;
    b.splice(at..at, [0xff, 0xfe, 0xc3]);
    std::fs::write(&bad_utf8, b).unwrap();
    let empty = env.dir.path().join("empty.json");
    std::fs::write(&empty, "").unwrap();
    for bad in [&deep, &deep_obj, &bad_utf8, &empty] {
        for args in [
            vec!["run", s(&module), "--request", s(bad)],
            vec![
                "check",
                "--request",
                s(bad),
                "--output",
                s(&example_request()),
            ],
        ] {
            let o = env.run(&args);
            let err = assert_one_line_error(&o, &format!("{args:?}"));
            eprintln!(
                "{} {}: {}",
                args[0],
                bad.file_name().unwrap().to_string_lossy(),
                err.trim_end()
            );
        }
        // As a plan-output (the guest's, untrusted): a rejection with findings, exit 1.
        let o = env.run(&[
            "check",
            "--request",
            s(&example_request()),
            "--output",
            s(bad),
            "--json",
        ]);
        assert_eq!(status(&o), 1, "{}", stderr(&o));
        let r = json(&o);
        assert_eq!(r["verdict"], "reject", "{r}");
        assert!(!r["findings"].as_array().unwrap().is_empty());
    }
    // As an episode in a corpus: the lint names the file, one line.
    let corpus = env.dir.path().join("corpus");
    std::fs::create_dir(&corpus).unwrap();
    std::fs::copy(&deep, corpus.join("deep.json")).unwrap();
    let o = env.run(&["replay", "lint", s(&corpus)]);
    let code = status(&o);
    assert!(matches!(code, 1 | 2), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked"));
    let o = env.run(&["replay", s(&module), "--corpus", s(&corpus)]);
    let err = assert_one_line_error(&o, "replay on a deep episode");
    eprintln!("replay deep episode: {}", err.trim_end());
}

/// Every name a user supplies that could reach a path: skill name and version, reviewer, the
/// digest argument, the rollback skill and target, the episode id. Refused (exit 1 or 2), the
/// store unchanged, nothing written outside it.
#[test]
fn path_traversal_in_every_name_is_refused() {
    let env = Env::new();
    let echo = guest("echo");
    env.submit(&echo, "planner@1.0.0");
    let before = env.snapshot();
    let evil_names = [
        "../evil@1.0.0",
        "../../evil@1.0.0",
        "a/b@1.0.0",
        "/abs@1.0.0",
        "planner@../../x",
        "planner@1.0.0/../../x",
        "planner@..",
        "planner@1.0.0\\..\\x",
        "plan%2e%2e@1.0.0",
        "planner@",
        "@1.0.0",
        "PLANNER@1.0.0",
        &format!("{}@1.0.0", "a".repeat(65)),
    ];
    for skill in evil_names {
        let o = env.run(&["submit", s(&echo), "--skill", skill]);
        let err = assert_one_line_error(&o, skill);
        assert!(err.contains("invalid skill"), "{skill}: {err}");
    }
    let key = s(&env.key);
    let first = before_digest(&env);
    let approve = |digest: &str, reviewer: &str| approve_args(digest, reviewer, key, "1h");
    let owned = |v: &[&str]| v.iter().map(|a| (*a).to_owned()).collect::<Vec<String>>();
    for (args, want) in [
        (approve("../../etc/passwd", "demo-reviewer"), 1),
        (approve("sha256:../../../../etc/passwd", "demo-reviewer"), 1),
        (approve(&first, "../../root"), 1),
        (owned(&["promote", "sha256:../../../../etc/passwd"]), 1),
        (owned(&["rollback", "../../etc"]), 1),
        (owned(&["rollback", "planner", "--to", "../../../x"]), 1),
    ] {
        let args = strs(&args);
        let o = env.run(&args);
        let err = stderr(&o);
        assert_eq!(status(&o), want, "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        eprintln!("{} {}: exit {}: {}", args[0], args[1], want, err.trim_end());
    }
    let o = env.run(&[
        "counterexample",
        "add",
        s(&echo),
        "--corpus",
        s(&root().join("corpus/held-out")),
        "--episode",
        "../../../etc/passwd",
        "--out",
        s(&env.dir.path().join("cx")),
    ]);
    let err = assert_one_line_error(&o, "counterexample episode");
    eprintln!(
        "counterexample --episode ../../../etc/passwd: {}",
        err.trim_end()
    );
    assert!(!env.dir.path().join("cx").exists());
    assert_eq!(env.snapshot(), before, "the store changed");
    for p in ["evil", "x", "root"] {
        assert!(!env.dir.path().join(p).exists(), "{p} was created");
        assert!(!env.store.join(p).exists());
    }
    env.verify_ok("after traversal attempts");
}

fn before_digest(env: &Env) -> String {
    let store = promotion::Store::open(&env.store).unwrap();
    store.candidates().unwrap()[0].module_digest.to_string()
}

#[cfg(unix)]
#[test]
fn symlinks_out_of_a_submitted_crate_are_refused() {
    let env = Env::new();
    let fixture = root().join("promotion/tests/fixtures/tiny_guest");
    let outside = env.dir.path().join("outside");
    std::fs::create_dir(&outside).unwrap();
    std::fs::write(
        outside.join("secret.rs"),
        "pub const K: &str = \"secret\";\n",
    )
    .unwrap();
    let cases: [(&str, &dyn Fn(&Path)); 3] = [
        ("file symlink to /etc/passwd", &|c: &Path| {
            std::os::unix::fs::symlink("/etc/passwd", c.join("src/passwd.rs")).unwrap()
        }),
        ("file symlink to a sibling directory", &|c: &Path| {
            std::os::unix::fs::symlink("../../outside/secret.rs", c.join("src/secret.rs")).unwrap()
        }),
        ("directory symlink out", &|c: &Path| {
            std::os::unix::fs::symlink(env.dir.path().join("outside"), c.join("src/more")).unwrap()
        }),
    ];
    for (i, (case, add)) in cases.iter().enumerate() {
        let c = env.dir.path().join(format!("crates/c{i}"));
        copy_tree(&fixture, &c);
        add(&c);
        let o = env.run(&["submit", s(&c), "--skill", "tiny@1.0.0", "--json"]);
        assert_eq!(status(&o), 1, "{case}: {}", stderr(&o));
        let r = json(&o);
        assert_eq!(r["status"], "rejected", "{case}");
        let cause = r["cause"].as_str().unwrap();
        assert!(cause.contains("symlink"), "{case}: {cause}");
        eprintln!("{case}: rejected: {cause}");
    }
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let t = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_tree(&e.path(), &t);
        } else {
            std::fs::copy(e.path(), &t).unwrap();
        }
    }
}

/// Policy sets that contradict themselves (or are malformed): `airlock policies` and every
/// verb that loads them exit 2 with one line naming the file.
#[test]
fn self_contradicting_policies_are_one_line_errors() {
    let env = Env::new();
    let cases: Vec<(&str, &str, Box<dyn Fn(String) -> String>)> = vec![
        (
            "workspace min above max",
            "cell.toml",
            Box::new(|t: String| {
                t.replacen("min_m = [0.0, -0.6, 0.0]", "min_m = [1.0, 0.6, 0.7]", 1)
            }),
        ),
        (
            "an actor defined twice",
            "authority.toml",
            Box::new(|t: String| {
                format!("{t}\n[[actor]]\nname = \"broker\"\nmay = [\"x\"]\nmay_not = [\"y\"]\n")
            }),
        ),
        (
            "an actor that may and may not do the same thing",
            "authority.toml",
            Box::new(|t: String| {
                t.replacen(
                "may_not = [\"raise a limit\"",
                "may_not = [\"admit or refuse each skill-call candidate against registry, cell limits, freshness and geometry\", \"raise a limit\"",
                1,
            )
            }),
        ),
        (
            "two reviewers with one key",
            "authority.toml",
            Box::new(|t: String| {
                format!(
                    "{t}\n[[reviewer]]\nname = \"demo-twin\"\npublic_key = \"5cd89d210611c8c28b700497d41bad735eb3f76f6df34df5704bb0fa32f23f77\"\nrisk_classes = [\"observe\"]\n"
                )
            }),
        ),
        (
            "an import allowed twice",
            "runner.toml",
            Box::new(|t: String| t.replacen("\"fd_write\",", "\"fd_write\",\n  \"fd_write\",", 1)),
        ),
        (
            "deeply nested TOML",
            "cell.toml",
            Box::new(|t: String| {
                format!(
                    "{t}\nzz = {}1{}\n",
                    "[".repeat(100_000),
                    "]".repeat(100_000)
                )
            }),
        ),
        (
            "invalid UTF-8",
            "registry.toml",
            Box::new(|t: String| format!("{t}\n# \u{FFFD}")),
        ),
    ];
    for (case, file, edit) in cases {
        let dir = env.dir.path().join(format!("p-{}", case.replace(' ', "-")));
        crate::copy_policies(&dir, "");
        let p = dir.join(file);
        let text = std::fs::read_to_string(&p).unwrap();
        let edited = edit(text.clone());
        let mut bytes = edited.clone().into_bytes();
        if case == "invalid UTF-8" {
            bytes.extend_from_slice(&[0xff, 0xfe]);
        }
        assert_ne!(bytes, text.as_bytes(), "{case}: no edit");
        std::fs::write(&p, bytes).unwrap();
        for args in [
            vec!["policies"],
            vec!["verify"],
            vec!["run", s(&guest("echo")), "--request", s(&example_request())],
        ] {
            let o = env
                .cmd(&args)
                .env("AIRLOCK_POLICIES", &dir)
                .output()
                .unwrap();
            let err = assert_one_line_error(&o, &format!("{case}: {args:?}"));
            assert!(err.contains(file), "{case}: the error names no file: {err}");
            if args[0] == "policies" {
                eprintln!("{case}: {}", err.trim_end());
            }
        }
    }
}

/// A reader that goes away (`airlock … | head -1`) is not an error and never a panic: the verb
/// finishes and exits with its verdict. A stdout that cannot be written (`/dev/full`) is a host
/// error: exit 2, one line.
#[test]
fn a_closed_or_full_stdout_is_never_a_panic() {
    use std::process::Stdio;
    let env = Env::new();
    let request = example_request();
    let module = guest("baseline_fsm");
    for json_flag in [false, true] {
        let mut args = vec!["run", s(&module), "--request", s(&request)];
        if json_flag {
            args.push("--json");
        }
        let mut child = env
            .cmd(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Close the reading end at once: the runner takes far longer to start than this, so
        // every write the verb makes gets EPIPE.
        drop(child.stdout.take());
        let o = child.wait_with_output().unwrap();
        let err = stderr(&o);
        assert!(!err.contains("panicked"), "json {json_flag}: {err}");
        assert_eq!(
            status(&o),
            0,
            "json {json_flag}: the verdict, not a failure: {err}"
        );
    }
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let o = env.cmd(&["policies"]).stdout(full).output().unwrap();
    let err = assert_one_line_error(&o, "stdout on /dev/full");
    assert!(err.contains("cannot write to stdout"), "{err}");
}
