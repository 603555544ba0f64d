//! Every real cloud loads; damaged copies fail with an error that names the
//! file and the fault, without panicking or over-allocating.

mod common;

use graspd::cloud::{pcd, read_cloud};

#[test]
fn every_shared_cloud_loads() {
    let clouds = common::all_clouds();
    if clouds.is_empty() {
        return;
    }
    assert!(
        clouds.len() >= 7,
        "expected the seven shared clouds, found {}",
        clouds.len()
    );
    for path in clouds {
        let c = read_cloud(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            c.finite_count() > 1000,
            "{}: {} finite points",
            path.display(),
            c.finite_count()
        );
        assert_eq!(c.points.len(), c.width * c.height, "{}", path.display());
    }
}

#[test]
fn header_oddities_are_read() {
    // krylon: VERSION .7, rgb as TYPE I, ascii, no VIEWPOINT.
    if let Some(p) = common::data_file("clouds/krylon.pcd") {
        let f = pcd::read_pcd(&p).unwrap();
        assert_eq!(f.cloud.points.len(), 4467);
        assert!(f.field("rgb").is_some());
        assert!(!f.cloud.is_organized());
    }
    // The mug: organized 640×480 stereo with 97,920 NaN points, binary_compressed.
    if let Some(p) = common::data_file("clouds/table_scene_mug_stereo_textured.pcd") {
        let c = read_cloud(&p).unwrap();
        assert!(c.is_organized());
        assert_eq!((c.width, c.height), (640, 480));
        assert_eq!(c.points.len() - c.finite_count(), 97_920);
    }
    // learn0: the label field is there with table (1–9) and object (20+) labels.
    if let Some(p) = common::data_file("clouds/learn0.pcd") {
        let f = pcd::read_pcd(&p).unwrap();
        let labels = f.field("label").unwrap();
        assert!(labels.iter().any(|l| (1.0..=9.0).contains(l)));
        assert!(labels.iter().any(|l| *l >= 20.0));
    }
    // sac_plane_test: normals and curvature are extra fields, ignored for xyz.
    if let Some(p) = common::data_file("clouds/sac_plane_test.pcd") {
        let f = pcd::read_pcd(&p).unwrap();
        assert_eq!(f.cloud.points.len(), 3283);
        assert!((f.cloud.points[0][0] - 1.068).abs() < 1e-6);
    }
}

fn damaged(name: &str, bytes: &[u8]) -> String {
    let dir = std::env::temp_dir().join(format!("graspd-damaged-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    let e = read_cloud(&path)
        .expect_err("a damaged file must not load")
        .to_string();
    assert!(e.contains(name), "error names the file: {e}");
    e
}

fn header_end(bytes: &[u8]) -> usize {
    let at = bytes.windows(5).position(|w| w == b"DATA ").unwrap();
    at + bytes[at..].iter().position(|&b| b == b'\n').unwrap() + 1
}

#[test]
fn damaged_binary_compressed_copies_fail_cleanly() {
    let Some(p) = common::data_file("clouds/milk.pcd") else {
        return;
    };
    let good = std::fs::read(&p).unwrap();
    let body = header_end(&good);

    // Truncated in the middle of the compressed block.
    let e = damaged("truncated.pcd", &good[..body + (good.len() - body) / 2]);
    assert!(e.contains("compressed block"), "{e}");

    // Corrupted LZF stream: flip bytes inside it.
    let mut bad = good.clone();
    for b in &mut bad[body + 8 + 100..body + 8 + 140] {
        *b ^= 0xA5;
    }
    let e = damaged("corrupt.pcd", &bad);
    assert!(e.contains("LZF") || e.contains("data"), "{e}");

    // A lying header: POINTS (and WIDTH) far larger than the data.
    let text = String::from_utf8_lossy(&good[..body])
        .replace("WIDTH 13704", "WIDTH 40000000")
        .replace("POINTS 13704", "POINTS 40000000");
    let mut lying = text.into_bytes();
    lying.extend_from_slice(&good[body..]);
    let e = damaged("lying.pcd", &lying);
    assert!(e.contains("does not match"), "{e}");

    // A declared uncompressed size the compressed block could never reach.
    let mut bomb = good[..body].to_vec();
    bomb.extend_from_slice(&16u32.to_le_bytes());
    bomb.extend_from_slice(&u32::MAX.to_le_bytes());
    bomb.extend_from_slice(&[0u8; 16]);
    let e = damaged("bomb.pcd", &bomb);
    assert!(
        e.contains("does not match") || e.contains("cannot expand"),
        "{e}"
    );
}

#[test]
fn damaged_ascii_copies_fail_cleanly() {
    let Some(p) = common::data_file("clouds/krylon.pcd") else {
        return;
    };
    let good = std::fs::read(&p).unwrap();
    // Cut mid-way: fewer points than declared.
    let e = damaged("short.pcd", &good[..good.len() / 2]);
    assert!(
        e.contains("ends after") || e.contains("cannot fit") || e.contains("too few values"),
        "{e}"
    );
    // A value that is not a number.
    let text = String::from_utf8_lossy(&good).replacen("-0.002724", "-0.0O2724", 1);
    let e = damaged("garbled.pcd", text.as_bytes());
    assert!(e.contains("cannot parse"), "{e}");
    // No DATA line at all.
    let e = damaged("headless.pcd", b"VERSION .7\nFIELDS x y z\n");
    assert!(e.contains("DATA"), "{e}");
}

#[test]
fn ply_roundtrip_of_a_real_cloud() {
    let Some(p) = common::data_file("clouds/milk.pcd") else {
        return;
    };
    let c = read_cloud(&p).unwrap();
    let dir = std::env::temp_dir().join(format!("graspd-ply-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Binary little-endian and ascii copies of the same points.
    let mut bin = format!("ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n", c.points.len()).into_bytes();
    let mut ascii = format!("ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n", c.points.len());
    for q in &c.points {
        for v in q {
            bin.extend_from_slice(&v.to_le_bytes());
        }
        ascii += &format!("{} {} {}\n", q[0], q[1], q[2]);
    }
    for (name, bytes) in [
        ("milk_bin.ply", bin.clone()),
        ("milk_ascii.ply", ascii.into_bytes()),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, &bytes).unwrap();
        let back = read_cloud(&path).unwrap();
        assert_eq!(back.points, c.points, "{name}");
    }
    // Truncated binary PLY.
    let e = damaged("milk_cut.ply", &bin[..bin.len() - 5]);
    assert!(e.contains("needs"), "{e}");
}
