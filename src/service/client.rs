//! Building requests on the client side: a cloud in one of the wire
//! encodings, with joints or a pose. Used by `graspd call`, the tests and the
//! benchmarks, so that they send exactly what a robot PC would.

use nalgebra::Isometry3;

use super::proto;
use crate::cloud::wire::{self, Codec};
use crate::cloud::PointCloud;

/// How to put a cloud on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Encoding {
    /// PointCloud2 with FLOAT32 x, y, z (12 bytes a point).
    Float32,
    /// int16 x, y, z at 1 mm (6 bytes a point).
    Quantized,
    /// 16UC1 depth in mm with the camera's K (2 bytes a pixel; organized clouds).
    Depth,
}

impl Encoding {
    /// The name used on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Float32 => "float32",
            Self::Quantized => "quantized",
            Self::Depth => "depth",
        }
    }
}

/// A graspd address as users write it: `host:port`, `http://host:port` (as
/// tonic and grpcurl users do), `https://host:port` (TLS: give the CA with
/// `--tls-ca`) or `[::1]:50051`; a trailing `/` is fine. Returns `host:port`.
pub fn parse_address(addr: &str) -> Result<String, String> {
    let a = addr.trim();
    let rest = if let Some(r) = a.strip_prefix("http://") {
        r
    } else if let Some(r) = a.strip_prefix("https://") {
        r
    } else if let Some((scheme, _)) = a.split_once("://") {
        return Err(format!(
            "--addr {addr}: scheme {scheme}:// is not one graspd speaks; use HOST:PORT, http://HOST:PORT or https://HOST:PORT"
        ));
    } else {
        a
    };
    let rest = rest.trim_end_matches('/');
    if rest.contains('/') {
        return Err(format!(
            "--addr {addr}: a path is not part of a graspd address; use HOST:PORT"
        ));
    }
    let (host, port) = match rest.rsplit_once(':') {
        Some((h, p)) if !h.is_empty() && (!h.contains(':') || h.starts_with('[')) => (h, p),
        _ => {
            return Err(format!(
                "--addr {addr}: expected HOST:PORT (e.g. 127.0.0.1:50051 or http://localhost:50051)"
            ))
        }
    };
    match port.parse::<u16>() {
        Ok(p) if p > 0 => Ok(format!("{host}:{p}")),
        _ => Err(format!(
            "--addr {addr}: port {port:?} is not a number from 1 to 65535"
        )),
    }
}

/// The command line's credential and TLS flags (`graspd call`, `load`,
/// `ur5`, `health`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SecurityArgs {
    /// Bearer token for the robot's credential (visible in `ps`: prefer
    /// --token-file).
    #[arg(long)]
    pub token: Option<String>,
    /// A file holding the bearer token.
    #[arg(long)]
    pub token_file: Option<std::path::PathBuf>,
    /// TLS: the CA certificate (PEM) that signed graspd's certificate.
    #[arg(long)]
    pub tls_ca: Option<std::path::PathBuf>,
    /// mTLS: this client's certificate (PEM), with --tls-key.
    #[arg(long)]
    pub tls_cert: Option<std::path::PathBuf>,
    /// mTLS: this client's private key (PEM).
    #[arg(long)]
    pub tls_key: Option<std::path::PathBuf>,
}

impl SecurityArgs {
    pub fn load(&self) -> Result<Security, String> {
        Security::load(
            self.token.as_deref(),
            self.token_file.as_deref(),
            self.tls_ca.as_deref(),
            self.tls_cert.as_deref(),
            self.tls_key.as_deref(),
        )
    }
}

/// How a client proves who it is and protects the connection: a bearer
/// token, and TLS with the CA that signed graspd's certificate (plus, for
/// mTLS, the client's own certificate and key).
#[derive(Clone, Default)]
pub struct Security {
    /// Sent as `authorization: Bearer TOKEN`.
    pub token: Option<String>,
    pub tls: Option<ClientTls>,
}

