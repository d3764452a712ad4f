//! The whole SLAM system over a stream of log events, in one of four modes:
//!
//! - `map`: poses given (the log's reference pose), mapping only;
//! - `localize`: the map given, MCL only;
//! - `full`: MCL against the map built so far, then mapping with the estimate;
//! - `odometry`: the odometry alone (the action model's mean), for comparison.
//!
//! Deterministic: the same events, configuration and seed give the same trajectory.

use botlab_map::OccupancyGrid;

use crate::logs::Event;

use super::mapping::{Mapper, MappingConfig};
use super::mcl::{FilterConfig, Motion, ParticleFilter, PreparedScan, ScoreMap, SensorConfig};
use super::pose::{pose_at, Pose, Stamped};
use super::rng::Rng;
use super::scan::{deskewed_endpoints, LaserScan};
use super::scan_match::{search, ScanMatchConfig};

/// The mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Map from given poses.
    Map,
    /// Localise in a given map.
    Localize,
    /// Map and localise.
    Full,
    /// Odometry only.
    Odometry,
}

/// Everything SLAM is tuned by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlamConfig {
    /// The mode.
    pub mode: Mode,
    /// Mapping.
    pub mapping: MappingConfig,
    /// The particle filter.
    pub filter: FilterConfig,
    /// The sensor model.
    pub sensor: SensorConfig,
    /// Lidar odometry's window.
    pub scan_match: ScanMatchConfig,
    /// Lidar odometry runs when the best particle scores below this (mean log-likelihood:
    /// a perfect fit scores `s_hit` with the endpoint model, about 0 with the likelihood
    /// field); `None` turns the trigger off.
    pub match_below_score: Option<f32>,
    /// Lidar odometry runs when odometry claims more than this speed, m/s.
    pub max_speed_m_s: f64,
    /// Rebuild the sensor model's table from the growing map every this many scans.
    pub rebuild_every: usize,
    /// The filter and the map are updated only after this much motion since the last update
    /// (m, rad); in between, the pose follows the odometry (AMCL's `update_min_d/a`).
    pub update_min: (f64, f64),
    /// The seed.
    pub seed: u64,
}

impl Default for SlamConfig {
    fn default() -> Self {
        Self {
            mode: Mode::Full,
            mapping: MappingConfig::default(),
            filter: FilterConfig::default(),
            sensor: SensorConfig::default(),
            scan_match: ScanMatchConfig::default(),
            match_below_score: Some(2.0),
            max_speed_m_s: 2.0,
            rebuild_every: 1,
            update_min: (0.02, 0.02),
            seed: 1,
        }
    }
}

/// Counts of what happened.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct SlamStats {
    /// Scans processed.
    pub scans: usize,
    /// Scans skipped (no odometry or reference around them yet).
    pub skipped: usize,
    /// Times lidar odometry replaced the odometry.
    pub lidar_odometry: usize,
    /// Scans that came before enough motion for an update (the pose followed the odometry).
    pub still: usize,
}

/// The SLAM system.
pub struct Slam {
    /// Configuration.
    pub config: SlamConfig,
    mapper: Option<Mapper>,
    score_map: Option<ScoreMap>,
    filter: Option<ParticleFilter>,
    rng: Rng,
    odometry: Vec<Stamped>,
    reference: Vec<Stamped>,
    /// Odometry at the end of the last processed scan.
    last_odom: Option<(i64, Pose)>,
    start: Option<Pose>,
    odom_origin: Option<Pose>,
    since_rebuild: usize,
    /// One pose per processed scan, at the scan's own time.
    pub trajectory: Vec<Stamped>,
    /// What happened.
    pub stats: SlamStats,
}

impl Slam {
    /// A system; `map` is required for `localize` and continued in `full`.
    pub fn new(config: SlamConfig, map: Option<OccupancyGrid>, start: Option<Pose>) -> Self {
        let mapper = map.map(|g| Mapper::with_grid(config.mapping, g));
        let score_map = mapper
            .as_ref()
            .map(|m| ScoreMap::new(&m.grid, &config.sensor));
        Self {
            config,
            mapper,
            score_map,
            filter: None,
            rng: Rng::new(config.seed),
            odometry: Vec::new(),
            reference: Vec::new(),
            last_odom: None,
            start,
            odom_origin: None,
            since_rebuild: 0,
            trajectory: Vec::new(),
            stats: SlamStats::default(),
        }
    }

    /// The map (in `map` and `full` modes, the one built).
    pub fn map(&self) -> Option<&OccupancyGrid> {
        self.mapper.as_ref().map(|m| &m.grid)
    }

    /// The particles, for display.
    pub fn particles(&self) -> &[Pose] {
        self.filter.as_ref().map_or(&[], |f| &f.particles)
    }

    /// Feeds one event (in time order).
    pub fn process(&mut self, event: &Event) {
        match event {
            Event::Odometry(s) => self.odometry.push(*s),
            Event::Reference(s) => {
                self.reference.push(*s);
                if self.start.is_none() {
                    self.start = Some(s.pose);
                }
            }
            Event::Scan(scan) => self.scan(scan),
        }
    }

