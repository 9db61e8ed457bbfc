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

pub mod postgres;

use crate::engine::{Direction, FitSummary};
use crate::space::SearchSpace;
use rusqlite::{Connection, OptionalExtension, TransactionBehavior, params};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The newest schema version this build writes and reads (the last of [`MIGRATIONS`]).
pub const SCHEMA_VERSION: i64 = 3;

/// One step of the schema.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Migration {
    /// Version, consecutive from 1.
    pub version: i64,
    /// What it does.
    pub name: &'static str,
    /// The statements, in the SQL both SQLite and PostgreSQL accept.
    pub sql: &'static str,
}

/// The schema, shared by every backend, oldest first.
pub const MIGRATIONS: &[Migration] = &[
    Migration {
        version: 1,
        name: "study, trials and fits",
        sql: "CREATE TABLE IF NOT EXISTS study (
                  id BIGINT PRIMARY KEY CHECK (id = 1),
                  name TEXT NOT NULL, config_toml TEXT NOT NULL, space_json TEXT NOT NULL,
                  seed BIGINT NOT NULL, direction TEXT NOT NULL, created_at DOUBLE PRECISION NOT NULL);
              CREATE TABLE IF NOT EXISTS trials (
                  number BIGINT PRIMARY KEY, phase TEXT NOT NULL, state TEXT NOT NULL,
                  unit_json TEXT NOT NULL, params_json TEXT NOT NULL, seed BIGINT NOT NULL,
                  value DOUBLE PRECISION, curve_json TEXT NOT NULL DEFAULT '[]', error TEXT,
                  attempts BIGINT NOT NULL DEFAULT 0, created_at DOUBLE PRECISION NOT NULL,
                  started_at DOUBLE PRECISION, finished_at DOUBLE PRECISION, ask_batch BIGINT,
                  propose_seconds DOUBLE PRECISION);
              CREATE TABLE IF NOT EXISTS fits (
                  ask_batch BIGINT PRIMARY KEY, finished_trials BIGINT NOT NULL,
                  fit_json TEXT NOT NULL, created_at DOUBLE PRECISION NOT NULL);",
    },
    Migration {
        version: 2,
        name: "claims, leases, workers and the coordinator",
        sql: "ALTER TABLE trials ADD COLUMN worker_id TEXT;
              ALTER TABLE trials ADD COLUMN lease_until DOUBLE PRECISION;
              CREATE INDEX IF NOT EXISTS trials_by_state ON trials (state, number);
              CREATE TABLE IF NOT EXISTS workers (
                  worker_id TEXT PRIMARY KEY, host TEXT NOT NULL, pid BIGINT NOT NULL,
                  slots BIGINT NOT NULL, started_at DOUBLE PRECISION NOT NULL,
                  heartbeat_at DOUBLE PRECISION NOT NULL, left_at DOUBLE PRECISION);
              CREATE TABLE IF NOT EXISTS coordinator (
                  id BIGINT PRIMARY KEY CHECK (id = 1), worker_id TEXT NOT NULL,
                  since DOUBLE PRECISION NOT NULL, lease_until DOUBLE PRECISION NOT NULL);",
    },
    Migration {
        version: 3,
        name: "a trial's update budget, as its trainer reported it",
        sql: "ALTER TABLE trials ADD COLUMN max_updates BIGINT;",
    },
];

/// The table that records applied migrations (both backends).
pub(crate) const MIGRATIONS_TABLE: &str = "CREATE TABLE IF NOT EXISTS schema_migrations (
    version BIGINT PRIMARY KEY, name TEXT NOT NULL, applied_at DOUBLE PRECISION NOT NULL)";

/// The trial columns every backend selects, in [`RawTrial`]'s order.
pub(crate) const TRIAL_COLUMNS: &str = "number, phase, state, unit_json, params_json, seed, value, curve_json, error, \
    attempts, created_at, started_at, finished_at, ask_batch, propose_seconds, worker_id, max_updates";

/// Which phase of the study a trial belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// The Latin-hypercube initial design.
    Initial,
    /// Proposed by EGO.
    Ego,
}

/// A trial's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrialState {
    /// Created, not started (or requeued after a killed study).
    Queued,
    /// Its child process is running.
    Running,
    /// Finished with a value.
    Complete,
    /// Finished without a usable value (crash, NaN, timeout).
    Failed,
}

impl Phase {
    pub(crate) fn as_str(self) -> &'static str {
        match self {
            Phase::Initial => "initial",
            Phase::Ego => "ego",
        }
    }
}

impl TrialState {
    pub(crate) fn as_str(self) -> &'static str {
        match self {
            TrialState::Queued => "queued",
            TrialState::Running => "running",
            TrialState::Complete => "complete",
            TrialState::Failed => "failed",
        }
    }

    /// Whether the trial has finished (complete or failed).
    pub fn is_finished(self) -> bool {
        matches!(self, TrialState::Complete | TrialState::Failed)
    }
}

fn parse_phase(s: &str) -> Option<Phase> {
    match s {
        "initial" => Some(Phase::Initial),
        "ego" => Some(Phase::Ego),
        _ => None,
    }
}

fn parse_state(s: &str) -> Option<TrialState> {
    match s {
        "queued" => Some(TrialState::Queued),
        "running" => Some(TrialState::Running),
        "complete" => Some(TrialState::Complete),
        "failed" => Some(TrialState::Failed),
        _ => None,
    }
}

/// The study's identity, written once at creation.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyHeader {
    /// Name.
    pub name: String,
    /// The study spec as TOML (defaults filled in), for the record.
    pub config_toml: String,
    /// The checked search space.
    pub space: SearchSpace,
    /// The study seed.
    pub seed: u64,
    /// Objective direction.
    pub direction: Direction,
    /// Unix time of creation, seconds.
    pub created_at: f64,
}

/// A trial to be created.
#[derive(Debug, Clone, PartialEq)]
pub struct NewTrial {
    /// Phase.
    pub phase: Phase,
    /// Snapped unit-cube point.
    pub unit: Vec<f64>,
    /// Decoded parameter values.
    pub params: Vec<f64>,
    /// The trial's seed.
    pub seed: u64,
    /// The ask it came from (EGO trials).
    pub ask_batch: Option<u64>,
    /// Seconds the proposal took (EGO trials).
    pub propose_seconds: Option<f64>,
    /// Unix time of creation.
    pub created_at: f64,
}

