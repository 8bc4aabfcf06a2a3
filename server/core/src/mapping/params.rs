//! Map settings, with the paper's tank and marina sets by name.

use crate::error::{FieldError, positive};
use crate::preset::Environment;

/// How the BCM subtracts the prior of each expert (ALGORITHM.md §10).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PriorRule {
    /// The reference code: `Λ += 1/σ² − σ_f²`. With σ_f² = 0.1 every prediction adds ≈ 10,
    /// so "known" means "seen often"; the paper's thresholds were tuned with it.
    #[default]
    Reference,
    /// Exact BCM: `Λ += 1/σ² − 1/σ_f²`; an expert that learned nothing adds nothing.
    Exact,
}

/// Settings of the GP maps (GPC and GP).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpParams {
    /// Voxel edge, metres (0.025).
    pub resolution: f64,
    /// A GP block is `2^(block_depth − 1)` voxels on a side (1: one voxel).
    pub block_depth: u32,
    /// Kernel signal variance σ_f² (0.1).
    pub sf2: f64,
    /// Kernel length scale ℓ, metres (0.025).
    pub ell: f64,
    /// Free-space samples along each ray every this many metres (tank 0.025, marina 0.075).
    pub free_resolution: f64,
    /// σ²_min of the logistic (0.001).
    pub min_var: f64,
    /// γ of the logistic (100).
    pub gamma: f64,
    /// Free below this probability (0.3).
    pub free_thresh: f64,
    /// Occupied above this probability (0.7).
    pub occupied_thresh: f64,
    /// Hits farther than this from the sensor are ignored, metres (3).
    pub max_range: f64,
    /// Prior variance: Λ starts at `1/max_var` (1000, the reference's default).
    pub max_var: f64,
    /// Known once `Λ ≥ 1/max_known_var` (0.02, i.e. the paper's σ_t² = 50 as a precision).
    pub max_known_var: f64,
    /// BCM prior term.
    pub prior_rule: PriorRule,
    /// `None` for GPC (each point's own noise); `Some(σ²)` for plain GP (0.01 for all).
    pub uniform_noise: Option<f64>,
}

impl GpParams {
    /// The paper's tank parameters, GPC.
    pub fn tank() -> Self {
        Self {
            resolution: 0.025,
            block_depth: 1,
            sf2: 0.1,
            ell: 0.025,
            free_resolution: 0.025,
            min_var: 0.001,
            gamma: 100.0,
            free_thresh: 0.3,
            occupied_thresh: 0.7,
            max_range: 3.0,
            max_var: 1000.0,
            max_known_var: 0.02,
            prior_rule: PriorRule::Reference,
            uniform_noise: None,
        }
    }

    /// The paper's marina parameters, GPC.
    pub fn marina() -> Self {
        Self {
            free_resolution: 0.075,
            ..Self::tank()
        }
    }

    /// A named preset: "tank" or "marina".
    pub fn preset(name: &str) -> Result<Self, FieldError> {
        Ok(match Environment::parse("map parameters", name)? {
            Environment::Tank => Self::tank(),
            Environment::Marina => Self::marina(),
        })
    }

    /// The same set for the plain GP baseline: one noise, σ²_n = 0.01, for every point.
    pub fn plain_gp(self) -> Self {
        Self {
            uniform_noise: Some(0.01),
            ..self
        }
    }

    /// Checks every value.
    pub fn validate(&self) -> Result<(), FieldError> {
        const WHAT: &str = "map parameters";
        positive(WHAT, "resolution", self.resolution)?;
        if !(1..=6).contains(&self.block_depth) {
            return Err(FieldError::new(
                WHAT,
                "block_depth",
                format_args!("must be in 1..=6, got {}", self.block_depth),
            ));
        }
        for (field, v) in [
            ("sf2", self.sf2),
            ("ell", self.ell),
            ("free_resolution", self.free_resolution),
            ("min_var", self.min_var),
            ("gamma", self.gamma),
            ("max_range", self.max_range),
            ("max_var", self.max_var),
            ("max_known_var", self.max_known_var),
        ] {
            positive(WHAT, field, v)?;
        }
        if !(0.0 < self.free_thresh && self.free_thresh <= self.occupied_thresh && self.occupied_thresh < 1.0)
        {
            return Err(FieldError::new(
                WHAT,
                "free_thresh",
                format_args!(
                    "need 0 < free_thresh ≤ occupied_thresh < 1, got {} and {}",
                    self.free_thresh, self.occupied_thresh
                ),
            ));
        }
        if let Some(n) = self.uniform_noise {
            positive(WHAT, "uniform_noise", n)?;
        }
        // Under the reference rule an expert adds at least 1/σ_f² − σ_f² to Λ, which must
        // not be negative.
        if self.prior_rule == PriorRule::Reference && self.sf2 > 1.0 {
            return Err(FieldError::new(
                WHAT,
                "sf2",
                format_args!("must be ≤ 1 with the reference prior rule, got {}", self.sf2),
            ));
        }
        Ok(())
    }
}

