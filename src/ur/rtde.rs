//! RTDE, Universal Robots' Real-Time Data Exchange (TCP 30004), protocol
//! version 2 — the client side that reads the arm's joints, and the framing
//! the simulated controller ([`super::controller`]) answers with.
//!
//! Every package is `uint16 size` (big-endian, header included), `uint8 type`,
//! then the payload; all numbers are big-endian. The packages used here:
//!
//! | type | name | client → controller | controller → client |
//! |---|---|---|---|
//! | `V` 86 | request protocol version | `uint16` version | `uint8` accepted |
//! | `v` 118 | get URControl version | — | `uint32` major, minor, bugfix, build |
//! | `O` 79 | setup outputs | `double` frequency [Hz], names joined by `,` | `uint8` recipe id, types joined by `,` (`NOT_FOUND` for an unknown name) |
//! | `I` 73 | setup inputs | names joined by `,` | `uint8` recipe id, types joined by `,` |
//! | `S` 83 | start | — | `uint8` accepted |
//! | `P` 80 | pause | — | `uint8` accepted |
//! | `U` 85 | data package | `uint8` input recipe id, the values | `uint8` output recipe id, the values in recipe order |
//! | `M` 77 | text message | — | `uint8` length, message, `uint8` length, source, `uint8` warning level |

use std::io::{Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::Duration;

/// The protocol version this client speaks.
pub const PROTOCOL_VERSION: u16 = 2;
/// The controller's RTDE port.
pub const PORT: u16 = 30004;

/// `runtime_state`, the program's state, as UR's RTDE guide numbers it.
pub mod runtime_state {
    pub const STOPPING: u32 = 0;
    pub const STOPPED: u32 = 1;
    pub const PLAYING: u32 = 2;
    pub const PAUSING: u32 = 3;
    pub const PAUSED: u32 = 4;
    pub const RESUMING: u32 = 5;
}

/// Package types.
pub mod kind {
    pub const REQUEST_PROTOCOL_VERSION: u8 = b'V';
    pub const GET_URCONTROL_VERSION: u8 = b'v';
    pub const TEXT_MESSAGE: u8 = b'M';
    pub const DATA_PACKAGE: u8 = b'U';
    pub const SETUP_OUTPUTS: u8 = b'O';
    pub const SETUP_INPUTS: u8 = b'I';
    pub const START: u8 = b'S';
    pub const PAUSE: u8 = b'P';
}

/// What can go wrong talking RTDE; each names what it was doing.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RtdeError {
    #[error("rtde: {context}: {source}")]
    Io {
        context: &'static str,
        source: std::io::Error,
    },
    #[error("rtde: malformed {what}: {detail}")]
    Malformed { what: &'static str, detail: String },
    #[error("rtde: the controller refused {0}")]
    Refused(String),
    #[error("rtde: the controller does not know output variable `{0}`")]
    UnknownVariable(String),
    #[error("rtde: expected a `{expected}` package, got `{got}`")]
    Unexpected { expected: char, got: char },
}

fn io(context: &'static str) -> impl FnOnce(std::io::Error) -> RtdeError {
    move |source| RtdeError::Io { context, source }
}

fn malformed(what: &'static str, detail: impl Into<String>) -> RtdeError {
    RtdeError::Malformed {
        what,
        detail: detail.into(),
    }
}

/// One package on the wire: header and payload.
pub fn frame(kind: u8, payload: &[u8]) -> Vec<u8> {
    let size = 3 + payload.len();
    assert!(size <= u16::MAX as usize, "RTDE payloads fit a uint16 size");
    let mut out = Vec::with_capacity(size);
    out.extend_from_slice(&(size as u16).to_be_bytes());
    out.push(kind);
    out.extend_from_slice(payload);
    out
}

/// Reads one package: its type and payload. The size field bounds the read
/// (at most 64 KiB), so a peer cannot make us allocate more.
pub fn read_package(r: &mut impl Read) -> Result<(u8, Vec<u8>), RtdeError> {
    let mut head = [0u8; 3];
    r.read_exact(&mut head).map_err(io("reading a header"))?;
    let size = u16::from_be_bytes([head[0], head[1]]) as usize;
    if size < 3 {
        return Err(malformed("header", format!("size {size} < 3")));
    }
    let mut payload = vec![0u8; size - 3];
    r.read_exact(&mut payload)
        .map_err(io("reading a payload"))?;
    Ok((head[2], payload))
}

/// Client → controller packages.
pub fn request_protocol_version(version: u16) -> Vec<u8> {
    frame(kind::REQUEST_PROTOCOL_VERSION, &version.to_be_bytes())
}
pub fn get_urcontrol_version() -> Vec<u8> {
    frame(kind::GET_URCONTROL_VERSION, &[])
}
pub fn setup_outputs(frequency_hz: f64, names: &[&str]) -> Vec<u8> {
    let mut p = frequency_hz.to_be_bytes().to_vec();
    p.extend_from_slice(names.join(",").as_bytes());
    frame(kind::SETUP_OUTPUTS, &p)
}
pub fn start() -> Vec<u8> {
    frame(kind::START, &[])
}
pub fn pause() -> Vec<u8> {
    frame(kind::PAUSE, &[])
}

/// The types of RTDE values this client decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Type {
    Bool,
    Uint8,
    Uint32,
    Uint64,
    Int32,
    Double,
    Vector3d,
    Vector6d,
    Vector6Int32,
    Vector6Uint32,
}

