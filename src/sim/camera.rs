//! A pinhole depth camera (optical frame: x right, y down, z forward).

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::scene::Scene;
use crate::cloud::PointCloud;
use crate::planner::geom::SplitMix64;

/// Intrinsics and image size of a depth camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    pub width: usize,
    pub height: usize,
    /// Focal lengths [px].
    pub fx: f64,
    pub fy: f64,
    /// Principal point [px].
    pub cx: f64,
    pub cy: f64,
    /// Returns beyond this depth are dropped [m].
    pub max_depth_m: f64,
    /// Kinect-class sensor noise; `None` renders exact depth.
    pub noise: Option<Noise>,
}

/// A Kinect v1 / Xtion-class depth error model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    /// Seed of the per-row random generators.
    pub seed: u64,
    /// Axial Gaussian noise σ(z) = 0.0012 + 0.0019 (z − 0.4)² m (Nguyen, Izadi
    /// and Lovell 2012).
    pub axial: bool,
    /// Disparity quantisation: depth from disparity in steps of 1/8 px with a
    /// 0.075 m baseline at the camera's focal length.
    pub quantise_disparity: bool,
    /// Returns where the ray meets the surface more obliquely than this
    /// (angle to the normal) are dropped [rad].
    pub grazing_limit_rad: f64,
    /// The valid range: returns outside it are dropped [m].
    pub min_range_m: f64,
    pub max_range_m: f64,
    /// Multiplies the axial σ (1 for the published model).
    pub axial_scale: f64,
    /// Lateral error: each ray leaves from its pixel plus Gaussian jitter of
    /// this σ [px].
    pub lateral_px: f64,
    /// At a depth edge (a 4-neighbour more than 2 cm + 3 % of the depth
    /// away), the return is dropped with this probability, as in the IR
    /// shadow beside an object …
    pub edge_drop: f64,
    /// … or, if kept, becomes a "flying pixel" between the two surfaces with
    /// this probability.
    pub edge_fly: f64,
    /// Any return is dropped with this probability (speckle, absorption).
    pub dropout: f64,
}

/// Which error model a benchmark renders with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sensor {
    /// [`Noise::kinect`], the model the planner was developed on.
    Kinect,
    /// [`Noise::harsh`], a stress test it was not.
    Harsh,
}

impl Sensor {
    pub fn noise(self, seed: u64) -> Noise {
        match self {
            Self::Kinect => Noise::kinect(seed),
            Self::Harsh => Noise::harsh(seed),
        }
    }
}

impl Noise {
    /// All effects on, Kinect-class values (grazing beyond 80°, 0.5–3.5 m).
    pub fn kinect(seed: u64) -> Self {
        Self {
            seed,
            axial: true,
            quantise_disparity: true,
            grazing_limit_rad: 80f64.to_radians(),
            min_range_m: 0.5,
            max_range_m: 3.5,
            axial_scale: 1.0,
            lateral_px: 0.0,
            edge_drop: 0.0,
            edge_fly: 0.0,
            dropout: 0.0,
        }
    }

    /// Worse than the published model, and in ways the planner was not tuned
    /// on: twice the axial σ, 0.5 px lateral jitter, depth edges that lose
    /// half their returns and turn a fifth of the rest into flying pixels,
    /// and 1 % of returns missing anywhere.
    pub fn harsh(seed: u64) -> Self {
        Self {
            axial_scale: 2.0,
            lateral_px: 0.5,
            edge_drop: 0.5,
            edge_fly: 0.2,
            dropout: 0.01,
            ..Self::kinect(seed)
        }
    }
}

impl Camera {
    /// A Kinect v1 / Asus Xtion-class camera: 640×480, f = 525 px (≈ 63°×49°).
    pub fn kinect() -> Self {
        Self::kinect_scaled(1)
    }

    /// An Asus Xtion PRO Live: 640×480, f = 570 px (≈ 58° × 45°), returns to 10 m.
    pub fn xtion() -> Self {
        Self {
            fx: 570.3,
            fy: 570.3,
            ..Self::kinect()
        }
    }

