//! The approach search and the other extensions beyond the paper, on
//! rendered scenes: small objects seen from above the table, and a graspable
//! object beside one too wide for the gripper. Each case also runs the
//! paper's configuration, to show what the extension changes.

mod common;

use graspd::planner::{plan, Outcome, PlannerConfig};
use graspd::sim::judge::judge;
use graspd::sim::{look_at, tabletop_view, Camera, Noise, Scene, Shape};
use nalgebra::{Point3, Vector3};

fn camera() -> Camera {
    Camera {
        noise: Some(Noise {
            min_range_m: 0.4,
            ..Noise::kinect(5)
        }),
        ..Camera::xtion()
    }
}

/// A camera `distance` from `target`, `elevation` above the table, from −x.
fn seen_from(target: Point3<f64>, distance: f64, elevation_deg: f64) -> nalgebra::Isometry3<f64> {
    let e = elevation_deg.to_radians();
    let eye = target + Vector3::new(-e.cos(), 0.0, e.sin()) * distance;
    look_at(&eye, &target, &Vector3::z())
}

#[test]
fn a_two_centimetre_block_seen_from_45_degrees_is_grasped_from_above() {
    for yaw in [0.0f64, 30.0, 60.0] {
        let scene = Scene::tabletop_at(
            &Shape::Box {
                x: 0.02,
                y: 0.03,
                z: 0.02,
            },
            [0.4, 0.0],
            yaw.to_radians(),
        );
        let pose = seen_from(Point3::new(0.4, 0.0, 0.01), 0.6, 45.0);
        let cloud = camera().render(&scene, &pose);
        let paper = plan(&cloud, &pose, &PlannerConfig::paper());
        assert!(
            !matches!(paper.outcome, Outcome::Grasp { .. }),
            "the paper's single frame was expected to fail here: {}",
            paper.reason
        );
        let config = PlannerConfig::default();
        let p = plan(&cloud, &pose, &config);
        let Outcome::Grasp { grasp, .. } = &p.outcome else {
            panic!("yaw {yaw}: {} ({})", p.outcome.name(), p.reason);
        };
        let approach = grasp.world_from_tcp() * Vector3::z();
        assert!(
            approach.z < -0.7,
            "yaw {yaw}: approach {approach} ({})",
            grasp.approach
        );
        let j = judge(&scene, grasp, &config.gripper);
        assert!(j.holds_at(0.5), "yaw {yaw}: {j:?} ({})", p.reason);
    }
}

/// Lowers a grasp (and its pre-grasp) by `dz` along the world's z: an arm
/// that ends up that much low.
fn lowered(grasp: &graspd::planner::Grasp, dz: f64) -> graspd::planner::Grasp {
    let mut g = grasp.clone();
    g.position[2] -= dz;
    g.pre_grasp.position[2] -= dz;
    g
}

/// A box `x` × `y` × `z` at (0.4, 0) turned `yaw`, seen from 50° above at
/// 0.6 m: the scene, the view and its cloud.
fn low_box(
    x: f64,
    y: f64,
    z: f64,
    yaw: f64,
) -> (Scene, nalgebra::Isometry3<f64>, graspd::cloud::PointCloud) {
    let scene = Scene::tabletop_at(&Shape::Box { x, y, z }, [0.4, 0.0], yaw);
    let pose = seen_from(Point3::new(0.4, 0.0, z / 2.0), 0.6, 50.0);
    let cloud = camera().render(&scene, &pose);
    (scene, pose, cloud)
}

/// The default configuration changed by `set`, and its grasp on `cloud`,
/// judged to hold at μ = 0.5 on `scene`; `case` names the configuration in
/// a failure.
fn held_grasp(
    scene: &Scene,
    cloud: &graspd::cloud::PointCloud,
    pose: &nalgebra::Isometry3<f64>,
    case: &str,
    set: impl FnOnce(&mut PlannerConfig),
) -> (graspd::planner::Grasp, PlannerConfig) {
    let mut config = PlannerConfig::default();
    set(&mut config);
    let p = plan(cloud, pose, &config);
    let Outcome::Grasp { grasp, .. } = p.outcome else {
        panic!("{case}: {} ({})", p.outcome.name(), p.reason);
    };
    let j = judge(scene, &grasp, &config.gripper);
    assert!(j.holds_at(0.5), "{case}: {j:?} ({})", grasp.approach);
    (grasp, config)
}

