//! Graph SLAM (Hess et al. 2016, "Real-time loop closure in 2D lidar SLAM", in outline):
//!
//! - **local SLAM**: each scan is matched against the older of two active submaps by
//!   correlative scan matching (branch and bound over max-pooled likelihood fields, then
//!   Gauss-Newton below a cell), starting from the odometry's prediction; scans that moved
//!   far enough become nodes and go into both active submaps;
//! - **loop closure**: nodes are searched against finished submaps within a radius by
//!   branch and bound over a wide window; a match scoring above a threshold becomes an edge;
//! - **the back end**: sparse pose adjustment ([`optimizer`]) every few nodes, loop closures
//!   under a Huber kernel, handed out as a [`SolveJob`] that the caller may run aside (the
//!   host runs it on a thread) while the front end goes on matching; the map is rebuilt from
//!   the optimised nodes at the end.
//!
//! Deterministic: no randomness, and an optimisation's result is taken in at the next node
//! (waiting for it if need be), never when it happens to finish, so where and how fast it
//! runs changes nothing; the same events and configuration give the same trajectory, bit for
//! bit.

pub mod matcher;
pub mod optimizer;
pub mod submap;

use botlab_map::OccupancyGrid;

use super::mapping::{Mapper, MappingConfig};
use super::scan::{deskewed_endpoints, span_poses, LaserScan};
use super::Input;
use crate::geometry::{pose_at, Pose, Stamped};
use matcher::{levels_for, search, Window};
use optimizer::{Edge, Kernel, Optimizer};
use submap::{Pooled, Submap};

/// Everything graph SLAM is tuned by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraphConfig {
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
    /// Local matching's window around the odometry's prediction.
    pub local_window: Window,
    /// Scans further apart than this are matched as after a glitch, us.
    pub max_gap_us: i64,
    /// Local matching's window when the odometry jumped.
    pub glitch_window: Window,
    /// Local refinement's pull towards the odometry's prediction (per m, per rad; the
    /// points' mean squared misfit is the cost it is added to). Where walls constrain the
    /// pose, the points' curvature on its weaker axis is 10 to 40 per m^2 (ACES, the 1st to
    /// the 90th percentile), so 1 moves the match by a few percent of what the odometry
    /// disagrees by; along a corridor, where the scan says nothing, the odometry decides. (1
    /// per m: Intel 0.017 to 0.015 m and ACES 0.042 to 0.038 m, each the mean over five
    /// optimiser rhythms; 10 bent ACES; a pull on the heading made ACES worse.)
    pub local_prior: (f64, f64),
    /// Loop closure: submaps whose centre is within this of the node, m.
    pub loop_radius_m: f64,
    /// Loop closure's widest window around the node's estimate.
    pub loop_window: Window,
    /// Loop closure's narrowest window (for a submap just left behind); the window widens
    /// with the distance travelled since the submap by `loop_window_growth` (m per m, rad
    /// per m), as the drift does.
    pub loop_window_min: Window,
    /// See `loop_window_min`.
    pub loop_window_growth: (f64, f64),
    /// Loop closure searches with points at least this far apart (in firing order), m.
    pub loop_point_spacing_m: f64,
    /// Loop closure searches with points out to this range, m.
    pub loop_max_range_m: f64,
    /// Loop closure: the most submaps searched per node (the nearest).
    pub loop_submaps_per_node: usize,
    /// Loop closure: the least score accepted.
    pub loop_min_score: f64,
    /// Loop closure: the fewest points a scan must have.
    pub loop_min_points: usize,
    /// Loop closure: a match further from the node's estimate than this many times the
    /// narrowest window widened by the drift distance (see [`drift_distances`]) is dropped.
    /// The search window grows with the distance travelled since the submap, but where
    /// loop closures since then already tie the node to the submap's place, the estimate
    /// cannot be metres off: a match that far is the room next door, which looks the same.
    /// (6 let most false ones through on a generated office; a search window sized by the
    /// drift distance itself lost true closures on the Intel log.)
    pub loop_max_offset: f64,
    /// Loop closure: search every this many nodes.
    pub loop_every: usize,
    /// Optimise every this many nodes (when there are new loop closures).
    pub optimise_every: usize,
    /// Levenberg-Marquardt iterations per optimisation.
    pub iterations: usize,
    /// Information of a node's pose in its submaps (x, y, theta).
    pub local_information: [f64; 3],
    /// Information of a loop closure.
    pub loop_information: [f64; 3],
    /// Loop closures' robust kernel. Huber: a true closure after a long loop is many
    /// standard deviations from the estimate, and a redescending kernel (DCS) would drop it.
    pub kernel: Kernel,
    /// Odometry faster than this is a glitch and is not used for the prediction, m/s.
    pub max_speed_m_s: f64,
    /// The most cells one submap may hold.
    pub max_submap_cells: usize,
    /// Finished submaps whose pooled fields are kept for loop closure.
    pub pooled_cache: usize,
    /// The map rebuilt at the end.
    pub mapping: MappingConfig,
}

