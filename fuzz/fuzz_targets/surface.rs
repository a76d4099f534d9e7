#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| gersho_tests::fuzzing::surface(data));
