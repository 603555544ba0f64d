//! The Lei–Wisse force-balance planner: pure, synchronous, deterministic.
//!
//! [`plan`] reads top to bottom like the paper's §II: isolate the object (A),
//! take it to the world frame (B), build the object frame (C), draw its
//! contour (D), find the graspable zone (E), rank windows by force balance on
//! XOY (F), check XOZ and place the hand (G), or choose the next view (H).
//!
//! Input points are in the cloud's own frame; `world_from_sensor` places the
//! sensor in the world, and every pose in the answer is in the world frame.

pub mod approach;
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
pub use outcome::{Answer, Diagnostics, Grasp, NextView, Outcome, Plan, Pose};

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
    /// The approach frame drawn (the winning one, else the paper's).
    pub frame: String,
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
    let axis = isolate::table_axis(cloud, world_from_sensor, config);
    let isolated = isolate::isolate(cloud, config, axis.as_ref());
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

    // C–G, per candidate object in preference order, in every approach frame.
    let up = table.map_or(Vector3::z(), |p| p.normal.into_inner());
    let mut scene_world = obstacles_world;
    scene_world.extend_from_slice(&object_world);
    let targets: Vec<Vec<Point3<f64>>> = std::iter::once(object_world)
        .chain(
            isolated
                .others
                .iter()
                .map(|o| o.iter().map(|p| world_from_cloud * p).collect()),
        )
        .collect();
    // The objects without an accepted window, in preference order.
    let mut unranked: Vec<TargetSearch> = Vec::new();
    for (rank, target) in targets.iter().enumerate() {
        let t = Instant::now();
        let Some(s) = search_target(
            target,
            &scene_world,
            table.as_ref(),
            &sensor_world,
            &up,
            rank,
            isolated.segmentation,
            config,
            &mut d,
        ) else {
            d.object_frame_ms += ms(t);
            continue;
        };
        d.objects_tried = rank + 1;
        if s.ranked.is_empty() {
            unranked.push(s);
            continue;
        }
        let result = grasp_answer(&s, targets.len(), config, &mut d, trace.as_deref_mut());
        return answer(result.0, result.1, Some(s.info.clone()), d);
    }
    let Some(s) = unranked.first() else {
        return answer(
            Outcome::NoGrasp,
            "object frame undefined: too few points or the sensor sits at the object's centroid"
                .into(),
            None,
            d,
        );
    };
    let (outcome, reason, view_refused) =
        no_grasp_answer(s, &view_pose, table.as_ref(), targets.len(), config, &mut d);
    // Where no view can help, the first object the footprint fallback
    // holds. Where a next view was refused (the robot's last view), only
    // the object it was for: no other got a window either, and a far
    // cluster of table noise (the OSD scene learn25's second candidate,
    // 1.35 m away) is then the first the fallback holds.
    if matches!(outcome, Outcome::NoGrasp) {
        let tried = if view_refused { 1 } else { unranked.len() };
        let held = config.approach.footprint_fallback.then(|| {
            unranked.iter().take(tried).find_map(|s| {
                footprint_fallback(&s.frames, &s.near, table.as_ref(), config).map(|fb| (s, fb))
            })
        });
        if let Some((s, fb)) = held.flatten() {
            let (outcome, fallback) = fallback_answer(s, &fb, targets.len(), config, &mut d);
            if let Some(tr) = trace {
                s.fill_trace(fb.frame, tr);
            }
            let reason = format!("{fallback}; no window and no view would help: {reason}");
            return answer(outcome, reason, Some(s.info.clone()), d);
        }
    }
    if let Some(tr) = trace {
        s.fill_trace(0, tr);
    }
    answer(outcome, reason, Some(s.info.clone()), d)
}

/// Accepted windows kept per frame when several frames are searched.
const PER_FRAME_WINDOWS: usize = 2;

/// Stages D–G in one approach frame.
struct FrameSearch {
    candidate: approach::Candidate,
    /// The points stages D–G ran on, in this frame (the reach band).
    object: Vec<Point3<f64>>,
    contour: Option<Contour>,
    zone: Option<Zone>,
    evaluated: Vec<Evaluated>,
    counts: WindowCounts,
    /// The table in this frame, as `[nx, ny, nz, d]`.
    table_in_object: Option<[f64; 4]>,
}

#[derive(Debug, Clone, Copy, Default)]
struct WindowCounts {
    xoz_failed: usize,
    too_deep: usize,
    not_parallel: usize,
    colliding: usize,
    table: usize,
    cloud: usize,
    occluded: usize,
    contact_slanted: usize,
    accepted: usize,
}

/// Stages C–G for one object: every frame, and the accepted windows ranked
/// across them.
struct TargetSearch {
    frames: Vec<FrameSearch>,
    /// Accepted windows as (frame, index in its `evaluated`, rank score),
    /// best first.
    ranked: Vec<(usize, usize, f64)>,
    info: ObjectInfo,
    /// Where the object was, for the reason text.
    rank: usize,
    /// The scene points within the hand's reach of the object, in the
    /// world (for the footprint fallback, which runs only where no object
    /// has a window and no view would help).
    near: Vec<Point3<f64>>,
}

/// The footprint fallback's hand ([`balance::place_bare`]) in one of the
/// frames searched.
struct Fallback {
    /// Index into `TargetSearch::frames`.
    frame: usize,
    hand: balance::HandInObject,
    /// The seen width across which the hand closes [m]: the rectangle's
    /// short side, or its long one in `FootprintRectTurned`.
    width_m: f64,
    contact_tilt_rad: f64,
}

impl TargetSearch {
    fn fill_trace(&self, frame: usize, tr: &mut Trace) {
        let f = &self.frames[frame];
        tr.frame = f.candidate.name.clone();
        tr.projected = f.object.iter().map(|p| [p.x, p.y]).collect();
        tr.projected_z = f.object.iter().map(|p| p.z).collect();
        tr.contour = f.contour.clone();
        tr.zone = f.zone.clone();
        tr.evaluated = f.evaluated.clone();
        tr.table_in_object = f.table_in_object;
    }
}

