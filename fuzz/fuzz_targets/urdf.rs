//! libFuzzer target `urdf`: a URDF or DH document (and link names) into the chain builders (graspd_fuzzing::urdf).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| graspd_fuzzing::urdf(data));
