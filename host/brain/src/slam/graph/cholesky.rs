//! Sparse Cholesky factorisation of a pose graph's normal equations, in the graph's own 3x3
//! blocks (one per pair of poses): a minimum-degree elimination order (George and Liu 1989,
//! as AMD approximates it), whose elimination cliques are the factor's structure, then a
//! right-looking numeric factorisation and the two triangular solves. The symbolic part is
//! kept while the graph's shape stays the same.

/// A 3x3 block, row-major.
pub type Block = [[f64; 3]; 3];

/// Why a factorisation failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CholeskyError {
    /// A pivot was not positive (the matrix is not positive definite).
    NotPositiveDefinite,
    /// A block lies outside the symbolic structure (the graph's shape changed).
    OutsideStructure,
}

/// The elimination order and the factor's structure.
#[derive(Debug, Clone)]
pub struct Symbolic {
    /// Position in the elimination of each node.
    pos: Vec<usize>,
    /// Column `k` of the factor (by position) has rows `rows[start[k]..start[k + 1]]`,
    /// positions after `k`, ascending.
    start: Vec<usize>,
    rows: Vec<usize>,
}

impl Symbolic {
    /// The order and structure for `n` nodes with these off-diagonal blocks (pairs of
    /// distinct nodes below `n`, either way round, repeats allowed).
    pub fn new(n: usize, pairs: impl IntoIterator<Item = (usize, usize)>) -> Self {
        let mut adj: Vec<Vec<usize>> = vec![Vec::new(); n];
        for (a, b) in pairs {
            if a != b && a < n && b < n {
                adj[a].push(b);
                adj[b].push(a);
            }
        }
        for a in &mut adj {
            a.sort_unstable();
            a.dedup();
        }
        // Minimum degree, ties to the lower node: eliminating a node joins its neighbours
        // into a clique, and its neighbours then are its column's rows.
        let mut heap: std::collections::BinaryHeap<std::cmp::Reverse<(usize, usize)>> = adj
            .iter()
            .enumerate()
            .map(|(v, a)| std::cmp::Reverse((a.len(), v)))
            .collect();
        let mut done = vec![false; n];
        let mut order = Vec::with_capacity(n);
        let mut columns: Vec<Vec<usize>> = vec![Vec::new(); n];
        let mut merged = Vec::new();
        while let Some(std::cmp::Reverse((deg, v))) = heap.pop() {
            if done[v] || deg != adj[v].len() {
                continue;
            }
            done[v] = true;
            order.push(v);
            let clique = std::mem::take(&mut adj[v]);
            for &u in &clique {
                // adj[u] := adj[u] + clique - {u, v}, sorted.
                merged.clear();
                let (a, b) = (&adj[u], &clique);
                let (mut i, mut j) = (0, 0);
                while i < a.len() || j < b.len() {
                    let x = match (a.get(i), b.get(j)) {
                        (Some(&x), Some(&y)) if x == y => {
                            i += 1;
                            j += 1;
                            x
                        }
                        (Some(&x), Some(&y)) if x < y => {
                            i += 1;
                            x
                        }
                        (Some(&x), None) => {
                            i += 1;
                            x
                        }
                        (_, Some(&y)) => {
                            j += 1;
                            y
                        }
                        (None, None) => unreachable!(),
                    };
                    if x != u && x != v {
                        merged.push(x);
                    }
                }
                std::mem::swap(&mut adj[u], &mut merged);
                heap.push(std::cmp::Reverse((adj[u].len(), u)));
            }
            columns[v] = clique;
        }
        let mut pos = vec![0; n];
        for (k, &v) in order.iter().enumerate() {
            pos[v] = k;
        }
        let mut start = Vec::with_capacity(n + 1);
        let mut rows = Vec::new();
        start.push(0);
        for &v in &order {
            let first = rows.len();
            rows.extend(columns[v].iter().map(|&u| pos[u]));
            rows[first..].sort_unstable();
            start.push(rows.len());
        }
        Self { pos, start, rows }
    }

    /// Nodes.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// True with no node.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Blocks below the diagonal in the factor (fill included).
    pub fn factor_blocks(&self) -> usize {
        self.rows.len()
    }

    /// The slot of row `r` in column `c` (positions).
    fn slot(&self, c: usize, r: usize) -> Option<usize> {
        let (a, b) = (self.start[c], self.start[c + 1]);
        self.rows[a..b].binary_search(&r).ok().map(|i| a + i)
    }
}

/// A numeric factorisation `P A P^T = L L^T`.
#[derive(Debug, Clone)]
pub struct Factor<'a> {
    sym: &'a Symbolic,
    /// The diagonal blocks of L (lower triangular), by position.
    diag: Vec<Block>,
    /// The blocks below them, in the structure's slots.
    off: Vec<Block>,
}

