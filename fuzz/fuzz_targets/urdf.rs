//! URDF text: parsing and the kinematic chain (joints, origins, collision
//! shapes) from base_link to tool0.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = graspd::robot::chain_from_str(text, "base_link", "tool0", "fuzz.urdf");
});
