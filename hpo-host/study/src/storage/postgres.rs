//! The PostgreSQL store: studies shared by workers on many machines (issue #8).
//!
//! Each study lives in its own PostgreSQL schema, `egodrive_<name>`, holding the same tables as a
//! SQLite study file ([`MIGRATIONS`](super::MIGRATIONS)), so one database can hold many studies
//! and every backend runs one schema. Opening a study creates its schema and applies missing
//! migrations under a transaction-level advisory lock, so workers that start together migrate
//! once.
//!
//! - claims: `UPDATE … WHERE number = (SELECT … FOR UPDATE SKIP LOCKED)`, one round trip;
//! - leases, heartbeats and the start/finish times use the server's clock
//!   (`clock_timestamp()`), not the workers';
//! - the coordinator role is a session-level advisory lock (`pg_try_advisory_lock`) keyed by
//!   the study: it is released when the holder's connection ends, so when a coordinator dies
//!   (even by SIGKILL, the kernel closes its socket) the next worker to try takes over.
//!
//! Credentials: the URL's parts that are missing come from `PGHOST`, `PGPORT`, `PGUSER`,
//! `PGPASSWORD` and `PGDATABASE`; the URL is only ever displayed through
//! [`redact_url`](super::redact_url). Connections use `NoTls` (loopback, cluster networks).

use super::schema::{
    MIGRATIONS, MIGRATIONS_TABLE, RawTrial, SCHEMA_VERSION, TRIAL_COLUMNS, direction_str, from_json, header_from_row,
    json,
};
use super::{
    CoordinatorRecord, FitRecord, IntermediateRecord, NewTrial, Reclaimed, RungDecision, StoreError, StudyHeader,
    StudyStore, TrialOutcome, TrialRecord, WorkerInfo, lease_expired_reason, redact_url,
};
use crate::objective::Intermediate;
use postgres::{Client, Config, NoTls, Row, Transaction};
use std::cell::{Cell, RefCell};
use std::time::Duration;

/// The server's clock in unix seconds (`clock_timestamp()` advances within a transaction).
const NOW: &str = "EXTRACT(EPOCH FROM clock_timestamp())::float8";
/// Advisory-lock key serialising schema creation and migrations across studies.
const MIGRATION_LOCK: i64 = 0x6567_6f64_7269_7665; // "egodrive"

/// A study in a PostgreSQL database.
pub struct PostgresStore {
    client: RefCell<Client>,
    schema: String,
    coordinator_key: i64,
    coordinating: Cell<bool>,
}

/// The schema that holds study `name`: `egodrive_<name>`, at most 63 bytes (PostgreSQL's limit).
pub fn schema_name(name: &str) -> Result<String, StoreError> {
    let schema = format!("egodrive_{name}");
    if name.is_empty() {
        return Err(StoreError::BadStudyName { name: name.into(), reason: "empty" });
    }
    if schema.len() > 63 {
        return Err(StoreError::BadStudyName { name: name.into(), reason: "longer than 54 bytes" });
    }
    if name.chars().any(|c| c.is_control()) {
        return Err(StoreError::BadStudyName { name: name.into(), reason: "control characters" });
    }
    Ok(schema)
}

fn quote_ident(s: &str) -> String {
    format!("\"{}\"", s.replace('"', "\"\""))
}

/// FNV-1a: a stable 64-bit advisory-lock key for a study's coordinator.
fn lock_key(schema: &str) -> i64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in b"egodrive-coordinator:".iter().chain(schema.as_bytes()) {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h as i64
}

/// Parses `url` and fills what it leaves out from the libpq environment variables.
pub fn connection_config(url: &str) -> Result<Config, StoreError> {
    let bad = |reason| StoreError::BadUrl { redacted: redact_url(url), reason };
    let mut config: Config = url.parse().map_err(|_| bad("not a valid postgres:// URL"))?;
    let env = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
    if config.get_hosts().is_empty() {
        config.host(env("PGHOST").as_deref().unwrap_or("localhost"));
    }
    if config.get_ports().is_empty()
        && let Some(p) = env("PGPORT")
    {
        config.port(p.parse().map_err(|_| bad("PGPORT is not a port number"))?);
    }
    if config.get_user().is_none() {
        match env("PGUSER").or_else(|| env("USER")) {
            Some(u) => config.user(&u),
            None => return Err(bad("no user in the URL, PGUSER or USER")),
        };
    }
    if config.get_password().is_none()
        && let Some(p) = env("PGPASSWORD")
    {
        config.password(p);
    }
    if config.get_dbname().is_none()
        && let Some(d) = env("PGDATABASE")
    {
        config.dbname(&d);
    }
    if config.get_connect_timeout().is_none() {
        config.connect_timeout(Duration::from_secs(15));
    }
    config.application_name("egodrive-hpo");
    Ok(config)
}

