//! The service end to end: real servers on 127.0.0.1:0, real clients, shut
//! down through the same `run(listener, config, shutdown)` path as SIGTERM.

mod common;

use std::net::SocketAddr;
use std::time::Duration;

use graspd::cloud::wire::Codec;
use graspd::cloud::PointCloud;
use graspd::robot::RobotProfile;
use graspd::service::client::{self, Encoding};
use graspd::service::proto::{self, grasp_planner_client::GraspPlannerClient};
use graspd::service::{self, ServiceConfig};
use graspd::sim::{tabletop_view, Camera, Shape};
use nalgebra::Isometry3;
use tokio::sync::oneshot;

struct Server {
    addr: SocketAddr,
    stop: Option<oneshot::Sender<()>>,
    done: tokio::task::JoinHandle<Result<(), String>>,
}

impl Server {
    async fn start(config: ServiceConfig) -> Self {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let (tx, rx) = oneshot::channel::<()>();
        let done = tokio::spawn(service::run(listener, config, async move {
            let _ = rx.await;
        }));
        // Wait until it answers /readyz.
        for _ in 0..200 {
            let a = addr.to_string();
            let ok = tokio::task::spawn_blocking(move || {
                client::http_request(&a, "GET", "/readyz", &[], b"")
                    .map(|r| r.0 == 200)
                    .unwrap_or(false)
            })
            .await
            .unwrap();
            if ok {
                break;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        Self {
            addr,
            stop: Some(tx),
            done,
        }
    }

    async fn grpc(&self) -> GraspPlannerClient<tonic::transport::Channel> {
        GraspPlannerClient::connect(format!("http://{}", self.addr))
            .await
            .unwrap()
            .max_encoding_message_size(64 << 20)
            .max_decoding_message_size(64 << 20)
    }

    async fn http(
        &self,
        method: &str,
        path: &str,
        headers: Vec<(&'static str, String)>,
        body: Vec<u8>,
    ) -> (u16, Vec<(String, String)>, Vec<u8>) {
        let addr = self.addr.to_string();
        let method = method.to_string();
        let path = path.to_string();
        tokio::task::spawn_blocking(move || {
            let h: Vec<(&str, &str)> = headers.iter().map(|(k, v)| (*k, v.as_str())).collect();
            client::http_request(&addr, &method, &path, &h, &body).unwrap()
        })
        .await
        .unwrap()
    }

    async fn post_json(
        &self,
        req: &proto::PlanRequest,
        extra: Vec<(&'static str, String)>,
    ) -> (u16, Vec<(String, String)>, serde_json::Value) {
        let mut headers = vec![("content-type", "application/json".to_string())];
        headers.extend(extra);
        let body = serde_json::to_vec(&client::plan_request_json(req)).unwrap();
        let (status, h, b) = self.http("POST", "/v1/plan", headers, body).await;
        (
            status,
            h,
            serde_json::from_slice(&b).unwrap_or(serde_json::Value::Null),
        )
    }

    async fn stop(mut self) {
        let _ = self.stop.take().unwrap().send(());
        self.done.await.unwrap().unwrap();
    }
}

fn scene(object: &str) -> (PointCloud, Isometry3<f64>) {
    let v = tabletop_view(
        Shape::builtin(object).unwrap(),
        0.0,
        0.7,
        30f64.to_radians(),
        0.0,
        &Camera::kinect_scaled(2),
    );
    (v.cloud, v.world_from_sensor)
}

fn posed(object: &str, encoding: Encoding, codec: Codec, id: &str) -> proto::PlanRequest {
    let (cloud, pose) = scene(object);
    client::plan_request("ur5", &cloud, encoding, codec, None, Some(&pose), id).unwrap()
}

fn ur5_joint_names() -> Vec<String> {
    RobotProfile::builtin_ur5()
        .chain
        .unwrap()
        .joint_names()
        .map(String::from)
        .collect()
}

fn with_joints(cloud: &PointCloud, q: &[f64], encoding: Encoding) -> proto::PlanRequest {
    let names = ur5_joint_names();
    client::plan_request(
        "ur5",
        cloud,
        encoding,
        Codec::Zstd,
        Some((&names, q)),
        None,
        "joints",
    )
    .unwrap()
}

fn small_config() -> ServiceConfig {
    let mut c = ServiceConfig::default();
    c.pool.workers = 2;
    c
}

fn field<'a>(v: &'a serde_json::Value, path: &str) -> &'a serde_json::Value {
    path.split('.').fold(v, |v, k| &v[k])
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn grpc_and_http_give_the_same_answer() {
    let server = Server::start(small_config()).await;
    let mut grpc = server.grpc().await;
    for (object, encoding, codec) in [
        ("bottle", Encoding::Float32, Codec::None),
        ("can", Encoding::Quantized, Codec::Zstd),
        ("box", Encoding::Depth, Codec::Lz4),
    ] {
        let req = posed(object, encoding, codec, object);
        let g = grpc.plan(req.clone()).await.unwrap().into_inner();
        let (status, _, h) = server.post_json(&req, vec![]).await;
        assert_eq!(status, 200, "{h}");
        let outcome =
            ["unspecified", "grasp", "next_view", "no_object", "no_grasp"][g.outcome as usize];
        assert_eq!(h["outcome"], outcome, "{object}");
        assert_eq!(h["reason"].as_str().unwrap(), g.reason, "{object}");
        assert_eq!(h["request_id"], object);
        if let Some(grasp) = &g.grasp {
            let p = grasp.pose.as_ref().unwrap().position.as_ref().unwrap();
            let hp: Vec<f64> = h["grasp"]["position"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            assert_eq!(hp, vec![p.x, p.y, p.z], "{object}: same grasp both ways");
            assert_eq!(h["grasp"]["delta_rad"].as_f64().unwrap(), grasp.delta_rad);
        }
        if let Some(nv) = &g.next_view {
            assert_eq!(h["next_view"]["rule"], nv.rule.as_str());
            assert_eq!(h["next_view"]["beta_rad"].as_f64().unwrap(), nv.beta_rad);
        }
        // Protobuf over HTTP too.
        use prost::Message;
        let (status, headers, body) = server
            .http(
                "POST",
                "/v1/plan",
                vec![
                    ("content-type", "application/x-protobuf".into()),
                    ("accept", "application/x-protobuf".into()),
                ],
                req.encode_to_vec(),
            )
            .await;
        assert_eq!(status, 200);
        assert!(headers
            .iter()
            .any(|(k, v)| k == "content-type" && v == "application/x-protobuf"));
        let p = proto::PlanResponse::decode(body.as_slice()).unwrap();
        assert_eq!((p.outcome, p.reason), (g.outcome, g.reason.clone()));
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn real_clouds_with_joint_state_are_planned() {
    let Some(path) = common::data_file("clouds/table_scene_mug_stereo_textured.pcd") else {
        return;
    };
    let cloud = graspd::cloud::read_cloud(&path).unwrap();
    let server = Server::start(small_config()).await;
    let mut grpc = server.grpc().await;
    let q = [0.0, -1.2, 1.4, -1.8, -1.57, 0.0];
    for encoding in [Encoding::Float32, Encoding::Quantized] {
        let r = grpc
            .plan(with_joints(&cloud, &q, encoding))
            .await
            .unwrap()
            .into_inner();
        assert_ne!(r.outcome, proto::Outcome::Unspecified as i32);
        assert!(!r.reason.is_empty());
        // The pose used is FK(q) · flange_from_sensor, in the base frame.
        let expect = RobotProfile::builtin_ur5()
            .world_from_sensor(&ur5_joint_names(), &q)
            .unwrap();
        let p = r.world_from_sensor.unwrap().position.unwrap();
        assert!(
            (p.x - expect.translation.x).abs() < 1e-12
                && (p.z - expect.translation.z).abs() < 1e-12
        );
        let t = r.timings.unwrap();
        assert!(t.total_ms >= t.plan_ms && t.plan_ms > 0.0);
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_on_the_last_view_is_answered_without_a_next_view() {
    // The milk carton (real Kinect cloud), wider than the gripper from this
    // view: a next view, unless the request says the robot will not look
    // again; then `no_grasp`, the reason naming the key. Over gRPC and
    // HTTP/JSON alike.
    let Some(path) = common::data_file("clouds/milk.pcd") else {
        return;
    };
    let cloud = graspd::cloud::read_cloud(&path).unwrap();
    let server = Server::start(small_config()).await;
    let mut grpc = server.grpc().await;
    let pose = cloud.cloud_from_sensor;
    let mut req = client::plan_request(
        "ur5",
        &cloud,
        Encoding::Quantized,
        Codec::Zstd,
        None,
        Some(&pose),
        "milk",
    )
    .unwrap();
    let first = grpc.plan(req.clone()).await.unwrap().into_inner();
    assert_eq!(
        first.outcome,
        proto::Outcome::NextView as i32,
        "{}",
        first.reason
    );
    req.last_view = true;
    let last = grpc.plan(req.clone()).await.unwrap().into_inner();
    assert_eq!(
        last.outcome,
        proto::Outcome::NoGrasp as i32,
        "{}",
        last.reason
    );
    assert!(last.next_view.is_none());
    assert!(
        last.reason.contains("next_view.enabled is false"),
        "{}",
        last.reason
    );
    let (status, _, h) = server.post_json(&req, vec![]).await;
    assert_eq!(status, 200, "{h}");
    assert_eq!(h["outcome"], "no_grasp");
    assert_eq!(h["reason"].as_str().unwrap(), last.reason);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_inputs_get_their_codes_and_name_the_field() {
    let mut config = small_config();
    config.limits.max_message_bytes = 4 << 20;
    let server = Server::start(config).await;
    let mut grpc = server.grpc().await;
    let good = posed("can", Encoding::Float32, Codec::None, "bad");
    use proto::plan_request::{Cloud, SensorPose};
    let mutate = |f: &dyn Fn(&mut proto::PlanRequest)| {
        let mut r = good.clone();
        f(&mut r);
        r
    };
    fn cloud_of(r: &mut proto::PlanRequest) -> &mut proto::PointCloud2 {
        match r.cloud.as_mut() {
            Some(Cloud::PointCloud(p)) => p,
            _ => panic!("the base request is a PointCloud2"),
        }
    }
    let mut bomb = zstd::stream::write::Encoder::new(Vec::new(), 3).unwrap();
    for _ in 0..64 {
        std::io::Write::write_all(&mut bomb, &[0u8; 1 << 20]).unwrap();
    }
    let bomb = bomb.finish().unwrap();
    let names = ur5_joint_names();
    let cases: Vec<(&str, proto::PlanRequest, tonic::Code, u16, &str)> = vec![
        (
            "wrong data length",
            mutate(&|r| cloud_of(r).data.truncate(1000)),
            tonic::Code::InvalidArgument,
            400,
            "point_cloud.data",
        ),
        (
            "unknown datatype",
            mutate(&|r| cloud_of(r).fields[2].datatype = 11),
            tonic::Code::InvalidArgument,
            400,
            "point_cloud.fields[2].datatype",
        ),
        (
            "zstd bomb",
            mutate(&|r| {
                let c = cloud_of(r);
                c.data = bomb.clone();
                c.codec = proto::Codec::Zstd as i32;
            }),
            tonic::Code::InvalidArgument,
            400,
            "point_cloud.data",
        ),
        (
            "NaN joint",
            mutate(&|r| {
                r.sensor_pose = Some(SensorPose::JointState(proto::JointState {
                    name: names.clone(),
                    position: vec![0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0],
                }))
            }),
            tonic::Code::InvalidArgument,
            400,
            "joint_state",
        ),
        (
            "unknown joint",
            mutate(&|r| {
                let mut n = names.clone();
                n[3] = "wrist_9_joint".into();
                r.sensor_pose = Some(SensorPose::JointState(proto::JointState {
                    name: n,
                    position: vec![0.0; 6],
                }));
            }),
            tonic::Code::InvalidArgument,
            400,
            "wrist_9_joint",
        ),
        (
            "unknown robot",
            mutate(&|r| r.robot_id = "ur10".into()),
            tonic::Code::NotFound,
            404,
            "ur10",
        ),
        (
            "empty cloud",
            mutate(&|r| {
                let c = cloud_of(r);
                c.width = 0;
                c.row_step = 0;
                c.data.clear();
            }),
            tonic::Code::InvalidArgument,
            400,
            "point_cloud",
        ),
        (
            "no cloud",
            mutate(&|r| r.cloud = None),
            tonic::Code::InvalidArgument,
            400,
            "cloud",
        ),
    ];
    for (name, req, code, http_status, needle) in cases {
        let e = grpc.plan(req.clone()).await.expect_err(name);
        assert_eq!(e.code(), code, "{name}: {}", e.message());
        assert!(
            e.message().contains(needle),
            "{name}: {:?} should name {needle:?}",
            e.message()
        );
        let (status, _, body) = server.post_json(&req, vec![]).await;
        assert_eq!(status, http_status, "{name}: {body}");
        let msg = field(&body, "error.message")
            .as_str()
            .unwrap_or_default()
            .to_string();
        // JSON has no NaN: the HTTP form of that case fails at the JSON layer, still a 400 naming the body.
        assert!(msg.contains(needle) || name == "NaN joint", "{name}: {msg}");
    }
    // Oversized messages: refused, and the server keeps serving.
    let mut big = good.clone();
    cloud_of(&mut big).data = vec![0u8; 6 << 20];
    let e = grpc.plan(big.clone()).await.expect_err("oversized");
    assert!(
        matches!(
            e.code(),
            tonic::Code::ResourceExhausted | tonic::Code::OutOfRange
        ),
        "{e:?}"
    );
    let (status, _, _) = server.post_json(&big, vec![]).await;
    assert_eq!(status, 413);
    assert!(grpc.plan(good.clone()).await.is_ok());
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn overload_refuses_some_and_answers_every_other_correctly() {
    let mut config = ServiceConfig::default();
    config.pool.workers = 1;
    config.pool.queue_capacity = 2;
    config.pool.per_robot_limit = 100;
    let server = Server::start(config).await;
    // Two objects with different answers (VGA, so each takes the single
    // worker a few ms): a bottle, grasped, and a box wider than the
    // gripper opens every way, a next view. Each request carries its own
    // id. Clients connect first, then all fire at once.
    let shapes = [
        ("bottle", Shape::builtin("bottle").unwrap()),
        (
            "wide_box",
            Shape::Box {
                x: 0.15,
                y: 0.15,
                z: 0.20,
            },
        ),
    ];
    let objects = shapes.each_ref().map(|(name, _)| *name);
    let views: Vec<(PointCloud, Isometry3<f64>)> = shapes
        .into_iter()
        .map(|(_, shape)| {
            let v = tabletop_view(shape, 0.0, 0.7, 30f64.to_radians(), 0.0, &Camera::kinect());
            (v.cloud, v.world_from_sensor)
        })
        .collect();
    let mut clients = Vec::new();
    for k in 0..16 {
        let (cloud, pose) = &views[k % 2];
        let object = objects[k % 2];
        let req = client::plan_request(
            "ur5",
            cloud,
            Encoding::Quantized,
            Codec::Zstd,
            None,
            Some(pose),
            &format!("{object}-{k}"),
        )
        .unwrap();
        clients.push((object, k, server.grpc().await, req));
    }
    // The single worker is busy with a big job while the burst arrives.
    let big = big_request();
    let busy = occupy_worker(&server, &big).await;
    let start = std::sync::Arc::new(tokio::sync::Barrier::new(16));
    let mut tasks = Vec::new();
    for (object, k, mut c, req) in clients {
        let start = std::sync::Arc::clone(&start);
        tasks.push(tokio::spawn(async move {
            start.wait().await;
            (object, k, c.plan(req).await)
        }));
    }
    let (mut ok, mut refused) = (0, 0);
    for t in tasks {
        let (object, k, r) = t.await.unwrap();
        match r {
            Ok(resp) => {
                let resp = resp.into_inner();
                ok += 1;
                assert_eq!(
                    resp.request_id,
                    format!("{object}-{k}"),
                    "answers are not swapped"
                );
                let expected = if object == "bottle" {
                    proto::Outcome::Grasp
                } else {
                    proto::Outcome::NextView
                };
                assert_eq!(
                    resp.outcome, expected as i32,
                    "{object}-{k}: {}",
                    resp.reason
                );
            }
            Err(s) => {
                assert_eq!(s.code(), tonic::Code::ResourceExhausted, "{s:?}");
                assert!(s.metadata().get("retry-after").is_some());
                refused += 1;
            }
        }
    }
    assert!(busy.await.unwrap().is_ok());
    assert_eq!(ok + refused, 16, "none lost");
    assert!(
        refused > 0,
        "more requests than queue + workers: some are refused"
    );
    assert!(ok >= 2, "the queue's two places are served ({ok})");
    // HTTP shows 429 with Retry-After under the same overload.
    let reqs: Vec<proto::PlanRequest> = (0..12)
        .map(|k| {
            client::plan_request(
                "ur5",
                &views[0].0,
                Encoding::Quantized,
                Codec::Zstd,
                None,
                Some(&views[0].1),
                &format!("h{k}"),
            )
            .unwrap()
        })
        .collect();
    let busy = occupy_worker(&server, &big).await;
    let mut tasks = Vec::new();
    for r in reqs {
        let addr = server.addr.to_string();
        let body = serde_json::to_vec(&client::plan_request_json(&r)).unwrap();
        tasks.push(tokio::task::spawn_blocking(move || {
            client::http_request(
                &addr,
                "POST",
                "/v1/plan",
                &[("content-type", "application/json")],
                &body,
            )
            .unwrap()
        }));
    }
    let mut saw_429 = false;
    for t in tasks {
        let (status, headers, _) = t.await.unwrap();
        assert!(status == 200 || status == 429, "{status}");
        if status == 429 {
            saw_429 = true;
            assert!(headers.iter().any(|(k, _)| k == "retry-after"));
        }
    }
    assert!(saw_429);
    assert!(busy.await.unwrap().is_ok());
    server.stop().await;
}

/// A 1920×1440 request that keeps a worker busy for tens of ms.
fn big_request() -> proto::PlanRequest {
    let camera = Camera {
        width: 1920,
        height: 1440,
        fx: 1575.0,
        fy: 1575.0,
        cx: 959.5,
        cy: 719.5,
        ..Camera::kinect()
    };
    let v = tabletop_view(
        Shape::builtin("bottle").unwrap(),
        0.0,
        0.7,
        0.5,
        0.0,
        &camera,
    );
    client::plan_request(
        "ur5",
        &v.cloud,
        Encoding::Quantized,
        Codec::Zstd,
        None,
        Some(&v.world_from_sensor),
        "big",
    )
    .unwrap()
}

/// Sends `big` and returns once a worker is planning it.
async fn occupy_worker(
    server: &Server,
    big: &proto::PlanRequest,
) -> tokio::task::JoinHandle<Result<tonic::Response<proto::PlanResponse>, tonic::Status>> {
    let mut c = server.grpc().await;
    let b = big.clone();
    let busy = tokio::spawn(async move { c.plan(b).await });
    while metric(server, "graspd_requests_running").await < 1.0 {
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    busy
}

/// The tests that open connections by the thousand (idle, slowloris, a
/// flood of new ones) and the one that counts a server's connections run
/// one at a time: side by side in one process, a flood's thousands of
/// loopback connections made the cap test's refused connection wait past
/// 10 s and the flood test's descriptor count miss, now and then.
static CONNECTION_FLOODS: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

async fn metric(server: &Server, name: &str) -> f64 {
    let (_, _, body) = server.http("GET", "/metrics", vec![], vec![]).await;
    let text = String::from_utf8(body).unwrap();
    text.lines()
        .find(|l| l.starts_with(name))
        .and_then(|l| l.rsplit(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_deadline_that_expires_in_the_queue_is_dropped_unplanned() {
    let mut config = ServiceConfig::default();
    config.pool.workers = 1;
    let server = Server::start(config).await;
    let big = big_request();
    let small = posed("can", Encoding::Quantized, Codec::Zstd, "small");
    for transport in ["http", "grpc"] {
        let busy = occupy_worker(&server, &big).await;
        let expired_before = metric(&server, "graspd_jobs_total{end=\"expired\"}").await;
        if transport == "http" {
            let (status, _, body) = server
                .post_json(
                    &small,
                    vec![(graspd::service::http::TIMEOUT_HEADER, "5".into())],
                )
                .await;
            assert_eq!(status, 504, "{body}");
            assert!(
                body["error"]["message"]
                    .as_str()
                    .unwrap()
                    .contains("deadline exceeded"),
                "{body}"
            );
        } else {
            let mut c = server.grpc().await;
            let mut r = tonic::Request::new(small.clone());
            r.set_timeout(Duration::from_millis(5));
            let e = c.plan(r).await.unwrap_err();
            // The server's DEADLINE_EXCEEDED, or tonic's own client timer firing first.
            assert!(
                matches!(
                    e.code(),
                    tonic::Code::DeadlineExceeded | tonic::Code::Cancelled
                ),
                "{e:?}"
            );
        }
        assert_eq!(busy.await.unwrap().unwrap().into_inner().request_id, "big");
        // The worker reached the small job after its deadline: dropped, not planned.
        let mut expired = metric(&server, "graspd_jobs_total{end=\"expired\"}").await;
        for _ in 0..100 {
            if expired > expired_before {
                break;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
            expired = metric(&server, "graspd_jobs_total{end=\"expired\"}").await;
        }
        assert_eq!(
            expired,
            expired_before + 1.0,
            "{transport}: the expired job was dropped unplanned"
        );
    }
    // An HTTP deadline of 0 ms is a 504 at once; with time, the same request is answered.
    let (status, _, _) = server
        .post_json(
            &small,
            vec![(graspd::service::http::TIMEOUT_HEADER, "0".into())],
        )
        .await;
    assert_eq!(status, 504);
    let mut c = server.grpc().await;
    assert!(c.plan(small.clone()).await.is_ok());
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_goes_away_frees_its_slot() {
    let mut config = ServiceConfig::default();
    config.pool.workers = 1;
    config.pool.per_robot_limit = 2;
    let server = Server::start(config).await;
    let big = big_request();
    let busy = occupy_worker(&server, &big).await;
    // The robot's second slot: a caller that gives up while it waits.
    let mut c = server.grpc().await;
    let small = posed("can", Encoding::Quantized, Codec::Zstd, "gone");
    let gone = tokio::spawn(async move { c.plan(small).await });
    while metric(&server, "graspd_requests_waiting").await < 1.0 {
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    gone.abort();
    // While both slots are held a third request from the robot is refused...
    let mut c = server.grpc().await;
    let e = c
        .plan(posed("can", Encoding::Quantized, Codec::Zstd, "third"))
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::ResourceExhausted);
    // ...and once the worker passes the abandoned job, its slot is free again, unplanned.
    assert!(busy.await.unwrap().is_ok());
    let mut abandoned = 0.0;
    for _ in 0..200 {
        abandoned = metric(&server, "graspd_jobs_total{end=\"abandoned\"}").await;
        if abandoned >= 1.0 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    assert_eq!(abandoned, 1.0, "the abandoned job was dropped, not planned");
    let r = c
        .plan(posed("can", Encoding::Quantized, Codec::Zstd, "after"))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(r.request_id, "after");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_planner_panic_answers_internal_and_the_service_keeps_serving() {
    let mut config = ServiceConfig::default();
    config.pool.workers = 1;
    config.fault_injection_panic_request_id = Some("boom".into());
    let server = Server::start(config).await;
    let mut c = server.grpc().await;
    let e = c
        .plan(posed("can", Encoding::Quantized, Codec::Zstd, "boom"))
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::Internal);
    let (status, _, _) = server
        .post_json(
            &posed("can", Encoding::Quantized, Codec::Zstd, "boom"),
            vec![],
        )
        .await;
    assert_eq!(status, 500);
    // The only worker survived: later requests are planned.
    for k in 0..3 {
        let r = c
            .plan(posed(
                "can",
                Encoding::Quantized,
                Codec::Zstd,
                &format!("ok{k}"),
            ))
            .await
            .unwrap()
            .into_inner();
        assert_eq!(r.request_id, format!("ok{k}"));
    }
    assert_eq!(metric(&server, "graspd_workers").await, 1.0);
    assert_eq!(
        metric(&server, "graspd_jobs_total{end=\"panicked\"}").await,
        2.0
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_robots_and_shutdown() {
    let server = Server::start(small_config()).await;
    for path in ["/healthz", "/readyz"] {
        assert_eq!(
            server.http("GET", path, vec![], vec![]).await.0,
            200,
            "{path}"
        );
    }
    let (status, _, body) = server.http("GET", "/v1/robots", vec![], vec![]).await;
    assert_eq!(status, 200);
    let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(v["robots"][0]["id"], "ur5");
    assert_eq!(v["robots"][0]["joints"].as_array().unwrap().len(), 6);
    let mut c = server.grpc().await;
    let list = c
        .list_robots(proto::ListRobotsRequest {})
        .await
        .unwrap()
        .into_inner();
    assert_eq!(list.robots.len(), 1);
    let e = c
        .get_robot(proto::GetRobotRequest { id: "nope".into() })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::NotFound);
    // gRPC health.
    let channel = tonic::transport::Channel::from_shared(format!("http://{}", server.addr))
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    let h = health
        .check(tonic_health::pb::HealthCheckRequest {
            service: "grasp.v1.GraspPlanner".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        h.status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );
    // gRPC reflection lists the planner, so grpcurl needs no .proto.
    use tonic_reflection::pb::v1::{
        server_reflection_client::ServerReflectionClient,
        server_reflection_request::MessageRequest, server_reflection_response::MessageResponse,
        ServerReflectionRequest,
    };
    let channel = tonic::transport::Channel::from_shared(format!("http://{}", server.addr))
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut reflection = ServerReflectionClient::new(channel);
    let ask = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut answers = reflection
        .server_reflection_info(tokio_stream::iter(vec![ask]))
        .await
        .unwrap()
        .into_inner();
    let answer = answers.message().await.unwrap().unwrap();
    let Some(MessageResponse::ListServicesResponse(list)) = answer.message_response else {
        panic!("{answer:?}")
    };
    let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
    assert!(
        names.iter().any(|n| n == "grasp.v1.GraspPlanner"),
        "{names:?}"
    );
    assert!(
        names.iter().any(|n| n == "grpc.health.v1.Health"),
        "{names:?}"
    );
    // A request in flight when shutdown starts still gets its answer.
    let req = posed("bottle", Encoding::Float32, Codec::None, "last");
    let inflight = tokio::spawn(async move { c.plan(req).await });
    tokio::time::sleep(Duration::from_millis(2)).await;
    let addr = server.addr;
    server.stop().await;
    let r = inflight.await.unwrap();
    assert!(r.is_ok(), "in-flight request answered during drain: {r:?}");
    assert!(
        std::net::TcpStream::connect(addr).is_err(),
        "listener closed after run() returned"
    );
}

/// A robot that keeps exactly `per_robot_limit` requests going is never
/// refused: each worker frees the slot before its answer reaches the
/// caller, so a caller's next request always finds its previous one gone.
/// One caller more, and some requests are refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_at_exactly_its_limit_is_never_refused() {
    const LIMIT: usize = 3;
    let mut config = ServiceConfig::default();
    config.pool.workers = 2;
    config.pool.queue_capacity = 64;
    config.pool.per_robot_limit = LIMIT;
    let server = Server::start(config).await;
    let load = |callers: usize| {
        let spec = graspd::load::LoadSpec {
            addr: server.addr.to_string(),
            robots: vec!["ur5".into()],
            encoding: Encoding::Quantized,
            codec: Codec::Zstd,
            http: false,
            rate: None,
            rates: None,
            concurrency: callers,
            duration: Duration::from_millis(1500),
            security: Default::default(),
        };
        tokio::task::spawn_blocking(move || graspd::load::run(&spec).unwrap())
    };
    let at_limit = load(LIMIT).await.unwrap();
    assert!(at_limit.ok > 20, "{at_limit:?}");
    assert!(
        at_limit.errors.is_empty(),
        "{LIMIT} callers against a limit of {LIMIT} were refused: {:?}",
        at_limit.errors
    );
    let over = load(LIMIT + 1).await.unwrap();
    // Only that some were answered: how many depends on the machine's
    // speed (a loaded CI machine answered 4 in the 1.5 s), and the claim
    // here is the refusals.
    assert!(over.ok > 0, "{over:?}");
    // Every answer carried its own request's id and robot.
    assert_eq!(at_limit.mismatched + over.mismatched, 0);
    let refused: u64 = over
        .errors
        .iter()
        .filter(|(code, _)| code.to_ascii_lowercase().contains("exhausted"))
        .map(|(_, n)| n)
        .sum();
    assert!(
        refused > 0,
        "{} callers were never refused: {over:?}",
        LIMIT + 1
    );
    server.stop().await;
}

/// Whether the server has closed `s`: a read within `wait` returns end of
/// stream or a reset (not a timeout, which means it is still open).
fn closed_by_server(s: &std::net::TcpStream, wait: Duration) -> bool {
    use std::io::Read;
    s.set_read_timeout(Some(wait)).unwrap();
    let mut buf = [0u8; 1024];
    let mut r = s;
    loop {
        match r.read(&mut buf) {
            Ok(0) => return true,
            Ok(_) => continue, // an answer (408, 431) before the close
            Err(e) => {
                return !matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                )
            }
        }
    }
}

/// The first answer the server writes on `s` (what one read within 5 s
/// returns), and whether it then closes `s`.
fn answer_then_closed(s: &std::net::TcpStream) -> (String, bool) {
    use std::io::Read;
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut buf = vec![0u8; 4096];
    let mut r = s;
    let n = r.read(&mut buf).unwrap_or(0);
    let answer = String::from_utf8_lossy(&buf[..n]).to_string();
    (answer, closed_by_server(s, Duration::from_secs(2)))
}

/// The robot's side meanwhile: `n` plans over HTTP, each answered 200;
/// their latencies [ms], sorted.
async fn robot_plans(server: &Server, n: usize) -> Vec<f64> {
    let req = posed("bottle", Encoding::Quantized, Codec::Zstd, "robot");
    let mut ms = Vec::with_capacity(n);
    for _ in 0..n {
        let t = std::time::Instant::now();
        let (status, _, body) = server.post_json(&req, vec![]).await;
        assert_eq!(status, 200, "{body}");
        assert_eq!(body["outcome"], "grasp");
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    ms.sort_by(f64::total_cmp);
    ms
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_and_slow_header_connections_are_closed_while_a_robot_is_answered() {
    let _alone = CONNECTION_FLOODS.lock().await;
    let mut config = small_config();
    config.connections.header_timeout_s = 1.0;
    let server = Server::start(config).await;
    let addr = server.addr;
    // 1000 connections that send nothing, 50 that send a request line and
    // then a header byte every 200 ms (slowloris).
    let hostile = tokio::task::spawn_blocking(move || {
        use std::io::Write;
        let idle: Vec<_> = (0..1000)
            .map(|_| std::net::TcpStream::connect(addr).unwrap())
            .collect();
        let mut slow: Vec<_> = (0..50)
            .map(|_| {
                let mut s = std::net::TcpStream::connect(addr).unwrap();
                s.write_all(b"GET /readyz HTTP/1.1\r\nHost: graspd\r\nX-Slow: ")
                    .unwrap();
                s
            })
            .collect();
        let start = std::time::Instant::now();
        while start.elapsed() < Duration::from_millis(2500) {
            for s in &mut slow {
                let _ = s.write_all(b"a");
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        (idle, slow)
    });
    let ms = robot_plans(&server, 20).await;
    eprintln!(
        "robot beside 1000 idle + 50 slowloris connections: median {:.1} ms, max {:.1} ms",
        ms[ms.len() / 2],
        ms[ms.len() - 1]
    );
    let (idle, slow) = hostile.await.unwrap();
    // 2.5 s on, past the 1 s header timeout: every one of them is closed.
    let closed = tokio::task::spawn_blocking(move || {
        let i = idle
            .iter()
            .filter(|s| closed_by_server(s, Duration::from_secs(2)))
            .count();
        let s = slow
            .iter()
            .filter(|s| closed_by_server(s, Duration::from_secs(2)))
            .count();
        (i, s)
    })
    .await
    .unwrap();
    assert_eq!(closed, (1000, 50));
    robot_plans(&server, 3).await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connections_past_the_cap_are_closed_on_accept() {
    let _alone = CONNECTION_FLOODS.lock().await;
    let mut config = small_config();
    config.connections.max_connections = 8;
    config.connections.header_timeout_s = 30.0;
    let server = Server::start(config).await;
    let addr = server.addr;
    let (held, extra_closed) = tokio::task::spawn_blocking(move || {
        use std::io::Write;
        // Eight connections, each half way through a request, hold the cap.
        let held: Vec<_> = (0..8)
            .map(|_| {
                let mut s = std::net::TcpStream::connect(addr).unwrap();
                s.write_all(b"GET /readyz HTTP/1.1\r\n").unwrap();
                s
            })
            .collect();
        std::thread::sleep(Duration::from_millis(200));
        let mut extra = std::net::TcpStream::connect(addr).unwrap();
        let _ = extra.write_all(b"GET /readyz HTTP/1.1\r\nHost: graspd\r\n\r\n");
        // The server accepts in order and refuses at accept. A 2 s wait
        // failed once with CI running beside fuzzing and benchmarks: 10 s.
        let extra_closed = closed_by_server(&extra, Duration::from_secs(10));
        // Server::start's /readyz probe holds a connection until its task
        // ends; on a loaded machine it may still hold one when the eight
        // arrive, and then the eighth is the one refused (a fresh-clone CI
        // saw this once). Either way one of the nine is closed; with no cap,
        // none would be (the eight wait out a 30 s header timeout, the ninth
        // is answered and kept alive).
        let held_closed = if extra_closed {
            0
        } else {
            held.iter()
                .filter(|s| closed_by_server(s, Duration::from_millis(200)))
                .count()
        };
        (held, (extra_closed, held_closed))
    })
    .await
    .unwrap();
    let (extra_closed, held_closed) = extra_closed;
    assert!(
        extra_closed || held_closed == 1,
        "a ninth connection is closed at the cap of 8 (the ninth closed: {extra_closed}, of the eight: {held_closed})"
    );
    drop(held);
    tokio::time::sleep(Duration::from_millis(200)).await;
    // With the eight gone, robots are served again.
    robot_plans(&server, 2).await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversized_headers_are_refused_and_the_connection_closed() {
    let server = Server::start(small_config()).await;
    let addr = server.addr;
    let (head, closed) = tokio::task::spawn_blocking(move || {
        use std::io::Write;
        let mut s = std::net::TcpStream::connect(addr).unwrap();
        let big = "a".repeat(64 << 10);
        let _ = s.write_all(
            format!("GET /readyz HTTP/1.1\r\nHost: graspd\r\nX-Big: {big}\r\n\r\n").as_bytes(),
        );
        answer_then_closed(&s)
    })
    .await
    .unwrap();
    assert!(head.starts_with("HTTP/1.1 431"), "{head:?}");
    assert!(closed);
    robot_plans(&server, 1).await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_body_that_stops_half_way_is_refused_after_the_body_timeout() {
    let mut config = small_config();
    config.connections.body_timeout_s = 1.0;
    let server = Server::start(config).await;
    let addr = server.addr;
    // Ten clients declare 100 kB and send 1 kB of it.
    let stalled = tokio::task::spawn_blocking(move || {
        use std::io::Write;
        let streams: Vec<_> = (0..10)
            .map(|_| {
                let mut s = std::net::TcpStream::connect(addr).unwrap();
                s.write_all(
                    b"POST /v1/plan HTTP/1.1\r\nHost: graspd\r\ncontent-type: application/json\r\ncontent-length: 100000\r\n\r\n",
                )
                .unwrap();
                s.write_all(&[b' '; 1000]).unwrap();
                s
            })
            .collect();
        streams.iter().map(answer_then_closed).collect::<Vec<_>>()
    });
    robot_plans(&server, 10).await;
    for (answer, closed) in stalled.await.unwrap() {
        assert!(answer.starts_with("HTTP/1.1 408"), "{answer:?}");
        assert!(
            answer.contains("connections.body_timeout_s = 1 s"),
            "{answer:?}"
        );
        assert!(closed);
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rapid_reset_streams_admit_nothing_and_a_robot_is_answered() {
    let server = Server::start(small_config()).await;
    let addr = server.addr;
    // An HTTP/2 client that opens Plan calls and cancels each at once
    // (CVE-2023-44487), 2000 times or until the server closes on it.
    let attacker = tokio::spawn(async move {
        let tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
        let (mut client, conn) = h2::client::handshake(tcp).await.unwrap();
        let conn = tokio::spawn(conn);
        let mut sent = 0;
        for _ in 0..2000 {
            client = match client.clone().ready().await {
                Ok(c) => c,
                Err(_) => break,
            };
            let req = http::Request::post(format!("http://{addr}/grasp.v1.GraspPlanner/Plan"))
                .header("content-type", "application/grpc")
                .header("te", "trailers")
                .body(())
                .unwrap();
            let Ok((_, mut stream)) = client.send_request(req, false) else {
                break;
            };
            stream.send_reset(h2::Reason::CANCEL);
            sent += 1;
        }
        drop(client);
        let closed_by_server = conn.await.map(|r| r.is_err()).unwrap_or(true);
        (sent, closed_by_server)
    });
    let ms = robot_plans(&server, 10).await;
    let (sent, closed) = attacker.await.unwrap();
    eprintln!(
        "rapid reset: {sent} streams opened and cancelled (closed by the server: {closed}); robot median {:.1} ms",
        ms[ms.len() / 2]
    );
    assert!(sent > 0);
    // Streams cancelled before their message admit no job: the pool is idle
    // (a gauge missing from /metrics reads NaN and fails too).
    assert_eq!(metric(&server, "graspd_requests_waiting").await, 0.0);
    assert_eq!(metric(&server, "graspd_requests_running").await, 0.0);
    robot_plans(&server, 2).await;
    server.stop().await;
}

/// HTTP/2 clients that never read their answers (flow-control window 0):
/// each holds at most `max_streams_per_connection` streams whose answers
/// wait in the server, and a well-behaved robot is answered meanwhile.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clients_that_never_read_hold_only_their_own_streams() {
    let mut config = small_config();
    config.connections.max_streams_per_connection = 16;
    let server = Server::start(config).await;
    let addr = server.addr;
    let mut held = Vec::new();
    for _ in 0..8 {
        let tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
        let (client, conn) = h2::client::Builder::new()
            .initial_window_size(0)
            .handshake::<_, axum::body::Bytes>(tcp)
            .await
            .unwrap();
        tokio::spawn(conn);
        // 20 asked for, 16 allowed at once by the server's SETTINGS: the
        // client keeps the last 4 queued for a slot that never frees.
        let mut responses = Vec::new();
        for _ in 0..20 {
            let mut c = client.clone().ready().await.unwrap();
            let req = http::Request::get(format!("http://{addr}/v1/robots"))
                .body(())
                .unwrap();
            responses.push(c.send_request(req, true).unwrap().0);
        }
        // Headers arrive (they are not flow-controlled); a body cannot.
        // Streams past the cap are refused (REFUSED_STREAM: sent before
        // the client had the server's SETTINGS) or wait in the client.
        let mut answered = Vec::new();
        for r in responses {
            match tokio::time::timeout(Duration::from_millis(300), r).await {
                Ok(Ok(r)) => answered.push(r),
                Ok(Err(e)) => assert_eq!(e.reason(), Some(h2::Reason::REFUSED_STREAM), "{e}"),
                Err(_) => {}
            }
        }
        assert!(!answered.is_empty(), "the server answers the headers");
        assert!(answered.iter().all(|r| r.status() == 200));
        let body = answered.pop().unwrap().into_body();
        let mut body = body;
        let got = tokio::time::timeout(Duration::from_millis(300), body.data()).await;
        assert!(got.is_err(), "no body byte through a zero window");
        let open = answered.len() + 1;
        held.push((client, answered, body, open));
    }
    let opened: usize = held.iter().map(|h| h.3).sum();
    let ms = robot_plans(&server, 10).await;
    eprintln!(
        "never-reading clients: {opened} streams held on 8 connections; robot median {:.1} ms, max {:.1} ms",
        ms[ms.len() / 2],
        ms[ms.len() - 1]
    );
    // The stream cap held: 16 of the 20 streams were opened on each
    // connection, the rest refused or waiting in the client.
    for (_, _, _, open) in &held {
        assert_eq!(*open, 16, "streams answered on one connection");
    }
    drop(held);
    robot_plans(&server, 2).await;
    server.stop().await;
}

/// The properties an answer may carry under `schema`, following `$ref`,
/// `allOf` and `oneOf` (the shapes utoipa derives from serde's flatten and
/// internally tagged enums).
fn schema_properties(doc: &serde_json::Value, schema: &serde_json::Value, out: &mut Vec<String>) {
    if let Some(r) = schema["$ref"].as_str() {
        let name = r.trim_start_matches("#/components/schemas/");
        return schema_properties(doc, &doc["components"]["schemas"][name], out);
    }
    for key in ["allOf", "oneOf"] {
        for s in schema[key].as_array().into_iter().flatten() {
            schema_properties(doc, s, out);
        }
    }
    if let Some(p) = schema["properties"].as_object() {
        out.extend(p.keys().cloned());
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_openapi_document_is_served_and_describes_the_answers() {
    use graspd::service::error::ServiceError;
    let server = Server::start(small_config()).await;
    let (status, headers, body) = server.http("GET", "/openapi.json", vec![], vec![]).await;
    assert_eq!(status, 200);
    assert!(headers
        .iter()
        .any(|(k, v)| k == "content-type" && v == "application/json"));
    assert_eq!(
        std::str::from_utf8(&body).unwrap(),
        service::openapi::json(),
        "/openapi.json is what `graspd openapi` prints"
    );
    let doc: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(doc["openapi"], "3.1.0");
    let plan = &doc["paths"]["/v1/plan"]["post"];
    // Every error the service answers with has its status documented, with
    // the error body.
    let errors = [
        ServiceError::invalid("f", "p"),
        ServiceError::UnknownRobot("r".into()),
        ServiceError::Overloaded {
            what: "w".into(),
            retry_after_s: 1,
        },
        ServiceError::DeadlineExceeded { stage: "s" },
        ServiceError::TooLarge { bytes: 2, limit: 1 },
        ServiceError::BodyTimeout { after_s: 1.0 },
        ServiceError::Unauthenticated("u".into()),
        ServiceError::PermissionDenied("p".into()),
        ServiceError::Unavailable,
        ServiceError::Internal("i".into()),
    ];
    for e in &errors {
        let status = e.codes().1.as_u16().to_string();
        let schema = &plan["responses"][&status]["content"]["application/json"]["schema"]["$ref"];
        assert_eq!(
            schema, "#/components/schemas/ErrorBody",
            "{e:?}: status {status} is not documented with ErrorBody"
        );
        if e.retry_after_s().is_some() {
            assert!(
                plan["responses"][&status]["headers"]["retry-after"].is_object(),
                "{status}: retry-after"
            );
        }
    }
    // A real grasp's keys are the documented ones, and every required one is there.
    let (status, _, answer) = server
        .post_json(
            &posed("bottle", Encoding::Quantized, Codec::Zstd, "doc"),
            vec![],
        )
        .await;
    assert_eq!(status, 200);
    assert_eq!(answer["outcome"], "grasp");
    let mut documented = Vec::new();
    schema_properties(
        &doc,
        &plan["responses"]["200"]["content"]["application/json"]["schema"],
        &mut documented,
    );
    for key in answer.as_object().unwrap().keys() {
        assert!(
            documented.contains(key),
            "answer key {key} is not in the document"
        );
    }
    for part in ["Plan", "PlanReply"] {
        let schema = &doc["components"]["schemas"][part]["allOf"][1];
        for key in schema["required"].as_array().unwrap() {
            assert!(
                answer.get(key.as_str().unwrap()).is_some(),
                "{part}: {key} missing"
            );
        }
    }
    let mut grasp = Vec::new();
    schema_properties(&doc, &doc["components"]["schemas"]["Grasp"], &mut grasp);
    for key in answer["grasp"].as_object().unwrap().keys() {
        assert!(
            grasp.contains(key),
            "grasp key {key} is not in the document"
        );
    }
    // An error's body is the documented ErrorBody, nothing more.
    let (status, _, body) = server
        .http(
            "POST",
            "/v1/plan",
            vec![("content-type", "application/json".into())],
            b"{}".to_vec(),
        )
        .await;
    let e: graspd::service::http::ErrorBody = serde_json::from_slice(&body).unwrap();
    assert_eq!(e.error.status, status);
    assert_eq!(status, 400, "{}", e.error.message);
    assert!(
        e.error.message.starts_with("robot_id"),
        "{}",
        e.error.message
    );
    server.stop().await;
}

/// gRPC calls whose message stops half way (the frame header promises more
/// than is sent, the stream left open): each is answered DEADLINE_EXCEEDED
/// after `connections.body_timeout_s`, none takes a worker, and a robot is
/// answered meanwhile.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn grpc_messages_that_stop_half_way_end_after_the_body_timeout() {
    let mut config = small_config();
    config.connections.body_timeout_s = 0.5;
    let server = Server::start(config).await;
    let addr = server.addr;
    let tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
    let (client, conn) = h2::client::handshake(tcp).await.unwrap();
    tokio::spawn(conn);
    use prost::Message;
    let message = proto::PlanRequest::encode_to_vec(&posed(
        "bottle",
        Encoding::Quantized,
        Codec::Zstd,
        "half",
    ));
    let started = std::time::Instant::now();
    let mut calls = Vec::new();
    for _ in 0..4 {
        let mut c = client.clone().ready().await.unwrap();
        let req = http::Request::post(format!("http://{addr}/grasp.v1.GraspPlanner/Plan"))
            .header("content-type", "application/grpc")
            .header("te", "trailers")
            .body(())
            .unwrap();
        let (response, mut stream) = c.send_request(req, false).unwrap();
        let mut frame = vec![0u8];
        frame.extend_from_slice(&(message.len() as u32).to_be_bytes());
        frame.extend_from_slice(&message[..message.len() / 2]);
        stream.send_data(frame.into(), false).unwrap();
        calls.push((response, stream));
    }
    let ms = robot_plans(&server, 10).await;
    for (response, _stream) in calls {
        let response = tokio::time::timeout(Duration::from_secs(5), response)
            .await
            .expect("a half-sent call is answered")
            .unwrap();
        let waited = started.elapsed();
        let (head, mut body) = response.into_parts();
        // grpc-status in the headers (trailers-only answer) or the trailers.
        let status = match head.headers.get("grpc-status") {
            Some(s) => s.to_str().unwrap().to_string(),
            None => {
                while body.data().await.is_some() {}
                let trailers = body.trailers().await.unwrap().unwrap();
                trailers["grpc-status"].to_str().unwrap().to_string()
            }
        };
        assert_eq!(status, (tonic::Code::DeadlineExceeded as i32).to_string());
        assert!(
            waited >= Duration::from_millis(500),
            "answered after {waited:?}"
        );
    }
    eprintln!(
        "half-sent gRPC messages: 4 answered DEADLINE_EXCEEDED after the 0.5 s body timeout; robot median {:.1} ms",
        ms[ms.len() / 2]
    );
    assert_eq!(metric(&server, "graspd_requests_running").await, 0.0);
    assert_eq!(metric(&server, "graspd_requests_waiting").await, 0.0);
    server.stop().await;
}

/// Open descriptors of this process (Linux), or `None`.
fn open_fds() -> Option<usize> {
    std::fs::read_dir("/proc/self/fd").ok().map(|d| d.count())
}

/// A flood of new connections — four threads connecting and hanging up as
/// fast as they can, some after half a request — while a robot plans: the
/// robot is answered, and afterwards the server holds no more descriptors
/// than before.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flood_of_new_connections_leaves_a_robot_answered_and_no_descriptors() {
    let _alone = CONNECTION_FLOODS.lock().await;
    let server = Server::start(small_config()).await;
    let addr = server.addr;
    robot_plans(&server, 2).await;
    let before = open_fds();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flood: Vec<_> = (0..4)
        .map(|k| {
            let stop = std::sync::Arc::clone(&stop);
            std::thread::spawn(move || {
                use std::io::Write;
                let mut n = 0usize;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    if let Ok(mut s) = std::net::TcpStream::connect(addr) {
                        if (n + k) % 3 == 0 {
                            let _ = s.write_all(b"POST /v1/plan HTTP/1.1\r\nHost: g");
                        }
                        n += 1;
                    }
                }
                n
            })
        })
        .collect();
    let ms = robot_plans(&server, 20).await;
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let opened: usize = flood.into_iter().map(|t| t.join().unwrap()).sum();
    eprintln!(
        "robot beside a flood of {opened} new connections: median {:.1} ms, max {:.1} ms",
        ms[ms.len() / 2],
        ms[ms.len() - 1]
    );
    assert!(opened > 100, "the flood ran ({opened} connections)");
    // The server lets go of every flooded connection.
    let mut after = open_fds();
    for _ in 0..50 {
        if after <= before.map(|b| b + 4) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
        after = open_fds();
    }
    if let (Some(b), Some(a)) = (before, after) {
        assert!(a <= b + 4, "descriptors {b} before the flood, {a} after");
    }
    robot_plans(&server, 2).await;
    server.stop().await;
}
