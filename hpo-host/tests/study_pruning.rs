//! Studies that stop hopeless trials (issue #51), end to end through the real `egodrive-hpo`
//! binary, real trial children, a real SQLite file and a real PostgreSQL server (started by the
//! test on loopback, as `postgres_workers.rs` does; skipped where PostgreSQL is not installed
//! unless `EGODRIVE_REQUIRE_POSTGRES=1`).
//!
//! The objective is a shell script: trial `x` reports `{"step": s, "value": x·s}` for s = 1..12,
//! one line every `step_ms`, then prints its final value `12·x` (maximised), so the rungs rank
//! trials by `x`. It appends its trial number to an evaluation log first, so the tests count how
//! often each trial really ran; with `sleeper`, it also starts a background `sleep` (its own
//! child) and writes that pid down, to show a pruned trial leaves no orphan.
#![cfg(unix)]

#[path = "support/children.rs"]
mod children;
#[path = "../study/tests/support/pg_server.rs"]
mod pg_server;

use children::{BIN, egodrive, evaluations, sigkill, wait_for};
use egodrive_study::storage::postgres::PostgresStore;
use egodrive_study::storage::{RungDecision, SqliteStore, StudyStore, TrialRecord, TrialState};
use pg_server::PgServer;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Watchdog: no study here may take longer.
const WATCHDOG: Duration = Duration::from_secs(240);
/// Steps of a full trial.
const STEPS: u64 = 12;

/// A study file in `dir`: ASHA with η = 2 and rungs at 3 and 6 of 12 steps.
fn study_file(dir: &Path, name: &str, total: usize, initial: usize, step_ms: u64, sleeper: bool) -> PathBuf {
    let log = dir.join("evaluations.log");
    let pids = dir.join("pids");
    std::fs::create_dir_all(&pids).expect("creates the pid folder");
    let sleep_s = step_ms as f64 / 1000.0;
    let (start_sleeper, stop_sleeper) = if sleeper {
        (format!("sleep 600 & echo $! > '{}/'$EGODRIVE_TRIAL; ", pids.display()), "kill $! 2>/dev/null; ")
    } else {
        (String::new(), "")
    };
    let script = format!(
        "echo $EGODRIVE_TRIAL >> '{}'; {start_sleeper}s=1; while [ $s -le {STEPS} ]; do \
         awk -v x=$EGODRIVE_PARAM_X -v s=$s 'BEGIN {{ printf \"{{\\\"step\\\": %d, \\\"value\\\": %.6f}}\\n\", s, x * s }}'; \
         sleep {sleep_s}; s=$((s + 1)); done; {stop_sleeper}\
         awk -v x=$EGODRIVE_PARAM_X 'BEGIN {{ printf \"%.6f\\n\", x * {STEPS} }}'",
        log.display()
    );
    let body = format!(
        r#"
name = "{name}"
direction = "maximize"
seed = 5
workers = 2
[budget]
total = {total}
initial = {initial}
[pruner]
kind = "asha"
eta = 2
min_resource = 3
max_resource = {STEPS}
[objective]
kind = "command"
program = "sh"
args = ["-c", {script:?}]
timeout_s = 60
[space]
[[space.parameter]]
name = "x"
type = "float"
low = 0.0
high = 1.0
"#
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, body).expect("writes the study file");
    path
}

fn start_study(config: &Path, db: &Path) -> Child {
    Command::new(BIN)
        .args(["study", "--quiet", "--no-report", "--config"])
        .arg(config)
        .arg("--storage")
        .arg(db)
        .env_remove("EGODRIVE_STORAGE")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starts the study")
}

