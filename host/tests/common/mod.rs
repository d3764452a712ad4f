//! What the integration tests share.

use std::path::PathBuf;

/// The data directory (`BOTLAB_DATA`, else `../shared/data` beside the project) when it
/// holds every folder in `needs`. Otherwise the test skips, and says so; under CI it
/// fails instead, because there the data tests must not skip.
pub fn data_dir(needs: &[&str]) -> Option<PathBuf> {
    let dir: PathBuf = std::env::var_os("BOTLAB_DATA")
        .map(Into::into)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data").into());
    if needs.iter().all(|n| dir.join(n).is_dir()) {
        Some(dir)
    } else if std::env::var_os("CI").is_some() {
        panic!(
            "BOTLAB_DATA ({}) lacks one of {needs:?}, and under CI the data tests must not skip",
            dir.display()
        );
    } else {
        eprintln!(
            "SKIPPED: no BotLab data at {} (set BOTLAB_DATA)",
            dir.display()
        );
        None
    }
}
