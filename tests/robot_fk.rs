//! Forward kinematics of the real UR5 URDF against Universal Robots'
//! published DH table (`../shared/data/SOURCES.md`).

mod common;

use graspd::planner::geom::SplitMix64;
use graspd::robot::{load_urdf, RobotProfile};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// UR5 (CB3) DH: (a, d, alpha) per joint.
const DH: [(f64, f64, f64); 6] = [
    (0.0, 0.089159, std::f64::consts::FRAC_PI_2),
    (-0.425, 0.0, 0.0),
    (-0.39225, 0.0, 0.0),
    (0.0, 0.10915, std::f64::consts::FRAC_PI_2),
    (0.0, 0.09465, -std::f64::consts::FRAC_PI_2),
    (0.0, 0.0823, 0.0),
];

fn dh_forward(q: &[f64]) -> Isometry3<f64> {
    let mut t = Isometry3::identity();
    for (k, &(a, d, alpha)) in DH.iter().enumerate() {
        t *= UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[k]);
        t *= Translation3::new(a, 0.0, d);
        t *= UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha);
    }
    t
}

#[test]
fn urdf_fk_matches_the_dh_table_over_random_configurations() {
    let Some(path) = common::data_file("robots/ur5/ur5_robot.urdf") else {
        return;
    };
    let chain = load_urdf(&path, "base", "tool0").unwrap();
    let builtin = RobotProfile::builtin_ur5().chain.unwrap();
    let names: Vec<String> = chain.joint_names().map(String::from).collect();
    assert_eq!(
        names,
        builtin.joint_names().map(String::from).collect::<Vec<_>>()
    );
    let mut rng = SplitMix64::new(2024);
    let mut worst_pos: f64 = 0.0;
    let mut worst_rot: f64 = 0.0;
    for _ in 0..1000 {
        let q: Vec<f64> = (0..6)
            .map(|k| {
                if k == 2 {
                    (rng.unit() * 2.0 - 1.0) * 3.1
                } else {
                    (rng.unit() * 2.0 - 1.0) * 6.2
                }
            })
            .collect();
        let positions = chain.positions(&names, &q).unwrap();
        let urdf = chain.forward(&positions);
        let dh = dh_forward(&q);
        worst_pos = worst_pos.max((urdf.translation.vector - dh.translation.vector).norm());
        worst_rot = worst_rot.max(urdf.rotation.angle_to(&dh.rotation));
        // The compiled-in profile is the same robot.
        let b = builtin.forward(&builtin.positions(&names, &q).unwrap());
        assert!((b.translation.vector - urdf.translation.vector).norm() < 1e-12);
        assert!(b.rotation.angle_to(&urdf.rotation) < 1e-9);
    }
    assert!(worst_pos <= 1e-9, "worst position error {worst_pos:e} m");
    // tool0 is defined to be the DH flange frame.
    assert!(
        worst_rot <= 1e-6,
        "worst orientation error {worst_rot:e} rad"
    );
}

#[test]
fn missing_links_are_named() {
    let Some(path) = common::data_file("robots/ur5/ur5_robot.urdf") else {
        return;
    };
    let e = load_urdf(&path, "base", "camera_link")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("camera_link") && e.contains("ur5_robot.urdf"),
        "{e}"
    );
}

/// The shared UR5 URDF's collision meshes (`package://` paths, found by name
/// under the URDF's folder) become one convex hull per link; the built-in
/// UR5's primitives, sized to those meshes, never put the arm's lowest
/// point above the hulls' (5 mm slack) nor more than 2.5 cm below it (box
/// corners around round joints: 2.1 cm at worst), over random poses.
#[test]
fn the_built_in_collision_shapes_follow_the_ur5_meshes() {
    use graspd::robot::collide::ArmModel;
    let Some(path) = common::data_file("robots/ur5/ur5_robot.urdf") else {
        return;
    };
    let meshes = load_urdf(&path, "base", "tool0").unwrap();
    let hulls = ArmModel::new(&meshes).unwrap();
    assert!(format!("{hulls:?}").contains("forearm_link"), "{hulls:?}");
    let builtin = RobotProfile::builtin_ur5().chain.unwrap();
    let prims = ArmModel::new(&builtin).unwrap();
    let mut rng = SplitMix64::new(7);
    let mut worst: f64 = 0.0;
    for _ in 0..300 {
        let q: [f64; 6] =
            std::array::from_fn(|k| (rng.unit() * 2.0 - 1.0) * if k == 2 { 3.1 } else { 6.2 });
        let plane = [0.0, 0.0, 1.0, 0.0];
        let (a, b) = (
            hulls.height_above(&meshes, &q, &plane),
            prims.height_above(&builtin, &q, &plane),
        );
        assert!(a.is_finite() && b.is_finite());
        // The primitives may be larger than the hulls, never much smaller.
        assert!(
            b <= a + 0.005,
            "at {q:?}: primitives {b:.3} m, meshes {a:.3} m"
        );
        worst = worst.max(a - b);
    }
    assert!(
        worst < 0.025,
        "the primitives reach {worst:.3} m lower than the meshes"
    );
}