/// A stored trial.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialRecord {
    /// Trial number (1-based, creation order).
    pub number: u64,
    /// Phase.
    pub phase: Phase,
    /// State.
    pub state: TrialState,
    /// Snapped unit-cube point.
    pub unit: Vec<f64>,
    /// Parameter values.
    pub params: Vec<f64>,
    /// Seed.
    pub seed: u64,
    /// Objective value (complete trials).
    pub value: Option<f64>,
    /// Learning curve as reported.
    pub curve: Vec<f64>,
    /// The budget of updates the trial ran under, as its trainer reported it (the trial
    /// protocol's `max_updates`); `None` for objectives that report none.
    pub max_updates: Option<u64>,
    /// Why it failed.
    pub error: Option<String>,
    /// Times it was started.
    pub attempts: u32,
    /// Creation time (unix s).
    pub created_at: f64,
    /// Last start time.
    pub started_at: Option<f64>,
    /// Finish time.
    pub finished_at: Option<f64>,
    /// The ask it came from.
    pub ask_batch: Option<u64>,
    /// Seconds the proposal took.
    pub propose_seconds: Option<f64>,
    /// The worker that holds (running) or last held it; `None` for single-machine studies.
    pub worker: Option<String>,
}

/// A trial row as read, before its text and JSON columns are parsed (shared by the backends).
pub(crate) struct RawTrial {
    pub number: i64,
    pub phase: String,
    pub state: String,
    pub unit: String,
    pub params: String,
    pub seed: i64,
    pub value: Option<f64>,
    pub curve: String,
    pub error: Option<String>,
    pub attempts: i64,
    pub created_at: f64,
    pub started_at: Option<f64>,
    pub finished_at: Option<f64>,
    pub ask_batch: Option<i64>,
    pub propose_seconds: Option<f64>,
    pub worker: Option<String>,
    pub max_updates: Option<i64>,
}

impl RawTrial {
    pub(crate) fn parse(self) -> Result<TrialRecord, StoreError> {
        Ok(TrialRecord {
            number: self.number as u64,
            phase: parse_phase(&self.phase)
                .ok_or(StoreError::UnknownValue { column: "phase", value: self.phase.clone() })?,
            state: parse_state(&self.state)
                .ok_or(StoreError::UnknownValue { column: "state", value: self.state.clone() })?,
            unit: from_json("unit_json", &self.unit)?,
            params: from_json("params_json", &self.params)?,
            seed: self.seed as u64,
            value: self.value,
            curve: from_json("curve_json", &self.curve)?,
            max_updates: self.max_updates.map(|m| m as u64),
            error: self.error,
            attempts: self.attempts as u32,
            created_at: self.created_at,
            started_at: self.started_at,
            finished_at: self.finished_at,
            ask_batch: self.ask_batch.map(|b| b as u64),
            propose_seconds: self.propose_seconds,
            worker: self.worker,
        })
    }
}

/// A worker process taking part in a study.
#[derive(Debug, Clone, PartialEq)]
pub struct WorkerInfo {
    /// Unique id (fences its writes).
    pub worker_id: String,
    /// Host name.
    pub host: String,
    /// Process id on that host.
    pub pid: u32,
    /// Trials it runs at once.
    pub slots: usize,
}

/// Who coordinates the study (proposes trials, reclaims expired leases).
#[derive(Debug, Clone, PartialEq)]
pub struct CoordinatorRecord {
    /// The coordinating worker.
    pub worker_id: String,
    /// Since when (unix s, the store's clock).
    pub since: f64,
}

/// What [`StudyStore::reclaim_expired`] did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Reclaimed {
    /// Trials put back in the queue for another attempt.
    pub requeued: Vec<u64>,
    /// Trials failed because they reached the attempt cap.
    pub failed: Vec<u64>,
}

/// The reason stored with a trial failed by [`StudyStore::reclaim_expired`].
pub fn lease_expired_reason(attempts: i64, worker: Option<&str>) -> String {
    format!("the lease of worker {} expired on attempt {attempts}, the cap: not retried", worker.unwrap_or("?"))
}

/// How a trial ended.
#[derive(Debug, Clone, PartialEq)]
pub enum TrialOutcome {
    /// With a value and a learning curve.
    Complete {
        /// Value.
        value: f64,
        /// Curve.
        curve: Vec<f64>,
        /// The update budget the trial reported, if any.
        max_updates: Option<u64>,
    },
    /// Without a usable value.
    Failed {
        /// The reason, as displayed.
        error: String,
    },
}

/// A stored GP fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitRecord {
    /// The ask it served.
    pub ask_batch: u64,
    /// Finished trials at the time.
    pub finished_trials: usize,
    /// The fit.
    pub fit: FitSummary,
    /// Unix time.
    pub created_at: f64,
}

/// Why a storage operation failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// SQLite reported an error.
    #[error("sqlite: {source}")]
    Sqlite {
        /// Cause.
        #[from]
        source: rusqlite::Error,
    },
    /// PostgreSQL reported an error (the message never holds the connection's password).
    #[error("postgres: {source}")]
    Postgres {
        /// Cause.
        #[from]
        source: ::postgres::Error,
    },
    /// A `--storage` value is neither a file path nor a usable `postgres://` URL.
    #[error("storage URL {redacted}: {reason}")]
    BadUrl {
        /// The URL with its password replaced by `***`.
        redacted: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// A study name cannot name a PostgreSQL schema.
    #[error("study name {name:?} is not usable as a PostgreSQL schema ({reason})")]
    BadStudyName {
        /// Name.
        name: String,
        /// Why.
        reason: &'static str,
    },
    /// A JSON column could not be (de)serialised.
    #[error("json column {column}: {source}")]
    Json {
        /// Column.
        column: &'static str,
        /// Cause.
        source: serde_json::Error,
    },
    /// A text column holds an unknown value.
    #[error("column {column} holds unknown value {value:?}")]
    UnknownValue {
        /// Column.
        column: &'static str,
        /// Value.
        value: String,
    },
    /// The store was written by a newer schema version.
    #[error("schema version {found}, this build reads up to {SCHEMA_VERSION}")]
    Version {
        /// Version found.
        found: i64,
    },
    /// The study was already created.
    #[error("the study is already created in this file")]
    AlreadyCreated,
    /// A trial number does not exist.
    #[error("no trial {number}")]
    NoSuchTrial {
        /// Number.
        number: u64,
    },
    /// Opening the file failed.
    #[error("opening {path}")]
    Open {
        /// File.
        path: PathBuf,
        /// Cause.
        source: Box<StoreError>,
    },
    /// Connecting to or migrating a PostgreSQL store failed.
    #[error("opening study {study:?} at {redacted}")]
    Connect {
        /// The URL with its password replaced by `***`.
        redacted: String,
        /// Study.
        study: String,
        /// Cause.
        source: Box<StoreError>,
    },
}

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
}

