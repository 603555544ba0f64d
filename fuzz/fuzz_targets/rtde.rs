//! RTDE: a package off the wire, then the setup reply and data package
//! parsers the client and the simulated controller use.
#![no_main]
use graspd::ur::rtde;
const NAMES: [&str; 4] = ["timestamp", "actual_q", "actual_qd", "runtime_state"];
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let mut r = data;
    while let Ok((_, payload)) = rtde::read_package(&mut r) {
        if let Ok(recipe) = rtde::Recipe::from_reply(&NAMES, &payload) {
            let _ = recipe.decode(&payload);
        }
        let _ = rtde::TextMessage::parse(&payload);
    }
    if let Ok(recipe) = rtde::Recipe::from_reply(&NAMES, b"\x01DOUBLE,VECTOR6D,VECTOR6D,UINT32") {
        let _ = recipe.decode(data);
    }
});
