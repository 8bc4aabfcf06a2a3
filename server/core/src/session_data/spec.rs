//! How a mapping session is configured: a preset, one of the paper's five methods, the
//! parameters that override the preset, and where camera regions come from.

use std::fmt;
use std::path::PathBuf;

use crate::Method;
use crate::error::FieldError;
use crate::fusion::FusionParams;
use crate::mapping::{GpParams, OccupancyMap, new_map_with};

/// Where a session's camera regions come from.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Segmentation {
    /// The label mask each frame carries (computed on the vehicle).
    #[default]
    VehicleMasks,
    /// None: camera frames are ignored.
    None,
    /// A YOLO-seg ONNX model run by the server.
    Onnx(PathBuf),
}

impl Segmentation {
    /// Parses `vehicle-masks`, `none` or `onnx:<path>`; empty is `vehicle-masks`.
    pub fn parse(text: &str) -> Result<Self, FieldError> {
        match text {
            "" | "vehicle-masks" => Ok(Self::VehicleMasks),
            "none" => Ok(Self::None),
            _ => match text.strip_prefix("onnx:") {
                Some(path) if !path.is_empty() => Ok(Self::Onnx(PathBuf::from(path))),
                _ => Err(FieldError::new(
                    "session spec",
                    "segmentation",
                    format_args!(
                        "must be \"vehicle-masks\", \"none\" or \"onnx:<model path>\", got {text:?}"
                    ),
                )),
            },
        }
    }
}

impl fmt::Display for Segmentation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Segmentation::VehicleMasks => f.write_str("vehicle-masks"),
            Segmentation::None => f.write_str("none"),
            Segmentation::Onnx(path) => write!(f, "onnx:{}", path.display()),
        }
    }
}

/// Map parameters that override the preset's; `None` keeps the preset's value.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MapOverrides {
    /// Voxel edge, metres.
    pub resolution: Option<f64>,
    /// Kernel signal variance σ_f².
    pub signal_variance: Option<f64>,
    /// Kernel length scale ℓ, metres.
    pub length_scale: Option<f64>,
    /// Free below this probability.
    pub free_threshold: Option<f64>,
    /// Occupied above this probability.
    pub occupied_threshold: Option<f64>,
    /// Hits farther than this are ignored, metres.
    pub max_range: Option<f64>,
}

/// Confidences α that override the preset's.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ConfidenceOverrides {
    /// Stereo matches Q_ss.
    pub stereo: Option<f64>,
    /// Elevation-arc samples Q_s.
    pub elevation_arc: Option<f64>,
    /// Image expansion Q_e.
    pub image_expansion: Option<f64>,
}

/// Everything a session is created with.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionSpec {
    /// A name for people.
    pub name: String,
    /// Parameter preset: "tank" or "marina".
    pub preset: String,
    /// Which of the five methods maps the session.
    pub method: Method,
    /// Map parameter overrides.
    pub map: MapOverrides,
    /// Confidence overrides.
    pub confidence: ConfidenceOverrides,
    /// Where camera regions come from.
    pub segmentation: Segmentation,
    /// With a model: the class names to keep (all when empty).
    pub classes: Vec<String>,
    /// Keep the raw data: a durable session's log is never trimmed (it is the session's
    /// recording).
    pub retain_raw: bool,
}

impl Default for SessionSpec {
    fn default() -> Self {
        Self {
            name: String::new(),
            preset: "tank".into(),
            method: Method::GpcSsRgb,
            map: MapOverrides::default(),
            confidence: ConfidenceOverrides::default(),
            segmentation: Segmentation::VehicleMasks,
            classes: Vec::new(),
            retain_raw: false,
        }
    }
}

impl SessionSpec {
    /// The fusion parameters: the preset's, with the method's mode and the overrides.
    pub fn fusion_params(&self) -> Result<FusionParams, FieldError> {
        let mut params = FusionParams::preset(&self.preset)?;
        params.mode = self.method.fusion_mode();
        let c = &mut params.confidence;
        for (value, slot) in [
            (self.confidence.stereo, &mut c.alpha_ss),
            (self.confidence.elevation_arc, &mut c.alpha_s),
            (self.confidence.image_expansion, &mut c.alpha_e),
        ] {
            if let Some(v) = value {
                *slot = v;
            }
        }
        params.validate()?;
        Ok(params)
    }

    /// The map parameters: the preset's with the overrides (plain GP for the GP methods).
    pub fn gp_params(&self) -> Result<GpParams, FieldError> {
        let mut gp = GpParams::preset(&self.preset)?;
        let m = &self.map;
        for (value, slot) in [
            (m.resolution, &mut gp.resolution),
            (m.signal_variance, &mut gp.sf2),
            (m.length_scale, &mut gp.ell),
            (m.free_threshold, &mut gp.free_thresh),
            (m.occupied_threshold, &mut gp.occupied_thresh),
            (m.max_range, &mut gp.max_range),
        ] {
            if let Some(v) = value {
                *slot = v;
            }
        }
        if let Some(r) = m.resolution {
            // Free samples follow the voxel size unless the preset spaces them wider.
            gp.free_resolution = gp.free_resolution.max(r);
        }
        gp.validate()?;
        Ok(gp)
    }

    /// A new empty map for the session.
    pub fn new_map(&self) -> Result<Box<dyn OccupancyMap>, FieldError> {
        new_map_with(self.method.backend(), self.gp_params()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::Backend;

    #[test]
    fn segmentation_settings_parse_and_print_back() {
        for text in ["vehicle-masks", "none", "onnx:/models/yolo11n-seg.onnx"] {
            assert_eq!(Segmentation::parse(text).unwrap().to_string(), text);
        }
        assert_eq!(Segmentation::parse("").unwrap(), Segmentation::VehicleMasks);
        for bad in ["onnx:", "yolo", "masks"] {
            let e = Segmentation::parse(bad).unwrap_err();
            assert_eq!(e.field, "segmentation", "{e}");
        }
    }

    #[test]
    fn overrides_reach_the_parameters_and_bad_ones_are_named() {
        let spec = SessionSpec {
            method: Method::OctoSsRgb,
            map: MapOverrides {
                resolution: Some(0.05),
                ..MapOverrides::default()
            },
            confidence: ConfidenceOverrides {
                stereo: Some(40.0),
                ..ConfidenceOverrides::default()
            },
            ..SessionSpec::default()
        };
        assert_eq!(spec.fusion_params().unwrap().confidence.alpha_ss, 40.0);
        let map = spec.new_map().unwrap();
        assert_eq!(map.backend(), Backend::LogOdds);
        assert_eq!(map.grid().resolution(), 0.05);

        let bad = SessionSpec {
            map: MapOverrides {
                resolution: Some(-1.0),
                ..MapOverrides::default()
            },
            ..SessionSpec::default()
        };
        assert_eq!(bad.new_map().unwrap_err().field, "resolution");
        let bad = SessionSpec {
            preset: "lake".into(),
            ..SessionSpec::default()
        };
        assert_eq!(bad.fusion_params().unwrap_err().field, "preset");
    }
}
