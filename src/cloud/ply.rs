//! PLY files: the `vertex` element's x, y, z from `ascii`,
//! `binary_little_endian` or `binary_big_endian` data. Other properties and
//! elements (colours, normals, faces) are skipped. The points are taken to be
//! in the sensor frame (PLY has no viewpoint).

use std::path::Path;

use super::{CloudError, PointCloud};

/// Largest vertex count a PLY header may declare.
pub const MAX_VERTICES: usize = 50_000_000;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    fn read(self, b: &[u8], big: bool) -> f64 {
        let mut a = [0u8; 8];
        let n = self.size();
        a[..n].copy_from_slice(&b[..n]);
        if big {
            a[..n].reverse();
        }
        match self {
            Self::I8 => a[0] as i8 as f64,
            Self::U8 => a[0] as f64,
            Self::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
            Self::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
            Self::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Self::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Self::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Self::F64 => f64::from_le_bytes(a),
        }
    }
}

#[derive(Debug)]
enum Property {
    Scalar(String, Scalar),
    List(Scalar, Scalar),
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

#[derive(Clone, Copy, PartialEq)]
enum Format {
    Ascii,
    Binary { big: bool },
}

/// Reads a PLY file.
pub fn read_ply(path: &Path) -> Result<PointCloud, CloudError> {
    let bytes = super::read_file(path)?;
    parse_ply(&bytes, path)
}

/// Parses PLY bytes; `path` only names the source in errors.
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<PointCloud, CloudError> {
    let herr = |what: String| CloudError::Header {
        path: path.into(),
        what,
    };
    let derr = |what: String| CloudError::Data {
        path: path.into(),
        what,
    };
    let end = find(bytes, b"end_header").ok_or_else(|| herr("no end_header".into()))?;
    let head = std::str::from_utf8(&bytes[..end]).map_err(|_| herr("header is not text".into()))?;
    let mut body_at = end + b"end_header".len();
    if bytes.get(body_at) == Some(&b'\r') {
        body_at += 1;
    }
    if bytes.get(body_at) == Some(&b'\n') {
        body_at += 1;
    }
    let mut lines = head.lines().map(str::trim);
    if lines.next() != Some("ply") {
        return Err(herr("does not start with \"ply\"".into()));
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for line in lines {
        let t: Vec<&str> = line.split_ascii_whitespace().collect();
        match t.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", f, _] => {
                format = Some(match *f {
                    "ascii" => Format::Ascii,
                    "binary_little_endian" => Format::Binary { big: false },
                    "binary_big_endian" => Format::Binary { big: true },
                    other => return Err(herr(format!("format {other:?} is not supported"))),
                })
            }
            ["element", name, count] => {
                let count: usize = count
                    .parse()
                    .map_err(|_| herr(format!("element {name}: {count:?} is not a count")))?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            ["property", "list", n, item, _name] => {
                let (Some(n), Some(item)) = (Scalar::parse(n), Scalar::parse(item)) else {
                    return Err(herr(format!("property list {n} {item}: unknown type")));
                };
                let el = elements
                    .last_mut()
                    .ok_or_else(|| herr("property before any element".into()))?;
                el.props.push(Property::List(n, item));
            }
            ["property", ty, name] => {
                let ty = Scalar::parse(ty)
                    .ok_or_else(|| herr(format!("property {name}: unknown type {ty:?}")))?;
                let el = elements
                    .last_mut()
                    .ok_or_else(|| herr("property before any element".into()))?;
                el.props.push(Property::Scalar(name.to_string(), ty));
            }
            _ => return Err(herr(format!("cannot read header line {line:?}"))),
        }
    }
    let format = format.ok_or_else(|| herr("no format line".into()))?;
    let vk = elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| herr("no vertex element".into()))?;
    let vertex = &elements[vk];
    if vertex.count > MAX_VERTICES {
        return Err(herr(format!(
            "element vertex {} exceeds the limit {MAX_VERTICES}",
            vertex.count
        )));
    }
    let xyz = ["x", "y", "z"].map(|c| {
        vertex
            .props
            .iter()
            .position(|p| matches!(p, Property::Scalar(n, _) if n == c))
    });
    let [Some(ix), Some(iy), Some(iz)] = xyz else {
        return Err(herr("vertex element needs x, y and z".into()));
    };
    let body = &bytes[body_at..];
    let mut points = Vec::new();
    match format {
        Format::Ascii => {
            let text =
                std::str::from_utf8(body).map_err(|_| derr("ascii data is not text".into()))?;
            let mut rows = text.lines().filter(|l| !l.trim().is_empty());
            // Elements before the vertices: one line each.
            for e in &elements[..vk] {
                for i in 0..e.count {
                    rows.next().ok_or_else(|| {
                        derr(format!(
                            "element {}: data ends after {i} of {}",
                            e.name, e.count
                        ))
                    })?;
                }
            }
            if vertex.count.saturating_mul(6) > body.len() + 1 {
                return Err(derr(format!(
                    "element vertex {} cannot fit in {} bytes",
                    vertex.count,
                    body.len()
                )));
            }
            points.reserve(vertex.count);
            for i in 0..vertex.count {
                let row = rows.next().ok_or_else(|| {
                    derr(format!("vertex data ends after {i} of {}", vertex.count))
                })?;
                let vals: Vec<&str> = row.split_ascii_whitespace().collect();
                let get = |k: usize| -> Result<f32, CloudError> {
                    let tok = vals
                        .get(k)
                        .ok_or_else(|| derr(format!("vertex {i}: too few values")))?;
                    tok.parse::<f32>()
                        .map_err(|_| derr(format!("vertex {i}: cannot parse {tok:?}")))
                };
                if vertex.props.iter().any(|p| matches!(p, Property::List(..))) {
                    return Err(derr("list properties on vertices are not supported".into()));
                }
                points.push([get(ix)?, get(iy)?, get(iz)?]);
            }
        }
        Format::Binary { big } => {
            let mut at = 0usize;
            for e in &elements[..vk] {
                for _ in 0..e.count {
                    at = skip_binary(e, body, at, big).ok_or_else(|| {
                        derr(format!("element {} runs past the end of the file", e.name))
                    })?;
                }
            }
            if vertex.props.iter().any(|p| matches!(p, Property::List(..))) {
                return Err(derr("list properties on vertices are not supported".into()));
            }
            let mut offsets = Vec::new();
            let mut step = 0;
            for p in &vertex.props {
                if let Property::Scalar(_, ty) = p {
                    offsets.push((step, *ty));
                    step += ty.size();
                }
            }
            let need = vertex.count.saturating_mul(step);
            if body.len() - at < need {
                return Err(derr(format!(
                    "element vertex {} × {step} bytes needs {need} bytes, file has {}",
                    vertex.count,
                    body.len() - at
                )));
            }
            points.reserve(vertex.count);
            for i in 0..vertex.count {
                let base = at + i * step;
                let read = |k: usize| {
                    let (o, ty) = offsets[k];
                    ty.read(&body[base + o..], big) as f32
                };
                points.push([read(ix), read(iy), read(iz)]);
            }
        }
    }
    Ok(PointCloud::unorganized(points))
}

