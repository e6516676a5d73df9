//! covrank wire contract (filled in by the IPC issue).
#![forbid(unsafe_code)]
