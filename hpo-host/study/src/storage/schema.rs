//! The schema every backend runs: the versioned [`MIGRATIONS`], written in the SQL subset both
//! SQLite and PostgreSQL accept, and the column encodings (JSON columns, text enums, the trial
//! row) shared by the backends, so a study reads the same from either.

use super::StoreError;
use super::record::{StudyHeader, TrialRecord, parse_phase, parse_state};
use crate::engine::Direction;
use serde::{Deserialize, Serialize};

/// The newest schema version this build writes and reads (the last of [`MIGRATIONS`]).
pub const SCHEMA_VERSION: i64 = 4;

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
    Migration {
        version: 4,
        name: "intermediate results, rung decisions and pruned trials",
        sql: "ALTER TABLE trials ADD COLUMN pruned_step BIGINT;
              CREATE TABLE IF NOT EXISTS intermediate (
                  trial BIGINT NOT NULL, step BIGINT NOT NULL, value DOUBLE PRECISION NOT NULL,
                  at DOUBLE PRECISION NOT NULL, PRIMARY KEY (trial, step));
              CREATE TABLE IF NOT EXISTS rungs (
                  trial BIGINT NOT NULL, rung BIGINT NOT NULL, step BIGINT NOT NULL,
                  value DOUBLE PRECISION NOT NULL, promoted BIGINT NOT NULL,
                  decided_at DOUBLE PRECISION NOT NULL, PRIMARY KEY (trial, rung));",
    },
];

/// The table that records applied migrations (both backends).
pub(crate) const MIGRATIONS_TABLE: &str = "CREATE TABLE IF NOT EXISTS schema_migrations (
    version BIGINT PRIMARY KEY, name TEXT NOT NULL, applied_at DOUBLE PRECISION NOT NULL)";

/// The trial columns every backend selects, in [`RawTrial`]'s order.
pub(crate) const TRIAL_COLUMNS: &str = "number, phase, state, unit_json, params_json, seed, value, curve_json, error, \
    attempts, created_at, started_at, finished_at, ask_batch, propose_seconds, worker_id, max_updates, pruned_step";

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
    pub pruned_step: Option<i64>,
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
            pruned_step: self.pruned_step.map(|m| m as u64),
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

pub(crate) fn json<T: Serialize>(column: &'static str, v: &T) -> Result<String, StoreError> {
    serde_json::to_string(v).map_err(|source| StoreError::Json { column, source })
}

pub(crate) fn from_json<T: for<'de> Deserialize<'de>>(column: &'static str, s: &str) -> Result<T, StoreError> {
    serde_json::from_str(s).map_err(|source| StoreError::Json { column, source })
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
