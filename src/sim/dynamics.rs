//! A second judge, of another kind: the lift played out with rigid-body
//! dynamics (rapier), as an outside physics check would run it. The object
//! is one dynamic body on a fixed table, under gravity; the hand is a
//! kinematic palm with two dynamic pads on force-limited prismatic joints.
//! The hand starts at the pre-grasp pose, moves along its approach to the
//! grasp, closes with [`Physics::grip_force_n`] a pad, lifts 15 cm and
//! holds; the grasp lifted when the object's centre of mass rose with the
//! hand.
//!
//! What it models that [`super::judge`] does not: the object pushed by a
//! pad that touches first or by a finger on the way in, the object turning
//! and sliding in the grip as it leaves the table, and contacts as the
//! engine finds them (rigid pads, point and patch contacts, Coulomb
//! friction, no torsional friction). What it leaves out: the pads' give,
//! the arm, and any fingertip softness. Every non-table primitive of the
//! scene is one rigid body, which fits the benchmark's one object a scene.
//! Boxes are boxes, solids of revolution are convex frusta between their
//! profile points, and each connected part of a mesh is its convex hull
//! when that is the solid (within 2 % of its volume), else a coarse V-HACD
//! decomposition (a triangle mesh jitters on the table for seconds).
//! [`settle`] lets a mesh object fall to rest before a scene is used.
//!
//! rapier's types (glam) are converted in `crate::robot::collide`, the one
//! place parry's are.

use std::panic::AssertUnwindSafe;

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use rapier3d_f64::prelude::{
    CCDSolver, ColliderBuilder, ColliderSet, DefaultBroadPhase, FrictionModel, ImpulseJointSet,
    IntegrationParameters, IslandManager, JointAxis, MotorModel, MultibodyJointSet, NarrowPhase,
    PhysicsPipeline, PrismaticJointBuilder, RigidBodyBuilder, RigidBodyHandle, RigidBodySet,
    SharedShape, SoftBodySet, SpringCoefficients,
};

use parry3d_f64::transformation::vhacd::VHACDParameters;

use super::judge::Physics;
use super::mesh::Mesh;
use super::scene::{Primitive, Scene};
use crate::planner::config::GripperConfig;
use crate::planner::Grasp;
use crate::robot::collide::{from_pose, from_vector, to_pose, to_vector};

/// How far the hand lifts [m] (the outside check's 15 cm).
pub const LIFT_M: f64 = 0.15;
/// Lifted: the object's centre of mass rose at least this share of [`LIFT_M`]
/// and is still there after the hold.
const LIFTED_SHARE: f64 = 0.7;
/// The simulation step [s].
const DT: f64 = 1.0 / 1000.0;
/// Approach and lift speed [m/s], and the pads' closing speed.
const HAND_SPEED: f64 = 0.2;
const CLOSE_SPEED: f64 = 0.1;
/// The contacts' natural frequency [Hz].
const CONTACT_HZ: f64 = 1000.0;
/// Each pad's mass [kg], a parallel-jaw finger's.
const PAD_MASS_KG: f64 = 0.1;
/// The pads' velocity motor gain [N·s/m], force-based: any lag behind
/// the closing speed pushes with up to the grip force, where it is capped.
const MOTOR_GAIN: f64 = 1.0e4;

/// Why a grasp did not lift.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LiftFailure {
    /// Wider than the gripper opens.
    TooWide,
    /// A finger or the palm ends under the table top.
    Table,
    /// The object stayed on the table or fell out of the grip.
    Dropped,
    /// The object did not rest where the scene put it: it moved more
    /// than [`UNSTABLE_M`] or turned more than [`UNSTABLE_RAD`] on the
    /// table before the hand came near (a rounded mesh placed off its
    /// resting pose rolls). The scene's, not the grasp's.
    Unstable,
}

impl LiftFailure {
    /// In a word or two.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::TooWide => "too wide",
            Self::Table => "into the table",
            Self::Dropped => "dropped",
            Self::Unstable => "not at rest",
        }
    }
}

/// The most an object may settle before the lift is called off [m] …
pub const UNSTABLE_M: f64 = 0.003;
/// … and turn [rad].
pub const UNSTABLE_RAD: f64 = 0.05;

/// The outcome of one simulated lift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lift {
    pub failure: Option<LiftFailure>,
    /// How far the object's centre of mass rose, at the end of the hold [m].
    pub rise_m: f64,
    /// How far it moved across the table before the pads closed [m]: a
    /// finger touching it on the way in.
    pub pushed_m: f64,
}

