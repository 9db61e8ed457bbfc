//! The Gaussian-process surrogate (ordinary kriging) on the unit cube.
//!
//! Model, on standardised outputs `z = (y − ȳ)/s_y`:
//! `z = μ·1 + f + ε`, `Cov = σ² (R(θ) + λ I)`, with an ARD kernel of
//! `s_ik = Σ_j θ_j (x_ij − x_kj)²` — Matérn 5/2 by default, or the paper's Gaussian
//! `R_ik = exp(−s_ik)` ([`Kernel`]) — and a fitted nugget `λ`. The constant mean `μ` and the
//! process variance `σ²` are profiled out in closed form (GLS mean, `σ̂² = rᵀC⁻¹r / n`), so the
//! concentrated negative log marginal likelihood is `n/2 · ln σ̂² + ½ ln|C|` (plus constants),
//! minimised over `(ln θ, ln λ)` with analytic gradients,
//! `∂/∂φ = ½ Σ_ik (C⁻¹ − ααᵀ/σ̂²)_ik ∂C_ik`, `∂C/∂ln θ_j = θ_j D_j ∘ dR/ds`, `∂C/∂ln λ = λ I`,
//! by multistart projected L-BFGS. With many points the starts are screened on a random subset
//! and the best are refined on all points. The Cholesky factorisation falls back to added
//! jitter when `C` is not numerically positive definite, and the jitter used is reported.
//!
//! Predictions are of the latent function `f` (no nugget in the predictive variance), in the
//! original units of `y`. [`GaussianProcess::leave_one_out`] gives the closed-form LOO
//! predictions of ordinary kriging (bordered-system inverse, Dubrule 1983).

use crate::linalg::CholeskyFactor;
use crate::optim::{self, LbfgsSettings};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Settings of the hyperparameter fit (unchecked; see [`GpSettings::check`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GpSettings {
    /// Bounds on every θ_j (default `[0.25, 1e3]`, unit-cube inputs: length-scales
    /// `1/√(2θ)` up to √2, longer ones are not identifiable inside the cube and make the
    /// GP overconfident away from the data).
    pub theta_bounds: (f64, f64),
    /// Bounds on the nugget λ, relative to the process variance (default `[1e-6, 1]`).
    pub nugget_bounds: (f64, f64),
    /// Random starts of the likelihood minimisation (default 6), plus the warm start if given.
    pub starts: usize,
    /// Above this many points the starts are screened on a random subset of this size and the
    /// best two are refined on all points (default 80).
    pub screening_points: usize,
    /// L-BFGS iterations per start (default 60).
    pub max_iters: usize,
    /// Seed for the starts and the subset (default 0).
    pub seed: u64,
    /// The correlation function (default `matern52`; `gaussian` is the paper's).
    pub kernel: Kernel,
}

/// The correlation function of the inputs, of the scaled squared distance
/// `s = Σ_j θ_j (x_j − x'_j)²` (length-scale `ℓ_j = 1/√(2θ_j)`, so `r = √(2s)` is the distance
/// in length-scales).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kernel {
    /// `exp(−s)`: the paper's squared-exponential (Gaussian) kernel, infinitely smooth.
    Gaussian,
    /// Matérn ν = 5/2, `(1 + √5 r + 5r²/3) e^{−√5 r}`: twice differentiable, the default of
    /// BoTorch and Optuna's GP sampler; it does not force rugged or kinked functions (Ackley's
    /// funnel, Rastrigin's and Levy's ripples) to be smooth at the data's scale. The default
    /// since the 11-function suite (docs/ego-suite.md): the sum over functions of the gap to
    /// the optimum, relative to random search's, fell from 2.67 to 2.30 on seeds 10–29.
    #[default]
    Matern52,
}

impl Kernel {
    /// The correlation at scaled squared distance `s`, and `−dk/ds`.
    #[inline]
    fn eval(self, s: f64) -> (f64, f64) {
        match self {
            Kernel::Gaussian => {
                let k = (-s).exp();
                (k, k)
            }
            Kernel::Matern52 => {
                let sr = (10.0 * s.max(0.0)).sqrt(); // √5 r with r = √(2s)
                let e = (-sr).exp();
                ((1.0 + sr + sr * sr / 3.0) * e, 5.0 / 3.0 * (1.0 + sr) * e)
            }
        }
    }
}

impl Default for GpSettings {
    fn default() -> Self {
        GpSettings {
            theta_bounds: (0.25, 1e3),
            nugget_bounds: (1e-6, 1.0),
            starts: 6,
            screening_points: 80,
            max_iters: 60,
            seed: 0,
            kernel: Kernel::Matern52,
        }
    }
}

/// Why [`GpSettings::check`] rejected settings.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpSettingsError {
    /// A bound pair is not `0 < low ≤ high < ∞`.
    #[error("{which} bounds must satisfy 0 < low <= high < inf, got ({low}, {high})")]
    BadBounds {
        /// `theta` or `nugget`.
        which: &'static str,
        /// Lower bound.
        low: f64,
        /// Upper bound.
        high: f64,
    },
    /// `starts` or `max_iters` is zero, or `screening_points` below 10.
    #[error("{which} must be at least {min}, got {got}")]
    TooSmall {
        /// The field.
        which: &'static str,
        /// Its minimum.
        min: usize,
        /// The value.
        got: usize,
    },
}

/// Checked [`GpSettings`] (the default settings are valid).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GpConfig(GpSettings);

impl GpSettings {
    /// Validates the settings.
    pub fn check(self) -> Result<GpConfig, GpSettingsError> {
        for (which, (low, high)) in [("theta", self.theta_bounds), ("nugget", self.nugget_bounds)] {
            if !(low > 0.0 && low <= high && high.is_finite()) {
                return Err(GpSettingsError::BadBounds { which, low, high });
            }
        }
        for (which, min, got) in [
            ("starts", 1, self.starts),
            ("max_iters", 1, self.max_iters),
            ("screening_points", 10, self.screening_points),
        ] {
            if got < min {
                return Err(GpSettingsError::TooSmall { which, min, got });
            }
        }
        Ok(GpConfig(self))
    }
}

