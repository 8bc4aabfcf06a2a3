//! Recordings: one vehicle's streams in a file, in the wire schema, so that a run can be
//! repeated, shared and replayed into a session (`proto/seamap/v1/recording.proto`).
//!
//! Layout: the magic `SMREC001`, then records, each a varint length and one protobuf
//! message: a `RecordingHeader`, then `SensorMessage`s in time order.

use std::io::{self, BufRead, Write};

use crate::v1;
use prost::Message;
use thiserror::Error;

use crate::convert::sensor_message;
use seamap_core::sensors::SensorData;

/// The first bytes of every recording.
pub const MAGIC: &[u8; 8] = b"SMREC001";
/// The largest record a reader accepts, bytes: far above a 4K PNG frame, far below what
/// would exhaust memory on a corrupt length.
pub const MAX_RECORD_BYTES: usize = 256 << 20;

/// Why a recording could not be read.
#[derive(Debug, Error)]
pub enum RecordingError {
    /// Reading or writing failed.
    #[error("recording: {0}")]
    Io(#[from] io::Error),
    /// The file is not a recording.
    #[error("recording: not a seamap recording (expected the magic SMREC001)")]
    Magic,
    /// A record is damaged.
    #[error("recording: record {index}: {reason}")]
    Record {
        /// 0 for the header, 1 for the first sensor message, ….
        index: u64,
        /// What was wrong.
        reason: String,
    },
}

/// Writes a recording record by record.
#[derive(Debug)]
pub struct RecordingWriter<W: Write> {
    out: W,
    vehicle_id: String,
    written: u64,
}

impl<W: Write> RecordingWriter<W> {
    /// Starts a recording with its header.
    pub fn new(mut out: W, header: &v1::RecordingHeader) -> io::Result<Self> {
        out.write_all(MAGIC)?;
        out.write_all(&header.encode_length_delimited_to_vec())?;
        Ok(Self {
            out,
            vehicle_id: header.vehicle_id.clone(),
            written: 0,
        })
    }

    /// Appends one item as the header's vehicle.
    pub fn write_item(&mut self, item: &SensorData) -> io::Result<()> {
        self.write(&sensor_message(&self.vehicle_id, item))
    }

    /// Appends one sensor message.
    pub fn write(&mut self, message: &v1::SensorMessage) -> io::Result<()> {
        self.written += 1;
        self.out.write_all(&message.encode_length_delimited_to_vec())
    }

    /// Sensor messages written so far.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// Flushes and returns the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// Reads a recording: its header, then its sensor messages as an iterator.
#[derive(Debug)]
pub struct RecordingReader<R: BufRead> {
    input: R,
    header: v1::RecordingHeader,
    index: u64,
}

impl<R: BufRead> RecordingReader<R> {
    /// Opens a recording and reads its header.
    pub fn new(mut input: R) -> Result<Self, RecordingError> {
        let mut magic = [0u8; 8];
        input.read_exact(&mut magic).map_err(|e| match e.kind() {
            io::ErrorKind::UnexpectedEof => RecordingError::Magic,
            _ => RecordingError::Io(e),
        })?;
        if &magic != MAGIC {
            return Err(RecordingError::Magic);
        }
        let bytes = read_record(&mut input, 0)?.ok_or_else(|| RecordingError::Record {
            index: 0,
            reason: "the header is missing".into(),
        })?;
        let header = v1::RecordingHeader::decode(bytes.as_slice()).map_err(|e| RecordingError::Record {
            index: 0,
            reason: format!("undecodable header: {e}"),
        })?;
        Ok(Self {
            input,
            header,
            index: 0,
        })
    }

