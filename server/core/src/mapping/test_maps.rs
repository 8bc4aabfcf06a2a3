//! Hand-built maps the mapping tests share: a log-odds map at 0.1 m and one scan of rays
//! from the centre of the voxel at the origin to the hits given (free along each ray,
//! occupied at its hit).

use crate::geometry::Point;
use crate::mapping::{InsertReport, LogOddsMap, LogOddsParams, OccupancyMap, Scan, ScanPoint};

/// An empty log-odds map at 0.1 m.
pub(crate) fn empty() -> LogOddsMap {
    LogOddsMap::new(LogOddsParams {
        resolution: 0.1,
        ..LogOddsParams::default()
    })
    .unwrap()
}

/// A scan of rays from the centre of the voxel at the origin, (0.05, 0.05, 0.05), to
/// `hits`.
pub(crate) fn scan_from_origin(hits: impl IntoIterator<Item = Point>) -> Scan {
    Scan {
        origin: Point::new(0.05, 0.05, 0.05),
        points: hits
            .into_iter()
            .map(|position| ScanPoint {
                position,
                noise_var: 1.0,
            })
            .collect(),
    }
}

/// The map with rays from (0.05, 0.05, 0.05) to `hits`, and what that insert changed.
pub(crate) fn rays_from_origin(hits: impl IntoIterator<Item = Point>) -> (LogOddsMap, InsertReport) {
    let mut map = empty();
    let report = map.insert(&scan_from_origin(hits)).unwrap();
    (map, report)
}
