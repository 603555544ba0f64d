//! Seed inputs for the `plan_request` and `plan_request_json` fuzz targets:
//! real plan requests — a bottle on a table seen by an 80 × 60 camera — in
//! every cloud encoding (PointCloud2 float32, quantized, 16-bit depth) and
//! codec (none, zstd, LZ4 frame), posed by `world_from_sensor` or by UR5
//! joint angles. `cargo run --example fuzz_seeds -- DIR` writes
//! `DIR/plan_request/*.pb` and `DIR/plan_request_json/*.json` (fuzz/run.sh
//! does, before each run).
use graspd::cloud::wire::Codec;
use graspd::robot::RobotProfile;
use graspd::service::client::{plan_request, plan_request_json, Encoding};
use graspd::sim::{tabletop_view, Camera, Shape};
use prost::Message;

fn main() {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).expect("usage: fuzz_seeds DIR"));
    let view = tabletop_view(
        Shape::builtin("bottle").expect("built-in"),
        0.0,
        0.7,
        30f64.to_radians(),
        0.0,
        &Camera::kinect_scaled(8),
    );
    let names: Vec<String> = RobotProfile::builtin_ur5()
        .chain
        .expect("the built-in UR5 has a chain")
        .joint_names()
        .map(String::from)
        .collect();
    let q = [0.0, -1.2, 1.4, -1.8, -1.57, 0.0];
    let (pb, json) = (dir.join("plan_request"), dir.join("plan_request_json"));
    for d in [&pb, &json] {
        std::fs::create_dir_all(d).expect("corpus directory");
    }
    let mut written = 0;
    for encoding in [Encoding::Float32, Encoding::Quantized, Encoding::Depth] {
        for codec in [Codec::None, Codec::Zstd, Codec::Lz4] {
            for posed_by_joints in [false, true] {
                let name = format!(
                    "{}_{}_{}",
                    encoding.as_str(),
                    codec.as_str(),
                    if posed_by_joints { "joints" } else { "pose" }
                );
                let joints = posed_by_joints.then_some((names.as_slice(), q.as_slice()));
                let pose = (!posed_by_joints).then_some(&view.world_from_sensor);
                let req = plan_request("ur5", &view.cloud, encoding, codec, joints, pose, &name)
                    .expect("a valid request");
                std::fs::write(pb.join(format!("{name}.pb")), req.encode_to_vec()).expect("write");
                let j = serde_json::to_vec(&plan_request_json(&req)).expect("JSON");
                std::fs::write(json.join(format!("{name}.json")), j).expect("write");
                written += 2;
            }
        }
    }
    println!("{written} seeds in {}", dir.display());
}
