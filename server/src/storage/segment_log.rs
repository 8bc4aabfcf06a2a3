//! A write-ahead log on disk: framed records ([`record`](super::record)) in segment files
//! of bounded size, each named by the position (record number, from 0) of its first
//! record: `00000000000000000000.seg`, `00000000000000004096.seg`, ….
//!
//! Opening scans every segment: a damaged tail of the newest one (the write a crash
//! interrupted: a record cut short, or a last record whose checksum fails) is cut off
//! with a warning; damage anywhere else (a record with intact bytes after it, which a
//! crash cannot make: acknowledged records would be lost), or a gap between segments, is
//! refused, naming the file and offset. Nothing here panics on what it reads.

use std::fs::{self, File, OpenOptions};
use std::io::{self, BufReader, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::storage::record::{self, Damage, HEADER_BYTES, Next};

const SUFFIX: &str = "seg";

/// Why the log could not be opened, read or written.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The operating system refused.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What it said.
        source: io::Error,
    },
    /// A record that is not the log's last is damaged.
    #[error("{path}: damaged at byte {offset}: {damage}")]
    Damaged {
        /// The segment.
        path: PathBuf,
        /// Where the damaged record starts.
        offset: u64,
        /// What is wrong with it.
        damage: Damage,
    },
    /// A segment does not start where the one before it ends.
    #[error("{path}: starts at record {found}, but the segment before it ends at record {expected}")]
    Gap {
        /// The segment.
        path: PathBuf,
        /// Its first record, by its name.
        found: u64,
        /// Where the previous segment ended.
        expected: u64,
    },
}

fn io_error(path: &Path) -> impl FnOnce(io::Error) -> LogError + '_ {
    move |source| LogError::Io {
        path: path.to_owned(),
        source,
    }
}

/// A tail the opening cut off.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CutTail {
    /// The segment.
    pub path: PathBuf,
    /// Its new length, where the damaged record started.
    pub offset: u64,
    /// What was wrong.
    pub damage: Damage,
}

/// The log, open for appending.
#[derive(Debug)]
pub struct SegmentLog {
    dir: PathBuf,
    max_segment_bytes: u64,
    file: File,
    path: PathBuf,
    segment_bytes: u64,
    next: u64,
    /// A segment was created whose directory entry is not yet durable.
    dir_unsynced: bool,
}

impl SegmentLog {
    /// Opens (or creates) the log in `dir`; segments roll over past `max_segment_bytes`.
    /// Returns the log and the tail it cut, if any.
    pub fn open(dir: &Path, max_segment_bytes: u64) -> Result<(Self, Option<CutTail>), LogError> {
        fs::create_dir_all(dir).map_err(io_error(dir))?;
        let segments = segments(dir)?;
        let mut next = segments.first().map_or(0, |(start, _)| *start);
        let mut cut = None;
        for (i, (start, path)) in segments.iter().enumerate() {
            if *start != next {
                return Err(LogError::Gap {
                    path: path.clone(),
                    found: *start,
                    expected: next,
                });
            }
            let mut records = 0;
            let damage = read_segment(path, |_| records += 1)?;
            next += records;
            if let Some((offset, damage)) = damage {
                let tail = match damage {
                    Damage::Torn => true,
                    Damage::Checksum => ends_at(path, offset)?,
                    Damage::Length(_) => false,
                };
                if i + 1 < segments.len() || !tail {
                    return Err(LogError::Damaged {
                        path: path.clone(),
                        offset,
                        damage,
                    });
                }
                let file = OpenOptions::new()
                    .write(true)
                    .open(path)
                    .map_err(io_error(path))?;
                file.set_len(offset).map_err(io_error(path))?;
                file.sync_all().map_err(io_error(path))?;
                tracing::warn!(path = %path.display(), offset, %damage, "log tail cut");
                cut = Some(CutTail {
                    path: path.clone(),
                    offset,
                    damage,
                });
            }
        }
        let (path, dir_unsynced) = match segments.last() {
            Some((_, path)) => (path.clone(), false),
            None => (segment_path(dir, next), true),
        };
        let mut file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(io_error(&path))?;
        let segment_bytes = file.seek(SeekFrom::End(0)).map_err(io_error(&path))?;
        let log = Self {
            dir: dir.to_owned(),
            max_segment_bytes,
            file,
            path,
            segment_bytes,
            next,
            dir_unsynced,
        };
        Ok((log, cut))
    }

