//! Stereo sonar matching → P_ss (paper §IV-C, ALGORITHM.md §3).
//!
//! Horizontal and vertical features inside each other's fan are associated by range
//! alone, as a Cartesian product: every horizontal feature is paired with every vertical
//! one whose range agrees within the range tolerance. Each pair is first fused in closed
//! form (paper Eq. StereoMeasurements, which assumes co-located sonars), then refined by
//! Gauss–Newton on the four measurements with the real extrinsics; pairs that stay
//! inconsistent, or whose point lies outside either fan, are dropped.
//!
//! Two departures from the reference, both because the sonars are 10 cm apart:
//! - A vertical feature's range is compared as seen from the horizontal sonar (the point
//!   on its beam centre, re-ranged from the horizontal sonar's origin). The offset lies in
//!   the vertical fan's plane, so the unknown out-of-plane angle changes that range by
//!   under 0.3 mm, while uncorrected ranges of one target differ by up to ±2 cm.
//! - Ranges are compared within a window of one tolerance around each feature instead of
//!   fixed bins, so a true pair is not split by a bin edge. Every same-bin pair of the
//!   reference is still formed.
//!
//! The fan test compares each feature's own bearing with the companion's half aperture,
//! which assumes the two sonars look the same way (true of the rigs shipped).

use nalgebra::Vector3;

use crate::fusion::SonarFeature;
use crate::geometry::{Point, bearing_of, sonar_point};
use crate::sensors::SonarMount;

/// Gauss–Newton stops once a step is shorter than this, metres.
const CONVERGED_STEP_M: f64 = 1e-6;

/// Settings of the matcher.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoParams {
    /// Gauss–Newton steps from the closed form (3).
    pub refine_iterations: usize,
    /// Largest residual a kept pair may have (the norm of the four residuals in metres,
    /// bearings counted as arc length at their range), as a multiple of the measurement
    /// resolution at the pair's range, `hypot(range tolerance, range × bearing
    /// tolerance)` (2).
    pub max_residual_factor: f64,
}

impl Default for StereoParams {
    fn default() -> Self {
        Self {
            refine_iterations: 3,
            max_residual_factor: 2.0,
        }
    }
}

/// How finely the two pings resolve their measurements.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchTolerance {
    /// Range window for association, metres (by default the coarser range resolution).
    pub range: f64,
    /// Bearing resolution, radians (the coarser beam spacing).
    pub bearing: f64,
}

/// A kept pair: the fused point and where it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoMatch {
    /// Refined point, vehicle frame, metres.
    pub point: Point,
    /// The closed-form point of Eq. StereoMeasurements, vehicle frame, for comparison.
    pub closed_form: Point,
    /// Mean of the two measured ranges, metres (what `d_min` is taken over).
    pub range: f64,
    /// Residual norm after refinement, metres.
    pub residual: f64,
}

/// Everything the matcher found in one ping pair.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StereoMatches {
    /// Kept pairs.
    pub matches: Vec<StereoMatch>,
    /// Horizontal features inside the vertical sonar's fan.
    pub overlap_horizontal: usize,
    /// Vertical features inside the horizontal sonar's fan.
    pub overlap_vertical: usize,
    /// Pairs formed by range association (kept + dropped + unconfirmed).
    pub pairs: usize,
    /// Pairs dropped by the residual gate or because the point left a fan.
    pub dropped: usize,
    /// Pairs dropped because recent keyframes did not see them again (ghosts; only with
    /// a re-observation test, [`match_stereo_confirmed`]).
    pub unconfirmed: usize,
    /// Smallest range among kept pairs, metres; infinite when there is none.
    pub d_min: f64,
}

/// Matches the features of a horizontal and a vertical ping.
pub fn match_stereo(
    horizontal: &[SonarFeature],
    vertical: &[SonarFeature],
    h_mount: &SonarMount,
    v_mount: &SonarMount,
    tolerance: MatchTolerance,
    params: &StereoParams,
) -> StereoMatches {
    match_stereo_confirmed(
        (horizontal, vertical),
        (h_mount, v_mount),
        tolerance,
        params,
        |_| true,
    )
}

