//! rosbag2 bags: what a bag holds, and one vehicle's items out of it. A bag is an MCAP
//! file (Jazzy's default storage; Foxglove's `mcap` crate reads the container, zstd and
//! lz4 chunks included), a SQLite `.db3` file (Humble's; `sqlite3`), or a rosbag2
//! directory, whose `metadata.yaml` names its storage and its files, several when the
//! recorder split it (`metadata`).
//!
//! Messages are read in the order the files hold them (a recorder writes them as they
//! arrive), file after file, streaming: memory stays at one chunk or one page of rows,
//! whatever the bag's size.

mod metadata;
mod sqlite3;

use std::collections::{BTreeMap, VecDeque};
use std::io::BufReader;
use std::path::{Path, PathBuf};

use metadata::Storage;
use sqlite3::SqliteMessages;

use seamap_core::sensors::SensorData;
use thiserror::Error;

use crate::Ros2Error;
use crate::vehicle_topics::VehicleTopics;

/// Why a bag could not be read.
#[derive(Debug, Error)]
pub enum BagError {
    /// The file could not be opened.
    #[error("bag {path}: {source}")]
    Open {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not MCAP, or is damaged after message `after`.
    #[error("bag {path}: after {after} messages: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// Messages read before the damage.
        after: u64,
        /// What the reader found.
        source: mcap::McapError,
    },
    /// The file is not rosbag2's SQLite storage, or is damaged after message `after`.
    #[error("bag {path}: after {after} messages: {problem}")]
    Sqlite {
        /// The file.
        path: PathBuf,
        /// Messages read before the damage.
        after: u64,
        /// What SQLite or the reader found.
        problem: String,
    },
    /// A rosbag2 directory's `metadata.yaml` cannot be read or names what seamap does not
    /// read.
    #[error("bag {problem}")]
    Metadata {
        /// The file and what is wrong.
        problem: String,
    },
}

/// One message of a bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagMessage {
    /// The topic.
    pub topic: String,
    /// Its type, `package/msg/Name` (empty when the channel has no schema).
    pub type_name: String,
    /// The payload's encoding (`cdr` for rosbag2).
    pub encoding: String,
    /// When the recorder received it, ns since the epoch.
    pub log_time: u64,
    /// The serialised message.
    pub data: Vec<u8>,
}

/// A bag's messages, in file order, file after file.
pub struct BagReader {
    /// The file being read.
    path: PathBuf,
    current: Messages,
    /// The files after it.
    rest: VecDeque<(PathBuf, Storage)>,
    read: u64,
    failed: bool,
}

/// One file's messages.
enum Messages {
    Mcap(Box<mcap::io::MessageReader<BufReader<std::fs::File>>>),
    Sqlite(SqliteMessages),
}

impl std::fmt::Debug for BagReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagReader")
            .field("path", &self.path)
            .field("read", &self.read)
            .finish_non_exhaustive()
    }
}

impl BagReader {
    /// Opens a bag: an `.mcap` file, a `.db3` file, or a rosbag2 directory (or its
    /// `metadata.yaml`).
    pub fn open(path: &Path) -> Result<Self, BagError> {
        let dir = if path.is_dir() {
            Some(path)
        } else if path.file_name().is_some_and(|n| n == "metadata.yaml") {
            path.parent()
        } else {
            None
        };
        let mut files: VecDeque<(PathBuf, Storage)> = match dir {
            Some(dir) => metadata::bag_files(dir)
                .map_err(|problem| BagError::Metadata { problem })?
                .into(),
            None => [(path.to_owned(), Storage::of_file(path))].into(),
        };
        let (first, storage) = files.pop_front().expect("at least one file");
        Ok(Self {
            current: open_file(&first, storage)?,
            path: first,
            rest: files,
            read: 0,
            failed: false,
        })
    }
}

fn open_file(path: &Path, storage: Storage) -> Result<Messages, BagError> {
    let opened = |source| BagError::Open {
        path: path.to_owned(),
        source,
    };
    // SQLite opens a missing file as an empty database: look first.
    let file = std::fs::File::open(path).map_err(opened)?;
    Ok(match storage {
        Storage::Mcap => Messages::Mcap(Box::new(mcap::io::MessageReader::new(BufReader::new(file)))),
        Storage::Sqlite3 => Messages::Sqlite(SqliteMessages::open(path).map_err(|e| BagError::Sqlite {
            path: path.to_owned(),
            after: 0,
            problem: e.to_string(),
        })?),
    })
}

impl Iterator for BagReader {
    type Item = Result<BagMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if self.failed {
                return None;
            }
            let next = match &mut self.current {
                Messages::Mcap(messages) => messages.next().map(|m| {
                    m.map(|m| BagMessage {
                        topic: m.channel.topic.clone(),
                        type_name: m
                            .channel
                            .schema
                            .as_ref()
                            .map(|s| s.name.clone())
                            .unwrap_or_default(),
                        encoding: m.channel.message_encoding.clone(),
                        log_time: m.log_time,
                        data: m.data.into_owned(),
                    })
                    .map_err(|source| BagError::Mcap {
                        path: self.path.clone(),
                        after: self.read,
                        source,
                    })
                }),
                Messages::Sqlite(messages) => messages.next_message().map(|m| {
                    m.map_err(|problem| BagError::Sqlite {
                        path: self.path.clone(),
                        after: self.read,
                        problem,
                    })
                }),
            };
            match next {
                Some(Ok(message)) => {
                    self.read += 1;
                    return Some(Ok(message));
                }
                Some(Err(error)) => {
                    self.failed = true;
                    return Some(Err(error));
                }
                None => {
                    let (path, storage) = self.rest.pop_front()?;
                    match open_file(&path, storage) {
                        Ok(current) => {
                            self.current = current;
                            self.path = path;
                        }
                        Err(error) => {
                            self.failed = true;
                            return Some(Err(error));
                        }
                    }
                }
            }
        }
    }
}

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicSummary {
    /// The topic.
    pub topic: String,
    /// Its type.
    pub type_name: String,
    /// Its messages.
    pub count: u64,
    /// Log time of the first and of the last, ns.
    pub first: u64,
    /// See `first`.
    pub last: u64,
}

