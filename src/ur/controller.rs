//! A simulated UR controller: RTDE, the secondary interface and the
//! dashboard server, and six joints that move when a program arrives.
//!
//! It is what the reference client talks to when there is no robot (the
//! demo, the tests), and what `graspd ur-sim` serves on the real ports for
//! other tools (SDU's `ur_rtde`, robot code) to be tried against. It answers
//! RTDE protocol version 2 (refusing any other) and reports URControl
//! 5.11.0. Its outputs are in [`output_type`]: the joints (actual and
//! target: the same here), the TCP pose by the UR5's forward kinematics,
//! the robot, safety and program modes of a powered arm in remote control,
//! and the registers; anything else is `NOT_FOUND`. Input recipes and their
//! data packages set the input registers (readable as outputs). A program on
//! the secondary port is run by moving through its `movej` / `movel` joint
//! targets in joint space, every joint arriving together, at
//! [`SimController::speed`] (fast-forward: no dynamics, no Cartesian path);
//! no other URScript runs, so `ur_rtde`'s control interface, which uploads a
//! script of its own and talks through registers, cannot be served.

use std::io::Read;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::rtde::{self, frame, kind, read_package, runtime_state};
use super::script;
use crate::robot::RobotProfile;

/// What the controller's joints are doing.
#[derive(Debug, Clone)]
pub struct ArmState {
    pub q: [f64; 6],
    pub qd: [f64; 6],
    /// RTDE runtime_state ([`runtime_state`]): stopped or playing.
    pub runtime_state: u32,
    /// `input_int_register_0..47` as the last input data packages set them.
    pub input_int: [i32; 48],
    /// `input_double_register_0..47`.
    pub input_double: [f64; 48],
    /// `input_bit_registers0_to_31` and `32_to_63`, bit k = register k.
    pub input_bits: u64,
    /// Every program received, in order.
    pub programs: Vec<String>,
    /// Statements the controller did not move for (gripper lines, sleeps).
    pub other_lines: Vec<String>,
    /// A program it could not run, and why.
    pub errors: Vec<String>,
    /// Fault injection for tests: the next move stops (as a protective stop
    /// would) this far along, 0–1, and the rest of the program is dropped.
    pub stop_next_move_at: Option<f64>,
    /// Fault injection for tests: drop every program unrun, as a controller
    /// in local mode (or powered off) does.
    pub ignore_programs: bool,
}

/// Where [`SimController::start_on`] listens: one host, three ports.
#[derive(Debug, Clone, Copy)]
pub struct Ports {
    pub host: IpAddr,
    /// RTDE (a real controller: 30004).
    pub rtde: u16,
    /// Secondary interface (30002).
    pub secondary: u16,
    /// Dashboard server (29999).
    pub dashboard: u16,
}

impl Ports {
    /// Free ports on 127.0.0.1.
    pub fn ephemeral() -> Self {
        Self {
            host: IpAddr::V4(Ipv4Addr::LOCALHOST),
            rtde: 0,
            secondary: 0,
            dashboard: 0,
        }
    }

    /// A real controller's ports on `host`.
    pub fn real(host: IpAddr) -> Self {
        Self {
            host,
            rtde: rtde::PORT,
            secondary: script::SECONDARY_PORT,
            dashboard: DASHBOARD_PORT,
        }
    }
}

/// The dashboard server's port on a real controller.
pub const DASHBOARD_PORT: u16 = 29999;

