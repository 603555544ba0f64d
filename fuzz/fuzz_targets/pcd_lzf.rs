//! LZF, as PCD's binary_compressed carries it: a fixed header, then the
//! fuzzer's bytes as the compressed body (sizes, then LZF data).
#![no_main]
const HEADER: &[u8] = b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n\
WIDTH 64\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 64\nDATA binary_compressed\n";
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let mut bytes = HEADER.to_vec();
    bytes.extend_from_slice(data);
    let _ = graspd::cloud::pcd::parse_pcd(&bytes, std::path::Path::new("fuzz.pcd"));
});
