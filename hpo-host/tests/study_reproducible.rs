//! A batch study is reproducible by its seed (issue #52): the same trials for any `workers` at a
//! fixed `q`, and after a SIGKILL and resume, even when the children finish out of order. Runs
//! the real `egodrive-hpo` binary on a shell command objective and reads the real SQLite file.
#![cfg(unix)]

use egodrive_study::storage::{SqliteStore, StudyStore, TrialRecord, TrialState};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_egodrive-hpo");
const WATCHDOG: Duration = Duration::from_secs(120);
const TOTAL: usize = 16;

/// A deterministic objective whose children finish in the reverse of their start order within
/// every group of four trials: trial n sleeps (4 − (n−1) mod 4) · 60 ms, so with several slots
/// higher-numbered trials report first.
fn study_file(workers: usize) -> String {
    format!(
        r#"
name = "repro"
direction = "minimize"
seed = 5
workers = {workers}
q = 2
schedule = "batch"
[budget]
total = {TOTAL}
initial = 8
[objective]
kind = "command"
program = "sh"
args = ["-c", """
cat >/dev/null
sleep 0.$(( (4 - (EGODRIVE_TRIAL - 1) % 4) * 6 ))
awk -v x="$EGODRIVE_PARAM_X" -v y="$EGODRIVE_PARAM_Y" 'BEGIN {{ printf "%.17g\\n", (x - 0.3)^2 + (y - 0.7)^2 + 0.1 * sin(7 * x * y) }}'
"""]
[space]
[[space.parameter]]
name = "x"
type = "float"
low = 0.0
high = 1.0
[[space.parameter]]
name = "y"
type = "float"
low = 0.0
high = 1.0
"#
    )
}

fn start(dir: &Path, workers: usize) -> (Child, PathBuf) {
    let config = dir.join(format!("w{workers}.toml"));
    std::fs::write(&config, study_file(workers)).expect("writes the study file");
    let db = dir.join(format!("w{workers}.sqlite"));
    let child = Command::new(BIN)
        .args(["study", "--quiet", "--no-report", "--config"])
        .arg(&config)
        .arg("--storage")
        .arg(&db)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starts the study");
    (child, db)
}

fn wait(mut child: Child) -> std::process::Output {
    let t = Instant::now();
    while child.try_wait().expect("polls").is_none() {
        if t.elapsed() > WATCHDOG {
            let _ = child.kill();
            panic!("study did not finish within {WATCHDOG:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().expect("collects")
}

fn trials(db: &Path) -> Vec<TrialRecord> {
    SqliteStore::open(db).expect("opens").trials().expect("reads")
}

/// A trial's number, unit point and parameters (bits), seed and value (bits).
type Fingerprint = (u64, Vec<u64>, Vec<u64>, u64, Option<u64>);

/// What must not depend on scheduling: each trial's point, parameters, seed and value, to the bit.
fn fingerprint(ts: &[TrialRecord]) -> Vec<Fingerprint> {
    ts.iter()
        .map(|t| {
            (
                t.number,
                t.unit.iter().map(|u| u.to_bits()).collect(),
                t.params.iter().map(|p| p.to_bits()).collect(),
                t.seed,
                t.value.map(f64::to_bits),
            )
        })
        .collect()
}

fn run_to_end(dir: &Path, workers: usize) -> Vec<TrialRecord> {
    let (child, db) = start(dir, workers);
    let out = wait(child);
    assert!(out.status.success(), "workers = {workers}: {}", String::from_utf8_lossy(&out.stderr));
    let ts = trials(&db);
    assert_eq!(ts.len(), TOTAL);
    assert!(ts.iter().all(|t| t.state == TrialState::Complete), "{ts:#?}");
    ts
}

#[test]
fn a_batch_study_gives_the_same_trials_for_any_workers_and_after_a_kill() {
    let dir = tempfile::tempdir().expect("tempdir");
    let one = run_to_end(dir.path(), 1);
    let reference = fingerprint(&one);
    for workers in [2, 4] {
        let ts = run_to_end(dir.path(), workers);
        // The slow low-numbered children really did finish after higher-numbered ones.
        if workers == 4 {
            let inverted = ts.windows(2).any(|w| w[0].finished_at > w[1].finished_at);
            assert!(inverted, "children finished in number order; the test proves nothing");
        }
        assert_eq!(fingerprint(&ts), reference, "workers = {workers} changed the study");
    }

    // Killed in the EGO phase with trials running, then resumed: the same study again.
    let sub = dir.path().join("killed");
    std::fs::create_dir(&sub).expect("mkdir");
    let (child, db) = start(&sub, 2);
    let pid = child.id() as i32;
    let t = Instant::now();
    loop {
        assert!(t.elapsed() < WATCHDOG, "study never reached the kill point");
        if db.exists() {
            let ts = trials(&db);
            let done = ts.iter().filter(|t| t.state.is_finished()).count();
            let running = ts.iter().filter(|t| t.state == TrialState::Running).count();
            if done >= 9 && running >= 1 {
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    // SAFETY: kill(2) on the pid of a child we spawned and have not reaped.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0, "kill failed");
    assert!(!wait(child).status.success(), "the study was not killed");
    assert!(trials(&db).len() < TOTAL || trials(&db).iter().any(|t| !t.state.is_finished()));
    let resumed = run_to_end(&sub, 2);
    assert!(resumed.iter().any(|t| t.attempts == 2), "no trial was interrupted");
    assert_eq!(fingerprint(&resumed), reference, "kill and resume changed the study");
}
