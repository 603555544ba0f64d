//! The HTTP/JSON adapter: `POST /v1/plan` (JSON with base64 data, or
//! `application/x-protobuf`), `GET /v1/robots`, `/healthz`, `/readyz`,
//! `/metrics`, `/openapi.json`. Decodes, calls [`core::plan`], encodes.
//! Thin. Each handler carries its OpenAPI description ([`super::openapi`]),
//! and the bodies are the types the document is derived from.

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::body::Bytes;
use axum::extract::State;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::Router;
use prost::Message;

use super::auth::{Caller, PeerSubject};
use super::core::{self, PlanReply, PlanRequest};
use super::error::ServiceError;
use super::json::PlanRequestJson;
use super::proto;
use super::AppState;

const PROTOBUF: &str = "application/x-protobuf";

/// The HTTP timeout header: the request's deadline in milliseconds.
pub const TIMEOUT_HEADER: &str = "x-timeout-ms";

pub fn router(state: Arc<AppState>) -> Router {
    let operational = Router::new()
        .route("/healthz", get(healthz))
        .route("/readyz", get(ready))
        .route("/metrics", get(metrics))
        .route_layer(axum::middleware::from_fn_with_state(
            Arc::clone(&state),
            operator_guard,
        ));
    Router::new()
        .route("/v1/plan", post(plan))
        .route("/v1/robots", get(robots))
        .route("/openapi.json", get(openapi_json))
        .merge(operational)
        .with_state(state)
}

/// Every HTTP error's body.
#[derive(Debug, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ErrorBody {
    pub error: ErrorDetail,
}

#[derive(Debug, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ErrorDetail {
    /// The gRPC code's name (`InvalidArgument`, `ResourceExhausted`, ...):
    /// the same error over either protocol.
    pub code: String,
    /// The HTTP status, repeated.
    pub status: u16,
    /// What is wrong; for bad input, the field and its limit.
    pub message: String,
}

impl IntoResponse for ServiceError {
    fn into_response(self) -> Response {
        let (code, status) = self.codes();
        let body = ErrorBody {
            error: ErrorDetail {
                code: format!("{code:?}"),
                status: status.as_u16(),
                message: self.to_string(),
            },
        };
        let mut resp = (status, axum::Json(body)).into_response();
        if matches!(self, ServiceError::Unauthenticated(_)) {
            resp.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                HeaderValue::from_static("Bearer realm=\"graspd\""),
            );
        }
        if let Some(s) = self.retry_after_s() {
            resp.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        resp
    }
}

fn wants_protobuf(headers: &HeaderMap, name: header::HeaderName) -> bool {
    headers
        .get(name)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with(PROTOBUF))
}

/// Plans a grasp, or the next view, for one robot's cloud.
#[utoipa::path(
    post,
    path = "/v1/plan",
    tag = "planning",
    operation_id = "plan",
    request_body(
        description = "The fields of `grasp.v1.PlanRequest` (bytes as base64, codecs by name), \
                       or the protobuf message itself as `application/x-protobuf`.",
        content(
            (PlanRequestJson = "application/json"),
            (Protobuf = "application/x-protobuf"),
        ),
    ),
    params(
        ("x-request-id" = Option<String>, Header, description = "Names the request in the answer and the log; made up when absent."),
        ("x-timeout-ms" = Option<u64>, Header, description = "The request's deadline [ms]."),
    ),
    responses(
        (status = 200, description = "A plan: `outcome` says which of grasp, next_view, no_object, no_grasp.",
         headers(("x-request-id" = String, description = "The request's id.")),
         content((PlanReply = "application/json"), (Protobuf = "application/x-protobuf"))),
        (status = 400, description = "Bad input: the message names the field and its limit.", body = ErrorBody, headers(("x-request-id" = String))),
        (status = 401, description = "No credential, or an unknown one.", body = ErrorBody,
         headers(("www-authenticate" = String), ("x-request-id" = String))),
        (status = 403, description = "A credential for another robot.", body = ErrorBody, headers(("x-request-id" = String))),
        (status = 404, description = "No such robot (see `GET /v1/robots`).", body = ErrorBody, headers(("x-request-id" = String))),
        (status = 408, description = "The body did not arrive within `connections.body_timeout_s`.", body = ErrorBody, headers(("x-request-id" = String))),
        (status = 413, description = "The body is over `limits.max_message_bytes`.", body = ErrorBody, headers(("x-request-id" = String))),
        (status = 429, description = "Overloaded, or over the robot's share or rate.", body = ErrorBody,
         headers(("retry-after" = u32, description = "Seconds until a retry may be admitted."), ("x-request-id" = String))),
        (status = 500, description = "A bug: the planner panicked on this request (the service stays up).", body = ErrorBody, headers(("x-request-id" = String))),
        (status = 503, description = "Shutting down.", body = ErrorBody,
         headers(("retry-after" = u32), ("x-request-id" = String))),
        (status = 504, description = "The deadline passed.", body = ErrorBody, headers(("x-request-id" = String))),
    ),
    security((), ("bearer" = [])),
)]
pub(super) async fn plan(
    State(state): State<Arc<AppState>>,
    headers: HeaderMap,
    subject: Option<axum::Extension<PeerSubject>>,
    body: axum::body::Body,
) -> Response {
    let mut seen = Seen::default();
    let caller = caller(&headers, subject.as_ref());
    let result = plan_inner(&state, &headers, &caller, body, &mut seen).await;
    let id = seen
        .id
        .clone()
        .unwrap_or_else(|| core::request_id("", header_str(&headers, "x-request-id")));
    let code = result
        .as_ref()
        .map_or_else(|e| e.codes().0, |_| tonic::Code::Ok);
    state.metrics.request(&seen.robot, "http", code);
    core::log_request("http", &id, &seen.robot, seen.cloud, &result);
    let mut resp = match result {
        Ok(reply) if wants_protobuf(&headers, header::ACCEPT) => {
            let bytes = proto::PlanResponse::from(&reply).encode_to_vec();
            ([(header::CONTENT_TYPE, PROTOBUF)], bytes).into_response()
        }
        Ok(reply) => axum::Json(reply).into_response(),
        Err(e) => e.into_response(),
    };
    if let Ok(v) = axum::http::HeaderValue::from_str(&id) {
        resp.headers_mut().insert("x-request-id", v);
    }
    resp
}

