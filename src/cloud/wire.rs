//! Decoding clouds from the wire: `PointCloud2`-shaped points, quantized
//! int16 xyz, and 16-bit / float depth images, each optionally compressed
//! (zstd or LZ4 frames). And the matching encoders, for clients and tests.
//!
//! Every size is checked before it is allocated: the declared dimensions give
//! the exact decompressed size, which must be within [`Limits`]; a stream
//! that would produce more is cut off and refused, never buffered. Output
//! points are in the sensor (optical) frame; no return is NaN.

use std::io::Read;

use super::PointCloud;

/// Upper bounds on what one request may make the server allocate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Most points in one cloud or depth image.
    pub max_points: usize,
    /// Most bytes of one decompressed body.
    pub max_decompressed_bytes: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_points: 4_000_000,
            max_decompressed_bytes: 64 << 20,
        }
    }
}

/// How a body is compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Codec {
    None,
    Zstd,
    Lz4,
}

impl Codec {
    /// The name used on the command line and in JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Zstd => "zstd",
            Self::Lz4 => "lz4",
        }
    }
}

impl std::fmt::Display for Codec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Codec {
    type Err = String;

    /// `none`, `zstd` or `lz4`; the error names the choices.
    fn from_str(s: &str) -> Result<Self, String> {
        [Self::None, Self::Zstd, Self::Lz4]
            .into_iter()
            .find(|c| c.as_str() == s)
            .ok_or_else(|| format!("codec {s:?}: not one of none, zstd, lz4"))
    }
}

/// A bad body, naming the field and the limit or mismatch.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {problem}")]
pub struct WireError {
    /// The request field at fault, e.g. `point_cloud.data`.
    pub field: String,
    pub problem: String,
}

fn bad(field: &str, problem: impl Into<String>) -> WireError {
    WireError {
        field: field.to_string(),
        problem: problem.into(),
    }
}

/// A body's bytes after decompression: the declared sizes are checked
/// against the limits first, then the stream is decompressed to exactly
/// `bytes`. `section` names the body (`point_cloud`, …) in errors.
fn body<'a>(
    section: &str,
    points: u64,
    bytes: u64,
    data: &'a [u8],
    codec: Codec,
    limits: &Limits,
) -> Result<std::borrow::Cow<'a, [u8]>, WireError> {
    let field = format!("{section}.data");
    let bytes = check_size(&field, points, bytes, limits)?;
    decompress(data, codec, bytes, &field)
}

/// Checks a declared size against the limits before anything is allocated.
fn check_size(field: &str, points: u64, bytes: u64, limits: &Limits) -> Result<usize, WireError> {
    if points > limits.max_points as u64 {
        return Err(bad(
            field,
            format!("{points} points exceed the limit of {}", limits.max_points),
        ));
    }
    if bytes > limits.max_decompressed_bytes as u64 {
        return Err(bad(
            field,
            format!(
                "{bytes} bytes exceed the limit of {} bytes",
                limits.max_decompressed_bytes
            ),
        ));
    }
    Ok(bytes as usize)
}

/// Decompresses `data` into exactly `expected` bytes (already within limits).
pub fn decompress<'a>(
    data: &'a [u8],
    codec: Codec,
    expected: usize,
    field: &str,
) -> Result<std::borrow::Cow<'a, [u8]>, WireError> {
    let read_exact = |reader: &mut dyn Read| -> Result<Vec<u8>, WireError> {
        let mut out = Vec::with_capacity(expected);
        reader
            .take(expected as u64 + 1)
            .read_to_end(&mut out)
            .map_err(|e| bad(field, format!("cannot decompress: {e}")))?;
        if out.len() != expected {
            let got = if out.len() > expected {
                "more than".to_string()
            } else {
                out.len().to_string()
            };
            return Err(bad(
                field,
                format!("decompresses to {got} bytes, expected {expected}"),
            ));
        }
        Ok(out)
    };
    match codec {
        Codec::None => {
            if data.len() != expected {
                return Err(bad(
                    field,
                    format!("{} bytes, expected {expected}", data.len()),
                ));
            }
            Ok(std::borrow::Cow::Borrowed(data))
        }
        Codec::Zstd => {
            let mut d = zstd::stream::read::Decoder::with_buffer(data)
                .map_err(|e| bad(field, format!("zstd: {e}")))?;
            read_exact(&mut d).map(std::borrow::Cow::Owned)
        }
        Codec::Lz4 => {
            let mut d = lz4_flex::frame::FrameDecoder::new(data);
            read_exact(&mut d).map(std::borrow::Cow::Owned)
        }
    }
}