    /// The same field of view at 1/`div` of the resolution.
    pub fn kinect_scaled(div: usize) -> Self {
        let div = div.max(1);
        let s = div as f64;
        Self {
            width: 640 / div,
            height: 480 / div,
            fx: 525.0 / s,
            fy: 525.0 / s,
            cx: (640.0 / s - 1.0) / 2.0,
            cy: (480.0 / s - 1.0) / 2.0,
            max_depth_m: 10.0,
            noise: None,
        }
    }

    /// Ray-casts `scene` from `world_from_sensor`; the cloud is organized and
    /// in the sensor frame, NaN where a ray hits nothing.
    pub fn render(&self, scene: &Scene, world_from_sensor: &Isometry3<f64>) -> PointCloud {
        let origin = Point3::from(world_from_sensor.translation.vector);
        let rot = world_from_sensor.rotation;
        let row = |v: usize, out: &mut [[f32; 3]]| {
            // Noise per row from its own seed: the image is the same for any thread count.
            let mut rng = self
                .noise
                .map(|n| SplitMix64::new(n.seed ^ (v as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)));
            for (u, px) in out.iter_mut().enumerate() {
                let (mut pu, mut pv) = (u as f64, v as f64);
                if let (Some(n), Some(r)) = (&self.noise, rng.as_mut()) {
                    if n.lateral_px > 0.0 {
                        pu += n.lateral_px * r.normal();
                        pv += n.lateral_px * r.normal();
                    }
                }
                let d_sensor =
                    Vector3::new((pu - self.cx) / self.fx, (pv - self.cy) / self.fy, 1.0);
                let d_world = rot * d_sensor;
                // With an unnormalised direction whose sensor z is 1, t is the depth.
                let depth = match (&self.noise, rng.as_mut()) {
                    (Some(n), Some(r)) => scene.cast_hit(&origin, &d_world).and_then(|hit| {
                        let cos = hit.normal.dot(&d_world).abs() / d_world.norm();
                        if cos < n.grazing_limit_rad.cos()
                            || hit.t < n.min_range_m
                            || hit.t > n.max_range_m
                            || (n.dropout > 0.0 && r.unit() < n.dropout)
                        {
                            return None;
                        }
                        let mut z = hit.t;
                        if n.axial {
                            z += n.axial_scale * (0.0012 + 0.0019 * (z - 0.4).powi(2)) * r.normal();
                        }
                        if n.quantise_disparity {
                            let bf = 0.075 * self.fx;
                            z = bf / ((bf / z * 8.0).round() / 8.0);
                        }
                        Some(z)
                    }),
                    _ => scene.cast(&origin, &d_world),
                };
                *px = match depth {
                    Some(z) if z <= self.max_depth_m && z > 0.0 => {
                        let q = d_sensor * z;
                        [q.x as f32, q.y as f32, q.z as f32]
                    }
                    _ => [f32::NAN; 3],
                };
            }
        };
        let mut points = vec![[f32::NAN; 3]; self.width * self.height];
        let threads = std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .min(self.height.max(1));
        let rows_per = self.height.div_ceil(threads.max(1)).max(1);
        std::thread::scope(|s| {
            for (k, band) in points.chunks_mut(rows_per * self.width.max(1)).enumerate() {
                let row = &row;
                s.spawn(move || {
                    for (i, out) in band.chunks_mut(self.width.max(1)).enumerate() {
                        row(k * rows_per + i, out);
                    }
                });
            }
        });
        if let Some(n) = self.noise.filter(|n| n.edge_drop > 0.0 || n.edge_fly > 0.0) {
            edge_effects(&mut points, self.width, &n);
        }
        PointCloud {
            points,
            width: self.width,
            height: self.height,
            cloud_from_sensor: Isometry3::identity(),
        }
    }
}

