//! Command-line front end (`graspd plan`, `graspd report`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use crate::cloud::{read_cloud, PointCloud};
use crate::planner::{self, Outcome, Plan, PlannerConfig};
use crate::sim::{self, Camera, Shape};

#[derive(Parser)]
#[command(
    name = "graspd",
    version,
    about = "Fast grasp planning for unknown objects (Lei & Wisse, IROS 2014)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// How `serve` writes its log (to stderr).
#[derive(Debug, Clone, Copy, PartialEq, clap::ValueEnum)]
enum LogFormat {
    Text,
    Json,
}

/// The depth error model `sim-bench --families` renders with.
#[derive(Debug, Clone, Copy, PartialEq, clap::ValueEnum)]
enum SensorArg {
    Kinect,
    Harsh,
}

#[derive(Subcommand)]
enum Command {
    /// Plan a grasp on one cloud (a PCD/PLY file, or a built-in synthetic scene).
    Plan(PlanArgs),
    /// The whole loop with nothing but this binary: an in-process server, a
    /// simulated UR5 with a wrist camera, next views, the judge, pictures.
    Demo {
        /// Seed of the scene (printed, so a run can be replayed).
        #[arg(long)]
        seed: Option<u64>,
        /// Built-in object (bottle, cup, box, can, spray, beer, mayo) or a mesh path.
        #[arg(long)]
        object: Option<String>,
        /// Folder for demo_scene.svg and demo_plan.svg (default: graspd-demo
        /// in the system's temporary folder; the demo prints where).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Load a running graspd as R robots would: open loop at a fixed rate
    /// (latency from each request's intended send time) or closed loop.
    Load {
        /// Server address; several, comma-separated (or a name resolving to
        /// several), are balanced over, UNAVAILABLE (or CANCELLED by a
        /// closing connection) retried (3 times in all).
        #[arg(long, default_value = "127.0.0.1:50051")]
        addr: String,
        /// Robot ids, comma-separated (each a simulated robot with its own scene).
        #[arg(long, value_delimiter = ',', default_value = "ur5")]
        robots: Vec<String>,
        /// Or this many robots named ur5-0, ur5-1, … (with `--in-process`).
        #[arg(long)]
        robot_count: Option<usize>,
        #[arg(long, value_enum, default_value = "depth")]
        encoding: crate::service::client::Encoding,
        #[arg(long, default_value = "zstd")]
        codec: String,
        #[arg(long)]
        http: bool,
        /// Open loop: total requests per second. Without it: closed loop.
        #[arg(long)]
        rate: Option<f64>,
        /// Open loop with a rate per robot (req/s, comma-separated, in robot
        /// order): one robot can flood while the others keep their pace.
        #[arg(long, value_delimiter = ',')]
        rates: Option<Vec<f64>>,
        /// Closed loop: concurrent callers.
        #[arg(long, default_value_t = 4)]
        concurrency: usize,
        /// Seconds to run.
        #[arg(long, default_value_t = 10.0)]
        duration: f64,
        /// Start a graspd in this process (default config, one UR5 profile per robot id).
        #[arg(long)]
        in_process: bool,
        #[arg(long)]
        json: bool,
        /// The token (if any) is sent for every robot: with tokens, load
        /// one robot per run.
        #[command(flatten)]
        security: crate::service::client::SecurityArgs,
    },
    /// Serve gRPC and HTTP/JSON on one port until SIGTERM or Ctrl-C.
    Serve {
        /// Service configuration (TOML); then GRASPD_* environment variables; then flags.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Address to listen on, e.g. 0.0.0.0:50051.
        #[arg(long)]
        listen: Option<String>,
        /// Planner threads (0 = one per core).
        #[arg(long)]
        workers: Option<usize>,
        /// Logs as text lines, or one JSON object a line.
        #[arg(long, value_enum, default_value_t = LogFormat::Text)]
        log_format: LogFormat,
    },
    /// The reference UR5 client: joints over RTDE (or the simulator, or files),
    /// capture, Plan, next views by IK, the grasp as URScript (printed unless --execute).
    Ur5(crate::ur::command::Ur5Args),
    /// The simulated UR controller on its own (RTDE, secondary interface,
    /// dashboard) on the ports you choose, for other tools to try against.
    UrSim(crate::ur::command::UrSimArgs),
    /// Send one cloud to a running graspd and print the answer.
    Call(CallArgs),
    /// Ask a running graspd whether it serves (grpc.health.v1): exit 0 when
    /// SERVING, 1 otherwise — a container HEALTHCHECK or probe needing
    /// nothing but this binary.
    Health {
        /// Server address: host:port or http://host:port.
        #[arg(long, default_value = "127.0.0.1:50051")]
        addr: String,
        /// The service to ask about ("" = the server as a whole).
        #[arg(long, default_value = "grasp.v1.GraspPlanner")]
        service: String,
        /// Give up after this long [ms].
        #[arg(long, default_value_t = 2000)]
        timeout_ms: u64,
    },
    /// Print the OpenAPI 3.1 document of the HTTP API (what `GET
    /// /openapi.json` serves), for client generators and contract tests.
    Openapi,
    /// Objects × random standing poses through the closed loop (UR5, wrist camera,
    /// next views followed), judged on the true geometry; prints Table I-style figures.
    SimBench {
        /// Built-in objects (comma-separated); default: all.
        #[arg(long, value_delimiter = ',')]
        objects: Option<Vec<String>>,
        #[arg(long, default_value_t = 50)]
        poses: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Views before giving up (the paper needs at most two).
        #[arg(long, default_value_t = 2)]
        max_views: usize,
        /// Kinect-class sensor noise (axial, disparity steps, grazing and range dropouts).
        #[arg(long)]
        noise: bool,
        /// Objects lying on their side instead of standing.
        #[arg(long)]
        lying: bool,
        /// Instead of the built-ins on the arm: object families with a free
        /// camera, beside the naive baseline (comma-separated, or `all`:
        /// blocks, balls, flat, pebbles, lobed, builtins, ycb, ycb_lying).
        /// `--poses` is then the episodes per family.
        #[arg(long, value_delimiter = ',')]
        families: Option<Vec<String>>,
        /// The depth error model for `--families`: `kinect` (the published
        /// Kinect v1 model the planner was developed on) or `harsh` (twice
        /// the axial noise, lateral jitter, shadowed and flying pixels at
        /// depth edges, 1 % dropouts).
        #[arg(long, value_enum, default_value_t = SensorArg::Kinect)]
        sensor: SensorArg,
        /// For `--families`: the arm's error, `MM,DEG` — σ of each position
        /// component [mm] and of each rotation component about the TCP [°],
        /// drawn per episode and applied to graspd's grasp and the
        /// baseline's alike (hand-eye calibration, joint offsets). Default 0,0.
        #[arg(long, value_parser = parse_execution_error, default_value = "0,0")]
        execution_error: crate::sim::judge::ExecutionError,
        /// Planner configuration (TOML) for `--families`.
        #[arg(long)]
        config: Option<PathBuf>,
        /// For `--families`: the hand the judge and the oracle execute with,
        /// the `[gripper]` of this planner configuration (TOML; keys left out
        /// are the defaults), where the real hand is not the one graspd and
        /// the baseline plan with (`--config`'s): pads shorter or longer
        /// than configured, thicker fingers.
        #[arg(long)]
        judge_hand: Option<PathBuf>,
        /// For `--families`: the judge's model of the lift, `GRIP_N,COMPLIANCE_MM`
        /// — each pad's grip force [N] and how far a pad gives before it
        /// presses firmly [mm], for graspd, the baseline and the oracle
        /// alike. Every figure in the docs is the default 40,2; others ask
        /// whether a result holds under a judge graspd was not tuned on (a
        /// weaker grip, stiffer pads).
        #[arg(long, value_parser = parse_judge_physics, default_value = "40,2")]
        judge_physics: crate::sim::judge::Physics,
        /// For `--families`: also play every grasp out with rigid-body
        /// dynamics (rapier) — approach, close at the grip force, lift
        /// 15 cm, hold — graspd's and the baseline's alike, at μ = 0.5, and
        /// print what each lifted beside the judge's verdict. About 100 ms a
        /// grasp.
        #[arg(long)]
        dynamics: bool,
        /// For `--families`: let each mesh object (pebbles, lobed shapes,
        /// toys, YCB, lying objects) fall to rest on the table, in the
        /// rigid-body engine, before the camera looks — as an object
        /// dropped on a table lies — rather than standing in its generated
        /// pose, often on a point or an edge.
        #[arg(long)]
        at_rest: bool,
        /// For `--families`: play episodes from this one (counting from 0)
        /// to `--poses`, the ones before drawn but not played, so that one
        /// episode of a seed (`--first-episode 87 --poses 88`, the number
        /// `GRASPD_BENCH_DEBUG` prints) replays as it ran in the full run.
        #[arg(long, default_value_t = 0)]
        first_episode: usize,
        /// For `--families`: plan the second view as the first, not told it
        /// is the last (`--last-view`), as a caller that does not say so
        /// plans: a next view asked there is lost.
        #[arg(long)]
        no_last_view: bool,
        /// For `--families`: set the table in a room's corner — a 0.6 m
        /// table, the floor 0.75 m under it and walls 6 cm past two of its
        /// edges in the views (a wall the camera would stand behind left
        /// out) — rather than a 1.6 × 1.2 m table with nothing past it.
        #[arg(long)]
        room: bool,
        /// For `--families`, instead of `--seed`: several seeds, as a list and
        /// ranges (`41-45`, `1,2,7-9`; at most 100), each run in full, then a
        /// table of graspd / the baseline per family and seed and the sums,
        /// with the episodes only one of the two held (both ways) and the
        /// sign test on them.
        #[arg(long, value_parser = parse_seeds, conflicts_with = "seed")]
        seeds: Option<Seeds>,
        #[arg(long)]
        json: bool,
    },
    /// Plan on every cloud in a folder and write docs/results.md with an SVG each.
    Report {
        /// Folder of .pcd / .ply clouds.
        clouds: PathBuf,
        /// Output folder (SVGs and results.md).
        #[arg(long, default_value = "docs")]
        out: PathBuf,
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

#[derive(clap::Args)]
struct CallArgs {
    /// Server address: host:port or http://host:port; several, separated by
    /// commas (or a name resolving to several), are balanced over, and a
    /// request refused as UNAVAILABLE (or CANCELLED by a closing
    /// connection) is sent again (3 times in all).
    #[arg(long, default_value = "127.0.0.1:50051")]
    addr: String,
    /// Robot profile id.
    #[arg(long, default_value = "ur5")]
    robot: String,
    /// Joint positions [rad], in the robot's joint order (see `GET /v1/robots`).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    joints: Option<Vec<f64>>,
    /// Or the sensor pose directly: x,y,z,qx,qy,qz,qw.
    #[arg(long, allow_hyphen_values = true)]
    world_from_sensor: Option<String>,
    /// Cloud file (.pcd / .ply). Omit with --synthetic.
    cloud: Option<PathBuf>,
    /// A built-in synthetic scene instead of a file (sent with its true sensor pose).
    #[arg(long)]
    synthetic: Option<String>,
    #[arg(long, value_enum, default_value = "quantized")]
    encoding: crate::service::client::Encoding,
    /// none, zstd or lz4.
    #[arg(long, default_value = "zstd")]
    codec: String,
    /// Use HTTP/JSON instead of gRPC.
    #[arg(long)]
    http: bool,
    /// Print the request as the JSON body of `POST /v1/plan` and send
    /// nothing (for curl, or another client, to send).
    #[arg(long)]
    print_request: bool,
    /// The robot will not look again: ask for no next view (the
    /// request's `last_view`).
    #[arg(long)]
    last_view: bool,
    /// Deadline for the request [ms].
    #[arg(long)]
    timeout_ms: Option<u64>,
    #[command(flatten)]
    security: crate::service::client::SecurityArgs,
}

#[derive(clap::Args)]
struct PlanArgs {
    /// Cloud file (.pcd or .ply). Omit with --synthetic.
    cloud: Option<PathBuf>,
    /// A built-in scene instead of a file: bottle, cup, box, can, spray, beer, mayo, or an OBJ/STL mesh path.
    #[arg(long, value_name = "OBJECT")]
    synthetic: Option<String>,
    /// Synthetic scene: the object's yaw on the table [deg].
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    yaw_deg: f64,
    /// Synthetic scene: camera elevation above the table [deg].
    #[arg(long, default_value_t = 30.0)]
    elevation_deg: f64,
    /// Synthetic scene: camera distance from the object [m].
    #[arg(long, default_value_t = 0.7)]
    distance: f64,
    /// world_from_sensor as x,y,z,qx,qy,qz,qw (m; quaternion). Default: world = the cloud file's frame (the sensor frame unless the file has a VIEWPOINT).
    #[arg(long, value_name = "X,Y,Z,QX,QY,QZ,QW", allow_hyphen_values = true)]
    world_from_sensor: Option<String>,
    /// Planner configuration (TOML).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print the answer as JSON.
    #[arg(long)]
    json: bool,
    /// Draw the contour, zone and force balance (paper Fig. 2 e–i) to this SVG.
    #[arg(long, value_name = "OUT.svg")]
    svg: Option<PathBuf>,
    /// The robot will not look again: never answer a next view; where one
    /// would be asked, the footprint fallback's grasp or `no_grasp`
    /// (`next_view.enabled = false`).
    #[arg(long)]
    last_view: bool,
}

/// Runs the command line; returns the process exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    // Rust ignores SIGPIPE, so `graspd plan … | head` would panic in println!.
    // Restore the default (exit quietly) for the printing commands; sockets
    // are unaffected (std and mio send with MSG_NOSIGNAL), and `serve` keeps
    // ignoring it all the same.
    #[cfg(unix)]
    if !matches!(cli.command, Command::Serve { .. }) {
        // SAFETY: called before any thread is spawned; SIG_DFL is a valid action.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    let result = match cli.command {
        Command::Plan(args) => run_plan(args),
        Command::Report {
            clouds,
            out,
            config,
        } => run_report(&clouds, &out, config.as_deref()),
        Command::Serve {
            config,
            listen,
            workers,
            log_format,
        } => run_serve(config.as_deref(), listen, workers, log_format),
        Command::Call(args) => run_call(args),
        Command::Health {
            addr,
            service,
            timeout_ms,
        } => run_health(&addr, &service, timeout_ms),
        Command::Openapi => {
            println!("{}", crate::service::openapi::json());
            Ok(())
        }
        Command::Ur5(args) => crate::ur::command::run(args),
        Command::UrSim(args) => crate::ur::command::run_sim(args, || {
            runtime()?.block_on(terminate());
            Ok(())
        }),
        Command::Load {
            addr,
            robots,
            robot_count,
            encoding,
            codec,
            http,
            rate,
            rates,
            concurrency,
            duration,
            in_process,
            json,
            security,
        } => run_load(
            addr,
            robots,
            robot_count,
            encoding,
            &codec,
            http,
            (rate, rates),
            concurrency,
            duration,
            in_process,
            json,
            &security,
        ),
        Command::Demo { seed, object, out } => {
            let seed = seed.unwrap_or_else(|| {
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(1, |d| d.as_secs() % 100_000)
            });
            let out = out.unwrap_or_else(|| std::env::temp_dir().join("graspd-demo"));
            crate::demo::run(seed, object.as_deref(), &out)
        }
        Command::SimBench {
            objects,
            poses,
            seed,
            max_views,
            noise,
            lying,
            families,
            sensor,
            execution_error,
            config,
            judge_hand,
            judge_physics,
            dynamics,
            at_rest,
            first_episode,
            no_last_view,
            room,
            seeds,
            json,
        } => match (families, config) {
            (Some(families), config) => run_families(
                families,
                poses,
                seeds.map_or(vec![seed], |s| s.0),
                Conditions {
                    sensor,
                    error: execution_error,
                    judge_hand: judge_hand.as_deref(),
                    physics: judge_physics,
                    dynamics,
                    at_rest,
                    first: first_episode,
                    no_last_view,
                    room,
                },
                config.as_deref(),
                json,
            ),
            (None, _) if dynamics => Err(
                "--dynamics: applies with --families; the arm benchmark has no rigid-body check".into(),
            ),
            (None, _) if no_last_view => Err(
                "--no-last-view: applies with --families; the arm benchmark tells its last view".into(),
            ),
            (None, _) if first_episode > 0 => Err(
                "--first-episode: applies with --families; the arm benchmark plays every pose".into(),
            ),
            (None, _) if room => Err(
                "--room: applies with --families; the arm benchmark's table is the UR5's".into(),
            ),
            (None, _) if at_rest => Err(
                "--at-rest: applies with --families; the arm benchmark's objects stand on flat bases".into(),
            ),
            (None, _) if judge_physics != crate::sim::judge::Physics::default() => Err(
                "--judge-physics: applies with --families; the arm benchmark judges with the default physics"
                    .into(),
            ),
            (None, _) if judge_hand.is_some() => Err(
                "--judge-hand: applies with --families; the arm benchmark judges with the UR5 profile's hand"
                    .into(),
            ),
            (None, _) if seeds.is_some() => {
                Err("--seeds: applies with --families; the arm benchmark takes one --seed".into())
            }
            (None, Some(_)) => Err(
                "--config: applies with --families; the arm benchmark plans with the UR5 profile's own configuration"
                    .into(),
            ),
            (None, None) => run_arm_bench(objects, poses, seed, max_views, noise, lying, json),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("graspd: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run_arm_bench(
    objects: Option<Vec<String>>,
    poses: usize,
    seed: u64,
    max_views: usize,
    noise: bool,
    lying: bool,
    json: bool,
) -> Result<(), String> {
    let objects = objects.unwrap_or_else(|| Shape::BUILTIN.iter().map(|s| s.to_string()).collect());
    let rows = crate::sim::bench::run(&objects, poses, seed, max_views, noise, lying)?;
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&rows).map_err(|e| e.to_string())?
        );
    } else {
        print!("{}", crate::sim::bench::table(&rows, max_views));
        for r in &rows {
            for (why, n) in &r.stops {
                println!("{}: {n} × {why}", r.object);
            }
        }
    }
    Ok(())
}

/// `A,B` (as `form` names them, e.g. `MM,DEG`): two numbers, each within
/// its inclusive range `(name, lo, hi)`, or an error naming the form or
/// the limits.
fn two_numbers(
    s: &str,
    form: &str,
    a: (&str, f64, f64),
    b: (&str, f64, f64),
) -> Result<(f64, f64), String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("{s:?} is not {form} (two numbers)"))?;
    match v[..] {
        [x, y] if (a.1..=a.2).contains(&x) && (b.1..=b.2).contains(&y) => Ok((x, y)),
        [_, _] => Err(format!(
            "{s:?}: {} must be in {}..={} and {} in {}..={}",
            a.0, a.1, a.2, b.0, b.1, b.2
        )),
        _ => Err(format!("{s:?} is not {form} (two numbers)")),
    }
}

