//! `graspd sim-bench --families`: what a robot meets, not what the planner
//! was built around. Object families (blocks and boxes 1.5–6 cm, balls
//! 3–8 cm, flat things 1–3 cm tall, irregular pebbles, non-convex
//! two-lobed shapes, the built-ins, the YCB meshes), standing and lying at a
//! random place and yaw, seen by a noisy Xtion-class camera 0.45–0.9 m away,
//! 25–80° above the table, from any azimuth. The camera moves freely (no
//! arm): the loop follows at most one next view, as a wrist camera on an arm
//! that can reach it would. Beside graspd, on the same episodes, a naive
//! baseline: top-down at the centre of the object's footprint, fully open,
//! closing across its narrow side.

use std::borrow::Cow;
use std::sync::Arc;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use serde::Serialize;

use super::bench::count;
use super::dynamics;
use super::judge::{judge_with, Bound, ExecutionError, Failure, Judgement, Physics};
use super::mesh::Mesh;
use super::oracle;
use super::{look_at, Camera, Noise, Room, Scene, Sensor, Shape};
use crate::cloud::PointCloud;
use crate::planner::approach::footprint_rectangle;
use crate::planner::config::{GripperConfig, PlannerConfig};
use crate::planner::geom::SplitMix64;
use crate::planner::{self, isolate, Grasp, Outcome};

/// The families, in the order the table prints them.
pub const FAMILIES: [&str; 11] = [
    "blocks",
    "balls",
    "flat",
    "pebbles",
    "lobed",
    "builtins",
    "ycb",
    "ycb_lying",
    "mugs",
    "toys",
    "bricks",
];

/// One family's figures.
#[derive(Debug, Clone, Serialize)]
pub struct FamilyRow {
    pub family: String,
    pub episodes: usize,
    /// graspd: held at μ = 0.5 from the first view, within two views.
    pub held_1: usize,
    pub held_2: usize,
    /// graspd answered a grasp (held or not) within two views.
    pub grasped: usize,
    /// The naive baseline, on the first view of the same episodes.
    pub baseline_held: usize,
    /// The oracle ([`oracle::first_holding`]): some grasp placed on the
    /// true object holds, and still holds [`ORACLE_MARGIN_M`] off. The
    /// family's ceiling.
    pub oracle_held: usize,
    /// Episodes graspd did not hold within two views but the baseline did.
    pub lost_to_baseline: usize,
    /// Episodes graspd did not hold within two views but the oracle did.
    pub lost_to_oracle: usize,
    /// Why graspd's episodes did not end in a held grasp, with counts.
    pub failures: Vec<(String, usize)>,
    /// Mean planner time per view [ms].
    pub plan_ms_mean: f64,
    /// graspd's answered grasps by the kind of frame they came from
    /// ([`approach_kind`]): (kind, answered, held at μ = 0.5), in
    /// [`APPROACH_KINDS`] order, kinds never answered left out.
    pub by_approach: Vec<(String, usize, usize)>,
    /// Held at each friction coefficient of [`MU_SWEEP`]: (μ, graspd
    /// within two views, the baseline). The μ = 0.5 entry is `held_2` and
    /// `baseline_held`.
    pub held_at_mu: Vec<(f64, usize, usize)>,
    /// The rigid-body check ([`dynamics::lift`] at μ = 0.5), when asked
    /// for ([`Execution::dynamics`]).
    pub lifted: Option<Lifted>,
}

/// One family's episodes played out in the rigid-body check: graspd's
/// grasp (the last view's) and the baseline's, each lifted 15 cm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Lifted {
    pub graspd: usize,
    pub baseline: usize,
    /// Episodes one of the two lifted and the other did not.
    pub only_graspd: usize,
    pub only_baseline: usize,
    /// Grasps played out (graspd's and the baseline's) …
    pub played: usize,
    /// … and those on which the check and the judge (at μ = 0.5) agree.
    pub agree_with_judge: usize,
    /// Episodes left out: the object did not rest where the scene put it
    /// ([`dynamics::LiftFailure::Unstable`]).
    pub unstable: usize,
    /// graspd's grasps played out, by the kind of frame they came from, in
    /// [`APPROACH_KINDS`] order.
    pub by_approach: [KindLifted; 5],
}

/// graspd's grasps of one kind of frame in the rigid-body check, and the
/// baseline's on the same episodes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct KindLifted {
    pub kind: &'static str,
    pub played: usize,
    pub lifted: usize,
    pub baseline_lifted: usize,
}

impl Default for Lifted {
    fn default() -> Self {
        Self {
            graspd: 0,
            baseline: 0,
            only_graspd: 0,
            only_baseline: 0,
            played: 0,
            agree_with_judge: 0,
            unstable: 0,
            by_approach: APPROACH_KINDS.map(|kind| KindLifted {
                kind,
                played: 0,
                lifted: 0,
                baseline_lifted: 0,
            }),
        }
    }
}

impl Lifted {
    /// Counts graspd's grasp from a frame of `kind`, lifted or not, beside
    /// the baseline's on the same episode.
    fn count_kind(&mut self, kind: &str, lifted: bool, baseline_lifted: bool) {
        if let Some(k) = self.by_approach.iter_mut().find(|k| k.kind == kind) {
            k.played += 1;
            k.lifted += usize::from(lifted);
            k.baseline_lifted += usize::from(baseline_lifted);
        }
    }

    fn add(&mut self, o: &Self) {
        self.graspd += o.graspd;
        self.baseline += o.baseline;
        self.only_graspd += o.only_graspd;
        self.only_baseline += o.only_baseline;
        self.played += o.played;
        self.agree_with_judge += o.agree_with_judge;
        self.unstable += o.unstable;
        for (k, ok) in self.by_approach.iter_mut().zip(&o.by_approach) {
            k.played += ok.played;
            k.lifted += ok.lifted;
            k.baseline_lifted += ok.baseline_lifted;
        }
    }
}

/// The friction coefficients `held_at_mu` counts at: whether a lead over
/// the baseline at μ = 0.5 holds on slipperier and grippier surfaces.
pub const MU_SWEEP: [f64; 6] = [0.3, 0.4, 0.5, 0.6, 0.8, 1.0];

/// How the episodes' grasps are executed and judged, the same for graspd,
/// the baseline and the oracle.
#[derive(Debug, Clone, Copy, Default)]
pub struct Execution<'a> {
    /// The arm's error.
    pub error: ExecutionError,
    /// The hand the judge and the oracle execute with where it is not the
    /// one the planner's configuration describes (a hand measured wrong,
    /// or another hand): graspd and the baseline still plan with theirs.
    pub hand: Option<&'a GripperConfig>,
    /// The judge's model of the pads and the lift.
    pub physics: Physics,
    /// Also play every grasp out in the rigid-body check
    /// ([`dynamics::lift`], with `physics`' grip and density).
    pub dynamics: bool,
    /// Let each mesh object fall to rest ([`dynamics::settle`]) before the
    /// camera looks, as an object dropped on a table lies: the generated
    /// poses of pebbles, toys and lying objects are often on a point or an
    /// edge.
    pub at_rest: bool,
    /// Episodes before this one are drawn (the same objects, poses and
    /// cameras as in a full run) but not played: one episode of a seed
    /// replays without the ones before it. The row counts the played ones.
    pub first: usize,
    /// Plan the second view as the first, not told it is the last
    /// (`next_view.enabled` left on): what a caller that does not pass
    /// `last_view` gets, a next view there lost.
    pub no_last_view: bool,
    /// Set the table in a room's corner ([`Room`]): a 0.6 m table, the
    /// floor under it and walls past two of its edges in the views.
    pub room: bool,
}

/// The kinds of frame a grasp comes from, as [`approach_kind`] names them.
pub const APPROACH_KINDS: [&str; 5] = [
    "from above",
    "tilted",
    "from the side",
    "the view's",
    "footprint fallback",
];

/// The kind of frame an approach name belongs to: `top_down*` from above,
/// `tilted_*`, `side_*`, the paper's `view*`, and the footprint fallback.
pub fn approach_kind(approach: &str) -> &'static str {
    let [above, tilted, side, view, fallback] = APPROACH_KINDS;
    match approach {
        a if a.starts_with("top_down") => above,
        a if a.starts_with("tilted") => tilted,
        a if a.starts_with("side") => side,
        a if a == planner::FOOTPRINT => fallback,
        _ => view,
    }
}

