//! `graspd sim-bench --families`: what a robot meets, not what the planner
//! was built around. Object families (blocks and boxes 1.5–6 cm, balls
//! 3–8 cm, flat things 1–3 cm tall, irregular pebbles, non-convex
//! two-lobed shapes, the built-ins, the YCB meshes), standing and lying at a
//! random place and yaw, seen by a noisy Xtion-class camera 0.45–0.9 m away,
//! 25–80° above the table, from any azimuth. The camera moves freely (no
//! arm): the loop follows at most one next view, as a wrist camera on an arm
//! that can reach it would. Beside graspd, on the same episodes, a naive
//! baseline: top-down at the centre of the object's footprint, closing
//! across its narrow axis.

use std::sync::Arc;

use nalgebra::{Isometry3, Matrix2, Point3, SymmetricEigen, UnitQuaternion, Vector2, Vector3};
use serde::Serialize;

use super::bench::count;
use super::judge::{judge, Failure};
use super::mesh::Mesh;
use super::{look_at, Camera, Noise, Scene, Shape};
use crate::cloud::PointCloud;
use crate::planner::config::PlannerConfig;
use crate::planner::geom::SplitMix64;
use crate::planner::{self, isolate, Grasp, Outcome, Pose};

/// The families, in the order the table prints them.
pub const FAMILIES: [&str; 8] = [
    "blocks",
    "balls",
    "flat",
    "pebbles",
    "lobed",
    "builtins",
    "ycb",
    "ycb_lying",
];

/// One family's figures.
#[derive(Debug, Clone, Serialize)]
pub struct FamilyRow {
    pub family: String,
    pub episodes: usize,
    /// graspd: held at μ = 0.5 from the first view, within two views.
    pub held_1: usize,
    pub held_2: usize,
    /// graspd answered a grasp (held or not) within two views.
    pub grasped: usize,
    /// The naive baseline, on the first view of the same episodes.
    pub baseline_held: usize,
    /// Why graspd's episodes did not end in a held grasp, with counts.
    pub failures: Vec<(String, usize)>,
    /// Mean planner time per view [ms].
    pub plan_ms_mean: f64,
}

/// A closed mesh from a function giving the radius along each unit direction
/// of a UV sphere (`rings` × `segments`), centred at the origin.
fn star_mesh(rings: usize, segments: usize, radius: impl Fn(&Vector3<f64>) -> f64) -> Mesh {
    let mut vertices = vec![Point3::new(0.0, 0.0, radius(&Vector3::z()))];
    for i in 1..rings {
        let th = std::f64::consts::PI * i as f64 / rings as f64;
        for k in 0..segments {
            let ph = std::f64::consts::TAU * k as f64 / segments as f64;
            let d = Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            vertices.push(Point3::from(d * radius(&d)));
        }
    }
    vertices.push(Point3::new(0.0, 0.0, -radius(&-Vector3::z())));
    let last = vertices.len() as u32 - 1;
    let at = |i: usize, k: usize| (1 + (i - 1) * segments + k % segments) as u32;
    let mut triangles = Vec::new();
    for k in 0..segments {
        triangles.push([0, at(1, k), at(1, k + 1)]);
        triangles.push([last, at(rings - 1, k + 1), at(rings - 1, k)]);
    }
    for i in 1..rings - 1 {
        for k in 0..segments {
            triangles.push([at(i, k), at(i + 1, k), at(i + 1, k + 1)]);
            triangles.push([at(i, k), at(i + 1, k + 1), at(i, k + 1)]);
        }
    }
    Mesh::new(vertices, triangles)
}

