//! The gRPC adapter: decode the proto, call [`core::plan`], encode. Thin.
//! And the body deadline in front of every gRPC route ([`body_deadline`]).

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use tonic::{Request, Response, Status};

use super::auth::{Caller, PeerSubject};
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
        let header = request
            .metadata()
            .get("x-request-id")
            .and_then(|v| v.to_str().ok())
            .map(String::from);
        let caller = Caller::new(
            request
                .metadata()
                .get("authorization")
                .and_then(|v| v.to_str().ok()),
            request.extensions().get::<PeerSubject>(),
        );
        let mut message = request.into_inner();
        message.request_id = core::request_id(&message.request_id, header.as_deref());
        let (robot, id) = (message.robot_id.clone(), message.request_id.clone());
        let mut cloud = None;
        let result = match PlanRequest::try_from(message) {
            Ok(req) => {
                cloud = Some((req.cloud.encoding_name(), req.cloud.data_len()));
                core::plan(&self.state, req, &caller, deadline).await
            }
            Err(e) => Err(e),
        };
        let code = result
            .as_ref()
            .map_or_else(|e| e.codes().0, |_| tonic::Code::Ok);
        self.state.metrics.request(&robot, "grpc", code);
        core::log_request("grpc", &id, &robot, cloud, &result);
        let id_value = id.parse::<tonic::metadata::MetadataValue<_>>().ok();
        match result {
            Ok(reply) => {
                let mut resp = Response::new(proto::PlanResponse::from(&reply));
                if let Some(v) = id_value {
                    resp.metadata_mut().insert("x-request-id", v);
                }
                Ok(resp)
            }
            Err(e) => {
                let mut status = Status::from(e);
                if let Some(v) = id_value {
                    status.metadata_mut().insert("x-request-id", v);
                }
                Err(status)
            }
        }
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

/// Every gRPC request's body must arrive within
/// `connections.body_timeout_s` of its headers: a message that stops half
/// way (its frame promising more than is sent, the stream left open) is
/// answered DEADLINE_EXCEEDED then, instead of holding its stream — and the
/// connection, which is not idle — for good. It never reaches a worker.
pub async fn body_deadline(
    axum::extract::State(after): axum::extract::State<Duration>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    let req = req.map(|inner| {
        axum::body::Body::new(TimedBody {
            inner,
            deadline: Box::pin(tokio::time::sleep(after)),
            after,
        })
    });
    next.run(req).await
}

/// A request body that fails with DEADLINE_EXCEEDED if it has not ended
/// when its deadline passes (checked only while the body is being read).
struct TimedBody {
    inner: axum::body::Body,
    deadline: Pin<Box<tokio::time::Sleep>>,
    after: Duration,
}

impl http_body::Body for TimedBody {
    type Data = axum::body::Bytes;
    type Error = axum::BoxError;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Self::Data>, Self::Error>>> {
        let this = &mut *self;
        if let Poll::Ready(frame) = Pin::new(&mut this.inner).poll_frame(cx) {
            return Poll::Ready(frame.map(|f| f.map_err(Into::into)));
        }
        if this.deadline.as_mut().poll(cx).is_ready() {
            let status = Status::deadline_exceeded(format!(
                "request message: not received within connections.body_timeout_s = {} s",
                this.after.as_secs_f64()
            ));
            return Poll::Ready(Some(Err(Box::new(status))));
        }
        Poll::Pending
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.inner.size_hint()
    }
}
