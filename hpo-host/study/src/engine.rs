//! The ask/tell optimiser: it proposes points and is told results, and never calls an
//! objective itself, so a study runner, a benchmark or a test can drive it.
//!
//! The engine works in the minimisation convention on the unit cube: a maximised objective is
//! negated when told. Each `ask` fits the GP (warm-started from the previous fit), then
//! proposes with the configured [`BatchStrategy`], treating the running trials given as pending.

use crate::gp::{FitError, GaussianProcess, GpConfig, GpHyperparameters, GpSettings, GpSettingsError};
use crate::proposal::{self, BatchContext, BatchStrategy, MaximizerSettings, ProposeError};
use crate::space::SearchSpace;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Whether the objective is to be minimised or maximised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Smaller is better (synthetic benchmarks, losses).
    Minimize,
    /// Larger is better (RL returns).
    Maximize,
}

impl Direction {
    /// The value in the minimisation convention.
    pub fn to_internal(self, v: f64) -> f64 {
        match self {
            Direction::Minimize => v,
            Direction::Maximize => -v,
        }
    }

    /// Whether `a` is better than `b`.
    pub fn better(self, a: f64, b: f64) -> bool {
        self.to_internal(a) < self.to_internal(b)
    }
}

/// How observed values are transformed before the GP (which then standardises them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OutputTransform {
    /// None: the GP models the (standardised) values themselves, as in the paper.
    Identity,
    /// Gaussian copula: each value is replaced by `Φ⁻¹(rank / (n + 1))` (ties share their mean
    /// rank). Heavy tails, such as a few deep basins in a flat landscape or a few diverged RL
    /// runs, then no longer make the GP overconfident elsewhere (Salinas et al. 2020).
    RankGauss,
    /// Both: the first ⌈q/2⌉ points of each batch exploit, LogEI (Kriging believer) on the GP
    /// of the values after the `power` transform (precise convergence in the incumbent's basin,
    /// with heavy tails compressed); the other ⌊q/2⌋ explore, a more global LogEI (standard
    /// deviation × `explore_sd_scale`) on the GP of their Gaussian-copula transform, which keeps
    /// probing other basins. A single point (async asks) alternates between the two by the
    /// parity of the number of observations. Measured on the 11-function suite
    /// (`bench suite`, docs/ego-suite.md): one exploiting point of four on the untransformed
    /// values left Rosenbrock, Hölder table and Rastrigin well behind.
    Portfolio,
    /// Yeo–Johnson power transform of the standardised values, its exponent fitted by maximum
    /// likelihood (HEBO's output warping): a long tail of bad values (Rosenbrock's walls, a
    /// few diverged runs) is compressed, values near the best keep their spacing, and data that
    /// is already Gaussian is left nearly as it is (exponent ≈ 1).
    Power,
}

/// The Yeo–Johnson transform of `v` with exponent `lambda`.
fn yeo_johnson(v: f64, lambda: f64) -> f64 {
    if v >= 0.0 {
        if lambda.abs() < 1e-9 { v.ln_1p() } else { ((v + 1.0).powf(lambda) - 1.0) / lambda }
    } else if (lambda - 2.0).abs() < 1e-9 {
        -(-v).ln_1p()
    } else {
        -((1.0 - v).powf(2.0 - lambda) - 1.0) / (2.0 - lambda)
    }
}

/// Standardised values, Yeo–Johnson transformed with the exponent in `[−1, 2]` (grid of
/// 0.05) that maximises the Gaussian profile log-likelihood.
fn power_transform(values: &[f64]) -> Vec<f64> {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let sd = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    if !(sd > 0.0 && sd.is_finite()) {
        return values.to_vec();
    }
    let z: Vec<f64> = values.iter().map(|v| (v - mean) / sd).collect();
    let jac: f64 = z.iter().map(|v| v.signum() * v.abs().ln_1p()).sum();
    let loglik = |lambda: f64| {
        let t: Vec<f64> = z.iter().map(|&v| yeo_johnson(v, lambda)).collect();
        let m = t.iter().sum::<f64>() / n;
        let var = t.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n;
        -0.5 * n * var.max(1e-300).ln() + (lambda - 1.0) * jac
    };
    let best = (0..=60)
        .map(|k| -1.0 + 0.05 * k as f64)
        .map(|l| (loglik(l), l))
        .fold((f64::NEG_INFINITY, 1.0), |a, b| if b.0 > a.0 { b } else { a });
    z.iter().map(|&v| yeo_johnson(v, best.1)).collect()
}

