//! The reference UR5 client's own hot path: a fresh joint reading over RTDE
//! (start, one data package, pause) from the simulated controller on
//! loopback, encoding a 640×480 view the way the client sends it (16-bit
//! depth + zstd, K fitted from the cloud), and the IK of a grasp's three
//! targets. Run: `cargo bench --bench ur`.

use divan::{black_box, Bencher};
use graspd::cloud::wire::Codec;
use graspd::planner::{self, Grasp, Outcome};
use graspd::robot::RobotProfile;
use graspd::service::client::{self, Encoding};
use graspd::ur::client::{grasp_motion, Options};
use graspd::ur::{controller::SimController, rtde, SimWorld};

fn main() {
    divan::main();
}

#[divan::bench(sample_count = 200)]
fn rtde_read_joints(bencher: Bencher) {
    let c = SimController::start([0.0, -1.9, 1.9, -1.57, -1.57, 0.0]).unwrap();
    let mut rtde =
        rtde::Client::connect(c.rtde_addr, 500.0, std::time::Duration::from_secs(5)).unwrap();
    bencher.bench_local(|| black_box(rtde.read().unwrap()));
}

#[divan::bench]
fn encode_depth16_zstd(bencher: Bencher) {
    let world = SimWorld::seeded(3, Some("bottle")).unwrap();
    let cloud = world.capture().unwrap();
    let names: Vec<String> = world
        .robot
        .chain
        .as_ref()
        .unwrap()
        .joint_names()
        .map(String::from)
        .collect();
    let q = world.controller.state().q;
    bencher.bench_local(|| {
        client::plan_request(
            "ur5",
            black_box(&cloud),
            Encoding::Depth,
            Codec::Zstd,
            Some((&names, &q)),
            None,
            "bench",
        )
        .unwrap()
    });
}

/// The seeded demo bottle planned from the arm's first view: the robot, its
/// joints there, and the grasp.
fn bottle_grasp() -> (RobotProfile, [f64; 6], Grasp) {
    let world = SimWorld::seeded(3, Some("bottle")).unwrap();
    let robot = RobotProfile::builtin_ur5();
    let q = world.controller.state().q;
    let world_from_sensor = robot.chain.as_ref().unwrap().forward(&q) * robot.flange_from_sensor;
    let plan = planner::plan(
        &world.capture().unwrap(),
        &world_from_sensor,
        &robot.planner,
    );
    let Outcome::Grasp { grasp, .. } = plan.outcome else {
        panic!("the seeded bottle is grasped: {}", plan.reason)
    };
    (robot, q, grasp)
}

#[divan::bench]
fn grasp_ik_three_targets(bencher: Bencher) {
    let (robot, q, grasp) = bottle_grasp();
    let options = Options::default();
    bencher.bench_local(|| grasp_motion(&robot, black_box(&grasp), &options, &q).unwrap());
}

/// The table check of a grasp program (three moves, 25 samples each, every
/// link origin past the shoulder and the TCP).
#[divan::bench]
fn table_check_grasp_program(bencher: Bencher) {
    use graspd::ur::script::Step;
    let (robot, q, grasp) = bottle_grasp();
    let m = grasp_motion(&robot, &grasp, &Options::default(), &q).unwrap();
    let steps = [
        Step::MoveJ(m.pre_grasp),
        Step::MoveL(m.grasp),
        Step::MoveL(m.lift),
    ];
    let table = [0.0, 0.0, 1.0, -0.5];
    bencher.bench_local(|| {
        graspd::ur::client::check_clearance(&robot, &q, black_box(&steps), &table, 0.15, 0.01)
            .unwrap()
    });
}
