//! PCD (Point Cloud Library) files: `ascii`, `binary` and `binary_compressed`
//! data, organized or not, any extra fields (read on request, otherwise
//! ignored), and the `VIEWPOINT` line as the sensor pose.
//!
//! Oddities handled on purpose (see `../shared/data/SOURCES.md`): `VERSION .7`,
//! `rgb` stored as `TYPE I` or `F`, a missing `VIEWPOINT` or `COUNT`, and an
//! all-zero viewpoint quaternion (read as identity rotation).

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use super::{CloudError, PointCloud};

/// Largest point count a PCD header may declare (a 4K depth image is 8.3 M).
pub const MAX_POINTS: usize = 50_000_000;

/// The scalar type of a PCD field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldType {
    /// Signed integer (`I`).
    Int,
    /// Unsigned integer (`U`).
    Uint,
    /// IEEE float (`F`).
    Float,
}

/// One field of a PCD file.
#[derive(Debug, Clone)]
pub struct PcdField {
    pub name: String,
    pub ty: FieldType,
    /// Bytes per element: 1, 2, 4 or 8.
    pub size: usize,
    /// Elements per point.
    pub count: usize,
}

/// A decoded PCD file: the xyz cloud plus access to every other field.
#[derive(Debug, Clone)]
pub struct PcdFile {
    pub cloud: PointCloud,
    pub fields: Vec<PcdField>,
    /// Each field's first element for every point, as f64 (same order as `fields`).
    columns: Vec<Vec<f64>>,
}

impl PcdFile {
    /// The first element of field `name` for every point, or `None` if absent.
    pub fn field(&self, name: &str) -> Option<&[f64]> {
        let k = self.fields.iter().position(|f| f.name == name)?;
        Some(&self.columns[k])
    }
}

/// Reads a PCD file.
pub fn read_pcd(path: &Path) -> Result<PcdFile, CloudError> {
    let bytes = super::read_file(path)?;
    parse_pcd(&bytes, path)
}

struct Header {
    fields: Vec<PcdField>,
    width: usize,
    height: usize,
    points: usize,
    viewpoint: Isometry3<f64>,
    data: DataKind,
    data_offset: usize,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum DataKind {
    Ascii,
    Binary,
    BinaryCompressed,
}

/// Parses PCD bytes; `path` only names the source in errors.
pub fn parse_pcd(bytes: &[u8], path: &Path) -> Result<PcdFile, CloudError> {
    let header = parse_header(bytes, path)?;
    let xyz = ["x", "y", "z"].map(|c| header.fields.iter().position(|f| f.name == c));
    let [Some(ix), Some(iy), Some(iz)] = xyz else {
        return Err(CloudError::Header {
            path: path.into(),
            what: "FIELDS must include x, y and z".into(),
        });
    };
    let body = &bytes[header.data_offset..];
    let point_step: usize = header.fields.iter().map(|f| f.size * f.count).sum();
    let data_err = |what: String| CloudError::Data {
        path: path.into(),
        what,
    };
    let n = header.points;
    let columns = match header.data {
        DataKind::Binary => {
            let need = n
                .checked_mul(point_step)
                .ok_or_else(|| data_err("POINTS × point size overflows".into()))?;
            if body.len() < need {
                return Err(data_err(format!(
                    "POINTS {n} × {point_step} bytes needs {need} bytes, file has {}",
                    body.len()
                )));
            }
            decode_columns(&header.fields, n, |field_offset, size, i| {
                let at = i * point_step + field_offset;
                &body[at..at + size]
            })
        }
        DataKind::BinaryCompressed => {
            if body.len() < 8 {
                return Err(data_err("missing compressed-size words".into()));
            }
            let compressed = u32::from_le_bytes([body[0], body[1], body[2], body[3]]) as usize;
            let raw = u32::from_le_bytes([body[4], body[5], body[6], body[7]]) as usize;
            let need = n
                .checked_mul(point_step)
                .ok_or_else(|| data_err("POINTS × point size overflows".into()))?;
            if raw != need {
                return Err(data_err(format!(
                    "uncompressed size {raw} bytes does not match POINTS {n} × {point_step} bytes"
                )));
            }
            if body.len() - 8 < compressed {
                return Err(data_err(format!(
                    "compressed block of {compressed} bytes, file has {}",
                    body.len() - 8
                )));
            }
            if raw > super::lzf::max_expansion(compressed) {
                return Err(data_err(format!(
                    "{compressed} compressed bytes cannot expand to the declared {raw}"
                )));
            }
            let soa = super::lzf::decompress(&body[8..8 + compressed], raw)
                .map_err(|e| data_err(format!("LZF: {e}")))?;
            // Structure of arrays: each field's block holds all points.
            let mut starts = Vec::with_capacity(header.fields.len());
            let mut at = 0;
            for f in &header.fields {
                starts.push(at);
                at += f.size * f.count * n;
            }
            let fields = &header.fields;
            decode_columns(fields, n, |field_offset, size, i| {
                // Map the AoS offset back to its field.
                let k = field_index_at(fields, field_offset);
                let at = starts[k] + i * fields[k].size * fields[k].count;
                &soa[at..at + size]
            })
        }
        DataKind::Ascii => decode_ascii(&header.fields, n, body, path)?,
    };

    let points = (0..n)
        .map(|i| {
            [
                columns[ix][i] as f32,
                columns[iy][i] as f32,
                columns[iz][i] as f32,
            ]
        })
        .collect();
    let (width, height) = if header.height > 1 {
        (header.width, header.height)
    } else {
        (n, 1)
    };
    Ok(PcdFile {
        cloud: PointCloud {
            points,
            width,
            height,
            cloud_from_sensor: header.viewpoint,
        },
        fields: header.fields,
        columns,
    })
}

fn field_index_at(fields: &[PcdField], offset: usize) -> usize {
    let mut at = 0;
    for (k, f) in fields.iter().enumerate() {
        if offset < at + f.size * f.count {
            return k;
        }
        at += f.size * f.count;
    }
    fields.len() - 1
}

/// Decodes each field's first element for all `n` points. `element(offset, size, i)`
/// returns the bytes of point `i`'s element at AoS byte `offset`.
fn decode_columns<'a>(
    fields: &[PcdField],
    n: usize,
    element: impl Fn(usize, usize, usize) -> &'a [u8],
) -> Vec<Vec<f64>> {
    let mut offset = 0;
    let mut columns = Vec::with_capacity(fields.len());
    for f in fields {
        let column = (0..n)
            .map(|i| scalar_le(f.ty, element(offset, f.size, i)))
            .collect();
        columns.push(column);
        offset += f.size * f.count;
    }
    columns
}