/// An ellipsoid with semi-axes `a` whose radius is perturbed by smooth
/// random bumps of relative size `bump` (a pebble).
fn pebble(rng: &mut SplitMix64, a: Vector3<f64>, bump: f64) -> Mesh {
    let lobes: Vec<(Vector3<f64>, f64)> = (0..5)
        .map(|_| {
            let d = Vector3::new(rng.normal(), rng.normal(), rng.normal())
                .try_normalize(1e-9)
                .unwrap_or(Vector3::z());
            (d, bump * (2.0 * rng.unit() - 1.0))
        })
        .collect();
    star_mesh(12, 20, |d| {
        let e = 1.0 / ((d.x / a.x).powi(2) + (d.y / a.y).powi(2) + (d.z / a.z).powi(2)).sqrt();
        let f: f64 = lobes
            .iter()
            .map(|(l, s)| s * d.dot(l).max(0.0).powi(3))
            .sum();
        e * (1.0 + f)
    })
}

fn uniform(rng: &mut SplitMix64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.unit()
}

/// A random rotation for "lying" variants: a quarter turn about x or y.
fn maybe_lying(rng: &mut SplitMix64, m: Mesh) -> Mesh {
    match rng.below(3) {
        0 => m,
        1 => {
            let r =
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
            m.mapped(|p| Point3::from(r * p.coords))
        }
        _ => {
            let r =
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
            m.mapped(|p| Point3::from(r * p.coords))
        }
    }
}

/// The YCB meshes the gripper can hold (the master chef can is wider than
/// a 0.10 m gripper opens), from `$GRASPD_DATA` or `../shared/data`.
pub fn ycb_paths() -> Vec<String> {
    let root = std::env::var("GRASPD_DATA").unwrap_or_else(|_| "../shared/data".into());
    [
        "003_cracker_box.obj",
        "004_sugar_box_textured.obj",
        "006_mustard_bottle_textured.obj",
        "021_bleach_cleanser.obj",
        "025_mug.obj",
    ]
    .iter()
    .map(|f| format!("{root}/objects/ycb/{f}"))
    .collect()
}

/// The `k`-th object of `family`, with a label.
fn object(
    family: &str,
    k: usize,
    rng: &mut SplitMix64,
    ycb: &[Shape],
) -> Result<(Shape, String), String> {
    Ok(match family {
        "blocks" => {
            let d = [0; 3].map(|_| uniform(rng, 0.015, 0.06));
            (
                Shape::Box {
                    x: d[0],
                    y: d[1],
                    z: d[2],
                },
                format!(
                    "block {:.0}×{:.0}×{:.0} mm",
                    d[0] * 1e3,
                    d[1] * 1e3,
                    d[2] * 1e3
                ),
            )
        }
        "balls" => {
            let r = uniform(rng, 0.015, 0.04);
            let profile: Vec<(f64, f64)> = (0..=16)
                .map(|i| {
                    let t = std::f64::consts::PI * i as f64 / 16.0;
                    (r * (1.0 - t.cos()), (r * t.sin()).max(1e-4))
                })
                .collect();
            (Shape::Profile(profile), format!("ball ⌀{:.0} mm", 2e3 * r))
        }
        "flat" => {
            let h = uniform(rng, 0.01, 0.03);
            if rng.below(2) == 0 {
                let (x, y) = (uniform(rng, 0.03, 0.09), uniform(rng, 0.03, 0.09));
                (
                    Shape::Box { x, y, z: h },
                    format!("flat box {:.0}×{:.0}×{:.0} mm", x * 1e3, y * 1e3, h * 1e3),
                )
            } else {
                let r = uniform(rng, 0.015, 0.045);
                (
                    Shape::Cylinder {
                        radius: r,
                        height: h,
                    },
                    format!("disc ⌀{:.0}×{:.0} mm", 2e3 * r, h * 1e3),
                )
            }
        }
        "pebbles" => {
            let a = Vector3::new(
                uniform(rng, 0.01, 0.03),
                uniform(rng, 0.01, 0.03),
                uniform(rng, 0.01, 0.04),
            );
            let m = pebble(rng, a, 0.25);
            let m = maybe_lying(rng, m);
            (
                Shape::Mesh(Arc::new(m)),
                format!(
                    "pebble {:.0}×{:.0}×{:.0} mm",
                    2e3 * a.x,
                    2e3 * a.y,
                    2e3 * a.z
                ),
            )
        }
        "lobed" => {
            // Two overlapping pebbles: a body and a head (a duck, a toy, a
            // bent brick) — non-convex.
            let body = Vector3::new(
                uniform(rng, 0.015, 0.035),
                uniform(rng, 0.012, 0.025),
                uniform(rng, 0.012, 0.03),
            );
            let head = body * uniform(rng, 0.45, 0.7);
            let off = Vector3::new(
                body.x * uniform(rng, 0.4, 0.8),
                0.0,
                body.z * uniform(rng, 0.3, 1.1),
            );
            let b = pebble(rng, body, 0.15);
            let h = pebble(rng, head, 0.15).mapped(|p| p + off);
            let m = maybe_lying(rng, b.merged(&h));
            (
                Shape::Mesh(Arc::new(m)),
                format!("lobed {:.0} mm", 2e3 * body.x),
            )
        }
        "builtins" => {
            let name = Shape::BUILTIN[k % Shape::BUILTIN.len()];
            (Shape::builtin(name).expect("built-in"), name.to_string())
        }
        "ycb" | "ycb_lying" => {
            let s = ycb
                .get(k % ycb.len().max(1))
                .ok_or("no YCB meshes loaded")?
                .clone();
            let s = if family == "ycb_lying" { s.lying() } else { s };
            (s, format!("ycb #{}", k % ycb.len()))
        }
        other => {
            return Err(format!(
                "--families: {other:?} is not one of {}",
                FAMILIES.join(", ")
            ))
        }
    })
}