/// TLS for a client: PEM CA, optional PEM certificate and key.
#[derive(Clone)]
pub struct ClientTls {
    ca_pem: Vec<u8>,
    identity: Option<(Vec<u8>, Vec<u8>)>,
    rustls: std::sync::Arc<rustls::ClientConfig>,
}

impl std::fmt::Debug for Security {
    // Never the token itself.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Security")
            .field("token", &self.token.as_ref().map(|_| "<set>"))
            .field("tls", &self.tls.is_some())
            .field(
                "client_cert",
                &self.tls.as_ref().is_some_and(|t| t.identity.is_some()),
            )
            .finish()
    }
}

impl Security {
    /// From the command line's `--token`, `--token-file`, `--tls-ca`,
    /// `--tls-cert` and `--tls-key`; errors name the flag.
    pub fn load(
        token: Option<&str>,
        token_file: Option<&std::path::Path>,
        tls_ca: Option<&std::path::Path>,
        tls_cert: Option<&std::path::Path>,
        tls_key: Option<&std::path::Path>,
    ) -> Result<Self, String> {
        let read = |flag: &str, p: &std::path::Path| {
            std::fs::read(p).map_err(|e| format!("{flag} {}: {e}", p.display()))
        };
        let token = match (token, token_file) {
            (Some(_), Some(_)) => return Err("--token, --token-file: give one".into()),
            (Some(t), None) => Some(t.to_string()),
            (None, Some(p)) => {
                let t = String::from_utf8(read("--token-file", p)?)
                    .map_err(|_| format!("--token-file {}: not UTF-8", p.display()))?;
                Some(t.trim().to_string())
            }
            (None, None) => None,
        };
        if let Some(t) = &token {
            if t.is_empty() || !t.bytes().all(|b| b.is_ascii_graphic()) {
                return Err("--token: must be printable ASCII without spaces".into());
            }
        }
        let identity = match (tls_cert, tls_key) {
            (Some(c), Some(k)) => Some((read("--tls-cert", c)?, read("--tls-key", k)?)),
            (None, None) => None,
            _ => return Err("--tls-cert, --tls-key: give both or neither".into()),
        };
        let tls = match tls_ca {
            None if identity.is_some() => {
                return Err(
                    "--tls-cert: needs --tls-ca (the CA that signed graspd's certificate)".into(),
                )
            }
            None => None,
            Some(p) => Some(ClientTls::new(read("--tls-ca", p)?, identity, p)?),
        };
        Ok(Self { token, tls })
    }

    /// The `authorization` header's value, if there is a token.
    pub fn authorization(&self) -> Option<String> {
        self.token.as_ref().map(|t| format!("Bearer {t}"))
    }

    /// Puts the token on a gRPC request.
    pub fn authorize<T>(&self, r: &mut tonic::Request<T>) {
        if let Some(v) = self.authorization().and_then(|v| v.parse().ok()) {
            r.metadata_mut().insert("authorization", v);
        }
    }
}

