//! The one function both adapters call: a decoded request in, a reply out.
//! Proto → domain conversion lives here too (`TryFrom`, destructuring every
//! field so that a new proto field does not compile until it is handled).

use std::sync::Arc;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::Serialize;

use super::error::ServiceError;
use super::proto;
use super::AppState;
use crate::cloud::wire::{self, Codec, DepthEncoding};
use crate::cloud::PointCloud;
use crate::planner::{self, Plan, Pose};
use crate::robot::RobotProfile;

/// A cloud as it arrived (still compressed).
#[derive(Debug, Clone)]
pub enum CloudBody {
    Points {
        height: u32,
        width: u32,
        fields: Vec<wire::Field>,
        is_bigendian: bool,
        point_step: u32,
        row_step: u32,
        data: Vec<u8>,
        codec: Codec,
    },
    Quantized {
        height: u32,
        width: u32,
        scale_m: f64,
        origin: [f64; 3],
        data: Vec<u8>,
        codec: Codec,
    },
    Depth {
        width: u32,
        height: u32,
        encoding: DepthEncoding,
        is_bigendian: bool,
        step: u32,
        data: Vec<u8>,
        codec: Codec,
        k: [f64; 9],
    },
}

impl CloudBody {
    /// The encoding's name, as the metrics label it.
    pub fn encoding_name(&self) -> &'static str {
        match self {
            Self::Points { .. } => "point_cloud2",
            Self::Quantized { .. } => "quantized",
            Self::Depth { .. } => "depth",
        }
    }

    /// The body's bytes as received (compressed).
    pub fn data_len(&self) -> usize {
        match self {
            Self::Points { data, .. } | Self::Quantized { data, .. } | Self::Depth { data, .. } => {
                data.len()
            }
        }
    }

    /// Decompresses and decodes, within `limits`. CPU work: run on the pool.
    pub fn decode(&self, limits: &wire::Limits) -> Result<PointCloud, ServiceError> {
        Ok(match self {
            Self::Points {
                height,
                width,
                fields,
                is_bigendian,
                point_step,
                row_step,
                data,
                codec,
            } => wire::decode_point_cloud2(
                &wire::PointCloud2 {
                    height: *height,
                    width: *width,
                    fields: fields.clone(),
                    is_bigendian: *is_bigendian,
                    point_step: *point_step,
                    row_step: *row_step,
                    data,
                    codec: *codec,
                },
                limits,
            )?,
            Self::Quantized {
                height,
                width,
                scale_m,
                origin,
                data,
                codec,
            } => wire::decode_quantized(
                &wire::Quantized {
                    height: *height,
                    width: *width,
                    scale_m: *scale_m,
                    origin: *origin,
                    data,
                    codec: *codec,
                },
                limits,
            )?,
            Self::Depth {
                width,
                height,
                encoding,
                is_bigendian,
                step,
                data,
                codec,
                k,
            } => wire::decode_depth(
                &wire::Depth {
                    width: *width,
                    height: *height,
                    encoding: *encoding,
                    is_bigendian: *is_bigendian,
                    step: *step,
                    data,
                    codec: *codec,
                    k: *k,
                },
                limits,
            )?,
        })
    }
}

/// Where the sensor was.
#[derive(Debug, Clone)]
pub enum SensorPose {
    Joints {
        names: Vec<String>,
        positions: Vec<f64>,
    },
    WorldFromSensor(Isometry3<f64>),
}

/// A validated request.
#[derive(Debug, Clone)]
pub struct PlanRequest {
    pub robot_id: String,
    pub cloud: CloudBody,
    pub sensor: SensorPose,
    pub request_id: String,
    /// The robot will not look again: no next view
    /// (`next_view.enabled = false` for this request).
    pub last_view: bool,
}

fn codec(v: i32, field: &str) -> Result<Codec, ServiceError> {
    match proto::Codec::try_from(v) {
        Ok(proto::Codec::Unspecified | proto::Codec::None) => Ok(Codec::None),
        Ok(proto::Codec::Zstd) => Ok(Codec::Zstd),
        Ok(proto::Codec::Lz4) => Ok(Codec::Lz4),
        Err(_) => Err(ServiceError::invalid(
            field,
            format!("{v} is not a Codec (0–3)"),
        )),
    }
}

