//! `ServiceConfig`: the server's settings and its robot profiles. Read from a
//! TOML file (unknown keys refused), then `GRASPD_*` environment variables,
//! then command-line flags; validated at start with errors naming the key.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::cloud::wire::Limits;
use crate::planner::PlannerConfig;
use crate::robot::{self, RobotProfile};

/// The whole server configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServiceConfig {
    /// Address to listen on (gRPC and HTTP share it).
    pub listen: String,
    pub pool: PoolConfig,
    pub limits: LimitsConfig,
    pub connections: ConnectionsConfig,
    /// TLS on the one port (gRPC and HTTP, ALPN h2 and http/1.1); absent:
    /// plain TCP.
    pub tls: Option<TlsConfig>,
    pub auth: AuthConfig,
    /// Robot profiles. Empty: the built-in UR5 (`id = "ur5"`).
    pub robots: Vec<RobotConfig>,
    /// After SIGTERM: how long admitted requests may take to be answered
    /// before graspd exits anyway [s].
    pub drain_timeout_s: f64,
    /// Testing only: a request whose `request_id` equals this panics inside
    /// the planner, to exercise panic isolation. Never set in production.
    pub fault_injection_panic_request_id: Option<String>,
    /// The file this was read from (set by [`ServiceConfig::load`]): what
    /// SIGHUP reads again for the credentials.
    #[serde(skip)]
    pub source: Option<std::path::PathBuf>,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        Self {
            listen: "127.0.0.1:50051".into(),
            pool: PoolConfig::default(),
            limits: LimitsConfig::default(),
            connections: ConnectionsConfig::default(),
            tls: None,
            auth: AuthConfig::default(),
            robots: Vec::new(),
            drain_timeout_s: 20.0,
            fault_injection_panic_request_id: None,
            source: None,
        }
    }
}

/// The server's certificate and key, and optionally the CA that client
/// certificates must chain to (mTLS).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsConfig {
    /// PEM certificate chain, leaf first.
    pub cert: String,
    /// PEM private key (PKCS#8, PKCS#1 or SEC1).
    pub key: String,
    /// PEM CA certificates for client certificates; absent: none asked for.
    #[serde(default)]
    pub client_ca: Option<String>,
    /// With `client_ca`: refuse connections without a client certificate
    /// (otherwise one is asked for and verified when given).
    #[serde(default = "yes")]
    pub require_client_cert: bool,
}

fn yes() -> bool {
    true
}

/// The operator's credential for the operational endpoints.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AuthConfig {
    /// SHA-256 (hex) of the bearer token `/metrics` then requires.
    pub operator_token_sha256: Option<String>,
    /// The same, from a file (its first word).
    pub operator_token_sha256_file: Option<String>,
    /// Health and readiness behind the operator token too. Off by default:
    /// load balancers and kubelets probe without credentials.
    pub protect_health: bool,
}

/// The worker pool and admission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoolConfig {
    /// Planner threads; 0 = one per core.
    pub workers: usize,
    /// Requests that may wait for a worker, over all robots.
    pub queue_capacity: usize,
    /// Requests one robot may have admitted (waiting or running).
    pub per_robot_limit: usize,
    /// Retry-After sent with an overload refusal [s].
    pub retry_after_s: u32,
    /// Added to the planner threads' nice value (Linux; 0–19): under
    /// overload the threads that admit and refuse requests get the cores
    /// first, so refusals stay fast and admission keeps up.
    pub worker_nice: i32,
}

impl Default for PoolConfig {
    fn default() -> Self {
        Self {
            workers: 0,
            queue_capacity: 32,
            per_robot_limit: 8,
            retry_after_s: 1,
            worker_nice: 19,
        }
    }
}

/// Request size limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// Largest request message, compressed, as received [bytes].
    pub max_message_bytes: usize,
    /// Largest decompressed cloud body [bytes].
    pub max_decompressed_bytes: usize,
    /// Most points (or pixels) in one cloud.
    pub max_points: usize,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        let l = Limits::default();
        Self {
            max_message_bytes: 16 << 20,
            max_decompressed_bytes: l.max_decompressed_bytes,
            max_points: l.max_points,
        }
    }
}

