//! What the broker knows a call by besides its id: the digest of its canonical content.

use guest_sdk::SkillCall;

/// `sha256:<hex>` of a call's canonical content (`SkillCall::canonical_content`): what a
/// result's `call_digest` must equal for a repeated key to be `already-executed`.
pub fn call_digest(call: &SkillCall) -> policy::Digest {
    policy::Digest::of(call.canonical_content().as_ref())
}
