//! Ghost rejection by re-observation (beyond the paper; docs/fidelity.md).
//!
//! Range-only association pairs every horizontal return with every vertical return in its
//! range window. When several members stand at one range (two piles, a beam across them)
//! the cross pairs are *ghosts*: points at the bearing of one member and the elevation of
//! another, where nothing is. From one ping pair a ghost cannot be told from a surface —
//! each of its two measurements is a real return — but from another pose it can: a ghost
//! built from returns `Δθ` apart in bearing moves, for a sideways baseline `b`, by about
//! `b·Δθ` in range against the return that made it, while a real surface is seen again
//! where it is. So a stereo point is kept only if the recent keyframes that had it inside
//! both fans mostly saw returns there, in both sonars, within the measurement resolution
//! plus the navigation error between the two poses.

use std::collections::VecDeque;

use crate::error::{FieldError, non_negative};
use crate::fusion::{MatchTolerance, SonarFeature};
use crate::geometry::{Point, Transform, bearing_of};
use crate::sensors::SonarMount;

/// Settings of the re-observation test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReobservationParams {
    /// Past keyframes each stereo point is checked against (6: with the paper's 5 cm
    /// keyframe gate, baselines up to 30 cm, which move a ghost of returns 5° apart by up
    /// to 2.6 cm, four times the tank sonars' 6 mm range resolution).
    pub keyframes: usize,
    /// Navigation error between keyframes a few seconds apart, metres (0.002: a
    /// DVL-aided vehicle drifts well under 1 % of the 30 cm it moves meanwhile): widens
    /// the range window, and the bearing window by its angle at the point's range.
    pub position_tolerance: f64,
    /// Heading error between those keyframes, radians (0.2°): widens the bearing window.
    pub heading_tolerance: f64,
}

impl Default for ReobservationParams {
    fn default() -> Self {
        Self {
            keyframes: 6,
            position_tolerance: 0.002,
            heading_tolerance: 0.2f64.to_radians(),
        }
    }
}

impl ReobservationParams {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), FieldError> {
        const WHAT: &str = "reobservation";
        if !(1..=32).contains(&self.keyframes) {
            return Err(FieldError::new(
                WHAT,
                "keyframes",
                format_args!("must be in 1..=32, got {}", self.keyframes),
            ));
        }
        non_negative(WHAT, "position_tolerance", self.position_tolerance)?;
        non_negative(WHAT, "heading_tolerance", self.heading_tolerance)?;
        Ok(())
    }
}

/// One sonar's returns of one keyframe, sorted by range.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SonarReturns {
    /// `(range m, bearing rad)` of each feature, in range order.
    returns: Vec<(f32, f32)>,
}

impl SonarReturns {
    /// The returns of these features.
    pub fn new(features: &[SonarFeature]) -> Self {
        Self::from_returns(
            features
                .iter()
                .map(|f| (f.range as f32, f.bearing as f32))
                .collect(),
        )
    }

    /// `(range, bearing)` pairs, in range order (for snapshots).
    pub fn returns(&self) -> &[(f32, f32)] {
        &self.returns
    }

    /// Returns read back from [`Self::returns`] (sorted again, whatever their order).
    pub fn from_returns(mut returns: Vec<(f32, f32)>) -> Self {
        returns.sort_by(|a, b| a.0.total_cmp(&b.0));
        Self { returns }
    }

    /// Whether a return lies within `window_range` of `range` and `window_bearing` of
    /// `bearing`.
    fn any_near(&self, range: f64, bearing: f64, window_range: f64, window_bearing: f64) -> bool {
        let first = self
            .returns
            .partition_point(|r| f64::from(r.0) < range - window_range);
        self.returns[first..]
            .iter()
            .take_while(|r| f64::from(r.0) <= range + window_range)
            .any(|r| (f64::from(r.1) - bearing).abs() <= window_bearing)
    }
}

/// What one past keyframe saw: its pose and both sonars' returns.
#[derive(Debug, Clone, PartialEq)]
pub struct SonarView {
    /// `T_map_vehicle` of the keyframe.
    pub t_map_vehicle: Transform,
    /// The horizontal sonar's returns.
    pub horizontal: SonarReturns,
    /// The vertical sonar's returns.
    pub vertical: SonarReturns,
}