impl Type {
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "BOOL" => Self::Bool,
            "UINT8" => Self::Uint8,
            "UINT32" => Self::Uint32,
            "UINT64" => Self::Uint64,
            "INT32" => Self::Int32,
            "DOUBLE" => Self::Double,
            "VECTOR3D" => Self::Vector3d,
            "VECTOR6D" => Self::Vector6d,
            "VECTOR6INT32" => Self::Vector6Int32,
            "VECTOR6UINT32" => Self::Vector6Uint32,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Bool => "BOOL",
            Self::Uint8 => "UINT8",
            Self::Uint32 => "UINT32",
            Self::Uint64 => "UINT64",
            Self::Int32 => "INT32",
            Self::Double => "DOUBLE",
            Self::Vector3d => "VECTOR3D",
            Self::Vector6d => "VECTOR6D",
            Self::Vector6Int32 => "VECTOR6INT32",
            Self::Vector6Uint32 => "VECTOR6UINT32",
        }
    }

    /// (element size [bytes], element count).
    fn layout(self) -> (usize, usize) {
        match self {
            Self::Bool | Self::Uint8 => (1, 1),
            Self::Uint32 | Self::Int32 => (4, 1),
            Self::Uint64 | Self::Double => (8, 1),
            Self::Vector3d => (8, 3),
            Self::Vector6d => (8, 6),
            Self::Vector6Int32 | Self::Vector6Uint32 => (4, 6),
        }
    }

    /// Decodes one value of this type as f64s (integers converted exactly up
    /// to 2^53, which every RTDE integer output is far below).
    fn decode(self, b: &[u8]) -> Vec<f64> {
        let (size, count) = self.layout();
        (0..count)
            .map(|i| {
                let e = &b[i * size..(i + 1) * size];
                match self {
                    Self::Bool | Self::Uint8 => e[0] as f64,
                    Self::Uint32 | Self::Vector6Uint32 => {
                        u32::from_be_bytes(e.try_into().unwrap()) as f64
                    }
                    Self::Int32 | Self::Vector6Int32 => {
                        i32::from_be_bytes(e.try_into().unwrap()) as f64
                    }
                    Self::Uint64 => u64::from_be_bytes(e.try_into().unwrap()) as f64,
                    Self::Double | Self::Vector3d | Self::Vector6d => {
                        f64::from_be_bytes(e.try_into().unwrap())
                    }
                }
            })
            .collect()
    }
}

/// An output recipe the controller accepted.
#[derive(Debug, Clone, PartialEq)]
pub struct Recipe {
    pub id: u8,
    pub names: Vec<String>,
    pub types: Vec<Type>,
}

