//! The open list: a binary min-heap on (f, -g), so ties on f go to the deeper node (fewer
//! expansions on open ground).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

#[derive(Debug, Clone, Copy)]
pub(crate) struct Open {
    pub f: f64,
    pub g: f64,
    pub state: u32,
}

impl PartialEq for Open {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Open {}
impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Open {
    // BinaryHeap is a max-heap: the "greatest" is the smallest f, then the largest g, then the
    // smallest state (deterministic).
    fn cmp(&self, o: &Self) -> Ordering {
        o.f.total_cmp(&self.f)
            .then(self.g.total_cmp(&o.g))
            .then(o.state.cmp(&self.state))
    }
}

/// Per-search buffers indexed by state, reset in O(1) by a generation stamp.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    pub g: Vec<f64>,
    pub parent: Vec<u32>,
    stamp: Vec<u32>,
    closed: Vec<u32>,
    generation: u32,
    pub open: BinaryHeap<Open>,
}

impl Scratch {
    /// Starts a new search over `n` states.
    pub fn begin(&mut self, n: usize) {
        if self.g.len() != n {
            self.g = vec![f64::INFINITY; n];
            self.parent = vec![u32::MAX; n];
            self.stamp = vec![0; n];
            self.closed = vec![0; n];
            self.generation = 0;
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.stamp.fill(0);
            self.closed.fill(0);
            self.generation = 1;
        }
        self.open.clear();
    }

    #[inline]
    pub fn g(&self, s: usize) -> f64 {
        if self.stamp[s] == self.generation {
            self.g[s]
        } else {
            f64::INFINITY
        }
    }

    #[inline]
    pub fn set(&mut self, s: usize, g: f64, parent: u32) {
        self.stamp[s] = self.generation;
        self.g[s] = g;
        self.parent[s] = parent;
    }

    #[inline]
    pub fn is_closed(&self, s: usize) -> bool {
        self.closed[s] == self.generation
    }

    #[inline]
    pub fn close(&mut self, s: usize) {
        self.closed[s] = self.generation;
    }

    #[inline]
    pub fn reopen(&mut self, s: usize) {
        self.closed[s] = 0;
    }
}
