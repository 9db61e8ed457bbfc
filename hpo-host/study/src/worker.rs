//! Study workers: many processes, on one machine or many, share one store (issue #8).
//!
//! Each worker runs `slots` trials at a time in child processes (the same protocol as a
//! single-machine study, [`crate::objective`]). Its loop:
//!
//! 1. **coordinate, if it can**: [`StudyStore::try_coordinate`] (PostgreSQL: an advisory lock,
//!    held by one worker at a time and released when its connection ends). The coordinator
//!    creates the study and its Latin-hypercube design if absent (from the study file, when
//!    this worker was given one), requeues or fails trials whose lease expired
//!    ([`StudyStore::reclaim_expired`], at most `max_attempts` starts per trial), and asks the
//!    engine for EGO trials once the initial design is done: in `batch` schedule `q` at a time
//!    when nothing runs, in `async` schedule as many as the live workers have free slots, with
//!    every running trial (on any machine) as a pending point. So no two workers ask the GP at
//!    once, and when the coordinator dies another worker takes over at its next loop.
//! 2. **collect** finished children and write their results fenced by worker id
//!    ([`StudyStore::finish_claimed`]); a result for a trial whose lease was lost is discarded.
//! 3. **claim** queued trials for its free slots ([`StudyStore::claim_next`]) and start them.
//! 4. **exit** when the budget is created and every trial has finished (the last coordinator
//!    stores the closing GP fit first).
//!
//! Pruning (issue #51, [`crate::pruner`]): each worker stores its children's intermediate
//! results as they arrive, fenced by its worker id; the coordinator takes the rung decisions for
//! every running trial on any machine, once per trial and rung ([`StudyStore::record_rung`]: a
//! prune marks the trial pruned in the same transaction); the worker that runs a pruned trial
//! sees it in the store and stops its child. A worker killed mid-trial loses nothing: its results
//! and the decisions stay, and its trial comes back after the lease.
//!
//! A thread with its own connection renews the worker's heartbeat and the leases of its trials
//! every `heartbeat` (default a third of the lease) even while the coordinator is busy fitting
//! the GP; if a lease was lost anyway (the worker was paused past it), the main loop kills that
//! child. A worker killed by SIGKILL takes its children with it (Linux `PR_SET_PDEATHSIG`); its
//! trials come back after the lease.

use crate::engine::{Direction, Optimizer};
use crate::objective::{CommandObjective, RunningTrial, STOP_GRACE};
use crate::pruner::PruneState;
use crate::storage::{
    FitRecord, Phase, StoreError, StudyStore, TrialOutcome, TrialRecord, TrialState, WorkerInfo, unix_now,
};
use crate::study::{
    STREAM_ASK, Schedule, StudyError, StudyPlan, StudyProgress, StudySpec, StudySpecError, create_or_check,
    derive_seed, ego_trials, set_provisional, trial_input,
};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How a worker runs.
#[derive(Debug, Clone, PartialEq)]
pub struct WorkerSettings {
    /// Unique among the study's workers; fences its writes. See [`default_worker_id`].
    pub worker_id: String,
    /// Trials at once.
    pub slots: usize,
    /// A claimed trial's lease: without a heartbeat for this long it is reclaimed.
    pub lease: Duration,
    /// Heartbeat period (default: a third of the lease).
    pub heartbeat: Duration,
    /// Starts per trial before a trial whose lease keeps expiring is failed (default 3).
    pub max_attempts: u32,
    /// Main-loop period.
    pub poll: Duration,
    /// How long to wait for the study to be created by someone else (no study file given).
    pub wait_for_study: Duration,
}

impl WorkerSettings {
    /// Defaults for `worker_id` and `slots`: a 60 s lease, heartbeat every 20 s, 3 attempts.
    pub fn new(worker_id: String, slots: usize) -> Self {
        WorkerSettings {
            worker_id,
            slots,
            lease: Duration::from_secs(60),
            heartbeat: Duration::from_secs(20),
            max_attempts: 3,
            poll: Duration::from_millis(100),
            wait_for_study: Duration::from_secs(120),
        }
    }
}

/// `host-pid`, with the Slurm array task or Kubernetes completion index when set.
pub fn default_worker_id() -> String {
    let host = host_name();
    let pid = std::process::id();
    let index = ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"]
        .iter()
        .find_map(|k| std::env::var(k).ok().filter(|v| !v.is_empty()));
    match index {
        Some(i) => format!("{host}-{pid}-{i}"),
        None => format!("{host}-{pid}"),
    }
}

