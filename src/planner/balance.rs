//! Stages F and G — force balance (paper §II.F–G, eq. 3), in the object frame.
//!
//! F: slide a window of the hand's width along Y over contiguous graspable
//! rows; fit a line to each side (x regressed on y — the sides run along Y,
//! so this is well conditioned where the paper's y = kx + b is not); the
//! score is δ, the angle between the two lines, plus a small tie-break
//! towards the object's centre. Windows are ranked by score.
//!
//! G: for a window, the 3-D boundary points of each side (within
//! `boundary_band_m` of that row's extreme), their mean z (Z1, Z2); the
//! window passes when |Z1 − Z2| < Z_max.
//!
//! Then the hand is placed and checked: the TCP (midway between the pad
//! centres) at the window's centre, its pads closing along X; the palm stops
//! `clearance_m` in front of the nearest object point in the window, and the
//! pads must still reach the silhouette depth (Z1 + Z2)/2. The fingers' swept
//! volume from the pre-grasp pose must stay above the table and free of other
//! points.

use std::ops::Range;

use nalgebra::{Isometry3, Point3, Vector3};

use super::config::PlannerConfig;
use super::contour::{Contour, Row};
use super::geom::{Plane, SideLine};
use super::zone::Zone;

/// One window of the hand's width over graspable rows.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Window {
    /// Contour rows covered.
    pub rows: Range<usize>,
    /// Centre of the window along Y (object frame) [m].
    pub y_center_m: f64,
    pub left: SideLine,
    pub right: SideLine,
    /// δ: angle between the two fitted side lines [rad].
    pub delta_rad: f64,
    /// The larger angle between a side line and Y [rad]: parallel sides
    /// that both slant meet the pads at that angle.
    pub slant_rad: f64,
    /// Ranking score: δ plus the centre tie-break [rad].
    pub score: f64,
    /// Widest row in the window [m].
    pub width_max_m: f64,
    /// Mean x of the window's row centres [m].
    pub x_center_m: f64,
}

/// Stage F: all windows over `zone`, best (lowest score) first.
pub fn windows(contour: &Contour, zone: &Zone, config: &PlannerConfig) -> Vec<Window> {
    let step = contour.step;
    let k = (config.gripper.hand_width_m / step + 1e-9).floor() as usize + 1;
    let mut out = Vec::new();
    for run in &zone.runs {
        // Each window: its rows, and the pads' centre along Y where it is
        // not the rows' middle. A run shorter than the hand is one window
        // (`search.short_runs`) when the pads can close on it alone: see
        // [`short_run`].
        let mut spans: Vec<(Range<usize>, Option<f64>)> = Vec::new();
        if run.len() >= k {
            spans.extend((run.start..=run.end - k).map(|s| (s..s + k, None)));
            if config.search.overhang_ends {
                spans.extend(overhanging(contour, run, k));
            }
        } else if config.search.short_runs && run.len() >= 3 {
            let Some((span, centre)) = short_run(contour, run, config) else {
                continue;
            };
            spans.push((span, Some(centre)));
        } else {
            continue;
        }
        for (span, centre) in spans {
            let rows = &contour.rows[span.clone()];
            let measured: Vec<_> = rows.iter().filter(|r| !r.bridged).collect();
            if measured.len() < 3 {
                continue;
            }
            let (Some(left), Some(right)) = (
                side_line(&measured, false, config),
                side_line(&measured, true, config),
            ) else {
                continue;
            };
            let delta_rad = (left.angle_rad() - right.angle_rad()).abs();
            let slant_rad = left.angle_rad().abs().max(right.angle_rad().abs());
            let y_center_m = centre.unwrap_or_else(|| middle_y(rows));
            let width_max_m = rows.iter().map(|r| r.width()).fold(0.0, f64::max);
            let x_center_m =
                rows.iter().map(|r| (r.left + r.right) / 2.0).sum::<f64>() / rows.len() as f64;
            out.push(Window {
                rows: span,
                y_center_m,
                left,
                right,
                delta_rad,
                slant_rad,
                score: delta_rad
                    + config.search.center_weight_rad_per_m * y_center_m.abs()
                    + config.search.slant_weight * slant_rad,
                width_max_m,
                x_center_m,
            });
        }
    }
    out.sort_by(|a, b| {
        a.score
            .total_cmp(&b.score)
            .then(a.rows.start.cmp(&b.rows.start))
    });
    out
}

/// One side's line over `rows` (x regressed on y; the +X side when
/// `right`): with `search.contact_rows`, over the rows within
/// `search.contact_band_m` of the side's outermost when they span at least
/// `search.contact_min_span_m` along Y (a duck's beak and tail tips do not,
/// a T's bar does).
fn side_line(rows: &[&Row], right: bool, config: &PlannerConfig) -> Option<SideLine> {
    let x = |r: &Row| if right { r.right } else { r.left };
    let outward = |r: &Row| if right { r.right } else { -r.left };
    let fit = |rows: &[&Row]| {
        let ys: Vec<f64> = rows.iter().map(|r| r.y).collect();
        let xs: Vec<f64> = rows.iter().map(|r| x(r)).collect();
        SideLine::fit(&ys, &xs)
    };
    if config.search.contact_rows {
        let top = rows
            .iter()
            .map(|r| outward(r))
            .fold(f64::NEG_INFINITY, f64::max);
        let touching: Vec<&Row> = rows
            .iter()
            .copied()
            .filter(|r| outward(r) >= top - config.search.contact_band_m)
            .collect();
        let span = touching.last().map_or(0.0, |l| l.y) - touching.first().map_or(0.0, |f| f.y);
        if touching.len() >= 2 && span >= config.search.contact_min_span_m - 1e-9 {
            return fit(&touching);
        }
    }
    fit(rows)
}

/// Stage G's figures for one window.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Xoz {
    /// Mean z of the left boundary points (over the common band, or the
    /// end of their range nearest the right's when there is none) [m].
    pub z1_m: f64,
    /// The same for the right boundary points [m].
    pub z2_m: f64,
    /// |Z1 − Z2| [m].
    pub z_diff_m: f64,
    /// Largest z of any object point in the window: its front [m].
    pub z_front_m: f64,
    /// Where the sides are widest: per side, the mean z of the points within
    /// [`CONTACT_BAND_M`] of the row's extreme, the shallower side's [m]. The
    /// pads touch a curved side there.
    pub z_contact_m: f64,
    pub left_points: usize,
    pub right_points: usize,
}

/// How near a row's extreme a point counts as where the pad touches [m].
pub const CONTACT_BAND_M: f64 = 0.003;

/// Stage G: boundary depths of `window` from object-frame `points`. With
/// `common_band`, each side's mean is taken over the depths both sides were
/// seen at, and where they were seen at no common depth, the gap between
/// the two sides' depth ranges.
pub fn xoz(
    window: &Window,
    contour: &Contour,
    points: &[Point3<f64>],
    band: f64,
    common_band: bool,
) -> Option<Xoz> {
    let (mut left, mut right) = (Vec::new(), Vec::new());
    let (mut touch_left, mut touch_right) = ((0.0, 0usize), (0.0, 0usize));
    let mut z_front = f64::NEG_INFINITY;
    for p in points {
        let Some(n) = contour.row_index(p.y) else {
            continue;
        };
        if !window.rows.contains(&n) {
            continue;
        }
        z_front = z_front.max(p.z);
        let row = &contour.rows[n];
        if p.x <= row.left + band {
            left.push(p.z);
        }
        if p.x >= row.right - band {
            right.push(p.z);
        }
        if p.x <= row.left + CONTACT_BAND_M {
            touch_left = (touch_left.0 + p.z, touch_left.1 + 1);
        }
        if p.x >= row.right - CONTACT_BAND_M {
            touch_right = (touch_right.0 + p.z, touch_right.1 + 1);
        }
    }
    if left.is_empty() || right.is_empty() {
        return None;
    }
    let (n1, n2) = (left.len(), right.len());
    let range = |v: &[f64]| {
        v.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), z| {
                (lo.min(*z), hi.max(*z))
            })
    };
    let mean_within = |v: &[f64], lo: f64, hi: f64| {
        let (s, n) = v
            .iter()
            .filter(|z| (lo..=hi).contains(*z))
            .fold((0.0, 0usize), |(s, n), z| (s + z, n + 1));
        (n > 0).then(|| s / n as f64)
    };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let ((lo1, hi1), (lo2, hi2)) = (range(&left), range(&right));
    // The band both sides were seen in, give or take 2 mm of depth noise (a
    // box's far side may be seen at its top edge only: a band of width 0).
    let (lo, hi) = (lo1.max(lo2) - 0.002, hi1.min(hi2) + 0.002);
    // Both sides need points in the common band. Seen at no common depth
    // (the far face of a box from above at its top edge only, the near one
    // below its rim), the two ends that come nearest: how far apart the
    // sides were seen, as the pads' contact check measures it.
    let (z1, z2) = if !common_band {
        (mean(&left), mean(&right))
    } else if lo > hi {
        if lo1 > hi2 {
            (lo1, hi2)
        } else {
            (hi1, lo2)
        }
    } else {
        // Ranges 2–4 mm apart meet within the noise allowance, yet one side
        // has no point in the band: the plain means, as before the gap.
        mean_within(&left, lo, hi)
            .zip(mean_within(&right, lo, hi))
            .unwrap_or_else(|| (mean(&left), mean(&right)))
    };
    let touch = |(s, n): (f64, usize), fallback: f64| if n > 0 { s / n as f64 } else { fallback };
    let z_contact = touch(touch_left, z1).max(touch(touch_right, z2));
    Some(Xoz {
        z1_m: z1,
        z2_m: z2,
        z_diff_m: (z1 - z2).abs(),
        z_front_m: z_front,
        z_contact_m: z_contact,
        left_points: n1,
        right_points: n2,
    })
}