impl Lift {
    pub fn lifted(&self) -> bool {
        self.failure.is_none()
    }

    /// In words, for a debug line: the outcome, the rise and the push.
    pub fn describe(&self) -> String {
        format!(
            "{}, rose {:.0} mm, pushed {:.1} mm on the way in",
            self.failure.map_or("lifted", LiftFailure::as_str),
            self.rise_m * 1e3,
            self.pushed_m * 1e3
        )
    }

    fn failed(failure: LiftFailure) -> Self {
        Self {
            failure: Some(failure),
            rise_m: 0.0,
            pushed_m: 0.0,
        }
    }
}

/// The object's colliders in the world frame (each a shape and where it is).
fn object_shapes(scene: &Scene) -> Vec<(SharedShape, Isometry3<f64>)> {
    let mut out = Vec::new();
    for p in &scene.primitives {
        match p {
            Primitive::Table { .. } => {}
            Primitive::Cuboid {
                world_from_box,
                half,
            } => out.push((SharedShape::cuboid(half.x, half.y, half.z), *world_from_box)),
            Primitive::Revolved { axis_xy, profile } => {
                let at = Isometry3::translation(axis_xy[0], axis_xy[1], 0.0);
                for w in profile.windows(2) {
                    let ring = Mesh::revolved(w, 32);
                    let pts: Vec<_> = ring.vertices.iter().map(to_vector).collect();
                    if let Some(s) = SharedShape::convex_hull(&pts) {
                        out.push((s, at));
                    }
                }
            }
            Primitive::Mesh(m) => {
                for part in components(m) {
                    out.extend(solid(&part).into_iter().map(|s| (s, Isometry3::identity())));
                }
            }
        }
    }
    out
}

/// The table and the object in a new world.
struct Placed {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    object: RigidBodyHandle,
    /// Where the object's body frame is (at its centre of mass, the
    /// world's axes), as the scene places it.
    world_from_body: Isometry3<f64>,
}

/// `scene`'s object as one dynamic body on a fixed table, friction `mu`;
/// `None` for a scene with no object.
fn place(scene: &Scene, physics: &Physics, mu: f64) -> Option<Placed> {
    let (_, com) = scene.mass_properties()?;
    let mut bodies = RigidBodySet::new();
    let mut colliders = ColliderSet::new();
    // The table: a fixed slab under z = 0, 2 m square around the object.
    let table = bodies.insert(
        RigidBodyBuilder::fixed().translation(to_vector(&Point3::new(com.x, com.y, -0.05))),
    );
    colliders.insert_with_parent(
        ColliderBuilder::cuboid(1.0, 1.0, 0.05).friction(mu),
        table,
        &mut bodies,
    );
    let object = bodies.insert(
        RigidBodyBuilder::dynamic()
            .translation(to_vector(&com))
            .ccd_enabled(true)
            .can_sleep(false),
    );
    let world_from_body = Isometry3::from(Translation3::from(com.coords));
    for (shape, world_from_shape) in object_shapes(scene) {
        colliders.insert_with_parent(
            ColliderBuilder::new(shape)
                .position(to_pose(&(world_from_body.inverse() * world_from_shape)))
                .density(physics.density_kg_m3)
                .friction(mu),
            object,
            &mut bodies,
        );
    }
    Some(Placed {
        bodies,
        colliders,
        object,
        world_from_body,
    })
}

/// How long [`settle`] waits at most for the object to come to rest [s] …
const SETTLE_MAX_S: f64 = 5.0;
/// … and at rest means slower than these for 0.2 s [m/s, rad/s].
const REST_SPEED: (f64, f64) = (0.002, 0.02);