fn raw(r: &Row) -> Result<RawTrial, postgres::Error> {
    Ok(RawTrial {
        number: r.try_get(0)?,
        phase: r.try_get(1)?,
        state: r.try_get(2)?,
        unit: r.try_get(3)?,
        params: r.try_get(4)?,
        seed: r.try_get(5)?,
        value: r.try_get(6)?,
        curve: r.try_get(7)?,
        error: r.try_get(8)?,
        attempts: r.try_get(9)?,
        created_at: r.try_get(10)?,
        started_at: r.try_get(11)?,
        finished_at: r.try_get(12)?,
        ask_batch: r.try_get(13)?,
        propose_seconds: r.try_get(14)?,
        worker: r.try_get(15)?,
        max_updates: r.try_get(16)?,
        pruned_step: r.try_get(17)?,
    })
}

impl PostgresStore {
    /// Connects to `url` and opens (creating if needed) study `study`'s schema, applying
    /// missing migrations. Errors name the URL only with its password redacted.
    pub fn open(url: &str, study: &str) -> Result<Self, StoreError> {
        Self::open_inner(url, study).map_err(|e| StoreError::Connect {
            redacted: redact_url(url),
            study: study.to_owned(),
            source: Box::new(e),
        })
    }

    fn open_inner(url: &str, study: &str) -> Result<Self, StoreError> {
        let schema = schema_name(study)?;
        let config = connection_config(url)?;
        let mut client = config.connect(NoTls)?;
        let quoted = quote_ident(&schema);
        client.batch_execute(&format!("SET search_path TO {quoted}; SET client_min_messages TO warning"))?;
        let mut tx = client.transaction()?;
        tx.execute("SELECT pg_advisory_xact_lock($1)", &[&MIGRATION_LOCK])?;
        tx.batch_execute(&format!("CREATE SCHEMA IF NOT EXISTS {quoted}; {MIGRATIONS_TABLE}"))?;
        let applied: i64 = tx.query_one("SELECT COALESCE(MAX(version), 0)::bigint FROM schema_migrations", &[])?.get(0);
        if applied > SCHEMA_VERSION {
            return Err(StoreError::Version { found: applied });
        }
        for m in MIGRATIONS.iter().filter(|m| m.version > applied) {
            tx.batch_execute(m.sql)?;
            tx.execute(
                &format!("INSERT INTO schema_migrations (version, name, applied_at) VALUES ($1, $2, {NOW})"),
                &[&m.version, &m.name],
            )?;
        }
        tx.commit()?;
        log::debug!("opened study {study:?} (schema {schema}) at {}", redact_url(url));
        Ok(PostgresStore {
            client: RefCell::new(client),
            coordinator_key: lock_key(&schema),
            schema,
            coordinating: Cell::new(false),
        })
    }

    /// The PostgreSQL schema holding this study.
    pub fn schema(&self) -> &str {
        &self.schema
    }

    /// The schema versions applied, in order.
    pub fn applied_migrations(&self) -> Result<Vec<i64>, StoreError> {
        let rows = self.client.borrow_mut().query("SELECT version FROM schema_migrations ORDER BY version", &[])?;
        Ok(rows.iter().map(|r| r.get(0)).collect())
    }

    /// Drops the study's schema and everything in it (benchmarks, tests).
    pub fn drop_study(self) -> Result<(), StoreError> {
        let quoted = quote_ident(&self.schema);
        self.client.borrow_mut().batch_execute(&format!("DROP SCHEMA IF EXISTS {quoted} CASCADE"))?;
        Ok(())
    }

