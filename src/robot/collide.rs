//! The arm's volumes against what is around it, with parry: each link's
//! URDF collision shapes (convex hulls of meshes, primitives as given) and
//! the gripper as boxes, posed by forward kinematics along each move, against
//! the table plane and the points of the scene. This file is the only place
//! parry's glam types are converted: [`to_pose`], [`from_pose`],
//! [`to_vector`] and [`from_vector`] (the simulator's rapier, built on the same parry, uses
//! them too).

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::bounding_volume::BoundingVolume;
use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::shape::SharedShape;

use super::motion::Move;
use super::{Chain, Geometry, IkOptions, Motion};

/// nalgebra's isometry as parry's (and rapier's) pose.
pub fn to_pose(t: &Isometry3<f64>) -> Pose {
    let v = t.translation.vector;
    let q = t.rotation.quaternion();
    Pose::from_parts(
        Vector::new(v.x, v.y, v.z),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// A nalgebra point as parry's vector.
pub fn to_vector(p: &Point3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

/// parry's (and rapier's) pose as nalgebra's isometry.
pub fn from_pose(p: &Pose) -> Isometry3<f64> {
    let (q, v) = (p.rotation, p.translation);
    Isometry3::from_parts(
        Translation3::new(v.x, v.y, v.z),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

/// parry's vector as a nalgebra point.
pub fn from_vector(v: Vector) -> Point3<f64> {
    Point3::new(v.x, v.y, v.z)
}

/// What a part of the arm is, for the checks it takes.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    /// A link the arm is mounted by (before its second moving joint): it
    /// turns where it stands and is not checked against the table.
    Mount,
    Link,
    Palm,
    Finger,
}

/// One convex shape on the arm.
#[derive(Clone)]
struct Part {
    name: String,
    /// Posed by the chain's frame after this many joints.
    after_joints: usize,
    /// `frame_from_shape`.
    origin: Isometry3<f64>,
    shape: SharedShape,
    kind: Kind,
}

/// The gripper on the flange, as the checks see it: a palm box from the
/// flange to the fingers' root, two finger boxes at the TCP.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hand {
    /// flange → TCP (midway between the pads) along the flange z [m].
    pub tcp_offset_m: f64,
    /// The opening the fingers stand at during the moves [m].
    pub opening_m: f64,
    pub finger_depth_m: f64,
    pub finger_thickness_m: f64,
    /// Pad width across the closing axis [m].
    pub hand_width_m: f64,
}

impl Hand {
    fn parts(&self, flange: usize) -> Vec<Part> {
        let (t, w, d) = (
            self.finger_thickness_m,
            self.hand_width_m,
            self.finger_depth_m,
        );
        let palm_len = (self.tcp_offset_m - d / 2.0).max(0.01);
        let across = self.opening_m / 2.0 + t / 2.0;
        let mut parts = vec![Part {
            name: "the gripper's palm".into(),
            after_joints: flange,
            origin: Isometry3::translation(0.0, 0.0, palm_len / 2.0),
            shape: SharedShape::cuboid(across + t / 2.0, w / 2.0 + 0.01, palm_len / 2.0),
            kind: Kind::Palm,
        }];
        for side in [-1.0, 1.0] {
            parts.push(Part {
                name: "a finger".into(),
                after_joints: flange,
                origin: Isometry3::translation(side * across, 0.0, self.tcp_offset_m),
                shape: SharedShape::cuboid(t / 2.0, w / 2.0, d / 2.0),
                kind: Kind::Finger,
            });
        }
        parts
    }
}

/// The arm's collision shapes, built once from a chain's `<collision>`
/// elements (mesh files are read and hulled here).
#[derive(Clone)]
pub struct ArmModel {
    parts: Vec<Part>,
    flange: usize,
}

impl std::fmt::Debug for ArmModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ArmModel")
            .field(
                "parts",
                &self.parts.iter().map(|p| &p.name).collect::<Vec<_>>(),
            )
            .finish()
    }
}

impl ArmModel {
    /// The shapes of `chain`'s links. A chain without any is an error: the
    /// checks would pass through everything.
    pub fn new(chain: &Chain) -> Result<Self, String> {
        let mounted = chain
            .joints
            .iter()
            .enumerate()
            .filter(|(_, j)| j.motion != Motion::Fixed)
            .nth(1)
            .map_or(0, |(k, _)| k + 1);
        let mut parts = Vec::new();
        for g in &chain.collision {
            let shape = match &g.shape {
                Geometry::Box { size } => {
                    SharedShape::cuboid(size[0] / 2.0, size[1] / 2.0, size[2] / 2.0)
                }
                // parry's cylinders and capsules run along y, URDF's along z.
                Geometry::Cylinder { radius, length } => {
                    SharedShape::cylinder(length / 2.0, *radius)
                }
                Geometry::Capsule { radius, length } => {
                    SharedShape::capsule_y(length / 2.0, *radius)
                }
                Geometry::Sphere { radius } => SharedShape::ball(*radius),
                Geometry::Mesh { path, scale } => {
                    let bytes = std::fs::read(path)
                        .map_err(|e| format!("link {:?}: {}: {e}", g.link, path.display()))?;
                    let soup = crate::cloud::stl::triangle_soup(&bytes)
                        .map_err(|e| format!("link {:?}: {}: {e}", g.link, path.display()))?;
                    let points: Vec<Vector> = soup
                        .iter()
                        .map(|p| Vector::new(p.x * scale[0], p.y * scale[1], p.z * scale[2]))
                        .collect();
                    SharedShape::convex_hull(&points).ok_or_else(|| {
                        format!(
                            "link {:?}: {}: no convex hull (flat mesh?)",
                            g.link,
                            path.display()
                        )
                    })?
                }
                Geometry::Unresolved { filename } => {
                    return Err(format!(
                    "link {:?}: collision mesh {filename}: the arm cannot be checked without it",
                    g.link
                ))
                }
            };
            let along_z = matches!(
                g.shape,
                Geometry::Cylinder { .. } | Geometry::Capsule { .. }
            );
            let y_to_z = if along_z {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2)
            } else {
                UnitQuaternion::identity()
            };
            parts.push(Part {
                name: g.link.clone(),
                after_joints: g.after_joints,
                origin: g.origin * y_to_z,
                shape,
                kind: if g.after_joints < mounted {
                    Kind::Mount
                } else {
                    Kind::Link
                },
            });
        }
        if parts.is_empty() {
            return Err(format!(
                "the URDF gives no <collision> shapes for the links from {:?} to {:?}",
                chain.base, chain.tip
            ));
        }
        Ok(Self {
            parts,
            flange: chain.joints.len(),
        })
    }
}

