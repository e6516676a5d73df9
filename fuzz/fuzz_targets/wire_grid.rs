//! libFuzzer target: [`covrank_fuzz::wire_grid`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| covrank_fuzz::wire_grid(data));
