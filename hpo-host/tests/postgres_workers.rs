//! Studies across machines (issue #8): real `egodrive-hpo worker` processes sharing a real
//! PostgreSQL server that the test starts on loopback (see `study/tests/support/pg_server.rs`; skipped
//! where PostgreSQL is not installed unless `EGODRIVE_REQUIRE_POSTGRES=1`, as in CI).
//!
//! The objective is Branin run through a shell wrapper that first appends the trial number to
//! an evaluation log, so the tests can count how many times each trial really ran.
#![cfg(unix)]

#[path = "support/children.rs"]
mod children;
#[path = "../study/tests/support/pg_server.rs"]
mod pg_server;

use children::{BIN, egodrive, evaluations, sigkill, wait_for};
use egodrive_study::storage::postgres::PostgresStore;
use egodrive_study::storage::{Phase, SqliteStore, StudyStore, TrialRecord, TrialState};
use pg_server::PgServer;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const WATCHDOG: Duration = Duration::from_secs(150);

/// A study file for `name`: Branin through the logging wrapper, `delay_ms` per evaluation.
fn study_file(dir: &Path, name: &str, total: usize, initial: usize, delay_ms: u64, schedule: &str) -> PathBuf {
    let log = dir.join("evaluations.log");
    let script = format!(
        "echo $EGODRIVE_TRIAL >> '{}'; exec '{BIN}' eval-synthetic --function branin --delay-ms {delay_ms}",
        log.display()
    );
    let body = format!(
        r#"
name = "{name}"
direction = "minimize"
seed = 21
workers = 4
q = 4
schedule = "{schedule}"
[budget]
total = {total}
initial = {initial}
[objective]
kind = "command"
program = "sh"
args = ["-c", {script:?}]
timeout_s = 60
[space]
[[space.parameter]]
name = "x1"
type = "float"
low = -5.0
high = 10.0
[[space.parameter]]
name = "x2"
type = "float"
low = 0.0
high = 15.0
"#
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, body).expect("writes the study file");
    path
}

