//! STL, the mesh format URDF collision geometry and object models come in:
//! binary (when the triangle count matches the file's size) or ASCII.
//! Decoding only: a triangle soup, three vertices per triangle.

use nalgebra::Point3;

/// Three finite coordinates from the rest of text line `n` (0-based).
pub fn parse_vertex<'a>(
    it: impl Iterator<Item = &'a str>,
    n: usize,
) -> Result<Point3<f64>, String> {
    let c: Vec<f64> = it
        .take(3)
        .map(|s| s.parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("line {}: bad vertex", n + 1))?;
    if c.len() != 3 || c.iter().any(|v| !v.is_finite()) {
        return Err(format!("line {}: a vertex needs 3 finite numbers", n + 1));
    }
    Ok(Point3::new(c[0], c[1], c[2]))
}

/// The triangles of STL `bytes` as consecutive vertex triples.
pub fn triangle_soup(bytes: &[u8]) -> Result<Vec<Point3<f64>>, String> {
    let mut vertices = Vec::new();
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        if bytes.len() == 84 + n.saturating_mul(50) {
            vertices.reserve(3 * n);
            for k in 0..n {
                let t = &bytes[84 + 50 * k..];
                for v in 0..3 {
                    let c = |i: usize| {
                        let at = 12 + 12 * v + 4 * i;
                        f32::from_le_bytes([t[at], t[at + 1], t[at + 2], t[at + 3]]) as f64
                    };
                    let p = Point3::new(c(0), c(1), c(2));
                    if !p.coords.iter().all(|x| x.is_finite()) {
                        return Err(format!("triangle {k}: a vertex is not finite"));
                    }
                    vertices.push(p);
                }
            }
            return Ok(vertices);
        }
    }
    let text = std::str::from_utf8(bytes).map_err(|_| {
        "neither binary STL (size does not match its triangle count) nor ASCII".to_string()
    })?;
    for (n, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        if it.next() == Some("vertex") {
            vertices.push(parse_vertex(it, n)?);
        }
    }
    if vertices.len() < 3 || vertices.len() % 3 != 0 {
        return Err(format!(
            "{} vertices do not make whole triangles",
            vertices.len()
        ));
    }
    Ok(vertices)
}
