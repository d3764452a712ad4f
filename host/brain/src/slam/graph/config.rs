//! What graph SLAM is tuned by, one part per end: the local trajectory builder's
//! ([`LocalConfig`]), loop closure's ([`LoopClosureConfig`]) and the optimiser's
//! ([`OptimizerConfig`]), and the map rebuilt at the end.

use super::matcher::Window;
use super::optimizer::Kernel;
use crate::slam::mapping::MappingConfig;

/// Everything graph SLAM is tuned by.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GraphConfig {
    /// The front end: scans matched into submaps, nodes.
    pub local: LocalConfig,
    /// Loop closure: nodes against finished submaps.
    pub loops: LoopClosureConfig,
    /// The pose graph's optimisation.
    pub optimizer: OptimizerConfig,
    /// The map rebuilt at the end.
    pub mapping: MappingConfig,
}

/// The local trajectory builder: each scan matched against the active submaps, from the
/// odometry's prediction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalConfig {
    /// Submap cell size, m.
    pub resolution_m: f64,
    /// Width of the likelihood field around each hit, m: narrow, for precision (the
    /// correlative search and the last refinement run on it).
    pub sigma_m: f64,
    /// Width of the wide field refinement starts on, m: its basin reaches a pose that a
    /// fast turn left a few centimetres off.
    pub sigma_wide_m: f64,
    /// Width of the field between, m.
    pub sigma_mid_m: f64,
    /// Nodes a submap takes before the next one starts (it takes twice as many in all;
    /// Cartographer's 90: 35 drifted more on generated office worlds).
    pub nodes_per_submap: usize,
    /// Beams shorter than this are dropped, m.
    pub min_range_m: f32,
    /// Beams longer than this are left out of matching and submaps, m.
    pub max_range_m: f32,
    /// A new node after this much motion since the last (m, rad) or this long (us).
    pub node_every: (f64, f64, i64),
    /// Matching's window around the odometry's prediction.
    pub window: Window,
    /// Scans further apart than this are matched as after a glitch, us.
    pub max_gap_us: i64,
    /// Matching's window when the odometry jumped.
    pub glitch_window: Window,
    /// Refinement's pull towards the odometry's prediction (per m, per rad; the points'
    /// mean squared misfit is the cost it is added to). Where walls constrain the pose, the
    /// points' curvature on its weaker axis is 10 to 40 per m^2 (ACES, the 1st to the 90th
    /// percentile), so 1 moves the match by a few percent of what the odometry disagrees by;
    /// along a corridor, where the scan says nothing, the odometry decides. (1 per m: Intel
    /// 0.017 to 0.015 m and ACES 0.042 to 0.038 m, each the mean over five optimiser
    /// rhythms; 10 bent ACES; a pull on the heading made ACES worse.)
    pub prior: (f64, f64),
    /// Odometry faster than this is a glitch and is not used for the prediction, m/s.
    pub max_speed_m_s: f64,
    /// The most cells one submap may hold.
    pub max_submap_cells: usize,
    /// Information of a node's pose in its submaps (x, y, theta): the edges the front end
    /// adds to the pose graph.
    pub information: [f64; 3],
    /// A gap in the scans over which the odometry moved further than this (m) is a blind
    /// stretch (a lidar that dropped out): the robot is not matched into the submaps it left
    /// (it may be metres from them, and a match there would tie it to the wrong place), new
    /// submaps start, and only a weak edge, as uncertain as odometry alone, joins the two
    /// sides; loop closure ties them again.
    pub blind_m: f64,
}

impl Default for LocalConfig {
    fn default() -> Self {
        Self {
            resolution_m: 0.05,
            sigma_m: 0.02,
            sigma_wide_m: 0.15,
            sigma_mid_m: 0.08,
            nodes_per_submap: 90,
            min_range_m: 0.15,
            max_range_m: 30.0,
            node_every: (0.1, 0.1, 5_000_000),
            window: Window {
                xy_m: 0.15,
                theta_rad: 0.15,
                penalty: (0.0, 0.0),
            },
            max_gap_us: 1_000_000,
            glitch_window: Window {
                xy_m: 0.5,
                theta_rad: std::f64::consts::PI,
                penalty: (0.0, 0.2),
            },
            prior: (1.0, 0.0),
            max_speed_m_s: 2.0,
            max_submap_cells: 16 << 20,
            information: [1e4, 1e4, 1e5],
            blind_m: 1.0,
        }
    }
}

