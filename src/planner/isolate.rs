//! Stage A — isolate the object (paper §II.A).
//!
//! Works in the cloud frame (the sensor frame for a camera cloud). Order, for
//! speed with the same result as the paper's: drop non-finite and out-of-range
//! points; find the table by RANSAC on a random subset; keep what stands on
//! the sensor's side of it; voxel-grid only those points; split them into
//! Euclidean clusters; pick the target. The paper voxelises first — doing the
//! table on the raw points and the voxel grid on the few points above it
//! costs a fraction of the time and gives the table classification at full
//! resolution.
//!
//! A plane counts as the table only when an object stands on it: a cluster on
//! the sensor's side, object-sized, whose lowest point is within
//! `support_gap_m` of the plane. That is what keeps a carton's front face, a
//! wall or a floor seen from afar from being taken for a table. Where the
//! world's up is known (the caller's frame, [`table_axis`]), planes level
//! within `max_table_tilt_rad` are tried first: a wall near the table has
//! strips of floor and table edge "standing" on it.

use std::ops::Range;

use nalgebra::{Isometry3, Point3, Unit, Vector3};
use rustc_hash::FxHashMap;

use super::config::{CloudMode, IsolateConfig, PlannerConfig, TargetSelect};
use super::geom::{
    any_orthogonal, floor_i64, principal, ransac_plane, Plane, PlaneAxis, SplitMix64,
};
use crate::cloud::{is_finite, PointCloud};

/// Coordinates beyond this are treated as invalid [m] (keeps voxel keys exact).
const MAX_COORD_M: f64 = 500.0;

/// How the object was told apart from the rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Segmentation {
    /// A table plane was found and the object stands on it.
    Table,
    /// The cloud was taken as one already-segmented object.
    Segmented,
}

impl Segmentation {
    /// The name used in JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Table => "table",
            Self::Segmented => "segmented",
        }
    }
}

/// The table plane found in the cloud frame.
#[derive(Debug, Clone, Copy)]
pub struct Table {
    /// Normal points to the sensor's side (up, for a table seen from above).
    pub plane: Plane,
    /// Finite, in-range points within the RANSAC threshold of the plane.
    pub inliers: usize,
}

/// Point counts through stage A.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct IsolateCounts {
    pub input: usize,
    pub finite_in_range: usize,
    pub table_inliers: usize,
    pub above_table: usize,
    pub voxels: usize,
    pub clusters: usize,
    pub object_voxels: usize,
    pub planes_tried: usize,
}

/// Stage A's result: cloud-frame points.
#[derive(Debug, Clone)]
pub struct Isolated {
    pub segmentation: Segmentation,
    pub table: Option<Table>,
    /// The target's voxel centroids.
    pub object: Vec<Point3<f64>>,
    /// Every other non-table voxel (other objects, clutter): obstacles.
    pub obstacles: Vec<Point3<f64>>,
    /// The other candidate objects, in `target.select` order after the
    /// target (at most `target.candidates − 1`), as voxel centroids.
    pub others: Vec<Vec<Point3<f64>>>,
    /// Height above the table plane from which points were object points [m].
    pub table_margin_m: f64,
    pub counts: IsolateCounts,
    /// Voxel keys of the target, for mapping back to input points.
    target_keys: Vec<u64>,
    voxel_size_m: f64,
}

impl Isolated {
    /// Indices into the input cloud of the points that fell into the target's
    /// voxels (and lie above the table, if any). For diagnostics and scoring.
    pub fn target_point_indices(&self, cloud: &PointCloud) -> Vec<usize> {
        let keys: rustc_hash::FxHashSet<u64> = self.target_keys.iter().copied().collect();
        cloud
            .points
            .iter()
            .enumerate()
            .filter(|(_, p)| is_finite(p))
            .filter(|(_, p)| {
                let q = to_point(p);
                keys.contains(&voxel_key(&q, self.voxel_size_m))
            })
            .map(|(i, _)| i)
            .collect()
    }
}

/// Why no object could be isolated.
#[derive(Debug, Clone, PartialEq)]
pub struct NoObject {
    pub reason: String,
    pub counts: IsolateCounts,
}

/// Height above the table plane from which points are object points, by
/// range from the sensor: depth noise grows with range, so the margin is
/// three standard deviations of the table's own inliers at that range
/// (bins of 10 cm; bins with few samples take the overall figure), within
/// [4 mm, the RANSAC threshold].
struct TableMargin {
    by_bin: Vec<f64>,
    overall: f64,
    least: f64,
    most: f64,
}

const MARGIN_BIN_M: f64 = 0.1;

impl TableMargin {
    fn fixed(m: f64) -> Self {
        Self {
            by_bin: Vec::new(),
            overall: m,
            least: m,
            most: m,
        }
    }

    fn from_inliers(
        sample: &[Point3<f64>],
        plane: &Plane,
        origin: &Point3<f64>,
        threshold: f64,
    ) -> Self {
        let lo = 0.006_f64.min(threshold);
        let mut bins: Vec<(f64, usize)> = Vec::new();
        let (mut s2, mut n) = (0.0, 0usize);
        for p in sample {
            let d = plane.distance(p);
            if d.abs() > threshold {
                continue;
            }
            let k = (((p - origin).norm() / MARGIN_BIN_M) as usize).min(200);
            if bins.len() <= k {
                bins.resize(k + 1, (0.0, 0));
            }
            bins[k].0 += d * d;
            bins[k].1 += 1;
            s2 += d * d;
            n += 1;
        }
        let overall = (3.0 * (s2 / n.max(1) as f64).sqrt()).clamp(lo, threshold);
        let by_bin: Vec<f64> = bins
            .iter()
            .map(|&(s, k)| {
                if k >= 30 {
                    (3.0 * (s / k as f64).sqrt()).clamp(lo, threshold)
                } else {
                    overall
                }
            })
            .collect();
        let least = by_bin.iter().copied().fold(overall, f64::min);
        let most = by_bin.iter().copied().fold(overall, f64::max);
        Self {
            by_bin,
            overall,
            least,
            most,
        }
    }

    fn at(&self, range: f64) -> f64 {
        let k = (range / MARGIN_BIN_M) as usize;
        self.by_bin.get(k).copied().unwrap_or(self.overall)
    }

    fn least(&self) -> f64 {
        self.least
    }

    /// The margin at no range is higher.
    fn most(&self) -> f64 {
        self.most
    }
}

