//! `PlannerConfig`: every tunable of the planner, in SI units, with
//! `Default` as the one source of defaults and `validate` naming the key at
//! fault. Loaded from TOML with unknown keys refused.

use serde::{Deserialize, Serialize};

/// All planner parameters. A robot profile may override any sub-struct.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    pub gripper: GripperConfig,
    pub sensor: SensorConfig,
    pub isolate: IsolateConfig,
    pub search: SearchConfig,
    pub collision: CollisionConfig,
    pub next_view: NextViewConfig,
    pub target: TargetConfig,
    pub approach: ApproachConfig,
}

impl PlannerConfig {
    /// The paper's planner as published: one frame (approach from the
    /// sensor's side), the target nearest the optical axis only, the table
    /// margin at the RANSAC threshold, windows no shorter than the hand, and
    /// fingers that must reach their full depth. `examples/paper.toml` is the
    /// same as a file.
    pub fn paper() -> Self {
        let mut c = Self {
            approach: ApproachConfig::paper(),
            ..Self::default()
        };
        c.isolate.table_margin_m = Some(c.isolate.ransac_threshold_m);
        c.isolate.min_cluster_points = 80;
        c.isolate.min_object_extent_m = 0.02;
        c.isolate.outline_extent = false;
        c.isolate.min_object_height_m = 0.0;
        c.isolate.min_object_rise_m = 0.0;
        c.isolate.hidden_support = false;
        c.isolate.merge_overhangs = false;
        c.isolate.max_table_tilt_rad = std::f64::consts::FRAC_PI_2;
        c.isolate.wall_points = 0;
        c.sensor.min_range_m = 0.5;
        c.search.short_runs = false;
        c.search.overhang_ends = false;
        c.search.center_weight_rad_per_m = 0.1;
        c.search.max_slant_rad = std::f64::consts::FRAC_PI_2;
        c.search.slant_weight = 0.0;
        c.search.xoz_common_band = false;
        c.search.contact_rows = false;
        c.target.candidates = 1;
        c.next_view.min_height_m = 0.0;
        c
    }

    /// This configuration for the robot's last view: no next view
    /// (`next_view.enabled = false`).
    pub fn for_last_view(&self) -> Self {
        let mut c = self.clone();
        c.next_view.enabled = false;
        c
    }
}

/// The two-finger gripper. Defaults: the class of gripper the paper used for
/// bottles, cups and boxes (opens to 0.10 m, pads about 0.04 m wide).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GripperConfig {
    /// Grasp range: the widest opening between the pads [m].
    pub max_opening_m: f64,
    /// Hand width: the pads' extent along the object's Y (principal) axis [m].
    pub hand_width_m: f64,
    /// Finger depth: the pads' length along the approach axis [m].
    pub finger_depth_m: f64,
    /// Pad thickness along the closing axis [m], for collision checks.
    pub finger_thickness_m: f64,
    /// Free space left on each side between an open pad and the object [m].
    pub clearance_m: f64,
    /// Pre-grasp stand-off along the approach axis [m].
    pub pregrasp_distance_m: f64,
}

impl Default for GripperConfig {
    fn default() -> Self {
        Self {
            max_opening_m: 0.10,
            hand_width_m: 0.04,
            finger_depth_m: 0.04,
            finger_thickness_m: 0.01,
            clearance_m: 0.005,
            pregrasp_distance_m: 0.10,
        }
    }
}

/// The depth sensor's valid range (Kinect-class: 0.5–3.5 m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Nearest valid return, distance from the sensor origin [m].
    pub min_range_m: f64,
    /// Farthest valid return [m].
    pub max_range_m: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            min_range_m: 0.4,
            max_range_m: 3.5,
        }
    }
}

/// How a cloud is read: a scene with a table, or one segmented object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CloudMode {
    /// Find a table; when there is none, accept the cloud as one segmented
    /// object only if it is object-sized.
    Auto,
    /// A scene: a table with an object on it is required.
    Scene,
    /// Already one object: no table removal, no range limits.
    Segmented,
}