/// Adds `answered` grasps of `kind`, `held` of them held, to `by`, keeping
/// [`APPROACH_KINDS`] order.
fn tally(by: &mut Vec<(String, usize, usize)>, kind: &str, answered: usize, held: usize) {
    match by.iter_mut().find(|(k, _, _)| k == kind) {
        Some((_, a, h)) => {
            *a += answered;
            *h += held;
        }
        None => {
            by.push((kind.to_string(), answered, held));
            let order = |k: &str| APPROACH_KINDS.iter().position(|x| *x == k);
            by.sort_by_key(|(k, _, _)| order(k));
        }
    }
}

/// A closed mesh from a function giving the radius along each unit direction
/// of a UV sphere (`rings` × `segments`), centred at the origin.
fn star_mesh(rings: usize, segments: usize, radius: impl Fn(&Vector3<f64>) -> f64) -> Mesh {
    let mut vertices = vec![Point3::new(0.0, 0.0, radius(&Vector3::z()))];
    for i in 1..rings {
        let th = std::f64::consts::PI * i as f64 / rings as f64;
        for k in 0..segments {
            let ph = std::f64::consts::TAU * k as f64 / segments as f64;
            let d = Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            vertices.push(Point3::from(d * radius(&d)));
        }
    }
    vertices.push(Point3::new(0.0, 0.0, -radius(&-Vector3::z())));
    let last = vertices.len() as u32 - 1;
    let at = |i: usize, k: usize| (1 + (i - 1) * segments + k % segments) as u32;
    let mut triangles = Vec::new();
    for k in 0..segments {
        triangles.push([0, at(1, k), at(1, k + 1)]);
        triangles.push([last, at(rings - 1, k + 1), at(rings - 1, k)]);
    }
    for i in 1..rings - 1 {
        for k in 0..segments {
            triangles.push([at(i, k), at(i + 1, k), at(i + 1, k + 1)]);
            triangles.push([at(i, k), at(i + 1, k + 1), at(i, k + 1)]);
        }
    }
    Mesh::new(vertices, triangles)
}

/// An ellipsoid with semi-axes `a` whose radius is perturbed by smooth
/// random bumps of relative size `bump` (a pebble).
fn pebble(rng: &mut SplitMix64, a: Vector3<f64>, bump: f64) -> Mesh {
    let lobes: Vec<(Vector3<f64>, f64)> = (0..5)
        .map(|_| {
            let d = Vector3::new(rng.normal(), rng.normal(), rng.normal())
                .try_normalize(1e-9)
                .unwrap_or(Vector3::z());
            (d, bump * (2.0 * rng.unit() - 1.0))
        })
        .collect();
    star_mesh(12, 20, |d| {
        let e = 1.0 / ((d.x / a.x).powi(2) + (d.y / a.y).powi(2) + (d.z / a.z).powi(2)).sqrt();
        let f: f64 = lobes
            .iter()
            .map(|(l, s)| s * d.dot(l).max(0.0).powi(3))
            .sum();
        e * (1.0 + f)
    })
}

/// A hollow mug: a revolved wall `wall` thick around a cavity with a floor,
/// outer radius `r` (tapering by `taper` to the rim), height `h`, and a
/// C-shaped handle (a top bar, an outer post, a bottom bar) on its +x side.
fn mug(r: f64, h: f64, wall: f64, taper: f64, handle: [f64; 3]) -> Mesh {
    let floor = wall * 1.5;
    let top = r + taper;
    let body = Mesh::revolved(
        &[(0.0, r), (h, top), (h, top - wall), (floor, r - wall)],
        48,
    );
    let [reach, thick, span] = handle;
    let bar = reach.min(0.012);
    let z0 = h * 0.5 - span / 2.0;
    let root = r - 0.003;
    let cuboid = |x0: f64, x1: f64, za: f64, zb: f64| {
        Mesh::cuboid(
            Point3::new((x0 + x1) / 2.0, 0.0, (za + zb) / 2.0),
            Vector3::new((x1 - x0) / 2.0, thick / 2.0, (zb - za) / 2.0),
        )
    };
    body.merged(&cuboid(root, r + reach, z0 + span - bar / 1.5, z0 + span))
        .merged(&cuboid(root, r + reach, z0, z0 + bar / 1.5))
        .merged(&cuboid(r + reach - bar / 1.5, r + reach, z0, z0 + span))
}

/// A wedge (a triangular prism): a right triangle `a` × `c` in XZ, `b` deep
/// along y — one face slanted.
fn wedge(a: f64, b: f64, c: f64) -> Mesh {
    let v = [
        [0.0, 0.0, 0.0],
        [a, 0.0, 0.0],
        [0.0, 0.0, c],
        [0.0, b, 0.0],
        [a, b, 0.0],
        [0.0, b, c],
    ]
    .map(|q| Point3::new(q[0], q[1], q[2]));
    let quads = [[0, 1, 4, 3], [0, 3, 5, 2], [1, 2, 5, 4]];
    let mut t: Vec<[u32; 3]> = vec![[0, 1, 2], [3, 4, 5]];
    t.extend(
        quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]),
    );
    // Convex: wind every face so that its normal points away from the centre.
    let centre = v.iter().fold(Vector3::zeros(), |c, p| c + p.coords) / 6.0;
    for f in &mut t {
        let [a, b, c] = f.map(|i| v[i as usize].coords);
        if (b - a).cross(&(c - a)).dot(&(a - centre)) < 0.0 {
            f.swap(1, 2);
        }
    }
    Mesh::new(v.to_vec(), t)
}

fn uniform(rng: &mut SplitMix64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.unit()
}

/// A random rotation for "lying" variants: a quarter turn about x or y.
fn maybe_lying(rng: &mut SplitMix64, m: Mesh) -> Mesh {
    match rng.below(3) {
        0 => m,
        1 => {
            let r =
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
            m.mapped(|p| Point3::from(r * p.coords))
        }
        _ => {
            let r =
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
            m.mapped(|p| Point3::from(r * p.coords))
        }
    }
}

/// The YCB meshes the gripper can hold (the master chef can is wider than
/// a 0.10 m gripper opens), from `$GRASPD_DATA` or `../shared/data`.
pub fn ycb_paths() -> Vec<String> {
    let root = std::env::var("GRASPD_DATA").unwrap_or_else(|_| "../shared/data".into());
    [
        "003_cracker_box.obj",
        "004_sugar_box_textured.obj",
        "006_mustard_bottle_textured.obj",
        "021_bleach_cleanser.obj",
        "025_mug.obj",
    ]
    .iter()
    .map(|f| format!("{root}/objects/ycb/{f}"))
    .collect()
}