/// Why a window was not taken.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "verdict", rename_all = "snake_case")]
pub enum Verdict {
    Accepted,
    /// Stage F: δ above `search.max_delta_rad`.
    NotParallel {
        delta_rad: f64,
    },
    /// Parallel, but both sides slant from Y by more than
    /// `search.max_slant_rad`: the pads would meet them at a slant and slide.
    Slanted {
        slant_rad: f64,
    },
    /// Stage G: |Z1 − Z2| ≥ Z_max.
    XozFailed {
        z_diff_m: f64,
    },
    /// No boundary point on one side.
    NoBoundary,
    /// The object bulges towards the sensor more than the fingers are long.
    FingersTooShort {
        needed_m: f64,
    },
    /// A pad would close from where the sensor could not see: behind the
    /// object along the view rays, or nearer the sensor than its least
    /// range (`approach.occlusion_check`).
    Occluded {
        fraction: f64,
    },
    /// A finger corner would go below the table.
    Table {
        below_m: f64,
    },
    /// Points of the cloud inside the hand's swept volume.
    Cloud {
        /// Counted until past `collision.max_points_in_finger`: one more
        /// than it forgives.
        points: usize,
    },
    /// Where a pad first touches, the surface's normal is tilted from the
    /// closing axis by more than `approach.max_contact_tilt_rad`.
    ContactSlanted {
        tilt_rad: f64,
    },
}

/// A placed hand in the object frame.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct HandInObject {
    /// TCP: midway between the pad centres [m].
    pub tcp: [f64; 3],
    /// Opening between the pads [m].
    pub opening_m: f64,
}

/// A window with its stage-G figures, hand and verdict.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Evaluated {
    pub window: Window,
    pub xoz: Option<Xoz>,
    pub hand: Option<HandInObject>,
    pub verdict: Verdict,
    /// The larger pad's contact tilt [rad] ([`contact_tilt`]; 0 where not
    /// estimated).
    pub contact_tilt_rad: f64,
    /// The larger share of a pad hidden behind the object from the sensor.
    pub occluded: f64,
    /// How many pads first touch with their fingertips' edge alone
    /// ([`tips_only`]; 0 where the contacts were not checked, and when
    /// `approach.tips_weight_rad` is 0 — the ranking is its only reader).
    pub tips_only: usize,
    /// The lowest corner of the swept hand over the table [m] (infinite
    /// without a table, and for windows not accepted).
    pub over_table_m: f64,
    /// The free room around the swept fingers [m] ([`finger_room`]; 0 for
    /// windows not accepted, and when `approach.room_weight_rad` is 0 —
    /// the ranking is its only reader).
    pub room_m: f64,
}

/// The target as the sensor saw it: per direction from the sensor (bins
/// of a tangent plane about the ray to the object), the nearest range. A
/// point farther than that along its ray lies in the object's shadow:
/// unseen, maybe solid.
pub struct Shadow {
    sensor: Point3<f64>,
    a: Vector3<f64>,
    b: Vector3<f64>,
    c: Vector3<f64>,
    bin: f64,
    nearest: rustc_hash::FxHashMap<(i32, i32), f64>,
}

impl Shadow {
    /// From world-frame `points` seen from `sensor`; `voxel_m` sets the bin size.
    pub fn new(points: &[Point3<f64>], sensor: &Point3<f64>, voxel_m: f64) -> Option<Self> {
        let n = points.len() as f64;
        let centroid =
            Point3::from(points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n.max(1.0));
        let to = centroid - sensor;
        let dist = to.norm();
        if points.is_empty() || dist < 1e-6 {
            return None;
        }
        let c = to / dist;
        let a = super::geom::any_orthogonal(&c);
        let b = c.cross(&a);
        let mut s = Self {
            sensor: *sensor,
            a,
            b,
            c,
            bin: 1.5 * voxel_m / dist,
            nearest: rustc_hash::FxHashMap::default(),
        };
        for p in points {
            if let Some((key, r)) = s.key(p) {
                let e = s.nearest.entry(key).or_insert(f64::INFINITY);
                *e = e.min(r);
            }
        }
        Some(s)
    }

    fn key(&self, p: &Point3<f64>) -> Option<((i32, i32), f64)> {
        let d = p - self.sensor;
        let depth = d.dot(&self.c);
        if depth <= 1e-6 {
            return None;
        }
        let (u, v) = (d.dot(&self.a) / depth, d.dot(&self.b) / depth);
        let k = ((u / self.bin).floor() as i32, (v / self.bin).floor() as i32);
        Some((k, d.norm()))
    }

    /// Whether world point `p` is nearer to the sensor than `range`.
    pub fn nearer_than(&self, p: &Point3<f64>, range: f64) -> bool {
        (p - self.sensor).norm() < range
    }

    /// Whether world point `p` lies more than `margin` behind what was seen.
    pub fn hides(&self, p: &Point3<f64>, margin: f64) -> bool {
        self.key(p)
            .and_then(|(k, r)| self.nearest.get(&k).map(|near| r > near + margin))
            .unwrap_or(false)
    }
}

/// What the hand may not touch.
pub struct Obstacles<'a> {
    /// The target's shadow, for `approach.occlusion_check`.
    pub shadow: Option<&'a Shadow>,
    /// X · s: how far the closing axis runs along the direction s to the
    /// sensor (0 = square to the view, ±1 = along it; positive when the −X
    /// side faces away from the sensor).
    pub closing_along_view: f64,
    pub world_from_object: &'a Isometry3<f64>,
    /// The table in the world frame, normal up.
    pub table: Option<&'a Plane>,
    /// Cloud points in the object frame: the object and everything else.
    pub points: &'a [Point3<f64>],
}

/// Stage G and the hand checks for one window.
pub fn evaluate(
    window: Window,
    contour: &Contour,
    object: &[Point3<f64>],
    obstacles: &Obstacles<'_>,
    config: &PlannerConfig,
) -> Evaluated {
    let g = &config.gripper;
    let rejected = |window, xoz, verdict| Evaluated {
        window,
        xoz,
        hand: None,
        verdict,
        contact_tilt_rad: 0.0,
        occluded: 0.0,
        tips_only: 0,
        over_table_m: f64::INFINITY,
        room_m: 0.0,
    };
    if window.delta_rad > config.search.max_delta_rad {
        let delta_rad = window.delta_rad;
        return rejected(window, None, Verdict::NotParallel { delta_rad });
    }
    if window.slant_rad > config.search.max_slant_rad {
        let slant_rad = window.slant_rad;
        return rejected(window, None, Verdict::Slanted { slant_rad });
    }
    let Some(x) = xoz(
        &window,
        contour,
        object,
        config.search.boundary_band_m,
        config.search.xoz_common_band,
    ) else {
        return rejected(window, None, Verdict::NoBoundary);
    };
    if x.z_diff_m >= config.search.z_diff_max_m {
        let z_diff_m = x.z_diff_m;
        return rejected(window, Some(x), Verdict::XozFailed { z_diff_m });
    }
    // Seen at a slant, a round side's true extreme lies beyond the seen one
    // on the side away from the sensor: open wider by the width times the
    // closing axis's share along the view, as far as the gripper opens.
    let along = obstacles.closing_along_view;
    let unseen = if along.abs() > 0.05 && !flat_far_side(&window, contour, object, along > 0.0) {
        along.abs() * config.approach.unseen_opening
    } else {
        0.0
    };
    let tight = (window.width_max_m * (1.0 + unseen) + 2.0 * g.clearance_m).min(g.max_opening_m);
    // Fully open first, where nothing else is in the way: sides seen at a
    // grazing angle (a can from above) are wider than their points show.
    let wide = config.approach.open_wide && g.max_opening_m > tight + 1e-6;
    // The extra opening belongs on the far side: the hand moves towards it,
    // keeping the clearance on the seen side.
    let far = if along > 0.0 { -1.0 } else { 1.0 };
    let placed = |opening_m: f64, margin_m: f64| {
        let shift = far_shift(window.width_max_m, opening_m, along, unseen, config);
        let moved = Window {
            x_center_m: window.x_center_m + far * shift,
            ..window.clone()
        };
        place(&moved, &x, opening_m, margin_m, obstacles, config)
    };
    let a = &config.approach;
    // The hand placed with `margin_m` over the table, fully open where it
    // can be, and the checks on its contacts; whether the margin raised it.
    let attempt = |margin_m: f64| {
        let mut p = placed(if wide { g.max_opening_m } else { tight }, margin_m);
        if wide && p.verdict != Verdict::Accepted {
            p = placed(tight, margin_m);
        }
        let (verdict, contact_tilt_rad, tips) =
            contact_checks(&p.hand, p.verdict, object, obstacles, config);
        (Placed { verdict, ..p }, contact_tilt_rad, tips)
    };
    // The margin is a preference: where the raised hand's pads no longer
    // hold (a thin disc's rounded edge, a wedge's slant), the bare clearance.
    let (p, contact_tilt_rad, tips_only) = match attempt(a.table_margin_m) {
        (p, _, _) if p.raised && p.verdict != Verdict::Accepted => attempt(0.0),
        first => first,
    };
    // Only the ranking reads it, and it ranks accepted windows only.
    let over_table_m = match obstacles.table {
        Some(table) if p.verdict == Verdict::Accepted => {
            lowest_over(table, &swept_hand(&p.hand, config), obstacles)
        }
        _ => f64::INFINITY,
    };
    let room_m = if p.verdict == Verdict::Accepted && config.approach.room_weight_rad > 0.0 {
        finger_room(&p.hand, obstacles, config, ROOM_CAP_M)
    } else {
        0.0
    };
    Evaluated {
        window,
        xoz: Some(x),
        hand: Some(p.hand),
        verdict: p.verdict,
        contact_tilt_rad,
        occluded: p.occluded,
        tips_only,
        over_table_m,
        room_m,
    }
}

