//! libFuzzer entry point of `supertwist::fuzz::protocol`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| supertwist::fuzz::protocol(data));