/// Where a study is stored, parsed from `--storage` (or `EGODRIVE_STORAGE`).
#[derive(Clone, PartialEq, Eq)]
pub enum StorageUrl {
    /// A SQLite file: a plain path or `sqlite://PATH`.
    Sqlite(PathBuf),
    /// A PostgreSQL server: `postgres://[user[:password]@]host[:port]/db[?…]`; the parts left
    /// out come from `PGHOST`, `PGPORT`, `PGUSER`, `PGPASSWORD`, `PGDATABASE`.
    Postgres(String),
}

impl std::fmt::Debug for StorageUrl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{self}")
    }
}

/// Displays the location with any password replaced by `***`.
impl std::fmt::Display for StorageUrl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StorageUrl::Sqlite(p) => write!(f, "{}", p.display()),
            StorageUrl::Postgres(url) => f.write_str(&redact_url(url)),
        }
    }
}

impl StorageUrl {
    /// Parses a `--storage` value.
    pub fn parse(s: &str) -> Self {
        if s.starts_with("postgres://") || s.starts_with("postgresql://") {
            StorageUrl::Postgres(s.to_owned())
        } else if let Some(path) = s.strip_prefix("sqlite://") {
            StorageUrl::Sqlite(PathBuf::from(path))
        } else {
            StorageUrl::Sqlite(PathBuf::from(s))
        }
    }

    /// `--storage` if given, else `EGODRIVE_STORAGE` if set.
    pub fn from_arg_or_env(arg: Option<&str>) -> Option<Self> {
        match arg {
            Some(s) => Some(Self::parse(s)),
            None => std::env::var("EGODRIVE_STORAGE").ok().filter(|s| !s.is_empty()).map(|s| Self::parse(&s)),
        }
    }

    /// Whether several machines can share it.
    pub fn is_shared(&self) -> bool {
        matches!(self, StorageUrl::Postgres(_))
    }
}

/// Replaces the password of a connection string with `***`: the `user:password@` part of a
/// URL, a `password=` query parameter, and a `password=` key of the key-value form. Use it for
/// every URL that is logged or displayed.
pub fn redact_url(url: &str) -> String {
    let mut out = url.to_owned();
    if let Some(scheme_end) = out.find("://") {
        let rest_start = scheme_end + 3;
        let authority_end = out[rest_start..].find(['/', '?', '#']).map(|i| rest_start + i).unwrap_or(out.len());
        if let Some(at) = out[rest_start..authority_end].rfind('@') {
            let userinfo = &out[rest_start..rest_start + at];
            if let Some(colon) = userinfo.find(':') {
                let from = rest_start + colon + 1;
                let to = rest_start + at;
                out.replace_range(from..to, "***");
            }
        }
    }
    // `password=…` in a query string or in the key-value form.
    let mut result = String::with_capacity(out.len());
    let mut rest = out.as_str();
    while let Some(i) = rest.to_ascii_lowercase().find("password=") {
        let boundary = i == 0 || matches!(rest.as_bytes()[i - 1], b'?' | b'&' | b' ' | b'\t');
        let value_start = i + "password=".len();
        result.push_str(&rest[..value_start]);
        rest = &rest[value_start..];
        if boundary {
            let end = if let Some(quoted) = rest.strip_prefix('\'') {
                quoted.find('\'').map(|j| j + 2).unwrap_or(rest.len())
            } else {
                rest.find(['&', ' ', '#']).unwrap_or(rest.len())
            };
            result.push_str("***");
            rest = &rest[end..];
        }
    }
    result.push_str(rest);
    result
}

/// Opens the store at `url`; `study` names the study in a PostgreSQL store (a SQLite file holds
/// one study and ignores it).
pub fn open_store(url: &StorageUrl, study: &str) -> Result<Box<dyn StudyStore + Send>, StoreError> {
    Ok(match url {
        StorageUrl::Sqlite(path) => Box::new(SqliteStore::open(path)?),
        StorageUrl::Postgres(u) => Box::new(postgres::PostgresStore::open(u, study)?),
    })
}

// Unix time now, seconds (the one clock helper).
pub(crate) use crate::clock::unix_now;

/// The SQLite store.
pub struct SqliteStore {
    conn: Connection,
}

pub(crate) fn json<T: Serialize>(column: &'static str, v: &T) -> Result<String, StoreError> {
    serde_json::to_string(v).map_err(|source| StoreError::Json { column, source })
}

pub(crate) fn from_json<T: for<'de> Deserialize<'de>>(column: &'static str, s: &str) -> Result<T, StoreError> {
    serde_json::from_str(s).map_err(|source| StoreError::Json { column, source })
}

/// How long an SQLite connection waits for another's lock.
const SQLITE_BUSY_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(30);

