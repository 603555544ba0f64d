//! graspd as a network service: gRPC (`grasp.v1.GraspPlanner`, health,
//! reflection) and HTTP/JSON on one port. Adapters (`grpc`, `http`) are thin
//! and call the same [`core::plan`]; planning runs on the bounded worker
//! [`pool`]; errors map to codes in one place ([`error`]).

pub mod auth;
pub mod client;
pub mod config;
pub mod core;
pub mod error;
pub mod grpc;
pub mod http;
pub mod json;
pub mod metrics;
pub mod openapi;
pub mod pool;
pub mod tls;

use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use nalgebra::Isometry3;

use crate::cloud::wire::Limits;
use crate::planner::Plan;
use crate::robot::RobotProfile;
pub use config::ServiceConfig;
use error::ServiceError;

/// Generated protobuf and gRPC code for `grasp.v1`.
#[allow(clippy::all, missing_docs)]
pub mod proto {
    tonic::include_proto!("grasp.v1");
    /// The encoded descriptor set, for gRPC reflection.
    pub const DESCRIPTOR: &[u8] = tonic::include_file_descriptor_set!("grasp_v1_descriptor");
}

/// What a pool job returns: the plan, the pose used, the decode time [ms].
pub type JobOutput = (Plan, Isometry3<f64>, f64);

/// Shared, read-only after start (plain data: profiles are parsed once).
pub struct AppState {
    pub robots: Vec<Arc<RobotProfile>>,
    pub pool: pool::Pool<JobOutput>,
    pub limits: Limits,
    /// Largest request message as received [bytes].
    pub max_message_bytes: usize,
    /// HTTP: how long a request's body may take to arrive.
    pub body_timeout: std::time::Duration,
    pub panic_request_id: Option<String>,
    pub metrics: metrics::Metrics,
    /// Per-robot credentials and the operator token; replaced whole on
    /// SIGHUP ([`AppState::auth`]).
    auth: std::sync::RwLock<Arc<auth::Auth>>,
    ready: AtomicBool,
}

impl AppState {
    /// The profile for `id`, or `UnknownRobot`.
    pub fn robot(&self, id: &str) -> Result<Arc<RobotProfile>, ServiceError> {
        self.robots
            .iter()
            .find(|r| r.id == id)
            .cloned()
            .ok_or_else(|| ServiceError::UnknownRobot(id.to_string()))
    }

    /// The credentials in force now: a request keeps the ones it was
    /// admitted with.
    pub fn auth(&self) -> Arc<auth::Auth> {
        Arc::clone(&self.auth.read().unwrap_or_else(|e| e.into_inner()))
    }

    fn replace_auth(&self, a: auth::Auth) {
        *self.auth.write().unwrap_or_else(|e| e.into_inner()) = Arc::new(a);
    }

    /// Ready: profiles loaded and the pool running.
    pub fn ready(&self) -> bool {
        self.ready.load(Ordering::SeqCst)
    }
}

