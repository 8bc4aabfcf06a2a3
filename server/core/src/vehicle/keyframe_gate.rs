//! The keyframe gate (ALGORITHM.md §9): a frame set becomes a keyframe when its vehicle
//! moved or turned enough since the vehicle's last keyframe.

use crate::error::{FieldError, non_negative};
use crate::geometry::{Transform, pose_difference};

/// One vehicle's gate.
#[derive(Debug, Clone)]
pub struct KeyframeGate {
    min_translation: f64,
    min_rotation: f64,
    last: Option<Transform>,
}

impl KeyframeGate {
    /// A gate that opens after more than `min_translation` metres or `min_rotation`
    /// radians (the paper: 5 cm, 10°).
    pub fn new(min_translation: f64, min_rotation: f64) -> Result<Self, FieldError> {
        const WHAT: &str = "keyframe gate";
        non_negative(WHAT, "min_translation", min_translation)?;
        non_negative(WHAT, "min_rotation", min_rotation)?;
        Ok(Self {
            min_translation,
            min_rotation,
            last: None,
        })
    }

    /// The paper's gate: 5 cm or 10°.
    pub fn paper() -> Self {
        Self {
            min_translation: 0.05,
            min_rotation: 10f64.to_radians(),
            last: None,
        }
    }

    /// The pose of the last keyframe, if any.
    pub fn reference(&self) -> Option<Transform> {
        self.last
    }

    /// Sets the pose of the last keyframe (a restored pipeline's).
    pub fn set_reference(&mut self, reference: Option<Transform>) {
        self.last = reference;
    }

    /// Whether a frame at `pose` is a keyframe; if so it becomes the reference.
    pub fn admit(&mut self, pose: &Transform) -> bool {
        let open = self.last.is_none_or(|last| {
            let (moved, turned) = pose_difference(&last, pose);
            moved > self.min_translation || turned > self.min_rotation
        });
        if open {
            self.last = Some(*pose);
        }
        open
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::transform_from_xyz_rpy;

    #[test]
    fn opens_on_distance_or_turn_from_the_last_keyframe() {
        let mut gate = KeyframeGate::paper();
        let at =
            |x: f64, yaw_deg: f64| transform_from_xyz_rpy([x, 0.0, 0.0], [0.0, 0.0, yaw_deg.to_radians()]);
        assert!(gate.admit(&at(0.0, 0.0)), "the first frame is a keyframe");
        assert!(!gate.admit(&at(0.03, 0.0)));
        assert!(
            !gate.admit(&at(0.049, 9.0)),
            "still measured from the first keyframe"
        );
        assert!(gate.admit(&at(0.051, 0.0)));
        assert!(!gate.admit(&at(0.051, 9.9)));
        assert!(gate.admit(&at(0.051, 10.1)));
    }

    #[test]
    fn refuses_bad_thresholds() {
        assert_eq!(KeyframeGate::new(-0.1, 0.1).unwrap_err().field, "min_translation");
        assert_eq!(
            KeyframeGate::new(0.1, f64::NAN).unwrap_err().field,
            "min_rotation"
        );
    }
}
