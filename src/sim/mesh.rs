//! Triangle meshes for scenes: an OBJ reader (vertices and faces; polygons
//! fanned into triangles) and a bounding-volume hierarchy for ray casting.
//! Units are the file's; YCB meshes are in metres, z up.

use std::path::Path;

use nalgebra::{Point3, Vector3};

/// A triangle mesh with its BVH, in the world frame once placed.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    pub vertices: Vec<Point3<f64>>,
    pub triangles: Vec<[u32; 3]>,
    nodes: Vec<Node>,
    /// Triangle indices in BVH leaf order.
    order: Vec<u32>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Node {
    lo: Point3<f64>,
    hi: Point3<f64>,
    /// Leaf: `count > 0`, triangles `order[first..first + count]`;
    /// inner: children at `first` and `first + 1`.
    first: u32,
    count: u32,
}

const LEAF: usize = 4;

impl Mesh {
    /// Reads a binary or ASCII STL file.
    pub fn from_stl(path: &Path) -> Result<Self, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Self::parse_stl(&bytes).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Parses STL bytes (binary or ASCII: [`crate::cloud::stl`]).
    pub fn parse_stl(bytes: &[u8]) -> Result<Self, String> {
        Self::from_soup(crate::cloud::stl::triangle_soup(bytes)?)
    }

    /// Triangles as consecutive vertex triples.
    fn from_soup(vertices: Vec<Point3<f64>>) -> Result<Self, String> {
        if vertices.len() < 3 || vertices.len() % 3 != 0 {
            return Err(format!(
                "{} vertices do not make whole triangles",
                vertices.len()
            ));
        }
        let triangles = (0..vertices.len() as u32 / 3)
            .map(|k| [3 * k, 3 * k + 1, 3 * k + 2])
            .collect();
        Ok(Self::new(vertices, triangles))
    }

    /// A solid of revolution about z from a `(z, r)` profile (bottom to top),
    /// closed by discs at both ends, with `segments` around.
    pub fn revolved(profile: &[(f64, f64)], segments: usize) -> Self {
        let seg = segments.max(3);
        let mut vertices = Vec::new();
        for &(z, r) in profile {
            for k in 0..seg {
                let a = std::f64::consts::TAU * k as f64 / seg as f64;
                vertices.push(Point3::new(r * a.cos(), r * a.sin(), z));
            }
        }
        let ring = |i: usize, k: usize| (i * seg + k % seg) as u32;
        let mut triangles = Vec::new();
        for i in 0..profile.len().saturating_sub(1) {
            for k in 0..seg {
                triangles.push([ring(i, k), ring(i, k + 1), ring(i + 1, k + 1)]);
                triangles.push([ring(i, k), ring(i + 1, k + 1), ring(i + 1, k)]);
            }
        }
        for (i, z, bottom) in [
            (0, profile.first().map_or(0.0, |p| p.0), true),
            (
                profile.len() - 1,
                profile.last().map_or(0.0, |p| p.0),
                false,
            ),
        ] {
            let c = vertices.len() as u32;
            vertices.push(Point3::new(0.0, 0.0, z));
            for k in 0..seg {
                // Wound so that every face's normal points out (down at the
                // bottom, up at the top), as the sides' do.
                if bottom {
                    triangles.push([c, ring(i, k + 1), ring(i, k)]);
                } else {
                    triangles.push([c, ring(i, k), ring(i, k + 1)]);
                }
            }
        }
        Self::new(vertices, triangles)
    }

    /// An axis-aligned box centred at `centre` with half extents `half`.
    pub fn cuboid(centre: Point3<f64>, half: Vector3<f64>) -> Self {
        let v: Vec<Point3<f64>> = (0..8)
            .map(|i| {
                centre
                    + Vector3::new(
                        if i & 1 == 0 { -half.x } else { half.x },
                        if i & 2 == 0 { -half.y } else { half.y },
                        if i & 4 == 0 { -half.z } else { half.z },
                    )
            })
            .collect();
        let quads = [
            [0, 1, 3, 2],
            [4, 6, 7, 5],
            [0, 4, 5, 1],
            [2, 3, 7, 6],
            [0, 2, 6, 4],
            [1, 5, 7, 3],
        ];
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        Self::new(v, triangles)
    }