/// Compresses `data` (for clients and tests).
pub fn compress(data: &[u8], codec: Codec) -> Vec<u8> {
    match codec {
        Codec::None => data.to_vec(),
        Codec::Zstd => {
            zstd::bulk::compress(data, 3).expect("zstd compression of an in-memory buffer")
        }
        Codec::Lz4 => {
            let mut enc = lz4_flex::frame::FrameEncoder::new(Vec::new());
            std::io::Write::write_all(&mut enc, data).expect("writing to a Vec");
            enc.finish().expect("finishing an in-memory LZ4 frame")
        }
    }
}

/// `sensor_msgs/PointField` datatypes.
pub mod datatype {
    pub const INT8: u32 = 1;
    pub const UINT8: u32 = 2;
    pub const INT16: u32 = 3;
    pub const UINT16: u32 = 4;
    pub const INT32: u32 = 5;
    pub const UINT32: u32 = 6;
    pub const FLOAT32: u32 = 7;
    pub const FLOAT64: u32 = 8;
}

/// One field of a `PointCloud2`.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    pub name: String,
    pub offset: u32,
    pub datatype: u32,
    pub count: u32,
}

/// A `PointCloud2`-shaped body.
#[derive(Debug, Clone)]
pub struct PointCloud2<'a> {
    pub height: u32,
    pub width: u32,
    pub fields: Vec<Field>,
    pub is_bigendian: bool,
    pub point_step: u32,
    pub row_step: u32,
    pub data: &'a [u8],
    pub codec: Codec,
}

fn datatype_size(dt: u32) -> Option<u32> {
    Some(match dt {
        datatype::INT8 | datatype::UINT8 => 1,
        datatype::INT16 | datatype::UINT16 => 2,
        datatype::INT32 | datatype::UINT32 | datatype::FLOAT32 => 4,
        datatype::FLOAT64 => 8,
        _ => return None,
    })
}

