#!/usr/bin/env python3
"""Independent check of every DSSE envelope in an airlock store, with securesystemslib.

Usage: python3 .ci/verify_dsse.py STORE [--authority FILE]... [--self-test]

This does not use any airlock code. It reads the OCI layout (index.json, blobs/sha256),
recomputes the sha256 of every blob it reads, and for every artifact of kind `attestation`
(a signed gate receipt) or `approval` verifies the envelope with securesystemslib's DSSE
implementation:
  - attestations against the store's pipeline key (keys/pipeline.pub), and each must be an
    in-toto Statement v1 about the candidate module that names a receipt attached to it;
  - approvals against the reviewer's key registered in authority.toml ([[reviewer]]), bound
    to the candidate module and manifest;
  - submissions (kind `submission`) against the submitter's key registered in authority.toml
    ([[submitter]]), about the candidate module.
Every receipt must be covered by a verified attestation. Public keys (keys/pipeline.pub and
`public_key` in authority.toml) are SPKI PEM or, in older files, 64 hex digits; a PEM key is
read with `cryptography`, not airlock. Prints one line per problem and a closing
`dsse: N passed, M failed`; exits 1 when anything fails, 2 on bad usage.
"""

import argparse
import hashlib
import json
import os
import sys

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    tomllib = None

from securesystemslib.dsse import Envelope
from securesystemslib.signer import SSlibKey

STATEMENT = "https://in-toto.io/Statement/v1"
PAYLOAD_TYPE = "application/vnd.in-toto+json"
APPROVAL = "https://airlock.invalid/attestations/approval/v1"
SUBMISSION = "https://airlock.invalid/attestations/submission/v1"
KIND = "dev.airlock.kind"
SUBJECT = "dev.airlock.subject"
MODULE = "dev.airlock.module.digest"


class Store:
    def __init__(self, root):
        self.root = root

    def blob(self, digest):
        algo, _, hexd = digest.partition(":")
        if algo != "sha256" or len(hexd) != 64:
            raise ValueError(f"bad digest {digest}")
        with open(os.path.join(self.root, "blobs", "sha256", hexd), "rb") as f:
            data = f.read()
        actual = "sha256:" + hashlib.sha256(data).hexdigest()
        if actual != digest:
            raise ValueError(f"blob {digest} hashes to {actual}")
        return data

    def layer(self, manifest_digest):
        m = json.loads(self.blob(manifest_digest))
        layer = m["layers"][0]
        return layer["digest"], self.blob(layer["digest"])


def raw_hex(public_key):
    """The 64-hex form of an ed25519 public key given as SPKI PEM or hex."""
    text = public_key.strip()
    if not text.startswith("-----BEGIN"):
        bytes.fromhex(text)  # raises ValueError on anything else
        return text
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PublicKey

    key = serialization.load_pem_public_key(text.encode())
    if not isinstance(key, Ed25519PublicKey):
        raise ValueError(f"not an ed25519 public key: {type(key).__name__}")
    return key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw).hex()


def key_for(public_key):
    # securesystemslib matches keyids before it tries a key, so give the key airlock's keyid
    # (sha256 of the raw 32-byte public key, the one its envelopes carry).
    public_hex = raw_hex(public_key)
    keyid = hashlib.sha256(bytes.fromhex(public_hex)).hexdigest()
    return SSlibKey(keyid, "ed25519", "ed25519", {"public": public_hex})


def verify(envelope_bytes, key):
    env = Envelope.from_dict(json.loads(envelope_bytes))
    if env.payload_type != PAYLOAD_TYPE:
        raise ValueError(f"payload type {env.payload_type}")
    env.verify([key], 1)  # raises VerificationError
    st = json.loads(env.payload)
    if st.get("_type") != STATEMENT:
        raise ValueError(f"not an in-toto Statement v1: {st.get('_type')}")
    return st


