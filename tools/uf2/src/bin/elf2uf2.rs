//! `elf2uf2 FIRMWARE.elf [-o FIRMWARE.uf2]`: writes the UF2 for drag-and-drop flashing and
//! prints the image's flash and RAM use.

use std::path::PathBuf;

use anyhow::Context;
use botlab_uf2::{segments, to_uf2, usage, MemoryMap, BLOCK_LEN, RP2040_FAMILY_ID};
use clap::Parser;

/// ELF to UF2 for RP2040 boards.
#[derive(Parser)]
#[command(version)]
struct Args {
    /// The firmware ELF.
    elf: PathBuf,
    /// Where to write the UF2 (default: the ELF's path with `.uf2`).
    #[arg(short, long)]
    output: Option<PathBuf>,
}

fn main() {
    if let Err(e) = run() {
        eprintln!("elf2uf2: {e:#}");
        std::process::exit(1);
    }
}

fn run() -> anyhow::Result<()> {
    let args = Args::parse();
    let map = MemoryMap::RP2040;
    let bytes = std::fs::read(&args.elf).with_context(|| format!("{}", args.elf.display()))?;
    let segs = segments(&bytes).with_context(|| format!("{}", args.elf.display()))?;
    let uf2 =
        to_uf2(&segs, &map, RP2040_FAMILY_ID).with_context(|| format!("{}", args.elf.display()))?;
    let out = args
        .output
        .unwrap_or_else(|| args.elf.with_extension("uf2"));
    std::fs::write(&out, &uf2).with_context(|| format!("writing {}", out.display()))?;
    let u = usage(&segs, &map);
    println!(
        "wrote {} ({} blocks); flash {} bytes ({:.1} % of {} KiB), static RAM {} bytes ({:.1} % of {} KiB)",
        out.display(),
        uf2.len() / BLOCK_LEN,
        u.flash,
        100.0 * f64::from(u.flash) / f64::from(map.flash.1),
        map.flash.1 / 1024,
        u.ram,
        100.0 * f64::from(u.ram) / f64::from(map.ram.1),
        map.ram.1 / 1024,
    );
    Ok(())
}
