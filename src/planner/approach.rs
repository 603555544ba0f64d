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
//! - `top_down_rect`: the same with Y along the footprint's least-area
//!   rectangle (a box's faces, even when its footprint is square);
//! - `tilted_N_faceK`: Z turned from the vertical by N° towards a face of
//!   that rectangle which faces the sensor, closing level across the other
//!   two faces;
//! - `side_faceK`: Z horizontal, towards such a face;
//!
//! `view` and `top_down` also turned a quarter turn about Z (`…_turned`:
//! closing across the other axis) when `approach.both_axes` is on. Tilted
//! and side frames close level (X ⟂ the table normal): turned, they would
//! squeeze a standing object's top against the table.

use nalgebra::{Isometry3, Matrix2, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion};
use nalgebra::{SymmetricEigen, Unit, Vector2, Vector3};

use super::config::ApproachConfig;
use super::geom::any_orthogonal;
use super::object_frame::{sign_rule, ObjectFrame};

/// One approach frame to search.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// `view`, `top_down`, `tilted_30`, `side_+45`, with `_turned` for the
    /// quarter-turned variant.
    pub name: String,
    pub frame: ObjectFrame,
    pub role: Role,
}

/// What a candidate frame is besides a frame to search.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The paper's own frame (no reach band: the paper's contour).
    View,
    /// From above along the footprint rectangle's sides, not turned: the
    /// frame of the footprint fallback's hand.
    FootprintRect,
    /// The same turned a quarter turn, closing across the rectangle's long
    /// side (`approach.fallback_long_side`).
    FootprintRectTurned,
    Searched,
}

