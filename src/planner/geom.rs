//! Small geometry shared by the stages: a seeded RNG, principal components,
//! planes (least squares and RANSAC), and the x-on-y line fit. Frame-free:
//! callers say which frame the points are in.

use nalgebra::{Matrix3, Point3, SymmetricEigen, Unit, Vector3};

/// SplitMix64: a tiny, seeded, reproducible generator (plans are deterministic).
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (((self.next_u64() >> 11) as u128 * n as u128) >> 53) as usize
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.unit().max(1e-300);
        let u2 = self.unit();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// `x.floor() as i64`, the same for every `x` (NaN, infinities and
/// saturation included), without a call: the build targets baseline
/// x86-64, which has no rounding instruction, so `f64::floor` is a
/// library function (2.3 % of a learn0 plan under `perf`, 2026-12-21).
#[inline]
pub fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    t.saturating_sub((x < t as f64) as i64)
}

/// A unit vector orthogonal to unit `z` (deterministic).
pub fn any_orthogonal(z: &Vector3<f64>) -> Vector3<f64> {
    let helper = if z.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    z.cross(&helper).normalize()
}

/// Mean and principal axes of a point set.
#[derive(Debug, Clone)]
pub struct Principal {
    pub centroid: Point3<f64>,
    /// Unit axes, largest variance first.
    pub axes: [Vector3<f64>; 3],
    /// Variances along `axes` [m²], descending.
    pub variances: [f64; 3],
}

/// Principal component analysis. `None` for fewer than three points.
pub fn principal(points: &[Point3<f64>]) -> Option<Principal> {
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let centroid = Point3::from(points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n);
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - centroid;
        cov += d * d.transpose();
    }
    cov /= n;
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let axes = order.map(|k| eig.eigenvectors.column(k).into_owned().normalize());
    let variances = order.map(|k| eig.eigenvalues[k].max(0.0));
    Some(Principal {
        centroid,
        axes,
        variances,
    })
}

/// A plane `normal · p = offset`, `normal` a unit vector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub normal: Unit<Vector3<f64>>,
    pub offset: f64,
}

impl Plane {
    /// Through three points; `None` when they are (nearly) collinear.
    pub fn through(a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>) -> Option<Self> {
        let n = (b - a).cross(&(c - a));
        let len = n.norm();
        if len < 1e-12 {
            return None;
        }
        let normal = Unit::new_unchecked(n / len);
        Some(Self {
            normal,
            offset: normal.dot(&a.coords),
        })
    }

    /// Signed distance [m], positive on the side `normal` points to.
    #[inline]
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) - self.offset
    }

    /// The same plane with the normal turned towards `p`.
    pub fn facing(self, p: &Point3<f64>) -> Self {
        if self.distance(p) < 0.0 {
            Self {
                normal: -self.normal,
                offset: -self.offset,
            }
        } else {
            self
        }
    }

    /// The same plane after moving its points by `iso` (`n·p = d` in the old
    /// frame becomes `(Rn)·p' = d + (Rn)·t`).
    pub fn transformed(&self, iso: &nalgebra::Isometry3<f64>) -> Self {
        let normal = iso.rotation * self.normal;
        Self {
            normal,
            offset: self.offset + normal.dot(&iso.translation.vector),
        }
    }

    /// Least-squares plane through the points of `points` within `threshold`
    /// of `self`, in one pass without collecting them (moments about a
    /// reference point keep the sums well conditioned). Returns the refit
    /// plane (unchanged if fewer than three inliers) and the inlier count.
    pub fn refit(&self, points: &[Point3<f64>], threshold: f64) -> (Self, usize) {
        let Some(origin) = points.first() else {
            return (*self, 0);
        };
        let mut n = 0usize;
        let mut sum = Vector3::zeros();
        let mut outer = Matrix3::zeros();
        for p in points {
            if self.distance(p).abs() <= threshold {
                let d = p - origin;
                n += 1;
                sum += d;
                outer += d * d.transpose();
            }
        }
        if n < 3 {
            return (*self, n);
        }
        let mean = sum / n as f64;
        let cov = outer / n as f64 - mean * mean.transpose();
        let eig = SymmetricEigen::new(cov);
        let k = eig.eigenvalues.imin();
        let normal = Unit::new_normalize(eig.eigenvectors.column(k).into_owned());
        let centroid = origin + mean;
        let plane = Self {
            normal,
            offset: normal.dot(&centroid.coords),
        };
        // Keep the orientation of the hypothesis.
        let plane = if plane.normal.dot(&self.normal) < 0.0 {
            Self {
                normal: -plane.normal,
                offset: -plane.offset,
            }
        } else {
            plane
        };
        (plane, n)
    }

    /// Least-squares plane (smallest principal axis).
    pub fn fit(points: &[Point3<f64>]) -> Option<Self> {
        let pc = principal(points)?;
        let normal = Unit::new_normalize(pc.axes[2]);
        Some(Self {
            normal,
            offset: normal.dot(&pc.centroid.coords),
        })
    }
}

