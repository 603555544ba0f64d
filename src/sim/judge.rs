//! The judge: would this grasp hold on the true geometry?
//!
//! The two pads (width `hand_width_m` along the hand's y, length
//! `finger_depth_m` along its approach z) start `opening_m` apart along the
//! closing axis x and close until each touches the object; each pad's
//! contact is the patch of surface it meets within 2 mm of its first touch
//! (rays cast from a 9 × 9 grid on the pad along the closing direction). The
//! two patches are in force closure with friction μ when some point of each
//! has the line between them inside both friction cones, so the smallest
//! such μ is tan(max(θ1, θ2)) minimised over the pairs, θ the angle between
//! the line and each inward normal — GraspNet-1Billion's antipodal metric
//! for a soft pad, reported on its grid μ ∈ {0.2, 0.4, …, 1.2}. Before that the hand must reach the pose:
//! fingers and palm swept from the pre-grasp pose along the approach must not
//! touch the table or the object, and the object must fit the gripper.
//! Lifting adds two needs of friction: the weight (uniform density) carried
//! by the two pads, and gravity's torque about the contact line when the
//! grip is away from the centre of mass, carried by the pads' torsional
//! friction; `min_mu` is the largest of the three.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use super::scene::Scene;
use crate::planner::config::GripperConfig;
use crate::planner::geom::SplitMix64;
use crate::planner::{Grasp, Pose};

/// GraspNet-1Billion's friction grid.
pub const MU_GRID: [f64; 6] = [0.2, 0.4, 0.6, 0.8, 1.0, 1.2];

/// Why a grasp does not hold.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Failure {
    /// A pad closes on nothing.
    Miss,
    /// The object is wider, along the closing axis, than the gripper opens.
    TooWide,
    /// A finger or the palm would go into the table.
    Table,
    /// A finger or the palm would hit the object on the way in.
    Collision,
    /// The contacts are not in force closure even at μ = 1.2.
    Slips,
}

impl Failure {
    /// In words.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Miss => "a pad closes on nothing",
            Self::TooWide => "wider than the gripper opens",
            Self::Table => "a finger or the palm goes into the table",
            Self::Collision => "a finger or the palm hits the object on the way in",
            Self::Slips => "slips even at μ = 1.2",
        }
    }
}

/// The judge's verdict.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Judgement {
    /// tan(max(θ1, θ2)): the least friction coefficient for force closure.
    pub min_mu: f64,
    /// `min_mu` rounded up to the grid (`None` above 1.2 or on failure).
    pub mu_grid: Option<f64>,
    pub failure: Option<Failure>,
    /// Distance between the two contacts along the closing axis [m].
    pub contact_width_m: f64,
    /// Which requirement sets `min_mu` (`None` on failure before friction).
    pub bound: Option<Bound>,
    /// A pad touched with its fingertip edge only: every point of its
    /// patch within [`TIP_EDGE_M`] of the tip, the surface running on past
    /// it (a lying toy's low lobe under a hand on the table's clearance).
    pub tip_contact: bool,
}

/// The requirement that sets a judgement's least μ: each is a lower bound
/// and the judge takes the largest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Bound {
    /// Force closure: the line between the contacts inside both cones.
    Cone,
    /// The weight carried by the pads' friction (2 μ F ≥ m g).
    Weight,
    /// Gravity's torque about the contact line carried by the pads'
    /// torsional friction (2 μ F r ≥ τ).
    Torque,
}

impl Bound {
    /// In a word.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Cone => "cone",
            Self::Weight => "weight",
            Self::Torque => "torque",
        }
    }
}

impl Judgement {
    /// Holds at friction `mu` (that μ or better).
    pub fn holds_at(&self, mu: f64) -> bool {
        self.failure.is_none() && self.min_mu <= mu
    }
}