impl SqliteStore {
    /// Opens (creating if needed) the study file at `path`, applying missing migrations.
    pub fn open(path: &Path) -> Result<Self, StoreError> {
        // Two workers creating the same new file at once: switching it to WAL takes an
        // exclusive lock, and SQLite answers a concurrent opener's lock with SQLITE_BUSY at
        // once, without the busy handler (seen in CI: "database is locked" from `open`).
        // Opening is one transaction, so it is retried whole, for as long as the busy timeout.
        let deadline = std::time::Instant::now() + SQLITE_BUSY_TIMEOUT;
        loop {
            match Self::open_inner(path) {
                Err(StoreError::Sqlite { source: rusqlite::Error::SqliteFailure(e, _) })
                    if e.code == rusqlite::ErrorCode::DatabaseBusy && std::time::Instant::now() < deadline =>
                {
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
                r => return r.map_err(|e| StoreError::Open { path: path.to_path_buf(), source: Box::new(e) }),
            }
        }
    }

    fn open_inner(path: &Path) -> Result<Self, StoreError> {
        let mut conn = Connection::open(path)?;
        conn.busy_timeout(SQLITE_BUSY_TIMEOUT)?;
        conn.pragma_update(None, "journal_mode", "WAL")?;
        conn.pragma_update(None, "synchronous", "NORMAL")?;
        // One writer migrates; concurrent openers wait on the write lock (busy timeout).
        let tx = conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
        let legacy: i64 = tx.pragma_query_value(None, "user_version", |r| r.get(0))?;
        tx.execute_batch(MIGRATIONS_TABLE)?;
        let mut applied: i64 =
            tx.query_row("SELECT COALESCE(MAX(version), 0) FROM schema_migrations", [], |r| r.get(0))?;
        if applied == 0 && legacy >= 1 {
            // A file from before `schema_migrations`: its tables are migration 1.
            tx.execute(
                "INSERT INTO schema_migrations (version, name, applied_at) VALUES (1, ?1, ?2)",
                params![MIGRATIONS[0].name, unix_now()],
            )?;
            applied = 1;
        }
        if applied > SCHEMA_VERSION {
            return Err(StoreError::Version { found: applied });
        }
        for m in MIGRATIONS.iter().filter(|m| m.version > applied) {
            tx.execute_batch(m.sql)?;
            tx.execute(
                "INSERT INTO schema_migrations (version, name, applied_at) VALUES (?1, ?2, ?3)",
                params![m.version, m.name, unix_now()],
            )?;
        }
        tx.pragma_update(None, "user_version", SCHEMA_VERSION)?;
        tx.commit()?;
        Ok(SqliteStore { conn })
    }

    /// The schema versions applied to this file, in order.
    pub fn applied_migrations(&self) -> Result<Vec<i64>, StoreError> {
        let mut stmt = self.conn.prepare("SELECT version FROM schema_migrations ORDER BY version")?;
        let rows = stmt.query_map([], |r| r.get::<_, i64>(0))?;
        Ok(rows.collect::<Result<_, _>>()?)
    }

    fn insert(tx: &rusqlite::Transaction<'_>, t: &NewTrial) -> Result<u64, StoreError> {
        let number: i64 = tx.query_row("SELECT COALESCE(MAX(number), 0) + 1 FROM trials", [], |r| r.get(0))?;
        tx.execute(
            "INSERT INTO trials (number, phase, state, unit_json, params_json, seed, created_at, ask_batch, propose_seconds)
             VALUES (?1, ?2, 'queued', ?3, ?4, ?5, ?6, ?7, ?8)",
            params![
                number,
                t.phase.as_str(),
                json("unit_json", &t.unit)?,
                json("params_json", &t.params)?,
                t.seed as i64,
                t.created_at,
                t.ask_batch.map(|b| b as i64),
                t.propose_seconds
            ],
        )?;
        Ok(number as u64)
    }

    fn raw(r: &rusqlite::Row<'_>) -> rusqlite::Result<RawTrial> {
        Ok(RawTrial {
            number: r.get(0)?,
            phase: r.get(1)?,
            state: r.get(2)?,
            unit: r.get(3)?,
            params: r.get(4)?,
            seed: r.get(5)?,
            value: r.get(6)?,
            curve: r.get(7)?,
            error: r.get(8)?,
            attempts: r.get(9)?,
            created_at: r.get(10)?,
            started_at: r.get(11)?,
            finished_at: r.get(12)?,
            ask_batch: r.get(13)?,
            propose_seconds: r.get(14)?,
            worker: r.get(15)?,
            max_updates: r.get(16)?,
        })
    }
}

impl StudyStore for SqliteStore {
    fn header(&self) -> Result<Option<StudyHeader>, StoreError> {
        let row = self
            .conn
            .query_row("SELECT name, config_toml, space_json, seed, direction, created_at FROM study", [], |r| {
                Ok((
                    r.get::<_, String>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, i64>(3)?,
                    r.get::<_, String>(4)?,
                    r.get::<_, f64>(5)?,
                ))
            })
            .optional()?;
        let Some((name, config_toml, space, seed, direction, created_at)) = row else { return Ok(None) };
        header_from_row(name, config_toml, &space, seed, direction, created_at).map(Some)
    }

    fn create(&mut self, header: &StudyHeader, trials: &[NewTrial]) -> Result<(), StoreError> {
        let tx = self.conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
        let exists: i64 = tx.query_row("SELECT COUNT(*) FROM study", [], |r| r.get(0))?;
        if exists > 0 {
            return Err(StoreError::AlreadyCreated);
        }
        tx.execute(
            "INSERT INTO study (id, name, config_toml, space_json, seed, direction, created_at) VALUES (1, ?1, ?2, ?3, ?4, ?5, ?6)",
            params![
                header.name,
                header.config_toml,
                json("space_json", &header.space)?,
                header.seed as i64,
                direction_str(header.direction),
                header.created_at
            ],
        )?;
        for t in trials {
            Self::insert(&tx, t)?;
        }
        tx.commit()?;
        Ok(())
    }

    fn add_trials(&mut self, trials: &[NewTrial], fit: Option<&FitRecord>) -> Result<Vec<u64>, StoreError> {
        let tx = self.conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
        if let Some(f) = fit {
            tx.execute(
                "INSERT INTO fits (ask_batch, finished_trials, fit_json, created_at) VALUES (?1, ?2, ?3, ?4)",
                params![f.ask_batch as i64, f.finished_trials as i64, json("fit_json", &f.fit)?, f.created_at],
            )?;
        }
        let mut numbers = Vec::with_capacity(trials.len());
        for t in trials {
            numbers.push(Self::insert(&tx, t)?);
        }
        tx.commit()?;
        Ok(numbers)
    }

    fn start_trial(&mut self, number: u64, at: f64) -> Result<(), StoreError> {
        let n = self.conn.execute(
            "UPDATE trials SET state = 'running', attempts = attempts + 1, started_at = ?2, worker_id = NULL, lease_until = NULL
             WHERE number = ?1",
            params![number as i64, at],
        )?;
        if n == 0 {
            return Err(StoreError::NoSuchTrial { number });
        }
        Ok(())
    }

    fn finish_trial(&mut self, number: u64, outcome: &TrialOutcome, at: f64) -> Result<(), StoreError> {
        let n = match outcome {
            TrialOutcome::Complete { value, curve, max_updates } => self.conn.execute(
                "UPDATE trials SET state = 'complete', value = ?2, curve_json = ?3, error = NULL, finished_at = ?4,
                     max_updates = ?5 WHERE number = ?1",
                params![number as i64, value, json("curve_json", curve)?, at, max_updates.map(|m| m as i64)],
            )?,
            TrialOutcome::Failed { error } => self.conn.execute(
                "UPDATE trials SET state = 'failed', value = NULL, error = ?2, finished_at = ?3 WHERE number = ?1",
                params![number as i64, error, at],
            )?,
        };
        if n == 0 {
            return Err(StoreError::NoSuchTrial { number });
        }
        Ok(())
    }