    fn insert(tx: &mut Transaction<'_>, t: &NewTrial) -> Result<u64, StoreError> {
        let row = tx.query_one(
            "INSERT INTO trials (number, phase, state, unit_json, params_json, seed, created_at, ask_batch, propose_seconds)
             SELECT COALESCE(MAX(number), 0) + 1, $1, 'queued', $2, $3, $4, $5, $6, $7 FROM trials
             RETURNING number",
            &[
                &t.phase.as_str(),
                &json("unit_json", &t.unit)?,
                &json("params_json", &t.params)?,
                &(t.seed as i64),
                &t.created_at,
                &t.ask_batch.map(|b| b as i64),
                &t.propose_seconds,
            ],
        )?;
        Ok(row.get::<_, i64>(0) as u64)
    }
}

impl StudyStore for PostgresStore {
    fn header(&self) -> Result<Option<StudyHeader>, StoreError> {
        let row = self
            .client
            .borrow_mut()
            .query_opt("SELECT name, config_toml, space_json, seed, direction, created_at FROM study", &[])?;
        let Some(r) = row else { return Ok(None) };
        let space: String = r.try_get(2)?;
        header_from_row(r.try_get(0)?, r.try_get(1)?, &space, r.try_get(3)?, r.try_get(4)?, r.try_get(5)?).map(Some)
    }

    fn create(&mut self, header: &StudyHeader, trials: &[NewTrial]) -> Result<(), StoreError> {
        let mut client = self.client.borrow_mut();
        let mut tx = client.transaction()?;
        // Serialises creators: the second one finds the row and reports AlreadyCreated.
        tx.batch_execute("LOCK TABLE study IN EXCLUSIVE MODE")?;
        if tx.query_opt("SELECT 1 FROM study", &[])?.is_some() {
            return Err(StoreError::AlreadyCreated);
        }
        tx.execute(
            "INSERT INTO study (id, name, config_toml, space_json, seed, direction, created_at) VALUES (1, $1, $2, $3, $4, $5, $6)",
            &[
                &header.name,
                &header.config_toml,
                &json("space_json", &header.space)?,
                &(header.seed as i64),
                &direction_str(header.direction),
                &header.created_at,
            ],
        )?;
        for t in trials {
            Self::insert(&mut tx, t)?;
        }
        tx.commit()?;
        Ok(())
    }

    fn add_trials(&mut self, trials: &[NewTrial], fit: Option<&FitRecord>) -> Result<Vec<u64>, StoreError> {
        let mut client = self.client.borrow_mut();
        let mut tx = client.transaction()?;
        // Numbers are MAX + 1: one inserter at a time (the coordinator already is the only one).
        tx.batch_execute("LOCK TABLE trials IN SHARE ROW EXCLUSIVE MODE")?;
        if let Some(f) = fit {
            tx.execute(
                "INSERT INTO fits (ask_batch, finished_trials, fit_json, created_at) VALUES ($1, $2, $3, $4)",
                &[&(f.ask_batch as i64), &(f.finished_trials as i64), &json("fit_json", &f.fit)?, &f.created_at],
            )?;
        }
        let mut numbers = Vec::with_capacity(trials.len());
        for t in trials {
            numbers.push(Self::insert(&mut tx, t)?);
        }
        tx.commit()?;
        Ok(numbers)
    }

    fn start_trial(&mut self, number: u64, at: f64) -> Result<(), StoreError> {
        let n = self.client.borrow_mut().execute(
            "UPDATE trials SET state = 'running', attempts = attempts + 1, started_at = $2, worker_id = NULL,
                 lease_until = NULL WHERE number = $1",
            &[&(number as i64), &at],
        )?;
        if n == 0 {
            return Err(StoreError::NoSuchTrial { number });
        }
        Ok(())
    }

    fn finish_trial(&mut self, number: u64, outcome: &TrialOutcome, at: f64) -> Result<(), StoreError> {
        let mut c = self.client.borrow_mut();
        let n = match outcome {
            TrialOutcome::Complete { value, curve, max_updates } => c.execute(
                "UPDATE trials SET state = 'complete', value = $2, curve_json = $3, error = NULL, finished_at = $4,
                     max_updates = $5 WHERE number = $1",
                &[&(number as i64), value, &json("curve_json", curve)?, &at, &max_updates.map(|m| m as i64)],
            )?,
            TrialOutcome::Failed { error } => c.execute(
                "UPDATE trials SET state = 'failed', value = NULL, error = $2, finished_at = $3 WHERE number = $1",
                &[&(number as i64), error, &at],
            )?,
        };
        if n == 0 {
            return Err(StoreError::NoSuchTrial { number });
        }
        Ok(())
    }

