//! One imaging-sonar ping: a polar intensity image with its geometry.

use crate::error::{FieldError, finite, non_negative, positive};

const WHAT: &str = "sonar ping";

/// Sample storage of a ping, range-major: sample (range bin i, beam j) at `i * beams + j`.
#[derive(Debug, Clone, PartialEq)]
pub enum Samples {
    /// 8-bit intensities (Oculus 8-bit mode).
    U8(Vec<u8>),
    /// 16-bit intensities.
    U16(Vec<u16>),
    /// Floating-point intensities; must all be finite.
    F32(Vec<f32>),
}

impl Samples {
    /// Number of samples.
    pub fn len(&self) -> usize {
        match self {
            Samples::U8(v) => v.len(),
            Samples::U16(v) => v.len(),
            Samples::F32(v) => v.len(),
        }
    }

    /// True when there is no sample.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes the samples take.
    pub fn memory_bytes(&self) -> usize {
        match self {
            Samples::U8(v) => v.len(),
            Samples::U16(v) => 2 * v.len(),
            Samples::F32(v) => 4 * v.len(),
        }
    }

    /// Sample `k` as a float, whatever the storage.
    #[inline]
    pub fn get(&self, k: usize) -> f32 {
        match self {
            Samples::U8(v) => f32::from(v[k]),
            Samples::U16(v) => f32::from(v[k]),
            Samples::F32(v) => v[k],
        }
    }
}

/// How the range of each bin is known.
#[derive(Debug, Clone, PartialEq)]
pub enum RangeAxis {
    /// Range of bin i = `start + i * resolution` (metres).
    Uniform {
        /// Range of bin 0, metres (≥ 0).
        start: f64,
        /// Distance between bins, metres (> 0).
        resolution: f64,
    },
    /// The range of every bin, metres, strictly increasing (e.g. bin centres that do
    /// not start at 0).
    Explicit(Vec<f64>),
}

/// A validated sonar ping. Bearings are radians in the sonar's own frame (positive to the
/// sonar's left, i.e. about its z axis); ranges are metres.
#[derive(Debug, Clone, PartialEq)]
pub struct SonarPing {
    stamp: f64,
    ranges: usize,
    beams: usize,
    bearings: Vec<f64>,
    range_axis: RangeAxis,
    samples: Samples,
}

impl SonarPing {
    /// Builds a ping, checking that every part agrees: at least one range bin and one
    /// beam, `samples.len() == ranges * beams`, one finite bearing per beam, bearings
    /// strictly monotone, a valid range axis, finite samples and a finite stamp.
    pub fn new(
        stamp: f64,
        ranges: usize,
        beams: usize,
        bearings: Vec<f64>,
        range_axis: RangeAxis,
        samples: Samples,
    ) -> Result<Self, FieldError> {
        finite(WHAT, "stamp", stamp)?;
        if ranges == 0 {
            return Err(FieldError::new(WHAT, "ranges", "must be at least 1"));
        }
        if beams == 0 {
            return Err(FieldError::new(WHAT, "beams", "must be at least 1"));
        }
        if bearings.len() != beams {
            return Err(FieldError::new(
                WHAT,
                "bearings",
                format_args!("has {} entries for {beams} beams", bearings.len()),
            ));
        }
        for (j, &b) in bearings.iter().enumerate() {
            finite(WHAT, &format!("bearings[{j}]"), b)?;
        }
        check_strictly_monotone("bearings", &bearings)?;
        match &range_axis {
            RangeAxis::Uniform { start, resolution } => {
                non_negative(WHAT, "range_start", *start)?;
                positive(WHAT, "range_resolution", *resolution)?;
            }
            RangeAxis::Explicit(r) => {
                if r.len() != ranges {
                    return Err(FieldError::new(
                        WHAT,
                        "range_values",
                        format_args!("has {} entries for {ranges} range bins", r.len()),
                    ));
                }
                for (i, &v) in r.iter().enumerate() {
                    non_negative(WHAT, &format!("range_values[{i}]"), v)?;
                }
                if r.windows(2).any(|w| w[1] <= w[0]) {
                    return Err(FieldError::new(
                        WHAT,
                        "range_values",
                        "must be strictly increasing",
                    ));
                }
            }
        }
        let expected = ranges
            .checked_mul(beams)
            .ok_or_else(|| FieldError::new(WHAT, "ranges", "ranges × beams overflows"))?;
        if samples.len() != expected {
            return Err(FieldError::new(
                WHAT,
                "samples",
                format_args!(
                    "has {} values, expected ranges × beams = {ranges} × {beams} = {expected}",
                    samples.len()
                ),
            ));
        }
        if let Samples::F32(v) = &samples
            && let Some(k) = v.iter().position(|x| !x.is_finite())
        {
            return Err(FieldError::new(
                WHAT,
                format!("samples[{k}]"),
                format_args!(
                    "must be finite, got {} (range bin {}, beam {})",
                    v[k],
                    k / beams,
                    k % beams
                ),
            ));
        }
        Ok(Self {
            stamp,
            ranges,
            beams,
            bearings,
            range_axis,
            samples,
        })
    }