/// `--execution-error MM,DEG`: two finite, non-negative numbers, at most
/// 50 mm and 30° (beyond that no grasp is meant to survive).
fn parse_execution_error(s: &str) -> Result<crate::sim::judge::ExecutionError, String> {
    let (mm, deg) = two_numbers(s, "MM,DEG", ("MM", 0.0, 50.0), ("DEG", 0.0, 30.0))?;
    Ok(crate::sim::judge::ExecutionError {
        position_m: mm / 1000.0,
        angle_rad: deg.to_radians(),
    })
}

/// `--judge-physics GRIP_N,COMPLIANCE_MM`: a grip force in 1..=1000 N and
/// a pad compliance in 0..=10 mm; the rest of the judge's physics is the
/// default.
fn parse_judge_physics(s: &str) -> Result<crate::sim::judge::Physics, String> {
    let (grip, mm) = two_numbers(
        s,
        "GRIP_N,COMPLIANCE_MM",
        ("GRIP_N", 1.0, 1000.0),
        ("COMPLIANCE_MM", 0.0, 10.0),
    )?;
    Ok(crate::sim::judge::Physics {
        grip_force_n: grip,
        pad_compliance_m: mm / 1000.0,
        ..Default::default()
    })
}

/// `--seeds`: distinct seeds, each the run of one `--seed`.
#[derive(Debug, Clone)]
struct Seeds(Vec<u64>);

