//! The optimiser benchmark: repeated seeded EGO runs on a synthetic or command objective,
//! summarised as JSON (median best, runs below a threshold, fit and proposal times); the suite
//! (the same runs over the standard test functions, with quartiles and success counts); and
//! the timing probes for one GP fit and one q-point proposal at a given data size.
//!
//! Budgets are counted in evaluations, initial design included, as the papers and the other
//! libraries count them: 20 initial + 40 more at q = 4 is 60 evaluations in 10 batches.

pub mod pruning;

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
    /// Total evaluations per run, the initial design included; the last batch is cut short
    /// when `evaluations − init` is not a multiple of `q`.
    pub evaluations: usize,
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
    /// The budget is smaller than the initial design.
    #[error("{evaluations} evaluations leave nothing after the {init} initial points")]
    BudgetBelowInit {
        /// Total evaluations asked for.
        evaluations: usize,
        /// Initial design size.
        init: usize,
    },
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
    /// Initial design size (maximin LHS).
    pub init: usize,
    /// Asks (batches) after the initial design.
    pub batches: usize,
    /// Batch size.
    pub q: usize,
    /// Evaluations per run, the initial design included.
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
    quantile(v, 0.5)
}

/// The `p` quantile of a non-empty slice, interpolated linearly between order statistics
/// (NumPy's default, so the comparison script computes the same quartiles).
pub fn quantile(v: &[f64], p: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        return f64::NAN;
    }
    let h = p.clamp(0.0, 1.0) * (s.len() - 1) as f64;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    s[lo] + (h - lo as f64) * (s[hi] - s[lo])
}

/// The batch sizes of a run: `q` each, the last cut so the total is `evaluations − init`.
pub fn batch_sizes(init: usize, evaluations: usize, q: usize) -> Vec<usize> {
    let mut left = evaluations.saturating_sub(init);
    let mut out = Vec::new();
    while left > 0 && q > 0 {
        let n = q.min(left);
        out.push(n);
        left -= n;
    }
    out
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

fn check_settings(settings: &BenchSettings) -> Result<(), BenchError> {
    if settings.init < 2 || settings.q == 0 || settings.seeds == 0 {
        return Err(BenchError::Empty);
    }
    if settings.evaluations <= settings.init {
        return Err(BenchError::BudgetBelowInit { evaluations: settings.evaluations, init: settings.init });
    }
    Ok(())
}

/// One seeded run: maximin LHS, then batches until the budget is spent.
fn run_one(
    obj: &BenchObjective,
    space: &SearchSpace,
    config: &OptimizerConfig,
    settings: &BenchSettings,
    seed: u64,
) -> Result<BenchRun, BenchError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut opt = Optimizer::new(space.clone(), *config, Direction::Minimize);
    let design = MaximinLatinHypercube::default().sample(settings.init, space.dim(), &mut rng);
    let mut run = Incumbent { evaluations: 0, best: f64::INFINITY, best_at: 0, best_point: Vec::new() };
    for u in design {
        run.evaluate_and_tell(&mut opt, obj, space, space.snap(&u), seed)?;
    }
    let best_initial = run.best;
    let (mut fit_s, mut prop_s, mut r2) = (0.0, 0.0, f64::NAN);
    let batches = batch_sizes(settings.init, settings.evaluations, settings.q);
    for (it, &q) in batches.iter().enumerate() {
        let p = opt
            .ask(q, &[], seed.wrapping_mul(7919).wrapping_add(it as u64))
            .map_err(|source| BenchError::Ask { seed, source })?;
        fit_s += p.fit.fit_seconds;
        prop_s += p.propose_seconds;
        r2 = p.fit.loo_r2;
        for u in p.points {
            run.evaluate_and_tell(&mut opt, obj, space, u, seed)?;
        }
    }
    let Incumbent { best, best_at, best_point, .. } = run;
    let asks = batches.len().max(1) as f64;
    let best_noiseless = match obj {
        BenchObjective::Synthetic(s) => Some(s.function.eval(&space.from_unit(&best_point))?),
        BenchObjective::Command(_) => None,
    };
    Ok(BenchRun {
        seed,
        best,
        best_noiseless,
        best_initial,
        best_at,
        mean_fit_s: fit_s / asks,
        mean_propose_s: prop_s / asks,
        last_loo_r2: r2,
    })
}