impl GpConfig {
    /// The settings.
    pub fn settings(&self) -> &GpSettings {
        &self.0
    }

    /// The same settings with another seed (any seed is valid).
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.0.seed = seed;
        self
    }
}

/// Kernel hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GpHyperparameters {
    /// Inverse squared length-scales θ_j, one per input dimension.
    pub theta: Vec<f64>,
    /// Nugget λ relative to the process variance.
    pub nugget: f64,
}

/// Why a GP could not be fitted or conditioned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Fewer than two points.
    #[error("a GP needs at least 2 points, got {n}")]
    TooFewPoints {
        /// Points given.
        n: usize,
    },
    /// A point has the wrong dimension.
    #[error("point {index} has dimension {got}, expected {expected}")]
    DimensionMismatch {
        /// Index of the point.
        index: usize,
        /// Its dimension.
        got: usize,
        /// The first point's dimension.
        expected: usize,
    },
    /// The numbers of points and values differ.
    #[error("{points} points but {values} values")]
    LengthMismatch {
        /// Points.
        points: usize,
        /// Values.
        values: usize,
    },
    /// An input or output is NaN or infinite.
    #[error("point {index} has a non-finite coordinate or value")]
    NonFinite {
        /// Index of the point.
        index: usize,
    },
    /// All outputs are equal, so they cannot be standardised.
    #[error("all {n} outputs are equal ({value}); nothing to model")]
    ConstantOutputs {
        /// Points.
        n: usize,
        /// The common value.
        value: f64,
    },
    /// No start of the likelihood minimisation gave a finite likelihood.
    #[error("the likelihood is undefined at every start ({starts} tried)")]
    NoStartConverged {
        /// Starts tried.
        starts: usize,
    },
    /// The covariance stayed indefinite even with the largest jitter.
    #[error("covariance not positive definite even with jitter {jitter:e}")]
    NotPositiveDefinite {
        /// The largest jitter tried.
        jitter: f64,
    },
    /// Conditioning on a point made the covariance singular (the point duplicates data).
    #[error("conditioning on this point makes the covariance singular (Schur complement {schur:e})")]
    SingularCondition {
        /// The Schur complement found.
        schur: f64,
    },
}

/// Squared coordinate differences of all pairs `i > k`, `pairs × d`, for fast kernel builds.
struct PairDistances {
    n: usize,
    d: usize,
    diffs: Vec<f64>,
}

impl PairDistances {
    fn new(x: &[f64], n: usize, d: usize) -> Self {
        let mut diffs = Vec::with_capacity(n * (n - 1) / 2 * d);
        for i in 0..n {
            for k in 0..i {
                for j in 0..d {
                    let t = x[i * d + j] - x[k * d + j];
                    diffs.push(t * t);
                }
            }
        }
        PairDistances { n, d, diffs }
    }

    /// `−dk/ds` of all pairs (the likelihood gradient's weights) and the covariance `R + λI`.
    fn covariance(&self, kernel: Kernel, theta: &[f64], nugget: f64) -> (Vec<f64>, DMatrix<f64>) {
        let (n, d) = (self.n, self.d);
        let mut r = Vec::with_capacity(self.diffs.len() / d.max(1));
        let mut c = DMatrix::<f64>::zeros(n, n);
        let mut p = 0;
        for i in 0..n {
            for k in 0..i {
                let s: f64 = (0..d).map(|j| theta[j] * self.diffs[p * d + j]).sum();
                let (v, dv) = kernel.eval(s);
                r.push(dv);
                c[(i, k)] = v;
                c[(k, i)] = v;
                p += 1;
            }
            c[(i, i)] = 1.0 + nugget;
        }
        (r, c)
    }
}

/// Cholesky with increasing jitter on failure; returns the factor and the jitter used.
fn cholesky_with_jitter(c: DMatrix<f64>) -> Result<(CholeskyFactor, f64), FitError> {
    if let Some(ch) = CholeskyFactor::new(&c) {
        return Ok((ch, 0.0));
    }
    let mut jitter = 1e-10;
    while jitter <= 1e-4 {
        let mut cj = c.clone();
        for i in 0..cj.nrows() {
            cj[(i, i)] += jitter;
        }
        if let Some(ch) = CholeskyFactor::new(&cj) {
            log::warn!("GP covariance needed jitter {jitter:e}");
            return Ok((ch, jitter));
        }
        jitter *= 10.0;
    }
    Err(FitError::NotPositiveDefinite { jitter: jitter / 10.0 })
}

/// Everything derived from one factorisation, at given hyperparameters.
struct Solved {
    minv: DMatrix<f64>,
    cinv_one: DVector<f64>,
    one_cinv_one: f64,
    mu: f64,
    alpha: DVector<f64>,
    sigma2: f64,
    log_det: f64,
}

fn solve(chol: &CholeskyFactor, z: &DVector<f64>) -> Solved {
    let log_det = chol.log_det();
    let minv = chol.inverse_factor();
    let (cinv_one, one_cinv_one, mu, alpha, sigma2) = derived(&minv, z);
    Solved { minv, cinv_one, one_cinv_one, mu, alpha, sigma2, log_det }
}

/// GLS mean, weights and process variance from the inverse Cholesky factor `M = L⁻¹`
/// (`C⁻¹ = MᵀM`; products go through `M` for accuracy).
fn derived(minv: &DMatrix<f64>, z: &DVector<f64>) -> (DVector<f64>, f64, f64, DVector<f64>, f64) {
    let n = z.len();
    let m_one = DVector::from_iterator(n, minv.row_iter().map(|r| r.sum()));
    let cinv_one = minv.tr_mul(&m_one);
    let one_cinv_one = m_one.norm_squared();
    let mu = cinv_one.dot(z) / one_cinv_one;
    let resid = z.add_scalar(-mu);
    let m_resid = minv * &resid;
    let alpha = minv.tr_mul(&m_resid);
    let sigma2 = (m_resid.norm_squared() / n as f64).max(1e-300);
    (cinv_one, one_cinv_one, mu, alpha, sigma2)
}

