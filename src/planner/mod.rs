//! The Lei–Wisse force-balance planner: pure, synchronous, deterministic.
//!
//! [`plan`] reads top to bottom like the paper's §II: isolate the object (A),
//! take it to the world frame (B), build the object frame (C), draw its
//! contour (D), find the graspable zone (E), rank windows by force balance on
//! XOY (F), check XOZ and place the hand (G), or choose the next view (H).
//!
//! Input points are in the cloud's own frame; `world_from_sensor` places the
//! sensor in the world, and every pose in the answer is in the world frame.

pub mod balance;
pub mod config;
pub mod contour;
pub mod geom;
pub mod isolate;
pub mod next_view;
pub mod object_frame;
pub mod outcome;
pub mod zone;

use std::time::Instant;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

pub use config::PlannerConfig;
pub use outcome::{Diagnostics, Grasp, NextView, Outcome, Plan, Pose};

use crate::cloud::PointCloud;
use balance::{Evaluated, Obstacles, Verdict};
use contour::Contour;
use isolate::Segmentation;
use next_view::Trigger;
use object_frame::ObjectFrame;
use outcome::ObjectInfo;
use zone::Zone;

/// Intermediate results for pictures and debugging (object frame).
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// The object's points projected on its XOY plane.
    pub projected: Vec<[f64; 2]>,
    /// The same points' z (object frame), for the XOZ view.
    pub projected_z: Vec<f64>,
    pub contour: Option<Contour>,
    pub zone: Option<Zone>,
    /// Windows evaluated, best score first.
    pub evaluated: Vec<Evaluated>,
    /// Index in `evaluated` of the chosen grasp.
    pub chosen: Option<usize>,
    /// Table plane in the object frame, as `[nx, ny, nz, d]`.
    pub table_in_object: Option<[f64; 4]>,
}

/// Plans a grasp (or the next view) for the object in `cloud`.
///
/// `world_from_sensor` places the sensor in the world; every pose in the
/// answer is in the world frame. Never panics: bad geometry is an outcome
/// with a reason.
///
/// ```
/// use graspd::planner::{plan, Outcome, PlannerConfig};
/// use graspd::sim::{tabletop_view, Camera, Shape};
///
/// // A can on a table, seen from 0.7 m at 30° elevation by a 320×240 camera.
/// let view = tabletop_view(Shape::builtin("can").unwrap(), 0.0, 0.7, 0.52, 0.0, &Camera::kinect_scaled(2));
/// let answer = plan(&view.cloud, &view.world_from_sensor, &PlannerConfig::default());
/// match answer.outcome {
///     Outcome::Grasp { grasp, .. } => assert!(grasp.opening_m <= 0.10),
///     other => panic!("{}: {}", other.name(), answer.reason),
/// }
/// ```
pub fn plan(
    cloud: &PointCloud,
    world_from_sensor: &Isometry3<f64>,
    config: &PlannerConfig,
) -> Plan {
    plan_inner(cloud, world_from_sensor, config, None)
}

