//! The reference UR5 client's loop, as a robot PC runs it:
//! read the joints → capture → encode → `Plan` → on a next view: IK, move,
//! capture again → on a grasp: open, pre-grasp, approach, close, lift.
//!
//! The pieces are the ones a deployment has: an [`Arm`] (a UR controller
//! over RTDE + the secondary interface — real, or the simulated one — or
//! fixed joints given on the command line), a capture function (the
//! simulator's camera, a file, or a command that writes a PCD), and a
//! planner call (gRPC to a graspd). Every step is logged with its time and
//! the frame its numbers are in.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use nalgebra::Isometry3;

pub use super::motion::{
    check_clearance, grasp_motion, grasp_program, view_program, GraspMotion, Surroundings,
    ViewTarget,
};
use super::rtde;
use super::script::{self, Limits, Step};
use crate::cloud::wire::Codec;
use crate::cloud::PointCloud;
use crate::planner::Answer;
use crate::planner::{Outcome, Pose};
use crate::robot::collide::{ArmModel, Obstacles};
use crate::robot::RobotProfile;
use crate::service::client::{self, Encoding};
use crate::service::proto;

/// The step log: each line timed from the start of the session.
pub struct Log {
    t0: Instant,
    pub lines: Vec<String>,
    pub echo: bool,
}

impl Log {
    pub fn new(echo: bool) -> Self {
        Self {
            t0: Instant::now(),
            lines: Vec::new(),
            echo,
        }
    }

    /// `[   12.3 ms] step     [frame] text`
    pub fn step(&mut self, step: &str, frame: &str, text: impl AsRef<str>) {
        let ms = self.t0.elapsed().as_secs_f64() * 1e3;
        let line = if frame.is_empty() {
            format!("[{ms:8.1} ms] {step:<8} {}", text.as_ref())
        } else {
            format!("[{ms:8.1} ms] {step:<8} [{frame}] {}", text.as_ref())
        };
        if self.echo {
            println!("{line}");
        }
        self.lines.push(line);
    }
}

/// Where the joints come from and where the moves go.
pub enum Arm {
    /// A UR controller: joints over RTDE, programs to the secondary
    /// interface. Without `execute` the programs are printed, not sent.
    Ur {
        rtde: rtde::Client,
        secondary: SocketAddr,
        execute: bool,
        /// How long a program may take to finish.
        motion_timeout: Duration,
    },
    /// Joints given on the command line; moves are printed only.
    Fixed([f64; 6]),
}

/// How long a sent program may take to start playing.
const START_TIMEOUT: Duration = Duration::from_secs(3);

/// Whether a program moved the arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Moved {
    Yes,
    /// Printed, not sent (no `--execute`, or no robot).
    DryRun,
}

pub fn fmt_q(q: &[f64]) -> String {
    let parts: Vec<String> = q.iter().map(|v| format!("{v:+.3}")).collect();
    format!("[{}]", parts.join(", "))
}

fn fmt_p(p: &[f64; 3]) -> String {
    format!("({:+.3}, {:+.3}, {:+.3}) m", p[0], p[1], p[2])
}

impl Arm {
    /// The current joints [rad].
    pub fn joints(&mut self, log: &mut Log) -> Result<[f64; 6], String> {
        match self {
            Arm::Ur { rtde, .. } => {
                let s = rtde.read().map_err(|e| e.to_string())?;
                for m in rtde.messages.drain(..) {
                    log.step("rtde", "text", format!("{}: {}", m.source, m.message));
                }
                log.step(
                    "joints",
                    "joint space, rad",
                    format!(
                        "actual_q {} (RTDE, controller t {:.3} s)",
                        fmt_q(&s.actual_q),
                        s.timestamp_s
                    ),
                );
                Ok(s.actual_q)
            }
            Arm::Fixed(q) => {
                log.step(
                    "joints",
                    "joint space, rad",
                    format!("{} (given)", fmt_q(q)),
                );
                Ok(*q)
            }
        }
    }

