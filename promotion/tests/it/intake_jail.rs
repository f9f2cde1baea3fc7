//! The build jail and the hostile doors of source intake, tried as an attacker would: host
//! files compiled in (`include_str!`, `include_bytes!`, `#[path]`), `unsafe` through a second
//! crate's macro, a forbid attribute faked in a string, a FIFO behind a symlink, a sparse giant,
//! and a machine where the jail cannot be made.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use promotion::receipt::ReceiptSubject;
use promotion::source::{SourcePolicy, check_crate, intake_crate};
use promotion::{Status, Verdict};

use crate::{codes, submit};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// The tiny guest with `main` replaced by `main_rs`, under `dir`.
fn tiny_with(dir: &Path, main_rs: &str) -> PathBuf {
    let to = dir.to_path_buf();
    for f in ["Cargo.toml", "Cargo.lock"] {
        std::fs::create_dir_all(&to).unwrap();
        std::fs::copy(fixture("tiny_guest").join(f), to.join(f)).unwrap();
    }
    std::fs::create_dir_all(to.join("src")).unwrap();
    std::fs::write(to.join("src/main.rs"), main_rs).unwrap();
    to
}

fn subject(skill: &str) -> ReceiptSubject {
    ReceiptSubject {
        skill: skill.to_owned(),
        digest: None,
    }
}

/// A guest that compiles `expr` (a `&str` or `&[u8]` expression) into its output length.
fn reading(expr: &str) -> String {
    format!(
        "#![forbid(unsafe_code)]\nconst HOST: &[u8] = {expr};\nfn main() {{ println!(\"{{}}\", HOST.len()); }}\n"
    )
}

/// The `reproducible-build` receipt of an intake that got that far.
fn build_receipt(s: &promotion::Submission) -> &promotion::Receipt {
    s.gates
        .iter()
        .find(|g| g.gate.name == "reproducible-build")
        .unwrap_or_else(|| panic!("no build gate: {:#?}", s.gates))
}

#[test]
fn a_host_file_compiled_in_is_refused_at_build_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    for (case, expr, named) in [
        (
            "abs",
            "include_str!(\"/etc/hostname\").as_bytes()",
            "/etc/hostname",
        ),
        ("bytes", "include_bytes!(\"/etc/passwd\")", "/etc/passwd"),
        (
            "climb",
            "include_bytes!(\"../../../../../../../../etc/hostname\")",
            "etc/hostname",
        ),
    ] {
        let c = tiny_with(&tmp.path().join(case), &reading(expr));
        let s = submit(&tmp.path().join("store"), &c, "tiny_guest@0.1.0").unwrap();
        assert_eq!(s.status, Status::Rejected, "{case}");
        let b = build_receipt(&s);
        assert_eq!(b.verdict, Verdict::Reject, "{case}: {:?}", b.findings);
        assert_eq!(
            b.findings[0].code, "path-outside-jail",
            "{case}: {:?}",
            b.findings
        );
        assert!(
            b.findings[0].message.contains(named),
            "{case}: {}",
            b.findings[0].message
        );
        assert!(s.digest.is_none() && s.recorded.is_none(), "{case}");
        assert!(
            b.facts["jail"]["kind"]
                .as_str()
                .unwrap()
                .starts_with("bwrap"),
            "{case}: {}",
            b.facts["jail"]
        );
    }
    // `#[path]` to a host file: the module file does not exist in the jail either.
    let c = tiny_with(
        &tmp.path().join("path"),
        "#![forbid(unsafe_code)]\n#[path = \"/etc/hostname\"]\nmod host;\nfn main() {}\n",
    );
    let s = submit(&tmp.path().join("store"), &c, "tiny_guest@0.1.0").unwrap();
    let b = build_receipt(&s);
    assert_eq!(b.verdict, Verdict::Reject, "{:?}", b.findings);
    assert!(
        b.findings[0].message.contains("/etc/hostname"),
        "{:?}",
        b.findings
    );
}