/// Most seeds one `--seeds` runs (each a full benchmark).
const MAX_SEEDS: usize = 100;

/// `--seeds 41-45` or `1,2,7-9`: whole numbers and inclusive ranges,
/// distinct, at most [`MAX_SEEDS`] in all.
fn parse_seeds(s: &str) -> Result<Seeds, String> {
    let mut seeds: Vec<u64> = Vec::new();
    for part in s.split(',').map(str::trim) {
        let number = |t: &str| {
            t.trim().parse::<u64>().map_err(|_| {
                format!("{part:?} is not a seed (a whole number) or a range of them (A-B)")
            })
        };
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (number(a)?, number(b)?),
            None => {
                let n = number(part)?;
                (n, n)
            }
        };
        if lo > hi {
            return Err(format!("{part:?} runs backwards (write {hi}-{lo})"));
        }
        if hi - lo >= MAX_SEEDS as u64 || seeds.len() + (hi - lo) as usize >= MAX_SEEDS {
            return Err(format!("more than {MAX_SEEDS} seeds"));
        }
        for seed in lo..=hi {
            if seeds.contains(&seed) {
                return Err(format!("seed {seed} is listed twice"));
            }
            seeds.push(seed);
        }
    }
    Ok(Seeds(seeds))
}

/// How a families run's episodes are seen and executed: the sensor model,
/// the arm's error, and the hand the judge executes with when it is not
/// the configured one.
struct Conditions<'a> {
    sensor: SensorArg,
    error: crate::sim::judge::ExecutionError,
    judge_hand: Option<&'a Path>,
    physics: crate::sim::judge::Physics,
    dynamics: bool,
    at_rest: bool,
    /// Episodes before it are drawn, not played.
    first: usize,
    /// The second view planned as the first (`--no-last-view`).
    no_last_view: bool,
    /// The table in a room's corner (`--room`).
    room: bool,
}

