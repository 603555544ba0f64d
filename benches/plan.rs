//! Planner benchmarks: `plan()` as a whole and each stage, on real clouds
//! (the PCL mug, OSD learn0) and synthetic VGA scenes (a bottle on a table;
//! a block on a table in a room's corner, walls and floor in view). Fixed, seeded inputs;
//! single-threaded. Run: `cargo bench --bench plan`.

use divan::{black_box, Bencher};
use graspd::cloud::{read_cloud, PointCloud};
use graspd::planner::{
    self, balance, contour, isolate, next_view, object_frame, zone, PlannerConfig,
};
use graspd::sim::{tabletop_view, Camera, Shape};
use nalgebra::{Isometry3, Point3, Vector3};

// The tests' data helpers: where the shared data lives, and the rule that a
// missing file is a note here and a failure in CI (`GRASPD_REQUIRE_DATA=1`).
#[path = "../tests/common/mod.rs"]
mod common;

fn main() {
    divan::main();
}

const INPUTS: &[&str] = &["mug", "learn0", "synthetic_bottle", "room_corner"];

/// The input cloud and its `world_from_sensor`. Real clouds fall back to the
/// synthetic scene when the shared data is absent ([`common::data_file`] says
/// so, and fails in CI), so the bench always builds and runs.
fn input(name: &str) -> (PointCloud, Isometry3<f64>) {
    let file = match name {
        "mug" => Some("clouds/table_scene_mug_stereo_textured.pcd"),
        "learn0" => Some("clouds/learn0.pcd"),
        _ => None,
    };
    if name == "room_corner" {
        // 25° above the table, looking past the block along a wall: 110 000
        // points over the table (`isolate.wall_points`).
        let v = common::block_in_a_rooms_corner(25.0, 150.0);
        return (v.cloud, v.world_from_sensor);
    }
    if let Some(path) = file.and_then(common::data_file) {
        let cloud = read_cloud(&path)
            .unwrap_or_else(|e| panic!("bench input {name:?}: {}: {e}", path.display()));
        let pose = cloud.cloud_from_sensor;
        return (cloud, pose);
    }
    let v = tabletop_view(
        Shape::builtin("bottle").unwrap(),
        0.3,
        0.7,
        0.5,
        0.0,
        &Camera::kinect(),
    );
    (v.cloud, v.world_from_sensor)
}

/// Everything up to the object frame, for the later stages' benches.
struct Staged {
    object: Vec<Point3<f64>>,
    frame: object_frame::ObjectFrame,
    sensor: Isometry3<f64>,
    contour: contour::Contour,
    zone: zone::Zone,
}

fn staged(name: &str, config: &PlannerConfig) -> Staged {
    let (cloud, world_from_sensor) = input(name);
    let axis = isolate::table_axis(&cloud, &world_from_sensor, config);
    let iso =
        isolate::isolate(&cloud, config, axis.as_ref()).expect("benchmark clouds have an object");
    let world_from_cloud = world_from_sensor * cloud.cloud_from_sensor.inverse();
    let world: Vec<Point3<f64>> = iso.object.iter().map(|p| world_from_cloud * p).collect();
    let up = iso.table.map_or(Vector3::z(), |t| {
        (world_from_cloud.rotation * t.plane.normal).into_inner()
    });
    let sensor_at = Point3::from(world_from_sensor.translation.vector);
    let frame = object_frame::object_frame(&world, &sensor_at, &up).unwrap();
    let inv = frame.world_from_object.inverse();
    let object: Vec<Point3<f64>> = world.iter().map(|p| inv * p).collect();
    let contour = contour::contour(&object, config.search.row_step_m).unwrap();
    let g = &config.gripper;
    let zone = zone::graspable_zone(
        &contour,
        config.search.min_width_m,
        g.max_opening_m - 2.0 * g.clearance_m,
    );
    Staged {
        object,
        frame,
        sensor: world_from_sensor,
        contour,
        zone,
    }
}

#[divan::bench(args = INPUTS)]
fn plan_total(bencher: Bencher, name: &str) {
    let (cloud, pose) = input(name);
    let config = PlannerConfig::default();
    bencher.bench(|| planner::plan(black_box(&cloud), &pose, &config));
}

/// The whole plan with the paper's single frame, beside `plan_total`
/// (the default: the approach search over every frame).
#[divan::bench(args = INPUTS)]
fn plan_total_paper(bencher: Bencher, name: &str) {
    let (cloud, pose) = input(name);
    let config = PlannerConfig::paper();
    bencher.bench(|| planner::plan(black_box(&cloud), &pose, &config));
}

#[divan::bench(args = INPUTS)]
fn a_isolate(bencher: Bencher, name: &str) {
    let (cloud, pose) = input(name);
    let config = PlannerConfig::default();
    let axis = isolate::table_axis(&cloud, &pose, &config);
    bencher.bench(|| {
        isolate::isolate(black_box(&cloud), &config, axis.as_ref()).map(|i| i.object.len())
    });
}

