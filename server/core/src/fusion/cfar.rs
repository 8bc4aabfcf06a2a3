//! CFAR feature extraction along range (paper §IV-A, ALGORITHM.md §2).
//!
//! Per beam, a 1-D window slides along range: `T = Ntc/2` training cells on each side of
//! the cell under test, behind `G = Ngc/2` guard cells. The noise level is the mean of the
//! leading or lagging cells (SOCA: the smaller, CA: both, GOCA: the larger); a cell is a
//! feature when it exceeds both `τ · noise` and the intensity gate. Window sums come from
//! per-beam prefix sums over range (kept row by row, so inner loops run over contiguous
//! beams), so the cost is O(bins × beams) whatever the window.

use crate::error::FieldError;
use crate::sensors::{Samples, SonarPing};

const WHAT: &str = "CFAR parameters";
/// Largest training or guard window, cells in all (ten times the reference's 40 is
/// already longer than most pings; τ's series stays well inside f64 range).
const MAX_WINDOW_CELLS: usize = 1024;

/// How the two training windows are combined into a noise estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CfarKind {
    /// Smallest of: robust next to a second target (the paper's choice).
    #[default]
    Soca,
    /// Cell averaging: the mean of both windows.
    Ca,
    /// Greatest of: robust at clutter edges.
    Goca,
}

/// CFAR settings. Defaults are the reference implementation's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CfarParams {
    /// Window combination rule (SOCA).
    pub kind: CfarKind,
    /// Training cells in all, both sides together, even (Ntc = 40).
    pub train_cells: usize,
    /// Guard cells in all, both sides together, even (Ngc = 10).
    pub guard_cells: usize,
    /// Probability of false alarm in homogeneous noise (0.1).
    pub pfa: f64,
    /// A feature must also be brighter than this, in the ping's sample units (60 for u8).
    pub min_intensity: f32,
}

impl Default for CfarParams {
    fn default() -> Self {
        Self {
            kind: CfarKind::Soca,
            train_cells: 40,
            guard_cells: 10,
            pfa: 0.1,
            min_intensity: 60.0,
        }
    }
}

/// One sonar return: a cell that passed the detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SonarFeature {
    /// Range, metres.
    pub range: f64,
    /// Bearing in the sonar's frame, radians.
    pub bearing: f64,
    /// The cell's intensity, sample units.
    pub intensity: f32,
    /// Range bin index.
    pub range_bin: u32,
    /// Beam index.
    pub beam: u32,
}

/// A CFAR detector with its threshold factor τ solved once for its parameters.
#[derive(Debug, Clone)]
pub struct Cfar {
    params: CfarParams,
    tau: f64,
}

impl Cfar {
    /// Validates the parameters and solves τ for them.
    pub fn new(params: CfarParams) -> Result<Self, FieldError> {
        if !(2..=MAX_WINDOW_CELLS).contains(&params.train_cells) || !params.train_cells.is_multiple_of(2) {
            return Err(FieldError::new(
                WHAT,
                "train_cells",
                format_args!(
                    "must be even and in 2..={MAX_WINDOW_CELLS}, got {}",
                    params.train_cells
                ),
            ));
        }
        if params.guard_cells > MAX_WINDOW_CELLS || !params.guard_cells.is_multiple_of(2) {
            return Err(FieldError::new(
                WHAT,
                "guard_cells",
                format_args!(
                    "must be even and at most {MAX_WINDOW_CELLS}, got {}",
                    params.guard_cells
                ),
            ));
        }
        if !(params.pfa > 0.0 && params.pfa < 1.0) {
            return Err(FieldError::new(
                WHAT,
                "pfa",
                format_args!("must be in (0, 1), got {}", params.pfa),
            ));
        }
        if !params.min_intensity.is_finite() {
            return Err(FieldError::new(
                WHAT,
                "min_intensity",
                format_args!("must be finite, got {}", params.min_intensity),
            ));
        }
        Ok(Self {
            tau: threshold_factor(params.kind, params.train_cells, params.pfa),
            params,
        })
    }

    /// The threshold factor τ.
    pub fn tau(&self) -> f64 {
        self.tau
    }

    /// The parameters.
    pub fn params(&self) -> &CfarParams {
        &self.params
    }

    /// Every feature of the ping, all returns of each beam kept, in range then beam order.
    /// Cells whose window would leave the image are never features.
    pub fn detect(&self, ping: &SonarPing) -> Vec<SonarFeature> {
        self.scan(ping, false)
    }

    /// The nearest feature of each beam that has one (the single-sonar method of §11),
    /// in range then beam order.
    pub fn detect_first_per_beam(&self, ping: &SonarPing) -> Vec<SonarFeature> {
        self.scan(ping, true)
    }