impl ClientTls {
    fn new(
        ca_pem: Vec<u8>,
        identity: Option<(Vec<u8>, Vec<u8>)>,
        ca_path: &std::path::Path,
    ) -> Result<Self, String> {
        use rustls::pki_types::pem::PemObject;
        use rustls::pki_types::{CertificateDer, PrivateKeyDer};
        let flag = |e: &dyn std::fmt::Display| format!("--tls-ca {}: {e}", ca_path.display());
        let mut roots = rustls::RootCertStore::empty();
        for c in CertificateDer::pem_slice_iter(&ca_pem) {
            roots.add(c.map_err(|e| flag(&e))?).map_err(|e| flag(&e))?;
        }
        if roots.is_empty() {
            return Err(flag(&"no PEM certificate in it"));
        }
        let builder = rustls::ClientConfig::builder_with_provider(std::sync::Arc::new(
            super::tls::provider(),
        ))
        .with_safe_default_protocol_versions()
        .map_err(|e| format!("TLS: {e}"))?
        .with_root_certificates(roots);
        let mut config = match &identity {
            Some((cert, key)) => {
                let chain = CertificateDer::pem_slice_iter(cert)
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|e| format!("--tls-cert: {e}"))?;
                let key =
                    PrivateKeyDer::from_pem_slice(key).map_err(|e| format!("--tls-key: {e}"))?;
                builder
                    .with_client_auth_cert(chain, key)
                    .map_err(|e| format!("--tls-cert, --tls-key: {e}"))?
            }
            None => builder.with_no_client_auth(),
        };
        config.alpn_protocols = vec![b"http/1.1".to_vec()];
        Ok(Self {
            ca_pem,
            identity,
            rustls: std::sync::Arc::new(config),
        })
    }

    /// tonic's TLS settings for a server named `host`.
    fn grpc(&self, host: &str) -> tonic::transport::ClientTlsConfig {
        let mut c = tonic::transport::ClientTlsConfig::new()
            .ca_certificate(tonic::transport::Certificate::from_pem(&self.ca_pem))
            .domain_name(host.trim_start_matches('[').trim_end_matches(']'));
        if let Some((cert, key)) = &self.identity {
            c = c.identity(tonic::transport::Identity::from_pem(cert, key));
        }
        c
    }
}

/// The host part of `host:port`.
fn host_of(host_port: &str) -> &str {
    host_port.rsplit_once(':').map_or(host_port, |(h, _)| h)
}

/// An endpoint for `target` (`host:port` or a socket address), over TLS
/// for a server named `host` when `security` has it.
fn endpoint(
    target: &str,
    host: &str,
    connect_timeout: std::time::Duration,
    security: &Security,
) -> Result<tonic::transport::Endpoint, String> {
    let scheme = if security.tls.is_some() {
        "https"
    } else {
        "http"
    };
    let mut e = tonic::transport::Endpoint::from_shared(format!("{scheme}://{target}"))
        .map_err(|e| format!("--addr {target}: {e}"))?
        .connect_timeout(connect_timeout)
        .tcp_nodelay(true);
    if let Some(tls) = &security.tls {
        e = e
            .tls_config(tls.grpc(host))
            .map_err(|e| format!("TLS for {target}: {e}"))?;
    }
    Ok(e)
}

/// `https://` without `--tls-ca` is refused by name.
fn check_scheme(addr: &str, security: &Security) -> Result<(), String> {
    if addr.contains("https://") && security.tls.is_none() {
        return Err(format!(
            "--addr {addr}: https:// needs --tls-ca FILE, the CA that signed graspd's certificate"
        ));
    }
    Ok(())
}

/// A connection error in words, with its causes: tonic's own text is only
/// "transport error".
pub fn describe_error(addr: &str, e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let t = c.to_string();
        if !text.contains(&t) {
            text += &format!(": {t}");
        }
        cause = c.source();
    }
    let hint = if text.contains("refused") {
        " (nothing listens there: is graspd serve running, on that port?)"
    } else if text.contains("timed out") || text.contains("deadline") {
        " (no answer: check the host, the network and any firewall)"
    } else if text.contains("No route") || text.contains("unreachable") {
        " (no route to that host)"
    } else if text.contains("failed to lookup") || text.contains("Name or service") {
        " (the host name does not resolve)"
    } else {
        ""
    };
    format!("cannot reach graspd at {addr}: {text}{hint}")
}

/// A gRPC channel to graspd at `addr` (any form [`parse_address`] takes),
/// giving up after `connect_timeout`.
pub async fn connect_channel(
    addr: &str,
    connect_timeout: std::time::Duration,
) -> Result<tonic::transport::Channel, String> {
    connect_channel_with(addr, connect_timeout, &Security::default()).await
}

/// [`connect_channel`], over TLS when `security` has it.
pub async fn connect_channel_with(
    addr: &str,
    connect_timeout: std::time::Duration,
    security: &Security,
) -> Result<tonic::transport::Channel, String> {
    check_scheme(addr, security)?;
    let host_port = parse_address(addr)?;
    endpoint(&host_port, host_of(&host_port), connect_timeout, security)?
        .connect()
        .await
        .map_err(|e| describe_error(&host_port, &e))
}

