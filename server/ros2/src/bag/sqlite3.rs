//! rosbag2's SQLite storage (`.db3`, Humble's default): a `topics` table (id, name,
//! type, serialization format) and a `messages` table (topic id, timestamp, data), read
//! in insertion order, the recorder's, a page of rows at a time so that memory stays at
//! one page whatever the file's size.

use std::collections::{HashMap, VecDeque};
use std::path::Path;

use rusqlite::{Connection, OpenFlags, params};

use super::BagMessage;

/// Rows read per query.
const PAGE: i64 = 256;

/// One `.db3` file's messages.
pub(super) struct SqliteMessages {
    connection: Connection,
    /// Each topic id's name, type and serialization format.
    topics: HashMap<i64, (String, String, String)>,
    /// The last row read.
    after_id: i64,
    page: VecDeque<BagMessage>,
    done: bool,
}

impl SqliteMessages {
    /// Opens the file read-only and reads its topics.
    pub(super) fn open(path: &Path) -> rusqlite::Result<Self> {
        let connection = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )?;
        let mut topics = HashMap::new();
        {
            let mut statement =
                connection.prepare("SELECT id, name, type, serialization_format FROM topics")?;
            let rows = statement.query_map([], |row| {
                Ok((row.get::<_, i64>(0)?, (row.get(1)?, row.get(2)?, row.get(3)?)))
            })?;
            for row in rows {
                let (id, topic) = row?;
                topics.insert(id, topic);
            }
        }
        Ok(Self {
            connection,
            topics,
            after_id: i64::MIN,
            page: VecDeque::new(),
            done: false,
        })
    }

    /// The next message; an error names what is wrong (SQLite's word, or a row whose
    /// topic the file does not list).
    pub(super) fn next_message(&mut self) -> Option<Result<BagMessage, String>> {
        if self.page.is_empty()
            && !self.done
            && let Err(e) = self.read_page()
        {
            self.done = true;
            return Some(Err(e));
        }
        self.page.pop_front().map(Ok)
    }

    fn read_page(&mut self) -> Result<(), String> {
        self.read_rows().map_err(|e| match e {
            PageError::Sqlite(e) => e.to_string(),
            PageError::NoTopic { id, topic_id } => {
                format!("message row {id} names topic id {topic_id}, which the topics table does not hold")
            }
        })
    }

    fn read_rows(&mut self) -> Result<(), PageError> {
        let mut statement = self.connection.prepare_cached(
            "SELECT id, topic_id, timestamp, data FROM messages WHERE id > ?1 ORDER BY id LIMIT ?2",
        )?;
        let mut rows = statement.query(params![self.after_id, PAGE])?;
        let mut read = 0;
        while let Some(row) = rows.next()? {
            read += 1;
            let id: i64 = row.get(0)?;
            let topic_id: i64 = row.get(1)?;
            let timestamp: i64 = row.get(2)?;
            let (topic, type_name, encoding) = self
                .topics
                .get(&topic_id)
                .cloned()
                .ok_or(PageError::NoTopic { id, topic_id })?;
            self.after_id = id;
            self.page.push_back(BagMessage {
                topic,
                type_name,
                encoding,
                log_time: u64::try_from(timestamp).unwrap_or(0),
                data: row.get(3)?,
            });
        }
        self.done = read < PAGE;
        Ok(())
    }
}

enum PageError {
    Sqlite(rusqlite::Error),
    NoTopic { id: i64, topic_id: i64 },
}

impl From<rusqlite::Error> for PageError {
    fn from(e: rusqlite::Error) -> Self {
        PageError::Sqlite(e)
    }
}
