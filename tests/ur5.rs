//! The reference UR5 client: RTDE against an end-point on 127.0.0.1 that
//! answers with frames written out from the protocol description, and the
//! whole loop (RTDE + URScript on the simulated controller, gRPC to a real
//! graspd server on 127.0.0.1, the simulator's camera).

use std::io::{Read, Write};
use std::net::TcpListener;
use std::time::Duration;

use graspd::planner::Outcome;
use graspd::service::proto::PlanResponse;
use graspd::service::ServiceConfig;
use graspd::sim::Shape;
use graspd::ur::client::{self, Arm, Log, Options};
use graspd::ur::controller::SimController;
use graspd::ur::{rtde, script, Graspd, SimWorld};

/// What the test end-point does: read exactly `expect`, then write `reply`.
type Exchange = (Vec<u8>, Vec<u8>);

fn be(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_be_bytes()).collect()
}

/// A one-connection RTDE end-point on 127.0.0.1 that checks every request
/// byte for byte and answers with the given bytes.
fn endpoint(script: Vec<Exchange>) -> (String, std::thread::JoinHandle<Result<(), String>>) {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = l.local_addr().unwrap().to_string();
    let h = std::thread::spawn(move || {
        let (mut s, _) = l.accept().map_err(|e| e.to_string())?;
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        for (k, (expect, reply)) in script.into_iter().enumerate() {
            let mut got = vec![0u8; expect.len()];
            s.read_exact(&mut got)
                .map_err(|e| format!("exchange {k}: {e}"))?;
            if got != expect {
                return Err(format!(
                    "exchange {k}: got {got:02x?}, expected {expect:02x?}"
                ));
            }
            s.write_all(&reply).map_err(|e| e.to_string())?;
        }
        Ok(())
    });
    (addr, h)
}

const NAMES: &[u8] = b"timestamp,actual_q,actual_qd,runtime_state";
const TYPES: &[u8] = b"DOUBLE,VECTOR6D,VECTOR6D,UINT32";

/// The handshake as the protocol description lays it out.
fn handshake() -> Vec<Exchange> {
    let mut setup = vec![0x00, (3 + 8 + NAMES.len()) as u8, b'O'];
    setup.extend_from_slice(&[0x40, 0x5F, 0x40, 0, 0, 0, 0, 0]); // 125.0 Hz
    setup.extend_from_slice(NAMES);
    let mut recipe = vec![0x00, (3 + 1 + TYPES.len()) as u8, b'O', 0x01];
    recipe.extend_from_slice(TYPES);
    vec![
        (
            vec![0x00, 0x05, b'V', 0x00, 0x02],
            vec![0x00, 0x04, b'V', 0x01],
        ),
        (
            vec![0x00, 0x03, b'v'],
            vec![
                0x00, 19, b'v', 0, 0, 0, 5, 0, 0, 0, 12, 0, 0, 0, 1, 0, 0, 0x04, 0xd2,
            ],
        ),
        (setup, recipe),
    ]
}

fn data_package(t: f64, q: [f64; 6], state: u32) -> Vec<u8> {
    let mut p = vec![0x00, 112, b'U', 0x01];
    p.extend(be(&[t]));
    p.extend(be(&q));
    p.extend(be(&[0.0; 6]));
    p.extend_from_slice(&state.to_be_bytes());
    assert_eq!(p.len(), 112);
    p
}

#[test]
fn rtde_handshake_and_a_sample_byte_for_byte() {
    let q = [0.1, -1.5, 1.4, -1.2, -1.57, 3.0];
    let mut s = handshake();
    let mut after_start = vec![0x00, 0x04, b'S', 0x01];
    // A text message in between: "hi" from "URC", level 1.
    after_start.extend_from_slice(&[0x00, 3 + 1 + 2 + 1 + 3 + 1, b'M', 2, b'h', b'i', 3]);
    after_start.extend_from_slice(b"URC");
    after_start.push(1);
    after_start.extend(data_package(12.5, q, 1));
    s.push((vec![0x00, 0x03, b'S'], after_start));
    // A package already in flight when the pause arrives, then the reply.
    let mut after_pause = data_package(12.508, [9.0; 6], 1);
    after_pause.extend_from_slice(&[0x00, 0x04, b'P', 0x01]);
    s.push((vec![0x00, 0x03, b'P'], after_pause));
    let (addr, h) = endpoint(s);
    let mut c = rtde::Client::connect(&addr, 125.0, Duration::from_secs(5)).unwrap();
    assert_eq!(c.controller_version, [5, 12, 1, 1234]);
    let sample = c.read().unwrap();
    assert_eq!(
        sample.actual_q, q,
        "the sample read is the first after start"
    );
    assert_eq!(sample.timestamp_s, 12.5);
    assert_eq!(
        sample.runtime_state,
        graspd::ur::rtde::runtime_state::STOPPED
    );
    assert_eq!(c.messages.len(), 1);
    assert_eq!(
        (
            c.messages[0].message.as_str(),
            c.messages[0].source.as_str()
        ),
        ("hi", "URC")
    );
    h.join().unwrap().unwrap();
}

