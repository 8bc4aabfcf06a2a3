//! The server's data directory, held by one server at a time: an exclusive lock on its
//! `LOCK` file (released by the operating system when the process ends, even by SIGKILL),
//! and the holder's process id written into it, so that a second server can say which
//! process holds the directory.

use std::fs::{self, File, OpenOptions};
use std::io::{self, Read, Seek, Write};
use std::path::{Path, PathBuf};

/// The data directory could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum DataDirError {
    /// Another process holds it.
    #[error(
        "data directory {path} is in use by another seamap-server ({holder}); stop it or choose another directory"
    )]
    Locked {
        /// The directory.
        path: PathBuf,
        /// What its lock file says of the holder, e.g. `pid 4242`.
        holder: String,
    },
    /// The operating system refused.
    #[error("data directory {path}: {source}")]
    Io {
        /// The directory or its lock file.
        path: PathBuf,
        /// What it said.
        source: io::Error,
    },
}

/// A data directory this process holds for as long as the value lives.
#[derive(Debug)]
pub struct DataDir {
    path: PathBuf,
    _lock: File,
}

impl DataDir {
    /// Creates the directory if it is missing and takes it, or says who holds it.
    pub fn open(path: &Path) -> Result<Self, DataDirError> {
        let io = |path: &Path| {
            let path = path.to_owned();
            move |source| DataDirError::Io { path, source }
        };
        fs::create_dir_all(path).map_err(io(path))?;
        let lock_path = path.join("LOCK");
        let mut lock = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&lock_path)
            .map_err(io(&lock_path))?;
        match lock.try_lock() {
            Ok(()) => {}
            Err(fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = lock.read_to_string(&mut holder);
                let holder = match holder.trim() {
                    "" => "process unknown".to_owned(),
                    text => text.to_owned(),
                };
                return Err(DataDirError::Locked {
                    path: path.to_owned(),
                    holder,
                });
            }
            Err(fs::TryLockError::Error(source)) => {
                return Err(DataDirError::Io {
                    path: lock_path,
                    source,
                });
            }
        }
        lock.set_len(0)
            .and_then(|()| lock.rewind())
            .and_then(|()| writeln!(lock, "pid {}", std::process::id()))
            .and_then(|()| lock.sync_all())
            .map_err(io(&lock_path))?;
        Ok(Self {
            path: path.to_owned(),
            _lock: lock,
        })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_holder_at_a_time_and_the_second_is_told_who() {
        let path = std::env::temp_dir().join(format!("seamap-data-dir-{}", std::process::id()));
        let _ = fs::remove_dir_all(&path);
        let held = DataDir::open(&path).unwrap();
        assert_eq!(held.path(), path);
        // A second open (another open file, as another process would have) is refused.
        match DataDir::open(&path) {
            Err(DataDirError::Locked { holder, .. }) => {
                assert_eq!(holder, format!("pid {}", std::process::id()));
            }
            other => panic!("{other:?}"),
        }
        drop(held);
        let again = DataDir::open(&path).expect("free once the holder is gone");
        drop(again);
        fs::remove_dir_all(&path).unwrap();
    }
}