/// A channel over every graspd replica `addr` names: addresses separated by
/// commas, each HOST:PORT or http://HOST:PORT; a host that resolves to
/// several addresses (a Kubernetes headless Service) counts each. One
/// address: a plain channel ([`connect_channel`]). Several: tonic's
/// balancer, which spreads requests over the replicas whose connections are
/// ready, stops sending to one whose connection fails, and reconnects to it
/// in the background. At least one replica must accept a connection within
/// `connect_timeout`.
pub async fn connect_replicas(
    addr: &str,
    connect_timeout: std::time::Duration,
) -> Result<tonic::transport::Channel, String> {
    connect_replicas_with(addr, connect_timeout, &Security::default()).await
}

/// [`connect_replicas`], over TLS when `security` has it (each replica's
/// certificate checked against the name given, not its address).
pub async fn connect_replicas_with(
    addr: &str,
    connect_timeout: std::time::Duration,
    security: &Security,
) -> Result<tonic::transport::Channel, String> {
    check_scheme(addr, security)?;
    let parts: Vec<&str> = addr
        .split(',')
        .map(str::trim)
        .filter(|a| !a.is_empty())
        .collect();
    if parts.len() > 64 {
        return Err(format!("--addr: {} addresses, at most 64", parts.len()));
    }
    let (mut resolved, mut hosts) = (Vec::new(), Vec::new());
    for part in &parts {
        let host_port = parse_address(part)?;
        hosts.push(host_of(&host_port).to_string());
        let found = tokio::time::timeout(connect_timeout, tokio::net::lookup_host(&host_port))
            .await
            .map_err(|_| {
                format!(
                    "--addr {part}: resolving took over {} ms",
                    connect_timeout.as_millis()
                )
            })?
            .map_err(|e| format!("--addr {part}: cannot resolve {host_port}: {e}"))?;
        resolved.extend(found);
    }
    resolved.sort();
    resolved.dedup();
    match resolved.as_slice() {
        [] => Err(format!("--addr {addr}: no address")),
        // One replica: a plain channel, its errors in the name given.
        [_] if parts.len() == 1 => connect_channel_with(parts[0], connect_timeout, security).await,
        many => {
            let mut reachable = false;
            for a in many {
                let tcp = tokio::time::timeout(connect_timeout, tokio::net::TcpStream::connect(a));
                if matches!(tcp.await, Ok(Ok(_))) {
                    reachable = true;
                    break;
                }
            }
            if !reachable {
                return Err(format!(
                    "cannot reach any of the {} graspd replicas at {addr} ({}): is graspd serve running there?",
                    many.len(),
                    many.iter().map(|a| a.to_string()).collect::<Vec<_>>().join(", ")
                ));
            }
            // One name for the certificate check: the first given.
            let host = hosts.first().map_or("localhost", String::as_str);
            let endpoints = many
                .iter()
                .map(|a| endpoint(&a.to_string(), host, connect_timeout, security))
                .collect::<Result<Vec<_>, _>>()?;
            Ok(tonic::transport::Channel::balance_list(
                endpoints.into_iter(),
            ))
        }
    }
}

/// How many times a request refused as UNAVAILABLE (a replica gone or
/// draining), or CANCELLED under it by a connection that closed (a replica
/// finishing its drain as the request was queued on its connection), is
/// sent in all; nothing else is retried. A plan is a pure function of its
/// request, so sending it again is safe.
pub const UNAVAILABLE_ATTEMPTS: usize = 3;

/// `Plan`, sent again (the balancer picks a replica anew) while the answer
/// is UNAVAILABLE (or CANCELLED by a closing connection),
/// [`UNAVAILABLE_ATTEMPTS`] times in all.
pub async fn plan_retrying(
    c: &mut proto::grasp_planner_client::GraspPlannerClient<tonic::transport::Channel>,
    req: &proto::PlanRequest,
    timeout: Option<std::time::Duration>,
) -> Result<proto::PlanResponse, tonic::Status> {
    plan_retrying_with(c, req, timeout, &Security::default()).await
}

