//! A few rollout steps of every task on whatever loads (see
//! `interaug_fuzz_common::rollout_case`).
#![no_main]
#![forbid(unsafe_code)]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    interaug_fuzz_common::rollout_case(data);
});
