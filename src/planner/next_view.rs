//! Stage H — where to look from next (paper §II.H, Figs. 10–11, eq. 4).
//!
//! Fit the main plane to the points that matter (the best window's points
//! when there was one, else the whole object), project it into the object's
//! XOZ plane, and compare its width `d` there with the grasp range:
//! - `d` > range → *tangent*: look along the plane, β = α;
//! - `d` ≤ range → *perpendicular*: look at the plane face-on, β = π/2 − α;
//!
//! where α is the angle between the projected plane line and Z. The sensor is
//! rotated by β about the principal axis (Y) through the object centre
//! (eq. 4, Rodrigues), towards the side the target direction lies on, and
//! then set at distance R from the centre, looking at it.

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector2, Vector3};

use super::config::PlannerConfig;
use super::geom::{ransac_plane, SplitMix64};
use super::object_frame::ObjectFrame;

/// Which of the paper's two moves was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Rule {
    /// The main plane is wider than the grasp range: look along it (β = α).
    Tangent,
    /// The main plane fits the grasp range: look at it face-on (β = π/2 − α).
    Perpendicular,
}

impl Rule {
    /// The name used in JSON and the proto.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Tangent => "tangent",
            Self::Perpendicular => "perpendicular",
        }
    }

    /// The rule named `s` (as [`Rule::as_str`] writes it).
    pub fn parse(s: &str) -> Option<Self> {
        [Self::Tangent, Self::Perpendicular]
            .into_iter()
            .find(|r| r.as_str() == s)
    }
}

/// Why the current view gave no grasp.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Trigger {
    /// Stage E: no row narrower than the grasp range.
    NoGraspableRow,
    /// Stage E: graspable rows, but no run as long as the hand is wide.
    ZoneShorterThanHand,
    /// Stage G: every window failed |Z1 − Z2| < Z_max.
    XozFailed,
    /// Stage F: no window's sides are near enough to parallel.
    XoyFailed,
    /// Every window passed G, but the object's sides lie deeper along the
    /// approach than the fingers reach: another side may be shallower.
    TooDeep,
}

impl Trigger {
    pub const ALL: [Trigger; 5] = [
        Self::NoGraspableRow,
        Self::ZoneShorterThanHand,
        Self::XozFailed,
        Self::XoyFailed,
        Self::TooDeep,
    ];

    /// The trigger named `s` (as [`Trigger::as_str`] writes it).
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.as_str() == s)
    }

    /// The name used in JSON and the proto.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::NoGraspableRow => "no_graspable_row",
            Self::ZoneShorterThanHand => "zone_shorter_than_hand",
            Self::XozFailed => "xoz_failed",
            Self::TooDeep => "too_deep",
            Self::XoyFailed => "xoy_failed",
        }
    }
}

/// The next sensor pose and how it was chosen.
#[derive(Debug, Clone)]
pub struct NextViewPlan {
    /// The sensor pose to move to, world frame.
    pub world_from_sensor: Isometry3<f64>,
    /// The same plane seen the same way from its other side (the opposite
    /// direction in XOZ, β − π): for an arm that cannot reach the first.
    pub alternative: Isometry3<f64>,
    pub rule: Rule,
    /// α: angle between the projected main plane and the object Z axis [rad].
    pub alpha_rad: f64,
    /// β: rotation about the principal axis, signed about +Y [rad].
    pub beta_rad: f64,
    /// d: the main plane's width in XOZ [m].
    pub main_plane_width_m: f64,
    /// Main plane inliers among the points used.
    pub main_plane_points: usize,
    /// R: distance from the object centre [m].
    pub distance_m: f64,
}

