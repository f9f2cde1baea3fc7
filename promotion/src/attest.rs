//! Signed receipts: every gate receipt becomes an in-toto Statement v1 in a DSSE envelope,
//! signed with the store's pipeline ed25519 key.
//!
//! - The envelope is `{payload, payloadType, signatures: [{keyid, sig}]}` with the payload in
//!   standard base64; the signature is over [`pae`] exactly as the DSSE v1 spec defines it:
//!   `"DSSEv1" SP LEN(type) SP type SP LEN(body) SP body`, lengths in ASCII decimal.
//! - `keyid` is the lowercase hex sha256 of the raw 32-byte ed25519 public key ([`keyid`]) in
//!   the envelopes airlock writes. It is only a hint: the DSSE spec makes it optional and
//!   unauthenticated, so an envelope from another tool (securesystemslib, cosign, …) with no
//!   keyid, an empty one or its own key id parses, and verification tries the trusted key on
//!   every signature (one whose keyid matches first). A signature that verifies under no
//!   trusted key is the refusal; the keyid never is. Unknown envelope fields are ignored.
//! - Keys are standard files: a private key is PKCS#8 PEM (`-----BEGIN PRIVATE KEY-----`, RFC
//!   8410, what `openssl genpkey -algorithm ed25519` writes) and a public key SPKI PEM
//!   (`-----BEGIN PUBLIC KEY-----`, what `openssl pkey -pubout` writes). The older formats
//!   are still read: the JSON key file `airlock.ed25519-key/v1` (hex) and 64-hex public keys.
//! - The statement's subject is the candidate module by sha256. Test gates (see [`crate::Gate::is_test`])
//!   use the in-toto test-result predicate, every other gate a SLSA verification-summary
//!   predicate. Both carry an `airlock` extension naming the receipt blob by digest, so the
//!   envelope is bound to exactly one receipt in the store.
//! - The pipeline key is generated once per store, on first use, under the store lock, and kept
//!   at `keys/pipeline.ed25519` (PKCS#8 PEM, mode 0600) with its public half in
//!   `keys/pipeline.pub` (SPKI PEM; a store made by an older airlock has the JSON key file and
//!   hex there, still read).
//!
//! Anyone holding write access to the store also holds the pipeline key: the signatures prove
//! that the pipeline of *this* store made a receipt, not that the store was never rewritten
//! wholesale. Pin the public key (`airlock verify` prints it) outside the store for that.

use std::io::{Read, Write};

use base64::Engine as _;
use base64::engine::general_purpose::{STANDARD, STANDARD_NO_PAD, URL_SAFE, URL_SAFE_NO_PAD};
use cap_std::ambient_authority;
use cap_std::fs::Dir;
use ed25519_dalek::pkcs8::spki::der::pem::LineEnding;
use ed25519_dalek::pkcs8::{DecodePrivateKey, DecodePublicKey, EncodePrivateKey, EncodePublicKey};
use ed25519_dalek::{Signer, SigningKey, Verifier, VerifyingKey};
use serde::{Deserialize, Serialize};

use crate::PromotionError;
pub(crate) use crate::atomic::write_atomic;
use crate::canonical::canonical_json;
use crate::media::{ANN_KIND, RECEIPT_MEDIA_TYPE};
pub use crate::media::{DSSE_MEDIA_TYPE, IN_TOTO_PAYLOAD_TYPE, KIND_ATTESTATION};
use crate::receipt::{IN_TOTO_STATEMENT_TYPE, Receipt, Verdict};
use crate::store::{Store, oci_digest};
pub(crate) use crate::{io_err, store_err};
use policy::Digest;
/// The in-toto test-result predicate, for test gates.
pub const TEST_RESULT_PREDICATE: &str = "https://in-toto.io/attestation/test-result/v0.1";
/// The SLSA verification-summary predicate, for verdict gates.
pub const VERIFICATION_PREDICATE: &str = "https://slsa.dev/verification_summary/v1";
/// The verifier id prefix of airlock gates in verification-summary predicates.
pub const VERIFIER_ID: &str = "https://airlock.invalid/gates/";

const KEYS_DIR: &str = "keys";
const PIPELINE_KEY: &str = "keys/pipeline.ed25519";
const PIPELINE_PUB: &str = "keys/pipeline.pub";
/// The schema id of the older JSON key file (still read; [`key_file_bytes`] writes PKCS#8 PEM).
pub const KEY_FILE_SCHEMA: &str = "airlock.ed25519-key/v1";
/// The first line of a private key file (PKCS#8 PEM, unencrypted).
pub const PRIVATE_KEY_PEM_BEGIN: &str = "-----BEGIN PRIVATE KEY-----";
/// The first line of a public key (SPKI PEM).
pub const PUBLIC_KEY_PEM_BEGIN: &str = "-----BEGIN PUBLIC KEY-----";

/// A DSSE envelope. Fields the DSSE spec does not define are ignored when read (other tools
/// may add them; nothing outside `payload` is signed anyway) and never written.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Envelope {
    /// Standard base64 of the payload.
    pub payload: String,
    /// What the payload is ([`IN_TOTO_PAYLOAD_TYPE`]).
    #[serde(rename = "payloadType")]
    pub payload_type: String,
    /// One or more signatures over `PAE(payloadType, payload)`.
    pub signatures: Vec<EnvelopeSignature>,
}

