//! libFuzzer entry point of `supertwist::fuzz::datagram`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| supertwist::fuzz::datagram(data));
