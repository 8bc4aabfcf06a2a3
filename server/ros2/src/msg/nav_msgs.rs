//! `nav_msgs/msg/Odometry`.

use super::{Header, PoseWithCovariance, RosMessage, TwistWithCovariance};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `nav_msgs/msg/Odometry`: the pose of `child_frame_id` in `header.frame_id`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Odometry {
    /// The odometry frame and the time.
    pub header: Header,
    /// The body frame.
    pub child_frame_id: String,
    /// `T_odom_body`.
    pub pose: PoseWithCovariance,
    /// In the body frame.
    pub twist: TwistWithCovariance,
}

impl RosMessage for Odometry {
    const TYPE_NAME: &'static str = "nav_msgs/msg/Odometry";

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            child_frame_id: r.string("child_frame_id")?,
            pose: r.nested("pose", PoseWithCovariance::read)?,
            twist: r.nested("twist", TwistWithCovariance::read)?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        self.pose.write(w);
        self.twist.write(w);
    }
}
