//! guest_sdk integration tests: the contract's JSON Schemas, its examples, and strict parsing.
//!
//! - `schemas`: `schemas/*.schema.json` are what the types generate (`AIRLOCK_BLESS=1` rewrites
//!   them), valid draft 2020-12 and closed.
//! - `examples`: every document example of CONTRACT.md §4 (copied to `tests/examples/`) parses,
//!   validates against its schema and round-trips.
//! - `variants`: one edit away from an example, each refused with the field and reason named.
//! - `dependencies`: what `guest_sdk` pulls into a guest is a reviewed list, no host crate.
//! - `malformed`: bytes that are not one JSON document (invalid UTF-8, trailing garbage, deep
//!   nesting) are refused without a panic or a stack overflow.

mod common;
mod dependencies;
mod examples;
mod malformed;
mod schemas;
mod variants;
