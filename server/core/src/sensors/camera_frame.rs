//! A camera frame as fusion uses it: its time and its segmentation.

use crate::error::FieldError;
use crate::error::finite;
use crate::sensors::LabelImage;

/// A timestamped camera frame with its instance mask (sent by the vehicle, or produced
/// by server-side segmentation before it reaches the session).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraFrame {
    stamp: f64,
    mask: LabelImage,
}

impl CameraFrame {
    /// A frame at `stamp` seconds with its mask.
    pub fn new(stamp: f64, mask: LabelImage) -> Result<Self, FieldError> {
        finite("camera frame", "stamp", stamp)?;
        Ok(Self { stamp, mask })
    }
    /// Time of exposure, seconds.
    pub fn stamp(&self) -> f64 {
        self.stamp
    }
    /// The regions of interest.
    pub fn mask(&self) -> &LabelImage {
        &self.mask
    }

    /// Bytes the frame holds (its mask's labels).
    pub fn memory_bytes(&self) -> usize {
        std::mem::size_of::<Self>() + 2 * self.mask.labels().len()
    }
}
