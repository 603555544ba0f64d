//! Stage C — the object frame (paper §II.C, eq. 1), from world-frame points.
//!
//! Origin at the centroid; Y along the principal axis (PCA), signed so that it
//! points up (against gravity: the table normal, else world +z); Z the part of
//! the object→sensor direction orthogonal to Y, so Z faces the sensor;
//! X = Y × Z. The frame is right-handed by construction (X × Y = Z).
//!
//! Degenerate view: when the sensor looks (nearly) along the principal axis,
//! the object→sensor direction has no usable part orthogonal to Y. Y is then
//! the *second* principal axis, which is orthogonal to the first and so to
//! the view; the contour is drawn in the plane that the sensor actually sees.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::geom::principal;

/// Smallest sine of the angle between the view direction and Y that is still
/// used as is (≈ 8°).
const MIN_VIEW_SINE: f64 = 0.14;

/// The object frame and how it was found.
#[derive(Debug, Clone)]
pub struct ObjectFrame {
    /// Maps object-frame points into the world frame.
    pub world_from_object: Isometry3<f64>,
    /// True when the view ran along the principal axis and the second
    /// principal axis was used as Y.
    pub used_second_axis: bool,
    /// Standard deviations along the principal axes [m], largest first.
    pub spread_m: [f64; 3],
}

impl ObjectFrame {
    pub fn x(&self) -> Vector3<f64> {
        self.world_from_object.rotation * Vector3::x()
    }
    pub fn y(&self) -> Vector3<f64> {
        self.world_from_object.rotation * Vector3::y()
    }
    pub fn z(&self) -> Vector3<f64> {
        self.world_from_object.rotation * Vector3::z()
    }
}

/// Signs `v` so that it points along `up`; when `v ⟂ up`, so that its first
/// non-negligible component is positive. Deterministic for any input.
pub(crate) fn sign_rule(v: Vector3<f64>, up: &Vector3<f64>) -> Vector3<f64> {
    let d = v.dot(up);
    if d.abs() > 1e-6 {
        return if d > 0.0 { v } else { -v };
    }
    let first = v.iter().copied().find(|c| c.abs() > 1e-6).unwrap_or(1.0);
    if first > 0.0 {
        v
    } else {
        -v
    }
}

/// Builds the object frame of `points` (world frame) seen from `sensor`
/// (world frame); `up` is the world's up direction (unit). `None` for fewer
/// than three points or a sensor at the centroid.
pub fn object_frame(
    points: &[Point3<f64>],
    sensor: &Point3<f64>,
    up: &Vector3<f64>,
) -> Option<ObjectFrame> {
    let pc = principal(points)?;
    let view = sensor - pc.centroid;
    let view_norm = view.norm();
    if view_norm < 1e-9 {
        return None;
    }
    let view = view / view_norm;
    let mut used_second_axis = false;
    let mut y = sign_rule(pc.axes[0], up);
    let mut z = view - y * view.dot(&y);
    if z.norm() < MIN_VIEW_SINE {
        used_second_axis = true;
        y = sign_rule(pc.axes[1], up);
        z = view - y * view.dot(&y);
        if z.norm() < 1e-9 {
            return None;
        }
    }
    let z = z.normalize();
    let x = y.cross(&z);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Some(ObjectFrame {
        world_from_object: Isometry3::from_parts(
            Translation3::from(pc.centroid.coords),
            UnitQuaternion::from_rotation_matrix(&rotation),
        ),
        used_second_axis,
        spread_m: pc.variances.map(f64::sqrt),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::geom::SplitMix64;

    fn rod(axis: Vector3<f64>, n: usize) -> Vec<Point3<f64>> {
        let mut rng = SplitMix64::new(3);
        (0..n)
            .map(|_| {
                let t = rng.unit() - 0.5;
                Point3::from(
                    axis * t * 0.2 + Vector3::new(rng.unit(), rng.unit(), rng.unit()) * 0.01,
                )
            })
            .collect()
    }

    #[test]
    fn right_handed_y_up_z_towards_sensor() {
        let pts = rod(Vector3::z(), 500);
        let sensor = Point3::new(-0.7, 0.2, 0.4);
        let f = object_frame(&pts, &sensor, &Vector3::z()).unwrap();
        let (x, y, z) = (f.x(), f.y(), f.z());
        assert!((x.cross(&y) - z).norm() < 1e-9, "right-handed");
        assert!(
            y.z > 0.99,
            "Y along the upright principal axis, pointing up: {y}"
        );
        let to_sensor = sensor - f.world_from_object.translation.vector;
        assert!(z.dot(&to_sensor.coords) > 0.0, "Z faces the sensor");
        assert!(z.dot(&y).abs() < 1e-9);
        assert!(!f.used_second_axis);
    }

    #[test]
    fn sign_rule_is_fixed_for_a_flipped_axis() {
        let pts = rod(Vector3::new(1.0, 1.0, 1.0).normalize(), 500);
        let flipped: Vec<_> = pts.iter().map(|p| Point3::from(-p.coords)).collect();
        let s = Point3::new(1.0, -1.0, 0.0);
        let a = object_frame(&pts, &s, &Vector3::z()).unwrap();
        let b = object_frame(&flipped, &s, &Vector3::z()).unwrap();
        assert!(a.y().z > 0.0 && b.y().z > 0.0);
    }

    #[test]
    fn view_along_the_principal_axis_falls_back_to_the_second_axis() {
        // A flat bar, long in z, wide in x; the sensor looks straight down z.
        let mut rng = SplitMix64::new(5);
        let pts: Vec<Point3<f64>> = (0..800)
            .map(|_| {
                Point3::new(
                    0.06 * (rng.unit() - 0.5),
                    0.01 * rng.unit(),
                    0.2 * rng.unit(),
                )
            })
            .collect();
        let f = object_frame(&pts, &Point3::new(0.0, 0.0, 1.0), &Vector3::z()).unwrap();
        assert!(f.used_second_axis);
        assert!(f.y().x.abs() > 0.99, "Y is the second axis: {}", f.y());
        assert!(f.z().z > 0.99, "Z still faces the sensor: {}", f.z());
        assert!((f.x().cross(&f.y()) - f.z()).norm() < 1e-9);
    }
}
