//! Study storage: one trait, [`StudyStore`], and its SQLite implementation, [`SqliteStore`]
//! (one file per study, WAL journal, so a killed study loses at most the trials that were
//! running and resumes from the file).
//!
//! The file holds the study header (name, the study file as given, the checked space, seed,
//! direction), every trial (phase, state, unit point, parameter values, seed, value, learning
//! curve, error, attempts, timings, the batch it was asked in) and every GP fit behind a
//! proposal (hyperparameters, LOO R², timings), which is what the report (issue #6) reads.

use crate::engine::{Direction, FitSummary};
use crate::space::SearchSpace;
use rusqlite::{Connection, OptionalExtension, params};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Schema version written to `PRAGMA user_version`.
pub const SCHEMA_VERSION: i64 = 1;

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
    fn as_str(self) -> &'static str {
        match self {
            Phase::Initial => "initial",
            Phase::Ego => "ego",
        }
    }
}

impl TrialState {
    fn as_str(self) -> &'static str {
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
    /// The file was written by another schema version.
    #[error("schema version {found}, this build reads {SCHEMA_VERSION}")]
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
}

/// The SQLite store.
pub struct SqliteStore {
    conn: Connection,
}

fn json<T: Serialize>(column: &'static str, v: &T) -> Result<String, StoreError> {
    serde_json::to_string(v).map_err(|source| StoreError::Json { column, source })
}

fn from_json<T: for<'de> Deserialize<'de>>(column: &'static str, s: &str) -> Result<T, StoreError> {
    serde_json::from_str(s).map_err(|source| StoreError::Json { column, source })
}

impl SqliteStore {
    /// Opens (creating if needed) the study file at `path`.
    pub fn open(path: &Path) -> Result<Self, StoreError> {
        Self::open_inner(path).map_err(|e| StoreError::Open { path: path.to_path_buf(), source: Box::new(e) })
    }

    fn open_inner(path: &Path) -> Result<Self, StoreError> {
        let conn = Connection::open(path)?;
        conn.busy_timeout(std::time::Duration::from_secs(10))?;
        conn.pragma_update(None, "journal_mode", "WAL")?;
        conn.pragma_update(None, "synchronous", "NORMAL")?;
        let version: i64 = conn.pragma_query_value(None, "user_version", |r| r.get(0))?;
        if version == 0 {
            conn.execute_batch(
                "BEGIN;
                 CREATE TABLE IF NOT EXISTS study (
                     id INTEGER PRIMARY KEY CHECK (id = 1),
                     name TEXT NOT NULL, config_toml TEXT NOT NULL, space_json TEXT NOT NULL,
                     seed INTEGER NOT NULL, direction TEXT NOT NULL, created_at REAL NOT NULL);
                 CREATE TABLE IF NOT EXISTS trials (
                     number INTEGER PRIMARY KEY, phase TEXT NOT NULL, state TEXT NOT NULL,
                     unit_json TEXT NOT NULL, params_json TEXT NOT NULL, seed INTEGER NOT NULL,
                     value REAL, curve_json TEXT NOT NULL DEFAULT '[]', error TEXT,
                     attempts INTEGER NOT NULL DEFAULT 0, created_at REAL NOT NULL,
                     started_at REAL, finished_at REAL, ask_batch INTEGER, propose_seconds REAL);
                 CREATE TABLE IF NOT EXISTS fits (
                     ask_batch INTEGER PRIMARY KEY, finished_trials INTEGER NOT NULL,
                     fit_json TEXT NOT NULL, created_at REAL NOT NULL);
                 PRAGMA user_version = 1;
                 COMMIT;",
            )?;
        } else if version != SCHEMA_VERSION {
            return Err(StoreError::Version { found: version });
        }
        Ok(SqliteStore { conn })
    }

    fn insert(tx: &rusqlite::Transaction<'_>, t: &NewTrial) -> Result<u64, StoreError> {
        tx.execute(
            "INSERT INTO trials (phase, state, unit_json, params_json, seed, created_at, ask_batch, propose_seconds)
             VALUES (?1, 'queued', ?2, ?3, ?4, ?5, ?6, ?7)",
            params![
                t.phase.as_str(),
                json("unit_json", &t.unit)?,
                json("params_json", &t.params)?,
                t.seed as i64,
                t.created_at,
                t.ask_batch.map(|b| b as i64),
                t.propose_seconds
            ],
        )?;
        Ok(tx.last_insert_rowid() as u64)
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
        let direction = match direction.as_str() {
            "minimize" => Direction::Minimize,
            "maximize" => Direction::Maximize,
            _ => return Err(StoreError::UnknownValue { column: "direction", value: direction }),
        };
        Ok(Some(StudyHeader {
            name,
            config_toml,
            space: from_json("space_json", &space)?,
            seed: seed as u64,
            direction,
            created_at,
        }))
    }