/// [`plan_retrying`] with `security`'s token on every attempt.
pub async fn plan_retrying_with(
    c: &mut proto::grasp_planner_client::GraspPlannerClient<tonic::transport::Channel>,
    req: &proto::PlanRequest,
    timeout: Option<std::time::Duration>,
    security: &Security,
) -> Result<proto::PlanResponse, tonic::Status> {
    let mut attempt = 1;
    loop {
        let mut r = tonic::Request::new(req.clone());
        security.authorize(&mut r);
        if let Some(t) = timeout {
            r.set_timeout(t);
        }
        let sent = std::time::Instant::now();
        let result = c.plan(r).await;
        // tonic's own timer also ends a call as CANCELLED: that is the
        // caller's deadline, not a closed connection.
        let timed_out = timeout.is_some_and(|t| sent.elapsed() >= t);
        match result {
            Ok(resp) => return Ok(resp.into_inner()),
            Err(s)
                if (s.code() == tonic::Code::Unavailable
                    || (s.code() == tonic::Code::Cancelled && !timed_out))
                    && attempt < UNAVAILABLE_ATTEMPTS =>
            {
                attempt += 1;
                tokio::time::sleep(std::time::Duration::from_millis(100 * attempt as u64)).await;
            }
            Err(s) => return Err(s),
        }
    }
}

/// The `grpc.health.v1` status of `service` ("" = the server as a whole)
/// at `addr`, within `timeout`: `Ok(true)` when SERVING.
pub async fn health_check(
    addr: &str,
    service: &str,
    timeout: std::time::Duration,
) -> Result<(bool, String), String> {
    use tonic_health::pb::health_check_response::ServingStatus;
    let check = async {
        let channel = connect_channel(addr, timeout).await?;
        let mut c = tonic_health::pb::health_client::HealthClient::new(channel);
        let r = c
            .check(tonic_health::pb::HealthCheckRequest {
                service: service.to_string(),
            })
            .await
            .map_err(|s| format!("health check of {addr}: {}", s.message()))?;
        let status = r.into_inner().status();
        Ok((
            status == ServingStatus::Serving,
            status.as_str_name().to_string(),
        ))
    };
    tokio::time::timeout(timeout, check).await.map_err(|_| {
        format!(
            "health check of {addr}: no answer within {} ms",
            timeout.as_millis()
        )
    })?
}

pub fn codec_to_proto(c: Codec) -> i32 {
    match c {
        Codec::None => proto::Codec::None as i32,
        Codec::Zstd => proto::Codec::Zstd as i32,
        Codec::Lz4 => proto::Codec::Lz4 as i32,
    }
}

