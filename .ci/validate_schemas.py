#!/usr/bin/env python3
"""Validates every JSON document of an airlock store against the project's JSON Schemas,
with an outside validator (Python `jsonschema`, Draft 2020-12), not airlock's own code.

Usage: python3 .ci/validate_schemas.py STORE_DIR [--verb VERB=FILE]... [--doc FILE]...
                                       [--envelope FILE]... [--schemas DIR] [--self-test]

It reads the OCI layout by hand: `oci-layout`, `index.json`, every manifest the index lists,
and each manifest's config and layers by their media type; every file under `blobs/sha256`
is hashed and must be reached that way (a JSON blob nothing names has no known type and
fails). A DSSE envelope's payload is decoded and checked against its payloadType's schema
(the in-toto Statement), and the statement's predicate against its predicateType's.
`registry.jsonl` is checked line by line, `registry.head` whole. `--verb run=out.json`
checks a verb's `--json` output, `--doc FILE` a document by its `schema` field,
`--envelope FILE` a DSSE envelope file with its payload and predicate.
`keys/` is not read (key files are secrets, not documents).

schemas/index.json maps media types, `schema` ids, predicate types, payload types, store
files and verbs to schema files; `$ref`s between schema files resolve through a
`referencing` registry holding every file of the schemas directory. A blob or document whose
type has no schema is a failure.

Prints one line per failure and counts per type; exits 0 when every document validates,
1 when one does not (or has no schema), 2 on bad usage or an unreadable store.
"""

import argparse
import base64
import collections
import hashlib
import json
import os
import sys

try:
    from jsonschema import Draft202012Validator
    from jsonschema.exceptions import best_match
    from referencing import Registry, Resource
    from referencing.jsonschema import DRAFT202012
except ImportError as e:  # pragma: no cover - told to the user
    print(f"validate_schemas: needs jsonschema >= 4.18 (pip install jsonschema): {e}",
          file=sys.stderr)
    sys.exit(2)

BASE = "https://airlock.invalid/schemas/"
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class Usage(Exception):
    pass


class Schemas:
    """The schema files, their index, and one compiled validator per file."""

    def __init__(self, directory):
        self.dir = directory
        index_path = os.path.join(directory, "index.json")
        try:
            with open(index_path, encoding="utf-8") as f:
                self.index = json.load(f)
        except (OSError, ValueError) as e:
            raise Usage(f"cannot read {index_path}: {e}") from e
        resources = []
        for name in sorted(os.listdir(directory)):
            if not name.endswith(".schema.json"):
                continue
            with open(os.path.join(directory, name), encoding="utf-8") as f:
                contents = json.load(f)
            Draft202012Validator.check_schema(contents)
            resources.append((BASE + name, Resource.from_contents(contents, DRAFT202012)))
        self.registry = Registry().with_resources(resources)
        self.files = {uri[len(BASE):] for uri, _ in resources}
        self.validators = {}

    def validator(self, file):
        if file not in self.files:
            raise Usage(f"schemas/index.json names `{file}`, which is not in {self.dir}")
        if file not in self.validators:
            self.validators[file] = Draft202012Validator(
                {"$ref": BASE + file}, registry=self.registry,
                format_checker=Draft202012Validator.FORMAT_CHECKER)
        return self.validators[file]

    def lookup(self, table, key):
        """The schema file for `key` in index table `table`: (found, file-or-None)."""
        t = self.index.get(table, {})
        if key in t:
            return True, t[key]
        return False, None