/// The transformed values (minimisation convention in, same order out).
pub fn transform_outputs(values: &[f64], t: OutputTransform) -> Vec<f64> {
    match t {
        OutputTransform::Identity | OutputTransform::Portfolio => values.to_vec(),
        OutputTransform::Power => power_transform(values),
        OutputTransform::RankGauss => {
            let n = values.len();
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
            let mut out = vec![0.0; n];
            let mut i = 0;
            while i < n {
                let mut j = i;
                while j + 1 < n && values[order[j + 1]] == values[order[i]] {
                    j += 1;
                }
                // Ranks i+1 … j+1 share their mean.
                let rank = (i + j) as f64 / 2.0 + 1.0;
                let z = crate::acquisition::normal_quantile(rank / (n as f64 + 1.0));
                for k in i..=j {
                    out[order[k]] = z;
                }
                i = j + 1;
            }
            out
        }
    }
}

/// Optimiser settings as written in a study file (unchecked).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OptimizerSettings {
    /// Batch strategy (default Kriging believer).
    pub strategy: BatchStrategy,
    /// Output transform before the GP (default `portfolio`).
    pub output_transform: OutputTransform,
    /// Standard-deviation factor of the exploring LogEI in the `portfolio` transform (default 2).
    pub explore_sd_scale: f64,
    /// Margin of the central box `[m, 1 − m]^d` (unit cube) that the `portfolio`'s exploring
    /// points search, all but one of each batch (default 0.25; 0 = the whole cube). The
    /// posterior variance is largest on the cube's faces and corners, where a point has the
    /// fewest neighbours, so a global criterion over the whole cube spends its budget there
    /// (boundary over-exploration); the exploiting point always searches the whole cube.
    pub explore_margin: f64,
    /// GP fit settings.
    pub gp: GpSettings,
    /// Acquisition maximiser settings.
    pub maximizer: MaximizerSettings,
}

impl Default for OptimizerSettings {
    fn default() -> Self {
        OptimizerSettings {
            strategy: BatchStrategy::KrigingBeliever,
            output_transform: OutputTransform::Portfolio,
            explore_sd_scale: 2.0,
            explore_margin: 0.25,
            gp: GpSettings::default(),
            maximizer: MaximizerSettings::default(),
        }
    }
}

/// Why optimiser settings were rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OptimizerSettingsError {
    /// The GP settings are invalid.
    #[error("invalid gp settings")]
    Gp(#[from] GpSettingsError),
    /// A maximiser count is zero where it must not be.
    #[error("maximizer.{which} must be at least 1")]
    ZeroCount {
        /// The field.
        which: &'static str,
    },
    /// The separation is negative or not finite.
    #[error("maximizer.min_separation must be finite and >= 0, got {value}")]
    BadSeparation {
        /// The value.
        value: f64,
    },
    /// The exploration factor is below 1 or not finite.
    #[error("explore_sd_scale must be finite and >= 1, got {value}")]
    BadSdScale {
        /// The value.
        value: f64,
    },
    /// The central-box margin is outside `[0, 0.5)`.
    #[error("explore_margin must be in [0, 0.5), got {value}")]
    BadMargin {
        /// The value.
        value: f64,
    },
    /// qEI with fewer than 16 samples.
    #[error("strategy monte-carlo-qei needs at least 16 samples, got {samples}")]
    TooFewSamples {
        /// The value.
        samples: usize,
    },
}