/// This machine's host name (`/proc/sys/kernel/hostname`, `HOSTNAME`, or `unknown`).
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|s| s.trim().to_owned())
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}

/// Why a worker stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// The store failed.
    #[error("study storage failed")]
    Store(#[from] StoreError),
    /// Creating, checking or proposing failed.
    #[error("study")]
    Study(#[from] StudyError),
    /// The study file stored with the study does not check with this build.
    #[error("the study file stored with the study does not check")]
    StoredSpec(#[source] StudySpecError),
    /// Nobody created the study in time.
    #[error(
        "no study {name:?} in the store after waiting {waited_s:.0} s; create it with `egodrive-hpo study --storage … --config FILE` or give the worker --config"
    )]
    NoStudy {
        /// Study.
        name: String,
        /// Seconds waited.
        waited_s: f64,
    },
    /// `slots` is zero.
    #[error("a worker needs at least one slot")]
    NoSlots,
    /// The heartbeat thread could not be started.
    #[error("starting the heartbeat thread")]
    Thread(#[source] std::io::Error),
}

/// What one worker did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WorkerSummary {
    /// Trials it completed.
    pub completed: usize,
    /// Trials it failed (crash, NaN, timeout).
    pub failed: usize,
    /// Results it discarded because its lease had been lost.
    pub lost: usize,
    /// Its trials the coordinator pruned (their children stopped).
    pub pruned: usize,
    /// Rung decisions it took as coordinator (promotions and prunes).
    pub rung_decisions: usize,
    /// Whether it coordinated at some point.
    pub coordinated: bool,
    /// EGO trials it proposed as coordinator.
    pub proposed: usize,
    /// Expired leases it reclaimed as coordinator (requeued + failed).
    pub reclaimed: usize,
    /// The study at exit.
    pub progress: Option<StudyProgress>,
}

/// The coordinator's state: the engine, told every finished trial.
struct Coordinator {
    optimizer: Optimizer,
    told: BTreeSet<u64>,
    /// The pruner's view: intermediate results read so far, and the rung decisions.
    prune: PruneState,
    /// The newest `at` among the intermediate results read (the store's clock).
    prune_seen: f64,
}

/// How far back (seconds of the store's clock) a coordinator rereads intermediate results: a
/// row stamped just before the last read but committed after it is still read.
const INTERMEDIATE_OVERLAP_S: f64 = 10.0;

impl Coordinator {
    fn new(plan: &StudyPlan) -> Self {
        Coordinator {
            optimizer: Optimizer::new(plan.space.clone(), plan.optimizer, plan.direction),
            told: BTreeSet::new(),
            prune: PruneState::default(),
            prune_seen: f64::NEG_INFINITY,
        }
    }

    /// Brings the pruner's view up to date: the intermediate results stored since the last read
    /// (with an overlap; rereading a row changes nothing) and every rung decision.
    fn refresh_prune_state<S: StudyStore + ?Sized>(&mut self, store: &S) -> Result<(), StoreError> {
        for r in store.intermediate_since(self.prune_seen - INTERMEDIATE_OVERLAP_S)? {
            self.prune.report(r.trial, r.step, r.value);
            self.prune_seen = self.prune_seen.max(r.at);
        }
        self.prune.decided = store.rungs()?.iter().map(|d| (d.trial, d.rung)).collect();
        Ok(())
    }

    fn tell_finished(&mut self, trials: &[TrialRecord]) -> Result<(), StudyError> {
        for t in trials.iter().filter(|t| t.state.is_finished()) {
            if self.told.contains(&t.number) {
                continue;
            }
            match (t.state, t.value) {
                (TrialState::Complete, Some(v)) => self.optimizer.tell(t.unit.clone(), v),
                _ => self.optimizer.tell_failed(t.unit.clone()),
            }
            .map_err(|source| StudyError::Replay { number: t.number, source })?;
            self.told.insert(t.number);
        }
        Ok(())
    }

