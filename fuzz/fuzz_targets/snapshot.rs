//! libFuzzer target: [`covrank_fuzz::snapshot`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| covrank_fuzz::snapshot(data));
