//! The planner on synthetic scenes whose answer is known by construction:
//! objects on a table, ray-cast by a Kinect-class camera. The paper's own
//! behaviour is checked with `PlannerConfig::paper()`; the approach search
//! and the other extensions with the defaults.

mod common;

use graspd::planner::next_view::{Rule, Trigger};
use graspd::planner::{plan, Grasp, NextView, Outcome, Plan, PlannerConfig, Pose};
use graspd::sim::{tabletop_view, Camera, Shape, View};
use nalgebra::{Isometry3, Vector3};

fn view(shape: Shape, yaw_deg: f64, elevation_deg: f64) -> View {
    tabletop_view(
        shape,
        yaw_deg.to_radians(),
        0.7,
        elevation_deg.to_radians(),
        0.0,
        &Camera::kinect(),
    )
}

/// The paper's planner (one frame: approach from the sensor's side).
fn plan_view(v: &View) -> Plan {
    plan(&v.cloud, &v.world_from_sensor, &PlannerConfig::paper())
}

fn expect_grasp(p: &Plan) -> (&Grasp, &[Grasp]) {
    match &p.outcome {
        Outcome::Grasp {
            grasp,
            alternatives,
        } => (grasp, alternatives),
        other => panic!("expected a grasp, got {} ({})", other.name(), p.reason),
    }
}

fn expect_next_view(p: &Plan) -> &NextView {
    match &p.outcome {
        Outcome::NextView { next_view } => next_view,
        other => panic!("expected a next view, got {} ({})", other.name(), p.reason),
    }
}

fn hand_axes(g: &Grasp) -> [Vector3<f64>; 3] {
    let r = g.world_from_tcp().rotation.to_rotation_matrix();
    let m = r.matrix();
    [
        m.column(0).into_owned(),
        m.column(1).into_owned(),
        m.column(2).into_owned(),
    ]
}

#[test]
fn upright_cylinder_from_the_side_is_grasped_across_its_axis() {
    let r = 0.035;
    let v = view(
        Shape::Cylinder {
            radius: r,
            height: 0.2,
        },
        0.0,
        15.0,
    );
    let p = plan_view(&v);
    let (g, _) = expect_grasp(&p);
    assert!(
        (g.object_width_m - 2.0 * r).abs() < 0.006,
        "width {} vs 2r {}",
        g.object_width_m,
        2.0 * r
    );
    assert!(g.delta_rad < 0.05, "δ {}", g.delta_rad);
    assert!(g.z_diff_m < 0.002, "|Z1 − Z2| {}", g.z_diff_m);
    let [closing, width, approach] = hand_axes(g);
    assert!(
        closing.z.abs() < 0.05,
        "closing axis across the (vertical) cylinder axis: {closing}"
    );
    assert!(
        width.z.abs() > 0.99,
        "finger-width axis along the cylinder axis: {width}"
    );
    // Approach comes from the camera side (camera at −x).
    assert!(approach.x > 0.9, "approach {approach}");
    // The TCP is in front of the axis by less than the finger reach.
    let horizontal = (g.position[0].powi(2) + g.position[1].powi(2)).sqrt();
    assert!(horizontal < 0.03, "TCP {:?}", g.position);
    assert!(
        g.position[2] > 0.02 + 0.005 && g.position[2] < 0.2,
        "TCP height {:?}",
        g.position
    );
    // Pre-grasp is back along the approach axis.
    let pre = Vector3::from(g.pre_grasp.position) - Vector3::from(g.position);
    assert!((pre.normalize() + approach).norm() < 1e-9 && (pre.norm() - 0.10).abs() < 1e-9);
}

#[test]
fn box_face_on_passes_the_xoz_check() {
    let v = view(
        Shape::Box {
            x: 0.04,
            y: 0.06,
            z: 0.20,
        },
        0.0,
        15.0,
    );
    let p = plan_view(&v);
    let (g, _) = expect_grasp(&p);
    assert!(g.z_diff_m < 0.002, "face-on |Z1 − Z2| {}", g.z_diff_m);
    assert!(
        (g.object_width_m - 0.06).abs() < 0.006,
        "width {}",
        g.object_width_m
    );
}