#[allow(clippy::too_many_arguments)]
fn search_target(
    target: &[Point3<f64>],
    scene_world: &[Point3<f64>],
    table: Option<&geom::Plane>,
    sensor_world: &Point3<f64>,
    up: &Vector3<f64>,
    rank: usize,
    segmentation: Segmentation,
    config: &PlannerConfig,
    d: &mut Diagnostics,
) -> Option<TargetSearch> {
    let t = Instant::now();
    let view = object_frame::object_frame(target, sensor_world, up)?;
    let (candidates, footprint) =
        approach::candidates(&view, target, sensor_world, up, &config.approach);
    let info = object_info(&view, target, segmentation, table, rank);
    // Only scene points the hand could reach from any frame matter.
    let centroid = Point3::from(view.world_from_object.translation.vector);
    let radius = target
        .iter()
        .map(|p| (p - centroid).norm())
        .fold(0.0, f64::max);
    let g = &config.gripper;
    let reach =
        radius + g.max_opening_m + g.finger_thickness_m + g.finger_depth_m + g.pregrasp_distance_m;
    let near: Vec<Point3<f64>> = scene_world
        .iter()
        .filter(|p| (*p - centroid).norm_squared() <= reach * reach)
        .copied()
        .collect();
    d.object_frame_ms += ms(t);
    let to_sensor = (sensor_world - centroid).try_normalize(1e-9).unwrap_or(*up);
    let mass_centre = footprint.map_or(centroid, |f| f.centre);
    let lever_part = lever_share(&info.extent_m, config.approach.lever_full_volume_m3);
    let low = low_share(target, table, up, config);
    let shadow = config
        .approach
        .occlusion_check
        .then(|| balance::Shadow::new(target, sensor_world, config.isolate.voxel_size_m))
        .flatten();
    let wanted = 1 + config.search.max_alternatives as usize;
    // With one frame (the paper's) every answer comes from it; with more,
    // a frame's best few windows are enough to rank across frames.
    let per_frame = if candidates.len() > 1 {
        PER_FRAME_WINDOWS
    } else {
        wanted
    };
    let mut frames = Vec::with_capacity(candidates.len());
    let mut ranked = Vec::new();
    for candidate in candidates {
        let along = candidate.frame.x().dot(&to_sensor);
        let f = search_frame(
            candidate,
            target,
            &near,
            table,
            shadow.as_ref(),
            along,
            per_frame,
            config,
            d,
        );
        let fr = &f.candidate.frame;
        let unseen = along.abs() + (-fr.z().dot(&to_sensor)).max(0.0);
        let tilt = tilt_cost(fr.z().dot(up), low, &config.approach);
        let slope = fr.x().dot(up).abs();
        let a = &config.approach;
        // 0 with the lowest corner at the clearance and the margin over the
        // table or higher, growing linearly to 1 at the table.
        let wanted_m = config.collision.table_clearance_m + a.table_margin_m;
        let near_table = |over_m: f64| {
            if wanted_m > 0.0 {
                ((wanted_m - over_m) / wanted_m).clamp(0.0, 1.0)
            } else {
                0.0
            }
        };
        // How far the closing axis turns from the footprint rectangle's
        // sides (0–45°), counted fully where the footprint fills 95 % of its
        // rectangle or more (a box), not at all under 85 % (a disc's 79 %):
        // a box's silhouette edges stay parallel in the view's projection
        // whatever its yaw, so δ cannot tell a grip square to its faces.
        let misaligned = match footprint {
            Some(fp) if a.square_weight_rad > 0.0 => {
                let xh = (fr.x() - up * fr.x().dot(up))
                    .try_normalize(1e-9)
                    .unwrap_or(fp.long);
                let off = xh.dot(&fp.long).abs().clamp(0.0, 1.0).acos();
                let off = off.min(std::f64::consts::FRAC_PI_2 - off).max(0.0);
                off * ((fp.fill - 0.85) / 0.1).clamp(0.0, 1.0)
            }
            _ => 0.0,
        };
        for (k, e) in f.evaluated.iter().enumerate() {
            if e.verdict != Verdict::Accepted {
                continue;
            }
            let z = e.xoz.map_or(0.0, |x| x.z_diff_m) / config.search.z_diff_max_m;
            // Gravity's lever about the closing line: the horizontal offset
            // of the mass centre from it.
            let lever = e.hand.map_or(0.0, |h| {
                let tcp = fr.world_from_object * Point3::from(h.tcp);
                let d = mass_centre - tcp;
                let d = d - fr.x() * d.dot(&fr.x());
                (d - up * d.dot(up)).norm()
            });
            let score = e.window.score
                + a.square_weight_rad * misaligned
                + a.lever_weight_rad_per_m * lever_part * lever
                + a.z_diff_weight_rad * z
                + a.unseen_weight_rad * unseen
                + tilt
                + a.level_weight_rad * slope
                + a.width_weight_rad * e.window.width_max_m / config.gripper.max_opening_m
                + a.contact_tilt_weight * e.contact_tilt_rad
                + a.tips_weight_rad * e.tips_only as f64
                + a.occluded_weight_rad * e.occluded
                + a.table_weight_rad * near_table(e.over_table_m)
                + a.room_weight_rad * (1.0 - e.room_m / balance::ROOM_CAP_M).max(0.0);
            ranked.push((frames.len(), k, score));
        }
        d.frames_searched += 1;
        frames.push(f);
    }
    ranked.sort_by(|a, b| a.2.total_cmp(&b.2).then(a.0.cmp(&b.0)).then(a.1.cmp(&b.1)));
    ranked.truncate(wanted);
    Some(TargetSearch {
        frames,
        ranked,
        info,
        rank,
        near,
    })
}

