//! libFuzzer entry point of `supertwist::fuzz::plan`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| supertwist::fuzz::plan(data));