/// The cloud-frame points that stand above the table, as stage A sees them.
fn above_table(name: &str, config: &PlannerConfig) -> (Vec<Point3<f64>>, Vec<Point3<f64>>) {
    let (cloud, pose) = input(name);
    let axis = isolate::table_axis(&cloud, &pose, config);
    let iso = isolate::isolate(&cloud, config, axis.as_ref()).unwrap();
    let plane = iso.table.expect("benchmark scenes have a table").plane;
    let valid: Vec<Point3<f64>> = cloud
        .points
        .iter()
        .filter(|p| graspd::cloud::is_finite(p))
        .map(|p| Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .collect();
    let above = valid
        .iter()
        .filter(|p| {
            let d = plane.distance(p);
            d > config.isolate.ransac_threshold_m && d < config.isolate.max_object_height_m
        })
        .copied()
        .collect();
    (valid, above)
}

#[divan::bench(args = INPUTS)]
fn a1_ransac_table(bencher: Bencher, name: &str) {
    let config = PlannerConfig::default();
    let (valid, _) = above_table(name, &config);
    let sample: Vec<Point3<f64>> = valid
        .iter()
        .step_by((valid.len() / 2000).max(1))
        .copied()
        .collect();
    let c = &config.isolate;
    // Kept level where the planner keeps it (a pose of the caller's).
    let (cloud, pose) = input(name);
    let axis = isolate::table_axis(&cloud, &pose, &config);
    bencher.bench(|| {
        let mut rng = graspd::planner::geom::SplitMix64::new(c.ransac_seed);
        graspd::planner::geom::ransac_plane(
            black_box(&sample),
            c.ransac_threshold_m,
            c.ransac_iterations,
            usize::MAX,
            axis.as_ref(),
            &mut rng,
        )
    });
}

#[divan::bench(args = INPUTS)]
fn a2_voxel_grid(bencher: Bencher, name: &str) {
    let config = PlannerConfig::default();
    let (_, above) = above_table(name, &config);
    bencher.bench(|| isolate::voxel_grid(black_box(&above), config.isolate.voxel_size_m));
}

#[divan::bench(args = INPUTS)]
fn a3_clusters(bencher: Bencher, name: &str) {
    let config = PlannerConfig::default();
    let (_, above) = above_table(name, &config);
    let voxels = isolate::voxel_grid(&above, config.isolate.voxel_size_m);
    bencher.bench(|| {
        isolate::euclidean_clusters(black_box(&voxels), config.isolate.cluster_tolerance_m)
    });
}

#[divan::bench(args = INPUTS)]
fn c_object_frame(bencher: Bencher, name: &str) {
    let config = PlannerConfig::default();
    let s = staged(name, &config);
    let world: Vec<Point3<f64>> = s
        .object
        .iter()
        .map(|p| s.frame.world_from_object * p)
        .collect();
    let sensor = Point3::from(s.sensor.translation.vector);
    bencher.bench(|| object_frame::object_frame(black_box(&world), &sensor, &Vector3::z()));
}

#[divan::bench(args = INPUTS)]
fn d_contour(bencher: Bencher, name: &str) {
    let config = PlannerConfig::default();
    let s = staged(name, &config);
    bencher.bench(|| contour::contour(black_box(&s.object), config.search.row_step_m));
}

#[divan::bench(args = INPUTS)]
fn e_zone(bencher: Bencher, name: &str) {
    let config = PlannerConfig::default();
    let s = staged(name, &config);
    bencher.bench(|| zone::graspable_zone(black_box(&s.contour), 0.005, 0.09));
}

#[divan::bench(args = INPUTS)]
fn f_windows(bencher: Bencher, name: &str) {
    let config = PlannerConfig::default();
    let s = staged(name, &config);
    bencher.bench(|| balance::windows(black_box(&s.contour), &s.zone, &config));
}

#[divan::bench(args = INPUTS)]
fn g_xoz(bencher: Bencher, name: &str) {
    let config = PlannerConfig::default();
    let s = staged(name, &config);
    let w = balance::windows(&s.contour, &s.zone, &config);
    bencher.bench(|| {
        w.iter()
            .take(6)
            .filter_map(|w| {
                balance::xoz(
                    w,
                    &s.contour,
                    black_box(&s.object),
                    config.search.boundary_band_m,
                    config.search.xoz_common_band,
                )
            })
            .count()
    });
}

#[divan::bench(args = INPUTS)]
fn h_next_view(bencher: Bencher, name: &str) {
    let config = PlannerConfig::default();
    let s = staged(name, &config);
    bencher.bench(|| next_view::next_view(black_box(&s.object), &s.frame, &s.sensor, &config));
}
