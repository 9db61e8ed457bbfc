//! The study: its file (TOML, the raw stage), the checked plan, presets, and the runner that
//! drives the ask/tell engine with trials in child processes on `workers` slots.
//!
//! Life of a study (see DESIGN §7): the maximin Latin-hypercube initial design is created and
//! stored as queued trials when the study file is first opened; the runner starts queued trials
//! on up to `initial_workers` slots; once every initial trial has finished, EGO proposes new
//! trials — in `batch` mode `q` at a time when all slots are free (the paper's qEI rounds), in
//! `async` mode one per free slot with the running trials as pending points — until the budget
//! is spent. A failed or NaN trial is recorded and the study goes on. Killing the runner loses
//! only the trials that were running: `run` requeues them and never repeats a finished one.
//!
//! Reproducibility: results are told to the optimiser in trial-number order — a finished trial
//! waits until every lower-numbered trial has finished — which is also the order a resumed study
//! replays them in. In `batch` mode every ask happens with all slots free, so on exactly the
//! trials before it: a study's trials (points and values, given a deterministic objective) are
//! the same for a given seed whatever `workers` is and whether or not it was killed and resumed,
//! as long as `q` is fixed (it defaults to `workers`, so set it to compare runs with different
//! `workers`). In `async` mode only the initial design and the trial seeds are reproducible: a
//! free slot asks at once, and which trials have finished by then (and which are pending) depends
//! on the order the children happen to finish in.

use crate::clock::unix_now as now;
use crate::design::{MaximinLatinHypercube, SamplingMethod};
use crate::engine::{
    AskError, Direction, FitSummary, Optimizer, OptimizerConfig, OptimizerSettings, OptimizerSettingsError, Proposal,
    TellError,
};
use crate::objective::{
    CommandObjective, Objective, ObjectiveError, ObjectiveSpec, RunError, RunningTrial, TrialInput,
};
use crate::space::{ParameterKind, SearchSpace, SearchSpaceSpec, SpaceError};
use crate::storage::{
    FitRecord, NewTrial, Phase, StoreError, StudyHeader, StudyStore, TrialOutcome, TrialRecord, TrialState,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// How EGO trials are scheduled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Schedule {
    /// Rounds of `q` proposals, started together when every slot is free (the paper).
    Batch,
    /// One proposal per free slot, with the running trials as pending points.
    Async,
}

/// The budget: total trials and the initial-design share.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BudgetSpec {
    /// Total trials (initial + EGO).
    pub total: usize,
    /// Initial-design trials; default `initial_fraction · total`.
    #[serde(default)]
    pub initial: Option<usize>,
    /// Share of the budget for the initial design when `initial` is not given (default 0.5, the paper's).
    #[serde(default)]
    pub initial_fraction: Option<f64>,
}

/// A study file (unchecked).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudySpec {
    /// Name.
    pub name: String,
    /// `minimize` or `maximize` (RL returns are maximised).
    pub direction: Direction,
    /// The study seed: design, proposals and trial seeds derive from it.
    pub seed: u64,
    /// Parallel slots in the EGO phase.
    pub workers: usize,
    /// Parallel slots in the initial phase (default `workers`; the paper: 8, then 4).
    #[serde(default)]
    pub initial_workers: Option<usize>,
    /// Batch size q of an EGO round (default `workers`).
    #[serde(default)]
    pub q: Option<usize>,
    /// `batch` (default) or `async`.
    #[serde(default = "default_schedule")]
    pub schedule: Schedule,
    /// Budget.
    pub budget: BudgetSpec,
    /// The objective.
    pub objective: ObjectiveSpec,
    /// Optimiser settings (defaults if omitted).
    #[serde(default)]
    pub optimizer: OptimizerSettings,
    /// Search space; default: the synthetic function's domain, the paper's six for the PPO trainer.
    #[serde(default)]
    pub space: Option<SearchSpaceSpec>,
}

