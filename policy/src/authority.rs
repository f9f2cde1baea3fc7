use serde::Deserialize;
use toml::Spanned;

use crate::error::PolicyError;
use crate::toml_util::{line_of, read_toml};

/// The authority table: every actor and what it may and may not do.
#[derive(Clone, Debug, PartialEq)]
pub struct Authority {
    /// Actors, in file order.
    pub actors: Vec<Actor>,
    /// Named human reviewers who may sign approvals, in file order.
    pub reviewers: Vec<Reviewer>,
    /// Registered submitters (a person, or a code-generating agent with its own key), in file
    /// order: a submission is signed with one of these keys, and the key's owner is the
    /// submitter, whatever the environment says.
    pub submitters: Vec<Submitter>,
    /// The longest an approval may be valid, hours (`max_approval_hours`, default 168).
    pub max_approval_hours: u32,
}

/// A registered submitter: the ed25519 key its submissions are signed with.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Submitter {
    /// The owner's name, e.g. `agent-7`.
    pub name: String,
    /// The ed25519 public key, 64 lowercase hex digits (the table may give it as SPKI PEM:
    /// see [`public_key_hex`]).
    pub public_key: String,
}

/// A named human reviewer: the ed25519 key their approvals are signed with and the risk classes
/// they may approve.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Reviewer {
    /// Reviewer name, e.g. `demo-reviewer`.
    pub name: String,
    /// The ed25519 public key, 64 lowercase hex digits (the table may give it as SPKI PEM:
    /// see [`public_key_hex`]).
    pub public_key: String,
    /// Risk classes they may approve (non-empty).
    pub risk_classes: Vec<String>,
}

impl Reviewer {
    /// True when this reviewer may approve `risk_class`.
    pub fn may_approve(&self, risk_class: &str) -> bool {
        self.risk_classes.iter().any(|c| c == risk_class)
    }
}

/// One actor's authority.
#[derive(Clone, Debug, PartialEq)]
pub struct Actor {
    /// Actor name, e.g. `planner`.
    pub name: String,
    /// What it may do.
    pub may: Vec<String>,
    /// What it may never do.
    pub may_not: Vec<String>,
}

impl Authority {
    /// The actors every authority table must define.
    pub const REQUIRED: [&'static str; 6] = [
        "planner",
        "code_runner",
        "broker",
        "evaluator",
        "reviewer",
        "promoter",
    ];

    /// The named actor.
    pub fn actor(&self, name: &str) -> Option<&Actor> {
        self.actors.iter().find(|a| a.name == name)
    }

    /// The named reviewer.
    pub fn reviewer(&self, name: &str) -> Option<&Reviewer> {
        self.reviewers.iter().find(|r| r.name == name)
    }

    /// The submitter whose public key is `public_key` (hex).
    pub fn submitter_by_key(&self, public_key: &str) -> Option<&Submitter> {
        self.submitters.iter().find(|s| s.public_key == public_key)
    }

