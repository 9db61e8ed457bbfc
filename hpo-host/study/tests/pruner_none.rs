//! `pruner = "none"` (issue #51) is the study engine as it was before pruners: a batch study of
//! a deterministic command objective (Branin through `awk`, one child per trial) gives the same
//! trials, points and values with no `[pruner]` table, with `kind = "none"`, and as pinned from
//! the engine before pruners existed (commit 0c50d41, the same file and seed).
#![cfg(unix)]

use egodrive_study::storage::{SqliteStore, StudyStore, TrialState};
use egodrive_study::study::{self, StudySpec};
use std::path::Path;

const STUDY: &str = r#"
name = "none"
direction = "minimize"
seed = 17
workers = 2
q = 2
[budget]
total = 10
initial = 6
[objective]
kind = "command"
program = "sh"
args = ["-c", "awk -v a=$EGODRIVE_PARAM_X1 -v b=$EGODRIVE_PARAM_X2 'BEGIN { pi = atan2(0, -1); t = b - 5.1 / (4 * pi * pi) * a * a + 5 / pi * a - 6; printf \"%.17g\\n\", t * t + 10 * (1 - 1 / (8 * pi)) * cos(a) + 10 }'"]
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
"#;

/// Runs `text` to its end in a fresh SQLite file; (unit point, value) of each trial, as text.
fn run(text: &str) -> Vec<String> {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("s.sqlite");
    let plan = StudySpec::from_toml(text).expect("parses").check().expect("valid");
    let mut store = SqliteStore::open(&path).expect("opens");
    study::run(&mut store, &plan, &path, Path::new("unused"), |_| {}).expect("runs");
    let trials = store.trials().expect("reads");
    assert!(trials.iter().all(|t| t.state == TrialState::Complete && t.pruned_step.is_none()), "{trials:#?}");
    trials.iter().map(|t| format!("{:?} {:?}", t.unit, t.value)).collect()
}

#[test]
fn pruner_none_gives_the_trials_of_a_study_without_pruners() {
    let without = run(STUDY);
    let none = run(&STUDY.replace("[objective]", "[pruner]\nkind = \"none\"\n[objective]"));
    assert_eq!(without, none);
    for line in &without {
        eprintln!("{line}");
    }
    let pinned: Vec<String> = PINNED.lines().map(str::trim).filter(|l| !l.is_empty()).map(String::from).collect();
    assert_eq!(without, pinned, "the trials differ from the engine's before pruners");
}

/// `run(STUDY)` at commit 0c50d41 (before pruners).
const PINNED: &str = "
[0.8746834345567746, 0.33379779258171954] Some(19.118629472404834)
[0.4133483625472342, 0.5023387334467954] Some(24.099789899997184)
[0.803880608629123, 0.7915454260906626] Some(130.72822667930745)
[0.19997124239850325, 0.9435661083813041] Some(25.827285641527737)
[0.6356737981503144, 0.006378951936207929] Some(10.111430059948283)
[0.07249227603096564, 0.300238530486244] Some(97.22613702567334)
[0.6651897549633364, 0.04748136553919819] Some(12.839870314307667)
[0.8646022167226679, 0.0] Some(11.210576319496894)
[0.26561042129764395, 0.0] Some(75.12305869857396)
[0.25, 0.6309117277152734] Some(14.646732908592758)
";
