//! The HTTP/JSON adapter: `POST /v1/plan` (JSON with base64 data, or
//! `application/x-protobuf`), `GET /v1/robots`, `/healthz`, `/readyz`.
//! Decodes, calls [`core::plan`], encodes. Thin.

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
use super::core::{self, PlanRequest};
use super::error::ServiceError;
use super::proto;
use super::AppState;

const PROTOBUF: &str = "application/x-protobuf";

/// The HTTP timeout header: the request's deadline in milliseconds.
pub const TIMEOUT_HEADER: &str = "x-timeout-ms";

pub fn router(state: Arc<AppState>) -> Router {
    let operational = Router::new()
        .route("/healthz", get(|| async { "ok\n" }))
        .route("/readyz", get(ready))
        .route("/metrics", get(metrics))
        .route_layer(axum::middleware::from_fn_with_state(
            Arc::clone(&state),
            operator_guard,
        ));
    Router::new()
        .route("/v1/plan", post(plan))
        .route("/v1/robots", get(robots))
        .merge(operational)
        .with_state(state)
}

impl IntoResponse for ServiceError {
    fn into_response(self) -> Response {
        let (code, status) = self.codes();
        let body = serde_json::json!({
            "error": { "code": format!("{code:?}"), "status": status.as_u16(), "message": self.to_string() }
        });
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

async fn plan(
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

async fn robots(State(state): State<Arc<AppState>>) -> Response {
    let list: Vec<serde_json::Value> = state
        .robots
        .iter()
        .map(|r| {
            let p = core::robot_to_proto(r);
            serde_json::json!({
                "id": p.id,
                "base_link": p.base_link,
                "flange_link": p.flange_link,
                "joints": p.joints.iter().map(|j| serde_json::json!({"name": j.name, "lower_rad": j.lower_rad, "upper_rad": j.upper_rad})).collect::<Vec<_>>(),
                "flange_from_sensor": crate::planner::Pose::from(&r.flange_from_sensor),
                "gripper": r.planner.gripper,
            })
        })
        .collect();
    axum::Json(serde_json::json!({ "robots": list })).into_response()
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

async fn ready(State(state): State<Arc<AppState>>) -> Response {
    if state.ready() {
        (StatusCode::OK, "ready\n").into_response()
    } else {
        (StatusCode::SERVICE_UNAVAILABLE, "not ready\n").into_response()
    }
}

/// Prometheus text exposition ([`super::metrics`]).
async fn metrics(State(state): State<Arc<AppState>>) -> Response {
    let body = state.metrics.render(&state.pool.stats());
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], body).into_response()
}
