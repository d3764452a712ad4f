//! The whole SLAM system over a stream of log events, in one of four modes:
//!
//! - `map`: poses given (the log's reference pose), mapping only;
//! - `localize`: the map given, MCL only;
//! - `full`: MCL against the map built so far, then mapping with the estimate;
//! - `odometry`: the odometry alone (the action model's mean), for comparison.
//!
//! Deterministic: the same events, configuration and seed give the same trajectory.

use botlab_map::OccupancyGrid;

use super::Input as Event;

use super::home::{HomeConfig, HomeFix, HomeView};
use super::mapping::{Mapper, MappingConfig};
use super::mcl::{
    FilterConfig, Motion, ParticleFilter, PreparedScan, ScoreMap, SensorConfig, SensorKind,
};
use super::scan::{deskewed_endpoints, span_poses, LaserScan};
use super::scan_match::{search, ScanMatchConfig};
use crate::geometry::{pose_at, Pose, Stamped};
use crate::rng::Rng;

/// The mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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

/// Global localisation (report section II-B2f): when the filter is lost, spread particles
/// over the map's free space, shrink the cloud as it converges (KLD-sampling, Fox 2003, as
/// in AMCL), and resume mapping once a single cluster remains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlobalConfig {
    /// Lost: the best particle scores below this for `lost_after` updates in a row; `None`
    /// never declares the robot lost.
    pub lost_below: Option<f32>,
    /// Updates in a row.
    pub lost_after: usize,
    /// Particles spread at the start (the most KLD-sampling may use).
    pub max_particles: usize,
    /// The fewest particles while converging.
    pub min_particles: usize,
    /// KLD-sampling: bound on the error of the sampled distribution.
    pub kld_epsilon: f64,
    /// KLD-sampling: upper standard-normal quantile (2.33 for 99 %).
    pub kld_z: f64,
    /// KLD-sampling histogram bins: x/y size (m) and heading size (rad).
    pub bin: (f64, f64),
    /// Converged: this fraction of particles within `converge_radius_m` of the estimate.
    pub converge_fraction: f64,
    /// Converged: radius, m.
    pub converge_radius_m: f64,
}

impl Default for GlobalConfig {
    fn default() -> Self {
        Self {
            lost_below: None,
            lost_after: 3,
            max_particles: 20_000,
            min_particles: 500,
            kld_epsilon: 0.05,
            kld_z: 2.33,
            bin: (0.25, 0.25),
            converge_fraction: 0.9,
            converge_radius_m: 0.25,
        }
    }
}

/// Particles KLD-sampling asks for with `k` occupied bins.
fn kld_particles(k: usize, epsilon: f64, z: f64) -> usize {
    if k <= 1 {
        return 1;
    }
    let k1 = (k - 1) as f64;
    let a = 2.0 / (9.0 * k1);
    (k1 / (2.0 * epsilon) * (1.0 - a + a.sqrt() * z).powi(3)).ceil() as usize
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
    /// Global localisation.
    pub global: GlobalConfig,
    /// The view from home (`full` mode), which finds the start again when the robot comes
    /// back; `None` keeps no view.
    pub home: Option<HomeConfig>,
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
            global: GlobalConfig::default(),
            home: Some(HomeConfig::default()),
            seed: 1,
        }
    }
}

impl SlamConfig {
    /// The defaults tuned for a sensor model: its lidar-odometry trigger (a perfect fit
    /// scores `s_hit` = 3 with the endpoint model, about 0 with the likelihood field) and how
    /// often the map's score table is rebuilt (the field's distance transform is the costly
    /// one).
    pub fn for_sensor(kind: SensorKind) -> Self {
        let mut c = Self::default();
        c.sensor.kind = kind;
        match kind {
            SensorKind::Endpoint => c.match_below_score = Some(2.0),
            SensorKind::LikelihoodField => {
                c.match_below_score = Some(-1.0);
                c.rebuild_every = 5;
            }
        }
        c
    }

    /// SLAM as the simulator's missions run it (`sim explore`, `sim drive-square`, the block
    /// tasks), with the likelihood field. Against [`SlamConfig::robot`]:
    /// - lidar odometry's score trigger is off (`match_below_score: None`): the simulated
    ///   wheels slip little and the filter alone keeps up; with the trigger on, the missions
    ///   lost seeds (the explore tuning of commit 27d2ef9, 10 of 10 seeds on the shipped
    ///   maze and the arena);
    /// - the field's table is rebuilt every 2 scans, not 5: a simulated run is short and its
    ///   map grows fast;
    /// - walls are taken as [`crate::slam::scan::SIM_SURFACE_DEPTH_M`] deep: the simulated
    ///   lidar's returns are exact, so a hit marks the cell behind the surface too (without
    ///   it the estimate leans 2-3 cm towards the walls in view).
    pub fn sim(seed: u64) -> Self {
        let mut c = Self {
            mode: Mode::Full,
            seed,
            ..Self::for_sensor(SensorKind::LikelihoodField)
        };
        c.match_below_score = None;
        c.rebuild_every = 2;
        c.mapping.surface_depth_m = crate::slam::scan::SIM_SURFACE_DEPTH_M;
        c
    }

