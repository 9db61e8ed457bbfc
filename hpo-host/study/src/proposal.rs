//! Proposing points: maximising an acquisition over the unit cube, and building q-point
//! batches (Kriging believer, constant liar, Monte-Carlo qEI) around pending points.
//!
//! Maximisation is multistart: a random screening set plus Gaussian perturbations of the best
//! observed points is evaluated in one vectorised call, the best few distinct candidates are
//! refined locally (projected L-BFGS on LogEI; a compass search on qEI, which has no analytic
//! gradient here), and the best refined point that is not a duplicate wins. Every point is
//! snapped to the values it decodes to (integers) before the duplicate check, so a proposal is
//! exactly what will run.

use crate::acquisition::{Acquisition, LogEi, MonteCarloQei};
use crate::gp::{FitError, GaussianProcess};
use crate::optim::{self, LbfgsSettings};
use crate::space::SearchSpace;
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// How a batch of q points (or one point next to running trials) is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind", deny_unknown_fields)]
pub enum BatchStrategy {
    /// Each chosen or pending point is added to the GP with its predicted mean as its value.
    KrigingBeliever,
    /// Each chosen or pending point is added with a constant "lie".
    ConstantLiar {
        /// Which constant.
        lie: Lie,
    },
    /// Greedy sequential maximisation of the Monte-Carlo qEI of pending ∪ chosen ∪ {x}.
    MonteCarloQei {
        /// Base samples of the estimate (default 512).
        #[serde(default = "default_mc_samples")]
        samples: usize,
    },
}

fn default_mc_samples() -> usize {
    512
}

/// The constant of the constant-liar strategy (Ginsbourger et al. 2010), in the minimisation convention.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Lie {
    /// The best value seen (CL-min: exploitative).
    Min,
    /// The mean of the values seen.
    Mean,
    /// The worst value seen (CL-max: explorative).
    Max,
}

/// Settings of the acquisition maximiser.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaximizerSettings {
    /// Uniform random screening points (default 1500).
    pub random_candidates: usize,
    /// Perturbations of each of the best observed points (default 60).
    pub local_candidates: usize,
    /// How many of the best observed points are perturbed (default 5).
    pub incumbents: usize,
    /// Best distinct screening points refined locally, and as many again from the uniform
    /// points alone (default 4).
    pub refine_starts: usize,
    /// Smallest unit-cube distance between a proposal and any observed, pending or chosen
    /// point (default 1e-3).
    pub min_separation: f64,
}

impl Default for MaximizerSettings {
    fn default() -> Self {
        MaximizerSettings {
            random_candidates: 1500,
            local_candidates: 60,
            incumbents: 5,
            refine_starts: 4,
            min_separation: 1e-3,
        }
    }
}

/// Why no point could be proposed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProposeError {
    /// Every candidate, after snapping, duplicates a known point (a small discrete space is used up).
    #[error("no candidate is at least {min_separation} from the {known} known points")]
    NoDistinctPoint {
        /// The separation asked for.
        min_separation: f64,
        /// Observed, pending and chosen points.
        known: usize,
    },
    /// Adding a fantasy point to the GP failed.
    #[error("could not condition the GP on a pending or chosen point")]
    Condition {
        /// The GP's error.
        #[from]
        source: FitError,
    },
}

fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

fn is_new(p: &[f64], known: &[Vec<f64>], min_sep: f64) -> bool {
    known.iter().all(|k| sq_dist(p, k) >= min_sep * min_sep)
}

/// Maximises `acq` over `[0, 1]^d` and returns the best snapped point not within
/// `min_separation` of `known`. `incumbents` are points worth perturbing (best observations).
pub fn maximize<A: Acquisition, R: Rng + ?Sized>(
    acq: &A,
    space: &SearchSpace,
    incumbents: &[Vec<f64>],
    known: &[Vec<f64>],
    settings: &MaximizerSettings,
    rng: &mut R,
) -> Result<Vec<f64>, ProposeError> {
    maximize_in(acq, space, incumbents, known, settings, 0.0, rng)
}

/// [`maximize`] inside the central box `[margin, 1 − margin]^d` (`margin < 0.5`).
pub fn maximize_in<A: Acquisition, R: Rng + ?Sized>(
    acq: &A,
    space: &SearchSpace,
    incumbents: &[Vec<f64>],
    known: &[Vec<f64>],
    settings: &MaximizerSettings,
    margin: f64,
    rng: &mut R,
) -> Result<Vec<f64>, ProposeError> {
    let d = space.dim();
    maximize_box(acq, space, incumbents, known, settings, &vec![margin; d], &vec![1.0 - margin; d], rng)
}