impl<'a> Factor<'a> {
    /// Factorises the symmetric matrix whose diagonal blocks are `diag` (by node, each
    /// symmetric) and whose blocks below the diagonal are `lower`: `(p, q, B)` with `p > q`
    /// nodes and `B` the block at rows of `p`, columns of `q`.
    pub fn new(
        sym: &'a Symbolic,
        diag: &[Block],
        lower: impl IntoIterator<Item = (usize, usize, Block)>,
    ) -> Result<Self, CholeskyError> {
        let n = sym.len();
        let mut d = vec![[[0.0; 3]; 3]; n];
        for (v, b) in diag.iter().enumerate().take(n) {
            d[sym.pos[v]] = *b;
        }
        let mut off = vec![[[0.0; 3]; 3]; sym.rows.len()];
        for (p, q, b) in lower {
            let (pp, pq) = (sym.pos[p], sym.pos[q]);
            let (col, row, b) = if pp > pq {
                (pq, pp, b)
            } else {
                (pp, pq, transpose(&b))
            };
            let s = sym.slot(col, row).ok_or(CholeskyError::OutsideStructure)?;
            add(&mut off[s], &b, 1.0);
        }
        for k in 0..n {
            let l = chol3(&d[k]).ok_or(CholeskyError::NotPositiveDefinite)?;
            d[k] = l;
            let (a, b) = (sym.start[k], sym.start[k + 1]);
            for blk in &mut off[a..b] {
                *blk = solve_right_lt(blk, &l);
            }
            // The Schur complement: A_ij -= L_ik L_jk^T for rows i >= j of column k; each
            // (i, j) is in column j's structure (the elimination's clique).
            for s2 in a..b {
                let j = sym.rows[s2];
                let ljk = off[s2];
                d[j] = sub_outer(&d[j], &ljk, &ljk);
                let mut t = sym.start[j];
                for s1 in s2 + 1..b {
                    let i = sym.rows[s1];
                    while t < sym.start[j + 1] && sym.rows[t] < i {
                        t += 1;
                    }
                    if t == sym.start[j + 1] || sym.rows[t] != i {
                        return Err(CholeskyError::OutsideStructure);
                    }
                    let lik = off[s1];
                    off[t] = sub_outer(&off[t], &lik, &ljk);
                }
            }
        }
        Ok(Self { sym, diag: d, off })
    }

    /// Solves `A x = b` in place (`b` by node, three entries each).
    pub fn solve_in_place(&self, b: &mut [f64]) {
        let sym = self.sym;
        let n = sym.len();
        let mut y = vec![[0.0; 3]; n];
        for (v, &k) in sym.pos.iter().enumerate() {
            y[k] = [b[3 * v], b[3 * v + 1], b[3 * v + 2]];
        }
        // L y = P b.
        for k in 0..n {
            let yk = forward3(&self.diag[k], &y[k]);
            y[k] = yk;
            for s in sym.start[k]..sym.start[k + 1] {
                let r = sym.rows[s];
                let l = &self.off[s];
                for (i, yi) in y[r].iter_mut().enumerate() {
                    *yi -= l[i][0] * yk[0] + l[i][1] * yk[1] + l[i][2] * yk[2];
                }
            }
        }
        // L^T x = y.
        for k in (0..n).rev() {
            let mut xk = y[k];
            for s in sym.start[k]..sym.start[k + 1] {
                let (l, xr) = (&self.off[s], &y[sym.rows[s]]);
                for (c, v) in xk.iter_mut().enumerate() {
                    *v -= l[0][c] * xr[0] + l[1][c] * xr[1] + l[2][c] * xr[2];
                }
            }
            y[k] = backward3(&self.diag[k], &xk);
        }
        for (v, &k) in sym.pos.iter().enumerate() {
            b[3 * v..3 * v + 3].copy_from_slice(&y[k]);
        }
    }
}

fn transpose(b: &Block) -> Block {
    std::array::from_fn(|r| std::array::from_fn(|c| b[c][r]))
}

fn add(a: &mut Block, b: &Block, k: f64) {
    for (ra, rb) in a.iter_mut().zip(b) {
        for (x, y) in ra.iter_mut().zip(rb) {
            *x += k * y;
        }
    }
}

/// `a - x y^T`.
fn sub_outer(a: &Block, x: &Block, y: &Block) -> Block {
    std::array::from_fn(|r| {
        std::array::from_fn(|c| {
            a[r][c] - (x[r][0] * y[c][0] + x[r][1] * y[c][1] + x[r][2] * y[c][2])
        })
    })
}

/// The lower Cholesky factor of a symmetric 3x3 block (its lower triangle read); `None`
/// unless positive definite.
fn chol3(a: &Block) -> Option<Block> {
    let root = |d: f64| (d > 0.0 && d.is_finite()).then(|| d.sqrt());
    let l00 = root(a[0][0])?;
    let (l10, l20) = (a[1][0] / l00, a[2][0] / l00);
    let l11 = root(a[1][1] - l10 * l10)?;
    let l21 = (a[2][1] - l20 * l10) / l11;
    let l22 = root(a[2][2] - l20 * l20 - l21 * l21)?;
    Some([[l00, 0.0, 0.0], [l10, l11, 0.0], [l20, l21, l22]])
}

