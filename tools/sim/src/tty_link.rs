//! The stable path to the simulator's pseudo-terminal: a symlink that follows the device
//! across replugs, as udev's `/dev/serial/by-id/` links do.
//!
//! It only ever replaces or removes a symlink it may own: one that points at a
//! pseudo-terminal (`/dev/pts/N`, which is all the simulator makes), left by this run or by
//! an earlier run that was killed. Anything else at the path (a file, a directory, a
//! device, a symlink to elsewhere) is refused with an error that names it, and nothing is
//! touched. Temporary links are named after the process and removed on every failure.

use std::io;
use std::path::{Path, PathBuf};

/// Where pseudo-terminals live; only symlinks into it are ours to replace.
const PTS: &str = "/dev/pts/";

/// A symlink at a chosen path, pointing at the current pseudo-terminal.
#[derive(Debug)]
pub struct TtyLink {
    path: PathBuf,
    /// What this process last pointed it at (`None`: not in place).
    target: Option<PathBuf>,
}

/// Why a path may not hold the simulator's link.
fn refusal(path: &Path, what: &str) -> io::Error {
    io::Error::new(
        io::ErrorKind::AlreadyExists,
        format!(
            "{} is {what}; the simulator only replaces a symlink to a pseudo-terminal (choose another --link)",
            path.display()
        ),
    )
}

/// Whether `path` may be replaced: absent, or a symlink into `/dev/pts/`.
fn check_replaceable(path: &Path) -> io::Result<()> {
    let meta = match std::fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e),
    };
    let ft = meta.file_type();
    if ft.is_symlink() {
        let target = std::fs::read_link(path)?;
        if target.starts_with(PTS) {
            return Ok(());
        }
        return Err(refusal(path, &format!("a symlink to {}", target.display())));
    }
    let what = if ft.is_dir() {
        "a directory"
    } else if ft.is_file() {
        "a regular file"
    } else {
        "a device or special file"
    };
    Err(refusal(path, what))
}

impl TtyLink {
    /// Claims `path`: it must be absent or a symlink to a pseudo-terminal. Nothing is
    /// created until [`point_at`](Self::point_at).
    pub fn claim(path: &Path) -> io::Result<Self> {
        check_replaceable(path)?;
        Ok(Self {
            path: path.to_path_buf(),
            target: None,
        })
    }

    /// The link's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Points the link at `device` (atomically: a new symlink renamed over the old one).
    pub fn point_at(&mut self, device: &Path) -> io::Result<()> {
        // Checked again: something else may have been put there since.
        check_replaceable(&self.path)?;
        let mut tmp = self.path.as_os_str().to_owned();
        tmp.push(format!(".botlab-tmp.{}", std::process::id()));
        let tmp = PathBuf::from(tmp);
        // A leftover of this very process id is ours; anything else there is not touched.
        if std::fs::read_link(&tmp).is_ok_and(|t| t.starts_with(PTS)) {
            let _ = std::fs::remove_file(&tmp);
        }
        std::os::unix::fs::symlink(device, &tmp)?;
        if let Err(e) = std::fs::rename(&tmp, &self.path) {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
        self.target = Some(device.to_path_buf());
        Ok(())
    }

    /// Removes the link if it is still the one this process made.
    pub fn remove(&mut self) {
        if let Some(t) = self.target.take() {
            if std::fs::read_link(&self.path).is_ok_and(|now| now == t) {
                let _ = std::fs::remove_file(&self.path);
            }
        }
    }
}

impl Drop for TtyLink {
    fn drop(&mut self) {
        self.remove();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("botlab-ttylink-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn leftovers(d: &Path) -> Vec<String> {
        std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains("botlab-tmp"))
            .collect()
    }

    #[test]
    fn serve_link_over_a_regular_file_is_refused_and_the_file_kept() {
        let d = dir("file");
        let p = d.join("maze.map");
        std::fs::write(&p, "precious").unwrap();
        let e = TtyLink::claim(&p).unwrap_err();
        assert!(e.to_string().contains("a regular file"), "{e}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "precious");
        assert!(leftovers(&d).is_empty());
    }

    #[test]
    fn serve_link_over_a_device_a_directory_or_a_foreign_symlink_is_refused() {
        let e = TtyLink::claim(Path::new("/dev/null")).unwrap_err();
        assert!(e.to_string().contains("device"), "{e}");
        assert!(Path::new("/dev/null").exists());
        let d = dir("other");
        assert!(TtyLink::claim(&d).is_err());
        let l = d.join("mine");
        std::os::unix::fs::symlink("/etc/hostname", &l).unwrap();
        let e = TtyLink::claim(&l).unwrap_err();
        assert!(e.to_string().contains("/etc/hostname"), "{e}");
        assert_eq!(std::fs::read_link(&l).unwrap(), Path::new("/etc/hostname"));
    }

    #[test]
    fn a_stale_pty_link_is_replaced_and_removed_on_drop() {
        let d = dir("stale");
        let l = d.join("tty");
        std::os::unix::fs::symlink("/dev/pts/999", &l).unwrap();
        let mut link = TtyLink::claim(&l).unwrap();
        link.point_at(Path::new("/dev/pts/998")).unwrap();
        assert_eq!(std::fs::read_link(&l).unwrap(), Path::new("/dev/pts/998"));
        link.point_at(Path::new("/dev/pts/997")).unwrap();
        assert!(leftovers(&d).is_empty());
        drop(link);
        assert!(std::fs::symlink_metadata(&l).is_err());
    }

    #[test]
    fn a_file_put_in_its_place_meanwhile_is_not_removed_or_replaced() {
        let d = dir("meanwhile");
        let l = d.join("tty");
        let mut link = TtyLink::claim(&l).unwrap();
        link.point_at(Path::new("/dev/pts/998")).unwrap();
        std::fs::remove_file(&l).unwrap();
        std::fs::write(&l, "user data").unwrap();
        assert!(link.point_at(Path::new("/dev/pts/997")).is_err());
        drop(link);
        assert_eq!(std::fs::read_to_string(&l).unwrap(), "user data");
        assert!(leftovers(&d).is_empty());
    }
}