    fn requeue_running(&mut self) -> Result<usize, StoreError> {
        Ok(self.client.borrow_mut().execute(
            "UPDATE trials SET state = 'queued', worker_id = NULL, lease_until = NULL WHERE state = 'running'",
            &[],
        )? as usize)
    }

    fn trials(&self) -> Result<Vec<TrialRecord>, StoreError> {
        let rows =
            self.client.borrow_mut().query(&format!("SELECT {TRIAL_COLUMNS} FROM trials ORDER BY number"), &[])?;
        rows.iter().map(|r| -> Result<TrialRecord, StoreError> { raw(r)?.parse() }).collect()
    }

    fn fits(&self) -> Result<Vec<FitRecord>, StoreError> {
        let rows = self
            .client
            .borrow_mut()
            .query("SELECT ask_batch, finished_trials, fit_json, created_at FROM fits ORDER BY ask_batch", &[])?;
        rows.iter()
            .map(|r| -> Result<FitRecord, StoreError> {
                let fit: String = r.try_get(2)?;
                Ok(FitRecord {
                    ask_batch: r.try_get::<_, i64>(0)? as u64,
                    finished_trials: r.try_get::<_, i64>(1)? as usize,
                    fit: from_json("fit_json", &fit)?,
                    created_at: r.try_get(3)?,
                })
            })
            .collect()
    }

    fn register_worker(&mut self, w: &WorkerInfo) -> Result<(), StoreError> {
        self.client.borrow_mut().execute(
            &format!(
                "INSERT INTO workers (worker_id, host, pid, slots, started_at, heartbeat_at) VALUES ($1, $2, $3, $4, {NOW}, {NOW})
                 ON CONFLICT (worker_id) DO UPDATE SET host = excluded.host, pid = excluded.pid, slots = excluded.slots,
                     heartbeat_at = excluded.heartbeat_at, left_at = NULL"
            ),
            &[&w.worker_id, &w.host, &i64::from(w.pid), &(w.slots as i64)],
        )?;
        Ok(())
    }

    fn worker_left(&mut self, worker_id: &str) -> Result<(), StoreError> {
        self.client
            .borrow_mut()
            .execute(&format!("UPDATE workers SET left_at = {NOW} WHERE worker_id = $1"), &[&worker_id])?;
        Ok(())
    }

    fn live_slots(&self, within_s: f64) -> Result<usize, StoreError> {
        let n: i64 = self
            .client
            .borrow_mut()
            .query_one(
                &format!(
                    "SELECT COALESCE(SUM(slots), 0)::bigint FROM workers WHERE left_at IS NULL AND heartbeat_at >= {NOW} - $1"
                ),
                &[&within_s],
            )?
            .get(0);
        Ok(n.max(0) as usize)
    }

    fn claim_next(&mut self, worker_id: &str, lease_s: f64) -> Result<Option<TrialRecord>, StoreError> {
        let row = self.client.borrow_mut().query_opt(
            &format!(
                "UPDATE trials SET state = 'running', attempts = attempts + 1, started_at = {NOW}, worker_id = $1,
                     lease_until = {NOW} + $2
                 WHERE number = (SELECT number FROM trials WHERE state = 'queued' ORDER BY number LIMIT 1
                                 FOR UPDATE SKIP LOCKED)
                 RETURNING {TRIAL_COLUMNS}"
            ),
            &[&worker_id, &lease_s],
        )?;
        row.map(|r| -> Result<TrialRecord, StoreError> { raw(&r)?.parse() }).transpose()
    }

    fn heartbeat(&mut self, worker_id: &str, running: &[u64], lease_s: f64) -> Result<Vec<u64>, StoreError> {
        let mut c = self.client.borrow_mut();
        c.execute(&format!("UPDATE workers SET heartbeat_at = {NOW} WHERE worker_id = $1"), &[&worker_id])?;
        c.execute(
            &format!("UPDATE coordinator SET lease_until = {NOW} + $2 WHERE id = 1 AND worker_id = $1"),
            &[&worker_id, &lease_s],
        )?;
        if running.is_empty() {
            return Ok(Vec::new());
        }
        let numbers: Vec<i64> = running.iter().map(|&n| n as i64).collect();
        let rows = c.query(
            &format!(
                "UPDATE trials SET lease_until = {NOW} + $3
                 WHERE number = ANY($2) AND worker_id = $1 AND state = 'running' RETURNING number"
            ),
            &[&worker_id, &numbers, &lease_s],
        )?;
        let mut held: Vec<u64> = rows.iter().map(|r| r.get::<_, i64>(0) as u64).collect();
        held.sort_unstable();
        Ok(held)
    }