fn default_schedule() -> Schedule {
    Schedule::Batch
}

/// Why a study file was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StudySpecError {
    /// The TOML does not parse or has unknown keys.
    #[error("study file: {message}")]
    Toml {
        /// The parser's message (with line and column).
        message: String,
    },
    /// The search space is invalid.
    #[error("invalid search space")]
    Space(#[from] SpaceError),
    /// The objective is invalid.
    #[error("invalid objective")]
    Objective(#[from] ObjectiveError),
    /// The optimiser settings are invalid.
    #[error("invalid optimizer settings")]
    Optimizer(#[from] OptimizerSettingsError),
    /// A command objective needs an explicit space.
    #[error("a command objective needs a [space] with [[space.parameter]] tables")]
    MissingSpace,
    /// workers, q or the budget is zero.
    #[error("{which} must be at least {min}, got {got}")]
    TooSmall {
        /// Field.
        which: &'static str,
        /// Minimum.
        min: usize,
        /// Value.
        got: usize,
    },
    /// The initial design does not fit the budget.
    #[error("budget.initial ({initial}) must be between 2 and budget.total ({total})")]
    BadInitial {
        /// Initial.
        initial: usize,
        /// Total.
        total: usize,
    },
    /// The fraction is outside (0, 1].
    #[error("budget.initial_fraction must be in (0, 1], got {value}")]
    BadFraction {
        /// Value.
        value: f64,
    },
}

/// A checked study.
#[derive(Debug, Clone)]
pub struct StudyPlan {
    /// Name.
    pub name: String,
    /// Direction.
    pub direction: Direction,
    /// Seed.
    pub seed: u64,
    /// EGO slots.
    pub workers: usize,
    /// Initial slots.
    pub initial_workers: usize,
    /// EGO batch size.
    pub q: usize,
    /// Scheduling.
    pub schedule: Schedule,
    /// Total trials.
    pub total: usize,
    /// Initial-design trials.
    pub initial: usize,
    /// Objective.
    pub objective: Objective,
    /// Optimiser.
    pub optimizer: OptimizerConfig,
    /// Space.
    pub space: SearchSpace,
    /// The checked study spec re-serialised as TOML (defaults filled in), stored with the study.
    pub source: String,
}

impl StudySpec {
    /// Parses a study file.
    pub fn from_toml(text: &str) -> Result<Self, StudySpecError> {
        toml::from_str(text).map_err(|e| StudySpecError::Toml { message: e.to_string() })
    }

    /// Validates everything and resolves the defaults.
    pub fn check(&self) -> Result<StudyPlan, StudySpecError> {
        let objective = self.objective.check()?;
        let space = match (&self.space, &self.objective) {
            (Some(s), _) => s.check()?,
            (None, ObjectiveSpec::Synthetic { function, .. }) => function.space().check()?,
            (None, ObjectiveSpec::PpoTrainer { .. }) => SearchSpaceSpec::paper().check()?,
            (None, ObjectiveSpec::Command { .. }) => return Err(StudySpecError::MissingSpace),
        };
        let optimizer = self.optimizer.check()?;
        let initial_workers = self.initial_workers.unwrap_or(self.workers);
        let q = self.q.unwrap_or(self.workers);
        for (which, got) in [
            ("workers", self.workers),
            ("initial_workers", initial_workers),
            ("q", q),
            ("budget.total", self.budget.total),
        ] {
            if got < 1 {
                return Err(StudySpecError::TooSmall { which, min: 1, got });
            }
        }
        let fraction = self.budget.initial_fraction.unwrap_or(0.5);
        if !(fraction > 0.0 && fraction <= 1.0) {
            return Err(StudySpecError::BadFraction { value: fraction });
        }
        let initial = self.budget.initial.unwrap_or(((self.budget.total as f64) * fraction).round() as usize);
        if initial < 2 || initial > self.budget.total {
            return Err(StudySpecError::BadInitial { initial, total: self.budget.total });
        }
        Ok(StudyPlan {
            name: self.name.clone(),
            direction: self.direction,
            seed: self.seed,
            workers: self.workers,
            initial_workers,
            q,
            schedule: self.schedule,
            total: self.budget.total,
            initial,
            objective,
            optimizer,
            space,
            source: toml::to_string(self).map_err(|e| StudySpecError::Toml { message: e.to_string() })?,
        })
    }
}

/// Why a study run stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// Storage failed.
    #[error("study storage failed")]
    Store(#[from] StoreError),
    /// The file holds a different study.
    #[error("{path} holds study {found:?} with another {what}; use a new file or the same study file")]
    Mismatch {
        /// File.
        path: PathBuf,
        /// Stored name.
        found: String,
        /// What differs (space, seed, direction, objective).
        what: &'static str,
    },
    /// The trial program could not be started at all (missing, not executable): every trial
    /// would fail the same way, so the study stops at the first.
    #[error("trial {number} could not start")]
    Start {
        /// Trial.
        number: u64,
        /// Cause.
        source: RunError,
    },
    /// The engine could not propose (e.g. every initial trial failed).
    #[error("proposing EGO trials failed")]
    Ask(#[from] AskError),
    /// A stored point was refused by the engine.
    #[error("replaying trial {number}")]
    Replay {
        /// Trial.
        number: u64,
        /// Cause.
        source: TellError,
    },
}

/// A snapshot for the progress display.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyProgress {
    /// Trials finished (complete or failed).
    pub finished: usize,
    /// Of which failed.
    pub failed: usize,
    /// Running now.
    pub running: usize,
    /// Budget.
    pub total: usize,
    /// Best value so far (study direction).
    pub best: Option<f64>,
    /// Current phase.
    pub phase: Phase,
}

/// The EGO trials of ask `batch` from `proposal` (trial seeds continue after the `created`
/// trials so far) and the fit record stored with them; the single-machine runner and the
/// multi-machine coordinator both make them here, so both number and seed them alike.
pub fn ego_trials(
    plan: &StudyPlan,
    proposal: &Proposal,
    created: usize,
    batch: u64,
    finished_trials: usize,
    created_at: f64,
) -> (Vec<NewTrial>, FitRecord) {
    let new = proposal
        .points
        .iter()
        .enumerate()
        .map(|(k, u)| NewTrial {
            phase: Phase::Ego,
            unit: u.clone(),
            params: plan.space.from_unit(u),
            seed: derive_seed(plan.seed, STREAM_TRIAL, (created + k) as u64 + 1),
            ask_batch: Some(batch),
            propose_seconds: Some(proposal.fit.fit_seconds + proposal.propose_seconds),
            created_at,
        })
        .collect();
    let fit = FitRecord { ask_batch: batch, finished_trials, fit: proposal.fit.clone(), created_at };
    (new, fit)
}

/// SplitMix64: independent seeds from the study seed and a counter.
pub fn derive_seed(seed: u64, stream: u64, index: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0xd1b5_4a32_d192_ed03) ^ index.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The [`derive_seed`] stream of trial seeds (index: the trial number).
pub const STREAM_TRIAL: u64 = 1;
/// The [`derive_seed`] stream of ask seeds (index: the ask batch).
pub const STREAM_ASK: u64 = 2;

/// The trial's input for its child: parameter values by name (integers as JSON integers).
pub fn trial_input(space: &SearchSpace, t: &TrialRecord) -> TrialInput {
    let params = space
        .parameters()
        .iter()
        .zip(&t.params)
        .map(|(p, &v)| {
            let json = match p.kind {
                ParameterKind::Int => serde_json::json!(v as i64),
                ParameterKind::Float => serde_json::json!(v),
            };
            (p.name.clone(), json)
        })
        .collect();
    TrialInput { trial: t.number, seed: t.seed, params }
}

/// Opens or creates the study in `store`. A new study gets its initial design; an existing one
/// must hold the same space, seed, direction and objective, and its running trials are requeued.
pub fn prepare<S: StudyStore>(store: &mut S, plan: &StudyPlan, path: &Path) -> Result<(), StudyError> {
    if create_or_check(store, plan, path)? {
        let n = store.requeue_running()?;
        if n > 0 {
            log::info!("resuming {}: {n} interrupted trial(s) requeued", plan.name);
        }
    }
    Ok(())
}

/// Creates the study with its initial design, or checks that the stored one has the same space,
/// seed, direction and `[objective]` table; `true` when it existed. Unlike [`prepare`] it leaves running trials
/// alone (other workers may hold them). `path` names the store in errors.
pub fn create_or_check<S: StudyStore + ?Sized>(
    store: &mut S,
    plan: &StudyPlan,
    path: &Path,
) -> Result<bool, StudyError> {
    match store.header()? {
        Some(h) => {
            let what = if h.space != plan.space {
                Some("search space")
            } else if h.seed != plan.seed {
                Some("seed")
            } else if h.direction != plan.direction {
                Some("direction")
            } else if stored_objective(&h.config_toml).is_some_and(|o| Some(o) != stored_objective(&plan.source)) {
                // Another program or config under the same name would mix two objectives'
                // values in one GP.
                Some("objective")
            } else {
                None
            };
            if let Some(what) = what {
                return Err(StudyError::Mismatch { path: path.to_path_buf(), found: h.name, what });
            }
            Ok(true)
        }
        None => {
            let created_at = now();
            let trials = initial_design(plan, created_at);
            let header = StudyHeader {
                name: plan.name.clone(),
                config_toml: plan.source.clone(),
                space: plan.space.clone(),
                seed: plan.seed,
                direction: plan.direction,
                created_at,
            };
            store.create(&header, &trials)?;
            Ok(false)
        }
    }
}

/// The `[objective]` table of a stored study file, as TOML (`None` if the text does not parse).
fn stored_objective(config_toml: &str) -> Option<toml::Value> {
    config_toml.parse::<toml::Table>().ok()?.get("objective").cloned()
}

/// The study's initial design: the maximin Latin hypercube of its seed, snapped, with each
/// trial's seed. The same on every backend and machine.
pub fn initial_design(plan: &StudyPlan, created_at: f64) -> Vec<NewTrial> {
    let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(plan.seed, 0, 0));
    let design = MaximinLatinHypercube::default().sample(plan.initial, plan.space.dim(), &mut rng);
    design
        .iter()
        .enumerate()
        .map(|(i, u)| {
            let unit = plan.space.snap(u);
            NewTrial {
                phase: Phase::Initial,
                params: plan.space.from_unit(&unit),
                unit,
                seed: derive_seed(plan.seed, STREAM_TRIAL, i as u64 + 1),
                ask_batch: None,
                propose_seconds: None,
                created_at,
            }
        })
        .collect()
}

/// Runs the study to the end of its budget. `exe` is the `egodrive-hpo` executable (synthetic
/// trials re-invoke it); `progress` is called whenever something changes.
pub fn run<S: StudyStore>(
    store: &mut S,
    plan: &StudyPlan,
    path: &Path,
    exe: &Path,
    mut progress: impl FnMut(&StudyProgress),
) -> Result<StudyProgress, StudyError> {
    prepare(store, plan, path)?;
    let child: CommandObjective = plan.objective.child_command(exe);
    let mut optimizer = Optimizer::new(plan.space.clone(), plan.optimizer, plan.direction);
    let mut trials: BTreeMap<u64, TrialRecord> = store.trials()?.into_iter().map(|t| (t.number, t)).collect();
    // The replay and the live run tell through the same gate, so a resumed study holds the
    // same observations in the same order as an uninterrupted one.
    let mut next_tell = 1;
    tell_in_order(&mut optimizer, &trials, &mut next_tell)?;
    let mut next_batch = store.fits()?.last().map(|f| f.ask_batch + 1).unwrap_or(1);
    let mut running: BTreeMap<u64, RunningTrial> = BTreeMap::new();
    let snapshot = |trials: &BTreeMap<u64, TrialRecord>, running: usize, optimizer: &Optimizer| {
        let finished = trials.values().filter(|t| t.state.is_finished()).count();
        let failed = trials.values().filter(|t| t.state == TrialState::Failed).count();
        let initial_open = trials.values().any(|t| t.phase == Phase::Initial && !t.state.is_finished());
        StudyProgress {
            finished,
            failed,
            running,
            total: plan.total,
            best: optimizer.best(),
            phase: if initial_open { Phase::Initial } else { Phase::Ego },
        }
    };
    progress(&snapshot(&trials, 0, &optimizer));
    loop {
        let mut changed = false;
        // 1. Collect finished children.
        let done: Vec<(u64, Result<_, _>)> =
            running.iter_mut().filter_map(|(&n, r)| r.poll().map(|res| (n, res))).collect();
        for (number, result) in done {
            running.remove(&number);
            let outcome = match result {
                Ok(out) => TrialOutcome::Complete { value: out.value, curve: out.curve, max_updates: out.max_updates },
                Err(e) => TrialOutcome::Failed { error: e.to_string() },
            };
            let at = now();
            store.finish_trial(number, &outcome, at)?;
            if let Some(t) = trials.get_mut(&number) {
                match &outcome {
                    TrialOutcome::Complete { value, curve, max_updates } => {
                        t.state = TrialState::Complete;
                        t.value = Some(*value);
                        t.curve = curve.clone();
                        t.max_updates = *max_updates;
                    }
                    TrialOutcome::Failed { error } => {
                        log::warn!("trial {number} failed: {error}");
                        t.state = TrialState::Failed;
                        t.error = Some(error.clone());
                    }
                }
                t.finished_at = Some(at);
            }
            changed = true;
        }
        tell_in_order(&mut optimizer, &trials, &mut next_tell)?;
        let initial_open = trials.values().any(|t| t.phase == Phase::Initial && !t.state.is_finished());
        let slots = if initial_open { plan.initial_workers } else { plan.workers };
        let free = slots.saturating_sub(running.len());
        // 2. Propose EGO trials when the queue is empty.
        let queued = trials.values().filter(|t| t.state == TrialState::Queued).count();
        let created = trials.len();
        if !initial_open && queued == 0 && free > 0 && created < plan.total {
            let n = match plan.schedule {
                Schedule::Batch if running.is_empty() => Some(plan.q.min(plan.total - created)),
                Schedule::Batch => None,
                Schedule::Async => Some(free.min(plan.total - created)),
            };
            if let Some(n) = n {
                let pending: Vec<Vec<f64>> =
                    running.keys().filter_map(|k| trials.get(k)).map(|t| t.unit.clone()).collect();
                let proposal = optimizer.ask(n, &pending, derive_seed(plan.seed, STREAM_ASK, next_batch))?;
                let finished = trials.values().filter(|t| t.state.is_finished()).count();
                let (new, fit) = ego_trials(plan, &proposal, created, next_batch, finished, now());
                log_fit(&fit.fit, next_batch);
                let numbers = store.add_trials(&new, Some(&fit))?;
                for (number, t) in numbers.into_iter().zip(new) {
                    trials.insert(
                        number,
                        TrialRecord {
                            number,
                            phase: t.phase,
                            state: TrialState::Queued,
                            unit: t.unit,
                            params: t.params,
                            seed: t.seed,
                            value: None,
                            curve: Vec::new(),
                            max_updates: None,
                            error: None,
                            attempts: 0,
                            created_at: t.created_at,
                            started_at: None,
                            finished_at: None,
                            ask_batch: t.ask_batch,
                            propose_seconds: t.propose_seconds,
                            worker: None,
                        },
                    );
                }
                next_batch += 1;
                changed = true;
            }
        }
        // 3. Start queued trials on free slots, in number order.
        let to_start: Vec<u64> =
            trials.values().filter(|t| t.state == TrialState::Queued).map(|t| t.number).take(free).collect();
        for number in to_start {
            let at = now();
            store.start_trial(number, at)?;
            let Some(t) = trials.get_mut(&number) else { continue };
            t.state = TrialState::Running;
            t.attempts += 1;
            t.started_at = Some(at);
            match child.start(&trial_input(&plan.space, t)) {
                Ok(r) => {
                    running.insert(number, r);
                }
                // The trial stays running in the store; the next run requeues it.
                Err(source @ RunError::Spawn { .. }) => return Err(StudyError::Start { number, source }),
                Err(e) => {
                    let outcome = TrialOutcome::Failed { error: e.to_string() };
                    store.finish_trial(number, &outcome, now())?;
                    log::warn!("trial {number} could not start: {e}");
                    t.state = TrialState::Failed;
                    t.error = Some(e.to_string());
                }
            }
            changed = true;
        }
        tell_in_order(&mut optimizer, &trials, &mut next_tell)?;
        let snap = snapshot(&trials, running.len(), &optimizer);
        if changed {
            progress(&snap);
        }
        if running.is_empty() && trials.len() >= plan.total && trials.values().all(|t| t.state.is_finished()) {
            // The closing fit on every result (LOO R² after EGO, for the report), once.
            let have_final = store.fits()?.last().is_some_and(|f| f.finished_trials >= trials.len());
            if !have_final && optimizer.observations() >= 2 {
                match optimizer.fit(derive_seed(plan.seed, STREAM_ASK, next_batch)) {
                    Ok((_, fit)) => {
                        let record =
                            FitRecord { ask_batch: next_batch, finished_trials: trials.len(), fit, created_at: now() };
                        log_fit(&record.fit, next_batch);
                        store.add_trials(&[], Some(&record))?;
                    }
                    Err(e) => log::warn!("closing GP fit failed: {e}"),
                }
            }
            return Ok(snap);
        }
        if !changed {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// Tells the optimiser the finished trials from `next` on, in trial-number order, stopping at
/// the first trial still queued or running. Finished results wait for every lower-numbered
/// trial, so the GP's data (and its order, which the fit's floating-point sums see) depends on
/// the trial numbers alone, not on which child happened to finish first.
fn tell_in_order(
    optimizer: &mut Optimizer,
    trials: &BTreeMap<u64, TrialRecord>,
    next: &mut u64,
) -> Result<(), StudyError> {
    for t in trials.range(*next..).map(|(_, t)| t) {
        if t.number != *next || !t.state.is_finished() {
            break;
        }
        match (t.state, t.value) {
            (TrialState::Complete, Some(v)) => optimizer.tell(t.unit.clone(), v),
            _ => optimizer.tell_failed(t.unit.clone()),
        }
        .map_err(|source| StudyError::Replay { number: t.number, source })?;
        *next += 1;
    }
    Ok(())
}

fn log_fit(fit: &FitSummary, batch: u64) {
    log::info!(
        "ask {batch}: GP on {} points, LOO R² {:.3}, nugget {:.2e}, fit {:.2} s",
        fit.points,
        fit.loo_r2,
        fit.hyperparameters.nugget,
        fit.fit_seconds
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = r#"
name = "t"
direction = "minimize"
seed = 3
workers = 2
[budget]
total = 10
[objective]
kind = "synthetic"
function = "branin"
"#;

    #[test]
    fn a_minimal_file_resolves_its_defaults() {
        let plan = StudySpec::from_toml(FILE).expect("parses").check().expect("valid");
        assert_eq!((plan.initial, plan.q, plan.initial_workers, plan.space.dim()), (5, 2, 2, 2));
    }

    #[test]
    fn bad_files_get_clear_errors() {
        let unknown = format!("{FILE}\nbogus = 1\n");
        assert!(matches!(StudySpec::from_toml(&unknown), Err(StudySpecError::Toml { .. })));
        let mut spec = StudySpec::from_toml(FILE).expect("parses");
        spec.budget.initial = Some(11);
        assert!(matches!(spec.check(), Err(StudySpecError::BadInitial { initial: 11, total: 10 })));
        spec.budget.initial = None;
        spec.workers = 0;
        assert!(matches!(spec.check(), Err(StudySpecError::TooSmall { which: "workers", .. })));
        let cmd = FILE.replace("kind = \"synthetic\"\nfunction = \"branin\"", "kind = \"command\"\nprogram = \"x\"");
        assert!(matches!(StudySpec::from_toml(&cmd).expect("parses").check(), Err(StudySpecError::MissingSpace)));
    }

    #[test]
    fn a_study_file_is_created_once_and_refuses_another_study() {
        use crate::storage::SqliteStore;
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("s.sqlite");
        let plan = StudySpec::from_toml(FILE).expect("parses").check().expect("valid");
        let mut store = SqliteStore::open(&path).expect("opens");
        prepare(&mut store, &plan, &path).expect("creates");
        let first = store.trials().expect("reads");
        assert_eq!(first.len(), plan.initial);
        assert!(first.iter().all(|t| t.phase == Phase::Initial && t.state == TrialState::Queued));
        // Opening again with the same study changes nothing.
        prepare(&mut store, &plan, &path).expect("reopens");
        assert_eq!(store.trials().expect("reads"), first);
        let mut other = StudySpec::from_toml(FILE).expect("parses");
        other.seed = 4;
        let other = other.check().expect("valid");
        assert!(matches!(prepare(&mut store, &other, &path), Err(StudyError::Mismatch { what: "seed", .. })));
        // The design is the maximin LHS of the study seed: stratified per dimension.
        for j in 0..2 {
            let mut bins: Vec<usize> = first.iter().map(|t| (t.unit[j] * plan.initial as f64) as usize).collect();
            bins.sort_unstable();
            assert_eq!(bins, (0..plan.initial).collect::<Vec<_>>());
        }
    }

    /// Dotted paths of the leaf keys of `v` (array-of-table entries share their array's path;
    /// `objective.env` holds user names, so it is a leaf).
    fn leaf_keys(prefix: &str, v: &toml::Value, out: &mut std::collections::BTreeSet<String>) {
        match v {
            toml::Value::Table(t) if prefix != "objective.env" => {
                for (k, v) in t {
                    let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                    leaf_keys(&path, v, out);
                }
            }
            toml::Value::Array(a) if a.iter().all(|x| x.is_table()) && !a.is_empty() => {
                for x in a {
                    leaf_keys(prefix, x, out);
                }
            }
            _ => {
                out.insert(prefix.to_string());
            }
        }
    }

    #[test]
    fn the_study_file_reference_lists_every_key() {
        use crate::proposal::{BatchStrategy, Lie};
        let mut spec = StudySpec::from_toml(FILE).expect("parses");
        spec.initial_workers = Some(1);
        spec.q = Some(1);
        spec.budget.initial = Some(4);
        spec.budget.initial_fraction = Some(0.5);
        spec.space = Some(SearchSpaceSpec::paper());
        let objectives = [
            ObjectiveSpec::Synthetic {
                function: crate::synthetic::SyntheticFunction::Branin,
                noise_sd: 0.0,
                delay_ms: 0,
            },
            ObjectiveSpec::Command {
                program: "p".into(),
                args: vec!["a".into()],
                env: [("K".to_string(), "v".to_string())].into(),
                timeout_s: Some(1.0),
            },
            ObjectiveSpec::PpoTrainer { preset: Some("p".into()), config: Some("c".into()), timeout_s: Some(1.0) },
        ];
        let strategies = [
            BatchStrategy::KrigingBeliever,
            BatchStrategy::ConstantLiar { lie: Lie::Min },
            BatchStrategy::MonteCarloQei { samples: 8 },
        ];
        let mut schema = std::collections::BTreeSet::new();
        for (objective, strategy) in objectives.into_iter().zip(strategies) {
            spec.objective = objective;
            spec.optimizer.strategy = strategy;
            let value = toml::Value::try_from(&spec).expect("serialises");
            leaf_keys("", &value, &mut schema);
        }
        let doc = include_str!("../../../docs/study-file.md");
        let documented: std::collections::BTreeSet<String> = doc
            .lines()
            .filter_map(|l| l.strip_prefix("| `"))
            .filter_map(|l| l.split('`').next())
            .map(str::to_string)
            .collect();
        assert_eq!(documented, schema, "docs/study-file.md and the study file's keys differ");
    }

    /// One misspelt key in each table a user writes: the error names it. (Not covered: a key next
    /// to `kind = "kriging-believer"`, a unit variant, which serde's internally tagged enums
    /// accept with extra keys.)
    #[test]
    fn every_table_rejects_an_unknown_key_by_name() {
        let base = r#"
name = "t"
direction = "minimize"
seed = 3
workers = 2
[budget]
total = 10
[objective]
OBJECTIVE
[optimizer]
[optimizer.strategy]
kind = "STRATEGY"
[optimizer.gp]
[optimizer.maximizer]
[space]
[[space.parameter]]
name = "x"
type = "float"
low = 0.0
high = 1.0
"#;
        let command = "kind = \"command\"\nprogram = \"x\"\n[objective.env]\nA = \"1\"";
        let file = |objective: &str, strategy: &str| base.replace("OBJECTIVE", objective).replace("STRATEGY", strategy);
        let kb = file(command, "kriging-believer");
        let cases: Vec<(String, &str)> = vec![
            (kb.replace("workers = 2", "workers = 2\nwrokers = 2"), "wrokers"),
            (kb.replace("total = 10", "total = 10\ntotla = 10"), "totla"),
            (kb.replace("program = \"x\"", "program = \"x\"\nprogramm = \"y\""), "programm"),
            (file("kind = \"synthetic\"\nfunction = \"branin\"\nnoise = 1.0", "kriging-believer"), "noise"),
            (file("kind = \"ppo-trainer\"\npreset = \"p\"\npresets = \"q\"", "kriging-believer"), "presets"),
            (kb.replace("[optimizer]\n", "[optimizer]\nstrategyy = 1\n"), "strategyy"),
            (kb.replace("[optimizer.gp]\n", "[optimizer.gp]\nstart = 3\n"), "start"),
            (kb.replace("[optimizer.maximizer]\n", "[optimizer.maximizer]\nincumbent = 3\n"), "incumbent"),
            (file(command, "monte-carlo-qei\"\nsample = \"8"), "sample"),
            (file(command, "constant-liar\"\nlie = \"min\"\nlies = \"max"), "lies"),
            (kb.replace("[[space.parameter]]\n", "[[space.parameter]]\nscael = \"log10\"\n"), "scael"),
            (kb.replace("[space]\n", "[space]\nparameters = []\n"), "parameters"),
        ];
        for (text, key) in cases {
            match StudySpec::from_toml(&text) {
                Err(StudySpecError::Toml { message }) => {
                    assert!(message.contains(&format!("`{key}`")), "{key}: {message}")
                }
                other => panic!("{key}: accepted or wrong error: {other:?}"),
            }
        }
        StudySpec::from_toml(&kb).expect("the base file parses");
    }

    #[test]
    fn the_example_study_files_check() {
        for text in [include_str!("../../studies/branin.toml"), include_str!("../../studies/command.toml")] {
            let plan = StudySpec::from_toml(text).expect("parses").check().expect("valid");
            assert!(plan.total > plan.initial);
        }
    }
}
