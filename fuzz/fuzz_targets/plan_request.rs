//! A protobuf `grasp.v1.PlanRequest`, as gRPC and `application/x-protobuf`
//! bodies carry it: decode, validation, every cloud decoder, FK, planning.
#![no_main]
use prost::Message;
#[path = "common.rs"]
mod common;
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(msg) = graspd::service::proto::PlanRequest::decode(data) {
        common::serve(msg);
    }
});