/// The `k`-th object of `family`, with a label.
fn object(
    family: &str,
    k: usize,
    rng: &mut SplitMix64,
    ycb: &[Shape],
) -> Result<(Shape, String), String> {
    Ok(match family {
        "blocks" => {
            let d = [0; 3].map(|_| uniform(rng, 0.015, 0.06));
            (
                Shape::Box {
                    x: d[0],
                    y: d[1],
                    z: d[2],
                },
                format!(
                    "block {:.0}×{:.0}×{:.0} mm",
                    d[0] * 1e3,
                    d[1] * 1e3,
                    d[2] * 1e3
                ),
            )
        }
        "balls" => {
            let r = uniform(rng, 0.015, 0.04);
            (Shape::ball(r, 16), format!("ball ⌀{:.0} mm", 2e3 * r))
        }
        "flat" => {
            let h = uniform(rng, 0.01, 0.03);
            if rng.below(2) == 0 {
                let (x, y) = (uniform(rng, 0.03, 0.09), uniform(rng, 0.03, 0.09));
                (
                    Shape::Box { x, y, z: h },
                    format!("flat box {:.0}×{:.0}×{:.0} mm", x * 1e3, y * 1e3, h * 1e3),
                )
            } else {
                let r = uniform(rng, 0.015, 0.045);
                (
                    Shape::Cylinder {
                        radius: r,
                        height: h,
                    },
                    format!("disc ⌀{:.0}×{:.0} mm", 2e3 * r, h * 1e3),
                )
            }
        }
        "pebbles" => {
            let a = Vector3::new(
                uniform(rng, 0.01, 0.03),
                uniform(rng, 0.01, 0.03),
                uniform(rng, 0.01, 0.04),
            );
            let m = pebble(rng, a, 0.25);
            let m = maybe_lying(rng, m);
            (
                Shape::Mesh(Arc::new(m)),
                format!(
                    "pebble {:.0}×{:.0}×{:.0} mm",
                    2e3 * a.x,
                    2e3 * a.y,
                    2e3 * a.z
                ),
            )
        }
        "lobed" => {
            // Two overlapping pebbles: a body and a head (a duck, a toy, a
            // bent brick) — non-convex.
            let body = Vector3::new(
                uniform(rng, 0.015, 0.035),
                uniform(rng, 0.012, 0.025),
                uniform(rng, 0.012, 0.03),
            );
            let head = body * uniform(rng, 0.45, 0.7);
            let off = Vector3::new(
                body.x * uniform(rng, 0.4, 0.8),
                0.0,
                body.z * uniform(rng, 0.3, 1.1),
            );
            let b = pebble(rng, body, 0.15);
            let h = pebble(rng, head, 0.15).mapped(|p| p + off);
            let m = maybe_lying(rng, b.merged(&h));
            (
                Shape::Mesh(Arc::new(m)),
                format!("lobed {:.0} mm", 2e3 * body.x),
            )
        }
        "builtins" => {
            let name = Shape::BUILTIN[k % Shape::BUILTIN.len()];
            (Shape::builtin(name).expect("built-in"), name.to_string())
        }
        "ycb" | "ycb_lying" => {
            let s = ycb
                .get(k % ycb.len().max(1))
                .ok_or("no YCB meshes loaded")?
                .clone();
            let s = if family == "ycb_lying" { s.lying() } else { s };
            (s, format!("ycb #{}", k % ycb.len()))
        }
        "mugs" => {
            let r = uniform(rng, 0.025, 0.042);
            let h = uniform(rng, 0.06, 0.11);
            let m = mug(
                r,
                h,
                uniform(rng, 0.003, 0.006),
                uniform(rng, -0.004, 0.004),
                [
                    uniform(rng, 0.018, 0.035),
                    uniform(rng, 0.008, 0.015),
                    h * uniform(rng, 0.45, 0.75),
                ],
            );
            (
                Shape::Mesh(Arc::new(m)),
                format!("mug ⌀{:.0}×{:.0} mm", 2e3 * r, h * 1e3),
            )
        }
        "toys" => {
            // A teddy (body, head, ears, arms, legs) or a duck (body, head,
            // beak), 4–11 cm: many lobes, deep concavities between them.
            let s = uniform(rng, 0.7, 1.6);
            let part = |rng: &mut SplitMix64, a: [f64; 3], at: [f64; 3]| {
                let a = Vector3::from(a) * s;
                let at = Vector3::from(at) * s;
                pebble(rng, a, 0.1).mapped(move |p| p + at)
            };
            let (m, what) = if rng.below(2) == 0 {
                let mut m = part(rng, [0.016, 0.013, 0.018], [0.0, 0.0, 0.0]);
                m = m.merged(&part(rng, [0.012, 0.012, 0.012], [0.0, 0.0, 0.028]));
                for side in [-1.0, 1.0] {
                    m = m.merged(&part(
                        rng,
                        [0.004, 0.003, 0.004],
                        [0.0, side * 0.009, 0.039],
                    ));
                    m = m.merged(&part(
                        rng,
                        [0.005, 0.012, 0.005],
                        [0.0, side * 0.017, 0.006],
                    ));
                    m = m.merged(&part(
                        rng,
                        [0.008, 0.006, 0.006],
                        [0.008, side * 0.009, -0.015],
                    ));
                }
                (m, "teddy")
            } else {
                let mut m = part(rng, [0.022, 0.015, 0.012], [0.0, 0.0, 0.0]);
                m = m.merged(&part(rng, [0.009, 0.009, 0.009], [0.014, 0.0, 0.015]));
                m = m.merged(&part(rng, [0.007, 0.004, 0.002], [0.025, 0.0, 0.013]));
                (m, "duck")
            };
            let m = if rng.below(4) == 0 {
                maybe_lying(rng, m)
            } else {
                m
            };
            (Shape::Mesh(Arc::new(m)), format!("{what} ×{s:.2}"))
        }
        "bricks" => {
            // Toy bricks: a studded brick, an L or T of two bars, a wedge.
            // Nothing under 1 cm (the smallest): a unit of 10–16 mm.
            let u = uniform(rng, 0.010, 0.016);
            match rng.below(3) {
                0 => {
                    let (nx, ny) = (1 + rng.below(4), 1 + rng.below(2));
                    let (x, y, z) = (nx as f64 * u, ny as f64 * u, u * uniform(rng, 1.0, 1.2));
                    let mut m = Mesh::cuboid(
                        Point3::new(0.0, 0.0, z / 2.0),
                        Vector3::new(x / 2.0, y / 2.0, z / 2.0),
                    );
                    for i in 0..nx {
                        for j in 0..ny {
                            let (cx, cy) = (
                                (i as f64 + 0.5) * u - x / 2.0,
                                (j as f64 + 0.5) * u - y / 2.0,
                            );
                            let stud = Mesh::revolved(&[(z, 0.3 * u), (z + 0.18 * u, 0.3 * u)], 16);
                            m = m.merged(&stud.mapped(|p| Point3::new(p.x + cx, p.y + cy, p.z)));
                        }
                    }
                    (
                        Shape::Mesh(Arc::new(maybe_lying(rng, m))),
                        format!("brick {nx}×{ny} u {:.0} mm", u * 1e3),
                    )
                }
                1 => {
                    let (l, w, z) = (u * uniform(rng, 3.0, 5.0), u, u * uniform(rng, 0.8, 2.0));
                    let bar = Mesh::cuboid(
                        Point3::new(0.0, 0.0, z / 2.0),
                        Vector3::new(l / 2.0, w / 2.0, z / 2.0),
                    );
                    let tee = rng.below(2) == 0;
                    let at = if tee { 0.0 } else { l / 2.0 - w / 2.0 };
                    let stem = Mesh::cuboid(
                        Point3::new(at, l * 0.4 + w / 2.0, z / 2.0),
                        Vector3::new(w / 2.0, l * 0.4, z / 2.0),
                    );
                    (
                        Shape::Mesh(Arc::new(bar.merged(&stem))),
                        format!("{} {:.0} mm", if tee { "T" } else { "L" }, l * 1e3),
                    )
                }
                _ => {
                    let (a, b, c) = (
                        u * uniform(rng, 2.0, 4.0),
                        u * uniform(rng, 1.5, 3.0),
                        u * uniform(rng, 1.5, 3.0),
                    );
                    (
                        Shape::Mesh(Arc::new(wedge(a, b, c))),
                        format!("wedge {:.0}×{:.0}×{:.0} mm", a * 1e3, b * 1e3, c * 1e3),
                    )
                }
            }
        }
        other => {
            return Err(format!(
                "--families: {other:?} is not one of {}",
                FAMILIES.join(", ")
            ))
        }
    })
}

/// A camera `distance` from `target` at `elevation` above the table, from `azimuth`.
pub fn camera_pose(
    target: &Point3<f64>,
    distance: f64,
    elevation: f64,
    azimuth: f64,
) -> Isometry3<f64> {
    let dir = Vector3::new(
        azimuth.cos() * elevation.cos(),
        azimuth.sin() * elevation.cos(),
        elevation.sin(),
    );
    look_at(&(target + dir * distance), target, &Vector3::z())
}

/// What a camera at `pose` sees of `scene`: in `room` where there is one.
fn seen<'a>(room: Option<&Room>, scene: &'a Scene, pose: &Isometry3<f64>) -> Cow<'a, Scene> {
    match room {
        Some(r) => Cow::Owned(r.seen_from(scene, &Point3::from(pose.translation.vector))),
        None => Cow::Borrowed(scene),
    }
}

/// The naive baseline: top-down at the centre of the isolated object's
/// footprint rectangle (least area), opened as wide as the gripper opens,
/// closing across the rectangle's short side, the fingertips a finger
/// depth below the top or just above the table, whichever is higher. A
/// robot engineer's first planner does this; a baseline closing across the
/// principal axis of the seen points, opened to the seen width, held about
/// a quarter fewer (a square's principal axes run through its corners, and
/// a side seen at a slant is wider than its points show).
pub fn naive_grasp(
    cloud: &PointCloud,
    world_from_sensor: &Isometry3<f64>,
    config: &PlannerConfig,
) -> Option<Grasp> {
    let axis = isolate::table_axis(cloud, world_from_sensor, config);
    let iso = isolate::isolate(cloud, config, axis.as_ref()).ok()?;
    let world_from_cloud = world_from_sensor * cloud.cloud_from_sensor.inverse();
    let pts: Vec<Point3<f64>> = iso.object.iter().map(|p| world_from_cloud * p).collect();
    let table = iso.table.map(|t| t.plane.transformed(&world_from_cloud))?;
    // The footprint's least-area rectangle: its centre, and its short side
    // to close across (a square's principal axes are any two directions, so
    // a PCA could close across its corners).
    let up = Vector3::z();
    let (long, centre) = footprint_rectangle(&pts, &up)?;
    // Level, as `long` is: the closing axis.
    let x = up.cross(&long);
    let span = |a: &Vector3<f64>| {
        pts.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                let t = a.dot(&p.coords);
                (lo.min(t), hi.max(t))
            })
    };
    let ((n0, n1), (l0, l1)) = (span(&x), span(&long));
    let g = &config.gripper;
    let top = pts.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
    // Table height under the centre (n·p = offset).
    let tz =
        (table.offset - table.normal.x * centre.x - table.normal.y * centre.y) / table.normal.z;
    let tip = (top + g.clearance_m - g.finger_depth_m).max(tz + config.collision.table_clearance_m);
    let tcp = Point3::new(centre.x, centre.y, tip + g.finger_depth_m / 2.0);
    Some(Grasp {
        object_width_m: n1 - n0,
        window_y_m: [l0, l1],
        ..oracle::grasp_at("top_down".into(), tcp, x, -up, g)
    })
}

