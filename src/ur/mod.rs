//! The reference UR5 client: what a robot PC beside a UR5 runs to use graspd.
//!
//! - [`rtde`]: joints over RTDE (TCP 30004), protocol version 2.
//! - [`script`]: URScript `movej` / `movel` to the secondary interface (TCP 30002).
//! - [`controller`]: a simulated controller speaking both, on 127.0.0.1.
//! - [`client`]: the loop — capture, encode, plan, next view or grasp.
//! - [`motion`]: IK for the grasp, the programs, and their table check.
//! - [`Graspd`]: the gRPC connection to a graspd (remote, or started in-process).
//! - [`SimWorld`]: a scene, a wrist camera and a simulated controller.

pub mod client;
pub mod command;
pub mod controller;
pub mod motion;
pub mod rtde;
pub mod script;

use std::time::Duration;

use nalgebra::Point3;

use crate::cloud::PointCloud;
use crate::robot::RobotProfile;
use crate::service::{self, proto, ServiceConfig};
use crate::sim::episode::reachable_first_view;
use crate::sim::{Camera, Scene, Shape};

type GrpcClient = proto::grasp_planner_client::GraspPlannerClient<tonic::transport::Channel>;

/// A server started by [`Graspd::in_process`]: its stop signal and task.
type InProcessServer = (
    tokio::sync::oneshot::Sender<()>,
    tokio::task::JoinHandle<Result<(), String>>,
);

/// A gRPC connection to graspd, with the runtime it runs on; optionally the
/// server itself, started in this process on a free port.
pub struct Graspd {
    rt: tokio::runtime::Runtime,
    client: GrpcClient,
    server: Option<InProcessServer>,
    /// host:port
    pub addr: String,
    /// Deadline of each call.
    pub timeout: Duration,
    /// Token and TLS.
    security: crate::service::client::Security,
}

impl Graspd {
    fn runtime() -> Result<tokio::runtime::Runtime, String> {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .map_err(|e| format!("tokio runtime: {e}"))
    }

    async fn dial(
        addr: &str,
        patience: Duration,
        security: &crate::service::client::Security,
    ) -> Result<GrpcClient, String> {
        let until = std::time::Instant::now() + patience;
        loop {
            match crate::service::client::connect_replicas_with(
                addr,
                Duration::from_secs(2),
                security,
            )
            .await
            {
                Ok(c) => return Ok(GrpcClient::new(c).max_encoding_message_size(64 << 20)),
                Err(e) if e.starts_with("--addr") || std::time::Instant::now() > until => {
                    return Err(e)
                }
                Err(_) => tokio::time::sleep(Duration::from_millis(10)).await,
            }
        }
    }

    /// Connects to a running graspd at `addr` (host:port or http://host:port).
    pub fn connect(addr: &str) -> Result<Self, String> {
        Self::connect_with(addr, crate::service::client::Security::default())
    }

    /// [`Graspd::connect`] with a token and TLS (`https://host:port`).
    pub fn connect_with(
        addr: &str,
        security: crate::service::client::Security,
    ) -> Result<Self, String> {
        let rt = Self::runtime()?;
        let client = rt.block_on(Self::dial(addr, Duration::from_secs(2), &security))?;
        Ok(Self {
            rt,
            client,
            server: None,
            addr: addr.to_string(),
            timeout: Duration::from_secs(10),
            security,
        })
    }

    /// Starts a graspd with `config` on a free port of 127.0.0.1 and connects.
    pub fn in_process(config: ServiceConfig) -> Result<Self, String> {
        let rt = Self::runtime()?;
        let listener = rt
            .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
            .map_err(|e| e.to_string())?;
        let addr = listener
            .local_addr()
            .map_err(|e| e.to_string())?
            .to_string();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let server = rt.spawn(service::run(listener, config, async move {
            let _ = stopped.await;
        }));
        let security = crate::service::client::Security::default();
        let client = rt.block_on(Self::dial(&addr, Duration::from_secs(5), &security))?;
        Ok(Self {
            rt,
            client,
            server: Some((stop, server)),
            addr,
            timeout: Duration::from_secs(10),
            security,
        })
    }

    /// One `Plan` call (sent again while UNAVAILABLE: a replica gone).
    pub fn plan(&mut self, req: proto::PlanRequest) -> Result<proto::PlanResponse, String> {
        let timeout = Some(self.timeout);
        self.rt
            .block_on(crate::service::client::plan_retrying_with(
                &mut self.client,
                &req,
                timeout,
                &self.security,
            ))
            .map_err(|s| format!("graspd refused: {:?}: {}", s.code(), s.message()))
    }

    /// The server's profile of robot `id`.
    pub fn get_robot(&mut self, id: &str) -> Result<proto::Robot, String> {
        let mut req = tonic::Request::new(proto::GetRobotRequest { id: id.into() });
        req.set_timeout(self.timeout);
        self.security.authorize(&mut req);
        self.rt
            .block_on(self.client.get_robot(req))
            .map(|r| r.into_inner())
            .map_err(|s| format!("graspd GetRobot {id:?}: {:?}: {}", s.code(), s.message()))
    }

    /// Stops the in-process server (if any), draining what is in flight.
    pub fn shutdown(mut self) -> Result<(), String> {
        if let Some((stop, server)) = self.server.take() {
            let _ = stop.send(());
            self.rt.block_on(server).map_err(|e| e.to_string())??;
        }
        Ok(())
    }
}