/// [`plan`], also returning the intermediate results.
pub fn plan_traced(
    cloud: &PointCloud,
    world_from_sensor: &Isometry3<f64>,
    config: &PlannerConfig,
) -> (Plan, Trace) {
    let mut trace = Trace::default();
    let plan = plan_inner(cloud, world_from_sensor, config, Some(&mut trace));
    (plan, trace)
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn plan_inner(
    cloud: &PointCloud,
    world_from_sensor: &Isometry3<f64>,
    config: &PlannerConfig,
    mut trace: Option<&mut Trace>,
) -> Plan {
    let start = Instant::now();
    let mut d = Diagnostics {
        points_input: cloud.points.len(),
        ..Default::default()
    };
    let answer =
        |outcome: Outcome, reason: String, object: Option<ObjectInfo>, mut d: Diagnostics| {
            d.total_ms = ms(start);
            Plan {
                outcome,
                reason,
                frame: "world",
                object,
                diagnostics: d,
            }
        };

    let finite_pose = world_from_sensor
        .translation
        .vector
        .iter()
        .all(|v| v.is_finite())
        && world_from_sensor
            .rotation
            .coords
            .iter()
            .all(|v| v.is_finite())
        && cloud
            .cloud_from_sensor
            .translation
            .vector
            .iter()
            .all(|v| v.is_finite())
        && cloud
            .cloud_from_sensor
            .rotation
            .coords
            .iter()
            .all(|v| v.is_finite());
    if !finite_pose {
        let reason = "world_from_sensor or the cloud's viewpoint is not finite".to_string();
        return answer(Outcome::NoObject, reason, None, d);
    }

    // A. Isolate the object (cloud frame).
    let t = Instant::now();
    let isolated = isolate::isolate(cloud, config);
    d.isolate_ms = ms(t);
    let isolated = match isolated {
        Ok(i) => i,
        Err(no) => {
            fill_counts(&mut d, &no.counts);
            return answer(Outcome::NoObject, no.reason, None, d);
        }
    };
    fill_counts(&mut d, &isolated.counts);

    // B. To the world frame.
    let t = Instant::now();
    let world_from_cloud = world_from_sensor * cloud.cloud_from_sensor.inverse();
    let object_world: Vec<Point3<f64>> = isolated
        .object
        .iter()
        .map(|p| world_from_cloud * p)
        .collect();
    let obstacles_world: Vec<Point3<f64>> = isolated
        .obstacles
        .iter()
        .map(|p| world_from_cloud * p)
        .collect();
    let table = isolated
        .table
        .map(|t| t.plane.transformed(&world_from_cloud));
    let mut sensor_world = Point3::from(world_from_sensor.translation.vector);
    let mut view_pose = *world_from_sensor;
    if isolated.segmentation == Segmentation::Segmented
        && sensor_inside(&isolated.object, &cloud.sensor_origin())
    {
        // A segmented object stored around its own origin (no real viewpoint):
        // look at it from 1 m away along its least principal axis — from the
        // side, as a camera on a table-top object would — on the cloud frame's
        // −z side.
        if let Some(pc) = geom::principal(&isolated.object) {
            let mut dir = pc.axes[2];
            if dir.z > 0.0 {
                dir = -dir;
            }
            sensor_world = world_from_cloud * (pc.centroid + dir);
            view_pose.translation.vector = sensor_world.coords;
        }
    }
    d.to_world_ms = ms(t);

    // C. Object frame.
    let t = Instant::now();
    let up = table.map_or(Vector3::z(), |p| p.normal.into_inner());
    let Some(frame) = object_frame::object_frame(&object_world, &sensor_world, &up) else {
        d.object_frame_ms = ms(t);
        return answer(
            Outcome::NoGrasp,
            "object frame undefined: too few points or the sensor sits at the object's centroid"
                .into(),
            None,
            d,
        );
    };
    let object_from_world = frame.world_from_object.inverse();
    let object: Vec<Point3<f64>> = object_world.iter().map(|p| object_from_world * p).collect();
    let mut scene_points: Vec<Point3<f64>> = obstacles_world
        .iter()
        .map(|p| object_from_world * p)
        .collect();
    scene_points.extend_from_slice(&object);
    let info = object_info(&frame, &object, isolated.segmentation, table.as_ref());
    d.object_frame_ms = ms(t);
    if let Some(tr) = trace.as_deref_mut() {
        tr.projected = object.iter().map(|p| [p.x, p.y]).collect();
        tr.projected_z = object.iter().map(|p| p.z).collect();
        tr.table_in_object = table.map(|p| {
            let n = object_from_world.rotation * p.normal;
            [
                n.x,
                n.y,
                n.z,
                p.offset - p.normal.dot(&frame.world_from_object.translation.vector),
            ]
        });
    }

    // D. Contour on XOY.
    let t = Instant::now();
    let Some(contour) = contour::contour(&object, config.search.row_step_m) else {
        return answer(Outcome::NoGrasp, "empty object".into(), Some(info), d);
    };
    d.contour_ms = ms(t);
    d.contour_rows = contour.rows.len();

    // E. Graspable zone.
    let t = Instant::now();
    let g = &config.gripper;
    let zone = zone::graspable_zone(
        &contour,
        config.search.min_width_m,
        g.max_opening_m - 2.0 * g.clearance_m,
    );
    d.zone_ms = ms(t);
    d.graspable_rows = zone.graspable_rows();

    // F + G. Force balance on XOY, then XOZ and the hand checks.
    let t = Instant::now();
    let ranked = balance::windows(&contour, &zone, config);
    d.windows = ranked.len();
    let obstacles = Obstacles {
        world_from_object: &frame.world_from_object,
        table: table.as_ref(),
        points: &scene_points,
    };
    let wanted = 1 + config.search.max_alternatives as usize;
    let mut evaluated: Vec<Evaluated> = Vec::new();
    let mut accepted: Vec<usize> = Vec::new();
    for w in ranked {
        let e = balance::evaluate(w, &contour, &object, &obstacles, config);
        match e.verdict {
            Verdict::Accepted => accepted.push(evaluated.len()),
            Verdict::XozFailed { .. } => d.windows_xoz_failed += 1,
            Verdict::FingersTooShort { .. } => d.windows_too_deep += 1,
            Verdict::NotParallel { .. } => d.windows_not_parallel += 1,
            _ => d.windows_colliding += 1,
        }
        evaluated.push(e);
        if accepted.len() >= wanted {
            break;
        }
    }
    d.balance_ms = ms(t);

    let result = if let Some(&best) = accepted.first() {
        let grasps: Vec<Grasp> = accepted
            .iter()
            .map(|&k| to_grasp(&evaluated[k], &frame, config))
            .collect();
        let grasp = grasps[0].clone();
        let reason = format!(
            "grasp across the object's X at y = {:+.3} m: δ = {:.4} rad, |Z1 − Z2| = {:.4} m, opening {:.3} m; \
             {} of {} windows evaluated were accepted",
            evaluated[best].window.y_center_m,
            grasp.delta_rad,
            grasp.z_diff_m,
            grasp.opening_m,
            accepted.len(),
            evaluated.len()
        );
        if let Some(tr) = trace.as_deref_mut() {
            tr.chosen = Some(best);
        }
        answer(
            Outcome::Grasp {
                grasp,
                alternatives: grasps[1..].to_vec(),
            },
            reason,
            Some(info),
            d,
        )
    } else {
        let trigger = if zone.graspable_rows() == 0 {
            Some(Trigger::NoGraspableRow)
        } else if evaluated.is_empty() {
            Some(Trigger::ZoneShorterThanHand)
        } else if d.windows_xoz_failed > 0 {
            Some(Trigger::XozFailed)
        } else if d.windows_too_deep > 0 {
            Some(Trigger::TooDeep)
        } else if d.windows_not_parallel > 0 {
            Some(Trigger::XoyFailed)
        } else {
            None
        };
        match trigger {
            None => {
                let reason = format!(
                    "all {} windows of graspable rows were rejected by the hand checks (table, cloud): {}",
                    evaluated.len(),
                    summarize_rejections(&evaluated)
                );
                answer(Outcome::NoGrasp, reason, Some(info), d)
            }
            Some(trigger) => {
                let t = Instant::now();
                let plane_points: Vec<Point3<f64>> = match evaluated.first() {
                    Some(e) => object
                        .iter()
                        .filter(|p| {
                            contour
                                .row_index(p.y)
                                .is_some_and(|n| e.window.rows.contains(&n))
                        })
                        .copied()
                        .collect(),
                    None => object.clone(),
                };
                let nv = next_view::next_view(&plane_points, &frame, &view_pose, config)
                    .or_else(|| next_view::next_view(&object, &frame, &view_pose, config));
                d.next_view_ms = ms(t);
                match nv {
                    Some(nv) => {
                        let why = trigger_reason(trigger, &contour, &zone, &evaluated, config);
                        let reason = format!("{why}; {}", rule_reason(&nv, config));
                        let next_view = NextView::new(&nv, trigger);
                        answer(Outcome::NextView { next_view }, reason, Some(info), d)
                    }
                    None => answer(
                        Outcome::NoGrasp,
                        "no grasp and no main plane to choose a next view from".into(),
                        Some(info),
                        d,
                    ),
                }
            }
        }
    };
    if let Some(tr) = trace {
        tr.contour = Some(contour);
        tr.zone = Some(zone);
        tr.evaluated = evaluated;
    }
    result
}

fn fill_counts(d: &mut Diagnostics, c: &isolate::IsolateCounts) {
    d.points_input = c.input;
    d.points_finite_in_range = c.finite_in_range;
    d.points_table = c.table_inliers;
    d.points_above_table = c.above_table;
    d.voxels = c.voxels;
    d.clusters = c.clusters;
    d.points_object = c.object_voxels;
    d.planes_tried = c.planes_tried;
}

fn sensor_inside(points: &[Point3<f64>], sensor: &Point3<f64>) -> bool {
    let (lo, hi) = points.iter().fold(
        (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        ),
        |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)),
    );
    (0..3).all(|k| sensor[k] >= lo[k] && sensor[k] <= hi[k])
}