/// Concentrated NLML and its gradient in `(ln θ, ln λ)`.
fn nlml(pairs: &PairDistances, kernel: Kernel, z: &DVector<f64>, logp: &[f64]) -> Option<(f64, Vec<f64>)> {
    let d = pairs.d;
    let n = pairs.n;
    let theta: Vec<f64> = logp[..d].iter().map(|v| v.exp()).collect();
    let nugget = logp[d].exp();
    let (r, c) = pairs.covariance(kernel, &theta, nugget);
    let chol = CholeskyFactor::new(&c)?;
    let log_det = chol.log_det();
    let cinv = chol.inverse();
    let cinv_one = DVector::from_iterator(n, cinv.column_iter().map(|c| c.sum()));
    let mu = cinv_one.dot(z) / cinv_one.sum();
    let resid = z.add_scalar(-mu);
    let alpha = &cinv * &resid;
    let sigma2 = (resid.dot(&alpha) / n as f64).max(1e-300);
    let f = 0.5 * n as f64 * sigma2.ln() + 0.5 * log_det;
    if !f.is_finite() {
        return None;
    }
    let mut grad = vec![0.0; d + 1];
    let inv_s2 = 1.0 / sigma2;
    let mut p = 0;
    let mut trace_w = 0.0;
    let cs = cinv.as_slice();
    for i in 0..n {
        let ai = alpha[i];
        for k in 0..i {
            let w = cs[i * n + k] - ai * alpha[k] * inv_s2;
            let wr = w * r[p];
            for j in 0..d {
                grad[j] -= wr * pairs.diffs[p * d + j];
            }
            p += 1;
        }
        trace_w += cs[i * n + i] - ai * ai * inv_s2;
    }
    for j in 0..d {
        grad[j] *= theta[j];
    }
    grad[d] = 0.5 * nugget * trace_w;
    Some((f, grad))
}

/// A fitted Gaussian process (see the module docs for the model).
#[derive(Debug, Clone)]
pub struct GaussianProcess {
    d: usize,
    kernel: Kernel,
    x: Vec<f64>,
    z: DVector<f64>,
    y_mean: f64,
    y_std: f64,
    hyper: GpHyperparameters,
    sigma2: f64,
    mu: f64,
    /// `M = L⁻¹`, the inverse Cholesky factor of `C = R + λI` (`C⁻¹ = MᵀM`).
    minv: DMatrix<f64>,
    cinv_one: DVector<f64>,
    one_cinv_one: f64,
    alpha: DVector<f64>,
    nlml: f64,
    jitter: f64,
}

/// A posterior mean and variance with their gradients in `x`.
#[derive(Debug, Clone)]
pub struct PredictionGradient {
    /// Posterior mean.
    pub mean: f64,
    /// Posterior variance of the latent function.
    pub variance: f64,
    /// ∂mean/∂x.
    pub d_mean: Vec<f64>,
    /// ∂variance/∂x.
    pub d_variance: Vec<f64>,
}

fn validate(x: &[Vec<f64>], y: &[f64]) -> Result<usize, FitError> {
    if x.len() != y.len() {
        return Err(FitError::LengthMismatch { points: x.len(), values: y.len() });
    }
    if x.len() < 2 {
        return Err(FitError::TooFewPoints { n: x.len() });
    }
    let d = x[0].len();
    for (index, (p, v)) in x.iter().zip(y).enumerate() {
        if p.len() != d {
            return Err(FitError::DimensionMismatch { index, got: p.len(), expected: d });
        }
        if !v.is_finite() || p.iter().any(|c| !c.is_finite()) {
            return Err(FitError::NonFinite { index });
        }
    }
    Ok(d)
}

fn standardise(y: &[f64]) -> Result<(DVector<f64>, f64, f64), FitError> {
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let std = var.sqrt();
    if !(std > 1e-12 * mean.abs().max(1e-300)) {
        return Err(FitError::ConstantOutputs { n: y.len(), value: mean });
    }
    Ok((DVector::from_iterator(y.len(), y.iter().map(|v| (v - mean) / std)), mean, std))
}