/// One DSSE signature.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EnvelopeSignature {
    /// A hint naming the signing key ([`keyid`] in the envelopes airlock writes); empty when
    /// the envelope has none (absent, `null` or `""`), and then not written. Unauthenticated:
    /// verification never depends on it.
    #[serde(
        default,
        deserialize_with = "null_as_empty",
        skip_serializing_if = "String::is_empty"
    )]
    pub keyid: String,
    /// Standard base64 of the 64-byte ed25519 signature.
    pub sig: String,
}

fn null_as_empty<'de, D: serde::Deserializer<'de>>(d: D) -> Result<String, D::Error> {
    Ok(Option::<String>::deserialize(d)?.unwrap_or_default())
}

/// Why an envelope or a key does not check out (one line, for the report).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct BadSignature(String);

impl BadSignature {
    /// A reason.
    pub fn new(message: impl Into<String>) -> Self {
        Self(message.into())
    }
}

/// DSSE v1 pre-authentication encoding.
pub fn pae(payload_type: &str, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(payload.len() + payload_type.len() + 32);
    out.extend_from_slice(b"DSSEv1 ");
    out.extend_from_slice(payload_type.len().to_string().as_bytes());
    out.push(b' ');
    out.extend_from_slice(payload_type.as_bytes());
    out.push(b' ');
    out.extend_from_slice(payload.len().to_string().as_bytes());
    out.push(b' ');
    out.extend_from_slice(payload);
    out
}

/// The key id: lowercase hex sha256 of the raw 32-byte public key.
pub fn keyid(key: &VerifyingKey) -> String {
    Digest::of(key.as_bytes()).hex()
}

/// Parses a 64-hex-digit ed25519 public key.
pub fn public_key_from_hex(hex_key: &str) -> Result<VerifyingKey, BadSignature> {
    let bytes: [u8; 32] = hex::decode(hex_key)
        .ok()
        .and_then(|b| b.try_into().ok())
        .ok_or_else(|| BadSignature::new(format!("`{hex_key}` is not a 32-byte hex key")))?;
    VerifyingKey::from_bytes(&bytes)
        .map_err(|_| BadSignature::new(format!("`{hex_key}` is not an ed25519 public key")))
}

/// Parses an SPKI PEM ed25519 public key (`-----BEGIN PUBLIC KEY-----`).
pub fn public_key_from_pem(pem: &str) -> Result<VerifyingKey, BadSignature> {
    VerifyingKey::from_public_key_pem(pem.trim())
        .map_err(|e| BadSignature::new(format!("not an SPKI PEM ed25519 public key: {e}")))
}

/// Parses a public key in either form an airlock file may hold: SPKI PEM, or (older files)
/// 64 hex digits.
pub fn public_key_from_text(text: &str) -> Result<VerifyingKey, BadSignature> {
    let text = text.trim();
    if text.starts_with("-----BEGIN") {
        public_key_from_pem(text)
    } else {
        public_key_from_hex(text)
    }
}

/// The SPKI PEM of a public key (one `-----BEGIN PUBLIC KEY-----` block, LF line ends, a
/// final newline): what `openssl pkey -pubout` prints for the same key.
pub fn public_key_pem(key: &VerifyingKey) -> Result<String, PromotionError> {
    key.to_public_key_pem(LineEnding::LF)
        .map_err(|e| store_err(format!("cannot encode public key: {e}")))
}

/// Signs `payload` as a DSSE envelope.
pub fn sign_envelope(key: &SigningKey, payload_type: &str, payload: &[u8]) -> Envelope {
    let sig = key.sign(&pae(payload_type, payload));
    Envelope {
        payload: b64_encode(payload),
        payload_type: payload_type.to_owned(),
        signatures: vec![EnvelopeSignature {
            keyid: keyid(&key.verifying_key()),
            sig: b64_encode(&sig.to_bytes()),
        }],
    }
}

impl Envelope {
    /// The decoded payload (not verified).
    pub fn payload_bytes(&self) -> Result<Vec<u8>, BadSignature> {
        b64_decode(&self.payload).ok_or_else(|| BadSignature::new("payload is not base64"))
    }

    /// Verifies that a signature by `key` covers the payload; returns the payload. Every
    /// signature is tried under `key`, those whose keyid names it first: the keyid is a hint,
    /// so a missing, empty or foreign one is no refusal by itself.
    pub fn verify(&self, key: &VerifyingKey) -> Result<Vec<u8>, BadSignature> {
        self.verify_trusted(std::slice::from_ref(key))
            .map(|(payload, _)| payload)
    }