    fn requeue_running(&mut self) -> Result<usize, StoreError> {
        Ok(self.conn.execute(
            "UPDATE trials SET state = 'queued', worker_id = NULL, lease_until = NULL WHERE state = 'running'",
            [],
        )?)
    }

    fn trials(&self) -> Result<Vec<TrialRecord>, StoreError> {
        let mut stmt = self.conn.prepare(&format!("SELECT {TRIAL_COLUMNS} FROM trials ORDER BY number"))?;
        let rows = stmt.query_map([], Self::raw)?;
        let mut out = Vec::new();
        for row in rows {
            out.push(row?.parse()?);
        }
        Ok(out)
    }

    fn fits(&self) -> Result<Vec<FitRecord>, StoreError> {
        let mut stmt = self
            .conn
            .prepare("SELECT ask_batch, finished_trials, fit_json, created_at FROM fits ORDER BY ask_batch")?;
        let rows = stmt.query_map([], |r| {
            Ok((r.get::<_, i64>(0)?, r.get::<_, i64>(1)?, r.get::<_, String>(2)?, r.get::<_, f64>(3)?))
        })?;
        let mut out = Vec::new();
        for row in rows {
            let (b, f, j, c) = row?;
            out.push(FitRecord {
                ask_batch: b as u64,
                finished_trials: f as usize,
                fit: from_json("fit_json", &j)?,
                created_at: c,
            });
        }
        Ok(out)
    }

    fn register_worker(&mut self, w: &WorkerInfo) -> Result<(), StoreError> {
        let now = unix_now();
        self.conn.execute(
            "INSERT INTO workers (worker_id, host, pid, slots, started_at, heartbeat_at) VALUES (?1, ?2, ?3, ?4, ?5, ?5)
             ON CONFLICT (worker_id) DO UPDATE SET host = excluded.host, pid = excluded.pid, slots = excluded.slots,
                 heartbeat_at = excluded.heartbeat_at, left_at = NULL",
            params![w.worker_id, w.host, w.pid as i64, w.slots as i64, now],
        )?;
        Ok(())
    }

    fn worker_left(&mut self, worker_id: &str) -> Result<(), StoreError> {
        self.conn.execute("UPDATE workers SET left_at = ?2 WHERE worker_id = ?1", params![worker_id, unix_now()])?;
        Ok(())
    }

    fn live_slots(&self, within_s: f64) -> Result<usize, StoreError> {
        let n: i64 = self.conn.query_row(
            "SELECT COALESCE(SUM(slots), 0) FROM workers WHERE left_at IS NULL AND heartbeat_at >= ?1",
            params![unix_now() - within_s],
            |r| r.get(0),
        )?;
        Ok(n.max(0) as usize)
    }

    fn claim_next(&mut self, worker_id: &str, lease_s: f64) -> Result<Option<TrialRecord>, StoreError> {
        let now = unix_now();
        let tx = self.conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
        let number: Option<i64> = tx
            .query_row("SELECT number FROM trials WHERE state = 'queued' ORDER BY number LIMIT 1", [], |r| r.get(0))
            .optional()?;
        let Some(number) = number else { return Ok(None) };
        tx.execute(
            "UPDATE trials SET state = 'running', attempts = attempts + 1, started_at = ?2, worker_id = ?3,
                 lease_until = ?4 WHERE number = ?1",
            params![number, now, worker_id, now + lease_s],
        )?;
        let raw =
            tx.query_row(&format!("SELECT {TRIAL_COLUMNS} FROM trials WHERE number = ?1"), [number], Self::raw)?;
        tx.commit()?;
        Ok(Some(raw.parse()?))
    }

    fn heartbeat(&mut self, worker_id: &str, running: &[u64], lease_s: f64) -> Result<Vec<u64>, StoreError> {
        let now = unix_now();
        let tx = self.conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
        tx.execute("UPDATE workers SET heartbeat_at = ?2 WHERE worker_id = ?1", params![worker_id, now])?;
        tx.execute(
            "UPDATE coordinator SET lease_until = ?2 WHERE id = 1 AND worker_id = ?1",
            params![worker_id, now + lease_s],
        )?;
        let mut held = Vec::with_capacity(running.len());
        for &n in running {
            let k = tx.execute(
                "UPDATE trials SET lease_until = ?3 WHERE number = ?1 AND worker_id = ?2 AND state = 'running'",
                params![n as i64, worker_id, now + lease_s],
            )?;
            if k == 1 {
                held.push(n);
            }
        }
        tx.commit()?;
        Ok(held)
    }

    fn finish_claimed(&mut self, number: u64, worker_id: &str, outcome: &TrialOutcome) -> Result<bool, StoreError> {
        let now = unix_now();
        let n = match outcome {
            TrialOutcome::Complete { value, curve, max_updates } => self.conn.execute(
                "UPDATE trials SET state = 'complete', value = ?3, curve_json = ?4, error = NULL, finished_at = ?5,
                     lease_until = NULL, max_updates = ?6 WHERE number = ?1 AND worker_id = ?2 AND state = 'running'",
                params![
                    number as i64,
                    worker_id,
                    value,
                    json("curve_json", curve)?,
                    now,
                    max_updates.map(|m| m as i64)
                ],
            )?,
            TrialOutcome::Failed { error } => self.conn.execute(
                "UPDATE trials SET state = 'failed', value = NULL, error = ?3, finished_at = ?4, lease_until = NULL
                 WHERE number = ?1 AND worker_id = ?2 AND state = 'running'",
                params![number as i64, worker_id, error, now],
            )?,
        };
        Ok(n == 1)
    }

