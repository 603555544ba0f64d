//! `graspd sim-bench`: objects × seeded random standing poses through the
//! closed loop, with the figures of the paper's Table I (δ on XOY in rad,
//! |Z1 − Z2| on XOZ in mm) beside views needed and judged success.

use nalgebra::Point3;
use serde::Serialize;

use super::episode::{self, reachable_first_view};
use super::{Camera, Scene, Shape};
use crate::planner::geom::SplitMix64;
use crate::planner::Outcome;
use crate::robot::collide::{ArmModel, Obstacles};
use crate::robot::motion::{self, Reach, Surroundings};
use crate::robot::RobotProfile;

/// Per-object results.
#[derive(Debug, Clone, Serialize)]
pub struct ObjectRow {
    pub object: String,
    pub poses: usize,
    /// Grasped from the first view / the second / later.
    pub views_1: usize,
    pub views_2: usize,
    pub views_more: usize,
    /// No grasp within the view limit (or the start pose was unreachable).
    pub no_grasp: usize,
    /// Judged to hold at μ = 0.5.
    pub success_mu_05: usize,
    /// Of those, the ones the UR5 can also execute from the last view with
    /// every move clear of the table (the reference client's program search).
    pub success_arm_clear: usize,
    /// Median of the least friction coefficient over grasps that closed.
    pub min_mu_median: Option<f64>,
    /// Mean δ of the final grasps [rad].
    pub delta_rad_mean: Option<f64>,
    /// Mean |Z1 − Z2| of the final grasps [mm].
    pub z_diff_mm_mean: Option<f64>,
    /// Mean planner time per view [ms].
    pub plan_ms_mean: f64,
    /// Why episodes without a grasp stopped, with counts.
    pub stops: Vec<(String, usize)>,
}

/// Counts a stop reason by its kind (the text before any figures).
pub(super) fn count(stops: &mut Vec<(String, usize)>, reason: String) {
    let kind = reason.split(':').next().unwrap_or(&reason).to_string();
    match stops.iter_mut().find(|(k, _)| *k == kind) {
        Some((_, n)) => *n += 1,
        None => stops.push((kind, 1)),
    }
}

/// Whether the arm can carry out `grasp` from `joints`: the path the
/// reference client would choose — its search over IK seeds, hand turns and
/// approaches, each path checked with the arm's volumes against the last
/// view's points (the table and the object's box here from the truth; the
/// client takes them from graspd's answer) — and that path checked again
/// against the true scene (the objects' surfaces at 1 cm). Same checks,
/// same margins.
fn arm_can_execute(
    robot: &RobotProfile,
    arm: &ArmModel,
    scene: &Scene,
    grasp: &crate::planner::Grasp,
    joints: &[f64],
    last_view: Option<&(crate::cloud::PointCloud, nalgebra::Isometry3<f64>)>,
) -> bool {
    let (Ok(q), Some((cloud, world_from_sensor))) = (<[f64; 6]>::try_from(joints), last_view)
    else {
        return false;
    };
    let table = Some([0.0, 0.0, 1.0, 0.0]);
    let truth = scene.surface_points(0.01);
    let Some((lo, hi)) = truth.first().map(|f| {
        truth
            .iter()
            .fold((*f, *f), |(lo, hi), p| (lo.inf(p), hi.sup(p)))
    }) else {
        return false;
    };
    let seen = Obstacles::table(table)
        .with_view(cloud, world_from_sensor, robot.planner.sensor.min_range_m)
        .with_target(lo, hi);
    let reach = Reach::default();
    let around = Surroundings {
        arm,
        obstacles: &seen,
    };
    let (_, moves) = match motion::grasp_path(robot, grasp, &reach, &q, &around) {
        Ok(p) => p,
        Err(e) => {
            if std::env::var_os("GRASPD_BENCH_DEBUG").is_some() {
                eprintln!("arm: no clear path by the view: {e}");
            }
            return false;
        }
    };
    let real = Obstacles::table(table)
        .with_points(truth, 0.01)
        .with_target(lo, hi);
    let around = Surroundings {
        arm,
        obstacles: &real,
    };
    let approach = moves.len().saturating_sub(2);
    motion::check_clearance(
        robot,
        &around,
        &q,
        &moves,
        &reach,
        grasp.opening_m,
        approach,
    )
    .is_ok()
}