    /// Verifies the envelope against a set of trusted keys: returns the payload and the first
    /// trusted key (in `trusted` order, a key some signature's keyid names first) under which
    /// some signature verifies. Refused when none does, whatever the keyids say.
    pub fn verify_trusted<'k>(
        &self,
        trusted: &'k [VerifyingKey],
    ) -> Result<(Vec<u8>, &'k VerifyingKey), BadSignature> {
        let payload = self.payload_bytes()?;
        if self.signatures.is_empty() {
            return Err(BadSignature::new("the envelope has no signature"));
        }
        let message = pae(&self.payload_type, &payload);
        // (keyid, the signature when it is 64 base64 bytes)
        type Sig<'a> = (&'a str, Option<ed25519_dalek::Signature>);
        let sigs: Vec<Sig<'_>> = self
            .signatures
            .iter()
            .map(|s| {
                let raw: Option<[u8; 64]> = b64_decode(&s.sig).and_then(|b| b.try_into().ok());
                (
                    s.keyid.as_str(),
                    raw.map(|r| ed25519_dalek::Signature::from_bytes(&r)),
                )
            })
            .collect();
        // Trusted keys some signature's keyid names first, then the others, each in order.
        let (named, unnamed): (Vec<_>, Vec<_>) = trusted
            .iter()
            .map(|k| (k, keyid(k)))
            .partition(|(_, id)| sigs.iter().any(|(k, _)| k == id));
        for (key, id) in named.into_iter().chain(unnamed) {
            // This key's own keyid first, then every other signature (a keyid is a hint).
            let (mine, others): (Vec<&Sig<'_>>, Vec<&Sig<'_>>) =
                sigs.iter().partition(|(k, _)| *k == id);
            let found = mine
                .into_iter()
                .chain(others)
                .filter_map(|sig| sig.1.as_ref())
                .any(|s| key.verify(&message, s).is_ok());
            if found {
                return Ok((payload, key));
            }
        }
        if sigs.iter().all(|(_, s)| s.is_none()) {
            return Err(BadSignature::new("signature is not 64 base64 bytes"));
        }
        Err(match trusted {
            [key] => BadSignature::new(format!(
                "signature by key `{}` does not verify ({} signature{} tried)",
                keyid(key),
                sigs.len(),
                if sigs.len() == 1 { "" } else { "s" }
            )),
            _ => BadSignature::new(format!(
                "no signature verifies under any of the {} trusted keys",
                trusted.len()
            )),
        })
    }

    /// The verified payload parsed as an in-toto statement.
    pub fn verified_statement(&self, key: &VerifyingKey) -> Result<Statement, BadSignature> {
        if self.payload_type != IN_TOTO_PAYLOAD_TYPE {
            return Err(BadSignature::new(format!(
                "payload type `{}` is not an in-toto statement",
                self.payload_type
            )));
        }
        let payload = self.verify(key)?;
        serde_json::from_slice(&payload)
            .map_err(|e| BadSignature::new(format!("payload is not an in-toto statement: {e}")))
    }

    /// The payload parsed as a statement, without checking the signature (to find the key).
    pub fn unverified_statement(&self) -> Result<Statement, BadSignature> {
        serde_json::from_slice(&self.payload_bytes()?)
            .map_err(|e| BadSignature::new(format!("payload is not an in-toto statement: {e}")))
    }

    /// Canonical JSON bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, PromotionError> {
        canonical_json(self).map_err(|e| store_err(format!("cannot encode envelope: {e}")))
    }

    /// Parses envelope bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, BadSignature> {
        serde_json::from_slice(bytes)
            .map_err(|e| BadSignature::new(format!("not a DSSE envelope: {e}")))
    }
}

/// An in-toto Statement v1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Statement {
    /// Always [`IN_TOTO_STATEMENT_TYPE`].
    #[serde(rename = "_type")]
    pub statement_type: String,
    /// What the statement is about.
    pub subject: Vec<StatementSubject>,
    /// The predicate type URI.
    #[serde(rename = "predicateType")]
    pub predicate_type: String,
    /// The predicate.
    pub predicate: serde_json::Value,
}

/// An in-toto resource descriptor used as a subject.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatementSubject {
    /// Name (`skill@version`).
    pub name: String,
    /// Algorithm → hex digest.
    pub digest: std::collections::BTreeMap<String, String>,
}

impl Statement {
    /// A statement about the module `module_digest` (`sha256:`) named `name`.
    pub fn about(
        name: &str,
        module_digest: &Digest,
        predicate_type: &str,
        predicate: serde_json::Value,
    ) -> Result<Self, PromotionError> {
        let hex = module_digest.hex();
        Ok(Self {
            statement_type: IN_TOTO_STATEMENT_TYPE.to_owned(),
            subject: vec![StatementSubject {
                name: name.to_owned(),
                digest: [("sha256".to_owned(), hex)].into_iter().collect(),
            }],
            predicate_type: predicate_type.to_owned(),
            predicate,
        })
    }

    /// The `sha256:` digest of the first subject, when there is one.
    pub fn subject_digest(&self) -> Option<Digest> {
        self.subject
            .first()
            .and_then(|s| s.digest.get("sha256"))
            .and_then(|h| Digest::from_hex(h).ok())
    }

    /// The receipt blob digest this statement signs (`predicate.airlock.receipt`).
    pub fn receipt_digest(&self) -> Option<&str> {
        self.predicate.get("airlock")?.get("receipt")?.as_str()
    }
}

/// The predicate type used for a gate's receipt.
pub fn predicate_type_for(gate: &str) -> &'static str {
    if crate::Gate::parse(gate).is_some_and(crate::Gate::is_test) {
        TEST_RESULT_PREDICATE
    } else {
        VERIFICATION_PREDICATE
    }
}

