//! Scene primitives and analytic ray casting (world frame, z up, table top at
//! z = 0).

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use super::mesh::Mesh;

/// A primitive surface in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Primitive {
    /// The table top: the rectangle `|x − cx| ≤ half_x`, `|y − cy| ≤ half_y` at z = `z`.
    Table {
        center: Point3<f64>,
        half_x: f64,
        half_y: f64,
    },
    /// A solid of revolution about a vertical axis through `axis_xy`:
    /// radius linear between the `(z, r)` profile points (z ascending), closed
    /// by a flat cap at the top.
    Revolved {
        axis_xy: [f64; 2],
        profile: Vec<(f64, f64)>,
    },
    /// A box; `world_from_box` places its centre, `half` its half extents.
    Cuboid {
        world_from_box: Isometry3<f64>,
        half: Vector3<f64>,
    },
    /// A triangle mesh, vertices in the world frame.
    Mesh(std::sync::Arc<Mesh>),
}

/// A built-in object, dimensions in metres.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// Upright cylinder.
    Cylinder { radius: f64, height: f64 },
    /// Standing box: `x` and `y` footprint before yaw, `z` height.
    Box { x: f64, y: f64, z: f64 },
    /// A revolved profile `(z, r)`, bottom to top.
    Profile(Vec<(f64, f64)>),
    /// A revolved body with a box handle on its +x side (a cup).
    Cup {
        profile: Vec<(f64, f64)>,
        handle: Vector3<f64>,
    },
    /// A triangle mesh (e.g. a YCB object), standing as stored: z up.
    Mesh(std::sync::Arc<Mesh>),
}

impl Shape {
    /// A ball of `radius` [m] resting on the table, as a revolved profile of
    /// `segments` steps from pole to pole (the bottom pole a 0.1 mm flat).
    pub fn ball(radius: f64, segments: usize) -> Self {
        Self::Profile(
            (0..=segments)
                .map(|i| {
                    let t = std::f64::consts::PI * i as f64 / segments as f64;
                    (radius * (1.0 - t.cos()), (radius * t.sin()).max(1e-4))
                })
                .collect(),
        )
    }

    /// Built-in shapes by name:
    /// - `bottle`: a sport water bottle, body r 0.035 m to 0.16 m, shoulder
    ///   tapering to a neck r 0.014 m, 0.24 m tall;
    /// - `cup`: an Ikea-style cup, r 0.036 m at the foot to 0.042 m at the rim,
    ///   0.10 m tall, with a 0.03 m handle;
    /// - `box`: an oatmeal box, 0.07 × 0.14 × 0.20 m; at yaw 0 its 0.14 m face
    ///   looks towards −x, wider than the default grasp range (a two-view case);
    /// - `can`: a cylinder r 0.033 m, 0.12 m tall;
    /// - `spray`: a spray bottle, body r 0.04 m to 0.15 m, then a 0.02 m neck
    ///   and a 0.03 m trigger head, 0.24 m tall;
    /// - `beer`: a beer bottle, body r 0.031 m to 0.15 m, neck r 0.013 m, 0.245 m tall;
    /// - `mayo`: a mayonnaise bottle, body r 0.038 m to 0.14 m, cap r 0.03 m, 0.19 m tall.
    pub fn builtin(name: &str) -> Option<Self> {
        Some(match name {
            "bottle" => Self::Profile(vec![
                (0.0, 0.035),
                (0.16, 0.035),
                (0.21, 0.014),
                (0.24, 0.014),
            ]),
            "cup" => Self::Cup {
                profile: vec![(0.0, 0.036), (0.10, 0.042)],
                handle: Vector3::new(0.03, 0.012, 0.06),
            },
            "box" => Self::Box {
                x: 0.07,
                y: 0.14,
                z: 0.20,
            },
            "can" => Self::Cylinder {
                radius: 0.033,
                height: 0.12,
            },
            "beer" => Self::Profile(vec![
                (0.0, 0.031),
                (0.15, 0.031),
                (0.20, 0.013),
                (0.245, 0.013),
            ]),
            "mayo" => Self::Profile(vec![
                (0.0, 0.038),
                (0.14, 0.038),
                (0.16, 0.03),
                (0.19, 0.03),
            ]),
            "spray" => Self::Profile(vec![
                (0.0, 0.04),
                (0.15, 0.04),
                (0.17, 0.02),
                (0.20, 0.02),
                (0.20, 0.03),
                (0.24, 0.03),
            ]),
            _ => return None,
        })
    }