impl Default for GraphConfig {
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
            local_window: Window {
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
            local_prior: (1.0, 0.0),
            loop_radius_m: 7.0,
            loop_window: Window {
                xy_m: 4.0,
                theta_rad: 0.5,
                penalty: (0.0, 0.0),
            },
            loop_window_min: Window {
                xy_m: 0.3,
                theta_rad: 0.1,
                penalty: (0.0, 0.0),
            },
            loop_window_growth: (0.05, 0.01),
            loop_point_spacing_m: 0.1,
            loop_max_range_m: 30.0,
            loop_submaps_per_node: 3,
            loop_min_score: 0.55,
            loop_min_points: 40,
            loop_every: 3,
            loop_max_offset: 3.0,
            optimise_every: 30,
            iterations: 10,
            local_information: [1e4, 1e4, 1e5],
            loop_information: [1e4, 1e4, 1e5],
            kernel: Kernel::Huber(10.0),
            max_speed_m_s: 2.0,
            max_submap_cells: 16 << 20,
            pooled_cache: 16,
            mapping: MappingConfig::default(),
        }
    }
}

/// Counts and timings.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct GraphStats {
    /// Scans processed.
    pub scans: usize,
    /// Scans skipped (no odometry around them yet).
    pub skipped: usize,
    /// Nodes.
    pub nodes: usize,
    /// Submaps.
    pub submaps: usize,
    /// Loop-closure searches run.
    pub loop_searches: usize,
    /// Loop closures accepted.
    pub loop_closures: usize,
    /// Loop-closure matches dropped as further from the estimate than the drift allows.
    pub loop_too_far: usize,
    /// Optimisations run.
    pub optimisations: usize,
    /// Time each optimisation took, us (from the injected clock; empty without one).
    pub solve_us: Vec<u64>,
    /// Odometry glitches (implausible speed) not used for the prediction.
    pub odometry_glitches: usize,
}

struct Node {
    pose: Pose,
    /// Distance travelled from the first node, m (from the local estimates).
    travelled: f64,
    t_us: i64,
    scan: LaserScan,
    /// Odometry motion from the scan's first beam to its last.
    skew: Pose,
}

/// One pose per scan: relative to a node, so it follows the node when the graph moves.
struct TrajectoryEntry {
    t_us: i64,
    node: usize,
    relative: Pose,
}

/// The clock the back end is timed by, shared with wherever its jobs run.
type Clock = std::sync::Arc<std::sync::Mutex<Box<dyn FnMut() -> u64 + Send>>>;

/// One optimisation of the graph as it stood, handed to the executor of
/// [`GraphSlam::with_executor`] to run wherever it likes; [`SolveJob::run`] does it.
pub struct SolveJob {
    optimizer: Optimizer,
    poses: Vec<Pose>,
    edges: Vec<Edge>,
    iterations: usize,
    clock: Option<Clock>,
}

impl std::fmt::Debug for SolveJob {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SolveJob")
            .field("nodes", &self.poses.len())
            .field("edges", &self.edges.len())
            .field("iterations", &self.iterations)
            .finish_non_exhaustive()
    }
}