/// The in-toto statement for `receipt` whose stored bytes have digest `receipt_digest`.
pub fn receipt_statement(
    receipt: &Receipt,
    receipt_digest: &Digest,
) -> Result<Statement, PromotionError> {
    let module = receipt.subject.digest.as_ref().ok_or_else(|| {
        store_err(format!(
            "receipt of gate `{}` has no module to be about",
            receipt.gate.name
        ))
    })?;
    let receipt_hex = receipt_digest.hex();
    let result = if receipt.verdict == Verdict::Pass {
        "PASSED"
    } else {
        "FAILED"
    };
    let airlock = serde_json::json!({
        "receipt": receipt_digest,
        "receiptMediaType": RECEIPT_MEDIA_TYPE,
        "gate": receipt.gate,
        "verdict": receipt.verdict,
        "startedAt": receipt.started_at,
        "endedAt": receipt.ended_at,
        "actor": receipt.actor,
    });
    let receipt_descriptor = serde_json::json!({
        "name": "airlock-receipt",
        "digest": {"sha256": receipt_hex},
        "mediaType": RECEIPT_MEDIA_TYPE,
    });
    let predicate_type = predicate_type_for(&receipt.gate.name);
    let predicate = if predicate_type == TEST_RESULT_PREDICATE {
        let mut configuration = vec![receipt_descriptor];
        for (name, digest) in &receipt.inputs {
            let h = digest.hex();
            configuration.push(serde_json::json!({"name": name, "digest": {"sha256": h}}));
        }
        let findings: Vec<String> = receipt
            .findings
            .iter()
            .map(|f| format!("{}/{}", receipt.gate.name, f.code))
            .collect();
        let (passed, warned, failed): (Vec<String>, Vec<String>, Vec<String>) =
            match receipt.verdict {
                Verdict::Pass => (vec![receipt.gate.name.clone()], findings, vec![]),
                _ if findings.is_empty() => (vec![], vec![], vec![receipt.gate.name.clone()]),
                _ => (vec![], vec![], findings),
            };
        serde_json::json!({
            "result": result,
            "configuration": configuration,
            "passedTests": passed,
            "warnedTests": warned,
            "failedTests": failed,
            "airlock": airlock,
        })
    } else {
        let policy = receipt
            .inputs
            .get("policies")
            .map(Digest::hex)
            .map(|h| serde_json::json!({"uri": "airlock:policies", "digest": {"sha256": h}}))
            .unwrap_or_else(|| serde_json::json!({"uri": "airlock:policies"}));
        serde_json::json!({
            "verifier": {"id": format!("{VERIFIER_ID}{}@{}", receipt.gate.name, receipt.gate.version)},
            "timeVerified": receipt.ended_at,
            "resourceUri": format!("airlock:{}", receipt.subject.skill),
            "policy": policy,
            "inputAttestations": [{"uri": "airlock:receipt", "digest": {"sha256": receipt_hex}}],
            "verificationResult": result,
            "verifiedLevels": [],
            "airlock": airlock,
        })
    };
    Statement::about(&receipt.subject.skill, module, predicate_type, predicate)
}

/// The store's pipeline signing key, created (under the store lock) on first use.
pub fn pipeline_key(store: &Store) -> Result<SigningKey, PromotionError> {
    let dir = open_root(store)?;
    if let Some(k) = read_pipeline_key(&dir)? {
        return Ok(k);
    }
    let _lock = store.lock()?;
    if let Some(k) = read_pipeline_key(&dir)? {
        return Ok(k);
    }
    let key = generate_key()?;
    dir.create_dir_all(KEYS_DIR)
        .map_err(io_err("cannot create `keys`"))?;
    write_atomic(
        &dir,
        PIPELINE_PUB,
        public_key_pem(&key.verifying_key())?.as_bytes(),
        0o644,
    )?;
    write_atomic(&dir, PIPELINE_KEY, &key_file_bytes(&key)?, 0o600)?;
    Ok(key)
}

/// The pipeline's public key, when the store has one (from the private key; the `.pub` file
/// must agree).
pub fn pipeline_public_key(store: &Store) -> Result<Option<VerifyingKey>, PromotionError> {
    let dir = open_root(store)?;
    let Some(k) = read_pipeline_key(&dir)? else {
        return Ok(None);
    };
    let public = k.verifying_key();
    let mut text = String::new();
    dir.open(PIPELINE_PUB)
        .and_then(|mut f| f.read_to_string(&mut text))
        .map_err(io_err("cannot read `keys/pipeline.pub`"))?;
    if public_key_from_text(&text).ok() != Some(public) {
        return Err(store_err(
            "`keys/pipeline.pub` does not match the pipeline key",
        ));
    }
    Ok(Some(public))
}

fn read_pipeline_key(dir: &Dir) -> Result<Option<SigningKey>, PromotionError> {
    if !dir.exists(PIPELINE_KEY) {
        return Ok(None);
    }
    let mut bytes = Vec::new();
    dir.open(PIPELINE_KEY)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(io_err("cannot read the pipeline key"))?;
    parse_key_file(&bytes)
        .map(Some)
        .map_err(|e| store_err(format!("pipeline key: {e}")))
}

/// A signed receipt in the store.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Attested {
    /// Manifest digest of the receipt artifact.
    pub receipt_manifest: Digest,
    /// Digest of the receipt blob.
    pub receipt: Digest,
    /// Manifest digest of the attestation artifact.
    pub attestation: Digest,
}

/// A receipt artifact attached to a candidate.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredReceipt {
    /// Manifest digest of the receipt artifact.
    pub manifest: Digest,
    /// Digest of the receipt blob (the layer).
    pub blob: Digest,
    /// The receipt.
    pub receipt: Receipt,
}

