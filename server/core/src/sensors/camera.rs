//! Pinhole camera with plumb-bob (Brown–Conrady) distortion.
//!
//! Pixel convention: pixel `(col, row)` has its centre at `u = col`, `v = row` (as in
//! OpenCV), so a projected point falls in pixel `(round(u), round(v))`. Masks live in raw,
//! distorted pixels, so projection applies the distortion and back-projection removes it.

use nalgebra::{Matrix2, Vector2, Vector3};

use crate::error::{FieldError, finite, positive};
use crate::geometry::Point;

const WHAT: &str = "camera";

/// Intrinsics of a camera: image size in pixels, focal lengths and principal point in
/// pixels, distortion `(k1, k2, p1, p2, k3)` (OpenCV's plumb-bob order).
#[derive(Debug, Clone, PartialEq)]
pub struct PinholeCamera {
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    k1: f64,
    k2: f64,
    p1: f64,
    p2: f64,
    k3: f64,
    /// Largest squared normalised radius where the radial model still grows outwards;
    /// beyond it the polynomial folds back and would put far off-axis points inside the
    /// image, so they do not project.
    max_r2: f64,
}

/// Largest image accepted, pixels (8192 × 4096): per-pixel tables stay under 300 MB.
pub const MAX_IMAGE_PIXELS: usize = 1 << 25;

/// Checks an image size (`what` names the image in errors): both sides at least 1, at most
/// [`MAX_IMAGE_PIXELS`] in all. Returns the pixel count.
pub(crate) fn image_pixels(what: &'static str, width: u32, height: u32) -> Result<usize, FieldError> {
    if width == 0 {
        return Err(FieldError::new(what, "width", "must be at least 1"));
    }
    if height == 0 {
        return Err(FieldError::new(what, "height", "must be at least 1"));
    }
    let pixels = width as usize * height as usize;
    if pixels > MAX_IMAGE_PIXELS {
        return Err(FieldError::new(
            what,
            "width",
            format_args!("{width} × {height} exceeds {MAX_IMAGE_PIXELS} pixels"),
        ));
    }
    Ok(pixels)
}

/// The normalised radius up to which the radial distortion is checked for monotonicity
/// (tan 76°): wider than any lens this model describes well.
const MAX_CHECKED_RADIUS: f64 = 4.0;

/// A pixel of an image: column and row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Pixel {
    /// Column, 0 at the left.
    pub col: u32,
    /// Row, 0 at the top.
    pub row: u32,
}

impl PinholeCamera {
    /// Builds a camera; sizes and focal lengths must be positive, every value finite.
    pub fn new(
        width: u32,
        height: u32,
        focal: [f64; 2],
        centre: [f64; 2],
        distortion: [f64; 5],
    ) -> Result<Self, FieldError> {
        image_pixels(WHAT, width, height)?;
        positive(WHAT, "fx", focal[0])?;
        positive(WHAT, "fy", focal[1])?;
        finite(WHAT, "cx", centre[0])?;
        finite(WHAT, "cy", centre[1])?;
        for (name, v) in ["k1", "k2", "p1", "p2", "k3"].iter().zip(distortion) {
            finite(WHAT, name, v)?;
        }
        let [k1, k2, p1, p2, k3] = distortion;
        // d/dr [r (1 + k1 r² + k2 r⁴ + k3 r⁶)] = 1 + 3 k1 r² + 5 k2 r⁴ + 7 k3 r⁶: the first
        // radius where it stops being positive bounds the usable field.
        let steps = 4000;
        let max_r2 = (1..=steps)
            .map(|i| (MAX_CHECKED_RADIUS * f64::from(i) / f64::from(steps)).powi(2))
            .find(|&r2| 1.0 + r2 * (3.0 * k1 + r2 * (5.0 * k2 + 7.0 * k3 * r2)) <= 0.0)
            .unwrap_or(MAX_CHECKED_RADIUS * MAX_CHECKED_RADIUS);
        if max_r2 < 0.01 {
            return Err(FieldError::new(
                WHAT,
                "k1",
                "distortion folds back within 6° of the axis: not a usable lens model",
            ));
        }
        Ok(Self {
            width,
            height,
            fx: focal[0],
            fy: focal[1],
            cx: centre[0],
            cy: centre[1],
            k1,
            k2,
            p1,
            p2,
            k3,
            max_r2,
        })
    }

