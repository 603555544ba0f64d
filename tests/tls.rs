//! TLS, mTLS and per-robot credentials against a real `graspd` server: a
//! test CA made here (rcgen), gRPC through tonic and HTTP through the
//! blocking client, both over rustls.

mod common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use graspd::cloud::wire::Codec;
use graspd::service::auth::hash;
use graspd::service::client::{self, Encoding, Security};
use graspd::service::proto::{self, grasp_planner_client::GraspPlannerClient};
use graspd::service::{self, ServiceConfig};
use graspd::sim::{tabletop_view, Camera, Shape};
use tokio::sync::oneshot;

fn hex(token: &str) -> String {
    hash(token).iter().map(|b| format!("{b:02x}")).collect()
}

struct Server {
    addr: String,
    stop: Option<oneshot::Sender<()>>,
    done: tokio::task::JoinHandle<Result<(), String>>,
}

impl Server {
    /// graspd on 127.0.0.1 with the configuration `toml`.
    async fn start(toml: &str) -> Self {
        let config: ServiceConfig = toml::from_str(toml).unwrap();
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap().to_string();
        let (tx, rx) = oneshot::channel::<()>();
        let done = tokio::spawn(service::run(listener, config, async move {
            let _ = rx.await;
        }));
        tokio::time::sleep(Duration::from_millis(100)).await;
        Self {
            addr,
            stop: Some(tx),
            done,
        }
    }

    async fn stop(mut self) {
        let _ = self.stop.take().unwrap().send(());
        self.done.await.unwrap().unwrap();
    }
}

/// The test PKI, written once per process: the tests run in parallel, and
/// each writing its own CA over the others' made servers and clients
/// disagree about the CA ("transport error", now and then).
fn pki() -> PathBuf {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("graspd-pki-{}", std::process::id()));
        common::pki::write(&dir).unwrap();
        dir
    })
    .clone()
}

fn config(pki: &Path, mtls: bool) -> String {
    let p = |f: &str| pki.join(f).display().to_string();
    let client_ca = if mtls {
        format!("client_ca = {:?}\n", p("ca.pem"))
    } else {
        String::new()
    };
    format!(
        r#"
[tls]
cert = {cert:?}
key = {key:?}
{client_ca}
[auth]
operator_token_sha256 = "{ops}"

[[robots]]
id = "a"
flange_from_sensor = {{ position = [0.0, 0.0, 0.1], orientation = [0.0, 0.0, 0.0, 1.0] }}
token_sha256 = "{a}"

[[robots]]
id = "b"
flange_from_sensor = {{ position = [0.0, 0.0, 0.1], orientation = [0.0, 0.0, 0.0, 1.0] }}
token_sha256 = "{b}"

[[robots]]
id = "cell-a"
flange_from_sensor = {{ position = [0.0, 0.0, 0.1], orientation = [0.0, 0.0, 0.0, 1.0] }}
client_subject = "CN=cell-a"
"#,
        cert = p("server.pem"),
        key = p("server.key"),
        ops = hex("operator"),
        a = hex("alpha"),
        b = hex("beta"),
    )
}

fn security(pki: &Path, token: Option<&str>, cert: Option<&str>) -> Security {
    let cert_path = cert.map(|c| pki.join(format!("{c}.pem")));
    let key_path = cert.map(|c| pki.join(format!("{c}.key")));
    Security::load(
        token,
        None,
        Some(&pki.join("ca.pem")),
        cert_path.as_deref(),
        key_path.as_deref(),
    )
    .unwrap()
}

fn request(robot: &str) -> proto::PlanRequest {
    let v = tabletop_view(
        Shape::builtin("bottle").unwrap(),
        0.0,
        0.7,
        30f64.to_radians(),
        0.0,
        &Camera::kinect_scaled(4),
    );
    client::plan_request(
        robot,
        &v.cloud,
        Encoding::Quantized,
        Codec::Zstd,
        None,
        Some(&v.world_from_sensor),
        "tls-test",
    )
    .unwrap()
}

async fn grpc_plan(addr: &str, sec: &Security, robot: &str) -> Result<proto::PlanResponse, String> {
    let ch = client::connect_channel_with(&format!("https://{addr}"), Duration::from_secs(5), sec)
        .await?;
    let mut c = GraspPlannerClient::new(ch).max_encoding_message_size(64 << 20);
    client::plan_retrying_with(&mut c, &request(robot), None, sec)
        .await
        .map_err(|s| format!("{:?}: {}", s.code(), s.message()))
}

