//! The fuzz target bodies (shared with the workspace's stable corpus test, `tests/fuzz_corpus.rs`).

mod bodies;

pub use bodies::*;
