//! URDF loading: the only place urdf-rs types are seen. Parses once and
//! returns our [`Chain`].

use std::path::Path;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use super::{Chain, Geometry, Joint, LinkGeometry, Motion};

/// Why a URDF could not give a chain. Names the file and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{source_name}: {what}")]
pub struct UrdfError {
    pub source_name: String,
    pub what: String,
}

/// Whether `text` is well-formed XML as quick-xml reads it, every
/// element's attributes included; else where and why not.
fn well_formed(text: &str) -> Result<(), String> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(text);
    let at = |r: &quick_xml::Reader<&[u8]>| r.error_position();
    loop {
        match reader.read_event() {
            Err(e) => return Err(format!("not well-formed XML at byte {}: {e}", at(&reader))),
            Ok(Event::Eof) => return Ok(()),
            Ok(Event::Start(e) | Event::Empty(e)) => {
                for a in e.attributes().with_checks(true) {
                    if let Err(e) = a {
                        let pos = reader.buffer_position();
                        return Err(format!("not well-formed XML near byte {pos}: {e}"));
                    }
                }
            }
            Ok(_) => {}
        }
    }
}

/// Loads the chain `base → tip` from the URDF file at `path`.
pub fn load_urdf(path: &Path, base: &str, tip: &str) -> Result<Chain, UrdfError> {
    let text = std::fs::read_to_string(path).map_err(|e| UrdfError {
        source_name: path.display().to_string(),
        what: e.to_string(),
    })?;
    chain_from_str_in(&text, base, tip, &path.display().to_string(), path.parent())
}

fn iso(o: &urdf_rs::Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(o.xyz[0], o.xyz[1], o.xyz[2]),
        UnitQuaternion::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2]),
    )
}

/// Parses URDF text; `source_name` names it in errors. Mesh files are
/// resolved against the working folder.
pub fn chain_from_str(
    text: &str,
    base: &str,
    tip: &str,
    source_name: &str,
) -> Result<Chain, UrdfError> {
    chain_from_str_in(text, base, tip, source_name, None)
}

/// Where mesh `filename` of a URDF in `dir` is: a plain path relative to
/// `dir`; a `package://` or `file://` one by its name under `dir` (at most
/// four folders deep), preferring a path with `collision` in it — a URDF
/// copied out of its ROS package keeps its meshes beside it, not where the
/// package was.
fn resolve_mesh(filename: &str, dir: &Path) -> Option<std::path::PathBuf> {
    if let Some(rest) = filename.strip_prefix("file://") {
        let p = Path::new(rest);
        return p.exists().then(|| p.to_path_buf());
    }
    let Some(rest) = filename.strip_prefix("package://") else {
        let p = dir.join(filename);
        return p.exists().then_some(p);
    };
    let name = Path::new(rest).file_name()?;
    let mut found = Vec::new();
    let mut stack = vec![(dir.to_path_buf(), 0)];
    while let Some((d, depth)) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() && depth < 4 {
                stack.push((p, depth + 1));
            } else if p.file_name() == Some(name) {
                found.push(p);
            }
        }
    }
    found.sort();
    found
        .iter()
        .find(|p| p.to_string_lossy().contains("collision"))
        .or(found.first())
        .cloned()
}

/// As [`chain_from_str`], with mesh files resolved against `dir` (the
/// URDF's folder); `None`: the working folder.
pub fn chain_from_str_in(
    text: &str,
    base: &str,
    tip: &str,
    source_name: &str,
    dir: Option<&Path>,
) -> Result<Chain, UrdfError> {
    let err = |what: String| UrdfError {
        source_name: source_name.to_string(),
        what,
    };
    well_formed(text).map_err(err)?;
    // urdf-rs re-serialises what RustyXML's lenient parser made of the
    // text, and RustyXML's Display panics on some input it accepted (a
    // namespace without a bound prefix; `fuzz/run.sh urdf` found one that
    // `well_formed` now turns away): a malformed file, not a crash.
    let robot = std::panic::catch_unwind(|| urdf_rs::read_from_string(text))
        .map_err(|_| err("the URDF parser failed on this XML".into()))?
        .map_err(|e| err(e.to_string()))?;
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
    let mut collision = Vec::new();
    let dir = dir.unwrap_or(Path::new("."));
    let mut add_geometry = |link_name: &str, after_joints: usize| {
        let Some(link) = robot.links.iter().find(|l| l.name == link_name) else {
            return;
        };
        for c in &link.collision {
            let shape = match &c.geometry {
                urdf_rs::Geometry::Box { size } => Geometry::Box { size: **size },
                urdf_rs::Geometry::Cylinder { radius, length } => Geometry::Cylinder {
                    radius: *radius,
                    length: *length,
                },
                urdf_rs::Geometry::Capsule { radius, length } => Geometry::Capsule {
                    radius: *radius,
                    length: *length,
                },
                urdf_rs::Geometry::Sphere { radius } => Geometry::Sphere { radius: *radius },
                urdf_rs::Geometry::Mesh { filename, scale } => match resolve_mesh(filename, dir) {
                    Some(path) => Geometry::Mesh {
                        path,
                        scale: scale.as_deref().copied().unwrap_or([1.0; 3]),
                    },
                    None => Geometry::Unresolved {
                        filename: format!("{filename} (not found under {})", dir.display()),
                    },
                },
            };
            collision.push(LinkGeometry {
                link: link_name.to_string(),
                after_joints,
                origin: iso(&c.origin),
                shape,
            });
        }
    };
    // The link the chain starts from: the common ancestor of base and tip.
    let start = to_tip
        .get(common)
        .map(|&k| robot.joints[k].parent.link.clone())
        .unwrap_or_else(|| tip.to_string());
    add_geometry(&start, 0);
    for (n, &k) in to_tip[common..].iter().enumerate() {
        add_geometry(&robot.joints[k].child.link, n + 1);
    }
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
        collision,
    })
}
