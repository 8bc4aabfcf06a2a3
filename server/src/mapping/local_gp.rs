//! One block's Gaussian process: Matérn ν = 3/2 kernel, heteroscedastic noise
//! `K + diag(σ²_n,i)`, Cholesky factorisation (paper Eqs. matern and the GPC predictive).

use nalgebra::{DMatrix, DVector};

use crate::geometry::Point;

/// A training sample: a position, its target (+1 hit, −1 free) and its noise variance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TrainingPoint {
    pub position: Point,
    pub target: f64,
    pub noise_var: f64,
}

/// Matérn 3/2: `k(d) = σ_f² (1 + √3 d/ℓ) exp(−√3 d/ℓ)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Matern32 {
    pub sf2: f64,
    pub ell: f64,
}

impl Matern32 {
    #[inline]
    pub fn k(&self, a: &Point, b: &Point) -> f64 {
        let r = 3f64.sqrt() * (a - b).norm() / self.ell;
        self.sf2 * (1.0 + r) * (-r).exp()
    }
}

/// A trained local GP.
#[derive(Debug, Clone)]
pub(crate) struct LocalGp<'a> {
    kernel: Matern32,
    points: &'a [TrainingPoint],
    /// Cholesky factor L of K + Σ.
    chol: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    /// (K + Σ)⁻¹ y.
    alpha: DVector<f64>,
}

impl<'a> LocalGp<'a> {
    /// Trains on `points`; `None` if `K + Σ` is not positive definite (it always is for
    /// positive noise).
    pub fn train(kernel: Matern32, points: &'a [TrainingPoint]) -> Option<Self> {
        let n = points.len();
        let k = DMatrix::from_fn(n, n, |i, j| {
            kernel.k(&points[i].position, &points[j].position)
                + if i == j { points[i].noise_var } else { 0.0 }
        });
        let chol = k.cholesky()?;
        let y = DVector::from_iterator(n, points.iter().map(|p| p.target));
        let alpha = chol.solve(&y);
        Some(Self {
            kernel,
            points,
            chol,
            alpha,
        })
    }

    /// Posterior mean and variance of the latent function at `x`:
    /// `μ = k*ᵀ α`, `σ² = k(x, x) − vᵀ v` with `L v = k*`.
    pub fn predict(&self, x: &Point) -> (f64, f64) {
        let ks = DVector::from_iterator(
            self.points.len(),
            self.points.iter().map(|p| self.kernel.k(x, &p.position)),
        );
        let mean = ks.dot(&self.alpha);
        let v = self
            .chol
            .l()
            .solve_lower_triangular(&ks)
            .expect("L has a positive diagonal");
        (mean, self.kernel.sf2 - v.norm_squared())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::SimRng;

    /// Dense reference: (K+Σ)⁻¹ by a full LU inverse, in f64.
    fn dense(kernel: Matern32, pts: &[TrainingPoint], x: &Point) -> (f64, f64) {
        let n = pts.len();
        let k = DMatrix::from_fn(n, n, |i, j| {
            kernel.k(&pts[i].position, &pts[j].position) + if i == j { pts[i].noise_var } else { 0.0 }
        });
        let inv = k.try_inverse().unwrap();
        let ks = DVector::from_iterator(n, pts.iter().map(|p| kernel.k(x, &p.position)));
        let y = DVector::from_iterator(n, pts.iter().map(|p| p.target));
        (
            (ks.transpose() * &inv * y)[0],
            kernel.sf2 - (ks.transpose() * inv * &ks)[0],
        )
    }

    fn random_points(rng: &mut SimRng, n: usize, heteroscedastic: bool) -> Vec<TrainingPoint> {
        (0..n)
            .map(|_| TrainingPoint {
                position: Point::new(rng.uniform() * 0.1, rng.uniform() * 0.1, rng.uniform() * 0.1),
                target: if rng.uniform() < 0.5 { 1.0 } else { -1.0 },
                noise_var: if heteroscedastic {
                    0.01 + rng.uniform() * 2.0
                } else {
                    0.01
                },
            })
            .collect()
    }

    #[test]
    fn matches_a_dense_solve_to_1e9() {
        let kernel = Matern32 { sf2: 0.1, ell: 0.025 };
        let mut rng = SimRng::new(11);
        for heteroscedastic in [false, true] {
            for n in [1, 2, 5, 20] {
                let pts = random_points(&mut rng, n, heteroscedastic);
                let gp = LocalGp::train(kernel, &pts).unwrap();
                for _ in 0..10 {
                    let x = Point::new(rng.uniform() * 0.1, rng.uniform() * 0.1, rng.uniform() * 0.1);
                    let (m, v) = gp.predict(&x);
                    let (m_ref, v_ref) = dense(kernel, &pts, &x);
                    assert!(
                        (m - m_ref).abs() < 1e-9 && (v - v_ref).abs() < 1e-9,
                        "n={n}: ({m}, {v}) vs ({m_ref}, {v_ref})"
                    );
                }
            }
        }
    }

    #[test]
    fn a_noisy_point_moves_the_posterior_less() {
        let kernel = Matern32 { sf2: 0.1, ell: 0.025 };
        let at = Point::new(0.0, 0.0, 0.0);
        let x = Point::new(0.01, 0.0, 0.0);
        let one = |noise_var| {
            [TrainingPoint {
                position: at,
                target: 1.0,
                noise_var,
            }]
        };
        let sure = one(0.05);
        let unsure = one(2.0);
        let (m_sure, v_sure) = LocalGp::train(kernel, &sure).unwrap().predict(&x);
        let (m_unsure, v_unsure) = LocalGp::train(kernel, &unsure).unwrap().predict(&x);
        assert!(
            m_sure > 2.0 * m_unsure && m_unsure > 0.0,
            "{m_sure} vs {m_unsure}"
        );
        assert!(v_sure < v_unsure && v_unsure < kernel.sf2);
    }
}