impl GaussianProcess {
    /// Fits θ and λ by multistart NLML minimisation. `warm_start`, e.g. the previous fit of a
    /// growing data set, is tried in addition to the random starts.
    pub fn fit(
        x: &[Vec<f64>],
        y: &[f64],
        config: &GpConfig,
        warm_start: Option<&GpHyperparameters>,
    ) -> Result<Self, FitError> {
        let s = config.settings();
        let d = validate(x, y)?;
        let n = x.len();
        let (z, _, _) = standardise(y)?;
        let flat: Vec<f64> = x.iter().flatten().copied().collect();
        let lo: Vec<f64> =
            std::iter::repeat_n(s.theta_bounds.0.ln(), d).chain(std::iter::once(s.nugget_bounds.0.ln())).collect();
        let hi: Vec<f64> =
            std::iter::repeat_n(s.theta_bounds.1.ln(), d).chain(std::iter::once(s.nugget_bounds.1.ln())).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(s.seed);
        // Starts: a central guess, the warm start, then random points of a narrower log box.
        let mut starts: Vec<Vec<f64>> = Vec::new();
        let centre = |v: f64, j: usize| v.clamp(lo[j], hi[j]);
        starts.push((0..=d).map(|j| centre(if j < d { (d as f64).ln() } else { 1e-3f64.ln() }, j)).collect());
        if let Some(w) = warm_start
            && w.theta.len() == d
        {
            starts.push(w.theta.iter().map(|t| t.ln()).chain(std::iter::once(w.nugget.ln())).collect());
        }
        for _ in 1..s.starts {
            starts.push(
                (0..=d)
                    .map(|j| {
                        let (a, b) = if j < d { (1e-2f64.ln(), 1e2f64.ln()) } else { (1e-6f64.ln(), 1e-1f64.ln()) };
                        centre(rng.random_range(a..b), j)
                    })
                    .collect(),
            );
        }
        let lb = LbfgsSettings { max_iters: s.max_iters, ..LbfgsSettings::default() };
        let full = PairDistances::new(&flat, n, d);
        let mut candidates: Vec<(f64, Vec<f64>)> = Vec::new();
        if n > s.screening_points {
            let mut idx: Vec<usize> = (0..n).collect();
            rand::seq::SliceRandom::shuffle(idx.as_mut_slice(), &mut rng);
            idx.truncate(s.screening_points);
            let sub_x: Vec<f64> = idx.iter().flat_map(|&i| x[i].iter().copied()).collect();
            let sub_y: Vec<f64> = idx.iter().map(|&i| y[i]).collect();
            let sub_pairs = PairDistances::new(&sub_x, idx.len(), d);
            let (sub_z, _, _) = standardise(&sub_y)?;
            let screened: Vec<(f64, Vec<f64>, usize)> = starts
                .iter()
                .enumerate()
                .filter_map(|(k, x0)| {
                    optim::minimize(|p| nlml(&sub_pairs, s.kernel, &sub_z, p), x0, &lo, &hi, &lb).map(|m| (m.f, m.x, k))
                })
                .collect();
            // Refine on all points: the warm start (index 1) if given, and the best screened
            // optimum unless it came from the warm start or is no better than it on the subset.
            let warm_index = warm_start.is_some().then_some(1).filter(|_| starts.len() > 1);
            let best = screened.iter().min_by(|a, b| a.0.total_cmp(&b.0));
            let warm_f = warm_index.and_then(|w| screened.iter().find(|c| c.2 == w).map(|c| c.0));
            let mut refine: Vec<Vec<f64>> = Vec::new();
            if let Some(w) = warm_index {
                refine.push(starts[w].clone());
            }
            if let Some(b) = best
                && Some(b.2) != warm_index
                && warm_f.is_none_or(|wf| b.0 < wf - 1e-6 * wf.abs().max(1.0))
            {
                refine.push(b.1.clone());
            }
            let lb_full = LbfgsSettings { max_iters: s.max_iters.min(25), ftol: 1e-9, ..lb };
            for x0 in refine {
                let t = std::time::Instant::now();
                if let Some(m) = optim::minimize(|p| nlml(&full, s.kernel, &z, p), &x0, &lo, &hi, &lb_full) {
                    log::debug!(
                        "GP refine on {n} points: {} evals, {:.3} s, nlml {:.4}",
                        m.evals,
                        t.elapsed().as_secs_f64(),
                        m.f
                    );
                    candidates.push((m.f, m.x));
                }
            }
        } else {
            for x0 in &starts {
                if let Some(m) = optim::minimize(|p| nlml(&full, s.kernel, &z, p), x0, &lo, &hi, &lb) {
                    candidates.push((m.f, m.x));
                }
            }
        }
        let best = candidates
            .into_iter()
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .ok_or(FitError::NoStartConverged { starts: starts.len() })?;
        let hyper = GpHyperparameters { theta: best.1[..d].iter().map(|v| v.exp()).collect(), nugget: best.1[d].exp() };
        log::debug!("GP fit: n = {n}, nlml = {:.4}, theta = {:?}, nugget = {:.3e}", best.0, hyper.theta, hyper.nugget);
        Self::with_kernel(x, y, hyper, s.kernel)
    }

    /// Builds the GP at given hyperparameters, without fitting them (the default kernel).
    pub fn with_hyperparameters(x: &[Vec<f64>], y: &[f64], hyper: GpHyperparameters) -> Result<Self, FitError> {
        Self::with_kernel(x, y, hyper, Kernel::default())
    }

    /// Builds the GP with `kernel` at given hyperparameters, without fitting them.
    pub fn with_kernel(x: &[Vec<f64>], y: &[f64], hyper: GpHyperparameters, kernel: Kernel) -> Result<Self, FitError> {
        let d = validate(x, y)?;
        if hyper.theta.len() != d {
            return Err(FitError::DimensionMismatch { index: 0, got: d, expected: hyper.theta.len() });
        }
        let n = x.len();
        let (z, y_mean, y_std) = standardise(y)?;
        let flat: Vec<f64> = x.iter().flatten().copied().collect();
        let pairs = PairDistances::new(&flat, n, d);
        let (_, c) = pairs.covariance(kernel, &hyper.theta, hyper.nugget);
        let (chol, jitter) = cholesky_with_jitter(c)?;
        let s = solve(&chol, &z);
        let nlml = 0.5 * n as f64 * s.sigma2.ln() + 0.5 * s.log_det;
        Ok(GaussianProcess {
            d,
            kernel,
            x: flat,
            z,
            y_mean,
            y_std,
            hyper,
            sigma2: s.sigma2,
            mu: s.mu,
            minv: s.minv,
            cinv_one: s.cinv_one,
            one_cinv_one: s.one_cinv_one,
            alpha: s.alpha,
            nlml,
            jitter,
        })
    }

    /// Number of training points (including conditioned fantasies).
    pub fn len(&self) -> usize {
        self.z.len()
    }

    /// Whether the GP has no points (never true for a built GP).
    pub fn is_empty(&self) -> bool {
        self.z.is_empty()
    }

    /// Input dimension.
    pub fn dim(&self) -> usize {
        self.d
    }

    /// The kernel hyperparameters.
    pub fn hyperparameters(&self) -> &GpHyperparameters {
        &self.hyper
    }