impl Recipe {
    /// Parses the controller's answer to a setup-outputs request for `names`.
    pub fn from_reply(names: &[&str], payload: &[u8]) -> Result<Self, RtdeError> {
        let (&id, rest) = payload
            .split_first()
            .ok_or_else(|| malformed("setup-outputs reply", "empty"))?;
        let text = std::str::from_utf8(rest)
            .map_err(|_| malformed("setup-outputs reply", "types are not ASCII"))?;
        let got: Vec<&str> = text.split(',').collect();
        if got.len() != names.len() {
            return Err(malformed(
                "setup-outputs reply",
                format!("{} types for {} variables", got.len(), names.len()),
            ));
        }
        let mut types = Vec::with_capacity(names.len());
        for (name, t) in names.iter().zip(got) {
            if t == "NOT_FOUND" || t == "IN_USE" {
                return Err(RtdeError::UnknownVariable(name.to_string()));
            }
            types.push(Type::parse(t).ok_or_else(|| {
                malformed(
                    "setup-outputs reply",
                    format!("unknown type `{t}` for `{name}`"),
                )
            })?);
        }
        Ok(Self {
            id,
            names: names.iter().map(|s| s.to_string()).collect(),
            types,
        })
    }

    /// The recipe's wire size: id plus every value.
    pub fn data_size(&self) -> usize {
        1 + self
            .types
            .iter()
            .map(|t| t.layout().0 * t.layout().1)
            .sum::<usize>()
    }

    /// Decodes a data package's payload into one value list per variable.
    pub fn decode(&self, payload: &[u8]) -> Result<Vec<Vec<f64>>, RtdeError> {
        if payload.len() != self.data_size() {
            return Err(malformed(
                "data package",
                format!(
                    "{} bytes, the recipe needs {}",
                    payload.len(),
                    self.data_size()
                ),
            ));
        }
        if payload[0] != self.id {
            return Err(malformed(
                "data package",
                format!("recipe id {} (set up: {})", payload[0], self.id),
            ));
        }
        let mut at = 1;
        Ok(self
            .types
            .iter()
            .map(|t| {
                let n = t.layout().0 * t.layout().1;
                let v = t.decode(&payload[at..at + n]);
                at += n;
                v
            })
            .collect())
    }
}

/// A text message from the controller (protocol version 2 layout).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TextMessage {
    pub message: String,
    pub source: String,
    pub level: u8,
}

impl TextMessage {
    pub fn parse(p: &[u8]) -> Result<Self, RtdeError> {
        let bad = || malformed("text message", format!("{} bytes", p.len()));
        let n = *p.first().ok_or_else(bad)? as usize;
        let message = p.get(1..1 + n).ok_or_else(bad)?;
        let m = *p.get(1 + n).ok_or_else(bad)? as usize;
        let source = p.get(2 + n..2 + n + m).ok_or_else(bad)?;
        let level = *p.get(2 + n + m).ok_or_else(bad)?;
        Ok(Self {
            message: String::from_utf8_lossy(message).into_owned(),
            source: String::from_utf8_lossy(source).into_owned(),
            level,
        })
    }
}

/// The joint-reading client: connect, negotiate version 2, set up the
/// outputs, then read fresh samples on demand (start, one data package, pause).
pub struct Client {
    stream: TcpStream,
    pub recipe: Recipe,
    /// The controller's software version: major, minor, bugfix, build.
    pub controller_version: [u32; 4],
    /// Text messages the controller sent, in order (logged by the caller).
    pub messages: Vec<TextMessage>,
}

/// The outputs this client asks for.
pub const OUTPUTS: [&str; 4] = ["timestamp", "actual_q", "actual_qd", "runtime_state"];

/// One sample of [`OUTPUTS`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// Controller time since power-on [s].
    pub timestamp_s: f64,
    /// Joint positions [rad], base to wrist 3.
    pub actual_q: [f64; 6],
    /// Joint velocities [rad/s].
    pub actual_qd: [f64; 6],
    /// The program's state: [`runtime_state`] (0 stopping, 1 stopped,
    /// 2 playing, 3 pausing, 4 paused, 5 resuming).
    pub runtime_state: u32,
}