/// An attestation (or approval) artifact attached to a candidate.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredEnvelope {
    /// Manifest digest of the artifact.
    pub manifest: Digest,
    /// Digest of the envelope blob.
    pub blob: Digest,
    /// The envelope.
    pub envelope: Envelope,
}

/// The receipts attached to a candidate manifest, with their digests.
pub fn stored_receipts(
    store: &Store,
    manifest_digest: &Digest,
) -> Result<Vec<StoredReceipt>, PromotionError> {
    let mut out = Vec::new();
    for (digest, ann) in store.referrers(manifest_digest)? {
        if ann.get(ANN_KIND).map(String::as_str) != Some("receipt") {
            continue;
        }
        let (blob, bytes) = artifact_layer(store, &digest)?;
        let receipt: Receipt = serde_json::from_slice(&bytes)
            .map_err(|e| store_err(format!("receipt `{digest}`: {e}")))?;
        out.push(StoredReceipt {
            manifest: digest,
            blob,
            receipt,
        });
    }
    Ok(out)
}

/// The envelopes of `kind` (`attestation` or `approval`) attached to a candidate manifest.
/// An envelope blob that does not parse is an error naming it.
pub fn stored_envelopes(
    store: &Store,
    manifest_digest: &Digest,
    kind: &str,
) -> Result<Vec<StoredEnvelope>, PromotionError> {
    let mut out = Vec::new();
    for (digest, ann) in store.referrers(manifest_digest)? {
        if ann.get(ANN_KIND).map(String::as_str) != Some(kind) {
            continue;
        }
        let (blob, bytes) = artifact_layer(store, &digest)?;
        let envelope = Envelope::from_bytes(&bytes)
            .map_err(|e| store_err(format!("{kind} `{digest}`: {e}")))?;
        out.push(StoredEnvelope {
            manifest: digest,
            blob,
            envelope,
        });
    }
    Ok(out)
}

/// The single layer of an artifact manifest: its digest and verified bytes.
pub fn artifact_layer(
    store: &Store,
    manifest_digest: &Digest,
) -> Result<(Digest, Vec<u8>), PromotionError> {
    let manifest = store.manifest(manifest_digest)?;
    let layer = manifest
        .layers()
        .first()
        .ok_or_else(|| store_err(format!("artifact `{manifest_digest}` has no layer")))?;
    let digest = oci_digest(layer)?;
    let bytes = store.read_blob(&digest)?;
    Ok((digest, bytes))
}

/// Signs every receipt of the candidate `manifest_digest` that has no valid attestation yet,
/// with the pipeline key, and attaches the envelopes. Idempotent. Returns every receipt's
/// attestation (old and new), in receipt order.
///
/// `airlock submit` (and every later gate) calls this after recording receipts.
pub fn attest_candidate(
    store: &Store,
    manifest_digest: &Digest,
) -> Result<Vec<Attested>, PromotionError> {
    let key = pipeline_key(store)?;
    let public = key.verifying_key();
    let existing = stored_envelopes(store, manifest_digest, KIND_ATTESTATION)?;
    let mut out = Vec::new();
    for r in stored_receipts(store, manifest_digest)? {
        let signed = existing.iter().find(|e| {
            e.envelope
                .verified_statement(&public)
                .ok()
                .and_then(|s| s.receipt_digest().map(|d| r.blob == d))
                .unwrap_or(false)
        });
        let attestation = match signed {
            Some(e) => e.manifest,
            None => {
                let statement = receipt_statement(&r.receipt, &r.blob)?;
                let payload = canonical_json(&statement)
                    .map_err(|e| store_err(format!("cannot encode statement: {e}")))?;
                let env = sign_envelope(&key, IN_TOTO_PAYLOAD_TYPE, &payload);
                store.attach(
                    manifest_digest,
                    KIND_ATTESTATION,
                    DSSE_MEDIA_TYPE,
                    &env.to_bytes()?,
                )?
            }
        };
        out.push(Attested {
            receipt_manifest: r.manifest,
            receipt: r.blob,
            attestation,
        });
    }
    Ok(out)
}

/// A signer for [`Store::record_candidate_signed`]: the receipt's in-toto Statement in a DSSE
/// envelope signed with `key` (the same envelope [`attest_candidate`] would write).
pub fn receipt_signer(
    key: &SigningKey,
) -> impl Fn(&Receipt, &Digest) -> Result<Vec<u8>, PromotionError> + '_ {
    move |receipt, blob| {
        let statement = receipt_statement(receipt, blob)?;
        let payload = canonical_json(&statement)
            .map_err(|e| store_err(format!("cannot encode statement: {e}")))?;
        sign_envelope(key, IN_TOTO_PAYLOAD_TYPE, &payload).to_bytes()
    }
}