    /// Runs (or prints) a program and waits until the arm has stopped at its
    /// last target.
    pub fn run(
        &mut self,
        name: &str,
        steps: &[Step],
        limits: &Limits,
        log: &mut Log,
    ) -> Result<Moved, String> {
        let text = script::program(name, steps, limits);
        let last = steps.iter().rev().find_map(|s| match s {
            Step::MoveJ(q) | Step::MoveL(q) => Some(*q),
            _ => None,
        });
        match self {
            Arm::Ur {
                rtde,
                secondary,
                execute: true,
                motion_timeout,
            } => {
                log.step(
                    "urscript",
                    "joint space, rad",
                    format!(
                        "sending `{name}` to {secondary} ({} lines)",
                        text.lines().count()
                    ),
                );
                for line in text.lines() {
                    log.step("urscript", "", line);
                }
                script::send(*secondary, &text, Duration::from_secs(5))?;
                let Some(target) = last else {
                    return Ok(Moved::Yes);
                };
                let sent = Instant::now();
                let deadline = sent + *motion_timeout;
                let (mut timed_out, mut played, mut stopped_short) = (false, false, false);
                let mut not_started = false;
                let s = rtde
                    .stream_until(|s| {
                        use rtde::runtime_state::PLAYING;
                        played |= s.runtime_state == PLAYING;
                        let still = s.actual_qd.iter().all(|v| v.abs() < 1e-3);
                        let there = s
                            .actual_q
                            .iter()
                            .zip(&target)
                            .all(|(a, b)| (a - b).abs() < 2e-3);
                        // The program ran and ended with the arm standing
                        // elsewhere: a protective stop, or a stop from the pendant.
                        stopped_short = played && s.runtime_state != PLAYING && still && !there;
                        // Never played and the arm still: the controller
                        // dropped the program (local mode, robot not running).
                        not_started = !played && still && !there && sent.elapsed() > START_TIMEOUT;
                        timed_out = Instant::now() > deadline;
                        timed_out
                            || stopped_short
                            || not_started
                            || (s.runtime_state != PLAYING && still && there)
                    })
                    .map_err(|e| e.to_string())?;
                if not_started {
                    return Err(format!(
                        "`{name}` did not start within {:.0} s: the controller at {secondary} ignored the program. Is the robot powered on with brakes released, and (e-Series) in Remote Control mode?",
                        START_TIMEOUT.as_secs_f64()
                    ));
                }
                if stopped_short {
                    return Err(format!(
                        "`{name}` stopped before its last target, at joints {} (target {}): a protective stop or a stop from the pendant? Check the robot before running again",
                        fmt_q(&s.actual_q),
                        fmt_q(&target)
                    ));
                }
                if timed_out {
                    return Err(format!(
                        "`{name}` did not reach its last target within {:.0} s (joints {})",
                        motion_timeout.as_secs_f64(),
                        fmt_q(&s.actual_q)
                    ));
                }
                log.step(
                    "moved",
                    "joint space, rad",
                    format!("at {} (RTDE)", fmt_q(&s.actual_q)),
                );
                Ok(Moved::Yes)
            }
            _ => {
                log.step(
                    "urscript",
                    "joint space, rad",
                    format!("not sent (dry run; --execute sends it to the robot): `{name}`"),
                );
                for line in text.lines() {
                    log.step("urscript", "", line);
                }
                Ok(Moved::DryRun)
            }
        }
    }
}