    /// A built-in name, or a path to an OBJ mesh (metres, z up).
    pub fn load(name: &str) -> Result<Self, String> {
        if name.to_ascii_lowercase().ends_with(".obj") {
            return Mesh::from_obj(std::path::Path::new(name))
                .map(|m| Self::Mesh(std::sync::Arc::new(m)));
        }
        Self::builtin(name).ok_or_else(|| {
            format!(
                "{name:?} is not one of {} nor an .obj or .stl path",
                Self::BUILTIN.join(", ")
            )
        })
    }

    /// The shape as a triangle mesh in its own frame (z up, base at z = 0).
    pub fn to_mesh(&self) -> Mesh {
        match self {
            Self::Cylinder { radius, height } => {
                Mesh::revolved(&[(0.0, *radius), (*height, *radius)], 64)
            }
            Self::Box { x, y, z } => Mesh::cuboid(
                Point3::new(0.0, 0.0, z / 2.0),
                Vector3::new(x / 2.0, y / 2.0, z / 2.0),
            ),
            Self::Profile(p) => Mesh::revolved(p, 64),
            Self::Cup { profile, handle } => {
                let r_mid = profile.iter().map(|q| q.1).fold(0.0, f64::max);
                let h = self.height();
                let body = Mesh::revolved(profile, 64);
                body.merged(&Mesh::cuboid(
                    Point3::new(r_mid + handle.x / 2.0 - 0.004, 0.0, h * 0.55),
                    handle / 2.0,
                ))
            }
            Self::Mesh(m) => (**m).clone(),
        }
    }

    /// The same object lying on its side: turned 90° about x, as a mesh.
    pub fn lying(&self) -> Self {
        let turn = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
        Self::Mesh(std::sync::Arc::new(
            self.to_mesh().mapped(|p| Point3::from(turn * p.coords)),
        ))
    }

    /// Names accepted by [`Shape::builtin`].
    pub const BUILTIN: [&'static str; 7] = ["bottle", "cup", "box", "can", "spray", "beer", "mayo"];

    fn height(&self) -> f64 {
        match self {
            Self::Cylinder { height, .. } => *height,
            Self::Box { z, .. } => *z,
            Self::Profile(p) | Self::Cup { profile: p, .. } => p.last().map_or(0.0, |q| q.0),
            Self::Mesh(m) => {
                let (lo, hi) = m.bounds();
                hi.z - lo.z
            }
        }
    }

    /// The primitives of this shape standing at the origin, turned by `yaw`.
    fn primitives(&self, yaw: f64) -> Vec<Primitive> {
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
        match self {
            Self::Cylinder { radius, height } => vec![Primitive::Revolved {
                axis_xy: [0.0, 0.0],
                profile: vec![(0.0, *radius), (*height, *radius)],
            }],
            Self::Box { x, y, z } => vec![Primitive::Cuboid {
                world_from_box: Isometry3::from_parts(Translation3::new(0.0, 0.0, z / 2.0), rot),
                half: Vector3::new(x / 2.0, y / 2.0, z / 2.0),
            }],
            Self::Profile(p) => vec![Primitive::Revolved {
                axis_xy: [0.0, 0.0],
                profile: p.clone(),
            }],
            Self::Mesh(m) => {
                // Centre the footprint on the origin, stand it on z = 0, turn by yaw.
                let (lo, hi) = m.bounds();
                let c = Vector3::new((lo.x + hi.x) / 2.0, (lo.y + hi.y) / 2.0, lo.z);
                vec![Primitive::Mesh(std::sync::Arc::new(
                    m.mapped(|p| Point3::from(rot * (p.coords - c))),
                ))]
            }
            Self::Cup { profile, handle } => {
                let r_mid = profile.iter().map(|q| q.1).fold(0.0, f64::max);
                let h = self.height();
                let centre = rot * Vector3::new(r_mid + handle.x / 2.0 - 0.004, 0.0, h * 0.55);
                vec![
                    Primitive::Revolved {
                        axis_xy: [0.0, 0.0],
                        profile: profile.clone(),
                    },
                    Primitive::Cuboid {
                        world_from_box: Isometry3::from_parts(Translation3::from(centre), rot),
                        half: handle / 2.0,
                    },
                ]
            }
        }
    }
}

/// A table in a room's corner, as a camera sees it: the table top a
/// `table_half` × 2 square, a floor `floor_depth` under it, and two walls
/// `wall_gap` past its +x and +y edges. Only seen: the walls and the
/// floor are added for the camera ([`Room::seen_from`]), and the judge and
/// the rigid-body check grasp the object on its table as before (the
/// family benchmark places objects' centres 16 cm or more from a wall).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Room {
    pub table_center: [f64; 2],
    pub table_half: f64,
    pub floor_depth: f64,
    pub wall_gap: f64,
}