    /// SLAM on the robot (`botlab run`) in `mode`: the likelihood field's tuned defaults
    /// ([`SlamConfig::for_sensor`]) as the real logs measured them (lidar odometry when the
    /// best particle scores below -1, the table rebuilt every 5 scans, surfaces 0 deep: a
    /// real lidar's noise spreads its returns, and the simulator's depth would cost accuracy,
    /// BotLab log 0.021 -> 0.032 m).
    pub fn robot(mode: Mode, seed: u64) -> Self {
        Self {
            mode,
            seed,
            ..Self::for_sensor(SensorKind::LikelihoodField)
        }
    }

    /// The score below which a filter using `kind` counts as lost, for
    /// [`GlobalConfig::lost_below`].
    pub fn lost_below_for(kind: SensorKind) -> f32 {
        match kind {
            SensorKind::Endpoint => 1.6,
            SensorKind::LikelihoodField => -0.7,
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
    /// Times the filter was declared lost and global localisation started.
    pub lost: usize,
    /// Times global localisation converged.
    pub relocalized: usize,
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
    lost_for: usize,
    global: bool,
    /// The pose the first scan was mapped at (the filter starts there).
    first_pose: Option<Pose>,
    home: Option<HomeView>,
    home_fix: Option<HomeFix>,
    /// One pose per processed scan, at the scan's own time.
    pub trajectory: Vec<Stamped>,
    /// What happened.
    pub stats: SlamStats,
    /// The best particle's score at each filter update: (scan time, score).
    pub scores: Vec<(i64, f32)>,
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
            lost_for: 0,
            global: false,
            first_pose: None,
            home: None,
            home_fix: None,
            trajectory: Vec::new(),
            stats: SlamStats::default(),
            scores: Vec::new(),
        }
    }

    /// The map (in `map` and `full` modes, the one built).
    pub fn map(&self) -> Option<&OccupancyGrid> {
        self.mapper.as_ref().map(|m| &m.grid)
    }

    /// An operator's "the robot is here" (ROS 2's `/initialpose`, RViz2's *2D Pose
    /// Estimate*): the particle filter starts again as its initial cloud around `pose`, and
    /// a global localisation under way ends. Refused before the filter has started (the
    /// first scan places the robot) and for a pose that is not finite.
    pub fn relocalize(&mut self, pose: Pose) -> Result<(), String> {
        if !(pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite()) {
            return Err(format!(
                "initial pose ({}, {}, {}): not finite",
                pose.x, pose.y, pose.theta
            ));
        }
        if self.filter.is_none() {
            return Err("initial pose: SLAM has not placed the robot yet (no scan)".into());
        }
        self.filter = Some(ParticleFilter::new(self.config.filter, pose, &mut self.rng));
        self.global = false;
        self.lost_for = 0;
        self.stats.relocalized += 1;
        Ok(())
    }

    /// Whether global localisation is running (mapping paused).
    pub fn is_relocalizing(&self) -> bool {
        self.global
    }

    /// The latest fix of the view from home: where the start is on the map now, as the
    /// scans of the start place it (`full` mode, near home, after a good match).
    pub fn home_fix(&self) -> Option<&HomeFix> {
        self.home_fix.as_ref()
    }