/// Pinhole intrinsics of an organized optical-frame cloud, by least squares
/// of u on x/z and v on y/z. `None` when the cloud is not organized or too
/// sparse.
pub fn estimate_intrinsics(cloud: &PointCloud) -> Option<[f64; 9]> {
    if !cloud.is_organized() {
        return None;
    }
    let fit = |axis: usize| -> Option<(f64, f64)> {
        let (mut n, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (i, p) in cloud.points.iter().enumerate().step_by(7) {
            if !crate::cloud::is_finite(p) || p[2] <= 0.0 {
                continue;
            }
            let t = (p[axis] / p[2]) as f64;
            let pix = if axis == 0 {
                i % cloud.width
            } else {
                i / cloud.width
            } as f64;
            n += 1.0;
            sx += t;
            sy += pix;
            sxx += t * t;
            sxy += t * pix;
        }
        let den = n * sxx - sx * sx;
        if n < 100.0 || den.abs() < 1e-12 {
            return None;
        }
        let f = (n * sxy - sx * sy) / den;
        Some((f, (sy - f * sx) / n))
    };
    let (fx, cx) = fit(0)?;
    let (fy, cy) = fit(1)?;
    Some([fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0])
}

/// A `PlanRequest` for `cloud` (optical frame) in `encoding` with `codec`.
pub fn plan_request(
    robot_id: &str,
    cloud: &PointCloud,
    encoding: Encoding,
    codec: Codec,
    joints: Option<(&[String], &[f64])>,
    world_from_sensor: Option<&Isometry3<f64>>,
    request_id: &str,
) -> Result<proto::PlanRequest, String> {
    use proto::plan_request::{Cloud, SensorPose};
    let body = match encoding {
        Encoding::Float32 => {
            let (data, point_step, row_step) = wire::encode_xyz_f32(cloud, codec);
            let fields = ["x", "y", "z"]
                .iter()
                .enumerate()
                .map(|(k, n)| proto::PointField {
                    name: n.to_string(),
                    offset: 4 * k as u32,
                    datatype: wire::datatype::FLOAT32,
                    count: 1,
                })
                .collect();
            Cloud::PointCloud(proto::PointCloud2 {
                height: cloud.height as u32,
                width: cloud.width as u32,
                fields,
                is_bigendian: false,
                point_step,
                row_step,
                data,
                is_dense: false,
                codec: codec_to_proto(codec),
            })
        }
        Encoding::Quantized => Cloud::Quantized(proto::QuantizedCloud {
            height: cloud.height as u32,
            width: cloud.width as u32,
            scale_m: 0.001,
            origin: Some(proto::Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.0,
            }),
            data: wire::encode_quantized(cloud, 0.001, [0.0; 3], codec),
            codec: codec_to_proto(codec),
        }),
        Encoding::Depth => {
            let k = estimate_intrinsics(cloud)
                .ok_or("depth encoding needs an organized camera cloud")?;
            Cloud::Depth(proto::DepthImage {
                width: cloud.width as u32,
                height: cloud.height as u32,
                encoding: "16UC1".into(),
                is_bigendian: false,
                step: 2 * cloud.width as u32,
                data: wire::encode_depth_u16(cloud, codec),
                codec: codec_to_proto(codec),
                camera_info: Some(proto::CameraInfo {
                    k: k.to_vec(),
                    distortion_model: "plumb_bob".into(),
                    d: vec![0.0; 5],
                }),
            })
        }
    };
    let sensor_pose = match (joints, world_from_sensor) {
        (Some((names, positions)), None) => SensorPose::JointState(proto::JointState {
            name: names.to_vec(),
            position: positions.to_vec(),
        }),
        (None, Some(p)) => {
            let pose = crate::planner::Pose::from(p);
            SensorPose::WorldFromSensor(proto::Pose {
                position: Some(proto::Vector3 {
                    x: pose.position[0],
                    y: pose.position[1],
                    z: pose.position[2],
                }),
                orientation: Some(proto::Quaternion {
                    x: pose.orientation[0],
                    y: pose.orientation[1],
                    z: pose.orientation[2],
                    w: pose.orientation[3],
                }),
            })
        }
        _ => return Err("give joints or world_from_sensor (one of them)".into()),
    };
    Ok(proto::PlanRequest {
        robot_id: robot_id.into(),
        cloud: Some(body),
        sensor_pose: Some(sensor_pose),
        request_id: request_id.into(),
        last_view: false,
    })
}

/// The wire size of a request's cloud body [bytes].
pub fn body_bytes(req: &proto::PlanRequest) -> usize {
    use proto::plan_request::Cloud;
    match &req.cloud {
        Some(Cloud::PointCloud(p)) => p.data.len(),
        Some(Cloud::Quantized(q)) => q.data.len(),
        Some(Cloud::Depth(d)) => d.data.len(),
        None => 0,
    }
}

/// An HTTP answer: status, headers (lower-case names), body.
pub type HttpAnswer = (u16, Vec<(String, String)>, Vec<u8>);

/// A minimal blocking HTTP/1.1 exchange (for `graspd call --http` and tests):
/// sends one request with `Connection: close` and reads the whole answer.
/// Returns the status code, the headers (lower-case names) and the body.
pub fn http_request(
    addr: &str,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
) -> std::io::Result<HttpAnswer> {
    http_request_with(addr, method, path, headers, body, &Security::default())
}

