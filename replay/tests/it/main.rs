//! Integration tests of the replay crate (one test binary, modules per concern).

mod builder;
mod corpus_gen;
mod corpus_tests;
mod engine_tests;
mod guests;
mod modules;
mod recovery_tests;
