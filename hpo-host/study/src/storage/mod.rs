//! Study storage: one trait, [`StudyStore`], with two implementations: [`SqliteStore`] (one
//! file per study, WAL journal, so a killed study loses at most the trials that were running
//! and resumes from the file) and [`postgres::PostgresStore`] (one PostgreSQL schema per study,
//! shared by workers on many machines, issue #8). [`StorageUrl`] picks one from a
//! `--storage` argument and [`open_store`] opens it.
//!
//! A store holds the study header (name, the study file as given, the checked space, seed,
//! direction), every trial (phase, state, unit point, parameter values, seed, value, learning
//! curve, error, attempts, timings, the batch it was asked in, the worker that holds or held
//! it) and every GP fit behind a proposal (hyperparameters, LOO R², timings), which is what the
//! report (issue #6) reads.
//!
//! ## One schema, versioned migrations
//! Both backends run the same SQL, [`MIGRATIONS`], written in the subset both dialects accept
//! (`BIGINT`, `DOUBLE PRECISION`, `TEXT`; trial numbers assigned explicitly, not by an
//! auto-increment column). A `schema_migrations` table records the versions applied; opening a
//! store applies the missing ones in one transaction and refuses a store written by a newer
//! build. SQLite files of schema 1 (before this table existed, `PRAGMA user_version = 1`) are
//! recognised and migrated in place.
//!
//! ## Claims, leases and fencing (workers)
//! A worker claims the lowest queued trial ([`StudyStore::claim_next`]; PostgreSQL uses
//! `SELECT … FOR UPDATE SKIP LOCKED`, so concurrent claims never block on or return the same
//! row), which sets `worker_id` and a lease deadline; it renews the lease with
//! [`StudyStore::heartbeat`] and writes the result with [`StudyStore::finish_claimed`], which
//! only succeeds while the trial is still running under that worker id (fencing: a worker whose
//! lease expired cannot overwrite the retry's result). The coordinator requeues trials whose
//! lease expired ([`StudyStore::reclaim_expired`]) until they have been started `max_attempts`
//! times, then fails them with the reason. Lease clocks are the store's: the PostgreSQL server's
//! clock, so the workers' clocks need not agree.
//!
//! ## Intermediate results and rungs (issue #51)
//! A trial's intermediate results ([`StudyStore::report_intermediate`]) are stored as they
//! arrive, one row per (trial, step), fenced like results; a pruner's decisions are rows of
//! `rungs`, one per (trial, rung), written once ([`StudyStore::record_rung`]): a prune marks the
//! trial `pruned` in the same transaction, so a killed coordinator never leaves a decision
//! without its effect, and a resumed one never decides a rung twice.
//!
//! ## Layout
//! One concern per file, re-exported here: `record` (what a store holds: header, trials, fits,
//! workers), `error` ([`StoreError`]), `schema` (the tables, [`MIGRATIONS`], and how rows map to
//! records), `url` ([`StorageUrl`], [`redact_url`]), `sqlite` ([`SqliteStore`]), [`postgres`],
//! `csv` ([`write_csv`]) and, in tests, `conformance` (the suite every backend must pass).

#[cfg(test)]
pub(crate) mod conformance;
mod csv;
mod error;
pub mod postgres;
mod record;
mod schema;
mod sqlite;
mod url;

pub use csv::write_csv;
pub use error::StoreError;
pub use record::{
    CoordinatorRecord, FitRecord, IntermediateRecord, NewTrial, Phase, Reclaimed, RungDecision, StudyHeader,
    TrialOutcome, TrialRecord, TrialState, WorkerInfo, lease_expired_reason,
};

use crate::objective::Intermediate;
pub use schema::{MIGRATIONS, Migration, SCHEMA_VERSION};
pub use sqlite::SqliteStore;
pub use url::{StorageUrl, redact_url};

// Unix time now, seconds (the one clock helper).
pub(crate) use crate::clock::unix_now;

