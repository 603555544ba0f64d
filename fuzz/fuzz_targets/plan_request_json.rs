//! `POST /v1/plan` as JSON: the JSON model, its conversion to the protobuf
//! request, and the rest of the path as for protobuf.
#![no_main]
#[path = "common.rs"]
mod common;
use graspd::service::json::PlanRequestJson;
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(json) = serde_json::from_slice::<PlanRequestJson>(data) {
        if let Ok(msg) = graspd::service::proto::PlanRequest::try_from(json) {
            common::serve(msg);
        }
    }
});
