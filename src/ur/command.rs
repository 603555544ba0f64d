//! `graspd ur5`: the reference client on the command line. Three sources of
//! joints and views:
//!
//! - the simulator (default): a built-in object at a seeded pose, the
//!   simulated controller on 127.0.0.1 (moves are executed: nothing real moves);
//! - files: `--cloud FILE --joints q1,…,q6` (one view; moves are printed);
//! - a real UR5: `--robot-host H` reads the joints over RTDE; views come from
//!   `--capture-cmd` (run per view, writes a PCD to `$GRASPD_CAPTURE`) or one
//!   `--cloud`; moves are printed unless `--execute` is given.

use std::path::PathBuf;
use std::time::Duration;

use super::client::{self, Arm, Log, Options};
use super::script::Limits;
use super::{rtde, Graspd, SimWorld};
use crate::cloud::PointCloud;
use crate::service::client::Encoding;
use crate::service::ServiceConfig;

#[derive(Debug, clap::Args)]
pub struct Ur5Args {
    /// graspd address (host:port, or https://host:port with --tls-ca).
    /// Without it, a graspd starts in this process.
    #[arg(long)]
    addr: Option<String>,
    #[command(flatten)]
    security: crate::service::client::SecurityArgs,
    /// Robot profile id on the server.
    #[arg(long, default_value = "ur5")]
    robot_id: String,
    /// The service configuration graspd runs with (TOML): the client takes
    /// the `--robot-id` profile from it (URDF, hand–eye, gripper), and an
    /// in-process graspd runs with it. Default: the built-in UR5.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Simulator: built-in object (bottle, cup, box, can, spray, beer, mayo) or a mesh path.
    #[arg(long)]
    object: Option<String>,
    /// Simulator: seed of the scene.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A cloud file (.pcd / .ply, camera optical frame) instead of the simulator's camera.
    #[arg(long)]
    cloud: Option<PathBuf>,
    /// With --cloud and no robot: the arm's joints when it was taken [rad], base to wrist 3.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    joints: Option<Vec<f64>>,
    /// A real UR controller's host: joints over RTDE, moves as URScript.
    #[arg(long)]
    robot_host: Option<String>,
    #[arg(long, default_value_t = rtde::PORT)]
    rtde_port: u16,
    #[arg(long, default_value_t = super::script::SECONDARY_PORT)]
    secondary_port: u16,
    /// With --robot-host: a shell command run for each view that writes a PCD
    /// (camera optical frame) to the path in $GRASPD_CAPTURE.
    #[arg(long)]
    capture_cmd: Option<String>,
    /// Send the moves to the real robot (otherwise they are printed).
    #[arg(long)]
    execute: bool,
    /// With --execute: show each program and send it only after `y` on stdin.
    #[arg(long)]
    confirm: bool,
    /// Views before giving up.
    #[arg(long, default_value_t = 2)]
    max_views: usize,
    /// movej joint speed [rad/s] (cap 1.0).
    #[arg(long, default_value_t = Limits::default().joint_speed)]
    joint_speed: f64,
    /// movej joint acceleration [rad/s²] (cap 1.4).
    #[arg(long, default_value_t = Limits::default().joint_accel)]
    joint_accel: f64,
    /// movel tool speed [m/s] (cap 0.25).
    #[arg(long, default_value_t = Limits::default().tool_speed)]
    tool_speed: f64,
    /// movel tool acceleration [m/s²] (cap 1.2).
    #[arg(long, default_value_t = Limits::default().tool_accel)]
    tool_accel: f64,
    /// tool0 → TCP (midway between the pads) along tool0 z [m].
    #[arg(long, default_value_t = Options::default().tcp_offset_m)]
    tcp_offset_m: f64,
    /// Lift after closing, along base z [m].
    #[arg(long, default_value_t = Options::default().lift_m)]
    lift_m: f64,
    /// Every link past the shoulder, the flange and the TCP stay this far
    /// above the table plane graspd found, along every move [m].
    #[arg(long, default_value_t = Options::default().table_clearance_m)]
    table_clearance_m: f64,
    /// URScript line that opens the gripper.
    #[arg(long, default_value_t = Options::default().gripper_open)]
    gripper_open: String,
    /// URScript line that closes the gripper.
    #[arg(long, default_value_t = Options::default().gripper_close)]
    gripper_close: String,
    /// Wire encoding; default: the smallest that keeps 1 mm (depth for a camera image).
    #[arg(long, value_enum)]
    encoding: Option<Encoding>,
    /// none, zstd or lz4 (with --encoding).
    #[arg(long, default_value = "zstd")]
    codec: String,
}

