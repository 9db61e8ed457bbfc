//! Initial designs: plain and maximin Latin hypercubes on the unit cube.
//!
//! A Latin hypercube of `n` points puts exactly one point in each of the `n` equal bins of every
//! coordinate. The maximin variant then improves the Morris–Mitchell criterion
//! `φ_p = (Σ_{i<j} d_ij^{−p})^{1/p}` (large `p` ≈ maximising the smallest pairwise distance) by
//! swapping values within a column, which keeps the stratification. Every design takes its
//! RNG from the caller, so it is reproducible from the study seed.

use rand::Rng;
use rand::seq::SliceRandom;

/// A way of placing `n` points in `[0, 1]^d`.
pub trait SamplingMethod {
    /// Draws `n` points of dimension `dim` using `rng`.
    fn sample<R: Rng + ?Sized>(&self, n: usize, dim: usize, rng: &mut R) -> Vec<Vec<f64>>;
}

/// A plain (random) Latin hypercube.
#[derive(Debug, Clone, Copy, Default)]
pub struct LatinHypercube;

impl SamplingMethod for LatinHypercube {
    fn sample<R: Rng + ?Sized>(&self, n: usize, dim: usize, rng: &mut R) -> Vec<Vec<f64>> {
        let mut points = vec![vec![0.0; dim]; n];
        let mut perm: Vec<usize> = (0..n).collect();
        for j in 0..dim {
            perm.shuffle(rng);
            for (i, &bin) in perm.iter().enumerate() {
                points[i][j] = (bin as f64 + rng.random::<f64>()) / n as f64;
            }
        }
        points
    }
}

/// A Latin hypercube optimised for the maximin criterion by column swaps.
#[derive(Debug, Clone, Copy)]
pub struct MaximinLatinHypercube {
    /// Random column swaps tried (default 20 000).
    pub swaps: usize,
    /// Exponent `p` of the Morris–Mitchell criterion (default 50).
    pub p: f64,
}

impl Default for MaximinLatinHypercube {
    fn default() -> Self {
        MaximinLatinHypercube { swaps: 20_000, p: 50.0 }
    }
}

/// The smallest pairwise Euclidean distance of a design (∞ for fewer than two points).
pub fn min_distance(points: &[Vec<f64>]) -> f64 {
    let mut best = f64::INFINITY;
    for i in 0..points.len() {
        for j in 0..i {
            best = best.min(sq_dist(&points[i], &points[j]));
        }
    }
    best.sqrt()
}

fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

impl SamplingMethod for MaximinLatinHypercube {
    fn sample<R: Rng + ?Sized>(&self, n: usize, dim: usize, rng: &mut R) -> Vec<Vec<f64>> {
        let mut x = LatinHypercube.sample(n, dim, rng);
        if n < 3 || dim == 0 {
            return x;
        }
        // Squared distances, and the criterion's terms d^{-p} computed as (d²)^{-p/2}, scaled
        // by the current minimum so they neither overflow nor underflow.
        let mut d2 = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..i {
                let d = sq_dist(&x[i], &x[j]);
                d2[i * n + j] = d;
                d2[j * n + i] = d;
            }
        }
        let half_p = self.p / 2.0;
        let scale = x_min_d2(&d2, n);
        let term = |d: f64| (scale / d.max(1e-300)).powf(half_p);
        let mut phi: f64 = (0..n).map(|i| (0..i).map(|j| term(d2[i * n + j])).sum::<f64>()).sum();
        let mut new_a = vec![0.0; n];
        let mut new_b = vec![0.0; n];
        for _ in 0..self.swaps {
            let k = rng.random_range(0..dim);
            let a = rng.random_range(0..n);
            let b = rng.random_range(0..n);
            if a == b {
                continue;
            }
            let (xa, xb) = (x[a][k], x[b][k]);
            let mut delta = 0.0;
            for j in 0..n {
                if j == a || j == b {
                    continue;
                }
                let xj = x[j][k];
                new_a[j] = d2[a * n + j] - (xa - xj).powi(2) + (xb - xj).powi(2);
                new_b[j] = d2[b * n + j] - (xb - xj).powi(2) + (xa - xj).powi(2);
                delta += term(new_a[j]) - term(d2[a * n + j]) + term(new_b[j]) - term(d2[b * n + j]);
            }
            if delta < 0.0 {
                phi += delta;
                x[a][k] = xb;
                x[b][k] = xa;
                for j in 0..n {
                    if j == a || j == b {
                        continue;
                    }
                    d2[a * n + j] = new_a[j];
                    d2[j * n + a] = new_a[j];
                    d2[b * n + j] = new_b[j];
                    d2[j * n + b] = new_b[j];
                }
            }
        }
        log::debug!("maximin LHS: n = {n}, d = {dim}, scaled phi_p = {phi:.4e}");
        x
    }
}

fn x_min_d2(d2: &[f64], n: usize) -> f64 {
    let mut m = f64::INFINITY;
    for i in 0..n {
        for j in 0..i {
            m = m.min(d2[i * n + j]);
        }
    }
    m.max(1e-300)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn assert_stratified(points: &[Vec<f64>], dim: usize) {
        let n = points.len();
        for j in 0..dim {
            let mut bins: Vec<usize> = points.iter().map(|p| (p[j] * n as f64).floor() as usize).collect();
            bins.sort_unstable();
            assert_eq!(bins, (0..n).collect::<Vec<_>>(), "dimension {j} is not one point per bin");
        }
    }

    #[test]
    fn both_designs_put_one_point_in_each_bin_of_each_dimension() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        assert_stratified(&LatinHypercube.sample(50, 6, &mut rng), 6);
        assert_stratified(&MaximinLatinHypercube::default().sample(50, 6, &mut rng), 6);
    }

    #[test]
    fn maximin_design_spreads_points_further_than_a_plain_one() {
        let (mut plain, mut maximin) = (0.0, 0.0);
        for seed in 0..5 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            plain += min_distance(&LatinHypercube.sample(40, 4, &mut rng));
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            maximin += min_distance(&MaximinLatinHypercube::default().sample(40, 4, &mut rng));
        }
        assert!(maximin > 1.3 * plain, "maximin {maximin} vs plain {plain}");
    }

    #[test]
    fn same_seed_same_design() {
        let a = MaximinLatinHypercube::default().sample(20, 3, &mut ChaCha8Rng::seed_from_u64(1));
        let b = MaximinLatinHypercube::default().sample(20, 3, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(a, b);
    }
}