/// Decodes a `PointCloud2` (x, y, z as FLOAT32 or FLOAT64).
pub fn decode_point_cloud2(pc: &PointCloud2<'_>, limits: &Limits) -> Result<PointCloud, WireError> {
    const F: &str = "point_cloud";
    for (k, f) in pc.fields.iter().enumerate() {
        let size = datatype_size(f.datatype).ok_or_else(|| {
            bad(
                &format!("{F}.fields[{k}].datatype"),
                format!("{} is not a PointField datatype (1–8)", f.datatype),
            )
        })?;
        let end = f.offset as u64 + size as u64 * f.count.max(1) as u64;
        if end > pc.point_step as u64 {
            return Err(bad(
                &format!("{F}.fields[{k}]"),
                format!(
                    "field {:?} ends at byte {end}, past point_step {}",
                    f.name, pc.point_step
                ),
            ));
        }
    }
    let find = |name: &str| -> Result<(usize, bool), WireError> {
        let f = pc
            .fields
            .iter()
            .find(|f| f.name == name)
            .ok_or_else(|| bad(&format!("{F}.fields"), format!("no {name:?} field")))?;
        match f.datatype {
            datatype::FLOAT32 => Ok((f.offset as usize, false)),
            datatype::FLOAT64 => Ok((f.offset as usize, true)),
            other => Err(bad(&format!("{F}.fields"), format!("field {name:?} has datatype {other}; x, y, z must be FLOAT32 (7) or FLOAT64 (8)"))),
        }
    };
    let (x, y, z) = (find("x")?, find("y")?, find("z")?);
    if pc.height == 0 || pc.width == 0 {
        return Err(bad(F, "empty cloud: height and width must be positive"));
    }
    if (pc.row_step as u64) < pc.width as u64 * pc.point_step as u64 {
        return Err(bad(
            &format!("{F}.row_step"),
            format!(
                "{} is less than width {} × point_step {}",
                pc.row_step, pc.width, pc.point_step
            ),
        ));
    }
    let n = pc.height as u64 * pc.width as u64;
    let body = body(
        F,
        n,
        pc.height as u64 * pc.row_step as u64,
        pc.data,
        pc.codec,
        limits,
    )?;
    let big = pc.is_bigendian;
    let step = pc.point_step as usize;
    let mut points = Vec::with_capacity(n as usize);
    if !big && !x.1 && !y.1 && !z.1 {
        // The common layout: little-endian FLOAT32 x, y, z.
        let f = |b: &[u8], at: usize| f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]);
        for r in 0..pc.height as usize {
            let row = &body[r * pc.row_step as usize..][..pc.width as usize * step];
            points.extend(
                row.chunks_exact(step)
                    .map(|p| [f(p, x.0), f(p, y.0), f(p, z.0)]),
            );
        }
    } else {
        let read = |at: usize, f64_: bool| -> f32 {
            if f64_ {
                let b: [u8; 8] = body[at..at + 8]
                    .try_into()
                    .expect("8 bytes checked against point_step");
                (if big {
                    f64::from_be_bytes(b)
                } else {
                    f64::from_le_bytes(b)
                }) as f32
            } else {
                let b: [u8; 4] = body[at..at + 4]
                    .try_into()
                    .expect("4 bytes checked against point_step");
                if big {
                    f32::from_be_bytes(b)
                } else {
                    f32::from_le_bytes(b)
                }
            }
        };
        for r in 0..pc.height as usize {
            for c in 0..pc.width as usize {
                let base = r * pc.row_step as usize + c * step;
                points.push([
                    read(base + x.0, x.1),
                    read(base + y.0, y.1),
                    read(base + z.0, z.1),
                ]);
            }
        }
    }
    Ok(PointCloud {
        points,
        width: pc.width as usize,
        height: pc.height as usize,
        cloud_from_sensor: nalgebra::Isometry3::identity(),
    })
}

/// Encodes a cloud as a little-endian FLOAT32 x, y, z `PointCloud2` body
/// (12-byte points); returns `(data, point_step, row_step)`.
pub fn encode_xyz_f32(cloud: &PointCloud, codec: Codec) -> (Vec<u8>, u32, u32) {
    let mut raw = Vec::with_capacity(cloud.points.len() * 12);
    for p in &cloud.points {
        for v in p {
            raw.extend_from_slice(&v.to_le_bytes());
        }
    }
    (compress(&raw, codec), 12, 12 * cloud.width as u32)
}

/// The value meaning "no return" in a quantized cloud.
pub const QUANTIZED_NONE: i16 = i16::MIN;

/// A quantized body: point = origin + scale × q.
#[derive(Debug, Clone)]
pub struct Quantized<'a> {
    pub height: u32,
    pub width: u32,
    pub scale_m: f64,
    pub origin: [f64; 3],
    pub data: &'a [u8],
    pub codec: Codec,
}

