//! Acquisition functions on a fitted [`GaussianProcess`], in the minimisation convention (the
//! engine negates the objective of a maximised study before the GP sees it).
//!
//! - [`expected_improvement`]: `EI = (f* − μ)Φ(z) + σφ(z)`, `z = (f* − μ)/σ`.
//! - [`log_expected_improvement`]: `ln EI` computed without underflow far from the incumbent
//!   (`ln EI = ln σ + ln h(z)`, `h(z) = zΦ(z) + φ(z)`, with the Mills-ratio form of `h` for
//!   `z < −1`), as LogEI (Ament et al. 2023) does; it is what the maximiser climbs.
//! - [`MonteCarloQei`]: the expected improvement of a whole batch, `E[max(f* − min_j Y_j, 0)]`,
//!   estimated with fixed (common) standard-normal base samples so the estimate is a smooth,
//!   deterministic function of the batch (Ginsbourger et al. 2010).

use crate::gp::GaussianProcess;
use nalgebra::DMatrix;
use rand::Rng;
use rand_distr::StandardNormal;

const SQRT_2PI: f64 = 2.506_628_274_631_000_7;

/// Standard normal density.
pub fn normal_pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / SQRT_2PI
}

/// Standard normal distribution function.
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
}

/// Inverse of the standard normal distribution function (Acklam's rational approximation,
/// relative error below 1.2e-9), for `p` in (0, 1).
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383_577_518_672_69e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] =
        [-5.447609879822406e1, 1.615858368580409e2, -1.556989798598866e2, 6.680131188771972e1, -1.328068155288572e1];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [7.784695709041462e-3, 3.224671290700398e-1, 2.445134137142996, 3.754408661907416];
    let tail = |q: f64| {
        let r = (-2.0 * q.ln()).sqrt();
        (((((C[0] * r + C[1]) * r + C[2]) * r + C[3]) * r + C[4]) * r + C[5])
            / ((((D[0] * r + D[1]) * r + D[2]) * r + D[3]) * r + 1.0)
    };
    if p < 0.02425 {
        tail(p)
    } else if p > 1.0 - 0.02425 {
        -tail(1.0 - p)
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// `1 − t·R(t)` and `R(t)` for `t > 0`, where `R(t) = Φ(−t)/φ(t)` is Mills' ratio.
fn one_minus_t_mills(t: f64) -> (f64, f64) {
    if t < 25.0 {
        let r = normal_cdf(-t) / normal_pdf(t);
        (1.0 - t * r, r)
    } else {
        // Asymptotic series: 1 − tR(t) = t⁻² − 3t⁻⁴ + 15t⁻⁶ − 105t⁻⁸ + …
        let u = 1.0 / (t * t);
        let a = u * (1.0 - u * (3.0 - u * (15.0 - 105.0 * u)));
        (a, (1.0 - a) / t)
    }
}

/// `ln h(z)` and `h'(z)/h(z) = Φ(z)/h(z)`.
fn log_h(z: f64) -> (f64, f64) {
    if z > -1.0 {
        let (pdf, cdf) = (normal_pdf(z), normal_cdf(z));
        let h = z * cdf + pdf;
        (h.ln(), cdf / h)
    } else {
        let t = -z;
        let (a, r) = one_minus_t_mills(t);
        (-0.5 * z * z - SQRT_2PI.ln() + a.ln(), r / a)
    }
}

/// Closed-form expected improvement below `best` of a normal `N(mean, sd²)`.
pub fn expected_improvement(mean: f64, sd: f64, best: f64) -> f64 {
    if !(sd > 0.0) {
        return (best - mean).max(0.0);
    }
    let z = (best - mean) / sd;
    (best - mean) * normal_cdf(z) + sd * normal_pdf(z)
}

/// `ln EI`, accurate where EI itself underflows; `−∞` when `sd = 0` and `mean ≥ best`.
pub fn log_expected_improvement(mean: f64, sd: f64, best: f64) -> f64 {
    if !(sd > 0.0) {
        return (best - mean).max(0.0).ln();
    }
    sd.ln() + log_h((best - mean) / sd).0
}

/// `ln EI` and its partial derivatives in the mean and the standard deviation.
pub fn log_ei_partials(mean: f64, sd: f64, best: f64) -> (f64, f64, f64) {
    let z = (best - mean) / sd;
    let (lh, cdf_over_h) = log_h(z);
    // ∂z/∂μ = −1/σ, ∂z/∂σ = −z/σ; ∂ln EI/∂σ = 1/σ + (h'/h)(−z/σ).
    let d_mean = -cdf_over_h / sd;
    let d_sd = (1.0 - z * cdf_over_h) / sd;
    (sd.ln() + lh, d_mean, d_sd)
}

/// Smallest standard deviation, relative to the GP's output scale, that the maximiser works
/// with: below it LogEI is treated as that of this floor, so its gradient stays finite next to
/// data. It only shapes the search; reported values come from the GP itself.
pub const SD_FLOOR: f64 = 1e-9;

/// A criterion to be maximised over the unit cube.
pub trait Acquisition {
    /// Values at many points (vectorised where the criterion allows).
    fn values(&self, points: &[Vec<f64>]) -> Vec<f64>;
    /// Value and gradient at one point, if the criterion has an analytic gradient.
    fn value_and_gradient(&self, x: &[f64]) -> Option<(f64, Vec<f64>)>;
}

/// LogEI on a GP below the incumbent `best`.
pub struct LogEi<'a> {
    gp: &'a GaussianProcess,
    best: f64,
    sd_floor: f64,
    sd_scale: f64,
}