#[test]
fn a_low_block_is_gripped_with_a_margin_over_the_table() {
    // A 2.5 cm block from above: without the margin the fingertips stop at
    // the bare table clearance (5 mm), and an arm 6 mm low puts them into
    // the table; with it they stop higher and the grasp still holds.
    let (scene, pose, cloud) = low_box(0.03, 0.04, 0.025, 0.3);
    let grasp_with = |margin: f64| {
        held_grasp(&scene, &cloud, &pose, &format!("margin {margin}"), |c| {
            c.approach.table_margin_m = margin
        })
    };
    let (bare, config) = grasp_with(0.0);
    let low = judge(&scene, &lowered(&bare, 0.006), &config.gripper);
    assert_eq!(
        low.failure,
        Some(graspd::sim::judge::Failure::Table),
        "without the margin, 6 mm low: {low:?} ({})",
        bare.approach
    );
    let (kept, config) = grasp_with(PlannerConfig::default().approach.table_margin_m);
    assert!(
        kept.position[2] > bare.position[2] + 0.002,
        "{kept:?} vs {bare:?}"
    );
    let low = judge(&scene, &lowered(&kept, 0.006), &config.gripper);
    assert!(
        low.holds_at(0.5),
        "with the margin, 6 mm low: {low:?} ({})",
        kept.approach
    );
}

#[test]
fn a_flat_box_is_gripped_midway_between_the_table_and_the_depth_its_pads_must_reach() {
    // A box 13 mm tall from above: the margin used to take the tips halfway
    // from the bare clearance (5 mm) to its seen top edge, 9 mm over the
    // table, leaving the pads 4 mm of side; a hand 5 mm higher than planned
    // (pads a centimetre shorter than configured, or an arm high) then
    // closed over it. From the table, the tips stay lower (6.4 mm), and
    // still above the bare clearance.
    let (scene, pose, cloud) = low_box(0.05, 0.065, 0.013, 0.4);
    let grasp_with = |from_table: bool| {
        let case = format!("from the table {from_table}");
        held_grasp(&scene, &cloud, &pose, &case, |c| {
            c.approach.margin_from_table = from_table
        })
    };
    let (before, config) = grasp_with(false);
    let (kept, _) = grasp_with(true);
    let tips = |g: &graspd::planner::Grasp| g.position[2] - config.gripper.finger_depth_m / 2.0;
    assert!(
        tips(&kept) < tips(&before) - 0.001,
        "tips at {:.4} m, before {:.4} m",
        tips(&kept),
        tips(&before)
    );
    assert!(
        tips(&kept) > config.collision.table_clearance_m - 1e-3,
        "tips at {:.4} m",
        tips(&kept)
    );
    // Played out in rigid-body dynamics with pads a centimetre shorter
    // than configured (centred on the same TCP, so their tips 5 mm higher).
    let short = graspd::planner::config::GripperConfig {
        finger_depth_m: config.gripper.finger_depth_m - 0.01,
        ..config.gripper.clone()
    };
    let physics = graspd::sim::judge::Physics::default();
    let lift = |g| graspd::sim::dynamics::lift(&scene, g, &short, &physics, 0.5);
    let (now, then) = (lift(&kept), lift(&before));
    assert!(now.lifted(), "short pads: {}", now.describe());
    assert!(!then.lifted(), "short pads, before: {}", then.describe());
}