/// The footprint fallback's hand (`approach.footprint_fallback`): no
/// window, a hand at (`x`, `y`) in the frame opened to `opening_m`, its
/// palm `gripper.clearance_m` over the object's front and backed off over
/// the table by the clearance and `approach.table_margin_m` (by the bare
/// clearance where the margin's hand fails), then the hand and contact
/// checks. Each pad must have at least two of `object`'s points under it:
/// a hand over a flat object's edge would close on nothing. The hand, its
/// verdict and the contact tilt [rad].
pub fn place_bare(
    x: f64,
    y: f64,
    opening_m: f64,
    object: &[Point3<f64>],
    obstacles: &Obstacles<'_>,
    config: &PlannerConfig,
) -> (HandInObject, Verdict, f64) {
    let g = &config.gripper;
    let front = object.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
    let at = |z: f64| HandInObject {
        tcp: [x, y, z],
        opening_m,
    };
    let deepest = front + g.clearance_m - g.finger_depth_m / 2.0;
    let attempt = |margin_m: f64| {
        let clearance = config.collision.table_clearance_m + margin_m;
        let lift = table_lift(&at(deepest), obstacles, config, clearance).unwrap_or(0.0);
        let hand = at(deepest + lift);
        let verdict = check_hand(&hand, obstacles, config);
        if verdict != Verdict::Accepted {
            return (hand, verdict, 0.0);
        }
        let pads = Pads::under(&hand, object, config);
        if pads.sides.iter().any(|s| s.len() < 2) {
            return (hand, Verdict::NoBoundary, 0.0);
        }
        let (verdict, tilt) = pad_checks(&hand, verdict, &pads, obstacles, config);
        (hand, verdict, tilt)
    };
    match attempt(config.approach.table_margin_m) {
        (_, v, _) if v != Verdict::Accepted && config.approach.table_margin_m > 0.0 => attempt(0.0),
        first => first,
    }
}

/// Stage G on the contacts of a placed hand (`contact_depths`) and the
/// tilt of the surface each pad meets (`contact_tilt`): the verdict after
/// them, and the tilt [rad] (0 when not measured).
fn contact_checks(
    hand: &HandInObject,
    verdict: Verdict,
    object: &[Point3<f64>],
    obstacles: &Obstacles<'_>,
    config: &PlannerConfig,
) -> (Verdict, f64, usize) {
    let a = &config.approach;
    if verdict != Verdict::Accepted || !(a.contact_depths || a.contact_tilt) {
        return (verdict, 0.0, 0);
    }
    // The points under each pad, once for both contact checks.
    let pads = Pads::under(hand, object, config);
    let (verdict, tilt) = pad_checks(hand, verdict, &pads, obstacles, config);
    // Only the ranking reads it.
    let tips = if a.tips_weight_rad > 0.0 {
        tips_only(&pads, config)
    } else {
        0
    };
    (verdict, tilt, tips)
}

/// How many of the two pads first touch with their fingertips' edge
/// alone: every point within [`PAD_COMPLIANCE_M`] of the side's outermost
/// under the pad lies in the tips' bin (the last `search.row_step_m`),
/// while the side goes on up the pad, receding, for at least another bin.
/// The side is widest at or below the tips there, and the pad meets it on
/// its upper flank. A side no taller than the tips' two bins (a flat
/// disc's edge) is met where it is, with nothing higher to meet instead.
pub fn tips_only(pads: &Pads, config: &PlannerConfig) -> usize {
    let hd = config.gripper.finger_depth_m / 2.0;
    let step = config.search.row_step_m;
    let edge = -hd + step;
    pads.sides
        .iter()
        .filter(|under| {
            let high = under.iter().map(|q| q.2).fold(f64::NEG_INFINITY, f64::max);
            let (n, _, palm_most) = first_touch(under);
            high >= edge + step && n > 0 && palm_most < edge
        })
        .count()
}

/// [`contact_checks`] on an accepted hand, with the points under each pad
/// found already.
fn pad_checks(
    hand: &HandInObject,
    verdict: Verdict,
    pads: &Pads,
    obstacles: &Obstacles<'_>,
    config: &PlannerConfig,
) -> (Verdict, f64) {
    let a = &config.approach;
    if a.contact_depths {
        if let Some(gap) = contact_depth_gap(pads) {
            if gap > config.search.z_diff_max_m {
                return (Verdict::XozFailed { z_diff_m: gap }, 0.0);
            }
        }
    }
    if !a.contact_tilt {
        return (verdict, 0.0);
    }
    let table = obstacles.table.map(|t| (obstacles.world_from_object, t));
    let mut tilt_rad = contact_tilt(hand, pads, table, config).unwrap_or(0.0);
    if a.tip_flank {
        if let Some(flank) = tip_flank_tilt(pads, config) {
            tilt_rad = tilt_rad.max(flank);
        }
    }
    // On the table's clearance the pads cannot go lower to meet the
    // widest line: the stricter limit, where the side under the pads spans
    // enough height for the estimate's ±1 cm fit (on a disc a centimetre
    // thick the fit takes in its top edge and reads a vertical side as
    // slanted).
    // Only a tilt over the stricter limit asks where the hand is, so the
    // swept hand is not built for every accepted window.
    let on_table = || {
        let (lo, hi) = pads
            .sides
            .iter()
            .flatten()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.2), hi.max(p.2))
            });
        hi - lo >= STRICT_TILT_SPAN_M
            && obstacles.table.is_some_and(|t| {
                lowest_over(t, &swept_hand(hand, config), obstacles)
                    < config.collision.table_clearance_m + a.table_margin_m + 1e-3
            })
    };
    let (strict, general) = (a.max_contact_tilt_at_table_rad, a.max_contact_tilt_rad);
    let refused =
        tilt_rad > strict.min(general) && tilt_rad > if on_table() { strict } else { general };
    if refused {
        return (Verdict::ContactSlanted { tilt_rad }, tilt_rad);
    }
    (verdict, tilt_rad)
}

/// The least height of side under the pads [m] for
/// `approach.max_contact_tilt_at_table_rad` to apply.
const STRICT_TILT_SPAN_M: f64 = 0.015;

/// The points under each pad of a hand (its width along Y, its length
/// along Z, on each side of the TCP), as (outward offset, y, z) relative to
/// the TCP, within the pad's reach when closed: the −X pad's, then the +X
/// pad's.
pub struct Pads {
    sides: [Vec<(f64, f64, f64)>; 2],
    /// The same for the points up to [`PAST_TIPS_M`] past the fingertips
    /// along the approach, under the pads' width.
    past_tips: [Vec<(f64, f64, f64)>; 2],
}

/// How far past the fingertips [`tip_flank_tilt`] looks for a side that
/// reaches further out [m]: on the table's clearance, down to the table.
const PAST_TIPS_M: f64 = 0.01;

impl Pads {
    pub fn under(hand: &HandInObject, points: &[Point3<f64>], config: &PlannerConfig) -> Self {
        let g = &config.gripper;
        let [cx, cy, cz] = hand.tcp;
        let (hw, hd) = (g.hand_width_m / 2.0, g.finger_depth_m / 2.0);
        let reach = hand.opening_m / 2.0 + PAD_COMPLIANCE_M;
        // Past the tips only for the check that reads them.
        let past = if config.approach.tip_flank {
            PAST_TIPS_M
        } else {
            0.0
        };
        let mut pads = Self {
            sides: [Vec::new(), Vec::new()],
            past_tips: [Vec::new(), Vec::new()],
        };
        for p in points {
            let (y, z) = (p.y - cy, p.z - cz);
            if y.abs() > hw || z > hd || z < -hd - past {
                continue;
            }
            for (k, sign) in [-1.0, 1.0].into_iter().enumerate() {
                let out = sign * (p.x - cx);
                if out > 0.0 && out <= reach {
                    let to = if z >= -hd {
                        &mut pads.sides[k]
                    } else {
                        &mut pads.past_tips[k]
                    };
                    to.push((out, y, z));
                }
            }
        }
        pads
    }
}

/// The second largest outward offset of `points` and that point's depth
/// (one stray point is not a surface).
fn second_outermost<'a>(points: impl Iterator<Item = &'a (f64, f64, f64)>) -> Option<(f64, f64)> {
    let mut first: Option<(f64, f64)> = None;
    let mut second: Option<(f64, f64)> = None;
    for q in points {
        if first.is_none_or(|f| q.0 > f.0) {
            second = first;
            first = Some((q.0, q.2));
        } else if second.is_none_or(|s| q.0 > s.0) {
            second = Some((q.0, q.2));
        }
    }
    second
}

/// The larger of the two pads' tilts [rad] where a pad first touches with
/// its fingertips on the upper flank of a side that goes on further out
/// past them (a lying toy's limb under a hand on the table's clearance):
/// `None` where neither does. The surface from
/// the tips out to the side's outermost point past them, within
/// [`PAST_TIPS_M`], is the flank, and its slope the least the normal is
/// tilted by there. [`contact_tilt`] reads only the points under the pads,
/// where such a flank ends at the tips' bin and looks square.
pub fn tip_flank_tilt(pads: &Pads, config: &PlannerConfig) -> Option<f64> {
    let hd = config.gripper.finger_depth_m / 2.0;
    let step = config.search.row_step_m;
    let mut worst: Option<f64> = None;
    for (under, past) in pads.sides.iter().zip(&pads.past_tips) {
        let Some((in_pad, _)) = second_outermost(under.iter()) else {
            continue;
        };
        let Some((at_tips, _)) = second_outermost(under.iter().filter(|q| q.2 < -hd + step)) else {
            continue;
        };
        let Some((beyond, z)) = second_outermost(past.iter()) else {
            continue;
        };
        // The pad touches first at its tips, and the side reaches out past them.
        let excess = beyond - at_tips;
        if at_tips < in_pad - PAD_COMPLIANCE_M || excess <= FLANK_NOISE_M {
            continue;
        }
        let tilt = (excess / (-hd - z).max(step / 2.0)).atan();
        worst = Some(worst.map_or(tilt, |w| w.max(tilt)));
    }
    worst
}

