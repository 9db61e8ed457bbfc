//! `bench pruning` (issue #51): does a pruner find as good a final value as running every trial
//! to its end, at the same budget of total updates, and does the surrogate's reading of pruned
//! trials matter?
//!
//! The objective is a family of synthetic learning curves with a known final value, over six
//! hyperparameters (the unit cube of Hartmann-6): trial `x` at update `t` reports
//! `A(x) · (1 − exp(−t / τ(x))) + ε`, with the asymptote `A(x) = −hartmann6(x)` (maximised, up
//! to 3.32237), a speed `τ(x) = 5 · 8^((x3 + x6) / 2)` between 5 and 40 updates and
//! `ε ~ N(0, noise_sd²)` independent per update. Early values rank the trials informatively but
//! not perfectly: a fast mediocre trial leads a slow good one for its first updates. A trial's
//! true final value is the noiseless curve at `max_updates`; its observed final value (what
//! the study sees) is the noisy one.
//!
//! Every arm runs the same simulated study: `workers` slots, the same maximin Latin-hypercube
//! initial design, then one EGO proposal per free slot (the running trials pending, as
//! `schedule = "async"`), each trial advancing one update per tick, until the budget of total
//! updates (`budget_trials × max_updates`) is spent; trials still running then are cut (their
//! updates count). The arms: `none` (every trial to its end), ASHA with the GP reading pruned
//! trials by extrapolation, and ASHA ignoring them. The pruner and the extrapolation are the
//! study's own ([`crate::pruner`]). Per seed it reports the true final value of the trial the
//! study would pick (best observed final value among complete trials), its regret against the
//! curve at Hartmann-6's optimum, the trials run, pruned and cut, the updates spent, and whether
//! the trial with the best true final value among those run was pruned (ranking quality).

use super::{BenchError, median};
use crate::design::{MaximinLatinHypercube, SamplingMethod};
use crate::engine::{Direction, Optimizer, OptimizerConfig};
use crate::pruner::{PruneState, PrunedSurrogate, Pruner, PrunerSpec, stand_ins};
use crate::storage::{Phase, TrialRecord, TrialState};
use crate::study::derive_seed;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use std::collections::BTreeMap;

/// Hartmann-6's maximiser (of −f) on the unit cube.
const HARTMANN6_ARGMAX: [f64; 6] = [0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573];

/// Settings of `bench pruning`.
#[derive(Debug, Clone, Serialize)]
pub struct PruningBenchSettings {
    /// Seeded runs per arm (default 10).
    pub seeds: u64,
    /// First seed (default 0).
    pub seed_offset: u64,
    /// Trial slots (default 4).
    pub workers: usize,
    /// Updates of a full trial (default 100).
    pub max_updates: u64,
    /// The budget in full trials: total updates = `budget_trials × max_updates` (default 30).
    pub budget_trials: usize,
    /// Initial-design trials (default 12).
    pub initial: usize,
    /// Noise sd per update (default 0.1).
    pub noise_sd: f64,
    /// ASHA's η (default 3).
    pub eta: u64,
    /// ASHA's first rung, updates (default 10; rungs at 10, 30, 90).
    pub min_resource: u64,
}

impl Default for PruningBenchSettings {
    fn default() -> Self {
        PruningBenchSettings {
            seeds: 10,
            seed_offset: 0,
            workers: 4,
            max_updates: 100,
            budget_trials: 30,
            initial: 12,
            noise_sd: 0.1,
            eta: 3,
            min_resource: 10,
        }
    }
}

/// The synthetic learning curves.
#[derive(Debug, Clone, Copy)]
pub struct LearningCurves {
    /// Updates of a full trial.
    pub max_updates: u64,
    /// Noise sd per update.
    pub noise_sd: f64,
}

impl LearningCurves {
    /// The asymptote A(x) = −hartmann6(x) (x on the unit cube).
    pub fn asymptote(x: &[f64]) -> f64 {
        -crate::synthetic::SyntheticFunction::Hartmann6.eval(x).unwrap_or(0.0)
    }

