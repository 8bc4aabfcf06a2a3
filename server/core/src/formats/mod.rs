//! File formats seamap reads and writes. Each file is one format; none of them knows the
//! network. [`write_map`] exports a map in any of the map formats.

pub mod foxglove_mcap;
pub mod foxglove_messages;
pub mod jpeg_image;
pub mod keyframe_store;
pub mod kfc;
pub mod nav2_map;
pub mod octomap_bt;
pub mod pcd;
pub mod ply;
pub mod png_image;
pub mod snapshot;

use std::io::{self, Write};

use crate::mapping::{OccupancyMap, StateFilter, voxels_sorted};

/// A map export format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapFormat {
    /// OctoMap binary tree (occupied and free voxels).
    OctomapBt,
    /// PLY point cloud of occupied voxel centres.
    Ply,
    /// PCD point cloud of occupied voxel centres.
    Pcd,
    /// seamap snapshot (every cell, exact).
    Snapshot,
    /// MCAP for Foxglove: the occupied voxels as a scene and a point cloud, and (from a
    /// session) its vehicles' keyframe poses ([`foxglove_mcap`]).
    FoxgloveMcap,
}

impl MapFormat {
    /// The format a file name's extension names (`.bt`, `.ply`, `.pcd`, `.smap`, `.mcap`).
    pub fn from_path(path: &std::path::Path) -> Option<Self> {
        Self::from_extension(path.extension()?.to_str()?)
    }

    /// The format of an extension without its dot: `bt`, `ply`, `pcd`, `smap` or `mcap`.
    pub fn from_extension(extension: &str) -> Option<Self> {
        match extension {
            "bt" => Some(Self::OctomapBt),
            "ply" => Some(Self::Ply),
            "pcd" => Some(Self::Pcd),
            "smap" => Some(Self::Snapshot),
            "mcap" => Some(Self::FoxgloveMcap),
            _ => None,
        }
    }

    /// Its file extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Self::OctomapBt => "bt",
            Self::Ply => "ply",
            Self::Pcd => "pcd",
            Self::Snapshot => "smap",
            Self::FoxgloveMcap => "mcap",
        }
    }
}

/// Writes a map in a format.
pub fn write_map(out: &mut impl Write, format: MapFormat, map: &dyn OccupancyMap) -> io::Result<()> {
    let grid = map.grid();
    match format {
        MapFormat::OctomapBt => {
            let known = voxels_sorted(
                map,
                StateFilter {
                    occupied: true,
                    free: true,
                    unknown: false,
                },
            );
            octomap_bt::write(
                out,
                grid.resolution(),
                known.into_iter().map(|(k, e)| (k, e.state)),
            )
        }
        MapFormat::Ply => ply::write(out, &grid, &voxels_sorted(map, StateFilter::OCCUPIED)),
        MapFormat::Pcd => pcd::write(out, &grid, &voxels_sorted(map, StateFilter::OCCUPIED)),
        MapFormat::Snapshot => snapshot::write(out, &map.snapshot()),
        MapFormat::FoxgloveMcap => foxglove_mcap::write(out, map, &[]),
    }
}
