//! Arm motions for a grasp, independent of any controller's protocol: the
//! joint targets of pre-grasp, grasp and lift (IK), and the check of a path
//! of moves against the table plane. The UR client turns these into
//! URScript; the simulator's benchmark asks whether a grasp could be carried
//! out with every move clear. All poses are in the robot's base frame;
//! joints in rad, base to wrist 3, for six-joint arms.

use nalgebra::{Isometry3, Translation3};

use super::collide::{self, ArmModel, Hand, Obstacles};
use super::{IkOptions, RobotProfile};
use crate::planner::Grasp;

/// One move of a path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Move {
    /// Joint-space move to these joints (interpolated in joint space).
    Joint([f64; 6]),
    /// Straight-line tool move to where these joints put the tool.
    Linear([f64; 6]),
}

impl Move {
    pub fn joints(&self) -> &[f64; 6] {
        match self {
            Self::Joint(q) | Self::Linear(q) => q,
        }
    }
}

/// The hand on the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reach {
    /// flange → TCP along the flange z [m]: the gripper's length to the
    /// point midway between its pads.
    pub tcp_offset_m: f64,
    /// How far to lift after closing, along the base z [m].
    pub lift_m: f64,
    /// How far every link past the shoulder and the gripper's palm must
    /// stay from the table plane and the scene's points along each move
    /// (the fingers: from the points; above the table) [m].
    pub table_clearance_m: f64,
}

impl Default for Reach {
    fn default() -> Self {
        Self {
            tcp_offset_m: 0.15,
            lift_m: 0.10,
            table_clearance_m: 0.01,
        }
    }
}

/// The grasp's joint targets.
#[derive(Debug, Clone)]
pub struct GraspMotion {
    pub pre_grasp: [f64; 6],
    pub grasp: [f64; 6],
    pub lift: [f64; 6],
}

/// Joints that put the TCP (`tcp_offset_m` along the flange z) at
/// `world_from_tcp`, nearest `near`.
pub fn tcp_ik(
    robot: &RobotProfile,
    world_from_tcp: &Isometry3<f64>,
    tcp_offset_m: f64,
    near: &[f64],
) -> Result<[f64; 6], String> {
    let chain = robot
        .chain
        .as_ref()
        .ok_or("the robot has no kinematic chain")?;
    let tcp_from_flange = Translation3::new(0.0, 0.0, -tcp_offset_m);
    let world_from_flange = world_from_tcp * tcp_from_flange;
    let q = chain
        .inverse(&world_from_flange, near, &IkOptions::default())
        .map_err(|e| e.to_string())?;
    q.try_into()
        .map_err(|_| "the motions are for six-joint arms".to_string())
}

/// The hand turned half a turn about its approach axis: the same grasp for
/// a two-finger gripper (the pads swap), with the wrist on the other side.
pub fn half_turned(world_from_hand: Isometry3<f64>, turned: bool) -> Isometry3<f64> {
    if turned {
        let half = nalgebra::UnitQuaternion::from_axis_angle(
            &nalgebra::Vector3::z_axis(),
            std::f64::consts::PI,
        );
        world_from_hand * half
    } else {
        world_from_hand
    }
}

/// The joints of pre-grasp, grasp and lift, each solved nearest the one
/// before; `turned`: with the hand half-turned.
pub fn grasp_motion(
    robot: &RobotProfile,
    grasp: &Grasp,
    reach: &Reach,
    current: &[f64; 6],
    turned: bool,
) -> Result<GraspMotion, String> {
    let world_from_pregrasp = half_turned(grasp.pre_grasp.to_isometry(), turned);
    let world_from_tcp = half_turned(grasp.world_from_tcp(), turned);
    // Straight up in the base frame: a world-side translation.
    let world_from_lifted = Translation3::new(0.0, 0.0, reach.lift_m) * world_from_tcp;
    let offset = reach.tcp_offset_m;
    let pre_grasp = tcp_ik(robot, &world_from_pregrasp, offset, current)
        .map_err(|e| format!("pre-grasp: {e}"))?;
    let grasp =
        tcp_ik(robot, &world_from_tcp, offset, &pre_grasp).map_err(|e| format!("grasp: {e}"))?;
    let lift =
        tcp_ik(robot, &world_from_lifted, offset, &grasp).map_err(|e| format!("lift: {e}"))?;
    Ok(GraspMotion {
        pre_grasp,
        grasp,
        lift,
    })
}

/// What moves are checked against: the arm's shapes and what is around it.
#[derive(Debug, Clone, Copy)]
pub struct Surroundings<'a> {
    pub arm: &'a ArmModel,
    pub obstacles: &'a Obstacles,
}

