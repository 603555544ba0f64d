//! Every grasp the planner answers on the 44 labelled OSD tabletop scenes
//! (real Kinect clouds: `osd-learn/` and learn0, learn33 in `clouds/`),
//! checked against the scenes' own per-point labels (0 = NaN, 1–9 = table,
//! 20+ = objects, one decade each: [`object_of`]), which the planner never
//! reads:
//!
//! - between the pads there is one object: at least [`MIN_GRIPPED`] seen
//!   object points, and [`ONE_OBJECT`] of all the points there (table
//!   points counted) of one object — not two boxes side by side or stacked,
//!   not a box and the table, not the table alone;
//! - the fingers and the palm, swept from the pre-grasp pose to the grasp,
//!   meet at most [`SWEPT_NOISE`] labelled points, of that object, of any
//!   other or of the table (a finger landing on the object, or on its
//!   neighbour, before closing).
//!
//! And the planner grasps at least [`MIN_GRASPED`] of the 44: the figure in
//! docs/real-data.md ("The labelled OSD scenes"), with a margin.

mod common;

use graspd::cloud::pcd::read_pcd;
use graspd::planner::{plan, Outcome, PlannerConfig};
use nalgebra::{Isometry3, Point3};

/// The fewest seen points between the pads for a grip on something.
const MIN_GRIPPED: usize = 20;
/// The share of the points between the pads that must carry one label.
const ONE_OBJECT: f64 = 0.95;
/// Labelled points a swept finger or the palm may meet: the sensor's
/// noise on a face the hand passes within millimetres of.
const SWEPT_NOISE: usize = 3;
/// Grasps required of the 44 scenes (36 measured on 2026-12-22).
const MIN_GRASPED: usize = 34;

/// Where a point lies relative to a grasp's hand, in the TCP frame (x the
/// closing axis, y along the pads, z the approach; the TCP the pads' centre).
enum Place {
    Between,
    Swept,
    Clear,
}

fn place(tcp: &Point3<f64>, opening_m: f64, config: &PlannerConfig) -> Place {
    let g = &config.gripper;
    let (hw, hd) = (g.hand_width_m / 2.0, g.finger_depth_m / 2.0);
    let inner = opening_m / 2.0;
    let outer = inner + g.finger_thickness_m;
    if tcp.y.abs() > hw {
        return Place::Clear;
    }
    // The pads' reach, tips to palm.
    if tcp.z.abs() <= hd && tcp.x.abs() <= inner {
        return Place::Between;
    }
    // The fingers from the pre-grasp pose down to the grasp.
    let fingers = tcp.x.abs() > inner
        && tcp.x.abs() <= outer
        && tcp.z >= -hd - g.pregrasp_distance_m
        && tcp.z <= hd;
    // The palm, a finger depth behind the tips, on its way in.
    let palm = tcp.x.abs() <= outer && tcp.z < -hd && tcp.z >= -hd - g.pregrasp_distance_m;
    if fingers || palm {
        Place::Swept
    } else {
        Place::Clear
    }
}

/// The object a label belongs to. The scenes label one object's surfaces
/// by one decade: on learn33 a cup's outside is 50 and its inside, seen
/// over the rim from 2.8 cm up, is 51 (the two halves of one 9 cm ring
/// seen from above); the occluded scenes (learn25–32) carry 30 and 31 on
/// the two visible parts of the occluded box.
fn object_of(label: u32) -> u32 {
    label / 10 * 10
}

