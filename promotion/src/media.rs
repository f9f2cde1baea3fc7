//! The names the store writes into OCI descriptors: media and artifact types, and the
//! `dev.airlock.*` annotations with the artifact kinds (a leaf: depends on nothing else in the
//! crate). The modules that used to hold them re-export them from their old paths.

/// Media type of a wasm artifact's config (CNCF wasm OCI artifact layout).
pub const WASM_CONFIG_MEDIA_TYPE: &str = "application/vnd.wasm.config.v0+json";
/// Media type of a wasm module layer.
pub const WASM_LAYER_MEDIA_TYPE: &str = "application/wasm";
/// Artifact type (and layer media type) of a gate receipt.
pub const RECEIPT_MEDIA_TYPE: &str = "application/vnd.airlock.receipt.v1+json";
/// The OCI empty descriptor's media type and content.
pub const EMPTY_MEDIA_TYPE: &str = "application/vnd.oci.empty.v1+json";
/// The media type of a DSSE envelope (the artifact type of attestations and approvals).
pub const DSSE_MEDIA_TYPE: &str = "application/vnd.dsse.envelope.v1+json";
/// The DSSE payload type of an in-toto statement.
pub const IN_TOTO_PAYLOAD_TYPE: &str = "application/vnd.in-toto+json";

/// Annotation: what an index entry is (`candidate` or `receipt` or another artifact kind).
pub const ANN_KIND: &str = "dev.airlock.kind";
/// Annotation: skill name.
pub const ANN_SKILL_NAME: &str = "dev.airlock.skill.name";
/// Annotation: skill version.
pub const ANN_SKILL_VERSION: &str = "dev.airlock.skill.version";
/// Annotation: candidate status (a [`crate::CandidateStatus`]).
pub const ANN_STATUS: &str = "dev.airlock.status";
/// Annotation: module digest (`sha256:`).
pub const ANN_MODULE_DIGEST: &str = "dev.airlock.module.digest";
/// Annotation: gate name of a receipt.
pub const ANN_GATE: &str = "dev.airlock.gate";
/// Annotation: verdict of a receipt.
pub const ANN_VERDICT: &str = "dev.airlock.verdict";
/// Annotation: the manifest digest an artifact refers to (mirrors its `subject`).
pub const ANN_SUBJECT: &str = "dev.airlock.subject";
/// OCI annotation: the reference name (`oci:STORE:REF`).
pub const ANN_REF_NAME: &str = "org.opencontainers.image.ref.name";

/// The `dev.airlock.kind` of a candidate's index entry.
pub const KIND_CANDIDATE: &str = "candidate";
/// The `dev.airlock.kind` of a gate receipt.
pub const KIND_RECEIPT: &str = "receipt";
/// The `dev.airlock.kind` of a signed receipt.
pub const KIND_ATTESTATION: &str = "attestation";
/// The `dev.airlock.kind` of an approval artifact.
pub const KIND_APPROVAL: &str = "approval";
/// The `dev.airlock.kind` of a submission artifact.
pub const KIND_SUBMISSION: &str = "submission";
