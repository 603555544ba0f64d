//! Service benchmarks: wire decoding of a 640×480 view in each encoding, and
//! end-to-end `Plan` latency over loopback gRPC against a real server.
//! Run: `cargo bench --bench service`. Bytes on the wire are printed first.

use divan::{black_box, Bencher};
use graspd::cloud::wire::{self, Codec, Limits};
use graspd::service::client::{self, Encoding};
use graspd::service::core::PlanRequest;
use graspd::service::proto::{self, grasp_planner_client::GraspPlannerClient};
use graspd::service::{self, ServiceConfig};
use graspd::sim::{tabletop_view, Camera, Shape};

fn main() {
    for (name, enc, codec) in CASES {
        let req = request(*enc, *codec);
        eprintln!(
            "{name}: {} bytes of cloud on the wire",
            client::body_bytes(&req)
        );
    }
    divan::main();
}

const CASES: &[(&str, Encoding, Codec)] = &[
    ("float32", Encoding::Float32, Codec::None),
    ("float32_zstd", Encoding::Float32, Codec::Zstd),
    ("quantized_zstd", Encoding::Quantized, Codec::Zstd),
    ("quantized_lz4", Encoding::Quantized, Codec::Lz4),
    ("depth16_zstd", Encoding::Depth, Codec::Zstd),
    ("depth16_lz4", Encoding::Depth, Codec::Lz4),
];

const NAMES: &[&str] = &[
    "float32",
    "float32_zstd",
    "quantized_zstd",
    "quantized_lz4",
    "depth16_zstd",
    "depth16_lz4",
];

fn case(name: &str) -> (Encoding, Codec) {
    let (_, e, c) = CASES.iter().find(|c| c.0 == name).expect("a known case");
    (*e, *c)
}

/// A 640×480 Kinect-class view of a bottle on a table, with its true pose.
fn request(encoding: Encoding, codec: Codec) -> proto::PlanRequest {
    let v = tabletop_view(
        Shape::builtin("bottle").unwrap(),
        0.3,
        0.7,
        0.5,
        0.0,
        &Camera::kinect(),
    );
    client::plan_request(
        "ur5",
        &v.cloud,
        encoding,
        codec,
        None,
        Some(&v.world_from_sensor),
        "bench",
    )
    .unwrap()
}

#[divan::bench(args = NAMES)]
fn decode(bencher: Bencher, name: &str) {
    let (e, c) = case(name);
    let req = PlanRequest::try_from(request(e, c)).unwrap();
    let limits = Limits::default();
    bencher.bench(|| {
        black_box(&req.cloud)
            .decode(&limits)
            .map(|c| c.points.len())
    });
}

#[divan::bench(args = NAMES, sample_count = 60)]
fn plan_over_grpc(bencher: Bencher, name: &str) {
    let (e, c) = case(name);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let (addr, stop) = rt.block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let mut config = ServiceConfig::default();
        config.pool.workers = 1;
        tokio::spawn(service::run(listener, config, async move {
            let _ = rx.await;
        }));
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        (addr, tx)
    });
    let mut grpc = rt.block_on(async {
        GraspPlannerClient::connect(format!("http://{addr}"))
            .await
            .unwrap()
            .max_encoding_message_size(64 << 20)
    });
    let req = request(e, c);
    bencher.bench_local(|| rt.block_on(grpc.plan(req.clone())).unwrap());
    let _ = stop.send(());
}

/// The decompression alone, for the 640×480 16-bit depth image.
#[divan::bench]
fn decompress_zstd_depth(bencher: Bencher) {
    let req = request(Encoding::Depth, Codec::Zstd);
    let Some(proto::plan_request::Cloud::Depth(d)) = req.cloud else {
        unreachable!()
    };
    bencher.bench(|| {
        wire::decompress(black_box(&d.data), Codec::Zstd, 640 * 480 * 2, "depth.data")
            .map(|b| b.len())
    });
}
