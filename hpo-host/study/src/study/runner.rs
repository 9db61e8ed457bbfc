//! Running a study: creating it in a store with its initial design (or checking and resuming
//! it), the trial and ask seeds, and the single-machine runner that drives the ask/tell engine
//! with trials in child processes; the multi-machine workers reuse its pieces.

use super::spec::{Schedule, StudyPlan};
use crate::clock::unix_now as now;
use crate::design::{MaximinLatinHypercube, SamplingMethod};
use crate::engine::{AskError, FitSummary, Optimizer, Proposal, TellError};
use crate::objective::{CommandObjective, RunError, RunningTrial, STOP_GRACE, TrialInput};
use crate::pruner::{PruneState, stand_ins};
use crate::space::{ParameterKind, SearchSpace};
use crate::storage::{
    FitRecord, NewTrial, Phase, StoreError, StudyHeader, StudyStore, TrialOutcome, TrialRecord, TrialState,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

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
        /// What differs (space, seed, direction, objective, pruner).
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
    /// A pruned trial's stand-in value was refused by the engine.
    #[error("giving the GP pruned trials' stand-in values")]
    StandIns {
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
    /// Of which pruned.
    pub pruned: usize,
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
            } else if stored_table(&h.config_toml, "pruner") != stored_table(&plan.source, "pruner") {
                // Resuming a study under another pruner would judge its rungs by two rules.
                Some("pruner")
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
    stored_table(config_toml, "objective")
}

/// Table `key` of a stored study file (`None` if absent: `[pruner]` is absent for `none`).
fn stored_table(config_toml: &str, key: &str) -> Option<toml::Value> {
    config_toml.parse::<toml::Table>().ok()?.get(key).cloned()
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
    // What the pruner knows: every stored intermediate result and rung decision.
    let mut prune = load_prune_state(store)?;
    let snapshot = |trials: &BTreeMap<u64, TrialRecord>, running: usize, optimizer: &Optimizer| {
        let finished = trials.values().filter(|t| t.state.is_finished()).count();
        let failed = trials.values().filter(|t| t.state == TrialState::Failed).count();
        let pruned = trials.values().filter(|t| t.state == TrialState::Pruned).count();
        let initial_open = trials.values().any(|t| t.phase == Phase::Initial && !t.state.is_finished());
        StudyProgress {
            finished,
            failed,
            pruned,
            running,
            total: plan.total,
            best: optimizer.best(),
            phase: if initial_open { Phase::Initial } else { Phase::Ego },
        }
    };
    progress(&snapshot(&trials, 0, &optimizer));
    loop {
        let mut changed = false;
        // 1. Store intermediate results as they come, then collect finished children.
        let mut reported = false;
        for (&number, r) in running.iter_mut() {
            reported |= store_intermediate(store, &mut prune, number, r)?;
        }
        let done: Vec<(u64, Result<_, _>)> =
            running.iter_mut().filter_map(|(&n, r)| r.poll().map(|res| (n, res))).collect();
        for (number, result) in done {
            if let Some(mut r) = running.remove(&number) {
                store_intermediate(store, &mut prune, number, &mut r)?;
            }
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
        // 1b. Rung decisions on the trials still running; a pruned child is stopped, its slot freed.
        if plan.pruner.is_active() && (reported || changed) {
            let all: Vec<TrialRecord> = trials.values().cloned().collect();
            for d in plan.pruner.decide(&all, &prune, plan.direction, now()) {
                let recorded = store.record_rung(&d)?;
                prune.decided.insert((d.trial, d.rung));
                if !recorded || d.promoted {
                    continue;
                }
                if let Some(mut r) = running.remove(&d.trial) {
                    r.stop(STOP_GRACE);
                }
                log::info!("trial {} pruned at step {} (value {})", d.trial, d.step, d.value);
                if let Some(t) = trials.get_mut(&d.trial) {
                    t.state = TrialState::Pruned;
                    t.value = Some(d.value);
                    t.pruned_step = Some(d.step);
                    t.curve = prune.reports.get(&d.trial).map(|r| r.values().copied().collect()).unwrap_or_default();
                    t.finished_at = Some(d.decided_at);
                }
                changed = true;
            }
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
                let all: Vec<TrialRecord> = trials.values().cloned().collect();
                set_provisional(&mut optimizer, plan, &all, &prune)?;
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
                            pruned_step: None,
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

/// The pruner's view of a store: its intermediate results and rung decisions.
pub fn load_prune_state<S: StudyStore + ?Sized>(store: &S) -> Result<PruneState, StoreError> {
    let mut state = PruneState::default();
    for r in store.intermediate()? {
        state.report(r.trial, r.step, r.value);
    }
    state.decided = store.rungs()?.iter().map(|d| (d.trial, d.rung)).collect();
    Ok(state)
}

/// Stores the intermediate results `r` printed since the last call (single-machine study: not
/// fenced by worker); `true` if there were any.
fn store_intermediate<S: StudyStore>(
    store: &mut S,
    prune: &mut PruneState,
    number: u64,
    r: &mut RunningTrial,
) -> Result<bool, StoreError> {
    let reports = r.take_intermediate();
    if reports.is_empty() {
        return Ok(false);
    }
    store.report_intermediate(number, None, &reports)?;
    for i in &reports {
        prune.report(number, i.step, i.value);
    }
    Ok(true)
}

/// Gives the optimiser the pruned trials' stand-in values before an ask ([`stand_ins`]; nothing
/// without a pruner). Pruned trials are told as failed, so their points are never proposed
/// again either way.
pub fn set_provisional(
    optimizer: &mut Optimizer,
    plan: &StudyPlan,
    trials: &[TrialRecord],
    prune: &PruneState,
) -> Result<(), StudyError> {
    let Some(surrogate) = plan.pruner.surrogate() else { return Ok(()) };
    let units: BTreeMap<u64, &Vec<f64>> = trials.iter().map(|t| (t.number, &t.unit)).collect();
    let provisional: Vec<(Vec<f64>, f64)> = stand_ins(surrogate, trials, prune)
        .into_iter()
        .filter_map(|(n, v)| units.get(&n).map(|u| ((*u).clone(), v)))
        .collect();
    optimizer.set_provisional(provisional).map_err(|source| StudyError::StandIns { source })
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
    use crate::study::spec::StudySpec;
    use crate::study::spec::tests::FILE;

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
        // Resuming under another pruner is refused; `none` written out is the study without one.
        let asha = format!("{FILE}\n[pruner]\nkind = \"asha\"\n");
        let asha = StudySpec::from_toml(&asha).expect("parses").check().expect("valid");
        assert!(matches!(prepare(&mut store, &asha, &path), Err(StudyError::Mismatch { what: "pruner", .. })));
        let none = StudySpec::from_toml(&format!("{FILE}\n[pruner]\nkind = \"none\"\n")).expect("parses");
        prepare(&mut store, &none.check().expect("valid"), &path).expect("none is no pruner");
        // The design is the maximin LHS of the study seed: stratified per dimension.
        for j in 0..2 {
            let mut bins: Vec<usize> = first.iter().map(|t| (t.unit[j] * plan.initial as f64) as usize).collect();
            bins.sort_unstable();
            assert_eq!(bins, (0..plan.initial).collect::<Vec<_>>());
        }
    }
}
