//! Arbitrary bytes into `Model::from_blob` (first byte: the mode, see
//! `interaug_fuzz_common::from_blob_case`).
#![no_main]
#![forbid(unsafe_code)]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = interaug_fuzz_common::from_blob_case(data);
});
