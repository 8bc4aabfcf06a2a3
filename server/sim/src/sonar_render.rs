//! Imaging-sonar rendering: per beam, rays across the elevation aperture; each first hit
//! adds an echo (reflectivity × incidence) into its range bin; then speckle and a noise
//! floor, quantised to u8.

use nalgebra::Vector3;

use crate::{RayCaster, Scene};
use seamap_core::error::FieldError;
use seamap_core::geometry::{Transform, sonar_point};
use seamap_core::rng::SeededRng;
use seamap_core::sensors::{RangeAxis, Samples, SonarMount, SonarPing};

/// The layout of the rendered ping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PingFormat {
    /// Beams spread evenly over the mount's horizontal aperture (512).
    pub beams: usize,
    /// Range bins from the mount's minimum range (500).
    pub ranges: usize,
    /// Elevation rays per beam (32).
    pub elevation_rays: usize,
}

impl Default for PingFormat {
    fn default() -> Self {
        Self {
            beams: 512,
            ranges: 500,
            elevation_rays: 32,
        }
    }
}

/// The sonar's imperfections, intensities in u8 units. Defaults are those of an Oculus
/// M750d in its 130° mode as far as its data sheet tells (1° horizontal beam width at
/// 0.25° beam spacing), with a −20 dB side-lobe floor and a weak double-bounce echo.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SonarNoise {
    /// Mean of the exponential noise floor (6: a cell passes the reference's gate of 60
    /// once in e^10 ≈ 22 000).
    pub floor: f64,
    /// Echo of a perfect reflector seen head-on across the whole elevation aperture
    /// (1500: a surface filling 1/16 of the aperture gives ≈ 94).
    pub gain: f64,
    /// Multiplicative speckle on echoes: 0 none, 1 full exponential (0.3).
    pub speckle: f64,
    /// Azimuth width of a beam's main lobe, −3 dB full width, degrees (1.0): a target seen
    /// by one beam leaks into its neighbours with a Gaussian beam pattern.
    pub beam_width_deg: f64,
    /// Side-lobe level relative to the main lobe (0.01, −20 dB), over ±`side_lobe_deg`.
    pub side_lobe: f64,
    /// Angular reach of the side lobes either side of the beam, degrees (4).
    pub side_lobe_deg: f64,
    /// Fraction of each echo that returns again at twice its range after bouncing between
    /// target and vehicle (0.1; multipath).
    pub multipath: f64,
}

impl Default for SonarNoise {
    fn default() -> Self {
        Self {
            floor: 6.0,
            gain: 1500.0,
            speckle: 0.3,
            beam_width_deg: 1.0,
            side_lobe: 0.01,
            side_lobe_deg: 4.0,
            multipath: 0.1,
        }
    }
}

