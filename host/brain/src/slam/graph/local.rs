//! The local trajectory builder: each scan matched into the older of the two active
//! submaps from the odometry's prediction, and a node (into both submaps, with its edges to
//! them) when the robot moved far enough.

use super::matcher::{levels_for, search, Window};
use super::optimizer::Edge;
use super::pooled::Pooled;
use super::submap::Submap;
use super::{GraphSlam, Node, TrajectoryEntry};
use crate::geometry::{pose_at, Pose};
use crate::slam::scan::{deskewed_endpoints, span_poses, LaserScan};

impl GraphSlam {
    pub(super) fn scan(&mut self, scan: &LaserScan) {
        let t1 = scan.span_us().1;
        let Some((o0, o1)) = span_poses(&self.local.odometry, scan) else {
            self.stats.skipped += 1;
            return;
        };
        let c = self.config;
        let points: Vec<(f64, f64)> = deskewed_endpoints(
            scan,
            &o0,
            &o1,
            c.local.min_range_m,
            c.mapping.surface_depth_m,
        )
        .into_iter()
        .filter(|p| p.0.hypot(p.1) <= c.local.max_range_m)
        .map(|(x, y)| (f64::from(x), f64::from(y)))
        .collect();
        let skew = o1.between(&o0);
        // The estimate is at the last beam; the trajectory is at the scan's own time.
        let stamp =
            pose_at(&self.local.odometry, scan.t_us).map_or(Pose::default(), |o| o1.between(&o));
        self.stats.scans += 1;
        let Some((last_pose, last_t, last_odom)) = self.local.last else {
            // The first scan: the start pose, from the reference at the first odometry.
            let first = self.local.odometry[0];
            let start = self
                .local
                .start
                .or_else(|| {
                    pose_at(&self.local.reference, first.t_us)
                        .filter(|_| !self.local.reference.is_empty())
                })
                .unwrap_or_default();
            let origin = *self.local.origin.get_or_insert(first.pose);
            let pose = start.compose(&origin.between(&o1));
            self.add_node(pose, scan, skew, stamp, &points);
            self.local.last = Some((pose, t1, o1));
            return;
        };
        let d = last_odom.between(&o1);
        let dt = ((t1 - last_t) as f64 * 1e-6).max(0.1);
        let gap = t1 - last_t > c.local.max_gap_us;
        let pose = if gap
            && d.x.hypot(d.y) > c.local.blind_m
            && d.x.hypot(d.y) / dt <= c.local.max_speed_m_s
        {
            // A blind stretch: the robot drove on without scans. Where the odometry says,
            // the start of new submaps.
            self.stats.blind_stretches += 1;
            self.local.blind = true;
            last_pose.compose(&d)
        } else if d.x.hypot(d.y) / dt > c.local.max_speed_m_s || gap {
            // The odometry jumped (a glitch, or motion logged late after a gap), or the log
            // has a gap (the odometry of the first scan after it may be stale): match from
            // where the odometry says, from its turn alone and from where the robot was, in
            // a wide window (every heading), and keep the best fit.
            self.stats.odometry_glitches += 1;
            let turn = last_pose.compose(&Pose::new(0.0, 0.0, d.theta));
            let mut best = self.track(last_pose.compose(&d), &points, &c.local.glitch_window);
            for from in [turn, last_pose] {
                let r = self.track(from, &points, &c.local.glitch_window);
                if r.1 > best.1 {
                    best = r;
                }
            }
            best.0
        } else {
            self.track(last_pose.compose(&d), &points, &c.local.window)
                .0
        };
        self.local.last = Some((pose, t1, o1));
        let (node_pose, node_t) = {
            let n = self.graph.nodes.last().expect("a node");
            (n.pose, n.t_us)
        };
        let moved = node_pose.between(&pose);
        let (dmin, amin, tmax) = c.local.node_every;
        if moved.x.hypot(moved.y) >= dmin
            || moved.theta.abs() >= amin
            || scan.t_us - node_t >= tmax
            || self.local.blind
        {
            self.add_node(pose, scan, skew, stamp, &points);
        } else {
            self.trajectory.push(TrajectoryEntry {
                t_us: scan.t_us,
                node: self.graph.nodes.len() - 1,
                relative: moved.compose(&stamp),
            });
        }
    }