    /// Process variance σ² in original output units squared.
    pub fn process_variance(&self) -> f64 {
        self.sigma2 * self.y_std * self.y_std
    }

    /// The concentrated NLML at the fitted hyperparameters (standardised outputs, no constants).
    pub fn nlml(&self) -> f64 {
        self.nlml
    }

    /// Jitter that had to be added to the diagonal (0 when none).
    pub fn jitter(&self) -> f64 {
        self.jitter
    }

    fn kernel_row(&self, x: &[f64]) -> DVector<f64> {
        let (d, n) = (self.d, self.len());
        DVector::from_iterator(
            n,
            (0..n).map(|i| {
                let s: f64 = (0..d).map(|j| self.hyper.theta[j] * (x[j] - self.x[i * d + j]).powi(2)).sum();
                self.kernel.eval(s).0
            }),
        )
    }

    /// `−dk/ds` between `x` and every training point.
    fn kernel_slope_row(&self, x: &[f64]) -> Vec<f64> {
        let (d, n) = (self.d, self.len());
        (0..n)
            .map(|i| {
                let s: f64 = (0..d).map(|j| self.hyper.theta[j] * (x[j] - self.x[i * d + j]).powi(2)).sum();
                self.kernel.eval(s).1
            })
            .collect()
    }

    /// The kernel in use.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Posterior mean and latent variance at many points.
    pub fn predict(&self, points: &[Vec<f64>]) -> Vec<(f64, f64)> {
        let m = points.len();
        let n = self.len();
        if m == 0 {
            return Vec::new();
        }
        let mut kstar = DMatrix::<f64>::zeros(m, n);
        for (a, p) in points.iter().enumerate() {
            kstar.row_mut(a).copy_from(&self.kernel_row(p).transpose());
        }
        let v = &kstar * self.minv.transpose();
        let s2 = self.y_std * self.y_std;
        (0..m)
            .map(|a| {
                let kr = kstar.row(a);
                let mean = self.mu + kr.dot(&self.alpha.transpose());
                let u = 1.0 - kr.dot(&self.cinv_one.transpose());
                let var = self.sigma2 * (1.0 - v.row(a).norm_squared() + u * u / self.one_cinv_one);
                (self.y_mean + self.y_std * mean, (var * s2).max(0.0))
            })
            .collect()
    }

    /// Posterior mean and latent variance at one point, with their gradients.
    pub fn predict_with_gradient(&self, x: &[f64]) -> PredictionGradient {
        let (d, n) = (self.d, self.len());
        let r = self.kernel_row(x);
        let v = &self.minv * &r;
        let w = self.minv.tr_mul(&v);
        let u = 1.0 - self.cinv_one.dot(&r);
        let var = self.sigma2 * (1.0 - v.norm_squared() + u * u / self.one_cinv_one);
        let mean = self.mu + r.dot(&self.alpha);
        let slope = self.kernel_slope_row(x);
        let mut d_mean = vec![0.0; d];
        let mut d_var = vec![0.0; d];
        for i in 0..n {
            // dk/dx_j = −slope · 2θ_j (x_j − x_ij), with `dr` below carrying the −2θ_j (…).
            let coef_mean = self.alpha[i] * slope[i];
            let coef_var = (-2.0 * w[i] - 2.0 * u * self.cinv_one[i] / self.one_cinv_one) * slope[i];
            for j in 0..d {
                let dr = -2.0 * self.hyper.theta[j] * (x[j] - self.x[i * d + j]);
                d_mean[j] += coef_mean * dr;
                d_var[j] += coef_var * dr;
            }
        }
        let s2 = self.y_std * self.y_std;
        PredictionGradient {
            mean: self.y_mean + self.y_std * mean,
            variance: (var * s2).max(0.0),
            d_mean: d_mean.iter().map(|v| v * self.y_std).collect(),
            d_variance: d_var.iter().map(|v| v * self.sigma2 * s2).collect(),
        }
    }

    /// Joint posterior of the latent function at `points`: mean vector and covariance matrix.
    pub fn joint(&self, points: &[Vec<f64>]) -> (Vec<f64>, DMatrix<f64>) {
        let q = points.len();
        let n = self.len();
        let mut kstar = DMatrix::<f64>::zeros(q, n);
        for (a, p) in points.iter().enumerate() {
            kstar.row_mut(a).copy_from(&self.kernel_row(p).transpose());
        }
        let v = &kstar * self.minv.transpose();
        let u: Vec<f64> = (0..q).map(|a| 1.0 - kstar.row(a).dot(&self.cinv_one.transpose())).collect();
        let s2 = self.y_std * self.y_std;
        let mean: Vec<f64> =
            (0..q).map(|a| self.y_mean + self.y_std * (self.mu + kstar.row(a).dot(&self.alpha.transpose()))).collect();
        let mut cov = DMatrix::<f64>::zeros(q, q);
        for a in 0..q {
            for b in 0..=a {
                let kab: f64 =
                    (0..self.d).map(|j| self.hyper.theta[j] * (points[a][j] - points[b][j]).powi(2)).sum::<f64>();
                let c =
                    self.sigma2 * (self.kernel.eval(kab).0 - v.row(a).dot(&v.row(b)) + u[a] * u[b] / self.one_cinv_one);
                cov[(a, b)] = c * s2;
                cov[(b, a)] = c * s2;
            }
        }
        (mean, cov)
    }