fn run_families(
    families: Vec<String>,
    episodes: usize,
    seeds: Vec<u64>,
    conditions: Conditions,
    config: Option<&Path>,
    json: bool,
) -> Result<(), String> {
    let Conditions {
        sensor,
        error,
        judge_hand,
        physics,
        dynamics,
        at_rest,
        first,
        no_last_view,
        room,
    } = conditions;
    if first >= episodes {
        return Err(format!(
            "--first-episode {first}: must be under --poses ({episodes}), the episodes drawn"
        ));
    }
    let config = load_config(config)?;
    let hand = match judge_hand {
        Some(p) => Some(
            load_config(Some(p))
                .map_err(|e| format!("--judge-hand: {e}"))?
                .gripper,
        ),
        None => None,
    };
    let sensor = match sensor {
        SensorArg::Kinect => crate::sim::Sensor::Kinect,
        SensorArg::Harsh => crate::sim::Sensor::Harsh,
    };
    let families: Vec<String> = if families.iter().any(|f| f == "all") {
        crate::sim::families::FAMILIES
            .iter()
            .map(|s| s.to_string())
            .collect()
    } else {
        families
    };
    let runs = seeds
        .iter()
        .map(|&seed| {
            crate::sim::families::run(
                &families,
                episodes,
                seed,
                &config,
                sensor,
                &crate::sim::families::Execution {
                    error,
                    hand: hand.as_ref(),
                    physics,
                    dynamics,
                    at_rest,
                    first,
                    no_last_view,
                    room,
                },
            )
        })
        .collect::<Result<Vec<_>, _>>()?;
    if let [rows] = &runs[..] {
        return print_families(rows, json);
    }
    let sum = crate::sim::families::merge(&runs);
    if json {
        let out = serde_json::json!({ "seeds": seeds, "runs": runs, "sum": sum });
        println!(
            "{}",
            serde_json::to_string_pretty(&out).map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    print!("{}", crate::sim::families::seeds_table(&seeds, &runs));
    println!("\nSummed over the seeds:\n");
    print_families(&sum, false)
}

fn print_families(rows: &[crate::sim::families::FamilyRow], json: bool) -> Result<(), String> {
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&rows).map_err(|e| e.to_string())?
        );
    } else {
        print!("{}", crate::sim::families::table(rows));
        println!("\ngraspd's grasps held / answered, by the frame they came from:\n");
        print!("{}", crate::sim::families::approach_table(rows));
        println!("\nHeld within two views / the baseline's, at other friction coefficients:\n");
        print!("{}", crate::sim::families::mu_table(rows));
        let lifted = crate::sim::families::lifted_table(rows);
        if !lifted.is_empty() {
            println!(
                "\nThe rigid-body check (lift 15 cm at μ = 0.5), graspd beside the baseline:\n"
            );
            print!("{lifted}");
        }
        println!();
        for r in rows {
            for (why, n) in &r.failures {
                println!("{}: {n} × {why}", r.family);
            }
        }
    }
    Ok(())
}