#[inline]
fn to_point(p: &[f32; 3]) -> Point3<f64> {
    Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

/// The axis level planes keep to, tried first for the table, in the cloud
/// frame: ±the world's up (`isolate.world_up`) within
/// `isolate.max_table_tilt_rad`, where the world frame is the caller's.
/// `None` (any plane) where the world's axes are the cloud file's (no pose
/// given: up is not known) or the sensor's (whose z is the optical axis,
/// never up for a camera that sees a table), or the tilt is π/2 (the
/// paper).
pub fn table_axis(
    cloud: &PointCloud,
    world_from_sensor: &Isometry3<f64>,
    config: &PlannerConfig,
) -> Option<PlaneAxis> {
    let cfg = &config.isolate;
    let world_from_cloud = world_from_sensor * cloud.cloud_from_sensor.inverse();
    let own_axes =
        world_from_cloud.rotation.angle() < 1e-9 || world_from_sensor.rotation.angle() < 1e-9;
    if own_axes || cfg.max_table_tilt_rad >= std::f64::consts::FRAC_PI_2 {
        return None;
    }
    let up = world_from_cloud.rotation.inverse() * Vector3::from(cfg.world_up);
    Some(PlaneAxis {
        up: Unit::try_new(up, 1e-9)?,
        max_tilt_rad: cfg.max_table_tilt_rad,
    })
}

/// The cone about the optical axis whose points tell what the view's
/// middle is [rad]: 10°, a third of a Kinect's half-width.
const VIEW_MIDDLE_RAD: f64 = 0.17;

/// Whether what the view's middle sees (the sample's points within
/// [`VIEW_MIDDLE_RAD`] of the optical axis, at least 10 of them) lies, by
/// the median, higher over `plane` than any object stands
/// (`isolate.max_object_height_m`).
fn under_the_view(
    sample: &[Point3<f64>],
    plane: &Plane,
    origin: &Point3<f64>,
    axis: &Unit<Vector3<f64>>,
    cfg: &IsolateConfig,
) -> bool {
    let cos = VIEW_MIDDLE_RAD.cos();
    let mut heights: Vec<f64> = sample
        .iter()
        .filter(|p| {
            let d = *p - origin;
            d.dot(axis) >= cos * d.norm()
        })
        .map(|p| plane.distance(p))
        .collect();
    if heights.len() < 10 {
        return false;
    }
    let mid = heights.len() / 2;
    let (_, median, _) = heights.select_nth_unstable_by(mid, f64::total_cmp);
    *median > cfg.max_object_height_m
}

/// Runs stage A on `cloud`. `level`: the planes tried first for the table
/// ([`table_axis`]); where none of them has an object standing on it, any
/// plane is, as with `None`.
pub fn isolate(
    cloud: &PointCloud,
    config: &PlannerConfig,
    level: Option<&PlaneAxis>,
) -> Result<Isolated, NoObject> {
    let cfg = &config.isolate;
    let origin = cloud.sensor_origin();
    let axis = Unit::new_normalize(cloud.cloud_from_sensor.rotation * Vector3::z());
    let mut counts = IsolateCounts {
        input: cloud.points.len(),
        ..Default::default()
    };
    let (lo, hi) = (config.sensor.min_range_m, config.sensor.max_range_m);

    // One pass: the finite points in range (as indices, so that the big
    // cloud is never copied) and the bounding box of all finite points.
    let (lo2, hi2) = (lo * lo, hi * hi);
    let o = [origin.x as f32, origin.y as f32, origin.z as f32];
    // Branch-free over the points (a VGA cloud's NaNs come in runs, its
    // in-range points interleaved with them): every index is written and
    // the length moves on only for a point that counts.
    let mut valid: Vec<u32> = vec![0; cloud.points.len()];
    let mut n = 0;
    let mut bb_lo = [f32::INFINITY; 3];
    let mut bb_hi = [f32::NEG_INFINITY; 3];
    let m = MAX_COORD_M as f32;
    for (i, p) in cloud.points.iter().enumerate() {
        // False for NaN and ±∞ as for a coordinate out of bounds.
        let bounded = p[0].abs() <= m && p[1].abs() <= m && p[2].abs() <= m;
        if !bounded {
            continue;
        }
        for k in 0..3 {
            bb_lo[k] = bb_lo[k].min(p[k]);
            bb_hi[k] = bb_hi[k].max(p[k]);
        }
        let r2 = ((p[0] - o[0]).powi(2) + (p[1] - o[1]).powi(2) + (p[2] - o[2]).powi(2)) as f64;
        valid[n] = i as u32;
        n += usize::from(lo2 <= r2 && r2 <= hi2);
    }
    valid.truncate(n);
    // A cloud that surrounds its own sensor origin cannot be a view from it: it
    // is an object stored in its own frame (krylon.pcd), so take it as segmented.
    let surrounds = (0..3).all(|k| bb_lo[k] <= o[k] && o[k] <= bb_hi[k]);
    let segmented_only =
        cfg.mode == CloudMode::Segmented || (cfg.mode == CloudMode::Auto && surrounds);
    if segmented_only {
        // No range limits for a segmented object.
        valid = (0..cloud.points.len() as u32)
            .filter(|&i| {
                let p = &cloud.points[i as usize];
                is_finite(p) && p.iter().all(|c| c.abs() <= MAX_COORD_M as f32)
            })
            .collect();
    }
    counts.finite_in_range = valid.len();
    if valid.len() < cfg.min_cluster_points as usize {
        return Err(NoObject {
            reason: format!(
                "only {} finite points within the sensor range {lo}–{hi} m (need {})",
                valid.len(),
                cfg.min_cluster_points
            ),
            counts,
        });
    }
    let at = |i: &u32| to_point(&cloud.points[*i as usize]);

    if !segmented_only {
        // Level planes first; then, where none has an object on it, any
        // plane (a world whose up is not `isolate.world_up` keeps its table).
        let passes: &[Option<&PlaneAxis>] = if level.is_some() {
            &[level, None]
        } else {
            &[None]
        };
        // The pool without a plane's points, for the next plane.
        let rest_of = |pool: &[u32], plane: &Plane| -> Vec<u32> {
            pool.iter()
                .filter(|i| plane.distance(&at(i)).abs() > cfg.ransac_threshold_m)
                .copied()
                .collect()
        };
        for &level in passes {
            let mut rng = SplitMix64::new(cfg.ransac_seed);
            // Points not yet explained by a rejected plane; the first try uses all.
            let mut remaining: Option<Vec<u32>> = None;
            for _ in 0..cfg.max_planes {
                counts.planes_tried += 1;
                let pool = remaining.as_deref().unwrap_or(&valid);
                // RANSAC and its least-squares refinement run on a random sample;
                // the full cloud is classified once, below.
                let n = pool.len().min(cfg.ransac_sample_points as usize);
                let sample: Vec<Point3<f64>> = if n == pool.len() {
                    pool.iter().map(at).collect()
                } else {
                    (0..n).map(|_| at(&pool[rng.below(pool.len())])).collect()
                };
                let Some((plane, _)) = ransac_plane(
                    &sample,
                    cfg.ransac_threshold_m,
                    cfg.ransac_iterations,
                    usize::MAX,
                    level,
                    &mut rng,
                ) else {
                    break;
                };
                let plane = plane.facing(&origin);
                // Level planes are the table only where the view's middle
                // is on or over them: a floor 0.75 m under a 0.6 m table
                // with more points than the table, and strips of the walls'
                // feet "standing" on it, was taken for the table
                // (`sim-bench --room`). The camera looks at what it grasps.
                if level.is_some() && under_the_view(&sample, &plane, &origin, &axis, cfg) {
                    let rest = rest_of(pool, &plane);
                    if rest.len() < cfg.min_table_points as usize {
                        break;
                    }
                    remaining = Some(rest);
                    continue;
                }
                let margin = match cfg.table_margin_m {
                    Some(m) => TableMargin::fixed(m),
                    None => {
                        TableMargin::from_inliers(&sample, &plane, &origin, cfg.ransac_threshold_m)
                    }
                };
                // No point farther than reach + extent can belong to a reachable
                // object: leave the background out of voxels and clusters.
                let far2 = (cfg.max_object_distance_m + cfg.max_object_extent_m).powi(2);
                let over = |p: &Point3<f64>, d: f64| {
                    if d <= margin.least() || d > cfg.max_object_height_m {
                        return false;
                    }
                    let r2 = (p - origin).norm_squared();
                    // Over the highest margin the range's is not read (a
                    // wall's points, an object's upper part).
                    r2 <= far2 && (d > margin.most() || d > margin.at(r2.sqrt()))
                };
                // Walls past the table, found on the sample: their points
                // are binned apart as the cloud is classified.
                let mut walls = Walls::default();
                if cfg.wall_points > 0 {
                    let sample_over: Vec<Point3<f64>> = sample
                        .iter()
                        .filter(|p| over(p, plane.distance(p)))
                        .copied()
                        .collect();
                    if sample_over.len() * valid.len() >= cfg.wall_points as usize * sample.len() {
                        walls = Walls::find(&sample_over, &plane, &origin, far2.sqrt(), cfg);
                    }
                }
                let mut inliers = 0;
                let mut above: Vec<Point3<f64>> = Vec::new();
                for i in &valid {
                    let p = at(i);
                    let d = plane.distance(&p);
                    if d.abs() <= cfg.ransac_threshold_m {
                        inliers += 1;
                    }
                    if over(&p, d) && !walls.bin(&p, above.len()) {
                        above.push(p);
                    }
                }
                if inliers < cfg.min_table_points as usize {
                    break;
                }
                let above_table = above.len() + walls.binned.len();
                let wall_points = walls.settle(&mut above, cfg);
                let voxels = voxel_grid(&above, cfg.voxel_size_m);
                let mut clusters = euclidean_clusters(&voxels, cfg.cluster_tolerance_m);
                if cfg.merge_overhangs {
                    clusters = merge_overhangs(clusters, &voxels, &plane, cfg);
                }
                let candidates: Vec<&Vec<usize>> = clusters
                    .iter()
                    .filter(|c| is_object_sized(c, &voxels, cfg))
                    .filter(|c| within_reach(c, &voxels, &origin, cfg))
                    .filter(|c| {
                        // Lowest and highest over the plane, and how far the
                        // highest clears the margin where it is, in one pass; the
                        // rise is only read when its limit is on.
                        let check_rise = cfg.min_object_rise_m > 0.0;
                        let (lowest, highest, rise) = c.iter().fold(
                            (f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY),
                            |(lo, hi, rise), &i| {
                                let p = &voxels[i].0;
                                let d = plane.distance(p);
                                let r = if check_rise {
                                    rise.max(d - margin.at((p - origin).norm()))
                                } else {
                                    rise
                                };
                                (lo.min(d), hi.max(d), r)
                            },
                        );
                        let standing = lowest <= cfg.ransac_threshold_m + cfg.support_gap_m
                            || (cfg.hidden_support
                                && foot_hidden(c, &voxels, &plane, &origin, cfg));
                        standing
                            && highest >= cfg.min_object_height_m
                            && (!check_rise || rise >= cfg.min_object_rise_m)
                    })
                    .collect();
                let ordered = select(&candidates, &voxels, &origin, &axis, config);
                if let Some((target, others)) = ordered.split_first() {
                    counts.table_inliers = inliers;
                    counts.above_table = above_table;
                    counts.voxels = voxels.len();
                    counts.clusters = clusters.len();
                    let mut isolated = finish(
                        Segmentation::Table,
                        Some(Table { plane, inliers }),
                        target,
                        others,
                        &voxels,
                        counts,
                        cfg.voxel_size_m,
                    );
                    isolated.table_margin_m = margin.least();
                    isolated.obstacles.extend(wall_points);
                    return Ok(isolated);
                }
                let rest = rest_of(pool, &plane);
                if rest.len() < cfg.min_table_points as usize {
                    break;
                }
                remaining = Some(rest);
            }
        }
        if cfg.mode == CloudMode::Scene {
            return Err(NoObject {
                reason: format!(
                    "no table plane with an object standing on it within reach (tried {} \
                     planes)",
                    counts.planes_tried
                ),
                counts,
            });
        }
        // Auto: only an object-sized cloud may be taken as one segmented object.
        // A bounding-box side over √3 × the limit exceeds it along some
        // principal axis too, so the PCA is only run when it can decide.
        let box_side = bb_lo
            .iter()
            .zip(&bb_hi)
            .map(|(l, h)| (h - l) as f64)
            .fold(0.0, f64::max);
        let extent = if box_side > 3f64.sqrt() * cfg.max_object_extent_m {
            box_side
        } else {
            extent_of(&valid.iter().map(at).collect::<Vec<_>>())
        };
        if extent > cfg.max_object_extent_m {
            return Err(NoObject {
                reason: format!(
                    "no table plane with an object standing on it within reach (tried {} \
                     planes), and the cloud spans {extent:.2} m, more than isolate.max_object_extent_m = {} \
                     m, so it is not one segmented object",
                    counts.planes_tried, cfg.max_object_extent_m
                ),
                counts,
            });
        }
    }

    // One segmented object: cluster and keep the selected cluster.
    let points: Vec<Point3<f64>> = valid.iter().map(at).collect();
    let voxels = voxel_grid(&points, cfg.voxel_size_m);
    let clusters = euclidean_clusters(&voxels, cfg.cluster_tolerance_m);
    let candidates: Vec<&Vec<usize>> = clusters
        .iter()
        .filter(|c| is_object_sized(c, &voxels, cfg))
        .collect();
    counts.voxels = voxels.len();
    counts.clusters = clusters.len();
    match select(&candidates, &voxels, &origin, &axis, config).split_first() {
        Some((target, others)) => Ok(finish(
            Segmentation::Segmented,
            None,
            target,
            others,
            &voxels,
            counts,
            cfg.voxel_size_m,
        )),
        None => Err(NoObject {
            reason: format!(
                "no object-sized cluster: {} clusters, none with at least {} voxels and an \
                 extent from {} to {} m",
                clusters.len(),
                cfg.min_cluster_points,
                cfg.min_object_extent_m,
                cfg.max_object_extent_m
            ),
            counts,
        }),
    }
}

/// Wide planes among the points over the table — walls, a cupboard's side
/// past it — taken out before the voxel grid, where the points over the
/// table are estimated (on the RANSAC sample) at `isolate.wall_points` or
/// more.
///
/// Up to three planes are found by RANSAC on the sample's points over the
/// table, each holding a quarter of them or more; those within 30° of
/// upright and spanning, in the sample, more than `max_object_extent_m`
/// are kept. As the cloud is classified, the points
/// within the RANSAC threshold of one are binned in cells of
/// `cluster_tolerance_m` / 2 on it; then a 4-connected patch of cells
/// wider than `max_object_extent_m` is a wall — no object-sized cluster
/// holds it — and its points become obstacles, one point (the cell's
/// centre) per cell. Smaller patches (an object's face in a wall's plane,
/// a box's side) stay, and where no patch is wide the points over the
/// table are left as they were, in their order.
#[derive(Default)]
struct Walls {
    planes: Vec<WallPlane>,
    /// The binned points, set apart: each with how many points over the
    /// table were kept before it, its plane and its cell.
    binned: Vec<(Point3<f64>, u32, u8, u32)>,
    /// Cell side [m].
    cell: f64,
    /// Cells along a side of every plane's square.
    side: usize,
    /// Cells a metre, 1 / `cell`.
    per_m: f64,
    /// Distance from a plane within which a point is binned on it [m].
    band: f64,
}

/// One plane's cells: a square of side 2 × reach, centred where the sensor
/// is over the plane, so that every point in reach falls in it.
struct WallPlane {
    plane: Plane,
    u: Vector3<f64>,
    v: Vector3<f64>,
    /// The square's corner in (u, v) [m].
    corner: [f64; 2],
    /// 0 empty, 1 holds points, 2 seen by the flood fill, 3 a wall's.
    cells: Vec<u8>,
    /// The occupied cells' bounds, (s, t) from and to.
    lo: [usize; 2],
    hi: [usize; 2],
}

/// |cos| of the angle between a wall's normal and the table's, at most:
/// walls within 30° of upright.
const UPRIGHT_COS: f64 = 0.5;

/// Most cells a plane's square may have (a byte each).
const MAX_WALL_CELLS: usize = 1 << 20;

impl Walls {
    fn find(
        sample_over: &[Point3<f64>],
        table: &Plane,
        origin: &Point3<f64>,
        reach: f64,
        cfg: &IsolateConfig,
    ) -> Self {
        const MAX_WALLS: usize = 3;
        // Its own random sequence: the planes tried for the table after
        // this one are the same with walls looked for as without.
        let mut rng = SplitMix64::new(cfg.ransac_seed.rotate_left(32));
        let cell = cfg.cluster_tolerance_m / 2.0;
        let side = (2.0 * reach / cell).ceil() as usize + 1;
        let mut walls = Self {
            cell,
            side,
            per_m: 1.0 / cell,
            band: cfg.ransac_threshold_m,
            ..Self::default()
        };
        if side.saturating_mul(side) > MAX_WALL_CELLS {
            return walls;
        }
        let mut rest = sample_over.to_vec();
        let least = sample_over.len().div_ceil(4).max(3);
        for _ in 0..MAX_WALLS {
            if rest.len() < least {
                break;
            }
            let Some((plane, on)) = ransac_plane(
                &rest,
                cfg.ransac_threshold_m,
                cfg.ransac_iterations,
                usize::MAX,
                None,
                &mut rng,
            ) else {
                break;
            };
            if on < least {
                break;
            }
            // Walls stand: a plane near level over the table is a shelf, a
            // tray, a box's top or the far table's noise, and a small
            // object's points may lie within the band of it.
            let upright = plane.normal.dot(&table.normal).abs() <= UPRIGHT_COS;
            // Along the table and up, for a wall.
            let u = table
                .normal
                .cross(&plane.normal)
                .try_normalize(1e-6)
                .unwrap_or_else(|| any_orthogonal(&plane.normal));
            let v = plane.normal.cross(&u);
            let on_plane = |p: &&Point3<f64>| plane.distance(p).abs() <= cfg.ransac_threshold_m;
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for p in rest.iter().filter(on_plane) {
                let st = [u.dot(&p.coords), v.dot(&p.coords)];
                for k in 0..2 {
                    lo[k] = lo[k].min(st[k]);
                    hi[k] = hi[k].max(st[k]);
                }
            }
            rest.retain(|p| !on_plane(&p));
            // Kept where upright and wider in the sample than an object:
            // a box's face, seen whole in the sample, is no wall (with half
            // an object, the planes kept on learn0 cost 0.5 ms and held no
            // wall).
            if !upright || (hi[0] - lo[0]).max(hi[1] - lo[1]) <= cfg.max_object_extent_m {
                continue;
            }
            let centre = [u.dot(&origin.coords), v.dot(&origin.coords)];
            walls.planes.push(WallPlane {
                plane,
                u,
                v,
                corner: [centre[0] - reach, centre[1] - reach],
                cells: vec![0; side * side],
                lo: [side; 2],
                hi: [0; 2],
            });
        }
        walls
    }

    /// Sets `p` apart when it lies on one of the planes (and says so);
    /// `kept` points over the table were kept before it.
    #[inline]
    fn bin(&mut self, p: &Point3<f64>, kept: usize) -> bool {
        !self.planes.is_empty() && self.bin_on_planes(p, kept)
    }

    fn bin_on_planes(&mut self, p: &Point3<f64>, kept: usize) -> bool {
        let n = self.side;
        for (k, w) in self.planes.iter_mut().enumerate() {
            if w.plane.distance(p).abs() > self.band {
                continue;
            }
            let s = (((w.u.dot(&p.coords) - w.corner[0]) * self.per_m) as usize).min(n - 1);
            let t = (((w.v.dot(&p.coords) - w.corner[1]) * self.per_m) as usize).min(n - 1);
            w.lo = [w.lo[0].min(s), w.lo[1].min(t)];
            w.hi = [w.hi[0].max(s), w.hi[1].max(t)];
            let c = s + n * t;
            w.cells[c] = 1;
            self.binned.push((*p, kept as u32, k as u8, c as u32));
            return true;
        }
        false
    }

    /// Marks the wide patches, puts the other binned points back into
    /// `above` where they were, and returns the walls' cells as obstacle
    /// points.
    fn settle(&mut self, above: &mut Vec<Point3<f64>>, cfg: &IsolateConfig) -> Vec<Point3<f64>> {
        let mut obstacles = Vec::new();
        let mut stack = Vec::new();
        let mut patch = Vec::new();
        // The points of a patch's end cells may lie at their inner edges.
        let wide =
            |lo: usize, hi: usize| hi.saturating_sub(lo).saturating_sub(1) as f64 * self.cell;
        for w in &mut self.planes {
            if wide(w.lo[0], w.hi[0]).max(wide(w.lo[1], w.hi[1])) <= cfg.max_object_extent_m {
                continue;
            }
            let n = self.side;
            for t0 in w.lo[1]..=w.hi[1] {
                for start in t0 * n + w.lo[0]..=t0 * n + w.hi[0] {
                    if w.cells[start] != 1 {
                        continue;
                    }
                    w.cells[start] = 2;
                    stack.push(start);
                    patch.clear();
                    let (mut lo, mut hi) = ([n; 2], [0; 2]);
                    while let Some(c) = stack.pop() {
                        patch.push(c);
                        let (s, t) = (c % n, c / n);
                        lo = [lo[0].min(s), lo[1].min(t)];
                        hi = [hi[0].max(s), hi[1].max(t)];
                        let next = [
                            (s > 0).then(|| c - 1),
                            (s + 1 < n).then(|| c + 1),
                            (t > 0).then(|| c - n),
                            (t + 1 < n).then(|| c + n),
                        ];
                        for m in next.into_iter().flatten() {
                            if w.cells[m] == 1 {
                                w.cells[m] = 2;
                                stack.push(m);
                            }
                        }
                    }
                    if wide(lo[0], hi[0]).max(wide(lo[1], hi[1])) <= cfg.max_object_extent_m {
                        continue;
                    }
                    for &c in &patch {
                        w.cells[c] = 3;
                        let (s, t) = ((c % n) as f64 + 0.5, (c / n) as f64 + 0.5);
                        let (a, b) = (w.corner[0] + s * self.cell, w.corner[1] + t * self.cell);
                        // The cell's centre, on the plane.
                        let q = w.u * a + w.v * b + w.plane.normal.into_inner() * w.plane.offset;
                        obstacles.push(Point3::from(q));
                    }
                }
            }
        }
        let back: Vec<(Point3<f64>, usize)> = self
            .binned
            .iter()
            .filter(|(_, _, k, c)| self.planes[*k as usize].cells[*c as usize] != 3)
            .map(|(p, kept, _, _)| (*p, *kept as usize))
            .collect();
        if !back.is_empty() {
            let mut all = Vec::with_capacity(above.len() + back.len());
            let mut j = 0;
            for (p, kept) in back {
                all.extend_from_slice(&above[j..kept]);
                j = kept;
                all.push(p);
            }
            all.extend_from_slice(&above[j..]);
            *above = all;
        }
        obstacles
    }
}

fn finish(
    segmentation: Segmentation,
    table: Option<Table>,
    target: &[usize],
    others: &[&Vec<usize>],
    voxels: &[(Point3<f64>, u64)],
    mut counts: IsolateCounts,
    voxel_size_m: f64,
) -> Isolated {
    let mut in_target = vec![false; voxels.len()];
    for &i in target {
        in_target[i] = true;
    }
    let object: Vec<Point3<f64>> = target.iter().map(|&i| voxels[i].0).collect();
    let obstacles = voxels
        .iter()
        .zip(&in_target)
        .filter(|(_, t)| !**t)
        .map(|(v, _)| v.0)
        .collect();
    counts.object_voxels = object.len();
    Isolated {
        segmentation,
        table,
        object,
        obstacles,
        others: others
            .iter()
            .map(|c| c.iter().map(|&i| voxels[i].0).collect())
            .collect(),
        table_margin_m: 0.0,
        counts,
        target_keys: target.iter().map(|&i| voxels[i].1).collect(),
        voxel_size_m,
    }
}

/// Extents along the principal axes [m], largest first.
fn extents_of(points: &[Point3<f64>]) -> [f64; 3] {
    let Some(pc) = principal(points) else {
        return [0.0; 3];
    };
    pc.axes.map(|a| {
        let (lo, hi) = points
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                let t = a.dot(&(p - pc.centroid));
                (lo.min(t), hi.max(t))
            });
        hi - lo
    })
}

