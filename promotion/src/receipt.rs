//! Gate receipts: what one gate measured about one candidate, and its verdict.
//!
//! A [`Receipt`] is the *predicate* of an in-toto Statement: [`Receipt::statement`] wraps it,
//! unsigned, with the candidate module as the subject. Signing (a DSSE envelope over the
//! statement's bytes) is a wrapping of that value, not a change to this type.

use policy::Digest;
use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

pub use crate::clock::now;

/// The schema id of a receipt document.
pub const RECEIPT_SCHEMA: &str = "airlock.receipt/v1";
/// The in-toto predicate type of a receipt.
pub const RECEIPT_PREDICATE_TYPE: &str = "https://airlock.invalid/attestations/receipt/v1";
/// The in-toto Statement type.
pub const IN_TOTO_STATEMENT_TYPE: &str = "https://in-toto.io/Statement/v1";

pub use guest_sdk::Verdict;

/// One finding of a gate.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GateFinding {
    /// Stable kebab-case code (see [`crate::codes`]).
    pub code: String,
    /// The finding's verdict.
    pub verdict: Verdict,
    /// What exactly, naming the import, crate, file or size.
    pub message: String,
}

impl GateFinding {
    /// A finding with verdict `reject`.
    pub fn reject(code: &str, message: impl Into<String>) -> Self {
        Self {
            code: code.to_owned(),
            verdict: Verdict::Reject,
            message: message.into(),
        }
    }

    /// A finding with verdict `not_measured`.
    pub fn not_measured(code: &str, message: impl Into<String>) -> Self {
        Self {
            code: code.to_owned(),
            verdict: Verdict::NotMeasured,
            message: message.into(),
        }
    }
}

/// Which gate, at which version.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GateId {
    /// Gate name, kebab-case (`static-analysis`, `cargo-deny`, `reproducible-build` …).
    pub name: String,
    /// Gate implementation version.
    pub version: String,
}

/// What a receipt is about: the candidate module, by skill id and digest.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReceiptSubject {
    /// `name@version` of the skill proposed.
    pub skill: String,
    /// `sha256:` of the module, when there is one (a crate refused before building has none).
    pub digest: Option<Digest>,
}

/// One gate's receipt.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Receipt {
    /// Always [`RECEIPT_SCHEMA`].
    pub schema: String,
    /// The gate.
    pub gate: GateId,
    /// The candidate.
    pub subject: ReceiptSubject,
    /// Input name → `sha256:` digest (module, policy, lockfile, source tree …).
    pub inputs: BTreeMap<String, Digest>,
    /// The gate's verdict: [`Verdict::overall`] of the findings, or `pass` with none.
    pub verdict: Verdict,
    /// Findings, one per problem.
    pub findings: Vec<GateFinding>,
    /// What was measured (toolchain, dependency list, producers, sizes …).
    pub facts: serde_json::Value,
    /// When the gate started, RFC 3339 UTC.
    pub started_at: String,
    /// When the gate ended, RFC 3339 UTC.
    pub ended_at: String,
    /// Who ran the gate (the submitting actor).
    pub actor: String,
}

impl Receipt {
    /// The unsigned in-toto Statement with this receipt as its predicate and the module as its
    /// subject (no subject when there is no module). Issue 7 signs the statement's bytes.
    pub fn statement(&self) -> serde_json::Value {
        let subject: Vec<serde_json::Value> = self
            .subject
            .digest
            .map(|d| d.hex())
            .map(|hex| {
                serde_json::json!({
                    "name": self.subject.skill,
                    "digest": {"sha256": hex},
                })
            })
            .into_iter()
            .collect();
        serde_json::json!({
            "_type": IN_TOTO_STATEMENT_TYPE,
            "subject": subject,
            "predicateType": RECEIPT_PREDICATE_TYPE,
            "predicate": self,
        })
    }

    /// The receipt as canonical JSON bytes (sorted keys, no whitespace): what the store keeps.
    pub fn to_bytes(&self) -> Result<Vec<u8>, serde_json::Error> {
        crate::canonical::canonical_json(self)
    }
}

/// Builds a receipt while a gate runs: records the start time, then findings and facts.
#[derive(Debug)]
pub struct GateRun {
    gate: GateId,
    inputs: BTreeMap<String, Digest>,
    findings: Vec<GateFinding>,
    facts: serde_json::Map<String, serde_json::Value>,
    started_at: String,
}

impl GateRun {
    /// Starts gate `name` at `version` now.
    pub fn start(name: &str, version: &str) -> Self {
        Self {
            gate: GateId {
                name: name.to_owned(),
                version: version.to_owned(),
            },
            inputs: BTreeMap::new(),
            findings: Vec::new(),
            facts: serde_json::Map::new(),
            started_at: now(),
        }
    }

    /// Records an input digest.
    pub fn input(&mut self, name: &str, digest: Digest) -> &mut Self {
        self.inputs.insert(name.to_owned(), digest);
        self
    }

    /// Records a finding.
    pub fn finding(&mut self, f: GateFinding) -> &mut Self {
        self.findings.push(f);
        self
    }

    /// Records a fact.
    pub fn fact(&mut self, name: &str, value: impl Serialize) -> &mut Self {
        let v = serde_json::to_value(value).unwrap_or(serde_json::Value::Null);
        self.facts.insert(name.to_owned(), v);
        self
    }

    /// True when no finding has been recorded.
    pub fn clean(&self) -> bool {
        self.findings.is_empty()
    }

    /// Ends the gate now.
    pub fn finish(self, subject: &ReceiptSubject, actor: &str) -> Receipt {
        Receipt {
            schema: RECEIPT_SCHEMA.to_owned(),
            verdict: Verdict::overall(self.findings.iter().map(|f| f.verdict)),
            gate: self.gate,
            subject: subject.clone(),
            inputs: self.inputs,
            findings: self.findings,
            facts: serde_json::Value::Object(self.facts),
            started_at: self.started_at,
            ended_at: now(),
            actor: actor.to_owned(),
        }
    }
}
