//! Simulator benchmarks: a VGA render of a 16k-triangle YCB mesh on the
//! table (a built-in bottle when the shared data is absent), IK, the judge.
//! Run: `cargo bench --bench sim`.

use divan::{black_box, Bencher};
use graspd::robot::{IkOptions, RobotProfile};
use graspd::sim::episode::first_view;
use graspd::sim::{Camera, Scene, Shape};
use nalgebra::Point3;

// The tests' data helpers (a missing file is a note here, a failure in CI).
#[path = "../tests/common/mod.rs"]
mod common;

fn main() {
    divan::main();
}

fn scene() -> Scene {
    // Without the shared data the built-in bottle stands in.
    let shape = match common::data_file("objects/ycb/021_bleach_cleanser.obj") {
        Some(path) => {
            Shape::load(path.to_str().unwrap_or("")).unwrap_or_else(|e| panic!("bench scene: {e}"))
        }
        None => Shape::builtin("bottle").unwrap(),
    };
    Scene::tabletop_at(&shape, [0.5, 0.0], 0.4)
}

#[divan::bench(sample_count = 30)]
fn render_vga_mesh(bencher: Bencher) {
    let s = scene();
    let pose = first_view(&Point3::new(0.5, 0.0, 0.12), 0.6, 0.8, 0.5);
    let cam = Camera::xtion();
    bencher.bench(|| cam.render(black_box(&s), &pose).points.len());
}

#[divan::bench]
fn ik_ur5(bencher: Bencher) {
    let robot = RobotProfile::builtin_ur5();
    let chain = robot.chain.unwrap();
    let q = [0.3, -1.4, 1.6, -1.7, -1.5, 0.2];
    let target = chain.forward(&q);
    let start = [0.0, -1.9, 1.9, -1.57, -1.57, 0.0];
    bencher.bench(|| {
        chain
            .inverse(black_box(&target), &start, &IkOptions::default())
            .map(|q| q[0])
    });
}

/// Unreachable poses: 1.28 m from the shoulder, outside the chain's reach
/// bound (refused before any iteration), and 1.0 m, inside the bound but
/// beyond the arm (every start runs until it stalls).
#[divan::bench(args = [1.2, 0.95])]
fn ik_ur5_unreachable(bencher: Bencher, x: f64) {
    let robot = RobotProfile::builtin_ur5();
    let chain = robot.chain.unwrap();
    let target = nalgebra::Isometry3::translation(x, 0.3, 0.4);
    let start = [0.0, -1.9, 1.9, -1.57, -1.57, 0.0];
    bencher.bench(|| {
        chain
            .inverse(black_box(&target), &start, &IkOptions::default())
            .is_err()
    });
}
