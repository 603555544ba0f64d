//! Beyond the paper: the approach frames stages D–G are searched in.
//!
//! The paper builds one object frame, Z from the object towards the sensor,
//! so the hand always comes along the line of sight. Seen from 30–70° above
//! the table, that drives the fingers into the table for anything lower than
//! the finger depth. Every frame here has the same origin (the centroid) and
//! the same meaning — the hand approaches along −Z, closes along X, and its
//! pads span Y — so stages D–G run unchanged on the same points:
//!
//! - `view`: the paper's frame (stage C);
//! - `top_down`: Z = the table normal, Y the footprint's principal axis;
//! - `tilted k/(n+1)`: Z turned from the vertical towards the sensor;
//! - `side`: Z horizontal, from the sensor's azimuth and spread over ±90°;
//!
//! `view` and `top_down` also turned a quarter turn about Z (`…_turned`:
//! closing across the other axis) when `approach.both_axes` is on. Tilted
//! and side frames close level (X ⟂ the table normal): turned, they would
//! squeeze a standing object's top against the table.

use nalgebra::{Isometry3, Matrix2, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion};
use nalgebra::{SymmetricEigen, Unit, Vector2, Vector3};

use super::config::ApproachConfig;
use super::object_frame::ObjectFrame;

/// One approach frame to search.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// `view`, `top_down`, `tilted_30`, `side_+45`, with `_turned` for the
    /// quarter-turned variant.
    pub name: String,
    pub frame: ObjectFrame,
    /// The paper's own frame (no reach band: the paper's contour).
    pub is_view: bool,
}

/// A unit vector orthogonal to unit `z`.
fn any_orthogonal(z: &Vector3<f64>) -> Vector3<f64> {
    let helper = if z.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    z.cross(&helper).normalize()
}

/// The frame with approach −`z` whose Y is the principal axis of `points`
/// projected on the plane ⟂ `z`, signed up (or deterministically).
fn frame_along(
    points: &[Point3<f64>],
    centroid: &Point3<f64>,
    z: Vector3<f64>,
    up: &Vector3<f64>,
    spread_m: [f64; 3],
) -> ObjectFrame {
    let z = z.normalize();
    let e1 = any_orthogonal(&z);
    let e2 = z.cross(&e1);
    let mut c = Matrix2::zeros();
    for p in points {
        let d = p - centroid;
        let q = Vector2::new(d.dot(&e1), d.dot(&e2));
        c += q * q.transpose();
    }
    let eig = SymmetricEigen::new(c);
    let k = if eig.eigenvalues[0] >= eig.eigenvalues[1] {
        0
    } else {
        1
    };
    let a = eig.eigenvectors.column(k);
    let mut y = (e1 * a[0] + e2 * a[1]).normalize();
    let d = y.dot(up);
    let flip = if d.abs() > 1e-6 {
        d < 0.0
    } else {
        y.iter().copied().find(|c| c.abs() > 1e-6).unwrap_or(1.0) < 0.0
    };
    if flip {
        y = -y;
    }
    with_axes(centroid, y.cross(&z), y, z, spread_m)
}

fn with_axes(
    centroid: &Point3<f64>,
    x: Vector3<f64>,
    y: Vector3<f64>,
    z: Vector3<f64>,
    spread_m: [f64; 3],
) -> ObjectFrame {
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    ObjectFrame {
        world_from_object: Isometry3::from_parts(
            Translation3::from(centroid.coords),
            UnitQuaternion::from_rotation_matrix(&rotation),
        ),
        used_second_axis: false,
        spread_m,
    }
}

/// The frame with approach −`z` that closes level (X ⟂ up): Y is the
/// uphill direction in the plane ⟂ `z`. Walls of things standing on a
/// table are near vertical, so a level closing axis meets them square; a
/// tilted one meets them at the tilt and needs that much more friction.
fn level_frame(
    centroid: &Point3<f64>,
    z: Vector3<f64>,
    up: &Vector3<f64>,
    spread_m: [f64; 3],
) -> ObjectFrame {
    let z = z.normalize();
    let y = (up - z * up.dot(&z))
        .try_normalize(1e-9)
        .unwrap_or_else(|| any_orthogonal(&z));
    with_axes(centroid, y.cross(&z), y, z, spread_m)
}

/// The same frame a quarter turn about its Z: Y ← X, X ← −Y.
fn turned(frame: &ObjectFrame) -> ObjectFrame {
    let c = Point3::from(frame.world_from_object.translation.vector);
    with_axes(&c, -frame.y(), frame.x(), frame.z(), frame.spread_m)
}

