//! Submaps: a likelihood field built from the hits of a run of scans (three widths of it),
//! in the frame of the submap's first node.

use super::field::Field;
use super::matcher::{refine, Match};
use crate::geometry::Pose;

/// A submap.
#[derive(Debug, Clone)]
pub struct Submap {
    /// The node whose pose is this submap's frame.
    pub anchor: usize,
    /// The field, in the anchor's frame.
    pub field: Field,
    /// The same hits under a wider Gaussian: its basin reaches a pose further off, so
    /// refinement starts on it and ends on `field`.
    pub wide: Field,
    /// Between the two.
    pub mid: Field,
    /// Nodes inserted.
    pub nodes: usize,
    /// No more scans go in; loop closure may search it.
    pub finished: bool,
    /// The mean of the inserted nodes' positions, in the anchor's frame.
    pub centre: (f64, f64),
}

impl Submap {
    /// A new submap framed by node `anchor`.
    pub fn new(anchor: usize, resolution: f64) -> Self {
        Self {
            anchor,
            field: Field::new(resolution, (0.0, 0.0)),
            wide: Field::new(resolution, (0.0, 0.0)),
            mid: Field::new(resolution, (0.0, 0.0)),
            nodes: 0,
            finished: false,
            centre: (0.0, 0.0),
        }
    }

    /// Inserts the hits of a scan taken at `pose` (in the submap's frame; `points` in the
    /// robot's frame) into the narrow and the wide field (`sigma`).
    pub fn insert(
        &mut self,
        pose: &Pose,
        points: &[(f32, f32)],
        sigma: (f64, f64, f64),
        max_cells: usize,
    ) {
        let hits: Vec<(f64, f64)> = points
            .iter()
            .map(|&(x, y)| {
                let p = pose.compose(&Pose::new(f64::from(x), f64::from(y), 0.0));
                (p.x, p.y)
            })
            .collect();
        self.field.add_hits(&hits, sigma.0, max_cells);
        self.wide.add_hits(&hits, sigma.1, max_cells);
        self.mid.add_hits(&hits, sigma.2, max_cells);
        let n = self.nodes as f64;
        self.centre = (
            (self.centre.0 * n + pose.x) / (n + 1.0),
            (self.centre.1 * n + pose.y) / (n + 1.0),
        );
        self.nodes += 1;
    }

    /// Takes no more scans, so that loop closure may search it; its fields keep only their
    /// nonzero tiles ([`Field::compact`]).
    pub fn finish(&mut self) {
        self.finished = true;
        self.field.compact();
        self.wide.compact();
        self.mid.compact();
    }

    /// Refines a match of `points` at `start` (this submap's frame) on the wide, then the
    /// middle, then the narrow field, each basin catching the pose the one before left;
    /// `target` and `prior` as in [`refine`].
    pub fn refine(
        &self,
        points: &[(f64, f64)],
        start: &Pose,
        target: &Pose,
        prior: (f64, f64),
    ) -> Match {
        let wide = refine(&self.wide, points, start, target, prior).pose;
        let mid = refine(&self.mid, points, &wide, target, prior).pose;
        refine(&self.field, points, &mid, target, prior)
    }
}