    /// Joint posteriors of `fixed ∪ {c}` for every candidate `c`, computed together: the
    /// fixed points' part once, the candidates' cross terms by one matrix product. Entry `k` is
    /// the mean vector and covariance of `[fixed…, candidates[k]]` (same as [`Self::joint`]).
    pub fn joint_with_fixed(&self, fixed: &[Vec<f64>], candidates: &[Vec<f64>]) -> Vec<(Vec<f64>, DMatrix<f64>)> {
        let nf = fixed.len();
        if candidates.is_empty() {
            return Vec::new();
        }
        let (mean_f, cov_f) = self.joint(fixed);
        let n = self.len();
        let rows = |pts: &[Vec<f64>]| {
            let mut k = DMatrix::<f64>::zeros(pts.len(), n);
            for (a, p) in pts.iter().enumerate() {
                k.row_mut(a).copy_from(&self.kernel_row(p).transpose());
            }
            k
        };
        let (kf, kc) = (rows(fixed), rows(candidates));
        let vf = &kf * self.minv.transpose();
        let vc = &kc * self.minv.transpose();
        let cross = &vc * vf.transpose();
        let uf: Vec<f64> = (0..nf).map(|a| 1.0 - kf.row(a).dot(&self.cinv_one.transpose())).collect();
        let s2 = self.y_std * self.y_std;
        candidates
            .iter()
            .enumerate()
            .map(|(c, x)| {
                let kr = kc.row(c);
                let uc = 1.0 - kr.dot(&self.cinv_one.transpose());
                let mean_c = self.y_mean + self.y_std * (self.mu + kr.dot(&self.alpha.transpose()));
                let var_c = self.sigma2 * (1.0 - vc.row(c).norm_squared() + uc * uc / self.one_cinv_one) * s2;
                let mut cov = DMatrix::<f64>::zeros(nf + 1, nf + 1);
                cov.view_mut((0, 0), (nf, nf)).copy_from(&cov_f);
                for f in 0..nf {
                    let kxf: f64 = (0..self.d).map(|j| self.hyper.theta[j] * (x[j] - fixed[f][j]).powi(2)).sum();
                    let v =
                        self.sigma2 * (self.kernel.eval(kxf).0 - cross[(c, f)] + uc * uf[f] / self.one_cinv_one) * s2;
                    cov[(nf, f)] = v;
                    cov[(f, nf)] = v;
                }
                cov[(nf, nf)] = var_c;
                let mut mean = mean_f.clone();
                mean.push(mean_c);
                (mean, cov)
            })
            .collect()
    }

    /// Adds a point with a (fantasy) value, keeping the hyperparameters, the standardisation and
    /// σ²; the GLS mean and the weights are updated. Cost O(n²) (block inverse update).
    pub fn condition(&self, x: &[f64], y: f64) -> Result<Self, FitError> {
        let n = self.len();
        if x.len() != self.d {
            return Err(FitError::DimensionMismatch { index: n, got: x.len(), expected: self.d });
        }
        if !y.is_finite() || x.iter().any(|v| !v.is_finite()) {
            return Err(FitError::NonFinite { index: n });
        }
        // New Cholesky row: l = L⁻¹k, l_nn = √(schur); new M = [[M, 0], [−lᵀM / l_nn, 1 / l_nn]].
        let k = self.kernel_row(x);
        let l = &self.minv * &k;
        let schur = 1.0 + self.hyper.nugget + self.jitter - l.norm_squared();
        if !(schur > 1e-12) {
            return Err(FitError::SingularCondition { schur });
        }
        let lnn = schur.sqrt();
        let last = self.minv.tr_mul(&l) / -lnn;
        let mut minv = DMatrix::<f64>::zeros(n + 1, n + 1);
        minv.view_mut((0, 0), (n, n)).copy_from(&self.minv);
        for i in 0..n {
            minv[(n, i)] = last[i];
        }
        minv[(n, n)] = 1.0 / lnn;
        let mut z = self.z.clone().resize_vertically(n + 1, 0.0);
        z[n] = (y - self.y_mean) / self.y_std;
        let (cinv_one, one_cinv_one, mu, alpha, _) = derived(&minv, &z);
        let mut xs = self.x.clone();
        xs.extend_from_slice(x);
        Ok(GaussianProcess {
            d: self.d,
            kernel: self.kernel,
            x: xs,
            z,
            y_mean: self.y_mean,
            y_std: self.y_std,
            hyper: self.hyper.clone(),
            sigma2: self.sigma2,
            mu,
            minv,
            cinv_one,
            one_cinv_one,
            alpha,
            nlml: self.nlml,
            jitter: self.jitter,
        })
    }

    /// Closed-form leave-one-out predictions `(mean, variance)` of each training value, in
    /// original units, at the fitted hyperparameters (the GLS mean re-estimated without the point).
    pub fn leave_one_out(&self) -> Vec<(f64, f64)> {
        let n = self.len();
        let s2 = self.y_std * self.y_std;
        let cinv_diag: Vec<f64> = self.minv.column_iter().map(|c| c.norm_squared()).collect();
        (0..n)
            .map(|i| {
                let q_ii = cinv_diag[i] - self.cinv_one[i] * self.cinv_one[i] / self.one_cinv_one;
                let resid = self.alpha[i] / q_ii;
                let mean = self.z[i] - resid;
                (self.y_mean + self.y_std * mean, self.sigma2 * s2 / q_ii)
            })
            .collect()
    }

    /// Leave-one-out R² = 1 − Σ(y − ŷ₋ᵢ)² / Σ(y − ȳ)².
    pub fn loo_r2(&self) -> f64 {
        let loo = self.leave_one_out();
        let zs: Vec<f64> = self.z.iter().map(|v| self.y_mean + self.y_std * v).collect();
        r_squared(&zs, &loo.iter().map(|p| p.0).collect::<Vec<_>>())
    }

    /// The training values in original units.
    pub fn targets(&self) -> Vec<f64> {
        self.z.iter().map(|v| self.y_mean + self.y_std * v).collect()
    }

    /// The smallest training value in original units.
    pub fn min_target(&self) -> f64 {
        self.targets().into_iter().fold(f64::INFINITY, f64::min)
    }
}