    fn finish_claimed(&mut self, number: u64, worker_id: &str, outcome: &TrialOutcome) -> Result<bool, StoreError> {
        let mut c = self.client.borrow_mut();
        let n = match outcome {
            TrialOutcome::Complete { value, curve, max_updates } => c.execute(
                &format!(
                    "UPDATE trials SET state = 'complete', value = $3, curve_json = $4, error = NULL, finished_at = {NOW},
                         lease_until = NULL, max_updates = $5 WHERE number = $1 AND worker_id = $2 AND state = 'running'"
                ),
                &[&(number as i64), &worker_id, value, &json("curve_json", curve)?, &max_updates.map(|m| m as i64)],
            )?,
            TrialOutcome::Failed { error } => c.execute(
                &format!(
                    "UPDATE trials SET state = 'failed', value = NULL, error = $3, finished_at = {NOW}, lease_until = NULL
                     WHERE number = $1 AND worker_id = $2 AND state = 'running'"
                ),
                &[&(number as i64), &worker_id, error],
            )?,
        };
        Ok(n == 1)
    }

    fn reclaim_expired(&mut self, max_attempts: u32) -> Result<Reclaimed, StoreError> {
        let mut client = self.client.borrow_mut();
        let mut tx = client.transaction()?;
        let rows = tx.query(
            &format!(
                "SELECT number, attempts, worker_id FROM trials
                 WHERE state = 'running' AND lease_until IS NOT NULL AND lease_until < {NOW}
                 ORDER BY number FOR UPDATE SKIP LOCKED"
            ),
            &[],
        )?;
        let mut out = Reclaimed::default();
        for r in rows {
            let (number, attempts, worker): (i64, i64, Option<String>) = (r.get(0), r.get(1), r.get(2));
            if attempts >= i64::from(max_attempts) {
                tx.execute(
                    &format!(
                        "UPDATE trials SET state = 'failed', error = $2, finished_at = {NOW}, lease_until = NULL WHERE number = $1"
                    ),
                    &[&number, &lease_expired_reason(attempts, worker.as_deref())],
                )?;
                out.failed.push(number as u64);
            } else {
                tx.execute(
                    "UPDATE trials SET state = 'queued', worker_id = NULL, lease_until = NULL WHERE number = $1",
                    &[&number],
                )?;
                out.requeued.push(number as u64);
            }
        }
        tx.commit()?;
        Ok(out)
    }

    fn try_coordinate(&mut self, worker_id: &str, lease_s: f64) -> Result<bool, StoreError> {
        if self.coordinating.get() {
            return Ok(true);
        }
        let mut c = self.client.borrow_mut();
        let got: bool = c.query_one("SELECT pg_try_advisory_lock($1)", &[&self.coordinator_key])?.get(0);
        if got {
            // The row only tells people (and `report`) who coordinates; the lock decides.
            c.execute(
                &format!(
                    "INSERT INTO coordinator (id, worker_id, since, lease_until) VALUES (1, $1, {NOW}, {NOW} + $2)
                     ON CONFLICT (id) DO UPDATE SET worker_id = excluded.worker_id, since = excluded.since,
                         lease_until = excluded.lease_until"
                ),
                &[&worker_id, &lease_s],
            )?;
            self.coordinating.set(true);
        }
        Ok(got)
    }

    fn release_coordinator(&mut self, worker_id: &str) -> Result<(), StoreError> {
        if self.coordinating.replace(false) {
            let mut c = self.client.borrow_mut();
            c.execute("UPDATE coordinator SET lease_until = 0 WHERE id = 1 AND worker_id = $1", &[&worker_id])?;
            c.query_one("SELECT pg_advisory_unlock($1)", &[&self.coordinator_key])?;
        }
        Ok(())
    }

    fn coordinator(&self) -> Result<Option<CoordinatorRecord>, StoreError> {
        let row = self.client.borrow_mut().query_opt("SELECT worker_id, since FROM coordinator WHERE id = 1", &[])?;
        Ok(row.map(|r| CoordinatorRecord { worker_id: r.get(0), since: r.get(1) }))
    }