impl<'a> LogEi<'a> {
    /// LogEI of `gp` below `best`.
    pub fn new(gp: &'a GaussianProcess, best: f64) -> Self {
        let sd_floor = SD_FLOOR * gp.process_variance().sqrt();
        LogEi { gp, best, sd_floor, sd_scale: 1.0 }
    }

    /// LogEI with the posterior standard deviation multiplied by `scale ≥ 1`: a more global
    /// criterion (in the spirit of Schonlau's generalised EI); `scale = 1` is LogEI.
    pub fn with_sd_scale(mut self, scale: f64) -> Self {
        self.sd_scale = scale;
        self
    }
}

impl Acquisition for LogEi<'_> {
    fn values(&self, points: &[Vec<f64>]) -> Vec<f64> {
        self.gp
            .predict(points)
            .into_iter()
            .map(|(m, v)| log_expected_improvement(m, self.sd_scale * v.sqrt().max(self.sd_floor), self.best))
            .collect()
    }

    fn value_and_gradient(&self, x: &[f64]) -> Option<(f64, Vec<f64>)> {
        let p = self.gp.predict_with_gradient(x);
        let sd = p.variance.sqrt();
        let (sd_used, floored) = if sd > self.sd_floor { (sd, false) } else { (self.sd_floor, true) };
        let (v, dm, ds) = log_ei_partials(p.mean, self.sd_scale * sd_used, self.best);
        let grad = (0..x.len())
            .map(|j| dm * p.d_mean[j] + if floored { 0.0 } else { self.sd_scale * ds * p.d_variance[j] / (2.0 * sd) })
            .collect();
        Some((v, grad))
    }
}

/// Monte-Carlo qEI of a candidate joined to a fixed set of points (pending trials and the batch
/// chosen so far): `E[max(best − min(Y_fixed, Y_x), 0)]` under the GP's joint posterior.
pub struct MonteCarloQei<'a> {
    gp: &'a GaussianProcess,
    best: f64,
    fixed: Vec<Vec<f64>>,
    /// Base samples, `samples × (fixed + 1)`.
    base: DMatrix<f64>,
}

impl<'a> MonteCarloQei<'a> {
    /// qEI of `fixed ∪ {x}` below `best`, with `samples` base draws from `rng`.
    pub fn new<R: Rng + ?Sized>(
        gp: &'a GaussianProcess,
        best: f64,
        fixed: Vec<Vec<f64>>,
        samples: usize,
        rng: &mut R,
    ) -> Self {
        let q = fixed.len() + 1;
        let base = DMatrix::from_fn(samples, q, |_, _| rng.sample::<f64, _>(StandardNormal));
        MonteCarloQei { gp, best, fixed, base }
    }

    /// The estimate for an explicit batch (its size must be `fixed + 1`).
    pub fn batch_value(&self, batch: &[Vec<f64>]) -> f64 {
        let (mean, cov) = self.gp.joint(batch);
        mc_qei(&mean, cov, &self.base, self.best)
    }
}

