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

/// Training sets up to this size use stack-allocated matrices (`block_depth` 1 gives at
/// most 2 points: one hit and one free mean per voxel).
const MAX_FIXED: usize = 8;

/// Predicts `(μ, σ²)` at every test point from a GP trained on `points`, appending to
/// `out` as `(test index, μ, σ²)`; nothing when `K + Σ` is not positive definite (it
/// always is for positive noise).
pub(crate) fn predict_all(
    kernel: Matern32,
    points: &[TrainingPoint],
    tests: &[Point],
    out: &mut Vec<(usize, f64, f64)>,
) {
    macro_rules! fixed {
        ($($n:literal)*) => {
            match points.len() {
                $($n => predict_fixed::<$n>(kernel, points, tests, out),)*
                _ => predict_dynamic(kernel, points, tests, out),
            }
        };
    }
    const { assert!(MAX_FIXED == 8, "the match below lists 1 ..= MAX_FIXED") };
    fixed!(1 2 3 4 5 6 7 8)
}

/// `μ = k*ᵀ α` with `α = (K + Σ)⁻¹ y`, and `σ² = k(x, x) − vᵀ v` with `L v = k*`, `L` the
/// Cholesky factor of `K + Σ`; for `N` points on the stack.
fn predict_fixed<const N: usize>(
    kernel: Matern32,
    points: &[TrainingPoint],
    tests: &[Point],
    out: &mut Vec<(usize, f64, f64)>,
) {
    let k = nalgebra::SMatrix::<f64, N, N>::from_fn(|i, j| {
        kernel.k(&points[i].position, &points[j].position) + if i == j { points[i].noise_var } else { 0.0 }
    });
    let Some(chol) = k.cholesky() else { return };
    let alpha = chol.solve(&nalgebra::SVector::<f64, N>::from_fn(|i, _| points[i].target));
    let l = chol.l();
    for (t, x) in tests.iter().enumerate() {
        let ks = nalgebra::SVector::<f64, N>::from_fn(|i, _| kernel.k(x, &points[i].position));
        let v = l.solve_lower_triangular(&ks).expect("L has a positive diagonal");
        out.push((t, ks.dot(&alpha), kernel.sf2 - v.norm_squared()));
    }
}

/// The same on the heap, for larger blocks.
fn predict_dynamic(
    kernel: Matern32,
    points: &[TrainingPoint],
    tests: &[Point],
    out: &mut Vec<(usize, f64, f64)>,
) {
    let n = points.len();
    let k = DMatrix::from_fn(n, n, |i, j| {
        kernel.k(&points[i].position, &points[j].position) + if i == j { points[i].noise_var } else { 0.0 }
    });
    let Some(chol) = k.cholesky() else { return };
    let alpha = chol.solve(&DVector::from_iterator(n, points.iter().map(|p| p.target)));
    let l = chol.l();
    for (t, x) in tests.iter().enumerate() {
        let ks = DVector::from_iterator(n, points.iter().map(|p| kernel.k(x, &p.position)));
        let v = l.solve_lower_triangular(&ks).expect("L has a positive diagonal");
        out.push((t, ks.dot(&alpha), kernel.sf2 - v.norm_squared()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SeededRng;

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

    fn random_points(rng: &mut SeededRng, n: usize, heteroscedastic: bool) -> Vec<TrainingPoint> {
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
        let mut rng = SeededRng::new(11);
        for heteroscedastic in [false, true] {
            for n in [1, 2, 5, 20] {
                let pts = random_points(&mut rng, n, heteroscedastic);
                let tests: Vec<Point> = (0..10)
                    .map(|_| Point::new(rng.uniform() * 0.1, rng.uniform() * 0.1, rng.uniform() * 0.1))
                    .collect();
                let mut out = Vec::new();
                predict_all(kernel, &pts, &tests, &mut out);
                assert_eq!(out.len(), 10);
                for (t, m, v) in out {
                    let (m_ref, v_ref) = dense(kernel, &pts, &tests[t]);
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
        let predict = |pts: &[TrainingPoint]| {
            let mut out = Vec::new();
            predict_all(kernel, pts, &[x], &mut out);
            (out[0].1, out[0].2)
        };
        let (m_sure, v_sure) = predict(&sure);
        let (m_unsure, v_unsure) = predict(&unsure);
        assert!(
            m_sure > 2.0 * m_unsure && m_unsure > 0.0,
            "{m_sure} vs {m_unsure}"
        );
        assert!(v_sure < v_unsure && v_unsure < kernel.sf2);
    }
}
