//! `botlab bench ...`

use std::process::ExitCode;

use anyhow::Result;
use clap::Subcommand;

use botlab::bench;

#[derive(Subcommand)]
pub enum BenchCmd {
    /// Encode + decode time and wire size of a Telemetry frame.
    Protocol {
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// Timing samples (each of 10,000 frames).
        #[arg(long, default_value_t = 30)]
        samples: usize,
    },
}

pub fn run(cmd: BenchCmd) -> Result<ExitCode> {
    match cmd {
        BenchCmd::Protocol { json, samples } => {
            let r = bench::protocol::run(samples.max(1));
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                println!(
                    "Telemetry frame: {} bytes typical, {} bytes at most",
                    r.telemetry_frame_bytes, r.telemetry_frame_max_bytes
                );
                println!(
                    "encode: median {:.0} ns (min {:.0}, max {:.0}); decode: median {:.0} ns (min {:.0}, max {:.0})",
                    r.encode_ns.median, r.encode_ns.min, r.encode_ns.max,
                    r.decode_ns.median, r.decode_ns.min, r.decode_ns.max
                );
                for s in &r.uart_share {
                    println!(
                        "{} Hz telemetry at {:>7} baud (8N1): {:5.1} % of the link",
                        r.rate_hz,
                        s.baud,
                        s.share * 100.0
                    );
                }
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