    /// The speed τ(x), updates.
    pub fn tau(x: &[f64]) -> f64 {
        5.0 * 8f64.powf(0.5 * (x[2] + x[5]))
    }

    /// The noiseless curve at update `t`.
    pub fn mean(x: &[f64], t: u64) -> f64 {
        Self::asymptote(x) * (1.0 - (-(t as f64) / Self::tau(x)).exp())
    }

    /// The true final value (noiseless, at `max_updates`).
    pub fn true_final(&self, x: &[f64]) -> f64 {
        Self::mean(x, self.max_updates)
    }
}

/// One arm of the benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PruningArm {
    /// Every trial to its end.
    None,
    /// ASHA; the GP reads pruned trials by extrapolation.
    AshaExtrapolate,
    /// ASHA; the GP ignores pruned trials.
    AshaIgnore,
}

impl PruningArm {
    /// The arm's name in the JSON.
    pub fn name(self) -> &'static str {
        match self {
            PruningArm::None => "none",
            PruningArm::AshaExtrapolate => "asha-extrapolate",
            PruningArm::AshaIgnore => "asha-ignore",
        }
    }

    fn pruner(self, s: &PruningBenchSettings) -> Result<Pruner, BenchError> {
        let asha = |surrogate| PrunerSpec::Asha {
            eta: s.eta,
            min_resource: s.min_resource,
            max_resource: Some(s.max_updates),
            surrogate,
        };
        let spec = match self {
            PruningArm::None => PrunerSpec::None,
            PruningArm::AshaExtrapolate => asha(PrunedSurrogate::Extrapolate),
            PruningArm::AshaIgnore => asha(PrunedSurrogate::Ignore),
        };
        spec.check().map_err(|_| BenchError::Empty)
    }
}

/// One seeded run of one arm.
#[derive(Debug, Clone, Serialize)]
pub struct PruningRun {
    /// Seed.
    pub seed: u64,
    /// Trials started.
    pub trials: usize,
    /// Of which complete.
    pub complete: usize,
    /// Of which pruned.
    pub pruned: usize,
    /// Of which cut when the budget ran out.
    pub cut: usize,
    /// Updates spent (the budget, give or take the last tick's).
    pub updates: u64,
    /// EGO asks.
    pub asks: usize,
    /// Best observed final value (the trial the study would pick).
    pub best_observed: f64,
    /// That trial's true final value.
    pub best_true_final: f64,
    /// The curve's final value at Hartmann-6's optimum minus `best_true_final`.
    pub regret: f64,
    /// Whether the trial with the best true final value among those run was pruned.
    pub true_best_pruned: bool,
    /// Share of the best tenth of the trials run (by true final value, at least one) that were
    /// pruned: how often the early ranking threw away a good trial.
    pub top_tenth_pruned: f64,
}

/// One arm over all seeds.
#[derive(Debug, Clone, Serialize)]
pub struct PruningArmReport {
    /// `none`, `asha-extrapolate` or `asha-ignore`.
    pub arm: &'static str,
    /// Median over seeds of the picked trial's true final value.
    pub median_best_true_final: f64,
    /// Median regret.
    pub median_regret: f64,
    /// Median trials started.
    pub median_trials: f64,
    /// Median updates spent.
    pub median_updates: f64,
    /// Seeds in which the best trial run (true final value) was pruned.
    pub true_best_pruned: usize,
    /// Median over seeds of [`PruningRun::top_tenth_pruned`].
    pub median_top_tenth_pruned: f64,
    /// Per seed.
    pub runs: Vec<PruningRun>,
}

/// The JSON of `bench pruning`.
#[derive(Debug, Clone, Serialize)]
pub struct PruningReport {
    /// The curves, in words.
    pub objective: String,
    /// The settings.
    pub settings: PruningBenchSettings,
    /// Total updates per run.
    pub budget_updates: u64,
    /// The true final value at Hartmann-6's optimum (regret reference).
    pub reference_final: f64,
    /// ASHA's rungs, updates.
    pub rungs: Vec<u64>,
    /// `none`, `asha-extrapolate`, `asha-ignore`.
    pub arms: Vec<PruningArmReport>,
    /// Whether ASHA (extrapolating) reached a median true final value at least `none`'s.
    pub asha_at_least_none: bool,
    /// Whether extrapolating beat ignoring pruned trials in median regret.
    pub extrapolate_beats_ignore: bool,
}

