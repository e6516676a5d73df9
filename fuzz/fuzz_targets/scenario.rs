//! libFuzzer target: [`covrank_fuzz::scenario`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| covrank_fuzz::scenario(data));