    fn scan(&self, ping: &SonarPing, first_only: bool) -> Vec<SonarFeature> {
        match ping.samples() {
            Samples::U8(data) => self.scan_typed(ping, data, first_only),
            Samples::U16(data) => self.scan_typed(ping, data, first_only),
            Samples::F32(data) => self.scan_typed(ping, data, first_only),
        }
    }

    /// Row by row over the range-major image, so every inner loop runs over contiguous
    /// beams. `prefix` row i holds, per beam, the sum of range bins `0..i`.
    fn scan_typed<S: Sample>(&self, ping: &SonarPing, data: &[S], first_only: bool) -> Vec<SonarFeature> {
        let (n, m) = (ping.range_count(), ping.beam_count());
        let t = self.params.train_cells / 2;
        let g = self.params.guard_cells / 2;
        let reach = g + t;
        let mut features = Vec::new();
        if n < 2 * reach + 1 {
            return features;
        }
        let mut prefix = vec![S::Sum::default(); (n + 1) * m];
        for i in 0..n {
            let (done, rest) = prefix.split_at_mut((i + 1) * m);
            let (previous, row) = (&done[i * m..], &data[i * m..(i + 1) * m]);
            for ((out, &p), &x) in rest[..m].iter_mut().zip(previous).zip(row) {
                *out = p + x.to_sum();
            }
        }
        let row_of = |i: usize| &prefix[i * m..(i + 1) * m];
        // Compare `x·T > τ·sum` rather than `x > τ·sum/T`: no division per cell.
        let (tau, t_cells, gate) = (self.tau, t as f64, self.params.min_intensity);
        let mut found = vec![false; if first_only { m } else { 0 }];
        for i in reach..n - reach {
            let cells = &data[i * m..(i + 1) * m];
            let (lead_end, lead_start) = (row_of(i - g), row_of(i - reach));
            let (lag_end, lag_start) = (row_of(i + reach + 1), row_of(i + g + 1));
            for j in 0..m {
                let x = cells[j].to_f32();
                if x <= gate || (first_only && found[j]) {
                    continue;
                }
                let leading = S::sum_to_f64(lead_end[j] - lead_start[j]);
                let lagging = S::sum_to_f64(lag_end[j] - lag_start[j]);
                let noise_sum = match self.params.kind {
                    CfarKind::Soca => leading.min(lagging),
                    CfarKind::Goca => leading.max(lagging),
                    CfarKind::Ca => 0.5 * (leading + lagging),
                };
                if f64::from(x) * t_cells > tau * noise_sum {
                    if first_only {
                        found[j] = true;
                    }
                    features.push(SonarFeature {
                        range: ping.range_of_bin(i),
                        bearing: ping.bearings()[j],
                        intensity: x,
                        range_bin: i as u32,
                        beam: j as u32,
                    });
                }
            }
        }
        features
    }
}

/// A sample type and the type its window sums are kept in: exact integers for integer
/// samples (u8 sums fit u32 up to 16 million bins), f64 for floats.
trait Sample: Copy {
    type Sum: Copy + Default + std::ops::Add<Output = Self::Sum> + std::ops::Sub<Output = Self::Sum>;
    fn to_sum(self) -> Self::Sum;
    fn to_f32(self) -> f32;
    fn sum_to_f64(sum: Self::Sum) -> f64;
}

impl Sample for u8 {
    type Sum = u32;
    fn to_sum(self) -> u32 {
        u32::from(self)
    }
    fn to_f32(self) -> f32 {
        f32::from(self)
    }
    fn sum_to_f64(sum: u32) -> f64 {
        f64::from(sum)
    }
}

impl Sample for u16 {
    type Sum = u64;
    fn to_sum(self) -> u64 {
        u64::from(self)
    }
    fn to_f32(self) -> f32 {
        f32::from(self)
    }
    fn sum_to_f64(sum: u64) -> f64 {
        sum as f64
    }
}

impl Sample for f32 {
    type Sum = f64;
    fn to_sum(self) -> f64 {
        f64::from(self)
    }
    fn to_f32(self) -> f32 {
        self
    }
    fn sum_to_f64(sum: f64) -> f64 {
        sum
    }
}