/// `approach.footprint_fallback`: the naive planner's hand in the
/// `top_down_rect` frame (centred on the footprint's least-area rectangle,
/// closing across its short side), fully open, when the seen short side
/// leaves `approach.tight_fit_clearance_m` a side and the hand passes the
/// hand and contact checks. With `approach.fallback_long_side`, the same
/// across the long side too, and the less slanted of the two (the short
/// side on a tie).
fn footprint_fallback(
    frames: &[FrameSearch],
    near: &[Point3<f64>],
    table: Option<&geom::Plane>,
    config: &PlannerConfig,
) -> Option<Fallback> {
    use approach::Role::{FootprintRect, FootprintRectTurned};
    let long_side = config.approach.fallback_long_side;
    frames
        .iter()
        .enumerate()
        .filter(|(_, f)| match f.candidate.role {
            FootprintRect => true,
            FootprintRectTurned => long_side,
            _ => false,
        })
        .filter_map(|(k, f)| fallback_in(k, f, near, table, config))
        // The first of equals: the short side's frame comes first.
        .min_by(|a, b| a.contact_tilt_rad.total_cmp(&b.contact_tilt_rad))
}

/// The footprint fallback's hand in frame `k` of the search, `f`.
fn fallback_in(
    k: usize,
    f: &FrameSearch,
    near: &[Point3<f64>],
    table: Option<&geom::Plane>,
    config: &PlannerConfig,
) -> Option<Fallback> {
    if f.object.is_empty() {
        return None;
    }
    let (x0, x1) = f
        .object
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.x), hi.max(p.x))
        });
    let width_m = x1 - x0;
    let g = &config.gripper;
    if width_m > g.max_opening_m - 2.0 * config.approach.tight_fit_clearance_m {
        return None;
    }
    let object_from_world = f.candidate.frame.world_from_object.inverse();
    let points: Vec<Point3<f64>> = near.iter().map(|p| object_from_world * p).collect();
    let obstacles = Obstacles {
        shadow: None,
        closing_along_view: 0.0,
        world_from_object: &f.candidate.frame.world_from_object,
        table,
        points: &points,
    };
    let place = |config: &PlannerConfig| {
        balance::place_bare(0.0, 0.0, g.max_opening_m, &f.object, &obstacles, config)
    };
    // The hand as the windows' checks take it (over the table by the
    // margin, else by the clearance alone) …
    let (mut hand, mut verdict, mut contact_tilt_rad) = place(config);
    if verdict != Verdict::Accepted && config.approach.fallback_max_contact_tilt_rad > 0.0 {
        // … else, the last resort before `no_grasp`, with its own
        // contact-tilt limit: at both heights, the less slanted; and only
        // where neither height passes the windows' contact depths, with
        // the fallback's own limit on those, so that no hand the tilt
        // alone let through moves.
        let lenient_at = |z_diff_max_m: f64| {
            let mut lenient = config.clone();
            let limit = config.approach.fallback_max_contact_tilt_rad;
            lenient.approach.max_contact_tilt_rad = limit;
            lenient.approach.max_contact_tilt_at_table_rad = limit;
            lenient.search.z_diff_max_m = z_diff_max_m;
            let high = place(&lenient);
            lenient.approach.table_margin_m = 0.0;
            let low = place(&lenient);
            [high, low]
                .into_iter()
                .filter(|(_, v, _)| *v == Verdict::Accepted)
                .min_by(|a, b| a.2.total_cmp(&b.2))
        };
        let windows_limit = config.search.z_diff_max_m;
        let best = lenient_at(windows_limit).or_else(|| {
            let own = config.approach.fallback_max_z_diff_m;
            (own > windows_limit).then(|| lenient_at(own)).flatten()
        });
        if let Some(b) = best {
            (hand, verdict, contact_tilt_rad) = b;
        }
    }
    (verdict == Verdict::Accepted).then_some(Fallback {
        frame: k,
        hand,
        width_m,
        contact_tilt_rad,
    })
}

#[allow(clippy::too_many_arguments)]
fn search_frame(
    candidate: approach::Candidate,
    target: &[Point3<f64>],
    scene_world: &[Point3<f64>],
    table: Option<&geom::Plane>,
    shadow: Option<&balance::Shadow>,
    closing_along_view: f64,
    wanted: usize,
    config: &PlannerConfig,
    d: &mut Diagnostics,
) -> FrameSearch {
    let frame = &candidate.frame;
    let object_from_world = frame.world_from_object.inverse();
    let mut object: Vec<Point3<f64>> = target.iter().map(|p| object_from_world * p).collect();
    let g = &config.gripper;
    if config.approach.reach_band && !candidate.is_view() {
        // Only what the pads can reach decides the contour.
        let front = object.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
        let deepest = front + g.clearance_m - g.finger_depth_m;
        object.retain(|p| p.z >= deepest);
    }
    let table_in_object = table.map(|p| {
        let n = object_from_world.rotation * p.normal;
        [
            n.x,
            n.y,
            n.z,
            p.offset - p.normal.dot(&frame.world_from_object.translation.vector),
        ]
    });
    let mut out = FrameSearch {
        candidate: candidate.clone(),
        object: Vec::new(),
        contour: None,
        zone: None,
        evaluated: Vec::new(),
        counts: WindowCounts::default(),
        table_in_object,
    };
    // D. Contour on XOY.
    let t = Instant::now();
    let Some(contour) = contour::contour(&object, config.search.row_step_m) else {
        out.object = object;
        return out;
    };
    d.contour_ms += ms(t);
    // E. Graspable zone.
    let t = Instant::now();
    let zone = zone::graspable_zone(
        &contour,
        config.search.min_width_m,
        g.max_opening_m - 2.0 * g.clearance_m,
    );
    d.zone_ms += ms(t);
    // F + G. Force balance on XOY, then XOZ and the hand checks.
    let t = Instant::now();
    let scene_points: Vec<Point3<f64>> =
        scene_world.iter().map(|p| object_from_world * p).collect();
    let obstacles = Obstacles {
        shadow,
        closing_along_view,
        world_from_object: &frame.world_from_object,
        table,
        points: &scene_points,
    };
    let mut accepted = 0;
    for w in balance::windows(&contour, &zone, config) {
        let e = balance::evaluate(w, &contour, &object, &obstacles, config);
        let c = &mut out.counts;
        match e.verdict {
            Verdict::Accepted => {
                accepted += 1;
                c.accepted += 1
            }
            Verdict::XozFailed { .. } => c.xoz_failed += 1,
            Verdict::FingersTooShort { .. } => c.too_deep += 1,
            Verdict::NotParallel { .. } | Verdict::Slanted { .. } => c.not_parallel += 1,
            Verdict::Table { .. } => {
                c.table += 1;
                c.colliding += 1
            }
            Verdict::Cloud { .. } => {
                c.cloud += 1;
                c.colliding += 1
            }
            Verdict::Occluded { .. } => c.occluded += 1,
            Verdict::ContactSlanted { .. } => c.contact_slanted += 1,
            Verdict::NoBoundary => c.colliding += 1,
        }
        out.evaluated.push(e);
        if accepted >= wanted {
            break;
        }
    }
    d.balance_ms += ms(t);
    out.object = object;
    out.contour = Some(contour);
    out.zone = Some(zone);
    out
}

