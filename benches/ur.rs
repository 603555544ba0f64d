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

/// The arm check of a grasp program (three moves: pre-grasp movej, approach
/// and lift movel with IK along the line; link and gripper volumes against
/// the table plane and a seen cloud of 2000 points beside the path).
#[divan::bench]
fn arm_check_grasp_program(bencher: Bencher) {
    use graspd::robot::collide::{ArmModel, Obstacles};
    use graspd::ur::script::Step;
    let (robot, q, grasp) = bottle_grasp();
    let m = grasp_motion(&robot, &grasp, &Options::default(), &q).unwrap();
    let steps = [
        Step::MoveJ(m.pre_grasp),
        Step::MoveL(m.grasp),
        Step::MoveL(m.lift),
    ];
    let arm = ArmModel::new(robot.chain.as_ref().unwrap()).unwrap();
    // Points on a wall 0.3 m beside the grasp, 20 cm × 50 cm at 1 cm.
    let p = grasp.position;
    let wall = (0..20).flat_map(|i| {
        (0..100).map(move |k| {
            nalgebra::Point3::new(
                p[0] + 0.3,
                p[1] - 0.25 + k as f64 * 0.005,
                0.02 + i as f64 * 0.01,
            )
        })
    });
    let obstacles = Obstacles::table(Some([0.0, 0.0, 1.0, -0.5])).with_points(wall, 0.005);
    let around = graspd::ur::client::Surroundings {
        arm: &arm,
        obstacles: &obstacles,
    };
    let options = Options::default();
    bencher.bench_local(|| {
        graspd::ur::client::check_clearance(&robot, &around, &q, black_box(&steps), &options, 0.08)
            .unwrap()
    });
}
