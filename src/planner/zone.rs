//! Stage E — the graspable zone (paper §II.E, eq. 2): the scan lines whose
//! width between the leftmost and rightmost contour crossing fits the
//! gripper's range, and the runs of contiguous such rows.

use super::contour::Contour;

/// Graspable rows of a contour.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Zone {
    /// Per contour row: does its width fit the gripper?
    pub graspable: Vec<bool>,
    /// Maximal runs of contiguous graspable rows, as `start..end` row ranges.
    pub runs: Vec<std::ops::Range<usize>>,
}

impl Zone {
    pub fn graspable_rows(&self) -> usize {
        self.graspable.iter().filter(|g| **g).count()
    }

    /// Length of the longest run along Y [m].
    pub fn longest_run_m(&self, step: f64) -> f64 {
        self.runs
            .iter()
            .map(|r| (r.len().saturating_sub(1)) as f64 * step)
            .fold(0.0, f64::max)
    }
}

/// A row is graspable when `min_width ≤ width ≤ max_width`.
pub fn graspable_zone(contour: &Contour, min_width: f64, max_width: f64) -> Zone {
    let graspable: Vec<bool> = contour
        .rows
        .iter()
        .map(|r| (min_width..=max_width).contains(&r.width()))
        .collect();
    let mut runs = Vec::new();
    let mut start = None;
    for (n, &g) in graspable.iter().chain(std::iter::once(&false)).enumerate() {
        match (g, start) {
            (true, None) => start = Some(n),
            (false, Some(s)) => {
                runs.push(s..n);
                start = None;
            }
            _ => {}
        }
    }
    Zone { graspable, runs }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::contour::Row;

    #[test]
    fn runs_split_at_wide_rows() {
        let widths = [0.05, 0.06, 0.2, 0.05, 0.05, 0.05, 0.001];
        let rows = widths
            .iter()
            .enumerate()
            .map(|(n, w)| Row {
                y: n as f64 * 0.01,
                left: -w / 2.0,
                right: w / 2.0,
                bridged: false,
            })
            .collect();
        let c = Contour {
            y_min: 0.0,
            step: 0.01,
            rows,
        };
        let z = graspable_zone(&c, 0.005, 0.09);
        assert_eq!(
            z.graspable,
            vec![true, true, false, true, true, true, false]
        );
        assert_eq!(z.runs, vec![0..2, 3..6]);
        assert!((z.longest_run_m(0.01) - 0.02).abs() < 1e-12);
    }
}
