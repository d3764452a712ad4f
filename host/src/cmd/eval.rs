//! `botlab eval`: a trajectory against benchmark relations or a truth trajectory.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::Args;

use botlab::eval::{relations, truth};
use botlab::logs::tum;

#[derive(Args)]
pub struct EvalArgs {
    /// The trajectory (TUM).
    #[arg(long)]
    traj: PathBuf,
    /// Kuemmerle et al. relations (`t1 t2 x y z roll pitch yaw`).
    #[arg(long, conflicts_with = "truth")]
    relations: Option<PathBuf>,
    /// A truth trajectory (TUM).
    #[arg(long)]
    truth: Option<PathBuf>,
    /// How far a relation's time may be from a pose's, ms (0 to 100; the benchmark's files
    /// round times to 10 us).
    #[arg(long, default_value_t = relations::DEFAULT_TOLERANCE_US as f64 / 1000.0, value_parser = |s: &str| super::num::in_range(s, 0.0, 100.0))]
    tolerance_ms: f64,
    /// Interval of the relative pose error, s (above 0, at most a day).
    #[arg(long, default_value_t = 1.0, value_parser = super::num::seconds)]
    rpe_interval: f64,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

fn read(p: &std::path::Path) -> Result<String> {
    botlab::map::limits::read_text(p).with_context(|| format!("{}", p.display()))
}

pub fn run(a: EvalArgs) -> Result<ExitCode> {
    let traj =
        tum::read(&read(&a.traj)?, &a.traj.display().to_string()).map_err(anyhow::Error::msg)?;
    if traj.is_empty() {
        bail!("{}: no poses", a.traj.display());
    }
    if let Some(rp) = &a.relations {
        let rel =
            relations::read(&read(rp)?, &rp.display().to_string()).map_err(anyhow::Error::msg)?;
        let tolerance_us = (a.tolerance_ms * 1000.0).round() as i64;
        let r = relations::evaluate(&traj, &rel, tolerance_us);
        if r.relations_used == 0 {
            bail!(
                "none of the {} relations of {} match a pose time of {}",
                rel.len(),
                rp.display(),
                a.traj.display()
            );
        }
        if r.relations_missing > 0 {
            eprintln!(
                "botlab: warning: {} of the {} relations of {} have no pose of {} within {} ms; the figures are over the other {}",
                r.relations_missing,
                rel.len(),
                rp.display(),
                a.traj.display(),
                a.tolerance_ms,
                r.relations_used
            );
        }
        if r.relations_duplicate > 0 {
            eprintln!(
                "botlab: warning: {} relations of {} repeat an earlier one's two times: counted once",
                r.relations_duplicate,
                rp.display()
            );
        }
        // Figures over a few relations say little about the trajectory: fail below 95 %.
        let distinct = r.relations_used + r.relations_missing;
        let matched = r.relations_used as f64 / distinct.max(1) as f64;
        if a.json {
            println!("{}", serde_json::to_string_pretty(&r)?);
        } else {
            println!(
                "translational error {:.3} +- {:.3} m, rotational error {:.3} +- {:.3} rad over {} relations ({} missing)",
                r.translational_error_m.mean, r.translational_error_m.std, r.rotational_error_rad.mean, r.rotational_error_rad.std, r.relations_used, r.relations_missing
            );
        }
        if matched < 0.95 {
            eprintln!(
                "botlab: error: only {} of the {} relations ({:.1} %) matched a pose within {} ms (95 % needed); is it the right log, or do its times need a wider --tolerance-ms?",
                r.relations_used,
                distinct,
                matched * 100.0,
                a.tolerance_ms
            );
            return Ok(ExitCode::FAILURE);
        }
    } else if let Some(tp) = &a.truth {
        let t = tum::read(&read(tp)?, &tp.display().to_string()).map_err(anyhow::Error::msg)?;
        let r = truth::evaluate(&traj, &t, a.rpe_interval);
        if r.poses == 0 {
            bail!(
                "no pose of {} falls within the time span of {}",
                a.traj.display(),
                tp.display()
            );
        }
        // As for relations: figures over a sliver of the run say little. The poses scored
        // must be 95 % of the trajectory's, and span 95 % of the truth's time.
        // The time span of the poses given (`i64::MAX..i64::MIN` for none).
        let span = |v: &mut dyn Iterator<Item = i64>| {
            v.fold((i64::MAX, i64::MIN), |(lo, hi), t| (lo.min(t), hi.max(t)))
        };
        let (t0, t1) = span(&mut t.iter().map(|s| s.t_us));
        let (e0, e1) = span(
            &mut traj
                .iter()
                .map(|s| s.t_us)
                .filter(|t_us| (t0..=t1).contains(t_us)),
        );
        let of_traj = r.poses as f64 / traj.len() as f64;
        let of_truth = if t1 > t0 {
            (e1 - e0) as f64 / (t1 - t0) as f64
        } else {
            1.0
        };
        if a.json {
            println!("{}", serde_json::to_string_pretty(&r)?);
        } else {
            println!("ATE {:.4} m over {} poses", r.ate_m, r.poses);
            println!(
                "distance error (m): mean {:.4} sigma {:.4} min {:.4} max {:.4}",
                r.distance_error_m.mean,
                r.distance_error_m.std,
                r.distance_error_m.min,
                r.distance_error_m.max
            );
            println!(
                "angle error (rad):  mean {:.4} sigma {:.4} min {:.4} max {:.4}",
                r.angle_error_rad.mean,
                r.angle_error_rad.std,
                r.angle_error_rad.min,
                r.angle_error_rad.max
            );
            println!(
                "RPE over {} s: {:.4} m, {:.4} rad",
                r.rpe_interval_s, r.rpe_translation_m.mean, r.rpe_rotation_rad.mean
            );
        }
        if of_traj < 0.95 || of_truth < 0.95 {
            eprintln!(
                "botlab: error: only {} of the {} poses of {} ({:.1} %) were scored, spanning {:.1} % of the time of {} (95 % of each needed): is it the right truth?",
                r.poses,
                traj.len(),
                a.traj.display(),
                of_traj * 100.0,
                of_truth * 100.0,
                tp.display()
            );
            return Ok(ExitCode::FAILURE);
        }
    } else {
        bail!("give --relations FILE or --truth FILE");
    }
    Ok(ExitCode::SUCCESS)
}