async fn http(
    addr: &str,
    sec: Security,
    method: &str,
    path: &str,
    robot: &str,
) -> (u16, Vec<(String, String)>, String) {
    let addr = format!("https://{addr}");
    let (method, path) = (method.to_string(), path.to_string());
    let body = serde_json::to_vec(&client::plan_request_json(&request(robot))).unwrap();
    tokio::task::spawn_blocking(move || {
        let body = if method == "POST" { body } else { Vec::new() };
        let (s, h, b) = client::http_request_with(
            &addr,
            &method,
            &path,
            &[("content-type", "application/json")],
            &body,
            &sec,
        )
        .unwrap();
        (s, h, String::from_utf8_lossy(&b).into_owned())
    })
    .await
    .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn over_tls_each_token_plans_for_its_own_robot_only() {
    let pki = pki();
    let server = Server::start(&config(&pki, false)).await;
    let a = &server.addr;
    // gRPC: right, missing, wrong, another robot's.
    let ok = grpc_plan(a, &security(&pki, Some("alpha"), None), "a")
        .await
        .unwrap();
    assert_eq!(ok.robot_id, "a");
    let missing = grpc_plan(a, &security(&pki, None, None), "a")
        .await
        .unwrap_err();
    assert!(
        missing
            .starts_with("Unauthenticated: unauthenticated: authorization: robot \"a\" requires"),
        "{missing}"
    );
    let wrong = grpc_plan(a, &security(&pki, Some("gamma"), None), "a")
        .await
        .unwrap_err();
    assert!(
        wrong.starts_with("Unauthenticated:") && wrong.contains("not one this server knows"),
        "{wrong}"
    );
    let other = grpc_plan(a, &security(&pki, Some("alpha"), None), "b")
        .await
        .unwrap_err();
    assert!(
        other.starts_with("PermissionDenied:") && other.contains("robot \"a\"'s, not \"b\"'s"),
        "{other}"
    );
    // HTTP/1.1 over TLS: the same four.
    let (s, _, body) = http(
        a,
        security(&pki, Some("beta"), None),
        "POST",
        "/v1/plan",
        "b",
    )
    .await;
    assert_eq!(s, 200, "{body}");
    let (s, h, body) = http(a, security(&pki, None, None), "POST", "/v1/plan", "b").await;
    assert_eq!(s, 401, "{body}");
    assert!(
        h.iter()
            .any(|(k, v)| k == "www-authenticate" && v.starts_with("Bearer")),
        "{h:?}"
    );
    let (s, _, _) = http(
        a,
        security(&pki, Some("nope"), None),
        "POST",
        "/v1/plan",
        "b",
    )
    .await;
    assert_eq!(s, 401);
    let (s, _, body) = http(
        a,
        security(&pki, Some("beta"), None),
        "POST",
        "/v1/plan",
        "a",
    )
    .await;
    assert_eq!(s, 403, "{body}");
    // Operator endpoints: health open, metrics behind the operator token.
    let (s, _, _) = http(a, security(&pki, None, None), "GET", "/readyz", "").await;
    assert_eq!(s, 200);
    let (s, h, _) = http(a, security(&pki, None, None), "GET", "/metrics", "").await;
    assert_eq!(s, 401);
    assert!(h.iter().any(|(k, _)| k == "www-authenticate"));
    let (s, _, _) = http(
        a,
        security(&pki, Some("alpha"), None),
        "GET",
        "/metrics",
        "",
    )
    .await;
    assert_eq!(s, 401, "a robot's token is not the operator's");
    let (s, _, text) = http(
        a,
        security(&pki, Some("operator"), None),
        "GET",
        "/metrics",
        "",
    )
    .await;
    assert_eq!(s, 200);
    let failures = |reason: &str| {
        text.lines()
            .find(|l| {
                l.starts_with(&format!(
                    "graspd_auth_failures_total{{reason=\"{reason}\"}}"
                ))
            })
            .and_then(|l| l.rsplit(' ').next())
            .and_then(|v| v.parse::<u64>().ok())
            .unwrap_or(0)
    };
    assert_eq!(failures("permission_denied"), 2, "{text}");
    assert!(failures("unauthenticated") >= 6, "{text}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_plain_client_cannot_talk_to_a_tls_server() {
    let pki = pki();
    let server = Server::start(&config(&pki, false)).await;
    let plain = client::connect_channel(&server.addr, Duration::from_secs(2)).await;
    let refused = match plain {
        Err(_) => true,
        Ok(ch) => GraspPlannerClient::new(ch)
            .plan(request("a"))
            .await
            .is_err(),
    };
    assert!(refused, "plaintext HTTP/2 to a TLS port must fail");
    // https:// without a CA is refused by name before connecting.
    let e = client::connect_channel_with(
        &format!("https://{}", server.addr),
        Duration::from_secs(2),
        &Security::default(),
    )
    .await
    .unwrap_err();
    assert!(e.contains("https:// needs --tls-ca"), "{e}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_mtls_the_certificate_names_the_robot() {
    let pki = pki();
    let server = Server::start(&config(&pki, true)).await;
    let a = &server.addr;
    // No client certificate: the handshake is refused.
    assert!(grpc_plan(a, &security(&pki, Some("alpha"), None), "a")
        .await
        .is_err());
    // A certificate from another CA: refused too.
    assert!(grpc_plan(a, &security(&pki, None, Some("rogue")), "cell-a")
        .await
        .is_err());
    // cell-a's certificate plans for cell-a, without a token …
    let ok = grpc_plan(a, &security(&pki, None, Some("cell-a")), "cell-a")
        .await
        .unwrap();
    assert_eq!(ok.robot_id, "cell-a");
    let (s, _, body) = http(
        a,
        security(&pki, None, Some("cell-a")),
        "POST",
        "/v1/plan",
        "cell-a",
    )
    .await;
    assert_eq!(s, 200, "{body}");
    // … and not for another robot.
    let e = grpc_plan(a, &security(&pki, None, Some("cell-a")), "a")
        .await
        .unwrap_err();
    assert!(e.starts_with("PermissionDenied:"), "{e}");
    // cell-b's certificate is valid but names no robot: robot a still
    // needs its token, and with it plans.
    let e = grpc_plan(a, &security(&pki, None, Some("cell-b")), "a")
        .await
        .unwrap_err();
    assert!(e.starts_with("Unauthenticated:"), "{e}");
    grpc_plan(a, &security(&pki, Some("alpha"), Some("cell-b")), "a")
        .await
        .unwrap();
    server.stop().await;
}