#[test]
fn rtde_refusals_are_named() {
    let (addr, h) = endpoint(vec![(
        vec![0x00, 0x05, b'V', 0x00, 0x02],
        vec![0x00, 0x04, b'V', 0x00],
    )]);
    let e = rtde::Client::connect(&addr, 125.0, Duration::from_secs(5))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("protocol version 2"), "{e}");
    h.join().unwrap().unwrap();

    let mut s = handshake();
    let mut reply = vec![0x00, 0, b'O', 0x00];
    reply.extend_from_slice(b"DOUBLE,VECTOR6D,NOT_FOUND,UINT32");
    reply[1] = reply.len() as u8;
    s[2].1 = reply;
    let (addr, h) = endpoint(s);
    let e = rtde::Client::connect(&addr, 125.0, Duration::from_secs(5))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("`actual_qd`"), "{e}");
    h.join().unwrap().unwrap();

    // A peer that says nothing: a timeout, not a hang.
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = l.local_addr().unwrap();
    let e = rtde::Client::connect(addr, 125.0, Duration::from_millis(200))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("reading a header"), "{e}");
}

/// One session on `world` with `arm`, through a real graspd on 127.0.0.1
/// (default options); `tweak` may change each answer before the client sees it.
fn session_with(
    world: &SimWorld,
    arm: &mut Arm,
    tweak: impl FnMut(&mut PlanResponse),
) -> Result<client::Session, String> {
    session_on(ServiceConfig::default(), world, arm, tweak)
}

/// [`session_with`] through a graspd with `config`.
fn session_on(
    config: ServiceConfig,
    world: &SimWorld,
    arm: &mut Arm,
    mut tweak: impl FnMut(&mut PlanResponse),
) -> Result<client::Session, String> {
    let mut graspd = Graspd::in_process(config).unwrap();
    let mut capture = |_: &mut Log| world.capture();
    let mut call = |req| {
        let mut resp = graspd.plan(req)?;
        tweak(&mut resp);
        Ok(resp)
    };
    let session = client::run(
        &world.robot,
        arm,
        &mut capture,
        &mut call,
        &Options::default(),
        &mut Log::new(false),
    );
    graspd.shutdown().unwrap();
    session
}

/// [`session_with`] on the simulated controller's own arm, answers as sent.
fn run_sim(world: &SimWorld) -> client::Session {
    session_with(world, &mut world.arm().unwrap(), |_| {}).unwrap()
}

fn close(a: &[f64; 6], b: &[f64; 6], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol)
}