/// What a bag holds, topic by topic (sorted by topic), read through once.
pub fn bag_info(path: &Path) -> Result<Vec<TopicSummary>, BagError> {
    let mut topics: BTreeMap<String, TopicSummary> = BTreeMap::new();
    for m in BagReader::open(path)? {
        let m = m?;
        let t = topics.entry(m.topic.clone()).or_insert_with(|| TopicSummary {
            topic: m.topic,
            type_name: m.type_name,
            count: 0,
            first: m.log_time,
            last: m.log_time,
        });
        t.count += 1;
        t.first = t.first.min(m.log_time);
        t.last = t.last.max(m.log_time);
    }
    Ok(topics.into_values().collect())
}

/// How far into a bag (log time, seconds from its first message) its static transforms
/// are looked for: recorders write `/tf_static` first, as it is latched.
pub const STATIC_TRANSFORMS_WITHIN_S: f64 = 10.0;

/// The static transforms of a bag's first [`STATIC_TRANSFORMS_WITHIN_S`] on `topic`
/// (`tf2_msgs/msg/TFMessage`), each child frame's latest; messages that do not decode
/// are skipped here (streaming the bag refuses them by name).
pub fn static_transforms(path: &Path, topic: &str) -> Result<Vec<crate::msg::TransformStamped>, BagError> {
    use crate::msg::{RosMessage, TFMessage};
    let mut out: Vec<crate::msg::TransformStamped> = Vec::new();
    let mut first = None;
    for m in BagReader::open(path)? {
        let m = m?;
        let start = *first.get_or_insert(m.log_time);
        if m.log_time.saturating_sub(start) as f64 * 1e-9 > STATIC_TRANSFORMS_WITHIN_S {
            break;
        }
        if m.topic == topic
            && m.type_name == TFMessage::TYPE_NAME
            && let Ok(tf) = TFMessage::from_cdr(&m.data)
        {
            crate::tf_rig::keep_latest(&mut out, tf.transforms);
        }
    }
    Ok(out)
}

/// What one bag message gave a vehicle.
#[derive(Debug)]
pub enum BagItem {
    /// A sensor item.
    Item(SensorData),
    /// A message of a bound topic that was refused (the rest go on).
    Refused(Ros2Error),
}

/// A vehicle's items from a bag: each bound topic's messages through its
/// [`VehicleTopics`]; unbound topics are skipped (counted by topic); masks still waiting
/// for their image at the end come last.
pub struct VehicleBag {
    bag: BagReader,
    topics: VehicleTopics,
    pending: std::collections::VecDeque<BagItem>,
    skipped: BTreeMap<String, u64>,
    finished: bool,
}

impl std::fmt::Debug for VehicleBag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VehicleBag")
            .field("bag", &self.bag)
            .field("skipped", &self.skipped)
            .finish_non_exhaustive()
    }
}

impl VehicleBag {
    /// A vehicle's view of a bag.
    pub fn new(bag: BagReader, topics: VehicleTopics) -> Self {
        Self {
            bag,
            topics,
            pending: Default::default(),
            skipped: BTreeMap::new(),
            finished: false,
        }
    }

    /// Messages of topics the binding does not name, by topic.
    pub fn skipped(&self) -> &BTreeMap<String, u64> {
        &self.skipped
    }

    /// The vehicle's topics (their counts, the static transforms seen).
    pub fn topics(&self) -> &VehicleTopics {
        &self.topics
    }

    fn take(&mut self, m: BagMessage) {
        if self.topics.binding().role_of(&m.topic).is_none() {
            *self.skipped.entry(m.topic).or_default() += 1;
            return;
        }
        if m.encoding != "cdr" {
            let problem = format!("is encoded as {:?}; rosbag2 messages are \"cdr\"", m.encoding);
            self.pending.push_back(BagItem::Refused(Ros2Error::whole(
                &m.topic,
                &m.type_name,
                problem,
            )));
            return;
        }
        match self.topics.take(&m.topic, &m.type_name, &m.data) {
            Ok(items) => self.pending.extend(items.into_iter().map(BagItem::Item)),
            Err(e) => self.pending.push_back(BagItem::Refused(e)),
        }
    }
}

impl Iterator for VehicleBag {
    type Item = Result<BagItem, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(item) = self.pending.pop_front() {
                return Some(Ok(item));
            }
            if self.finished {
                return None;
            }
            match self.bag.next() {
                Some(Ok(m)) => self.take(m),
                Some(Err(e)) => {
                    self.finished = true;
                    return Some(Err(e));
                }
                None => {
                    self.finished = true;
                    self.pending
                        .extend(self.topics.finish().into_iter().map(BagItem::Item));
                }
            }
        }
    }
}
