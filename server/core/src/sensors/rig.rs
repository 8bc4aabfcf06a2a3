//! The vehicle's sensor rig: two sonars at 90° and a camera, each with its extrinsic.

use crate::error::{FieldError, non_negative, positive};
use crate::geometry::Transform;
use crate::sensors::PinholeCamera;

/// Which of the rig's two sonars.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SonarRole {
    /// Fan in the vehicle's x–y plane.
    Horizontal,
    /// Fan in the vehicle's x–z plane.
    Vertical,
}

/// One imaging sonar and where it sits on the vehicle.
#[derive(Debug, Clone, PartialEq)]
pub struct SonarMount {
    t_vehicle_sonar: Transform,
    horizontal_aperture: f64,
    vertical_aperture: f64,
    min_range: f64,
    max_range: f64,
}

impl SonarMount {
    /// A sonar with extrinsic `T_vehicle_sonar`, its fan's opening (horizontal aperture,
    /// radians, across the bearings) and thickness (vertical aperture, radians, across
    /// elevation), and the ranges it reports (metres, `0 ≤ min < max`).
    pub fn new(
        t_vehicle_sonar: Transform,
        horizontal_aperture: f64,
        vertical_aperture: f64,
        min_range: f64,
        max_range: f64,
    ) -> Result<Self, FieldError> {
        const WHAT: &str = "sonar mount";
        check_transform(WHAT, "t_vehicle_sonar", &t_vehicle_sonar)?;
        if !(horizontal_aperture > 0.0 && horizontal_aperture < std::f64::consts::TAU) {
            return Err(FieldError::new(
                WHAT,
                "horizontal_aperture",
                format_args!("must be in (0, 2π) rad, got {horizontal_aperture}"),
            ));
        }
        if !(vertical_aperture > 0.0 && vertical_aperture < std::f64::consts::PI) {
            return Err(FieldError::new(
                WHAT,
                "vertical_aperture",
                format_args!("must be in (0, π) rad, got {vertical_aperture}"),
            ));
        }
        non_negative(WHAT, "min_range", min_range)?;
        positive(WHAT, "max_range", max_range)?;
        if max_range <= min_range {
            return Err(FieldError::new(
                WHAT,
                "max_range",
                format_args!("must exceed min_range ({min_range}), got {max_range}"),
            ));
        }
        Ok(Self {
            t_vehicle_sonar,
            horizontal_aperture,
            vertical_aperture,
            min_range,
            max_range,
        })
    }

    /// Extrinsic: sonar frame → vehicle frame.
    pub fn t_vehicle_sonar(&self) -> &Transform {
        &self.t_vehicle_sonar
    }
    /// Fan opening across bearings, radians.
    pub fn horizontal_aperture(&self) -> f64 {
        self.horizontal_aperture
    }
    /// Fan thickness across elevation, radians (paper: 20°).
    pub fn vertical_aperture(&self) -> f64 {
        self.vertical_aperture
    }
    /// Closest range reported, metres.
    pub fn min_range(&self) -> f64 {
        self.min_range
    }
    /// Farthest range reported, metres.
    pub fn max_range(&self) -> f64 {
        self.max_range
    }

    /// The same sonar at another (finite) extrinsic, e.g. one read from `/tf_static`.
    pub fn with_extrinsic(&self, t_vehicle_sonar: Transform) -> Self {
        Self {
            t_vehicle_sonar,
            ..self.clone()
        }
    }
}

/// The camera, its intrinsics and extrinsic `T_vehicle_camera` (to the optical frame).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraMount {
    t_vehicle_camera: Transform,
    model: PinholeCamera,
}

impl CameraMount {
    /// A camera at `t_vehicle_camera` (optical frame → vehicle frame).
    pub fn new(t_vehicle_camera: Transform, model: PinholeCamera) -> Result<Self, FieldError> {
        check_transform("camera mount", "t_vehicle_camera", &t_vehicle_camera)?;
        Ok(Self {
            t_vehicle_camera,
            model,
        })
    }
    /// Optical frame → vehicle frame.
    pub fn t_vehicle_camera(&self) -> &Transform {
        &self.t_vehicle_camera
    }
    /// Intrinsics and distortion.
    pub fn model(&self) -> &PinholeCamera {
        &self.model
    }

    /// The same camera at another (finite) extrinsic, e.g. one read from `/tf_static`.
    pub fn with_extrinsic(&self, t_vehicle_camera: Transform) -> Self {
        Self {
            t_vehicle_camera,
            ..self.clone()
        }
    }
}

/// Refuses a transform with a non-finite component (a unit quaternion is unit by type,
/// but NaN passes through it).
fn check_transform(what: &'static str, field: &str, t: &Transform) -> Result<(), FieldError> {
    let values = t.translation.vector.iter().chain(t.rotation.coords.iter());
    if values.into_iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(FieldError::new(what, field, "has a non-finite component"))
    }
}

/// A vehicle's sensors: horizontal and vertical sonar, and optionally a camera.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleRig {
    /// A name for logs, e.g. "tank".
    pub name: String,
    /// The sonar whose fan lies in the vehicle's x–y plane.
    pub horizontal: SonarMount,
    /// The sonar whose fan lies in the vehicle's x–z plane.
    pub vertical: SonarMount,
    /// The camera; `None` for a sonar-only vehicle.
    pub camera: Option<CameraMount>,
}

impl VehicleRig {
    /// The sonar of a role.
    pub fn sonar(&self, role: SonarRole) -> &SonarMount {
        match role {
            SonarRole::Horizontal => &self.horizontal,
            SonarRole::Vertical => &self.vertical,
        }
    }
}