/// A failure in a few words, for the table's notes.
fn failure_name(f: Failure) -> &'static str {
    match f {
        Failure::Miss => "missed",
        Failure::TooWide => "too wide",
        Failure::Table => "into the table",
        Failure::Collision => "hit the object",
        Failure::Slips => "slips",
    }
}

/// Runs `episodes` per family with `config`, seeded, seen by `sensor`
/// and executed and judged as `execution` says.
pub fn run(
    families: &[String],
    episodes: usize,
    seed: u64,
    config: &PlannerConfig,
    sensor: Sensor,
    execution: &Execution<'_>,
) -> Result<Vec<FamilyRow>, String> {
    let Execution {
        error,
        hand,
        physics,
        dynamics,
        at_rest,
        first,
        no_last_view,
        room,
    } = *execution;
    let room = room.then(Room::default);
    let actual = hand.unwrap_or(&config.gripper);
    let judge = |scene: &Scene, g: &Grasp| judge_with(scene, g, actual, &physics);
    let mut ycb = Vec::new();
    if families.iter().any(|f| f.starts_with("ycb")) {
        for p in ycb_paths() {
            ycb.push(Shape::load(&p)?);
        }
    }
    // The second view is the last: no next view is asked from it.
    let last = if no_last_view {
        config.clone()
    } else {
        config.for_last_view()
    };
    let mut rows = Vec::new();
    for family in families {
        let mut rng = SplitMix64::new(
            seed ^ family
                .bytes()
                .fold(0u64, |h, b| h.wrapping_mul(131).wrapping_add(b as u64)),
        );
        let mut row = FamilyRow {
            family: family.clone(),
            episodes: episodes.saturating_sub(first),
            held_1: 0,
            held_2: 0,
            grasped: 0,
            baseline_held: 0,
            oracle_held: 0,
            lost_to_baseline: 0,
            lost_to_oracle: 0,
            failures: Vec::new(),
            plan_ms_mean: 0.0,
            by_approach: Vec::new(),
            held_at_mu: MU_SWEEP.iter().map(|&mu| (mu, 0, 0)).collect(),
            lifted: dynamics.then(Lifted::default),
        };
        let (mut plan_ms, mut views) = (0.0, 0usize);
        for k in 0..episodes {
            let (shape, label) = object(family, k, &mut rng, &ycb)?;
            let xy = [uniform(&mut rng, 0.3, 0.5), uniform(&mut rng, -0.2, 0.2)];
            let yaw = rng.unit() * std::f64::consts::TAU;
            // Building and settling the scene draw nothing: the camera's
            // draws may come first, and a skipped episode stops after them.
            let distance = uniform(&mut rng, 0.45, 0.9);
            let elevation = uniform(&mut rng, 25.0, 80.0).to_radians();
            let azimuth = rng.unit() * std::f64::consts::TAU;
            if k < first {
                continue;
            }
            let mut scene = Scene::tabletop_at(&shape, xy, yaw);
            if let Some(r) = &room {
                scene = scene.on_room_table(r);
            }
            let mut target = Point3::new(xy[0], xy[1], scene.objects_height() / 2.0);
            if at_rest {
                scene = dynamics::settle(&scene, &physics);
                if let Some((_, com)) = scene.mass_properties() {
                    target = Point3::new(com.x, com.y, scene.objects_height() / 2.0);
                }
            }
            let camera = Camera {
                noise: Some(Noise {
                    min_range_m: 0.4,
                    ..sensor.noise(seed ^ (k as u64).wrapping_mul(0x9E37))
                }),
                ..Camera::xtion()
            };
            let mut pose = camera_pose(&target, distance, elevation, azimuth);
            let first = camera.render(&seen(room.as_ref(), &scene, &pose), &pose);
            // The arm's error, the same draw for graspd and the baseline.
            let arm = SplitMix64::new(seed ^ (k as u64).wrapping_mul(0xA24B_AED4_963E_E407));
            let oracle = oracle::first_holding(
                &scene,
                actual,
                config.collision.table_clearance_m,
                0.5,
                ORACLE_MARGIN_M,
                &physics,
            );
            row.oracle_held += usize::from(oracle.is_some());
            let mut baseline = false;
            // The two judgements the friction sweep reads.
            let (mut naive, mut ours): (Option<Judgement>, Option<Judgement>) = (None, None);
            // The grasps as executed, for the rigid-body check.
            let (mut naive_executed, mut ours_executed): (Option<Grasp>, Option<Grasp>) =
                (None, None);
            if let Some(g) = naive_grasp(&first, &pose, config) {
                let g = error.apply(&g, &mut arm.clone());
                let jn = judge(&scene, &g);
                naive = Some(jn);
                naive_executed = Some(g.clone());
                if jn.holds_at(0.5) {
                    row.baseline_held += 1;
                    baseline = true;
                } else if std::env::var_os("GRASPD_BENCH_DEBUG").is_some() {
                    let why = jn.failure.map_or("needs μ > 0.5", failure_name);
                    eprintln!(
                        "{family} #{k} {label}, naive: {why} (min μ {:.2})",
                        jn.min_mu
                    );
                }
            }
            let mut cloud = first;
            let mut view = 1;
            let held_before = row.held_2;
            loop {
                let plan = planner::plan(&cloud, &pose, if view < 2 { config } else { &last });
                plan_ms += plan.diagnostics.total_ms;
                views += 1;
                match &plan.outcome {
                    Outcome::Grasp {
                        grasp,
                        alternatives,
                    } => {
                        row.grasped += 1;
                        let executed = error.apply(grasp, &mut arm.clone());
                        let j = judge(&scene, &executed);
                        ours = Some(j);
                        ours_executed = Some(executed);
                        let kind = approach_kind(&grasp.approach);
                        tally(&mut row.by_approach, kind, 1, j.holds_at(0.5) as usize);
                        if j.holds_at(0.5) {
                            if view == 1 {
                                row.held_1 += 1;
                            }
                            row.held_2 += 1;
                        } else {
                            let why = j.failure.map_or("needs μ > 0.5", failure_name);
                            let why = if j.tip_contact {
                                format!("{why}, a pad on its tip edge only")
                            } else {
                                why.to_string()
                            };
                            if std::env::var_os("GRASPD_BENCH_DEBUG").is_some() {
                                dump(&format!("{family}_{k}_v{view}"), &cloud, &pose);
                                let hand = grasp.world_from_tcp().rotation;
                                eprintln!(
                                    "{family} #{k} {label} at {xy:.3?}: yaw {:.0}° el {:.0}° d {distance:.2} az {:.0}°, view {view}: {why} (score {:.3}, min μ {:.2} by {}, contacts {:.3} m apart, opening {:.3} m, grasp at {:.3?}, closing {:.2?}, approach {:.2?}); object extent {:?}; {}",
                                    yaw.to_degrees(),
                                    elevation.to_degrees(),
                                    azimuth.to_degrees(),
                                    grasp.score,
                                    j.min_mu,
                                    j.bound.map_or("-", Bound::as_str),
                                    j.contact_width_m,
                                    grasp.opening_m,
                                    Vector3::from(grasp.position) - target.coords,
                                    hand * Vector3::x(),
                                    hand * Vector3::z(),
                                    plan.object.as_ref().map(|o| o.extent_m),
                                    plan.reason
                                );
                                // What the ranking passed over: each alternative judged.
                                for (i, alt) in alternatives.iter().enumerate() {
                                    let ja = judge(&scene, &error.apply(alt, &mut arm.clone()));
                                    eprintln!(
                                        "  alternative {} {} (score {:.3}, δ {:.3}): {} (min μ {:.2})",
                                        i + 1,
                                        alt.approach,
                                        alt.score,
                                        alt.delta_rad,
                                        if ja.holds_at(0.5) {
                                            "holds"
                                        } else {
                                            ja.failure.map_or("needs μ > 0.5", failure_name)
                                        },
                                        ja.min_mu
                                    );
                                }
                            }
                            count(
                                &mut row.failures,
                                format!("grasp {why} ({})", grasp.approach),
                            );
                        }
                    }
                    Outcome::NextView { next_view } if view < 2 => {
                        // The first candidate view whose camera stays above the table.
                        let next = next_view
                            .candidates()
                            .find(|p| p.translation.vector.z > 0.1);
                        if let Some(p) = next {
                            pose = p;
                            cloud = camera.render(&seen(room.as_ref(), &scene, &pose), &pose);
                            view += 1;
                            continue;
                        }
                        count(&mut row.failures, "next view below the table".into());
                    }
                    other => {
                        if std::env::var_os("GRASPD_BENCH_DEBUG").is_some() {
                            dump(&format!("{family}_{k}_v{view}"), &cloud, &pose);
                            eprintln!(
                                "{family} #{k} {label} at {xy:.3?}: yaw {:.0}° el {:.0}° d {distance:.2} az {:.0}°, view {view}: {}: {}",
                                yaw.to_degrees(),
                                elevation.to_degrees(),
                                azimuth.to_degrees(),
                                other.name(),
                                plan.reason
                            );
                        }
                        count(&mut row.failures, other.name().replace('_', " "));
                    }
                }
                break;
            }
            if let Some(l) = &mut row.lifted {
                let play = |g: &Option<Grasp>| {
                    g.as_ref()
                        .map(|g| dynamics::lift(&scene, g, actual, &physics, 0.5))
                };
                let (a, b) = (play(&ours_executed), play(&naive_executed));
                let unstable = |r: &Option<dynamics::Lift>| {
                    r.is_some_and(|r| r.failure == Some(dynamics::LiftFailure::Unstable))
                };
                if unstable(&a) || unstable(&b) {
                    l.unstable += 1;
                } else {
                    for (r, j) in [(&a, &ours), (&b, &naive)] {
                        if let Some(r) = r {
                            l.played += 1;
                            let held = j.is_some_and(|j| j.holds_at(0.5));
                            l.agree_with_judge += usize::from(held == r.lifted());
                        }
                    }
                    let (played_a, played_b) = (a, b);
                    let (a, b) = (a.is_some_and(|r| r.lifted()), b.is_some_and(|r| r.lifted()));
                    if let (Some(g), Some(_)) = (&ours_executed, played_a) {
                        l.count_kind(approach_kind(&g.approach), a, b);
                    }
                    l.graspd += usize::from(a);
                    l.baseline += usize::from(b);
                    l.only_graspd += usize::from(a && !b);
                    l.only_baseline += usize::from(b && !a);
                    if a != b && std::env::var_os("GRASPD_BENCH_DEBUG").is_some() {
                        eprintln!(
                            "{family} #{k} {label}: the rigid-body check lifted {} (graspd's {:?}: {}, the baseline's {:?}: {})",
                            if a { "graspd's only" } else { "the baseline's only" },
                            ours_executed.as_ref().map(|g| &g.approach),
                            played_a.map_or("none".into(), |r| r.describe()),
                            naive_executed.as_ref().map(|g| &g.approach),
                            played_b.map_or("none".into(), |r| r.describe()),
                        );
                        for (who, g, j) in [
                            ("graspd", &ours_executed, &ours),
                            ("baseline", &naive_executed, &naive),
                        ] {
                            if let (Some(g), Some(j)) = (g, j) {
                                let hand = g.world_from_tcp().rotation;
                                eprintln!(
                                    "  {who}: at {:.3?} from the target {:.3?}, closing {:.2?}, approach {:.2?}, opening {:.3} m; judge min μ {:.2} ({:?})",
                                    Vector3::from(g.position) - target.coords,
                                    target,
                                    hand * Vector3::x(),
                                    hand * Vector3::z(),
                                    g.opening_m,
                                    j.min_mu,
                                    j.failure
                                );
                            }
                        }
                    }
                }
            }
            for (mu, held, baseline_held) in &mut row.held_at_mu {
                *held += usize::from(ours.is_some_and(|j| j.holds_at(*mu)));
                *baseline_held += usize::from(naive.is_some_and(|j| j.holds_at(*mu)));
            }
            if row.held_2 == held_before {
                row.lost_to_baseline += usize::from(baseline);
                row.lost_to_oracle += usize::from(oracle.is_some());
                if let (Some(o), true) = (&oracle, std::env::var_os("GRASPD_BENCH_DEBUG").is_some())
                {
                    let r = o.world_from_tcp().rotation;
                    eprintln!(
                        "{family} #{k} {label}: lost, {} held (at {:.3?}, closing {:.2?})",
                        o.approach,
                        Vector3::from(o.position) - target.coords,
                        r * Vector3::x()
                    );
                }
            }
        }
        row.plan_ms_mean = plan_ms / views.max(1) as f64;
        rows.push(row);
    }
    Ok(rows)
}

