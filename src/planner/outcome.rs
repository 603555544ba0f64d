//! What the planner answers: the outcome, its reason, and diagnostics. This
//! is the JSON model that `graspd plan --json` prints (and that the service
//! will return). Every pose is in the **world** frame; positions in metres,
//! orientations as quaternions `[x, y, z, w]`.

use nalgebra::{Isometry3, UnitQuaternion};
use serde::Serialize;
use utoipa::ToSchema;

use super::next_view::{Rule, Trigger};

/// A pose in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct Pose {
    /// [m], world frame.
    pub position: [f64; 3],
    /// Unit quaternion `[x, y, z, w]`, world frame.
    pub orientation: [f64; 4],
}

impl From<&Isometry3<f64>> for Pose {
    fn from(iso: &Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        let q = iso.rotation.quaternion();
        Self {
            position: [t.x, t.y, t.z],
            orientation: [q.i, q.j, q.k, q.w],
        }
    }
}

impl Pose {
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let [x, y, z, w] = self.orientation;
        Isometry3::from_parts(
            nalgebra::Translation3::new(self.position[0], self.position[1], self.position[2]),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)),
        )
    }
}

/// A grasp for a two-finger gripper.
///
/// The orientation's rotation matrix columns are the hand axes, in the world frame:
/// - column 0 (x): the **closing** axis, along which the pads move (object X);
/// - column 1 (y): the **finger-width** axis, across the pads (object −Y, the
///   principal axis);
/// - column 2 (z): the **approach** axis, from the palm towards the object
///   (object −Z: from the sensor's side), as a UR `tool0` z axis.
///
/// `position` is the TCP: midway between the two pad centres.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Grasp {
    /// TCP position [m], world frame.
    pub position: [f64; 3],
    /// Hand orientation `[x, y, z, w]`, world frame (columns as above).
    pub orientation: [f64; 4],
    /// Open the pads this far before closing [m].
    pub opening_m: f64,
    /// The object's widest row under the pads [m].
    pub object_width_m: f64,
    /// δ: angle between the two fitted side lines on XOY [rad].
    pub delta_rad: f64,
    /// |Z1 − Z2|: depth difference of the two sides on XOZ [m].
    pub z_diff_m: f64,
    /// Ranking score across frames [rad], lower is better: δ, the centre
    /// tie-break, and the `approach.*_weight_rad` terms.
    pub score: f64,
    /// The same orientation, `pregrasp_distance_m` back along the approach axis.
    pub pre_grasp: Pose,
    /// The approach frame the window was found in (`view` is the paper's;
    /// `top_down`, `tilted_N`, `side_±N`, each maybe `_turned`), or
    /// `footprint`: the fallback from above at the footprint's centre
    /// (`approach.footprint_fallback`), which has no window, so its δ,
    /// |Z1 − Z2| and score are 0 and its window is the pads' width.
    pub approach: String,
    /// The window along Y of its approach frame [m].
    pub window_y_m: [f64; 2],
}

impl Grasp {
    /// The TCP pose (`position`, `orientation`) as an isometry, world frame.
    pub fn world_from_tcp(&self) -> Isometry3<f64> {
        Pose {
            position: self.position,
            orientation: self.orientation,
        }
        .to_isometry()
    }
}

/// The next sensor pose to look from.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct NextView {
    /// [m], world frame.
    pub sensor_position: [f64; 3],
    /// `world_from_sensor` rotation `[x, y, z, w]`; sensor z (optical axis)
    /// points at the object centre.
    pub sensor_orientation: [f64; 4],
    pub rule: Rule,
    pub trigger: Trigger,
    /// α [rad].
    pub alpha_rad: f64,
    /// β, signed about the object's +Y axis [rad].
    pub beta_rad: f64,
    /// d: the main plane's width in XOZ [m].
    pub main_plane_width_m: f64,
    /// R [m].
    pub distance_m: f64,
    /// Other sensor poses (world frame) that show the main plane the same
    /// way — from its other side — for an arm that cannot reach the first.
    pub alternatives: Vec<Pose>,
}

