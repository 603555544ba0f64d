//! Inverse kinematics for any serial [`Chain`]: damped least squares on the
//! geometric Jacobian, started from the current joints and from a set of
//! branch seeds, keeping the solution within limits nearest the current
//! joints. An unreachable pose is reported as such, never approximated.

use nalgebra::{Isometry3, Matrix6, Vector3, Vector6};

use super::{Chain, Motion};

/// Why no joint solution was returned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum IkError {
    #[error("pose unreachable: best residual {position_m:.4} m / {angle_rad:.4} rad from {seeds} starts")]
    Unreachable {
        position_m: f64,
        angle_rad: f64,
        seeds: usize,
    },
    #[error("the chain has no moving joints")]
    NoJoints,
}

/// Tolerances and effort for [`Chain::inverse`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// Accepted position error [m].
    pub position_tolerance_m: f64,
    /// Accepted orientation error [rad].
    pub angle_tolerance_rad: f64,
    /// Iterations per start.
    pub max_iterations: usize,
    /// Damping λ of the least-squares step.
    pub damping: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            position_tolerance_m: 1e-6,
            angle_tolerance_rad: 1e-6,
            max_iterations: 300,
            damping: 0.05,
        }
    }
}

/// Iterations without a 0.1 % gain after which a start is abandoned.
const STALL_ITERATIONS: usize = 25;

/// A moving joint's origin and axis in the base frame, and whether it turns.
type JointFrame = (Vector3<f64>, Vector3<f64>, bool);

impl Chain {
    /// Frames of the moving joints at `q`: origin and axis in the base frame,
    /// and the tip pose.
    fn joint_frames(&self, q: &[f64]) -> (Vec<JointFrame>, Isometry3<f64>) {
        let mut t = self.prefix;
        let mut k = 0;
        let mut frames = Vec::with_capacity(q.len());
        for j in &self.joints {
            t *= j.origin;
            match j.motion {
                Motion::Fixed => {}
                Motion::Revolute { axis } => {
                    frames.push((t.translation.vector, t.rotation * axis.into_inner(), true));
                    t *= nalgebra::UnitQuaternion::from_axis_angle(&axis, q[k]);
                    k += 1;
                }
                Motion::Prismatic { axis } => {
                    frames.push((t.translation.vector, t.rotation * axis.into_inner(), false));
                    t *= nalgebra::Translation3::from(axis.into_inner() * q[k]);
                    k += 1;
                }
            }
        }
        (frames, t)
    }

    fn limits(&self) -> Vec<(f64, f64)> {
        self.joints
            .iter()
            .filter(|j| j.motion != Motion::Fixed)
            .map(|j| (j.lower, j.upper))
            .collect()
    }

    /// Position and orientation error of `tip` against `target` (base frame).
    fn error(tip: &Isometry3<f64>, target: &Isometry3<f64>) -> Vector6<f64> {
        let dp = target.translation.vector - tip.translation.vector;
        let dr = (target.rotation * tip.rotation.inverse()).scaled_axis();
        Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
    }

    fn solve_from(
        &self,
        target: &Isometry3<f64>,
        seed: &[f64],
        o: &IkOptions,
    ) -> (Vec<f64>, f64, f64) {
        let limits = self.limits();
        let mut q = seed.to_vec();
        let n = q.len();
        let mut best = (q.clone(), f64::INFINITY, f64::INFINITY);
        // The last iteration that cut the error by at least 0.1 %.
        let mut last_gain = 0;
        for it in 0..o.max_iterations {
            let (frames, tip) = self.joint_frames(&q);
            let e = Self::error(&tip, target);
            let (ep, er) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
            if ep + er < (best.1 + best.2) * (1.0 - 1e-3) {
                last_gain = it;
            }
            if ep + er < best.1 + best.2 {
                best = (q.clone(), ep, er);
            }
            if ep <= o.position_tolerance_m && er <= o.angle_tolerance_rad {
                break;
            }
            // Stalled (a pose out of reach, or a limit in the way): the other
            // starts will do better than more steps from here.
            if it - last_gain > STALL_ITERATIONS {
                break;
            }
            // Geometric Jacobian, 6 × n (n ≤ 6 handled by padding with zeros).
            let mut jac = nalgebra::DMatrix::<f64>::zeros(6, n);
            for (k, (origin, axis, revolute)) in frames.iter().enumerate() {
                let col = if *revolute {
                    let v = axis.cross(&(tip.translation.vector - origin));
                    Vector6::new(v.x, v.y, v.z, axis.x, axis.y, axis.z)
                } else {
                    Vector6::new(axis.x, axis.y, axis.z, 0.0, 0.0, 0.0)
                };
                jac.set_column(k, &col);
            }
            let jjt = &jac * jac.transpose() + Matrix6::identity() * (o.damping * o.damping);
            let Some(step) = jjt
                .lu()
                .solve(&nalgebra::DVector::from_column_slice(e.as_slice()))
            else {
                break;
            };
            let dq = jac.transpose() * step;
            for k in 0..n {
                let (lo, hi) = limits[k];
                q[k] = (q[k] + dq[k]).clamp(lo, hi);
            }
        }
        best
    }

