//! Stage D — the contour of the object projected on its XOY plane (paper
//! §II.D), in the object frame.
//!
//! The contour is a concave hull sampled on the scan lines of stage E: for
//! each row `y_n = y_min + n·Δy` the leftmost and the rightmost projected
//! point within ±Δy/2, joined up the left side and down the right. Stage E
//! keeps only the leftmost and rightmost crossing of each scan line with the
//! hull, and for any hull that hugs the points those crossings are the row's
//! extreme points — so this is the part of the concave hull that the
//! algorithm can observe, built in one pass over the points (O(n)) instead of
//! a general concave hull plus polygon–line intersections. A row with no
//! point (a gap in the cloud) is bridged by interpolating its neighbours, as
//! a hull edge would.

use nalgebra::Point3;

/// One scan line of the contour.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Row {
    /// y of the scan line (object frame) [m].
    pub y: f64,
    /// Leftmost crossing x [m].
    pub left: f64,
    /// Rightmost crossing x [m].
    pub right: f64,
    /// True when the row had no points and was bridged from its neighbours.
    pub bridged: bool,
}

impl Row {
    pub fn width(&self) -> f64 {
        self.right - self.left
    }
}

/// The sampled contour.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Contour {
    pub y_min: f64,
    /// Δy [m].
    pub step: f64,
    pub rows: Vec<Row>,
}

impl Contour {
    /// The row whose band contains `y`, if any.
    pub fn row_index(&self, y: f64) -> Option<usize> {
        let n = ((y - self.y_min) / self.step).round();
        (n >= 0.0 && (n as usize) < self.rows.len()).then_some(n as usize)
    }

    /// The closed polygon (x, y): up the left side, down the right.
    pub fn polygon(&self) -> Vec<[f64; 2]> {
        let mut poly: Vec<[f64; 2]> = self.rows.iter().map(|r| [r.left, r.y]).collect();
        poly.extend(self.rows.iter().rev().map(|r| [r.right, r.y]));
        poly
    }
}

/// Builds the contour of object-frame `points` projected on XOY with scan-line
/// spacing `step`. `None` for an empty input.
pub fn contour(points: &[Point3<f64>], step: f64) -> Option<Contour> {
    let (y_min, y_max) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.y), hi.max(p.y))
        });
    if !y_min.is_finite() {
        return None;
    }
    let n_rows = ((y_max - y_min) / step).round() as usize + 1;
    let mut ext = vec![(f64::INFINITY, f64::NEG_INFINITY); n_rows];
    for p in points {
        let n = (((p.y - y_min) / step).round() as usize).min(n_rows - 1);
        let e = &mut ext[n];
        e.0 = e.0.min(p.x);
        e.1 = e.1.max(p.x);
    }
    let filled: Vec<usize> = (0..n_rows).filter(|&n| ext[n].0.is_finite()).collect();
    let mut rows = Vec::with_capacity(n_rows);
    let mut next = 0; // index into `filled` of the first filled row at or after n
    for (n, &(left, right)) in ext.iter().enumerate() {
        let y = y_min + n as f64 * step;
        if left.is_finite() {
            rows.push(Row {
                y,
                left,
                right,
                bridged: false,
            });
            next += 1;
            continue;
        }
        // Between filled rows a = filled[next-1] and b = filled[next].
        let (a, b) = (filled[next - 1], filled[next]);
        let t = (n - a) as f64 / (b - a) as f64;
        let lerp = |u: f64, v: f64| u + (v - u) * t;
        rows.push(Row {
            y,
            left: lerp(ext[a].0, ext[b].0),
            right: lerp(ext[a].1, ext[b].1),
            bridged: true,
        });
    }
    Some(Contour { y_min, step, rows })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_hold_the_extremes_and_gaps_are_bridged() {
        let mut pts = Vec::new();
        for i in 0..=10 {
            let y = i as f64 * 0.01;
            if i == 5 {
                continue; // a gap
            }
            let half = 0.02 + 0.001 * i as f64;
            pts.push(Point3::new(-half, y, 0.0));
            pts.push(Point3::new(half, y, 0.0));
            pts.push(Point3::new(0.0, y, 0.0));
        }
        let c = contour(&pts, 0.01).unwrap();
        assert_eq!(c.rows.len(), 11);
        assert!((c.rows[3].width() - 2.0 * 0.023).abs() < 1e-12);
        assert!(c.rows[5].bridged);
        assert!((c.rows[5].width() - 2.0 * 0.025).abs() < 1e-12);
        assert_eq!(c.polygon().len(), 22);
        assert_eq!(c.row_index(0.031), Some(3));
    }
}