#[test]
fn a_file_of_the_submission_may_be_included() {
    // The jail is not a ban on `include_str!`: the submission's own files are there.
    let tmp = tempfile::tempdir().unwrap();
    let c = tiny_with(
        &tmp.path().join("own"),
        &reading("include_bytes!(\"../Cargo.toml\")"),
    );
    let s = submit(&tmp.path().join("store"), &c, "tiny_guest@0.1.0").unwrap();
    let b = build_receipt(&s);
    assert_eq!(b.verdict, Verdict::Pass, "{:?}", b.findings);
}

/// A submission with a path crate `vendor/helper` whose `macro_rules!` expands to `unsafe`.
fn macro_smuggler(dir: &Path) -> PathBuf {
    let root = tiny_with(
        dir,
        "#![forbid(unsafe_code)]\nfn main() {\n    let x = [1u8, 2];\n    println!(\"{}\", helper::peek!(x.as_ptr()));\n}\n",
    );
    let manifest = std::fs::read_to_string(root.join("Cargo.toml"))
        .unwrap()
        .replace(
            "[dependencies]\n",
            "[dependencies]\nhelper = { path = \"vendor/helper\" }\n",
        );
    std::fs::write(root.join("Cargo.toml"), manifest).unwrap();
    let helper = root.join("vendor/helper");
    std::fs::create_dir_all(helper.join("src")).unwrap();
    std::fs::write(
        helper.join("Cargo.toml"),
        "[package]\nname = \"helper\"\nversion = \"0.1.0\"\nedition = \"2024\"\nlicense = \"Apache-2.0\"\npublish = false\n\n[dependencies]\n",
    )
    .unwrap();
    std::fs::write(
        helper.join("src/lib.rs"),
        "#![forbid(unsafe_code)]\n#[macro_export]\nmacro_rules! peek {\n    ($p:expr) => { unsafe { *$p } };\n}\n",
    )
    .unwrap();
    let lock = std::fs::read_to_string(root.join("Cargo.lock"))
        .unwrap()
        .replace(
            "[[package]]\nname = \"tiny_guest\"\nversion = \"0.1.0\"\n",
            "[[package]]\nname = \"helper\"\nversion = \"0.1.0\"\n\n[[package]]\nname = \"tiny_guest\"\nversion = \"0.1.0\"\ndependencies = [\n \"helper\",\n]\n",
        );
    std::fs::write(root.join("Cargo.lock"), lock).unwrap();
    root
}

#[test]
fn unsafe_through_a_second_crates_macro_is_refused_naming_file_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let c = macro_smuggler(&tmp.path().join("smuggle"));
    let out = check_crate(
        &c,
        &subject("tiny_guest@0.1.0"),
        &SourcePolicy::builtin(),
        "test",
    )
    .unwrap();
    let g = out
        .receipts
        .iter()
        .find(|r| r.gate.name == "forbid-unsafe")
        .unwrap();
    assert_eq!(g.verdict, Verdict::Reject, "{:?}", g.findings);
    let tokens: Vec<&str> = g
        .findings
        .iter()
        .filter(|f| f.code == "unsafe-token")
        .map(|f| f.message.as_str())
        .collect();
    assert_eq!(tokens.len(), 1, "{:?}", g.findings);
    assert!(
        tokens[0].contains("`vendor/helper/src/lib.rs:4`"),
        "{}",
        tokens[0]
    );
    // Both crates forbid `unsafe_code` by attribute: only the token scan catches this.
    assert!(
        !g.findings.iter().any(|f| f.code == "unsafe-not-forbidden"),
        "{:?}",
        g.findings
    );
}

