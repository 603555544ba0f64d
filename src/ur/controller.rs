//! A simulated UR controller on 127.0.0.1: RTDE on one port, the secondary
//! interface on another, and six joints that move when a program arrives.
//!
//! It is what the reference client talks to when there is no robot (the
//! demo, the tests): the client cannot tell it from a real controller at the
//! protocol level it uses. It answers RTDE protocol version 2 (refusing any
//! other), reports URControl 5.11.0, knows the outputs `timestamp`,
//! `actual_q`, `actual_qd`, `runtime_state` (anything else is `NOT_FOUND`),
//! and streams data packages at the requested frequency after a start. A
//! program on the secondary port is run by moving through its `movej` /
//! `movel` joint targets in joint space, every joint arriving together, at
//! [`SimController::speed`] (fast-forward: no dynamics, no Cartesian path).

use std::io::Read;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::rtde::{self, frame, kind, read_package};
use super::script;

/// What the controller's joints are doing.
#[derive(Debug, Clone)]
pub struct ArmState {
    pub q: [f64; 6],
    pub qd: [f64; 6],
    /// RTDE runtime_state: 2 stopped, 3 playing.
    pub runtime_state: u32,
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

/// The simulated controller; stops its threads when dropped.
pub struct SimController {
    pub rtde_addr: SocketAddr,
    pub secondary_addr: SocketAddr,
    state: Arc<Mutex<ArmState>>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl SimController {
    /// Joint speed of the fast-forwarded moves [rad/s].
    pub const fn speed() -> f64 {
        12.0
    }

    /// Starts with the arm at `q0`, on two free ports of 127.0.0.1.
    pub fn start(q0: [f64; 6]) -> std::io::Result<Self> {
        let state = Arc::new(Mutex::new(ArmState {
            q: q0,
            qd: [0.0; 6],
            runtime_state: 2,
            programs: Vec::new(),
            other_lines: Vec::new(),
            errors: Vec::new(),
            stop_next_move_at: None,
            ignore_programs: false,
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let rtde_l = TcpListener::bind("127.0.0.1:0")?;
        let sec_l = TcpListener::bind("127.0.0.1:0")?;
        let (rtde_addr, secondary_addr) = (rtde_l.local_addr()?, sec_l.local_addr()?);
        let born = Instant::now();
        let threads = vec![
            accept_loop(rtde_l, &stop, &state, move |s, st, stop| {
                rtde_session(s, st, stop, born)
            })?,
            accept_loop(sec_l, &stop, &state, secondary_session)?,
        ];
        Ok(Self {
            rtde_addr,
            secondary_addr,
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

fn known_output(name: &str) -> Option<&'static str> {
    Some(match name {
        "timestamp" => "DOUBLE",
        "actual_q" | "actual_qd" => "VECTOR6D",
        "runtime_state" => "UINT32",
        _ => return None,
    })
}

fn rtde_session(mut s: TcpStream, state: Shared, stop: Arc<AtomicBool>, born: Instant) {
    use std::io::Write;
    let mut recipe: Option<(u8, Vec<String>)> = None;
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
                let Some((id, names)) = &recipe else { return };
                let a = state.lock().unwrap().clone();
                let mut p = vec![*id];
                for n in names {
                    match n.as_str() {
                        "timestamp" => {
                            p.extend_from_slice(&born.elapsed().as_secs_f64().to_be_bytes())
                        }
                        "actual_q" => a.q.iter().for_each(|v| p.extend(v.to_be_bytes())),
                        "actual_qd" => a.qd.iter().for_each(|v| p.extend(v.to_be_bytes())),
                        _ => p.extend_from_slice(&a.runtime_state.to_be_bytes()),
                    }
                }
                let _ = s.set_nonblocking(false);
                if s.write_all(&frame(kind::DATA_PACKAGE, &p)).is_err() {
                    return;
                }
                next_send += period.unwrap_or(Duration::from_millis(8));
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
                let names: Vec<String> = String::from_utf8_lossy(&payload[8..])
                    .split(',')
                    .map(String::from)
                    .collect();
                let types: Vec<&str> = names
                    .iter()
                    .map(|n| known_output(n).unwrap_or("NOT_FOUND"))
                    .collect();
                let ok = hz > 0.0 && hz <= 500.0 && !types.contains(&"NOT_FOUND");
                let id = if ok { next_id } else { 0 };
                if ok {
                    recipe = Some((id, names));
                    period = Some(Duration::from_secs_f64(1.0 / hz));
                    next_id = next_id.wrapping_add(1).max(1);
                }
                let mut p = vec![id];
                p.extend_from_slice(types.join(",").as_bytes());
                frame(k, &p)
            }
            kind::START => {
                streaming = recipe.is_some();
                next_send = Instant::now();
                frame(k, &[streaming as u8])
            }
            kind::PAUSE => {
                streaming = false;
                frame(k, &[1])
            }
            _ => {
                let msg = format!("unsupported package type {}", k as char);
                let mut p = vec![msg.len() as u8];
                p.extend_from_slice(msg.as_bytes());
                p.push(3);
                p.extend_from_slice(b"sim");
                p.push(2);
                frame(kind::TEXT_MESSAGE, &p)
            }
        };
        if s.write_all(&reply).is_err() {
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
                a.runtime_state = 3;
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
    state.lock().unwrap().runtime_state = 2;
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
        assert_eq!(s.runtime_state, 2);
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
                moving |= s.runtime_state == 3;
                s.runtime_state == 2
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
}