/// Checked optimiser settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptimizerConfig {
    /// Batch strategy.
    pub strategy: BatchStrategy,
    /// Output transform.
    pub output_transform: OutputTransform,
    /// Standard-deviation factor of the exploring LogEI (portfolio only).
    pub explore_sd_scale: f64,
    /// Central-box margin of the exploring points (portfolio only).
    pub explore_margin: f64,
    /// GP fit settings.
    pub gp: GpConfig,
    /// Maximiser settings.
    pub maximizer: MaximizerSettings,
}

impl OptimizerSettings {
    /// Validates the settings.
    pub fn check(self) -> Result<OptimizerConfig, OptimizerSettingsError> {
        let gp = self.gp.check()?;
        let m = self.maximizer;
        if m.random_candidates == 0 {
            return Err(OptimizerSettingsError::ZeroCount { which: "random_candidates" });
        }
        if m.refine_starts == 0 {
            return Err(OptimizerSettingsError::ZeroCount { which: "refine_starts" });
        }
        if !(m.min_separation >= 0.0 && m.min_separation.is_finite()) {
            return Err(OptimizerSettingsError::BadSeparation { value: m.min_separation });
        }
        if let BatchStrategy::MonteCarloQei { samples } = self.strategy
            && samples < 16
        {
            return Err(OptimizerSettingsError::TooFewSamples { samples });
        }
        if !(self.explore_sd_scale >= 1.0 && self.explore_sd_scale.is_finite()) {
            return Err(OptimizerSettingsError::BadSdScale { value: self.explore_sd_scale });
        }
        if !(0.0..0.5).contains(&self.explore_margin) {
            return Err(OptimizerSettingsError::BadMargin { value: self.explore_margin });
        }
        Ok(OptimizerConfig {
            strategy: self.strategy,
            output_transform: self.output_transform,
            explore_sd_scale: self.explore_sd_scale,
            explore_margin: self.explore_margin,
            gp,
            maximizer: m,
        })
    }
}

/// Why `ask` failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AskError {
    /// Fewer than two successful observations.
    #[error("the GP needs at least 2 successful trials, have {have}")]
    NotEnoughData {
        /// Successful observations.
        have: usize,
    },
    /// The GP could not be fitted.
    #[error("fitting the GP on {points} points")]
    Fit {
        /// Points.
        points: usize,
        /// Cause.
        source: FitError,
    },
    /// No point could be proposed.
    #[error(transparent)]
    Propose(#[from] ProposeError),
}

/// Why `tell` refused an observation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TellError {
    /// The point's dimension differs from the space's.
    #[error("point has dimension {got}, the space {expected}")]
    Dimension {
        /// Given.
        got: usize,
        /// Expected.
        expected: usize,
    },
    /// A coordinate is outside `[0, 1]` or not finite.
    #[error("point {point:?} is not in the unit cube")]
    OutsideCube {
        /// The point.
        point: Vec<f64>,
    },
}

/// A summary of the GP behind a proposal (stored with the study for the report).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitSummary {
    /// Successful observations the GP was fitted on.
    pub points: usize,
    /// Fitted hyperparameters.
    pub hyperparameters: GpHyperparameters,
    /// Process variance (internal output units).
    pub process_variance: f64,
    /// Concentrated NLML at the optimum.
    pub nlml: f64,
    /// Closed-form leave-one-out R² of the GP's targets (after the output transform).
    pub loo_r2: f64,
    /// Jitter added to the covariance.
    pub jitter: f64,
    /// Seconds spent fitting.
    pub fit_seconds: f64,
}

/// The answer to `ask`.
#[derive(Debug, Clone, PartialEq)]
pub struct Proposal {
    /// Snapped unit-cube points, distinct from every observed, failed and pending point.
    pub points: Vec<Vec<f64>>,
    /// The GP they came from.
    pub fit: FitSummary,
    /// Seconds spent choosing the points after the fit.
    pub propose_seconds: f64,
}