fn extent_of(points: &[Point3<f64>]) -> f64 {
    extents_of(points).iter().copied().fold(0.0, f64::max)
}

/// Whether the table under a cluster's centroid is hidden from the sensor
/// by the cluster itself: then a cluster seen only from above (a can's lid,
/// its sides too steep to return) may stand on the table unseen.
fn foot_hidden(
    cluster: &[usize],
    voxels: &[(Point3<f64>, u64)],
    plane: &Plane,
    origin: &Point3<f64>,
    cfg: &IsolateConfig,
) -> bool {
    let c = cluster_centroid(cluster, voxels);
    let foot = c - plane.normal.as_ref() * plane.distance(&c);
    let ray = foot - origin;
    let len = ray.norm();
    if len < 1e-9 {
        return false;
    }
    let dir = ray / len;
    let near = 1.5 * cfg.voxel_size_m;
    cluster.iter().any(|&i| {
        let v = voxels[i].0 - origin;
        let t = v.dot(&dir);
        t > 0.0 && t < len && (v - dir * t).norm() <= near
    })
}

/// How many of a floating cluster's voxels must lie over a lower point of a
/// standing cluster for it to join that cluster. A stereo cloud's veil of
/// depth noise hovering 1–3 cm beyond a mug's rim touched it with 2 of its
/// 26 voxels and, joined, made the mug 1.2 cm taller and 1.2 cm longer and
/// ungraspable (`table_scene_mug_stereo_textured`); a teddy's head over its
/// body touches with 100 and more, bottle tops over their split sides with
/// 11 and more.
const MIN_OVERHANG_CONTACT: usize = 5;