    /// Proposes EGO trials if the study needs some now; returns how many it added.
    fn propose<S: StudyStore + ?Sized>(
        &mut self,
        store: &mut S,
        plan: &StudyPlan,
        trials: &[TrialRecord],
        settings: &WorkerSettings,
    ) -> Result<usize, WorkerError> {
        let initial_open = trials.iter().any(|t| t.phase == Phase::Initial && !t.state.is_finished());
        let created = trials.len();
        let queued = trials.iter().filter(|t| t.state == TrialState::Queued).count();
        let running: Vec<&TrialRecord> = trials.iter().filter(|t| t.state == TrialState::Running).collect();
        if initial_open || queued > 0 || created >= plan.total {
            return Ok(0);
        }
        let n = match plan.schedule {
            Schedule::Batch if running.is_empty() => plan.q,
            Schedule::Batch => 0,
            Schedule::Async => {
                let capacity = store.live_slots(3.0 * settings.lease.as_secs_f64())?.max(settings.slots);
                capacity.saturating_sub(running.len())
            }
        }
        .min(plan.total - created);
        if n == 0 {
            return Ok(0);
        }
        self.tell_finished(trials)?;
        if plan.pruner.is_active() {
            self.refresh_prune_state(store)?;
            set_provisional(&mut self.optimizer, plan, trials, &self.prune)?;
        }
        let pending: Vec<Vec<f64>> = running.iter().map(|t| t.unit.clone()).collect();
        let batch = store.fits()?.last().map(|f| f.ask_batch + 1).unwrap_or(1);
        let proposal =
            self.optimizer.ask(n, &pending, derive_seed(plan.seed, STREAM_ASK, batch)).map_err(StudyError::from)?;
        let finished = trials.iter().filter(|t| t.state.is_finished()).count();
        let (new, fit) = ego_trials(plan, &proposal, created, batch, finished, unix_now());
        log::info!(
            "{}: ask {batch}: {} point(s), {} pending, GP on {} points, LOO R² {:.3}",
            settings.worker_id,
            new.len(),
            pending.len(),
            fit.fit.points,
            fit.fit.loo_r2
        );
        store.add_trials(&new, Some(&fit))?;
        Ok(new.len())
    }

    /// The closing fit on every result (the report's LOO R² after EGO), once per study.
    fn closing_fit<S: StudyStore + ?Sized>(
        &mut self,
        store: &mut S,
        plan: &StudyPlan,
        trials: &[TrialRecord],
    ) -> Result<(), WorkerError> {
        let fits = store.fits()?;
        if fits.last().is_some_and(|f| f.finished_trials >= trials.len()) {
            return Ok(());
        }
        self.tell_finished(trials)?;
        if self.optimizer.observations() < 2 {
            return Ok(());
        }
        let batch = fits.last().map(|f| f.ask_batch + 1).unwrap_or(1);
        match self.optimizer.fit(derive_seed(plan.seed, STREAM_ASK, batch)) {
            Ok((_, fit)) => {
                let record = FitRecord { ask_batch: batch, finished_trials: trials.len(), fit, created_at: unix_now() };
                store.add_trials(&[], Some(&record))?;
            }
            Err(e) => log::warn!("closing GP fit failed: {e}"),
        }
        Ok(())
    }
}

/// The study's state from its trials.
pub fn progress_of(trials: &[TrialRecord], total: usize, direction: Direction) -> StudyProgress {
    let best = trials.iter().filter(|t| t.state == TrialState::Complete).filter_map(|t| t.value).fold(
        None,
        |b: Option<f64>, v| match b {
            Some(b) if !direction.better(v, b) => Some(b),
            _ => Some(v),
        },
    );
    StudyProgress {
        finished: trials.iter().filter(|t| t.state.is_finished()).count(),
        failed: trials.iter().filter(|t| t.state == TrialState::Failed).count(),
        pruned: trials.iter().filter(|t| t.state == TrialState::Pruned).count(),
        running: trials.iter().filter(|t| t.state == TrialState::Running).count(),
        total,
        best,
        phase: if trials.iter().any(|t| t.phase == Phase::Initial && !t.state.is_finished()) {
            Phase::Initial
        } else {
            Phase::Ego
        },
    }
}

