//! A training run killed with SIGKILL continues from its last checkpoint: no update is lost
//! or repeated, the updates before the kill are kept as they were, and the run's files
//! (metrics, best and final policies, learning curve) are complete. Then `eval` scores the
//! result on held-out seeds.
#![cfg(unix)]

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_egodrive-hpo");
const UPDATES: usize = 6;

fn config(dir: &Path) -> std::path::PathBuf {
    let path = dir.join("tiny-train.toml");
    std::fs::write(
        &path,
        format!(
            "seed = 11\n[ppo]\nbatch_size = 32\nbuffer_size = 96\ntime_horizon = 16\nmax_updates = {UPDATES}\npatience = 100\n\
             [network]\ndownsample = 4\nconv1_channels = 4\nconv2_channels = 8\nactor_hidden = [16, 16]\ncritic_hidden = [16, 16]\n\
             [sim]\nagents = 2\nmax_episode_steps = 30\n"
        ),
    )
    .expect("writes the training config");
    path
}

/// The data rows of the run's metrics.csv (none before the run has written it).
fn metric_rows(run: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(run.join("metrics.csv")).unwrap_or_default();
    text.lines().skip(1).map(str::to_owned).collect()
}

/// The update number and the deterministic columns of a metrics row (wall-clock columns such
/// as steps/s differ between runs).
fn update_of(row: &str) -> usize {
    row.split(',').next().and_then(|v| v.parse().ok()).expect("update column")
}

#[test]
fn a_killed_training_run_resumes_from_its_checkpoint() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cfg = config(dir.path());
    let run = dir.path().join("run");
    let mut child = Command::new(BIN)
        .args(["train", "--quiet", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&run)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("starts training");
    // Kill it once two updates are checkpointed (and before it finishes).
    let started = Instant::now();
    loop {
        if metric_rows(&run).len() >= 2 || matches!(child.try_wait(), Ok(Some(_))) {
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(300), "no checkpoint within 300 s");
        std::thread::sleep(Duration::from_millis(20));
    }
    let finished_early = matches!(child.try_wait(), Ok(Some(_)));
    // SAFETY: kill(2) on the pid of a child we own.
    unsafe { libc::kill(child.id() as i32, libc::SIGKILL) };
    let _ = child.wait();
    assert!(!finished_early, "the run finished before it could be killed; make it longer");
    let before = metric_rows(&run);
    assert!(run.join("checkpoint.bin").exists());
    assert!(before.len() < UPDATES, "killed mid-run");

    let out = Command::new(BIN)
        .args(["train", "--quiet", "--resume", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&run)
        .output()
        .expect("resumes");
    assert!(out.status.success(), "resume failed: {}", String::from_utf8_lossy(&out.stderr));
    let after = metric_rows(&run);
    let updates: Vec<usize> = after.iter().map(|r| update_of(r)).collect();
    assert_eq!(updates, (0..UPDATES).collect::<Vec<_>>(), "every update exactly once");
    // The checkpointed updates are kept byte for byte (the CSV is rewritten from the
    // checkpoint, so a row written after the last checkpoint may be redone).
    let kept = before.len().min(after.len()) - 1;
    assert_eq!(before[..kept], after[..kept]);
    for f in ["best.policy", "final.policy", "learning_curve.svg", "config.toml"] {
        assert!(run.join(f).exists(), "{f} missing");
    }

    // A different config cannot continue the run.
    let other = dir.path().join("other.toml");
    std::fs::write(&other, std::fs::read_to_string(&cfg).unwrap().replace("seed = 11", "seed = 12")).unwrap();
    let refused = Command::new(BIN)
        .args(["train", "--quiet", "--resume", "--config"])
        .arg(&other)
        .arg("--out")
        .arg(&run)
        .output()
        .expect("runs");
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("different config"));

    // The trained policy evaluates on held-out seeds, with the run's own config.
    let eval = Command::new(BIN)
        .args(["eval", "--seeds", "2", "--policy"])
        .arg(run.join("best.policy"))
        .output()
        .expect("evaluates");
    assert!(eval.status.success(), "eval failed: {}", String::from_utf8_lossy(&eval.stderr));
    let report: serde_json::Value = serde_json::from_slice(&eval.stdout).expect("eval prints JSON");
    assert_eq!(report["episodes"], 4, "2 seeds × 2 agents");
    assert_eq!(report["seeds"][0], 1_000_000);
    assert!(report["mean_return"].as_f64().is_some_and(f64::is_finite));
    // What the cage did: a share of decisions for every rule, and the interventions among them.
    let rules = report["safety_rules"].as_object().expect("safety_rules is an object");
    assert_eq!(rules.len(), egodrive_shared::SafetyRule::ALL.len(), "{rules:?}");
    let share = |v: &serde_json::Value| v.as_f64().filter(|s| (0.0..=1.0).contains(s));
    assert!(rules.values().all(|v| share(v).is_some()), "{rules:?}");
    let interventions = share(&report["intervention_rate"]).expect("intervention_rate in [0, 1]");
    let largest_but_clamp = rules.iter().filter(|(k, _)| *k != "ActionClamped").filter_map(|(_, v)| v.as_f64());
    assert!(largest_but_clamp.fold(0.0, f64::max) <= interventions + 1e-6, "{report}");

    // The references on seeds of the caller's choosing: the policy, the baseline, a standing car
    // and the random driver through the same cage, in one JSON, all on the same seeds.
    let refs = Command::new(BIN)
        .args(["eval", "--seeds", "1", "--first-seed", "7", "--max-episode-steps", "200", "--references", "--policy"])
        .arg(run.join("best.policy"))
        .output()
        .expect("evaluates");
    assert!(refs.status.success(), "eval failed: {}", String::from_utf8_lossy(&refs.stderr));
    let all: serde_json::Value = serde_json::from_slice(&refs.stdout).expect("eval prints JSON");
    for who in ["policy", "baseline", "standing", "random_caged", "random"] {
        assert_eq!(all[who]["seeds"], serde_json::json!([7]), "{who}: {all}");
    }
    // The standing car never gets far; the baseline drives on.
    let distance = |who: &str| all[who]["mean_distance"].as_f64().expect("distance");
    assert!(distance("standing") < 50.0 && distance("baseline") > 5.0 * distance("standing"), "{all}");
}