/// The ask/tell EGO engine.
#[derive(Debug, Clone)]
pub struct Optimizer {
    space: SearchSpace,
    config: OptimizerConfig,
    direction: Direction,
    points: Vec<Vec<f64>>,
    values: Vec<f64>,
    failed: Vec<Vec<f64>>,
    /// Stand-in observations the GP sees after the told ones (pruned trials, issue #51).
    provisional: Vec<(Vec<f64>, f64)>,
    last_hyper: Option<GpHyperparameters>,
    last_hyper_rank: Option<GpHyperparameters>,
}

impl Optimizer {
    /// A new engine with no observations.
    pub fn new(space: SearchSpace, config: OptimizerConfig, direction: Direction) -> Self {
        Optimizer {
            space,
            config,
            direction,
            points: Vec::new(),
            values: Vec::new(),
            failed: Vec::new(),
            provisional: Vec::new(),
            last_hyper: None,
            last_hyper_rank: None,
        }
    }

    /// The space.
    pub fn space(&self) -> &SearchSpace {
        &self.space
    }

    fn check_point(&self, unit: &[f64]) -> Result<(), TellError> {
        if unit.len() != self.space.dim() {
            return Err(TellError::Dimension { got: unit.len(), expected: self.space.dim() });
        }
        if unit.iter().any(|c| !(0.0..=1.0).contains(c)) {
            return Err(TellError::OutsideCube { point: unit.to_vec() });
        }
        Ok(())
    }

    /// Records a result (in the study's direction). A non-finite value counts as a failure.
    pub fn tell(&mut self, unit: Vec<f64>, value: f64) -> Result<(), TellError> {
        self.check_point(&unit)?;
        if value.is_finite() {
            self.points.push(unit);
            self.values.push(self.direction.to_internal(value));
        } else {
            self.failed.push(unit);
        }
        Ok(())
    }

    /// Records a failed trial: its point is never proposed again, but the GP does not see it.
    pub fn tell_failed(&mut self, unit: Vec<f64>) -> Result<(), TellError> {
        self.check_point(&unit)?;
        self.failed.push(unit);
        Ok(())
    }

    /// Replaces the provisional observations: (unit point, value in the study's direction)
    /// pairs the GP fits after the told ones, for trials whose value is an estimate (a pruned
    /// trial's extrapolated final value, [`crate::pruner`]). They are not results: [`best`](Self::best)
    /// and [`observations`](Self::observations) ignore them, and each call replaces the last set.
    pub fn set_provisional(&mut self, observations: Vec<(Vec<f64>, f64)>) -> Result<(), TellError> {
        for (u, _) in &observations {
            self.check_point(u)?;
        }
        self.provisional = observations
            .into_iter()
            .filter(|(_, v)| v.is_finite())
            .map(|(u, v)| (u, self.direction.to_internal(v)))
            .collect();
        Ok(())
    }

    /// The GP's data: told points and values, then the provisional ones.
    fn gp_data(&self) -> (Vec<Vec<f64>>, Vec<f64>) {
        let mut points = self.points.clone();
        let mut values = self.values.clone();
        for (u, v) in &self.provisional {
            points.push(u.clone());
            values.push(*v);
        }
        (points, values)
    }

    /// Successful observations so far.
    pub fn observations(&self) -> usize {
        self.values.len()
    }

    /// The best value so far, in the study's direction.
    pub fn best(&self) -> Option<f64> {
        let b = self.values.iter().copied().fold(f64::INFINITY, f64::min);
        b.is_finite().then(|| self.direction.to_internal(b))
    }

    /// Fits the GP on the successful observations (after the configured output transform;
    /// `portfolio` fits on the values themselves here, without its `power` transform).
    pub fn fit(&mut self, seed: u64) -> Result<(GaussianProcess, FitSummary), AskError> {
        self.fit_with(seed, self.config.output_transform)
    }