/// What one client may hold of the server: connections, time, streams.
/// A robot PC keeps one or two connections; these bound what a broken or
/// hostile client can tie up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConnectionsConfig {
    /// Open connections at once; past it a new one is closed on accept.
    pub max_connections: usize,
    /// HTTP/1: a request's headers must arrive within this, counted from
    /// the connection's start (telling HTTP/1 from HTTP/2 included) or the
    /// previous answer — so it is also how long a connection that sends
    /// nothing, or an idle keep-alive one, stays open [s].
    pub header_timeout_s: f64,
    /// Largest request head: HTTP/1 headers, HTTP/2 header list [bytes].
    pub max_header_bytes: usize,
    /// A request's body must arrive within this of its headers [s]: HTTP
    /// answers 408, gRPC DEADLINE_EXCEEDED.
    pub body_timeout_s: f64,
    /// HTTP/2: streams (requests) one connection may have open at once.
    pub max_streams_per_connection: u32,
    /// HTTP/2: streams a client may reset before the server reads them
    /// before the connection is closed (rapid reset, CVE-2023-44487).
    pub max_pending_resets: usize,
    /// HTTP/2: a ping every so often on a quiet connection; one left
    /// unanswered for as long again closes it [s].
    pub keepalive_s: f64,
}

impl Default for ConnectionsConfig {
    fn default() -> Self {
        Self {
            max_connections: 4096,
            header_timeout_s: 10.0,
            max_header_bytes: 16 << 10,
            body_timeout_s: 30.0,
            max_streams_per_connection: 64,
            max_pending_resets: 20,
            keepalive_s: 30.0,
        }
    }
}

impl ConnectionsConfig {
    fn validate(&self) -> Result<(), String> {
        if !(1..=1_000_000).contains(&self.max_connections) {
            return Err("connections.max_connections: must be between 1 and 1,000,000".into());
        }
        up_to_an_hour("connections.header_timeout_s", self.header_timeout_s)?;
        up_to_an_hour("connections.body_timeout_s", self.body_timeout_s)?;
        if !(8192..=1 << 20).contains(&self.max_header_bytes) {
            return Err("connections.max_header_bytes: must be between 8 KiB and 1 MiB".into());
        }
        if !(1..=10_000).contains(&self.max_streams_per_connection) {
            return Err(
                "connections.max_streams_per_connection: must be between 1 and 10,000".into(),
            );
        }
        if !(1..=10_000).contains(&self.max_pending_resets) {
            return Err("connections.max_pending_resets: must be between 1 and 10,000".into());
        }
        if !(self.keepalive_s >= 1.0 && self.keepalive_s <= 3600.0) {
            return Err(format!(
                "connections.keepalive_s = {}: must be between 1 and 3600 s",
                self.keepalive_s
            ));
        }
        Ok(())
    }
}

/// A duration key [s]: more than 0 and at most an hour.
fn up_to_an_hour(key: &str, seconds: f64) -> Result<(), String> {
    if seconds > 0.0 && seconds <= 3600.0 {
        Ok(())
    } else {
        Err(format!(
            "{key} = {seconds}: must be more than 0 and at most 3600 s"
        ))
    }
}

/// A pose in a config file: position [m] and quaternion `[x, y, z, w]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseConfig {
    pub position: [f64; 3],
    pub orientation: [f64; 4],
}

impl PoseConfig {
    fn to_isometry(&self, key: &str) -> Result<Isometry3<f64>, String> {
        let [x, y, z, w] = self.orientation;
        let q = Quaternion::new(w, x, y, z);
        if self
            .position
            .iter()
            .chain(&self.orientation)
            .any(|v| !v.is_finite())
            || (q.norm() - 1.0).abs() > 1e-3
        {
            return Err(format!(
                "{key}: position must be finite and orientation a unit quaternion [x, y, z, w]"
            ));
        }
        Ok(Isometry3::from_parts(
            Translation3::new(self.position[0], self.position[1], self.position[2]),
            UnitQuaternion::from_quaternion(q),
        ))
    }
}