/// Shared between the main loop and the heartbeat thread.
#[derive(Default)]
struct Leases {
    running: Mutex<BTreeSet<u64>>,
    lost: Mutex<BTreeSet<u64>>,
    stop: AtomicBool,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn heartbeat_loop<S: StudyStore>(mut store: S, leases: Arc<Leases>, worker_id: String, period: Duration, lease_s: f64) {
    let mut last = Instant::now();
    while !leases.stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(20).min(period));
        if last.elapsed() < period {
            continue;
        }
        last = Instant::now();
        let running: Vec<u64> = lock(&leases.running).iter().copied().collect();
        match store.heartbeat(&worker_id, &running, lease_s) {
            Ok(held) => {
                let mut lost = lock(&leases.lost);
                lost.extend(running.iter().filter(|n| !held.contains(n)));
            }
            Err(e) => log::warn!("{worker_id}: heartbeat failed (retrying): {e}"),
        }
    }
}

/// Runs one worker until the study's budget is done. `open` opens the store (called twice: the
/// main loop's connection and the heartbeat thread's); `plan` is the study file when this
/// worker may create the study (otherwise the stored one is used); `exe` is the
/// `egodrive-hpo` executable; `location` names the store in errors (redacted).
pub fn run_worker<S, F>(
    open: F,
    name: &str,
    plan: Option<&StudyPlan>,
    exe: &Path,
    location: &Path,
    settings: &WorkerSettings,
    mut progress: impl FnMut(&StudyProgress),
) -> Result<WorkerSummary, WorkerError>
where
    S: StudyStore + Send + 'static,
    F: Fn() -> Result<S, StoreError>,
{
    if settings.slots == 0 {
        return Err(WorkerError::NoSlots);
    }
    let me = settings.worker_id.as_str();
    let lease_s = settings.lease.as_secs_f64();
    let mut store = open()?;
    store.register_worker(&WorkerInfo {
        worker_id: me.to_owned(),
        host: host_name(),
        pid: std::process::id(),
        slots: settings.slots,
    })?;
    let leases = Arc::new(Leases::default());
    let heartbeat = {
        let hb_store = open()?;
        let leases = Arc::clone(&leases);
        let id = me.to_owned();
        let period = settings.heartbeat;
        std::thread::Builder::new()
            .name("heartbeat".into())
            .spawn(move || heartbeat_loop(hb_store, leases, id, period, lease_s))
            .map_err(WorkerError::Thread)?
    };
    let result = worker_loop(&mut store, name, plan, exe, location, settings, &leases, &mut progress);
    leases.stop.store(true, Ordering::Relaxed);
    let _ = heartbeat.join();
    let _ = store.release_coordinator(me);
    if let Err(e) = store.worker_left(me) {
        log::warn!("{me}: could not record leaving: {e}");
    }
    result
}

