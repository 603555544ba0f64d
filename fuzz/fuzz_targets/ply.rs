//! PLY files (ascii and binary).
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = graspd::cloud::ply::parse_ply(data, std::path::Path::new("fuzz.ply"));
});
