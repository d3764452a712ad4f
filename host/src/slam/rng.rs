//! The host's seeded random numbers: the simulator's generator, so one seed means one run
//! across host and simulator alike.

pub use botlab_sim::rng::Rng;