    /// Time of the ping, seconds.
    pub fn stamp(&self) -> f64 {
        self.stamp
    }
    /// Number of range bins (rows).
    pub fn range_count(&self) -> usize {
        self.ranges
    }
    /// Number of beams (columns).
    pub fn beam_count(&self) -> usize {
        self.beams
    }
    /// Bearing of each beam, radians.
    pub fn bearings(&self) -> &[f64] {
        &self.bearings
    }
    /// The range axis as given.
    pub fn range_axis(&self) -> &RangeAxis {
        &self.range_axis
    }
    /// The samples, range-major.
    pub fn samples(&self) -> &Samples {
        &self.samples
    }

    /// Bytes the ping holds: samples, bearings and range table.
    pub fn memory_bytes(&self) -> usize {
        let ranges = match &self.range_axis {
            RangeAxis::Uniform { .. } => 0,
            RangeAxis::Explicit(r) => 8 * r.len(),
        };
        std::mem::size_of::<Self>() + self.samples.memory_bytes() + 8 * self.bearings.len() + ranges
    }

    /// Range of bin `i`, metres.
    #[inline]
    pub fn range_of_bin(&self, i: usize) -> f64 {
        match &self.range_axis {
            RangeAxis::Uniform { start, resolution } => start + i as f64 * resolution,
            RangeAxis::Explicit(r) => r[i],
        }
    }

    /// The typical distance between range bins, metres (the mean spacing for an explicit
    /// axis; a single-bin explicit axis has no spacing and reports 0).
    pub fn range_resolution(&self) -> f64 {
        match &self.range_axis {
            RangeAxis::Uniform { resolution, .. } => *resolution,
            RangeAxis::Explicit(r) if r.len() > 1 => (r[r.len() - 1] - r[0]) / (r.len() - 1) as f64,
            RangeAxis::Explicit(_) => 0.0,
        }
    }

    /// The mean spacing of the beams, radians (0 for a single beam).
    pub fn bearing_resolution(&self) -> f64 {
        match self.bearings.len() {
            0 | 1 => 0.0,
            n => (self.bearings[n - 1] - self.bearings[0]).abs() / (n - 1) as f64,
        }
    }

    /// Intensity at range bin `i`, beam `j`.
    #[inline]
    pub fn intensity(&self, i: usize, j: usize) -> f32 {
        self.samples.get(i * self.beams + j)
    }
}