impl SolveJob {
    /// Runs the optimisation (timed by the graph's clock, if it has one).
    pub fn run(mut self) -> Solved {
        let clock = self.clock.as_ref();
        let now = || clock.and_then(|c| c.lock().ok().map(|mut c| c()));
        let t0 = now();
        self.optimizer
            .optimise(&mut self.poses, &self.edges, self.iterations);
        let solve_us = t0.zip(now()).map(|(t0, t1)| t1.saturating_sub(t0));
        Solved {
            optimizer: self.optimizer,
            poses: self.poses,
            solve_us,
        }
    }
}

/// A finished [`SolveJob`], to be handed back.
pub struct Solved {
    optimizer: Optimizer,
    /// The nodes it held, optimised.
    poses: Vec<Pose>,
    /// How long it took, us (with a clock).
    solve_us: Option<u64>,
}

impl std::fmt::Debug for Solved {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Solved")
            .field("nodes", &self.poses.len())
            .field("solve_us", &self.solve_us)
            .finish_non_exhaustive()
    }
}

/// Waits for a job's result, as an executor hands it back (`None`: the job was lost, as
/// when the thread it ran on panicked).
pub type Pending = Box<dyn FnOnce() -> Option<Solved>>;

/// An optimisation under way, over the graph as it stood at its start.
struct Solving {
    /// The loop closures' ties it holds (as `GraphSlam::ties_pending`).
    ties: Vec<(usize, usize, usize)>,
    pending: Pending,
}

/// Graph SLAM over a stream of [`Input`]s.
pub struct GraphSlam {
    /// Configuration.
    pub config: GraphConfig,
    /// Counts.
    pub stats: GraphStats,
    odometry: Vec<Stamped>,
    reference: Vec<Stamped>,
    nodes: Vec<Node>,
    submaps: Vec<Submap>,
    pooled: Vec<(usize, Pooled)>,
    /// Per submap: its last node.
    submap_last_node: Vec<usize>,
    /// Per node: the nodes loop closures tie it to, each with its cost as a drift distance
    /// (m): what the optimised graph still disagrees with the closure by, over the window's
    /// growth.
    ties: Vec<Vec<(usize, f64)>>,
    /// Ties of loop closures not yet optimised: the nodes and the closure's edge.
    ties_pending: Vec<(usize, usize, usize)>,
    local_pooled: Option<(usize, usize, Pooled)>,
    edges: Vec<Edge>,
    loops_pending: usize,
    optimizer: Optimizer,
    /// The estimate at the last scan and that scan's odometry (time, pose).
    last: Option<(Pose, i64, Pose)>,
    start: Option<Pose>,
    origin: Option<Pose>,
    trajectory: Vec<TrajectoryEntry>,
    clock: Option<Clock>,
    executor: Option<Box<dyn FnMut(SolveJob) -> Pending>>,
    solving: Option<Solving>,
}

