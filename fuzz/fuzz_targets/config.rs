//! The service's TOML configuration: parsing, then everything `serve`
//! derives from it before listening (robot profiles with their planner configurations, shares, limits).
#![no_main]
use graspd::service::config::ServiceConfig;
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(config) = toml::from_str::<ServiceConfig>(text) {
        let _ = config.profiles();
        let _ = config.shares();
        let _ = config.limits();
    }
});