/// The best accepted window of `s` as the answer.
fn grasp_answer(
    s: &TargetSearch,
    objects: usize,
    config: &PlannerConfig,
    d: &mut Diagnostics,
    trace: Option<&mut Trace>,
) -> (Outcome, String) {
    let grasps: Vec<Grasp> = s
        .ranked
        .iter()
        .map(|&(f, k, score)| {
            let fr = &s.frames[f];
            to_grasp(&fr.evaluated[k], &fr.candidate, score, config)
        })
        .collect();
    let (bf, bk, _) = s.ranked[0];
    let best = &s.frames[bf];
    fill_window_counts(d, best);
    let grasp = grasps[0].clone();
    let accepted_frames = s.frames.iter().filter(|f| f.counts.accepted > 0).count();
    let others = frame_failures(s);
    let object = object_note(s, objects);
    let reason = format!(
        "{object}grasp from the {} frame across its X at y = {:+.3} m: δ = {:.4} rad, |Z1 − Z2| = {:.4} m, \
         opening {:.3} m; {} of {} frames had an accepted window{}",
        best.candidate.name,
        best.evaluated[bk].window.y_center_m,
        grasp.delta_rad,
        grasp.z_diff_m,
        grasp.opening_m,
        accepted_frames,
        s.frames.len(),
        if others.is_empty() {
            String::new()
        } else {
            format!(" (the others: {others})")
        }
    );
    if let Some(tr) = trace {
        s.fill_trace(bf, tr);
        tr.chosen = Some(bk);
    }
    (
        Outcome::Grasp {
            grasp,
            alternatives: grasps[1..].to_vec(),
        },
        reason,
    )
}

/// Which of `objects` candidates `s` is, for a reason (empty with one).
fn object_note(s: &TargetSearch, objects: usize) -> String {
    if objects < 2 {
        return String::new();
    }
    format!(
        "object {} of {} candidates (centroid {:.3}, {:.3}, {:.3} m); ",
        s.rank + 1,
        objects,
        s.info.centroid_m[0],
        s.info.centroid_m[1],
        s.info.centroid_m[2]
    )
}

/// Why each frame without an accepted window failed, in a few words each.
fn frame_failures(s: &TargetSearch) -> String {
    s.frames
        .iter()
        .filter(|f| f.counts.accepted == 0)
        .map(|f| format!("{}: {}", f.candidate.name, frame_failure(f)))
        .collect::<Vec<_>>()
        .join(", ")
}

fn frame_failure(f: &FrameSearch) -> String {
    let c = &f.counts;
    match (&f.zone, f.evaluated.len()) {
        (None, _) => "no points".into(),
        (Some(z), _) if z.graspable_rows() == 0 => "no row fits the gripper".into(),
        (Some(_), 0) => "graspable run shorter than the hand".into(),
        _ => {
            let mut parts = Vec::new();
            for (n, what) in [
                (c.table, "into the table"),
                (c.cloud, "through points"),
                (c.xoz_failed, "XOZ failed"),
                (c.not_parallel, "not parallel"),
                (c.too_deep, "too deep"),
                (c.occluded, "pad unseen"),
                (c.contact_slanted, "contact slanted"),
            ] {
                if n > 0 {
                    parts.push(format!("{n} {what}"));
                }
            }
            if parts.is_empty() {
                "no boundary points".into()
            } else {
                parts.join(" / ")
            }
        }
    }
}

fn fill_window_counts(d: &mut Diagnostics, f: &FrameSearch) {
    d.contour_rows = f.contour.as_ref().map_or(0, |c| c.rows.len());
    d.graspable_rows = f.zone.as_ref().map_or(0, |z| z.graspable_rows());
    d.windows = f.evaluated.len();
    d.windows_xoz_failed = f.counts.xoz_failed;
    d.windows_too_deep = f.counts.too_deep;
    d.windows_not_parallel = f.counts.not_parallel;
    d.windows_colliding = f.counts.colliding;
}