    fn reclaim_expired(&mut self, max_attempts: u32) -> Result<Reclaimed, StoreError> {
        let now = unix_now();
        let tx = self.conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
        let expired: Vec<(i64, i64, Option<String>)> = {
            let mut stmt = tx.prepare(
                "SELECT number, attempts, worker_id FROM trials
                 WHERE state = 'running' AND lease_until IS NOT NULL AND lease_until < ?1 ORDER BY number",
            )?;
            let rows = stmt.query_map([now], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?;
            rows.collect::<Result<_, _>>()?
        };
        let mut out = Reclaimed::default();
        for (number, attempts, worker) in expired {
            if attempts >= i64::from(max_attempts) {
                tx.execute(
                    "UPDATE trials SET state = 'failed', error = ?2, finished_at = ?3, lease_until = NULL WHERE number = ?1",
                    params![number, lease_expired_reason(attempts, worker.as_deref()), now],
                )?;
                out.failed.push(number as u64);
            } else {
                tx.execute(
                    "UPDATE trials SET state = 'queued', worker_id = NULL, lease_until = NULL WHERE number = ?1",
                    [number],
                )?;
                out.requeued.push(number as u64);
            }
        }
        tx.commit()?;
        Ok(out)
    }

    fn try_coordinate(&mut self, worker_id: &str, lease_s: f64) -> Result<bool, StoreError> {
        let now = unix_now();
        let n = self.conn.execute(
            "INSERT INTO coordinator (id, worker_id, since, lease_until) VALUES (1, ?1, ?2, ?3)
             ON CONFLICT (id) DO UPDATE SET
                 since = CASE WHEN coordinator.worker_id = excluded.worker_id THEN coordinator.since ELSE excluded.since END,
                 worker_id = excluded.worker_id, lease_until = excluded.lease_until
             WHERE coordinator.worker_id = excluded.worker_id OR coordinator.lease_until < ?2",
            params![worker_id, now, now + lease_s],
        )?;
        Ok(n == 1)
    }

    fn release_coordinator(&mut self, worker_id: &str) -> Result<(), StoreError> {
        self.conn
            .execute("UPDATE coordinator SET lease_until = 0 WHERE id = 1 AND worker_id = ?1", params![worker_id])?;
        Ok(())
    }

    fn coordinator(&self) -> Result<Option<CoordinatorRecord>, StoreError> {
        Ok(self
            .conn
            .query_row("SELECT worker_id, since FROM coordinator WHERE id = 1", [], |r| {
                Ok(CoordinatorRecord { worker_id: r.get(0)?, since: r.get(1)? })
            })
            .optional()?)
    }
}

pub(crate) fn direction_str(d: Direction) -> &'static str {
    match d {
        Direction::Minimize => "minimize",
        Direction::Maximize => "maximize",
    }
}

pub(crate) fn header_from_row(
    name: String,
    config_toml: String,
    space: &str,
    seed: i64,
    direction: String,
    created_at: f64,
) -> Result<StudyHeader, StoreError> {
    let direction = match direction.as_str() {
        "minimize" => Direction::Minimize,
        "maximize" => Direction::Maximize,
        _ => return Err(StoreError::UnknownValue { column: "direction", value: direction }),
    };
    Ok(StudyHeader {
        name,
        config_toml,
        space: from_json("space_json", space)?,
        seed: seed as u64,
        direction,
        created_at,
    })
}

/// Writes trials as CSV: one row per trial, one column per parameter.
pub fn write_csv<W: std::io::Write>(out: &mut W, space: &SearchSpace, trials: &[TrialRecord]) -> std::io::Result<()> {
    let names: Vec<&str> = space.parameters().iter().map(|p| p.name.as_str()).collect();
    writeln!(
        out,
        "number,phase,state,value,{},seed,attempts,started_at,finished_at,duration_s,curve_len,error",
        names.join(",")
    )?;
    for t in trials {
        let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
        let duration = match (t.started_at, t.finished_at) {
            (Some(s), Some(f)) => Some(f - s),
            _ => None,
        };
        let params: Vec<String> = t.params.iter().map(|v| v.to_string()).collect();
        let error = t.error.as_deref().unwrap_or("").replace('"', "\"\"");
        writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},\"{}\"",
            t.number,
            t.phase.as_str(),
            t.state.as_str(),
            opt(t.value),
            params.join(","),
            t.seed,
            t.attempts,
            opt(t.started_at),
            opt(t.finished_at),
            opt(duration),
            t.curve.len(),
            error
        )?;
    }
    Ok(())
}

/// The conformance suite every [`StudyStore`] must pass; each backend's tests call it.
#[cfg(test)]
pub(crate) mod conformance {
    use super::*;
    use crate::space::SearchSpaceSpec;

    fn header() -> StudyHeader {
        StudyHeader {
            name: "t".into(),
            config_toml: "x = 1".into(),
            space: SearchSpaceSpec::paper().check().expect("valid"),
            seed: 42,
            direction: Direction::Maximize,
            created_at: 1.0,
        }
    }

    fn trial(phase: Phase, k: f64) -> NewTrial {
        NewTrial {
            phase,
            unit: vec![k / 10.0; 6],
            params: vec![k; 6],
            seed: k as u64,
            ask_batch: None,
            propose_seconds: None,
            created_at: k,
        }
    }

    pub fn round_trips_header_trials_and_fits<S: StudyStore>(store: &mut S) {
        assert!(store.header().expect("reads").is_none());
        store.create(&header(), &[trial(Phase::Initial, 1.0), trial(Phase::Initial, 2.0)]).expect("creates");
        assert_eq!(store.header().expect("reads"), Some(header()));
        assert!(matches!(store.create(&header(), &[]), Err(StoreError::AlreadyCreated)));
        store.start_trial(1, 5.0).expect("starts");
        store
            .finish_trial(1, &TrialOutcome::Complete { value: 3.5, curve: vec![1.0, 3.5], max_updates: Some(300) }, 6.0)
            .expect("finishes");
        store.start_trial(2, 5.0).expect("starts");
        store.finish_trial(2, &TrialOutcome::Failed { error: "NaN".into() }, 7.0).expect("finishes");
        let fit = FitRecord {
            ask_batch: 1,
            finished_trials: 2,
            fit: FitSummary {
                points: 1,
                hyperparameters: crate::gp::GpHyperparameters { theta: vec![1.0; 6], nugget: 1e-3 },
                process_variance: 1.0,
                nlml: -3.0,
                loo_r2: 0.5,
                jitter: 0.0,
                fit_seconds: 0.1,
            },
            created_at: 8.0,
        };
        let mut t3 = trial(Phase::Ego, 3.0);
        t3.ask_batch = Some(1);
        assert_eq!(store.add_trials(&[t3], Some(&fit)).expect("adds"), vec![3]);
        let trials = store.trials().expect("reads");
        assert_eq!(trials.len(), 3);
        assert_eq!(
            (trials[0].state, trials[0].value, trials[0].curve.clone(), trials[0].max_updates),
            (TrialState::Complete, Some(3.5), vec![1.0, 3.5], Some(300))
        );
        assert_eq!((trials[1].state, trials[1].error.as_deref()), (TrialState::Failed, Some("NaN")));
        assert_eq!((trials[2].state, trials[2].phase, trials[2].ask_batch), (TrialState::Queued, Phase::Ego, Some(1)));
        assert_eq!(store.fits().expect("reads"), vec![fit]);
        assert!(matches!(store.start_trial(99, 1.0), Err(StoreError::NoSuchTrial { number: 99 })));
    }

