//! The optimiser benchmark: repeated seeded EGO runs on a synthetic or command objective,
//! summarised as JSON (median best, runs below a threshold, fit and proposal times), and the
//! timing probes for one GP fit and one q-point proposal at a given data size.

use crate::design::{MaximinLatinHypercube, SamplingMethod};
use crate::engine::{AskError, Direction, Optimizer, OptimizerConfig, TellError};
use crate::objective::{CommandObjective, RunError, TrialInput};
use crate::space::SearchSpace;
use crate::synthetic::{SyntheticError, SyntheticFunction, SyntheticObjective};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::time::Instant;

/// What the benchmark evaluates (always minimised).
#[derive(Debug, Clone)]
pub enum BenchObjective {
    /// In-process synthetic function.
    Synthetic(SyntheticObjective),
    /// A command speaking the objective protocol, one child per evaluation.
    Command(CommandObjective),
}

/// Benchmark settings.
#[derive(Debug, Clone)]
pub struct BenchSettings {
    /// Initial design size.
    pub init: usize,
    /// EGO iterations (batches).
    pub iters: usize,
    /// Batch size q.
    pub q: usize,
    /// Number of seeds (runs), seeds `0..seeds` offset by `seed_offset`.
    pub seeds: u64,
    /// First seed.
    pub seed_offset: u64,
    /// Count runs whose best is below this.
    pub threshold: f64,
}

/// Why the benchmark stopped.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The engine refused to propose.
    #[error("seed {seed}: ask failed")]
    Ask {
        /// Run.
        seed: u64,
        /// Cause.
        source: AskError,
    },
    /// The engine refused an observation.
    #[error("seed {seed}: tell failed")]
    Tell {
        /// Run.
        seed: u64,
        /// Cause.
        source: TellError,
    },
    /// A synthetic evaluation failed.
    #[error(transparent)]
    Synthetic(#[from] SyntheticError),
    /// A command evaluation failed.
    #[error("seed {seed}: command objective failed")]
    Command {
        /// Run.
        seed: u64,
        /// Cause.
        source: RunError,
    },
    /// Zero runs, batches or initial points.
    #[error("init, q and seeds must be at least 1 (init at least 2)")]
    Empty,
}

/// One run's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRun {
    /// Seed.
    pub seed: u64,
    /// Best value found.
    pub best: f64,
    /// Noiseless value at the point of the best observation (synthetic objectives; differs
    /// from `best` only for the noisy variant).
    pub best_noiseless: Option<f64>,
    /// Best value after the initial design.
    pub best_initial: f64,
    /// Evaluations until the best was found.
    pub best_at: usize,
    /// Mean GP fit time per ask, seconds.
    pub mean_fit_s: f64,
    /// Mean proposal time per ask (after the fit), seconds.
    pub mean_propose_s: f64,
    /// LOO R² of the last fit.
    pub last_loo_r2: f64,
}

/// The benchmark's JSON report.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// Objective description.
    pub objective: String,
    /// Strategy description.
    pub strategy: String,
    /// Settings.
    pub init: usize,
    /// EGO iterations.
    pub iters: usize,
    /// Batch size.
    pub q: usize,
    /// Evaluations per run.
    pub evaluations: usize,
    /// Median best over runs.
    pub median_best: f64,
    /// Median of the noiseless values at the best observations (synthetic objectives).
    pub median_best_noiseless: Option<f64>,
    /// Threshold counted.
    pub threshold: f64,
    /// Runs with best below the threshold.
    pub runs_below_threshold: usize,
    /// Number of runs.
    pub runs: usize,
    /// Known global minimum (synthetic only).
    pub global_minimum: Option<f64>,
    /// Mean fit time over all asks, seconds.
    pub mean_fit_s: f64,
    /// Mean proposal time over all asks, seconds.
    pub mean_propose_s: f64,
    /// Per-run details.
    pub per_run: Vec<BenchRun>,
}

/// Median of a non-empty slice.
pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) }
}

fn evaluate(obj: &BenchObjective, space: &SearchSpace, unit: &[f64], n: u64, seed: u64) -> Result<f64, BenchError> {
    let values = space.from_unit(unit);
    match obj {
        BenchObjective::Synthetic(s) => Ok(s.eval(&values, seed.wrapping_mul(1_000_003).wrapping_add(n))?),
        BenchObjective::Command(c) => {
            let params =
                space.parameters().iter().zip(&values).map(|(p, v)| (p.name.clone(), serde_json::json!(v))).collect();
            let input = TrialInput { trial: n, seed: seed.wrapping_mul(1_000_003).wrapping_add(n), params };
            c.run(&input).map(|o| o.value).map_err(|source| BenchError::Command { seed, source })
        }
    }
}

