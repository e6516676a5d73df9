//! covrank example host planner (filled in by the host issue).
#![forbid(unsafe_code)]