/// Checks a path of moves from `from` ([`collide::check_moves`]): every
/// link past the mount, the palm and the fingers (at `opening_m`) along
/// each move — joint moves sampled in joint space, linear moves along the
/// tool's line by IK — against the table plane and the scene's points, by
/// `reach.table_clearance_m`. From move `target_from` on, the hand may
/// touch the target.
pub fn check_clearance(
    robot: &RobotProfile,
    around: &Surroundings<'_>,
    from: &[f64; 6],
    moves: &[Move],
    reach: &Reach,
    opening_m: f64,
    target_from: usize,
) -> Result<(), String> {
    let chain = robot
        .chain
        .as_ref()
        .ok_or("the robot has no kinematic chain")?;
    let g = &robot.planner.gripper;
    let hand = Hand {
        tcp_offset_m: reach.tcp_offset_m,
        opening_m,
        finger_depth_m: g.finger_depth_m,
        finger_thickness_m: g.finger_thickness_m,
        hand_width_m: g.hand_width_m,
    };
    collide::check_moves(
        around.arm,
        chain,
        &hand,
        from,
        moves,
        around.obstacles,
        reach.table_clearance_m,
        target_from,
    )
}

/// When a direct move to the pre-grasp would dip into the table: go this far
/// above it first, then down in a straight line [m].
pub const APPROACH_FROM_ABOVE_M: f64 = 0.15;

/// IK seeds: the current joints, then elbow-up postures of a UR-like arm at
/// the current base angle — `Chain::inverse` returns the solution nearest its
/// seed, so each seed picks a branch.
pub fn seeds(current: &[f64; 6]) -> Vec<[f64; 6]> {
    let (pan, tool) = (current[0], current[5]);
    let mut out = vec![*current];
    for (lift, elbow, wrist) in [
        (-1.6, 1.9, -1.9),
        (-1.0, 1.6, -2.2),
        (-0.6, 1.0, -2.0),
        (-1.3, 2.3, -2.6),
    ] {
        out.push([pan, lift, elbow, wrist, -1.57, tool]);
    }
    out
}

/// The first path, over the IK seeds, whose moves stay clear
/// ([`check_clearance`], the hand at `opening_m`, the target touchable
/// from move `target_from` of a path on; `None`: never); else the first
/// reason.
pub fn clear_path<T>(
    robot: &RobotProfile,
    around: &Surroundings<'_>,
    reach: &Reach,
    current: &[f64; 6],
    opening_m: f64,
    target_from: impl Fn(&[Move]) -> Option<usize>,
    build: impl Fn(&[f64; 6]) -> Result<(T, Vec<Move>), String>,
) -> Result<(T, Vec<Move>), String> {
    let mut first_error = None;
    for seed in seeds(current) {
        let checked = build(&seed).and_then(|(found, moves)| {
            let exempt = target_from(&moves).unwrap_or(usize::MAX);
            check_clearance(robot, around, current, &moves, reach, opening_m, exempt)?;
            Ok((found, moves))
        });
        match checked {
            Ok(path) => return Ok(path),
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    Err(first_error.unwrap_or_else(|| "no path".into()))
}

/// The grasp as a path from `current` — pre-grasp, approach, lift — whose
/// moves are clear: straight to the pre-grasp, else first to 0.15 m above
/// it and down in a line; each with the hand as planned, then half-turned;
/// each from every IK seed. Else the plainest attempt's reason. The moves
/// are the pre-grasp (one or two), the approach and the lift; the hand may
/// touch the target in the last two.
pub fn grasp_path(
    robot: &RobotProfile,
    grasp: &Grasp,
    reach: &Reach,
    current: &[f64; 6],
    around: &Surroundings<'_>,
) -> Result<(GraspMotion, Vec<Move>), String> {
    let path = |seed: &[f64; 6], turned: bool, raise_m: f64| {
        let m = grasp_motion(robot, grasp, reach, seed, turned)?;
        let mut moves = Vec::new();
        if raise_m > 0.0 {
            let above = Translation3::new(0.0, 0.0, raise_m)
                * half_turned(grasp.pre_grasp.to_isometry(), turned);
            let q = tcp_ik(robot, &above, reach.tcp_offset_m, &m.pre_grasp)
                .map_err(|e| format!("above the pre-grasp: {e}"))?;
            moves.push(Move::Joint(q));
            moves.push(Move::Linear(m.pre_grasp));
        } else {
            moves.push(Move::Joint(m.pre_grasp));
        }
        moves.extend([Move::Linear(m.grasp), Move::Linear(m.lift)]);
        Ok((m, moves))
    };
    let mut first = None;
    for raise_m in [0.0, APPROACH_FROM_ABOVE_M] {
        for turned in [false, true] {
            let approach = |m: &[Move]| Some(m.len().saturating_sub(2));
            match clear_path(
                robot,
                around,
                reach,
                current,
                grasp.opening_m,
                approach,
                |s| path(s, turned, raise_m),
            ) {
                Ok(p) => return Ok(p),
                Err(e) => {
                    first.get_or_insert(e);
                }
            }
        }
    }
    Err(first.unwrap_or_else(|| "no path".into()))
}