/// Loop closure: nodes searched against finished submaps nearby, by branch and bound, in a
/// window that grows with the drift distance since the submap; with `global_after` set,
/// whole submaps are searched once the local search keeps failing (global).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopClosureConfig {
    /// Submaps whose centre is within this of the node, m.
    pub radius_m: f64,
    /// The widest window around the node's estimate.
    pub window: Window,
    /// The narrowest window (for a submap just left behind); the window widens with the
    /// distance travelled since the submap by `window_growth` (m per m, rad per m), as the
    /// drift does.
    pub window_min: Window,
    /// See `window_min`.
    pub window_growth: (f64, f64),
    /// Searches with points at least this far apart (in firing order), m.
    pub point_spacing_m: f64,
    /// Searches with points out to this range, m.
    pub max_range_m: f64,
    /// The most submaps searched per node (the nearest).
    pub submaps_per_node: usize,
    /// The least score accepted.
    pub min_score: f64,
    /// The fewest points a scan must have.
    pub min_points: usize,
    /// A match further from the node's estimate than this many times the narrowest window
    /// widened by the drift distance (see [`super::drift_distances`]) is dropped. The search
    /// window grows with the distance travelled since the submap, but where loop closures
    /// since then already tie the node to the submap's place, the estimate cannot be metres
    /// off: a match that far is the room next door, which looks the same. (6 let most false
    /// ones through on a generated office; a search window sized by the drift distance
    /// itself lost true closures on the Intel log.)
    pub max_offset: f64,
    /// Search every this many nodes (`usize::MAX`: never).
    pub every: usize,
    /// Information of a loop closure (x, y, theta).
    pub information: [f64; 3],
    /// Finished submaps whose pooled fields are kept for the searches.
    pub pooled_cache: usize,
    /// A blind stretch (see [`LocalConfig::blind_m`]) counts this many times its length as
    /// drift distance: odometry alone drifts an order of magnitude faster than scan matching.
    pub blind_drift: f64,
    /// Global search: once the local search has found nothing for this many nodes running
    /// (it searched, and the robot is not where the graph thinks), every
    /// [`LoopClosureConfig::global_every`]-th node is searched against one whole finished
    /// submap (in turn), every heading, as Cartographer's global constraint search does:
    /// the loop the local window cannot reach (`usize::MAX`, the default: never). Off by
    /// default: in a building of repeating blocks three matches along one corridor agree
    /// with each other as well in the corridor beside it, and a false closure moves the
    /// map by tens of metres (`botlab slam --global-search 30` turns it on).
    pub global_after: usize,
    /// See `global_after`.
    pub global_every: usize,
    /// The least score of a global match.
    pub global_min_score: f64,
    /// A global match is a candidate until another, from a later node, agrees with it: the
    /// two matches place the two nodes as the trajectory between them does, within this
    /// much (m, plus `global_agree.1` per m travelled between them; rad). Buildings repeat
    /// themselves; two places that agree by chance are far rarer than one.
    pub global_agree: (f64, f64, f64),
    /// Candidates older than this many nodes are forgotten.
    pub global_keep: usize,
    /// Global matches that must agree (this one and earlier candidates) before they are
    /// taken, spread over at least `global_span_m` of the way.
    pub global_confirm: usize,
    /// See `global_confirm`, m.
    pub global_span_m: f64,
}

impl Default for LoopClosureConfig {
    fn default() -> Self {
        Self {
            radius_m: 7.0,
            window: Window {
                xy_m: 4.0,
                theta_rad: 0.5,
                penalty: (0.0, 0.0),
            },
            window_min: Window {
                xy_m: 0.3,
                theta_rad: 0.1,
                penalty: (0.0, 0.0),
            },
            window_growth: (0.05, 0.01),
            point_spacing_m: 0.1,
            max_range_m: 30.0,
            submaps_per_node: 3,
            min_score: 0.55,
            min_points: 40,
            max_offset: 3.0,
            every: 3,
            information: [1e4, 1e4, 1e5],
            pooled_cache: 16,
            blind_drift: 10.0,
            global_after: usize::MAX,
            global_every: 5,
            global_min_score: 0.7,
            global_agree: (0.3, 0.02, 0.1),
            global_keep: 150,
            global_confirm: 3,
            global_span_m: 4.0,
        }
    }
}

impl LoopClosureConfig {
    /// How uncertain a pose is after `drift_m` of drift distance: the narrowest window
    /// widened by the growth (m, rad), uncapped.
    pub fn uncertainty(&self, drift_m: f64) -> (f64, f64) {
        (
            self.window_min.xy_m + self.window_growth.0 * drift_m,
            self.window_min.theta_rad + self.window_growth.1 * drift_m,
        )
    }
}

/// The pose graph's optimisation (sparse pose adjustment).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptimizerConfig {
    /// Optimise every this many nodes (when there are new loop closures).
    pub every: usize,
    /// Levenberg-Marquardt iterations per optimisation.
    pub iterations: usize,
    /// Loop closures' robust kernel. Huber: a true closure after a long loop is many
    /// standard deviations from the estimate, and a redescending kernel (DCS) would drop it.
    pub kernel: Kernel,
}

impl Default for OptimizerConfig {
    fn default() -> Self {
        Self {
            every: 30,
            iterations: 10,
            kernel: Kernel::Huber(10.0),
        }
    }
}
