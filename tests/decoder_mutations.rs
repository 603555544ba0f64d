//! Every decoder on damaged input: seeded mutations (flipped and overwritten
//! bytes, cuts, insertions, huge varints) of valid inputs — PlanRequest
//! protobufs in each encoding all the way through validation, decoding and
//! planning; the shared PCD files; a PLY; RTDE packages; URScript. Each must
//! answer `Ok` or an error, never panic; a panic names the case to replay.
//! (Seeded and quick, beside the coverage-guided targets in `fuzz/`.)

mod common;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use graspd::cloud::wire::{Codec, Limits};
use graspd::planner::geom::SplitMix64;
use graspd::planner::{self, PlannerConfig};
use graspd::robot::RobotProfile;
use graspd::service::client::{self, Encoding};
use graspd::service::core::{PlanRequest, SensorPose};
use graspd::service::proto;
use graspd::sim::{tabletop_view, Camera, Shape};
use graspd::ur::{rtde, script};
use prost::Message;

/// One damaged copy of `input`, chosen by `rng`.
fn mutate(input: &[u8], rng: &mut SplitMix64) -> Vec<u8> {
    let mut b = input.to_vec();
    let edits = 1 + rng.below(4);
    for _ in 0..edits {
        if b.is_empty() {
            b.push(rng.below(256) as u8);
            continue;
        }
        let at = rng.below(b.len());
        match rng.below(6) {
            0 => b[at] ^= 1 << rng.below(8),
            1 => b[at] = rng.below(256) as u8,
            2 => b.truncate(at),
            3 => {
                let n = 1 + rng.below(8);
                let junk: Vec<u8> = (0..n).map(|_| rng.below(256) as u8).collect();
                b.splice(at..at, junk);
            }
            // A maximal varint: lengths and counts that claim gigabytes.
            4 => b
                .splice(at..at, [0xff, 0xff, 0xff, 0xff, 0x0f])
                .for_each(drop),
            _ => {
                let end = (at + 1 + rng.below(16)).min(b.len());
                b[at..end].iter_mut().for_each(|x| *x = 0xff);
            }
        }
    }
    b
}

/// Runs `each` on `cases` mutations of `input`; a panic fails with its case number.
fn survive(what: &str, input: &[u8], cases: usize, seed: u64, mut each: impl FnMut(&[u8])) {
    let mut rng = SplitMix64::new(seed);
    for case in 0..cases {
        let m = mutate(input, &mut rng);
        if catch_unwind(AssertUnwindSafe(|| each(&m))).is_err() {
            panic!(
                "{what}: case {case} (seed {seed}) panicked on {} bytes",
                m.len()
            );
        }
    }
}

/// The service's whole request path, as far as the input gets: returns how
/// far (0 protobuf refused … 4 planned).
fn serve(bytes: &[u8], robot: &RobotProfile, limits: &Limits) -> usize {
    let Ok(msg) = proto::PlanRequest::decode(bytes) else {
        return 0;
    };
    let Ok(req) = PlanRequest::try_from(msg) else {
        return 1;
    };
    let Ok(cloud) = req.cloud.decode(limits) else {
        return 2;
    };
    let world_from_sensor = match &req.sensor {
        SensorPose::Joints { names, positions } => {
            match robot.world_from_sensor(names, positions) {
                Ok(p) => p,
                Err(_) => return 3,
            }
        }
        SensorPose::WorldFromSensor(p) => *p,
    };
    let _ = planner::plan(&cloud, &world_from_sensor, &PlannerConfig::default());
    4
}

/// Edge values for sizes and numbers.
fn edge_u32(rng: &mut SplitMix64) -> u32 {
    [0, 1, 2, 3, 7, 80, 4800, 65535, u32::MAX / 2, u32::MAX][rng.below(10)]
}
fn edge_f64(rng: &mut SplitMix64) -> f64 {
    [
        0.0,
        -1.0,
        1e-300,
        1e300,
        f64::NAN,
        f64::INFINITY,
        -0.001,
        0.001,
        525.0,
    ][rng.below(9)]
}