/// `scene` with its object where it comes to rest when let go: a mesh
/// placed on a point or an edge falls onto a face, as an object dropped on
/// a table does. Only meshes are moved (boxes and solids of revolution
/// stand on a flat base, or are balls); a scene with any other object, or
/// whose object does not come to rest within 5 s, is returned as it is.
pub fn settle(scene: &Scene, physics: &Physics) -> Scene {
    let only_meshes = scene
        .primitives
        .iter()
        .all(|p| matches!(p, Primitive::Table { .. } | Primitive::Mesh(_)));
    let Some(placed) = only_meshes
        .then(|| place(scene, physics, SETTLE_MU))
        .flatten()
    else {
        return scene.clone();
    };
    let (object, world_from_body) = (placed.object, placed.world_from_body);
    let mut bodies = placed.bodies;
    // Rolling resistance, which rapier does not model: without it a
    // rounded pebble rolls on for seconds.
    if let Some(b) = bodies.get_mut(object) {
        b.set_angular_damping(SETTLE_DAMPING);
        b.set_linear_damping(SETTLE_DAMPING);
    }
    let placed = Placed { bodies, ..placed };
    let mut world = World::new(
        placed.bodies,
        placed.colliders,
        ImpulseJointSet::new(),
        None,
    );
    let (mut t, mut still) = (0.0, 0.0);
    while t < SETTLE_MAX_S && still < 0.2 {
        world.run(0.01, &|_| Isometry3::identity());
        t += 0.01;
        let b = &world.bodies[object];
        if b.linvel().length() < REST_SPEED.0 && b.angvel().length() < REST_SPEED.1 {
            still += 0.01;
        } else {
            still = 0.0;
        }
    }
    if still < 0.2 {
        return scene.clone();
    }
    let moved = from_pose(world.bodies[object].position()) * world_from_body.inverse();
    Scene {
        primitives: scene
            .primitives
            .iter()
            .map(|p| match p {
                Primitive::Mesh(m) => Primitive::Mesh(std::sync::Arc::new(m.mapped(|q| moved * q))),
                other => other.clone(),
            })
            .collect(),
    }
}

/// The damping [1/s] that stands in for rolling resistance while it settles.
const SETTLE_DAMPING: f64 = 4.0;
/// The friction between object and table while it settles.
const SETTLE_MU: f64 = 0.5;

/// The engine's state for one lift.
struct World {
    params: IntegrationParameters,
    pipeline: PhysicsPipeline,
    islands: IslandManager,
    broad: DefaultBroadPhase,
    narrow: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    joints: ImpulseJointSet,
    multibody: MultibodyJointSet,
    soft: SoftBodySet,
    ccd: CCDSolver,
    /// The kinematic palm [`World::run`] moves, if there is a hand.
    palm: Option<RigidBodyHandle>,
}

impl World {
    fn new(
        bodies: RigidBodySet,
        colliders: ColliderSet,
        joints: ImpulseJointSet,
        palm: Option<RigidBodyHandle>,
    ) -> Self {
        Self {
            params: IntegrationParameters {
                dt: DT,
                num_solver_iterations: 8,
                length_unit: 1.0,
                // The objects are centimetres across: half a millimetre of
                // penetration allowed, and contacts predicted 2 mm ahead (at
                // rapier's 2 cm, a pad's edge passing under an object's top
                // edge is held off by a contact that would never close).
                normalized_allowed_linear_error: 0.0005,
                normalized_prediction_distance: 0.002,
                // Stiff contacts: rapier's are springs whose stiffness scales
                // with the bodies' masses, and at its defaults a 40 N pad sinks
                // centimetres into a 60 g object.
                contact_softness: SpringCoefficients::new(CONTACT_HZ, 5.0),
                static_contact_softness: SpringCoefficients::new(CONTACT_HZ, 5.0),
                // One Coulomb cone a contact point: rapier's default groups
                // four and adds a "twist" constraint, which holds a ball
                // pinched above its equator that slips out of real pads.
                friction_model: FrictionModel::Coulomb,
                ..IntegrationParameters::default()
            },
            pipeline: PhysicsPipeline::new(),
            islands: IslandManager::new(),
            broad: DefaultBroadPhase::default(),
            narrow: NarrowPhase::new(),
            bodies,
            colliders,
            joints,
            multibody: MultibodyJointSet::new(),
            soft: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            palm,
        }
    }

    /// `seconds` of simulation, the palm sent to `palm_at(s)` at the share
    /// `s` ∈ (0, 1] of them.
    fn run(&mut self, seconds: f64, palm_at: &dyn Fn(f64) -> Isometry3<f64>) {
        let gravity = to_vector(&Point3::new(0.0, 0.0, -9.81));
        let steps = (seconds / DT).ceil() as usize;
        for k in 1..=steps {
            let s = k as f64 / steps as f64;
            if let Some(b) = self.palm.and_then(|h| self.bodies.get_mut(h)) {
                b.set_next_kinematic_position(to_pose(&palm_at(s)));
            }
            self.pipeline.step(
                gravity,
                &self.params,
                &mut self.islands,
                &mut self.broad,
                &mut self.narrow,
                &mut self.bodies,
                &mut self.colliders,
                &mut self.joints,
                &mut self.multibody,
                &mut self.soft,
                &mut self.ccd,
                &(),
                &(),
            );
        }
    }
}