fn pose_from_proto(p: proto::Pose, field: &str) -> Result<Isometry3<f64>, ServiceError> {
    let proto::Pose {
        position,
        orientation,
    } = p;
    let t = position
        .ok_or_else(|| ServiceError::invalid(format!("{field}.position"), "is required"))?;
    let q = orientation
        .ok_or_else(|| ServiceError::invalid(format!("{field}.orientation"), "is required"))?;
    let proto::Vector3 { x, y, z } = t;
    let proto::Quaternion {
        x: qx,
        y: qy,
        z: qz,
        w: qw,
    } = q;
    if ![x, y, z].iter().all(|v| v.is_finite()) {
        return Err(ServiceError::invalid(
            format!("{field}.position"),
            "must be finite",
        ));
    }
    let quat = Quaternion::new(qw, qx, qy, qz);
    if !(quat.norm().is_finite() && (quat.norm() - 1.0).abs() < 1e-3) {
        return Err(ServiceError::invalid(
            format!("{field}.orientation"),
            format!("norm {:.4} is not 1", quat.norm()),
        ));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_quaternion(quat),
    ))
}

fn pose_to_proto(iso: &Isometry3<f64>) -> proto::Pose {
    let p = Pose::from(iso);
    pose_msg(&p.position, &p.orientation)
}

fn pose_msg(position: &[f64; 3], orientation: &[f64; 4]) -> proto::Pose {
    proto::Pose {
        position: Some(proto::Vector3 {
            x: position[0],
            y: position[1],
            z: position[2],
        }),
        orientation: Some(proto::Quaternion {
            x: orientation[0],
            y: orientation[1],
            z: orientation[2],
            w: orientation[3],
        }),
    }
}

impl TryFrom<proto::PlanRequest> for PlanRequest {
    type Error = ServiceError;

    fn try_from(r: proto::PlanRequest) -> Result<Self, Self::Error> {
        let proto::PlanRequest {
            robot_id,
            cloud,
            sensor_pose,
            request_id,
            last_view,
        } = r;
        if robot_id.is_empty() {
            return Err(ServiceError::invalid("robot_id", "is required"));
        }
        if request_id.len() > 256 {
            return Err(ServiceError::invalid(
                "request_id",
                "longer than 256 characters",
            ));
        }
        use proto::plan_request::{Cloud, SensorPose as ProtoPose};
        let cloud = match cloud {
            None => {
                return Err(ServiceError::invalid(
                    "cloud",
                    "one of point_cloud, quantized or depth is required",
                ))
            }
            Some(Cloud::PointCloud(pc)) => {
                let proto::PointCloud2 {
                    height,
                    width,
                    fields,
                    is_bigendian,
                    point_step,
                    row_step,
                    data,
                    is_dense: _,
                    codec: c,
                } = pc;
                let fields = fields
                    .into_iter()
                    .map(|f| {
                        let proto::PointField {
                            name,
                            offset,
                            datatype,
                            count,
                        } = f;
                        wire::Field {
                            name,
                            offset,
                            datatype,
                            count,
                        }
                    })
                    .collect();
                CloudBody::Points {
                    height,
                    width,
                    fields,
                    is_bigendian,
                    point_step,
                    row_step,
                    data,
                    codec: codec(c, "point_cloud.codec")?,
                }
            }
            Some(Cloud::Quantized(q)) => {
                let proto::QuantizedCloud {
                    height,
                    width,
                    scale_m,
                    origin,
                    data,
                    codec: c,
                } = q;
                let o = origin.map_or([0.0; 3], |v| [v.x, v.y, v.z]);
                CloudBody::Quantized {
                    height,
                    width,
                    scale_m,
                    origin: o,
                    data,
                    codec: codec(c, "quantized.codec")?,
                }
            }
            Some(Cloud::Depth(d)) => {
                let proto::DepthImage {
                    width,
                    height,
                    encoding,
                    is_bigendian,
                    step,
                    data,
                    codec: c,
                    camera_info,
                } = d;
                let encoding = match encoding.as_str() {
                    "16UC1" | "mono16" => DepthEncoding::U16Mm,
                    "32FC1" => DepthEncoding::F32M,
                    other => {
                        return Err(ServiceError::invalid(
                            "depth.encoding",
                            format!("{other:?} is not 16UC1 (mm) or 32FC1 (m)"),
                        ))
                    }
                };
                let proto::CameraInfo {
                    k,
                    distortion_model: _,
                    d: _,
                } = camera_info.ok_or_else(|| {
                    ServiceError::invalid(
                        "depth.camera_info",
                        "is required (K gives the intrinsics)",
                    )
                })?;
                let k: [f64; 9] = k.try_into().map_err(|k: Vec<f64>| {
                    ServiceError::invalid(
                        "depth.camera_info.k",
                        format!("has {} values, needs 9 (row-major 3×3)", k.len()),
                    )
                })?;
                CloudBody::Depth {
                    width,
                    height,
                    encoding,
                    is_bigendian,
                    step,
                    data,
                    codec: codec(c, "depth.codec")?,
                    k,
                }
            }
        };
        let sensor = match sensor_pose {
            None => {
                return Err(ServiceError::invalid(
                    "sensor_pose",
                    "one of joint_state or world_from_sensor is required",
                ))
            }
            Some(ProtoPose::JointState(js)) => {
                let proto::JointState { name, position } = js;
                SensorPose::Joints {
                    names: name,
                    positions: position,
                }
            }
            Some(ProtoPose::WorldFromSensor(p)) => {
                SensorPose::WorldFromSensor(pose_from_proto(p, "world_from_sensor")?)
            }
        };
        Ok(Self {
            robot_id,
            cloud,
            sensor,
            request_id,
            last_view,
        })
    }
}

