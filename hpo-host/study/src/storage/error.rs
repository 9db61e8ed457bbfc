//! Why a storage operation failed: one error type for every backend, so callers handle a SQLite
//! file and a PostgreSQL server alike (and never see a connection's password).

use super::schema::SCHEMA_VERSION;
use std::path::PathBuf;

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
