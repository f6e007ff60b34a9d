//! libFuzzer target `ik`: inverse kinematics of an arbitrary pose on an arbitrary chain (graspd_fuzzing::ik).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| graspd_fuzzing::ik(data));