/// How much further out past the tips a side must reach to be a flank
/// rather than noise [m].
const FLANK_NOISE_M: f64 = 0.0005;

/// How far apart along the approach the two pads' first contacts lie [m]:
/// per pad, the depth range of the points within [`PAD_COMPLIANCE_M`] of
/// the outermost under it; 0 when the two ranges overlap, `None` when a pad
/// touches fewer than two points (one stray point is not a surface).
pub fn contact_depth_gap(pads: &Pads) -> Option<f64> {
    let mut ranges = [(0.0, 0.0); 2];
    for (under, range) in pads.sides.iter().zip(&mut ranges) {
        let (n, lo, hi) = first_touch(under);
        if n < 2 {
            return None;
        }
        *range = (lo, hi);
    }
    let [a, b] = ranges;
    Some((a.0.max(b.0) - a.1.min(b.1)).max(0.0))
}

/// Where a pad first touches the points `under` it: how many lie within
/// [`PAD_COMPLIANCE_M`] of the outermost, and their depth range along the
/// approach (empty, `(0, ∞, −∞)`, when there are none).
fn first_touch(under: &[(f64, f64, f64)]) -> (usize, f64, f64) {
    let top = under.iter().map(|q| q.0).fold(f64::NEG_INFINITY, f64::max);
    under
        .iter()
        .filter(|q| q.0 >= top - PAD_COMPLIANCE_M)
        .fold((0, f64::INFINITY, f64::NEG_INFINITY), |(n, lo, hi), q| {
            (n + 1, lo.min(q.2), hi.max(q.2))
        })
}

/// How far a pad presses in past its first touch: the points within this
/// of a side's outermost point under the pad are where it touches [m] (the
/// judge's pad compliance; stage G's [`CONTACT_BAND_M`] is wider, as it
/// also takes in noise along the depth).
const PAD_COMPLIANCE_M: f64 = 0.002;

/// The larger of the two pads' contact tilts [rad]: the angle between the
/// closing axis and the surface's normal where the pad first touches,
/// `None` when neither side was seen under its pad.
///
/// Per side, the points under the pad (its width along Y, its length along
/// Z, on that side of the TCP) give two profiles of how far out the side
/// reaches: across the pad (per Y bin) and along it (per Z bin). The pad
/// touches first where a profile is within [`PAD_COMPLIANCE_M`] of its
/// outermost; the surface's slope there, over a 1 cm baseline, is the
/// normal's tilt along that direction, and the flattest such bin counts
/// (a pad pressing a patch holds where any part of it is square). A
/// flared rim at the window's edge, a handle's flank, or a curve only the
/// pads' edge reaches all show as a steep profile at the contact; a wall
/// or a round side touched at its widest shows flat. A bin the sensor did
/// not see is no evidence of a slant — the side may reach further out
/// there — except under the table or within stage A's table band over it
/// (`table`: the object frame's place in the world and the table plane):
/// there the object ends, or its points went with the table, so the slope
/// seen above it holds down to the table (a wedge's thin edge reads
/// slanted, a box's wall flat).
pub fn contact_tilt(
    hand: &HandInObject,
    pads: &Pads,
    table: Option<(&Isometry3<f64>, &Plane)>,
    config: &PlannerConfig,
) -> Option<f64> {
    let g = &config.gripper;
    let step = config.search.row_step_m;
    let [cx, cy, cz] = hand.tcp;
    let (hw, hd) = (g.hand_width_m / 2.0, g.finger_depth_m / 2.0);
    let mut worst: Option<f64> = None;
    for (side, under) in [-1.0, 1.0].into_iter().zip(&pads.sides) {
        if under.len() < 4 {
            continue;
        }
        // Where a bin's middle, at the pad's face, lies under the table or
        // in the band over it that stage A may have taken for table.
        let band = config.isolate.ransac_threshold_m;
        let pad_x = cx + side * hand.opening_m / 2.0;
        let under_table = |y: f64, z: f64| {
            table.is_some_and(|(world_from_object, plane)| {
                plane.distance(&(world_from_object * Point3::new(pad_x, cy + y, cz + z))) < band
            })
        };
        let along_y = flattest_contact_slope(under, |q| q.1, hw, step, |y| under_table(y, 0.0));
        let along_z = flattest_contact_slope(under, |q| q.2, hd, step, |z| under_table(0.0, z));
        let (Some(sy), Some(sz)) = (along_y, along_z) else {
            continue;
        };
        let tilt = sy.hypot(sz).atan();
        worst = Some(worst.map_or(tilt, |w| w.max(tilt)));
    }
    worst
}

/// The least |slope| of the outward profile of `under` (per bin of `step`
/// along `coord`, over ±`half`) among the bins within the pad's compliance
/// of the outermost; 0 when only one bin has points. `closed(c)`: the bin
/// around `coord` = c cannot hold the object (under the table).
fn flattest_contact_slope(
    under: &[(f64, f64, f64)],
    coord: impl Fn(&(f64, f64, f64)) -> f64,
    half: f64,
    step: f64,
    closed: impl Fn(f64) -> bool,
) -> Option<f64> {
    let n = ((2.0 * half / step).ceil() as usize).max(1);
    // Per bin the second outermost point: one stray point is not a surface.
    let mut first = vec![f64::NEG_INFINITY; n];
    let mut profile = vec![f64::NEG_INFINITY; n];
    for q in under {
        let k = (((coord(q) + half) / step) as usize).min(n - 1);
        if q.0 > first[k] {
            profile[k] = first[k];
            first[k] = q.0;
        } else if q.0 > profile[k] {
            profile[k] = q.0;
        }
    }
    let top = profile.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !top.is_finite() {
        return None;
    }
    let seen = |i: usize| profile[i].is_finite();
    let unseen = |i: usize| !seen(i) && !closed((i as f64 + 0.5) * step - half);
    // The slope: a least-squares line over the seen bins within 1 cm
    // either side — two are enough (a wedge 2 cm tall shows two bins over
    // the table band; a wall's two adjacent bins differ by noise, a slope
    // ≤ 0.4). Next to a bin the sensor did not see, the side may go on
    // further out there: no evidence of a slant.
    let span = ((0.01 / step).round() as usize).max(1);
    let slope = |k: usize| -> f64 {
        if (k > 0 && unseen(k - 1)) || (k + 1 < n && unseen(k + 1)) {
            return 0.0;
        }
        let near: Vec<(f64, f64)> = (k.saturating_sub(span)..(k + span + 1).min(n))
            .filter(|&i| seen(i))
            .map(|i| (i as f64 * step, profile[i]))
            .collect();
        if near.len() < 2 {
            return 0.0;
        }
        let m = near.len() as f64;
        let (mx, mv) = near
            .iter()
            .fold((0.0, 0.0), |(a, b), &(x, v)| (a + x / m, b + v / m));
        let (sxv, sxx) = near.iter().fold((0.0, 0.0), |(a, b), &(x, v)| {
            (a + (x - mx) * (v - mv), b + (x - mx) * (x - mx))
        });
        sxv / sxx
    };
    // The outermost bin is always among them, so the minimum is finite.
    let flattest = (0..n)
        .filter(|&k| profile[k] >= top - PAD_COMPLIANCE_M)
        .map(|k| slope(k).abs())
        .fold(f64::INFINITY, f64::min);
    Some(flattest)
}

/// Midway between the first and last of `rows` along Y [m].
fn middle_y(rows: &[Row]) -> f64 {
    (rows[0].y + rows[rows.len() - 1].y) / 2.0
}

/// `search.overhang_ends`: where `run` (of at least `k` rows, the hand's
/// width) reaches an end of the contour, windows whose pads reach past that
/// end by a quarter and by half of their width: their rows, and the pads'
/// centre along Y. Past the end the pads meet nothing; the windows fully on
/// the object all take in what lies a hand's width from the end — for a
/// bar's free end shorter than the pads, the rows that carry its stem (an
/// L or T brick from above).
fn overhanging(
    contour: &Contour,
    run: &Range<usize>,
    k: usize,
) -> Vec<(Range<usize>, Option<f64>)> {
    let rows = &contour.rows;
    let n = rows.len();
    let mut out = Vec::new();
    for past in [k / 4, k / 2] {
        if past == 0 || k - past < 3 {
            continue;
        }
        let shift = past as f64 * contour.step / 2.0;
        if run.start == 0 {
            let r = 0..k - past;
            out.push((r.clone(), Some(middle_y(&rows[r]) - shift)));
        }
        if run.end == n {
            let r = n - (k - past)..n;
            out.push((r.clone(), Some(middle_y(&rows[r]) + shift)));
        }
    }
    out
}