fn load_config(path: Option<&Path>) -> Result<PlannerConfig, String> {
    match path {
        None => Ok(PlannerConfig::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
            PlannerConfig::from_toml(&text).map_err(|e| format!("{}: {e}", p.display()))
        }
    }
}

/// Parses `x,y,z,qx,qy,qz,qw`.
pub fn parse_pose(s: &str) -> Result<Isometry3<f64>, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| {
            t.trim()
                .parse::<f64>()
                .map_err(|_| format!("--world-from-sensor: {t:?} is not a number"))
        })
        .collect::<Result<_, _>>()?;
    if v.len() != 7 || v.iter().any(|x| !x.is_finite()) {
        return Err("--world-from-sensor needs 7 finite numbers: x,y,z,qx,qy,qz,qw".into());
    }
    let q = Quaternion::new(v[6], v[3], v[4], v[5]);
    if (q.norm() - 1.0).abs() > 1e-3 {
        return Err(format!(
            "--world-from-sensor: quaternion norm {:.4} is not 1",
            q.norm()
        ));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

fn run_plan(args: PlanArgs) -> Result<(), String> {
    let mut config = load_config(args.config.as_deref())?;
    if args.last_view {
        config = config.for_last_view();
    }
    let (cloud, world_from_sensor, source): (PointCloud, Isometry3<f64>, String) = match (
        &args.cloud,
        &args.synthetic,
    ) {
        (Some(path), None) => {
            let cloud = read_cloud(path).map_err(|e| e.to_string())?;
            let pose = match &args.world_from_sensor {
                Some(s) => parse_pose(s)?,
                // No pose: the world is the cloud's own frame, so the answer's
                // numbers are in the same frame as the file's points.
                None => cloud.cloud_from_sensor,
            };
            (cloud, pose, path.display().to_string())
        }
        (None, Some(_)) if args.world_from_sensor.is_some() => {
            return Err("--world-from-sensor does not apply to --synthetic: the scene places its own camera".into());
        }
        (None, Some(name)) => {
            let shape = Shape::load(name).map_err(|e| format!("--synthetic: {e}"))?;
            let view = sim::tabletop_view(
                shape,
                args.yaw_deg.to_radians(),
                args.distance,
                args.elevation_deg.to_radians(),
                0.0,
                &Camera::kinect(),
            );
            (
                view.cloud,
                view.world_from_sensor,
                format!("synthetic {name} (yaw {}°)", args.yaw_deg),
            )
        }
        _ => return Err("give a cloud file or --synthetic OBJECT (not both)".into()),
    };
    let (plan, trace) = planner::plan_traced(&cloud, &world_from_sensor, &config);
    if let Some(svg) = &args.svg {
        let text = crate::svg::render(&plan, &trace, &config, &source);
        std::fs::write(svg, text).map_err(|e| format!("{}: {e}", svg.display()))?;
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&plan).map_err(|e| e.to_string())?
        );
    } else {
        print!(
            "{}",
            describe(
                &plan,
                &source,
                args.world_from_sensor.is_some() || args.synthetic.is_some()
            )
        );
    }
    Ok(())
}

