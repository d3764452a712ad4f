//! Sparse pose adjustment on SE(2) (Konolige et al. 2010): Levenberg-Marquardt over the
//! poses of a graph, each step solved by a sparse Cholesky factorisation in 3x3 blocks
//! ([`cholesky`](super::cholesky): a minimum-degree ordering, the symbolic factorisation kept
//! while the graph's shape stays the same), loop closures under a Huber kernel so that a
//! false one cannot bend the map.

use super::cholesky::{Block, CholeskyError, Factor, Symbolic};

use crate::geometry::{wrap, Pose};

/// A relative-pose constraint: node `to` seen from node `from` at `measured`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    /// The node the measurement is taken in.
    pub from: usize,
    /// The node measured.
    pub to: usize,
    /// `from`'s inverse composed with `to`.
    pub measured: Pose,
    /// Information (inverse covariance) of the error `(x, y, theta)`, diagonal.
    pub information: [f64; 3],
    /// The robust kernel; `None` is plain least squares.
    pub kernel: Option<Kernel>,
}

/// A robust kernel over the squared Mahalanobis length `u` of an edge's error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kernel {
    /// Huber with this threshold on the length: quadratic within it, linear beyond.
    Huber(f64),
    /// Dynamic covariance scaling (Agarwal et al. 2013) with this `phi`: an edge's
    /// information is scaled by `s^2`, `s = min(1, 2 phi / (phi + u))`, so an edge far off
    /// the rest of the graph pulls almost nothing (the cost is bounded by `3 phi`).
    Dcs(f64),
}

/// What an optimisation did.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Solve2d {
    /// Iterations run.
    pub iterations: usize,
    /// Cost before and after (robust, halved squared Mahalanobis lengths).
    pub cost_before: f64,
    /// After.
    pub cost_after: f64,
}

/// The robust weight of an error of squared Mahalanobis length `chi2`.
fn weight(chi2: f64, kernel: Option<Kernel>) -> f64 {
    match kernel {
        Some(Kernel::Huber(d)) if chi2 > d * d => d / chi2.sqrt(),
        Some(Kernel::Dcs(phi)) if chi2 > phi => (2.0 * phi / (phi + chi2)).powi(2),
        _ => 1.0,
    }
}

/// Half the kernel's cost (whose derivative in `chi2` is half the weight).
fn robust_cost(chi2: f64, kernel: Option<Kernel>) -> f64 {
    match kernel {
        Some(Kernel::Huber(d)) if chi2 > d * d => d * chi2.sqrt() - 0.5 * d * d,
        Some(Kernel::Dcs(phi)) if chi2 > phi => 0.5 * (3.0 * phi - 4.0 * phi * phi / (phi + chi2)),
        _ => 0.5 * chi2,
    }
}

/// The error of an edge and its Jacobians with respect to `from` and `to`.
fn linearise(e: &Edge, a: &Pose, b: &Pose) -> ([f64; 3], [[f64; 3]; 3], [[f64; 3]; 3]) {
    let (sa, ca) = a.theta.sin_cos();
    let (sz, cz) = e.measured.theta.sin_cos();
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    // The measured motion in a's frame, then the error in the measurement's frame.
    let (lx, ly) = (ca * dx + sa * dy, -sa * dx + ca * dy);
    let (ux, uy) = (lx - e.measured.x, ly - e.measured.y);
    let err = [
        cz * ux + sz * uy,
        -sz * ux + cz * uy,
        wrap(b.theta - a.theta - e.measured.theta),
    ];
    // d(l)/d(a.theta) = dR(a)^T/dtheta * (b - a)
    let (dlx, dly) = (-sa * dx + ca * dy, -ca * dx - sa * dy);
    // Rz^T applied to the columns.
    let rz = |x: f64, y: f64| (cz * x + sz * y, -sz * x + cz * y);
    let (a00, a10) = rz(-ca, sa);
    let (a01, a11) = rz(-sa, -ca);
    let (a02, a12) = rz(dlx, dly);
    let ja = [[a00, a01, a02], [a10, a11, a12], [0.0, 0.0, -1.0]];
    let jb = [[-a00, -a01, 0.0], [-a10, -a11, 0.0], [0.0, 0.0, 1.0]];
    (err, ja, jb)
}