impl Default for Room {
    /// The family benchmark's (`sim-bench --room`): a 0.6 m table whose
    /// middle is where the objects are placed (x 0.3–0.5, y ±0.2), 0.75 m
    /// over the floor, walls 6 cm past it.
    fn default() -> Self {
        Self {
            table_center: [0.4, 0.0],
            table_half: 0.3,
            floor_depth: 0.75,
            wall_gap: 0.06,
        }
    }
}

impl Room {
    /// `scene` with the floor and the walls a camera at `camera` sees: a
    /// wall the camera would stand behind is left out (a wrist camera
    /// 0.5–0.9 m from the object is often past where a wall 0.2–0.4 m
    /// behind it would stand; a real one is not inside it).
    pub fn seen_from(&self, scene: &Scene, camera: &Point3<f64>) -> Scene {
        let mut seen = scene.clone();
        let [cx, cy] = self.table_center;
        seen.primitives.push(Primitive::Table {
            center: Point3::new(cx, cy, -self.floor_depth),
            half_x: 5.0,
            half_y: 5.0,
        });
        let edge = self.table_half + self.wall_gap;
        let (thick, span, height) = (0.01, 5.0, 2.0);
        if camera.x < cx + edge {
            seen.primitives.push(Primitive::Cuboid {
                world_from_box: Isometry3::translation(cx + edge + thick, cy, 0.0),
                half: Vector3::new(thick, span, height),
            });
        }
        if camera.y < cy + edge {
            seen.primitives.push(Primitive::Cuboid {
                world_from_box: Isometry3::translation(cx, cy + edge + thick, 0.0),
                half: Vector3::new(span, thick, height),
            });
        }
        seen
    }
}

/// A table with objects on it.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub primitives: Vec<Primitive>,
}

impl Scene {
    /// A 1.2 × 0.8 m table top at z = 0, centred at the origin.
    pub fn table_only() -> Self {
        Self {
            primitives: vec![Primitive::Table {
                center: Point3::origin(),
                half_x: 0.6,
                half_y: 0.4,
            }],
        }
    }

    /// `shape` standing at the origin on the table, turned by `yaw` [rad].
    pub fn tabletop(shape: Shape, yaw: f64) -> Self {
        let mut s = Self::table_only();
        s.primitives.extend(shape.primitives(yaw));
        s
    }

    /// This scene with its table top (at z = 0) cut to `room`'s: a 0.6 m
    /// square table in a room's corner ([`Room::seen_from`] adds the room).
    pub fn on_room_table(mut self, room: &Room) -> Self {
        for p in &mut self.primitives {
            if let Primitive::Table {
                center,
                half_x,
                half_y,
            } = p
            {
                if center.z == 0.0 {
                    *center = Point3::new(room.table_center[0], room.table_center[1], 0.0);
                    *half_x = room.table_half;
                    *half_y = room.table_half;
                }
            }
        }
        self
    }