fn create(pg: &PgServer, config: &Path) {
    let out = egodrive(pg)
        .args(["study", "--create-only", "--quiet", "--storage", &pg.url, "--config"])
        .arg(config)
        .output()
        .expect("runs study --create-only");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

fn worker(pg: &PgServer, study: &str, id: &str, lease_s: f64, log: &Path) -> Child {
    let err = std::fs::File::create(log).expect("creates the worker log");
    egodrive(pg)
        .args(["worker", "--quiet", "--storage", &pg.url, "--study", study, "--slots", "1", "--worker-id", id])
        .args(["--lease-s", &lease_s.to_string(), "--heartbeat-s", &(lease_s / 4.0).to_string()])
        .stdout(Stdio::null())
        .stderr(err)
        .spawn()
        .expect("starts a worker")
}

fn store(pg: &PgServer, study: &str) -> PostgresStore {
    let url = pg.url.replace("egodrive@", &format!("egodrive:{}@", pg.password));
    PostgresStore::open(&url, study).expect("opens the study")
}

fn wait_all(children: &mut [(String, Child)]) -> Vec<(String, std::process::ExitStatus)> {
    let t = Instant::now();
    let mut out = Vec::new();
    for (id, c) in children.iter_mut() {
        loop {
            if let Some(s) = c.try_wait().expect("polls") {
                out.push((id.clone(), s));
                break;
            }
            if t.elapsed() > WATCHDOG {
                for (_, c) in children.iter_mut() {
                    let _ = c.kill();
                }
                panic!("workers did not finish within {WATCHDOG:?}");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    out
}

/// Every trial is done (complete), failed with a reason, and none started past the cap.
fn assert_accounted(trials: &[TrialRecord], total: usize, cap: u32) {
    assert_eq!(trials.len(), total, "budget not met exactly");
    assert_eq!(trials.iter().map(|t| t.number).collect::<Vec<_>>(), (1..=total as u64).collect::<Vec<_>>());
    for t in trials {
        match t.state {
            TrialState::Complete => assert!(t.value.is_some_and(f64::is_finite), "{t:?}"),
            TrialState::Failed => assert!(t.error.as_deref().is_some_and(|e| !e.is_empty()), "{t:?}"),
            _ => panic!("trial {} left {:?}", t.number, t.state),
        }
        assert!((1..=cap).contains(&t.attempts), "trial {} started {} times", t.number, t.attempts);
        assert!(t.worker.is_some(), "trial {} has no worker", t.number);
    }
}

fn assert_no_password_in_logs(dir: &Path, password: &str) {
    for e in std::fs::read_dir(dir).expect("lists").flatten() {
        if e.path().extension().is_some_and(|x| x == "log") {
            let text = std::fs::read_to_string(e.path()).unwrap_or_default();
            assert!(!text.contains(password), "{} logs the password", e.path().display());
        }
    }
}

/// Four worker processes finish a study together: every trial done exactly once (one
/// evaluation each, attempt 1), several workers share the work, EGO asks come one at a time
/// (distinct batches, q = 4 in batch mode), and the initial design and its values equal a
/// single-machine SQLite run's with the same seed.
#[test]
fn four_workers_finish_a_study_each_trial_once_with_the_single_machine_design() {
    let Some(pg) = PgServer::start() else { return };
    let dir = tempfile::tempdir().expect("tempdir");
    let (total, initial) = (16, 8);
    // The single-machine reference (its own directory, so its evaluations are not counted).
    let single = tempfile::tempdir().expect("tempdir");
    let single_config = study_file(single.path(), "four", total, initial, 0, "batch");
    let db = single.path().join("four.sqlite");
    let out = Command::new(BIN)
        .args(["study", "--quiet", "--config"])
        .arg(&single_config)
        .arg("--storage")
        .arg(&db)
        .env_remove("EGODRIVE_STORAGE")
        .output()
        .expect("runs the single-machine study");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let reference = SqliteStore::open(&db).expect("opens").trials().expect("reads");

    let config = study_file(dir.path(), "four", total, initial, 250, "batch");
    create(&pg, &config);
    let mut workers: Vec<(String, Child)> = (0..4)
        .map(|i| {
            let id = format!("w{i}");
            let c = worker(&pg, "four", &id, 10.0, &dir.path().join(format!("{id}.log")));
            (id, c)
        })
        .collect();
    for (id, status) in wait_all(&mut workers) {
        let log = std::fs::read_to_string(dir.path().join(format!("{id}.log"))).unwrap_or_default();
        assert!(status.success(), "worker {id} failed: {log}");
    }
    let s = store(&pg, "four");
    let trials = s.trials().expect("reads");
    assert_accounted(&trials, total, 1);
    assert!(trials.iter().all(|t| t.state == TrialState::Complete && t.attempts == 1), "{trials:#?}");
    let evals = evaluations(dir.path());
    assert_eq!(evals.len(), total);
    assert!(evals.values().all(|&n| n == 1), "a trial ran more than once: {evals:?}");
    let by_worker: std::collections::BTreeSet<&str> = trials.iter().filter_map(|t| t.worker.as_deref()).collect();
    assert!(by_worker.len() >= 3, "work was not shared: {by_worker:?}");
    // Batch schedule, q = 4: two EGO rounds of four, then the closing fit.
    let ego: Vec<&TrialRecord> = trials.iter().filter(|t| t.phase == Phase::Ego).collect();
    assert_eq!(ego.len(), total - initial);
    for k in 0..2u64 {
        assert_eq!(
            ego.iter().filter(|t| t.ask_batch == Some(k + 1)).count(),
            4,
            "ask {} was not one batch of q",
            k + 1
        );
    }
    let fits = s.fits().expect("reads");
    assert_eq!(fits.iter().map(|f| f.ask_batch).collect::<Vec<_>>(), vec![1, 2, 3]);
    assert_eq!(fits.last().map(|f| f.finished_trials), Some(total));
    // The initial design (points, trial seeds and values) is the single-machine run's.
    let init: Vec<&TrialRecord> = trials.iter().filter(|t| t.phase == Phase::Initial).collect();
    let ref_init: Vec<&TrialRecord> = reference.iter().filter(|t| t.phase == Phase::Initial).collect();
    assert_eq!(init.len(), initial);
    for (a, b) in init.iter().zip(&ref_init) {
        assert_eq!((a.number, &a.unit, &a.params, a.seed, a.value), (b.number, &b.unit, &b.params, b.seed, b.value));
    }
    // `trials` reads the same store (as `report` does) and nothing logged the password.
    let out = egodrive(&pg).args(["trials", "--csv", "--study", &pg.url, "--name", "four"]).output().expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(String::from_utf8_lossy(&out.stdout).lines().count(), total + 1);
    assert_no_password_in_logs(dir.path(), &pg.password);
}

/// A worker killed with SIGKILL mid-trial: its child dies with it, its lease expires (2 s), the
/// coordinator requeues the trial and another worker finishes it (attempt 2); every other trial
/// ran once.
#[test]
fn a_killed_workers_trial_is_reclaimed_after_its_lease_and_finished_by_another() {
    let Some(pg) = PgServer::start() else { return };
    let dir = tempfile::tempdir().expect("tempdir");
    let (total, initial) = (10, 8);
    let config = study_file(dir.path(), "reclaim", total, initial, 700, "async");
    create(&pg, &config);
    let mut workers: Vec<(String, Child)> = (0..3)
        .map(|i| {
            let id = format!("r{i}");
            let c = worker(&pg, "reclaim", &id, 2.0, &dir.path().join(format!("{id}.log")));
            (id, c)
        })
        .collect();
    let s = store(&pg, "reclaim");
    // The victim: a worker that is not the coordinator, while its trial's objective runs (a
    // claimed trial whose child has not started yet would not show the child dying with it).
    let mut victim: Option<(usize, u64)> = None;
    wait_for("a non-coordinator worker running a trial", WATCHDOG, || {
        let Some(coord) = s.coordinator().expect("reads") else { return false };
        let trials = s.trials().expect("reads");
        let started = evaluations(dir.path());
        victim = workers.iter().enumerate().filter(|(_, (id, _))| *id != coord.worker_id).find_map(|(i, (id, _))| {
            trials
                .iter()
                .find(|t| {
                    t.state == TrialState::Running
                        && t.worker.as_deref() == Some(id.as_str())
                        && started.get(&t.number) == Some(&1)
                })
                .map(|t| (i, t.number))
        });
        victim.is_some()
    });
    let (i, number) = victim.expect("found");
    let (victim_id, mut child) = workers.remove(i);
    sigkill(&mut child);
    let killed_at = Instant::now();
    for (id, status) in wait_all(&mut workers) {
        let log = std::fs::read_to_string(dir.path().join(format!("{id}.log"))).unwrap_or_default();
        assert!(status.success(), "worker {id} failed: {log}");
    }
    let trials = s.trials().expect("reads");
    assert_accounted(&trials, total, 3);
    let t = &trials[(number - 1) as usize];
    assert_eq!((t.state, t.attempts), (TrialState::Complete, 2), "{t:?}");
    assert_ne!(t.worker.as_deref(), Some(victim_id.as_str()), "the killed worker finished it");
    assert!(t.finished_at.is_some());
    assert!(killed_at.elapsed() > Duration::from_secs(2), "finished before the lease could expire");
    let evals = evaluations(dir.path());
    assert_eq!(evals.get(&number), Some(&2), "{evals:?}");
    for other in trials.iter().filter(|t| t.number != number) {
        assert_eq!((other.state, other.attempts), (TrialState::Complete, 1), "{other:?}");
        assert_eq!(evals.get(&other.number), Some(&1));
    }
    let log = std::fs::read_to_string(dir.path().join("r0.log")).unwrap_or_default()
        + &std::fs::read_to_string(dir.path().join("r1.log")).unwrap_or_default()
        + &std::fs::read_to_string(dir.path().join("r2.log")).unwrap_or_default();
    assert!(log.contains(&format!("trial {number}: lease expired, requeued")), "{log}");
    assert_no_password_in_logs(dir.path(), &pg.password);
}

/// The coordinator killed with SIGKILL during the EGO phase: another worker takes the advisory
/// lock, goes on proposing, and the study finishes with every trial accounted for.
#[test]
fn a_killed_coordinator_is_replaced_and_the_study_finishes() {
    let Some(pg) = PgServer::start() else { return };
    let dir = tempfile::tempdir().expect("tempdir");
    let (total, initial) = (14, 6);
    let config = study_file(dir.path(), "takeover", total, initial, 300, "async");
    create(&pg, &config);
    let mut workers: Vec<(String, Child)> = (0..3)
        .map(|i| {
            let id = format!("c{i}");
            let c = worker(&pg, "takeover", &id, 2.0, &dir.path().join(format!("{id}.log")));
            (id, c)
        })
        .collect();
    let s = store(&pg, "takeover");
    wait_for("the EGO phase", WATCHDOG, || s.trials().expect("reads").iter().any(|t| t.phase == Phase::Ego));
    let first = s.coordinator().expect("reads").expect("a coordinator").worker_id;
    let created_before = s.trials().expect("reads").len();
    assert!(created_before < total, "the budget was proposed before the kill");
    let i = workers.iter().position(|(id, _)| *id == first).expect("the coordinator is one of ours");
    let (_, mut child) = workers.remove(i);
    sigkill(&mut child);
    for (id, status) in wait_all(&mut workers) {
        let log = std::fs::read_to_string(dir.path().join(format!("{id}.log"))).unwrap_or_default();
        assert!(status.success(), "worker {id} failed: {log}");
    }
    let second = s.coordinator().expect("reads").expect("a coordinator").worker_id;
    assert_ne!(second, first, "nobody took over");
    let log = std::fs::read_to_string(dir.path().join(format!("{second}.log"))).unwrap_or_default();
    assert!(log.contains("coordinating study"), "{log}");
    let trials = s.trials().expect("reads");
    assert_accounted(&trials, total, 3);
    assert_eq!(trials.iter().filter(|t| t.phase == Phase::Ego).count(), total - initial);
    assert!(trials.iter().all(|t| t.state == TrialState::Complete), "{trials:#?}");
    // Proposals after the kill came from the new coordinator, in new ask batches.
    let fits = s.fits().expect("reads");
    let batches: Vec<u64> = fits.iter().map(|f| f.ask_batch).collect();
    assert_eq!(batches, (1..=batches.len() as u64).collect::<Vec<_>>());
    assert_no_password_in_logs(dir.path(), &pg.password);
}