/// [`http_request`] over TLS and with the token when `security` has them.
pub fn http_request_with(
    addr: &str,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
    security: &Security,
) -> std::io::Result<HttpAnswer> {
    use std::io::{Read, Write};
    check_scheme(addr, security).map_err(std::io::Error::other)?;
    let addr = &parse_address(addr).map_err(std::io::Error::other)?;
    let tcp = std::net::TcpStream::connect(addr)?;
    tcp.set_read_timeout(Some(std::time::Duration::from_secs(60)))?;
    let mut s: Box<dyn ReadWrite> = match &security.tls {
        None => Box::new(tcp),
        Some(tls) => {
            let name = rustls::pki_types::ServerName::try_from(
                host_of(addr)
                    .trim_start_matches('[')
                    .trim_end_matches(']')
                    .to_string(),
            )
            .map_err(std::io::Error::other)?;
            let conn = rustls::ClientConnection::new(std::sync::Arc::clone(&tls.rustls), name)
                .map_err(std::io::Error::other)?;
            Box::new(rustls::StreamOwned::new(conn, tcp))
        }
    };
    let mut head = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    if let Some(v) = security.authorization() {
        head += &format!("Authorization: {v}\r\n");
    }
    for (k, v) in headers {
        head += &format!("{k}: {v}\r\n");
    }
    head += "\r\n";
    // A server may answer (413, say) and close before the body is sent:
    // a failed write still leaves its answer to read.
    let sent = s.write_all(head.as_bytes()).and_then(|_| s.write_all(body));
    let mut raw = Vec::new();
    let read = s.read_to_end(&mut raw);
    if raw.is_empty() {
        sent?;
        read?;
    }
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .ok_or_else(|| std::io::Error::other("no end of headers"))?;
    let text = String::from_utf8_lossy(&raw[..split]).into_owned();
    let mut lines = text.split("\r\n");
    let status: u16 = lines
        .next()
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|c| c.parse().ok())
        .ok_or_else(|| std::io::Error::other("bad status line"))?;
    let hs: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    let mut body = raw[split + 4..].to_vec();
    if hs
        .iter()
        .any(|(k, v)| k == "transfer-encoding" && v.contains("chunked"))
    {
        body = dechunk(&body).ok_or_else(|| std::io::Error::other("bad chunked body"))?;
    }
    Ok((status, hs, body))
}

trait ReadWrite: std::io::Read + std::io::Write {}
impl<T: std::io::Read + std::io::Write> ReadWrite for T {}

fn dechunk(mut b: &[u8]) -> Option<Vec<u8>> {
    let mut out = Vec::new();
    loop {
        let line_end = b.windows(2).position(|w| w == b"\r\n")?;
        let size = usize::from_str_radix(
            std::str::from_utf8(&b[..line_end])
                .ok()?
                .split(';')
                .next()?
                .trim(),
            16,
        )
        .ok()?;
        b = &b[line_end + 2..];
        if size == 0 {
            return Some(out);
        }
        out.extend_from_slice(b.get(..size)?);
        b = b.get(size + 2..)?;
    }
}

/// The JSON form of a request for `POST /v1/plan`: the derived Serialize
/// of the proto messages writes bytes as base64 and codecs by name, as the
/// server reads them.
pub fn plan_request_json(req: &proto::PlanRequest) -> crate::service::json::PlanRequestJson {
    req.into()
}