/// One run's evaluations so far and its best one.
struct Incumbent {
    evaluations: u64,
    best: f64,
    /// 1-based evaluation number of `best`.
    best_at: usize,
    best_point: Vec<f64>,
}

impl Incumbent {
    /// Evaluates `u`, keeps it if it is the best so far, and tells the optimiser.
    fn evaluate_and_tell(
        &mut self,
        opt: &mut Optimizer,
        obj: &BenchObjective,
        space: &SearchSpace,
        u: Vec<f64>,
        seed: u64,
    ) -> Result<(), BenchError> {
        let v = evaluate(obj, space, &u, self.evaluations, seed)?;
        self.evaluations += 1;
        if v < self.best {
            self.best = v;
            self.best_at = self.evaluations as usize;
            self.best_point = u.clone();
        }
        opt.tell(u, v).map_err(|source| BenchError::Tell { seed, source })
    }
}

fn objective_name(obj: &BenchObjective) -> String {
    match obj {
        BenchObjective::Synthetic(s) => format!(
            "{}{}",
            s.function.name(),
            if s.noise_sd > 0.0 { format!(" + N(0, {}²)", s.noise_sd) } else { String::new() }
        ),
        BenchObjective::Command(c) => format!("command {:?} {:?}", c.program, c.args),
    }
}

fn summarise(
    obj: &BenchObjective,
    config: &OptimizerConfig,
    settings: &BenchSettings,
    runs: Vec<BenchRun>,
) -> BenchReport {
    let bests: Vec<f64> = runs.iter().map(|r| r.best).collect();
    let n = runs.len().max(1) as f64;
    BenchReport {
        objective: objective_name(obj),
        strategy: format!("{:?}", config.strategy),
        init: settings.init,
        batches: batch_sizes(settings.init, settings.evaluations, settings.q).len(),
        q: settings.q,
        evaluations: settings.evaluations,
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
    check_settings(settings)?;
    let mut runs = Vec::new();
    for seed in settings.seed_offset..settings.seed_offset + settings.seeds {
        let run = run_one(obj, space, config, settings, seed)?;
        progress(seed, run.best);
        runs.push(run);
    }
    Ok(summarise(obj, config, settings, runs))
}

/// One function of the suite: a test function, its noise, and what counts as a success.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SuiteFunction {
    /// The test function.
    pub function: SyntheticFunction,
    /// Standard deviation of the additive observation noise (0 = noiseless).
    pub noise_sd: f64,
    /// A run succeeds when the noiseless value at its best observation is below this: inside
    /// the global basin, past the deepest local minimum where the function has one.
    pub success_below: f64,
    /// What the function tests.
    pub shape: &'static str,
}

/// The standard suite: 2–6 dimensions; multimodal, valley-shaped, plateau-shaped, noisy, and
/// with optima off-centre and near the corners of the box.
pub fn standard_suite() -> Vec<SuiteFunction> {
    use SyntheticFunction as F;
    let f = |function, noise_sd, success_below, shape| SuiteFunction { function, noise_sd, success_below, shape };
    vec![
        f(F::Branin, 0.0, 0.40, "2-D, three global minima"),
        f(F::Sixhump, 0.0, -1.0, "2-D, six local minima"),
        f(F::Hartmann3, 0.0, -3.80, "3-D, multimodal"),
        f(F::Hartmann6, 0.0, -3.20, "6-D, multimodal, optimum off-centre"),
        f(F::Ackley5, 0.0, 1.0, "5-D, flat plateau around a narrow funnel"),
        f(F::Rosenbrock4, 0.0, 10.0, "4-D, long curved valley"),
        f(F::Levy6, 0.0, 1.0, "6-D, rugged"),
        f(F::Styblinski4, 0.0, -150.0, "4-D, optimum near a corner (unit 0.21)"),
        f(F::Michalewicz5, 0.0, -4.0, "5-D, plateaus and steep ridges"),
        f(F::Holdertable, 0.0, -19.0, "2-D, optima near the box's corners"),
        f(F::Rastrigin4, 1.0, 3.0, "4-D, lattice of local minima, noise sd 1"),
    ]
}