fn read_once(path: PathBuf) -> impl FnMut(&mut Log) -> Result<PointCloud, String> {
    let mut used = false;
    move |log: &mut Log| {
        if std::mem::replace(&mut used, true) {
            return Err(format!(
                "{} is one view; a next view needs --capture-cmd or the simulator",
                path.display()
            ));
        }
        log.step("read", "", path.display().to_string());
        crate::cloud::read_cloud(&path).map_err(|e| format!("{}: {e}", path.display()))
    }
}

fn run_command(cmd: String) -> impl FnMut(&mut Log) -> Result<PointCloud, String> {
    let dir = std::env::temp_dir().join(format!("graspd-ur5-{}", std::process::id()));
    let mut n = 0;
    move |log: &mut Log| {
        n += 1;
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let path = dir.join(format!("view-{n}.pcd"));
        log.step(
            "capture",
            "",
            format!("running `{cmd}` with GRASPD_CAPTURE={}", path.display()),
        );
        let status = std::process::Command::new("sh")
            .arg("-c")
            .arg(&cmd)
            .env("GRASPD_CAPTURE", &path)
            .status()
            .map_err(|e| format!("--capture-cmd: {e}"))?;
        if !status.success() {
            return Err(format!("--capture-cmd exited with {status}"));
        }
        crate::cloud::read_cloud(&path)
            .map_err(|e| format!("--capture-cmd wrote {}: {e}", path.display()))
    }
}

pub fn run(a: Ur5Args) -> Result<(), String> {
    let encoding = match a.encoding {
        Some(e) => Some((
            e,
            a.codec
                .parse::<crate::cloud::wire::Codec>()
                .map_err(|e| format!("--{e}"))?,
        )),
        None => None,
    };
    let options = Options {
        robot_id: a.robot_id.clone(),
        max_views: a.max_views,
        limits: Limits {
            joint_speed: a.joint_speed,
            joint_accel: a.joint_accel,
            tool_speed: a.tool_speed,
            tool_accel: a.tool_accel,
        },
        tcp_offset_m: a.tcp_offset_m,
        lift_m: a.lift_m,
        table_clearance_m: a.table_clearance_m,
        gripper_open: a.gripper_open.clone(),
        gripper_close: a.gripper_close.clone(),
        encoding,
        confirm: a.confirm,
    };
    options.validate()?;
    let config = ServiceConfig::load(a.config.as_deref())?;
    let robot = config
        .profiles()?
        .into_iter()
        .find(|p| p.id == a.robot_id)
        .ok_or_else(|| {
            format!(
                "--robot-id {:?}: no such robot profile in the configuration",
                a.robot_id
            )
        })?;
    match robot.chain.as_ref().map(|c| c.joint_names().count()) {
        Some(6) => {}
        Some(n) => {
            return Err(format!(
                "--robot-id {:?}: {n} joints; the reference client drives six-joint arms",
                a.robot_id
            ))
        }
        None => {
            return Err(format!(
                "--robot-id {:?}: the profile has no URDF, so there is no arm to move",
                a.robot_id
            ))
        }
    }
    let mut graspd = match &a.addr {
        Some(addr) => Graspd::connect_with(addr, a.security.load()?)?,
        None => Graspd::in_process(config)?,
    };
    // The server computes the sensor pose from the joints with its profile,
    // the client solves IK with its own: they must be the same robot.
    let server = graspd.get_robot(&a.robot_id)?;
    if let Some(diff) =
        super::profile_mismatch(&crate::service::core::robot_to_proto(&robot), &server)
    {
        return Err(format!(
            "--robot-id {:?}: the server's profile is not the client's ({diff}); give the client the server's --config",
            a.robot_id
        ));
    }
    println!(
        "graspd at {}{}; frames: base = the UR base frame (graspd's world), joint space in rad, views in the camera's optical frame",
        graspd.addr,
        if a.addr.is_none() { " (in-process)" } else { "" }
    );
    let mut log = Log::new(true);
    // The planner call, borrowed by whichever source runs.
    let mut call = |req| graspd.plan(req);
    let session = if let Some(host) = &a.robot_host {
        let timeout = Duration::from_secs(5);
        let rtde = rtde::Client::connect((host.as_str(), a.rtde_port), 125.0, timeout)
            .map_err(|e| format!("--robot-host {host}: {e}"))?;
        let secondary =
            std::net::ToSocketAddrs::to_socket_addrs(&(host.as_str(), a.secondary_port))
                .map_err(|e| format!("--robot-host {host}: {e}"))?
                .next()
                .ok_or_else(|| format!("--robot-host {host}: resolves to nothing"))?;
        println!(
            "UR controller {host}: RTDE {}, URControl {}; moves {}",
            a.rtde_port,
            rtde.controller_version
                .iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join("."),
            if a.execute {
                "EXECUTED (--execute)"
            } else {
                "printed only (no --execute)"
            }
        );
        let mut arm = Arm::Ur {
            rtde,
            secondary,
            execute: a.execute,
            motion_timeout: Duration::from_secs(120),
        };
        let mut capture: Box<client::Capture<'_>> = match (&a.capture_cmd, &a.cloud) {
            (Some(cmd), _) => Box::new(run_command(cmd.clone())),
            (None, Some(path)) => Box::new(read_once(path.clone())),
            (None, None) => {
                return Err("--robot-host needs --capture-cmd or --cloud for the views".into())
            }
        };
        client::run(
            &robot,
            &mut arm,
            &mut *capture,
            &mut call,
            &options,
            &mut log,
        )?
    } else if let Some(path) = &a.cloud {
        let q: [f64; 6] = a
            .joints
            .clone()
            .ok_or("--cloud without --robot-host needs --joints q1,…,q6")?
            .try_into()
            .map_err(|q: Vec<f64>| format!("--joints: {} values, the UR5 has 6", q.len()))?;
        let mut arm = Arm::Fixed(q);
        let mut capture = read_once(path.clone());
        client::run(
            &robot,
            &mut arm,
            &mut capture,
            &mut call,
            &options,
            &mut log,
        )?
    } else {
        let world = SimWorld::seeded_with(a.seed, a.object.as_deref(), robot)?;
        println!(
            "simulator: {} at ({:.3}, {:.3}) m (base frame), seed {}; simulated controller RTDE {}, secondary {}",
            world.name, world.xy[0], world.xy[1], a.seed, world.controller.rtde_addr, world.controller.secondary_addr
        );
        let mut arm = world.arm()?;
        let mut capture = |_: &mut Log| world.capture();
        let s = client::run(
            &world.robot,
            &mut arm,
            &mut capture,
            &mut call,
            &options,
            &mut log,
        )?;
        if let Some(grasp) = &s.grasp {
            let j = crate::sim::judge::judge(&world.scene, grasp, &world.robot.planner.gripper);
            match j.failure {
                None => println!("judge: holds, least μ for force closure {:.3}", j.min_mu),
                Some(f) => println!("judge: does not hold ({})", f.as_str()),
            }
        }
        s
    };
    graspd.shutdown()?;
    match (&session.stop, session.grasped) {
        (None, true) => println!(
            "done: grasped and lifted after {} view(s)",
            session.views.len()
        ),
        (Some(why), _) => println!("stopped after {} view(s): {why}", session.views.len()),
        (None, false) => println!("stopped after {} view(s)", session.views.len()),
    }
    Ok(())
}

