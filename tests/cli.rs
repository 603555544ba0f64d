//! The `graspd` binary as a user runs it.

mod common;

use std::process::Command;

fn graspd(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_graspd"))
        .args(args)
        .output()
        .expect("graspd runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn synthetic_default_prints_the_json_model() {
    let (ok, out, err) = graspd(&["plan", "--synthetic", "bottle", "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["outcome"], "grasp");
    assert_eq!(v["frame"], "world");
    assert!(v["reason"].as_str().is_some_and(|r| !r.is_empty()));
    assert_eq!(v["grasp"]["position"].as_array().unwrap().len(), 3);
    let q: Vec<f64> = v["grasp"]["orientation"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(
        (q.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-9,
        "unit quaternion {q:?}"
    );
    for key in ["opening_m", "delta_rad", "z_diff_m"] {
        assert!(v["grasp"][key].as_f64().is_some(), "grasp.{key}");
    }
    for key in [
        "isolate_ms",
        "to_world_ms",
        "object_frame_ms",
        "contour_ms",
        "zone_ms",
        "balance_ms",
        "next_view_ms",
        "total_ms",
    ] {
        assert!(
            v["diagnostics"][key].as_f64().is_some(),
            "diagnostics.{key}"
        );
    }
}

/// `graspd plan --synthetic box --config examples/paper.toml --json`, with
/// `extra` arguments, as JSON.
fn paper_box(extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "plan",
        "--synthetic",
        "box",
        "--config",
        "examples/paper.toml",
        "--json",
    ];
    args.extend_from_slice(extra);
    let (ok, out, err) = graspd(&args);
    assert!(ok, "{err}");
    serde_json::from_str(&out).unwrap()
}

#[test]
fn next_view_json_has_the_sensor_pose() {
    // The paper's planner on the box, as in its Table I: a next view (the
    // default grasps it from above).
    let v = paper_box(&[]);
    assert_eq!(v["outcome"], "next_view");
    assert_eq!(
        v["next_view"]["sensor_position"].as_array().unwrap().len(),
        3
    );
    assert_eq!(
        v["next_view"]["sensor_orientation"]
            .as_array()
            .unwrap()
            .len(),
        4
    );
    assert_eq!(v["next_view"]["rule"], "tangent");
}

#[test]
fn on_the_last_view_the_next_view_is_refused_with_its_reason() {
    // The same box and planner, told the robot will not look again: the
    // paper has no footprint fallback, so no_grasp, saying which view it
    // would have asked for.
    let v = paper_box(&["--last-view"]);
    assert_eq!(v["outcome"], "no_grasp");
    assert!(v["next_view"].is_null());
    let reason = v["reason"].as_str().unwrap();
    assert!(reason.contains("tangent"), "{reason}");
    assert!(reason.contains("next_view.enabled is false"), "{reason}");
}

#[test]
fn real_cloud_with_pose_names_frames_and_draws_svg() {
    let Some(p) = common::data_file("clouds/krylon.pcd") else {
        return;
    };
    let svg = std::env::temp_dir().join(format!("graspd-cli-{}.svg", std::process::id()));
    let (ok, out, err) = graspd(&[
        "plan",
        p.to_str().unwrap(),
        "--world-from-sensor",
        "0.4,0,0.3,0,0,0,1",
        "--svg",
        svg.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("outcome: grasp"), "{out}");
    assert!(
        out.contains("world frame"),
        "every number names its frame: {out}"
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        text.starts_with("<svg") && text.contains("<polygon") && text.contains("δ ="),
        "SVG has the contour and δ"
    );
}

#[test]
fn bad_inputs_are_refused_with_the_field_named() {
    let (ok, _, err) = graspd(&[
        "plan",
        "--synthetic",
        "bottle",
        "--world-from-sensor",
        "1,2,3,0,0,0,1",
    ]);
    assert!(!ok && err.contains("--world-from-sensor"), "{err}");
    if let Some(p) = common::data_file("clouds/milk.pcd") {
        let (ok, _, err) = graspd(&["plan", p.to_str().unwrap(), "--world-from-sensor", "1,2,3"]);
        assert!(!ok && err.contains("7 finite numbers"), "{err}");
        let (ok, _, err) = graspd(&[
            "plan",
            p.to_str().unwrap(),
            "--world-from-sensor",
            "0,0,0,0,0,0,2",
        ]);
        assert!(!ok && err.contains("norm"), "{err}");
    }
    let cfg = std::env::temp_dir().join(format!("graspd-bad-{}.toml", std::process::id()));
    std::fs::write(&cfg, "[gripper]\nmax_opening_m = -0.1\n").unwrap();
    let (ok, _, err) = graspd(&[
        "plan",
        "--synthetic",
        "bottle",
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("gripper.max_opening_m"), "{err}");
    let (ok, _, err) = graspd(&["plan", "/nonexistent/cloud.pcd"]);
    assert!(!ok && err.contains("/nonexistent/cloud.pcd"), "{err}");
    let (ok, _, err) = graspd(&["plan", "--synthetic", "teapot"]);
    assert!(!ok && err.contains("teapot"), "{err}");
}

/// `graspd serve` answers on the port it logs (on stderr) and prints (on
/// stdout), serves `graspd call`, drains and exits 0 on SIGTERM.
#[test]
fn serve_exits_cleanly_on_sigterm() {
    use std::io::{BufRead, BufReader};
    let mut child = Command::new(env!("CARGO_BIN_EXE_graspd"))
        .args(["serve", "--listen", "127.0.0.1:0", "--workers", "1"])
        .env("RUST_LOG", "info")
        .env("NO_COLOR", "1")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Read the log on a thread, so that a silent server fails the test instead of hanging it.
    let out = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    let addr = loop {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        let Ok(line) = rx.recv_timeout(left) else {
            let _ = child.kill();
            panic!("graspd serve did not log its address within 20 s");
        };
        if let Some(at) = line.find("addr=") {
            break line[at + 5..]
                .split_whitespace()
                .next()
                .unwrap()
                .to_string();
        }
    };
    let (status, _, body) =
        graspd::service::client::http_request(&addr, "GET", "/healthz", &[], b"").unwrap();
    assert_eq!((status, body.as_slice()), (200, b"ok\n".as_slice()));
    // For scripts, the bound address is also the first line on stdout.
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert_eq!(first.trim_end(), format!("graspd listening on {addr}"));
    // `graspd health`, what a container HEALTHCHECK runs: grpc.health.v1.
    let (ok, text, err) = graspd(&["health", "--addr", &addr]);
    assert!(ok, "{err}");
    assert_eq!(
        text.trim_end(),
        format!("{addr} grasp.v1.GraspPlanner: SERVING")
    );
    let (ok, _, err) = graspd(&["health", "--addr", &addr, "--service", "grasp.v9.Nothing"]);
    assert!(!ok && err.contains("service not registered"), "{err}");
    // A call from a "second terminal", over gRPC and over HTTP.
    let (ok, text, err) = graspd(&["call", "--synthetic", "bottle", "--addr", &addr]);
    assert!(ok, "{err}");
    assert!(text.starts_with("grasp: "), "{text}");
    assert!(
        text.contains("frame world") && text.contains("grasp TCP: ("),
        "{text}"
    );
    // The address as tonic and grpcurl users write it, with the scheme.
    let (ok, text, err) = graspd(&[
        "call",
        "--synthetic",
        "can",
        "--addr",
        &format!("http://{addr}/"),
    ]);
    assert!(ok, "{err}");
    assert!(text.starts_with("grasp: "), "{text}");
    // Nothing listening: the error names the address and what happened.
    let (ok, _, err) = graspd(&["call", "--synthetic", "can", "--addr", "127.0.0.1:1"]);
    assert!(!ok);
    assert!(
        err.contains("127.0.0.1:1") && err.contains("refused"),
        "{err}"
    );
    let (ok, _, err) = graspd(&[
        "call",
        "--synthetic",
        "can",
        "--addr",
        "https://x:1",
        "--http",
    ]);
    assert!(!ok);
    assert!(
        err.contains("https://x:1") && err.contains("needs --tls-ca"),
        "{err}"
    );
    let (ok, text, err) = graspd(&["call", "--synthetic", "bottle", "--addr", &addr, "--http"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["outcome"], "grasp");
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    assert!(status.success(), "exit status {status:?}");
    let rest: Vec<String> = rx.iter().collect();
    assert!(rest.iter().any(|l| l.contains("stopped")), "{rest:?}");
}

/// `graspd demo` runs the whole loop through an in-process server, prints the
/// grasp in the base frame with the judge's verdict, and writes its pictures.
#[test]
fn demo_runs_the_loop_and_writes_pictures() {
    let out = std::env::temp_dir().join(format!("graspd-demo-{}", std::process::id()));
    let (ok, text, err) = graspd(&[
        "demo",
        "--seed",
        "3",
        "--object",
        "bottle",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(text.contains("seed 3"), "the seed is printed: {text}");
    assert!(text.contains("view 1: sensor at"), "{text}");
    assert!(text.contains("grasp after 1 view(s), base frame"), "{text}");
    assert!(text.contains("judge: holds"), "{text}");
    for f in ["demo_scene.svg", "demo_plan.svg"] {
        let svg = std::fs::read_to_string(out.join(f)).unwrap();
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"), "{f}");
    }
}

/// `graspd load` drives an in-process server open-loop and reports latency
/// percentiles from intended send times.
#[test]
fn load_generator_reports_percentiles() {
    let (ok, text, err) = graspd(&[
        "load",
        "--in-process",
        "--robot-count",
        "2",
        "--rate",
        "40",
        "--duration",
        "1",
        "--json",
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["robots"], 2);
    assert!(v["requests"].as_u64().unwrap() >= 35, "{v}");
    assert!(v["ok"].as_u64().unwrap() >= 30, "{v}");
    let (p50, p99, max) = (
        v["p50_ms"].as_f64().unwrap(),
        v["p99_ms"].as_f64().unwrap(),
        v["max_ms"].as_f64().unwrap(),
    );
    assert!(p50 > 0.0 && p50 <= p99 && p99 <= max, "{v}");
}

/// `graspd ur5` on the simulator: joints over RTDE from the simulated
/// controller, the grasp executed as URScript, every step timed and framed.
#[test]
fn ur5_client_grasps_on_the_simulator() {
    let (ok, text, err) = graspd(&["ur5", "--seed", "3", "--object", "bottle"]);
    assert!(ok, "{err}");
    assert!(text.contains("(RTDE, controller t"), "{text}");
    assert!(
        text.contains("[sensor optical frame] 16-bit depth"),
        "{text}"
    );
    assert!(text.contains("def graspd_grasp():"), "{text}");
    assert!(
        text.contains("done: grasped and lifted after 1 view(s)"),
        "{text}"
    );
}

/// From a file with joints on the command line, the grasp is printed as
/// URScript, not sent; limits above the caps are refused by flag.
#[test]
fn ur5_client_from_a_file_prints_the_script() {
    let Some(cloud) = common::data_file("clouds/krylon.pcd") else {
        return;
    };
    let cloud = cloud.to_str().unwrap();
    let joints = "0,-1.9,1.9,-1.57,-1.57,0";
    let (ok, text, err) = graspd(&["ur5", "--cloud", cloud, "--joints", joints]);
    assert!(ok, "{err}");
    assert!(
        text.contains("int16 x, y, z at 1 mm"),
        "an unorganized cloud is quantized: {text}"
    );
    assert!(text.contains("not sent (dry run"), "{text}");
    assert!(text.contains("movel(["), "{text}");
    let (ok, _, err) = graspd(&[
        "ur5",
        "--cloud",
        cloud,
        "--joints",
        joints,
        "--tool-speed",
        "1",
    ]);
    assert!(!ok);
    assert!(
        err.contains("--tool-speed 1 m/s: must be > 0 and ≤ 0.25"),
        "{err}"
    );
    let (ok, _, err) = graspd(&["ur5", "--cloud", cloud, "--joints", "0,1"]);
    assert!(!ok);
    assert!(err.contains("--joints: 2 values"), "{err}");
}

/// A simulated controller on 127.0.0.1 and the `graspd ur5` flags that
/// drive it as a real robot: `--robot-host`, its two ports, and a
/// `--capture-cmd` that copies the krylon cloud (None without the data).
fn simulated_robot() -> Option<(graspd::ur::controller::SimController, Vec<String>)> {
    let cloud = common::data_file("clouds/krylon.pcd")?;
    let c =
        graspd::ur::controller::SimController::start([0.0, -1.9, 1.9, -1.57, -1.57, 0.0]).unwrap();
    let args = [
        "ur5".to_string(),
        "--robot-host".into(),
        "127.0.0.1".into(),
        "--rtde-port".into(),
        c.rtde_addr.port().to_string(),
        "--secondary-port".into(),
        c.secondary_addr.port().to_string(),
        "--capture-cmd".into(),
        format!("cp '{}' \"$GRASPD_CAPTURE\"", cloud.display()),
    ];
    Some((c, args.to_vec()))
}

/// The real-robot path — `--robot-host` with RTDE and secondary ports and a
/// `--capture-cmd` — against a simulated controller on 127.0.0.1: without
/// `--execute` nothing reaches the controller; with it, the program does.
#[test]
fn ur5_client_drives_a_controller_only_with_execute() {
    let Some((c, robot_args)) = simulated_robot() else {
        return;
    };
    let args: Vec<&str> = robot_args.iter().map(String::as_str).collect();
    let (ok, text, err) = graspd(&args);
    assert!(ok, "{err}");
    assert!(text.contains("URControl 5.11.0.0"), "{text}");
    assert!(text.contains("printed only (no --execute)"), "{text}");
    assert!(text.contains("GRASPD_CAPTURE="), "{text}");
    assert!(c.state().programs.is_empty(), "a dry run sends nothing");

    let mut with_execute = args.to_vec();
    with_execute.push("--execute");
    let (ok, text, err) = graspd(&with_execute);
    assert!(ok, "{err}");
    assert!(text.contains("done: grasped and lifted"), "{text}");
    let state = c.state();
    assert_eq!(state.programs.len(), 1);
    assert!(state.programs[0].starts_with("def graspd_grasp():"));
}

/// The client takes its robot profile from the service configuration the
/// server runs with, and refuses profiles it cannot drive, naming the id.
#[test]
fn ur5_client_uses_the_service_configuration() {
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/graspd.toml");
    let (ok, text, err) = graspd(&[
        "ur5", "--config", config, "--seed", "3", "--object", "bottle",
    ]);
    assert!(ok, "{err}");
    assert!(text.contains("done: grasped and lifted"), "{text}");
    let (ok, _, err) = graspd(&["ur5", "--config", config, "--robot-id", "fixed-camera"]);
    assert!(!ok);
    assert!(
        err.contains("\"fixed-camera\": the profile has no URDF"),
        "{err}"
    );
    let (ok, _, err) = graspd(&["ur5", "--robot-id", "ur10"]);
    assert!(!ok);
    assert!(
        err.contains("--robot-id \"ur10\": no such robot profile"),
        "{err}"
    );
}

/// Client and server must be the same robot: against a server whose UR5 has
/// its camera 2 cm further out, the client refuses (naming the difference)
/// until it is given the server's configuration.
#[test]
fn ur5_client_refuses_a_server_with_another_profile() {
    use std::io::{BufRead, BufReader};
    let dir = std::env::temp_dir().join(format!("graspd-profile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("graspd.toml");
    std::fs::write(
        &config,
        "[[robots]]\nid = \"ur5\"\nurdf = \"builtin:ur5\"\nbase_link = \"base\"\nflange_link = \"tool0\"\n\
         flange_from_sensor = { position = [0.0, 0.0, 0.12], orientation = [0.0, 0.0, 0.0, 1.0] }\n",
    )
    .unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_graspd"))
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--workers",
            "1",
            "--config",
        ])
        .arg(&config)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Killed however the test ends.
    struct Server(std::process::Child);
    impl Drop for Server {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let out = child.stdout.take().unwrap();
    let _server = Server(child);
    let mut first = String::new();
    BufReader::new(out).read_line(&mut first).unwrap();
    let addr = first
        .trim_end()
        .strip_prefix("graspd listening on ")
        .unwrap()
        .to_string();
    let (ok, _, err) = graspd(&["ur5", "--addr", &addr, "--seed", "3", "--object", "bottle"]);
    assert!(!ok);
    assert!(
        err.contains("the server's profile is not the client's")
            && err.contains("flange_from_sensor"),
        "{err}"
    );
    let config = config.to_str().unwrap();
    let (ok, text, err) = graspd(&[
        "ur5", "--addr", &addr, "--config", config, "--seed", "3", "--object", "bottle",
    ]);
    assert!(ok, "{err}");
    assert!(text.contains("done: grasped and lifted"), "{text}");
}

/// `--confirm` shows each program and sends it only after `y` on stdin.
#[test]
fn ur5_client_sends_only_what_is_confirmed() {
    use std::io::Write;
    let Some((c, robot_args)) = simulated_robot() else {
        return;
    };
    let run = |answer: &str| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_graspd"))
            .args(&robot_args)
            .args(["--execute", "--confirm"])
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        child
            .stdin
            .take()
            .unwrap()
            .write_all(answer.as_bytes())
            .unwrap();
        let out = child.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let text = run("n\n");
    assert!(
        text.contains("send `graspd_grasp` to the robot? [y/N]"),
        "{text}"
    );
    assert!(
        text.contains("not confirmed: the grasp was not sent"),
        "{text}"
    );
    assert!(c.state().programs.is_empty());
    let text = run("y\n");
    assert!(text.contains("done: grasped and lifted"), "{text}");
    assert_eq!(c.state().programs.len(), 1);
}

/// A `graspd serve` on a free port of 127.0.0.1, killed when dropped.
struct Replica {
    child: std::process::Child,
    addr: String,
}

impl Replica {
    fn start() -> Self {
        Self::spawn(&[], &[], std::process::Stdio::null())
    }

    /// `graspd serve --listen 127.0.0.1:0 --workers 1 EXTRA…` with `envs`
    /// and its log (stderr) to `log`; returns once it printed its address.
    fn spawn(extra: &[&str], envs: &[(&str, &str)], log: std::process::Stdio) -> Self {
        use std::io::{BufRead, BufReader};
        let mut child = Command::new(env!("CARGO_BIN_EXE_graspd"))
            .args(["serve", "--listen", "127.0.0.1:0", "--workers", "1"])
            .args(extra)
            .envs(envs.iter().copied())
            .stdout(std::process::Stdio::piped())
            .stderr(log)
            .spawn()
            .unwrap();
        let mut first = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut first)
            .unwrap();
        let addr = first
            .trim_end()
            .strip_prefix("graspd listening on ")
            .unwrap()
            .to_string();
        Self { child, addr }
    }

    fn completed(&self) -> u64 {
        let (_, _, body) =
            graspd::service::client::http_request(&self.addr, "GET", "/metrics", &[], b"").unwrap();
        let text = String::from_utf8(body).unwrap();
        text.lines()
            .find_map(|l| l.strip_prefix("graspd_jobs_total{end=\"completed\"} "))
            .unwrap()
            .parse()
            .unwrap()
    }
}

impl Drop for Replica {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Client-side balancing: `--addr A,B` spreads `graspd load` over both
/// replicas; with one of them gone the other answers everything; with
/// none, the error names every address.
#[test]
fn several_addresses_are_balanced_over() {
    let (a, b) = (Replica::start(), Replica::start());
    let both = format!("{},{}", a.addr, b.addr);
    let (ok, text, err) = graspd(&[
        "load",
        "--addr",
        &both,
        "--rate",
        "20",
        "--duration",
        "2",
        "--json",
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["ok"], v["requests"], "{text}");
    let (na, nb) = (a.completed(), b.completed());
    assert!(na >= 5 && nb >= 5, "a {na}, b {nb}: not spread");
    let gone = {
        let dead = Replica::start();
        dead.addr.clone()
    };
    let (ok, text, err) = graspd(&[
        "call",
        "--addr",
        &format!("{gone},{}", a.addr),
        "--synthetic",
        "bottle",
    ]);
    assert!(ok, "{err}");
    assert!(text.starts_with("grasp: "), "{text}");
    drop((a, b));
    let (ok, _, err) = graspd(&["call", "--addr", &both, "--synthetic", "bottle"]);
    assert!(!ok);
    assert!(
        err.contains("cannot reach any of the 2 graspd replicas"),
        "{err}"
    );
}

/// SIGTERM under load: every request the server admitted is answered (the
/// client's successes equal the server's completed plans, none expired or
/// abandoned), what came after is refused as UNAVAILABLE, and graspd exits
/// 0 well within its drain timeout.
#[test]
fn sigterm_under_load_loses_no_admitted_request() {
    use std::io::{BufRead, BufReader};
    let envs = [
        ("RUST_LOG", "info"),
        ("NO_COLOR", "1"),
        ("GRASPD_DRAIN_TIMEOUT_S", "10"),
    ];
    let mut server = Replica::spawn(&[], &envs, std::process::Stdio::piped());
    let (addr, child) = (server.addr.clone(), &mut server.child);
    let log = child.stderr.take().unwrap();
    let log = std::thread::spawn(move || {
        BufReader::new(log)
            .lines()
            .map_while(Result::ok)
            .collect::<Vec<String>>()
    });
    let load = {
        let addr = addr.clone();
        std::thread::spawn(move || {
            graspd(&[
                "load",
                "--addr",
                &addr,
                "--rate",
                "30",
                "--duration",
                "3",
                "--json",
            ])
        })
    };
    std::thread::sleep(std::time::Duration::from_millis(1200));
    let sent = std::time::Instant::now();
    assert!(Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    let status = child.wait().unwrap();
    let took = sent.elapsed();
    assert!(status.success(), "exit status {status:?}");
    assert!(
        took < std::time::Duration::from_secs(10),
        "drained in {took:?}"
    );
    let (ok, text, err) = load.join().unwrap();
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let answered = v["ok"].as_u64().unwrap();
    let errors = v["errors"].as_object().unwrap();
    assert!(answered >= 10, "{text}");
    assert!(
        errors.keys().all(|k| k == "UNAVAILABLE"),
        "only refusals after the signal: {text}"
    );
    let lines = log.join().unwrap();
    let stopped = lines
        .iter()
        .find(|l| l.contains("graspd stopped"))
        .unwrap_or_else(|| panic!("{lines:?}"));
    assert!(
        stopped.contains(&format!("completed={answered} "))
            && stopped.contains("expired=0")
            && stopped.contains("abandoned=0"),
        "server: {stopped}; client answered {answered}"
    );
}

/// `--log-format json`: one JSON object a line, one line per request with
/// its id, robot, encoding, sizes, timings, outcome and code; the id is the
/// caller's `x-request-id` when the message has none, and it comes back on
/// the answer, refusals included.
#[test]
fn each_request_is_one_json_log_line_with_its_id() {
    use std::io::{BufRead, BufReader};
    let log = std::process::Stdio::piped();
    let mut server = Replica::spawn(&["--log-format", "json"], &[("RUST_LOG", "info")], log);
    let (addr, child) = (server.addr.clone(), &mut server.child);
    let (ok, _, err) = graspd(&["call", "--addr", &addr, "--synthetic", "bottle"]);
    assert!(ok, "{err}");
    let (status, headers, body) = graspd::service::client::http_request(
        &addr,
        "POST",
        "/v1/plan",
        &[
            ("content-type", "application/json"),
            ("x-request-id", "cell-3-frame-42"),
        ],
        br#"{"robot_id": "ur5"}"#,
    )
    .unwrap();
    assert_eq!(status, 400, "{}", String::from_utf8_lossy(&body));
    assert!(
        headers
            .iter()
            .any(|(k, v)| k == "x-request-id" && v == "cell-3-frame-42"),
        "{headers:?}"
    );
    assert!(Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    let mut lines = Vec::new();
    for line in BufReader::new(child.stderr.take().unwrap()).lines() {
        lines.push(line.unwrap());
    }
    child.wait().unwrap();
    let parsed: Vec<serde_json::Value> = lines
        .iter()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    let planned = parsed
        .iter()
        .find(|v| v["message"] == "plan")
        .unwrap_or_else(|| panic!("{lines:?}"));
    assert_eq!(planned["request_id"], "graspd-call");
    assert_eq!(planned["robot"], "ur5");
    assert_eq!(planned["transport"], "grpc");
    assert_eq!(planned["outcome"], "grasp");
    assert_eq!(planned["code"], "Ok");
    assert!(planned["bytes"].as_u64().unwrap() > 1000);
    assert!(planned["total_ms"].as_f64().unwrap() >= planned["plan_ms"].as_f64().unwrap());
    let refused = parsed
        .iter()
        .find(|v| v["message"] == "plan refused")
        .unwrap_or_else(|| panic!("{lines:?}"));
    assert_eq!(refused["request_id"], "cell-3-frame-42");
    assert_eq!(refused["code"], "InvalidArgument");
}

/// `graspd load --rates`: one open-loop rate per robot, a per-robot report;
/// a count that does not match the robots is refused by name.
#[test]
fn load_takes_a_rate_per_robot() {
    let (ok, text, err) = graspd(&[
        "load",
        "--in-process",
        "--robot-count",
        "2",
        "--rates",
        "20,5",
        "--duration",
        "1",
        "--json",
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let per: Vec<u64> = v["per_robot"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["ok"].as_u64().unwrap() + r["errors"].as_u64().unwrap())
        .collect();
    assert_eq!(per, [20, 5], "{text}");
    let (ok, _, err) = graspd(&[
        "load",
        "--in-process",
        "--robot-count",
        "2",
        "--rates",
        "20",
    ]);
    assert!(!ok);
    assert!(
        err.contains("--rates: one rate per robot (2 robots)"),
        "{err}"
    );
}

/// SIGHUP reads the configuration file again for the credentials: the new
/// token plans, the old one is refused, and a file that does not load
/// leaves the credentials as they were.
#[test]
fn sighup_reloads_the_robot_tokens() {
    let dir = std::env::temp_dir().join(format!("graspd-reload-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("graspd.toml");
    let write = |token_sha256: &str| {
        std::fs::write(
            &file,
            format!(
                "[[robots]]\nid = \"ur5\"\nurdf = \"builtin:ur5\"\n\
                 flange_from_sensor = {{ position = [0.0, 0.0, 0.1], orientation = [0.0, 0.0, 0.0, 1.0] }}\n\
                 token_sha256 = \"{token_sha256}\"\n"
            ),
        )
        .unwrap()
    };
    let hex = |t: &str| -> String {
        graspd::service::auth::hash(t)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    };
    write(&hex("first"));
    let server = Replica::spawn(
        &["--config", file.to_str().unwrap()],
        &[],
        std::process::Stdio::null(),
    );
    let call = |token: &str| {
        graspd(&[
            "call",
            "--synthetic",
            "can",
            "--addr",
            &server.addr,
            "--token",
            token,
        ])
    };
    let hup = |pid: u32| {
        assert!(Command::new("kill")
            .args(["-HUP", &pid.to_string()])
            .status()
            .unwrap()
            .success())
    };
    let (ok, _, err) = call("first");
    assert!(ok, "{err}");
    write(&hex("second"));
    hup(server.child.id());
    // The reload is asynchronous: wait until the new token plans.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    while !call("second").0 {
        assert!(
            std::time::Instant::now() < deadline,
            "the new token never planned"
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let (ok, _, err) = call("first");
    assert!(
        !ok && err.contains("the bearer token is not one this server knows"),
        "{err}"
    );
    // A broken file: refused, the second token still plans.
    write("not-a-hash");
    hup(server.child.id());
    std::thread::sleep(std::time::Duration::from_millis(300));
    let (ok, _, err) = call("second");
    assert!(ok, "{err}");
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `graspd sim-bench ARGS --json`, which must succeed, parsed.
fn sim_bench_json(args: &[&str]) -> serde_json::Value {
    let args = [&["sim-bench"], args, &["--json"]].concat();
    let (ok, out, err) = graspd(&args);
    assert!(ok, "{err}");
    serde_json::from_str(&out).unwrap()
}

/// `sim-bench --seeds` runs each seed as `--seed` would and sums them per
/// family; a bad list is refused with the flag named.
#[test]
fn sim_bench_over_several_seeds_sums_the_single_runs() {
    let run = |seeds: &[&str]| {
        sim_bench_json(&[&["--families", "blocks,toys", "--poses", "2"], seeds].concat())
    };
    let both = run(&["--seeds", "3-4"]);
    assert_eq!(both["seeds"], serde_json::json!([3, 4]));
    let singles = [run(&["--seed", "3"]), run(&["--seed", "4"])];
    for (k, family) in ["blocks", "toys"].iter().enumerate() {
        let sum = &both["sum"][k];
        assert_eq!(sum["family"], *family);
        for field in [
            "episodes",
            "held_2",
            "baseline_held",
            "oracle_held",
            "lost_to_baseline",
        ] {
            let single: u64 = singles.iter().map(|s| s[k][field].as_u64().unwrap()).sum();
            assert_eq!(sum[field].as_u64(), Some(single), "{family} {field}");
            assert_eq!(
                both["runs"][0][k][field], singles[0][k][field],
                "{family} {field}"
            );
        }
    }
    assert_eq!(both["sum"][0]["episodes"], 4);
    // Every answered grasp is counted under the kind of frame it came from:
    // the kinds sum to the answered and the held, over one seed and summed.
    let kinds = |row: &serde_json::Value| {
        let by = row["by_approach"].as_array().unwrap().clone();
        let answered: u64 = by.iter().map(|k| k[1].as_u64().unwrap()).sum();
        let held: u64 = by.iter().map(|k| k[2].as_u64().unwrap()).sum();
        (answered, held)
    };
    for row in singles
        .iter()
        .flat_map(|s| s.as_array().unwrap())
        .chain(both["sum"].as_array().unwrap())
    {
        assert_eq!(
            kinds(row),
            (
                row["grasped"].as_u64().unwrap(),
                row["held_2"].as_u64().unwrap()
            ),
            "{row}"
        );
    }
    let (ok, out, _) = graspd(&[
        "sim-bench",
        "--families",
        "blocks",
        "--poses",
        "1",
        "--seeds",
        "3,5",
    ]);
    assert!(ok);
    assert!(
        out.contains("| family | seed 3 | seed 5 | all seeds | graspd lost, baseline held | baseline lost, graspd held | sign test p |"),
        "{out}"
    );
    // Two blocks, each held by both: no discordant episode, p = 1.
    assert!(
        out.contains("| blocks | 1 / 1 | 1 / 1 | **2** / 2 | 0 | 0 | 1.00 |"),
        "{out}"
    );
    for (bad, why) in [
        ("5-3", "runs backwards"),
        ("1-200", "more than 100 seeds"),
        ("2,1-3", "seed 2 is listed twice"),
        ("x", "is not a seed"),
    ] {
        let (ok, _, err) = graspd(&["sim-bench", "--families", "blocks", "--seeds", bad]);
        assert!(
            !ok && err.contains("--seeds") && err.contains(why),
            "{bad}: {err}"
        );
    }
    let (ok, _, err) = graspd(&["sim-bench", "--seeds", "1,2"]);
    assert!(
        !ok && err.contains("--seeds: applies with --families"),
        "{err}"
    );
}

/// `--judge-hand` executes with another hand than the one planned with:
/// pads two centimetres shorter than configured (their tips a centimetre
/// higher) miss flat objects that graspd planned for the configured pads,
/// while the oracle, told the real hand, still holds them. (A centimetre
/// shorter missed some until the table margin was measured from the table,
/// 2026-12-25.)
#[test]
fn sim_bench_judges_with_the_hand_it_is_given() {
    let dir = std::env::temp_dir().join(format!("graspd-hand-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run = |extra: &[&str]| {
        let base = ["--families", "flat", "--poses", "20", "--seed", "41"];
        let v = sim_bench_json(&[&base[..], extra].concat());
        let row = &v[0];
        let n = |f: &str| row[f].as_u64().unwrap();
        (n("held_2"), n("oracle_held"), n("episodes"))
    };
    let short = dir.join("short.toml");
    std::fs::write(&short, "[gripper]\nfinger_depth_m = 0.02\n").unwrap();
    let (held, oracle, episodes) = run(&[]);
    let (held_short, oracle_short, _) = run(&["--judge-hand", short.to_str().unwrap()]);
    assert_eq!((oracle, oracle_short), (episodes, episodes));
    assert!(
        held_short < held,
        "shorter pads held {held_short}, the configured hand {held}"
    );
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[gripper]\nfinger_depth_m = -0.03\n").unwrap();
    let (ok, _, err) = graspd(&[
        "sim-bench",
        "--families",
        "flat",
        "--judge-hand",
        bad.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("--judge-hand") && err.contains("gripper.finger_depth_m"),
        "{err}"
    );
    let (ok, _, err) = graspd(&["sim-bench", "--judge-hand", short.to_str().unwrap()]);
    assert!(
        !ok && err.contains("--judge-hand: applies with --families"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `--judge-physics` judges under another model of the lift: a grip of a
/// few newtons a pad holds fewer lying YCB objects (hundreds of grams) at
/// μ = 0.5 than the default 40 N, for graspd and the oracle, while graspd
/// plans the same grasps; the friction sweep in `--json` agrees with the
/// table's columns at μ = 0.5; out-of-range values are refused by name.
#[test]
fn sim_bench_judges_under_the_physics_it_is_given() {
    let run = |extra: &[&str]| {
        let base = ["--families", "ycb_lying", "--poses", "6", "--seed", "3"];
        sim_bench_json(&[&base[..], extra].concat())[0].clone()
    };
    let n = |row: &serde_json::Value, f: &str| row[f].as_u64().unwrap();
    let default = run(&[]);
    let weak = run(&["--judge-physics", "3,2"]);
    assert_eq!(n(&weak, "grasped"), n(&default, "grasped"), "{weak}");
    assert!(
        n(&weak, "held_2") < n(&default, "held_2"),
        "{weak} vs {default}"
    );
    assert!(n(&weak, "oracle_held") <= n(&default, "oracle_held"));
    for row in [&default, &weak] {
        let half = row["held_at_mu"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e[0].as_f64() == Some(0.5))
            .unwrap()
            .clone();
        assert_eq!(
            (half[1].as_u64().unwrap(), half[2].as_u64().unwrap()),
            (n(row, "held_2"), n(row, "baseline_held")),
            "{row}"
        );
    }
    for (bad, why) in [
        ("0,2", "GRIP_N must be in 1..=1000"),
        ("40,11", "COMPLIANCE_MM in 0..=10"),
        ("40", "is not GRIP_N,COMPLIANCE_MM"),
        ("40,x", "is not GRIP_N,COMPLIANCE_MM"),
    ] {
        let (ok, _, err) = graspd(&["sim-bench", "--families", "flat", "--judge-physics", bad]);
        assert!(
            !ok && err.contains("--judge-physics") && err.contains(why),
            "{bad}: {err}"
        );
    }
    let (ok, _, err) = graspd(&["sim-bench", "--judge-physics", "20,2"]);
    assert!(
        !ok && err.contains("--judge-physics: applies with --families"),
        "{err}"
    );
}

/// `--dynamics` plays graspd's and the baseline's grasps out in the
/// rigid-body check: small blocks are lifted by both, as the judge says,
/// and the counts are left out of the JSON when the check was not asked for.
#[test]
fn sim_bench_plays_the_grasps_out_with_dynamics_when_asked() {
    let base = ["--families", "blocks", "--poses", "4", "--seed", "5"];
    let plain = sim_bench_json(&base)[0].clone();
    assert!(plain["lifted"].is_null(), "{plain}");
    let row = sim_bench_json(&[&base[..], &["--dynamics"]].concat())[0].clone();
    let l = &row["lifted"];
    let n = |f: &str| l[f].as_u64().unwrap();
    assert_eq!(
        (n("graspd"), n("baseline"), n("unstable")),
        (4, 4, 0),
        "{row}"
    );
    assert_eq!((n("played"), n("agree_with_judge")), (8, 8), "{row}");
    // graspd's four, by the kind of frame they came from: every one counted
    // once, the baseline's lifts beside them.
    let kinds = l["by_approach"].as_array().unwrap();
    let sum = |f: &str| kinds.iter().map(|k| k[f].as_u64().unwrap()).sum::<u64>();
    assert_eq!(kinds.len(), 5, "{row}");
    assert_eq!(kinds[0]["kind"], "from above", "{row}");
    assert_eq!(
        (sum("played"), sum("lifted"), sum("baseline_lifted")),
        (4, 4, 4),
        "{row}"
    );
    assert_eq!(row["held_2"].as_u64(), Some(4), "{row}");
    let (ok, _, err) = graspd(&["sim-bench", "--dynamics"]);
    assert!(
        !ok && err.contains("--dynamics: applies with --families"),
        "{err}"
    );
}

/// `--at-rest` lets generated pebbles fall onto a face before the camera
/// looks: in the rigid-body check none is then left out as not at rest,
/// where most of them are as generated.
#[test]
fn sim_bench_lets_objects_come_to_rest_when_asked() {
    let base = [
        "--families",
        "pebbles",
        "--poses",
        "6",
        "--seed",
        "5",
        "--dynamics",
    ];
    let unstable = |extra: &[&str]| {
        let row = sim_bench_json(&[&base[..], extra].concat())[0].clone();
        row["lifted"]["unstable"].as_u64().unwrap()
    };
    assert!(unstable(&[]) >= 3);
    assert_eq!(unstable(&["--at-rest"]), 0);
    let (ok, _, err) = graspd(&["sim-bench", "--at-rest"]);
    assert!(
        !ok && err.contains("--at-rest: applies with --families"),
        "{err}"
    );
}

/// `--room` sets the families' table in a room's corner; without
/// `--families` it is refused by name.
#[test]
fn sim_bench_sets_the_table_in_a_room_when_asked() {
    let rows = sim_bench_json(&[
        "--families",
        "blocks",
        "--poses",
        "3",
        "--seed",
        "119",
        "--room",
    ]);
    assert_eq!(rows[0]["episodes"].as_u64(), Some(3), "{rows:?}");
    assert!(rows[0]["held_2"].as_u64().unwrap() >= 2, "{rows:?}");
    let (ok, _, err) = graspd(&["sim-bench", "--room"]);
    assert!(
        !ok && err.contains("--room: applies with --families"),
        "{err}"
    );
}

/// Objects at rest are settled in rapier, whose V-HACD panics inside parry
/// on some meshes (seed 98's fifteenth lying YCB object): the bench goes on
/// with another voxelisation, and says nothing of it.
#[test]
fn sim_bench_settles_a_mesh_that_parry_cannot_decompose_at_first() {
    let (ok, out, err) = graspd(&[
        "sim-bench",
        "--families",
        "ycb_lying",
        "--poses",
        "15",
        "--seed",
        "98",
        "--at-rest",
        "--json",
    ]);
    assert!(ok, "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let rows: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(rows[0]["episodes"].as_u64(), Some(15), "{out}");
}

/// `--first-episode` replays the episodes from that one on, counting only
/// those; one at or past `--poses` is refused with both flags named.
#[test]
fn sim_bench_replays_from_a_later_episode_and_refuses_one_past_the_last() {
    let row = sim_bench_json(&[
        "--families",
        "blocks",
        "--poses",
        "3",
        "--seed",
        "5",
        "--first-episode",
        "2",
    ])[0]
        .clone();
    assert_eq!(row["episodes"].as_u64(), Some(1), "{row}");
    let (ok, _, err) = graspd(&[
        "sim-bench",
        "--families",
        "blocks",
        "--poses",
        "3",
        "--first-episode",
        "3",
    ]);
    assert!(
        !ok && err.contains("--first-episode 3") && err.contains("--poses (3)"),
        "{err}"
    );
    let (ok, _, err) = graspd(&["sim-bench", "--first-episode", "1"]);
    assert!(
        !ok && err.contains("--first-episode: applies with --families"),
        "{err}"
    );
}