/// A 14 cm box (too wide for the gripper) on the optical axis, a can 17 cm
/// beside it, seen from 40° above: the scene, the view and its cloud.
fn box_and_can() -> (Scene, nalgebra::Isometry3<f64>, graspd::cloud::PointCloud) {
    let mut scene = Scene::tabletop_at(
        &Shape::Box {
            x: 0.14,
            y: 0.14,
            z: 0.12,
        },
        [0.45, 0.0],
        0.0,
    );
    let can = Scene::tabletop_at(
        &Shape::Cylinder {
            radius: 0.03,
            height: 0.11,
        },
        [0.45, 0.17],
        0.0,
    );
    scene.primitives.extend(can.primitives.into_iter().skip(1));
    let pose = seen_from(Point3::new(0.45, 0.03, 0.06), 0.7, 40.0);
    let cloud = camera().render(&scene, &pose);
    (scene, pose, cloud)
}

#[test]
fn a_graspable_can_beside_a_box_too_wide_is_grasped() {
    let (scene, pose, cloud) = box_and_can();
    let paper = plan(&cloud, &pose, &PlannerConfig::paper());
    assert!(
        !matches!(paper.outcome, Outcome::Grasp { .. }),
        "the paper only tries the box: {}",
        paper.reason
    );
    let config = PlannerConfig::default();
    let p = plan(&cloud, &pose, &config);
    let Outcome::Grasp { grasp, .. } = &p.outcome else {
        panic!("{} ({})", p.outcome.name(), p.reason);
    };
    assert!(
        (grasp.position[1] - 0.17).abs() < 0.04 && (grasp.position[0] - 0.45).abs() < 0.04,
        "the grasp is on the can: {:?} ({})",
        grasp.position,
        p.reason
    );
    let object = p.object.as_ref().unwrap();
    assert_eq!(object.candidate, 1, "{}", p.reason);
    assert!(p.reason.contains("object 2 of"), "{}", p.reason);
    let j = judge(&scene, grasp, &config.gripper);
    assert!(j.holds_at(0.5), "{j:?}: {}", p.reason);
}

#[test]
fn one_candidate_only_is_the_paper_target_choice() {
    let mut config = PlannerConfig::default();
    config.target.candidates = 1;
    let (_, pose, cloud) = box_and_can();
    let p = plan(&cloud, &pose, &config);
    if let Outcome::Grasp { grasp, .. } = &p.outcome {
        assert!(
            grasp.position[1] < 0.1,
            "only the box may be tried: {}",
            p.reason
        );
    }
}

#[test]
fn a_block_walled_in_on_every_side_is_no_grasp_not_a_next_view() {
    // A 3 cm cube in a pen of four 8 cm walls 2 cm from its faces: the
    // clusters stay apart (tolerance 1.5 cm), but no 1.6 cm finger (with
    // its 5 mm clearance) fits beside the cube from any frame. Another view
    // cannot change that.
    let mut scene = Scene::tabletop_at(
        &Shape::Box {
            x: 0.03,
            y: 0.03,
            z: 0.03,
        },
        [0.4, 0.0],
        0.0,
    );
    let off = 0.015 + 0.02 + 0.01;
    for (xy, (sx, sy)) in [
        ([0.4 + off, 0.0], (0.02, 0.12)),
        ([0.4 - off, 0.0], (0.02, 0.12)),
        ([0.4, off], (0.12, 0.02)),
        ([0.4, -off], (0.12, 0.02)),
    ] {
        let wall = Scene::tabletop_at(
            &Shape::Box {
                x: sx,
                y: sy,
                z: 0.08,
            },
            xy,
            0.0,
        );
        scene.primitives.extend(wall.primitives.into_iter().skip(1));
    }
    let pose = seen_from(Point3::new(0.4, 0.0, 0.015), 0.6, 85.0);
    let cloud = camera().render(&scene, &pose);
    let mut config = PlannerConfig::default();
    config.gripper.finger_thickness_m = 0.016;
    config.target.candidates = 1;
    let p = plan(&cloud, &pose, &config);
    assert!(
        matches!(p.outcome, Outcome::NoGrasp),
        "{}: {}",
        p.outcome.name(),
        p.reason
    );
    assert!(p.reason.contains("blocked"), "{}", p.reason);
    // Thinner fingers fit in the 2 cm gap: the same view is grasped.
    config.gripper.finger_thickness_m = 0.008;
    let p = plan(&cloud, &pose, &config);
    let Outcome::Grasp { grasp, .. } = &p.outcome else {
        panic!("{}: {}", p.outcome.name(), p.reason);
    };
    assert!(
        grasp.opening_m < 0.05,
        "the tight opening: {}",
        grasp.opening_m
    );
}