    /// Image width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Image height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Projects a point of the optical frame to raw (distorted) image coordinates
    /// `(u, v)`, or `None` when it lies behind the camera.
    pub fn project(&self, p_camera: &Point) -> Option<Vector2<f64>> {
        if p_camera.z <= 1e-9 {
            return None;
        }
        let n = Vector2::new(p_camera.x / p_camera.z, p_camera.y / p_camera.z);
        if n.norm_squared() >= self.max_r2 {
            return None;
        }
        let d = self.distort(n);
        Some(Vector2::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy))
    }

    /// The pixel a point of the optical frame lands in, or `None` outside the image or
    /// behind the camera.
    pub fn project_to_pixel(&self, p_camera: &Point) -> Option<Pixel> {
        let uv = self.project(p_camera)?;
        self.pixel_at(uv)
    }

    /// The pixel containing image coordinates `(u, v)`, or `None` outside the image.
    pub fn pixel_at(&self, uv: Vector2<f64>) -> Option<Pixel> {
        let (col, row) = ((uv.x + 0.5).floor(), (uv.y + 0.5).floor());
        (col >= 0.0 && row >= 0.0 && col < f64::from(self.width) && row < f64::from(self.height)).then_some(
            Pixel {
                col: col as u32,
                row: row as u32,
            },
        )
    }

    /// The viewing ray of raw image coordinates `(u, v)`, scaled to depth 1
    /// (`(x, y, 1)` in the optical frame), with the distortion removed.
    /// `None` if the undistortion does not converge (far outside the calibrated field).
    pub fn unproject(&self, uv: Vector2<f64>) -> Option<Vector3<f64>> {
        let target = Vector2::new((uv.x - self.cx) / self.fx, (uv.y - self.cy) / self.fy);
        // Newton's method on distort(n) = target, from the distorted point.
        let mut n = target;
        for _ in 0..30 {
            let residual = self.distort(n) - target;
            if residual.norm() < 1e-14 {
                return Some(Vector3::new(n.x, n.y, 1.0));
            }
            let step = self.distortion_jacobian(n).lu().solve(&residual)?;
            n -= step;
        }
        ((self.distort(n) - target).norm() < 1e-10).then(|| Vector3::new(n.x, n.y, 1.0))
    }

    /// The viewing ray through the centre of a pixel, at depth 1.
    pub fn unproject_pixel(&self, px: Pixel) -> Option<Vector3<f64>> {
        self.unproject(Vector2::new(f64::from(px.col), f64::from(px.row)))
    }

    fn distort(&self, n: Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (n.x, n.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        Vector2::new(
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    fn distortion_jacobian(&self, n: Vector2<f64>) -> Matrix2<f64> {
        let (x, y) = (n.x, n.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let d_radial_d_r2 = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        let (dr_dx, dr_dy) = (2.0 * x * d_radial_d_r2, 2.0 * y * d_radial_d_r2);
        Matrix2::new(
            radial + x * dr_dx + 2.0 * self.p1 * y + 6.0 * self.p2 * x,
            x * dr_dy + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
            y * dr_dx + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
            radial + y * dr_dy + 6.0 * self.p1 * y + 2.0 * self.p2 * x,
        )
    }
}

/// The undistorted viewing ray of every pixel centre, computed once per camera so that
/// back-projecting many pixels costs a table look-up instead of a Newton solve.
#[derive(Debug, Clone)]
pub struct RayTable {
    width: u32,
    /// `(x, y)` of the ray `(x, y, 1)`; NaN where undistortion did not converge.
    rays: Vec<[f32; 2]>,
}

impl RayTable {
    /// Tabulates every pixel of `camera`.
    pub fn new(camera: &PinholeCamera) -> Self {
        let mut rays = Vec::with_capacity(camera.width as usize * camera.height as usize);
        for row in 0..camera.height {
            for col in 0..camera.width {
                let ray = camera.unproject_pixel(Pixel { col, row });
                rays.push(ray.map_or([f32::NAN; 2], |r| [r.x as f32, r.y as f32]));
            }
        }
        Self {
            width: camera.width,
            rays,
        }
    }

    /// The ray `(x, y, 1)` through a pixel of the image, optical frame.
    #[inline]
    pub fn ray(&self, px: Pixel) -> Option<Vector3<f64>> {
        let [x, y] = self.rays[px.row as usize * self.width as usize + px.col as usize];
        x.is_finite()
            .then(|| Vector3::new(f64::from(x), f64::from(y), 1.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> PinholeCamera {
        PinholeCamera::new(
            960,
            540,
            [560.0, 555.0],
            [481.3, 268.7],
            [-0.12, 0.05, 0.0008, -0.0005, -0.01],
        )
        .unwrap()
    }

    #[test]
    fn undistortion_inverts_distortion_to_a_micro_pixel() {
        let cam = camera();
        let mut worst: f64 = 0.0;
        for row in (0..540).step_by(27) {
            for col in (0..960).step_by(32) {
                let uv = Vector2::new(f64::from(col) + 0.25, f64::from(row) + 0.75);
                let ray = cam.unproject(uv).expect("inside the calibrated field");
                let back = cam.project(&Point::from(ray * 2.5)).unwrap();
                worst = worst.max((back - uv).norm());
            }
        }
        assert!(worst < 1e-6, "worst round trip error {worst} px");
    }

    #[test]
    fn projection_matches_a_hand_computed_point() {
        // Without distortion: u = fx x/z + cx.
        let cam = PinholeCamera::new(640, 480, [500.0, 500.0], [320.0, 240.0], [0.0; 5]).unwrap();
        let uv = cam.project(&Point::new(0.2, -0.1, 2.0)).unwrap();
        assert!((uv.x - 370.0).abs() < 1e-12 && (uv.y - 215.0).abs() < 1e-12);
        assert_eq!(
            cam.project_to_pixel(&Point::new(0.2, -0.1, 2.0)),
            Some(Pixel { col: 370, row: 215 })
        );
        // Radial distortion k1 moves the point outward by (1 + k1 r²).
        let cam = PinholeCamera::new(
            640,
            480,
            [500.0, 500.0],
            [320.0, 240.0],
            [0.1, 0.0, 0.0, 0.0, 0.0],
        )
        .unwrap();
        let uv = cam.project(&Point::new(0.5, 0.0, 1.0)).unwrap();
        assert!((uv.x - (320.0 + 500.0 * 0.5 * 1.025)).abs() < 1e-12);
    }

    #[test]
    fn the_ray_table_agrees_with_unprojection() {
        let cam = camera();
        let table = RayTable::new(&cam);
        for px in [
            Pixel { col: 0, row: 0 },
            Pixel { col: 959, row: 539 },
            Pixel { col: 400, row: 100 },
        ] {
            let exact = cam.unproject_pixel(px).unwrap();
            assert!((table.ray(px).unwrap() - exact).norm() < 1e-6);
        }
    }

    #[test]
    fn points_beyond_the_fold_back_of_the_distortion_do_not_project() {
        // k1 = -0.3: the radial curve peaks at r² = 1/0.9 and folds back beyond.
        let cam = PinholeCamera::new(
            960,
            540,
            [560.0, 560.0],
            [480.0, 270.0],
            [-0.3, 0.0, 0.0, 0.0, 0.0],
        )
        .unwrap();
        // r = 1.7 (60° off axis) would land at 1.7 (1 − 0.3 · 2.89) = 0.226, inside the image.
        assert!(cam.project(&Point::new(1.7, 0.0, 1.0)).is_none());
        assert!(cam.project(&Point::new(0.9, 0.0, 1.0)).is_some());
        assert_eq!(
            PinholeCamera::new(10, 10, [1.0, 1.0], [0.0, 0.0], [-50.0, 0.0, 0.0, 0.0, 0.0])
                .unwrap_err()
                .field,
            "k1"
        );
        assert_eq!(
            PinholeCamera::new(100_000, 100_000, [1.0, 1.0], [0.0, 0.0], [0.0; 5])
                .unwrap_err()
                .field,
            "width"
        );
    }

    #[test]
    fn points_behind_or_outside_do_not_project() {
        let cam = camera();
        assert_eq!(cam.project(&Point::new(0.0, 0.0, -1.0)), None);
        assert_eq!(cam.project_to_pixel(&Point::new(10.0, 0.0, 1.0)), None);
    }

    #[test]
    fn refuses_bad_intrinsics_naming_the_field() {
        let e = PinholeCamera::new(960, 540, [0.0, 500.0], [1.0, 1.0], [0.0; 5]).unwrap_err();
        assert_eq!(e.field, "fx");
        let e = PinholeCamera::new(0, 540, [1.0, 500.0], [1.0, 1.0], [0.0; 5]).unwrap_err();
        assert_eq!(e.field, "width");
        let e =
            PinholeCamera::new(9, 540, [1.0, 500.0], [1.0, 1.0], [0.0, 0.0, f64::NAN, 0.0, 0.0]).unwrap_err();
        assert_eq!(e.field, "p1");
    }
}