/// Solves τ for a rule, a total training-cell count and a false-alarm probability, in
/// homogeneous exponential (square-law) noise.
fn threshold_factor(kind: CfarKind, train_cells: usize, pfa: f64) -> f64 {
    let n = (train_cells / 2) as f64;
    match kind {
        // Closed form: Pfa = (1 + τ/N)^(−N) for the mean of N cells.
        CfarKind::Ca => {
            let total = train_cells as f64;
            total * (pfa.powf(-1.0 / total) - 1.0)
        }
        // Pfa_SO(τ) = 2 C(τ)  (ALGORITHM.md §2).
        CfarKind::Soca => bisect(|x| 2.0 * soca_tail(x, n) - pfa),
        // X > τ·max + X > τ·min = X > τ·A + X > τ·B for the two window means A and B, so
        // Pfa_GO = 2 (1 + τ/n)^(−n) − Pfa_SO.
        CfarKind::Goca => bisect(|x| 2.0 * (1.0 + x / n).powf(-n) - 2.0 * soca_tail(x, n) - pfa),
    }
}

/// `C(x) = (2 + x/n)^(−n) Σ_{k<n} binom(n+k−1, k) (2 + x/n)^(−k)`, term by term so the
/// binomials never overflow.
fn soca_tail(x: f64, n: f64) -> f64 {
    let base = 2.0 + x / n;
    let mut term = base.powf(-n);
    let mut sum = term;
    let mut k = 1.0;
    while k < n {
        term *= (n + k - 1.0) / k / base;
        sum += term;
        k += 1.0;
    }
    sum
}