/// Clusters that do not stand on the table, each joined to the standing
/// cluster with the most of its points over a lower point of that cluster
/// (within `cluster_tolerance_m` across the table), at least
/// [`MIN_OVERHANG_CONTACT`] of them; see
/// [`IsolateConfig::merge_overhangs`]. Largest first again.
fn merge_overhangs(
    mut clusters: Vec<Vec<usize>>,
    voxels: &[(Point3<f64>, u64)],
    plane: &Plane,
    cfg: &IsolateConfig,
) -> Vec<Vec<usize>> {
    let u = super::geom::any_orthogonal(plane.normal.as_ref());
    let v = plane.normal.cross(&u);
    let cell = cfg.cluster_tolerance_m;
    let across = |p: &Point3<f64>| (p.coords.dot(&u), p.coords.dot(&v));
    let lowest = |c: &[usize]| {
        c.iter()
            .map(|&i| plane.distance(&voxels[i].0))
            .fold(f64::INFINITY, f64::min)
    };
    let gap = cfg.ransac_threshold_m + cfg.support_gap_m;
    let standing: Vec<bool> = clusters.iter().map(|c| lowest(c) <= gap).collect();
    if standing.iter().all(|&s| s) || !standing.iter().any(|&s| s) {
        return clusters;
    }
    // The standing clusters' points in cells of the tolerance across the table.
    let key = |(a, b): (f64, f64)| (floor_i64(a / cell), floor_i64(b / cell));
    // Each point: its cluster, its height over the table, where it is across.
    type Below = (usize, f64, (f64, f64));
    let mut grid: FxHashMap<(i64, i64), Vec<Below>> = FxHashMap::default();
    for (k, c) in clusters.iter().enumerate().filter(|(k, _)| standing[*k]) {
        for &i in c {
            let p = &voxels[i].0;
            let at = across(p);
            grid.entry(key(at))
                .or_default()
                .push((k, plane.distance(p), at));
        }
    }
    let mut into: Vec<Option<usize>> = vec![None; clusters.len()];
    for (f, c) in clusters.iter().enumerate().filter(|(k, _)| !standing[*k]) {
        let mut votes: FxHashMap<usize, usize> = FxHashMap::default();
        for &i in c {
            let p = &voxels[i].0;
            let (h, at) = (plane.distance(p), across(p));
            let (ka, kb) = key(at);
            let mut under: Option<usize> = None;
            'cells: for da in -1..=1 {
                for db in -1..=1 {
                    for &(s, hs, bt) in grid.get(&(ka + da, kb + db)).into_iter().flatten() {
                        let d2 = (at.0 - bt.0).powi(2) + (at.1 - bt.1).powi(2);
                        if hs < h && d2 <= cell * cell {
                            under = Some(s);
                            break 'cells;
                        }
                    }
                }
            }
            if let Some(s) = under {
                *votes.entry(s).or_default() += 1;
            }
        }
        into[f] = votes
            .into_iter()
            .filter(|&(_, n)| n >= MIN_OVERHANG_CONTACT)
            .max_by_key(|&(s, n)| (n, std::cmp::Reverse(s)))
            .map(|(s, _)| s);
    }
    for f in 0..clusters.len() {
        if let Some(s) = into[f] {
            let moved = std::mem::take(&mut clusters[f]);
            clusters[s].extend(moved);
        }
    }
    clusters.retain(|c| !c.is_empty());
    for c in &mut clusters {
        c.sort_unstable();
    }
    clusters.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    clusters
}