impl std::fmt::Debug for GraphSlam {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GraphSlam")
            .field("config", &self.config)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl GraphSlam {
    /// Graph SLAM starting at `start` (or at the log's first reference pose, or the origin).
    pub fn new(config: GraphConfig, start: Option<Pose>) -> Self {
        Self {
            config,
            stats: GraphStats::default(),
            odometry: Vec::new(),
            reference: Vec::new(),
            nodes: Vec::new(),
            submaps: Vec::new(),
            pooled: Vec::new(),
            submap_last_node: Vec::new(),
            ties: Vec::new(),
            ties_pending: Vec::new(),
            local_pooled: None,
            edges: Vec::new(),
            loops_pending: 0,
            optimizer: Optimizer::default(),
            last: None,
            start,
            origin: None,
            trajectory: Vec::new(),
            clock: None,
            executor: None,
            solving: None,
        }
    }

    /// Times the back end with `clock` (microseconds, monotonic): the figures go to
    /// [`GraphStats::solve_us`] and change nothing else.
    pub fn with_clock(mut self, clock: impl FnMut() -> u64 + Send + 'static) -> Self {
        self.clock = Some(std::sync::Arc::new(std::sync::Mutex::new(Box::new(clock))));
        self
    }

    /// Hands each optimisation to `executor`, which may run it aside (on a thread, say) and
    /// gives back what waits for its result. Without one, each runs where it starts. Its
    /// result is taken in at the next node either way, so the trajectory is the same.
    pub fn with_executor(mut self, executor: impl FnMut(SolveJob) -> Pending + 'static) -> Self {
        self.executor = Some(Box::new(executor));
        self
    }

    /// Feeds one event (in time order).
    pub fn process(&mut self, event: &Input) {
        match event {
            Input::Odometry(s) => self.odometry.push(*s),
            Input::Reference(s) => self.reference.push(*s),
            Input::Scan(scan) => self.scan(scan),
        }
    }

    fn scan(&mut self, scan: &LaserScan) {
        let t1 = scan.span_us().1;
        let Some((o0, o1)) = span_poses(&self.odometry, scan) else {
            self.stats.skipped += 1;
            return;
        };
        let c = self.config;
        let points: Vec<(f64, f64)> =
            deskewed_endpoints(scan, &o0, &o1, c.min_range_m, c.mapping.surface_depth_m)
                .into_iter()
                .filter(|p| p.0.hypot(p.1) <= c.max_range_m)
                .map(|(x, y)| (f64::from(x), f64::from(y)))
                .collect();
        let skew = o1.between(&o0);
        // The estimate is at the last beam; the trajectory is at the scan's own time.
        let stamp = pose_at(&self.odometry, scan.t_us).map_or(Pose::default(), |o| o1.between(&o));
        self.stats.scans += 1;
        let Some((last_pose, last_t, last_odom)) = self.last else {
            // The first scan: the start pose, from the reference at the first odometry.
            let first = self.odometry[0];
            let start = self
                .start
                .or_else(|| {
                    pose_at(&self.reference, first.t_us).filter(|_| !self.reference.is_empty())
                })
                .unwrap_or_default();
            let origin = *self.origin.get_or_insert(first.pose);
            let pose = start.compose(&origin.between(&o1));
            self.add_node(pose, scan, skew, stamp, &points);
            self.last = Some((pose, t1, o1));
            return;
        };
        let d = last_odom.between(&o1);
        let dt = ((t1 - last_t) as f64 * 1e-6).max(0.1);
        let gap = t1 - last_t > c.max_gap_us;
        let pose = if d.x.hypot(d.y) / dt > c.max_speed_m_s || gap {
            // The odometry jumped (a glitch, or motion logged late after a gap), or the log
            // has a gap (the odometry of the first scan after it may be stale): match from
            // where the odometry says, from its turn alone and from where the robot was, in
            // a wide window (every heading), and keep the best fit.
            self.stats.odometry_glitches += 1;
            let turn = last_pose.compose(&Pose::new(0.0, 0.0, d.theta));
            let mut best = self.track(last_pose.compose(&d), &points, &c.glitch_window);
            for from in [turn, last_pose] {
                let r = self.track(from, &points, &c.glitch_window);
                if r.1 > best.1 {
                    best = r;
                }
            }
            best.0
        } else {
            self.track(last_pose.compose(&d), &points, &c.local_window)
                .0
        };
        self.last = Some((pose, t1, o1));
        let (node_pose, node_t) = {
            let n = self.nodes.last().expect("a node");
            (n.pose, n.t_us)
        };
        let moved = node_pose.between(&pose);
        let (dmin, amin, tmax) = c.node_every;
        if moved.x.hypot(moved.y) >= dmin || moved.theta.abs() >= amin || scan.t_us - node_t >= tmax
        {
            self.add_node(pose, scan, skew, stamp, &points);
        } else {
            self.trajectory.push(TrajectoryEntry {
                t_us: scan.t_us,
                node: self.nodes.len() - 1,
                relative: moved.compose(&stamp),
            });
        }
    }

    /// The scan's pose (and its score) by matching against the older active submap.
    fn track(&mut self, prediction: Pose, points: &[(f64, f64)], window: &Window) -> (Pose, f64) {
        let c = self.config;
        let Some(k) = self.submaps.iter().position(|s| !s.finished) else {
            return (prediction, 0.0);
        };
        if points.len() < 3 {
            return (prediction, 0.0);
        }
        let s = &self.submaps[k];
        let anchor = self.nodes[s.anchor].pose;
        let levels = levels_for(window.xy_m, c.resolution_m);
        if self
            .local_pooled
            .as_ref()
            .is_none_or(|(id, n, p)| *id != k || *n != s.nodes || p.levels() < levels)
        {
            self.local_pooled = Some((k, s.nodes, Pooled::new(&s.field, levels)));
        }
        let Some((_, _, pooled)) = self.local_pooled.as_ref() else {
            return (prediction, 0.0);
        };
        let guess = anchor.between(&prediction);
        let Some(m) = search(&s.field, pooled, points, &guess, window, 0.0) else {
            return (prediction, 0.0);
        };
        let fine = s.refine(points, &m.pose, &guess, c.local_prior);
        (anchor.compose(&fine.pose), fine.score)
    }

    fn add_node(
        &mut self,
        pose: Pose,
        scan: &LaserScan,
        skew: Pose,
        stamp: Pose,
        points: &[(f64, f64)],
    ) {
        // The optimisation started at the last node: its result moves this pose too.
        let pose = match self.settle() {
            Some((before, after)) => after.compose(&before.between(&pose)),
            None => pose,
        };
        let c = self.config;
        let id = self.nodes.len();
        let travelled = self
            .nodes
            .last()
            .map_or(0.0, |n| n.travelled + n.pose.distance(&pose));
        self.nodes.push(Node {
            pose,
            travelled,
            t_us: scan.t_us,
            scan: scan.clone(),
            skew,
        });
        self.ties.push(Vec::new());
        self.stats.nodes = self.nodes.len();
        self.trajectory.push(TrajectoryEntry {
            t_us: scan.t_us,
            node: id,
            relative: stamp,
        });
        // Two active submaps: a new one when the newest has taken its share; the older
        // finishes when it has twice that.
        let newest = self.submaps.iter().rposition(|s| !s.finished);
        if newest.is_none_or(|k| self.submaps[k].nodes >= c.nodes_per_submap) {
            self.submaps.push(Submap::new(id, c.resolution_m));
            self.submap_last_node.push(id);
            self.stats.submaps = self.submaps.len();
        }
        let pts: Vec<(f32, f32)> = points.iter().map(|&(x, y)| (x as f32, y as f32)).collect();
        for k in 0..self.submaps.len() {
            if self.submaps[k].finished {
                continue;
            }
            let anchor = self.submaps[k].anchor;
            let local = self.nodes[anchor].pose.between(&pose);
            self.submaps[k].insert(
                &local,
                &pts,
                (c.sigma_m, c.sigma_wide_m, c.sigma_mid_m),
                c.max_submap_cells,
            );
            self.submap_last_node[k] = id;
            if anchor != id {
                self.edges.push(Edge {
                    from: anchor,
                    to: id,
                    measured: local,
                    information: c.local_information,
                    kernel: None,
                });
            }
            if self.submaps[k].nodes >= 2 * c.nodes_per_submap {
                self.submaps[k].finish();
            }
        }
        if id.is_multiple_of(c.loop_every.max(1)) {
            self.close_loops(id, points);
        }
        if self.loops_pending > 0 && id.is_multiple_of(c.optimise_every.max(1)) {
            self.optimise(c.iterations);
        }
    }

    /// Searches finished submaps near node `id` and adds the matches as edges.
    fn close_loops(&mut self, id: usize, points: &[(f64, f64)]) {
        let c = self.config;
        let pose = self.nodes[id].pose;
        let all = points;
        let points = thin(points, c.loop_point_spacing_m, c.loop_max_range_m);
        let points = &points[..];
        if points.len() < c.loop_min_points {
            return;
        }
        // The nearest finished submaps within the radius, nearest first.
        let mut near: Vec<(f64, usize)> = self
            .submaps
            .iter()
            .enumerate()
            .filter(|(_, s)| s.finished)
            .map(|(k, s)| {
                let a = self.nodes[s.anchor].pose;
                let centre = a.compose(&Pose::new(s.centre.0, s.centre.1, 0.0));
                (centre.distance(&pose), k)
            })
            .filter(|(d, _)| *d <= c.loop_radius_m)
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        near.truncate(c.loop_submaps_per_node.max(1));
        // Beyond this drift distance no offset is too far.
        let widest = (c.loop_window.xy_m * std::f64::consts::SQRT_2 / c.loop_max_offset
            - c.loop_window_min.xy_m)
            / c.loop_window_growth.0;
        let drift = if near.is_empty() {
            Vec::new()
        } else {
            let travelled = |i: usize| self.nodes[i].travelled;
            drift_distances(&travelled, &self.ties, id, widest)
        };
        for (_, k) in near {
            let s = &self.submaps[k];
            let anchor = self.nodes[s.anchor].pose;
            let since = self.nodes[id].travelled - self.nodes[self.submap_last_node[k]].travelled;
            let tied = drift[s.anchor..=self.submap_last_node[k]]
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            let max_offset =
                c.loop_max_offset * (c.loop_window_min.xy_m + c.loop_window_growth.0 * tied);
            let window = Window {
                penalty: c.loop_window.penalty,
                xy_m: (c.loop_window_min.xy_m + c.loop_window_growth.0 * since)
                    .min(c.loop_window.xy_m),
                theta_rad: (c.loop_window_min.theta_rad + c.loop_window_growth.1 * since)
                    .min(c.loop_window.theta_rad),
            };
            let levels = levels_for(window.xy_m, c.resolution_m);
            self.stats.loop_searches += 1;
            // Any cached pooling with at least the levels needed serves (a higher top level
            // only starts the search coarser).
            match self
                .pooled
                .iter()
                .position(|(i, p)| *i == k && p.levels() >= levels)
            {
                Some(at) => {
                    let hit = self.pooled.remove(at);
                    self.pooled.push(hit);
                }
                None => {
                    self.pooled.retain(|(i, _)| *i != k);
                    if self.pooled.len() >= c.pooled_cache.max(1) {
                        self.pooled.remove(0);
                    }
                    self.pooled.push((k, Pooled::new(&s.field, levels)));
                }
            }
            let Some((_, pooled)) = self.pooled.last() else {
                continue;
            };
            let guess = anchor.between(&pose);
            let Some(m) = search(&s.field, pooled, points, &guess, &window, c.loop_min_score)
            else {
                continue;
            };
            // Refined with every point.
            let fine = s.refine(all, &m.pose, &m.pose, (0.0, 0.0));
            // The geometric check: refinement stays near the match and keeps its score.
            if fine.score < c.loop_min_score || fine.pose.distance(&m.pose) > 2.0 * c.resolution_m {
                continue;
            }
            if guess.distance(&fine.pose) > max_offset {
                self.stats.loop_too_far += 1;
                continue;
            }
            self.edges.push(Edge {
                from: s.anchor,
                to: id,
                measured: fine.pose,
                information: c.loop_information,
                kernel: Some(c.kernel),
            });
            self.stats.loop_closures += 1;
            self.loops_pending += 1;
            // The tie goes to the submap's node nearest to where the match puts this one.
            let member = (s.anchor..=self.submap_last_node[k])
                .min_by(|&a, &b| {
                    let da = anchor.between(&self.nodes[a].pose).distance(&fine.pose);
                    let db = anchor.between(&self.nodes[b].pose).distance(&fine.pose);
                    da.total_cmp(&db).then(a.cmp(&b))
                })
                .unwrap_or(s.anchor);
            self.ties_pending.push((member, id, self.edges.len() - 1));
        }
    }

    /// Starts an optimisation of the graph as it stands, through the executor (or here,
    /// without one); [`GraphSlam::settle`] takes its result in.
    fn optimise(&mut self, iterations: usize) {
        self.settle();
        let job = SolveJob {
            optimizer: std::mem::take(&mut self.optimizer),
            poses: self.nodes.iter().map(|n| n.pose).collect(),
            edges: self.edges.clone(),
            iterations,
            clock: self.clock.clone(),
        };
        let pending = match self.executor.as_mut() {
            Some(run) => run(job),
            None => {
                let solved = job.run();
                Box::new(move || Some(solved))
            }
        };
        let ties = std::mem::take(&mut self.ties_pending);
        self.loops_pending = 0;
        self.solving = Some(Solving { ties, pending });
    }

    /// Takes in the optimisation under way, waiting for it: the nodes it held move to their
    /// optimised poses, later ones and the estimate with the last of them. Gives that last
    /// node's pose before and after.
    fn settle(&mut self) -> Option<(Pose, Pose)> {
        let Solving { ties, pending } = self.solving.take()?;
        let Some(solved) = pending() else {
            // The job was lost: the graph stays as it was, its closures wait for the next.
            self.loops_pending += ties.len();
            self.ties_pending.extend(ties);
            return None;
        };
        self.optimizer = solved.optimizer;
        let held = solved.poses.len();
        let &after = solved.poses.last()?;
        let before = self.nodes[held - 1].pose;
        for (n, p) in self.nodes.iter_mut().zip(&solved.poses) {
            n.pose = *p;
        }
        for n in &mut self.nodes[held..] {
            n.pose = after.compose(&before.between(&n.pose));
        }
        if let Some(last) = self.last.as_mut() {
            last.0 = after.compose(&before.between(&last.0));
        }
        let growth = self.config.loop_window_growth;
        for (a, b, e) in ties {
            // The closure as the graph now holds it: what it still disagrees by is drift the
            // next search must allow for.
            let edge = &self.edges[e];
            let held = self.nodes[edge.from]
                .pose
                .between(&self.nodes[edge.to].pose);
            let off = held.between(&edge.measured);
            let cost = (off.x.hypot(off.y) / growth.0).max(off.theta.abs() / growth.1);
            self.ties[a].push((b, cost));
            self.ties[b].push((a, cost));
        }
        self.stats.optimisations += 1;
        self.stats.solve_us.extend(solved.solve_us);
        Some((before, after))
    }

    /// Ends the run: takes in the optimisation under way, then a last one if loop closures
    /// came since.
    pub fn finish(&mut self) {
        self.settle();
        if self.loops_pending > 0 {
            self.optimise(self.config.iterations * 3);
            self.settle();
        }
    }

    /// One pose per processed scan, at the scan's time, from the graph as it stands.
    pub fn trajectory(&self) -> Vec<Stamped> {
        self.trajectory
            .iter()
            .map(|e| Stamped {
                t_us: e.t_us,
                pose: self.nodes[e.node].pose.compose(&e.relative),
            })
            .collect()
    }

    /// Whether an optimisation is under way (its result comes in at the next node).
    pub fn solving(&self) -> bool {
        self.solving.is_some()
    }

    /// The estimate at the last scan.
    pub fn estimate(&self) -> Option<Pose> {
        self.last.map(|l| l.0)
    }

    /// The nodes' poses.
    pub fn node_poses(&self) -> Vec<Stamped> {
        self.nodes
            .iter()
            .map(|n| Stamped {
                t_us: n.t_us,
                pose: n.pose,
            })
            .collect()
    }

    /// The loop-closure edges (from, to), for pictures.
    pub fn loop_edges(&self) -> Vec<(Pose, Pose)> {
        self.edges
            .iter()
            .filter(|e| e.kernel.is_some())
            .map(|e| (self.nodes[e.from].pose, self.nodes[e.to].pose))
            .collect()
    }

    /// The occupancy grid from every node's scan at its optimised pose.
    pub fn map(&self) -> Option<OccupancyGrid> {
        let first = self.nodes.first()?;
        let mut m = Mapper::new(self.config.mapping, (first.pose.x, first.pose.y));
        for n in &self.nodes {
            m.update(&n.scan, &n.pose.compose(&n.skew), &n.pose);
        }
        Some(m.grid)
    }
}

/// Per node, how far the drift between it and node `from` has had to grow, m (up to `limit`;
/// beyond it, infinite): the shortest way through the graph (Dijkstra's algorithm), where a
/// step along the trajectory costs the distance travelled (`travelled(i)` from the first
/// node) and a loop closure, in `ties` of both its nodes, costs what it carries. Without loop
/// closures it is the distance travelled between the two nodes; after a closure to a place,
/// the distance travelled since the closure, plus the closure's own cost.
pub fn drift_distances(
    travelled: &dyn Fn(usize) -> f64,
    ties: &[Vec<(usize, f64)>],
    from: usize,
    limit: f64,
) -> Vec<f64> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let n = ties.len();
    let mut dist = vec![f64::INFINITY; n];
    if from >= n {
        return dist;
    }
    let mut heap = BinaryHeap::new();
    // The distances are finite and non-negative, so their bits order as they do.
    dist[from] = 0.0;
    heap.push(Reverse((0.0f64.to_bits(), from)));
    while let Some(Reverse((bits, i))) = heap.pop() {
        let d = f64::from_bits(bits);
        if d > dist[i] {
            continue;
        }
        let along = [i.checked_sub(1), (i + 1 < n).then_some(i + 1)];
        let steps = along
            .into_iter()
            .flatten()
            .map(|j| (j, (travelled(i) - travelled(j)).abs()));
        for (j, w) in steps.chain(ties[i].iter().copied()) {
            let nd = d + w.max(0.0);
            if nd < dist[j] && nd <= limit {
                dist[j] = nd;
                heap.push(Reverse((nd.to_bits(), j)));
            }
        }
    }
    dist
}

