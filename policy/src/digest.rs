//! The one content digest every document names: `sha256:<64 lowercase hex>`.
//!
//! Modules, requests, policies, corpora, blobs and receipts are all named by the sha256 of
//! their bytes, written `sha256:` and 64 lowercase hex digits (the OCI descriptor form). A
//! [`Digest`] is parsed once at the door ([`str::parse`], or serde), compared as 32 bytes and
//! displayed in that one form; nothing else formats or slices digest strings.
//!
//! ```
//! use policy::Digest;
//! let d = Digest::of(b"abc");
//! assert_eq!(
//!     d.to_string(),
//!     "sha256:ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
//! );
//! assert_eq!(d.to_string().parse::<Digest>().unwrap(), d);
//! assert!("sha256:BA78".parse::<Digest>().is_err());
//! ```

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use sha2::{Digest as _, Sha256};

/// The algorithm prefix of every digest.
pub const PREFIX: &str = "sha256:";

/// A sha256 digest: 32 bytes, written `sha256:<hex>`.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Digest([u8; 32]);

/// Why a text is not a digest.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DigestError {
    /// It does not start with `sha256:`.
    #[error("a digest starts with `sha256:`")]
    Prefix,
    /// The hex part is not 64 lowercase hex digits.
    #[error("a digest is `sha256:` and 64 lowercase hex digits")]
    Hex,
}

impl Digest {
    /// The digest whose 32 bytes are `bytes` (a constant such as a chain's genesis).
    pub const fn from_bytes(bytes: [u8; 32]) -> Digest {
        Digest(bytes)
    }

    /// The digest of `bytes`.
    pub fn of(bytes: &[u8]) -> Digest {
        Digest(Sha256::digest(bytes).into())
    }

    /// The digest a hasher has accumulated (for content hashed in parts).
    pub fn finish(hasher: Sha256) -> Digest {
        Digest(hasher.finalize().into())
    }

    /// The raw 32 bytes.
    pub fn bytes(&self) -> &[u8; 32] {
        &self.0
    }

    /// The 64 lowercase hex digits without the prefix (an OCI blob's file name).
    pub fn hex(&self) -> String {
        hex::encode(self.0)
    }

    /// The digest written as bare hex (an OCI blob's file name, an in-toto subject's
    /// `digest.sha256`): exactly 64 lowercase hex digits.
    pub fn from_hex(hex: &str) -> Result<Digest, DigestError> {
        let mut out = [0u8; 32];
        let lower = hex
            .bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b));
        if hex.len() != 64 || !lower {
            return Err(DigestError::Hex);
        }
        hex::decode_to_slice(hex, &mut out).map_err(|_| DigestError::Hex)?;
        Ok(Digest(out))
    }

    /// The hex part of `text` when it is a well-formed digest (without allocating).
    pub fn hex_of(text: &str) -> Option<&str> {
        let hex = text.strip_prefix(PREFIX)?;
        (hex.len() == 64
            && hex
                .bytes()
                .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b)))
        .then_some(hex)
    }
}

impl FromStr for Digest {
    type Err = DigestError;

    fn from_str(s: &str) -> Result<Digest, DigestError> {
        if !s.starts_with(PREFIX) {
            return Err(DigestError::Prefix);
        }
        Digest::from_hex(&s[PREFIX.len()..])
    }
}

impl fmt::Display for Digest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{PREFIX}{}", hex::encode(self.0))
    }
}

impl fmt::Debug for Digest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

impl Serialize for Digest {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Digest {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Digest, D::Error> {
        let text = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

impl From<[u8; 32]> for Digest {
    fn from(bytes: [u8; 32]) -> Digest {
        Digest(bytes)
    }
}

impl From<Digest> for String {
    fn from(d: Digest) -> String {
        d.to_string()
    }
}

impl From<&Digest> for String {
    fn from(d: &Digest) -> String {
        d.to_string()
    }
}

impl PartialEq<str> for Digest {
    fn eq(&self, other: &str) -> bool {
        other.parse::<Digest>().is_ok_and(|o| o == *self)
    }
}

impl PartialEq<&str> for Digest {
    fn eq(&self, other: &&str) -> bool {
        *self == **other
    }
}

impl PartialEq<String> for Digest {
    fn eq(&self, other: &String) -> bool {
        *self == **other
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_display_round_trip_and_refuse_other_forms() {
        let d = Digest::of(b"");
        let text = d.to_string();
        assert_eq!(
            text,
            "sha256:e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
        assert_eq!(text.parse::<Digest>(), Ok(d));
        assert_eq!(Digest::hex_of(&text), Some(d.hex().as_str()));
        assert_eq!(Digest::from_hex(&d.hex()), Ok(d));
        assert_eq!(Digest::from_hex(&text), Err(DigestError::Hex));
        for bad in [
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855",
            "sha512:e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855",
        ] {
            assert_eq!(bad.parse::<Digest>(), Err(DigestError::Prefix), "{bad}");
        }
        for bad in [
            "sha256:",
            "sha256:E3B0C44298FC1C149AFBF4C8996FB92427AE41E4649B934CA495991B7852B855",
            "sha256:e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b85",
            "sha256:e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b8555",
            "sha256:g3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855",
        ] {
            assert_eq!(bad.parse::<Digest>(), Err(DigestError::Hex), "{bad}");
            assert_eq!(Digest::hex_of(bad), None, "{bad}");
        }
    }

    #[test]
    fn serde_is_the_string_form_and_refuses_a_malformed_one() {
        let d = Digest::of(b"abc");
        let json = serde_json::to_string(&d).unwrap();
        assert_eq!(json, format!("\"{d}\""));
        assert_eq!(serde_json::from_str::<Digest>(&json).unwrap(), d);
        assert!(serde_json::from_str::<Digest>("\"sha256:00\"").is_err());
        let mut h = Sha256::new();
        h.update(b"a");
        h.update(b"bc");
        assert_eq!(Digest::finish(h), d);
        let text: String = d.to_string();
        let other: String = Digest::of(b"abd").to_string();
        assert!(d == text && d == text.as_str());
        assert!(d != "sha256:00" && d != other);
    }
}
