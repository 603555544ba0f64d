//! URDF loading: the only place urdf-rs types are seen. Parses once and
//! returns our [`Chain`].

use std::path::Path;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use super::{Chain, Joint, Motion};

/// Why a URDF could not give a chain. Names the file and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{source_name}: {what}")]
pub struct UrdfError {
    pub source_name: String,
    pub what: String,
}

/// Loads the chain `base → tip` from the URDF file at `path`.
pub fn load_urdf(path: &Path, base: &str, tip: &str) -> Result<Chain, UrdfError> {
    let text = std::fs::read_to_string(path).map_err(|e| UrdfError {
        source_name: path.display().to_string(),
        what: e.to_string(),
    })?;
    chain_from_str(&text, base, tip, &path.display().to_string())
}

fn iso(o: &urdf_rs::Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(o.xyz[0], o.xyz[1], o.xyz[2]),
        UnitQuaternion::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2]),
    )
}

/// Parses URDF text; `source_name` names it in errors.
pub fn chain_from_str(
    text: &str,
    base: &str,
    tip: &str,
    source_name: &str,
) -> Result<Chain, UrdfError> {
    let err = |what: String| UrdfError {
        source_name: source_name.to_string(),
        what,
    };
    let robot = urdf_rs::read_from_string(text).map_err(|e| err(e.to_string()))?;
    for link in [base, tip] {
        if !robot.links.iter().any(|l| l.name == link) {
            return Err(err(format!("no link named {link:?}")));
        }
    }
    // Path from the tree's root to `link`, as joint indices.
    let path_to = |link: &str| -> Result<Vec<usize>, UrdfError> {
        let mut path = Vec::new();
        let mut at = link.to_string();
        while let Some(k) = robot.joints.iter().position(|j| j.child.link == at) {
            if path.len() > robot.joints.len() {
                return Err(err("the joint tree has a cycle".into()));
            }
            path.push(k);
            at = robot.joints[k].parent.link.clone();
        }
        path.reverse();
        Ok(path)
    };
    let to_base = path_to(base)?;
    let to_tip = path_to(tip)?;
    // Joints shared by both paths cancel; the base's own branch must be fixed.
    let common = to_base
        .iter()
        .zip(&to_tip)
        .take_while(|(a, b)| a == b)
        .count();
    let mut root_from_base = Isometry3::identity();
    for &k in &to_base[common..] {
        let j = &robot.joints[k];
        if !matches!(j.joint_type, urdf_rs::JointType::Fixed) {
            return Err(err(format!(
                "base link {base:?} hangs from moving joint {:?}; choose a base above the arm",
                j.name
            )));
        }
        root_from_base *= iso(&j.origin);
    }
    let mut joints = Vec::new();
    for &k in &to_tip[common..] {
        let j = &robot.joints[k];
        let axis = Unit::try_new(
            Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]),
            1e-9,
        );
        let motion = match j.joint_type {
            urdf_rs::JointType::Fixed => Motion::Fixed,
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => Motion::Revolute {
                axis: axis.ok_or_else(|| err(format!("joint {:?} has a zero axis", j.name)))?,
            },
            urdf_rs::JointType::Prismatic => Motion::Prismatic {
                axis: axis.ok_or_else(|| err(format!("joint {:?} has a zero axis", j.name)))?,
            },
            ref other => {
                return Err(err(format!(
                    "joint {:?}: type {other:?} is not supported",
                    j.name
                )))
            }
        };
        let continuous = matches!(j.joint_type, urdf_rs::JointType::Continuous);
        let (lower, upper) = if continuous || motion == Motion::Fixed {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            (j.limit.lower, j.limit.upper)
        };
        joints.push(Joint {
            name: j.name.clone(),
            origin: iso(&j.origin),
            motion,
            lower,
            upper,
        });
    }
    Ok(Chain {
        base: base.to_string(),
        tip: tip.to_string(),
        prefix: root_from_base.inverse(),
        joints,
    })
}