/// Decodes a quantized cloud.
pub fn decode_quantized(q: &Quantized<'_>, limits: &Limits) -> Result<PointCloud, WireError> {
    const F: &str = "quantized";
    if !(q.scale_m.is_finite() && q.scale_m > 0.0 && q.scale_m <= 1.0) {
        return Err(bad(
            &format!("{F}.scale_m"),
            format!("{} must be in (0, 1] m", q.scale_m),
        ));
    }
    if q.origin.iter().any(|v| !v.is_finite() || v.abs() > 1e4) {
        return Err(bad(
            &format!("{F}.origin"),
            "must be finite and within ±10 km",
        ));
    }
    if q.height == 0 || q.width == 0 {
        return Err(bad(F, "empty cloud: height and width must be positive"));
    }
    let n = q.height as u64 * q.width as u64;
    let body = body(F, n, n * 6, q.data, q.codec, limits)?;
    // f32 arithmetic: 32767 units of at most 1 m stay exact to ~2 µm.
    let o = q.origin.map(|v| v as f32);
    let k = q.scale_m as f32;
    let mut points = Vec::with_capacity(n as usize);
    points.extend(body.chunks_exact(6).map(|c| {
        let a = i16::from_le_bytes([c[0], c[1]]);
        let b = i16::from_le_bytes([c[2], c[3]]);
        let d = i16::from_le_bytes([c[4], c[5]]);
        if a == QUANTIZED_NONE && b == QUANTIZED_NONE && d == QUANTIZED_NONE {
            [f32::NAN; 3]
        } else {
            [
                o[0] + k * a as f32,
                o[1] + k * b as f32,
                o[2] + k * d as f32,
            ]
        }
    }));
    Ok(PointCloud {
        points,
        width: q.width as usize,
        height: q.height as usize,
        cloud_from_sensor: nalgebra::Isometry3::identity(),
    })
}

/// Quantizes a cloud with `scale_m` about `origin`; points out of the int16
/// range become "no return". Returns the compressed body.
pub fn encode_quantized(
    cloud: &PointCloud,
    scale_m: f64,
    origin: [f64; 3],
    codec: Codec,
) -> Vec<u8> {
    let mut raw = Vec::with_capacity(cloud.points.len() * 6);
    for p in &cloud.points {
        let q = [0, 1, 2].map(|k| ((p[k] as f64 - origin[k]) / scale_m).round());
        let ok = q
            .iter()
            .all(|v| v.is_finite() && *v > i16::MIN as f64 && *v <= i16::MAX as f64);
        for v in q {
            let v = if ok { v as i16 } else { QUANTIZED_NONE };
            raw.extend_from_slice(&v.to_le_bytes());
        }
    }
    compress(&raw, codec)
}

/// Depth encodings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DepthEncoding {
    /// uint16 millimetres.
    U16Mm,
    /// float32 metres.
    F32M,
}

/// A depth image body with its intrinsics.
#[derive(Debug, Clone)]
pub struct Depth<'a> {
    pub width: u32,
    pub height: u32,
    pub encoding: DepthEncoding,
    pub is_bigendian: bool,
    pub step: u32,
    pub data: &'a [u8],
    pub codec: Codec,
    /// Row-major K: fx, 0, cx, 0, fy, cy, 0, 0, 1 [px].
    pub k: [f64; 9],
}

