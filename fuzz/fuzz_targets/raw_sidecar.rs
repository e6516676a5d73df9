//! libFuzzer target: [`covrank_fuzz::raw_sidecar`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| covrank_fuzz::raw_sidecar(data));
