//! What the bench targets share.

pub mod engine_site;