/// The paper's Fig. 10: a box turned 10° and 25° fails XOZ; the main plane
/// (its front face, narrower than the grasp range) sends the sensor
/// perpendicular to it, β = π/2 − α = the turn; from there it is grasped.
#[test]
fn turned_box_fails_xoz_and_the_perpendicular_view_grasps_it() {
    for turn in [10.0f64, 25.0] {
        let shape = Shape::Box {
            x: 0.05,
            y: 0.065,
            z: 0.20,
        };
        let v = view(shape.clone(), turn, 15.0);
        let p = plan_view(&v);
        let nv = expect_next_view(&p);
        assert_eq!(nv.trigger, Trigger::XozFailed, "{turn}°: {}", p.reason);
        assert_eq!(nv.rule, Rule::Perpendicular, "{turn}°: {}", p.reason);
        assert!(
            (nv.beta_rad.abs().to_degrees() - turn).abs() < 3.0,
            "{turn}°: β = {:.1}°",
            nv.beta_rad.to_degrees()
        );
        assert!((nv.alpha_rad + nv.beta_rad.abs() - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        // Second view from the pose the planner asked for.
        let second = follow(&v, &p, nv);
        let (g, _) = expect_grasp(&second);
        assert!(
            g.z_diff_m < 0.004,
            "{turn}°, second view: |Z1 − Z2| {}",
            g.z_diff_m
        );
    }
}

/// A wide box face (wider than the grasp range) seen at 10°: no graspable row;
/// the main plane is wider than the range, so the sensor moves tangent to it
/// (β = α) and then sees the narrow side.
#[test]
fn wide_face_sends_the_sensor_tangent_and_the_side_is_grasped() {
    let shape = Shape::Box {
        x: 0.06,
        y: 0.14,
        z: 0.20,
    };
    let v = view(shape, 10.0, 15.0);
    let p = plan_view(&v);
    let nv = expect_next_view(&p);
    assert_eq!(nv.trigger, Trigger::NoGraspableRow, "{}", p.reason);
    assert_eq!(nv.rule, Rule::Tangent, "{}", p.reason);
    assert!((nv.beta_rad.abs() - nv.alpha_rad).abs() < 1e-9);
    assert!(
        (nv.beta_rad.abs().to_degrees() - 80.0).abs() < 3.0,
        "β {:.1}°",
        nv.beta_rad.to_degrees()
    );
    assert!(nv.main_plane_width_m > 0.12, "d {}", nv.main_plane_width_m);
    let second = follow(&v, &p, nv);
    let (g, _) = expect_grasp(&second);
    assert!(
        (g.object_width_m - 0.06).abs() < 0.008,
        "width {}",
        g.object_width_m
    );
    // The alternative sees the same plane edge-on from its other side: the
    // chosen position turned by π about the principal axis through the
    // centre; from there the other narrow side is grasped.
    assert_eq!(nv.alternatives.len(), 1);
    let alt = nv.alternatives[0];
    let object = p.object.as_ref().unwrap().world_from_object;
    let centre = Vector3::from(object.position);
    let axis = object.to_isometry().rotation * Vector3::y_axis();
    let turned = centre
        + nalgebra::UnitQuaternion::from_axis_angle(&axis, std::f64::consts::PI)
            * (Vector3::from(nv.sensor_position) - centre);
    assert!(
        (turned - Vector3::from(alt.position)).norm() < 1e-6,
        "{turned} vs {:?}",
        alt.position
    );
    let third = follow_pose(&v, &p, &alt, nv.distance_m);
    let (g, _) = expect_grasp(&third);
    assert!(
        (g.object_width_m - 0.06).abs() < 0.008,
        "width {}",
        g.object_width_m
    );
}

/// Renders the scene again from the next view's sensor pose.
fn follow(v: &View, first: &Plan, nv: &NextView) -> Plan {
    let pose = Pose {
        position: nv.sensor_position,
        orientation: nv.sensor_orientation,
    };
    follow_pose(v, first, &pose, nv.distance_m)
}

/// Renders the scene from `next` (R from the object centre, looking at it).
fn follow_pose(v: &View, first: &Plan, next: &Pose, distance_m: f64) -> Plan {
    let pose: Isometry3<f64> = next.to_isometry();
    let centre = Vector3::from(first.object.as_ref().unwrap().world_from_object.position);
    let d = (Vector3::from(next.position) - centre).norm();
    assert!(
        (d - distance_m).abs() < 1e-9,
        "sensor at R from the object centre: {d}"
    );
    let optical = pose.rotation * Vector3::z();
    assert!(
        optical.dot(&(centre - Vector3::from(next.position)).normalize()) > 1.0 - 1e-9,
        "looks at the centre"
    );
    let cloud = Camera::kinect().render(&v.scene, &pose);
    plan(&cloud, &pose, &PlannerConfig::paper())
}

#[test]
fn an_object_wider_than_the_gripper_is_never_grasped() {
    for (yaw, elevation) in [(0.0, 15.0), (30.0, 30.0), (60.0, 45.0)] {
        let v = view(
            Shape::Cylinder {
                radius: 0.07,
                height: 0.2,
            },
            yaw,
            elevation,
        );
        let p = plan_view(&v);
        let nv = expect_next_view(&p);
        // The top cap's last rows may be narrow; no run is as long as the hand.
        assert!(
            matches!(
                nv.trigger,
                Trigger::NoGraspableRow | Trigger::ZoneShorterThanHand
            ),
            "{}",
            p.reason
        );
    }
}

#[test]
fn tapered_bottle_is_grasped_where_its_sides_are_parallel() {
    let v = view(Shape::builtin("bottle").unwrap(), 0.0, 20.0);
    let p = plan_view(&v);
    let (g, alternatives) = expect_grasp(&p);
    // The straight body spans 0–0.16 m; the pads (0.04 m) must sit on it.
    assert!(
        g.position[2] > 0.02 && g.position[2] < 0.14,
        "TCP height {}",
        g.position[2]
    );
    assert!(g.delta_rad < 0.05, "δ {}", g.delta_rad);
    assert!(alternatives.iter().all(|a| a.score >= g.score));
}

#[test]
fn fingers_stay_above_the_table() {
    let v = view(Shape::builtin("can").unwrap(), 0.0, 10.0);
    let p = plan_view(&v);
    let (g, alternatives) = expect_grasp(&p);
    let half_width = PlannerConfig::default().gripper.hand_width_m / 2.0;
    for a in std::iter::once(g).chain(alternatives) {
        assert!(
            a.position[2] - half_width >= 0.005 - 1e-9,
            "pad edge below the table clearance: {:?}",
            a.position
        );
    }
}

#[test]
fn empty_table_is_no_object() {
    let v = View {
        cloud: Camera::kinect().render(
            &graspd::sim::Scene::table_only(),
            &view(Shape::builtin("can").unwrap(), 0.0, 30.0).world_from_sensor,
        ),
        ..view(Shape::builtin("can").unwrap(), 0.0, 30.0)
    };
    let p = plan_view(&v);
    assert!(matches!(p.outcome, Outcome::NoObject), "{}", p.reason);
}

#[test]
fn plans_are_deterministic() {
    let v = view(Shape::builtin("cup").unwrap(), 20.0, 30.0);
    let a = serde_json::to_value(plan_view(&v).outcome).unwrap();
    let b = serde_json::to_value(plan_view(&v).outcome).unwrap();
    assert_eq!(a, b);
}

/// Degenerate and hostile clouds give an outcome with a reason, never a panic.
#[test]
fn degenerate_clouds_never_panic() {
    use graspd::cloud::PointCloud;
    let mut rng = graspd::planner::geom::SplitMix64::new(99);
    let mut random = |n: usize, scale: f32, offset: f32| -> Vec<[f32; 3]> {
        (0..n)
            .map(|_| [0; 3].map(|_: i32| offset + scale * rng.unit() as f32))
            .collect()
    };
    let cases: Vec<(&str, Vec<[f32; 3]>)> = vec![
        ("empty", vec![]),
        ("one point", vec![[0.0, 0.0, 1.0]]),
        ("all identical", vec![[0.1, 0.2, 1.0]; 5000]),
        (
            "a line",
            (0..5000)
                .map(|i| [0.0, 0.0, 0.6 + i as f32 * 1e-4])
                .collect(),
        ),
        (
            "a flat patch",
            (0..5000)
                .map(|i| [(i % 70) as f32 * 0.002, (i / 70) as f32 * 0.002, 1.0])
                .collect(),
        ),
        ("random cube", random(20_000, 0.3, 0.6)),
        ("huge coordinates", vec![[1e30, -1e30, 1e30]; 1000]),
        ("all NaN", vec![[f32::NAN; 3]; 1000]),
        ("infinities", vec![[f32::INFINITY, 0.0, 1.0]; 1000]),
    ];
    let config = PlannerConfig::default();
    for (name, points) in cases {
        for pose in [
            Isometry3::identity(),
            Isometry3::translation(f64::NAN, 0.0, 0.0),
        ] {
            let p = plan(&PointCloud::unorganized(points.clone()), &pose, &config);
            assert!(
                !p.reason.is_empty(),
                "{name}: an outcome always has a reason"
            );
            assert!(
                !matches!(p.outcome, Outcome::Grasp { .. }) || name == "random cube",
                "{name}: {}",
                p.reason
            );
        }
    }
}

#[test]
fn in_a_rooms_corner_the_table_is_the_level_plane_and_the_block_on_it_is_grasped() {
    // From 150° the camera looks past the block along the wall at +y, which
    // fills more of the view than the table does (found by a scan of 84
    // views; from the other 81 the block was grasped either way).
    let mut wall_taken = 0;
    for (elevation_deg, azimuth_deg) in [(25.0, 150.0), (30.0, 150.0), (35.0, 150.0), (30.0, 225.0)]
    {
        let v = common::block_in_a_rooms_corner(elevation_deg, azimuth_deg);
        let on_block = |p: &Plan| match &p.outcome {
            Outcome::Grasp { grasp, .. } => {
                let at = grasp.world_from_tcp().translation.vector;
                (at.x - 0.45).hypot(at.y - 0.1) < 0.03 && at.z > 0.0
            }
            _ => false,
        };
        let level = plan(&v.cloud, &v.world_from_sensor, &PlannerConfig::default());
        assert!(
            on_block(&level),
            "{elevation_deg}°, {azimuth_deg}°: {}",
            level.reason
        );
        // Any plane may be the table (the paper's rule): the biggest is a
        // wall, and what "stands" on it is not the block.
        let mut any = PlannerConfig::default();
        any.isolate.max_table_tilt_rad = std::f64::consts::FRAC_PI_2;
        let any = plan(&v.cloud, &v.world_from_sensor, &any);
        wall_taken += usize::from(!on_block(&any));
    }
    assert!(
        wall_taken >= 3,
        "{wall_taken} views took a wall for the table"
    );
}

#[test]
fn in_a_rooms_corner_the_walls_are_set_aside_unvoxelised_and_the_grasp_is_the_same() {
    // `isolate.wall_points`: the walls' 50 000–130 000 points over the
    // table are binned on their planes rather than voxelised and clustered.
    let mut voxelise_all = PlannerConfig::default();
    voxelise_all.isolate.wall_points = 0;
    for (elevation_deg, azimuth_deg) in [(25.0, 150.0), (45.0, 200.0), (30.0, 225.0), (60.0, 120.0)]
    {
        let v = common::block_in_a_rooms_corner(elevation_deg, azimuth_deg);
        let walls = plan(&v.cloud, &v.world_from_sensor, &PlannerConfig::default());
        let all = plan(&v.cloud, &v.world_from_sensor, &voxelise_all);
        let at = |p: &Plan| match &p.outcome {
            Outcome::Grasp { grasp, .. } => grasp.world_from_tcp(),
            _ => panic!("{elevation_deg}°, {azimuth_deg}°: {}", p.reason),
        };
        let (a, b) = (at(&walls), at(&all));
        assert!(
            (a.translation.vector - b.translation.vector).norm() < 1e-9
                && a.rotation.angle_to(&b.rotation) < 1e-9,
            "{elevation_deg}°, {azimuth_deg}°: {} against {}",
            walls.reason,
            all.reason
        );
        let (d, e) = (&walls.diagnostics, &all.diagnostics);
        assert_eq!(d.points_above_table, e.points_above_table);
        assert_eq!(d.points_object, e.points_object);
        assert!(
            d.points_above_table > 40_000 && d.voxels * 20 < e.voxels,
            "{elevation_deg}°, {azimuth_deg}°: {} points over the table, {} voxels against {}",
            d.points_above_table,
            d.voxels,
            e.voxels
        );
    }
}

#[test]
fn a_world_whose_up_is_not_the_configured_one_still_finds_its_table() {
    // No level plane by that up has an object on it: any plane is tried.
    let v = view(
        Shape::Box {
            x: 0.03,
            y: 0.05,
            z: 0.04,
        },
        20.0,
        40.0,
    );
    let mut sideways = PlannerConfig::default();
    sideways.isolate.world_up = [1.0, 0.0, 0.0];
    for config in [PlannerConfig::default(), sideways] {
        let p = plan(&v.cloud, &v.world_from_sensor, &config);
        let (grasp, _) = expect_grasp(&p);
        let at = grasp.world_from_tcp().translation.vector;
        assert!(at.xy().norm() < 0.03 && at.z > 0.0, "{at:?}: {}", p.reason);
    }
}