/// Stage A: isolating the object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IsolateConfig {
    pub mode: CloudMode,
    /// Voxel-grid cell edge for the object points [m].
    pub voxel_size_m: f64,
    /// RANSAC inlier distance for the table plane [m].
    pub ransac_threshold_m: f64,
    /// RANSAC hypotheses per plane.
    pub ransac_iterations: u32,
    /// Points scored per hypothesis (a random subset of the cloud).
    pub ransac_sample_points: u32,
    /// Seed of the RANSAC random generator (plans are deterministic).
    pub ransac_seed: u64,
    /// Planes tried before giving up on a table.
    pub max_planes: u32,
    /// Least table inliers, as a count.
    pub min_table_points: u32,
    /// Euclidean cluster tolerance [m].
    pub cluster_tolerance_m: f64,
    /// Least voxels in an object cluster.
    pub min_cluster_points: u32,
    /// Largest object extent along any principal axis [m].
    pub max_object_extent_m: f64,
    /// Least extent along the second principal axis [m]: slivers (a cable,
    /// a picture frame's edge) are not objects to grasp.
    pub min_object_extent_m: f64,
    /// `min_object_extent_m` is held against the cluster's outline: the
    /// extent of its voxels' centroids plus one `voxel_size_m`. A voxel's
    /// centroid lies inside the object's outline, up to half a voxel in
    /// on each side, so a toy brick 10 mm wide, seen from above, measured
    /// 6–8 mm across its voxels and was `no_object` (sim-bench bricks,
    /// seed 88 at rest). The paper measures the centroids.
    pub outline_extent: bool,
    /// Highest point above the table still taken as part of an object [m].
    pub max_object_height_m: f64,
    /// Reach: the farthest an object's centroid may be from the sensor [m].
    /// An eye-in-hand camera looks at what the arm can reach; anything
    /// farther is background (a desk across the room).
    pub max_object_distance_m: f64,
    /// Largest gap between a cluster's lowest point and the table [m]:
    /// objects stand on the table.
    pub support_gap_m: f64,
    /// Points higher than this above the table plane are object points [m].
    /// Unset: three standard deviations of the table's own points about the
    /// fitted plane, kept within [4 mm, `ransac_threshold_m`] — so a 1.5 cm
    /// block keeps most of its height on a clean table. The paper's value is
    /// the RANSAC threshold.
    pub table_margin_m: Option<f64>,
    /// Least height of a cluster's highest point above the table [m]: a
    /// bump of table noise is not an object.
    pub min_object_height_m: f64,
    /// Least rise of a cluster's highest point over the table margin at its
    /// range [m]. The margin is 3σ of the table's own points, and of a far
    /// table's many points a few lie past it: on the OSD scene learn17, 34
    /// voxels of table 1.3 m away, 0.7–1.0 cm over the plane and at most
    /// 2.8 mm past the margin there, were taken for a 1 × 5 cm object and
    /// grasped. A real 1 cm-tall L brick seen from 27° above at 0.79 m
    /// (sim-bench bricks, seed 1) clears it by 3–4 mm: the limit sits
    /// between the two. 0 in the paper.
    pub min_object_rise_m: f64,
    /// A cluster higher above the table than `support_gap_m` still stands on
    /// it when the table under it is hidden from the sensor by the cluster
    /// itself: seen from nearly straight above, a can shows its lid and
    /// hardly any side. The paper needs a visible support.
    pub hidden_support: bool,
    /// A cluster that does not stand on the table (its lowest point above
    /// `support_gap_m`) joins the standing cluster under it: a point of it
    /// within `cluster_tolerance_m`, across the table, of a lower point of
    /// that cluster. Seen from steeply above, a teddy's head hides the
    /// body's rim around it and the two surfaces lie farther apart in depth
    /// than the tolerance; nothing floats, so the head belongs to what is
    /// under it. The paper's clusters are Euclidean only.
    pub merge_overhangs: bool,
    /// Up in the world frame, where the caller gives the sensor's pose in a
    /// frame of its own (`--world-from-sensor`, a robot's joints through its
    /// FK): a robot's base frame has z up (ROS REP 103); an arm hung from the
    /// ceiling has z down, the same axis. Read with `max_table_tilt_rad`.
    pub world_up: [f64; 3],
    /// The table is the biggest plane whose normal lies within this of
    /// ±`world_up` [rad], where the world frame is the caller's. The biggest
    /// plane of all may be a wall: in a room's corner behind a 0.6 m table
    /// (`sim-bench --room`), seen from 25–35° above (the test's views), it was, and the
    /// "objects standing on it" were strips of the floor and the table's
    /// edge (seed 119 at rest, the judge: 779 with no room, 770 in it, 780 with
    /// this key). A cloud planned in its own
    /// frame (no pose given: the world is the file's frame) has no known
    /// up, and any plane may be the table there. π/2 accepts any plane
    /// always (the paper).
    pub max_table_tilt_rad: f64,
    /// Points over the table (estimated on the RANSAC sample) from which
    /// wide planes are taken out before the voxel grid. A wall or a
    /// cupboard's side past the table puts 50 000–130 000 points over it
    /// (`sim-bench --room`; an object: 1 000–5 000), and voxelising and
    /// clustering them, only to refuse the cluster as too big, took 8–12 of
    /// a plan's 12–19 ms. A plane within 30° of upright whose patch,
    /// connected in cells of `cluster_tolerance_m` / 2, is wider than
    /// `max_object_extent_m` is no object's; its points stay obstacles, one
    /// per cell. 0: never (the paper voxelises everything).
    pub wall_points: u32,
}

impl Default for IsolateConfig {
    fn default() -> Self {
        Self {
            mode: CloudMode::Auto,
            voxel_size_m: 0.004,
            ransac_threshold_m: 0.01,
            ransac_iterations: 100,
            ransac_sample_points: 2000,
            ransac_seed: 0x6772_6173_7064,
            max_planes: 3,
            min_table_points: 2000,
            cluster_tolerance_m: 0.015,
            min_cluster_points: 20,
            max_object_extent_m: 0.40,
            min_object_extent_m: 0.01,
            outline_extent: true,
            max_object_height_m: 0.50,
            max_object_distance_m: 1.5,
            support_gap_m: 0.03,
            table_margin_m: None,
            min_object_height_m: 0.008,
            min_object_rise_m: 0.003,
            hidden_support: true,
            merge_overhangs: true,
            world_up: [0.0, 0.0, 1.0],
            max_table_tilt_rad: 0.5,
            wall_points: 20_000,
        }
    }
}

/// Stages D–G: contour, graspable zone and force balance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SearchConfig {
    /// Δy, the scan-line spacing along the object's Y axis [m].
    pub row_step_m: f64,
    /// Narrowest row width taken as object, not noise [m].
    pub min_width_m: f64,
    /// Z_max: largest |Z1 − Z2| accepted by the XOZ check [m].
    pub z_diff_max_m: f64,
    /// Largest δ accepted on XOY [rad]: sides further from parallel than this
    /// squeeze the object out of the grasp (the paper ranks by δ; it gives no
    /// bound).
    pub max_delta_rad: f64,
    /// Points within this distance of a row's extreme are boundary points [m].
    pub boundary_band_m: f64,
    /// δ penalty per metre of window-centre offset from the object centroid
    /// along Y [rad/m]. From above, that offset is the lever of gravity
    /// about the closing axis, which the pads' friction must carry: 3 rad/m
    /// (1 cm costs 0.03 rad). The paper's tie-break is 0.1.
    pub center_weight_rad_per_m: f64,
    /// Most alternatives returned beside the best grasp.
    pub max_alternatives: u32,
    /// A graspable run shorter than the hand is one window when it is the
    /// object's whole extent along Y (a 2 cm block under a 4 cm pad), or
    /// when the rows beside it under the pads lie between its sides (a
    /// teddy's body between its thin arms), the hand slid along Y off any
    /// row that does not; the paper requires a run at least as long as the
    /// hand.
    pub short_runs: bool,
    /// Where a graspable run reaches an end of the object along Y, also
    /// windows whose pads reach past that end by a quarter and by half of
    /// the hand's width (the pads centred off the object's end): a bar's
    /// free end beside an L or T brick's stem, which every window fully on
    /// the object takes in. The paper's windows lie on the object.
    pub overhang_ends: bool,
    /// Beyond the paper: largest angle between a side line and Y [rad].
    /// Two parallel sides that both slant (a box turned under the hand) meet
    /// the pads at that angle, and need μ ≥ tan of it; the paper checks δ
    /// only. π/2 turns it off.
    pub max_slant_rad: f64,
    /// Ranking: score per radian of that slant (0 in the paper).
    pub slant_weight: f64,
    /// Stage G compares the two sides' boundary depths over the depth band
    /// both sides were seen in, so a side seen deeper (a box's front face
    /// from above) does not fail a grasp on parallel walls; sides seen at no
    /// common depth are compared by the gap between their depth ranges (a
    /// box from above: its far face seen at its top edge only, its near face
    /// below the rim). The paper takes each side's mean over all its
    /// boundary points.
    pub xoz_common_band: bool,
    /// Stage F fits each side's line over the window's rows the pad
    /// touches — those within `contact_band_m` of the side's outermost —
    /// rather than over all of them: a rigid pad meets a T's bar and not its
    /// stem, a ball at its equator. The paper fits every row.
    pub contact_rows: bool,
    /// How far inside a side's outermost row a row still touches the pad
    /// [m]: the pad's give and the sensor's noise.
    pub contact_band_m: f64,
    /// The touching rows are fitted only when they span this much along Y
    /// [m]; else every row is (two tips touching are not two faces).
    pub contact_min_span_m: f64,
}