fn wait_with_watchdog(mut child: Child) -> std::process::Output {
    let t = Instant::now();
    loop {
        if child.try_wait().expect("polls").is_some() {
            return child.wait_with_output().expect("collects");
        }
        if t.elapsed() > WATCHDOG {
            let _ = child.kill();
            panic!("study did not finish within {WATCHDOG:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Whether process `pid` is gone (or a zombie waiting to be reaped by init).
fn gone(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        Ok(stat) => stat.rsplit(')').next().is_some_and(|rest| rest.trim_start().starts_with('Z')),
    }
}

/// Every trial finished, complete or pruned; a pruned trial's curve is its intermediate values
/// (x·s for s = 1, 2, …, at least up to the step it reached), a complete one ran all 12 steps;
/// every trial has at most one prune decision, and a pruned trial's is at its pruned step.
fn assert_pruned_study(trials: &[TrialRecord], rungs: &[RungDecision], total: usize) {
    assert_eq!(trials.len(), total, "budget not met exactly");
    for t in trials {
        let x = t.params[0];
        match t.state {
            TrialState::Complete => assert!((t.value.expect("value") - x * STEPS as f64).abs() < 1e-5, "{t:?}"),
            TrialState::Pruned => {
                let step = t.pruned_step.expect("a pruned step");
                assert!([3, 6].contains(&step), "pruned off a rung: {t:?}");
                assert!(t.curve.len() as u64 >= step, "{t:?}");
                for (k, v) in t.curve.iter().enumerate() {
                    assert!((v - x * (k + 1) as f64).abs() < 1e-5, "curve of {t:?}");
                }
                assert!((t.value.expect("value") - x * step as f64).abs() < 1e-5, "{t:?}");
            }
            other => panic!("trial {} left {other:?}", t.number),
        }
        let prunes: Vec<&RungDecision> = rungs.iter().filter(|d| d.trial == t.number && !d.promoted).collect();
        match t.state {
            TrialState::Pruned => {
                assert_eq!(prunes.len(), 1, "trial {} pruned {} times", t.number, prunes.len());
                assert_eq!(Some(prunes[0].step), t.pruned_step);
            }
            _ => assert!(prunes.is_empty(), "a complete trial has a prune decision: {prunes:?}"),
        }
    }
    assert!(trials.iter().any(|t| t.state == TrialState::Pruned), "nothing was pruned: {trials:#?}");
    assert!(trials.iter().any(|t| t.state == TrialState::Complete), "nothing completed: {trials:#?}");
}

/// A pruned trial's child and the process it started are gone (no orphan), its slot goes to
/// the next queued trial while the other slot's trial still runs, and it is stored as pruned
/// with its curve and the step it reached; every trial ran once.
#[test]
fn a_pruned_trial_is_stopped_without_orphans_and_its_slot_is_reused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = study_file(dir.path(), "prune", 10, 7, 150, true);
    let db = dir.path().join("prune.sqlite");
    let out = wait_with_watchdog(start_study(&config, &db));
    assert!(out.status.success(), "study failed: {}", String::from_utf8_lossy(&out.stderr));
    let store = SqliteStore::open(&db).expect("opens");
    let trials = store.trials().expect("reads");
    let rungs = store.rungs().expect("reads");
    assert_pruned_study(&trials, &rungs, 10);
    assert!(evaluations(dir.path()).values().all(|&n| n == 1), "a trial ran twice");
    // No process of a pruned trial is left: its own background child was killed with it.
    for t in trials.iter().filter(|t| t.state == TrialState::Pruned) {
        let pid: u32 = std::fs::read_to_string(dir.path().join("pids").join(t.number.to_string()))
            .expect("the trial wrote its sleeper's pid")
            .trim()
            .parse()
            .expect("a pid");
        wait_for(&format!("trial {}'s background child {pid} to go", t.number), WATCHDOG, || gone(pid));
    }
    // Slot reuse: after some prune, the next trial started while a trial that was running at
    // the prune still ran.
    let reused = trials.iter().filter(|p| p.state == TrialState::Pruned).any(|p| {
        let at = p.finished_at.expect("finished");
        let others_end = trials
            .iter()
            .filter(|o| o.number != p.number && o.started_at.is_some_and(|s| s < at))
            .filter_map(|o| o.finished_at)
            .filter(|&f| f > at)
            .fold(f64::INFINITY, f64::min);
        trials.iter().any(|q| q.started_at.is_some_and(|s| s >= at && s < others_end))
    });
    assert!(reused, "no pruned trial's slot went to the next trial while the other ran: {trials:#?}");
    // The report greys pruned trials and says the ANOVA uses complete trials only.
    let report = dir.path().join("report");
    let out = Command::new(BIN).args(["report", "--study"]).arg(&db).arg("--out").arg(&report).output().expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let md = std::fs::read_to_string(report.join("report.md")).expect("report.md");
    assert!(md.contains("complete trials only") && md.contains("pruned"), "{md}");
}

/// A study killed with SIGKILL after its first rung decisions resumes with them intact: every
/// decision taken before the kill is still there unchanged, a trial pruned before the kill is
/// not run again, and no trial is pruned twice.
#[test]
fn a_sigkilled_study_resumes_with_its_rungs_and_prunes_no_trial_twice() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = study_file(dir.path(), "resume", 12, 8, 120, false);
    let db = dir.path().join("resume.sqlite");
    let mut child = start_study(&config, &db);
    wait_for("a prune, a promotion and a running trial with results", WATCHDOG, || {
        if !db.exists() {
            return false;
        }
        let Ok(s) = SqliteStore::open(&db) else { return false };
        let (Ok(rungs), Ok(trials), Ok(inter)) = (s.rungs(), s.trials(), s.intermediate()) else { return false };
        rungs.iter().any(|d| !d.promoted)
            && rungs.iter().any(|d| d.promoted)
            && trials.iter().any(|t| t.state == TrialState::Running && inter.iter().any(|i| i.trial == t.number))
    });
    sigkill(&mut child);
    let before = SqliteStore::open(&db).expect("opens");
    let rungs_before = before.rungs().expect("reads");
    let trials_before = before.trials().expect("reads");
    let inter_before = before.intermediate().expect("reads");
    drop(before);
    let pruned_before: Vec<&TrialRecord> = trials_before.iter().filter(|t| t.state == TrialState::Pruned).collect();
    assert!(!pruned_before.is_empty());

    let out = wait_with_watchdog(start_study(&config, &db));
    assert!(out.status.success(), "resumed study failed: {}", String::from_utf8_lossy(&out.stderr));
    let after = SqliteStore::open(&db).expect("opens");
    let rungs = after.rungs().expect("reads");
    let trials = after.trials().expect("reads");
    assert_pruned_study(&trials, &rungs, 12);
    for d in &rungs_before {
        assert!(rungs.contains(d), "decision {d:?} was lost or changed on resume");
    }
    for p in &pruned_before {
        assert_eq!(&trials[(p.number - 1) as usize], *p, "pruned trial {} changed on resume", p.number);
    }
    let evals = evaluations(dir.path());
    for p in &pruned_before {
        assert_eq!(evals.get(&p.number), Some(&1), "pruned trial {} ran again", p.number);
    }
    // Intermediate results stored before the kill are kept (a rerun trial writes the same values).
    let inter = after.intermediate().expect("reads");
    for i in &inter_before {
        assert!(
            inter.iter().any(|j| (j.trial, j.step, j.value) == (i.trial, i.step, i.value)),
            "intermediate result {i:?} lost"
        );
    }
}

fn pg_store(pg: &PgServer, study: &str) -> PostgresStore {
    let url = pg.url.replace("egodrive@", &format!("egodrive:{}@", pg.password));
    PostgresStore::open(&url, study).expect("opens the study")
}

fn pg_worker(pg: &PgServer, study: &str, id: &str, log: &Path) -> Child {
    let err = std::fs::File::create(log).expect("creates the worker log");
    egodrive(pg)
        .args(["worker", "--quiet", "--storage", &pg.url, "--study", study, "--slots", "1", "--worker-id", id])
        .args(["--lease-s", "2", "--heartbeat-s", "0.5"])
        .stdout(Stdio::null())
        .stderr(err)
        .spawn()
        .expect("starts a worker")
}

/// A PostgreSQL worker killed with SIGKILL mid-trial, after its trial passed a rung: nothing is
/// lost: the trial's stored intermediate results and its rung decision survive, another worker
/// reruns it after the lease (attempt 2) and finishes or prunes it at a later rung; every other
/// trial ran once, and no trial was pruned twice.
#[test]
fn a_postgres_worker_killed_mid_rung_loses_nothing() {
    let Some(pg) = PgServer::start() else { return };
    let dir = tempfile::tempdir().expect("tempdir");
    let config = study_file(dir.path(), "midrung", 9, 7, 200, false);
    let out = egodrive(&pg)
        .args(["study", "--create-only", "--quiet", "--storage", &pg.url, "--config"])
        .arg(&config)
        .output()
        .expect("runs study --create-only");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut workers: Vec<(String, Child)> = (0..3)
        .map(|i| {
            let id = format!("m{i}");
            let c = pg_worker(&pg, "midrung", &id, &dir.path().join(format!("{id}.log")));
            (id, c)
        })
        .collect();
    let s = pg_store(&pg, "midrung");
    // The victim: a worker that does not coordinate, running a trial promoted at rung 0 whose
    // results past the rung are stored.
    let mut victim: Option<(usize, u64)> = None;
    wait_for("a non-coordinator's trial past its first rung", WATCHDOG, || {
        let Some(coord) = s.coordinator().expect("reads") else { return false };
        let trials = s.trials().expect("reads");
        let rungs = s.rungs().expect("reads");
        let inter = s.intermediate().expect("reads");
        victim = workers.iter().enumerate().filter(|(_, (id, _))| *id != coord.worker_id).find_map(|(i, (id, _))| {
            trials
                .iter()
                .find(|t| {
                    t.state == TrialState::Running
                        && t.worker.as_deref() == Some(id.as_str())
                        && rungs.iter().any(|d| d.trial == t.number && d.rung == 0 && d.promoted)
                        && inter.iter().any(|r| r.trial == t.number && r.step == 4)
                })
                .map(|t| (i, t.number))
        });
        victim.is_some()
    });
    let (i, number) = victim.expect("found");
    let rungs_before = s.rungs().expect("reads");
    let inter_before: Vec<_> = s.intermediate().expect("reads").into_iter().filter(|r| r.trial == number).collect();
    let done_before: Vec<TrialRecord> =
        s.trials().expect("reads").into_iter().filter(|t| t.state.is_finished()).collect();
    let (_, mut child) = workers.remove(i);
    sigkill(&mut child);
    for (id, c) in workers.iter_mut() {
        let t = Instant::now();
        let status = loop {
            if let Some(st) = c.try_wait().expect("polls") {
                break st;
            }
            assert!(t.elapsed() < WATCHDOG, "worker {id} did not finish");
            std::thread::sleep(Duration::from_millis(50));
        };
        let log = std::fs::read_to_string(dir.path().join(format!("{id}.log"))).unwrap_or_default();
        assert!(status.success(), "worker {id} failed: {log}");
    }
    let trials = s.trials().expect("reads");
    let rungs = s.rungs().expect("reads");
    assert_pruned_study(&trials, &rungs, 9);
    for d in &rungs_before {
        assert!(rungs.contains(d), "decision {d:?} was lost or changed");
    }
    for old in &done_before {
        assert_eq!(&trials[(old.number - 1) as usize], old, "finished trial {} changed", old.number);
    }
    let inter = s.intermediate().expect("reads");
    for r in &inter_before {
        assert!(inter.iter().any(|j| (j.trial, j.step, j.value) == (r.trial, r.step, r.value)), "{r:?} lost");
    }
    let t = &trials[(number - 1) as usize];
    assert_eq!(t.attempts, 2, "the killed worker's trial was not rerun once: {t:?}");
    assert!(t.state == TrialState::Complete || t.pruned_step.is_some_and(|s| s > 3), "{t:?}");
    let evals = evaluations(dir.path());
    assert_eq!(evals.get(&number), Some(&2), "{evals:?}");
    assert!(evals.iter().filter(|(n, _)| **n != number).all(|(_, &c)| c == 1), "{evals:?}");
}

/// The PPO objective reports as it goes: `train --trial` prints one intermediate line per update
/// (from the first update with a finished episode on), its best objective so far, and the last
/// of them is the final value it reports.
#[test]
fn a_ppo_trial_prints_its_best_objective_so_far_after_every_update() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = dir.path().join("tiny.toml");
    std::fs::write(
        &config,
        "seed = 11\n[ppo]\nbatch_size = 32\nbuffer_size = 96\ntime_horizon = 16\nmax_updates = 4\npatience = 100\n\
         [network]\ndownsample = 4\nconv1_channels = 4\nconv2_channels = 8\nactor_hidden = [16, 16]\ncritic_hidden = [16, 16]\n\
         [sim]\nagents = 2\nmax_episode_steps = 30\n",
    )
    .expect("writes the training config");
    let mut child = Command::new(BIN)
        .args(["train", "--trial", "--quiet", "--config"])
        .arg(&config)
        .current_dir(dir.path())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starts the trainer");
    use std::io::Write;
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(br#"{"trial": 1, "seed": 3, "params": {}}"#)
        .expect("writes the trial");
    let out = child.wait_with_output().expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout).expect("utf-8");
    let reports: Vec<egodrive_study::objective::Intermediate> =
        stdout.lines().filter_map(egodrive_study::objective::parse_intermediate).collect();
    let result = egodrive_study::objective::parse_output(&stdout).expect("a result line");
    assert!(!reports.is_empty(), "no intermediate line: {stdout}");
    let steps: Vec<u64> = reports.iter().map(|r| r.step).collect();
    let first = steps[0];
    assert_eq!(steps, (first..=4).collect::<Vec<u64>>(), "one line per update: {stdout}");
    assert!(reports.windows(2).all(|w| w[1].value >= w[0].value), "not a best so far: {reports:?}");
    assert_eq!(reports.last().map(|r| r.value), Some(result.value), "{stdout}");
    assert_eq!(result.max_updates, Some(4));
}