/// One robot profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    pub id: String,
    /// URDF file; `"builtin:ur5"` for the compiled-in UR5; absent for a robot
    /// without one (requests then give `world_from_sensor`).
    #[serde(default)]
    pub urdf: Option<String>,
    #[serde(default = "default_base")]
    pub base_link: String,
    #[serde(default = "default_flange")]
    pub flange_link: String,
    /// The hand–eye transform. Give this or `camera_link`.
    #[serde(default)]
    pub flange_from_sensor: Option<PoseConfig>,
    /// A link in the URDF whose frame is the sensor's optical frame.
    #[serde(default)]
    pub camera_link: Option<String>,
    /// Planner overrides for this robot (gripper included).
    #[serde(default)]
    pub planner: PlannerConfig,
    /// Its share of the pool under contention: jobs a turn of the
    /// round-robin (1–100; 2 = twice the share of a robot with 1).
    #[serde(default = "default_weight")]
    pub weight: u32,
    /// Requests a second it may send (token bucket); absent: no limit.
    /// Past it: RESOURCE_EXHAUSTED / 429 with Retry-After.
    #[serde(default)]
    pub rate_limit_per_s: Option<f64>,
    /// Burst the rate limit allows [requests]; default: one second's worth
    /// (at least 1).
    #[serde(default)]
    pub rate_burst: Option<f64>,
    /// SHA-256 (hex) of the bearer token this robot's requests must carry
    /// (`printf %s TOKEN | sha256sum`); the token itself is never stored.
    #[serde(default)]
    pub token_sha256: Option<String>,
    /// The same, from a file (its first word): a Kubernetes secret.
    #[serde(default)]
    pub token_sha256_file: Option<String>,
    /// A client certificate subject (RFC 4514, e.g. `CN=cell7`) that
    /// authenticates as this robot over mTLS.
    #[serde(default)]
    pub client_subject: Option<String>,
}

fn default_weight() -> u32 {
    1
}

impl RobotConfig {
    /// Its share of the pool, validated; `index` names it in errors.
    pub fn share(&self, index: usize) -> Result<super::pool::Share, String> {
        let key = format!("robots[{index}]");
        if !(1..=100).contains(&self.weight) {
            return Err(format!("{key}.weight = {}: must be 1 to 100", self.weight));
        }
        if let Some(r) = self.rate_limit_per_s {
            if !(r > 0.0 && r <= 100_000.0) {
                return Err(format!(
                    "{key}.rate_limit_per_s = {r}: must be more than 0 and at most 100000"
                ));
            }
        }
        let burst = self
            .rate_burst
            .unwrap_or_else(|| self.rate_limit_per_s.unwrap_or(1.0).max(1.0));
        if !(1.0..=100_000.0).contains(&burst) {
            return Err(format!("{key}.rate_burst = {burst}: must be 1 to 100000"));
        }
        if self.rate_burst.is_some() && self.rate_limit_per_s.is_none() {
            return Err(format!("{key}.rate_burst: needs rate_limit_per_s"));
        }
        Ok(super::pool::Share {
            weight: self.weight,
            rate_per_s: self.rate_limit_per_s,
            burst,
        })
    }
}

fn default_base() -> String {
    "base".into()
}
fn default_flange() -> String {
    "tool0".into()
}

impl RobotConfig {
    /// Loads the profile (parses the URDF once).
    pub fn load(&self, index: usize) -> Result<RobotProfile, String> {
        let key = format!("robots[{index}]");
        if self.id.is_empty() || self.id.len() > 128 {
            return Err(format!("{key}.id: must be 1–128 characters"));
        }
        self.planner
            .validate()
            .map_err(|e| format!("{key}.planner.{e}"))?;
        let text = match self.urdf.as_deref() {
            None => None,
            Some("builtin:ur5") => {
                Some((robot::UR5_URDF.to_string(), "built-in ur5.urdf".to_string()))
            }
            Some(path) => Some((
                std::fs::read_to_string(path).map_err(|e| format!("{key}.urdf: {path}: {e}"))?,
                path.to_string(),
            )),
        };
        let dir = self
            .urdf
            .as_deref()
            .filter(|p| !p.starts_with("builtin:"))
            .and_then(|p| std::path::Path::new(p).parent());
        let chain = match &text {
            Some((t, name)) => Some(
                robot::chain_from_str_in(t, &self.base_link, &self.flange_link, name, dir)
                    .map_err(|e| format!("{key}.urdf: {e}"))?,
            ),
            None => None,
        };
        let flange_from_sensor = match (&self.flange_from_sensor, &self.camera_link, &text) {
            (Some(p), None, _) => p.to_isometry(&format!("{key}.flange_from_sensor"))?,
            (None, Some(cam), Some((t, name))) => {
                let c = robot::chain_from_str(t, &self.flange_link, cam, name)
                    .map_err(|e| format!("{key}.camera_link: {e}"))?;
                if c.joint_names().next().is_some() {
                    return Err(format!(
                        "{key}.camera_link: {cam:?} must hang from {:?} by fixed joints",
                        self.flange_link
                    ));
                }
                c.forward(&[])
            }
            (None, Some(_), None) => return Err(format!("{key}.camera_link: needs a urdf")),
            (Some(_), Some(_), _) => {
                return Err(format!(
                    "{key}: give flange_from_sensor or camera_link, not both"
                ))
            }
            (None, None, _) => {
                return Err(format!(
                    "{key}: flange_from_sensor or camera_link is required"
                ))
            }
        };
        Ok(RobotProfile {
            id: self.id.clone(),
            chain,
            flange_from_sensor,
            planner: self.planner.clone(),
        })
    }
}

