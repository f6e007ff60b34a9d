//! libFuzzer target `sampler`: grasp planning on an arbitrary scene, or the metrics of a contact pair (graspd_fuzzing::sampler).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| graspd_fuzzing::sampler(data));