/// Back-projects a depth image to an organized cloud in the optical frame.
pub fn decode_depth(d: &Depth<'_>, limits: &Limits) -> Result<PointCloud, WireError> {
    const F: &str = "depth";
    let (fx, cx, fy, cy) = (d.k[0], d.k[2], d.k[4], d.k[5]);
    if !(fx.is_finite()
        && fy.is_finite()
        && fx > 0.0
        && fy > 0.0
        && cx.is_finite()
        && cy.is_finite())
    {
        return Err(bad(
            &format!("{F}.camera_info.k"),
            "fx and fy must be positive and cx, cy finite",
        ));
    }
    if d.width == 0 || d.height == 0 {
        return Err(bad(F, "empty image: height and width must be positive"));
    }
    let px = match d.encoding {
        DepthEncoding::U16Mm => 2,
        DepthEncoding::F32M => 4,
    };
    if (d.step as u64) < d.width as u64 * px {
        return Err(bad(
            &format!("{F}.step"),
            format!("{} is less than width {} × {px} bytes", d.step, d.width),
        ));
    }
    let n = d.width as u64 * d.height as u64;
    let body = body(
        F,
        n,
        d.height as u64 * d.step as u64,
        d.data,
        d.codec,
        limits,
    )?;
    // Per-column and per-row ray factors: two multiplications per pixel.
    let col: Vec<f32> = (0..d.width)
        .map(|u| ((u as f64 - cx) / fx) as f32)
        .collect();
    let (w, step) = (d.width as usize, d.step as usize);
    let mut points = Vec::with_capacity(n as usize);
    for v in 0..d.height as usize {
        let ry = ((v as f64 - cy) / fy) as f32;
        let row = &body[v * step..][..w * px as usize];
        let project = |c: f32, z: f32| {
            if z.is_finite() && z > 0.0 {
                [c * z, ry * z, z]
            } else {
                [f32::NAN; 3]
            }
        };
        match (d.encoding, d.is_bigendian) {
            (DepthEncoding::U16Mm, false) => {
                points.extend(row.chunks_exact(2).zip(&col).map(|(b, &c)| {
                    let mm = u16::from_le_bytes([b[0], b[1]]);
                    let z = mm as f32 * 1e-3;
                    if mm > 0 {
                        [c * z, ry * z, z]
                    } else {
                        [f32::NAN; 3]
                    }
                }))
            }
            (DepthEncoding::U16Mm, true) => points.extend(
                row.chunks_exact(2)
                    .zip(&col)
                    .map(|(b, &c)| project(c, u16::from_be_bytes([b[0], b[1]]) as f32 * 1e-3)),
            ),
            (DepthEncoding::F32M, big) => {
                points.extend(row.chunks_exact(4).zip(&col).map(|(b, &c)| {
                    let b = [b[0], b[1], b[2], b[3]];
                    project(
                        c,
                        if big {
                            f32::from_be_bytes(b)
                        } else {
                            f32::from_le_bytes(b)
                        },
                    )
                }))
            }
        }
    }
    Ok(PointCloud {
        points,
        width: d.width as usize,
        height: d.height as usize,
        cloud_from_sensor: nalgebra::Isometry3::identity(),
    })
}