    /// The position the next record will have.
    pub fn next_position(&self) -> u64 {
        self.next
    }

    /// Appends one record (not yet durable: see [`Self::sync`]) and returns its position.
    /// A failed write is undone, so the log never holds half a record it reported.
    pub fn append(&mut self, payload: &[u8]) -> Result<u64, LogError> {
        let size = HEADER_BYTES + payload.len() as u64;
        if self.segment_bytes > 0 && self.segment_bytes + size > self.max_segment_bytes {
            self.roll_over()?;
        }
        let mut bytes = Vec::with_capacity(size as usize);
        record::encode(payload, &mut bytes);
        if let Err(source) = self.file.write_all(&bytes) {
            // Best effort: what was written of the record goes; the error is the write's.
            let _ = self.file.set_len(self.segment_bytes);
            return Err(LogError::Io {
                path: self.path.clone(),
                source,
            });
        }
        self.segment_bytes += size;
        self.next += 1;
        Ok(self.next - 1)
    }

    /// What an `fsync` of everything appended so far needs, to be done without holding
    /// the log (appends go on meanwhile): the newest segment's file, the position it
    /// covers and, once, the directory of a new segment. Older segments were flushed when
    /// the log rolled over from them.
    pub fn sync_point(&mut self) -> Result<SyncPoint, LogError> {
        let file = self.file.try_clone().map_err(io_error(&self.path))?;
        let dir = std::mem::take(&mut self.dir_unsynced).then(|| self.dir.clone());
        Ok(SyncPoint {
            file,
            path: self.path.clone(),
            dir,
            through: self.next,
        })
    }

    /// Makes every record appended so far durable (and the directory entry of a new
    /// segment).
    pub fn sync(&mut self) -> Result<(), LogError> {
        self.file.sync_data().map_err(io_error(&self.path))?;
        if self.dir_unsynced {
            File::open(&self.dir)
                .and_then(|d| d.sync_all())
                .map_err(io_error(&self.dir))?;
            self.dir_unsynced = false;
        }
        Ok(())
    }

    /// Deletes the segments that hold only records before `position` (a snapshot covers
    /// them); the newest segment always stays.
    pub fn remove_before(&mut self, position: u64) -> Result<usize, LogError> {
        let segments = segments(&self.dir)?;
        let mut removed = 0;
        for pair in segments.windows(2) {
            let ((_, path), (next_start, _)) = (&pair[0], &pair[1]);
            if *next_start <= position {
                fs::remove_file(path).map_err(io_error(path))?;
                removed += 1;
            }
        }
        if removed > 0 {
            File::open(&self.dir)
                .and_then(|d| d.sync_all())
                .map_err(io_error(&self.dir))?;
        }
        Ok(removed)
    }

    fn roll_over(&mut self) -> Result<(), LogError> {
        self.sync()?;
        let path = segment_path(&self.dir, self.next);
        self.file = OpenOptions::new()
            .create_new(true)
            .append(true)
            .open(&path)
            .map_err(io_error(&path))?;
        self.path = path;
        self.segment_bytes = 0;
        self.dir_unsynced = true;
        Ok(())
    }
}

/// An `fsync` to do (see [`SegmentLog::sync_point`]).
#[derive(Debug)]
pub struct SyncPoint {
    file: File,
    path: PathBuf,
    dir: Option<PathBuf>,
    through: u64,
}

impl SyncPoint {
    /// Flushes; afterwards every record before the returned position is durable.
    pub fn sync(self) -> Result<u64, LogError> {
        self.file.sync_data().map_err(io_error(&self.path))?;
        if let Some(dir) = &self.dir {
            File::open(dir)
                .and_then(|d| d.sync_all())
                .map_err(io_error(dir))?;
        }
        Ok(self.through)
    }
}