/// How the client behaves.
#[derive(Debug, Clone)]
pub struct Options {
    pub robot_id: String,
    /// Views before giving up (the paper needs at most two).
    pub max_views: usize,
    pub limits: Limits,
    /// flange (tool0) → TCP along the flange z [m]: the gripper's length to
    /// the point midway between its pads.
    pub tcp_offset_m: f64,
    /// How far to lift after closing, along the base z [m].
    pub lift_m: f64,
    /// How far above the table plane every link past the shoulder, the
    /// flange and the TCP must stay along each move [m].
    pub table_clearance_m: f64,
    /// URScript lines that open and close the gripper.
    pub gripper_open: String,
    pub gripper_close: String,
    /// None: the smallest encoding that keeps 1 mm (16-bit depth for an
    /// organized camera cloud, else int16 at 1 mm), with zstd.
    pub encoding: Option<(Encoding, Codec)>,
    /// Ask on stdin before each program goes to a robot that executes it.
    pub confirm: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            robot_id: "ur5".into(),
            max_views: 2,
            limits: Limits::default(),
            tcp_offset_m: 0.15,
            lift_m: 0.10,
            table_clearance_m: 0.01,
            gripper_open: "set_tool_digital_out(0, False)".into(),
            gripper_close: "set_tool_digital_out(0, True)".into(),
            encoding: None,
            confirm: false,
        }
    }
}

impl Options {
    pub fn validate(&self) -> Result<(), String> {
        self.limits.validate()?;
        if self.max_views == 0 || self.max_views > 10 {
            return Err(format!("--max-views {}: must be 1 to 10", self.max_views));
        }
        if !(0.0..=0.5).contains(&self.tcp_offset_m) {
            return Err(format!(
                "--tcp-offset-m {}: must be 0 to 0.5 m",
                self.tcp_offset_m
            ));
        }
        if !(0.0..=0.2).contains(&self.table_clearance_m) {
            return Err(format!(
                "--table-clearance-m {}: must be 0 to 0.2 m",
                self.table_clearance_m
            ));
        }
        if !(0.0..=0.3).contains(&self.lift_m) {
            return Err(format!("--lift-m {}: must be 0 to 0.3 m", self.lift_m));
        }
        for (flag, line) in [
            ("--gripper-open", &self.gripper_open),
            ("--gripper-close", &self.gripper_close),
        ] {
            if line.contains('\n') {
                return Err(format!("{flag}: one line of URScript, without newlines"));
            }
        }
        Ok(())
    }
}

/// One view: what was sent and where the sensor was.
#[derive(Debug, Clone)]
pub struct View {
    pub joints: [f64; 6],
    pub cloud: PointCloud,
    /// As the server computed it from the joints (base frame).
    pub world_from_sensor: Isometry3<f64>,
    pub bytes: usize,
    pub round_trip_ms: f64,
    /// Sent as the last view (`last_view`: no next view asked).
    pub last_view: bool,
}

/// How a session ended.
#[derive(Debug, Clone)]
pub struct Session {
    pub views: Vec<View>,
    /// The last answer.
    pub answer: Option<Answer>,
    pub motion: Option<GraspMotion>,
    /// The grasp the motion carries out (the planner's best, or the first
    /// alternative the arm can execute clear of the table).
    pub grasp: Option<crate::planner::Grasp>,
    /// Whether the grasp program ran (false: dry run, or no grasp).
    pub grasped: bool,
    /// Why the session stopped short of a grasp.
    pub stop: Option<String>,
    pub log: Vec<String>,
}

/// Sends a request and returns the answer (a gRPC call in practice).
pub type PlanCall<'a> = dyn FnMut(proto::PlanRequest) -> Result<proto::PlanResponse, String> + 'a;
/// Captures one view: an optical-frame cloud from the wrist camera.
pub type Capture<'a> = dyn FnMut(&mut Log) -> Result<PointCloud, String> + 'a;

/// With `--confirm` and a robot that executes: shows the program and asks on
/// stdin; only `y` or `yes` sends it. Otherwise always true.
fn confirmed(
    arm: &Arm,
    options: &Options,
    name: &str,
    steps: &[Step],
    log: &mut Log,
) -> Result<bool, String> {
    if !options.confirm || !matches!(arm, Arm::Ur { execute: true, .. }) {
        return Ok(true);
    }
    for line in script::program(name, steps, &options.limits).lines() {
        log.step("confirm", "", line);
    }
    use std::io::Write;
    print!("send `{name}` to the robot? [y/N] ");
    let _ = std::io::stdout().flush();
    let mut answer = String::new();
    std::io::stdin()
        .read_line(&mut answer)
        .map_err(|e| format!("--confirm: reading stdin: {e}"))?;
    let yes = matches!(answer.trim().to_ascii_lowercase().as_str(), "y" | "yes");
    log.step(
        "confirm",
        "",
        if yes { "yes: sending" } else { "no: not sent" },
    );
    Ok(yes)
}