/// Where the hand goes on a graspable run shorter than the hand: the rows
/// of the run under its pads and the pads' centre along Y, or `None`.
///
/// The run is the object's whole extent when every row outside it is
/// narrower than `search.min_width_m` (a 2 cm block under a 4 cm pad): the
/// hand centred on it. Otherwise the pads, centred on the run, also pass
/// over rows beside it; a row that lies between the run's sides is touched
/// by neither pad (a teddy's thin arms beside its body), any other would be
/// (a bar's stem), so the hand slides along Y, away from such rows, until
/// none is under its pads — as long as at least three rows of the run
/// still are.
fn short_run(
    contour: &Contour,
    run: &Range<usize>,
    config: &PlannerConfig,
) -> Option<(Range<usize>, f64)> {
    let rows = &contour.rows;
    let inside = &rows[run.clone()];
    let mid = middle_y(inside);
    let mut outside = rows[..run.start].iter().chain(&rows[run.end..]);
    if outside.all(|r| r.width() < config.search.min_width_m) {
        return Some((run.clone(), mid));
    }
    let lo = inside.iter().map(|r| r.left).fold(f64::INFINITY, f64::min);
    let hi = inside
        .iter()
        .map(|r| r.right)
        .fold(f64::NEG_INFINITY, f64::max);
    let clear = |r: &&Row| r.left >= lo && r.right <= hi;
    // A row stands for the band ± step / 2 about its line.
    let reach = config.gripper.hand_width_m / 2.0 + contour.step / 2.0;
    let from = rows[..run.start]
        .iter()
        .rev()
        .find(|r| !clear(r))
        .map_or(f64::NEG_INFINITY, |r| r.y + reach);
    let to = rows[run.end..]
        .iter()
        .find(|r| !clear(r))
        .map_or(f64::INFINITY, |r| r.y - reach);
    if from > to {
        return None;
    }
    let centre = mid.clamp(from, to);
    let under = |n: &usize| (rows[*n].y - centre).abs() <= config.gripper.hand_width_m / 2.0;
    let first = run.clone().find(under)?;
    let last = run.clone().rev().find(under)?;
    (last + 1 - first >= 3).then_some((first..last + 1, centre))
}

/// Whether the points along the window's far side (the one facing away from
/// the sensor: −X when `left`) lie on a surface square to the approach — a
/// box's top seen to its far edge, where the seen boundary is the real one —
/// rather than on one curving away, whose far part the sensor did not see.
fn flat_far_side(window: &Window, contour: &Contour, points: &[Point3<f64>], left: bool) -> bool {
    const BAND_M: f64 = 0.01;
    let near: Vec<Point3<f64>> = points
        .iter()
        .filter(|p| {
            contour.row_index(p.y).is_some_and(|n| {
                let r = &contour.rows[n];
                window.rows.contains(&n)
                    && if left {
                        p.x <= r.left + BAND_M
                    } else {
                        p.x >= r.right - BAND_M
                    }
            })
        })
        .copied()
        .collect();
    if near.len() < 6 {
        return false;
    }
    super::geom::principal(&near).is_some_and(|pc| pc.axes[2].z.abs() > 0.85)
}

/// How far the hand opened to `opening_m` moves towards the far side of a
/// window `width_m` wide, where the closing axis runs `along` the view and
/// `unseen` is the share the far side is opened for
/// (`approach.unseen_shift`, `approach.tight_fit_room_m`: the object
/// nearly fills the gripper, not just a tight opening).
fn far_shift(width_m: f64, opening_m: f64, along: f64, unseen: f64, config: &PlannerConfig) -> f64 {
    let a = &config.approach;
    if !a.unseen_shift {
        return 0.0;
    }
    let each_side = (opening_m - width_m) / 2.0;
    if unseen > 0.0 {
        return (unseen * width_m / 2.0).min((each_side - config.gripper.clearance_m).max(0.0));
    }
    // The far side read flat (no unseen share): trusted unless the object
    // nearly fills the gripper and the closing axis runs along the view.
    let fills = (config.gripper.max_opening_m - width_m) / 2.0 < a.tight_fit_room_m;
    if along.abs() > 0.05 && fills {
        let share = along.abs() * a.unseen_opening;
        return (share * width_m / 2.0).min((each_side - a.tight_fit_clearance_m).max(0.0));
    }
    0.0
}

/// The hand on `window` opened to `opening_m`: as deep as the object's front
/// allows (backed off above the table if so configured), then the depth,
/// occlusion and collision checks.
fn place(
    window: &Window,
    x: &Xoz,
    opening_m: f64,
    margin_m: f64,
    obstacles: &Obstacles<'_>,
    config: &PlannerConfig,
) -> Placed {
    let g = &config.gripper;
    let silhouette = (x.z1_m + x.z2_m) / 2.0;
    let palm = x.z_front_m + g.clearance_m;
    let mut tcp_z = palm - g.finger_depth_m / 2.0;
    // The pads must reach where the sides are widest, or a round side meets
    // only the fingertips' edge, at a slant. (No margin past it: 5 mm cost
    // lying cylinders, whose axis lies a finger depth down, 5 of 50 held
    // bottles in the arm benchmark.)
    let reach = if config.approach.reach_contact {
        silhouette.min(x.z_contact_m)
    } else {
        silhouette
    };
    let mut raised = false;
    if config.approach.stop_above_table {
        let at = |z: f64| HandInObject {
            tcp: [window.x_center_m, window.y_center_m, z],
            opening_m,
        };
        let clearance = config.collision.table_clearance_m;
        if let Some(lift) = table_lift(&at(tcp_z), obstacles, config, clearance) {
            tcp_z += lift;
        }
        // Then a margin over the bare clearance, as far as the middle of
        // the band the tips can be in: from the table (or the bare
        // clearance, `margin_from_table` off) up to the depth they must
        // reach. Along the approach, as `room` is.
        if margin_m > 0.0 {
            if let Some(more) = table_lift(&at(tcp_z), obstacles, config, clearance + margin_m) {
                // The band runs from `below` under the tips to `room` over them.
                let room = reach - (tcp_z - g.finger_depth_m / 2.0);
                let below = if config.approach.margin_from_table {
                    over_table_along(more, clearance + margin_m, obstacles)
                } else {
                    0.0
                };
                let up = more.min((room - below) / 2.0).max(0.0);
                tcp_z += up;
                raised = up > 0.0;
            }
        }
    }
    let hand = HandInObject {
        tcp: [window.x_center_m, window.y_center_m, tcp_z],
        opening_m,
    };
    let placed = |verdict, occluded| Placed {
        hand,
        verdict,
        raised,
        occluded,
    };
    let tip = tcp_z - g.finger_depth_m / 2.0;
    if tip > reach {
        let verdict = Verdict::FingersTooShort {
            needed_m: palm - reach,
        };
        return placed(verdict, 0.0);
    }
    let occluded = obstacles.shadow.map_or(0.0, |shadow| {
        occluded_fraction(&hand, shadow, obstacles.world_from_object, config)
    });
    if occluded > config.approach.max_occluded {
        return placed(Verdict::Occluded { fraction: occluded }, occluded);
    }
    placed(check_hand(&hand, obstacles, config), occluded)
}

/// A hand placed for a window ([`place`]).
struct Placed {
    hand: HandInObject,
    verdict: Verdict,
    /// Whether the table margin raised it.
    raised: bool,
    /// The larger share of a pad's face hidden from the sensor.
    occluded: f64,
}

/// Axis-aligned box in the object frame.
#[derive(Debug, Clone, Copy)]
struct ObjBox {
    lo: Vector3<f64>,
    hi: Vector3<f64>,
}

impl ObjBox {
    fn contains(&self, p: &Point3<f64>) -> bool {
        (0..3).all(|k| p[k] >= self.lo[k] && p[k] <= self.hi[k])
    }
    /// Squared distance from `p` (0 inside).
    fn distance2(&self, p: &Point3<f64>) -> f64 {
        (0..3)
            .map(|k| (self.lo[k] - p[k]).max(p[k] - self.hi[k]).max(0.0).powi(2))
            .sum()
    }
    fn corners(&self) -> impl Iterator<Item = Point3<f64>> + '_ {
        (0..8).map(move |i| {
            Point3::new(
                if i & 1 == 0 { self.lo.x } else { self.hi.x },
                if i & 2 == 0 { self.lo.y } else { self.hi.y },
                if i & 4 == 0 { self.lo.z } else { self.hi.z },
            )
        })
    }
}

/// The two fingers and the palm, swept from the pre-grasp pose to the grasp.
fn swept_hand(hand: &HandInObject, config: &PlannerConfig) -> [ObjBox; 3] {
    let g = &config.gripper;
    let [cx, cy, cz] = hand.tcp;
    let half_w = g.hand_width_m / 2.0;
    let z_lo = cz - g.finger_depth_m / 2.0;
    let z_palm = cz + g.finger_depth_m / 2.0;
    let z_hi = z_palm + g.pregrasp_distance_m;
    let inner = hand.opening_m / 2.0;
    let outer = inner + g.finger_thickness_m;
    let finger = |sign: f64| {
        let (a, b) = (cx + sign * inner, cx + sign * outer);
        ObjBox {
            lo: Vector3::new(a.min(b), cy - half_w, z_lo),
            hi: Vector3::new(a.max(b), cy + half_w, z_hi),
        }
    };
    let palm = ObjBox {
        lo: Vector3::new(cx - outer, cy - half_w, z_palm),
        hi: Vector3::new(cx + outer, cy + half_w, z_hi),
    };
    [finger(-1.0), finger(1.0), palm]
}

/// The larger share, over the two pads, of pad points (3 × 3 over each
/// pad's inner face) hidden behind the object from the sensor.
fn occluded_fraction(
    hand: &HandInObject,
    shadow: &Shadow,
    world_from_object: &Isometry3<f64>,
    config: &PlannerConfig,
) -> f64 {
    let g = &config.gripper;
    let [cx, cy, cz] = hand.tcp;
    let palm = world_from_object * Point3::new(cx, cy, cz + g.finger_depth_m / 2.0);
    if shadow.nearer_than(&palm, config.sensor.min_range_m) {
        return 1.0;
    }
    let mut worst: f64 = 0.0;
    for side in [-1.0, 1.0] {
        let x = cx + side * hand.opening_m / 2.0;
        let mut hidden = 0;
        for i in 0..3 {
            for j in 0..3 {
                let y = cy + (i as f64 - 1.0) * g.hand_width_m / 2.0 * 0.8;
                let z = cz + (j as f64 - 1.0) * g.finger_depth_m / 2.0 * 0.8;
                let p = world_from_object * Point3::new(x, y, z);
                // Nearer than the sensor's least range is never seen either.
                if shadow.hides(&p, 0.01) || shadow.nearer_than(&p, config.sensor.min_range_m) {
                    hidden += 1;
                }
            }
        }
        worst = worst.max(hidden as f64 / 9.0);
    }
    worst
}