/// Which planes RANSAC may return: those whose normal lies within
/// `max_tilt_rad` of the axis `up`, either way along it (PCL's
/// perpendicular-plane model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneAxis {
    pub up: Unit<Vector3<f64>>,
    pub max_tilt_rad: f64,
}

impl PlaneAxis {
    /// Whether a plane with this normal is within the tilt.
    pub fn admits(&self, normal: &Unit<Vector3<f64>>) -> bool {
        normal.dot(&self.up).abs() >= self.max_tilt_rad.cos()
    }
}

/// RANSAC for the plane with the most points within `threshold` of it,
/// among those `axis` admits (any plane without one).
///
/// Hypotheses are scored on at most `sample` points drawn from `points`; the
/// winner is refined by least squares on its inliers among those (the
/// refinement kept only where `axis` still admits it). Returns the plane and
/// its inlier count over the sample; `None` where no hypothesis was a plane
/// `axis` admits.
pub fn ransac_plane(
    points: &[Point3<f64>],
    threshold: f64,
    iterations: u32,
    sample: usize,
    axis: Option<&PlaneAxis>,
    rng: &mut SplitMix64,
) -> Option<(Plane, usize)> {
    if points.len() < 3 {
        return None;
    }
    let subset: Vec<Point3<f64>> = if points.len() <= sample {
        points.to_vec()
    } else {
        (0..sample)
            .map(|_| points[rng.below(points.len())])
            .collect()
    };
    let mut best: Option<(Plane, usize)> = None;
    for _ in 0..iterations {
        let a = &subset[rng.below(subset.len())];
        let b = &subset[rng.below(subset.len())];
        let c = &subset[rng.below(subset.len())];
        let Some(plane) = Plane::through(a, b, c) else {
            continue;
        };
        if axis.is_some_and(|x| !x.admits(&plane.normal)) {
            continue;
        }
        let score = subset
            .iter()
            .filter(|p| plane.distance(p).abs() <= threshold)
            .count();
        if best.is_none_or(|(_, s)| score > s) {
            best = Some((plane, score));
        }
    }
    let (mut plane, _) = best?;
    // Refine twice by least squares on the inliers, then count them.
    for _ in 0..2 {
        let refit = plane.refit(points, threshold).0;
        if axis.is_some_and(|x| !x.admits(&refit.normal)) {
            break;
        }
        plane = refit;
    }
    let count = points
        .iter()
        .filter(|p| plane.distance(p).abs() <= threshold)
        .count();
    Some((plane, count))
}

/// The line `x = slope · y + intercept` fitted by least squares, regressing x
/// on y: the sides of a grasp window run along Y, so this stays well
/// conditioned where `y = kx + b` (the paper's eq. 3) would blow up.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SideLine {
    /// dx/dy (dimensionless).
    pub slope: f64,
    /// x at y = 0 [m].
    pub intercept: f64,
}

impl SideLine {
    /// `None` for fewer than two distinct y values.
    pub fn fit(ys: &[f64], xs: &[f64]) -> Option<Self> {
        let n = ys.len() as f64;
        if ys.len() < 2 {
            return None;
        }
        let my = ys.iter().sum::<f64>() / n;
        let mx = xs.iter().sum::<f64>() / n;
        let (mut syy, mut sxy) = (0.0, 0.0);
        for (y, x) in ys.iter().zip(xs) {
            syy += (y - my) * (y - my);
            sxy += (y - my) * (x - mx);
        }
        if syy < 1e-18 {
            return None;
        }
        let slope = sxy / syy;
        Some(Self {
            slope,
            intercept: mx - slope * my,
        })
    }