    /// `shape` standing at `(x, y)` on a 1.6 × 1.2 m table whose top is the
    /// world's z = 0 and which extends under a robot base at the origin.
    pub fn tabletop_at(shape: &Shape, xy: [f64; 2], yaw: f64) -> Self {
        let mut primitives = vec![Primitive::Table {
            center: Point3::new(0.4, 0.0, 0.0),
            half_x: 0.8,
            half_y: 0.6,
        }];
        for p in shape.primitives(yaw) {
            primitives.push(match p {
                Primitive::Revolved { axis_xy, profile } => Primitive::Revolved {
                    axis_xy: [axis_xy[0] + xy[0], axis_xy[1] + xy[1]],
                    profile,
                },
                Primitive::Cuboid {
                    world_from_box,
                    half,
                } => Primitive::Cuboid {
                    world_from_box: Translation3::new(xy[0], xy[1], 0.0) * world_from_box,
                    half,
                },
                Primitive::Mesh(m) => Primitive::Mesh(std::sync::Arc::new(
                    m.mapped(|p| Point3::new(p.x + xy[0], p.y + xy[1], p.z)),
                )),
                table @ Primitive::Table { .. } => table,
            });
        }
        Self { primitives }
    }

    /// The objects' volume [m³] and centre of mass (uniform density), the
    /// table left out. Overlapping parts count twice: a small error for the
    /// shapes here.
    pub fn mass_properties(&self) -> Option<(f64, Point3<f64>)> {
        self.mass_properties_where(|_| true)
    }

    /// [`Scene::mass_properties`] of the object at `point`: the primitives
    /// whose bounding boxes, grown by `margin`, contain it.
    pub fn mass_properties_at(
        &self,
        point: &Point3<f64>,
        margin: f64,
    ) -> Option<(f64, Point3<f64>)> {
        self.mass_properties_where(|p| {
            let (lo, hi) = p.bounds();
            (0..3).all(|k| point[k] >= lo[k] - margin && point[k] <= hi[k] + margin)
        })
    }

    fn mass_properties_where(
        &self,
        keep: impl Fn(&Primitive) -> bool,
    ) -> Option<(f64, Point3<f64>)> {
        let (mut vol, mut moment) = (0.0, Vector3::zeros());
        for p in self.primitives.iter().filter(|p| keep(p)) {
            let (v, c) = match p {
                Primitive::Table { .. } => continue,
                Primitive::Cuboid {
                    world_from_box,
                    half,
                } => (
                    8.0 * half.x * half.y * half.z,
                    world_from_box.translation.vector,
                ),
                Primitive::Revolved { axis_xy, profile } => {
                    // Frusta between profile points.
                    let (mut v, mut vz) = (0.0, 0.0);
                    for w in profile.windows(2) {
                        let ((z0, r0), (z1, r1)) = (w[0], w[1]);
                        let h = z1 - z0;
                        let dv = std::f64::consts::PI * h * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0;
                        // Centroid height of a frustum above its base.
                        let denom = r0 * r0 + r0 * r1 + r1 * r1;
                        let zc = if denom > 0.0 {
                            h * (r0 * r0 + 2.0 * r0 * r1 + 3.0 * r1 * r1) / (4.0 * denom)
                        } else {
                            h / 2.0
                        };
                        v += dv;
                        vz += dv * (z0 + zc);
                    }
                    if v <= 0.0 {
                        continue;
                    }
                    (v, Vector3::new(axis_xy[0], axis_xy[1], vz / v))
                }
                Primitive::Mesh(m) => {
                    let Some(vc) = m.volume_centroid() else {
                        continue;
                    };
                    vc
                }
            };
            vol += v;
            moment += c * v;
        }
        (vol > 0.0).then(|| (vol, Point3::from(moment / vol)))
    }