fn chi2(err: &[f64; 3], info: &[f64; 3]) -> f64 {
    err[0] * err[0] * info[0] + err[1] * err[1] * info[1] + err[2] * err[2] * info[2]
}

/// The graph's total robust cost.
pub fn cost(poses: &[Pose], edges: &[Edge]) -> f64 {
    edges
        .iter()
        .map(|e| {
            let (err, _, _) = linearise(e, &poses[e.from], &poses[e.to]);
            robust_cost(chi2(&err, &e.information), e.kernel)
        })
        .sum()
}

/// The optimiser: holds the symbolic factorisation between calls.
#[derive(Default)]
pub struct Optimizer {
    /// The symbolic factorisation and the (nodes, blocks) it was made for.
    symbolic: Option<(usize, usize, Symbolic)>,
}

impl std::fmt::Debug for Optimizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Optimizer").finish_non_exhaustive()
    }
}

impl Optimizer {
    /// Moves `poses` (node 0 held fixed) to minimise the edges' robust cost, for at most
    /// `max_iterations` Levenberg-Marquardt steps.
    pub fn optimise(
        &mut self,
        poses: &mut [Pose],
        edges: &[Edge],
        max_iterations: usize,
    ) -> Solve2d {
        let n = poses.len();
        let mut out = Solve2d {
            cost_before: cost(poses, edges),
            ..Solve2d::default()
        };
        out.cost_after = out.cost_before;
        if n < 2 || edges.is_empty() {
            return out;
        }
        let vars = 3 * (n - 1);
        let mut lambda = 1e-4;
        let mut current = out.cost_before;
        for _ in 0..max_iterations {
            out.iterations += 1;
            // Blocks of H (lower triangle, by (row node, col node) with row >= col) and b.
            let mut blocks: std::collections::BTreeMap<(usize, usize), [[f64; 3]; 3]> =
                std::collections::BTreeMap::new();
            let mut b = vec![0.0f64; vars];
            for e in edges {
                let (err, ja, jb) = linearise(e, &poses[e.from], &poses[e.to]);
                let w = weight(chi2(&err, &e.information), e.kernel);
                let info = e.information.map(|v| v * w);
                let parts = [(e.from, ja), (e.to, jb)];
                for &(p, jp) in &parts {
                    if p == 0 {
                        continue;
                    }
                    for r in 0..3 {
                        let mut s = 0.0;
                        for k in 0..3 {
                            s += jp[k][r] * info[k] * err[k];
                        }
                        b[3 * (p - 1) + r] += s;
                    }
                    for &(q, jq) in &parts {
                        if q == 0 || q > p {
                            continue;
                        }
                        let blk = blocks.entry((p, q)).or_insert([[0.0; 3]; 3]);
                        for r in 0..3 {
                            for c in 0..3 {
                                let mut s = 0.0;
                                for k in 0..3 {
                                    s += jp[k][r] * info[k] * jq[k][c];
                                }
                                blk[r][c] += s;
                            }
                        }
                    }
                }
            }
            // Every node needs a diagonal block (a node only anchored to node 0 has one).
            for p in 1..n {
                blocks.entry((p, p)).or_insert([[0.0; 3]; 3]);
            }
            let key = (n - 1, blocks.len());
            if self.symbolic.as_ref().is_none_or(|s| (s.0, s.1) != key) {
                let pairs = blocks
                    .keys()
                    .filter(|(p, q)| p != q)
                    .map(|&(p, q)| (p - 1, q - 1));
                self.symbolic = Some((key.0, key.1, Symbolic::new(n - 1, pairs)));
            }
            let mut accepted = false;
            for _ in 0..8 {
                let diag: Vec<Block> = (1..n)
                    .map(|p| {
                        let mut d = blocks[&(p, p)];
                        for (k, row) in d.iter_mut().enumerate() {
                            row[k] += lambda * row[k].abs().max(1e-6) + 1e-9;
                        }
                        d
                    })
                    .collect();
                let lower = || {
                    blocks
                        .iter()
                        .filter(|((p, q), _)| p != q)
                        .map(|(&(p, q), &blk)| (p - 1, q - 1, blk))
                };
                let Some((_, _, sym)) = self.symbolic.as_ref() else {
                    return out;
                };
                let llt = match Factor::new(sym, &diag, lower()) {
                    // Same counts, another shape: a new symbolic factorisation.
                    Err(CholeskyError::OutsideStructure) => {
                        let pairs = lower().map(|(p, q, _)| (p, q));
                        self.symbolic = Some((key.0, key.1, Symbolic::new(n - 1, pairs)));
                        let Some((_, _, sym)) = self.symbolic.as_ref() else {
                            return out;
                        };
                        Factor::new(sym, &diag, lower())
                    }
                    r => r,
                };
                let Ok(llt) = llt else {
                    lambda *= 10.0;
                    continue;
                };
                let mut dx: Vec<f64> = b.iter().map(|v| -v).collect();
                llt.solve_in_place(&mut dx);
                let mut next = poses.to_vec();
                for (p, pose) in next.iter_mut().enumerate().skip(1) {
                    let k = 3 * (p - 1);
                    pose.x += dx[k];
                    pose.y += dx[k + 1];
                    pose.theta = wrap(pose.theta + dx[k + 2]);
                }
                let c = cost(&next, edges);
                if c.is_finite() && c <= current {
                    let step: f64 = dx.iter().map(|v| v.abs()).fold(0.0, f64::max);
                    poses.copy_from_slice(&next);
                    let rel = (current - c) / current.max(1e-12);
                    current = c;
                    lambda = (lambda / 3.0).max(1e-9);
                    accepted = rel > 1e-6 && step > 1e-7;
                    break;
                }
                lambda *= 10.0;
            }
            if !accepted {
                break;
            }
        }
        out.cost_after = current;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edge(from: usize, to: usize, poses: &[Pose], kernel: Option<Kernel>) -> Edge {
        Edge {
            from,
            to,
            measured: poses[from].between(&poses[to]),
            information: [100.0, 100.0, 400.0],
            kernel,
        }
    }

    /// A square loop, its odometry bent, closed by one true and one false loop closure.
    #[test]
    fn a_bent_loop_is_closed_and_a_false_closure_does_not_bend_it() {
        let mut truth = Vec::new();
        for k in 0..40 {
            let side = k / 10;
            let t = (k % 10) as f64 * 0.5;
            let (x, y, th) = match side {
                0 => (t, 0.0, 0.0),
                1 => (5.0, t, std::f64::consts::FRAC_PI_2),
                2 => (5.0 - t, 5.0, std::f64::consts::PI),
                _ => (0.0, 5.0 - t, -std::f64::consts::FRAC_PI_2),
            };
            truth.push(Pose::new(x, y, th));
        }
        let mut edges: Vec<Edge> = (1..truth.len())
            .map(|k| edge(k - 1, k, &truth, None))
            .collect();
        edges.push(edge(0, 39, &truth, Some(Kernel::Dcs(1.0))));
        // A false closure: node 20 claimed to be 1 m from where it is.
        edges.push(Edge {
            measured: Pose::new(1.0, 0.0, 0.0).compose(&truth[5].between(&truth[20])),
            ..edge(5, 20, &truth, Some(Kernel::Dcs(1.0)))
        });
        // Odometry with a heading drift of 0.01 rad per step.
        let mut poses = vec![truth[0]];
        for k in 1..truth.len() {
            let d = truth[k - 1].between(&truth[k]);
            let bent = Pose::new(d.x, d.y, d.theta + 0.01);
            let p = poses[k - 1].compose(&bent);
            poses.push(p);
        }
        let before: f64 = poses
            .iter()
            .zip(&truth)
            .map(|(a, b)| a.distance(b))
            .fold(0.0, f64::max);
        let r = Optimizer::default().optimise(&mut poses, &edges, 50);
        let after: f64 = poses
            .iter()
            .zip(&truth)
            .map(|(a, b)| a.distance(b))
            .fold(0.0, f64::max);
        assert!(before > 1.0, "{before}");
        assert!(after < 0.05, "worst error {after} m after {r:?}");
        assert!(r.cost_after < r.cost_before);
    }
}