#[test]
fn the_whole_loop_grasps_a_bottle_through_a_real_server() {
    let world = SimWorld::seeded(3, Some("bottle")).unwrap();
    let session = run_sim(&world);
    assert_eq!(session.stop, None, "{:?}", session.log);
    assert!(session.grasped);
    assert_eq!(session.views.len(), 1);
    let Some(Outcome::Grasp {
        grasp: best,
        alternatives,
    }) = session.answer.as_ref().map(|a| &a.outcome)
    else {
        panic!("no grasp: {:?}", session.log)
    };
    // The grasp carried out is the planner's best, or — saying so — the
    // first alternative the arm can execute (the planner knows no arm).
    let grasp = session.grasp.as_ref().unwrap();
    if grasp.position != best.position {
        assert!(
            alternatives.iter().any(|a| a.position == grasp.position),
            "{:?}",
            session.log
        );
        assert!(
            session
                .log
                .iter()
                .any(|l| l.contains("(the arm cannot carry out the better ones)")),
            "{:?}",
            session.log
        );
    }
    // The program the controller received is the grasp: open, pre-grasp,
    // approach, close, lift — at the default limits — and the arm ended at the lift.
    let state = world.controller.state();
    assert_eq!(state.programs.len(), 1);
    let (moves, other) = script::parse_moves(&state.programs[0]).unwrap();
    let m = session.motion.as_ref().unwrap();
    assert_eq!(moves.len(), 3);
    for (got, want) in moves.iter().zip([m.pre_grasp, m.grasp, m.lift]) {
        assert!(close(got, &want, 1e-6), "{got:?} vs {want:?}");
    }
    assert!(
        close(&state.q, &moves[2], 1e-9),
        "the arm ended at the lift"
    );
    assert_eq!(
        state.runtime_state,
        graspd::ur::rtde::runtime_state::STOPPED
    );
    assert!(
        other.contains(&"set_tool_digital_out(0, True)".to_string()),
        "{other:?}"
    );
    assert!(
        state.programs[0].contains("movej([") && state.programs[0].contains("a=0.500, v=0.250")
    );
    assert!(state.programs[0].contains("a=0.250, v=0.050"));
    // At the grasp joints the TCP (0.15 m along tool0 z) is the planned grasp.
    let chain = world.robot.chain.as_ref().unwrap();
    let tcp_in_world = chain.forward(&m.grasp) * nalgebra::Point3::new(0.0, 0.0, 0.15);
    let want = nalgebra::Point3::from(grasp.position);
    assert!(
        (tcp_in_world - want).norm() < 1e-4,
        "TCP {tcp_in_world} vs {want}"
    );
    // The server found the sensor pose from the joints the client read over RTDE.
    let v = &session.views[0];
    let world_from_sensor = chain.forward(&v.joints) * world.robot.flange_from_sensor;
    let t = world_from_sensor.translation.vector - v.world_from_sensor.translation.vector;
    assert!(t.norm() < 1e-6);
    // Every step names its frame.
    assert!(session
        .log
        .iter()
        .any(|l| l.contains("plan") && l.contains("[base]")));
    assert!(session
        .log
        .iter()
        .any(|l| l.contains("encode") && l.contains("16-bit depth")));
    let j = graspd::sim::judge::judge(&world.scene, grasp, &world.robot.planner.gripper);
    assert!(j.holds_at(0.5), "{j:?}");
}

#[test]
fn a_next_view_is_moved_to_over_urscript_and_seen_from() {
    // The paper's Fig. 10 box, turned 25°: the first view asks for a second.
    let shape = Shape::Box {
        x: 0.05,
        y: 0.065,
        z: 0.20,
    };
    let robot = graspd::robot::RobotProfile::builtin_ur5();
    let world = SimWorld::new("box", &shape, [0.5, 0.05], 25f64.to_radians(), robot).unwrap();
    // The paper's planner: the approach search would grasp it from the top
    // in the first view.
    let paper = ServiceConfig {
        robots: vec![graspd::service::config::RobotConfig {
            id: "ur5".into(),
            urdf: Some("builtin:ur5".into()),
            base_link: "base".into(),
            flange_link: "tool0".into(),
            flange_from_sensor: Some(graspd::service::config::PoseConfig {
                position: [0.0, 0.0, 0.1],
                orientation: [0.0, 0.0, 0.0, 1.0],
            }),
            camera_link: None,
            planner: graspd::planner::PlannerConfig::paper(),
            weight: 1,
            rate_limit_per_s: None,
            rate_burst: None,
            token_sha256: None,
            token_sha256_file: None,
            client_subject: None,
        }],
        ..ServiceConfig::default()
    };
    let session = session_on(paper, &world, &mut world.arm().unwrap(), |_| {}).unwrap();
    assert_eq!(session.views.len(), 2, "{:#?}", session.log);
    // The second view is the default limit's last: sent as such.
    let sent: Vec<bool> = session.views.iter().map(|v| v.last_view).collect();
    assert_eq!(sent, [false, true]);
    let state = world.controller.state();
    assert!(
        state.programs[0].starts_with("def graspd_view():\n  movej(["),
        "{}",
        state.programs[0]
    );
    let (moves, _) = script::parse_moves(&state.programs[0]).unwrap();
    // The second view was taken at the joints the view program moved to.
    assert!(close(&session.views[1].joints, &moves[0], 1e-9));
    assert!(matches!(
        session.answer.as_ref().unwrap().outcome,
        Outcome::Grasp { .. }
    ));
    assert!(session.grasped, "{:?}", session.stop);
}

