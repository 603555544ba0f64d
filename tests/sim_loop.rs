//! The closed loop on the simulator: UR5 + wrist camera + next views + judge,
//! in-process and through a real graspd server on 127.0.0.1 with the same code.

use graspd::cloud::wire::Codec;
use graspd::planner::{self, Outcome};
use graspd::robot::RobotProfile;
use graspd::service::client::{self, Encoding};
use graspd::service::{self, ServiceConfig};
use graspd::sim::episode::{self, reachable_first_view, Answer};
use graspd::sim::{Camera, Scene, Shape};
use nalgebra::Point3;

fn fig10_box(turn_deg: f64) -> (Scene, Point3<f64>) {
    let shape = Shape::Box {
        x: 0.05,
        y: 0.065,
        z: 0.20,
    };
    let xy = [0.5, 0.05];
    let scene = Scene::tabletop_at(&shape, xy, turn_deg.to_radians());
    (scene, Point3::new(xy[0], xy[1], 0.1))
}

#[test]
fn the_paper_fig10_box_is_grasped_within_two_views_and_holds() {
    let robot = RobotProfile::builtin_ur5();
    let camera = Camera::xtion();
    for turn in [10.0, 25.0] {
        let (scene, target) = fig10_box(turn);
        let (_, q0) = reachable_first_view(&robot, &target).unwrap();
        let mut plan =
            |c: &graspd::cloud::PointCloud,
             p: &nalgebra::Isometry3<f64>,
             _q: &[f64],
             _last: bool| { Ok(Answer::from(planner::plan(c, p, &robot.planner))) };
        let ep = episode::run(&scene, &robot, &camera, &q0, 2, &mut plan).unwrap();
        assert!(
            matches!(ep.plan.outcome, Outcome::Grasp { .. }),
            "{turn}°: {:?} {}",
            ep.stop,
            ep.plan.reason
        );
        assert!(ep.views <= 2);
        let j = ep.judgement.unwrap();
        assert!(j.holds_at(0.5), "{turn}°: {j:?}");
    }
}

#[test]
fn the_loop_runs_the_same_through_the_service() {
    let robot = RobotProfile::builtin_ur5();
    let camera = Camera::xtion();
    let (scene, target) = fig10_box(25.0);
    let (_, q0) = reachable_first_view(&robot, &target).unwrap();
    let mut local = episode::in_process(&robot.planner);
    let here = episode::run(&scene, &robot, &camera, &q0, 2, &mut local).unwrap();

    let rt = tokio::runtime::Runtime::new().unwrap();
    let listener = rt
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = rt.spawn(service::run(
        listener,
        ServiceConfig::default(),
        async move {
            let _ = stopped.await;
        },
    ));
    let mut grpc = rt
        .block_on(async {
            for _ in 0..100 {
                if let Ok(c) = service::proto::grasp_planner_client::GraspPlannerClient::connect(
                    format!("http://{addr}"),
                )
                .await
                {
                    return Some(c);
                }
                tokio::time::sleep(std::time::Duration::from_millis(10)).await;
            }
            None
        })
        .unwrap()
        .max_encoding_message_size(64 << 20);
    let mut remote = |c: &graspd::cloud::PointCloud,
                      p: &nalgebra::Isometry3<f64>,
                      _q: &[f64],
                      last_view: bool| {
        let mut req = client::plan_request(
            "ur5",
            c,
            Encoding::Float32,
            Codec::Zstd,
            None,
            Some(p),
            "loop",
        )?;
        req.last_view = last_view;
        let resp = rt
            .block_on(grpc.plan(req))
            .map_err(|s| s.to_string())?
            .into_inner();
        client::answer_from_response(&resp)
    };
    let there = episode::run(&scene, &robot, &camera, &q0, 2, &mut remote).unwrap();
    assert_eq!(here.views, there.views);
    assert_eq!(here.plan.reason, there.plan.reason);
    match (&here.plan.outcome, &there.plan.outcome) {
        (Outcome::Grasp { grasp: a, .. }, Outcome::Grasp { grasp: b, .. }) => {
            // The pose crosses the wire as doubles and is renormalised: equal to ~1e-12.
            for k in 0..3 {
                assert!((a.position[k] - b.position[k]).abs() < 1e-9);
            }
            for k in 0..4 {
                assert!((a.orientation[k] - b.orientation[k]).abs() < 1e-9);
            }
        }
        (a, b) => assert_eq!(a.name(), b.name()),
    }
    let (a, b) = (here.judgement.unwrap(), there.judgement.unwrap());
    assert_eq!(a.failure, b.failure);
    assert!((a.min_mu - b.min_mu).abs() < 1e-6);
    let _ = stop.send(());
    rt.block_on(server).unwrap().unwrap();
}