/// The mesh's connected parts (triangles sharing a vertex position): a
/// toy merged from a body and limbs is several convex solids.
fn components(m: &Mesh) -> Vec<Mesh> {
    let key = |p: &Point3<f64>| [p.x, p.y, p.z].map(|c| (c * 1e7).round() as i64);
    let mut id = rustc_hash::FxHashMap::default();
    let index: Vec<usize> = m
        .vertices
        .iter()
        .map(|p| {
            let n = id.len();
            *id.entry(key(p)).or_insert(n)
        })
        .collect();
    let mut parent: Vec<usize> = (0..id.len()).collect();
    fn root(parent: &mut [usize], mut a: usize) -> usize {
        while parent[a] != a {
            parent[a] = parent[parent[a]];
            a = parent[a];
        }
        a
    }
    for t in &m.triangles {
        let [a, b, c] = t.map(|v| root(&mut parent, index[v as usize]));
        parent[b] = a;
        let c = root(&mut parent, c);
        parent[c] = a;
    }
    let mut parts: rustc_hash::FxHashMap<usize, Vec<[u32; 3]>> = Default::default();
    for t in &m.triangles {
        let r = root(&mut parent, index[t[0] as usize]);
        parts.entry(r).or_default().push(*t);
    }
    let mut parts: Vec<_> = parts.into_values().collect();
    parts.sort_by_key(|p| p[0]);
    parts
        .into_iter()
        .map(|tris| Mesh::new(m.vertices.clone(), tris))
        .collect()
}

/// One closed part as solids: its convex hull when that is the solid
/// (within 2 % of its volume), else a convex decomposition (V-HACD, coarse:
/// a rigid-body check needs the shape to a few millimetres).
fn solid(m: &Mesh) -> Vec<SharedShape> {
    let used: Vec<_> = {
        let mut seen = vec![false; m.vertices.len()];
        for t in &m.triangles {
            for &v in t {
                seen[v as usize] = true;
            }
        }
        (0..m.vertices.len())
            .filter(|&v| seen[v])
            .map(|v| to_vector(&m.vertices[v]))
            .collect()
    };
    let volume = m.volume_centroid().map_or(0.0, |v| v.0);
    if let Some(h) = SharedShape::convex_hull(&used) {
        if h.mass_properties(1.0).mass() <= volume * 1.02 {
            return vec![h];
        }
    }
    let pts: Vec<_> = m.vertices.iter().map(to_vector).collect();
    // parry's V-HACD unwraps its own hulls and panics on some voxelisations
    // ("exiting an unfinished work", seed 98's lying YCB #3): another
    // resolution voxelises differently, and the hull is the last resort.
    let decomposed = [32, 40, 24].into_iter().find_map(|resolution| {
        let params = VHACDParameters {
            resolution,
            max_convex_hulls: 16,
            ..VHACDParameters::default()
        };
        quietly_caught(|| {
            SharedShape::convex_decomposition_with_params(&pts, &m.triangles, &params)
        })
    });
    match decomposed {
        Some(shape) => vec![shape],
        None => SharedShape::convex_hull(&used).into_iter().collect(),
    }
}

thread_local! {
    /// Set while [`quietly_caught`] runs its closure on this thread.
    static CATCHING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// `f()`, or `None` when it panics, without the panic's message on stderr.
/// Every other panic, on any thread, still goes to the hook that was there
/// before.
fn quietly_caught<T>(f: impl FnOnce() -> T) -> Option<T> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let before = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !CATCHING.with(|c| c.get()) {
                before(info);
            }
        }));
    });
    CATCHING.with(|c| c.set(true));
    let out = std::panic::catch_unwind(AssertUnwindSafe(f)).ok();
    CATCHING.with(|c| c.set(false));
    out
}

