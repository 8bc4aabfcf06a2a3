//! Axis-aligned boxes given by their lowest and highest corners.

use crate::geometry::Point;

/// The eight corners of the box `lo`–`hi`; corner `i` takes x from `hi` when bit 0 of `i`
/// is set, y when bit 1 is, z when bit 2 is.
pub fn box_corners(lo: &Point, hi: &Point) -> [Point; 8] {
    std::array::from_fn(|i| {
        Point::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    })
}

/// Whether `p` lies in the closed box `lo`–`hi`.
pub fn inside_box(p: &Point, lo: &Point, hi: &Point) -> bool {
    (0..3).all(|a| p[a] >= lo[a] && p[a] <= hi[a])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_span_the_box_and_its_faces_count_as_inside() {
        let (lo, hi) = (Point::new(-1.0, 0.0, 2.0), Point::new(1.0, 3.0, 4.0));
        let corners = box_corners(&lo, &hi);
        assert_eq!(
            (corners[0], corners[7], corners[5]),
            (lo, hi, Point::new(1.0, 0.0, 4.0))
        );
        assert!(corners.iter().all(|c| inside_box(c, &lo, &hi)));
        assert!(inside_box(&Point::new(0.0, 1.5, 3.0), &lo, &hi));
        assert!(!inside_box(&Point::new(0.0, 3.01, 3.0), &lo, &hi));
    }
}
