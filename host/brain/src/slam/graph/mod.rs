//! Graph SLAM (Hess et al. 2016, "Real-time loop closure in 2D lidar SLAM", in outline):
//!
//! - **local SLAM** ([`local`]): each scan is matched against the older of two active submaps by
//!   correlative scan matching (branch and bound over max-pooled likelihood fields, then
//!   Gauss-Newton below a cell), starting from the odometry's prediction; scans that moved
//!   far enough become nodes and go into both active submaps;
//! - **loop closure** ([`pose_graph`]): nodes are searched against finished submaps within a radius by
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

pub mod cholesky;
pub mod config;
pub mod field;
pub mod local;
pub mod matcher;
pub mod optimizer;
pub mod pooled;
pub mod pose_graph;
pub mod submap;

pub use config::{GraphConfig, LocalConfig, LoopClosureConfig, OptimizerConfig};
pub use pose_graph::{drift_distances, Pending, SolveJob, Solved};

use botlab_map::OccupancyGrid;

use super::mapping::Mapper;
use super::scan::LaserScan;
use super::Input;
use crate::geometry::{Pose, Stamped};
use optimizer::{Edge, Optimizer};
use pooled::Pooled;
use pose_graph::{Clock, Solving};
use submap::Submap;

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
    /// Blind stretches: gaps in the scans over which the robot moved (see
    /// [`LocalConfig::blind_m`]).
    pub blind_stretches: usize,
    /// Global searches (a node against one whole submap).
    pub global_searches: usize,
    /// Global matches that another agreed with, accepted as loop closures.
    pub global_closures: usize,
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

/// The front end's state ([`local`]): what it matches from and into.
struct LocalTrajectoryBuilder {
    odometry: Vec<Stamped>,
    reference: Vec<Stamped>,
    /// The estimate at the last scan and that scan's odometry (time, pose).
    last: Option<(Pose, i64, Pose)>,
    start: Option<Pose>,
    origin: Option<Pose>,
    /// The older active submap's pooled field: (submap, its nodes then, the pyramid).
    local_pooled: Option<(usize, usize, Pooled)>,
    /// A blind stretch just ended: the next node starts new submaps.
    blind: bool,
}

/// The back end's state ([`pose_graph`]): the nodes and submaps, the edges between them,
/// the loop closures' ties, and the optimisation under way.
struct PoseGraph {
    nodes: Vec<Node>,
    submaps: Vec<Submap>,
    /// Finished submaps' pooled fields, for the loop-closure search.
    pooled: Vec<(usize, Pooled)>,
    /// Per submap: its last node.
    submap_last_node: Vec<usize>,
    /// Per node: the nodes loop closures tie it to, each with its cost as a drift distance
    /// (m): what the optimised graph still disagrees with the closure by, over the window's
    /// growth.
    ties: Vec<Vec<(usize, f64)>>,
    /// Ties of loop closures not yet optimised: the nodes and the closure's edge.
    ties_pending: Vec<(usize, usize, usize)>,
    edges: Vec<Edge>,
    loops_pending: usize,
    optimizer: Optimizer,
    clock: Option<Clock>,
    executor: Option<Box<dyn FnMut(SolveJob) -> Pending>>,
    solving: Option<Solving>,
    /// Nodes since the last loop closure whose local search found nothing.
    local_failures: usize,
    /// The finished submap the next global search takes (in turn).
    global_next: usize,
    /// Global matches waiting for another to agree: (node, submap, the node's pose in the
    /// submap's anchor frame).
    candidates: Vec<(usize, usize, Pose)>,
}

/// Graph SLAM over a stream of [`Input`]s: the local trajectory builder's state and the
/// pose graph's, apart.
pub struct GraphSlam {
    /// Configuration.
    pub config: GraphConfig,
    /// Counts.
    pub stats: GraphStats,
    local: LocalTrajectoryBuilder,
    graph: PoseGraph,
    trajectory: Vec<TrajectoryEntry>,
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
            local: LocalTrajectoryBuilder {
                odometry: Vec::new(),
                reference: Vec::new(),
                last: None,
                start,
                origin: None,
                local_pooled: None,
                blind: false,
            },
            graph: PoseGraph {
                nodes: Vec::new(),
                submaps: Vec::new(),
                pooled: Vec::new(),
                submap_last_node: Vec::new(),
                ties: Vec::new(),
                ties_pending: Vec::new(),
                edges: Vec::new(),
                loops_pending: 0,
                optimizer: Optimizer::default(),
                clock: None,
                executor: None,
                solving: None,
                local_failures: 0,
                global_next: 0,
                candidates: Vec::new(),
            },
            trajectory: Vec::new(),
        }
    }

    /// Times the back end with `clock` (microseconds, monotonic): the figures go to
    /// [`GraphStats::solve_us`] and change nothing else.
    pub fn with_clock(mut self, clock: impl FnMut() -> u64 + Send + 'static) -> Self {
        self.graph.clock = Some(std::sync::Arc::new(std::sync::Mutex::new(Box::new(clock))));
        self
    }

    /// Hands each optimisation to `executor`, which may run it aside (on a thread, say) and
    /// gives back what waits for its result. Without one, each runs where it starts. Its
    /// result is taken in at the next node either way, so the trajectory is the same.
    pub fn with_executor(mut self, executor: impl FnMut(SolveJob) -> Pending + 'static) -> Self {
        self.graph.executor = Some(Box::new(executor));
        self
    }

    /// Feeds one event (in time order).
    pub fn process(&mut self, event: &Input) {
        match event {
            Input::Odometry(s) => self.local.odometry.push(*s),
            Input::Reference(s) => self.local.reference.push(*s),
            Input::Scan(scan) => self.scan(scan),
        }
    }

    /// Ends the run: takes in the optimisation under way, then a last one if loop closures
    /// came since.
    pub fn finish(&mut self) {
        self.settle();
        if self.graph.loops_pending > 0 {
            self.optimise(self.config.optimizer.iterations * 3);
            self.settle();
        }
    }

    /// One pose per processed scan, at the scan's time, from the graph as it stands.
    pub fn trajectory(&self) -> Vec<Stamped> {
        self.trajectory
            .iter()
            .map(|e| Stamped {
                t_us: e.t_us,
                pose: self.graph.nodes[e.node].pose.compose(&e.relative),
            })
            .collect()
    }

    /// Whether an optimisation is under way (its result comes in at the next node).
    pub fn solving(&self) -> bool {
        self.graph.solving.is_some()
    }

    /// The estimate at the last scan.
    pub fn estimate(&self) -> Option<Pose> {
        self.local.last.map(|l| l.0)
    }

    /// The nodes' poses.
    pub fn node_poses(&self) -> Vec<Stamped> {
        self.graph
            .nodes
            .iter()
            .map(|n| Stamped {
                t_us: n.t_us,
                pose: n.pose,
            })
            .collect()
    }

    /// The loop-closure edges (from, to), for pictures.
    pub fn loop_edges(&self) -> Vec<(Pose, Pose)> {
        self.graph
            .edges
            .iter()
            .filter(|e| e.kernel.is_some())
            .map(|e| (self.graph.nodes[e.from].pose, self.graph.nodes[e.to].pose))
            .collect()
    }

    /// The occupancy grid from every node's scan at its optimised pose.
    pub fn map(&self) -> Option<OccupancyGrid> {
        let first = self.graph.nodes.first()?;
        let mut m = Mapper::new(self.config.mapping, (first.pose.x, first.pose.y));
        for n in &self.graph.nodes {
            m.update(&n.scan, &n.pose.compose(&n.skew), &n.pose);
        }
        Some(m.grid)
    }
}