    fn report_intermediate(
        &mut self,
        number: u64,
        worker_id: Option<&str>,
        reports: &[Intermediate],
    ) -> Result<bool, StoreError> {
        let mut client = self.client.borrow_mut();
        let mut tx = client.transaction()?;
        // The row lock keeps a concurrent fence (reclaim, prune) from passing between check and write.
        let holds = tx
            .query_opt(
                "SELECT 1 FROM trials WHERE number = $1 AND state = 'running'
                     AND ($2::text IS NULL OR worker_id = $2) FOR UPDATE",
                &[&(number as i64), &worker_id],
            )?
            .is_some();
        if !holds {
            return Ok(false);
        }
        for r in reports {
            tx.execute(
                &format!(
                    "INSERT INTO intermediate (trial, step, value, at) VALUES ($1, $2, $3, {NOW})
                     ON CONFLICT (trial, step) DO UPDATE SET value = excluded.value, at = excluded.at"
                ),
                &[&(number as i64), &(r.step as i64), &r.value],
            )?;
        }
        tx.commit()?;
        Ok(true)
    }

    fn intermediate(&self) -> Result<Vec<IntermediateRecord>, StoreError> {
        self.intermediate_since(f64::NEG_INFINITY)
    }

    fn intermediate_since(&self, at: f64) -> Result<Vec<IntermediateRecord>, StoreError> {
        let rows = self
            .client
            .borrow_mut()
            .query("SELECT trial, step, value, at FROM intermediate WHERE at >= $1 ORDER BY trial, step", &[&at])?;
        rows.iter()
            .map(|r| -> Result<IntermediateRecord, StoreError> {
                Ok(IntermediateRecord {
                    trial: r.try_get::<_, i64>(0)? as u64,
                    step: r.try_get::<_, i64>(1)? as u64,
                    value: r.try_get(2)?,
                    at: r.try_get(3)?,
                })
            })
            .collect()
    }

    fn record_rung(&mut self, d: &RungDecision) -> Result<bool, StoreError> {
        let mut client = self.client.borrow_mut();
        let mut tx = client.transaction()?;
        let (trial, rung) = (d.trial as i64, i64::from(d.rung));
        if tx.query_opt("SELECT 1 FROM rungs WHERE trial = $1 AND rung = $2", &[&trial, &rung])?.is_some() {
            return Ok(false);
        }
        if !d.promoted {
            let curve: Vec<f64> = tx
                .query("SELECT value FROM intermediate WHERE trial = $1 ORDER BY step", &[&trial])?
                .iter()
                .map(|r| r.get(0))
                .collect();
            let n = tx.execute(
                &format!(
                    "UPDATE trials SET state = 'pruned', value = $2, curve_json = $3, pruned_step = $4, error = NULL,
                         finished_at = {NOW}, lease_until = NULL WHERE number = $1 AND state = 'running'"
                ),
                &[&trial, &d.value, &json("curve_json", &curve)?, &(d.step as i64)],
            )?;
            if n == 0 {
                return Ok(false);
            }
        }
        // Primary key (trial, rung): a second coordinator's insert fails rather than decide twice.
        tx.execute(
            "INSERT INTO rungs (trial, rung, step, value, promoted, decided_at) VALUES ($1, $2, $3, $4, $5, $6)",
            &[&trial, &rung, &(d.step as i64), &d.value, &i64::from(d.promoted), &d.decided_at],
        )?;
        tx.commit()?;
        Ok(true)
    }

    fn rungs(&self) -> Result<Vec<RungDecision>, StoreError> {
        let rows = self
            .client
            .borrow_mut()
            .query("SELECT trial, rung, step, value, promoted, decided_at FROM rungs ORDER BY trial, rung", &[])?;
        rows.iter()
            .map(|r| -> Result<RungDecision, StoreError> {
                Ok(RungDecision {
                    trial: r.try_get::<_, i64>(0)? as u64,
                    rung: r.try_get::<_, i64>(1)? as u32,
                    step: r.try_get::<_, i64>(2)? as u64,
                    value: r.try_get(3)?,
                    promoted: r.try_get::<_, i64>(4)? != 0,
                    decided_at: r.try_get(5)?,
                })
            })
            .collect()
    }
}

#[cfg(test)]
#[path = "../../tests/support/pg_server.rs"]
mod pg_server;