fn v3(v: &[f64; 3]) -> String {
    format!("({:+.4}, {:+.4}, {:+.4})", v[0], v[1], v[2])
}

fn q4(q: &[f64; 4]) -> String {
    format!(
        "(x {:+.4}, y {:+.4}, z {:+.4}, w {:+.4})",
        q[0], q[1], q[2], q[3]
    )
}

/// The human-readable answer; names the frame of every number.
pub fn describe(plan: &Plan, source: &str, world_given: bool) -> String {
    let mut s = String::new();
    let world = if world_given {
        "world frame"
    } else {
        "world frame = the cloud's frame (no --world-from-sensor)"
    };
    s += &format!(
        "cloud: {source}\noutcome: {}\nreason: {}\n",
        plan.outcome.name().replace('_', " "),
        plan.reason
    );
    match &plan.outcome {
        Outcome::Grasp {
            grasp,
            alternatives,
        } => {
            s += &format!("grasp TCP position [m], {world}: {}\n", v3(&grasp.position));
            s += &format!(
                "grasp orientation (columns: x closing, y finger width, z approach), {world}: {}\n",
                q4(&grasp.orientation)
            );
            s += &format!(
                "pre-grasp position [m], {world}: {}\n",
                v3(&grasp.pre_grasp.position)
            );
            s += &format!(
                "opening {:.4} m (object {:.4} m wide), δ {:.5} rad, |Z1 − Z2| {:.5} m\n",
                grasp.opening_m, grasp.object_width_m, grasp.delta_rad, grasp.z_diff_m
            );
            s += &format!("alternatives: {}\n", alternatives.len());
        }
        Outcome::NextView { next_view } => {
            s += &format!(
                "next sensor position [m], {world}: {}\n",
                v3(&next_view.sensor_position)
            );
            s += &format!(
                "next sensor orientation (world_from_sensor, z = optical axis), {world}: {}\n",
                q4(&next_view.sensor_orientation)
            );
            s += &format!(
                "rule {} after {}: α {:.4} rad, β {:+.4} rad, main plane {:.4} m, R {:.3} m\n",
                next_view.rule.as_str(),
                next_view.trigger.as_str().replace('_', " "),
                next_view.alpha_rad,
                next_view.beta_rad,
                next_view.main_plane_width_m,
                next_view.distance_m
            );
        }
        Outcome::NoObject | Outcome::NoGrasp => {}
    }
    if let Some(o) = &plan.object {
        s += &format!(
            "object centre [m], {world}: {} extent X/Y/Z {:.3}/{:.3}/{:.3} m ({})\n",
            v3(&o.world_from_object.position),
            o.extent_m[0],
            o.extent_m[1],
            o.extent_m[2],
            o.segmentation.as_str()
        );
    }
    let d = &plan.diagnostics;
    s += &format!(
        "points: input {}, finite in range {}, table {}, above table {}, voxels {}, clusters {}, object {}\n",
        d.points_input, d.points_finite_in_range, d.points_table, d.points_above_table, d.voxels, d.clusters, d.points_object
    );
    s += &format!(
        "rows {}, graspable {}, windows {} (XOZ failed {}, colliding {})\n",
        d.contour_rows, d.graspable_rows, d.windows, d.windows_xoz_failed, d.windows_colliding
    );
    s += &format!(
        "time [ms]: isolate {:.2}, world {:.2}, frame {:.2}, contour {:.2}, zone {:.2}, balance {:.2}, next view {:.2}, total {:.2}\n",
        d.isolate_ms, d.to_world_ms, d.object_frame_ms, d.contour_ms, d.zone_ms, d.balance_ms, d.next_view_ms, d.total_ms
    );
    s
}

fn run_report(dir: &Path, out: &Path, config: Option<&Path>) -> Result<(), String> {
    let config = load_config(config)?;
    let mut clouds: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "pcd" || e == "ply"))
        .collect();
    clouds.sort();
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut rows = Vec::new();
    let mut inputs: Vec<(String, PointCloud, Isometry3<f64>)> = Vec::new();
    for path in &clouds {
        let cloud = read_cloud(path).map_err(|e| e.to_string())?;
        let pose = cloud.cloud_from_sensor;
        let name = path
            .file_stem()
            .map_or("cloud".into(), |s| s.to_string_lossy().into_owned());
        inputs.push((name, cloud, pose));
    }
    for shape in Shape::BUILTIN {
        let view = sim::tabletop_view(
            Shape::builtin(shape).expect("built-in names resolve"),
            0.0,
            0.7,
            30f64.to_radians(),
            0.0,
            &Camera::kinect(),
        );
        inputs.push((
            format!("synthetic_{shape}"),
            view.cloud,
            view.world_from_sensor,
        ));
    }
    for (name, cloud, pose) in &inputs {
        let (plan, trace) = planner::plan_traced(cloud, pose, &config);
        let svg = out.join(format!("{name}.svg"));
        std::fs::write(&svg, crate::svg::render(&plan, &trace, &config, name))
            .map_err(|e| format!("{}: {e}", svg.display()))?;
        let figures = match &plan.outcome {
            Outcome::Grasp { grasp, .. } => format!(
                "{:.3} | {:.4} | {:.2}",
                grasp.opening_m,
                grasp.delta_rad,
                grasp.z_diff_m * 1e3
            ),
            _ => "– | – | –".into(),
        };
        rows.push(format!(
            "| [{name}]({name}.svg) | {} | {figures} | {:.2} | {} |",
            plan.outcome.name(),
            plan.diagnostics.total_ms,
            plan.reason.replace('|', "/")
        ));
        eprintln!(
            "{name}: {} ({:.2} ms)",
            plan.outcome.name(),
            plan.diagnostics.total_ms
        );
    }
    let mut md = String::from(
        "<!-- generated by `cargo run --release -- report ../shared/data/clouds --out docs` -->\n\
         | cloud | outcome | opening [m] | δ [rad] | \\|Z1 − Z2\\| [mm] | plan [ms] | why |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        md += &r;
        md.push('\n');
    }
    let path = out.join("results.md");
    std::fs::write(&path, md).map_err(|e| format!("{}: {e}", path.display()))?;
    eprintln!("wrote {} and {} SVGs", path.display(), inputs.len());
    Ok(())
}