/// Encodes an organized optical-frame cloud's z as a 16UC1 depth image (mm).
pub fn encode_depth_u16(cloud: &PointCloud, codec: Codec) -> Vec<u8> {
    let mut raw = Vec::with_capacity(cloud.points.len() * 2);
    for p in &cloud.points {
        let mm = if p[2].is_finite() && p[2] > 0.0 {
            (p[2] as f64 * 1e3).round().min(u16::MAX as f64) as u16
        } else {
            0
        };
        raw.extend_from_slice(&mm.to_le_bytes());
    }
    compress(&raw, codec)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> PointCloud {
        PointCloud {
            points: vec![
                [0.1, -0.2, 0.8],
                [f32::NAN; 3],
                [0.0, 0.0, 1.5],
                [-0.3, 0.25, 0.9],
            ],
            width: 2,
            height: 2,
            cloud_from_sensor: nalgebra::Isometry3::identity(),
        }
    }

    fn xyz_fields() -> Vec<Field> {
        ["x", "y", "z"]
            .iter()
            .enumerate()
            .map(|(k, n)| Field {
                name: n.to_string(),
                offset: 4 * k as u32,
                datatype: datatype::FLOAT32,
                count: 1,
            })
            .collect()
    }

    #[test]
    fn point_cloud2_roundtrips_in_every_codec() {
        let c = sample();
        for codec in [Codec::None, Codec::Zstd, Codec::Lz4] {
            let (data, point_step, row_step) = encode_xyz_f32(&c, codec);
            let pc = PointCloud2 {
                height: 2,
                width: 2,
                fields: xyz_fields(),
                is_bigendian: false,
                point_step,
                row_step,
                data: &data,
                codec,
            };
            let back = decode_point_cloud2(&pc, &Limits::default()).unwrap();
            assert_eq!(back.points[0], c.points[0]);
            assert!(back.points[1][0].is_nan());
            assert_eq!(back.points[3], c.points[3]);
        }
    }

    #[test]
    fn wrong_length_and_bad_datatype_name_the_field() {
        let c = sample();
        let (data, point_step, row_step) = encode_xyz_f32(&c, Codec::None);
        let mut pc = PointCloud2 {
            height: 2,
            width: 2,
            fields: xyz_fields(),
            is_bigendian: false,
            point_step,
            row_step,
            data: &data[..40],
            codec: Codec::None,
        };
        let e = decode_point_cloud2(&pc, &Limits::default()).unwrap_err();
        assert_eq!(e.field, "point_cloud.data");
        pc.data = &data;
        pc.fields[1].datatype = 9;
        let e = decode_point_cloud2(&pc, &Limits::default()).unwrap_err();
        assert_eq!(e.field, "point_cloud.fields[1].datatype");
    }

    #[test]
    fn zstd_bomb_is_refused_without_allocating_it() {
        // 256 MiB of zeros compresses to a few kilobytes.
        let zeros = vec![0u8; 1 << 20];
        let mut enc = zstd::stream::write::Encoder::new(Vec::new(), 3).unwrap();
        for _ in 0..256 {
            std::io::Write::write_all(&mut enc, &zeros).unwrap();
        }
        let bomb = enc.finish().unwrap();
        assert!(bomb.len() < 1 << 20);
        // Declared as a small cloud: the stream is cut at the expected size.
        let pc = PointCloud2 {
            height: 1,
            width: 100,
            fields: xyz_fields(),
            is_bigendian: false,
            point_step: 12,
            row_step: 1200,
            data: &bomb,
            codec: Codec::Zstd,
        };
        let e = decode_point_cloud2(&pc, &Limits::default()).unwrap_err();
        assert!(e.problem.contains("more than"), "{e}");
        // Declared as a huge cloud: refused by the limits before decompressing.
        let pc = PointCloud2 {
            height: 1 << 14,
            width: 1 << 14,
            row_step: 12 << 14,
            ..pc
        };
        let e = decode_point_cloud2(&pc, &Limits::default()).unwrap_err();
        assert!(e.problem.contains("limit"), "{e}");
    }

    #[test]
    fn quantized_and_depth_roundtrip_within_a_millimetre() {
        let c = sample();
        let q = encode_quantized(&c, 0.001, [0.0; 3], Codec::Zstd);
        let back = decode_quantized(
            &Quantized {
                height: 2,
                width: 2,
                scale_m: 0.001,
                origin: [0.0; 3],
                data: &q,
                codec: Codec::Zstd,
            },
            &Limits::default(),
        )
        .unwrap();
        for (a, b) in c.points.iter().zip(&back.points) {
            if a[0].is_nan() {
                assert!(b[0].is_nan());
            } else {
                assert!(
                    (0..3).all(|k| (a[k] - b[k]).abs() <= 0.0005 + 1e-6),
                    "{a:?} {b:?}"
                );
            }
        }
        let d = encode_depth_u16(&c, Codec::Lz4);
        let depth = Depth {
            width: 2,
            height: 2,
            encoding: DepthEncoding::U16Mm,
            is_bigendian: false,
            step: 4,
            data: &d,
            codec: Codec::Lz4,
            k: [500.0, 0.0, 0.5, 0.0, 500.0, 0.5, 0.0, 0.0, 1.0],
        };
        let back = decode_depth(&depth, &Limits::default()).unwrap();
        assert!((back.points[2][2] - 1.5).abs() < 1e-6);
        assert!(back.points[1][2].is_nan());
    }
}