/// With `GRASPD_BENCH_DUMP=DIR` (beside `GRASPD_BENCH_DEBUG`), a failing
/// view's cloud as `DIR/NAME.pcd` in the sensor frame, as a camera driver
/// writes it, and the pose to plan it with: `graspd plan DIR/NAME.pcd
/// --world-from-sensor $(cat DIR/NAME.pose) --svg …`.
fn dump(name: &str, cloud: &PointCloud, world_from_sensor: &Isometry3<f64>) {
    let Some(dir) = std::env::var_os("GRASPD_BENCH_DUMP") else {
        return;
    };
    let mut out = format!(
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {}\nHEIGHT {}\nPOINTS {}\nDATA ascii\n",
        cloud.width,
        cloud.height,
        cloud.points.len()
    );
    for p in &cloud.points {
        out.push_str(&format!("{} {} {}\n", p[0], p[1], p[2]));
    }
    let t = world_from_sensor.translation.vector;
    let q = world_from_sensor.rotation;
    let pose = format!("{},{},{},{},{},{},{}", t.x, t.y, t.z, q.i, q.j, q.k, q.w);
    let dir = std::path::Path::new(&dir);
    let written = std::fs::write(dir.join(format!("{name}.pcd")), out)
        .and_then(|()| std::fs::write(dir.join(format!("{name}.pose")), pose));
    if let Err(e) = written {
        eprintln!("cannot dump {name} to {}: {e}", dir.display());
    }
}

/// How far the oracle's grasp must hold when moved along its closing axis
/// and its pads' span [m]: the arm error's σ, so that the ceiling is not a
/// grasp only a perfectly placed hand makes (a box 2 mm a side narrower
/// than the opening).
const ORACLE_MARGIN_M: f64 = 0.003;

