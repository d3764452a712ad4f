//! README's examples, run as written: every ```sh block is handed to bash with `botlab` on the
//! `PATH` (this build's binary) from a folder beside `../shared`, as a reader runs them from
//! the clone. In blocks with `$ ` prompts only the prompted lines run (the rest is output).
//!
//! Left out, and why: lines that start `cargo` (the build and test commands: this *is* the
//! test run), blocks for a robot or a Pi (`sudo`, `ssh`, `scp`, `rustup`, `/etc/`,
//! `botlab run --config`, `journalctl`), which need hardware or a system to change, and the
//! RP2040 bench's (`tools/rp2040-bench`), which needs the clone's firmware build and npm
//! packages; `tests/rp2040.rs` runs that bench.
// They run the simulator (`botlab sim`, `botlab::runtime`'s simulated runs).
#![cfg(feature = "sim")]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

fn blocks(readme: &str) -> Vec<(usize, Vec<String>)> {
    let mut out = Vec::new();
    let mut cur: Option<(usize, Vec<String>)> = None;
    for (i, line) in readme.lines().enumerate() {
        match (&mut cur, line.trim_start()) {
            (None, l) if l.starts_with("```sh") => cur = Some((i + 1, Vec::new())),
            (Some(_), l) if l.starts_with("```") => out.extend(cur.take()),
            (Some((_, b)), _) => b.push(line.to_string()),
            _ => {}
        }
    }
    out
}

fn needs_a_robot(block: &[String]) -> bool {
    const MARKS: [&str; 8] = [
        "tools/rp2040-bench",
        "sudo",
        "ssh ",
        "scp ",
        "rustup",
        "/etc/",
        "journalctl",
        "botlab run ",
    ];
    block.iter().any(|l| MARKS.iter().any(|m| l.contains(m)))
}

fn script(block: &[String]) -> String {
    let prompted = block.iter().any(|l| l.starts_with("$ "));
    let lines: Vec<&str> = block
        .iter()
        .filter_map(|l| {
            if prompted {
                l.strip_prefix("$ ")
            } else {
                Some(l.as_str())
            }
        })
        .filter(|l| !l.trim_start().starts_with("cargo "))
        .collect();
    format!(
        "set -euo pipefail\n{}\nkill $(jobs -p) 2>/dev/null || true\nwait 2>/dev/null || true\n",
        lines.join("\n")
    )
}

#[test]
#[ignore = "three minutes of SLAM and simulation on the data sets, in a .ci/run step of its own: cargo test --workspace --test readme -- --ignored"]
fn every_command_of_the_readme_runs_as_written() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    // A folder beside ../shared, as the clone is.
    let tmp = std::env::temp_dir().join(format!("botlab-readme-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let (proj, bin) = (tmp.join("proj"), tmp.join("bin"));
    std::fs::create_dir_all(&proj).unwrap();
    std::fs::create_dir_all(&bin).unwrap();
    let data: PathBuf = std::env::var_os("BOTLAB_DATA")
        .map(Into::into)
        .unwrap_or_else(|| root.join("../shared/data"));
    assert!(
        data.is_dir(),
        "{}: no data sets here (set BOTLAB_DATA; see README)",
        data.display()
    );
    let shared = tmp.join("shared");
    std::fs::create_dir_all(&shared).unwrap();
    std::os::unix::fs::symlink(std::fs::canonicalize(&data).unwrap(), shared.join("data")).unwrap();
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_botlab"), bin.join("botlab")).unwrap();
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let runnable: Vec<(usize, String)> = blocks(&readme)
        .into_iter()
        .filter(|(line, block)| {
            let robot = needs_a_robot(block);
            if robot {
                println!("README.md:{line}: for a robot, not run");
            }
            !robot
        })
        .map(|(line, block)| (line, script(&block)))
        .filter(|(_, s)| s.contains("botlab"))
        .collect();
    // Two lanes, each block in its turn (the blocks share the folder but not their outputs,
    // ports or devices): most of them keep one core busy, and CI has two.
    let run_lane = |lane: Vec<(usize, String)>| {
        for (line, s) in lane {
            let t = Instant::now();
            let out = Command::new("bash")
                .arg("-c")
                .arg(&s)
                .current_dir(&proj)
                .env("PATH", &path)
                .env_remove("BOTLAB_DATA")
                .output()
                .unwrap();
            println!(
                "README.md:{line}: {} in {:.1} s",
                if out.status.success() { "ok" } else { "FAILED" },
                t.elapsed().as_secs_f64()
            );
            assert!(
                out.status.success(),
                "README.md:{line}: the block failed ({}):\n{s}\n--- stdout\n{}\n--- stderr\n{}",
                out.status,
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        }
    };
    let ran = runnable.len();
    let (a, b): (Vec<_>, Vec<_>) = runnable
        .into_iter()
        .enumerate()
        .partition(|(i, _)| i % 2 == 0);
    let strip = |v: Vec<(usize, (usize, String))>| v.into_iter().map(|(_, x)| x).collect();
    std::thread::scope(|scope| {
        let other = scope.spawn(|| run_lane(strip(b)));
        run_lane(strip(a));
        if let Err(e) = other.join() {
            std::panic::resume_unwind(e);
        }
    });
    assert!(ran >= 6, "only {ran} blocks ran");
    let _ = std::fs::remove_dir_all(&tmp);
}