/// Persistence of one study. Implementations must make each call atomic.
pub trait StudyStore {
    /// The header, if the study was created.
    fn header(&self) -> Result<Option<StudyHeader>, StoreError>;
    /// Creates the study with its first trials, atomically.
    fn create(&mut self, header: &StudyHeader, trials: &[NewTrial]) -> Result<(), StoreError>;
    /// Adds trials (queued), atomically, with the fit they came from; returns their numbers.
    fn add_trials(&mut self, trials: &[NewTrial], fit: Option<&FitRecord>) -> Result<Vec<u64>, StoreError>;
    /// Marks a trial running (attempts + 1).
    fn start_trial(&mut self, number: u64, at: f64) -> Result<(), StoreError>;
    /// Records how a trial ended.
    fn finish_trial(&mut self, number: u64, outcome: &TrialOutcome, at: f64) -> Result<(), StoreError>;
    /// Puts trials left running by a killed study back in the queue; returns how many.
    fn requeue_running(&mut self) -> Result<usize, StoreError>;
    /// All trials in number order.
    fn trials(&self) -> Result<Vec<TrialRecord>, StoreError>;
    /// All fits in order.
    fn fits(&self) -> Result<Vec<FitRecord>, StoreError>;

    // ---- workers (issue #8); each call is atomic and safe against concurrent workers ----

    /// Records (or refreshes) a worker taking part.
    fn register_worker(&mut self, worker: &WorkerInfo) -> Result<(), StoreError>;
    /// Marks a worker as gone (it exited cleanly).
    fn worker_left(&mut self, worker_id: &str) -> Result<(), StoreError>;
    /// Trial slots of the workers whose last heartbeat is at most `within_s` old.
    fn live_slots(&self, within_s: f64) -> Result<usize, StoreError>;
    /// Claims the lowest-numbered queued trial for `worker_id` with a lease of `lease_s`
    /// (state running, attempts + 1); `None` when the queue is empty.
    fn claim_next(&mut self, worker_id: &str, lease_s: f64) -> Result<Option<TrialRecord>, StoreError>;
    /// Renews the worker's heartbeat, the leases of `running` (trials it holds) and, if it
    /// coordinates, the coordinator's lease; returns the trials it still holds.
    fn heartbeat(&mut self, worker_id: &str, running: &[u64], lease_s: f64) -> Result<Vec<u64>, StoreError>;
    /// Records how a claimed trial ended, fenced: only if it is still running under
    /// `worker_id`. `false` when the worker had lost it (lease expired, reclaimed).
    fn finish_claimed(&mut self, number: u64, worker_id: &str, outcome: &TrialOutcome) -> Result<bool, StoreError>;
    /// Requeues running trials whose lease has expired, or fails them with the reason when they
    /// have been started `max_attempts` times.
    fn reclaim_expired(&mut self, max_attempts: u32) -> Result<Reclaimed, StoreError>;
    /// Tries to become (or stay) the study's coordinator, without waiting. PostgreSQL: a
    /// session-level advisory lock, freed when the holder's connection ends; SQLite: a lease
    /// of `lease_s` on the `coordinator` row, renewed by the heartbeat.
    fn try_coordinate(&mut self, worker_id: &str, lease_s: f64) -> Result<bool, StoreError>;
    /// Gives the coordinator role up.
    fn release_coordinator(&mut self, worker_id: &str) -> Result<(), StoreError>;
    /// The current (or last) coordinator.
    fn coordinator(&self) -> Result<Option<CoordinatorRecord>, StoreError>;

    // ---- intermediate results and rung decisions (issue #51) ----

    /// Stores intermediate results of a running trial, one row per step (a step seen again, from
    /// a retried attempt, replaces the old value). With `worker_id`, fenced: only while the trial
    /// runs under that worker; without (a single-machine study), only while it runs. `false`
    /// when fenced off (nothing stored).
    fn report_intermediate(
        &mut self,
        number: u64,
        worker_id: Option<&str>,
        reports: &[Intermediate],
    ) -> Result<bool, StoreError>;
    /// Every stored intermediate result, by trial, then step.
    fn intermediate(&self) -> Result<Vec<IntermediateRecord>, StoreError>;
    /// The intermediate results stored (or replaced) at or after `at` (the store's clock), by
    /// trial, then step: what a coordinator reads each loop instead of every row.
    fn intermediate_since(&self, at: f64) -> Result<Vec<IntermediateRecord>, StoreError>;
    /// Records `decision` unless (trial, rung) was already decided. A prune also marks the trial
    /// pruned, in the same transaction: its stored intermediate values become its curve, with
    /// the decision's step and value; only if the trial still runs (else nothing is recorded).
    /// `true` when this call recorded the decision.
    fn record_rung(&mut self, decision: &RungDecision) -> Result<bool, StoreError>;
    /// Every rung decision, by trial, then rung.
    fn rungs(&self) -> Result<Vec<RungDecision>, StoreError>;
}