fn object_info(
    frame: &ObjectFrame,
    object: &[Point3<f64>],
    segmentation: Segmentation,
    table: Option<&geom::Plane>,
) -> ObjectInfo {
    let (lo, hi) = object.iter().fold(
        (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        ),
        |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)),
    );
    let e = hi - lo;
    ObjectInfo {
        world_from_object: Pose::from(&frame.world_from_object),
        extent_m: [e.x, e.y, e.z],
        used_second_axis: frame.used_second_axis,
        segmentation,
        table_plane: table.map(|p| [p.normal.x, p.normal.y, p.normal.z, p.offset]),
    }
}

/// The hand frame in the object frame: x = X (closing), y = −Y (finger
/// width), z = −Z (approach) — a half turn about X.
fn hand_in_object() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

fn to_grasp(e: &Evaluated, frame: &ObjectFrame, config: &PlannerConfig) -> Grasp {
    let hand = e.hand.expect("accepted windows have a hand");
    let xoz = e.xoz.expect("accepted windows have XOZ figures");
    let tcp = frame.world_from_object * Point3::from(hand.tcp);
    let rotation = frame.world_from_object.rotation * hand_in_object();
    let approach = rotation * Vector3::z();
    let pre = tcp - approach * config.gripper.pregrasp_distance_m;
    let q = rotation.quaternion();
    let orientation = [q.i, q.j, q.k, q.w];
    let step = config.search.row_step_m;
    Grasp {
        position: [tcp.x, tcp.y, tcp.z],
        orientation,
        opening_m: hand.opening_m,
        object_width_m: e.window.width_max_m,
        delta_rad: e.window.delta_rad,
        z_diff_m: xoz.z_diff_m,
        score: e.window.score,
        pre_grasp: Pose {
            position: [pre.x, pre.y, pre.z],
            orientation,
        },
        window_y_m: [
            e.window.y_center_m - (e.window.rows.len() - 1) as f64 * step / 2.0,
            e.window.y_center_m + (e.window.rows.len() - 1) as f64 * step / 2.0,
        ],
    }
}

