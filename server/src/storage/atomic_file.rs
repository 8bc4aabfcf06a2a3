//! Files replaced whole or not at all (manifests, snapshots): the new bytes go to a
//! temporary file beside the old one, which is flushed, renamed over it, and the directory
//! flushed, so that after a crash at any point the path holds either the old bytes or the
//! new ones, never a mixture.

use std::fs::{self, File};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// The temporary file a replacement of `path` writes first.
fn temporary(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_owned();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Replaces the file at `path` with `bytes`, atomically and durably.
pub fn replace(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let temporary = temporary(path);
    let mut file = File::create(&temporary)?;
    file.write_all(bytes)?;
    file.sync_all()?;
    drop(file);
    fs::rename(&temporary, path)?;
    File::open(dir)?.sync_all()
}

/// The file's bytes, `None` when it does not exist. A temporary file a crash left behind
/// is removed: its replacement never happened.
pub fn read(path: &Path) -> io::Result<Option<Vec<u8>>> {
    match fs::remove_file(temporary(path)) {
        Ok(()) => tracing::warn!(path = %path.display(), "removed an unfinished replacement"),
        Err(e) if e.kind() == io::ErrorKind::NotFound => {}
        Err(e) => return Err(e),
    }
    match fs::read(path) {
        Ok(bytes) => Ok(Some(bytes)),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_replacement_is_whole_and_a_crash_before_the_rename_keeps_the_old_bytes() {
        let dir = std::env::temp_dir().join(format!("seamap-atomic-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("MANIFEST");
        assert_eq!(read(&path).unwrap(), None);
        replace(&path, b"version 1").unwrap();
        replace(&path, b"version 2").unwrap();
        assert_eq!(read(&path).unwrap().as_deref(), Some(&b"version 2"[..]));
        // A crash while the next version was being written leaves its temporary file,
        // half written: the manifest still reads as version 2, and the leftover goes.
        fs::write(temporary(&path), b"vers").unwrap();
        assert_eq!(read(&path).unwrap().as_deref(), Some(&b"version 2"[..]));
        assert!(!temporary(&path).exists());
        fs::remove_dir_all(&dir).unwrap();
    }
}
