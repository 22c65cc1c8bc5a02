//! libFuzzer entry point of `supertwist::fuzz::frames`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| supertwist::fuzz::frames(data));