/// MC estimate with base samples `base` (`samples × q`).
pub fn mc_qei(mean: &[f64], mut cov: DMatrix<f64>, base: &DMatrix<f64>, best: f64) -> f64 {
    let q = mean.len();
    // Tiny relative jitter: the batch may contain near-duplicates of each other.
    let scale = (0..q).map(|i| cov[(i, i)]).fold(0.0, f64::max).max(1e-300);
    let l = loop_cholesky(&mut cov, scale);
    let mut total = 0.0;
    for s in 0..base.nrows() {
        let mut min = f64::INFINITY;
        for i in 0..q {
            let mut y = mean[i];
            for k in 0..=i {
                y += l[(i, k)] * base[(s, k)];
            }
            min = min.min(y);
        }
        total += (best - min).max(0.0);
    }
    total / base.nrows() as f64
}

fn loop_cholesky(cov: &mut DMatrix<f64>, scale: f64) -> DMatrix<f64> {
    let q = cov.nrows();
    let mut jitter = 1e-12 * scale;
    loop {
        if let Some(c) = nalgebra::Cholesky::new(cov.clone()) {
            return c.l();
        }
        for i in 0..q {
            cov[(i, i)] += jitter;
        }
        jitter *= 10.0;
        if jitter > scale {
            // A covariance that is not PSD even with jitter of its own scale has no square root
            // worth using; clamp to the diagonal (independent draws), an upper bound on qEI.
            log::warn!("qEI: batch covariance not positive semi-definite; using independent draws");
            return DMatrix::from_fn(q, q, |i, k| if i == k { cov[(i, i)].max(0.0).sqrt() } else { 0.0 });
        }
    }
}

