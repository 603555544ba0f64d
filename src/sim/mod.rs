//! Synthetic scenes for tests, benchmarks and the no-files demo: primitive
//! objects standing on a table (world frame, z up, table top at z = 0) seen by
//! a pinhole depth camera, by analytic ray casting.
//!
//! Built-in objects (dimensions in metres, chosen to resemble the paper's
//! test objects): see [`Shape::builtin`].

pub mod bench;
mod camera;
pub mod dynamics;
pub mod episode;
pub mod families;
pub mod judge;
pub mod mesh;
pub mod oracle;
mod scene;

pub use camera::{look_at, Camera, Noise, Sensor};
pub use scene::{Hit, Primitive, Room, Scene, Shape};

use nalgebra::{Isometry3, Point3, Vector3};

use crate::cloud::PointCloud;

/// One rendered view: the scene, where the camera was, and what it saw.
#[derive(Debug, Clone)]
pub struct View {
    pub scene: Scene,
    pub world_from_sensor: Isometry3<f64>,
    /// Organized cloud in the sensor (optical) frame.
    pub cloud: PointCloud,
}

/// The embedded default: `shape` standing at the world origin on a table,
/// seen from `distance_m` away at `elevation_rad` above the table, from
/// azimuth `azimuth_rad` (0 = from −x), with the object turned by `yaw_rad`.
pub fn tabletop_view(
    shape: Shape,
    yaw_rad: f64,
    distance_m: f64,
    elevation_rad: f64,
    azimuth_rad: f64,
    camera: &Camera,
) -> View {
    let scene = Scene::tabletop(shape, yaw_rad);
    let target = Point3::new(0.0, 0.0, scene.objects_height() * 0.5);
    let dir = Vector3::new(
        -azimuth_rad.cos() * elevation_rad.cos(),
        -azimuth_rad.sin() * elevation_rad.cos(),
        elevation_rad.sin(),
    );
    let eye = target + dir * distance_m;
    let world_from_sensor = look_at(&eye, &target, &Vector3::z());
    let cloud = camera.render(&scene, &world_from_sensor);
    View {
        scene,
        world_from_sensor,
        cloud,
    }
}