/// Renders the ping a sonar mounted at `mount` would return with the vehicle at
/// `t_map_vehicle`. A format without beams, ranges or rays is refused.
pub fn render_ping(
    scene: &Scene,
    mount: &SonarMount,
    t_map_vehicle: &Transform,
    stamp: f64,
    format: PingFormat,
    noise: SonarNoise,
    rng: &mut SeededRng,
) -> Result<SonarPing, FieldError> {
    if format.elevation_rays == 0 {
        return Err(FieldError::new(
            "ping format",
            "elevation_rays",
            "must be at least 1",
        ));
    }
    let (n, m) = (format.ranges, format.beams);
    let start = mount.min_range();
    let resolution = (mount.max_range() - start) / n as f64;
    let half_h = 0.5 * mount.horizontal_aperture();
    let bearings: Vec<f64> = (0..m)
        .map(|j| -half_h + 2.0 * half_h * (j as f64 + 0.5) / m as f64)
        .collect();
    let t_map_sonar = t_map_vehicle * mount.t_vehicle_sonar();
    let origin = t_map_sonar * nalgebra::Point3::origin();
    let caster = RayCaster::new(scene);
    let mut echo = vec![0.0f64; n * m];
    let half_v = 0.5 * mount.vertical_aperture();
    let rays = format.elevation_rays;
    for (j, &theta) in bearings.iter().enumerate() {
        for k in 0..rays {
            let phi = -half_v + 2.0 * half_v * (k as f64 + 0.5) / rays as f64;
            let dir: Vector3<f64> = t_map_sonar.rotation * sonar_point(1.0, theta, phi).coords;
            let Some(hit) = caster.first_hit(&origin, &dir) else {
                continue;
            };
            let bin = ((hit.distance - start) / resolution).round();
            if bin < 0.0 || bin >= n as f64 {
                continue;
            }
            let incidence = hit.normal.dot(&-dir).max(0.0);
            echo[bin as usize * m + j] += scene.objects[hit.object].reflectivity * incidence / rays as f64;
        }
    }
    let echo = with_multipath(&echo, n, m, start, resolution, noise.multipath);
    let spacing = if m > 1 { 2.0 * half_h / m as f64 } else { 1.0 };
    let echo = with_beam_pattern(
        &echo,
        n,
        m,
        noise.beam_width_deg.to_radians() / spacing,
        noise.side_lobe,
        noise.side_lobe_deg.to_radians() / spacing,
    );
    let samples = echo
        .iter()
        .map(|&e| {
            // Speckle multiplies echoes only; cells without one draw the floor alone.
            let echo = if e > 0.0 {
                noise.gain * e * (1.0 - noise.speckle + noise.speckle * rng.exponential())
            } else {
                0.0
            };
            let value = echo + noise.floor * rng.exponential();
            // Round half up and saturate at 255 (`as` saturates; the value is ≥ 0).
            (value + 0.5) as u8
        })
        .collect();
    SonarPing::new(
        stamp,
        n,
        m,
        bearings,
        RangeAxis::Uniform { start, resolution },
        Samples::U8(samples),
    )
}

/// Adds to each echo a `fraction` of itself at twice its range (a bounce between target
/// and vehicle), where that range is still in the ping.
fn with_multipath(echo: &[f64], n: usize, m: usize, start: f64, resolution: f64, fraction: f64) -> Vec<f64> {
    let mut out = echo.to_vec();
    if fraction <= 0.0 {
        return out;
    }
    for i in 0..n {
        let range = start + i as f64 * resolution;
        let twice = ((2.0 * range - start) / resolution).round();
        if twice >= n as f64 {
            break;
        }
        let i2 = twice as usize;
        for j in 0..m {
            out[i2 * m + j] += fraction * echo[i * m + j];
        }
    }
    out
}

