//! The camera as the fusion stages use it: vehicle-frame points in, mask pixels out.

use nalgebra::Matrix3;

use crate::geometry::{Point, Transform};
use crate::sensors::{CameraMount, LabelImage, Pixel, RayTable};

/// One frame's camera: its model, extrinsic, pre-computed rays and segmentation mask R.
#[derive(Debug)]
pub(crate) struct CameraView<'a> {
    mount: &'a CameraMount,
    rays: &'a RayTable,
    mask: &'a LabelImage,
}

/// A pixel hit by a projected sample: where, how deep (camera z, metres), which label.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PixelHit {
    pub pixel: Pixel,
    pub depth: f64,
    pub label: u16,
}

/// A rigid transform as a matrix and a vector, for fast repeated application.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FastTransform {
    rotation: Matrix3<f64>,
    translation: nalgebra::Vector3<f64>,
}

impl FastTransform {
    pub fn new(t: &Transform) -> Self {
        Self {
            rotation: *t.rotation.to_rotation_matrix().matrix(),
            translation: t.translation.vector,
        }
    }

    #[inline]
    pub fn apply(&self, p: &Point) -> Point {
        Point::from(self.rotation * p.coords + self.translation)
    }
}

impl<'a> CameraView<'a> {
    pub fn new(mount: &'a CameraMount, rays: &'a RayTable, mask: &'a LabelImage) -> Self {
        Self { mount, rays, mask }
    }

    pub fn mask(&self) -> &LabelImage {
        self.mask
    }

    /// `T_camera_frame` for points of a frame whose extrinsic is `t_vehicle_frame`.
    pub fn camera_from(&self, t_vehicle_frame: &Transform) -> FastTransform {
        FastTransform::new(&(self.mount.t_vehicle_camera().inverse() * t_vehicle_frame))
    }

    /// The pixel a point of the optical frame lands in, with its depth and label
    /// (paper Eq. Tau, with distortion).
    #[inline]
    pub fn hit(&self, p_camera: &Point) -> Option<PixelHit> {
        let pixel = self.mount.model().project_to_pixel(p_camera)?;
        Some(PixelHit {
            pixel,
            depth: p_camera.z,
            label: self.mask.label(pixel),
        })
    }

    /// The vehicle-frame point at camera depth `depth` on a pixel's ray:
    /// `P_c = z̄ K⁻¹ p` with `p` undistorted (paper §IV-F).
    #[inline]
    pub fn back_project(&self, pixel: Pixel, depth: f64) -> Option<Point> {
        let ray = self.rays.ray(pixel)?;
        Some(self.mount.t_vehicle_camera() * Point::from(ray * depth))
    }
}

/// One flag per image pixel.
#[derive(Debug, Clone)]
pub(crate) struct PixelSet {
    width: usize,
    flags: Vec<bool>,
}

impl PixelSet {
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width: width as usize,
            flags: vec![false; width as usize * height as usize],
        }
    }

    #[inline]
    fn index(&self, px: Pixel) -> usize {
        px.row as usize * self.width + px.col as usize
    }

    #[inline]
    pub fn insert(&mut self, px: Pixel) -> bool {
        let k = self.index(px);
        !std::mem::replace(&mut self.flags[k], true)
    }

    #[inline]
    pub fn contains(&self, px: Pixel) -> bool {
        self.flags[self.index(px)]
    }
}