/// One function's outcome in the suite (values are noiseless at each run's best observation).
#[derive(Debug, Clone, Serialize)]
pub struct SuiteRow {
    /// Function name.
    pub function: String,
    /// Dimension.
    pub dim: usize,
    /// Observation noise sd.
    pub noise_sd: f64,
    /// Known global minimum.
    pub global_minimum: f64,
    /// Success threshold.
    pub success_below: f64,
    /// Median of the runs' best (noiseless) values.
    pub median: f64,
    /// First quartile.
    pub q1: f64,
    /// Third quartile.
    pub q3: f64,
    /// Runs below `success_below`.
    pub successes: usize,
    /// Runs.
    pub runs: usize,
    /// Each run's best noiseless value, in seed order.
    pub bests: Vec<f64>,
    /// Mean GP fit time per ask, seconds.
    pub mean_fit_s: f64,
    /// Mean proposal time per ask, seconds.
    pub mean_propose_s: f64,
}

/// The suite's JSON report.
#[derive(Debug, Clone, Serialize)]
pub struct SuiteReport {
    /// Who produced it.
    pub optimizer: String,
    /// Batch strategy.
    pub strategy: String,
    /// Initial design size.
    pub init: usize,
    /// Evaluations per run, initial design included.
    pub evaluations: usize,
    /// Batch size.
    pub q: usize,
    /// Asks after the initial design.
    pub batches: usize,
    /// Seeds `seed_offset .. seed_offset + seeds`.
    pub seeds: u64,
    /// First seed.
    pub seed_offset: u64,
    /// Wall-clock seconds for the whole suite.
    pub wall_seconds: f64,
    /// One row per function.
    pub rows: Vec<SuiteRow>,
}

/// Runs every function of `suite` for every seed, on up to `jobs` threads. `settings.threshold`
/// is ignored (each function has its own).
pub fn run_suite(
    suite: &[SuiteFunction],
    config: &OptimizerConfig,
    settings: &BenchSettings,
    jobs: usize,
    progress: impl Fn(&str, u64, f64) + Sync,
) -> Result<SuiteReport, BenchError> {
    check_settings(settings)?;
    let start = Instant::now();
    let mut spaces = Vec::with_capacity(suite.len());
    for f in suite {
        spaces.push(f.function.space().check().map_err(|_| BenchError::Empty)?);
    }
    let tasks: Vec<(usize, u64)> = (0..suite.len())
        .flat_map(|i| (settings.seed_offset..settings.seed_offset + settings.seeds).map(move |s| (i, s)))
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: std::sync::Mutex<Vec<Option<Result<BenchRun, BenchError>>>> =
        std::sync::Mutex::new(tasks.iter().map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, tasks.len().max(1)) {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(&(i, seed)) = tasks.get(k) else { break };
                    let f = &suite[i];
                    let obj =
                        BenchObjective::Synthetic(SyntheticObjective { function: f.function, noise_sd: f.noise_sd });
                    let r = run_one(&obj, &spaces[i], config, settings, seed);
                    if let Ok(run) = &r {
                        progress(f.function.name(), seed, run.best_noiseless.unwrap_or(run.best));
                    }
                    if let Ok(mut all) = results.lock() {
                        all[k] = Some(r);
                    }
                }
            });
        }
    });
    let results = results.into_inner().unwrap_or_else(|poisoned| poisoned.into_inner());
    let mut per_fn: Vec<Vec<BenchRun>> = vec![Vec::new(); suite.len()];
    for (&(i, _), r) in tasks.iter().zip(results) {
        // Every task ran (the threads only stop when the queue is empty).
        if let Some(r) = r {
            per_fn[i].push(r?);
        }
    }
    let rows = suite
        .iter()
        .zip(per_fn)
        .map(|(f, runs)| {
            let bests: Vec<f64> = runs.iter().map(|r| r.best_noiseless.unwrap_or(r.best)).collect();
            let n = runs.len().max(1) as f64;
            SuiteRow {
                function: f.function.name().into(),
                dim: f.function.dim(),
                noise_sd: f.noise_sd,
                global_minimum: f.function.minimum(),
                success_below: f.success_below,
                median: median(&bests),
                q1: quantile(&bests, 0.25),
                q3: quantile(&bests, 0.75),
                successes: bests.iter().filter(|&&b| b < f.success_below).count(),
                runs: runs.len(),
                mean_fit_s: runs.iter().map(|r| r.mean_fit_s).sum::<f64>() / n,
                mean_propose_s: runs.iter().map(|r| r.mean_propose_s).sum::<f64>() / n,
                bests,
            }
        })
        .collect();
    Ok(SuiteReport {
        optimizer: "egodrive".into(),
        strategy: format!("{:?}", config.strategy),
        init: settings.init,
        evaluations: settings.evaluations,
        q: settings.q,
        batches: batch_sizes(settings.init, settings.evaluations, settings.q).len(),
        seeds: settings.seeds,
        seed_offset: settings.seed_offset,
        wall_seconds: start.elapsed().as_secs_f64(),
        rows,
    })
}

