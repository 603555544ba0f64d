//! The gRPC adapter: decode the proto, call [`core::plan`], encode. Thin.

use std::sync::Arc;
use std::time::Instant;

use tonic::{Request, Response, Status};

use super::core::{self, parse_grpc_timeout, PlanRequest};
use super::error::ServiceError;
use super::proto::{self, grasp_planner_server::GraspPlanner};
use super::AppState;

/// The `grasp.v1.GraspPlanner` service.
pub struct GrpcService {
    pub state: Arc<AppState>,
}

#[tonic::async_trait]
impl GraspPlanner for GrpcService {
    async fn plan(
        &self,
        request: Request<proto::PlanRequest>,
    ) -> Result<Response<proto::PlanResponse>, Status> {
        let deadline = request
            .metadata()
            .get("grpc-timeout")
            .and_then(|v| v.to_str().ok())
            .and_then(parse_grpc_timeout)
            .map(|d| Instant::now() + d);
        let message = request.into_inner();
        let robot = message.robot_id.clone();
        let result = match PlanRequest::try_from(message) {
            Ok(req) => core::plan(&self.state, req, deadline).await,
            Err(e) => Err(e),
        };
        let code = result
            .as_ref()
            .map_or_else(|e| e.codes().0, |_| tonic::Code::Ok);
        self.state.metrics.request(&robot, "grpc", code);
        Ok(Response::new(proto::PlanResponse::from(&result?)))
    }

    async fn list_robots(
        &self,
        _: Request<proto::ListRobotsRequest>,
    ) -> Result<Response<proto::ListRobotsResponse>, Status> {
        let robots = self
            .state
            .robots
            .iter()
            .map(|r| core::robot_to_proto(r))
            .collect();
        Ok(Response::new(proto::ListRobotsResponse { robots }))
    }

    async fn get_robot(
        &self,
        request: Request<proto::GetRobotRequest>,
    ) -> Result<Response<proto::Robot>, Status> {
        let proto::GetRobotRequest { id } = request.into_inner();
        let robot = self
            .state
            .robots
            .iter()
            .find(|r| r.id == id)
            .ok_or(ServiceError::UnknownRobot(id))?;
        Ok(Response::new(core::robot_to_proto(robot)))
    }
}