/// Computes the next view from object-frame `points`. `None` when no plane
/// can be fitted (fewer than three points).
pub fn next_view(
    points: &[Point3<f64>],
    frame: &ObjectFrame,
    world_from_sensor: &Isometry3<f64>,
    config: &PlannerConfig,
) -> Option<NextViewPlan> {
    let nv = &config.next_view;
    let mut rng = SplitMix64::new(config.isolate.ransac_seed ^ 0x4e56);
    let (plane, _) = ransac_plane(points, nv.plane_threshold_m, 200, 2000, None, &mut rng)?;
    let inliers: Vec<Vector2<f64>> = points
        .iter()
        .filter(|p| plane.distance(p).abs() <= nv.plane_threshold_m)
        .map(|p| Vector2::new(p.x, p.z))
        .collect();
    if inliers.len() < 3 {
        return None;
    }
    // The plane's trace in XOZ runs perpendicular to its normal's XOZ part.
    let n_xz = Vector2::new(plane.normal.x, plane.normal.z);
    let (u, n_dir) = if n_xz.norm() > 0.2 {
        let n = n_xz.normalize();
        (Vector2::new(-n.y, n.x), n)
    } else {
        // The plane is nearly XOZ itself: take its points' main direction in XOZ.
        let mean = inliers.iter().sum::<Vector2<f64>>() / inliers.len().max(1) as f64;
        let mut c = nalgebra::Matrix2::zeros();
        for q in &inliers {
            let d = q - mean;
            c += d * d.transpose();
        }
        let e = nalgebra::SymmetricEigen::new(c);
        let k = if e.eigenvalues[0] >= e.eigenvalues[1] {
            0
        } else {
            1
        };
        let u: Vector2<f64> = e.eigenvectors.column(k).into_owned().normalize();
        (u, Vector2::new(u.y, -u.x))
    };
    let mut along: Vec<f64> = inliers.iter().map(|q| q.dot(&u)).collect();
    along.sort_by(f64::total_cmp);
    let pct = |f: f64| along[((along.len() - 1) as f64 * f).round() as usize];
    let main_plane_width_m = pct(0.98) - pct(0.02);
    let alpha_rad = u.y.abs().clamp(0.0, 1.0).acos();
    let (rule, target) = if main_plane_width_m > config.gripper.max_opening_m {
        (Rule::Tangent, u)
    } else {
        (Rule::Perpendicular, n_dir)
    };
    // Keep the sensor on its side of the object: the target direction's z ≥ 0.
    let target = if target.y < 0.0 { -target } else { target };
    // Rotation about +Y by θ takes Z = (0, 0, 1) to (sin θ, 0, cos θ).
    let beta_rad = target.x.atan2(target.y);

    // Eq. 4: rotate the sensor position about the principal axis through the centre.
    let centre = Point3::from(frame.world_from_object.translation.vector);
    let axis = Unit::new_normalize(frame.y());
    let view = |beta: f64| {
        let turn = UnitQuaternion::from_axis_angle(&axis, beta);
        let sensor = Point3::from(world_from_sensor.translation.vector);
        let rotated = centre + turn * (sensor - centre);
        let dir = (rotated - centre).normalize();
        let position = centre + dir * nv.distance_m;
        // Same turn for the orientation, then aim the optical axis (z) at the centre.
        let orientation = turn * world_from_sensor.rotation;
        let optical = orientation * Vector3::z();
        let aim = UnitQuaternion::rotation_between(&optical, &(centre - position))
            .unwrap_or_else(UnitQuaternion::identity);
        Isometry3::from_parts(Translation3::from(position.coords), aim * orientation)
    };
    let mirrored = if beta_rad > 0.0 {
        beta_rad - std::f64::consts::PI
    } else {
        beta_rad + std::f64::consts::PI
    };
    Some(NextViewPlan {
        world_from_sensor: view(beta_rad),
        alternative: view(mirrored),
        rule,
        alpha_rad,
        beta_rad,
        main_plane_width_m,
        main_plane_points: inliers.len(),
        distance_m: nv.distance_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Names go over the wire: each parses back (a hand-kept list once
    /// missed `xoy_failed`, and such an answer could not be read by clients).
    #[test]
    fn every_rule_and_trigger_name_parses_back() {
        for t in Trigger::ALL {
            // Exhaustive: a new variant must be added to ALL to compile here.
            match t {
                Trigger::NoGraspableRow
                | Trigger::ZoneShorterThanHand
                | Trigger::XozFailed
                | Trigger::XoyFailed
                | Trigger::TooDeep => {}
            }
            assert_eq!(Trigger::parse(t.as_str()), Some(t));
        }
        let names: std::collections::HashSet<_> = Trigger::ALL.iter().map(|t| t.as_str()).collect();
        assert_eq!(names.len(), 5);
        for r in [Rule::Tangent, Rule::Perpendicular] {
            assert_eq!(Rule::parse(r.as_str()), Some(r));
        }
        assert_eq!(Trigger::parse("bogus"), None);
    }
}