/// Settings of the log-odds map (OctoMap's sensor model; ALGORITHM.md §11).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogOddsParams {
    /// Voxel edge, metres (0.025).
    pub resolution: f64,
    /// Probability a hit implies (0.7).
    pub prob_hit: f64,
    /// Probability a traversal implies (0.4).
    pub prob_miss: f64,
    /// Lower clamp (0.12).
    pub clamp_min: f64,
    /// Upper clamp (0.97).
    pub clamp_max: f64,
    /// Occupied above this probability (OctoMap: 0.5).
    pub occupied_thresh: f64,
    /// Rays are cut at this range, metres (3).
    pub max_range: f64,
}

impl Default for LogOddsParams {
    fn default() -> Self {
        Self {
            resolution: 0.025,
            prob_hit: 0.7,
            prob_miss: 0.4,
            clamp_min: 0.12,
            clamp_max: 0.97,
            occupied_thresh: 0.5,
            max_range: 3.0,
        }
    }
}

impl LogOddsParams {
    /// Checks every value.
    pub fn validate(&self) -> Result<(), FieldError> {
        const WHAT: &str = "log-odds parameters";
        positive(WHAT, "resolution", self.resolution)?;
        positive(WHAT, "max_range", self.max_range)?;
        let prob = |field: &str, v: f64| {
            if v > 0.0 && v < 1.0 {
                Ok(())
            } else {
                Err(FieldError::new(
                    WHAT,
                    field,
                    format_args!("must be in (0, 1), got {v}"),
                ))
            }
        };
        prob("prob_hit", self.prob_hit)?;
        prob("prob_miss", self.prob_miss)?;
        prob("clamp_min", self.clamp_min)?;
        prob("clamp_max", self.clamp_max)?;
        prob("occupied_thresh", self.occupied_thresh)?;
        if self.clamp_min >= self.clamp_max {
            return Err(FieldError::new(WHAT, "clamp_min", "must be below clamp_max"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_parameters_are_refused_naming_the_field() {
        let gp = |p: GpParams| p.validate().unwrap_err().field;
        assert_eq!(
            gp(GpParams {
                resolution: 0.0,
                ..GpParams::tank()
            }),
            "resolution"
        );
        assert_eq!(
            gp(GpParams {
                resolution: -0.025,
                ..GpParams::tank()
            }),
            "resolution"
        );
        assert_eq!(
            gp(GpParams {
                block_depth: 0,
                ..GpParams::tank()
            }),
            "block_depth"
        );
        assert_eq!(
            gp(GpParams {
                ell: f64::NAN,
                ..GpParams::tank()
            }),
            "ell"
        );
        assert_eq!(
            gp(GpParams {
                free_thresh: 0.8,
                ..GpParams::tank()
            }),
            "free_thresh"
        );
        assert_eq!(
            gp(GpParams {
                uniform_noise: Some(0.0),
                ..GpParams::tank()
            }),
            "uniform_noise"
        );
        let lo = |p: LogOddsParams| p.validate().unwrap_err().field;
        assert_eq!(
            lo(LogOddsParams {
                resolution: 0.0,
                ..LogOddsParams::default()
            }),
            "resolution"
        );
        assert_eq!(
            lo(LogOddsParams {
                prob_hit: 1.0,
                ..LogOddsParams::default()
            }),
            "prob_hit"
        );
        assert_eq!(
            lo(LogOddsParams {
                clamp_min: 0.98,
                ..LogOddsParams::default()
            }),
            "clamp_min"
        );
        assert_eq!(
            gp(GpParams {
                sf2: 2.0,
                ..GpParams::tank()
            }),
            "sf2"
        );
        assert!(
            GpParams {
                sf2: 2.0,
                prior_rule: PriorRule::Exact,
                ..GpParams::tank()
            }
            .validate()
            .is_ok()
        );
        assert_eq!(GpParams::preset("lake").unwrap_err().field, "preset");
        assert!(
            crate::mapping::GpcMap::new(GpParams {
                resolution: 0.0,
                ..GpParams::tank()
            })
            .is_err()
        );
        assert_eq!(GpParams::marina().free_resolution, 0.075);
    }
}