/// A camera `distance` from `target` at `elevation` above the table, from `azimuth`.
pub fn camera_pose(
    target: &Point3<f64>,
    distance: f64,
    elevation: f64,
    azimuth: f64,
) -> Isometry3<f64> {
    let dir = Vector3::new(
        azimuth.cos() * elevation.cos(),
        azimuth.sin() * elevation.cos(),
        elevation.sin(),
    );
    look_at(&(target + dir * distance), target, &Vector3::z())
}

/// The naive baseline: top-down at the centre of the isolated object's
/// footprint, closing across its narrow axis, the fingertips a finger depth
/// below the top or just above the table, whichever is higher.
pub fn naive_grasp(
    cloud: &PointCloud,
    world_from_sensor: &Isometry3<f64>,
    config: &PlannerConfig,
) -> Option<Grasp> {
    let iso = isolate::isolate(cloud, config).ok()?;
    let world_from_cloud = world_from_sensor * cloud.cloud_from_sensor.inverse();
    let pts: Vec<Point3<f64>> = iso.object.iter().map(|p| world_from_cloud * p).collect();
    let table = iso.table.map(|t| t.plane.transformed(&world_from_cloud))?;
    let n = pts.len() as f64;
    let mean = pts
        .iter()
        .fold(Vector2::zeros(), |s, p| s + Vector2::new(p.x, p.y))
        / n;
    let mut c = Matrix2::zeros();
    for p in &pts {
        let d = Vector2::new(p.x, p.y) - mean;
        c += d * d.transpose();
    }
    let e = SymmetricEigen::new(c);
    let minor = if e.eigenvalues[0] < e.eigenvalues[1] {
        0
    } else {
        1
    };
    let narrow = Vector2::new(e.eigenvectors[(0, minor)], e.eigenvectors[(1, minor)]);
    let long = Vector2::new(-narrow.y, narrow.x);
    let span = |a: &Vector2<f64>| {
        pts.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                let t = a.dot(&Vector2::new(p.x, p.y));
                (lo.min(t), hi.max(t))
            })
    };
    let ((n0, n1), (l0, l1)) = (span(&narrow), span(&long));
    let centre = narrow * (n0 + n1) / 2.0 + long * (l0 + l1) / 2.0;
    let g = &config.gripper;
    let top = pts.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
    // Table height under the centre (n·p = offset).
    let tz =
        (table.offset - table.normal.x * centre.x - table.normal.y * centre.y) / table.normal.z;
    let tip = (top + g.clearance_m - g.finger_depth_m).max(tz + config.collision.table_clearance_m);
    let tcp = Point3::new(centre.x, centre.y, tip + g.finger_depth_m / 2.0);
    let x = Vector3::new(narrow.x, narrow.y, 0.0);
    let z = -Vector3::z();
    let y = z.cross(&x);
    let rot =
        nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
    let pose = Isometry3::from_parts(
        tcp.coords.into(),
        UnitQuaternion::from_rotation_matrix(&rot),
    );
    let p = Pose::from(&pose);
    let pre = tcp - z * g.pregrasp_distance_m;
    Some(Grasp {
        position: p.position,
        orientation: p.orientation,
        opening_m: (n1 - n0 + 2.0 * g.clearance_m).min(g.max_opening_m),
        object_width_m: n1 - n0,
        delta_rad: 0.0,
        z_diff_m: 0.0,
        score: 0.0,
        pre_grasp: Pose {
            position: [pre.x, pre.y, pre.z],
            orientation: p.orientation,
        },
        approach: "top_down".into(),
        window_y_m: [l0, l1],
    })
}