impl Candidate {
    pub fn is_view(&self) -> bool {
        self.role == Role::View
    }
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
    let y = sign_rule((e1 * a[0] + e2 * a[1]).normalize(), up);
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

/// The least-area rectangle around the footprint of `points` on the plane
/// ⟂ `up` (rotating calipers over its convex hull): its long side's
/// direction, and its centre (a point on the vertical through it).
pub fn footprint_rectangle(
    points: &[Point3<f64>],
    up: &Vector3<f64>,
) -> Option<(Vector3<f64>, Point3<f64>)> {
    footprint_box(points, up).map(|(y, c, _)| (y, c))
}

/// [`footprint_rectangle`], and how much of that rectangle the footprint's
/// hull fills (1 for a box, π/4 for a disc).
pub fn footprint_box(
    points: &[Point3<f64>],
    up: &Vector3<f64>,
) -> Option<(Vector3<f64>, Point3<f64>, f64)> {
    let e1 = any_orthogonal(up);
    let e2 = up.cross(&e1);
    let mut q: Vec<Vector2<f64>> = points
        .iter()
        .map(|p| Vector2::new(p.coords.dot(&e1), p.coords.dot(&e2)))
        .collect();
    q.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    q.dedup();
    if q.len() < 3 {
        return None;
    }
    // Andrew's monotone chain.
    let cross = |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| {
        (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
    };
    let mut hull: Vec<Vector2<f64>> = Vec::with_capacity(2 * q.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vector2<f64>>> = if pass == 0 {
            Box::new(q.iter())
        } else {
            Box::new(q.iter().rev())
        };
        for p in iter {
            while hull.len() >= start + 2
                && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(*p);
        }
        hull.pop();
    }
    if hull.len() < 3 {
        return None;
    }
    // Rotating calipers: one side of the least-area rectangle lies on a
    // hull edge; as the edges turn, the extreme points along the edge and
    // across it only move forward, so each is tracked by a pointer.
    let h = hull.len();
    let mut best: Option<(f64, Vector2<f64>, Vector2<f64>)> = None;
    let (mut j, mut k, mut m) = (0usize, 0usize, 0usize);
    let mut started = false;
    let advance = |at: &mut usize, key: &dyn Fn(&Vector2<f64>) -> f64| {
        for _ in 0..h {
            let next = (*at + 1) % h;
            if key(&hull[next]) >= key(&hull[*at]) - 1e-15 && next != *at {
                *at = next;
            } else {
                break;
            }
        }
    };
    for i in 0..h {
        let Some(d) = (hull[(i + 1) % h] - hull[i]).try_normalize(1e-12) else {
            continue;
        };
        let n = Vector2::new(-d.y, d.x);
        if !started {
            let arg = |key: &dyn Fn(&Vector2<f64>) -> f64| {
                (0..h)
                    .max_by(|&a, &b| key(&hull[a]).total_cmp(&key(&hull[b])))
                    .unwrap_or(0)
            };
            j = arg(&|p| p.dot(&d));
            k = arg(&|p| p.dot(&n));
            m = arg(&|p| -p.dot(&d));
            started = true;
        } else {
            advance(&mut j, &|p| p.dot(&d));
            advance(&mut k, &|p| p.dot(&n));
            advance(&mut m, &|p| -p.dot(&d));
        }
        let (a0, a1) = (hull[m].dot(&d), hull[j].dot(&d));
        let (b0, b1) = (hull[i].dot(&n), hull[k].dot(&n));
        let area = (a1 - a0) * (b1 - b0);
        let long = if a1 - a0 >= b1 - b0 { d } else { n };
        let centre = d * (a0 + a1) / 2.0 + n * (b0 + b1) / 2.0;
        if best.is_none_or(|(ba, _, _)| area < ba - 1e-12) {
            best = Some((area, long, centre));
        }
    }
    let (area, l, c) = best?;
    let y = sign_rule((e1 * l.x + e2 * l.y).normalize(), up);
    let hull_area = (0..h)
        .map(|i| {
            let (a, b) = (hull[i], hull[(i + 1) % h]);
            a.x * b.y - b.x * a.y
        })
        .sum::<f64>()
        .abs()
        / 2.0;
    let fill = if area > 0.0 { hull_area / area } else { 0.0 };
    Some((y, Point3::from(e1 * c.x + e2 * c.y), fill))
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

/// The footprint's least-area rectangle, as the ranking reads it.
#[derive(Debug, Clone, Copy)]
pub struct Footprint {
    /// The rectangle's centre at the centroid's height.
    pub centre: Point3<f64>,
    /// Along its long side (horizontal).
    pub long: Vector3<f64>,
    /// How much of the rectangle the footprint's hull fills: 1 for a box,
    /// π/4 for a disc.
    pub fill: f64,
}

/// The frames to search for `points` (world frame) seen from `sensor`, the
/// paper's `view` frame first; with the footprint's rectangle when it was
/// needed (any frame beyond the paper's, or the lever or the squareness in
/// the ranking).
pub fn candidates(
    view: &ObjectFrame,
    points: &[Point3<f64>],
    sensor: &Point3<f64>,
    up: &Vector3<f64>,
    config: &ApproachConfig,
) -> (Vec<Candidate>, Option<Footprint>) {
    let centroid = Point3::from(view.world_from_object.translation.vector);
    let spread = view.spread_m;
    let mut out: Vec<Candidate> = Vec::new();
    let mut push = |name: String, frame: ObjectFrame, role: Role, twin: bool| {
        let twin = (twin && config.both_axes).then(|| turned(&frame));
        out.push(Candidate {
            name: name.clone(),
            frame,
            role,
        });
        if let Some(frame) = twin {
            let role = match role {
                Role::View => Role::View,
                Role::FootprintRect => Role::FootprintRectTurned,
                _ => Role::Searched,
            };
            out.push(Candidate {
                name: format!("{name}_turned"),
                frame,
                role,
            });
        }
    };
    if config.view {
        push("view".into(), view.clone(), Role::View, true);
    }
    let up = Unit::new_normalize(*up);
    // From above, the frames are centred on the footprint's rectangle (at
    // the centroid's height): the seen points' centroid leans towards the
    // faces the sensor sees, the rectangle of a box's top does not.
    let needed = config.top_down
        || config.tilted > 0
        || config.side
        || config.lever_weight_rad_per_m > 0.0
        || config.square_weight_rad > 0.0;
    let footprint = if needed {
        footprint_box(points, &up)
    } else {
        None
    }
    .map(|(long, c, fill)| Footprint {
        centre: Point3::from(
            c.coords - up.as_ref() * c.coords.dot(&up) + up.as_ref() * centroid.coords.dot(&up),
        ),
        long,
        fill,
    });
    let above = footprint.map_or(centroid, |f| f.centre);
    if config.top_down {
        push(
            "top_down".into(),
            frame_along(points, &above, *up, &up, spread),
            Role::Searched,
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
    if config.top_down {
        // The footprint's least-area rectangle: its sides run along a box's
        // faces even when the footprint is square and PCA is arbitrary.
        if let Some(Footprint { long: y, .. }) = footprint {
            let frame = with_axes(&above, y.cross(&up), y, *up, spread);
            push("top_down_rect".into(), frame, Role::FootprintRect, true);
        }
    }
    let ray = if to_sensor.norm() > 1e-9 {
        to_sensor.normalize()
    } else {
        *up
    };
    // The view ray's elevation above the table.
    let elevation = ray.dot(&up).clamp(-1.0, 1.0).asin().max(0.0);
    // Approach azimuths: the footprint rectangle's face normals that face
    // the sensor (a face seen is a face to approach), closing level across
    // the other pair of faces — square to them, as a box needs. Round
    // things have no preferred faces, and any such pair serves.
    let mut azimuths: Vec<(usize, Vector3<f64>)> = Vec::new();
    if let Some(Footprint { long: u, .. }) = footprint {
        let v = up.cross(&u);
        for (k, a) in [u, -u, v, -v].into_iter().enumerate() {
            if a.dot(&toward) > 0.2 {
                azimuths.push((k, a));
            }
        }
    }
    for (face, toward) in &azimuths {
        for k in 1..=config.tilted {
            // From vertical (π/2) towards the view ray's elevation, evenly.
            let t = k as f64 / (config.tilted + 1) as f64;
            let el = std::f64::consts::FRAC_PI_2 + t * (elevation - std::f64::consts::FRAC_PI_2);
            let z = toward * el.cos() + up.as_ref() * el.sin();
            push(
                format!("tilted_{:.0}_face{face}", el.to_degrees()),
                level_frame(&centroid, z, &up, spread),
                Role::Searched,
                false,
            );
        }
        if config.side {
            push(
                format!("side_face{face}"),
                level_frame(&centroid, *toward, &up, spread),
                Role::Searched,
                false,
            );
        }
    }
    (out, footprint)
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
        let (c, centre) = candidates(&view, &pts, &sensor, &up, &ApproachConfig::default());
        assert!(centre.is_some());
        // view, top-down and its rectangle-aligned twin, each also turned;
        // per face the sensor sees (one or two), 2 tilted and a side.
        assert!(c.len() == 9 || c.len() == 12, "{}", c.len());
        assert_eq!(c[0].name, "view");
        assert!(c[0].is_view());
        for cand in &c {
            let f = &cand.frame;
            assert!((f.x().cross(&f.y()) - f.z()).norm() < 1e-9, "{}", cand.name);
            assert!(
                f.z().dot(&up) > -1e-9,
                "{} approaches from below",
                cand.name
            );
        }
        let top = c.iter().find(|c| c.name == "top_down").unwrap();
        assert!((top.frame.z() - up).norm() < 1e-9);
        // Y along the block's long axis (world x), X across it.
        assert!(top.frame.y().x.abs() > 0.99, "{:?}", top.frame.y());
        let turned = c.iter().find(|c| c.name == "top_down_turned").unwrap();
        assert!(turned.frame.x().x.abs() > 0.99);
        // Tilted and side frames close level.
        for cand in c
            .iter()
            .filter(|c| c.name.starts_with("tilted") || c.name.starts_with("side"))
        {
            assert!(cand.frame.x().dot(&up).abs() < 1e-9, "{}", cand.name);
        }
    }

    #[test]
    fn the_footprint_rectangle_follows_a_turned_box_even_when_square() {
        for deg in [0.0f64, 17.0, 45.0, 71.0] {
            for (w, l) in [(0.04, 0.04), (0.03, 0.08)] {
                // A w × l box footprint turned by `deg`, its hull sampled densely,
                // with a few points inside.
                let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), deg.to_radians());
                let mut pts = Vec::new();
                for i in 0..=40 {
                    let t = i as f64 / 40.0;
                    for (x, y) in [
                        (-w / 2.0 + w * t, -l / 2.0),
                        (-w / 2.0 + w * t, l / 2.0),
                        (-w / 2.0, -l / 2.0 + l * t),
                        (w / 2.0, -l / 2.0 + l * t),
                        (0.3 * w * (t - 0.5), 0.2 * l * (0.5 - t)),
                    ] {
                        pts.push(Point3::from(r * Vector3::new(x + 0.4, y - 0.1, 0.02)));
                    }
                }
                let (axis, centre) = footprint_rectangle(&pts, &Vector3::z()).unwrap();
                // The axis is along one of the box's sides (the long one when
                // there is one), the centre the box's.
                let side = r * Vector3::y();
                let cos = axis.dot(&side).abs();
                if w < l {
                    assert!(cos > 0.999, "{deg}°, {w}×{l}: axis {axis:?}");
                } else {
                    assert!(!(0.001..=0.999).contains(&cos), "{deg}°: axis {axis:?}");
                }
                let c = r * Vector3::new(0.4, -0.1, 0.0);
                assert!(
                    ((centre.x - c.x).powi(2) + (centre.y - c.y).powi(2)).sqrt() < 1e-6,
                    "{deg}°: centre {centre:?}"
                );
            }
        }
    }

    #[test]
    fn the_paper_config_searches_the_view_frame_only() {
        let pts = block();
        let sensor = Point3::new(0.0, 0.3, 0.5);
        let view = object_frame(&pts, &sensor, &Vector3::z()).unwrap();
        let (c, centre) = candidates(
            &view,
            &pts,
            &sensor,
            &Vector3::z(),
            &ApproachConfig::paper(),
        );
        assert!(centre.is_none(), "the paper needs no footprint rectangle");
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].name, "view");
    }

    #[test]
    fn a_box_fills_its_footprint_rectangle_and_a_disc_a_quarter_less() {
        let (_, _, fill) = footprint_box(&block(), &Vector3::z()).unwrap();
        assert!(fill > 0.99, "block {fill}");
        let disc: Vec<Point3<f64>> = (0..720)
            .map(|i| {
                let a = (i as f64 / 2.0).to_radians();
                Point3::new(0.4 + 0.04 * a.cos(), 0.04 * a.sin(), 0.05)
            })
            .collect();
        let (_, _, fill) = footprint_box(&disc, &Vector3::z()).unwrap();
        assert!(
            (fill - std::f64::consts::FRAC_PI_4).abs() < 0.01,
            "disc {fill}"
        );
    }
}