impl Acquisition for MonteCarloQei<'_> {
    fn values(&self, points: &[Vec<f64>]) -> Vec<f64> {
        self.gp
            .joint_with_fixed(&self.fixed, points)
            .into_iter()
            .map(|(mean, cov)| mc_qei(&mean, cov, &self.base, self.best))
            .collect()
    }

    fn value_and_gradient(&self, _x: &[f64]) -> Option<(f64, Vec<f64>)> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::{LatinHypercube, SamplingMethod};
    use crate::gp::GpConfig;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn ei_equals_its_integral_and_a_monte_carlo_estimate() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for &(mean, sd, best) in &[(0.0, 1.0, 0.0), (1.0, 0.5, 0.2), (-2.0, 3.0, 1.0), (5.0, 1.0, 0.0)] {
            let ei = expected_improvement(mean, sd, best);
            // Trapezoid integral of max(best − y, 0) φ((y − mean)/sd)/sd over ±12 sd.
            let steps = 200_000;
            let (a, b) = (mean - 12.0 * sd, mean + 12.0 * sd);
            let h = (b - a) / steps as f64;
            let mut integral = 0.0;
            for i in 0..=steps {
                let y = a + i as f64 * h;
                let w = if i == 0 || i == steps { 0.5 } else { 1.0 };
                integral += w * (best - y).max(0.0) * normal_pdf((y - mean) / sd) / sd * h;
            }
            assert!((ei - integral).abs() < 1e-7 * (1.0 + ei), "{mean} {sd} {best}: {ei} vs {integral}");
            let m = 400_000;
            let samples: Vec<f64> =
                (0..m).map(|_| (best - (mean + sd * rng.sample::<f64, _>(StandardNormal))).max(0.0)).collect();
            let mc = samples.iter().sum::<f64>() / m as f64;
            let se = (samples.iter().map(|v| (v - mc).powi(2)).sum::<f64>() / (m as f64 * (m - 1) as f64)).sqrt();
            assert!((ei - mc).abs() < 4.0 * se + 1e-12, "{mean} {sd} {best}: {ei} vs MC {mc} ± {se}");
            assert!((log_expected_improvement(mean, sd, best) - ei.ln()).abs() < 1e-9);
        }
    }

    #[test]
    fn the_normal_quantile_inverts_the_distribution_function() {
        for p in [1e-8, 0.01, 0.2, 0.5, 0.7, 0.99, 1.0 - 1e-7] {
            let z = normal_quantile(p);
            assert!((normal_cdf(z) - p).abs() < 2e-9 * p.min(1.0 - p).max(1e-3), "{p}: {z}");
        }
    }

    #[test]
    fn log_ei_is_finite_and_smooth_far_below_the_incumbent() {
        // EI underflows to 0 at z = −40; LogEI stays finite and continuous across its branches.
        assert_eq!(expected_improvement(40.0, 1.0, 0.0), 0.0);
        let far = log_expected_improvement(40.0, 1.0, 0.0);
        assert!(far.is_finite() && far < -800.0);
        for z in [-1.0, -25.0] {
            let (lo, hi) =
                (log_expected_improvement(-z + 1e-9, 1.0, 0.0), log_expected_improvement(-z - 1e-9, 1.0, 0.0));
            assert!((lo - hi).abs() < 1e-6, "jump at z = {z}: {lo} vs {hi}");
        }
    }

    #[test]
    fn log_ei_partials_match_finite_differences() {
        for &(m, s) in &[(0.3, 0.7), (4.0, 0.5), (60.0, 2.0)] {
            let (_, dm, ds) = log_ei_partials(m, s, 0.0);
            let h = 1e-6;
            let fdm = (log_expected_improvement(m + h, s, 0.0) - log_expected_improvement(m - h, s, 0.0)) / (2.0 * h);
            let fds = (log_expected_improvement(m, s + h, 0.0) - log_expected_improvement(m, s - h, 0.0)) / (2.0 * h);
            assert!((dm - fdm).abs() < 1e-5 * (1.0 + fdm.abs()), "{m} {s}: {dm} vs {fdm}");
            assert!((ds - fds).abs() < 1e-5 * (1.0 + fds.abs()), "{m} {s}: {ds} vs {fds}");
        }
    }

    fn toy_gp() -> GaussianProcess {
        let x = LatinHypercube.sample(15, 2, &mut ChaCha8Rng::seed_from_u64(4));
        let y: Vec<f64> = x.iter().map(|p| (4.0 * p[0]).sin() + (3.0 * p[1]).cos()).collect();
        GaussianProcess::fit(&x, &y, &GpConfig::default(), None).expect("fits")
    }

    #[test]
    fn log_ei_gradient_on_a_gp_matches_finite_differences() {
        let gp = toy_gp();
        let acq = LogEi::new(&gp, gp.min_target());
        let x0 = [0.42, 0.77];
        let (_, g) = acq.value_and_gradient(&x0).expect("analytic");
        for j in 0..2 {
            let h = 1e-6;
            let (mut a, mut b) = (x0.to_vec(), x0.to_vec());
            a[j] += h;
            b[j] -= h;
            let fd = (acq.values(&[a])[0] - acq.values(&[b])[0]) / (2.0 * h);
            assert!((fd - g[j]).abs() < 1e-4 * (1.0 + fd.abs()), "{j}: {} vs {fd}", g[j]);
        }
    }

    #[test]
    fn qei_with_one_point_equals_ei() {
        let gp = toy_gp();
        let best = gp.min_target();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let qei = MonteCarloQei::new(&gp, best, Vec::new(), 200_000, &mut rng);
        for x in [vec![0.1, 0.9], vec![0.55, 0.35], vec![0.9, 0.1]] {
            let (m, v) = gp.predict(std::slice::from_ref(&x))[0];
            let ei = expected_improvement(m, v.sqrt(), best);
            let mc = qei.values(std::slice::from_ref(&x))[0];
            // Standard error of the MC mean is below sd/√M ≈ 0.0023 sd.
            assert!((mc - ei).abs() < 0.01 * v.sqrt() + 1e-9, "{x:?}: qEI {mc} vs EI {ei}");
        }
    }

    #[test]
    fn qei_of_a_batch_is_at_least_the_best_single_ei() {
        let gp = toy_gp();
        let best = gp.min_target();
        let a = vec![0.2, 0.3];
        let b = vec![0.8, 0.6];
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let qei = MonteCarloQei::new(&gp, best, vec![a.clone()], 50_000, &mut rng);
        let pair = qei.batch_value(&[a.clone(), b.clone()]);
        let eis: Vec<f64> = gp.predict(&[a, b]).iter().map(|(m, v)| expected_improvement(*m, v.sqrt(), best)).collect();
        assert!(pair + 1e-3 >= eis[0].max(eis[1]), "{pair} vs {eis:?}");
        assert!(pair <= eis[0] + eis[1] + 1e-3, "{pair} vs {eis:?}");
    }
}