/// Points at least `spacing` apart in firing order and within `max_range` of the robot.
fn thin(points: &[(f64, f64)], spacing: f64, max_range: f64) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(points.len());
    for &p in points {
        if p.0.hypot(p.1) > max_range {
            continue;
        }
        if out
            .last()
            .is_none_or(|q| (p.0 - q.0).hypot(p.1 - q.1) >= spacing)
        {
            out.push(p);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ten nodes 1 m apart along the trajectory.
    fn along(i: usize) -> f64 {
        i as f64
    }

    #[test]
    fn without_loop_closures_the_drift_distance_is_the_distance_travelled() {
        let ties = vec![Vec::new(); 10];
        let d = drift_distances(&along, &ties, 9, 100.0);
        for (i, v) in d.iter().enumerate() {
            assert_eq!(*v, (9 - i) as f64, "node {i}");
        }
        // Beyond the limit: infinite.
        let d = drift_distances(&along, &ties, 9, 4.5);
        assert_eq!(d[5], 4.0);
        assert!(d[4].is_infinite() && d[0].is_infinite());
    }

    #[test]
    fn a_loop_closure_shortens_the_way_back_by_what_it_cost() {
        // Node 8 was closed to node 1 with a cost of 0.5 m.
        let mut ties = vec![Vec::new(); 10];
        ties[8].push((1, 0.5));
        ties[1].push((8, 0.5));
        let d = drift_distances(&along, &ties, 9, 100.0);
        // From node 9: 1 m to node 8, 0.5 m across the closure, then along the old way.
        assert_eq!(d[1], 1.5);
        assert_eq!(d[0], 2.5);
        assert_eq!(d[2], 2.5);
        // A node between is reached the cheaper way: along the trajectory (4 m), not across
        // the closure (1.5 + 4 m).
        assert_eq!(d[5], 4.0);
        assert_eq!(d[4], 4.5);
        // From a node out of range: nothing reached.
        assert!(drift_distances(&along, &ties, 10, 100.0)
            .iter()
            .all(|v| v.is_infinite()));
    }
}