#[allow(clippy::too_many_arguments)]
fn worker_loop<S: StudyStore>(
    store: &mut S,
    name: &str,
    given: Option<&StudyPlan>,
    exe: &Path,
    location: &Path,
    settings: &WorkerSettings,
    leases: &Leases,
    progress: &mut impl FnMut(&StudyProgress),
) -> Result<WorkerSummary, WorkerError> {
    let me = settings.worker_id.as_str();
    let lease_s = settings.lease.as_secs_f64();
    let started = Instant::now();
    let mut summary = WorkerSummary::default();
    let mut plan: Option<StudyPlan> = None;
    let mut child: Option<CommandObjective> = None;
    let mut coordinator: Option<Coordinator> = None;
    let mut running: BTreeMap<u64, RunningTrial> = BTreeMap::new();
    let mut last_progress: Option<StudyProgress> = None;
    loop {
        let coordinating = store.try_coordinate(me, lease_s)?;
        if coordinating && !summary.coordinated {
            log::info!("{me}: coordinating study {name:?}");
        }
        summary.coordinated |= coordinating;
        if !coordinating && coordinator.is_some() {
            // Lost the role (SQLite lease expired): rebuild from the store if it comes back.
            coordinator = None;
        }
        // Resolve the study: create it (coordinator with a study file) or read the stored one.
        if plan.is_none() {
            match (store.header()?, given) {
                (Some(h), Some(p)) => {
                    create_or_check(store, p, location)?;
                    if h.config_toml != p.source {
                        log::info!(
                            "{me}: attached to study {name:?} (stored study file differs in settings; using the stored one)"
                        );
                    }
                    plan = Some(stored_plan(&h.config_toml)?);
                }
                (Some(h), None) => plan = Some(stored_plan(&h.config_toml)?),
                (None, Some(p)) if coordinating => {
                    create_or_check(store, p, location)?;
                    log::info!("{me}: created study {name:?} with {} initial trials", p.initial);
                    continue;
                }
                (None, _) => {
                    if started.elapsed() > settings.wait_for_study {
                        return Err(WorkerError::NoStudy {
                            name: name.to_owned(),
                            waited_s: started.elapsed().as_secs_f64(),
                        });
                    }
                    std::thread::sleep(settings.poll);
                    continue;
                }
            }
        }
        let Some(plan) = plan.as_ref() else { continue };
        let child = child.get_or_insert_with(|| plan.objective.child_command(exe));
        let mut changed = false;

        // 1. Coordinate.
        if coordinating {
            let c = coordinator.get_or_insert_with(|| Coordinator::new(plan));
            let r = store.reclaim_expired(settings.max_attempts)?;
            for n in &r.requeued {
                log::warn!("{me}: trial {n}: lease expired, requeued");
            }
            for n in &r.failed {
                log::warn!("{me}: trial {n}: lease expired at the attempt cap, failed");
            }
            summary.reclaimed += r.requeued.len() + r.failed.len();
            let mut trials = store.trials()?;
            // Rung decisions on every running trial, whichever worker runs it: one coordinator at
            // a time, each (trial, rung) once (the store refuses a second decision).
            if plan.pruner.is_active() {
                c.refresh_prune_state(store)?;
                let decisions = plan.pruner.decide(&trials, &c.prune, plan.direction, unix_now());
                for d in &decisions {
                    if store.record_rung(d)? {
                        summary.rung_decisions += 1;
                        if !d.promoted {
                            log::info!("{me}: trial {} pruned at step {} (value {})", d.trial, d.step, d.value);
                        }
                    }
                }
                if decisions.iter().any(|d| !d.promoted) {
                    trials = store.trials()?;
                    changed = true;
                }
            }
            let k = c.propose(store, plan, &trials, settings)?;
            summary.proposed += k;
            changed |= k > 0 || !r.requeued.is_empty() || !r.failed.is_empty();
        }

        // 2. Store intermediate results (fenced), stop pruned children, collect finished ones;
        // drop those whose lease was lost.
        for (&number, r) in running.iter_mut() {
            let reports = r.take_intermediate();
            if !reports.is_empty() {
                store.report_intermediate(number, Some(me), &reports)?;
            }
        }
        let mut lost: BTreeSet<u64> = std::mem::take(&mut *lock(&leases.lost));
        if plan.pruner.is_active() && !running.is_empty() {
            let pruned: Vec<u64> = store
                .trials()?
                .iter()
                .filter(|t| t.state == TrialState::Pruned && running.contains_key(&t.number))
                .map(|t| t.number)
                .collect();
            for n in pruned {
                if let Some(mut r) = running.remove(&n) {
                    r.stop(STOP_GRACE);
                }
                lock(&leases.running).remove(&n);
                lost.remove(&n);
                log::info!("{me}: trial {n}: pruned by the coordinator, child stopped");
                summary.pruned += 1;
                changed = true;
            }
        }
        for n in &lost {
            let Some(mut r) = running.remove(n) else { continue };
            r.kill();
            lock(&leases.running).remove(n);
            log::warn!("{me}: trial {n}: lease lost, child stopped (another worker retries it)");
            summary.lost += 1;
        }
        let done: Vec<(u64, Result<_, _>)> =
            running.iter_mut().filter_map(|(&n, r)| r.poll().map(|res| (n, res))).collect();
        for (number, result) in done {
            if let Some(mut r) = running.remove(&number) {
                let reports = r.take_intermediate();
                if !reports.is_empty() {
                    store.report_intermediate(number, Some(me), &reports)?;
                }
            }
            let outcome = match result {
                Ok(out) => TrialOutcome::Complete { value: out.value, curve: out.curve, max_updates: out.max_updates },
                Err(e) => TrialOutcome::Failed { error: e.to_string() },
            };
            if store.finish_claimed(number, me, &outcome)? {
                match &outcome {
                    TrialOutcome::Complete { .. } => summary.completed += 1,
                    TrialOutcome::Failed { error } => {
                        log::warn!("{me}: trial {number} failed: {error}");
                        summary.failed += 1;
                    }
                }
            } else {
                log::warn!("{me}: trial {number}: lease lost before the result was written; result discarded");
                summary.lost += 1;
            }
            lock(&leases.running).remove(&number);
            changed = true;
        }

        // 3. Claim queued trials for the free slots.
        while running.len() < settings.slots {
            let Some(t) = store.claim_next(me, lease_s)? else { break };
            lock(&leases.running).insert(t.number);
            match child.start(&trial_input(&plan.space, &t)) {
                Ok(r) => {
                    log::debug!("{me}: trial {} started (attempt {})", t.number, t.attempts);
                    running.insert(t.number, r);
                }
                Err(e) => {
                    log::warn!("{me}: trial {} could not start: {e}", t.number);
                    store.finish_claimed(t.number, me, &TrialOutcome::Failed { error: e.to_string() })?;
                    lock(&leases.running).remove(&t.number);
                    summary.failed += 1;
                }
            }
            changed = true;
        }

        // 4. Done?
        let trials = store.trials()?;
        let snap = progress_of(&trials, plan.total, plan.direction);
        if changed || last_progress.as_ref() != Some(&snap) {
            progress(&snap);
            last_progress = Some(snap.clone());
        }
        if running.is_empty() && trials.len() >= plan.total && trials.iter().all(|t| t.state.is_finished()) {
            if coordinating || store.try_coordinate(me, lease_s)? {
                let c = coordinator.get_or_insert_with(|| Coordinator::new(plan));
                c.closing_fit(store, plan, &trials)?;
            }
            summary.progress = Some(snap);
            return Ok(summary);
        }
        if !changed {
            std::thread::sleep(settings.poll);
        }
    }
}

