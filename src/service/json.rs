//! serde helpers for the HTTP/JSON form of the proto request messages:
//! bytes as base64, codecs as names.

/// `bytes` fields as standard base64 strings.
pub mod base64 {
    use base64::Engine;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(data: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&base64::engine::general_purpose::STANDARD.encode(data))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        let s = String::deserialize(d)?;
        base64::engine::general_purpose::STANDARD
            .decode(s.as_bytes())
            .map_err(|e| serde::de::Error::custom(format!("data is not base64: {e}")))
    }
}

/// `Codec` fields as `"none"`, `"zstd"` or `"lz4"`.
pub mod codec {
    use serde::{Deserialize, Deserializer, Serializer};

    use crate::service::proto::Codec;

    pub fn serialize<S: Serializer>(codec: &i32, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(match Codec::try_from(*codec) {
            Ok(Codec::Zstd) => "zstd",
            Ok(Codec::Lz4) => "lz4",
            _ => "none",
        })
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<i32, D::Error> {
        let s = String::deserialize(d)?;
        Ok(match s.to_ascii_lowercase().as_str() {
            "" | "none" => Codec::None,
            "zstd" => Codec::Zstd,
            "lz4" => Codec::Lz4,
            other => {
                return Err(serde::de::Error::custom(format!(
                    "codec {other:?} is not one of none, zstd, lz4"
                )))
            }
        } as i32)
    }
}

/// The codec names the JSON form accepts (case-insensitive; `""` is `none`).
#[derive(utoipa::ToSchema)]
#[schema(as = Codec)]
#[allow(
    dead_code,
    reason = "a schema only: `codec::deserialize` parses the names"
)]
pub enum CodecName {
    #[schema(rename = "none")]
    None,
    #[schema(rename = "zstd")]
    Zstd,
    #[schema(rename = "lz4")]
    Lz4,
}

/// `POST /v1/plan` as JSON: the fields of `grasp.v1.PlanRequest`, with each
/// oneof member as an optional top-level key (the proto3 JSON mapping's
/// shape), bytes as base64 and codecs as names.
#[derive(Debug, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = PlanRequest)]
pub struct PlanRequestJson {
    /// The robot profile to plan for (`GET /v1/robots`).
    #[serde(default)]
    #[schema(required = true)]
    pub robot_id: String,
    /// Names the request in the answer and the log (else `x-request-id`, or made up).
    #[serde(default)]
    pub request_id: String,
    /// The cloud, one of `point_cloud`, `quantized`, `depth`: a
    /// sensor_msgs/PointCloud2 with FLOAT32 x, y, z ...
    #[serde(skip_serializing_if = "Option::is_none")]
    pub point_cloud: Option<proto::PointCloud2>,
    /// ... or int16 x, y, z at `scale_m` (6 bytes a point) ...
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quantized: Option<proto::QuantizedCloud>,
    /// ... or a depth image with its camera's K.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub depth: Option<proto::DepthImage>,
    /// Where the sensor was, one of `joint_state` (the robot's forward
    /// kinematics) or `world_from_sensor`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joint_state: Option<proto::JointState>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub world_from_sensor: Option<proto::Pose>,
    /// The robot will not look again: never answer a next view; where one
    /// would be asked, the footprint fallback's grasp or `no_grasp`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub last_view: bool,
}

use crate::service::error::ServiceError;
use crate::service::proto;

/// A gRPC request in its JSON form (what `graspd call --http` posts).
impl From<&proto::PlanRequest> for PlanRequestJson {
    fn from(req: &proto::PlanRequest) -> Self {
        use proto::plan_request::{Cloud, SensorPose};
        let mut j = PlanRequestJson {
            robot_id: req.robot_id.clone(),
            request_id: req.request_id.clone(),
            point_cloud: None,
            quantized: None,
            depth: None,
            joint_state: None,
            world_from_sensor: None,
            last_view: req.last_view,
        };
        match req.cloud.clone() {
            Some(Cloud::PointCloud(p)) => j.point_cloud = Some(p),
            Some(Cloud::Quantized(q)) => j.quantized = Some(q),
            Some(Cloud::Depth(d)) => j.depth = Some(d),
            None => {}
        }
        match req.sensor_pose.clone() {
            Some(SensorPose::JointState(s)) => j.joint_state = Some(s),
            Some(SensorPose::WorldFromSensor(p)) => j.world_from_sensor = Some(p),
            None => {}
        }
        j
    }
}

impl TryFrom<PlanRequestJson> for proto::PlanRequest {
    type Error = ServiceError;

    fn try_from(j: PlanRequestJson) -> Result<Self, ServiceError> {
        use proto::plan_request::{Cloud, SensorPose};
        let PlanRequestJson {
            robot_id,
            request_id,
            point_cloud,
            quantized,
            depth,
            joint_state,
            world_from_sensor,
            last_view,
        } = j;
        let clouds = [
            point_cloud.map(Cloud::PointCloud),
            quantized.map(Cloud::Quantized),
            depth.map(Cloud::Depth),
        ];
        let mut clouds = clouds.into_iter().flatten();
        let cloud = clouds.next();
        if clouds.next().is_some() {
            return Err(ServiceError::invalid(
                "cloud",
                "give one of point_cloud, quantized, depth",
            ));
        }
        let poses = [
            joint_state.map(SensorPose::JointState),
            world_from_sensor.map(SensorPose::WorldFromSensor),
        ];
        let mut poses = poses.into_iter().flatten();
        let sensor_pose = poses.next();
        if poses.next().is_some() {
            return Err(ServiceError::invalid(
                "sensor_pose",
                "give one of joint_state, world_from_sensor",
            ));
        }
        Ok(proto::PlanRequest {
            robot_id,
            cloud,
            sensor_pose,
            request_id,
            last_view,
        })
    }
}