/// How far to back the hand off along its approach (+Z) so that every
/// finger corner clears the table by `collision.table_clearance_m`; `None`
/// when it already does, or when the approach runs along the table (backing
/// off would not raise the fingers).
fn table_lift(
    hand: &HandInObject,
    obstacles: &Obstacles<'_>,
    config: &PlannerConfig,
    clearance_m: f64,
) -> Option<f64> {
    let table = obstacles.table?;
    let rise = rise_along_approach(obstacles)?;
    if rise < 0.2 {
        return None;
    }
    let short = clearance_m - lowest_over(table, &swept_hand(hand, config), obstacles);
    (short > 0.0).then(|| (short + 1e-6) / rise)
}

/// How far the swept hand's lowest corner is over the table, along the
/// approach [m], given that [`table_lift`] raises it by `lift` to
/// `clearance_m`.
fn over_table_along(lift: f64, clearance_m: f64, obstacles: &Obstacles<'_>) -> f64 {
    let rise = rise_along_approach(obstacles).unwrap_or(1.0);
    (clearance_m / rise - lift).max(0.0)
}

/// How far the hand rises over the table for each metre it backs off along
/// its approach (the cosine between the approach and the table's normal).
fn rise_along_approach(obstacles: &Obstacles<'_>) -> Option<f64> {
    obstacles.table.map(|table| {
        table
            .normal
            .dot(&(obstacles.world_from_object.rotation * Vector3::z()))
    })
}

/// How far [`finger_room`] looks [m].
pub const ROOM_CAP_M: f64 = 0.01;

/// The free room around the fingers swept from the pre-grasp pose: the
/// distance from them to the nearest scene point past the few that the
/// collision check forgives as noise, at most `cap_m`. An arm that puts the
/// hand a few millimetres off lands a finger on whatever is that close.
fn finger_room(
    hand: &HandInObject,
    obstacles: &Obstacles<'_>,
    config: &PlannerConfig,
    cap_m: f64,
) -> f64 {
    let [left, right, _] = swept_hand(hand, config);
    let forgiven = config.collision.max_points_in_finger as usize;
    // The nearest distances, ascending, at most `forgiven + 1` of them.
    let mut nearest: Vec<f64> = Vec::with_capacity(forgiven + 2);
    let cap2 = cap_m * cap_m;
    let grown = |b: &ObjBox| ObjBox {
        lo: b.lo.add_scalar(-cap_m),
        hi: b.hi.add_scalar(cap_m),
    };
    let (near_left, near_right) = (grown(&left), grown(&right));
    for p in obstacles.points {
        // Most points are nowhere near a finger: six comparisons each.
        if !near_left.contains(p) && !near_right.contains(p) {
            continue;
        }
        let d2 = left.distance2(p).min(right.distance2(p));
        if d2 >= cap2 {
            continue;
        }
        if nearest.len() <= forgiven || d2 < nearest[forgiven] {
            let at = nearest.partition_point(|&q| q <= d2);
            nearest.insert(at, d2);
            nearest.truncate(forgiven + 1);
        }
    }
    nearest.get(forgiven).map_or(cap_m, |d2| d2.sqrt())
}

/// The height of the lowest corner of `boxes` (object frame) over the table.
fn lowest_over(table: &Plane, boxes: &[ObjBox], obstacles: &Obstacles<'_>) -> f64 {
    boxes
        .iter()
        .flat_map(ObjBox::corners)
        .map(|c| table.distance(&(obstacles.world_from_object * c)))
        .fold(f64::INFINITY, f64::min)
}

