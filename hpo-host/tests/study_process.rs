//! End-to-end studies through the real `egodrive-hpo` binary, trial children and SQLite file
//! (Unix only: the resume test sends SIGKILL).
#![cfg(unix)]

use egodrive_study::storage::{SqliteStore, StudyStore, TrialRecord, TrialState};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_egodrive-hpo");
/// Watchdog: no study here may take longer.
const WATCHDOG: Duration = Duration::from_secs(240);

fn write_study(dir: &Path, body: &str) -> PathBuf {
    let path = dir.join("study.toml");
    std::fs::write(&path, body).expect("writes the study file");
    path
}

fn start(config: &Path, db: &Path) -> Child {
    Command::new(BIN)
        .args(["study", "--quiet", "--config"])
        .arg(config)
        .arg("--storage")
        .arg(db)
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

fn trials(db: &Path) -> Vec<TrialRecord> {
    SqliteStore::open(db).expect("opens").trials().expect("reads")
}

const KILLED_STUDY: &str = r#"
name = "killed"
direction = "minimize"
seed = 11
workers = 2
q = 2
[budget]
total = 14
initial = 8
[objective]
kind = "synthetic"
function = "branin"
delay_ms = 300
"#;

/// A study killed with SIGKILL mid-run and restarted loses no trial and repeats none: every
/// trial finished before the kill keeps its result and timestamps, the interrupted ones run
/// again (attempt 2), and the budget is met exactly.
#[test]
fn a_sigkilled_study_resumes_without_losing_or_repeating_trials() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = write_study(dir.path(), KILLED_STUDY);
    let db = dir.path().join("killed.sqlite");
    let child = start(&config, &db);
    let pid = child.id() as i32;
    let t = Instant::now();
    // Kill once some trials are done and some are running.
    loop {
        assert!(t.elapsed() < WATCHDOG, "study never reached the kill point");
        if db.exists() {
            let ts = trials(&db);
            let done = ts.iter().filter(|t| t.state == TrialState::Complete).count();
            let running = ts.iter().filter(|t| t.state == TrialState::Running).count();
            if done >= 5 && running >= 1 {
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // SAFETY: kill(2) on the pid of a child we spawned and have not reaped.
    let rc = unsafe { libc::kill(pid, libc::SIGKILL) };
    assert_eq!(rc, 0, "kill failed");
    let out = wait_with_watchdog(child);
    assert!(!out.status.success(), "the study was not killed");
    let before = trials(&db);
    let done_before: Vec<TrialRecord> = before.iter().filter(|t| t.state == TrialState::Complete).cloned().collect();
    let interrupted: Vec<u64> = before.iter().filter(|t| t.state == TrialState::Running).map(|t| t.number).collect();
    assert!(!interrupted.is_empty() && done_before.len() < 14);

    let out = wait_with_watchdog(start(&config, &db));
    assert!(out.status.success(), "resumed study failed: {}", String::from_utf8_lossy(&out.stderr));
    let after = trials(&db);
    assert_eq!(after.len(), 14, "budget not met exactly");
    assert_eq!(after.iter().map(|t| t.number).collect::<Vec<_>>(), (1..=14).collect::<Vec<u64>>());
    assert!(after.iter().all(|t| t.state == TrialState::Complete), "{after:#?}");
    for old in &done_before {
        let new = &after[(old.number - 1) as usize];
        assert_eq!(new, old, "finished trial {} changed on resume", old.number);
        assert_eq!(new.attempts, 1);
    }
    for n in &interrupted {
        assert_eq!(after[(*n - 1) as usize].attempts, 2, "interrupted trial {n} not rerun exactly once");
    }
    for (i, a) in after.iter().enumerate() {
        for b in &after[..i] {
            assert_ne!(a.unit, b.unit, "trials {} and {} have the same point", a.number, b.number);
        }
    }
    assert_eq!(after.iter().filter(|t| t.phase == egodrive_study::storage::Phase::Initial).count(), 8);
    // Every trial's child reported the curve it computed.
    assert!(after.iter().all(|t| t.curve.len() == 1 && t.curve[0] == t.value.expect("complete")));
    // The finished study wrote its report next to its file, covering every trial.
    let trials_csv =
        std::fs::read_to_string(dir.path().join("killed-report").join("trials.csv")).expect("report written");
    assert_eq!(trials_csv.lines().count(), 1 + 14, "{trials_csv}");
    assert!(dir.path().join("killed-report").join("report.html").is_file());
}

/// A command objective that crashes on one trial and prints NaN on another: both are recorded
/// as failed with their reason, and the study still spends its whole budget.
#[test]
fn failed_and_nan_trials_are_recorded_and_the_study_goes_on() {
    let dir = tempfile::tempdir().expect("tempdir");
    let script = r#"case $EGODRIVE_TRIAL in 2) exit 7;; 4) echo NaN; exit 0;; esac; echo "$EGODRIVE_PARAM_A $EGODRIVE_PARAM_B" | awk '{ printf "{\"value\": %f, \"curve\": [1, %f]}\n", ($1-0.3)^2 + ($2-3)^2, ($1-0.3)^2 + ($2-3)^2 }'"#;
    let script_path = dir.path().join("objective.sh");
    std::fs::write(&script_path, script).expect("writes the script");
    let body = format!(
        r#"
name = "cmd"
direction = "minimize"
seed = 2
workers = 2
schedule = "async"
[budget]
total = 12
initial_fraction = 0.5
[objective]
kind = "command"
program = "sh"
args = [{script:?}]
timeout_s = 30
[space]
[[space.parameter]]
name = "a"
type = "float"
low = 0.0
high = 1.0
[[space.parameter]]
name = "b"
type = "int"
low = 1
high = 5
"#,
        script = script_path.display().to_string()
    );
    let config = write_study(dir.path(), &body);
    let db = dir.path().join("cmd.sqlite");
    let out = wait_with_watchdog(start(&config, &db));
    assert!(out.status.success(), "study failed: {}", String::from_utf8_lossy(&out.stderr));
    let ts = trials(&db);
    assert_eq!(ts.len(), 12);
    assert_eq!(ts[1].state, TrialState::Failed);
    assert!(ts[1].error.as_deref().is_some_and(|e| e.contains("exit")), "{:?}", ts[1].error);
    assert_eq!(ts[3].state, TrialState::Failed);
    assert!(ts[3].error.as_deref().is_some_and(|e| e.contains("not finite")), "{:?}", ts[3].error);
    let complete: Vec<&TrialRecord> = ts.iter().filter(|t| t.state == TrialState::Complete).collect();
    assert_eq!(complete.len(), 10);
    for t in &complete {
        // Integers reach the child as integers and the stored value is what it computed.
        assert_eq!(t.params[1].fract(), 0.0);
        let expect = (t.params[0] - 0.3).powi(2) + (t.params[1] - 3.0).powi(2);
        assert!((t.value.expect("complete") - expect).abs() < 1e-5);
        assert_eq!(t.curve.len(), 2);
    }
    // The CSV export lists every trial with a column per parameter.
    let csv = Command::new(BIN).args(["trials", "--csv", "--study"]).arg(&db).output().expect("runs");
    assert!(csv.status.success());
    let text = String::from_utf8(csv.stdout).expect("utf-8");
    assert!(text.lines().next().is_some_and(|h| h.starts_with("number,phase,state,value,a,b,")));
    assert_eq!(text.lines().count(), 13);
}

/// The RL objective end to end: each trial is a real `egodrive-hpo train --trial` child that
/// trains a (tiny) PPO policy on the simulator through the runtime and reports its best
/// mean return and learning curve, which the study stores.
#[test]
fn a_ppo_study_trains_real_policies() {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(
        dir.path().join("tiny-train.toml"),
        "seed = 3\n[ppo]\nbatch_size = 32\nbuffer_size = 96\ntime_horizon = 16\nmax_updates = 2\n\
         [network]\ndownsample = 4\nconv1_channels = 4\nconv2_channels = 8\nactor_hidden = [16, 16]\ncritic_hidden = [16, 16]\n\
         [sim]\nagents = 2\nmax_episode_steps = 30\n",
    )
    .expect("writes the training config");
    let study = write_study(
        dir.path(),
        r#"
name = "ppo-tiny"
direction = "maximize"
seed = 5
workers = 1
[budget]
total = 3
initial = 2
[objective]
kind = "ppo-trainer"
config = "tiny-train.toml"
timeout_s = 200
[space]
[[space.parameter]]
name = "batch_size"
type = "int"
low = 32
high = 48
[[space.parameter]]
name = "learning_rate"
type = "float"
low = 1e-4
high = 1e-3
scale = "log10"
"#,
    );
    let db = dir.path().join("ppo.sqlite");
    let child = Command::new(BIN)
        .current_dir(dir.path())
        .args(["study", "--quiet", "--config"])
        .arg(&study)
        .arg("--storage")
        .arg(&db)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starts the study");
    let out = wait_with_watchdog(child);
    assert!(out.status.success(), "study failed: {}", String::from_utf8_lossy(&out.stderr));
    let store = SqliteStore::open(&db).expect("opens");
    let trials = store.trials().expect("lists trials");
    assert_eq!(trials.len(), 3);
    for t in &trials {
        assert_eq!(t.state, TrialState::Complete, "{t:?}");
        assert!(t.value.is_some_and(f64::is_finite));
        assert_eq!(t.curve.len(), 2, "one mean return per update");
        let run = dir.path().join(format!("runs/trial-{}", t.number));
        assert!(run.join("best.policy").exists() && run.join("metrics.csv").exists(), "{run:?}");
    }
}

/// The optimiser benchmark accepts a command objective and prints its JSON summary.
#[test]
fn the_benchmark_runs_a_command_objective() {
    let dir = tempfile::tempdir().expect("tempdir");
    let space = dir.path().join("space.toml");
    std::fs::write(
        &space,
        "[[parameter]]\nname = \"a\"\ntype = \"float\"\nlow = -1.0\nhigh = 1.0\n\n[[parameter]]\nname = \"b\"\ntype = \"float\"\nlow = -1.0\nhigh = 1.0\n",
    )
    .expect("writes");
    let out = Command::new(BIN)
        .args([
            "bench",
            "optimizer",
            "--init",
            "6",
            "--iters",
            "3",
            "--q",
            "2",
            "--seeds",
            "2",
            "--threshold",
            "0.5",
            "--space",
        ])
        .arg(&space)
        .args([
            "--command",
            "sh",
            "-c",
            r#"echo "$EGODRIVE_PARAM_A $EGODRIVE_PARAM_B" | awk '{ print $1*$1 + $2*$2 }'"#,
        ])
        .output()
        .expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(report["runs"], 2);
    assert_eq!(report["evaluations"], 12);
    let best = report["median_best"].as_f64().expect("number");
    assert!((0.0..0.5).contains(&best), "median best {best}");
}