/// The frames to search for `points` (world frame) seen from `sensor`, the
/// paper's `view` frame first.
pub fn candidates(
    view: &ObjectFrame,
    points: &[Point3<f64>],
    sensor: &Point3<f64>,
    up: &Vector3<f64>,
    config: &ApproachConfig,
) -> Vec<Candidate> {
    let centroid = Point3::from(view.world_from_object.translation.vector);
    let spread = view.spread_m;
    let mut out: Vec<Candidate> = Vec::new();
    let mut push = |name: String, frame: ObjectFrame, is_view: bool, twin: bool| {
        let twin = (twin && config.both_axes).then(|| turned(&frame));
        out.push(Candidate {
            name: name.clone(),
            frame,
            is_view,
        });
        if let Some(frame) = twin {
            out.push(Candidate {
                name: format!("{name}_turned"),
                frame,
                is_view,
            });
        }
    };
    if config.view {
        push("view".into(), view.clone(), true, true);
    }
    let up = Unit::new_normalize(*up);
    if config.top_down {
        push(
            "top_down".into(),
            frame_along(points, &centroid, *up, &up, spread),
            false,
            true,
        );
    }
    // The horizontal direction towards the sensor (any, if straight above).
    let to_sensor = sensor - centroid;
    let horizontal = to_sensor - up.as_ref() * to_sensor.dot(&up);
    let toward = if horizontal.norm() > 1e-6 {
        horizontal.normalize()
    } else {
        any_orthogonal(&up)
    };
    let ray = if to_sensor.norm() > 1e-9 {
        to_sensor.normalize()
    } else {
        *up
    };
    // The view ray's elevation above the table.
    let elevation = ray.dot(&up).clamp(-1.0, 1.0).asin();
    for k in 1..=config.tilted {
        // From vertical (π/2) towards the view ray's elevation, evenly.
        let t = k as f64 / (config.tilted + 1) as f64;
        let el = std::f64::consts::FRAC_PI_2 + t * (elevation.max(0.0) - std::f64::consts::FRAC_PI_2);
        let z = toward * el.cos() + up.as_ref() * el.sin();
        push(
            format!("tilted_{:.0}", el.to_degrees()),
            level_frame(&centroid, z, &up, spread),
            false,
            false,
        );
    }
    for k in 0..config.side {
        // 0, then ±90°·j/⌈(n−1)/2⌉ alternately.
        let half = config.side.saturating_sub(1).div_ceil(2).max(1);
        let j = k.div_ceil(2);
        let sign = if k % 2 == 1 { 1.0 } else { -1.0 };
        let az = if k == 0 {
            0.0
        } else {
            sign * std::f64::consts::FRAC_PI_2 * j as f64 / half as f64
        };
        let z = UnitQuaternion::from_axis_angle(&up, az) * toward;
        push(
            format!("side_{:+.0}", az.to_degrees()),
            level_frame(&centroid, z, &up, spread),
            false,
            false,
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::object_frame::object_frame;

    fn block() -> Vec<Point3<f64>> {
        // A 6 × 2 × 2 cm block along world x, on z = 0.
        let mut v = Vec::new();
        for i in 0..30 {
            for j in 0..10 {
                for k in 0..10 {
                    v.push(Point3::new(
                        0.5 + i as f64 * 0.002,
                        j as f64 * 0.002,
                        k as f64 * 0.002,
                    ));
                }
            }
        }
        v
    }

    #[test]
    fn every_frame_is_right_handed_with_its_approach_from_above_or_the_side() {
        let pts = block();
        let sensor = Point3::new(0.0, 0.3, 0.5);
        let up = Vector3::z();
        let view = object_frame(&pts, &sensor, &up).unwrap();
        let c = candidates(&view, &pts, &sensor, &up, &ApproachConfig::default());
        // view and top-down with their turned twins, 2 tilted, 3 sides.
        assert_eq!(c.len(), 9);
        assert_eq!(c[0].name, "view");
        assert!(c[0].is_view);
        for cand in &c {
            let f = &cand.frame;
            assert!((f.x().cross(&f.y()) - f.z()).norm() < 1e-9, "{}", cand.name);
            assert!(f.z().dot(&up) > -1e-9, "{} approaches from below", cand.name);
        }
        let top = c.iter().find(|c| c.name == "top_down").unwrap();
        assert!((top.frame.z() - up).norm() < 1e-9);
        // Y along the block's long axis (world x), X across it.
        assert!(top.frame.y().x.abs() > 0.99, "{:?}", top.frame.y());
        let turned = c.iter().find(|c| c.name == "top_down_turned").unwrap();
        assert!(turned.frame.x().x.abs() > 0.99);
        // Tilted and side frames close level.
        for cand in c.iter().filter(|c| c.name.starts_with("tilted") || c.name.starts_with("side")) {
            assert!(cand.frame.x().dot(&up).abs() < 1e-9, "{}", cand.name);
        }
    }

    #[test]
    fn the_paper_config_searches_the_view_frame_only() {
        let pts = block();
        let sensor = Point3::new(0.0, 0.3, 0.5);
        let view = object_frame(&pts, &sensor, &Vector3::z()).unwrap();
        let c = candidates(&view, &pts, &sensor, &Vector3::z(), &ApproachConfig::paper());
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].name, "view");
    }
}
