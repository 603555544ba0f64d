//! Point clouds: the in-memory type every stage takes, and the file formats
//! (PCD, PLY) that produce it.
//!
//! Points are stored as `f32` xyz in the *cloud frame* — the frame the file or
//! the sensor wrote them in (for a camera, the optical frame: x right, y down,
//! z forward). A point that is not finite means "no return" and is kept in
//! place in an organized cloud so that pixel neighbourhoods stay valid.
//!
//! Decoders never trust a declared size: every count is checked against the
//! bytes actually present before anything is allocated.

mod lzf;
pub mod pcd;
pub mod ply;
pub mod stl;
pub mod wire;

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3};

/// A point cloud in its own frame ("cloud frame").
#[derive(Debug, Clone)]
pub struct PointCloud {
    /// Points in the cloud frame, metres. Non-finite = no return.
    pub points: Vec<[f32; 3]>,
    /// Columns of an organized cloud; the point count for an unorganized one.
    pub width: usize,
    /// Rows of an organized cloud; 1 for an unorganized one.
    pub height: usize,
    /// Where the sensor was, as `cloud_from_sensor`: maps points in the sensor
    /// (optical) frame into the cloud frame. Identity when the source gave
    /// none — the points are then taken to be in the sensor frame.
    pub cloud_from_sensor: Isometry3<f64>,
}

impl PointCloud {
    /// An unorganized cloud whose points are in the sensor frame.
    pub fn unorganized(points: Vec<[f32; 3]>) -> Self {
        let width = points.len();
        Self {
            points,
            width,
            height: 1,
            cloud_from_sensor: Isometry3::identity(),
        }
    }

    /// True when the points form a `width × height` image (row-major).
    pub fn is_organized(&self) -> bool {
        self.height > 1 && self.width * self.height == self.points.len()
    }

    /// Number of points with finite coordinates.
    pub fn finite_count(&self) -> usize {
        self.points.iter().filter(|p| is_finite(p)).count()
    }

    /// The sensor origin in the cloud frame.
    pub fn sensor_origin(&self) -> Point3<f64> {
        self.cloud_from_sensor.translation.vector.into()
    }
}

/// True when all three coordinates are finite.
#[inline]
pub fn is_finite(p: &[f32; 3]) -> bool {
    p[0].is_finite() && p[1].is_finite() && p[2].is_finite()
}

/// What went wrong reading a cloud file. Every variant names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CloudError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: header: {what}")]
    Header { path: PathBuf, what: String },
    #[error("{path}: data: {what}")]
    Data { path: PathBuf, what: String },
    #[error("{path}: unknown cloud format (expected .pcd or .ply)")]
    UnknownFormat { path: PathBuf },
}

/// Reads a PCD or PLY file by its extension.
pub fn read_cloud(path: &Path) -> Result<PointCloud, CloudError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("pcd") => pcd::read_pcd(path).map(|pcd| pcd.cloud),
        Some("ply") => ply::read_ply(path),
        _ => Err(CloudError::UnknownFormat { path: path.into() }),
    }
}

pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>, CloudError> {
    std::fs::read(path).map_err(|source| CloudError::Io {
        path: path.into(),
        source,
    })
}