    /// Volume [m³] and centroid of the solid the mesh bounds (divergence
    /// theorem over its triangles: a closed mesh whose faces are wound
    /// consistently; the sign of the winding does not matter); `None` for a
    /// mesh that encloses nothing.
    pub fn volume_centroid(&self) -> Option<(f64, Vector3<f64>)> {
        // Tetrahedra from a point near the mesh (its bounds' centre), so
        // that where the mesh lies does not cost precision.
        let (lo, hi) = self.bounds();
        let o = (lo.coords + hi.coords) / 2.0;
        let (mut v6, mut c) = (0.0, Vector3::zeros());
        for t in &self.triangles {
            let [a, b, d] = t.map(|i| self.vertices[i as usize].coords - o);
            let vol = a.dot(&b.cross(&d));
            v6 += vol;
            c += (a + b + d) * vol;
        }
        if v6.abs() < 1e-15 {
            return None;
        }
        Some(((v6 / 6.0).abs(), o + c / (4.0 * v6)))
    }

    /// Both meshes in one.
    pub fn merged(&self, other: &Self) -> Self {
        let off = self.vertices.len() as u32;
        let mut vertices = self.vertices.clone();
        vertices.extend_from_slice(&other.vertices);
        let mut triangles = self.triangles.clone();
        triangles.extend(other.triangles.iter().map(|t| t.map(|i| i + off)));
        Self::new(vertices, triangles)
    }