fn scalar_le(ty: FieldType, b: &[u8]) -> f64 {
    match (ty, b.len()) {
        (FieldType::Float, 4) => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        (FieldType::Float, 8) => f64::from_le_bytes(b.try_into().unwrap_or([0; 8])),
        (FieldType::Uint, 1) => b[0] as f64,
        (FieldType::Int, 1) => b[0] as i8 as f64,
        (FieldType::Uint, 2) => u16::from_le_bytes([b[0], b[1]]) as f64,
        (FieldType::Int, 2) => i16::from_le_bytes([b[0], b[1]]) as f64,
        (FieldType::Uint, 4) => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        (FieldType::Int, 4) => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        (FieldType::Uint, 8) => u64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as f64,
        (FieldType::Int, 8) => i64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as f64,
        // Sizes are validated in the header; anything else cannot occur.
        _ => f64::NAN,
    }
}

fn decode_ascii(
    fields: &[PcdField],
    n: usize,
    body: &[u8],
    path: &Path,
) -> Result<Vec<Vec<f64>>, CloudError> {
    let text = std::str::from_utf8(body).map_err(|e| CloudError::Data {
        path: path.into(),
        what: format!("ascii data is not UTF-8 at byte {}", e.valid_up_to()),
    })?;
    let per_point: usize = fields.iter().map(|f| f.count).sum();
    // Each value takes at least two bytes ("0 "): bound the allocation by the file.
    if n.saturating_mul(per_point).saturating_mul(2) > body.len() + 1 {
        return Err(CloudError::Data {
            path: path.into(),
            what: format!(
                "POINTS {n} cannot fit in {} bytes of ascii data",
                body.len()
            ),
        });
    }
    let mut columns: Vec<Vec<f64>> = fields.iter().map(|_| Vec::with_capacity(n)).collect();
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    for i in 0..n {
        let Some(line) = lines.next() else {
            return Err(CloudError::Data {
                path: path.into(),
                what: format!("POINTS says {n}, data ends after {i} points"),
            });
        };
        let mut tokens = line.split_ascii_whitespace();
        for (k, f) in fields.iter().enumerate() {
            for c in 0..f.count {
                let Some(tok) = tokens.next() else {
                    return Err(CloudError::Data {
                        path: path.into(),
                        what: format!("point {i}: too few values (field {})", f.name),
                    });
                };
                let v = parse_ascii_value(tok).ok_or_else(|| CloudError::Data {
                    path: path.into(),
                    what: format!("point {i}: field {}: cannot parse {tok:?}", f.name),
                })?;
                if c == 0 {
                    columns[k].push(v);
                }
            }
        }
    }
    Ok(columns)
}