/// A value to three significant figures or more (enough to tell methods apart on every
/// function of the suite).
fn fmt_value(v: f64) -> String {
    if v == 0.0 || (v.abs() >= 1e-3 && v.abs() < 1e5) {
        let digits = (4 - v.abs().log10().floor().max(-3.0) as i32).clamp(0, 6) as usize;
        format!("{v:.digits$}")
    } else {
        format!("{v:.3e}")
    }
}

impl SuiteReport {
    /// The Markdown table: one row per function, median [q1, q3] and successes.
    pub fn markdown(&self) -> String {
        let mut out = format!(
            "egodrive, {} evaluations ({} initial + {} batches, q = {}), seeds {}..{}: median [q1, q3] of the best (noiseless) value, successes\n\n",
            self.evaluations,
            self.init,
            self.batches,
            self.q,
            self.seed_offset,
            self.seed_offset + self.seeds
        );
        out.push_str(
            "| function | d | minimum | success below | median [q1, q3] | successes | fit / propose per ask |\n",
        );
        out.push_str("|---|---|---|---|---|---|---|\n");
        for r in &self.rows {
            let noise = if r.noise_sd > 0.0 { format!(" (noise sd {})", r.noise_sd) } else { String::new() };
            out.push_str(&format!(
                "| {}{} | {} | {} | {} | {} [{}, {}] | {}/{} | {:.3} s / {:.3} s |\n",
                r.function,
                noise,
                r.dim,
                fmt_value(r.global_minimum),
                fmt_value(r.success_below),
                fmt_value(r.median),
                fmt_value(r.q1),
                fmt_value(r.q3),
                r.successes,
                r.runs,
                r.mean_fit_s,
                r.mean_propose_s
            ));
        }
        out
    }
}

/// What the comparison script needs to evaluate the suite's functions exactly as the engine
/// does: domain, noise, threshold, and reference values at fixed points to check itself with.
#[derive(Debug, Clone, Serialize)]
pub struct SuiteDefinition {
    /// Function name.
    pub function: String,
    /// Lower bounds.
    pub low: Vec<f64>,
    /// Upper bounds.
    pub high: Vec<f64>,
    /// Known global minimum.
    pub global_minimum: f64,
    /// Noise sd.
    pub noise_sd: f64,
    /// Success threshold.
    pub success_below: f64,
    /// What it tests.
    pub shape: &'static str,
    /// Unit-cube points and the noiseless values there.
    pub checks: Vec<(Vec<f64>, f64)>,
}