#[test]
fn without_execute_nothing_is_sent() {
    let world = SimWorld::seeded(3, Some("bottle")).unwrap();
    let q0 = world.controller.state().q;
    let mut arm = match world.arm().unwrap() {
        Arm::Ur {
            rtde,
            secondary,
            motion_timeout,
            ..
        } => Arm::Ur {
            rtde,
            secondary,
            execute: false,
            motion_timeout,
        },
        a => a,
    };
    let session = session_with(&world, &mut arm, |_| {}).unwrap();
    assert!(!session.grasped);
    assert!(session.stop.as_deref().unwrap().contains("dry run"));
    assert!(
        session.log.iter().any(|l| l.contains("movel([")),
        "the script is printed"
    );
    let state = world.controller.state();
    assert!(state.programs.is_empty());
    assert_eq!(state.q, q0);
}

#[test]
fn bad_options_are_refused_before_anything_moves() {
    let c = SimController::start([0.0; 6]).unwrap();
    let rtde = rtde::Client::connect(c.rtde_addr, 125.0, Duration::from_secs(5)).unwrap();
    let mut arm = Arm::Ur {
        rtde,
        secondary: c.secondary_addr,
        execute: true,
        motion_timeout: Duration::from_secs(5),
    };
    let mut options = Options::default();
    options.limits.joint_speed = 3.0;
    let mut capture = |_: &mut Log| -> Result<graspd::cloud::PointCloud, String> {
        panic!("nothing is captured with bad options")
    };
    let mut call = |_| -> Result<graspd::service::proto::PlanResponse, String> {
        panic!("nothing is planned with bad options")
    };
    let robot = graspd::robot::RobotProfile::builtin_ur5();
    let mut refusal = |options: &Options| {
        client::run(
            &robot,
            &mut arm,
            &mut capture,
            &mut call,
            options,
            &mut Log::new(false),
        )
        .err()
        .unwrap()
    };
    let e = refusal(&options);
    assert!(e.contains("--joint-speed 3") && e.contains("≤ 1"), "{e}");
    options.limits.joint_speed = 0.25;
    options.gripper_close = "a\nb".into();
    let e = refusal(&options);
    assert!(e.contains("--gripper-close"), "{e}");
    assert!(c.state().programs.is_empty());
}

/// A program that ends with the arm short of its target (a protective stop)
/// is reported as such (the message says so), not waited on until the
/// motion timeout (whose message differs).
#[test]
fn a_protective_stop_is_reported_not_waited_out() {
    let world = SimWorld::seeded(3, Some("bottle")).unwrap();
    world.controller.stop_next_move_at(0.5);
    let e =
        session_with(&world, &mut world.arm().unwrap(), |_| {}).expect_err("the stop is an error");
    assert!(e.contains("stopped before its last target"), "{e}");
    assert_eq!(world.controller.state().errors, ["protective stop"]);
}

/// A controller that drops programs (e-Series in local mode, robot off) is
/// reported within seconds with what to check, not waited on until the timeout.
#[test]
fn a_program_the_controller_ignores_is_reported() {
    let world = SimWorld::seeded(3, Some("bottle")).unwrap();
    world.controller.ignore_programs();
    let e = session_with(&world, &mut world.arm().unwrap(), |_| {})
        .expect_err("an ignored program is an error");
    assert!(
        e.contains("did not start") && e.contains("Remote Control"),
        "{e}"
    );
    assert_eq!(world.controller.state().errors, ["program ignored"]);
}

