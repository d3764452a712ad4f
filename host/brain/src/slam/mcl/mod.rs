//! Monte Carlo localisation (report section II-B2), one piece per file: the action model,
//! the sensor models (their inner loops, plain and SIMD, in `beams`), resampling and the filter.

pub mod action;
pub mod beams;
pub mod filter;
pub mod resample;
pub mod sensor;

pub use action::{ActionConfig, Motion};
pub use filter::{FilterConfig, ParticleFilter};
pub use sensor::{PreparedScan, ScoreMap, SensorConfig, SensorKind};