#[test]
fn a_tall_box_seen_from_low_is_gripped_near_its_middle() {
    // A cereal-box shape, 21 cm tall, its wide face towards a camera 32°
    // above the table: whatever closes across its 6 cm puts one pad behind
    // it, in its shadow. Rejecting every window whose pad is more than half
    // hidden (the rule before `approach.max_occluded`) leaves none from
    // above; ranked by the hidden share instead, the middle wins.
    // (Windows past the box's ends came later: the hand over an end has
    // less of a pad hidden, and the old rule would take it.)
    let mut old = PlannerConfig::default();
    old.approach.max_occluded = 0.5;
    old.approach.occluded_weight_rad = 0.0;
    old.search.overhang_ends = false;
    let config = PlannerConfig::default();
    for yaw in [80.0f64, 90.0, 100.0] {
        let centre = [0.45, 0.0];
        let scene = Scene::tabletop_at(
            &Shape::Box {
                x: 0.16,
                y: 0.06,
                z: 0.21,
            },
            centre,
            yaw.to_radians(),
        );
        let pose = seen_from(Point3::new(0.45, 0.0, 0.1), 0.72, 32.0);
        let cloud = camera().render(&scene, &pose);
        let before = plan(&cloud, &pose, &old);
        assert!(
            !matches!(before.outcome, Outcome::Grasp { .. }),
            "yaw {yaw}: the old occlusion rule was expected to leave no grasp: {}",
            before.reason
        );
        let p = plan(&cloud, &pose, &config);
        let Outcome::Grasp { grasp, .. } = &p.outcome else {
            panic!("yaw {yaw}: {} ({})", p.outcome.name(), p.reason);
        };
        let off = (grasp.position[0] - centre[0]).hypot(grasp.position[1] - centre[1]);
        assert!(
            off < 0.02,
            "yaw {yaw}: {off:.3} m off the middle ({})",
            p.reason
        );
        let j = judge(&scene, grasp, &config.gripper);
        assert!(j.holds_at(0.5), "yaw {yaw}: {j:?} ({})", p.reason);
    }
}

/// The closing axis's horizontal angle from the nearest face normal of a
/// box turned `yaw` about the vertical [°].
fn off_the_faces(grasp: &graspd::planner::Grasp, yaw: f64) -> f64 {
    let x = grasp.world_from_tcp() * Vector3::x();
    let a = x.y.atan2(x.x) - yaw;
    let q = std::f64::consts::FRAC_PI_2;
    let r = a.rem_euclid(q);
    r.min(q - r).to_degrees()
}

#[test]
fn a_tall_block_turned_under_a_low_view_is_closed_square_to_its_faces() {
    // A 26 × 21 × 57 mm block seen from 33° above the table: in the view's
    // projection its silhouette edges are parallel whatever its yaw, so δ
    // cannot tell a closing axis square to its faces from one 24° off them
    // (which needs μ ≈ 0.7). The squareness term in the ranking can.
    let shape = Shape::Box {
        x: 0.026,
        y: 0.021,
        z: 0.057,
    };
    let pose = seen_from(Point3::new(0.44, 0.0, 0.03), 0.6, 33.0);
    let unsquare = PlannerConfig {
        approach: graspd::planner::config::ApproachConfig {
            square_weight_rad: 0.0,
            ..Default::default()
        },
        ..PlannerConfig::default()
    };
    let mut worst_without: f64 = 0.0;
    for yaw_deg in (0..180).step_by(15) {
        let yaw = (yaw_deg as f64).to_radians();
        let scene = Scene::tabletop_at(&shape, [0.44, 0.0], yaw);
        let cloud = camera().render(&scene, &pose);
        let config = PlannerConfig::default();
        let p = plan(&cloud, &pose, &config);
        let Outcome::Grasp { grasp, .. } = &p.outcome else {
            panic!("yaw {yaw_deg}: {} ({})", p.outcome.name(), p.reason);
        };
        let off = off_the_faces(grasp, yaw);
        assert!(
            off < 8.0,
            "yaw {yaw_deg}: {off:.1}° off the faces ({})",
            p.reason
        );
        let j = judge(&scene, grasp, &config.gripper);
        assert!(j.holds_at(0.5), "yaw {yaw_deg}: {j:?} ({})", p.reason);
        if let Outcome::Grasp { grasp, .. } = &plan(&cloud, &pose, &unsquare).outcome {
            worst_without = worst_without.max(off_the_faces(grasp, yaw));
        }
    }
    assert!(
        worst_without > 10.0,
        "without the squareness term every grasp was square too ({worst_without:.1}°): the case tests nothing"
    );
}

