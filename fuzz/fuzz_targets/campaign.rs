//! libFuzzer entry point of `supertwist::fuzz::campaign`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| supertwist::fuzz::campaign(data));