    /// Points on the objects' surfaces (the table left out), at most
    /// `spacing_m` apart along each triangle's edges: the true scene as the
    /// arm check takes it.
    pub fn surface_points(&self, spacing_m: f64) -> Vec<Point3<f64>> {
        let mut out = Vec::new();
        let mut sample = |m: &Mesh, place: &dyn Fn(&Point3<f64>) -> Point3<f64>| {
            for t in &m.triangles {
                let [a, b, c] = t.map(|i| place(&m.vertices[i as usize]));
                let longest = (b - a).norm().max((c - a).norm()).max((c - b).norm());
                let n = ((longest / spacing_m).ceil() as usize).clamp(1, 200);
                for i in 0..=n {
                    for j in 0..=n - i {
                        let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                        out.push(a + (b - a) * u + (c - a) * v);
                    }
                }
            }
        };
        for p in &self.primitives {
            match p {
                Primitive::Table { .. } => {}
                Primitive::Revolved { axis_xy, profile } => {
                    let m = Mesh::revolved(profile, 48);
                    sample(&m, &|v| {
                        Point3::new(v.x + axis_xy[0], v.y + axis_xy[1], v.z)
                    });
                }
                Primitive::Cuboid {
                    world_from_box,
                    half,
                } => {
                    let m = Mesh::cuboid(Point3::origin(), *half);
                    sample(&m, &|v| world_from_box * v);
                }
                Primitive::Mesh(m) => sample(m, &|v| *v),
            }
        }
        out
    }

    /// Height of the tallest object [m].
    pub fn objects_height(&self) -> f64 {
        self.primitives
            .iter()
            .map(|p| match p {
                Primitive::Table { .. } => 0.0,
                Primitive::Revolved { profile, .. } => profile.last().map_or(0.0, |q| q.0),
                Primitive::Cuboid {
                    world_from_box,
                    half,
                } => world_from_box.translation.vector.z + half.z,
                Primitive::Mesh(m) => m.bounds().1.z,
            })
            .fold(0.0, f64::max)
    }

    /// The smallest ray parameter `t > 0` at which `origin + t·dir` hits a surface.
    pub fn cast(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        self.primitives
            .iter()
            .filter_map(|p| p.cast(origin, dir))
            .min_by(f64::total_cmp)
    }

    /// Like [`Scene::cast`], with the unit surface normal at the hit (facing
    /// the ray) and whether the hit is on the table.
    pub fn cast_hit(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<Hit> {
        let (k, t) = self
            .primitives
            .iter()
            .enumerate()
            .filter_map(|(k, p)| p.cast(origin, dir).map(|t| (k, t)))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        let prim = &self.primitives[k];
        let p = origin + dir * t;
        let mut n = match prim {
            Primitive::Mesh(m) => m.cast(origin, dir).map_or(Vector3::z(), |h| h.1),
            other => other.normal_at(&p),
        };
        if n.dot(dir) > 0.0 {
            n = -n;
        }
        Some(Hit {
            t,
            point: p,
            normal: n,
            table: matches!(prim, Primitive::Table { .. }),
        })
    }
}

/// A ray's first hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    pub t: f64,
    pub point: Point3<f64>,
    /// Unit normal, facing the incoming ray.
    pub normal: Vector3<f64>,
    pub table: bool,
}

const EPS: f64 = 1e-9;

