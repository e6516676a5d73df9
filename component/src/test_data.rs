//! Where the unit tests find the real DEMs committed under the workspace's `tests/data/`
//! (provenance in `tests/data/README.md`). `COVRANK_TEST_DATA` points elsewhere.

use std::path::PathBuf;

/// The folder of the test DEMs: `$COVRANK_TEST_DATA`, or the workspace's `tests/data`.
pub(crate) fn dir() -> PathBuf {
    match std::env::var_os("COVRANK_TEST_DATA") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data"),
    }
}
