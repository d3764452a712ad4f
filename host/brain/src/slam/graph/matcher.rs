//! Correlative scan matching (Olson 2009) by branch and bound over max-pooled fields (Hess
//! et al. 2016), then Gauss-Newton refinement on the bilinear field, and the match's
//! covariance from the volume evaluated around the best pose.
//!
//! The score of a pose is the mean field value (0..1) at the scan's points placed from it.
//! The search is exhaustive over the window: every angle step (fine enough that the
//! farthest point moves at most a cell) and every cell offset, but whole blocks of offsets
//! are skipped when the pooled bound of the block is below the best score found so far, so
//! the best match in the window is never missed.

use super::field::{Field, FIELD_MAX};
use super::pooled::Pooled;
use crate::geometry::{wrap, Pose};

/// A search window around a guess.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// Half-width in x and in y, m.
    pub xy_m: f64,
    /// Half-width in heading, rad.
    pub theta_rad: f64,
    /// A pose `d` m and `a` rad from the guess scores `exp(-(p.0 d + p.1 a)^2)` times its
    /// fit (Cartographer's delta cost weights): of two equal fits, the nearer wins, and a
    /// scan of a corridor does not slide along it.
    pub penalty: (f64, f64),
}

/// A match.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// The pose, in the field's frame.
    pub pose: Pose,
    /// Its score, 0..1.
    pub score: f64,
}

/// The angle step for points out to `range_m` on cells of `resolution` m: the farthest
/// point moves by at most one cell.
pub fn angle_step(range_m: f64, resolution: f64) -> f64 {
    let d = range_m.max(resolution * 2.0);
    let c = 1.0 - resolution * resolution / (2.0 * d * d);
    c.clamp(-1.0, 1.0).acos().clamp(1e-4, 0.1)
}

/// The farthest point's range, m.
fn farthest(points: &[(f64, f64)]) -> f64 {
    points.iter().map(|p| p.0.hypot(p.1)).fold(0.0f64, f64::max)
}

/// The most levels of pooling: the top blocks are 64 cells wide (3.2 m at 5 cm). A block
/// wider than that bounds nearly every offset at the best score, so branch and bound
/// expands it whole anyway; a wider window starts from more top blocks instead (on the
/// Intel log, 8 % fewer blocks scored than with one block over a 4 m window, and a
/// pyramid of 7 levels where it had 9).
pub const MAX_LEVELS: usize = 7;

/// Levels of pooling a window of `xy_m` needs: enough that one top-level block covers it,
/// up to [`MAX_LEVELS`].
pub fn levels_for(xy_m: f64, resolution: f64) -> usize {
    let cells = (2.0 * (xy_m / resolution).ceil() + 1.0) as usize;
    let mut l = 1;
    while (1usize << (l - 1)) < cells && l < MAX_LEVELS {
        l += 1;
    }
    l
}

#[derive(Debug, Clone, Copy)]
struct Candidate {
    angle: usize,
    ox: i64,
    oy: i64,
    score: f64,
}