    /// Reads `v` and `f` lines of an OBJ file.
    pub fn from_obj(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Self::parse_obj(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    pub fn parse_obj(text: &str) -> Result<Self, String> {
        let mut vertices = Vec::new();
        let mut triangles = Vec::new();
        for (n, line) in text.lines().enumerate() {
            let mut it = line.split_whitespace();
            match it.next() {
                Some("v") => vertices.push(crate::cloud::stl::parse_vertex(it, n)?),
                Some("f") => {
                    let idx: Vec<u32> = it
                        .map(|s| {
                            let i: i64 = s
                                .split('/')
                                .next()
                                .unwrap_or("")
                                .parse()
                                .map_err(|_| format!("line {}: bad face index {s:?}", n + 1))?;
                            let k = if i < 0 {
                                vertices.len() as i64 + i
                            } else {
                                i - 1
                            };
                            if k < 0 || k >= vertices.len() as i64 {
                                return Err(format!("line {}: face index {i} out of range", n + 1));
                            }
                            Ok(k as u32)
                        })
                        .collect::<Result<_, String>>()?;
                    for k in 1..idx.len().saturating_sub(1) {
                        triangles.push([idx[0], idx[k], idx[k + 1]]);
                    }
                }
                _ => {}
            }
        }
        if triangles.is_empty() {
            return Err("no faces".into());
        }
        Ok(Self::new(vertices, triangles))
    }

    /// Builds the BVH.
    pub fn new(vertices: Vec<Point3<f64>>, triangles: Vec<[u32; 3]>) -> Self {
        let mut m = Self {
            vertices,
            triangles,
            nodes: Vec::new(),
            order: Vec::new(),
        };
        m.build();
        m
    }

    /// The same mesh with every vertex mapped by `f` (BVH rebuilt).
    pub fn mapped(&self, f: impl Fn(&Point3<f64>) -> Point3<f64>) -> Self {
        Self::new(
            self.vertices.iter().map(f).collect(),
            self.triangles.clone(),
        )
    }

    /// Axis-aligned bounds of the vertices.
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        self.vertices.iter().fold(
            (
                Point3::from(Vector3::repeat(f64::INFINITY)),
                Point3::from(Vector3::repeat(f64::NEG_INFINITY)),
            ),
            |(lo, hi), p| (lo.inf(p), hi.sup(p)),
        )
    }

    fn tri_bounds(&self, t: u32) -> (Point3<f64>, Point3<f64>) {
        let [a, b, c] = self.triangles[t as usize].map(|i| self.vertices[i as usize]);
        (a.inf(&b).inf(&c), a.sup(&b).sup(&c))
    }

    fn build(&mut self) {
        self.order = (0..self.triangles.len() as u32).collect();
        self.nodes = vec![Node {
            lo: Point3::origin(),
            hi: Point3::origin(),
            first: 0,
            count: 0,
        }];
        let centroids: Vec<Point3<f64>> = (0..self.triangles.len() as u32)
            .map(|t| {
                let (lo, hi) = self.tri_bounds(t);
                nalgebra::center(&lo, &hi)
            })
            .collect();
        let mut stack = vec![(0usize, 0usize, self.triangles.len())];
        while let Some((node, start, end)) = stack.pop() {
            let (mut lo, mut hi) = (
                Point3::from(Vector3::repeat(f64::INFINITY)),
                Point3::from(Vector3::repeat(f64::NEG_INFINITY)),
            );
            let (mut clo, mut chi) = (lo, hi);
            for &t in &self.order[start..end] {
                let (a, b) = self.tri_bounds(t);
                lo = lo.inf(&a);
                hi = hi.sup(&b);
                clo = clo.inf(&centroids[t as usize]);
                chi = chi.sup(&centroids[t as usize]);
            }
            self.nodes[node].lo = lo;
            self.nodes[node].hi = hi;
            if end - start <= LEAF {
                self.nodes[node].first = start as u32;
                self.nodes[node].count = (end - start) as u32;
                continue;
            }
            let ext = chi - clo;
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            let mid = (start + end) / 2;
            self.order[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
                centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
            });
            let left = self.nodes.len();
            self.nodes.push(Node {
                lo,
                hi,
                first: 0,
                count: 0,
            });
            self.nodes.push(Node {
                lo,
                hi,
                first: 0,
                count: 0,
            });
            self.nodes[node].first = left as u32;
            self.nodes[node].count = 0;
            stack.push((left, start, mid));
            stack.push((left + 1, mid, end));
        }
    }

    /// The nearest hit `t > 0` of `o + t·d` and the hit triangle's unit normal.
    pub fn cast(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        let inv = Vector3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
        let mut best: Option<(f64, u32)> = None;
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            let (mut t0, mut t1) = (0.0f64, best.map_or(f64::INFINITY, |b| b.0));
            let mut hit = true;
            for k in 0..3 {
                let a = (node.lo[k] - o[k]) * inv[k];
                let b = (node.hi[k] - o[k]) * inv[k];
                let (a, b) = if a <= b { (a, b) } else { (b, a) };
                t0 = t0.max(a);
                t1 = t1.min(b);
                if t0 > t1 || t0.is_nan() {
                    hit = false;
                    break;
                }
            }
            if !hit {
                continue;
            }
            if node.count > 0 {
                for &t in &self.order[node.first as usize..(node.first + node.count) as usize] {
                    if let Some(tt) = self.intersect(t, o, d) {
                        if best.is_none_or(|b| tt < b.0) {
                            best = Some((tt, t));
                        }
                    }
                }
            } else {
                stack.push(node.first);
                stack.push(node.first + 1);
            }
        }
        let (t, tri) = best?;
        let [a, b, c] = self.triangles[tri as usize].map(|i| self.vertices[i as usize]);
        Some((t, (b - a).cross(&(c - a)).normalize()))
    }

    /// Möller–Trumbore.
    fn intersect(&self, tri: u32, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
        let [a, b, c] = self.triangles[tri as usize].map(|i| self.vertices[i as usize]);
        let (e1, e2) = (b - a, c - a);
        let p = d.cross(&e2);
        let det = e1.dot(&p);
        if det.abs() < 1e-14 {
            return None;
        }
        let inv = 1.0 / det;
        let s = o - a;
        let u = s.dot(&p) * inv;
        if !(0.0..=1.0).contains(&u) {
            return None;
        }
        let q = s.cross(&e1);
        let v = d.dot(&q) * inv;
        if v < 0.0 || u + v > 1.0 {
            return None;
        }
        let t = e2.dot(&q) * inv;
        (t > 1e-9).then_some(t)
    }
}