    /// The first moving joint's origin (base frame; no joint moves it) and
    /// an upper bound on the tip's distance from it: the lengths of every
    /// later step, plus each later prismatic joint's longest stroke.
    fn reach_sphere(&self) -> Option<(Vector3<f64>, f64)> {
        let first = self.joints.iter().position(|j| j.motion != Motion::Fixed)?;
        let mut t = self.prefix;
        for j in &self.joints[..=first] {
            t *= j.origin;
        }
        let mut radius = 0.0;
        for j in &self.joints[first + 1..] {
            radius += j.origin.translation.vector.norm();
        }
        for j in &self.joints[first..] {
            if let Motion::Prismatic { .. } = j.motion {
                radius += j.lower.abs().max(j.upper.abs());
            }
        }
        Some((t.translation.vector, radius))
    }

    /// Joint positions (chain order) that put the tip at `target`
    /// (`base_from_tip`), within limits, nearest to `current`.
    pub fn inverse(
        &self,
        target: &Isometry3<f64>,
        current: &[f64],
        options: &IkOptions,
    ) -> Result<Vec<f64>, IkError> {
        let n = current.len();
        if n == 0 {
            return Err(IkError::NoJoints);
        }
        // Beyond the arm's reach whatever the joints: say so at once instead
        // of running every start to its iteration limit.
        if let Some((origin, radius)) = self.reach_sphere() {
            let d = (target.translation.vector - origin).norm();
            if radius.is_finite() && d > radius + options.position_tolerance_m {
                return Err(IkError::Unreachable {
                    position_m: d - radius,
                    angle_rad: 0.0,
                    seeds: 0,
                });
            }
        }
        // Starts: the current joints, then branch seeds (each joint at ±π/2 steps
        // for the first three, the wrist as is), nearest first.
        let mut seeds: Vec<Vec<f64>> = vec![current.to_vec()];
        let offsets = [
            0.0,
            std::f64::consts::PI,
            -std::f64::consts::FRAC_PI_2,
            std::f64::consts::FRAC_PI_2,
        ];
        for a in offsets {
            for b in [0.0, -1.0, 1.0] {
                for c in [0.0, -1.5, 1.5] {
                    let mut s = current.to_vec();
                    s[0] += a;
                    if n > 1 {
                        s[1] += b;
                    }
                    if n > 2 {
                        s[2] = if c == 0.0 { s[2] } else { c };
                    }
                    seeds.push(s);
                }
            }
        }
        let limits = self.limits();
        let distance = |q: &[f64]| {
            q.iter()
                .zip(current)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
        };
        let mut found: Option<Vec<f64>> = None;
        let mut best_err = (f64::INFINITY, f64::INFINITY);
        for (k, seed) in seeds.iter().enumerate() {
            let seed: Vec<f64> = seed
                .iter()
                .zip(&limits)
                .map(|(v, (lo, hi))| v.clamp(*lo, *hi))
                .collect();
            let (q, ep, er) = self.solve_from(target, &seed, options);
            if ep + er < best_err.0 + best_err.1 {
                best_err = (ep, er);
            }
            if ep <= options.position_tolerance_m && er <= options.angle_tolerance_rad {
                if found.as_ref().is_none_or(|f| distance(&q) < distance(f)) {
                    found = Some(q);
                }
                // The current joints' own solution is as near as it gets.
                if k == 0 {
                    break;
                }
            }
        }
        found.ok_or(IkError::Unreachable {
            position_m: best_err.0,
            angle_rad: best_err.1,
            seeds: seeds.len(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::geom::SplitMix64;
    use crate::robot::RobotProfile;

    #[test]
    fn ik_round_trips_fk_on_random_reachable_poses() {
        let chain = RobotProfile::builtin_ur5().chain.unwrap();
        let mut rng = SplitMix64::new(77);
        let o = IkOptions::default();
        for _ in 0..100 {
            let q: Vec<f64> = (0..6).map(|_| (rng.unit() * 2.0 - 1.0) * 2.5).collect();
            let target = chain.forward(&q);
            // Start a little away from the answer, as a robot between views would be.
            let current: Vec<f64> = q.iter().map(|v| v + (rng.unit() - 0.5) * 0.6).collect();
            let sol = chain.inverse(&target, &current, &o).unwrap();
            let got = chain.forward(&sol);
            assert!((got.translation.vector - target.translation.vector).norm() < 1e-5);
            assert!(got.rotation.angle_to(&target.rotation) < 1e-5);
        }
    }

    /// The reach bound never refuses a reachable pose: every FK sample lies inside it.
    #[test]
    fn reach_sphere_holds_every_reachable_tip() {
        let chain = RobotProfile::builtin_ur5().chain.unwrap();
        let (origin, radius) = chain.reach_sphere().unwrap();
        assert!((0.9..1.3).contains(&radius), "UR5 reach bound {radius}");
        let mut rng = SplitMix64::new(5);
        let mut farthest: f64 = 0.0;
        for _ in 0..2000 {
            let q: Vec<f64> = (0..6).map(|_| (rng.unit() * 2.0 - 1.0) * 3.1).collect();
            let d = (chain.forward(&q).translation.vector - origin).norm();
            farthest = farthest.max(d);
        }
        assert!(farthest <= radius, "{farthest} > {radius}");
        // Loose (perpendicular offsets count in full) but the right size.
        assert!(farthest > radius - 0.35, "{farthest} vs {radius}");
    }

    #[test]
    fn out_of_reach_is_reported_unreachable() {
        let chain = RobotProfile::builtin_ur5().chain.unwrap();
        let far = Isometry3::translation(2.0, 0.0, 0.5);
        let e = chain
            .inverse(
                &far,
                &[0.0, -1.0, 1.0, -1.0, -1.5, 0.0],
                &IkOptions::default(),
            )
            .unwrap_err();
        assert!(matches!(e, IkError::Unreachable { .. }), "{e}");
    }
}