    /// The header.
    pub fn header(&self) -> &v1::RecordingHeader {
        &self.header
    }
}

impl<R: BufRead> Iterator for RecordingReader<R> {
    type Item = Result<v1::SensorMessage, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.index += 1;
        let index = self.index;
        match read_record(&mut self.input, index) {
            Ok(None) => None,
            Ok(Some(bytes)) => {
                Some(
                    v1::SensorMessage::decode(bytes.as_slice()).map_err(|e| RecordingError::Record {
                        index,
                        reason: format!("undecodable sensor message: {e}"),
                    }),
                )
            }
            Err(e) => Some(Err(e)),
        }
    }
}

/// One varint-length-prefixed record; `None` at a clean end of file.
fn read_record(input: &mut impl BufRead, index: u64) -> Result<Option<Vec<u8>>, RecordingError> {
    let damaged = |reason: &str| RecordingError::Record {
        index,
        reason: reason.into(),
    };
    let mut len: u64 = 0;
    for shift in (0..64).step_by(7) {
        let mut byte = [0u8; 1];
        match input.read_exact(&mut byte) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::UnexpectedEof && shift == 0 => return Ok(None),
            Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => {
                return Err(damaged("cut inside its length"));
            }
            Err(e) => return Err(e.into()),
        }
        len |= u64::from(byte[0] & 0x7f) << shift;
        if byte[0] & 0x80 == 0 {
            if len as usize > MAX_RECORD_BYTES {
                return Err(damaged(&format!(
                    "claims {len} bytes, more than {MAX_RECORD_BYTES}"
                )));
            }
            let mut bytes = vec![0; len as usize];
            input.read_exact(&mut bytes).map_err(|e| match e.kind() {
                io::ErrorKind::UnexpectedEof => damaged(&format!("cut short of its {len} bytes")),
                _ => RecordingError::Io(e),
            })?;
            return Ok(Some(bytes));
        }
    }
    Err(damaged("its length is not a valid varint"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert::sensor_data_from_wire;
    use seamap_sim::{ONE_BALL_SCENE, PingFormat, SceneFile, SensorOptions, render_scene_pass};

    #[test]
    fn a_rendered_pass_reads_back_message_for_message_and_damage_is_named() {
        let text = ONE_BALL_SCENE.replace(
            "waypoints = [{ t = 0.0, xyz = [0, 0, 0] }, { t = 10.0, xyz = [1, 0, 0] }]",
            "waypoints = [{ t = 0.0, xyz = [0, 0, 0] }, { t = 0.5, xyz = [0, 0.05, 0] }]",
        );
        let file = SceneFile::parse(&text, "t", std::path::Path::new(".")).unwrap();
        let sensing = SensorOptions {
            format: PingFormat {
                beams: 64,
                ranges: 100,
                elevation_rays: 4,
            },
            images: true,
            ..SensorOptions::default()
        };
        let messages = render_scene_pass(&file, &sensing, &mut |_, _| {}).unwrap();
        let header = v1::RecordingHeader {
            source: file.name.clone(),
            seed: file.seed,
            vehicle_id: "rov1".into(),
            rig_toml: file.vehicle.rig_toml.clone(),
        };
        let mut writer = RecordingWriter::new(Vec::new(), &header).unwrap();
        for m in &messages {
            writer.write_item(m).unwrap();
        }
        assert_eq!(writer.written(), messages.len() as u64);
        let bytes = writer.finish().unwrap();
        let reader = RecordingReader::new(bytes.as_slice()).unwrap();
        assert_eq!(reader.header(), &header);
        let back: Vec<SensorData> = reader
            .map(|m| {
                let m = m.unwrap();
                assert_eq!(m.vehicle_id, "rov1");
                sensor_data_from_wire(m).unwrap()
            })
            .collect();
        assert_eq!(back.len(), messages.len());
        for (a, b) in back.iter().zip(&messages) {
            match (a, b) {
                // Poses go through a quaternion: equal to rounding.
                (SensorData::Pose { stamp: s1, pose: p1 }, SensorData::Pose { stamp: s2, pose: p2 }) => {
                    assert_eq!(s1, s2);
                    assert!((p1.to_matrix() - p2.to_matrix()).abs().max() < 1e-12);
                }
                _ => assert_eq!(a, b),
            }
        }
        assert!(
            back.iter()
                .any(|m| matches!(m, SensorData::Camera { image: Some(_), .. }))
        );
        // A file cut inside its last record, and one that is not a recording.
        let cut = &bytes[..bytes.len() - 3];
        let last = RecordingReader::new(cut).unwrap().last().unwrap();
        let err = last.unwrap_err().to_string();
        assert!(
            err.contains(&format!("record {}", messages.len())) && err.contains("cut short"),
            "{err}"
        );
        assert!(matches!(
            RecordingReader::new(&b"PLY\n"[..]),
            Err(RecordingError::Magic)
        ));
    }
}