    fn fit_with(&mut self, seed: u64, transform: OutputTransform) -> Result<(GaussianProcess, FitSummary), AskError> {
        let (points, values) = self.gp_data();
        if values.len() < 2 {
            return Err(AskError::NotEnoughData { have: values.len() });
        }
        let start = Instant::now();
        let cfg = self.config.gp.with_seed(seed);
        let y = transform_outputs(&values, transform);
        let warm = if transform == OutputTransform::RankGauss {
            self.last_hyper_rank.as_ref()
        } else {
            self.last_hyper.as_ref()
        };
        let gp = GaussianProcess::fit(&points, &y, &cfg, warm)
            .map_err(|source| AskError::Fit { points: values.len(), source })?;
        if transform == OutputTransform::RankGauss {
            self.last_hyper_rank = Some(gp.hyperparameters().clone());
        } else {
            self.last_hyper = Some(gp.hyperparameters().clone());
        }
        let summary = FitSummary {
            points: gp.len(),
            hyperparameters: gp.hyperparameters().clone(),
            process_variance: gp.process_variance(),
            nlml: gp.nlml(),
            loo_r2: gp.loo_r2(),
            jitter: gp.jitter(),
            fit_seconds: start.elapsed().as_secs_f64(),
        };
        Ok((gp, summary))
    }