struct SimTrial {
    unit: Vec<f64>,
    true_final: f64,
    step: u64,
    state: TrialState,
    last: f64,
}

fn record(number: u64, t: &SimTrial, pruned_step: Option<u64>) -> TrialRecord {
    TrialRecord {
        number,
        phase: Phase::Ego,
        state: t.state,
        unit: t.unit.clone(),
        params: t.unit.clone(),
        seed: number,
        value: matches!(t.state, TrialState::Complete | TrialState::Pruned).then_some(t.last),
        curve: Vec::new(),
        pruned_step,
        max_updates: None,
        error: None,
        attempts: 1,
        created_at: 0.0,
        started_at: None,
        finished_at: None,
        ask_batch: None,
        propose_seconds: None,
        worker: None,
    }
}

/// Runs one arm on one seed.
pub fn run_arm(
    arm: PruningArm,
    s: &PruningBenchSettings,
    config: &OptimizerConfig,
    seed: u64,
) -> Result<PruningRun, BenchError> {
    let curves = LearningCurves { max_updates: s.max_updates, noise_sd: s.noise_sd };
    let pruner = arm.pruner(s)?;
    let space = crate::synthetic::SyntheticFunction::Hartmann6.space().check().map_err(|_| BenchError::Empty)?;
    let budget = s.budget_trials as u64 * s.max_updates;
    let mut design_rng = ChaCha8Rng::seed_from_u64(derive_seed(seed, 0, 0));
    let mut queue: Vec<Vec<f64>> =
        MaximinLatinHypercube::default().sample(s.initial, 6, &mut design_rng).iter().map(|u| space.snap(u)).collect();
    queue.reverse();
    let noise = Normal::new(0.0, s.noise_sd.max(0.0)).map_err(|_| BenchError::Empty)?;
    let mut noise_rng = ChaCha8Rng::seed_from_u64(derive_seed(seed, 7, 0));
    let mut opt = Optimizer::new(space.clone(), *config, Direction::Maximize);
    let mut trials: BTreeMap<u64, SimTrial> = BTreeMap::new();
    let mut pruned_at: BTreeMap<u64, u64> = BTreeMap::new();
    let mut prune = PruneState::default();
    let (mut spent, mut asks) = (0u64, 0usize);
    let running = |trials: &BTreeMap<u64, SimTrial>| trials.values().filter(|t| t.state == TrialState::Running).count();
    while spent < budget {
        // Fill the free slots: the initial design first, then EGO proposals (running pending).
        let free = s.workers.saturating_sub(running(&trials));
        let mut starts: Vec<Vec<f64>> = Vec::new();
        while starts.len() < free
            && let Some(u) = queue.pop()
        {
            starts.push(u);
        }
        // As a study does: EGO waits until every initial trial has finished.
        let initial_open = !queue.is_empty()
            || !starts.is_empty()
            || trials.values().take(s.initial).any(|t| t.state == TrialState::Running);
        if starts.len() < free && !initial_open {
            let records: Vec<TrialRecord> =
                trials.iter().map(|(&n, t)| record(n, t, pruned_at.get(&n).copied())).collect();
            if let Some(surrogate) = pruner.surrogate() {
                let units: BTreeMap<u64, &Vec<f64>> = trials.iter().map(|(&n, t)| (n, &t.unit)).collect();
                let provisional =
                    stand_ins(surrogate, &records, &prune).into_iter().map(|(n, v)| (units[&n].clone(), v)).collect();
                opt.set_provisional(provisional).map_err(|source| BenchError::Tell { seed, source })?;
            }
            let pending: Vec<Vec<f64>> = trials
                .values()
                .filter(|t| t.state == TrialState::Running)
                .map(|t| t.unit.clone())
                .chain(starts.iter().cloned())
                .collect();
            let n = free - starts.len();
            let p = opt
                .ask(n, &pending, derive_seed(seed, 2, asks as u64 + 1))
                .map_err(|source| BenchError::Ask { seed, source })?;
            asks += 1;
            starts.extend(p.points);
        }
        for u in starts {
            let number = trials.len() as u64 + 1;
            let true_final = curves.true_final(&u);
            trials.insert(number, SimTrial { unit: u, true_final, step: 0, state: TrialState::Running, last: 0.0 });
        }
        // One tick: every running trial does one update and reports it.
        for (&n, t) in trials.iter_mut().filter(|(_, t)| t.state == TrialState::Running) {
            t.step += 1;
            spent += 1;
            t.last = LearningCurves::mean(&t.unit, t.step) + noise.sample(&mut noise_rng);
            prune.report(n, t.step, t.last);
            if t.step >= s.max_updates {
                t.state = TrialState::Complete;
                opt.tell(t.unit.clone(), t.last).map_err(|source| BenchError::Tell { seed, source })?;
            }
        }
        // Rung decisions on the trials still running.
        if pruner.is_active() {
            let records: Vec<TrialRecord> =
                trials.iter().map(|(&n, t)| record(n, t, pruned_at.get(&n).copied())).collect();
            for d in pruner.decide(&records, &prune, Direction::Maximize, 0.0) {
                prune.decided.insert((d.trial, d.rung));
                if !d.promoted
                    && let Some(t) = trials.get_mut(&d.trial)
                {
                    t.state = TrialState::Pruned;
                    t.last = d.value;
                    pruned_at.insert(d.trial, d.step);
                    opt.tell_failed(t.unit.clone()).map_err(|source| BenchError::Tell { seed, source })?;
                }
            }
        }
    }
    let reference = curves.true_final(&HARTMANN6_ARGMAX);
    let picked = trials
        .values()
        .filter(|t| t.state == TrialState::Complete)
        .max_by(|a, b| a.last.total_cmp(&b.last))
        .ok_or(BenchError::Empty)?;
    let true_best = trials.values().max_by(|a, b| a.true_final.total_cmp(&b.true_final)).ok_or(BenchError::Empty)?;
    let count = |state| trials.values().filter(|t| t.state == state).count();
    let mut by_truth: Vec<&SimTrial> = trials.values().collect();
    by_truth.sort_by(|a, b| b.true_final.total_cmp(&a.true_final));
    let tenth = by_truth.len().div_ceil(10).max(1);
    let top_pruned = by_truth[..tenth].iter().filter(|t| t.state == TrialState::Pruned).count();
    Ok(PruningRun {
        seed,
        trials: trials.len(),
        complete: count(TrialState::Complete),
        pruned: count(TrialState::Pruned),
        cut: count(TrialState::Running),
        updates: spent,
        asks,
        best_observed: picked.last,
        best_true_final: picked.true_final,
        regret: reference - picked.true_final,
        true_best_pruned: true_best.state == TrialState::Pruned,
        top_tenth_pruned: top_pruned as f64 / tenth as f64,
    })
}