impl ArmModel {
    /// How far the lowest link past the mount (the gripper left out) lies
    /// above `plane` `[nx, ny, nz, d]` at joints `q` [m; negative: below].
    pub fn height_above(&self, chain: &Chain, q: &[f64; 6], plane: &[f64; 4]) -> f64 {
        let frames = chain.frames(q);
        let [nx, ny, nz, d] = *plane;
        self.parts
            .iter()
            .filter(|p| p.kind == Kind::Link)
            .filter_map(|p| {
                let pose = to_pose(&(frames[p.after_joints] * p.origin));
                let s = p.shape.as_support_map()?;
                let low = s.support_point(&pose, Vector::new(-nx, -ny, -nz));
                Some(nx * low.x + ny * low.y + nz * low.z - d)
            })
            .fold(f64::INFINITY, f64::min)
    }
}

/// What the arm must keep clear of, in the base frame.
#[derive(Debug, Clone, Default)]
pub struct Obstacles {
    /// The table plane `[nx, ny, nz, d]` (n·p = d, n up).
    pub table: Option<[f64; 4]>,
    points: Vec<Point3<f64>>,
    bounds: Option<(Point3<f64>, Point3<f64>)>,
    /// The object to grasp (an axis-aligned box, base frame): the gripper
    /// may touch it in the moves after the pre-grasp.
    target: Option<(Point3<f64>, Point3<f64>)>,
}

/// Points nearer the table plane than this are the table, not obstacles [m].
const TABLE_BAND_M: f64 = 0.015;