/// `X` with `X L^T = B` (L lower triangular).
fn solve_right_lt(b: &Block, l: &Block) -> Block {
    std::array::from_fn(|r| {
        let mut x = [0.0; 3];
        for c in 0..3 {
            let mut s = b[r][c];
            for k in 0..c {
                s -= x[k] * l[c][k];
            }
            x[c] = s / l[c][c];
        }
        x
    })
}

/// `L^-1 y`.
fn forward3(l: &Block, y: &[f64; 3]) -> [f64; 3] {
    let mut x = [0.0; 3];
    for i in 0..3 {
        let mut s = y[i];
        for k in 0..i {
            s -= l[i][k] * x[k];
        }
        x[i] = s / l[i][i];
    }
    x
}

/// `L^-T y`.
fn backward3(l: &Block, y: &[f64; 3]) -> [f64; 3] {
    let mut x = [0.0; 3];
    for i in (0..3).rev() {
        let mut s = y[i];
        for k in i + 1..3 {
            s -= l[k][i] * x[k];
        }
        x[i] = s / l[i][i];
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// A random block-sparse SPD matrix (a chain with random long links, as a pose graph
    /// with loop closures), solved sparse and by dense Gaussian elimination.
    #[test]
    fn solves_as_dense_elimination_does_on_a_chain_with_loops() {
        let mut rng = Rng::new(3);
        for n in [1, 2, 5, 40, 120] {
            let mut pairs: Vec<(usize, usize)> = (1..n).map(|k| (k, k - 1)).collect();
            for _ in 0..n / 4 {
                let (a, b) = (
                    (rng.uniform() * n as f64) as usize,
                    (rng.uniform() * n as f64) as usize,
                );
                if a != b {
                    pairs.push((a.max(b), a.min(b)));
                }
            }
            pairs.sort_unstable();
            pairs.dedup();
            // A = sum over pairs of J^T J for random 3x6 J, plus a small diagonal.
            let dim = 3 * n;
            let mut dense = vec![vec![0.0; dim]; dim];
            let mut diag = vec![[[0.0; 3]; 3]; n];
            let mut lower = std::collections::BTreeMap::new();
            for &(p, q) in &pairs {
                let j: Vec<[f64; 6]> = (0..3)
                    .map(|_| std::array::from_fn(|_| rng.normal(1.0)))
                    .collect();
                for r in 0..6 {
                    for c in 0..6 {
                        let v: f64 = j.iter().map(|row| row[r] * row[c]).sum();
                        let (nr, nc) = (if r < 3 { p } else { q }, if c < 3 { p } else { q });
                        dense[3 * nr + r % 3][3 * nc + c % 3] += v;
                        if nr == nc {
                            diag[nr][r % 3][c % 3] += v;
                        } else if nr == p {
                            lower.entry((p, q)).or_insert([[0.0; 3]; 3])[r % 3][c % 3] += v;
                        }
                    }
                }
            }
            for (k, row) in dense.iter_mut().enumerate() {
                row[k] += 0.5;
                diag[k / 3][k % 3][k % 3] += 0.5;
            }
            let b: Vec<f64> = (0..dim).map(|_| rng.normal(1.0)).collect();
            let sym = Symbolic::new(n, pairs.iter().copied());
            let f = Factor::new(&sym, &diag, lower.iter().map(|(&(p, q), &blk)| (p, q, blk)))
                .expect("positive definite");
            let mut x = b.clone();
            f.solve_in_place(&mut x);
            // The residual of the dense matrix.
            let worst = (0..dim)
                .map(|r| ((0..dim).map(|c| dense[r][c] * x[c]).sum::<f64>() - b[r]).abs())
                .fold(0.0, f64::max);
            assert!(worst < 1e-9, "n {n}: residual {worst}");
        }
    }

    #[test]
    fn a_matrix_that_is_not_positive_definite_is_refused() {
        let sym = Symbolic::new(2, [(1, 0)]);
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let big = [[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]];
        assert_eq!(
            Factor::new(&sym, &[id, id], [(1, 0, big)]).err(),
            Some(CholeskyError::NotPositiveDefinite)
        );
        assert!(Factor::new(&sym, &[id, id], [(1, 0, id.map(|r| r.map(|v| v * 0.5)))]).is_ok());
        // A block the structure does not have.
        let sym = Symbolic::new(3, [(1, 0)]);
        assert_eq!(
            Factor::new(&sym, &[id, id, id], [(2, 0, id)]).err(),
            Some(CholeskyError::OutsideStructure)
        );
    }
}