/// [`match_stereo`], keeping only the pairs whose point `confirm` accepts. The test runs
/// on the point where the bearing half-planes meet the horizontal range sphere (within a
/// range tolerance of the refined one) before refinement, so a rejected pair costs no
/// Gauss–Newton steps.
pub fn match_stereo_confirmed(
    (horizontal, vertical): (&[SonarFeature], &[SonarFeature]),
    (h_mount, v_mount): (&SonarMount, &SonarMount),
    tolerance: MatchTolerance,
    params: &StereoParams,
    mut confirm: impl FnMut(&Point) -> bool,
) -> StereoMatches {
    let geometry = PairGeometry::new(h_mount, v_mount);
    let in_fan =
        |f: &&SonarFeature, companion: &SonarMount| f.bearing.abs() <= 0.5 * companion.vertical_aperture();
    // (range as seen from the horizontal sonar, feature), sorted by that range.
    let mut h: Vec<(f64, &SonarFeature)> = horizontal
        .iter()
        .filter(|f| in_fan(f, v_mount))
        .map(|f| (f.range, f))
        .collect();
    let mut v: Vec<(f64, &SonarFeature)> = vertical
        .iter()
        .filter(|f| in_fan(f, h_mount))
        .map(|f| (geometry.range_from_horizontal(f), f))
        .collect();
    h.sort_by(|a, b| a.0.total_cmp(&b.0));
    v.sort_by(|a, b| a.0.total_cmp(&b.0));

    let mut out = StereoMatches {
        overlap_horizontal: h.len(),
        overlap_vertical: v.len(),
        d_min: f64::INFINITY,
        ..Default::default()
    };
    let mut first = 0;
    for &(r_h, fh) in &h {
        while first < v.len() && v[first].0 <= r_h - tolerance.range {
            first += 1;
        }
        for &(_, fv) in v[first..]
            .iter()
            .take_while(|(r_v, _)| *r_v < r_h + tolerance.range)
        {
            out.pairs += 1;
            let start = geometry.bearing_planes_point(fh, fv);
            if !start.is_none_or(|p| confirm(&p)) {
                out.unconfirmed += 1;
                continue;
            }
            match geometry.fuse(fh, fv, start, params.refine_iterations, |range| {
                params.max_residual_factor * tolerance.range.hypot(range * tolerance.bearing)
            }) {
                Some(m) => {
                    out.d_min = out.d_min.min(m.range);
                    out.matches.push(m);
                }
                None => out.dropped += 1,
            }
        }
    }
    out
}

/// The two sonars' extrinsics, prepared for fusing pairs.
struct PairGeometry<'a> {
    h: &'a SonarMount,
    v: &'a SonarMount,
    /// Rotation from the vertical sonar's frame into the horizontal one's.
    r_h_v: nalgebra::UnitQuaternion<f64>,
}

impl<'a> PairGeometry<'a> {
    fn new(h: &'a SonarMount, v: &'a SonarMount) -> Self {
        let r_h_v = h.t_vehicle_sonar().rotation.inverse() * v.t_vehicle_sonar().rotation;
        Self { h, v, r_h_v }
    }

    /// The range from the horizontal sonar of the point at a vertical feature's range
    /// and bearing on the vertical fan's centre plane.
    fn range_from_horizontal(&self, fv: &SonarFeature) -> f64 {
        let p = self.v.t_vehicle_sonar() * sonar_point(fv.range, fv.bearing, 0.0);
        self.h.t_vehicle_sonar().inverse_transform_point(&p).coords.norm()
    }

    fn fuse(
        &self,
        fh: &SonarFeature,
        fv: &SonarFeature,
        start: Option<Point>,
        iterations: usize,
        max_residual: impl Fn(f64) -> f64,
    ) -> Option<StereoMatch> {
        // Closed form: the vertical bearing is the elevation in the horizontal frame
        // (taken through the real rotation, so a −90° roll flips its sign correctly).
        let dir_v = self.r_h_v * Vector3::new(fv.bearing.cos(), fv.bearing.sin(), 0.0);
        let phi = dir_v.z.atan2(dir_v.x.hypot(dir_v.y));
        let mean_range = 0.5 * (fh.range + fv.range);
        let closed_form = self.h.t_vehicle_sonar() * sonar_point(mean_range, fh.bearing, phi);

        // Gauss–Newton from the point where both bearing half-planes meet the horizontal
        // range sphere: exact in three of the four measurements, so two steps reach a
        // micrometre where the closed form, 10 cm off, needs three.
        let mut p = start.unwrap_or(closed_form);
        let mut residual = None;
        for _ in 0..iterations {
            let (e, jac) = self.residuals(&p, fh, fv);
            let jt = jac.transpose();
            let step = (jt * jac).cholesky()?.solve(&(jt * e));
            p -= step;
            // A micrometre is three orders below any sonar's range resolution: a step that
            // small changes neither the point nor its residual measurably.
            if step.norm() < CONVERGED_STEP_M {
                residual = Some(e.norm());
                break;
            }
        }
        let residual = residual.unwrap_or_else(|| self.residuals(&p, fh, fv).0.norm());
        let inside = |mount: &SonarMount| {
            let q = mount.t_vehicle_sonar().inverse_transform_point(&p);
            (q.z / q.coords.norm()).asin().abs() <= 0.5 * mount.vertical_aperture() + 1e-9
        };
        (residual <= max_residual(mean_range) && inside(self.h) && inside(self.v)).then_some(StereoMatch {
            point: p,
            closed_form,
            range: mean_range,
            residual,
        })
    }

