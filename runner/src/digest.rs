//! The one digest form of the runner's reports and caches.

/// `sha256:<hex>` of `bytes`.
pub fn digest(bytes: &[u8]) -> String {
    policy::Digest::of(bytes).to_string()
}