/// Why the view gave no grasp, in words.
fn trigger_reason(
    trigger: Trigger,
    contour: &Contour,
    zone: &Zone,
    evaluated: &[Evaluated],
    config: &PlannerConfig,
) -> String {
    let g = &config.gripper;
    match trigger {
        Trigger::NoGraspableRow => format!(
            "no row narrower than the grasp range {:.3} m (narrowest {:.3} m)",
            g.max_opening_m,
            contour
                .rows
                .iter()
                .map(|r| r.width())
                .fold(f64::INFINITY, f64::min)
        ),
        Trigger::ZoneShorterThanHand => format!(
            "the longest graspable run is {:.3} m along Y, shorter than the hand ({:.3} m)",
            zone.longest_run_m(contour.step),
            g.hand_width_m
        ),
        Trigger::XoyFailed => format!(
            "no window's sides are within {:.3} rad of parallel (best δ = {:.3} rad)",
            config.search.max_delta_rad,
            evaluated
                .iter()
                .map(|e| e.window.delta_rad)
                .fold(f64::INFINITY, f64::min)
        ),
        Trigger::TooDeep => {
            let needed = evaluated
                .iter()
                .filter_map(|e| match e.verdict {
                    Verdict::FingersTooShort { needed_m } => Some(needed_m),
                    _ => None,
                })
                .fold(f64::INFINITY, f64::min);
            format!(
                "the object's sides lie deeper than the fingers reach on every window (least needed {needed:.3} m, fingers {:.3} m)",
                g.finger_depth_m
            )
        }
        Trigger::XozFailed => {
            let failed: Vec<f64> = evaluated
                .iter()
                .filter_map(|e| match e.verdict {
                    Verdict::XozFailed { z_diff_m } => Some(z_diff_m),
                    _ => None,
                })
                .collect();
            format!(
                "XOZ check failed on {} of {} windows (best |Z1 − Z2| = {:.4} m ≥ Z_max {:.4} m)",
                failed.len(),
                evaluated.len(),
                failed.iter().copied().fold(f64::INFINITY, f64::min),
                config.search.z_diff_max_m
            )
        }
    }
}

/// Which of stage H's rules fired, in words.
fn rule_reason(nv: &next_view::NextViewPlan, config: &PlannerConfig) -> String {
    let range = config.gripper.max_opening_m;
    let d = nv.main_plane_width_m;
    match nv.rule {
        next_view::Rule::Tangent => format!(
            "main plane {d:.3} m wide in XOZ > grasp range {range:.3} m → tangent, β = α = {:.1}°",
            nv.alpha_rad.to_degrees()
        ),
        next_view::Rule::Perpendicular => format!(
            "main plane {d:.3} m wide in XOZ ≤ grasp range {range:.3} m → perpendicular, β = π/2 − α = {:.1}°",
            nv.beta_rad.abs().to_degrees()
        ),
    }
}

fn summarize_rejections(evaluated: &[Evaluated]) -> String {
    let (mut table, mut cloud, mut short, mut none) = (0, 0, 0, 0);
    for e in evaluated {
        match e.verdict {
            Verdict::Table { .. } => table += 1,
            Verdict::Cloud { .. } => cloud += 1,
            Verdict::FingersTooShort { .. } => short += 1,
            Verdict::NoBoundary => none += 1,
            Verdict::Accepted | Verdict::XozFailed { .. } | Verdict::NotParallel { .. } => {}
        }
    }
    format!("{table} into the table, {cloud} through other points, {short} with fingers too short, {none} without boundary points")
}
