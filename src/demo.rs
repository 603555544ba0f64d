//! `graspd demo`: the whole loop on one machine, with nothing but this
//! binary. A graspd server starts in-process on a free port; a simulated UR5
//! with a wrist camera looks at a built-in object at a seeded random pose on
//! the table; each view goes to the server over gRPC exactly as a robot PC
//! would send it (16-bit depth + zstd: the smallest encoding that keeps 1 mm);
//! next views are followed by IK; the final grasp is judged on the true
//! geometry; pictures of the scene and of the planner's view are written.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use nalgebra::{Isometry3, Point3};

use crate::cloud::wire::Codec;
use crate::cloud::PointCloud;
use crate::planner::{self, Outcome, Pose};
use crate::robot::RobotProfile;
use crate::service::client::{self, Encoding};
use crate::service::{self, proto, ServiceConfig};
use crate::sim::episode::{self, reachable_first_view, Answer};
use crate::sim::{Camera, Scene, Shape};

fn p3(v: &[f64; 3]) -> String {
    format!("({:+.3}, {:+.3}, {:+.3})", v[0], v[1], v[2])
}

/// Runs the demo; `out` receives `demo_scene.svg` and `demo_plan.svg`.
pub fn run(seed: u64, object: Option<&str>, out: &Path) -> Result<(), String> {
    let started = Instant::now();
    let mut rng = crate::planner::geom::SplitMix64::new(seed);
    // Draw the object even when it is given, so that `--seed S --object O`
    // replays the scene `--seed S` picked O for.
    let drawn = Shape::BUILTIN[rng.below(Shape::BUILTIN.len())];
    let name = object.unwrap_or(drawn).to_string();
    let shape = Shape::load(&name).map_err(|e| format!("--object: {e}"))?;
    let xy = [0.45 + 0.15 * rng.unit(), -0.15 + 0.3 * rng.unit()];
    let yaw = rng.unit() * std::f64::consts::TAU;
    let scene = Scene::tabletop_at(&shape, xy, yaw);
    println!("graspd demo — seed {seed} (replay: graspd demo --seed {seed} --object {name})");
    println!(
        "scene: {name} standing at ({:.3}, {:.3}) m in the UR5 base frame, yaw {:.0}°",
        xy[0],
        xy[1],
        yaw.to_degrees()
    );

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    let listener = rt
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .map_err(|e| e.to_string())?;
    let addr = listener.local_addr().map_err(|e| e.to_string())?;
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = rt.spawn(service::run(
        listener,
        ServiceConfig::default(),
        async move {
            let _ = stopped.await;
        },
    ));
    println!("graspd serving on {addr} (gRPC + HTTP), built-in UR5 profile");
    let mut grpc = rt
        .block_on(async {
            for _ in 0..200 {
                if let Ok(c) = proto::grasp_planner_client::GraspPlannerClient::connect(format!(
                    "http://{addr}"
                ))
                .await
                {
                    return Ok(c);
                }
                tokio::time::sleep(std::time::Duration::from_millis(10)).await;
            }
            Err(format!("the in-process server on {addr} did not come up"))
        })?
        .max_encoding_message_size(64 << 20);

    let robot = RobotProfile::builtin_ur5();
    let camera = Camera::xtion();
    let target = Point3::new(xy[0], xy[1], scene.objects_height() / 2.0);
    let (_, q0) = reachable_first_view(&robot, &target)?;
    println!(
        "arm: first view reached by IK, joints [rad] {:?}",
        q0.iter()
            .map(|q| (q * 1000.0).round() / 1000.0)
            .collect::<Vec<_>>()
    );

    let robot_names: Vec<String> = robot
        .chain
        .as_ref()
        .map(|c| c.joint_names().map(String::from).collect())
        .unwrap_or_default();
    let mut views: Vec<(PointCloud, Isometry3<f64>)> = Vec::new();
    let mut step = 0;
    let mut remote =
        |cloud: &PointCloud, pose: &Isometry3<f64>, joints: &[f64]| -> Result<Answer, String> {
            step += 1;
            // As a robot PC does: the joints go to the server, which finds the
            // sensor pose by FK through the robot's profile.
            let req = client::plan_request(
                "ur5",
                cloud,
                Encoding::Depth,
                Codec::Zstd,
                Some((&robot_names, joints)),
                None,
                &format!("demo-view-{step}"),
            )?;
            let bytes = client::body_bytes(&req);
            let t = Instant::now();
            let resp = rt
                .block_on(grpc.plan(req))
                .map_err(|s| format!("{:?}: {}", s.code(), s.message()))?
                .into_inner();
            let rtt = t.elapsed().as_secs_f64() * 1e3;
            let sensor = Pose::from(pose);
            println!(
                "view {step}: sensor at {} m (base frame), {bytes} bytes of 16-bit depth + zstd",
                p3(&sensor.position)
            );
            let timings = resp.timings.unwrap_or_default();
            println!(
                "  answer in {rtt:.1} ms (server: queue {:.2}, decode {:.2}, plan {:.2} ms): {}",
                timings.queue_ms, timings.decode_ms, timings.plan_ms, resp.reason
            );
            views.push((cloud.clone(), *pose));
            client::answer_from_response(&resp)
        };
    let ep = episode::run(&scene, &robot, &camera, &q0, 3, &mut remote)?;
    let _ = stop.send(());
    rt.block_on(server).map_err(|e| e.to_string())??;

    match (&ep.plan.outcome, ep.judgement) {
        (Outcome::Grasp { grasp, .. }, Some(j)) => {
            println!("grasp after {} view(s), base frame:", ep.views);
            println!(
                "  TCP {} m, orientation (x, y, z, w) ({:+.4}, {:+.4}, {:+.4}, {:+.4})",
                p3(&grasp.position),
                grasp.orientation[0],
                grasp.orientation[1],
                grasp.orientation[2],
                grasp.orientation[3]
            );
            println!(
                "  pre-grasp {} m, open to {:.3} m; δ {:.4} rad, |Z1 − Z2| {:.2} mm",
                p3(&grasp.pre_grasp.position),
                grasp.opening_m,
                grasp.delta_rad,
                grasp.z_diff_m * 1e3
            );
            match j.failure {
                None => println!("judge: holds — least friction for force closure μ = {:.3} (grid {:?}); holds at μ = 0.5: {}", j.min_mu, j.mu_grid, j.holds_at(0.5)),
                Some(f) => println!("judge: does not hold ({f:?})"),
            }
        }
        _ => println!(
            "no grasp after {} view(s): {}",
            ep.views,
            ep.stop.unwrap_or_default()
        ),
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let grasp = match &ep.plan.outcome {
        Outcome::Grasp { grasp, .. } => Some(grasp.clone()),
        _ => None,
    };
    let scene_svg = out.join("demo_scene.svg");
    std::fs::write(&scene_svg, scene_picture(&views, grasp.as_ref(), &name))
        .map_err(|e| format!("{}: {e}", scene_svg.display()))?;
    if let Some((cloud, pose)) = views.last() {
        let (plan, trace) = planner::plan_traced(cloud, pose, &robot.planner);
        let plan_svg = out.join("demo_plan.svg");
        let text = crate::svg::render(
            &plan,
            &trace,
            &robot.planner,
            &format!("demo: {name}, last view"),
        );
        std::fs::write(&plan_svg, text).map_err(|e| format!("{}: {e}", plan_svg.display()))?;
        println!(
            "pictures: {} (scene from above), {} (the planner's last view)",
            scene_svg.display(),
            plan_svg.display()
        );
    }
    println!("done in {:.2} s", started.elapsed().as_secs_f64());
    Ok(())
}

/// The scene from above (base frame x right, y up): every view's points,
/// the camera positions with their optical axes, and the grasp.
fn scene_picture(
    views: &[(PointCloud, Isometry3<f64>)],
    grasp: Option<&planner::Grasp>,
    name: &str,
) -> String {
    let (w, h, scale) = (640.0, 520.0, 500.0);
    let (ox, oy) = (60.0, 260.0);
    let sx = |x: f64| ox + x * scale;
    let sy = |y: f64| oy - y * scale;
    let colours = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728"];
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/>"#
    );
    let _ = writeln!(
        s,
        r#"<text x="10" y="18" font-weight="bold">graspd demo: {name}, seen from above (UR5 base frame, x → right, y ↑; 10 cm grid)</text>"#
    );
    for k in -1..=11 {
        let x = k as f64 * 0.1;
        let _ = writeln!(
            s,
            r##"<line x1="{:.1}" y1="30" x2="{:.1}" y2="{h}" stroke="#eee"/>"##,
            sx(x),
            sx(x)
        );
    }
    for k in -4..=4 {
        let y = k as f64 * 0.1;
        let _ = writeln!(
            s,
            r##"<line x1="0" y1="{:.1}" x2="{w}" y2="{:.1}" stroke="#eee"/>"##,
            sy(y),
            sy(y)
        );
    }
    let _ = writeln!(
        s,
        r##"<circle cx="{:.1}" cy="{:.1}" r="8" fill="#555"/><text x="{:.1}" y="{:.1}">UR5 base</text>"##,
        sx(0.0),
        sy(0.0),
        sx(0.0) + 10.0,
        sy(0.0) + 4.0
    );
    for (k, (cloud, pose)) in views.iter().enumerate() {
        let c = colours[k % colours.len()];
        for p in cloud
            .points
            .iter()
            .step_by(23)
            .filter(|p| crate::cloud::is_finite(p))
        {
            let q = pose * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            if q.z > 0.005 {
                let _ = writeln!(
                    s,
                    r#"<circle cx="{:.1}" cy="{:.1}" r="1" fill="{c}" opacity="0.6"/>"#,
                    sx(q.x),
                    sy(q.y)
                );
            }
        }
        let eye = pose.translation.vector;
        let axis = pose.rotation * nalgebra::Vector3::z();
        let _ = writeln!(
            s,
            r#"<circle cx="{:.1}" cy="{:.1}" r="5" fill="{c}"/><line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{c}" stroke-width="2"/><text x="{:.1}" y="{:.1}" fill="{c}">view {} (z {:.2} m)</text>"#,
            sx(eye.x),
            sy(eye.y),
            sx(eye.x),
            sy(eye.y),
            sx(eye.x + 0.15 * axis.x),
            sy(eye.y + 0.15 * axis.y),
            sx(eye.x) + 8.0,
            sy(eye.y) - 8.0,
            k + 1,
            eye.z
        );
    }
    if let Some(g) = grasp {
        let pose = Pose {
            position: g.position,
            orientation: g.orientation,
        }
        .to_isometry();
        let x = pose.rotation * nalgebra::Vector3::x() * (g.opening_m / 2.0);
        let p = pose.translation.vector;
        let _ = writeln!(
            s,
            r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#c00" stroke-width="4"/><circle cx="{:.1}" cy="{:.1}" r="4" fill="#c00"/><text x="{:.1}" y="{:.1}" fill="#c00">grasp (closing axis, {:.0} mm open)</text>"##,
            sx(p.x - x.x),
            sy(p.y - x.y),
            sx(p.x + x.x),
            sy(p.y + x.y),
            sx(p.x),
            sy(p.y),
            sx(p.x) + 8.0,
            sy(p.y) + 16.0,
            g.opening_m * 1e3
        );
    }
    s.push_str("</svg>\n");
    s
}