#[test]
fn the_footprint_fallback_holds_a_mug_where_every_window_is_blocked() {
    // The YCB mug's lip is 9.3 cm across, wider than any graspable row
    // (10 cm − 2 × 5 mm). Seen steeply from above, some views leave only
    // windows that are blocked: no view would help, and the naive
    // planner's hand — from above at the footprint's centre, fully open —
    // holds it. Everywhere else the fallback changes nothing.
    let Some(path) = common::data_file("objects/ycb/025_mug.obj") else {
        return;
    };
    let mug = Shape::load(path.to_str().unwrap()).expect("the YCB mug loads");
    let config = PlannerConfig::default();
    let mut off = config.clone();
    off.approach.footprint_fallback = false;
    let (mut rescued, mut held) = (0, 0);
    for yaw in (0..16).map(|k| f64::from(k) * 22.5) {
        for elevation in [65.0f64, 70.0, 75.0, 80.0, 85.0] {
            let view = tabletop_view(
                mug.clone(),
                yaw.to_radians(),
                0.7,
                elevation.to_radians(),
                0.0,
                &camera(),
            );
            let with = plan(&view.cloud, &view.world_from_sensor, &config);
            let without = plan(&view.cloud, &view.world_from_sensor, &off);
            let at = format!("yaw {yaw}°, {elevation}° above: {}", with.reason);
            let Outcome::Grasp { grasp, .. } = &with.outcome else {
                assert_eq!(with.outcome.name(), without.outcome.name(), "{at}");
                continue;
            };
            if grasp.approach != "footprint" {
                let Outcome::Grasp { grasp: before, .. } = &without.outcome else {
                    panic!("{at}: a window's grasp only with the fallback on");
                };
                assert_eq!(grasp.position, before.position, "{at}");
                continue;
            }
            assert_eq!(without.outcome.name(), "no_grasp", "{at}");
            assert!(with.reason.contains("no view would help"), "{at}");
            assert!(grasp.opening_m <= config.gripper.max_opening_m, "{at}");
            let approach = grasp.world_from_tcp() * Vector3::z();
            assert!(approach.z < -0.999, "{at}: approach {approach}");
            rescued += 1;
            held += usize::from(judge(&view.scene, grasp, &config.gripper).holds_at(0.5));
        }
    }
    // 7 of 80 views, 6 of them held at μ = 0.5, when this was written.
    assert!(rescued >= 3, "{rescued} views answered by the fallback");
    assert!(4 * held >= 3 * rescued, "{held} of {rescued} held");
}

/// The answer after at most two views, as a robot takes them.
fn within_two_views(view: &graspd::sim::View, config: &PlannerConfig) -> graspd::planner::Plan {
    let first = plan(&view.cloud, &view.world_from_sensor, config);
    let Outcome::NextView { next_view } = &first.outcome else {
        return first;
    };
    let Some(p) = next_view
        .candidates()
        .find(|p| p.translation.vector.z > 0.1)
    else {
        return first;
    };
    plan(&camera().render(&view.scene, &p), &p, config)
}