/// Damages a request's cloud body in place: its bytes, or one field.
fn damage_fields(r: &mut proto::PlanRequest, rng: &mut SplitMix64) {
    use proto::plan_request::Cloud;
    let choice = rng.below(4);
    match r.cloud.as_mut().unwrap() {
        Cloud::PointCloud(p) => match choice {
            0 => p.data = mutate(&p.data, rng),
            1 => {
                let v = edge_u32(rng);
                match rng.below(4) {
                    0 => p.width = v,
                    1 => p.height = v,
                    2 => p.point_step = v,
                    _ => p.row_step = v,
                }
            }
            2 => {
                let f = rng.below(p.fields.len());
                let v = edge_u32(rng);
                match rng.below(3) {
                    0 => p.fields[f].offset = v,
                    1 => p.fields[f].datatype = v,
                    _ => p.fields[f].count = v,
                }
            }
            _ => {
                p.is_bigendian = !p.is_bigendian;
                p.codec = rng.below(5) as i32;
            }
        },
        Cloud::Quantized(q) => match choice {
            0 => q.data = mutate(&q.data, rng),
            1 => q.width = edge_u32(rng),
            2 => q.scale_m = edge_f64(rng),
            _ => {
                q.origin.as_mut().unwrap().x = edge_f64(rng);
                q.codec = rng.below(5) as i32;
            }
        },
        Cloud::Depth(d) => match choice {
            0 => d.data = mutate(&d.data, rng),
            1 => {
                let v = edge_u32(rng);
                match rng.below(3) {
                    0 => d.width = v,
                    1 => d.height = v,
                    _ => d.step = v,
                }
            }
            2 => {
                let k = &mut d.camera_info.as_mut().unwrap().k;
                let i = rng.below(k.len());
                k[i] = edge_f64(rng);
            }
            _ => {
                d.encoding = ["16UC1", "32FC1", "mono16", "8UC1", ""][rng.below(5)].into();
                d.is_bigendian = !d.is_bigendian;
            }
        },
    }
    if rng.below(4) == 0 {
        if let Some(proto::plan_request::SensorPose::JointState(js)) = r.sensor_pose.as_mut() {
            let i = rng.below(js.position.len());
            js.position[i] = edge_f64(rng);
        }
    }
}

#[test]
fn plan_requests_in_every_encoding_survive_damage() {
    let robot = RobotProfile::builtin_ur5();
    let names: Vec<String> = robot
        .chain
        .as_ref()
        .unwrap()
        .joint_names()
        .map(String::from)
        .collect();
    let v = tabletop_view(
        Shape::builtin("bottle").unwrap(),
        0.3,
        0.7,
        0.5,
        0.0,
        &Camera::kinect_scaled(8),
    );
    // Small limits, so that claims of large bodies are refused, not allocated.
    let limits = Limits {
        max_points: 20_000,
        max_decompressed_bytes: 1 << 20,
    };
    let joints = [0.0, -1.9, 1.9, -1.57, -1.57, 0.0];
    let mut stages = Vec::new();
    for (k, (encoding, codec, by_joints)) in [
        (Encoding::Float32, Codec::None, false),
        (Encoding::Float32, Codec::Zstd, true),
        (Encoding::Quantized, Codec::Lz4, false),
        (Encoding::Quantized, Codec::Zstd, true),
        (Encoding::Depth, Codec::None, true),
        (Encoding::Depth, Codec::Zstd, false),
        (Encoding::Depth, Codec::Lz4, true),
    ]
    .into_iter()
    .enumerate()
    {
        let (joint_state, world_from_sensor) = if by_joints {
            (Some((names.as_slice(), joints.as_slice())), None)
        } else {
            (None, Some(&v.world_from_sensor))
        };
        let req = client::plan_request(
            "ur5",
            &v.cloud,
            encoding,
            codec,
            joint_state,
            world_from_sensor,
            "m",
        )
        .unwrap();
        let bytes = req.encode_to_vec();
        // The undamaged request goes all the way through.
        let msg = proto::PlanRequest::decode(bytes.as_slice()).unwrap();
        let cloud = PlanRequest::try_from(msg)
            .unwrap()
            .cloud
            .decode(&limits)
            .unwrap();
        assert_eq!(cloud.points.len(), 80 * 60);
        let mut reached = [0usize; 5];
        survive(
            &format!("{encoding:?}+{codec:?}"),
            &bytes,
            300,
            100 + k as u64,
            |m| reached[serve(m, &robot, &limits)] += 1,
        );
        // The mutations must get past the protobuf layer to test anything.
        assert!(
            reached[2..].iter().sum::<usize>() >= 30 && reached[4] >= 10,
            "{encoding:?}+{codec:?}: stages reached {reached:?}"
        );
        stages.push(reached);
        // Structured damage: the body's bytes and one size or number at a time,
        // re-encoded, so that every case reaches the cloud decoders.
        let mut rng = SplitMix64::new(200 + k as u64);
        let mut reached = [0usize; 5];
        for case in 0..300 {
            let mut r = req.clone();
            damage_fields(&mut r, &mut rng);
            let m = r.encode_to_vec();
            if catch_unwind(AssertUnwindSafe(|| {
                reached[serve(&m, &robot, &limits)] += 1
            }))
            .is_err()
            {
                panic!("{encoding:?}+{codec:?}: structured case {case} panicked: {r:?}");
            }
        }
        assert!(reached[4] >= 10, "{encoding:?}+{codec:?}: {reached:?}");
        stages.push(reached);
    }
    eprintln!(
        "stages reached (proto refused, invalid, undecodable, bad joints, planned): {stages:?}"
    );
}