    /// The default of `max_approval_hours`.
    pub const DEFAULT_MAX_APPROVAL_HOURS: u32 = 168;
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAuthority {
    actor: Vec<Spanned<RawActor>>,
    #[serde(default)]
    reviewer: Vec<Spanned<RawReviewer>>,
    #[serde(default)]
    submitter: Vec<Spanned<RawSubmitter>>,
    max_approval_hours: Option<Spanned<i64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSubmitter {
    name: String,
    public_key: String,
}

fn is_key_hex(k: &str) -> bool {
    k.len() == 64
        && k.bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

/// The DER prefix of every ed25519 SubjectPublicKeyInfo (RFC 8410 section 4: SEQUENCE {
/// SEQUENCE { OID 1.3.101.112 }, BIT STRING (no unused bits) }), before the 32 key bytes. The
/// algorithm takes no parameters, so DER leaves exactly one encoding.
const ED25519_SPKI_PREFIX: [u8; 12] = [
    0x30, 0x2a, 0x30, 0x05, 0x06, 0x03, 0x2b, 0x65, 0x70, 0x03, 0x21, 0x00,
];

/// An ed25519 public key as an authority table gives it, in the hex form every other file
/// (approvals, submissions, receipts) names it by. Two forms are read:
/// - SPKI PEM, a `-----BEGIN PUBLIC KEY-----` block (what `airlock keygen` prints first, and
///   what `openssl pkey -pubout` writes);
/// - 64 lowercase hex digits of the raw key (older tables; `airlock keygen` prints it too).
///
/// The error is one line naming what is wrong (never the whole block).
pub fn public_key_hex(text: &str) -> Result<String, String> {
    let text = text.trim();
    if !text.starts_with("-----BEGIN") {
        if is_key_hex(text) {
            return Ok(text.to_owned());
        }
        let shown: String = text.chars().take(80).collect();
        return Err(format!(
            "`{shown}` is not an ed25519 public key (an SPKI PEM block `-----BEGIN PUBLIC KEY-----` or 64 lowercase hex digits)"
        ));
    }
    // Room for any one public key a table might hold by mistake (RSA 4096 is 550 bytes).
    let mut buf = [0u8; 1024];
    let (label, der) = pem_rfc7468::decode(text.as_bytes(), &mut buf)
        .map_err(|e| format!("not a PEM public key: {e}"))?;
    if label != "PUBLIC KEY" {
        return Err(format!(
            "a PEM `{label}` block, not a `PUBLIC KEY` (give the public key: `openssl pkey -in KEY -pubout`)"
        ));
    }
    match der.strip_prefix(&ED25519_SPKI_PREFIX[..]) {
        Some(key) if key.len() == 32 => Ok(hex::encode(key)),
        _ => Err(format!(
            "the PEM public key is not an ed25519 key ({} DER bytes; ed25519 is the 44 of RFC 8410)",
            der.len()
        )),
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawReviewer {
    name: String,
    public_key: String,
    risk_classes: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawActor {
    name: String,
    may: Vec<String>,
    may_not: Vec<String>,
}

/// Parses `authority.toml`; `risk_classes` are those the registry's skills name (a reviewer for a
/// class no skill has is a contradiction between the two files, refused here).
pub(crate) fn parse(
    file: &str,
    text: &str,
    risk_classes: &[&str],
) -> Result<Authority, PolicyError> {
    let raw: RawAuthority = read_toml(file, text)?;
    let mut actors: Vec<Actor> = Vec::new();
    for (i, a) in raw.actor.iter().enumerate() {
        let line = line_of(text, a.span().start);
        let a = a.get_ref();
        if actors.iter().any(|x| x.name == a.name) {
            return Err(PolicyError::field(
                file,
                line,
                &format!("actor[{i}].name"),
                format!("`{}` defined twice", a.name),
            ));
        }
        if let Some(both) = a.may.iter().find(|m| a.may_not.contains(*m)) {
            return Err(PolicyError::field(
                file,
                line,
                &format!("actor[{i}].may_not"),
                format!(
                    "`{}` may and may not `{both}`: the table contradicts itself",
                    a.name
                ),
            ));
        }
        actors.push(Actor {
            name: a.name.clone(),
            may: a.may.clone(),
            may_not: a.may_not.clone(),
        });
    }
    for required in Authority::REQUIRED {
        if !actors.iter().any(|a| a.name == required) {
            return Err(PolicyError::syntax(
                file,
                None,
                &format!("`actor`: no entry for `{required}`"),
            ));
        }
    }
    let mut reviewers: Vec<Reviewer> = Vec::new();
    for (i, r) in raw.reviewer.iter().enumerate() {
        let line = line_of(text, r.span().start);
        let r = r.get_ref();
        let field = |f: &str| format!("reviewer[{i}].{f}");
        if r.name.trim().is_empty() {
            return Err(PolicyError::field(file, line, &field("name"), "empty"));
        }
        if reviewers.iter().any(|x| x.name == r.name) {
            return Err(PolicyError::field(
                file,
                line,
                &field("name"),
                format!("`{}` defined twice", r.name),
            ));
        }
        let public_key = public_key_hex(&r.public_key)
            .map_err(|why| PolicyError::field(file, line, &field("public_key"), why))?;
        if let Some(other) = reviewers.iter().find(|x| x.public_key == public_key) {
            return Err(PolicyError::field(
                file,
                line,
                &field("public_key"),
                format!("the same key as reviewer `{}`", other.name),
            ));
        }
        if r.risk_classes.is_empty() {
            return Err(PolicyError::field(
                file,
                line,
                &field("risk_classes"),
                "empty: a reviewer must be able to approve at least one risk class",
            ));
        }
        if let Some(c) = r.risk_classes.iter().find(|c| c.trim().is_empty()) {
            return Err(PolicyError::field(
                file,
                line,
                &field("risk_classes"),
                format!("`{c}` is not a risk class"),
            ));
        }
        if let Some(c) = r
            .risk_classes
            .iter()
            .find(|c| !risk_classes.contains(&c.as_str()))
        {
            let mut known: Vec<&str> = risk_classes.to_vec();
            known.sort_unstable();
            known.dedup();
            return Err(PolicyError::field(
                file,
                line,
                &field("risk_classes"),
                format!(
                    "`{c}` is not the risk class of any skill in registry.toml (known: {})",
                    known.join(", ")
                ),
            ));
        }
        reviewers.push(Reviewer {
            name: r.name.clone(),
            public_key,
            risk_classes: r.risk_classes.clone(),
        });
    }
    let mut submitters: Vec<Submitter> = Vec::new();
    for (i, sub) in raw.submitter.iter().enumerate() {
        let line = line_of(text, sub.span().start);
        let sub = sub.get_ref();
        let field = |f: &str| format!("submitter[{i}].{f}");
        let name_ok = !sub.name.is_empty()
            && sub.name.len() <= 64
            && sub
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.' | '@'));
        if !name_ok {
            return Err(PolicyError::field(
                file,
                line,
                &field("name"),
                format!(
                    "`{}` is not a submitter name (1 to 64 letters, digits, `-`, `_`, `.`, `@`)",
                    sub.name
                ),
            ));
        }
        if submitters.iter().any(|x| x.name == sub.name) {
            return Err(PolicyError::field(
                file,
                line,
                &field("name"),
                format!("`{}` defined twice", sub.name),
            ));
        }
        let public_key = public_key_hex(&sub.public_key)
            .map_err(|why| PolicyError::field(file, line, &field("public_key"), why))?;
        if let Some(other) = submitters.iter().find(|x| x.public_key == public_key) {
            return Err(PolicyError::field(
                file,
                line,
                &field("public_key"),
                format!("the same key as submitter `{}`", other.name),
            ));
        }
        // One key, two names: the submitter could approve their own submission under the other.
        if let Some(r) = reviewers
            .iter()
            .find(|r| r.public_key == public_key && r.name != sub.name)
        {
            return Err(PolicyError::field(
                file,
                line,
                &field("public_key"),
                format!(
                    "the key of reviewer `{}`: one key is one person, under one name",
                    r.name
                ),
            ));
        }
        submitters.push(Submitter {
            name: sub.name.clone(),
            public_key,
        });
    }
    let max_approval_hours = match &raw.max_approval_hours {
        None => Authority::DEFAULT_MAX_APPROVAL_HOURS,
        Some(h) => {
            let v = *h.get_ref();
            u32::try_from(v)
                .ok()
                .filter(|v| (1..=8_760).contains(v))
                .ok_or_else(|| {
                    PolicyError::field(
                        file,
                        line_of(text, h.span().start),
                        "max_approval_hours",
                        format!("{v} is outside 1..=8760 (one year)"),
                    )
                })?
        }
    };
    Ok(Authority {
        actors,
        reviewers,
        submitters,
        max_approval_hours,
    })
}

#[cfg(test)]
mod tests {
    use crate::Policies;

    const KEY_A: &str = "8cc4c3e792c96cea381f7e6dcac520b9ee29685ea1bfcc2bfe55fb25f20bd5d5";
    const KEY_R: &str = "5cd89d210611c8c28b700497d41bad735eb3f76f6df34df5704bb0fa32f23f77";

    fn with_authority(extra: &str) -> Result<Policies, crate::PolicyError> {
        Policies::builtin_edited("authority.toml", |t| format!("{t}\n{extra}"))
    }

    #[test]
    fn submitters_are_keys_with_one_name_each() {
        let p = with_authority(&format!(
            "[[submitter]]\nname = \"agent-7\"\npublic_key = \"{KEY_A}\"\n"
        ))
        .unwrap();
        assert_eq!(p.authority.submitter_by_key(KEY_A).unwrap().name, "agent-7");
        assert!(p.authority.submitter_by_key(KEY_R).is_none());
        assert_eq!(p.authority.max_approval_hours, 168);
        let err = |extra: &str| with_authority(extra).unwrap_err().to_string();
        let twice = err(&format!(
            "[[submitter]]\nname = \"a\"\npublic_key = \"{KEY_A}\"\n[[submitter]]\nname = \"b\"\npublic_key = \"{KEY_A}\"\n"
        ));
        assert!(
            twice.contains("submitter[1].public_key")
                && twice.contains("the same key as submitter `a`"),
            "{twice}"
        );
        let bad_key = err("[[submitter]]\nname = \"a\"\npublic_key = \"zz\"\n");
        assert!(bad_key.contains("submitter[0].public_key"), "{bad_key}");
        let bad_name = err(&format!(
            "[[submitter]]\nname = \"a b\"\npublic_key = \"{KEY_A}\"\n"
        ));
        assert!(bad_name.contains("submitter[0].name"), "{bad_name}");
        // A reviewer's key under another submitter name: one key, one person.
        let borrowed = err(&format!(
            "[[reviewer]]\nname = \"dana\"\npublic_key = \"{KEY_R}\"\nrisk_classes = [\"observe\"]\n[[submitter]]\nname = \"agent-9\"\npublic_key = \"{KEY_R}\"\n"
        ));
        assert!(
            borrowed.contains("the key of reviewer `dana`"),
            "{borrowed}"
        );
        // The same person as reviewer and submitter, under one name, is allowed.
        with_authority(&format!(
            "[[reviewer]]\nname = \"dana\"\npublic_key = \"{KEY_R}\"\nrisk_classes = [\"observe\"]\n[[submitter]]\nname = \"dana\"\npublic_key = \"{KEY_R}\"\n"
        ))
        .unwrap();
    }

    /// `KEY_A` as SPKI PEM (what `airlock keygen` and `openssl pkey -pubout` print).
    const PEM_A: &str = "-----BEGIN PUBLIC KEY-----\nMCowBQYDK2VwAyEAjMTD55LJbOo4H35tysUgue4paF6hv8wr/lX7JfIL1dU=\n-----END PUBLIC KEY-----\n";

    #[test]
    fn public_keys_are_spki_pem_or_old_hex() {
        assert_eq!(super::public_key_hex(PEM_A).unwrap(), KEY_A);
        assert_eq!(super::public_key_hex(KEY_A).unwrap(), KEY_A);
        // As a TOML multi-line string, and normalized: the same key in either form is one key.
        let p = with_authority(&format!(
            "[[submitter]]\nname = \"agent-7\"\npublic_key = \"\"\"\n{PEM_A}\"\"\"\n"
        ))
        .unwrap();
        assert_eq!(p.authority.submitter_by_key(KEY_A).unwrap().name, "agent-7");
        let e = with_authority(&format!(
            "[[submitter]]\nname = \"a\"\npublic_key = \"\"\"\n{PEM_A}\"\"\"\n[[submitter]]\nname = \"b\"\npublic_key = \"{KEY_A}\"\n"
        ))
        .unwrap_err()
        .to_string();
        assert!(e.contains("the same key as submitter `a`"), "{e}");
        // Bad PEM: one line, naming what is wrong.
        let bad = |text: &str| super::public_key_hex(text).unwrap_err();
        let private = bad(
            "-----BEGIN PRIVATE KEY-----\nMC4CAQAwBQYDK2VwBCIEIEgcWL8dxavvb9kD6euB2bxKhJ8zMkfDyn3jt1WrLdvp\n-----END PRIVATE KEY-----\n",
        );
        assert!(private.contains("`PRIVATE KEY` block"), "{private}");
        let garbled = bad(&PEM_A.replace("MCow", "M*ow"));
        assert!(garbled.starts_with("not a PEM public key"), "{garbled}");
        // A P-256 key is a PUBLIC KEY block too, but not ed25519.
        let p256 = bad(
            "-----BEGIN PUBLIC KEY-----\nMFkwEwYHKoZIzj0CAQYIKoZIzj0DAQcDQgAE6rRx7kuwRCwLyXAYn0/mC5uSrE+T\nXMC234enzW7gTxOdoRR5UxLzKQtKPJjlB/EyyuI+xWHPKgGAbjKsxWJgow==\n-----END PUBLIC KEY-----\n",
        );
        assert!(p256.contains("not an ed25519 key (91 DER bytes"), "{p256}");
        for e in [&private, &garbled, &p256, &bad("zz")] {
            assert!(!e.contains('\n'), "{e}");
        }
        let in_table = with_authority(
            "[[reviewer]]\nname = \"x\"\npublic_key = \"-----BEGIN PUBLIC KEY-----\"\nrisk_classes = [\"observe\"]\n",
        )
        .unwrap_err()
        .to_string();
        assert!(
            in_table.contains("reviewer[0].public_key")
                && in_table.contains("not a PEM public key"),
            "{in_table}"
        );
    }

    #[test]
    fn max_approval_hours_is_bounded_and_named_by_line() {
        let text = Policies::builtin_sources()
            .iter()
            .find(|(n, _)| *n == "authority.toml")
            .unwrap()
            .1;
        let line = text
            .lines()
            .position(|l| l.starts_with("max_approval_hours"))
            .unwrap()
            + 1;
        for bad in ["0", "-1", "100000"] {
            let edited = text.replace(
                "max_approval_hours = 168",
                &format!("max_approval_hours = {bad}"),
            );
            let e = Policies::builtin_edited("authority.toml", |_| edited.clone())
                .unwrap_err()
                .to_string();
            assert!(
                e.contains(&format!("authority.toml:{line}:")) && e.contains("max_approval_hours"),
                "{bad}: {e}"
            );
        }
    }
}