/// The views of the last few keyframes of one vehicle, newest last.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SonarHistory {
    views: VecDeque<SonarView>,
}

impl SonarHistory {
    /// An empty history.
    pub fn new() -> Self {
        Self::default()
    }

    /// The views held, oldest first.
    pub fn views(&self) -> impl Iterator<Item = &SonarView> {
        self.views.iter()
    }

    /// Adds the newest view, keeping at most `capacity`.
    pub fn push(&mut self, view: SonarView, capacity: usize) {
        self.views.push_back(view);
        while self.views.len() > capacity {
            self.views.pop_front();
        }
    }

    /// Whether no view is held.
    pub fn is_empty(&self) -> bool {
        self.views.is_empty()
    }
}

/// The test of one frame set's stereo points against a history.
pub(crate) struct Reobservation<'a> {
    history: &'a SonarHistory,
    h: &'a SonarMount,
    v: &'a SonarMount,
    /// For each past view, `T_pastvehicle_vehicle`: this frame's vehicle frame into it.
    relative: Vec<Transform>,
    tolerance: MatchTolerance,
    params: ReobservationParams,
}

impl<'a> Reobservation<'a> {
    pub(crate) fn new(
        history: &'a SonarHistory,
        (h, v): (&'a SonarMount, &'a SonarMount),
        t_map_vehicle: &Transform,
        tolerance: MatchTolerance,
        params: ReobservationParams,
    ) -> Self {
        let relative = history
            .views
            .iter()
            .map(|view| view.t_map_vehicle.inverse() * t_map_vehicle)
            .collect();
        Self {
            history,
            h,
            v,
            relative,
            tolerance,
            params,
        }
    }

    /// Whether a stereo point (this frame's vehicle frame) is seen again: of the past
    /// views that had it inside both fans, at least half saw a return there in both
    /// sonars. A point no past view had inside both fans is kept.
    pub(crate) fn confirms(&self, point: &Point) -> bool {
        let (mut inside, mut seen) = (0usize, 0usize);
        let mut left = self.relative.len();
        for (view, relative) in self.history.views.iter().zip(&self.relative) {
            // Decided whatever the remaining views show: kept even if every one had the
            // point inside and saw nothing, or dropped even if every one saw it.
            if 2 * seen >= inside + left || 2 * seen + left < inside {
                break;
            }
            left -= 1;
            let p = relative * point;
            let (Some(in_v), Some(in_h)) = (self.in_fan(self.v, &p), self.in_fan(self.h, &p)) else {
                continue;
            };
            inside += 1;
            // The vertical sonar first: it is the one a ghost usually fails (fidelity.md).
            seen += usize::from(self.near(&view.vertical, in_v) && self.near(&view.horizontal, in_h));
        }
        inside == 0 || 2 * seen >= inside
    }

    /// The point's `(range, bearing)` in a sonar when it lies inside the fan, shrunk by
    /// the bearing window so that a return at the edge is not expected of a beam that
    /// barely covers it.
    fn in_fan(&self, mount: &SonarMount, p: &Point) -> Option<(f64, f64)> {
        let q = mount.t_vehicle_sonar().inverse_transform_point(p);
        let range = q.coords.norm();
        if !(mount.min_range()..=mount.max_range()).contains(&range)
            || q.z.abs() > range * (0.5 * mount.vertical_aperture()).sin()
        {
            return None;
        }
        let bearing = bearing_of(&q);
        (bearing.abs() <= 0.5 * mount.horizontal_aperture() - self.window_bearing(range))
            .then_some((range, bearing))
    }

    fn window_bearing(&self, range: f64) -> f64 {
        self.tolerance.bearing + self.params.heading_tolerance + self.params.position_tolerance / range
    }

    fn near(&self, returns: &SonarReturns, (range, bearing): (f64, f64)) -> bool {
        returns.any_near(
            range,
            bearing,
            self.tolerance.range + self.params.position_tolerance,
            self.window_bearing(range),
        )
    }
}