fn within_reach(
    cluster: &[usize],
    voxels: &[(Point3<f64>, u64)],
    origin: &Point3<f64>,
    cfg: &IsolateConfig,
) -> bool {
    (cluster_centroid(cluster, voxels) - origin).norm() <= cfg.max_object_distance_m
}

/// The mean of a cluster's voxel centroids.
fn cluster_centroid(cluster: &[usize], voxels: &[(Point3<f64>, u64)]) -> Point3<f64> {
    let n = cluster.len().max(1) as f64;
    Point3::from(
        cluster
            .iter()
            .map(|&i| voxels[i].0.coords)
            .sum::<Vector3<f64>>()
            / n,
    )
}

fn is_object_sized(cluster: &[usize], voxels: &[(Point3<f64>, u64)], cfg: &IsolateConfig) -> bool {
    if cluster.len() < cfg.min_cluster_points as usize {
        return false;
    }
    let pts: Vec<Point3<f64>> = cluster.iter().map(|&i| voxels[i].0).collect();
    let e = extents_of(&pts);
    let outline = if cfg.outline_extent {
        cfg.voxel_size_m
    } else {
        0.0
    };
    e[0] <= cfg.max_object_extent_m && e[1] + outline >= cfg.min_object_extent_m
}

/// The candidates in `target.select` order, at most `target.candidates`.
fn select<'a>(
    candidates: &[&'a Vec<usize>],
    voxels: &[(Point3<f64>, u64)],
    origin: &Point3<f64>,
    axis: &Unit<Vector3<f64>>,
    config: &PlannerConfig,
) -> Vec<&'a Vec<usize>> {
    let score = |c: &Vec<usize>| -> f64 {
        let d = cluster_centroid(c, voxels) - origin;
        match config.target.select {
            // Distance to the optical axis as a line, so a viewpoint whose
            // rotation flips the axis (PCL's `0 1 0 0`) picks the same object.
            TargetSelect::NearestOpticalAxis => (d - axis.as_ref() * d.dot(axis)).norm(),
            TargetSelect::NearestSensor => d.norm(),
            TargetSelect::Largest => -(c.len() as f64),
        }
    };
    let mut scored: Vec<(f64, &'a Vec<usize>)> =
        candidates.iter().map(|c| (score(c), *c)).collect();
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    scored
        .into_iter()
        .take(config.target.candidates.max(1) as usize)
        .map(|(_, c)| c)
        .collect()
}

