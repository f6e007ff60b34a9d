//! libFuzzer target `rpc_requests`: bytes as one RPC's request, sent to its handler (graspd_fuzzing::rpc_requests).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| graspd_fuzzing::rpc_requests(data));