impl Default for SearchConfig {
    fn default() -> Self {
        Self {
            row_step_m: 0.005,
            min_width_m: 0.005,
            z_diff_max_m: 0.008,
            max_delta_rad: 0.35,
            boundary_band_m: 0.006,
            center_weight_rad_per_m: 3.0,
            max_alternatives: 5,
            max_slant_rad: 0.3,
            slant_weight: 1.0,
            short_runs: true,
            overhang_ends: true,
            xoz_common_band: true,
            contact_rows: true,
            contact_band_m: 0.004,
            contact_min_span_m: 0.015,
        }
    }
}

/// Finger collision checks against the table and the cloud.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CollisionConfig {
    /// Least height of any finger corner above the table [m].
    pub table_clearance_m: f64,
    /// Most scene points tolerated inside a finger's swept volume (noise).
    pub max_points_in_finger: u32,
}

impl Default for CollisionConfig {
    fn default() -> Self {
        Self {
            table_clearance_m: 0.005,
            max_points_in_finger: 3,
        }
    }
}

/// Stage H: where to look from next.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NextViewConfig {
    /// R: distance from the object centre to the next sensor position [m];
    /// must lie inside the sensor's valid range.
    pub distance_m: f64,
    /// RANSAC inlier distance for the object's main plane [m].
    pub plane_threshold_m: f64,
    /// A next view whose sensor would sit less than this over the table
    /// cannot be taken: a wrist camera there has the arm in the table. The
    /// rule's two views are tried in order; where both are lower, no view
    /// helps and the answer is `no_grasp` (then `approach.footprint_fallback`
    /// may hold). 0 turns it off (the paper) [m].
    pub min_height_m: f64,
    /// Whether the answer may be a next view. `false` where the robot will
    /// not look again (its last view, `--last-view`, a request's
    /// `last_view`): where a next view would be asked, the answer is
    /// `no_grasp`, so the footprint fallback may hold
    /// (`approach.footprint_fallback`). A next view the robot cannot take
    /// is no answer at all. True in the paper, which always has a second
    /// view.
    pub enabled: bool,
}

impl Default for NextViewConfig {
    fn default() -> Self {
        Self {
            distance_m: 0.7,
            plane_threshold_m: 0.006,
            min_height_m: 0.1,
            enabled: true,
        }
    }
}

/// Which cluster is the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetSelect {
    /// The cluster whose centroid is nearest the optical axis (the default:
    /// the robot looks at what it wants).
    NearestOpticalAxis,
    /// The cluster nearest the sensor.
    NearestSensor,
    /// The cluster with the most points.
    Largest,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TargetConfig {
    /// The order candidate objects are tried in.
    pub select: TargetSelect,
    /// How many candidate objects are tried, in `select` order; the answer
    /// is the first one that can be grasped (a next view is asked for the
    /// preferred one only when none can). 1 = the paper: the preferred
    /// object or nothing.
    pub candidates: u32,
}

impl Default for TargetConfig {
    fn default() -> Self {
        Self {
            select: TargetSelect::NearestOpticalAxis,
            candidates: 4,
        }
    }
}

