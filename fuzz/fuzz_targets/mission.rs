//! libFuzzer entry for [`workspace_fuzz::mission`]; the body and its invariants are there.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| workspace_fuzz::mission(data));
