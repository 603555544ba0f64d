//! Table removal and target selection scored against the labelled OSD clouds
//! (label 0 = NaN, 1–9 = table, 20+ = one object each).

mod common;

use graspd::cloud::pcd::read_pcd;
use graspd::planner::isolate::isolate;
use graspd::planner::PlannerConfig;

fn score(name: &str) {
    let Some(path) = common::data_file(&format!("clouds/{name}")) else {
        return;
    };
    let pcd = read_pcd(&path).unwrap();
    let labels: Vec<u32> = pcd
        .field("label")
        .expect("OSD clouds have labels")
        .iter()
        .map(|v| *v as u32)
        .collect();
    let config = PlannerConfig::default();
    let iso = isolate(&pcd.cloud, &config, None).expect("a table scene isolates an object");
    let table = iso.table.expect("a table is found");
    let origin = pcd.cloud.sensor_origin();
    let (lo, hi) = (config.sensor.min_range_m, config.sensor.max_range_m);
    let (mut tp, mut fp, mut fn_) = (0usize, 0usize, 0usize);
    for (p, &label) in pcd.cloud.points.iter().zip(&labels) {
        if !graspd::cloud::is_finite(p) {
            continue;
        }
        let q = nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let in_range = (lo..=hi).contains(&(q - origin).norm());
        let predicted =
            in_range && table.plane.distance(&q).abs() <= config.isolate.ransac_threshold_m;
        let truth = (1..=9).contains(&label);
        match (predicted, truth) {
            (true, true) => tp += 1,
            (true, false) => fp += 1,
            (false, true) => fn_ += 1,
            _ => {}
        }
    }
    let precision = tp as f64 / (tp + fp) as f64;
    let recall = tp as f64 / (tp + fn_) as f64;
    eprintln!("{name}: table precision {precision:.4}, recall {recall:.4}");
    assert!(
        precision >= 0.98,
        "{name}: table precision {precision:.4} < 0.98"
    );
    assert!(recall >= 0.99, "{name}: table recall {recall:.4} < 0.99");

    // The target is one labelled object: its points carry one object label.
    let idx = iso.target_point_indices(&pcd.cloud);
    let mut counts = std::collections::BTreeMap::<u32, usize>::new();
    for i in idx {
        *counts.entry(labels[i]).or_default() += 1;
    }
    let objects: usize = counts
        .iter()
        .filter(|(l, _)| **l >= 20)
        .map(|(_, n)| *n)
        .sum();
    let (top_label, top) = counts
        .iter()
        .filter(|(l, _)| **l >= 20)
        .max_by_key(|(_, n)| **n)
        .map(|(l, n)| (*l, *n))
        .expect("target has object points");
    let total: usize = counts.values().sum();
    eprintln!("{name}: target labels {counts:?}");
    assert!(
        top as f64 >= 0.95 * total as f64,
        "{name}: target mixes labels {counts:?}"
    );
    assert_eq!(
        objects, top,
        "{name}: target spans more than one object ({counts:?}), expected only {top_label}"
    );
}

#[test]
fn learn0_table_and_target() {
    score("learn0.pcd");
}

#[test]
fn learn33_table_and_target() {
    score("learn33.pcd");
}