/// Serves on `listener` until `shutdown` completes, then stops accepting,
/// finishes the requests in flight and joins the pool.
pub async fn run(
    listener: tokio::net::TcpListener,
    config: ServiceConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), String> {
    let robots: Vec<Arc<RobotProfile>> = config.profiles()?.into_iter().map(Arc::new).collect();
    let robot_ids = robots.iter().map(|r| r.id.clone()).collect();
    let auth = auth::Auth::load(&config.auth, &config.robots)?;
    let tls = config.tls.as_ref().map(tls::acceptor).transpose()?;
    let state = Arc::new(AppState {
        robots,
        pool: pool::Pool::start_with_shares(
            pool::PoolLimits {
                workers: config.workers(),
                queue_capacity: config.pool.queue_capacity,
                per_robot_limit: config.pool.per_robot_limit,
                retry_after_s: config.pool.retry_after_s,
                worker_nice: config.pool.worker_nice,
            },
            config.shares()?,
        ),
        limits: config.limits(),
        max_message_bytes: config.limits.max_message_bytes,
        body_timeout: std::time::Duration::from_secs_f64(config.connections.body_timeout_s),
        panic_request_id: config.fault_injection_panic_request_id.clone(),
        metrics: metrics::Metrics::new(robot_ids),
        auth: std::sync::RwLock::new(Arc::new(auth)),
        ready: AtomicBool::new(false),
    });
    let max_message = config.limits.max_message_bytes;
    let (health, health_service) = tonic_health::server::health_reporter();
    health
        .set_serving::<proto::grasp_planner_server::GraspPlannerServer<grpc::GrpcService>>()
        .await;
    // Reflection in both versions: v1 for current tools, v1alpha for older grpcurl/grpcui.
    let reflection = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(proto::DESCRIPTOR)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    let reflection_v1 = reflection()
        .build_v1()
        .map_err(|e| format!("reflection: {e}"))?;
    let reflection_v1alpha = reflection()
        .build_v1alpha()
        .map_err(|e| format!("reflection: {e}"))?;
    let planner = proto::grasp_planner_server::GraspPlannerServer::new(grpc::GrpcService {
        state: Arc::clone(&state),
    })
    .max_decoding_message_size(max_message)
    .max_encoding_message_size(max_message);
    let app = tonic::service::Routes::new(planner)
        .add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .into_axum_router()
        .layer(axum::middleware::from_fn_with_state(
            state.body_timeout,
            grpc::body_deadline,
        ))
        .merge(http::router(Arc::clone(&state)));
    state.ready.store(true, Ordering::SeqCst);
    let addr = listener.local_addr().map_err(|e| e.to_string())?;
    tracing::info!(%addr, workers = config.workers(), tls = tls.is_some(), mtls = config.tls.as_ref().is_some_and(|t| t.client_ca.is_some()), "graspd serving gRPC and HTTP");
    if tls.is_none() && !addr.ip().is_loopback() {
        tracing::warn!(%addr, "listening IN THE CLEAR on a non-loopback address: anyone on the network can read the clouds and the bearer tokens; set [tls] cert and key");
    }
    #[cfg(unix)]
    if let Some(path) = config.source.clone() {
        reload_on_hangup(Arc::clone(&state), path, &config);
    }
    if tls.is_none() && state.auth().enabled() {
        tracing::warn!("robots require bearer tokens, but without [tls] the tokens cross the network unencrypted");
    }
    // On the signal, readiness and health go down at once (balancers stop
    // sending), then the server stops accepting and drains.
    let draining = {
        let (state, health) = (Arc::clone(&state), health.clone());
        async move {
            shutdown.await;
            state.ready.store(false, Ordering::SeqCst);
            health
                .set_not_serving::<proto::grasp_planner_server::GraspPlannerServer<grpc::GrpcService>>()
                .await;
        }
    };
    let drain = std::time::Duration::from_secs_f64(config.drain_timeout_s);
    accept_loop(listener, app, tls, &config.connections, draining, drain).await;
    let st = Arc::clone(&state);
    let _ = tokio::task::spawn_blocking(move || st.pool.shutdown()).await;
    let s = state.pool.stats();
    tracing::info!(
        completed = s.completed,
        expired = s.expired,
        abandoned = s.abandoned,
        panicked = s.panicked,
        "graspd stopped"
    );
    Ok(())
}

/// On each SIGHUP, reads the configuration file again and replaces the
/// credentials (robot tokens and subjects, the operator token) if they
/// load; anything else in the file needs a restart, and a file whose robot
/// ids changed is refused whole. Requests in flight are unaffected.
#[cfg(unix)]
fn reload_on_hangup(state: Arc<AppState>, path: std::path::PathBuf, config: &ServiceConfig) {
    let ids: Vec<String> = config.robots.iter().map(|r| r.id.clone()).collect();
    let Ok(mut hup) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::hangup()) else {
        tracing::warn!("no SIGHUP handler: credentials cannot be reloaded");
        return;
    };
    tokio::spawn(async move {
        while hup.recv().await.is_some() {
            let file = path.display().to_string();
            let loaded = ServiceConfig::load(Some(&path)).and_then(|c| {
                let now: Vec<String> = c.robots.iter().map(|r| r.id.clone()).collect();
                if now != ids {
                    return Err(format!("the robots are not the same ({now:?}, running {ids:?}): restart to change them"));
                }
                auth::Auth::load(&c.auth, &c.robots)
            });
            match loaded {
                Ok(a) => {
                    state.replace_auth(a);
                    tracing::info!(%file, "SIGHUP: credentials reloaded");
                }
                Err(error) => {
                    tracing::warn!(%file, %error, "SIGHUP: credentials NOT reloaded; the old ones stay")
                }
            }
        }
    });
}

