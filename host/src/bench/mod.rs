//! Benchmarks behind `botlab bench`: plain functions that measure and return figures, so the
//! binary only prints them.

#[cfg(feature = "sim")]
pub mod apriltag;
pub mod astar;
#[cfg(all(feature = "fleet", feature = "sim"))]
pub mod fleet;
pub mod lidar;
pub mod mcl;
pub mod protocol;
pub mod robot;
#[cfg(all(feature = "ros2", feature = "sim"))]
pub mod ros2;
#[cfg(feature = "sim")]
pub mod sim;

use std::time::Instant;

pub use crate::stats::Stats;

/// Runs `f` `iters` times per sample for `samples` samples and returns nanoseconds per call.
pub fn time_ns(samples: usize, iters: u32, mut f: impl FnMut()) -> Stats {
    let per: Vec<f64> = (0..samples)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..iters {
                f();
            }
            t.elapsed().as_nanos() as f64 / f64::from(iters)
        })
        .collect();
    Stats::of(&per)
}