/// Beyond the paper: the approach frames stages C–G are run in. The paper
/// has one, Z from the object towards the sensor; from 30–70° above the
/// table its fingers reach into the table for anything lower than the
/// finger depth. The extra frames reuse the same points and stages.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ApproachConfig {
    /// The paper's frame (Z towards the sensor, Y the principal axis).
    pub view: bool,
    /// Approach from above, against the table normal; Y the footprint's
    /// principal axis.
    pub top_down: bool,
    /// Frames tilted from the vertical down to the view ray's elevation,
    /// evenly spaced, towards each face of the footprint's least-area
    /// rectangle that faces the sensor.
    pub tilted: u32,
    /// A horizontal approach towards each such face.
    pub side: bool,
    /// Also run each frame turned a quarter turn about its approach, closing
    /// across the other axis (a cube, a mug whose principal axis runs across
    /// the rim).
    pub both_axes: bool,
    /// In the frames beyond the paper's, the contour is drawn from the
    /// points the fingers can reach (within a finger depth of the object's
    /// front), not the whole projection.
    pub reach_band: bool,
    /// Where the fingertips would go into the table, the hand stops short
    /// of it (it is backed off along the approach) as long as the pads
    /// still reach the sides; the paper rejects the window.
    pub stop_above_table: bool,
    /// Where the fingertips end up near the table, the hand rises up to this
    /// much more above `collision.table_clearance_m` [m] — at most to the
    /// middle of the band the tips can be in (`margin_from_table`) — so
    /// that an arm a few millimetres off does not put them into the table.
    /// 0 keeps the tips at the bare clearance.
    pub table_margin_m: f64,
    /// Where the margin may take the tips: at most halfway from the table
    /// itself to the depth the pads must reach (on), or halfway from the
    /// bare clearance to it (off, the rule before 2026-12-25). On a low
    /// object the tips then sit in the middle of the band a shifted hand
    /// can be off in either way (an arm low, or pads shorter than
    /// configured), not nearer its top.
    pub margin_from_table: bool,
    /// Weigh where the pads would close against what the sensor saw: the
    /// share of a pad's face in the object's shadow (behind what the sensor
    /// saw, along its rays), where the object may go on unseen and the pad
    /// would land on it. Windows hidden past `max_occluded` are rejected,
    /// the rest ranked by `occluded_weight_rad`. The paper trusts the
    /// contour.
    pub occlusion_check: bool,
    /// The largest hidden share of a pad kept (`occlusion_check`), 0–1.
    /// 1 keeps every window and leaves it to the ranking: behind a tall box
    /// seen from the side every pad beyond its far face is hidden, and
    /// rejecting them left grasps 5 cm off the centre of mass that slipped.
    /// 0.5 was the rule before (docs/planner.md).
    pub max_occluded: f64,
    /// Ranking: score per unit of the larger pad's hidden share [rad].
    pub occluded_weight_rad: f64,
    /// Ranking: score for a hand whose lowest corner ends up near the
    /// table, growing linearly from 0 at `collision.table_clearance_m` +
    /// `table_margin_m` over it to this at the table (half of it at the
    /// bare clearance, with the defaults) [rad]. Of two
    /// ways to grip a low object, the one whose fingertips stay higher (from
    /// above rather than tilted, whose lower tip corner reaches down) is
    /// the one an arm a few millimetres off does not put into the table.
    pub table_weight_rad: f64,
    /// Ranking: score for fingers swept in close to other points, growing
    /// linearly from 0 with 1 cm of free room around them to this with
    /// none (past the points `collision.max_points_in_finger` forgives)
    /// [rad]. Of two grips that both clear, the one an arm a few
    /// millimetres off does not land on a mug's handle or a neighbour.
    pub room_weight_rad: f64,
    /// Open wider when the closing axis runs along the view: by this times
    /// |X · s| times the seen width (s towards the sensor). A round object
    /// seen at a slant reaches farther on its hidden side than the contour
    /// shows (by r (1 − cos φ) at angle φ). 0 in the paper.
    pub unseen_opening: f64,
    /// Put that extra opening on the far side: the hand moves away from
    /// the sensor by half of it, as far as the seen side keeps
    /// `gripper.clearance_m`. Opened symmetrically, the far finger got only
    /// half the margin the unseen side needs.
    pub unseen_shift: bool,
    /// Where the object nearly fills the gripper (less than this left on
    /// each side of its seen width, fully open) and the closing axis runs along the
    /// view, a far side that reads flat is not trusted: the hand still
    /// moves towards it by the unseen share, as far as the seen side keeps
    /// `tight_fit_clearance_m`. A lying bleach bottle 9.5–9.9 cm across,
    /// seen 8.2–8.6 cm wide, was gripped centred on what was seen and the
    /// far fingertip met its flank; the near side is the one the sensor
    /// measured. 0 turns it off (the paper) [m].
    pub tight_fit_room_m: f64,
    /// The seen side's clearance for that shift [m].
    pub tight_fit_clearance_m: f64,
    /// Open the gripper fully where nothing else is in the way (the tight
    /// opening, seen width + clearance, only where the wide one collides):
    /// sides seen at a grazing angle — a can from above — are wider than
    /// their points show. The paper opens to the seen width.
    pub open_wide: bool,
    /// The fingertips must reach the depth where the sides are
    /// widest (the points within 3 mm of each row's extreme), not only the
    /// boundary band's mean depth: a round side's widest line lies deeper
    /// than that mean, and where something in front stops the palm early (a
    /// mug's handle) the tips' edge meets the side at a slant. The paper
    /// compares the tips with the mean.
    pub reach_contact: bool,
    /// Ranking across frames: score per unit of |Z1 − Z2| / Z_max [rad].
    pub z_diff_weight_rad: f64,
    /// Ranking: score per unit of how far a contact side or the approach
    /// faces away from the sensor, i.e. was not seen [rad].
    pub unseen_weight_rad: f64,
    /// Ranking: score per unit of (1 − cos) of the approach's tilt from
    /// vertical [rad]: from above, the lift pulls along the approach and the
    /// arm stays clear of the table.
    pub tilt_weight_rad: f64,
    /// Ranking: more score per unit of that (1 − cos) for an object no
    /// taller over the table than `gripper.finger_depth_m`, fading
    /// linearly to none at `low_tilt_fade` finger depths [rad]. In the
    /// rigid-body check, graspd's tilted grasps were lifted less often
    /// than the baseline's grasps from above on the same episodes, on five
    /// of six seeds. Counted for tall objects too, the judge lost standing
    /// built-ins and YCB objects (docs/planner.md, the twenty-fourth
    /// round).
    pub low_tilt_weight_rad: f64,
    /// Ranking: more score per radian of the approach's tilt from vertical,
    /// up to `low_tilt_angle_cap_rad`, for a low object (the same share as
    /// `low_tilt_weight_rad`) [rad per rad]. The 1 − cos that weight
    /// counts hardly tells the tilted frames (9–18°, 0.01–0.05) from straight
    /// above, and in the rigid-body check graspd's grasps from those
    /// frames on a lying mustard bottle dropped where the baseline's from
    /// above, on the same axis, lifted. Raising the 1 − cos weight instead
    /// drove off the view's frame too (30° and more), whose windows beat a
    /// grip far off the middle from above, and lost lying YCB objects in
    /// the judge as generated (docs/planner.md, the twenty-sixth round).
    pub low_tilt_angle_weight: f64,
    /// Where `low_tilt_angle_weight` stops growing [rad]: 20°.
    pub low_tilt_angle_cap_rad: f64,
    /// Where `low_tilt_weight_rad` has faded out, as a multiple of the
    /// finger depth (more than 1, at most 10).
    pub low_tilt_fade: f64,
    /// Ranking: score per metre of gravity's lever about the closing line
    /// (the horizontal offset of the footprint's centre from it), which the
    /// pads' torsional friction must carry when lifting [rad/m].
    pub lever_weight_rad_per_m: f64,
    /// The lever weight counts in full for an object whose seen bounding
    /// box holds this volume or more, and in proportion below it [m³]:
    /// gravity's torque grows with the mass, and a light toy gripped off
    /// its centre does not turn in the pads (docs/planner.md, the
    /// twenty-first round). 0 counts it in full always.
    pub lever_full_volume_m3: f64,
    /// Ranking: score per unit of |X · up|, the closing axis's slope: the
    /// walls of things on a table are near vertical, so a sloping closing
    /// axis meets them at a slant [rad].
    pub level_weight_rad: f64,
    /// Ranking: score per unit of the window's seen width over
    /// `gripper.max_opening_m` [rad]. Sides seen at a grazing angle and the
    /// unseen far side make an object wider than its points show, so the
    /// narrower way across is the safer closing (the naive planner's rule).
    pub width_weight_rad: f64,
    /// Ranking: score per radian the closing axis turns (horizontally)
    /// from the footprint rectangle's sides, 0–45°, where the footprint
    /// fills its rectangle like a box's (in full from 95 %, none under
    /// 85 %). A box's silhouette edges are parallel in any view's
    /// projection whatever its yaw, so δ cannot tell a grip across its faces
    /// from one 24° off them, which needs μ 0.67. 0 in the paper.
    pub square_weight_rad: f64,
    /// Estimate the surface's slope where each pad first touches (the
    /// points under the pad within the pad's compliance of its outermost
    /// one, the side's profile across and along the pad) and reject a
    /// window whose contact normal is tilted from the closing axis by more
    /// than `max_contact_tilt_rad`: a mug's flared rim, its handle's flank,
    /// a bottle's shoulder. Stages F and G fit lines to the whole window
    /// and miss a step at its edge. The paper has no such check.
    pub contact_tilt: bool,
    /// The largest contact tilt accepted [rad]. 0.6 (34°) rather than the
    /// friction cone's 0.46 at μ = 0.5: the estimate is coarse (5 mm bins,
    /// a 2 cm fit), and at 0.4–0.5 it also refused held grasps of lying
    /// bottles (`sim-bench --families all`, seeds 1–3, in docs/planner.md).
    pub max_contact_tilt_rad: f64,
    /// The largest contact tilt accepted [rad] where the hand sits on the
    /// table's clearance (its lowest finger corner within 1 mm of
    /// `collision.table_clearance_m` + `approach.table_margin_m`): there
    /// the pads cannot reach down to an object's widest line, so a slanted
    /// contact stays slanted as the pads close. 0.3: lying toys, 1.5–6 cm
    /// tall lobes gripped on their upper flanks (docs/planner.md, the
    /// eighteenth round).
    pub max_contact_tilt_at_table_rad: f64,
    /// With `contact_tilt`: where a pad first touches at its fingertips
    /// and the side reaches further out within 1 cm past them, that flank's
    /// slope is the contact's tilt if it is the larger (a lying toy's limb
    /// under a hand on the table's clearance; docs/planner.md, the
    /// twenty-second round). The points under the pads alone read such a
    /// flank square.
    pub tip_flank: bool,
    /// Ranking: score per radian of contact tilt.
    pub contact_tilt_weight: f64,
    /// Ranking: score per pad that first touches with its fingertips' edge
    /// alone [rad] (every seen point it meets lies in the last
    /// `search.row_step_m` of the pad, while the side goes on up the pad
    /// for another bin): the side is widest at or below the tips, and the
    /// pad meets its upper flank with an edge. A low lobe
    /// gripped so slips in the judge and drops in the rigid-body check
    /// (docs/planner.md, the twenty-third round). Read where the contact
    /// checks run (`contact_tilt` or `contact_depths`).
    pub tips_weight_rad: f64,
    /// Stage G on the contacts themselves: the points each pad touches
    /// first (within 2 mm of the outermost under it) must share a depth
    /// band along the approach, give or take `search.z_diff_max_m`; a duck
    /// closed beak to tail touches the beak 2 cm above the tail. The
    /// paper's Z1 and Z2 are means over every row's boundary.
    pub contact_depths: bool,
    /// Where no frame has an accepted window, before a next view or no
    /// grasp: the naive planner's hand — from above at the centre of the
    /// footprint's least-area rectangle, fully open, closing across its
    /// short side, the palm the clearance over the top — answered when it
    /// clears the table and the cloud, its contacts pass the contact
    /// checks, and the seen short side leaves `tight_fit_clearance_m` a
    /// side. A mug whose 9.3 cm body is wider than any graspable row, or
    /// whose windows all fail δ on a round body, is held this way. The
    /// paper asks for a next view.
    pub footprint_fallback: bool,
    /// The largest contact tilt the footprint fallback is answered with
    /// [rad]. π/2, none refused: the contact-tilt limits pick among
    /// windows, and the fallback is the last resort before `no_grasp`,
    /// where a slanted grasp may still hold and no grasp never does (a
    /// pebble lying low, its widest line inside the table band stage A
    /// takes away, reads slanted from above; the naive planner's hand
    /// holds it). The tilt is in the answer's reason. Before, the general
    /// limits applied (`max_contact_tilt_at_table_rad` where the pads sit
    /// on the table's clearance, as the fallback's mostly do).
    pub fallback_max_contact_tilt_rad: f64,
    /// The largest gap between the depths where the two pads first touch
    /// (`contact_depths`) the footprint fallback is answered with [m],
    /// tried only where its lenient pass (`fallback_max_contact_tilt_rad`)
    /// finds no hand at either height within the windows' limit,
    /// `search.z_diff_max_m`, so no hand answered before moves. A teddy
    /// lying on its back, seen from above, meets one pad with an arm 14 mm
    /// over the other's body and has no accepted window, where the naive
    /// planner's hand lifts it in the rigid-body check (the twenty-fifth
    /// round). Contacts at two depths turn the object about the fingers'
    /// width until they line up; no grasp never holds.
    pub fallback_max_z_diff_m: f64,
    /// The footprint fallback also tries closing across the rectangle's
    /// long side, where that leaves `tight_fit_clearance_m` a side too, and
    /// answers whichever side meets the less slanted contacts (the short
    /// side on a tie). A wedge at rest whose slope faces away from the
    /// sensor is seen as two walls: across the short side one pad lands on
    /// the unseen slope and the wedge slips out, across the other the pads
    /// meet its two upright faces (the twenty-eighth round).
    pub fallback_long_side: bool,
}

