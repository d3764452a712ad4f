//! Where commands write, checked before anything is written: never through a symbolic link,
//! never over a device, a FIFO or a folder, never two outputs to one file, and never over a
//! file the user did not ask to replace (`--force`).
//!
//! Files are written whole to a temporary name beside the target and renamed over it, so a
//! failed write leaves the old file as it was, and a link in the target's place is replaced
//! by the rename, never followed.
// The planned outputs are the simulator's commands' (`sim world`, `sim record`, `sim serve`).
#![cfg_attr(not(feature = "sim"), allow(dead_code))]

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

/// The files one command will write.
#[derive(Debug, Default)]
pub struct Outputs {
    force: bool,
    planned: Vec<(PathBuf, PathBuf)>,
}

/// `path` made absolute with its folder resolved (the file itself may not exist yet), so
/// that two spellings of one file compare equal.
fn identity(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::canonicalize(&dir).unwrap_or(dir).join(name)
}

/// Refuses a target that is a link or not a regular file; says whether it exists.
fn check_target(path: &Path) -> Result<bool> {
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(e).with_context(|| format!("{}", path.display())),
        Ok(m) if m.file_type().is_symlink() => bail!(
            "{} is a symbolic link: not written through (remove it, or name another file)",
            path.display()
        ),
        Ok(m) if !m.is_file() => bail!(
            "{} is not a regular file (a device, a FIFO or a folder): not written",
            path.display()
        ),
        Ok(_) => Ok(true),
    }
}

impl Outputs {
    /// Outputs that may replace existing files only if `force`.
    pub fn new(force: bool) -> Self {
        Self {
            force,
            planned: Vec::new(),
        }
    }

    /// Adds `path` (named `what` in errors, e.g. `--truth`): refused if it is a link or not
    /// a regular file, if another output of this command is the same file, or if it exists
    /// and `--force` was not given.
    pub fn plan(&mut self, path: &Path, what: &str) -> Result<PathBuf> {
        let id = identity(path);
        if let Some((other, _)) = self.planned.iter().find(|(_, i)| *i == id) {
            bail!(
                "{what} {} is the same file as {}: two outputs cannot share one file",
                path.display(),
                other.display()
            );
        }
        if check_target(path)? && !self.force {
            bail!(
                "{what} {} exists: not replaced (give --force to replace it)",
                path.display()
            );
        }
        self.planned.push((path.to_path_buf(), id));
        Ok(path.to_path_buf())
    }
}

impl Outputs {
    /// Adds a device link's path (`sim serve --tty`): only refused if another output of
    /// this command is the same path (what may be at the path is the server's to check).
    pub fn plan_link(&mut self, path: &Path, what: &str) -> Result<()> {
        let id = identity(path);
        if let Some((other, _)) = self.planned.iter().find(|(_, i)| *i == id) {
            bail!(
                "{what} {} is the same path as {}: each device needs its own",
                path.display(),
                other.display()
            );
        }
        self.planned.push((path.to_path_buf(), id));
        Ok(())
    }
}

/// Writes `bytes` to `path` whole: to a new temporary file beside it, then renamed over it.
/// A link or anything but a regular file at `path` is refused.
pub fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    check_target(path)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let tmp = dir.join(format!(".{name}.botlab-{}.tmp", std::process::id()));
    let result = (|| {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        // Ours: made above with create_new.
        let _ = std::fs::remove_file(&tmp);
    }
    result.with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("botlab-output-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn two_spellings_of_one_file_are_one_output() {
        let d = dir("same");
        std::fs::create_dir_all(d.join("sub")).unwrap();
        let mut o = Outputs::new(true);
        o.plan(&d.join("a.mcap"), "--out").unwrap();
        let e = o.plan(&d.join("sub/../a.mcap"), "--truth").unwrap_err();
        assert!(e.to_string().contains("same file"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn an_existing_file_a_link_or_a_device_is_not_written() {
        let d = dir("exist");
        let mine = d.join("notes.map");
        std::fs::write(&mine, "precious").unwrap();
        let e = Outputs::new(false).plan(&mine, "--out").unwrap_err();
        assert!(e.to_string().contains("--force"), "{e}");
        Outputs::new(true).plan(&mine, "--out").unwrap();
        let link = d.join("link.json");
        std::os::unix::fs::symlink(&mine, &link).unwrap();
        assert!(Outputs::new(true).plan(&link, "--out").is_err());
        assert!(write(&link, b"x").is_err());
        assert!(Outputs::new(true)
            .plan(Path::new("/dev/null"), "--out")
            .is_err());
        assert_eq!(std::fs::read_to_string(&mine).unwrap(), "precious");
        write(&mine, b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&mine).unwrap(), "new");
        assert_eq!(
            std::fs::read_dir(&d).unwrap().count(),
            2,
            "no temporary left"
        );
        std::fs::remove_dir_all(&d).unwrap();
    }
}
