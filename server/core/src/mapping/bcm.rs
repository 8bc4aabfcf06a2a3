//! Nested Bayesian Committee Machine fusion per voxel (ALGORITHM.md §10).
//!
//! Each voxel keeps `η = Σ μ_j/σ²_j` and `Σ (1/σ²_j − c)` over every expert j (block GP)
//! of every keyframe, so the fused posterior is `μ = η/Λ`, `σ² = 1/Λ` with
//! `Λ = Λ₀ + Σ (1/σ²_j − c)`. Every term is rounded to a multiple of 2⁻²⁰ before it is added, so the sums are exact in f64 (below 2³³ in magnitude): adding and
//! taking out the same terms in any order gives the same bits, which is what lets a
//! keyframe be re-integrated at a corrected pose exactly (docs/corrections.md).

use crate::mapping::{GpParams, PriorRule, VoxelState};

/// Terms are multiples of 2⁻²⁰ (≈ 9.5 × 10⁻⁷): finer than an f32 cell resolved at the
/// values maps reach (Λ in the tens to thousands).
const TERM_SCALE: f64 = (1u64 << 20) as f64;

fn quantised(x: f64) -> f64 {
    (x * TERM_SCALE).round() / TERM_SCALE
}

/// One expert's contribution to one voxel: `(μ/σ², 1/σ² − c)`, quantised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct BcmTerm {
    eta: f64,
    lambda: f64,
}

impl BcmTerm {
    /// The term of one expert's prediction `(μ, σ²)`.
    #[inline]
    pub fn of(mean: f64, var: f64, params: &GpParams) -> Self {
        let c = match params.prior_rule {
            PriorRule::Reference => params.sf2,
            PriorRule::Exact => 1.0 / params.sf2,
        };
        Self {
            eta: quantised(mean / var),
            lambda: quantised(1.0 / var - c),
        }
    }
}

/// One voxel's fused GP state: the BCM's sums over every expert term it holds.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BcmCell {
    /// Σ μ/σ².
    pub eta: f64,
    /// Σ (1/σ² − c), without the prior's Λ₀ = 1/max_var.
    pub lambda_sum: f64,
    /// How many terms the sums hold: a cell whose last term is taken out is unobserved.
    pub terms: u32,
}

impl BcmCell {
    /// Adds one expert's term.
    #[inline]
    pub(crate) fn add(&mut self, term: BcmTerm) {
        self.eta += term.eta;
        self.lambda_sum += term.lambda;
        self.terms += 1;
    }

    /// Takes out a term added before: exactly undoes [`Self::add`].
    #[inline]
    pub(crate) fn subtract(&mut self, term: BcmTerm) {
        debug_assert!(self.terms > 0, "a term taken out was never added");
        self.eta -= term.eta;
        self.lambda_sum -= term.lambda;
        self.terms = self.terms.saturating_sub(1);
    }

    /// Λ = Λ₀ + Σ (1/σ² − c).
    pub(crate) fn lambda(&self, params: &GpParams) -> f64 {
        1.0 / params.max_var + self.lambda_sum
    }

    /// Occupancy probability: `1 / (1 + exp(−γ σ²_min η))` (paper Eq. logistic with
    /// μ = η/Λ, σ² = 1/Λ).
    pub(crate) fn probability(&self, params: &GpParams) -> f64 {
        1.0 / (1.0 + (-params.gamma * params.min_var * self.eta).exp())
    }

    /// Posterior variance 1/Λ.
    pub(crate) fn variance(&self, params: &GpParams) -> f64 {
        1.0 / self.lambda(params)
    }

    /// Free, occupied or unknown (paper Eq. classification).
    pub(crate) fn state(&self, params: &GpParams) -> VoxelState {
        if self.lambda(params) < 1.0 / params.max_known_var {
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
    use crate::rng::SeededRng;

    const TERM_QUANTUM: f64 = 1.0 / TERM_SCALE;

    fn fused(params: &GpParams, experts: &[(f64, f64)]) -> BcmCell {
        let mut cell = BcmCell::default();
        for &(m, v) in experts {
            cell.add(BcmTerm::of(m, v, params));
        }
        cell
    }

    #[test]
    fn an_expert_that_saw_nothing_changes_nothing_under_the_exact_rule() {
        let params = GpParams {
            prior_rule: PriorRule::Exact,
            ..GpParams::tank()
        };
        let before = fused(&params, &[(0.3, 0.02)]);
        // Far from all training data the GP returns its prior: μ = 0, σ² = σ_f².
        let after = fused(&params, &[(0.3, 0.02), (0.0, params.sf2)]);
        assert_eq!((after.eta, after.lambda_sum), (before.eta, before.lambda_sum));
        // Under the reference rule the same expert adds 1/σ_f² − σ_f² = 9.9 to Λ.
        let reference = GpParams::tank();
        let r = fused(&reference, &[(0.0, reference.sf2)]);
        assert!((r.lambda(&reference) - (0.001 + 10.0 - 0.1)).abs() < 1e-5);
    }

    /// The sums are exact: any order gives the same bits, and taking terms out gives the
    /// bits of never having added them.
    #[test]
    fn terms_add_and_come_out_exactly_in_any_order() {
        let params = GpParams::tank();
        let mut rng = SeededRng::new(11);
        let experts: Vec<(f64, f64)> = (0..500)
            .map(|_| (2.0 * rng.uniform() - 1.0, 1e-4 + 0.1 * rng.uniform()))
            .collect();
        let all = fused(&params, &experts);
        let reversed: Vec<_> = experts.iter().rev().copied().collect();
        assert_eq!(fused(&params, &reversed), all);
        let mut cell = all;
        for &(m, v) in experts.iter().skip(200) {
            cell.subtract(BcmTerm::of(m, v, &params));
        }
        assert_eq!(cell, fused(&params, &experts[..200]));
        // And the sums are the closed form, up to the quantum per term.
        let eta: f64 = experts.iter().map(|(m, v)| m / v).sum();
        assert!((all.eta - eta).abs() <= 500.0 * TERM_QUANTUM);
    }

    #[test]
    fn states_follow_the_thresholds() {
        let params = GpParams::tank();
        let cell = |eta: f64, lambda: f64| BcmCell {
            eta,
            lambda_sum: lambda - 1.0 / params.max_var,
            terms: 1,
        };
        assert_eq!(
            cell(100.0, 10.0).state(&params),
            VoxelState::Unknown,
            "Λ below 50 is unknown"
        );
        // p = 1/(1 + e^{−0.1 η}): η = 20 → 0.88; η = −20 → 0.12; η = 0 → 0.5.
        assert_eq!(cell(20.0, 60.0).state(&params), VoxelState::Occupied);
        assert_eq!(cell(-20.0, 60.0).state(&params), VoxelState::Free);
        assert_eq!(cell(0.0, 60.0).state(&params), VoxelState::Unknown);
        assert!((cell(20.0, 60.0).probability(&params) - 1.0 / (1.0 + (-2.0f64).exp())).abs() < 1e-12);
        assert!((cell(20.0, 60.0).variance(&params) - 1.0 / 60.0).abs() < 1e-12);
    }
}