impl Default for ApproachConfig {
    fn default() -> Self {
        Self {
            view: true,
            top_down: true,
            tilted: 2,
            side: true,
            both_axes: true,
            reach_band: true,
            stop_above_table: true,
            table_margin_m: 0.005,
            margin_from_table: true,
            occlusion_check: true,
            max_occluded: 1.0,
            occluded_weight_rad: 0.3,
            table_weight_rad: 0.6,
            room_weight_rad: 0.3,
            unseen_opening: 1.0,
            unseen_shift: true,
            tight_fit_room_m: 0.01,
            tight_fit_clearance_m: 0.0025,
            open_wide: true,
            reach_contact: true,
            z_diff_weight_rad: 0.05,
            unseen_weight_rad: 0.15,
            tilt_weight_rad: 0.05,
            low_tilt_weight_rad: 4.0,
            low_tilt_angle_weight: 2.0,
            low_tilt_angle_cap_rad: 20f64.to_radians(),
            low_tilt_fade: 3.0,
            level_weight_rad: 0.3,
            width_weight_rad: 0.4,
            square_weight_rad: 1.0,
            lever_weight_rad_per_m: 10.0,
            lever_full_volume_m3: 0.0005,
            contact_tilt: true,
            tip_flank: true,
            max_contact_tilt_rad: 0.6,
            max_contact_tilt_at_table_rad: 0.3,
            contact_tilt_weight: 0.0,
            tips_weight_rad: 0.4,
            contact_depths: true,
            footprint_fallback: true,
            fallback_max_contact_tilt_rad: std::f64::consts::FRAC_PI_2,
            fallback_max_z_diff_m: 0.03,
            fallback_long_side: true,
        }
    }
}

