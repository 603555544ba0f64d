//! The benchmark's ceiling: whether any grasp of a fixed, dense set placed
//! on the true object — no sensor, no noise, no planner — holds under the
//! judge, also when moved a few millimetres (an oracle that needs a
//! perfect hand is no ceiling for a planner that sees through noise). An
//! episode the oracle cannot grasp cannot be asked of graspd either, and
//! one the oracle holds but graspd does not is a miss of the planner's
//! own, not of the test.
//!
//! The set: from above, the gripper fully open at the footprint's
//! least-area rectangle centre and at the centre of mass, turned every
//! 15°, shifted along the pads' span and across, at two depths; and from
//! the side, level, every 30° of azimuth at two heights. The first that
//! holds ends the search.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};

use super::judge::{judge_with, Physics};
use super::Scene;
use crate::planner::approach::footprint_rectangle;
use crate::planner::config::GripperConfig;
use crate::planner::{Grasp, Pose};

/// The hand with approach `z`, closing along `x`, its TCP (the pads'
/// centre) at `tcp`, fully open, its pre-grasp a stand-off back along `z`;
/// named `name`, with no window measures. The naive baseline's grasp too.
pub fn grasp_at(
    name: String,
    tcp: Point3<f64>,
    x: Vector3<f64>,
    z: Vector3<f64>,
    gripper: &GripperConfig,
) -> Grasp {
    let y = z.cross(&x);
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    let pose = Isometry3::from_parts(
        tcp.coords.into(),
        UnitQuaternion::from_rotation_matrix(&rot),
    );
    let p = Pose::from(&pose);
    let pre = tcp - z * gripper.pregrasp_distance_m;
    Grasp {
        position: p.position,
        orientation: p.orientation,
        opening_m: gripper.max_opening_m,
        object_width_m: 0.0,
        delta_rad: 0.0,
        z_diff_m: 0.0,
        score: 0.0,
        pre_grasp: Pose {
            position: [pre.x, pre.y, pre.z],
            orientation: p.orientation,
        },
        approach: name,
        window_y_m: [0.0, 0.0],
    }
}

/// The top-down grasps' shifts from the centre (along the pads' span,
/// across it) [m].
const SHIFTS: [(f64, f64); 7] = [
    (0.0, 0.0),
    (-0.01, 0.0),
    (0.01, 0.0),
    (-0.02, 0.0),
    (0.02, 0.0),
    (0.0, -0.01),
    (0.0, 0.01),
];

/// The oracle's grasps of the objects in `scene` (the table top at z = 0),
/// in the order they are tried.
pub fn candidates(scene: &Scene, gripper: &GripperConfig, table_clearance_m: f64) -> Vec<Grasp> {
    let points = scene.surface_points(0.005);
    let up = Vector3::z();
    let Some((long, rect_centre)) = footprint_rectangle(&points, &up) else {
        return Vec::new();
    };
    let top = points.iter().map(|p| p.z).fold(0.0, f64::max);
    let mass = scene.mass_properties().map(|(_, c)| c);
    let mut centres = vec![Point3::new(rect_centre.x, rect_centre.y, 0.0)];
    if let Some(c) = mass {
        centres.push(Point3::new(c.x, c.y, 0.0));
    }
    let (fd, cl) = (gripper.finger_depth_m, gripper.clearance_m);
    // The fingertips' depth: as deep as the table allows, or a finger
    // depth into the top.
    let tips = [table_clearance_m, (top + cl - fd).max(table_clearance_m)];
    let mut out = Vec::new();
    let z = -up;
    for (ci, c) in centres.iter().enumerate() {
        for k in 0..12 {
            // From the rectangle's short side (the naive closing) on.
            let yaw = k as f64 * 15f64.to_radians();
            let x = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(up), yaw)
                * up.cross(&long);
            let y = z.cross(&x);
            for (ti, tip) in tips.into_iter().enumerate() {
                for (along, across) in SHIFTS {
                    let tcp = Point3::new(c.x, c.y, tip + fd / 2.0) + y * along + x * across;
                    let centre = ["rectangle", "mass"][ci];
                    let depth = ["low", "top"][ti];
                    let name = format!(
                        "oracle top-down at the {centre} centre, {:.0}° off the short side, shifted {along:+.2}/{across:+.2} m, {depth}",
                        yaw.to_degrees()
                    );
                    out.push(grasp_at(name, tcp, x, z, gripper));
                }
            }
        }
    }
    // From the side: level, the pads' span vertical, their centre at
    // mid-height or half a finger depth below the top, and never lower
    // than the table lets the lower pad edge go.
    let lowest = gripper.hand_width_m / 2.0 + table_clearance_m;
    let c = mass.unwrap_or(Point3::new(rect_centre.x, rect_centre.y, top / 2.0));
    for h in [(top / 2.0).max(lowest), (top - fd / 2.0).max(lowest)] {
        for k in 0..12 {
            let az = k as f64 * 30f64.to_radians();
            let z = -Vector3::new(az.cos(), az.sin(), 0.0);
            let x = up.cross(&z);
            let name = format!(
                "oracle side at azimuth {:.0}°, {h:.3} m high",
                az.to_degrees()
            );
            out.push(grasp_at(name, Point3::new(c.x, c.y, h), x, z, gripper));
        }
    }
    out
}

