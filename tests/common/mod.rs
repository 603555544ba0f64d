//! Shared test helpers: where the real data lives; a test PKI.
#![allow(dead_code)]

pub mod pki;

use std::path::PathBuf;

/// `$GRASPD_DATA`, else `../shared/data` beside the repository.
pub fn data_dir() -> PathBuf {
    match std::env::var_os("GRASPD_DATA") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"),
    }
}

/// The path of a shared data file, or `None` (with a note) when the data is
/// absent. With `GRASPD_REQUIRE_DATA=1` (CI) a missing file fails the test.
pub fn data_file(rel: &str) -> Option<PathBuf> {
    let p = data_dir().join(rel);
    if p.exists() {
        return Some(p);
    }
    if std::env::var("GRASPD_REQUIRE_DATA").as_deref() == Ok("1") {
        panic!(
            "GRASPD_REQUIRE_DATA=1 but {} is missing (set GRASPD_DATA)",
            p.display()
        );
    }
    eprintln!("skipping: {} not found (set GRASPD_DATA)", p.display());
    None
}

/// Every cloud in `clouds/`, with the same rule as [`data_file`].
pub fn all_clouds() -> Vec<PathBuf> {
    let Some(dir) = data_file("clouds") else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("clouds/ is readable")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "pcd" || e == "ply"))
        .collect();
    v.sort();
    v
}
