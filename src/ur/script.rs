//! URScript for the moves the reference client makes, and sending it to the
//! controller's secondary interface (TCP 30002), which runs a program sent
//! as plain text: `def name():`, indented statements, `end`, newline.
//!
//! Every target is a joint vector, for `movel` too (URScript's `movel(q)`
//! moves the tool in a straight line to where those joints put it): the
//! client has already solved IK with the robot's URDF, so the program does not
//! depend on the TCP or the base configured on the teach pendant.

use std::fmt::Write as _;
use std::io::Write as _;
use std::net::{TcpStream, ToSocketAddrs};
use std::time::Duration;

/// The controller's secondary-interface port.
pub const SECONDARY_PORT: u16 = 30002;

/// Speed and acceleration limits of the moves. The defaults are conservative
/// (a quarter of URScript's own defaults for `movej`, a fifth for `movel`);
/// [`Limits::validate`] refuses anything above the caps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// `movej` joint speed [rad/s].
    pub joint_speed: f64,
    /// `movej` joint acceleration [rad/s²].
    pub joint_accel: f64,
    /// `movel` tool speed [m/s].
    pub tool_speed: f64,
    /// `movel` tool acceleration [m/s²].
    pub tool_accel: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            joint_speed: 0.25,
            joint_accel: 0.5,
            tool_speed: 0.05,
            tool_accel: 0.25,
        }
    }
}

impl Limits {
    /// The most this client will send, whatever the flags say.
    pub const CAPS: Limits = Limits {
        joint_speed: 1.0,
        joint_accel: 1.4,
        tool_speed: 0.25,
        tool_accel: 1.2,
    };

    /// Each limit must be positive and at most its cap; the error names the flag.
    pub fn validate(&self) -> Result<(), String> {
        let caps = Self::CAPS;
        for (flag, v, cap, unit) in [
            ("--joint-speed", self.joint_speed, caps.joint_speed, "rad/s"),
            (
                "--joint-accel",
                self.joint_accel,
                caps.joint_accel,
                "rad/s²",
            ),
            ("--tool-speed", self.tool_speed, caps.tool_speed, "m/s"),
            ("--tool-accel", self.tool_accel, caps.tool_accel, "m/s²"),
        ] {
            if !(v > 0.0 && v <= cap) {
                return Err(format!("{flag} {v} {unit}: must be > 0 and ≤ {cap} {unit}"));
            }
        }
        Ok(())
    }
}

/// One statement of a program.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// Joint-space move to these joints [rad].
    MoveJ([f64; 6]),
    /// Straight-line tool move to where these joints [rad] put the tool.
    MoveL([f64; 6]),
    /// A line of URScript given by the user (the gripper's open or close).
    Raw(String),
    /// Wait [s].
    Sleep(f64),
}

fn joints(q: &[f64; 6]) -> String {
    let parts: Vec<String> = q.iter().map(|v| format!("{v:.6}")).collect();
    format!("[{}]", parts.join(", "))
}

/// The program text: `def name():`, one statement a line, `end`.
pub fn program(name: &str, steps: &[Step], limits: &Limits) -> String {
    let mut s = format!("def {name}():\n");
    for step in steps {
        let _ = match step {
            Step::MoveJ(q) => writeln!(
                s,
                "  movej({}, a={:.3}, v={:.3})",
                joints(q),
                limits.joint_accel,
                limits.joint_speed
            ),
            Step::MoveL(q) => writeln!(
                s,
                "  movel({}, a={:.3}, v={:.3})",
                joints(q),
                limits.tool_accel,
                limits.tool_speed
            ),
            Step::Raw(line) => writeln!(s, "  {}", line.trim()),
            Step::Sleep(t) => writeln!(s, "  sleep({t:.3})"),
        };
    }
    s.push_str("end\n");
    s
}

/// The joint targets of a program's moves, in order (what the simulated
/// controller executes). Lines it does not move for are returned apart.
pub fn parse_moves(program: &str) -> Result<(Vec<[f64; 6]>, Vec<String>), String> {
    let mut moves = Vec::new();
    let mut other = Vec::new();
    for line in program.lines().map(str::trim) {
        let Some(rest) = line
            .strip_prefix("movej(")
            .or_else(|| line.strip_prefix("movel("))
        else {
            if !line.is_empty() {
                other.push(line.to_string());
            }
            continue;
        };
        let inner = rest
            .strip_prefix('[')
            .and_then(|r| r.split_once(']'))
            .map(|(q, _)| q)
            .ok_or_else(|| format!("`{line}`: only joint targets `[q1, …, q6]` are understood"))?;
        let q: Vec<f64> = inner
            .split(',')
            .map(|v| v.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| format!("`{line}`: {e}"))?;
        let q: [f64; 6] = q
            .try_into()
            .map_err(|q: Vec<f64>| format!("`{line}`: {} joints, expected 6", q.len()))?;
        moves.push(q);
    }
    Ok((moves, other))
}

/// Sends a program to the secondary interface at `addr` and closes.
pub fn send(addr: impl ToSocketAddrs, program: &str, timeout: Duration) -> Result<(), String> {
    let addr = addr
        .to_socket_addrs()
        .map_err(|e| format!("secondary interface: {e}"))?
        .next()
        .ok_or("secondary interface: the address resolves to nothing")?;
    let mut s = TcpStream::connect_timeout(&addr, timeout)
        .map_err(|e| format!("secondary interface {addr}: {e}"))?;
    s.set_write_timeout(Some(timeout))
        .map_err(|e| e.to_string())?;
    s.write_all(program.as_bytes())
        .and_then(|_| s.flush())
        .map_err(|e| format!("secondary interface {addr}: sending the program: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn program_text_byte_for_byte() {
        let q = [0.0, -1.25, 1.5, -1.75, -1.0, 0.25];
        let p = program(
            "graspd_grasp",
            &[
                Step::MoveJ(q),
                Step::Raw("set_tool_digital_out(0, True)".into()),
                Step::Sleep(0.5),
                Step::MoveL(q),
            ],
            &Limits::default(),
        );
        assert_eq!(
            p,
            "def graspd_grasp():\n\
             \x20 movej([0.000000, -1.250000, 1.500000, -1.750000, -1.000000, 0.250000], a=0.500, v=0.250)\n\
             \x20 set_tool_digital_out(0, True)\n\
             \x20 sleep(0.500)\n\
             \x20 movel([0.000000, -1.250000, 1.500000, -1.750000, -1.000000, 0.250000], a=0.250, v=0.050)\n\
             end\n"
        );
        let (moves, other) = parse_moves(&p).unwrap();
        assert_eq!(moves, [q, q]);
        assert_eq!(other.len(), 4, "{other:?}");
    }

    #[test]
    fn limits_above_the_caps_are_refused_by_flag() {
        assert!(Limits::default().validate().is_ok());
        let fast = Limits {
            tool_speed: 0.5,
            ..Limits::default()
        };
        let e = fast.validate().unwrap_err();
        assert!(e.contains("--tool-speed") && e.contains("0.25"), "{e}");
        let nan = Limits {
            joint_speed: f64::NAN,
            ..Limits::default()
        };
        assert!(nan.validate().unwrap_err().contains("--joint-speed"));
    }

    #[test]
    fn poses_are_not_parsed_as_joints() {
        assert!(parse_moves("movel(p[0.1, 0.2, 0.3, 0, 0, 0], a=1, v=1)").is_err());
        assert!(parse_moves("movej([1, 2, 3], a=1, v=1)").is_err());
    }
}