/// Plays out `grasp` (world frame) on `scene` with `gripper`'s pads
/// closing at `physics.grip_force_n` each, friction `mu` everywhere.
pub fn lift(
    scene: &Scene,
    grasp: &Grasp,
    gripper: &GripperConfig,
    physics: &Physics,
    mu: f64,
) -> Lift {
    if grasp.opening_m > gripper.max_opening_m + 1e-9 {
        return Lift::failed(LiftFailure::TooWide);
    }
    let tcp = grasp.world_from_tcp();
    let half_open = grasp.opening_m / 2.0;
    let (t, hw, hd) = (
        gripper.finger_thickness_m,
        gripper.hand_width_m / 2.0,
        gripper.finger_depth_m / 2.0,
    );
    // The palm: a plate across the opening behind the pads.
    let palm_half = Vector3::new(half_open + t, hw, 0.005);
    let palm_at = Vector3::new(0.0, 0.0, -hd - palm_half.z);
    let finger_at = |side: f64| Vector3::new(side * (half_open + t / 2.0), 0.0, 0.0);
    // The hand at the grasp must be above the table (the way in is the
    // engine's to play out; the table is not, since the palm goes where
    // it is sent).
    let corners = |c: Vector3<f64>, h: Vector3<f64>| {
        (0..8).map(move |k| {
            let s = |b: usize| if k & b == 0 { -1.0 } else { 1.0 };
            tcp * Point3::from(c + Vector3::new(s(1) * h.x, s(2) * h.y, s(4) * h.z))
        })
    };
    let finger_half = Vector3::new(t / 2.0, hw, hd);
    let below = corners(palm_at, palm_half)
        .chain(corners(finger_at(-1.0), finger_half))
        .chain(corners(finger_at(1.0), finger_half))
        .any(|p| p.z < 0.0);
    if below {
        return Lift::failed(LiftFailure::Table);
    }

    let Some(Placed {
        mut bodies,
        mut colliders,
        object,
        ..
    }) = place(scene, physics, mu)
    else {
        return Lift::failed(LiftFailure::Dropped);
    };
    let mut joints = ImpulseJointSet::new();
    // The hand at its pre-grasp pose.
    let back = gripper.pregrasp_distance_m;
    let approach = tcp.rotation * Vector3::z();
    let pre = Translation3::from(-approach * back) * tcp;
    let palm = bodies.insert(RigidBodyBuilder::kinematic_position_based().pose(to_pose(&pre)));
    colliders.insert_with_parent(
        ColliderBuilder::cuboid(palm_half.x, palm_half.y, palm_half.z)
            .translation(to_vector(&Point3::from(palm_at)))
            .friction(mu),
        palm,
        &mut bodies,
    );
    let mut pads: Vec<(
        RigidBodyHandle,
        f64,
        rapier3d_f64::prelude::ImpulseJointHandle,
    )> = Vec::new();
    for side in [-1.0, 1.0] {
        let at = pre * Translation3::from(finger_at(side));
        let pad = bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(to_pose(&at))
                .gravity_scale(0.0)
                .ccd_enabled(true)
                .can_sleep(false),
        );
        colliders.insert_with_parent(
            ColliderBuilder::cuboid(finger_half.x, finger_half.y, finger_half.z)
                .mass(PAD_MASS_KG)
                .friction(mu),
            pad,
            &mut bodies,
        );
        // Open: pressed outward against the limit; closing reverses it.
        let limits = if side > 0.0 {
            [-half_open, 0.0]
        } else {
            [0.0, half_open]
        };
        let joint = PrismaticJointBuilder::new(rapier3d_f64::math::Vector::X)
            .local_anchor1(to_vector(&Point3::from(finger_at(side))))
            .local_anchor2(to_vector(&Point3::origin()))
            .limits(limits)
            .motor_velocity(side * CLOSE_SPEED, MOTOR_GAIN)
            .motor_model(MotorModel::ForceBased)
            .motor_max_force(physics.grip_force_n)
            .contacts_enabled(false);
        let h = joints.insert(palm, pad, joint, true);
        pads.push((pad, side, h));
    }

    let mut world = World::new(bodies, colliders, joints, Some(palm));
    let com_of = |w: &World| from_vector(w.bodies[object].center_of_mass());
    let turn_of = |w: &World| w.bodies[object].rotation().to_axis_angle().1.abs();
    // Settle on the table, then the way in.
    world.run(DT, &|_| pre);
    let (placed, turned) = (com_of(&world), turn_of(&world));
    world.run(0.3, &|_| pre);
    let start = com_of(&world);
    if (start - placed).norm() > UNSTABLE_M || (turn_of(&world) - turned).abs() > UNSTABLE_RAD {
        return Lift {
            rise_m: 0.0,
            pushed_m: 0.0,
            failure: Some(LiftFailure::Unstable),
        };
    }
    world.run(back / HAND_SPEED, &|s| {
        Translation3::from(-approach * back * (1.0 - s)) * tcp
    });
    let moved = com_of(&world) - start;
    let pushed_m = Vector3::new(moved.x, moved.y, 0.0).norm();
    // Close.
    for (_, side, h) in &pads {
        if let Some(j) = world.joints.get_mut(*h, true) {
            j.data
                .set_motor_velocity(JointAxis::LinX, -side * CLOSE_SPEED, MOTOR_GAIN);
        }
    }
    world.run(1.2 * half_open / CLOSE_SPEED + 0.2, &|_| tcp);
    // Lift, then hold.
    let up = |s: f64| Translation3::new(0.0, 0.0, LIFT_M * s) * tcp;
    world.run(LIFT_M / HAND_SPEED, &up);
    world.run(0.5, &|_| up(1.0));
    let rise_m = com_of(&world).z - start.z;
    Lift {
        failure: (rise_m < LIFTED_SHARE * LIFT_M).then_some(LiftFailure::Dropped),
        rise_m,
        pushed_m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::oracle::grasp_at;
    use crate::sim::Shape;

    /// A box `x × y × z` [m] standing at the origin, turned by `yaw`.
    fn boxed(x: f64, y: f64, z: f64, yaw: f64) -> Scene {
        Scene::tabletop(Shape::Box { x, y, z }, yaw)
    }

    /// From above, closing along the world's x, the TCP at `at`, fully open.
    fn from_above(at: Point3<f64>) -> Grasp {
        let g = GripperConfig::default();
        grasp_at("top_down".into(), at, Vector3::x(), -Vector3::z(), &g)
    }

    fn play(scene: &Scene, grasp: &Grasp, physics: &Physics) -> Lift {
        lift(scene, grasp, &GripperConfig::default(), physics, 0.5)
    }

    #[test]
    fn a_block_gripped_from_above_is_lifted() {
        let scene = boxed(0.05, 0.05, 0.05, 0.3);
        let r = play(
            &scene,
            &from_above(Point3::new(0.0, 0.0, 0.035)),
            &Physics::default(),
        );
        assert!(r.lifted(), "{r:?}");
        assert!(r.pushed_m < 1e-3, "{r:?}");
    }

    /// A 7.7 g block, 16 mm across and 21 mm tall, gripped with the pads
    /// reaching 6–16 mm down its sides and opened 3–10 cm: the pads close
    /// on it, not over or through it (at rapier's default tolerances they
    /// did both).
    #[test]
    fn a_light_thin_block_is_lifted_however_deep_the_pads_reach() {
        let scene = boxed(0.016, 0.046, 0.021, 0.0);
        for z in [0.025, 0.03, 0.035] {
            for opening in [0.1, 0.05, 0.03] {
                let grasp = Grasp {
                    opening_m: opening,
                    ..from_above(Point3::new(0.0, 0.0, z))
                };
                let r = play(&scene, &grasp, &Physics::default());
                assert!(r.lifted(), "TCP at {z} m, opened {opening} m: {r:?}");
            }
        }
    }

    /// A box standing on one edge falls over before the hand comes near:
    /// the lift is called off as the scene's fault.
    #[test]
    fn an_object_placed_off_its_resting_pose_is_not_judged() {
        let mut scene = Scene::table_only();
        let tilt = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.6);
        let half: Vector3<f64> = Vector3::new(0.02, 0.02, 0.03);
        let low = [-1.0, 1.0]
            .map(|s| (tilt * Vector3::new(s * half.x, 0.0, -half.z)).z)
            .into_iter()
            .fold(f64::INFINITY, f64::min);
        scene.primitives.push(Primitive::Cuboid {
            world_from_box: Isometry3::from_parts(Translation3::new(0.0, 0.0, -low), tilt),
            half,
        });
        let r = play(
            &scene,
            &from_above(Point3::new(0.0, 0.0, 0.04)),
            &Physics::default(),
        );
        assert_eq!(r.failure, Some(LiftFailure::Unstable), "{r:?}");
    }

    /// The grip force is a real limit: a 5 cm cube of 2.5 kg needs 24.5 N of
    /// friction from two 40 N pads at μ 0.5 (40 N in all), one of 5 kg 49 N.
    #[test]
    fn the_grip_force_caps_what_the_pads_carry() {
        let scene = boxed(0.05, 0.05, 0.05, 0.0);
        let grasp = from_above(Point3::new(0.0, 0.0, 0.035));
        let with = |density| Physics {
            density_kg_m3: density,
            ..Physics::default()
        };
        let light = play(&scene, &grasp, &with(20_000.0));
        let heavy = play(&scene, &grasp, &with(40_000.0));
        assert!(light.lifted(), "{light:?}");
        assert_eq!(heavy.failure, Some(LiftFailure::Dropped), "{heavy:?}");
    }

    #[test]
    fn a_grasp_beside_the_object_lifts_nothing() {
        let scene = boxed(0.04, 0.04, 0.04, 0.0);
        let r = play(
            &scene,
            &from_above(Point3::new(0.0, 0.12, 0.03)),
            &Physics::default(),
        );
        assert_eq!(r.failure, Some(LiftFailure::Dropped), "{r:?}");
        assert!(r.rise_m.abs() < 0.01, "{r:?}");
    }

    #[test]
    fn fingers_under_the_table_are_refused() {
        let scene = boxed(0.04, 0.04, 0.04, 0.0);
        let r = play(
            &scene,
            &from_above(Point3::new(0.0, 0.0, 0.01)),
            &Physics::default(),
        );
        assert_eq!(r.failure, Some(LiftFailure::Table));
    }

    /// A 4 cm ball pinched by the pads' lower edges 15 mm above its centre
    /// (contact normals 49° above level: tan 49° = 1.13) slips out at
    /// μ = 0.8; gripped at its equator it is lifted. With rapier's default
    /// friction model (four contacts, one cone and a "twist") it was lifted
    /// both ways.
    #[test]
    fn a_ball_pinched_far_above_its_equator_slips_out() {
        let r = 0.02;
        let scene = Scene::tabletop(Shape::ball(r, 16), 0.0);
        let pinch = |bottom: f64, mu: f64| {
            let grasp = Grasp {
                opening_m: 0.06,
                ..from_above(Point3::new(0.0, 0.0, bottom + 0.02))
            };
            lift(
                &scene,
                &grasp,
                &GripperConfig::default(),
                &Physics::default(),
                mu,
            )
        };
        let high = pinch(0.035, 0.8);
        assert_eq!(high.failure, Some(LiftFailure::Dropped), "{high:?}");
        let level = pinch(0.02, 0.5);
        assert!(level.lifted(), "{level:?}");
    }

    /// A 2 × 2 × 6 cm box mesh leaning 34° on one edge falls onto its long
    /// side (2 cm tall), where the lift finds it at rest; standing on its
    /// base it stays as it is.
    #[test]
    fn a_mesh_off_its_resting_pose_falls_onto_a_face() {
        let tall = Shape::Box {
            x: 0.02,
            y: 0.02,
            z: 0.06,
        }
        .to_mesh();
        let lean = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.6);
        let leaning = tall.mapped(|p| lean * p);
        let low = leaning
            .vertices
            .iter()
            .map(|p| p.z)
            .fold(f64::INFINITY, f64::min);
        let leaning = leaning.mapped(|p| Point3::new(p.x, p.y, p.z - low));
        let scene = Scene::tabletop(Shape::Mesh(std::sync::Arc::new(leaning)), 0.0);
        assert!(scene.objects_height() > 0.05);
        let rested = settle(&scene, &Physics::default());
        assert!(
            (rested.objects_height() - 0.02).abs() < 1e-3,
            "{}",
            rested.objects_height()
        );
        let (_, com) = rested.mass_properties().unwrap();
        let grasp = Grasp {
            opening_m: 0.05,
            ..from_above(Point3::new(com.x, com.y, 0.025))
        };
        let r = play(&scene, &grasp, &Physics::default());
        assert_eq!(r.failure, Some(LiftFailure::Unstable), "{r:?}");
        let r = play(&rested, &grasp, &Physics::default());
        assert_ne!(r.failure, Some(LiftFailure::Unstable), "{r:?}");
        let standing = Scene::tabletop(Shape::Mesh(std::sync::Arc::new(tall)), 0.0);
        let still = settle(&standing, &Physics::default());
        assert!((still.objects_height() - 0.06).abs() < 1e-4);
    }
}
