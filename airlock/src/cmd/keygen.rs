//! `airlock keygen --out FILE`: a new ed25519 key for a reviewer or a submitter (private file,
//! mode 0600);
//! prints the public key to register in `policies/authority.toml`.

use std::path::PathBuf;

use clap::Args;
use serde_json::json;

use crate::{Global, Verdict};

/// Arguments of `airlock keygen`.
#[derive(Debug, Args)]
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
    if g.json {
        super::print_json(&json!({
            "file": a.out,
            "public_key": public_hex,
            "keyid": promotion::attest::keyid(&public),
        }))?;
    } else {
        outln!("{public_hex}");
        errln!(
            "airlock: private key written to `{}` (mode 0600); register the public key above as a [[reviewer]] or a [[submitter]] in authority.toml",
            a.out.display()
        );
    }
    Ok(Verdict::Pass)
}
