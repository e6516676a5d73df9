//! libFuzzer target: [`covrank_fuzz::ascii_grid`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| covrank_fuzz::ascii_grid(data));
