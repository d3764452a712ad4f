//! Calibrated parameters in a file, as the RP2040 keeps them in flash: the core's record
//! (magic, length, postcard, CRC), written to a temporary file beside it and renamed over it.
//!
//! A file that is there but is not such a record is someone else's: it is read as no
//! parameters and never written over.

use std::fs;
use std::io::{self, Write};
use std::path::PathBuf;

use botlab_firmware::params::{decode_record, encode_record, ParamStore, RECORD_MAX};
use botlab_protocol::Params;

/// The parameter file.
#[derive(Debug)]
pub struct FileStore {
    path: PathBuf,
    /// Whether `save` may replace the file (it is absent, empty or a record).
    ours: bool,
}

impl FileStore {
    /// The store at `path`; says on stderr when the file there is not one it may replace.
    pub fn new(path: PathBuf) -> Self {
        let ours = match fs::symlink_metadata(&path) {
            Err(e) if e.kind() == io::ErrorKind::NotFound => true,
            Err(_) => false,
            Ok(m) if !m.is_file() => false,
            Ok(m) if m.len() == 0 => true,
            Ok(m) if m.len() > RECORD_MAX as u64 => false,
            Ok(_) => fs::read(&path).is_ok_and(|b| decode_record(&b).is_some()),
        };
        if !ours {
            eprintln!(
                "note: {} is not a botlab parameter record: left as it is, and calibrated \
                 parameters will not be stored",
                path.display()
            );
        }
        Self { path, ours }
    }
}

impl ParamStore for FileStore {
    type Error = io::Error;

    fn load(&mut self) -> Option<Params> {
        let meta = fs::symlink_metadata(&self.path).ok()?;
        if !meta.is_file() || meta.len() > RECORD_MAX as u64 {
            return None;
        }
        decode_record(&fs::read(&self.path).ok()?)
    }

    fn save(&mut self, params: &Params) -> Result<(), Self::Error> {
        if !self.ours {
            return Ok(());
        }
        let mut buf = [0u8; RECORD_MAX];
        let n = encode_record(params, &mut buf);
        let name = self.path.file_name().unwrap_or_default().to_string_lossy();
        let tmp = self
            .path
            .with_file_name(format!(".{name}.{}.tmp", std::process::id()));
        let written = (|| {
            let mut f = fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&tmp)?;
            f.write_all(&buf[..n])?;
            f.sync_all()?;
            fs::rename(&tmp, &self.path)
        })();
        if written.is_err() {
            // Only a temporary file of ours, named after our pid.
            let _ = fs::remove_file(&tmp);
        }
        written.map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", self.path.display())))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("botlab-bb-store-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn parameters_survive_a_restart() {
        let d = dir("ok");
        let path = d.join("params.bin");
        let p = Params {
            wheel_base_m: 0.2,
            ..Params::default()
        };
        FileStore::new(path.clone()).save(&p).unwrap();
        assert_eq!(FileStore::new(path.clone()).load(), Some(p));
        assert_eq!(
            fs::read_dir(&d).unwrap().count(),
            1,
            "no temporary file is left"
        );
        fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_file_that_is_not_a_record_is_never_written_over() {
        let d = dir("foreign");
        let path = d.join("notes.txt");
        fs::write(&path, "my notes\n").unwrap();
        let mut s = FileStore::new(path.clone());
        assert_eq!(s.load(), None);
        s.save(&Params::default()).unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "my notes\n");
        fs::remove_dir_all(&d).unwrap();
    }
}