/// A protobuf message's bytes (`grasp.v1.PlanRequest` in, `PlanResponse` out).
#[derive(utoipa::ToSchema)]
#[schema(value_type = String, format = Binary)]
#[allow(dead_code, reason = "a schema only: the bodies are prost messages")]
pub struct Protobuf(Vec<u8>);

/// What the HTTP plan path learnt on the way, for the log and metrics.
#[derive(Default)]
struct Seen {
    robot: String,
    id: Option<String>,
    cloud: Option<(&'static str, usize)>,
}

fn header_str<'a>(headers: &'a HeaderMap, name: &str) -> Option<&'a str> {
    headers.get(name).and_then(|v| v.to_str().ok())
}

/// The whole body, within `max_message_bytes` and the body timeout.
async fn read_body(
    state: &AppState,
    headers: &HeaderMap,
    body: axum::body::Body,
) -> Result<Bytes, ServiceError> {
    let limit = state.max_message_bytes;
    let declared =
        header_str(headers, "content-length").and_then(|v| v.trim().parse::<usize>().ok());
    if let Some(bytes) = declared.filter(|&n| n > limit) {
        return Err(ServiceError::TooLarge { bytes, limit });
    }
    match tokio::time::timeout(state.body_timeout, axum::body::to_bytes(body, limit)).await {
        Err(_) => Err(ServiceError::BodyTimeout {
            after_s: state.body_timeout.as_secs_f64(),
        }),
        Ok(Err(e)) => Err(ServiceError::invalid(
            "body",
            format!("cut off, or more than limits.max_message_bytes = {limit} bytes: {e}"),
        )),
        Ok(Ok(b)) => Ok(b),
    }
}

async fn plan_inner(
    state: &Arc<AppState>,
    headers: &HeaderMap,
    caller: &Caller,
    body: axum::body::Body,
    seen: &mut Seen,
) -> Result<core::PlanReply, ServiceError> {
    let deadline = match headers.get(TIMEOUT_HEADER) {
        None => None,
        Some(v) => {
            let ms: u64 = v
                .to_str()
                .ok()
                .and_then(|s| s.trim().parse().ok())
                .ok_or_else(|| {
                    ServiceError::invalid(TIMEOUT_HEADER, "must be a whole number of milliseconds")
                })?;
            Some(Instant::now() + Duration::from_millis(ms))
        }
    };
    let body = read_body(state, headers, body).await?;
    let mut message = if wants_protobuf(headers, header::CONTENT_TYPE) {
        proto::PlanRequest::decode(body).map_err(|e| {
            ServiceError::invalid("body", format!("not a grasp.v1.PlanRequest: {e}"))
        })?
    } else {
        let json: super::json::PlanRequestJson = serde_json::from_slice(&body)
            .map_err(|e| ServiceError::invalid("body", format!("JSON: {e}")))?;
        proto::PlanRequest::try_from(json)?
    };
    message.request_id = core::request_id(&message.request_id, header_str(headers, "x-request-id"));
    seen.robot.clone_from(&message.robot_id);
    seen.id = Some(message.request_id.clone());
    let req = PlanRequest::try_from(message)?;
    seen.cloud = Some((req.cloud.encoding_name(), req.cloud.data_len()));
    core::plan(state, req, caller, deadline).await
}

/// `GET /v1/robots`.
#[derive(Debug, serde::Serialize, utoipa::ToSchema)]
pub struct RobotsReply {
    pub robots: Vec<RobotInfo>,
}