/// An arm that does not put the hand exactly where it was told: hand-eye
/// calibration, joint offsets, a camera's depth bias. Each of the three
/// position components and of the three components of a rotation vector
/// about the TCP is drawn from a normal of this σ; the pre-grasp moves with
/// the grasp. Zero (the default) judges the grasp as planned.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ExecutionError {
    /// σ of each position component [m].
    pub position_m: f64,
    /// σ of each rotation-vector component [rad].
    pub angle_rad: f64,
}

impl ExecutionError {
    /// `grasp` as the arm executes it, with this error drawn from `rng`.
    pub fn apply(&self, grasp: &Grasp, rng: &mut SplitMix64) -> Grasp {
        if *self == Self::default() {
            return grasp.clone();
        }
        let mut draw = |s: f64| Vector3::new(rng.normal(), rng.normal(), rng.normal()) * s;
        let (dt, dr) = (draw(self.position_m), draw(self.angle_rad));
        let turn = UnitQuaternion::from_scaled_axis(dr);
        let tcp = grasp.world_from_tcp();
        let at = Point3::from(tcp.translation.vector + dt);
        let rot = turn * tcp.rotation;
        let pre = Point3::from(grasp.pre_grasp.position);
        let pre = at + turn * (pre - Point3::from(tcp.translation.vector));
        let pose = Pose::from(&Isometry3::from_parts(at.coords.into(), rot));
        Grasp {
            position: pose.position,
            orientation: pose.orientation,
            pre_grasp: Pose {
                position: [pre.x, pre.y, pre.z],
                orientation: pose.orientation,
            },
            ..grasp.clone()
        }
    }
}

/// Samples per side of the fingers' leading faces on the way in (a 9 × 9
/// grid).
const GRID: usize = 9;

/// Samples per pad side when closing: a 33 × 33 grid, 1.25 mm apart on a
/// 4 cm pad. A flat pad meets a small round lobe at its crest; 5 mm apart
/// (the 9 × 9 grid this was before) the nearest sample could lie 2.5 mm
/// off the crest in each direction, where a 5 mm lobe's normal is tilted
/// 30–45°, and the judge read slips where the rigid-body check lifted
/// (docs/planner.md, the twenty-second round).
const PAD_GRID: usize = 33;

/// How far from the fingertip a patch may reach and still be on the tip's
/// edge [m]: half the 5 mm the pad's rows were apart when the flag was
/// made (a 9 × 9 grid), so it flags what it flagged then.
const TIP_EDGE_M: f64 = 0.0025;

/// The cone angle at which the search for the best pair of contacts
/// stops [rad]: a pair this square holds at any μ the bench reports
/// (μ 0.005). Square walls stop at their first pair, so a flat face's
/// thousand samples per pad do not make a million pairs.
const SQUARE_ENOUGH_RAD: f64 = 0.005;

/// The judge's model of the pads and the lift. [`Physics::default`] is
/// the one every figure in the docs was measured with; the others are
/// there to ask whether a result holds under another model of the same
/// lift (a weaker grip, stiffer or softer pads) — a judge graspd was not
/// tuned on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Physics {
    /// The grip force of each pad [N] (a parallel-jaw gripper at a
    /// moderate setting: 40).
    pub grip_force_n: f64,
    /// How far a pad gives before it is pressed firmly [m] (2 mm): every
    /// pad point within this of its first touch is in contact.
    pub pad_compliance_m: f64,
    /// The effective radius of a soft pad's torsional friction [m] (6 mm).
    pub torsion_radius_m: f64,
    /// The objects' density [kg/m³] (everyday things — wood, plastic,
    /// hollow containers: 500).
    pub density_kg_m3: f64,
}

impl Default for Physics {
    fn default() -> Self {
        Self {
            grip_force_n: 40.0,
            pad_compliance_m: 0.002,
            torsion_radius_m: 0.006,
            density_kg_m3: 500.0,
        }
    }
}

fn failed(failure: Failure) -> Judgement {
    Judgement {
        min_mu: f64::INFINITY,
        mu_grid: None,
        failure: Some(failure),
        contact_width_m: 0.0,
        bound: None,
        tip_contact: false,
    }
}