/// The per-family table, graspd beside the naive baseline and the oracle,
/// with the episodes graspd lost that either held.
pub fn table(rows: &[FamilyRow]) -> String {
    let pct = |n: usize, d: usize| 100.0 * n as f64 / d.max(1) as f64;
    let mut s = String::from(
        "| family | episodes | graspd held at μ=0.5, 1 view | … within 2 views | naive top-down baseline | oracle | graspd lost, baseline held | graspd lost, oracle held | plan [ms/view] |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    let (mut e, mut h, mut b, mut o, mut lb, mut lo) = (0, 0, 0, 0, 0, 0);
    for r in rows {
        s += &format!(
            "| {} | {} | {} ({:.0} %) | {} ({:.0} %) | {} ({:.0} %) | {} ({:.0} %) | {} | {} | {:.2} |\n",
            r.family,
            r.episodes,
            r.held_1,
            pct(r.held_1, r.episodes),
            r.held_2,
            pct(r.held_2, r.episodes),
            r.baseline_held,
            pct(r.baseline_held, r.episodes),
            r.oracle_held,
            pct(r.oracle_held, r.episodes),
            r.lost_to_baseline,
            r.lost_to_oracle,
            r.plan_ms_mean
        );
        e += r.episodes;
        h += r.held_2;
        b += r.baseline_held;
        o += r.oracle_held;
        lb += r.lost_to_baseline;
        lo += r.lost_to_oracle;
    }
    s += &format!(
        "| **all** | {e} | | {h} ({:.0} %) | {b} ({:.0} %) | {o} ({:.0} %) | {lb} | {lo} | |\n",
        pct(h, e),
        pct(b, e),
        pct(o, e)
    );
    s
}

/// graspd's answered grasps held / answered per family and kind of frame:
/// where the grasps come from, and which kind holds less.
pub fn approach_table(rows: &[FamilyRow]) -> String {
    let mut s = String::from("| family |");
    for kind in APPROACH_KINDS {
        s += &format!(" {kind} |");
    }
    s += "\n|---|";
    s += &"---|".repeat(APPROACH_KINDS.len());
    s.push('\n');
    let mut all = Vec::new();
    for r in rows {
        for (kind, answered, held) in &r.by_approach {
            tally(&mut all, kind, *answered, *held);
        }
    }
    let mut line = |name: &str, by: &[(String, usize, usize)]| {
        s += &format!("| {name} |");
        for kind in APPROACH_KINDS {
            s += &match by.iter().find(|(k, _, _)| k == kind) {
                Some((_, answered, held)) => format!(" {held} / {answered} |"),
                None => " |".to_string(),
            };
        }
        s.push('\n');
    };
    for r in rows {
        line(&r.family, &r.by_approach);
    }
    line("**all**", &all);
    s
}

/// Runs of the same families on several seeds, summed per family (in the
/// order the families first appear); the mean plan time is weighted by
/// episodes, the failures summed by kind.
pub fn merge(runs: &[Vec<FamilyRow>]) -> Vec<FamilyRow> {
    let mut out: Vec<FamilyRow> = Vec::new();
    for r in runs.iter().flatten() {
        let Some(m) = out.iter_mut().find(|m| m.family == r.family) else {
            out.push(r.clone());
            continue;
        };
        let episodes = m.episodes + r.episodes;
        m.plan_ms_mean = (m.plan_ms_mean * m.episodes as f64 + r.plan_ms_mean * r.episodes as f64)
            / episodes.max(1) as f64;
        m.episodes = episodes;
        m.held_1 += r.held_1;
        m.held_2 += r.held_2;
        m.grasped += r.grasped;
        m.baseline_held += r.baseline_held;
        m.oracle_held += r.oracle_held;
        m.lost_to_baseline += r.lost_to_baseline;
        m.lost_to_oracle += r.lost_to_oracle;
        for (why, n) in &r.failures {
            match m.failures.iter_mut().find(|(w, _)| w == why) {
                Some((_, k)) => *k += n,
                None => m.failures.push((why.clone(), *n)),
            }
        }
        for (kind, answered, held) in &r.by_approach {
            tally(&mut m.by_approach, kind, *answered, *held);
        }
        for (sum, add) in m.held_at_mu.iter_mut().zip(&r.held_at_mu) {
            sum.1 += add.1;
            sum.2 += add.2;
        }
        if let (Some(sum), Some(add)) = (&mut m.lifted, &r.lifted) {
            sum.add(add);
        }
    }
    out
}

/// graspd held within two views / the baseline's held per family at each
/// friction coefficient of [`MU_SWEEP`], with the sums.
pub fn mu_table(rows: &[FamilyRow]) -> String {
    let mut s = String::from("| family |");
    for mu in MU_SWEEP {
        s += &format!(" μ = {mu:.1} |");
    }
    s += "\n|---|";
    s += &"---|".repeat(MU_SWEEP.len());
    s.push('\n');
    let mut all = vec![(0, 0); MU_SWEEP.len()];
    for r in rows {
        s += &format!("| {} |", r.family);
        for (k, (_, held, baseline)) in r.held_at_mu.iter().enumerate() {
            s += &format!(" {held} / {baseline} |");
            all[k].0 += held;
            all[k].1 += baseline;
        }
        s.push('\n');
    }
    s += "| **all** |";
    for (held, baseline) in all {
        s += &format!(" {held} / {baseline} |");
    }
    s.push('\n');
    s
}

/// The rigid-body check per family: lifted by graspd and by the
/// baseline, the episodes only one lifted, and how often the check agrees
/// with the judge; empty when the check was not run.
pub fn lifted_table(rows: &[FamilyRow]) -> String {
    if rows.iter().all(|r| r.lifted.is_none()) {
        return String::new();
    }
    let mut s = String::from(
        "| family | graspd lifted | baseline lifted | only graspd | only baseline | sign test p | agrees with the judge | left out: not at rest |\n|---|---|---|---|---|---|---|---|\n",
    );
    let mut all = Lifted::default();
    let line = |name: &str, l: &Lifted, n: usize| {
        let n = n - l.unstable;
        format!(
            "| {name} | {} / {n} | {} / {n} | {} | {} | {:.2} | {} / {} | {} |\n",
            l.graspd,
            l.baseline,
            l.only_graspd,
            l.only_baseline,
            sign_test_p(l.only_graspd, l.only_baseline),
            l.agree_with_judge,
            l.played,
            l.unstable
        )
    };
    let mut episodes = 0;
    for r in rows {
        let Some(l) = &r.lifted else { continue };
        s += &line(&r.family, l, r.episodes);
        all.add(l);
        episodes += r.episodes;
    }
    s += &line("**all**", &all, episodes);
    s += "\ngraspd's grasps lifted / played, by the frame they came from (the baseline's lifted on the same episodes):\n\n| family |";
    for kind in APPROACH_KINDS {
        s += &format!(" {kind} |");
    }
    s += "\n|---|";
    s += &"---|".repeat(APPROACH_KINDS.len());
    s.push('\n');
    let kinds = |name: &str, l: &Lifted| {
        let mut s = format!("| {name} |");
        for k in &l.by_approach {
            s += &if k.played == 0 {
                " |".to_string()
            } else {
                format!(" {} / {} ({}) |", k.lifted, k.played, k.baseline_lifted)
            };
        }
        s + "\n"
    };
    for r in rows {
        if let Some(l) = &r.lifted {
            s += &kinds(&r.family, l);
        }
    }
    s += &kinds("**all**", &all);
    s
}

/// Held within two views / the baseline's held, per family and seed, with
/// the sums: one seed's 100 episodes move a family by a few, so whether
/// graspd is below the baseline is read over several.
pub fn seeds_table(seeds: &[u64], runs: &[Vec<FamilyRow>]) -> String {
    let mut s = String::from("| family |");
    for seed in seeds {
        s += &format!(" seed {seed} |");
    }
    s += " all seeds | graspd lost, baseline held | baseline lost, graspd held | sign test p |\n|---|";
    s += &"---|".repeat(seeds.len() + 4);
    s.push('\n');
    let cell = |rows: &[FamilyRow], family: Option<&str>| {
        let (h, b) = rows
            .iter()
            .filter(|r| family.is_none_or(|f| r.family == f))
            .fold((0, 0), |(h, b), r| (h + r.held_2, b + r.baseline_held));
        format!("{h} / {b}")
    };
    let merged = merge(runs);
    for m in &merged {
        s += &format!("| {} |", m.family);
        for rows in runs {
            s += &format!(" {} |", cell(rows, Some(&m.family)));
        }
        let won = won_from_baseline(m);
        s += &format!(
            " **{}** / {} | {} | {won} | {:.2} |\n",
            m.held_2,
            m.baseline_held,
            m.lost_to_baseline,
            sign_test_p(m.lost_to_baseline, won)
        );
    }
    s += "| **all** |";
    for rows in runs {
        s += &format!(" {} |", cell(rows, None));
    }
    let (h, b, l, w) = merged.iter().fold((0, 0, 0, 0), |(h, b, l, w), m| {
        (
            h + m.held_2,
            b + m.baseline_held,
            l + m.lost_to_baseline,
            w + won_from_baseline(m),
        )
    });
    s += &format!(" **{h}** / {b} | {l} | {w} | {:.2} |\n", sign_test_p(l, w));
    s
}

/// The episodes the baseline lost and graspd held: graspd's held, less
/// those both held (the baseline's held, less those graspd lost).
fn won_from_baseline(r: &FamilyRow) -> usize {
    (r.held_2 + r.lost_to_baseline).saturating_sub(r.baseline_held)
}

/// The exact two-sided sign test on paired episodes: the chance, were
/// graspd and the baseline equally good on the episodes where one of them
/// failed, of a split at least as uneven as `a` against `b` (1 with no
/// such episodes). A family a few episodes under the baseline with p near
/// 1 is not shown to be worse; one with p under 0.05 is.
fn sign_test_p(a: usize, b: usize) -> f64 {
    let n = a + b;
    let k = a.min(b);
    // ln C(n, i) − n ln 2, summed as probabilities for i = 0..=k.
    let mut ln_c = 0.0f64;
    let mut tail = 0.0;
    for i in 0..=k {
        if i > 0 {
            ln_c += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        tail += (ln_c - n as f64 * std::f64::consts::LN_2).exp();
    }
    (2.0 * tail).min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::judge::judge;

    #[test]
    fn the_sign_test_reads_even_splits_as_chance_and_lopsided_ones_as_not() {
        assert_eq!(sign_test_p(0, 0), 1.0);
        assert_eq!(sign_test_p(3, 3), 1.0);
        // 0 against 5: 2 / 32.
        assert!((sign_test_p(0, 5) - 0.0625).abs() < 1e-12);
        assert!((sign_test_p(5, 0) - 0.0625).abs() < 1e-12);
        // 1 against 9: 2 × 11 / 1024.
        assert!((sign_test_p(9, 1) - 22.0 / 1024.0).abs() < 1e-12);
        // 12 against 6 (pebbles over ten seeds): not shown to differ.
        let p = sign_test_p(12, 6);
        assert!((0.2..0.3).contains(&p), "{p}");
        // Large counts do not underflow: 500 against 500, 450 against 550.
        assert!((sign_test_p(500, 500) - 1.0).abs() < 1e-9);
        assert!(sign_test_p(450, 550) < 0.01);
    }

    #[test]
    fn approach_names_fall_into_their_kinds() {
        for (name, kind) in [
            ("top_down", "from above"),
            ("top_down_rect_turned", "from above"),
            ("tilted_62_face3", "tilted"),
            ("side_face0", "from the side"),
            ("view", "the view's"),
            ("view_turned", "the view's"),
            (planner::FOOTPRINT, "footprint fallback"),
        ] {
            assert_eq!(approach_kind(name), kind, "{name}");
        }
        let mut t = Vec::new();
        tally(&mut t, "tilted", 2, 1);
        tally(&mut t, "from above", 3, 3);
        tally(&mut t, "tilted", 1, 0);
        assert_eq!(
            t,
            vec![
                ("from above".to_string(), 3, 3),
                ("tilted".to_string(), 3, 1)
            ]
        );
    }

    #[test]
    fn an_arm_far_off_holds_fewer_blocks_and_the_same_error_repeats() {
        let blocks = ["blocks".to_string()];
        let config = PlannerConfig::default();
        let run = |error| {
            let execution = Execution {
                error,
                ..Execution::default()
            };
            run(&blocks, 8, 3, &config, Sensor::Kinect, &execution).unwrap()
        };
        let exact = run(ExecutionError::default());
        assert!(exact[0].held_2 >= 7, "{:?}", exact[0]);
        // Every block is within the gripper's reach: the oracle holds all,
        // and what graspd lost it lost to the oracle.
        assert_eq!(exact[0].oracle_held, 8, "{:?}", exact[0]);
        assert_eq!(exact[0].lost_to_oracle, 8 - exact[0].held_2);
        // 15 mm and 10° (σ per axis) is far more than any grasp of a
        // 1.5–6 cm block survives every time.
        let far = ExecutionError {
            position_m: 0.015,
            angle_rad: 10f64.to_radians(),
        };
        let off = run(far);
        assert!(
            off[0].held_2 < exact[0].held_2,
            "{:?} vs {:?}",
            off[0],
            exact[0]
        );
        assert!(off[0].baseline_held <= exact[0].baseline_held);
        // The same episodes (the error has its own random stream): graspd
        // answers as often, and a second run draws the same errors.
        assert_eq!(off[0].grasped, exact[0].grasped);
        let again = run(far);
        assert_eq!(
            (again[0].held_2, again[0].baseline_held),
            (off[0].held_2, off[0].baseline_held)
        );
    }

    #[test]
    fn the_friction_sweep_counts_the_table_at_one_half_and_grows_with_mu() {
        let run = |physics| {
            let execution = Execution {
                physics,
                ..Execution::default()
            };
            let rows = run(
                &["pebbles".to_string()],
                12,
                1,
                &PlannerConfig::default(),
                Sensor::Kinect,
                &execution,
            )
            .unwrap();
            rows[0].clone()
        };
        let r = run(Physics::default());
        let at = |r: &FamilyRow, mu: f64| *r.held_at_mu.iter().find(|e| e.0 == mu).unwrap();
        assert_eq!(at(&r, 0.5), (0.5, r.held_2, r.baseline_held), "{r:?}");
        for pair in r.held_at_mu.windows(2) {
            assert!(pair[0].1 <= pair[1].1 && pair[0].2 <= pair[1].2, "{r:?}");
        }
        // A grip of 0.1 N a pad lifts at most 6 g at μ = 0.3 (0.3 × 0.2 N):
        // a pebble 2–6 cm across is 2–60 g at 500 kg/m³, so fewer are held.
        let weak = run(Physics {
            grip_force_n: 0.1,
            ..Physics::default()
        });
        assert_eq!(weak.grasped, r.grasped, "the same plans: {weak:?}");
        assert!(at(&weak, 0.3).1 < at(&r, 0.3).1, "{weak:?} vs {r:?}");
        assert!(at(&weak, 0.3).2 <= at(&r, 0.3).2, "{weak:?} vs {r:?}");
        let table = mu_table(std::slice::from_ref(&r));
        assert!(
            table.contains(&format!(
                "| pebbles | {} / {} |",
                at(&r, 0.3).1,
                at(&r, 0.3).2
            )),
            "{table}"
        );
    }

    /// Episodes of `family` (seed 1) held within two views with an arm
    /// 3 mm / 1.5° off (σ), the error of the benchmark's `--execution-error 3,1.5`.
    fn held_under_arm_error(family: &str, episodes: usize, config: &PlannerConfig) -> usize {
        let error = ExecutionError {
            position_m: 0.003,
            angle_rad: 1.5f64.to_radians(),
        };
        run(
            &[family.to_string()],
            episodes,
            1,
            config,
            Sensor::Kinect,
            &Execution {
                error,
                ..Execution::default()
            },
        )
        .unwrap()[0]
            .held_2
    }

    #[test]
    fn the_stricter_contact_tilt_on_the_table_holds_more_toys_at_rest() {
        // Teddies at rest lie 1.5–6 cm tall, their lobes gripped on the
        // upper flanks by pads that cannot go lower than the table's
        // clearance; the stricter limit there refuses those contacts.
        let held = |config: &PlannerConfig| {
            run(
                &["toys".to_string()],
                30,
                95,
                config,
                Sensor::Kinect,
                &Execution {
                    at_rest: true,
                    ..Execution::default()
                },
            )
            .unwrap()[0]
                .held_2
        };
        let mut off = PlannerConfig::default();
        off.approach.max_contact_tilt_at_table_rad = off.approach.max_contact_tilt_rad;
        let (with, without) = (held(&PlannerConfig::default()), held(&off));
        assert!(
            with > without,
            "{with} held with the limit, {without} without"
        );
    }

    #[test]
    fn a_teddy_asked_again_for_a_view_is_grasped_once_its_second_view_is_the_last() {
        // Seed 117, the harsh sensor, at rest, toys #62: a teddy ×0.81
        // seen from 74° above, whose windows are not parallel from either
        // view. Planned as a first view, the second asks for a third and
        // the episode is lost; told it is the last, the planner answers the
        // footprint fallback, which the judge holds.
        let row = |no_last_view| {
            let execution = Execution {
                at_rest: true,
                first: 62,
                no_last_view,
                ..Execution::default()
            };
            let config = PlannerConfig::default();
            run(
                &["toys".to_string()],
                63,
                117,
                &config,
                Sensor::Harsh,
                &execution,
            )
            .unwrap()[0]
                .clone()
        };
        let (told, untold) = (row(false), row(true));
        assert_eq!(untold.grasped, 0, "{:?}", untold.failures);
        assert!(
            untold.failures.iter().any(|(why, _)| why == "next view"),
            "{:?}",
            untold.failures
        );
        assert_eq!(told.grasped, 1, "{:?}", told.failures);
        assert_eq!(told.held_2, 1, "{:?}", told.failures);
        assert_eq!(told.held_1, 0);
    }

    #[test]
    fn episodes_replayed_from_a_later_one_are_those_the_full_run_played() {
        // Eight built-ins in two halves, the second replayed from episode 4:
        // the same objects, poses and cameras, so the same answers.
        let config = PlannerConfig::default();
        let rows = |episodes: usize, first: usize| {
            let execution = Execution {
                first,
                ..Execution::default()
            };
            run(
                &["builtins".to_string()],
                episodes,
                7,
                &config,
                Sensor::Kinect,
                &execution,
            )
            .unwrap()
            .remove(0)
        };
        let (full, head, tail) = (rows(8, 0), rows(4, 0), rows(8, 4));
        assert_eq!((head.episodes, tail.episodes), (4, 4));
        // The halves summed as `--seeds` sums runs.
        let split = merge(&[vec![head], vec![tail]]).remove(0);
        let kinds = |r: &FamilyRow| {
            let mut k = r.by_approach.clone();
            k.sort();
            k
        };
        let whole = kinds(&full);
        assert_eq!(kinds(&split), whole);
        assert!(
            whole.len() >= 2,
            "one kind of frame tells little: {whole:?}"
        );
        let counts = |r: &FamilyRow| (r.held_2, r.baseline_held, r.oracle_held, r.grasped);
        assert_eq!(counts(&split), counts(&full));
    }

    #[test]
    fn the_tilt_angle_weight_grasps_lying_ycb_from_above_where_a_slight_tilt_dropped() {
        // Three episodes of seed 87 at rest (the lying mug, #44, and the
        // lying mustard bottle, #67 and #87), each replayed alone: without
        // the weight per radian of tilt each was answered from a frame
        // tilted 9–18° whose grasp the rigid-body check dropped, where the
        // baseline's from above lifted (the twenty-sixth round).
        let play = |k: usize, config: &PlannerConfig| {
            let row = run(
                &["ycb_lying".to_string()],
                k + 1,
                87,
                config,
                Sensor::Kinect,
                &Execution {
                    at_rest: true,
                    dynamics: true,
                    first: k,
                    ..Execution::default()
                },
            )
            .unwrap()
            .remove(0);
            assert_eq!(row.episodes, 1);
            let lifted = row.lifted.expect("the check ran");
            let kind = lifted.by_approach.iter().find(|a| a.played == 1);
            (kind.map(|a| a.kind), lifted.graspd, lifted.baseline)
        };
        let mut without = PlannerConfig::default();
        without.approach.low_tilt_angle_weight = 0.0;
        for k in [44, 67, 87] {
            assert_eq!(
                play(k, &PlannerConfig::default()),
                (Some("from above"), 1, 1),
                "episode {k}"
            );
            assert_eq!(play(k, &without), (Some("tilted"), 0, 1), "episode {k}");
        }
    }

    #[test]
    fn ranking_by_table_clearance_keeps_more_small_toys_under_arm_error() {
        // Ducks and teddies 4–11 cm, some 2 cm tall: tilted frames put a
        // fingertip corner lowest, and an arm 3 mm / 1.5° off (σ) puts it
        // into the table; ranking by the lowest corner's height prefers
        // the grasps that stay clear.
        // The stricter contact-tilt limit on the table's clearance is held
        // off in both, so that only the table term differs: it refuses
        // some of the same low grasps the term ranks down. So are the
        // weights on tilted frames for low objects: with the 1 − cos one
        // on, these 40 toys are held 34 times with the table term and 34
        // without (the twenty-fourth round).
        let mut base = PlannerConfig::default();
        base.approach.max_contact_tilt_at_table_rad = base.approach.max_contact_tilt_rad;
        base.approach.low_tilt_weight_rad = 0.0;
        base.approach.low_tilt_angle_weight = 0.0;
        let mut flat = base.clone();
        flat.approach.table_weight_rad = 0.0;
        let with = held_under_arm_error("toys", 40, &base);
        let without = held_under_arm_error("toys", 40, &flat);
        assert!(
            with > without,
            "{with} held with the table term, {without} without"
        );
    }

    #[test]
    fn the_naive_baseline_closes_across_a_turned_square_block_not_its_corners() {
        // A 4 × 4 cm block: its footprint's principal axes are any two
        // directions, and a view from one side leans them towards the diagonal.
        let g = PlannerConfig::default();
        for yaw in [20f64, 45.0, 70.0] {
            let scene = Scene::tabletop_at(
                &Shape::Box {
                    x: 0.04,
                    y: 0.04,
                    z: 0.03,
                },
                [0.4, 0.0],
                yaw.to_radians(),
            );
            let target = Point3::new(0.4, 0.0, 0.015);
            let pose = camera_pose(&target, 0.6, 45f64.to_radians(), 1.0);
            let cloud = Camera::xtion().render(&scene, &pose);
            let grasp = naive_grasp(&cloud, &pose, &g).expect("a grasp");
            let x = grasp.world_from_tcp().rotation * Vector3::x();
            // Square to a face: the closing axis at yaw or yaw + 90°.
            let off = (x.y.atan2(x.x) - yaw.to_radians()).rem_euclid(std::f64::consts::FRAC_PI_2);
            let off = off.min(std::f64::consts::FRAC_PI_2 - off);
            assert!(
                off < 3f64.to_radians(),
                "yaw {yaw}°: {:.1}° off a face",
                off.to_degrees()
            );
            assert_eq!(grasp.opening_m, g.gripper.max_opening_m);
            assert!(
                judge(&scene, &grasp, &g.gripper).holds_at(0.5),
                "yaw {yaw}°"
            );
        }
    }

    /// Bricks of seed 1 held within two views, episodes 0..=68, exact arm.
    fn bricks_held(config: &PlannerConfig) -> usize {
        run(
            &["bricks".to_string()],
            69,
            1,
            config,
            Sensor::Kinect,
            &Execution::default(),
        )
        .unwrap()[0]
            .held_2
    }

    #[test]
    fn the_object_rise_limit_keeps_a_one_centimetre_brick_seen_from_low() {
        // Episode 68 is an L brick 1 cm tall seen from 27° at 0.79 m: its top
        // clears the table margin by 3–4 mm. The default limit keeps it (and
        // costs no brick before it); a 4 mm limit loses it as no_object.
        let off = {
            let mut c = PlannerConfig::default();
            c.isolate.min_object_rise_m = 0.0;
            bricks_held(&c)
        };
        let strict = {
            let mut c = PlannerConfig::default();
            c.isolate.min_object_rise_m = 0.004;
            bricks_held(&c)
        };
        let default = bricks_held(&PlannerConfig::default());
        assert_eq!(default, off, "the default limit lost a brick");
        assert!(
            strict < default,
            "{strict} held at 4 mm, {default} at the default"
        );
    }

    #[test]
    fn ranking_by_free_room_keeps_more_mugs_under_arm_error() {
        // A mug's handle stands a finger's thickness beside many grips
        // that clear it as planned; an arm 3 mm / 1.5° off (σ) lands the
        // finger on it. Ranking by the room around the fingers prefers
        // the grips with space to spare. The weights on tilted frames for
        // low objects are off in both: with the 1 − cos one on, these 100
        // mugs are held 96 times with the room term and 96 without (the
        // twenty-fourth round), with the angle's too (the twenty-sixth), so
        // the room term is measured on its own here.
        let mut base = PlannerConfig::default();
        base.approach.low_tilt_weight_rad = 0.0;
        base.approach.low_tilt_angle_weight = 0.0;
        let mut cramped = base.clone();
        cramped.approach.room_weight_rad = 0.0;
        let with = held_under_arm_error("mugs", 100, &base);
        let without = held_under_arm_error("mugs", 100, &cramped);
        assert!(
            with > without,
            "{with} held with the room term, {without} without"
        );
    }

    #[test]
    fn a_mug_is_hollow_with_a_floor_and_a_handle_with_a_hole() {
        let (r, h, wall) = (0.04, 0.09, 0.005);
        let m = mug(r, h, wall, 0.0, [0.03, 0.01, 0.05]);
        let down = -Vector3::z();
        // Down the axis: through the opening to the floor, 1.5 walls up.
        let (t, n) = m.cast(&Point3::new(0.0, 0.0, 0.2), &down).expect("floor");
        assert!((0.2 - t - 1.5 * wall).abs() < 1e-9, "floor at {}", 0.2 - t);
        assert!(n.z > 0.99);
        // Down through the wall: its rim, at the top.
        let (t, _) = m
            .cast(&Point3::new(r - wall / 2.0, 0.0, 0.2), &down)
            .expect("rim");
        assert!((0.2 - t - h).abs() < 1e-9);
        // Through the handle's hole, level: the post beyond it, not the bars.
        let (t, _) = m
            .cast(&Point3::new(r + 0.002, 0.0, h / 2.0), &Vector3::x())
            .expect("post");
        assert!(t > 0.015, "hit at {t}");
        let (lo, hi) = m.bounds();
        assert!((hi.x - (r + 0.03)).abs() < 1e-9 && (lo.x + r).abs() < 1e-3);
    }

    #[test]
    fn a_wedge_has_half_a_boxs_volume_and_one_slanted_face() {
        let m = wedge(0.04, 0.02, 0.03);
        let (v, c) = m.volume_centroid().expect("closed");
        assert!((v - 0.04 * 0.02 * 0.03 / 2.0).abs() < 1e-12);
        assert!((c.x - 0.04 / 3.0).abs() < 1e-9 && (c.z - 0.01).abs() < 1e-9);
        let (_, n) = m
            .cast(&Point3::new(0.01, 0.01, 0.1), &-Vector3::z())
            .expect("the slanted face");
        assert!((n.z - 0.8).abs() < 1e-9, "normal {n:?}");
    }
}