    /// Proposes `q` points, given the unit points of trials still running. `seed` makes the
    /// proposal reproducible; a study derives it from its own seed and the trial number.
    pub fn ask(&mut self, q: usize, pending: &[Vec<f64>], seed: u64) -> Result<Proposal, AskError> {
        let transform = self.config.output_transform;
        // The portfolio's exploiting GP models the power-transformed values (see `Portfolio`).
        let exploit_t = if transform == OutputTransform::Portfolio { OutputTransform::Power } else { transform };
        let (gp, mut fit) = self.fit_with(seed, exploit_t)?;
        let (value_points, _) = self.gp_data();
        let observed: Vec<Vec<f64>> = value_points.iter().chain(&self.failed).cloned().collect();
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
        let (q_main, q_rank) = match transform {
            OutputTransform::Portfolio if q == 1 => {
                if self.values.len().is_multiple_of(2) {
                    (1, 0)
                } else {
                    (0, 1)
                }
            }
            OutputTransform::Portfolio => (q.div_ceil(2), q / 2),
            _ => (q, 0),
        };
        let rank_gp = if q_rank > 0 {
            let (g, f) = self.fit_with(seed.wrapping_add(1), OutputTransform::RankGauss)?;
            fit.fit_seconds += f.fit_seconds;
            Some(g)
        } else {
            None
        };
        let start = Instant::now();
        let mut points = Vec::with_capacity(q);
        let mut pending_all: Vec<Vec<f64>> = pending.to_vec();
        let explore = self.config.explore_sd_scale;
        // Exploring points in the central box, all but one of a batch's; a lone one every
        // other ask, so the faces and corners are still reached (see `explore_margin`).
        let central = match q_rank {
            0 => 0,
            1 => usize::from((self.values.len() / 2).is_multiple_of(2)),
            n => n - 1,
        };
        for (g, n, sd_scale, central_points) in
            [(Some(&gp), q_main, 1.0, 0), (rank_gp.as_ref(), q_rank, explore, central)]
        {
            let Some(g) = g else { continue };
            if n == 0 {
                continue;
            }
            let y = g.targets();
            let ctx = BatchContext {
                gp: g,
                space: &self.space,
                observed: &observed,
                values: &y,
                value_points: &value_points,
                pending: &pending_all,
                sd_scale,
                central_points,
                central_margin: self.config.explore_margin,
            };
            let chosen = proposal::propose_batch(&ctx, n, &self.config.strategy, &self.config.maximizer, &mut rng)?;
            pending_all.extend(chosen.iter().cloned());
            points.extend(chosen);
        }
        Ok(Proposal { points, fit, propose_seconds: start.elapsed().as_secs_f64() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::{MaximinLatinHypercube, SamplingMethod};
    use crate::proposal::Lie;
    use crate::space::{ParameterKind, ParameterSpec, Scale, SearchSpaceSpec};
    use crate::synthetic::SyntheticFunction;

    fn branin_engine(strategy: BatchStrategy) -> Optimizer {
        let f = SyntheticFunction::Branin;
        let space = f.space().check().expect("valid");
        let cfg = OptimizerSettings { strategy, ..OptimizerSettings::default() }.check().expect("valid");
        let mut opt = Optimizer::new(space.clone(), cfg, Direction::Minimize);
        let design = MaximinLatinHypercube::default().sample(12, 2, &mut ChaCha8Rng::seed_from_u64(4));
        for u in design {
            let v = f.eval(&space.from_unit(&u)).expect("2-D");
            opt.tell(u, v).expect("in the cube");
        }
        opt
    }

    #[test]
    fn pending_points_change_the_next_proposal() {
        for strategy in [
            BatchStrategy::KrigingBeliever,
            BatchStrategy::ConstantLiar { lie: Lie::Min },
            BatchStrategy::MonteCarloQei { samples: 256 },
        ] {
            let mut opt = branin_engine(strategy);
            let alone = opt.ask(1, &[], 1).expect("proposes").points;
            let again = opt.ask(1, &[], 1).expect("proposes").points;
            assert_eq!(alone, again, "{strategy:?}: same seed, same data, same proposal");
            let with_pending = opt.ask(1, &alone, 1).expect("proposes").points;
            let d: f64 = alone[0].iter().zip(&with_pending[0]).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
            // Duplicate removal alone would move it by about min_separation (1e-3); the pending
            // point's fantasy must push it well beyond that.
            assert!(d > 0.01, "{strategy:?}: a pending point should push the proposal away, moved {d}");
        }
    }

    #[test]
    fn a_batch_has_distinct_points_away_from_the_data() {
        let mut opt = branin_engine(BatchStrategy::KrigingBeliever);
        let p = opt.ask(4, &[], 2).expect("proposes");
        assert_eq!(p.points.len(), 4);
        for (i, a) in p.points.iter().enumerate() {
            for b in p.points[..i].iter().chain(&opt.points) {
                let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
                assert!(d >= 1e-3, "duplicate proposal {a:?} vs {b:?}");
            }
        }
    }

    #[test]
    fn a_small_integer_space_is_proposed_without_repeats_until_it_is_used_up() {
        let p = |name: &str| ParameterSpec {
            name: name.into(),
            kind: ParameterKind::Int,
            low: 1.0,
            high: 3.0,
            scale: Scale::Linear,
        };
        let space = SearchSpaceSpec { parameters: vec![p("a"), p("b")] }.check().expect("valid");
        let cfg = OptimizerSettings::default().check().expect("valid");
        let mut opt = Optimizer::new(space.clone(), cfg, Direction::Maximize);
        let f = |v: &[f64]| -(v[0] - 2.0).powi(2) - 0.5 * (v[1] - 3.0).powi(2);
        let mut seen: Vec<Vec<f64>> = Vec::new();
        for u in [[0.1, 0.1], [0.9, 0.5]] {
            let u = space.snap(&u);
            seen.push(space.from_unit(&u));
            opt.tell(u.clone(), f(&space.from_unit(&u))).expect("in the cube");
        }
        for k in 0..7 {
            let prop = opt.ask(1, &[], k).expect("a point is left");
            let values = space.from_unit(&prop.points[0]);
            assert!(values.iter().all(|v| v.fract() == 0.0));
            assert!(!seen.contains(&values), "repeated {values:?}");
            assert_eq!(space.snap(&prop.points[0]), prop.points[0], "proposal not snapped");
            seen.push(values.clone());
            opt.tell(prop.points[0].clone(), f(&values)).expect("in the cube");
        }
        assert!(matches!(opt.ask(1, &[], 99), Err(AskError::Propose(ProposeError::NoDistinctPoint { .. }))));
    }

    #[test]
    fn exploring_points_but_one_search_the_central_box() {
        let mut opt = branin_engine(BatchStrategy::KrigingBeliever);
        let margin = opt.config.explore_margin;
        assert_eq!(margin, 0.25, "the documented default");
        for seed in 0..4 {
            let p = opt.ask(4, &[], seed).expect("proposes");
            // Points 0 and 1 exploit (whole cube); point 2 explores the central box; point 3
            // explores the whole cube.
            for x in &p.points[2..3] {
                assert!(x.iter().all(|&c| (margin..=1.0 - margin).contains(&c)), "seed {seed}: {x:?} outside the box");
            }
        }
        let bad = OptimizerSettings { explore_margin: 0.5, ..OptimizerSettings::default() }.check();
        assert_eq!(bad, Err(OptimizerSettingsError::BadMargin { value: 0.5 }));
    }

    #[test]
    fn rank_gauss_is_monotone_symmetric_and_shares_ties() {
        let z = transform_outputs(&[5.0, -1.0, 3.0, 3.0, 100.0], OutputTransform::RankGauss);
        assert!(z[1] < z[2] && z[2] < z[0] && z[0] < z[4]);
        assert_eq!(z[2], z[3]);
        assert!((z[1] + z[4]).abs() < 1e-9, "not symmetric: {z:?}");
        let q = crate::acquisition::normal_quantile;
        assert!((z[2] - q(2.5 / 6.0)).abs() < 1e-12 && (z[0] - q(4.0 / 6.0)).abs() < 1e-12, "{z:?}");
    }

    #[test]
    fn the_power_transform_is_monotone_and_compresses_a_heavy_tail() {
        // Rosenbrock-like: most values small, a few huge.
        let v: Vec<f64> = (0..40).map(|i| (i as f64 / 4.0).powi(4)).collect();
        let t = transform_outputs(&v, OutputTransform::Power);
        assert!(t.windows(2).all(|w| w[0] < w[1]), "not monotone: {t:?}");
        // Standardised, the largest value is many sds out; transformed, it is not.
        let z_max = {
            let m = v.iter().sum::<f64>() / 40.0;
            let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 40.0).sqrt();
            (v[39] - m) / sd
        };
        let tm = t.iter().sum::<f64>() / 40.0;
        let tsd = (t.iter().map(|x| (x - tm).powi(2)).sum::<f64>() / 40.0).sqrt();
        assert!((t[39] - tm) / tsd < 0.7 * z_max, "tail not compressed: {} vs {z_max}", (t[39] - tm) / tsd);
        // Symmetric data is left nearly linear (exponent near 1).
        let lin: Vec<f64> = (0..41).map(|i| i as f64 - 20.0).collect();
        let tl = transform_outputs(&lin, OutputTransform::Power);
        let gaps: Vec<f64> = tl.windows(2).map(|w| w[1] - w[0]).collect();
        let (lo, hi) = gaps.iter().fold((f64::MAX, f64::MIN), |(a, b), &g| (a.min(g), b.max(g)));
        assert!(hi / lo < 1.5, "symmetric data was warped: gaps {lo}..{hi}");
        assert_eq!(transform_outputs(&[2.0, 2.0], OutputTransform::Power), vec![2.0, 2.0], "constant data unchanged");
    }

    #[test]
    fn maximised_objectives_are_negated_inside() {
        let space = SearchSpaceSpec::unit_box(1).check().expect("valid");
        let mut opt = Optimizer::new(space, OptimizerSettings::default().check().expect("valid"), Direction::Maximize);
        opt.tell(vec![0.2], 1.0).expect("ok");
        opt.tell(vec![0.8], 5.0).expect("ok");
        opt.tell(vec![0.5], f64::NAN).expect("a NaN is a failure");
        assert_eq!((opt.best(), opt.observations()), (Some(5.0), 2));
        assert!(matches!(opt.tell(vec![1.5], 0.0), Err(TellError::OutsideCube { .. })));
    }
}
