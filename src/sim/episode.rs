//! The closed loop: a UR5 with a wrist camera looks at an object on the
//! table, plans, follows next views (IK, move, look again) up to a view
//! limit, and has the final grasp judged on the true geometry.
//!
//! The planner is a closure, so the same loop runs in-process
//! (`planner::plan`) or through a graspd server (a gRPC call).

use nalgebra::{Isometry3, Point3, Vector3};

use super::judge::{judge, Judgement};
use super::{look_at, Camera, Scene};
use crate::cloud::PointCloud;
pub use crate::planner::Answer;
use crate::planner::{NextView, Outcome, PlannerConfig};
use crate::robot::{IkOptions, RobotProfile};

/// A UR5 pose with the arm up and the wrist pointing forward.
pub const UR5_HOME: [f64; 6] = [0.0, -1.9, 1.9, -1.57, -1.57, 0.0];

/// How an episode ended.
#[derive(Debug, Clone)]
pub struct Episode {
    /// Views taken (1 = grasped from the first view).
    pub views: usize,
    /// The last answer.
    pub plan: Answer,
    /// The judge's verdict on the final grasp, if there was one.
    pub judgement: Option<Judgement>,
    /// Planner time summed over the views [ms].
    pub plan_ms: f64,
    /// The arm's joints at the last view [rad].
    pub joints: Vec<f64>,
    /// The last view's cloud and `world_from_sensor`.
    pub last_view: Option<(crate::cloud::PointCloud, Isometry3<f64>)>,
    /// Why the loop stopped, when it did not end in a grasp.
    pub stop: Option<String>,
}

/// The sensor pose `distance` from `target` at `elevation` above the table,
/// turned by `azimuth` from the direction towards the robot's base, looking
/// at the target with image up = world z.
pub fn first_view(
    target: &Point3<f64>,
    distance: f64,
    elevation: f64,
    azimuth: f64,
) -> Isometry3<f64> {
    let horizontal = Vector3::new(target.x, target.y, 0.0);
    let towards_base = if horizontal.norm() > 1e-6 {
        -horizontal.normalize()
    } else {
        -Vector3::x()
    };
    let side =
        nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), azimuth) * towards_base;
    let eye = target + (side * elevation.cos() + Vector3::z() * elevation.sin()) * distance;
    look_at(&eye, target, &Vector3::z())
}

/// The first reachable view of `target` among a few standard ones (from the
/// base's side turned ±45°, ±90°, then straight from the base; 0.6 m away,
/// 45° up), with the joints that reach it.
pub fn reachable_first_view(
    robot: &RobotProfile,
    target: &Point3<f64>,
) -> Result<(Isometry3<f64>, Vec<f64>), String> {
    let mut last = String::new();
    for az in [45f64, -45.0, 90.0, -90.0, 0.0] {
        let view = first_view(target, 0.6, 45f64.to_radians(), az.to_radians());
        match reach(robot, &view, &UR5_HOME) {
            Ok(q) => return Ok((view, q)),
            Err(e) => last = e,
        }
    }
    Err(format!("no standard first view is reachable ({last})"))
}

/// Joints that put `robot`'s sensor at `world_from_sensor`, nearest `current`.
pub fn reach(
    robot: &RobotProfile,
    world_from_sensor: &Isometry3<f64>,
    current: &[f64],
) -> Result<Vec<f64>, String> {
    let chain = robot
        .chain
        .as_ref()
        .ok_or("the robot has no kinematic chain")?;
    let flange = world_from_sensor * robot.flange_from_sensor.inverse();
    chain
        .inverse(&flange, current, &IkOptions::default())
        .map_err(|e| e.to_string())
}

/// Like [`reach`], but when the pose is out of the arm's reach, tries the same
/// view from closer along its optical axis, down to `min_range` [m] from
/// the point it looks at — the view direction, which is what the next-view
/// rule chose, is kept; only R shrinks, within the sensor's valid range.
pub fn reach_along_ray(
    robot: &RobotProfile,
    view: &Isometry3<f64>,
    range_m: f64,
    current: &[f64],
    min_range_m: f64,
) -> Result<Vec<f64>, String> {
    let first = reach(robot, view, current);
    if first.is_ok() {
        return first;
    }
    let axis = view.rotation * Vector3::z();
    let mut closer = 0.05;
    while range_m - closer >= min_range_m - 1e-9 {
        let mut v = *view;
        v.translation.vector += axis * closer;
        if let Ok(q) = reach(robot, &v, current) {
            return Ok(q);
        }
        closer += 0.05;
    }
    first
}

