//! `tf2_msgs/msg/TFMessage` (what `/tf` and `/tf_static` carry).

use super::{RosMessage, TransformStamped};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TFMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

impl RosMessage for TFMessage {
    const TYPE_NAME: &'static str = "tf2_msgs/msg/TFMessage";

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        // The smallest TransformStamped: stamp 8, two empty strings 8, 7 f64 56.
        Ok(Self {
            transforms: r.sequence("transforms", 72, TransformStamped::read)?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        w.count(self.transforms.len());
        for t in &self.transforms {
            t.write(w);
        }
    }
}
