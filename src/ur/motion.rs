//! Arm motions for the reference client: IK for the grasp's targets, the
//! programs that carry them out (and the move to a next view), and the check
//! of every program against the table plane graspd reports. All poses are in
//! the robot's base frame; joints in rad, base to wrist 3.

use nalgebra::{Isometry3, Translation3};

use super::client::Options;
use super::script::Step;
use crate::planner::{Grasp, NextView, Pose};
use crate::robot::{IkOptions, RobotProfile};
use crate::sim::episode::reach_view;

/// The grasp's joint targets.
#[derive(Debug, Clone)]
pub struct GraspMotion {
    pub pre_grasp: [f64; 6],
    pub grasp: [f64; 6],
    pub lift: [f64; 6],
}

fn ik(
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
        .map_err(|_| "the reference client drives six-joint arms".to_string())
}

/// The joints of pre-grasp, grasp and lift, each solved nearest the one before.
pub fn grasp_motion(
    robot: &RobotProfile,
    grasp: &Grasp,
    options: &Options,
    current: &[f64; 6],
) -> Result<GraspMotion, String> {
    grasp_motion_turned(robot, grasp, options, current, false)
}

/// The hand turned half a turn about its approach axis: the same grasp for
/// a two-finger gripper (the pads swap), with the wrist on the other side.
fn half_turned(world_from_hand: Isometry3<f64>, turned: bool) -> Isometry3<f64> {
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

fn grasp_motion_turned(
    robot: &RobotProfile,
    grasp: &Grasp,
    options: &Options,
    current: &[f64; 6],
    turned: bool,
) -> Result<GraspMotion, String> {
    let world_from_pregrasp = half_turned(grasp.pre_grasp.to_isometry(), turned);
    let world_from_tcp = half_turned(
        Pose {
            position: grasp.position,
            orientation: grasp.orientation,
        }
        .to_isometry(),
        turned,
    );
    // Straight up in the base frame: a world-side translation.
    let world_from_lifted = Translation3::new(0.0, 0.0, options.lift_m) * world_from_tcp;
    let offset = options.tcp_offset_m;
    let pre_grasp =
        ik(robot, &world_from_pregrasp, offset, current).map_err(|e| format!("pre-grasp: {e}"))?;
    let grasp =
        ik(robot, &world_from_tcp, offset, &pre_grasp).map_err(|e| format!("grasp: {e}"))?;
    let lift = ik(robot, &world_from_lifted, offset, &grasp).map_err(|e| format!("lift: {e}"))?;
    Ok(GraspMotion {
        pre_grasp,
        grasp,
        lift,
    })
}

/// Checks a program's path against the table plane `[nx, ny, nz, d]` (n·p =
/// d, n up, base frame): every joint origin past the shoulder (the first two
/// only turn where the arm is mounted), the flange and the TCP must stay
/// `clearance_m` above it. Each move is sampled in joint space from the joints
/// before it — exactly how `movej` interpolates; for `movel` the tool's
/// straight line is covered by its ends (a segment between two points above a
/// plane stays above it) and the other links are approximated.
pub fn check_clearance(
    robot: &RobotProfile,
    from: &[f64; 6],
    steps: &[Step],
    table_plane: &[f64; 4],
    tcp_offset_m: f64,
    clearance_m: f64,
) -> Result<(), String> {
    let chain = robot
        .chain
        .as_ref()
        .ok_or("the robot has no kinematic chain")?;
    let mounted = chain
        .joints
        .iter()
        .enumerate()
        .filter(|(_, j)| j.motion != crate::robot::Motion::Fixed)
        .nth(1)
        .map_or(0, |(k, _)| k + 1);
    let [nx, ny, nz, d] = *table_plane;
    let height = |p: &nalgebra::Point3<f64>| nx * p.x + ny * p.y + nz * p.z - d;
    let mut q0 = *from;
    let moves = steps.iter().filter_map(|s| match s {
        Step::MoveJ(q) => Some(("movej", q)),
        Step::MoveL(q) => Some(("movel", q)),
        _ => None,
    });
    for (k, (kind, q1)) in moves.enumerate() {
        const SAMPLES: usize = 24;
        for i in 0..=SAMPLES {
            let f = i as f64 / SAMPLES as f64;
            let q: Vec<f64> = q0.iter().zip(q1).map(|(a, b)| a + f * (b - a)).collect();
            let mut points = chain.origins(&q).split_off(mounted);
            let tcp = chain.forward(&q) * nalgebra::Point3::new(0.0, 0.0, tcp_offset_m);
            points.push(tcp);
            for (n, p) in points.iter().enumerate() {
                let h = height(p);
                if h < clearance_m {
                    let what = if n + 1 == points.len() {
                        "the TCP"
                    } else {
                        "a link"
                    };
                    return Err(format!(
                        "move {} ({kind}) would take {what} to {:.3} m from the table plane at {:.0} % of the way (clearance {clearance_m:.3} m): not sent",
                        k + 1,
                        h,
                        f * 100.0
                    ));
                }
            }
        }
        q0 = *q1;
    }
    Ok(())
}

/// When a direct move to the pre-grasp would dip into the table: go this far
/// above it first, then down in a straight line [m].
const APPROACH_FROM_ABOVE_M: f64 = 0.15;

/// IK seeds: the current joints, then elbow-up postures of a UR arm at the
/// current base angle — `Chain::inverse` returns the solution nearest its
/// seed, so each seed picks a branch.
fn seeds(current: &[f64; 6]) -> Vec<[f64; 6]> {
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

/// Checks a program from the given joints against an optional table plane.
type ClearOf<'a> = dyn Fn(&Option<[f64; 4]>, &[f64; 6], &[Step]) -> Result<(), String> + 'a;

/// The first program, over the IK seeds, whose moves stay clear of the
/// table (the first that builds when no table is known); else the first
/// reason.
fn clear_program<T>(
    current: &[f64; 6],
    table_plane: &Option<[f64; 4]>,
    build: impl Fn(&[f64; 6]) -> Result<(T, Vec<Step>), String>,
    clear_of: &ClearOf<'_>,
) -> Result<(T, Vec<Step>), String> {
    let mut first_error = None;
    for seed in seeds(current) {
        let checked = build(&seed).and_then(|(found, steps)| {
            clear_of(table_plane, current, &steps)?;
            Ok((found, steps))
        });
        match checked {
            Ok(program) => return Ok(program),
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
        if table_plane.is_none() {
            break;
        }
    }
    Err(first_error.unwrap_or_else(|| "no program".into()))
}

/// The table check with `options`' TCP and clearance; no table, no check.
fn clear_of_table<'a>(robot: &'a RobotProfile, options: &'a Options) -> Box<ClearOf<'a>> {
    Box::new(
        move |plane: &Option<[f64; 4]>, from: &[f64; 6], steps: &[Step]| match plane {
            Some(p) => check_clearance(
                robot,
                from,
                steps,
                p,
                options.tcp_offset_m,
                options.table_clearance_m,
            ),
            None => Ok(()),
        },
    )
}

/// A next view's joints and which candidate they reach (0 = the chosen pose).
pub type ViewTarget = ([f64; 6], usize);

/// The grasp as a program from `current` — open, pre-grasp, approach, close,
/// lift — whose moves clear the table: straight to the pre-grasp, else first
/// to 0.15 m above it and down in a line; each with the hand as planned, then
/// half-turned; each from every IK seed. Else the plainest attempt's reason.
pub fn grasp_program(
    robot: &RobotProfile,
    grasp: &Grasp,
    options: &Options,
    current: &[f64; 6],
    table_plane: &Option<[f64; 4]>,
) -> Result<(GraspMotion, Vec<Step>), String> {
    let clear_of = clear_of_table(robot, options);
    let program = |seed: &[f64; 6], turned: bool, raise_m: f64| {
        let m = grasp_motion_turned(robot, grasp, options, seed, turned)?;
        let mut steps = vec![Step::Raw(options.gripper_open.clone())];
        if raise_m > 0.0 {
            let above = Translation3::new(0.0, 0.0, raise_m)
                * half_turned(grasp.pre_grasp.to_isometry(), turned);
            let q = ik(robot, &above, options.tcp_offset_m, &m.pre_grasp)
                .map_err(|e| format!("above the pre-grasp: {e}"))?;
            steps.push(Step::MoveJ(q));
            steps.push(Step::MoveL(m.pre_grasp));
        } else {
            steps.push(Step::MoveJ(m.pre_grasp));
        }
        steps.extend([
            Step::MoveL(m.grasp),
            Step::Raw(options.gripper_close.clone()),
            Step::Sleep(0.5),
            Step::MoveL(m.lift),
        ]);
        Ok((m, steps))
    };
    let mut first = None;
    for raise_m in [0.0, APPROACH_FROM_ABOVE_M] {
        for turned in [false, true] {
            match clear_program(
                current,
                table_plane,
                |s| program(s, turned, raise_m),
                &clear_of,
            ) {
                Ok(p) => return Ok(p),
                Err(e) => {
                    first.get_or_insert(e);
                }
            }
        }
    }
    Err(first.unwrap_or_else(|| "no program".into()))
}

/// The move to a next view (its pose, else its alternatives, each also from
/// closer along its axis) whose path clears the table, over the IK seeds;
/// with the index of the candidate reached (0 = the chosen pose).
pub fn view_program(
    robot: &RobotProfile,
    next_view: &NextView,
    options: &Options,
    current: &[f64; 6],
    table_plane: &Option<[f64; 4]>,
) -> Result<(ViewTarget, Vec<Step>), String> {
    let clear_of = clear_of_table(robot, options);
    let program = |seed: &[f64; 6]| {
        let (q, k) = reach_view(robot, next_view, seed)
            .map_err(|e| format!("next view unreachable: {e}"))?;
        let q: [f64; 6] = q
            .try_into()
            .map_err(|_| "six joints expected".to_string())?;
        Ok(((q, k), vec![Step::MoveJ(q)]))
    };
    clear_program(current, table_plane, program, &clear_of)
}