impl ApproachConfig {
    /// The paper: the view frame only.
    pub fn paper() -> Self {
        Self {
            view: true,
            top_down: false,
            tilted: 0,
            side: false,
            both_axes: false,
            reach_band: false,
            stop_above_table: false,
            table_margin_m: 0.0,
            margin_from_table: false,
            occlusion_check: false,
            max_occluded: 1.0,
            occluded_weight_rad: 0.0,
            table_weight_rad: 0.0,
            room_weight_rad: 0.0,
            unseen_opening: 0.0,
            unseen_shift: false,
            tight_fit_room_m: 0.0,
            tight_fit_clearance_m: 0.0025,
            open_wide: false,
            reach_contact: false,
            // One frame, ranked as the paper ranks: δ (and the centre tie-break).
            z_diff_weight_rad: 0.0,
            unseen_weight_rad: 0.0,
            tilt_weight_rad: 0.0,
            low_tilt_weight_rad: 0.0,
            low_tilt_angle_weight: 0.0,
            low_tilt_angle_cap_rad: 20f64.to_radians(),
            low_tilt_fade: 3.0,
            level_weight_rad: 0.0,
            width_weight_rad: 0.0,
            square_weight_rad: 0.0,
            lever_weight_rad_per_m: 0.0,
            lever_full_volume_m3: 0.0,
            contact_tilt: false,
            tip_flank: false,
            max_contact_tilt_rad: 0.6,
            max_contact_tilt_at_table_rad: 0.3,
            contact_tilt_weight: 0.0,
            tips_weight_rad: 0.0,
            contact_depths: false,
            footprint_fallback: false,
            fallback_max_contact_tilt_rad: std::f64::consts::FRAC_PI_2,
            fallback_max_z_diff_m: 0.03,
            fallback_long_side: false,
        }
    }
}

/// A configuration value out of bounds, named by its key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    #[error("{key} = {value}: {rule}")]
    OutOfRange {
        key: &'static str,
        value: f64,
        rule: &'static str,
    },
    #[error("config: {0}")]
    Parse(String),
}

fn out_of_range(key: &'static str, value: f64, rule: &'static str) -> ConfigError {
    ConfigError::OutOfRange { key, value, rule }
}

