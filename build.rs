//! Compiles `proto/` with protox (pure Rust; no system protoc), writes the
//! descriptor set that gRPC reflection serves, and derives serde on the
//! request messages so that HTTP/JSON requests use the same types as gRPC
//! (and their OpenAPI schemas, named after the proto messages).
use std::path::PathBuf;

use prost::Message;

/// Request messages that HTTP/JSON bodies deserialize into (the top-level
/// request, with its oneofs, is `service::json::PlanRequestJson`).
const REQUEST_MESSAGES: &[&str] = &[
    "PointCloud2",
    "PointField",
    "QuantizedCloud",
    "DepthImage",
    "CameraInfo",
    "JointState",
    "Pose",
    "Vector3",
    "Quaternion",
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=proto");
    let fds = protox::compile(["grasp/v1/planner.proto"], ["proto"])?;
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out.join("grasp_v1_descriptor.bin"), fds.encode_to_vec())?;
    let mut b = tonic_prost_build::configure()
        .build_client(true)
        .build_server(true);
    for m in REQUEST_MESSAGES {
        b = b.message_attribute(
            format!(".grasp.v1.{m}"),
            format!(
                "#[derive(serde::Serialize, serde::Deserialize, utoipa::ToSchema)] \
                 #[serde(default, deny_unknown_fields)] #[schema(as = grasp::v1::{m})]"
            ),
        );
    }
    for m in ["PointCloud2", "QuantizedCloud", "DepthImage"] {
        b = b
            .field_attribute(
                format!(".grasp.v1.{m}.data"),
                "#[serde(with = \"crate::service::json::base64\")] \
                 #[schema(value_type = String, format = Byte, default = \"\")]",
            )
            .field_attribute(
                format!(".grasp.v1.{m}.codec"),
                "#[serde(with = \"crate::service::json::codec\")] \
                 #[schema(value_type = crate::service::json::CodecName, default = \"none\")]",
            );
    }
    b.compile_fds(fds)?;
    Ok(())
}