/// Packs a voxel index triple into one key (21 bits per axis).
#[inline]
fn voxel_key(p: &Point3<f64>, size: f64) -> u64 {
    let k = |v: f64| (floor_i64(v / size) + (1 << 20)) as u64 & 0x1F_FFFF;
    (k(p.x) << 42) | (k(p.y) << 21) | k(p.z)
}

/// Voxel-grid downsampling: the centroid of the points in each occupied cell,
/// with the cell's key. Output order is deterministic.
pub fn voxel_grid(points: &[Point3<f64>], size: f64) -> Vec<(Point3<f64>, u64)> {
    let mut cells: FxHashMap<u64, (Vector3<f64>, u32)> = FxHashMap::default();
    cells.reserve(points.len() / 4);
    let mut order: Vec<u64> = Vec::new();
    for p in points {
        let key = voxel_key(p, size);
        let e = cells.entry(key).or_insert_with(|| {
            order.push(key);
            (Vector3::zeros(), 0)
        });
        e.0 += p.coords;
        e.1 += 1;
    }
    order
        .into_iter()
        .map(|k| {
            let (sum, n) = cells[&k];
            (Point3::from(sum / n as f64), k)
        })
        .collect()
}

/// Euclidean clustering: connected components of points closer than
/// `tolerance`. Clusters are returned largest first.
///
/// Points are binned in cells of `tolerance / 2`, whose diagonal (0.87 ×
/// tolerance) is under the tolerance: all points of a cell are connected
/// without a check. Two cells up to two apart are joined when any pair of
/// their points is within the tolerance, and the pair search is skipped when
/// they already are in one cluster — so a dense object costs about one
/// lookup per neighbouring cell, not one distance per neighbouring point.
pub fn euclidean_clusters(points: &[(Point3<f64>, u64)], tolerance: f64) -> Vec<Vec<usize>> {
    let cell_size = tolerance / 2.0;
    let cell_of = |p: &Point3<f64>| {
        [
            floor_i64(p.x / cell_size),
            floor_i64(p.y / cell_size),
            floor_i64(p.z / cell_size),
        ]
    };
    let pack = |c: [i64; 3]| {
        let k = |v: i64| (v + (1 << 20)) as u64 & 0x1F_FFFF;
        (k(c[0]) << 42) | (k(c[1]) << 21) | k(c[2])
    };
    // Cells in CSR form: `members[starts[c]..starts[c + 1]]` are cell c's points.
    let mut keyed: Vec<(u64, u32)> = points
        .iter()
        .enumerate()
        .map(|(i, (p, _))| (pack(cell_of(p)), i as u32))
        .collect();
    keyed.sort_unstable();
    let mut cell_coords: Vec<[i64; 3]> = Vec::new();
    let mut starts: Vec<u32> = Vec::new();
    for (k, &(key, i)) in keyed.iter().enumerate() {
        if k == 0 || keyed[k - 1].0 != key {
            cell_coords.push(cell_of(&points[i as usize].0));
            starts.push(k as u32);
        }
    }
    starts.push(keyed.len() as u32);
    let members = |c: usize| {
        keyed[starts[c] as usize..starts[c + 1] as usize]
            .iter()
            .map(|&(_, i)| i as usize)
    };

    let mut parent: Vec<u32> = (0..cell_coords.len() as u32).collect();
    fn find(parent: &mut [u32], mut i: u32) -> u32 {
        while parent[i as usize] != i {
            parent[i as usize] = parent[parent[i as usize] as usize];
            i = parent[i as usize];
        }
        i
    }
    // Cells are in key order — x, then y, then z — so each (x, y) column's
    // cells are one run sorted by z, and the columns come in key order too.
    // A column's neighbour (x + dx, y + dy) therefore only moves forward as
    // the columns are walked: one cursor per offset finds it without a hash
    // lookup (13 neighbouring columns instead of 62 neighbouring cells).
    let column = |x: i64, y: i64| pack([x, y, 0]);
    let mut columns: Vec<(u64, Range<usize>)> = Vec::new();
    for (c, &[x, y, _]) in cell_coords.iter().enumerate() {
        match columns.last_mut() {
            Some((key, run)) if *key == column(x, y) => run.end = c + 1,
            _ => columns.push((column(x, y), c..c + 1)),
        }
    }
    // Half of the stencil: each pair of cells once.
    const OFFSETS: [(i64, i64); 13] = [
        (0, 0),
        (0, 1),
        (0, 2),
        (1, -2),
        (1, -1),
        (1, 0),
        (1, 1),
        (1, 2),
        (2, -2),
        (2, -1),
        (2, 0),
        (2, 1),
        (2, 2),
    ];
    let mut cursors = [0usize; OFFSETS.len()];
    let tol2 = tolerance * tolerance;
    for (_, own) in &columns {
        let [x, y, _] = cell_coords[own.start];
        let mut neighbours: [Option<Range<usize>>; OFFSETS.len()] = Default::default();
        for (n, &(dx, dy)) in OFFSETS.iter().enumerate() {
            let key = column(x + dx, y + dy);
            let cursor = &mut cursors[n];
            while *cursor < columns.len() && columns[*cursor].0 < key {
                *cursor += 1;
            }
            neighbours[n] = columns
                .get(*cursor)
                .filter(|(k, _)| *k == key)
                .map(|(_, run)| run.clone());
        }
        for c in own.clone() {
            let z = cell_coords[c][2];
            for (n, run) in neighbours.iter().enumerate() {
                let Some(run) = run else { continue };
                let cells = &cell_coords[run.clone()];
                let lowest = if n == 0 { z + 1 } else { z - 2 };
                let first = cells.partition_point(|cc| cc[2] < lowest);
                for (k, cc) in cells.iter().enumerate().skip(first) {
                    if cc[2] > z + 2 {
                        break;
                    }
                    let o = (run.start + k) as u32;
                    let (a, b) = (find(&mut parent, c as u32), find(&mut parent, o));
                    if a == b {
                        continue;
                    }
                    let close = members(c).any(|i| {
                        members(o as usize)
                            .any(|j| (points[i].0 - points[j].0).norm_squared() <= tol2)
                    });
                    if close {
                        parent[a.max(b) as usize] = a.min(b);
                    }
                }
            }
        }
    }
    let mut by_root: FxHashMap<u32, Vec<usize>> = FxHashMap::default();
    for c in 0..cell_coords.len() {
        let r = find(&mut parent, c as u32);
        by_root.entry(r).or_default().extend(members(c));
    }
    let mut clusters: Vec<Vec<usize>> = by_root.into_values().collect();
    for c in &mut clusters {
        c.sort_unstable();
    }
    clusters.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    clusters
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::geom::SplitMix64;

    /// A table (z = 0) seen from 0.55 m over its near edge, a wall along
    /// y = 0.62 from x = −0.45 to 0.05, a 4 cm cube at (0, 0.3) and a 6 cm
    /// box 15 cm past the wall's end with its back face in the wall's plane.
    fn table_by_a_wall() -> PointCloud {
        let mut pts: Vec<[f32; 3]> = Vec::new();
        let mut add = |p: [f64; 3]| pts.push(p.map(|c| c as f32));
        for (x, y) in grid((-0.4, 0.4), (0.0, 0.6), 0.003) {
            add([x, y, 0.0]);
        }
        for (x, z) in grid((-0.45, 0.05), (0.003, 0.45), 0.003) {
            add([x, 0.62, z]);
        }
        for (lo, hi) in [
            ([-0.02, 0.28, 0.0], [0.02, 0.32, 0.04]),
            ([0.2, 0.56, 0.0], [0.26, 0.62, 0.06]),
        ] {
            for (a, b) in grid((lo[0], hi[0]), (lo[1], hi[1]), 0.002) {
                add([a, b, hi[2]]);
            }
            for (a, c) in grid((lo[0], hi[0]), (0.002, hi[2]), 0.002) {
                add([a, lo[1], c]);
                add([a, hi[1], c]);
            }
            for (b, c) in grid((lo[1], hi[1]), (0.002, hi[2]), 0.002) {
                add([lo[0], b, c]);
                add([hi[0], b, c]);
            }
        }
        seen_over_the_near_edge(pts)
    }

    /// The points of a rectangle `a` × `b` every `step`.
    fn grid(a: (f64, f64), b: (f64, f64), step: f64) -> impl Iterator<Item = (f64, f64)> {
        let (na, nb) = (((a.1 - a.0) / step) as usize, ((b.1 - b.0) / step) as usize);
        (0..=na).flat_map(move |i| {
            (0..=nb).map(move |j| (a.0 + i as f64 * step, b.0 + j as f64 * step))
        })
    }

    /// `points` of a table at z = 0 seen from 0.55 m over its near edge,
    /// looking at (0, 0.3).
    fn seen_over_the_near_edge(points: Vec<[f32; 3]>) -> PointCloud {
        let mut cloud = PointCloud::unorganized(points);
        cloud.cloud_from_sensor = Isometry3::face_towards(
            &Point3::new(0.0, -0.35, 0.55),
            &Point3::new(0.0, 0.3, 0.0),
            &Vector3::z(),
        );
        cloud
    }

    #[test]
    fn a_wall_past_the_table_is_set_aside_before_the_voxel_grid_and_stays_an_obstacle() {
        let cloud = table_by_a_wall();
        let walls = isolate(&cloud, &PlannerConfig::default(), None).unwrap();
        let mut all = PlannerConfig::default();
        all.isolate.wall_points = 0;
        let voxelised = isolate(&cloud, &all, None).unwrap();
        // The same objects: the cube, then the box whose face lies in the
        // wall's plane (a patch 6 cm wide stays).
        let sorted = |v: &[Point3<f64>]| {
            let mut v: Vec<[f64; 3]> = v.iter().map(|p| [p.x, p.y, p.z]).collect();
            v.sort_by(|a, b| a.partial_cmp(b).unwrap());
            v
        };
        let same = |a: &[Point3<f64>], b: &[Point3<f64>]| {
            assert!(
                sorted(a) == sorted(b),
                "{} points against {}",
                a.len(),
                b.len()
            )
        };
        same(&walls.object, &voxelised.object);
        assert_eq!(walls.others.len(), 1);
        assert_eq!(voxelised.others.len(), 1);
        same(&walls.others[0], &voxelised.others[0]);
        assert!(walls
            .object
            .iter()
            .all(|p| p.x.abs() < 0.03 && (p.y - 0.3).abs() < 0.03));
        // The wall's 25 000 points were never voxelised.
        assert!(
            walls.counts.voxels * 5 < voxelised.counts.voxels,
            "{} voxels against {}",
            walls.counts.voxels,
            voxelised.counts.voxels
        );
        assert_eq!(walls.counts.above_table, voxelised.counts.above_table);
        // It is still there for the hand checks: one point per 7.5 mm cell,
        // on the wall, over all of it.
        let on_wall: Vec<&Point3<f64>> = walls
            .obstacles
            .iter()
            .filter(|p| (p.y - 0.62).abs() < 0.005 && p.x < 0.06)
            .collect();
        assert!(on_wall.len() > 2500, "{} points on the wall", on_wall.len());
        let span = |f: fn(&Point3<f64>) -> f64| {
            let (lo, hi) = on_wall
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
                    (l.min(f(p)), h.max(f(p)))
                });
            hi - lo
        };
        assert!(span(|p| p.x) > 0.48 && span(|p| p.z) > 0.43);
        assert!(walls.obstacles.iter().all(|p| p.x < 0.06 || p.x > 0.19));
    }

    #[test]
    fn a_level_board_over_the_table_is_no_wall() {
        // A shelf board 0.6 × 0.25 m, 10 cm over the table: 24 000 points
        // over it, in a plane, but level; a small object's points may lie
        // within the band of such a plane. Only upright planes are walls.
        let mut pts: Vec<[f32; 3]> = Vec::new();
        let mut add = |p: [f64; 3]| pts.push(p.map(|c| c as f32));
        for (x, y) in grid((-0.4, 0.4), (0.0, 0.6), 0.003) {
            add([x, y, 0.0]);
        }
        for (x, y) in grid((-0.3, 0.3), (0.35, 0.6), 0.0025) {
            add([x, y, 0.1]);
        }
        // And a 4 cm cube on the table, its top and its side to the sensor.
        for (a, b) in grid((-0.02, 0.02), (0.0, 0.04), 0.002) {
            add([a, 0.13 + b, 0.04]);
            add([a, 0.13, b]);
        }
        let cloud = seen_over_the_near_edge(pts);
        let mut all = PlannerConfig::default();
        all.isolate.wall_points = 0;
        let counts = |config: &PlannerConfig| isolate(&cloud, config, None).unwrap().counts;
        let (walls, voxelised) = (counts(&PlannerConfig::default()), counts(&all));
        assert!(walls.above_table > 20_000, "{walls:?}");
        assert_eq!(walls, voxelised);
    }

    #[test]
    fn a_floor_under_what_the_view_looks_at_is_not_its_table() {
        // A camera 0.5 m over a table at z = 0, looking 45° down along +x;
        // the floor 0.75 m under the table, seen past its edge.
        let origin = Point3::new(0.0, 0.0, 0.5);
        let axis = Unit::new_normalize(Vector3::new(1.0, 0.0, -1.0));
        let mut rng = SplitMix64::new(3);
        let mut sample: Vec<Point3<f64>> = (0..400)
            .map(|_| Point3::new(0.3 + 0.4 * rng.unit(), 0.4 * rng.unit() - 0.2, 0.0))
            .collect();
        sample.extend(
            (0..1600).map(|_| Point3::new(1.5 + 2.0 * rng.unit(), 2.0 * rng.unit() - 1.0, -0.75)),
        );
        let cfg = IsolateConfig::default();
        let through = |z: f64| {
            Plane::through(
                &Point3::new(0.0, 0.0, z),
                &Point3::new(1.0, 0.0, z),
                &Point3::new(0.0, 1.0, z),
            )
            .unwrap()
            .facing(&origin)
        };
        assert!(under_the_view(
            &sample,
            &through(-0.75),
            &origin,
            &axis,
            &cfg
        ));
        assert!(!under_the_view(
            &sample,
            &through(0.0),
            &origin,
            &axis,
            &cfg
        ));
        // A view whose middle sees the floor itself keeps it.
        let far: Vec<Point3<f64>> = sample.iter().filter(|p| p.z < -0.5).copied().collect();
        assert!(!under_the_view(&far, &through(-0.75), &origin, &axis, &cfg));
    }

    #[test]
    fn the_table_is_kept_level_only_in_a_frame_of_the_callers() {
        let cloud = PointCloud::unorganized(vec![[0.0, 0.0, 1.0]]);
        let config = PlannerConfig::default();
        // The cloud's own frame: a camera's, whose up is not known.
        assert_eq!(table_axis(&cloud, &Isometry3::identity(), &config), None);
        // The sensor's frame, for a cloud stored turned (a PCD's VIEWPOINT).
        let turned = PointCloud {
            cloud_from_sensor: Isometry3::rotation(Vector3::x() * std::f64::consts::PI),
            ..cloud.clone()
        };
        assert_eq!(table_axis(&turned, &Isometry3::identity(), &config), None);
        // A camera looking straight down from 1 m: the world's up is the
        // optical frame's −z.
        let down = Isometry3::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, 1.0),
            nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
        let axis = table_axis(&cloud, &down, &config).expect("a pose of the caller's");
        assert!(
            (axis.up.into_inner() + Vector3::z()).norm() < 1e-9,
            "{:?}",
            axis.up
        );
        assert_eq!(axis.max_tilt_rad, config.isolate.max_table_tilt_rad);
        // π/2 takes any plane: the paper.
        assert_eq!(table_axis(&cloud, &down, &PlannerConfig::paper()), None);
    }

    #[test]
    fn a_floating_cluster_joins_the_one_under_it_only() {
        // A body on the table (0–4 cm high), a head 3 cm above its top
        // (7–9 cm: more than the tolerance away, not standing), and a
        // floating blob 20 cm to the side over nothing.
        let grid = |x0: f64, z0: f64, z1: f64| {
            let mut v = Vec::new();
            let mut z = z0;
            while z <= z1 + 1e-9 {
                for i in 0..5 {
                    for j in 0..5 {
                        v.push(Point3::new(x0 + i as f64 * 0.005, j as f64 * 0.005, z));
                    }
                }
                z += 0.005;
            }
            v
        };
        let mut pts = grid(0.0, 0.0, 0.04);
        pts.extend(grid(0.005, 0.07, 0.09));
        pts.extend(grid(0.2, 0.07, 0.09));
        let voxels: Vec<_> = pts.iter().map(|p| (*p, 0)).collect();
        let cfg = IsolateConfig::default();
        let clusters = euclidean_clusters(&voxels, cfg.cluster_tolerance_m);
        assert_eq!(clusters.len(), 3, "three Euclidean clusters");
        let table = Plane {
            normal: Vector3::z_axis(),
            offset: 0.0,
        };
        let merged = merge_overhangs(clusters, &voxels, &table, &cfg);
        assert_eq!(merged.len(), 2);
        let (body_and_head, blob) = (&merged[0], &merged[1]);
        assert_eq!(body_and_head.len(), 9 * 25 + 5 * 25);
        assert!(blob.iter().all(|&i| voxels[i].0.x >= 0.2));
    }

    #[test]
    fn clusters_split_at_the_tolerance() {
        let mut pts: Vec<Point3<f64>> = (0..20)
            .map(|i| Point3::new(i as f64 * 0.005, 0.0, 0.0))
            .collect();
        pts.extend((0..10).map(|i| Point3::new(0.2 + i as f64 * 0.005, 0.0, 0.0)));
        let with_keys: Vec<_> = pts.iter().map(|p| (*p, 0)).collect();
        let c = euclidean_clusters(&with_keys, 0.01);
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].len(), 20);
        assert_eq!(c[1].len(), 10);
    }

    /// The cell-union clustering gives the same partition as the textbook
    /// O(n²) flood fill on random scenes of blobs and scattered points.
    #[test]
    fn clusters_match_brute_force() {
        let mut rng = SplitMix64::new(11);
        for trial in 0..20 {
            let mut pts = Vec::new();
            for _ in 0..6 {
                let c = Vector3::new(rng.unit(), rng.unit(), rng.unit()) * 0.5;
                for _ in 0..60 {
                    let d = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.01;
                    pts.push((Point3::from(c + d), 0u64));
                }
            }
            for _ in 0..50 {
                pts.push((Point3::new(rng.unit(), rng.unit(), rng.unit()) * 0.5, 0));
            }
            let tol = 0.005 + 0.02 * rng.unit();
            let fast = euclidean_clusters(&pts, tol);
            // Brute force: BFS over all pairs.
            let n = pts.len();
            let mut label = vec![usize::MAX; n];
            let mut slow: Vec<Vec<usize>> = Vec::new();
            for s in 0..n {
                if label[s] != usize::MAX {
                    continue;
                }
                let id = slow.len();
                let mut stack = vec![s];
                label[s] = id;
                let mut members = Vec::new();
                while let Some(i) = stack.pop() {
                    members.push(i);
                    for j in 0..n {
                        if label[j] == usize::MAX && (pts[i].0 - pts[j].0).norm() <= tol {
                            label[j] = id;
                            stack.push(j);
                        }
                    }
                }
                members.sort_unstable();
                slow.push(members);
            }
            let mut a = fast.clone();
            let mut b = slow;
            a.sort();
            b.sort();
            assert_eq!(a, b, "trial {trial}, tolerance {tol}");
        }
    }

    #[test]
    fn a_brick_one_centimetre_wide_is_object_sized_by_its_outline() {
        // The top of a brick 30 × 10 mm, seen 1 mm apart, at three offsets
        // against the 4 mm voxel grid: its voxels' centroids span 7–8 mm
        // across it, under the least extent of 1 cm.
        let cfg = IsolateConfig::default();
        assert_eq!((cfg.min_object_extent_m, cfg.voxel_size_m), (0.01, 0.004));
        for offset in [0.0003, 0.0011, 0.0027] {
            let top: Vec<Point3<f64>> = (0..=30)
                .flat_map(|i| {
                    (0..=10).map(move |j| {
                        Point3::new(i as f64 * 0.001, offset + j as f64 * 0.001, 0.011)
                    })
                })
                .collect();
            let voxels = voxel_grid(&top, cfg.voxel_size_m);
            let cluster: Vec<usize> = (0..voxels.len()).collect();
            assert!(cluster.len() >= cfg.min_cluster_points as usize);
            let pts: Vec<Point3<f64>> = voxels.iter().map(|v| v.0).collect();
            let across = extents_of(&pts)[1];
            assert!(across < cfg.min_object_extent_m, "{offset}: {across}");
            assert!(is_object_sized(&cluster, &voxels, &cfg), "{offset}");
            let centroids = IsolateConfig {
                outline_extent: false,
                ..cfg.clone()
            };
            assert!(!is_object_sized(&cluster, &voxels, &centroids), "{offset}");
        }
    }

    #[test]
    fn voxel_grid_averages_cells() {
        let pts = [
            Point3::new(0.001, 0.001, 0.001),
            Point3::new(0.003, 0.003, 0.003),
            Point3::new(0.011, 0.0, 0.0),
        ];
        let v = voxel_grid(&pts, 0.01);
        assert_eq!(v.len(), 2);
        assert!((v[0].0 - Point3::new(0.002, 0.002, 0.002)).norm() < 1e-12);
    }
}