/// Runs the benchmark.
pub fn run_benchmark(
    obj: &BenchObjective,
    space: &SearchSpace,
    config: &OptimizerConfig,
    settings: &BenchSettings,
    mut progress: impl FnMut(u64, f64),
) -> Result<BenchReport, BenchError> {
    if settings.init < 2 || settings.q == 0 || settings.seeds == 0 {
        return Err(BenchError::Empty);
    }
    let mut runs = Vec::new();
    for seed in settings.seed_offset..settings.seed_offset + settings.seeds {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut opt = Optimizer::new(space.clone(), *config, Direction::Minimize);
        let design = MaximinLatinHypercube::default().sample(settings.init, space.dim(), &mut rng);
        let mut count = 0u64;
        let (mut best, mut best_at) = (f64::INFINITY, 0usize);
        let mut best_point: Vec<f64> = Vec::new();
        for u in design {
            let u = space.snap(&u);
            let v = evaluate(obj, space, &u, count, seed)?;
            count += 1;
            if v < best {
                best = v;
                best_at = count as usize;
                best_point = u.clone();
            }
            opt.tell(u, v).map_err(|source| BenchError::Tell { seed, source })?;
        }
        let best_initial = best;
        let (mut fit_s, mut prop_s, mut r2) = (0.0, 0.0, f64::NAN);
        for it in 0..settings.iters {
            let p = opt
                .ask(settings.q, &[], seed.wrapping_mul(7919).wrapping_add(it as u64))
                .map_err(|source| BenchError::Ask { seed, source })?;
            fit_s += p.fit.fit_seconds;
            prop_s += p.propose_seconds;
            r2 = p.fit.loo_r2;
            for u in p.points {
                let v = evaluate(obj, space, &u, count, seed)?;
                count += 1;
                if v < best {
                    best = v;
                    best_at = count as usize;
                    best_point = u.clone();
                }
                opt.tell(u, v).map_err(|source| BenchError::Tell { seed, source })?;
            }
        }
        let iters = settings.iters.max(1) as f64;
        progress(seed, best);
        let best_noiseless = match obj {
            BenchObjective::Synthetic(s) => Some(s.function.eval(&space.from_unit(&best_point))?),
            BenchObjective::Command(_) => None,
        };
        runs.push(BenchRun {
            seed,
            best,
            best_noiseless,
            best_initial,
            best_at,
            mean_fit_s: fit_s / iters,
            mean_propose_s: prop_s / iters,
            last_loo_r2: r2,
        });
    }
    let bests: Vec<f64> = runs.iter().map(|r| r.best).collect();
    let n = runs.len() as f64;
    Ok(BenchReport {
        objective: match obj {
            BenchObjective::Synthetic(s) => format!(
                "{}{}",
                s.function.name(),
                if s.noise_sd > 0.0 { format!(" + N(0, {}²)", s.noise_sd) } else { String::new() }
            ),
            BenchObjective::Command(c) => format!("command {:?} {:?}", c.program, c.args),
        },
        strategy: format!("{:?}", config.strategy),
        init: settings.init,
        iters: settings.iters,
        q: settings.q,
        evaluations: settings.init + settings.iters * settings.q,
        median_best: median(&bests),
        median_best_noiseless: runs.iter().map(|r| r.best_noiseless).collect::<Option<Vec<f64>>>().map(|v| median(&v)),
        threshold: settings.threshold,
        runs_below_threshold: bests.iter().filter(|&&b| b < settings.threshold).count(),
        runs: runs.len(),
        global_minimum: match obj {
            BenchObjective::Synthetic(s) => Some(s.function.minimum()),
            BenchObjective::Command(_) => None,
        },
        mean_fit_s: runs.iter().map(|r| r.mean_fit_s).sum::<f64>() / n,
        mean_propose_s: runs.iter().map(|r| r.mean_propose_s).sum::<f64>() / n,
        per_run: runs,
    })
}

/// Timing of one cold GP fit and one q-point proposal at a given size.
#[derive(Debug, Clone, Serialize)]
pub struct TimingReport {
    /// Function the data came from.
    pub function: String,
    /// Points in the fit probe.
    pub fit_points: usize,
    /// Seconds for a cold fit (no warm start) on `fit_points` points.
    pub fit_seconds: f64,
    /// Points the proposal was made from.
    pub propose_points: usize,
    /// Batch size.
    pub q: usize,
    /// Seconds for the whole `ask` (warm-started fit + q-point proposal).
    pub ask_seconds: f64,
    /// Of which the fit.
    pub ask_fit_seconds: f64,
    /// Of which the proposal.
    pub ask_propose_seconds: f64,
    /// LOO R² of the cold fit.
    pub loo_r2: f64,
}

/// Times a cold fit on `fit_points` maximin-LHS points of `function`, then one `ask(q)` on
/// `propose_points` points, warm-started from a fit on those points as a running study would be.
pub fn run_timing(
    function: SyntheticFunction,
    config: &OptimizerConfig,
    fit_points: usize,
    propose_points: usize,
    q: usize,
    seed: u64,
) -> Result<TimingReport, BenchError> {
    let space = function.space().check().map_err(|_| BenchError::Empty)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let design = MaximinLatinHypercube { swaps: 2000, ..Default::default() }.sample(
        fit_points.max(propose_points),
        space.dim(),
        &mut rng,
    );
    let mut opt = Optimizer::new(space.clone(), *config, Direction::Minimize);
    for u in design.iter().take(fit_points) {
        let v = function.eval(&space.from_unit(u))?;
        opt.tell(u.clone(), v).map_err(|source| BenchError::Tell { seed, source })?;
    }
    let t = Instant::now();
    let (_, summary) = opt.fit(seed).map_err(|source| BenchError::Ask { seed, source })?;
    let fit_seconds = t.elapsed().as_secs_f64();
    let mut opt2 = Optimizer::new(space.clone(), *config, Direction::Minimize);
    for u in design.iter().take(propose_points) {
        let v = function.eval(&space.from_unit(u))?;
        opt2.tell(u.clone(), v).map_err(|source| BenchError::Tell { seed, source })?;
    }
    // The previous iteration's fit, as in a running study (not timed).
    opt2.fit(seed + 1).map_err(|source| BenchError::Ask { seed, source })?;
    let t = Instant::now();
    let p = opt2.ask(q, &[], seed + 2).map_err(|source| BenchError::Ask { seed, source })?;
    let ask_seconds = t.elapsed().as_secs_f64();
    Ok(TimingReport {
        function: function.name().into(),
        fit_points,
        fit_seconds,
        propose_points,
        q,
        ask_seconds,
        ask_fit_seconds: p.fit.fit_seconds,
        ask_propose_seconds: p.propose_seconds,
        loo_r2: summary.loo_r2,
    })
}
