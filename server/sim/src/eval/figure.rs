//! The comparison as a picture: maps side by side, occupied voxels coloured by height and
//! seen from one oblique viewpoint, like the paper's figures.

use nalgebra::Vector3;

use crate::eval::glyphs::glyph;
use seamap_core::formats::ply::height_colour;
use seamap_core::geometry::{Point, box_corners, inside_box};
use seamap_core::mapping::{OccupancyMap, StateFilter, voxels_sorted};
use seamap_core::sensors::RgbImage;

/// One panel of a figure: a map and the lines of text above it.
#[derive(Debug)]
pub struct Panel<'a> {
    /// Title lines, drawn centred above the map.
    pub title: Vec<String>,
    /// The map; its occupied voxels inside the figure's bounds are drawn.
    pub map: &'a dyn OccupancyMap,
}

const PANEL_WIDTH: u32 = 400;
const PANEL_HEIGHT: u32 = 460;
const MARGIN: f64 = 16.0;
const TEXT_SCALE: u32 = 2;
const LINE_HEIGHT: u32 = 9 * TEXT_SCALE;
const TITLE_LINES: u32 = 2;
/// The viewer looks from the vehicle's side (−x) down on the scene, turned by this much
/// about z and tilted by this much below the horizon, orthographically.
const VIEW_AZIMUTH_DEG: f64 = 30.0;
const VIEW_ELEVATION_DEG: f64 = 20.0;

const BACKGROUND: [u8; 3] = [255, 255, 255];
const BOX_EDGE: [u8; 3] = [190, 190, 190];
const TEXT: [u8; 3] = [20, 20, 20];

/// Draws the panels side by side over the same region `bounds` (map frame), colouring
/// voxels by height from `bounds.0.z` (magenta) to `bounds.1.z` (red) and darkening
/// them with distance from the viewer.
pub fn render_maps_figure(panels: &[Panel<'_>], bounds: (Point, Point)) -> RgbImage {
    let mut canvas = Canvas::new(PANEL_WIDTH * panels.len().max(1) as u32, PANEL_HEIGHT);
    let view = View::new(bounds);
    for (k, panel) in panels.iter().enumerate() {
        let x0 = k as u32 * PANEL_WIDTH;
        for (line, text) in panel.title.iter().take(TITLE_LINES as usize).enumerate() {
            let width = text.chars().count() as u32 * 6 * TEXT_SCALE;
            let x = x0 + PANEL_WIDTH.saturating_sub(width) / 2;
            canvas.text(x, 8 + line as u32 * LINE_HEIGHT, text);
        }
        let mut depth = vec![f64::INFINITY; (PANEL_WIDTH * PANEL_HEIGHT) as usize];
        for (a, b) in view.box_edges() {
            canvas.line(x0, view.screen(&a), view.screen(&b));
        }
        let grid = panel.map.grid();
        let half = (0.5 * grid.resolution() * view.scale * 1.15).max(1.0);
        let (lo, hi) = bounds;
        for (key, _) in voxels_sorted(panel.map, StateFilter::OCCUPIED) {
            let c = grid.key_to_pos(key);
            if !inside_box(&c, &lo, &hi) {
                continue;
            }
            let (sx, sy) = view.screen(&c);
            let d = view.depth(&c);
            let shade = 1.0 - 0.45 * d;
            let colour = height_colour(c.z, lo.z, hi.z).map(|v| (f64::from(v) * shade) as u8);
            let (x_lo, x_hi) = ((sx - half).round() as i64, (sx + half).round() as i64);
            let (y_lo, y_hi) = ((sy - half).round() as i64, (sy + half).round() as i64);
            for y in y_lo.max(0)..y_hi.min(i64::from(PANEL_HEIGHT)) {
                for x in x_lo.max(0)..x_hi.min(i64::from(PANEL_WIDTH)) {
                    let i = (y as u32 * PANEL_WIDTH + x as u32) as usize;
                    if d < depth[i] {
                        depth[i] = d;
                        canvas.set(x0 + x as u32, y as u32, colour);
                    }
                }
            }
        }
    }
    canvas.into_image()
}

/// The oblique orthographic view, fitted so that `bounds` fills a panel below its title.
struct View {
    right: Vector3<f64>,
    up: Vector3<f64>,
    forward: Vector3<f64>,
    corners: [Point; 8],
    /// Pixels per metre.
    scale: f64,
    /// Screen position of the projection's (u, v) minimum / maximum.
    u_min: f64,
    v_max: f64,
    offset: (f64, f64),
    depth_range: (f64, f64),
}

impl View {
    fn new((lo, hi): (Point, Point)) -> Self {
        let (az, el) = (VIEW_AZIMUTH_DEG.to_radians(), VIEW_ELEVATION_DEG.to_radians());
        let forward = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), -el.sin());
        let right = forward.cross(&Vector3::z()).normalize();
        let up = right.cross(&forward);
        let corners = box_corners(&lo, &hi);
        let range = |axis: &Vector3<f64>| {
            corners
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| {
                    let v = c.coords.dot(axis);
                    (a.min(v), b.max(v))
                })
        };
        let (u, v, d) = (range(&right), range(&up), range(&forward));
        let top = f64::from(8 + TITLE_LINES * LINE_HEIGHT) + MARGIN;
        let (w, h) = (
            f64::from(PANEL_WIDTH) - 2.0 * MARGIN,
            f64::from(PANEL_HEIGHT) - top - MARGIN,
        );
        let scale = (w / (u.1 - u.0).max(1e-9)).min(h / (v.1 - v.0).max(1e-9));
        let offset = (
            MARGIN + 0.5 * (w - scale * (u.1 - u.0)),
            top + 0.5 * (h - scale * (v.1 - v.0)),
        );
        Self {
            right,
            up,
            forward,
            corners,
            scale,
            u_min: u.0,
            v_max: v.1,
            offset,
            depth_range: d,
        }
    }

    /// Panel pixel coordinates of `p`.
    fn screen(&self, p: &Point) -> (f64, f64) {
        (
            self.offset.0 + (p.coords.dot(&self.right) - self.u_min) * self.scale,
            self.offset.1 + (self.v_max - p.coords.dot(&self.up)) * self.scale,
        )
    }

    /// 0 at the nearest corner of the bounds, 1 at the farthest.
    fn depth(&self, p: &Point) -> f64 {
        let (near, far) = self.depth_range;
        ((p.coords.dot(&self.forward) - near) / (far - near).max(1e-9)).clamp(0.0, 1.0)
    }

    /// The bounding box's twelve edges.
    fn box_edges(&self) -> impl Iterator<Item = (Point, Point)> + '_ {
        (0..8usize).flat_map(move |i| {
            [1usize, 2, 4]
                .into_iter()
                .filter(move |bit| i & bit == 0)
                .map(move |bit| (self.corners[i], self.corners[i | bit]))
        })
    }
}

