//! Quick loopback latency probe: `cargo run --release --example latency`.
use graspd::cloud::wire::Codec;
use graspd::service::client::{self, Encoding};
use graspd::service::proto::grasp_planner_client::GraspPlannerClient;
use graspd::service::{self, ServiceConfig};
use graspd::sim::{tabletop_view, Camera, Shape};

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let mut config = ServiceConfig::default();
    config.pool.workers = 1;
    tokio::spawn(service::run(listener, config, std::future::pending()));
    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    let v = tabletop_view(
        Shape::builtin("bottle").unwrap(),
        0.3,
        0.7,
        0.5,
        0.0,
        &Camera::kinect(),
    );
    let req = client::plan_request(
        "ur5",
        &v.cloud,
        Encoding::Depth,
        Codec::Zstd,
        None,
        Some(&v.world_from_sensor),
        "x",
    )
    .unwrap();
    let ch = tonic::transport::Endpoint::from_shared(format!("http://{addr}"))
        .unwrap()
        .tcp_nodelay(true)
        .connect()
        .await
        .unwrap();
    let mut c = GraspPlannerClient::new(ch);
    for _ in 0..3 {
        let t = std::time::Instant::now();
        c.list_robots(graspd::service::proto::ListRobotsRequest {})
            .await
            .unwrap();
        println!("list_robots {:.3} ms", t.elapsed().as_secs_f64() * 1e3);
    }
    for _ in 0..5 {
        let t = std::time::Instant::now();
        let r = c.plan(req.clone()).await.unwrap().into_inner();
        let tm = r.timings.unwrap();
        println!(
            "client {:.2} ms, server total {:.2} (queue {:.3}, decode {:.2}, plan {:.2})",
            t.elapsed().as_secs_f64() * 1e3,
            tm.total_ms,
            tm.queue_ms,
            tm.decode_ms,
            tm.plan_ms
        );
    }
}