fn check_strictly_monotone(field: &str, v: &[f64]) -> Result<(), FieldError> {
    if v.len() < 2 {
        return Ok(());
    }
    let increasing = v[1] > v[0];
    for k in 1..v.len() {
        let ok = if increasing {
            v[k] > v[k - 1]
        } else {
            v[k] < v[k - 1]
        };
        if !ok {
            return Err(FieldError::new(
                WHAT,
                field,
                format_args!(
                    "must be strictly monotone; entry {k} ({}) breaks it after {}",
                    v[k],
                    v[k - 1]
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uniform() -> RangeAxis {
        RangeAxis::Uniform {
            start: 0.1,
            resolution: 0.01,
        }
    }

    fn check_refused(result: Result<SonarPing, FieldError>, field: &str) {
        let err = result.expect_err("must be refused");
        assert_eq!(err.field, field, "{err}");
        assert!(err.to_string().contains(field), "{err}");
    }

    #[test]
    fn accepts_a_valid_ping_and_reads_it_range_major() {
        let ping = SonarPing::new(
            1.5,
            2,
            3,
            vec![-0.1, 0.0, 0.1],
            uniform(),
            Samples::U8(vec![1, 2, 3, 4, 5, 6]),
        )
        .unwrap();
        assert_eq!(ping.intensity(1, 0), 4.0);
        assert_eq!(ping.intensity(0, 2), 3.0);
        assert!((ping.range_of_bin(1) - 0.11).abs() < 1e-12);
    }

    #[test]
    fn accepts_decreasing_bearings_and_explicit_ranges() {
        let ping = SonarPing::new(
            0.0,
            2,
            2,
            vec![0.1, -0.1],
            RangeAxis::Explicit(vec![0.5, 0.6]),
            Samples::F32(vec![0.0; 4]),
        )
        .unwrap();
        assert_eq!(ping.range_of_bin(1), 0.6);
        assert!((ping.range_resolution() - 0.1).abs() < 1e-12);
    }

    #[test]
    fn refuses_bad_input_naming_the_field() {
        let b = || vec![-0.1, 0.0, 0.1];
        let s = || Samples::U8(vec![0; 6]);
        check_refused(SonarPing::new(f64::NAN, 2, 3, b(), uniform(), s()), "stamp");
        check_refused(
            SonarPing::new(0.0, 0, 3, b(), uniform(), Samples::U8(vec![])),
            "ranges",
        );
        check_refused(
            SonarPing::new(0.0, 2, 0, vec![], uniform(), Samples::U8(vec![])),
            "beams",
        );
        check_refused(
            SonarPing::new(0.0, 2, 3, vec![0.0, 0.1], uniform(), s()),
            "bearings",
        );
        check_refused(
            SonarPing::new(0.0, 2, 3, vec![0.0, 0.1, 0.1], uniform(), s()),
            "bearings",
        );
        check_refused(
            SonarPing::new(0.0, 2, 3, vec![0.0, f64::INFINITY, 0.1], uniform(), s()),
            "bearings[1]",
        );
        check_refused(
            SonarPing::new(
                0.0,
                2,
                3,
                b(),
                RangeAxis::Uniform {
                    start: 0.0,
                    resolution: 0.0,
                },
                s(),
            ),
            "range_resolution",
        );
        check_refused(
            SonarPing::new(
                0.0,
                2,
                3,
                b(),
                RangeAxis::Uniform {
                    start: -1.0,
                    resolution: 0.1,
                },
                s(),
            ),
            "range_start",
        );
        check_refused(
            SonarPing::new(0.0, 2, 3, b(), RangeAxis::Explicit(vec![0.5]), s()),
            "range_values",
        );
        check_refused(
            SonarPing::new(0.0, 2, 3, b(), RangeAxis::Explicit(vec![0.5, 0.5]), s()),
            "range_values",
        );
        check_refused(
            SonarPing::new(0.0, 2, 3, b(), uniform(), Samples::U16(vec![0; 5])),
            "samples",
        );
        check_refused(
            SonarPing::new(
                0.0,
                2,
                3,
                b(),
                uniform(),
                Samples::F32(vec![0.0, 0.0, 0.0, 0.0, f32::NAN, 0.0]),
            ),
            "samples[4]",
        );
    }
}