impl Client {
    /// Connects (with `timeout` for the connection and each read) and sets
    /// up [`OUTPUTS`] at `frequency_hz`.
    pub fn connect(
        addr: impl ToSocketAddrs,
        frequency_hz: f64,
        timeout: Duration,
    ) -> Result<Self, RtdeError> {
        let addr = addr
            .to_socket_addrs()
            .map_err(io("resolving the address"))?
            .next()
            .ok_or_else(|| malformed("address", "resolves to nothing"))?;
        let stream = TcpStream::connect_timeout(&addr, timeout).map_err(io("connecting"))?;
        stream
            .set_read_timeout(Some(timeout))
            .map_err(io("setting a timeout"))?;
        let _ = stream.set_nodelay(true);
        let mut c = Self {
            stream,
            recipe: Recipe {
                id: 0,
                names: vec![],
                types: vec![],
            },
            controller_version: [0; 4],
            messages: Vec::new(),
        };
        let p = c.exchange(
            &request_protocol_version(PROTOCOL_VERSION),
            kind::REQUEST_PROTOCOL_VERSION,
        )?;
        if p.first() != Some(&1) {
            return Err(RtdeError::Refused(format!(
                "protocol version {PROTOCOL_VERSION}"
            )));
        }
        let p = c.exchange(&get_urcontrol_version(), kind::GET_URCONTROL_VERSION)?;
        if p.len() != 16 {
            return Err(malformed(
                "URControl version",
                format!("{} bytes, expected 16", p.len()),
            ));
        }
        for (i, v) in c.controller_version.iter_mut().enumerate() {
            *v = u32::from_be_bytes(p[4 * i..4 * i + 4].try_into().unwrap());
        }
        let p = c.exchange(&setup_outputs(frequency_hz, &OUTPUTS), kind::SETUP_OUTPUTS)?;
        c.recipe = Recipe::from_reply(&OUTPUTS, &p)?;
        let expected = [Type::Double, Type::Vector6d, Type::Vector6d, Type::Uint32];
        if c.recipe.types != expected {
            return Err(malformed(
                "setup-outputs reply",
                format!("types {:?}, expected {expected:?}", c.recipe.types),
            ));
        }
        Ok(c)
    }

    fn send(&mut self, bytes: &[u8]) -> Result<(), RtdeError> {
        self.stream.write_all(bytes).map_err(io("sending"))
    }

    /// Reads packages until one of `want`, keeping text messages and dropping
    /// data packages (which may still arrive after a pause).
    fn until(&mut self, want: u8) -> Result<Vec<u8>, RtdeError> {
        loop {
            let (k, p) = read_package(&mut self.stream)?;
            if k == want {
                return Ok(p);
            }
            match k {
                kind::TEXT_MESSAGE => self.messages.push(TextMessage::parse(&p)?),
                kind::DATA_PACKAGE => {}
                _ => {
                    return Err(RtdeError::Unexpected {
                        expected: want as char,
                        got: k as char,
                    })
                }
            }
        }
    }

    fn exchange(&mut self, request: &[u8], reply: u8) -> Result<Vec<u8>, RtdeError> {
        self.send(request)?;
        self.until(reply)
    }

    /// Starts the stream, calls `each` on every sample until it returns
    /// `true`, then pauses the stream. Returns the last sample.
    pub fn stream_until(
        &mut self,
        mut each: impl FnMut(&State) -> bool,
    ) -> Result<State, RtdeError> {
        let p = self.exchange(&start(), kind::START)?;
        if p.first() != Some(&1) {
            return Err(RtdeError::Refused("start".into()));
        }
        let last = loop {
            let p = self.until(kind::DATA_PACKAGE)?;
            let v = self.recipe.decode(&p)?;
            let s = State {
                timestamp_s: v[0][0],
                actual_q: v[1].as_slice().try_into().unwrap(),
                actual_qd: v[2].as_slice().try_into().unwrap(),
                runtime_state: v[3][0] as u32,
            };
            if each(&s) {
                break s;
            }
        };
        let p = self.exchange(&pause(), kind::PAUSE)?;
        if p.first() != Some(&1) {
            return Err(RtdeError::Refused("pause".into()));
        }
        Ok(last)
    }

