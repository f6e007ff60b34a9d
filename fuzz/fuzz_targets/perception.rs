//! libFuzzer target `perception`: a frame decoded, viewed and perceived (graspd_fuzzing::perception).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| graspd_fuzzing::perception(data));