fn parse_ascii_value(tok: &str) -> Option<f64> {
    match tok.to_ascii_lowercase().as_str() {
        "nan" | "-nan" => Some(f64::NAN),
        "inf" | "+inf" => Some(f64::INFINITY),
        "-inf" => Some(f64::NEG_INFINITY),
        _ => tok.parse().ok(),
    }
}

fn parse_header(bytes: &[u8], path: &Path) -> Result<Header, CloudError> {
    let err = |what: String| CloudError::Header {
        path: PathBuf::from(path),
        what,
    };
    let mut names: Option<Vec<String>> = None;
    let mut sizes: Option<Vec<usize>> = None;
    let mut types: Option<Vec<FieldType>> = None;
    let mut counts: Option<Vec<usize>> = None;
    let mut width = None;
    let mut height = None;
    let mut points = None;
    let mut viewpoint = Isometry3::identity();
    let mut at = 0;
    loop {
        if at >= bytes.len() {
            return Err(err("no DATA line".into()));
        }
        let end = bytes[at..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |p| at + p);
        if end - at > 64 * 1024 {
            return Err(err("header line longer than 64 KiB".into()));
        }
        let line = std::str::from_utf8(&bytes[at..end])
            .map_err(|_| err("header is not text".into()))?
            .trim();
        at = (end + 1).min(bytes.len());
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut it = line.split_ascii_whitespace();
        let key = it.next().unwrap_or_default().to_ascii_uppercase();
        let rest: Vec<&str> = it.collect();
        let num = |v: &str, key: &str| -> Result<usize, CloudError> {
            v.parse::<usize>()
                .map_err(|_| err(format!("{key}: {v:?} is not a count")))
        };
        match key.as_str() {
            "VERSION" => {}
            "FIELDS" | "COLUMNS" => names = Some(rest.iter().map(|s| s.to_string()).collect()),
            "SIZE" => {
                let v = rest
                    .iter()
                    .map(|s| num(s, "SIZE"))
                    .collect::<Result<Vec<_>, _>>()?;
                if let Some(bad) = v.iter().find(|s| ![1, 2, 4, 8].contains(*s)) {
                    return Err(err(format!("SIZE {bad} is not 1, 2, 4 or 8")));
                }
                sizes = Some(v);
            }
            "TYPE" => {
                let v = rest
                    .iter()
                    .map(|s| match *s {
                        "F" | "f" => Ok(FieldType::Float),
                        "U" | "u" => Ok(FieldType::Uint),
                        "I" | "i" => Ok(FieldType::Int),
                        other => Err(err(format!("TYPE {other:?} is not F, U or I"))),
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                types = Some(v);
            }
            "COUNT" => {
                let v = rest
                    .iter()
                    .map(|s| num(s, "COUNT"))
                    .collect::<Result<Vec<_>, _>>()?;
                if let Some(bad) = v.iter().find(|c| **c == 0 || **c > 4096) {
                    return Err(err(format!("COUNT {bad} outside 1..=4096")));
                }
                counts = Some(v);
            }
            "WIDTH" => width = Some(num(rest.first().copied().unwrap_or(""), "WIDTH")?),
            "HEIGHT" => height = Some(num(rest.first().copied().unwrap_or(""), "HEIGHT")?),
            "POINTS" => points = Some(num(rest.first().copied().unwrap_or(""), "POINTS")?),
            "VIEWPOINT" => viewpoint = parse_viewpoint(&rest).map_err(err)?,
            "DATA" => {
                let data = match rest.first().map(|s| s.to_ascii_lowercase()).as_deref() {
                    Some("ascii") => DataKind::Ascii,
                    Some("binary") => DataKind::Binary,
                    Some("binary_compressed") => DataKind::BinaryCompressed,
                    other => return Err(err(format!("DATA {other:?} is not supported"))),
                };
                let names = names.ok_or_else(|| err("no FIELDS line".into()))?;
                let sizes = sizes.ok_or_else(|| err("no SIZE line".into()))?;
                let types = types.ok_or_else(|| err("no TYPE line".into()))?;
                let counts = counts.unwrap_or_else(|| vec![1; names.len()]);
                if sizes.len() != names.len()
                    || types.len() != names.len()
                    || counts.len() != names.len()
                {
                    return Err(err(format!(
                        "FIELDS has {} entries, SIZE {}, TYPE {}, COUNT {}",
                        names.len(),
                        sizes.len(),
                        types.len(),
                        counts.len()
                    )));
                }
                let fields: Vec<PcdField> = (0..names.len())
                    .map(|k| PcdField {
                        name: names[k].clone(),
                        ty: types[k],
                        size: sizes[k],
                        count: counts[k],
                    })
                    .collect();
                if let Some(f) = fields
                    .iter()
                    .find(|f| f.ty == FieldType::Float && f.size != 4 && f.size != 8)
                {
                    return Err(err(format!("field {}: float of size {}", f.name, f.size)));
                }
                let width = width.ok_or_else(|| err("no WIDTH line".into()))?;
                let height = height.unwrap_or(1);
                let declared = width
                    .checked_mul(height)
                    .ok_or_else(|| err("WIDTH × HEIGHT overflows".into()))?;
                let points = points.unwrap_or(declared);
                if points != declared {
                    return Err(err(format!(
                        "POINTS {points} differs from WIDTH {width} × HEIGHT {height}"
                    )));
                }
                if points > MAX_POINTS {
                    return Err(err(format!(
                        "POINTS {points} exceeds the limit {MAX_POINTS}"
                    )));
                }
                return Ok(Header {
                    fields,
                    width,
                    height,
                    points,
                    viewpoint,
                    data,
                    data_offset: at,
                });
            }
            _ => return Err(err(format!("unknown header line {key:?}"))),
        }
    }
}

/// `VIEWPOINT tx ty tz qw qx qy qz` → `cloud_from_sensor`.
fn parse_viewpoint(v: &[&str]) -> Result<Isometry3<f64>, String> {
    if v.len() != 7 {
        return Err(format!("VIEWPOINT needs 7 numbers, has {}", v.len()));
    }
    let mut x = [0.0f64; 7];
    for (k, s) in v.iter().enumerate() {
        x[k] = s
            .parse()
            .ok()
            .filter(|f: &f64| f.is_finite())
            .ok_or_else(|| format!("VIEWPOINT: {s:?} is not a finite number"))?;
    }
    let q = Quaternion::new(x[3], x[4], x[5], x[6]);
    // An all-zero quaternion is written by some tools for "no rotation".
    let rotation = if q.norm() < 1e-9 {
        UnitQuaternion::identity()
    } else {
        UnitQuaternion::from_quaternion(q)
    };
    Ok(Isometry3::from_parts(
        Translation3::new(x[0], x[1], x[2]),
        rotation,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<PcdFile, CloudError> {
        parse_pcd(text.as_bytes(), Path::new("test.pcd"))
    }

    const HEAD: &str = "VERSION .7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F I\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n";

    #[test]
    fn ascii_with_int_rgb_and_no_viewpoint() {
        let pcd = parse(&format!("{HEAD}1 2 3 0\nnan 0 0 -5\n")).unwrap();
        assert_eq!(pcd.cloud.points[0], [1.0, 2.0, 3.0]);
        assert!(pcd.cloud.points[1][0].is_nan());
        assert_eq!(pcd.field("rgb").unwrap(), &[0.0, -5.0]);
        assert_eq!(pcd.cloud.cloud_from_sensor, Isometry3::identity());
    }

    #[test]
    fn ascii_short_data_is_an_error_naming_the_file() {
        let e = parse(&format!("{HEAD}1.25 2.25 3.25 10\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("test.pcd") && e.contains("ends after 1"), "{e}");
    }

    #[test]
    fn lying_point_count_does_not_allocate() {
        let head = HEAD
            .replace("WIDTH 2", "WIDTH 40000000")
            .replace("POINTS 2", "POINTS 40000000");
        let e = parse(&format!("{head}1 2 3 0\n")).unwrap_err().to_string();
        assert!(e.contains("cannot fit"), "{e}");
    }

    #[test]
    fn binary_roundtrip_and_truncation() {
        let mut bytes =
            b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nDATA binary\n".to_vec();
        for v in [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let pcd = parse_pcd(&bytes, Path::new("b.pcd")).unwrap();
        assert_eq!(pcd.cloud.points, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        let e = parse_pcd(&bytes[..bytes.len() - 1], Path::new("b.pcd"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("needs 24 bytes"), "{e}");
    }

    #[test]
    fn viewpoint_is_cloud_from_sensor_and_zero_quaternion_is_identity() {
        let head = HEAD.replace("POINTS 2", "VIEWPOINT 1 2 3 0 0 0 0\nPOINTS 2");
        let pcd = parse(&format!("{head}1 2 3 0\n0 0 0 0\n")).unwrap();
        assert_eq!(
            pcd.cloud.sensor_origin(),
            nalgebra::Point3::new(1.0, 2.0, 3.0)
        );
        assert_eq!(
            pcd.cloud.cloud_from_sensor.rotation,
            UnitQuaternion::identity()
        );
    }

    #[test]
    fn header_errors_name_the_key() {
        let e = parse(&HEAD.replace("TYPE F F F I", "TYPE F F F Q"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("TYPE"), "{e}");
        let e = parse(&HEAD.replace("FIELDS x y z rgb", "FIELDS a b c d"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("x, y and z"), "{e}");
    }
}