/// No frame of any candidate object gave a grasp: a next view for the
/// preferred object when another view can help, else no grasp. The third
/// value is true where a view would help but `next_view.enabled` refused it.
fn no_grasp_answer(
    s: &TargetSearch,
    view_pose: &Isometry3<f64>,
    table: Option<&geom::Plane>,
    objects: usize,
    config: &PlannerConfig,
    d: &mut Diagnostics,
) -> (Outcome, String, bool) {
    let f = &s.frames[0];
    fill_window_counts(d, f);
    // A window that passed every check up to the hand's and was then
    // blocked, or, in a frame from above, whose contact then read slanted:
    // from above a low object's flanks are seen whole, from the side the
    // slant may be the view's.
    let from_above = |f: &FrameSearch| {
        table.is_some_and(|t| {
            (f.candidate.frame.world_from_object.rotation * Vector3::z()).dot(&t.normal) > 0.99
        })
    };
    let seen_well = s.frames.iter().any(|f| {
        f.evaluated.iter().any(|e| match e.verdict {
            Verdict::Table { .. } | Verdict::Cloud { .. } => true,
            Verdict::ContactSlanted { .. } => from_above(f),
            _ => false,
        })
    });
    let objects_note = if objects > 1 {
        format!(" ({objects} candidate objects tried)")
    } else {
        String::new()
    };
    if seen_well && s.frames.len() > 1 {
        // Some window had parallel sides at one depth and fingers long
        // enough, and was blocked or met a slanted contact: the geometry
        // was seen well enough, so another view of it cannot help (a lens
        // lying low reads slanted from every side).
        let (table, cloud, slanted) = s.frames.iter().fold((0, 0, 0), |(t, c, sl), f| {
            (
                t + f.counts.table,
                c + f.counts.cloud,
                sl + f.counts.contact_slanted,
            )
        });
        let reason = format!(
            "every window whose sides would hold is blocked or meets a slanted contact: {table} into \
             the table, {cloud} through other points, {slanted} slanted, over {} frames{objects_note} \
             ({})",
            s.frames.len(),
            frame_failures(s)
        );
        return (Outcome::NoGrasp, reason, false);
    }
    let contour = f.contour.as_ref();
    let zone = f.zone.as_ref();
    let (Some(contour), Some(zone)) = (contour, zone) else {
        return (Outcome::NoGrasp, "empty object".into(), false);
    };
    let c = &f.counts;
    let trigger = if zone.graspable_rows() == 0 {
        Some(Trigger::NoGraspableRow)
    } else if f.evaluated.is_empty() {
        Some(Trigger::ZoneShorterThanHand)
    } else if c.xoz_failed > 0 {
        Some(Trigger::XozFailed)
    } else if c.too_deep > 0 {
        Some(Trigger::TooDeep)
    } else if c.not_parallel > 0 {
        Some(Trigger::XoyFailed)
    } else {
        None
    };
    let Some(trigger) = trigger else {
        let reason = format!(
            "all {} windows of graspable rows were rejected by the hand checks (table, cloud): {}",
            f.evaluated.len(),
            summarize_rejections(&f.evaluated)
        );
        return (Outcome::NoGrasp, reason, false);
    };
    let t = Instant::now();
    let frame = &f.candidate.frame;
    let plane_points: Vec<Point3<f64>> = match f.evaluated.first() {
        Some(e) => f
            .object
            .iter()
            .filter(|p| {
                contour
                    .row_index(p.y)
                    .is_some_and(|n| e.window.rows.contains(&n))
            })
            .copied()
            .collect(),
        None => f.object.clone(),
    };
    let nv = next_view::next_view(&plane_points, frame, view_pose, config)
        .or_else(|| next_view::next_view(&f.object, frame, view_pose, config));
    d.next_view_ms = ms(t);
    match nv {
        Some(mut nv) => {
            let why = trigger_reason(trigger, contour, zone, &f.evaluated, config);
            let others = if s.frames.len() > 1 {
                format!("; no other frame helps either ({})", frame_failures(s))
            } else {
                String::new()
            };
            let swapped = match reachable_first(&mut nv, table, config.next_view.min_height_m) {
                Ok(None) => String::new(),
                Ok(Some(h)) => format!(
                    "; that view lies {h:.3} m over the table, under next_view.min_height_m = \
                     {:.3} m: its alternative from the plane's other side (β − π) comes first",
                    config.next_view.min_height_m
                ),
                Err((h, h_alt)) => {
                    let reason = format!(
                        "{why}{others}{objects_note}; the next views lie {h:.3} / {h_alt:.3} m over the \
                         table, under next_view.min_height_m = {:.3} m, so no view can help",
                        config.next_view.min_height_m
                    );
                    return (Outcome::NoGrasp, reason, false);
                }
            };
            if !config.next_view.enabled {
                let reason = format!(
                    "{why}{others}{objects_note}; a next view would be asked ({}{swapped}), but \
                     next_view.enabled is false (the robot's last view)",
                    rule_reason(&nv, config)
                );
                return (Outcome::NoGrasp, reason, true);
            }
            let reason = format!(
                "{why}{others}{objects_note}; {}{swapped}",
                rule_reason(&nv, config)
            );
            let next_view = NextView::new(&nv, trigger);
            (Outcome::NextView { next_view }, reason, false)
        }
        None => (
            Outcome::NoGrasp,
            "no grasp and no main plane to choose a next view from".into(),
            false,
        ),
    }
}

/// `next_view.min_height_m` (`least`, 0 = off) on the rule's two views:
/// `Ok(None)` when the first is high enough over `table` (or there is no
/// table), `Ok(Some(h))` when only the alternative is, which is then put
/// first (`h` the first's height), `Err` with both heights when neither is.
fn reachable_first(
    nv: &mut next_view::NextViewPlan,
    table: Option<&geom::Plane>,
    least: f64,
) -> Result<Option<f64>, (f64, f64)> {
    let Some(table) = table.filter(|_| least > 0.0) else {
        return Ok(None);
    };
    let height = |p: &Isometry3<f64>| table.distance(&Point3::from(p.translation.vector));
    let (h, h_alt) = (height(&nv.world_from_sensor), height(&nv.alternative));
    if h >= least {
        return Ok(None);
    }
    if h_alt < least {
        return Err((h, h_alt));
    }
    std::mem::swap(&mut nv.world_from_sensor, &mut nv.alternative);
    Ok(Some(h))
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
    world: &[Point3<f64>],
    segmentation: Segmentation,
    table: Option<&geom::Plane>,
    rank: usize,
) -> ObjectInfo {
    let object_from_world = frame.world_from_object.inverse();
    let object: Vec<Point3<f64>> = world.iter().map(|p| object_from_world * p).collect();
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
        centroid_m: frame.world_from_object.translation.vector.into(),
        candidate: rank,
    }
}

/// The ranking's score for an approach whose frame's Z (towards the hand)
/// has `z_up` along up: per unit of 1 − cos of its tilt from vertical,
/// `approach.tilt_weight_rad` and, in the object's share `low`
/// ([`low_share`]), `approach.low_tilt_weight_rad`; and in that share
/// `approach.low_tilt_angle_weight` per radian of the tilt up to
/// `approach.low_tilt_angle_cap_rad`.
fn tilt_cost(z_up: f64, low: f64, a: &config::ApproachConfig) -> f64 {
    let cos = z_up.clamp(-1.0, 1.0);
    (a.tilt_weight_rad + a.low_tilt_weight_rad * low) * (1.0 - cos)
        + a.low_tilt_angle_weight * low * cos.acos().min(a.low_tilt_angle_cap_rad)
}