/// Checks every receipt of a candidate: each has an attestation signed by the pipeline key,
/// about the candidate's module, binding that receipt's blob. Returns one problem per receipt
/// or attestation that fails, naming it.
pub fn check_attestations(
    store: &Store,
    manifest_digest: &Digest,
    module_digest: &Digest,
    pipeline: Option<&VerifyingKey>,
) -> Result<Vec<String>, PromotionError> {
    let mut problems = Vec::new();
    let envelopes = stored_envelopes(store, manifest_digest, KIND_ATTESTATION)?;
    let mut signed = Vec::new();
    for e in &envelopes {
        let Some(key) = pipeline else {
            problems.push(format!(
                "attestation `{}`: the store has no pipeline key",
                e.manifest
            ));
            continue;
        };
        match e.envelope.verified_statement(key) {
            Err(err) => problems.push(format!("attestation `{}`: {err}", e.manifest)),
            Ok(s) => {
                let about = s.subject_digest();
                if about.as_ref() != Some(module_digest) {
                    problems.push(format!(
                        "attestation `{}`: about `{}`, not the candidate `{module_digest}`",
                        e.manifest,
                        about.map(|d| d.to_string()).unwrap_or_default()
                    ));
                } else if let Some(d) = s.receipt_digest() {
                    signed.push(d.to_owned());
                }
            }
        }
    }
    for r in stored_receipts(store, manifest_digest)? {
        if !signed.iter().any(|d| r.blob == *d) {
            problems.push(format!(
                "receipt `{}` (gate `{}`): no valid pipeline signature over blob `{}`",
                r.manifest, r.receipt.gate.name, r.blob
            ));
        }
    }
    Ok(problems)
}

// ---- keys ----

/// A fresh ed25519 key from the operating system's random source.
pub fn generate_key() -> Result<SigningKey, PromotionError> {
    let mut seed = [0u8; 32];
    getrandom::fill(&mut seed).map_err(|e| PromotionError::Io {
        what: "cannot get random bytes for a key".to_owned(),
        source: std::io::Error::other(e.to_string()),
    })?;
    Ok(SigningKey::from_bytes(&seed))
}

/// Lowercase hex of a public key.
pub fn key_hex(key: &VerifyingKey) -> String {
    hex::encode(key.as_bytes())
}

/// The bytes of a private key file: PKCS#8 PEM (`-----BEGIN PRIVATE KEY-----`), the RFC 8410
/// v1 form that `openssl genpkey -algorithm ed25519` writes (the seed only; the public half is
/// derived), LF line ends.
pub fn key_file_bytes(key: &SigningKey) -> Result<Vec<u8>, PromotionError> {
    let bytes = ed25519_dalek::pkcs8::KeypairBytes {
        secret_key: key.to_bytes(),
        public_key: None,
    };
    let pem = bytes
        .to_pkcs8_pem(LineEnding::LF)
        .map_err(|e| store_err(format!("cannot encode key: {e}")))?;
    Ok(pem.as_bytes().to_vec())
}

/// The bytes of the older JSON key file `{"schema", "public_key", "secret_key"}` (hex), one
/// line: still read by [`parse_key_file`], written only to test that it is.
pub fn legacy_key_file_bytes(key: &SigningKey) -> Result<Vec<u8>, PromotionError> {
    let mut v = canonical_json(&serde_json::json!({
        "schema": KEY_FILE_SCHEMA,
        "public_key": key_hex(&key.verifying_key()),
        "secret_key": hex::encode(key.to_bytes()),
    }))
    .map_err(|e| store_err(format!("cannot encode key: {e}")))?;
    v.push(b'\n');
    Ok(v)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct KeyFile {
    schema: String,
    public_key: String,
    secret_key: String,
}

/// Parses a private key file: PKCS#8 PEM (v1, or v2 with a public key that must belong to the
/// private one), or the older JSON key file (whose public half must belong to its secret half).
pub fn parse_key_file(bytes: &[u8]) -> Result<SigningKey, BadSignature> {
    let text = std::str::from_utf8(bytes)
        .map_err(|_| BadSignature::new("not a key file: not UTF-8 text"))?
        .trim();
    if text.starts_with("-----BEGIN") {
        return parse_pem_key(text);
    }
    if !text.starts_with('{') {
        return Err(BadSignature::new(format!(
            "not a key file: neither PKCS#8 PEM (`{PRIVATE_KEY_PEM_BEGIN}`) nor an airlock JSON key file"
        )));
    }
    parse_legacy_key_file(text.as_bytes())
}

fn parse_pem_key(text: &str) -> Result<SigningKey, BadSignature> {
    let first = text.lines().next().unwrap_or_default().trim();
    if first != PRIVATE_KEY_PEM_BEGIN {
        let hint = if first.contains("ENCRYPTED") {
            ": an encrypted key; decrypt it first (`openssl pkey -in KEY -out PLAIN`)"
        } else if first.contains("PUBLIC") {
            ": a public key; give the private key file"
        } else {
            ""
        };
        let shown: String = first.chars().take(64).collect();
        return Err(BadSignature::new(format!(
            "PEM `{shown}` is not `{PRIVATE_KEY_PEM_BEGIN}` (an unencrypted PKCS#8 ed25519 key){hint}"
        )));
    }
    let pair = ed25519_dalek::pkcs8::KeypairBytes::from_pkcs8_pem(text)
        .map_err(|e| BadSignature::new(format!("not a PKCS#8 ed25519 private key: {e}")))?;
    let key = SigningKey::from_bytes(&pair.secret_key);
    if let Some(public) = &pair.public_key
        && public.to_bytes() != key.verifying_key().to_bytes()
    {
        return Err(BadSignature::new(
            "the PKCS#8 public key does not belong to its private key",
        ));
    }
    Ok(key)
}

fn parse_legacy_key_file(bytes: &[u8]) -> Result<SigningKey, BadSignature> {
    let f: KeyFile = serde_json::from_slice(bytes)
        .map_err(|e| BadSignature::new(format!("not an airlock key file: {e}")))?;
    if f.schema != KEY_FILE_SCHEMA {
        return Err(BadSignature::new(format!(
            "schema `{}` is not `{KEY_FILE_SCHEMA}`",
            f.schema
        )));
    }
    let seed: [u8; 32] = hex::decode(&f.secret_key)
        .ok()
        .and_then(|b| b.try_into().ok())
        .ok_or_else(|| BadSignature::new("secret_key is not 32 hex bytes"))?;
    let key = SigningKey::from_bytes(&seed);
    if key_hex(&key.verifying_key()) != f.public_key {
        return Err(BadSignature::new(
            "public_key does not belong to secret_key",
        ));
    }
    Ok(key)
}

/// Largest key file read (a key file is one line of about 200 bytes).
pub const MAX_KEY_FILE_BYTES: u64 = 4096;

/// Reads a private key file from an ambient path: a regular file (opened without blocking, so a
/// FIFO cannot hang the verb), at most [`MAX_KEY_FILE_BYTES`], and readable by its owner only
/// (a key that others can read is refused: it may no longer be only its owner's).
pub fn read_key_file(path: &std::path::Path) -> Result<SigningKey, PromotionError> {
    use std::os::unix::fs::{OpenOptionsExt as _, PermissionsExt as _};
    let usage = |why: String| PromotionError::Usage {
        message: format!("key `{}`: {why}", path.display()),
    };
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(i32::try_from(rustix::fs::OFlags::NONBLOCK.bits()).unwrap_or(0))
        .open(path)
        .map_err(|e| usage(format!("cannot read: {e}")))?;
    let meta = f
        .metadata()
        .map_err(|e| usage(format!("cannot read: {e}")))?;
    if !meta.is_file() {
        return Err(usage("not a regular file".to_owned()));
    }
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(usage(format!(
            "readable or writable by others (mode {mode:04o}): `chmod 600` it, or make a new key if others may have read it"
        )));
    }
    let mut bytes = Vec::new();
    f.take(MAX_KEY_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| usage(format!("cannot read: {e}")))?;
    if bytes.len() as u64 > MAX_KEY_FILE_BYTES {
        return Err(usage(format!(
            "larger than {MAX_KEY_FILE_BYTES} bytes: not an airlock key file"
        )));
    }
    parse_key_file(&bytes).map_err(|e| usage(e.to_string()))
}