/// The problem with the grasp planned on `name`, if any, or `None` when it
/// is no grasp; `Ok(())` for a grasp that passes.
/// The planner's answer on one scene and, for a grasp, its check against
/// the labels; `None` where the scene is missing.
fn check(name: &str, rel: &str, config: &PlannerConfig) -> Option<(Outcome, Result<(), String>)> {
    let path = common::data_file(rel)?;
    let pcd = read_pcd(&path).unwrap_or_else(|e| panic!("{rel}: {e}"));
    let labels = pcd.field("label").expect("OSD clouds have labels");
    let p = plan(&pcd.cloud, &Isometry3::identity(), config);
    let Outcome::Grasp { grasp, .. } = &p.outcome else {
        eprintln!("{name}: {} ({})", p.outcome.name(), p.reason);
        return Some((p.outcome.clone(), Ok(())));
    };
    let tcp_from_cloud = grasp.world_from_tcp().inverse();
    let mut between = std::collections::BTreeMap::<u32, usize>::new();
    let mut swept = std::collections::BTreeMap::<u32, usize>::new();
    for (q, &label) in pcd.cloud.points.iter().zip(labels) {
        if !graspd::cloud::is_finite(q) {
            continue;
        }
        let at = tcp_from_cloud * Point3::new(q[0] as f64, q[1] as f64, q[2] as f64);
        match place(&at, grasp.opening_m, config) {
            Place::Between => *between.entry(label as u32).or_default() += 1,
            Place::Swept => *swept.entry(label as u32).or_default() += 1,
            Place::Clear => {}
        }
    }
    let objects: usize = between
        .iter()
        .filter(|(l, _)| **l >= 20)
        .map(|(_, n)| n)
        .sum();
    let table: usize = between
        .iter()
        .filter(|(l, _)| **l < 20)
        .map(|(_, n)| n)
        .sum();
    // One object's surfaces share a decade (see `object_of`).
    let mut by_object = std::collections::BTreeMap::<u32, usize>::new();
    for (l, n) in &between {
        if *l >= 20 {
            *by_object.entry(object_of(*l)).or_default() += n;
        }
    }
    let (label, most) = by_object
        .iter()
        .max_by_key(|(_, n)| **n)
        .map_or((0, 0), |(l, n)| (*l, *n));
    let hit: usize = swept.values().sum();
    eprintln!(
        "{name}: grasp ({}, opening {:.3} m): between the pads {objects} object points \
         ({most} of object {label}), {table} table; swept {hit} ({swept:?})",
        grasp.approach, grasp.opening_m
    );
    let verdict = if objects < MIN_GRIPPED {
        Err(format!("{objects} object points between the pads"))
    } else if (most as f64) < ONE_OBJECT * (objects + table) as f64 {
        Err(format!(
            "two things between the pads: {between:?} (label: count)"
        ))
    } else if hit > SWEPT_NOISE {
        Err(format!("the swept hand meets {hit} points: {swept:?}"))
    } else {
        Ok(())
    };
    Some((
        p.outcome.clone(),
        verdict.map_err(|e| format!("{name} ({}): {e}", p.reason)),
    ))
}

/// The 44 scenes as (name, path under the data folder); `None` where the
/// data is missing.
fn scenes() -> Option<Vec<(String, String)>> {
    let mut scenes: Vec<(String, String)> = ["learn0", "learn33"]
        .iter()
        .map(|n| (n.to_string(), format!("clouds/{n}.pcd")))
        .collect();
    let dir = common::data_file("osd-learn")?;
    let mut more: Vec<(String, String)> = std::fs::read_dir(dir)
        .expect("osd-learn/ is readable")
        .filter_map(|e| {
            let name = e.ok()?.path().file_stem()?.to_str()?.to_string();
            Some((name.clone(), format!("osd-learn/{name}.pcd")))
        })
        .collect();
    more.sort();
    scenes.extend(more);
    assert_eq!(
        scenes.len(),
        44,
        "the 42 osd-learn scenes, learn0 and learn33"
    );
    Some(scenes)
}

/// Every scene planned with `config`: the grasps answered, the bad ones,
/// the next views.
fn run_all(config: &PlannerConfig) -> Option<(usize, Vec<String>, Vec<String>)> {
    let (mut grasped, mut failures, mut next_views) = (0, Vec::new(), Vec::new());
    for (name, rel) in &scenes()? {
        match check(name, rel, config) {
            Some((Outcome::Grasp { .. }, verdict)) => {
                grasped += 1;
                failures.extend(verdict.err());
            }
            Some((Outcome::NextView { .. }, _)) => next_views.push(name.clone()),
            _ => {}
        }
    }
    Some((grasped, failures, next_views))
}

fn assert_no_bad_grasp(failures: &[String]) {
    assert!(
        failures.is_empty(),
        "{} bad grasps:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn every_grasp_on_the_labelled_osd_scenes_closes_on_one_object_and_sweeps_clear() {
    let Some((grasped, failures, _)) = run_all(&PlannerConfig::default()) else {
        return;
    };
    assert_no_bad_grasp(&failures);
    assert!(
        grasped >= MIN_GRASPED,
        "{grasped} of 44 scenes grasped, fewer than {MIN_GRASPED}"
    );
}

#[test]
fn on_the_last_view_no_scene_asks_for_another_and_every_grasp_still_closes_on_one_object() {
    // Six scenes ask for a next view (2026-12-25). Told it is the robot's
    // last, the planner asks for none and tries the footprint fallback on
    // the object the view was for: none of the six holds it, so they are
    // `no_grasp`. Tried on every candidate instead, the fallback grasped
    // learn25's second, a bump of table 1.35 m away (labelled table), and
    // the label check below failed.
    let config = PlannerConfig::default();
    let Some((before, _, asked)) = run_all(&config) else {
        return;
    };
    let Some((grasped, failures, next_views)) = run_all(&config.for_last_view()) else {
        return;
    };
    assert!(
        !asked.is_empty(),
        "no scene asks for a next view: nothing tested"
    );
    assert!(
        next_views.is_empty(),
        "next views on the last view: {next_views:?}"
    );
    assert_no_bad_grasp(&failures);
    assert!(
        grasped >= before,
        "{grasped} grasped on the last view, {before} otherwise"
    );
}