    /// The point, in front of the horizontal sonar, where the half-plane of the horizontal
    /// feature's bearing (through that sonar's origin and z axis) and that of the vertical
    /// feature's bearing meet the horizontal feature's range sphere; `None` when the
    /// planes are parallel or the line misses the sphere.
    fn bearing_planes_point(&self, fh: &SonarFeature, fv: &SonarFeature) -> Option<Point> {
        let plane = |mount: &SonarMount, bearing: f64| {
            let t = mount.t_vehicle_sonar();
            let normal = t.rotation * Vector3::new(-bearing.sin(), bearing.cos(), 0.0);
            (normal, normal.dot(&t.translation.vector))
        };
        let ((n_h, c_h), (n_v, c_v)) = (plane(self.h, fh.bearing), plane(self.v, fv.bearing));
        let direction = n_h.cross(&n_v);
        let d2 = direction.norm_squared();
        if d2 < 1e-12 {
            return None;
        }
        let along = n_h.dot(&n_v);
        let on_line = (n_h * (c_h - c_v * along) + n_v * (c_v - c_h * along)) / d2;
        // |on_line + t·direction − o_h| = r_h, the root in front of the horizontal sonar.
        let t_h = self.h.t_vehicle_sonar();
        let w = on_line - t_h.translation.vector;
        let (a, b, c) = (
            d2,
            2.0 * w.dot(&direction),
            w.norm_squared() - fh.range * fh.range,
        );
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return None;
        }
        let forward = t_h.rotation * Vector3::x();
        let t = if direction.dot(&forward) >= 0.0 {
            (-b + disc.sqrt()) / (2.0 * a)
        } else {
            (-b - disc.sqrt()) / (2.0 * a)
        };
        Some(Point::from(on_line + direction * t))
    }

    /// Residuals (metres) of point `p` (vehicle frame) against the four measurements and
    /// their Jacobian.
    fn residuals(
        &self,
        p: &Point,
        fh: &SonarFeature,
        fv: &SonarFeature,
    ) -> (nalgebra::Vector4<f64>, nalgebra::Matrix4x3<f64>) {
        let mut e = nalgebra::Vector4::zeros();
        let mut jac = nalgebra::Matrix4x3::zeros();
        for (k, (mount, f)) in [(self.h, fh), (self.v, fv)].into_iter().enumerate() {
            let t = mount.t_vehicle_sonar();
            let q = t.inverse_transform_point(p);
            let r = q.coords.norm();
            let rho2 = q.x * q.x + q.y * q.y;
            e[2 * k] = r - f.range;
            e[2 * k + 1] = f.range * wrap_angle(bearing_of(&q) - f.bearing);
            // Gradients in the sonar frame, rotated back to the vehicle frame.
            let d_range = t.rotation * (q.coords / r);
            let d_bearing = t.rotation * (Vector3::new(-q.y, q.x, 0.0) * (f.range / rho2));
            jac.set_row(2 * k, &d_range.transpose());
            jac.set_row(2 * k + 1, &d_bearing.transpose());
        }
        (e, jac)
    }
}

