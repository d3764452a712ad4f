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

/// Passes over the log for the mapping figure.
pub const MAPPING_PASSES: usize = 5;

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
    /// Mean time to integrate one scan into the map, us (the median of
    /// [`MAPPING_PASSES`] passes over the log).
    pub mapping_us_per_scan: f64,
    /// The sensor models' inner loop (`Plain`, `Avx2`, `Neon`: see `slam::mcl::beams`).
    pub lanes: String,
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
    // The map from the reference poses, timing each scan's update; the median of a few
    // passes over the log (one pass is over in tens of milliseconds).
    let mut passes = Vec::new();
    let mut mapped = 0;
    let mut mapper = None;
    for _ in 0..MAPPING_PASSES {
        let mut m = Mapper::new(
            MappingConfig::default(),
            (reference[0].pose.x, reference[0].pose.y),
        );
        let mut mapping_s = 0.0;
        mapped = 0;
        for s in &scans {
            let (t0, t1) = s.span_us();
            let (Some(a), Some(b)) = (pose_at(&reference, t0), pose_at(&reference, t1)) else {
                continue;
            };
            let start = Instant::now();
            m.update(s, &a, &b);
            mapping_s += start.elapsed().as_secs_f64();
            mapped += 1;
        }
        passes.push(mapping_s * 1e6 / mapped.max(1) as f64);
        mapper = Some(m);
    }
    let mapper = mapper?;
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
    let mut lanes = String::new();
    for kind in [SensorKind::LikelihoodField, SensorKind::Endpoint] {
        let sensor = SensorConfig {
            kind,
            ..SensorConfig::default()
        };
        let map = ScoreMap::new(&mapper.grid, &sensor);
        lanes = format!("{:?}", map.lanes());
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
        mapping_us_per_scan: crate::stats::middle(&passes),
        lanes,
        scans_mapped: mapped,
    })
}