    /// One fresh sample.
    pub fn read(&mut self) -> Result<State, RtdeError> {
        self.stream_until(|_| true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Frames written out from the protocol description, byte by byte.

    #[test]
    fn request_protocol_version_2() {
        assert_eq!(request_protocol_version(2), [0x00, 0x05, b'V', 0x00, 0x02]);
    }

    #[test]
    fn empty_requests() {
        assert_eq!(get_urcontrol_version(), [0x00, 0x03, b'v']);
        assert_eq!(start(), [0x00, 0x03, b'S']);
        assert_eq!(pause(), [0x00, 0x03, b'P']);
    }

    #[test]
    fn setup_outputs_at_125_hz() {
        // 125.0 = 0x405F400000000000; "actual_q" is 8 bytes; size 3 + 8 + 8 = 19.
        let mut want = vec![0x00, 19, b'O', 0x40, 0x5F, 0x40, 0, 0, 0, 0, 0];
        want.extend_from_slice(b"actual_q");
        assert_eq!(setup_outputs(125.0, &["actual_q"]), want);
        let two = setup_outputs(500.0, &["timestamp", "actual_q"]);
        assert_eq!(&two[..3], &[0x00, 3 + 8 + 18, b'O']);
        assert_eq!(&two[11..], b"timestamp,actual_q");
    }

    #[test]
    fn recipe_reply_and_data_package() {
        let r = Recipe::from_reply(&["timestamp", "actual_q"], b"\x07DOUBLE,VECTOR6D").unwrap();
        assert_eq!(r.id, 7);
        assert_eq!(r.types, [Type::Double, Type::Vector6d]);
        assert_eq!(r.data_size(), 1 + 8 + 48);
        let mut p = vec![7u8];
        p.extend_from_slice(&[0x40, 0x24, 0, 0, 0, 0, 0, 0]); // 10.0
        for q in [0.5f64, -1.0, 1.5, -2.0, 2.5, -3.0] {
            p.extend_from_slice(&q.to_be_bytes());
        }
        let v = r.decode(&p).unwrap();
        assert_eq!(v[0], [10.0]);
        assert_eq!(v[1], [0.5, -1.0, 1.5, -2.0, 2.5, -3.0]);
        // Short, long, or another recipe's package: refused, not misread.
        assert!(r.decode(&p[..p.len() - 1]).is_err());
        p[0] = 8;
        assert!(r.decode(&p).is_err());
    }

    #[test]
    fn not_found_names_the_variable() {
        let e = Recipe::from_reply(&["actual_q", "bogus"], b"\x01VECTOR6D,NOT_FOUND").unwrap_err();
        assert!(e.to_string().contains("`bogus`"), "{e}");
        assert!(Recipe::from_reply(&["actual_q"], b"\x01VECTOR6D,DOUBLE").is_err());
        assert!(Recipe::from_reply(&["actual_q"], b"").is_err());
    }

    #[test]
    fn text_message_v2() {
        let p = b"\x05hello\x03URC\x01";
        let m = TextMessage::parse(p).unwrap();
        assert_eq!(
            m,
            TextMessage {
                message: "hello".into(),
                source: "URC".into(),
                level: 1
            }
        );
        assert!(TextMessage::parse(&p[..8]).is_err());
    }

    #[test]
    fn read_package_checks_the_size() {
        let mut r: &[u8] = &[0x00, 0x02, b'V'];
        assert!(read_package(&mut r).is_err());
        let mut r: &[u8] = &[0x00, 0x04, b'V', 0x01];
        assert_eq!(read_package(&mut r).unwrap(), (b'V', vec![1]));
        let mut r: &[u8] = &[0x00, 0x09, b'V', 0x01];
        assert!(read_package(&mut r).is_err(), "truncated payload");
    }
}