/// The simulated controller; stops its threads when dropped.
pub struct SimController {
    pub rtde_addr: SocketAddr,
    pub secondary_addr: SocketAddr,
    pub dashboard_addr: SocketAddr,
    state: Arc<Mutex<ArmState>>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl SimController {
    /// Joint speed of the fast-forwarded moves [rad/s].
    pub const fn speed() -> f64 {
        12.0
    }

    /// Starts with the arm at `q0`, on free ports of 127.0.0.1.
    pub fn start(q0: [f64; 6]) -> std::io::Result<Self> {
        Self::start_on(q0, Ports::ephemeral(), false)
    }

    /// Starts with the arm at `q0` on `ports` (0: any free one); with
    /// `trace`, every RTDE package in and out is printed to stderr.
    pub fn start_on(q0: [f64; 6], ports: Ports, trace: bool) -> std::io::Result<Self> {
        let state = Arc::new(Mutex::new(ArmState {
            q: q0,
            qd: [0.0; 6],
            runtime_state: runtime_state::STOPPED,
            input_int: [0; 48],
            input_double: [0.0; 48],
            input_bits: 0,
            programs: Vec::new(),
            other_lines: Vec::new(),
            errors: Vec::new(),
            stop_next_move_at: None,
            ignore_programs: false,
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let bind = |port: u16| {
            TcpListener::bind((ports.host, port)).map_err(|e| {
                std::io::Error::new(e.kind(), format!("binding {}:{port}: {e}", ports.host))
            })
        };
        let (rtde_l, sec_l, dash_l) = (
            bind(ports.rtde)?,
            bind(ports.secondary)?,
            bind(ports.dashboard)?,
        );
        let (rtde_addr, secondary_addr, dashboard_addr) = (
            rtde_l.local_addr()?,
            sec_l.local_addr()?,
            dash_l.local_addr()?,
        );
        let born = Instant::now();
        let ur5 = Arc::new(RobotProfile::builtin_ur5());
        let threads = vec![
            accept_loop(rtde_l, &stop, &state, move |s, st, stop| {
                rtde_session(s, st, stop, born, &ur5, trace)
            })?,
            accept_loop(sec_l, &stop, &state, secondary_session)?,
            accept_loop(dash_l, &stop, &state, dashboard_session)?,
        ];
        Ok(Self {
            rtde_addr,
            secondary_addr,
            dashboard_addr,
            state,
            stop,
            threads,
        })
    }

    /// A snapshot of the arm (the simulator's ground truth).
    pub fn state(&self) -> ArmState {
        self.state.lock().unwrap().clone()
    }

    /// Drops every program from now on (a controller in local mode).
    pub fn ignore_programs(&self) {
        self.state.lock().unwrap().ignore_programs = true;
    }

    /// Makes the next move stop `fraction` of the way (a protective stop).
    pub fn stop_next_move_at(&self, fraction: f64) {
        self.state.lock().unwrap().stop_next_move_at = Some(fraction.clamp(0.0, 1.0));
    }
}

impl Drop for SimController {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

type Shared = Arc<Mutex<ArmState>>;

/// Accepts connections (polling, so that a stop is seen within 5 ms) and
/// serves each on its own thread.
fn accept_loop(
    listener: TcpListener,
    stop: &Arc<AtomicBool>,
    state: &Shared,
    serve: impl Fn(TcpStream, Shared, Arc<AtomicBool>) + Send + Clone + 'static,
) -> std::io::Result<JoinHandle<()>> {
    listener.set_nonblocking(true)?;
    let (stop, state) = (Arc::clone(stop), Arc::clone(state));
    Ok(std::thread::spawn(move || {
        let mut sessions = Vec::new();
        while !stop.load(Ordering::SeqCst) {
            match listener.accept() {
                Ok((s, _)) => {
                    sessions.retain(|h: &JoinHandle<()>| !h.is_finished());
                    let _ = s.set_nonblocking(false);
                    let _ = s.set_nodelay(true);
                    let (serve, state, stop) =
                        (serve.clone(), Arc::clone(&state), Arc::clone(&stop));
                    sessions.push(std::thread::spawn(move || serve(s, state, stop)));
                }
                Err(_) => std::thread::sleep(Duration::from_millis(5)),
            }
        }
        for s in sessions {
            let _ = s.join();
        }
    }))
}

/// The RTDE type of output `name`, `None` where it is not simulated (the
/// answer is then `NOT_FOUND`). The names and types are UR's.
pub fn output_type(name: &str) -> Option<&'static str> {
    if let Some(t) = register_type(name) {
        return Some(t);
    }
    Some(match name {
        "timestamp"
        | "speed_scaling"
        | "target_speed_fraction"
        | "actual_execution_time"
        | "actual_momentum"
        | "actual_main_voltage"
        | "actual_robot_voltage"
        | "actual_robot_current"
        | "standard_analog_input0"
        | "standard_analog_input1"
        | "standard_analog_output0"
        | "standard_analog_output1"
        | "payload" => "DOUBLE",
        "actual_q"
        | "actual_qd"
        | "target_q"
        | "target_qd"
        | "target_qdd"
        | "actual_current"
        | "target_current"
        | "target_moment"
        | "joint_control_output"
        | "joint_temperatures"
        | "actual_joint_voltage"
        | "actual_TCP_pose"
        | "target_TCP_pose"
        | "actual_TCP_speed"
        | "target_TCP_speed"
        | "actual_TCP_force"
        | "ft_raw_wrench"
        | "payload_inertia" => "VECTOR6D",
        "actual_tool_accelerometer" | "payload_cog" => "VECTOR3D",
        "joint_mode" => "VECTOR6INT32",
        "robot_mode" | "safety_mode" | "safety_status" => "INT32",
        "runtime_state" | "robot_status_bits" | "safety_status_bits" => "UINT32",
        "actual_digital_input_bits" | "actual_digital_output_bits" => "UINT64",
        _ => return None,
    })
}

/// Registers (`input_…` and `output_…`): int and double registers 0–47,
/// the bit-register words, single bit registers 64–127.
fn register_type(name: &str) -> Option<&'static str> {
    let rest = name
        .strip_prefix("output_")
        .or_else(|| name.strip_prefix("input_"))?;
    let index = |s: &str, range: std::ops::Range<u32>| {
        s.parse::<u32>()
            .ok()
            .filter(|n| range.contains(n))
            .is_some()
    };
    if let Some(n) = rest.strip_prefix("int_register_") {
        return index(n, 0..48).then_some("INT32");
    }
    if let Some(n) = rest.strip_prefix("double_register_") {
        return index(n, 0..48).then_some("DOUBLE");
    }
    if let Some(n) = rest.strip_prefix("bit_register_") {
        return index(n, 64..128).then_some("BOOL");
    }
    matches!(rest, "bit_registers0_to_31" | "bit_registers32_to_63").then_some("UINT32")
}

/// The RTDE type of input `name`: the input registers and the few
/// controller inputs `ur_rtde`'s interfaces set up; `None` otherwise.
pub fn input_type(name: &str) -> Option<&'static str> {
    if name.starts_with("input_") {
        return register_type(name);
    }
    Some(match name {
        "speed_slider_mask" => "UINT32",
        "speed_slider_fraction" | "standard_analog_output_0" | "standard_analog_output_1" => {
            "DOUBLE"
        }
        "standard_digital_output_mask"
        | "standard_digital_output"
        | "configurable_digital_output_mask"
        | "configurable_digital_output"
        | "tool_digital_output_mask"
        | "tool_digital_output"
        | "standard_analog_output_mask"
        | "standard_analog_output_type" => "UINT8",
        _ => return None,
    })
}

/// UR's robot_mode RUNNING, safety_mode NORMAL, joint_mode RUNNING.
const ROBOT_MODE_RUNNING: i32 = 7;
const SAFETY_MODE_NORMAL: i32 = 1;
const JOINT_MODE_RUNNING: i32 = 253;

/// Appends output `name`'s value (of [`output_type`]) for arm state `a`.
fn put_output(p: &mut Vec<u8>, name: &str, a: &ArmState, t: f64, ur5: &RobotProfile) {
    let f64s = |p: &mut Vec<u8>, v: &[f64]| v.iter().for_each(|x| p.extend(x.to_be_bytes()));
    let tcp = || {
        let pose = ur5
            .chain
            .as_ref()
            .map_or_else(nalgebra::Isometry3::identity, |c| c.forward(&a.q));
        let r = pose.rotation.scaled_axis();
        let v = pose.translation.vector;
        [v.x, v.y, v.z, r.x, r.y, r.z]
    };
    let register = |prefix: &str| {
        name.strip_prefix(prefix)
            .and_then(|n| n.parse::<usize>().ok())
    };
    match name {
        "timestamp" => f64s(p, &[t]),
        "speed_scaling" | "target_speed_fraction" => f64s(p, &[1.0]),
        "actual_main_voltage" | "actual_robot_voltage" => f64s(p, &[48.0]),
        "actual_q" | "target_q" => f64s(p, &a.q),
        "actual_qd" | "target_qd" => f64s(p, &a.qd),
        "actual_TCP_pose" | "target_TCP_pose" => f64s(p, &tcp()),
        "joint_mode" => (0..6).for_each(|_| p.extend(JOINT_MODE_RUNNING.to_be_bytes())),
        "robot_mode" => p.extend(ROBOT_MODE_RUNNING.to_be_bytes()),
        "safety_mode" | "safety_status" => p.extend(SAFETY_MODE_NORMAL.to_be_bytes()),
        "runtime_state" => p.extend(a.runtime_state.to_be_bytes()),
        // Bits: power on, program running, teach button, power button.
        "robot_status_bits" => {
            let running = (a.runtime_state == runtime_state::PLAYING) as u32;
            p.extend((1 | running << 1).to_be_bytes())
        }
        // Bit 0: normal mode.
        "safety_status_bits" => p.extend(1u32.to_be_bytes()),
        "input_bit_registers0_to_31" => p.extend((a.input_bits as u32).to_be_bytes()),
        "input_bit_registers32_to_63" => p.extend(((a.input_bits >> 32) as u32).to_be_bytes()),
        _ => {
            if let Some(k) = register("input_int_register_") {
                p.extend(a.input_int[k].to_be_bytes());
            } else if let Some(k) = register("input_double_register_") {
                f64s(p, &[a.input_double[k]]);
            } else {
                // Everything else reads as zero of its type: currents,
                // forces, I/O, the output registers (no program sets them).
                let zeros = output_type(name).map_or(4, type_size);
                p.extend(std::iter::repeat_n(0u8, zeros));
            }
        }
    }
}

/// Size in bytes of one value of RTDE type `t`.
fn type_size(t: &str) -> usize {
    match t {
        "BOOL" | "UINT8" => 1,
        "INT32" | "UINT32" => 4,
        "DOUBLE" | "UINT64" | "INT64" => 8,
        "VECTOR3D" | "VECTOR6INT32" | "VECTOR6UINT32" => 24,
        _ => 48,
    }
}

/// Applies an input data package of `recipe` to the arm's registers; false
/// when its length does not match the recipe.
fn apply_inputs(a: &mut ArmState, recipe: &[(String, &'static str)], mut v: &[u8]) -> bool {
    let need: usize = recipe.iter().map(|(_, t)| type_size(t)).sum();
    if v.len() != need {
        return false;
    }
    for (name, t) in recipe {
        let (value, rest) = v.split_at(type_size(t));
        v = rest;
        let index = |prefix: &str| {
            name.strip_prefix(prefix)
                .and_then(|n| n.parse::<usize>().ok())
        };
        if let Some(k) = index("input_int_register_") {
            a.input_int[k] = i32::from_be_bytes(value.try_into().unwrap());
        } else if let Some(k) = index("input_double_register_") {
            a.input_double[k] = f64::from_be_bytes(value.try_into().unwrap());
        } else if let Some(k) = index("input_bit_register_") {
            a.input_bits = (a.input_bits & !(1 << k)) | ((value[0] != 0) as u64) << k;
        } else if name == "input_bit_registers0_to_31" {
            let w = u32::from_be_bytes(value.try_into().unwrap()) as u64;
            a.input_bits = (a.input_bits & !0xFFFF_FFFF) | w;
        } else if name == "input_bit_registers32_to_63" {
            let w = u32::from_be_bytes(value.try_into().unwrap()) as u64;
            a.input_bits = (a.input_bits & 0xFFFF_FFFF) | w << 32;
        }
    }
    true
}

/// Recipe variable names: joined by commas, a trailing comma allowed (as
/// `ur_rtde` sends them), blanks around a name ignored.
fn recipe_names(bytes: &[u8]) -> Vec<String> {
    String::from_utf8_lossy(bytes)
        .split(',')
        .map(str::trim)
        .filter(|n| !n.is_empty())
        .map(String::from)
        .collect()
}

fn text_message(msg: &str) -> Vec<u8> {
    let msg = &msg.as_bytes()[..msg.len().min(255)];
    let mut p = vec![msg.len() as u8];
    p.extend_from_slice(msg);
    p.push(3);
    p.extend_from_slice(b"sim");
    p.push(2);
    frame(kind::TEXT_MESSAGE, &p)
}

fn trace_package(trace: bool, dir: &str, k: u8, payload: &[u8]) {
    if trace {
        let shown = &payload[..payload.len().min(48)];
        eprintln!(
            "rtde {dir} `{}` {} bytes: {}{}",
            k as char,
            payload.len() + 3,
            String::from_utf8_lossy(shown).escape_debug(),
            if payload.len() > shown.len() {
                "…"
            } else {
                ""
            }
        );
    }
}

fn rtde_session(
    mut s: TcpStream,
    state: Shared,
    stop: Arc<AtomicBool>,
    born: Instant,
    ur5: &RobotProfile,
    trace: bool,
) {
    use std::io::Write;
    // Output and input recipes; ids count from 1 over both (0 is a refused
    // recipe), as a real controller numbers them.
    let mut outputs: Option<(u8, Vec<String>)> = None;
    let mut inputs: Vec<(u8, Vec<(String, &'static str)>)> = Vec::new();
    let mut next_id = 1u8;
    let mut period: Option<Duration> = None;
    let mut streaming = false;
    let mut next_send = Instant::now();
    // Idle, a blocking peek wakes as soon as a request arrives (its timeout
    // only bounds how long a stop goes unseen). Streaming, socket timeouts are
    // too coarse (kernel ticks, up to 10 ms) to pace packages, so the wait is a
    // non-blocking peek and a short sleep.
    let _ = s.set_read_timeout(Some(Duration::from_millis(20)));
    while !stop.load(Ordering::SeqCst) {
        if s.set_nonblocking(streaming).is_err() {
            return;
        }
        let mut first = [0u8; 1];
        match s.peek(&mut first) {
            Ok(0) => return,
            Ok(_) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                if !streaming {
                    continue;
                }
                let now = Instant::now();
                if now < next_send {
                    std::thread::sleep((next_send - now).min(Duration::from_micros(200)));
                    continue;
                }
                let Some((id, names)) = &outputs else { return };
                let a = state.lock().unwrap().clone();
                let t = born.elapsed().as_secs_f64();
                let mut p = vec![*id];
                for n in names {
                    put_output(&mut p, n, &a, t, ur5);
                }
                let _ = s.set_nonblocking(false);
                if s.write_all(&frame(kind::DATA_PACKAGE, &p)).is_err() {
                    return;
                }
                next_send += period.unwrap_or(Duration::from_millis(8));
                // A client that fell behind gets the current state, not a burst.
                next_send = next_send.max(Instant::now() - Duration::from_millis(50));
                continue;
            }
            Err(_) => return,
        }
        let _ = s.set_nonblocking(false);
        // A whole package is there or on its way: read it with a real timeout.
        let _ = s.set_read_timeout(Some(Duration::from_secs(5)));
        let read = read_package(&mut s);
        let _ = s.set_read_timeout(Some(Duration::from_millis(20)));
        let Ok((k, payload)) = read else {
            return;
        };
        trace_package(trace, "in ", k, &payload);
        let reply = match k {
            kind::REQUEST_PROTOCOL_VERSION => {
                let v = payload
                    .get(..2)
                    .map(|b| u16::from_be_bytes([b[0], b[1]]))
                    .unwrap_or(0);
                frame(k, &[(v == rtde::PROTOCOL_VERSION) as u8])
            }
            kind::GET_URCONTROL_VERSION => {
                let mut p = Vec::new();
                for v in [5u32, 11, 0, 0] {
                    p.extend_from_slice(&v.to_be_bytes());
                }
                frame(k, &p)
            }
            kind::SETUP_OUTPUTS if payload.len() >= 8 => {
                let hz = f64::from_be_bytes(payload[..8].try_into().unwrap());
                let names = recipe_names(&payload[8..]);
                let types: Vec<&str> = names
                    .iter()
                    .map(|n| output_type(n).unwrap_or("NOT_FOUND"))
                    .collect();
                let ok =
                    hz > 0.0 && hz <= 500.0 && !names.is_empty() && !types.contains(&"NOT_FOUND");
                let id = if ok { next_id } else { 0 };
                if ok {
                    outputs = Some((id, names));
                    period = Some(Duration::from_secs_f64(1.0 / hz));
                    next_id = next_id.wrapping_add(1).max(1);
                }
                let mut p = vec![id];
                p.extend_from_slice(types.join(",").as_bytes());
                frame(k, &p)
            }
            kind::SETUP_INPUTS => {
                let names = recipe_names(&payload);
                let types: Vec<&'static str> = names
                    .iter()
                    .map(|n| input_type(n).unwrap_or("NOT_FOUND"))
                    .collect();
                let ok = !names.is_empty() && !types.contains(&"NOT_FOUND");
                let id = if ok { next_id } else { 0 };
                if ok {
                    inputs.push((id, names.into_iter().zip(types.iter().copied()).collect()));
                    next_id = next_id.wrapping_add(1).max(1);
                }
                let mut p = vec![id];
                p.extend_from_slice(types.join(",").as_bytes());
                frame(k, &p)
            }
            kind::DATA_PACKAGE => {
                // Inputs: applied, never answered — unless malformed.
                let recipe = payload
                    .first()
                    .and_then(|id| inputs.iter().find(|(i, _)| i == id));
                let applied = recipe.is_some_and(|(_, r)| {
                    apply_inputs(&mut state.lock().unwrap(), r, &payload[1..])
                });
                if applied {
                    continue;
                }
                text_message(&format!(
                    "data package for input recipe {} does not match a recipe",
                    payload.first().copied().unwrap_or(0)
                ))
            }
            kind::START => {
                let ok = outputs.is_some() || !inputs.is_empty();
                streaming = outputs.is_some();
                next_send = Instant::now();
                frame(k, &[ok as u8])
            }
            kind::PAUSE => {
                streaming = false;
                frame(k, &[1])
            }
            _ => text_message(&format!("unsupported package type {}", k as char)),
        };
        if reply.len() >= 3 {
            trace_package(trace, "out", reply[2], &reply[3..]);
        }
        if s.write_all(&reply).is_err() {
            return;
        }
    }
}

/// The dashboard server (29999): a greeting, then one line in, one line out
/// — the commands a client needs to see the arm powered and running.
fn dashboard_session(s: TcpStream, state: Shared, stop: Arc<AtomicBool>) {
    use std::io::{BufRead, BufReader, Write};
    let _ = s.set_read_timeout(Some(Duration::from_millis(50)));
    let Ok(mut out) = s.try_clone() else { return };
    if out
        .write_all(b"Connected: Universal Robots Dashboard Server\n")
        .is_err()
    {
        return;
    }
    let mut reader = BufReader::new(s).take(1 << 16);
    let mut line = String::new();
    while !stop.load(Ordering::SeqCst) {
        match reader.read_line(&mut line) {
            Ok(0) => return,
            Ok(_) if line.ends_with('\n') => {}
            Ok(_) => continue,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue
            }
            Err(_) => return,
        }
        reader.set_limit(1 << 16);
        let command = line.trim().to_string();
        line.clear();
        let playing = state.lock().unwrap().runtime_state == runtime_state::PLAYING;
        let lower = command.to_ascii_lowercase();
        let answer = match lower.as_str() {
            "robotmode" => "Robotmode: RUNNING".to_string(),
            "safetymode" => "Safetymode: NORMAL".to_string(),
            "safetystatus" => "Safetystatus: NORMAL".to_string(),
            "programstate" => {
                if playing {
                    "PLAYING <unnamed>".to_string()
                } else {
                    "STOPPED <unnamed>".to_string()
                }
            }
            "running" => format!("Program running: {playing}"),
            "is in remote control" => "true".to_string(),
            "get robot model" => "UR5".to_string(),
            "get serial number" => "20000000000".to_string(),
            "polyscopeversion" => "URSoftware 5.11.0.108249 (Jul 01 2021)".to_string(),
            "version" => "5.11.0.108249".to_string(),
            "power on" => "Powering on".to_string(),
            "brake release" => "Brake releasing".to_string(),
            "unlock protective stop" => "Protective stop releasing".to_string(),
            "close safety popup" => "closing safety popup".to_string(),
            "close popup" => "closing popup".to_string(),
            "is program saved" => "true <unnamed>".to_string(),
            "get loaded program" => "No program loaded".to_string(),
            "quit" => {
                let _ = out.write_all(b"Disconnected\n");
                return;
            }
            _ if lower.starts_with("load ") || lower == "play" => {
                format!("Failed to execute: {command}: the simulated controller runs programs sent to the secondary interface only")
            }
            _ => format!("could not understand: '{command}'"),
        };
        if out.write_all(format!("{answer}\n").as_bytes()).is_err() {
            return;
        }
    }
}

/// Reads one program (until `end` or the peer closes) and runs it.
fn secondary_session(mut s: TcpStream, state: Shared, stop: Arc<AtomicBool>) {
    let _ = s.set_read_timeout(Some(Duration::from_millis(20)));
    let mut text = Vec::new();
    let mut buf = [0u8; 4096];
    const MAX_PROGRAM: usize = 1 << 20;
    while !stop.load(Ordering::SeqCst) && text.len() < MAX_PROGRAM {
        match s.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => {
                text.extend_from_slice(&buf[..n]);
                if text.ends_with(b"\nend\n") {
                    break;
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => break,
        }
    }
    let program = String::from_utf8_lossy(&text).into_owned();
    if program.trim().is_empty() {
        return;
    }
    let parsed = script::parse_moves(&program);
    let targets = {
        let mut a = state.lock().unwrap();
        if a.ignore_programs {
            a.errors.push("program ignored".into());
            return;
        }
        a.programs.push(program);
        match parsed {
            Ok((moves, other)) => {
                a.other_lines.extend(other);
                a.runtime_state = runtime_state::PLAYING;
                moves
            }
            Err(e) => {
                a.errors.push(e);
                return;
            }
        }
    };
    for target in targets {
        let (from, stop_at) = {
            let mut a = state.lock().unwrap();
            (a.q, a.stop_next_move_at.take())
        };
        let span = from
            .iter()
            .zip(&target)
            .map(|(a, b)| (b - a).abs())
            .fold(0.0, f64::max);
        let duration = span / SimController::speed();
        let t0 = Instant::now();
        loop {
            let f = (t0.elapsed().as_secs_f64() / duration.max(1e-9)).min(stop_at.unwrap_or(1.0));
            {
                let mut a = state.lock().unwrap();
                for i in 0..6 {
                    a.q[i] = from[i] + f * (target[i] - from[i]);
                    a.qd[i] = if f < 1.0 {
                        (target[i] - from[i]) / duration
                    } else {
                        0.0
                    };
                }
            }
            if f >= stop_at.unwrap_or(1.0) || stop.load(Ordering::SeqCst) {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        if stop_at.is_some() {
            let mut a = state.lock().unwrap();
            a.qd = [0.0; 6];
            a.errors.push("protective stop".into());
            break;
        }
    }
    state.lock().unwrap().runtime_state = runtime_state::STOPPED;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rtde_client_reads_the_simulated_joints_and_sees_a_move() {
        let q0 = [0.1, -1.2, 1.3, -1.4, -1.5, 0.6];
        let c = SimController::start(q0).unwrap();
        let mut rtde = rtde::Client::connect(c.rtde_addr, 125.0, Duration::from_secs(5)).unwrap();
        assert_eq!(rtde.controller_version, [5, 11, 0, 0]);
        let s = rtde.read().unwrap();
        assert_eq!(s.actual_q, q0);
        assert_eq!(s.runtime_state, runtime_state::STOPPED);
        let target = [0.3, -1.0, 1.0, -1.2, -1.5, 0.0];
        let p = script::program(
            "t",
            &[script::Step::MoveJ(target)],
            &script::Limits::default(),
        );
        script::send(c.secondary_addr, &p, Duration::from_secs(5)).unwrap();
        let mut moving = false;
        let s = rtde
            .stream_until(|s| {
                moving |= s.runtime_state == runtime_state::PLAYING;
                s.runtime_state == runtime_state::STOPPED
                    && s.actual_q
                        .iter()
                        .zip(&target)
                        .all(|(a, b)| (a - b).abs() < 1e-9)
            })
            .unwrap();
        assert_eq!(s.actual_qd, [0.0; 6]);
        assert!(moving, "the move took some time");
        assert_eq!(c.state().programs, [p]);
    }

    /// One request, one answer, over a raw RTDE connection.
    fn ask(s: &mut TcpStream, k: u8, payload: &[u8]) -> (u8, Vec<u8>) {
        use std::io::Write;
        s.write_all(&frame(k, payload)).unwrap();
        read_package(s).unwrap()
    }

    fn setup_outputs(s: &mut TcpStream, names: &str) -> (u8, String) {
        let mut p = 125.0f64.to_be_bytes().to_vec();
        p.extend_from_slice(names.as_bytes());
        let (k, a) = ask(s, kind::SETUP_OUTPUTS, &p);
        assert_eq!(k, kind::SETUP_OUTPUTS);
        (a[0], String::from_utf8(a[1..].to_vec()).unwrap())
    }

    /// What `ur_rtde` needs: a trailing comma is no variable (the answer
    /// lists one type per name: one more made it index past its names and
    /// crash), recipe ids count from 1, an unknown name is `NOT_FOUND` with
    /// id 0, and an input recipe's data package sets registers that read
    /// back as outputs, unanswered.
    #[test]
    fn recipes_as_ur_rtde_sends_them() {
        let c = SimController::start([0.0; 6]).unwrap();
        let mut s = TcpStream::connect(c.rtde_addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        assert_eq!(
            setup_outputs(&mut s, "timestamp,actual_q,"),
            (1, "DOUBLE,VECTOR6D".into())
        );
        assert_eq!(
            setup_outputs(&mut s, "timestamp,warp_drive"),
            (0, "DOUBLE,NOT_FOUND".into())
        );
        let (id, types) = {
            let (k, a) = ask(
                &mut s,
                kind::SETUP_INPUTS,
                b"input_int_register_24,input_double_register_3,",
            );
            assert_eq!(k, kind::SETUP_INPUTS);
            (a[0], String::from_utf8(a[1..].to_vec()).unwrap())
        };
        assert_eq!((id, types.as_str()), (2, "INT32,DOUBLE"));
        assert_eq!(
            setup_outputs(
                &mut s,
                "input_int_register_24,input_double_register_3,robot_mode"
            ),
            (3, "INT32,DOUBLE,INT32".into())
        );
        let mut p = vec![id];
        p.extend((-7i32).to_be_bytes());
        p.extend(2.5f64.to_be_bytes());
        use std::io::Write;
        s.write_all(&frame(kind::DATA_PACKAGE, &p)).unwrap();
        assert_eq!(ask(&mut s, kind::START, &[]), (kind::START, vec![1]));
        let (k, d) = read_package(&mut s).unwrap();
        assert_eq!((k, d[0]), (kind::DATA_PACKAGE, 3));
        assert_eq!(i32::from_be_bytes(d[1..5].try_into().unwrap()), -7);
        assert_eq!(f64::from_be_bytes(d[5..13].try_into().unwrap()), 2.5);
        assert_eq!(
            i32::from_be_bytes(d[13..17].try_into().unwrap()),
            ROBOT_MODE_RUNNING
        );
        assert_eq!(c.state().input_int[24], -7);
    }

    #[test]
    fn the_dashboard_says_the_arm_is_running() {
        use std::io::{BufRead, BufReader, Write};
        let c = SimController::start([0.0; 6]).unwrap();
        let s = TcpStream::connect(c.dashboard_addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let mut out = s.try_clone().unwrap();
        let mut lines = BufReader::new(s).lines();
        assert!(lines
            .next()
            .unwrap()
            .unwrap()
            .starts_with("Connected: Universal Robots Dashboard Server"));
        let mut say = |cmd: &str| {
            out.write_all(format!("{cmd}\n").as_bytes()).unwrap();
            lines.next().unwrap().unwrap()
        };
        assert_eq!(say("robotmode"), "Robotmode: RUNNING");
        assert_eq!(say("safetystatus"), "Safetystatus: NORMAL");
        assert_eq!(say("programState"), "STOPPED <unnamed>");
        assert_eq!(say("is in remote control"), "true");
        assert_eq!(say("warp 9"), "could not understand: 'warp 9'");
        assert_eq!(say("quit"), "Disconnected");
    }
}