    /// The scan's pose (and its score) by matching against the older active submap.
    fn track(&mut self, prediction: Pose, points: &[(f64, f64)], window: &Window) -> (Pose, f64) {
        let c = self.config;
        let Some(k) = self.graph.submaps.iter().position(|s| !s.finished) else {
            return (prediction, 0.0);
        };
        if points.len() < 3 {
            return (prediction, 0.0);
        }
        let s = &self.graph.submaps[k];
        let anchor = self.graph.nodes[s.anchor].pose;
        let levels = levels_for(window.xy_m, c.local.resolution_m);
        if self
            .local
            .local_pooled
            .as_ref()
            .is_none_or(|(id, n, p)| *id != k || *n != s.nodes || p.levels() < levels)
        {
            self.local.local_pooled = Some((k, s.nodes, Pooled::new(&s.field, levels)));
        }
        let Some((_, _, pooled)) = self.local.local_pooled.as_ref() else {
            return (prediction, 0.0);
        };
        let guess = anchor.between(&prediction);
        let Some(m) = search(&s.field, pooled, points, &guess, window, 0.0) else {
            return (prediction, 0.0);
        };
        let fine = s.refine(points, &m.pose, &guess, c.local.prior);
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
        let id = self.graph.nodes.len();
        let blind = std::mem::take(&mut self.local.blind);
        let stretch = if blind { c.loops.blind_drift } else { 1.0 };
        let travelled = self
            .graph
            .nodes
            .last()
            .map_or(0.0, |n| n.travelled + stretch * n.pose.distance(&pose));
        if blind {
            // Nothing the robot saw before joins what it sees now but a weak edge, as
            // uncertain as the drift distance the stretch counts for; new submaps.
            for s in self.graph.submaps.iter_mut().filter(|s| !s.finished) {
                s.finish();
            }
            if let Some(prev) = self.graph.nodes.last() {
                let measured = prev.pose.between(&pose);
                let (sxy, sth) = c.loops.uncertainty(travelled - prev.travelled);
                let sth = sth.min(std::f64::consts::PI);
                self.graph.edges.push(Edge {
                    from: id - 1,
                    to: id,
                    measured,
                    information: [1.0 / (sxy * sxy), 1.0 / (sxy * sxy), 1.0 / (sth * sth)],
                    kernel: None,
                });
            }
        }
        self.graph.nodes.push(Node {
            pose,
            travelled,
            t_us: scan.t_us,
            scan: scan.clone(),
            skew,
        });
        self.graph.ties.push(Vec::new());
        self.stats.nodes = self.graph.nodes.len();
        self.trajectory.push(TrajectoryEntry {
            t_us: scan.t_us,
            node: id,
            relative: stamp,
        });
        // Two active submaps: a new one when the newest has taken its share; the older
        // finishes when it has twice that.
        let newest = self.graph.submaps.iter().rposition(|s| !s.finished);
        if newest.is_none_or(|k| self.graph.submaps[k].nodes >= c.local.nodes_per_submap) {
            self.graph
                .submaps
                .push(Submap::new(id, c.local.resolution_m));
            self.graph.submap_last_node.push(id);
            self.stats.submaps = self.graph.submaps.len();
        }
        let pts: Vec<(f32, f32)> = points.iter().map(|&(x, y)| (x as f32, y as f32)).collect();
        for k in 0..self.graph.submaps.len() {
            if self.graph.submaps[k].finished {
                continue;
            }
            let anchor = self.graph.submaps[k].anchor;
            let local = self.graph.nodes[anchor].pose.between(&pose);
            self.graph.submaps[k].insert(
                &local,
                &pts,
                (c.local.sigma_m, c.local.sigma_wide_m, c.local.sigma_mid_m),
                c.local.max_submap_cells,
            );
            self.graph.submap_last_node[k] = id;
            if anchor != id {
                self.graph.edges.push(Edge {
                    from: anchor,
                    to: id,
                    measured: local,
                    information: c.local.information,
                    kernel: None,
                });
            }
            if self.graph.submaps[k].nodes >= 2 * c.local.nodes_per_submap {
                self.graph.submaps[k].finish();
            }
        }
        if id.is_multiple_of(c.loops.every.max(1)) {
            self.close_loops(id, points);
        }
        if self.graph.loops_pending > 0 && id.is_multiple_of(c.optimizer.every.max(1)) {
            self.optimise(c.optimizer.iterations);
        }
    }
}
