//! Reading a [`VehicleRig`] from TOML (see `deploy/rigs/*.toml`).
//!
//! Angles in the file are degrees (people write them so); the rig itself holds radians.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::FieldError;
use crate::geometry::transform_from_xyz_rpy;
use crate::sensors::{CameraMount, PinholeCamera, SonarMount, VehicleRig};

/// Why a rig file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum RigFileError {
    /// The file could not be read.
    #[error("cannot read rig file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The text is not valid TOML, or a key is unknown, missing or of the wrong type.
    #[error("rig file {origin}: {source}")]
    Syntax {
        /// The file, or "<text>".
        origin: String,
        /// The parser's message, with line and key.
        source: Box<toml::de::Error>,
    },
    /// The values parse but are not a valid rig.
    #[error("rig file {origin}: {source}")]
    Invalid {
        /// The file, or "<text>".
        origin: String,
        /// The field and what is wrong.
        source: FieldError,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RigToml {
    name: String,
    horizontal_sonar: SonarToml,
    vertical_sonar: SonarToml,
    camera: Option<CameraToml>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SonarToml {
    xyz: [f64; 3],
    rpy_deg: [f64; 3],
    horizontal_aperture_deg: f64,
    vertical_aperture_deg: f64,
    min_range: f64,
    max_range: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraToml {
    xyz: [f64; 3],
    rpy_deg: [f64; 3],
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    /// k1, k2, p1, p2, k3.
    distortion: [f64; 5],
}

impl VehicleRig {
    /// Reads a rig from a TOML file.
    pub fn from_toml_file(path: &Path) -> Result<Self, RigFileError> {
        let text = std::fs::read_to_string(path).map_err(|source| RigFileError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::parse_toml(&text, &path.display().to_string())
    }

    /// Reads a rig from TOML text; `origin` names it in errors.
    pub fn parse_toml(text: &str, origin: &str) -> Result<Self, RigFileError> {
        let raw: RigToml = toml::from_str(text).map_err(|e| RigFileError::Syntax {
            origin: origin.to_owned(),
            source: Box::new(e),
        })?;
        raw.into_rig().map_err(|source| RigFileError::Invalid {
            origin: origin.to_owned(),
            source,
        })
    }
}

impl RigToml {
    fn into_rig(self) -> Result<VehicleRig, FieldError> {
        Ok(VehicleRig {
            name: self.name,
            horizontal: self
                .horizontal_sonar
                .into_mount()
                .map_err(|e| e.within("horizontal_sonar"))?,
            vertical: self
                .vertical_sonar
                .into_mount()
                .map_err(|e| e.within("vertical_sonar"))?,
            camera: self
                .camera
                .map(CameraToml::into_mount)
                .transpose()
                .map_err(|e| e.within("camera"))?,
        })
    }
}

fn checked_pose(
    what: &'static str,
    xyz: [f64; 3],
    rpy_deg: [f64; 3],
) -> Result<crate::geometry::Transform, FieldError> {
    for (k, v) in xyz.iter().enumerate() {
        crate::error::finite(what, &format!("xyz[{k}]"), *v)?;
    }
    for (k, v) in rpy_deg.iter().enumerate() {
        crate::error::finite(what, &format!("rpy_deg[{k}]"), *v)?;
    }
    Ok(transform_from_xyz_rpy(xyz, rpy_deg.map(f64::to_radians)))
}

impl SonarToml {
    fn into_mount(self) -> Result<SonarMount, FieldError> {
        let pose = checked_pose("sonar mount", self.xyz, self.rpy_deg)?;
        SonarMount::new(
            pose,
            self.horizontal_aperture_deg.to_radians(),
            self.vertical_aperture_deg.to_radians(),
            self.min_range,
            self.max_range,
        )
        .map_err(|e| FieldError {
            field: e.field.replace("aperture", "aperture_deg"),
            ..e
        })
    }
}

impl CameraToml {
    fn into_mount(self) -> Result<CameraMount, FieldError> {
        CameraMount::new(
            checked_pose("camera", self.xyz, self.rpy_deg)?,
            PinholeCamera::new(
                self.width,
                self.height,
                [self.fx, self.fy],
                [self.cx, self.cy],
                self.distortion,
            )?,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Point;

    const TANK: &str = include_str!("../../../../deploy/rigs/tank.toml");
    const MARINA: &str = include_str!("../../../../deploy/rigs/marina.toml");

    #[test]
    fn the_shipped_rigs_read_and_have_the_papers_geometry() {
        for text in [TANK, MARINA] {
            let rig = VehicleRig::parse_toml(text, "shipped").unwrap();
            for sonar in [&rig.horizontal, &rig.vertical] {
                assert!((sonar.horizontal_aperture().to_degrees() - 130.0).abs() < 1e-9);
                assert!((sonar.vertical_aperture().to_degrees() - 20.0).abs() < 1e-9);
                assert_eq!(sonar.max_range(), 3.0);
            }
            // 10 cm between the sonars; camera 15 cm below and 15 cm beside them.
            let h = rig.horizontal.t_vehicle_sonar().translation.vector;
            let v = rig.vertical.t_vehicle_sonar().translation.vector;
            assert!(((h - v).norm() - 0.10).abs() < 1e-12);
            let cam = rig.camera.as_ref().unwrap();
            let c = cam.t_vehicle_camera().translation.vector - h;
            assert!((c.z.abs() - 0.15).abs() < 1e-12 && (c.y.abs() - 0.15).abs() < 1e-12);
            // The vertical sonar's bearing axis (its y) points up; the camera looks forward.
            let up = rig.vertical.t_vehicle_sonar().rotation * nalgebra::Vector3::y();
            assert!((up - nalgebra::Vector3::z()).norm() < 1e-12);
            let ahead = cam.t_vehicle_camera().rotation * nalgebra::Vector3::z();
            assert!((ahead - nalgebra::Vector3::x()).norm() < 1e-12);
            // A point 2 m ahead projects near the image centre.
            let p = cam.t_vehicle_camera().inverse() * Point::new(2.0, c.y, c.z);
            let uv = cam.model().project(&p).unwrap();
            assert!((uv.x - 480.0).abs() < 1.0 && (uv.y - 270.0).abs() < 1.0, "{uv}");
        }
    }

    #[test]
    fn errors_name_the_field() {
        let bad = TANK.replace("vertical_aperture_deg = 20.0", "vertical_aperture_deg = -20.0");
        let err = VehicleRig::parse_toml(&bad, "t").unwrap_err();
        assert!(
            err.to_string().contains("horizontal_sonar.vertical_aperture_deg"),
            "{err}"
        );
        let bad = TANK.replace("fx = ", "fx = -");
        assert!(
            VehicleRig::parse_toml(&bad, "t")
                .unwrap_err()
                .to_string()
                .contains("camera.fx")
        );
        let bad = TANK.replace("min_range", "minimum_range");
        assert!(
            VehicleRig::parse_toml(&bad, "t")
                .unwrap_err()
                .to_string()
                .contains("minimum_range")
        );
        assert!(matches!(
            VehicleRig::from_toml_file(Path::new("/nonexistent.toml")),
            Err(RigFileError::Io { .. })
        ));
    }
}
