//! `nav_msgs/msg/Odometry` and `nav_msgs/msg/OccupancyGrid`.

use super::{Header, Pose, PoseWithCovariance, RosMessage, Time, TwistWithCovariance};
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

/// `nav_msgs/msg/MapMetaData`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MapMetaData {
    /// When the map was loaded (map_server's); seamap writes the map's stamp.
    pub map_load_time: Time,
    /// A cell's edge, metres.
    pub resolution: f32,
    /// Cells along x.
    pub width: u32,
    /// Cells along y.
    pub height: u32,
    /// Cell (0, 0)'s outer corner in the map frame.
    pub origin: Pose,
}

/// `nav_msgs/msg/OccupancyGrid`: row-major from cell (0, 0), 0–100 or −1 unknown.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OccupancyGrid {
    /// The map frame and the time.
    pub header: Header,
    /// Its size and placement.
    pub info: MapMetaData,
    /// The cells.
    pub data: Vec<i8>,
}

impl RosMessage for OccupancyGrid {
    const TYPE_NAME: &'static str = "nav_msgs/msg/OccupancyGrid";

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            info: r.nested("info", |r| {
                Ok(MapMetaData {
                    map_load_time: r.nested("map_load_time", Time::read)?,
                    resolution: r.f32("resolution")?,
                    width: r.u32("width")?,
                    height: r.u32("height")?,
                    origin: r.nested("origin", Pose::read)?,
                })
            })?,
            data: r.bytes("data")?.iter().map(|&b| b as i8).collect(),
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.info.map_load_time.write(w);
        w.f32(self.info.resolution);
        w.u32(self.info.width);
        w.u32(self.info.height);
        self.info.origin.write(w);
        let bytes: Vec<u8> = self.data.iter().map(|&v| v as u8).collect();
        w.bytes(&bytes);
    }
}
