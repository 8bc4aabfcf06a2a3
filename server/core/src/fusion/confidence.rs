//! Per-source confidence (ALGORITHM.md §8): each point's GP noise variance is `1/α`.

use crate::error::{FieldError, positive};
use crate::fusion::PointSource;

/// The confidence α of each point source; larger α means more trusted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Confidence {
    /// Q_ss, stereo matches (20).
    pub alpha_ss: f64,
    /// Q_s, elevation-arc samples inside the ROI (tank 1, marina 2).
    pub alpha_s: f64,
    /// Q_e, image expansion (tank 0.5, marina 1).
    pub alpha_e: f64,
}

impl Confidence {
    /// The paper's tank values.
    pub const TANK: Self = Self {
        alpha_ss: 20.0,
        alpha_s: 1.0,
        alpha_e: 0.5,
    };
    /// The paper's marina values.
    pub const MARINA: Self = Self {
        alpha_ss: 20.0,
        alpha_s: 2.0,
        alpha_e: 1.0,
    };

    /// Checks that every α is finite and positive.
    pub fn validate(&self) -> Result<(), FieldError> {
        const WHAT: &str = "confidence";
        positive(WHAT, "alpha_ss", self.alpha_ss)?;
        positive(WHAT, "alpha_s", self.alpha_s)?;
        positive(WHAT, "alpha_e", self.alpha_e)?;
        Ok(())
    }

    /// The noise variance σ²_n = 1/α of a source.
    pub fn noise_var(&self, source: PointSource) -> f64 {
        match source {
            PointSource::StereoSonar => 1.0 / self.alpha_ss,
            PointSource::ElevationArc => 1.0 / self.alpha_s,
            PointSource::ImageExpansion => 1.0 / self.alpha_e,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_the_inverse_confidence() {
        assert_eq!(Confidence::TANK.noise_var(PointSource::StereoSonar), 0.05);
        assert_eq!(Confidence::TANK.noise_var(PointSource::ElevationArc), 1.0);
        assert_eq!(Confidence::TANK.noise_var(PointSource::ImageExpansion), 2.0);
        assert_eq!(Confidence::MARINA.noise_var(PointSource::ImageExpansion), 1.0);
        let bad = Confidence {
            alpha_s: 0.0,
            ..Confidence::TANK
        };
        assert_eq!(bad.validate().unwrap_err().field, "alpha_s");
    }
}