/// Runs every arm on every seed, on up to `jobs` threads; `progress(arm, seed, regret)` after each run.
pub fn run_pruning_bench(
    s: &PruningBenchSettings,
    config: &OptimizerConfig,
    jobs: usize,
    progress: impl Fn(&str, u64, f64) + Sync,
) -> Result<PruningReport, BenchError> {
    if s.seeds == 0 || s.workers == 0 || s.initial < 2 || s.max_updates == 0 || s.budget_trials < s.initial {
        return Err(BenchError::Empty);
    }
    let arms = [PruningArm::None, PruningArm::AshaExtrapolate, PruningArm::AshaIgnore];
    let tasks: Vec<(usize, u64)> =
        (0..arms.len()).flat_map(|a| (s.seed_offset..s.seed_offset + s.seeds).map(move |seed| (a, seed))).collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: std::sync::Mutex<Vec<Option<Result<PruningRun, BenchError>>>> =
        std::sync::Mutex::new(tasks.iter().map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, tasks.len()) {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(&(a, seed)) = tasks.get(k) else { break };
                    let r = run_arm(arms[a], s, config, seed);
                    if let Ok(run) = &r {
                        progress(arms[a].name(), seed, run.regret);
                    }
                    if let Ok(mut all) = results.lock() {
                        all[k] = Some(r);
                    }
                }
            });
        }
    });
    let results = results.into_inner().unwrap_or_else(|p| p.into_inner());
    let mut per_arm: Vec<Vec<PruningRun>> = vec![Vec::new(); arms.len()];
    for (&(a, _), r) in tasks.iter().zip(results) {
        if let Some(r) = r {
            per_arm[a].push(r?);
        }
    }
    let reports: Vec<PruningArmReport> = arms
        .iter()
        .zip(per_arm)
        .map(|(arm, runs)| {
            let m = |f: fn(&PruningRun) -> f64| median(&runs.iter().map(f).collect::<Vec<_>>());
            PruningArmReport {
                arm: arm.name(),
                median_best_true_final: m(|r| r.best_true_final),
                median_regret: m(|r| r.regret),
                median_trials: m(|r| r.trials as f64),
                median_updates: m(|r| r.updates as f64),
                true_best_pruned: runs.iter().filter(|r| r.true_best_pruned).count(),
                median_top_tenth_pruned: m(|r| r.top_tenth_pruned),
                runs,
            }
        })
        .collect();
    let asha = arms[1].pruner(s)?;
    Ok(PruningReport {
        objective: format!(
            "learning curves A(x)(1 - exp(-t/tau(x))) + N(0, {}^2), A = -hartmann6, tau = 5 * 8^((x3 + x6)/2), maximised",
            s.noise_sd
        ),
        settings: s.clone(),
        budget_updates: s.budget_trials as u64 * s.max_updates,
        reference_final: LearningCurves { max_updates: s.max_updates, noise_sd: s.noise_sd }
            .true_final(&HARTMANN6_ARGMAX),
        rungs: (0..).map_while(|k| asha.rung_step(k)).collect(),
        asha_at_least_none: reports[1].median_best_true_final >= reports[0].median_best_true_final,
        extrapolate_beats_ignore: reports[1].median_regret < reports[2].median_regret,
        arms: reports,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::OptimizerSettings;

    #[test]
    fn the_curves_saturate_at_the_asymptote_and_rank_imperfectly_early() {
        let fast_mediocre = [0.5, 0.5, 0.0, 0.5, 0.5, 0.0];
        let slow_good = HARTMANN6_ARGMAX;
        assert!(LearningCurves::tau(&fast_mediocre) < LearningCurves::tau(&slow_good));
        let c = LearningCurves { max_updates: 100, noise_sd: 0.0 };
        assert!(c.true_final(&slow_good) > 3.0 && c.true_final(&slow_good) < 3.32237);
        assert!((LearningCurves::mean(&slow_good, 10_000) - 3.32237).abs() < 1e-4);
        assert!(LearningCurves::mean(&fast_mediocre, 1) > 0.0);
    }

    /// A small budget: every arm spends it; ASHA starts more trials than `none` and prunes some.
    #[test]
    fn every_arm_spends_the_same_budget_and_asha_runs_more_trials() {
        let s = PruningBenchSettings {
            seeds: 1,
            workers: 2,
            max_updates: 20,
            budget_trials: 8,
            initial: 4,
            min_resource: 2,
            ..PruningBenchSettings::default()
        };
        let config = OptimizerSettings::default().check().expect("valid");
        let none = run_arm(PruningArm::None, &s, &config, 3).expect("runs");
        let asha = run_arm(PruningArm::AshaExtrapolate, &s, &config, 3).expect("runs");
        assert_eq!((none.trials, none.complete, none.pruned, none.updates), (8, 8, 0, 160));
        assert!(asha.updates >= 160 && asha.updates < 160 + 2, "{asha:?}");
        assert!(asha.trials > none.trials && asha.pruned > 0, "{asha:?}");
        assert_eq!(asha.trials, asha.complete + asha.pruned + asha.cut);
    }
}
