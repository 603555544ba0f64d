//! PCD files, every DATA kind (ascii, binary, binary_compressed).
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = graspd::cloud::pcd::parse_pcd(data, std::path::Path::new("fuzz.pcd"));
});