/// Drops the returns on both sides of a depth edge, and smears some of the
/// near side's back towards the far surface (see [`Noise::edge_drop`]),
/// deciding from the rendered image so that every edge pixel is seen with its
/// neighbours as they were before any was changed.
fn edge_effects(points: &mut [[f32; 3]], width: usize, n: &Noise) {
    if width == 0 {
        return;
    }
    let height = points.len() / width;
    let z: Vec<f32> = points.iter().map(|p| p[2]).collect();
    let mut rng = SplitMix64::new(n.seed ^ 0xED6E_ED6E);
    for v in 0..height {
        for u in 0..width {
            let i = v * width + u;
            let zi = z[i];
            if !zi.is_finite() {
                continue;
            }
            // The nearest return within two pixels each way: an edge is
            // often a one-pixel gap (the wall seen edge-on) between surfaces.
            let (u, v) = (u as isize, v as isize);
            let around: Vec<f32> = [(-1, 0), (1, 0), (0, -1), (0, 1)]
                .into_iter()
                .filter_map(|(du, dv)| {
                    (1..=2).find_map(|s| {
                        let (a, b) = (u + s * du, v + s * dv);
                        let inside =
                            a >= 0 && b >= 0 && (a as usize) < width && (b as usize) < height;
                        inside
                            .then(|| z[b as usize * width + a as usize])
                            .filter(|zj| zj.is_finite())
                    })
                })
                .collect();
            let jump = 0.02 + 0.03 * zi;
            let far = around.iter().copied().fold(zi, f32::max);
            let near = around.iter().copied().fold(zi, f32::min);
            if far - zi <= jump && zi - near <= jump {
                continue;
            }
            let (drop, fly, t) = (rng.unit(), rng.unit(), rng.unit() as f32);
            if drop < n.edge_drop {
                points[i] = [f32::NAN; 3];
            } else if fly < n.edge_fly && far - zi > jump {
                let s = (zi + t * (far - zi)) / zi;
                points[i] = points[i].map(|c| c * s);
            }
        }
    }
}