fn init_tracing(format: LogFormat) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // Logs go to stderr, coloured only on a terminal.
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_target(false)
        .with_writer(std::io::stderr);
    let _ = match format {
        LogFormat::Json => builder.json().flatten_event(true).try_init(),
        LogFormat::Text => builder
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
            .try_init(),
    };
}

fn runtime() -> Result<tokio::runtime::Runtime, String> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| format!("tokio runtime: {e}"))
}

/// Resolves on SIGTERM or Ctrl-C.
async fn terminate() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
    tracing::info!("shutdown signal: draining");
}

fn run_serve(
    config: Option<&Path>,
    listen: Option<String>,
    workers: Option<usize>,
    log_format: LogFormat,
) -> Result<(), String> {
    init_tracing(log_format);
    let mut config = crate::service::ServiceConfig::load(config)?;
    if let Some(l) = listen {
        config.listen = l;
    }
    if let Some(w) = workers {
        config.pool.workers = w;
    }
    config.profiles()?;
    runtime()?.block_on(async move {
        let listener = tokio::net::TcpListener::bind(&config.listen)
            .await
            .map_err(|e| format!("listen {}: {e}", config.listen))?;
        // On stdout, for scripts that listen on port 0 and need the port.
        if let Ok(addr) = listener.local_addr() {
            println!("graspd listening on {addr}");
        }
        crate::service::run(listener, config, terminate()).await
    })
}

fn parse_codec(s: &str) -> Result<crate::cloud::wire::Codec, String> {
    s.parse().map_err(|e| format!("--{e}"))
}

fn run_health(addr: &str, service: &str, timeout_ms: u64) -> Result<(), String> {
    let timeout = std::time::Duration::from_millis(timeout_ms.clamp(1, 600_000));
    let (serving, status) =
        runtime()?.block_on(crate::service::client::health_check(addr, service, timeout))?;
    let what = if service.is_empty() {
        "(server)"
    } else {
        service
    };
    println!("{addr} {what}: {status}");
    if serving {
        Ok(())
    } else {
        Err(format!("{addr} {what}: {status}"))
    }
}

fn run_call(args: CallArgs) -> Result<(), String> {
    use crate::service::{client, proto};
    let security = args.security.load()?;
    let codec = parse_codec(&args.codec)?;
    let (cloud, true_pose) = match (&args.cloud, &args.synthetic) {
        (Some(p), None) => (read_cloud(p).map_err(|e| e.to_string())?, None),
        (None, Some(name)) => {
            let shape = Shape::load(name).map_err(|e| format!("--synthetic: {e}"))?;
            let v = sim::tabletop_view(shape, 0.0, 0.7, 30f64.to_radians(), 0.0, &Camera::kinect());
            (v.cloud, Some(v.world_from_sensor))
        }
        _ => return Err("give a cloud file or --synthetic OBJECT (not both)".into()),
    };
    let pose = match &args.world_from_sensor {
        Some(s) => Some(parse_pose(s)?),
        None => true_pose.filter(|_| args.joints.is_none()),
    };
    let names: Vec<String>;
    let joints = match &args.joints {
        Some(q) => {
            let robot = crate::robot::RobotProfile::builtin_ur5();
            names = robot
                .chain
                .as_ref()
                .map(|c| c.joint_names().map(String::from).collect())
                .unwrap_or_default();
            if q.len() != names.len() {
                return Err(format!(
                    "--joints: {} values, the UR5 has {} joints ({})",
                    q.len(),
                    names.len(),
                    names.join(", ")
                ));
            }
            Some((names.as_slice(), q.as_slice()))
        }
        None => None,
    };
    let mut req = client::plan_request(
        &args.robot,
        &cloud,
        args.encoding,
        codec,
        joints,
        pose.as_ref(),
        "graspd-call",
    )?;
    req.last_view = args.last_view;
    if args.print_request {
        let body =
            serde_json::to_string(&client::plan_request_json(&req)).map_err(|e| e.to_string())?;
        println!("{body}");
        return Ok(());
    }
    eprintln!(
        "sending {} bytes of cloud ({}, {})",
        client::body_bytes(&req),
        args.encoding.as_str(),
        args.codec
    );
    if args.http {
        let body =
            serde_json::to_vec(&client::plan_request_json(&req)).map_err(|e| e.to_string())?;
        let timeout = args.timeout_ms.map(|t| t.to_string());
        let mut headers = vec![("content-type", "application/json")];
        if let Some(t) = &timeout {
            headers.push((crate::service::http::TIMEOUT_HEADER, t.as_str()));
        }
        let (status, _, body) =
            client::http_request_with(&args.addr, "POST", "/v1/plan", &headers, &body, &security)
                .map_err(|e| client::describe_error(&args.addr, &e))?;
        println!("{}", String::from_utf8_lossy(&body));
        return if status == 200 {
            Ok(())
        } else {
            Err(format!("HTTP {status}"))
        };
    }
    runtime()?.block_on(async move {
        let channel =
            client::connect_replicas_with(&args.addr, std::time::Duration::from_secs(5), &security)
                .await?;
        let mut c = proto::grasp_planner_client::GraspPlannerClient::new(channel)
            .max_decoding_message_size(64 << 20)
            .max_encoding_message_size(64 << 20);
        let timeout = args.timeout_ms.map(std::time::Duration::from_millis);
        let resp = client::plan_retrying_with(&mut c, &req, timeout, &security)
            .await
            .map_err(|s| {
                format!(
                    "graspd answered {}: {}",
                    s.code().description(),
                    s.message()
                )
            })?;
        print!("{}", summarize(&resp));
        Ok(())
    })
}