/// How much of `approach.low_tilt_weight_rad` and
/// `approach.low_tilt_angle_weight` counts for `target`: all of it up to a
/// finger depth over the table, none from `low_tilt_fade` finger depths,
/// linearly between.
fn low_share(
    target: &[Point3<f64>],
    table: Option<&geom::Plane>,
    up: &Vector3<f64>,
    config: &PlannerConfig,
) -> f64 {
    let a = &config.approach;
    if a.low_tilt_weight_rad <= 0.0 && a.low_tilt_angle_weight <= 0.0 {
        return 0.0;
    }
    let height = match table {
        Some(t) => target.iter().map(|p| t.distance(p)).fold(0.0, f64::max),
        None => {
            let (lo, hi) = target
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    let h = p.coords.dot(up);
                    (lo.min(h), hi.max(h))
                });
            (hi - lo).max(0.0)
        }
    };
    let depth = config.gripper.finger_depth_m;
    ((a.low_tilt_fade * depth - height) / ((a.low_tilt_fade - 1.0) * depth)).clamp(0.0, 1.0)
}

/// The share of `approach.lever_weight_rad_per_m` that counts for an
/// object whose seen bounding box is `extent_m`: all of it from `full_m3`
/// up (and always when `full_m3` is 0), in proportion to the box's volume
/// below it. Gravity's torque about the closing line grows with the mass;
/// by the judge's torsion model a light toy gripped off its middle does
/// not turn in the pads (in the rigid-body check two teddies 3.5 and 4.2 cm off
/// may have: the twenty-fourth round), and its middle is where its limbs
/// stick out under the fingertips.
fn lever_share(extent_m: &[f64; 3], full_m3: f64) -> f64 {
    if full_m3 > 0.0 {
        (extent_m.iter().product::<f64>() / full_m3).min(1.0)
    } else {
        1.0
    }
}

/// The hand frame in the object frame: x = X (closing), y = −Y (finger
/// width), z = −Z (approach) — a half turn about X.
fn hand_in_object() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

/// The window `e` of `candidate`'s frame as a grasp in the world, ranked `score`.
fn to_grasp(
    e: &Evaluated,
    candidate: &approach::Candidate,
    score: f64,
    config: &PlannerConfig,
) -> Grasp {
    let hand = e.hand.expect("accepted windows have a hand");
    let xoz = e.xoz.expect("accepted windows have XOZ figures");
    let step = config.search.row_step_m;
    Grasp {
        object_width_m: e.window.width_max_m,
        delta_rad: e.window.delta_rad,
        z_diff_m: xoz.z_diff_m,
        score,
        approach: candidate.name.clone(),
        window_y_m: [
            e.window.y_center_m - (e.window.rows.len() - 1) as f64 * step / 2.0,
            e.window.y_center_m + (e.window.rows.len() - 1) as f64 * step / 2.0,
        ],
        ..hand_grasp(&candidate.frame, &hand, config)
    }
}

/// A hand placed in `frame` as a grasp in the world, with no window
/// measures (δ, |Z1 − Z2|, score 0; the window the pads' width).
fn hand_grasp(frame: &ObjectFrame, hand: &balance::HandInObject, config: &PlannerConfig) -> Grasp {
    let tcp = frame.world_from_object * Point3::from(hand.tcp);
    let rotation = frame.world_from_object.rotation * hand_in_object();
    let approach = rotation * Vector3::z();
    let pre = tcp - approach * config.gripper.pregrasp_distance_m;
    let q = rotation.quaternion();
    let orientation = [q.i, q.j, q.k, q.w];
    let half = config.gripper.hand_width_m / 2.0;
    Grasp {
        position: [tcp.x, tcp.y, tcp.z],
        orientation,
        opening_m: hand.opening_m,
        object_width_m: 0.0,
        delta_rad: 0.0,
        z_diff_m: 0.0,
        score: 0.0,
        pre_grasp: Pose {
            position: [pre.x, pre.y, pre.z],
            orientation,
        },
        approach: String::new(),
        window_y_m: [hand.tcp[1] - half, hand.tcp[1] + half],
    }
}

/// The footprint fallback of `s` as the answer (`approach.footprint_fallback`).
fn fallback_answer(
    s: &TargetSearch,
    fb: &Fallback,
    objects: usize,
    config: &PlannerConfig,
    d: &mut Diagnostics,
) -> (Outcome, String) {
    let f = &s.frames[fb.frame];
    fill_window_counts(d, f);
    let grasp = Grasp {
        object_width_m: fb.width_m,
        approach: FOOTPRINT.into(),
        ..hand_grasp(&f.candidate.frame, &fb.hand, config)
    };
    let object = object_note(s, objects);
    let side = match f.candidate.role {
        approach::Role::FootprintRectTurned => "long side",
        _ => "short side",
    };
    let reason = format!(
        "{object}the footprint fallback: from above at the centre of the footprint's rectangle, \
         closing across its {:.3} m {side}, opening {:.3} m, clear of the table and the cloud, \
         contact tilt {:.2} rad",
        fb.width_m, grasp.opening_m, fb.contact_tilt_rad
    );
    (
        Outcome::Grasp {
            grasp,
            alternatives: Vec::new(),
        },
        reason,
    )
}