/// The arm check: a posture with the elbow 0.19 m below the table (a real
/// IK branch for a low grasp, reached before the check existed) is refused,
/// naming the move; the same path over a lower table passes; a move
/// sweeping the wrist through another object in the view is refused.
#[test]
fn moves_into_the_table_or_through_an_object_are_refused() {
    use graspd::robot::collide::{ArmModel, Obstacles};
    let robot = graspd::robot::RobotProfile::builtin_ur5();
    let chain = robot.chain.clone().unwrap();
    let arm = ArmModel::new(&chain).unwrap();
    let options = client::Options::default();
    let check = |from: &[f64; 6], steps: &[script::Step], obstacles: &Obstacles| {
        let around = client::Surroundings {
            arm: &arm,
            obstacles,
        };
        client::check_clearance(&robot, &around, from, steps, &options, 0.08)
    };
    let from = [-0.851, -2.646, 0.736, 0.213, -2.348, 1.393];
    let elbow_down = [-0.343, -3.852, 2.077, 1.541, -2.751, 2.924];
    let steps = [script::Step::MoveJ(elbow_down)];
    let table = Obstacles::table(Some([0.0, 0.0, 1.0, 0.0]));
    let e = check(&from, &steps, &table).unwrap_err();
    assert!(e.starts_with("move 1 (movej) would take "), "{e}");
    assert!(e.contains("from the table plane"), "{e}");
    // Standing in that posture: the forearm's volume well under the table.
    let e = check(&elbow_down, &steps, &table).unwrap_err();
    assert!(e.contains("_link to -0.2") && e.contains("at 100 %"), "{e}");
    let low_table = Obstacles::table(Some([0.0, 0.0, 1.0, -0.6]));
    check(&from, &steps, &low_table).unwrap();
    // A movej whose ends are clear but whose middle dips is caught by sampling.
    let up = [0.0, -1.57, 0.0, -1.57, 0.0, 0.0];
    let swing = [script::Step::MoveJ([0.0, -1.57, 3.1, -1.57, 0.0, 0.0])];
    let e = check(&up, &swing, &Obstacles::table(Some([0.0, 0.0, 1.0, 0.3])));
    assert!(e.is_err(), "the forearm swings down through z = 0.3");
    // Another object where the wrist passes halfway through a base turn: a
    // 6 cm block of seen points. The old check (origins vs the table) passed it.
    let home = [0.0, -1.9, 1.9, -1.57, -1.57, 0.0];
    let mut turned = home;
    turned[0] += 0.8;
    let mut mid = home;
    mid[0] += 0.4;
    let wrist = chain.frames(&mid)[5].translation.vector;
    let block: Vec<nalgebra::Point3<f64>> = (0..7)
        .flat_map(|i| (0..7).flat_map(move |j| (0..7).map(move |k| (i, j, k))))
        .map(|(i, j, k)| {
            nalgebra::Point3::from(
                wrist + nalgebra::Vector3::new(i as f64, j as f64, k as f64) * 0.01
                    - nalgebra::Vector3::repeat(0.03),
            )
        })
        .collect();
    let low = [0.0, 0.0, 1.0, -0.6];
    let beside = Obstacles::table(Some(low)).with_points(block, 0.01);
    let e = check(&home, &[script::Step::MoveJ(turned)], &beside).unwrap_err();
    assert!(e.contains("of a point of the scene"), "{e}");
    check(
        &home,
        &[script::Step::MoveJ(turned)],
        &Obstacles::table(Some(low)),
    )
    .unwrap();
}

/// With the table plane the server reports moved up to where no program can
/// clear it, the client refuses the grasp and sends nothing.
#[test]
fn a_grasp_that_cannot_clear_the_table_is_not_sent() {
    let world = SimWorld::seeded(3, Some("bottle")).unwrap();
    let session = session_with(&world, &mut world.arm().unwrap(), |resp| {
        assert_eq!(resp.table_plane.len(), 4, "the server reports the table");
        assert!((resp.table_plane[2] - 1.0).abs() < 1e-3 && resp.table_plane[3].abs() < 0.005);
        // 30 cm up: above the 24 cm bottle, so every grasp of it lies below.
        resp.table_plane[3] = 0.30;
    })
    .unwrap();
    let why = session.stop.unwrap();
    assert!(why.starts_with("grasp refused: move"), "{why}");
    assert!(!session.grasped);
    assert!(world.controller.state().programs.is_empty());
}

/// When the arm cannot carry out the best grasp, the client takes the
/// planner's next alternative that it can, and says so.
#[test]
fn an_alternative_grasp_is_taken_when_the_best_cannot_be_executed() {
    let world = SimWorld::seeded(3, Some("bottle")).unwrap();
    let mut alternatives = Vec::new();
    let session = session_with(&world, &mut world.arm().unwrap(), |resp| {
        assert!(!resp.alternatives.is_empty(), "the bottle has alternatives");
        alternatives = resp.alternatives.iter().map(|a| a.pose).collect();
        // Move the best grasp 3 m away: out of the arm's reach.
        let g = resp.grasp.as_mut().unwrap();
        g.pose.as_mut().unwrap().position.as_mut().unwrap().x += 3.0;
        g.pre_grasp.as_mut().unwrap().position.as_mut().unwrap().x += 3.0;
    })
    .unwrap();
    assert!(session.grasped, "{:?}", session.stop);
    let got = session.grasp.as_ref().unwrap().position;
    // The first alternative the arm can carry out: the one carried out, and
    // the log names its rank (alternatives before it may be out of reach too).
    let rank = alternatives
        .iter()
        .position(|a| {
            let p = a.unwrap().position.unwrap();
            got == [p.x, p.y, p.z]
        })
        .expect("the grasp carried out is one of the alternatives")
        + 1;
    let said = format!("alternative {rank} (the arm cannot carry out the better");
    assert!(
        session.log.iter().any(|l| l.contains(&said)),
        "{said:?} in {:?}",
        session.log
    );
}
