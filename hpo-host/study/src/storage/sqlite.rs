//! The SQLite store: one file per study, WAL journal, so a killed study loses at most the trials
//! that were running and resumes from the file; also the single-machine workers' shared file.

use super::schema::{
    MIGRATIONS, MIGRATIONS_TABLE, RawTrial, SCHEMA_VERSION, TRIAL_COLUMNS, direction_str, from_json, header_from_row,
    json,
};
use super::{
    CoordinatorRecord, FitRecord, IntermediateRecord, NewTrial, Reclaimed, RungDecision, StoreError, StudyHeader,
    StudyStore, TrialOutcome, TrialRecord, WorkerInfo, lease_expired_reason, unix_now,
};
use crate::objective::Intermediate;
use rusqlite::{Connection, OptionalExtension, TransactionBehavior, params};
use std::path::Path;

/// The SQLite store.
pub struct SqliteStore {
    conn: Connection,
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
            pruned_step: r.get(17)?,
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

    fn report_intermediate(
        &mut self,
        number: u64,
        worker_id: Option<&str>,
        reports: &[Intermediate],
    ) -> Result<bool, StoreError> {
        let now = unix_now();
        let tx = self.conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
        let holds: i64 = tx.query_row(
            "SELECT COUNT(*) FROM trials WHERE number = ?1 AND state = 'running'
                 AND (?2 IS NULL OR worker_id = ?2)",
            params![number as i64, worker_id],
            |r| r.get(0),
        )?;
        if holds == 0 {
            return Ok(false);
        }
        for r in reports {
            tx.execute(
                "INSERT INTO intermediate (trial, step, value, at) VALUES (?1, ?2, ?3, ?4)
                 ON CONFLICT (trial, step) DO UPDATE SET value = excluded.value, at = excluded.at",
                params![number as i64, r.step as i64, r.value, now],
            )?;
        }
        tx.commit()?;
        Ok(true)
    }

    fn intermediate(&self) -> Result<Vec<IntermediateRecord>, StoreError> {
        self.intermediate_since(f64::NEG_INFINITY)
    }

    fn intermediate_since(&self, at: f64) -> Result<Vec<IntermediateRecord>, StoreError> {
        let mut stmt =
            self.conn.prepare("SELECT trial, step, value, at FROM intermediate WHERE at >= ?1 ORDER BY trial, step")?;
        let rows = stmt.query_map([at], |r| {
            Ok(IntermediateRecord {
                trial: r.get::<_, i64>(0)? as u64,
                step: r.get::<_, i64>(1)? as u64,
                value: r.get(2)?,
                at: r.get(3)?,
            })
        })?;
        Ok(rows.collect::<Result<_, _>>()?)
    }

    fn record_rung(&mut self, d: &RungDecision) -> Result<bool, StoreError> {
        let tx = self.conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
        let decided: i64 = tx.query_row(
            "SELECT COUNT(*) FROM rungs WHERE trial = ?1 AND rung = ?2",
            params![d.trial as i64, i64::from(d.rung)],
            |r| r.get(0),
        )?;
        if decided > 0 {
            return Ok(false);
        }
        if !d.promoted {
            let curve: Vec<f64> = {
                let mut stmt = tx.prepare("SELECT value FROM intermediate WHERE trial = ?1 ORDER BY step")?;
                let rows = stmt.query_map([d.trial as i64], |r| r.get(0))?;
                rows.collect::<Result<_, _>>()?
            };
            let n = tx.execute(
                "UPDATE trials SET state = 'pruned', value = ?2, curve_json = ?3, pruned_step = ?4, error = NULL,
                     finished_at = ?5, lease_until = NULL WHERE number = ?1 AND state = 'running'",
                params![d.trial as i64, d.value, json("curve_json", &curve)?, d.step as i64, d.decided_at],
            )?;
            if n == 0 {
                return Ok(false);
            }
        }
        tx.execute(
            "INSERT INTO rungs (trial, rung, step, value, promoted, decided_at) VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
            params![d.trial as i64, i64::from(d.rung), d.step as i64, d.value, i64::from(d.promoted), d.decided_at],
        )?;
        tx.commit()?;
        Ok(true)
    }

    fn rungs(&self) -> Result<Vec<RungDecision>, StoreError> {
        let mut stmt = self
            .conn
            .prepare("SELECT trial, rung, step, value, promoted, decided_at FROM rungs ORDER BY trial, rung")?;
        let rows = stmt.query_map([], |r| {
            Ok(RungDecision {
                trial: r.get::<_, i64>(0)? as u64,
                rung: r.get::<_, i64>(1)? as u32,
                step: r.get::<_, i64>(2)? as u64,
                value: r.get(3)?,
                promoted: r.get::<_, i64>(4)? != 0,
                decided_at: r.get(5)?,
            })
        })?;
        Ok(rows.collect::<Result<_, _>>()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::storage::conformance;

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
    fn sqlite_keeps_intermediate_results_and_decides_each_rung_once() {
        let (_d, mut s) = store();
        conformance::keeps_intermediate_results_and_decides_each_rung_once(&mut s);
    }

    #[test]
    fn sqlite_live_slots_count_registered_workers() {
        let (_d, mut s) = store();
        conformance::live_slots_count_registered_workers(&mut s);
    }

    /// A file written before `schema_migrations` (schema 1, `user_version = 1`) opens: its
    /// trials are kept and migrations 2 to 4 are applied.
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
        assert_eq!(s.applied_migrations().expect("reads"), vec![1, 2, 3, 4]);
        let t = s.trials().expect("reads");
        assert_eq!((t.len(), t[0].value, t[0].worker.clone(), t[0].max_updates), (1, Some(2.5), None, None));
        s.register_worker(&WorkerInfo { worker_id: "w".into(), host: "h".into(), pid: 1, slots: 1 })
            .expect("new table");
        drop(s);
        assert_eq!(SqliteStore::open(&path).expect("reopens").applied_migrations().expect("reads"), vec![1, 2, 3, 4]);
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