impl Obstacles {
    /// The table plane alone (or nothing).
    pub fn table(table: Option<[f64; 4]>) -> Self {
        Self {
            table,
            ..Self::default()
        }
    }

    /// Adds scene points (base frame): those more than 1.5 cm above the
    /// table, one per `voxel_m` cube.
    pub fn with_points(
        mut self,
        points: impl IntoIterator<Item = Point3<f64>>,
        voxel_m: f64,
    ) -> Self {
        let mut seen = rustc_hash::FxHashSet::default();
        let cell = |v: f64| (v / voxel_m).floor() as i64;
        for p in points {
            if !p.coords.iter().all(|v| v.is_finite()) {
                continue;
            }
            if let Some([nx, ny, nz, d]) = self.table {
                if nx * p.x + ny * p.y + nz * p.z - d < TABLE_BAND_M {
                    continue;
                }
            }
            if seen.insert((cell(p.x), cell(p.y), cell(p.z))) {
                self.points.push(p);
            }
        }
        self.bounds = bounds(&self.points);
        self
    }

    /// Adds a view's points ([`Obstacles::with_points`], 1 cm voxels) at
    /// least `min_range_m` from the sensor: nearer ones are no returns
    /// written as zeros, or the robot itself.
    pub fn with_view(
        self,
        cloud: &crate::cloud::PointCloud,
        world_from_sensor: &Isometry3<f64>,
        min_range_m: f64,
    ) -> Self {
        let world_from_cloud = world_from_sensor * cloud.cloud_from_sensor.inverse();
        let sensor = cloud.sensor_origin();
        let points = cloud
            .points
            .iter()
            .map(|p| Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
            .filter(|p| (p - sensor).norm() >= min_range_m)
            .map(|p| world_from_cloud * p);
        self.with_points(points, 0.01)
    }

    /// The object to grasp, as the box `lo`–`hi`.
    pub fn with_target(mut self, lo: Point3<f64>, hi: Point3<f64>) -> Self {
        self.target = Some((lo, hi));
        self
    }

    /// The obstacle points kept.
    pub fn points(&self) -> &[Point3<f64>] {
        &self.points
    }

    fn in_target(&self, p: &Point3<f64>) -> bool {
        self.target
            .is_some_and(|(lo, hi)| (0..3).all(|i| p[i] >= lo[i] - 0.01 && p[i] <= hi[i] + 0.01))
    }
}

fn bounds(points: &[Point3<f64>]) -> Option<(Point3<f64>, Point3<f64>)> {
    let first = points.first()?;
    Some(
        points
            .iter()
            .fold((*first, *first), |(lo, hi), p| (lo.inf(p), hi.sup(p))),
    )
}

/// Checks moves from `from` for `arm` with `hand` against `obstacles`:
/// every link past the mount and the palm stay `clearance_m` above the
/// table and from every point; the fingers stay above the table and
/// `clearance_m` from every point. From move `target_from` (0-based) on,
/// the hand may touch the target (the approach, the lift). The error names
/// the move, the part, how near, and how far along.
#[allow(clippy::too_many_arguments)]
pub fn check_moves(
    arm: &ArmModel,
    chain: &Chain,
    hand: &Hand,
    from: &[f64; 6],
    moves: &[Move],
    obstacles: &Obstacles,
    clearance_m: f64,
    target_from: usize,
) -> Result<(), String> {
    let mut parts = arm.parts.clone();
    parts.extend(hand.parts(arm.flange));
    let mut q0 = *from;
    for (k, m) in moves.iter().enumerate() {
        let exempt = k >= target_from;
        let (kind, samples) = match m {
            Move::Joint(q1) => ("movej", joint_samples(&q0, q1)),
            Move::Linear(q1) => (
                "movel",
                linear_samples(chain, &q0, q1, hand.tcp_offset_m)
                    .map_err(|e| format!("move {} (movel): {e}", k + 1))?,
            ),
        };
        let n = samples.len();
        for (i, q) in samples.iter().enumerate() {
            if let Some(hit) = check_pose(&parts, chain, q, obstacles, clearance_m, exempt) {
                return Err(format!(
                    "move {} ({kind}) would take {hit} at {:.0} % of the way (clearance {clearance_m:.3} m): not sent",
                    k + 1,
                    100.0 * (i + 1) as f64 / n as f64
                ));
            }
        }
        q0 = *m.joints();
    }
    Ok(())
}

/// Joint-space samples after `q0` up to `q1`, at most 0.02 rad apart.
fn joint_samples(q0: &[f64; 6], q1: &[f64; 6]) -> Vec<[f64; 6]> {
    let span = q0
        .iter()
        .zip(q1)
        .map(|(a, b)| (b - a).abs())
        .fold(0.0, f64::max);
    let n = ((span / 0.02).ceil() as usize).max(1);
    (1..=n)
        .map(|i| {
            let f = i as f64 / n as f64;
            std::array::from_fn(|j| q0[j] + f * (q1[j] - q0[j]))
        })
        .collect()
}

/// Samples of the tool's straight line from where `q0` puts it to where
/// `q1` does (TCP at most 1 cm and 0.05 rad apart), by IK each from the
/// last; ends at `q1` itself.
fn linear_samples(
    chain: &Chain,
    q0: &[f64; 6],
    q1: &[f64; 6],
    tcp_offset_m: f64,
) -> Result<Vec<[f64; 6]>, String> {
    let tcp = Translation3::new(0.0, 0.0, tcp_offset_m);
    let (a, b) = (chain.forward(q0) * tcp, chain.forward(q1) * tcp);
    let dist = (b.translation.vector - a.translation.vector).norm();
    let angle = a.rotation.angle_to(&b.rotation);
    let n = ((dist / 0.01).ceil().max((angle / 0.05).ceil()) as usize).max(1);
    let mut out = Vec::with_capacity(n);
    let mut q = *q0;
    for i in 1..n {
        let f = i as f64 / n as f64;
        let t = a.translation.vector.lerp(&b.translation.vector, f);
        let r = a.rotation.slerp(&b.rotation, f);
        let flange = Isometry3::from_parts(t.into(), r) * tcp.inverse();
        let next = chain
            .inverse(&flange, &q, &IkOptions::default())
            .map_err(|e| format!("no joints along the line at {:.0} %: {e}", 100.0 * f))?;
        let next: [f64; 6] = next
            .try_into()
            .map_err(|_| "the checks are for six-joint arms".to_string())?;
        // A jump of the joints between two close samples is a flip of
        // branch: the controller would not move that way.
        if next.iter().zip(&q).any(|(x, y)| (x - y).abs() > 0.5) {
            return Err(format!(
                "the joints flip branch along the line at {:.0} %",
                100.0 * f
            ));
        }
        out.push(next);
        q = next;
    }
    out.push(*q1);
    Ok(out)
}

/// The first part of the arm at `q` too near the table or a point, said.
fn check_pose(
    parts: &[Part],
    chain: &Chain,
    q: &[f64; 6],
    obstacles: &Obstacles,
    clearance_m: f64,
    exempt: bool,
) -> Option<String> {
    let frames = chain.frames(q);
    for part in parts {
        let pose = to_pose(&(frames[part.after_joints] * part.origin));
        if let (Some([nx, ny, nz, d]), true) = (obstacles.table, part.kind != Kind::Mount) {
            let down = Vector::new(-nx, -ny, -nz);
            let lowest = part
                .shape
                .as_support_map()
                .map(|s| s.support_point(&pose, down));
            if let Some(p) = lowest {
                let h = nx * p.x + ny * p.y + nz * p.z - d;
                let margin = if part.kind == Kind::Finger {
                    0.0
                } else {
                    clearance_m
                };
                if h < margin {
                    return Some(format!("{} to {h:.3} m from the table plane", part.name));
                }
            }
        }
        let Some((lo, hi)) = obstacles.bounds else {
            continue;
        };
        let aabb = part.shape.compute_aabb(&pose).loosened(clearance_m);
        if (0..3).any(|i| aabb.maxs[i] < lo[i] || aabb.mins[i] > hi[i]) {
            continue;
        }
        let gripper = matches!(part.kind, Kind::Palm | Kind::Finger);
        for p in &obstacles.points {
            let v = to_vector(p);
            if (0..3).any(|i| v[i] < aabb.mins[i] || v[i] > aabb.maxs[i]) {
                continue;
            }
            if exempt && gripper && obstacles.in_target(p) {
                continue;
            }
            let d = part.shape.distance_to_point(&pose, v, true);
            if d < clearance_m {
                return Some(format!(
                    "{} within {d:.3} m of a point of the scene at ({:.3}, {:.3}, {:.3})",
                    part.name, p.x, p.y, p.z
                ));
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::RobotProfile;

    fn ur5() -> (Chain, ArmModel, Hand) {
        let chain = RobotProfile::builtin_ur5().chain.unwrap();
        let arm = ArmModel::new(&chain).unwrap();
        let hand = Hand {
            tcp_offset_m: 0.15,
            opening_m: 0.08,
            finger_depth_m: 0.04,
            finger_thickness_m: 0.01,
            hand_width_m: 0.04,
        };
        (chain, arm, hand)
    }

    #[test]
    fn the_built_in_ur5_has_a_shape_per_link() {
        let (_, arm, _) = ur5();
        let names: Vec<&str> = arm.parts.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "base_link",
                "shoulder_link",
                "upper_arm_link",
                "forearm_link",
                "wrist_1_link",
                "wrist_2_link",
                "wrist_3_link"
            ]
        );
        assert_eq!(arm.parts[1].kind, Kind::Mount);
        assert_eq!(arm.parts[2].kind, Kind::Link);
    }

    /// A table 2 cm below every joint origin past the shoulder and the TCP
    /// passes the old check (origins 1 cm above it); the links' volumes —
    /// a UR5's forearm is 6–7 cm thick — go through it.
    #[test]
    fn a_link_volume_through_the_table_is_caught_where_its_origins_are_clear() {
        let (chain, arm, hand) = ur5();
        let q = [0.0, -0.3, 0.6, -1.87, -1.57, 0.0];
        let mut points = chain.origins(&q).split_off(2);
        points.push(chain.forward(&q) * Point3::new(0.0, 0.0, hand.tcp_offset_m));
        let lowest = points.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        let check = |d: f64| {
            let table = Obstacles::table(Some([0.0, 0.0, 1.0, d]));
            check_moves(
                &arm,
                &chain,
                &hand,
                &q,
                &[Move::Joint(q)],
                &table,
                0.01,
                usize::MAX,
            )
        };
        let err = check(lowest - 0.02).unwrap_err();
        assert!(err.contains("from the table plane"), "{err}");
        // 15 cm below the lowest origin, every volume is clear.
        check(lowest - 0.15).unwrap();
    }

    /// A point of another object where the wrist will pass is a collision;
    /// the grasped object's points are not, for the hand, after the pre-grasp.
    #[test]
    fn a_point_in_the_way_is_caught_and_the_target_is_exempt_for_the_hand() {
        let (chain, arm, hand) = ur5();
        let q0 = [0.0, -1.9, 1.9, -1.57, -1.57, 0.0];
        let mut q1 = q0;
        q1[0] += 0.6;
        // Where the TCP is halfway through the turn.
        let mut mid = q0;
        mid[0] += 0.3;
        let tcp = chain.forward(&mid) * Point3::new(0.0, 0.0, 0.15);
        let turn = |obstacles: &Obstacles, target_from: usize| {
            let moves = [Move::Joint(q1)];
            check_moves(
                &arm,
                &chain,
                &hand,
                &q0,
                &moves,
                obstacles,
                0.01,
                target_from,
            )
        };
        turn(&Obstacles::table(None), usize::MAX).unwrap();
        let blocked = Obstacles::table(None).with_points([tcp], 0.01);
        let err = turn(&blocked, usize::MAX).unwrap_err();
        assert!(err.contains("of a point of the scene"), "{err}");
        let target = blocked.clone().with_target(tcp, tcp);
        turn(&target, 0).unwrap();
        let err = turn(&target, 1).unwrap_err();
        assert!(err.contains("of a point of the scene"), "{err}");
    }
}