    fn scan(&mut self, scan: &LaserScan) {
        let (t0, t1) = scan.span_us();
        let mode = self.config.mode;
        if mode == Mode::Map {
            let (Some(a), Some(b)) = (pose_at(&self.reference, t0), pose_at(&self.reference, t1))
            else {
                self.stats.skipped += 1;
                return;
            };
            if self.reference.first().is_none_or(|r| r.t_us > t1) {
                self.stats.skipped += 1;
                return;
            }
            let pose = pose_at(&self.reference, scan.t_us).unwrap_or(b);
            self.map_scan(scan, &a, &b);
            self.push(scan.t_us, pose);
            return;
        }
        let (Some(o0), Some(o1)) = (pose_at(&self.odometry, t0), pose_at(&self.odometry, t1))
        else {
            self.stats.skipped += 1;
            return;
        };
        if self.odometry.first().is_none_or(|o| o.t_us > t1) {
            self.stats.skipped += 1;
            return;
        }
        let start = self.start.unwrap_or_default();
        let origin = *self.odom_origin.get_or_insert(o1);
        if mode == Mode::Odometry {
            let pose = start.compose(&origin.between(&o1));
            self.push(scan.t_us, pose);
            return;
        }
        let cfg = self.config;
        let (prev_t, prev_odom) = self.last_odom.unwrap_or((t1, o1));
        if let (Some(f), true) = (&self.filter, self.last_odom.is_some()) {
            let d = prev_odom.between(&o1);
            if d.x.hypot(d.y) < cfg.update_min.0 && d.theta.abs() < cfg.update_min.1 {
                // Not enough motion to learn anything new: follow the odometry.
                let pose = f.estimate().compose(&d);
                self.stats.still += 1;
                self.push(scan.t_us, pose);
                return;
            }
        }
        self.last_odom = Some((t1, o1));
        let endpoints = deskewed_endpoints(scan, &o0, &o1, cfg.mapping.min_range_m);
        // The first scan in full SLAM only starts the map.
        if self.score_map.is_none() {
            if mode == Mode::Full {
                let m = self
                    .mapper
                    .get_or_insert_with(|| Mapper::new(cfg.mapping, (start.x, start.y)));
                let d = o1.between(&o0);
                m.update(scan, &start.compose(&d), &start);
                self.score_map = Some(ScoreMap::new(&m.grid, &cfg.sensor));
                self.push(scan.t_us, start);
            } else {
                self.stats.skipped += 1;
            }
            return;
        }
        let rng = &mut self.rng;
        let filter = self
            .filter
            .get_or_insert_with(|| ParticleFilter::new(cfg.filter, start, rng));
        let Some(map) = self.score_map.as_ref() else {
            return;
        };
        let prepared = PreparedScan::new(
            &endpoints,
            (scan.sensor.x as f32, scan.sensor.y as f32),
            map,
            cfg.sensor.beam_stride,
        );
        let motion = Motion::between(&prev_odom, &o1);
        // Logs bunch scan times (4595 of Intel's 13631 scans come < 10 ms after the last),
        // so speed is judged over at least 0.1 s.
        let dt = ((t1 - prev_t) as f64 * 1e-6).max(0.1);
        let implausible = motion.ds.abs() / dt > cfg.max_speed_m_s;
        let before = filter.estimate();
        if implausible {
            // The odometry jumped (a glitch, or motion logged late after a gap): search
            // around the last estimate and around where the odometry says, keep the better
            // fit, and move the cloud (still around the last estimate) onto it.
            let prior = before.compose(&prev_odom.between(&o1));
            let stay = search(map, &prepared, &before, &cfg.scan_match);
            let go = search(map, &prepared, &prior, &cfg.scan_match);
            let best = if go.1 > stay.1 { go.0 } else { stay.0 };
            filter.shift(&before, &best);
            self.stats.lidar_odometry += 1;
        } else {
            filter.predict(&motion, &mut self.rng);
        }
        let best = filter.correct(map, &prepared, &mut self.rng);
        if !implausible
            && cfg
                .match_below_score
                .is_some_and(|t| best.is_some_and(|b| b < t))
        {
            let (m, s) = search(map, &prepared, &filter.estimate(), &cfg.scan_match);
            if best.is_some_and(|b| s > b) {
                filter.shift(&filter.estimate(), &m);
                filter.correct(map, &prepared, &mut self.rng);
                self.stats.lidar_odometry += 1;
            }
        }
        let pose = filter.estimate();
        if mode == Mode::Full {
            let d = o1.between(&o0);
            self.map_scan(scan, &pose.compose(&d), &pose);
        }
        self.push(scan.t_us, pose);
    }

    fn map_scan(&mut self, scan: &LaserScan, start: &Pose, end: &Pose) {
        let cfg = self.config;
        let m = self
            .mapper
            .get_or_insert_with(|| Mapper::new(cfg.mapping, (end.x, end.y)));
        m.update(scan, start, end);
        self.since_rebuild += 1;
        if self.since_rebuild >= cfg.rebuild_every.max(1) || self.score_map.is_none() {
            self.score_map = Some(ScoreMap::new(&m.grid, &cfg.sensor));
            self.since_rebuild = 0;
        }
    }

    fn push(&mut self, t_us: i64, pose: Pose) {
        self.stats.scans += 1;
        self.trajectory.push(Stamped { t_us, pose });
    }
}