/// A robot profile, as callers see it.
#[derive(Debug, serde::Serialize, utoipa::ToSchema)]
pub struct RobotInfo {
    pub id: String,
    pub base_link: String,
    pub flange_link: String,
    /// The joints `joint_state` names, in chain order, with their limits.
    pub joints: Vec<JointInfo>,
    /// Where the sensor sits on the flange.
    pub flange_from_sensor: crate::planner::Pose,
    pub gripper: crate::planner::config::GripperConfig,
}

#[derive(Debug, serde::Serialize, utoipa::ToSchema)]
pub struct JointInfo {
    pub name: String,
    pub lower_rad: f64,
    pub upper_rad: f64,
}

/// The robot profiles this service plans for.
#[utoipa::path(
    get,
    path = "/v1/robots",
    tag = "planning",
    operation_id = "list_robots",
    responses((status = 200, description = "Every robot profile.", body = RobotsReply)),
)]
pub(super) async fn robots(State(state): State<Arc<AppState>>) -> Response {
    let robots = state
        .robots
        .iter()
        .map(|r| {
            let p = core::robot_to_proto(r);
            RobotInfo {
                id: p.id,
                base_link: p.base_link,
                flange_link: p.flange_link,
                joints: p
                    .joints
                    .into_iter()
                    .map(|j| JointInfo {
                        name: j.name,
                        lower_rad: j.lower_rad,
                        upper_rad: j.upper_rad,
                    })
                    .collect(),
                flange_from_sensor: crate::planner::Pose::from(&r.flange_from_sensor),
                gripper: r.planner.gripper.clone(),
            }
        })
        .collect();
    axum::Json(RobotsReply { robots }).into_response()
}

/// This document.
#[utoipa::path(
    get,
    path = "/openapi.json",
    tag = "operations",
    operation_id = "openapi",
    responses((status = 200, description = "The OpenAPI 3.1 document of this API.", content_type = "application/json", body = Object)),
)]
pub(super) async fn openapi_json() -> Response {
    (
        [(header::CONTENT_TYPE, "application/json")],
        super::openapi::json(),
    )
        .into_response()
}

/// Liveness: the process answers.
#[utoipa::path(
    get,
    path = "/healthz",
    tag = "operations",
    operation_id = "healthz",
    responses(
        (status = 200, description = "Alive.", content_type = "text/plain", body = String),
        (status = 401, description = "`auth.protect_health` is on and the operator token is missing or wrong.", body = ErrorBody),
    ),
    security((), ("bearer" = [])),
)]
pub(super) async fn healthz() -> &'static str {
    "ok\n"
}

/// The caller of an HTTP request: its bearer token and client subject.
fn caller(headers: &HeaderMap, subject: Option<&axum::Extension<PeerSubject>>) -> Caller {
    Caller::new(
        header_str(headers, "authorization"),
        subject.map(|axum::Extension(s)| s),
    )
}

/// The operator token (when configured) in front of `/healthz`, `/readyz`
/// and `/metrics`; health and readiness only with `auth.protect_health`.
async fn operator_guard(
    State(state): State<Arc<AppState>>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let health = req.uri().path() != "/metrics";
    let caller = Caller::new(
        header_str(req.headers(), "authorization"),
        req.extensions().get::<PeerSubject>(),
    );
    if let Err(e) = state.auth().operator(&caller, health) {
        state.metrics.auth_failure(&e);
        return e.into_response();
    }
    next.run(req).await
}

/// Readiness: profiles loaded, the pool running, not draining.
#[utoipa::path(
    get,
    path = "/readyz",
    tag = "operations",
    operation_id = "readyz",
    responses(
        (status = 200, description = "Ready.", content_type = "text/plain", body = String),
        (status = 401, description = "`auth.protect_health` is on and the operator token is missing or wrong.", body = ErrorBody),
        (status = 503, description = "Starting or draining.", content_type = "text/plain", body = String),
    ),
    security((), ("bearer" = [])),
)]
pub(super) async fn ready(State(state): State<Arc<AppState>>) -> Response {
    if state.ready() {
        (StatusCode::OK, "ready\n").into_response()
    } else {
        (StatusCode::SERVICE_UNAVAILABLE, "not ready\n").into_response()
    }
}

/// Prometheus text exposition ([`super::metrics`]).
#[utoipa::path(
    get,
    path = "/metrics",
    tag = "operations",
    operation_id = "metrics",
    responses(
        (status = 200, description = "Prometheus text format 0.0.4.", content_type = "text/plain", body = String),
        (status = 401, description = "An operator token is configured and missing or wrong.", body = ErrorBody),
    ),
    security((), ("bearer" = [])),
)]
pub(super) async fn metrics(State(state): State<Arc<AppState>>) -> Response {
    let body = state.metrics.render(&state.pool.stats());
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], body).into_response()
}