/// [`maximize`] inside the box `[lo, hi]` (a sub-box of the unit cube).
#[allow(clippy::too_many_arguments)]
pub fn maximize_box<A: Acquisition, R: Rng + ?Sized>(
    acq: &A,
    space: &SearchSpace,
    incumbents: &[Vec<f64>],
    known: &[Vec<f64>],
    settings: &MaximizerSettings,
    lo: &[f64],
    hi: &[f64],
    rng: &mut R,
) -> Result<Vec<f64>, ProposeError> {
    let d = space.dim();
    let mut cands: Vec<Vec<f64>> = (0..settings.random_candidates)
        .map(|_| (0..d).map(|j| lo[j] + (hi[j] - lo[j]) * rng.random::<f64>()).collect())
        .collect();
    for inc in incumbents.iter().take(settings.incumbents) {
        for k in 0..settings.local_candidates {
            // Scales from 0.1 down to 0.001 of the cube, so both basins and the optimum's
            // neighbourhood are sampled.
            let sd = 0.1 * 0.01f64.powf(k as f64 / settings.local_candidates.max(1) as f64);
            cands.push(
                inc.iter()
                    .enumerate()
                    .map(|(j, &c)| (c + sd * rng.sample::<f64, _>(StandardNormal)).clamp(lo[j], hi[j]))
                    .collect(),
            );
        }
    }
    let cands: Vec<Vec<f64>> = cands.into_iter().map(|c| space.snap(&c)).collect();
    let values = acq.values(&cands);
    let mut order: Vec<usize> = (0..cands.len()).filter(|&i| values[i].is_finite()).collect();
    order.sort_by(|&a, &b| values[b].total_cmp(&values[a]));
    // Refine the best few mutually distinct candidates, and as many of the best uniform ones
    // at least 0.1 apart, so a distant basin is refined even when the incumbent's
    // neighbourhood dominates the screening.
    let n_random = settings.random_candidates.min(cands.len());
    let mut starts: Vec<usize> = Vec::new();
    for (pool_random, min_d2) in [(false, 1e-4), (true, 1e-2)] {
        let mut taken = 0;
        for &i in &order {
            if taken >= settings.refine_starts {
                break;
            }
            if pool_random && i >= n_random {
                continue;
            }
            if starts.iter().all(|&s| sq_dist(&cands[s], &cands[i]) > min_d2) {
                starts.push(i);
                taken += 1;
            }
        }
    }
    let mut refined: Vec<(f64, Vec<f64>)> = Vec::new();
    for &s in &starts {
        let x0 = &cands[s];
        let local = match acq.value_and_gradient(x0) {
            Some(_) => optim::minimize(
                |x| acq.value_and_gradient(x).map(|(v, g)| (-v, g.into_iter().map(|c| -c).collect())),
                x0,
                lo,
                hi,
                &LbfgsSettings { max_iters: 50, gtol: 1e-9, ftol: 1e-12, ..Default::default() },
            )
            .map(|m| m.x),
            None => Some(compass_search(acq, x0, values[s], 0.05, 80)),
        };
        if let Some(x) = local {
            let xs = space.snap(&x);
            let v = acq.values(std::slice::from_ref(&xs))[0];
            if v.is_finite() {
                refined.push((v, xs));
            }
        }
    }
    refined.sort_by(|a, b| b.0.total_cmp(&a.0));
    let best = refined
        .into_iter()
        .map(|(_, x)| x)
        .chain(order.iter().map(|&i| cands[i].clone()))
        .find(|x| is_new(x, known, settings.min_separation));
    best.ok_or(ProposeError::NoDistinctPoint { min_separation: settings.min_separation, known: known.len() })
}

/// Derivative-free refinement: coordinate steps of halving size, inside the cube.
fn compass_search<A: Acquisition>(acq: &A, x0: &[f64], f0: f64, step0: f64, max_evals: usize) -> Vec<f64> {
    let d = x0.len();
    let (mut x, mut fx, mut step, mut evals) = (x0.to_vec(), f0, step0, 0);
    while evals < max_evals && step > 1e-4 {
        let mut trial: Vec<Vec<f64>> = Vec::with_capacity(2 * d);
        for j in 0..d {
            for sign in [-1.0, 1.0] {
                let mut t = x.clone();
                t[j] = (t[j] + sign * step).clamp(0.0, 1.0);
                trial.push(t);
            }
        }
        let vals = acq.values(&trial);
        evals += trial.len();
        match vals.iter().enumerate().filter(|(_, v)| v.is_finite()).max_by(|a, b| a.1.total_cmp(b.1)) {
            Some((i, &v)) if v > fx => {
                fx = v;
                x = trial[i].clone();
            }
            _ => step *= 0.5,
        }
    }
    x
}

