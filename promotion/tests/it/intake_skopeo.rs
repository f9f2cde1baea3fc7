//! Standard tools read the store: `skopeo inspect` and `skopeo copy` (when skopeo is installed).

use std::process::Command;

use crate::{GOOD, module, submit};

#[test]
fn skopeo_inspects_and_copies_a_candidate() {
    let present = Command::new("skopeo")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !present {
        // CI installs skopeo (`.ci/run`, APT_REQUIRED): there a missing skopeo is a failure,
        // not a skipped check.
        assert!(
            std::env::var_os("CI").is_none(),
            "skopeo is not installed but CI is set: the skopeo round trip must run in CI"
        );
        println!("skopeo is not installed: the skopeo round trip did NOT run");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let store_path = tmp.path().join("store");
    let m = module(tmp.path(), "good", GOOD);
    let s = submit(&store_path, &m, "insert_part@2.3.1").unwrap();
    let r = s.recorded.unwrap();
    let reference = &r.candidate.reference;
    let src = format!("oci:{}:{reference}", store_path.display());
    let out = Command::new("skopeo")
        .args(["inspect", "--raw", &src])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(policy::Digest::of(&out.stdout), r.candidate.manifest_digest);
    let other = tmp.path().join("other");
    let dst = format!("oci:{}:{reference}", other.display());
    let out = Command::new("skopeo")
        .args(["copy", &src, &dst])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = Command::new("skopeo")
        .args(["inspect", "--raw", &dst])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(policy::Digest::of(&out.stdout), r.candidate.manifest_digest);
    let layer = other.join("blobs/sha256").join(s.digest.unwrap().hex());
    assert_eq!(std::fs::read(layer).unwrap(), std::fs::read(&m).unwrap());
    println!("skopeo round trip ran: {reference}");
}