/// Spreads each row's echoes over neighbouring beams: a Gaussian main lobe of
/// `width_beams` (−3 dB full width, in beams; peak 1 on the beam itself) and a flat side-lobe
/// floor of `side_lobe` out to `reach_beams`.
fn with_beam_pattern(
    echo: &[f64],
    n: usize,
    m: usize,
    width_beams: f64,
    side_lobe: f64,
    reach_beams: f64,
) -> Vec<f64> {
    let sigma = width_beams / 2.355;
    let main = (3.0 * sigma).ceil() as usize;
    let reach = reach_beams.round().max(0.0) as usize;
    let lobe: Vec<f64> = (0..=main.max(reach))
        .map(|d| {
            let g = if sigma > 0.0 {
                (-(d as f64).powi(2) / (2.0 * sigma * sigma)).exp()
            } else if d == 0 {
                1.0
            } else {
                0.0
            };
            if d <= reach {
                g.max(if d == 0 { 1.0 } else { side_lobe })
            } else {
                g
            }
        })
        .collect();
    let mut out = vec![0.0; n * m];
    for i in 0..n {
        let row = &echo[i * m..(i + 1) * m];
        if row.iter().all(|e| *e == 0.0) {
            continue;
        }
        let out_row = &mut out[i * m..(i + 1) * m];
        for (j, &e) in row.iter().enumerate() {
            if e == 0.0 {
                continue;
            }
            for (d, &g) in lobe.iter().enumerate() {
                if j + d < m {
                    out_row[j + d] += g * e;
                }
                if d > 0 && j >= d {
                    out_row[j - d] += g * e;
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SceneObject;
    use seamap_core::geometry::Point;

    #[test]
    fn a_sphere_echoes_at_its_range_and_bearing() {
        let rig = seamap_core::preset::tank_rig();
        let centre = Point::new(2.0, 0.3, 0.0);
        let scene = Scene {
            objects: vec![SceneObject::sphere(centre, 0.1, 1.0, 1)],
            ..Scene::default()
        };
        let quiet = SonarNoise {
            floor: 0.0,
            speckle: 0.0,
            ..SonarNoise::default()
        };
        let ping = render_ping(
            &scene,
            &rig.horizontal,
            &Transform::identity(),
            0.0,
            PingFormat::default(),
            quiet,
            &mut SeededRng::new(1),
        )
        .unwrap();
        // The echo is centred on the sphere's bearing (intensity-weighted over the
        // beams), and its strongest cell is at the nearest surface, 1.9235 m out.
        let range = centre.coords.norm() - 0.1;
        let bearing = centre.y.atan2(centre.x);
        let (mut weight, mut moment, mut best, mut at) = (0.0f64, 0.0f64, 0.0f32, 0);
        for i in 0..ping.range_count() {
            for j in 0..ping.beam_count() {
                let v = ping.intensity(i, j);
                weight += f64::from(v);
                moment += f64::from(v) * ping.bearings()[j];
                if v > best {
                    (best, at) = (v, i);
                }
            }
        }
        assert!(best > 100.0, "peak {best}");
        let centroid = moment / weight;
        assert!(
            (centroid - bearing).abs() <= ping.bearing_resolution(),
            "echo centred at {}°, expected {}°",
            centroid.to_degrees(),
            bearing.to_degrees()
        );
        assert!(
            (ping.range_of_bin(at) - range).abs() <= ping.range_resolution(),
            "peak at {} m, expected {range}",
            ping.range_of_bin(at)
        );
        // Nothing echoes from nearer than the sphere, and nothing at all far off its bearing.
        let first_bin = (0..ping.range_count())
            .find(|&i| (0..ping.beam_count()).any(|j| ping.intensity(i, j) > 0.0))
            .unwrap();
        assert!(ping.range_of_bin(first_bin) >= range - ping.range_resolution());
        let off = ping
            .bearings()
            .iter()
            .position(|b| (b - bearing).abs() > 0.2)
            .unwrap();
        assert!((0..ping.range_count()).all(|i| ping.intensity(i, off) == 0.0));
    }

    #[test]
    fn beam_pattern_and_multipath_spread_an_echo_as_specified() {
        // One echo of 1 at (range bin 10, beam 20) of a 100 × 41 ping.
        let (n, m) = (100, 41);
        let mut echo = vec![0.0; n * m];
        echo[10 * m + 20] = 1.0;
        let spread = with_beam_pattern(&echo, n, m, 4.0, 0.01, 16.0);
        assert_eq!(spread[10 * m + 20], 1.0);
        // −3 dB full width of 4 beams: half power (amplitude ½ here, as intensities add) 2 beams out.
        assert!(
            (spread[10 * m + 22] - 0.5).abs() < 0.01,
            "{}",
            spread[10 * m + 22]
        );
        assert_eq!(spread[10 * m + 20 - 15], 0.01, "side-lobe floor");
        assert_eq!(spread[10 * m + 40], 0.0, "beyond the side lobes");
        assert!(
            spread[11 * m..].iter().all(|v| *v == 0.0),
            "other ranges untouched"
        );
        // Bin 10 at 0.2 + 10 × 0.05 = 0.7 m echoes again at 1.4 m = bin 24.
        let ghost = with_multipath(&echo, n, m, 0.2, 0.05, 0.1);
        assert_eq!(ghost[24 * m + 20], 0.1);
        assert_eq!(ghost.iter().sum::<f64>(), 1.1);
    }

    #[test]
    fn the_same_seed_gives_the_same_bytes() {
        let rig = seamap_core::preset::tank_rig();
        let scene = Scene::demo();
        let render = |seed| {
            render_ping(
                &scene,
                &rig.vertical,
                &Transform::identity(),
                0.0,
                PingFormat::default(),
                SonarNoise::default(),
                &mut SeededRng::new(seed),
            )
            .unwrap()
        };
        assert_eq!(render(5), render(5));
        assert_ne!(render(5).samples(), render(6).samples());
    }
}