/// The root of a decreasing function on (0, ∞).
fn bisect(f: impl Fn(f64) -> f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    while f(hi) > 0.0 {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > 0.0 {
            lo = mid
        } else {
            hi = mid
        }
        if hi - lo < 1e-13 {
            break;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SeededRng;
    use crate::sensors::RangeAxis;

    fn cfar(kind: CfarKind, min_intensity: f32) -> Cfar {
        Cfar::new(CfarParams {
            kind,
            min_intensity,
            ..CfarParams::default()
        })
        .unwrap()
    }

    fn ping_f32(ranges: usize, beams: usize, samples: Vec<f32>) -> SonarPing {
        let bearings = (0..beams).map(|j| -0.5 + j as f64 * 0.01).collect();
        SonarPing::new(
            0.0,
            ranges,
            beams,
            bearings,
            RangeAxis::Uniform {
                start: 0.2,
                resolution: 0.01,
            },
            Samples::F32(samples),
        )
        .unwrap()
    }

    #[test]
    fn tau_matches_the_reference_values() {
        // ALGORITHM.md §2: Ntc = 40, Pfa = 0.1 gives τ_SOCA ≈ 2.749; CA has a closed form.
        assert!((cfar(CfarKind::Soca, 0.0).tau() - 2.749_063_72).abs() < 1e-6);
        assert!((cfar(CfarKind::Ca, 0.0).tau() - 40.0 * (0.1f64.powf(-1.0 / 40.0) - 1.0)).abs() < 1e-12);
        assert!((cfar(CfarKind::Ca, 0.0).tau() - 2.370_149_01).abs() < 1e-6);
        assert!((cfar(CfarKind::Goca, 0.0).tau() - 2.121_926_84).abs() < 1e-6);
    }

    #[test]
    fn false_alarm_rate_in_exponential_noise_is_pfa() {
        // An independent check of every τ: in homogeneous square-law noise the fraction of
        // cells that fire must be Pfa (0.1) whatever the rule.
        let (ranges, beams) = (400, 256);
        let mut rng = SeededRng::new(42);
        let samples: Vec<f32> = (0..ranges * beams).map(|_| rng.exponential() as f32).collect();
        let ping = ping_f32(ranges, beams, samples);
        let tested = ((ranges - 50) * beams) as f64;
        for kind in [CfarKind::Soca, CfarKind::Ca, CfarKind::Goca] {
            let rate = cfar(kind, 0.0).detect(&ping).len() as f64 / tested;
            assert!((rate - 0.1).abs() < 0.004, "{kind:?}: false-alarm rate {rate}");
        }
    }

    #[test]
    fn finds_known_targets_and_keeps_several_returns_per_beam() {
        let (ranges, beams) = (200, 8);
        let mut samples = vec![10.0f32; ranges * beams];
        for (i, j) in [(60, 3), (120, 3), (90, 6)] {
            samples[i * beams + j] = 200.0;
        }
        let features = cfar(CfarKind::Soca, 60.0).detect(&ping_f32(ranges, beams, samples));
        let cells: Vec<(u32, u32)> = features.iter().map(|f| (f.range_bin, f.beam)).collect();
        assert_eq!(cells, vec![(60, 3), (90, 6), (120, 3)]);
        assert!((features[2].range - (0.2 + 120.0 * 0.01)).abs() < 1e-12);
        assert!((features[1].bearing - (-0.5 + 0.06)).abs() < 1e-12);
    }

    #[test]
    fn first_return_per_beam_keeps_only_the_nearest() {
        let (ranges, beams) = (200, 4);
        let mut samples = vec![10.0f32; ranges * beams];
        samples[60 * beams + 1] = 200.0;
        samples[120 * beams + 1] = 200.0;
        let features = cfar(CfarKind::Soca, 60.0).detect_first_per_beam(&ping_f32(ranges, beams, samples));
        assert_eq!(features.len(), 1);
        assert_eq!(features[0].range_bin, 60);
    }

    #[test]
    fn intensity_gate_and_soca_next_to_a_second_target() {
        let (ranges, beams) = (200, 1);
        let mut samples = vec![10.0f32; ranges];
        samples[100] = 50.0; // bright against the noise but under the gate of 60
        samples[140] = 1500.0;
        // A strong target inside the lagging window of cell 130: SOCA takes the clean
        // leading side and still detects it; GOCA takes the contaminated side and masks it.
        samples[130] = 150.0;
        let ping = ping_f32(ranges, beams, samples);
        let soca: Vec<u32> = cfar(CfarKind::Soca, 60.0)
            .detect(&ping)
            .iter()
            .map(|f| f.range_bin)
            .collect();
        let goca: Vec<u32> = cfar(CfarKind::Goca, 60.0)
            .detect(&ping)
            .iter()
            .map(|f| f.range_bin)
            .collect();
        assert_eq!(soca, vec![130, 140]);
        assert_eq!(goca, vec![140]);
    }

    #[test]
    fn every_sample_type_gives_the_same_features() {
        let (ranges, beams) = (300, 16);
        let mut rng = SeededRng::new(9);
        let values: Vec<u8> = (0..ranges * beams)
            .map(|_| (rng.exponential() * 20.0).min(255.0) as u8)
            .collect();
        let bearings: Vec<f64> = (0..beams).map(|j| j as f64 * 0.01).collect();
        let axis = RangeAxis::Uniform {
            start: 0.0,
            resolution: 0.01,
        };
        let make =
            |s: Samples| SonarPing::new(0.0, ranges, beams, bearings.clone(), axis.clone(), s).unwrap();
        let u8_ping = make(Samples::U8(values.clone()));
        let u16_ping = make(Samples::U16(values.iter().map(|&v| u16::from(v)).collect()));
        let f32_ping = make(Samples::F32(values.iter().map(|&v| f32::from(v)).collect()));
        let detector = cfar(CfarKind::Soca, 60.0);
        let reference = detector.detect(&u8_ping);
        assert!(reference.len() > 10, "{}", reference.len());
        assert_eq!(detector.detect(&u16_ping), reference);
        assert_eq!(detector.detect(&f32_ping), reference);
    }

    #[test]
    fn borders_never_fire() {
        // Bright cells within reach (G + T = 25) of either end are never features.
        let (ranges, beams) = (100, 1);
        let mut samples = vec![1.0f32; ranges];
        for i in [0, 10, 24, 75, 99] {
            samples[i] = 1000.0;
        }
        let bins: Vec<u32> = cfar(CfarKind::Soca, 0.0)
            .detect(&ping_f32(ranges, beams, samples))
            .iter()
            .map(|f| f.range_bin)
            .collect();
        assert!(bins.is_empty(), "{bins:?}");
        // A ping shorter than one window has no feature at all.
        assert!(
            cfar(CfarKind::Soca, 0.0)
                .detect(&ping_f32(40, 1, vec![1000.0; 40]))
                .is_empty()
        );
    }

    #[test]
    fn refuses_bad_parameters_naming_the_field() {
        let bad = |p: CfarParams| Cfar::new(p).unwrap_err().field;
        assert_eq!(
            bad(CfarParams {
                train_cells: 41,
                ..CfarParams::default()
            }),
            "train_cells"
        );
        assert_eq!(
            bad(CfarParams {
                train_cells: 0,
                ..CfarParams::default()
            }),
            "train_cells"
        );
        assert_eq!(
            bad(CfarParams {
                train_cells: 2048,
                ..CfarParams::default()
            }),
            "train_cells"
        );
        assert_eq!(
            bad(CfarParams {
                guard_cells: 3,
                ..CfarParams::default()
            }),
            "guard_cells"
        );
        assert_eq!(
            bad(CfarParams {
                pfa: 1.0,
                ..CfarParams::default()
            }),
            "pfa"
        );
        assert_eq!(
            bad(CfarParams {
                min_intensity: f32::NAN,
                ..CfarParams::default()
            }),
            "min_intensity"
        );
    }
}