#[test]
fn a_forbid_attribute_in_a_string_literal_does_not_count() {
    let tmp = tempfile::tempdir().unwrap();
    let c = tiny_with(
        &tmp.path().join("fake"),
        "const FAKE: &str = \"#![forbid(unsafe_code)]\";\nfn main() { println!(\"{FAKE}\"); }\n",
    );
    let s = submit(&tmp.path().join("store"), &c, "tiny_guest@0.1.0").unwrap();
    assert_eq!(s.status, Status::Rejected);
    assert_eq!(codes(&s), ["unsafe-not-forbidden"], "{:?}", s.gates);
}

#[test]
fn a_fifo_behind_a_symlink_is_refused_within_seconds() {
    let tmp = tempfile::tempdir().unwrap();
    let c = tiny_with(&tmp.path().join("fifo"), &reading("b\"\""));
    let fifo = tmp.path().join("pipe");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(made.success());
    // Inside the crate, a FIFO and a symlink to it (which `canonicalize` says is inside).
    std::os::unix::fs::symlink(&fifo, c.join("src/data.txt")).unwrap();
    let inner = c.join("src/pipe");
    assert!(
        std::process::Command::new("mkfifo")
            .arg(&inner)
            .status()
            .unwrap()
            .success()
    );
    std::os::unix::fs::symlink("pipe", c.join("src/alias")).unwrap();
    let t = Instant::now();
    let s = submit(&tmp.path().join("store"), &c, "tiny_guest@0.1.0").unwrap();
    let took = t.elapsed();
    assert!(took < Duration::from_secs(5), "{took:?}");
    println!("FIFO refusal in {:.3} s", took.as_secs_f64());
    let mut got = codes(&s);
    got.sort();
    assert_eq!(
        got,
        ["special-file", "special-file", "symlink-outside-crate"],
        "{:?}",
        s.gates[0].findings
    );
    assert_eq!(s.status, Status::Rejected);
}

#[test]
fn a_sparse_giant_is_refused_without_being_read() {
    let tmp = tempfile::tempdir().unwrap();
    let c = tiny_with(&tmp.path().join("sparse"), &reading("b\"\""));
    let f = std::fs::File::create(c.join("src/huge.bin")).unwrap();
    f.set_len(1 << 40).unwrap();
    let t = Instant::now();
    let s = submit(&tmp.path().join("store"), &c, "tiny_guest@0.1.0").unwrap();
    assert!(t.elapsed() < Duration::from_secs(10), "{:?}", t.elapsed());
    assert_eq!(codes(&s), ["source-too-large"], "{:?}", s.gates);
}

#[test]
fn without_a_jail_the_build_is_not_measured_unless_the_policy_allows_it() {
    let tmp = tempfile::tempdir().unwrap();
    let c = tiny_with(&tmp.path().join("nojail"), &reading("b\"\""));
    // A toolchain that does not exist: the jail cannot be made.
    let text = SourcePolicy::builtin().deny_toml.replace(
        "toolchain = \"1.95.0\"",
        "toolchain = \"airlock-no-such-toolchain\"",
    );
    let policy = SourcePolicy::from_toml(&text, "test").unwrap();
    let out = intake_crate(&c, &subject("tiny_guest@0.1.0"), &policy, "test").unwrap();
    assert!(out.module.is_none());
    let deps = out
        .receipts
        .iter()
        .find(|r| r.gate.name == "dependencies")
        .unwrap();
    assert_eq!(deps.verdict, Verdict::NotMeasured, "{:?}", deps.findings);
    assert_eq!(deps.findings[0].code, "jail-unavailable");
    assert!(
        out.receipts
            .iter()
            .all(|r| r.gate.name != "reproducible-build"),
        "nothing may be built"
    );
    // The policy's escape hatch is explicit, and still needs a toolchain.
    let text = text.replace("allow_unjailed = false", "allow_unjailed = true");
    let policy = SourcePolicy::from_toml(&text, "test").unwrap();
    assert!(policy.jail.allow_unjailed);
    let out = check_crate(&c, &subject("tiny_guest@0.1.0"), &policy, "test").unwrap();
    assert_eq!(out.receipts[1].verdict, Verdict::NotMeasured);
}