    pub fn requeues_running_trials<S: StudyStore>(store: &mut S) {
        store.create(&header(), &[trial(Phase::Initial, 1.0), trial(Phase::Initial, 2.0)]).expect("creates");
        store.start_trial(1, 1.0).expect("starts");
        store.start_trial(2, 1.0).expect("starts");
        store
            .finish_trial(2, &TrialOutcome::Complete { value: 1.0, curve: vec![], max_updates: None }, 2.0)
            .expect("finishes");
        assert_eq!(store.requeue_running().expect("requeues"), 1);
        let t = store.trials().expect("reads");
        assert_eq!((t[0].state, t[0].attempts), (TrialState::Queued, 1));
        assert_eq!(t[1].state, TrialState::Complete);
    }

    fn outcome(v: f64) -> TrialOutcome {
        TrialOutcome::Complete { value: v, curve: vec![v], max_updates: None }
    }

    /// Claims hand each queued trial to one worker, in number order; results are fenced by
    /// worker id; heartbeats renew only the trials the worker holds.
    pub fn claims_are_exclusive_and_fenced<S: StudyStore>(store: &mut S) {
        store.create(&header(), &[trial(Phase::Initial, 1.0), trial(Phase::Initial, 2.0)]).expect("creates");
        let a = store.claim_next("a", 30.0).expect("claims").expect("a trial");
        assert_eq!((a.number, a.state, a.attempts, a.worker.as_deref()), (1, TrialState::Running, 1, Some("a")));
        let b = store.claim_next("b", 30.0).expect("claims").expect("a trial");
        assert_eq!(b.number, 2);
        assert!(store.claim_next("c", 30.0).expect("claims").is_none());
        assert_eq!(store.heartbeat("b", &[1, 2], 30.0).expect("beats"), vec![2]);
        assert!(!store.finish_claimed(1, "b", &outcome(9.0)).expect("fenced"), "b finished a's trial");
        assert!(store.finish_claimed(1, "a", &outcome(1.5)).expect("finishes"));
        assert!(!store.finish_claimed(1, "a", &outcome(2.5)).expect("fenced"), "finished twice");
        assert!(store.finish_claimed(2, "b", &TrialOutcome::Failed { error: "boom".into() }).expect("finishes"));
        let t = store.trials().expect("reads");
        assert_eq!((t[0].state, t[0].value, t[0].worker.as_deref()), (TrialState::Complete, Some(1.5), Some("a")));
        assert_eq!((t[1].state, t[1].error.as_deref()), (TrialState::Failed, Some("boom")));
        assert!(store.reclaim_expired(3).expect("reclaims") == Reclaimed::default());
    }

    /// An expired lease is requeued (and the old holder fenced off) until the attempt cap,
    /// then the trial fails with the reason.
    pub fn expired_leases_are_retried_up_to_the_cap<S: StudyStore>(store: &mut S) {
        store.create(&header(), &[trial(Phase::Initial, 1.0)]).expect("creates");
        assert_eq!(store.claim_next("a", 0.05).expect("claims").map(|t| t.number), Some(1));
        assert_eq!(store.reclaim_expired(2).expect("reclaims"), Reclaimed::default(), "reclaimed a live lease");
        std::thread::sleep(std::time::Duration::from_millis(120));
        assert_eq!(store.reclaim_expired(2).expect("reclaims").requeued, vec![1]);
        assert!(!store.finish_claimed(1, "a", &outcome(1.0)).expect("fenced"), "the expired holder wrote");
        assert_eq!(store.heartbeat("a", &[1], 30.0).expect("beats"), Vec::<u64>::new());
        let again = store.claim_next("b", 0.05).expect("claims").expect("requeued");
        assert_eq!((again.number, again.attempts, again.worker.as_deref()), (1, 2, Some("b")));
        std::thread::sleep(std::time::Duration::from_millis(120));
        assert_eq!(store.reclaim_expired(2).expect("reclaims").failed, vec![1]);
        let t = &store.trials().expect("reads")[0];
        assert_eq!((t.state, t.attempts), (TrialState::Failed, 2));
        assert!(t.error.as_deref().is_some_and(|e| e.contains("lease of worker b expired on attempt 2")), "{t:?}");
        assert!(store.claim_next("c", 1.0).expect("claims").is_none());
    }

    /// Two connections to one store: one coordinator at a time, handed over on release.
    pub fn one_coordinator_at_a_time<S: StudyStore>(a: &mut S, b: &mut S) {
        assert!(a.try_coordinate("a", 30.0).expect("tries"));
        assert!(a.try_coordinate("a", 30.0).expect("tries"), "the holder keeps the role");
        assert!(!b.try_coordinate("b", 30.0).expect("tries"));
        assert_eq!(b.coordinator().expect("reads").map(|c| c.worker_id), Some("a".into()));
        a.release_coordinator("a").expect("releases");
        assert!(b.try_coordinate("b", 30.0).expect("tries"));
        assert!(!a.try_coordinate("a", 30.0).expect("tries"));
        assert_eq!(a.coordinator().expect("reads").map(|c| c.worker_id), Some("b".into()));
    }