/// The best pose in `window` around `guess` with a score above `min_score`, by branch and
/// bound over `pooled` (of `field`).
pub fn search(
    field: &Field,
    pooled: &Pooled,
    points: &[(f64, f64)],
    guess: &Pose,
    window: &Window,
    min_score: f64,
) -> Option<Match> {
    if points.is_empty() {
        return None;
    }
    let r = field.resolution;
    let range = farthest(points);
    let step = angle_step(range, r);
    let na = (window.theta_rad / step).ceil() as i64;
    let n = (window.xy_m / r).ceil() as i64;
    let top = pooled.levels() - 1;
    // The points' cells at each angle, from the guess's position.
    let angles: Vec<f64> = (-na..=na)
        .map(|k| wrap(guess.theta + k as f64 * step))
        .collect();
    let cells: Vec<Vec<(i64, i64)>> = angles
        .iter()
        .map(|&th| {
            let (s, c) = th.sin_cos();
            points
                .iter()
                .map(|&(x, y)| field.cell_of(guess.x + c * x - s * y, guess.y + s * x + c * y))
                .collect()
        })
        .collect();
    let norm = 1.0 / (points.len() as f64 * f64::from(FIELD_MAX));
    // The least distance from the guess within a block of offsets, cells.
    let nearest = |o: i64, w: i64| -> i64 {
        if o <= 0 && o + w > 0 {
            0
        } else {
            o.abs().min((o + w - 1).abs())
        }
    };
    // A block's bound from its pooled sum: weighed by the window's penalty at its nearest.
    let weigh = |level: usize, a: usize, ox: i64, oy: i64, sum: u64| -> f64 {
        if window.penalty == (0.0, 0.0) {
            return sum as f64 * norm;
        }
        let w = 1i64 << level;
        let d = (nearest(ox, w) as f64).hypot(nearest(oy, w) as f64) * r;
        let turn = wrap(angles[a] - guess.theta).abs();
        let k = window.penalty.0 * d + window.penalty.1 * turn;
        sum as f64 * norm * (-k * k).exp()
    };
    let score = |level: usize, a: usize, ox: i64, oy: i64| -> f64 {
        weigh(level, a, ox, oy, pooled.sum(level, &cells[a], ox, oy))
    };
    // The four blocks a block of `level + 1` at (ox, oy) splits into, in one pass.
    let split = |level: usize, a: usize, ox: i64, oy: i64| -> [f64; 4] {
        let half = 1i64 << level;
        let sums = pooled.sum4(level, &cells[a], ox, oy, half);
        std::array::from_fn(|q| {
            let (dx, dy) = QUARTERS[q];
            weigh(level, a, ox + dx * half, oy + dy * half, sums[q])
        })
    };
    let w = 1i64 << top;
    let mut first = Vec::new();
    for a in 0..angles.len() {
        let mut ox = -n;
        while ox <= n {
            let mut oy = -n;
            while oy <= n {
                first.push(Candidate {
                    angle: a,
                    ox,
                    oy,
                    score: score(top, a, ox, oy),
                });
                oy += w;
            }
            ox += w;
        }
    }
    let mut best = Candidate {
        angle: 0,
        ox: 0,
        oy: 0,
        score: min_score,
    };
    let mut found = false;
    // The guess's own position at each angle is a candidate: starting from the best of them
    // prunes more blocks before the descent finds a better one (a fifth fewer on the Intel
    // log), and the best in the window stays the same.
    for a in 0..angles.len() {
        let s = score(0, a, 0, 0);
        if s > best.score {
            best = Candidate {
                angle: a,
                ox: 0,
                oy: 0,
                score: s,
            };
            found = true;
        }
    }
    descend(first, top, n, &split, &mut best, &mut found);
    found.then(|| Match {
        pose: Pose::new(
            guess.x + best.ox as f64 * r,
            guess.y + best.oy as f64 * r,
            angles[best.angle],
        ),
        score: best.score,
    })
}

/// The offsets, in halves of a block, of the quarters [`Pooled::sum4`] sums.
const QUARTERS: [(i64, i64); 4] = [(0, 0), (0, 1), (1, 0), (1, 1)];

fn descend(
    mut cands: Vec<Candidate>,
    level: usize,
    n: i64,
    split: &dyn Fn(usize, usize, i64, i64) -> [f64; 4],
    best: &mut Candidate,
    found: &mut bool,
) {
    // Best first; ties by position so the result never depends on the sort's stability.
    cands.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then((a.angle, a.ox, a.oy).cmp(&(b.angle, b.ox, b.oy)))
    });
    for c in cands {
        if c.score <= best.score {
            break;
        }
        if level == 0 {
            *best = c;
            *found = true;
            continue;
        }
        let half = 1i64 << (level - 1);
        let scores = split(level - 1, c.angle, c.ox, c.oy);
        let kids = QUARTERS
            .iter()
            .zip(scores)
            .map(|(&(dx, dy), score)| Candidate {
                angle: c.angle,
                ox: c.ox + dx * half,
                oy: c.oy + dy * half,
                score,
            })
            .filter(|k| k.ox <= n && k.oy <= n)
            .collect();
        descend(kids, level - 1, n, split, best, found);
    }
}