/// A `PlanResponse` in words, every number with its frame.
fn summarize(r: &crate::service::proto::PlanResponse) -> String {
    use crate::service::proto;
    let outcome = match proto::Outcome::try_from(r.outcome) {
        Ok(proto::Outcome::Grasp) => "grasp",
        Ok(proto::Outcome::NextView) => "next view",
        Ok(proto::Outcome::NoObject) => "no object",
        Ok(proto::Outcome::NoGrasp) => "no grasp",
        _ => "unknown outcome",
    };
    let pose = |p: &Option<proto::Pose>| match p {
        Some(proto::Pose {
            position: Some(t),
            orientation: Some(q),
        }) => format!(
            "({:+.3}, {:+.3}, {:+.3}) m, orientation (x, y, z, w) ({:+.4}, {:+.4}, {:+.4}, {:+.4})",
            t.x, t.y, t.z, q.x, q.y, q.z, q.w
        ),
        _ => "–".into(),
    };
    let mut s = format!("{outcome}: {}\n", r.reason);
    s += &format!(
        "  robot {}, request {}, frame {}\n",
        r.robot_id, r.request_id, r.frame
    );
    s += &format!(
        "  sensor (world_from_sensor): {}\n",
        pose(&r.world_from_sensor)
    );
    if let Some(g) = &r.grasp {
        s += &format!("  grasp TCP: {}\n", pose(&g.pose));
        s += &format!("  pre-grasp: {}\n", pose(&g.pre_grasp));
        s += &format!(
            "  open to {:.3} m (object {:.3} m wide), δ {:.4} rad, |Z1 − Z2| {:.2} mm, {} alternative(s)\n",
            g.opening_m,
            g.object_width_m,
            g.delta_rad,
            g.z_diff_m * 1e3,
            r.alternatives.len()
        );
    }
    if let Some(n) = &r.next_view {
        s += &format!(
            "  next view (world_from_sensor): {}\n",
            pose(&n.sensor_pose)
        );
        s += &format!(
            "  {} rule, trigger {}, α {:.1}°, β {:.1}°, R {:.2} m, {} alternative(s)\n",
            n.rule,
            n.trigger,
            n.alpha_rad.to_degrees(),
            n.beta_rad.to_degrees(),
            n.distance_m,
            n.alternatives.len()
        );
    }
    if let Some(t) = &r.timings {
        s += &format!(
            "  server: queue {:.2} ms, decode {:.2} ms, plan {:.2} ms, total {:.2} ms\n",
            t.queue_ms, t.decode_ms, t.plan_ms, t.total_ms
        );
    }
    s
}

#[allow(clippy::too_many_arguments)]
fn run_load(
    addr: String,
    robots: Vec<String>,
    robot_count: Option<usize>,
    encoding: crate::service::client::Encoding,
    codec: &str,
    http: bool,
    (rate, rates): (Option<f64>, Option<Vec<f64>>),
    concurrency: usize,
    duration: f64,
    in_process: bool,
    json: bool,
    security: &crate::service::client::SecurityArgs,
) -> Result<(), String> {
    let security = security.load()?;
    let robots = match robot_count {
        Some(n) => (0..n).map(|k| format!("ur5-{k}")).collect(),
        None => robots,
    };
    if !(duration.is_finite() && duration > 0.0 && duration <= 3600.0) {
        return Err("--duration: between 0 and 3600 s".into());
    }
    // An in-process server gets one built-in UR5 profile per robot id.
    let mut server = None;
    let addr = if in_process {
        let rt = runtime()?;
        let listener = rt
            .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
            .map_err(|e| e.to_string())?;
        let local = listener.local_addr().map_err(|e| e.to_string())?;
        let mut config = crate::service::ServiceConfig::default();
        config.robots = robots
            .iter()
            .map(|id| crate::service::config::RobotConfig {
                id: id.clone(),
                urdf: Some("builtin:ur5".into()),
                base_link: "base".into(),
                flange_link: "tool0".into(),
                flange_from_sensor: Some(crate::service::config::PoseConfig {
                    position: [0.0, 0.0, 0.1],
                    orientation: [0.0, 0.0, 0.0, 1.0],
                }),
                camera_link: None,
                planner: PlannerConfig::default(),
                weight: 1,
                rate_limit_per_s: None,
                rate_burst: None,
                token_sha256: None,
                token_sha256_file: None,
                client_subject: None,
            })
            .collect();
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let handle = rt.spawn(crate::service::run(listener, config, async move {
            let _ = rx.await;
        }));
        std::thread::sleep(std::time::Duration::from_millis(200));
        server = Some((rt, tx, handle));
        local.to_string()
    } else {
        addr
    };
    let spec = crate::load::LoadSpec {
        addr,
        robots,
        encoding,
        codec: parse_codec(codec)?,
        http,
        rate,
        rates,
        concurrency,
        duration: std::time::Duration::from_secs_f64(duration),
        security,
    };
    let report = crate::load::run(&spec)?;
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?
        );
    } else {
        print!("{}", report.text());
    }
    if let Some((rt, tx, handle)) = server {
        let _ = tx.send(());
        let _ = rt.block_on(handle);
    }
    Ok(())
}