/// What a batch is proposed from.
pub struct BatchContext<'a> {
    /// The GP on the observed points (minimisation convention).
    pub gp: &'a GaussianProcess,
    /// The space (for snapping).
    pub space: &'a SearchSpace,
    /// Observed points (successful and failed) and their values (`None` for failed).
    pub observed: &'a [Vec<f64>],
    /// Values of the successful observed points, for the liar and the incumbents.
    pub values: &'a [f64],
    /// Unit points of successful observations, parallel to `values`.
    pub value_points: &'a [Vec<f64>],
    /// Running trials' points.
    pub pending: &'a [Vec<f64>],
    /// Factor on the posterior standard deviation in LogEI (1 = LogEI; larger = more global).
    pub sd_scale: f64,
    /// The first this many points of the batch are searched inside the central box
    /// `[central_margin, 1 − central_margin]^d` (exploring points; 0 = none).
    pub central_points: usize,
    /// Margin of that central box.
    pub central_margin: f64,
}

impl BatchContext<'_> {
    /// The box the `k`-th point of the batch is searched in.
    fn search_box(&self, k: usize) -> (Vec<f64>, Vec<f64>) {
        let d = self.space.dim();
        let m = if k < self.central_points { self.central_margin } else { 0.0 };
        (vec![m; d], vec![1.0 - m; d])
    }
}

/// Proposes `q` new points with `strategy`, treating `pending` as already chosen.
pub fn propose_batch<R: Rng + ?Sized>(
    ctx: &BatchContext<'_>,
    q: usize,
    strategy: &BatchStrategy,
    settings: &MaximizerSettings,
    rng: &mut R,
) -> Result<Vec<Vec<f64>>, ProposeError> {
    let best = ctx.values.iter().copied().fold(f64::INFINITY, f64::min);
    let mut order: Vec<usize> = (0..ctx.values.len()).collect();
    order.sort_by(|&a, &b| ctx.values[a].total_cmp(&ctx.values[b]));
    let incumbents: Vec<Vec<f64>> =
        order.iter().take(settings.incumbents).map(|&i| ctx.value_points[i].clone()).collect();
    let mut known: Vec<Vec<f64>> = ctx.observed.iter().chain(ctx.pending).cloned().collect();
    let mut chosen: Vec<Vec<f64>> = Vec::with_capacity(q);
    match strategy {
        BatchStrategy::KrigingBeliever | BatchStrategy::ConstantLiar { .. } => {
            let lie = |gp: &GaussianProcess, x: &[f64]| match strategy {
                BatchStrategy::ConstantLiar { lie: Lie::Min } => best,
                BatchStrategy::ConstantLiar { lie: Lie::Max } => ctx.values.iter().copied().fold(f64::MIN, f64::max),
                BatchStrategy::ConstantLiar { lie: Lie::Mean } => {
                    ctx.values.iter().sum::<f64>() / ctx.values.len() as f64
                }
                _ => gp.predict(&[x.to_vec()])[0].0,
            };
            let mut gp = ctx.gp.clone();
            for p in ctx.pending {
                let v = lie(&gp, p);
                gp = gp.condition(p, v)?;
            }
            for k in 0..q {
                let (lo, hi) = ctx.search_box(k);
                let x = maximize_box(
                    &LogEi::new(&gp, best).with_sd_scale(ctx.sd_scale),
                    ctx.space,
                    &incumbents,
                    &known,
                    settings,
                    &lo,
                    &hi,
                    rng,
                )?;
                if k + 1 < q {
                    let v = lie(&gp, &x);
                    gp = gp.condition(&x, v)?;
                }
                known.push(x.clone());
                chosen.push(x);
            }
        }
        BatchStrategy::MonteCarloQei { samples } => {
            for k in 0..q {
                let (lo, hi) = ctx.search_box(k);
                let fixed: Vec<Vec<f64>> = ctx.pending.iter().chain(&chosen).cloned().collect();
                let x = if fixed.is_empty() {
                    // qEI of one point is EI: use the analytic criterion and its gradient.
                    maximize_box(
                        &LogEi::new(ctx.gp, best).with_sd_scale(ctx.sd_scale),
                        ctx.space,
                        &incumbents,
                        &known,
                        settings,
                        &lo,
                        &hi,
                        rng,
                    )?
                } else {
                    let acq = MonteCarloQei::new(ctx.gp, best, fixed, *samples, rng);
                    maximize_box(&acq, ctx.space, &incumbents, &known, settings, &lo, &hi, rng)?
                };
                known.push(x.clone());
                chosen.push(x);
            }
        }
    }
    Ok(chosen)
}
