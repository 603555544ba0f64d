//! `graspd demo`: the whole loop on one machine, with nothing but this
//! binary. A graspd server starts in-process on a free port; a simulated UR5
//! controller (RTDE and the secondary interface on 127.0.0.1) holds the arm;
//! the reference client ([`crate::ur::client`]) reads the joints over RTDE,
//! captures the wrist camera's view of a built-in object at a seeded random
//! pose, sends it over gRPC exactly as a robot PC would (joints, 16-bit depth
//! and zstd: the smallest encoding that keeps 1 mm), follows next views and
//! executes the grasp as URScript on the simulated controller; the grasp is
//! judged on the true geometry; pictures of the scene and of the planner's
//! view are written.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use nalgebra::{Isometry3, Point3};

use crate::cloud::PointCloud;
use crate::planner::{self, Pose};
use crate::service::ServiceConfig;
use crate::sim::judge::judge;
use crate::ur::client::{self, Log, Options};
use crate::ur::{Graspd, SimWorld};

fn p3(v: &[f64; 3]) -> String {
    format!("({:+.3}, {:+.3}, {:+.3})", v[0], v[1], v[2])
}

/// Runs the demo; `out` receives `demo_scene.svg` and `demo_plan.svg`.
pub fn run(seed: u64, object: Option<&str>, out: &Path) -> Result<(), String> {
    let started = Instant::now();
    let world = SimWorld::seeded(seed, object)?;
    let name = world.name.clone();
    println!("graspd demo — seed {seed} (replay: graspd demo --seed {seed} --object {name})");
    println!(
        "scene: {name} standing at ({:.3}, {:.3}) m in the UR5 base frame, yaw {:.0}°",
        world.xy[0],
        world.xy[1],
        world.yaw.to_degrees()
    );
    let mut graspd = Graspd::in_process(ServiceConfig::default())?;
    println!(
        "graspd serving on {} (gRPC + HTTP), built-in UR5 profile; simulated UR controller: RTDE {}, secondary {}",
        graspd.addr, world.controller.rtde_addr, world.controller.secondary_addr
    );
    println!("reference client steps (time since start, [frame of the numbers]):");
    let mut arm = world.arm()?;
    let mut log = Log::new(true);
    let mut capture = |_: &mut Log| world.capture();
    let mut call = |req| graspd.plan(req);
    let session = client::run(
        &world.robot,
        &mut arm,
        &mut capture,
        &mut call,
        &Options {
            max_views: 3,
            ..Options::default()
        },
        &mut log,
    )?;
    drop(arm);
    graspd.shutdown()?;

    for (k, v) in session.views.iter().enumerate() {
        let sensor = Pose::from(&v.world_from_sensor);
        println!(
            "view {}: sensor at {} m (base frame), {} bytes of 16-bit depth + zstd, answered in {:.1} ms",
            k + 1,
            p3(&sensor.position),
            v.bytes,
            v.round_trip_ms
        );
    }
    // The grasp the arm carried out (the planner's best, or an alternative).
    let grasp = session.grasp.clone();
    match &grasp {
        Some(grasp) => {
            println!("grasp after {} view(s), base frame:", session.views.len());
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
            match &session.stop {
                None => println!("  executed on the simulated controller: open, pre-grasp, approach, close, lift"),
                Some(why) => println!("  not executed: {why}"),
            }
            let j = judge(&world.scene, grasp, &world.robot.planner.gripper);
            match j.failure {
                None => println!(
                    "judge: holds — least friction for force closure μ = {:.3} ({}); holds at μ = 0.5: {}",
                    j.min_mu,
                    j.mu_grid.map_or("above the GraspNet grid".to_string(), |g| format!("GraspNet grid {g}")),
                    if j.holds_at(0.5) { "yes" } else { "no" }
                ),
                Some(f) => println!("judge: does not hold ({})", f.as_str()),
            }
        }
        None => println!(
            "no grasp after {} view(s): {}",
            session.views.len(),
            session.stop.clone().unwrap_or_default()
        ),
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let views: Vec<(PointCloud, Isometry3<f64>)> = session
        .views
        .iter()
        .map(|v| (v.cloud.clone(), v.world_from_sensor))
        .collect();
    let scene_svg = out.join("demo_scene.svg");
    std::fs::write(&scene_svg, scene_picture(&views, grasp.as_ref(), &name))
        .map_err(|e| format!("{}: {e}", scene_svg.display()))?;
    if let Some((cloud, pose)) = views.last() {
        let (plan, trace) = planner::plan_traced(cloud, pose, &world.robot.planner);
        let plan_svg = out.join("demo_plan.svg");
        let text = crate::svg::render(
            &plan,
            &trace,
            &world.robot.planner,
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
        let pose = g.world_from_tcp();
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