impl<S: StudyStore + ?Sized> StudyStore for Box<S> {
    fn header(&self) -> Result<Option<StudyHeader>, StoreError> {
        (**self).header()
    }
    fn create(&mut self, header: &StudyHeader, trials: &[NewTrial]) -> Result<(), StoreError> {
        (**self).create(header, trials)
    }
    fn add_trials(&mut self, trials: &[NewTrial], fit: Option<&FitRecord>) -> Result<Vec<u64>, StoreError> {
        (**self).add_trials(trials, fit)
    }
    fn start_trial(&mut self, number: u64, at: f64) -> Result<(), StoreError> {
        (**self).start_trial(number, at)
    }
    fn finish_trial(&mut self, number: u64, outcome: &TrialOutcome, at: f64) -> Result<(), StoreError> {
        (**self).finish_trial(number, outcome, at)
    }
    fn requeue_running(&mut self) -> Result<usize, StoreError> {
        (**self).requeue_running()
    }
    fn trials(&self) -> Result<Vec<TrialRecord>, StoreError> {
        (**self).trials()
    }
    fn fits(&self) -> Result<Vec<FitRecord>, StoreError> {
        (**self).fits()
    }
    fn register_worker(&mut self, worker: &WorkerInfo) -> Result<(), StoreError> {
        (**self).register_worker(worker)
    }
    fn worker_left(&mut self, worker_id: &str) -> Result<(), StoreError> {
        (**self).worker_left(worker_id)
    }
    fn live_slots(&self, within_s: f64) -> Result<usize, StoreError> {
        (**self).live_slots(within_s)
    }
    fn claim_next(&mut self, worker_id: &str, lease_s: f64) -> Result<Option<TrialRecord>, StoreError> {
        (**self).claim_next(worker_id, lease_s)
    }
    fn heartbeat(&mut self, worker_id: &str, running: &[u64], lease_s: f64) -> Result<Vec<u64>, StoreError> {
        (**self).heartbeat(worker_id, running, lease_s)
    }
    fn finish_claimed(&mut self, number: u64, worker_id: &str, outcome: &TrialOutcome) -> Result<bool, StoreError> {
        (**self).finish_claimed(number, worker_id, outcome)
    }
    fn reclaim_expired(&mut self, max_attempts: u32) -> Result<Reclaimed, StoreError> {
        (**self).reclaim_expired(max_attempts)
    }
    fn try_coordinate(&mut self, worker_id: &str, lease_s: f64) -> Result<bool, StoreError> {
        (**self).try_coordinate(worker_id, lease_s)
    }
    fn release_coordinator(&mut self, worker_id: &str) -> Result<(), StoreError> {
        (**self).release_coordinator(worker_id)
    }
    fn coordinator(&self) -> Result<Option<CoordinatorRecord>, StoreError> {
        (**self).coordinator()
    }
    fn report_intermediate(
        &mut self,
        number: u64,
        worker_id: Option<&str>,
        reports: &[Intermediate],
    ) -> Result<bool, StoreError> {
        (**self).report_intermediate(number, worker_id, reports)
    }
    fn intermediate(&self) -> Result<Vec<IntermediateRecord>, StoreError> {
        (**self).intermediate()
    }
    fn intermediate_since(&self, at: f64) -> Result<Vec<IntermediateRecord>, StoreError> {
        (**self).intermediate_since(at)
    }
    fn record_rung(&mut self, decision: &RungDecision) -> Result<bool, StoreError> {
        (**self).record_rung(decision)
    }
    fn rungs(&self) -> Result<Vec<RungDecision>, StoreError> {
        (**self).rungs()
    }
}

/// Opens the store at `url`; `study` names the study in a PostgreSQL store (a SQLite file holds
/// one study and ignores it).
pub fn open_store(url: &StorageUrl, study: &str) -> Result<Box<dyn StudyStore + Send>, StoreError> {
    Ok(match url {
        StorageUrl::Sqlite(path) => Box::new(SqliteStore::open(path)?),
        StorageUrl::Postgres(u) => Box::new(postgres::PostgresStore::open(u, study)?),
    })
}