/// Accepts connections until `draining` completes, serving each over
/// HTTP/1 or HTTP/2 (as the client speaks) within `limits`; then lets every
/// open connection finish what it has admitted — for up to `drain` — and
/// returns.
async fn accept_loop(
    listener: tokio::net::TcpListener,
    app: axum::Router,
    tls: Option<tokio_rustls::TlsAcceptor>,
    limits: &config::ConnectionsConfig,
    draining: impl Future<Output = ()>,
    drain: std::time::Duration,
) {
    use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
    use hyper_util::server::conn::auto;

    let mut builder = auto::Builder::new(TokioExecutor::new());
    builder
        .http1()
        .timer(TokioTimer::new())
        // Also while telling HTTP/1 from HTTP/2: a connection that sends
        // nothing is closed after it too.
        .header_read_timeout(std::time::Duration::from_secs_f64(limits.header_timeout_s))
        .max_buf_size(limits.max_header_bytes);
    let keepalive = std::time::Duration::from_secs_f64(limits.keepalive_s);
    builder
        .http2()
        .timer(TokioTimer::new())
        .max_concurrent_streams(limits.max_streams_per_connection)
        .max_pending_accept_reset_streams(limits.max_pending_resets)
        .max_header_list_size(limits.max_header_bytes as u32)
        .keep_alive_interval(keepalive)
        .keep_alive_timeout(keepalive);
    let graceful = hyper_util::server::graceful::GracefulShutdown::new();
    let open = Arc::new(tokio::sync::Semaphore::new(limits.max_connections));
    tokio::pin!(draining);
    loop {
        let (tcp, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // Out of descriptors and the like: pause, not spin.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                    continue;
                }
            },
            () = &mut draining => break,
        };
        let Ok(permit) = Arc::clone(&open).try_acquire_owned() else {
            tracing::warn!(%peer, max_connections = limits.max_connections, "connection refused: at connections.max_connections");
            drop(tcp);
            continue;
        };
        // No Nagle: small answers must not wait for the peer's delayed ACK.
        let _ = tcp.set_nodelay(true);
        let (builder, app, watcher) = (builder.clone(), app.clone(), graceful.watcher());
        let (tls, handshake) = (
            tls.clone(),
            std::time::Duration::from_secs_f64(limits.header_timeout_s),
        );
        tokio::spawn(async move {
            let ended = match tls {
                None => {
                    let service = hyper_util::service::TowerToHyperService::new(app);
                    let conn = builder.serve_connection_with_upgrades(TokioIo::new(tcp), service);
                    watcher.watch(conn.into_owned()).await
                }
                Some(acceptor) => {
                    // The handshake within the header timeout: a client
                    // that stalls in it holds a connection like a slowloris.
                    let stream = match tokio::time::timeout(handshake, acceptor.accept(tcp)).await {
                        Ok(Ok(s)) => s,
                        Ok(Err(e)) => {
                            tracing::debug!(%peer, error = %e, "TLS handshake failed");
                            return;
                        }
                        Err(_) => {
                            tracing::debug!(%peer, "TLS handshake timed out");
                            return;
                        }
                    };
                    // Every request on the connection carries its client
                    // certificate's subject.
                    let subject =
                        tls::subject(stream.get_ref().1.peer_certificates()).map(auth::PeerSubject);
                    let app = tower::ServiceExt::map_request(
                        app,
                        move |mut req: axum::http::Request<hyper::body::Incoming>| {
                            if let Some(s) = &subject {
                                req.extensions_mut().insert(s.clone());
                            }
                            req
                        },
                    );
                    let service = hyper_util::service::TowerToHyperService::new(app);
                    let conn =
                        builder.serve_connection_with_upgrades(TokioIo::new(stream), service);
                    watcher.watch(conn.into_owned()).await
                }
            };
            if let Err(e) = ended {
                tracing::debug!(%peer, error = %e, "connection ended");
            }
            drop(permit);
        });
    }
    drop(listener);
    // Admitted requests are answered; past the drain timeout graspd exits
    // with whatever is still open.
    tokio::select! {
        () = graceful.shutdown() => {}
        () = tokio::time::sleep(drain) => {
            tracing::warn!(drain_timeout_s = drain.as_secs_f64(), "drain timeout: exiting with requests still open");
        }
    }
}