/// Every record of the log in `dir` from `position` on, in order, in memory (for tests;
/// the service reads with [`for_each_from`]).
#[cfg(test)]
pub(crate) fn read_from(dir: &Path, position: u64) -> Result<Vec<(u64, Vec<u8>)>, LogError> {
    let mut out = Vec::new();
    for_each_from(dir, position, |at, payload| out.push((at, payload)))?;
    Ok(out)
}

/// Hands every record of the log in `dir` from `position` on to `each`, in order, one
/// at a time (a long log is never all in memory).
pub fn for_each_from(dir: &Path, position: u64, mut each: impl FnMut(u64, Vec<u8>)) -> Result<(), LogError> {
    for (start, path) in segments(dir)? {
        let mut at = start;
        let damage = read_segment(&path, |payload| {
            if at >= position {
                each(at, payload);
            }
            at += 1;
        })?;
        if let Some((offset, damage)) = damage {
            return Err(LogError::Damaged { path, offset, damage });
        }
    }
    Ok(())
}

/// The position of the oldest record the log in `dir` still has (`None`: no segment).
pub fn first_position(dir: &Path) -> Result<Option<u64>, LogError> {
    Ok(segments(dir)?.first().map(|(start, _)| *start))
}

/// Whether the record at `offset` of a segment is its last: its length says it ends at
/// the end of the file.
fn ends_at(path: &Path, offset: u64) -> Result<bool, LogError> {
    let mut file = File::open(path).map_err(io_error(path))?;
    let size = file.metadata().map_err(io_error(path))?.len();
    let mut length = [0u8; 4];
    file.seek(SeekFrom::Start(offset))
        .and_then(|_| io::Read::read_exact(&mut file, &mut length))
        .map_err(io_error(path))?;
    Ok(offset + HEADER_BYTES + u64::from(u32::from_le_bytes(length)) >= size)
}

fn segment_path(dir: &Path, start: u64) -> PathBuf {
    dir.join(format!("{start:020}.{SUFFIX}"))
}

/// The segments in `dir` by first position; other files are ignored.
fn segments(dir: &Path) -> Result<Vec<(u64, PathBuf)>, LogError> {
    let mut out = Vec::new();
    for entry in fs::read_dir(dir).map_err(io_error(dir))? {
        let path = entry.map_err(io_error(dir))?.path();
        let start = path
            .extension()
            .filter(|e| *e == SUFFIX)
            .and_then(|_| path.file_stem()?.to_str()?.parse::<u64>().ok());
        if let Some(start) = start {
            out.push((start, path));
        }
    }
    out.sort();
    Ok(out)
}

