//! A rosbag2 directory's `metadata.yaml`: which storage its files are in and their order
//! (a recorder splitting by size or duration lists every file it wrote).

use std::path::{Path, PathBuf};

use serde::Deserialize;

/// The storage of a bag's files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Storage {
    /// MCAP (Jazzy's default).
    Mcap,
    /// SQLite, `.db3` (Humble's default).
    Sqlite3,
}

impl Storage {
    /// The storage a single file is in, by its extension (`.db3` SQLite, else MCAP).
    pub(super) fn of_file(path: &Path) -> Self {
        if path.extension().is_some_and(|e| e == "db3") {
            Storage::Sqlite3
        } else {
            Storage::Mcap
        }
    }
}

#[derive(Deserialize)]
struct MetadataFile {
    rosbag2_bagfile_information: BagfileInformation,
}

#[derive(Deserialize)]
struct BagfileInformation {
    storage_identifier: String,
    relative_file_paths: Vec<String>,
    #[serde(default)]
    compression_format: String,
}

/// The files of the bag in directory `dir`, in the order its metadata lists them, with
/// their storage; a problem names the file and what is wrong.
pub(super) fn bag_files(dir: &Path) -> Result<Vec<(PathBuf, Storage)>, String> {
    let path = dir.join("metadata.yaml");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let metadata: MetadataFile =
        serde_yaml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let info = metadata.rosbag2_bagfile_information;
    let storage = match info.storage_identifier.as_str() {
        "mcap" => Storage::Mcap,
        "sqlite3" => Storage::Sqlite3,
        other => {
            return Err(format!(
                "{}: storage_identifier {other:?} is neither \"mcap\" nor \"sqlite3\"",
                path.display()
            ));
        }
    };
    if !info.compression_format.is_empty() {
        // rosbag2's file compression wraps whole files (`.db3.zstd`); chunk compression
        // inside MCAP is read as usual.
        return Err(format!(
            "{}: compression_format {:?}: files compressed whole are not read (decompress them, or record with MCAP's chunk compression)",
            path.display(),
            info.compression_format
        ));
    }
    if info.relative_file_paths.is_empty() {
        return Err(format!("{}: relative_file_paths lists no file", path.display()));
    }
    Ok(info
        .relative_file_paths
        .iter()
        .map(|file| (dir.join(file), storage))
        .collect())
}