class Run:
    def __init__(self, schemas):
        self.schemas = schemas
        self.counts = collections.Counter()
        self.failures = []
        self.samples = {}

    def fail(self, where, why):
        self.failures.append(f"{where}: {why}")

    def check(self, where, doc, table, key, label=None):
        """Validates `doc` against the schema `index[table][key]`; counts it under `label`."""
        found, file = self.schemas.lookup(table, key)
        if not found or file is None:
            self.fail(where, f"no schema for {table} `{key}` in schemas/index.json")
            return False
        errors = list(self.schemas.validator(file).iter_errors(doc))
        if errors:
            e = best_match(errors)
            path = "/".join(str(p) for p in e.absolute_path) or "(root)"
            more = f" (+{len(errors) - 1} more)" if len(errors) > 1 else ""
            self.fail(where, f"{file} at {path}: {e.message[:300]}{more}")
            return False
        self.counts[label or f"{key} ({file})"] += 1
        self.samples.setdefault((table, key), (where, doc))
        return True

    def self_test(self):
        """One document of each closed type, with one field more, must be refused: proves the
        validator is not vacuous (a `$ref` that resolved to nothing would accept anything)."""
        tried = 0
        for (table, key), (where, doc) in sorted(self.samples.items()):
            _, file = self.schemas.lookup(table, key)
            with open(os.path.join(self.schemas.dir, file), encoding="utf-8") as f:
                target = json.load(f)
            if target.get("additionalProperties") is not False or not isinstance(doc, dict):
                continue
            bad = dict(doc, **{"field-nobody-writes": 1})
            if not list(self.schemas.validator(file).iter_errors(bad)):
                self.fail(f"self-test {where}", f"{file} accepts an unknown field")
            tried += 1
        if tried == 0:
            self.fail("self-test", "no closed document to mutate")
        return tried


def read_json(path, where):
    with open(path, "rb") as f:
        data = f.read()
    try:
        return json.loads(data)
    except ValueError as e:
        raise ValueError(f"{where} is not JSON: {e}") from e


def b64(text):
    text = text.replace("-", "+").replace("_", "/")
    return base64.b64decode(text + "=" * (-len(text) % 4), validate=True)


def check_envelope(run, where, env, kind):
    """A DSSE envelope: the envelope, its decoded payload, and the payload's predicate."""
    if not run.check(where, env, "mediaTypes", "application/vnd.dsse.envelope.v1+json",
                     f"DSSE envelope ({kind})"):
        return
    ptype = env["payloadType"]
    try:
        statement = json.loads(b64(env["payload"]))
    except ValueError as e:
        run.fail(where, f"payload is not base64 JSON: {e}")
        return
    if not run.check(f"{where} payload", statement, "payloadTypes", ptype,
                     f"in-toto Statement ({kind})"):
        return
    pred = statement["predicateType"]
    run.check(f"{where} predicate", statement["predicate"], "predicateTypes", pred,
              f"predicate {pred}")


class Store:
    def __init__(self, root):
        self.root = root
        self.blob_dir = os.path.join(root, "blobs", "sha256")
        if not os.path.isfile(os.path.join(root, "oci-layout")):
            raise Usage(f"`{root}` is not an airlock store (no oci-layout)")
        self.seen = set()
        self.checked = {}

    def blob(self, digest):
        algo, _, hexd = digest.partition(":")
        if algo != "sha256" or len(hexd) != 64:
            raise ValueError(f"bad digest `{digest}`")
        with open(os.path.join(self.blob_dir, hexd), "rb") as f:
            data = f.read()
        if hashlib.sha256(data).hexdigest() != hexd:
            raise ValueError(f"blob `{digest}` does not match its digest")
        self.seen.add(hexd)
        return data


def check_blob(run, store, desc, where, kind="?"):
    """One blob named by a descriptor, checked by the descriptor's media type."""
    media = desc.get("mediaType", "")
    digest = desc.get("digest", "")
    label = f"{where} {digest}"
    if (digest, media) in store.checked:  # each blob once (e.g. the shared empty config)
        return store.checked[(digest, media)]
    store.checked[(digest, media)] = None
    try:
        data = store.blob(digest)
    except (OSError, ValueError) as e:
        run.fail(label, f"cannot read: {e}")
        return None
    found, file = run.schemas.lookup("mediaTypes", media)
    if not found:
        run.fail(label, f"no schema for media type `{media}` in schemas/index.json")
        return None
    if file is None:  # a blob that is not JSON (the wasm module)
        try:
            json.loads(data)
        except ValueError:
            run.counts[f"{media} (not JSON)"] += 1
            return None
        run.fail(label, f"`{media}` is listed as not JSON, but the blob parses as JSON")
        return None
    try:
        doc = json.loads(data)
    except ValueError as e:
        run.fail(label, f"`{media}` blob is not JSON: {e}")
        return None
    if media == "application/vnd.dsse.envelope.v1+json":
        check_envelope(run, label, doc, kind)
    else:
        run.check(label, doc, "mediaTypes", media, f"{media} ({file})")
    store.checked[(digest, media)] = doc
    return doc


