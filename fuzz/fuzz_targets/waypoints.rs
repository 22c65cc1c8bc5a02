//! libFuzzer entry point of `supertwist::fuzz::waypoints`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| supertwist::fuzz::waypoints(data));
