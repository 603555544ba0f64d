//! What the planner answers on the shared real clouds with the defaults,
//! the outcomes docs/planner.md ("Real clouds") and docs/results.md state:
//! the stereo mug seen from above, learn0, learn33 and krylon are grasped;
//! the milk carton (wider than the gripper wherever the hand fits) is a
//! next view. Each grasp's hand is on the object: its TCP within the
//! object's extent of the object's centroid.

mod common;

use graspd::cloud::read_cloud;
use graspd::planner::{plan, Outcome, PlannerConfig};
use nalgebra::{Isometry3, Point3};

/// The outcome, its reason, and the object's centroid and largest extent.
type Answer = (Outcome, String, Option<(Point3<f64>, f64)>);

fn outcome(name: &str) -> Option<Answer> {
    let path = common::data_file(&format!("clouds/{name}.pcd"))?;
    let cloud = read_cloud(&path).unwrap_or_else(|e| panic!("{e}"));
    let p = plan(&cloud, &Isometry3::identity(), &PlannerConfig::default());
    let object = p.object.as_ref().map(|o| {
        let c = o.centroid_m;
        let size = o.extent_m.iter().copied().fold(0.0, f64::max);
        (Point3::new(c[0], c[1], c[2]), size)
    });
    Some((p.outcome, p.reason, object))
}

fn assert_grasped(name: &str) {
    let Some((outcome, reason, object)) = outcome(name) else {
        return;
    };
    let Outcome::Grasp { grasp, .. } = outcome else {
        panic!("{name}: {} ({reason})", outcome.name());
    };
    let (centroid, size) = object.unwrap_or_else(|| panic!("{name}: a grasp names its object"));
    let tcp = Point3::from(grasp.position);
    assert!(
        (tcp - centroid).norm() <= size,
        "{name}: the hand at {tcp} is {:.3} m from the object's centroid {centroid} (extent {size:.3} m)",
        (tcp - centroid).norm()
    );
}

#[test]
fn the_stereo_mug_seen_from_above_is_grasped() {
    // Its stereo cloud has a veil of depth noise hovering beyond the rim;
    // joined to the mug as an overhang it made every window fail.
    assert_grasped("table_scene_mug_stereo_textured");
}

#[test]
fn learn0_learn33_and_krylon_are_grasped() {
    for name in ["learn0", "learn33", "krylon"] {
        assert_grasped(name);
    }
}

#[test]
fn the_milk_carton_wider_than_the_gripper_is_a_next_view() {
    let Some((outcome, reason, _)) = outcome("milk") else {
        return;
    };
    assert!(
        matches!(outcome, Outcome::NextView { .. }),
        "milk: {} ({reason})",
        outcome.name()
    );
}
