//! libFuzzer entry point of `supertwist::fuzz::scenario`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| supertwist::fuzz::scenario(data));