/// The id a request is known by: the message's `request_id`, else the
/// caller's `x-request-id` header (at most 256 characters, printable ASCII),
/// else one made here.
pub fn request_id(in_message: &str, header: Option<&str>) -> String {
    if !in_message.is_empty() {
        return in_message.to_string();
    }
    if let Some(h) = header.map(str::trim) {
        if !h.is_empty() && h.len() <= 256 && h.bytes().all(|b| (0x21..0x7f).contains(&b)) {
            return h.to_string();
        }
    }
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(1);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    format!("graspd-{:x}-{n}", std::process::id())
}

/// One line per request, after its answer: who, what, how long, how it ended.
pub fn log_request(
    transport: &str,
    request_id: &str,
    robot: &str,
    cloud: Option<(&str, usize)>,
    result: &Result<PlanReply, ServiceError>,
) {
    let (encoding, bytes) = cloud.unwrap_or(("", 0));
    let reply = result.as_ref().ok();
    let t = |f: fn(&ServerTimings) -> f64| reply.map(|r| f(&r.timings));
    let (message, code, error) = match result {
        Ok(_) => ("plan", tonic::Code::Ok, None),
        Err(e) => ("plan refused", e.codes().0, Some(e.to_string())),
    };
    tracing::info!(
        target: "graspd::request",
        request_id,
        robot,
        transport,
        encoding,
        bytes,
        points = reply.map(|r| r.plan.diagnostics.points_input),
        queue_ms = t(|t| t.queue_ms),
        decode_ms = t(|t| t.decode_ms),
        plan_ms = t(|t| t.plan_ms),
        total_ms = t(|t| t.total_ms),
        outcome = reply.map(|r| r.plan.outcome.name()),
        code = ?code,
        error,
        "{message}"
    );
}

/// Where the server spent a request's time [ms].
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq, utoipa::ToSchema)]
pub struct ServerTimings {
    pub queue_ms: f64,
    pub decode_ms: f64,
    pub plan_ms: f64,
    pub total_ms: f64,
}

/// The answer: the planner's JSON model (as `graspd plan --json` prints it)
/// plus what the server adds.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct PlanReply {
    #[serde(flatten)]
    pub plan: Plan,
    pub robot_id: String,
    pub request_id: String,
    /// The `world_from_sensor` used.
    pub world_from_sensor: Pose,
    pub timings: ServerTimings,
}

/// Decode, locate the sensor, plan: everything CPU-bound, on a pool thread
/// (and the request path `fuzz/` drives). `panic_id` is the fault
/// injection's request id.
pub fn work(
    profile: &RobotProfile,
    req: &PlanRequest,
    limits: &wire::Limits,
    panic_id: Option<&str>,
) -> Result<(Plan, Isometry3<f64>, f64), ServiceError> {
    let t = Instant::now();
    let cloud = req.cloud.decode(limits)?;
    let world_from_sensor = match &req.sensor {
        SensorPose::Joints { names, positions } => profile.world_from_sensor(names, positions)?,
        SensorPose::WorldFromSensor(p) => *p,
    };
    let decode_ms = t.elapsed().as_secs_f64() * 1e3;
    if panic_id.is_some_and(|id| id == req.request_id) {
        panic!("fault injection: request {:?}", req.request_id);
    }
    let plan = if req.last_view && profile.planner.next_view.enabled {
        planner::plan(&cloud, &world_from_sensor, &profile.planner.for_last_view())
    } else {
        planner::plan(&cloud, &world_from_sensor, &profile.planner)
    };
    Ok((plan, world_from_sensor, decode_ms))
}

