//! libFuzzer target: [`covrank_fuzz::geotiff`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| covrank_fuzz::geotiff(data));