/// A failure in a few words, for the table's notes.
fn failure_name(f: Failure) -> &'static str {
    match f {
        Failure::Miss => "missed",
        Failure::TooWide => "too wide",
        Failure::Table => "into the table",
        Failure::Collision => "hit the object",
        Failure::Slips => "slips",
    }
}

/// Runs `episodes` per family with `config`, seeded.
pub fn run(
    families: &[String],
    episodes: usize,
    seed: u64,
    config: &PlannerConfig,
) -> Result<Vec<FamilyRow>, String> {
    let mut ycb = Vec::new();
    if families.iter().any(|f| f.starts_with("ycb")) {
        for p in ycb_paths() {
            ycb.push(Shape::load(&p)?);
        }
    }
    let mut rows = Vec::new();
    for family in families {
        let mut rng = SplitMix64::new(
            seed ^ family
                .bytes()
                .fold(0u64, |h, b| h.wrapping_mul(131).wrapping_add(b as u64)),
        );
        let mut row = FamilyRow {
            family: family.clone(),
            episodes,
            held_1: 0,
            held_2: 0,
            grasped: 0,
            baseline_held: 0,
            failures: Vec::new(),
            plan_ms_mean: 0.0,
        };
        let (mut plan_ms, mut views) = (0.0, 0usize);
        for k in 0..episodes {
            let (shape, label) = object(family, k, &mut rng, &ycb)?;
            let xy = [uniform(&mut rng, 0.3, 0.5), uniform(&mut rng, -0.2, 0.2)];
            let yaw = rng.unit() * std::f64::consts::TAU;
            let scene = Scene::tabletop_at(&shape, xy, yaw);
            let target = Point3::new(xy[0], xy[1], scene.objects_height() / 2.0);
            let distance = uniform(&mut rng, 0.45, 0.9);
            let elevation = uniform(&mut rng, 25.0, 80.0).to_radians();
            let azimuth = rng.unit() * std::f64::consts::TAU;
            let camera = Camera {
                noise: Some(Noise {
                    min_range_m: 0.4,
                    ..Noise::kinect(seed ^ (k as u64).wrapping_mul(0x9E37))
                }),
                ..Camera::xtion()
            };
            let mut pose = camera_pose(&target, distance, elevation, azimuth);
            let first = camera.render(&scene, &pose);
            if let Some(g) = naive_grasp(&first, &pose, config) {
                if judge(&scene, &g, &config.gripper).holds_at(0.5) {
                    row.baseline_held += 1;
                }
            }
            let mut cloud = first;
            let mut view = 1;
            loop {
                let plan = planner::plan(&cloud, &pose, config);
                plan_ms += plan.diagnostics.total_ms;
                views += 1;
                match &plan.outcome {
                    Outcome::Grasp { grasp, .. } => {
                        row.grasped += 1;
                        let j = judge(&scene, grasp, &config.gripper);
                        if j.holds_at(0.5) {
                            if view == 1 {
                                row.held_1 += 1;
                            }
                            row.held_2 += 1;
                        } else {
                            let why = j.failure.map_or("needs μ > 0.5", failure_name);
                            if std::env::var_os("GRASPD_BENCH_DEBUG").is_some() {
                                let hand = grasp.world_from_tcp().rotation;
                                eprintln!(
                                    "{family} #{k} {label} at {xy:.3?}: yaw {:.0}° el {:.0}° d {distance:.2} az {:.0}°, view {view}: {why} (min μ {:.2}, contacts {:.3} m apart, grasp at {:.3?}, closing {:.2?}, approach {:.2?}); object extent {:?}; {}",
                                    yaw.to_degrees(),
                                    elevation.to_degrees(),
                                    azimuth.to_degrees(),
                                    j.min_mu,
                                    j.contact_width_m,
                                    Vector3::from(grasp.position) - target.coords,
                                    hand * Vector3::x(),
                                    hand * Vector3::z(),
                                    plan.object.as_ref().map(|o| o.extent_m),
                                    plan.reason
                                );
                            }
                            count(
                                &mut row.failures,
                                format!("grasp {why} ({})", grasp.approach),
                            );
                        }
                    }
                    Outcome::NextView { next_view } if view < 2 => {
                        // The first candidate view whose camera stays above the table.
                        let next = next_view
                            .candidates()
                            .find(|p| p.translation.vector.z > 0.1);
                        if let Some(p) = next {
                            pose = p;
                            cloud = camera.render(&scene, &pose);
                            view += 1;
                            continue;
                        }
                        count(&mut row.failures, "next view below the table".into());
                    }
                    other => {
                        if std::env::var_os("GRASPD_BENCH_DEBUG").is_some() {
                            eprintln!(
                                "{family} #{k} {label}: el {:.0}° d {distance:.2}, view {view}: {}: {}",
                                elevation.to_degrees(),
                                other.name(),
                                plan.reason
                            );
                        }
                        count(&mut row.failures, other.name().replace('_', " "));
                    }
                }
                break;
            }
        }
        row.plan_ms_mean = plan_ms / views.max(1) as f64;
        rows.push(row);
    }
    Ok(rows)
}

/// The per-family table, graspd beside the naive baseline.
pub fn table(rows: &[FamilyRow]) -> String {
    let pct = |n: usize, d: usize| 100.0 * n as f64 / d.max(1) as f64;
    let mut s = String::from(
        "| family | episodes | graspd held at μ=0.5, 1 view | … within 2 views | naive top-down baseline | plan [ms/view] |\n|---|---|---|---|---|---|\n",
    );
    let (mut e, mut h, mut b) = (0, 0, 0);
    for r in rows {
        s += &format!(
            "| {} | {} | {} ({:.0} %) | {} ({:.0} %) | {} ({:.0} %) | {:.2} |\n",
            r.family,
            r.episodes,
            r.held_1,
            pct(r.held_1, r.episodes),
            r.held_2,
            pct(r.held_2, r.episodes),
            r.baseline_held,
            pct(r.baseline_held, r.episodes),
            r.plan_ms_mean
        );
        e += r.episodes;
        h += r.held_2;
        b += r.baseline_held;
    }
    s += &format!(
        "| **all** | {e} | | {h} ({:.0} %) | {b} ({:.0} %) | |\n",
        pct(h, e),
        pct(b, e)
    );
    s
}