/// Where the client's profile and the server's differ, in words; `None`
/// when they agree on everything the API shows (links, joints and limits,
/// hand–eye transform, gripper). The URDF's link geometry is not in the API,
/// so it cannot be compared.
pub fn profile_mismatch(client: &proto::Robot, server: &proto::Robot) -> Option<String> {
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-6;
    let mut diffs = Vec::new();
    if (&client.base_link, &client.flange_link) != (&server.base_link, &server.flange_link) {
        diffs.push(format!(
            "links {} → {} here, {} → {} on the server",
            client.base_link, client.flange_link, server.base_link, server.flange_link
        ));
    }
    let joints = |r: &proto::Robot| -> Vec<(String, f64, f64)> {
        r.joints
            .iter()
            .map(|j| (j.name.clone(), j.lower_rad, j.upper_rad))
            .collect()
    };
    let (a, b) = (joints(client), joints(server));
    if a.len() != b.len()
        || a.iter()
            .zip(&b)
            .any(|(x, y)| x.0 != y.0 || !close(x.1, y.1) || !close(x.2, y.2))
    {
        diffs.push("joints or their limits".into());
    }
    let pose = |r: &proto::Robot| {
        let p = r.flange_from_sensor.unwrap_or_default();
        let (t, q) = (
            p.position.unwrap_or_default(),
            p.orientation.unwrap_or_default(),
        );
        ([t.x, t.y, t.z], [q.x, q.y, q.z, q.w])
    };
    let ((ta, qa), (tb, qb)) = (pose(client), pose(server));
    let same_q = |s: f64| qa.iter().zip(&qb).all(|(x, y)| close(*x, s * y));
    if !ta.iter().zip(&tb).all(|(x, y)| close(*x, *y)) || !(same_q(1.0) || same_q(-1.0)) {
        diffs.push(format!(
            "flange_from_sensor: position {ta:?} here, {tb:?} on the server"
        ));
    }
    let g = |r: &proto::Robot| {
        let g = r.gripper.unwrap_or_default();
        [g.max_opening_m, g.hand_width_m, g.finger_depth_m]
    };
    if !g(client).iter().zip(&g(server)).all(|(x, y)| close(*x, *y)) {
        diffs.push(format!(
            "gripper {:?} here, {:?} on the server",
            g(client),
            g(server)
        ));
    }
    (!diffs.is_empty()).then(|| diffs.join("; "))
}

/// A simulated tabletop: the scene, the Xtion on the UR5's wrist, and a
/// simulated controller holding the arm's joints.
pub struct SimWorld {
    pub name: String,
    pub scene: Scene,
    pub camera: Camera,
    pub robot: RobotProfile,
    pub controller: controller::SimController,
    /// Where the object stands (base frame) and its yaw.
    pub xy: [f64; 2],
    pub yaw: f64,
}

impl SimWorld {
    /// A built-in object (or a mesh path) at a seeded random pose, x 0.45–0.60 m,
    /// y ±0.15 m, any yaw; the arm at a reachable first view. The object is
    /// drawn from the seed even when it is given, so `--seed S --object O`
    /// replays the scene `--seed S` picked O for.
    pub fn seeded(seed: u64, object: Option<&str>) -> Result<Self, String> {
        Self::seeded_with(seed, object, RobotProfile::builtin_ur5())
    }

    /// [`SimWorld::seeded`] with another six-joint robot profile (its URDF,
    /// hand–eye transform and gripper).
    pub fn seeded_with(
        seed: u64,
        object: Option<&str>,
        robot: RobotProfile,
    ) -> Result<Self, String> {
        let mut rng = crate::planner::geom::SplitMix64::new(seed);
        let drawn = Shape::BUILTIN[rng.below(Shape::BUILTIN.len())];
        let name = object.unwrap_or(drawn).to_string();
        let shape = Shape::load(&name).map_err(|e| format!("--object: {e}"))?;
        let xy = [0.45 + 0.15 * rng.unit(), -0.15 + 0.3 * rng.unit()];
        let yaw = rng.unit() * std::f64::consts::TAU;
        Self::new(&name, &shape, xy, yaw, robot)
    }

    /// `shape` standing at `xy` (base frame) turned by `yaw`; the arm at a
    /// reachable first view.
    pub fn new(
        name: &str,
        shape: &Shape,
        xy: [f64; 2],
        yaw: f64,
        robot: RobotProfile,
    ) -> Result<Self, String> {
        let scene = Scene::tabletop_at(shape, xy, yaw);
        let target = Point3::new(xy[0], xy[1], scene.objects_height() / 2.0);
        let (_, q0) = reachable_first_view(&robot, &target)?;
        let q0: [f64; 6] = q0
            .try_into()
            .map_err(|_| "the UR5 has six joints".to_string())?;
        let controller = controller::SimController::start(q0)
            .map_err(|e| format!("simulated controller: {e}"))?;
        Ok(Self {
            name: name.to_string(),
            scene,
            camera: Camera::xtion(),
            robot,
            controller,
            xy,
            yaw,
        })
    }

    /// An arm on the simulated controller (programs are always executed: nothing real moves).
    pub fn arm(&self) -> Result<client::Arm, String> {
        let rtde = rtde::Client::connect(self.controller.rtde_addr, 125.0, Duration::from_secs(5))
            .map_err(|e| e.to_string())?;
        Ok(client::Arm::Ur {
            rtde,
            secondary: self.controller.secondary_addr,
            execute: true,
            motion_timeout: Duration::from_secs(30),
        })
    }

    /// The wrist camera's view at the arm's true joints.
    pub fn capture(&self) -> Result<PointCloud, String> {
        let chain = self.robot.chain.as_ref().ok_or("no chain")?;
        let q = self.controller.state().q;
        let world_from_sensor = chain.forward(&q) * self.robot.flange_from_sensor;
        Ok(self.camera.render(&self.scene, &world_from_sensor))
    }
}