def negative_controls(envelope_bytes, key):
    """A flipped signature bit and a changed payload must both fail verification."""
    import base64

    doc = json.loads(envelope_bytes)
    sig = bytearray(base64.b64decode(doc["signatures"][0]["sig"]))
    sig[0] ^= 1
    flipped = dict(doc, signatures=[dict(doc["signatures"][0], sig=base64.b64encode(bytes(sig)).decode())])
    changed = dict(doc, payload=base64.b64encode(base64.b64decode(doc["payload"]) + b" ").decode())
    for name, bad in (("flipped signature", flipped), ("changed payload", changed)):
        try:
            verify(json.dumps(bad).encode(), key)
        except Exception:  # noqa: BLE001 - any rejection is the expected outcome
            continue
        raise ValueError(f"self-test: a {name} was accepted")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("store")
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument(
        "--authority",
        action="append",
        help="TOML file(s) with [[reviewer]] tables (default: policies/authority.toml); repeatable",
    )
    ap.add_argument(
        "--self-test",
        action="store_true",
        help="also check that a changed signature and a changed payload are rejected",
    )
    args = ap.parse_args()
    if tomllib is None:
        print("verify_dsse: needs Python 3.11+ (tomllib)", file=sys.stderr)
        return 2
    try:
        store = Store(args.store)
        with open(os.path.join(args.store, "index.json"), "rb") as f:
            index = json.load(f)
        with open(os.path.join(args.store, "keys", "pipeline.pub")) as f:
            pipeline = key_for(f.read().strip())
        if not args.authority:
            args.authority = [os.path.join(here, "..", "policies", "authority.toml")]
        reviewers = {}
        submitters = {}
        for path in args.authority:
            with open(path, "rb") as f:
                doc = tomllib.load(f)
                reviewers.update({r["name"]: r for r in doc.get("reviewer", [])})
                submitters.update({r["name"]: r for r in doc.get("submitter", [])})
    except (OSError, ValueError, KeyError) as e:
        print(f"verify_dsse: cannot read store: {e}", file=sys.stderr)
        return 2

    passed, failed = 0, 0

    def bad(name, why):
        nonlocal failed
        failed += 1
        print(f"FAIL {name}: {why}")

    entries = index.get("manifests", [])
    candidates = {
        d["digest"]: d["annotations"][MODULE]
        for d in entries
        if (d.get("annotations") or {}).get(KIND) == "candidate"
    }
    receipts = {}  # receipt blob digest -> manifest digest
    signed = set()
    for d in entries:
        ann = d.get("annotations") or {}
        kind, subject = ann.get(KIND), ann.get(SUBJECT)
        if kind not in ("receipt", "attestation", "approval", "submission"):
            continue
        name = f"{kind} {d['digest']}"
        module = candidates.get(subject)
        try:
            blob_digest, data = store.layer(d["digest"])
            if module is None:
                raise ValueError(f"subject {subject} is not a candidate")
            if kind == "receipt":
                receipts[blob_digest] = d["digest"]
                continue
            if kind == "attestation":
                st = verify(data, pipeline)
                if args.self_test:
                    negative_controls(data, pipeline)
                receipt = st["predicate"]["airlock"]["receipt"]
                signed.add((subject, receipt))
            elif kind == "submission":
                # The submitter's registered key (found by name, unverified), then the signature.
                pred = json.loads(Envelope.from_dict(json.loads(data)).payload)["predicate"]
                r = submitters.get(pred["submitter"])
                if r is None:
                    raise ValueError(f"submitter {pred['submitter']} is not in {', '.join(args.authority)}")
                if raw_hex(r["public_key"]) != pred["submitter_key"]:
                    raise ValueError(f"signed with {pred['submitter_key']}, not {pred['submitter']}'s registered key")
                st = verify(data, key_for(r["public_key"]))
                if st.get("predicateType") != SUBMISSION:
                    raise ValueError(f"predicate {st.get('predicateType')}")
            else:
                # Find the reviewer first (unverified), then verify with their registered key.
                pred = json.loads(Envelope.from_dict(json.loads(data)).payload)["predicate"]
                r = reviewers.get(pred["reviewer"])
                if r is None:
                    raise ValueError(f"reviewer {pred['reviewer']} is not in {', '.join(args.authority)}")
                if raw_hex(r["public_key"]) != pred["reviewer_key"]:
                    raise ValueError(f"signed with {pred['reviewer_key']}, not {pred['reviewer']}'s registered key")
                st = verify(data, key_for(r["public_key"]))
                if st.get("predicateType") != APPROVAL:
                    raise ValueError(f"predicate {st.get('predicateType')}")
                if st["predicate"]["candidate"] != subject:
                    raise ValueError(f"approval for candidate {st['predicate']['candidate']}")
            subj = "sha256:" + st["subject"][0]["digest"]["sha256"]
            if subj != module:
                raise ValueError(f"statement about {subj}, not the candidate {module}")
            passed += 1
        except Exception as e:  # noqa: BLE001 - every failure is reported, none is fatal
            bad(name, f"{type(e).__name__}: {e}")
    for blob, manifest in receipts.items():
        subject = next(
            (d["annotations"][SUBJECT] for d in entries if d["digest"] == manifest), None
        )
        if (subject, blob) in signed:
            passed += 1
        else:
            bad(f"receipt {manifest}", f"no verified attestation names blob {blob}")
    print(f"dsse: {passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