    fn create(&mut self, header: &StudyHeader, trials: &[NewTrial]) -> Result<(), StoreError> {
        let tx = self.conn.transaction()?;
        let exists: i64 = tx.query_row("SELECT COUNT(*) FROM study", [], |r| r.get(0))?;
        if exists > 0 {
            return Err(StoreError::AlreadyCreated);
        }
        let direction = match header.direction {
            Direction::Minimize => "minimize",
            Direction::Maximize => "maximize",
        };
        tx.execute(
            "INSERT INTO study (id, name, config_toml, space_json, seed, direction, created_at) VALUES (1, ?1, ?2, ?3, ?4, ?5, ?6)",
            params![header.name, header.config_toml, json("space_json", &header.space)?, header.seed as i64, direction, header.created_at],
        )?;
        for t in trials {
            Self::insert(&tx, t)?;
        }
        tx.commit()?;
        Ok(())
    }

    fn add_trials(&mut self, trials: &[NewTrial], fit: Option<&FitRecord>) -> Result<Vec<u64>, StoreError> {
        let tx = self.conn.transaction()?;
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
            "UPDATE trials SET state = 'running', attempts = attempts + 1, started_at = ?2 WHERE number = ?1",
            params![number as i64, at],
        )?;
        if n == 0 {
            return Err(StoreError::NoSuchTrial { number });
        }
        Ok(())
    }

    fn finish_trial(&mut self, number: u64, outcome: &TrialOutcome, at: f64) -> Result<(), StoreError> {
        let n = match outcome {
            TrialOutcome::Complete { value, curve } => self.conn.execute(
                "UPDATE trials SET state = 'complete', value = ?2, curve_json = ?3, error = NULL, finished_at = ?4 WHERE number = ?1",
                params![number as i64, value, json("curve_json", curve)?, at],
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
        Ok(self.conn.execute("UPDATE trials SET state = 'queued' WHERE state = 'running'", [])?)
    }

    fn trials(&self) -> Result<Vec<TrialRecord>, StoreError> {
        let mut stmt = self.conn.prepare(
            "SELECT number, phase, state, unit_json, params_json, seed, value, curve_json, error, attempts,
                    created_at, started_at, finished_at, ask_batch, propose_seconds FROM trials ORDER BY number",
        )?;
        let rows = stmt.query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, String>(1)?,
                r.get::<_, String>(2)?,
                r.get::<_, String>(3)?,
                r.get::<_, String>(4)?,
                r.get::<_, i64>(5)?,
                r.get::<_, Option<f64>>(6)?,
                r.get::<_, String>(7)?,
                r.get::<_, Option<String>>(8)?,
                r.get::<_, i64>(9)?,
                r.get::<_, f64>(10)?,
                r.get::<_, Option<f64>>(11)?,
                r.get::<_, Option<f64>>(12)?,
                r.get::<_, Option<i64>>(13)?,
                r.get::<_, Option<f64>>(14)?,
            ))
        })?;
        let mut out = Vec::new();
        for row in rows {
            let (
                number,
                phase,
                state,
                unit,
                params,
                seed,
                value,
                curve,
                error,
                attempts,
                created,
                started,
                finished,
                batch,
                prop,
            ) = row?;
            out.push(TrialRecord {
                number: number as u64,
                phase: parse_phase(&phase).ok_or(StoreError::UnknownValue { column: "phase", value: phase.clone() })?,
                state: parse_state(&state).ok_or(StoreError::UnknownValue { column: "state", value: state.clone() })?,
                unit: from_json("unit_json", &unit)?,
                params: from_json("params_json", &params)?,
                seed: seed as u64,
                value,
                curve: from_json("curve_json", &curve)?,
                error,
                attempts: attempts as u32,
                created_at: created,
                started_at: started,
                finished_at: finished,
                ask_batch: batch.map(|b| b as u64),
                propose_seconds: prop,
            });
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
        store.finish_trial(1, &TrialOutcome::Complete { value: 3.5, curve: vec![1.0, 3.5] }, 6.0).expect("finishes");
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
            (trials[0].state, trials[0].value, trials[0].curve.clone()),
            (TrialState::Complete, Some(3.5), vec![1.0, 3.5])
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
        store.finish_trial(2, &TrialOutcome::Complete { value: 1.0, curve: vec![] }, 2.0).expect("finishes");
        assert_eq!(store.requeue_running().expect("requeues"), 1);
        let t = store.trials().expect("reads");
        assert_eq!((t[0].state, t[0].attempts), (TrialState::Queued, 1));
        assert_eq!(t[1].state, TrialState::Complete);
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