    /// Angle of the line against the Y axis [rad], in (−π/2, π/2).
    pub fn angle_rad(&self) -> f64 {
        self.slope.atan()
    }

    pub fn x_at(&self, y: f64) -> f64 {
        self.slope * y + self.intercept
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_i64_is_floor_as_i64_everywhere() {
        let cases = [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.999_999,
            -2.000_001,
            1e-300,
            -1e-300,
            4.5e15,
            -4.5e15,
            9.3e18,
            -9.3e18,
            1e300,
            -1e300,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            f64::MIN,
        ];
        for x in cases {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
        let mut rng = SplitMix64::new(3);
        for _ in 0..10_000 {
            let x = (rng.unit() - 0.5) * 2e3;
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
    }

    #[test]
    fn pca_finds_the_long_axis() {
        let pts: Vec<Point3<f64>> = (0..100)
            .map(|i| Point3::new(0.01 * (i % 3) as f64, 0.1 * i as f64, 0.0))
            .collect();
        let pc = principal(&pts).unwrap();
        assert!(pc.axes[0].y.abs() > 0.999);
    }

    #[test]
    fn ransac_recovers_a_plane_among_outliers() {
        let mut rng = SplitMix64::new(7);
        let mut pts: Vec<Point3<f64>> = (0..2000)
            .map(|_| Point3::new(rng.unit(), rng.unit(), 0.5 + 0.001 * rng.normal()))
            .collect();
        pts.extend((0..500).map(|_| Point3::new(rng.unit(), rng.unit(), rng.unit())));
        let (plane, n) = ransac_plane(&pts, 0.005, 100, 1000, None, &mut rng).unwrap();
        assert!(plane.normal.z.abs() > 0.999);
        assert!((plane.distance(&Point3::new(0.3, 0.3, 0.5))).abs() < 1e-3);
        assert!(n >= 2000);
    }

    #[test]
    fn ransac_kept_to_an_axis_finds_the_smaller_level_plane_beside_a_bigger_wall() {
        let mut rng = SplitMix64::new(11);
        // A table at z = 0 (1500 points) and a wall at x = 1 (2500).
        let mut pts: Vec<Point3<f64>> = (0..1500)
            .map(|_| Point3::new(rng.unit(), rng.unit(), 0.001 * rng.normal()))
            .collect();
        pts.extend((0..2500).map(|_| Point3::new(1.0, 2.0 * rng.unit(), rng.unit())));
        let (wall, _) = ransac_plane(&pts, 0.005, 100, 1000, None, &mut rng).unwrap();
        assert!(wall.normal.x.abs() > 0.999, "{:?}", wall.normal);
        let level = PlaneAxis {
            up: Vector3::z_axis(),
            max_tilt_rad: 0.5,
        };
        let (table, n) = ransac_plane(&pts, 0.005, 100, 1000, Some(&level), &mut rng).unwrap();
        assert!(table.normal.z.abs() > 0.999, "{:?}", table.normal);
        assert!(n >= 300, "{n} inliers of a 1000-point sample");
        // Either way along the axis: an arm hung from the ceiling.
        let down = PlaneAxis {
            up: -Vector3::z_axis(),
            ..level
        };
        let (t, _) = ransac_plane(&pts, 0.005, 100, 1000, Some(&down), &mut rng).unwrap();
        assert!(t.normal.z.abs() > 0.999);
        // The wall alone has no level plane.
        let walls: Vec<Point3<f64>> = pts.iter().filter(|p| p.x == 1.0).copied().collect();
        assert!(ransac_plane(&walls, 0.005, 100, 1000, Some(&level), &mut rng).is_none());
    }

    #[test]
    fn side_line_handles_vertical_sides() {
        // A perfectly vertical side: x constant along y — y = kx + b cannot fit it.
        let ys = [0.0, 0.01, 0.02, 0.03];
        let line = SideLine::fit(&ys, &[0.05; 4]).unwrap();
        assert_eq!(line.slope, 0.0);
        assert!((line.intercept - 0.05).abs() < 1e-12);
        assert!(SideLine::fit(&[0.1, 0.1], &[0.0, 1.0]).is_none());
    }
}