/// An RGB drawing surface.
struct Canvas {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl Canvas {
    fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: BACKGROUND.repeat((width * height) as usize),
        }
    }

    fn set(&mut self, x: u32, y: u32, colour: [u8; 3]) {
        if x < self.width && y < self.height {
            let i = 3 * (y * self.width + x) as usize;
            self.data[i..i + 3].copy_from_slice(&colour);
        }
    }

    /// A one-pixel line in the panel starting at column `x0`.
    fn line(&mut self, x0: u32, a: (f64, f64), b: (f64, f64)) {
        let steps = (b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil().max(1.0) as u32;
        for s in 0..=steps {
            let t = f64::from(s) / f64::from(steps);
            let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            if x >= 0.0 && y >= 0.0 && x < f64::from(PANEL_WIDTH) {
                self.set(x0 + x as u32, y as u32, BOX_EDGE);
            }
        }
    }

    /// Text with its top-left corner at `(x, y)`.
    fn text(&mut self, x: u32, y: u32, text: &str) {
        for (k, c) in text.chars().enumerate() {
            let left = x + k as u32 * 6 * TEXT_SCALE;
            for (row, bits) in glyph(c).iter().enumerate() {
                for col in 0..5u32 {
                    if bits & (0x10 >> col) != 0 {
                        for dy in 0..TEXT_SCALE {
                            for dx in 0..TEXT_SCALE {
                                self.set(
                                    left + col * TEXT_SCALE + dx,
                                    y + row as u32 * TEXT_SCALE + dy,
                                    TEXT,
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    fn into_image(self) -> RgbImage {
        RgbImage::new(self.width, self.height, self.data).expect("the canvas has its own size")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use seamap_core::mapping::{LogOddsMap, LogOddsParams, Scan, ScanPoint};

    #[test]
    fn each_map_is_drawn_in_its_own_panel_coloured_by_height() {
        let bounds = (Point::new(1.0, -1.0, -1.0), Point::new(3.0, 1.0, 1.0));
        let mut top = LogOddsMap::new(LogOddsParams::default()).unwrap();
        let origin = Point::new(0.0, 0.0, 0.0);
        let point = Point::new(2.0, 0.0, 0.95);
        top.insert(&Scan {
            origin,
            points: vec![ScanPoint {
                position: point,
                noise_var: 1.0,
            }],
        })
        .unwrap();
        let empty = LogOddsMap::new(LogOddsParams::default()).unwrap();
        let panels = [
            Panel {
                title: vec!["GPC SS RGB".into(), "1 voxel".into()],
                map: &top,
            },
            Panel {
                title: vec!["EMPTY".into()],
                map: &empty,
            },
        ];
        let image = render_maps_figure(&panels, bounds);
        assert_eq!((image.width(), image.height()), (2 * PANEL_WIDTH, PANEL_HEIGHT));
        // The voxel lies near the top of the bounds: drawn red (shaded), where the view
        // projects it, and only in the first panel.
        let view = View::new(bounds);
        let centre = top.grid().key_to_pos(top.grid().pos_to_key(&point).unwrap());
        let (x, y) = view.screen(&centre);
        let [r, g, b] = image.pixel(x as u32, y as u32);
        assert!(r > 100 && g < 60 && b < 60, "{:?}", [r, g, b]);
        assert_eq!(image.pixel(PANEL_WIDTH + x as u32, y as u32), BACKGROUND);
        // Titles are drawn in both panels, box edges in grey.
        let dark = |x_range: std::ops::Range<u32>| {
            x_range
                .flat_map(|x| (0..40).map(move |y| (x, y)))
                .filter(|&(x, y)| image.pixel(x, y) == TEXT)
                .count()
        };
        assert!(dark(0..PANEL_WIDTH) > 100 && dark(PANEL_WIDTH..2 * PANEL_WIDTH) > 40);
        let edges = image.data().chunks_exact(3).filter(|p| *p == BOX_EDGE).count();
        assert!(edges > 1000, "{edges} edge pixels");
    }
}
