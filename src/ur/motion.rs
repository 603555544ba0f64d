//! Arm motions for the reference client as URScript steps: the grasp's
//! program (the robot-level path of `robot::motion`, with the gripper's
//! lines between its moves) and the move to a next view, each checked with
//! the arm's volumes against the table plane graspd reports and the points
//! of the last view. All poses are in the robot's base frame; joints in rad,
//! base to wrist 3.

use super::client::Options;
use super::script::Step;
use crate::planner::{Grasp, NextView};
pub use crate::robot::motion::GraspMotion;
pub use crate::robot::motion::Surroundings;
use crate::robot::motion::{self, Move, Reach};
use crate::robot::RobotProfile;
use crate::sim::episode::reach_view;

impl Options {
    /// The hand on the arm, for the robot-level motions.
    pub fn reach(&self) -> Reach {
        Reach {
            tcp_offset_m: self.tcp_offset_m,
            lift_m: self.lift_m,
            table_clearance_m: self.table_clearance_m,
        }
    }
}

/// The joints of pre-grasp, grasp and lift, each solved nearest the one before.
pub fn grasp_motion(
    robot: &RobotProfile,
    grasp: &Grasp,
    options: &Options,
    current: &[f64; 6],
) -> Result<GraspMotion, String> {
    motion::grasp_motion(robot, grasp, &options.reach(), current, false)
}

/// The moves of a program (its other statements do not move the arm).
fn moves_of(steps: &[Step]) -> Vec<Move> {
    steps
        .iter()
        .filter_map(|s| match s {
            Step::MoveJ(q) => Some(Move::Joint(*q)),
            Step::MoveL(q) => Some(Move::Linear(*q)),
            _ => None,
        })
        .collect()
}

/// Checks a program's path (`robot::motion::check_clearance` on its
/// moves), the gripper open to `opening_m`, never touching a target.
pub fn check_clearance(
    robot: &RobotProfile,
    around: &Surroundings<'_>,
    from: &[f64; 6],
    steps: &[Step],
    options: &Options,
    opening_m: f64,
) -> Result<(), String> {
    let moves = moves_of(steps);
    motion::check_clearance(
        robot,
        around,
        from,
        &moves,
        &options.reach(),
        opening_m,
        usize::MAX,
    )
}

fn step_of(m: &Move) -> Step {
    match m {
        Move::Joint(q) => Step::MoveJ(*q),
        Move::Linear(q) => Step::MoveL(*q),
    }
}

/// A next view's joints and which candidate they reach (0 = the chosen pose).
pub type ViewTarget = ([f64; 6], usize);

/// The grasp as a program from `current` — open, pre-grasp, approach,
/// close, lift — whose moves clear the table (`robot::motion::grasp_path`:
/// straight to the pre-grasp or from above it, the hand as planned or
/// half-turned, from every IK seed). Else the plainest attempt's reason.
pub fn grasp_program(
    robot: &RobotProfile,
    grasp: &Grasp,
    options: &Options,
    current: &[f64; 6],
    around: &Surroundings<'_>,
) -> Result<(GraspMotion, Vec<Step>), String> {
    let (m, moves) = motion::grasp_path(robot, grasp, &options.reach(), current, around)?;
    // The path ends approach, lift: the gripper closes between them.
    let (lift, rest) = moves.split_last().ok_or("an empty grasp path")?;
    let mut steps = vec![Step::Raw(options.gripper_open.clone())];
    steps.extend(rest.iter().map(step_of));
    steps.extend([
        Step::Raw(options.gripper_close.clone()),
        Step::Sleep(0.5),
        step_of(lift),
    ]);
    Ok((m, steps))
}

/// The move to a next view (its pose, else its alternatives, each also from
/// closer along its axis) whose path clears the table, over the IK seeds;
/// with the index of the candidate reached (0 = the chosen pose).
pub fn view_program(
    robot: &RobotProfile,
    next_view: &NextView,
    options: &Options,
    current: &[f64; 6],
    around: &Surroundings<'_>,
) -> Result<(ViewTarget, Vec<Step>), String> {
    let path = |seed: &[f64; 6]| {
        let (q, k) = reach_view(robot, next_view, seed)
            .map_err(|e| format!("next view unreachable: {e}"))?;
        let q: [f64; 6] = q
            .try_into()
            .map_err(|_| "six joints expected".to_string())?;
        Ok(((q, k), vec![Move::Joint(q)]))
    };
    // The gripper may stand open: checked at its full opening.
    let open = robot.planner.gripper.max_opening_m;
    let (target, moves) = motion::clear_path(
        robot,
        around,
        &options.reach(),
        current,
        open,
        |_| None,
        path,
    )?;
    Ok((target, moves.iter().map(step_of).collect()))
}