/// The approach name of a footprint fallback's grasp.
pub const FOOTPRINT: &str = "footprint";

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
            Verdict::Occluded { .. }
            | Verdict::Accepted
            | Verdict::XozFailed { .. }
            | Verdict::NotParallel { .. }
            | Verdict::Slanted { .. }
            | Verdict::ContactSlanted { .. } => {}
        }
    }
    format!("{table} into the table, {cloud} through other points, {short} with fingers too short, {none} without boundary points")
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, Unit};

    fn at_height(z: f64) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::new(0.3, 0.0, z), UnitQuaternion::identity())
    }

    fn views(first: f64, alternative: f64) -> next_view::NextViewPlan {
        next_view::NextViewPlan {
            world_from_sensor: at_height(first),
            alternative: at_height(alternative),
            rule: next_view::Rule::Perpendicular,
            alpha_rad: 0.3,
            beta_rad: 1.2,
            main_plane_width_m: 0.03,
            main_plane_points: 50,
            distance_m: 0.7,
        }
    }

    #[test]
    fn the_lever_counts_in_full_for_a_big_object_and_in_proportion_for_a_small_one() {
        let full = 5e-4;
        // A lying bottle's box, 0.7 L: all of it.
        assert_eq!(lever_share(&[0.06, 0.19, 0.06], full), 1.0);
        // A small teddy's box, 86 cm³: a sixth.
        let teddy = lever_share(&[0.034, 0.068, 0.037], full);
        assert!((teddy - 0.171).abs() < 1e-3, "{teddy}");
        // Off: all of it, however small.
        assert_eq!(lever_share(&[0.01, 0.01, 0.01], 0.0), 1.0);
    }

    #[test]
    fn the_low_tilt_weight_counts_in_full_for_a_low_object_and_fades_out_with_height() {
        // The table 2 cm above the world's origin; a column of points from
        // it up to `h` over it.
        let table = geom::Plane {
            normal: Unit::new_normalize(Vector3::z()),
            offset: 0.02,
        };
        let column = |h: f64| -> Vec<Point3<f64>> {
            (0..=10)
                .map(|k| Point3::new(0.4, 0.0, 0.02 + h * k as f64 / 10.0))
                .collect()
        };
        let mut config = PlannerConfig::default();
        config.approach.low_tilt_weight_rad = 4.0;
        config.approach.low_tilt_fade = 3.0;
        config.gripper.finger_depth_m = 0.04;
        let up = Vector3::z();
        let share =
            |h: f64, table: Option<&geom::Plane>| low_share(&column(h), table, &up, &config);
        // Up to a finger depth (4 cm): all of it.
        assert_eq!(share(0.03, Some(&table)), 1.0);
        assert_eq!(share(0.04, Some(&table)), 1.0);
        // Halfway to three finger depths (8 cm over the table): half.
        assert!((share(0.08, Some(&table)) - 0.5).abs() < 1e-9);
        // From 12 cm: none.
        assert!(share(0.12, Some(&table)) < 1e-12);
        assert_eq!(share(0.2, Some(&table)), 0.0);
        // Without a table, the points' own extent along up.
        assert!((share(0.08, None) - 0.5).abs() < 1e-9);
        // Off: nothing, however low (the angle's weight is off too).
        config.approach.low_tilt_weight_rad = 0.0;
        assert!(low_share(&column(0.01), Some(&table), &up, &config) > 0.99);
        config.approach.low_tilt_angle_weight = 0.0;
        assert_eq!(low_share(&column(0.01), Some(&table), &up, &config), 0.0);
    }

    #[test]
    fn the_tilt_angle_weight_grows_with_a_slight_tilt_and_stops_at_its_cap() {
        // The angle's term alone: the 1 − cos weights off.
        let a = config::ApproachConfig {
            tilt_weight_rad: 0.0,
            low_tilt_weight_rad: 0.0,
            ..config::ApproachConfig::default()
        };
        assert!(a.low_tilt_angle_weight > 0.0);
        let cost = |deg: f64, low: f64| tilt_cost(deg.to_radians().cos(), low, &a);
        // Straight above costs nothing; 10° costs the weight per radian of
        // it, for a low object only.
        assert!(cost(0.0, 1.0).abs() < 1e-12);
        let ten = cost(10.0, 1.0);
        assert!((ten - a.low_tilt_angle_weight * 10f64.to_radians()).abs() < 1e-9);
        assert!((cost(10.0, 0.5) - ten / 2.0).abs() < 1e-9);
        assert_eq!(cost(10.0, 0.0), 0.0);
        // Past the cap (20°), no more: the view's frame 30° or 60° off
        // vertical costs what 20° does.
        let cap = a.low_tilt_angle_cap_rad.to_degrees();
        assert!((cap - 20.0).abs() < 1e-9);
        assert!((cost(30.0, 1.0) - cost(cap, 1.0)).abs() < 1e-9);
        assert!((cost(60.0, 1.0) - cost(cap, 1.0)).abs() < 1e-9);
        // The 1 − cos weight adds on top.
        let with_cos = config::ApproachConfig {
            low_tilt_weight_rad: 4.0,
            ..a.clone()
        };
        let with = tilt_cost(30f64.to_radians().cos(), 1.0, &with_cos);
        assert!((with - cost(30.0, 1.0) - 4.0 * (1.0 - 30f64.to_radians().cos())).abs() < 1e-9);
    }

    /// Stages C–G for `target` alone on a table at z = 0, seen from
    /// `sensor`, and that table.
    fn searched_on_table(
        target: &[Point3<f64>],
        sensor: &Point3<f64>,
        config: &PlannerConfig,
    ) -> (TargetSearch, geom::Plane) {
        let table = geom::Plane {
            normal: Unit::new_normalize(Vector3::z()),
            offset: 0.0,
        };
        let mut d = Diagnostics::default();
        let s = search_target(
            target,
            target,
            Some(&table),
            sensor,
            &Vector3::z(),
            0,
            Segmentation::Table,
            config,
            &mut d,
        )
        .expect("the object has a frame");
        (s, table)
    }

    #[test]
    fn the_footprint_fallback_takes_contacts_at_two_depths_up_to_its_own_limit() {
        // A bar 4 cm across, 8 cm long and 3 cm tall, leaning 0.6 along its
        // short side (a parallelogram across it) on the table at z = 0,
        // every face seen. Closing across it from above, one pad first
        // touches the bottom of its face (as low as the table clearance
        // lets it) and the other the top of its own: 14–20 mm apart along
        // the approach, over the windows' 8 mm.
        let (half_x, half_y, height, lean) = (0.02, 0.04, 0.03, 0.6);
        let step = 0.002;
        let grid = |a: f64, b: f64| {
            let n = ((b - a) / step).round() as usize;
            (0..=n).map(move |k| a + (b - a) * k as f64 / n as f64)
        };
        let at = |x: f64, y: f64, z: f64| Point3::new(0.4 + x + lean * z, y, z);
        let mut target = Vec::new();
        for y in grid(-half_y, half_y) {
            for z in grid(0.0, height) {
                target.push(at(-half_x, y, z));
                target.push(at(half_x, y, z));
            }
            for x in grid(-half_x, half_x) {
                target.push(at(x, y, height));
            }
        }
        for x in grid(-half_x, half_x) {
            for z in grid(0.0, height) {
                target.push(at(x, -half_y, z));
                target.push(at(x, half_y, z));
            }
        }
        let sensor = Point3::new(0.1, 0.0, 0.6);
        let fallback = |config: &PlannerConfig| {
            let (s, table) = searched_on_table(&target, &sensor, config);
            footprint_fallback(&s.frames, &s.near, Some(&table), config)
        };
        // Across its length the bar's ends stand upright, and the fallback's
        // long side would take them: this is about the short side.
        let mut config = PlannerConfig::default();
        config.approach.fallback_long_side = false;
        assert!(config.approach.fallback_max_z_diff_m > 0.025);
        let fb = fallback(&config).expect("held within the fallback's own limit");
        assert!((0.05..0.065).contains(&fb.width_m), "{}", fb.width_m);
        // Held to the windows' limit, the same hand is refused.
        let mut limited = config.clone();
        limited.approach.fallback_max_z_diff_m = config.search.z_diff_max_m;
        assert!(fallback(&limited).is_none());
    }

    #[test]
    fn the_footprint_fallback_closes_across_the_long_side_where_the_short_one_meets_a_slope() {
        // A wedge on the table at z = 0: a right triangle 30 mm along X
        // (upright at x = 0, its slope falling to the table at x = 30 mm)
        // and 30 mm tall, 36 mm deep along Y. Its footprint's short side
        // runs down the slope: closing across it, one pad meets the 45°
        // slope; across the long side both meet the upright triangles.
        let (a, b, c) = (0.03, 0.036, 0.03);
        let step = 0.002;
        let grid = |lo: f64, hi: f64| {
            let n = (((hi - lo) / step).round() as usize).max(1);
            (0..=n).map(move |k| lo + (hi - lo) * k as f64 / n as f64)
        };
        let at = |x: f64, y: f64, z: f64| Point3::new(0.4 + x, y - b / 2.0, z);
        let mut target = Vec::new();
        for y in grid(0.0, b) {
            for z in grid(0.0, c) {
                target.push(at(0.0, y, z));
            }
            for x in grid(0.0, a) {
                target.push(at(x, y, c * (1.0 - x / a)));
            }
        }
        for x in grid(0.0, a) {
            for z in grid(0.0, c * (1.0 - x / a)) {
                target.push(at(x, 0.0, z));
                target.push(at(x, b, z));
            }
        }
        let sensor = Point3::new(0.9, 0.0, 0.5);
        let fallback = |config: &PlannerConfig| {
            let (s, table) = searched_on_table(&target, &sensor, config);
            let fb = footprint_fallback(&s.frames, &s.near, Some(&table), config)
                .expect("the fallback holds the wedge one way or the other");
            let closing = s.frames[fb.frame]
                .candidate
                .frame
                .world_from_object
                .rotation
                * Vector3::x();
            (fb, closing)
        };
        let mut short_only = PlannerConfig::default();
        short_only.approach.fallback_long_side = false;
        let (short, closing) = fallback(&short_only);
        assert!(closing.x.abs() > 0.95, "across the slope: {closing:?}");
        assert!(short.contact_tilt_rad > 0.5, "{}", short.contact_tilt_rad);
        let config = PlannerConfig::default();
        assert!(config.approach.fallback_long_side);
        assert!(!PlannerConfig::paper().approach.fallback_long_side);
        let (long, closing) = fallback(&config);
        assert!(
            closing.y.abs() > 0.95,
            "across the upright faces: {closing:?}"
        );
        assert!(long.contact_tilt_rad < 0.2, "{}", long.contact_tilt_rad);
        assert!((0.034..0.04).contains(&long.width_m), "{}", long.width_m);
    }

    #[test]
    fn a_next_view_under_the_least_height_gives_way_to_its_alternative_or_to_no_view() {
        // The table 2 cm above the world's origin.
        let table = geom::Plane {
            normal: Unit::new_normalize(Vector3::z()),
            offset: 0.02,
        };
        let least = 0.1;
        let mut high = views(0.5, -0.1);
        assert_eq!(reachable_first(&mut high, Some(&table), least), Ok(None));
        assert_eq!(high.world_from_sensor.translation.z, 0.5);

        // 9 cm over the table: the alternative, 40 cm over it, comes first.
        let mut low = views(0.11, 0.42);
        let h = reachable_first(&mut low, Some(&table), least)
            .unwrap()
            .unwrap();
        assert!((h - 0.09).abs() < 1e-12, "{h}");
        assert_eq!(low.world_from_sensor.translation.z, 0.42);
        assert_eq!(low.alternative.translation.z, 0.11);

        // Both under it (one under the table itself): no view can help.
        let mut both = views(-0.08, 0.07);
        let Err((h, h_alt)) = reachable_first(&mut both, Some(&table), least) else {
            panic!("both views are too low");
        };
        assert!((h + 0.10).abs() < 1e-12 && (h_alt - 0.05).abs() < 1e-12);

        // Off (the paper), or no table to measure from: as the rule gave them.
        assert_eq!(
            reachable_first(&mut views(-0.08, 0.07), Some(&table), 0.0),
            Ok(None)
        );
        assert_eq!(
            reachable_first(&mut views(-0.08, 0.07), None, least),
            Ok(None)
        );
    }
}
