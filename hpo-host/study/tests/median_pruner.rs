//! The median pruner in a real study (issue #51): trials run one at a time as child processes
//! reporting `{"step": s, "value": x·s}` for s = 1..6 (minimised); once two trials are complete,
//! a trial whose value at a step from 2 on is above the complete trials' median there is
//! stopped. With one slot the complete trials before a trial are known, so every decision is.
#![cfg(unix)]

use egodrive_study::storage::{SqliteStore, StudyStore, TrialState};
use egodrive_study::study::{self, StudySpec};
use std::path::Path;

const STUDY: &str = r#"
name = "median"
direction = "minimize"
seed = 3
workers = 1
[budget]
total = 9
initial = 7
[pruner]
kind = "median"
startup_trials = 2
warmup_steps = 2
[objective]
kind = "command"
program = "sh"
args = ["-c", "s=1; while [ $s -le 6 ]; do awk -v x=$EGODRIVE_PARAM_X -v s=$s 'BEGIN { printf \"{\\\"step\\\": %d, \\\"value\\\": %.6f}\\n\", s, x * s }'; sleep 0.1; s=$((s + 1)); done; awk -v x=$EGODRIVE_PARAM_X 'BEGIN { printf \"%.6f\\n\", x * 6 }'"]
timeout_s = 60
[space]
[[space.parameter]]
name = "x"
type = "float"
low = 0.0
high = 1.0
"#;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

#[test]
fn a_trial_above_the_complete_trials_median_is_stopped_after_the_warm_up() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("median.sqlite");
    let plan = StudySpec::from_toml(STUDY).expect("parses").check().expect("valid");
    let mut store = SqliteStore::open(&path).expect("opens");
    let last = study::run(&mut store, &plan, &path, Path::new("unused"), |_| {}).expect("runs");
    let trials = store.trials().expect("reads");
    assert_eq!(trials.len(), 9);
    assert_eq!(last.pruned, trials.iter().filter(|t| t.state == TrialState::Pruned).count());
    for t in &trials {
        let x = t.params[0];
        let prior: Vec<f64> = trials
            .iter()
            .filter(|p| p.number < t.number && p.state == TrialState::Complete)
            .map(|p| p.params[0])
            .collect();
        let expect_pruned = prior.len() >= 2 && x > median(prior.clone());
        match t.state {
            TrialState::Pruned => {
                assert!(expect_pruned, "trial {} (x = {x}) pruned against {prior:?}", t.number);
                let step = t.pruned_step.expect("a step");
                assert!((2..6).contains(&step), "pruned at step {step}: {t:?}");
                assert!((t.value.expect("value") - x * step as f64).abs() < 1e-5, "{t:?}");
            }
            TrialState::Complete => assert!(!expect_pruned, "trial {} (x = {x}) ran on against {prior:?}", t.number),
            other => panic!("trial {} left {other:?}", t.number),
        }
    }
    assert!(trials.iter().any(|t| t.state == TrialState::Pruned), "{trials:#?}");
    // The median pruner records its prunes, one per pruned trial.
    let rungs = store.rungs().expect("reads");
    assert_eq!(rungs.len(), last.pruned);
    assert!(rungs.iter().all(|d| !d.promoted && d.rung == 0));
}