fn wrap_angle(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Transform, transform_from_xyz_rpy};

    fn mounts() -> (SonarMount, SonarMount) {
        let a = 130f64.to_radians();
        let e = 20f64.to_radians();
        let h = SonarMount::new(transform_from_xyz_rpy([0.0; 3], [0.0; 3]), a, e, 0.1, 3.0).unwrap();
        let v = SonarMount::new(
            transform_from_xyz_rpy([0.0, 0.0, 0.10], [std::f64::consts::FRAC_PI_2, 0.0, 0.0]),
            a,
            e,
            0.1,
            3.0,
        )
        .unwrap();
        (h, v)
    }

    fn tol(range: f64) -> MatchTolerance {
        MatchTolerance {
            range,
            bearing: 0.25f64.to_radians(),
        }
    }

    /// The exact feature a sonar would report for a point of the vehicle frame.
    fn feature_of(mount: &SonarMount, p: &Point) -> SonarFeature {
        let q = mount.t_vehicle_sonar().inverse_transform_point(p);
        SonarFeature {
            range: q.coords.norm(),
            bearing: bearing_of(&q),
            intensity: 100.0,
            range_bin: 0,
            beam: 0,
        }
    }

    #[test]
    fn refinement_recovers_the_point_the_closed_form_misses() {
        let (h, v) = mounts();
        for target in [
            Point::new(2.0, 0.10, 0.15),
            Point::new(1.2, -0.15, 0.05),
            Point::new(2.8, 0.3, 0.2),
        ] {
            let (fh, fv) = (feature_of(&h, &target), feature_of(&v, &target));
            // Two steps from the bearing planes' point are enough.
            let two_steps = StereoParams {
                refine_iterations: 2,
                ..StereoParams::default()
            };
            let m = match_stereo(&[fh], &[fv], &h, &v, tol(0.05), &two_steps);
            assert_eq!((m.pairs, m.matches.len()), (1, 1), "{target}");
            let refined = (m.matches[0].point - target).norm();
            let closed = (m.matches[0].closed_form - target).norm();
            assert!(refined < 1e-6, "refined error {refined} m at {target}");
            assert!(closed > 0.02, "closed form error only {closed} m at {target}");
        }
    }

    #[test]
    fn ranges_split_by_the_sonar_offset_still_pair() {
        // 9.6° up at 1 m: the two sonars' ranges differ by 12 mm, twice the tolerance.
        let (h, v) = mounts();
        let target = Point::new(1.0, 0.0, 0.17);
        let (fh, fv) = (feature_of(&h, &target), feature_of(&v, &target));
        assert!((fh.range - fv.range).abs() > 0.011);
        let m = match_stereo(&[fh], &[fv], &h, &v, tol(0.006), &StereoParams::default());
        assert_eq!(m.matches.len(), 1);
        assert!((m.matches[0].point - target).norm() < 1e-6);
    }

    #[test]
    fn refinement_stays_within_millimetres_under_quantisation() {
        // Ranges quantised to 6 mm bins and bearings to 0.25° beams, as a real ping gives.
        let (h, v) = mounts();
        let q = |f: SonarFeature| SonarFeature {
            range: (f.range / 0.006).round() * 0.006,
            bearing: (f.bearing / 0.25f64.to_radians()).round() * 0.25f64.to_radians(),
            ..f
        };
        let mut worst_refined: f64 = 0.0;
        let mut best_closed = f64::INFINITY;
        let mut matched = 0;
        for k in 0..20 {
            let target = Point::new(
                1.0 + 0.09 * k as f64,
                -0.15 + 0.015 * k as f64,
                0.12 - 0.005 * k as f64,
            );
            let (fh, fv) = (q(feature_of(&h, &target)), q(feature_of(&v, &target)));
            let m = match_stereo(&[fh], &[fv], &h, &v, tol(0.006), &StereoParams::default());
            matched += usize::from(!m.matches.is_empty());
            let found = m
                .matches
                .first()
                .unwrap_or_else(|| panic!("no match for {target}"));
            worst_refined = worst_refined.max((found.point - target).norm());
            best_closed = best_closed.min((found.closed_form - target).norm());
        }
        // With 6 mm tolerance every pair is found, bin edges and the 10 cm offset notwithstanding.
        assert_eq!(matched, 20);
        // Half a beam (0.125°) at 2.7 m is 5.9 mm: the refinement is as good as the data.
        assert!(worst_refined < 0.008, "refined within {worst_refined} m");
        assert!(best_closed > 0.02, "closed form within {best_closed} m");
    }

    #[test]
    fn cartesian_product_within_a_bin_and_inconsistent_pairs_dropped() {
        let (h, v) = mounts();
        let a = Point::new(2.0, 0.1, 0.05);
        let b = Point::new(2.0, -0.1, 0.12);
        let (ha, hb, va, vb) = (
            feature_of(&h, &a),
            feature_of(&h, &b),
            feature_of(&v, &a),
            feature_of(&v, &b),
        );
        let m = match_stereo(&[ha, hb], &[va, vb], &h, &v, tol(0.05), &StereoParams::default());
        assert_eq!(m.pairs, 4);
        // The true pairs survive with the exact point; ghosts are kept only if consistent.
        for target in [a, b] {
            assert!(
                m.matches.iter().any(|x| (x.point - target).norm() < 1e-6),
                "{target}"
            );
        }
        assert_eq!(m.pairs, m.matches.len() + m.dropped + m.unconfirmed);
        // A range far from any consistent geometry is dropped by the residual gate.
        let off = SonarFeature {
            range: va.range + 0.04,
            ..va
        };
        let m = match_stereo(
            &[ha],
            &[off],
            &h,
            &v,
            tol(0.05),
            &StereoParams {
                max_residual_factor: 0.2,
                ..Default::default()
            },
        );
        assert_eq!((m.pairs, m.matches.len(), m.dropped), (1, 0, 1));
        assert!(m.d_min.is_infinite());
    }

    #[test]
    fn a_ghost_at_the_crossing_is_not_seen_again_from_another_pose_and_both_targets_are() {
        use crate::fusion::reobservation::Reobservation;
        use crate::fusion::{ReobservationParams, SonarHistory, SonarReturns, SonarView};
        let (h, v) = mounts();
        // Two targets at one range, 9° apart in bearing and 10° in elevation: the all-pairs
        // association of one ping pair forms the two true points and two ghosts.
        let a = sonar_point(2.0, 4f64.to_radians(), -3f64.to_radians());
        let b = sonar_point(2.0, -5f64.to_radians(), 7f64.to_radians());
        let features = |t_map_vehicle: &Transform| {
            let local = |p: &Point| t_map_vehicle.inverse_transform_point(p);
            (
                [feature_of(&h, &local(&a)), feature_of(&h, &local(&b))],
                [feature_of(&v, &local(&a)), feature_of(&v, &local(&b))],
            )
        };
        let here = Transform::identity();
        let (fh, fv) = features(&here);
        let all = match_stereo(&fh, &fv, &h, &v, tol(0.006), &StereoParams::default());
        assert_eq!(all.matches.len(), 4, "two true points and two ghosts");

        // Matches kept by a history of one past view.
        let tolerance = tol(0.006);
        let kept_after = |view: SonarView| {
            let mut history = SonarHistory::new();
            history.push(view, 3);
            let test = Reobservation::new(
                &history,
                (&h, &v),
                &here,
                tolerance,
                ReobservationParams::default(),
            );
            match_stereo_confirmed((&fh, &fv), (&h, &v), tolerance, &StereoParams::default(), |p| {
                test.confirms(p)
            })
        };

        // A keyframe 15 cm to the side (the paper's 5 cm gate: three keyframes before).
        let before = transform_from_xyz_rpy([0.0, -0.15, 0.0], [0.0; 3]);
        let (ph, pv) = features(&before);
        let kept = kept_after(SonarView {
            t_map_vehicle: before,
            horizontal: SonarReturns::new(&ph),
            vertical: SonarReturns::new(&pv),
        });
        assert_eq!((kept.matches.len(), kept.unconfirmed), (2, 2), "{kept:?}");
        for target in [a, b] {
            assert!(
                kept.matches.iter().any(|m| (m.point - target).norm() < 1e-6),
                "{target} kept"
            );
        }
        // A view that never had the points inside its fans confirms nothing away.
        let kept = kept_after(SonarView {
            t_map_vehicle: transform_from_xyz_rpy([0.0; 3], [0.0, 0.0, std::f64::consts::PI]),
            horizontal: SonarReturns::default(),
            vertical: SonarReturns::default(),
        });
        assert_eq!(kept.matches.len(), 4);
    }

    #[test]
    fn only_features_inside_the_companions_fan_count_and_d_min_is_the_nearest() {
        let (h, v) = mounts();
        let near = Point::new(1.0, 0.05, 0.05);
        let far = Point::new(2.5, 0.05, 0.1);
        let wide = Point::new(2.0, 1.5, 0.0); // 37° off axis: outside the vertical fan
        let hs = [feature_of(&h, &near), feature_of(&h, &far), feature_of(&h, &wide)];
        let vs = [feature_of(&v, &near), feature_of(&v, &far)];
        let m = match_stereo(&hs, &vs, &h, &v, tol(0.02), &StereoParams::default());
        assert_eq!(m.overlap_horizontal, 2);
        assert_eq!(m.overlap_vertical, 2);
        assert_eq!(m.matches.len(), 2);
        let expected = 0.5 * (hs[0].range + vs[0].range);
        assert!((m.d_min - expected).abs() < 1e-12);
    }
}