fn skip_binary(e: &Element, body: &[u8], mut at: usize, big: bool) -> Option<usize> {
    for p in &e.props {
        match p {
            Property::Scalar(_, ty) => at += ty.size(),
            Property::List(n, item) => {
                let count = n.read(body.get(at..at + n.size())?, big);
                if !(0.0..=1e6).contains(&count) {
                    return None;
                }
                at += n.size() + count as usize * item.size();
            }
        }
        if at > body.len() {
            return None;
        }
    }
    Some(at)
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_vertices_with_extra_properties() {
        let text = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n1 2 3 255\n4 5 6 0\n";
        let c = parse_ply(text.as_bytes(), Path::new("a.ply")).unwrap();
        assert_eq!(c.points, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    }

    #[test]
    fn binary_big_endian_and_truncation() {
        let mut b = b"ply\nformat binary_big_endian 1.0\nelement vertex 2\nproperty double x\nproperty float y\nproperty float z\nend_header\n".to_vec();
        for i in 0..2 {
            b.extend_from_slice(&(i as f64 + 0.5).to_be_bytes());
            b.extend_from_slice(&1.0f32.to_be_bytes());
            b.extend_from_slice(&2.0f32.to_be_bytes());
        }
        let c = parse_ply(&b, Path::new("b.ply")).unwrap();
        assert_eq!(c.points, vec![[0.5, 1.0, 2.0], [1.5, 1.0, 2.0]]);
        let e = parse_ply(&b[..b.len() - 3], Path::new("b.ply"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("b.ply") && e.contains("needs 32 bytes"), "{e}");
    }

    #[test]
    fn lying_vertex_count_is_refused_before_allocating() {
        let text = "ply\nformat ascii 1.0\nelement vertex 40000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n";
        let e = parse_ply(text.as_bytes(), Path::new("c.ply"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("cannot fit"), "{e}");
    }
}
