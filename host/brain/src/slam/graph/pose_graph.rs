//! The pose graph: loop closure (nodes searched against finished submaps nearby), the
//! optimisation handed out as a [`SolveJob`] and taken in at the next node, and the drift
//! distances that bound how far a closure may move the estimate.

use super::matcher::{levels_for, search, Window};
use super::optimizer::{Edge, Optimizer};
use super::pooled::Pooled;
use super::GraphSlam;
use crate::geometry::Pose;

/// The clock the back end is timed by, shared with wherever its jobs run.
pub(super) type Clock = std::sync::Arc<std::sync::Mutex<Box<dyn FnMut() -> u64 + Send>>>;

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
pub(super) struct Solving {
    /// The loop closures' ties it holds (as `GraphSlam::ties_pending`).
    ties: Vec<(usize, usize, usize)>,
    pending: Pending,
}

impl GraphSlam {
    /// Searches finished submaps near node `id` and adds the matches as edges; then, when
    /// none has come for long, one whole submap ([`GraphSlam::global_search`]).
    pub(super) fn close_loops(&mut self, id: usize, points: &[(f64, f64)]) {
        let c = self.config;
        let pose = self.graph.nodes[id].pose;
        let all = points;
        let points = thin(points, c.loops.point_spacing_m, c.loops.max_range_m);
        let points = &points[..];
        if points.len() < c.loops.min_points {
            return;
        }
        // The nearest finished submaps within the radius, nearest first.
        let mut near: Vec<(f64, usize)> = self
            .graph
            .submaps
            .iter()
            .enumerate()
            .filter(|(_, s)| s.finished)
            .map(|(k, s)| {
                let a = self.graph.nodes[s.anchor].pose;
                let centre = a.compose(&Pose::new(s.centre.0, s.centre.1, 0.0));
                (centre.distance(&pose), k)
            })
            .filter(|(d, _)| *d <= c.loops.radius_m)
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        near.truncate(c.loops.submaps_per_node.max(1));
        let drift = if near.is_empty() {
            Vec::new()
        } else {
            self.drift_from(id)
        };
        let closures = self.stats.loop_closures;
        for (_, k) in near {
            let s = &self.graph.submaps[k];
            let anchor = self.graph.nodes[s.anchor].pose;
            let since = self.graph.nodes[id].travelled
                - self.graph.nodes[self.graph.submap_last_node[k]].travelled;
            let max_offset = c.loops.max_offset * c.loops.uncertainty(self.tied(&drift, k)).0;
            // The window widens with the drift distance since the robot left the submap.
            let (xy_m, theta_rad) = c.loops.uncertainty(since);
            let window = Window {
                penalty: c.loops.window.penalty,
                xy_m: xy_m.min(c.loops.window.xy_m),
                theta_rad: theta_rad.min(c.loops.window.theta_rad),
            };
            let levels = levels_for(window.xy_m, c.local.resolution_m);
            self.stats.loop_searches += 1;
            let guess = anchor.between(&pose);
            let Some(m) = self.search_in(k, levels, points, &guess, &window, c.loops.min_score)
            else {
                continue;
            };
            let s = &self.graph.submaps[k];
            // Refined with every point.
            let fine = s.refine(all, &m.pose, &m.pose, (0.0, 0.0));
            // The geometric check: refinement stays near the match and keeps its score.
            if fine.score < c.loops.min_score
                || fine.pose.distance(&m.pose) > 2.0 * c.local.resolution_m
            {
                continue;
            }
            if guess.distance(&fine.pose) > max_offset {
                self.stats.loop_too_far += 1;
                continue;
            }
            self.add_closure(id, k, fine.pose);
        }
        // Nothing found, whether or not a submap was within reach: where the drift has
        // carried the estimate away from the map, nothing is.
        if self.stats.loop_closures > closures {
            self.graph.local_failures = 0;
        } else {
            self.graph.local_failures += 1;
        }
        if self.global_due(id) {
            let drift = if drift.is_empty() {
                self.drift_from(id)
            } else {
                drift
            };
            self.global_search(id, points, all, &drift);
        }
    }

    /// The drift distances from node `id` ([`drift_distances`]), up to where no offset is
    /// too far any more.
    fn drift_from(&self, id: usize) -> Vec<f64> {
        let c = self.config.loops;
        let widest = (c.window.xy_m * std::f64::consts::SQRT_2 / c.max_offset - c.window_min.xy_m)
            / c.window_growth.0;
        let travelled = |i: usize| self.graph.nodes[i].travelled;
        drift_distances(&travelled, &self.graph.ties, id, widest)
    }