/// The suite's definition (for `bench suite --list`).
pub fn suite_definition(suite: &[SuiteFunction]) -> Result<Vec<SuiteDefinition>, BenchError> {
    let mut out = Vec::new();
    for f in suite {
        let spec = f.function.space();
        let space = spec.check().map_err(|_| BenchError::Empty)?;
        let d = f.function.dim();
        let mut checks = Vec::new();
        for k in 0..4 {
            let u: Vec<f64> = (0..d).map(|j| ((k * 7 + j * 3) % 10) as f64 / 9.0).collect();
            let v = f.function.eval(&space.from_unit(&u))?;
            checks.push((u, v));
        }
        out.push(SuiteDefinition {
            function: f.function.name().into(),
            low: spec.parameters.iter().map(|p| p.low).collect(),
            high: spec.parameters.iter().map(|p| p.high).collect(),
            global_minimum: f.function.minimum(),
            noise_sd: f.noise_sd,
            success_below: f.success_below,
            shape: f.shape,
            checks,
        });
    }
    Ok(out)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budgets_are_counted_in_evaluations() {
        assert_eq!(batch_sizes(20, 60, 4), vec![4; 10]);
        assert_eq!(batch_sizes(20, 63, 4), vec![4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 3]);
        assert!(batch_sizes(20, 20, 4).is_empty());
        let s = |evaluations| BenchSettings { init: 5, evaluations, q: 2, seeds: 1, seed_offset: 0, threshold: 0.0 };
        assert!(matches!(check_settings(&s(5)), Err(BenchError::BudgetBelowInit { evaluations: 5, init: 5 })));
        let space = SyntheticFunction::Branin.space().check().expect("valid");
        let obj = BenchObjective::Synthetic(SyntheticObjective { function: SyntheticFunction::Branin, noise_sd: 0.0 });
        let cfg = crate::engine::OptimizerSettings::default().check().expect("valid");
        let r = run_benchmark(&obj, &space, &cfg, &s(10), |_, _| {}).expect("runs");
        assert_eq!((r.evaluations, r.batches, r.init, r.q), (10, 3, 5, 2));
        assert!(r.per_run[0].best_at <= 10);
    }

    #[test]
    fn quartiles_interpolate_as_numpy_does() {
        let v = [4.0, 1.0, 3.0, 2.0];
        assert_eq!((quantile(&v, 0.25), median(&v), quantile(&v, 0.75)), (1.75, 2.5, 3.25));
        assert_eq!(median(&[7.0]), 7.0);
    }

    #[test]
    fn the_suite_has_ten_functions_or_more_of_two_to_ten_dimensions_with_checks() {
        let suite = standard_suite();
        assert!(suite.len() >= 10);
        assert!(suite.iter().all(|f| (2..=10).contains(&f.function.dim())));
        assert!(suite.iter().any(|f| f.noise_sd > 0.0), "a noisy function");
        for (f, def) in suite.iter().zip(suite_definition(&suite).expect("defined")) {
            assert!(f.success_below > f.function.minimum(), "{:?}: threshold below the minimum", f.function);
            assert_eq!(def.low.len(), f.function.dim());
            assert_eq!(def.checks.len(), 4);
        }
    }

    #[test]
    fn a_small_suite_reports_every_seed_in_order() {
        let suite: Vec<SuiteFunction> = standard_suite().into_iter().take(2).collect();
        let cfg = crate::engine::OptimizerSettings::default().check().expect("valid");
        let s = BenchSettings { init: 6, evaluations: 10, q: 2, seeds: 3, seed_offset: 4, threshold: 0.0 };
        let one = run_suite(&suite, &cfg, &s, 1, |_, _, _| {}).expect("runs");
        let two = run_suite(&suite, &cfg, &s, 2, |_, _, _| {}).expect("runs");
        assert_eq!(one.rows.len(), 2);
        for (a, b) in one.rows.iter().zip(&two.rows) {
            assert_eq!(a.bests, b.bests, "threads change nothing");
            assert_eq!(a.runs, 3);
        }
        assert!(one.markdown().contains("| branin | 2 |"));
    }
}