#[test]
fn a_low_lens_whose_contacts_read_slanted_is_answered_by_the_fallback() {
    // A lens-shaped pebble, 36 mm across and 21 mm tall, widest 3 mm over
    // the table: from above every window's contact reads slanted, as its
    // flanks are over the table's clearance, and from the view's side the
    // fingers would reach into the table. Another view cannot change that,
    // so none is asked for; the naive planner's hand is answered, its
    // measured tilt in the reason, at the height (over the table by the
    // margin or by the clearance alone) where the contact is less
    // slanted. Held to the window limit, the fallback answers fewer views.
    let lens = Shape::Profile(vec![
        (0.0, 0.015),
        (0.003, 0.018),
        (0.006, 0.0175),
        (0.010, 0.015),
        (0.014, 0.0115),
        (0.018, 0.007),
        (0.021, 0.002),
    ]);
    let config = PlannerConfig::default();
    let mut held_to_limit = config.clone();
    held_to_limit.approach.fallback_max_contact_tilt_rad =
        config.approach.max_contact_tilt_at_table_rad;
    let (mut views, mut held, mut answered_when_limited) = (0, 0, 0);
    for azimuth in (0..8).map(|k| f64::from(k) * 45.0) {
        for elevation in [30.0f64, 50.0, 70.0] {
            let view = tabletop_view(
                lens.clone(),
                0.0,
                0.6,
                elevation.to_radians(),
                azimuth.to_radians(),
                &camera(),
            );
            views += 1;
            let first = plan(&view.cloud, &view.world_from_sensor, &config);
            let at = format!("az {azimuth}°, {elevation}° above: {}", first.reason);
            let Outcome::Grasp { grasp, .. } = &first.outcome else {
                panic!("{at}");
            };
            assert_eq!(grasp.approach, "footprint", "{at}");
            assert!(first.reason.contains("contact tilt "), "{at}");
            held += usize::from(judge(&view.scene, grasp, &config.gripper).holds_at(0.5));
            let limited = within_two_views(&view, &held_to_limit);
            answered_when_limited += usize::from(matches!(limited.outcome, Outcome::Grasp { .. }));
        }
    }
    // All 24 held, and none answered when limited, when this was written.
    assert!(4 * held >= 3 * views, "{held} of {views} held");
    assert!(
        answered_when_limited < views / 2,
        "{answered_when_limited} of {views} answered when limited"
    );
}

/// The best grasp's score on `shape` seen from 45°, under `config`.
fn best_score(shape: &Shape, config: &PlannerConfig) -> f64 {
    let scene = Scene::tabletop_at(shape, [0.4, 0.0], 0.3);
    let pose = seen_from(Point3::new(0.4, 0.0, 0.02), 0.6, 45.0);
    let cloud = camera().render(&scene, &pose);
    let p = plan(&cloud, &pose, config);
    let Outcome::Grasp { grasp, .. } = &p.outcome else {
        panic!("{} ({})", p.outcome.name(), p.reason);
    };
    grasp.score
}

#[test]
fn the_lever_counts_in_the_ranking_by_the_objects_size() {
    let with_share = PlannerConfig::default();
    let mut in_full = with_share.clone();
    in_full.approach.lever_full_volume_m3 = 0.0;
    let mut none = with_share.clone();
    none.approach.lever_weight_rad_per_m = 0.0;
    // A small block (3 × 6 × 2.5 cm, 45 cm³): a tenth of the lever counts,
    // so its best score lies between no lever term and the full one.
    let small = Shape::Box {
        x: 0.03,
        y: 0.06,
        z: 0.025,
    };
    let (s_none, s_share, s_full) = (
        best_score(&small, &none),
        best_score(&small, &with_share),
        best_score(&small, &in_full),
    );
    assert!(
        s_none <= s_share && s_share < s_full,
        "none {s_none}, with the share {s_share}, in full {s_full}"
    );
    // A box of 1.3 L: the lever counts in full either way.
    let big = Shape::Box {
        x: 0.06,
        y: 0.12,
        z: 0.18,
    };
    assert_eq!(best_score(&big, &with_share), best_score(&big, &in_full));
}
