//! The service's request path after the wire format: validation, then the
//! pool's work (every cloud decoder, forward kinematics, the planner).

use graspd::robot::RobotProfile;
use graspd::service::config::ServiceConfig;
use graspd::service::core::{self, PlanRequest};
use graspd::service::proto;

/// The fuzzer's cloud limit: larger clouds are refused as the service
/// refuses clouds over its limit; planning is linear in the points and
/// bigger ones would only slow the fuzzer down.
const MAX_POINTS: usize = 50_000;

pub fn serve(msg: proto::PlanRequest) {
    let Ok(req) = PlanRequest::try_from(msg) else {
        return;
    };
    let limits = graspd::cloud::wire::Limits {
        max_points: MAX_POINTS,
        ..ServiceConfig::default().limits()
    };
    let _ = core::work(&RobotProfile::builtin_ur5(), &req, &limits, None);
}
