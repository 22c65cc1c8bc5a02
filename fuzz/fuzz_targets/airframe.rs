//! libFuzzer entry point of `supertwist::fuzz::airframe`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| supertwist::fuzz::airframe(data));