def check_store(run, root):
    store = Store(root)
    for name in ("oci-layout", "index.json"):
        doc = read_json(os.path.join(root, name), name)
        run.check(name, doc, "files", name, f"{name} ({run.schemas.index['files'][name]})")
    index = read_json(os.path.join(root, "index.json"), "index.json")
    for i, entry in enumerate(index.get("manifests", [])):
        kind = (entry.get("annotations") or {}).get("dev.airlock.kind", "?")
        where = f"index.json manifests[{i}] ({kind})"
        manifest = check_blob(run, store, entry, where)
        if not isinstance(manifest, dict):
            continue
        config = manifest.get("config")
        if isinstance(config, dict):
            check_blob(run, store, config, f"{where} config")
        for j, layer in enumerate(manifest.get("layers") or []):
            if isinstance(layer, dict):
                check_blob(run, store, layer, f"{where} layer[{j}]", kind)
    if os.path.isdir(store.blob_dir):
        for name in sorted(os.listdir(store.blob_dir)):
            if name.startswith(".tmp-") or name in store.seen:
                continue
            path = os.path.join(store.blob_dir, name)
            with open(path, "rb") as f:
                data = f.read()
            try:
                json.loads(data)
            except ValueError:
                run.fail(f"blob {name}", "named by no manifest in index.json: its type is unknown")
                continue
            run.fail(f"blob {name}", "a JSON blob named by no manifest: no media type, so no schema")
    log = os.path.join(root, "registry.jsonl")
    if os.path.exists(log):
        with open(log, "rb") as f:
            lines = [l for l in f.read().split(b"\n") if l]
        for n, line in enumerate(lines, 1):
            try:
                doc = json.loads(line)
            except ValueError as e:
                run.fail(f"registry.jsonl line {n}", f"not JSON: {e}")
                continue
            run.check(f"registry.jsonl line {n}", doc, "files", "registry.jsonl",
                      "registry.jsonl line (registry-entry.schema.json)")
    head = os.path.join(root, "registry.head")
    if os.path.exists(head):
        run.check("registry.head", read_json(head, "registry.head"), "files", "registry.head",
                  "registry.head (registry-head.schema.json)")


def main(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("store", nargs="?", help="an airlock store (OCI layout)")
    p.add_argument("--schemas", default=os.path.join(ROOT, "schemas"))
    p.add_argument("--verb", action="append", default=[], metavar="VERB=FILE",
                   help="a verb's --json output, checked against index.json `verbs`")
    p.add_argument("--doc", action="append", default=[], metavar="FILE",
                   help="a document checked by its `schema` field")
    p.add_argument("--envelope", action="append", default=[], metavar="FILE",
                   help="a DSSE envelope file (e.g. one another tool signed), checked with its "
                        "payload and predicate")
    p.add_argument("--self-test", action="store_true",
                   help="also check that one document of each closed type with an unknown "
                        "field added is refused")
    a = p.parse_args(argv)
    if not a.store and not a.verb and not a.doc and not a.envelope:
        p.print_usage(sys.stderr)
        return 2
    try:
        run = Run(Schemas(a.schemas))
        if a.store:
            check_store(run, a.store)
        for spec in a.verb:
            verb, sep, path = spec.partition("=")
            if not sep:
                raise Usage(f"--verb `{spec}`: expected VERB=FILE")
            file = run.schemas.index.get("verbs", {}).get(verb, "?")
            run.check(path, read_json(path, path), "verbs", verb, f"airlock {verb} --json ({file})")
        for path in a.doc:
            doc = read_json(path, path)
            sid = doc.get("schema") if isinstance(doc, dict) else None
            if not isinstance(sid, str):
                run.fail(path, "no `schema` field to tell its type")
                continue
            run.check(path, doc, "schemas", sid, f"{sid} document")
        for path in a.envelope:
            check_envelope(run, path, read_json(path, path), os.path.basename(path))
        tried = run.self_test() if a.self_test else None
    except Usage as e:
        print(f"validate_schemas: {e}", file=sys.stderr)
        return 2
    except (OSError, ValueError) as e:
        print(f"validate_schemas: {e}", file=sys.stderr)
        return 2
    for label, n in sorted(run.counts.items()):
        print(f"  {n:6d}  {label}")
    if tried is not None:
        print(f"self-test: {tried} closed document types refuse an unknown field")
    for f in run.failures:
        print(f"FAIL {f}")
    total = sum(run.counts.values())
    print(f"schemas: {total} documents valid, {len(run.failures)} failed")
    return 1 if run.failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