impl NextView {
    /// The answer's form of stage H's plan.
    pub fn new(nv: &super::next_view::NextViewPlan, trigger: Trigger) -> Self {
        let pose = Pose::from(&nv.world_from_sensor);
        Self {
            sensor_position: pose.position,
            sensor_orientation: pose.orientation,
            rule: nv.rule,
            trigger,
            alpha_rad: nv.alpha_rad,
            beta_rad: nv.beta_rad,
            main_plane_width_m: nv.main_plane_width_m,
            distance_m: nv.distance_m,
            alternatives: vec![Pose::from(&nv.alternative)],
        }
    }

    /// The sensor poses to try, in order: the chosen one, then the alternatives.
    pub fn candidates(&self) -> impl Iterator<Item = Isometry3<f64>> + '_ {
        std::iter::once(Pose {
            position: self.sensor_position,
            orientation: self.sensor_orientation,
        })
        .chain(self.alternatives.iter().copied())
        .map(|p| p.to_isometry())
    }
}

/// The kind of answer.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[serde(tag = "outcome", rename_all = "snake_case")]
pub enum Outcome {
    Grasp {
        grasp: Grasp,
        /// Other accepted grasps, best first.
        alternatives: Vec<Grasp>,
    },
    NextView {
        next_view: NextView,
    },
    NoObject,
    NoGrasp,
}

impl Outcome {
    pub fn name(&self) -> &'static str {
        match self {
            Self::Grasp { .. } => "grasp",
            Self::NextView { .. } => "next_view",
            Self::NoObject => "no_object",
            Self::NoGrasp => "no_grasp",
        }
    }
}

/// The object frame, for the caller's information.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ObjectInfo {
    /// `world_from_object`: origin at the centroid, Y the principal axis.
    pub world_from_object: Pose,
    /// Extent along the object's X, Y, Z [m].
    pub extent_m: [f64; 3],
    /// True when the view ran along the principal axis and the second axis was used.
    pub used_second_axis: bool,
    /// "table" or "segmented".
    pub segmentation: super::isolate::Segmentation,
    /// Table plane in the world frame as `[nx, ny, nz, d]` with n·p = d, n up.
    pub table_plane: Option<[f64; 4]>,
    /// The object's centroid in the world frame [m].
    pub centroid_m: [f64; 3],
    /// Which candidate object this is, in `target.select` order (0 = the
    /// preferred one).
    pub candidate: usize,
}

/// Point counts and stage timings.
#[derive(Debug, Clone, Default, Serialize, ToSchema)]
pub struct Diagnostics {
    pub points_input: usize,
    pub points_finite_in_range: usize,
    pub points_table: usize,
    pub points_above_table: usize,
    pub voxels: usize,
    pub clusters: usize,
    pub points_object: usize,
    pub planes_tried: usize,
    pub contour_rows: usize,
    pub graspable_rows: usize,
    pub windows: usize,
    pub windows_xoz_failed: usize,
    /// Windows whose δ exceeds `search.max_delta_rad`.
    pub windows_not_parallel: usize,
    /// Windows whose sides lie deeper (along the approach) than the fingers reach.
    pub windows_too_deep: usize,
    pub windows_colliding: usize,
    /// Approach frames searched, over all candidate objects tried.
    pub frames_searched: usize,
    /// Candidate objects tried.
    pub objects_tried: usize,
    pub isolate_ms: f64,
    pub to_world_ms: f64,
    pub object_frame_ms: f64,
    pub contour_ms: f64,
    pub zone_ms: f64,
    pub balance_ms: f64,
    pub next_view_ms: f64,
    pub total_ms: f64,
}

/// The planner's answer.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Plan {
    #[serde(flatten)]
    pub outcome: Outcome,
    /// Why this outcome, in words.
    pub reason: String,
    /// The frame every pose is in.
    #[schema(value_type = String)]
    pub frame: &'static str,
    pub object: Option<ObjectInfo>,
    pub diagnostics: Diagnostics,
}

/// What a closed loop needs of a plan: the outcome, why, and the planner's
/// time. Built from a [`Plan`] in-process, or from a `PlanResponse` over the
/// wire, so the simulator and the UR client drive either the same way.
#[derive(Debug, Clone)]
pub struct Answer {
    pub outcome: Outcome,
    pub reason: String,
    pub plan_ms: f64,
}

impl From<Plan> for Answer {
    fn from(p: Plan) -> Self {
        Self {
            outcome: p.outcome,
            reason: p.reason,
            plan_ms: p.diagnostics.total_ms,
        }
    }
}
