//! Shared test helpers: where the real data lives; a test PKI; a scene in
//! a room's corner.
#![allow(dead_code)]

pub mod pki;

use std::path::PathBuf;

/// `$GRASPD_DATA`, else `../shared/data` beside the repository.
pub fn data_dir() -> PathBuf {
    match std::env::var_os("GRASPD_DATA") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"),
    }
}

/// The path of a shared data file, or `None` (with a note) when the data is
/// absent. With `GRASPD_REQUIRE_DATA=1` (CI) a missing file fails the test.
pub fn data_file(rel: &str) -> Option<PathBuf> {
    let p = data_dir().join(rel);
    if p.exists() {
        return Some(p);
    }
    if std::env::var("GRASPD_REQUIRE_DATA").as_deref() == Ok("1") {
        panic!(
            "GRASPD_REQUIRE_DATA=1 but {} is missing (set GRASPD_DATA)",
            p.display()
        );
    }
    eprintln!("skipping: {} not found (set GRASPD_DATA)", p.display());
    None
}

/// Every cloud in `clouds/`, with the same rule as [`data_file`].
pub fn all_clouds() -> Vec<PathBuf> {
    let Some(dir) = data_file("clouds") else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("clouds/ is readable")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "pcd" || e == "ply"))
        .collect();
    v.sort();
    v
}

/// A 3 × 5 × 4 cm block on the 0.6 m table of `sim-bench --room`, at
/// (0.45, 0.1), seen from 0.75 m at `elevation_deg` and `azimuth_deg`
/// (from the block, about z, from +x): the walls and the floor in view.
pub fn block_in_a_rooms_corner(elevation_deg: f64, azimuth_deg: f64) -> graspd::sim::View {
    use graspd::sim::{families::camera_pose, Camera, Room, Scene, Shape};
    let room = Room::default();
    let block = Shape::Box {
        x: 0.03,
        y: 0.05,
        z: 0.04,
    };
    let scene = Scene::tabletop_at(&block, [0.45, 0.1], 0.3).on_room_table(&room);
    let world_from_sensor = camera_pose(
        &nalgebra::Point3::new(0.45, 0.1, 0.02),
        0.75,
        elevation_deg.to_radians(),
        azimuth_deg.to_radians(),
    );
    let seen = room.seen_from(
        &scene,
        &nalgebra::Point3::from(world_from_sensor.translation.vector),
    );
    graspd::sim::View {
        cloud: Camera::kinect().render(&seen, &world_from_sensor),
        scene,
        world_from_sensor,
    }
}
