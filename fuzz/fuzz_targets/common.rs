//! The service's request path after the wire format: validation, the cloud
//! decoders (every encoding), forward kinematics, and planning.

use graspd::planner::{self, PlannerConfig};
use graspd::robot::RobotProfile;
use graspd::service::config::ServiceConfig;
use graspd::service::core::{PlanRequest, SensorPose};
use graspd::service::proto;

/// Clouds larger than this are decoded but not planned on: planning is
/// linear in the points and would only slow the fuzzer down.
const PLAN_POINTS: usize = 50_000;

pub fn serve(msg: proto::PlanRequest) {
    let Ok(req) = PlanRequest::try_from(msg) else {
        return;
    };
    let limits = ServiceConfig::default().limits();
    let Ok(cloud) = req.cloud.decode(&limits) else {
        return;
    };
    let world_from_sensor = match &req.sensor {
        SensorPose::Joints { names, positions } => {
            match RobotProfile::builtin_ur5().world_from_sensor(names, positions) {
                Ok(p) => p,
                Err(_) => return,
            }
        }
        SensorPose::WorldFromSensor(p) => *p,
    };
    if cloud.points.len() <= PLAN_POINTS {
        let _ = planner::plan(&cloud, &world_from_sensor, &PlannerConfig::default());
    }
}
