//! The open list: a binary min-heap on (f, -g), so ties on f go to the deeper node (fewer
//! expansions on open ground).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

///
/// 16 bytes: the exact g lives in [`Scratch`]; the entry keeps an f32 copy for tie-breaking only.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Open {
    pub f: f64,
    pub g: f32,
    pub state: u32,
}

impl Open {
    #[inline]
    pub fn new(f: f64, g: f64, state: u32) -> Self {
        Self {
            f,
            g: g as f32,
            state,
        }
    }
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

/// One search state's bookkeeping, kept together so a relaxation touches one cache line.
#[derive(Debug, Clone, Copy)]
struct Node {
    g: f64,
    parent: u32,
    /// `2 * generation` once reached in this search, `2 * generation + 1` once closed.
    mark: u32,
}

/// States per page of [`Scratch`] (16 KiB of nodes).
const PAGE_BITS: u32 = 10;
const PAGE: usize = 1 << PAGE_BITS;

const UNREACHED: Node = Node {
    g: f64::INFINITY,
    parent: u32::MAX,
    mark: 0,
};

/// Per-search buffers indexed by state, reset in O(1) by a generation stamp.
///
/// The nodes live in pages allocated when a search first reaches one of their states, so a
/// search costs memory in proportion to what it explores, not to the state space (a 3D
/// search over a 10^8-cell map has 10^9 states; a short query touches a few pages of them).
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    pages: Vec<Option<Box<[Node]>>>,
    states: usize,
    generation: u32,
    pub open: BinaryHeap<Open>,
}

impl Scratch {
    /// Starts a new search over `n` states.
    pub fn begin(&mut self, n: usize) {
        if self.states != n {
            self.pages.clear();
            self.pages.resize_with(n.div_ceil(PAGE), || None);
            self.states = n;
            self.generation = 0;
        }
        self.generation += 1;
        if self.generation >= u32::MAX / 2 {
            for page in self.pages.iter_mut().flatten() {
                page.iter_mut().for_each(|n| n.mark = 0);
            }
            self.generation = 1;
        }
        self.open.clear();
    }

    #[inline]
    fn node(&self, s: usize) -> &Node {
        match &self.pages[s >> PAGE_BITS] {
            Some(page) => &page[s & (PAGE - 1)],
            None => &UNREACHED,
        }
    }

    #[inline]
    fn node_mut(&mut self, s: usize) -> &mut Node {
        let page = self.pages[s >> PAGE_BITS]
            .get_or_insert_with(|| vec![UNREACHED; PAGE].into_boxed_slice());
        &mut page[s & (PAGE - 1)]
    }

    #[inline]
    pub fn g(&self, s: usize) -> f64 {
        let n = self.node(s);
        if n.mark >> 1 == self.generation {
            n.g
        } else {
            f64::INFINITY
        }
    }

    #[inline]
    pub fn parent(&self, s: usize) -> u32 {
        self.node(s).parent
    }

    /// Records a better path to `s`; an already closed state stays closed.
    #[inline]
    pub fn set(&mut self, s: usize, g: f64, parent: u32) {
        let gen = self.generation;
        let n = self.node_mut(s);
        if n.mark >> 1 != gen {
            n.mark = gen << 1;
        }
        n.g = g;
        n.parent = parent;
    }

    #[inline]
    pub fn is_closed(&self, s: usize) -> bool {
        self.node(s).mark == (self.generation << 1) | 1
    }

    #[inline]
    pub fn close(&mut self, s: usize) {
        self.node_mut(s).mark = (self.generation << 1) | 1;
    }

    #[inline]
    pub fn reopen(&mut self, s: usize) {
        self.node_mut(s).mark = self.generation << 1;
    }

    /// Bytes of nodes allocated so far.
    #[cfg(test)]
    pub fn allocated_bytes(&self) -> usize {
        self.pages.iter().flatten().count() * PAGE * std::mem::size_of::<Node>()
    }
}

/// The cells of the path ending at state `last`, start first. A state is
/// `cell_index * slots + slot`; consecutive states in one cell (turning in place) give one cell.
pub(crate) fn trace(sc: &Scratch, last: u32, slots: usize, width: usize) -> Vec<crate::map::Cell> {
    let mut cells: Vec<crate::map::Cell> = Vec::new();
    let mut s = last;
    while s != u32::MAX {
        let ci = s as usize / slots;
        let c = ((ci % width) as i32, (ci / width) as i32);
        if cells.last() != Some(&c) {
            cells.push(c);
        }
        s = sc.parent(s as usize);
    }
    cells.reverse();
    cells
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_huge_state_space_costs_only_what_is_touched() {
        let mut sc = Scratch::default();
        sc.begin(2_000_000_000);
        assert!(sc.allocated_bytes() == 0);
        assert_eq!(sc.g(1_999_999_999), f64::INFINITY);
        sc.set(1_999_999_999, 2.5, 7);
        sc.set(5, 1.0, u32::MAX);
        assert_eq!(sc.g(1_999_999_999), 2.5);
        assert_eq!(sc.parent(1_999_999_999), 7);
        assert!(sc.allocated_bytes() <= 2 * PAGE * 16);
        sc.begin(2_000_000_000);
        assert_eq!(sc.g(1_999_999_999), f64::INFINITY, "a new search forgets");
    }
}
