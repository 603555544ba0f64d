//! Robots: a kinematic chain loaded from a URDF at the edge (urdf-rs types
//! never leave `urdf.rs`), forward kinematics by joint name, and the profile
//! a robot is served with (hand–eye transform, gripper, planner overrides).
//!
//! Frames: `world` is the profile's base link; FK gives `world_from_flange`;
//! the profile's `flange_from_sensor` is the hand–eye calibration, so
//! `world_from_sensor = world_from_flange(joints) * flange_from_sensor`.

pub mod collide;
mod ik;
pub mod motion;
mod urdf;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

pub use ik::{IkError, IkOptions};
pub use urdf::{chain_from_str, chain_from_str_in, load_urdf, UrdfError};

use crate::planner::PlannerConfig;

/// The built-in UR5 URDF (kinematics only), compiled in.
pub const UR5_URDF: &str = include_str!("ur5.urdf");

/// How a joint moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    Fixed,
    /// Rotation about a unit axis (child frame) [rad].
    Revolute {
        axis: Unit<Vector3<f64>>,
    },
    /// Translation along a unit axis [m].
    Prismatic {
        axis: Unit<Vector3<f64>>,
    },
}

/// One joint of a chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub name: String,
    /// `parent_from_joint` at zero position.
    pub origin: Isometry3<f64>,
    pub motion: Motion,
    /// Position limits [rad or m]; infinite for continuous joints.
    pub lower: f64,
    pub upper: f64,
}

/// A serial chain from `base` to `tip`, as rigid steps and moving joints.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    pub base: String,
    pub tip: String,
    /// `base_from_chain_start`: fixed transform before the first joint
    /// (non-identity when `base` is not an ancestor of the tip's branch).
    pub prefix: Isometry3<f64>,
    pub joints: Vec<Joint>,
    /// The URDF's `<collision>` elements of the links along the chain.
    pub collision: Vec<LinkGeometry>,
}

/// One `<collision>` element of a link on a chain.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkGeometry {
    pub link: String,
    /// The link's frame is the chain's after this many joints (0: the
    /// chain's start, before the first joint), each with its motion.
    pub after_joints: usize,
    /// `link_from_geometry`.
    pub origin: Isometry3<f64>,
    pub shape: Geometry,
}

/// A collision shape as a URDF gives it (metres; cylinders along z).
#[derive(Debug, Clone, PartialEq)]
pub enum Geometry {
    Box {
        size: [f64; 3],
    },
    Cylinder {
        radius: f64,
        length: f64,
    },
    Capsule {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
    /// A mesh file (resolved against the URDF's folder), scaled per axis.
    Mesh {
        path: std::path::PathBuf,
        scale: [f64; 3],
    },
    /// A mesh whose file was not found (the arm check refuses to run on it;
    /// kinematics do not need it).
    Unresolved {
        filename: String,
    },
}

/// Why joint state could not give a pose. Each names the joint.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum JointError {
    #[error("joint_state: joint {0:?} is missing")]
    Missing(String),
    #[error("joint_state: joint {0:?} is not a joint of this robot")]
    Unknown(String),
    #[error("joint_state: joint {0:?} is given twice")]
    Duplicate(String),
    #[error("joint_state: joint {name:?} position {value} is not finite")]
    NonFinite { name: String, value: f64 },
    #[error(
        "joint_state: joint {name:?} position {value} rad is outside its limits [{lower}, {upper}]"
    )]
    OutOfLimits {
        name: String,
        value: f64,
        lower: f64,
        upper: f64,
    },
    #[error("joint_state: {names} names but {positions} positions")]
    LengthMismatch { names: usize, positions: usize },
}

impl Chain {
    /// Names of the moving joints, base to tip.
    pub fn joint_names(&self) -> impl Iterator<Item = &str> {
        self.joints
            .iter()
            .filter(|j| j.motion != Motion::Fixed)
            .map(|j| j.name.as_str())
    }

    /// Positions in chain order from `(name, position)` pairs, checking that
    /// every moving joint is given once, finite and within its limits.
    pub fn positions(&self, names: &[String], positions: &[f64]) -> Result<Vec<f64>, JointError> {
        if names.len() != positions.len() {
            return Err(JointError::LengthMismatch {
                names: names.len(),
                positions: positions.len(),
            });
        }
        for (k, n) in names.iter().enumerate() {
            if names[..k].contains(n) {
                return Err(JointError::Duplicate(n.clone()));
            }
            if !self.joint_names().any(|j| j == n) {
                return Err(JointError::Unknown(n.clone()));
            }
        }
        self.joints
            .iter()
            .filter(|j| j.motion != Motion::Fixed)
            .map(|j| {
                let k = names
                    .iter()
                    .position(|n| *n == j.name)
                    .ok_or_else(|| JointError::Missing(j.name.clone()))?;
                let value = positions[k];
                if !value.is_finite() {
                    return Err(JointError::NonFinite {
                        name: j.name.clone(),
                        value,
                    });
                }
                if value < j.lower || value > j.upper {
                    return Err(JointError::OutOfLimits {
                        name: j.name.clone(),
                        value,
                        lower: j.lower,
                        upper: j.upper,
                    });
                }
                Ok(value)
            })
            .collect()
    }