impl ServiceConfig {
    /// File (if any), then environment, then the given overrides.
    pub fn load(file: Option<&std::path::Path>) -> Result<Self, String> {
        let mut config = match file {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .map_err(|e| format!("{}: {e}", path.display()))?;
                toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?
            }
            None => Self::default(),
        };
        config.apply_env(|k| std::env::var(k).ok())?;
        config.source = file.map(std::path::Path::to_path_buf);
        Ok(config)
    }

    /// Applies `GRASPD_LISTEN`, `GRASPD_WORKERS`, `GRASPD_QUEUE_CAPACITY`,
    /// `GRASPD_PER_ROBOT_LIMIT`, `GRASPD_MAX_MESSAGE_BYTES`.
    pub fn apply_env(&mut self, get: impl Fn(&str) -> Option<String>) -> Result<(), String> {
        fn num(key: &str, v: String) -> Result<usize, String> {
            v.trim()
                .parse()
                .map_err(|_| format!("{key}: {v:?} is not a whole number"))
        }
        if let Some(v) = get("GRASPD_LISTEN") {
            self.listen = v;
        }
        if let Some(v) = get("GRASPD_WORKERS") {
            self.pool.workers = num("GRASPD_WORKERS", v)?;
        }
        if let Some(v) = get("GRASPD_QUEUE_CAPACITY") {
            self.pool.queue_capacity = num("GRASPD_QUEUE_CAPACITY", v)?;
        }
        if let Some(v) = get("GRASPD_PER_ROBOT_LIMIT") {
            self.pool.per_robot_limit = num("GRASPD_PER_ROBOT_LIMIT", v)?;
        }
        if let Some(v) = get("GRASPD_MAX_MESSAGE_BYTES") {
            self.limits.max_message_bytes = num("GRASPD_MAX_MESSAGE_BYTES", v)?;
        }
        if let Some(v) = get("GRASPD_DRAIN_TIMEOUT_S") {
            self.drain_timeout_s = v
                .trim()
                .parse()
                .map_err(|_| format!("GRASPD_DRAIN_TIMEOUT_S: {v:?} is not a number of seconds"))?;
        }
        Ok(())
    }

    /// Every configured robot's share of the pool, by id.
    pub fn shares(&self) -> Result<std::collections::HashMap<String, super::pool::Share>, String> {
        self.robots
            .iter()
            .enumerate()
            .map(|(k, r)| Ok((r.id.clone(), r.share(k)?)))
            .collect()
    }

    /// Validates and loads every robot profile.
    pub fn profiles(&self) -> Result<Vec<RobotProfile>, String> {
        self.shares()?;
        up_to_an_hour("drain_timeout_s", self.drain_timeout_s)?;
        self.connections.validate()?;
        if self.pool.workers > 1024 {
            return Err(format!(
                "pool.workers = {}: at most 1024",
                self.pool.workers
            ));
        }
        if !(0..=19).contains(&self.pool.worker_nice) {
            return Err(format!(
                "pool.worker_nice: {} is not a nice increment in 0..=19",
                self.pool.worker_nice
            ));
        }
        if self.pool.per_robot_limit == 0 {
            return Err("pool.per_robot_limit: must be at least 1".into());
        }
        if !(1024..=1 << 30).contains(&self.limits.max_message_bytes) {
            return Err("limits.max_message_bytes: must be between 1 KiB and 1 GiB".into());
        }
        if !(1024..=1 << 32).contains(&self.limits.max_decompressed_bytes) {
            return Err("limits.max_decompressed_bytes: must be between 1 KiB and 4 GiB".into());
        }
        if self.limits.max_points == 0 || self.limits.max_points > 100_000_000 {
            return Err("limits.max_points: must be between 1 and 100,000,000".into());
        }
        if self.listen.parse::<std::net::SocketAddr>().is_err() {
            return Err(format!(
                "listen = {:?}: not an address like 127.0.0.1:50051",
                self.listen
            ));
        }
        if self.robots.is_empty() {
            return Ok(vec![RobotProfile::builtin_ur5()]);
        }
        let mut out: Vec<RobotProfile> = Vec::new();
        for (k, r) in self.robots.iter().enumerate() {
            let p = r.load(k)?;
            if out.iter().any(|o| o.id == p.id) {
                return Err(format!("robots[{k}].id: {:?} is used twice", p.id));
            }
            out.push(p);
        }
        Ok(out)
    }

    pub fn limits(&self) -> Limits {
        Limits {
            max_points: self.limits.max_points,
            max_decompressed_bytes: self.limits.max_decompressed_bytes,
        }
    }

    /// Worker threads to start.
    pub fn workers(&self) -> usize {
        if self.pool.workers == 0 {
            std::thread::available_parallelism().map_or(2, |n| n.get())
        } else {
            self.pool.workers
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_serves_the_builtin_ur5() {
        let p = ServiceConfig::default().profiles().unwrap();
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].id, "ur5");
    }

    #[test]
    fn robot_errors_name_the_key() {
        let c: ServiceConfig = toml::from_str("[[robots]]\nid = \"arm\"\nurdf = \"builtin:ur5\"\nflange_link = \"tool9\"\nflange_from_sensor = { position = [0, 0, 0.1], orientation = [0, 0, 0, 1] }\n").unwrap();
        let e = c.profiles().unwrap_err();
        assert!(e.contains("robots[0].urdf") && e.contains("tool9"), "{e}");
        let c: ServiceConfig =
            toml::from_str("[[robots]]\nid = \"arm\"\nurdf = \"builtin:ur5\"\n").unwrap();
        assert!(c
            .profiles()
            .unwrap_err()
            .contains("flange_from_sensor or camera_link"));
        assert!(toml::from_str::<ServiceConfig>("[pool]\nworkerz = 2\n").is_err());
        let c: ServiceConfig = toml::from_str("[pool]\nworker_nice = 20\n").unwrap();
        assert!(c.profiles().unwrap_err().contains("pool.worker_nice: 20"));
    }

    #[test]
    fn the_example_config_loads() {
        let c: ServiceConfig = toml::from_str(include_str!("../../examples/graspd.toml")).unwrap();
        let p = c.profiles().unwrap();
        assert_eq!(
            p.iter().map(|r| r.id.as_str()).collect::<Vec<_>>(),
            ["ur5", "fixed-camera"]
        );
        assert!(p[1].chain.is_none());
    }

    #[test]
    fn robot_shares_are_validated_by_field() {
        let parse = |extra: &str| {
            let text = format!(
                "[[robots]]\nid = \"ur5\"\nurdf = \"builtin:ur5\"\nflange_from_sensor = {{ position = [0.0, 0.0, 0.1], orientation = [0.0, 0.0, 0.0, 1.0] }}\n{extra}"
            );
            toml::from_str::<ServiceConfig>(&text).unwrap().shares()
        };
        let s = parse("weight = 3\nrate_limit_per_s = 5.0\n").unwrap();
        assert_eq!(
            s["ur5"],
            super::super::pool::Share {
                weight: 3,
                rate_per_s: Some(5.0),
                burst: 5.0
            }
        );
        assert!(parse("weight = 0\n")
            .unwrap_err()
            .contains("robots[0].weight = 0"));
        assert!(parse("rate_limit_per_s = -1.0\n")
            .unwrap_err()
            .contains("robots[0].rate_limit_per_s"));
        assert!(parse("rate_burst = 4.0\n")
            .unwrap_err()
            .contains("rate_burst: needs rate_limit_per_s"));
    }

    #[test]
    fn the_kubernetes_config_loads() {
        let text = include_str!("../../deploy/k8s/base/graspd.toml");
        let c: ServiceConfig = toml::from_str(text).unwrap();
        assert_eq!(c.listen, "0.0.0.0:50051");
        let p = c.profiles().unwrap();
        assert_eq!(p.iter().map(|r| r.id.as_str()).collect::<Vec<_>>(), ["ur5"]);
    }

    #[test]
    fn environment_overrides_the_file() {
        let mut c = ServiceConfig::default();
        c.apply_env(|k| (k == "GRASPD_WORKERS").then(|| "3".to_string()))
            .unwrap();
        assert_eq!(c.pool.workers, 3);
        let e = c
            .apply_env(|k| (k == "GRASPD_QUEUE_CAPACITY").then(|| "many".to_string()))
            .unwrap_err();
        assert!(e.contains("GRASPD_QUEUE_CAPACITY"));
    }
}