/// How a program was checked, for the log.
fn clearance_note(obstacles: &Obstacles, steps: &[Step], options: &Options) -> String {
    let moves = steps
        .iter()
        .filter(|s| matches!(s, Step::MoveJ(_) | Step::MoveL(_)))
        .count();
    let points = obstacles.points().len();
    match obstacles.table {
        Some(_) => format!(
            "; {moves} move(s): link and gripper volumes clear the table and {points} seen point(s) by ≥ {:.3} m",
            options.table_clearance_m
        ),
        None => format!(
            "; no table seen: {moves} move(s) checked against {points} seen point(s) only"
        ),
    }
}

/// What the arm must keep clear of after a view: the table graspd found
/// (kept across views), the view's points in the base frame (from the
/// sensor's least range: [`Obstacles::with_view`]), and the object to grasp
/// (its box, 1 cm larger) which the hand may touch.
fn surroundings_of(
    robot: &RobotProfile,
    table_plane: Option<[f64; 4]>,
    cloud: &PointCloud,
    world_from_sensor: &Isometry3<f64>,
    resp: &proto::PlanResponse,
) -> Obstacles {
    let least = robot.planner.sensor.min_range_m;
    let mut o = Obstacles::table(table_plane).with_view(cloud, world_from_sensor, least);
    let extent = <[f64; 3]>::try_from(resp.object_extent.as_slice());
    if let (Some(p), Ok(extent)) = (&resp.object_pose, extent) {
        let (t, q) = (
            p.position.unwrap_or_default(),
            p.orientation.unwrap_or_default(),
        );
        let pose = Pose {
            position: [t.x, t.y, t.z],
            orientation: [q.x, q.y, q.z, q.w],
        }
        .to_isometry();
        let h = extent.map(|e| e / 2.0 + 0.01);
        let corners = (0..8).map(|k| {
            let c = |i: usize| if k >> i & 1 == 1 { h[i] } else { -h[i] };
            pose * nalgebra::Point3::new(c(0), c(1), c(2))
        });
        let (lo, hi) = corners.fold(
            (
                nalgebra::Point3::from([f64::INFINITY; 3]),
                nalgebra::Point3::from([f64::NEG_INFINITY; 3]),
            ),
            |(lo, hi), p| (lo.inf(&p), hi.sup(&p)),
        );
        o = o.with_target(lo, hi);
    }
    o
}

/// The request for one view, in the chosen (or the smallest 1 mm) encoding.
fn encode(
    cloud: &PointCloud,
    options: &Options,
    names: &[String],
    joints: &[f64; 6],
    id: &str,
    log: &mut Log,
) -> Result<proto::PlanRequest, String> {
    let (encoding, codec) = options.encoding.unwrap_or_else(|| {
        if client::estimate_intrinsics(cloud).is_some() {
            (Encoding::Depth, Codec::Zstd)
        } else {
            (Encoding::Quantized, Codec::Zstd)
        }
    });
    let t = Instant::now();
    let req = client::plan_request(
        &options.robot_id,
        cloud,
        encoding,
        codec,
        Some((names, joints)),
        None,
        id,
    )?;
    let what = match encoding {
        Encoding::Depth => "16-bit depth [mm] with K",
        Encoding::Quantized => "int16 x, y, z at 1 mm",
        Encoding::Float32 => "float32 x, y, z",
    };
    log.step(
        "encode",
        "sensor optical frame",
        format!(
            "{what} + {codec}: {} bytes in {:.1} ms",
            client::body_bytes(&req),
            t.elapsed().as_secs_f64() * 1e3
        ),
    );
    Ok(req)
}