/// The mean bilinear field value at the points placed from `pose`.
pub fn score_at(field: &Field, points: &[(f64, f64)], pose: &Pose) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let (s, c) = pose.theta.sin_cos();
    let sum: f64 = points
        .iter()
        .map(|&(x, y)| {
            field
                .interpolate(pose.x + c * x - s * y, pose.y + s * x + c * y)
                .0
        })
        .sum();
    sum / points.len() as f64
}

/// Gauss-Newton (with Levenberg damping) from `start` on `mean (1 - field(T p))^2` plus a
/// pull of weight `prior` (per m, per rad) towards `target` (the odometry's prediction):
/// the pose below a cell's precision.
pub fn refine(
    field: &Field,
    points: &[(f64, f64)],
    start: &Pose,
    target: &Pose,
    prior: (f64, f64),
) -> Match {
    let inv_n = 1.0 / points.len().max(1) as f64;
    let pr = [prior.0, prior.0, prior.1];
    // The cost at `p`, with the normal equations' H and g there: one pass over the field
    // serves both (the cost of an accepted step is the next iteration's linearisation).
    let linearise = |p: &Pose| -> (f64, [[f64; 3]; 3], [f64; 3]) {
        let (s, c) = p.theta.sin_cos();
        let mut e = 0.0;
        let mut h = [[0.0f64; 3]; 3];
        let mut g = [0.0f64; 3];
        for &(x, y) in points {
            let (wx, wy) = (p.x + c * x - s * y, p.y + s * x + c * y);
            let (v, dx, dy) = field.interpolate(wx, wy);
            let res = 1.0 - v;
            e += res.powi(2);
            // d(res)/d(pose) = -grad . d(world point)/d(pose)
            let j = [-dx, -dy, -(dx * (-s * x - c * y) + dy * (c * x - s * y))];
            for a in 0..3 {
                g[a] += j[a] * res * inv_n;
                for b in 0..3 {
                    h[a][b] += j[a] * j[b] * inv_n;
                }
            }
        }
        let cost = e * inv_n
            + (prior.0 * (p.x - target.x)).powi(2)
            + (prior.0 * (p.y - target.y)).powi(2)
            + (prior.1 * wrap(p.theta - target.theta)).powi(2);
        let dev = [p.x - target.x, p.y - target.y, wrap(p.theta - target.theta)];
        for a in 0..3 {
            h[a][a] += pr[a] * pr[a];
            g[a] += pr[a] * pr[a] * dev[a];
        }
        (cost, h, g)
    };
    let mut pose = *start;
    let (mut e, mut h, mut g) = linearise(&pose);
    let mut lambda = 1e-3;
    for _ in 0..20 {
        let mut improved = false;
        for _ in 0..6 {
            let mut hd = h;
            for (a, row) in hd.iter_mut().enumerate() {
                row[a] += lambda * h[a][a].max(1e-9);
            }
            let Some(d) = solve3(&hd, &[-g[0], -g[1], -g[2]]) else {
                break;
            };
            let next = Pose::new(pose.x + d[0], pose.y + d[1], wrap(pose.theta + d[2]));
            let (en, hn, gn) = linearise(&next);
            if en < e {
                let small = d[0].abs() < 1e-5 && d[1].abs() < 1e-5 && d[2].abs() < 1e-6;
                pose = next;
                (e, h, g) = (en, hn, gn);
                lambda = (lambda * 0.3).max(1e-7);
                improved = !small;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    Match {
        pose,
        score: score_at(field, points, &pose),
    }
}

/// The covariance of a match from the volume around it (Olson 2009, section IV-B): poses
/// within a cell and an angle step of `at`, weighted by their likelihood
/// `exp(n (score - best) / temperature)`, their spread about the best.
pub fn covariance(
    field: &Field,
    points: &[(f64, f64)],
    at: &Match,
    temperature: f64,
) -> [[f64; 3]; 3] {
    let r = field.resolution;
    let range = farthest(points);
    let da = angle_step(range, r);
    let n = points.len() as f64;
    let mut m = [[0.0f64; 3]; 3];
    let mut total = 0.0;
    for k in -2i32..=2 {
        for i in -2i32..=2 {
            for j in -2i32..=2 {
                let d = [
                    f64::from(i) * r * 0.5,
                    f64::from(j) * r * 0.5,
                    f64::from(k) * da,
                ];
                let p = Pose::new(at.pose.x + d[0], at.pose.y + d[1], at.pose.theta + d[2]);
                let s = score_at(field, points, &p);
                let w = (n * (s - at.score) / temperature).min(0.0).exp();
                total += w;
                for a in 0..3 {
                    for b in 0..3 {
                        m[a][b] += w * d[a] * d[b];
                    }
                }
            }
        }
    }
    for row in &mut m {
        for v in row.iter_mut() {
            *v /= total.max(1e-300);
        }
    }
    m
}

/// Solves a 3x3 system by Cramer's rule; `None` when singular.
pub fn solve3(a: &[[f64; 3]; 3], b: &[f64; 3]) -> Option<[f64; 3]> {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    if !d.is_finite() || d.abs() < 1e-300 {
        return None;
    }
    let mut out = [0.0; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let mut m = *a;
        for r in 0..3 {
            m[r][c] = b[r];
        }
        *o = det(&m) / d;
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An L-shaped room's walls seen from `pose` as robot-frame points.
    fn room() -> Vec<(f64, f64)> {
        let mut w = Vec::new();
        for k in 0..80 {
            let t = k as f64 * 0.05;
            w.push((t - 1.0, -1.0));
            w.push((3.0, t - 1.0));
            w.push((-1.0, t * 0.5 - 1.0));
            w.push((t * 0.5 + 1.0, 2.0));
        }
        w
    }

    fn seen_from(world: &[(f64, f64)], pose: &Pose) -> Vec<(f64, f64)> {
        let inv = pose.inverse();
        world
            .iter()
            .map(|&(x, y)| {
                let p = inv.compose(&Pose::new(x, y, 0.0));
                (p.x, p.y)
            })
            .collect()
    }

    #[test]
    fn branch_and_bound_finds_the_offset_and_refinement_goes_below_a_cell() {
        let world = room();
        let mut f = Field::new(0.05, (0.0, 0.0));
        f.add_hits(&world, 0.05, 1 << 22);
        let truth = Pose::new(0.23, -0.17, 0.12);
        let pts = seen_from(&world, &truth);
        let win = Window {
            xy_m: 0.4,
            theta_rad: 0.3,
            penalty: (0.0, 0.0),
        };
        let pooled = Pooled::new(&f, levels_for(win.xy_m, 0.05));
        let m = search(&f, &pooled, &pts, &Pose::default(), &win, 0.1).expect("a match");
        assert!(m.pose.distance(&truth) < 0.05, "{:?}", m.pose);
        let fine = refine(&f, &pts, &m.pose, &m.pose, (0.0, 0.0));
        assert!(fine.pose.distance(&truth) < 0.005, "{:?}", fine.pose);
        assert!(wrap(fine.pose.theta - truth.theta).abs() < 0.003);
        let cov = covariance(&f, &pts, &fine, 0.1);
        assert!(cov[0][0] > 0.0 && cov[2][2] > 0.0);
        // Nothing above an impossible score.
        assert!(search(&f, &pooled, &pts, &Pose::default(), &win, 1.01).is_none());
    }

    #[test]
    fn along_a_corridor_the_prior_decides_and_across_it_the_scan_does() {
        // Two walls 1.2 m apart and 10 m long; the scan sees 4 m of them, no end.
        let walls: Vec<(f64, f64)> = (0..=500)
            .flat_map(|k| {
                let x = k as f64 * 0.02 - 5.0;
                [(x, -0.6), (x, 0.6)]
            })
            .collect();
        // A submap's three fields (narrow, wide, middle), refined on wide to narrow as
        // `Submap::refine` does.
        let fields = [0.02, 0.15, 0.08].map(|sigma| {
            let mut f = Field::new(0.05, (0.0, 0.0));
            f.add_hits(&walls, sigma, 1 << 22);
            f
        });
        let truth = Pose::new(0.0, 0.0, 0.0);
        let seen: Vec<(f64, f64)> = walls.iter().filter(|p| p.0.abs() <= 2.0).copied().collect();
        let pts = seen_from(&seen, &truth);
        let chain = |start: &Pose, target: &Pose, prior: (f64, f64)| {
            let wide = refine(&fields[1], &pts, start, target, prior).pose;
            let mid = refine(&fields[2], &pts, &wide, target, prior).pose;
            refine(&fields[0], &pts, &mid, target, prior)
        };
        // The prediction is 5 cm along and 3 cm across; the search slid 20 cm further along.
        let prediction = Pose::new(0.05, 0.03, 0.0);
        let slid = Pose::new(0.25, 0.03, 0.0);
        let pulled = chain(&slid, &prediction, (1.0, 0.0));
        assert!(
            (pulled.pose.x - prediction.x).abs() < 0.005,
            "{:?}",
            pulled.pose
        );
        assert!(pulled.pose.y.abs() < 0.002, "{:?}", pulled.pose);
        // Without the pull, nothing brings it back.
        let free = chain(&slid, &prediction, (0.0, 0.0));
        assert!((free.pose.x - slid.x).abs() < 0.005, "{:?}", free.pose);
        assert!(free.pose.y.abs() < 0.002, "{:?}", free.pose);
        // Where walls constrain the pose, the pull moves a match by a few percent of what
        // the prediction disagrees by.
        let world = room();
        let mut g = Field::new(0.05, (0.0, 0.0));
        g.add_hits(&world, 0.02, 1 << 22);
        let truth = Pose::new(0.03, -0.02, 0.01);
        let pts = seen_from(&world, &truth);
        let off = Pose::new(0.05, 0.0, 0.01);
        let pulled = refine(&g, &pts, &truth, &off, (1.0, 0.0)).pose;
        let free = refine(&g, &pts, &truth, &off, (0.0, 0.0)).pose;
        let moved = pulled.distance(&free);
        assert!(moved < 0.05 * off.distance(&truth), "{moved}");
    }

    /// The room seen from `truth` (every `stride`-th point), searched in `win` around the
    /// origin by branch and bound and by brute force (level 0 alone): the same best score.
    fn search_equals_brute_force(truth: &Pose, stride: usize, win: &Window) -> Match {
        let world = room();
        let mut f = Field::new(0.05, (0.0, 0.0));
        f.add_hits(&world, 0.05, 1 << 22);
        let pts: Vec<(f64, f64)> = seen_from(&world, truth)
            .into_iter()
            .step_by(stride)
            .collect();
        let pooled = Pooled::new(&f, levels_for(win.xy_m, 0.05));
        let m = search(&f, &pooled, &pts, &Pose::default(), win, 0.0).unwrap();
        let level0 = Pooled::new(&f, 1);
        let brute = search(&f, &level0, &pts, &Pose::default(), win, 0.0).unwrap();
        assert!((m.score - brute.score).abs() < 1e-12);
        m
    }

    #[test]
    fn the_search_equals_brute_force() {
        let win = Window {
            xy_m: 0.2,
            theta_rad: 0.06,
            penalty: (0.5, 0.5),
        };
        search_equals_brute_force(&Pose::new(-0.11, 0.08, -0.05), 1, &win);
    }

    #[test]
    fn a_window_wider_than_the_top_blocks_is_searched_whole() {
        // 3.5 m each way is 141 cells: three top blocks of 64 across.
        let truth = Pose::new(1.9, -2.3, 0.01);
        let win = Window {
            xy_m: 3.5,
            theta_rad: 0.02,
            penalty: (0.0, 0.0),
        };
        assert_eq!(levels_for(win.xy_m, 0.05), MAX_LEVELS);
        let m = search_equals_brute_force(&truth, 4, &win);
        assert!(m.pose.distance(&truth) < 0.05, "{:?}", m.pose);
    }
}