impl PlannerConfig {
    /// Parses TOML (unknown keys are errors) and validates.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// Checks every value; the error names the first key at fault.
    pub fn validate(&self) -> Result<(), ConfigError> {
        fn positive(key: &'static str, v: f64, max: f64) -> Result<(), ConfigError> {
            if v.is_finite() && v > 0.0 && v <= max {
                Ok(())
            } else {
                Err(out_of_range(
                    key,
                    v,
                    "must be positive and finite, and not absurdly large",
                ))
            }
        }
        fn non_negative(key: &'static str, v: f64, max: f64) -> Result<(), ConfigError> {
            if v.is_finite() && (0.0..=max).contains(&v) {
                Ok(())
            } else {
                Err(out_of_range(
                    key,
                    v,
                    "must be zero or positive, finite, and not absurdly large",
                ))
            }
        }
        fn count(key: &'static str, v: u32, min: u32, max: u32) -> Result<(), ConfigError> {
            if (min..=max).contains(&v) {
                Ok(())
            } else {
                Err(out_of_range(
                    key,
                    v as f64,
                    "count outside its allowed range",
                ))
            }
        }
        let g = &self.gripper;
        positive("gripper.max_opening_m", g.max_opening_m, 2.0)?;
        positive("gripper.hand_width_m", g.hand_width_m, 1.0)?;
        positive("gripper.finger_depth_m", g.finger_depth_m, 1.0)?;
        positive("gripper.finger_thickness_m", g.finger_thickness_m, 0.5)?;
        non_negative("gripper.clearance_m", g.clearance_m, 0.1)?;
        positive("gripper.pregrasp_distance_m", g.pregrasp_distance_m, 2.0)?;
        if 2.0 * g.clearance_m >= g.max_opening_m {
            return Err(out_of_range(
                "gripper.clearance_m",
                g.clearance_m,
                "twice the clearance must be less than gripper.max_opening_m",
            ));
        }
        let s = &self.sensor;
        non_negative("sensor.min_range_m", s.min_range_m, 100.0)?;
        positive("sensor.max_range_m", s.max_range_m, 100.0)?;
        if s.max_range_m <= s.min_range_m {
            return Err(out_of_range(
                "sensor.max_range_m",
                s.max_range_m,
                "must be greater than sensor.min_range_m",
            ));
        }
        let i = &self.isolate;
        positive("isolate.voxel_size_m", i.voxel_size_m, 0.1)?;
        if i.voxel_size_m < 0.0005 {
            return Err(out_of_range(
                "isolate.voxel_size_m",
                i.voxel_size_m,
                "must be at least 0.0005 m",
            ));
        }
        positive("isolate.ransac_threshold_m", i.ransac_threshold_m, 0.2)?;
        count("isolate.ransac_iterations", i.ransac_iterations, 1, 100_000)?;
        count(
            "isolate.ransac_sample_points",
            i.ransac_sample_points,
            10,
            10_000_000,
        )?;
        count("isolate.max_planes", i.max_planes, 1, 10)?;
        count("isolate.min_table_points", i.min_table_points, 3, u32::MAX)?;
        positive("isolate.cluster_tolerance_m", i.cluster_tolerance_m, 0.5)?;
        count(
            "isolate.min_cluster_points",
            i.min_cluster_points,
            3,
            u32::MAX,
        )?;
        positive("isolate.max_object_extent_m", i.max_object_extent_m, 10.0)?;
        non_negative("isolate.min_object_extent_m", i.min_object_extent_m, 10.0)?;
        positive("isolate.max_object_height_m", i.max_object_height_m, 10.0)?;
        positive(
            "isolate.max_object_distance_m",
            i.max_object_distance_m,
            100.0,
        )?;
        non_negative("isolate.support_gap_m", i.support_gap_m, 1.0)?;
        if let Some(m) = i.table_margin_m {
            positive("isolate.table_margin_m", m, 0.2)?;
        }
        non_negative("isolate.min_object_height_m", i.min_object_height_m, 10.0)?;
        non_negative("isolate.min_object_rise_m", i.min_object_rise_m, 1.0)?;
        let up = i.world_up.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(up.is_finite() && (1e-6..=1e6).contains(&up)) {
            return Err(out_of_range(
                "isolate.world_up",
                up,
                "its length must be finite and non-zero: a direction, as [x, y, z]",
            ));
        }
        positive(
            "isolate.max_table_tilt_rad",
            i.max_table_tilt_rad,
            std::f64::consts::FRAC_PI_2,
        )?;
        if i.cluster_tolerance_m < i.voxel_size_m {
            return Err(out_of_range(
                "isolate.cluster_tolerance_m",
                i.cluster_tolerance_m,
                "must be at least isolate.voxel_size_m, or every voxel is its own cluster",
            ));
        }
        let r = &self.search;
        positive("search.row_step_m", r.row_step_m, 0.1)?;
        non_negative("search.min_width_m", r.min_width_m, 1.0)?;
        positive("search.z_diff_max_m", r.z_diff_max_m, 1.0)?;
        positive(
            "search.max_delta_rad",
            r.max_delta_rad,
            std::f64::consts::PI,
        )?;
        positive("search.boundary_band_m", r.boundary_band_m, 0.1)?;
        non_negative(
            "search.center_weight_rad_per_m",
            r.center_weight_rad_per_m,
            100.0,
        )?;
        count("search.max_alternatives", r.max_alternatives, 0, 1000)?;
        positive(
            "search.max_slant_rad",
            r.max_slant_rad,
            std::f64::consts::FRAC_PI_2,
        )?;
        non_negative("search.slant_weight", r.slant_weight, 100.0)?;
        non_negative("search.contact_band_m", r.contact_band_m, 0.1)?;
        non_negative("search.contact_min_span_m", r.contact_min_span_m, 1.0)?;
        if r.row_step_m * 2.0 > g.hand_width_m {
            return Err(ConfigError::OutOfRange {
                key: "search.row_step_m",
                value: r.row_step_m,
                rule:
                    "must be at most half of gripper.hand_width_m, so a window has two rows to fit",
            });
        }
        non_negative(
            "collision.table_clearance_m",
            self.collision.table_clearance_m,
            1.0,
        )?;
        count("target.candidates", self.target.candidates, 1, 64)?;
        let a = &self.approach;
        if !(a.view || a.top_down || a.tilted > 0 || a.side) {
            return Err(out_of_range(
                "approach.view",
                0.0,
                "at least one approach frame must be on (view, top_down, tilted or side)",
            ));
        }
        count("approach.tilted", a.tilted, 0, 16)?;
        non_negative("approach.z_diff_weight_rad", a.z_diff_weight_rad, 100.0)?;
        non_negative("approach.unseen_weight_rad", a.unseen_weight_rad, 100.0)?;
        non_negative("approach.tilt_weight_rad", a.tilt_weight_rad, 100.0)?;
        non_negative("approach.low_tilt_weight_rad", a.low_tilt_weight_rad, 100.0)?;
        if !(a.low_tilt_fade > 1.0 && a.low_tilt_fade <= 10.0) {
            return Err(out_of_range(
                "approach.low_tilt_fade",
                a.low_tilt_fade,
                "must be more than 1 and at most 10 (a multiple of gripper.finger_depth_m)",
            ));
        }
        non_negative(
            "approach.low_tilt_angle_weight",
            a.low_tilt_angle_weight,
            100.0,
        )?;
        positive(
            "approach.low_tilt_angle_cap_rad",
            a.low_tilt_angle_cap_rad,
            std::f64::consts::PI,
        )?;
        non_negative("approach.unseen_opening", a.unseen_opening, 10.0)?;
        non_negative("approach.tight_fit_room_m", a.tight_fit_room_m, 0.1)?;
        non_negative(
            "approach.tight_fit_clearance_m",
            a.tight_fit_clearance_m,
            0.1,
        )?;
        non_negative("approach.table_margin_m", a.table_margin_m, 0.1)?;
        non_negative(
            "approach.lever_weight_rad_per_m",
            a.lever_weight_rad_per_m,
            1000.0,
        )?;
        non_negative("approach.lever_full_volume_m3", a.lever_full_volume_m3, 1.0)?;
        non_negative("approach.level_weight_rad", a.level_weight_rad, 100.0)?;
        non_negative("approach.width_weight_rad", a.width_weight_rad, 100.0)?;
        non_negative("approach.square_weight_rad", a.square_weight_rad, 100.0)?;
        non_negative("approach.max_occluded", a.max_occluded, 1.0)?;
        non_negative("approach.occluded_weight_rad", a.occluded_weight_rad, 100.0)?;
        non_negative("approach.table_weight_rad", a.table_weight_rad, 100.0)?;
        non_negative("approach.room_weight_rad", a.room_weight_rad, 100.0)?;
        positive(
            "approach.max_contact_tilt_rad",
            a.max_contact_tilt_rad,
            std::f64::consts::FRAC_PI_2,
        )?;
        positive(
            "approach.max_contact_tilt_at_table_rad",
            a.max_contact_tilt_at_table_rad,
            std::f64::consts::FRAC_PI_2,
        )?;
        non_negative("approach.contact_tilt_weight", a.contact_tilt_weight, 100.0)?;
        non_negative("approach.tips_weight_rad", a.tips_weight_rad, 100.0)?;
        positive(
            "approach.fallback_max_contact_tilt_rad",
            a.fallback_max_contact_tilt_rad,
            std::f64::consts::FRAC_PI_2,
        )?;
        positive(
            "approach.fallback_max_z_diff_m",
            a.fallback_max_z_diff_m,
            1.0,
        )?;
        let n = &self.next_view;
        positive("next_view.distance_m", n.distance_m, 100.0)?;
        positive("next_view.plane_threshold_m", n.plane_threshold_m, 0.2)?;
        non_negative("next_view.min_height_m", n.min_height_m, 10.0)?;
        if !(s.min_range_m..=s.max_range_m).contains(&n.distance_m) {
            return Err(out_of_range(
                "next_view.distance_m",
                n.distance_m,
                "must lie within [sensor.min_range_m, sensor.max_range_m]",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_roundtrip_through_toml() {
        let c = PlannerConfig::default();
        c.validate().unwrap();
        let text = toml::to_string(&c).unwrap();
        assert_eq!(PlannerConfig::from_toml(&text).unwrap(), c);
    }

    #[test]
    fn the_paper_preset_is_valid_and_matches_its_file() {
        let c = PlannerConfig::paper();
        c.validate().unwrap();
        let file = include_str!("../../examples/paper.toml");
        assert_eq!(PlannerConfig::from_toml(file).unwrap(), c);
        assert_ne!(c, PlannerConfig::default());
    }

    #[test]
    fn no_approach_frame_is_refused() {
        let e = PlannerConfig::from_toml(
            "[approach]\nview = false\ntop_down = false\ntilted = 0\nside = false\n",
        )
        .unwrap_err();
        assert!(e.to_string().contains("approach.view"), "{e}");
    }

    #[test]
    fn unknown_key_is_refused() {
        let e = PlannerConfig::from_toml("[gripper]\nmax_openin_m = 0.1\n").unwrap_err();
        assert!(e.to_string().contains("max_openin_m"), "{e}");
    }

    #[test]
    fn errors_name_the_key() {
        let e = PlannerConfig::from_toml("[next_view]\ndistance_m = 0.2\n").unwrap_err();
        assert!(e.to_string().contains("next_view.distance_m"), "{e}");
        let e = PlannerConfig::from_toml("[gripper]\nhand_width_m = -1\n").unwrap_err();
        assert!(e.to_string().contains("gripper.hand_width_m"), "{e}");
        let e =
            PlannerConfig::from_toml("[approach]\nlever_full_volume_m3 = -0.001\n").unwrap_err();
        assert!(
            e.to_string().contains("approach.lever_full_volume_m3"),
            "{e}"
        );
        for gap in ["0.0", "-0.01", "2.0"] {
            let e =
                PlannerConfig::from_toml(&format!("[approach]\nfallback_max_z_diff_m = {gap}\n"))
                    .unwrap_err();
            assert!(
                e.to_string().contains("approach.fallback_max_z_diff_m"),
                "{e}"
            );
        }
        for (key, value) in [
            ("low_tilt_angle_weight", "-1.0"),
            ("low_tilt_angle_weight", "1000.0"),
            ("low_tilt_angle_cap_rad", "0.0"),
            ("low_tilt_angle_cap_rad", "4.0"),
        ] {
            let e =
                PlannerConfig::from_toml(&format!("[approach]\n{key} = {value}\n")).unwrap_err();
            assert!(e.to_string().contains(&format!("approach.{key}")), "{e}");
        }
        for (key, value) in [
            ("world_up", "[0.0, 0.0, 0.0]"),
            ("world_up", "[0.0, 0.0, nan]"),
            ("max_table_tilt_rad", "0.0"),
            ("max_table_tilt_rad", "1.6"),
        ] {
            let e = PlannerConfig::from_toml(&format!("[isolate]\n{key} = {value}\n")).unwrap_err();
            assert!(e.to_string().contains(&format!("isolate.{key}")), "{e}");
        }
        let c = PlannerConfig::from_toml("[isolate]\nworld_up = [0.0, 0.0, -2.0]\n").unwrap();
        assert_eq!(
            c.isolate.world_up,
            [0.0, 0.0, -2.0],
            "any length, either way"
        );
    }

    #[test]
    fn a_low_tilt_fade_of_one_finger_depth_or_less_is_refused_by_name() {
        // The fade divides by (fade − 1): at 1 or below it has no width.
        for fade in ["1.0", "0.5", "11.0"] {
            let e = PlannerConfig::from_toml(&format!("[approach]\nlow_tilt_fade = {fade}\n"))
                .unwrap_err();
            assert!(e.to_string().contains("approach.low_tilt_fade"), "{e}");
        }
        assert!(PlannerConfig::from_toml("[approach]\nlow_tilt_fade = 1.5\n").is_ok());
    }

    #[test]
    fn partial_file_keeps_other_defaults() {
        let c = PlannerConfig::from_toml("[gripper]\nmax_opening_m = 0.085\n").unwrap();
        assert_eq!(c.gripper.max_opening_m, 0.085);
        assert_eq!(
            c.gripper.hand_width_m,
            GripperConfig::default().hand_width_m
        );
    }
}