/// `grasp` moved by `d` (world frame), its pre-grasp with it.
fn moved(grasp: &Grasp, d: Vector3<f64>) -> Grasp {
    let at = |p: [f64; 3]| [p[0] + d.x, p[1] + d.y, p[2] + d.z];
    Grasp {
        position: at(grasp.position),
        pre_grasp: Pose {
            position: at(grasp.pre_grasp.position),
            ..grasp.pre_grasp
        },
        ..grasp.clone()
    }
}

/// The first of the oracle's grasps that holds at friction `mu` under
/// `physics`, as placed and moved `margin_m` either way along its closing axis and
/// along its pads' span (0: as placed only). An arm error is not drawn:
/// an oracle that chose after the draw would know it.
pub fn first_holding(
    scene: &Scene,
    gripper: &GripperConfig,
    table_clearance_m: f64,
    mu: f64,
    margin_m: f64,
    physics: &Physics,
) -> Option<Grasp> {
    let holds = |g: &Grasp| judge_with(scene, g, gripper, physics).holds_at(mu);
    candidates(scene, gripper, table_clearance_m)
        .into_iter()
        .find(|g| {
            if !holds(g) {
                return false;
            }
            if margin_m <= 0.0 {
                return true;
            }
            let r = g.world_from_tcp().rotation;
            let (x, y) = (r * Vector3::x(), r * Vector3::y());
            [x, -x, y, -y]
                .iter()
                .all(|d| holds(&moved(g, d * margin_m)))
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Shape;

    fn first(shape: Shape, margin_m: f64) -> Option<Grasp> {
        let scene = Scene::tabletop_at(&shape, [0.4, 0.0], 0.3);
        first_holding(
            &scene,
            &GripperConfig::default(),
            0.002,
            0.5,
            margin_m,
            &Physics::default(),
        )
    }

    #[test]
    fn the_oracle_grips_a_block_across_its_short_side_from_above() {
        let g = first(
            Shape::Box {
                x: 0.06,
                y: 0.03,
                z: 0.04,
            },
            0.003,
        )
        .expect("a grasp");
        assert!(g.approach.starts_with("oracle top-down"), "{}", g.approach);
        // Closing across the 3 cm side: along the block's y turned by its yaw.
        let closing = g.world_from_tcp().rotation * Vector3::x();
        let short = Vector3::new(-(0.3f64).sin(), 0.3f64.cos(), 0.0);
        assert!(closing.dot(&short).abs() > 0.99, "{closing:?}");
    }

    #[test]
    fn the_oracle_finds_nothing_wider_than_the_gripper_opens() {
        assert!(first(
            Shape::Box {
                x: 0.12,
                y: 0.12,
                z: 0.05
            },
            0.0
        )
        .is_none());
    }

    #[test]
    fn the_margin_turns_away_a_grasp_only_a_perfect_hand_makes() {
        // 9.6 cm across a 10 cm opening: 2 mm a side as placed, a finger
        // into the block 3 mm off.
        let knife_edge = || Shape::Box {
            x: 0.096,
            y: 0.096,
            z: 0.04,
        };
        assert!(first(knife_edge(), 0.0).is_some());
        assert!(first(knife_edge(), 0.003).is_none());
    }
}