#[cfg(test)]
mod volume_tests {
    use super::*;

    #[test]
    fn volumes_and_centroids_of_closed_meshes() {
        // A revolved cylinder r 0.03, 0.12 tall, wherever it is.
        for shift in [Vector3::zeros(), Vector3::new(0.5, -0.3, 0.2)] {
            let m = Mesh::revolved(&[(0.0, 0.03), (0.12, 0.03)], 256).mapped(|p| p + shift);
            let (v, c) = m.volume_centroid().unwrap();
            let exact = std::f64::consts::PI * 0.03 * 0.03 * 0.12;
            assert!((v - exact).abs() / exact < 1e-3, "{v} vs {exact}");
            assert!(
                (c - (shift + Vector3::new(0.0, 0.0, 0.06))).norm() < 1e-9,
                "{c:?}"
            );
        }
        let b = Mesh::cuboid(Point3::new(1.0, 2.0, 3.0), Vector3::new(0.1, 0.2, 0.3));
        let (v, c) = b.volume_centroid().unwrap();
        assert!((v - 0.2 * 0.4 * 0.6).abs() < 1e-12);
        assert!((c - Vector3::new(1.0, 2.0, 3.0)).norm() < 1e-12);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cube_from_obj_is_hit_on_its_faces() {
        let obj = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
                   f 1 2 3 4\nf 5 8 7 6\nf 1 5 6 2\nf 2 6 7 3\nf 3 7 8 4\nf 4 8 5 1\n";
        let m = Mesh::parse_obj(obj).unwrap();
        assert_eq!(m.triangles.len(), 12);
        let (t, n) = m.cast(&Point3::new(-1.0, 0.5, 0.5), &Vector3::x()).unwrap();
        assert!((t - 1.0).abs() < 1e-12);
        assert!(n.x.abs() > 0.999);
        assert!(m
            .cast(&Point3::new(-1.0, 2.0, 0.5), &Vector3::x())
            .is_none());
        assert!(Mesh::parse_obj("v 0 0 0\nf 1 2 3\n").is_err());
    }

    #[test]
    fn stl_binary_and_ascii_read_the_same_triangle() {
        let mut bin = vec![0u8; 80];
        bin.extend_from_slice(&1u32.to_le_bytes());
        bin.extend_from_slice(&[0u8; 12]);
        for v in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
            for c in v {
                bin.extend_from_slice(&c.to_le_bytes());
            }
        }
        bin.extend_from_slice(&[0u8; 2]);
        let a = Mesh::parse_stl(&bin).unwrap();
        let ascii = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
        let b = Mesh::parse_stl(ascii.as_bytes()).unwrap();
        assert_eq!(a.vertices, b.vertices);
        assert!(
            Mesh::parse_stl(&bin[..bin.len() - 1]).is_err(),
            "truncated binary STL is refused"
        );
    }

    #[test]
    fn a_revolved_mesh_matches_its_radius() {
        let m = Mesh::revolved(&[(0.0, 0.05), (0.2, 0.05)], 64);
        let (t, n) = m.cast(&Point3::new(-1.0, 0.0, 0.1), &Vector3::x()).unwrap();
        assert!((t - 0.95).abs() < 1e-3, "{t}");
        assert!(n.x.abs() > 0.99);
    }
}