impl Primitive {
    /// Outward unit normal at a surface point `p` (world frame).
    /// Axis-aligned bounds in the world frame.
    fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        match self {
            Self::Table {
                center,
                half_x,
                half_y,
            } => (
                center - Vector3::new(*half_x, *half_y, 0.0),
                center + Vector3::new(*half_x, *half_y, 0.0),
            ),
            Self::Cuboid {
                world_from_box,
                half,
            } => {
                let r = world_from_box.rotation.to_rotation_matrix();
                let e = r.matrix().abs() * half;
                let c = Point3::from(world_from_box.translation.vector);
                (c - e, c + e)
            }
            Self::Revolved { axis_xy, profile } => {
                let r = profile.iter().map(|q| q.1).fold(0.0, f64::max);
                let (z0, z1) = profile
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| {
                        (a.min(q.0), b.max(q.0))
                    });
                (
                    Point3::new(axis_xy[0] - r, axis_xy[1] - r, z0),
                    Point3::new(axis_xy[0] + r, axis_xy[1] + r, z1),
                )
            }
            Self::Mesh(m) => m.bounds(),
        }
    }

    fn normal_at(&self, p: &Point3<f64>) -> Vector3<f64> {
        match self {
            Self::Table { .. } | Self::Mesh(_) => Vector3::z(),
            Self::Cuboid {
                world_from_box,
                half,
            } => {
                let l = world_from_box.inverse() * p;
                // The face whose plane the point is nearest.
                let k = (0..3)
                    .min_by(|&a, &b| {
                        (half[a] - l[a].abs())
                            .abs()
                            .total_cmp(&(half[b] - l[b].abs()).abs())
                    })
                    .unwrap_or(0);
                let mut n = Vector3::zeros();
                n[k] = l[k].signum();
                world_from_box.rotation * n
            }
            Self::Revolved { axis_xy, profile } => {
                let (dx, dy) = (p.x - axis_xy[0], p.y - axis_xy[1]);
                let r = (dx * dx + dy * dy).sqrt();
                // On a flat part (cap or step) the normal is vertical.
                let on_flat = profile
                    .windows(2)
                    .any(|w| (w[1].0 - w[0].0).abs() < EPS && (p.z - w[0].0).abs() < 1e-7)
                    || profile
                        .last()
                        .is_some_and(|q| (p.z - q.0).abs() < 1e-7 && r < q.1 - 1e-7);
                if on_flat || r < 1e-12 {
                    return Vector3::z();
                }
                let seg = profile.windows(2).find(|w| {
                    p.z >= w[0].0 - 1e-9 && p.z <= w[1].0 + 1e-9 && w[1].0 - w[0].0 > EPS
                });
                let k = seg.map_or(0.0, |w| (w[1].1 - w[0].1) / (w[1].0 - w[0].0));
                Vector3::new(dx / r, dy / r, -k).normalize()
            }
        }
    }

    fn cast(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
        match self {
            Self::Table {
                center,
                half_x,
                half_y,
            } => {
                if d.z.abs() < EPS {
                    return None;
                }
                let t = (center.z - o.z) / d.z;
                let p = o + d * t;
                (t > EPS && (p.x - center.x).abs() <= *half_x && (p.y - center.y).abs() <= *half_y)
                    .then_some(t)
            }
            Self::Revolved { axis_xy, profile } => cast_revolved(o, d, *axis_xy, profile),
            Self::Mesh(m) => m.cast(o, d).map(|h| h.0),
            Self::Cuboid {
                world_from_box,
                half,
            } => {
                let inv = world_from_box.inverse();
                let lo = inv * o;
                let ld = inv.rotation * d;
                let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
                for k in 0..3 {
                    if ld[k].abs() < EPS {
                        if lo[k].abs() > half[k] {
                            return None;
                        }
                        continue;
                    }
                    let a = (-half[k] - lo[k]) / ld[k];
                    let b = (half[k] - lo[k]) / ld[k];
                    t0 = t0.max(a.min(b));
                    t1 = t1.min(a.max(b));
                }
                (t0 <= t1 && t0 > EPS).then_some(t0)
            }
        }
    }
}