/// The conformance suite against a real server (skipped where PostgreSQL is not installed).
#[cfg(test)]
mod tests {
    use super::pg_server::PgServer;
    use super::*;
    use crate::storage::conformance;

    fn url_with_password(pg: &PgServer) -> String {
        pg.url.replace("egodrive@", &format!("egodrive:{}@", pg.password))
    }

    fn store(pg: &PgServer, study: &str) -> PostgresStore {
        PostgresStore::open(&url_with_password(pg), study).expect("opens")
    }

    #[test]
    fn postgres_passes_the_store_conformance_suite() {
        let Some(pg) = PgServer::start() else { return };
        conformance::round_trips_header_trials_and_fits(&mut store(&pg, "round-trip"));
        conformance::requeues_running_trials(&mut store(&pg, "requeue"));
        conformance::claims_are_exclusive_and_fenced(&mut store(&pg, "claims"));
        conformance::expired_leases_are_retried_up_to_the_cap(&mut store(&pg, "leases"));
        conformance::one_coordinator_at_a_time(&mut store(&pg, "coord"), &mut store(&pg, "coord"));
        conformance::live_slots_count_registered_workers(&mut store(&pg, "slots"));
        conformance::keeps_intermediate_results_and_decides_each_rung_once(&mut store(&pg, "rungs"));
        // A study's tables live in its own schema; migrations ran once per schema.
        let s = store(&pg, "round-trip");
        assert_eq!(s.schema(), "egodrive_round-trip");
        assert_eq!(s.applied_migrations().expect("reads"), vec![1, 2, 3, 4]);
        assert_eq!(store(&pg, "requeue").trials().expect("reads").len(), 2);
    }

    /// The advisory lock dies with its session: a coordinator whose connection ends (a killed
    /// process) is replaced at once, without waiting for a lease.
    #[test]
    fn postgres_coordinator_role_is_freed_when_its_connection_ends() {
        let Some(pg) = PgServer::start() else { return };
        let mut a = store(&pg, "takeover");
        let mut b = store(&pg, "takeover");
        assert!(a.try_coordinate("a", 3600.0).expect("tries"));
        assert!(!b.try_coordinate("b", 3600.0).expect("tries"));
        drop(a);
        let t = std::time::Instant::now();
        while !b.try_coordinate("b", 3600.0).expect("tries") {
            assert!(t.elapsed().as_secs() < 10, "the lock outlived its session");
            std::thread::sleep(Duration::from_millis(20));
        }
        assert_eq!(b.coordinator().expect("reads").map(|c| c.worker_id), Some("b".into()));
    }

    /// Credentials: PGPASSWORD fills a URL without one; a wrong password fails without
    /// echoing it.
    #[test]
    fn postgres_credentials_come_from_the_environment_and_are_not_echoed() {
        let Some(pg) = PgServer::start() else { return };
        let mut config = connection_config(&pg.url).expect("parses");
        config.password(pg.password.as_bytes());
        config.connect(NoTls).expect("connects with the password");
        let wrong = pg.url.replace("egodrive@", "egodrive:wrong-pw-123@");
        let err = PostgresStore::open(&wrong, "x").err().expect("refused");
        let text = format!("{err:#} {:?}", anyhow_chain(&err));
        assert!(!text.contains("wrong-pw-123"), "{text}");
        assert!(text.contains("***"), "{text}");
    }

    fn anyhow_chain(e: &dyn std::error::Error) -> Vec<String> {
        let mut out = vec![e.to_string()];
        let mut cur = e.source();
        while let Some(c) = cur {
            out.push(c.to_string());
            cur = c.source();
        }
        out
    }

    #[test]
    fn study_names_map_to_quoted_schemas() {
        assert_eq!(schema_name("branin").expect("valid"), "egodrive_branin");
        assert_eq!(quote_ident("egodrive_a\"b"), "\"egodrive_a\"\"b\"");
        assert!(matches!(schema_name(""), Err(StoreError::BadStudyName { .. })));
        assert!(matches!(schema_name(&"x".repeat(60)), Err(StoreError::BadStudyName { .. })));
        assert_ne!(lock_key("egodrive_a"), lock_key("egodrive_b"));
    }

    #[test]
    fn a_bad_url_is_reported_without_its_password() {
        let err = connection_config("postgres://u:s3cret@host:notaport/db").expect_err("invalid");
        let text = err.to_string();
        assert!(!text.contains("s3cret") && text.contains("***"), "{text}");
    }
}