/// Plans `req` for `caller`, honouring `deadline` before and during the work.
pub async fn plan(
    state: &Arc<AppState>,
    req: PlanRequest,
    caller: &super::auth::Caller,
    deadline: Option<Instant>,
) -> Result<PlanReply, ServiceError> {
    let start = Instant::now();
    if let Err(e) = state.auth().authorize(&req.robot_id, caller) {
        state.metrics.auth_failure(&e);
        return Err(e);
    }
    if deadline.is_some_and(|d| start >= d) {
        return Err(ServiceError::DeadlineExceeded { stage: "arriving" });
    }
    let profile = state.robot(&req.robot_id)?;
    state
        .metrics
        .received(req.cloud.encoding_name(), req.cloud.data_len());
    let limits = state.limits;
    let panic_id = state.panic_request_id.clone();
    let robot_id = req.robot_id.clone();
    let request_id = req.request_id.clone();
    let rx = state
        .pool
        .submit(&robot_id, deadline, move || {
            work(&profile, &req, &limits, panic_id.as_deref())
        })
        .inspect_err(|_| {
            let ms = start.elapsed().as_secs_f64() * 1e3;
            state.metrics.refused(&robot_id, ms);
        })?;
    let done = match deadline {
        Some(d) => {
            let left = d.saturating_duration_since(Instant::now());
            match tokio::time::timeout(left, rx).await {
                Ok(r) => r,
                Err(_) => {
                    return Err(ServiceError::DeadlineExceeded {
                        stage: "waiting for or running the planner",
                    })
                }
            }
        }
        None => rx.await,
    }
    .map_err(|_| ServiceError::Internal("the worker dropped the request".into()))??;
    let (plan, world_from_sensor, decode_ms) = done.value;
    let timings = ServerTimings {
        queue_ms: done.queue_wait.as_secs_f64() * 1e3,
        decode_ms,
        plan_ms: plan.diagnostics.total_ms,
        total_ms: start.elapsed().as_secs_f64() * 1e3,
    };
    state.metrics.durations(
        &robot_id,
        plan.outcome.name(),
        [
            ("queue", timings.queue_ms),
            ("decode", timings.decode_ms),
            ("plan", timings.plan_ms),
            ("total", timings.total_ms),
        ],
    );
    Ok(PlanReply {
        plan,
        robot_id,
        request_id,
        world_from_sensor: Pose::from(&world_from_sensor),
        timings,
    })
}

/// Parses a `grpc-timeout` value (`"250m"`, `"3S"`, …).
pub fn parse_grpc_timeout(v: &str) -> Option<Duration> {
    let (num, unit) = v.split_at(v.len().checked_sub(1)?);
    let n: u64 = num.parse().ok()?;
    Some(match unit {
        "H" => Duration::from_secs(n.checked_mul(3600)?),
        "M" => Duration::from_secs(n.checked_mul(60)?),
        "S" => Duration::from_secs(n),
        "m" => Duration::from_millis(n),
        "u" => Duration::from_micros(n),
        "n" => Duration::from_nanos(n),
        _ => return None,
    })
}