/// Joints for a next view: its chosen pose, else its alternatives, each
/// also from closer along its axis ([`reach_along_ray`]); with the index of
/// the candidate reached (0 = the chosen pose).
pub fn reach_view(
    robot: &RobotProfile,
    next: &NextView,
    current: &[f64],
) -> Result<(Vec<f64>, usize), String> {
    let mut first = None;
    for (k, pose) in next.candidates().enumerate() {
        match reach_along_ray(
            robot,
            &pose,
            next.distance_m,
            current,
            robot.planner.sensor.min_range_m,
        ) {
            Ok(q) => return Ok((q, k)),
            Err(e) => {
                first.get_or_insert(e);
            }
        }
    }
    Err(first.unwrap_or_else(|| "no candidate view".into()))
}

/// Plans on a cloud seen from a sensor pose, with the arm's joints at that
/// view (what a robot sends) and whether it is the view limit's last (no
/// next view can be taken): in-process, or through a server.
pub type Planner<'a> =
    dyn FnMut(&PointCloud, &Isometry3<f64>, &[f64], bool) -> Result<Answer, String> + 'a;

/// The planner in-process with `config`, and on the view limit's last view
/// with [`PlannerConfig::for_last_view`] (no next view asked), as a robot
/// that says so gets from the service.
pub fn in_process(
    config: &PlannerConfig,
) -> impl FnMut(&PointCloud, &Isometry3<f64>, &[f64], bool) -> Result<Answer, String> + '_ {
    let last = config.for_last_view();
    move |cloud, pose, _joints, last_view| {
        let config = if last_view { &last } else { config };
        Ok(crate::planner::plan(cloud, pose, config).into())
    }
}

/// Runs one episode from joints `q0`.
pub fn run(
    scene: &Scene,
    robot: &RobotProfile,
    camera: &Camera,
    q0: &[f64],
    max_views: usize,
    planner: &mut Planner<'_>,
) -> Result<Episode, String> {
    let chain = robot
        .chain
        .as_ref()
        .ok_or("the robot has no kinematic chain")?;
    let mut q = q0.to_vec();
    let mut plan_ms = 0.0;
    let mut view = 0;
    let stopped = |views, plan, plan_ms, joints: &[f64], why: String| Episode {
        views,
        plan,
        judgement: None,
        plan_ms,
        joints: joints.to_vec(),
        last_view: None,
        stop: Some(why),
    };
    loop {
        view += 1;
        let world_from_sensor = chain.forward(&q) * robot.flange_from_sensor;
        let cloud = camera.render(scene, &world_from_sensor);
        let plan = planner(&cloud, &world_from_sensor, &q, view >= max_views.max(1))?;
        plan_ms += plan.plan_ms;
        let next = match &plan.outcome {
            Outcome::Grasp { grasp, .. } => {
                let judgement = Some(judge(scene, grasp, &robot.planner.gripper));
                return Ok(Episode {
                    views: view,
                    plan,
                    judgement,
                    plan_ms,
                    joints: q,
                    last_view: Some((cloud, world_from_sensor)),
                    stop: None,
                });
            }
            Outcome::NextView { next_view } => next_view.clone(),
            Outcome::NoObject | Outcome::NoGrasp => {
                let why = format!("{}: {}", plan.outcome.name(), plan.reason);
                return Ok(stopped(view, plan, plan_ms, &q, why));
            }
        };
        if view >= max_views.max(1) {
            let why = format!("view limit {max_views} reached");
            return Ok(stopped(view, plan, plan_ms, &q, why));
        }
        match reach_view(robot, &next, &q) {
            Ok((solution, _)) => q = solution,
            Err(e) => {
                return Ok(stopped(
                    view,
                    plan,
                    plan_ms,
                    &q,
                    format!("next view unreachable: {e}"),
                ))
            }
        }
    }
}