    /// The start on the map now: the mean of the view from home's latest fixes (see
    /// [`Slam::home_fix`]).
    pub fn home_in_map(&self) -> Option<Pose> {
        self.home.as_ref().and_then(HomeView::home)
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
        let t1 = scan.span_us().1;
        let mode = self.config.mode;
        if mode == Mode::Map {
            let Some((a, b)) = span_poses(&self.reference, scan) else {
                self.stats.skipped += 1;
                return;
            };
            let pose = pose_at(&self.reference, scan.t_us).unwrap_or(b);
            self.map_scan(scan, &a, &b);
            self.push(scan.t_us, pose);
            return;
        }
        let Some((o0, o1)) = span_poses(&self.odometry, scan) else {
            self.stats.skipped += 1;
            return;
        };
        // `start` is the pose at the first odometry sample (from the reference, when the log
        // has one): the robot may already have moved by the first scan.
        let first_odom = self.odometry[0];
        if self.odom_origin.is_none() {
            if let Some(p) = pose_at(&self.reference, first_odom.t_us) {
                self.start = Some(p);
            }
        }
        let start = self.start.unwrap_or_default();
        let origin = *self.odom_origin.get_or_insert(first_odom.pose);
        if mode == Mode::Odometry {
            let pose = start.compose(&origin.between(&o1));
            self.push(scan.t_us, pose);
            return;
        }
        let cfg = self.config;
        let deskew = || {
            deskewed_endpoints(
                scan,
                &o0,
                &o1,
                cfg.mapping.min_range_m,
                cfg.mapping.surface_depth_m,
            )
        };
        // Deskewed here only while the view from home takes scans (the robot still at its
        // start, where most scans are too still for an update), and then kept for it.
        let mut deskewed = None;
        if let (Mode::Full, Some(hc)) = (mode, cfg.home) {
            let view = self.home.get_or_insert_with(|| HomeView::new(hc, start));
            if view.is_open() {
                let moved = origin.between(&o1);
                let endpoints = deskewed.insert(deskew());
                view.offer(&moved, &start.compose(&moved), endpoints);
            }
        }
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
        let endpoints = deskewed.unwrap_or_else(deskew);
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
        let init = self
            .first_pose
            .unwrap_or_else(|| start.compose(&origin.between(&prev_odom)));
        let filter = self
            .filter
            .get_or_insert_with(|| ParticleFilter::new(cfg.filter, init, rng));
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
        if let Some(b) = best {
            self.scores.push((scan.t_us, b));
        }
        self.watch(best);
        if mode == Mode::Full && !self.global {
            if let Some(fix) = self
                .home
                .as_mut()
                .and_then(|v| v.locate(scan.t_us, &pose, &endpoints))
            {
                self.home_fix = Some(fix);
            }
            let d = o1.between(&o0);
            self.map_scan(scan, &pose.compose(&d), &pose);
        }
        self.push(scan.t_us, pose);
    }

    /// Declares the filter lost, runs KLD-sampling while relocalising, ends it on
    /// convergence.
    fn watch(&mut self, best: Option<f32>) {
        let g = self.config.global;
        let Some(threshold) = g.lost_below else {
            return;
        };
        if !self.global {
            if best.is_some_and(|b| b < threshold) {
                self.lost_for += 1;
            } else {
                self.lost_for = 0;
            }
            if self.lost_for >= g.lost_after {
                self.start_global();
            }
            return;
        }
        let Some(filter) = self.filter.as_mut() else {
            return;
        };
        let est = filter.estimate();
        let n = filter.particles.len();
        let near = filter
            .particles
            .iter()
            .filter(|p| p.distance(&est) <= g.converge_radius_m)
            .count();
        if near as f64 >= g.converge_fraction * n as f64
            && n <= 2 * g.min_particles.max(self.config.filter.particles)
        {
            filter.config.particles = self.config.filter.particles;
            self.global = false;
            self.lost_for = 0;
            self.stats.relocalized += 1;
            return;
        }
        // KLD-sampling: as many particles as the occupied histogram bins ask for.
        let mut bins = std::collections::HashSet::new();
        for p in &filter.particles {
            bins.insert((
                (p.x / g.bin.0).floor() as i64,
                (p.y / g.bin.0).floor() as i64,
                (p.theta / g.bin.1).floor() as i64,
            ));
        }
        filter.config.particles = kld_particles(bins.len(), g.kld_epsilon, g.kld_z)
            .clamp(g.min_particles, g.max_particles);
    }

    /// Spreads particles uniformly over the free cells of the map.
    fn start_global(&mut self) {
        let Some(grid) = self.mapper.as_ref().map(|m| &m.grid) else {
            return;
        };
        let free: Vec<(i32, i32)> = (0..grid.height as i32)
            .flat_map(|y| (0..grid.width as i32).map(move |x| (x, y)))
            .filter(|&c| grid.get(c) < 0)
            .collect();
        if free.is_empty() {
            return;
        }
        let g = self.config.global;
        let r = grid.resolution_m;
        let rng = &mut self.rng;
        let particles: Vec<Pose> = (0..g.max_particles)
            .map(|_| {
                let (cx, cy) = free[(rng.next_u64() % free.len() as u64) as usize];
                let (x, y) = grid.cell_center((cx, cy));
                Pose::new(
                    x + (rng.uniform() - 0.5) * r,
                    y + (rng.uniform() - 0.5) * r,
                    (rng.uniform() * 2.0 - 1.0) * std::f64::consts::PI,
                )
            })
            .collect();
        let mut cfg = self.config.filter;
        cfg.particles = g.max_particles;
        let est = self
            .filter
            .as_ref()
            .map(|f| f.estimate())
            .unwrap_or_default();
        self.filter = Some(ParticleFilter::from_particles(cfg, particles, est));
        self.global = true;
        self.stats.lost += 1;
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