    /// The least drift distance from the node `drift` was computed for to any node of
    /// submap `k`, m: how far the robot's way back to the submap's place has let drift grow.
    fn tied(&self, drift: &[f64], k: usize) -> f64 {
        drift[self.graph.submaps[k].anchor..=self.graph.submap_last_node[k]]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether node `id` takes a global search: the local search has failed for
    /// [`LoopClosureConfig::global_after`](super::LoopClosureConfig) nodes running, and it
    /// is an `global_every`-th node.
    fn global_due(&self, id: usize) -> bool {
        let c = self.config.loops;
        self.graph.local_failures >= c.global_after && id.is_multiple_of(c.global_every.max(1))
    }

    /// A search of submap `k` (its pooled field cached, with at least `levels`).
    fn search_in(
        &mut self,
        k: usize,
        levels: usize,
        points: &[(f64, f64)],
        guess: &Pose,
        window: &Window,
        min_score: f64,
    ) -> Option<super::matcher::Match> {
        let cache = self.config.loops.pooled_cache.max(1);
        let s = &self.graph.submaps[k];
        // Any cached pooling with at least the levels needed serves (a higher top level
        // only starts the search coarser).
        match self
            .graph
            .pooled
            .iter()
            .position(|(i, p)| *i == k && p.levels() >= levels)
        {
            Some(at) => {
                let hit = self.graph.pooled.remove(at);
                self.graph.pooled.push(hit);
            }
            None => {
                self.graph.pooled.retain(|(i, _)| *i != k);
                if self.graph.pooled.len() >= cache {
                    self.graph.pooled.remove(0);
                }
                self.graph.pooled.push((k, Pooled::new(&s.field, levels)));
            }
        }
        let (_, pooled) = self.graph.pooled.last()?;
        search(&s.field, pooled, points, guess, window, min_score)
    }

    /// Global search ([`GraphSlam::global_due`]): node `id` against one whole finished
    /// submap (each in turn), every heading. A match is a
    /// candidate until a later one agrees with it (both place their nodes as the trajectory
    /// between them does); then both are loop closures.
    fn global_search(
        &mut self,
        id: usize,
        points: &[(f64, f64)],
        all: &[(f64, f64)],
        drift: &[f64],
    ) {
        let c = self.config.loops;
        // Not the submaps of the robot's last stretch: the local search has those.
        let pool: Vec<usize> = (0..self.graph.submaps.len())
            .filter(|&k| {
                self.graph.submaps[k].finished
                    && self.graph.submap_last_node[k] + c.global_after < id
            })
            .collect();
        if pool.is_empty() {
            return;
        }
        let k = pool[self.graph.global_next % pool.len()];
        self.graph.global_next += 1;
        let s = &self.graph.submaps[k];
        let f = &s.field;
        let (w, h) = (
            f.size.0 as f64 * f.resolution,
            f.size.1 as f64 * f.resolution,
        );
        let anchor = self.graph.nodes[s.anchor].pose;
        let pose = self.graph.nodes[id].pose;
        let guess = Pose::new(
            f.origin.0 + w / 2.0,
            f.origin.1 + h / 2.0,
            anchor.between(&pose).theta,
        );
        let window = Window {
            xy_m: w.max(h) / 2.0,
            theta_rad: std::f64::consts::PI,
            penalty: (0.0, 0.0),
        };
        let res = self.config.local.resolution_m;
        self.stats.global_searches += 1;
        let levels = levels_for(window.xy_m, res);
        let Some(m) = self.search_in(k, levels, points, &guess, &window, c.global_min_score) else {
            return;
        };
        let fine = self.graph.submaps[k].refine(all, &m.pose, &m.pose, (0.0, 0.0));
        if fine.score < c.global_min_score || fine.pose.distance(&m.pose) > 2.0 * res {
            return;
        }
        // No further from the estimate than the drift since the submap's place allows (as
        // for the local search): without it, a corridor like another is a closure.
        let max_offset = c.max_offset * c.uncertainty(self.tied(drift, k)).0;
        if anchor.between(&pose).distance(&fine.pose) > max_offset {
            self.stats.loop_too_far += 1;
            return;
        }
        self.graph
            .candidates
            .retain(|&(n, _, _)| n + c.global_keep >= id);
        let nodes = &self.graph.nodes;
        let submaps = &self.graph.submaps;
        // The candidates that agree with this one: each pair of matches places its two
        // nodes as the trajectory between them does.
        let agree = |a: (usize, usize, Pose), b: (usize, usize, Pose)| {
            let pa = nodes[submaps[a.1].anchor].pose.compose(&a.2);
            let pb = nodes[submaps[b.1].anchor].pose.compose(&b.2);
            let implied = pa.between(&pb);
            let held = nodes[a.0].pose.between(&nodes[b.0].pose);
            let along = (nodes[b.0].travelled - nodes[a.0].travelled).abs();
            implied.distance(&held) <= c.global_agree.0 + c.global_agree.1 * along
                && crate::geometry::wrap(implied.theta - held.theta).abs() <= c.global_agree.2
        };
        let this = (id, k, fine.pose);
        let agreeing: Vec<(usize, usize, Pose)> = self
            .graph
            .candidates
            .iter()
            .copied()
            .filter(|&a| agree(a, this))
            .collect();
        // Enough of them, spread along the way (overlapping scans of one corridor agree
        // with each other wherever they are matched): the closure is taken.
        let span = agreeing
            .first()
            .map_or(0.0, |a| nodes[id].pose.distance(&nodes[a.0].pose));
        if agreeing.len() + 1 >= c.global_confirm && span >= c.global_span_m {
            for (n, k2, p2) in agreeing {
                self.add_closure(n, k2, p2);
                self.stats.global_closures += 1;
            }
            self.add_closure(id, k, fine.pose);
            self.stats.global_closures += 1;
            self.graph.candidates.clear();
        } else {
            self.graph.candidates.push(this);
        }
    }

    /// Node `id` seen from submap `k`'s anchor at `measured`: a loop closure edge, and its
    /// tie for the drift distances.
    fn add_closure(&mut self, id: usize, k: usize, measured: Pose) {
        let c = self.config;
        let s = &self.graph.submaps[k];
        let anchor = self.graph.nodes[s.anchor].pose;
        self.graph.edges.push(Edge {
            from: s.anchor,
            to: id,
            measured,
            information: c.loops.information,
            kernel: Some(c.optimizer.kernel),
        });
        self.stats.loop_closures += 1;
        self.graph.loops_pending += 1;
        // The tie goes to the submap's node nearest to where the match puts this one.
        let member = (s.anchor..=self.graph.submap_last_node[k])
            .min_by(|&a, &b| {
                let da = anchor
                    .between(&self.graph.nodes[a].pose)
                    .distance(&measured);
                let db = anchor
                    .between(&self.graph.nodes[b].pose)
                    .distance(&measured);
                da.total_cmp(&db).then(a.cmp(&b))
            })
            .unwrap_or(s.anchor);
        self.graph
            .ties_pending
            .push((member, id, self.graph.edges.len() - 1));
    }

    /// Starts an optimisation of the graph as it stands, through the executor (or here,
    /// without one); [`GraphSlam::settle`] takes its result in.
    pub(super) fn optimise(&mut self, iterations: usize) {
        self.settle();
        let job = SolveJob {
            optimizer: std::mem::take(&mut self.graph.optimizer),
            poses: self.graph.nodes.iter().map(|n| n.pose).collect(),
            edges: self.graph.edges.clone(),
            iterations,
            clock: self.graph.clock.clone(),
        };
        let pending = match self.graph.executor.as_mut() {
            Some(run) => run(job),
            None => {
                let solved = job.run();
                Box::new(move || Some(solved))
            }
        };
        let ties = std::mem::take(&mut self.graph.ties_pending);
        self.graph.loops_pending = 0;
        self.graph.solving = Some(Solving { ties, pending });
    }

    /// Takes in the optimisation under way, waiting for it: the nodes it held move to their
    /// optimised poses, later ones and the estimate with the last of them. Gives that last
    /// node's pose before and after.
    pub(super) fn settle(&mut self) -> Option<(Pose, Pose)> {
        let Solving { ties, pending } = self.graph.solving.take()?;
        let Some(solved) = pending() else {
            // The job was lost: the graph stays as it was, its closures wait for the next.
            self.graph.loops_pending += ties.len();
            self.graph.ties_pending.extend(ties);
            return None;
        };
        self.graph.optimizer = solved.optimizer;
        let held = solved.poses.len();
        let &after = solved.poses.last()?;
        let before = self.graph.nodes[held - 1].pose;
        for (n, p) in self.graph.nodes.iter_mut().zip(&solved.poses) {
            n.pose = *p;
        }
        for n in &mut self.graph.nodes[held..] {
            n.pose = after.compose(&before.between(&n.pose));
        }
        if let Some(last) = self.local.last.as_mut() {
            last.0 = after.compose(&before.between(&last.0));
        }
        let growth = self.config.loops.window_growth;
        for (a, b, e) in ties {
            // The closure as the graph now holds it: what it still disagrees by is drift the
            // next search must allow for.
            let edge = &self.graph.edges[e];
            let held = self.graph.nodes[edge.from]
                .pose
                .between(&self.graph.nodes[edge.to].pose);
            let off = held.between(&edge.measured);
            let cost = (off.x.hypot(off.y) / growth.0).max(off.theta.abs() / growth.1);
            self.graph.ties[a].push((b, cost));
            self.graph.ties[b].push((a, cost));
        }
        self.stats.optimisations += 1;
        self.stats.solve_us.extend(solved.solve_us);
        Some((before, after))
    }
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
