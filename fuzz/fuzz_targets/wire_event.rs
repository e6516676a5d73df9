//! libFuzzer target: [`covrank_fuzz::wire_event`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| covrank_fuzz::wire_event(data));