fn cast_revolved(
    o: &Point3<f64>,
    d: &Vector3<f64>,
    axis: [f64; 2],
    profile: &[(f64, f64)],
) -> Option<f64> {
    let qx = o.x - axis[0];
    let qy = o.y - axis[1];
    let mut best: Option<f64> = None;
    let mut consider = |t: f64| {
        if t > EPS && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    };
    for w in profile.windows(2) {
        let ((z0, r0), (z1, r1)) = (w[0], w[1]);
        if z1 - z0 < EPS {
            // A flat step: an annulus between r0 and r1 at z0.
            if d.z.abs() > EPS {
                let t = (z0 - o.z) / d.z;
                let r = ((qx + t * d.x).powi(2) + (qy + t * d.y).powi(2)).sqrt();
                if r >= r0.min(r1) && r <= r0.max(r1) {
                    consider(t);
                }
            }
            continue;
        }
        let k = (r1 - r0) / (z1 - z0);
        let a0 = r0 - k * z0 + k * o.z; // radius at the ray origin's height
        let a = d.x * d.x + d.y * d.y - k * k * d.z * d.z;
        let b = 2.0 * (qx * d.x + qy * d.y - k * d.z * a0);
        let c = qx * qx + qy * qy - a0 * a0;
        let mut roots = [f64::NAN; 2];
        if a.abs() < EPS {
            if b.abs() > EPS {
                roots[0] = -c / b;
            }
        } else {
            let disc = b * b - 4.0 * a * c;
            if disc >= 0.0 {
                let s = disc.sqrt();
                roots = [(-b - s) / (2.0 * a), (-b + s) / (2.0 * a)];
            }
        }
        for t in roots {
            if !t.is_finite() {
                continue;
            }
            let z = o.z + t * d.z;
            // The radius must be non-negative there (not the mirrored cone).
            if z >= z0 - EPS && z <= z1 + EPS && a0 + k * t * d.z >= 0.0 {
                consider(t);
            }
        }
    }
    // Top cap.
    if let Some(&(zt, rt)) = profile.last() {
        if d.z.abs() > EPS && rt > 0.0 {
            let t = (zt - o.z) / d.z;
            if (qx + t * d.x).powi(2) + (qy + t * d.y).powi(2) <= rt * rt {
                consider(t);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_room_shows_its_floor_and_the_walls_a_camera_stands_in_front_of() {
        let room = Room::default();
        let scene = Scene::tabletop_at(
            &Shape::Box {
                x: 0.03,
                y: 0.03,
                z: 0.03,
            },
            [0.4, 0.0],
            0.0,
        )
        .on_room_table(&room);
        let Some(Primitive::Table { half_x, .. }) = scene.primitives.first() else {
            panic!("the table comes first");
        };
        assert_eq!(*half_x, 0.3);
        // In front of both walls: past the table's +x edge (0.7 m) the
        // camera sees the wall at 0.76 m, past its edge on the floor 0.75 m
        // down; the objects' scene itself is unchanged.
        let camera = Point3::new(0.0, -0.3, 0.5);
        let seen = room.seen_from(&scene, &camera);
        assert_eq!(seen.primitives.len(), scene.primitives.len() + 3);
        let t = seen.cast(&camera, &Vector3::x()).expect("the wall");
        assert!((t - 0.76).abs() < 1e-9, "{t}");
        let down = Vector3::new(0.0, -0.3, -1.0).normalize();
        let t = seen.cast(&camera, &down).expect("the floor");
        assert!(((camera + down * t).z + 0.75).abs() < 1e-9);
        assert_eq!(
            scene.cast(&camera, &down),
            None,
            "no floor without the room"
        );
        // Past the +x wall's place: only the +y wall and the floor.
        let behind = room.seen_from(&scene, &Point3::new(1.0, -0.3, 0.5));
        assert_eq!(behind.primitives.len(), scene.primitives.len() + 2);
    }

    #[test]
    fn ray_hits_cylinder_side_at_its_radius() {
        let s = Scene::tabletop(
            Shape::Cylinder {
                radius: 0.05,
                height: 0.2,
            },
            0.0,
        );
        let t = s.cast(&Point3::new(-1.0, 0.0, 0.1), &Vector3::x()).unwrap();
        assert!((t - 0.95).abs() < 1e-9);
        // From above: the cap.
        let t = s.cast(&Point3::new(0.0, 0.0, 1.0), &-Vector3::z()).unwrap();
        assert!((t - 0.8).abs() < 1e-9);
    }

    #[test]
    fn ray_hits_rotated_box_face() {
        let s = Scene::tabletop(
            Shape::Box {
                x: 0.1,
                y: 0.2,
                z: 0.3,
            },
            std::f64::consts::FRAC_PI_2,
        );
        // Turned 90°: the 0.2 side now runs along x.
        let t = s.cast(&Point3::new(-1.0, 0.0, 0.1), &Vector3::x()).unwrap();
        assert!((t - 0.9).abs() < 1e-9);
    }
}