/// Reads a public key file (SPKI PEM, or 64 hex digits): at most [`MAX_KEY_FILE_BYTES`].
pub fn read_public_key_file(path: &std::path::Path) -> Result<VerifyingKey, PromotionError> {
    let usage = |why: String| PromotionError::Usage {
        message: format!("public key `{}`: {why}", path.display()),
    };
    let f = std::fs::File::open(path).map_err(|e| usage(format!("cannot read: {e}")))?;
    let mut text = String::new();
    f.take(MAX_KEY_FILE_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(|e| usage(format!("cannot read: {e}")))?;
    public_key_from_text(&text).map_err(|e| usage(e.to_string()))
}

/// Writes a new key file at `path` (mode 0600; refuses to overwrite).
pub fn write_key_file(path: &std::path::Path, key: &SigningKey) -> Result<(), PromotionError> {
    use std::os::unix::fs::OpenOptionsExt as _;
    let bytes = key_file_bytes(key)?;
    let result = (|| {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(path)?;
        f.write_all(&bytes)?;
        f.sync_all()
    })();
    result.map_err(|e| PromotionError::Usage {
        message: format!("cannot write key `{}`: {e}", path.display()),
    })
}

// ---- base64, as DSSE uses it (the `base64` crate) ----

/// Standard padded base64 (what airlock writes).
pub fn b64_encode(bytes: &[u8]) -> String {
    STANDARD.encode(bytes)
}

/// Decodes base64 as DSSE allows it: the standard or the URL-safe alphabet, padded or not;
/// `None` on any other character, a wrong padding or non-zero trailing bits.
pub fn b64_decode(text: &str) -> Option<Vec<u8>> {
    [STANDARD, STANDARD_NO_PAD, URL_SAFE, URL_SAFE_NO_PAD]
        .iter()
        .find_map(|engine| engine.decode(text).ok())
}

// ---- store files outside the OCI blobs (keys, registry) ----

pub(crate) fn open_root(store: &Store) -> Result<Dir, PromotionError> {
    Dir::open_ambient_dir(store.path(), ambient_authority()).map_err(io_err(format!(
        "cannot open store `{}`",
        store.path().display()
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pae_follows_the_spec() {
        // The example of the DSSE protocol document.
        assert_eq!(
            pae("http://example.com/HelloWorld", b"hello world"),
            b"DSSEv1 29 http://example.com/HelloWorld 11 hello world".to_vec()
        );
        assert_eq!(pae("", b""), b"DSSEv1 0  0 ".to_vec());
    }

    #[test]
    fn base64_round_trips() {
        for n in 0..40u8 {
            let data: Vec<u8> = (0..n).map(|i| i.wrapping_mul(37)).collect();
            let e = b64_encode(&data);
            assert_eq!(e.len() % 4, 0);
            assert_eq!(b64_decode(&e).unwrap(), data);
        }
        assert_eq!(b64_encode(b"hello world"), "aGVsbG8gd29ybGQ=");
        assert_eq!(b64_decode("aGVsbG8gd29ybGQ").unwrap(), b"hello world");
        assert!(b64_decode("a*==").is_none());
        assert!(b64_decode("aGVsbG8gd29ybGR=").is_none());
        // Either alphabet, padded or not; not the two mixed, not a wrong padding.
        assert_eq!(b64_encode(&[0xfb, 0xff]), "+/8=");
        for text in ["+/8=", "+/8", "-_8=", "-_8"] {
            assert_eq!(b64_decode(text).unwrap(), [0xfb, 0xff], "{text}");
        }
        for text in ["+_8=", "+/8==", "+/8=x", "+/", " +/8="] {
            assert!(b64_decode(text).is_none(), "{text}");
        }
    }

    #[test]
    fn envelope_verifies_and_detects_a_changed_payload() {
        let key = SigningKey::from_bytes(&[7; 32]);
        let mut env = sign_envelope(&key, IN_TOTO_PAYLOAD_TYPE, b"{\"a\":1}");
        assert_eq!(env.verify(&key.verifying_key()).unwrap(), b"{\"a\":1}");
        env.payload = b64_encode(b"{\"a\":2}");
        let e = env.verify(&key.verifying_key()).unwrap_err().to_string();
        assert!(e.contains("does not verify"), "{e}");
        let other = SigningKey::from_bytes(&[8; 32]);
        let e = env.verify(&other.verifying_key()).unwrap_err().to_string();
        assert!(e.contains("does not verify (1 signature tried)"), "{e}");
    }

    #[test]
    fn keyid_is_a_hint_and_unknown_fields_are_ignored() {
        let key = SigningKey::from_bytes(&[7; 32]);
        let other = SigningKey::from_bytes(&[8; 32]);
        let env = sign_envelope(&key, IN_TOTO_PAYLOAD_TYPE, b"{}");
        let sig = &env.signatures[0].sig;
        let payload = &env.payload;
        // No keyid, a null one, an empty one, a foreign one; extra fields at both levels.
        for sig_doc in [
            format!(r#"{{"sig":"{sig}"}}"#),
            format!(r#"{{"keyid":null,"sig":"{sig}"}}"#),
            format!(r#"{{"keyid":"","sig":"{sig}","extension":{{"kind":"x"}}}}"#),
            format!(r#"{{"keyid":"SHA256:foreign","sig":"{sig}"}}"#),
        ] {
            let text = format!(
                r#"{{"payload":"{payload}","payloadType":"{IN_TOTO_PAYLOAD_TYPE}","signatures":[{sig_doc}],"mediaType":"x"}}"#
            );
            let parsed = Envelope::from_bytes(text.as_bytes()).unwrap();
            assert_eq!(
                parsed.verify(&key.verifying_key()).unwrap(),
                b"{}",
                "{text}"
            );
            let trusted = [other.verifying_key(), key.verifying_key()];
            let (_, by) = parsed.verify_trusted(&trusted).unwrap();
            assert_eq!(by, &key.verifying_key());
            // Written back without the unknown fields, and without an empty keyid.
            let back = String::from_utf8(parsed.to_bytes().unwrap()).unwrap();
            assert!(
                !back.contains("mediaType") && !back.contains("extension"),
                "{back}"
            );
            assert_eq!(
                back.contains("keyid"),
                sig_doc.contains("foreign"),
                "{back}"
            );
        }
        // A keyid naming the trusted key does not make another key's signature verify.
        let mut forged = sign_envelope(&other, IN_TOTO_PAYLOAD_TYPE, b"{}");
        forged.signatures[0].keyid = keyid(&key.verifying_key());
        let e = forged.verify(&key.verifying_key()).unwrap_err().to_string();
        assert!(e.contains("does not verify"), "{e}");
        let e = forged
            .verify_trusted(&[
                key.verifying_key(),
                SigningKey::from_bytes(&[1; 32]).verifying_key(),
            ])
            .unwrap_err()
            .to_string();
        assert_eq!(e, "no signature verifies under any of the 2 trusted keys");
        assert!(forged.verify_trusted(&[]).is_err());
        // Two signatures: the one by the trusted key counts, wherever it is.
        let mut two = sign_envelope(&other, IN_TOTO_PAYLOAD_TYPE, b"{}");
        two.signatures.extend(env.signatures.clone());
        two.signatures[1].keyid.clear();
        assert!(two.verify(&key.verifying_key()).is_ok());
        two.signatures.truncate(1);
        assert!(two.verify(&key.verifying_key()).is_err());
        two.signatures.clear();
        let e = two.verify(&key.verifying_key()).unwrap_err().to_string();
        assert_eq!(e, "the envelope has no signature");
    }

    #[test]
    fn key_file_round_trips_and_refuses_a_mismatched_public_key() {
        let key = SigningKey::from_bytes(&[9; 32]);
        let bytes = key_file_bytes(&key).unwrap();
        assert!(bytes.starts_with(PRIVATE_KEY_PEM_BEGIN.as_bytes()));
        assert_eq!(parse_key_file(&bytes).unwrap().to_bytes(), key.to_bytes());
        let bytes = legacy_key_file_bytes(&key).unwrap();
        let other = key_hex(&SigningKey::from_bytes(&[1; 32]).verifying_key());
        let text = String::from_utf8(bytes)
            .unwrap()
            .replace(&key_hex(&key.verifying_key()), &other);
        assert!(parse_key_file(text.as_bytes()).is_err());
    }
}