fn stored_plan(config_toml: &str) -> Result<StudyPlan, WorkerError> {
    StudySpec::from_toml(config_toml).and_then(|s| s.check()).map_err(WorkerError::StoredSpec)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::storage::SqliteStore;

    const STUDY: &str = r#"
name = "w"
direction = "minimize"
seed = 7
workers = 2
schedule = "async"
[budget]
total = 8
initial = 5
[objective]
kind = "command"
program = "sh"
args = ["-c", "echo \"$EGODRIVE_PARAM_X1 $EGODRIVE_PARAM_X2\" | awk '{ print ($1-0.3)^2 + ($2-0.6)^2 }'"]
[space]
[[space.parameter]]
name = "x1"
type = "float"
low = 0.0
high = 1.0
[[space.parameter]]
name = "x2"
type = "float"
low = 0.0
high = 1.0
"#;

    /// Two workers on one SQLite file (threads here; the PostgreSQL tests use processes) finish
    /// the study: every trial once, the initial design the single-machine one.
    #[test]
    fn two_sqlite_workers_share_a_study() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("w.sqlite");
        let plan = StudySpec::from_toml(STUDY).expect("parses").check().expect("valid");
        let handles: Vec<_> = (0..2)
            .map(|i| {
                let path = path.clone();
                let plan = plan.clone();
                std::thread::spawn(move || {
                    let mut s = WorkerSettings::new(format!("w{i}"), 1);
                    s.poll = Duration::from_millis(10);
                    s.lease = Duration::from_secs(5);
                    s.heartbeat = Duration::from_millis(500);
                    let open = || SqliteStore::open(&path);
                    run_worker(open, "w", Some(&plan), Path::new("unused"), &path, &s, |_| {}).expect("worker runs")
                })
            })
            .collect();
        let summaries: Vec<WorkerSummary> = handles.into_iter().map(|h| h.join().expect("joins")).collect();
        let trials = SqliteStore::open(&path).expect("opens").trials().expect("reads");
        assert_eq!(trials.len(), 8);
        assert!(trials.iter().all(|t| t.state == TrialState::Complete && t.attempts == 1), "{trials:#?}");
        assert_eq!(summaries.iter().map(|s| s.completed).sum::<usize>(), 8);
        assert_eq!(summaries.iter().map(|s| s.proposed).sum::<usize>(), 3);
        let design = crate::study::initial_design(&plan, 0.0);
        for (t, d) in trials.iter().zip(&design) {
            // Equal up to the JSON column's last-digit rounding (serde_json without float_roundtrip).
            assert_eq!(t.seed, d.seed);
            assert!(t.unit.iter().zip(&d.unit).all(|(a, b)| (a - b).abs() < 1e-12), "{:?} vs {:?}", t.unit, d.unit);
        }
    }
}
