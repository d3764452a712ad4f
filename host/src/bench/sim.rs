//! How fast the simulator runs: simulated seconds per wall second, with and without the
//! lidar, the mock MCU running the firmware core at 500 Hz and the robot driving a circle.

use std::time::Instant;

use botlab_protocol::{handshake, HostMsg, Twist};
use botlab_sim::{Sim, SimConfig, World};

/// One measurement.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SimSpeed {
    /// Whether the lidar ran.
    pub lidar: bool,
    /// Simulated seconds.
    pub sim_s: f64,
    /// Wall seconds.
    pub wall_s: f64,
    /// Simulated seconds per wall second.
    pub speedup: f64,
    /// Scans produced.
    pub scans: usize,
}

/// The results.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SimBench {
    /// The world.
    pub world: String,
    /// With the lidar on, and off.
    pub runs: Vec<SimSpeed>,
}

/// Runs `sim_s` simulated seconds in `world` with the lidar on and off.
pub fn run(world: &World, sim_s: f64, seed: u64) -> SimBench {
    let runs = [true, false]
        .into_iter()
        .map(|lidar| {
            let mut config = SimConfig {
                seed,
                ..SimConfig::default()
            };
            if !lidar {
                config.lidar = None;
            }
            let mut sim = Sim::new(world.clone(), config);
            sim.command(&HostMsg::Hello(handshake::host_hello()));
            let drive = HostMsg::Twist(Twist {
                v_m_s: 0.15,
                omega_rad_s: 0.6,
            });
            let end = (sim_s * 1e6) as u64;
            let mut scans = 0;
            let start = Instant::now();
            while sim.time_us() < end {
                sim.command(&drive);
                let t = sim.time_us() + 100_000;
                sim.run_until(t);
                let _ = sim.take_tx();
                scans += sim.take_scans().len();
            }
            let wall_s = start.elapsed().as_secs_f64();
            let sim_s = sim.time_us() as f64 * 1e-6;
            SimSpeed {
                lidar,
                sim_s,
                wall_s,
                speedup: sim_s / wall_s,
                scans,
            }
        })
        .collect();
    SimBench {
        world: world.name.clone(),
        runs,
    }
}
