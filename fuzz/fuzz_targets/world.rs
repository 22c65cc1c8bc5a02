//! libFuzzer entry point of `supertwist::fuzz::world`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| supertwist::fuzz::world(data));