    /// Walks the chain at `q`: `at_joint` sees `base_from_joint` of every
    /// joint before its own motion, `after_joint` the frame after it;
    /// returns `base_from_tip`.
    fn walk(
        &self,
        q: &[f64],
        mut at_joint: impl FnMut(&Isometry3<f64>),
        mut after_joint: impl FnMut(&Isometry3<f64>),
    ) -> Isometry3<f64> {
        let mut t = self.prefix;
        let mut k = 0;
        for j in &self.joints {
            t *= j.origin;
            at_joint(&t);
            match j.motion {
                Motion::Fixed => {}
                Motion::Revolute { axis } => {
                    t *= UnitQuaternion::from_axis_angle(&axis, q[k]);
                    k += 1;
                }
                Motion::Prismatic { axis } => {
                    t *= Translation3::from(axis.into_inner() * q[k]);
                    k += 1;
                }
            }
            after_joint(&t);
        }
        t
    }

    /// Every joint's origin at `q` and then the tip, base frame, base to tip.
    pub fn origins(&self, q: &[f64]) -> Vec<nalgebra::Point3<f64>> {
        let mut out = Vec::with_capacity(self.joints.len() + 1);
        let tip = self.walk(
            q,
            |t| out.push(nalgebra::Point3::from(t.translation.vector)),
            |_| {},
        );
        out.push(nalgebra::Point3::from(tip.translation.vector));
        out
    }

    /// `base_from_tip` for positions in chain order (as from [`Chain::positions`]).
    pub fn forward(&self, q: &[f64]) -> Isometry3<f64> {
        self.walk(q, |_| {}, |_| {})
    }

    /// `base_from_frame` after each joint's motion, the chain's start first:
    /// entry `k` is the frame of links hanging after `k` joints.
    pub fn frames(&self, q: &[f64]) -> Vec<Isometry3<f64>> {
        let mut out = Vec::with_capacity(self.joints.len() + 1);
        out.push(self.prefix);
        self.walk(q, |_| {}, |t| out.push(*t));
        out
    }
}

/// A robot as the service knows it.
#[derive(Debug, Clone)]
pub struct RobotProfile {
    pub id: String,
    /// Base link → flange link; `None` for a robot without a URDF (requests
    /// then give `world_from_sensor`).
    pub chain: Option<Chain>,
    /// The hand–eye transform.
    pub flange_from_sensor: Isometry3<f64>,
    /// The planner's parameters for this robot (gripper included).
    pub planner: PlannerConfig,
}

impl RobotProfile {
    /// The built-in UR5: world = UR's `base` frame, flange = `tool0`, a
    /// camera 0.1 m out along the flange z looking forward, default gripper.
    pub fn builtin_ur5() -> Self {
        let chain = urdf::chain_from_str(UR5_URDF, "base", "tool0", "built-in ur5.urdf")
            .expect("the built-in UR5 URDF is valid");
        Self {
            id: "ur5".into(),
            chain: Some(chain),
            flange_from_sensor: Isometry3::translation(0.0, 0.0, 0.1),
            planner: PlannerConfig::default(),
        }
    }

    /// `world_from_sensor` from named joint positions.
    pub fn world_from_sensor(
        &self,
        names: &[String],
        positions: &[f64],
    ) -> Result<Isometry3<f64>, JointError> {
        match &self.chain {
            Some(chain) => {
                let q = chain.positions(names, positions)?;
                Ok(chain.forward(&q) * self.flange_from_sensor)
            }
            None => match names.first() {
                Some(n) => Err(JointError::Unknown(n.clone())),
                None => Ok(self.flange_from_sensor),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_ur5_zero_pose_matches_the_published_flange_position() {
        let p = RobotProfile::builtin_ur5();
        let chain = p.chain.unwrap();
        let names: Vec<String> = chain.joint_names().map(String::from).collect();
        assert_eq!(names.len(), 6);
        let q = chain.positions(&names, &[0.0; 6]).unwrap();
        let t = chain.forward(&q).translation.vector;
        // SOURCES.md: tool0 at (−0.81725, −0.19145, −0.00549) in `base` at zero joints.
        assert!(
            (t - Vector3::new(-0.81725, -0.19145, -0.005491)).norm() < 1e-6,
            "{t}"
        );
    }

    #[test]
    fn joint_errors_name_the_joint() {
        let chain = RobotProfile::builtin_ur5().chain.unwrap();
        let mut names: Vec<String> = chain.joint_names().map(String::from).collect();
        let mut q = vec![0.0; 6];
        q[2] = 4.0;
        let e = chain.positions(&names, &q).unwrap_err();
        assert!(e.to_string().contains("elbow_joint"), "{e}");
        q[2] = f64::NAN;
        assert!(matches!(
            chain.positions(&names, &q),
            Err(JointError::NonFinite { .. })
        ));
        names[5] = "wrist_4_joint".into();
        assert_eq!(
            chain.positions(&names, &[0.0; 6]),
            Err(JointError::Unknown("wrist_4_joint".into()))
        );
        assert!(matches!(
            chain.positions(&names[..5], &[0.0; 5]),
            Err(JointError::Missing(_))
        ));
    }
}