/// Hands every intact record of a segment to `each`, in order; where the first
/// damaged record starts, and what is wrong with it, if the segment does not end cleanly.
fn read_segment(path: &Path, mut each: impl FnMut(Vec<u8>)) -> Result<Option<(u64, Damage)>, LogError> {
    let mut input = BufReader::new(File::open(path).map_err(io_error(path))?);
    let mut offset = 0;
    loop {
        match record::read(&mut input).map_err(io_error(path))? {
            Next::Record(payload) => {
                offset += HEADER_BYTES + payload.len() as u64;
                each(payload);
            }
            Next::End => return Ok(None),
            Next::Damaged(damage) => return Ok(Some((offset, damage))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fresh_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("seamap-log-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        dir
    }

    fn payload(k: u64) -> Vec<u8> {
        format!("item {k} ").repeat(1 + (k % 7) as usize).into_bytes()
    }

    /// A log of `n` records in segments of at most 256 bytes.
    fn written(name: &str, n: u64) -> PathBuf {
        let dir = fresh_dir(name);
        let (mut log, cut) = SegmentLog::open(&dir, 256).unwrap();
        assert_eq!(cut, None);
        for k in 0..n {
            assert_eq!(log.append(&payload(k)).unwrap(), k);
        }
        log.sync().unwrap();
        dir
    }

    fn expected(range: std::ops::Range<u64>) -> Vec<(u64, Vec<u8>)> {
        range.map(|k| (k, payload(k))).collect()
    }

    #[test]
    fn records_survive_reopening_across_segments_and_appends_continue() {
        let dir = written("reopen", 40);
        assert!(segments(&dir).unwrap().len() > 3, "rolled over");
        let (mut log, cut) = SegmentLog::open(&dir, 256).unwrap();
        assert_eq!((log.next_position(), cut), (40, None));
        assert_eq!(log.append(&payload(40)).unwrap(), 40);
        log.sync().unwrap();
        assert_eq!(read_from(&dir, 0).unwrap(), expected(0..41));
        assert_eq!(read_from(&dir, 37).unwrap(), expected(37..41));
        // Segments wholly before a snapshot's position go; what is after stays readable.
        assert!(log.remove_before(30).unwrap() > 0);
        let kept = read_from(&dir, 0).unwrap();
        assert!(kept.first().unwrap().0 <= 30 && kept.last().unwrap().0 == 40);
        assert_eq!(read_from(&dir, 30).unwrap(), expected(30..41));
        let (log, _) = SegmentLog::open(&dir, 256).unwrap();
        assert_eq!(log.next_position(), 41);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_torn_or_flipped_tail_is_cut_and_damage_elsewhere_is_refused() {
        let dir = written("damage", 40);
        let segs = segments(&dir).unwrap();
        let (last_start, last) = segs.last().unwrap().clone();
        // A crash inside the last record: it goes, everything before it stays.
        let len = fs::metadata(&last).unwrap().len();
        OpenOptions::new()
            .write(true)
            .open(&last)
            .unwrap()
            .set_len(len - 3)
            .unwrap();
        let (mut log, cut) = SegmentLog::open(&dir, 256).unwrap();
        let cut = cut.expect("the torn record is cut");
        assert_eq!((cut.path.clone(), cut.damage), (last.clone(), Damage::Torn));
        assert_eq!(log.next_position(), 39);
        assert_eq!(read_from(&dir, 0).unwrap(), expected(0..39));
        // Appending after the cut reuses the lost position.
        assert_eq!(log.append(&payload(39)).unwrap(), 39);
        log.sync().unwrap();
        assert_eq!(read_from(&dir, 0).unwrap(), expected(0..40));

        // A flipped byte in the last record: a write the crash interrupted, cut.
        let original_last = fs::read(&last).unwrap();
        let mut bytes = original_last.clone();
        *bytes.last_mut().unwrap() ^= 1;
        fs::write(&last, &bytes).unwrap();
        let (log, cut) = SegmentLog::open(&dir, 256).unwrap();
        assert_eq!(cut.unwrap().damage, Damage::Checksum);
        assert_eq!(log.next_position(), 39);
        drop(log);
        // A flipped byte in the last segment's first record, with intact records after
        // it: no crash does that, and cutting would lose them; refused.
        let mut bytes = original_last;
        bytes[HEADER_BYTES as usize + 1] ^= 1;
        fs::write(&last, &bytes).unwrap();
        match SegmentLog::open(&dir, 256) {
            Err(LogError::Damaged { path, offset, damage }) => {
                assert_eq!((&path, offset, damage), (&last, 0, Damage::Checksum));
            }
            other => panic!("{other:?}"),
        }
        let _ = last_start;

        // A flipped byte in an older segment: refused, naming the file and offset.
        let (_, first) = &segs[0];
        let original = fs::read(first).unwrap();
        let mut bytes = original.clone();
        let second_record = HEADER_BYTES as usize + payload(0).len();
        bytes[second_record + HEADER_BYTES as usize] ^= 0x80;
        fs::write(first, &bytes).unwrap();
        match SegmentLog::open(&dir, 256) {
            Err(LogError::Damaged { path, offset, damage }) => {
                assert_eq!(
                    (&path, offset, damage),
                    (first, second_record as u64, Damage::Checksum)
                );
            }
            other => panic!("{other:?}"),
        }
        // A missing middle segment is a gap, also refused.
        fs::write(first, &original).unwrap();
        fs::remove_file(&segs[1].1).unwrap();
        assert!(matches!(
            SegmentLog::open(&dir, 256),
            Err(LogError::Gap { found, .. }) if found == segs[2].0
        ));
        fs::remove_dir_all(&dir).unwrap();
    }
}