/// `graspd ur-sim`: the simulated controller on its own.
#[derive(Debug, clap::Args)]
pub struct UrSimArgs {
    /// Address to listen on (any of 127.0.0.0/8 keeps it on this machine).
    #[arg(long, default_value = "127.0.0.1")]
    host: std::net::IpAddr,
    #[arg(long, default_value_t = rtde::PORT)]
    rtde_port: u16,
    #[arg(long, default_value_t = super::script::SECONDARY_PORT)]
    secondary_port: u16,
    #[arg(long, default_value_t = super::controller::DASHBOARD_PORT)]
    dashboard_port: u16,
    /// The arm's joints at start [rad], base to wrist 3.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    joints: Option<Vec<f64>>,
    /// Print every RTDE package in and out to stderr.
    #[arg(long)]
    trace: bool,
}

/// Runs the simulated controller until `wait` returns (a signal), printing
/// where it listens and, at the end, the programs it ran.
pub fn run_sim(a: UrSimArgs, wait: impl FnOnce() -> Result<(), String>) -> Result<(), String> {
    let q0: [f64; 6] = match a.joints {
        None => crate::sim::episode::UR5_HOME,
        Some(q) => q.as_slice().try_into().map_err(|_| {
            format!(
                "--joints: {} values, the UR5 has 6 (base to wrist 3)",
                q.len()
            )
        })?,
    };
    if let Some((k, v)) = q0.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(format!(
            "--joints: value {} is {v}, not a finite angle",
            k + 1
        ));
    }
    let ports = super::controller::Ports {
        host: a.host,
        rtde: a.rtde_port,
        secondary: a.secondary_port,
        dashboard: a.dashboard_port,
    };
    let c = super::controller::SimController::start_on(q0, ports, a.trace)
        .map_err(|e| format!("ur-sim: {e}"))?;
    println!("simulated UR5 controller (URControl 5.11.0, RTDE protocol 2)");
    println!("  RTDE       {}", c.rtde_addr);
    println!("  secondary  {}", c.secondary_addr);
    println!("  dashboard  {}", c.dashboard_addr);
    println!("  joints     {}", client::fmt_q(&q0));
    println!("Ctrl-C or SIGTERM stops it.");
    use std::io::Write;
    let _ = std::io::stdout().flush();
    wait()?;
    let s = c.state();
    println!(
        "stopped: {} program(s) run, joints {}",
        s.programs.len(),
        client::fmt_q(&s.q)
    );
    for e in &s.errors {
        println!("  error: {e}");
    }
    Ok(())
}
