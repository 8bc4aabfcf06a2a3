//! Nested Bayesian Committee Machine fusion per voxel (ALGORITHM.md §10).
//!
//! Each voxel keeps `η = Σ μ_j/σ²_j` and `Λ = Λ₀ + Σ (1/σ²_j − c)` over every expert j
//! (block GP) of every keyframe, so the fused posterior is `μ = η/Λ`, `σ² = 1/Λ`.

use crate::mapping::{GpParams, PriorRule, VoxelState};

/// One voxel's fused GP state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct BcmCell {
    /// Σ μ/σ².
    pub eta: f32,
    /// Λ₀ + Σ (1/σ² − c); 0 in a never-touched (default) cell, see [`BcmCell::prior`].
    pub lambda: f32,
}

impl BcmCell {
    /// The prior cell: η = 0, Λ = 1/max_var.
    pub fn prior(params: &GpParams) -> Self {
        Self {
            eta: 0.0,
            lambda: (1.0 / params.max_var) as f32,
        }
    }

    /// Adds one expert's prediction `(μ, σ²)`.
    #[inline]
    pub fn add(&mut self, mean: f64, var: f64, params: &GpParams) {
        let c = match params.prior_rule {
            PriorRule::Reference => params.sf2,
            PriorRule::Exact => 1.0 / params.sf2,
        };
        self.eta += (mean / var) as f32;
        self.lambda += (1.0 / var - c) as f32;
    }

    /// Occupancy probability: `1 / (1 + exp(−γ σ²_min η))` (paper Eq. logistic with
    /// μ = η/Λ, σ² = 1/Λ).
    pub fn probability(&self, params: &GpParams) -> f64 {
        1.0 / (1.0 + (-params.gamma * params.min_var * f64::from(self.eta)).exp())
    }

    /// Posterior variance 1/Λ.
    pub fn variance(&self) -> f64 {
        1.0 / f64::from(self.lambda)
    }

    /// Free, occupied or unknown (paper Eq. classification).
    pub fn state(&self, params: &GpParams) -> VoxelState {
        if f64::from(self.lambda) < 1.0 / params.max_known_var {
            return VoxelState::Unknown;
        }
        let p = self.probability(params);
        if p > params.occupied_thresh {
            VoxelState::Occupied
        } else if p < params.free_thresh {
            VoxelState::Free
        } else {
            VoxelState::Unknown
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_expert_that_saw_nothing_changes_nothing_under_the_exact_rule() {
        let params = GpParams {
            prior_rule: PriorRule::Exact,
            ..GpParams::tank()
        };
        let mut cell = BcmCell::prior(&params);
        cell.add(0.3, 0.02, &params);
        let before = cell;
        // Far from all training data the GP returns its prior: μ = 0, σ² = σ_f².
        cell.add(0.0, params.sf2, &params);
        assert!(
            (cell.eta - before.eta).abs() < 1e-6 && (cell.lambda - before.lambda).abs() < 1e-4,
            "{cell:?} vs {before:?}"
        );
        // Under the reference rule the same expert adds 1/σ_f² − σ_f² = 9.9 to Λ.
        let reference = GpParams::tank();
        let mut r = BcmCell::prior(&reference);
        r.add(0.0, reference.sf2, &reference);
        assert!((f64::from(r.lambda) - (0.001 + 10.0 - 0.1)).abs() < 1e-5);
    }

    #[test]
    fn fusion_order_does_not_matter() {
        let params = GpParams::tank();
        let experts = [(0.4, 0.03), (-0.2, 0.08), (0.9, 0.01), (0.05, 0.099)];
        let mut a = BcmCell::prior(&params);
        let mut b = BcmCell::prior(&params);
        for &(m, v) in &experts {
            a.add(m, v, &params);
        }
        for &(m, v) in experts.iter().rev() {
            b.add(m, v, &params);
        }
        assert!(
            (a.eta - b.eta).abs() <= 1e-5 * a.eta.abs() && (a.lambda - b.lambda).abs() <= 1e-5 * a.lambda
        );
        // And the result is the closed form of the sums.
        let eta: f64 = experts.iter().map(|(m, v)| m / v).sum();
        assert!((f64::from(a.eta) - eta).abs() < 1e-4);
    }

    #[test]
    fn states_follow_the_thresholds() {
        let params = GpParams::tank();
        let cell = |eta: f32, lambda: f32| BcmCell { eta, lambda }.state(&params);
        assert_eq!(cell(100.0, 10.0), VoxelState::Unknown, "Λ below 50 is unknown");
        // p = 1/(1 + e^{−0.1 η}): η = 20 → 0.88; η = −20 → 0.12; η = 0 → 0.5.
        assert_eq!(cell(20.0, 60.0), VoxelState::Occupied);
        assert_eq!(cell(-20.0, 60.0), VoxelState::Free);
        assert_eq!(cell(0.0, 60.0), VoxelState::Unknown);
        assert!(
            (BcmCell {
                eta: 20.0,
                lambda: 60.0
            }
            .probability(&params)
                - 1.0 / (1.0 + (-2.0f64).exp()))
            .abs()
                < 1e-9
        );
    }
}