/// Runs the loop until a grasp is executed (or printed), the view limit, or
/// an answer without a way on.
pub fn run(
    robot: &RobotProfile,
    arm: &mut Arm,
    capture: &mut Capture<'_>,
    plan: &mut PlanCall<'_>,
    options: &Options,
    log: &mut Log,
) -> Result<Session, String> {
    options.validate()?;
    let names: Vec<String> = robot
        .chain
        .as_ref()
        .ok_or("the robot has no kinematic chain")?
        .joint_names()
        .map(String::from)
        .collect();
    let arm_model = ArmModel::new(
        robot
            .chain
            .as_ref()
            .ok_or("the robot has no kinematic chain")?,
    )
    .map_err(|e| format!("the arm's collision shapes: {e}"))?;
    let mut table_plane: Option<[f64; 4]> = None;
    let mut session = Session {
        views: Vec::new(),
        answer: None,
        motion: None,
        grasp: None,
        grasped: false,
        stop: None,
        log: Vec::new(),
    };
    let finish = |mut s: Session, log: &Log, stop: Option<String>| {
        s.stop = stop;
        s.log = log.lines.clone();
        Ok(s)
    };
    loop {
        let view = session.views.len() + 1;
        let joints = arm.joints(log)?;
        let t = Instant::now();
        let cloud = capture(log)?;
        log.step(
            "capture",
            "sensor optical frame",
            format!(
                "view {view}: {}×{} points in {:.1} ms",
                cloud.width,
                cloud.height,
                t.elapsed().as_secs_f64() * 1e3
            ),
        );
        let mut req = encode(
            &cloud,
            options,
            &names,
            &joints,
            &format!("ur5-view-{view}"),
            log,
        )?;
        // The view limit's last view: a next view could not be taken, so
        // graspd answers its fallback grasp or no_grasp instead.
        req.last_view = view >= options.max_views;
        let last_view = req.last_view;
        let bytes = client::body_bytes(&req);
        let t = Instant::now();
        let resp = plan(req)?;
        // The table stays where it is between views: keep the last one seen.
        if let Ok(plane) = <[f64; 4]>::try_from(resp.table_plane.as_slice()) {
            table_plane = Some(plane);
        }
        let round_trip_ms = t.elapsed().as_secs_f64() * 1e3;
        let answer = client::answer_from_response(&resp)?;
        let timings = resp.timings.unwrap_or_default();
        log.step(
            "plan",
            "base",
            format!(
                "{}: {} ({round_trip_ms:.1} ms round trip; server queue {:.2}, decode {:.2}, plan {:.2} ms)",
                answer.outcome.name(),
                answer.reason,
                timings.queue_ms,
                timings.decode_ms,
                timings.plan_ms
            ),
        );
        let world_from_sensor = match &resp.world_from_sensor {
            Some(p) => {
                let (t, q) = (
                    p.position.unwrap_or_default(),
                    p.orientation.unwrap_or_default(),
                );
                Pose {
                    position: [t.x, t.y, t.z],
                    orientation: [q.x, q.y, q.z, q.w],
                }
                .to_isometry()
            }
            None => Isometry3::identity(),
        };
        let obstacles = surroundings_of(robot, table_plane, &cloud, &world_from_sensor, &resp);
        let around = Surroundings {
            arm: &arm_model,
            obstacles: &obstacles,
        };
        session.views.push(View {
            joints,
            cloud,
            world_from_sensor,
            bytes,
            round_trip_ms,
            last_view,
        });
        session.answer = Some(answer.clone());
        match &answer.outcome {
            Outcome::Grasp {
                grasp: best,
                alternatives,
            } => {
                // The best grasp the arm can carry out clear of the table:
                // the planner's first, else its alternatives in rank order.
                let mut first_error = None;
                let mut found = None;
                for (rank, grasp) in std::iter::once(best).chain(alternatives).enumerate() {
                    match grasp_program(robot, grasp, options, &joints, &around) {
                        Ok(program) => {
                            found = Some((rank, grasp, program));
                            break;
                        }
                        Err(e) => {
                            first_error.get_or_insert(e);
                        }
                    }
                }
                let Some((rank, grasp, (motion, steps))) = found else {
                    let e = first_error.unwrap_or_default();
                    let why = format!(
                        "grasp refused: {e} (and the same for {} alternative(s))",
                        alternatives.len()
                    );
                    return finish(session, log, Some(why));
                };
                log.step(
                    "grasp",
                    "base",
                    format!(
                        "{}TCP {}, orientation (x, y, z, w) ({:+.4}, {:+.4}, {:+.4}, {:+.4}), pre-grasp {}, open {:.3} m",
                        if rank == 0 {
                            String::new()
                        } else {
                            format!("alternative {rank} (the arm cannot carry out the better ones): ")
                        },
                        fmt_p(&grasp.position),
                        grasp.orientation[0],
                        grasp.orientation[1],
                        grasp.orientation[2],
                        grasp.orientation[3],
                        fmt_p(&grasp.pre_grasp.position),
                        grasp.opening_m
                    ),
                );
                session.grasp = Some(grasp.clone());
                log.step(
                    "ik",
                    "joint space, rad",
                    format!(
                        "pre-grasp {}, grasp {}, lift {} (TCP {:.3} m along tool0 z){}",
                        fmt_q(&motion.pre_grasp),
                        fmt_q(&motion.grasp),
                        fmt_q(&motion.lift),
                        options.tcp_offset_m,
                        clearance_note(&obstacles, &steps, options)
                    ),
                );
                session.motion = Some(motion);
                if !confirmed(arm, options, "graspd_grasp", &steps, log)? {
                    let why = "not confirmed: the grasp was not sent".to_string();
                    return finish(session, log, Some(why));
                }
                let moved = arm.run("graspd_grasp", &steps, &options.limits, log)?;
                session.grasped = moved == Moved::Yes;
                let stop = (!session.grasped)
                    .then(|| "dry run: the grasp was printed, not executed".to_string());
                return finish(session, log, stop);
            }
            Outcome::NextView { next_view } => {
                if view >= options.max_views {
                    let why = format!("view limit {} reached", options.max_views);
                    return finish(session, log, Some(why));
                }
                log.step(
                    "next",
                    "base",
                    format!(
                        "look from {} ({} rule, {})",
                        fmt_p(&next_view.sensor_position),
                        next_view.rule.as_str(),
                        next_view.trigger.as_str()
                    ),
                );
                let ((q, k), steps) =
                    match view_program(robot, next_view, options, &joints, &around) {
                        Ok(found) => found,
                        Err(e) => return finish(session, log, Some(e)),
                    };
                if k > 0 {
                    let alt = &next_view.alternatives[k - 1];
                    log.step(
                        "next",
                        "base",
                        format!(
                            "out of reach; alternative {k} (the plane's other side) from {}",
                            fmt_p(&alt.position)
                        ),
                    );
                }
                log.step(
                    "ik",
                    "joint space, rad",
                    format!(
                        "next view at {}{}",
                        fmt_q(&q),
                        clearance_note(&obstacles, &steps, options)
                    ),
                );
                if !confirmed(arm, options, "graspd_view", &steps, log)? {
                    let why = "not confirmed: the move to the next view was not sent".to_string();
                    return finish(session, log, Some(why));
                }
                if arm.run("graspd_view", &steps, &options.limits, log)? == Moved::DryRun {
                    let why =
                        "dry run: the move to the next view was printed, not executed".to_string();
                    return finish(session, log, Some(why));
                }
            }
            Outcome::NoObject | Outcome::NoGrasp => {
                let why = format!("{}: {}", answer.outcome.name(), answer.reason);
                return finish(session, log, Some(why));
            }
        }
    }
}
