//! MCL and mapping speed on a real scan (TABLE VI style): one filter update (action model,
//! sensor model, estimate, resampling) for 100 to 5000 particles, and one mapping update per
//! scan over a whole log.

use std::time::Instant;

use crate::geometry::pose_at;
use crate::logs::Log;
use crate::rng::Rng;
use crate::slam::mcl::{
    FilterConfig, Motion, ParticleFilter, PreparedScan, ScoreMap, SensorConfig, SensorKind,
};
use crate::slam::scan::deskewed_endpoints;
use crate::slam::{Mapper, MappingConfig, Pose, Stamped};

/// One row.
#[derive(Debug, Clone, serde::Serialize)]
pub struct McLRow {
    /// Particles.
    pub particles: usize,
    /// Beams scored per particle.
    pub beams: usize,
    /// Sensor model.
    pub sensor: String,
    /// Median time of one update, ms.
    pub update_ms: f64,
}

/// The results.
#[derive(Debug, Clone, serde::Serialize)]
pub struct McLBench {
    /// Filter updates.
    pub mcl: Vec<McLRow>,
    /// Mean time to integrate one scan into the map, us.
    pub mapping_us_per_scan: f64,
    /// Scans mapped.
    pub scans_mapped: usize,
}

/// Runs on `log` (which needs scans and a reference trajectory).
pub fn run(log: &Log, counts: &[usize], repeats: usize) -> Option<McLBench> {
    let reference: Vec<Stamped> = log.reference();
    let odometry = log.odometry();
    let scans: Vec<_> = log.scans().collect();
    if reference.is_empty() || scans.is_empty() {
        return None;
    }
    // The map from the reference poses, timing each scan's update.
    let mut mapper = Mapper::new(
        MappingConfig::default(),
        (reference[0].pose.x, reference[0].pose.y),
    );
    let mut mapping_s = 0.0;
    let mut mapped = 0;
    for s in &scans {
        let (t0, t1) = s.span_us();
        let (Some(a), Some(b)) = (pose_at(&reference, t0), pose_at(&reference, t1)) else {
            continue;
        };
        let start = Instant::now();
        mapper.update(s, &a, &b);
        mapping_s += start.elapsed().as_secs_f64();
        mapped += 1;
    }
    // A scan from the middle of the log, deskewed by the odometry.
    let scan = scans[scans.len() / 2];
    let (t0, t1) = scan.span_us();
    let (o0, o1) = (
        pose_at(&odometry, t0).unwrap_or_default(),
        pose_at(&odometry, t1).unwrap_or_default(),
    );
    let endpoints = deskewed_endpoints(scan, &o0, &o1, 0.15, 0.0);
    let at = pose_at(&reference, scan.t_us).unwrap_or_default();
    let motion = Motion::between(&Pose::default(), &Pose::new(0.02, 0.0, 0.01));
    let mut rows = Vec::new();
    for kind in [SensorKind::LikelihoodField, SensorKind::Endpoint] {
        let sensor = SensorConfig {
            kind,
            ..SensorConfig::default()
        };
        let map = ScoreMap::new(&mapper.grid, &sensor);
        let prepared = PreparedScan::new(&endpoints, (0.0, 0.0), &map, 1);
        for &n in counts {
            let mut rng = Rng::new(7);
            let cfg = FilterConfig {
                particles: n,
                initial_sigma: (0.05, 0.05),
                ..FilterConfig::default()
            };
            let mut f = ParticleFilter::new(cfg, at, &mut rng);
            let times: Vec<f64> = (0..repeats.max(1))
                .map(|_| {
                    let start = Instant::now();
                    f.predict(&motion, &mut rng);
                    f.correct(&map, &prepared, &mut rng);
                    start.elapsed().as_secs_f64() * 1e3
                })
                .collect();
            rows.push(McLRow {
                particles: n,
                beams: prepared.len(),
                sensor: match kind {
                    SensorKind::LikelihoodField => "field".into(),
                    SensorKind::Endpoint => "endpoint".into(),
                },
                update_ms: crate::stats::middle(&times),
            });
        }
    }
    Some(McLBench {
        mcl: rows,
        mapping_us_per_scan: mapping_s * 1e6 / mapped.max(1) as f64,
        scans_mapped: mapped,
    })
}