fn check_hand(hand: &HandInObject, obstacles: &Obstacles<'_>, config: &PlannerConfig) -> Verdict {
    let boxes = swept_hand(hand, config);
    if let Some(table) = obstacles.table {
        let lowest = lowest_over(table, &boxes, obstacles);
        if lowest < config.collision.table_clearance_m {
            return Verdict::Table {
                below_m: config.collision.table_clearance_m - lowest,
            };
        }
    }
    // Counted only until the forgiven number is passed: the verdict is the
    // same, and a hand sweeping through the object stops at its first few.
    let forgiven = config.collision.max_points_in_finger as usize;
    let inside = obstacles
        .points
        .iter()
        .filter(|p| boxes.iter().any(|b| b.contains(p)))
        .take(forgiven + 1)
        .count();
    if inside > forgiven {
        return Verdict::Cloud { points: inside };
    }
    Verdict::Accepted
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::contour::contour;
    use crate::planner::zone::graspable_zone;

    /// A tapered profile: a straight section (|y| < 0.03) between two flares.
    fn tapered_points() -> Vec<Point3<f64>> {
        let mut pts = Vec::new();
        for i in 0..=200 {
            let y = -0.1 + i as f64 * 0.001;
            let half = if y.abs() < 0.03 {
                0.03
            } else {
                0.03 + 0.3 * (y.abs() - 0.03)
            };
            for j in 0..=10 {
                let x = -half + 2.0 * half * j as f64 / 10.0;
                pts.push(Point3::new(x, y, 0.0));
            }
        }
        pts
    }

    /// The two sides under a hand at the origin opened 0.1 m: points every
    /// 2 mm over the pads (0.04 × 0.04 m), the right side's x given by `right`.
    fn two_sides(right: impl Fn(f64, f64) -> Option<f64>) -> Vec<Point3<f64>> {
        let mut pts = Vec::new();
        for i in 0..=20 {
            for j in 0..=20 {
                let (y, z) = (-0.02 + 0.002 * i as f64, -0.02 + 0.002 * j as f64);
                pts.push(Point3::new(-0.04, y, z));
                if let Some(x) = right(y, z) {
                    pts.push(Point3::new(x, y, z));
                }
            }
        }
        pts
    }

    const HAND: HandInObject = HandInObject {
        tcp: [0.0, 0.0, 0.0],
        opening_m: 0.1,
    };

    #[test]
    fn a_tight_fit_moves_towards_the_far_side_until_the_seen_side_keeps_its_clearance() {
        let cfg = PlannerConfig::default();
        // 9 cm seen in a 10 cm hand, the far side reading flat (no unseen
        // share), the closing axis half along the view: 5 mm each side, so
        // the hand moves 2.5 mm, leaving the seen side 2.5 mm.
        let s = far_shift(0.09, 0.1, 0.5, 0.0, &cfg);
        assert!((s - 0.0025).abs() < 1e-12, "{s}");
        // Room to spare (2.5 cm each side): a flat far side is trusted.
        assert_eq!(far_shift(0.05, 0.1, 0.5, 0.0, &cfg), 0.0);
        // Closing square to the view: the far side is seen.
        assert_eq!(far_shift(0.09, 0.1, 0.02, 0.0, &cfg), 0.0);
        // A far side read as rounded keeps the shift as before: half the
        // unseen share, as far as `gripper.clearance_m` on the seen side.
        let s = far_shift(0.085, 0.1, 0.5, 0.5, &cfg);
        assert!(
            (s - (0.0075 - cfg.gripper.clearance_m)).abs() < 1e-12,
            "{s}"
        );
        // A little over the room on each side: no shift beyond the old one.
        assert_eq!(far_shift(0.078, 0.1, 0.5, 0.0, &cfg), 0.0);
        // A small object in a tight opening does not fill the gripper.
        assert_eq!(far_shift(0.03, 0.039, 0.5, 0.0, &cfg), 0.0);
        // The paper does not shift.
        assert_eq!(far_shift(0.09, 0.1, 0.5, 0.0, &PlannerConfig::paper()), 0.0);
    }

    #[test]
    fn the_room_around_the_fingers_is_the_distance_past_the_forgiven_points() {
        let cfg = PlannerConfig::default();
        let pose = Isometry3::identity();
        let room = |points: &[Point3<f64>]| {
            let obstacles = Obstacles {
                shadow: None,
                closing_along_view: 0.0,
                world_from_object: &pose,
                table: None,
                points,
            };
            finger_room(&HAND, &obstacles, &cfg, ROOM_CAP_M)
        };
        // Nothing near: the cap.
        assert_eq!(room(&[Point3::new(0.0, 0.0, -0.1)]), ROOM_CAP_M);
        // A wall 4 mm beyond the +X finger's outer face (0.05 + 0.01 m).
        let wall: Vec<Point3<f64>> = (0..20)
            .map(|i| Point3::new(0.064, -0.02 + 0.002 * i as f64, 0.0))
            .collect();
        assert!((room(&wall) - 0.004).abs() < 1e-9, "{}", room(&wall));
        // Three stray points nearer are forgiven as noise, as the collision
        // check forgives them; a fourth is not.
        let mut noisy = wall.clone();
        noisy.extend((0..3).map(|i| Point3::new(0.061, 0.001 * i as f64, 0.0)));
        assert!((room(&noisy) - 0.004).abs() < 1e-9, "{}", room(&noisy));
        noisy.push(Point3::new(0.061, 0.005, 0.0));
        assert!((room(&noisy) - 0.001).abs() < 1e-9, "{}", room(&noisy));
    }

    /// [`contact_tilt`] of [`HAND`] on `points`.
    fn tilt(
        points: &[Point3<f64>],
        table: Option<(&Isometry3<f64>, &Plane)>,
        cfg: &PlannerConfig,
    ) -> Option<f64> {
        contact_tilt(&HAND, &Pads::under(&HAND, points, cfg), table, cfg)
    }

    /// [`pad_checks`] of [`HAND`] on `points` over a table at z = `table_z`
    /// (the object frame is the world's).
    fn pad_verdict(points: &[Point3<f64>], table_z: f64, cfg: &PlannerConfig) -> Verdict {
        let pose = Isometry3::identity();
        let table = Plane {
            normal: Vector3::z_axis(),
            offset: table_z,
        };
        let obstacles = Obstacles {
            shadow: None,
            closing_along_view: 0.0,
            world_from_object: &pose,
            table: Some(&table),
            points,
        };
        let pads = Pads::under(&HAND, points, cfg);
        pad_checks(&HAND, Verdict::Accepted, &pads, &obstacles, cfg).0
    }

    /// [`contact_depth_gap`] of [`HAND`] on `points`.
    fn depth_gap(points: &[Point3<f64>], cfg: &PlannerConfig) -> Option<f64> {
        contact_depth_gap(&Pads::under(&HAND, points, cfg))
    }

    #[test]
    fn walls_square_to_the_pads_touch_flat() {
        let cfg = PlannerConfig::default();
        let t = tilt(&two_sides(|_, _| Some(0.04)), None, &cfg).unwrap();
        assert!(t < 0.05, "{t}");
        // A round side the pads reach the widest line of: flat there too.
        let round = two_sides(|_, z| Some(0.04 - z * z / 0.08));
        let t = tilt(&round, None, &cfg).unwrap();
        assert!(t < 0.15, "{t}");
    }

    /// A wall at x = −0.04 and a right side at x = `right(z)`, 2 mm apart
    /// over the pads' width, from 1 cm past [`HAND`]'s fingertips
    /// (z = −0.02) to its palm.
    fn sides_past_the_tips(right: impl Fn(f64) -> f64) -> Vec<Point3<f64>> {
        let mut pts = Vec::new();
        for i in 0..=20 {
            for j in 0..=25 {
                let (y, z) = (-0.02 + 0.002 * i as f64, -0.03 + 0.002 * j as f64);
                pts.push(Point3::new(-0.04, y, z));
                pts.push(Point3::new(right(z), y, z));
            }
        }
        pts
    }

    #[test]
    fn fingertips_on_the_upper_flank_of_a_low_lobe_are_a_slanted_contact() {
        let cfg = PlannerConfig::default();
        let flank = |pts: &[Point3<f64>]| tip_flank_tilt(&Pads::under(&HAND, pts, &cfg), &cfg);
        // A limb 16 mm thick whose crest lies 6 mm past the tips, 4.5 mm
        // out from a body above it: the pad meets the limb's upper flank at
        // its tips, and the body 2 mm in from there.
        let limb = sides_past_the_tips(|z| {
            let dz: f64 = z + 0.026;
            if dz.abs() < 0.008 {
                (0.022 + (0.008f64.powi(2) - dz * dz).sqrt()).max(0.0255)
            } else {
                0.0255
            }
        });
        let t = flank(&limb).expect("a flank");
        assert!(t > cfg.approach.max_contact_tilt_at_table_rad, "{t}");
        // Under the pads alone the flank's 2 mm ends in the tips' bin.
        let under = tilt(&limb, None, &cfg).unwrap();
        assert!(under < t, "{under} {t}");
        // A wall that goes on past the tips, and a round side whose widest
        // line the pads reach, have no flank.
        assert_eq!(flank(&sides_past_the_tips(|_| 0.04)), None);
        let round = sides_past_the_tips(|z| 0.04 - z * z / 0.08);
        assert_eq!(flank(&round), None);
        // On the table's clearance the flank refuses the window; without
        // the check the points under the pads accept it.
        let on = -0.02 - cfg.collision.table_clearance_m - cfg.approach.table_margin_m;
        assert!(matches!(
            pad_verdict(&limb, on, &cfg),
            Verdict::ContactSlanted { .. }
        ));
        let mut off = cfg.clone();
        off.approach.tip_flank = false;
        assert_eq!(pad_verdict(&limb, on, &off), Verdict::Accepted);
    }

    #[test]
    fn a_pad_meeting_a_side_widest_below_its_tips_touches_with_its_tips_alone() {
        let cfg = PlannerConfig::default();
        let tips = |pts: &[Point3<f64>]| tips_only(&Pads::under(&HAND, pts, &cfg), &cfg);
        // The right side bulges out most 5 mm below the fingertips (z =
        // −0.02): the points within 2 mm of its outermost under the pad lie
        // in the tips' last 5 mm. The left side is a wall.
        let low = |_: f64, z: f64| Some(0.04 - (z + 0.025).powi(2) / 0.02);
        let bulge = two_sides(low);
        assert_eq!(tips(&bulge), 1);
        // Both sides so.
        let both: Vec<Point3<f64>> = bulge
            .iter()
            .filter(|p| p.x > 0.0)
            .flat_map(|p| [*p, Point3::new(-p.x, p.y, p.z)])
            .collect();
        assert_eq!(tips(&both), 2);
        // A wall, and a round side widest at the pads' middle, are met by
        // the pad's face.
        assert_eq!(tips(&two_sides(|_, _| Some(0.04))), 0);
        assert_eq!(tips(&two_sides(|_, z| Some(0.04 - z * z / 0.08))), 0);
        // A side no taller than 9 mm, widest at the tips (a flat disc's
        // rounded edge): there is nothing higher up the pad to meet instead.
        let short = two_sides(|y, z| (z < -0.011).then(|| low(y, z)).flatten());
        assert_eq!(tips(&short), 0);
        // The same bulge 1 cm higher, widest 5 mm above the tips.
        assert_eq!(
            tips(&two_sides(|_, z| Some(0.04 - (z + 0.015).powi(2) / 0.02))),
            0
        );
    }

    #[test]
    fn a_flared_rim_at_the_pads_edge_is_a_slanted_contact() {
        let cfg = PlannerConfig::default();
        // Past y = 0.012 the right side flares out at 63° (a mug's rim):
        // the pad touches only the flare.
        let rim = two_sides(|y, _| Some(0.04 + 2.0 * (y - 0.012).max(0.0)));
        let t = tilt(&rim, None, &cfg).unwrap();
        assert!(t > 0.7, "{t}");
        // The same flare along the approach: a side that widens towards
        // the palm (a handle's flank seen along the approach).
        let flank = two_sides(|_, z| Some(0.04 + 2.0 * (z - 0.012).max(0.0)));
        let t = tilt(&flank, None, &cfg).unwrap();
        assert!(t > 0.7, "{t}");
        // Rejected with the default limit, kept with the check off.
        assert!(t > cfg.approach.max_contact_tilt_rad);
    }

    /// A side narrowing 1 in 2 up the pads (tilt 0.46 rad, between the two
    /// limits): refused where the hand sits on the table's clearance and
    /// cannot reach lower, accepted where the table is far below.
    #[test]
    fn a_slanted_contact_is_refused_sooner_where_the_pads_sit_on_the_table() {
        let cfg = PlannerConfig::default();
        let a = &cfg.approach;
        let side = two_sides(|_, z| Some(0.045 - 0.5 * (z + 0.02)));
        let t = tilt(&side, None, &cfg).unwrap();
        assert!(
            t > a.max_contact_tilt_at_table_rad && t < a.max_contact_tilt_rad,
            "{t}"
        );
        // The fingertips (z = −0.02) at the clearance and margin over the table.
        let on = -0.02 - cfg.collision.table_clearance_m - a.table_margin_m;
        assert!(matches!(
            pad_verdict(&side, on, &cfg),
            Verdict::ContactSlanted { .. }
        ));
        assert_eq!(pad_verdict(&side, -0.5, &cfg), Verdict::Accepted);
    }

    #[test]
    fn unseen_or_stray_points_are_no_evidence_of_a_slant() {
        let cfg = PlannerConfig::default();
        // Seen only near the palm, still widening where the sensor stopped
        // seeing it: the side may be widest, and square, out of sight.
        let near_palm = two_sides(|_, z| (z > 0.008).then_some(0.04 - (z - 0.008)));
        let t = tilt(&near_palm, None, &cfg).unwrap();
        assert!(t < 0.05, "{t}");
        // One stray point outside a flat wall is not a surface.
        let mut pts = two_sides(|_, _| Some(0.04));
        pts.push(Point3::new(0.047, 0.019, 0.0));
        let t = tilt(&pts, None, &cfg).unwrap();
        assert!(t < 0.05, "{t}");
        // Nothing under either pad: no estimate.
        assert!(tilt(&[Point3::new(0.0, 0.5, 0.0)], None, &cfg).is_none());
    }

    #[test]
    fn a_face_slanting_out_to_the_table_is_a_slanted_contact() {
        let cfg = PlannerConfig::default();
        // The side above widens towards the table, as a wedge's slanted face
        // does; below z = 0.008 stage A took its points for table. With no
        // table known that is a side seen only near the palm (flat, above);
        // with the table 1 cm under the lowest points, the slope seen holds
        // down to it.
        let wedge = two_sides(|_, z| (z > 0.008).then_some(0.04 - (z - 0.008)));
        let table = Plane {
            normal: Vector3::z_axis(),
            offset: -0.002,
        };
        let at = Isometry3::identity();
        let t = tilt(&wedge, Some((&at, &table)), &cfg).unwrap();
        assert!(t > cfg.approach.max_contact_tilt_rad, "{t}");
        // A wall seen over the same band stays square.
        let wall = two_sides(|_, z| (z > 0.008).then_some(0.04));
        let t = tilt(&wall, Some((&at, &table)), &cfg).unwrap();
        assert!(t < 0.05, "{t}");
    }

    /// A T from above: a bar 0.06 m long and 0.02 m thick (y ∈ [0, 0.02])
    /// on a stem 0.016 m thick, points every millimetre.
    fn tee_points() -> Vec<Point3<f64>> {
        let mut pts = Vec::new();
        for i in 0..=60 {
            for j in 0..=60 {
                let (x, y) = (-0.03 + 0.001 * i as f64, -0.04 + 0.001 * j as f64);
                if y >= 0.0 || x.abs() <= 0.008 {
                    pts.push(Point3::new(x, y, 0.0));
                }
            }
        }
        pts
    }

    #[test]
    fn the_pads_touch_a_tees_bar_not_its_stem() {
        let pts = tee_points();
        let c = contour(&pts, 0.005).unwrap();
        let z = graspable_zone(&c, 0.005, 0.09);
        // The window over the bar and the stem's top.
        let at = |w: &[Window]| {
            w.iter()
                .find(|w| (w.y_center_m - 0.0).abs() < 1e-6)
                .map(|w| w.delta_rad)
                .expect("a window centred at y = 0")
        };
        let cfg = PlannerConfig::default();
        let touching = at(&windows(&c, &z, &cfg));
        assert!(touching < 0.05, "{touching}");
        let paper = PlannerConfig::paper();
        let all_rows = at(&windows(&c, &z, &paper));
        assert!(all_rows > cfg.search.max_delta_rad, "{all_rows}");
    }

    #[test]
    fn contacts_at_different_depths_along_the_approach_are_apart() {
        let cfg = PlannerConfig::default();
        // Walls: each pad touches its whole length, the ranges overlap.
        let walls = two_sides(|_, _| Some(0.04));
        assert_eq!(depth_gap(&walls, &cfg), Some(0.0));
        // Seen down one wall and only at the other's top edge (a box from
        // above): still one band.
        let edge = two_sides(|_, z| (z > 0.016).then_some(0.04));
        assert_eq!(depth_gap(&edge, &cfg), Some(0.0));
        // A knob near the fingertips on one side, near the palm on the
        // other (a duck closed beak to tail): 2.8 cm apart.
        let mut pts = Vec::new();
        for i in 0..=20 {
            for j in 0..=20 {
                let (y, z) = (-0.02 + 0.002 * i as f64, -0.02 + 0.002 * j as f64);
                pts.push(Point3::new(if z < -0.012 { -0.04 } else { -0.03 }, y, z));
                pts.push(Point3::new(if z > 0.012 { 0.04 } else { 0.03 }, y, z));
            }
        }
        let gap = depth_gap(&pts, &cfg).unwrap();
        assert!(gap > cfg.search.z_diff_max_m, "{gap}");
        assert!((gap - 0.028).abs() < 1e-9, "{gap}");
    }

    /// A contour with one row every 5 mm from y = 0, (left, right) each.
    fn rows(sides: &[(f64, f64)]) -> Contour {
        Contour {
            y_min: 0.0,
            step: 0.005,
            rows: sides
                .iter()
                .enumerate()
                .map(|(n, &(left, right))| Row {
                    y: 0.005 * n as f64,
                    left,
                    right,
                    bridged: false,
                })
                .collect(),
        }
    }

    #[test]
    fn a_short_body_between_thin_limbs_is_one_window_and_a_bar_pushes_the_hand_off() {
        let cfg = PlannerConfig::default();
        let windows_of = |c: &Contour, cfg: &PlannerConfig| {
            let z = graspable_zone(c, cfg.search.min_width_m, 0.09);
            windows(c, &z, cfg)
        };
        // A body 2 cm across over five rows (2 cm: shorter than the 4 cm
        // pads); past a narrow neck at either end, limbs 8 mm across — wide
        // enough to be graspable rows themselves, so the body is not the
        // object's whole extent — within the body's sides: the pads over
        // them touch neither.
        let (body, neck, limb) = ((-0.01, 0.01), (-0.001, 0.001), (-0.004, 0.004));
        let teddy = rows(&[limb, neck, body, body, body, body, body, neck, limb]);
        let w = windows_of(&teddy, &cfg);
        assert_eq!(w.len(), 1, "{w:?}");
        assert_eq!(w[0].rows, 2..7);
        assert!((w[0].y_center_m - 0.02).abs() < 1e-9, "{}", w[0].y_center_m);
        // The paper wants a run as long as the hand: none.
        assert!(windows_of(&teddy, &PlannerConfig::paper()).is_empty());
        // A tee's stem (2 cm across, seven rows) below a bar wider than the
        // gripper opens: the hand slides along the stem, its pads off the bar.
        let bar = (-0.05, 0.05);
        let tee = rows(&[body, body, body, body, body, body, body, bar, bar]);
        let w = windows_of(&tee, &cfg);
        assert_eq!(w.len(), 1, "{w:?}");
        let pads_end = w[0].y_center_m + cfg.gripper.hand_width_m / 2.0;
        assert!(
            pads_end <= 0.035 - 0.0025 + 1e-9,
            "the pads reach {pads_end}"
        );
        assert!(w[0].rows.len() >= 6, "{:?}", w[0].rows);
    }

    #[test]
    fn a_bars_free_end_is_gripped_with_the_pads_past_it_and_off_the_stem() {
        // An L brick from above, Y along its bar (2 cm across): seven rows of
        // bar, then two with the stem along +X — nine rows, one hand's width.
        let (bar, stem) = ((-0.01, 0.01), (-0.01, 0.04));
        let l = rows(&[bar, bar, bar, bar, bar, bar, bar, stem, stem]);
        let z = graspable_zone(&l, 0.005, 0.09);
        let clear_of_stem = |w: &&Window| w.rows.end <= 7;
        let cfg = PlannerConfig::default();
        let w = windows(&l, &z, &cfg);
        let best = &w[0];
        assert!(clear_of_stem(&best), "{best:?}");
        assert!(best.delta_rad < 1e-9, "{}", best.delta_rad);
        // The pads (4 cm) reach past the bar's free end (y = 0), not the stem
        // (its rows from y = 0.0325).
        let hw = cfg.gripper.hand_width_m / 2.0;
        assert!(best.y_center_m - hw < 0.0, "{}", best.y_center_m);
        assert!(best.y_center_m + hw < 0.0325, "{}", best.y_center_m);
        // Windows only on the object all take in the stem.
        let mut on = cfg.clone();
        on.search.overhang_ends = false;
        let w = windows(&l, &z, &on);
        assert!(!w.is_empty());
        assert!(!w.iter().any(|w| clear_of_stem(&w)), "{w:?}");
    }

    #[test]
    fn the_most_parallel_window_wins() {
        let pts = tapered_points();
        let c = contour(&pts, 0.005).unwrap();
        let cfg = PlannerConfig::default();
        let z = graspable_zone(&c, 0.005, 0.09);
        let w = windows(&c, &z, &cfg);
        assert!(!w.is_empty());
        assert!(w[0].delta_rad < 1e-9, "{}", w[0].delta_rad);
        assert!(w[0].y_center_m.abs() < 0.011);
        // A window in the flare has a clearly larger δ.
        let worst = w.iter().map(|w| w.delta_rad).fold(0.0, f64::max);
        assert!(worst > 0.3, "{worst}");
    }

    #[test]
    fn sides_seen_at_no_common_depth_are_as_far_apart_as_their_ranges() {
        // A box from above: its far face seen at its top edge only (z 0.081
        // to 0.086 m), its near face only below the rim (0.052 to 0.075 m).
        let mut pts = Vec::new();
        for i in 0..=40 {
            let y = -0.02 + 0.001 * i as f64;
            for k in 0..=5 {
                pts.push(Point3::new(-0.03, y, 0.081 + 0.001 * k as f64));
            }
            for k in 0..=23 {
                pts.push(Point3::new(0.03, y, 0.052 + 0.001 * k as f64));
            }
        }
        let c = contour(&pts, 0.005).unwrap();
        let z = graspable_zone(&c, 0.005, 0.09);
        let w = windows(&c, &z, &PlannerConfig::default()).remove(0);
        let gap = xoz(&w, &c, &pts, 0.006, true).unwrap();
        assert!((gap.z_diff_m - 0.006).abs() < 1e-9, "{gap:?}");
        assert!((gap.z1_m - 0.081).abs() < 1e-9 && (gap.z2_m - 0.075).abs() < 1e-9);
        // The paper's plain means: 0.0835 against 0.0635.
        let means = xoz(&w, &c, &pts, 0.006, false).unwrap();
        assert!((means.z_diff_m - 0.020).abs() < 1e-9, "{means:?}");
    }

    /// The front half of an upright cylinder (r = 0.04 m, axis at z = 0,
    /// Y along it) with a knob in front reaching z = 0.045 m, like a mug's
    /// handle turned to the sensor.
    fn cylinder_behind_a_knob() -> Vec<Point3<f64>> {
        let mut pts = Vec::new();
        for i in 0..=100 {
            let y = -0.05 + i as f64 * 0.001;
            for k in 0..=90 {
                let phi = (-90.0 + 2.0 * k as f64).to_radians();
                pts.push(Point3::new(0.04 * phi.sin(), y, 0.04 * phi.cos()));
            }
            for k in 0..=5 {
                pts.push(Point3::new(0.0, y, 0.04 + 0.001 * k as f64));
            }
        }
        pts
    }

    #[test]
    fn fingertips_must_reach_where_a_round_side_is_widest() {
        let pts = cylinder_behind_a_knob();
        let c = contour(&pts, 0.005).unwrap();
        let iso = Isometry3::identity();
        let obstacles = Obstacles {
            shadow: None,
            closing_along_view: 0.0,
            world_from_object: &iso,
            table: None,
            points: &[],
        };
        let verdict = |cfg: &PlannerConfig| {
            let z = graspable_zone(&c, 0.005, 0.09);
            let w = windows(&c, &z, cfg).remove(0);
            evaluate(w, &c, &pts, &obstacles, cfg).verdict
        };
        // The tips (0.01 m) pass the boundary band's mean depth, but the
        // widest line is at z = 0: they would meet the side at a slant.
        let mut cfg = PlannerConfig::default();
        assert!(
            matches!(verdict(&cfg), Verdict::FingersTooShort { .. }),
            "{:?}",
            verdict(&cfg)
        );
        cfg.approach.reach_contact = false;
        assert_eq!(verdict(&cfg), Verdict::Accepted);
    }
}
