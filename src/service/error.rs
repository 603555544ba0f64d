//! The service's one error type, and the one place it becomes a gRPC code
//! and an HTTP status.

use axum::http::StatusCode;

/// Why a request was not answered with a plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ServiceError {
    /// Bad input: names the field and what is wrong with it.
    #[error("{field}: {problem}")]
    InvalidArgument { field: String, problem: String },
    #[error("robot_id: no robot {0:?} (see ListRobots)")]
    UnknownRobot(String),
    /// Admission refused: the queue or the robot's share is full.
    #[error("overloaded: {what}; retry after {retry_after_s} s")]
    Overloaded { what: String, retry_after_s: u32 },
    /// The caller's deadline passed (`stage`: where).
    #[error("deadline exceeded while {stage}")]
    DeadlineExceeded { stage: &'static str },
    /// The request body is larger than the server accepts.
    #[error("message of {bytes} bytes exceeds the limit of {limit} bytes")]
    TooLarge { bytes: usize, limit: usize },
    /// The request body did not arrive in time (HTTP; gRPC has deadlines).
    #[error("body: not received within connections.body_timeout_s = {after_s} s")]
    BodyTimeout { after_s: f64 },
    /// No credential, or one the server does not know.
    #[error("unauthenticated: {0}")]
    Unauthenticated(String),
    /// A credential for another robot than the one named.
    #[error("permission denied: {0}")]
    PermissionDenied(String),
    /// The service is shutting down.
    #[error("shutting down")]
    Unavailable,
    /// A bug: the planner panicked on this request.
    #[error("internal error: {0}")]
    Internal(String),
}

impl ServiceError {
    pub fn invalid(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::InvalidArgument {
            field: field.into(),
            problem: problem.into(),
        }
    }

    /// The gRPC code and the HTTP status of this error. Exhaustive: a new
    /// variant does not compile until it is mapped here.
    pub fn codes(&self) -> (tonic::Code, StatusCode) {
        match self {
            Self::InvalidArgument { .. } => (tonic::Code::InvalidArgument, StatusCode::BAD_REQUEST),
            Self::UnknownRobot(_) => (tonic::Code::NotFound, StatusCode::NOT_FOUND),
            Self::Overloaded { .. } => (
                tonic::Code::ResourceExhausted,
                StatusCode::TOO_MANY_REQUESTS,
            ),
            Self::DeadlineExceeded { .. } => {
                (tonic::Code::DeadlineExceeded, StatusCode::GATEWAY_TIMEOUT)
            }
            Self::TooLarge { .. } => (
                tonic::Code::ResourceExhausted,
                StatusCode::PAYLOAD_TOO_LARGE,
            ),
            Self::BodyTimeout { .. } => {
                (tonic::Code::DeadlineExceeded, StatusCode::REQUEST_TIMEOUT)
            }
            Self::Unauthenticated(_) => (tonic::Code::Unauthenticated, StatusCode::UNAUTHORIZED),
            Self::PermissionDenied(_) => (tonic::Code::PermissionDenied, StatusCode::FORBIDDEN),
            Self::Unavailable => (tonic::Code::Unavailable, StatusCode::SERVICE_UNAVAILABLE),
            Self::Internal(_) => (tonic::Code::Internal, StatusCode::INTERNAL_SERVER_ERROR),
        }
    }

    /// Seconds a client should wait before retrying, where that applies.
    pub fn retry_after_s(&self) -> Option<u32> {
        match self {
            Self::Overloaded { retry_after_s, .. } => Some(*retry_after_s),
            Self::Unavailable => Some(1),
            _ => None,
        }
    }
}

impl From<ServiceError> for tonic::Status {
    fn from(e: ServiceError) -> Self {
        let mut status = tonic::Status::new(e.codes().0, e.to_string());
        if let Some(s) = e.retry_after_s() {
            if let Ok(v) = s.to_string().parse() {
                status.metadata_mut().insert("retry-after", v);
            }
        }
        status
    }
}

impl From<crate::cloud::wire::WireError> for ServiceError {
    fn from(e: crate::cloud::wire::WireError) -> Self {
        Self::InvalidArgument {
            field: e.field,
            problem: e.problem,
        }
    }
}

impl From<crate::robot::JointError> for ServiceError {
    fn from(e: crate::robot::JointError) -> Self {
        let text = e.to_string();
        let problem = text
            .strip_prefix("joint_state: ")
            .unwrap_or(&text)
            .to_string();
        Self::InvalidArgument {
            field: "joint_state".into(),
            problem,
        }
    }
}