/// The camera pose at `eye` looking at `target`, image "up" towards `up`:
/// returns `world_from_sensor` in the optical convention (z forward, y down).
pub fn look_at(eye: &Point3<f64>, target: &Point3<f64>, up: &Vector3<f64>) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let mut x = z.cross(up);
    if x.norm() < 1e-9 {
        // Looking along `up`: any perpendicular will do.
        x = z.cross(&Vector3::x());
        if x.norm() < 1e-9 {
            x = z.cross(&Vector3::y());
        }
    }
    let x = x.normalize();
    let y = z.cross(&x);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scene::{Scene, Shape};

    #[test]
    fn depth_of_a_plane_is_exact_with_noise_off() {
        // Camera 0.5 m above the table looking straight down.
        let scene = Scene::table_only();
        let eye = Point3::new(0.0, 0.0, 0.5);
        let pose = look_at(&eye, &Point3::origin(), &Vector3::x());
        let cloud = Camera::kinect_scaled(4).render(&scene, &pose);
        let finite: Vec<_> = cloud.points.iter().filter(|p| p[2].is_finite()).collect();
        assert_eq!(finite.len(), cloud.points.len());
        for p in finite {
            assert!((p[2] - 0.5).abs() < 1e-6, "{p:?}");
        }
    }

    #[test]
    fn noise_is_seeded_bounded_and_drops_grazing_returns() {
        let scene = Scene::table_only();
        // Looking at the table at 85° from its normal: every return grazes.
        let eye = Point3::new(0.0, 0.0, 0.08);
        let grazing = look_at(&eye, &Point3::new(1.0, 0.0, 0.0), &Vector3::z());
        let cam = Camera {
            noise: Some(Noise::kinect(3)),
            ..Camera::kinect_scaled(8)
        };
        let c = cam.render(&scene, &grazing);
        let kept = c.points.iter().filter(|p| p[2].is_finite()).count();
        let exact = Camera::kinect_scaled(8)
            .render(&scene, &grazing)
            .points
            .iter()
            .filter(|p| p[2].is_finite())
            .count();
        assert!(
            kept < exact / 2,
            "grazing returns dropped: {kept} of {exact}"
        );
        // Face-on at 1 m: noisy but within a few σ, quantised, and reproducible.
        let pose = look_at(
            &Point3::new(0.0, 0.0, 1.0),
            &Point3::origin(),
            &Vector3::x(),
        );
        let a = cam.render(&scene, &pose);
        let b = cam.render(&scene, &pose);
        let bits = |c: &PointCloud| {
            c.points
                .iter()
                .flat_map(|p| p.map(f32::to_bits))
                .collect::<Vec<u32>>()
        };
        assert!(bits(&a) == bits(&b), "same seed, same image");
        let zs: Vec<f32> = a
            .points
            .iter()
            .map(|p| p[2])
            .filter(|z| z.is_finite())
            .collect();
        assert!(!zs.is_empty());
        assert!(
            zs.iter().all(|z| (z - 1.0).abs() < 0.03),
            "σ(1 m) ≈ 1.9 mm plus quantisation"
        );
        assert!(zs.iter().any(|z| (z - 1.0).abs() > 1e-4), "noise is on");
    }

    #[test]
    fn the_harsh_model_loses_and_smears_returns_at_depth_edges_only() {
        // A 5 cm cube seen from 0.6 m straight above.
        let scene = Scene::tabletop(
            Shape::Box {
                x: 0.05,
                y: 0.05,
                z: 0.05,
            },
            0.0,
        );
        let pose = look_at(
            &Point3::new(0.0, 0.0, 0.6),
            &Point3::origin(),
            &Vector3::x(),
        );
        let render = |noise: Noise| {
            Camera {
                noise: Some(Noise {
                    min_range_m: 0.3,
                    ..noise
                }),
                ..Camera::kinect_scaled(2)
            }
            .render(&scene, &pose)
        };
        let (plain, harsh) = (render(Noise::kinect(7)), render(Noise::harsh(7)));
        let depth = |c: &PointCloud, u: usize, v: usize| c.points[v * c.width + u][2];
        // Columns 2.5–3.5 cm off centre straddle the cube's edge at 2.5 cm:
        // the middle row, from the cube's top (0.55 m) to the table (0.6 m).
        let (w, h) = (plain.width, plain.height);
        let per_m = 262.5 / 0.55;
        let v = h / 2;
        let edge: Vec<usize> =
            ((w / 2 + (0.020 * per_m) as usize)..(w / 2 + (0.035 * per_m) as usize)).collect();
        let finite = |c: &PointCloud, cols: &[usize]| {
            cols.iter().filter(|&&u| depth(c, u, v).is_finite()).count()
        };
        assert_eq!(
            finite(&plain, &edge),
            edge.len(),
            "the plain model keeps every edge return"
        );
        // Over all rows, half the edge pixels are dropped on average.
        let count = |c: &PointCloud, pred: &dyn Fn(f32) -> bool| {
            // The rows across the cube's middle (it spans ±13 rows).
            (h / 2 - 10..h / 2 + 10)
                .flat_map(|v| edge.iter().map(move |&u| (u, v)))
                .filter(|&(u, v)| pred(depth(c, u, v)))
                .count()
        };
        let lost = count(&harsh, &|z| z.is_nan());
        let flying = count(&harsh, &|z| z > 0.56 && z < 0.59);
        let plain_flying = count(&plain, &|z| z > 0.56 && z < 0.59);
        // Each row has two pixels at the edge (the cube's and the table's):
        // half of them lost is ten times the 1 % dropout over the band.
        let band = edge.len() * 20;
        assert!(
            lost >= band / 10 && flying > 0,
            "lost {lost} of {band}, flying {flying}"
        );
        assert_eq!(
            plain_flying, 0,
            "no return between the surfaces without edge effects"
        );
        // Far from any edge (the cube's centre, open table) only the 1 %
        // dropout and the noise act.
        let centre: Vec<usize> = (w / 2 - 5..w / 2 + 5).collect();
        let kept = (h / 2 - 5..h / 2 + 5)
            .flat_map(|v| centre.iter().map(move |&u| (u, v)))
            .filter(|&(u, v)| depth(&harsh, u, v).is_finite())
            .count();
        assert!(kept >= 90, "{kept} of 100 kept away from edges");
    }

    #[test]
    fn look_at_is_a_right_handed_optical_frame() {
        let pose = look_at(
            &Point3::new(-1.0, 0.0, 0.5),
            &Point3::new(0.0, 0.0, 0.5),
            &Vector3::z(),
        );
        let r = pose.rotation.to_rotation_matrix();
        assert!((r.matrix().column(2) - Vector3::x()).norm() < 1e-12);
        assert!((r.matrix().column(1) + Vector3::z()).norm() < 1e-12);
        assert!((r.matrix().determinant() - 1.0).abs() < 1e-12);
    }
}