/// Coefficient of determination of predictions `pred` for `y`.
pub fn r_squared(y: &[f64], pred: &[f64]) -> f64 {
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    let ss_tot: f64 = y.iter().map(|v| (v - mean).powi(2)).sum();
    let ss_res: f64 = y.iter().zip(pred).map(|(a, b)| (a - b).powi(2)).sum();
    1.0 - ss_res / ss_tot
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::{LatinHypercube, SamplingMethod};
    use rand_distr::{Distribution, StandardNormal};

    fn branin01(x: &[f64]) -> f64 {
        let (a, b) = (15.0 * x[0] - 5.0, 15.0 * x[1]);
        let t = b - 5.1 / (4.0 * std::f64::consts::PI.powi(2)) * a * a + 5.0 / std::f64::consts::PI * a - 6.0;
        t * t + 10.0 * (1.0 - 1.0 / (8.0 * std::f64::consts::PI)) * a.cos() + 10.0
    }

    fn design(n: usize, d: usize, seed: u64) -> Vec<Vec<f64>> {
        LatinHypercube.sample(n, d, &mut ChaCha8Rng::seed_from_u64(seed))
    }

    #[test]
    fn nlml_gradient_matches_finite_differences() {
        let x = design(30, 3, 1);
        let y: Vec<f64> = x.iter().map(|p| (3.0 * p[0]).sin() + p[1] * p[1] - 0.5 * p[2]).collect();
        let flat: Vec<f64> = x.iter().flatten().copied().collect();
        let pairs = PairDistances::new(&flat, 30, 3);
        let (z, _, _) = standardise(&y).expect("varied");
        let p0 = [0.3f64, 1.2, -0.5, (1e-2f64).ln()];
        for kernel in [Kernel::Gaussian, Kernel::Matern52] {
            let f = |p: &[f64]| nlml(&pairs, kernel, &z, p).expect("defined");
            let (_, g) = f(&p0);
            for j in 0..4 {
                let h = 1e-6;
                let mut a = p0;
                a[j] += h;
                let mut b = p0;
                b[j] -= h;
                let fd = (f(&a).0 - f(&b).0) / (2.0 * h);
                assert!(
                    (fd - g[j]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "{kernel:?} param {j}: analytic {} vs fd {fd}",
                    g[j]
                );
            }
        }
    }

    #[test]
    fn prediction_gradients_match_finite_differences() {
        let x = design(25, 2, 2);
        let y: Vec<f64> = x.iter().map(|p| branin01(p)).collect();
        for kernel in [Kernel::Gaussian, Kernel::Matern52] {
            let cfg = GpSettings { kernel, ..GpSettings::default() }.check().expect("valid");
            let gp = GaussianProcess::fit(&x, &y, &cfg, None).expect("fits");
            assert_eq!(gp.kernel(), kernel);
            let x0 = [0.37, 0.61];
            let pg = gp.predict_with_gradient(&x0);
            let one = gp.predict(&[x0.to_vec()])[0];
            assert!(
                (one.0 - pg.mean).abs() < 1e-9 * (1.0 + one.0.abs())
                    && (one.1 - pg.variance).abs() < 1e-9 * (1.0 + one.1)
            );
            for j in 0..2 {
                let h = 1e-5;
                let mut a = x0.to_vec();
                a[j] += h;
                let mut b = x0.to_vec();
                b[j] -= h;
                let (pa, pb) = (gp.predict(&[a])[0], gp.predict(&[b])[0]);
                let (fm, fv) = ((pa.0 - pb.0) / (2.0 * h), (pa.1 - pb.1) / (2.0 * h));
                assert!((fm - pg.d_mean[j]).abs() < 1e-4 * (1.0 + fm.abs()), "mean {j}: {} vs {fm}", pg.d_mean[j]);
                assert!(
                    (fv - pg.d_variance[j]).abs() < 1e-4 * (1.0 + fv.abs()),
                    "var {j}: {} vs {fv}",
                    pg.d_variance[j]
                );
            }
        }
    }

    #[test]
    fn interpolates_noiseless_data() {
        let x = design(40, 2, 3);
        let y: Vec<f64> = x.iter().map(|p| branin01(p)).collect();
        // A lower nugget floor than the default, so interpolation is exact to 1e-3 of the range.
        let cfg = GpSettings { nugget_bounds: (1e-10, 1.0), ..GpSettings::default() }.check().expect("valid");
        let gp = GaussianProcess::fit(&x, &y, &cfg, None).expect("fits");
        let range = y.iter().cloned().fold(f64::MIN, f64::max) - y.iter().cloned().fold(f64::MAX, f64::min);
        for (p, (m, v)) in gp.predict(&x).iter().enumerate() {
            assert!((m - y[p]).abs() < 1e-3 * range, "point {p}: {m} vs {}", y[p]);
            assert!(v.sqrt() < 1e-2 * range, "point {p}: sd {}", v.sqrt());
        }
        assert!(gp.hyperparameters().nugget < 1e-6, "nugget {}", gp.hyperparameters().nugget);
        // And it generalises: held-out error well below the spread of the data.
        let test = design(50, 2, 99);
        let pred = gp.predict(&test);
        let truth: Vec<f64> = test.iter().map(|p| branin01(p)).collect();
        assert!(r_squared(&truth, &pred.iter().map(|p| p.0).collect::<Vec<_>>()) > 0.98);
    }

    #[test]
    fn recovers_the_length_scales_and_nugget_of_gp_draws() {
        let theta = [2.0, 12.0];
        let nugget = 0.05;
        let n = 220;
        for kernel in [Kernel::Gaussian, Kernel::Matern52] {
            let mut rng = ChaCha8Rng::seed_from_u64(11);
            let (mut log_err_theta, mut log_err_nugget) = (vec![0.0; 2], 0.0);
            let draws = 3;
            let cfg = GpSettings { kernel, ..GpSettings::default() }.check().expect("valid");
            for draw in 0..draws {
                let x = design(n, 2, 100 + draw);
                let flat: Vec<f64> = x.iter().flatten().copied().collect();
                let (_, c) = PairDistances::new(&flat, n, 2).covariance(kernel, &theta, nugget);
                let l = nalgebra::Cholesky::new(c).expect("positive definite").l();
                let e = DVector::from_iterator(n, (0..n).map(|_| StandardNormal.sample(&mut rng)));
                let y: Vec<f64> = (l * e).iter().map(|v| 3.0 + 2.0 * v).collect();
                let gp = GaussianProcess::fit(&x, &y, &cfg, None).expect("fits");
                let h = gp.hyperparameters();
                for j in 0..2 {
                    log_err_theta[j] += (h.theta[j] / theta[j]).ln() / draws as f64;
                }
                log_err_nugget += (h.nugget / nugget).ln() / draws as f64;
            }
            // Mean log-ratio over the draws: within a factor 1.35 for θ, 1.5 for the nugget (1.6
            // for both with Matérn, whose rougher draws pin the short length-scale and the
            // nugget less sharply at this n; its likelihood gradient is checked exactly above).
            let (tol, tol_nugget) = if kernel == Kernel::Gaussian { (1.35f64, 1.5f64) } else { (1.6, 1.6) };
            for (j, e) in log_err_theta.iter().enumerate() {
                assert!(e.abs() < tol.ln(), "{kernel:?} theta {j}: mean log ratio {e}");
            }
            assert!(log_err_nugget.abs() < tol_nugget.ln(), "{kernel:?} nugget: mean log ratio {log_err_nugget}");
        }
    }

    #[test]
    fn closed_form_leave_one_out_equals_brute_force_refits() {
        let x = design(25, 2, 5);
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let y: Vec<f64> = x
            .iter()
            .map(|p| {
                let e: f64 = StandardNormal.sample(&mut rng);
                branin01(p) + 5.0 * e
            })
            .collect();
        let gp = GaussianProcess::fit(&x, &y, &GpConfig::default(), None).expect("fits");
        let loo = gp.leave_one_out();
        let mut brute = Vec::new();
        for i in 0..x.len() {
            let xs: Vec<Vec<f64>> = x.iter().enumerate().filter(|(k, _)| *k != i).map(|(_, p)| p.clone()).collect();
            let ys: Vec<f64> = y.iter().enumerate().filter(|(k, _)| *k != i).map(|(_, v)| *v).collect();
            let sub = GaussianProcess::with_hyperparameters(&xs, &ys, gp.hyperparameters().clone()).expect("builds");
            brute.push(sub.predict(std::slice::from_ref(&x[i]))[0].0);
        }
        for i in 0..x.len() {
            assert!((loo[i].0 - brute[i]).abs() < 1e-6 * (1.0 + brute[i].abs()), "{i}: {} vs {}", loo[i].0, brute[i]);
        }
        let r2_brute = r_squared(&y, &brute);
        assert!((gp.loo_r2() - r2_brute).abs() < 1e-8, "{} vs {r2_brute}", gp.loo_r2());
    }

    #[test]
    fn conditioning_equals_a_refit_at_fixed_hyperparameters() {
        let x = design(20, 2, 7);
        let y: Vec<f64> = x.iter().map(|p| branin01(p)).collect();
        let gp = GaussianProcess::fit(&x, &y, &GpConfig::default(), None).expect("fits");
        let extra = vec![0.5, 0.5];
        let cond = gp.condition(&extra, 42.0).expect("conditions");
        let mut x2 = x.clone();
        x2.push(extra);
        let mut y2 = y.clone();
        y2.push(42.0);
        let refit = GaussianProcess::with_hyperparameters(&x2, &y2, gp.hyperparameters().clone()).expect("builds");
        let test = design(10, 2, 8);
        for (a, b) in cond.predict(&test).iter().zip(refit.predict(&test)) {
            assert!((a.0 - b.0).abs() < 1e-6 * (1.0 + b.0.abs()), "{} vs {}", a.0, b.0);
        }
        let fixed = test[..2].to_vec();
        for (k, (m, c)) in cond.joint_with_fixed(&fixed, &test[2..]).into_iter().enumerate() {
            let mut batch = fixed.clone();
            batch.push(test[2 + k].clone());
            let (m2, c2) = cond.joint(&batch);
            assert!(m.iter().zip(&m2).all(|(a, b)| (a - b).abs() < 1e-9 * (1.0 + b.abs())));
            assert!((c - c2).abs().max() < 1e-9 * (1.0 + cond.process_variance()));
        }
        let (mean, cov) = cond.joint(&test);
        for (k, p) in cond.predict(&test).iter().enumerate() {
            assert!((mean[k] - p.0).abs() < 1e-9 * (1.0 + p.0.abs()) && (cov[(k, k)] - p.1).abs() < 1e-9 * (1.0 + p.1));
        }
    }

    #[test]
    fn bad_inputs_are_rejected_with_their_own_errors() {
        let cfg = GpConfig::default();
        assert!(matches!(GaussianProcess::fit(&[vec![0.1]], &[1.0], &cfg, None), Err(FitError::TooFewPoints { n: 1 })));
        assert!(matches!(
            GaussianProcess::fit(&[vec![0.1], vec![0.2]], &[1.0, f64::NAN], &cfg, None),
            Err(FitError::NonFinite { index: 1 })
        ));
        assert!(matches!(
            GaussianProcess::fit(&[vec![0.1], vec![0.2]], &[1.0, 1.0], &cfg, None),
            Err(FitError::ConstantOutputs { .. })
        ));
        assert!(matches!(
            GaussianProcess::fit(&[vec![0.1], vec![0.2, 0.3]], &[1.0, 2.0], &cfg, None),
            Err(FitError::DimensionMismatch { index: 1, .. })
        ));
        let bad = GpSettings { nugget_bounds: (0.0, 1.0), ..GpSettings::default() };
        assert!(matches!(bad.check(), Err(GpSettingsError::BadBounds { which: "nugget", .. })));
    }
}
