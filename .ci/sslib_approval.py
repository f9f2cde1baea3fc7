#!/usr/bin/env python3
"""Signs an airlock approval with securesystemslib, for airlock to verify (the other direction
of .ci/verify_dsse.py).

Usage: python3 .ci/sslib_approval.py STORE KEY OUT

STORE is an airlock store holding at least one approval (the one `review::dsse_fixture_store`
keeps); KEY the reviewer's PKCS#8 PEM private key file (the one airlock's approval named);
OUT where to write the new DSSE envelope. The script takes the newest approval's in-toto
Statement, gives it a new `approval_id` (so it is this script's approval, not a copy), and
signs it with securesystemslib's CryptoSigner over a key loaded by `cryptography`: the
envelope carries securesystemslib's own keyid, not airlock's. No airlock code is used.
`cargo test -p promotion --test it keys::securesystemslib_approval_verifies` then attaches the
envelope to the candidate and verifies it with airlock (AIRLOCK_SSLIB_STORE, AIRLOCK_SSLIB_APPROVAL).
Exits 0 when written, 1 when the store has no approval or the key is not the reviewer's, 2 on
bad usage.
"""

import base64
import hashlib
import json
import os
import sys

from cryptography.hazmat.primitives import serialization
from securesystemslib.dsse import Envelope
from securesystemslib.signer import CryptoSigner

PAYLOAD_TYPE = "application/vnd.in-toto+json"
APPROVAL = "https://airlock.invalid/attestations/approval/v1"
KIND = "dev.airlock.kind"


def blob(root, digest):
    algo, _, hexd = digest.partition(":")
    if algo != "sha256" or len(hexd) != 64:
        raise ValueError(f"bad digest {digest}")
    with open(os.path.join(root, "blobs", "sha256", hexd), "rb") as f:
        data = f.read()
    if hashlib.sha256(data).hexdigest() != hexd:
        raise ValueError(f"blob {digest} does not hash to its name")
    return data


def main():
    if len(sys.argv) != 4:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    store, key_path, out = sys.argv[1:]
    with open(os.path.join(store, "index.json"), "rb") as f:
        index = json.load(f)
    approvals = [
        d for d in index.get("manifests", []) if (d.get("annotations") or {}).get(KIND) == "approval"
    ]
    if not approvals:
        print(f"sslib_approval: no approval in {store}", file=sys.stderr)
        return 1
    manifest = json.loads(blob(store, approvals[-1]["digest"]))
    theirs = json.loads(blob(store, manifest["layers"][0]["digest"]))
    statement = json.loads(base64.b64decode(theirs["payload"]))
    if statement.get("predicateType") != APPROVAL:
        print(f"sslib_approval: not an approval: {statement.get('predicateType')}", file=sys.stderr)
        return 1
    predicate = statement["predicate"]
    predicate["approval_id"] = "approval-sslib-" + hashlib.sha256(
        json.dumps(predicate, sort_keys=True).encode()
    ).hexdigest()[:12]

    with open(key_path, "rb") as f:
        private = serialization.load_pem_private_key(f.read(), password=None)
    raw = private.public_key().public_bytes(
        serialization.Encoding.Raw, serialization.PublicFormat.Raw
    )
    if raw.hex() != predicate["reviewer_key"]:
        print(
            f"sslib_approval: {key_path} is not the key of reviewer {predicate['reviewer']}",
            file=sys.stderr,
        )
        return 1
    signer = CryptoSigner(private)
    env = Envelope(json.dumps(statement).encode(), PAYLOAD_TYPE, {})
    env.sign(signer)
    doc = env.to_dict()
    keyid = doc["signatures"][0]["keyid"]
    airlock_keyid = hashlib.sha256(raw).hexdigest()
    if keyid == airlock_keyid:
        print("sslib_approval: securesystemslib used airlock's keyid", file=sys.stderr)
        return 1
    with open(out, "w") as f:
        json.dump(doc, f)
    print(f"sslib_approval: {predicate['approval_id']} signed by securesystemslib (keyid {keyid[:16]}…) -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