/// The loop's view of a `PlanResponse`, so that the simulator's closed loop
/// runs through a server exactly as in-process.
pub fn answer_from_response(r: &proto::PlanResponse) -> Result<crate::planner::Answer, String> {
    use crate::planner::next_view::{Rule, Trigger};
    use crate::planner::{Grasp, NextView, Outcome, Pose};
    let pose = |p: &Option<proto::Pose>| -> Result<Pose, String> {
        let p = p.as_ref().ok_or("pose missing")?;
        let t = p.position.as_ref().ok_or("position missing")?;
        let q = p.orientation.as_ref().ok_or("orientation missing")?;
        Ok(Pose {
            position: [t.x, t.y, t.z],
            orientation: [q.x, q.y, q.z, q.w],
        })
    };
    let grasp = |g: &proto::Grasp| -> Result<Grasp, String> {
        let p = pose(&g.pose)?;
        Ok(Grasp {
            position: p.position,
            orientation: p.orientation,
            opening_m: g.opening_m,
            object_width_m: g.object_width_m,
            delta_rad: g.delta_rad,
            z_diff_m: g.z_diff_m,
            score: g.score,
            pre_grasp: pose(&g.pre_grasp)?,
            approach: g.approach.clone(),
            window_y_m: [0.0, 0.0],
        })
    };
    let outcome = match proto::Outcome::try_from(r.outcome) {
        Ok(proto::Outcome::Grasp) => Outcome::Grasp {
            grasp: grasp(r.grasp.as_ref().ok_or("grasp missing")?)?,
            alternatives: r.alternatives.iter().map(grasp).collect::<Result<_, _>>()?,
        },
        Ok(proto::Outcome::NextView) => {
            let nv = r.next_view.as_ref().ok_or("next_view missing")?;
            let p = pose(&nv.sensor_pose)?;
            let rule =
                Rule::parse(&nv.rule).ok_or_else(|| format!("unknown rule {:?}", nv.rule))?;
            let trigger = Trigger::parse(&nv.trigger)
                .ok_or_else(|| format!("unknown trigger {:?}", nv.trigger))?;
            let alternatives = nv
                .alternatives
                .iter()
                .map(|p| pose(&Some(*p)))
                .collect::<Result<_, _>>()?;
            Outcome::NextView {
                next_view: NextView {
                    sensor_position: p.position,
                    sensor_orientation: p.orientation,
                    rule,
                    trigger,
                    alpha_rad: nv.alpha_rad,
                    beta_rad: nv.beta_rad,
                    main_plane_width_m: nv.main_plane_width_m,
                    distance_m: nv.distance_m,
                    alternatives,
                },
            }
        }
        Ok(proto::Outcome::NoObject) => Outcome::NoObject,
        Ok(proto::Outcome::NoGrasp) => Outcome::NoGrasp,
        _ => return Err(format!("outcome {} is not one graspd sends", r.outcome)),
    };
    Ok(crate::planner::Answer {
        outcome,
        reason: r.reason.clone(),
        plan_ms: r.diagnostics.as_ref().map_or(0.0, |d| d.total_ms),
    })
}

#[cfg(test)]
mod tests {
    use super::{check_scheme, parse_address, Security};

    #[test]
    fn addresses_in_every_form_users_write() {
        for (given, want) in [
            ("127.0.0.1:50051", "127.0.0.1:50051"),
            ("http://127.0.0.1:50051", "127.0.0.1:50051"),
            ("http://localhost:50051/", "localhost:50051"),
            (" [::1]:50051 ", "[::1]:50051"),
            ("http://[::1]:7", "[::1]:7"),
        ] {
            assert_eq!(parse_address(given).unwrap(), want, "{given}");
        }
        // https:// parses; without a CA it is refused when connecting.
        assert_eq!(
            parse_address("https://graspd:50051").unwrap(),
            "graspd:50051"
        );
        let e = check_scheme("https://graspd:50051", &Security::default()).unwrap_err();
        assert!(e.contains("needs --tls-ca"), "{e}");
    }

    #[test]
    fn bad_addresses_say_what_is_wrong() {
        for (given, says) in [
            ("grpc://graspd:50051", "scheme grpc://"),
            ("localhost", "HOST:PORT"),
            ("localhost:0", "port"),
            ("localhost:99999", "port"),
            ("http://h:1/v1/plan", "path"),
            ("::1:50051", "HOST:PORT"),
        ] {
            let e = parse_address(given).unwrap_err();
            assert!(e.contains(says) && e.contains(given.trim()), "{given}: {e}");
        }
    }
}
