//! `marine_acoustic_msgs`: an imaging sonar's ping (apl-ocean-engineering/marine_msgs).

use super::{Header, RosMessage, Vector3};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `marine_acoustic_msgs/msg/PingInfo`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PingInfo {
    /// Centre frequency, Hz (0 unknown).
    pub frequency: f32,
    /// Sound speed used for the ranges, m/s (0 unknown).
    pub sound_speed: f32,
    /// −3 dB transmit beamwidths, radians (may be empty).
    pub tx_beamwidths: Vec<f32>,
    /// −3 dB receive beamwidths, radians (may be empty).
    pub rx_beamwidths: Vec<f32>,
}

/// The sample types of `SonarImageData.dtype`, with their constants' values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SonarDtype {
    /// `DTYPE_UINT8 = 0`.
    U8,
    /// `DTYPE_INT8 = 1`.
    I8,
    /// `DTYPE_UINT16 = 2`.
    U16,
    /// `DTYPE_INT16 = 3`.
    I16,
    /// `DTYPE_UINT32 = 4`.
    U32,
    /// `DTYPE_INT32 = 5`.
    I32,
    /// `DTYPE_UINT64 = 6`.
    U64,
    /// `DTYPE_INT64 = 7`.
    I64,
    /// `DTYPE_FLOAT32 = 8`.
    F32,
    /// `DTYPE_FLOAT64 = 9`.
    F64,
}

impl SonarDtype {
    /// The type of a `dtype` value, if the message defines it.
    pub fn from_code(code: u32) -> Option<Self> {
        use SonarDtype::*;
        Some(match code {
            0 => U8,
            1 => I8,
            2 => U16,
            3 => I16,
            4 => U32,
            5 => I32,
            6 => U64,
            7 => I64,
            8 => F32,
            9 => F64,
            _ => return None,
        })
    }

    /// Its `dtype` value.
    pub fn code(self) -> u32 {
        self as u32
    }

    /// Bytes per sample.
    pub fn size(self) -> usize {
        use SonarDtype::*;
        match self {
            U8 | I8 => 1,
            U16 | I16 => 2,
            U32 | I32 | F32 => 4,
            U64 | I64 | F64 => 8,
        }
    }
}

/// `marine_acoustic_msgs/msg/SonarImageData`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SonarImageData {
    /// Byte order of multi-byte samples.
    pub is_bigendian: bool,
    /// A [`SonarDtype`] code.
    pub dtype: u32,
    /// Beams per range row.
    pub beam_count: u32,
    /// The samples, range-major (sample (range i, beam j) at `i * beam_count + j`, as
    /// the message's reference consumer reads them).
    pub data: Vec<u8>,
}

/// `marine_acoustic_msgs/msg/ProjectedSonarImage`: one ping of an imaging sonar.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ProjectedSonarImage {
    /// The sonar's frame (z forward in the fan, x up) and the time of transmission.
    pub header: Header,
    /// Frequency, sound speed, beamwidths.
    pub ping_info: PingInfo,
    /// A unit vector per beam in the sonar's frame.
    pub beam_directions: Vec<Vector3>,
    /// Centre of each range bin, metres (not necessarily from 0, nor evenly spaced).
    pub ranges: Vec<f32>,
    /// The samples.
    pub image: SonarImageData,
}

impl RosMessage for ProjectedSonarImage {
    const TYPE_NAME: &'static str = "marine_acoustic_msgs/msg/ProjectedSonarImage";

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            ping_info: r.nested("ping_info", |r| {
                Ok(PingInfo {
                    frequency: r.f32("frequency")?,
                    sound_speed: r.f32("sound_speed")?,
                    tx_beamwidths: r.f32_sequence("tx_beamwidths")?,
                    rx_beamwidths: r.f32_sequence("rx_beamwidths")?,
                })
            })?,
            beam_directions: r.sequence("beam_directions", 24, Vector3::read)?,
            ranges: r.f32_sequence("ranges")?,
            image: r.nested("image", |r| {
                Ok(SonarImageData {
                    is_bigendian: r.bool("is_bigendian")?,
                    dtype: r.u32("dtype")?,
                    beam_count: r.u32("beam_count")?,
                    data: r.bytes("data")?.to_vec(),
                })
            })?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.f32(self.ping_info.frequency);
        w.f32(self.ping_info.sound_speed);
        w.f32_sequence(&self.ping_info.tx_beamwidths);
        w.f32_sequence(&self.ping_info.rx_beamwidths);
        w.count(self.beam_directions.len());
        for d in &self.beam_directions {
            d.write(w);
        }
        w.f32_sequence(&self.ranges);
        w.bool(self.image.is_bigendian);
        w.u32(self.image.dtype);
        w.u32(self.image.beam_count);
        w.bytes(&self.image.data);
    }
}