impl From<&PlanReply> for proto::PlanResponse {
    fn from(r: &PlanReply) -> Self {
        use planner::Outcome;
        let grasp = |g: &planner::Grasp| proto::Grasp {
            pose: Some(pose_msg(&g.position, &g.orientation)),
            opening_m: g.opening_m,
            object_width_m: g.object_width_m,
            delta_rad: g.delta_rad,
            z_diff_m: g.z_diff_m,
            score: g.score,
            pre_grasp: Some(pose_msg(&g.pre_grasp.position, &g.pre_grasp.orientation)),
            approach: g.approach.clone(),
        };
        let (outcome, g, alternatives, next_view) = match &r.plan.outcome {
            Outcome::Grasp {
                grasp: best,
                alternatives,
            } => (
                proto::Outcome::Grasp,
                Some(grasp(best)),
                alternatives.iter().map(grasp).collect(),
                None,
            ),
            Outcome::NextView { next_view: nv } => (
                proto::Outcome::NextView,
                None,
                Vec::new(),
                Some(proto::NextView {
                    sensor_pose: Some(pose_msg(&nv.sensor_position, &nv.sensor_orientation)),
                    rule: nv.rule.as_str().into(),
                    trigger: nv.trigger.as_str().into(),
                    alpha_rad: nv.alpha_rad,
                    beta_rad: nv.beta_rad,
                    main_plane_width_m: nv.main_plane_width_m,
                    distance_m: nv.distance_m,
                    alternatives: nv
                        .alternatives
                        .iter()
                        .map(|p| pose_msg(&p.position, &p.orientation))
                        .collect(),
                }),
            ),
            Outcome::NoObject => (proto::Outcome::NoObject, None, Vec::new(), None),
            Outcome::NoGrasp => (proto::Outcome::NoGrasp, None, Vec::new(), None),
        };
        let d = &r.plan.diagnostics;
        proto::PlanResponse {
            outcome: outcome as i32,
            reason: r.plan.reason.clone(),
            frame: r.plan.frame.to_string(),
            grasp: g,
            alternatives,
            next_view,
            table_plane: r
                .plan
                .object
                .as_ref()
                .and_then(|o| o.table_plane)
                .map(|p| p.to_vec())
                .unwrap_or_default(),
            object_extent: r
                .plan
                .object
                .as_ref()
                .map(|o| o.extent_m.to_vec())
                .unwrap_or_default(),
            object_pose: r.plan.object.as_ref().map(|o| {
                pose_msg(
                    &o.world_from_object.position,
                    &o.world_from_object.orientation,
                )
            }),
            diagnostics: Some(proto::Diagnostics {
                points_input: d.points_input as u64,
                points_finite_in_range: d.points_finite_in_range as u64,
                points_table: d.points_table as u64,
                points_above_table: d.points_above_table as u64,
                voxels: d.voxels as u64,
                clusters: d.clusters as u64,
                points_object: d.points_object as u64,
                contour_rows: d.contour_rows as u64,
                graspable_rows: d.graspable_rows as u64,
                windows: d.windows as u64,
                isolate_ms: d.isolate_ms,
                to_world_ms: d.to_world_ms,
                object_frame_ms: d.object_frame_ms,
                contour_ms: d.contour_ms,
                zone_ms: d.zone_ms,
                balance_ms: d.balance_ms,
                next_view_ms: d.next_view_ms,
                total_ms: d.total_ms,
            }),
            timings: Some(proto::ServerTimings {
                queue_ms: r.timings.queue_ms,
                decode_ms: r.timings.decode_ms,
                plan_ms: r.timings.plan_ms,
                total_ms: r.timings.total_ms,
            }),
            world_from_sensor: Some(pose_msg(
                &r.world_from_sensor.position,
                &r.world_from_sensor.orientation,
            )),
            request_id: r.request_id.clone(),
            robot_id: r.robot_id.clone(),
        }
    }
}

/// The profile as the API shows it.
pub fn robot_to_proto(p: &RobotProfile) -> proto::Robot {
    let joints = p
        .chain
        .as_ref()
        .map(|c| {
            c.joints
                .iter()
                .filter(|j| j.motion != crate::robot::Motion::Fixed)
                .map(|j| proto::JointLimits {
                    name: j.name.clone(),
                    lower_rad: j.lower,
                    upper_rad: j.upper,
                })
                .collect()
        })
        .unwrap_or_default();
    let g = &p.planner.gripper;
    proto::Robot {
        id: p.id.clone(),
        base_link: p.chain.as_ref().map(|c| c.base.clone()).unwrap_or_default(),
        flange_link: p.chain.as_ref().map(|c| c.tip.clone()).unwrap_or_default(),
        joints,
        flange_from_sensor: Some(pose_to_proto(&p.flange_from_sensor)),
        gripper: Some(proto::Gripper {
            max_opening_m: g.max_opening_m,
            hand_width_m: g.hand_width_m,
            finger_depth_m: g.finger_depth_m,
        }),
    }
}