#[test]
fn pcd_files_survive_damage() {
    for (k, name) in ["clouds/milk.pcd", "clouds/krylon.pcd"].iter().enumerate() {
        let Some(path) = common::data_file(name) else {
            return;
        };
        let bytes = std::fs::read(&path).unwrap();
        assert!(graspd::cloud::pcd::parse_pcd(&bytes, &path).is_ok());
        survive(name, &bytes, 200, 7 + k as u64, |m| {
            let _ = graspd::cloud::pcd::parse_pcd(m, Path::new("mutated.pcd"));
        });
    }
}

#[test]
fn ply_survives_damage() {
    let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement vertex 64\n\
        property float x\nproperty float y\nproperty float z\nend_header\n"
        .to_vec();
    for i in 0..64 {
        for v in [i as f32 * 0.01, 0.02, 0.8] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    let path = Path::new("t.ply");
    assert_eq!(
        graspd::cloud::ply::parse_ply(&bytes, path)
            .unwrap()
            .points
            .len(),
        64
    );
    survive("ply", &bytes, 500, 11, |m| {
        let _ = graspd::cloud::ply::parse_ply(m, path);
    });
}

#[test]
fn rtde_packages_and_urscript_survive_damage() {
    let names = ["timestamp", "actual_q", "actual_qd", "runtime_state"];
    let recipe = rtde::Recipe::from_reply(&names, b"\x01DOUBLE,VECTOR6D,VECTOR6D,UINT32").unwrap();
    let mut data = vec![0x00, 112, b'U', 1];
    data.extend(std::iter::repeat_n(0u8, 108));
    survive("rtde data package", &data, 500, 21, |m| {
        let mut r = m;
        if let Ok((_, payload)) = rtde::read_package(&mut r) {
            let _ = recipe.decode(&payload);
            let _ = rtde::TextMessage::parse(&payload);
        }
    });
    survive(
        "rtde setup reply",
        b"\x01DOUBLE,VECTOR6D,VECTOR6D,UINT32",
        500,
        22,
        |m| {
            let _ = rtde::Recipe::from_reply(&names, m);
        },
    );
    let program = script::program(
        "p",
        &[
            script::Step::MoveJ([0.1, -1.2, 1.3, -1.4, -1.5, 0.6]),
            script::Step::MoveL([0.2, -1.1, 1.2, -1.3, -1.4, 0.5]),
        ],
        &script::Limits::default(),
    );
    survive("urscript", program.as_bytes(), 500, 23, |m| {
        let _ = script::parse_moves(&String::from_utf8_lossy(m));
    });
}