    /// Live slots count the workers that beat recently and have not left.
    pub fn live_slots_count_registered_workers<S: StudyStore>(store: &mut S) {
        let w = |id: &str, slots| WorkerInfo { worker_id: id.into(), host: "h".into(), pid: 1, slots };
        store.register_worker(&w("a", 2)).expect("registers");
        store.register_worker(&w("b", 3)).expect("registers");
        assert_eq!(store.live_slots(60.0).expect("counts"), 5);
        store.worker_left("a").expect("leaves");
        assert_eq!(store.live_slots(60.0).expect("counts"), 3);
        store.heartbeat("b", &[], 30.0).expect("beats");
        assert_eq!(store.live_slots(60.0).expect("counts"), 3);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store() -> (tempfile::TempDir, SqliteStore) {
        let dir = tempfile::tempdir().expect("tempdir");
        let s = SqliteStore::open(&dir.path().join("study.sqlite")).expect("opens");
        (dir, s)
    }

    #[test]
    fn sqlite_round_trips_header_trials_and_fits() {
        let (_d, mut s) = store();
        conformance::round_trips_header_trials_and_fits(&mut s);
    }

    #[test]
    fn sqlite_requeues_running_trials() {
        let (_d, mut s) = store();
        conformance::requeues_running_trials(&mut s);
    }

    #[test]
    fn sqlite_claims_are_exclusive_and_fenced() {
        let (_d, mut s) = store();
        conformance::claims_are_exclusive_and_fenced(&mut s);
    }

    #[test]
    fn sqlite_expired_leases_are_retried_up_to_the_cap() {
        let (_d, mut s) = store();
        conformance::expired_leases_are_retried_up_to_the_cap(&mut s);
    }

    #[test]
    fn sqlite_has_one_coordinator_at_a_time() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("c.sqlite");
        let mut a = SqliteStore::open(&path).expect("opens");
        let mut b = SqliteStore::open(&path).expect("opens");
        conformance::one_coordinator_at_a_time(&mut a, &mut b);
    }

    #[test]
    fn sqlite_live_slots_count_registered_workers() {
        let (_d, mut s) = store();
        conformance::live_slots_count_registered_workers(&mut s);
    }

    /// A file written before `schema_migrations` (schema 1, `user_version = 1`) opens: its
    /// trials are kept and migrations 2 and 3 are applied.
    #[test]
    fn a_schema_1_file_is_migrated_in_place() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("old.sqlite");
        {
            let c = Connection::open(&path).expect("opens");
            c.execute_batch(
                "CREATE TABLE study (id INTEGER PRIMARY KEY CHECK (id = 1), name TEXT NOT NULL, config_toml TEXT NOT NULL,
                     space_json TEXT NOT NULL, seed INTEGER NOT NULL, direction TEXT NOT NULL, created_at REAL NOT NULL);
                 CREATE TABLE trials (number INTEGER PRIMARY KEY, phase TEXT NOT NULL, state TEXT NOT NULL,
                     unit_json TEXT NOT NULL, params_json TEXT NOT NULL, seed INTEGER NOT NULL, value REAL,
                     curve_json TEXT NOT NULL DEFAULT '[]', error TEXT, attempts INTEGER NOT NULL DEFAULT 0,
                     created_at REAL NOT NULL, started_at REAL, finished_at REAL, ask_batch INTEGER, propose_seconds REAL);
                 CREATE TABLE fits (ask_batch INTEGER PRIMARY KEY, finished_trials INTEGER NOT NULL,
                     fit_json TEXT NOT NULL, created_at REAL NOT NULL);
                 INSERT INTO trials (phase, state, unit_json, params_json, seed, value, created_at)
                     VALUES ('initial', 'complete', '[0.5]', '[1.0]', 3, 2.5, 1.0);
                 PRAGMA user_version = 1;",
            )
            .expect("writes a schema-1 file");
        }
        let mut s = SqliteStore::open(&path).expect("migrates");
        assert_eq!(s.applied_migrations().expect("reads"), vec![1, 2, 3]);
        let t = s.trials().expect("reads");
        assert_eq!((t.len(), t[0].value, t[0].worker.clone(), t[0].max_updates), (1, Some(2.5), None, None));
        s.register_worker(&WorkerInfo { worker_id: "w".into(), host: "h".into(), pid: 1, slots: 1 })
            .expect("new table");
        drop(s);
        assert_eq!(SqliteStore::open(&path).expect("reopens").applied_migrations().expect("reads"), vec![1, 2, 3]);
    }

    #[test]
    fn a_store_from_a_newer_build_is_refused() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("new.sqlite");
        drop(SqliteStore::open(&path).expect("opens"));
        Connection::open(&path)
            .expect("opens")
            .execute("INSERT INTO schema_migrations (version, name, applied_at) VALUES (99, 'future', 0)", [])
            .expect("writes");
        match SqliteStore::open(&path) {
            Err(StoreError::Open { source, .. }) => assert!(matches!(*source, StoreError::Version { found: 99 })),
            other => panic!("expected a version error, got {:?}", other.err()),
        }
    }

    #[test]
    fn passwords_are_redacted_from_every_url_form() {
        assert_eq!(
            redact_url("postgres://alice:s3cr%40t@db.example:5432/hpo"),
            "postgres://alice:***@db.example:5432/hpo"
        );
        assert_eq!(redact_url("postgresql://alice@db/hpo"), "postgresql://alice@db/hpo");
        assert_eq!(
            redact_url("postgres://db/hpo?user=a&password=s3cret&sslmode=disable"),
            "postgres://db/hpo?user=a&password=***&sslmode=disable"
        );
        assert_eq!(redact_url("host=db user=a password=s3cret dbname=hpo"), "host=db user=a password=*** dbname=hpo");
        assert_eq!(redact_url("host=db password='s3 cret' dbname=hpo"), "host=db password=*** dbname=hpo");
        assert_eq!(redact_url("postgres://a:p@ss:w@rd@h/db"), "postgres://a:***@h/db");
        let url = StorageUrl::parse("postgres://alice:s3cret@db/hpo");
        assert!(url.is_shared());
        assert_eq!(
            (url.to_string(), format!("{url:?}")),
            ("postgres://alice:***@db/hpo".into(), "postgres://alice:***@db/hpo".into())
        );
        assert_eq!(StorageUrl::parse("runs/s.sqlite"), StorageUrl::Sqlite("runs/s.sqlite".into()));
        assert_eq!(StorageUrl::parse("sqlite:///tmp/s.sqlite"), StorageUrl::Sqlite("/tmp/s.sqlite".into()));
    }

    #[test]
    fn sqlite_file_uses_wal_and_survives_reopening() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("s.sqlite");
        {
            let mut s = SqliteStore::open(&path).expect("opens");
            conformance::requeues_running_trials(&mut s);
        }
        let s = SqliteStore::open(&path).expect("reopens");
        let mode: String = s.conn.pragma_query_value(None, "journal_mode", |r| r.get(0)).expect("pragma");
        assert_eq!(mode, "wal");
        assert_eq!(s.trials().expect("reads").len(), 2);
    }
}
