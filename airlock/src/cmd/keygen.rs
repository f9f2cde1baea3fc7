//! `airlock keygen --out FILE`: a new ed25519 key for a reviewer or a submitter, written as a
//! PKCS#8 PEM private key file (mode 0600, readable by `openssl pkey`); prints the public key
//! to register in `policies/authority.toml`, as SPKI PEM and as hex (for older tables).

use std::path::PathBuf;

use clap::Args;
use serde_json::json;

use crate::verb::{Global, Verdict};

/// Arguments of `airlock keygen`.
#[derive(Debug, Args)]
#[command(after_help = "\
The private key file is PKCS#8 PEM (`-----BEGIN PRIVATE KEY-----`, RFC 8410), mode 0600: \
`openssl pkey -in FILE -pubout` prints the same public key. stdout gets the public key as SPKI \
PEM (`-----BEGIN PUBLIC KEY-----`), then as 64 hex digits; either goes in `public_key` of a \
[[reviewer]] or [[submitter]] in authority.toml (PEM as a TOML multi-line string, \
public_key = \"\"\"...\"\"\"). With --json: {file, format, public_key (hex), public_key_pem, keyid}. \
Older JSON key files (`airlock.ed25519-key/v1`) are still read by --key.")]
pub struct KeygenArgs {
    /// Where to write the private key file (refused when it exists).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

/// Writes the key; exit 0, or 2 when the file cannot be written.
pub fn run(g: &Global, a: &KeygenArgs) -> anyhow::Result<Verdict> {
    let key = promotion::attest::generate_key()?;
    promotion::attest::write_key_file(&a.out, &key)?;
    let public = key.verifying_key();
    let public_hex = promotion::attest::key_hex(&public);
    let public_pem = promotion::attest::public_key_pem(&public)?;
    if g.json {
        super::print_json(&json!({
            "file": a.out,
            "format": "pkcs8-pem",
            "public_key": public_hex,
            "public_key_pem": public_pem,
            "keyid": promotion::attest::keyid(&public),
        }))?;
    } else {
        out!("{public_pem}");
        outln!("{public_hex}");
        errln!(
            "airlock: private key written to `{}` (PKCS#8 PEM, mode 0600); register the public key above (the PEM block, or the hex line for an older table) as a [[reviewer]] or a [[submitter]] in authority.toml",
            a.out.display()
        );
    }
    Ok(Verdict::Pass)
}