/// Runs `poses` episodes per object.
pub fn run(
    objects: &[String],
    poses: usize,
    seed: u64,
    max_views: usize,
    noise: bool,
    lying: bool,
) -> Result<Vec<ObjectRow>, String> {
    let robot = RobotProfile::builtin_ur5();
    let arm = ArmModel::new(robot.chain.as_ref().ok_or("the UR5 has a chain")?)?;
    let camera = Camera {
        noise: noise.then(|| super::Noise::kinect(seed)),
        ..Camera::xtion()
    };
    let mut rows = Vec::new();
    for name in objects {
        let shape = Shape::load(name).map_err(|e| format!("--objects: {e}"))?;
        let shape = if lying { shape.lying() } else { shape };
        let mut rng = SplitMix64::new(
            seed ^ name
                .bytes()
                .fold(0u64, |h, b| h.wrapping_mul(31).wrapping_add(b as u64)),
        );
        let mut row = ObjectRow {
            object: name.clone(),
            poses,
            views_1: 0,
            views_2: 0,
            views_more: 0,
            no_grasp: 0,
            success_mu_05: 0,
            success_arm_clear: 0,
            min_mu_median: None,
            delta_rad_mean: None,
            z_diff_mm_mean: None,
            plan_ms_mean: 0.0,
            stops: Vec::new(),
        };
        let (mut mus, mut deltas, mut zdiffs) = (Vec::new(), Vec::new(), Vec::new());
        let (mut plan_ms, mut views_total) = (0.0, 0usize);
        let mut plan = episode::in_process(&robot.planner);
        for _ in 0..poses {
            let xy = [0.45 + 0.15 * rng.unit(), -0.15 + 0.3 * rng.unit()];
            let yaw = rng.unit() * std::f64::consts::TAU;
            let scene = Scene::tabletop_at(&shape, xy, yaw);
            let target = Point3::new(xy[0], xy[1], scene.objects_height() / 2.0);
            let q0 = match reachable_first_view(&robot, &target) {
                Ok((_, q)) => q,
                Err(e) => {
                    row.no_grasp += 1;
                    count(&mut row.stops, format!("start view unreachable: {e}"));
                    continue;
                }
            };
            let ep = episode::run(&scene, &robot, &camera, &q0, max_views, &mut plan)?;
            plan_ms += ep.plan_ms;
            views_total += ep.views;
            match (&ep.plan.outcome, ep.judgement) {
                (Outcome::Grasp { grasp, .. }, Some(j)) => {
                    match ep.views {
                        1 => row.views_1 += 1,
                        2 => row.views_2 += 1,
                        _ => row.views_more += 1,
                    }
                    if !j.holds_at(0.5) && std::env::var_os("GRASPD_BENCH_DEBUG").is_some() {
                        eprintln!(
                            "{name}: min μ {:.3} ({}): {}",
                            j.min_mu, grasp.approach, ep.plan.reason
                        );
                    }
                    if j.holds_at(0.5) {
                        row.success_mu_05 += 1;
                        if arm_can_execute(
                            &robot,
                            &arm,
                            &scene,
                            grasp,
                            &ep.joints,
                            ep.last_view.as_ref(),
                        ) {
                            row.success_arm_clear += 1;
                        }
                    }
                    if j.min_mu.is_finite() {
                        mus.push(j.min_mu);
                    }
                    deltas.push(grasp.delta_rad);
                    zdiffs.push(grasp.z_diff_m * 1e3);
                }
                _ => {
                    row.no_grasp += 1;
                    count(&mut row.stops, ep.stop.unwrap_or_else(|| "no grasp".into()));
                }
            }
        }
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        mus.sort_by(f64::total_cmp);
        row.min_mu_median = (!mus.is_empty()).then(|| mus[mus.len() / 2]);
        row.delta_rad_mean = mean(&deltas);
        row.z_diff_mm_mean = mean(&zdiffs);
        row.plan_ms_mean = if views_total > 0 {
            plan_ms / views_total as f64
        } else {
            0.0
        };
        row.object = std::path::Path::new(name)
            .file_stem()
            .map_or(name.clone(), |s| s.to_string_lossy().into_owned());
        rows.push(row);
    }
    Ok(rows)
}

/// The table as text, like the paper's Table I with the success figures beside it.
pub fn table(rows: &[ObjectRow], max_views: usize) -> String {
    let mut s = format!(
        "| object | poses | 1 view | 2 views | >2 | no grasp (≤{max_views} views) | holds at μ=0.5 | … and the arm's path is clear | median min-μ | XOY δ [rad] | XOZ |Z1−Z2| [mm] | plan [ms/view] |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    );
    let opt = |v: Option<f64>, p: usize| v.map_or("–".to_string(), |x| format!("{x:.p$}"));
    for r in rows {
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} ({:.0} %) | {} ({:.0} %) | {} | {} | {} | {:.2} |\n",
            r.object,
            r.poses,
            r.views_1,
            r.views_2,
            r.views_more,
            r.no_grasp,
            r.success_mu_05,
            100.0 * r.success_mu_05 as f64 / r.poses.max(1) as f64,
            r.success_arm_clear,
            100.0 * r.success_arm_clear as f64 / r.poses.max(1) as f64,
            opt(r.min_mu_median, 3),
            opt(r.delta_rad_mean, 4),
            opt(r.z_diff_mm_mean, 3),
            r.plan_ms_mean
        );
    }
    s
}