/// Judges `grasp` (world frame) against `scene` for `gripper`, with the
/// default [`Physics`].
pub fn judge(scene: &Scene, grasp: &Grasp, gripper: &GripperConfig) -> Judgement {
    judge_with(scene, grasp, gripper, &Physics::default())
}

/// [`judge`] with the pads and the lift modelled by `physics`.
pub fn judge_with(
    scene: &Scene,
    grasp: &Grasp,
    gripper: &GripperConfig,
    physics: &Physics,
) -> Judgement {
    let pose = grasp.world_from_tcp();
    let r = pose.rotation;
    let (x, y, z) = (r * Vector3::x(), r * Vector3::y(), r * Vector3::z());
    let tcp = Point3::from(pose.translation.vector);
    if grasp.opening_m > gripper.max_opening_m + 1e-9 {
        return failed(Failure::TooWide);
    }
    let half_open = grasp.opening_m / 2.0;
    let (hw, hd) = (gripper.hand_width_m / 2.0, gripper.finger_depth_m / 2.0);
    let t_f = gripper.finger_thickness_m;
    // Sample k of n, evenly from −1 to 1.
    let spread = |k: usize, n: usize| -1.0 + 2.0 * k as f64 / (n - 1) as f64;
    let grid = |k: usize| spread(k, GRID);

    // 1. The way in: sweep the fingertips' and palm's leading faces along the approach.
    let back = gripper.pregrasp_distance_m;
    let mut leading: Vec<Point3<f64>> = Vec::new();
    for i in 0..GRID {
        for j in 0..GRID {
            let v = grid(j) * hw;
            for side in [-1.0, 1.0] {
                let across = side * (half_open + t_f * (0.5 + 0.5 * grid(i)));
                leading.push(tcp + x * across + y * v + z * hd);
            }
            // The palm spans the opening, a finger depth behind the tips.
            leading.push(tcp + x * (grid(i) * half_open) + y * v - z * hd);
        }
    }
    for p in &leading {
        let start = p - z * back;
        if let Some(hit) = scene.cast_hit(&start, &z) {
            if hit.t < back {
                return failed(if hit.table {
                    Failure::Table
                } else {
                    Failure::Collision
                });
            }
        }
        // The final pose itself must be above the table top.
        if p.z < 0.0 {
            return failed(Failure::Table);
        }
    }

    // 2. Closing: each pad moves towards the centre until it meets a surface.
    // The pad is flat and slightly compliant: every pad point within
    // `pad_compliance_m` of the first touch is in contact, and the contact
    // normal may be any normal of that patch — at an edge, the face normal
    // best aligned with the closing axis (the edge's normal cone).
    // Each pad's patch: every pad point within `pad_compliance_m` of its
    // first touch.
    let pad_grid = |k: usize| spread(k, PAD_GRID);
    let contact = |side: f64| -> Vec<super::Hit> {
        let dir = -x * side;
        let mut hits = Vec::with_capacity(PAD_GRID * PAD_GRID);
        for i in 0..PAD_GRID {
            for j in 0..PAD_GRID {
                let start =
                    tcp + x * (side * half_open) + y * (pad_grid(i) * hw) + z * (pad_grid(j) * hd);
                if let Some(hit) = scene.cast_hit(&start, &dir) {
                    // Each pad travels at most to the far side of the opening.
                    if hit.t <= 2.0 * half_open {
                        hits.push(hit);
                    }
                }
            }
        }
        let first = hits.iter().map(|h| h.t).fold(f64::INFINITY, f64::min);
        hits.retain(|h| h.t <= first + physics.pad_compliance_m);
        hits
    };
    let (p1, p2) = (contact(-1.0), contact(1.0));
    if p1.is_empty() || p2.is_empty() {
        return failed(Failure::Miss);
    }
    if p1.iter().chain(&p2).any(|h| h.table) {
        return failed(Failure::Collision);
    }
    let centre = |p: &[super::Hit]| {
        Point3::from(p.iter().map(|h| h.point.coords).sum::<Vector3<f64>>() / p.len() as f64)
    };
    let (c1, c2) = (centre(&p1), centre(&p2));
    let on_tip = |p: &[super::Hit]| {
        p.iter()
            .all(|h| (h.point - tcp).dot(&z) >= hd - TIP_EDGE_M - 1e-6)
    };
    let tip_contact = on_tip(&p1) || on_tip(&p2);
    let width = (c2 - c1).dot(&x);
    if width <= 0.0 {
        return failed(Failure::Miss);
    }
    if width > gripper.max_opening_m {
        return failed(Failure::TooWide);
    }
    // A pad presses anywhere on its patch: the grasp is in force closure
    // when some point of each patch has the line between them inside both
    // friction cones. Normals face the pad that found them (towards the
    // ray): that is the inward direction a pad pushes along.
    // By cosines: the pair whose worse cone angle is the least has the
    // greatest lesser cosine.
    let enough = SQUARE_ENOUGH_RAD.cos();
    let mut best_cos = f64::NEG_INFINITY;
    'pairs: for a in &p1 {
        for b in &p2 {
            let d = b.point - a.point;
            let len = d.norm();
            if len < 1e-9 {
                continue;
            }
            let cos = (-a.normal.dot(&d)).min(b.normal.dot(&d)) / len;
            if cos > best_cos {
                best_cos = cos;
                if cos >= enough {
                    break 'pairs;
                }
            }
        }
    }
    let best = best_cos.clamp(-1.0, 1.0).acos();
    let mut min_mu = best.tan().abs();
    if !best_cos.is_finite() || best_cos <= 0.0 {
        min_mu = f64::INFINITY;
    }
    let mut bound = Bound::Cone;
    // Lifting: the pads' friction carries the weight (2 μ F ≥ m g), and the
    // pads' torsional friction carries gravity's torque about the contact
    // line, from gripping away from the centre of mass (2 μ F r ≥ τ).
    let mid = c1 + (c2 - c1) / 2.0;
    let line = (c2 - c1).normalize();
    if let Some((volume, com)) = scene.mass_properties_at(&mid, 0.01) {
        let weight = physics.density_kg_m3 * volume * 9.81;
        let torque = weight * (com - mid).cross(&-Vector3::z()).dot(&line).abs();
        let grip = physics.grip_force_n;
        for (need, which) in [
            (weight / (2.0 * grip), Bound::Weight),
            (
                torque / (2.0 * grip * physics.torsion_radius_m),
                Bound::Torque,
            ),
        ] {
            if need > min_mu {
                min_mu = need;
                bound = which;
            }
        }
    }
    let mu_grid = MU_GRID.iter().copied().find(|m| min_mu <= *m + 1e-12);
    Judgement {
        min_mu,
        mu_grid,
        failure: if mu_grid.is_none() {
            Some(Failure::Slips)
        } else {
            None
        },
        contact_width_m: width,
        bound: Some(bound),
        tip_contact,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::mesh::Mesh;
    use crate::sim::Shape;
    use nalgebra::{Matrix3, Rotation3, Translation3};
    use std::sync::Arc;

    /// A grasp with closing axis `x`, approach `z`, TCP at `p`.
    fn grasp(p: [f64; 3], x: Vector3<f64>, z: Vector3<f64>, opening: f64) -> Grasp {
        let y = z.cross(&x);
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        let iso = Isometry3::from_parts(
            Translation3::new(p[0], p[1], p[2]),
            UnitQuaternion::from_rotation_matrix(&rot),
        );
        let pose = Pose::from(&iso);
        let pre = iso * Point3::new(0.0, 0.0, -0.1);
        Grasp {
            position: pose.position,
            orientation: pose.orientation,
            opening_m: opening,
            object_width_m: opening - 0.01,
            delta_rad: 0.0,
            z_diff_m: 0.0,
            score: 0.0,
            pre_grasp: Pose {
                position: [pre.x, pre.y, pre.z],
                orientation: pose.orientation,
            },
            approach: "view".into(),
            window_y_m: [0.0, 0.0],
        }
    }

    fn gripper() -> GripperConfig {
        GripperConfig::default()
    }

    fn box_scene() -> Scene {
        Scene::tabletop(
            Shape::Box {
                x: 0.06,
                y: 0.06,
                z: 0.2,
            },
            0.0,
        )
    }

    #[test]
    fn a_centred_antipodal_grasp_on_a_box_holds() {
        // Approach along +x; the palm (2 cm behind the TCP) stops before the front face.
        let g = grasp([-0.015, 0.0, 0.1], Vector3::y(), Vector3::x(), 0.08);
        let j = judge(&box_scene(), &g, &gripper());
        assert_eq!(j.failure, None, "{j:?}");
        // Square contacts: the weight (0.36 kg) needs friction, and a little
        // torque: the pads cover x ∈ [−0.03, 0.005], 1.25 cm off the centre.
        let p = Physics::default();
        let weight = 0.06 * 0.06 * 0.2 * p.density_kg_m3 * 9.81;
        let torque = weight * 0.0125 / (2.0 * p.grip_force_n * p.torsion_radius_m);
        assert!(torque > weight / (2.0 * p.grip_force_n));
        assert!((j.min_mu - torque).abs() < 1e-6, "{j:?}");
        assert_eq!(j.bound, Some(Bound::Torque), "{j:?}");
        assert_eq!(j.mu_grid, Some(0.2));
        assert!((j.contact_width_m - 0.06).abs() < 1e-9);
        assert!(j.holds_at(0.5));
    }

    #[test]
    fn a_weaker_grip_needs_more_friction_in_proportion() {
        // The centred box grasp above is torque-bound: μ scales as 1 / grip.
        let g = grasp([-0.015, 0.0, 0.1], Vector3::y(), Vector3::x(), 0.08);
        let strong = judge(&box_scene(), &g, &gripper());
        let weak = judge_with(
            &box_scene(),
            &g,
            &gripper(),
            &Physics {
                grip_force_n: 20.0,
                ..Physics::default()
            },
        );
        assert!(
            (weak.min_mu - 2.0 * strong.min_mu).abs() < 1e-9,
            "{weak:?} vs {strong:?}"
        );
        assert!(strong.holds_at(0.5) && !weak.holds_at(strong.min_mu));
    }

    /// A 5 cm box turned 30° about z, and a grasp closing along world y.
    fn turned_box_grasp() -> (Scene, Grasp) {
        let scene = Scene::tabletop(
            Shape::Box {
                x: 0.05,
                y: 0.05,
                z: 0.2,
            },
            30f64.to_radians(),
        );
        let g = grasp([-0.02, 0.0, 0.1], Vector3::y(), Vector3::x(), 0.10);
        (scene, g)
    }

    #[test]
    fn stiffer_pads_touch_less_of_a_slanted_face() {
        // The box turned 30° of `slanted_faces_need_more_friction`: with no
        // give a pad touches only the first corner it meets, with more give
        // more of the face; more contact never needs more friction.
        let (scene, g) = turned_box_grasp();
        let with = |mm: f64| {
            judge_with(
                &scene,
                &g,
                &gripper(),
                &Physics {
                    pad_compliance_m: mm / 1000.0,
                    ..Physics::default()
                },
            )
        };
        let (stiff, default, soft) = (with(0.5), with(2.0), with(5.0));
        assert_eq!(default, judge(&scene, &g, &gripper()));
        assert!(stiff.min_mu >= default.min_mu, "{stiff:?} vs {default:?}");
        assert!(default.min_mu >= soft.min_mu, "{default:?} vs {soft:?}");
        assert!(stiff.min_mu > soft.min_mu, "{stiff:?} vs {soft:?}");
    }

    #[test]
    fn a_palm_driven_into_the_object_is_a_collision() {
        let g = grasp([0.0, 0.0, 0.1], Vector3::y(), Vector3::x(), 0.08);
        assert_eq!(
            judge(&box_scene(), &g, &gripper()).failure,
            Some(Failure::Collision)
        );
    }

    #[test]
    fn a_grasp_beside_the_object_misses() {
        let g = grasp([0.0, 0.2, 0.1], Vector3::y(), Vector3::x(), 0.08);
        assert_eq!(
            judge(&box_scene(), &g, &gripper()).failure,
            Some(Failure::Miss)
        );
    }

    #[test]
    fn a_grasp_driving_into_the_table_fails_for_the_table() {
        // TCP 1 cm above the table: the pads (4 cm wide along y = up) go below it.
        let g = grasp([0.0, 0.0, 0.01], Vector3::y(), Vector3::x(), 0.08);
        assert_eq!(
            judge(&box_scene(), &g, &gripper()).failure,
            Some(Failure::Table)
        );
    }

    #[test]
    fn a_grasp_too_wide_for_the_object_fails() {
        let scene = Scene::tabletop(
            Shape::Box {
                x: 0.06,
                y: 0.14,
                z: 0.2,
            },
            0.0,
        );
        // Closing across the 0.14 m side with a 0.10 m gripper.
        let g = grasp([0.0, 0.0, 0.1], Vector3::y(), Vector3::x(), 0.10);
        let j = judge(&scene, &g, &gripper());
        assert!(
            matches!(j.failure, Some(Failure::Collision | Failure::TooWide)),
            "{j:?}"
        );
    }

    #[test]
    fn slanted_faces_need_more_friction() {
        // A box turned 30° about z, closed along world y: contacts on faces
        // at 30° to the closing line need μ ≥ tan 30° ≈ 0.58.
        let (scene, g) = turned_box_grasp();
        let j = judge(&scene, &g, &gripper());
        assert!(
            j.failure.is_none() || j.failure == Some(Failure::Slips),
            "{j:?}"
        );
        assert!(j.min_mu > 0.4, "{j:?}");
        assert_eq!(j.bound, Some(Bound::Cone), "{j:?}");
        assert!(!j.holds_at(0.4));
    }

    /// A 6 cm ball gripped from above with the fingertips 15 mm over its
    /// equator touches on the pads' tip edge only, at 30° to the closing
    /// line; at the equator the pads touch face-on.
    #[test]
    fn a_pad_touching_with_its_tip_edge_only_is_flagged() {
        let r = 0.03;
        let scene = Scene::tabletop(Shape::ball(r, 32), 0.0);
        let hd = gripper().finger_depth_m / 2.0;
        let at = |tip: f64| grasp([0.0, 0.0, tip + hd], Vector3::x(), -Vector3::z(), 0.08);
        let high = judge(&scene, &at(r + 0.015), &gripper());
        assert!(high.tip_contact, "{high:?}");
        assert!(high.min_mu > 0.5, "{high:?}");
        let equator = judge(&scene, &at(r - 0.005), &gripper());
        assert!(!equator.tip_contact, "{equator:?}");
        assert!(equator.holds_at(0.5), "{equator:?}");
    }

    #[test]
    fn a_small_round_knob_is_met_at_its_crest() {
        // A block 4 cm tall with an 8 mm ball standing 6 mm out of its +x
        // face, gripped from above between the block's −x wall and the
        // ball. The ball's crest lies midway between the 5 mm rows and
        // columns a 9 × 9 grid would sample: the nearest of those meets
        // the ball 3.5 mm off its crest, where its normal is 62° off the
        // closing axis (μ ≈ 0.6 with the wall's normal). A flat pad meets
        // the crest.
        let r = 0.004;
        let block = Mesh::cuboid(
            Point3::new(-0.01, 0.0, 0.02),
            Vector3::new(0.01, 0.02, 0.02),
        );
        let knob = Shape::ball(r, 32)
            .to_mesh()
            .mapped(|p| Point3::new(p.x + 0.002, p.y + 0.0025, p.z + 0.0225 - r));
        let scene = Scene::tabletop(Shape::Mesh(Arc::new(block.merged(&knob))), 0.0);
        let g = grasp([-0.006, 0.0, 0.03], Vector3::x(), -Vector3::z(), 0.05);
        let j = judge(&scene, &g, &gripper());
        assert_eq!(j.failure, None, "{j:?}");
        assert!(j.min_mu < 0.2, "{j:?}");
        assert!((j.contact_width_m - (0.022 + r)).abs() < 0.001, "{j:?}");
    }

    #[test]
    fn gripping_far_from_the_centre_of_mass_needs_more_friction() {
        // A 0.24 × 0.05 × 0.05 m box lying along x (0.3 kg at 500 kg/m³),
        // closed across y at its centre and 10 cm out along its length.
        let scene = Scene::tabletop(
            Shape::Box {
                x: 0.24,
                y: 0.05,
                z: 0.05,
            },
            0.0,
        );
        let at = |x: f64| grasp([x, 0.0, 0.035], Vector3::y(), -Vector3::z(), 0.07);
        let centre = judge(&scene, &at(0.0), &gripper());
        let end = judge(&scene, &at(0.10), &gripper());
        assert_eq!(centre.failure, None, "{centre:?}");
        assert!(centre.holds_at(0.5), "{centre:?}");
        assert!(end.min_mu > centre.min_mu + 0.3, "{centre:?} {end:?}");
        assert!(!end.holds_at(0.5), "{end:?}");
        assert_eq!(end.bound, Some(Bound::Torque), "{end:?}");
    }

    #[test]
    fn a_cylinder_grasped_across_its_axis_holds_at_low_friction() {
        let scene = Scene::tabletop(
            Shape::Cylinder {
                radius: 0.035,
                height: 0.2,
            },
            0.0,
        );
        let g = grasp([-0.015, 0.0, 0.1], Vector3::y(), Vector3::x(), 0.08);
        let j = judge(&scene, &g, &gripper());
        assert_eq!(j.failure, None, "{j:?}");
        assert!(j.min_mu < 0.2, "{j:?}");
    }

    #[test]
    fn an_execution_error_moves_the_hand_rigidly_and_none_leaves_it() {
        let g = grasp([0.0, 0.0, 0.1], Vector3::y(), Vector3::x(), 0.08);
        let mut rng = SplitMix64::new(7);
        let same = ExecutionError::default().apply(&g, &mut rng);
        assert_eq!(
            (same.position, same.orientation),
            (g.position, g.orientation)
        );
        let error = ExecutionError {
            position_m: 0.003,
            angle_rad: 2f64.to_radians(),
        };
        let (mut moved, mut turned) = (0.0, 0.0);
        for _ in 0..200 {
            let e = error.apply(&g, &mut rng);
            let (a, b) = (g.world_from_tcp(), e.world_from_tcp());
            moved += (b.translation.vector - a.translation.vector).norm() / 200.0;
            turned += a.rotation.angle_to(&b.rotation) / 200.0;
            // The pre-grasp stays on the (turned) approach, as far back.
            let back = b.inverse() * Point3::from(e.pre_grasp.position);
            assert!((back - Point3::new(0.0, 0.0, -0.1)).norm() < 1e-9, "{back}");
            assert_eq!(e.opening_m, g.opening_m);
        }
        // The mean length of a 3-D normal vector of σ is about 1.6 σ.
        assert!((0.0035..0.0060).contains(&moved), "{moved}");
        let turned_deg = turned.to_degrees();
        assert!((2.5..4.0).contains(&turned_deg), "{turned_deg}");
    }
}
